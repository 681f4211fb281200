//! Plain geometry every stage shares: boxes, the scene's bounding sphere, the scale-aware
//! offsets that keep rays off the surface they leave, the ray–disc crossing kernel, and the
//! closed-form irradiance of a uniformly emitting triangle.
//!
//! No dependencies beyond glam, no knowledge of scenes, photons or Embree: this module sits
//! at the bottom so that every layer above can call the same functions.

pub mod disc;
pub mod polygon;

pub use disc::Disc;

use glam::Vec3;

/// Axis-aligned box in f32. An empty box has `min > max` on every axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    pub fn from_points<'a>(points: impl IntoIterator<Item = &'a Vec3>) -> Aabb {
        points.into_iter().fold(Aabb::EMPTY, |b, &p| b.grown(p))
    }

    pub fn grown(self, p: Vec3) -> Aabb {
        Aabb {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.min.cmpgt(self.max).any()
    }

    pub fn centre(&self) -> Vec3 {
        if self.is_empty() {
            Vec3::ZERO
        } else {
            0.5 * (self.min + self.max)
        }
    }

    /// Length of the diagonal; 0 for an empty box.
    pub fn diagonal(&self) -> f32 {
        if self.is_empty() {
            0.0
        } else {
            (self.max - self.min).length()
        }
    }

    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
}

/// Distance along the unit direction `dir` from `origin` to where the ray leaves the sphere
/// (`centre`, `radius`); 0 when the ray never is inside it ahead of the origin.
pub fn sphere_exit(origin: Vec3, dir: Vec3, centre: Vec3, radius: f32) -> f32 {
    // Solved in f64: origins far outside a small sphere would lose the root to cancellation.
    let oc = (origin - centre).as_dvec3();
    let d = dir.as_dvec3();
    let b = oc.dot(d);
    let c = oc.length_squared() - f64::from(radius) * f64::from(radius);
    let discriminant = b * b - c;
    if discriminant < 0.0 {
        return 0.0;
    }
    let far = -b + discriminant.sqrt();
    far.max(0.0) as f32
}

/// Moves a point that lies on a surface off it, to the side `towards` (a unit vector on
/// the side the next ray leaves from, usually the geometric normal or its negation).
///
/// The offset is relative, so it holds at any scene scale: 2^-15 of the point's largest
/// coordinate (about 256 float ulps, the rounding of Embree's hit point), plus 2^-21 of the
/// scene extent for points near the origin, where ulps vanish but the hit point's error
/// (which follows the triangle's vertex coordinates, not the point's) does not. This is
/// the float-relative variant of Wächter & Binder's "fast and robust method for avoiding
/// self-intersection" (Ray Tracing Gems, 2019).
#[inline]
pub fn offset_off_surface(p: Vec3, towards: Vec3, scene_extent: f32) -> Vec3 {
    let magnitude = p.abs().max_element() + scene_extent * (1.0 / 64.0);
    p + towards * (magnitude * (1.0 / 32768.0))
}

/// Unit vectors `(t, b)` completing `n` (unit) to a right-handed orthonormal frame
/// (Duff et al., "Building an orthonormal basis, revisited", 2017).
#[inline]
pub fn orthonormal_basis(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        Vec3::new(b, sign + n.y * n.y * a, -n.y),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_exit_from_centre_is_radius() {
        let t = sphere_exit(Vec3::ZERO, Vec3::X, Vec3::ZERO, 2.0);
        assert!((t - 2.0).abs() < 1e-6);
    }

    #[test]
    fn sphere_exit_from_outside_through_centre() {
        // Origin 10 before the centre, radius 1: leaves at 11.
        let t = sphere_exit(Vec3::new(-10.0, 0.0, 0.0), Vec3::X, Vec3::ZERO, 1.0);
        assert!((t - 11.0).abs() < 1e-5);
        // Pointing away: never inside ahead of the origin.
        assert_eq!(
            sphere_exit(Vec3::new(-10.0, 0.0, 0.0), -Vec3::X, Vec3::ZERO, 1.0),
            0.0
        );
    }

    #[test]
    fn offset_scales_with_the_scene() {
        for scale in [1e-4f32, 1.0, 1e4] {
            let p = Vec3::new(0.3, -0.2, 0.1) * scale;
            let q = offset_off_surface(p, Vec3::Y, scale);
            let relative = (q - p).length() / scale;
            assert!(
                relative > 1e-6 && relative < 1e-4,
                "scale {scale}: {relative}"
            );
        }
    }

    #[test]
    fn basis_is_orthonormal() {
        for n in [
            Vec3::Z,
            -Vec3::Z,
            Vec3::new(0.3, -0.5, 0.8).normalize(),
            Vec3::X,
        ] {
            let (t, b) = orthonormal_basis(n);
            for (u, v) in [(t, b), (t, n), (b, n)] {
                assert!(u.dot(v).abs() < 1e-6);
            }
            assert!((t.cross(b) - n).length() < 1e-5);
        }
    }
}
