//! The point-major inner loop: one disc against a structure-of-arrays run of segments;
//! and the lists those runs are filtered into (the sphere cache's levels, the box tree's
//! nodes).
//! It evaluates the kernel for a block of lanes into a mask (branch-free, so it
//! vectorises), then visits the set lanes in order. The loop is compiled for the widest
//! vector instructions the CPU offers (AVX2 where present, chosen at run time by `pulp`);
//! IEEE arithmetic without fused multiply-adds gives every lane width the same answers.

use crate::geom::disc::{crossing_soa, Disc};
use crate::photon::RaySet;
use glam::Vec3;

/// Borrowed structure-of-arrays segments: the fields the kernel reads.
#[derive(Clone, Copy)]
pub struct SegmentSlices<'a> {
    pub ox: &'a [f32],
    pub oy: &'a [f32],
    pub oz: &'a [f32],
    pub dx: &'a [f32],
    pub dy: &'a [f32],
    pub dz: &'a [f32],
    pub t_end: &'a [f32],
}

impl<'a> SegmentSlices<'a> {
    pub fn of(rays: &'a crate::photon::RaySet) -> SegmentSlices<'a> {
        SegmentSlices {
            ox: &rays.origin_x,
            oy: &rays.origin_y,
            oz: &rays.origin_z,
            dx: &rays.dir_x,
            dy: &rays.dir_y,
            dz: &rays.dir_z,
            t_end: &rays.t_end,
        }
    }

    pub fn len(&self) -> usize {
        self.t_end.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_end.is_empty()
    }
}

const LANES: usize = 512;

/// Calls `hit(i, p, r2)` for every segment `i` crossing `disc`, in increasing order, with
/// the crossing point relative to the centre and its squared distance (the kernel's own
/// values, as [`crate::geom::disc::meeting`] gives them). The crossing lanes are gathered
/// without branches before any call, so a run of lanes costs no mispredicted jumps.
pub fn scan_crossings(s: &SegmentSlices, disc: &Disc, hit: impl FnMut(usize, [f32; 3], f32)) {
    pulp::Arch::new().dispatch(
        #[inline(always)]
        || scan_crossing_lanes(s, disc, hit),
    )
}

#[inline(always)]
fn scan_crossing_lanes(s: &SegmentSlices, disc: &Disc, mut hit: impl FnMut(usize, [f32; 3], f32)) {
    let n = s.len();
    let mut mask = [0u8; LANES];
    let mut points = [[0f32; 4]; LANES];
    let mut crossing = [0u32; LANES];
    let mut base = 0;
    while base < n {
        let m = (n - base).min(LANES);
        let end = base + m;
        let (ox, oy, oz) = (&s.ox[base..end], &s.oy[base..end], &s.oz[base..end]);
        let (dx, dy, dz, te) = (
            &s.dx[base..end],
            &s.dy[base..end],
            &s.dz[base..end],
            &s.t_end[base..end],
        );
        let (lanes, lane_points) = (&mut mask[..m], &mut points[..m]);
        for j in 0..m {
            let (c, p, r2) = crossing_soa(ox[j], oy[j], oz[j], dx[j], dy[j], dz[j], te[j], disc);
            lanes[j] = c as u8;
            lane_points[j] = [p[0], p[1], p[2], r2];
        }
        let mut found = 0;
        for (j, &c) in lanes.iter().enumerate() {
            crossing[found] = j as u32;
            found += usize::from(c);
        }
        for &j in &crossing[..found] {
            let [x, y, z, r2] = points[j as usize];
            hit(base + j as usize, [x, y, z], r2);
        }
        base = end;
    }
}

/// Segments held by a filter, as structure of arrays: the kernel's fields, and each
/// segment's index in its batch (increasing) and power, so that a crossing reads both from
/// the list instead of from the batch.
#[derive(Default)]
pub struct HeldSegments {
    ox: Vec<f32>,
    oy: Vec<f32>,
    oz: Vec<f32>,
    dx: Vec<f32>,
    dy: Vec<f32>,
    dz: Vec<f32>,
    t_end: Vec<f32>,
    pub index: Vec<u32>,
    pub power: Vec<Vec3>,
}

/// Where a filter's segments come from: a batch, or a list filtered from one.
#[derive(Clone, Copy)]
pub enum Source<'a> {
    Batch(&'a RaySet),
    Held(&'a HeldSegments),
}

impl Source<'_> {
    pub fn len(&self) -> usize {
        match self {
            Source::Batch(rays) => rays.len(),
            Source::Held(held) => held.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn slices(&self) -> SegmentSlices<'_> {
        match self {
            Source::Batch(rays) => SegmentSlices::of(rays),
            Source::Held(held) => held.slices(),
        }
    }
}

impl HeldSegments {
    pub fn slices(&self) -> SegmentSlices<'_> {
        SegmentSlices {
            ox: &self.ox,
            oy: &self.oy,
            oz: &self.oz,
            dx: &self.dx,
            dy: &self.dy,
            dz: &self.dz,
            t_end: &self.t_end,
        }
    }

    pub fn len(&self) -> usize {
        self.index.len()
    }

    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// Replaces the held segments by those of `source` that `keeps` (given a segment's
    /// origin, direction and t_end), in order; returns how many were tested.
    /// `keeps` must be branch-free arithmetic, so that the test loop vectorises; it is
    /// compiled for the widest vector instructions present, as [`scan`] is.
    pub fn keep_from<F>(&mut self, source: Source, keeps: F) -> u64
    where
        F: Fn(f32, f32, f32, f32, f32, f32, f32) -> bool,
    {
        pulp::Arch::new().dispatch(
            #[inline(always)]
            || self.keep_lanes(source, &keeps),
        )
    }

    #[inline(always)]
    fn keep_lanes<F>(&mut self, source: Source, keeps: &F) -> u64
    where
        F: Fn(f32, f32, f32, f32, f32, f32, f32) -> bool,
    {
        for v in [
            &mut self.ox,
            &mut self.oy,
            &mut self.oz,
            &mut self.dx,
            &mut self.dy,
            &mut self.dz,
            &mut self.t_end,
        ] {
            v.clear();
        }
        self.index.clear();
        self.power.clear();
        let parent = source.slices();
        let mut keep = [0u8; LANES];
        let mut kept_lanes = [0u32; LANES];
        let n = parent.len();
        let mut base = 0;
        while base < n {
            let end = (base + LANES).min(n);
            let m = end - base;
            let (ox, oy, oz) = (
                &parent.ox[base..end],
                &parent.oy[base..end],
                &parent.oz[base..end],
            );
            let (dx, dy, dz, te) = (
                &parent.dx[base..end],
                &parent.dy[base..end],
                &parent.dz[base..end],
                &parent.t_end[base..end],
            );
            let lanes = &mut keep[..m];
            for j in 0..m {
                lanes[j] = keeps(ox[j], oy[j], oz[j], dx[j], dy[j], dz[j], te[j]) as u8;
            }
            // The kept lanes first, then each array extended from them in one pass: a
            // push per field and segment checks capacity nine times a segment.
            let mut kept = 0;
            for (j, &k) in lanes.iter().enumerate() {
                kept_lanes[kept] = (base + j) as u32;
                kept += usize::from(k);
            }
            let kept = &kept_lanes[..kept];
            for (to, from) in [
                (&mut self.ox, parent.ox),
                (&mut self.oy, parent.oy),
                (&mut self.oz, parent.oz),
                (&mut self.dx, parent.dx),
                (&mut self.dy, parent.dy),
                (&mut self.dz, parent.dz),
                (&mut self.t_end, parent.t_end),
            ] {
                to.extend(kept.iter().map(|&i| from[i as usize]));
            }
            match source {
                Source::Held(held) => {
                    self.index
                        .extend(kept.iter().map(|&i| held.index[i as usize]));
                    self.power
                        .extend(kept.iter().map(|&i| held.power[i as usize]));
                }
                Source::Batch(rays) => {
                    self.index.extend_from_slice(kept);
                    self.power
                        .extend(kept.iter().map(|&i| rays.power(i as usize)));
                }
            }
            base = end;
        }
        n as u64
    }
}

/// Calls `hit(i)` for every segment `i` crossing `disc`, in increasing order.
pub fn scan(s: &SegmentSlices, disc: &Disc, hit: impl FnMut(usize)) {
    pulp::Arch::new().dispatch(
        #[inline(always)]
        || scan_lanes(s, disc, hit),
    )
}

#[inline(always)]
fn scan_lanes(s: &SegmentSlices, disc: &Disc, mut hit: impl FnMut(usize)) {
    let n = s.len();
    let mut mask = [0u8; LANES];
    let mut base = 0;
    while base < n {
        let m = (n - base).min(LANES);
        let end = base + m;
        let (ox, oy, oz) = (&s.ox[base..end], &s.oy[base..end], &s.oz[base..end]);
        let (dx, dy, dz, te) = (
            &s.dx[base..end],
            &s.dy[base..end],
            &s.dz[base..end],
            &s.t_end[base..end],
        );
        let lanes = &mut mask[..m];
        let mut any = 0u8;
        for j in 0..m {
            let c = crossing_soa(ox[j], oy[j], oz[j], dx[j], dy[j], dz[j], te[j], disc).0 as u8;
            lanes[j] = c;
            any |= c;
        }
        if any != 0 {
            for (j, &c) in lanes.iter().enumerate() {
                if c != 0 {
                    hit(base + j);
                }
            }
        }
        base = end;
    }
}
