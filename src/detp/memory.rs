//! Memory estimates made before building a ray store or a disc index, so that a run too
//! large for the machine is refused with a message saying which parameter to change,
//! instead of failing half-way. Estimates, not bounds: they follow the structures' sizes
//! measured by `detp bench irradiance`.

use super::clip::MAX_LEVELS;
use super::Method;
use crate::photon::BYTES_PER_SEGMENT;
use crate::scene::Scene;

/// Expected segments per photon: with Russian roulette at q = the largest albedo channel,
/// a path lands 1/(1 − q̄) times on average (q̄ the area-weighted mean), at most
/// `max_bounces` + 1.
pub fn segments_per_photon(scene: &Scene, max_bounces: u8) -> f64 {
    let (mut area, mut weighted) = (0.0f64, 0.0f64);
    let texture_means: Vec<glam::Vec4> = scene.textures.iter().map(|t| t.mean()).collect();
    for t in 0..scene.triangle_count() as u32 {
        let a = f64::from(scene.triangle_area_normal(t).0);
        area += a;
        let material = scene.material_of(t);
        let texture = material
            .base_color_texture
            .map_or(glam::Vec4::ONE, |r| texture_means[r.texture as usize]);
        let albedo = material.albedo * texture.truncate();
        weighted += a * f64::from(albedo.max_element().min(1.0));
    }
    let q = if area > 0.0 { weighted / area } else { 0.0 };
    let cap = f64::from(max_bounces) + 1.0;
    if q >= 1.0 {
        cap
    } else {
        (1.0 / (1.0 - q)).min(cap)
    }
}

/// Bytes of the stored segments of `photons` photons.
pub fn ray_store_bytes(scene: &Scene, photons: u64, max_bounces: u8) -> f64 {
    photons as f64 * segments_per_photon(scene, max_bounces) * BYTES_PER_SEGMENT as f64
}

/// What a run will index: enough to estimate the structure's size before building it.
#[derive(Debug, Clone, Copy)]
pub struct IndexPlan {
    pub method: Method,
    pub points: usize,
    pub segments: f64,
    pub radius: f32,
    pub octree_depth: Option<u32>,
    pub q: f32,
    pub threads: usize,
}

/// Bytes of a segment in a filtered list ([`super::scan::HeldSegments`]): seven f32 of
/// the kernel's, an index and an RGB power.
pub const HELD_SEGMENT_BYTES: f64 = 44.0;
/// A box-tree thread's lists along its path from the root, in segments of the batch
/// (measured in docs/benchmarks.md, "The box tree").
const BOX_TREE_PATH_LISTS: f64 = 2.5;

/// Bytes of a method's own structure.
pub fn index_bytes(plan: &IndexPlan, scene: &Scene) -> f64 {
    let n = plan.points as f64;
    match plan.method {
        Method::Raw => 0.0,
        // Each thread's chain holds at most all segments at each level, shrinking by Q²
        // per level for rays spread through the scene: ≤ 1/(1 − Q²) of them.
        Method::SphereCache => {
            plan.segments * HELD_SEGMENT_BYTES * plan.threads as f64
                / (1.0 - f64::from(plan.q * plan.q)).max(1e-3)
        }
        // Each thread's path from the root holds a list per node, the lists shrinking
        // down the path, plus a ring sum per disc.
        Method::BoxTree => {
            plan.segments * HELD_SEGMENT_BYTES * BOX_TREE_PATH_LISTS * plan.threads as f64
                + n * (MAX_LEVELS * 24) as f64
        }
        // Measured ≈ 150 B of BVH per disc, plus the 28-byte disc itself.
        Method::DiscEmbree => n * 180.0,
        // A 32-byte record per disc, ~10 B of nodes, and the build's two boxes per disc.
        Method::DiscBvh => n * 90.0,
        Method::DiscOctree => {
            let side = f64::from((scene.bounds.max - scene.bounds.min).max_element())
                .max(f64::MIN_POSITIVE);
            let depth = plan
                .octree_depth
                .unwrap_or_else(|| super::octree::auto_depth(side as f32, plan.radius));
            let voxel = side / f64::from(1u32 << depth.min(20));
            // A flat disc's box spans about (2d/voxel + 1)² leaves; a reference is 4 bytes
            // and nodes add about half as much again.
            let per_disc = (2.0 * f64::from(plan.radius) / voxel + 1.0).powi(2);
            n * per_disc * 6.0
        }
        // kiddo's k-d tree: a point and an index per landing, twice over (the photon map's
        // over all segments, the landing estimator's over one batch's).
        Method::PhotonMap | Method::Landing => plan.segments * 32.0,
    }
}

/// A safe default limit: half of the machine's memory (Linux `MemTotal`), else 4 GiB.
pub fn default_limit_bytes() -> u64 {
    machine_memory_bytes().map_or(4 << 30, |m| m / 2)
}

pub fn machine_memory_bytes() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
