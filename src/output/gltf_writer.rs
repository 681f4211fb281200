//! A small glTF 2.0 writer for triangle meshes with Lambertian (or unlit) materials, extra
//! float vertex attributes, punctual lights and cameras, as `.glb` or as `.gltf` with the
//! buffer embedded in base64. It writes what it is given and decides nothing about light.

use crate::scene::Projection;
use base64::Engine;
use glam::{DVec3, Quat, Vec3};
use serde_json::{json, Value};
use std::path::Path;

#[derive(Default)]
pub struct MeshData {
    pub name: String,
    pub positions: Vec<Vec3>,
    pub normals: Option<Vec<Vec3>>,
    /// Further per-vertex float VEC3 attributes (`COLOR_0`, `_IRRADIANCE`, …).
    pub attributes: Vec<VertexAttribute>,
    pub indices: Vec<u32>,
    /// Index into `GltfDocument::materials`.
    pub material: usize,
}

/// A float VEC3 vertex attribute, with `extras` on its accessor (units, scaling).
pub struct VertexAttribute {
    pub name: String,
    pub values: Vec<Vec3>,
    pub extras: Option<Value>,
}

#[derive(Default)]
pub struct MaterialData {
    pub name: String,
    pub base_color: Vec3,
    /// Emitted radiance (W/(m²·sr)); written as emissiveFactor × emissive strength.
    pub emission: Vec3,
    pub double_sided: bool,
    /// `KHR_materials_unlit`: viewers show base colour × `COLOR_0` without their own lights.
    pub unlit: bool,
    pub extras: Option<Value>,
}

pub enum LightData {
    Point,
    Spot { inner_cone: f32, outer_cone: f32 },
    Directional,
}

pub struct PunctualLight {
    pub name: String,
    pub kind: LightData,
    pub color: Vec3,
    /// W/sr for point and spot, W/m² for directional (detp's radiometric reading).
    pub intensity: f32,
    pub position: Vec3,
    /// Unit direction the light shines along (ignored for point lights).
    pub direction: Vec3,
}

pub struct CameraData {
    pub name: String,
    pub position: Vec3,
    pub forward: Vec3,
    pub up: Vec3,
    pub projection: Projection,
}

#[derive(Default)]
pub struct GltfDocument {
    /// World position of the frame the meshes, lights and cameras are given in: the
    /// translation of one root node above them all (f64, so far-away scenes keep precision).
    pub origin: DVec3,
    pub meshes: Vec<MeshData>,
    pub materials: Vec<MaterialData>,
    pub lights: Vec<PunctualLight>,
    pub cameras: Vec<CameraData>,
    /// Free text for `asset.extras` (where the scene came from).
    pub source_note: String,
    /// Meshes placed by nodes of their own, each placement one node whose children place
    /// the listed meshes: glTF instancing. A mesh any placement lists gets no node of its
    /// own.
    pub placements: Vec<Placement>,
}

/// One node placing `meshes` with a translation, rotation and uniform scale.
pub struct Placement {
    pub meshes: Vec<usize>,
    pub translation: Vec3,
    pub rotation: Quat,
    pub scale: f32,
}

/// Rotation taking glTF's local −Z (and +Y, when given) to the wanted axes.
fn orientation(forward: Vec3, up: Option<Vec3>) -> Quat {
    match up {
        Some(up) => {
            let back = -forward.normalize();
            let right = up.cross(back).normalize();
            let up = back.cross(right);
            Quat::from_mat3(&glam::Mat3::from_cols(right, up, back))
        }
        None => Quat::from_rotation_arc(Vec3::NEG_Z, forward.normalize()),
    }
}

impl GltfDocument {
    /// JSON and binary buffer of the document.
    fn encode(&self) -> (Value, Vec<u8>) {
        let mut bin: Vec<u8> = Vec::new();
        let mut views = Vec::new();
        let mut accessors = Vec::new();
        let mut push_view = |bin: &mut Vec<u8>, bytes: Vec<u8>, target: u32| {
            while !bin.len().is_multiple_of(4) {
                bin.push(0);
            }
            views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len(), "target": target}));
            bin.extend_from_slice(&bytes);
            views.len() - 1
        };
        let mut meshes = Vec::new();
        for mesh in &self.meshes {
            let floats = |v: &[Vec3]| {
                v.iter()
                    .flat_map(|p| p.to_array())
                    .flat_map(f32::to_le_bytes)
                    .collect::<Vec<u8>>()
            };
            let min = mesh
                .positions
                .iter()
                .fold(Vec3::splat(f32::INFINITY), |a, &p| a.min(p));
            let max = mesh
                .positions
                .iter()
                .fold(Vec3::splat(f32::NEG_INFINITY), |a, &p| a.max(p));
            let view = push_view(&mut bin, floats(&mesh.positions), 34962);
            accessors.push(
                json!({"bufferView": view, "componentType": 5126, "count": mesh.positions.len(),
                "type": "VEC3", "min": min.to_array(), "max": max.to_array()}),
            );
            let mut attributes = json!({"POSITION": accessors.len() - 1});
            if let Some(normals) = &mesh.normals {
                let view = push_view(&mut bin, floats(normals), 34962);
                accessors.push(json!({"bufferView": view, "componentType": 5126, "count": normals.len(), "type": "VEC3"}));
                attributes["NORMAL"] = json!(accessors.len() - 1);
            }
            for attribute in &mesh.attributes {
                let view = push_view(&mut bin, floats(&attribute.values), 34962);
                let mut accessor = json!({"bufferView": view, "componentType": 5126,
                    "count": attribute.values.len(), "type": "VEC3"});
                if let Some(extras) = &attribute.extras {
                    accessor["extras"] = extras.clone();
                }
                accessors.push(accessor);
                attributes[attribute.name.as_str()] = json!(accessors.len() - 1);
            }
            let view = push_view(
                &mut bin,
                mesh.indices.iter().flat_map(|i| i.to_le_bytes()).collect(),
                34963,
            );
            accessors.push(json!({"bufferView": view, "componentType": 5125, "count": mesh.indices.len(), "type": "SCALAR"}));
            meshes.push(
                json!({"name": mesh.name, "primitives": [{"attributes": attributes,
                "indices": accessors.len() - 1, "material": mesh.material, "mode": 4}]}),
            );
        }
        let materials: Vec<Value> = self
            .materials
            .iter()
            .map(|m| {
                let mut v = json!({"name": m.name, "doubleSided": m.double_sided,
                    "pbrMetallicRoughness": {"baseColorFactor": [m.base_color.x, m.base_color.y, m.base_color.z, 1.0],
                        "metallicFactor": 0.0, "roughnessFactor": 1.0}});
                let peak = m.emission.max_element();
                let mut extensions = serde_json::Map::new();
                if peak > 0.0 {
                    v["emissiveFactor"] = json!((m.emission / peak.max(1.0)).to_array());
                    if peak > 1.0 {
                        extensions.insert("KHR_materials_emissive_strength".into(), json!({"emissiveStrength": peak}));
                    }
                }
                if m.unlit {
                    extensions.insert("KHR_materials_unlit".into(), json!({}));
                }
                if !extensions.is_empty() {
                    v["extensions"] = Value::Object(extensions);
                }
                if let Some(extras) = &m.extras {
                    v["extras"] = extras.clone();
                }
                v
            })
            .collect();
        let placed: std::collections::HashSet<usize> = self
            .placements
            .iter()
            .flat_map(|p| p.meshes.iter().copied())
            .collect();
        let mut nodes: Vec<Value> = (0..self.meshes.len())
            .filter(|i| !placed.contains(i))
            .map(|i| json!({"name": self.meshes[i].name, "mesh": i}))
            .collect();
        let mut children_nodes = Vec::new();
        for (k, placement) in self.placements.iter().enumerate() {
            let first = children_nodes.len();
            for &m in &placement.meshes {
                children_nodes.push(json!({"name": self.meshes[m].name, "mesh": m}));
            }
            nodes.push(json!({"name": format!("placement {k}"),
                "translation": placement.translation.to_array(),
                "rotation": placement.rotation.to_array(),
                "scale": [placement.scale, placement.scale, placement.scale],
                "children": (first..children_nodes.len()).map(|c| json!({"child": c})).collect::<Vec<_>>()}));
        }
        let mut lights = Vec::new();
        for (i, light) in self.lights.iter().enumerate() {
            let mut l = json!({"name": light.name, "color": light.color.to_array(), "intensity": light.intensity});
            match light.kind {
                LightData::Point => l["type"] = json!("point"),
                LightData::Directional => l["type"] = json!("directional"),
                LightData::Spot {
                    inner_cone,
                    outer_cone,
                } => {
                    l["type"] = json!("spot");
                    l["spot"] = json!({"innerConeAngle": inner_cone, "outerConeAngle": outer_cone});
                }
            }
            lights.push(l);
            let rotation = orientation(light.direction, None);
            nodes.push(json!({"name": light.name, "translation": light.position.to_array(),
                "rotation": rotation.to_array(), "extensions": {"KHR_lights_punctual": {"light": i}}}));
        }
        let mut cameras = Vec::new();
        for (i, camera) in self.cameras.iter().enumerate() {
            cameras.push(match camera.projection {
                Projection::Perspective { yfov, aspect } => {
                    let mut p = json!({"yfov": yfov, "znear": 0.01});
                    if let Some(aspect) = aspect {
                        p["aspectRatio"] = json!(aspect);
                    }
                    json!({"name": camera.name, "type": "perspective", "perspective": p})
                }
                Projection::Orthographic { xmag, ymag } => {
                    json!({"name": camera.name, "type": "orthographic",
                        "orthographic": {"xmag": xmag, "ymag": ymag, "znear": 0.0, "zfar": 1e9}})
                }
            });
            let rotation = orientation(camera.forward, Some(camera.up));
            nodes.push(
                json!({"name": camera.name, "translation": camera.position.to_array(),
                "rotation": rotation.to_array(), "camera": i}),
            );
        }
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let mut roots: Vec<usize> = (0..nodes.len()).collect();
        // Placement children go after every root, their indices fixed up now.
        let child_base = nodes.len();
        for node in &mut nodes {
            if let Some(children) = node.get_mut("children") {
                let fixed: Vec<Value> = children
                    .as_array()
                    .map(|c| {
                        c.iter()
                            .map(|c| json!(child_base + c["child"].as_u64().unwrap_or(0) as usize))
                            .collect()
                    })
                    .unwrap_or_default();
                *children = json!(fixed);
            }
        }
        nodes.extend(children_nodes);
        if self.origin != DVec3::ZERO {
            nodes.push(json!({"name": "scene frame", "translation": self.origin.to_array(), "children": roots}));
            roots = vec![nodes.len() - 1];
        }
        let mut extensions_used = Vec::new();
        let mut root = json!({
            "asset": {"version": "2.0", "generator": concat!("detp ", env!("CARGO_PKG_VERSION")),
                "extras": {"source": self.source_note, "units": "metres; light intensity W/sr (point, spot), W/m^2 (directional); emission W/(m^2 sr)"}},
            "scene": 0,
            "scenes": [{"nodes": roots}],
            "nodes": nodes,
            "meshes": meshes,
            "materials": materials,
            "accessors": accessors,
            "bufferViews": views,
            "buffers": [{"byteLength": bin.len()}],
        });
        if !lights.is_empty() {
            extensions_used.push("KHR_lights_punctual");
            root["extensions"] = json!({"KHR_lights_punctual": {"lights": lights}});
        }
        if self
            .materials
            .iter()
            .any(|m| m.emission.max_element() > 1.0)
        {
            extensions_used.push("KHR_materials_emissive_strength");
        }
        if self.materials.iter().any(|m| m.unlit) {
            extensions_used.push("KHR_materials_unlit");
        }
        if !cameras.is_empty() {
            root["cameras"] = json!(cameras);
        }
        if !extensions_used.is_empty() {
            root["extensionsUsed"] = json!(extensions_used);
        }
        (root, bin)
    }

    /// Writes `.glb` when the path ends so, otherwise `.gltf` with an embedded buffer.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let (mut root, bin) = self.encode();
        let glb = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("glb"));
        let bytes = if glb {
            let mut json_bytes = serde_json::to_vec(&root).map_err(std::io::Error::other)?;
            while json_bytes.len() % 4 != 0 {
                json_bytes.push(b' ');
            }
            let total = 12 + 8 + json_bytes.len() + 8 + bin.len();
            let mut out = Vec::with_capacity(total);
            out.extend_from_slice(b"glTF");
            out.extend_from_slice(&2u32.to_le_bytes());
            out.extend_from_slice(&(total as u32).to_le_bytes());
            out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
            out.extend_from_slice(b"JSON");
            out.extend_from_slice(&json_bytes);
            out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
            out.extend_from_slice(b"BIN\0");
            out.extend_from_slice(&bin);
            out
        } else {
            let encoded = base64::engine::general_purpose::STANDARD.encode(&bin);
            root["buffers"][0]["uri"] =
                json!(format!("data:application/octet-stream;base64,{encoded}"));
            serde_json::to_vec_pretty(&root).map_err(std::io::Error::other)?
        };
        crate::atomic::write_bytes(path, &bytes)
    }
}
