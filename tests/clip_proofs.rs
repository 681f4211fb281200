//! The clipping's rays answered by proof ([`Proofs::ProvenRaysSkipped`], the default: sector
//! rays that can meet nothing, probes over a triangle's inside or over nothing) give the
//! supports of casting every ray ([`Proofs::EveryRayCast`]) bit for bit: on the Cornell
//! box, the room, the dining room, the forest (instanced trees) and a tree, at points
//! sampled over the surfaces and at every mesh vertex (where the probes start on edges
//! and corners), on gltfpack's quantized Cornell box at the original's points, a hair off
//! the moved surfaces, and beside walls, fins, slabs and rims placed at the proofs'
//! margins — while casting far fewer rays.

mod common;

use common::*;
use detp::detp::clip::{ClipShare, Proofs};
use detp::detp::points::{self, Points};
use detp::embree::TriangleScene;
use detp::output::gltf_writer::GltfDocument;
use detp::scene::Scene;
use glam::Vec3;

/// Both ways at d = `share` of the diagonal: the same free radii, and the proven way's
/// ray count over the rays' way.
fn both_ways(name: &str, scene: &Scene, bvh: &TriangleScene, pts: &Points, share: f32) -> f64 {
    both_ways_at(name, scene, bvh, pts, share * scene.bounds.diagonal())
}

/// [`both_ways`] at d = `radius` m.
fn both_ways_at(name: &str, scene: &Scene, bvh: &TriangleScene, pts: &Points, radius: f32) -> f64 {
    let discs = pts.discs(radius);
    let clip = |proofs| ClipShare::clipped(&discs, scene, bvh, 32, (0, 1), proofs, &|_| {});
    let (rays, proven) = (clip(Proofs::EveryRayCast), clip(Proofs::ProvenRaysSkipped));
    let differing = rays
        .free_squared
        .iter()
        .zip(&proven.free_squared)
        .filter(|(a, b)| a.to_bits() != b.to_bits())
        .count();
    assert_eq!(differing, 0, "{name}: {differing} sector radii differ");
    assert!(
        rays.free_squared
            .iter()
            .any(|&f| f < discs[0].radius * discs[0].radius),
        "{name}: no sector is cut, so the proofs were never tested"
    );
    let share = proven.rays_cast as f64 / rays.rays_cast as f64;
    eprintln!("{name}: {share:.3} of the rays cast");
    share
}

#[test]
fn proven_rays_give_the_supports_of_casting_them() {
    let cornell = load_scene(&cornell_path());
    let cornell_bvh = bvh(&cornell);
    let share = both_ways(
        "cornell samples",
        &cornell,
        &cornell_bvh,
        &points::samples(&cornell, 2000, 3),
        0.02,
    );
    // Most discs there have nothing near but their own wall: the proofs leave them the
    // covering ray and a few probes (every ray cast: 193 a disc).
    assert!(
        share < 0.2,
        "the Cornell box's walls are large triangles: {share}"
    );
    both_ways(
        "cornell vertices",
        &cornell,
        &cornell_bvh,
        &points::vertices(&cornell),
        0.02,
    );
    for (name, share) in [("room", 0.01), ("dining", 0.005), ("forest", 0.01)] {
        let (scene, bvh) = generated(name);
        let sampled = both_ways(name, &scene, &bvh, &points::samples(&scene, 2000, 5), share);
        if name == "room" {
            assert!(sampled < 0.1, "the room's discs are mostly free: {sampled}");
        }
        both_ways(name, &scene, &bvh, &points::vertices(&scene), share);
    }
    let dir = tempfile::tempdir().unwrap();
    let tree = dir.path().join("tree.glb");
    detp_ok(&[
        "scene",
        "tree",
        "--triangles",
        "5000",
        "--out",
        tree.to_str().unwrap(),
    ]);
    let tree = load_scene(&tree);
    let tree_bvh = bvh(&tree);
    both_ways(
        "tree",
        &tree,
        &tree_bvh,
        &points::samples(&tree, 2000, 7),
        0.01,
    );
    both_ways(
        "tree vertices",
        &tree,
        &tree_bvh,
        &points::vertices(&tree),
        0.01,
    );
}

#[test]
fn proven_rays_hold_a_hair_off_gltfpacks_moved_surfaces() {
    if !gltfpack_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let packed = dir.path().join("cornell-packed.glb");
    gltfpack(&cornell_path(), &packed, &[]);
    let original = load_scene(&cornell_path());
    let scene = load_scene(&packed);
    let bvh = bvh(&scene);
    // The original's points in the packed scene's frame, 10–20 µm off its moved surfaces
    // (many in front, many behind), and the same points snapped onto them.
    let sampled = points::samples(&original, 2000, 9);
    let pts = Points {
        positions: sampled
            .world
            .iter()
            .map(|w| (*w - scene.origin).as_vec3())
            .collect(),
        ..sampled
    };
    both_ways("packed cornell, as given", &scene, &bvh, &pts, 0.02);
    let snapped = detp::detp::snap::snap_to_surfaces(&pts, &scene, &bvh);
    assert!(snapped.moved > 100, "only {} points moved", snapped.moved);
    let on_surfaces = Points {
        positions: snapped.positions,
        ..pts
    };
    both_ways("packed cornell, snapped", &scene, &bvh, &on_surfaces, 0.02);
}

/// Where the proofs' margins are tight: on a floor, each point has beside it a box whose
/// near face stands at d·(1 + δ) — δ from −10⁻³ to 0.3, through ±10⁻⁷ — and whose top is
/// at the lifted point's height times 1 + η (the in-plane ray grazes it), or a slab over
/// it at the height the raised ray reaches, or stands on a low box's top whose edge is
/// d·(1 + δ) away (the probes find its rim). Every one gives the rays' supports.
#[test]
fn proofs_hold_at_the_edges_of_their_margins() {
    let d = 0.05f32;
    let deltas = [
        -1e-3f32, -1e-5, -1e-6, -1e-7, 0.0, 1e-7, 1e-6, 1e-5, 1e-3, 0.02, 0.3,
    ];
    let mut meshes = vec![common::square("floor", 0.0, 8.0, 0, 1.0)];
    let mut at = Vec::new();
    let mut case = 0usize;
    for i in 0..18 {
        for j in 0..18 {
            let p = Vec3::new(-3.4 + 0.4 * i as f32, 0.0, -3.4 + 0.4 * j as f32);
            let delta = deltas[case % deltas.len()];
            // The lift of a point on the floor (geom::offset_off_surface), from the
            // scene's extent: the floor's diagonal, the boxes being lower than it.
            let extent = 8.0 * std::f32::consts::SQRT_2;
            let lift = (p.abs().max_element() + extent / 64.0) / 32768.0;
            let eta = [-0.5f32, -1e-3, 0.0, 1e-3, 1.0, 3000.0][case / deltas.len() % 6];
            let near = d * (1.0 + delta);
            let (point, boxes) = match case % 4 {
                // A thin wall along sector 5's middle ray, δ·d to its side: the ray
                // grazes it or runs in its plane.
                3 => {
                    let (t, b) = detp::geom::orthonormal_basis(Vec3::Y);
                    let angle = -std::f32::consts::PI + 5.5 * (std::f32::consts::TAU / 32.0);
                    let along = angle.cos() * t + angle.sin() * b;
                    let side = along.cross(Vec3::Y) * (delta * d);
                    let (from, to) = (p + along * (0.3 * d) + side, p + along * (0.8 * d) + side);
                    let up = Vec3::Y * (lift * (1.0 + eta.abs()) * 2.0);
                    meshes.push(common::quad("fin", [from, to, to + up, from + up], 0));
                    (p, Vec::new())
                }
                // A post beside the point.
                0 => (
                    p,
                    vec![(
                        p + Vec3::new(near, 0.0, -0.01),
                        p + Vec3::new(near + 0.02, lift * (1.0 + eta), 0.01),
                    )],
                ),
                // A slab over it, where the raised ray ends.
                1 => (
                    p,
                    vec![(
                        p + Vec3::new(-0.08, near, -0.08),
                        p + Vec3::new(0.08, near + 0.01, 0.08),
                    )],
                ),
                // A point on a low box's top, its rim d·(1 + δ) away.
                _ => {
                    let top = 0.02 + lift * eta.abs().min(1.0);
                    (
                        p + Vec3::new(0.0, top, 0.0),
                        vec![(
                            p + Vec3::new(-0.1, 0.0, -0.1),
                            p + Vec3::new(near, top, 0.1),
                        )],
                    )
                }
            };
            for (min, max) in boxes {
                meshes.extend(common::outward_box(min, max, 0));
            }
            at.push((point, Vec3::Y));
            case += 1;
        }
    }
    let doc = GltfDocument {
        meshes,
        materials: vec![common::material("grey", 0.5)],
        ..GltfDocument::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let scene = load_scene(&common::write(dir.path(), "margins.gltf", &doc));
    let bvh = bvh(&scene);
    let pts = common::points_at(&scene, &at);
    let share = both_ways_at("margins", &scene, &bvh, &pts, d);
    assert!(share < 0.9, "the proofs skipped nothing: {share}");
}
