//! Planning a run: what every shard fixes before it traces — the photons (traced, read
//! from a ray file, or an earlier run's [`KeptRays`]), the outer radius and the nested
//! levels below it, the method, the memory it will take, the discs' supports, and (where
//! it is carried) the direct light.
//! Everything here is a deterministic function of the scene, the points and the options,
//! so every shard plans the same run. A sharded job's clip stage ([`clip_stage`]) plans up
//! to the discs and clips only its share of them; its trace shards take the supports from
//! the stage's shares instead of clipping. Nothing is traced for the estimate itself (only
//! the pilot that measures the landing density), nothing is printed or written.

use super::direct::{direct_irradiance_of_shard, DirectLight};
use super::near::{self, near_paths, NearPaths};
use super::radius::RadiusRule;
use super::{
    check_memory, DirectMode, EstimateError, MethodChoice, Options, PhaseClock, Progress, Shard,
    MAX_BATCHES,
};
use crate::detp::batches;
use crate::detp::clip::{ClipShare, DiscSupport, Proofs};
use crate::detp::memory::{self, IndexPlan};
use crate::detp::points::{Points, Radius};
use crate::detp::{select, Method};
use crate::embree::TriangleScene;
use crate::geom::disc::Disc;
use crate::photon::{
    read_ray_file, trace_subset, PhotonSubset, RaySet, TraceSettings, Tracer, BYTES_PER_SEGMENT,
};
use crate::scene::Scene;
use glam::DVec3;
use serde_json::json;
use std::sync::Arc;

type Stats = serde_json::Map<String, serde_json::Value>;

/// Expected DETP crossings per disc that `--radius auto` aims at for 10⁶ photons, at its
/// outer radius; it grows as N^(2/3), so d shrinks as N^(-1/6): bias (∝ d²) and noise
/// (∝ 1/(d·√N)) then fall together as N^(-1/3) — the error keeps falling with photons,
/// without a floor. Chosen by measurement (docs/methods.md, "Parameters that follow the
/// error"); each point then shrinks its own disc where bias shows ([`super::radius`]).
pub const AUTO_CROSSINGS_AT_1E6: f64 = 800.0;
/// The photon map's k for 10⁶ photons under `--k auto`; it grows as N^(2/3), like the
/// crossings per disc of `--radius auto`, so that r_k shrinks as N^(-1/6) and the photon
/// map's noise (1/√k) and bias (∝ r_k²) fall together instead of the noise staying at
/// 1/√k. Chosen by measurement (docs/speed-against-error.md).
pub const AUTO_K_AT_1E6: f64 = 400.0;
/// `--radius auto` never exceeds this share of the scene's diagonal.
pub const AUTO_MAX_RADIUS_SHARE: f32 = 0.05;
/// Nested radii d, d/2, … d/32 a disc counts its crossings at under `--radius auto`: a
/// pocket between objects a few centimetres apart needs discs ~30× smaller than an open
/// surface's (docs/methods.md, "A radius for each point").
pub const AUTO_LEVELS: usize = 6;
/// Nested radii under a fixed `--radius`: the paper's disc, and half of it for the bias
/// estimate.
pub const FIXED_LEVELS: usize = 2;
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
pub(super) struct SegmentCounts {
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

/// A whole run's traced rays, batch by batch, with what its pilot measured: a run over the
/// same photons at other points (`Options::kept_rays`) counts them instead of tracing the
/// photons again, and sizes its radius exactly as the run that traced them did, so it
/// gives the same bits as tracing again would (the stored and streamed queries are the
/// same sums). Cloning shares the rays.
#[derive(Clone)]
pub struct KeptRays {
    /// What traced them (photons, seed, bounces), from which depth, in how many batches:
    /// a run over them must ask for the same.
    settings: TraceSettings,
    depth_from: u8,
    counts: SegmentCounts,
    parts: Arc<Vec<RaySet>>,
}

impl KeptRays {
    pub(super) fn new(
        settings: TraceSettings,
        depth_from: u8,
        counts: SegmentCounts,
        parts: Vec<RaySet>,
    ) -> KeptRays {
        KeptRays {
            settings,
            depth_from,
            counts,
            parts: Arc::new(parts),
        }
    }

    /// Segments kept, over all batches.
    pub fn segments(&self) -> usize {
        self.parts.iter().map(RaySet::len).sum()
    }
}

/// The same rays, not equal ones: comparing segment by segment would cost a pass over
/// them for what only their origin decides.
impl PartialEq for KeptRays {
    fn eq(&self, other: &KeptRays) -> bool {
        Arc::ptr_eq(&self.parts, &other.parts)
    }
}

impl std::fmt::Debug for KeptRays {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "KeptRays {{ photons: {}, batches: {}, segments: {} }}",
            self.settings.photons,
            self.parts.len(),
            self.segments()
        )
    }
}

/// The segment depth DETP starts counting at.
fn min_depth(direct: DirectMode) -> u8 {
    match direct {
        DirectMode::ShadowRays => 1,
        DirectMode::Detp => 0,
    }
}

/// What the pipeline fixes before it traces the batches: the same in every shard.
pub(super) struct Plan<'a> {
    pub tracer: Tracer<'a>,
    pub settings: TraceSettings,
    /// A ray file's (or an earlier run's kept) photon count and its rays split by batch.
    pub file_rays: Option<(u64, Arc<Vec<RaySet>>)>,
    /// Keep each batch's traced rays for [`KeptRays`] (stored batches, all in memory).
    pub keep_rays: bool,
    /// What the pilot (or the ray file) measured: kept with the rays, so that a run over
    /// them sizes its radius exactly as this one did.
    pub counts: SegmentCounts,
    pub photons: u64,
    pub depth_from: u8,
    /// The outer radius d (m): every disc is indexed at it.
    pub radius: f32,
    /// Nested radii d/2ˡ each disc counts its crossings at.
    pub levels: usize,
    pub rule: RadiusRule,
    /// Each photon's emitted power (W, RGB): the most one crossing can carry before it
    /// bounces, the floor of every point's standard error ([`super::radius::choose`]).
    pub photon_power: DVec3,
    pub method: Method,
    pub stream: bool,
    pub discs: Vec<Disc>,
    pub support: DiscSupport,
    /// Computed only where it is needed: the whole run, or shard 0.
    pub direct: Option<DirectLight>,
    /// The paths of the shard's points by other geometry ([`super::near`]).
    pub near: Option<NearPaths>,
    pub notes: Vec<String>,
    pub stats: Stats,
    pub phases: PhaseClock,
}

/// The photons a run counts: a ray file's, split by batch, or the run's own, measured on a
/// pilot of every k-th photon (so the pilot sees the run's emitters).
struct PhotonSource {
    file_rays: Option<(u64, Arc<Vec<RaySet>>)>,
    photons: u64,
    counts: SegmentCounts,
}

fn photon_source(
    scene: &Scene,
    tracer: &Tracer,
    settings: &TraceSettings,
    options: &Options,
    depth_from: u8,
    stats: &mut Stats,
) -> Result<PhotonSource, EstimateError> {
    let scene_name = scene.source.display().to_string();
    if options.rays.is_none() && tracer.emitters().is_empty() && options.photons > 0 {
        return Err(EstimateError::Input(format!(
            "{scene_name}: the scene has no lights and no emissive surfaces: {}",
            crate::scene::NO_LIGHT_ADVICE
        )));
    }
    if let Some(kept) = &options.kept_rays {
        if kept.settings != *settings
            || kept.depth_from != depth_from
            || kept.parts.len() != options.batches
        {
            return Err(EstimateError::Internal(format!(
                "kept rays of {kept:?} ({:?}, from bounce {}) given to a run of {settings:?}, from bounce {depth_from}, in {} batches",
                kept.settings, kept.depth_from, options.batches
            )));
        }
        return Ok(PhotonSource {
            file_rays: Some((kept.settings.photons, Arc::clone(&kept.parts))),
            photons: kept.settings.photons,
            counts: kept.counts,
        });
    }
    let Some(path) = &options.rays else {
        let photons = options.photons;
        let subset = PhotonSubset {
            first: 0,
            step: (photons / PILOT_PHOTONS).max(1),
        };
        let (rays, _) = trace_subset(tracer, settings, subset, depth_from, &|_| {});
        return Ok(PhotonSource {
            file_rays: None,
            photons,
            counts: SegmentCounts::of(std::slice::from_ref(&rays), subset.len(photons)),
        });
    };
    let (header, rays) = read_ray_file(path).map_err(|e| EstimateError::Input(e.to_string()))?;
    if header.scene_hash != scene.content_hash() {
        return Err(EstimateError::Input(format!(
            "{}: these rays were traced in another scene (or another version of {scene_name})",
            path.display()
        )));
    }
    stats.insert("photons".into(), json!(header.photons));
    let parts = batches::split(&rays, depth_from, options.batches);
    Ok(PhotonSource {
        counts: SegmentCounts::of(&parts, header.photons),
        photons: header.photons,
        file_rays: Some((header.photons, Arc::new(parts))),
    })
}

/// The outer radius (m) and how each point's radius is chosen below it.
fn outer_radius(
    scene: &Scene,
    options: &Options,
    source: &PhotonSource,
    notes: &mut Vec<String>,
    stats: &mut Stats,
) -> Result<(f32, RadiusRule), EstimateError> {
    let (radius, rule) = match options.radius {
        Radius::Absolute(r) => (r, RadiusRule::Fixed),
        Radius::Relative(f) => (f * scene.bounds.diagonal(), RadiusRule::Fixed),
        Radius::Auto | Radius::Global => {
            let auto = auto_radius(scene, source.photons, source.counts.landings_per_photon);
            let per_point = options.radius == Radius::Auto;
            notes.push(if per_point {
                format!(
                    "radius auto: d ≤ {:.5} m, for ~{:.0} crossings per disc at {:.4e} landings/m², each point down to d/{} where bias shows",
                    auto.radius,
                    auto.crossings_per_disc,
                    auto.landing_density,
                    1u32 << (AUTO_LEVELS - 1)
                )
            } else {
                format!(
                    "radius global: d = {:.5} m at every point, for ~{:.0} crossings per disc at {:.4e} landings/m²",
                    auto.radius, auto.crossings_per_disc, auto.landing_density
                )
            });
            stats.insert(
                "radius_auto".into(),
                json!({"landing_density_per_m2": auto.landing_density,
                       "crossings_per_disc": auto.crossings_per_disc}),
            );
            let rule = if per_point {
                RadiusRule::PerPoint
            } else {
                RadiusRule::Fixed
            };
            (auto.radius, rule)
        }
    };
    if !(radius.is_finite() && radius > 0.0) {
        return Err(EstimateError::Input(format!(
            "{}: --radius {} gives {radius} m for this scene; give an absolute radius",
            scene.source.display(),
            options.radius
        )));
    }
    Ok((radius, rule))
}

/// The method (fixed, or from r = Δx/d) and whether it streams photons into the disc BVH.
#[allow(clippy::too_many_arguments)]
fn choose_method(
    points: &Points,
    radius: f32,
    segments: f64,
    keep: bool,
    scene: &Scene,
    options: &Options,
    notes: &mut Vec<String>,
    stats: &mut Stats,
) -> (Method, bool) {
    let spacing = points.mean_spacing();
    // The box tree stores a batch (or, keeping them, every batch) and filters one batch
    // at a time into lists: auto takes it only where both fit in half the memory limit.
    let batch = segments / options.batches as f64;
    let stored = if keep { segments } else { batch };
    let box_tree = IndexPlan {
        method: Method::BoxTree,
        points: points.len(),
        segments: batch,
        radius,
        octree_depth: options.octree_depth,
        q: options.q,
        threads: rayon::current_num_threads(),
    };
    let box_tree_bytes = stored * BYTES_PER_SEGMENT as f64 + memory::index_bytes(&box_tree, scene);
    let auto_choice = select::choose(
        spacing,
        radius,
        segments,
        scene.bounding_radius(),
        options.q,
        box_tree_bytes <= 0.5 * options.memory_limit as f64,
    );
    stats.insert("method_auto".into(), json!(auto_choice.method.name()));
    stats.insert("mean_spacing_m".into(), json!(spacing));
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
    let stream =
        matches!(method, Method::DiscEmbree | Method::DiscBvh) && !keep && !from_rays(options);
    (method, stream)
}

/// The nested radii a method's discs count at: the landing peer has one radius.
fn levels_of(method: Method, rule: RadiusRule) -> usize {
    match (method.is_detp(), rule) {
        (false, _) => 1,
        (true, RadiusRule::PerPoint) => AUTO_LEVELS,
        (true, RadiusRule::Fixed) => FIXED_LEVELS,
    }
}

/// Refuses a run whose rays, index or per-point sums would pass `--max-memory`.
#[allow(clippy::too_many_arguments)]
fn check_plan_memory(
    method: Method,
    stream: bool,
    keep: bool,
    discs: usize,
    levels: usize,
    radius: f32,
    segments: f64,
    scene: &Scene,
    options: &Options,
    stats: &mut Stats,
) -> Result<(), EstimateError> {
    let ray_bytes = check_ray_memory(method, stream, keep, segments, options)?;
    let index_bytes = check_index_memory(method, discs, radius, segments, scene, options)?;
    let sums_bytes = check_sums_memory(discs, levels, options)?;
    stats.insert(
        "planned_memory_bytes".into(),
        json!({"rays": ray_bytes, "index": index_bytes, "sums": sums_bytes}),
    );
    Ok(())
}

/// The bytes of the rays a run stores (none where it streams them or reads a ray file),
/// checked against the limit.
fn check_ray_memory(
    method: Method,
    stream: bool,
    keep: bool,
    segments: f64,
    options: &Options,
) -> Result<f64, EstimateError> {
    if stream || from_rays(options) {
        return Ok(0.0);
    }
    // Batches are traced one at a time (the photon map, and a run keeping its rays, keep
    // them all).
    let held = if method == Method::PhotonMap || keep {
        segments
    } else {
        segments / options.batches as f64
    };
    let ray_bytes = held * BYTES_PER_SEGMENT as f64;
    check_memory(
        &format!("storing the rays of {} photons", options.photons),
        ray_bytes,
        options.memory_limit,
        "lower --photons, or use --method disc-bvh or disc-embree, which stream rays instead of storing them",
    )?;
    Ok(ray_bytes)
}

/// The bytes of `method`'s index over `discs` discs, checked against the limit.
fn check_index_memory(
    method: Method,
    discs: usize,
    radius: f32,
    segments: f64,
    scene: &Scene,
    options: &Options,
) -> Result<f64, EstimateError> {
    let index_advice = match method {
        Method::DiscOctree => "lower --depth or --radius, or use --method disc-embree",
        Method::SphereCache | Method::PhotonMap | Method::Landing => "lower --photons",
        _ => "use fewer points (--samples, --points)",
    };
    // Only the photon map indexes every batch's segments; the others one batch at a time.
    let plan = IndexPlan {
        method,
        points: discs,
        segments: if method == Method::PhotonMap {
            segments
        } else {
            segments / options.batches as f64
        },
        radius,
        octree_depth: options.octree_depth,
        q: options.q,
        threads: rayon::current_num_threads(),
    };
    let index_bytes = memory::index_bytes(&plan, scene);
    check_memory(
        &format!("the {method} index over {discs} points"),
        index_bytes,
        options.memory_limit,
        index_advice,
    )?;
    Ok(index_bytes)
}

/// The bytes of every batch's ring sums, kept until the end (the selection pairs them),
/// checked against the limit and the crossing slots' 2³².
fn check_sums_memory(discs: usize, levels: usize, options: &Options) -> Result<f64, EstimateError> {
    let sums_bytes = (discs * levels * options.batches * 24) as f64;
    check_memory(
        &format!(
            "the per-point sums of {} batches at {levels} radii",
            options.batches
        ),
        sums_bytes,
        options.memory_limit,
        "use fewer points, fewer --batches, or a fixed --radius (2 radii instead of 6)",
    )?;
    if discs
        .checked_mul(levels)
        .is_none_or(|slots| slots > u32::MAX as usize)
    {
        return Err(EstimateError::Input(format!(
            "{discs} points at {levels} radii are more than 2³² crossing slots; use fewer points"
        )));
    }
    Ok(sums_bytes)
}

/// Each disc's support at `levels` nested radii: clipped by the geometry around it (the
/// default; here, or put together from a clip stage's `shares`) or whole.
#[allow(clippy::too_many_arguments)]
fn supports(
    discs: &[Disc],
    levels: usize,
    method: Method,
    scene: &Scene,
    bvh: &TriangleScene,
    options: &Options,
    shares: Option<&[ClipShare]>,
    progress: &(dyn Fn(Progress) + Sync),
    stats: &mut Stats,
) -> Result<DiscSupport, EstimateError> {
    if !clips(method, options) {
        return Ok(DiscSupport::whole(discs).with_levels(discs, levels));
    }
    let s = match shares {
        Some(shares) => DiscSupport::from_shares(discs, shares)
            .map_err(|e| EstimateError::Input(format!("--clipped: {e}")))?,
        None => {
            progress(Progress::Begin {
                phase: "clipping discs",
                total: discs.len() as u64,
                unit: "discs",
            });
            let s = DiscSupport::clipped(discs, scene, bvh, options.clip_sectors, &|n| {
                progress(Progress::Advance(n))
            });
            progress(Progress::End);
            s
        }
    };
    if s.sectors() != options.clip_sectors {
        return Err(EstimateError::Input(format!(
            "--clipped: the clip shares have {} sectors, the run {}",
            s.sectors(),
            options.clip_sectors
        )));
    }
    stats.insert(
        "clip".into(),
        json!({"sectors": s.sectors(), "rays": s.rays_cast(), "sealed_points": s.sealed()}),
    );
    Ok(s.with_levels(discs, levels))
}

/// The direct light by shadow rays at the points this shard owns (or as given, for the
/// whole run).
#[allow(clippy::too_many_arguments)]
fn direct_light(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    options: &Options,
    shard: Shard,
    given: Option<&DirectLight>,
    progress: &(dyn Fn(Progress) + Sync),
    stats: &mut Stats,
) -> Option<DirectLight> {
    match options.direct {
        DirectMode::ShadowRays if given.is_some() => given.cloned(),
        DirectMode::ShadowRays => {
            progress(Progress::Begin {
                phase: "direct light",
                total: shard.points(points.len()).count() as u64,
                unit: "points",
            });
            let d = direct_irradiance_of_shard(
                scene,
                bvh,
                &points.positions,
                &points.normals,
                options.direct_samples,
                options.seed,
                shard,
                &|n| progress(Progress::Advance(n)),
            );
            progress(Progress::End);
            stats.insert(
                "direct".into(),
                json!({"shadow_rays": d.shadow_rays, "area_samples": d.area_samples,
                       "shadow_rays_per_point": d.shadow_rays as f64 / d.irradiance.len().max(1) as f64}),
            );
            Some(d)
        }
        DirectMode::Detp => None,
    }
}

/// What a run fixes before its supports — the photons, radius, points on their
/// surfaces, discs and method —: the same in every shard and in the clip stage.
struct Front<'a> {
    tracer: Tracer<'a>,
    settings: TraceSettings,
    source: PhotonSource,
    /// Segments DETP will count, over the run (from the pilot).
    segments: f64,
    depth_from: u8,
    radius: f32,
    rule: RadiusRule,
    /// The points snapped onto their surfaces.
    points: Points,
    discs: Vec<Disc>,
    method: Method,
    stream: bool,
    /// Keep the traced rays (stored batches).
    keep: bool,
    levels: usize,
    notes: Vec<String>,
    stats: Stats,
    phases: PhaseClock,
}

/// Whether the run counts rays it does not trace: a ray file's or an earlier run's.
fn from_rays(options: &Options) -> bool {
    options.rays.is_some() || options.kept_rays.is_some()
}

fn front<'a>(
    scene: &'a Scene,
    bvh: &'a TriangleScene,
    points: &Points,
    options: &Options,
) -> Result<Front<'a>, EstimateError> {
    if !(2..=MAX_BATCHES).contains(&options.batches) {
        return Err(EstimateError::Input(format!(
            "{} photon batches; a run takes 2 to {MAX_BATCHES}",
            options.batches
        )));
    }
    let mut phases = PhaseClock::start();
    let mut notes = Vec::new();
    let mut stats = Stats::new();
    let depth_from = min_depth(options.direct);
    let tracer = Tracer::new(scene, bvh);
    let settings = TraceSettings {
        photons: options.photons,
        seed: options.seed,
        max_bounces: options.max_bounces,
    };
    let source = photon_source(scene, &tracer, &settings, options, depth_from, &mut stats)?;
    let segments = source.counts.segments_per_photon * source.photons as f64;
    let (radius, rule) = outer_radius(scene, options, &source, &mut notes, &mut stats)?;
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
    let points = Points {
        positions: snapped.positions,
        ..points.clone()
    };
    let discs = points.discs(radius);
    // All batches' rays at once, within half the memory limit; else the run streams and
    // keeps none.
    let keep = options.keep_rays
        && !from_rays(options)
        && segments * BYTES_PER_SEGMENT as f64 <= 0.5 * options.memory_limit as f64;
    let (method, stream) = choose_method(
        &points, radius, segments, keep, scene, options, &mut notes, &mut stats,
    );
    Ok(Front {
        tracer,
        settings,
        source,
        segments,
        depth_from,
        radius,
        rule,
        points,
        discs,
        method,
        stream,
        keep: keep && method.is_detp(),
        levels: levels_of(method, rule),
        notes,
        stats,
        phases,
    })
}

/// Whether a run clips its discs: DETP methods with sectors.
fn clips(method: Method, options: &Options) -> bool {
    options.clip_sectors > 0 && method.is_detp()
}

/// What a clip-stage shard computed: its share of the discs' supports (None when the run
/// does not clip), with its notes, statistics and phase times.
pub struct ClipStage {
    pub share: Option<ClipShare>,
    pub notes: Vec<String>,
    pub stats: Stats,
    pub phases: serde_json::Map<String, serde_json::Value>,
}

/// Shard `shard`'s share of the discs' clipping (discs i with i mod N = I): a sharded
/// job's first stage, so that its trace shards clip nothing ([`plan`] with the shares).
pub(super) fn clip_stage(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    options: &Options,
    shard: Shard,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<ClipStage, EstimateError> {
    let mut f = front(scene, bvh, points, options)?;
    let share = clips(f.method, options).then(|| {
        let owned = shard.points(f.discs.len()).count() as u64;
        progress(Progress::Begin {
            phase: "clipping discs",
            total: owned,
            unit: "discs",
        });
        let share = ClipShare::clipped(
            &f.discs,
            scene,
            bvh,
            options.clip_sectors,
            (shard.index, shard.count),
            Proofs::ProvenRaysSkipped,
            &|n| progress(Progress::Advance(n)),
        );
        progress(Progress::End);
        f.stats.insert(
            "clip".into(),
            json!({"sectors": share.sectors, "rays": share.rays_cast, "discs_clipped": owned}),
        );
        share
    });
    f.phases.lap("clip_seconds");
    Ok(ClipStage {
        share,
        notes: f.notes,
        stats: f.stats,
        phases: f.phases.seconds,
    })
}

/// Radius, method, memory checks, supports and the direct light of the shard's points;
/// the supports put together from a clip stage's `shares` where they are given.
#[allow(clippy::too_many_arguments)]
pub(super) fn plan<'a>(
    scene: &'a Scene,
    bvh: &'a TriangleScene,
    points: &Points,
    options: &Options,
    shard: Shard,
    direct: Option<&DirectLight>,
    shares: Option<&[ClipShare]>,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Plan<'a>, EstimateError> {
    let Front {
        tracer,
        settings,
        source,
        segments,
        depth_from,
        radius,
        rule,
        points,
        discs,
        method,
        stream,
        keep,
        levels,
        mut notes,
        mut stats,
        mut phases,
    } = front(scene, bvh, points, options)?;
    check_plan_memory(
        method,
        stream,
        keep,
        discs.len(),
        levels,
        radius,
        segments,
        scene,
        options,
        &mut stats,
    )?;
    let support = supports(
        &discs, levels, method, scene, bvh, options, shares, progress, &mut stats,
    )?;
    phases.lap("clip_seconds");
    let direct = direct_light(
        scene, bvh, &points, options, shard, direct, progress, &mut stats,
    );
    phases.lap("direct_seconds");
    let near = near_paths(
        scene,
        bvh,
        &points,
        options,
        shard,
        radius,
        source.photons,
        method,
        progress,
    )?;
    if let Some(n) = &near {
        notes.push(near::note(&n.counts, radius));
    }
    phases.lap("near_paths_seconds");
    stats.insert("seed".into(), json!(options.seed));
    stats.insert("q".into(), json!(options.q));
    stats.insert("direct_light".into(), json!(options.direct.to_string()));
    stats.insert("counted_from_bounce".into(), json!(depth_from));
    stats.insert("radius_levels".into(), json!(levels));
    // No photons, no DETP term to put a floor under (the direct light alone).
    let photon_power = if source.photons == 0 {
        DVec3::ZERO
    } else {
        tracer.emitters().total_power().as_dvec3() / source.photons as f64
    };
    Ok(Plan {
        tracer,
        settings,
        photon_power,
        file_rays: source.file_rays,
        keep_rays: keep,
        counts: source.counts,
        photons: source.photons,
        depth_from,
        radius,
        levels,
        rule,
        method,
        stream,
        discs,
        support,
        direct,
        near,
        notes,
        stats,
        phases,
    })
}
