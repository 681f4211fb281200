//! Finishing a run: the parts of its shards (or the one part of a whole run) combined
//! batch by batch in order, each point's radius chosen and its bias estimated
//! ([`super::radius`]), the direct light added, the paths of the points by other geometry
//! weighed in ([`super::near`]), and the run's statistics gathered. Pure
//! arithmetic on plain data: nothing is traced, printed or written.

use super::direct::DirectLight;
use super::near::{self, NearPaths};
use super::partial::{PartCounts, Partial};
use super::radius::{choose, PointEstimates, RadiusRule};
use super::{Estimate, EstimateError};
use crate::detp::batches::{self, BatchSums};
use crate::detp::clip::level_squared;
use crate::detp::{IndexReport, Method};
use glam::DVec3;
use serde_json::json;
use std::ops::Range;

/// Each point's estimate from the batches done so far (areas per point and level, of discs
/// of outer radius `radius`, m; each photon's emitted power `photon_power`, W), with the
/// direct light added to the irradiance and its standard error.
pub(super) fn combine(
    sums: &BatchSums,
    photon_power: DVec3,
    areas: &[f64],
    (radius, rule): (f32, RadiusRule),
    direct: Option<&DirectLight>,
) -> PointEstimates {
    let mut estimates = choose(
        &sums.sums,
        sums.batches,
        areas,
        sums.levels,
        rule,
        photon_power,
        f64::from(level_squared(radius, 0)) * std::f64::consts::PI,
    );
    add_direct(
        direct,
        &mut estimates.irradiance,
        &mut estimates.standard_error,
    );
    estimates
}

/// The estimate from the parts of one run: its batches in order (a prefix of them where
/// a target error stopped the run), the shared parts from shard 0. One part of shard
/// 0/1 is the whole run; the parts of shards 0/N … N−1/N give the same bits, since each
/// batch's sums are the same numbers either way and are combined in the same order.
pub fn finish(parts: &[Partial]) -> Result<Estimate, EstimateError> {
    let first = shared_part(parts)?;
    let sums = batches_in_order(
        first,
        parts
            .iter()
            .flat_map(|p| p.sums.iter().map(|(b, s)| (*b, s))),
    )?;
    let direct = direct_of_every_point(parts, first.points)?;
    let areas = &first.shared.as_ref().expect("shared part").areas;
    let estimates = combine(
        &sums,
        first.photon_power,
        areas,
        (first.radius, first.rule),
        direct.as_ref(),
    );
    let near = near_of_every_point(parts, first.points)?;
    Ok(assemble(parts, first, sums.done(), estimates, direct, near))
}

/// One part's batch sums of some points: `(b, power)` per batch held, point-major rings.
pub type HeldSums = Vec<(usize, Vec<DVec3>)>;

/// [`finish`] for parts whose batch sums are read `block` points at a time:
/// `read(i, points)` gives part i's `(b, power)` for those points, batch by batch. Each
/// point's estimate depends on its own sums only, so the blocks give [`finish`]'s bits
/// while only one block of every part is held.
pub fn finish_in_blocks(
    parts: &[Partial],
    block: usize,
    read: &mut dyn FnMut(usize, Range<usize>) -> Result<HeldSums, EstimateError>,
) -> Result<Estimate, EstimateError> {
    let first = shared_part(parts)?;
    let direct = direct_of_every_point(parts, first.points)?;
    let areas = &first.shared.as_ref().expect("shared part").areas;
    let levels = first.levels;
    let mut estimates = PointEstimates::default();
    let mut done = None;
    for start in (0..first.points).step_by(block.max(1)) {
        let points = start..(start + block.max(1)).min(first.points);
        let mut held = Vec::with_capacity(parts.len());
        for i in 0..parts.len() {
            held.push(read(i, points.clone())?);
        }
        let sums = batches_in_order(first, held.iter().flatten().map(|(b, s)| (*b, s)))?;
        drop(held);
        done = Some(sums.done());
        let block_direct = direct.as_ref().map(|d| DirectLight {
            irradiance: d.irradiance[points.clone()].to_vec(),
            standard_error: d.standard_error[points.clone()].to_vec(),
            ..DirectLight::default()
        });
        let block_estimates = combine(
            &sums,
            first.photon_power,
            &areas[points.start * levels..points.end * levels],
            (first.radius, first.rule),
            block_direct.as_ref(),
        );
        estimates.irradiance.extend(block_estimates.irradiance);
        estimates
            .standard_error
            .extend(block_estimates.standard_error);
        estimates.bias.extend(block_estimates.bias);
        estimates.level.extend(block_estimates.level);
    }
    let done = match done {
        Some(done) => done,
        // No points: the batches held still say how many were done.
        None => batches_in_order(first, std::iter::empty())?.done(),
    };
    let near = near_of_every_point(parts, first.points)?;
    Ok(assemble(parts, first, done, estimates, direct, near))
}

/// The part that carries the shared per-point data (shard 0), after checking that every
/// part counts the same points and radii.
fn shared_part(parts: &[Partial]) -> Result<&Partial, EstimateError> {
    let Some(first) = parts.iter().find(|p| p.shared.is_some()) else {
        return Err(EstimateError::Internal(
            "no part carries the shared per-point data (shard 0)".into(),
        ));
    };
    if parts
        .iter()
        .any(|p| p.levels != first.levels || p.points != first.points)
    {
        return Err(EstimateError::Internal(
            "the parts count different points or radii".into(),
        ));
    }
    Ok(first)
}

/// The estimate with its radii and statistics, from the points' estimates and their
/// paths.
fn assemble(
    parts: &[Partial],
    first: &Partial,
    done: usize,
    mut estimates: PointEstimates,
    direct: Option<DirectLight>,
    near: Option<NearPaths>,
) -> Estimate {
    if first.points == 0 {
        estimates = PointEstimates::default();
    }
    if let Some(n) = &near {
        near::combine(
            n,
            &mut estimates.irradiance,
            &mut estimates.standard_error,
            &mut estimates.bias,
        );
    }
    let mut stats = run_stats(parts, first, done, &estimates);
    if let Some(n) = &near {
        let c = n.counts;
        stats.insert(
            "near_paths".into(),
            json!({"paths_per_point": c.paths_per_point, "points_by_other_geometry": c.near_points,
                   "points": c.chosen_points, "paths": c.paths_traced}),
        );
    }
    if let Some(d) = &direct {
        stats.insert(
            "direct".into(),
            json!({"shadow_rays": d.shadow_rays, "area_samples": d.area_samples,
                   "shadow_rays_per_point": d.shadow_rays as f64 / first.points.max(1) as f64}),
        );
    }
    let disc_radius = estimates
        .level
        .iter()
        .map(|&l| first.radius / f32::from(1u16 << l))
        .collect();
    Estimate {
        irradiance: estimates.irradiance,
        standard_error: estimates.standard_error,
        bias: estimates.bias,
        disc_radius,
        direct,
        method: first.method,
        radius: first.radius,
        notes: first.notes.clone(),
        stats,
        kept_rays: None,
    }
}

/// The paths of every point from the parts that traced them (each shard its points
/// i mod N = I), or None where the run takes none.
fn near_of_every_point(
    parts: &[Partial],
    points: usize,
) -> Result<Option<NearPaths>, EstimateError> {
    let Some(first) = parts.iter().find_map(|p| p.near.as_ref()) else {
        return Ok(None);
    };
    let chosen = first.counts.choice();
    let mut whole = NearPaths {
        irradiance: vec![DVec3::ZERO; points],
        standard_error: vec![DVec3::ZERO; points],
        counts: chosen,
    };
    for part in parts {
        let owned: Vec<usize> = part.shard.points(points).collect();
        let fits = |n: &&NearPaths| {
            n.irradiance.len() == owned.len()
                && n.standard_error.len() == owned.len()
                && n.counts.choice() == chosen
        };
        let Some(n) = part.near.as_ref().filter(fits) else {
            return Err(EstimateError::Internal(format!(
                "shard {} carries no paths of its {} points as the run chose them",
                part.shard,
                owned.len()
            )));
        };
        for (j, &i) in owned.iter().enumerate() {
            whole.irradiance[i] = n.irradiance[j];
            whole.standard_error[i] = n.standard_error[j];
        }
        whole.counts.paths_traced += n.counts.paths_traced;
    }
    Ok(Some(whole))
}

/// The direct light of every point from the parts that lit them (each shard its points
/// i mod N = I), or None where the run has none (`--direct detp`).
fn direct_of_every_point(
    parts: &[Partial],
    points: usize,
) -> Result<Option<DirectLight>, EstimateError> {
    if parts.iter().all(|p| p.direct.is_none()) {
        return Ok(None);
    }
    let mut whole = DirectLight {
        irradiance: vec![DVec3::ZERO; points],
        standard_error: vec![DVec3::ZERO; points],
        ..DirectLight::default()
    };
    let mut lit = vec![false; points];
    for part in parts {
        let Some(d) = &part.direct else {
            return Err(EstimateError::Internal(format!(
                "shard {} carries no direct light while others do",
                part.shard
            )));
        };
        let owned: Vec<usize> = part.shard.points(points).collect();
        if owned.len() != d.irradiance.len() || owned.len() != d.standard_error.len() {
            return Err(EstimateError::Internal(format!(
                "shard {} carries the direct light of {} points, not its {}",
                part.shard,
                d.irradiance.len(),
                owned.len()
            )));
        }
        for (j, &i) in owned.iter().enumerate() {
            if std::mem::replace(&mut lit[i], true) {
                return Err(EstimateError::Internal(format!(
                    "point {i}'s direct light is in two parts"
                )));
            }
            whole.irradiance[i] = d.irradiance[j];
            whole.standard_error[i] = d.standard_error[j];
        }
        whole.shadow_rays += d.shadow_rays;
        whole.area_samples += d.area_samples;
    }
    if let Some(i) = lit.iter().position(|&l| !l) {
        return Err(EstimateError::Internal(format!(
            "no part carries point {i}'s direct light"
        )));
    }
    Ok(Some(whole))
}

/// The batch sums `held` (`(b, power)` from every part), each batch once, in batch order
/// (up to the first one missing).
fn batches_in_order<'a>(
    first: &Partial,
    held: impl Iterator<Item = (usize, &'a Vec<DVec3>)>,
) -> Result<BatchSums, EstimateError> {
    let batches = first.batches;
    let mut by_batch: Vec<Option<&Vec<DVec3>>> = vec![None; batches];
    for (b, power) in held {
        if b >= batches || by_batch[b].replace(power).is_some() {
            return Err(EstimateError::Internal(format!(
                "batch {b} is missing from or repeated in the parts"
            )));
        }
    }
    let mut sums = BatchSums::new(batches, first.levels);
    for power in by_batch.iter().map_while(|p| *p) {
        sums.push(power.clone());
    }
    Ok(sums)
}

/// The run's statistics: shard 0's setup, the counts and phase times of every part, and
/// what the estimates say of themselves.
fn run_stats(
    parts: &[Partial],
    first: &Partial,
    done: usize,
    estimates: &PointEstimates,
) -> serde_json::Map<String, serde_json::Value> {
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
    stats.insert("batches".into(), json!(done));
    stats.insert(
        "photons_used".into(),
        json!(first.photons as f64 * done as f64 / first.batches as f64),
    );
    stats.insert(
        "p95_relative_standard_error".into(),
        json!(batches::p95_relative_error(
            &estimates.irradiance,
            &estimates.standard_error
        )),
    );
    stats.insert(
        "p95_relative_stated_error".into(),
        json!(batches::p95_relative_error(
            &estimates.irradiance,
            &estimates.stated_error()
        )),
    );
    let mut per_level = vec![0usize; first.levels];
    for &l in &estimates.level {
        per_level[usize::from(l)] += 1;
    }
    stats.insert("points_per_radius_level".into(), json!(per_level));
    stats.insert("method".into(), json!(method.name()));
    stats.insert("radius_m".into(), json!(first.radius));
    stats.insert("threads".into(), json!(rayon::current_num_threads()));
    stats.insert("phases".into(), serde_json::Value::Object(phases));
    stats
}

/// Adds the direct light and its standard error (independent of DETP's) to `e`, `se`.
pub(super) fn add_direct(direct: Option<&DirectLight>, e: &mut [DVec3], se: &mut [DVec3]) {
    if let Some(d) = direct {
        for (p, (e, se)) in e.iter_mut().zip(se.iter_mut()).enumerate() {
            *e += d.irradiance[p];
            *se = (*se * *se + d.standard_error[p] * d.standard_error[p]).map(f64::sqrt);
        }
    }
}

pub(super) fn index_json(report: Option<IndexReport>) -> serde_json::Value {
    match report {
        Some(IndexReport::SphereCache(s)) => {
            json!({"spheres": s.spheres, "capped": s.capped, "rebuilds": s.rebuilds,
            "sphere_tests": s.sphere_tests, "peak_chain_segments": s.peak_chain_segments})
        }
        Some(IndexReport::BoxTree(s)) => {
            json!({"nodes": s.nodes, "leaves": s.leaves, "depth": s.depth,
            "box_tests": s.box_tests, "peak_path_segments": s.peak_path_segments})
        }
        Some(IndexReport::DiscEmbree { discs }) => json!({"discs": discs}),
        Some(IndexReport::DiscBvh { discs, bytes }) => {
            json!({"discs": discs, "memory_bytes": bytes})
        }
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
