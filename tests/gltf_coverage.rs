//! The loader against hand-computed world positions: nested nodes with TRS and matrix
//! transforms, a mirroring scale, strips and fans, indexed and non-indexed primitives,
//! normals under non-uniform scale, dropped bad triangles, and the same document as
//! `.gltf` with an external buffer, `.gltf` with a base64 buffer, and `.glb`.

mod common;

use base64::Engine;
use detp::scene::{load, LoadOptions};
use glam::{DVec3, Vec3};
use serde_json::json;
use std::path::Path;

fn f32s(v: &[[f32; 3]]) -> Vec<u8> {
    v.iter().flatten().flat_map(|x| x.to_le_bytes()).collect()
}

/// The test document's JSON (buffer 0 without uri) and its binary buffer.
fn document() -> (serde_json::Value, Vec<u8>) {
    let square = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let strip = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
    ];
    let a = std::f32::consts::FRAC_1_SQRT_2;
    let normals = [[a, a, 0.0]; 4];
    let bad = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [2.0, 0.0, 0.0],
        [f32::NAN, 0.0, 0.0],
    ];
    let mut bin = Vec::new();
    let mut views = Vec::new();
    let mut add = |bin: &mut Vec<u8>, bytes: Vec<u8>| {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}));
        bin.extend(bytes);
        views.len() - 1
    };
    let v_square = add(&mut bin, f32s(&square));
    let v_idx16 = add(
        &mut bin,
        [0u16, 1, 2, 0, 2, 3]
            .iter()
            .flat_map(|i| i.to_le_bytes())
            .collect(),
    );
    let v_strip = add(&mut bin, f32s(&strip));
    let v_fan = add(&mut bin, vec![0u8, 1, 2, 3]);
    let v_normals = add(&mut bin, f32s(&normals));
    let v_bad = add(&mut bin, f32s(&bad));
    let v_bad_idx = add(
        &mut bin,
        [0u16, 1, 2, 0, 1, 3, 0, 0, 1]
            .iter()
            .flat_map(|i| i.to_le_bytes())
            .collect(),
    );
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let pos = |view: usize, min: [f32; 3], max: [f32; 3]| json!({"bufferView": view, "componentType": 5126, "count": 4, "type": "VEC3", "min": min, "max": max});
    let doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 3, 4, 5]}],
        "nodes": [
            {"translation": [10.0, 0.0, 0.0], "children": [1]},
            {"rotation": [0.0, 0.0, a, a], "scale": [2.0, 2.0, 2.0], "mesh": 0, "children": [2]},
            {"matrix": [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 5.0, 1.0], "mesh": 1},
            {"scale": [-1.0, 1.0, 1.0], "mesh": 2},
            {"translation": [0.0, 0.0, -20.0], "scale": [1.0, 2.0, 1.0], "mesh": 0},
            {"mesh": 3}
        ],
        "meshes": [
            {"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 4}, "indices": 1, "mode": 4}]},
            {"primitives": [{"attributes": {"POSITION": 2}, "mode": 5}]},
            {"primitives": [{"attributes": {"POSITION": 0}, "indices": 3, "mode": 6}]},
            {"primitives": [{"attributes": {"POSITION": 5}, "indices": 6}]}
        ],
        "accessors": [
            pos(v_square, [0.0, 0.0, 0.0], [1.0, 1.0, 0.0]),
            {"bufferView": v_idx16, "componentType": 5123, "count": 6, "type": "SCALAR"},
            pos(v_strip, [0.0, 0.0, 0.0], [1.0, 1.0, 0.0]),
            {"bufferView": v_fan, "componentType": 5121, "count": 4, "type": "SCALAR"},
            {"bufferView": v_normals, "componentType": 5126, "count": 4, "type": "VEC3"},
            {"bufferView": v_bad, "componentType": 5126, "count": 4, "type": "VEC3"},
            {"bufferView": v_bad_idx, "componentType": 5123, "count": 9, "type": "SCALAR"}
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len()}]
    });
    (doc, bin)
}

fn d(x: f64, y: f64, z: f64) -> DVec3 {
    DVec3::new(x, y, z)
}

/// Expected world-space triangles, in winding order, worked out by hand.
fn expected() -> Vec<[DVec3; 3]> {
    // Node 1: T(10,0,0)·Rz(90°)·S(2): (x, y, 0) ↦ (10 − 2y, 2x, 0).
    let n1 = [
        d(10.0, 0.0, 0.0),
        d(10.0, 2.0, 0.0),
        d(8.0, 2.0, 0.0),
        d(8.0, 0.0, 0.0),
    ];
    // Node 2 = node 1 · T(0,0,5): (x, y, z) ↦ (10 − 2y, 2x, 2z + 10); strip vertices.
    let n2 = [
        d(10.0, 0.0, 10.0),
        d(10.0, 2.0, 10.0),
        d(8.0, 0.0, 10.0),
        d(8.0, 2.0, 10.0),
    ];
    // Node 3: S(−1,1,1) mirrors x; the fan [1,2,0], [2,3,0] has its winding reversed.
    let n3 = [
        d(0.0, 0.0, 0.0),
        d(-1.0, 0.0, 0.0),
        d(-1.0, 1.0, 0.0),
        d(0.0, 1.0, 0.0),
    ];
    // Node 4: T(0,0,−20)·S(1,2,1).
    let n4 = [
        d(0.0, 0.0, -20.0),
        d(1.0, 0.0, -20.0),
        d(1.0, 2.0, -20.0),
        d(0.0, 2.0, -20.0),
    ];
    vec![
        [n1[0], n1[1], n1[2]],
        [n1[0], n1[2], n1[3]],
        [n2[0], n2[1], n2[2]],
        [n2[1], n2[3], n2[2]],
        [n3[1], n3[0], n3[2]],
        [n3[2], n3[0], n3[3]],
        [n4[0], n4[1], n4[2]],
        [n4[0], n4[2], n4[3]],
    ]
}

fn same_cycle(a: &[DVec3; 3], b: &[DVec3; 3]) -> bool {
    (0..3).any(|r| (0..3).all(|k| a[k].distance(b[(k + r) % 3]) < 1e-5))
}

fn check(path: &Path) {
    let scene = load(path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    // Every triangle, instanced or not (the mesh the nodes share is instanced, except where
    // a node mirrors it), in world space.
    let loaded: Vec<[DVec3; 3]> = (0..scene.triangle_count() as u32)
        .map(|t| {
            scene
                .triangle_vertices(t)
                .map(|p| p.as_dvec3() + scene.origin)
        })
        .collect();
    let expected = expected();
    assert_eq!(
        loaded.len(),
        expected.len(),
        "{}: triangle count",
        path.display()
    );
    for e in &expected {
        assert!(
            loaded.iter().any(|l| same_cycle(l, e)),
            "{}: missing {e:?} in {loaded:?}",
            path.display()
        );
    }
    // The frame is centred on the world bounds: x ∈ [−1, 10], y ∈ [0, 2], z ∈ [−20, 10].
    assert!(
        scene.origin.distance(d(4.5, 1.0, -5.0)) < 1e-6,
        "origin {:?}",
        scene.origin
    );
    // Normals: (1,1,0)/√2 under Rz(90°)·S(2) is (−1,1,0)/√2; under S(1,2,1), the inverse
    // transpose gives (2,1,0)/√5. Strip and fan vertices get the geometric normal.
    let a = std::f32::consts::FRAC_1_SQRT_2;
    for (i, p) in scene.positions.iter().enumerate() {
        let w = p.as_dvec3() + scene.origin;
        let n = scene.normals[i];
        let want = if w.z.abs() < 1e-6 && w.x > 5.0 {
            Vec3::new(-a, a, 0.0)
        } else if (w.z + 20.0).abs() < 1e-6 {
            Vec3::new(2.0, 1.0, 0.0) / 5f32.sqrt()
        } else {
            Vec3::Z
        };
        assert!(
            n.distance(want) < 1e-5,
            "vertex {w:?}: normal {n:?}, expected {want:?}"
        );
    }
    assert_eq!(
        scene.report.degenerate_triangles, 2,
        "collinear and repeated-index triangles"
    );
    assert_eq!(
        scene.report.non_finite_triangles, 1,
        "the triangle with a NaN vertex"
    );
    assert_eq!(
        scene.report.replaced_normals, 8,
        "strip and fan vertices had no normals"
    );
}

#[test]
fn external_embedded_and_binary_forms_load_the_same_triangles() {
    let dir = tempfile::tempdir().unwrap();
    let (doc, bin) = document();

    let mut external = doc.clone();
    external["buffers"][0]["uri"] = json!("mesh data.bin");
    std::fs::write(dir.path().join("mesh data.bin"), &bin).unwrap();
    let p = dir.path().join("external.gltf");
    std::fs::write(&p, serde_json::to_vec(&external).unwrap()).unwrap();
    check(&p);

    let mut embedded = doc.clone();
    let b64 = base64::engine::general_purpose::STANDARD.encode(&bin);
    embedded["buffers"][0]["uri"] = json!(format!("data:application/octet-stream;base64,{b64}"));
    let p = dir.path().join("embedded.gltf");
    std::fs::write(&p, serde_json::to_vec(&embedded).unwrap()).unwrap();
    check(&p);

    let mut json_bytes = serde_json::to_vec(&doc).unwrap();
    while json_bytes.len() % 4 != 0 {
        json_bytes.push(b' ');
    }
    let mut glb = Vec::new();
    let total = 12 + 8 + json_bytes.len() + 8 + bin.len();
    glb.extend(b"glTF");
    glb.extend(2u32.to_le_bytes());
    glb.extend((total as u32).to_le_bytes());
    glb.extend((json_bytes.len() as u32).to_le_bytes());
    glb.extend(b"JSON");
    glb.extend(&json_bytes);
    glb.extend((bin.len() as u32).to_le_bytes());
    glb.extend(b"BIN\0");
    glb.extend(&bin);
    let p = dir.path().join("binary.glb");
    std::fs::write(&p, glb).unwrap();
    check(&p);
}

#[test]
fn buffer_uris_outside_the_folder_or_on_the_network_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (doc, bin) = document();
    std::fs::write(dir.path().join("data.bin"), &bin).unwrap();
    let inner = dir.path().join("inner");
    std::fs::create_dir(&inner).unwrap();
    for (uri, needle) in [
        ("../data.bin", "outside the scene's folder"),
        ("https://example.com/data.bin", "never fetches"),
        ("missing.bin", "cannot read"),
    ] {
        let mut d = doc.clone();
        d["buffers"][0]["uri"] = json!(uri);
        let p = inner.join("scene.gltf");
        std::fs::write(&p, serde_json::to_vec(&d).unwrap()).unwrap();
        let err = load(&p, &LoadOptions::default()).unwrap_err().to_string();
        assert!(
            err.contains("scene.gltf") && err.contains(needle),
            "{uri}: {err}"
        );
    }
    // Explicitly allowed, the parent-folder buffer is read.
    let mut d = doc.clone();
    d["buffers"][0]["uri"] = json!("../data.bin");
    let p = inner.join("scene.gltf");
    std::fs::write(&p, serde_json::to_vec(&d).unwrap()).unwrap();
    assert!(load(
        &p,
        &LoadOptions {
            allow_external_files: true
        }
    )
    .is_ok());
}

#[test]
fn indices_out_of_range_and_short_buffers_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let (doc, bin) = document();
    let b64 = |b: &[u8]| {
        format!(
            "data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(b)
        )
    };

    // A fan index of 9 into 4 vertices.
    let mut bad_index = bin.clone();
    let fan_offset = doc["bufferViews"][3]["byteOffset"].as_u64().unwrap() as usize;
    bad_index[fan_offset + 2] = 9;
    let mut d = doc.clone();
    d["buffers"][0]["uri"] = json!(b64(&bad_index));
    let p = dir.path().join("bad-index.gltf");
    std::fs::write(&p, serde_json::to_vec(&d).unwrap()).unwrap();
    let err = load(&p, &LoadOptions::default()).unwrap_err().to_string();
    assert!(
        err.contains("bad-index.gltf") && err.contains("out of range"),
        "{err}"
    );

    // The buffer declares more bytes than it holds.
    let mut d = doc.clone();
    d["buffers"][0]["uri"] = json!(b64(&bin[..bin.len() / 2]));
    let p = dir.path().join("short.gltf");
    std::fs::write(&p, serde_json::to_vec(&d).unwrap()).unwrap();
    let err = load(&p, &LoadOptions::default()).unwrap_err().to_string();
    assert!(err.contains("short.gltf") && err.contains("bytes"), "{err}");

    // An accessor running past its view.
    let mut d = doc.clone();
    d["buffers"][0]["uri"] = json!(b64(&bin));
    d["accessors"][0]["count"] = json!(400);
    let p = dir.path().join("long-accessor.gltf");
    std::fs::write(&p, serde_json::to_vec(&d).unwrap()).unwrap();
    let err = load(&p, &LoadOptions::default()).unwrap_err().to_string();
    assert!(
        err.contains("long-accessor.gltf") && err.contains("accessor 0"),
        "{err}"
    );
}
