//! Finer copies of a scene's triangles, for outputs that carry values per vertex (a lit
//! glTF): each triangle is cut into an n × n barycentric grid, n chosen so that no edge is
//! longer than the length asked for. The surface is unchanged: the new vertices lie on the
//! old triangles, with interpolated shading normals, texture coordinates and vertex colours.
//!
//! Vertices on an edge are shared with the triangle across it when both choose the same n
//! (always for the two halves of a quad, whose diagonal is both triangles' longest edge);
//! where neighbours choose differently the finer side's edge vertices lie on the coarser
//! side's edge, so the mesh has T-junctions but no holes.

use super::Scene;
use glam::Vec3;
use std::collections::HashMap;

/// Most cuts per triangle edge, so that a tiny length cannot ask for billions of vertices.
pub const MAX_CUTS: u32 = 1024;

impl Scene {
    /// Cuts per edge that bring a triangle's longest edge to `max_edge` or below.
    pub fn cuts_for(&self, triangle: u32, max_edge: f32) -> u32 {
        let [a, b, c] = self.triangle_vertices(triangle);
        let longest = (b - a).length().max((c - b).length()).max((a - c).length());
        ((longest / max_edge).ceil() as u32).clamp(1, MAX_CUTS)
    }

    /// Vertices the refined scene would have (before sharing), to check memory first.
    pub fn refined_vertex_estimate(&self, max_edge: f32) -> u64 {
        (0..self.triangles.len() as u32)
            .map(|t| {
                let n = u64::from(self.cuts_for(t, max_edge));
                (n + 1) * (n + 2) / 2
            })
            .sum()
    }

    /// The scene with every triangle cut so that no edge exceeds `max_edge` (m); lights,
    /// materials, cameras and frame are the same.
    pub fn refined(&self, max_edge: f32) -> Scene {
        let mut out = Scene {
            positions: self.positions.clone(),
            normals: self.normals.clone(),
            triangles: Vec::new(),
            triangle_materials: Vec::new(),
            ..self.clone()
        };
        // (lower vertex, upper vertex, cuts, step from the lower one) → vertex.
        let mut edge_vertices: HashMap<(u32, u32, u32, u32), u32> = HashMap::new();
        for (t, tri) in self.triangles.iter().enumerate() {
            let n = self.cuts_for(t as u32, max_edge);
            let corners = tri.map(|v| self.positions[v as usize]);
            // Grid vertex (i, j): weight i/n on corner 1, j/n on corner 2.
            let mut grid = Vec::with_capacity(((n + 1) * (n + 2) / 2) as usize);
            for i in 0..=n {
                for j in 0..=n - i {
                    let k = n - i - j;
                    let index = match (i, j, k) {
                        (0, 0, _) => tri[0],
                        (_, 0, 0) => tri[1],
                        (0, _, 0) => tri[2],
                        _ => {
                            // On an edge when one weight is zero: share it by the edge's ends.
                            let on_edge = match (i, j, k) {
                                (_, 0, _) => Some((tri[0], tri[1], i)),
                                (0, _, _) => Some((tri[0], tri[2], j)),
                                (_, _, 0) => Some((tri[1], tri[2], j)),
                                _ => None,
                            };
                            let mut make = || {
                                let w = Vec3::new(k as f32, i as f32, j as f32) / n as f32;
                                out.positions
                                    .push(corners[0] * w.x + corners[1] * w.y + corners[2] * w.z);
                                out.normals.push(self.shading_normal(t as u32, w));
                                if !self.texcoords.is_empty() {
                                    let [a, b, c] = tri.map(|v| self.texcoords[v as usize]);
                                    out.texcoords
                                        .push([0, 1].map(|s| a[s] * w.x + b[s] * w.y + c[s] * w.z));
                                }
                                if !self.colors.is_empty() {
                                    let [a, b, c] = tri.map(|v| self.colors[v as usize]);
                                    out.colors.push(a * w.x + b * w.y + c * w.z);
                                }
                                (out.positions.len() - 1) as u32
                            };
                            match on_edge {
                                Some((from, to, step)) => {
                                    let key = if from < to {
                                        (from, to, n, step)
                                    } else {
                                        (to, from, n, n - step)
                                    };
                                    *edge_vertices.entry(key).or_insert_with(make)
                                }
                                None => make(),
                            }
                        }
                    };
                    grid.push(index);
                }
            }
            // Row i starts at Σ_{r<i} (n − r + 1).
            let at = |i: u32, j: u32| grid[(i * (2 * n + 3 - i) / 2 + j) as usize];
            let material = self.triangle_materials[t];
            for i in 0..n {
                for j in 0..n - i {
                    out.triangles.push([at(i, j), at(i + 1, j), at(i, j + 1)]);
                    out.triangle_materials.push(material);
                    if j + 1 < n - i {
                        out.triangles
                            .push([at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)]);
                        out.triangle_materials.push(material);
                    }
                }
            }
        }
        out
    }
}
