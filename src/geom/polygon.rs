//! The irradiance a uniformly emitting triangle gives a point, in closed form: Lambert's
//! polygon formula after clipping the triangle to the point's upper half-space. Pure
//! geometry in f64; it knows nothing of scenes, rays or occlusion.

use glam::DVec3;

/// ∫ cosθₓ·cosθᵧ / r² dA over the part of the triangle `corners` above the tangent plane
/// of the point `p` with unit normal `n` (sr: the irradiance per unit radiance of an
/// unoccluded Lambertian emitter seen from its emitting side), by Lambert's formula
/// ½·Σ Θⱼ·(n·γ̂ⱼ) over the clipped polygon's edges (Θⱼ the angle an edge subtends at p, γ̂ⱼ
/// the unit normal of the plane through p and the edge).
///
/// The caller checks that `p` is on the emitting side of the triangle's plane: cosθᵧ has
/// one sign over a planar emitter, so the formula's magnitude is the integral.
pub fn triangle_irradiance_factor(p: DVec3, n: DVec3, corners: [DVec3; 3]) -> f64 {
    let above = clip_above([corners[0] - p, corners[1] - p, corners[2] - p], n);
    let k = above.len;
    if k < 3 {
        return 0.0;
    }
    let mut sum = 0.0;
    for j in 0..k {
        let (a, b) = (above.points[j], above.points[(j + 1) % k]);
        let (la, lb) = (a.length(), b.length());
        if la == 0.0 || lb == 0.0 {
            continue;
        }
        let cross = a.cross(b);
        let sine = cross.length();
        if sine == 0.0 {
            continue;
        }
        // The angle from atan2 of the sine and cosine, accurate for short edges too.
        let angle = sine.atan2(a.dot(b));
        sum += angle * n.dot(cross) / sine;
    }
    0.5 * sum.abs()
}

/// A convex polygon of at most four corners (a triangle cut by one plane).
struct Clipped {
    points: [DVec3; 4],
    len: usize,
}

/// The triangle (corners relative to the point) cut to the half-space n·x ≥ 0.
fn clip_above(corners: [DVec3; 3], n: DVec3) -> Clipped {
    let mut out = Clipped {
        points: [DVec3::ZERO; 4],
        len: 0,
    };
    let mut push = |x: DVec3| {
        if out.len < 4 {
            out.points[out.len] = x;
            out.len += 1;
        }
    };
    for j in 0..3 {
        let (a, b) = (corners[j], corners[(j + 1) % 3]);
        let (ha, hb) = (n.dot(a), n.dot(b));
        if ha >= 0.0 {
            push(a);
        }
        if (ha >= 0.0) != (hb >= 0.0) {
            push(a + (b - a) * (ha / (ha - hb)));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn factor_of_square(p: DVec3, n: DVec3, corners: [DVec3; 4]) -> f64 {
        triangle_irradiance_factor(p, n, [corners[0], corners[1], corners[2]])
            + triangle_irradiance_factor(p, n, [corners[0], corners[2], corners[3]])
    }

    fn square_at_height(h: f64, half: f64) -> [DVec3; 4] {
        [
            DVec3::new(-half, h, -half),
            DVec3::new(half, h, -half),
            DVec3::new(half, h, half),
            DVec3::new(-half, h, half),
        ]
    }

    #[test]
    fn a_square_filling_the_sky_gives_pi() {
        // A square 10⁴ times wider than its height covers all but a sliver of the
        // hemisphere: πL·(1 − O(h/s)).
        let got = factor_of_square(DVec3::ZERO, DVec3::Y, square_at_height(1.0, 1e4));
        assert!((got / PI - 1.0).abs() < 1e-3, "{got}");
    }

    #[test]
    fn a_small_far_triangle_is_its_area_times_the_cosines_over_r_squared() {
        let p = DVec3::ZERO;
        let n = DVec3::new(0.0, 1.0, 0.0);
        let centre = DVec3::new(3.0, 4.0, 0.0);
        let s = 1e-3;
        let corners = [
            centre,
            centre + DVec3::new(s, 0.0, 0.0),
            centre + DVec3::new(0.0, 0.0, s),
        ];
        let r2 = centre.length_squared();
        let w = centre / r2.sqrt();
        // The triangle lies in a y = 4 plane facing down: cosθᵧ = w·y.
        let expected = 0.5 * s * s * n.dot(w) * w.y / r2;
        let got = triangle_irradiance_factor(p, n, corners);
        assert!(
            (got / expected - 1.0).abs() < 1e-3,
            "{got} against {expected}"
        );
    }

    #[test]
    fn a_square_over_the_point_has_the_textbook_form_factor() {
        // A parallel square of side a centred over the point at height h is four corner
        // rectangles a/2 × a/2, each of the textbook form factor F = (1/2π)·[X/√(1+X²)·
        // atan(Y/√(1+X²)) + Y/√(1+Y²)·atan(X/√(1+Y²))] with X = Y = a/(2h); the factor is
        // π·ΣF.
        let (a, h) = (1.0, 0.7);
        let x: f64 = a / (2.0 * h);
        let corner =
            (x / (1.0 + x * x).sqrt() * (x / (1.0 + x * x).sqrt()).atan()) * 2.0 / (2.0 * PI);
        let expected = PI * 4.0 * corner;
        let got = factor_of_square(DVec3::ZERO, DVec3::Y, square_at_height(h, a / 2.0));
        assert!(
            (got / expected - 1.0).abs() < 1e-9,
            "{got} against {expected}"
        );
    }

    #[test]
    fn the_part_below_the_tangent_plane_counts_nothing() {
        // A vertical square straddling the tangent plane: exactly its upper half counts,
        // and with the normal reversed, the lower half.
        let wall = [
            DVec3::new(-1.0, -1.0, 2.0),
            DVec3::new(1.0, -1.0, 2.0),
            DVec3::new(1.0, 1.0, 2.0),
            DVec3::new(-1.0, 1.0, 2.0),
        ];
        let upper = [
            DVec3::new(-1.0, 0.0, 2.0),
            DVec3::new(1.0, 0.0, 2.0),
            DVec3::new(1.0, 1.0, 2.0),
            DVec3::new(-1.0, 1.0, 2.0),
        ];
        let whole = factor_of_square(DVec3::ZERO, DVec3::Y, wall);
        let half = factor_of_square(DVec3::ZERO, DVec3::Y, upper);
        assert!(half > 0.0);
        assert!(
            (whole - half).abs() < 1e-12 * half,
            "{whole} against {half}"
        );
        let below = factor_of_square(DVec3::ZERO, DVec3::NEG_Y, wall);
        assert!((below - half).abs() < 1e-12 * half, "symmetric: {below}");
        // Entirely below: nothing.
        let low = wall.map(|c| c - DVec3::new(0.0, 2.0, 0.0));
        assert_eq!(factor_of_square(DVec3::ZERO, DVec3::Y, low), 0.0);
    }
}
