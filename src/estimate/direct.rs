//! Direct light at points by shadow rays (next-event estimation), the part of the
//! irradiance that DETP leaves to exact light sampling when `--direct shadow-rays`.
//!
//! Point, spot (with the KHR falloff) and directional lights are exact: one occlusion
//! query each. Emissive triangles are sampled: in rounds of [`ROUND`] samples, each round
//! a Latin hypercube over (emitter by power and first area coordinate, second area
//! coordinate), so both are stratified; a point's estimate is the mean of its rounds, its
//! standard error their spread. Where every emitter is uniform and there are few
//! ([`CLOSED_FORM_EMITTERS`]), their unoccluded irradiance is computed in closed form
//! ([`crate::geom::polygon`]) and the samples estimate only the share of it that is
//! visible (`VisibleShare`, a ratio estimator): a point that sees the emitters whole,
//! or whose tangent plane cuts them, is then exact, and only penumbrae take many samples.
//! The sky (`Scene::sky`) is sampled in the same rounds:
//! [`ROUND`] cosine-distributed directions about the normal, on a Latin hypercube of the
//! disc they are lifted from, each one occlusion ray; a direction above the horizon that
//! nothing blocks adds π·L (the estimator of ∫ L·cosθ·V dω under the density cosθ/π).
//! `Auto` takes rounds until the relative standard error is below [`AUTO_RELATIVE_ERROR`]
//! (at least [`AUTO_MIN_ROUNDS`], at most [`AUTO_MAX_ROUNDS`]); `Within` the same to
//! another target (a strided picture's interpolated samples); a fixed count takes that
//! many samples.
//!
//! Randomness is keyed by (seed, point index): the result does not depend on the thread
//! count. This module uses the scene model, the triangle BVH and `geom` (the surface
//! offset, the closed-form triangle irradiance); it shares nothing with the photon tracer
//! or the DETP methods.

use super::partial::Shard;
use crate::embree::TriangleScene;
use crate::geom::{offset_off_surface, orthonormal_basis, polygon};
use crate::photon::PhotonRng;
use crate::scene::{LightKind, Scene, Sky};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::f32::consts::PI;

/// Samples per round: of the emissive triangles, and as many sky directions.
pub const ROUND: u32 = 8;
/// Relative standard error `Auto` stops at.
pub const AUTO_RELATIVE_ERROR: f64 = 0.005;
/// Rounds `Auto` always takes: the spread of fewer rounds is too uncertain to stop on
/// (stopping when it happens to be small would understate the error).
pub const AUTO_MIN_ROUNDS: u32 = 16;
/// Rounds `Within` takes before it may stop where the closed form holds: there the error
/// bar is floored by the visible share's binomial error and, where every sample agreed,
/// by C/n, so a small spread by chance cannot stop a point early, and a wholly lit point
/// stops as soon as n reaches 1/target. The spread alone (textured emitters, the sky)
/// keeps [`AUTO_MIN_ROUNDS`].
const WITHIN_MIN_CLOSED_ROUNDS: u32 = 4;
/// Rounds `Auto` takes at most (1024 samples).
pub const AUTO_MAX_ROUNDS: u32 = 128;

/// How many samples of the emissive triangles (and of the sky, in the same rounds) each
/// point gets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DirectSamples {
    /// Until the relative standard error is below 0.5 % (128 to 1024 samples).
    Auto,
    /// As `Auto`, until the relative standard error is below this share instead: for
    /// points whose other light is itself only a few per cent accurate (a strided
    /// picture's interpolated pixels).
    Within(f64),
    /// This many, rounded up to whole rounds of 8, and at least two rounds (so that their
    /// spread gives a standard error).
    Fixed(u32),
}

/// Direct irradiance per point (W/m², RGB) with its standard error.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DirectLight {
    pub irradiance: Vec<DVec3>,
    pub standard_error: Vec<DVec3>,
    /// Occlusion queries made.
    pub shadow_rays: u64,
    /// Samples of the emissive triangles and of the sky taken, over all points.
    pub area_samples: u64,
}

/// An emissive triangle as its samples need it, computed once rather than per sample.
struct Emitter {
    triangle: u32,
    corners: [Vec3; 3],
    area: f32,
    /// Unit geometric normal (from the winding).
    normal: Vec3,
    double_sided: bool,
    /// Emitted radiance where it is the same over the whole triangle (no emissive
    /// texture).
    uniform: Option<Vec3>,
}

/// Emissive triangles with a power CDF.
struct AreaEmitters {
    emitters: Vec<Emitter>,
    /// Cumulative power weight (W, summed over RGB), ending at `total`.
    cdf: Vec<f64>,
    total: f64,
    /// Every emitter is uniform and there are at most [`CLOSED_FORM_EMITTERS`]: the
    /// unoccluded irradiance is computed in closed form at each point and the samples
    /// estimate only the share of it that is visible.
    closed_form: bool,
}

impl AreaEmitters {
    fn new(scene: &Scene) -> AreaEmitters {
        let mut emitters = Vec::new();
        let mut cdf = Vec::new();
        let mut total = 0.0;
        for t in scene.emissive_triangles() {
            let weight = scene.triangle_emitted_power(t).as_dvec3().element_sum();
            if weight > 0.0 {
                total += weight;
                let (area, normal) = scene.triangle_area_normal(t);
                let material = scene.material_of(t);
                emitters.push(Emitter {
                    triangle: t,
                    corners: scene.triangle_vertices(t),
                    area,
                    normal,
                    double_sided: material.double_sided,
                    uniform: material
                        .emissive_texture
                        .is_none()
                        .then_some(material.emission),
                });
                cdf.push(total);
            }
        }
        let closed_form =
            emitters.len() <= CLOSED_FORM_EMITTERS && emitters.iter().all(|e| e.uniform.is_some());
        AreaEmitters {
            emitters,
            cdf,
            total,
            closed_form,
        }
    }

    /// The irradiance at `p` (unit normal `n`) the emitters would give if nothing stood
    /// between (W/m², RGB): Σ Le·∫cosθₓcosθᵧ/r² dA over each one's part above the tangent
    /// plane, seen from its emitting side. Only for uniform emitters. A point within `lift`
    /// (its offset off its surface) of an emitter's plane lies on it, where every cosθᵧ
    /// is 0 (Lambert's formula would give π there instead, its limit from above).
    fn unoccluded(&self, p: Vec3, n: Vec3, lift: f32) -> DVec3 {
        let (p64, n64) = (p.as_dvec3(), n.as_dvec3());
        self.emitters
            .iter()
            .filter(|e| {
                let height = e.normal.dot(p - e.corners[0]);
                height.abs() > lift && (e.double_sided || height > 0.0)
            })
            .map(|e| {
                let corners = e.corners.map(Vec3::as_dvec3);
                let factor = polygon::triangle_irradiance_factor(p64, n64, corners);
                e.uniform.unwrap_or(Vec3::ZERO).as_dvec3() * factor
            })
            .sum()
    }

    fn is_empty(&self) -> bool {
        self.emitters.is_empty()
    }

    /// The emitter at `u` ∈ [0, 1) of the CDF, its selection probability, and where `u`
    /// falls within its share (∈ [0, 1)), which becomes an area coordinate.
    fn select(&self, u: f64) -> (&Emitter, f64, f32) {
        let x = u * self.total;
        let k = self
            .cdf
            .partition_point(|&c| c <= x)
            .min(self.cdf.len() - 1);
        let below = if k == 0 { 0.0 } else { self.cdf[k - 1] };
        let weight = self.cdf[k] - below;
        let within = ((x - below) / weight).clamp(0.0, 1.0 - f64::EPSILON) as f32;
        (&self.emitters[k], weight / self.total, within)
    }
}

struct Sampler<'a> {
    scene: &'a Scene,
    bvh: &'a TriangleScene,
    area: AreaEmitters,
    sky: Option<Sky>,
    extent: f32,
    /// Some surface covers partly (alpha BLEND): a shadow ray's answer is random, so the
    /// punctual lights are sampled in the rounds too instead of once.
    partial_coverage: bool,
}

/// At most this many emissive triangles are integrated in closed form at every point (a
/// few hundred nanoseconds each); scenes with more sample them plainly.
pub const CLOSED_FORM_EMITTERS: usize = 32;

/// Shadow rays stop this much (relative) short of the light, so the emitter's own
/// triangle never occludes it.
const SHORT_OF_LIGHT: f32 = 1.0 / 4096.0;

impl Sampler<'_> {
    /// Irradiance from the punctual and directional lights at `p` on the side of unit
    /// `n`, with shadow rays from `origin` (p lifted off its surface) carrying `tag`;
    /// counts the rays.
    fn punctual(&self, p: Vec3, origin: Vec3, n: Vec3, tag: u32, rays: &mut u64) -> Vec3 {
        let mut e = Vec3::ZERO;
        for light in &self.scene.lights {
            match light.kind {
                LightKind::Directional => {
                    let to_light = -light.direction;
                    let cos = n.dot(to_light);
                    if cos > 0.0 {
                        *rays += 1;
                        if !self
                            .bvh
                            .occluded_tagged(origin, to_light, 0.0, f32::INFINITY, tag)
                        {
                            e += light.intensity * cos;
                        }
                    }
                }
                LightKind::Point | LightKind::Spot { .. } => {
                    let d = light.position - p;
                    let r2 = d.length_squared();
                    if r2 <= 0.0 {
                        continue;
                    }
                    let to_light = d / r2.sqrt();
                    let cos = n.dot(to_light);
                    let falloff = light.angular_falloff(light.direction.dot(-to_light));
                    if cos > 0.0 && falloff > 0.0 {
                        *rays += 1;
                        if self.visible(origin, light.position, tag) {
                            e += light.intensity * (falloff * cos / r2);
                        }
                    }
                }
            }
        }
        e
    }

    /// Whether nothing lies between `origin` and `target`, short of the target by a
    /// relative margin (so the emitter's own surface never hides it).
    fn visible(&self, origin: Vec3, target: Vec3, tag: u32) -> bool {
        let d = target - origin;
        let r = d.length();
        r > 0.0
            && !self
                .bvh
                .occluded_tagged(origin, d / r, 0.0, r * (1.0 - SHORT_OF_LIGHT), tag)
    }

    /// One round's mean irradiance at `p` (shadow rays from `origin`) from the emissive
    /// triangles, `ROUND` samples on a Latin hypercube: what is visible, and what the same
    /// samples would give unoccluded.
    fn area_round(
        &self,
        p: Vec3,
        origin: Vec3,
        n: Vec3,
        rng: &mut PhotonRng,
        rays: &mut u64,
    ) -> (DVec3, DVec3) {
        let m = ROUND as usize;
        let (mut sum, mut unoccluded) = (DVec3::ZERO, DVec3::ZERO);
        for (j, column) in permutation(rng).into_iter().enumerate() {
            let u1 = (j as f64 + rng.uniform_f64()) / m as f64;
            let u2 = ((f32::from(column) + rng.uniform()) / m as f32).min(1.0 - f32::EPSILON);
            let (emitter, probability, within) = self.area.select(u1);
            let [a, b, c] = emitter.corners;
            let (area, light_normal) = (emitter.area, emitter.normal);
            let su = within.sqrt();
            let y = a * (1.0 - su) + b * (su * (1.0 - u2)) + c * (su * u2);
            let d = y - p;
            let r2 = d.length_squared();
            if r2 <= 0.0 {
                continue;
            }
            let r = r2.sqrt();
            let w = d / r;
            let cos_x = n.dot(w);
            let facing = -light_normal.dot(w);
            let cos_y = if emitter.double_sided {
                facing.abs()
            } else {
                facing
            };
            if cos_x <= 0.0 || cos_y <= 0.0 {
                continue;
            }
            *rays += 1;
            let tag = if self.partial_coverage { rng.bits() } else { 0 };
            // Le·cos·cos/r² over the area density p_emitter / A_triangle.
            let weight = f64::from(cos_x * cos_y / r2) * f64::from(area) / probability;
            let emitted = self
                .scene
                .emission_at(emitter.triangle, su * (1.0 - u2), su * u2);
            let contribution = emitted.as_dvec3() * weight;
            unoccluded += contribution;
            if self.visible(origin, y, tag) {
                sum += contribution;
            }
        }
        (sum / m as f64, unoccluded / m as f64)
    }
}

/// Running sums over a point's rounds for the ratio estimator of the area lights: per
/// round a (the samples' visible irradiance), b (what the same samples give unoccluded)
/// and o (the rest: sky, sampled punctual lights). With the unoccluded irradiance C known
/// in closed form, the estimate is C·Σa/Σb + ō: the samples estimate only the share of C
/// that is visible, so a point that sees its emitters whole (or not at all) is exact
/// whatever its samples, and only penumbrae are noisy. Its bias is O(1/rounds) of the
/// visible share's variance; the standard error is the linearised one,
/// √(Σ(α(aₖ − R·bₖ) + oₖ − ō)² / (K(K − 1))) with R = Σa/Σb and α = C/b̄, floored (see
/// [`VisibleShare::estimate`]): where every sample agreed (all visible, or all hidden) it
/// is 0, yet a sliver hidden (or visible) that n samples all missed can hold about 1/n
/// of C.
#[derive(Debug, Default)]
struct VisibleShare {
    rounds: f64,
    /// Samples that reached the emitters' visible side (each cast a shadow ray).
    samples: f64,
    a: DVec3,
    b: DVec3,
    o: DVec3,
    aa: DVec3,
    bb: DVec3,
    ab: DVec3,
    oo: DVec3,
    ao: DVec3,
    bo: DVec3,
}

impl VisibleShare {
    fn add(&mut self, a: DVec3, b: DVec3, o: DVec3, samples: u64) {
        self.rounds += 1.0;
        self.samples += samples as f64;
        self.a += a;
        self.b += b;
        self.o += o;
        self.aa += a * a;
        self.bb += b * b;
        self.ab += a * b;
        self.oo += o * o;
        self.ao += a * o;
        self.bo += b * o;
    }

    /// The estimate and its standard error given the closed-form unoccluded irradiance
    /// `closed` (per channel). The share's error is never taken below its binomial error
    /// over the samples, √(R(1 − R)/n) (the rounds' strata can make their spread all but
    /// vanish at a shadow's edge: one visible sample in every round), nor, where every
    /// sample agreed, below 1/n. A channel whose samples all missed the emitters' visible
    /// side (a sliver over the horizon) takes `closed` whole, with `closed` as its error.
    fn estimate(&self, closed: DVec3) -> (DVec3, DVec3) {
        let k = self.rounds;
        let pairs = k * (k - 1.0).max(1.0);
        let o_mean = self.o / k;
        let mut mean = DVec3::ZERO;
        let mut se = DVec3::ZERO;
        for c in 0..3 {
            let rest = (self.oo[c] - self.o[c] * o_mean[c]).max(0.0) / pairs;
            if self.b[c] <= 0.0 {
                mean[c] = closed[c] + o_mean[c];
                se[c] = (rest + closed[c] * closed[c]).sqrt();
                continue;
            }
            let r = self.a[c] / self.b[c];
            let alpha = closed[c] / (self.b[c] / k);
            let spread = self.aa[c] - 2.0 * r * self.ab[c] + r * r * self.bb[c];
            let agreed = self.a[c] == self.b[c] || self.a[c] == 0.0;
            let floor = if agreed {
                1.0 / self.samples
            } else {
                (r * (1.0 - r) / self.samples).max(0.0).sqrt()
            };
            let share = (alpha * alpha * spread.max(0.0) / pairs).max((closed[c] * floor).powi(2));
            let cross = 2.0 * alpha * (self.ao[c] - r * self.bo[c]) / pairs;
            mean[c] = closed[c] * r + o_mean[c];
            se[c] = (share + rest + cross).max(0.0).sqrt();
        }
        (mean, se)
    }
}

/// A random permutation of 0..ROUND.
fn permutation(rng: &mut PhotonRng) -> [u8; ROUND as usize] {
    let mut permutation: [u8; ROUND as usize] = std::array::from_fn(|i| i as u8);
    for i in (1..ROUND as usize).rev() {
        let j = ((rng.uniform() * (i + 1) as f32) as usize).min(i);
        permutation.swap(i, j);
    }
    permutation
}

impl Sampler<'_> {
    /// One round's mean irradiance at a point of unit normal `n` (shadow rays from
    /// `origin`) from the sky: `ROUND` cosine-distributed directions, their (r², φ) of the
    /// unit disc on a Latin hypercube.
    fn sky_round(
        &self,
        sky: &Sky,
        origin: Vec3,
        n: Vec3,
        rng: &mut PhotonRng,
        rays: &mut u64,
    ) -> DVec3 {
        let m = ROUND as f32;
        let (t, b) = orthonormal_basis(n);
        let mut sum = DVec3::ZERO;
        for (j, column) in permutation(rng).into_iter().enumerate() {
            let r2 = ((j as f32 + rng.uniform()) / m).min(1.0);
            let phi = 2.0 * PI * (f32::from(column) + rng.uniform()) / m;
            let r = r2.sqrt();
            let w = (r * phi.cos() * t + r * phi.sin() * b + (1.0 - r2).max(0.0).sqrt() * n)
                .normalize();
            let radiance = sky.radiance_towards(w);
            if radiance.max_element() <= 0.0 || n.dot(w) <= 0.0 {
                continue;
            }
            *rays += 1;
            if !self.bvh.occluded(origin, w, 0.0, f32::INFINITY) {
                sum += (PI * radiance).as_dvec3();
            }
        }
        sum / f64::from(ROUND)
    }
}

/// Direct irradiance at `points` with unit `normals` (scene frame): each point on the
/// side its normal gives. `progress` is told of each point finished.
pub fn direct_irradiance(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &[Vec3],
    normals: &[Vec3],
    samples: DirectSamples,
    seed: u64,
    progress: &(dyn Fn(u64) + Sync),
) -> DirectLight {
    direct_irradiance_of_shard(
        scene,
        bvh,
        points,
        normals,
        samples,
        seed,
        Shard::WHOLE,
        progress,
    )
}

/// [`direct_irradiance`] at the points `shard` owns ([`Shard::points`]) only, in their
/// order: each point's samples are a function of the seed and its own index, so the
/// shards' values are the one-machine run's, bit for bit.
#[allow(clippy::too_many_arguments)]
pub fn direct_irradiance_of_shard(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &[Vec3],
    normals: &[Vec3],
    samples: DirectSamples,
    seed: u64,
    shard: Shard,
    progress: &(dyn Fn(u64) + Sync),
) -> DirectLight {
    let sampler = Sampler {
        scene,
        bvh,
        area: AreaEmitters::new(scene),
        sky: scene.sky,
        extent: scene.extent(),
        partial_coverage: scene.has_partial_coverage(),
    };
    let schedule = Schedule::of(samples);
    let owned: Vec<usize> = shard.points(points.len()).collect();
    let per_point: Vec<PointDirect> = owned
        .par_iter()
        .map(|&i| {
            let rng = PhotonRng::for_photon(seed ^ 0x4449_5245_4354, i as u64);
            let direct = sampler.at_point(points[i], normals[i], rng, &schedule);
            progress(1);
            direct
        })
        .collect();
    let mut out = DirectLight::default();
    for point in per_point {
        out.irradiance.push(point.irradiance);
        out.standard_error.push(point.standard_error);
        out.shadow_rays += point.shadow_rays;
        out.area_samples += point.area_samples;
    }
    out
}

/// When a point's sampling rounds stop.
struct Schedule {
    /// Rounds before the first stop.
    min_rounds: u32,
    /// The same where the closed form holds.
    min_closed_rounds: u32,
    /// Most rounds.
    max_rounds: u32,
    /// The relative standard error to stop at.
    target: f64,
}

impl Schedule {
    fn of(samples: DirectSamples) -> Schedule {
        let (min_rounds, min_closed_rounds, max_rounds, target) = match samples {
            DirectSamples::Auto => (
                AUTO_MIN_ROUNDS,
                AUTO_MIN_ROUNDS,
                AUTO_MAX_ROUNDS,
                AUTO_RELATIVE_ERROR,
            ),
            DirectSamples::Within(target) => (
                AUTO_MIN_ROUNDS,
                WITHIN_MIN_CLOSED_ROUNDS,
                AUTO_MAX_ROUNDS,
                target,
            ),
            DirectSamples::Fixed(n) => {
                let rounds = n.div_ceil(ROUND).max(2);
                (rounds, rounds, rounds, AUTO_RELATIVE_ERROR)
            }
        };
        Schedule {
            min_rounds,
            min_closed_rounds,
            max_rounds,
            target,
        }
    }
}

/// One point's direct light: irradiance and standard error (W/m²), shadow rays cast and
/// area samples taken.
struct PointDirect {
    irradiance: DVec3,
    standard_error: DVec3,
    shadow_rays: u64,
    area_samples: u64,
}

/// What the sampled rounds gave: their estimate, its standard error, and the rounds taken.
struct Rounds {
    mean: DVec3,
    se: DVec3,
    taken: u32,
}

impl Sampler<'_> {
    /// The direct light at `p` (normal `n`): the punctual lights exactly where they can be,
    /// and rounds of samples for what must be sampled, drawn from `rng`.
    fn at_point(&self, p: Vec3, n: Vec3, mut rng: PhotonRng, schedule: &Schedule) -> PointDirect {
        let origin = offset_off_surface(p, n, self.extent);
        let mut rays = 0u64;
        let sampled_punctual = self.samples_punctual();
        let exact = if sampled_punctual {
            DVec3::ZERO
        } else {
            self.punctual(p, origin, n, 0, &mut rays).as_dvec3()
        };
        let sampled = !self.area.is_empty() || self.sky.is_some() || sampled_punctual;
        let rounds = (sampled && schedule.max_rounds > 0)
            .then(|| self.rounds(p, origin, n, &mut rng, schedule, &mut rays));
        let (mean, se, taken) = match rounds {
            Some(r) if !self.area.is_empty() => (r.mean, r.se, u64::from(r.taken * ROUND)),
            Some(r) => (r.mean, r.se, 0),
            None => (DVec3::ZERO, DVec3::ZERO, 0),
        };
        PointDirect {
            irradiance: exact + mean,
            standard_error: se,
            shadow_rays: rays,
            area_samples: taken,
        }
    }

    /// Whether the punctual lights are sampled in the rounds instead of once: some surface
    /// covers partly, so a shadow ray's answer is random.
    fn samples_punctual(&self) -> bool {
        self.partial_coverage && !self.scene.lights.is_empty()
    }

    /// Rounds of samples of the area emitters, the sky and (where shadow rays answer at
    /// random) the punctual lights, until the schedule stops them.
    fn rounds(
        &self,
        p: Vec3,
        origin: Vec3,
        n: Vec3,
        rng: &mut PhotonRng,
        schedule: &Schedule,
        rays: &mut u64,
    ) -> Rounds {
        let sampled_punctual = self.samples_punctual();
        let closed = (!self.area.is_empty() && self.area.closed_form)
            .then(|| self.area.unoccluded(p, n, origin.distance(p)));
        let first_stop = if closed.is_some() {
            schedule.min_closed_rounds
        } else {
            schedule.min_rounds
        };
        let (mut mean, mut se) = (DVec3::ZERO, DVec3::ZERO);
        let (mut sum, mut sum2) = (DVec3::ZERO, DVec3::ZERO);
        let mut visible_share = VisibleShare::default();
        let mut rounds = 0u32;
        while rounds < schedule.max_rounds {
            let (mut e, mut rest) = (DVec3::ZERO, DVec3::ZERO);
            let (mut visible, mut unoccluded) = (DVec3::ZERO, DVec3::ZERO);
            let cast_before = *rays;
            if !self.area.is_empty() {
                (visible, unoccluded) = self.area_round(p, origin, n, rng, rays);
                e += visible;
            }
            let area_rays = *rays - cast_before;
            if let Some(sky) = &self.sky {
                let l = self.sky_round(sky, origin, n, rng, rays);
                e += l;
                rest += l;
            }
            if sampled_punctual {
                let l = self.punctual(p, origin, n, rng.bits(), rays).as_dvec3();
                e += l;
                rest += l;
            }
            sum += e;
            sum2 += e * e;
            visible_share.add(visible, unoccluded, rest, area_rays);
            rounds += 1;
            if rounds >= first_stop {
                (mean, se) = match closed {
                    Some(closed) => visible_share.estimate(closed),
                    None => mean_and_se(sum, sum2, rounds),
                };
                if se.element_sum() <= schedule.target * mean.element_sum() {
                    break;
                }
            }
        }
        Rounds {
            mean,
            se,
            taken: rounds,
        }
    }
}

/// The mean of `rounds` values whose sum and sum of squares are given, and its standard
/// error.
fn mean_and_se(sum: DVec3, sum2: DVec3, rounds: u32) -> (DVec3, DVec3) {
    let k = f64::from(rounds);
    let m = sum / k;
    let variance = ((sum2 / k - m * m) * (k / (k - 1.0).max(1.0))).max(DVec3::ZERO);
    (m, (variance / k).map(f64::sqrt))
}
