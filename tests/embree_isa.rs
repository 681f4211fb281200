//! Results that do not depend on the kernels Embree picks: with `DETP_EMBREE_CONFIG`
//! forcing each SIMD kernel set this CPU can run (SSE2, SSE4.2, AVX, AVX2, AVX-512), the
//! same seed writes the same ray files (a room; an instanced forest), the same irradiance
//! CSV at points sampled over the surfaces (clipped discs, snapped points, shadow rays),
//! and shards traced under different kernels merge to the one-machine bytes. Embree's
//! kernels themselves differ in the last bit of a hit's distance (the room's ray file
//! differed between SSE4.2, AVX and AVX2 before detp computed hits again in its own
//! arithmetic). Discs at mesh vertices (pictures, `--vertices`) are not covered: their
//! clipping rays start on the edges of the faces beside them, where the kernels still
//! disagree (docs/cluster-runs.md).

mod common;

use common::{detp, write_generated};
use std::path::Path;
use std::process::{Command, Output};

/// The kernel sets this CPU can run, as `isa=` names them, in the order Embree ranks them.
fn runnable_isas() -> Vec<&'static str> {
    let mut isas = vec!["sse2"];
    if std::arch::is_x86_feature_detected!("sse4.2") {
        isas.push("sse4.2");
    }
    if std::arch::is_x86_feature_detected!("avx") {
        isas.push("avx");
    }
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        isas.push("avx2");
    }
    if std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512cd")
        && std::arch::is_x86_feature_detected!("avx512dq")
        && std::arch::is_x86_feature_detected!("avx512bw")
        && std::arch::is_x86_feature_detected!("avx512vl")
    {
        isas.push("avx512");
    }
    isas
}

/// `detp args` with Embree forced to `isa`; it must succeed.
fn detp_isa(isa: &str, args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_detp"))
        .env("DETP_EMBREE_CONFIG", format!("isa={isa}"))
        .args(args)
        .output()
        .expect("run detp");
    assert!(
        out.status.success(),
        "isa={isa} detp {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn text(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs `args` (whose output file is `dir/NAME-ISA.EXT`, written where `{}` stands) under
/// every runnable kernel set and asserts that every run wrote the first one's bytes.
fn same_bytes_under_every_isa(dir: &Path, name: &str, args: &[&str]) {
    let isas = runnable_isas();
    assert!(
        isas.len() >= 2,
        "this CPU runs only {isas:?}: nothing to compare"
    );
    let mut first: Option<(String, Vec<u8>)> = None;
    for isa in isas {
        let out = dir.join(name.replace("{}", isa));
        let args: Vec<&str> = args
            .iter()
            .map(|&a| if a == "{}" { text(&out) } else { a })
            .collect();
        detp_isa(isa, &args);
        let bytes = std::fs::read(&out).unwrap();
        match &first {
            None => first = Some((isa.to_string(), bytes)),
            Some((first_isa, expected)) => assert!(
                bytes == *expected,
                "{name}: isa={isa} wrote other bytes than isa={first_isa}"
            ),
        }
    }
}

#[test]
fn ray_files_do_not_depend_on_embree_kernels() {
    let dir = tempfile::tempdir().unwrap();
    let room = write_generated(dir.path(), "room");
    let forest = dir.path().join("forest.glb");
    let made = detp(&[
        "scene",
        "forest",
        "--trees",
        "9",
        "--triangles-per-tree",
        "800",
        "--out",
        text(&forest),
    ]);
    assert!(made.status.success());
    for (scene, name) in [(&room, "room-{}.bin"), (&forest, "forest-{}.bin")] {
        same_bytes_under_every_isa(
            dir.path(),
            name,
            &[
                "trace",
                text(scene),
                "--photons",
                "1e5",
                "--seed",
                "4",
                "--out",
                "{}",
            ],
        );
    }
}

#[test]
fn irradiance_and_merges_do_not_depend_on_embree_kernels() {
    let dir = tempfile::tempdir().unwrap();
    let room = write_generated(dir.path(), "room");
    let job = [
        "irradiance",
        text(&room),
        "--samples",
        "400",
        "--photons",
        "1e5",
        "--seed",
        "4",
    ];
    let mut with_out = job.to_vec();
    with_out.extend(["--out", "{}"]);
    same_bytes_under_every_isa(dir.path(), "room-{}.csv", &with_out);
    // Two shards traced under the first and the last kernel set merge to the CSV above.
    let isas = runnable_isas();
    let mut parts = Vec::new();
    for (shard, isa) in [(0, isas[0]), (1, isas[isas.len() - 1])] {
        let part = dir.path().join(format!("room-{shard}.partial"));
        let mut args = job.to_vec();
        let shard_text = format!("{shard}/2");
        let job_out = dir.path().join("job.csv");
        args.extend(["--out", text(&job_out)]);
        args.extend(["--shard", &shard_text, "--partial", text(&part)]);
        detp_isa(isa, &args);
        parts.push(part);
    }
    let merged = dir.path().join("merged.csv");
    let out = detp(&[
        "merge",
        text(&parts[0]),
        text(&parts[1]),
        "--out",
        text(&merged),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let one_machine = dir.path().join(format!("room-{}.csv", isas[0]));
    assert!(
        std::fs::read(&merged).unwrap() == std::fs::read(one_machine).unwrap(),
        "shards traced under {} and {} did not merge to the one-machine CSV",
        isas[0],
        isas[isas.len() - 1]
    );
}

#[test]
fn a_config_naming_no_kernel_set_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out_file = dir.path().join("rays.bin");
    let out = Command::new(env!("CARGO_BIN_EXE_detp"))
        .env("DETP_EMBREE_CONFIG", "isa=avx3")
        .args([
            "trace",
            text(&common::cornell_path()),
            "--photons",
            "1e3",
            "--out",
        ])
        .arg(&out_file)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("DETP_EMBREE_CONFIG") && stderr.contains("avx3"),
        "{stderr}"
    );
    assert!(!out_file.exists());
}
