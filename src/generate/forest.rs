//! A forest: one tree of the tree scene's kind (§3 of the paper) placed many times on a
//! ground plane, as glTF instancing (one mesh, a node per tree) or baked (a copy of the
//! tree's triangles per tree, the twin that instancing must match in light).

use super::tree::{tree_scene, TreeBudget, TreeSettings, MIN_TRIANGLES, SCENE_LENGTH};
use crate::output::gltf_writer::{GltfDocument, MeshData, Placement};
use crate::photon::PhotonRng;
use glam::{Affine3A, Quat, Vec3};

/// What to grow.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ForestSettings {
    pub trees: usize,
    /// Triangles of one tree (bark and leaves), at least `MIN_TRIANGLES − 2`; the tree gets
    /// this many exactly when the ground grid's size settles (it does for every count
    /// tried; `detp scene forest` prints the count).
    pub triangles_per_tree: usize,
    pub seed: u64,
    /// Copy each tree's triangles instead of instancing one mesh.
    pub baked: bool,
}

/// Distance between neighbouring trees, in metres.
pub const SPACING: f32 = 0.6 * SCENE_LENGTH;

/// The forest as a glTF document, `None` when a tree would have too few triangles.
pub fn forest_scene(settings: &ForestSettings) -> Option<GltfDocument> {
    // The tree scene spends part of its budget on a ground grid, which the forest
    // replaces: ask for the tree's triangles plus that grid's (a fixed point, reached in a
    // few steps as the grid grows with the budget).
    if settings.triangles_per_tree + 2 < MIN_TRIANGLES {
        return None;
    }
    let mut total = settings.triangles_per_tree + 2;
    for _ in 0..8 {
        let n = TreeBudget::for_triangles(total)?.ground_cells;
        total = settings.triangles_per_tree + 2 * n * n;
    }
    let mut doc = tree_scene(&TreeSettings {
        triangles: total,
        seed: settings.seed,
    })?;
    let side = (settings.trees as f64).sqrt().ceil() as usize;
    let half = 0.5 * side as f32 * SPACING;
    // A ground plane of two triangles under the whole forest.
    let ground = &mut doc.meshes[0];
    ground.positions = vec![
        Vec3::new(-half, 0.0, -half),
        Vec3::new(half, 0.0, -half),
        Vec3::new(-half, 0.0, half),
        Vec3::new(half, 0.0, half),
    ];
    ground.indices = vec![0, 2, 1, 1, 2, 3];
    let mut rng = PhotonRng::for_photon(settings.seed, u64::MAX - 1);
    let placements: Vec<(Vec3, Quat, f32)> = (0..settings.trees)
        .map(|k| {
            let (i, j) = ((k % side) as f32, (k / side) as f32);
            let jitter = Vec3::new(rng.uniform() - 0.5, 0.0, rng.uniform() - 0.5) * 0.3 * SPACING;
            let at = Vec3::new(
                -half + (i + 0.5) * SPACING,
                0.0,
                -half + (j + 0.5) * SPACING,
            );
            let turn = Quat::from_rotation_y(std::f32::consts::TAU * rng.uniform());
            (at + jitter, turn, 0.8 + 0.4 * rng.uniform())
        })
        .collect();
    if settings.baked {
        let tree: Vec<MeshData> = doc.meshes.drain(1..).collect();
        for (k, &(at, turn, scale)) in placements.iter().enumerate() {
            let placed = Affine3A::from_scale_rotation_translation(Vec3::splat(scale), turn, at);
            for part in &tree {
                doc.meshes.push(MeshData {
                    name: format!("{} {k}", part.name),
                    positions: part
                        .positions
                        .iter()
                        .map(|&p| placed.transform_point3(p))
                        .collect(),
                    normals: None,
                    indices: part.indices.clone(),
                    material: part.material,
                    ..MeshData::default()
                });
            }
        }
    } else {
        doc.placements = placements
            .iter()
            .map(|&(translation, rotation, scale)| Placement {
                meshes: (1..doc.meshes.len()).collect(),
                translation,
                rotation,
                scale,
            })
            .collect();
    }
    doc.cameras[0].position = Vec3::new(0.0, 0.25 * half + 4.0, half + 6.0);
    doc.source_note = format!(
        "detp scene forest --trees {} --triangles-per-tree {} --seed {}{}",
        settings.trees,
        settings.triangles_per_tree,
        settings.seed,
        if settings.baked { " --baked" } else { "" }
    );
    Some(doc)
}
