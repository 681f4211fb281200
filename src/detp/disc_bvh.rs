//! detp's own 4-wide BVH over discs: disc indexing (paper §2.3) without Embree's
//! per-candidate user-geometry callback, a contender beside Embree's BVH (`disc_index`'s
//! other backend) and the paper's octree.
//!
//! The discs come in Z-order (the caller's, [`super::disc_index::DiscIndex`]) and stay in
//! it: leaves are runs of at most [`LEAF_DISCS`] consecutive discs with their tags, stored
//! lane by lane so that a leaf is four contiguous cache lines and the shared kernel
//! ([`crate::geom::disc::crosses`]) runs over its lanes at once, and inner nodes split
//! their run where the surface-area heuristic says, two levels at a time so that each node
//! holds four children's boxes side by side for one four-lane slab test. Every disc sits in
//! exactly one leaf, so a segment meets it at most once.
//!
//! Traversal never misses a disc the kernel would say the segment crosses: boxes are padded
//! as Embree's are (2⁻¹⁶ of the disc's size and position), the segment's far end as well,
//! and each slab interval is widened by 2⁻²⁰ of itself, above the few ulps of rounding
//! in `(box − origin) / direction`. Padding only adds candidates, which the kernel rejects.
//!
//! This module only reads discs and calls back with crossings; it knows nothing of
//! supports, sums or rays.

use crate::embree::Crossing;
use crate::geom::disc::{crosses, crossing, Disc};
use glam::Vec3;

/// Most discs in a leaf.
pub const LEAF_DISCS: usize = 8;
/// Relative padding of disc boxes and of the segment's far end (as `embree::discs`).
const PAD: f32 = 1.0 / 65536.0;
/// Relative widening of each slab interval: above the rounding of its ends.
const WIDEN: f32 = 1.0 / 1_048_576.0;
/// Direction components smaller than this are taken as this (with their sign), so that
/// no slab end is 0 · ∞; the position moves by < 10⁻¹⁷ m over any segment, far below PAD.
const TINY_DIRECTION: f32 = 1e-20;
/// A split leaves at least 1/SPLIT_FLOOR of a run on either side, which bounds the depth
/// (below [`MAX_DEPTH`] for 2³¹ discs) and so the traversal stack.
const SPLIT_FLOOR: usize = 8;
/// Deepest node: (7/8)² of a run at most per node level, from 2³¹ discs down to a leaf.
const MAX_DEPTH: usize = 84;
/// Traversal stack: a node level pushes at most three siblings beside the one it descends.
const STACK: usize = 3 * MAX_DEPTH + 1;
/// Marks a child that is a leaf (the rest is its index among the leaves).
const LEAF_BIT: u32 = 1 << 31;
/// An unused child slot.
const NO_CHILD: u32 = u32::MAX;

/// Four children's boxes (per axis, per child) and what each child is.
#[repr(C, align(64))]
#[derive(Debug, Clone, Copy)]
struct Node {
    lo: [[f32; 4]; 3],
    hi: [[f32; 4]; 3],
    /// An inner node's index, `LEAF_BIT | leaf index` for a leaf, or [`NO_CHILD`].
    child: [u32; 4],
    /// A leaf's disc count.
    count: [u32; 4],
}

/// Up to [`LEAF_DISCS`] discs and their tags, lane by lane, so that the kernel runs over a
/// leaf's lanes at once (unused lanes have a zero normal, which never crosses).
#[repr(C, align(64))]
#[derive(Debug, Clone, Copy, Default)]
struct Leaf {
    centre: [[f32; LEAF_DISCS]; 3],
    normal: [[f32; LEAF_DISCS]; 3],
    radius: [f32; LEAF_DISCS],
    tag: [f32; LEAF_DISCS],
}

impl Leaf {
    fn disc(&self, lane: usize) -> Disc {
        Disc {
            centre: Vec3::new(
                self.centre[0][lane],
                self.centre[1][lane],
                self.centre[2][lane],
            ),
            normal: Vec3::new(
                self.normal[0][lane],
                self.normal[1][lane],
                self.normal[2][lane],
            ),
            radius: self.radius[lane],
        }
    }
}

/// An axis-aligned box.
#[derive(Debug, Clone, Copy)]
struct Bounds {
    lo: Vec3,
    hi: Vec3,
}

impl Bounds {
    const EMPTY: Bounds = Bounds {
        lo: Vec3::splat(f32::INFINITY),
        hi: Vec3::splat(f32::NEG_INFINITY),
    };

    fn union(self, other: Bounds) -> Bounds {
        Bounds {
            lo: self.lo.min(other.lo),
            hi: self.hi.max(other.hi),
        }
    }

    /// Half the surface area (what the heuristic compares).
    fn half_area(self) -> f32 {
        let e = (self.hi - self.lo).max(Vec3::ZERO);
        e.x * e.y + e.y * e.z + e.z * e.x
    }
}

/// A disc's padded box.
fn disc_bvh_bounds(disc: &Disc) -> Bounds {
    let pad = PAD * (disc.radius + disc.centre.abs().max_element());
    let half = disc.half_extents() + Vec3::splat(pad);
    Bounds {
        lo: disc.centre - half,
        hi: disc.centre + half,
    }
}

/// The BVH over discs, in the caller's (Z-)order.
pub struct DiscBvh {
    nodes: Vec<Node>,
    leaves: Vec<Leaf>,
    /// Index of each leaf's first disc.
    leaf_first: Vec<u32>,
    depth: usize,
}

impl DiscBvh {
    /// The BVH over `discs` (finite; the caller checks), disc i tagged `tags[i]`.
    pub fn new(discs: &[Disc], tags: &[f32]) -> DiscBvh {
        assert_eq!(discs.len(), tags.len(), "one tag a disc");
        assert!(discs.len() < LEAF_BIT as usize, "fewer than 2³¹ discs");
        let boxes: Vec<Bounds> = discs.iter().map(disc_bvh_bounds).collect();
        let mut bvh = DiscBvh {
            nodes: Vec::new(),
            leaves: Vec::new(),
            leaf_first: Vec::new(),
            depth: 0,
        };
        if !boxes.is_empty() {
            bvh.build_node(&boxes, 0, boxes.len(), 1, discs, tags);
        }
        debug_assert!(bvh.depth <= MAX_DEPTH);
        bvh
    }

    /// Builds the node over discs `first..end` (more than a leaf's, except at the root) and
    /// returns its index.
    fn build_node(
        &mut self,
        boxes: &[Bounds],
        first: usize,
        end: usize,
        depth: usize,
        discs: &[Disc],
        tags: &[f32],
    ) -> u32 {
        self.depth = self.depth.max(depth);
        let index = self.nodes.len();
        self.nodes.push(Node {
            lo: [[0.0; 4]; 3],
            hi: [[0.0; 4]; 3],
            child: [NO_CHILD; 4],
            count: [0; 4],
        });
        let mut runs = Vec::with_capacity(4);
        for (a, b) in split(boxes, first, end) {
            runs.extend(split(boxes, a, b));
        }
        let mut node = self.nodes[index];
        for (slot, &(a, b)) in runs.iter().enumerate() {
            let bounds = boxes[a..b]
                .iter()
                .fold(Bounds::EMPTY, |acc, &x| acc.union(x));
            for axis in 0..3 {
                node.lo[axis][slot] = bounds.lo[axis];
                node.hi[axis][slot] = bounds.hi[axis];
            }
            if b - a <= LEAF_DISCS {
                node.child[slot] = LEAF_BIT | self.leaves.len() as u32;
                node.count[slot] = (b - a) as u32;
                self.push_leaf(&discs[a..b], &tags[a..b], a);
            } else {
                node.child[slot] = self.build_node(boxes, a, b, depth + 1, discs, tags);
            }
        }
        self.nodes[index] = node;
        index as u32
    }

    fn push_leaf(&mut self, discs: &[Disc], tags: &[f32], first: usize) {
        let mut leaf = Leaf::default();
        for (lane, (disc, &tag)) in discs.iter().zip(tags).enumerate() {
            for axis in 0..3 {
                leaf.centre[axis][lane] = disc.centre[axis];
                leaf.normal[axis][lane] = disc.normal[axis];
            }
            leaf.radius[lane] = disc.radius;
            leaf.tag[lane] = tag;
        }
        self.leaves.push(leaf);
        self.leaf_first.push(first as u32);
    }

    /// Bytes of nodes and leaves.
    pub fn memory_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<Node>()
            + self.leaves.len() * (std::mem::size_of::<Leaf>() + 4)
    }

    /// Calls `visit` with every disc the segment crosses (by the shared kernel), in the
    /// order traversal meets them. Returns the number of ray–disc tests.
    #[inline]
    pub fn crossings<F: FnMut(Crossing)>(
        &self,
        origin: Vec3,
        direction: Vec3,
        t_end: f32,
        visit: &mut F,
    ) -> u32 {
        if self.nodes.is_empty() || t_end.is_nan() || t_end < 0.0 {
            return 0;
        }
        let t_far = t_end + PAD * (t_end + origin.abs().max_element());
        let o = origin.to_array();
        let inv = direction.to_array().map(|d| {
            let d = if d.abs() < TINY_DIRECTION {
                TINY_DIRECTION.copysign(d)
            } else {
                d
            };
            1.0 / d
        });
        let mut stack = [0u32; STACK];
        let mut top = 1;
        let mut tests = 0;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            let mut enter = [0.0f32; 4];
            let mut exit = [t_far; 4];
            for axis in 0..3 {
                for c in 0..4 {
                    let near = (node.lo[axis][c] - o[axis]) * inv[axis];
                    let far = (node.hi[axis][c] - o[axis]) * inv[axis];
                    enter[c] = enter[c].max(near.min(far));
                    exit[c] = exit[c].min(near.max(far));
                }
            }
            for c in 0..4 {
                let child = node.child[c];
                if child == NO_CHILD
                    || enter[c] - WIDEN * enter[c] > exit[c] + WIDEN * exit[c].abs()
                {
                    continue;
                }
                if child & LEAF_BIT == 0 {
                    stack[top] = child;
                    top += 1;
                    continue;
                }
                let leaf_index = (child & !LEAF_BIT) as usize;
                let count = node.count[c] as usize;
                tests += count as u32;
                self.visit_leaf(leaf_index, count, origin, direction, t_end, visit);
            }
        }
        tests
    }
}

impl DiscBvh {
    /// Tests the segment against every lane of a leaf at once, then hands on each
    /// crossing with the point the kernel computed.
    #[inline(always)]
    fn visit_leaf<F: FnMut(Crossing)>(
        &self,
        leaf_index: usize,
        count: usize,
        origin: Vec3,
        direction: Vec3,
        t_end: f32,
        visit: &mut F,
    ) {
        let leaf = &self.leaves[leaf_index];
        let mut crossed = [false; LEAF_DISCS];
        for (lane, crossed) in crossed.iter_mut().enumerate() {
            *crossed = crosses(origin, direction, t_end, &leaf.disc(lane));
        }
        if !crossed.iter().any(|&c| c) {
            return;
        }
        let first = self.leaf_first[leaf_index] as usize;
        for lane in (0..count).filter(|&lane| crossed[lane]) {
            let disc = leaf.disc(lane);
            if let Some((point, distance_squared)) = crossing(origin, direction, t_end, &disc) {
                visit(Crossing {
                    index: (first + lane) as u32,
                    disc: &disc,
                    point,
                    distance_squared,
                    tag: leaf.tag[lane],
                });
            }
        }
    }
}

/// Splits the run `first..end` in two where the surface-area heuristic is least, each side
/// at least 1/[`SPLIT_FLOOR`] of it; a run that fits a leaf stays whole.
fn split(boxes: &[Bounds], first: usize, end: usize) -> Vec<(usize, usize)> {
    let n = end - first;
    if n <= LEAF_DISCS {
        return vec![(first, end)];
    }
    let run = &boxes[first..end];
    let mut suffix = vec![Bounds::EMPTY; n + 1];
    for i in (0..n).rev() {
        suffix[i] = suffix[i + 1].union(run[i]);
    }
    let floor = n.div_ceil(SPLIT_FLOOR);
    let mut prefix = Bounds::EMPTY;
    let mut best = (f32::INFINITY, n / 2);
    for i in 1..n {
        prefix = prefix.union(run[i - 1]);
        if i < floor || n - i < floor {
            continue;
        }
        let cost = prefix.half_area() * i as f32 + suffix[i].half_area() * (n - i) as f32;
        if cost < best.0 {
            best = (cost, i);
        }
    }
    let cut = first + best.1;
    vec![(first, cut), (cut, end)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::photon::PhotonRng;

    /// Random discs and segments, many grazing or axis-parallel, far from the origin too.
    #[test]
    fn finds_exactly_the_crossings_of_testing_every_disc() {
        let mut rng = PhotonRng::for_photon(5, 0);
        let mut u = move || rng.uniform() * 2.0 - 1.0;
        let offset = Vec3::new(1000.0, -20.0, 3.0);
        let discs: Vec<Disc> = (0..3000)
            .map(|i| {
                let normal = match i % 3 {
                    0 => Vec3::Y,
                    1 => Vec3::new(u(), u(), u()).normalize_or(Vec3::X),
                    _ => Vec3::new(0.0, 0.0, -1.0),
                };
                Disc {
                    centre: offset + Vec3::new(u(), u() * 0.1, u()),
                    normal,
                    radius: 0.02 + 0.1 * (u() + 1.0),
                }
            })
            .collect();
        let tags: Vec<f32> = (0..discs.len()).map(|i| i as f32).collect();
        let bvh = DiscBvh::new(&discs, &tags);
        let mut checked = 0;
        for s in 0..4000 {
            let origin = offset + Vec3::new(u(), u(), u()) * 1.5;
            let mut direction = Vec3::new(u(), u(), u());
            // Axis-parallel and in-plane directions, exactly.
            match s % 4 {
                0 => direction.x = 0.0,
                1 => direction = Vec3::new(0.0, -1.0, 0.0),
                _ => {}
            }
            let direction = direction.normalize_or(Vec3::Z);
            let t_end = 3.0 * (u() + 1.0);
            let mut found = Vec::new();
            let tests = bvh.crossings(origin, direction, t_end, &mut |c| {
                assert_eq!(c.tag, c.index as f32, "the record's own tag");
                found.push(c.index)
            });
            found.sort_unstable();
            let want: Vec<u32> = (0..discs.len() as u32)
                .filter(|&d| crosses(origin, direction, t_end, &discs[d as usize]))
                .collect();
            assert_eq!(found, want, "segment {s}");
            assert!(tests as usize <= discs.len());
            checked += want.len();
        }
        assert!(checked > 5_000, "the test exercises crossings: {checked}");
    }

    #[test]
    fn prunes_candidates_and_stays_shallow() {
        // A plane of 10⁴ small discs: a segment crossing it tests a few leaves, not all.
        let discs: Vec<Disc> = (0..10_000)
            .map(|i| Disc {
                centre: Vec3::new((i % 100) as f32, 0.0, (i / 100) as f32) * 0.01,
                normal: Vec3::Y,
                radius: 0.006,
            })
            .collect();
        let bvh = DiscBvh::new(&discs, &vec![0.0; discs.len()]);
        let mut crossed = 0;
        let tests = bvh.crossings(
            Vec3::new(0.5, 1.0, 0.5),
            Vec3::new(0.0, -1.0, 0.0),
            2.0,
            &mut |_| crossed += 1,
        );
        assert!((1..=4).contains(&crossed), "{crossed}");
        assert!(tests < 100, "{tests} tests");
        assert!(bvh.depth < 12, "depth {}", bvh.depth);
        let none = bvh.crossings(Vec3::new(0.5, 1.0, 0.5), Vec3::Y, 2.0, &mut |_| {});
        assert_eq!(none, 0, "a segment leaving the plane meets no box");
    }
}
