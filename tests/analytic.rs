//! DETP irradiance against analytic truths: a black plane under a point light, and the
//! furnace (a closed emitting box).

mod common;

use common::*;
use detp::detp::clip::DiscSupport;
use detp::detp::{estimate, Method, MethodSettings};
use detp::embree::Device;
use detp::geom::Disc;
use detp::output::gltf_writer::{GltfDocument, MaterialData};
use detp::photon::{trace_photons, TraceSettings, Tracer};
use glam::Vec3;
use std::f64::consts::PI;

/// Mean of I·h/(h² + ρ²)^{3/2} over the disc of radius d centred at distance s from the
/// light's foot (midpoint rule in polar coordinates, converged to ~1e-7).
fn disc_average(i: f64, h: f64, s: f64, d: f64) -> f64 {
    let (nr, na) = (200, 256);
    let mut sum = 0.0;
    for a in 0..nr {
        let r = d * (a as f64 + 0.5) / nr as f64;
        for b in 0..na {
            let phi = 2.0 * PI * (b as f64 + 0.5) / na as f64;
            let (x, y) = (s + r * phi.cos(), r * phi.sin());
            let rho2 = x * x + y * y;
            sum += i * h / (h * h + rho2).powf(1.5) * r;
        }
    }
    sum * (d / nr as f64) * (2.0 * PI / na as f64) / (PI * d * d)
}

#[test]
fn black_plane_under_a_point_light() {
    let (intensity, height, d) = (1.0f64, 1.0f64, 0.05f32);
    let dir = tempfile::tempdir().unwrap();
    let scene = load_scene(&black_plane_scene(
        dir.path(),
        height as f32,
        intensity as f32,
    ));
    let bvh = bvh(&scene);
    let tracer = Tracer::new(&scene, &bvh);
    let n = 1_000_000u64;
    let (rays, _) = trace_photons(
        &tracer,
        &TraceSettings {
            photons: n,
            seed: 17,
            max_bounces: 100,
        },
        &|_| {},
    );
    let frame = |x: f64, y: f64, z: f64| (glam::DVec3::new(x, y, z) - scene.origin).as_vec3();
    let mut discs = Vec::new();
    let mut offsets = Vec::new();
    for a in 0..10 {
        for b in 0..11 {
            let (x, z) = (-1.8 + 0.4 * a as f64, -2.0 + 0.4 * b as f64);
            discs.push(Disc {
                centre: frame(x, 0.0, z),
                normal: Vec3::Y,
                radius: d,
            });
            offsets.push((x * x + z * z).sqrt());
        }
    }
    let device = Device::new().unwrap();
    let settings = MethodSettings {
        q: 0.65,
        octree_depth: None,
        scene_radius: scene.bounding_radius(),
    };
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
    let e = crossings.irradiance(&whole);
    // Each photon carries w = 4πI/N and crosses a disc with probability p = Ē·πd²/(4πI),
    // Ē the disc average of I cos θ / r² (the estimator's expectation: its bias against the
    // point value is the disc averaging, computed here). The crossing count is binomial,
    // so SE(Ê) = w·√(N p (1 − p)) / (πd²).
    let area = PI * f64::from(d).powi(2);
    let w = 4.0 * PI * intensity / n as f64;
    let mut worst: f64 = 0.0;
    for (k, s) in offsets.iter().enumerate() {
        let mean = disc_average(intensity, height, *s, f64::from(d));
        let point = intensity * height / (height * height + s * s).powf(1.5);
        assert!(
            (mean - point).abs() < 0.01 * point,
            "the disc average is close to, not equal to, the point value"
        );
        let p = mean * area / (4.0 * PI * intensity);
        let se = w * (n as f64 * p * (1.0 - p)).sqrt() / area;
        let z = (e[k].x - mean) / se;
        worst = worst.max(z.abs());
        assert!(
            z.abs() < 4.0,
            "point {k} at {s:.2} m: E = {:.5}, expected {mean:.5} ± {se:.5} (z = {z:.2})",
            e[k].x
        );
        assert!(e[k].is_finite());
    }
    assert!(
        worst > 0.5,
        "the errors look too small to be Monte Carlo noise: {worst}"
    );
}

#[test]
fn furnace_box_irradiance_is_pi_le_over_one_minus_rho() {
    let (le, rho, d) = (1.0f32, 0.5f64, 0.1f32);
    let dir = tempfile::tempdir().unwrap();
    let mut doc = GltfDocument {
        materials: vec![MaterialData {
            name: "glowing grey".into(),
            base_color: Vec3::splat(rho as f32),
            emission: Vec3::splat(le),
            double_sided: false,
            ..MaterialData::default()
        }],
        ..GltfDocument::default()
    };
    let mut discs = Vec::new();
    for (c, u, v) in cube_faces() {
        doc.meshes.push(inward_face(c, u, v, 0));
        // Points at least 3d from the face's edges, so every disc lies on the face.
        for a in [-0.6f32, -0.2, 0.2, 0.6] {
            for b in [-0.6f32, 0.0, 0.6] {
                discs.push(Disc {
                    centre: c + a * u + b * v,
                    normal: -c,
                    radius: d,
                });
            }
        }
    }
    let scene = load_scene(&write(dir.path(), "furnace.gltf", &doc));
    assert!(
        scene.origin.length() < 1e-12,
        "the cube is centred on the world origin"
    );
    let bvh = bvh(&scene);
    let tracer = Tracer::new(&scene, &bvh);
    let n = 400_000u64;
    let (rays, stats) = trace_photons(
        &tracer,
        &TraceSettings {
            photons: n,
            seed: 3,
            max_bounces: 100,
        },
        &|_| {},
    );
    // Φ = π·Le·(total area 24 m²); each photon keeps w = Φ/N through Russian roulette at q = ρ.
    let phi = PI * f64::from(le) * 24.0;
    assert!((stats.emitted_power.x - phi).abs() < 1e-3 * phi);
    let device = Device::new().unwrap();
    let settings = MethodSettings {
        q: 0.65,
        octree_depth: None,
        scene_radius: scene.bounding_radius(),
    };
    let whole = DiscSupport::whole(&discs);
    let (crossings, _) = estimate(
        Method::SphereCache,
        &rays,
        &discs,
        &whole,
        &settings,
        &device,
        false,
    )
    .unwrap();
    let e = crossings.irradiance(&whole);
    let expected = PI * f64::from(le) / (1.0 - rho);
    // Crossings of one disc are near-independent events each carrying w, so
    // SE(Ê) ≈ w·√(n)/(πd²) with n = Ē·πd²/w the expected count.
    let area = PI * f64::from(d).powi(2);
    let w = phi / n as f64;
    let se = w * (expected * area / w).sqrt() / area;
    for (k, value) in e.iter().enumerate() {
        let z = (value.x - expected) / se;
        assert!(
            z.abs() < 4.0,
            "disc {k}: E = {:.4}, expected π·Le/(1 − ρ) = {expected:.4} ± {se:.4} (z = {z:.2})",
            value.x
        );
    }
    let mean: f64 = e.iter().map(|v| v.x).sum::<f64>() / e.len() as f64;
    assert!(
        (mean - expected).abs() < 4.0 * se / (e.len() as f64).sqrt(),
        "mean {mean} vs {expected}"
    );
}
