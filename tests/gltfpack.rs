//! gltfpack's output against its source: the Cornell box and the generated room, quantized
//! (KHR_mesh_quantization, gltfpack's default, and `-vpn` for normalized positions) and
//! meshopt-compressed (`-cc`, EXT_meshopt_compression with the octahedral normal filter;
//! `-cf`, with an uncompressed fallback buffer), must give the original's
//! irradiance within noise at the same points. gltfpack reorders and welds vertices and
//! moves positions by up to half a quantization step, so the comparison is at fixed
//! points, lifted off their surfaces by more than that step, never at vertices.
//!
//! Needs `gltfpack` on PATH (Debian's package; scripts/setup-debian installs it). Without
//! it the test says so and passes, unless DETP_REQUIRE_GLTFPACK=1 (as in CI), when it fails.

mod common;

use common::{cornell_path, detp_ok, gltfpack, gltfpack_available};
use std::path::{Path, PathBuf};

fn irradiance(scene: &Path, points: &Path, out: &Path) -> Vec<Vec<f64>> {
    detp_ok(&[
        "irradiance",
        scene.to_str().unwrap(),
        "--points",
        points.to_str().unwrap(),
        "--photons",
        "2e5",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    common::irradiance_rows(out)
}

/// Compares the irradiance of gltfpack's quantized and compressed copies of `original`
/// with the original's, at 300 points uniform over the original's surfaces.
fn same_irradiance_after_gltfpack(dir: &Path, original: &Path, diagonal: f64) {
    let samples = dir.join("samples.csv");
    detp_ok(&[
        "irradiance",
        original.to_str().unwrap(),
        "--samples",
        "300",
        "--photons",
        "1e3",
        "--out",
        samples.to_str().unwrap(),
    ]);
    // Lifted by 2·10⁻⁴ of the diagonal: gltfpack's 14-bit positions move a surface by at
    // most half a step, 3·10⁻⁵ of the diagonal, and a point behind its surface is dark.
    let lift = 2e-4 * diagonal;
    let mut points = String::from("x,y,z,nx,ny,nz\n");
    for r in common::irradiance_rows(&samples) {
        let p: Vec<String> = (0..3)
            .map(|i| (r[i] + lift * r[i + 3]).to_string())
            .collect();
        let n: Vec<String> = (3..6).map(|i| r[i].to_string()).collect();
        points += &format!("{},{}\n", p.join(","), n.join(","));
    }
    let points_path = dir.join("points.csv");
    std::fs::write(&points_path, points).unwrap();

    let reference = irradiance(original, &points_path, &dir.join("original.csv"));
    let variants = [
        ("quantized", vec![]),
        ("normalized-positions", vec!["-vpn"]),
        ("compressed", vec!["-cc"]),
        ("compressed-with-fallback", vec!["-cf"]),
    ];
    for (label, extra) in variants {
        let packed: PathBuf = dir.join(format!("{label}.glb"));
        gltfpack(original, &packed, &extra);
        let info = detp_ok(&["info", packed.to_str().unwrap()]);
        let info = String::from_utf8_lossy(&info.stdout);
        assert!(!info.contains("ignored extensions"), "{info}");
        let packed_e = irradiance(&packed, &points_path, &dir.join(format!("{label}.csv")));
        assert_eq!(packed_e.len(), reference.len());
        let (mut outside, mut values) = (0, 0);
        let (mut sum_ref, mut sum_packed) = (0.0, 0.0);
        for (a, b) in reference.iter().zip(&packed_e) {
            for c in 0..3 {
                let se = (a[9 + c].powi(2) + b[9 + c].powi(2)).sqrt();
                if (a[6 + c] - b[6 + c]).abs() > 4.0 * se + 1e-12 {
                    outside += 1;
                }
                values += 1;
                sum_ref += a[6 + c];
                sum_packed += b[6 + c];
            }
        }
        let relative = (sum_packed - sum_ref) / sum_ref;
        eprintln!(
            "{} {label}: {outside} of {values} values beyond 4 se; mean E differs by {:.3} %",
            original.display(),
            100.0 * relative
        );
        assert!(
            outside * 100 <= values,
            "{label}: {outside} of {values} values differ by more than 4 standard errors"
        );
        assert!(
            relative.abs() < 0.01,
            "{label}: mean irradiance differs by {:.3} %",
            100.0 * relative
        );
    }
}

#[test]
fn gltfpack_cornell_box_gives_the_same_irradiance() {
    if !gltfpack_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    same_irradiance_after_gltfpack(dir.path(), &cornell_path(), 0.9607);
}

#[test]
fn gltfpack_room_gives_the_same_irradiance() {
    if !gltfpack_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let room = dir.path().join("room.glb");
    detp_ok(&["scene", "room", "--out", room.to_str().unwrap()]);
    same_irradiance_after_gltfpack(dir.path(), &room, 6.9491);
}
