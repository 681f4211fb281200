//! Photon landings in a k-d tree, and the fixed-radius landing estimator — a peer DETP is
//! compared with, not a DETP method: E(p) = Σ Φ / (πd²) over the landings (where segments
//! hit a surface) within distance d of p that arrive from p's front (dot(dir, n) < 0).
//!
//! Unlike the photon map's k nearest landings, a fixed radius makes the estimate a sum
//! over photons, so it adds up over the pipeline's photon batches and gets a standard
//! error from their spread. Each point sums its landings in increasing segment order,
//! whatever the thread count. The tree is `kiddo`'s immutable k-d tree, shared with the
//! photon map. Uses only `photon`'s segments; writes no files and prints nothing.

use crate::photon::RaySet;
use glam::{DVec3, Vec3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;

/// Where the landed segments of a ray set hit a surface, in a k-d tree.
pub struct LandingTree {
    /// None when nothing landed (kiddo wants at least one point).
    pub(crate) tree: Option<ImmutableKdTree<f32, 3>>,
    /// Segment index of each landing, in the order given to the tree.
    pub(crate) segments: Vec<u32>,
}

impl LandingTree {
    pub fn build(rays: &RaySet) -> LandingTree {
        let mut points = Vec::new();
        let mut segments = Vec::new();
        for (i, s) in rays.iter().enumerate() {
            if s.landed {
                points.push((s.origin + s.t_hit * s.direction).to_array());
                segments.push(i as u32);
            }
        }
        LandingTree {
            tree: (!points.is_empty()).then(|| ImmutableKdTree::new_from_slice(&points)),
            segments,
        }
    }

    pub fn len(&self) -> usize {
        self.segments.len()
    }

    pub fn is_empty(&self) -> bool {
        self.segments.is_empty()
    }

    /// The summed power (W, RGB) of the front-side landings of `rays` (the set the tree was
    /// built from) within `radius` (m) of each point with unit normal, and how many
    /// landings were summed over all points.
    pub fn power_within(
        &self,
        rays: &RaySet,
        points: &[Vec3],
        normals: &[Vec3],
        radius: f32,
    ) -> (Vec<DVec3>, u64) {
        let Some(tree) = &self.tree else {
            return (vec![DVec3::ZERO; points.len()], 0);
        };
        let r2 = radius * radius;
        let per_point: Vec<(DVec3, u64)> = points
            .par_iter()
            .zip(normals)
            .map(|(p, n)| {
                let mut near: Vec<u32> = tree
                    .within_unsorted::<SquaredEuclidean>(&p.to_array(), r2)
                    .iter()
                    .map(|nb| self.segments[nb.item as usize])
                    .filter(|&s| rays.direction(s as usize).dot(*n) < 0.0)
                    .collect();
                // The tree's visiting order is its own; segment order makes the f64 sum
                // independent of it.
                near.sort_unstable();
                let power = near
                    .iter()
                    .map(|&s| rays.power_f64(s as usize))
                    .sum::<DVec3>();
                (power, near.len() as u64)
            })
            .collect();
        let counted = per_point.iter().map(|(_, c)| c).sum();
        (per_point.into_iter().map(|(p, _)| p).collect(), counted)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::photon::Segment;

    #[test]
    fn landings_from_behind_and_beyond_the_radius_add_nothing() {
        let mut rays = RaySet::default();
        let land = |rays: &mut RaySet, at: Vec3, dir: Vec3, landed: bool| {
            rays.push(&Segment {
                origin: at - dir,
                direction: dir,
                t_hit: 1.0,
                t_end: 1.0,
                power: Vec3::ONE,
                depth: 1,
                landed,
            });
        };
        land(&mut rays, Vec3::new(0.01, 0.0, 0.0), Vec3::NEG_Y, true);
        land(&mut rays, Vec3::new(0.0, 0.0, 0.02), Vec3::Y, true);
        land(&mut rays, Vec3::new(0.2, 0.0, 0.0), Vec3::NEG_Y, true);
        land(&mut rays, Vec3::new(0.0, 0.0, 0.01), Vec3::NEG_Y, false);
        let tree = LandingTree::build(&rays);
        assert_eq!(tree.len(), 3);
        let (power, counted) = tree.power_within(&rays, &[Vec3::ZERO], &[Vec3::Y], 0.05);
        assert_eq!((power[0], counted), (DVec3::ONE, 1));
        let empty = LandingTree::build(&RaySet::default());
        assert!(empty.is_empty());
        let (power, counted) = empty.power_within(&rays, &[Vec3::ZERO], &[Vec3::Y], 0.05);
        assert_eq!((power[0], counted), (DVec3::ZERO, 0));
    }
}
