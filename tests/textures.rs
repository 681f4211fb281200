//! Textures and alpha, against twins and hand-computed values: a Cornell box whose colours
//! live in a base-colour atlas (and its light's colour in an emissive texture) gives the
//! irradiance of the same box with the colours as factors; photons leave a half-black
//! emissive texture only from its lit half with the texture's power; a leaf card's
//! cut-outs (MASK) and partial cover (BLEND) let exactly their share of a sun through, to
//! shadow rays and to DETP alike; a render shows texture detail per pixel.

mod common;

use base64::Engine;
use common::{detp_ok, load_scene};
use detp::photon::{EmitterTable, PhotonRng};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// sRGB byte → linear, from IEC 61966-2-1 in f64 (independent of detp's table).
fn srgb_to_linear(byte: u8) -> f64 {
    let c = f64::from(byte) / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn linear_to_srgb(x: f64) -> u8 {
    let c = if x <= 0.0031308 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    };
    (c * 255.0).round().clamp(0.0, 255.0) as u8
}

fn png_data_uri(width: u32, height: u32, rgba: &[[u8; 4]]) -> String {
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, width, height);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().unwrap();
        writer.write_image_data(rgba.as_flattened()).unwrap();
    }
    format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    )
}

fn f32_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Adds `bytes` as a new buffer with one view and returns the view's index.
fn add_view(doc: &mut Value, bytes: &[u8]) -> usize {
    let buffers = doc["buffers"].as_array_mut().unwrap();
    buffers.push(json!({
        "byteLength": bytes.len(),
        "uri": format!("data:application/octet-stream;base64,{}",
            base64::engine::general_purpose::STANDARD.encode(bytes)),
    }));
    let buffer = buffers.len() - 1;
    let views = doc["bufferViews"].as_array_mut().unwrap();
    views.push(json!({"buffer": buffer, "byteOffset": 0, "byteLength": bytes.len()}));
    views.len() - 1
}

fn add_accessor(doc: &mut Value, view: usize, count: usize, kind: &str) -> usize {
    let accessors = doc["accessors"].as_array_mut().unwrap();
    accessors
        .push(json!({"bufferView": view, "componentType": 5126, "count": count, "type": kind}));
    accessors.len() - 1
}

fn write_json(dir: &Path, name: &str, doc: &Value) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_string_pretty(doc).unwrap()).unwrap();
    path
}

#[test]
fn a_textured_cornell_box_gives_the_irradiance_of_its_factor_twin() {
    let dir = tempfile::tempdir().unwrap();
    let original: Value =
        serde_json::from_str(&std::fs::read_to_string(common::cornell_path()).unwrap()).unwrap();
    // A 2 × 2 atlas of the four materials' colours, as exporters bake them (sRGB bytes).
    let materials = original["materials"].as_array().unwrap().clone();
    assert_eq!(materials.len(), 4);
    let atlas: Vec<[u8; 4]> = materials
        .iter()
        .map(|m| {
            let f = &m["pbrMetallicRoughness"]["baseColorFactor"];
            let c = |i: usize| linear_to_srgb(f[i].as_f64().unwrap());
            [c(0), c(1), c(2), 255]
        })
        .collect();
    let light = materials
        .iter()
        .position(|m| m.get("emissiveFactor").is_some())
        .unwrap();
    let e = &materials[light]["emissiveFactor"];
    let peak = (0..3).map(|i| e[i].as_f64().unwrap()).fold(0.0, f64::max);
    let emissive: [u8; 4] = std::array::from_fn(|i| {
        if i == 3 {
            255
        } else {
            linear_to_srgb(e[i].as_f64().unwrap() / peak)
        }
    });

    // The twin: factors set to what the texels decode to.
    let mut twin = original.clone();
    for (m, texel) in twin["materials"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .zip(&atlas)
    {
        m["pbrMetallicRoughness"]["baseColorFactor"] = json!([
            srgb_to_linear(texel[0]),
            srgb_to_linear(texel[1]),
            srgb_to_linear(texel[2]),
            1.0
        ]);
    }
    twin["materials"][light]["emissiveFactor"] = json!((0..3)
        .map(|i| peak * srgb_to_linear(emissive[i]))
        .collect::<Vec<_>>());

    // The textured box: white factors, each primitive's UVs at its material's texel centre.
    let mut textured = original.clone();
    textured["images"] = json!([
        {"uri": png_data_uri(2, 2, &atlas)},
        {"uri": png_data_uri(1, 1, &[emissive])},
    ]);
    textured["textures"] = json!([{"source": 0}, {"source": 1}]);
    for (i, m) in textured["materials"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .enumerate()
    {
        m["pbrMetallicRoughness"]["baseColorFactor"] = json!([1.0, 1.0, 1.0, 1.0]);
        m["pbrMetallicRoughness"]["baseColorTexture"] = json!({"index": 0});
        if i == light {
            m["emissiveFactor"] = json!([peak, peak, peak]);
            m["emissiveTexture"] = json!({"index": 1});
        }
    }
    let meshes = textured["meshes"].as_array().unwrap().len();
    for mesh in 0..meshes {
        let primitives = textured["meshes"][mesh]["primitives"]
            .as_array()
            .unwrap()
            .len();
        for p in 0..primitives {
            let primitive = textured["meshes"][mesh]["primitives"][p].clone();
            let material = primitive["material"].as_u64().unwrap() as usize;
            let position = primitive["attributes"]["POSITION"].as_u64().unwrap() as usize;
            let count = textured["accessors"][position]["count"].as_u64().unwrap() as usize;
            let uv = [
                0.25 + 0.5 * (material % 2) as f32,
                0.25 + 0.5 * (material / 2) as f32,
            ];
            let view = add_view(&mut textured, &f32_bytes(&uv.repeat(count)));
            let accessor = add_accessor(&mut textured, view, count, "VEC2");
            textured["meshes"][mesh]["primitives"][p]["attributes"]["TEXCOORD_0"] = json!(accessor);
        }
    }
    let textured_path = write_json(dir.path(), "textured.gltf", &textured);
    let twin_path = write_json(dir.path(), "twin.gltf", &twin);

    let info = detp_ok(&["info", textured_path.to_str().unwrap()]);
    let info = String::from_utf8_lossy(&info.stdout);
    assert!(info.contains("base colour texture"), "{info}");
    assert!(info.contains("2 images decoded"), "{info}");
    // The same power: the light's texture is uniform.
    let (a, b) = (load_scene(&textured_path), load_scene(&twin_path));
    let (pa, pb) = (a.total_power(), b.total_power());
    assert!(
        (pa - pb).abs().max_element() <= 1e-4 * pb.max_element(),
        "{pa} vs {pb}"
    );

    let run = |scene: &Path, out: &str| {
        let out = dir.path().join(out);
        detp_ok(&[
            "irradiance",
            scene.to_str().unwrap(),
            "--samples",
            "200",
            "--photons",
            "2e5",
            "--seed",
            "3",
            "--out",
            out.to_str().unwrap(),
        ]);
        common::irradiance_rows(&out)
    };
    let (textured_rows, twin_rows) = (run(&textured_path, "t.csv"), run(&twin_path, "f.csv"));
    assert_eq!(textured_rows.len(), 200);
    let (mut sum_t, mut sum_f) = (0.0, 0.0);
    for (t, f) in textured_rows.iter().zip(&twin_rows) {
        assert_eq!(&t[..6], &f[..6], "the same points");
        for c in 0..3 {
            let se = t[9 + c].hypot(f[9 + c]);
            assert!(
                (t[6 + c] - f[6 + c]).abs() <= 4.0 * se + 1e-9 * f[6 + c].abs(),
                "point {:?} channel {c}: textured {} vs factors {} (se {se})",
                &t[..3],
                t[6 + c],
                f[6 + c]
            );
            sum_t += t[6 + c];
            sum_f += f[6 + c];
        }
    }
    assert!(
        (sum_t / sum_f - 1.0).abs() < 0.005,
        "total {sum_t} vs {sum_f}"
    );
}

/// A 1 m × 1 m quad at height `y` facing down (-y) with corners' UVs spanning [0, 1]², as
/// positions, normals, texcoords and indices.
fn quad(y: f32, half: f32, down: bool) -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<u32>) {
    let positions = vec![
        -half, y, -half, half, y, -half, half, y, half, -half, y, half,
    ];
    let n = if down { -1.0 } else { 1.0 };
    let normals = [0.0, n, 0.0].repeat(4);
    let texcoords = vec![0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0];
    // Counter-clockwise seen from the side the normal points to.
    let indices = if down {
        vec![0, 1, 2, 0, 2, 3]
    } else {
        vec![0, 2, 1, 0, 3, 2]
    };
    (positions, normals, texcoords, indices)
}

/// A glTF with quads (y, half size, facing down, material) and the given materials,
/// images and lights.
fn scene_of_quads(
    quads: &[(f32, f32, bool, usize)],
    materials: Value,
    images: Value,
    lights: Value,
) -> Value {
    let mut doc = json!({
        "asset": {"version": "2.0"},
        "buffers": [], "bufferViews": [], "accessors": [], "meshes": [],
        "materials": materials,
        "scene": 0, "scenes": [{"nodes": []}], "nodes": [],
    });
    for &(y, half, down, material) in quads {
        let (p, n, t, i) = quad(y, half, down);
        let pv = add_view(&mut doc, &f32_bytes(&p));
        let pa = add_accessor(&mut doc, pv, 4, "VEC3");
        doc["accessors"][pa]["min"] = json!([-half, y, -half]);
        doc["accessors"][pa]["max"] = json!([half, y, half]);
        let nv = add_view(&mut doc, &f32_bytes(&n));
        let na = add_accessor(&mut doc, nv, 4, "VEC3");
        let tv = add_view(&mut doc, &f32_bytes(&t));
        let ta = add_accessor(&mut doc, tv, 4, "VEC2");
        let iv = add_view(
            &mut doc,
            &i.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<_>>(),
        );
        let accessors = doc["accessors"].as_array_mut().unwrap();
        accessors
            .push(json!({"bufferView": iv, "componentType": 5125, "count": 6, "type": "SCALAR"}));
        let ia = accessors.len() - 1;
        let meshes = doc["meshes"].as_array_mut().unwrap();
        meshes.push(
            json!({"primitives": [{"attributes": {"POSITION": pa, "NORMAL": na, "TEXCOORD_0": ta},
            "indices": ia, "material": material}]}),
        );
        let mesh = meshes.len() - 1;
        doc["nodes"]
            .as_array_mut()
            .unwrap()
            .push(json!({"mesh": mesh}));
        let node = doc["nodes"].as_array().unwrap().len() - 1;
        doc["scenes"][0]["nodes"]
            .as_array_mut()
            .unwrap()
            .push(json!(node));
    }
    if let Some(images) = images.as_array() {
        if !images.is_empty() {
            doc["images"] = images.clone().into();
            doc["samplers"] = json!([{"magFilter": 9728, "minFilter": 9728}]);
            doc["textures"] = json!((0..images.len())
                .map(|i| json!({"source": i, "sampler": 0}))
                .collect::<Vec<_>>());
        }
    }
    if let Some(lights) = lights.as_array() {
        if !lights.is_empty() {
            doc["extensionsUsed"] = json!(["KHR_lights_punctual"]);
            doc["extensions"] = json!({"KHR_lights_punctual": {"lights": lights}});
            // The light's node points it straight down: -Z turned onto -Y.
            let s = std::f32::consts::FRAC_1_SQRT_2;
            doc["nodes"].as_array_mut().unwrap().push(json!({
                "rotation": [-s, 0.0, 0.0, s], "translation": [0.0, 3.0, 0.0],
                "extensions": {"KHR_lights_punctual": {"light": 0}}}));
            let node = doc["nodes"].as_array().unwrap().len() - 1;
            doc["scenes"][0]["nodes"]
                .as_array_mut()
                .unwrap()
                .push(json!(node));
        }
    }
    doc
}

#[test]
fn photons_leave_an_emissive_texture_by_texel_power() {
    let dir = tempfile::tempdir().unwrap();
    // A 1 m² emitter facing down, its texture black on the half u < 0.5, white on the other.
    let radiance = 10.0;
    let doc = scene_of_quads(
        &[(1.0, 0.5, true, 0)],
        json!([{"name": "panel", "emissiveFactor": [1.0, 1.0, 1.0],
            "emissiveTexture": {"index": 0},
            "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": radiance}},
            "pbrMetallicRoughness": {"baseColorFactor": [0.0, 0.0, 0.0, 1.0]}}]),
        json!([{"uri": png_data_uri(2, 1, &[[0, 0, 0, 255], [255, 255, 255, 255]])}]),
        json!([]),
    );
    let mut doc = doc;
    doc["extensionsUsed"] = json!(["KHR_materials_emissive_strength"]);
    let path = write_json(dir.path(), "panel.gltf", &doc);
    let scene = load_scene(&path);
    // π·L·A over the white half only.
    let truth = std::f64::consts::PI * radiance * 0.5;
    let power = f64::from(scene.total_power().x);
    assert!(
        (power / truth - 1.0).abs() < 0.01,
        "power {power} W, truth {truth} W"
    );

    let table = EmitterTable::new(&scene);
    let count = 100_000u64;
    let (mut emitted, mut from_black) = (0.0f64, 0u64);
    for i in 0..count {
        let mut rng = PhotonRng::for_photon(9, i);
        let photon = table.emit(&scene, i, count, &mut rng).unwrap();
        emitted += f64::from(photon.power.x);
        // Texture u runs with x from −0.5 to 0.5: the black half is x < 0 (in the frame,
        // whose origin is the quad's centre).
        if photon.origin.x < 0.0 {
            from_black += 1;
            assert_eq!(
                photon.power.x, 0.0,
                "a photon from the black half carries nothing"
            );
        }
    }
    assert!(
        (emitted / truth - 1.0).abs() < 0.01,
        "emitted {emitted} W vs {truth} W"
    );
    // Only cells that straddle the edge send photons from the black side (3 % here, at
    // 16 cells a side); uniform emission would send half.
    assert!(
        (from_black as f64) < 0.05 * count as f64,
        "{from_black} of {count} photons left the black half"
    );
}

/// A black floor (4 m × 4 m at y = 0) under a black 1 m card at y = 1, lit straight down by
/// a 100 W/m² directional light; the card's material is `card`.
fn card_scene(dir: &Path, name: &str, card: Value, images: Value) -> PathBuf {
    let doc = scene_of_quads(
        &[(0.0, 2.0, false, 0), (1.0, 0.5, true, 1)],
        json!([{"name": "floor", "pbrMetallicRoughness": {"baseColorFactor": [0.0, 0.0, 0.0, 1.0]}}, card]),
        images,
        json!([{"type": "directional", "intensity": 100.0}]),
    );
    write_json(dir, name, &doc)
}

fn floor_points(dir: &Path, at: &[(f64, f64)]) -> PathBuf {
    let path = dir.join("floor.csv");
    let mut text = String::from("x,y,z,nx,ny,nz\n");
    for (x, z) in at {
        text += &format!("{x},0,{z},0,1,0\n");
    }
    std::fs::write(&path, text).unwrap();
    path
}

fn irradiance(dir: &Path, scene: &Path, points: &Path, extra: &[&str]) -> Vec<Vec<f64>> {
    let out = dir.join("out.csv");
    let mut args = vec![
        "irradiance",
        scene.to_str().unwrap(),
        "--points",
        points.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    detp_ok(&args);
    common::irradiance_rows(&out)
}

#[test]
fn a_masked_leaf_card_lets_the_sun_through_its_holes() {
    let dir = tempfile::tempdir().unwrap();
    // 8 × 8 checker of alpha 255 / 0, nearest: holes where (i + j) is odd.
    let texels: Vec<[u8; 4]> = (0..64)
        .map(|k| {
            let (i, j) = (k % 8, k / 8);
            [0, 0, 0, if (i + j) % 2 == 0 { 255 } else { 0 }]
        })
        .collect();
    let card = json!({"name": "leaf", "alphaMode": "MASK", "alphaCutoff": 0.5, "doubleSided": true,
        "pbrMetallicRoughness": {"baseColorFactor": [0.0, 0.0, 0.0, 1.0], "baseColorTexture": {"index": 0}}});
    let scene = card_scene(
        dir.path(),
        "leaf.gltf",
        card,
        json!([{"uri": png_data_uri(8, 8, &texels)}]),
    );
    // Texel (i, j) spans x ∈ −0.5 + [i, i+1]/8 (u = x + 0.5) and z likewise (v = z + 0.5).
    let centre = |i: usize| -0.5 + (i as f64 + 0.5) / 8.0;
    let mut at = Vec::new();
    let mut open = Vec::new();
    for (i, j) in [
        (0, 0),
        (1, 0),
        (3, 4),
        (4, 4),
        (6, 1),
        (7, 7),
        (2, 5),
        (5, 2),
    ] {
        at.push((centre(i), centre(j)));
        open.push((i + j) % 2 == 1);
    }
    at.push((1.5, 1.5));
    open.push(true);
    let points = floor_points(dir.path(), &at);
    // Shadow rays: the sun's full 100 W/m² under a hole, none under a leaf texel.
    let rows = irradiance(dir.path(), &scene, &points, &["--photons", "2e4"]);
    for (row, &is_open) in rows.iter().zip(&open) {
        let expected = if is_open { 100.0 } else { 0.0 };
        assert!(
            (row[6] - expected).abs() < 1e-3,
            "at {:?}: {} W/m², expected {expected}",
            &row[..3],
            row[6]
        );
    }
    // DETP alone: a disc of radius 0.2 m under the card's middle sees half the sun (the
    // checker's open fraction over a disc spanning many texels, by quadrature below).
    let middle = floor_points(dir.path(), &[(0.0, 0.0), (0.1, -0.07), (-0.12, 0.05)]);
    let rows = irradiance(
        dir.path(),
        &scene,
        &middle,
        &[
            "--direct",
            "detp",
            "--radius",
            "0.2",
            "--photons",
            "4e5",
            "--seed",
            "5",
        ],
    );
    for row in rows {
        let (x, z) = (row[0], row[2]);
        let fraction = open_fraction(x, z, 0.2, |u, v| {
            let (i, j) = (
                ((u + 0.5) * 8.0).floor() as i64,
                ((v + 0.5) * 8.0).floor() as i64,
            );
            (i + j) % 2 != 0
        });
        let expected = 100.0 * fraction;
        assert!(
            (row[6] - expected).abs() <= 4.0 * row[9] + 0.01 * expected,
            "at ({x}, {z}): {} ± {} W/m², expected {expected}",
            row[6],
            row[9]
        );
    }
}

/// Fraction of the disc of radius `d` at (x, z) whose vertical line meets no leaf, by a
/// 400 × 400 midpoint rule.
fn open_fraction(x: f64, z: f64, d: f64, open: impl Fn(f64, f64) -> bool) -> f64 {
    let n = 400;
    let (mut inside, mut through) = (0u32, 0u32);
    for a in 0..n {
        for b in 0..n {
            let dx = (2.0 * (a as f64 + 0.5) / n as f64 - 1.0) * d;
            let dz = (2.0 * (b as f64 + 0.5) / n as f64 - 1.0) * d;
            if dx * dx + dz * dz > d * d {
                continue;
            }
            inside += 1;
            if open(x + dx, z + dz) {
                through += 1;
            }
        }
    }
    f64::from(through) / f64::from(inside)
}

#[test]
fn a_blended_card_lets_through_one_minus_its_alpha() {
    let dir = tempfile::tempdir().unwrap();
    let card = json!({"name": "veil", "alphaMode": "BLEND", "doubleSided": true,
        "pbrMetallicRoughness": {"baseColorFactor": [0.0, 0.0, 0.0, 0.3]}});
    let scene = card_scene(dir.path(), "veil.gltf", card, json!([]));
    let points = floor_points(dir.path(), &[(0.0, 0.0), (0.2, 0.1), (-0.3, 0.25)]);
    // 70 % of the sun under the veil, by shadow rays (sampled in rounds, with an error)…
    let rows = irradiance(dir.path(), &scene, &points, &["--photons", "2e4"]);
    for row in &rows {
        assert!(
            (row[6] - 70.0).abs() <= 4.0 * row[9] && row[9] < 5.0,
            "shadow rays at {:?}: {} ± {} W/m²",
            &row[..3],
            row[6],
            row[9]
        );
    }
    // …and by DETP's photons, each passing with probability 0.7.
    let rows = irradiance(
        dir.path(),
        &scene,
        &points,
        &["--direct", "detp", "--radius", "0.15", "--photons", "4e5"],
    );
    for row in &rows {
        assert!(
            (row[6] - 70.0).abs() <= 4.0 * row[9],
            "DETP at {:?}: {} ± {} W/m²",
            &row[..3],
            row[6],
            row[9]
        );
    }
}

#[test]
fn a_render_shows_texture_detail_over_smooth_irradiance() {
    let dir = tempfile::tempdir().unwrap();
    // A 2 m floor under a straight-down 100 W/m² sun, its texture grey (sRGB 128) on the
    // half u < 0.5 and white on the other (nearest): the irradiance is 100 W/m² everywhere,
    // so each pixel that sees the floor shows 100·ρ/π W/(m²·sr) by its texel alone — even
    // when DETP ran at the 4 vertices only. The background reads 0.
    let doc = scene_of_quads(
        &[(0.0, 1.0, false, 0)],
        json!([{"name": "floor", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]),
        json!([{"uri": png_data_uri(2, 1, &[[128, 128, 128, 255], [255, 255, 255, 255]])}]),
        json!([{"type": "directional", "intensity": 100.0}]),
    );
    let scene = write_json(dir.path(), "floor.gltf", &doc);
    let grey = 100.0 * srgb_to_linear(128) as f32 / std::f32::consts::PI;
    for at_pixels in [false, true] {
        let out = dir.path().join("floor.exr");
        let mut args = vec![
            "render",
            scene.to_str().unwrap(),
            "--width",
            "48",
            "--height",
            "48",
            "--photons",
            "1e4",
            "--out",
            out.to_str().unwrap(),
        ];
        if at_pixels {
            args.push("--at-pixels");
        }
        detp_ok(&args);
        let image = common::exr_reader::read(&std::fs::read(&out).unwrap());
        let lit = 100.0 / std::f32::consts::PI;
        let (mut dark, mut bright, mut floor) = (0, 0, 0);
        for &r in &image.channels["R"] {
            if r == 0.0 {
                continue;
            }
            floor += 1;
            if (r - grey).abs() < 1e-2 * grey {
                dark += 1;
            } else if (r - lit).abs() < 1e-2 * lit {
                bright += 1;
            }
        }
        // Edge pixels average both texels (a box filter over their samples).
        let seen = dark + bright;
        assert!(
            seen * 10 > floor * 9 && floor > 100,
            "at pixels {at_pixels}: {dark} grey and {bright} white of {floor} floor pixels"
        );
        assert!(
            dark > seen / 4 && bright > seen / 4,
            "at pixels {at_pixels}: {dark} dark, {bright} bright"
        );
    }
}

#[test]
fn a_jpeg_base_colour_texture_is_decoded_too() {
    let dir = tempfile::tempdir().unwrap();
    // A uniform sRGB 200 grey as a JPEG (quality 100: the decoded texels stay within 2 of
    // 200), on a floor under a straight-down 100 W/m² sun: every floor pixel of the render
    // shows 100·ρ/π with ρ the decoded grey.
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 100)
        .encode(&[200u8; 8 * 8 * 3], 8, 8, image::ExtendedColorType::Rgb8)
        .unwrap();
    let uri = format!(
        "data:image/jpeg;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&jpeg)
    );
    let doc = scene_of_quads(
        &[(0.0, 1.0, false, 0)],
        json!([{"name": "floor", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]),
        json!([{ "uri": uri }]),
        json!([{"type": "directional", "intensity": 100.0}]),
    );
    let scene = write_json(dir.path(), "jpeg.gltf", &doc);
    let out = dir.path().join("jpeg.exr");
    detp_ok(&[
        "render",
        scene.to_str().unwrap(),
        "--width",
        "24",
        "--height",
        "24",
        "--photons",
        "1e4",
        "--out",
        out.to_str().unwrap(),
    ]);
    let image = common::exr_reader::read(&std::fs::read(&out).unwrap());
    let (low, high) = (
        100.0 * srgb_to_linear(198) as f32 / std::f32::consts::PI,
        100.0 * srgb_to_linear(202) as f32 / std::f32::consts::PI,
    );
    let floor: Vec<f32> = image.channels["G"]
        .iter()
        .copied()
        .filter(|&g| g > 0.0)
        .collect();
    assert!(floor.len() > 100, "{} floor pixels", floor.len());
    assert!(
        floor.iter().all(|&g| (low..=high).contains(&g)),
        "floor radiance outside [{low}, {high}]: {:?}",
        floor.iter().find(|&&g| !(low..=high).contains(&g))
    );
}
