//! Where photons start: every light, emissive triangle and the sky, chosen in proportion
//! to its power, and the position and direction each emits from.
//!
//! The sky's photons come from outside the scene: a direction ω uniform over the upper
//! hemisphere, and a point uniform on the disc of radius R (the bounding radius) facing ω,
//! centred R beyond the bounds' centre along ω; the photon travels along −ω. The disc
//! covers the scene seen from ω, and each (ω, point) carries the same share of the sky's
//! flux L·πR²·2π, so every sky photon has equal power.

use super::PhotonRng;
use crate::geom::{offset_off_surface, orthonormal_basis};
use crate::scene::{spot_ramp, CellGrid, LightKind, Scene};
use glam::{DVec3, Vec3};
use std::f32::consts::PI;

/// A source of photons.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Emitter {
    /// Index into `Scene::lights`.
    Light(usize),
    /// An emissive triangle.
    Triangle(u32),
    /// The uniform sky (`Scene::sky`).
    Sky,
}

/// A photon leaving an emitter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EmissionSample {
    pub emitter: Emitter,
    pub origin: Vec3,
    /// Unit direction of travel.
    pub direction: Vec3,
    /// Power the photon carries (W, RGB).
    pub power: Vec3,
}

/// All emitters with their power and the cumulative distribution photons are drawn from.
pub struct EmitterTable {
    emitters: Vec<Emitter>,
    power: Vec<Vec3>,
    /// Where photons leave a triangle with an emissive texture (by texel power); `None`
    /// for lights and uniform emitters.
    grids: Vec<Option<CellGrid>>,
    /// Cumulative selection probability, ending at 1.
    cdf: Vec<f64>,
    total_power: Vec3,
    /// The disc a directional light or the sky emits from: the bounds' centre and
    /// circumscribed radius (computed once here, not per photon).
    centre: Vec3,
    radius: f32,
    /// Per emitter: for a directional light, the frame (t, b) across its direction.
    frames: Vec<(Vec3, Vec3)>,
}

impl EmitterTable {
    /// The table of every emitter with power; a directional light or sky around a scene
    /// of no extent has none (its disc has radius 0) and is left out.
    pub fn new(scene: &Scene) -> EmitterTable {
        let mut emitters = Vec::new();
        let mut power = Vec::new();
        let mut grids = Vec::new();
        for (i, light) in scene.lights.iter().enumerate() {
            let p = scene.light_power(light);
            if p.max_element() > 0.0 {
                emitters.push(Emitter::Light(i));
                power.push(p);
                grids.push(None);
            }
        }
        for t in scene.emissive_triangles() {
            let (p, grid) = scene.triangle_emission(t);
            if p.max_element() > 0.0 {
                emitters.push(Emitter::Triangle(t));
                power.push(p);
                grids.push(grid);
            }
        }
        if scene.sky_power().max_element() > 0.0 {
            emitters.push(Emitter::Sky);
            grids.push(None);
            power.push(scene.sky_power());
        }
        let weights: Vec<f64> = power.iter().map(|p| p.as_dvec3().element_sum()).collect();
        let total: f64 = weights.iter().sum();
        let mut running = 0.0;
        let cdf = weights
            .iter()
            .map(|w| {
                running += w;
                running / total
            })
            .collect();
        let total_power = power.iter().map(|p| p.as_dvec3()).sum::<DVec3>().as_vec3();
        let frames = emitters
            .iter()
            .map(|e| match e {
                Emitter::Light(i) if scene.lights[*i].kind == LightKind::Directional => {
                    orthonormal_basis(scene.lights[*i].direction)
                }
                _ => (Vec3::ZERO, Vec3::ZERO),
            })
            .collect();
        EmitterTable {
            emitters,
            power,
            grids,
            cdf,
            total_power,
            centre: scene.bounds.centre(),
            radius: scene.bounding_radius(),
            frames,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.emitters.is_empty()
    }

    pub fn len(&self) -> usize {
        self.emitters.len()
    }

    /// Total power of all emitters (W, RGB).
    pub fn total_power(&self) -> Vec3 {
        self.total_power
    }

    /// Emitter `k` with its power.
    pub fn emitter(&self, k: usize) -> (Emitter, Vec3) {
        (self.emitters[k], self.power[k])
    }

    /// The emitter at cumulative probability `u` ∈ [0, 1) and its selection probability.
    fn select(&self, u: f64) -> (usize, f64) {
        let k = self
            .cdf
            .partition_point(|&c| c <= u)
            .min(self.cdf.len() - 1);
        let below = if k == 0 { 0.0 } else { self.cdf[k - 1] };
        (k, self.cdf[k] - below)
    }

    /// Photon `index` of `count`. Emitters are chosen by jittered stratification of
    /// (index + ξ)/count over the power CDF, so each emitter receives its share of photons
    /// to within one, while every photon's choice stays unbiased: it carries
    /// Φ_emitter / (count · p_emitter).
    pub fn emit(
        &self,
        scene: &Scene,
        index: u64,
        count: u64,
        rng: &mut PhotonRng,
    ) -> Option<EmissionSample> {
        if self.is_empty() || count == 0 {
            return None;
        }
        let u = (index as f64 + rng.uniform_f64()) / count as f64;
        let (k, probability) = self.select(u.min(1.0 - f64::EPSILON));
        let mut power = (self.power[k].as_dvec3() / (count as f64 * probability)).as_vec3();
        let emitter = self.emitters[k];
        let (origin, direction) = match emitter {
            Emitter::Light(i) => {
                let light = &scene.lights[i];
                match light.kind {
                    LightKind::Point => (light.position, uniform_sphere(rng)),
                    LightKind::Spot {
                        inner_cone,
                        outer_cone,
                    } => (
                        light.position,
                        spot_direction(light.direction, inner_cone, outer_cone, rng),
                    ),
                    LightKind::Directional => {
                        let radius = self.radius;
                        let (t, b) = self.frames[k];
                        let (x, y) = uniform_disc(rng);
                        let centre = self.centre - light.direction * radius;
                        (centre + radius * (x * t + y * b), light.direction)
                    }
                }
            }
            Emitter::Triangle(t) => {
                let [a, b, c] = scene.triangle_vertices(t);
                let (area, normal) = scene.triangle_area_normal(t);
                let p = match &self.grids[k] {
                    None => {
                        let su = rng.uniform().sqrt();
                        let v = rng.uniform();
                        a * (1.0 - su) + b * (su * (1.0 - v)) + c * (su * v)
                    }
                    Some(grid) => {
                        // By texel power: the photon carries π·Le(p)·A per face over its
                        // density, which the texture's cells make nearly constant.
                        let (u, v, density) = grid.sample(rng.uniform(), rng.uniform());
                        let faces = if scene.material_of(t).double_sided {
                            2.0
                        } else {
                            1.0
                        };
                        let emitted = scene.emission_at(t, u, v).as_dvec3()
                            * f64::from(faces * PI * area / density);
                        power = (emitted / (count as f64 * probability)).as_vec3();
                        a * (1.0 - u - v) + b * u + c * v
                    }
                };
                let side = if scene.material_of(t).double_sided && rng.uniform() < 0.5 {
                    -normal
                } else {
                    normal
                };
                let origin = offset_off_surface(p, side, scene.extent());
                (origin, cosine_hemisphere(side, rng))
            }
            Emitter::Sky => {
                let radius = self.radius;
                let towards_sky = upper_hemisphere(rng);
                let (t, b) = orthonormal_basis(towards_sky);
                let (x, y) = uniform_disc(rng);
                let centre = self.centre + towards_sky * radius;
                (centre + radius * (x * t + y * b), -towards_sky)
            }
        };
        Some(EmissionSample {
            emitter,
            origin,
            direction,
            power,
        })
    }
}

/// Uniform point in the unit disc (polar, r = √u).
fn uniform_disc(rng: &mut PhotonRng) -> (f32, f32) {
    let r = rng.uniform().sqrt();
    let phi = 2.0 * PI * rng.uniform();
    (r * phi.cos(), r * phi.sin())
}

/// Uniform unit direction with +Y ≥ 0 (above the horizon).
fn upper_hemisphere(rng: &mut PhotonRng) -> Vec3 {
    let y = rng.uniform();
    let r = (1.0 - y * y).max(0.0).sqrt();
    let phi = 2.0 * PI * rng.uniform();
    Vec3::new(r * phi.cos(), y, r * phi.sin())
}

fn uniform_sphere(rng: &mut PhotonRng) -> Vec3 {
    let z = 1.0 - 2.0 * rng.uniform();
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * rng.uniform();
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Cosine-distributed unit direction about the unit normal `n` (Malley's method).
pub fn cosine_hemisphere(n: Vec3, rng: &mut PhotonRng) -> Vec3 {
    let (x, y) = uniform_disc(rng);
    let z = (1.0 - x * x - y * y).max(0.0).sqrt();
    let (t, b) = orthonormal_basis(n);
    (x * t + y * b + z * n).normalize()
}

/// Direction about `axis` with density exactly proportional to the spot's falloff: full
/// intensity on the inner cap (uniform in cosθ), the quadratic ramp (c − cos outer)² on the
/// band (sampled by inverting its cubic CDF). Every spot photon then carries equal power.
fn spot_direction(axis: Vec3, inner_cone: f32, outer_cone: f32, rng: &mut PhotonRng) -> Vec3 {
    let (cos_outer, ramp) = spot_ramp(inner_cone, outer_cone);
    let cap = (1.0 - cos_outer - ramp).max(0.0);
    let band = ramp / 3.0;
    let cos_theta = if rng.uniform() * (cap + band) < cap {
        1.0 - rng.uniform() * cap
    } else {
        cos_outer + ramp * rng.uniform().cbrt()
    };
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    let phi = 2.0 * PI * rng.uniform();
    let (t, b) = orthonormal_basis(axis);
    (sin_theta * phi.cos() * t + sin_theta * phi.sin() * b + cos_theta * axis).normalize()
}
