//! One path's estimate of the irradiance at a point: the cosine-sampled path with
//! next-event estimation at each vertex, and, at each vertex x, a second way to find the
//! surface point y that relays a punctual light to x — drawn from the light as it emits —
//! combined with the path's own next vertex by multiple importance sampling.
//!
//! Why the second way: with a light 1 cm under a board, most of the light the board sends
//! on leaves a hot spot of a few cm², which a cosine-sampled direction from a wall finds
//! once in thousands of paths, each find weighing thousands of times the mean. Drawn from
//! the light, y lands in the hot spot as often as the light shines there. Each technique's
//! share of the two-segment path x → y → light goes by the power heuristic on their
//! densities at y in area measure, so the sum stays unbiased.
//!
//! The sky (`Scene::sky`) is found by the path's own cosine-distributed directions: one
//! that leaves the scene above the horizon sees the sky's radiance L, and the estimator of
//! the irradiance from it under the density cosθ/π is π·L, times the path's throughput.
//! No next-event estimation samples the sky, so nothing counts it twice.
//!
//! It uses the scene model, the Embree triangle scene and the scale-aware surface offset;
//! no estimator code, and not the photon tracer's sampling.

use super::emission::{direction_pdf, sample_direction};
use crate::embree::TriangleScene;
use crate::geom::offset_off_surface;
use crate::photon::PhotonRng;
use crate::scene::{Light, LightKind, Scene};
use glam::Vec3;
use std::f32::consts::PI;

/// Emissive triangles with an area CDF for next-event sampling.
struct AreaLights {
    triangles: Vec<u32>,
    cdf: Vec<f64>,
    total_area: f64,
}

impl AreaLights {
    fn new(scene: &Scene) -> AreaLights {
        let mut triangles = Vec::new();
        let mut cdf = Vec::new();
        let mut total = 0.0;
        for t in scene.emissive_triangles() {
            if scene.material_of(t).is_emissive() {
                total += f64::from(scene.triangle_area_normal(t).0);
                triangles.push(t);
                cdf.push(total);
            }
        }
        AreaLights {
            triangles,
            cdf,
            total_area: total,
        }
    }
}

/// A path vertex: its position and the unit normal on the side the path is on.
#[derive(Clone, Copy)]
struct Vertex {
    position: Vec3,
    facing: Vec3,
}

pub(super) struct PathTracer<'a> {
    scene: &'a Scene,
    bvh: &'a TriangleScene,
    area: AreaLights,
    extent: f32,
}

/// Cosine-distributed direction about unit `n` (the unit disc's polar map, lifted).
fn cosine_direction(n: Vec3, rng: &mut PhotonRng) -> Vec3 {
    let (u1, u2) = (rng.uniform(), rng.uniform());
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let helper = if n.x.abs() > 0.9 { Vec3::Y } else { Vec3::X };
    let t = n.cross(helper).normalize();
    let b = n.cross(t);
    (t * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u1).max(0.0).sqrt()).normalize()
}

fn is_punctual(light: &Light) -> bool {
    matches!(light.kind, LightKind::Point | LightKind::Spot { .. })
}

/// The power-heuristic weight of the cosine-sampled technique for the path x → y → `light`,
/// y on a surface of unit normal `y_normal` (either side). Both densities are of y in area
/// measure: the cosine lobe at x, cos θₓ/π · |cos θ_y|/r², and the light's emission,
/// pdf(ω) · |cos θ_y|/d²; the light-sampled technique's weight is one minus this. Both
/// techniques call this with the same points, so the two weights of one y add up to 1.
fn cosine_weight(x: Vertex, y: Vec3, y_normal: Vec3, light: &Light) -> f64 {
    let to_y = (y - x.position).as_dvec3();
    let from_light = (y - light.position).as_dvec3();
    let (r2, d2) = (to_y.length_squared(), from_light.length_squared());
    if r2 <= 0.0 || d2 <= 0.0 {
        return 1.0;
    }
    let n_y = y_normal.as_dvec3();
    let cosine = (x.facing.as_dvec3().dot(to_y) / r2.sqrt()).max(0.0) / std::f64::consts::PI
        * n_y.dot(to_y).abs()
        / (r2 * r2.sqrt());
    let w = (from_light / d2.sqrt()).as_vec3();
    let emission =
        f64::from(direction_pdf(light, w)) * n_y.dot(from_light).abs() / (d2 * d2.sqrt());
    let (a, b) = (cosine * cosine, emission * emission);
    if a + b > 0.0 {
        a / (a + b)
    } else {
        1.0
    }
}

impl PathTracer<'_> {
    pub(super) fn new<'a>(scene: &'a Scene, bvh: &'a TriangleScene) -> PathTracer<'a> {
        PathTracer {
            scene,
            bvh,
            area: AreaLights::new(scene),
            extent: scene.extent(),
        }
    }

    /// Whether nothing blocks the way from `from` (already off its surface) along `dir` for
    /// `distance` (short of the target by a relative margin).
    fn visible(&self, from: Vec3, dir: Vec3, distance: f32) -> bool {
        self.bvh
            .intersect(from, dir, 0.0, distance * (1.0 - 1e-4))
            .is_none()
    }

    /// Direct irradiance at vertex `x`. When `x` was reached by a cosine-sampled direction
    /// from `previous`, each punctual light's term carries that technique's MIS weight.
    fn direct(&self, x: Vertex, previous: Option<Vertex>, rng: &mut PhotonRng) -> Vec3 {
        let n = x.facing;
        let origin = offset_off_surface(x.position, n, self.extent);
        let mut e = Vec3::ZERO;
        for light in &self.scene.lights {
            match light.kind {
                LightKind::Directional => {
                    let to_light = -light.direction;
                    let cos = n.dot(to_light);
                    if cos > 0.0
                        && self
                            .bvh
                            .intersect(origin, to_light, 0.0, f32::INFINITY)
                            .is_none()
                    {
                        e += light.intensity * cos;
                    }
                }
                LightKind::Point | LightKind::Spot { .. } => {
                    let d = light.position - origin;
                    let r2 = d.length_squared();
                    if r2 <= 0.0 {
                        continue;
                    }
                    let r = r2.sqrt();
                    let to_light = d / r;
                    let cos = n.dot(to_light);
                    let falloff = light.angular_falloff(light.direction.dot(-to_light));
                    if cos > 0.0 && falloff > 0.0 && self.visible(origin, to_light, r) {
                        let weight =
                            previous.map_or(1.0, |p| cosine_weight(p, x.position, n, light) as f32);
                        e += light.intensity * (weight * falloff * cos / r2);
                    }
                }
            }
        }
        if self.area.total_area > 0.0 {
            e += self.area_light(origin, n, rng);
        }
        e
    }

    /// One area sample of the emissive triangles' irradiance at `origin` (off its surface)
    /// on the side of unit `n`.
    fn area_light(&self, origin: Vec3, n: Vec3, rng: &mut PhotonRng) -> Vec3 {
        let u = rng.uniform_f64() * self.area.total_area;
        let k = self
            .area
            .cdf
            .partition_point(|&c| c <= u)
            .min(self.area.cdf.len() - 1);
        let t = self.area.triangles[k];
        let [a, b, c] = self.scene.triangle_vertices(t);
        let (_, light_normal) = self.scene.triangle_area_normal(t);
        let su = rng.uniform().sqrt();
        let v = rng.uniform();
        let y = a * (1.0 - su) + b * (su * (1.0 - v)) + c * (su * v);
        let d = y - origin;
        let r2 = d.length_squared();
        if r2 <= 0.0 {
            return Vec3::ZERO;
        }
        let r = r2.sqrt();
        let w = d / r;
        let cos_x = n.dot(w);
        let material = self.scene.material_of(t);
        let cos_y = -light_normal.dot(w);
        let cos_y = if material.double_sided {
            cos_y.abs()
        } else {
            cos_y
        };
        if cos_x > 0.0 && cos_y > 0.0 && self.visible(origin, w, r) {
            // Le·cos·cos/r² over the area pdf 1/A_total.
            self.scene.emission_at(t, su * (1.0 - v), su * v)
                * (cos_x * cos_y / r2 * self.area.total_area as f32)
        } else {
            Vec3::ZERO
        }
    }

    /// The light-sampled technique at `x`: per punctual light, a direction drawn as the
    /// light emits finds y, which relays ρ/π · I·f/pdf · cos θₓ cos θ_y/r² to x when x sees
    /// it, weighted by one minus `cosine_weight`. No ray to the light is needed: y is the
    /// light's first hit.
    fn relayed(&self, x: Vertex, rng: &mut PhotonRng) -> Vec3 {
        let origin = offset_off_surface(x.position, x.facing, self.extent);
        let mut e = Vec3::ZERO;
        for light in self.scene.lights.iter().filter(|l| is_punctual(l)) {
            let Some((w, ratio)) = sample_direction(light, rng) else {
                continue;
            };
            let Some(hit) = self.bvh.intersect(light.position, w, 0.0, f32::INFINITY) else {
                continue;
            };
            let albedo = self.scene.albedo_at(hit.triangle, hit.u, hit.v);
            if albedo.max_element() <= 0.0 {
                continue;
            }
            let y = light.position + hit.t * w;
            let ng = hit.normal.normalize();
            let lit_side = if ng.dot(w) < 0.0 { ng } else { -ng };
            let d = y - origin;
            let r2 = d.length_squared();
            if r2 <= 0.0 {
                continue;
            }
            let r = r2.sqrt();
            let to_y = d / r;
            let (cos_x, cos_y) = (x.facing.dot(to_y), -lit_side.dot(to_y));
            if cos_x > 0.0 && cos_y > 0.0 && self.visible(origin, to_y, r) {
                let weight = 1.0 - cosine_weight(x, y, lit_side, light) as f32;
                e += albedo * light.intensity * (weight * ratio / PI * cos_x * cos_y / r2);
            }
        }
        e
    }

    /// One path's estimate of E at `p` with unit normal `n`.
    pub(super) fn sample(&self, p: Vec3, n: Vec3, rng: &mut PhotonRng, max_depth: u32) -> Vec3 {
        let mut x = Vertex {
            position: p,
            facing: n,
        };
        let mut total = self.direct(x, None, rng);
        let mut beta = Vec3::ONE;
        for _ in 0..max_depth {
            total += beta * self.relayed(x, rng);
            let dir = cosine_direction(x.facing, rng);
            let origin = offset_off_surface(x.position, x.facing, self.extent);
            let Some(hit) = self.bvh.intersect(origin, dir, 0.0, f32::INFINITY) else {
                if let Some(sky) = &self.scene.sky {
                    total += beta * (PI * sky.radiance_towards(dir));
                }
                break;
            };
            let albedo = self.scene.albedo_at(hit.triangle, hit.u, hit.v);
            let survival = albedo.max_element().min(1.0);
            if survival <= 0.0 || rng.uniform() >= survival {
                break;
            }
            beta *= albedo / survival;
            let ng = hit.normal.normalize();
            let next = Vertex {
                position: origin + hit.t * dir,
                facing: if ng.dot(dir) < 0.0 { ng } else { -ng },
            };
            total += beta * self.direct(next, Some(x), rng);
            x = next;
        }
        total
    }
}
