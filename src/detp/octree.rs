//! Disc indexing in the paper's own structure, an octree over the discs (§4.2).
//!
//! The root is the cube around the discs' boxes; a node holding more than a few discs is
//! split into eight until its children would be smaller than the disc diameter ("the
//! spatial partitioning should end when the size of the voxel is similar to that of the
//! disc", §3) or `max_depth` is reached. A disc is referenced from every leaf its box
//! overlaps, so memory grows with d (§3) — unlike a BVH, which references each disc once.
//! A segment walks the tree front to back (children in the order fixed by its direction's
//! signs), collects the discs of the leaves it passes, and tests each once with the kernel.

use super::clip::DiscSupport;
use super::{apply_in_segment_order, slot, Crossings, SEGMENT_BLOCK};
use crate::geom::disc::{crosses, Disc};
use crate::photon::RaySet;
use glam::Vec3;
use rayon::prelude::*;

/// Deepest octree accepted (the hard-case limit; 8^20 cells is far beyond any scene).
pub const MAX_DEPTH: u32 = 20;
/// A node with at most this many discs stays a leaf.
const LEAF_DISCS: usize = 4;
/// Relative padding of node boxes in traversal: only adds candidates.
const PAD: f32 = 1.0 / 65536.0;

#[derive(Debug, Clone, Copy)]
struct Node {
    /// Inner node: index of the first of 8 consecutive children. Leaf: first reference.
    first: u32,
    /// Leaf: number of references; `u32::MAX` marks an inner node.
    count: u32,
}

/// An octree over discs.
pub struct Octree {
    nodes: Vec<Node>,
    refs: Vec<u32>,
    root_min: Vec3,
    root_size: f32,
    depth: u32,
    disc_count: usize,
}

/// The depth at which voxels would become smaller than the disc diameter (§4.2):
/// the largest k with side / 2ᵏ ≥ 2d.
pub fn auto_depth(root_side: f32, radius: f32) -> u32 {
    if radius <= 0.0 || root_side <= 2.0 * radius {
        return 0;
    }
    ((root_side / (2.0 * radius)).log2().floor() as u32).min(MAX_DEPTH)
}

fn disc_box(d: &Disc) -> (Vec3, Vec3) {
    let h = d.half_extents();
    (d.centre - h, d.centre + h)
}

impl Octree {
    /// Builds the tree; `max_depth` None means [`auto_depth`].
    pub fn build(discs: &[Disc], max_depth: Option<u32>) -> Octree {
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for d in discs {
            let (a, b) = disc_box(d);
            lo = lo.min(a);
            hi = hi.max(b);
        }
        if discs.is_empty() {
            (lo, hi) = (Vec3::ZERO, Vec3::ONE);
        }
        let side = (hi - lo).max_element().max(f32::MIN_POSITIVE);
        let radius = discs.first().map_or(0.0, |d| d.radius);
        let depth = max_depth
            .unwrap_or_else(|| auto_depth(side, radius))
            .min(MAX_DEPTH);
        let mut tree = Octree {
            nodes: vec![Node { first: 0, count: 0 }],
            refs: Vec::new(),
            root_min: lo,
            root_size: side,
            depth,
            disc_count: discs.len(),
        };
        let all: Vec<u32> = (0..discs.len() as u32).collect();
        tree.split(0, lo, side, 0, all, discs);
        tree
    }

    fn split(
        &mut self,
        node: usize,
        lo: Vec3,
        side: f32,
        level: u32,
        members: Vec<u32>,
        discs: &[Disc],
    ) {
        if level >= self.depth || members.len() <= LEAF_DISCS {
            self.nodes[node] = Node {
                first: self.refs.len() as u32,
                count: members.len() as u32,
            };
            self.refs.extend(members);
            return;
        }
        let first = self.nodes.len();
        self.nodes[node] = Node {
            first: first as u32,
            count: u32::MAX,
        };
        self.nodes
            .extend(std::iter::repeat_n(Node { first: 0, count: 0 }, 8));
        let half = 0.5 * side;
        for child in 0..8 {
            let offset = Vec3::new(
                (child >> 2 & 1) as f32,
                (child >> 1 & 1) as f32,
                (child & 1) as f32,
            ) * half;
            let (clo, chi) = (lo + offset, lo + offset + Vec3::splat(half));
            let inside: Vec<u32> = members
                .iter()
                .copied()
                .filter(|&m| {
                    let (a, b) = disc_box(&discs[m as usize]);
                    a.cmple(chi).all() && b.cmpge(clo).all()
                })
                .collect();
            self.split(first + child, clo, half, level + 1, inside, discs);
        }
    }

    pub fn depth(&self) -> u32 {
        self.depth
    }

    /// Disc references held by the leaves (≥ the disc count; grows with d).
    pub fn references(&self) -> usize {
        self.refs.len()
    }

    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Bytes of nodes and references.
    pub fn memory_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<Node>() + self.refs.len() * 4
    }

    /// Appends to `candidates` the discs of every leaf the segment passes, front to back
    /// (with repeats when a disc sits in several leaves).
    fn collect(&self, origin: Vec3, direction: Vec3, t_end: f32, candidates: &mut Vec<u32>) {
        let inv = direction.recip();
        // Child order front to back: flip the octant bits along negative directions.
        let mask = ((direction.x < 0.0) as usize) << 2
            | ((direction.y < 0.0) as usize) << 1
            | (direction.z < 0.0) as usize;
        let mut stack: Vec<(u32, Vec3, f32)> = vec![(0, self.root_min, self.root_size)];
        while let Some((n, lo, side)) = stack.pop() {
            let pad = PAD * (side + lo.abs().max_element());
            let (box_lo, box_hi) = (lo - Vec3::splat(pad), lo + Vec3::splat(side + pad));
            let (mut enter, mut exit) = (0.0f32, t_end);
            for axis in 0..3 {
                let (o, d) = (origin[axis], direction[axis]);
                if d == 0.0 {
                    // Parallel to this slab: inside it or never.
                    if o < box_lo[axis] || o > box_hi[axis] {
                        exit = f32::NEG_INFINITY;
                    }
                } else {
                    let (t0, t1) = (
                        (box_lo[axis] - o) * inv[axis],
                        (box_hi[axis] - o) * inv[axis],
                    );
                    enter = enter.max(t0.min(t1));
                    exit = exit.min(t0.max(t1));
                }
            }
            if enter > exit {
                continue;
            }
            let node = self.nodes[n as usize];
            if node.count != u32::MAX {
                candidates.extend_from_slice(
                    &self.refs[node.first as usize..(node.first + node.count) as usize],
                );
                continue;
            }
            let half = 0.5 * side;
            // Pushed far to near so that the nearest child is popped first.
            for k in (0..8).rev() {
                let child = k ^ mask;
                let offset = Vec3::new(
                    (child >> 2 & 1) as f32,
                    (child >> 1 & 1) as f32,
                    (child & 1) as f32,
                ) * half;
                stack.push((node.first + child as u32, lo + offset, half));
            }
        }
    }
}

pub fn estimate(
    rays: &RaySet,
    discs: &[Disc],
    tree: &Octree,
    support: &DiscSupport,
    record_pairs: bool,
) -> Crossings {
    assert_eq!(
        discs.len(),
        tree.disc_count,
        "the octree was built over these discs"
    );
    let levels = support.levels();
    let mut out = Crossings::empty(discs.len(), levels, record_pairs);
    let blocks = rays.len().div_ceil(SEGMENT_BLOCK);
    let lists: Vec<(Vec<(u32, u32)>, u64)> = (0..blocks)
        .into_par_iter()
        .map(|b| {
            let range = b * SEGMENT_BLOCK..((b + 1) * SEGMENT_BLOCK).min(rays.len());
            let mut list = Vec::new();
            let mut candidates = Vec::new();
            let mut tests = 0u64;
            for s in range {
                let origin = Vec3::new(rays.origin_x[s], rays.origin_y[s], rays.origin_z[s]);
                let direction = Vec3::new(rays.dir_x[s], rays.dir_y[s], rays.dir_z[s]);
                candidates.clear();
                tree.collect(origin, direction, rays.t_end[s], &mut candidates);
                candidates.sort_unstable();
                candidates.dedup();
                tests += candidates.len() as u64;
                for &d in &candidates {
                    let disc = &discs[d as usize];
                    if !crosses(origin, direction, rays.t_end[s], disc) {
                        continue;
                    }
                    if let Some(ring) = support.ring(d as usize, disc, origin, direction) {
                        list.push((slot(d, ring, levels), s as u32));
                    }
                }
            }
            (list, tests)
        })
        .collect();
    let mut ordered = Vec::with_capacity(lists.len());
    for (list, tests) in lists {
        out.tests += tests;
        ordered.push(list);
    }
    apply_in_segment_order(ordered, rays, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_depth_stops_at_the_disc_diameter() {
        // Side 1, d = 0.01: voxels of 1/32 ≥ 0.02 > 1/64.
        assert_eq!(auto_depth(1.0, 0.01), 5);
        assert_eq!(auto_depth(1.0, 0.6), 0);
        assert_eq!(auto_depth(1.0, 1e-12), MAX_DEPTH);
    }

    #[test]
    fn references_grow_with_the_disc_radius() {
        let discs = |r: f32| -> Vec<Disc> {
            (0..400)
                .map(|i| Disc {
                    centre: Vec3::new((i % 20) as f32, 0.0, (i / 20) as f32) * 0.05,
                    normal: Vec3::Y,
                    radius: r,
                })
                .collect()
        };
        let small = Octree::build(&discs(0.01), Some(6));
        let large = Octree::build(&discs(0.2), Some(6));
        assert!(
            large.references() > 4 * small.references(),
            "{} vs {}",
            large.references(),
            small.references()
        );
    }
}
