//! `detp irradiance --vertices --out lit.glb`: the scene written back with per-vertex
//! irradiance, read with the `gltf` crate and checked against the CSV of the same run and
//! the radiosity formula; and `--refine`, checked against geometry computed by hand.

mod common;

use common::{detp, detp_ok, load_scene, material, point_light, square, write};
use detp::output::gltf_writer::{GltfDocument, MaterialData, MeshData};
use glam::{DVec3, Vec3};
use std::path::Path;

/// A grey floor, a red wall and a dim emissive tile under a point light, far from the origin
/// when `offset` is large.
fn room(dir: &Path, offset: Vec3) -> String {
    let mut floor = square("floor", 0.0, 1.0, 0, 1.0);
    let mut tile = square("tile", 0.01, 0.2, 2, 1.0);
    let wall = MeshData {
        name: "wall".into(),
        positions: vec![
            Vec3::new(-0.5, 0.0, -0.5),
            Vec3::new(0.5, 0.0, -0.5),
            Vec3::new(0.5, 1.0, -0.5),
            Vec3::new(-0.5, 1.0, -0.5),
        ],
        // Front towards +Z.
        indices: vec![0, 1, 2, 0, 2, 3],
        material: 1,
        ..MeshData::default()
    };
    let mut meshes = vec![wall];
    for p in floor.positions.iter_mut().chain(tile.positions.iter_mut()) {
        p.x += 0.2;
    }
    meshes.push(floor);
    meshes.push(tile);
    for m in &mut meshes {
        for p in &mut m.positions {
            *p += offset;
        }
    }
    let mut red = material("red", 0.0);
    red.base_color = Vec3::new(0.7, 0.1, 0.1);
    let doc = GltfDocument {
        meshes,
        materials: vec![
            material("grey", 0.6),
            red,
            MaterialData {
                name: "tile".into(),
                base_color: Vec3::splat(0.3),
                emission: Vec3::new(0.05, 0.04, 0.03),
                ..MaterialData::default()
            },
        ],
        lights: vec![point_light(offset + Vec3::new(0.1, 0.8, 0.2), 1.5)],
        ..GltfDocument::default()
    };
    write(dir, "room.gltf", &doc).display().to_string()
}

/// The JSON chunk of a GLB.
fn glb_json(bytes: &[u8]) -> serde_json::Value {
    let length = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    serde_json::from_slice(&bytes[20..20 + length]).unwrap()
}

struct LitVertex {
    world: DVec3,
    irradiance: [f32; 3],
    colour: [f32; 3],
    material: usize,
}

/// Every vertex of every primitive, read through the `gltf` crate.
fn lit_vertices(bytes: &[u8]) -> Vec<LitVertex> {
    let gltf = gltf::Gltf::from_slice(bytes).expect("a valid glTF");
    let blob = gltf.blob.as_deref().expect("GLB binary chunk");
    // The root's translation in full precision, from the JSON (the crate gives f32).
    let json = glb_json(bytes);
    let root = json["scenes"][0]["nodes"][0].as_u64().unwrap() as usize;
    let translation = match json["nodes"][root]["translation"].as_array() {
        Some(t) => DVec3::new(
            t[0].as_f64().unwrap(),
            t[1].as_f64().unwrap(),
            t[2].as_f64().unwrap(),
        ),
        None => DVec3::ZERO,
    };
    let mut out = Vec::new();
    for mesh in gltf.meshes() {
        for primitive in mesh.primitives() {
            let reader = primitive.reader(|_| Some(blob));
            let positions: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
            let colours: Vec<[f32; 3]> = reader.read_colors(0).unwrap().into_rgb_f32().collect();
            let accessor = primitive
                .get(&gltf::Semantic::Extras("IRRADIANCE".into()))
                .expect("_IRRADIANCE");
            let irradiance: Vec<[f32; 3]> =
                gltf::accessor::Iter::<[f32; 3]>::new(accessor, |_| Some(blob))
                    .unwrap()
                    .collect();
            assert_eq!(positions.len(), irradiance.len());
            for ((p, e), c) in positions.iter().zip(&irradiance).zip(&colours) {
                out.push(LitVertex {
                    world: translation + Vec3::from(*p).as_dvec3(),
                    irradiance: *e,
                    colour: *c,
                    material: primitive.material().index().unwrap(),
                });
            }
        }
    }
    out
}

#[test]
fn the_lit_glb_carries_the_irradiance_and_radiosity_of_every_vertex() {
    let dir = tempfile::tempdir().unwrap();
    let scene = room(dir.path(), Vec3::ZERO);
    let glb = dir.path().join("lit.glb");
    let csv = dir.path().join("lit.csv");
    detp_ok(&[
        "irradiance",
        &scene,
        "--vertices",
        "--photons",
        "2e5",
        "--out",
        glb.to_str().unwrap(),
        "--out",
        csv.to_str().unwrap(),
    ]);
    let bytes = std::fs::read(&glb).unwrap();
    let json = glb_json(&bytes);
    assert!(json["extensionsUsed"]
        .as_array()
        .unwrap()
        .contains(&serde_json::json!("KHR_materials_unlit")));
    let vertices = lit_vertices(&bytes);
    let rows = common::irradiance_rows(&csv);
    // Every CSV point is a vertex of the lit mesh with the same irradiance, and every lit
    // vertex is a CSV point (vertices shared by two materials appear once per material).
    let scene_model = load_scene(Path::new(&scene));
    assert_eq!(rows.len(), scene_model.positions.len());
    for v in &vertices {
        let row = rows
            .iter()
            .find(|r| (DVec3::new(r[0], r[1], r[2]) - v.world).length() < 1e-6)
            .expect("a CSV point at the vertex");
        for ch in 0..3 {
            assert_eq!(v.irradiance[ch], row[6 + ch] as f32);
        }
    }
    // COLOR_0 = min(1, exposure·(Le + ρE/π)), with the exposure and ρ the file states.
    let color_accessor = json["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"]
        .as_u64()
        .unwrap() as usize;
    let extras = &json["accessors"][color_accessor]["extras"];
    let exposure = extras["exposure"].as_f64().unwrap() as f32;
    assert!(exposure > 0.0);
    let irradiance_accessor = json["meshes"][0]["primitives"][0]["attributes"]["_IRRADIANCE"]
        .as_u64()
        .unwrap() as usize;
    assert_eq!(
        json["accessors"][irradiance_accessor]["extras"]["units"],
        "W/m^2"
    );
    let mut clipped = 0;
    for v in &vertices {
        let m = &json["materials"][v.material];
        assert_eq!(
            m["extensions"]["KHR_materials_unlit"],
            serde_json::json!({})
        );
        assert_eq!(
            m["pbrMetallicRoughness"]["baseColorFactor"],
            serde_json::json!([1.0, 1.0, 1.0, 1.0])
        );
        for ch in 0..3 {
            let albedo = m["extras"]["albedo"][ch].as_f64().unwrap() as f32;
            let emission = m["extras"]["emission"][ch].as_f64().unwrap() as f32;
            let radiosity = emission + albedo * v.irradiance[ch] / std::f32::consts::PI;
            let expected = (exposure * radiosity).min(1.0);
            clipped += usize::from(expected == 1.0);
            assert!(
                (v.colour[ch] - expected).abs() <= 1e-5,
                "COLOR_0 {} vs {expected}",
                v.colour[ch]
            );
        }
    }
    // The exposure puts the 99th percentile of the lit surfaces at 1: few values clip.
    assert!(clipped < vertices.len() * 3 / 10, "{clipped} clipped");
    // detp reads its own output back (unlit is used, not required).
    detp_ok(&["info", glb.to_str().unwrap()]);
}

#[test]
fn a_scene_far_from_the_origin_keeps_its_place_through_a_root_translation() {
    let dir = tempfile::tempdir().unwrap();
    let offset = Vec3::new(1.0e5, 2.0e4, -3.0e5);
    let scene = room(dir.path(), offset);
    let glb = dir.path().join("far.glb");
    let csv = dir.path().join("far.csv");
    detp_ok(&[
        "irradiance",
        &scene,
        "--vertices",
        "--photons",
        "2e4",
        "--out",
        glb.to_str().unwrap(),
        "--out",
        csv.to_str().unwrap(),
    ]);
    let vertices = lit_vertices(&std::fs::read(&glb).unwrap());
    let model = load_scene(Path::new(&scene));
    assert!(model.origin.length() > 1e5);
    for v in &vertices {
        // Small f32 positions under an f64 translation: the scene model's world positions
        // exactly, where f32 world coordinates would be off by millimetres.
        let nearest = model
            .positions
            .iter()
            .map(|p| (p.as_dvec3() + model.origin - v.world).length())
            .fold(f64::INFINITY, f64::min);
        assert!(
            nearest < 1e-9,
            "vertex {:?} is {nearest} m from every vertex",
            v.world
        );
    }
}

#[test]
fn lit_gltf_needs_vertices_and_outputs_need_a_known_extension() {
    let dir = tempfile::tempdir().unwrap();
    let scene = room(dir.path(), Vec3::ZERO);
    let glb = dir.path().join("x.glb");
    let run = detp(&[
        "irradiance",
        &scene,
        "--samples",
        "10",
        "--out",
        glb.to_str().unwrap(),
    ]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("--vertices"));
    let txt = dir.path().join("x.txt");
    let run = detp(&[
        "irradiance",
        &scene,
        "--vertices",
        "--out",
        txt.to_str().unwrap(),
    ]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("x.txt"));
    let run = detp(&[
        "irradiance",
        &scene,
        "--samples",
        "10",
        "--refine",
        "1%",
        "--out",
        dir.path().join("x.csv").to_str().unwrap(),
    ]);
    assert_eq!(run.status.code(), Some(2));
    assert!(!glb.exists() && !txt.exists());
}

#[test]
fn refining_cuts_every_edge_below_the_length_and_keeps_the_surface() {
    let dir = tempfile::tempdir().unwrap();
    let scene = load_scene(Path::new(&room(dir.path(), Vec3::ZERO)));
    let length = 0.25;
    let refined = scene.refined(length);
    let area = |s: &detp::scene::Scene| -> f64 {
        (0..s.triangles.len() as u32)
            .map(|t| f64::from(s.triangle_area_normal(t).0))
            .sum()
    };
    assert!((area(&refined) / area(&scene) - 1.0).abs() < 1e-5);
    for t in 0..refined.triangles.len() as u32 {
        let [a, b, c] = refined.triangle_vertices(t);
        for e in [b - a, c - b, a - c] {
            assert!(e.length() <= length * 1.0001, "edge {}", e.length());
        }
        // Same winding as the triangle it came from: normals agree with the material's
        // original faces (floor and tile +Y, wall +Z).
        let n = refined.triangle_area_normal(t).1;
        assert!(n.y > 0.999 || n.z > 0.999, "normal {n}");
    }
    // Each 1 m quad: diagonal √2 m → n = ⌈√2/0.25⌉ = 6 cuts, (n+1)² shared vertices and
    // 2n² triangles; the 0.2 m tile stays as it is (n = 2: 9 vertices, 8 triangles).
    assert_eq!(refined.positions.len(), 49 + 49 + 9);
    assert_eq!(refined.triangles.len(), 72 + 72 + 8);
    // Corner vertices keep their indices, so they keep their points.
    assert_eq!(
        &refined.positions[..scene.positions.len()],
        &scene.positions[..]
    );
}

#[test]
fn refined_vertices_share_the_photons_of_the_scene_as_it_is() {
    let dir = tempfile::tempdir().unwrap();
    let scene = room(dir.path(), Vec3::ZERO);
    let plain = dir.path().join("plain.csv");
    let fine = dir.path().join("fine.csv");
    let fine_glb = dir.path().join("fine.glb");
    let flags = [
        "--photons",
        "1e5",
        "--radius",
        "0.05",
        "--method",
        "disc-embree",
    ];
    let mut a = vec![
        "irradiance",
        scene.as_str(),
        "--vertices",
        "--out",
        plain.to_str().unwrap(),
    ];
    a.extend(flags);
    detp_ok(&a);
    let mut b = vec![
        "irradiance",
        scene.as_str(),
        "--vertices",
        "--refine",
        "0.25",
        "--out",
        fine.to_str().unwrap(),
        "--out",
        fine_glb.to_str().unwrap(),
    ];
    b.extend(flags);
    detp_ok(&b);
    let (plain, fine) = (
        common::irradiance_rows(&plain),
        common::irradiance_rows(&fine),
    );
    assert_eq!(fine.len(), 107);
    // The original vertices come first and see exactly the same photons.
    assert_eq!(&fine[..plain.len()], &plain[..]);
    assert_eq!(lit_vertices(&std::fs::read(&fine_glb).unwrap()).len(), 107);
}

#[test]
fn a_double_sided_surface_shows_each_side_its_own_light() {
    let dir = tempfile::tempdir().unwrap();
    // A double-sided square between a bright light above and a dim one below.
    let mut leaf = material("leaf", 0.5);
    leaf.double_sided = true;
    let doc = GltfDocument {
        meshes: vec![square("leaf", 0.0, 1.0, 0, 1.0)],
        materials: vec![leaf],
        lights: vec![
            point_light(Vec3::new(0.1, 0.6, 0.0), 2.0),
            point_light(Vec3::new(-0.1, -0.6, 0.1), 0.5),
        ],
        ..GltfDocument::default()
    };
    let scene = write(dir.path(), "leaf.gltf", &doc).display().to_string();
    let glb = dir.path().join("leaf.glb");
    let flags = [
        "--photons",
        "1e5",
        "--radius",
        "0.1",
        "--method",
        "disc-embree",
    ];
    let mut args = vec![
        "irradiance",
        scene.as_str(),
        "--vertices",
        "--out",
        glb.to_str().unwrap(),
    ];
    args.extend(flags);
    detp_ok(&args);

    // The back side independently: the same vertices as --points with flipped normals.
    let model = load_scene(Path::new(&scene));
    let mut points = String::from("x,y,z,nx,ny,nz\n");
    for (p, n) in model.positions.iter().zip(&model.normals) {
        let w = p.as_dvec3() + model.origin;
        points.push_str(&format!(
            "{},{},{},{},{},{}\n",
            w.x, w.y, w.z, -n.x, -n.y, -n.z
        ));
    }
    let points_file = dir.path().join("back-points.csv");
    std::fs::write(&points_file, points).unwrap();
    let back_csv = dir.path().join("back.csv");
    let mut args = vec![
        "irradiance",
        scene.as_str(),
        "--points",
        points_file.to_str().unwrap(),
        "--out",
        back_csv.to_str().unwrap(),
    ];
    args.extend(flags);
    detp_ok(&args);
    let back_rows = common::irradiance_rows(&back_csv);

    let bytes = std::fs::read(&glb).unwrap();
    let json = glb_json(&bytes);
    let names: Vec<&str> = json["meshes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["leaf", "leaf (back)"]);
    assert_eq!(
        json["materials"][0]["doubleSided"], false,
        "each face is drawn from its side"
    );
    let gltf = gltf::Gltf::from_slice(&bytes).unwrap();
    let blob = gltf.blob.as_deref().unwrap();
    let mut means = Vec::new();
    for (mesh, back) in gltf.meshes().zip([false, true]) {
        let primitive = mesh.primitives().next().unwrap();
        let reader = primitive.reader(|_| Some(blob));
        let positions: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
        let normals: Vec<[f32; 3]> = reader.read_normals().unwrap().collect();
        let indices: Vec<u32> = reader.read_indices().unwrap().into_u32().collect();
        let accessor = primitive
            .get(&gltf::Semantic::Extras("IRRADIANCE".into()))
            .unwrap();
        let e: Vec<[f32; 3]> = gltf::accessor::Iter::<[f32; 3]>::new(accessor, |_| Some(blob))
            .unwrap()
            .collect();
        // Winding and normals face the side the values belong to.
        for t in indices.chunks(3) {
            let [a, b, c] = [0, 1, 2].map(|k| Vec3::from(positions[t[k] as usize]));
            let facing = (b - a).cross(c - a).y.signum();
            assert_eq!(facing, if back { -1.0 } else { 1.0 });
        }
        assert!(normals
            .iter()
            .all(|n| n[1] == if back { -1.0 } else { 1.0 }));
        if back {
            for (p, value) in positions.iter().zip(&e) {
                let row = back_rows
                    .iter()
                    .find(|r| {
                        (r[0] - f64::from(p[0])).abs() < 1e-6
                            && (r[2] - f64::from(p[2])).abs() < 1e-6
                    })
                    .unwrap();
                assert_eq!(
                    value[0], row[6] as f32,
                    "back irradiance as DETP gives it at flipped discs"
                );
            }
        }
        means.push(e.iter().map(|v| v[0]).sum::<f32>() / e.len() as f32);
    }
    // Four times the intensity, at the same distance, on the front.
    assert!(means[0] > 2.0 * means[1] && means[1] > 0.0, "{means:?}");
}
