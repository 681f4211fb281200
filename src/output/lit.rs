//! The scene as a lit glTF: its triangles with per-vertex irradiance (`_IRRADIANCE`, W/m²)
//! and the radiosity it gives (`COLOR_0`), so that any glTF viewer shows the global
//! illumination detp computed. It reads the scene model and values computed elsewhere;
//! it estimates nothing.
//!
//! `COLOR_0` is the radiosity as radiance, `Le + albedo·E/π` (for surfaces that do not
//! emit, `albedo·E/π`), times one exposure for the whole scene, clipped to [0, 1]. One
//! mesh per material, because it differs per material where two materials share a vertex. Geometry is the scene model's (transforms applied, frame
//! coordinates under a root node placed at the frame origin), so instanced meshes get one
//! copy each, as their lighting differs. A double-sided material's triangles are written
//! twice, front and back as single-sided meshes, each with its own side's irradiance. Materials are written unlit with a white base
//! colour: a viewer then shows `COLOR_0` itself instead of relighting the surface; albedo
//! and emission are kept in the material's `extras`.

use super::gltf_writer::{
    CameraData, GltfDocument, LightData, MaterialData, MeshData, PunctualLight, VertexAttribute,
};
use crate::scene::{LightKind, Scene};
use glam::{DVec3, Vec3};
use serde_json::json;
use std::f32::consts::PI;

/// Radiance leaving a front face lit by irradiance `e` at corner `corner` (0, 1, 2) of a
/// triangle: `Le + albedo·E/π` (W/(m²·sr)), albedo and emission looked up at the vertex
/// (textures at its coordinates: a vertex colour cannot carry texture detail between
/// vertices).
pub fn radiosity(scene: &Scene, triangle: u32, corner: usize, e: DVec3) -> Vec3 {
    let (u, v) = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)][corner];
    scene.emission_at(triangle, u, v) + scene.albedo_at(triangle, u, v) * e.as_vec3() / PI
}

/// The exposure that maps the 99th percentile of the brightest channel of `radiances`
/// (zeros left out) to 1; 1 when nothing is lit. Emitters are left out by the caller, so
/// that a light seen in the scene does not darken everything it lights.
pub fn exposure_for(radiances: impl Iterator<Item = Vec3>) -> f32 {
    let mut peaks: Vec<f32> = radiances
        .map(|r| r.max_element())
        .filter(|&p| p > 0.0 && p.is_finite())
        .collect();
    if peaks.is_empty() {
        return 1.0;
    }
    peaks.sort_by(f32::total_cmp);
    let p99 = peaks[((peaks.len() - 1) as f64 * 0.99).round() as usize];
    1.0 / p99
}

/// Per vertex, whether a double-sided triangle uses it: those vertices need the
/// irradiance of their back side too.
pub fn double_sided_vertices(scene: &Scene) -> Vec<bool> {
    let mut used = vec![false; scene.positions.len()];
    for (t, tri) in scene.triangles.iter().enumerate() {
        if scene.material_of(t as u32).double_sided {
            for &v in tri {
                used[v as usize] = true;
            }
        }
    }
    used
}

/// Irradiance per scene vertex on the side its normal faces (`front`) and, for the
/// vertices [`double_sided_vertices`] marks, on the other side (`back`, same indexing;
/// other entries are not read).
pub struct VertexIrradiance<'a> {
    pub front: &'a [DVec3],
    pub back: &'a [DVec3],
}

/// One face of a material's triangles as a mesh: the front as wound, or the back with the
/// winding reversed and the normals negated, each with its side's values.
fn face_mesh(
    scene: &Scene,
    material_index: usize,
    back: bool,
    irradiance: &[DVec3],
    exposure: f32,
    doc_material: usize,
) -> Option<MeshData> {
    let material = &scene.materials[material_index];
    let mut remap = vec![u32::MAX; scene.positions.len()];
    let mut mesh = MeshData {
        name: if back {
            format!("{} (back)", material.name)
        } else {
            material.name.clone()
        },
        normals: Some(Vec::new()),
        material: doc_material,
        ..MeshData::default()
    };
    let mut e_values = Vec::new();
    let mut colours = Vec::new();
    for (t, tri) in scene
        .triangles
        .iter()
        .enumerate()
        .filter(|(t, _)| scene.triangle_materials[*t] as usize == material_index)
    {
        let order = if back { [0, 2, 1] } else { [0, 1, 2] };
        for corner in order {
            let v = tri[corner];
            let slot = &mut remap[v as usize];
            if *slot == u32::MAX {
                *slot = mesh.positions.len() as u32;
                mesh.positions.push(scene.positions[v as usize]);
                let normal = scene.normals[v as usize];
                if let Some(normals) = &mut mesh.normals {
                    normals.push(if back { -normal } else { normal });
                }
                let e = irradiance[v as usize];
                e_values.push(e.as_vec3());
                let radiance = radiosity(scene, t as u32, corner, e);
                colours.push((exposure * radiance).clamp(Vec3::ZERO, Vec3::ONE));
            }
            mesh.indices.push(*slot);
        }
    }
    if mesh.indices.is_empty() {
        return None;
    }
    mesh.attributes = vec![
        VertexAttribute {
            name: "COLOR_0".into(),
            values: colours,
            extras: Some(json!({
                "quantity": "radiosity as radiance, Le + albedo * E / pi, linear RGB, times exposure, clamped to [0, 1]",
                "exposure": exposure,
                "exposure_units": "1 / (W m^-2 sr^-1)",
            })),
        },
        VertexAttribute {
            name: "_IRRADIANCE".into(),
            values: e_values,
            extras: Some(json!({"quantity": "irradiance E, linear RGB", "units": "W/m^2"})),
        },
    ];
    Some(mesh)
}

/// The lit document. A double-sided material becomes two single-sided meshes, its front
/// and its back, each showing its own side's light.
pub fn lit_document(
    scene: &Scene,
    irradiance: &VertexIrradiance,
    source_note: String,
) -> GltfDocument {
    assert_eq!(
        irradiance.front.len(),
        scene.positions.len(),
        "one irradiance per scene vertex"
    );
    assert_eq!(irradiance.back.len(), scene.positions.len());
    let exposure = exposure_for(
        scene
            .triangles
            .iter()
            .enumerate()
            .filter(|(t, _)| !scene.material_of(*t as u32).is_emissive())
            .flat_map(|(t, tri)| {
                let material = scene.material_of(t as u32);
                let back = material.double_sided.then_some(irradiance.back);
                tri.iter().enumerate().flat_map(move |(corner, v)| {
                    [Some(irradiance.front), back]
                        .into_iter()
                        .flatten()
                        .map(move |side| radiosity(scene, t as u32, corner, side[*v as usize]))
                })
            }),
    );
    let mut doc = GltfDocument {
        origin: scene.origin,
        source_note,
        ..GltfDocument::default()
    };
    for (m, material) in scene.materials.iter().enumerate() {
        let faces: &[(bool, &[DVec3])] = if material.double_sided {
            &[(false, irradiance.front), (true, irradiance.back)]
        } else {
            &[(false, irradiance.front)]
        };
        let meshes: Vec<MeshData> = faces
            .iter()
            .filter_map(|&(back, values)| {
                face_mesh(scene, m, back, values, exposure, doc.materials.len())
            })
            .collect();
        if meshes.is_empty() {
            continue;
        }
        doc.materials.push(MaterialData {
            name: material.name.clone(),
            base_color: Vec3::ONE,
            emission: Vec3::ZERO,
            // Each face is its own mesh with its own light, so each is drawn from its side.
            double_sided: false,
            unlit: true,
            extras: Some(json!({"albedo": material.albedo.to_array(),
                "emission": material.emission.to_array(), "emission_units": "W/(m^2 sr)",
                "double_sided": material.double_sided})),
        });
        doc.meshes.extend(meshes);
    }
    for light in &scene.lights {
        let peak = light.intensity.max_element();
        doc.lights.push(PunctualLight {
            name: light.name.clone(),
            kind: match light.kind {
                LightKind::Point => LightData::Point,
                LightKind::Spot {
                    inner_cone,
                    outer_cone,
                } => LightData::Spot {
                    inner_cone,
                    outer_cone,
                },
                LightKind::Directional => LightData::Directional,
            },
            color: light.intensity / peak,
            intensity: peak,
            position: light.position,
            direction: light.direction,
        });
    }
    for camera in &scene.cameras {
        doc.cameras.push(CameraData {
            name: camera.name.clone(),
            position: camera.position,
            forward: camera.forward,
            up: camera.up,
            projection: camera.projection,
        });
    }
    doc
}
