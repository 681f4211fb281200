//! The sphere cache with point sorting (paper §2.2, §4.1).
//!
//! Points are visited along the Z-order curve. Around the current point a chain of nested
//! spheres — radii r₀Q, r₀Q², …, down to the last one not smaller than the disc radius,
//! r₀ the radius of the sphere circumscribing the scene — holds the segments crossing
//! each, every level filtered from the one above it (level 0, the scene sphere, holds all
//! segments). A disc is tested only against the segments of the innermost sphere. When
//! the next disc leaves it, the chain falls back to the deepest level whose spheres all
//! contain the disc and rebuilds the levels below it around the new point.
//!
//! Exactness: a disc inside every sphere of its chain has each of its crossing segments in
//! every level's list (a segment through a point of the disc passes within the sphere), so
//! the innermost list holds all of them; the level filter is padded by 2⁻¹⁶ of the radius,
//! which can only add candidates; the kernel decides. Lists keep segment order, so each
//! disc sums its crossings in increasing segment order, as every method does.
//!
//! Parallel over fixed runs of the sorted points (their size depends only on the point
//! count, never on the thread count); each run builds its own chain.

use super::clip::{DiscSupport, MAX_LEVELS};
use super::scan::{scan_crossings, HeldSegments, SegmentSlices, Source};
use super::{morton, Crossings};
use crate::geom::disc::Disc;
use crate::photon::RaySet;
use glam::{DVec3, Vec3};
use rayon::prelude::*;

/// Levels of the chain at most; deeper chains (Q near 1) are capped and the cap reported.
pub const MAX_SPHERES: usize = 64;
const PAD: f32 = 1.0 / 65536.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SphereCacheSettings {
    /// Ratio of consecutive sphere radii, 0 < Q < 1 (paper: 0.6–0.7 is best).
    pub q: f32,
    /// Radius of the outermost sphere (the scene's circumscribed sphere), which holds
    /// every segment.
    pub scene_radius: f32,
}

/// How the chain was used.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SphereCacheStats {
    /// Levels below the scene sphere.
    pub spheres: usize,
    /// Whether `MAX_SPHERES` cut the chain short (the innermost sphere is then larger
    /// than it would be, which costs time, never exactness).
    pub capped: bool,
    /// Level rebuilds (each filters one parent list).
    pub rebuilds: u64,
    /// Segment–sphere tests made by rebuilds.
    pub sphere_tests: u64,
    /// Largest number of segments held by one run's chain at once.
    pub peak_chain_segments: u64,
}

/// Radii of levels 1..=k: r₀Qⁱ while not smaller than `d`, at most `MAX_SPHERES` of them.
pub fn level_radii(scene_radius: f32, q: f32, d: f32) -> (Vec<f32>, bool) {
    let mut radii = Vec::new();
    let mut r = scene_radius * q;
    while r >= d && radii.len() < MAX_SPHERES {
        radii.push(r);
        r *= q;
    }
    let capped = r >= d && radii.len() == MAX_SPHERES;
    (radii, capped)
}

/// One level: a sphere and the segments crossing it.
#[derive(Default)]
struct Level {
    centre: Vec3,
    radius: f32,
    held: HeldSegments,
}

impl Level {
    /// Whether the disc lies inside this sphere.
    fn contains(&self, disc: &Disc) -> bool {
        (disc.centre - self.centre).length() + disc.radius <= self.radius
    }

    /// Fills this level with the segments of `source` that pass within the padded radius
    /// of its sphere.
    fn filter_from(&mut self, source: Source) -> u64 {
        let (c, r) = (self.centre, self.radius * (1.0 + PAD));
        let r2 = r * r;
        // Distance from the centre to the segment, branch-free so that it vectorises.
        self.held.keep_from(source, |ox, oy, oz, dx, dy, dz, te| {
            let (wx, wy, wz) = (ox - c.x, oy - c.y, oz - c.z);
            let along = (-(wx * dx + wy * dy + wz * dz)).max(0.0).min(te);
            let (vx, vy, vz) = (wx + along * dx, wy + along * dy, wz + along * dz);
            vx * vx + vy * vy + vz * vz <= r2
        })
    }
}

/// Points per parallel run: fixed by the point count alone.
fn run_length(points: usize) -> usize {
    points.div_ceil(64).max(256)
}

pub fn estimate(
    rays: &RaySet,
    discs: &[Disc],
    settings: &SphereCacheSettings,
    support: &DiscSupport,
    record_pairs: bool,
) -> (Crossings, SphereCacheStats) {
    let radius = discs.first().map_or(0.0, |d| d.radius);
    let (radii, capped) = level_radii(settings.scene_radius, settings.q, radius);
    let centres: Vec<Vec3> = discs.iter().map(|d| d.centre).collect();
    let order = morton::order(&centres);
    let all = SegmentSlices::of(rays);

    struct RunResult {
        /// (disc, power, crossings, crossing segments)
        per_disc: Vec<(u32, [DVec3; MAX_LEVELS], u64, Vec<u32>)>,
        tests: u64,
        stats: SphereCacheStats,
    }
    let runs: Vec<RunResult> = order
        .par_chunks(run_length(discs.len()))
        .map(|run| {
            let mut chain: Vec<Level> = (0..radii.len()).map(|_| Level::default()).collect();
            let mut built = 0usize;
            let mut result = RunResult {
                per_disc: Vec::with_capacity(run.len()),
                tests: 0,
                stats: SphereCacheStats::default(),
            };
            for &d in run {
                let disc = &discs[d as usize];
                // Deepest level whose spheres, from the top, all contain the disc.
                let mut valid = 0;
                while valid < built && chain[valid].contains(disc) {
                    valid += 1;
                }
                if valid < radii.len() {
                    for (level, &radius) in radii.iter().enumerate().skip(valid) {
                        let (head, tail) = chain.split_at_mut(level);
                        let target = &mut tail[0];
                        target.centre = disc.centre;
                        target.radius = radius;
                        result.stats.sphere_tests += target.filter_from(match head.last() {
                            Some(parent) => Source::Held(&parent.held),
                            None => Source::Batch(rays),
                        });
                        result.stats.rebuilds += 1;
                    }
                    built = radii.len();
                    let held: u64 = chain.iter().map(|l| l.held.len() as u64).sum();
                    result.stats.peak_chain_segments = result.stats.peak_chain_segments.max(held);
                }
                let (slices, held) = match chain.last() {
                    Some(inner) => (inner.held.slices(), Some(&inner.held)),
                    None => (all, None),
                };
                result.tests += slices.len() as u64;
                let mut power = [DVec3::ZERO; MAX_LEVELS];
                let mut count = 0u64;
                let mut list = Vec::new();
                let rings = support.rings_of(d as usize, disc);
                scan_crossings(&slices, disc, |i, p, r2| {
                    let Some(ring) = rings.ring(p, r2) else {
                        return;
                    };
                    let (s, segment_power) = match held {
                        Some(held) => (held.index[i] as usize, held.power[i].as_dvec3()),
                        None => (i, rays.power_f64(i)),
                    };
                    power[ring] += segment_power;
                    count += 1;
                    if record_pairs {
                        list.push(s as u32);
                    }
                });
                result.per_disc.push((d, power, count, list));
            }
            result
        })
        .collect();

    let levels = support.levels();
    let mut out = Crossings::empty(discs.len(), levels, record_pairs);
    let mut stats = SphereCacheStats {
        spheres: radii.len(),
        capped,
        ..SphereCacheStats::default()
    };
    for run in runs {
        out.tests += run.tests;
        stats.rebuilds += run.stats.rebuilds;
        stats.sphere_tests += run.stats.sphere_tests;
        stats.peak_chain_segments = stats.peak_chain_segments.max(run.stats.peak_chain_segments);
        for (d, power, count, list) in run.per_disc {
            let first = d as usize * levels;
            out.power[first..first + levels].copy_from_slice(&power[..levels]);
            out.crossings += count;
            if let Some(pairs) = &mut out.pairs {
                pairs.extend(list.into_iter().map(|s| (s, d)));
            }
        }
    }
    (out, stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radii_stop_just_above_the_disc_and_are_capped() {
        let (r, capped) = level_radii(1.0, 0.5, 0.1);
        assert_eq!(r, vec![0.5, 0.25, 0.125]);
        assert!(!capped);
        let (r, capped) = level_radii(1.0, 0.99, 1e-3);
        assert_eq!(r.len(), MAX_SPHERES);
        assert!(capped);
        // A disc larger than the scene: no level below the scene sphere.
        assert!(level_radii(1.0, 0.65, 2.0).0.is_empty());
    }
}
