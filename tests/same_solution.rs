//! Paper §4: "for any given scene and set of rays, they will calculate the same solution".
//! Here: raw, sphere cache, disc indexing in Embree, in detp's own BVH and in the octree
//! find the identical set of (segment, disc) crossings and bit for bit the same irradiance,
//! on the Cornell box and a tree, for d ∈ {0.5, 1, 4, 16} % and Q ∈ {0.3, 0.65, 0.9}, over
//! whole discs and discs clipped by the geometry; streaming through either disc BVH equals
//! stored, for all segments and for the bounced ones only; the whole pipeline gives bit-identical irradiance with
//! every method, direct light either way, clipping on and off and a fixed or a per-point
//! radius; the crossings' rings (the nested radii d/2ˡ each point's radius is chosen from)
//! are the same bits in every method too; and the same holds on random discs and segments
//! (proptest).

mod common;

use common::*;
use detp::detp::clip::DiscSupport;
use detp::detp::{box_tree, disc_index, estimate, points, Method, MethodSettings};
use detp::embree::{Device, TriangleScene};
use detp::geom::Disc;
use detp::photon::{trace_photons, trace_subset, PhotonSubset, RaySet, TraceSettings, Tracer};
use detp::scene::Scene;
use glam::Vec3;
use proptest::prelude::*;

fn settings(scene: &Scene, q: f32) -> MethodSettings {
    MethodSettings {
        q,
        octree_depth: None,
        scene_radius: scene.bounding_radius(),
    }
}

/// Every method against `raw`, over whole discs and clipped ones, with one ring and with
/// the per-point radius's nested rings; the sphere cache at each Q.
fn check_all_methods(
    name: &str,
    scene: &Scene,
    bvh: &TriangleScene,
    rays: &RaySet,
    discs: &[Disc],
) {
    let whole = DiscSupport::whole(discs);
    let clipped = DiscSupport::clipped(discs, scene, bvh, 32, &|_| {});
    let wholes = check_methods_with(name, scene, rays, discs, &whole);
    let cut = check_methods_with(&format!("{name} clipped"), scene, rays, discs, &clipped);
    assert!(
        cut < wholes,
        "{name}: clipping removed no crossing ({cut} of {wholes})"
    );
    let levels = detp::estimate::AUTO_LEVELS;
    for (what, support) in [("whole", whole), ("clipped", clipped)] {
        let nested = support.with_levels(discs, levels);
        let name = format!("{name} {what}, {levels} rings");
        assert_eq!(check_methods_with(&name, scene, rays, discs, &nested), {
            if what == "whole" {
                wholes
            } else {
                cut
            }
        });
    }
}

/// Every method against `raw` over `support`; returns raw's crossing count.
fn check_methods_with(
    name: &str,
    scene: &Scene,
    rays: &RaySet,
    discs: &[Disc],
    support: &DiscSupport,
) -> u64 {
    let device = Device::new().unwrap();
    let (oracle, _) = estimate(
        Method::Raw,
        rays,
        discs,
        support,
        &settings(scene, 0.65),
        &device,
        true,
    )
    .unwrap();
    assert!(oracle.crossings > 0, "{name}: no crossings at all");
    let want = oracle.sorted_pairs();
    let runs = [
        (Method::SphereCache, 0.3),
        (Method::SphereCache, 0.65),
        (Method::SphereCache, 0.9),
        (Method::DiscEmbree, 0.65),
        (Method::DiscOctree, 0.65),
        (Method::DiscBvh, 0.65),
        (Method::BoxTree, 0.65),
    ];
    for (method, q) in runs {
        let name = format!("{name} Q={q}");
        let (got, _) = estimate(
            method,
            rays,
            discs,
            support,
            &settings(scene, q),
            &device,
            true,
        )
        .unwrap();
        assert_eq!(
            got.crossings, oracle.crossings,
            "{name} {method}: crossing count"
        );
        assert!(
            got.sorted_pairs() == want,
            "{name} {method}: crossing sets differ"
        );
        assert!(
            got.power == oracle.power,
            "{name} {method}: irradiance differs from raw"
        );
        if support.levels() > 1 {
            // The rings split the crossings: the innermost holds some, not all.
            let inner: f64 = got
                .power
                .iter()
                .skip(support.levels() - 1)
                .step_by(support.levels())
                .map(|p| p.x)
                .sum();
            let all: f64 = got.total_power().iter().map(|p| p.x).sum();
            assert!(inner < all, "{name} {method}: the rings hold nothing apart");
        }
        assert!(
            got.tests <= oracle.tests,
            "{name} {method}: more tests than raw"
        );
    }
    oracle.crossings
}

fn traced(path: &std::path::Path, photons: u64) -> (Scene, TriangleScene, RaySet) {
    let scene = load_scene(path);
    let bvh = bvh(&scene);
    let tracer = Tracer::new(&scene, &bvh);
    let (rays, _) = trace_photons(
        &tracer,
        &TraceSettings {
            photons,
            seed: 21,
            max_bounces: 100,
        },
        &|_| {},
    );
    drop(tracer);
    (scene, bvh, rays)
}

#[test]
fn cornell_box_all_methods_agree_exactly() {
    let path = cornell_path();
    let (scene, bvh, rays) = traced(&path, 20_000);
    let mut pts = points::vertices(&scene);
    let sampled = points::samples(&scene, 600, 4);
    pts.positions.extend(sampled.positions);
    pts.normals.extend(sampled.normals);
    for fraction in [0.005f32, 0.01, 0.04, 0.16] {
        let radius = fraction * scene.bounds.diagonal();
        check_all_methods(
            &format!("cornell d={fraction}"),
            &scene,
            &bvh,
            &rays,
            &pts.discs(radius),
        );
    }
}

#[test]
fn tree_all_methods_agree_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let doc = detp::generate::tree::tree_scene(&detp::generate::tree::TreeSettings {
        triangles: 4000,
        seed: 2,
    })
    .unwrap();
    let path = write(dir.path(), "tree.glb", &doc);
    let (scene, bvh, rays) = traced(&path, 20_000);
    let pts = points::vertices(&scene);
    for fraction in [0.005f32, 0.01, 0.04, 0.16] {
        let radius = fraction * scene.bounds.diagonal();
        check_all_methods(
            &format!("tree d={fraction}"),
            &scene,
            &bvh,
            &rays,
            &pts.discs(radius),
        );
    }
}

#[test]
fn streaming_equals_stored_rays_at_any_thread_count_in_both_disc_bvhs_and_the_box_tree() {
    let path = cornell_path();
    let scene = load_scene(&path);
    let bvh = bvh(&scene);
    let tracer = Tracer::new(&scene, &bvh);
    let settings = TraceSettings {
        photons: 30_000,
        seed: 5,
        max_bounces: 100,
    };
    let discs = points::samples(&scene, 500, 1).discs(0.02 * scene.bounds.diagonal());
    let device = Device::new().unwrap();
    let (all_rays, _) = trace_photons(&tracer, &settings, &|_| {});
    for (min_depth, support) in [
        (0, DiscSupport::whole(&discs)),
        (1, DiscSupport::clipped(&discs, &scene, &bvh, 32, &|_| {})),
    ] {
        let subset = PhotonSubset { first: 3, step: 16 };
        let (rays, _) = trace_subset(&tracer, &settings, subset, min_depth, &|_| {});
        if min_depth == 0 {
            // Batch 3 of 16 is what splitting the whole run's rays gives.
            assert!(
                detp::detp::batches::split(&all_rays, 0, detp::detp::batches::BATCHES)[3] == rays
            );
        } else {
            assert!(rays.iter().all(|s| s.depth >= 1) && !rays.is_empty());
        }
        let embree = disc_index::DiscIndex::new(&device, &discs, &support).unwrap();
        let stored = disc_index::estimate(&rays, &embree, false);
        let native = disc_index::DiscIndex::native(&discs, &support).unwrap();
        for (index, threads) in [(&embree, 1), (&embree, 2), (&native, 1), (&native, 2)] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let (streamed, _) = pool.install(|| {
                disc_index::estimate_streaming(
                    &tracer,
                    &settings,
                    index,
                    subset,
                    min_depth,
                    &|_| {},
                )
            });
            assert!(
                streamed.power == stored.power,
                "{threads} threads, depth ≥ {min_depth}, native BVH {}: streaming differs from \
                 Embree's BVH on stored rays",
                index.native_bytes().is_some()
            );
            assert_eq!(streamed.crossings, stored.crossings);
        }
        // The box tree splits its work where lists are long: over the whole run's rays,
        // at one thread and three, it gives the BVH's bits.
        let tree = box_tree::BoxTree::build(&discs);
        let whole_run = disc_index::estimate(&all_rays, &embree, false);
        for threads in [1, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let (found, stats) =
                pool.install(|| box_tree::estimate(&all_rays, &discs, &tree, &support, false));
            assert!(
                stats.peak_path_segments > 4096,
                "the tree never split its work"
            );
            assert!(
                found.power == whole_run.power,
                "{threads} threads, depth ≥ {min_depth}: the box tree differs from the BVH"
            );
            assert_eq!(found.crossings, whole_run.crossings);
        }
    }
}

#[test]
fn the_pipeline_gives_the_same_irradiance_with_every_method_in_every_mode() {
    use detp::estimate::{estimate, DirectMode, MethodChoice, Options};
    let scene = load_scene(&cornell_path());
    let bvh = bvh(&scene);
    let pts = points::samples(&scene, 300, 9);
    let radii = [points::Radius::Relative(0.02), points::Radius::Auto];
    for (direct, clip_sectors, radius) in [DirectMode::ShadowRays, DirectMode::Detp]
        .into_iter()
        .flat_map(|d| [0, 32].map(|k| (d, k)))
        .flat_map(|(d, k)| radii.map(|r| (d, k, r)))
    {
        let run = |method| {
            let options = Options {
                method: MethodChoice::Fixed(method),
                photons: 40_000,
                radius,
                direct,
                clip_sectors,
                ..Options::default()
            };
            estimate(&scene, &bvh, &pts, &options, &|_| {}).unwrap()
        };
        let oracle = run(Method::Raw);
        assert!(oracle.irradiance.iter().any(|e| e.x > 0.0));
        assert!(oracle
            .bias
            .iter()
            .all(|b| b.is_finite() && b.min_element() >= 0.0));
        for method in [
            Method::SphereCache,
            Method::DiscEmbree,
            Method::DiscOctree,
            Method::DiscBvh,
            Method::BoxTree,
        ] {
            let got = run(method);
            assert!(
                same_values(&got, &oracle),
                "{method}, direct {direct}, {clip_sectors} sectors, radius {radius}: differs from raw"
            );
        }
    }
}

#[test]
fn a_run_over_kept_rays_gives_the_bits_of_tracing_the_photons_again() {
    // A strided picture's second pass: the first run, at some points, keeps its rays; a run
    // at other points counts them instead of tracing, and must give exactly what tracing
    // the same photons again gives — radius per point or fixed, either direct mode, and
    // whatever method each run picks for its own points.
    use detp::estimate::{estimate, DirectMode, Options};
    let scene = load_scene(&cornell_path());
    let bvh = bvh(&scene);
    let (first_points, second_points) = (
        points::samples(&scene, 400, 3),
        points::samples(&scene, 60, 4),
    );
    for (direct, radius) in [
        (DirectMode::ShadowRays, points::Radius::Auto),
        (DirectMode::Detp, points::Radius::Relative(0.02)),
    ] {
        let options = Options {
            photons: 60_000,
            radius,
            direct,
            ..Options::default()
        };
        let keeping = Options {
            keep_rays: true,
            ..options.clone()
        };
        let mut first = estimate(&scene, &bvh, &first_points, &keeping, &|_| {}).unwrap();
        let streamed = estimate(&scene, &bvh, &first_points, &options, &|_| {}).unwrap();
        assert_eq!(
            first.irradiance, streamed.irradiance,
            "{direct}: keeping changed the first run"
        );
        let kept = first.kept_rays.take().expect("the rays fit: they are kept");
        assert!(kept.segments() > 60_000, "{kept:?}");
        let again = estimate(&scene, &bvh, &second_points, &options, &|_| {}).unwrap();
        // Rays of other photons are refused, not counted.
        let other_seed = Options {
            kept_rays: Some(kept.clone()),
            seed: options.seed + 1,
            ..options.clone()
        };
        assert!(estimate(&scene, &bvh, &second_points, &other_seed, &|_| {}).is_err());
        let counted = Options {
            kept_rays: Some(kept),
            ..options.clone()
        };
        let from_kept = estimate(&scene, &bvh, &second_points, &counted, &|_| {}).unwrap();
        assert_eq!(from_kept.radius, again.radius, "{direct}");
        assert!(
            same_values(&from_kept, &again),
            "{direct}, radius {radius}: the kept rays' run differs from tracing again"
        );
        assert!(from_kept.irradiance.iter().any(|e| e.x > 0.0));
    }
}

/// Whether two estimates give every point the same bits: irradiance, standard error, bias
/// and disc radius.
fn same_values(a: &detp::estimate::Estimate, b: &detp::estimate::Estimate) -> bool {
    a.irradiance == b.irradiance
        && a.standard_error == b.standard_error
        && a.bias == b.bias
        && a.disc_radius == b.disc_radius
}

fn unit(v: Vec3) -> Vec3 {
    v.normalize_or(Vec3::Z)
}

prop_compose! {
    fn segment()(o in prop::array::uniform3(-2.0f32..2.0), d in prop::array::uniform3(-1.0f32..1.0), t in 0.0f32..5.0) -> (Vec3, Vec3, f32) {
        (Vec3::from(o), unit(Vec3::from(d)), t)
    }
}

prop_compose! {
    fn disc()(c in prop::array::uniform3(-1.5f32..1.5), n in prop::array::uniform3(-1.0f32..1.0)) -> (Vec3, Vec3) {
        (Vec3::from(c), unit(Vec3::from(n)))
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn random_discs_and_segments_agree(
        segments in prop::collection::vec(segment(), 1..400),
        centres in prop::collection::vec(disc(), 1..120),
        radius in 0.01f32..1.0,
        q in 0.2f32..0.95,
    ) {
        let mut rays = RaySet::default();
        for (i, (o, d, t)) in segments.iter().enumerate() {
            rays.push(&detp::photon::Segment { origin: *o, direction: *d, t_hit: *t, t_end: *t, power: Vec3::splat(1.0 + i as f32), depth: 0, landed: true });
        }
        let discs: Vec<Disc> = centres.iter().map(|(c, n)| Disc { centre: *c, normal: *n, radius }).collect();
        let device = Device::new().unwrap();
        let s = MethodSettings { q, octree_depth: None, scene_radius: 2.0 * 3f32.sqrt() };
        let whole = DiscSupport::whole(&discs);
        let (oracle, _) = estimate(Method::Raw, &rays, &discs, &whole, &s, &device, true).unwrap();
        for method in [
            Method::SphereCache,
            Method::DiscEmbree,
            Method::DiscOctree,
            Method::DiscBvh,
            Method::BoxTree,
        ] {
            let (got, _) = estimate(method, &rays, &discs, &whole, &s, &device, true).unwrap();
            prop_assert_eq!(got.sorted_pairs(), oracle.sorted_pairs(), "{}", method);
            prop_assert!(got.power == oracle.power, "{}", method);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(8))]
    #[test]
    fn random_scenes_traced_agree(
        triangles in prop::collection::vec(prop::array::uniform3(prop::array::uniform3(-1.0f32..1.0)), 4..40),
        light in prop::array::uniform3(-0.5f32..0.5),
        radius in 0.02f32..0.4,
        seed in 0u64..1000,
    ) {
        use detp::output::gltf_writer::{GltfDocument, MeshData};
        let dir = tempfile::tempdir().unwrap();
        let mut positions = Vec::new();
        for t in &triangles {
            positions.extend(t.iter().map(|v| Vec3::from(*v)));
        }
        let indices = (0..positions.len() as u32).collect();
        let doc = GltfDocument {
            meshes: vec![MeshData { name: "soup".into(), positions, normals: None, indices, material: 0, ..MeshData::default() }],
            materials: vec![material("grey", 0.7)],
            lights: vec![point_light(Vec3::from(light), 1.0)],
            ..GltfDocument::default()
        };
        let path = write(dir.path(), "soup.glb", &doc);
        let scene = load_scene(&path);
        prop_assume!(!scene.triangles.is_empty());
        let bvh = bvh(&scene);
        let tracer = Tracer::new(&scene, &bvh);
        let (rays, _) = trace_photons(&tracer, &TraceSettings { photons: 3000, seed, max_bounces: 100 }, &|_| {});
        let discs = points::samples(&scene, 200, seed).discs(radius);
        let device = Device::new().unwrap();
        let s = settings(&scene, 0.65);
        for support in [DiscSupport::whole(&discs), DiscSupport::clipped(&discs, &scene, &bvh, 16, &|_| {})] {
            let (oracle, _) = estimate(Method::Raw, &rays, &discs, &support, &s, &device, true).unwrap();
            for method in [
            Method::SphereCache,
            Method::DiscEmbree,
            Method::DiscOctree,
            Method::DiscBvh,
            Method::BoxTree,
        ] {
                let (got, _) = estimate(method, &rays, &discs, &support, &s, &device, true).unwrap();
                prop_assert_eq!(got.sorted_pairs(), oracle.sorted_pairs(), "{}", method);
                prop_assert!(got.power == oracle.power, "{}", method);
            }
        }
    }
}

#[test]
fn auto_leaves_the_box_tree_for_a_streaming_index_where_its_lists_would_pass_the_memory_limit() {
    use detp::estimate::{estimate, MethodChoice, Options};
    let scene = load_scene(&cornell_path());
    let bvh = bvh(&scene);
    let pts = points::samples(&scene, 10_000, 4);
    let run = |memory_limit| {
        let options = Options {
            method: MethodChoice::Auto,
            photons: 2_000_000,
            memory_limit,
            ..Options::default()
        };
        estimate(&scene, &bvh, &pts, &options, &|_| {}).unwrap()
    };
    let roomy = run(Options::default().memory_limit);
    assert_eq!(roomy.stats["method"], "box-tree");
    // 64 MB holds the per-point sums (10⁴ points × 6 radii × 16 batches × 24 B = 23 MB)
    // and a disc BVH, but half of it not the box tree's stored batch and lists (≈ 4·10⁵
    // segments a batch, 45 B stored and 44 B × 4.5 a thread listed: over 100 MB).
    let tight = run(64 << 20);
    let method = tight.stats["method"].as_str().unwrap();
    assert!(
        method == "disc-bvh" || method == "disc-embree",
        "auto chose {method} under a 64 MB limit"
    );
    assert!(
        same_values(&tight, &roomy),
        "{method} differs from the box tree"
    );
}
