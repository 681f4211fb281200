//! The Embree triangle BVH of a scene model: its world-space triangles, and the alpha
//! filter through which rays pass where a material is cut out (MASK) or partly covers
//! (BLEND).
//!
//! The filter holds its own copy of what coverage needs for the cut-out triangles only
//! (their texture coordinates, vertex-colour alpha, materials and textures), so opaque
//! scenes carry nothing extra and the BVH does not borrow the scene. A BLEND surface lets
//! a ray pass with probability 1 − α, decided by a hash of the ray's tag (its own random
//! bits, see [`TriangleScene::intersect_tagged`]) and the point hit: the same ray gets the
//! same answer whatever thread asks. This module joins `scene` and `embree`; it computes
//! no light.

use crate::embree::{Device, EmbreeError, HitFilter, InstancedMesh, TriangleMesh, TriangleScene};
use crate::scene::{AlphaMode, MeshView, Scene, Texture, TextureRef};
use glam::Vec2;

/// Builds the BVH of `scene` — its world mesh, and each instanced mesh once with its
/// instances — with the alpha filter on meshes where some material lets light through.
pub fn build(device: &Device, scene: &Scene) -> Result<TriangleScene, EmbreeError> {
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
    )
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
