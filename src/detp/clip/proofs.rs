//! Proofs that spare the clipping its rays: from the triangles near a disc (one point
//! query of the triangle BVH), which of the rays [`super`] would cast have an answer no
//! Embree kernel could give otherwise — a sector ray that can meet no triangle, a probe
//! that surely meets an opaque one or surely meets none. Every answer here is the ray's,
//! so the supports are the same bits with or without the proofs; what cannot be proven
//! is left to a ray.
//!
//! The geometry: a ray meets a triangle only where its projection on the disc's tangent
//! plane meets the triangle's projection (projection is linear), and only at heights
//! along the normal that both span. Each test keeps a margin of [`MISS_MARGIN`] of the
//! coordinates' magnitude, the triangle's size and the disc's radius, tens of times the
//! rounding of Embree's f32 triangle test, so that a triangle the proof sets apart is one
//! no kernel reports; a hit is proven only well inside an opaque triangle
//! ([`PROOF_EDGE_MARGIN`]). This module reads triangles
//! and materials and asks the BVH for the triangles near a point; it decides nothing
//! about supports.

use super::SURFACE_DROP;
use crate::embree::TriangleScene;
use crate::geom::disc::Disc;
use crate::scene::{AlphaMode, Scene};
use glam::{DVec2, DVec3, Vec3};
use std::cell::Cell;
use std::f64::consts::{PI, TAU};

/// Margin of the proofs that a ray misses a triangle, relative to the coordinates'
/// magnitude plus the triangle's longest edge and the disc's radius: about 30 f32 ulps
/// of the largest of them (Embree's test is off by a few).
const MISS_MARGIN: f64 = 2e-6;
/// How far from the lifted centre any clipping ray reaches, in disc radii: the raised
/// ray runs to √2·d; the probes, 1.031·d, plus twice the lift.
const QUERY_REACH: f32 = std::f32::consts::SQRT_2 * 1.001;
/// The most triangles a disc's proofs consider: where more lie within reach (a leaf in a
/// tree's crown), most rays meet one and would be cast anyway, and the proofs would cost
/// more than they save, so the point query stops and every ray is cast.
const MOST_NEAR: usize = 64;
/// Radians a sector ray's f32 direction may turn from its sector's middle (its angle,
/// cosine, sine and normalisation each round by an f32 ulp): far above what they do.
const DIRECTION_SLACK: f64 = 1e-6;
/// Relative slack on how far along the plane and how high a sector ray reaches.
const REACH_SLACK: f64 = 1e-5;

/// A triangle near a disc, in the disc's frame.
struct Near {
    /// Corners projected on the tangent plane, relative to the lifted centre (m).
    flat: [DVec2; 3],
    /// Box of `flat` (m).
    flat_min: DVec2,
    flat_max: DVec2,
    /// Lowest and highest corner above the lifted centre along the normal (m).
    low: f64,
    high: f64,
    /// What a proof of a miss keeps from it (m).
    margin: f64,
}

/// An opaque triangle less than 60° from the tangent plane, as the probes see it: its
/// projected edges and its height over the plane, with the margins of a proven hit.
struct Floor {
    /// Per edge, the inward unit normal `u` and offset `c` in the plane: u·p − c is how
    /// far inside that edge the foot p is (m).
    edges: [(DVec2, f64); 3],
    /// Height of the triangle's plane over the foot p: `base` + `slope`·p (m).
    base: f64,
    slope: DVec2,
    /// How far inside every edge, and within the probe's range, a proven hit lies (m).
    inside: f64,
    within: f64,
}

impl Floor {
    /// The floor of the triangle `flat` (projected corners) at `heights`, with `scale` the
    /// coordinates' magnitude plus its size and the longest probe; `None` when it is
    /// degenerate or steeper than 60° to the plane (`cosine`, of its normal to the disc's).
    fn of(flat: &[DVec2; 3], heights: &[f64; 3], cosine: f64, scale: f64) -> Option<Floor> {
        let (a, b) = (flat[1] - flat[0], flat[2] - flat[0]);
        let area = a.perp_dot(b);
        if cosine.is_nan() || cosine.abs() < 0.5 || area == 0.0 || !area.is_finite() {
            return None;
        }
        let edges = [0, 1, 2].map(|i| {
            let (from, to) = (flat[i], flat[(i + 1) % 3]);
            // Turned inwards whichever the winding.
            let normal = (to - from).perp().normalize() * area.signum();
            (normal, normal.dot(from))
        });
        let (dh1, dh2) = (heights[1] - heights[0], heights[2] - heights[0]);
        let slope = DVec2::new(dh1 * b.y - dh2 * a.y, dh2 * a.x - dh1 * b.x) / area;
        Some(Floor {
            edges,
            base: heights[0] - slope.dot(flat[0]),
            slope,
            inside: PROOF_EDGE_MARGIN * scale,
            within: PROOF_DISTANCE_MARGIN * scale,
        })
    }

    /// Whether every probe a disc of `radius` could cast from its centre lifted by `lift`
    /// surely meets it: at every distance `at` ≤ d along any direction of the plane, from
    /// the lifted plane, `2·lift + SURFACE_DROP·at` long. The foot stays within d of the
    /// centre and the drop to the plane within |slope|·at of the centre's, so the edges'
    /// distances and both ends of the range (each linear in `at`) are checked at 0 and d,
    /// with twice the margins for the f32 rounding of the probes' starts.
    fn under_disc(&self, radius: f64, lift: f64) -> bool {
        let reach = radius * (1.0 + REACH_SLACK);
        let tilt = self.slope.length() * reach;
        let centre_drop = -self.base;
        let within = 2.0 * self.within;
        self.edges
            .iter()
            .all(|&(_, offset)| -offset >= reach + 2.0 * self.inside)
            && centre_drop - tilt >= within
            && centre_drop <= 2.0 * lift - within
            && centre_drop + tilt <= 2.0 * lift + f64::from(SURFACE_DROP) * radius - within
    }

    /// Whether the probe from the foot `foot` at `height`, `length` long, surely meets it.
    fn holds(&self, foot: DVec2, height: f64, length: f64) -> bool {
        let drop = height - (self.base + self.slope.dot(foot));
        self.edges
            .iter()
            .all(|&(normal, offset)| normal.dot(foot) - offset >= self.inside)
            && drop >= self.within
            && drop <= length - self.within
    }
}

/// The triangles around one disc's lifted centre, ready to answer its clipping rays.
pub(super) struct Neighbourhood {
    origin: Vec3,
    frame: (DVec3, DVec3, DVec3),
    radius: f64,
    /// The point query's answer, kept to reuse its buffer.
    ids: Vec<u32>,
    near: Vec<Near>,
    /// The opaque ones less than 60° from the plane, where probes are proven to hit.
    floors: Vec<Floor>,
    /// The point query named every triangle within reach: without that no miss is
    /// proven, and `near` holds only the triangle under the centre.
    complete: bool,
    /// Rays cast to gather them.
    rays_cast: u64,
    /// One floor surely holds every probe of every sector: the disc lies well inside it.
    floor_under_disc: bool,
    /// The triangle that proved the last probe, which the next tries first.
    last_floor: Cell<usize>,
}

impl Neighbourhood {
    /// An empty neighbourhood, whose buffers [`Neighbourhood::gather`] fills and reuses
    /// disc after disc.
    pub(super) fn empty() -> Neighbourhood {
        Neighbourhood {
            origin: Vec3::ZERO,
            frame: (DVec3::X, DVec3::Y, DVec3::Z),
            radius: 0.0,
            ids: Vec::new(),
            near: Vec::new(),
            floors: Vec::new(),
            complete: false,
            rays_cast: 0,
            floor_under_disc: false,
            last_floor: Cell::new(0),
        }
    }

    /// Becomes the triangles of `scene` (through `bvh`) within every clipping ray's reach
    /// of `origin`, the lifted centre of `disc`, in the frame `(t, b)` the rays are cast in.
    pub(super) fn gather(
        &mut self,
        scene: &Scene,
        bvh: &TriangleScene,
        disc: &Disc,
        origin: Vec3,
        frame: (Vec3, Vec3),
    ) {
        let lift = (origin - disc.centre).length();
        let magnitude = origin.abs().max_element();
        // Padded for the f32 rounding of Embree's box distances.
        let reach = (disc.radius * QUERY_REACH + 2.0 * lift) * (1.0 + 1e-4) + 1e-5 * magnitude;
        let complete = bvh.triangles_near(origin, reach, MOST_NEAR, &mut self.ids);
        if !complete {
            // Hits need no completeness: the triangle under the centre still proves the
            // probes over it, for one ray.
            self.ids.clear();
            self.ids
                .extend(home_triangle(bvh, origin, disc.normal, lift));
        }
        let o = origin.as_dvec3();
        let (t, b, n) = (
            frame.0.as_dvec3(),
            frame.1.as_dvec3(),
            disc.normal.as_dvec3(),
        );
        let radius = f64::from(disc.radius);
        let longest_probe = 2.0 * f64::from(lift) + f64::from(SURFACE_DROP) * radius;
        let floors = &mut self.floors;
        floors.clear();
        // The query tests boxes of the BVH: a triangle whose own box lies beyond every
        // ray's reach is met by none.
        let beyond = |corners: &[Vec3; 3]| {
            let (low, high) = (
                corners[0].min(corners[1]).min(corners[2]),
                corners[0].max(corners[1]).max(corners[2]),
            );
            let gap = (low - origin).max(origin - high).max(Vec3::ZERO);
            gap.length() > reach * 1.001
        };
        self.near.clear();
        self.near.extend(
            self.ids
                .iter()
                .filter_map(|&id| {
                    let corners = scene.triangle_vertices(id);
                    (!beyond(&corners)).then_some((id, corners))
                })
                .map(|(id, corners)| {
                    let relative = corners.map(|c| c.as_dvec3() - o);
                    let flat = relative.map(|r| DVec2::new(r.dot(t), r.dot(b)));
                    let heights = relative.map(|r| r.dot(n));
                    let longest = (0..3)
                        .map(|i| (relative[i] - relative[(i + 1) % 3]).length())
                        .fold(0.0, f64::max);
                    let magnitude = f64::from(
                        corners
                            .iter()
                            .map(|c| c.abs().max_element())
                            .fold(magnitude, f32::max),
                    );
                    if scene.material_of(id).alpha_mode == AlphaMode::Opaque {
                        let normal = (relative[1] - relative[0]).cross(relative[2] - relative[0]);
                        let cosine = normal.dot(n) / normal.length();
                        let scale = magnitude + longest + longest_probe;
                        floors.extend(Floor::of(&flat, &heights, cosine, scale));
                    }
                    Near {
                        flat,
                        flat_min: flat[0].min(flat[1]).min(flat[2]),
                        flat_max: flat[0].max(flat[1]).max(flat[2]),
                        low: heights[0].min(heights[1]).min(heights[2]),
                        high: heights[0].max(heights[1]).max(heights[2]),
                        margin: MISS_MARGIN * (magnitude + longest + 1.5 * radius),
                    }
                }),
        );
        let lift = f64::from(lift);
        self.floor_under_disc = floors.iter().any(|floor| floor.under_disc(radius, lift));
        self.origin = origin;
        self.frame = (t, b, n);
        self.radius = radius;
        self.complete = complete;
        self.rays_cast = u64::from(!complete);
        self.last_floor.set(0);
    }

    /// Rays cast to find the triangles.
    pub(super) fn rays_cast(&self) -> u64 {
        self.rays_cast
    }

    /// Per sector of `k`: whether its in-plane or raised ray may meet a triangle. False
    /// proves that both meet none (the sector is free to d), true proves nothing.
    pub(super) fn sectors_reached(&self, k: usize, reached: &mut Vec<bool>) {
        reached.clear();
        reached.resize(k, !self.complete);
        if !self.complete {
            return;
        }
        // Both rays stay within d of the centre along the plane, and the raised one,
        // at 45°, rises as far as it goes.
        let extent = self.radius * (1.0 + REACH_SLACK);
        let width = TAU / k as f64;
        for near in &self.near {
            let m = near.margin;
            // Below the lifted plane (the disc's own surface, flat or convex) or above
            // the raised rays' reach.
            if near.high < -m || near.low > extent + m {
                continue;
            }
            let distance = distance_to_triangle(DVec2::ZERO, &near.flat);
            if distance > extent + m {
                continue;
            }
            if distance < 10.0 * m {
                reached.fill(true);
                return;
            }
            // The triangle, apart from the centre, lies within the arc of its corners'
            // directions, less than π wide; padded by the angle its margin subtends.
            let first = angle_of(near.flat[0]);
            let (mut from, mut to) = (0.0f64, 0.0f64);
            for corner in &near.flat[1..] {
                let turn = wrapped(angle_of(*corner) - first);
                from = from.min(turn);
                to = to.max(turn);
            }
            let pad = 1.01 * (m / distance).asin() + DIRECTION_SLACK;
            let (from, to) = (from - pad, to + pad);
            for (sector, reach) in reached.iter_mut().enumerate() {
                let turn = wrapped(-PI + (sector as f64 + 0.5) * width - first);
                if [turn - TAU, turn, turn + TAU]
                    .iter()
                    .any(|&a| a >= from && a <= to)
                {
                    *reach = true;
                }
            }
        }
    }

    /// Whether one floor surely holds every probe of every sector out to d: the disc
    /// lies well inside it.
    pub(super) fn surface_under_disc(&self) -> bool {
        self.floor_under_disc
    }

    /// Whether every probe of the sector along `along` (unit, in the plane) from `first`
    /// to `last` along it, each `2·lift + SURFACE_DROP·at` long, surely finds the surface:
    /// both ends' probes surely meet the same floor. Between them, the foot stays inside
    /// (the triangle is convex) and the drop to the plane and the probe's length change
    /// linearly, so every probe between does too.
    pub(super) fn surface_under(&self, along: Vec3, first: f32, last: f32, lift: f32) -> bool {
        if self.floor_under_disc && f64::from(last) <= self.radius {
            return true;
        }
        let ends = [first, last].map(|at| {
            let (foot, height) = self.foot(self.origin + along * at);
            (foot, height, f64::from(2.0 * lift + SURFACE_DROP * at))
        });
        self.some_floor(|floor| {
            ends.iter()
                .all(|&(foot, height, length)| floor.holds(foot, height, length))
        })
    }

    /// The answer of the probe ray `start + t·down`, 0 ≤ t ≤ `length` (`down` the disc's
    /// −normal), where it is proven: `Some(true)` when it surely meets an opaque triangle,
    /// `Some(false)` when it surely meets none; `None`: cast it.
    pub(super) fn probe(&self, start: Vec3, length: f32) -> Option<bool> {
        let (foot, height) = self.foot(start);
        let length = f64::from(length);
        if self.some_floor(|floor| floor.holds(foot, height, length)) {
            return Some(true);
        }
        if !self.complete {
            return None;
        }
        let bottom = height - length;
        self.near
            .iter()
            .all(|near| {
                let m = near.margin;
                foot.cmplt(near.flat_min - m).any()
                    || foot.cmpgt(near.flat_max + m).any()
                    || near.low > height + m
                    || near.high < bottom - m
                    || distance_to_triangle(foot, &near.flat) > m
            })
            .then_some(false)
    }

    /// Where the probe from `start` stands in the frame: its foot on the plane and its
    /// height over the lifted centre (m).
    fn foot(&self, start: Vec3) -> (DVec2, f64) {
        let (t, b, n) = self.frame;
        let p = (start - self.origin).as_dvec3();
        (DVec2::new(p.dot(t), p.dot(b)), p.dot(n))
    }

    /// Whether some floor passes `test`, trying the one that passed last first (the
    /// probes of a disc mostly land on one or two), and remembering which did.
    fn some_floor(&self, test: impl Fn(&Floor) -> bool) -> bool {
        let last = self.last_floor.get().min(self.floors.len());
        let passed = (last..self.floors.len())
            .chain(0..last)
            .find(|&index| test(&self.floors[index]));
        if let Some(index) = passed {
            self.last_floor.set(index);
        }
        passed.is_some()
    }
}

/// The triangle straight under the lifted centre `origin`, within twice the lift.
fn home_triangle(bvh: &TriangleScene, origin: Vec3, normal: Vec3, lift: f32) -> Option<u32> {
    bvh.intersect(origin, -normal, 0.0, 2.0 * lift)
        .map(|hit| hit.triangle)
}

/// The direction of `p` in (−π, π].
fn angle_of(p: DVec2) -> f64 {
    p.y.atan2(p.x)
}

/// `a` turned into (−π, π].
fn wrapped(a: f64) -> f64 {
    let a = a.rem_euclid(TAU);
    if a > PI {
        a - TAU
    } else {
        a
    }
}

/// Distance from `p` to the triangle `corners` in the plane: 0 inside, and for a
/// triangle seen edge on, the distance to its edges.
fn distance_to_triangle(p: DVec2, corners: &[DVec2; 3]) -> f64 {
    let side = |a: DVec2, b: DVec2| (b - a).perp_dot(p - a);
    let sides = [0, 1, 2].map(|i| side(corners[i], corners[(i + 1) % 3]));
    let negative = sides.iter().any(|&s| s < 0.0);
    let positive = sides.iter().any(|&s| s > 0.0);
    if !(negative && positive) {
        return 0.0;
    }
    (0..3)
        .map(|i| distance_to_segment(p, corners[i], corners[(i + 1) % 3]))
        .fold(f64::INFINITY, f64::min)
}

fn distance_to_segment(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let edge = b - a;
    let along = edge.length_squared();
    let share = if along > 0.0 {
        ((p - a).dot(edge) / along).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + edge * share)).length()
}

/// Relative margins of a proven hit ([`Floor::holds`]): inside every edge by
/// [`PROOF_EDGE_MARGIN`] of the coordinates' magnitude, the triangle's size and the longest
/// probe, and within the probe's range by [`PROOF_DISTANCE_MARGIN`] of the same — a hundred
/// times the rounding of Embree's f32 triangle test (about 10⁻⁷ of the coordinates it
/// subtracts), so that no kernel can answer otherwise. Distances from the edges are taken
/// on the tangent plane, where they are never longer than on the triangle.
const PROOF_EDGE_MARGIN: f64 = 1e-5;
const PROOF_DISTANCE_MARGIN: f64 = 1e-6;
