//! Points as users give them, a hair off their surfaces or outside the scene, against
//! independent truths: points taken from the Cornell box read on gltfpack's quantized and
//! meshopt-compressed copies (whose vertices moved by up to half a quantization step) what
//! they read on the original; points 0.9 of the snapping tolerance behind the original's
//! surfaces read what the points on them read; points inside closed geometry still read
//! exactly 0; a point beside the scene is named in a warning on stderr.
//!
//! Needs `gltfpack` on PATH for the copies (Debian's package); without it that test says
//! so and passes, unless DETP_REQUIRE_GLTFPACK=1 (as in CI), when it fails.

mod common;

use common::*;
use detp::detp::clip::{DiscSupport, DEFAULT_SECTORS};
use detp::detp::points::{samples, Points, Radius};
use detp::detp::snap::TOLERANCE_SHARE;
use detp::embree::TriangleScene;
use detp::estimate::{estimate, Estimate, Options};
use detp::output::gltf_writer::GltfDocument;
use detp::scene::Scene;
use glam::{DVec3, Vec3};

const SAMPLES: usize = 256;
const SEED: u64 = 11;

fn run(scene: &Scene, bvh: &TriangleScene, points: &Points) -> Estimate {
    let options = Options {
        photons: 200_000,
        ..Options::default()
    };
    estimate(scene, bvh, points, &options, &|_| {}).unwrap()
}

/// The same world points with the same normals, in `scene`'s frame.
fn in_frame_of(scene: &Scene, points: &Points) -> Points {
    Points {
        positions: points
            .world
            .iter()
            .map(|w| (*w - scene.origin).as_vec3())
            .collect(),
        normals: points.normals.clone(),
        world: points.world.clone(),
    }
}

fn reads_zero(e: &Estimate, i: usize) -> bool {
    e.irradiance[i] == DVec3::ZERO
}

/// Asserts that `got` reads 0 only where `truth` does, and that the two agree within 4
/// combined standard errors at all but 1 % of the values; returns how many read 0.
fn same_light(label: &str, truth: &Estimate, got: &Estimate) -> usize {
    let n = truth.irradiance.len();
    let dark: Vec<usize> = (0..n)
        .filter(|&i| reads_zero(got, i) && !reads_zero(truth, i))
        .collect();
    assert!(
        dark.is_empty(),
        "{label}: points {dark:?} read 0 but are lit on the original"
    );
    let mut beyond = 0;
    for i in 0..n {
        for c in 0..3 {
            let se = (truth.standard_error[i][c].powi(2) + got.standard_error[i][c].powi(2)).sqrt();
            if (truth.irradiance[i][c] - got.irradiance[i][c]).abs() > 4.0 * se + 1e-12 {
                beyond += 1;
            }
        }
    }
    eprintln!("{label}: {beyond} of {} values beyond 4 se", 3 * n);
    assert!(
        beyond * 100 <= 3 * n,
        "{label}: {beyond} of {} values differ by more than 4 standard errors",
        3 * n
    );
    (0..n).filter(|&i| reads_zero(got, i)).count()
}

fn snap_stat(e: &Estimate, key: &str) -> f64 {
    e.stats["snap"][key].as_f64().unwrap()
}

#[test]
fn points_from_the_original_read_alike_on_gltfpacks_copies() {
    if !gltfpack_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let original = load_scene(&cornell_path());
    let original_bvh = bvh(&original);
    let points = samples(&original, SAMPLES, SEED);
    let truth = run(&original, &original_bvh, &points);
    // Sampled on the original's triangles: on their surfaces already.
    assert_eq!(snap_stat(&truth, "moved"), 0.0);
    let sealed_on_original = (0..SAMPLES).filter(|&i| reads_zero(&truth, i)).count();
    for (label, extra) in [("quantized", vec![]), ("compressed", vec!["-cc"])] {
        let path = dir.path().join(format!("{label}.glb"));
        gltfpack(&cornell_path(), &path, &extra);
        let copy = load_scene(&path);
        let copy_bvh = bvh(&copy);
        let on_copy = in_frame_of(&copy, &points);
        // Without snapping, the discs behind the moved surfaces are sealed: the case this
        // test is about does occur.
        let unsnapped = DiscSupport::clipped(
            &on_copy.discs(truth.radius),
            &copy,
            &copy_bvh,
            DEFAULT_SECTORS,
            &|_| {},
        )
        .sealed();
        let got = run(&copy, &copy_bvh, &on_copy);
        let dark = same_light(label, &truth, &got);
        let (moved, largest, tolerance) = (
            snap_stat(&got, "moved"),
            snap_stat(&got, "largest_move_m"),
            snap_stat(&got, "tolerance_m"),
        );
        eprintln!(
            "{label}: {moved} of {SAMPLES} moved, by at most {:.1} µm (tolerance {:.1} µm); \
             sealed without snapping {unsnapped}, read 0 with it {dark}, on the original {sealed_on_original}",
            largest * 1e6,
            tolerance * 1e6
        );
        assert!(
            unsnapped > sealed_on_original,
            "{label}: {unsnapped} sealed"
        );
        assert_eq!(dark, sealed_on_original, "{label}");
        assert!(
            moved > 0.0 && largest > 0.0 && largest < tolerance,
            "{label}"
        );
        let note = got
            .notes
            .iter()
            .find(|n| n.starts_with("moved "))
            .unwrap_or_else(|| panic!("{label}: no note of the moves in {:?}", got.notes));
        assert!(
            note.starts_with(&format!(
                "moved {moved} of {SAMPLES} points onto their surfaces"
            )),
            "{note}"
        );
        assert_eq!(got.stats["snap"]["outside_bounds"], 0);
    }
}

#[test]
fn points_just_behind_their_surfaces_read_as_on_them() {
    let scene = load_scene(&cornell_path());
    let bvh = bvh(&scene);
    let on = samples(&scene, SAMPLES, SEED);
    // 0.9 of the tolerance: at exactly the tolerance, the search's end would be decided
    // by the rounding of the hit.
    let behind = 0.9 * f64::from(TOLERANCE_SHARE * scene.bounds.diagonal());
    let world: Vec<DVec3> = on
        .world
        .iter()
        .zip(&on.normals)
        .map(|(w, n)| *w - n.as_dvec3() * behind)
        .collect();
    let off = in_frame_of(
        &scene,
        &Points {
            world,
            ..on.clone()
        },
    );
    let truth = run(&scene, &bvh, &on);
    let unsnapped = DiscSupport::clipped(
        &off.discs(truth.radius),
        &scene,
        &bvh,
        DEFAULT_SECTORS,
        &|_| {},
    )
    .sealed();
    let got = run(&scene, &bvh, &off);
    let dark = same_light("behind", &truth, &got);
    let sealed_on_surfaces = (0..SAMPLES).filter(|&i| reads_zero(&truth, i)).count();
    eprintln!(
        "behind: sealed without snapping {unsnapped}, read 0 with it {dark}, on the surfaces {sealed_on_surfaces}"
    );
    assert!(unsnapped > sealed_on_surfaces, "{unsnapped} sealed");
    assert_eq!(dark, sealed_on_surfaces);
    assert_eq!(snap_stat(&got, "moved"), SAMPLES as f64);
    let largest = snap_stat(&got, "largest_move_m");
    assert!((largest - behind).abs() < 1e-3 * behind, "{largest} m");
}

#[test]
fn points_inside_closed_geometry_still_read_exactly_zero() {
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
    let scene = load_scene(&write(dir.path(), "box.glb", &doc));
    let bvh = bvh(&scene);
    let half = 0.5 * TOLERANCE_SHARE * scene.bounds.diagonal();
    let at = [
        // On the floor under the box, a hair above it there (inside the box), and in the
        // box's middle.
        (Vec3::new(0.0, 0.0, 0.0), Vec3::Y),
        (Vec3::new(0.1, half, -0.05), Vec3::Y),
        (Vec3::new(0.0, 0.3, 0.0), Vec3::Y),
        // Beside the box, a hair behind the floor: lit.
        (Vec3::new(0.9, -half, 0.0), Vec3::Y),
    ];
    let points = points_at(&scene, &at);
    let options = Options {
        photons: 50_000,
        // Every sector ray of the points under the box meets its sides.
        radius: Radius::Absolute(0.35),
        ..Options::default()
    };
    let got = estimate(&scene, &bvh, &points, &options, &|_| {}).unwrap();
    for p in 0..3 {
        assert_eq!(got.irradiance[p], DVec3::ZERO, "point {p}");
        assert_eq!(got.standard_error[p], DVec3::ZERO, "point {p}");
    }
    // Behind the floor it would read 0 too: it reads the floor's light because it moved.
    assert!(got.irradiance[3].x > 0.0, "the floor beside the box is lit");
    assert_eq!(got.stats["clip"]["sealed_points"], 3);
}

#[test]
fn a_point_beside_the_scene_is_named_in_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let points = dir.path().join("points.csv");
    std::fs::write(&points, "x,y,z,nx,ny,nz\n0.05,0,0.5,0,1,0\n5,5,5,0,1,0\n").unwrap();
    let out = dir.path().join("e.csv");
    let run = detp_ok(&[
        "irradiance",
        cornell_path().to_str().unwrap(),
        "--points",
        points.to_str().unwrap(),
        "--photons",
        "2e4",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    let warning = stderr
        .lines()
        .find(|l| l.starts_with("detp: warning: "))
        .unwrap_or_else(|| panic!("no warning in {stderr}"));
    assert!(
        warning.starts_with(
            "detp: warning: 1 of 2 points lie outside the scene's bounds \
             [(0, 0, 0) .. (0.556, 0.5488, 0.5592)] m"
        ),
        "{warning}"
    );
    assert!(
        warning.contains("e.g. point 1 at (5, 5, 5): they read 0; check the units and frame"),
        "{warning}"
    );
    let rows = irradiance_rows(&out);
    assert_eq!(rows[1][..3], [5.0, 5.0, 5.0], "the point as given");
    assert_eq!(rows[1][6..9], [0.0, 0.0, 0.0]);
    assert!(rows[0][6] > 0.0, "the floor is lit");
}
