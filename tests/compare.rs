//! `detp compare` on a tiny analytic scene: the files it promises, rows as configured, and
//! numbers that behave (error falls as photons rise, every DETP method agrees).

use std::process::Command;

#[test]
fn compare_writes_csv_markdown_and_plots_whose_numbers_hold_together() {
    let dir = tempfile::tempdir().unwrap();
    // A black plane under a point light: the reference is exact there (no variance).
    let doc = detp::output::gltf_writer::GltfDocument {
        meshes: vec![detp::output::gltf_writer::MeshData {
            name: "floor".into(),
            positions: vec![
                glam::Vec3::new(-2.0, 0.0, -2.0),
                glam::Vec3::new(2.0, 0.0, -2.0),
                glam::Vec3::new(2.0, 0.0, 2.0),
                glam::Vec3::new(-2.0, 0.0, 2.0),
            ],
            normals: None,
            indices: vec![0, 3, 2, 0, 2, 1],
            material: 0,
            ..detp::output::gltf_writer::MeshData::default()
        }],
        materials: vec![detp::output::gltf_writer::MaterialData {
            name: "black".into(),
            base_color: glam::Vec3::ZERO,
            emission: glam::Vec3::ZERO,
            double_sided: false,
            ..detp::output::gltf_writer::MaterialData::default()
        }],
        lights: vec![detp::output::gltf_writer::PunctualLight {
            name: "bulb".into(),
            kind: detp::output::gltf_writer::LightData::Point,
            color: glam::Vec3::ONE,
            intensity: 1.0,
            position: glam::Vec3::new(0.0, 1.0, 0.0),
            direction: glam::Vec3::NEG_Y,
        }],
        ..Default::default()
    };
    let scene = dir.path().join("plane.gltf");
    doc.write(&scene).unwrap();
    let out = dir.path().join("out");
    let run = Command::new(env!("CARGO_BIN_EXE_detp"))
        .args([
            "compare",
            scene.to_str().unwrap(),
            "--samples",
            "200",
            "--spp",
            "4",
            "--photons",
            "2e4,2e5",
            "--radius",
            "2%,5%",
        ])
        .args([
            "--methods",
            "raw,sphere-cache,disc-embree,disc-octree,photon-map",
            "--q",
            "0.65,0.5",
            "--out-dir",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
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
    let csv = std::fs::read_to_string(out.join("compare.csv")).unwrap();
    let rows: Vec<Vec<String>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    // 2 photon counts × 2 radii × (5 methods + 1 extra Q for the sphere cache).
    assert_eq!(rows.len(), 2 * 2 * 6);
    let get = |method: &str, photons: &str, radius_index: usize, q: &str| -> f64 {
        let mut radii: Vec<&Vec<String>> = rows
            .iter()
            .filter(|r| r[0] == method && r[1] == photons && r[5] == q)
            .collect();
        radii.sort_by(|a, b| {
            a[3].parse::<f64>()
                .unwrap()
                .total_cmp(&b[3].parse::<f64>().unwrap())
        });
        radii[radius_index][8].parse().unwrap()
    };
    for method in [
        "raw",
        "sphere-cache",
        "disc-embree",
        "disc-octree",
        "photon-map",
    ] {
        for k in 0..2 {
            let (few, many) = (
                get(method, "20000", k, "0.65"),
                get(method, "200000", k, "0.65"),
            );
            assert!(
                many < few,
                "{method}, radius {k}: error {many} at 2e5 photons is not below {few} at 2e4"
            );
        }
    }
    // Every DETP method has the same error (the same solution), whatever Q.
    for photons in ["20000", "200000"] {
        for k in 0..2 {
            let e = get("raw", photons, k, "0.65");
            for (m, q) in [
                ("sphere-cache", "0.65"),
                ("sphere-cache", "0.5"),
                ("disc-embree", "0.65"),
                ("disc-octree", "0.65"),
            ] {
                assert_eq!(get(m, photons, k, q), e, "{m} Q={q}");
            }
        }
    }
    let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
    assert!(
        md.contains("| method | photons |") && md.contains("--method auto"),
        "{md}"
    );
}
