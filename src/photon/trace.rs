//! Photon paths through the Embree triangle scene, recorded as segments.

use super::emit::cosine_hemisphere;
use super::rays::MAX_DEPTH;
use super::{EmitterTable, PhotonRng, RaySet, Segment};
use crate::embree::TriangleScene;
use crate::geom::{offset_off_surface, sphere_exit};
use crate::scene::Scene;
use glam::{DVec3, Vec3};
use rayon::prelude::*;

/// What to trace.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TraceSettings {
    pub photons: u64,
    pub seed: u64,
    /// Bounces after which a path stops even if Russian roulette would go on (≤ 127).
    /// Albedo 1 everywhere never ends otherwise; the energy cut off is reported.
    pub max_bounces: u8,
}

impl Default for TraceSettings {
    fn default() -> Self {
        TraceSettings {
            photons: 100_000,
            seed: 1,
            max_bounces: 100,
        }
    }
}

/// Counts from a tracing run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TraceStats {
    pub photons: u64,
    pub segments: u64,
    /// Closest-hit queries made to Embree (two per landed segment: first and second hit).
    pub rays_cast: u64,
    /// Power leaving the lights, summed over photons (W, RGB).
    pub emitted_power: DVec3,
    /// Power still carried by paths stopped at `max_bounces` (W, RGB).
    pub truncated_power: DVec3,
}

impl TraceStats {
    /// Adds another run's counts to these.
    pub fn add(&mut self, other: &TraceStats) {
        self.photons += other.photons;
        self.segments += other.segments;
        self.rays_cast += other.rays_cast;
        self.emitted_power += other.emitted_power;
        self.truncated_power += other.truncated_power;
    }
}

/// Everything needed to trace photons through one scene.
pub struct Tracer<'a> {
    scene: &'a Scene,
    bvh: &'a TriangleScene,
    emitters: EmitterTable,
    extent: f32,
    bound_centre: Vec3,
    bound_radius: f32,
    /// How far short of the second surface a segment ends.
    end_margin: f32,
}

impl<'a> Tracer<'a> {
    pub fn new(scene: &'a Scene, bvh: &'a TriangleScene) -> Tracer<'a> {
        let extent = scene.extent();
        Tracer {
            scene,
            bvh,
            emitters: EmitterTable::new(scene),
            extent,
            bound_centre: scene.bounds.centre(),
            // Twice the circumscribed radius: a segment leaving the scene still crosses
            // every disc of radius up to the circumscribed radius centred on a surface.
            bound_radius: 2.0 * scene.bounding_radius().max(f32::MIN_POSITIVE),
            // 2^-14 of the scene: some hundred times the f32 rounding of a hit point
            // anywhere in it, so the far surface's own discs are never counted by luck.
            end_margin: extent * (1.0 / 16384.0),
        }
    }

    pub fn emitters(&self) -> &EmitterTable {
        &self.emitters
    }

    pub fn scene(&self) -> &Scene {
        self.scene
    }

    /// Distance along the ray where the scene's bound is left.
    fn bound_exit(&self, origin: Vec3, direction: Vec3) -> f32 {
        sphere_exit(origin, direction, self.bound_centre, self.bound_radius)
    }

    /// Traces photon `index` of `count`, handing each segment to `sink` in path order.
    pub fn trace_photon(
        &self,
        index: u64,
        settings: &TraceSettings,
        sink: &mut impl FnMut(Segment),
    ) -> TraceStats {
        let mut stats = TraceStats {
            photons: 1,
            ..TraceStats::default()
        };
        let mut rng = PhotonRng::for_photon(settings.seed, index);
        let Some(emission) = self
            .emitters
            .emit(self.scene, index, settings.photons, &mut rng)
        else {
            return stats;
        };
        stats.emitted_power = emission.power.as_dvec3();
        let (mut origin, mut direction, mut power) =
            (emission.origin, emission.direction, emission.power);
        let max_depth = settings.max_bounces.min(MAX_DEPTH);
        for depth in 0..=max_depth {
            stats.rays_cast += 1;
            // The photon's own bits for surfaces that cover partly (alpha BLEND).
            let tag = (index as u32 ^ settings.seed as u32)
                ^ (u32::from(depth) << 26)
                ^ ((index >> 32) as u32).rotate_left(13);
            let Some(hit) = self
                .bvh
                .intersect_tagged(origin, direction, 0.0, f32::INFINITY, tag)
            else {
                let t_exit = self.bound_exit(origin, direction);
                if t_exit > 0.0 {
                    stats.segments += 1;
                    sink(Segment {
                        origin,
                        direction,
                        t_hit: t_exit,
                        t_end: t_exit,
                        power,
                        depth,
                        landed: false,
                    });
                }
                return stats;
            };
            let point = origin + hit.t * direction;
            let normal = hit.normal.normalize();
            let facing = if normal.dot(direction) < 0.0 {
                normal
            } else {
                -normal
            };

            // Paper §2.1: the segment runs on through the surface it lands on, to the
            // second intersection, so that discs of a concave corner are not shadowed.
            stats.rays_cast += 1;
            let away = -facing;
            let through = offset_off_surface(point, away, self.extent);
            let t_end =
                match self
                    .bvh
                    .intersect_tagged(through, direction, 0.0, f32::INFINITY, !tag)
                {
                    Some(second) => {
                        // `through` sits `lift` off the first surface's plane; stepping back
                        // along the ray by lift/cos returns to that plane, so the second hit
                        // is at that distance plus `second.t` beyond the first.
                        let lift = (through - point).dot(away);
                        let cos = direction.dot(away).max(1e-6);
                        let t_second = hit.t + lift / cos + second.t;
                        t_second - self.end_margin.min(0.5 * (t_second - hit.t)).max(0.0)
                    }
                    None => self.bound_exit(origin, direction).max(hit.t),
                };
            stats.segments += 1;
            sink(Segment {
                origin,
                direction,
                t_hit: hit.t,
                t_end,
                power,
                depth,
                landed: true,
            });

            let albedo = self.scene.albedo_at(hit.triangle, hit.u, hit.v);
            if depth == max_depth {
                stats.truncated_power = (power * albedo).as_dvec3();
                return stats;
            }
            let survival = albedo.max_element().min(1.0);
            if survival <= 0.0 || rng.uniform() >= survival {
                return stats;
            }
            power *= albedo / survival;
            direction = cosine_hemisphere(facing, &mut rng);
            origin = offset_off_surface(point, facing, self.extent);
        }
        stats
    }
}

/// Which photons of a run to trace: indices `first`, `first + step`, … below the run's
/// photon count (the photon batches of `detp::batches` are such subsets).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PhotonSubset {
    pub first: u64,
    pub step: u64,
}

impl PhotonSubset {
    pub const ALL: PhotonSubset = PhotonSubset { first: 0, step: 1 };

    /// How many of `photons` indices the subset holds.
    pub fn len(&self, photons: u64) -> u64 {
        if self.first >= photons {
            0
        } else {
            (photons - self.first).div_ceil(self.step.max(1))
        }
    }
}

/// Photons per parallel work item. Chunks are concatenated in index order, so the result
/// is the same for any number of threads; streaming consumers use the same chunks.
pub const TRACE_CHUNK: u64 = 2048;

/// Traces `settings.photons` photons in parallel on the current rayon pool, calling
/// `progress` with the number of photons finished since its last call.
pub fn trace_photons(
    tracer: &Tracer,
    settings: &TraceSettings,
    progress: &(dyn Fn(u64) + Sync),
) -> (RaySet, TraceStats) {
    trace_subset(tracer, settings, PhotonSubset::ALL, 0, progress)
}

/// Traces the photons of `subset` (of a run of `settings.photons`) in index order and
/// keeps their segments of bounce depth `min_depth` or more: 0 keeps every segment, 1
/// only the light that has bounced at least once (the indirect light, when direct light
/// is computed by shadow rays). Shallower segments are still traced, since their landing
/// starts the path, but not stored.
pub fn trace_subset(
    tracer: &Tracer,
    settings: &TraceSettings,
    subset: PhotonSubset,
    min_depth: u8,
    progress: &(dyn Fn(u64) + Sync),
) -> (RaySet, TraceStats) {
    let count = subset.len(settings.photons);
    let chunks = count.div_ceil(TRACE_CHUNK);
    // Each chunk keeps its segments as one array of structs (one push per segment); the
    // structure-of-arrays store is then filled once, at its final size.
    let parts: Vec<(Vec<Segment>, TraceStats)> = (0..chunks)
        .into_par_iter()
        .map(|c| {
            let range = c * TRACE_CHUNK..((c + 1) * TRACE_CHUNK).min(count);
            let done = range.end - range.start;
            let mut segments = Vec::with_capacity(2 * done as usize);
            let mut stats = TraceStats::default();
            for k in range {
                let index = subset.first + k * subset.step;
                stats.add(&tracer.trace_photon(index, settings, &mut |s| {
                    if s.depth >= min_depth {
                        segments.push(s)
                    }
                }));
            }
            progress(done);
            (segments, stats)
        })
        .collect();
    let mut stats = TraceStats::default();
    for (_, part) in &parts {
        stats.add(part);
    }
    let segments: Vec<Vec<Segment>> = parts.into_iter().map(|(s, _)| s).collect();
    (RaySet::from_chunks(&segments), stats)
}
