//! `detp scene dining` written by the CLI and read back through the public loader: the
//! room is over 10 m across and keeps every photon, its lights hang in open air inside it,
//! the two named pockets get no direct light while the open table top gets every light's,
//! and the camera sees the table and the shelf.

mod common;

use common::{
    assert_camera_sees, detp, detp_ok, generated, in_frame, load_scene, material_name,
    write_generated,
};
use detp::embree::TriangleScene;
use detp::estimate::direct::{direct_irradiance, DirectSamples};
use detp::generate::dining::{
    CEREAL_BOX, LIGHTS, LIGHT_INTENSITY, ROOM_SIZE, SHELF_BOARDS, SHELF_POCKET, TABLE_OPEN,
    TABLE_POCKET, TABLE_TOP, TEA_TIN,
};
use detp::photon::{trace_photons, TraceSettings, Tracer};
use detp::scene::Scene;
use glam::{DVec3, Vec3};
use std::f32::consts::PI;
use std::path::{Path, PathBuf};

fn dining() -> (Scene, TriangleScene) {
    generated("dining")
}

fn write_dining(dir: &Path) -> PathBuf {
    write_generated(dir, "dining")
}

/// `n` directions spread evenly over the sphere (a Fibonacci spiral).
fn sphere_directions(n: usize) -> Vec<Vec3> {
    let golden = PI * (3.0 - 5f32.sqrt());
    (0..n)
        .map(|k| {
            let y = 1.0 - 2.0 * (k as f32 + 0.5) / n as f32;
            let r = (1.0 - y * y).sqrt();
            let phi = golden * k as f32;
            Vec3::new(r * phi.cos(), y, r * phi.sin())
        })
        .collect()
}

#[test]
fn the_room_is_ten_metres_across_and_keeps_every_photon() {
    let (scene, bvh) = dining();
    let size = scene.bounds.max - scene.bounds.min;
    assert!((size - ROOM_SIZE).abs().max_element() < 1e-5, "{size}");
    assert!(size.length() >= 10.0, "diagonal {}", size.length());
    assert_eq!(scene.lights.len(), LIGHTS.len());

    let tracer = Tracer::new(&scene, &bvh);
    let photons = 200_000;
    let (rays, stats) = trace_photons(
        &tracer,
        &TraceSettings {
            photons,
            seed: 9,
            max_bounces: 100,
        },
        &|_| {},
    );
    assert_eq!(stats.photons, photons);
    assert!(stats.segments > 2 * photons, "photons bounce");
    let escaped = rays.iter().filter(|s| !s.landed).count();
    assert_eq!(
        escaped, 0,
        "{escaped} of {} segments left the room",
        stats.segments
    );
}

#[test]
fn rays_from_the_open_room_meet_a_surface_in_every_direction() {
    let (scene, bvh) = dining();
    // Free air: the middle over the table, high corners, low under the shelf's front and
    // beside the table.
    let from = [
        Vec3::new(4.0, 2.0, 3.0),
        Vec3::new(0.2, 2.9, 0.2),
        Vec3::new(7.8, 2.9, 5.8),
        Vec3::new(7.8, 0.05, 0.2),
        Vec3::new(1.4, 0.1, 0.6),
        Vec3::new(4.0, 0.3, 1.2),
    ];
    let walls = [scene.bounds.min, scene.bounds.max];
    for p in from {
        let origin = in_frame(&scene, p);
        for d in sphere_directions(2000) {
            let hit = bvh
                .intersect(origin, d, 0.0, f32::INFINITY)
                .unwrap_or_else(|| panic!("from {p} along {d}: nothing"));
            let at = origin + hit.t * d;
            assert!(
                at.cmpge(walls[0] - 1e-4).all() && at.cmple(walls[1] + 1e-4).all(),
                "from {p} along {d}: a hit outside the room"
            );
            let double = scene.material_of(hit.triangle).double_sided;
            assert!(
                double || hit.normal.dot(d) < 0.0,
                "from {p} along {d}: the back of {}",
                material_name(&scene, hit.triangle)
            );
        }
    }
}

#[test]
fn each_light_hangs_in_open_air_inside_the_room() {
    let (scene, bvh) = dining();
    assert_eq!(scene.lights.len(), LIGHTS.len());
    for (k, &declared) in LIGHTS.iter().enumerate() {
        let name = format!("light {}", k + 1);
        let light = scene.lights.iter().find(|l| l.name == name).unwrap();
        assert!((light.position - in_frame(&scene, declared)).length() < 1e-5);
        assert!(
            light.position.cmpgt(scene.bounds.min).all()
                && light.position.cmplt(scene.bounds.max).all(),
            "{} is outside the room",
            light.name
        );
        // Inside a closed solid, it would see the backs of its faces.
        let mut nearest = f32::INFINITY;
        for d in sphere_directions(2000) {
            let hit = bvh
                .intersect(light.position, d, 0.0, f32::INFINITY)
                .unwrap();
            nearest = nearest.min(hit.t);
            let double = scene.material_of(hit.triangle).double_sided;
            assert!(
                double || hit.normal.dot(d) < 0.0,
                "{}: the back of {}",
                light.name,
                material_name(&scene, hit.triangle)
            );
        }
        assert!(nearest > 0.4, "{}: a surface {nearest} m away", light.name);
    }
}

/// Whether a straight way from `p` (on a surface facing up) to `light` is blocked.
fn shadowed(bvh: &TriangleScene, p: Vec3, light: Vec3) -> bool {
    let origin = p + 1e-4 * Vec3::Y;
    let to = light - origin;
    bvh.occluded(origin, to.normalize(), 0.0, to.length() - 1e-4)
}

/// Checks that `point` lies on an upward face of `surface`, between two faces of the
/// named materials `gap / 2` away along −x and +x.
fn assert_in_gap(
    scene: &Scene,
    bvh: &TriangleScene,
    point: Vec3,
    surface: &str,
    sides: [&str; 2],
    gap: f32,
) {
    let p = in_frame(scene, point);
    let above = p + 0.01 * Vec3::Y;
    let down = bvh
        .intersect(above, Vec3::NEG_Y, 0.0, f32::INFINITY)
        .unwrap();
    assert!((down.t - 0.01).abs() < 1e-5, "{surface}: {} below", down.t);
    assert!(down.normal.normalize().y > 0.9999);
    assert_eq!(material_name(scene, down.triangle), surface);
    for (direction, side) in [Vec3::NEG_X, Vec3::X].into_iter().zip(sides) {
        let hit = bvh.intersect(above, direction, 0.0, f32::INFINITY).unwrap();
        assert!(
            (hit.t - 0.5 * gap).abs() < 1e-5,
            "{surface}: a wall {} m along {direction}",
            hit.t
        );
        assert!(
            material_name(scene, hit.triangle).starts_with(side),
            "{}",
            material_name(scene, hit.triangle)
        );
    }
}

#[test]
fn the_pockets_lie_in_narrow_gaps() {
    let (scene, bvh) = dining();
    assert_in_gap(
        &scene,
        &bvh,
        TABLE_POCKET,
        "table",
        ["cereal box", "tea tin"],
        TEA_TIN.min.x - CEREAL_BOX.max.x,
    );
    assert_in_gap(&scene, &bvh, SHELF_POCKET, "shelf", ["book", "book"], 0.01);
    assert_eq!(SHELF_POCKET.y, SHELF_BOARDS[2].max.y);
}

#[test]
fn the_pockets_see_no_light_and_the_open_table_top_sees_every_light() {
    let (scene, bvh) = dining();
    for (name, pocket) in [
        ("table pocket", TABLE_POCKET),
        ("shelf pocket", SHELF_POCKET),
    ] {
        let p = in_frame(&scene, pocket);
        for light in &scene.lights {
            assert!(
                shadowed(&bvh, p, light.position),
                "{name} sees {}",
                light.name
            );
        }
    }
    let open = in_frame(&scene, TABLE_OPEN);
    for light in &scene.lights {
        assert!(
            !shadowed(&bvh, open, light.position),
            "{} is hidden",
            light.name
        );
    }

    // Direct light by detp's shadow rays against I·cosθ/r² from each light in the open,
    // and none in the pockets.
    let points = [TABLE_OPEN, TABLE_POCKET, SHELF_POCKET].map(|p| in_frame(&scene, p));
    let direct = direct_irradiance(
        &scene,
        &bvh,
        &points,
        &[Vec3::Y; 3],
        DirectSamples::Auto,
        1,
        &|_| {},
    );
    let want: DVec3 = scene
        .lights
        .iter()
        .map(|l| {
            let to = (l.position - points[0]).as_dvec3();
            l.intensity.as_dvec3() * to.y / to.length().powi(3)
        })
        .sum();
    let color = scene.lights[0].intensity / LIGHT_INTENSITY;
    assert!((color - Vec3::new(1.0, 0.92, 0.8)).abs().max_element() < 1e-6);
    let e = direct.irradiance[0];
    assert!(
        ((e - want).abs() / want).max_element() < 2e-5,
        "{e} against {want}"
    );
    assert_eq!(direct.irradiance[1], DVec3::ZERO);
    assert_eq!(direct.irradiance[2], DVec3::ZERO);
}

#[test]
fn the_camera_sees_the_table_and_the_shelf() {
    let (scene, bvh) = dining();
    let corner = |x: f32, z: f32| Vec3::new(x, TABLE_TOP.max.y, z);
    let targets = [
        ("open table top", TABLE_OPEN),
        ("cereal box", Vec3::new(3.75, CEREAL_BOX.max.y, 3.0)),
        (
            "near corner",
            corner(TABLE_TOP.max.x - 0.02, TABLE_TOP.max.z - 0.02),
        ),
        ("kettle's knob", Vec3::new(4.15, 0.965, 3.0)),
        ("a shelf board's front", Vec3::new(1.2, 1.51, 0.32)),
    ];
    assert_camera_sees(&scene, &bvh, &targets);
}

#[test]
fn info_reports_the_lights_and_the_file_is_the_same_each_time() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_dining(dir.path());
    let out = detp_ok(&["info", path.to_str().unwrap()]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("lights     4 punctual"), "{text}");
    let scene = load_scene(&path);
    assert!(
        text.contains(&format!("triangles  {} ", scene.triangles.len())),
        "{text}"
    );
    assert!(
        (10_000..60_000).contains(&scene.triangles.len()),
        "{} triangles",
        scene.triangles.len()
    );

    let again = dir.path().join("again.gltf");
    detp_ok(&["scene", "dining", "--out", again.to_str().unwrap()]);
    let twice = dir.path().join("twice.gltf");
    detp_ok(&["scene", "dining", "--out", twice.to_str().unwrap()]);
    assert_eq!(
        std::fs::read(&again).unwrap(),
        std::fs::read(&twice).unwrap()
    );
    assert_eq!(load_scene(&again).triangles.len(), scene.triangles.len());
}

#[test]
fn an_unwritable_output_exits_2_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("missing").join("dining.glb");
    let out = detp(&["scene", "dining", "--out", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(bad.to_str().unwrap()), "{stderr}");
}
