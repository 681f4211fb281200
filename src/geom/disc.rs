//! The ray–disc crossing kernel: the one function every DETP method calls, so that "the
//! same solution" is a property of the code (identical crossing sets, not merely close
//! irradiance).
//!
//! A segment `origin + t·direction`, t ∈ [0, t_end], crosses a disc (centre c, unit normal
//! n, radius d) when
//!
//! 1. it arrives from the front: dot(direction, n) < −ε, with ε = 2⁻²⁰. Directions within
//!    ε of the disc's plane (a grazing angle under about 10⁻⁶ rad) are treated as not
//!    crossing: their crossing point is ill-conditioned, and the projected disc area they
//!    see is below 10⁻⁶ of πd², far below any estimator's noise;
//! 2. it meets the plane within its extent: 0 ≤ t ≤ t_end, both ends inclusive, with
//!    t = −dot(origin − c, n) / dot(direction, n);
//! 3. the meeting point lies in the disc: |origin − c + t·direction|² ≤ d².
//!
//! Everything is computed relative to the disc's centre (so a segment starting far away
//! loses no precision in the in-disc test beyond the rounding of `origin − c`), in f32,
//! branch-free, so that a loop over structure-of-arrays segments vectorises, and without
//! fused multiply-adds (Rust never contracts), so a vector lane gives bit for bit the
//! scalar answer.

use glam::Vec3;

/// Cosine below which a direction counts as parallel to the disc's plane.
pub const PARALLEL_EPSILON: f32 = 1.0 / 1_048_576.0;

/// A disc in the tangent plane of an irradiance point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    pub centre: Vec3,
    /// Unit normal: the side segments must arrive from.
    pub normal: Vec3,
    pub radius: f32,
}

impl Disc {
    /// Half extents of the disc's axis-aligned box: d·√(1 − n_i²) per axis.
    pub fn half_extents(&self) -> Vec3 {
        let n2 = self.normal * self.normal;
        self.radius * (Vec3::ONE - n2).max(Vec3::ZERO).sqrt()
    }
}

/// Where the segment's line meets the disc's plane: `(cosine, t, p)` with cosine =
/// dot(direction, n), t the parameter along the segment and p the meeting point relative
/// to the centre. The kernel and the clipped-support test both take the point from here,
/// so they see the same bits.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn plane_meeting(
    ox: f32,
    oy: f32,
    oz: f32,
    dx: f32,
    dy: f32,
    dz: f32,
    disc: &Disc,
) -> (f32, f32, [f32; 3]) {
    let (cx, cy, cz) = (ox - disc.centre.x, oy - disc.centre.y, oz - disc.centre.z);
    let (nx, ny, nz) = (disc.normal.x, disc.normal.y, disc.normal.z);
    let cosine = dx * nx + dy * ny + dz * nz;
    let height = cx * nx + cy * ny + cz * nz;
    let t = height / -cosine;
    (cosine, t, [cx + t * dx, cy + t * dy, cz + t * dz])
}

/// Whether the segment crosses the disc (see the module documentation), with the meeting
/// point relative to the centre and its squared distance from it (the values [`meeting`]
/// gives), from one evaluation. Scalar inputs so that structure-of-arrays loops can call
/// it lane by lane.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn crossing_soa(
    ox: f32,
    oy: f32,
    oz: f32,
    dx: f32,
    dy: f32,
    dz: f32,
    t_end: f32,
    disc: &Disc,
) -> (bool, [f32; 3], f32) {
    let (cosine, t, p) = plane_meeting(ox, oy, oz, dx, dy, dz, disc);
    let r2 = squared_length(p);
    (decides(cosine, t, t_end, r2, disc.radius), p, r2)
}

/// The kernel's three conditions on [`plane_meeting`]'s cosine and t and the point's
/// squared distance `r2` from the centre. Non-short-circuit `&`: no branches, so loops
/// over lanes vectorise.
#[inline(always)]
fn decides(cosine: f32, t: f32, t_end: f32, r2: f32, radius: f32) -> bool {
    (cosine < -PARALLEL_EPSILON) & (t >= 0.0) & (t <= t_end) & (r2 <= radius * radius)
}

/// |p|², summed x, y, z: the one order every caller uses.
#[inline(always)]
fn squared_length(p: [f32; 3]) -> f32 {
    p[0] * p[0] + p[1] * p[1] + p[2] * p[2]
}

/// [`plane_meeting`] for vector arguments, with the point's squared distance from the
/// centre: `(cosine, t, p, |p|²)`.
#[inline(always)]
pub fn meeting(origin: Vec3, direction: Vec3, disc: &Disc) -> (f32, f32, [f32; 3], f32) {
    let (cosine, t, p) = plane_meeting(
        origin.x,
        origin.y,
        origin.z,
        direction.x,
        direction.y,
        direction.z,
        disc,
    );
    (cosine, t, p, squared_length(p))
}

/// Where the segment crosses the disc, when it does: the crossing point relative to the
/// centre and its squared distance from it — [`crosses`]'s decision and
/// [`plane_meeting`]'s point from one evaluation, the same bits as each.
#[inline(always)]
pub fn crossing(origin: Vec3, direction: Vec3, t_end: f32, disc: &Disc) -> Option<([f32; 3], f32)> {
    let (cosine, t, p, r2) = meeting(origin, direction, disc);
    decides(cosine, t, t_end, r2, disc.radius).then_some((p, r2))
}

/// [`crossing_soa`]'s decision for vector arguments.
#[inline(always)]
pub fn crosses(origin: Vec3, direction: Vec3, t_end: f32, disc: &Disc) -> bool {
    crossing_soa(
        origin.x,
        origin.y,
        origin.z,
        direction.x,
        direction.y,
        direction.z,
        t_end,
        disc,
    )
    .0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::photon::PhotonRng;
    use glam::DVec3;

    /// The same rule in f64, returning also how far the decision is from flipping (the
    /// smallest relative margin of the three tests).
    fn reference(o: DVec3, d: DVec3, t_end: f64, c: DVec3, n: DVec3, r: f64) -> (bool, f64) {
        let rel = o - c;
        let cosine = d.dot(n);
        let height = rel.dot(n);
        let t = height / -cosine;
        let p = rel + t * d;
        let eps = f64::from(PARALLEL_EPSILON);
        let scale = rel.length().max(r);
        let margins = [
            (-eps - cosine).abs(),
            (t.abs() * cosine.abs()) / scale,
            ((t_end - t).abs() * cosine.abs()) / scale,
            (r * r - p.length_squared()).abs() / (r * r),
        ];
        let crossing = cosine < -eps && t >= 0.0 && t <= t_end && p.length_squared() <= r * r;
        (
            crossing,
            margins.iter().cloned().fold(f64::INFINITY, f64::min),
        )
    }

    fn disc() -> Disc {
        Disc {
            centre: Vec3::new(1.0, 2.0, 3.0),
            normal: Vec3::Y,
            radius: 0.5,
        }
    }

    #[test]
    fn agrees_with_f64_wherever_the_decision_is_not_within_rounding() {
        let mut rng = PhotonRng::for_photon(77, 0);
        let mut u = || rng.uniform() * 2.0 - 1.0;
        let mut decided = 0;
        for _ in 0..200_000 {
            let c = Vec3::new(u(), u(), u()) * 10.0;
            let n = Vec3::new(u(), u(), u()).normalize_or(Vec3::Z);
            let r = 0.01 + (u() + 1.0);
            let o = c + Vec3::new(u(), u(), u()) * 4.0;
            let dir = Vec3::new(u(), u(), u()).normalize_or(Vec3::X);
            let t_end = (u() + 1.0) * 5.0;
            let disc = Disc {
                centre: c,
                normal: n,
                radius: r,
            };
            let (want, margin) = reference(
                o.as_dvec3(),
                dir.as_dvec3(),
                f64::from(t_end),
                c.as_dvec3(),
                n.as_dvec3(),
                f64::from(r),
            );
            // f32 rounding of the inputs and the arithmetic moves a decision by ~1e-6
            // relative; beyond 1e-4 the two must agree.
            if margin > 1e-4 {
                assert_eq!(
                    crosses(o, dir, t_end, &disc),
                    want,
                    "o {o} dir {dir} t_end {t_end} disc {disc:?}"
                );
                decided += 1;
            }
        }
        assert!(decided > 190_000);
    }

    #[test]
    fn front_side_rule_and_grazing_directions() {
        let d = disc();
        let above = d.centre + Vec3::new(0.1, 1.0, 0.0);
        assert!(
            crosses(above, Vec3::NEG_Y, 2.0, &d),
            "arrives from the front"
        );
        let below = d.centre + Vec3::new(0.1, -1.0, 0.0);
        assert!(!crosses(below, Vec3::Y, 2.0, &d), "arrives from the back");
        // Within ε of the plane: not a crossing, however long the segment.
        let grazing = Vec3::new(1.0, -1e-7, 0.0).normalize();
        assert!(!crosses(
            d.centre + Vec3::new(-0.2, 1e-8, 0.0),
            grazing,
            1e3,
            &d
        ));
        // Just steeper than ε from a point just above the plane: a crossing.
        let steep = Vec3::new(1.0, -1e-5, 0.0).normalize();
        assert!(crosses(
            d.centre + Vec3::new(-0.2, 1e-6, 0.0),
            steep,
            1.0,
            &d
        ));
        // Exactly parallel (cosine 0): never, and no NaN leaks into a yes.
        assert!(!crosses(d.centre + Vec3::Y, Vec3::X, 10.0, &d));
        assert!(!crosses(d.centre, Vec3::X, 10.0, &d));
    }

    #[test]
    fn segment_ends_and_origins_on_the_plane() {
        let d = disc();
        // Ending exactly on the plane counts (t = t_end inclusive).
        let o = d.centre + Vec3::new(0.0, 0.75, 0.0);
        assert!(crosses(o, Vec3::NEG_Y, 0.75, &d));
        assert!(!crosses(o, Vec3::NEG_Y, 0.7499, &d));
        // Starting exactly on the plane counts going in from the front (t = 0 inclusive);
        // a segment leaving the plane forwards (through the back) does not.
        let on = d.centre + Vec3::new(0.2, 0.0, 0.1);
        assert!(crosses(on, Vec3::new(0.3, -1.0, 0.0).normalize(), 1.0, &d));
        assert!(!crosses(on, Vec3::new(0.3, 1.0, 0.0).normalize(), 1.0, &d));
        // The rim: inside by a hair, outside by a hair.
        assert!(crosses(
            d.centre + Vec3::new(0.4999, 1.0, 0.0),
            Vec3::NEG_Y,
            2.0,
            &d
        ));
        assert!(!crosses(
            d.centre + Vec3::new(0.5001, 1.0, 0.0),
            Vec3::NEG_Y,
            2.0,
            &d
        ));
        // Zero-length segment above the plane: nothing.
        assert!(!crosses(o, Vec3::NEG_Y, 0.0, &d));
    }

    #[test]
    fn far_origins_keep_their_precision_relative_to_the_centre() {
        // A disc 1e5 from the origin (where f32 steps are 0.0078), a segment from 1e4
        // away: the in-disc decision resolves those steps, 3 % of the radius.
        let d = Disc {
            centre: Vec3::new(1e5, 0.0, 0.0),
            normal: Vec3::Y,
            radius: 1.0,
        };
        for (x, want) in [(0.97f32, true), (1.03, false)] {
            let target = d.centre + Vec3::new(x, 0.0, 0.0);
            let origin = target + Vec3::new(0.0, 1e4, 0.0);
            assert_eq!(crosses(origin, Vec3::NEG_Y, 2e4, &d), want, "x {x}");
        }
    }

    #[test]
    fn box_of_a_disc() {
        let d = Disc {
            centre: Vec3::ZERO,
            normal: Vec3::Z,
            radius: 2.0,
        };
        assert_eq!(d.half_extents(), Vec3::new(2.0, 2.0, 0.0));
        let tilted = Disc {
            normal: Vec3::new(1.0, 0.0, 1.0).normalize(),
            ..d
        };
        let h = tilted.half_extents();
        assert!((h.x - 2f32.sqrt()).abs() < 1e-5 && (h.y - 2.0).abs() < 1e-6);
    }
}
