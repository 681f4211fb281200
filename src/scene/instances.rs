//! Meshes stored once and placed by many instances (a glTF mesh that several nodes use),
//! and the one triangle id space over the scene: the world mesh's triangles first
//! (`Scene::triangles`), then each instanced mesh's instances in turn, each instance's
//! triangles in its mesh's order — the order the Embree BVH numbers them in.
//!
//! Per-triangle queries of [`Scene`] (vertices, normals, materials, texture coordinates)
//! go through [`Scene::locate`], so they answer in world space for any id. Outputs that
//! carry values per vertex need each instance's own vertices: [`Scene::baked`] copies the
//! instances into the world mesh for them.

use super::Scene;
use glam::{Affine3A, Mat3A, Vec2, Vec3, Vec4};

/// A mesh in its own frame, placed by `transforms` (mesh frame → scene frame).
#[derive(Debug, Clone, PartialEq)]
pub struct InstancedMesh {
    pub name: String,
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    /// As `Scene::texcoords` and `Scene::colors`: empty when the mesh has none.
    pub texcoords: Vec<[Vec2; 2]>,
    pub colors: Vec<Vec4>,
    pub triangles: Vec<[u32; 3]>,
    pub triangle_materials: Vec<u32>,
    pub transforms: Vec<Affine3A>,
}

/// The arrays of one mesh, the world mesh's or an instanced one's.
#[derive(Debug, Clone, Copy)]
pub struct MeshView<'a> {
    pub positions: &'a [Vec3],
    pub normals: &'a [Vec3],
    pub texcoords: &'a [[Vec2; 2]],
    pub colors: &'a [Vec4],
    pub triangles: &'a [[u32; 3]],
    pub triangle_materials: &'a [u32],
}

/// Where a triangle id lies: its mesh, its index there, and the instance's transform.
#[derive(Debug, Clone, Copy)]
pub struct Located<'a> {
    pub mesh: MeshView<'a>,
    pub primitive: usize,
    pub transform: Option<&'a Affine3A>,
}

impl InstancedMesh {
    pub fn view(&self) -> MeshView<'_> {
        MeshView {
            positions: &self.positions,
            normals: &self.normals,
            texcoords: &self.texcoords,
            colors: &self.colors,
            triangles: &self.triangles,
            triangle_materials: &self.triangle_materials,
        }
    }

    /// Triangles over all instances.
    pub fn instanced_triangles(&self) -> u64 {
        self.triangles.len() as u64 * self.transforms.len() as u64
    }
}

impl Located<'_> {
    /// The triangle's corners in the scene frame.
    pub fn vertices(&self) -> [Vec3; 3] {
        let corners = self.mesh.triangles[self.primitive].map(|i| self.mesh.positions[i as usize]);
        match self.transform {
            None => corners,
            Some(t) => corners.map(|p| t.transform_point3(p)),
        }
    }

    /// The triangle's vertex normals in the scene frame (not normalised for instances).
    pub fn normals(&self) -> [Vec3; 3] {
        let normals = self.mesh.triangles[self.primitive].map(|i| self.mesh.normals[i as usize]);
        match self.transform {
            None => normals,
            Some(t) => {
                let m: Mat3A = t.matrix3.inverse().transpose();
                normals.map(|n| m * n)
            }
        }
    }

    pub fn material(&self) -> u32 {
        self.mesh.triangle_materials[self.primitive]
    }
}

impl Scene {
    /// The world mesh: triangles placed once, in the scene frame.
    pub fn world_mesh(&self) -> MeshView<'_> {
        MeshView {
            positions: &self.positions,
            normals: &self.normals,
            texcoords: &self.texcoords,
            colors: &self.colors,
            triangles: &self.triangles,
            triangle_materials: &self.triangle_materials,
        }
    }

    /// Triangles of the scene, each instance's counted.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
            + self
                .instanced
                .iter()
                .map(|m| m.instanced_triangles() as usize)
                .sum::<usize>()
    }

    /// Where triangle `triangle` (an id of the scene's id space) lies.
    #[inline]
    pub fn locate(&self, triangle: u32) -> Located<'_> {
        let t = triangle as usize;
        if t < self.triangles.len() || self.instanced.is_empty() {
            return Located {
                mesh: self.world_mesh(),
                primitive: t,
                transform: None,
            };
        }
        let mut base = self.triangles.len();
        for mesh in &self.instanced {
            let span = mesh.instanced_triangles() as usize;
            if t < base + span {
                let local = t - base;
                let per = mesh.triangles.len();
                return Located {
                    mesh: mesh.view(),
                    primitive: local % per,
                    transform: Some(&mesh.transforms[local / per]),
                };
            }
            base += span;
        }
        panic!(
            "triangle id {triangle} beyond the scene's {}",
            self.triangle_count()
        );
    }

    /// Ids of the triangles whose material emits, skipping meshes that emit nowhere.
    pub fn emissive_triangles(&self) -> Vec<u32> {
        let emissive: Vec<bool> = self.materials.iter().map(|m| m.is_emissive()).collect();
        let mut out: Vec<u32> = (0..self.triangles.len() as u32)
            .filter(|&t| emissive[self.triangle_materials[t as usize] as usize])
            .collect();
        let mut base = self.triangles.len() as u32;
        for mesh in &self.instanced {
            let local: Vec<u32> = (0..mesh.triangles.len() as u32)
                .filter(|&t| emissive[mesh.triangle_materials[t as usize] as usize])
                .collect();
            for i in 0..mesh.transforms.len() as u32 {
                let first = base + i * mesh.triangles.len() as u32;
                out.extend(local.iter().map(|t| first + t));
            }
            base += mesh.instanced_triangles() as u32;
        }
        out
    }

    /// The scene with every instance copied into the world mesh, for outputs that carry
    /// values per vertex; triangle ids are unchanged.
    pub fn baked(&self) -> Scene {
        let mut out = Scene {
            instanced: Vec::new(),
            ..self.clone()
        };
        let any_texcoords =
            !self.texcoords.is_empty() || self.instanced.iter().any(|m| !m.texcoords.is_empty());
        let any_colors =
            !self.colors.is_empty() || self.instanced.iter().any(|m| !m.colors.is_empty());
        if any_texcoords && out.texcoords.is_empty() {
            out.texcoords = vec![[Vec2::ZERO; 2]; out.positions.len()];
        }
        if any_colors && out.colors.is_empty() {
            out.colors = vec![Vec4::ONE; out.positions.len()];
        }
        for mesh in &self.instanced {
            for transform in &mesh.transforms {
                let base = out.positions.len() as u32;
                let normal_matrix = transform.matrix3.inverse().transpose();
                out.positions.extend(
                    mesh.positions
                        .iter()
                        .map(|&p| transform.transform_point3(p)),
                );
                out.normals.extend(
                    mesh.normals
                        .iter()
                        .map(|&n| (normal_matrix * n).normalize_or(n)),
                );
                if any_texcoords {
                    out.texcoords.extend(
                        (0..mesh.positions.len())
                            .map(|i| mesh.texcoords.get(i).copied().unwrap_or([Vec2::ZERO; 2])),
                    );
                }
                if any_colors {
                    out.colors.extend(
                        (0..mesh.positions.len())
                            .map(|i| mesh.colors.get(i).copied().unwrap_or(Vec4::ONE)),
                    );
                }
                out.triangles
                    .extend(mesh.triangles.iter().map(|t| t.map(|i| base + i)));
                out.triangle_materials
                    .extend_from_slice(&mesh.triangle_materials);
            }
        }
        out
    }
}
