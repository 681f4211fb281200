//! Checks the generators' tests share on the meshes they build: whether a surface is
//! closed and which way it looks. Test-only; it reads meshes and changes nothing.

use crate::output::gltf_writer::{GltfDocument, MeshData};
use glam::Vec3;
use std::collections::HashMap;

fn key(p: Vec3) -> [u32; 3] {
    p.to_array().map(f32::to_bits)
}

/// Directed edges (by exact corner positions) of `meshes` that no triangle runs
/// back along: none for a closed, consistently wound surface.
pub fn open_edges(meshes: &[&MeshData]) -> Vec<(Vec3, Vec3)> {
    let mut count: HashMap<([u32; 3], [u32; 3]), i32> = HashMap::new();
    let mut ends = HashMap::new();
    for mesh in meshes {
        for t in mesh.indices.chunks(3) {
            for k in 0..3 {
                let (a, b) = (
                    mesh.positions[t[k] as usize],
                    mesh.positions[t[(k + 1) % 3] as usize],
                );
                let (ka, kb) = (key(a), key(b));
                ends.insert(ka, a);
                ends.insert(kb, b);
                if let Some(c) = count.get_mut(&(kb, ka)) {
                    *c -= 1;
                    if *c == 0 {
                        count.remove(&(kb, ka));
                    }
                } else {
                    *count.entry((ka, kb)).or_insert(0) += 1;
                }
            }
        }
    }
    count.keys().map(|(a, b)| (ends[a], ends[b])).collect()
}

/// Volume enclosed by the triangles (divergence theorem): positive when they look out.
pub fn signed_volume(mesh: &MeshData) -> f64 {
    mesh.indices
        .chunks(3)
        .map(|t| {
            let [a, b, c] = [0, 1, 2].map(|k| mesh.positions[t[k] as usize].as_dvec3());
            a.dot(b.cross(c)) / 6.0
        })
        .sum()
}

/// Asserts that the first six meshes of `doc` (walls, floor and ceiling) close a box of
/// inner size `size` without a crack, looking into it (a negative enclosed volume).
pub fn assert_closed_room_looking_in(doc: &GltfDocument, size: Vec3) {
    let walls: Vec<&MeshData> = doc.meshes[..6].iter().collect();
    assert!(open_edges(&walls).is_empty(), "the room has a crack");
    let volume: f64 = walls.iter().map(|m| signed_volume(m)).sum();
    let expected = f64::from(size.x * size.y * size.z);
    assert!((volume + expected).abs() < 1e-4, "room volume {volume}");
}
