//! `detp compare` and the peers it runs, against independent truths: the files and rows
//! the sweep promises on the Cornell box, with numbers that behave (every DETP method the
//! same error, errors falling with photons and paths, one direct light for all); the
//! landing estimator on a black plane under a point light against the disc-averaged
//! closed form; and landing + direct light against per-point path tracing in a closed box.

mod common;

use common::*;
use detp::detp::points::Radius;
use detp::detp::Method;
use detp::estimate::{auto_k, estimate, DirectMode, MethodChoice, Options};
use detp::reference::{irradiance as path_traced, ReferenceSettings};
use glam::Vec3;
use std::f64::consts::PI;

/// The CSV's rows as maps from column name to text.
fn csv_rows(text: &str) -> Vec<std::collections::HashMap<String, String>> {
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}

#[test]
fn compare_writes_csv_markdown_and_plots_whose_numbers_hold_together() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let cornell = cornell_path();
    detp_ok(&[
        "compare",
        cornell.to_str().unwrap(),
        "--samples",
        "100",
        "--reference-spp",
        "16384",
        "--photons",
        "2e4,2e5",
        "--radius",
        "auto,2%",
        "--methods",
        "auto,raw,sphere-cache,disc-embree,disc-octree,photon-map,landing",
        "--q",
        "0.65,0.5",
        "--k",
        "auto,50",
        "--spp",
        "16,64,256",
        "--timing-points",
        "400",
        "--at-error",
        "8%",
        "--out-dir",
        out.to_str().unwrap(),
    ]);
    for f in [
        "compare.csv",
        "compare.md",
        "reference.csv",
        "error-vs-time.svg",
        "error-vs-time.png",
        "time-vs-r.svg",
        "time-vs-r.png",
    ] {
        let bytes = std::fs::read(out.join(f)).unwrap_or_else(|_| panic!("{f} missing"));
        assert!(bytes.len() > 100, "{f} is empty");
    }
    assert!(std::fs::read(out.join("error-vs-time.png"))
        .unwrap()
        .starts_with(b"\x89PNG"));
    let rows = csv_rows(&std::fs::read_to_string(out.join("compare.csv")).unwrap());
    let of = |estimator: &str| -> Vec<&std::collections::HashMap<String, String>> {
        rows.iter()
            .filter(|r| r["estimator"] == estimator)
            .collect()
    };
    // Per photon count: 2 radii × (auto + raw + 2 Q of the sphere cache + disc-embree +
    // disc-octree + landing) + 2 k of the photon map; then 3 path-tracing runs.
    assert_eq!(rows.len(), 2 * (2 * 7 + 2) + 3);
    assert_eq!(of("photon-map").len(), 4);
    assert_eq!(of("landing").len(), 4);
    assert_eq!(of("path-tracing").len(), 3);
    let num = |r: &std::collections::HashMap<String, String>, c: &str| -> f64 {
        r[c].parse().unwrap_or_else(|_| panic!("{c} = {}", r[c]))
    };
    let error_of = |estimator: &str, photons: &str, radius: &str, k: &str, q: &str| -> f64 {
        let found: Vec<_> = rows
            .iter()
            .filter(|r| {
                r["estimator"] == estimator
                    && r["by_auto"] == "false"
                    && r["photons"] == photons
                    && r["radius_setting"] == radius
                    && r["k_setting"] == k
                    && (q.is_empty() || r["q"] == q)
            })
            .collect();
        assert!(!found.is_empty(), "{estimator} {photons} {radius} {k} {q}");
        num(found[0], "weighted_rmse")
    };
    // Every DETP method finds the same crossings on the same photons with the same direct
    // light: the same error, whatever Q, and auto's pick is one of them.
    for photons in ["20000", "200000"] {
        for radius in ["auto", "2%"] {
            let e = error_of("raw", photons, radius, "", "");
            let auto: Vec<_> = rows
                .iter()
                .filter(|r| {
                    r["by_auto"] == "true"
                        && r["photons"] == photons
                        && r["radius_setting"] == radius
                })
                .collect();
            assert_eq!(auto.len(), 1);
            assert_eq!(num(auto[0], "weighted_rmse"), e, "auto");
            for (m, q) in [
                ("sphere-cache", "0.65"),
                ("sphere-cache", "0.5"),
                ("disc-embree", "0.65"),
                ("disc-octree", "0.65"),
            ] {
                assert_eq!(error_of(m, photons, radius, "", q), e, "{m} Q={q}");
            }
        }
    }
    // More photons, less error, for every estimator whose parameters follow the photons.
    for (estimator, radius, k) in [
        ("disc-embree", "auto", ""),
        ("landing", "auto", ""),
        ("photon-map", "", "auto"),
    ] {
        let (few, many) = (
            error_of(estimator, "20000", radius, k, ""),
            error_of(estimator, "200000", radius, k, ""),
        );
        assert!(
            many < few,
            "{estimator}: error {many} at 2e5 photons is not below {few} at 2e4"
        );
    }
    // The photon map's k auto follows the photons; a fixed k stays.
    let ks: Vec<(f64, f64)> = of("photon-map")
        .iter()
        .filter(|r| r["k_setting"] == "auto")
        .map(|r| (num(r, "photons"), num(r, "k")))
        .collect();
    for (photons, k) in ks {
        assert_eq!(k as usize, auto_k(photons as u64));
    }
    // Path tracing: 16× the paths, about a quarter of the error (Monte Carlo's 1/√spp;
    // the reference's own noise is far below both).
    let pt = of("path-tracing");
    let (e16, e256) = (num(pt[0], "weighted_rmse"), num(pt[2], "weighted_rmse"));
    assert!(
        (0.15..0.4).contains(&(e256 / e16)),
        "path tracing: {e16} at 16 paths, {e256} at 256"
    );
    assert!(num(pt[2], "reference_noise") < 0.3 * e256);
    // One direct light for every photon estimator, timed into each one's seconds.
    let direct: Vec<f64> = rows
        .iter()
        .filter(|r| r["estimator"] != "path-tracing")
        .map(|r| num(r, "direct_seconds"))
        .collect();
    assert!(direct.iter().all(|&d| d == direct[0] && d > 0.0));
    assert!(rows
        .iter()
        .filter(|r| r["estimator"] != "path-tracing")
        .all(|r| num(r, "seconds") > num(r, "direct_seconds")));
    let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
    // Two headlines: at DETP's least error, and at the cheapest configuration reaching 8 %,
    // which has the fewest photons among those that do.
    assert_eq!(md.matches("**Headline.**").count(), 2, "{md}");
    let cheapest: f64 = md
        .split("At or below 8.00 %, DETP's cheapest configuration (fewest photons, then smallest radius): ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("no 8 % headline in\n{md}"));
    let detp_rows = rows.iter().filter(|r| {
        [
            "raw",
            "sphere-cache",
            "disc-embree",
            "disc-bvh",
            "disc-octree",
        ]
        .contains(&r["estimator"].as_str())
    });
    let fewest = detp_rows
        .filter(|r| num(r, "weighted_rmse") <= 0.08)
        .map(|r| num(r, "photons"))
        .fold(f64::INFINITY, f64::min);
    assert!(cheapest <= 8.0);
    assert!(md.contains(&format!("{fewest} photons")), "{fewest}: {md}");
    for want in [
        "| estimator | photons |",
        "--method auto",
        "| 10000 |",
        "| 100000 |",
    ] {
        assert!(md.contains(want), "{want} missing from\n{md}");
    }
}

/// Mean of I·h/(h² + ρ²)^{3/2} over the disc of radius d centred at distance s from the
/// light's foot (midpoint rule in polar coordinates).
fn disc_average(i: f64, h: f64, s: f64, d: f64) -> f64 {
    let (nr, na) = (200, 256);
    let mut sum = 0.0;
    for a in 0..nr {
        let r = d * (a as f64 + 0.5) / nr as f64;
        for b in 0..na {
            let phi = 2.0 * PI * (b as f64 + 0.5) / na as f64;
            let (x, y) = (s + r * phi.cos(), r * phi.sin());
            sum += i * h / (h * h + x * x + y * y).powf(1.5) * r;
        }
    }
    sum * (d / nr as f64) * (2.0 * PI / na as f64) / (PI * d * d)
}

#[test]
fn landing_estimate_on_a_black_plane_is_the_disc_averaged_closed_form_within_four_standard_errors()
{
    let (intensity, height, d) = (1.0f64, 1.0f64, 0.05f32);
    let dir = tempfile::tempdir().unwrap();
    let scene = load_scene(&black_plane_scene(
        dir.path(),
        height as f32,
        intensity as f32,
    ));
    let bvh = bvh(&scene);
    let offsets: Vec<f64> = (0..12).map(|k| 0.17 * k as f64).collect();
    let at: Vec<(Vec3, Vec3)> = offsets
        .iter()
        .map(|&s| (Vec3::new(s as f32, 0.0, 0.0), Vec3::Y))
        .collect();
    let pts = points_at(&scene, &at);
    let n = 2_000_000u64;
    // The paper's pure form: the landings count the direct light too (the plane is black,
    // so nothing else), over πd².
    let got = estimate(
        &scene,
        &bvh,
        &pts,
        &Options {
            method: MethodChoice::Fixed(Method::Landing),
            photons: n,
            radius: Radius::Absolute(d),
            direct: DirectMode::Detp,
            ..Options::default()
        },
        &|_| {},
    )
    .unwrap();
    assert_eq!(got.method, Method::Landing);
    let area = PI * f64::from(d).powi(2);
    let w = 4.0 * PI * intensity / n as f64;
    let mut worst: f64 = 0.0;
    let mut se_ratios = Vec::new();
    for (k, &s) in offsets.iter().enumerate() {
        // A photon lands within d with probability p = Ē·πd²/(4πI), Ē the disc average:
        // the count is binomial and SE(Ê) = w·√(N p (1 − p)) / (πd²).
        let mean = disc_average(intensity, height, s, f64::from(d));
        let p = mean * area / (4.0 * PI * intensity);
        let binomial = w * (n as f64 * p * (1.0 - p)).sqrt() / area;
        let (e, se) = (got.irradiance[k].x, got.standard_error[k].x);
        let z = (e - mean) / se;
        worst = worst.max(z.abs());
        assert!(
            z.abs() < 4.0,
            "{s:.2} m from the foot: {e:.5} ± {se:.5} against {mean:.5} (z = {z:.2})"
        );
        se_ratios.push(se / binomial);
    }
    assert!(
        worst > 0.3,
        "errors too small for Monte Carlo noise: {worst}"
    );
    // The batches' spread estimates the binomial standard error.
    se_ratios.sort_by(f64::total_cmp);
    let median = se_ratios[se_ratios.len() / 2];
    assert!(
        (0.75..1.33).contains(&median),
        "se / binomial: {se_ratios:?}"
    );
}

#[test]
fn landing_plus_direct_light_matches_path_tracing_in_a_closed_box() {
    let dir = tempfile::tempdir().unwrap();
    let doc = detp::output::gltf_writer::GltfDocument {
        meshes: closed_cube(0),
        materials: vec![material("grey", 0.5)],
        lights: vec![point_light(Vec3::new(0.2, 0.3, -0.1), 2.0)],
        ..Default::default()
    };
    let scene = load_scene(&write(dir.path(), "box.gltf", &doc));
    let bvh = bvh(&scene);
    // Nine points on each face, 0.5 from its edges: the landing ball (d = 0.1) meets no
    // other face, and the bounced light is smooth across it.
    let mut at = Vec::new();
    for (centre, u, v) in cube_faces() {
        for a in [-0.5f32, 0.0, 0.5] {
            for b in [-0.5f32, 0.0, 0.5] {
                at.push((centre + a * u + b * v, -centre));
            }
        }
    }
    let pts = points_at(&scene, &at);
    let got = estimate(
        &scene,
        &bvh,
        &pts,
        &Options {
            method: MethodChoice::Fixed(Method::Landing),
            photons: 2_000_000,
            radius: Radius::Absolute(0.1),
            ..Options::default()
        },
        &|_| {},
    )
    .unwrap();
    let truth = path_traced(
        &scene,
        &bvh,
        &pts.positions,
        &pts.normals,
        &ReferenceSettings {
            spp: 4096,
            max_spp: 4096,
            tail_limit: detp::reference::DEFAULT_TAIL_LIMIT,
            seed: 99,
            max_depth: 100,
        },
        &|_| {},
    );
    let mut z2 = 0.0;
    for (p, (position, _)) in at.iter().enumerate() {
        let (e, se) = (got.irradiance[p].x, got.standard_error[p].x);
        let (r, sr) = (truth.irradiance[p].x, truth.standard_error[p].x);
        assert!(se > 0.0 && sr > 0.0);
        let z = (e - r) / (se * se + sr * sr).sqrt();
        z2 += z * z;
        assert!(
            z.abs() < 4.0,
            "point {p} at {position:?}: landing + direct {e:.5} ± {se:.5}, path traced {r:.5} ± {sr:.5}"
        );
    }
    // The differences are the size the standard errors say: mean z² near 1.
    let mean_z2 = z2 / pts.len() as f64;
    assert!((0.4..2.0).contains(&mean_z2), "mean z² = {mean_z2}");
    assert!(got
        .irradiance
        .iter()
        .zip(&truth.irradiance)
        .all(|(e, r)| (*e - *r).abs().max_element() < 0.2 * r.max_element()));
}
