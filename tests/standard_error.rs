//! Standard errors from photon batches, and adaptive stopping on them.

use std::process::Command;

fn plane_scene(dir: &std::path::Path) -> std::path::PathBuf {
    use detp::output::gltf_writer::*;
    use glam::Vec3;
    let doc = GltfDocument {
        meshes: vec![MeshData {
            name: "floor".into(),
            positions: vec![
                Vec3::new(-10.0, 0.0, -10.0),
                Vec3::new(10.0, 0.0, -10.0),
                Vec3::new(10.0, 0.0, 10.0),
                Vec3::new(-10.0, 0.0, 10.0),
            ],
            normals: None,
            indices: vec![0, 3, 2, 0, 2, 1],
            material: 0,
            ..MeshData::default()
        }],
        materials: vec![MaterialData {
            name: "black".into(),
            base_color: Vec3::ZERO,
            emission: Vec3::ZERO,
            double_sided: false,
            ..MaterialData::default()
        }],
        lights: vec![PunctualLight {
            name: "bulb".into(),
            kind: LightData::Point,
            color: Vec3::ONE,
            intensity: 1.0,
            position: Vec3::new(0.0, 1.0, 0.0),
            direction: Vec3::NEG_Y,
        }],
        ..Default::default()
    };
    let p = dir.join("plane.gltf");
    doc.write(&p).unwrap();
    p
}

fn points_csv(dir: &std::path::Path) -> std::path::PathBuf {
    let mut text = String::from("x,y,z,nx,ny,nz\n");
    for a in 0..10 {
        for b in 0..10 {
            text.push_str(&format!(
                "{},0,{},0,1,0\n",
                -0.9 + 0.2 * a as f64,
                -0.9 + 0.2 * b as f64
            ));
        }
    }
    let p = dir.join("points.csv");
    std::fs::write(&p, text).unwrap();
    p
}

fn rows(path: &std::path::Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

#[test]
fn batch_standard_errors_match_the_binomial_law() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, points) = (plane_scene(dir.path()), points_csv(dir.path()));
    let out = dir.path().join("e.csv");
    let n = 400_000.0f64;
    let d = 0.05f64;
    let run = Command::new(env!("CARGO_BIN_EXE_detp"))
        .args([
            "irradiance",
            scene.to_str().unwrap(),
            "--points",
            points.to_str().unwrap(),
            "--photons",
            "4e5",
            "--radius",
            "0.05",
        ])
        // DETP's own batch errors: the direct light by DETP, on the paper's whole disc.
        .args(["--direct", "detp", "--clip", "off"])
        .args(["--method", "disc-embree", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    // Each photon (power w = 4πI/N) crosses a disc with probability p = E·πd²/(4πI): the
    // estimate's standard error is w·√(N p(1 − p))/(πd²). The batch estimate of it must agree
    // (16 batches: its own relative error is about 1/√30 ≈ 18 %).
    let area = std::f64::consts::PI * d * d;
    let w = 4.0 * std::f64::consts::PI / n;
    let mut ratios: Vec<f64> = rows(&out)
        .iter()
        .map(|r| {
            let p = r[6] * area / (4.0 * std::f64::consts::PI);
            let binomial = w * (n * p * (1.0 - p)).sqrt() / area;
            r[9] / binomial
        })
        .collect();
    ratios.sort_by(f64::total_cmp);
    let median = ratios[ratios.len() / 2];
    assert!(
        (0.85..1.15).contains(&median),
        "batch SE / binomial SE: median {median}"
    );
}

#[test]
fn target_error_stops_early_and_reports_what_it_reached() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, points) = (plane_scene(dir.path()), points_csv(dir.path()));
    let out = dir.path().join("e.csv");
    let stats = dir.path().join("s.json");
    let run = |target: &str| {
        let r = Command::new(env!("CARGO_BIN_EXE_detp"))
            .args([
                "irradiance",
                scene.to_str().unwrap(),
                "--points",
                points.to_str().unwrap(),
                "--photons",
                "4e6",
                "--radius",
                "0.05",
                "--direct",
                "detp",
            ])
            .args([
                "--target-error",
                target,
                "--out",
                out.to_str().unwrap(),
                "--stats",
                stats.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        serde_json::from_slice::<serde_json::Value>(&std::fs::read(&stats).unwrap()).unwrap()
    };
    // The target is on the error bar, the standard error and the bias estimate together.
    let loose = run("30%");
    let used = loose["photons_used"].as_f64().unwrap();
    assert!(used < 4e6, "a loose target stops early: {used}");
    assert!(loose["p95_relative_stated_error"].as_f64().unwrap() <= 0.30);
    let strict = run("0.1%");
    assert_eq!(
        strict["photons_used"].as_f64().unwrap(),
        4e6,
        "an unreachable target uses every photon"
    );
    assert!(
        strict["p95_relative_stated_error"].as_f64().unwrap() > 0.001,
        "and reports the error it did reach"
    );
}
