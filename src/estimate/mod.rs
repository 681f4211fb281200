//! The estimation pipeline: irradiance at points, from a scene, its triangle BVH and
//! options, as plain data — what `detp irradiance`, `render`, `compare` and `batch` share.
//!
//! ```text
//! plan      options ─► outer radius d (fixed, or from the photon density) and its nested
//!                      levels d/2ˡ ─► points a hair off their surface snapped onto it
//!                  ─► discs ─► supports (clipped, per level)
//!                  ─► method (fixed, or from r = Δx/d) ─► memory checks
//!                  ─► direct light by shadow rays (or none: the paper's pure DETP)
//!                  ─► paths at the points by other geometry (near)
//! batches   16 interleaved photon batches: trace (or split a ray file) and query, or
//!           stream into the disc BVH, into per-point ring sums; stop early at a target error
//! finish    per point: the radius its own crossings allow (radius), E = E_direct + mean
//!           of the batches there, se from both, the bias that remains, and the paths
//!           weighed in by their error bars (near)
//! ```
//!
//! One file a stage — `plan`, `batches`, `finish`, with the per-point statistics in
//! `radius` and the paths in `near` — and plain data between them (`plan::Plan`,
//! [`Partial`]). A run may be split by its batches (`partial`): [`estimate_shard`]
//! computes one shard's batches, and [`finish`] combines the parts of all shards — or the
//! one part of a whole run — into the estimate, so that both give the same bits.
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

mod batches;
pub mod clip_file;
pub mod direct;
mod finish;
pub mod near;
pub mod partial;
mod plan;
pub mod radius;

use crate::detp::batches::BATCHES;
use crate::detp::clip::ClipShare;
use crate::detp::memory;
use crate::detp::points::{Points, Radius};
use crate::detp::Method;
use crate::embree::TriangleScene;
use crate::scene::Scene;
use direct::{DirectLight, DirectSamples};
pub use finish::{finish, finish_in_blocks};
use glam::DVec3;
pub use partial::{PartCounts, Partial, Shard, Shared};
pub use plan::{
    auto_k, auto_radius, AutoRadius, AUTO_CROSSINGS_AT_1E6, AUTO_K_AT_1E6, AUTO_LEVELS,
    AUTO_MAX_RADIUS_SHARE, FIXED_LEVELS,
};
pub use plan::{ClipStage, KeptRays};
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
    /// Stop tracing batches once the 95th-percentile relative stated error (standard error
    /// and estimated bias together) is below this.
    pub target_error: Option<f64>,
    pub direct: DirectMode,
    pub direct_samples: DirectSamples,
    /// Sectors each disc is clipped in; 0: whole discs (the paper's).
    pub clip_sectors: u32,
    /// Interleaved photon batches (2 to [`MAX_BATCHES`]): their spread gives the standard
    /// error, and a shard takes whole batches.
    pub batches: usize,
    /// Keep the run's traced rays in its estimate ([`Estimate::kept_rays`]) where they fit
    /// in half of `memory_limit`, for a run over the same photons at other points.
    pub keep_rays: bool,
    /// An earlier run's rays, counted instead of tracing: the same photons, radius and
    /// batches as that run (the same options but the points).
    pub kept_rays: Option<KeptRays>,
    /// Paths at the points with other geometry within the outer radius, combined with
    /// their DETP values ([`near`]).
    pub near_paths: NearPathCount,
}

/// How many points by other geometry take paths ([`near`]), and how many each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NearPathCount {
    /// [`near::AUTO_PATHS_PER_POINT`] paths at each, the nearest geometry first, within a
    /// budget of a path per [`near::PHOTONS_PER_AUTO_PATH`] photons; none with a peer.
    Auto,
    /// This many paths at every such point (0: none).
    Fixed(u32),
}

impl std::fmt::Display for NearPathCount {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            NearPathCount::Auto => write!(f, "auto"),
            NearPathCount::Fixed(n) => write!(f, "{n}"),
        }
    }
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
            keep_rays: false,
            kept_rays: None,
            near_paths: NearPathCount::Auto,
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

/// Irradiance per point with its error bar — the statistical standard error and the
/// estimated bias that remains — and what the run measured.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// Total irradiance per point (W/m², RGB).
    pub irradiance: Vec<DVec3>,
    /// Statistical standard error (W/m², RGB): the batches' spread, with the direct light's.
    pub standard_error: Vec<DVec3>,
    /// Estimated |bias| of the disc at the point's radius (W/m², RGB); NaN for the peers,
    /// which estimate none.
    pub bias: Vec<DVec3>,
    /// The disc radius each point was estimated at (m): d/2ˡ for its chosen level l.
    pub disc_radius: Vec<f32>,
    /// The part of `irradiance` and of its standard error that came from shadow rays, per
    /// point; None when DETP counts all light (`--direct detp`).
    pub direct: Option<DirectLight>,
    pub method: Method,
    /// Outer disc radius d (m): every disc is indexed at it.
    pub radius: f32,
    /// Lines worth telling the user (the automatic choices and why).
    pub notes: Vec<String>,
    /// Counts and seconds per phase, as JSON values.
    pub stats: serde_json::Map<String, serde_json::Value>,
    /// The traced rays, where `Options::keep_rays` asked for them and they fitted.
    pub kept_rays: Option<KeptRays>,
}

impl Estimate {
    /// √(se² + bias²) per point and channel (W/m²): the error bar that covers bias as well
    /// as noise; the standard error alone where no bias is estimated (the peers).
    pub fn stated_error(&self) -> Vec<DVec3> {
        radius::stated_error(&self.standard_error, &self.bias)
    }

    /// Keeps the first `points` points (the ones asked for, when more were estimated).
    pub fn truncate(&mut self, points: usize) {
        self.irradiance.truncate(points);
        self.standard_error.truncate(points);
        self.bias.truncate(points);
        self.disc_radius.truncate(points);
        if let Some(d) = &mut self.direct {
            d.irradiance.truncate(points);
            d.standard_error.truncate(points);
        }
    }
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
/// [`direct::direct_irradiance`] when `direct` is given (for `--direct shadow-rays` only): what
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
    let mut plan = plan::plan(
        scene,
        bvh,
        points,
        options,
        Shard::WHOLE,
        direct,
        None,
        progress,
    )?;
    if plan.method == Method::PhotonMap {
        return Ok(batches::photon_map(&mut plan, points, options, progress));
    }
    let (part, kept) =
        batches::trace_batches(plan, scene, bvh, points, options, Shard::WHOLE, progress)?;
    let mut estimate = finish(std::slice::from_ref(&part))?;
    estimate.kept_rays = kept;
    Ok(estimate)
}

/// The part of a run that shard `shard` computes: the sums of its photon batches (and,
/// for shard 0, the support areas), for [`finish`] to combine with the other shards'
/// parts into exactly the one-machine [`estimate`]. With `clipped`, the discs' supports
/// are put together from a clip stage's shares ([`clip_shard`]) instead of clipped here.
pub fn estimate_shard(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    options: &Options,
    shard: Shard,
    clipped: Option<&[ClipShare]>,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Partial, EstimateError> {
    check_shardable(options, shard)?;
    let plan = plan::plan(scene, bvh, points, options, shard, None, clipped, progress)?;
    Ok(batches::trace_batches(plan, scene, bvh, points, options, shard, progress)?.0)
}

/// Shard `shard`'s share of a sharded run's clipping — the discs i with i mod N = I —, the
/// job's first stage: every trace shard then puts the N shares together
/// ([`estimate_shard`] with `clipped`) instead of clipping every disc itself. The share is
/// None when the run does not clip (`--clip-sectors 0`, or a method without discs).
pub fn clip_shard(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    options: &Options,
    shard: Shard,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<ClipStage, EstimateError> {
    check_shardable(options, shard)?;
    plan::clip_stage(scene, bvh, points, options, shard, progress)
}

/// Refuses the options a sharded run cannot have.
fn check_shardable(options: &Options, shard: Shard) -> Result<(), EstimateError> {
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
    Ok(())
}
