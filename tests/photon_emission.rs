//! Photons leave the lights with the lights' power and angular distribution.

mod common;

use common::*;
use detp::output::gltf_writer::{GltfDocument, LightData, MaterialData, PunctualLight};
use detp::photon::{Emitter, EmitterTable, PhotonRng};
use detp::scene::LightKind;
use glam::Vec3;
use std::f64::consts::PI;

/// A floor of side 4 at y = 0 and an emissive square of side 0.5 at y = 2 facing down, so
/// the bounds are [−2, 2] × [0, 2] × [−2, 2]: diagonal 6, circumscribed radius 3.
fn four_emitter_doc() -> GltfDocument {
    GltfDocument {
        meshes: vec![
            square("floor", 0.0, 4.0, 0, 1.0),
            square("lamp", 2.0, 0.5, 1, -1.0),
        ],
        materials: vec![
            material("floor", 0.5),
            MaterialData {
                name: "lamp".into(),
                base_color: Vec3::ZERO,
                emission: Vec3::splat(4.0),
                double_sided: false,
                ..MaterialData::default()
            },
        ],
        lights: vec![
            point_light(Vec3::new(0.0, 1.0, 0.0), 2.0),
            PunctualLight {
                name: "spot".into(),
                kind: LightData::Spot {
                    inner_cone: 0.3,
                    outer_cone: 0.6,
                },
                color: Vec3::ONE,
                intensity: 3.0,
                position: Vec3::new(0.5, 1.5, 0.0),
                direction: Vec3::NEG_Y,
            },
            PunctualLight {
                name: "sun".into(),
                kind: LightData::Directional,
                color: Vec3::ONE,
                intensity: 5.0,
                position: Vec3::ZERO,
                direction: Vec3::new(0.3, -1.0, 0.2).normalize(),
            },
        ],
        ..GltfDocument::default()
    }
}

fn spot_power(intensity: f64, inner: f64, outer: f64) -> f64 {
    intensity * 2.0 * PI * ((1.0 - inner.cos()) + (inner.cos() - outer.cos()) / 3.0)
}

#[test]
fn each_emitter_type_emits_its_power() {
    let dir = tempfile::tempdir().unwrap();
    let scene = load_scene(&write(dir.path(), "lights.gltf", &four_emitter_doc())).with_sky(0.5);
    let table = EmitterTable::new(&scene);
    // Hand-computed: point 4πI; spot 2πI[(1 − cos 0.3) + (cos 0.3 − cos 0.6)/3];
    // directional E·πR² with R = 3; emissive π·Le·area, area 0.25; the sky L·πR²·2π.
    let expected = [
        ("point", 4.0 * PI * 2.0),
        ("spot", spot_power(3.0, 0.3, 0.6)),
        ("directional", 5.0 * PI * 9.0),
        ("emissive", PI * 4.0 * 0.25),
        ("sky", 0.5 * PI * 9.0 * 2.0 * PI),
    ];
    let total: f64 = expected.iter().map(|e| e.1).sum();
    let n = 200_000u64;
    let mut emitted = [0.0f64; 5];
    for i in 0..n {
        let mut rng = PhotonRng::for_photon(9, i);
        let s = table.emit(&scene, i, n, &mut rng).unwrap();
        let k = match s.emitter {
            Emitter::Light(l) => match scene.lights[l].kind {
                LightKind::Point => 0,
                LightKind::Spot { .. } => 1,
                LightKind::Directional => 2,
            },
            Emitter::Triangle(_) => 3,
            Emitter::Sky => 4,
        };
        emitted[k] += f64::from(s.power.x);
        assert!((s.direction.length() - 1.0).abs() < 1e-5);
    }
    for (k, (name, want)) in expected.iter().enumerate() {
        // Jittered stratification gives each emitter its N·p photons to within 2, so the
        // relative error is at most 2/(N·p); 1e-5 covers f32 photon powers.
        let share = want / total;
        let tolerance = want * (2.0 / (n as f64 * share) + 1e-5);
        assert!(
            (emitted[k] - want).abs() <= tolerance,
            "{name}: emitted {} W, expected {want} W ± {tolerance}",
            emitted[k]
        );
    }
}

#[test]
fn spot_photons_follow_the_cone_falloff() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = four_emitter_doc();
    doc.lights.retain(|l| l.name == "spot");
    doc.materials[1].emission = Vec3::ZERO;
    let scene = load_scene(&write(dir.path(), "spot.gltf", &doc));
    let table = EmitterTable::new(&scene);
    let (inner, outer) = (0.3f64, 0.6f64);
    let ramp = inner.cos() - outer.cos();
    // Falloff weight of the inner cap, of the lower half of the ramp ((c − cos outer)/ramp)²
    // for c ∈ [cos outer, cos outer + ramp/2]: ramp/24, and of the whole ramp: ramp/3.
    let cap = 1.0 - inner.cos();
    let whole = cap + ramp / 3.0;
    let p_cap = cap / whole;
    let p_low = (ramp / 24.0) / whole;
    let n = 100_000u64;
    let (mut in_cap, mut in_low) = (0u64, 0u64);
    for i in 0..n {
        let mut rng = PhotonRng::for_photon(4, i);
        let s = table.emit(&scene, i, n, &mut rng).unwrap();
        let c = f64::from(s.direction.dot(Vec3::NEG_Y));
        assert!(
            c >= outer.cos() - 1e-6,
            "photon outside the outer cone: cos {c}"
        );
        if c >= inner.cos() {
            in_cap += 1;
        } else if c <= outer.cos() + 0.5 * ramp {
            in_low += 1;
        }
        assert!((f64::from(s.power.x) - spot_power(3.0, inner, outer) / n as f64).abs() < 1e-9);
    }
    for (count, p, what) in [
        (in_cap, p_cap, "inner cap"),
        (in_low, p_low, "lower half of the ramp"),
    ] {
        let sigma = (n as f64 * p * (1.0 - p)).sqrt();
        let expected = n as f64 * p;
        assert!(
            (count as f64 - expected).abs() < 4.0 * sigma,
            "{what}: {count} photons, expected {expected:.0} ± 4·{sigma:.0}"
        );
    }
}

#[test]
fn emissive_surfaces_emit_cosine_distributed_from_their_area() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = four_emitter_doc();
    doc.lights.clear();
    let scene = load_scene(&write(dir.path(), "lamp.gltf", &doc));
    let table = EmitterTable::new(&scene);
    let n = 100_000u64;
    let mut steep = 0u64;
    let frame_y = |y: f32| y - scene.origin.y as f32;
    for i in 0..n {
        let mut rng = PhotonRng::for_photon(5, i);
        let s = table.emit(&scene, i, n, &mut rng).unwrap();
        // Single-sided lamp facing down: every photon goes down, from the lamp square.
        let c = -s.direction.y;
        assert!(c > 0.0);
        assert!(s.origin.x.abs() <= 0.25 + 1e-4 && s.origin.z.abs() <= 0.25 + 1e-4);
        assert!((s.origin.y - frame_y(2.0)).abs() < 1e-3);
        if c > 0.5 {
            steep += 1;
        }
    }
    // Cosine distribution: P(cos θ > c) = 1 − c², so 3/4 above cos θ = 0.5.
    let p = 0.75;
    let sigma = (n as f64 * p * (1.0 - p)).sqrt();
    assert!(
        (steep as f64 - n as f64 * p).abs() < 4.0 * sigma,
        "{steep} of {n} within 60°"
    );
}
