//! DETP irradiance (paper §2): the irradiance at a point is the power of all segments that
//! cross a disc of radius d centred at the point in its tangent plane, over πd².
//!
//! Six ways to find the same crossings — `raw` (every segment against every disc), the
//! `sphere_cache` (§2.2, §4.1) and detp's `box_tree` (its levels around cells of
//! points instead of one point), disc indexing (§2.3) in an Embree BVH or in detp's own
//! (`disc_index`, `disc_bvh`) and in the paper's octree (`octree`, §4.2) — all call the
//! one kernel in
//! [`crate::geom::disc`], and every disc sums its crossing segments' power in f64 in
//! increasing segment order whatever the method or thread count, so they agree bit for
//! bit. Each disc's support is the whole disc (the paper's) or the disc clipped by the
//! geometry around it (`clip`); the support test runs after the kernel in every method.
//! Two peers DETP is compared with, not DETP methods, share `landing`'s k-d tree of photon
//! landings: `photon_map` (Jensen's k nearest landings) and `landing` (the landings within
//! a fixed distance). Before their discs are built, `snap` moves points a hair off their
//! surface (taken from another copy of the scene) onto it.
//!
//! This layer uses `photon` (segments), `embree` (the disc BVH) and `geom`; it writes no
//! files and prints nothing.

pub mod batches;
pub mod box_tree;
pub mod clip;
pub mod disc_bvh;
pub mod disc_index;
pub mod landing;
pub mod memory;
pub mod morton;
pub mod octree;
pub mod photon_map;
pub mod points;
pub mod raw;
pub mod scan;
pub mod select;
pub mod snap;
pub mod sphere_cache;

use crate::embree::{Device, EmbreeError};
use crate::geom::disc::Disc;
use crate::photon::RaySet;
use glam::DVec3;
use rayon::prelude::*;
use std::fmt;
use std::str::FromStr;
use std::time::Instant;

/// An irradiance estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Method {
    Raw,
    SphereCache,
    DiscEmbree,
    DiscOctree,
    DiscBvh,
    BoxTree,
    PhotonMap,
    Landing,
}

impl Method {
    pub const ALL: [Method; 8] = [
        Method::Raw,
        Method::SphereCache,
        Method::DiscEmbree,
        Method::DiscOctree,
        Method::DiscBvh,
        Method::BoxTree,
        Method::PhotonMap,
        Method::Landing,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Method::Raw => "raw",
            Method::SphereCache => "sphere-cache",
            Method::DiscEmbree => "disc-embree",
            Method::DiscOctree => "disc-octree",
            Method::DiscBvh => "disc-bvh",
            Method::BoxTree => "box-tree",
            Method::PhotonMap => "photon-map",
            Method::Landing => "landing",
        }
    }

    /// Whether the method is a DETP method (finds disc crossings) rather than a peer
    /// counting landings.
    pub fn is_detp(self) -> bool {
        !matches!(self, Method::PhotonMap | Method::Landing)
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Method, String> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
                format!("unknown method '{s}'; one of {}", names.join(", "))
            })
    }
}

/// What a DETP method found: per disc and ring, the summed power of the segments crossing
/// it (rings: [`clip::DiscSupport::ring`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Crossings {
    /// Σ power of crossing segments per disc and ring (W, RGB; disc-major, `levels` rings a
    /// disc), in the discs' order.
    pub power: Vec<DVec3>,
    /// Rings per disc: the support's levels.
    pub levels: usize,
    /// Ray–disc kernel evaluations.
    pub tests: u64,
    /// Kernel answers "crosses".
    pub crossings: u64,
    /// (segment, disc) pairs, when asked for (tests compare them across methods).
    pub pairs: Option<Vec<(u32, u32)>>,
}

impl Crossings {
    /// No crossing yet for `discs` discs of `levels` rings each.
    pub fn empty(discs: usize, levels: usize, record_pairs: bool) -> Crossings {
        Crossings {
            power: vec![DVec3::ZERO; discs * levels],
            levels,
            tests: 0,
            crossings: 0,
            pairs: record_pairs.then(Vec::new),
        }
    }

    /// Σ power per disc and level: level l holds the rings ≥ l, summed from the innermost
    /// ring outwards (a fixed order, so every method gives the same bits).
    pub fn power_by_level(&self) -> Vec<DVec3> {
        cumulate_rings(&self.power, self.levels)
    }

    /// Power per disc within its whole radius (every ring).
    pub fn total_power(&self) -> Vec<DVec3> {
        self.power_by_level()
            .into_iter()
            .step_by(self.levels.max(1))
            .collect()
    }

    /// Irradiance (W/m²) per disc within its whole radius: power over its support's area
    /// (πd² for whole discs; 0 where the area is 0).
    pub fn irradiance(&self, support: &clip::DiscSupport) -> Vec<DVec3> {
        self.total_power()
            .iter()
            .zip(support.areas().iter().step_by(support.levels()))
            .map(|(p, &a)| if a > 0.0 { *p / a } else { DVec3::ZERO })
            .collect()
    }

    /// The pairs sorted, for comparing methods.
    pub fn sorted_pairs(&self) -> Vec<(u32, u32)> {
        let mut pairs = self.pairs.clone().unwrap_or_default();
        pairs.sort_unstable();
        pairs
    }
}

/// Parameters of the DETP methods.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MethodSettings {
    /// Sphere cache radius ratio.
    pub q: f32,
    /// Octree depth limit; None: voxels down to the disc diameter (§4.2).
    pub octree_depth: Option<u32>,
    /// Radius of the scene's circumscribed sphere (the sphere cache's outermost sphere).
    pub scene_radius: f32,
}

/// What a method built, for the stats.
#[derive(Debug, Clone, PartialEq)]
pub enum IndexReport {
    Raw,
    SphereCache(sphere_cache::SphereCacheStats),
    DiscEmbree {
        discs: usize,
    },
    DiscOctree {
        depth: u32,
        nodes: usize,
        references: usize,
        bytes: usize,
    },
    DiscBvh {
        discs: usize,
        bytes: usize,
    },
    BoxTree(box_tree::BoxTreeStats),
}

/// Runs a DETP method on stored rays. `record_pairs` keeps every (segment, disc) crossing
/// within the discs' support.
pub fn estimate(
    method: Method,
    rays: &RaySet,
    discs: &[Disc],
    support: &clip::DiscSupport,
    settings: &MethodSettings,
    device: &Device,
    record_pairs: bool,
) -> Result<(Crossings, IndexReport), EmbreeError> {
    Ok(estimate_timed(method, rays, discs, support, settings, device, record_pairs)?.0)
}

/// Seconds spent building a method's index and answering its queries.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PhaseTimes {
    pub build: f64,
    pub query: f64,
}

/// A DETP method ready to answer queries: its index built once over the discs, reusable
/// for several sets of rays (the photon batches of `batches`).
pub struct BuiltMethod<'a> {
    index: MethodIndex<'a>,
    support: &'a clip::DiscSupport,
}

enum MethodIndex<'a> {
    Raw(&'a [Disc]),
    SphereCache(&'a [Disc], sphere_cache::SphereCacheSettings),
    DiscEmbree(disc_index::DiscIndex),
    DiscBvh(disc_index::DiscIndex),
    DiscOctree(&'a [Disc], octree::Octree),
    BoxTree(&'a [Disc], box_tree::BoxTree),
}

impl<'a> BuiltMethod<'a> {
    pub fn build(
        method: Method,
        discs: &'a [Disc],
        support: &'a clip::DiscSupport,
        settings: &MethodSettings,
        device: &Device,
    ) -> Result<BuiltMethod<'a>, EmbreeError> {
        let index = match method {
            Method::Raw => MethodIndex::Raw(discs),
            Method::SphereCache => MethodIndex::SphereCache(
                discs,
                sphere_cache::SphereCacheSettings {
                    q: settings.q,
                    scene_radius: settings.scene_radius,
                },
            ),
            Method::DiscEmbree => {
                MethodIndex::DiscEmbree(disc_index::DiscIndex::new(device, discs, support)?)
            }
            Method::DiscOctree => {
                MethodIndex::DiscOctree(discs, octree::Octree::build(discs, settings.octree_depth))
            }
            Method::DiscBvh => MethodIndex::DiscBvh(disc_index::DiscIndex::native(discs, support)?),
            Method::BoxTree => MethodIndex::BoxTree(discs, box_tree::BoxTree::build(discs)),
            Method::PhotonMap | Method::Landing => {
                return Err(EmbreeError::Input(format!(
                    "{method} is not a DETP method; use landing::LandingTree"
                )))
            }
        };
        Ok(BuiltMethod { index, support })
    }

    /// The crossings of `rays` with the discs' supports, and what the method built or used.
    pub fn query(&self, rays: &RaySet, record_pairs: bool) -> (Crossings, IndexReport) {
        let support = self.support;
        match &self.index {
            MethodIndex::Raw(discs) => (
                raw::estimate(rays, discs, support, record_pairs),
                IndexReport::Raw,
            ),
            MethodIndex::SphereCache(discs, cache) => {
                let (c, stats) = sphere_cache::estimate(rays, discs, cache, support, record_pairs);
                (c, IndexReport::SphereCache(stats))
            }
            MethodIndex::DiscEmbree(index) => (
                disc_index::estimate(rays, index, record_pairs),
                IndexReport::DiscEmbree {
                    discs: index.disc_count(),
                },
            ),
            MethodIndex::DiscBvh(index) => (
                disc_index::estimate(rays, index, record_pairs),
                IndexReport::DiscBvh {
                    discs: index.disc_count(),
                    bytes: index.native_bytes().unwrap_or(0),
                },
            ),
            MethodIndex::DiscOctree(discs, tree) => {
                let report = IndexReport::DiscOctree {
                    depth: tree.depth(),
                    nodes: tree.node_count(),
                    references: tree.references(),
                    bytes: tree.memory_bytes(),
                };
                (
                    octree::estimate(rays, discs, tree, support, record_pairs),
                    report,
                )
            }
            MethodIndex::BoxTree(discs, tree) => {
                let (c, stats) = box_tree::estimate(rays, discs, tree, support, record_pairs);
                (c, IndexReport::BoxTree(stats))
            }
        }
    }
}

/// [`estimate`], also timing the index build apart from the queries.
pub fn estimate_timed(
    method: Method,
    rays: &RaySet,
    discs: &[Disc],
    support: &clip::DiscSupport,
    settings: &MethodSettings,
    device: &Device,
    record_pairs: bool,
) -> Result<((Crossings, IndexReport), PhaseTimes), EmbreeError> {
    let start = Instant::now();
    let built = BuiltMethod::build(method, discs, support, settings, device)?;
    let build = start.elapsed().as_secs_f64();
    let result = built.query(rays, record_pairs);
    Ok((
        result,
        PhaseTimes {
            build,
            query: start.elapsed().as_secs_f64() - build,
        },
    ))
}

/// Ring sums (disc-major, `levels` a disc) made cumulative per level: level l of a disc is
/// Σ of its rings ≥ l, added from the innermost ring outwards.
pub fn cumulate_rings(rings: &[DVec3], levels: usize) -> Vec<DVec3> {
    let mut out = rings.to_vec();
    if levels > 1 {
        for disc in out.chunks_mut(levels) {
            for l in (0..levels - 1).rev() {
                disc[l] += disc[l + 1];
            }
        }
    }
    out
}

/// Applies segment-major crossing lists — each `(slot, segment)`, slot = disc·levels +
/// ring, in increasing segment order, lists in order — so that every ring sums its
/// segments in increasing order, the order the point-major methods use.
pub(crate) fn apply_in_segment_order(
    lists: Vec<Vec<(u32, u32)>>,
    rays: &RaySet,
    out: &mut Crossings,
) {
    if let Some(pairs) = &mut out.pairs {
        let levels = out.levels as u32;
        for list in &lists {
            pairs.extend(list.iter().map(|&(slot, segment)| (segment, slot / levels)));
        }
    }
    out.crossings += add_in_segment_order(lists, &mut out.power, |segment| {
        rays.power_f64(segment as usize)
    });
}

/// Slot ranges the crossing lists are added in, one task each, at most: enough for the
/// threads to share, and each range small enough to stay in cache while its additions
/// land.
const ADD_RANGES: usize = 64;

/// A crossing list regrouped by slot range, and where each range starts in it.
type RangeGrouped<T> = (Vec<(u32, T)>, Vec<usize>);

/// Adds every `(slot, x)` of `lists` — each list in segment order, lists in order — to
/// `sums[slot]` as `value(x)`, and returns how many it added. Every slot receives its
/// additions in exactly that order, so the sums are those of one loop over the lists, bit
/// for bit; but the lists are first regrouped (stably) by slot range, in parallel, and the
/// ranges then added in parallel, each range's sums in cache: one thread adding scattered
/// slots across the whole array was the serial tail of every work window.
pub(crate) fn add_in_segment_order<T: Copy + Send + Sync>(
    lists: Vec<Vec<(u32, T)>>,
    sums: &mut [DVec3],
    value: impl Fn(T) -> DVec3 + Sync,
) -> u64 {
    if sums.is_empty() {
        return 0;
    }
    // A power of two, so a slot's range is a shift away.
    let span = sums.len().div_ceil(ADD_RANGES).next_power_of_two();
    let shift = span.trailing_zeros();
    let ranges = sums.len().div_ceil(span);
    let grouped: Vec<RangeGrouped<T>> = lists
        .into_par_iter()
        .map(|list| {
            let mut starts = vec![0usize; ranges + 1];
            for &(slot, _) in &list {
                starts[(slot >> shift) as usize + 1] += 1;
            }
            for r in 0..ranges {
                starts[r + 1] += starts[r];
            }
            let mut next = starts.clone();
            // Overwritten entry by entry: the counting sort places each exactly once.
            let mut grouped = list.clone();
            for &(slot, x) in &list {
                let r = (slot >> shift) as usize;
                grouped[next[r]] = (slot, x);
                next[r] += 1;
            }
            (grouped, starts)
        })
        .collect();
    sums.par_chunks_mut(span)
        .enumerate()
        .for_each(|(r, range)| {
            let first = r * span;
            for (entries, starts) in &grouped {
                for &(slot, x) in &entries[starts[r]..starts[r + 1]] {
                    range[slot as usize - first] += value(x);
                }
            }
        });
    grouped
        .iter()
        .map(|(entries, _)| entries.len() as u64)
        .sum()
}

/// The crossing slot of disc `disc` in ring `ring` of a support with `levels` rings.
#[inline]
pub(crate) fn slot(disc: u32, ring: usize, levels: usize) -> u32 {
    disc * levels as u32 + ring as u32
}

/// Segments per work item of the segment-major methods; lists are applied in item order.
pub(crate) const SEGMENT_BLOCK: usize = 8192;

#[cfg(test)]
mod tests {
    use super::add_in_segment_order;
    use crate::photon::PhotonRng;
    use glam::DVec3;

    #[test]
    fn ranged_additions_give_the_serial_loops_sums_bit_for_bit() {
        // Values of very different magnitudes, so that any change of order within a slot
        // changes the f64 sums' last bits; slot counts around the range boundaries.
        let mut rng = PhotonRng::for_photon(7, 0);
        for slots in [1usize, 63, 64, 65, 1000, 4097] {
            let lists: Vec<Vec<(u32, f64)>> = (0..5)
                .map(|l| {
                    (0..if l == 2 { 0 } else { 3 * slots })
                        .map(|_| {
                            let slot = (rng.bits() as usize % slots) as u32;
                            let value =
                                f64::from(rng.uniform()) * 10f64.powi(rng.bits() as i32 % 17 - 8);
                            (slot, value)
                        })
                        .collect()
                })
                .collect();
            let mut serial = vec![DVec3::ZERO; slots];
            for list in &lists {
                for &(slot, value) in list {
                    serial[slot as usize] += DVec3::splat(value);
                }
            }
            let entries: u64 = lists.iter().map(|l| l.len() as u64).sum();
            let mut ranged = vec![DVec3::ZERO; slots];
            let added = add_in_segment_order(lists, &mut ranged, DVec3::splat);
            assert_eq!(added, entries);
            for (s, (a, b)) in serial.iter().zip(&ranged).enumerate() {
                assert_eq!(
                    a.to_array().map(f64::to_bits),
                    b.to_array().map(f64::to_bits),
                    "slot {s} of {slots}"
                );
            }
        }
    }
}
