//! `detp render`: pictures read back with an independent EXR reader and checked against
//! values known by hand — emission seen through a camera whose projection the test
//! computes itself, the analytic radiance of a plane under a sun, and the barycentric
//! interpolation of the vertex irradiance `detp irradiance` writes.

mod common;

use common::{detp, detp_ok, exr_reader, material, square, write};
use detp::output::gltf_writer::{
    CameraData, GltfDocument, LightData, MaterialData, MeshData, PunctualLight,
};
use detp::scene::Projection;
use glam::Vec3;
use std::f32::consts::PI;
use std::path::Path;

fn read_exr(path: &Path) -> exr_reader::ExrImage {
    exr_reader::read(&std::fs::read(path).expect("EXR written"))
}

/// A camera 2 m above the origin looking straight down, image top towards −Z: at y = 0 it
/// sees x ∈ [−1, 1], z ∈ [−1, 1] (perspective: tan(fov/2) = 1/2 at 2 m).
fn camera_above(name: &str, orthographic: bool) -> CameraData {
    CameraData {
        name: name.into(),
        position: Vec3::new(0.0, 2.0, 0.0),
        forward: Vec3::NEG_Y,
        up: Vec3::NEG_Z,
        projection: if orthographic {
            Projection::Orthographic {
                xmag: 1.0,
                ymag: 1.0,
            }
        } else {
            Projection::Perspective {
                yfov: 2.0 * 0.5f32.atan(),
                aspect: Some(1.0),
            }
        },
    }
}

/// The same, 2 m below, looking up (it sees the squares' back faces).
fn camera_below(name: &str) -> CameraData {
    CameraData {
        name: name.into(),
        position: Vec3::new(0.0, -2.0, 0.0),
        forward: Vec3::Y,
        up: Vec3::NEG_Z,
        projection: Projection::Orthographic {
            xmag: 1.0,
            ymag: 1.0,
        },
    }
}

/// Where the centre of pixel (i, j) of an n × n picture from [`camera_above`] meets y = 0.
fn ground_point(i: usize, j: usize, n: usize) -> (f32, f32) {
    let sx = 2.0 * (i as f32 + 0.5) / n as f32 - 1.0;
    let sy = 1.0 - 2.0 * (j as f32 + 0.5) / n as f32;
    (sx, -sy)
}

const LE: [f32; 3] = [2.0, 1.0, 0.5];

/// A 1 m emissive square over x, z ∈ [−0.25, 0.75]: off-centre, so that a mirrored or
/// turned picture shows.
fn emissive_square_scene(dir: &Path, double_sided: bool, cameras: Vec<CameraData>) -> String {
    let mut lamp = square("lamp", 0.0, 1.0, 0, 1.0);
    for p in &mut lamp.positions {
        *p += Vec3::new(0.25, 0.0, 0.25);
    }
    let doc = GltfDocument {
        meshes: vec![lamp],
        materials: vec![MaterialData {
            name: "lamp".into(),
            base_color: Vec3::splat(0.5),
            emission: Vec3::from(LE),
            double_sided,
            ..MaterialData::default()
        }],
        cameras,
        ..GltfDocument::default()
    };
    write(dir, "lamp.gltf", &doc).display().to_string()
}

fn rgb(image: &exr_reader::ExrImage, pixel: usize) -> [f32; 3] {
    ["R", "G", "B"].map(|c| image.channels[c][pixel])
}

#[test]
fn an_emitter_appears_exactly_where_the_camera_projects_it() {
    let dir = tempfile::tempdir().unwrap();
    for orthographic in [true, false] {
        let scene =
            emissive_square_scene(dir.path(), false, vec![camera_above("top", orthographic)]);
        let out = dir.path().join("lamp.exr");
        let n = 40;
        detp_ok(&[
            "render",
            &scene,
            "--width",
            "40",
            "--height",
            "40",
            "--photons",
            "1e4",
            "--out",
            out.to_str().unwrap(),
        ]);
        let image = read_exr(&out);
        assert_eq!((image.width, image.height), (n, n));
        assert_eq!(image.compression, 3, "ZIP scan lines");
        assert!(image.pixel_types.values().all(|&t| t == 2), "32-bit floats");
        let mut inside = 0;
        for j in 0..n {
            for i in 0..n {
                let (x, z) = ground_point(i, j, n);
                let expected = if (-0.25..0.75).contains(&x) && (-0.25..0.75).contains(&z) {
                    inside += 1;
                    LE
                } else {
                    [0.0; 3]
                };
                // The lamp receives no light (its photons leave its front), so L = Le.
                assert_eq!(
                    rgb(&image, j * n + i),
                    expected,
                    "pixel ({i}, {j}), orthographic {orthographic}"
                );
            }
        }
        assert_eq!(inside, 400);
    }
}

#[test]
fn a_single_sided_emitter_is_dark_from_behind_and_a_double_sided_one_is_not() {
    let dir = tempfile::tempdir().unwrap();
    for double_sided in [false, true] {
        let scene = emissive_square_scene(
            dir.path(),
            double_sided,
            vec![camera_above("top", true), camera_below("bottom")],
        );
        let out = dir.path().join("below.exr");
        detp_ok(&[
            "render",
            &scene,
            "--camera",
            "bottom",
            "--width",
            "20",
            "--photons",
            "1e4",
            "--out",
            out.to_str().unwrap(),
        ]);
        let image = read_exr(&out);
        assert_eq!(
            (image.width, image.height),
            (20, 20),
            "square camera, square picture"
        );
        // Pixel (10, 10) looks at (x, z) = (0.05, −0.05), on the square.
        let centre = rgb(&image, 10 * 20 + 10);
        assert_eq!(centre, if double_sided { LE } else { [0.0; 3] });
        // By index, camera 0 is "top", which sees the front.
        detp_ok(&[
            "render",
            &scene,
            "--camera",
            "0",
            "--width",
            "20",
            "--photons",
            "1e4",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(rgb(&read_exr(&out), 10 * 20 + 10), LE);
    }
}

#[test]
fn half_floats_hold_the_same_values() {
    let dir = tempfile::tempdir().unwrap();
    let scene = emissive_square_scene(dir.path(), false, vec![camera_above("top", true)]);
    let out = dir.path().join("half.exr");
    detp_ok(&[
        "render",
        &scene,
        "--width",
        "16",
        "--half",
        "--photons",
        "1e4",
        "--out",
        out.to_str().unwrap(),
    ]);
    let image = read_exr(&out);
    assert!(image.pixel_types.values().all(|&t| t == 1), "16-bit halves");
    // Pixel (8, 8) is on the lamp; 2, 1 and 0.5 are exact in half precision.
    assert_eq!(rgb(&image, 8 * 16 + 8), LE);
    assert_eq!(rgb(&image, 0), [0.0; 3]);
}

#[test]
fn without_a_camera_the_picture_frames_the_scene() {
    let dir = tempfile::tempdir().unwrap();
    let scene = emissive_square_scene(dir.path(), false, Vec::new());
    let out = dir.path().join("auto.exr");
    detp_ok(&[
        "render",
        &scene,
        "--width",
        "32",
        "--photons",
        "1e4",
        "--out",
        out.to_str().unwrap(),
    ]);
    let image = read_exr(&out);
    assert_eq!((image.width, image.height), (32, 32));
    // The automatic camera looks down at the centre of the bounds, which is on the lamp.
    assert_eq!(rgb(&image, 16 * 32 + 16), LE);
    // The lamp's whole bounding sphere is in view: no lit pixel on the border.
    for k in 0..32 {
        for p in [k, 31 * 32 + k, k * 32, k * 32 + 31] {
            assert_eq!(rgb(&image, p), [0.0; 3], "border pixel {p}");
        }
    }
    let no_camera = detp(&[
        "render",
        &scene,
        "--camera",
        "front",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(no_camera.status.code(), Some(2));
    let message = String::from_utf8_lossy(&no_camera.stderr);
    assert!(
        message.contains("lamp.gltf") && message.contains("no camera 'front'"),
        "{message}"
    );
}

#[test]
fn an_unknown_camera_is_refused_with_the_cameras_there_are() {
    let dir = tempfile::tempdir().unwrap();
    let scene = emissive_square_scene(
        dir.path(),
        false,
        vec![camera_above("top", true), camera_below("bottom")],
    );
    let out = dir.path().join("x.exr");
    for wanted in ["side", "2"] {
        let run = detp(&[
            "render",
            &scene,
            "--camera",
            wanted,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(run.status.code(), Some(2));
        let message = String::from_utf8_lossy(&run.stderr);
        assert!(
            message.contains("0 'top'") && message.contains("1 'bottom'"),
            "{message}"
        );
    }
    assert!(!out.exists(), "nothing written");
    let huge = detp(&[
        "render",
        &scene,
        "--width",
        "100000",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(huge.status.code(), Some(2));
    let both = detp(&[
        "render",
        &scene,
        "--at-pixels",
        "--refine",
        "1%",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(both.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&both.stderr).contains("--refine"));
    assert!(!out.exists(), "nothing written");
}

fn sun_plane_scene(dir: &Path) -> String {
    sun_scene(dir, "sun.gltf", Vec::new(), Vec3::NEG_Y)
}

/// A 3 W/m² sun shining along `direction`.
fn sun(direction: Vec3) -> PunctualLight {
    PunctualLight {
        name: "sun".into(),
        kind: LightData::Directional,
        color: Vec3::ONE,
        intensity: 3.0,
        position: Vec3::ZERO,
        direction,
    }
}

/// The 1 m grey ground with `more` meshes (of its material), under a 3 W/m² sun shining
/// along `direction`, seen by an orthographic camera from above.
fn sun_scene(dir: &Path, file: &str, more: Vec<MeshData>, direction: Vec3) -> String {
    let mut meshes = vec![square("ground", 0.0, 1.0, 0, 1.0)];
    meshes.extend(more);
    let doc = GltfDocument {
        meshes,
        materials: vec![material("grey", 0.5)],
        lights: vec![sun(direction)],
        cameras: vec![camera_above("top", true)],
        ..GltfDocument::default()
    };
    write(dir, file, &doc).display().to_string()
}

/// The ground (x, z ∈ [−0.5, 0.5] at y = 0) from above: its visible points are the pixel
/// centres' rays meeting y = 0, in sample order, facing up; from below, the same points
/// facing the camera under them.
#[test]
fn hit_points_are_where_the_pixels_rays_meet_the_surface() {
    let dir = tempfile::tempdir().unwrap();
    let doc = GltfDocument {
        meshes: vec![square("ground", 0.0, 1.0, 0, 1.0)],
        materials: vec![MaterialData {
            double_sided: true,
            ..material("grey", 0.5)
        }],
        lights: vec![sun(Vec3::NEG_Y)],
        cameras: vec![camera_above("top", true), camera_below("bottom")],
        ..GltfDocument::default()
    };
    let scene = write(dir.path(), "ground.gltf", &doc).display().to_string();
    let n = 40;
    for (camera, up) in [("top", 1.0), ("bottom", -1.0)] {
        let out = dir.path().join(format!("{camera}.exr"));
        let points = dir.path().join(format!("{camera}.csv"));
        detp_ok(&[
            "render",
            &scene,
            "--camera",
            camera,
            "--width",
            "40",
            "--photons",
            "1e4",
            "--out",
            out.to_str().unwrap(),
            "--hit-points",
            points.to_str().unwrap(),
        ]);
        let text = std::fs::read_to_string(&points).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("x,y,z,nx,ny,nz"));
        let rows: Vec<Vec<f32>> = lines
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        // Pixel (i, j) from below sees the point pixel (i, j) from above sees mirrored in
        // x: the camera's right is −x there.
        let mut expected = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (x, z) = ground_point(i, j, n);
                let x = x * up;
                if x.abs() < 0.5 && z.abs() < 0.5 {
                    expected.push([x, 0.0, z, 0.0, up, 0.0]);
                }
            }
        }
        assert_eq!(rows.len(), expected.len(), "{camera}");
        for (row, want) in rows.iter().zip(&expected) {
            for (got, want) in row.iter().zip(want) {
                assert!(
                    (got - want).abs() < 1e-5,
                    "{camera}: {row:?} against {want:?}"
                );
            }
        }
    }
}

#[test]
fn at_pixels_the_plane_under_a_sun_has_its_analytic_radiance() {
    let dir = tempfile::tempdir().unwrap();
    let scene = sun_plane_scene(dir.path());
    let out = dir.path().join("sun.exr");
    let stats = dir.path().join("sun.json");
    detp_ok(&[
        "render",
        &scene,
        "--at-pixels",
        "--width",
        "40",
        "--photons",
        "1e6",
        "--radius",
        "2%",
        "--out",
        out.to_str().unwrap(),
        "--stats",
        stats.to_str().unwrap(),
    ]);
    let image = read_exr(&out);
    // E = 3 W/m² everywhere on the plane (straight down, nothing shades it, and reflected
    // light leaves the plane's front); L = ρE/π.
    let expected = 0.5 * 3.0 / PI;
    let n = 40;
    let mut lit = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let (x, z) = ground_point(i, j, n);
            let [r, g, b] = rgb(&image, j * n + i);
            if x.abs() < 0.5 && z.abs() < 0.5 {
                assert!(r == g && g == b, "white light on grey stays grey");
                lit.push(r);
            } else {
                assert_eq!([r, g, b], [0.0; 3]);
            }
        }
    }
    assert_eq!(lit.len(), 400);
    // Each disc (d = 2 % of the √2 m diagonal) is crossed by ≈ 1600 photons: a relative
    // standard deviation of 2.5 %; 6σ per pixel, and the mean of 400 within 1.5 %.
    for &l in &lit {
        assert!(
            (l / expected - 1.0).abs() < 0.15,
            "pixel radiance {l}, expected {expected}"
        );
    }
    let mean = lit.iter().sum::<f32>() / lit.len() as f32;
    assert!(
        (mean / expected - 1.0).abs() < 0.015,
        "mean {mean}, expected {expected}"
    );
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(stats["pixels_on_scene"], 400);
    assert_eq!(stats["points"], 400);
}

/// A 1 m grey plane as a 2 × 2 grid of quads (9 vertices), lit by a point light off-centre.
fn grid_scene(dir: &Path) -> (String, Vec<Vec3>, Vec<[usize; 3]>) {
    let mut positions = Vec::new();
    for r in 0..3 {
        for c in 0..3 {
            positions.push(Vec3::new(-0.5 + 0.5 * c as f32, 0.0, -0.5 + 0.5 * r as f32));
        }
    }
    let mut triangles = Vec::new();
    for r in 0..2 {
        for c in 0..2 {
            let k = r * 3 + c;
            // Counter-clockwise seen from +Y: (k, k+3, k+4) and (k, k+4, k+1).
            triangles.push([k, k + 3, k + 4]);
            triangles.push([k, k + 4, k + 1]);
        }
    }
    let doc = GltfDocument {
        meshes: vec![MeshData {
            name: "grid".into(),
            positions: positions.clone(),
            indices: triangles.iter().flatten().map(|&i| i as u32).collect(),
            ..MeshData::default()
        }],
        materials: vec![material("grey", 0.6)],
        lights: vec![common::point_light(Vec3::new(0.2, 0.8, 0.1), 2.0)],
        cameras: vec![camera_above("top", true)],
        ..GltfDocument::default()
    };
    (
        write(dir, "grid.gltf", &doc).display().to_string(),
        positions,
        triangles,
    )
}

/// Barycentric weights of (x, z) in the triangle, or None outside.
fn weights(p: (f32, f32), t: [Vec3; 3]) -> Option<[f32; 3]> {
    let (a, b, c) = (t[0], t[1], t[2]);
    let area =
        |p: (f32, f32), q: Vec3, r: Vec3| (q.x - p.0) * (r.z - p.1) - (q.z - p.1) * (r.x - p.0);
    let total = (b.x - a.x) * (c.z - a.z) - (b.z - a.z) * (c.x - a.x);
    let w = [
        area(p, b, c) / total,
        area(p, c, a) / total,
        area(p, a, b) / total,
    ];
    w.iter().all(|&x| x >= -1e-6).then_some(w)
}

#[test]
fn vertex_irradiance_is_interpolated_over_each_triangle() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, positions, triangles) = grid_scene(dir.path());
    let csv = dir.path().join("grid.csv");
    let common_flags = [
        "--photons",
        "2e5",
        "--radius",
        "0.05",
        "--method",
        "disc-embree",
        "--seed",
        "7",
    ];
    let mut args = vec![
        "irradiance",
        scene.as_str(),
        "--vertices",
        "--out",
        csv.to_str().unwrap(),
    ];
    args.extend(common_flags);
    detp_ok(&args);
    let out = dir.path().join("grid.exr");
    let mut args = vec![
        "render",
        scene.as_str(),
        "--width",
        "24",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(common_flags);
    detp_ok(&args);

    // Vertex irradiance as `detp irradiance` wrote it, matched to the grid by position.
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut e = vec![[f64::NAN; 3]; positions.len()];
    for line in text.lines().skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let k = positions
            .iter()
            .position(|p| (p.x as f64 - v[0]).abs() < 1e-6 && (p.z as f64 - v[2]).abs() < 1e-6)
            .expect("a grid vertex");
        e[k] = [v[6], v[7], v[8]];
    }
    assert!(e.iter().flatten().all(|x| x.is_finite() && *x > 0.0));

    let image = read_exr(&out);
    let n = 24;
    for j in 0..n {
        for i in 0..n {
            let p = ground_point(i, j, n);
            let got = rgb(&image, j * n + i);
            if p.0.abs() > 0.5 || p.1.abs() > 0.5 {
                assert_eq!(got, [0.0; 3]);
                continue;
            }
            let (tri, w) = triangles
                .iter()
                .find_map(|t| weights(p, t.map(|k| positions[k])).map(|w| (t, w)))
                .expect("pixel on a triangle");
            for ch in 0..3 {
                let irradiance: f64 = (0..3).map(|k| f64::from(w[k]) * e[tri[k]][ch]).sum();
                let expected = 0.6 * irradiance / std::f64::consts::PI;
                let g = f64::from(got[ch]);
                assert!(
                    (g - expected).abs() <= 1e-4 * expected + 1e-7,
                    "pixel ({i}, {j}) channel {ch}: {g} vs {expected}"
                );
            }
        }
    }
}

/// sRGB transfer function, written out from IEC 61966-2-1.
fn srgb(x: f32) -> f32 {
    if x <= 0.0031308 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

#[test]
fn the_png_preview_is_the_stated_tone_map_of_the_exr() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, _, _) = grid_scene(dir.path());
    let exr = dir.path().join("p.exr");
    let png_path = dir.path().join("p.png");
    let stats = dir.path().join("p.json");
    for exposure in [Some("4"), None] {
        let mut args = vec![
            "render",
            scene.as_str(),
            "--width",
            "24",
            "--photons",
            "1e5",
            "--out",
            exr.to_str().unwrap(),
            "--preview",
            png_path.to_str().unwrap(),
            "--stats",
            stats.to_str().unwrap(),
        ];
        if let Some(x) = exposure {
            args.extend(["--exposure", x]);
        }
        detp_ok(&args);
        let image = read_exr(&exr);
        let decoder = png::Decoder::new(std::io::BufReader::new(
            std::fs::File::open(&png_path).unwrap(),
        ));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(
            (info.width, info.height, info.color_type),
            (24, 24, png::ColorType::Rgb)
        );
        let k: f32 = match exposure {
            Some(x) => x.parse().unwrap(),
            None => {
                // Reinhard's key: the log-average luminance of lit pixels maps to 0.18.
                let logs: Vec<f64> = (0..24 * 24)
                    .map(|p| {
                        let c = rgb(&image, p);
                        0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
                    })
                    .filter(|&y| y > 0.0)
                    .map(|y| f64::from(y).ln())
                    .collect();
                (0.18 / (logs.iter().sum::<f64>() / logs.len() as f64).exp()) as f32
            }
        };
        let recorded: f32 =
            serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(&stats).unwrap())
                .unwrap()["preview_exposure"]
                .as_f64()
                .unwrap() as f32;
        assert!(
            (recorded / k - 1.0).abs() < 1e-5,
            "exposure {recorded} vs {k}"
        );
        for p in 0..24 * 24 {
            let c = rgb(&image, p);
            for ch in 0..3 {
                let expected = srgb((c[ch] * k).clamp(0.0, 1.0)) * 255.0;
                let got = f32::from(buf[3 * p + ch]);
                assert!(
                    (got - expected).abs() <= 0.51,
                    "pixel {p} channel {ch}: {got} vs {expected}"
                );
            }
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_picture_at_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, _, _) = grid_scene(dir.path());
    let mut pictures = Vec::new();
    for threads in ["1", "2"] {
        for at_pixels in [false, true] {
            let out = dir.path().join(format!("t{threads}{at_pixels}.exr"));
            let mut args = vec![
                "--threads",
                threads,
                "render",
                scene.as_str(),
                "--width",
                "32",
                "--photons",
                "1e5",
                "--out",
                out.to_str().unwrap(),
            ];
            if at_pixels {
                args.push("--at-pixels");
            }
            detp_ok(&args);
            pictures.push(std::fs::read(&out).unwrap());
        }
    }
    assert_eq!(pictures[0], pictures[2], "vertex mode, 1 and 2 threads");
    assert_eq!(pictures[1], pictures[3], "at pixels, 1 and 2 threads");
    assert_ne!(pictures[0], pictures[1]);
}

#[test]
fn every_detp_method_renders_the_same_picture() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, _, _) = grid_scene(dir.path());
    let mut pictures = Vec::new();
    for method in [
        "raw",
        "sphere-cache",
        "disc-embree",
        "disc-bvh",
        "disc-octree",
    ] {
        let out = dir.path().join(format!("{method}.exr"));
        detp_ok(&[
            "render",
            &scene,
            "--at-pixels",
            "--width",
            "24",
            "--photons",
            "1e5",
            "--method",
            method,
            "--out",
            out.to_str().unwrap(),
        ]);
        pictures.push(read_exr(&out).channels);
    }
    assert!(pictures.iter().all(|p| p == &pictures[0]));
    assert!(pictures[0]["R"].iter().any(|&r| r > 0.0));
}

#[test]
fn stratified_samples_give_the_covered_fraction_of_an_edge_pixel() {
    let dir = tempfile::tempdir().unwrap();
    let scene = emissive_square_scene(dir.path(), false, vec![camera_above("top", true)]);
    let out = dir.path().join("aa.exr");
    // 20 pixels over [−1, 1]: the lamp's edges x, z = −0.25 and 0.75 halve pixels 7 and 17.
    let coverage = |k: usize| match k {
        7 | 17 => 0.5,
        8..=16 => 1.0,
        _ => 0.0,
    };
    for spp in ["4", "16"] {
        detp_ok(&[
            "render",
            &scene,
            "--width",
            "20",
            "--spp",
            spp,
            "--photons",
            "1e4",
            "--out",
            out.to_str().unwrap(),
        ]);
        let image = read_exr(&out);
        for j in 0..20 {
            for i in 0..20 {
                let f = coverage(i) * coverage(j);
                assert_eq!(
                    rgb(&image, j * 20 + i),
                    LE.map(|l| l * f),
                    "pixel ({i}, {j}) at {spp} samples"
                );
            }
        }
    }
    let bad = detp(&[
        "render",
        &scene,
        "--spp",
        "8",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(2));
}

/// Renders the Cornell box at pixels, `extra` flags added; the picture and its statistics.
fn cornell_at_pixels(
    dir: &Path,
    name: &str,
    extra: &[&str],
) -> (exr_reader::ExrImage, serde_json::Value) {
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/cornell-box.gltf");
    let out = dir.join(format!("{name}.exr"));
    let stats = dir.join(format!("{name}.json"));
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        "--at-pixels",
        "--width",
        "128",
        "--photons",
        "3e5",
        "--out",
        out.to_str().unwrap(),
        "--stats",
        stats.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    detp_ok(&args);
    let stats = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    (read_exr(&out), stats)
}

#[test]
fn a_strided_picture_is_the_per_pixel_one_with_a_fraction_of_the_discs() {
    let dir = tempfile::tempdir().unwrap();
    let (every, _) = cornell_at_pixels(dir.path(), "every", &[]);
    let (strided, stats) = cornell_at_pixels(dir.path(), "strided", &["--pixel-stride", "2"]);
    let points = stats["points"].as_u64().unwrap();
    let between = stats["interpolated_points"].as_u64().unwrap();
    let discs = stats["disc_points"].as_u64().unwrap();
    assert_eq!(discs + between, points);
    assert!(between * 3 > points, "{between} of {points} interpolated");
    // The same photons reach both pictures; what differs is the interpolation of the
    // bounced light between anchors and the direct light's own samples (to 0.5 % at the
    // discs, 2 % between them), against which each picture's noise at 3·10⁵ photons is
    // some 20 %.
    let sum = |image: &exr_reader::ExrImage, p: usize| rgb(image, p).iter().sum::<f32>() as f64;
    let pixels = every.channels["R"].len();
    let (mut squared_difference, mut squared) = (0.0, 0.0);
    for p in 0..pixels {
        let (a, b) = (sum(&every, p), sum(&strided, p));
        squared_difference += (b - a) * (b - a);
        squared += a * a;
        if a == 0.0 {
            assert_eq!(b, 0.0, "pixel {p}: a miss stays a miss");
        }
    }
    let relative = (squared_difference / squared).sqrt();
    assert!(relative < 0.01, "relative RMS difference {relative}");
}

/// The 1 m grey ground under a sun from +x at 45° and a blocker 0.4 m up over x ∈ [0.6,
/// 1.6], whose shadow's edge crosses the ground at x = 0.2.
fn shadow_edge_scene(dir: &Path) -> String {
    let (h, x0, x1) = (0.4, 0.6, 1.6);
    let blocker = MeshData {
        name: "blocker".into(),
        positions: vec![
            Vec3::new(x0, h, -1.0),
            Vec3::new(x1, h, -1.0),
            Vec3::new(x1, h, 1.0),
            Vec3::new(x0, h, 1.0),
        ],
        indices: vec![0, 3, 2, 0, 2, 1],
        material: 0,
        ..MeshData::default()
    };
    sun_scene(
        dir,
        "edge.gltf",
        vec![blocker],
        Vec3::new(-1.0, -1.0, 0.0).normalize(),
    )
}

#[test]
fn a_strided_picture_keeps_a_hard_shadow_edge() {
    let dir = tempfile::tempdir().unwrap();
    let scene = shadow_edge_scene(dir.path());
    let picture = |stride: &str| {
        let out = dir.path().join(format!("edge{stride}.exr"));
        detp_ok(&[
            "render",
            &scene,
            "--at-pixels",
            "--pixel-stride",
            stride,
            "--width",
            "60",
            "--photons",
            "2e5",
            "--out",
            out.to_str().unwrap(),
        ]);
        read_exr(&out)
    };
    let (every, strided) = (picture("1"), picture("3"));
    // Sunlit ground: E = 3 cos 45° W/m² by one exact shadow ray, L = ρE/π, and a little
    // light from the blocker's underside; in the shadow only that little.
    let lit = 0.5 * 3.0 * std::f32::consts::FRAC_1_SQRT_2 / PI;
    let n = 60;
    let (mut shaded, mut sunlit) = (0, 0);
    for j in 0..n {
        for i in 0..n {
            let (x, z) = ground_point(i, j, n);
            if !(x.abs() < 0.49 && z.abs() < 0.49) {
                continue;
            }
            let p = j * n + i;
            let [a, b] = [rgb(&every, p)[0], rgb(&strided, p)[0]];
            assert!(
                (a - b).abs() < 0.03 * lit,
                "pixel ({i}, {j}) at x = {x}: {a} per pixel, {b} strided"
            );
            if x > 0.2 {
                shaded += usize::from(a < 0.2 * lit);
            } else {
                sunlit += usize::from(a > 0.95 * lit);
            }
        }
    }
    assert!(
        shaded > 200 && sunlit > 500,
        "{shaded} shaded, {sunlit} sunlit pixels"
    );
}

#[test]
fn a_pixel_stride_is_refused_where_it_cannot_apply() {
    let dir = tempfile::tempdir().unwrap();
    let scene = sun_plane_scene(dir.path());
    let out = dir.path().join("refused.exr");
    let base = ["render", scene.as_str(), "--out", out.to_str().unwrap()];
    for extra in [
        vec!["--pixel-stride", "2"],
        vec!["--at-pixels", "--pixel-stride", "2", "--target-error", "5%"],
        vec![
            "--at-pixels",
            "--pixel-stride",
            "2",
            "--shard",
            "0/2",
            "--partial",
            "p.part",
        ],
        vec!["--at-pixels", "--pixel-stride", "0"],
    ] {
        let mut args = base.to_vec();
        args.extend(extra.iter().copied());
        let run = detp(&args);
        assert_eq!(run.status.code(), Some(2), "{extra:?}");
        assert!(
            String::from_utf8_lossy(&run.stderr).contains("pixel-stride"),
            "{extra:?}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
    }
    assert!(!out.exists(), "nothing written");
}

#[test]
fn a_strided_picture_is_the_same_at_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, _, _) = grid_scene(dir.path());
    let picture = |threads: &str| {
        let out = dir.path().join(format!("s{threads}.exr"));
        detp_ok(&[
            "--threads",
            threads,
            "render",
            scene.as_str(),
            "--at-pixels",
            "--pixel-stride",
            "2",
            "--width",
            "32",
            "--photons",
            "1e5",
            "--out",
            out.to_str().unwrap(),
        ]);
        std::fs::read(&out).unwrap()
    };
    assert_eq!(picture("1"), picture("2"));
}
