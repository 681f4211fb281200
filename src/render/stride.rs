//! Discs at every `stride`-th sample of a picture, the light that has bounced interpolated
//! between them: what `render --at-pixels --pixel-stride S` does to take a picture for a
//! fraction of the discs (S² fewer where the surface is smooth).
//!
//! The bounced light a disc of radius d counts is its average over d, smooth on that scale;
//! samples between anchors S pixels apart take it bilinearly from the four anchors around
//! them, and only where that cannot blur what DETP resolved: the anchors must lie on the
//! sample's surface (normals within [`NORMAL_COS`], off its tangent plane by at most
//! [`PLANE_SLOPE`] of their distance — creases, edges and steps fail this) and, once their
//! discs are known, within the radius each anchor's own data chose
//! ([`Between::within_discs`]): the sample lies inside every anchor's disc, whose value
//! is already that disc's average. A sample that fails either gets its own disc. The direct
//! light, which holds the sharp shadows, is computed at every sample.
//!
//! This module only decides which samples get discs and how the others are weighted, and
//! combines the values it is handed; it estimates nothing itself.

use crate::detp::points::Points;
use glam::{DVec3, Vec3};

/// Anchors' normals may differ from the sample's by at most acos(0.98) ≈ 11°.
pub const NORMAL_COS: f32 = 0.98;
/// Anchors may lie off the sample's tangent plane by at most this share of their
/// distance from it (≈ 5.7°): a curved surface's chord passes, a step or a crease fails.
pub const PLANE_SLOPE: f32 = 0.1;
/// An anchor may lie at most this share of its chosen disc radius from the sample: 1, the
/// sample inside the anchor's disc. Half, before, sent a fifth of a stride-3 picture to a
/// second pass for no accuracy (docs/rendering.md, "A disc every N-th pixel").
pub const DISC_SHARE: f32 = 1.0;

/// A sample between anchors: up to four of them (points of the run), with bilinear
/// weights that add up to 1 (the unused ones 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Between {
    pub point: u32,
    pub anchors: [u32; 4],
    pub weights: [f32; 4],
}

impl Between {
    fn used(&self) -> impl Iterator<Item = (usize, f32)> + '_ {
        self.anchors
            .iter()
            .zip(self.weights)
            .filter(|(_, w)| *w > 0.0)
            .map(|(&a, w)| (a as usize, w))
    }

    /// Whether every anchor lies within [`DISC_SHARE`] of its chosen disc radius from
    /// the sample (`disc_radius` per point).
    pub fn within_discs(&self, points: &Points, disc_radius: &[f32]) -> bool {
        let p = points.positions[self.point as usize];
        self.used()
            .all(|(a, _)| points.positions[a].distance(p) <= DISC_SHARE * disc_radius[a])
    }

    /// `values` at the anchors, weighted.
    pub fn mix(&self, values: &[DVec3]) -> DVec3 {
        self.used().map(|(a, w)| values[a] * f64::from(w)).sum()
    }
}

/// Which points of a picture get discs and which are taken between them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StridePlan {
    /// Points that get their own disc, increasing.
    pub discs: Vec<u32>,
    /// The others.
    pub between: Vec<Between>,
}

/// The plan for the points of the samples of a `columns` × `rows` sample grid (row by
/// row; `of_sample[i]` is sample i's point or `u32::MAX` for a miss, `sample_at(x, y)`
/// the sample at a grid position) with anchors every `stride` samples along each axis
/// and on the last row and column.
pub fn plan(
    points: &Points,
    of_sample: &[u32],
    columns: usize,
    rows: usize,
    stride: usize,
    sample_at: impl Fn(usize, usize) -> usize,
) -> StridePlan {
    let mut own = vec![false; points.len()];
    let mut between = Vec::new();
    let span = |i: usize, n: usize| {
        let low = i / stride * stride;
        let high = (low + stride).min(n - 1);
        let t = if high > low {
            (i - low) as f32 / (high - low) as f32
        } else {
            0.0
        };
        (low, high, t)
    };
    for y in 0..rows {
        for x in 0..columns {
            let point = of_sample[sample_at(x, y)];
            if point == u32::MAX {
                continue;
            }
            let (x0, x1, tx) = span(x, columns);
            let (y0, y1, ty) = span(y, rows);
            if tx == 0.0 && ty == 0.0 {
                own[point as usize] = true;
                continue;
            }
            let corners = [(x0, y0), (x1, y0), (x0, y1), (x1, y1)];
            let weights = [
                (1.0 - tx) * (1.0 - ty),
                tx * (1.0 - ty),
                (1.0 - tx) * ty,
                tx * ty,
            ];
            let mut anchors = [u32::MAX; 4];
            let mut fits = true;
            for (k, &(cx, cy)) in corners.iter().enumerate() {
                if weights[k] == 0.0 {
                    continue;
                }
                let anchor = of_sample[sample_at(cx, cy)];
                fits &= anchor != u32::MAX && on_surface_of(points, point, anchor);
                anchors[k] = anchor;
            }
            if fits {
                between.push(Between {
                    point,
                    anchors,
                    weights,
                });
            } else {
                own[point as usize] = true;
            }
        }
    }
    StridePlan {
        discs: (0..points.len() as u32)
            .filter(|&p| own[p as usize])
            .collect(),
        between,
    }
}

/// Whether `anchor` lies on the surface of `point`: nearly the same normal, nearly in
/// its tangent plane.
fn on_surface_of(points: &Points, point: u32, anchor: u32) -> bool {
    let (p, a) = (point as usize, anchor as usize);
    let n: Vec3 = points.normals[p];
    let offset = points.positions[a] - points.positions[p];
    n.dot(points.normals[a]) >= NORMAL_COS && n.dot(offset).abs() <= PLANE_SLOPE * offset.length()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grid of samples on the floor y = 0 for x < `step`, on a step up at y = `height`
    /// beyond, one point a sample.
    fn step_grid(n: usize, step: usize, height: f32) -> (Points, Vec<u32>) {
        let mut points = Points::default();
        for y in 0..n {
            for x in 0..n {
                let lift = if x >= step { height } else { 0.0 };
                let p = Vec3::new(x as f32 * 0.01, lift, y as f32 * 0.01);
                points.positions.push(p);
                points.normals.push(Vec3::Y);
                points.world.push(p.as_dvec3());
            }
        }
        let of_sample = (0..(n * n) as u32).collect();
        (points, of_sample)
    }

    #[test]
    fn a_flat_grid_is_interpolated_exactly_for_a_linear_field() {
        let n = 10;
        let (points, of_sample) = step_grid(n, n, 0.0);
        let found = plan(&points, &of_sample, n, n, 3, |x, y| y * n + x);
        // Anchors at 0, 3, 6, 9 on each axis: 16 discs, the other 84 samples between.
        assert_eq!(found.discs.len(), 16);
        assert_eq!(found.between.len(), 84);
        let field: Vec<DVec3> = points
            .positions
            .iter()
            .map(|p| DVec3::new(1.0 + 2.0 * f64::from(p.x), 3.0 - f64::from(p.z), 0.5))
            .collect();
        for b in &found.between {
            assert!((b.weights.iter().sum::<f32>() - 1.0).abs() < 1e-6);
            let got = b.mix(&field);
            assert!(
                (got - field[b.point as usize]).abs().max_element() < 1e-6,
                "{b:?}"
            );
        }
    }

    #[test]
    fn a_step_or_a_crease_gets_its_own_discs() {
        let n = 10;
        // A 5 mm step between columns 4 and 5 (samples 1 cm apart): 0.5 of the distance.
        let (points, of_sample) = step_grid(n, 5, 0.005);
        let found = plan(&points, &of_sample, n, n, 3, |x, y| y * n + x);
        for b in &found.between {
            let x = |p: u32| p as usize % n;
            assert!(
                b.used()
                    .all(|(a, _)| (x(a as u32) >= 5) == (x(b.point) >= 5)),
                "{b:?}"
            );
        }
        // Columns 4 and 5 lie between anchors 3 and 6 across the step: all their own.
        for y in 0..n {
            for x in [4usize, 5] {
                assert!(found.discs.contains(&((y * n + x) as u32)), "({x}, {y})");
            }
        }
        // A crease: the same grid with the far side's normals turned 30°.
        let (mut points, of_sample) = step_grid(n, n, 0.0);
        for (i, normal) in points.normals.iter_mut().enumerate() {
            if i % n >= 5 {
                *normal = Vec3::new(0.5, 0.866_025_4, 0.0);
            }
        }
        let found = plan(&points, &of_sample, n, n, 3, |x, y| y * n + x);
        assert!(found
            .between
            .iter()
            .all(|b| b.point as usize % n != 4 && b.point as usize % n != 5));
    }

    #[test]
    fn anchors_beyond_their_disc_fail() {
        let n = 7;
        let (points, of_sample) = step_grid(n, n, 0.0);
        let found = plan(&points, &of_sample, n, n, 3, |x, y| y * n + x);
        // Anchors up to √8 cm away on the diagonal from the middle samples.
        let wide = vec![0.03f32; points.len()];
        let narrow = vec![0.02f32; points.len()];
        assert!(found.between.iter().all(|b| b.within_discs(&points, &wide)));
        assert!(found
            .between
            .iter()
            .any(|b| !b.within_discs(&points, &narrow)));
    }

    #[test]
    fn misses_take_no_disc_and_lend_no_anchor() {
        let n = 7;
        let (points, mut of_sample) = step_grid(n, n, 0.0);
        of_sample[3 * n + 3] = u32::MAX;
        let found = plan(&points, &of_sample, n, n, 3, |x, y| y * n + x);
        assert!(!found.discs.contains(&((3 * n + 3) as u32)));
        for b in &found.between {
            assert!(b.used().all(|(a, _)| a != 3 * n + 3));
        }
        // Samples next to the missing anchor are their own.
        assert!(found.discs.contains(&((3 * n + 2) as u32)));
    }
}
