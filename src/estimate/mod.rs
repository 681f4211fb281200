//! The estimation pipeline: irradiance at points, from a scene, its triangle BVH and
//! options, as plain data — what `detp irradiance`, `render`, `compare` and `batch` share.
//!
//! ```text
//! options ─► radius (fixed, or from the photon density) ─► discs ─► supports (clipped)
//!        ─► method (fixed, or from r = Δx/d) ─► memory checks
//!        ─► direct light by shadow rays (or none: the paper's pure DETP)
//!        ─► 16 interleaved photon batches: trace (or split a ray file) and query, or
//!           stream into the disc BVH; stop early at a target error
//!        ─► E = E_direct + mean of the batches, se from both
//! ```
//!
//! A run may be split by its batches (`partial`): [`estimate_shard`] computes one shard's
//! batches, and [`finish`] combines the parts of all shards — or the one part of a whole
//! run — into the estimate, so that both give the same bits.
//!
//! The two peers run in the same pipeline, on the same photons and direct light: the
//! landing estimator batch by batch like DETP (its sums add up over photons), the photon
//! map over all batches at once (its k nearest neighbours do not).
//!
//! With direct light by shadow rays (the default), DETP sums only segments of bounce
//! depth ≥ 1: depth-0 segments are traced (their landing starts the path) but neither
//! stored nor streamed. Progress goes to a callback; nothing is printed, no file is
//! written (a ray file may be read; `partial` reads and writes the shards' files for the
//! commands). Imports point down: `detp`, `photon`, `embree`,
//! `scene`, `geom`.
//!
//! ```
//! use detp::estimate::{estimate, Options};
//! use detp::embree::{Device, TriangleScene};
//! use detp::scene::{load, LoadOptions};
//!
//! let scene = load("scenes/cornell-box.gltf".as_ref(), &LoadOptions::default()).unwrap();
//! let device = Device::new().unwrap();
//! let bvh = detp::bvh::build(&device, &scene, detp::embree::BuildQuality::Medium).unwrap();
//! let points = detp::detp::points::samples(&scene, 100, 1);
//! let options = Options { photons: 200_000, ..Options::default() };
//! let result = estimate(&scene, &bvh, &points, &options, &|_| {}).unwrap();
//! println!("E at the first point: {} W/m² ± {}", result.irradiance[0], result.standard_error[0]);
//! ```

pub mod direct;
pub mod partial;

use crate::detp::batches::{self, BatchSums, BATCHES};
use crate::detp::clip::DiscSupport;
use crate::detp::landing::LandingTree;
use crate::detp::memory::{self, IndexPlan};
use crate::detp::photon_map::PhotonMap;
use crate::detp::points::{Points, Radius};
use crate::detp::{disc_index, select, BuiltMethod, IndexReport, Method, MethodSettings};
use crate::embree::{DiscScene, TriangleScene};
use crate::photon::{
    read_ray_file, trace_subset, trace_subset_into, PhotonSubset, RaySet, TraceSettings,
    TraceStats, Tracer, BYTES_PER_SEGMENT,
};
use crate::scene::Scene;
use direct::{direct_irradiance, DirectLight, DirectSamples};
use glam::DVec3;
pub use partial::{PartCounts, Partial, Shard, Shared};
use serde_json::json;
use std::fmt;
use std::path::PathBuf;
use std::time::Instant;

/// `--method`: a method, or chosen from the scene and parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MethodChoice {
    Auto,
    Fixed(Method),
}

/// The photon map's k: nearest landings per point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Neighbours {
    /// Growing with the photons as N^(2/3): [`auto_k`].
    Auto,
    Fixed(usize),
}

impl fmt::Display for Neighbours {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Neighbours::Auto => f.write_str("auto"),
            Neighbours::Fixed(k) => write!(f, "{k}"),
        }
    }
}

impl std::str::FromStr for Neighbours {
    type Err = String;
    fn from_str(text: &str) -> Result<Neighbours, String> {
        if text.trim() == "auto" {
            return Ok(Neighbours::Auto);
        }
        match text.trim().parse::<f64>() {
            Ok(k) if (1.0..=1e9).contains(&k) && k.fract() == 0.0 => Ok(Neighbours::Fixed(k as usize)),
            _ => Err(format!(
                "'{text}' is not a neighbour count: give a whole number from 1 (1e3 style allowed), or auto"
            )),
        }
    }
}

/// Where direct light comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DirectMode {
    /// Shadow rays to the lights; DETP for the light that has bounced (the default).
    ShadowRays,
    /// DETP for all of it, over whole discs or clipped ones: the paper's pure estimator.
    Detp,
}

impl fmt::Display for DirectMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DirectMode::ShadowRays => "shadow-rays",
            DirectMode::Detp => "detp",
        })
    }
}

/// How irradiance is estimated.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    pub method: MethodChoice,
    pub photons: u64,
    pub radius: Radius,
    pub seed: u64,
    pub max_bounces: u8,
    /// Sphere-cache radius ratio.
    pub q: f32,
    /// Octree depth; None: voxels down to the disc diameter.
    pub octree_depth: Option<u32>,
    /// Photon-map nearest landings.
    pub k: Neighbours,
    /// A ray file to use instead of tracing.
    pub rays: Option<PathBuf>,
    /// Refuse structures estimated above this many bytes.
    pub memory_limit: u64,
    /// Stop tracing batches once the 95th-percentile relative standard error is below this.
    pub target_error: Option<f64>,
    pub direct: DirectMode,
    pub direct_samples: DirectSamples,
    /// Sectors each disc is clipped in; 0: whole discs (the paper's).
    pub clip_sectors: u32,
    /// Interleaved photon batches (2 to [`MAX_BATCHES`]): their spread gives the standard
    /// error, and a shard takes whole batches.
    pub batches: usize,
}

/// The most photon batches a run may have.
pub const MAX_BATCHES: usize = 4096;

impl Default for Options {
    /// The command line's defaults.
    fn default() -> Options {
        Options {
            method: MethodChoice::Auto,
            photons: 100_000,
            radius: Radius::Auto,
            seed: 1,
            max_bounces: 100,
            q: 0.65,
            octree_depth: None,
            k: Neighbours::Auto,
            rays: None,
            memory_limit: memory::default_limit_bytes(),
            target_error: None,
            direct: DirectMode::ShadowRays,
            direct_samples: DirectSamples::Auto,
            clip_sectors: crate::detp::clip::DEFAULT_SECTORS,
            batches: BATCHES,
        }
    }
}

/// A step of the pipeline, for progress display.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Progress<'a> {
    /// A phase begins: `total` items of `unit` to do.
    Begin {
        phase: &'a str,
        total: u64,
        unit: &'a str,
    },
    /// `n` more items of the current phase done.
    Advance(u64),
    /// The current phase is over.
    End,
}

/// Irradiance and standard error per point, with what the run measured.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// Total irradiance per point (W/m², RGB).
    pub irradiance: Vec<DVec3>,
    pub standard_error: Vec<DVec3>,
    pub method: Method,
    /// Disc radius d (m).
    pub radius: f32,
    /// Lines worth telling the user (the automatic choices and why).
    pub notes: Vec<String>,
    /// Counts and seconds per phase, as JSON values.
    pub stats: serde_json::Map<String, serde_json::Value>,
}

/// Why an estimate could not be made.
#[derive(Debug, Clone, PartialEq)]
pub enum EstimateError {
    /// The input asks for something impossible (or too large); the message says what.
    Input(String),
    /// Something failed that the input cannot explain.
    Internal(String),
}

impl fmt::Display for EstimateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EstimateError::Input(m) | EstimateError::Internal(m) => f.write_str(m),
        }
    }
}

impl std::error::Error for EstimateError {}

/// Seconds per phase of a run, in the order they happen.
pub struct PhaseClock {
    last: Instant,
    pub seconds: serde_json::Map<String, serde_json::Value>,
}

impl PhaseClock {
    pub fn start() -> PhaseClock {
        PhaseClock {
            last: Instant::now(),
            seconds: serde_json::Map::new(),
        }
    }

    /// Adds phases timed elsewhere since the last lap, and restarts the clock.
    pub fn absorb(&mut self, phases: serde_json::Map<String, serde_json::Value>) {
        self.seconds.extend(phases);
        self.last = Instant::now();
    }

    /// Records the time since the previous lap under `name` and restarts the clock.
    pub fn lap(&mut self, name: &str) {
        self.seconds
            .insert(name.to_string(), json!(self.last.elapsed().as_secs_f64()));
        self.last = Instant::now();
    }
}

/// Formats bytes for messages.
pub fn human_bytes(bytes: f64) -> String {
    if bytes >= 1e9 {
        format!("{:.1} GB", bytes / 1e9)
    } else {
        format!("{:.1} MB", bytes / 1e6)
    }
}

/// Refuses an allocation estimated above the limit, saying what to change.
pub fn check_memory(what: &str, bytes: f64, limit: u64, advice: &str) -> Result<(), EstimateError> {
    if bytes > limit as f64 {
        return Err(EstimateError::Input(format!(
            "{what} would need about {}, above --max-memory {}; {advice}",
            human_bytes(bytes),
            human_bytes(limit as f64)
        )));
    }
    Ok(())
}

/// Expected DETP crossings per disc that `--radius auto` aims at for 10⁶ photons; it
/// grows as N^(2/3), so d shrinks as N^(-1/6): bias (∝ d²) and noise (∝ 1/(d·√N)) then
/// fall together as N^(-1/3) — the error keeps falling with photons, without a floor.
/// Chosen by measurement (docs/methods.md, "Parameters that follow the error").
pub const AUTO_CROSSINGS_AT_1E6: f64 = 800.0;
/// The photon map's k for 10⁶ photons under `--k auto`; it grows as N^(2/3), like the
/// crossings per disc of `--radius auto`, so that r_k shrinks as N^(-1/6) and the photon
/// map's noise (1/√k) and bias (∝ r_k²) fall together instead of the noise staying at
/// 1/√k. Chosen by measurement (docs/speed-against-error.md).
pub const AUTO_K_AT_1E6: f64 = 400.0;
/// `--radius auto` never exceeds this share of the scene's diagonal.
pub const AUTO_MAX_RADIUS_SHARE: f32 = 0.05;
/// Photons of the run traced first to measure the landing density.
const PILOT_PHOTONS: u64 = 1 << 14;

/// What `--radius auto` measured and chose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutoRadius {
    pub radius: f32,
    /// Landings of the segments DETP counts, per m² of surface, for the whole run.
    pub landing_density: f64,
    /// Crossings per disc aimed at.
    pub crossings_per_disc: f64,
}

/// The radius that gives about `AUTO_CROSSINGS_AT_1E6 · (N/10⁶)^(2/3)` crossings per disc
/// at the measured landing density (landings per photon over the surface area, sides
/// that can receive light counted: double-sided surfaces twice).
pub fn auto_radius(scene: &Scene, photons: u64, landings_per_photon: f64) -> AutoRadius {
    let area: f64 = (0..scene.triangle_count() as u32)
        .map(|t| {
            let sides = if scene.material_of(t).double_sided {
                2.0
            } else {
                1.0
            };
            sides * f64::from(scene.triangle_area_normal(t).0)
        })
        .sum();
    let density = photons as f64 * landings_per_photon / area.max(f64::MIN_POSITIVE);
    let crossings = AUTO_CROSSINGS_AT_1E6 * (photons as f64 / 1e6).powf(2.0 / 3.0);
    let largest = AUTO_MAX_RADIUS_SHARE * scene.bounds.diagonal();
    let radius = if density > 0.0 {
        ((crossings / (std::f64::consts::PI * density)).sqrt() as f32).min(largest)
    } else {
        largest
    };
    AutoRadius {
        radius,
        landing_density: density,
        crossings_per_disc: crossings,
    }
}

/// The photon map's k under `--k auto` for a run of `photons` photons:
/// `AUTO_K_AT_1E6 · (N/10⁶)^(2/3)`, at least 1.
pub fn auto_k(photons: u64) -> usize {
    (AUTO_K_AT_1E6 * (photons as f64 / 1e6).powf(2.0 / 3.0))
        .round()
        .max(1.0) as usize
}

/// Segments and landings DETP will count, per photon: measured on a pilot of the run's
/// own photons (or on the ray file).
#[derive(Debug, Clone, Copy, PartialEq)]
struct SegmentCounts {
    segments_per_photon: f64,
    landings_per_photon: f64,
}

impl SegmentCounts {
    /// The counts of `parts`, the segments of `photons` photons.
    fn of(parts: &[RaySet], photons: u64) -> SegmentCounts {
        let p = photons.max(1) as f64;
        SegmentCounts {
            segments_per_photon: parts.iter().map(RaySet::len).sum::<usize>() as f64 / p,
            landings_per_photon: parts.iter().map(RaySet::landed_count).sum::<usize>() as f64 / p,
        }
    }
}

/// The segment depth DETP starts counting at.
fn min_depth(direct: DirectMode) -> u8 {
    match direct {
        DirectMode::ShadowRays => 1,
        DirectMode::Detp => 0,
    }
}

/// Irradiance at `points` of `scene` (traced through `bvh`) by `options`, telling
/// `progress` how each phase advances.
pub fn estimate(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    options: &Options,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Estimate, EstimateError> {
    estimate_with_direct(scene, bvh, points, options, None, progress)
}

/// [`estimate`], with the direct light at `points` already computed by
/// [`direct_irradiance`] when `direct` is given (for `--direct shadow-rays` only): what
/// `detp compare` does to give every estimator the same direct light, computed once.
pub fn estimate_with_direct(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    options: &Options,
    direct: Option<&DirectLight>,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Estimate, EstimateError> {
    match (direct, options.direct) {
        (Some(_), DirectMode::Detp) => {
            return Err(EstimateError::Internal(
                "a precomputed direct light was given to a run whose DETP counts all light".into(),
            ))
        }
        (Some(d), DirectMode::ShadowRays) if d.irradiance.len() != points.len() => {
            return Err(EstimateError::Internal(format!(
                "the precomputed direct light has {} points, the run {}",
                d.irradiance.len(),
                points.len()
            )))
        }
        _ => {}
    }
    let mut plan = plan(scene, bvh, points, options, Shard::WHOLE, direct, progress)?;
    if plan.method == Method::PhotonMap {
        return Ok(photon_map(&mut plan, points, options, progress));
    }
    let part = trace_batches(plan, scene, bvh, points, options, Shard::WHOLE, progress)?;
    finish(std::slice::from_ref(&part))
}

/// The part of a run that shard `shard` computes: the sums of its photon batches (and,
/// for shard 0, the support areas and direct light every shard shares), for [`finish`]
/// to combine with the other shards' parts into exactly the one-machine [`estimate`].
pub fn estimate_shard(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    options: &Options,
    shard: Shard,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Partial, EstimateError> {
    if options.target_error.is_some() {
        return Err(EstimateError::Input(
            "--target-error stops after the batches that reach it, which a shard cannot know ahead of the others: run without --shard, or give --photons instead".into(),
        ));
    }
    if options.rays.is_some() {
        return Err(EstimateError::Input(
            "--rays: a ray file is read whole by each run; shard a run that traces its photons"
                .into(),
        ));
    }
    if shard.count as usize > options.batches {
        return Err(EstimateError::Input(format!(
            "--shard {shard}: a run has {} photon batches and a shard takes whole batches; give --batches {} or more",
            options.batches, shard.count
        )));
    }
    if options.method == MethodChoice::Fixed(Method::PhotonMap) {
        return Err(EstimateError::Input(
            "--method photon-map: k nearest neighbours do not add up over photons, so its runs cannot be sharded".into(),
        ));
    }
    let plan = plan(scene, bvh, points, options, shard, None, progress)?;
    trace_batches(plan, scene, bvh, points, options, shard, progress)
}

/// What the pipeline fixes before it traces the batches: the same in every shard.
struct Plan<'a> {
    tracer: Tracer<'a>,
    settings: TraceSettings,
    /// A ray file's photon count and its rays split by batch.
    file_rays: Option<(u64, Vec<RaySet>)>,
    photons: u64,
    depth_from: u8,
    radius: f32,
    method: Method,
    stream: bool,
    discs: Vec<crate::geom::disc::Disc>,
    support: DiscSupport,
    /// Computed only where it is needed: the whole run, or shard 0.
    direct: Option<DirectLight>,
    notes: Vec<String>,
    stats: serde_json::Map<String, serde_json::Value>,
    phases: PhaseClock,
}

/// Radius, method, memory checks, supports and (for the shard carrying it) direct light.
fn plan<'a>(
    scene: &'a Scene,
    bvh: &'a TriangleScene,
    points: &Points,
    options: &Options,
    shard: Shard,
    direct: Option<&DirectLight>,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Plan<'a>, EstimateError> {
    if !(2..=MAX_BATCHES).contains(&options.batches) {
        return Err(EstimateError::Input(format!(
            "{} photon batches; a run takes 2 to {MAX_BATCHES}",
            options.batches
        )));
    }
    let mut phases = PhaseClock::start();
    let mut notes = Vec::new();
    let mut stats = serde_json::Map::new();
    let scene_name = scene.source.display().to_string();
    let depth_from = min_depth(options.direct);
    let tracer = Tracer::new(scene, bvh);
    let settings = TraceSettings {
        photons: options.photons,
        seed: options.seed,
        max_bounces: options.max_bounces,
    };
    if options.rays.is_none() && tracer.emitters().is_empty() && options.photons > 0 {
        return Err(EstimateError::Input(format!(
            "{scene_name}: the scene has no lights and no emissive surfaces: {}",
            crate::scene::NO_LIGHT_ADVICE
        )));
    }

    // A ray file is read once, up front: its counts replace the pilot's.
    let file_rays = match &options.rays {
        Some(path) => {
            let (header, rays) =
                read_ray_file(path).map_err(|e| EstimateError::Input(e.to_string()))?;
            if header.scene_hash != scene.content_hash() {
                return Err(EstimateError::Input(format!(
                    "{}: these rays were traced in another scene (or another version of {scene_name})",
                    path.display()
                )));
            }
            stats.insert("photons".into(), json!(header.photons));
            Some((
                header.photons,
                batches::split(&rays, depth_from, options.batches),
            ))
        }
        None => None,
    };
    let photons = file_rays.as_ref().map_or(options.photons, |(p, _)| *p);
    let counts = match &file_rays {
        Some((p, parts)) => SegmentCounts::of(parts, *p),
        None => {
            // Every k-th photon of the run itself, so the pilot sees the run's emitters.
            let subset = PhotonSubset {
                first: 0,
                step: (photons / PILOT_PHOTONS).max(1),
            };
            let (rays, _) = trace_subset(&tracer, &settings, subset, depth_from, &|_| {});
            SegmentCounts::of(std::slice::from_ref(&rays), subset.len(photons))
        }
    };
    let segments = counts.segments_per_photon * photons as f64;

    let radius = match options.radius {
        Radius::Absolute(r) => r,
        Radius::Relative(f) => f * scene.bounds.diagonal(),
        Radius::Auto => {
            let auto = auto_radius(scene, photons, counts.landings_per_photon);
            notes.push(format!(
                "radius auto: d = {:.5} m, for ~{:.0} crossings per disc at {:.4e} landings/m²",
                auto.radius, auto.crossings_per_disc, auto.landing_density
            ));
            stats.insert(
                "radius_auto".into(),
                json!({"landing_density_per_m2": auto.landing_density,
                       "crossings_per_disc": auto.crossings_per_disc}),
            );
            auto.radius
        }
    };
    if !(radius.is_finite() && radius > 0.0) {
        return Err(EstimateError::Input(format!(
            "{scene_name}: --radius {} gives {radius} m for this scene; give an absolute radius",
            options.radius
        )));
    }
    phases.lap("setup_seconds");

    // Points a hair off their surface (taken from another copy of the scene) would read as
    // sealed: the discs and the direct light are computed at the snapped points, while the
    // caller's points, and so the output, keep the coordinates the user gave.
    let snapped = crate::detp::snap::snap_to_surfaces(points, scene, bvh);
    notes.extend(snapped.notes(points, scene));
    stats.insert(
        "snap".into(),
        json!({"moved": snapped.moved, "largest_move_m": snapped.largest_move,
               "tolerance_m": snapped.tolerance, "outside_bounds": snapped.outside_bounds.len()}),
    );
    let on_surfaces = Points {
        positions: snapped.positions,
        ..points.clone()
    };
    let points = &on_surfaces;
    let discs = points.discs(radius);
    let spacing = points.mean_spacing();
    let auto_choice = select::choose(
        spacing,
        radius,
        segments,
        scene.bounding_radius(),
        options.q,
    );
    stats.insert("method_auto".into(), json!(auto_choice.method.name()));
    let method = match options.method {
        MethodChoice::Fixed(m) => m,
        MethodChoice::Auto => {
            notes.push(format!(
                "method auto: {} ({})",
                auto_choice.method, auto_choice.reason
            ));
            auto_choice.method
        }
    };
    let stream = method == Method::DiscEmbree && file_rays.is_none();
    let threads = rayon::current_num_threads();
    // Batches are traced one at a time (the photon map keeps them all).
    let held = if method == Method::PhotonMap {
        segments
    } else {
        segments / options.batches as f64
    };
    let ray_bytes = if stream || file_rays.is_some() {
        0.0
    } else {
        held * BYTES_PER_SEGMENT as f64
    };
    if !stream && file_rays.is_none() {
        check_memory(
            &format!("storing the rays of {photons} photons"),
            ray_bytes,
            options.memory_limit,
            "lower --photons, or use --method disc-embree, which streams rays instead of storing them",
        )?;
    }
    let index_advice = match method {
        Method::DiscOctree => "lower --depth or --radius, or use --method disc-embree",
        Method::SphereCache | Method::PhotonMap | Method::Landing => "lower --photons",
        _ => "use fewer points (--samples, --points)",
    };
    let index_bytes = memory::index_bytes(
        &IndexPlan {
            method,
            points: discs.len(),
            segments: held,
            radius,
            octree_depth: options.octree_depth,
            q: options.q,
            threads,
        },
        scene,
    );
    check_memory(
        &format!("the {} index over {} points", method, discs.len()),
        index_bytes,
        options.memory_limit,
        index_advice,
    )?;
    stats.insert(
        "planned_memory_bytes".into(),
        json!({"rays": ray_bytes, "index": index_bytes}),
    );

    let support = if options.clip_sectors > 0 && method.is_detp() {
        progress(Progress::Begin {
            phase: "clipping discs",
            total: discs.len() as u64,
            unit: "discs",
        });
        let s = DiscSupport::clipped(&discs, scene, bvh, options.clip_sectors, &|n| {
            progress(Progress::Advance(n))
        });
        progress(Progress::End);
        stats.insert(
            "clip".into(),
            json!({"sectors": s.sectors(), "rays": s.rays_cast(), "sealed_points": s.sealed()}),
        );
        s
    } else {
        DiscSupport::whole(&discs)
    };
    phases.lap("clip_seconds");

    let direct = match options.direct {
        DirectMode::ShadowRays if direct.is_some() => direct.cloned(),
        DirectMode::ShadowRays if shard.carries_shared() => {
            progress(Progress::Begin {
                phase: "direct light",
                total: points.len() as u64,
                unit: "points",
            });
            let d = direct_irradiance(
                scene,
                bvh,
                &points.positions,
                &points.normals,
                options.direct_samples,
                options.seed,
                &|n| progress(Progress::Advance(n)),
            );
            progress(Progress::End);
            stats.insert(
                "direct".into(),
                json!({"shadow_rays": d.shadow_rays, "area_samples": d.area_samples,
                       "shadow_rays_per_point": d.shadow_rays as f64 / points.len().max(1) as f64}),
            );
            Some(d)
        }
        DirectMode::ShadowRays | DirectMode::Detp => None,
    };
    phases.lap("direct_seconds");
    stats.insert("mean_spacing_m".into(), json!(spacing));
    stats.insert("seed".into(), json!(options.seed));
    stats.insert("q".into(), json!(options.q));
    stats.insert("direct_light".into(), json!(options.direct.to_string()));
    stats.insert("counted_from_bounce".into(), json!(depth_from));
    Ok(Plan {
        tracer,
        settings,
        file_rays,
        photons,
        depth_from,
        radius,
        method,
        stream,
        discs,
        support,
        direct,
        notes,
        stats,
        phases,
    })
}

/// The photon map: k nearest landings over all batches at once (they do not add up
/// over batches, so this estimator has no standard error of its own and no shards).
fn photon_map(
    plan: &mut Plan,
    points: &Points,
    options: &Options,
    progress: &(dyn Fn(Progress) + Sync),
) -> Estimate {
    let mut traced = TraceStats::default();
    progress(Progress::Begin {
        phase: "tracing and estimating",
        total: plan.photons,
        unit: "photons",
    });
    let advance = |n: u64| progress(Progress::Advance(n));
    let mut all = RaySet::default();
    let mut batch = RaySet::default();
    for b in 0..options.batches {
        let rays = match &plan.file_rays {
            Some((_, parts)) => &parts[b],
            None => {
                traced.add(&trace_subset_into(
                    &plan.tracer,
                    &plan.settings,
                    batches::subset(b, options.batches),
                    plan.depth_from,
                    &advance,
                    &mut batch,
                ));
                &batch
            }
        };
        all.append(rays);
    }
    progress(Progress::End);
    plan.phases.lap("trace_seconds");
    let map = PhotonMap::build(&all);
    plan.phases.lap("index_build_seconds");
    let k = match options.k {
        Neighbours::Fixed(k) => k,
        Neighbours::Auto => {
            let k = auto_k(plan.photons);
            plan.notes.push(format!(
                "k auto: {k} nearest landings, {AUTO_K_AT_1E6}·(N/10⁶)^(2/3) for N = {} photons",
                plan.photons
            ));
            k
        }
    };
    let mut e = map.irradiance(&all, &points.positions, &points.normals, k);
    plan.phases.lap("query_seconds");
    let mut stats = std::mem::take(&mut plan.stats);
    stats.insert("landings".into(), json!(map.landings()));
    stats.insert("k".into(), json!(k));
    // k nearest neighbours do not add up over batches: no standard error of their own.
    let mut se = vec![DVec3::ZERO; e.len()];
    add_direct(plan.direct.as_ref(), &mut e, &mut se);
    if points.is_empty() {
        e.clear();
        se.clear();
    }
    if plan.file_rays.is_none() {
        stats.insert("photons".into(), json!(traced.photons));
        stats.insert("segments_traced".into(), json!(traced.segments));
    }
    stats.insert("segments".into(), json!(all.len()));
    stats.insert("method".into(), json!(Method::PhotonMap.name()));
    stats.insert("radius_m".into(), json!(plan.radius));
    stats.insert("threads".into(), json!(rayon::current_num_threads()));
    stats.insert(
        "phases".into(),
        serde_json::Value::Object(std::mem::take(&mut plan.phases.seconds)),
    );
    Estimate {
        irradiance: e,
        standard_error: se,
        method: Method::PhotonMap,
        radius: plan.radius,
        notes: std::mem::take(&mut plan.notes),
        stats,
    }
}

/// Irradiance and standard error per point from the batches done so far (areas from the
/// supports), with the direct light added.
fn combine(
    sums: &BatchSums,
    areas: &[f64],
    direct: Option<&DirectLight>,
    points: usize,
) -> (Vec<DVec3>, Vec<DVec3>) {
    let (mut e, mut se) = sums.irradiance(areas);
    if sums.done() == 0 {
        e = vec![DVec3::ZERO; points];
        se = e.clone();
    }
    add_direct(direct, &mut e, &mut se);
    (e, se)
}

/// Traces and queries the batches of `shard` (all of them for the whole run, stopping
/// early at a target error), batch by batch, into a [`Partial`].
fn trace_batches(
    mut plan: Plan,
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    options: &Options,
    shard: Shard,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Partial, EstimateError> {
    let method = plan.method;
    let batches = options.batches;
    let mine: Vec<usize> = shard.batches(batches).collect();
    let mut sums = BatchSums::new(batches);
    let mut held = Vec::new();
    let mut counts = PartCounts::default();
    let mut traced = TraceStats::default();
    let areas = plan.support.areas().to_vec();
    // --target-error (whole runs only) stops once the batches done reach it.
    let enough = |sums: &BatchSums| {
        options.target_error.is_some_and(|t| {
            sums.done() >= 4 && {
                let (e, se) = combine(sums, &areas, plan.direct.as_ref(), points.len());
                batches::p95_relative_error(&e, &se) <= t
            }
        })
    };
    let photons_here: u64 = mine
        .iter()
        .map(|&b| batches::subset(b, batches).len(plan.photons))
        .sum();
    progress(Progress::Begin {
        phase: if plan.stream {
            "tracing into discs"
        } else {
            "tracing and estimating"
        },
        total: photons_here,
        unit: "photons",
    });
    let advance = |n: u64| progress(Progress::Advance(n));
    let mut index_report = None;
    if plan.stream {
        let disc_scene = DiscScene::new(bvh.device(), plan.discs.clone())
            .map_err(|e| EstimateError::Internal(e.to_string()))?;
        plan.phases.lap("index_build_seconds");
        for &b in &mine {
            let (c, t) = disc_index::estimate_streaming(
                &plan.tracer,
                &plan.settings,
                &disc_scene,
                &plan.support,
                batches::subset(b, batches),
                plan.depth_from,
                &advance,
            );
            traced.add(&t);
            counts.tests += c.tests;
            counts.crossings += c.crossings;
            held.push(b);
            sums.push(c.power);
            if enough(&sums) {
                break;
            }
        }
        progress(Progress::End);
        plan.phases.lap("trace_and_query_seconds");
    } else {
        // Stored rays, batch by batch: a DETP index built once over the discs, or (the
        // landing estimator) each batch's landings in a k-d tree.
        let built = if method == Method::Landing {
            None
        } else {
            let method_settings = MethodSettings {
                q: options.q,
                octree_depth: options.octree_depth,
                scene_radius: scene.bounding_radius(),
            };
            Some(
                BuiltMethod::build(
                    method,
                    &plan.discs,
                    &plan.support,
                    &method_settings,
                    bvh.device(),
                )
                .map_err(|e| EstimateError::Internal(e.to_string()))?,
            )
        };
        plan.phases.lap("index_build_seconds");
        // One store for every batch: its pages are the system's to provide once, not once
        // a batch.
        let mut batch = RaySet::default();
        for &b in &mine {
            let rays = match &plan.file_rays {
                Some((_, parts)) => {
                    advance(plan.photons.div_ceil(batches as u64));
                    &parts[b]
                }
                None => {
                    traced.add(&trace_subset_into(
                        &plan.tracer,
                        &plan.settings,
                        batches::subset(b, batches),
                        plan.depth_from,
                        &advance,
                        &mut batch,
                    ));
                    &batch
                }
            };
            counts.stored_segments += rays.len() as u64;
            let power = match &built {
                Some(built) => {
                    let (c, r) = built.query(rays, false);
                    counts.tests += c.tests;
                    counts.crossings += c.crossings;
                    index_report = Some((b, index_json(Some(r))));
                    c.power
                }
                None => {
                    let (power, counted) = LandingTree::build(rays).power_within(
                        rays,
                        &points.positions,
                        &points.normals,
                        plan.radius,
                    );
                    counts.crossings += counted;
                    power
                }
            };
            held.push(b);
            sums.push(power);
            if enough(&sums) {
                break;
            }
        }
        progress(Progress::End);
        plan.phases.lap("trace_and_query_seconds");
        if built.is_some() && index_report.is_none() {
            index_report = Some((0, index_json(None)));
        }
    }
    counts.photons_traced = traced.photons;
    counts.segments_traced = traced.segments;
    let shared = shard.carries_shared().then(|| Shared {
        areas: areas.clone(),
        direct: plan.direct.take(),
    });
    Ok(Partial {
        shard,
        batches,
        photons: plan.photons,
        points: points.len(),
        method,
        radius: plan.radius,
        streamed: plan.stream,
        from_ray_file: plan.file_rays.is_some(),
        notes: plan.notes,
        setup_stats: plan.stats,
        counts,
        index_report,
        phases: plan.phases.seconds,
        shared,
        sums: held.into_iter().zip(sums.sums).collect(),
    })
}

/// The estimate from the parts of one run: its batches in order (a prefix of them where
/// a target error stopped the run), the shared parts from shard 0. One part of shard
/// 0/1 is the whole run; the parts of shards 0/N … N−1/N give the same bits, since each
/// batch's sums are the same numbers either way and are combined in the same order.
pub fn finish(parts: &[Partial]) -> Result<Estimate, EstimateError> {
    let Some(first) = parts.iter().find(|p| p.shared.is_some()) else {
        return Err(EstimateError::Internal(
            "no part carries the shared per-point data (shard 0)".into(),
        ));
    };
    let shared = first.shared.as_ref().expect("found with shared data");
    let batches = first.batches;
    let mut by_batch: Vec<Option<&Vec<DVec3>>> = vec![None; batches];
    for part in parts {
        for (b, power) in &part.sums {
            if *b >= batches || by_batch[*b].replace(power).is_some() {
                return Err(EstimateError::Internal(format!(
                    "batch {b} is missing from or repeated in the parts"
                )));
            }
        }
    }
    let mut sums = BatchSums::new(batches);
    for power in by_batch.iter().map_while(|p| *p) {
        sums.push(power.clone());
    }
    let (mut e, mut se) = combine(&sums, &shared.areas, shared.direct.as_ref(), first.points);
    if first.points == 0 {
        e.clear();
        se.clear();
    }
    let mut counts = PartCounts::default();
    let mut phases = serde_json::Map::new();
    for part in parts {
        counts.add(&part.counts);
        for (name, seconds) in &part.phases {
            let total = phases.get(name).and_then(|v| v.as_f64()).unwrap_or(0.0)
                + seconds.as_f64().unwrap_or(0.0);
            phases.insert(name.clone(), json!(total));
        }
    }
    let method = first.method;
    let mut stats = first.setup_stats.clone();
    if let Some((_, report)) = parts
        .iter()
        .filter_map(|p| p.index_report.as_ref())
        .max_by_key(|(b, _)| *b)
    {
        stats.insert("index".into(), report.clone());
    }
    if first.streamed {
        stats.insert("streamed".into(), json!(true));
    }
    if !first.from_ray_file {
        stats.insert("photons".into(), json!(counts.photons_traced));
        stats.insert("segments_traced".into(), json!(counts.segments_traced));
    }
    stats.insert(
        "segments".into(),
        json!(if first.streamed {
            counts.segments_traced
        } else {
            counts.stored_segments
        }),
    );
    if method.is_detp() {
        stats.insert("ray_disc_tests".into(), json!(counts.tests));
        stats.insert("crossings".into(), json!(counts.crossings));
    }
    if method == Method::Landing {
        stats.insert("landings_within_radius".into(), json!(counts.crossings));
    }
    stats.insert("batches".into(), json!(sums.done()));
    stats.insert(
        "photons_used".into(),
        json!(first.photons as f64 * sums.done() as f64 / batches as f64),
    );
    stats.insert(
        "p95_relative_standard_error".into(),
        json!(batches::p95_relative_error(&e, &se)),
    );
    stats.insert("method".into(), json!(method.name()));
    stats.insert("radius_m".into(), json!(first.radius));
    stats.insert("threads".into(), json!(rayon::current_num_threads()));
    stats.insert("phases".into(), serde_json::Value::Object(phases));
    Ok(Estimate {
        irradiance: e,
        standard_error: se,
        method,
        radius: first.radius,
        notes: first.notes.clone(),
        stats,
    })
}

/// Adds the direct light and its standard error (independent of DETP's) to `e`, `se`.
fn add_direct(direct: Option<&direct::DirectLight>, e: &mut [DVec3], se: &mut [DVec3]) {
    if let Some(d) = direct {
        for (p, (e, se)) in e.iter_mut().zip(se.iter_mut()).enumerate() {
            *e += d.irradiance[p];
            *se = (*se * *se + d.standard_error[p] * d.standard_error[p]).map(f64::sqrt);
        }
    }
}

fn index_json(report: Option<IndexReport>) -> serde_json::Value {
    match report {
        Some(IndexReport::SphereCache(s)) => {
            json!({"spheres": s.spheres, "capped": s.capped, "rebuilds": s.rebuilds,
            "sphere_tests": s.sphere_tests, "peak_chain_segments": s.peak_chain_segments})
        }
        Some(IndexReport::DiscEmbree { discs }) => json!({"discs": discs}),
        Some(IndexReport::DiscOctree {
            depth,
            nodes,
            references,
            bytes,
        }) => {
            json!({"depth": depth, "nodes": nodes, "references": references, "memory_bytes": bytes})
        }
        _ => json!({}),
    }
}
