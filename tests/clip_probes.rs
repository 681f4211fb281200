//! The clipping's surface probes answered by proof ([`Probes::ProvenSkipped`], the default)
//! give the supports of casting every probe ray ([`Probes::Rays`]) bit for bit: on the
//! Cornell box, the room, the dining room, the forest (instanced trees) and a tree, at
//! points sampled over the surfaces and at every mesh vertex (where the probes start on
//! edges and corners), and on gltfpack's quantized Cornell box at the original's points,
//! a hair off the moved surfaces — while casting far fewer rays.

mod common;

use common::*;
use detp::detp::clip::{ClipShare, Probes};
use detp::detp::points::{self, Points};
use detp::embree::TriangleScene;
use detp::scene::Scene;

/// Both ways at d = `share` of the diagonal: the same free radii, and the proven way's
/// ray count over the rays' way.
fn both_ways(name: &str, scene: &Scene, bvh: &TriangleScene, pts: &Points, share: f32) -> f64 {
    let discs = pts.discs(share * scene.bounds.diagonal());
    let clip = |probes| ClipShare::clipped(&discs, scene, bvh, 32, (0, 1), probes, &|_| {});
    let (rays, proven) = (clip(Probes::Rays), clip(Probes::ProvenSkipped));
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
        "{name}: no sector is cut, so the probes were never tested"
    );
    proven.rays_cast as f64 / rays.rays_cast as f64
}

#[test]
fn proven_probes_give_the_supports_of_their_rays() {
    let cornell = load_scene(&cornell_path());
    let cornell_bvh = bvh(&cornell);
    let share = both_ways(
        "cornell samples",
        &cornell,
        &cornell_bvh,
        &points::samples(&cornell, 2000, 3),
        0.02,
    );
    assert!(
        share < 0.5,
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
        both_ways(name, &scene, &bvh, &points::samples(&scene, 2000, 5), share);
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
fn proven_probes_hold_a_hair_off_gltfpacks_moved_surfaces() {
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
