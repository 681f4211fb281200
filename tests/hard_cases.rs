//! Hard cases: numerically awkward geometry, rays and parameters. Every case asserts a
//! concrete outcome, and on every case all six DETP methods find the same crossings and
//! bit for bit the same irradiance, with no NaN or infinity anywhere.

mod common;

use common::*;
use detp::detp::clip::DiscSupport;
use detp::detp::points::{self, Points};
use detp::detp::sphere_cache::MAX_SPHERES;
use detp::detp::{estimate, IndexReport, Method, MethodSettings};
use detp::embree::Device;
use detp::geom::Disc;
use detp::output::gltf_writer::{GltfDocument, MaterialData, MeshData};
use detp::photon::{trace_photons, RaySet, Segment, TraceSettings, Tracer};
use detp::scene::Scene;
use glam::{DVec3, Vec3};
use serde_json::json;
use std::path::Path;

const DETP: [Method; 6] = [
    Method::Raw,
    Method::SphereCache,
    Method::DiscEmbree,
    Method::DiscOctree,
    Method::DiscBvh,
    Method::BoxTree,
];

/// Runs every DETP method, asserts they agree exactly and everything is finite, and returns
/// the irradiance (W/m²) with the reports.
fn agree(
    rays: &RaySet,
    discs: &[Disc],
    q: f32,
    depth: Option<u32>,
    scene_radius: f32,
) -> (Vec<DVec3>, Vec<IndexReport>) {
    let device = Device::new().unwrap();
    let settings = MethodSettings {
        q,
        octree_depth: depth,
        scene_radius,
    };
    let whole = DiscSupport::whole(discs);
    let (oracle, raw_report) =
        estimate(Method::Raw, rays, discs, &whole, &settings, &device, true).unwrap();
    let mut reports = vec![raw_report];
    for method in &DETP[1..] {
        let (got, report) =
            estimate(*method, rays, discs, &whole, &settings, &device, true).unwrap();
        assert_eq!(
            got.sorted_pairs(),
            oracle.sorted_pairs(),
            "{method}: crossing set differs from raw"
        );
        assert!(
            got.power == oracle.power,
            "{method}: power differs from raw"
        );
        reports.push(report);
    }
    let e = oracle.irradiance(&whole);
    assert!(
        e.iter().all(|v| v.is_finite() && v.min_element() >= 0.0),
        "non-finite or negative irradiance"
    );
    (e, reports)
}

fn trace(scene: &Scene, photons: u64, seed: u64) -> RaySet {
    let bvh = bvh(scene);
    let tracer = Tracer::new(scene, &bvh);
    let (rays, stats) = trace_photons(
        &tracer,
        &TraceSettings {
            photons,
            seed,
            max_bounces: 100,
        },
        &|_| {},
    );
    assert!(rays.iter().all(|s| s.origin.is_finite()
        && s.direction.is_finite()
        && s.t_end.is_finite()
        && s.power.is_finite()));
    assert!(stats.emitted_power.is_finite());
    rays
}

fn scene_agree(scene: &Scene, photons: u64, discs: &[Disc]) -> Vec<DVec3> {
    let rays = trace(scene, photons, 5);
    agree(&rays, discs, 0.65, None, scene.bounding_radius()).0
}

/// The Cornell box's JSON with a root node applying `root` (a glTF node object).
fn cornell_wrapped(dir: &Path, name: &str, root: serde_json::Value) -> std::path::PathBuf {
    let mut doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cornell_path()).unwrap()).unwrap();
    let nodes = doc["scenes"][0]["nodes"].clone();
    let mut wrapper = root;
    wrapper["children"] = nodes;
    let index = doc["nodes"].as_array().unwrap().len();
    doc["nodes"].as_array_mut().unwrap().push(wrapper);
    doc["scenes"][0]["nodes"] = json!([index]);
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    path
}

/// Sample points fixed in the Cornell box's own frame (independent of where it is placed).
fn cornell_points(scene: &Scene) -> Points {
    points::samples(scene, 400, 9)
}

fn grey(albedo: f32) -> MaterialData {
    material("grey", albedo)
}

fn single_segment(origin: Vec3, direction: Vec3, t_end: f32) -> RaySet {
    let mut rays = RaySet::default();
    rays.push(&Segment {
        origin,
        direction,
        t_hit: t_end,
        t_end,
        power: Vec3::ONE,
        depth: 0,
        landed: true,
    });
    rays
}

// ---------------------------------------------------------------- geometry

#[test]
fn translated_far_from_the_origin_gives_the_same_irradiance() {
    let dir = tempfile::tempdir().unwrap();
    let base = load_scene(&cornell_path());
    let far = load_scene(&cornell_wrapped(
        dir.path(),
        "far.gltf",
        json!({"translation": [1e5, -1e5, 1e5]}),
    ));
    assert!((far.origin - base.origin - DVec3::new(1e5, -1e5, 1e5)).length() < 1e-9);
    // The frame is centred on the bounds, so the f32 geometry is the same to the last bit.
    assert_eq!(far.positions, base.positions);
    let pts = cornell_points(&base);
    let d = 0.02 * base.bounds.diagonal();
    let e0 = scene_agree(&base, 20_000, &pts.discs(d));
    let e1 = scene_agree(&far, 20_000, &pts.discs(d));
    assert_eq!(e0, e1, "translation by 1e5 m changes nothing");
}

fn scaled_case(scale: f64) {
    let dir = tempfile::tempdir().unwrap();
    let base = load_scene(&cornell_path());
    let scaled = load_scene(&cornell_wrapped(
        dir.path(),
        "scaled.gltf",
        json!({"scale": [scale, scale, scale]}),
    ));
    // Emission is radiance, so irradiance is scale-invariant: lengths × s, power × s²,
    // disc area × s² (d is relative to the diagonal).
    let pts = cornell_points(&base);
    let spts = Points {
        positions: pts.positions.iter().map(|p| *p * scale as f32).collect(),
        normals: pts.normals.clone(),
        world: Vec::new(),
    };
    let e0 = scene_agree(&base, 20_000, &pts.discs(0.02 * base.bounds.diagonal()));
    let e1 = scene_agree(
        &scaled,
        20_000,
        &spts.discs(0.02 * scaled.bounds.diagonal()),
    );
    // Same seed, but not always the same paths: f32 rounding of a geometric normal whose z
    // is near 0 can flip the side of the tangent frame a bounce is sampled in, after which
    // a path is a different (equally valid) sample. So the totals agree within Monte Carlo
    // error: each estimate's standard error is about total/√crossings, the difference's √2
    // of that; 4 of those is the tolerance.
    let (s0, s1): (f64, f64) = (e0.iter().map(|e| e.x).sum(), e1.iter().map(|e| e.x).sum());
    let crossings = crossings_of(&base, &pts.discs(0.02 * base.bounds.diagonal()));
    let tolerance = 4.0 * 2f64.sqrt() * s0 / (crossings as f64).sqrt();
    assert!(
        (s1 - s0).abs() <= tolerance,
        "scale {scale}: total {s1} vs {s0} ± {tolerance}"
    );
}

fn crossings_of(scene: &Scene, discs: &[Disc]) -> u64 {
    let rays = trace(scene, 20_000, 5);
    let device = Device::new().unwrap();
    let settings = MethodSettings {
        q: 0.65,
        octree_depth: None,
        scene_radius: scene.bounding_radius(),
    };
    let whole = DiscSupport::whole(discs);
    estimate(
        Method::DiscEmbree,
        &rays,
        discs,
        &whole,
        &settings,
        &device,
        false,
    )
    .unwrap()
    .0
    .crossings
}

#[test]
fn scaled_to_1e_minus_4_gives_the_same_irradiance() {
    scaled_case(1e-4);
}

#[test]
fn scaled_to_1e4_gives_the_same_irradiance() {
    scaled_case(1e4);
}

#[test]
fn degenerate_and_non_finite_triangles_are_dropped_without_changing_the_light() {
    let dir = tempfile::tempdir().unwrap();
    let clean = GltfDocument {
        meshes: vec![square("floor", 0.0, 4.0, 0, 1.0)],
        materials: vec![grey(0.5)],
        lights: vec![point_light(Vec3::new(0.0, 1.0, 0.0), 1.0)],
        ..GltfDocument::default()
    };
    let mut dirty = GltfDocument {
        meshes: vec![square("floor", 0.0, 4.0, 0, 1.0)],
        materials: vec![grey(0.5)],
        lights: vec![point_light(Vec3::new(0.0, 1.0, 0.0), 1.0)],
        ..GltfDocument::default()
    };
    dirty.meshes.push(MeshData {
        name: "bad".into(),
        positions: vec![
            Vec3::ZERO,
            Vec3::X,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(f32::NAN, 0.0, 0.0),
            Vec3::new(0.0, f32::INFINITY, 0.0),
        ],
        normals: None,
        indices: vec![0, 1, 2, 0, 1, 3, 1, 1, 0, 0, 4, 1],
        material: 0,
        ..MeshData::default()
    });
    let a = load_scene(&write(dir.path(), "clean.gltf", &clean));
    let b = load_scene(&write(dir.path(), "dirty.gltf", &dirty));
    assert_eq!(b.report.degenerate_triangles, 2);
    assert_eq!(b.report.non_finite_triangles, 2);
    assert_eq!(b.triangles.len(), a.triangles.len());
    let discs = points::samples(&a, 200, 1).discs(0.05);
    assert_eq!(
        scene_agree(&a, 20_000, &discs),
        scene_agree(&b, 20_000, &discs)
    );
}

#[test]
fn duplicate_coincident_triangles_light_like_one() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = GltfDocument {
        meshes: vec![square("floor", 0.0, 4.0, 0, 1.0)],
        materials: vec![grey(0.0)],
        lights: vec![point_light(Vec3::new(0.0, 1.0, 0.0), 1.0)],
        ..GltfDocument::default()
    };
    let single = load_scene(&write(dir.path(), "single.gltf", &doc));
    doc.meshes.push(square("floor again", 0.0, 4.0, 0, 1.0));
    let double = load_scene(&write(dir.path(), "double.gltf", &doc));
    let discs = points::samples(&single, 150, 2).discs(0.05);
    let (e1, e2) = (
        scene_agree(&single, 30_000, &discs),
        scene_agree(&double, 30_000, &discs),
    );
    assert_eq!(
        e1, e2,
        "a coincident copy of the floor neither blocks nor doubles the light"
    );
}

#[test]
fn zero_thickness_double_sided_leaf_lit_from_one_side_stays_dark_below() {
    let dir = tempfile::tempdir().unwrap();
    let doc = GltfDocument {
        meshes: vec![square("leaf", 0.0, 1.0, 0, 1.0)],
        materials: vec![MaterialData {
            double_sided: true,
            ..grey(0.6)
        }],
        lights: vec![point_light(Vec3::new(0.0, 1.0, 0.0), 1.0)],
        ..GltfDocument::default()
    };
    let scene = load_scene(&write(dir.path(), "leaf.gltf", &doc));
    let mut pts = Points::default();
    for (x, z) in [(0.0f32, 0.0f32), (0.2, -0.1), (-0.3, 0.25), (0.1, 0.3)] {
        for n in [Vec3::Y, Vec3::NEG_Y] {
            pts.positions
                .push(Vec3::new(x, 0.0, z) - scene.origin.as_vec3());
            pts.normals.push(n);
        }
    }
    let e = scene_agree(&scene, 50_000, &pts.discs(0.05));
    for (k, v) in e.iter().enumerate() {
        if k % 2 == 0 {
            assert!(v.x > 0.1, "the lit side at point {k}: {v:?}");
        } else {
            assert_eq!(*v, DVec3::ZERO, "the dark side at point {k}");
        }
    }
}

#[test]
fn concave_corner_second_intersection_prevents_the_darkening() {
    // Floor y = 0 (x ≥ 0) meets a wall x = 0 (y ≥ 0); a black room, point light at (1, 1, 0).
    let dir = tempfile::tempdir().unwrap();
    let floor = MeshData {
        name: "floor".into(),
        positions: vec![
            Vec3::new(0.0, 0.0, -3.0),
            Vec3::new(3.0, 0.0, -3.0),
            Vec3::new(3.0, 0.0, 3.0),
            Vec3::new(0.0, 0.0, 3.0),
        ],
        normals: None,
        indices: vec![0, 3, 2, 0, 2, 1],
        material: 0,
        ..MeshData::default()
    };
    let wall = MeshData {
        name: "wall".into(),
        positions: vec![
            Vec3::new(0.0, 0.0, -3.0),
            Vec3::new(0.0, 3.0, -3.0),
            Vec3::new(0.0, 3.0, 3.0),
            Vec3::new(0.0, 0.0, 3.0),
        ],
        normals: None,
        indices: vec![0, 1, 2, 0, 2, 3],
        material: 0,
        ..MeshData::default()
    };
    let doc = GltfDocument {
        meshes: vec![floor, wall],
        materials: vec![grey(0.0)],
        lights: vec![point_light(Vec3::new(1.0, 1.0, 0.0), 1.0)],
        ..GltfDocument::default()
    };
    let scene = load_scene(&write(dir.path(), "corner.gltf", &doc));
    let d = 0.1f32;
    let corner = Disc {
        centre: (DVec3::new(0.0, 0.0, 0.0) - scene.origin).as_vec3(),
        normal: Vec3::Y,
        radius: d,
    };
    let open = Disc {
        centre: (DVec3::new(1.0, 0.0, 0.5) - scene.origin).as_vec3(),
        normal: Vec3::Y,
        radius: d,
    };
    let rays = trace(&scene, 400_000, 3);
    let (second, _) = agree(&rays, &[corner, open], 0.65, None, scene.bounding_radius());
    // The first-intersection rule: the same segments cut just past their first hit (by
    // 10⁻⁴ of it, so the landing surface's own discs are counted without rounding luck).
    let mut first = rays.clone();
    first.t_end = first.t_hit.iter().map(|t| t * (1.0 + 1e-4)).collect();
    let (first_e, _) = agree(&first, &[corner, open], 0.65, None, scene.bounding_radius());
    // At the corner half the disc lies behind the wall; only segments running on through
    // the wall (the second-intersection rule) reach it: the first rule halves the estimate.
    let analytic = |x: f64, z: f64| {
        let (dx, dz) = (x - 1.0, z);
        1.0 / (1.0 + dx * dx + dz * dz).powf(1.5)
    };
    let ratio = first_e[0].x / second[0].x;
    assert!(
        (0.4..0.6).contains(&ratio),
        "first/second at the corner: {ratio}"
    );
    for (k, (x, z)) in [(0.0, 0.0), (1.0, 0.5)].into_iter().enumerate() {
        let want = analytic(x, z);
        assert!(
            (second[k].x - want).abs() < 0.1 * want,
            "point {k}: {} vs {want}",
            second[k].x
        );
    }
    // Away from the corner the two rules count the same segments.
    assert!(
        (first_e[1].x - second[1].x).abs() < 1e-9 * second[1].x,
        "{} vs {}",
        first_e[1].x,
        second[1].x
    );
}

#[test]
fn points_on_octree_cell_and_morton_boundaries() {
    // A symmetric grid: the octree's root cube is centred on the grid, so the points on
    // x = 0, y = 0 and z = 0 sit exactly on its first split planes, and quantise to the
    // edges of Morton cells.
    let mut pts = Points::default();
    for i in -4..=4 {
        for j in -4..=4 {
            for k in [-1, 0, 1] {
                pts.positions
                    .push(Vec3::new(i as f32 * 0.25, k as f32 * 0.25, j as f32 * 0.25));
                pts.normals.push(Vec3::new(0.3, 1.0, -0.2).normalize());
            }
        }
    }
    let mut rays = RaySet::default();
    let mut rng = detp::photon::PhotonRng::for_photon(3, 0);
    for i in 0..3000 {
        let o = Vec3::new(rng.uniform() * 2.0 - 1.0, 1.5, rng.uniform() * 2.0 - 1.0);
        let target = Vec3::new(
            (i % 9) as f32 * 0.25 - 1.0,
            0.0,
            ((i / 9) % 9) as f32 * 0.25 - 1.0,
        );
        rays.push(&Segment {
            origin: o,
            direction: (target - o).normalize(),
            t_hit: 5.0,
            t_end: 5.0,
            power: Vec3::ONE,
            depth: 0,
            landed: true,
        });
    }
    for depth in [None, Some(1), Some(20)] {
        let (e, reports) = agree(&rays, &pts.discs(0.1), 0.65, depth, 2.0);
        assert!(e.iter().filter(|v| v.x > 0.0).count() > 50);
        if let (Some(want), IndexReport::DiscOctree { depth: got, .. }) = (depth, &reports[3]) {
            assert_eq!(*got, want);
        }
    }
}

#[test]
fn points_outside_the_scene_bounds_see_nothing() {
    let scene = load_scene(&cornell_path());
    let mut pts = cornell_points(&scene);
    for p in [
        Vec3::splat(50.0),
        Vec3::new(-30.0, 0.0, 0.0),
        Vec3::new(0.0, -1e3, 0.0),
    ] {
        pts.positions.push(p);
        pts.normals.push(Vec3::Y);
    }
    let e = scene_agree(&scene, 10_000, &pts.discs(0.02));
    assert!(e[e.len() - 3..].iter().all(|v| *v == DVec3::ZERO));
}

// ---------------------------------------------------------------- rays

fn disc_at_origin() -> Disc {
    Disc {
        centre: Vec3::ZERO,
        normal: Vec3::Y,
        radius: 0.5,
    }
}

fn grazing(tilt: f32) -> DVec3 {
    let dir = Vec3::new(1.0, tilt, 0.0).normalize();
    let rays = single_segment(Vec3::new(-1.0, 1e-8, 0.0), dir, 10.0);
    agree(&rays, &[disc_at_origin()], 0.65, None, 2.0).0[0]
}

#[test]
fn direction_1e_minus_7_towards_the_plane_does_not_cross() {
    assert_eq!(grazing(-1e-7), DVec3::ZERO);
}

#[test]
fn direction_1e_minus_7_away_from_the_plane_does_not_cross() {
    assert_eq!(grazing(1e-7), DVec3::ZERO);
}

#[test]
fn direction_exactly_parallel_to_the_plane_does_not_cross() {
    assert_eq!(grazing(0.0), DVec3::ZERO);
}

#[test]
fn direction_just_steeper_than_epsilon_crosses() {
    // cos = 2e-6 > ε = 2^-20 ≈ 9.5e-7, from 1e-7 above the plane: crosses 0.05 m in.
    let dir = Vec3::new(1.0, -2e-6, 0.0).normalize();
    let rays = single_segment(Vec3::new(-0.1, 1e-7, 0.0), dir, 10.0);
    assert!(agree(&rays, &[disc_at_origin()], 0.65, None, 2.0).0[0].x > 0.0);
}

#[test]
fn origins_on_the_plane_cross_going_in_and_not_going_out() {
    let inward = single_segment(
        Vec3::new(0.1, 0.0, 0.1),
        Vec3::new(0.2, -1.0, 0.0).normalize(),
        1.0,
    );
    assert!(agree(&inward, &[disc_at_origin()], 0.65, None, 2.0).0[0].x > 0.0);
    let outward = single_segment(
        Vec3::new(0.1, 0.0, 0.1),
        Vec3::new(0.2, 1.0, 0.0).normalize(),
        1.0,
    );
    assert_eq!(
        agree(&outward, &[disc_at_origin()], 0.65, None, 2.0).0[0],
        DVec3::ZERO
    );
}

#[test]
fn segments_ending_exactly_on_the_disc_count() {
    let rays = single_segment(Vec3::new(0.1, 2.0, 0.0), Vec3::NEG_Y, 2.0);
    assert!(agree(&rays, &[disc_at_origin()], 0.65, None, 2.0).0[0].x > 0.0);
    let short = single_segment(Vec3::new(0.1, 2.0, 0.0), Vec3::NEG_Y, 1.9999);
    assert_eq!(
        agree(&short, &[disc_at_origin()], 0.65, None, 2.0).0[0],
        DVec3::ZERO
    );
}

#[test]
fn zero_power_segments_cross_but_add_nothing() {
    let mut rays = RaySet::default();
    for i in 0..100 {
        rays.push(&Segment {
            origin: Vec3::new(i as f32 * 0.001, 1.0, 0.0),
            direction: Vec3::NEG_Y,
            t_hit: 1.0,
            t_end: 2.0,
            power: Vec3::ZERO,
            depth: 0,
            landed: true,
        });
    }
    let device = Device::new().unwrap();
    let settings = MethodSettings {
        q: 0.65,
        octree_depth: None,
        scene_radius: 2.0,
    };
    for method in DETP {
        let (c, _) = estimate(
            method,
            &rays,
            &[disc_at_origin()],
            &DiscSupport::whole(&[disc_at_origin()]),
            &settings,
            &device,
            false,
        )
        .unwrap();
        assert_eq!(c.crossings, 100, "{method}");
        assert_eq!(c.power[0], DVec3::ZERO, "{method}");
    }
}

#[test]
fn segments_grazing_along_a_disc_rim_agree() {
    // Many segments through points within 1e-6 of the rim, from all sides.
    let mut rays = RaySet::default();
    for k in 0..720 {
        let phi = k as f32 * std::f32::consts::TAU / 720.0;
        let r = 0.5 + if k % 2 == 0 { 1e-6 } else { -1e-6 };
        let target = Vec3::new(r * phi.cos(), 0.0, r * phi.sin());
        let origin = target + Vec3::new(0.3 * phi.sin(), 1.0, 0.2);
        rays.push(&Segment {
            origin,
            direction: (target - origin).normalize(),
            t_hit: 3.0,
            t_end: 3.0,
            power: Vec3::ONE,
            depth: 0,
            landed: true,
        });
    }
    let (e, _) = agree(&rays, &[disc_at_origin()], 0.65, None, 2.0);
    assert!(e[0].x > 0.0);
}

// ---------------------------------------------------------------- parameters

fn cornell_with_rays(photons: u64) -> (Scene, RaySet) {
    let scene = load_scene(&cornell_path());
    let rays = trace(&scene, photons, 12);
    (scene, rays)
}

#[test]
fn disc_larger_than_the_scene() {
    let (scene, rays) = cornell_with_rays(5_000);
    let pts = cornell_points(&scene);
    let d = 3.0 * scene.bounds.diagonal();
    let (e, reports) = agree(&rays, &pts.discs(d), 0.65, None, scene.bounding_radius());
    assert!(e.iter().all(|v| v.x > 0.0));
    assert!(
        matches!(&reports[1], IndexReport::SphereCache(s) if s.spheres == 0),
        "no sphere below the scene's"
    );
}

fn tiny_disc(d: f32) {
    let (scene, rays) = cornell_with_rays(5_000);
    let (e, _) = agree(
        &rays,
        &cornell_points(&scene).discs(d),
        0.65,
        None,
        scene.bounding_radius(),
    );
    assert!(e.iter().all(|v| v.is_finite()), "d = {d}");
}

#[test]
fn disc_radius_1e_minus_6() {
    tiny_disc(1e-6);
}

#[test]
fn disc_radius_1e_minus_12() {
    tiny_disc(1e-12);
}

fn sphere_report(q: f32) -> detp::detp::sphere_cache::SphereCacheStats {
    let (scene, rays) = cornell_with_rays(5_000);
    let discs = cornell_points(&scene).discs(0.01 * scene.bounds.diagonal());
    match agree(&rays, &discs, q, None, scene.bounding_radius())
        .1
        .remove(1)
    {
        IndexReport::SphereCache(s) => s,
        other => panic!("{other:?}"),
    }
}

#[test]
fn q_0_05_builds_one_sphere() {
    let s = sphere_report(0.05);
    assert_eq!((s.spheres, s.capped), (1, false));
}

#[test]
fn q_0_99_caps_the_sphere_count_and_says_so() {
    let s = sphere_report(0.99);
    assert_eq!((s.spheres, s.capped), (MAX_SPHERES, true));
}

fn octree_depth(depth: u32) {
    let (scene, rays) = cornell_with_rays(5_000);
    let discs = cornell_points(&scene).discs(0.02 * scene.bounds.diagonal());
    let (_, reports) = agree(&rays, &discs, 0.65, Some(depth), scene.bounding_radius());
    assert!(matches!(&reports[3], IndexReport::DiscOctree { depth: d, .. } if *d == depth));
}

#[test]
fn octree_depth_1() {
    octree_depth(1);
}

#[test]
fn octree_depth_20() {
    octree_depth(20);
}

#[test]
fn zero_photons_give_zero_everywhere() {
    let (scene, rays) = cornell_with_rays(0);
    assert!(rays.is_empty());
    let (e, _) = agree(
        &rays,
        &cornell_points(&scene).discs(0.02),
        0.65,
        None,
        scene.bounding_radius(),
    );
    assert!(e.iter().all(|v| *v == DVec3::ZERO));
}

#[test]
fn one_point() {
    let (scene, rays) = cornell_with_rays(5_000);
    let (e, _) = agree(
        &rays,
        &cornell_points(&scene).discs(0.05)[..1],
        0.65,
        None,
        scene.bounding_radius(),
    );
    assert_eq!(e.len(), 1);
}

#[test]
fn no_points() {
    let (scene, rays) = cornell_with_rays(5_000);
    let (e, _) = agree(&rays, &[], 0.65, None, scene.bounding_radius());
    assert!(e.is_empty());
}

#[test]
fn coincident_points_get_identical_irradiance() {
    let (scene, rays) = cornell_with_rays(5_000);
    let mut discs = cornell_points(&scene).discs(0.03);
    discs.truncate(50);
    let copies = discs.clone();
    discs.extend(copies);
    let (e, _) = agree(&rays, &discs, 0.65, None, scene.bounding_radius());
    assert_eq!(e[..50], e[50..]);
}

#[test]
fn mesh_vertices_shared_by_many_triangles() {
    let (scene, rays) = cornell_with_rays(20_000);
    let (e, _) = agree(
        &rays,
        &points::vertices(&scene).discs(0.03),
        0.65,
        None,
        scene.bounding_radius(),
    );
    assert!(e.iter().filter(|v| v.x > 0.0).count() > e.len() / 2);
}

#[test]
fn zero_length_segments_cross_nothing() {
    let mut rays = RaySet::default();
    for i in 0..50 {
        rays.push(&Segment {
            origin: Vec3::new(0.01 * i as f32, 0.5, 0.0),
            direction: Vec3::NEG_Y,
            t_hit: 0.0,
            t_end: 0.0,
            power: Vec3::ONE,
            depth: 0,
            landed: true,
        });
    }
    assert_eq!(
        agree(&rays, &[disc_at_origin()], 0.65, None, 2.0).0[0],
        DVec3::ZERO
    );
}

#[test]
fn a_segment_through_the_disc_centre_exactly() {
    let rays = single_segment(Vec3::new(0.0, 1.0, 0.0), Vec3::NEG_Y, 5.0);
    let (e, _) = agree(&rays, &[disc_at_origin()], 0.65, None, 2.0);
    let area = std::f64::consts::PI * 0.25;
    assert!(
        (e[0].x - 1.0 / area).abs() < 1e-6,
        "one unit of power over π·0.5²: {}",
        e[0].x
    );
}

#[test]
fn needle_triangles_are_traced_not_dropped() {
    // 1 m long, 1e-5 m wide: thin, but far above the degeneracy threshold.
    let dir = tempfile::tempdir().unwrap();
    let mut positions = Vec::new();
    let mut indices = Vec::new();
    for i in 0..200 {
        let z = i as f32 * 2e-5 - 2e-3;
        let base = positions.len() as u32;
        positions.extend([
            Vec3::new(-0.5, 0.0, z),
            Vec3::new(0.5, 0.0, z),
            Vec3::new(0.5, 0.0, z + 1e-5),
        ]);
        indices.extend([base, base + 2, base + 1]);
    }
    let doc = GltfDocument {
        meshes: vec![MeshData {
            name: "needles".into(),
            positions,
            normals: None,
            indices,
            material: 0,
            ..MeshData::default()
        }],
        materials: vec![grey(0.5)],
        lights: vec![point_light(Vec3::new(0.0, 0.5, 0.0), 1.0)],
        ..GltfDocument::default()
    };
    let scene = load_scene(&write(dir.path(), "needles.gltf", &doc));
    assert_eq!(scene.triangles.len(), 200);
    assert_eq!(scene.report.degenerate_triangles, 0);
    let rays = trace(&scene, 20_000, 2);
    assert!(rays.iter().any(|s| s.landed));
}

#[test]
fn albedo_one_in_a_closed_box_stops_at_max_bounces_and_reports_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = GltfDocument {
        materials: vec![grey(1.0)],
        lights: vec![point_light(Vec3::ZERO, 1.0)],
        ..GltfDocument::default()
    };
    // Reflection is two-sided, so the faces' winding does not matter here.
    doc.meshes = closed_cube(0);
    let scene = load_scene(&write(dir.path(), "white-box.gltf", &doc));
    let bvh = bvh(&scene);
    let tracer = Tracer::new(&scene, &bvh);
    let (rays, stats) = trace_photons(
        &tracer,
        &TraceSettings {
            photons: 200,
            seed: 1,
            max_bounces: 10,
        },
        &|_| {},
    );
    assert_eq!(
        rays.len(),
        200 * 11,
        "every photon makes exactly max_bounces + 1 segments"
    );
    assert!(
        (stats.truncated_power.x - stats.emitted_power.x).abs() < 1e-4 * stats.emitted_power.x,
        "all power is cut off, and reported"
    );
}

#[test]
fn spot_light_leaves_points_outside_its_cone_dark() {
    use detp::output::gltf_writer::{LightData, PunctualLight};
    let dir = tempfile::tempdir().unwrap();
    let doc = GltfDocument {
        meshes: vec![square("floor", 0.0, 10.0, 0, 1.0)],
        materials: vec![grey(0.0)],
        lights: vec![PunctualLight {
            name: "spot".into(),
            kind: LightData::Spot {
                inner_cone: 0.2,
                outer_cone: 0.3,
            },
            color: Vec3::ONE,
            intensity: 1.0,
            position: Vec3::new(0.0, 1.0, 0.0),
            direction: Vec3::NEG_Y,
        }],
        ..GltfDocument::default()
    };
    let scene = load_scene(&write(dir.path(), "spot.gltf", &doc));
    let frame = |x: f32| Vec3::new(x, 0.0, 0.0) - scene.origin.as_vec3();
    // tan 0.3 ≈ 0.309: a disc of radius 0.02 at 0.1 is inside the cone, at 0.5 outside.
    let discs = [
        Disc {
            centre: frame(0.1),
            normal: Vec3::Y,
            radius: 0.02,
        },
        Disc {
            centre: frame(0.5),
            normal: Vec3::Y,
            radius: 0.02,
        },
    ];
    let e = scene_agree(&scene, 50_000, &discs);
    assert!(e[0].x > 0.0);
    assert_eq!(e[1], DVec3::ZERO);
}

#[test]
fn a_single_triangle_scene() {
    let dir = tempfile::tempdir().unwrap();
    let doc = GltfDocument {
        meshes: vec![MeshData {
            name: "one".into(),
            positions: vec![
                Vec3::new(-1.0, 0.0, -1.0),
                Vec3::new(0.0, 0.0, 1.0),
                Vec3::new(1.0, 0.0, -1.0),
            ],
            normals: None,
            indices: vec![0, 1, 2],
            material: 0,
            ..MeshData::default()
        }],
        materials: vec![grey(0.5)],
        lights: vec![point_light(Vec3::new(0.0, 1.0, 0.0), 1.0)],
        ..GltfDocument::default()
    };
    let scene = load_scene(&write(dir.path(), "one.gltf", &doc));
    let discs = points::samples(&scene, 50, 1).discs(0.05);
    assert!(scene_agree(&scene, 10_000, &discs)
        .iter()
        .any(|v| v.x > 0.0));
}

#[test]
fn directional_light_from_below_lights_only_undersides() {
    use detp::output::gltf_writer::{LightData, PunctualLight};
    let dir = tempfile::tempdir().unwrap();
    let doc = GltfDocument {
        meshes: vec![square("floor", 0.0, 2.0, 0, 1.0)],
        materials: vec![MaterialData {
            double_sided: true,
            ..grey(0.0)
        }],
        lights: vec![PunctualLight {
            name: "sun".into(),
            kind: LightData::Directional,
            color: Vec3::ONE,
            intensity: 10.0,
            position: Vec3::ZERO,
            direction: Vec3::Y,
        }],
        ..GltfDocument::default()
    };
    let scene = load_scene(&write(dir.path(), "from-below.gltf", &doc));
    let c = -scene.origin.as_vec3();
    let discs = [
        Disc {
            centre: c,
            normal: Vec3::Y,
            radius: 0.1,
        },
        Disc {
            centre: c,
            normal: Vec3::NEG_Y,
            radius: 0.1,
        },
    ];
    let e = scene_agree(&scene, 50_000, &discs);
    assert_eq!(e[0], DVec3::ZERO, "the top is dark");
    // A directional light of E = 10 W/m² straight up: the underside receives 10 W/m².
    assert!((e[1].x - 10.0).abs() < 1.0, "underside {}", e[1].x);
}

#[test]
fn a_scene_without_lights_emits_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let doc = GltfDocument {
        meshes: vec![square("floor", 0.0, 2.0, 0, 1.0)],
        materials: vec![grey(0.5)],
        ..GltfDocument::default()
    };
    let scene = load_scene(&write(dir.path(), "dark.gltf", &doc));
    let rays = trace(&scene, 1000, 1);
    assert!(rays.is_empty());
}

#[test]
fn a_light_inside_closed_geometry_lights_only_the_inside() {
    let dir = tempfile::tempdir().unwrap();
    let mut doc = GltfDocument {
        materials: vec![grey(0.5)],
        lights: vec![point_light(Vec3::ZERO, 1.0)],
        ..GltfDocument::default()
    };
    // Reflection is two-sided, so the faces' winding does not matter here.
    doc.meshes = closed_cube(0);
    let scene = load_scene(&write(dir.path(), "closed.gltf", &doc));
    let mut pts = Points::default();
    for (p, n) in [
        (Vec3::new(0.0, -1.0, 0.0), Vec3::Y),
        (Vec3::new(0.0, -1.0, 0.0), Vec3::NEG_Y),
        (Vec3::new(1.0, 0.2, 0.1), Vec3::X),
    ] {
        pts.positions.push(p - scene.origin.as_vec3());
        pts.normals.push(n);
    }
    let e = scene_agree(&scene, 50_000, &pts.discs(0.1));
    assert!(e[0].x > 0.0, "the inside of the floor is lit");
    assert_eq!(e[1], DVec3::ZERO, "the outside of the floor is dark");
    assert_eq!(e[2], DVec3::ZERO, "the outside of a wall is dark");
}

#[test]
fn an_all_black_scene_has_only_direct_light() {
    let dir = tempfile::tempdir().unwrap();
    let doc = GltfDocument {
        meshes: vec![
            square("floor", 0.0, 4.0, 0, 1.0),
            square("ceiling", 2.0, 4.0, 0, -1.0),
        ],
        materials: vec![grey(0.0)],
        lights: vec![point_light(Vec3::new(0.0, 1.0, 0.0), 1.0)],
        ..GltfDocument::default()
    };
    let scene = load_scene(&write(dir.path(), "black.gltf", &doc));
    let rays = trace(&scene, 20_000, 4);
    assert!(
        rays.iter().all(|s| s.depth == 0),
        "black surfaces reflect nothing"
    );
    let discs = points::samples(&scene, 100, 3).discs(0.1);
    let (e, _) = agree(&rays, &discs, 0.65, None, scene.bounding_radius());
    assert!(e.iter().any(|v| v.x > 0.0));
}

#[test]
fn emissive_surface_in_an_otherwise_empty_scene() {
    let dir = tempfile::tempdir().unwrap();
    let doc = GltfDocument {
        meshes: vec![
            square("lamp", 1.0, 1.0, 0, -1.0),
            square("floor", 0.0, 3.0, 1, 1.0),
        ],
        materials: vec![
            MaterialData {
                emission: Vec3::splat(2.0),
                ..grey(0.0)
            },
            grey(0.3),
        ],
        ..GltfDocument::default()
    };
    let scene = load_scene(&write(dir.path(), "lamp.gltf", &doc));
    let discs = points::samples(&scene, 200, 8).discs(0.05);
    let e = scene_agree(&scene, 30_000, &discs);
    assert!(e.iter().any(|v| v.x > 0.0));
}
