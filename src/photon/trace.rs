//! Photon paths through the Embree triangle scene, recorded as segments.
//!
//! Each photon's path depends only on (seed, photon index): workers take chunks of
//! [`TRACE_CHUNK`] photons in index order, trace each chunk into a recycled buffer and
//! append the chunks to one store in chunk order, so the segments — and the ray file
//! written from them — are the same bytes at any thread count and whatever the BVH's build
//! quality (`tests/tracer_identity.rs` checks both against the plain one-photon-at-a-time
//! loop). Where a photon's time goes is measured by `detp bench trace` and recorded in
//! docs/benchmarks.md. Reads the scene and the BVH; estimates nothing.

use super::emit::cosine_hemisphere;
use super::rays::MAX_DEPTH;
use super::{EmitterTable, PhotonRng, RaySet, Segment};
use crate::embree::{Hit, TriangleScene};
use crate::geom::{offset_off_surface, sphere_exit};
use crate::scene::Scene;
use glam::{DVec3, Vec3};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, PoisonError};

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
    /// Segments of every path, kept or not.
    pub segments: u64,
    /// Closest-hit queries made to Embree: one per segment, and a second (where it ends)
    /// per landed segment that is kept.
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
    albedo: AlbedoTable,
}

/// Albedo by triangle for the photons' bounces, where it is the material's own constant:
/// a byte per world triangle naming its material keeps the table in cache beside
/// Embree's working set (four-byte indices into `Scene::materials` missed it), for the
/// same values `Scene::albedo_at` gives.
struct AlbedoTable {
    /// Material per world triangle; empty where the scene's own lookup is needed (vertex
    /// colours, or more than 255 materials).
    material: Vec<u8>,
    /// Albedo per material; `None` for textured ones, which the scene looks up.
    albedo: Vec<Option<Vec3>>,
}

impl AlbedoTable {
    fn new(scene: &Scene) -> AlbedoTable {
        let coloured =
            !scene.colors.is_empty() || scene.instanced.iter().any(|m| !m.colors.is_empty());
        if coloured || scene.materials.len() > usize::from(u8::MAX) {
            return AlbedoTable {
                material: Vec::new(),
                albedo: Vec::new(),
            };
        }
        AlbedoTable {
            material: scene.triangle_materials.iter().map(|&m| m as u8).collect(),
            albedo: scene
                .materials
                .iter()
                .map(|m| m.base_color_texture.is_none().then_some(m.albedo))
                .collect(),
        }
    }

    #[inline]
    fn at(&self, scene: &Scene, triangle: u32, u: f32, v: f32) -> Vec3 {
        self.material
            .get(triangle as usize)
            .and_then(|&m| self.albedo[usize::from(m)])
            .unwrap_or_else(|| scene.albedo_at(triangle, u, v))
    }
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
            albedo: AlbedoTable::new(scene),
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

    /// Where a segment that lands at `t_hit` (on a surface whose normal towards the ray's
    /// side is `facing`) ends. Paper §2.1: it runs on through the surface to the second
    /// intersection, so that discs of a concave corner are not shadowed, and stops
    /// `end_margin` short of it.
    #[inline]
    fn segment_end(
        &self,
        origin: Vec3,
        direction: Vec3,
        facing: Vec3,
        t_hit: f32,
        tag: u32,
        closest_hit: &mut impl FnMut(Vec3, Vec3, u32) -> Option<Hit>,
    ) -> f32 {
        let point = origin + t_hit * direction;
        let away = -facing;
        let through = offset_off_surface(point, away, self.extent);
        match closest_hit(through, direction, !tag) {
            Some(second) => {
                // `through` sits `lift` off the first surface's plane; stepping back along
                // the ray by lift/cos returns to that plane, so the second hit is at that
                // distance plus `second.t` beyond the first.
                let lift = (through - point).dot(away);
                let cos = direction.dot(away).max(1e-6);
                let t_second = t_hit + lift / cos + second.t;
                t_second - self.end_margin.min(0.5 * (t_second - t_hit)).max(0.0)
            }
            None => self.bound_exit(origin, direction).max(t_hit),
        }
    }

    /// Traces photon `index` of `settings.photons`, handing each segment of bounce depth
    /// `keep_from` or more to `sink` in path order. Shallower segments are traced only to
    /// their landing, which starts the rest of the path: their extent past it (the
    /// second-hit query) is never needed, so it is not asked for.
    pub fn trace_photon(
        &self,
        index: u64,
        settings: &TraceSettings,
        keep_from: u8,
        sink: &mut impl FnMut(Segment),
    ) -> TraceStats {
        let bvh = self.bvh;
        self.trace_photon_answered(index, settings, keep_from, sink, &mut |o, d, tag| {
            bvh.intersect_tagged(o, d, 0.0, f32::INFINITY, tag)
        })
    }

    /// [`trace_photon`](Self::trace_photon) with every closest-hit query — origin, unit
    /// direction and the ray's tag, over t in (0, ∞) — answered by `closest_hit` instead of
    /// the BVH. Handing back answers recorded from the BVH in query order reproduces the
    /// photon exactly without Embree's cost: `detp bench trace` times the tracer's own work
    /// that way.
    pub fn trace_photon_answered(
        &self,
        index: u64,
        settings: &TraceSettings,
        keep_from: u8,
        sink: &mut impl FnMut(Segment),
        closest_hit: &mut impl FnMut(Vec3, Vec3, u32) -> Option<Hit>,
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
            let kept = depth >= keep_from;
            let Some(hit) = closest_hit(origin, direction, tag) else {
                let t_exit = self.bound_exit(origin, direction);
                if t_exit > 0.0 {
                    stats.segments += 1;
                    if kept {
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

            stats.segments += 1;
            if kept {
                stats.rays_cast += 1;
                sink(Segment {
                    origin,
                    direction,
                    t_hit: hit.t,
                    t_end: self.segment_end(origin, direction, facing, hit.t, tag, closest_hit),
                    power,
                    depth,
                    landed: true,
                });
            }

            let albedo = self.albedo.at(self.scene, hit.triangle, hit.u, hit.v);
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
/// is computed by shadow rays). Shallower segments are still traced to their landing,
/// which starts the path, but not stored.
pub fn trace_subset(
    tracer: &Tracer,
    settings: &TraceSettings,
    subset: PhotonSubset,
    min_depth: u8,
    progress: &(dyn Fn(u64) + Sync),
) -> (RaySet, TraceStats) {
    let mut store = RaySet::default();
    let stats = trace_subset_into(tracer, settings, subset, min_depth, progress, &mut store);
    (store, stats)
}

/// Chunks traced but not yet appended, and the store they are appended to in chunk order.
struct OrderedStore<'s> {
    store: &'s mut RaySet,
    stats: TraceStats,
    next_chunk: u64,
    waiting: BTreeMap<u64, (RaySet, TraceStats)>,
    /// Emptied chunk buffers, whose memory the next chunks reuse.
    spare: Vec<RaySet>,
}

/// [`trace_subset`] into `store`, which is emptied first and whose memory is reused: a
/// caller tracing batch after batch pays the system for fresh pages once, not per batch.
///
/// Workers take chunks of [`TRACE_CHUNK`] photons in index order, trace each into a
/// chunk buffer (recycled, so its pages stay mapped), and append finished chunks to the
/// store strictly in chunk order. The store is filled in one pass with no intermediate
/// copy of the whole run, and its contents and the summed stats are the same for any
/// number of threads.
pub fn trace_subset_into(
    tracer: &Tracer,
    settings: &TraceSettings,
    subset: PhotonSubset,
    min_depth: u8,
    progress: &(dyn Fn(u64) + Sync),
    store: &mut RaySet,
) -> TraceStats {
    store.clear();
    let count = subset.len(settings.photons);
    let chunks = count.div_ceil(TRACE_CHUNK);
    let next_to_trace = AtomicU64::new(0);
    let ordered = Mutex::new(OrderedStore {
        store,
        stats: TraceStats::default(),
        next_chunk: 0,
        waiting: BTreeMap::new(),
        spare: Vec::new(),
    });
    let lock = || ordered.lock().unwrap_or_else(PoisonError::into_inner);
    let workers = rayon::current_num_threads().min(chunks as usize);
    rayon::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|_| loop {
                let c = next_to_trace.fetch_add(1, Ordering::Relaxed);
                if c >= chunks {
                    break;
                }
                let mut buffer = lock().spare.pop().unwrap_or_default();
                let range = c * TRACE_CHUNK..((c + 1) * TRACE_CHUNK).min(count);
                let done = range.end - range.start;
                let mut stats = TraceStats::default();
                for k in range {
                    let index = subset.first + k * subset.step;
                    stats.add(
                        &tracer.trace_photon(index, settings, min_depth, &mut |s| buffer.push(&s)),
                    );
                }
                progress(done);
                let mut o = lock();
                o.waiting.insert(c, (buffer, stats));
                loop {
                    let next = o.next_chunk;
                    let Some((mut part, part_stats)) = o.waiting.remove(&next) else {
                        break;
                    };
                    o.store.append(&part);
                    o.stats.add(&part_stats);
                    o.next_chunk += 1;
                    part.clear();
                    o.spare.push(part);
                }
            });
        }
    });
    let o = ordered.into_inner().unwrap_or_else(PoisonError::into_inner);
    o.stats
}
