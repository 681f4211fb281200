//! The box tree: the sphere cache's idea (paper §2.2) — each level holds the segments
//! that pass near it, filtered from the level above, and each disc is tested only against
//! the innermost level's — with its levels around cells of points instead of one point:
//! detp's own contender beside the paper's methods.
//!
//! The paper's chain is centred on the current point, so its innermost sphere, at most
//! d/Q across, contains only the discs within d/Q − d of that point: in Z-order the next
//! few discs leave it and the chain rebuilds (67 577 times for one picture), each rebuild
//! filtering the lists above it again. Here the discs, in Z-order, are cut into a binary
//! radix tree of Morton cells — a node splits where its first and last codes first
//! differ, so each node is a compact cell — down to cells of at most [`LEAF_DISCS`]
//! discs, the discs facing each of the six axis directions in cells of their own. Each
//! node is bounded by the box of its discs (a disc's box is as thin along its normal's
//! axis as the disc is: the cells of a wall make flat boxes, which far fewer segments pass
//! through than through a sphere around them) and by the cone of their normals (a segment
//! that would arrive at every disc of the cell from behind, which the kernel's front-side
//! rule refuses, is dropped). A node's segments are those of the nearest list above it that
//! pass through its box and its cone, filtered once a batch and never rebuilt — lists are
//! kept at every other level ([`KEPT_EVERY`]), since writing a list costs more than the
//! box tests it saves the level below —, and each disc of a leaf is scanned against its
//! leaf's segments with the one kernel, in `scan`'s vectorised loop, its sums in
//! registers.
//!
//! Exactness: a segment crossing a disc passes through every box and arrives within every
//! cone that holds the disc, so the leaf's list holds all of its crossings; the boxes are
//! padded by the rounding of the f32 slab test (a few ulps of the coordinates' and
//! lengths' magnitude) and the cones by far more than the normals' rounding, which can
//! only add candidates, and the kernel decides. Lists keep segment order, so each disc sums its
//! crossings in increasing segment order, as every method does: the same bits.
//!
//! This module uses `geom` (the kernel), `clip` (the supports) and `photon` (segments);
//! it builds nothing in Embree.

use super::clip::{DiscSupport, MAX_LEVELS};
use super::scan::{scan_crossings, HeldSegments, Source};
use super::{morton, Crossings};
use crate::geom::disc::Disc;
use crate::photon::RaySet;
use glam::{DVec3, Vec3};

/// Discs a leaf holds at most. Splitting a node costs a filter of its list; a leaf costs
/// a scan of its list per disc: splitting pays down to a few discs (measured in
/// docs/benchmarks.md, "The box tree").
pub const LEAF_DISCS: usize = 16;
/// Levels from one kept list to the next: a node at a depth that is not a multiple of it
/// (and the root, whose box and cone hold nearly every segment) keeps no list and hands its
/// source to its halves, which test their own boxes against it. A box test is a few vector
/// operations; a kept segment is 44 bytes written and read again, and a binary split
/// drops only a third or so of its parent's segments, so every level's lists cost more
/// than the tests they save (1 → 2: 51.6 / 54.4 → 46.6 / 46.1 ns a crossing at 1 / 2
/// threads; 3: 47.0 / 46.2; one level in three without a list: 47.2 / 47.0;
/// docs/benchmarks.md).
const KEPT_EVERY: u32 = 2;
/// Segments below which a node's two children are visited on one thread: less work than
/// a task is worth.
const PARALLEL_SEGMENTS: usize = 1 << 12;
/// Relative rounding the box padding covers: the slab test runs in f32 on coordinates and
/// lengths up to the batch's largest, each step off by an ulp of those (about 6·10⁻⁸);
/// 2·10⁻⁶ is thirty times that.
const ROUNDING_SHARE: f32 = 2e-6;
/// A disc's half-extent along an axis is d·√(1 − nᵢ²); its f32 normal is unit only to an
/// ulp, which moves that root by up to √(2·6·10⁻⁸)·d ≈ 3.5·10⁻⁴·d near nᵢ = ±1, so each
/// extent is widened by 10⁻³·d.
const NORMAL_SLACK: f32 = 1e-3;

/// A cell of Z-ordered discs, the box that holds them and the cone of their normals.
struct Node {
    lo: Vec3,
    hi: Vec3,
    /// Every disc's normal n has n·axis ≥ cos θ, so a segment along d with d·axis ≥ sin θ
    /// arrives at none of them from the front; `facing` is sin θ (above 1 where θ ≥ 90°,
    /// where no direction is excluded).
    axis: Vec3,
    facing: f32,
    /// The cell's discs: `order[first..end]`.
    first: usize,
    end: usize,
    /// The two halves of the cell; none for a leaf.
    children: Option<[usize; 2]>,
}

/// The tree over a run's discs, built once and queried with every batch.
pub struct BoxTree {
    /// Disc indices in Z-order.
    order: Vec<u32>,
    /// Node 0 is the root (none when there are no discs).
    nodes: Vec<Node>,
    depth: u32,
}

/// What a query of the tree did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BoxTreeStats {
    pub nodes: usize,
    pub leaves: usize,
    pub depth: u32,
    /// Segment–box tests made filtering the nodes' lists.
    pub box_tests: u64,
    /// Most segments held at once by the lists along one path from the root: what one
    /// thread holds at most.
    pub peak_path_segments: u64,
}

impl BoxTree {
    pub fn build(discs: &[Disc]) -> BoxTree {
        let centres: Vec<Vec3> = discs.iter().map(|d| d.centre).collect();
        // Discs facing one of the six axis directions are cells apart at the top of the
        // tree, so that each cell's normals lie in a cone that excludes the segments
        // arriving from behind: Morton codes take 48 bits, the facing goes above them.
        let mut sorted: Vec<(u64, u32)> = morton::sorted(&centres)
            .into_iter()
            .map(|(code, d)| (facing_group(discs[d as usize].normal) << 48 | code, d))
            .collect();
        sorted.sort_unstable();
        let codes: Vec<u64> = sorted.iter().map(|&(code, _)| code).collect();
        let mut tree = BoxTree {
            order: sorted.iter().map(|&(_, disc)| disc).collect(),
            nodes: Vec::new(),
            depth: 0,
        };
        if !discs.is_empty() {
            tree.add_cell(discs, &codes, 0, discs.len(), 0);
        }
        tree
    }

    /// Adds the node of `order[first..end]` and, unless it is a leaf, its two halves;
    /// returns its index.
    fn add_cell(
        &mut self,
        discs: &[Disc],
        codes: &[u64],
        first: usize,
        end: usize,
        depth: u32,
    ) -> usize {
        let id = self.nodes.len();
        let (axis, facing) = normal_cone(discs, &self.order[first..end]);
        self.nodes.push(Node {
            lo: Vec3::splat(f32::INFINITY),
            hi: Vec3::splat(f32::NEG_INFINITY),
            axis,
            facing,
            first,
            end,
            children: None,
        });
        self.depth = self.depth.max(depth);
        let (lo, hi) = if end - first > LEAF_DISCS {
            let split = first + split_of(&codes[first..end]);
            let low = self.add_cell(discs, codes, first, split, depth + 1);
            let high = self.add_cell(discs, codes, split, end, depth + 1);
            self.nodes[id].children = Some([low, high]);
            let (a, b) = (&self.nodes[low], &self.nodes[high]);
            (a.lo.min(b.lo), a.hi.max(b.hi))
        } else {
            self.order[first..end]
                .iter()
                .map(|&d| disc_box(&discs[d as usize]))
                .fold(
                    (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
                    |(lo, hi), (a, b)| (lo.min(a), hi.max(b)),
                )
        };
        self.nodes[id].lo = lo;
        self.nodes[id].hi = hi;
        id
    }

    pub fn stats(&self) -> BoxTreeStats {
        BoxTreeStats {
            nodes: self.nodes.len(),
            leaves: self.nodes.iter().filter(|n| n.children.is_none()).count(),
            depth: self.depth,
            ..BoxTreeStats::default()
        }
    }
}

impl Drop for BoxTree {
    /// The threads' spare lists are the size of the run's batches: freed with the tree
    /// rather than held by the threads for the rest of the process (a batch job's next
    /// job).
    fn drop(&mut self) {
        rayon::broadcast(|_| POOL.with(|pool| pool.borrow_mut().clear()));
        POOL.with(|pool| pool.borrow_mut().clear());
    }
}

/// Where a Z-ordered cell splits: at the first code with the highest bit in which its
/// first and last codes differ (the codes share every bit above it, so those with the bit
/// clear come first); in the middle when all codes are equal (points in one cell).
fn split_of(codes: &[u64]) -> usize {
    let (first, last) = (codes[0], codes[codes.len() - 1]);
    if first == last {
        return codes.len() / 2;
    }
    let bit = 63 - (first ^ last).leading_zeros();
    codes.partition_point(|&c| c >> bit & 1 == 0)
}

/// Which of the six axis directions a normal is nearest (0–5).
fn facing_group(n: Vec3) -> u64 {
    let a = n.abs();
    let (axis, component) = if a.x >= a.y && a.x >= a.z {
        (0, n.x)
    } else if a.y >= a.z {
        (1, n.y)
    } else {
        (2, n.z)
    };
    2 * axis + u64::from(component < 0.0)
}

/// Slack on the cone test: the normals' and directions' f32 rounding and the kernel's
/// [`crate::geom::disc::PARALLEL_EPSILON`] are below 10⁻⁶; this is a hundred times that.
const FACING_SLACK: f32 = 1e-4;

/// The cone of `cell`'s normals: its axis (their normalised mean) and sin θ of its
/// half-angle θ, padded by [`FACING_SLACK`]; no cone (sin θ > 1) when θ reaches 90°.
fn normal_cone(discs: &[Disc], cell: &[u32]) -> (Vec3, f32) {
    let sum = cell
        .iter()
        .fold(Vec3::ZERO, |s, &d| s + discs[d as usize].normal);
    let axis = sum.normalize_or_zero();
    let cos = cell
        .iter()
        .fold(1.0f32, |c, &d| c.min(discs[d as usize].normal.dot(axis)));
    if axis == Vec3::ZERO || cos <= FACING_SLACK {
        return (Vec3::ZERO, 2.0);
    }
    let sin = (1.0 - cos * cos).max(0.0).sqrt();
    (axis, sin + FACING_SLACK)
}

/// A box holding the whole disc.
fn disc_box(disc: &Disc) -> (Vec3, Vec3) {
    let reach = disc.half_extents() + Vec3::splat(NORMAL_SLACK * disc.radius);
    (disc.centre - reach, disc.centre + reach)
}

thread_local! {
    /// Each thread's spare lists: a node takes one and gives it back, so that the arrays
    /// grow once per thread and run instead of once per node (freeing them after each
    /// batch took 8–16 % longer, two alternated pairs); a tree frees them when dropped.
    static POOL: std::cell::RefCell<Vec<HeldSegments>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// What a query shares with every node it visits.
struct Query<'a> {
    tree: &'a BoxTree,
    discs: &'a [Disc],
    support: &'a DiscSupport,
    /// Absolute padding of every box (m): the slab test's rounding at the batch's scale.
    padding: f32,
}

/// Counts from a subtree.
#[derive(Default)]
struct Counts {
    tests: u64,
    crossings: u64,
    box_tests: u64,
    peak_path_segments: u64,
}

impl Counts {
    fn add(mut self, other: Counts) -> Counts {
        self.tests += other.tests;
        self.crossings += other.crossings;
        self.box_tests += other.box_tests;
        self.peak_path_segments = self.peak_path_segments.max(other.peak_path_segments);
        self
    }
}

/// A disc's ring sums.
type DiscSums = [DVec3; MAX_LEVELS];

impl Query<'_> {
    /// Filters `source`'s segments into `node`'s box, then scans its discs (a leaf) or
    /// visits its halves — or, at a level that keeps no list ([`KEPT_EVERY`]), hands
    /// `source` to its halves; `node` lies at `depth` (the root at 0), `sums` and `pairs`
    /// are its discs' share (in Z-order), `above` the segments its ancestors' lists hold.
    fn visit(
        &self,
        node: usize,
        source: Source,
        above: u64,
        depth: u32,
        sums: &mut [DiscSums],
        pairs: Option<&mut [Vec<u32>]>,
    ) -> Counts {
        let cell = &self.tree.nodes[node];
        if let Some(halves) = cell.children {
            if !depth.is_multiple_of(KEPT_EVERY) || depth == 0 {
                return self.visit_halves(source, halves, above, depth, sums, pairs);
            }
        }
        let mut held = POOL
            .with(|pool| pool.borrow_mut().pop())
            .unwrap_or_default();
        let (lo, hi) = (
            cell.lo - Vec3::splat(self.padding),
            cell.hi + Vec3::splat(self.padding),
        );
        // The slab test, branch-free so that it vectorises. A zero direction component
        // gives infinite slab distances of the right sign, or NaN where the origin lies
        // exactly on the padded face, which min and max pass over: that segment runs
        // outside the unpadded box and is rightly dropped.
        let (axis, facing) = (cell.axis, cell.facing);
        let box_tests = held.keep_from(source, |ox, oy, oz, dx, dy, dz, te| {
            let (ix, iy, iz) = (1.0 / dx, 1.0 / dy, 1.0 / dz);
            let (ax, bx) = ((lo.x - ox) * ix, (hi.x - ox) * ix);
            let (ay, by) = ((lo.y - oy) * iy, (hi.y - oy) * iy);
            let (az, bz) = ((lo.z - oz) * iz, (hi.z - oz) * iz);
            let enter = ax.min(bx).max(ay.min(by)).max(az.min(bz)).max(0.0);
            let exit = ax.max(bx).min(ay.max(by)).min(az.max(bz)).min(te);
            let arrives = dx * axis.x + dy * axis.y + dz * axis.z < facing;
            (enter <= exit) & arrives
        });
        let path = above + held.len() as u64;
        let counts = Counts {
            box_tests,
            peak_path_segments: path,
            ..Counts::default()
        };
        let found = match cell.children {
            None => self.scan_leaf(cell, &held, sums, pairs),
            Some(halves) => {
                self.visit_halves(Source::Held(&held), halves, path, depth, sums, pairs)
            }
        };
        POOL.with(|pool| pool.borrow_mut().push(held));
        counts.add(found)
    }

    /// Visits the two halves `low` and `high` of the cell at `depth` whose segments
    /// `source` holds.
    fn visit_halves(
        &self,
        source: Source,
        [low, high]: [usize; 2],
        path: u64,
        depth: u32,
        sums: &mut [DiscSums],
        pairs: Option<&mut [Vec<u32>]>,
    ) -> Counts {
        let split = self.tree.nodes[low].end - self.tree.nodes[low].first;
        let (low_sums, high_sums) = sums.split_at_mut(split);
        let (low_pairs, high_pairs) = match pairs {
            Some(p) => {
                let (a, b) = p.split_at_mut(split);
                (Some(a), Some(b))
            }
            None => (None, None),
        };
        let (a, b) = if source.len() >= PARALLEL_SEGMENTS {
            rayon::join(
                || self.visit(low, source, path, depth + 1, low_sums, low_pairs),
                || self.visit(high, source, path, depth + 1, high_sums, high_pairs),
            )
        } else {
            (
                self.visit(low, source, path, depth + 1, low_sums, low_pairs),
                self.visit(high, source, path, depth + 1, high_sums, high_pairs),
            )
        };
        a.add(b)
    }

    /// Each disc of a leaf against the leaf's segments, in segment order.
    fn scan_leaf(
        &self,
        cell: &Node,
        held: &HeldSegments,
        sums: &mut [DiscSums],
        mut pairs: Option<&mut [Vec<u32>]>,
    ) -> Counts {
        let slices = held.slices();
        let mut counts = Counts::default();
        for (k, &d) in self.tree.order[cell.first..cell.end].iter().enumerate() {
            let d = d as usize;
            let disc = &self.discs[d];
            let rings = self.support.rings_of(d, disc);
            let mut list = pairs.as_mut().map(|p| std::mem::take(&mut p[k]));
            let power = &mut sums[k];
            counts.tests += slices.len() as u64;
            scan_crossings(&slices, disc, |i, p, r2| {
                let Some(ring) = rings.ring(p, r2) else {
                    return;
                };
                power[ring] += held.power[i].as_dvec3();
                counts.crossings += 1;
                if let Some(list) = &mut list {
                    list.push(held.index[i]);
                }
            });
            if let (Some(p), Some(list)) = (pairs.as_mut(), list) {
                p[k] = list;
            }
        }
        counts
    }
}

/// The crossings of `rays` with `discs`' supports, found through `tree` (built over the
/// same discs).
pub fn estimate(
    rays: &RaySet,
    discs: &[Disc],
    tree: &BoxTree,
    support: &DiscSupport,
    record_pairs: bool,
) -> (Crossings, BoxTreeStats) {
    let levels = support.levels();
    let mut out = Crossings::empty(discs.len(), levels, record_pairs);
    let mut stats = tree.stats();
    if tree.nodes.is_empty() || rays.is_empty() {
        return (out, stats);
    }
    // The slab test rounds at the scale of the coordinates and of the lengths along
    // segments.
    let magnitude = |v: &[f32]| v.iter().fold(0.0f32, |m, &x| m.max(x.abs()));
    let scale = [&rays.origin_x, &rays.origin_y, &rays.origin_z, &rays.t_end]
        .iter()
        .map(|v| magnitude(v))
        .fold(0.0f32, f32::max)
        + discs.iter().fold(0.0f32, |m, d| {
            m.max(d.centre.abs().max_element() + d.radius)
        });
    let query = Query {
        tree,
        discs,
        support,
        padding: ROUNDING_SHARE * scale,
    };
    let mut sums = vec![[DVec3::ZERO; MAX_LEVELS]; discs.len()];
    let mut pairs = record_pairs.then(|| vec![Vec::new(); discs.len()]);
    let counts = query.visit(
        0,
        Source::Batch(rays),
        0,
        0,
        &mut sums,
        pairs.as_deref_mut(),
    );
    for (k, &d) in tree.order.iter().enumerate() {
        let first = d as usize * levels;
        out.power[first..first + levels].copy_from_slice(&sums[k][..levels]);
    }
    if let (Some(out_pairs), Some(pairs)) = (&mut out.pairs, pairs) {
        for (k, list) in pairs.into_iter().enumerate() {
            let d = tree.order[k];
            out_pairs.extend(list.into_iter().map(|s| (s, d)));
        }
    }
    out.tests = counts.tests;
    out.crossings = counts.crossings;
    stats.box_tests = counts.box_tests;
    stats.peak_path_segments = counts.peak_path_segments;
    (out, stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_split_at_their_highest_differing_bit() {
        assert_eq!(split_of(&[0b000, 0b001, 0b100, 0b101]), 2);
        assert_eq!(split_of(&[0b010, 0b011]), 1);
        // The codes below the split share the bit's prefix, those above have the bit set.
        assert_eq!(split_of(&[0b1000, 0b1001, 0b1010, 0b1011, 0b1100]), 4);
        assert_eq!(split_of(&[7, 7, 7, 7, 7]), 2);
    }

    #[test]
    fn every_node_holds_its_discs_whole_and_leaves_cover_each_disc_once() {
        let mut rng = crate::photon::PhotonRng::for_photon(3, 0);
        let discs: Vec<Disc> = (0..500)
            .map(|i| {
                let c = Vec3::new(rng.uniform(), rng.uniform(), 0.1 * rng.uniform());
                // Some exact duplicates, which only a middle split separates; some normals
                // along an axis, whose boxes are flat.
                let c = if i % 50 == 0 { Vec3::splat(0.5) } else { c };
                let n = if i % 3 == 0 {
                    Vec3::Z
                } else {
                    Vec3::new(rng.uniform() - 0.5, rng.uniform() - 0.5, rng.uniform()).normalize()
                };
                Disc {
                    centre: c,
                    normal: n,
                    radius: 0.01 + 0.02 * rng.uniform(),
                }
            })
            .collect();
        let tree = BoxTree::build(&discs);
        let mut covered = vec![0u32; discs.len()];
        for node in &tree.nodes {
            for &d in &tree.order[node.first..node.end] {
                let disc = &discs[d as usize];
                // Points around the rim, a hair inside it, lie in the box.
                let (t, b) = crate::geom::orthonormal_basis(disc.normal);
                for k in 0..64 {
                    let a = k as f32 * std::f32::consts::TAU / 64.0;
                    let p = disc.centre + (t * a.cos() + b * a.sin()) * disc.radius * 0.9999;
                    assert!(p.cmpge(node.lo).all() && p.cmple(node.hi).all());
                }
            }
            match node.children {
                None => {
                    assert!(node.end - node.first <= LEAF_DISCS);
                    for &d in &tree.order[node.first..node.end] {
                        covered[d as usize] += 1;
                    }
                }
                Some([a, b]) => {
                    assert_eq!(tree.nodes[a].first, node.first);
                    assert_eq!(tree.nodes[a].end, tree.nodes[b].first);
                    assert_eq!(tree.nodes[b].end, node.end);
                }
            }
        }
        assert!(covered.iter().all(|&c| c == 1));
    }
}
