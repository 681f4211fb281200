//! Light for scenes that carry none: `--sun` and `--sky` against analytic truths (the
//! irradiance πL under an open sky, E·sin(elevation) and E·cos(elevation)·cos(Δazimuth)
//! from the sun), the conservation of the sky's photons, DETP against the path-traced
//! reference in a box lit through a hole in its roof, and the command line's refusals.

mod common;

use common::*;
use detp::estimate::direct::{direct_irradiance, DirectSamples};
use detp::estimate::{estimate, DirectMode, Options};
use detp::output::gltf_writer::{CameraData, GltfDocument, MeshData};
use detp::photon::{trace_photons, TraceSettings, Tracer};
use detp::reference::{irradiance as reference, ReferenceSettings, DEFAULT_TAIL_LIMIT};
use detp::scene::{Projection, Scene};
use glam::Vec3;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

/// A 20 m floor at y = 0 of albedo `albedo`, and no light.
fn floor_scene(dir: &Path, albedo: f32) -> PathBuf {
    let doc = GltfDocument {
        meshes: vec![square("floor", 0.0, 20.0, 0, 1.0)],
        materials: vec![material("floor", albedo)],
        cameras: vec![CameraData {
            name: "horizon".into(),
            position: Vec3::new(0.0, 1.0, 5.0),
            forward: Vec3::NEG_Z,
            up: Vec3::Y,
            projection: Projection::Perspective {
                yfov: 1.0,
                aspect: Some(1.0),
            },
        }],
        ..GltfDocument::default()
    };
    write(dir, "floor.gltf", &doc)
}

/// A black floor with a black solid cube [−1, 1]³ + 1.5·Y standing on it, and no light.
fn cube_on_floor(dir: &Path) -> PathBuf {
    let mut meshes: Vec<MeshData> = closed_cube(0)
        .into_iter()
        .map(|mut m| {
            for p in &mut m.positions {
                *p += Vec3::new(0.0, 1.5, 0.0);
            }
            m
        })
        .collect();
    meshes.push(square("floor", 0.0, 20.0, 0, 1.0));
    let doc = GltfDocument {
        meshes,
        materials: vec![material("black", 0.0)],
        ..GltfDocument::default()
    };
    write(dir, "cube.gltf", &doc)
}

fn write_points(dir: &Path, points: &[(Vec3, Vec3)]) -> PathBuf {
    let mut text = String::from("x,y,z,nx,ny,nz\n");
    for (p, n) in points {
        text += &format!("{},{},{},{},{},{}\n", p.x, p.y, p.z, n.x, n.y, n.z);
    }
    let path = dir.join("points.csv");
    std::fs::write(&path, text).unwrap();
    path
}

/// Red irradiance and its standard error per row of a `detp irradiance` CSV.
fn read_irradiance(path: &Path) -> Vec<(f64, f64)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|line| {
            let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            (v[6], v[9])
        })
        .collect()
}

/// `detp irradiance` at `points` with `flags`: (E, se) per point.
fn irradiance_cli(
    dir: &Path,
    scene: &Path,
    points: &[(Vec3, Vec3)],
    flags: &[&str],
) -> Vec<(f64, f64)> {
    let csv = write_points(dir, points);
    let out = dir.join("e.csv");
    let mut args = vec![
        "irradiance",
        scene.to_str().unwrap(),
        "--points",
        csv.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(flags);
    detp_ok(&args);
    read_irradiance(&out)
}

fn horizontal_normal(azimuth_degrees: f64) -> Vec3 {
    let a = azimuth_degrees.to_radians();
    Vec3::new(a.sin() as f32, 0.0, -a.cos() as f32)
}

#[test]
fn sky_photons_landing_on_an_open_plane_carry_pi_l_times_its_area() {
    let dir = tempfile::tempdir().unwrap();
    let radiance = 2.0f32;
    let scene = load_scene(&floor_scene(dir.path(), 0.0)).with_sky(radiance);
    let bvh = bvh(&scene);
    let tracer = Tracer::new(&scene, &bvh);
    let n = 200_000u64;
    let (rays, stats) = trace_photons(
        &tracer,
        &TraceSettings {
            photons: n,
            seed: 3,
            max_bounces: 100,
        },
        &|_| {},
    );
    let landed: f64 = rays
        .iter()
        .filter(|s| s.landed && s.depth == 0)
        .map(|s| f64::from(s.power.x))
        .sum();
    // Irradiance πL over the 400 m² floor; each photon lands with probability
    // p = πL·A / Φ, so the landed power's relative noise is √((1 − p)/(pN)).
    let want = PI * f64::from(radiance) * 400.0;
    let emitted = stats.emitted_power.x;
    assert!((emitted - f64::from(scene.sky_power().x)).abs() < 1e-3 * emitted);
    let p = want / emitted;
    let tolerance = 4.0 * want * ((1.0 - p) / (p * n as f64)).sqrt();
    assert!(
        (landed - want).abs() < tolerance,
        "landed {landed} W, expected {want} W ± {tolerance}"
    );
}

#[test]
fn an_open_plane_under_the_sky_receives_pi_l() {
    let dir = tempfile::tempdir().unwrap();
    let scene = floor_scene(dir.path(), 0.5);
    let points: Vec<(Vec3, Vec3)> = (0..5)
        .map(|i| {
            (
                Vec3::new(-4.0 + 2.0 * i as f32, 0.0, 1.0 - i as f32),
                Vec3::Y,
            )
        })
        .collect();
    let want = PI * 3.0;
    for direct in ["shadow-rays", "detp"] {
        let e = irradiance_cli(
            dir.path(),
            &scene,
            &points,
            &["--sky", "3", "--direct", direct, "--photons", "4e5"],
        );
        for (i, (e, se)) in e.iter().enumerate() {
            assert!(
                (e - want).abs() <= 4.0 * se + 1e-4 * want,
                "--direct {direct}, point {i}: {e} ± {se} W/m², expected {want}"
            );
            if direct == "detp" {
                assert!(*se > 0.0 && *se < 0.1 * want, "point {i}: se {se}");
            }
        }
    }
}

#[test]
fn a_vertical_surface_under_the_sky_receives_half_of_pi_l_from_the_direct_and_the_reference() {
    // Above a black floor, a surface facing +X sees the sky over half its hemisphere,
    // symmetric about its normal: ∫ L cosθ dω over that quarter sphere is πL/2.
    let dir = tempfile::tempdir().unwrap();
    let radiance = 1.5f32;
    let scene = load_scene(&floor_scene(dir.path(), 0.0)).with_sky(radiance);
    let bvh = bvh(&scene);
    let pts = points_at(
        &scene,
        &[
            (Vec3::new(0.0, 1.0, 0.0), Vec3::X),
            (Vec3::new(2.0, 0.5, -1.0), Vec3::NEG_Z),
            (Vec3::new(0.0, 0.0, 0.0), Vec3::Y),
        ],
    );
    let want = [PI * 1.5 / 2.0, PI * 1.5 / 2.0, PI * 1.5];
    let direct = direct_irradiance(
        &scene,
        &bvh,
        &pts.positions,
        &pts.normals,
        DirectSamples::Fixed(4096),
        7,
        &|_| {},
    );
    let paths = reference(
        &scene,
        &bvh,
        &pts.positions,
        &pts.normals,
        &ReferenceSettings {
            spp: 4096,
            max_spp: 4096,
            tail_limit: DEFAULT_TAIL_LIMIT,
            seed: 7,
            max_depth: 100,
        },
        &|_| {},
    );
    for (i, want) in want.iter().enumerate() {
        for (what, e, se) in [
            (
                "shadow rays",
                direct.irradiance[i].x,
                direct.standard_error[i].x,
            ),
            (
                "reference",
                paths.irradiance[i].x,
                paths.standard_error[i].x,
            ),
        ] {
            assert!(
                (e - want).abs() <= 4.0 * se + 1e-4 * want,
                "{what}, point {i}: {e} ± {se}, expected {want}"
            );
            assert!(se < 0.03 * want, "{what}, point {i}: se {se}");
        }
    }
}

/// Exact direct sunlight on the faces of the black cube and on the floor.
fn sunlit_cube(azimuth: f64, elevation: f64, irradiance: f64) -> Vec<(f64, f64)> {
    let dir = tempfile::tempdir().unwrap();
    let scene = cube_on_floor(dir.path());
    // Face centres of the cube (outward normals), then open floor on the sun's side, out
    // of the cube's shadow.
    let mut points: Vec<(Vec3, Vec3)> = [Vec3::X, Vec3::NEG_X, Vec3::Z, Vec3::NEG_Z, Vec3::Y]
        .iter()
        .map(|&n| (Vec3::new(0.0, 1.5, 0.0) + n, n))
        .collect();
    let to_sun = horizontal_normal(azimuth);
    points.push((6.0 * to_sun + Vec3::new(0.3, 0.0, 0.2), Vec3::Y));
    let sun = format!("{azimuth},{elevation},{irradiance}");
    irradiance_cli(
        dir.path(),
        &scene,
        &points,
        &["--sun", &sun, "--photons", "1e4"],
    )
}

#[test]
fn the_sun_lights_the_faces_turned_to_its_azimuth() {
    // Facing azimuth a (0: −Z, 90: +X), a vertical face gets E·cos(el)·cos(az − a) where
    // positive; the top and the open floor E·sin(el). Faces: +X, −X, +Z, −Z, top, floor.
    let face_azimuths = [90.0, 270.0, 180.0, 0.0];
    for (azimuth, elevation, irradiance) in [
        (90.0, 30.0, 800.0),
        (0.0, 60.0, 1000.0),
        (225.0, 45.0, 500.0),
    ] {
        let e = sunlit_cube(azimuth, elevation, irradiance);
        let el = f64::to_radians(elevation);
        let mut want: Vec<f64> = face_azimuths
            .iter()
            .map(|a: &f64| irradiance * el.cos() * (azimuth - a).to_radians().cos().max(0.0))
            .collect();
        want.push(irradiance * el.sin());
        want.push(irradiance * el.sin());
        for (i, ((e, _), want)) in e.iter().zip(&want).enumerate() {
            assert!(
                (e - want).abs() <= 1e-3 * irradiance,
                "--sun {azimuth},{elevation},{irradiance}, point {i}: {e} W/m², expected {want}"
            );
        }
    }
}

#[test]
fn a_roofless_box_lit_through_a_hole_agrees_with_the_reference() {
    // The closed cube [−1, 1]³ (albedo 0.6) with a 1 m × 1 m hole in its roof, under the
    // sky: DETP (indirect) plus shadow rays (direct) against path tracing.
    let dir = tempfile::tempdir().unwrap();
    let mut meshes: Vec<MeshData> = common::cube_faces()
        .into_iter()
        .filter(|(c, _, _)| c.y <= 0.5)
        .map(|(c, u, v)| inward_face(c, u, v, 0))
        .collect();
    // The roof at y = 1 as four strips around the hole |x|, |z| < 0.5, facing down.
    for (x0, x1, z0, z1) in [
        (-1.0, 1.0, -1.0, -0.5),
        (-1.0, 1.0, 0.5, 1.0),
        (-1.0, -0.5, -0.5, 0.5),
        (0.5, 1.0, -0.5, 0.5),
    ] {
        meshes.push(MeshData {
            name: "roof".into(),
            positions: vec![
                Vec3::new(x0, 1.0, z0),
                Vec3::new(x1, 1.0, z0),
                Vec3::new(x1, 1.0, z1),
                Vec3::new(x0, 1.0, z1),
            ],
            normals: None,
            indices: vec![0, 1, 2, 0, 2, 3],
            material: 0,
            ..MeshData::default()
        });
    }
    let doc = GltfDocument {
        meshes,
        materials: vec![material("grey", 0.6)],
        ..GltfDocument::default()
    };
    let scene: Scene = load_scene(&write(dir.path(), "hole.gltf", &doc)).with_sky(1.0);
    let bvh = bvh(&scene);
    let mut at = Vec::new();
    for i in 0..4 {
        for j in 0..4 {
            let (a, b) = (-0.6 + 0.4 * i as f32, -0.6 + 0.4 * j as f32);
            at.push((Vec3::new(a, -1.0, b), Vec3::Y));
            at.push((Vec3::new(-1.0, a, b), Vec3::X));
            at.push((Vec3::new(a, b, 1.0), Vec3::NEG_Z));
        }
    }
    let pts = points_at(&scene, &at);
    let detp = estimate(
        &scene,
        &bvh,
        &pts,
        &Options {
            photons: 2_000_000,
            seed: 11,
            direct: DirectMode::ShadowRays,
            ..Options::default()
        },
        &|_| {},
    )
    .unwrap();
    let paths = reference(
        &scene,
        &bvh,
        &pts.positions,
        &pts.normals,
        &ReferenceSettings {
            spp: 16384,
            max_spp: 16384,
            tail_limit: DEFAULT_TAIL_LIMIT,
            seed: 12,
            max_depth: 100,
        },
        &|_| {},
    );
    let z: Vec<f64> = detp
        .irradiance
        .iter()
        .zip(&detp.standard_error)
        .zip(paths.irradiance.iter().zip(&paths.standard_error))
        .map(|((e, se), (r, sr))| (e.x - r.x) / (se.x * se.x + sr.x * sr.x).sqrt())
        .collect();
    let chi2 = z.iter().map(|z| z * z).sum::<f64>() / z.len() as f64;
    let mean_detp: f64 = detp.irradiance.iter().map(|e| e.x).sum();
    let mean_reference: f64 = paths.irradiance.iter().map(|e| e.x).sum();
    assert!(
        chi2 < 2.0,
        "mean z² {chi2} over {} points (z: {z:.2?})",
        z.len()
    );
    assert!(
        (mean_detp / mean_reference - 1.0).abs() < 0.03,
        "mean DETP {mean_detp}, reference {mean_reference}"
    );
    assert!(mean_reference > 0.0);
}

#[test]
fn a_lightless_scene_is_refused_without_sun_or_sky_and_accepted_with_them() {
    let dir = tempfile::tempdir().unwrap();
    let scene = cube_on_floor(dir.path());
    let s = scene.to_str().unwrap();
    let info = detp_ok(&["info", s]);
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        text.contains("no light") && text.contains("--sun") && text.contains("--sky"),
        "{text}"
    );
    let lit = detp_ok(&["info", s, "--sky", "1"]);
    assert!(!String::from_utf8_lossy(&lit.stdout).contains("no light"));
    let csv = write_points(dir.path(), &[(Vec3::new(0.0, 2.5, 0.0), Vec3::Y)]);
    let c = csv.to_str().unwrap();
    let out = dir.path().join("out.csv");
    let o = out.to_str().unwrap();
    let rays = dir.path().join("rays.bin");
    let r = rays.to_str().unwrap();
    let commands: [Vec<&str>; 3] = [
        vec!["trace", s, "--photons", "1e4", "--out", r],
        vec![
            "irradiance",
            s,
            "--points",
            c,
            "--out",
            o,
            "--photons",
            "1e4",
        ],
        vec!["reference", s, "--points", c, "--out", o, "--spp", "16"],
    ];
    for command in &commands {
        for file in [&out, &rays] {
            let _ = std::fs::remove_file(file);
        }
        let refused = detp(command);
        let stderr = String::from_utf8_lossy(&refused.stderr);
        assert_eq!(refused.status.code(), Some(2), "{command:?}: {stderr}");
        assert!(
            stderr.contains("no lights") && stderr.contains("--sun") && stderr.contains("--sky"),
            "{command:?}: {stderr}"
        );
        assert!(!out.exists() && !rays.exists());
        for light in [["--sun", "30,45"], ["--sky", "2"]] {
            let mut args = command.clone();
            args.extend_from_slice(&light);
            detp_ok(&args);
        }
    }
    // The last reference ran under the sky alone: the top face's centre receives πL.
    let e = read_irradiance(&out);
    assert!((e[0].0 - 2.0 * PI).abs() < 4.0 * e[0].1 + 1e-3, "{e:?}");
}

#[test]
fn bad_sun_and_sky_values_exit_2_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let scene = floor_scene(dir.path(), 0.5);
    let s = scene.to_str().unwrap();
    for (flag, value) in [
        ("--sun", "30,0"),
        ("--sun", "30,-10"),
        ("--sun", "30,91"),
        ("--sun", "30,45,0"),
        ("--sun", "30,45,-5"),
        ("--sun", "inf,45"),
        ("--sun", "30"),
        ("--sun", "30,45,1,2"),
        ("--sun", "east,45"),
        ("--sky", "0"),
        ("--sky", "-1"),
        ("--sky", "nan"),
        ("--sky", "bright"),
    ] {
        let out = detp(&["info", s, flag, value]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: {stderr}");
        assert!(stderr.contains(flag), "{flag} {value}: {stderr}");
    }
}

#[test]
fn a_picture_under_the_sky_shows_it_above_the_horizon() {
    // Camera 1 m over a 20 m floor of albedo 0.5, looking along −Z: rays that go up leave
    // the scene and show L; the floor under the camera shows albedo/π · πL = L/2.
    let dir = tempfile::tempdir().unwrap();
    let scene = floor_scene(dir.path(), 0.5);
    let exr = dir.path().join("sky.exr");
    detp_ok(&[
        "render",
        scene.to_str().unwrap(),
        "--sky",
        "4",
        "--width",
        "16",
        "--height",
        "16",
        "--photons",
        "1e5",
        "--out",
        exr.to_str().unwrap(),
    ]);
    let image = exr_reader::read(&std::fs::read(&exr).unwrap());
    let red = &image.channels["R"];
    for x in 0..16 {
        assert_eq!(red[x], 4.0, "top row, pixel {x}");
        let floor = red[15 * 16 + x];
        assert!((floor - 2.0).abs() < 0.1, "bottom row, pixel {x}: {floor}");
    }
}

#[test]
fn sun_and_sky_results_do_not_depend_on_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let scene = cube_on_floor(dir.path());
    let csv = write_points(
        dir.path(),
        &[
            (Vec3::new(2.0, 0.0, 0.5), Vec3::Y),
            (Vec3::new(1.0, 1.2, 0.0), Vec3::X),
        ],
    );
    let outputs: Vec<String> = ["1", "2"]
        .iter()
        .map(|threads| {
            let out = dir.path().join(format!("e{threads}.csv"));
            detp_ok(&[
                "--threads",
                threads,
                "irradiance",
                scene.to_str().unwrap(),
                "--points",
                csv.to_str().unwrap(),
                "--sky",
                "1.5",
                "--sun",
                "200,35",
                "--direct",
                "shadow-rays",
                "--photons",
                "5e4",
                "--out",
                out.to_str().unwrap(),
            ]);
            std::fs::read_to_string(out).unwrap()
        })
        .collect();
    assert_eq!(outputs[0], outputs[1]);
}

#[test]
fn a_batch_job_takes_sun_and_sky_keys() {
    let dir = tempfile::tempdir().unwrap();
    floor_scene(dir.path(), 0.5);
    write_points(dir.path(), &[(Vec3::new(1.0, 0.0, 2.0), Vec3::Y)]);
    let jobs = dir.path().join("jobs.toml");
    std::fs::write(
        &jobs,
        r#"
[defaults]
scene = "floor.gltf"
points = "points.csv"
photons = "2e4"
outputs = ["e.csv"]

[[job]]
name = "sun"
sun = "60,30,400"

[[job]]
name = "sky"
sky = 2
"#,
    )
    .unwrap();
    detp_ok(&["batch", jobs.to_str().unwrap()]);
    let results = dir.path().join("jobs-results");
    // Exact direct light on the open floor; its reflection leaves the scene.
    let sun = read_irradiance(&results.join("sun/e.csv"))[0];
    assert!((sun.0 - 400.0 * 0.5).abs() < 1e-3, "{sun:?}");
    let sky = read_irradiance(&results.join("sky/e.csv"))[0];
    assert!((sky.0 - 2.0 * PI).abs() < 1e-3, "{sky:?}");
}
