//! EXT_meshopt_compression from hand-built files, encoded here with meshoptimizer's own
//! encoder: a bumpy 5 × 5 grid whose positions (no filter), normals (octahedral, 8 and 16
//! bits), texture coordinates (exponential) and indices (TRIANGLES and INDICES modes) are
//! compressed into one buffer, the uncompressed bytes' buffer being a fallback with no
//! data. It must load as the same mesh, exactly where no filter is lossy and within the
//! filter's precision where one is; broken compressed views are refused, naming the view.

mod common;

use base64::Engine;
use common::detp;
use detp::scene::{load, LoadOptions, Scene};
use glam::{Vec2, Vec3};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

const N: usize = 5;

struct Grid {
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    uvs: Vec<[f32; 2]>,
    /// Two primitives' indices: the grid's first and second halves of triangles.
    indices: [Vec<u32>; 2],
}

fn grid() -> Grid {
    let height = |x: f32, y: f32| 0.1 * (x * 2.0).sin() * (y * 3.0).cos();
    let mut g = Grid {
        positions: Vec::new(),
        normals: Vec::new(),
        uvs: Vec::new(),
        indices: [Vec::new(), Vec::new()],
    };
    for j in 0..N {
        for i in 0..N {
            let (x, y) = (i as f32 / (N - 1) as f32, j as f32 / (N - 1) as f32);
            g.positions.push([x, y, height(x, y)]);
            let (dx, dy) = (
                0.2 * (x * 2.0).cos() * (y * 3.0).cos(),
                -0.3 * (x * 2.0).sin() * (y * 3.0).sin(),
            );
            g.normals
                .push(Vec3::new(-dx, -dy, 1.0).normalize().to_array());
            g.uvs.push([x * 3.5 - 0.25, 1e-3 + y * 1e3]);
        }
    }
    let mut triangles = Vec::new();
    for j in 0..N - 1 {
        for i in 0..N - 1 {
            let v = (j * N + i) as u32;
            let n = N as u32;
            triangles.push([v, v + 1, v + n + 1]);
            triangles.push([v, v + n + 1, v + n]);
        }
    }
    let half = triangles.len() / 2;
    g.indices = [
        triangles[..half].iter().flatten().copied().collect(),
        triangles[half..].iter().flatten().copied().collect(),
    ];
    g
}

/// A view's uncompressed bytes, and how meshoptimizer compressed them.
struct View {
    bytes: Vec<u8>,
    stride: usize,
    mode: &'static str,
    filter: &'static str,
    encoded: Vec<u8>,
}

fn view(
    bytes: Vec<u8>,
    stride: usize,
    mode: &'static str,
    filter: &'static str,
    encoded: Vec<u8>,
) -> View {
    View {
        bytes,
        stride,
        mode,
        filter,
        encoded,
    }
}

/// Uncompressed views (buffer 1 when compressed, else 0) and, when `compress`, their
/// compressed bytes in buffer 0 with the extension on each view.
fn document(compress: bool, normal_bits: usize) -> Value {
    let g = grid();
    let oct_normals: Vec<[f32; 4]> = g.normals.iter().map(|n| [n[0], n[1], n[2], 0.0]).collect();
    let mut views: Vec<View> = Vec::new();
    let positions: Vec<u8> = g
        .positions
        .iter()
        .flatten()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    let encoded = meshopt::encode_vertex_buffer(&g.positions).unwrap();
    views.push(view(positions, 12, "ATTRIBUTES", "NONE", encoded));
    if normal_bits == 8 {
        let oct: Vec<[i8; 4]> = meshopt::encode_filter_oct(&oct_normals, 8);
        let bytes = oct.iter().flatten().map(|&c| c as u8).collect();
        views.push(view(
            bytes,
            4,
            "ATTRIBUTES",
            "OCTAHEDRAL",
            meshopt::encode_vertex_buffer(&oct).unwrap(),
        ));
    } else {
        let oct: Vec<[i16; 4]> = meshopt::encode_filter_oct(&oct_normals, 16);
        let bytes = oct.iter().flatten().flat_map(|c| c.to_le_bytes()).collect();
        views.push(view(
            bytes,
            8,
            "ATTRIBUTES",
            "OCTAHEDRAL",
            meshopt::encode_vertex_buffer(&oct).unwrap(),
        ));
    }
    let exp: Vec<[u32; 2]> =
        meshopt::encode_filter_exp(&g.uvs, 20, meshopt::EncodeExpMode::Separate);
    let bytes = exp.iter().flatten().flat_map(|c| c.to_le_bytes()).collect();
    views.push(view(
        bytes,
        8,
        "ATTRIBUTES",
        "EXPONENTIAL",
        meshopt::encode_vertex_buffer(&exp).unwrap(),
    ));
    let u16s: Vec<u8> = g.indices[0]
        .iter()
        .flat_map(|&i| (i as u16).to_le_bytes())
        .collect();
    let triangles = meshopt::encode_index_buffer(&g.indices[0], g.positions.len()).unwrap();
    views.push(view(u16s, 2, "TRIANGLES", "NONE", triangles));
    let u32s: Vec<u8> = g.indices[1].iter().flat_map(|&i| i.to_le_bytes()).collect();
    let sequence = meshopt::encode_index_sequence(&g.indices[1], g.positions.len()).unwrap();
    views.push(view(u32s, 4, "INDICES", "NONE", sequence));

    let (mut plain, mut packed) = (Vec::new(), Vec::new());
    let mut view_json = Vec::new();
    for View {
        bytes,
        stride,
        mode,
        filter,
        encoded,
    } in &views
    {
        while !plain.len().is_multiple_of(4) {
            plain.push(0);
        }
        while !packed.len().is_multiple_of(4) {
            packed.push(0);
        }
        let mut v = json!({"buffer": if compress { 1 } else { 0 }, "byteOffset": plain.len(),
            "byteLength": bytes.len()});
        if *mode == "ATTRIBUTES" {
            v["byteStride"] = json!(stride);
        }
        if compress {
            v["extensions"] = json!({"EXT_meshopt_compression": {"buffer": 0,
                "byteOffset": packed.len(), "byteLength": encoded.len(), "byteStride": stride,
                "mode": mode, "filter": filter, "count": bytes.len() / stride}});
            packed.extend_from_slice(encoded);
        }
        plain.extend_from_slice(bytes);
        view_json.push(v);
    }
    let data = |b: &[u8]| {
        format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(b)
        )
    };
    let buffers = if compress {
        json!([{"byteLength": packed.len(), "uri": data(&packed)},
               {"byteLength": plain.len(), "extensions": {"EXT_meshopt_compression": {"fallback": true}}}])
    } else {
        json!([{"byteLength": plain.len(), "uri": data(&plain)}])
    };
    let count = g.positions.len();
    let normal_type = if normal_bits == 8 { 5120 } else { 5122 };
    let mut doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [
            {"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2}, "indices": 3},
            {"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2}, "indices": 4}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": count, "type": "VEC3"},
            {"bufferView": 1, "componentType": normal_type, "normalized": true, "count": count, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5126, "count": count, "type": "VEC2"},
            {"bufferView": 3, "componentType": 5123, "count": g.indices[0].len(), "type": "SCALAR"},
            {"bufferView": 4, "componentType": 5125, "count": g.indices[1].len(), "type": "SCALAR"}],
        "bufferViews": view_json,
        "buffers": buffers,
        "extensionsUsed": ["KHR_mesh_quantization"],
        "extensionsRequired": ["KHR_mesh_quantization"],
    });
    if compress {
        doc["extensionsUsed"] = json!(["KHR_mesh_quantization", "EXT_meshopt_compression"]);
        doc["extensionsRequired"] = json!(["KHR_mesh_quantization", "EXT_meshopt_compression"]);
    }
    doc
}

fn write(dir: &Path, name: &str, doc: &Value) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, serde_json::to_vec(doc).unwrap()).unwrap();
    p
}

fn load_doc(path: &Path) -> Scene {
    load(path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn compressed_grid_loads_as_the_uncompressed_one() {
    let dir = tempfile::tempdir().unwrap();
    let g = grid();
    for (bits, tolerance) in [(8, 0.02), (16, 1e-4)] {
        let compressed = load_doc(&write(dir.path(), "c.gltf", &document(true, bits)));
        let plain = load_doc(&write(dir.path(), "p.gltf", &document(false, bits)));
        // No lossy filter on positions and indices: the same triangles (the index codec
        // may rotate a triangle's corners, keeping its winding) on the same positions.
        assert_eq!(compressed.origin, plain.origin);
        assert_eq!(compressed.triangles.len(), 2 * (N - 1) * (N - 1));
        assert_eq!(corners(&compressed), corners(&plain));
        // Each vertex against the source values at its position.        // The same vertices in the same order: compare with the source values.
        for (i, p) in compressed.positions.iter().enumerate() {
            let world = (compressed.origin + p.as_dvec3()).as_vec3();
            let source = g
                .positions
                .iter()
                .position(|q| (world - Vec3::from(*q)).length() < 1e-6);
            let s = source.expect("every vertex is a grid vertex");
            let n = Vec3::from(g.normals[s]);
            assert!(
                (compressed.normals[i] - n).length() < tolerance,
                "{bits}-bit octahedral normal {:?} against {n:?}",
                compressed.normals[i]
            );
            let uv = Vec2::from(g.uvs[s]);
            let got = compressed.texcoords[i][0];
            // 20-bit mantissas: relative error below 2⁻¹⁹.
            assert!(
                (got - uv).abs().max_element() <= 4e-6 * uv.abs().max_element(),
                "exponential uv {got:?} against {uv:?}"
            );
        }
    }
}

/// Each triangle's corner positions, starting from the lowest, in winding order.
fn corners(scene: &Scene) -> Vec<[[u32; 3]; 3]> {
    scene
        .triangles
        .iter()
        .map(|t| {
            let mut c = t.map(|i| scene.positions[i as usize].to_array().map(f32::to_bits));
            let lowest = (0..3).min_by_key(|&k| c[k]).unwrap();
            c.rotate_left(lowest);
            c
        })
        .collect()
}

fn refused(path: &Path, needles: &[&str]) {
    let out = detp(&["info", path.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "expected '{n}' in: {err}");
    }
}

#[test]
fn broken_compressed_views_are_refused_naming_the_view() {
    let dir = tempfile::tempdir().unwrap();
    let ext = |doc: &mut Value, view: usize| -> Value {
        doc["bufferViews"][view]["extensions"]["EXT_meshopt_compression"].clone()
    };
    // Compressed bytes cut short: the decoder fails.
    let mut doc = document(true, 8);
    let mut e = ext(&mut doc, 0);
    e["byteLength"] = json!(5);
    doc["bufferViews"][0]["extensions"]["EXT_meshopt_compression"] = e;
    refused(
        &write(dir.path(), "short.gltf", &doc),
        &[
            "short.gltf",
            "buffer view 0 (EXT_meshopt_compression)",
            "cannot decode",
        ],
    );
    // Compressed bytes past their buffer.
    let mut doc = document(true, 8);
    let mut e = ext(&mut doc, 1);
    e["byteOffset"] = json!(1_000_000);
    doc["bufferViews"][1]["extensions"]["EXT_meshopt_compression"] = e;
    refused(
        &write(dir.path(), "past.gltf", &doc),
        &["buffer view 1", "run past"],
    );
    // A count that does not make the view's length, and one far beyond what the bytes hold.
    for count in [7u64, 1 << 40] {
        let mut doc = document(true, 8);
        let mut e = ext(&mut doc, 2);
        e["count"] = json!(count);
        doc["bufferViews"][2]["extensions"]["EXT_meshopt_compression"] = e;
        refused(
            &write(dir.path(), "count.gltf", &doc),
            &["buffer view 2", "elements"],
        );
    }
    // A view a thousand times larger than its compressed bytes could decode to.
    let mut doc = document(true, 8);
    let mut e = ext(&mut doc, 0);
    e["count"] = json!(100_000_000);
    doc["bufferViews"][0]["extensions"]["EXT_meshopt_compression"] = e;
    doc["bufferViews"][0]["byteLength"] = json!(1_200_000_000);
    refused(
        &write(dir.path(), "bomb.gltf", &doc),
        &["buffer view 0", "cannot hold"],
    );
    // A stride the vertex codec does not take, a filter and a mode that do not exist.
    let mut doc = document(true, 8);
    let mut e = ext(&mut doc, 0);
    e["byteStride"] = json!(6);
    e["count"] = json!(50);
    doc["bufferViews"][0]["extensions"]["EXT_meshopt_compression"] = e;
    refused(&write(dir.path(), "stride.gltf", &doc), &["byte stride 6"]);
    let mut doc = document(true, 8);
    doc["bufferViews"][1]["extensions"]["EXT_meshopt_compression"]["filter"] = json!("COLOR");
    refused(&write(dir.path(), "filter.gltf", &doc), &["filter 'COLOR'"]);
    let mut doc = document(true, 8);
    doc["bufferViews"][3]["extensions"]["EXT_meshopt_compression"]["mode"] = json!("STRIPS");
    refused(&write(dir.path(), "mode.gltf", &doc), &["mode 'STRIPS'"]);
    // An uncompressed view into the fallback buffer, which holds nothing.
    let mut doc = document(true, 8);
    doc["bufferViews"][2]
        .as_object_mut()
        .unwrap()
        .remove("extensions");
    refused(
        &write(dir.path(), "fallback.gltf", &doc),
        &["buffer view 2", "fallback"],
    );
}
