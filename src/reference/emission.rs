//! Directions from a punctual light drawn as it emits: uniform over the sphere for a point
//! light, by the cone falloff for a spot; the reference's own sampling, apart from the
//! photon tracer's (the truth must not inherit the estimators' mistakes).

use crate::geom::orthonormal_basis;
use crate::photon::PhotonRng;
use crate::scene::{spot_ramp, Light, LightKind};
use glam::Vec3;
use std::f32::consts::PI;

/// Where a light's falloff f(cos θ) is non-zero, split at the end of the spot's ramp: f =
/// ((cos θ − cos outer)/ramp)² on [cos outer, cos outer + band], 1 above it up to cos θ = 1.
struct Cone {
    cos_outer: f32,
    ramp: f32,
    /// Width in cos θ of the ramp that lies inside the sphere (a spot narrower than its
    /// guard ramp ends at cos θ = 1 before the falloff reaches 1).
    band: f32,
    /// ∫ f d(cos θ) over the ramp and over the plateau.
    ramp_weight: f32,
    plateau: f32,
}

impl Cone {
    fn of(inner_cone: f32, outer_cone: f32) -> Cone {
        let (cos_outer, ramp) = spot_ramp(inner_cone, outer_cone);
        let band = ramp.min(1.0 - cos_outer).max(0.0);
        Cone {
            cos_outer,
            ramp,
            band,
            ramp_weight: band * band * band / (3.0 * ramp * ramp),
            plateau: (1.0 - cos_outer - ramp).max(0.0),
        }
    }

    /// ∫ f dω / 2π.
    fn weight(&self) -> f32 {
        self.ramp_weight + self.plateau
    }
}

/// The solid-angle density of `sample_direction` at unit `direction` from the light:
/// falloff/∫falloff dω (1/4π for a point light); 0 outside a spot's cone and for
/// directional lights, which have no position to emit from.
pub fn direction_pdf(light: &Light, direction: Vec3) -> f32 {
    match light.kind {
        LightKind::Point => 1.0 / (4.0 * PI),
        LightKind::Spot {
            inner_cone,
            outer_cone,
        } => {
            let cone = Cone::of(inner_cone, outer_cone);
            let falloff = light.angular_falloff(light.direction.dot(direction));
            if cone.weight() > 0.0 {
                falloff / (2.0 * PI * cone.weight())
            } else {
                0.0
            }
        }
        LightKind::Directional => 0.0,
    }
}

/// A unit direction from punctual `light` with density `direction_pdf`, and the ratio
/// falloff/pdf that its intensity is carried with (4π for a point light, 2π∫f d(cos θ) for
/// a spot: constant, since the density follows the falloff exactly).
pub fn sample_direction(light: &Light, rng: &mut PhotonRng) -> Option<(Vec3, f32)> {
    let (u1, u2) = (rng.uniform(), rng.uniform());
    let (cos_theta, axis, ratio) = match light.kind {
        LightKind::Point => (1.0 - 2.0 * u1, Vec3::Y, 4.0 * PI),
        LightKind::Spot {
            inner_cone,
            outer_cone,
        } => {
            let cone = Cone::of(inner_cone, outer_cone);
            let total = cone.weight();
            if total <= 0.0 {
                return None;
            }
            // Pick ramp or plateau by their weights, then invert each part's CDF: (·)³ on
            // the ramp, uniform on the plateau. u1 is reused, rescaled, within the part.
            let split = cone.ramp_weight / total;
            let cos_theta = if u1 < split {
                cone.cos_outer + cone.band * (u1 / split).cbrt()
            } else {
                let v = (u1 - split) / (1.0 - split);
                cone.cos_outer + cone.ramp + v * cone.plateau
            };
            (cos_theta.min(1.0), light.direction, 2.0 * PI * total)
        }
        LightKind::Directional => return None,
    };
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    let phi = 2.0 * PI * u2;
    let (t, b) = orthonormal_basis(axis);
    let direction =
        (t * (sin_theta * phi.cos()) + b * (sin_theta * phi.sin()) + axis * cos_theta).normalize();
    Some((direction, ratio))
}
