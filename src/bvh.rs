//! The Embree triangle BVH of a scene model: its world-space triangles, the alpha filter
//! through which rays pass where a material is cut out (MASK) or partly covers (BLEND), and
//! the choice of build quality from the work a run will do ([`choose_quality`]).
//!
//! The filter holds its own copy of what coverage needs for the cut-out triangles only
//! (their texture coordinates, vertex-colour alpha, materials and textures), so opaque
//! scenes carry nothing extra and the BVH does not borrow the scene. A BLEND surface lets
//! a ray pass with probability 1 − α, decided by a hash of the ray's tag (its own random
//! bits, see [`TriangleScene::intersect_tagged`]) and the point hit: the same ray gets the
//! same answer whatever thread asks. This module joins `scene` and `embree`; it computes
//! no light.

use crate::embree::{
    BuildQuality, Device, EmbreeError, HitFilter, InstancedMesh, TriangleMesh, TriangleScene,
};
use crate::scene::{AlphaMode, MeshView, Scene, Texture, TextureRef};
use glam::Vec2;

/// Builds the BVH of `scene` — its world mesh, and each instanced mesh once with its
/// instances — at `quality`, with the alpha filter on meshes where some material lets
/// light through.
pub fn build(
    device: &Device,
    scene: &Scene,
    quality: BuildQuality,
) -> Result<TriangleScene, EmbreeError> {
    let filter =
        |mesh: MeshView| Coverage::of(scene, mesh).map(|c| Box::new(c) as Box<dyn HitFilter>);
    let world = scene.world_mesh();
    TriangleScene::build(
        device,
        TriangleMesh {
            positions: world.positions,
            triangles: world.triangles,
            filter: filter(world),
        },
        scene
            .instanced
            .iter()
            .map(|m| InstancedMesh {
                mesh: TriangleMesh {
                    positions: &m.positions,
                    triangles: &m.triangles,
                    filter: filter(m.view()),
                },
                transforms: &m.transforms,
            })
            .collect(),
        quality,
    )
}

/// Closest-hit queries a photon makes, as a run plans before tracing any: `detp bench
/// trace` measured 1.7 on the tree and 5.6 in the room.
pub const QUERIES_PER_PHOTON: f64 = 4.0;

/// Build time per triangle (s, this project's 2-core machine, both cores building) and
/// time per closest-hit ray relative to the high-quality BVH, measured on generated trees of
/// 7.25·10⁴, 5·10⁵ and 2·10⁶ triangles (docs/benchmarks.md, "Time to first photon"):
/// medium builds in 0.26–0.35 µs a triangle, high (spatial splits) in 1.7–4.0 µs and grows
/// with the count; high's rays were 0–3 % quicker. The low (Morton) build was no quicker to
/// build than medium there, with rays no quicker, so `auto` never picks it.
const MEDIUM_BUILD_SECONDS_PER_TRIANGLE: f64 = 0.35e-6;
const HIGH_BUILD_SECONDS_PER_TRIANGLE: f64 = 3.5e-6;
/// A closest-hit ray on the high-quality BVH (s, both cores), and medium's rays relative.
const HIGH_SECONDS_PER_RAY: f64 = 75e-9;
const MEDIUM_RAY_COST: f64 = 1.03;

/// The build quality that makes building the BVH of `triangles` triangles and then
/// casting `expected_rays` closest-hit rays through it quickest: high only where the rays
/// outnumber the triangles by about 10³ (path-traced references, small scenes with many
/// photons), medium otherwise. Whichever is built, a ray hits the same triangle at the same
/// distance; only where two triangles are hit at exactly the same distance could the one
/// reported differ (traversal order).
pub fn choose_quality(triangles: usize, expected_rays: f64) -> BuildQuality {
    let extra_build =
        triangles as f64 * (HIGH_BUILD_SECONDS_PER_TRIANGLE - MEDIUM_BUILD_SECONDS_PER_TRIANGLE);
    let rays_saved = expected_rays * HIGH_SECONDS_PER_RAY * (MEDIUM_RAY_COST - 1.0);
    if rays_saved > extra_build {
        BuildQuality::High
    } else {
        BuildQuality::Medium
    }
}

/// What a cut-out triangle's coverage reads.
struct CutoutTriangle {
    material: u32,
    /// Texture coordinates at the corners, in the set the base-colour texture reads.
    texcoords: [Vec2; 3],
    /// Vertex-colour alpha at the corners.
    alpha: [f32; 3],
}

struct CutoutMaterial {
    mode: AlphaMode,
    opacity: f32,
    texture: Option<TextureRef>,
}

/// Coverage of the triangles of one mesh.
struct Coverage {
    /// Per triangle: its index in `triangles`, or `u32::MAX` if opaque.
    index: Vec<u32>,
    triangles: Vec<CutoutTriangle>,
    materials: Vec<CutoutMaterial>,
    textures: Vec<Texture>,
}

impl Coverage {
    fn of(scene: &Scene, mesh: MeshView) -> Option<Coverage> {
        let cuts = |m: &u32| scene.materials[*m as usize].alpha_mode != AlphaMode::Opaque;
        if !mesh.triangle_materials.iter().any(cuts) {
            return None;
        }
        let materials: Vec<CutoutMaterial> = scene
            .materials
            .iter()
            .map(|m| CutoutMaterial {
                mode: m.alpha_mode,
                opacity: m.opacity,
                texture: m.base_color_texture,
            })
            .collect();
        let mut index = Vec::with_capacity(mesh.triangles.len());
        let mut triangles = Vec::new();
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let material = mesh.triangle_materials[t];
            let m = &materials[material as usize];
            if m.mode == AlphaMode::Opaque {
                index.push(u32::MAX);
                continue;
            }
            let set = m.texture.map_or(0, |r| usize::from(r.texcoord.min(1)));
            let texcoords = tri.map(|v| {
                mesh.texcoords
                    .get(v as usize)
                    .map_or(Vec2::ZERO, |uv| uv[set])
            });
            let alpha = tri.map(|v| mesh.colors.get(v as usize).map_or(1.0, |c| c.w));
            index.push(triangles.len() as u32);
            triangles.push(CutoutTriangle {
                material,
                texcoords,
                alpha,
            });
        }
        Some(Coverage {
            index,
            triangles,
            materials,
            textures: scene.textures.clone(),
        })
    }
}

/// A uniform number in [0, 1) from a ray's tag and the point it hits.
fn unit_hash(tag: u32, triangle: u32, u: f32, v: f32) -> f32 {
    let mut h = xxhash_rust::xxh3::Xxh3::new();
    h.update(&tag.to_le_bytes());
    h.update(&triangle.to_le_bytes());
    h.update(&u.to_bits().to_le_bytes());
    h.update(&v.to_bits().to_le_bytes());
    (h.digest() >> 40) as f32 / (1u64 << 24) as f32
}

impl HitFilter for Coverage {
    fn stops(&self, triangle: u32, u: f32, v: f32, ray_tag: u32) -> bool {
        let Some(&i) = self.index.get(triangle as usize) else {
            return true;
        };
        let Some(cutout) = self.triangles.get(i as usize) else {
            return true;
        };
        let material = &self.materials[cutout.material as usize];
        let w = 1.0 - u - v;
        let mut alpha =
            material.opacity * (cutout.alpha[0] * w + cutout.alpha[1] * u + cutout.alpha[2] * v);
        if let Some(texture) = &material.texture {
            let [a, b, c] = cutout.texcoords;
            let uv = a * w + b * u + c * v;
            let uv = texture.transform.map_or(uv, |t| t.apply(uv));
            alpha *= self.textures[texture.texture as usize]
                .sample(uv, texture.wrap, texture.nearest)
                .w;
        }
        match material.mode {
            AlphaMode::Opaque => true,
            AlphaMode::Mask { cutoff } => alpha >= cutoff,
            AlphaMode::Blend => unit_hash(ray_tag, triangle, u, v) < alpha,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn high_quality_only_where_rays_outnumber_triangles_by_the_measured_ratio() {
        // Break-even by hand: (3.5 − 0.35) µs / (75 ns × 0.03) = 1400 rays a triangle.
        assert_eq!(choose_quality(2_000_000, 4e6), BuildQuality::Medium);
        assert_eq!(choose_quality(72_500, 4e6), BuildQuality::Medium);
        assert_eq!(choose_quality(1_000, 1.3e6), BuildQuality::Medium);
        assert_eq!(choose_quality(1_000, 1.5e6), BuildQuality::High);
        assert_eq!(choose_quality(72_500, f64::INFINITY), BuildQuality::High);
        assert_eq!(choose_quality(0, 0.0), BuildQuality::Medium);
    }
}
