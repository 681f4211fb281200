//! The photon tracer writes exactly the segments of the plain algorithm: one photon after
//! the other, each path followed segment by segment with a first-hit and a second-hit
//! query (paper §2.1), written out here from the library's public pieces. Byte-equal ray
//! sets, whatever the chunking, the thread count, the depths kept or the BVH's build
//! quality.

mod common;

use detp::embree::{BuildQuality, Device, TriangleScene};
use detp::generate::{forest, room, tree};
use detp::geom::{offset_off_surface, sphere_exit};
use detp::photon::{
    cosine_hemisphere, trace_subset, PhotonRng, PhotonSubset, RaySet, Segment, TraceSettings,
    Tracer,
};
use detp::scene::Scene;
use glam::Vec3;

/// The segments of `settings.photons` photons traced one at a time by the plain loop,
/// keeping those of depth `keep_from` or more.
fn plain_trace(
    scene: &Scene,
    bvh: &TriangleScene,
    settings: &TraceSettings,
    keep_from: u8,
) -> RaySet {
    let tracer = Tracer::new(scene, bvh);
    let extent = scene.extent();
    let centre = scene.bounds.centre();
    let bound = 2.0 * scene.bounding_radius().max(f32::MIN_POSITIVE);
    let margin = extent * (1.0 / 16384.0);
    let mut out = RaySet::default();
    for index in 0..settings.photons {
        let mut rng = PhotonRng::for_photon(settings.seed, index);
        let Some(e) = tracer
            .emitters()
            .emit(scene, index, settings.photons, &mut rng)
        else {
            continue;
        };
        let (mut origin, mut direction, mut power) = (e.origin, e.direction, e.power);
        for depth in 0..=settings.max_bounces {
            let tag = (index as u32 ^ settings.seed as u32)
                ^ (u32::from(depth) << 26)
                ^ ((index >> 32) as u32).rotate_left(13);
            let keep = |out: &mut RaySet, s: Segment| {
                if s.depth >= keep_from {
                    out.push(&s)
                }
            };
            let Some(hit) = bvh.intersect_tagged(origin, direction, 0.0, f32::INFINITY, tag) else {
                let t = sphere_exit(origin, direction, centre, bound);
                if t > 0.0 {
                    keep(
                        &mut out,
                        Segment {
                            origin,
                            direction,
                            t_hit: t,
                            t_end: t,
                            power,
                            depth,
                            landed: false,
                        },
                    );
                }
                break;
            };
            let point = origin + hit.t * direction;
            let n = hit.normal.normalize();
            let facing = if n.dot(direction) < 0.0 { n } else { -n };
            let through = offset_off_surface(point, -facing, extent);
            let t_end = match bvh.intersect_tagged(through, direction, 0.0, f32::INFINITY, !tag) {
                Some(second) => {
                    let lift = (through - point).dot(-facing);
                    let cos = direction.dot(-facing).max(1e-6);
                    let t_second = hit.t + lift / cos + second.t;
                    t_second - margin.min(0.5 * (t_second - hit.t)).max(0.0)
                }
                None => sphere_exit(origin, direction, centre, bound).max(hit.t),
            };
            keep(
                &mut out,
                Segment {
                    origin,
                    direction,
                    t_hit: hit.t,
                    t_end,
                    power,
                    depth,
                    landed: true,
                },
            );
            let albedo = scene.albedo_at(hit.triangle, hit.u, hit.v);
            let survival = albedo.max_element().min(1.0);
            if depth == settings.max_bounces || survival <= 0.0 || rng.uniform() >= survival {
                break;
            }
            power *= albedo / survival;
            direction = cosine_hemisphere(facing, &mut rng);
            origin = offset_off_surface(point, facing, extent);
        }
    }
    out
}

fn built(scene: &Scene, quality: BuildQuality) -> TriangleScene {
    detp::bvh::build(&Device::new().unwrap(), scene, quality).unwrap()
}

fn traced(
    scene: &Scene,
    bvh: &TriangleScene,
    settings: &TraceSettings,
    keep_from: u8,
    threads: usize,
) -> RaySet {
    let tracer = Tracer::new(scene, bvh);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| trace_subset(&tracer, settings, PhotonSubset::ALL, keep_from, &|_| {}).0)
}

/// Bit patterns of every field, so that equal means byte-equal (NaN and −0 included).
fn bits(rays: &RaySet) -> Vec<[u32; 12]> {
    rays.iter()
        .map(|s| {
            [
                s.origin.x,
                s.origin.y,
                s.origin.z,
                s.direction.x,
                s.direction.y,
                s.direction.z,
                s.t_hit,
                s.t_end,
                s.power.x,
                s.power.y,
                s.power.z,
            ]
            .map(f32::to_bits)
            .iter()
            .copied()
            .chain([u32::from(s.depth) | u32::from(s.landed) << 8])
            .collect::<Vec<_>>()
            .try_into()
            .unwrap()
        })
        .collect()
}

/// The tracer against the plain loop on `scene`, for every depth kept, thread count and
/// build quality.
fn check(scene: &Scene, photons: u64, seed: u64) {
    let settings = TraceSettings {
        photons,
        seed,
        max_bounces: 100,
    };
    let high = built(scene, BuildQuality::High);
    for keep_from in [0u8, 1] {
        let plain = bits(&plain_trace(scene, &high, &settings, keep_from));
        assert!(
            plain.len() as u64 > photons / 20,
            "{}: too few segments to test",
            scene.source.display()
        );
        for threads in [1, 2] {
            let fast = bits(&traced(scene, &high, &settings, keep_from, threads));
            assert_eq!(
                fast.len(),
                plain.len(),
                "{}: keep_from {keep_from}, {threads} threads",
                scene.source.display()
            );
            let first_difference = fast.iter().zip(&plain).position(|(a, b)| a != b);
            assert_eq!(
                first_difference,
                None,
                "{}: keep_from {keep_from}, {threads} threads",
                scene.source.display()
            );
        }
    }
    let all = bits(&traced(scene, &high, &settings, 0, 2));
    for quality in [BuildQuality::Low, BuildQuality::Medium] {
        let other = bits(&traced(scene, &built(scene, quality), &settings, 0, 2));
        assert!(
            other == all,
            "{}: {quality:?} BVH traces other segments than High",
            scene.source.display()
        );
    }
}

#[test]
fn cornell_box_photons_match_the_plain_loop() {
    check(&common::load_scene(&common::cornell_path()), 30_000, 11);
}

#[test]
fn room_photons_match_the_plain_loop() {
    let dir = tempfile::tempdir().unwrap();
    let path = common::write(dir.path(), "room.gltf", &room::room_scene());
    check(&common::load_scene(&path), 20_000, 3);
}

#[test]
fn sunlit_tree_photons_match_the_plain_loop() {
    let dir = tempfile::tempdir().unwrap();
    let doc = tree::tree_scene(&tree::TreeSettings {
        triangles: 20_000,
        seed: 2,
    })
    .unwrap();
    let path = common::write(dir.path(), "tree.glb", &doc);
    check(&common::load_scene(&path), 40_000, 5);
}

#[test]
fn instanced_forest_under_a_sky_matches_the_plain_loop() {
    let dir = tempfile::tempdir().unwrap();
    let doc = forest::forest_scene(&forest::ForestSettings {
        trees: 9,
        triangles_per_tree: 2_000,
        seed: 4,
        baked: false,
    })
    .unwrap();
    let path = common::write(dir.path(), "forest.glb", &doc);
    let scene = common::load_scene(&path).with_sky(30.0);
    assert!(!scene.instanced.is_empty());
    check(&scene, 30_000, 9);
}

#[test]
fn a_photon_count_that_is_not_a_whole_number_of_chunks_matches_too() {
    let scene = common::load_scene(&common::cornell_path());
    let photons = 2 * detp::photon::TRACE_CHUNK + 37;
    let settings = TraceSettings {
        photons,
        seed: 1,
        max_bounces: 3,
    };
    let bvh = built(&scene, BuildQuality::Medium);
    assert!(
        bits(&traced(&scene, &bvh, &settings, 0, 2))
            == bits(&plain_trace(&scene, &bvh, &settings, 0))
    );
}

#[test]
fn points_of_the_plain_loop_are_where_photons_land() {
    // The oracle itself against geometry: a landed segment's end lies past its landing and
    // its landing point on a surface (the Cornell box's walls bound every path).
    let scene = common::load_scene(&common::cornell_path());
    let bvh = built(&scene, BuildQuality::High);
    let settings = TraceSettings {
        photons: 2_000,
        seed: 2,
        max_bounces: 100,
    };
    let rays = plain_trace(&scene, &bvh, &settings, 0);
    let half = 0.5 * (scene.bounds.max - scene.bounds.min) + Vec3::splat(1e-3 * scene.extent());
    for s in rays.iter().filter(|s| s.landed) {
        assert!(s.t_end >= s.t_hit);
        let p = s.origin + s.t_hit * s.direction - scene.bounds.centre();
        assert!(p.abs().cmple(half).all(), "landing {p} outside the box");
    }
}

#[test]
fn photons_answered_from_recorded_hits_are_the_traced_photons() {
    // `detp bench trace` times the tracer's own work by handing back the BVH's recorded
    // answers: that must be the very same photons, asking the very same queries.
    let dir = tempfile::tempdir().unwrap();
    let path = common::write(dir.path(), "room.gltf", &room::room_scene());
    let scene = common::load_scene(&path);
    let bvh = built(&scene, BuildQuality::Medium);
    let tracer = Tracer::new(&scene, &bvh);
    let settings = TraceSettings {
        photons: 3_000,
        seed: 8,
        max_bounces: 100,
    };
    for keep_from in [0u8, 1] {
        let mut traced = RaySet::default();
        let mut answered = RaySet::default();
        let mut queries = 0u64;
        for index in 0..settings.photons {
            let mut asked = Vec::new();
            let stats = tracer.trace_photon(index, &settings, keep_from, &mut |s| traced.push(&s));
            tracer.trace_photon_answered(
                index,
                &settings,
                keep_from,
                &mut |_| {},
                &mut |o, d, tag| {
                    let hit = bvh.intersect_tagged(o, d, 0.0, f32::INFINITY, tag);
                    asked.push(((o, d, tag), hit));
                    hit
                },
            );
            assert_eq!(asked.len() as u64, stats.rays_cast);
            queries += stats.rays_cast;
            let mut replies = asked.into_iter();
            tracer.trace_photon_answered(
                index,
                &settings,
                keep_from,
                &mut |s| answered.push(&s),
                &mut |o, d, tag| {
                    let (query, hit) = replies.next().expect("no more queries than recorded");
                    assert_eq!(query, (o, d, tag), "photon {index} asked another query");
                    hit
                },
            );
            assert!(
                replies.next().is_none(),
                "photon {index} asked fewer queries"
            );
        }
        assert!(queries > 2 * settings.photons);
        assert!(bits(&answered) == bits(&traced), "keep_from {keep_from}");
    }
}

#[test]
fn a_photon_that_hits_nothing_leaves_once_at_the_bound() {
    // Every query answered "no hit": one segment a photon, from the light to where it
    // leaves the sphere of twice the scene's circumscribed radius, with the light's power.
    let scene = common::load_scene(&common::cornell_path());
    let bvh = built(&scene, BuildQuality::Medium);
    let tracer = Tracer::new(&scene, &bvh);
    let settings = TraceSettings {
        photons: 500,
        seed: 3,
        max_bounces: 100,
    };
    let centre = scene.bounds.centre();
    let bound = 2.0 * scene.bounding_radius();
    for index in 0..settings.photons {
        let mut rng = PhotonRng::for_photon(settings.seed, index);
        let emitted = tracer
            .emitters()
            .emit(&scene, index, settings.photons, &mut rng)
            .unwrap();
        let mut segments = Vec::new();
        let stats = tracer.trace_photon_answered(
            index,
            &settings,
            0,
            &mut |s| segments.push(s),
            &mut |_, _, _| None,
        );
        assert_eq!(stats.rays_cast, 1);
        let [s] = segments[..] else {
            panic!("photon {index}: {} segments", segments.len());
        };
        assert_eq!(
            (s.origin, s.direction, s.power),
            (emitted.origin, emitted.direction, emitted.power)
        );
        assert!(!s.landed && s.depth == 0 && s.t_hit == s.t_end);
        let leaves = s.origin + s.t_end * s.direction;
        assert!(
            ((leaves - centre).length() - bound).abs() < 1e-5 * bound,
            "photon {index} leaves at {leaves}, off the bound"
        );
    }
}
