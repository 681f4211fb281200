//! The compare sweep: DETP, its two peers (the photon map and the landing estimator) and
//! per-point path tracing on the same points, each timed and measured against a path-traced
//! reference, and the headline drawn from them — how much faster DETP is than path tracing
//! at equal error.
//!
//! Every photon estimator runs through the library pipeline ([`estimate_with_direct`]) on
//! the same photons (same seed) with the same direct light by shadow rays, computed once
//! per point set and timed into each one's seconds, so that the density estimators are
//! compared alone. Path tracing runs through [`crate::reference::irradiance`], its public
//! function only. Nothing here prints or writes files; the CLI writes what it returns.

use crate::detp::points::{self, Points, Radius};
use crate::detp::Method;
use crate::embree::TriangleScene;
use crate::estimate::direct::{direct_irradiance, DirectLight, DirectSamples};
use crate::estimate::{
    estimate_with_direct, DirectMode, EstimateError, MethodChoice, NearPathCount, Neighbours,
    Options,
};
use crate::reference::{irradiance as path_traced, ReferenceResult, ReferenceSettings};
use crate::scene::Scene;
use glam::DVec3;
use std::time::Instant;

/// What to sweep.
#[derive(Debug, Clone)]
pub struct CompareSettings {
    /// DETP methods (or auto), photon-map, landing.
    pub methods: Vec<MethodChoice>,
    pub photons: Vec<u64>,
    /// DETP's and the landing estimator's radii.
    pub radii: Vec<Radius>,
    pub q_values: Vec<f32>,
    /// The photon map's k.
    pub k_values: Vec<Neighbours>,
    /// Paths per point of the path-tracing series; empty: none.
    pub spp: Vec<u32>,
    /// Points the headline's DETP configurations are rerun on, timed, for their cost per
    /// point (0: not rerun).
    pub timing_points: usize,
    /// The headline also compares at this error: the cheapest DETP configuration at or
    /// below it.
    pub at_error: Option<f64>,
    pub seed: u64,
    pub max_bounces: u8,
    pub memory_limit: u64,
    /// Paths at the DETP runs' points by other geometry.
    pub near_paths: NearPathCount,
}

/// What produced a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Estimator {
    /// A DETP method or one of its peers, through the pipeline.
    Photons(Method),
    /// Per-point path tracing, `detp reference`.
    PathTracing,
}

impl Estimator {
    pub fn name(self) -> &'static str {
        match self {
            Estimator::Photons(m) => m.name(),
            Estimator::PathTracing => "path-tracing",
        }
    }

    pub fn is_detp(self) -> bool {
        matches!(self, Estimator::Photons(m) if m.is_detp())
    }
}

impl std::fmt::Display for Estimator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One configuration's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareRow {
    pub estimator: Estimator,
    /// The method was `--method auto`'s pick.
    pub by_auto: bool,
    /// Photons traced (0 for path tracing).
    pub photons: u64,
    /// Paths per point (path tracing only, else 0).
    pub spp: u32,
    /// The radius asked for (DETP and the landing estimator).
    pub radius_setting: Option<Radius>,
    /// The radius used, metres (0 where none).
    pub radius: f32,
    /// r = Δx/d (paper §3); 0 where there is no radius.
    pub r: f32,
    pub q: f32,
    /// The photon map's k asked for, and the k used (0 for the others).
    pub k_setting: Option<Neighbours>,
    pub k: usize,
    /// Wall time, seconds: the pipeline's (tracing included) plus the direct light's, or
    /// the path tracing's.
    pub seconds: f64,
    /// The direct light's share of `seconds` (computed once, counted in every row).
    pub direct_seconds: f64,
    /// Stored rays plus the estimator's own structure, bytes, as the pipeline planned them.
    pub memory_bytes: u64,
    pub error: ErrorMetrics,
    /// What `--method auto` would pick for this configuration (photon estimators).
    pub auto_choice: Option<Method>,
}

/// Error of an estimate against the reference. The headline metric is the weighted
/// relative RMSE over the points, with each point's RGB channels summed: a point weighs in
/// by its irradiance, so nearly dark points (where any kernel estimator is biased by its
/// reach across a shadow edge) cannot dominate, and no point is dropped. The others are on
/// the mean of the RGB channels: RMSE and bias normalised by the mean reference, over the
/// points where it is non-zero, and the 95th-percentile per-point relative error over
/// points above 5 % of the median.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ErrorMetrics {
    /// √(Σ (e − r)² / Σ r²), e and r the RGB sums per point.
    pub weighted_rmse: f64,
    /// √mean (E − E_ref)² / mean E_ref
    pub relative_rmse: f64,
    /// mean (E − E_ref) / mean E_ref
    pub mean_bias: f64,
    /// 95th percentile of |E − E_ref| / E_ref
    pub p95: f64,
    /// The reference's own noise on the weighted scale, √(Σ se² / Σ r²) (se summed over
    /// the channels, as if they were fully correlated): a weighted RMSE below it is not
    /// resolved by the reference.
    pub reference_noise: f64,
    pub points: usize,
    /// The share of points whose |e − r| is within two of their stated error bar and the
    /// reference's standard error together, √(err² + se_ref²) (RGB sums, each summed as if
    /// fully correlated): how far the estimator's error bars can be trusted.
    pub within_two_errors: f64,
    /// The largest |e − r| / √(err² + se_ref²) over the points (∞ where an estimator
    /// claims no error at all and is wrong).
    pub largest_error_ratio: f64,
}

fn mean(v: DVec3) -> f64 {
    (v.x + v.y + v.z) / 3.0
}

/// The metrics of `estimate` (with its error bars `stated`, W/m² per point) against
/// `reference`.
pub fn error_metrics(
    estimate: &[DVec3],
    stated: &[DVec3],
    reference: &ReferenceResult,
) -> ErrorMetrics {
    let (mut within, mut largest) = (0usize, 0.0f64);
    for ((e, s), (r, se)) in estimate
        .iter()
        .zip(stated)
        .zip(reference.irradiance.iter().zip(&reference.standard_error))
    {
        let miss = (e.element_sum() - r.element_sum()).abs();
        let bar = s.element_sum().hypot(se.element_sum());
        let ratio = if miss == 0.0 { 0.0 } else { miss / bar };
        within += usize::from(ratio <= 2.0);
        largest = largest.max(ratio);
    }
    let (mut squared_error, mut squared_reference, mut squared_noise) = (0.0, 0.0, 0.0);
    for ((e, r), se) in estimate
        .iter()
        .zip(&reference.irradiance)
        .zip(&reference.standard_error)
    {
        squared_error += (e.element_sum() - r.element_sum()).powi(2);
        squared_reference += r.element_sum().powi(2);
        squared_noise += se.element_sum().powi(2);
    }
    let rows: Vec<(f64, f64)> = estimate
        .iter()
        .zip(&reference.irradiance)
        .map(|(e, r)| (mean(*e), mean(*r)))
        .filter(|(_, r)| *r > 0.0)
        .collect();
    if rows.is_empty() {
        return ErrorMetrics::default();
    }
    let n = rows.len() as f64;
    let mean_ref = rows.iter().map(|r| r.1).sum::<f64>() / n;
    let rmse = (rows.iter().map(|(e, r)| (e - r).powi(2)).sum::<f64>() / n).sqrt() / mean_ref;
    let bias = rows.iter().map(|(e, r)| e - r).sum::<f64>() / n / mean_ref;
    let mut refs: Vec<f64> = rows.iter().map(|r| r.1).collect();
    refs.sort_by(f64::total_cmp);
    let floor = 0.05 * refs[refs.len() / 2];
    let mut per_point: Vec<f64> = rows
        .iter()
        .filter(|r| r.1 > floor)
        .map(|(e, r)| (e - r).abs() / r)
        .collect();
    per_point.sort_by(f64::total_cmp);
    let p95 = per_point
        .get(((per_point.len() as f64 * 0.95) as usize).min(per_point.len().saturating_sub(1)))
        .copied()
        .unwrap_or(0.0);
    ErrorMetrics {
        weighted_rmse: (squared_error / squared_reference).sqrt(),
        relative_rmse: rmse,
        mean_bias: bias,
        p95,
        reference_noise: (squared_noise / squared_reference).sqrt(),
        within_two_errors: within as f64 / estimate.len().max(1) as f64,
        largest_error_ratio: largest,
        points: rows.len(),
    }
}

/// A headline's timings, measured back to back so that the machine's load (shared, on
/// this project's) weighs on all alike: the DETP configuration at the sweep's points and
/// at more points, and path tracing at those.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimingRun {
    /// DETP at the sweep's points: direct light plus the pipeline, seconds.
    pub detp_seconds_here: f64,
    pub points: usize,
    /// DETP at `points`, seconds.
    pub detp_seconds: f64,
    /// Path tracing at `points`, [`TIMING_PATHS`] paths each, seconds.
    pub path_seconds: f64,
}

/// Paths per point of the timing run's path tracing: enough that its per-path cost is not
/// drowned by the start of the run.
pub const TIMING_PATHS: u32 = 256;

/// Which DETP configuration a headline compares with path tracing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HeadlineChoice {
    /// The row with the least error.
    LeastError,
    /// Of the rows at or below this error, the one with the fewest photons, then the
    /// smallest radius (the fewest crossings per point), then the fastest method.
    CheapestAtError(f64),
}

/// The sweep's rows, the headline's DETP rows and their timing reruns.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareResult {
    pub rows: Vec<CompareRow>,
    /// Each headline's choice, its row, and the row's rerun at more points.
    pub headline_rows: Vec<(HeadlineChoice, usize, Option<TimingRun>)>,
    /// Points the rows were measured at.
    pub points: usize,
}

/// Runs in the sweep, for a progress bar.
pub fn run_count(settings: &CompareSettings) -> usize {
    let photon_estimators = settings.methods.iter().filter(|m| {
        !matches!(
            m,
            MethodChoice::Fixed(Method::PhotonMap) | MethodChoice::Fixed(Method::Landing)
        )
    });
    let per_radius: usize = photon_estimators
        .map(|m| match m {
            MethodChoice::Fixed(Method::SphereCache) => settings.q_values.len(),
            _ => 1,
        })
        .sum::<usize>()
        + usize::from(
            settings
                .methods
                .contains(&MethodChoice::Fixed(Method::Landing)),
        );
    let photon_map = if settings
        .methods
        .contains(&MethodChoice::Fixed(Method::PhotonMap))
    {
        settings.k_values.len()
    } else {
        0
    };
    settings.photons.len() * (settings.radii.len() * per_radius + photon_map)
        + settings.spp.len()
        + if settings.timing_points > 0 {
            1 + usize::from(settings.at_error.is_some())
        } else {
            0
        }
}

/// The direct light at `points` by the pipeline's default shadow rays, with its seconds.
fn timed_direct(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    seed: u64,
) -> (DirectLight, f64) {
    let start = Instant::now();
    let direct = direct_irradiance(
        scene,
        bvh,
        &points.positions,
        &points.normals,
        DirectSamples::Auto,
        seed,
        &|_| {},
    );
    (direct, start.elapsed().as_secs_f64())
}

/// Runs the sweep; `progress` is called once per run.
pub fn run(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    reference: &ReferenceResult,
    settings: &CompareSettings,
    progress: &(dyn Fn() + Sync),
) -> Result<CompareResult, EstimateError> {
    let spacing = points.mean_spacing();
    let (direct, direct_seconds) = timed_direct(scene, bvh, points, settings.seed);
    let base = Options {
        seed: settings.seed,
        max_bounces: settings.max_bounces,
        memory_limit: settings.memory_limit,
        direct: DirectMode::ShadowRays,
        near_paths: settings.near_paths,
        ..Options::default()
    };
    let mut rows = Vec::new();
    // The options of each photon row, for the timing rerun.
    let mut row_options = Vec::new();
    let mut run_one = |options: Options,
                       radius_setting: Option<Radius>,
                       k_setting: Option<Neighbours>|
     -> Result<(), EstimateError> {
        let start = Instant::now();
        let e = estimate_with_direct(scene, bvh, points, &options, Some(&direct), &|_| {})?;
        let seconds = start.elapsed().as_secs_f64() + direct_seconds;
        let planned = &e.stats["planned_memory_bytes"];
        let memory =
            planned["rays"].as_f64().unwrap_or(0.0) + planned["index"].as_f64().unwrap_or(0.0);
        let with_radius = e.method != Method::PhotonMap;
        rows.push(CompareRow {
            estimator: Estimator::Photons(e.method),
            by_auto: options.method == MethodChoice::Auto,
            photons: options.photons,
            spp: 0,
            radius_setting: radius_setting.filter(|_| with_radius),
            radius: if with_radius { e.radius } else { 0.0 },
            r: if with_radius && e.radius > 0.0 {
                spacing / e.radius
            } else {
                0.0
            },
            q: options.q,
            k_setting,
            k: e.stats.get("k").and_then(|k| k.as_u64()).unwrap_or(0) as usize,
            seconds,
            direct_seconds,
            memory_bytes: memory as u64,
            error: error_metrics(&e.irradiance, &e.stated_error(), reference),
            auto_choice: e.stats["method_auto"].as_str().and_then(|m| m.parse().ok()),
        });
        row_options.push(options);
        progress();
        Ok(())
    };
    for &photons in &settings.photons {
        for &radius in &settings.radii {
            for (qi, &q) in settings.q_values.iter().enumerate() {
                for &method in &settings.methods {
                    // Q only changes the sphere cache; the others run once per radius.
                    let runs = match method {
                        MethodChoice::Fixed(Method::PhotonMap) => false,
                        MethodChoice::Fixed(Method::SphereCache) => true,
                        _ => qi == 0,
                    };
                    if runs {
                        let options = Options {
                            method,
                            photons,
                            radius,
                            q,
                            ..base.clone()
                        };
                        run_one(options, Some(radius), None)?;
                    }
                }
            }
        }
        if settings
            .methods
            .contains(&MethodChoice::Fixed(Method::PhotonMap))
        {
            for &k in &settings.k_values {
                let options = Options {
                    method: MethodChoice::Fixed(Method::PhotonMap),
                    photons,
                    k,
                    ..base.clone()
                };
                run_one(options, None, Some(k))?;
            }
        }
    }
    for (i, &spp) in settings.spp.iter().enumerate() {
        // A seed of its own per run, apart from the reference's: errors are independent.
        let seed = settings
            .seed
            .wrapping_add(0x9E37_79B9_7F4A_7C15u64.wrapping_mul(i as u64 + 1));
        let start = Instant::now();
        let traced = path_traced(
            scene,
            bvh,
            &points.positions,
            &points.normals,
            // Plain path tracing, the user's alternative: a fixed count, no pilots.
            &ReferenceSettings {
                spp,
                max_spp: spp,
                tail_limit: crate::reference::DEFAULT_TAIL_LIMIT,
                seed,
                max_depth: 100,
            },
            &|_| {},
        );
        rows.push(CompareRow {
            estimator: Estimator::PathTracing,
            by_auto: false,
            photons: 0,
            spp,
            radius_setting: None,
            radius: 0.0,
            r: 0.0,
            q: 0.0,
            k_setting: None,
            k: 0,
            seconds: start.elapsed().as_secs_f64(),
            direct_seconds: 0.0,
            memory_bytes: 0,
            error: error_metrics(&traced.irradiance, &traced.standard_error, reference),
            auto_choice: None,
        });
        progress();
    }
    let choices = std::iter::once(HeadlineChoice::LeastError)
        .chain(settings.at_error.map(HeadlineChoice::CheapestAtError));
    let mut headline_rows = Vec::new();
    let more = (settings.timing_points > 0)
        .then(|| points::samples(scene, settings.timing_points, settings.seed));
    for choice in choices {
        let Some(row) = headline_row(&rows, choice) else {
            continue;
        };
        let timing = match &more {
            Some(more) => {
                let detp_seconds = |at: &Points| -> Result<f64, EstimateError> {
                    let (direct, direct_seconds) = timed_direct(scene, bvh, at, settings.seed);
                    let start = Instant::now();
                    estimate_with_direct(
                        scene,
                        bvh,
                        at,
                        &row_options[row],
                        Some(&direct),
                        &|_| {},
                    )?;
                    Ok(start.elapsed().as_secs_f64() + direct_seconds)
                };
                let here = detp_seconds(points)?;
                let there = detp_seconds(more)?;
                let start = Instant::now();
                path_traced(
                    scene,
                    bvh,
                    &more.positions,
                    &more.normals,
                    &ReferenceSettings {
                        spp: TIMING_PATHS,
                        max_spp: TIMING_PATHS,
                        tail_limit: crate::reference::DEFAULT_TAIL_LIMIT,
                        seed: settings.seed,
                        max_depth: 100,
                    },
                    &|_| {},
                );
                progress();
                Some(TimingRun {
                    detp_seconds_here: here,
                    points: more.len(),
                    detp_seconds: there,
                    path_seconds: start.elapsed().as_secs_f64(),
                })
            }
            None => None,
        };
        headline_rows.push((choice, row, timing));
    }
    Ok(CompareResult {
        rows,
        headline_rows,
        points: points.len(),
    })
}

/// The index of the DETP row a headline takes.
pub fn headline_row(rows: &[CompareRow], choice: HeadlineChoice) -> Option<usize> {
    let detp = rows
        .iter()
        .enumerate()
        .filter(|(_, r)| r.estimator.is_detp());
    match choice {
        HeadlineChoice::LeastError => detp
            .min_by(|a, b| a.1.error.weighted_rmse.total_cmp(&b.1.error.weighted_rmse))
            .map(|(i, _)| i),
        HeadlineChoice::CheapestAtError(target) => detp
            .filter(|(_, r)| r.error.weighted_rmse <= target)
            .min_by(|a, b| {
                (a.1.photons, a.1.radius)
                    .partial_cmp(&(b.1.photons, b.1.radius))
                    .unwrap_or(std::cmp::Ordering::Equal)
                    .then(a.1.seconds.total_cmp(&b.1.seconds))
            })
            .map(|(i, _)| i),
    }
}

/// Paths per point at which path tracing reaches `error`, on its measured curve of
/// (paths per point, error): interpolated in log–log between the two measured points
/// around it, or — outside the measured range — extrapolated from the nearest end at the
/// Monte Carlo rate, error ∝ 1/√spp. Also says whether it was extrapolated.
pub fn paths_for_error(curve: &[(u32, f64)], error: f64) -> Option<(f64, bool)> {
    let mut curve: Vec<(f64, f64)> = curve
        .iter()
        .filter(|(n, e)| *n > 0 && *e > 0.0)
        .map(|&(n, e)| (f64::from(n), e))
        .collect();
    curve.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (first, last) = (*curve.first()?, *curve.last()?);
    if !error.is_finite() || error <= 0.0 {
        return None;
    }
    for w in curve.windows(2) {
        let ((n0, e0), (n1, e1)) = (w[0], w[1]);
        if (e0 >= error && error >= e1) || (e0 <= error && error <= e1) {
            if e0 == e1 {
                return Some((n0, false));
            }
            let t = (error.ln() - e0.ln()) / (e1.ln() - e0.ln());
            return Some(((n0.ln() + t * (n1.ln() - n0.ln())).exp(), false));
        }
    }
    let (n, e) = if error < last.1 { last } else { first };
    Some((n * (e / error).powi(2), true))
}

/// DETP's time at P points modelled as a + b·P, path tracing's as P·spp·c.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostModel {
    /// DETP's seconds that do not grow with the points (mostly tracing photons).
    pub detp_fixed_seconds: f64,
    /// DETP's seconds per point (direct light, clipping, queries).
    pub detp_seconds_per_point: f64,
    /// Path tracing's seconds per path, from the timing run.
    pub path_seconds_per_path: f64,
}

impl CostModel {
    pub fn detp_seconds(&self, points: f64) -> f64 {
        self.detp_fixed_seconds + self.detp_seconds_per_point * points
    }

    pub fn path_seconds(&self, points: f64, spp: f64) -> f64 {
        self.path_seconds_per_path * points * spp
    }
}

/// DETP against per-point path tracing at the error of one DETP configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Headline {
    pub choice: HeadlineChoice,
    /// The DETP row.
    pub best: CompareRow,
    /// Paths per point path tracing needs for that error, and whether extrapolated.
    pub path_spp: f64,
    pub extrapolated: bool,
    /// Points the rows were measured at.
    pub points: usize,
    /// DETP's and path tracing's seconds (for `path_spp`) at `points`: from the timing run
    /// where there is one, else from the sweep's rows.
    pub detp_seconds: f64,
    pub path_seconds: f64,
    /// The model, when the timing run measured DETP's cost per point.
    pub model: Option<CostModel>,
    pub timing: Option<TimingRun>,
}

/// Point counts the headline extrapolates to.
pub const HEADLINE_POINTS: [usize; 2] = [10_000, 100_000];

/// The headlines of a sweep: one per chosen DETP row, where path tracing ran.
pub fn headlines(result: &CompareResult) -> Vec<Headline> {
    result
        .headline_rows
        .iter()
        .filter_map(|&(choice, row, timing)| headline(result, choice, row, timing))
        .collect()
}

fn headline(
    result: &CompareResult,
    choice: HeadlineChoice,
    row: usize,
    timing: Option<TimingRun>,
) -> Option<Headline> {
    let best = result.rows[row].clone();
    let paths: Vec<&CompareRow> = result
        .rows
        .iter()
        .filter(|r| r.estimator == Estimator::PathTracing)
        .collect();
    let curve: Vec<(u32, f64)> = paths
        .iter()
        .map(|r| (r.spp, r.error.weighted_rmse))
        .collect();
    let (path_spp, extrapolated) = paths_for_error(&curve, best.error.weighted_rmse)?;
    let p = result.points as f64;
    let timing = timing.filter(|t| t.points > result.points);
    let (detp_seconds, per_path) = match timing {
        Some(t) => (
            t.detp_seconds_here,
            t.path_seconds / (t.points as f64 * f64::from(TIMING_PATHS)),
        ),
        None => {
            let most = paths.iter().max_by_key(|r| r.spp)?;
            (
                best.seconds,
                most.seconds / (p * f64::from(most.spp)).max(1.0),
            )
        }
    };
    let model = timing.map(|t| {
        let per_point = ((t.detp_seconds - t.detp_seconds_here) / (t.points as f64 - p)).max(0.0);
        CostModel {
            detp_fixed_seconds: t.detp_seconds_here - per_point * p,
            detp_seconds_per_point: per_point,
            path_seconds_per_path: per_path,
        }
    });
    Some(Headline {
        choice,
        detp_seconds,
        path_seconds: per_path * p * path_spp,
        best,
        path_spp,
        extrapolated,
        points: result.points,
        model,
        timing,
    })
}

/// Configurations (photons, radius, Q) where several DETP methods ran, and the fraction of
/// them in which auto's pick was within 10 % of the fastest.
pub fn auto_within_ten_percent(rows: &[CompareRow]) -> Option<(usize, f64)> {
    let mut groups: std::collections::BTreeMap<(u64, u32, u32), Vec<&CompareRow>> =
        Default::default();
    for row in rows.iter().filter(|r| r.estimator.is_detp()) {
        groups
            .entry((row.photons, row.radius.to_bits(), row.q.to_bits()))
            .or_default()
            .push(row);
    }
    let mut total = 0;
    let mut good = 0;
    for runs in groups.values().filter(|g| g.len() > 1) {
        let fastest = runs.iter().map(|r| r.seconds).fold(f64::INFINITY, f64::min);
        let Some(auto) = runs[0].auto_choice else {
            continue;
        };
        if let Some(chosen) = runs
            .iter()
            .find(|r| r.estimator == Estimator::Photons(auto))
        {
            total += 1;
            if chosen.seconds <= 1.1 * fastest {
                good += 1;
            }
        }
    }
    (total > 0).then(|| (total, good as f64 / total as f64))
}

/// A radius setting, short: `auto`, `1%`, `0.01 m`.
fn radius_label(radius: Option<Radius>) -> String {
    match radius {
        None => String::new(),
        Some(Radius::Auto) => "auto".into(),
        Some(Radius::Global) => "global".into(),
        Some(Radius::Relative(f)) => format!("{}%", f * 100.0),
        Some(Radius::Absolute(m)) => format!("{m} m"),
    }
}

/// The series a row belongs to on the error plot. A parameter chosen automatically is a
/// series of its own; a swept one joins the best of its sweep at each budget (chosen in
/// hindsight, so it flatters). DETP methods run by name have the errors of auto's pick and
/// differ only in time: one series each.
fn series(row: &CompareRow) -> String {
    let name = row.estimator.name();
    let auto = matches!(row.radius_setting, Some(Radius::Auto))
        || matches!(row.k_setting, Some(Neighbours::Auto));
    let parameter = match row.estimator {
        Estimator::Photons(Method::PhotonMap) => "k",
        _ => "d",
    };
    let tuned = if matches!(row.radius_setting, Some(Radius::Global)) {
        format!("{parameter} global")
    } else if auto {
        format!("{parameter} auto")
    } else {
        format!("best {parameter} swept")
    };
    match row.estimator {
        Estimator::PathTracing => "path tracing, per point".into(),
        Estimator::Photons(m) if m.is_detp() && row.by_auto => format!("DETP ({name}), {tuned}"),
        Estimator::Photons(Method::SphereCache) if row.q != 0.65 => {
            format!("{name} Q={}", row.q)
        }
        Estimator::Photons(m) if m.is_detp() => name.to_string(),
        Estimator::Photons(_) => format!("{name}, {tuned}"),
    }
}

/// The rows as the plots take them.
pub fn plot_rows(rows: &[CompareRow]) -> Vec<crate::output::plot::PlotRow> {
    rows.iter()
        .map(|r| crate::output::plot::PlotRow {
            method: series(r),
            detp: r.estimator.is_detp(),
            budget: if r.estimator == Estimator::PathTracing {
                u64::from(r.spp)
            } else {
                r.photons
            },
            seconds: r.seconds,
            error: r.error.weighted_rmse,
            reference_noise: r.error.reference_noise,
            r: f64::from(r.r),
        })
        .collect()
}

/// The sweep as CSV.
pub fn csv(rows: &[CompareRow]) -> String {
    let mut out = String::from("estimator,by_auto,photons,spp,radius_setting,radius_m,r,q,k_setting,k,seconds,direct_seconds,memory_bytes,weighted_rmse,relative_rmse,mean_bias,p95_relative_error,reference_noise,points,auto_choice,within_two_errors,largest_error_ratio\n");
    for r in rows {
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.estimator,
            r.by_auto,
            r.photons,
            r.spp,
            radius_label(r.radius_setting),
            r.radius,
            r.r,
            r.q,
            r.k_setting.map_or(String::new(), |k| k.to_string()),
            r.k,
            r.seconds,
            r.direct_seconds,
            r.memory_bytes,
            r.error.weighted_rmse,
            r.error.relative_rmse,
            r.error.mean_bias,
            r.error.p95,
            r.error.reference_noise,
            r.error.points,
            r.auto_choice.map_or("", Method::name),
            r.error.within_two_errors,
            r.error.largest_error_ratio
        ));
    }
    out
}

/// Seconds in a readable unit.
fn duration(seconds: f64) -> String {
    if seconds >= 3600.0 {
        format!("{:.1} h", seconds / 3600.0)
    } else if seconds >= 1.0 {
        format!("{seconds:.1} s")
    } else {
        format!("{:.1} ms", seconds * 1e3)
    }
}

/// The headline as Markdown: the error, both times and the ratio at the measured points,
/// and the modelled times at 10⁴ and 10⁵ points.
pub fn headline_markdown(h: &Headline) -> String {
    let b = &h.best;
    let which = match h.choice {
        HeadlineChoice::LeastError => "DETP's least error here".to_string(),
        HeadlineChoice::CheapestAtError(target) => format!(
            "At or below {:.2} %, DETP's cheapest configuration (fewest photons, then smallest radius)",
            100.0 * target
        ),
    };
    let mut out = format!(
        "**Headline.** {which}: {:.2} % weighted relative RMSE ({}{}, {} photons, d = {:.4} m ({}), {} points), {} with the direct light. \
         Per-point path tracing needs {:.0} paths per point for the same error ({}), {} at these points: DETP is **{:.2}×** as fast here.\n",
        100.0 * b.error.weighted_rmse,
        b.estimator,
        if b.by_auto { " by --method auto" } else { "" },
        b.photons,
        b.radius,
        radius_label(b.radius_setting),
        h.points,
        duration(h.detp_seconds),
        h.path_spp,
        if h.extrapolated {
            "extrapolated beyond the measured paths at the Monte Carlo rate, error ∝ 1/√spp"
        } else {
            "interpolated on its measured error curve in log–log"
        },
        duration(h.path_seconds),
        h.path_seconds / h.detp_seconds,
    );
    match (&h.model, &h.timing) {
        (Some(m), Some(t)) => {
            out.push_str(&format!(
                "\nModel: DETP takes a + b·P for P points — a = {} (tracing the photons, which do not depend on P), b = {:.3} ms per point (direct light, clipping, queries), \
                 from two timed runs of the configuration, at the {} points above ({}) and at {} points sampled over the surfaces ({}); its error does not depend on P (every point's estimate uses the same photons). \
                 Path tracing takes P·spp·c, c = {:.3} µs per path, timed right after them ({} paths at each of the {} points). Times are wall-clock on a shared machine.\n\n\
                 | points | DETP | path tracing, {:.0} paths per point | DETP faster by |\n| --- | --- | --- | --- |\n",
                duration(m.detp_fixed_seconds),
                1e3 * m.detp_seconds_per_point,
                h.points,
                duration(t.detp_seconds_here),
                t.points,
                duration(t.detp_seconds),
                1e6 * m.path_seconds_per_path,
                TIMING_PATHS,
                t.points,
                h.path_spp,
            ));
            for p in HEADLINE_POINTS {
                let (d, pt) = (m.detp_seconds(p as f64), m.path_seconds(p as f64, h.path_spp));
                out.push_str(&format!(
                    "| {p} | {} | {} | {:.2}× |\n",
                    duration(d),
                    duration(pt),
                    pt / d
                ));
            }
        }
        _ => out.push_str(
            "\nNo timing run at more points (--timing-points 0): DETP's cost per point is not measured, so no figure is given for 10⁴ or 10⁵ points; the times above are the sweep's rows.\n",
        ),
    }
    out
}

/// The sweep as Markdown: the headline, the table, and auto's record.
pub fn markdown(result: &CompareResult) -> String {
    let mut out = String::new();
    for h in headlines(result) {
        out.push_str(&headline_markdown(&h));
        out.push('\n');
    }
    out.push_str("| estimator | photons | paths per point | d (m) | r = Δx/d | Q | k | time (s) | of which direct light (s) | memory (MB) | weighted relative RMSE | relative RMSE | mean bias | p95 relative error | reference noise |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
    for r in &result.rows {
        let photon_row = r.estimator != Estimator::PathTracing;
        let dash = || "–".to_string();
        out.push_str(&format!(
            "| {}{} | {} | {} | {} | {} | {} | {} | {:.3} | {:.3} | {:.1} | {:.2} % | {:.2} % | {:+.2} % | {:.2} % | {:.2} % |\n",
            r.estimator,
            if r.by_auto { " (auto)" } else { "" },
            if photon_row { r.photons.to_string() } else { dash() },
            if photon_row { dash() } else { r.spp.to_string() },
            if r.radius > 0.0 {
                format!("{:.4} ({})", r.radius, radius_label(r.radius_setting))
            } else {
                dash()
            },
            if r.r > 0.0 { format!("{:.2}", r.r) } else { dash() },
            if r.estimator == Estimator::Photons(Method::SphereCache) { r.q.to_string() } else { dash() },
            match r.k_setting {
                Some(Neighbours::Auto) => format!("{} (auto)", r.k),
                Some(Neighbours::Fixed(k)) => k.to_string(),
                None => dash(),
            },
            r.seconds,
            r.direct_seconds,
            r.memory_bytes as f64 / 1e6,
            100.0 * r.error.weighted_rmse,
            100.0 * r.error.relative_rmse,
            100.0 * r.error.mean_bias,
            100.0 * r.error.p95,
            100.0 * r.error.reference_noise
        ));
    }
    if let Some((configs, share)) = auto_within_ten_percent(&result.rows) {
        out.push_str(&format!("\n`--method auto` picked a method within 10 % of the fastest in {:.0} % of {configs} configurations.\n", 100.0 * share));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weighted_rmse_weighs_points_by_their_irradiance() {
        let reference = ReferenceResult {
            irradiance: vec![DVec3::splat(1.0), DVec3::splat(3.0), DVec3::ZERO],
            standard_error: vec![DVec3::splat(0.01), DVec3::splat(0.03), DVec3::ZERO],
            tails: Vec::new(),
        };
        // RGB sums: reference 3, 9, 0; estimate 3.3, 9, 0.6.
        let estimate = [DVec3::splat(1.1), DVec3::splat(3.0), DVec3::splat(0.2)];
        // Error bars (sums) 0.3, 0.03, 0.15: the first point lies at 0.3/√(0.09 + 0.0009),
        // within 2; the second exactly on the reference; the third 0.6/0.15 = 4 off.
        let stated = [DVec3::splat(0.1), DVec3::splat(0.01), DVec3::splat(0.05)];
        let m = error_metrics(&estimate, &stated, &reference);
        assert!((m.within_two_errors - 2.0 / 3.0).abs() < 1e-12);
        assert!(
            (m.largest_error_ratio - 4.0).abs() < 1e-12,
            "{}",
            m.largest_error_ratio
        );
        let want = ((0.3f64 * 0.3 + 0.6 * 0.6) / (9.0 + 81.0)).sqrt();
        assert!(
            (m.weighted_rmse - want).abs() < 1e-12,
            "{}",
            m.weighted_rmse
        );
        let noise = ((0.03f64 * 0.03 + 0.09 * 0.09) / 90.0).sqrt();
        assert!((m.reference_noise - noise).abs() < 1e-12);
        assert_eq!(m.points, 2);
    }

    #[test]
    fn paths_for_an_error_follow_a_power_law_exactly_and_say_when_extrapolated() {
        // error = 0.5/√spp, measured at 64…4096.
        let curve: Vec<(u32, f64)> = [64u32, 256, 1024, 4096]
            .iter()
            .map(|&n| (n, 0.5 / f64::from(n).sqrt()))
            .collect();
        for spp in [100.0f64, 700.0, 3000.0] {
            let (got, extrapolated) = paths_for_error(&curve, 0.5 / spp.sqrt()).unwrap();
            assert!((got / spp - 1.0).abs() < 1e-9, "{got} for {spp}");
            assert!(!extrapolated);
        }
        let (got, extrapolated) = paths_for_error(&curve, 0.5 / 16384f64.sqrt()).unwrap();
        assert!((got / 16384.0 - 1.0).abs() < 1e-9 && extrapolated);
        let (got, extrapolated) = paths_for_error(&curve, 0.5 / 4f64.sqrt()).unwrap();
        assert!((got / 4.0 - 1.0).abs() < 1e-9 && extrapolated);
        assert_eq!(paths_for_error(&[], 0.1), None);
    }
}
