//! `--near-paths`: the points with other geometry within the outer radius are path-traced
//! and combined with DETP by their error bars. Against the dining room's committed
//! path-traced reference (independent of DETP) the combination must cut the error where
//! the pockets made it; `auto` takes the nearest geometry first within its budget; the
//! result must not depend on the thread count or the DETP method (shards: tests/shards.rs);
//! runs that cannot take it refuse it.

mod common;

use common::{detp, generated};
use detp::detp::points::{from_csv, Points};
use detp::detp::Method;
use detp::embree::TriangleScene;
use detp::estimate::near::{AUTO_PATHS_PER_POINT, PHOTONS_PER_AUTO_PATH};
use detp::estimate::{estimate, Estimate, MethodChoice, NearPathCount, Options};
use detp::scene::Scene;
use std::path::Path;

fn reference_path() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/accuracy/dining-reference.csv")
}

/// The reference's points and, per point, its irradiance and standard error summed over
/// the channels.
fn reference(scene: &Scene) -> (Points, Vec<(f64, f64)>) {
    let text = std::fs::read_to_string(reference_path()).unwrap();
    // Its first six columns are the points, as a points file has them.
    let dir = tempfile::tempdir().unwrap();
    let points_file = dir.path().join("points.csv");
    let columns: Vec<String> = text
        .lines()
        .map(|line| line.split(',').take(6).collect::<Vec<_>>().join(","))
        .collect();
    std::fs::write(&points_file, columns.join("\n") + "\n").unwrap();
    let points = from_csv(&points_file, scene).unwrap();
    let values = text
        .lines()
        .skip(1)
        .map(|line| {
            let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            (v[6] + v[7] + v[8], v[9] + v[10] + v[11])
        })
        .collect();
    (points, values)
}

fn run(scene: &Scene, bvh: &TriangleScene, points: &Points, options: Options) -> Estimate {
    estimate(scene, bvh, points, &options, &|_| {}).unwrap()
}

/// Weighted relative RMSE on the channel sums, and the share of points within two stated
/// errors (the reference's own included).
fn error_and_coverage(e: &Estimate, truth: &[(f64, f64)]) -> (f64, f64) {
    let stated = e.stated_error();
    let (mut squared, mut total, mut within) = (0.0, 0.0, 0);
    for (i, &(r, r_se)) in truth.iter().enumerate() {
        let value = e.irradiance[i].element_sum();
        squared += (value - r) * (value - r);
        total += r * r;
        let bar = (stated[i].element_sum().powi(2) + r_se * r_se).sqrt();
        within += usize::from((value - r).abs() <= 2.0 * bar);
    }
    ((squared / total).sqrt(), within as f64 / truth.len() as f64)
}

#[test]
fn near_paths_cut_the_dining_rooms_error_against_its_reference() {
    let (scene, bvh) = generated("dining");
    let (points, truth) = reference(&scene);
    let options = Options {
        photons: 4_000_000,
        seed: 2,
        near_paths: NearPathCount::Fixed(0),
        ..Options::default()
    };
    let plain = run(&scene, &bvh, &points, options.clone());
    let near = run(
        &scene,
        &bvh,
        &points,
        Options {
            near_paths: NearPathCount::Fixed(1024),
            ..options
        },
    );
    let (plain_error, _) = error_and_coverage(&plain, &truth);
    let (near_error, near_within) = error_and_coverage(&near, &truth);
    // Measured at seeds 1–3: 2.10 / 2.34 / 3.62 % without, 1.28 / 1.30 / 1.39 % with.
    assert!(
        near_error < 0.75 * plain_error,
        "with near paths {near_error} against {plain_error} without"
    );
    assert!(near_within >= 0.93, "{near_within} within 2 err");
    let changed = (0..truth.len())
        .filter(|&i| near.irradiance[i] != plain.irradiance[i])
        .count();
    let counted = near.stats["near_paths"]["points"].as_u64().unwrap() as usize;
    // A point keeps its DETP value only where both sides stated every channel exact.
    assert!(
        changed <= counted && changed * 10 >= counted * 9,
        "{changed} of {counted}"
    );
    assert!(
        counted > 20 && counted < 128,
        "{counted} points by other geometry"
    );
    assert_eq!(
        near.stats["near_paths"]["points_by_other_geometry"].as_u64(),
        Some(counted as u64)
    );
}

#[test]
fn auto_paths_take_the_nearest_geometry_first_within_the_budget() {
    let (scene, bvh) = generated("dining");
    let (points, _) = reference(&scene);
    // A budget of 5 points' paths, of the ~60 by other geometry.
    let photons = 5 * PHOTONS_PER_AUTO_PATH * u64::from(AUTO_PATHS_PER_POINT) + 7;
    let with = |near_paths| {
        run(
            &scene,
            &bvh,
            &points,
            Options {
                photons,
                near_paths,
                ..Options::default()
            },
        )
    };
    let auto = with(NearPathCount::Auto);
    let plain = with(NearPathCount::Fixed(0));
    let stats = &auto.stats["near_paths"];
    assert_eq!(stats["points"].as_u64(), Some(5));
    assert_eq!(stats["paths_per_point"].as_u64(), Some(4096));
    let near_points = stats["points_by_other_geometry"].as_u64().unwrap();
    assert!(near_points > 20, "{near_points}");
    // The five are the points nearest to other geometry, measured here independently: the
    // distance from each point to the triangles of other surfaces, by brute force.
    let changed: Vec<usize> = (0..points.len())
        .filter(|&i| auto.irradiance[i] != plain.irradiance[i])
        .collect();
    assert!(!changed.is_empty() && changed.len() <= 5, "{changed:?}");
    let d = auto.radius;
    let distance = |i: usize| -> f32 {
        let (p, n) = (points.positions[i], points.normals[i]);
        (0..scene.triangle_count() as u32)
            .filter_map(|t| {
                let [a, b, c] = scene.triangle_vertices(t);
                let facing = (b - a).cross(c - a).normalize_or_zero();
                let tolerance = 1e-4 * scene.bounds.diagonal();
                let own = facing.dot(n).abs() > 0.999 && (a - p).dot(facing).abs() < tolerance;
                let behind = [a, b, c].iter().all(|&v| (v - p).dot(n) < tolerance);
                (!own && !behind).then(|| brute_distance(p, a, b, c))
            })
            .fold(f32::INFINITY, f32::min)
    };
    let mut by_distance: Vec<(f32, usize)> = (0..points.len())
        .map(|i| (distance(i), i))
        .filter(|&(x, _)| x < d)
        .collect();
    by_distance.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let nearest: Vec<usize> = by_distance.iter().take(5).map(|&(_, i)| i).collect();
    for i in &changed {
        assert!(
            nearest.contains(i),
            "point {i} changed ({}); the nearest are {:?}",
            distance(*i),
            &by_distance[..8]
        );
    }
}

/// Distance from `p` to triangle (a, b, c) by sampling its barycentric grid finely and
/// its edges exactly: an independent check of the exact closest-point routine, good to
/// a fraction of a millimetre on the dining room's triangles.
fn brute_distance(p: glam::Vec3, a: glam::Vec3, b: glam::Vec3, c: glam::Vec3) -> f32 {
    let segment = |u: glam::Vec3, v: glam::Vec3| {
        let t = ((p - u).dot(v - u) / (v - u).length_squared().max(1e-30)).clamp(0.0, 1.0);
        (u + (v - u) * t - p).length()
    };
    let n = (b - a).cross(c - a);
    let inside = n.length_squared() > 0.0 && {
        let q = p - n * ((p - a).dot(n) / n.length_squared());
        let side = |u: glam::Vec3, v: glam::Vec3| (v - u).cross(q - u).dot(n) >= 0.0;
        side(a, b) && side(b, c) && side(c, a)
    };
    let edges = segment(a, b).min(segment(b, c)).min(segment(c, a));
    if inside {
        ((p - a).dot(n) / n.length()).abs().min(edges)
    } else {
        edges
    }
}

#[test]
fn near_paths_give_the_same_bits_at_any_thread_count_and_for_every_method() {
    let (scene, bvh) = generated("dining");
    let (all, _) = reference(&scene);
    let points = Points {
        positions: all.positions[..64].to_vec(),
        normals: all.normals[..64].to_vec(),
        world: all.world[..64].to_vec(),
    };
    let with = |method: Method, threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                run(
                    &scene,
                    &bvh,
                    &points,
                    Options {
                        photons: 200_000,
                        method: MethodChoice::Fixed(method),
                        near_paths: NearPathCount::Fixed(256),
                        ..Options::default()
                    },
                )
            })
    };
    let first = with(Method::DiscEmbree, 1);
    assert!(first.stats["near_paths"]["points"].as_u64().unwrap() > 0);
    for (method, threads) in [
        (Method::DiscEmbree, 3),
        (Method::BoxTree, 2),
        (Method::Raw, 1),
    ] {
        let other = with(method, threads);
        assert_eq!(
            first.irradiance, other.irradiance,
            "{method} at {threads} threads"
        );
        assert_eq!(first.standard_error, other.standard_error);
        assert_eq!(first.bias, other.bias);
    }
}

#[test]
fn peers_refuse_a_path_count_and_bad_counts_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let scene = common::cornell_path();
    let scene = scene.to_str().unwrap();
    let out = dir.path().join("e.csv");
    let args = |extra: &[&'static str]| {
        let mut args = vec![
            "irradiance",
            scene,
            "--samples",
            "20",
            "--photons",
            "1e4",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend(extra.iter().copied());
        args
    };
    for (extra, says) in [
        (
            &["--near-paths", "64", "--method", "photon-map"][..],
            "states none",
        ),
        (
            &["--near-paths", "64", "--method", "landing"][..],
            "states none",
        ),
        (&["--near-paths", "many"][..], "not a path count"),
    ] {
        let args = args(extra);
        let output = detp(&args);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
        assert!(!out.exists());
    }
    // auto, the default, leaves the peers their own estimate.
    let output = detp(&args(&["--method", "photon-map"]));
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}
