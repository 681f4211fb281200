//! The ray file round-trips exactly and refuses truncated, corrupted or foreign files.

mod common;

use common::*;
use detp::photon::{
    read_ray_file, trace_photons, write_ray_file, RayFileHeader, TraceSettings, Tracer,
};

fn traced() -> (RayFileHeader, detp::photon::RaySet) {
    let path = cornell_path();
    let scene = load_scene(&path);
    let bvh = bvh(&scene);
    let tracer = Tracer::new(&scene, &bvh);
    let (rays, _) = trace_photons(
        &tracer,
        &TraceSettings {
            photons: 5_000,
            seed: 3,
            max_bounces: 100,
        },
        &|_| {},
    );
    let header = RayFileHeader {
        photons: 5_000,
        seed: 3,
        scene_hash: scene.content_hash(),
        origin: scene.origin,
        max_bounces: 100,
    };
    (header, rays)
}

#[test]
fn round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let (header, rays) = traced();
    let path = dir.path().join("rays.bin");
    write_ray_file(&path, &header, &rays).unwrap();
    assert_eq!(
        std::fs::metadata(&path).unwrap().len(),
        80 + 45 * rays.len() as u64 + 8
    );
    let (h, r) = read_ray_file(&path).unwrap();
    assert_eq!(h, header);
    assert_eq!(r, rays);
    // Nothing but the file itself is left in the folder (the temporary was renamed).
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn damaged_files_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let (header, rays) = traced();
    let path = dir.path().join("rays.bin");
    write_ray_file(&path, &header, &rays).unwrap();
    let good = std::fs::read(&path).unwrap();
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "truncated.bin",
            good[..good.len() - 100].to_vec(),
            "truncated",
        ),
        ("tiny.bin", good[..20].to_vec(), "too short"),
        (
            "magic.bin",
            [b"NOTRAYS!".as_slice(), &good[8..]].concat(),
            "bad magic",
        ),
        (
            "version.bin",
            [&good[..8], 9u32.to_le_bytes().as_slice(), &good[12..]].concat(),
            "version 9",
        ),
        (
            "flipped.bin",
            {
                let mut b = good.clone();
                b[1000] ^= 0x40;
                b
            },
            "checksum",
        ),
        (
            "huge.bin",
            [&good[..16], u64::MAX.to_le_bytes().as_slice(), &good[24..]].concat(),
            "declares",
        ),
    ];
    for (name, bytes, needle) in cases {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        let err = read_ray_file(&p).unwrap_err().to_string();
        assert!(err.contains(name) && err.contains(needle), "{name}: {err}");
    }
}

#[test]
fn the_ray_file_does_not_depend_on_which_sincosf_glibc_picks() {
    // glibc picks its FMA or its SSE2 `sincosf` by the CPU at run time, and every photon
    // direction goes through it: a machine without FMA (a cluster node of another kind)
    // must write the same bytes. GLIBC_TUNABLES masks FMA and AVX2 from the child process
    // (on a CPU without them both runs take the SSE2 path). The two variants agree on
    // every angle the tracer can ask for, 2π·k/2^24 (checked exhaustively, 2026-12-17,
    // glibc 2.36 and 2.41, which agree with each other too); this keeps it so end to end.
    let dir = tempfile::tempdir().unwrap();
    let room = write(dir.path(), "room.gltf", &detp::generate::room::room_scene());
    let trace = |name: &str, tunables: Option<&str>| -> Vec<u8> {
        let out = dir.path().join(name);
        let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_detp"));
        command
            .arg("trace")
            .arg(&room)
            .args(["--photons", "3e4", "--seed", "4", "--out"])
            .arg(&out);
        if let Some(tunables) = tunables {
            command.env("GLIBC_TUNABLES", tunables);
        }
        let output = command.output().unwrap();
        assert!(output.status.success(), "{output:?}");
        std::fs::read(out).unwrap()
    };
    let native = trace("native.rays", None);
    let without_fma = trace("without-fma.rays", Some("glibc.cpu.hwcaps=-FMA,-AVX2"));
    assert!(native.len() > 100_000);
    assert!(
        native == without_fma,
        "the ray file changed with glibc's sincosf variant"
    );
}
