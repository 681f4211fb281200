//! Instancing against its baked twin: a forest whose tree mesh many nodes place is stored
//! once and instanced in Embree, and gives the light of the same forest with a copy of the
//! tree per node, at the same points, in a fraction of the BVH memory; instanced hits
//! report world-space normals and the right triangle; per-vertex outputs see every
//! instance's own vertices.

mod common;

use common::{detp_ok, load_scene};
use detp::embree::Device;
use glam::Vec3;
use std::path::{Path, PathBuf};

fn forest(dir: &Path, trees: u64, per_tree: u64, baked: bool) -> PathBuf {
    let path = dir.join(format!("forest-{trees}-{per_tree}-{baked}.glb"));
    let (trees, per_tree) = (trees.to_string(), per_tree.to_string());
    let mut args = vec![
        "scene",
        "forest",
        "--trees",
        &trees,
        "--triangles-per-tree",
        &per_tree,
        "--out",
        path.to_str().unwrap(),
    ];
    if baked {
        args.push("--baked");
    }
    detp_ok(&args);
    path
}

#[test]
fn an_instanced_forest_gives_the_light_of_its_baked_twin() {
    let dir = tempfile::tempdir().unwrap();
    let instanced = forest(dir.path(), 9, 400, false);
    let baked = forest(dir.path(), 9, 400, true);
    let (a, b) = (load_scene(&instanced), load_scene(&baked));
    assert_eq!(a.instanced.len(), 2, "bark and leaves, each one mesh");
    assert!(a.instanced.iter().all(|m| m.transforms.len() == 9));
    assert!(b.instanced.is_empty());
    assert_eq!(a.triangle_count(), b.triangle_count());
    let area = |s: &detp::scene::Scene| -> f64 {
        (0..s.triangle_count() as u32)
            .map(|t| f64::from(s.triangle_area_normal(t).0))
            .sum()
    };
    assert!((area(&a) / area(&b) - 1.0).abs() < 1e-5, "the same surface");
    let info = detp_ok(&["info", instanced.to_str().unwrap()]);
    let info = String::from_utf8_lossy(&info.stdout);
    assert!(info.contains("18 instances of 2 meshes"), "{info}");

    // Points on the baked forest's surfaces (its samples), estimated in both.
    let samples = dir.path().join("samples.csv");
    detp_ok(&[
        "irradiance",
        baked.to_str().unwrap(),
        "--samples",
        "300",
        "--photons",
        "1e4",
        "--out",
        samples.to_str().unwrap(),
    ]);
    let points = dir.path().join("points.csv");
    let mut text = String::from("x,y,z,nx,ny,nz\n");
    for row in common::irradiance_rows(&samples) {
        text += &format!(
            "{},{},{},{},{},{}\n",
            row[0], row[1], row[2], row[3], row[4], row[5]
        );
    }
    std::fs::write(&points, text).unwrap();
    let run = |scene: &Path, seed: &str| {
        let out = dir.path().join(format!("{seed}.csv"));
        detp_ok(&[
            "irradiance",
            scene.to_str().unwrap(),
            "--points",
            points.to_str().unwrap(),
            "--photons",
            "2e5",
            "--seed",
            seed,
            "--out",
            out.to_str().unwrap(),
        ]);
        common::irradiance_rows(&out)
    };
    // Different seeds, so that the agreement is within noise, not shared randomness.
    let (ia, ib) = (run(&instanced, "4"), run(&baked, "5"));
    let mut z2 = Vec::new();
    for (x, y) in ia.iter().zip(&ib) {
        let se = x[9].hypot(y[9]);
        if se > 0.0 {
            z2.push(((x[6] - y[6]) / se).powi(2));
        }
    }
    let mean = z2.iter().sum::<f64>() / z2.len() as f64;
    assert!(z2.len() > 250, "{} points with light", z2.len());
    assert!(
        (0.5..1.6).contains(&mean),
        "mean z² {mean} over {} points",
        z2.len()
    );
}

#[test]
fn instances_share_one_copy_of_the_mesh_in_embree() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = |path: &Path| {
        let scene = load_scene(path);
        let device = Device::new().unwrap();
        let before = device.memory_bytes();
        let bvh = detp::bvh::build(&device, &scene, detp::embree::BuildQuality::Medium).unwrap();
        assert_eq!(bvh.triangle_count(), scene.triangle_count());
        device.memory_bytes() - before
    };
    let instanced = bytes(&forest(dir.path(), 25, 2000, false));
    let baked = bytes(&forest(dir.path(), 25, 2000, true));
    assert!(
        instanced * 5 < baked,
        "instanced BVH {instanced} bytes, baked {baked} bytes"
    );
}

#[test]
fn instanced_hits_are_in_world_space() {
    let dir = tempfile::tempdir().unwrap();
    let path = forest(dir.path(), 4, 200, false);
    let scene = load_scene(&path);
    let bvh = common::bvh(&scene);
    // Rays down onto every tree's crown: each hit's triangle, located through the scene,
    // contains the hit point, and its normal is the world-space geometric normal.
    let mut hits = 0;
    for x in -60..60 {
        for z in -60..60 {
            let origin = Vec3::new(x as f32 * 0.1, 20.0, z as f32 * 0.1);
            let Some(hit) = bvh.intersect(origin, Vec3::NEG_Y, 0.0, f32::INFINITY) else {
                continue;
            };
            if (hit.triangle as usize) < scene.triangles.len() {
                continue;
            }
            hits += 1;
            let [a, b, c] = scene.triangle_vertices(hit.triangle);
            let p = origin + hit.t * Vec3::NEG_Y;
            let q = a * (1.0 - hit.u - hit.v) + b * hit.u + c * hit.v;
            assert!((p - q).length() < 1e-3, "hit {p} vs triangle point {q}");
            let (_, n) = scene.triangle_area_normal(hit.triangle);
            assert!(
                hit.normal.normalize().dot(n) > 0.9999,
                "normal {} vs {n}",
                hit.normal
            );
        }
    }
    assert!(hits > 100, "{hits} rays met a tree");
}

#[test]
fn per_vertex_outputs_see_every_instance() {
    let dir = tempfile::tempdir().unwrap();
    let instanced = forest(dir.path(), 4, 100, false);
    let baked = forest(dir.path(), 4, 100, true);
    let vertices = |scene: &Path| {
        let out = dir.path().join("v.csv");
        detp_ok(&[
            "irradiance",
            scene.to_str().unwrap(),
            "--vertices",
            "--photons",
            "1e4",
            "--out",
            out.to_str().unwrap(),
        ]);
        common::irradiance_rows(&out).len()
    };
    let baked_scene = load_scene(&baked);
    assert_eq!(vertices(&instanced), baked_scene.positions.len());
    assert_eq!(vertices(&baked), baked_scene.positions.len());
}
