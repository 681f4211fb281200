//! Disc indexing (paper §2.3): the discs go into a BVH and every segment is traced through
//! it, adding its power to every disc it crosses. Two BVHs answer the same queries: Embree's,
//! with the discs as user geometry in a second scene (`disc-embree`), and detp's own
//! four-wide one ([`super::disc_bvh`], `disc-bvh`), which spares Embree's per-candidate
//! callback.
//!
//! The index holds the discs, their supports and their sums in Z-order ([`DiscIndex`]): a
//! segment's candidates are discs near one another, so in Z-order their data share cache
//! lines instead of each costing a miss, as the caller's order (sampled points are in
//! random order) would. Every sum is the same sum in the same order whatever the discs'
//! order, and is handed back in the caller's order.
//!
//! With stored rays, segments are taken in fixed blocks; with streaming, straight from
//! photon tracing in the tracer's fixed photon chunks, so no ray is stored and memory is
//! O(nP). Either way each work item produces its crossings in segment order and items are
//! applied in order, so every disc sums its crossings in increasing segment order — the
//! result is the same at any thread count, and the same as the point-major methods'.

use super::clip::DiscSupport;
use super::disc_bvh::DiscBvh;
use super::{add_in_segment_order, apply_in_segment_order, morton, slot, Crossings, SEGMENT_BLOCK};
use crate::embree::{Crossing, Device, DiscScene, EmbreeError};
use crate::geom::disc::Disc;
use crate::photon::{PhotonSubset, RaySet, TraceSettings, TraceStats, Tracer, TRACE_CHUNK};
use glam::{DVec3, Vec3};
use rayon::prelude::*;

/// The discs' BVH, with the discs and their supports in Z-order.
pub struct DiscIndex {
    /// The discs in Z-order.
    bvh: Bvh,
    /// The supports in the same order.
    support: DiscSupport,
    /// `order[i]`: the caller's index of Z-order disc i.
    order: Vec<u32>,
    /// Per Z-order disc, its sectors nothing cuts ([`DiscSupport::uncut_sectors`]): most
    /// crossings beyond the smallest free radius fall in one, and a disc's mask shares a
    /// cache line with its neighbours' where its sector row would be a line of its own.
    uncut: Vec<u64>,
}

/// Which BVH holds the discs.
enum Bvh {
    Embree(DiscScene),
    Native(DiscBvh),
}

impl DiscIndex {
    /// Embree's BVH over `discs` with their supports `support` (in the same order).
    pub fn new(
        device: &Device,
        discs: &[Disc],
        support: &DiscSupport,
    ) -> Result<DiscIndex, EmbreeError> {
        DiscIndex::build(discs, support, |sorted, inner| {
            Ok(Bvh::Embree(DiscScene::new(device, sorted, inner)?))
        })
    }

    /// detp's own BVH over `discs` with their supports `support` (in the same order).
    pub fn native(discs: &[Disc], support: &DiscSupport) -> Result<DiscIndex, EmbreeError> {
        if discs.len() >= 1 << 31 {
            return Err(EmbreeError::Input("2^31 discs or more".into()));
        }
        if discs
            .iter()
            .any(|d| !(d.centre.is_finite() && d.normal.is_finite() && d.radius.is_finite()))
        {
            return Err(EmbreeError::Input(
                "a disc has a non-finite centre, normal or radius".into(),
            ));
        }
        DiscIndex::build(discs, support, |sorted, inner| {
            Ok(Bvh::Native(DiscBvh::new(sorted, inner)))
        })
    }

    fn build(
        discs: &[Disc],
        support: &DiscSupport,
        bvh: impl FnOnce(&[Disc], &[f32]) -> Result<Bvh, EmbreeError>,
    ) -> Result<DiscIndex, EmbreeError> {
        let centres: Vec<Vec3> = discs.iter().map(|d| d.centre).collect();
        let order = morton::order(&centres);
        let sorted: Vec<Disc> = order.iter().map(|&d| discs[d as usize]).collect();
        let support = support.permuted(&order);
        // Each disc carries its smallest free radius, which decides most crossings
        // without another load.
        let inner: Vec<f32> = (0..sorted.len())
            .map(|d| support.inner_squared(d))
            .collect();
        let uncut = sorted
            .iter()
            .enumerate()
            .map(|(d, disc)| support.uncut_sectors(d, disc.radius))
            .collect();
        Ok(DiscIndex {
            bvh: bvh(&sorted, &inner)?,
            support,
            order,
            uncut,
        })
    }

    /// Discs indexed.
    pub fn disc_count(&self) -> usize {
        self.order.len()
    }

    /// Bytes of detp's own BVH (nodes and disc records); None for Embree's, which does
    /// not say.
    pub fn native_bytes(&self) -> Option<usize> {
        match &self.bvh {
            Bvh::Embree(_) => None,
            Bvh::Native(bvh) => Some(bvh.memory_bytes()),
        }
    }

    /// Every crossing of the segment with an indexed disc (Z-order indices), and the
    /// ray–disc tests it took.
    #[inline]
    fn crossings<F: FnMut(Crossing)>(
        &self,
        origin: Vec3,
        direction: Vec3,
        t_end: f32,
        visit: &mut F,
    ) -> u32 {
        match &self.bvh {
            Bvh::Embree(scene) => scene.crossings(origin, direction, t_end, visit),
            Bvh::Native(bvh) => bvh.crossings(origin, direction, t_end, visit),
        }
    }

    /// Ring sums kept in Z-order, handed back in the caller's order; pairs name the
    /// caller's discs.
    fn in_callers_order(&self, mut sorted: Crossings) -> Crossings {
        let levels = sorted.levels;
        let mut power = vec![DVec3::ZERO; sorted.power.len()];
        for (i, &d) in self.order.iter().enumerate() {
            let d = d as usize;
            power[d * levels..(d + 1) * levels]
                .copy_from_slice(&sorted.power[i * levels..(i + 1) * levels]);
        }
        sorted.power = power;
        if let Some(pairs) = &mut sorted.pairs {
            for pair in pairs {
                pair.1 = self.order[pair.1 as usize];
            }
        }
        sorted
    }
}

/// The ring a crossing falls in, or None outside its disc's support: [`DiscSupport::ring`]
/// from what the callback already computed and loaded.
#[inline]
fn admitted(index: &DiscIndex, c: &Crossing) -> Option<usize> {
    let d = c.index as usize;
    index.support.ring_at(
        d,
        c.disc,
        c.point,
        c.distance_squared,
        c.tag,
        index.uncut[d],
    )
}

/// Work items handled in parallel before their lists are applied: a few per thread, which
/// bounds the memory held in crossing lists to O(threads × item × crossings per segment).
/// Results do not depend on it.
fn window() -> usize {
    4 * rayon::current_num_threads()
}

/// The crossings of stored `rays` with the indexed discs' supports.
pub fn estimate(rays: &RaySet, index: &DiscIndex, record_pairs: bool) -> Crossings {
    let support = &index.support;
    let levels = support.levels();
    let mut out = Crossings::empty(index.disc_count(), levels, record_pairs);
    let blocks = rays.len().div_ceil(SEGMENT_BLOCK);
    for window in (0..blocks).collect::<Vec<_>>().chunks(window()) {
        let lists: Vec<(Vec<(u32, u32)>, u64)> = window
            .par_iter()
            .map(|&b| {
                let range = b * SEGMENT_BLOCK..((b + 1) * SEGMENT_BLOCK).min(rays.len());
                let mut list = Vec::new();
                let mut tests = 0u64;
                for s in range {
                    let origin = Vec3::new(rays.origin_x[s], rays.origin_y[s], rays.origin_z[s]);
                    let direction = Vec3::new(rays.dir_x[s], rays.dir_y[s], rays.dir_z[s]);
                    tests +=
                        u64::from(index.crossings(origin, direction, rays.t_end[s], &mut |c| {
                            if let Some(ring) = admitted(index, &c) {
                                list.push((slot(c.index, ring, levels), s as u32))
                            }
                        }));
                }
                (list, tests)
            })
            .collect();
        let mut applied = Vec::with_capacity(lists.len());
        for (list, tests) in lists {
            out.tests += tests;
            applied.push(list);
        }
        apply_in_segment_order(applied, rays, &mut out);
    }
    index.in_callers_order(out)
}

/// One photon chunk's crossings (slot, segment power) in segment order, its ray–disc
/// tests and its tracing counts.
type StreamedChunk = (Vec<(u32, Vec3)>, u64, TraceStats);

/// Traces photons and feeds each segment of bounce depth `min_depth` or more straight
/// into the disc BVH: no ray is stored. Gives bit for bit the power of [`estimate`] on the
/// rays [`crate::photon::trace_subset`] would store.
pub fn estimate_streaming(
    tracer: &Tracer,
    settings: &TraceSettings,
    index: &DiscIndex,
    subset: PhotonSubset,
    min_depth: u8,
    progress: &(dyn Fn(u64) + Sync),
) -> (Crossings, TraceStats) {
    let support = &index.support;
    let levels = support.levels();
    let mut out = Crossings::empty(index.disc_count(), levels, false);
    let mut trace_stats = TraceStats::default();
    let count = subset.len(settings.photons);
    let chunks = count.div_ceil(TRACE_CHUNK);
    for window in (0..chunks).collect::<Vec<_>>().chunks(window()) {
        let lists: Vec<StreamedChunk> = window
            .par_iter()
            .map(|&c| {
                let range = c * TRACE_CHUNK..((c + 1) * TRACE_CHUNK).min(count);
                let done = range.end - range.start;
                let mut list = Vec::new();
                let mut tests = 0u64;
                let mut stats = TraceStats::default();
                for photon_index in range.map(|k| subset.first + k * subset.step) {
                    let photon =
                        tracer.trace_photon(photon_index, settings, min_depth, &mut |seg| {
                            tests += u64::from(index.crossings(
                                seg.origin,
                                seg.direction,
                                seg.t_end,
                                &mut |c| {
                                    if let Some(ring) = admitted(index, &c) {
                                        list.push((slot(c.index, ring, levels), seg.power))
                                    }
                                },
                            ));
                        });
                    stats.add(&photon);
                }
                progress(done);
                (list, tests, stats)
            })
            .collect();
        let mut applied = Vec::with_capacity(lists.len());
        for (list, tests, stats) in lists {
            out.tests += tests;
            trace_stats.add(&stats);
            applied.push(list);
        }
        out.crossings += add_in_segment_order(applied, &mut out.power, Vec3::as_dvec3);
    }
    (index.in_callers_order(out), trace_stats)
}
