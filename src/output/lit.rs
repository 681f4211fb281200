//! The scene as a lit glTF: its triangles with per-vertex irradiance (`_IRRADIANCE`, W/m²)
//! and the radiosity it gives (`COLOR_0`), so that any glTF viewer shows the global
//! illumination detp computed. It reads the scene model and values computed elsewhere;
//! it estimates nothing.
//!
//! `COLOR_0` is the radiosity as radiance, `Le + albedo·E/π` (for surfaces that do not
//! emit, `albedo·E/π`), times one exposure for the whole scene, clipped to [0, 1]. One
//! mesh per material, because it differs per material where two materials share a vertex. Geometry is the scene model's (transforms applied, frame
//! coordinates under a root node placed at the frame origin), so instanced meshes get one
//! copy each, as their lighting differs. Materials are written unlit with a white base
//! colour: a viewer then shows `COLOR_0` itself instead of relighting the surface; albedo
//! and emission are kept in the material's `extras`.

use super::gltf_writer::{
    CameraData, GltfDocument, LightData, MaterialData, MeshData, PunctualLight, VertexAttribute,
};
use crate::scene::{LightKind, Material, Scene};
use glam::{DVec3, Vec3};
use serde_json::json;
use std::f32::consts::PI;

/// Radiance leaving a front face lit by irradiance `e`: `Le + albedo·E/π` (W/(m²·sr)).
pub fn radiosity(material: &Material, e: DVec3) -> Vec3 {
    material.emission + material.albedo * e.as_vec3() / PI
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

/// The lit document; `irradiance[i]` belongs to `scene.positions[i]`.
pub fn lit_document(scene: &Scene, irradiance: &[DVec3], source_note: String) -> GltfDocument {
    assert_eq!(
        irradiance.len(),
        scene.positions.len(),
        "one irradiance per scene vertex"
    );
    let exposure = exposure_for(
        scene
            .triangles
            .iter()
            .enumerate()
            .filter(|(t, _)| !scene.material_of(*t as u32).is_emissive())
            .flat_map(|(t, tri)| {
                let material = scene.material_of(t as u32);
                tri.map(|v| radiosity(material, irradiance[v as usize]))
            }),
    );
    let mut doc = GltfDocument {
        origin: scene.origin,
        source_note,
        ..GltfDocument::default()
    };
    for (m, material) in scene.materials.iter().enumerate() {
        let mut remap = vec![u32::MAX; scene.positions.len()];
        let mut mesh = MeshData {
            name: material.name.clone(),
            normals: Some(Vec::new()),
            material: doc.materials.len(),
            ..MeshData::default()
        };
        let mut e_values = Vec::new();
        let mut colours = Vec::new();
        for (tri, _) in scene
            .triangles
            .iter()
            .zip(&scene.triangle_materials)
            .filter(|(_, &tm)| tm as usize == m)
        {
            for &v in tri {
                let slot = &mut remap[v as usize];
                if *slot == u32::MAX {
                    *slot = mesh.positions.len() as u32;
                    mesh.positions.push(scene.positions[v as usize]);
                    if let Some(normals) = &mut mesh.normals {
                        normals.push(scene.normals[v as usize]);
                    }
                    let e = irradiance[v as usize];
                    e_values.push(e.as_vec3());
                    colours.push((exposure * radiosity(material, e)).clamp(Vec3::ZERO, Vec3::ONE));
                }
                mesh.indices.push(*slot);
            }
        }
        if mesh.indices.is_empty() {
            continue;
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
        doc.materials.push(MaterialData {
            name: material.name.clone(),
            base_color: Vec3::ONE,
            emission: Vec3::ZERO,
            double_sided: material.double_sided,
            unlit: true,
            extras: Some(json!({"albedo": material.albedo.to_array(),
                "emission": material.emission.to_array(), "emission_units": "W/(m^2 sr)"})),
        });
        doc.meshes.push(mesh);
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
