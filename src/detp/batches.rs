//! Standard errors from photon batches: the photons of a run are dealt into B interleaved
//! batches (photon p → batch p mod B; B = [`BATCHES`] unless the run asks for more), so
//! each batch samples every emitter and is an unbiased estimate on its own, carrying 1/B
//! of the photons. A point's irradiance is the mean of its batch estimates, its standard
//! error their spread over √k; with all batches done the mean is the whole run's estimate.
//! Batches are also what a run is sharded by: each batch's sums come from its own photons
//! alone, so batches traced on different machines combine exactly as in one run.

use crate::photon::{PhotonSubset, RaySet};
use glam::DVec3;

/// Batches per run unless it asks for another count.
pub const BATCHES: usize = 16;

/// The photons of batch `b` of `batches`.
pub fn subset(b: usize, batches: usize) -> PhotonSubset {
    PhotonSubset {
        first: b as u64,
        step: batches as u64,
    }
}

/// Splits stored rays (every segment of every photon, as a ray file holds them) by photon
/// into `batches` batches (every photon's path starts with its one depth-0 segment), each
/// keeping segment order and only the segments of depth `min_depth` or more: what
/// [`crate::photon::trace_subset`] gives for [`subset`]`(b, batches)`.
pub fn split(rays: &RaySet, min_depth: u8, batches: usize) -> Vec<RaySet> {
    let mut out: Vec<RaySet> = (0..batches).map(|_| RaySet::default()).collect();
    let mut photon = usize::MAX;
    for s in rays.iter() {
        if s.depth == 0 {
            photon = photon.wrapping_add(1);
        }
        if s.depth >= min_depth {
            out[photon % batches].push(&s);
        }
    }
    out
}

/// Per-point batch sums of crossing power, per ring, accumulated batch by batch.
#[derive(Debug, Clone)]
pub struct BatchSums {
    /// Batches of the run (each carries 1/batches of its photons).
    pub batches: usize,
    /// Rings per point.
    pub levels: usize,
    /// `sums[b][p·levels + r]`: Σ power of batch b's segments crossing disc p in ring r
    /// (W, RGB).
    pub sums: Vec<Vec<DVec3>>,
}

impl BatchSums {
    /// No batch done yet of a run of `batches` batches, `levels` rings a point.
    pub fn new(batches: usize, levels: usize) -> BatchSums {
        BatchSums {
            batches,
            levels,
            sums: Vec::new(),
        }
    }

    pub fn push(&mut self, power: Vec<DVec3>) {
        self.sums.push(power);
    }

    pub fn done(&self) -> usize {
        self.sums.len()
    }
}

/// The 95th percentile, over points with irradiance, of the relative standard error (on
/// the mean of the channels).
pub fn p95_relative_error(e: &[DVec3], se: &[DVec3]) -> f64 {
    let mut rel: Vec<f64> = e
        .iter()
        .zip(se)
        .filter(|(e, _)| e.element_sum() > 0.0)
        .map(|(e, se)| se.element_sum() / e.element_sum())
        .collect();
    if rel.is_empty() {
        return 0.0;
    }
    rel.sort_by(f64::total_cmp);
    rel[((rel.len() as f64 * 0.95) as usize).min(rel.len() - 1)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::photon::Segment;
    use glam::Vec3;

    #[test]
    fn photons_are_dealt_round_robin_and_paths_stay_whole() {
        let mut rays = RaySet::default();
        for p in 0..40u8 {
            for depth in 0..(p % 3 + 1) {
                rays.push(&Segment {
                    origin: Vec3::splat(f32::from(p)),
                    direction: Vec3::X,
                    t_hit: 1.0,
                    t_end: 1.0,
                    power: Vec3::ONE,
                    depth,
                    landed: true,
                });
            }
        }
        let batches = split(&rays, 0, BATCHES);
        assert_eq!(batches.iter().map(RaySet::len).sum::<usize>(), rays.len());
        for (b, set) in batches.iter().enumerate() {
            for s in set.iter() {
                assert_eq!(s.origin.x as usize % BATCHES, b);
            }
        }
    }
}
