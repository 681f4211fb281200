//! A procedural tree on a ground plane, like the paper's first tree scene (§3: 72 500
//! triangles, ground edges ≈ 2 % and leaf edges ≈ 1 % of the scene's length).
//!
//! The scene is 10 m across: a square ground grid, a trunk with recursively branching
//! tapered limbs, and small double-sided leaf triangles around the outermost branches,
//! lit by a directional sun. The triangle count is met exactly; the same seed gives the
//! same file.

use crate::output::gltf_writer::{
    CameraData, GltfDocument, LightData, MaterialData, MeshData, PunctualLight,
};
use crate::photon::PhotonRng;
use crate::scene::Projection;
use glam::{Quat, Vec3};
use std::f32::consts::PI;

/// Side of the ground square: the scene's length.
pub const SCENE_LENGTH: f32 = 10.0;
/// Sides of each branch's tube.
const TUBE_SIDES: u32 = 6;
const TRIANGLES_PER_BRANCH: usize = 2 * TUBE_SIDES as usize;
/// Smallest tree: one ground quad and a trunk.
pub const MIN_TRIANGLES: usize = 2 + TRIANGLES_PER_BRANCH;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TreeSettings {
    pub triangles: usize,
    pub seed: u64,
}

impl Default for TreeSettings {
    fn default() -> Self {
        TreeSettings {
            triangles: 72_500,
            seed: 1,
        }
    }
}

/// How the triangle budget is spent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TreeBudget {
    /// Ground squares per side (two triangles each).
    pub ground_cells: usize,
    /// Levels of branching below the trunk (each branch splits in three).
    pub branch_levels: u32,
    pub leaves: usize,
}

impl TreeBudget {
    pub fn for_triangles(triangles: usize) -> Option<TreeBudget> {
        if triangles < MIN_TRIANGLES {
            return None;
        }
        // Ground edge 2 % of the length (50 cells) when the budget allows, at most a
        // quarter of the triangles otherwise; branches at most an eighth.
        let ground_cells = (((triangles / 8) as f64).sqrt() as usize).clamp(1, 50);
        let branches_for = |levels: u32| (3usize.pow(levels + 1) - 1) / 2;
        let mut branch_levels = 0;
        while branch_levels < 6
            && branches_for(branch_levels + 1) * TRIANGLES_PER_BRANCH <= triangles / 8
        {
            branch_levels += 1;
        }
        let used =
            2 * ground_cells * ground_cells + branches_for(branch_levels) * TRIANGLES_PER_BRANCH;
        Some(TreeBudget {
            ground_cells,
            branch_levels,
            leaves: triangles.saturating_sub(used),
        })
    }
}

struct Branch {
    start: Vec3,
    end: Vec3,
    radius: f32,
}

/// The branches grown so far, and which of them are outermost (where leaves go).
struct Crown {
    branches: Vec<Branch>,
    tips: Vec<usize>,
}

impl Crown {
    /// Adds a branch from `start` along `direction`, then `levels` more levels of three
    /// children each, shorter and thinner, spread around and tilted up.
    fn grow(
        &mut self,
        rng: &mut PhotonRng,
        start: Vec3,
        direction: Vec3,
        length: f32,
        radius: f32,
        levels: u32,
    ) {
        let end = start + direction * length;
        self.branches.push(Branch { start, end, radius });
        if levels == 0 {
            self.tips.push(self.branches.len() - 1);
            return;
        }
        let axis_turn = 2.0 * PI * rng.uniform();
        for k in 0..3 {
            let around = Quat::from_axis_angle(direction, axis_turn + k as f32 * 2.0 * PI / 3.0);
            let side = around * direction.any_orthonormal_vector();
            let tilt = 0.45 + 0.35 * rng.uniform();
            let child = (direction * tilt.cos() + side * tilt.sin() + Vec3::Y * 0.25).normalize();
            let scale = 0.62 + 0.12 * rng.uniform();
            self.grow(rng, end, child, length * scale, radius * 0.6, levels - 1);
        }
    }
}

/// The tree scene as a glTF document.
pub fn tree_scene(settings: &TreeSettings) -> Option<GltfDocument> {
    let budget = TreeBudget::for_triangles(settings.triangles)?;
    let mut rng = PhotonRng::for_photon(settings.seed, u64::MAX);

    let n = budget.ground_cells;
    let cell = SCENE_LENGTH / n as f32;
    let mut ground = MeshData {
        name: "ground".into(),
        positions: Vec::new(),
        normals: None,
        indices: Vec::new(),
        material: 0,
        ..MeshData::default()
    };
    for j in 0..=n {
        for i in 0..=n {
            ground.positions.push(Vec3::new(
                -0.5 * SCENE_LENGTH + i as f32 * cell,
                0.0,
                -0.5 * SCENE_LENGTH + j as f32 * cell,
            ));
        }
    }
    for j in 0..n as u32 {
        for i in 0..n as u32 {
            let a = j * (n as u32 + 1) + i;
            let (b, c, d) = (a + 1, a + n as u32 + 1, a + n as u32 + 2);
            // Counter-clockwise seen from above: the front face looks up.
            ground.indices.extend([a, c, b, b, c, d]);
        }
    }

    let mut crown = Crown {
        branches: Vec::new(),
        tips: Vec::new(),
    };
    crown.grow(
        &mut rng,
        Vec3::ZERO,
        Vec3::Y,
        2.2,
        0.18,
        budget.branch_levels,
    );
    let Crown { branches, tips } = crown;
    let mut bark = MeshData {
        name: "bark".into(),
        positions: Vec::new(),
        normals: None,
        indices: Vec::new(),
        material: 1,
        ..MeshData::default()
    };
    for b in &branches {
        let axis = (b.end - b.start).normalize();
        let u = axis.any_orthonormal_vector();
        let v = axis.cross(u);
        let base = bark.positions.len() as u32;
        for s in 0..TUBE_SIDES {
            let phi = 2.0 * PI * s as f32 / TUBE_SIDES as f32;
            let radial = u * phi.cos() + v * phi.sin();
            bark.positions.push(b.start + radial * b.radius);
            bark.positions.push(b.end + radial * (b.radius * 0.6));
        }
        for s in 0..TUBE_SIDES {
            let (a0, a1) = (base + 2 * s, base + 2 * s + 1);
            let (b0, b1) = (
                base + 2 * ((s + 1) % TUBE_SIDES),
                base + 2 * ((s + 1) % TUBE_SIDES) + 1,
            );
            bark.indices.extend([a0, b0, a1, a1, b0, b1]);
        }
    }

    // Leaves: equilateral triangles of edge 1 % of the scene length, randomly oriented,
    // scattered around the outermost branches.
    let edge = 0.01 * SCENE_LENGTH;
    let mut leaves = MeshData {
        name: "leaves".into(),
        positions: Vec::new(),
        normals: None,
        indices: Vec::new(),
        material: 2,
        ..MeshData::default()
    };
    for _ in 0..budget.leaves {
        let b = &branches[tips[(rng.uniform() * tips.len() as f32) as usize % tips.len()]];
        let along = b.start + (b.end - b.start) * (0.3 + 0.7 * rng.uniform());
        let spread = 0.6 * (b.end - b.start).length().max(0.2);
        let offset = loop {
            let p = Vec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * 2.0 - Vec3::ONE;
            if p.length_squared() <= 1.0 {
                break p * spread;
            }
        };
        let centre = along + offset;
        let normal = loop {
            let p = Vec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * 2.0 - Vec3::ONE;
            let l = p.length();
            if l > 0.1 && l <= 1.0 {
                break p / l;
            }
        };
        let t = normal.any_orthonormal_vector();
        let bt = normal.cross(t);
        let turn = 2.0 * PI * rng.uniform();
        let base = leaves.positions.len() as u32;
        let circumradius = edge / 3f32.sqrt();
        for k in 0..3 {
            let phi = turn + k as f32 * 2.0 * PI / 3.0;
            leaves
                .positions
                .push(centre + circumradius * (t * phi.cos() + bt * phi.sin()));
        }
        leaves.indices.extend([base, base + 1, base + 2]);
    }

    let sun_direction = Vec3::new(0.35, -1.0, 0.25).normalize();
    let doc = GltfDocument {
        meshes: vec![ground, bark, leaves],
        materials: vec![
            MaterialData {
                name: "ground".into(),
                base_color: Vec3::new(0.30, 0.25, 0.18),
                emission: Vec3::ZERO,
                double_sided: false,
                ..MaterialData::default()
            },
            MaterialData {
                name: "bark".into(),
                base_color: Vec3::new(0.25, 0.17, 0.10),
                emission: Vec3::ZERO,
                double_sided: false,
                ..MaterialData::default()
            },
            MaterialData {
                name: "leaves".into(),
                base_color: Vec3::new(0.12, 0.42, 0.10),
                emission: Vec3::ZERO,
                double_sided: true,
                ..MaterialData::default()
            },
        ],
        lights: vec![PunctualLight {
            name: "sun".into(),
            kind: LightData::Directional,
            color: Vec3::new(1.0, 0.96, 0.9),
            intensity: 1000.0,
            position: Vec3::new(0.0, 8.0, 0.0),
            direction: sun_direction,
        }],
        cameras: vec![CameraData {
            name: "overview".into(),
            position: Vec3::new(0.0, 3.5, 13.0),
            forward: Vec3::new(0.0, -0.12, -1.0).normalize(),
            up: Vec3::Y,
            projection: Projection::Perspective {
                yfov: 0.75,
                aspect: Some(1.5),
            },
        }],
        source_note: format!(
            "detp scene tree --triangles {} --seed {}",
            settings.triangles, settings.seed
        ),
        ..GltfDocument::default()
    };
    Some(doc)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budget_meets_the_count_and_the_paper_proportions() {
        let b = TreeBudget::for_triangles(72_500).unwrap();
        assert_eq!(b.ground_cells, 50, "ground edge 2 % of the length");
        let doc = tree_scene(&TreeSettings::default()).unwrap();
        let total: usize = doc.meshes.iter().map(|m| m.indices.len() / 3).sum();
        assert_eq!(total, 72_500);
        assert!(TreeBudget::for_triangles(MIN_TRIANGLES - 1).is_none());
        let small = tree_scene(&TreeSettings {
            triangles: MIN_TRIANGLES,
            seed: 3,
        })
        .unwrap();
        assert_eq!(
            small
                .meshes
                .iter()
                .map(|m| m.indices.len() / 3)
                .sum::<usize>(),
            MIN_TRIANGLES
        );
    }
}
