//! Emission of textured emitters: how much power a triangle with an emissive texture
//! sends, and where on it photons leave so that they follow the texels' power.
//!
//! A textured emitter is cut into an n × n grid of cells over the unit square (a, b) that
//! folds onto the triangle ((a, b) → (1 − a, 1 − b) above the diagonal: uniform in area,
//! each point with two preimages), n set by the texels the triangle covers. Each cell
//! weighs the emitted radiance at its centre, with a floor so that no part of the
//! triangle that might emit has zero density; a point is drawn by cell, then uniformly
//! within it, and the caller weights it by the true radiance there over its density —
//! unbiased whatever the grid's resolution, and close to equal-power photons when the
//! grid resolves the texture. Untextured emitters need none of this: uniform in area.
//! This module reads the scene model only.

use super::{Scene, TextureRef};
use glam::{DVec3, Vec2, Vec3};
use std::f32::consts::PI;

/// Fewest and most cells along a side of one triangle's grid.
pub const MIN_CELLS_PER_SIDE: u32 = 16;
pub const MAX_CELLS_PER_SIDE: u32 = 64;

/// Weight floor relative to the mean cell weight: parts the centre samples call dark are
/// still drawn now and then, so that texels between samples are never missed.
const FLOOR: f64 = 1e-3;

/// A textured emitter's sampling grid.
#[derive(Debug, Clone, PartialEq)]
pub struct CellGrid {
    n: u32,
    /// Cumulative cell probability, row-major over (a, b) cells, ending at 1.
    cdf: Vec<f64>,
}

/// The barycentric point (weights of the second and third vertex) of (a, b) in the unit
/// square, folded onto the triangle.
fn fold(a: f32, b: f32) -> (f32, f32) {
    if a + b > 1.0 {
        (1.0 - a, 1.0 - b)
    } else {
        (a, b)
    }
}

fn cells_per_side(scene: &Scene, triangle: u32, texture: &TextureRef) -> u32 {
    let image = &scene.textures[texture.texture as usize];
    let at = scene.locate(triangle);
    if at.mesh.texcoords.is_empty() {
        return MIN_CELLS_PER_SIDE;
    }
    let [a, b, c] = at.mesh.triangles[at.primitive]
        .map(|i| at.mesh.texcoords[i as usize][usize::from(texture.texcoord.min(1))]);
    let map = |p: Vec2| texture.transform.map_or(p, |t| t.apply(p));
    let (a, b, c) = (map(a), map(b), map(c));
    let uv_area = 0.5 * (b - a).perp_dot(c - a).abs();
    let texels = f64::from(uv_area) * f64::from(image.width) * f64::from(image.height);
    // Two cells a texel along each side, and at least 16: the power estimate must not rest
    // on one sample (its weights stay unbiased either way; the reported power would not).
    (2 * texels.sqrt().ceil() as u32).clamp(MIN_CELLS_PER_SIDE, MAX_CELLS_PER_SIDE)
}

impl CellGrid {
    /// The grid of a triangle with an emissive texture and its mean centre radiance
    /// (W/(m²·sr), RGB); `None` for an emitter without one.
    pub fn of(scene: &Scene, triangle: u32) -> Option<(CellGrid, Vec3)> {
        let texture = scene.material_of(triangle).emissive_texture?;
        let n = cells_per_side(scene, triangle, &texture);
        let mut weights = Vec::with_capacity((n * n) as usize);
        let mut mean = DVec3::ZERO;
        for i in 0..n {
            for j in 0..n {
                // Off-centre by irrational fractions: texel edges fall on simple
                // fractions of the UVs, and a sample on an edge would read the wrong side
                // of it for every cell along it.
                let a = (i as f32 + 0.381_966) / n as f32;
                let b = (j as f32 + 0.754_878) / n as f32;
                let (u, v) = fold(a, b);
                let radiance = scene.emission_at(triangle, u, v).as_dvec3();
                mean += radiance;
                weights.push(radiance.element_sum());
            }
        }
        let mean = (mean / f64::from(n * n)).as_vec3();
        let average = weights.iter().sum::<f64>() / weights.len() as f64;
        let floor = FLOOR * average.max(f64::MIN_POSITIVE);
        let mut running = 0.0;
        let mut cdf: Vec<f64> = weights
            .iter()
            .map(|w| {
                running += w.max(floor);
                running
            })
            .collect();
        for c in &mut cdf {
            *c /= running;
        }
        Some((CellGrid { n, cdf }, mean))
    }

    fn probability(&self, cell: usize) -> f64 {
        self.cdf[cell] - if cell == 0 { 0.0 } else { self.cdf[cell - 1] }
    }

    fn cell_of(&self, a: f32, b: f32) -> usize {
        let n = self.n as usize;
        let i = ((a * self.n as f32) as usize).min(n - 1);
        let j = ((b * self.n as f32) as usize).min(n - 1);
        i * n + j
    }

    /// A point from two uniform numbers: barycentric (u, v) and its area density relative
    /// to uniform (1 = as likely as under uniform sampling).
    pub fn sample(&self, r1: f32, r2: f32) -> (f32, f32, f32) {
        let r = f64::from(r1);
        let cell = self
            .cdf
            .partition_point(|&c| c <= r)
            .min(self.cdf.len() - 1);
        let below = if cell == 0 { 0.0 } else { self.cdf[cell - 1] };
        let within = ((r - below) / self.probability(cell)).clamp(0.0, 1.0 - f64::EPSILON) as f32;
        let n = self.n as usize;
        let (i, j) = (cell / n, cell % n);
        let a = (i as f32 + within) / self.n as f32;
        let b = (j as f32 + r2) / self.n as f32;
        let (u, v) = fold(a, b);
        // Both preimages of the point carry density; uniform over the square is n²·p
        // per cell, and the fold doubles the square's density onto the triangle.
        let mirror = self.cell_of(1.0 - u, 1.0 - v);
        let direct = self.cell_of(u, v);
        let density = 0.5
            * (self.probability(direct) + self.probability(mirror))
            * f64::from(self.n * self.n);
        (u, v, density as f32)
    }
}

impl Scene {
    /// Radiant power (W, RGB) of one triangle: π·Le·area per emitting face, Le the mean
    /// over its cell centres where an emissive texture modulates it.
    pub fn triangle_emitted_power(&self, triangle: u32) -> Vec3 {
        self.triangle_emission(triangle).0
    }

    /// A triangle's radiant power and, for a textured emitter, the grid photons leave it
    /// by (built once for both).
    pub fn triangle_emission(&self, triangle: u32) -> (Vec3, Option<CellGrid>) {
        let material = self.material_of(triangle);
        if !material.is_emissive() {
            return (Vec3::ZERO, None);
        }
        let (radiance, grid) = match CellGrid::of(self, triangle) {
            Some((grid, mean)) => (mean, Some(grid)),
            None => (material.emission, None),
        };
        let faces = if material.double_sided { 2.0 } else { 1.0 };
        let power = faces * PI * self.triangle_area_normal(triangle).0 * radiance;
        (power, grid)
    }
}
