//! The `detp` binary as a user meets it: outputs, exit statuses and messages.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn detp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_detp"))
        .args(args)
        .output()
        .expect("run detp")
}

fn cornell() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/cornell-box.gltf")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn info_reports_the_cornell_box() {
    let out = detp(&["info", cornell().to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let s = text(&out.stdout);
    assert!(s.contains("triangles  32 (64 vertices)"), "{s}");
    assert!(s.contains("emissive   2 triangles"), "{s}");
    assert!(s.contains("Cornell camera"), "{s}");
}

#[test]
fn trace_writes_a_ray_file_for_this_scene() {
    let dir = tempfile::tempdir().unwrap();
    let out_file = dir.path().join("rays.bin");
    let out = detp(&[
        "trace",
        cornell().to_str().unwrap(),
        "--photons",
        "2e4",
        "--seed",
        "5",
        "--out",
        out_file.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let (header, rays) = detp::photon::read_ray_file(&out_file).unwrap();
    let scene = detp::scene::load(&cornell(), &Default::default()).unwrap();
    assert_eq!(header.photons, 20_000);
    assert_eq!(header.seed, 5);
    assert_eq!(header.scene_hash, scene.content_hash());
    assert!(rays.len() >= 20_000);
}

#[test]
fn bad_input_exits_2_naming_the_file_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let garbage = dir.path().join("garbage.gltf");
    std::fs::write(&garbage, b"{ this is not json").unwrap();
    let missing = dir.path().join("missing.glb");
    let out_file = dir.path().join("rays.bin");
    for (scene, needle) in [(&garbage, "not a valid glTF"), (&missing, "cannot read")] {
        let out = detp(&[
            "trace",
            scene.to_str().unwrap(),
            "--out",
            out_file.to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(2));
        let err = text(&out.stderr);
        assert!(
            err.contains(scene.file_name().unwrap().to_str().unwrap()) && err.contains(needle),
            "{err}"
        );
        assert!(!out_file.exists());
    }
    // A scene without lights cannot be traced.
    let dark = dir.path().join("dark.glb");
    let doc = detp::generate::tree::tree_scene(&Default::default()).unwrap();
    let mut doc = doc;
    doc.lights.clear();
    doc.write(&dark).unwrap();
    let out = detp(&[
        "trace",
        dark.to_str().unwrap(),
        "--out",
        out_file.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("no lights"));
    assert!(!out_file.exists());

    let out = detp(&[
        "scene",
        "tree",
        "--triangles",
        "10",
        "--out",
        dir.path().join("t.glb").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("at least 14"));
    let out = detp(&[
        "trace",
        cornell().to_str().unwrap(),
        "--photons",
        "many",
        "--out",
        "x.bin",
    ]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn help_explains_every_trace_flag() {
    let out = detp(&["trace", "--help"]);
    let s = text(&out.stdout);
    for flag in [
        "--photons",
        "--seed",
        "--max-bounces",
        "--out",
        "--threads",
        "--allow-external-files",
    ] {
        assert!(s.contains(flag), "{flag} missing from:\n{s}");
    }
}

#[test]
fn the_committed_cornell_box_is_what_the_generator_writes() {
    let dir = tempfile::tempdir().unwrap();
    let out_file = dir.path().join("cornell-box.gltf");
    let out = detp(&["scene", "cornell", "--out", out_file.to_str().unwrap()]);
    assert!(out.status.success());
    assert_eq!(
        std::fs::read(&out_file).unwrap(),
        std::fs::read(cornell()).unwrap()
    );
}

#[test]
fn the_tree_generator_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.glb");
    let b = dir.path().join("b.glb");
    for p in [&a, &b] {
        let out = detp(&[
            "scene",
            "tree",
            "--triangles",
            "5000",
            "--seed",
            "7",
            "--out",
            p.to_str().unwrap(),
        ]);
        assert!(out.status.success());
    }
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let scene = detp::scene::load(&a, &Default::default()).unwrap();
    assert_eq!(scene.triangles.len(), 5000);
}

#[test]
fn irradiance_methods_write_the_same_csv_and_stats() {
    let dir = tempfile::tempdir().unwrap();
    let scene = cornell();
    let rays = dir.path().join("rays.bin");
    assert!(detp(&[
        "trace",
        scene.to_str().unwrap(),
        "--photons",
        "5e4",
        "--seed",
        "2",
        "--out",
        rays.to_str().unwrap()
    ])
    .status
    .success());
    let mut outputs = Vec::new();
    for method in [
        "raw",
        "sphere-cache",
        "disc-embree",
        "disc-octree",
        "disc-bvh",
    ] {
        let out = dir.path().join(format!("{method}.csv"));
        let stats = dir.path().join(format!("{method}.json"));
        let run = detp(&[
            "irradiance",
            scene.to_str().unwrap(),
            "--samples",
            "300",
            "--seed",
            "2",
            "--method",
            method,
            "--rays",
            rays.to_str().unwrap(),
            "--radius",
            "2%",
            "--out",
            out.to_str().unwrap(),
            "--stats",
            stats.to_str().unwrap(),
        ]);
        assert!(run.status.success(), "{method}: {}", text(&run.stderr));
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
        assert_eq!(json["method"], method);
        assert_eq!(json["points"], 300);
        assert!(json["crossings"].as_u64().unwrap() > 0);
        assert!(json["ray_disc_tests"].as_u64().unwrap() >= json["crossings"].as_u64().unwrap());
        assert!(json["phases"]["trace_and_query_seconds"].is_number());
        outputs.push(std::fs::read(&out).unwrap());
    }
    assert!(
        outputs.windows(2).all(|w| w[0] == w[1]),
        "every DETP method writes the same file"
    );
    // Streaming (no --rays) with the same seed equals the stored rays' answer.
    let streamed = dir.path().join("streamed.csv");
    let run = detp(&[
        "irradiance",
        scene.to_str().unwrap(),
        "--samples",
        "300",
        "--method",
        "disc-bvh",
        "--photons",
        "5e4",
        "--seed",
        "2",
        "--radius",
        "2%",
        "--out",
        streamed.to_str().unwrap(),
    ]);
    assert!(run.status.success());
    assert_eq!(std::fs::read(&streamed).unwrap(), outputs[0]);
    let rows = common::irradiance_rows(&streamed);
    assert_eq!(rows.len(), 300);
    assert!(rows
        .iter()
        .all(|r| r.len() == 19 && r.iter().all(|v| v.is_finite())));
}

#[test]
fn irradiance_points_with_no_light_are_zero_not_nan() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("points.csv");
    // One point inside the box on the floor, one far outside the scene, one facing away.
    std::fs::write(
        &csv,
        "x,y,z,nx,ny,nz\n0.28,0.0,0.28,0,1,0\n50,50,50,0,1,0\n0.28,0.0,0.28,0,-1,0\n",
    )
    .unwrap();
    for method in [
        "raw",
        "sphere-cache",
        "disc-embree",
        "disc-octree",
        "photon-map",
    ] {
        let out = dir.path().join(format!("{method}.csv"));
        let run = detp(&[
            "irradiance",
            cornell().to_str().unwrap(),
            "--points",
            csv.to_str().unwrap(),
            "--method",
            method,
            "--photons",
            "2e4",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(run.status.success(), "{method}: {}", text(&run.stderr));
        let rows = common::irradiance_rows(&out);
        assert!(rows[0][6] > 0.0, "{method}: the floor point is lit");
        // DETP: no segment crosses a disc far outside the scene, or from behind. The photon
        // map's k nearest landings are 80 m away: a tiny, finite value, as Jensen defines it.
        let far = &rows[1][6..9];
        if method == "photon-map" {
            assert!(
                far.iter()
                    .all(|&e| e.is_finite() && (0.0..1e-6).contains(&e)),
                "{far:?}"
            );
        } else {
            assert_eq!(far, &[0.0, 0.0, 0.0], "{method}");
        }
        if method != "photon-map" {
            // The photon map gathers landings on the nearby block too: its known leak.
            assert_eq!(
                &rows[2][6..9],
                &[0.0, 0.0, 0.0],
                "{method}: the floor seen from below is dark"
            );
        }
        assert!(
            (rows[0][0] - 0.28).abs() < 1e-6 && rows[1][0] == 50.0,
            "{method}: world coordinates round-trip"
        );
    }
}

#[test]
fn irradiance_bad_input_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("e.csv");
    let bad_csv = dir.path().join("bad.csv");
    std::fs::write(&bad_csv, "x,y,z,nx,ny,nz\n1,2,3,0,1,0\n1,2,oops,0,1,0\n").unwrap();
    let scene = cornell();
    let s = scene.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["--points", bad_csv.to_str().unwrap()],
            "bad.csv: line 3",
        ),
        (vec!["--vertices", "--q", "1.5"], "between 0 and 1"),
        (vec!["--vertices", "--radius=-1"], "radius"),
        (vec!["--vertices", "--method", "magic"], "unknown method"),
        (vec![], "required"),
    ];
    for (extra, needle) in cases {
        let mut args = vec!["irradiance", s, "--out", out.to_str().unwrap()];
        args.extend(&extra);
        let run = detp(&args);
        assert_eq!(run.status.code(), Some(2), "{extra:?}");
        assert!(
            text(&run.stderr).contains(needle),
            "{extra:?}: {}",
            text(&run.stderr)
        );
        assert!(!out.exists());
    }
    // Rays from another scene are refused.
    let tree = dir.path().join("tree.glb");
    assert!(detp(&[
        "scene",
        "tree",
        "--triangles",
        "500",
        "--out",
        tree.to_str().unwrap()
    ])
    .status
    .success());
    let rays = dir.path().join("tree-rays.bin");
    assert!(detp(&[
        "trace",
        tree.to_str().unwrap(),
        "--photons",
        "1000",
        "--out",
        rays.to_str().unwrap()
    ])
    .status
    .success());
    let run = detp(&[
        "irradiance",
        s,
        "--vertices",
        "--rays",
        rays.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(run.status.code(), Some(2));
    assert!(
        text(&run.stderr).contains("another scene"),
        "{}",
        text(&run.stderr)
    );
    assert!(!out.exists());
}

#[test]
fn reference_writes_irradiance_with_standard_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ref.csv");
    let run = detp(&[
        "reference",
        cornell().to_str().unwrap(),
        "--samples",
        "50",
        "--spp",
        "64",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    assert!(text(&run.stdout).contains("heavy-tailed"));
    let text_out = std::fs::read_to_string(&out).unwrap();
    let mut lines = text_out.lines();
    assert_eq!(
        lines.next(),
        Some("x,y,z,nx,ny,nz,E_r,E_g,E_b,se_r,se_g,se_b,spp,max_share,max_shift")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 50);
    // The default --max-spp is 16 × --spp.
    assert!(rows.iter().all(|r| r.len() == 15
        && r.iter().all(|v| v.is_finite())
        && r[9..12].iter().all(|&se| se >= 0.0)
        && (r[12] == 64.0 || r[12] == 1024.0)
        && (0.0..=1.0).contains(&r[13])
        && r[14] >= 0.0));
    // `detp compare` reads the file back, and files without the diagnostic too.
    let old = dir.path().join("old.csv");
    let twelve: String = text_out
        .lines()
        .map(|l| l.split(',').take(12).collect::<Vec<_>>().join(",") + "\n")
        .collect();
    std::fs::write(&old, twelve).unwrap();
    for reference in [&out, &old] {
        let compared = detp(&[
            "compare",
            cornell().to_str().unwrap(),
            "--reference",
            reference.to_str().unwrap(),
            "--photons",
            "1e4",
            "--radius",
            "2%",
            "--methods",
            "disc-embree",
            "--out-dir",
            dir.path().join("compare").to_str().unwrap(),
        ]);
        assert!(compared.status.success(), "{}", text(&compared.stderr));
    }
    let bad = detp(&[
        "reference",
        cornell().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(2), "a point source is required");
}

/// `detp bench irradiance --rings 1,6`: one row per ring count, and binning each crossing
/// into nested radii changes neither which crossings there are nor the kernel's tests.
#[test]
fn bench_rings_bin_the_same_crossings() {
    let out = detp(&[
        "bench",
        "irradiance",
        "--scene",
        cornell().to_str().unwrap(),
        "--samples",
        "3000",
        "--photons",
        "2e4",
        "--radius",
        "2%",
        "--every",
        "1",
        "--methods",
        "disc-bvh,sphere-cache",
        "--repeats",
        "1",
        "--clipped",
        "--rings",
        "1,6",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    // | rings | threads | segments | points | r | d | method | time | build | MB | tests | crossings/segment | …
    let rows: Vec<Vec<String>> = text(&out.stdout)
        .lines()
        .filter(|l| l.starts_with("| 1 |") || l.starts_with("| 6 |"))
        .map(|l| l.split('|').map(|c| c.trim().to_string()).collect())
        .collect();
    assert_eq!(rows.len(), 8, "2 methods × 2 ring counts × 2 thread counts");
    for pair in rows.chunks(2) {
        assert_eq!((pair[0][1].as_str(), pair[1][1].as_str()), ("1", "6"));
        assert_eq!(pair[0][7], pair[1][7], "the same method");
        assert_eq!(pair[0][11], pair[1][11], "the same tests");
        assert_eq!(pair[0][12], pair[1][12], "the same crossings");
    }
    let crossings: Vec<&str> = rows.iter().map(|r| r[12].as_str()).collect();
    assert!(crossings.iter().all(|c| *c == crossings[0] && *c != "0.00"));
}
