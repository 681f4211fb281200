//! The path-traced reference against analytic truths.

mod common;

use common::*;
use detp::detp::clip::DiscSupport;
use detp::output::gltf_writer::{GltfDocument, MaterialData, MeshData};
use detp::reference::{irradiance, ReferenceSettings, DEFAULT_TAIL_LIMIT};
use detp::scene::LightKind;
use glam::{DVec3, Vec3};
use std::f64::consts::PI;

/// The reference at the wall points, facing the board (−x), with pilots up to 16 × `spp`.
fn wall_reference(
    scene: &detp::scene::Scene,
    bvh: &detp::embree::TriangleScene,
    spp: u32,
) -> detp::reference::ReferenceResult {
    let points: Vec<Vec3> = WALL_POINTS
        .iter()
        .map(|&(y, z)| (DVec3::new(0.5, y, z) - scene.origin).as_vec3())
        .collect();
    let normals = vec![Vec3::NEG_X; points.len()];
    irradiance(
        scene,
        bvh,
        &points,
        &normals,
        &ReferenceSettings {
            spp,
            max_spp: 16 * spp,
            tail_limit: DEFAULT_TAIL_LIMIT,
            seed: 1,
            max_depth: 100,
        },
        &|_| {},
    )
}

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
            max_spp: 64,
            tail_limit: DEFAULT_TAIL_LIMIT,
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
        // Equal paths have no tail: the pilot keeps the count at spp.
        assert_eq!(r.tails[k].paths, 16);
        assert_eq!(r.tails[k].max_shift, 0.0);
        assert!((r.tails[k].max_share - 1.0 / 16.0).abs() < 1e-9);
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
            max_spp: 4000,
            tail_limit: DEFAULT_TAIL_LIMIT,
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
            max_spp: 2000,
            tail_limit: DEFAULT_TAIL_LIMIT,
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
    // Adaptive, so that the pilots' choice of path counts is covered too.
    let settings = ReferenceSettings {
        spp: 64,
        max_spp: 512,
        tail_limit: DEFAULT_TAIL_LIMIT,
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
    assert!(a.extended(64) > 0, "no pilot asked for more paths");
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
            max_spp: 1024,
            tail_limit: DEFAULT_TAIL_LIMIT,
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

/// Gauss–Legendre nodes and weights on [−1, 1] (Newton on the Legendre recurrence).
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (1..=n)
        .map(|i| {
            let mut x = (PI * (i as f64 - 0.25) / (n as f64 + 0.5)).cos();
            loop {
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let k = k as f64;
                    (p0, p1) = (p1, ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k);
                }
                let dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let step = p1 / dp;
                x -= step;
                if step.abs() < 1e-15 {
                    return (x, 2.0 / ((1.0 - x * x) * dp * dp));
                }
            }
        })
        .collect()
}

/// `scenes/under-cabinet.gltf`, in world metres: a board x, z ∈ [−0.5, 0.5] in the plane
/// y = 0 (albedo 0.8, single-sided, facing down), a light of 1 W/sr at (0, −0.01, 0), and a
/// black wall x = 0.5, y ∈ [−1, 0], facing the light. Nothing but the board reflects, so
/// the wall's irradiance is exactly the direct term plus one bounce off the board.
const BOARD_ALBEDO: f64 = 0.8;
const LIGHT_HEIGHT: f64 = 0.01;

/// Points on the wall, facing −x (`scenes/under-cabinet-wall.csv`).
const WALL_POINTS: [(f64, f64); 8] = [
    (-0.03, 0.0),
    (-0.1, 0.0),
    (-0.2, 0.0),
    (-0.4, 0.0),
    (-0.03, 0.3),
    (-0.1, 0.3),
    (-0.2, 0.3),
    (-0.4, 0.3),
];

/// The wall's one-bounce irradiance at (0.5, y, z) (normal −x): ∫_board (ρ/π)·E_b·cos θₓ
/// cos θ_b/r² dA, E_b(s) = I·f·h/(h² + s²)^{3/2} at distance s from the light's foot, f
/// the light's falloff at the angle cos = h/√(h² + s²) from +y. In polar coordinates about
/// the foot: per octant (where the board's edge is smooth in φ), `angles` Gauss nodes in φ,
/// and in s panels that double from h/8 up to `panel` and then stay that wide, each with
/// `radial` nodes, breaking also at the falloff's `kinks` (radii), so that every panel
/// holds a smooth integrand. Visibility is 1: the board and wall bound the quarter space
/// x < 0.5, y < 0, which holds nothing else.
fn one_bounce(
    (y, z): (f64, f64),
    falloff: &dyn Fn(f64) -> f64,
    kinks: &[f64],
    (angles, radial, panel): (usize, usize, f64),
) -> f64 {
    let h = LIGHT_HEIGHT;
    let (phi_nodes, s_nodes) = (gauss_legendre(angles), gauss_legendre(radial));
    let mut sum = 0.0;
    for octant in 0..8 {
        let (a0, a1) = (octant as f64 * PI / 4.0, (octant + 1) as f64 * PI / 4.0);
        for &(xi, wi) in &phi_nodes {
            let phi = 0.5 * (a0 + a1) + 0.5 * (a1 - a0) * xi;
            let (c, s_) = (phi.cos(), phi.sin());
            let s_max = 0.5 / c.abs().max(s_.abs());
            let mut edges = vec![0.0];
            let mut e = h / 8.0;
            while e < s_max.min(panel) {
                edges.push(e);
                e *= 2.0;
            }
            while edges.last().unwrap() + panel < s_max {
                edges.push(edges.last().unwrap() + panel);
            }
            edges.extend(kinks.iter().filter(|&&k| k < s_max));
            edges.push(s_max);
            edges.sort_by(f64::total_cmp);
            for pair in edges.windows(2) {
                let (s0, s1) = (pair[0], pair[1]);
                for &(xj, wj) in &s_nodes {
                    let s = 0.5 * (s0 + s1) + 0.5 * (s1 - s0) * xj;
                    let (u, v) = (s * c, s * s_);
                    let e_board =
                        falloff(h / (h * h + s * s).sqrt()) * h / (h * h + s * s).powf(1.5);
                    let (dx, dy, dz) = (u - 0.5, -y, v - z);
                    let r2 = dx * dx + dy * dy + dz * dz;
                    let (cos_wall, cos_board) = (-dx / r2.sqrt(), -y / r2.sqrt());
                    let w = 0.25 * (a1 - a0) * wi * (s1 - s0) * wj;
                    sum += w * s * BOARD_ALBEDO / PI * e_board * cos_wall * cos_board / r2;
                }
            }
        }
    }
    sum
}

/// The one-bounce term, checked against a coarser quadrature to 10⁻⁵.
fn converged_one_bounce(at: (f64, f64), falloff: &dyn Fn(f64) -> f64, kinks: &[f64]) -> f64 {
    let fine = one_bounce(at, falloff, kinks, (64, 12, 0.02));
    let coarse = one_bounce(at, falloff, kinks, (32, 8, 0.05));
    assert!(
        (fine - coarse).abs() < 1e-5 * fine,
        "quadrature not converged at {at:?}: {fine} vs {coarse}"
    );
    fine
}

/// The reference at the wall points of the under-cabinet scene with `light` replacing its
/// point light, and each point's truth from `direct` and `falloff` (with its `kinks`).
fn under_cabinet_check(
    light: Option<detp::scene::Light>,
    direct: &dyn Fn(f64, f64) -> f64,
    falloff: &dyn Fn(f64) -> f64,
    kinks: &[f64],
) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/under-cabinet.gltf");
    let mut scene = load_scene(&path);
    // The layout the truth assumes.
    let light_world = scene.lights[0].position.as_dvec3() + scene.origin;
    assert!((light_world - DVec3::new(0.0, -LIGHT_HEIGHT, 0.0)).length() < 1e-6);
    assert_eq!(scene.triangles.len(), 4);
    for t in 0..4 {
        let (normal, albedo) = (scene.triangle_area_normal(t).1, scene.material_of(t).albedo);
        let board = normal.dot(Vec3::NEG_Y) > 0.999 && albedo == Vec3::splat(0.8);
        let wall = normal.dot(Vec3::NEG_X) > 0.999 && albedo == Vec3::ZERO;
        assert!(board || wall, "triangle {t}: {normal}, {albedo}");
    }
    if let Some(l) = light {
        scene.lights[0] = detp::scene::Light {
            position: scene.lights[0].position,
            ..l
        };
    }
    let bvh = bvh(&scene);
    let spp = 4096;
    let r = wall_reference(&scene, &bvh, spp);
    for (k, &(y, z)) in WALL_POINTS.iter().enumerate() {
        let want = direct(y, z) + converged_one_bounce((y, z), falloff, kinks);
        let (e, se) = (r.irradiance[k].x, r.standard_error[k].x);
        assert!(
            (e - want).abs() < 4.0 * se && (e - want).abs() < 0.03 * want,
            "wall point {k}: {e} ± {se} vs {want}"
        );
        // Light-tailed samples: the pilot keeps the count, and the standard error holds.
        assert_eq!(r.tails[k].paths, spp);
        assert!(
            r.tails[k].max_shift < DEFAULT_TAIL_LIMIT,
            "{:?}",
            r.tails[k]
        );
    }
}

#[test]
fn point_light_under_a_board_matches_the_quadrature_on_the_wall() {
    // Most of the light the board relays leaves a hot spot of a few cm² over the light.
    // Cosine sampling alone (this reference at 2c203b1, before the light-sampled technique:
    // `detp reference scenes/under-cabinet.gltf --points scenes/under-cabinet-wall.csv
    // --spp 4096`, seed 1) was off at these 8 points by −6.0, −11.3, +6.2, −21.1, +4.5,
    // −1.8, −11.9 and −23.4 %, at −5.9, −3.2, 0.4, −2.0, 0.4, −0.3, −1.7 and −2.0 of its
    // claimed standard errors (the first claimed 1.0 %): 6 points fail the 3 % bound and
    // one the 4 standard errors. Over 100 seeds at 8 192 paths its errors had an RMS of
    // 7–24 % and reached 37 claimed standard errors. Now, at seed 1: within 1.1 % and 1.8
    // standard errors; over 100 seeds, RMS errors of 0.1–0.7 % and z-scores of spread
    // 0.85–1.03.
    let direct = |y: f64, z: f64| {
        let d = DVec3::new(-0.5, -LIGHT_HEIGHT - y, -z);
        0.5 / d.length().powi(3)
    };
    under_cabinet_check(None, &direct, &|_| 1.0, &[]);
}

#[test]
fn spot_under_a_board_matches_the_quadrature_on_the_wall() {
    // A spot pointing up at the board lights only a disc of 2.6 cm radius; the wall, below
    // the light, gets no direct light, only what the board relays: the light-sampled
    // technique must draw its directions by the cone's falloff.
    let (inner, outer) = (0.6f64, 1.2f64);
    let falloff = move |c: f64| {
        let a = ((c - outer.cos()) / (inner.cos() - outer.cos())).clamp(0.0, 1.0);
        a * a
    };
    let spot = detp::scene::Light {
        name: "spot".into(),
        kind: LightKind::Spot {
            inner_cone: inner as f32,
            outer_cone: outer as f32,
        },
        position: Vec3::ZERO,
        direction: Vec3::Y,
        intensity: Vec3::ONE,
    };
    let kinks = [LIGHT_HEIGHT * inner.tan(), LIGHT_HEIGHT * outer.tan()];
    under_cabinet_check(Some(spot), &|_, _| 0.0, &falloff, &kinks);
}

#[test]
fn an_emissive_lamp_under_a_board_is_reported_heavy_tailed() {
    // The light-sampled technique is for punctual lights: a 2 cm emissive square 1 cm
    // under the board makes the same hot spot, found by cosine sampling alone. The
    // reference cannot then vouch for its standard errors, and must say so: the pilots
    // flag the wall points, which take --max-spp paths, and their diagnostic stays high.
    let dir = tempfile::tempdir().unwrap();
    let wall = MeshData {
        name: "wall".into(),
        positions: vec![
            Vec3::new(0.5, -1.0, -0.5),
            Vec3::new(0.5, 0.0, -0.5),
            Vec3::new(0.5, 0.0, 0.5),
            Vec3::new(0.5, -1.0, 0.5),
        ],
        normals: None,
        indices: vec![0, 2, 1, 0, 3, 2],
        material: 1,
        ..MeshData::default()
    };
    let doc = GltfDocument {
        meshes: vec![
            square("board", 0.0, 1.0, 0, -1.0),
            wall,
            square("lamp", -0.01, 0.02, 2, 1.0),
        ],
        materials: vec![
            material("board", 0.8),
            material("wall", 0.0),
            MaterialData {
                emission: Vec3::splat(1000.0),
                ..material("lamp", 0.0)
            },
        ],
        ..GltfDocument::default()
    };
    let scene = load_scene(&write(dir.path(), "lamp.gltf", &doc));
    let bvh = bvh(&scene);
    let spp = 1024;
    let r = wall_reference(&scene, &bvh, spp);
    assert!(r.extended(spp) >= 6, "{:?}", r.tails);
    assert!(r.heavy_tailed(DEFAULT_TAIL_LIMIT) >= 6, "{:?}", r.tails);
}
