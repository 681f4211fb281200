//! Path-traced irradiance at points: the independent truth that DETP is checked against.
//!
//! E(p) is estimated as Σₖ βₖ·E_d(xₖ) along a path that starts at p, where x₀ = p, each
//! next vertex is found by a cosine-distributed direction about the facing normal (so the
//! throughput β multiplies by the albedo, divided by the Russian-roulette survival), and
//! E_d(x) is the direct irradiance at x by next-event estimation to every light: punctual
//! lights exactly (with the spot falloff and a visibility ray), directional lights
//! likewise, and emissive triangles by one area sample. Emission reached by the path's
//! own directions is never added, since next-event estimation already counts it. The sky
//! is the exception: a cosine-sampled direction that leaves the scene upwards adds π·L.
//!
//! Light from a punctual light relayed by one surface point y to a vertex x is found two
//! ways, combined by multiple importance sampling (`paths`): y as the path's next vertex,
//! and y drawn from the light as it emits, so that a hot spot under a light 1 cm from a
//! board is found as often as it is lit rather than once in thousands of paths.
//!
//! Each point also gets a tail diagnostic (`tail`): how far its largest path moves its
//! estimate. A pilot of independent paths measures it first; where it predicts that the
//! estimate would rest on a few heavy paths, the point takes `max_spp` paths instead of
//! `spp`. The pilot's paths are not part of the estimate, so the choice of the path count
//! cannot bias it (a count chosen from the estimate's own paths would: stopping early
//! where no heavy path has shown up yet keeps exactly the estimates that read low).
//!
//! It shares no estimator code with `detp` (no segments, no discs) and not the photon
//! tracer's sampling either; it uses the scene model, the Embree triangle scene, and the
//! scale-aware surface offset every ray needs.

mod emission;
mod paths;
mod tail;

pub use tail::Tail;

use crate::embree::TriangleScene;
use crate::photon::PhotonRng;
use crate::scene::Scene;
use glam::{DVec3, Vec3};
use paths::PathTracer;
use rayon::prelude::*;
use tail::PathStats;

/// The `max_shift` (standard errors one path may move an estimate) above which a point is
/// heavy-tailed: its sample variance then rests on about four paths (the shift of one of k
/// equal rare paths is 1/√k standard errors). Measured on the Cornell box at 1 024 paths,
/// the z-scores against 65 536 paths spread 0.94–1.02 below a shift of 0.5 and 0.81–0.99
/// up to 0.9, and 2.3 above: standard errors fail where one path makes the variance.
pub const DEFAULT_TAIL_LIMIT: f64 = 0.5;

/// Stream index of a point's first pilot path; the estimate's paths count from 0.
const PILOT_STREAM: u64 = 1 << 63;

/// What to estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceSettings {
    /// Paths per point (heavy-tailed points take more, up to `max_spp`).
    pub spp: u32,
    /// The most paths a heavy-tailed point may take; at most `spp`, the path count is
    /// fixed and no pilot is traced.
    pub max_spp: u32,
    /// `max_shift` above which a point is heavy-tailed.
    pub tail_limit: f64,
    pub seed: u64,
    /// Path length cap (Russian roulette usually ends paths long before).
    pub max_depth: u32,
}

impl ReferenceSettings {
    /// Whether a pilot decides each point's path count.
    pub fn adaptive(&self) -> bool {
        self.max_spp > self.spp.max(1)
    }

    /// Paths in a point's pilot: a quarter of `spp`, so that adapting costs a quarter more.
    pub fn pilot_paths(&self) -> u32 {
        (self.spp / 4).max(2)
    }

    /// The estimate's path count after a pilot with diagnostic `pilot`: `max_spp` when the
    /// pilot's largest path would move an estimate of `spp` paths by more than `tail_limit`
    /// standard errors, else `spp`. The shift is taken to fall as n^(−1/4) with the path
    /// count n, between a light tail's 1/√n and a heavy tail's not at all (measured: the
    /// Cornell box's shifts fall as n^(−0.3); those of a hot spot found by cosine sampling
    /// alone do not fall from 256 to 4 096 paths). Once flagged, a point gets all
    /// `max_spp` paths: a heavy tail is not trusted to shrink as the pilot suggests.
    fn paths_after(&self, pilot: &Tail) -> u32 {
        let spp = self.spp.max(1);
        let shift_at_spp = pilot.max_shift * (f64::from(pilot.paths) / f64::from(spp)).powf(0.25);
        if shift_at_spp > self.tail_limit {
            self.max_spp.max(spp)
        } else {
            spp
        }
    }
}

/// Irradiance and its standard error per point (W/m², RGB).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReferenceResult {
    pub irradiance: Vec<DVec3>,
    pub standard_error: Vec<DVec3>,
    /// Per point: the paths of its estimate and their tail diagnostic (empty for a
    /// reference read back from a file written without them).
    pub tails: Vec<Tail>,
}

impl ReferenceResult {
    /// Points whose estimate took more than `spp` paths.
    pub fn extended(&self, spp: u32) -> usize {
        self.tails.iter().filter(|t| t.paths > spp).count()
    }

    /// Points whose estimate is heavy-tailed even so: its standard error rests on a few
    /// paths.
    pub fn heavy_tailed(&self, tail_limit: f64) -> usize {
        self.tails
            .iter()
            .filter(|t| t.max_shift > tail_limit)
            .count()
    }
}

/// Path-traced irradiance at `points` (scene frame) with unit `normals`, in parallel over
/// points; the same seed gives the same result at any thread count.
pub fn irradiance(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &[Vec3],
    normals: &[Vec3],
    settings: &ReferenceSettings,
    progress: &(dyn Fn(u64) + Sync),
) -> ReferenceResult {
    let indices: Vec<u64> = (0..points.len() as u64).collect();
    irradiance_of_indices(scene, bvh, points, normals, &indices, settings, progress)
}

/// [`irradiance`] at points that are the `indices`-th of a larger set: each point's
/// paths depend only on the seed and its index there, so a subset of the points reads
/// as the whole set does at them.
pub fn irradiance_of_indices(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &[Vec3],
    normals: &[Vec3],
    indices: &[u64],
    settings: &ReferenceSettings,
    progress: &(dyn Fn(u64) + Sync),
) -> ReferenceResult {
    let tracer = PathTracer::new(scene, bvh);
    let per_point: Vec<(DVec3, DVec3, Tail)> = points
        .par_iter()
        .zip(normals)
        .zip(indices)
        .map(|((p, n), &i)| {
            let key = settings.seed ^ i.wrapping_mul(0xA24B_AED4_963E_E407).rotate_left(17);
            let trace = |first: u64, count: u32| {
                let mut stats = PathStats::default();
                for s in 0..u64::from(count) {
                    let mut rng = PhotonRng::for_photon(key, first + s);
                    stats.add(
                        tracer
                            .sample(*p, *n, &mut rng, settings.max_depth)
                            .as_dvec3(),
                    );
                }
                stats
            };
            let paths = if settings.adaptive() {
                settings.paths_after(&trace(PILOT_STREAM, settings.pilot_paths()).tail())
            } else {
                settings.spp.max(1)
            };
            let stats = trace(0, paths);
            progress(1);
            (stats.mean(), stats.standard_error(), stats.tail())
        })
        .collect();
    ReferenceResult {
        irradiance: per_point.iter().map(|r| r.0).collect(),
        standard_error: per_point.iter().map(|r| r.1).collect(),
        tails: per_point.iter().map(|r| r.2).collect(),
    }
}
