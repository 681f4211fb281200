//! Quantized, sparse, strided and meshopt-compressed vertex data, from hand-built glTF
//! files: every component type glTF 2.0 and KHR_mesh_quantization allow for POSITION,
//! NORMAL, TEXCOORD_0/1 and COLOR_0 must load value for value as the f32 twin holding the
//! hand-dequantized values (c/127 clamped at −1, c/255, c/32767, c/65535, or c); sparse
//! substitution and byte strides must land where the glTF spec puts them; malformed
//! accessors and unread required extensions are refused (exit 2) with the accessor or the
//! extension named.

mod common;

use base64::Engine;
use common::detp;
use detp::scene::{load, LoadOptions, Scene};
use glam::{DVec3, Vec2, Vec4};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

const I8: u32 = 5120;
const U8: u32 = 5121;
const I16: u32 = 5122;
const U16: u32 = 5123;
const F32: u32 = 5126;

/// glTF's dequantization, written out from the spec's table.
fn dequantize(c: i64, ty: u32, normalized: bool) -> f32 {
    if !normalized {
        return c as f32;
    }
    match ty {
        I8 => (c as f32 / 127.0).max(-1.0),
        U8 => c as f32 / 255.0,
        I16 => (c as f32 / 32767.0).max(-1.0),
        U16 => c as f32 / 65535.0,
        _ => unreachable!(),
    }
}

fn encode(values: &[i64], ty: u32) -> Vec<u8> {
    values
        .iter()
        .flat_map(|&c| match ty {
            I8 => (c as i8).to_le_bytes().to_vec(),
            U8 => (c as u8).to_le_bytes().to_vec(),
            I16 => (c as i16).to_le_bytes().to_vec(),
            U16 => (c as u16).to_le_bytes().to_vec(),
            _ => unreachable!(),
        })
        .collect()
}

fn floats(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A glTF document under construction: one binary buffer, its views and accessors.
#[derive(Default)]
struct Doc {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Doc {
    fn view(&mut self, bytes: &[u8], stride: Option<usize>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut view =
            json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(s) = stride {
            view["byteStride"] = json!(s);
        }
        self.bin.extend_from_slice(bytes);
        self.views.push(view);
        self.views.len() - 1
    }

    fn accessor(&mut self, accessor: Value) -> usize {
        self.accessors.push(accessor);
        self.accessors.len() - 1
    }

    /// An accessor over its own tightly packed view.
    fn packed(
        &mut self,
        bytes: &[u8],
        ty: u32,
        normalized: bool,
        count: usize,
        kind: &str,
    ) -> usize {
        let view = self.view(bytes, None);
        self.accessor(
            json!({"bufferView": view, "componentType": ty, "normalized": normalized,
            "count": count, "type": kind}),
        )
    }

    /// The file: one mesh of one primitive on a node with `node` (translation, scale…).
    fn finish(
        self,
        attributes: Value,
        indices: Option<usize>,
        node: Value,
        required: &[&str],
    ) -> Value {
        let mut primitive = json!({"attributes": attributes});
        if let Some(i) = indices {
            primitive["indices"] = json!(i);
        }
        let mut node = node;
        node["mesh"] = json!(0);
        let data = base64::engine::general_purpose::STANDARD.encode(&self.bin);
        let mut doc = json!({
            "asset": {"version": "2.0"},
            "scene": 0,
            "scenes": [{"nodes": [0]}],
            "nodes": [node],
            "meshes": [{"primitives": [primitive]}],
            "accessors": self.accessors,
            "bufferViews": self.views,
            "buffers": [{"byteLength": self.bin.len(),
                "uri": format!("data:application/octet-stream;base64,{data}")}],
        });
        if !required.is_empty() {
            doc["extensionsUsed"] = json!(required);
            doc["extensionsRequired"] = json!(required);
        }
        doc
    }
}

fn write(dir: &Path, name: &str, doc: &Value) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, serde_json::to_vec(doc).unwrap()).unwrap();
    p
}

fn load_doc(dir: &Path, name: &str, doc: &Value) -> Scene {
    load(&write(dir, name, doc), &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// Raw components of the test quad's four vertices, for a type's range.
fn raw(attribute: &str, ty: u32) -> Vec<i64> {
    let signed = matches!(ty, I8 | I16);
    let wide = matches!(ty, I16 | U16);
    let v: &[i64] = match (attribute, signed, wide) {
        ("POSITION", true, false) => &[-128, -50, 3, 100, -50, 3, 100, 60, 7, -100, 60, 7],
        ("POSITION", false, false) => &[0, 5, 3, 255, 5, 3, 200, 60, 7, 0, 60, 7],
        ("POSITION", true, true) => &[
            -32768, -5000, 300, 20000, -5000, 300, 20000, 6000, 700, -20000, 6000, 700,
        ],
        ("POSITION", false, true) => {
            &[0, 500, 300, 65535, 500, 300, 65535, 6000, 700, 0, 6000, 700]
        }
        ("NORMAL", _, false) => &[0, 0, 127, 90, 0, 90, -128, 0, 0, 0, 127, -5],
        ("NORMAL", _, true) => &[0, 0, 32767, 20000, 0, 20000, -32768, 0, 0, 0, 32767, -500],
        ("TEXCOORD", true, false) => &[-128, 0, 127, 5, 100, 100, 0, -7],
        ("TEXCOORD", false, false) => &[0, 0, 255, 5, 100, 100, 0, 7],
        ("TEXCOORD", true, true) => &[-32768, 0, 32767, 5, 1000, 1000, 0, -7],
        ("TEXCOORD", false, true) => &[0, 0, 65535, 5, 1000, 1000, 0, 7],
        ("COLOR", _, false) => &[
            255, 0, 0, 255, 0, 255, 0, 128, 0, 0, 255, 0, 51, 102, 153, 204,
        ],
        ("COLOR", _, true) => &[
            65535, 0, 0, 65535, 0, 65535, 0, 32768, 0, 0, 65535, 0, 13107, 26214, 39321, 52428,
        ],
        _ => unreachable!(),
    };
    v.to_vec()
}

/// f32 values of every attribute of the quad, the quantized ones as their twin gets them.
struct Quad {
    position: Vec<f32>,
    normal: Vec<f32>,
    uv0: Vec<f32>,
    uv1: Vec<f32>,
    color: Vec<f32>,
    color_kind: &'static str,
}

impl Quad {
    fn f32() -> Quad {
        Quad {
            position: vec![
                -1.0, -0.5, 0.03, 1.0, -0.5, 0.03, 1.0, 0.6, 0.07, -1.0, 0.6, 0.07,
            ],
            normal: vec![0.0, 0.0, 1.0, 0.6, 0.0, 0.8, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            uv0: vec![0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0],
            uv1: vec![0.5, 0.5, 0.25, 0.0, 2.0, 1.0, -1.0, 3.0],
            color: vec![
                1.0, 0.5, 0.25, 1.0, 0.0, 1.0, 0.0, 0.5, 0.2, 0.4, 0.6, 1.0, 1.0, 1.0, 1.0, 0.0,
            ],
            color_kind: "VEC4",
        }
    }

    /// The document holding these values as f32, except `quantized`: (attribute, type,
    /// normalized, kind) stored as integers — and the same values dequantized into `self`.
    fn document(&mut self, quantized: Option<(&str, u32, bool, &'static str)>) -> Value {
        let mut doc = Doc::default();
        let mut attributes = serde_json::Map::new();
        let names = ["POSITION", "NORMAL", "TEXCOORD_0", "TEXCOORD_1", "COLOR_0"];
        for name in names {
            let family = name.trim_end_matches(|c: char| c == '_' || c.is_ascii_digit());
            let kind = match family {
                "POSITION" | "NORMAL" => "VEC3",
                "TEXCOORD" => "VEC2",
                _ => self.color_kind,
            };
            let accessor = match quantized {
                Some((q, ty, normalized, q_kind)) if q == name => {
                    let mut raw = raw(family, ty);
                    if q_kind == "VEC3" && family == "COLOR" {
                        raw = raw.chunks(4).flat_map(|c| c[..3].to_vec()).collect();
                        self.color_kind = "VEC3";
                    }
                    let values: Vec<f32> =
                        raw.iter().map(|&c| dequantize(c, ty, normalized)).collect();
                    *self.slot(name) = values;
                    doc.packed(&encode(&raw, ty), ty, normalized, 4, q_kind)
                }
                _ => {
                    let values = self.slot(name).clone();
                    doc.packed(&floats(&values), F32, false, 4, kind)
                }
            };
            attributes.insert(name.into(), json!(accessor));
        }
        let indices = doc.packed(&encode(&[0, 1, 2, 0, 2, 3], U16), U16, false, 6, "SCALAR");
        // A dequantizing node transform, as gltfpack writes.
        let node = json!({"translation": [1.0, 2.0, 3.0], "scale": [0.01, 0.02, 0.01]});
        // glTF 2.0 itself allows normalized u8/u16 texture coordinates and colours; every
        // other integer type needs the extension.
        let core = |(name, ty, normalized, _): (&str, u32, bool, &str)| {
            name == "COLOR_0"
                || name.starts_with("TEXCOORD") && normalized && matches!(ty, U8 | U16)
        };
        let required: &[&str] = match quantized {
            Some(q) if !core(q) => &["KHR_mesh_quantization"],
            _ => &[],
        };
        doc.finish(Value::Object(attributes), Some(indices), node, required)
    }

    fn slot(&mut self, name: &str) -> &mut Vec<f32> {
        match name {
            "POSITION" => &mut self.position,
            "NORMAL" => &mut self.normal,
            "TEXCOORD_0" => &mut self.uv0,
            "TEXCOORD_1" => &mut self.uv1,
            _ => &mut self.color,
        }
    }
}

fn assert_same(a: &Scene, b: &Scene, what: &str) {
    assert_eq!(a.origin, b.origin, "{what}: origin");
    assert_eq!(a.positions, b.positions, "{what}: positions");
    assert_eq!(a.normals, b.normals, "{what}: normals");
    assert_eq!(a.texcoords, b.texcoords, "{what}: texcoords");
    assert_eq!(a.colors, b.colors, "{what}: colors");
    assert_eq!(a.triangles, b.triangles, "{what}: triangles");
    assert_eq!(a.report, b.report, "{what}: report");
}

#[test]
fn every_quantized_type_loads_as_its_f32_twin() {
    let dir = tempfile::tempdir().unwrap();
    let mut cases: Vec<(&str, u32, bool, &'static str)> = Vec::new();
    for ty in [I8, U8, I16, U16] {
        for normalized in [false, true] {
            cases.push(("POSITION", ty, normalized, "VEC3"));
            cases.push(("TEXCOORD_0", ty, normalized, "VEC2"));
            cases.push(("TEXCOORD_1", ty, normalized, "VEC2"));
        }
    }
    for ty in [I8, I16] {
        cases.push(("NORMAL", ty, true, "VEC3"));
    }
    for ty in [U8, U16] {
        for kind in ["VEC3", "VEC4"] {
            cases.push(("COLOR_0", ty, true, kind));
        }
    }
    for case in cases {
        let what = format!("{case:?}");
        let mut quad = Quad::f32();
        let quantized = quad.document(Some(case));
        // `quad` now holds the dequantized values: its f32 document is the twin.
        let twin = quad.document(None);
        let a = load_doc(dir.path(), "quantized.gltf", &quantized);
        let b = load_doc(dir.path(), "twin.gltf", &twin);
        assert_eq!(a.positions.len(), 4, "{what}");
        assert_eq!((a.texcoords.len(), a.colors.len()), (4, 4), "{what}");
        assert_same(&a, &b, &what);
    }
}

#[test]
fn hand_computed_dequantized_values() {
    let dir = tempfile::tempdir().unwrap();
    // i8 normalized POSITION: −128 → −1 (clamped), 100 → 100/127; node x = 1 + 0.01·x.
    let mut quad = Quad::f32();
    let scene = load_doc(
        dir.path(),
        "i8.gltf",
        &quad.document(Some(("POSITION", I8, true, "VEC3"))),
    );
    let world = |i: usize| scene.origin + scene.positions[i].as_dvec3();
    assert!((world(0).x - 0.99).abs() < 1e-7, "{:?}", world(0));
    assert!((world(1).x - (1.0 + 0.01 * 100.0 / 127.0)).abs() < 1e-7);
    assert!((world(0).y - (2.0 - 0.02 * 50.0 / 127.0)).abs() < 1e-7);
    // u16 integer POSITION: 65535 → 65535 (not normalized); x = 1 + 655.35.
    let mut quad = Quad::f32();
    let scene = load_doc(
        dir.path(),
        "u16.gltf",
        &quad.document(Some(("POSITION", U16, false, "VEC3"))),
    );
    let x = scene.origin.x + f64::from(scene.positions[1].x);
    assert!((x - 656.35).abs() < 1e-4, "{x}");
    // u8 normalized colours: 51/255 = 0.2, 128/255; VEC3 gets alpha 1.
    let mut quad = Quad::f32();
    let scene = load_doc(
        dir.path(),
        "color.gltf",
        &quad.document(Some(("COLOR_0", U8, true, "VEC3"))),
    );
    assert_eq!(scene.colors[3], Vec4::new(0.2, 0.4, 0.6, 1.0));
    assert_eq!(scene.colors[0], Vec4::new(1.0, 0.0, 0.0, 1.0));
    // i16 normalized TEXCOORD: −32768 → −1, 32767 → 1.
    let mut quad = Quad::f32();
    let scene = load_doc(
        dir.path(),
        "uv.gltf",
        &quad.document(Some(("TEXCOORD_0", I16, true, "VEC2"))),
    );
    assert_eq!(scene.texcoords[0][0], Vec2::new(-1.0, 0.0));
    assert_eq!(scene.texcoords[1][0], Vec2::new(1.0, 5.0 / 32767.0));
    // i8 normalized NORMAL (90, 0, 90) → (1, 0, 1)/√2 once the node's scale is undone.
    let mut quad = Quad::f32();
    let scene = load_doc(
        dir.path(),
        "normal.gltf",
        &quad.document(Some(("NORMAL", I8, true, "VEC3"))),
    );
    let n = scene.normals[1].as_dvec3();
    let expected = DVec3::new(1.0 / 0.01, 0.0, 1.0 / 0.01).normalize();
    assert!((n - expected).length() < 1e-6, "{n:?}");
}

/// Runs `detp info` and checks the refusal: exit 2, the file and `needles` named.
fn refused(path: &Path, needles: &[&str]) {
    let out = detp(&["info", path.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains(path.file_name().unwrap().to_str().unwrap()),
        "{err}"
    );
    for n in needles {
        assert!(err.contains(n), "expected '{n}' in: {err}");
    }
}

#[test]
fn types_the_spec_does_not_allow_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    // Integer positions without KHR_mesh_quantization.
    let mut quad = Quad::f32();
    let mut doc = quad.document(Some(("POSITION", U16, false, "VEC3")));
    doc.as_object_mut().unwrap().remove("extensionsRequired");
    doc.as_object_mut().unwrap().remove("extensionsUsed");
    refused(
        &write(dir.path(), "no-ext.gltf", &doc),
        &["accessor 0", "POSITION", "KHR_mesh_quantization"],
    );
    // Unsigned or unnormalized normals, even with it.
    for (ty, normalized) in [(U8, true), (I8, false), (U16, true)] {
        let mut quad = Quad::f32();
        let mut doc = quad.document(Some(("NORMAL", I8, true, "VEC3")));
        doc["accessors"][1]["componentType"] = json!(ty);
        doc["accessors"][1]["normalized"] = json!(normalized);
        refused(
            &write(dir.path(), "normal-type.gltf", &doc),
            &["accessor 1", "NORMAL", "component type"],
        );
    }
    // Unnormalized colours.
    let mut quad = Quad::f32();
    let mut doc = quad.document(Some(("COLOR_0", U8, true, "VEC4")));
    doc["accessors"][4]["normalized"] = json!(false);
    refused(
        &write(dir.path(), "color-type.gltf", &doc),
        &["accessor 4", "COLOR_0"],
    );
}

/// A quad whose positions (i16) and normals (i8) interleave in one view of stride 12, with
/// a sparse substitute for vertex 2's position, and TEXCOORD_0 from sparse values alone.
fn sparse_and_strided() -> Value {
    let mut doc = Doc::default();
    let positions: [[i64; 3]; 4] = [[0, 0, 0], [1000, 0, 0], [777, 777, 777], [0, 1000, 0]];
    let normal: [i64; 3] = [0, 0, 127];
    let mut interleaved = Vec::new();
    for p in positions {
        interleaved.extend(encode(&p, I16));
        interleaved.extend([0, 0]);
        interleaved.extend(encode(&normal, I8));
        interleaved.push(0);
    }
    let view = doc.view(&interleaved, Some(12));
    let sparse_indices = doc.view(&encode(&[2], U16), None);
    let sparse_values = doc.view(&encode(&[1000, 1000, 0], I16), None);
    let position = doc.accessor(
        json!({"bufferView": view, "byteOffset": 0, "componentType": I16,
        "count": 4, "type": "VEC3",
        "sparse": {"count": 1,
            "indices": {"bufferView": sparse_indices, "componentType": U16},
            "values": {"bufferView": sparse_values}}}),
    );
    let normal = doc.accessor(
        json!({"bufferView": view, "byteOffset": 6, "componentType": I8,
        "normalized": true, "count": 4, "type": "VEC3"}),
    );
    let uv_indices = doc.view(&[1u8, 3], None);
    let uv_values = doc.view(&floats(&[0.5, 0.25, 0.75, 1.0]), None);
    let uv = doc.accessor(json!({"componentType": F32, "count": 4, "type": "VEC2",
        "sparse": {"count": 2,
            "indices": {"bufferView": uv_indices, "componentType": U8},
            "values": {"bufferView": uv_values}}}));
    let indices = doc.packed(&[0, 1, 2, 0, 2, 3], U8, false, 6, "SCALAR");
    doc.finish(
        json!({"POSITION": position, "NORMAL": normal, "TEXCOORD_0": uv}),
        Some(indices),
        json!({"scale": [0.001, 0.001, 0.001]}),
        &["KHR_mesh_quantization"],
    )
}

#[test]
fn sparse_and_strided_accessors_land_where_the_spec_says() {
    let dir = tempfile::tempdir().unwrap();
    let scene = load_doc(dir.path(), "sparse.gltf", &sparse_and_strided());
    let world: Vec<DVec3> = scene
        .positions
        .iter()
        .map(|p| scene.origin + p.as_dvec3())
        .collect();
    let expected = [
        DVec3::ZERO,
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(1.0, 1.0, 0.0), // the sparse substitute, not (0.777, 0.777, 0.777)
        DVec3::new(0.0, 1.0, 0.0),
    ];
    for (w, e) in world.iter().zip(&expected) {
        assert!((*w - *e).length() < 1e-6, "{world:?}");
    }
    for n in &scene.normals {
        assert!((n.z - 1.0).abs() < 1e-6, "{:?}", scene.normals);
    }
    let uv: Vec<Vec2> = scene.texcoords.iter().map(|t| t[0]).collect();
    assert_eq!(
        uv,
        [
            Vec2::ZERO,
            Vec2::new(0.5, 0.25),
            Vec2::ZERO,
            Vec2::new(0.75, 1.0)
        ]
    );
    assert_eq!(scene.texcoords[0][1], Vec2::ZERO, "no TEXCOORD_1: zero");
    assert!(scene.colors.is_empty(), "no COLOR_0 anywhere: empty");
}

#[test]
fn malformed_sparse_and_strided_accessors_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = sparse_and_strided();
    // Sparse index 9 of 4 elements: view 1 holds the u16 index.
    let mut bin = base64_bin(&doc);
    let at = doc["bufferViews"][1]["byteOffset"].as_u64().unwrap() as usize;
    bin[at..at + 2].copy_from_slice(&9u16.to_le_bytes());
    set_bin(&mut doc, &bin);
    refused(
        &write(dir.path(), "sparse-index.gltf", &doc),
        &["accessor 0", "sparse index 9"],
    );
    // A strided accessor whose last element runs past its view.
    let mut doc = sparse_and_strided();
    doc["accessors"][1]["count"] = json!(5);
    refused(
        &write(dir.path(), "stride.gltf", &doc),
        &["accessor 1", "NORMAL", "do not fit"],
    );
    // A stride shorter than the element.
    let mut doc = sparse_and_strided();
    doc["bufferViews"][0]["byteStride"] = json!(4);
    doc["bufferViews"][0]["byteLength"] = json!(48);
    refused(
        &write(dir.path(), "short-stride.gltf", &doc),
        &["accessor 0", "stride 4"],
    );
    // More sparse values than the view holds.
    let mut doc = sparse_and_strided();
    doc["accessors"][2]["sparse"]["count"] = json!(3);
    refused(
        &write(dir.path(), "sparse-count.gltf", &doc),
        &["accessor 2", "TEXCOORD_0"],
    );
}

fn base64_bin(doc: &Value) -> Vec<u8> {
    let uri = doc["buffers"][0]["uri"].as_str().unwrap();
    let data = uri.split_once(";base64,").unwrap().1;
    base64::engine::general_purpose::STANDARD
        .decode(data)
        .unwrap()
}

fn set_bin(doc: &mut Value, bin: &[u8]) {
    let data = base64::engine::general_purpose::STANDARD.encode(bin);
    doc["buffers"][0]["uri"] = json!(format!("data:application/octet-stream;base64,{data}"));
}

#[test]
fn refinement_interpolates_texture_coordinates_and_colours() {
    // On the quad with f32 values, UV and colour are not affine in position, but on each
    // triangle the refined vertices must be the barycentric blend of its corners, which an
    // affine function of the position reproduces: check against the plane fit per triangle.
    let dir = tempfile::tempdir().unwrap();
    let mut quad = Quad::f32();
    let scene = load_doc(dir.path(), "quad.gltf", &quad.document(None));
    let refined = scene.refined(0.003);
    assert!(refined.positions.len() > 20);
    assert_eq!(refined.texcoords.len(), refined.positions.len());
    assert_eq!(refined.colors.len(), refined.positions.len());
    for tri in &refined.triangles {
        // Each refined vertex lies in one original triangle; find its barycentrics there.
        for &v in tri {
            let p = refined.positions[v as usize];
            let (t, w) = (0..scene.triangles.len())
                .map(|t| (t, barycentric(&scene, t, p)))
                .find(|(_, w)| w.min_element() > -1e-4)
                .expect("on the surface");
            let [a, b, c] = scene.triangles[t].map(|i| i as usize);
            for set in 0..2 {
                let uv = scene.texcoords[a][set] * w.x
                    + scene.texcoords[b][set] * w.y
                    + scene.texcoords[c][set] * w.z;
                assert!((refined.texcoords[v as usize][set] - uv).length() < 1e-3);
            }
            let color = scene.colors[a] * w.x + scene.colors[b] * w.y + scene.colors[c] * w.z;
            assert!((refined.colors[v as usize] - color).length() < 1e-3);
        }
    }
}

fn barycentric(scene: &Scene, t: usize, p: glam::Vec3) -> glam::Vec3 {
    let [a, b, c] = scene.triangle_vertices(t as u32);
    let (v0, v1, v2) = (b - a, c - a, p - a);
    let (d00, d01, d11) = (v0.dot(v0), v0.dot(v1), v1.dot(v1));
    let (d20, d21) = (v2.dot(v0), v2.dot(v1));
    let denom = d00 * d11 - d01 * d01;
    let y = (d11 * d20 - d01 * d21) / denom;
    let z = (d00 * d21 - d01 * d20) / denom;
    let off_plane = (p - (a + v0 * y + v1 * z)).length();
    if off_plane > 1e-5 {
        return glam::Vec3::splat(-1.0);
    }
    glam::Vec3::new(1.0 - y - z, y, z)
}

#[test]
fn required_extensions_detp_does_not_read_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let mut quad = Quad::f32();
    let mut doc = quad.document(None);
    doc["extensionsUsed"] = json!(["KHR_draco_mesh_compression"]);
    doc["extensionsRequired"] = json!(["KHR_draco_mesh_compression"]);
    // As a Draco file has it: the accessor's data is in the extension, not a buffer view.
    doc["accessors"][0]
        .as_object_mut()
        .unwrap()
        .remove("bufferView");
    refused(
        &write(dir.path(), "draco.gltf", &doc),
        &[
            "KHR_draco_mesh_compression",
            "does not read",
            "gltf-transform",
        ],
    );
    doc["extensionsUsed"] = json!(["EXT_texture_webp"]);
    doc["extensionsRequired"] = json!(["EXT_texture_webp"]);
    refused(
        &write(dir.path(), "webp.gltf", &doc),
        &["EXT_texture_webp", "PNG or JPEG"],
    );
}

#[test]
fn draco_files_of_assimp_testmodels_are_refused_naming_draco() {
    let listing = std::process::Command::new("dpkg")
        .args(["-L", "assimp-testmodels"])
        .output();
    let files: Vec<String> = listing
        .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
        .unwrap_or_default()
        .lines()
        .filter(|l| {
            l.to_lowercase().contains("draco") && (l.ends_with(".gltf") || l.ends_with(".glb"))
        })
        .map(String::from)
        .collect();
    if files.is_empty() {
        assert!(
            std::env::var("DETP_REQUIRE_ASSIMP_MODELS").as_deref() != Ok("1"),
            "assimp-testmodels' Draco files are required but not installed"
        );
        eprintln!("SKIPPED: assimp-testmodels is not installed");
        return;
    }
    for f in files {
        refused(
            Path::new(&f),
            &["KHR_draco_mesh_compression", "gltf-transform"],
        );
    }
}

#[test]
fn optional_extensions_detp_ignores_are_listed_by_info() {
    let dir = tempfile::tempdir().unwrap();
    let mut quad = Quad::f32();
    let mut doc = quad.document(None);
    doc["extensionsUsed"] = json!([
        "KHR_materials_clearcoat",
        "KHR_lights_punctual",
        "KHR_texture_basisu"
    ]);
    let path = write(dir.path(), "optional.gltf", &doc);
    let out = common::detp_ok(&["info", path.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("ignored extensions: KHR_materials_clearcoat, KHR_texture_basisu"),
        "{text}"
    );
    let scene = load_doc(dir.path(), "optional.gltf", &doc);
    assert_eq!(
        scene.report.ignored_extensions,
        ["KHR_materials_clearcoat", "KHR_texture_basisu"]
    );
}

#[test]
fn non_finite_texture_coordinates_and_colours_are_replaced_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let mut quad = Quad::f32();
    quad.uv0[2] = f32::NAN;
    quad.color[5] = f32::INFINITY;
    let scene = load_doc(dir.path(), "nan.gltf", &quad.document(None));
    assert_eq!(scene.report.replaced_vertex_values, 2);
    assert_eq!(scene.texcoords[1][0], Vec2::ZERO);
    assert_eq!(scene.colors[1], Vec4::ONE);
    assert_eq!(scene.texcoords[2][0], Vec2::new(1.0, 1.0));
}

#[test]
fn a_welded_cube_without_normals_is_flat_shaded() {
    // gltfpack welds the corners of a mesh without normals; glTF says such a mesh is
    // flat-shaded, so each corner must become one vertex per face, with the face's normal.
    let dir = tempfile::tempdir().unwrap();
    let mut doc = Doc::default();
    let corners: Vec<f32> = (0..8)
        .flat_map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32])
        .collect();
    // Two outward triangles per face, over the 8 shared corners.
    let faces: [[i64; 4]; 6] = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let indices: Vec<i64> = faces
        .iter()
        .flat_map(|f| [f[0], f[1], f[2], f[0], f[2], f[3]])
        .collect();
    let position = doc.packed(&floats(&corners), F32, false, 8, "VEC3");
    let index = doc.packed(&encode(&indices, U16), U16, false, 36, "SCALAR");
    let doc = doc.finish(json!({"POSITION": position}), Some(index), json!({}), &[]);
    let scene = load_doc(dir.path(), "cube.gltf", &doc);
    assert_eq!(scene.triangles.len(), 12);
    assert_eq!(scene.positions.len(), 24, "4 corners per face");
    for t in 0..12 {
        let (_, face) = scene.triangle_area_normal(t);
        assert!((face.length() - 1.0).abs() < 1e-6 && face.abs().max_element() > 0.999);
        for v in scene.triangles[t as usize] {
            assert!(
                (scene.normals[v as usize] - face).length() < 1e-6,
                "triangle {t}: vertex normal {:?}, face {face:?}",
                scene.normals[v as usize]
            );
        }
    }
    assert_eq!(scene.report.replaced_normals, 24);
}
