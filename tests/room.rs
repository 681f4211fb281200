//! `detp scene room` written by the CLI and read back through the public loader: the room
//! keeps every photon, the shelf lights hang 1 cm under their boards, the cabinets stand on
//! the floor, the lamp's light is inside its shade, and the camera sees what it is for.

mod common;

use common::{
    assert_camera_sees, detp, detp_ok, generated, in_frame, load_scene, material_name,
    write_generated,
};
use detp::embree::TriangleScene;
use detp::generate::room::{Block, CABINETS, SHELVES, TABLE_TOP};
use detp::photon::{trace_photons, TraceSettings, Tracer};
use detp::scene::Scene;
use glam::Vec3;
use std::f32::consts::PI;
use std::path::{Path, PathBuf};

fn room() -> (Scene, TriangleScene) {
    generated("room")
}

fn write_room(dir: &Path) -> PathBuf {
    write_generated(dir, "room")
}

#[test]
fn the_room_is_closed_every_photon_lands() {
    let (scene, bvh) = room();
    assert_eq!(scene.lights.len(), 3);
    let tracer = Tracer::new(&scene, &bvh);
    let photons = 200_000;
    let (rays, stats) = trace_photons(
        &tracer,
        &TraceSettings {
            photons,
            seed: 5,
            max_bounces: 100,
        },
        &|_| {},
    );
    assert_eq!(stats.photons, photons);
    assert!(stats.segments > photons, "photons bounce");
    let escaped = rays.iter().filter(|s| !s.landed).count();
    assert_eq!(
        escaped, 0,
        "{escaped} of {} segments left the room",
        stats.segments
    );
}

#[test]
fn each_shelf_light_hangs_one_centimetre_under_a_board_facing_it() {
    let (scene, bvh) = room();
    let shelf_lights: Vec<_> = scene
        .lights
        .iter()
        .filter(|l| l.name.starts_with("shelf light"))
        .collect();
    assert_eq!(shelf_lights.len(), 2);
    for light in shelf_lights {
        let hit = bvh
            .intersect(light.position, Vec3::Y, 0.0, f32::INFINITY)
            .unwrap_or_else(|| panic!("{}: nothing above", light.name));
        assert!(
            (hit.t - 0.01).abs() < 1e-5,
            "{}: surface {} m above",
            light.name,
            hit.t
        );
        assert!(
            hit.normal.normalize().dot(Vec3::NEG_Y) > 0.9999,
            "{}: the surface above does not face down ({:?})",
            light.name,
            hit.normal
        );
        assert_eq!(material_name(&scene, hit.triangle), "shelf");
    }
}

/// Triangles of `scene` with a cabinet material and every vertex inside `block` (the
/// generator's declared cabinet, in the room frame).
fn cabinet_triangles(scene: &Scene, block: &Block) -> Vec<u32> {
    let (lo, hi) = (
        in_frame(scene, block.min) - Vec3::splat(1e-5),
        in_frame(scene, block.max) + Vec3::splat(1e-5),
    );
    (0..scene.triangles.len() as u32)
        .filter(|&t| material_name(scene, t).starts_with("cabinet"))
        .filter(|&t| {
            scene
                .triangle_vertices(t)
                .iter()
                .all(|p| p.cmpge(lo).all() && p.cmple(hi).all())
        })
        .collect()
}

#[test]
fn cabinets_are_closed_boxes_standing_on_the_floor() {
    let (scene, bvh) = room();
    // The floor is the room's lowest surface: the bottom of the bounds, and what a ray
    // straight down from the middle of the free floor meets, looking up.
    let floor = scene.bounds.min.y;
    let open_floor = in_frame(&scene, Vec3::new(3.8, 1.0, 3.3));
    let hit = bvh
        .intersect(open_floor, Vec3::NEG_Y, 0.0, f32::INFINITY)
        .unwrap();
    assert!((open_floor.y - hit.t - floor).abs() < 1e-5);
    assert!(hit.normal.normalize().y > 0.9999);
    assert_eq!(material_name(&scene, hit.triangle), "floor (wood)");

    let mut flush_with_a_wall = 0;
    for (k, block) in CABINETS.iter().enumerate() {
        let triangles = cabinet_triangles(&scene, block);
        assert_eq!(triangles.len(), 12, "cabinet {k}: six quads");
        let size = block.size();
        let surface = 2.0 * (size.x * size.y + size.y * size.z + size.z * size.x);
        let footprint = size.x * size.z;
        let (mut area, mut bottom_area) = (0.0, 0.0);
        let mut lowest = f32::INFINITY;
        for &t in &triangles {
            let (a, normal) = scene.triangle_area_normal(t);
            area += a;
            let vertices = scene.triangle_vertices(t);
            lowest = vertices.iter().map(|p| p.y).fold(lowest, f32::min);
            if vertices.iter().all(|p| (p.y - floor).abs() < 1e-6) {
                bottom_area += a;
                assert!(normal.y < -0.9999, "cabinet {k}: its bottom looks up");
            }
        }
        assert!(
            (lowest - floor).abs() < 1e-6,
            "cabinet {k}: lowest {lowest} vs floor {floor}"
        );
        assert!(
            (area - surface).abs() < 1e-5 * surface,
            "cabinet {k}: area {area} vs {surface}"
        );
        assert!(
            (bottom_area - footprint).abs() < 1e-5 * footprint,
            "cabinet {k}: bottom {bottom_area} m² vs footprint {footprint} m²"
        );
        // From just above the floor inside the cabinet (off its faces' diagonals): the
        // floor 1 mm below, the cabinet's own sides all around.
        let at = block.min + Vec3::new(0.4 * size.x, 0.001, 0.45 * size.z);
        let inside = in_frame(&scene, at);
        let down = bvh
            .intersect(inside, Vec3::NEG_Y, 0.0, f32::INFINITY)
            .unwrap();
        assert!(
            (down.t - 0.001).abs() < 1e-5,
            "cabinet {k}: floor {} below",
            down.t
        );
        for (direction, distance) in [
            (Vec3::X, block.max.x - at.x),
            (Vec3::NEG_X, at.x - block.min.x),
            (Vec3::Z, block.max.z - at.z),
            (Vec3::NEG_Z, at.z - block.min.z),
        ] {
            let side = bvh
                .intersect(inside, direction, 0.0, f32::INFINITY)
                .unwrap();
            assert!(material_name(&scene, side.triangle).starts_with("cabinet"));
            assert!(
                (side.t - distance).abs() < 1e-5,
                "cabinet {k}: side at {}",
                side.t
            );
        }
        let (lo, hi) = (in_frame(&scene, block.min), in_frame(&scene, block.max));
        let walls = [scene.bounds.min, scene.bounds.max];
        if [lo.x, hi.x, lo.z, hi.z].iter().any(|&c| {
            walls
                .iter()
                .any(|w| (c - w.x).abs() < 1e-6 || (c - w.z).abs() < 1e-6)
        }) {
            flush_with_a_wall += 1;
        }
    }
    assert!(flush_with_a_wall >= 1, "no cabinet stands against a wall");
}

#[test]
fn the_lamp_light_is_inside_its_open_shade() {
    let (scene, bvh) = room();
    let lamp = scene
        .lights
        .iter()
        .find(|l| l.name == "ceiling lamp")
        .expect("the ceiling lamp");
    // Sideways and obliquely up, every ray meets the shade close by.
    for elevation in [0.0f32, 0.3, 0.8] {
        for k in 0..24 {
            let phi = 2.0 * PI * (k as f32 + 0.5) / 24.0;
            let direction = Vec3::new(
                elevation.cos() * phi.cos(),
                elevation.sin(),
                elevation.cos() * phi.sin(),
            );
            let hit = bvh
                .intersect(lamp.position, direction, 0.0, f32::INFINITY)
                .unwrap();
            assert_eq!(
                material_name(&scene, hit.triangle),
                "lamp shade",
                "elevation {elevation}, azimuth {phi}"
            );
            assert!(hit.t < 0.5, "shade {} m away", hit.t);
        }
    }
    // Steeply up it shines out of the open top onto the ceiling (or the cord).
    for k in 0..8 {
        let phi = 2.0 * PI * (k as f32 + 0.5) / 8.0;
        let up = Vec3::new(0.25 * phi.cos(), 1.0, 0.25 * phi.sin()).normalize();
        let hit = bvh
            .intersect(lamp.position, up, 0.0, f32::INFINITY)
            .unwrap();
        let name = material_name(&scene, hit.triangle);
        assert!(name == "ceiling" || name == "lamp cord", "{name}");
    }
    // Straight down it shines out of the open bottom onto the table top.
    let down = bvh
        .intersect(lamp.position, Vec3::NEG_Y, 0.0, f32::INFINITY)
        .unwrap();
    assert_eq!(material_name(&scene, down.triangle), "table");
    let table_top = in_frame(&scene, TABLE_TOP.max).y;
    assert!((lamp.position.y - down.t - table_top).abs() < 1e-5);
    assert!(scene.material_of(down.triangle).albedo.max_element() > 0.0);
    let shade = scene
        .materials
        .iter()
        .find(|m| m.name == "lamp shade")
        .unwrap();
    assert!(shade.double_sided);
}

#[test]
fn the_camera_sees_the_table_the_shelves_and_a_cabinet() {
    let (scene, bvh) = room();
    // Front faces, to one side of their middle (and of their quads' diagonals).
    let front_face = |b: &Block| Vec3::new(b.min.x + 0.75 * b.size().x, b.centre().y, b.max.z);
    let targets = [
        (
            "table top",
            Vec3::new(
                TABLE_TOP.centre().x,
                TABLE_TOP.max.y,
                TABLE_TOP.max.z - 0.05,
            ),
        ),
        ("shelf 1", front_face(&SHELVES[0])),
        ("shelf 2", front_face(&SHELVES[1])),
        ("cabinet 1", front_face(&CABINETS[0])),
    ];
    assert_camera_sees(&scene, &bvh, &targets);
}

#[test]
fn info_reports_the_lights_and_the_file_is_the_same_each_time() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_room(dir.path());
    let out = detp_ok(&["info", path.to_str().unwrap()]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("lights     3 punctual"), "{text}");
    for name in ["ceiling lamp", "shelf light 1", "shelf light 2"] {
        assert!(
            text.lines()
                .any(|l| l.trim_start().starts_with(name) && l.contains("point, intensity")),
            "{name} missing: {text}"
        );
    }
    let scene = load_scene(&path);
    assert!(
        text.contains(&format!("triangles  {} ", scene.triangles.len())),
        "{text}"
    );
    assert!(scene.triangles.len() < 5000);

    let again = dir.path().join("again.glb");
    detp_ok(&["scene", "room", "--out", again.to_str().unwrap()]);
    assert_eq!(
        std::fs::read(&path).unwrap(),
        std::fs::read(&again).unwrap()
    );
}

#[test]
fn an_unwritable_output_exits_2_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("missing").join("room.glb");
    let out = detp(&["scene", "room", "--out", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(bad.to_str().unwrap()), "{stderr}");
}
