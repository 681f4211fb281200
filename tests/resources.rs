//! Resources: runs too large for `--max-memory` are refused before allocating, saying which
//! parameter to change; outputs appear whole or not at all.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn detp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_detp"))
}

fn cornell() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/cornell-box.gltf")
}

#[test]
fn a_ray_store_above_the_limit_is_refused_naming_photons() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rays.bin");
    let run = detp()
        .args([
            "--max-memory",
            "10MB",
            "trace",
            cornell().to_str().unwrap(),
            "--photons",
            "1e6",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("--photons") && err.contains("--max-memory 10.0 MB"),
        "{err}"
    );
    assert!(!out.exists());
    // The same run fits a larger limit (1e6 Cornell photons ≈ 2.1 segments each ≈ 94 MB).
    let run = detp()
        .args([
            "--max-memory",
            "1GB",
            "trace",
            cornell().to_str().unwrap(),
            "--photons",
            "1e6",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

#[test]
fn an_octree_above_the_limit_is_refused_naming_depth_and_radius() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("e.csv");
    let run = detp()
        .args([
            "--max-memory",
            "5MB",
            "irradiance",
            cornell().to_str().unwrap(),
            "--samples",
            "20000",
            "--method",
            "disc-octree",
            "--depth",
            "12",
            "--radius",
            "20%",
            "--photons",
            "1e4",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("--depth") && err.contains("--radius"), "{err}");
    assert!(!out.exists());
}

#[test]
fn streaming_is_suggested_when_stored_rays_do_not_fit() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("e.csv");
    let run = detp()
        .args([
            "--max-memory",
            "2MB",
            "irradiance",
            cornell().to_str().unwrap(),
            "--samples",
            "100",
            "--method",
            "raw",
            "--photons",
            "1e6",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("disc-embree, which stream rays"));
    // Streaming needs no ray store: the same photon count runs.
    let run = detp()
        .args([
            "--max-memory",
            "2MB",
            "irradiance",
            cornell().to_str().unwrap(),
            "--samples",
            "100",
            "--method",
            "disc-embree",
            "--photons",
            "1e6",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

#[test]
fn max_memory_sizes_parse_and_bad_ones_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rays.bin");
    for ok in ["50%", "2GiB", "3e9"] {
        let run = detp()
            .args([
                "--max-memory",
                ok,
                "trace",
                cornell().to_str().unwrap(),
                "--photons",
                "100",
                "--out",
                out.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "{ok}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
    }
    for bad in ["lots", "-5MB", "0"] {
        let run = detp()
            .args([
                &format!("--max-memory={bad}"),
                "trace",
                cornell().to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        assert_eq!(run.status.code(), Some(2), "{bad}");
    }
}

#[test]
fn a_run_killed_at_any_moment_leaves_no_file_or_a_complete_one() {
    // Killed while tracing, while writing, or after: the ray file is either absent or
    // whole (its checksum verifies) — never truncated under the final name.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rays.bin");
    let mut outcomes = [0usize; 2];
    for step in 0..10u64 {
        let _ = std::fs::remove_file(&out);
        let mut child = detp()
            .args([
                "trace",
                cornell().to_str().unwrap(),
                "--photons",
                "2e6",
                "--out",
                out.to_str().unwrap(),
            ])
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(100 + 150 * step));
        let _ = child.kill();
        child.wait().unwrap();
        if out.exists() {
            detp::photon::read_ray_file(&out).expect("a ray file under its final name is complete");
            outcomes[1] += 1;
        } else {
            outcomes[0] += 1;
        }
    }
    assert!(outcomes[0] > 0, "some runs were interrupted: {outcomes:?}");
}

#[test]
fn a_write_failing_half_way_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("half.bin");
    let result = detp::atomic::write_file(&target, |f| {
        use std::io::Write;
        f.write_all(&[7u8; 4096])?;
        Err(std::io::Error::other("disk full, say"))
    });
    assert!(result.is_err());
    assert!(!target.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "the temporary file is removed too"
    );
}
