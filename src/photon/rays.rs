//! Structure-of-arrays storage of photon ray segments.

use glam::{DVec3, Vec3};

/// One ray segment: the photon leaves `origin` along the unit `direction`, lands at
/// `t_hit` (first scene intersection, where it bounces), and the segment extends to
/// `t_end` (just short of the second intersection along the same line, or the scene's
/// bound; paper §2.1), carrying `power` (W, RGB).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub origin: Vec3,
    pub direction: Vec3,
    pub t_hit: f32,
    pub t_end: f32,
    pub power: Vec3,
    /// Number of bounces before this segment: 0 for the segment leaving the light.
    pub depth: u8,
    /// Whether the photon hit a surface at `t_hit` (false: it left the scene, and
    /// `t_hit == t_end`).
    pub landed: bool,
}

const LANDED_BIT: u8 = 0x80;
/// Bounce depths are stored in 7 bits.
pub const MAX_DEPTH: u8 = 0x7F;

/// Segments in structure-of-arrays form: each field is one contiguous array, which is
/// what the SIMD-friendly estimator loops and the ray file want.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RaySet {
    pub origin_x: Vec<f32>,
    pub origin_y: Vec<f32>,
    pub origin_z: Vec<f32>,
    pub dir_x: Vec<f32>,
    pub dir_y: Vec<f32>,
    pub dir_z: Vec<f32>,
    pub t_hit: Vec<f32>,
    pub t_end: Vec<f32>,
    pub power_r: Vec<f32>,
    pub power_g: Vec<f32>,
    pub power_b: Vec<f32>,
    /// Bit 7: landed; bits 0–6: bounce depth.
    pub flags: Vec<u8>,
}

impl RaySet {
    pub fn len(&self) -> usize {
        self.t_end.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_end.is_empty()
    }

    pub fn push(&mut self, s: &Segment) {
        self.origin_x.push(s.origin.x);
        self.origin_y.push(s.origin.y);
        self.origin_z.push(s.origin.z);
        self.dir_x.push(s.direction.x);
        self.dir_y.push(s.direction.y);
        self.dir_z.push(s.direction.z);
        self.t_hit.push(s.t_hit);
        self.t_end.push(s.t_end);
        self.power_r.push(s.power.x);
        self.power_g.push(s.power.y);
        self.power_b.push(s.power.z);
        self.flags
            .push(s.depth.min(MAX_DEPTH) | if s.landed { LANDED_BIT } else { 0 });
    }

    pub fn get(&self, i: usize) -> Segment {
        Segment {
            origin: Vec3::new(self.origin_x[i], self.origin_y[i], self.origin_z[i]),
            direction: Vec3::new(self.dir_x[i], self.dir_y[i], self.dir_z[i]),
            t_hit: self.t_hit[i],
            t_end: self.t_end[i],
            power: Vec3::new(self.power_r[i], self.power_g[i], self.power_b[i]),
            depth: self.flags[i] & MAX_DEPTH,
            landed: self.flags[i] & LANDED_BIT != 0,
        }
    }

    /// Segments that landed on a surface.
    pub fn landed_count(&self) -> usize {
        self.flags.iter().filter(|&&f| f & LANDED_BIT != 0).count()
    }

    /// Origin of segment `i`.
    #[inline]
    pub fn origin(&self, i: usize) -> Vec3 {
        Vec3::new(self.origin_x[i], self.origin_y[i], self.origin_z[i])
    }

    /// Unit direction of segment `i`.
    #[inline]
    pub fn direction(&self, i: usize) -> Vec3 {
        Vec3::new(self.dir_x[i], self.dir_y[i], self.dir_z[i])
    }

    /// Power of segment `i` (W, RGB).
    #[inline]
    pub fn power(&self, i: usize) -> Vec3 {
        Vec3::new(self.power_r[i], self.power_g[i], self.power_b[i])
    }

    /// Power of segment `i` in f64, as the estimators sum it.
    #[inline]
    pub fn power_f64(&self, i: usize) -> DVec3 {
        DVec3::new(
            f64::from(self.power_r[i]),
            f64::from(self.power_g[i]),
            f64::from(self.power_b[i]),
        )
    }

    pub fn iter(&self) -> impl Iterator<Item = Segment> + '_ {
        (0..self.len()).map(|i| self.get(i))
    }

    /// Appends the segments of `other`, in order.
    pub fn append(&mut self, other: &RaySet) {
        self.origin_x.extend_from_slice(&other.origin_x);
        self.origin_y.extend_from_slice(&other.origin_y);
        self.origin_z.extend_from_slice(&other.origin_z);
        self.dir_x.extend_from_slice(&other.dir_x);
        self.dir_y.extend_from_slice(&other.dir_y);
        self.dir_z.extend_from_slice(&other.dir_z);
        self.t_hit.extend_from_slice(&other.t_hit);
        self.t_end.extend_from_slice(&other.t_end);
        self.power_r.extend_from_slice(&other.power_r);
        self.power_g.extend_from_slice(&other.power_g);
        self.power_b.extend_from_slice(&other.power_b);
        self.flags.extend_from_slice(&other.flags);
    }

    /// Removes every segment, keeping the memory for the next ones.
    pub fn clear(&mut self) {
        self.origin_x.clear();
        self.origin_y.clear();
        self.origin_z.clear();
        self.dir_x.clear();
        self.dir_y.clear();
        self.dir_z.clear();
        self.t_hit.clear();
        self.t_end.clear();
        self.power_r.clear();
        self.power_g.clear();
        self.power_b.clear();
        self.flags.clear();
    }

    pub fn with_capacity(n: usize) -> RaySet {
        RaySet {
            origin_x: Vec::with_capacity(n),
            origin_y: Vec::with_capacity(n),
            origin_z: Vec::with_capacity(n),
            dir_x: Vec::with_capacity(n),
            dir_y: Vec::with_capacity(n),
            dir_z: Vec::with_capacity(n),
            t_hit: Vec::with_capacity(n),
            t_end: Vec::with_capacity(n),
            power_r: Vec::with_capacity(n),
            power_g: Vec::with_capacity(n),
            power_b: Vec::with_capacity(n),
            flags: Vec::with_capacity(n),
        }
    }

    /// Bytes of segment data held (11 f32 arrays and the flags).
    pub fn memory_bytes(&self) -> usize {
        self.len() * BYTES_PER_SEGMENT
    }
}

/// Storage per segment: 11 × f32 + 1 flag byte.
pub const BYTES_PER_SEGMENT: usize = 11 * 4 + 1;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn push_get_round_trip_keeps_flags() {
        let s = Segment {
            origin: Vec3::new(1.0, 2.0, 3.0),
            direction: Vec3::Y,
            t_hit: 0.5,
            t_end: 0.75,
            power: Vec3::new(0.1, 0.2, 0.3),
            depth: 5,
            landed: true,
        };
        let mut set = RaySet::default();
        set.push(&s);
        set.push(&Segment {
            landed: false,
            depth: 0,
            ..s
        });
        assert_eq!(set.get(0), s);
        assert!(!set.get(1).landed);
        assert_eq!(set.memory_bytes(), 2 * 45);
    }
}
