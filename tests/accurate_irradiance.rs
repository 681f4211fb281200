//! Direct light by shadow rays, DETP for the bounced light, and discs clipped by the
//! geometry around them, each against an independent truth: closed-form irradiance from
//! point, spot, directional and rectangular lights, the area of a disc cut by a wall and
//! by a convex edge, a point sealed under a box, and a point by a concave corner.

mod common;

use common::*;
use detp::detp::clip::DiscSupport;
use detp::detp::points::Radius;
use detp::estimate::direct::{direct_irradiance, DirectSamples};
use detp::estimate::{estimate, DirectMode, MethodChoice, Options};
use detp::output::gltf_writer::{GltfDocument, LightData, MaterialData, PunctualLight};
use detp::scene::Scene;
use glam::{DVec3, Vec3};
use std::f64::consts::PI;

fn luminance(e: DVec3) -> f64 {
    e.element_sum() / 3.0
}

#[test]
fn direct_light_equals_the_closed_form_for_point_spot_and_directional_lights() {
    let dir = tempfile::tempdir().unwrap();
    let sun = Vec3::new(0.3, -1.0, 0.2).normalize();
    let doc = GltfDocument {
        meshes: vec![
            square("floor", 0.0, 8.0, 0, 1.0),
            // A blocker over x ∈ [2, 3]: the points beneath it see no light at all.
            quad(
                "blocker",
                [
                    Vec3::new(2.0, 0.5, -1.0),
                    Vec3::new(2.0, 0.5, 1.0),
                    Vec3::new(3.0, 0.5, 1.0),
                    Vec3::new(3.0, 0.5, -1.0),
                ],
                0,
            ),
            // Its underside too, so it blocks from below as well as above.
            quad(
                "blocker underside",
                [
                    Vec3::new(2.0, 0.5, -1.0),
                    Vec3::new(3.0, 0.5, -1.0),
                    Vec3::new(3.0, 0.5, 1.0),
                    Vec3::new(2.0, 0.5, 1.0),
                ],
                0,
            ),
        ],
        materials: vec![material("grey", 0.5)],
        lights: vec![
            point_light(Vec3::new(-1.0, 2.0, 0.5), 3.0),
            PunctualLight {
                name: "spot".into(),
                kind: LightData::Spot {
                    inner_cone: 0.3,
                    outer_cone: 0.6,
                },
                color: Vec3::new(1.0, 0.5, 0.25),
                intensity: 5.0,
                position: Vec3::new(0.5, 3.0, -0.5),
                direction: Vec3::NEG_Y,
            },
            PunctualLight {
                name: "sun".into(),
                kind: LightData::Directional,
                color: Vec3::ONE,
                intensity: 2.0,
                position: Vec3::ZERO,
                direction: sun,
            },
        ],
        ..GltfDocument::default()
    };
    let path = write(dir.path(), "lights.glb", &doc);
    let scene = load_scene(&path);
    let bvh = bvh(&scene);
    let mut at = Vec::new();
    for i in 0..40 {
        let x = -3.0 + 0.15 * i as f32;
        at.push((Vec3::new(x, 0.0, 0.1 * (i % 7) as f32 - 0.3), Vec3::Y));
    }
    let pts = points_at(&scene, &at);
    // No photons: the estimate is the direct light alone.
    let options = Options {
        photons: 0,
        radius: Radius::Absolute(0.05),
        ..Options::default()
    };
    let got = estimate(&scene, &bvh, &pts, &options, &|_| {}).unwrap();
    // Whether the way from p along the unit direction l passes the blocker (y = 0.5,
    // x ∈ [2, 3], |z| ≤ 1).
    let blocked = |p: DVec3, l: DVec3| {
        let t = 0.5 / l.y;
        let q = p + t * l;
        q.x > 2.0 && q.x < 3.0 && q.z.abs() < 1.0
    };
    let mut shadowed_points = 0;
    for (i, (p, _)) in at.iter().enumerate() {
        let p = p.as_dvec3();
        let mut want = DVec3::ZERO;
        // Point light: I cos θ / r².
        let l = DVec3::new(-1.0, 2.0, 0.5) - p;
        if !blocked(p, l.normalize()) {
            want += DVec3::splat(3.0 * l.y / l.length().powi(3));
        }
        // Spot: the KHR falloff clamp((cos − cos_outer)/(cos_inner − cos_outer), 0, 1)².
        let l = DVec3::new(0.5, 3.0, -0.5) - p;
        let cos_axis = l.y / l.length();
        let (ci, co) = (0.3f64.cos(), 0.6f64.cos());
        let ramp = ((cos_axis - co) / (ci - co)).clamp(0.0, 1.0);
        if !blocked(p, l.normalize()) {
            want += DVec3::new(1.0, 0.5, 0.25) * 5.0 * ramp * ramp * l.y / l.length().powi(3);
        }
        // Sun: E cos θ.
        let to_sun = -sun.as_dvec3();
        if !blocked(p, to_sun) {
            want += DVec3::splat(2.0 * to_sun.y);
        }
        let e = got.irradiance[i];
        assert_eq!(
            got.standard_error[i],
            DVec3::ZERO,
            "point {i}: exact lights"
        );
        if want == DVec3::ZERO {
            shadowed_points += 1;
            assert_eq!(e, DVec3::ZERO, "point {i} lies in the blocker's shadow");
        } else {
            let relative = (e - want).abs().max_element() / want.max_element();
            assert!(relative < 2e-5, "point {i}: {e} against {want}");
        }
    }
    assert!(shadowed_points < at.len());
}

/// ∫ cos θ_x cos θ_y / r² over an a × b rectangle parallel to the receiving plane at
/// height h, the point below one corner (the point-to-rectangle configuration factor × π).
fn corner_rectangle(a: f64, b: f64, h: f64) -> f64 {
    let (x, y) = (a / h, b / h);
    0.5 * (x / (1.0 + x * x).sqrt() * (y / (1.0 + x * x).sqrt()).atan()
        + y / (1.0 + y * y).sqrt() * (x / (1.0 + y * y).sqrt()).atan())
}

/// Direct light by `auto` shadow rays at floor points (x, 0, z) facing up, at `seed`.
fn floor_direct(
    scene: &Scene,
    bvh: &detp::embree::TriangleScene,
    xs: &[f32],
    z: f32,
    seed: u64,
    samples: DirectSamples,
) -> detp::estimate::direct::DirectLight {
    let at: Vec<(Vec3, Vec3)> = xs
        .iter()
        .map(|&x| (Vec3::new(x, 0.0, z), Vec3::Y))
        .collect();
    let pts = points_at(scene, &at);
    direct_irradiance(
        scene,
        bvh,
        &pts.positions,
        &pts.normals,
        samples,
        seed,
        &|_| {},
    )
}

#[test]
fn direct_light_from_an_emissive_rectangle_matches_the_configuration_factor() {
    let dir = tempfile::tempdir().unwrap();
    let (h, half) = (0.8f32, 0.3f32);
    let le = 4.0f32;
    let doc = GltfDocument {
        meshes: vec![
            square("floor", 0.0, 6.0, 0, 1.0),
            square("lamp", h, 2.0 * half, 1, -1.0),
        ],
        materials: vec![material("black", 0.0), lamp_material(le)],
        ..GltfDocument::default()
    };
    let path = write(dir.path(), "lamp.glb", &doc);
    let scene = load_scene(&path);
    let bvh = bvh(&scene);
    let xs = [0.0f32, 0.15, 0.3, 0.45, 0.9, 1.5];
    let direct = floor_direct(&scene, &bvh, &xs, 0.1, 3, DirectSamples::Auto);
    for (i, &x) in xs.iter().enumerate() {
        let (px, pz, s, hh) = (f64::from(x), 0.1, f64::from(half), f64::from(h));
        let want = f64::from(le) * rectangle_from_foot(-s - px, s - px, -s - pz, s - pz, hh);
        let (e, se) = (
            luminance(direct.irradiance[i]),
            luminance(direct.standard_error[i]),
        );
        assert!(
            (e - want).abs() <= 4.0 * se + 1e-9 * want,
            "x = {x}: {e} ± {se} against {want}"
        );
        assert!(se <= 0.01 * want, "x = {x}: se {se} of {want}");
    }
    assert!(direct.shadow_rays > 0 && direct.area_samples >= 32 * xs.len() as u64);
}

/// ∫∫ over [x0, x1] × [z0, z1] of a parallel rectangle at height h, from the point's
/// foot, by corner rectangles (signed where the foot lies outside).
fn rectangle_from_foot(x0: f64, x1: f64, z0: f64, z1: f64, h: f64) -> f64 {
    let f = |u: f64, v: f64| u.signum() * v.signum() * corner_rectangle(u.abs(), v.abs(), h);
    f(x1, z1) - f(x0, z1) - f(x1, z0) + f(x0, z0)
}

/// A lamp [−s, s]² (s = 0.3 m) at height 0.8 m, Le = 4, over a black floor, and a black
/// sheet at half that height over x < 0: from a floor point at (pₓ, 0, p_z) the sheet
/// hides exactly the lamp's x < −pₓ.
fn half_lamp_scene(dir: &std::path::Path) -> (Scene, detp::embree::TriangleScene) {
    let mut sheet = square("sheet", 0.5 * LAMP_HEIGHT, 4.0, 0, -1.0);
    for p in &mut sheet.positions {
        p.x -= 2.0;
    }
    let doc = GltfDocument {
        meshes: vec![
            square("floor", 0.0, 6.0, 0, 1.0),
            square("lamp", LAMP_HEIGHT, 2.0 * LAMP_HALF, 1, -1.0),
            sheet,
        ],
        materials: vec![
            MaterialData {
                double_sided: true,
                ..material("black", 0.0)
            },
            lamp_material(LAMP_LE),
        ],
        ..GltfDocument::default()
    };
    let scene = load_scene(&write(dir, "half-lamp.glb", &doc));
    let bvh = bvh(&scene);
    (scene, bvh)
}

/// A black emitter of radiance `le`.
fn lamp_material(le: f32) -> MaterialData {
    MaterialData {
        name: "lamp".into(),
        base_color: Vec3::ZERO,
        emission: Vec3::splat(le),
        ..MaterialData::default()
    }
}

const LAMP_HEIGHT: f32 = 0.8;
const LAMP_HALF: f32 = 0.3;
const LAMP_LE: f32 = 4.0;

/// The direct irradiance at (pₓ, 0, p_z) of [`half_lamp_scene`]: the configuration factor
/// of the lamp's visible part, x ∈ [max(−s, −pₓ), s].
fn half_lamp_truth(px: f64, pz: f64) -> f64 {
    let (s, h) = (f64::from(LAMP_HALF), f64::from(LAMP_HEIGHT));
    let low = (-2.0 * px).max(-s - px);
    if s - px <= low {
        return 0.0;
    }
    f64::from(LAMP_LE) * rectangle_from_foot(low, s - px, -s - pz, s - pz, h)
}

#[test]
fn a_lamp_half_hidden_by_a_blocker_gives_the_visible_parts_configuration_factor() {
    // The samples estimate the visible share of the closed-form unoccluded light: nonzero
    // error in the penumbra, and the visible part's configuration factor within it.
    let dir = tempfile::tempdir().unwrap();
    let (scene, bvh) = half_lamp_scene(dir.path());
    let xs = [0.0f32, 0.1, 0.2];
    let direct = floor_direct(&scene, &bvh, &xs, 0.0, 5, DirectSamples::Auto);
    for (i, &x) in xs.iter().enumerate() {
        let want = half_lamp_truth(f64::from(x), 0.0);
        let (s, px) = (f64::from(LAMP_HALF), f64::from(x));
        let whole = f64::from(LAMP_LE)
            * rectangle_from_foot(-s - px, s - px, -s, s, f64::from(LAMP_HEIGHT));
        let (e, se) = (
            luminance(direct.irradiance[i]),
            luminance(direct.standard_error[i]),
        );
        assert!(want < 0.9 * whole, "the sheet hides part of the lamp");
        assert!(se > 0.0, "x = {x}: a penumbra has an error");
        assert!(
            (e - want).abs() <= 4.0 * se,
            "x = {x}: {e} ± {se} against {want}"
        );
        // Half a lamp hidden is the hardest case for the samples (a visible share of ½):
        // the 1 024 samples `auto` takes at most leave the share's binomial error,
        // √(¼/1024) of the whole lamp, 3.1 % of the half.
        assert!(se <= 0.035 * want, "x = {x}: se {se} of {want}");
    }
}

#[test]
fn the_direct_lights_error_bars_cover_a_penumbra_swept_point_by_point() {
    // 40 floor points across the sheet's shadow on the lamp, from wholly hidden through
    // slivers hidden or seen to wholly lit, at 10 seeds: the stated standard error must
    // cover the error against the configuration factor (a stratified round's spread can
    // all but vanish at an edge, and n samples that all agree miss what they cannot see).
    let dir = tempfile::tempdir().unwrap();
    let (scene, bvh) = half_lamp_scene(dir.path());
    let sweep = penumbra_sweep(&scene, &bvh, DirectSamples::Auto);
    assert!(
        sweep.covered >= 0.95,
        "{:.1} % within 2 se",
        100.0 * sweep.covered
    );
    assert!(sweep.worst < 4.0, "largest |error| / se {}", sweep.worst);
}

/// The penumbra sweep's outcome: the share of its points within 2 se of the
/// configuration factor, the largest |error| / se and the area samples taken.
struct Sweep {
    covered: f64,
    worst: f64,
    samples: u64,
}

/// 40 floor points across the sheet's shadow on the lamp, from wholly hidden through
/// slivers hidden or seen to wholly lit, at 10 seeds, against the configuration factor of
/// the lamp's visible part.
fn penumbra_sweep(
    scene: &Scene,
    bvh: &detp::embree::TriangleScene,
    samples: DirectSamples,
) -> Sweep {
    let xs: Vec<f32> = (0..40).map(|i| -0.35 + 0.7 * i as f32 / 39.0).collect();
    let (mut within, mut worst, mut taken) = (0, 0.0f64, 0);
    for seed in 0..10u64 {
        let direct = floor_direct(scene, bvh, &xs, 0.05, seed, samples);
        taken += direct.area_samples;
        for (i, &x) in xs.iter().enumerate() {
            let want = half_lamp_truth(f64::from(x), 0.05);
            let (e, se) = (
                luminance(direct.irradiance[i]),
                luminance(direct.standard_error[i]),
            );
            let z = if se > 0.0 {
                (e - want).abs() / se
            } else if e == want {
                0.0
            } else {
                f64::INFINITY
            };
            within += usize::from(z <= 2.0);
            worst = worst.max(z);
        }
    }
    Sweep {
        covered: within as f64 / (10 * xs.len()) as f64,
        worst,
        samples: taken,
    }
}

#[test]
fn direct_light_to_a_looser_target_stops_there_and_its_error_bars_still_cover() {
    // The interpolated samples of a strided picture take their direct light to 2 %: the
    // same penumbra sweep must stop sooner than at the 0.5 % default, and its error bars
    // must cover as well (the points that stop earlier are the ones whose se is
    // estimated from fewer rounds).
    let dir = tempfile::tempdir().unwrap();
    let (scene, bvh) = half_lamp_scene(dir.path());
    let (loose, tight) = (
        penumbra_sweep(&scene, &bvh, DirectSamples::Within(0.02)),
        penumbra_sweep(&scene, &bvh, DirectSamples::Auto),
    );
    assert!(
        loose.covered >= 0.95,
        "{:.1} % within 2 se",
        100.0 * loose.covered
    );
    assert!(loose.worst < 4.0, "largest |error| / se {}", loose.worst);
    assert!(
        loose.samples < tight.samples,
        "{} samples to 2 %, {} to 0.5 %",
        loose.samples,
        tight.samples
    );
    // A point that sees the lamp whole is exact either way, and the floor C/n lets the
    // looser target stop once n ≥ 50 (7 rounds), where 0.5 % takes n ≥ 200.
    let want = half_lamp_truth(0.35, 0.05);
    let taken = |samples| {
        let direct = floor_direct(&scene, &bvh, &[0.35], 0.05, 1, samples);
        let e = luminance(direct.irradiance[0]);
        assert!((e - want).abs() <= 1e-6 * want, "{e} against {want}");
        direct.area_samples
    };
    let (loose, tight) = (
        taken(DirectSamples::Within(0.02)),
        taken(DirectSamples::Auto),
    );
    assert!(loose <= 56 && tight >= 200, "{loose} and {tight} samples");
}

#[test]
fn a_point_sealed_under_a_box_reads_exactly_zero() {
    let dir = tempfile::tempdir().unwrap();
    let mut meshes = vec![square("floor", 0.0, 6.0, 0, 1.0)];
    meshes.extend(outward_box(
        Vec3::new(-0.15, 0.0, -0.15),
        Vec3::new(0.15, 0.6, 0.15),
        0,
    ));
    let doc = GltfDocument {
        meshes,
        materials: vec![material("white", 0.8)],
        lights: vec![point_light(Vec3::new(0.8, 2.0, 0.3), 10.0)],
        ..GltfDocument::default()
    };
    let path = write(dir.path(), "box.glb", &doc);
    let scene = load_scene(&path);
    let bvh = bvh(&scene);
    let at = [
        (Vec3::new(0.0, 0.0, 0.0), Vec3::Y),
        (Vec3::new(0.1, 0.0, -0.05), Vec3::Y),
        (Vec3::new(0.9, 0.0, 0.0), Vec3::Y),
    ];
    let pts = points_at(&scene, &at);
    for direct in [DirectMode::ShadowRays, DirectMode::Detp] {
        for method in [detp::detp::Method::Raw, detp::detp::Method::DiscEmbree] {
            let options = Options {
                method: MethodChoice::Fixed(method),
                photons: 200_000,
                // Every sector ray of both points under the box meets its sides.
                radius: Radius::Absolute(0.35),
                direct,
                ..Options::default()
            };
            let got = estimate(&scene, &bvh, &pts, &options, &|_| {}).unwrap();
            for p in 0..2 {
                assert_eq!(
                    got.irradiance[p],
                    DVec3::ZERO,
                    "{direct} {method}: point {p}"
                );
                assert_eq!(got.standard_error[p], DVec3::ZERO);
            }
            assert!(
                got.irradiance[2].x > 0.0,
                "the floor outside the box is lit"
            );
            assert_eq!(got.stats["clip"]["sealed_points"], 2);
        }
    }
}

/// A floor (y = 0, x ≥ 0) meeting a wall (x = 0) in a concave corner, both black, under a
/// point light: the only light is direct, known in closed form.
fn corner_scene(dir: &std::path::Path) -> (Scene, detp::embree::TriangleScene) {
    let doc = GltfDocument {
        meshes: vec![
            quad(
                "floor",
                [
                    Vec3::new(0.0, 0.0, -1.0),
                    Vec3::new(0.0, 0.0, 1.0),
                    Vec3::new(2.0, 0.0, 1.0),
                    Vec3::new(2.0, 0.0, -1.0),
                ],
                0,
            ),
            quad(
                "wall",
                [
                    Vec3::new(0.0, 0.0, -1.0),
                    Vec3::new(0.0, 2.0, -1.0),
                    Vec3::new(0.0, 2.0, 1.0),
                    Vec3::new(0.0, 0.0, 1.0),
                ],
                0,
            ),
        ],
        materials: vec![material("black", 0.0)],
        lights: vec![point_light(Vec3::new(0.3, 0.3, 0.0), 1.0)],
        ..GltfDocument::default()
    };
    let path = write(dir, "corner.glb", &doc);
    let scene = load_scene(&path);
    let bvh = bvh(&scene);
    (scene, bvh)
}

#[test]
fn a_clipped_disc_has_the_area_of_the_disc_cut_by_the_wall() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, bvh) = corner_scene(dir.path());
    let d = 0.02f32;
    for w in [0.0f32, 0.004, 0.01, 0.019, 0.03] {
        let pts = points_at(&scene, &[(Vec3::new(w.max(1e-6), 0.0, 0.2), Vec3::Y)]);
        let support = DiscSupport::clipped(&pts.discs(d), &scene, &bvh, 2048, &|_| {});
        let (d, w) = (f64::from(d), f64::from(w.min(d)));
        let cut = d * d * (w / d).acos() - w * (d * d - w * w).sqrt();
        let want = PI * d * d - cut;
        let got = support.areas()[0];
        assert!(
            (got - want).abs() < 2e-3 * PI * d * d,
            "wall at {w}: area {got}, circle minus segment {want}"
        );
    }
}

#[test]
fn a_clipped_disc_ends_at_a_convex_edge() {
    // A box top (y = 0.5, x ≤ 0.3) high over the floor: a disc near its rim reaches out over
    // the edge into air, and its support is the circle minus the segment beyond the edge.
    let dir = tempfile::tempdir().unwrap();
    let mut meshes = vec![square("floor", 0.0, 4.0, 0, 1.0)];
    meshes.extend(outward_box(
        Vec3::new(-0.3, 0.0, -0.3),
        Vec3::new(0.3, 0.5, 0.3),
        0,
    ));
    let doc = GltfDocument {
        meshes,
        materials: vec![material("grey", 0.5)],
        lights: vec![point_light(Vec3::new(0.0, 2.0, 0.0), 1.0)],
        ..GltfDocument::default()
    };
    let path = write(dir.path(), "box-top.glb", &doc);
    let scene = load_scene(&path);
    let bvh = bvh(&scene);
    let d = 0.04f32;
    for w in [0.005f32, 0.015, 0.03, 0.05] {
        let pts = points_at(&scene, &[(Vec3::new(0.3 - w, 0.5, 0.0), Vec3::Y)]);
        let support = DiscSupport::clipped(&pts.discs(d), &scene, &bvh, 2048, &|_| {});
        let (d, w) = (f64::from(d), f64::from(w.min(d)));
        let cut = d * d * (w / d).acos() - w * (d * d - w * w).sqrt();
        let want = PI * d * d - cut;
        let got = support.areas()[0];
        assert!(
            (got - want).abs() < 0.01 * PI * d * d,
            "edge at {w}: area {got}, circle minus segment {want}"
        );
    }
}

#[test]
fn a_point_by_a_concave_corner_matches_the_closed_form_within_four_standard_errors() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, bvh) = corner_scene(dir.path());
    let d = 0.02f32;
    let xs = [0.003f32, 0.008, 0.015, 0.05];
    let at: Vec<(Vec3, Vec3)> = xs
        .iter()
        .map(|&x| (Vec3::new(x, 0.0, 0.0), Vec3::Y))
        .collect();
    let pts = points_at(&scene, &at);
    let light = DVec3::new(0.3, 0.3, 0.0);
    let irradiance = |x: f64, z: f64| {
        let l = light - DVec3::new(x, 0.0, z);
        l.y / l.length().powi(3)
    };
    // The paper's pure estimator on clipped discs: DETP counts the direct light, so its
    // expectation is the mean irradiance over the disc's part in front of the wall.
    let options = Options {
        method: MethodChoice::Fixed(detp::detp::Method::DiscEmbree),
        photons: 2_000_000,
        radius: Radius::Absolute(d),
        direct: DirectMode::Detp,
        clip_sectors: 256,
        ..Options::default()
    };
    let got = estimate(&scene, &bvh, &pts, &options, &|_| {}).unwrap();
    for (i, &x) in xs.iter().enumerate() {
        let (x, d) = (f64::from(x), f64::from(d));
        let (mut sum, mut area) = (0.0, 0.0);
        let n = 400;
        for a in 0..n {
            for b in 0..n {
                let (u, v) = (
                    -d + 2.0 * d * (a as f64 + 0.5) / n as f64,
                    -d + 2.0 * d * (b as f64 + 0.5) / n as f64,
                );
                if u * u + v * v <= d * d && x + u >= 0.0 {
                    sum += irradiance(x + u, v);
                    area += 1.0;
                }
            }
        }
        let want = sum / area;
        let (e, se) = (got.irradiance[i].x, got.standard_error[i].x);
        assert!(se > 0.0 && se < 0.1 * want, "x = {x}: se {se}");
        assert!(
            (e - want).abs() <= 4.0 * se,
            "x = {x}: {e} ± {se} against the clipped disc's mean {want}"
        );
    }
    // With shadow rays the same points are exact.
    let exact = estimate(
        &scene,
        &bvh,
        &pts,
        &Options {
            direct: DirectMode::ShadowRays,
            ..options
        },
        &|_| {},
    )
    .unwrap();
    for (i, &x) in xs.iter().enumerate() {
        let want = irradiance(f64::from(x), 0.0);
        assert!(
            (exact.irradiance[i].x - want).abs() < 2e-5 * want,
            "x = {x}"
        );
    }
}

#[test]
fn auto_radius_shrinks_as_the_sixth_root_of_the_photons() {
    let scene = load_scene(&cornell_path());
    let small = detp::estimate::auto_radius(&scene, 1_000_000, 1.5);
    let large = detp::estimate::auto_radius(&scene, 64_000_000, 1.5);
    let ratio = f64::from(large.radius / small.radius);
    assert!((ratio - 0.5).abs() < 1e-4, "64× the photons: d × {ratio}");
    assert!(
        (large.crossings_per_disc / small.crossings_per_disc - 16.0).abs() < 1e-9,
        "crossings per disc grow as N^(2/3)"
    );
    // Expected crossings per disc: density × πd².
    let crossings = small.landing_density * PI * f64::from(small.radius).powi(2);
    assert!((crossings / small.crossings_per_disc - 1.0).abs() < 1e-4);
}

/// The defaults but for the photons and the radius, without paths.
fn with_radius(
    scene: &Scene,
    bvh: &detp::embree::TriangleScene,
    points: &detp::detp::points::Points,
    photons: u64,
    radius: Radius,
) -> detp::estimate::Estimate {
    let options = Options {
        photons,
        radius,
        // DETP alone: these tests are of the radius rule (the paths at points by other
        // geometry are tested in tests/near_paths.rs).
        near_paths: detp::estimate::NearPathCount::Fixed(0),
        ..Options::default()
    };
    estimate(scene, bvh, points, &options, &|_| {}).unwrap()
}

/// `--radius global` is the outer disc of `--radius auto` at every point: the same bits as
/// that radius given in metres.
#[test]
fn the_global_radius_is_the_per_point_rules_outer_disc_everywhere() {
    let scene = load_scene(&cornell_path());
    let bvh = bvh(&scene);
    let pts = detp::detp::points::samples(&scene, 300, 3);
    let run = |radius| with_radius(&scene, &bvh, &pts, 300_000, radius);
    let per_point = run(Radius::Auto);
    let global = run(Radius::Global);
    let given = run(Radius::Absolute(per_point.radius));
    assert_eq!(global.radius, per_point.radius);
    assert!(global.disc_radius.iter().all(|&d| d == per_point.radius));
    assert_eq!(global.irradiance, given.irradiance);
    assert_eq!(global.standard_error, given.standard_error);
    assert_eq!(global.bias, given.bias);
}

/// A pocket between two boxes under a point light: the floor in their 3 cm gap, 3 cm in
/// from the gap's open end, sees no light directly (the box beside it shadows it), while the
/// floor 5.5 cm away beyond the end is lit. A disc as large as the photon density allows on
/// open floor reaches that lit floor through the opening (clipping keeps that direction
/// free); the point's own radius must shrink into the pocket, and its error bar must cover
/// what is left, against the path-traced reference at the point.
#[test]
fn a_pocket_between_two_boxes_shrinks_its_disc_to_the_reference() {
    use detp::reference::{ReferenceSettings, DEFAULT_TAIL_LIMIT};
    let dir = tempfile::tempdir().unwrap();
    let mut meshes = vec![
        square("floor", 0.0, 6.0, 0, 1.0),
        square("ceiling", 1.5, 6.0, 0, -1.0),
    ];
    for (x0, x1) in [(-0.2, -0.015), (0.015, 0.2)] {
        meshes.extend(outward_box(
            Vec3::new(x0, 0.0, -0.1),
            Vec3::new(x1, 0.5, 0.1),
            0,
        ));
    }
    let doc = GltfDocument {
        meshes,
        materials: vec![material("white", 0.8)],
        lights: vec![point_light(Vec3::new(1.0, 0.8, 0.0), 10.0)],
        ..GltfDocument::default()
    };
    let path = write(dir.path(), "pocket.glb", &doc);
    let scene = load_scene(&path);
    let bvh = bvh(&scene);
    let pts = points_at(&scene, &[(Vec3::new(0.0, 0.0, 0.07), Vec3::Y)]);
    let reference = detp::reference::irradiance(
        &scene,
        &bvh,
        &pts.positions,
        &pts.normals,
        &ReferenceSettings {
            spp: 1 << 18,
            max_spp: 1 << 18,
            tail_limit: DEFAULT_TAIL_LIMIT,
            seed: 5,
            max_depth: 100,
        },
        &|_| {},
    );
    let (truth, truth_se) = (
        reference.irradiance[0].element_sum(),
        reference.standard_error[0].element_sum(),
    );
    assert!(
        truth > 0.0 && truth_se < 0.02 * truth,
        "{truth} ± {truth_se}"
    );
    let run = |radius| with_radius(&scene, &bvh, &pts, 8_000_000, radius);
    let per_point = run(Radius::Auto);
    assert_eq!(
        per_point.stats["direct"]["shadow_rays"], 1,
        "one shadow ray, blocked"
    );
    let outer = per_point.radius;
    assert!(
        outer > 0.08,
        "the outer disc reaches the lit floor: d = {outer}"
    );
    let global = run(Radius::Absolute(outer));
    let error_bar = |e: &detp::estimate::Estimate| {
        let stated = e.stated_error()[0].element_sum();
        (stated * stated + truth_se * truth_se).sqrt()
    };
    let (e, d) = (
        per_point.irradiance[0].element_sum(),
        per_point.disc_radius[0],
    );
    let g = global.irradiance[0].element_sum();
    // The one radius reads the lit floor, far beyond the standard error it used to claim
    // alone; its bias estimate now says so.
    let global_se = global.standard_error[0].element_sum();
    assert!(
        g - truth > 0.3 * truth && g - truth > 8.0 * global_se,
        "the one radius reads the lit floor: {g} ± {global_se} against {truth}"
    );
    assert!(
        (g - truth).abs() <= 2.0 * error_bar(&global),
        "the one radius's error bar covers its bias: {g} ± {} against {truth}",
        error_bar(&global)
    );
    assert!(d < outer, "the pocket keeps the outer disc: d = {d}");
    // Seeds 1–6 put the per-point error at 0.25–0.53 of the one radius's (its d/2 still
    // reaches past the gap's end in most; d/4 would not): well short of 1 wherever the
    // rule shrinks the disc at all.
    assert!(
        (e - truth).abs() < 0.6 * (g - truth),
        "per point: {e} (d = {d}) is not nearer {truth} than the one radius's {g}"
    );
    assert!(
        (e - truth).abs() <= 2.0 * error_bar(&per_point),
        "per point: {e} (stated error {}, d = {d}) against {truth} ± {truth_se}",
        per_point.stated_error()[0].element_sum()
    );
}
