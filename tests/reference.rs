//! The path-traced reference against analytic truths.

mod common;

use common::*;
use detp::detp::clip::DiscSupport;
use detp::output::gltf_writer::{GltfDocument, MaterialData};
use detp::reference::{irradiance, ReferenceSettings};
use glam::{DVec3, Vec3};
use std::f64::consts::PI;

#[test]
fn point_light_over_a_black_plane_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let doc = GltfDocument {
        meshes: vec![square("floor", 0.0, 20.0, 0, 1.0)],
        materials: vec![material("black", 0.0)],
        lights: vec![point_light(Vec3::new(0.0, 1.0, 0.0), 2.0)],
        ..GltfDocument::default()
    };
    let scene = load_scene(&write(dir.path(), "plane.gltf", &doc));
    let bvh = bvh(&scene);
    let mut points = Vec::new();
    let mut offsets = Vec::new();
    for a in 0..11 {
        for b in 0..11 {
            let (x, z) = (-2.0 + 0.4 * a as f64, -2.0 + 0.4 * b as f64);
            points.push((DVec3::new(x, 0.0, z) - scene.origin).as_vec3());
            offsets.push((x * x + z * z).sqrt());
        }
    }
    let normals = vec![Vec3::Y; points.len()];
    let r = irradiance(
        &scene,
        &bvh,
        &points,
        &normals,
        &ReferenceSettings {
            spp: 16,
            seed: 1,
            max_depth: 100,
        },
        &|_| {},
    );
    for (k, s) in offsets.iter().enumerate() {
        // E = I cos θ / r² with h = 1: I / (1 + s²)^{3/2}; a black plane reflects nothing,
        // so every path gives exactly the direct term.
        let want = 2.0 / (1.0 + s * s).powf(1.5);
        assert!(
            (r.irradiance[k].x - want).abs() < 1e-4 * want,
            "point {k}: {} vs {want}",
            r.irradiance[k].x
        );
        assert!(
            r.standard_error[k].x < 1e-6 * want,
            "no variance expected: {}",
            r.standard_error[k].x
        );
    }
}

/// Irradiance at (x, 0, z) (normal +y) from a downward-facing Lambertian square of side
/// `side` and radiance `le` centred at height `h`: ∫ Le cos θ cos θ' / r² dA by a midpoint
/// rule fine enough for 1e-5.
fn square_source(le: f64, side: f64, h: f64, x: f64, z: f64) -> f64 {
    let n = 200;
    let step = side / n as f64;
    let mut sum = 0.0;
    for i in 0..n {
        for j in 0..n {
            let (sx, sz) = (
                -side / 2.0 + (i as f64 + 0.5) * step,
                -side / 2.0 + (j as f64 + 0.5) * step,
            );
            let (dx, dz) = (sx - x, sz - z);
            let r2 = dx * dx + dz * dz + h * h;
            sum += le * h * h / (r2 * r2);
        }
    }
    sum * step * step
}

#[test]
fn emissive_square_over_a_black_plane_within_4_standard_errors() {
    let dir = tempfile::tempdir().unwrap();
    let doc = GltfDocument {
        meshes: vec![
            square("floor", 0.0, 20.0, 0, 1.0),
            square("lamp", 1.0, 0.5, 1, -1.0),
        ],
        materials: vec![
            material("black", 0.0),
            MaterialData {
                emission: Vec3::splat(3.0),
                ..material("lamp", 0.0)
            },
        ],
        ..GltfDocument::default()
    };
    let scene = load_scene(&write(dir.path(), "lamp.gltf", &doc));
    let bvh = bvh(&scene);
    let mut points = Vec::new();
    let mut place = Vec::new();
    for a in 0..10 {
        for b in 0..10 {
            let (x, z) = (-1.5 + 0.33 * a as f64, -1.5 + 0.33 * b as f64);
            points.push((DVec3::new(x, 0.0, z) - scene.origin).as_vec3());
            place.push((x, z));
        }
    }
    let normals = vec![Vec3::Y; points.len()];
    let r = irradiance(
        &scene,
        &bvh,
        &points,
        &normals,
        &ReferenceSettings {
            spp: 4000,
            seed: 2,
            max_depth: 100,
        },
        &|_| {},
    );
    let mut worst: f64 = 0.0;
    for (k, (x, z)) in place.iter().enumerate() {
        let want = square_source(3.0, 0.5, 1.0, *x, *z);
        let se = r.standard_error[k].x;
        let zscore = (r.irradiance[k].x - want) / se;
        worst = worst.max(zscore.abs());
        assert!(
            zscore.abs() < 4.0,
            "point {k}: {} vs {want} ± {se}",
            r.irradiance[k].x
        );
    }
    assert!(
        worst > 0.3,
        "standard errors look inflated: worst z {worst}"
    );
}

#[test]
fn furnace_within_4_standard_errors() {
    let (le, rho) = (1.0f32, 0.5f64);
    let dir = tempfile::tempdir().unwrap();
    let mut doc = GltfDocument {
        materials: vec![MaterialData {
            name: "glow".into(),
            base_color: Vec3::splat(rho as f32),
            emission: Vec3::splat(le),
            double_sided: false,
            ..MaterialData::default()
        }],
        ..GltfDocument::default()
    };
    let mut points = Vec::new();
    let mut normals = Vec::new();
    for (c, u, v) in cube_faces() {
        doc.meshes.push(inward_face(c, u, v, 0));
        for (a, b) in [(0.0f32, 0.0f32), (0.7, -0.4), (-0.9, 0.9)] {
            points.push(c + a * u + b * v);
            normals.push(-c);
        }
    }
    let scene = load_scene(&write(dir.path(), "furnace.gltf", &doc));
    let bvh = bvh(&scene);
    let r = irradiance(
        &scene,
        &bvh,
        &points,
        &normals,
        &ReferenceSettings {
            spp: 2000,
            seed: 3,
            max_depth: 100,
        },
        &|_| {},
    );
    let want = PI * f64::from(le) / (1.0 - rho);
    for k in 0..points.len() {
        let (e, se) = (r.irradiance[k].x, r.standard_error[k].x);
        assert!(
            ((e - want) / se).abs() < 4.0,
            "point {k}: {e} vs π·Le/(1 − ρ) = {want} ± {se}"
        );
    }
}

#[test]
fn same_seed_same_result_at_any_thread_count() {
    let scene = load_scene(&cornell_path());
    let bvh = bvh(&scene);
    let pts = detp::detp::points::samples(&scene, 50, 4);
    let settings = ReferenceSettings {
        spp: 64,
        seed: 9,
        max_depth: 100,
    };
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                irradiance(
                    &scene,
                    &bvh,
                    &pts.positions,
                    &pts.normals,
                    &settings,
                    &|_| {},
                )
            })
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a, b);
    // (Floor points under the blocks are rightly 0: nothing reaches them.)
    assert!(a
        .irradiance
        .iter()
        .all(|e| e.is_finite() && e.min_element() >= 0.0));
    assert!(a.irradiance.iter().filter(|e| e.x > 0.0).count() > 40);
}

#[test]
fn detp_and_the_reference_agree_on_the_cornell_box() {
    // Two independent estimators of the same irradiance: their median relative difference
    // over 300 surface points is far below either's noise per point (reference: ~3 % at
    // 1024 paths; DETP at d = 2 %: a few % plus its disc-averaging bias at edges).
    use detp::detp::{estimate, Method, MethodSettings};
    use detp::photon::{trace_photons, TraceSettings, Tracer};
    let scene = load_scene(&cornell_path());
    let bvh = bvh(&scene);
    let pts = detp::detp::points::samples(&scene, 300, 21);
    let reference = irradiance(
        &scene,
        &bvh,
        &pts.positions,
        &pts.normals,
        &ReferenceSettings {
            spp: 1024,
            seed: 5,
            max_depth: 100,
        },
        &|_| {},
    );
    let tracer = Tracer::new(&scene, &bvh);
    let (rays, _) = trace_photons(
        &tracer,
        &TraceSettings {
            photons: 2_000_000,
            seed: 6,
            max_bounces: 100,
        },
        &|_| {},
    );
    let d = 0.02 * scene.bounds.diagonal();
    let device = detp::embree::Device::new().unwrap();
    let settings = MethodSettings {
        q: 0.65,
        octree_depth: None,
        scene_radius: scene.bounding_radius(),
    };
    let discs = pts.discs(d);
    let whole = DiscSupport::whole(&discs);
    let (crossings, _) = estimate(
        Method::DiscEmbree,
        &rays,
        &discs,
        &whole,
        &settings,
        &device,
        false,
    )
    .unwrap();
    let detp_e = crossings.irradiance(&whole);
    let mut relative: Vec<f64> = detp_e
        .iter()
        .zip(&reference.irradiance)
        .filter(|(_, r)| r.y > 0.05)
        .map(|(e, r)| (e.y - r.y) / r.y)
        .collect();
    assert!(relative.len() > 200);
    relative.sort_by(f64::total_cmp);
    let median = relative[relative.len() / 2];
    assert!(median.abs() < 0.02, "median relative difference {median}");
}
