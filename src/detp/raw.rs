//! `raw`: every segment against every disc, O(nR·nP) — the exactness oracle.

use super::clip::{DiscSupport, MAX_LEVELS};
use super::scan::{scan, SegmentSlices};
use super::Crossings;
use crate::geom::disc::Disc;
use crate::photon::RaySet;
use glam::DVec3;
use rayon::prelude::*;

pub fn estimate(
    rays: &RaySet,
    discs: &[Disc],
    support: &DiscSupport,
    record_pairs: bool,
) -> Crossings {
    let slices = SegmentSlices::of(rays);
    let levels = support.levels();
    let per_disc: Vec<([DVec3; MAX_LEVELS], u64, Vec<u32>)> = discs
        .par_iter()
        .enumerate()
        .map(|(d, disc)| {
            let mut power = [DVec3::ZERO; MAX_LEVELS];
            let mut count = 0u64;
            let mut list = Vec::new();
            scan(&slices, disc, |i| {
                let Some(ring) = support.ring(d, disc, rays.origin(i), rays.direction(i)) else {
                    return;
                };
                power[ring] += rays.power_f64(i);
                count += 1;
                if record_pairs {
                    list.push(i as u32);
                }
            });
            (power, count, list)
        })
        .collect();
    let mut out = Crossings {
        power: Vec::with_capacity(discs.len() * levels),
        levels,
        tests: rays.len() as u64 * discs.len() as u64,
        crossings: 0,
        pairs: record_pairs.then(Vec::new),
    };
    for (d, (power, count, list)) in per_disc.into_iter().enumerate() {
        out.power.extend_from_slice(&power[..levels]);
        out.crossings += count;
        if let Some(pairs) = &mut out.pairs {
            pairs.extend(list.into_iter().map(|s| (s, d as u32)));
        }
    }
    out
}
