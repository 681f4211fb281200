//! Tracing and querying the photon batches: each batch's photons traced (or taken from a
//! ray file or an earlier run's kept rays; kept for a later run where asked) and their
//! crossings found by the planned method — streamed into the disc BVH, or stored and
//! queried — into the per-point ring sums of a [`Partial`]; the photon map
//! over all batches at once. Stops early at `--target-error`. Nothing here chooses a
//! radius or combines batches (that is `finish`), nothing is printed or written.

use super::finish::{add_direct, combine, index_json};
use super::partial::{PartCounts, Partial, Shard, Shared};
use super::plan::{auto_k, KeptRays, Plan, AUTO_K_AT_1E6};
use super::{Estimate, EstimateError, Neighbours, Options, Progress};
use crate::detp::batches::{self, BatchSums};
use crate::detp::clip::DiscSupport;
use crate::detp::landing::LandingTree;
use crate::detp::photon_map::PhotonMap;
use crate::detp::points::Points;
use crate::detp::{disc_index, BuiltMethod, Method, MethodSettings};
use crate::embree::TriangleScene;
use crate::geom::disc::Disc;
use crate::photon::{trace_subset_into, RaySet, TraceStats};
use crate::scene::Scene;
use glam::DVec3;
use serde_json::json;

/// What the batches of one part have given so far.
struct BatchRun {
    sums: BatchSums,
    held: Vec<usize>,
    counts: PartCounts,
    traced: TraceStats,
    /// The index's report after the last batch queried, with that batch.
    index_report: Option<(usize, serde_json::Value)>,
}

impl BatchRun {
    /// Records batch `b`'s sums; true when the run has reached `--target-error` (whole runs
    /// only: a shard never has a target).
    fn push(&mut self, b: usize, power: Vec<DVec3>, plan: &Plan, options: &Options) -> bool {
        self.held.push(b);
        self.sums.push(power);
        options.target_error.is_some_and(|target| {
            self.sums.done() >= 4 && {
                let estimates = combine(
                    &self.sums,
                    plan.photon_power,
                    plan.support.areas(),
                    (plan.radius, plan.rule),
                    plan.direct.as_ref(),
                );
                batches::p95_relative_error(&estimates.irradiance, &estimates.stated_error())
                    <= target
            }
        })
    }
}

/// Traces and queries the batches of `shard` (all of them for the whole run, stopping
/// early at a target error), batch by batch, into a [`Partial`], and the traced rays
/// where the plan keeps them and every batch was traced.
pub(super) fn trace_batches(
    mut plan: Plan,
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    options: &Options,
    shard: Shard,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<(Partial, Option<KeptRays>), EstimateError> {
    let mine: Vec<usize> = shard.batches(options.batches).collect();
    let photons_here: u64 = mine
        .iter()
        .map(|&b| batches::subset(b, options.batches).len(plan.photons))
        .sum();
    let mut run = BatchRun {
        sums: BatchSums::new(options.batches, plan.levels),
        held: Vec::new(),
        counts: PartCounts::default(),
        traced: TraceStats::default(),
        index_report: None,
    };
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
    let mut kept = Vec::new();
    if plan.stream {
        streamed_batches(&mut plan, bvh, &mine, options, &mut run, &advance)?;
    } else {
        stored_batches(
            &mut plan, scene, bvh, points, &mine, options, &mut run, &advance, &mut kept,
        )?;
    }
    progress(Progress::End);
    plan.phases.lap("trace_and_query_seconds");
    let kernels = bvh.device().kernels();
    let kept = (plan.keep_rays && kept.len() == options.batches)
        .then(|| KeptRays::new(plan.settings, plan.depth_from, plan.counts, kept));
    let part = into_partial(plan, run, shard, options, points.len(), kernels);
    Ok((part, kept))
}

/// Batches traced straight into the disc BVH: no ray is stored.
fn streamed_batches(
    plan: &mut Plan,
    bvh: &TriangleScene,
    mine: &[usize],
    options: &Options,
    run: &mut BatchRun,
    advance: &(dyn Fn(u64) + Sync),
) -> Result<(), EstimateError> {
    let index = if plan.method == Method::DiscBvh {
        disc_index::DiscIndex::native(&plan.discs, &plan.support)
    } else {
        disc_index::DiscIndex::new(bvh.device(), &plan.discs, &plan.support)
    }
    .map_err(|e| EstimateError::Internal(e.to_string()))?;
    plan.phases.lap("index_build_seconds");
    for &b in mine {
        let (c, t) = disc_index::estimate_streaming(
            &plan.tracer,
            &plan.settings,
            &index,
            batches::subset(b, options.batches),
            plan.depth_from,
            advance,
        );
        run.traced.add(&t);
        run.counts.tests += c.tests;
        run.counts.crossings += c.crossings;
        if run.push(b, c.power, plan, options) {
            break;
        }
    }
    Ok(())
}

/// Stored rays, batch by batch: a DETP index built once over the discs, or (the landing
/// estimator) each batch's landings in a k-d tree. Where the plan keeps its rays, each
/// batch's traced rays go to `kept`, in batch order.
#[allow(clippy::too_many_arguments)]
fn stored_batches(
    plan: &mut Plan,
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    mine: &[usize],
    options: &Options,
    run: &mut BatchRun,
    advance: &(dyn Fn(u64) + Sync),
    kept: &mut Vec<RaySet>,
) -> Result<(), EstimateError> {
    let built = built_method(plan.method, &plan.discs, &plan.support, scene, bvh, options)?;
    plan.phases.lap("index_build_seconds");
    // One store for every batch: its pages are the system's to provide once, not once a
    // batch.
    let mut batch = RaySet::default();
    for &b in mine {
        let rays = match &plan.file_rays {
            Some((_, parts)) => {
                advance(plan.photons.div_ceil(options.batches as u64));
                &parts[b]
            }
            None => {
                run.traced.add(&trace_subset_into(
                    &plan.tracer,
                    &plan.settings,
                    batches::subset(b, options.batches),
                    plan.depth_from,
                    advance,
                    &mut batch,
                ));
                &batch
            }
        };
        run.counts.stored_segments += rays.len() as u64;
        let power = batch_power(built.as_ref(), rays, points, plan.radius, b, run);
        if plan.keep_rays && plan.file_rays.is_none() {
            kept.push(std::mem::take(&mut batch));
        }
        if run.push(b, power, plan, options) {
            break;
        }
    }
    if built.is_some() && run.index_report.is_none() {
        run.index_report = Some((0, index_json(None)));
    }
    Ok(())
}

/// `method` built over the `discs` and their `support`; `None` for the landing peer,
/// which builds its tree per batch.
fn built_method<'a>(
    method: Method,
    discs: &'a [Disc],
    support: &'a DiscSupport,
    scene: &Scene,
    bvh: &TriangleScene,
    options: &Options,
) -> Result<Option<BuiltMethod<'a>>, EstimateError> {
    if method == Method::Landing {
        return Ok(None);
    }
    let method_settings = MethodSettings {
        q: options.q,
        octree_depth: options.octree_depth,
        scene_radius: scene.bounding_radius(),
    };
    BuiltMethod::build(method, discs, support, &method_settings, bvh.device())
        .map(Some)
        .map_err(|e| EstimateError::Internal(e.to_string()))
}

/// Batch `b`'s power in every point's rings, from its `rays`: by the built method, or by
/// the landings within `radius` where there is none; its counts go into `run`.
fn batch_power(
    built: Option<&BuiltMethod<'_>>,
    rays: &RaySet,
    points: &Points,
    radius: f32,
    b: usize,
    run: &mut BatchRun,
) -> Vec<DVec3> {
    match built {
        Some(built) => {
            let (c, r) = built.query(rays, false);
            run.counts.tests += c.tests;
            run.counts.crossings += c.crossings;
            run.index_report = Some((b, index_json(Some(r))));
            c.power
        }
        None => {
            let (power, counted) = LandingTree::build(rays).power_within(
                rays,
                &points.positions,
                &points.normals,
                radius,
            );
            run.counts.crossings += counted;
            power
        }
    }
}

fn into_partial(
    mut plan: Plan,
    run: BatchRun,
    shard: Shard,
    options: &Options,
    points: usize,
    kernels: String,
) -> Partial {
    let mut counts = run.counts;
    counts.photons_traced = run.traced.photons;
    counts.segments_traced = run.traced.segments;
    let shared = shard.carries_shared().then(|| Shared {
        areas: plan.support.areas().to_vec(),
    });
    let direct = plan.direct.take();
    let near = plan.near.take();
    Partial {
        shard,
        batches: options.batches,
        photons: plan.photons,
        points,
        method: plan.method,
        radius: plan.radius,
        levels: plan.levels,
        rule: plan.rule,
        photon_power: plan.photon_power,
        streamed: plan.stream,
        from_ray_file: plan.file_rays.is_some(),
        kernels,
        notes: plan.notes,
        setup_stats: plan.stats,
        counts,
        index_report: run.index_report,
        phases: plan.phases.seconds,
        shared,
        direct,
        near,
        sums: run.held.into_iter().zip(run.sums.sums).collect(),
    }
}

/// The photon map: k nearest landings over all batches at once (they do not add up
/// over batches, so this estimator has no standard error of its own and no shards).
/// Every batch's segments in one set (traced, or the ray file's), and what tracing them
/// took.
fn every_batch(
    plan: &Plan,
    options: &Options,
    advance: &(dyn Fn(u64) + Sync),
) -> (RaySet, TraceStats) {
    let mut traced = TraceStats::default();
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
                    advance,
                    &mut batch,
                ));
                &batch
            }
        };
        all.append(rays);
    }
    (all, traced)
}

/// The photon map's k: as asked, or from the photon count (noted in the run).
fn neighbours(plan: &mut Plan, options: &Options) -> usize {
    match options.k {
        Neighbours::Fixed(k) => k,
        Neighbours::Auto => {
            let k = auto_k(plan.photons);
            plan.notes.push(format!(
                "k auto: {k} nearest landings, {AUTO_K_AT_1E6}·(N/10⁶)^(2/3) for N = {} photons",
                plan.photons
            ));
            k
        }
    }
}

pub(super) fn photon_map(
    plan: &mut Plan,
    points: &Points,
    options: &Options,
    progress: &(dyn Fn(Progress) + Sync),
) -> Estimate {
    progress(Progress::Begin {
        phase: "tracing and estimating",
        total: plan.photons,
        unit: "photons",
    });
    let (all, traced) = every_batch(plan, options, &|n| progress(Progress::Advance(n)));
    progress(Progress::End);
    plan.phases.lap("trace_seconds");
    let map = PhotonMap::build(&all);
    plan.phases.lap("index_build_seconds");
    let k = neighbours(plan, options);
    let mut e = map.irradiance(&all, &points.positions, &points.normals, k);
    plan.phases.lap("query_seconds");
    let mut stats = std::mem::take(&mut plan.stats);
    stats.insert("landings".into(), json!(map.landings()));
    stats.insert("k".into(), json!(k));
    // k nearest neighbours do not add up over batches: no standard error of their own,
    // and no bias estimate.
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
        bias: vec![DVec3::NAN; e.len()],
        disc_radius: vec![plan.radius; e.len()],
        direct: plan.direct.take(),
        irradiance: e,
        standard_error: se,
        method: Method::PhotonMap,
        radius: plan.radius,
        notes: std::mem::take(&mut plan.notes),
        stats,
        kept_rays: None,
    }
}
