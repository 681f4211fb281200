//! Jensen's photon map, the classical baseline (not DETP): irradiance from the k photon
//! landings nearest to the point, E = Σ Φ / (π r_k²), r_k the distance to the k-th.
//! Landings arriving from the point's back side are gathered (they fix r_k) but add no
//! power, matching DETP's front-side rule. Uses the landing k-d tree of [`super::landing`];
//! writes no files and prints nothing.

use super::landing::LandingTree;
use crate::photon::RaySet;
use glam::{DVec3, Vec3};
use kiddo::SquaredEuclidean;
use rayon::prelude::*;
use std::num::NonZero;

/// Photon landings (where segments hit a surface) in a k-d tree.
pub struct PhotonMap {
    landings: LandingTree,
}

impl PhotonMap {
    pub fn build(rays: &RaySet) -> PhotonMap {
        PhotonMap {
            landings: LandingTree::build(rays),
        }
    }

    pub fn landings(&self) -> usize {
        self.landings.len()
    }

    /// Irradiance (W/m²) at each point with normal, from its `k` nearest landings.
    pub fn irradiance(
        &self,
        rays: &RaySet,
        points: &[Vec3],
        normals: &[Vec3],
        k: usize,
    ) -> Vec<DVec3> {
        let (Some(tree), Some(k)) = (
            &self.landings.tree,
            NonZero::new(k.min(self.landings.len())),
        ) else {
            return vec![DVec3::ZERO; points.len()];
        };
        points
            .par_iter()
            .zip(normals)
            .map(|(p, n)| {
                let nearest = tree.nearest_n::<SquaredEuclidean>(&p.to_array(), k);
                let r2 = nearest.iter().map(|nb| nb.distance).fold(0.0f32, f32::max);
                if r2 <= 0.0 {
                    return DVec3::ZERO;
                }
                let mut power = DVec3::ZERO;
                for nb in &nearest {
                    let s = self.landings.segments[nb.item as usize] as usize;
                    if rays.direction(s).dot(*n) < 0.0 {
                        power += rays.power_f64(s);
                    }
                }
                power / (std::f64::consts::PI * f64::from(r2))
            })
            .collect()
    }
}
