//! The compare sweep: every (method, photons, radius, Q) configuration, its wall time, its
//! memory, and its error against the reference.

use crate::detp::clip::DiscSupport;
use crate::detp::photon_map::PhotonMap;
use crate::detp::points::{Points, Radius};
use crate::detp::{estimate_timed, select, IndexReport, Method, MethodSettings};
use crate::embree::{Device, TriangleScene};
use crate::photon::{trace_photons, TraceSettings, Tracer};
use crate::reference::ReferenceResult;
use crate::scene::Scene;
use glam::DVec3;
use std::time::Instant;

/// What to sweep.
#[derive(Debug, Clone)]
pub struct CompareSettings {
    pub methods: Vec<Method>,
    pub photons: Vec<u64>,
    pub radii: Vec<Radius>,
    pub q_values: Vec<f32>,
    pub k: usize,
    pub seed: u64,
    pub max_bounces: u8,
}

/// One configuration's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareRow {
    pub method: Method,
    pub photons: u64,
    pub segments: usize,
    pub radius: f32,
    /// r = Δx/d (paper §3).
    pub r: f32,
    pub q: f32,
    /// Tracing plus estimating, seconds.
    pub seconds: f64,
    /// Stored rays plus the method's own structure, bytes.
    pub memory_bytes: u64,
    pub error: ErrorMetrics,
    /// What `--method auto` would pick for this configuration.
    pub auto_choice: Method,
}

/// Error of an estimate against the reference, on the mean of the RGB channels, over the
/// points where the reference is non-zero. Errors are normalised by the mean reference
/// irradiance, so a few nearly dark points (where any disc or photon estimator is biased
/// by its kernel's reach across a shadow edge) cannot dominate; the 95th percentile is
/// per point, over points above 5 % of the median.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ErrorMetrics {
    /// √mean (E − E_ref)² / mean E_ref
    pub relative_rmse: f64,
    /// mean (E − E_ref) / mean E_ref
    pub mean_bias: f64,
    /// 95th percentile of |E − E_ref| / E_ref
    pub p95: f64,
    /// The reference's own noise on the same scale, √mean se² / mean E_ref: an error
    /// below it is not resolved by the reference.
    pub reference_noise: f64,
    pub points: usize,
}

fn mean(v: DVec3) -> f64 {
    (v.x + v.y + v.z) / 3.0
}

pub fn error_metrics(estimate: &[DVec3], reference: &ReferenceResult) -> ErrorMetrics {
    let rows: Vec<(f64, f64, f64)> = estimate
        .iter()
        .zip(&reference.irradiance)
        .zip(&reference.standard_error)
        .map(|((e, r), se)| (mean(*e), mean(*r), mean(*se)))
        .filter(|(_, r, _)| *r > 0.0)
        .collect();
    if rows.is_empty() {
        return ErrorMetrics::default();
    }
    let n = rows.len() as f64;
    let mean_ref = rows.iter().map(|r| r.1).sum::<f64>() / n;
    let rmse = (rows.iter().map(|(e, r, _)| (e - r).powi(2)).sum::<f64>() / n).sqrt() / mean_ref;
    let bias = rows.iter().map(|(e, r, _)| e - r).sum::<f64>() / n / mean_ref;
    let noise = (rows.iter().map(|(_, _, se)| se * se).sum::<f64>() / n).sqrt() / mean_ref;
    let mut refs: Vec<f64> = rows.iter().map(|r| r.1).collect();
    refs.sort_by(f64::total_cmp);
    let floor = 0.05 * refs[refs.len() / 2];
    let mut per_point: Vec<f64> = rows
        .iter()
        .filter(|r| r.1 > floor)
        .map(|(e, r, _)| (e - r).abs() / r)
        .collect();
    per_point.sort_by(f64::total_cmp);
    let p95 = per_point
        .get(((per_point.len() as f64 * 0.95) as usize).min(per_point.len().saturating_sub(1)))
        .copied()
        .unwrap_or(0.0);
    ErrorMetrics {
        relative_rmse: rmse,
        mean_bias: bias,
        p95,
        reference_noise: noise,
        points: rows.len(),
    }
}

/// Runs the sweep; `progress` is called once per configuration.
pub fn run(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    reference: &ReferenceResult,
    settings: &CompareSettings,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<CompareRow>, crate::embree::EmbreeError> {
    let tracer = Tracer::new(scene, bvh);
    let device: Device = bvh.device().clone();
    let spacing = points.mean_spacing();
    let mut rows = Vec::new();
    for &photons in &settings.photons {
        let trace_start = Instant::now();
        let (rays, _) = trace_photons(
            &tracer,
            &TraceSettings {
                photons,
                seed: settings.seed,
                max_bounces: settings.max_bounces,
            },
            &|_| {},
        );
        let trace_seconds = trace_start.elapsed().as_secs_f64();
        let ray_bytes = rays.memory_bytes() as u64;
        for radius in &settings.radii {
            let d = radius.resolve(scene, points);
            let discs = points.discs(d);
            let support = DiscSupport::whole(&discs);
            for &q in &settings.q_values {
                let auto_choice =
                    select::choose(spacing, d, rays.len() as f64, scene.bounding_radius(), q)
                        .method;
                for &method in &settings.methods {
                    // Q only changes the sphere cache; the other methods run once per radius.
                    if method != Method::SphereCache && q != settings.q_values[0] {
                        continue;
                    }
                    let start = Instant::now();
                    let (estimate, index) = if method == Method::PhotonMap {
                        let map = PhotonMap::build(&rays);
                        let e =
                            map.irradiance(&rays, &points.positions, &points.normals, settings.k);
                        (e, map.landings() as u64 * 32)
                    } else {
                        device.reset_memory_peak();
                        let before = device.memory_bytes();
                        let method_settings = MethodSettings {
                            q,
                            octree_depth: None,
                            scene_radius: scene.bounding_radius(),
                        };
                        let ((crossings, report), _) = estimate_timed(
                            method,
                            &rays,
                            &discs,
                            &support,
                            &method_settings,
                            &device,
                            false,
                        )?;
                        let bytes = match report {
                            IndexReport::Raw => 0,
                            IndexReport::SphereCache(s) => {
                                s.peak_chain_segments * 32 * rayon::current_num_threads() as u64
                            }
                            IndexReport::DiscEmbree { discs } => {
                                device.memory_peak_bytes().saturating_sub(before)
                                    + discs as u64 * 28
                            }
                            IndexReport::DiscOctree { bytes, .. } => bytes as u64,
                        };
                        (crossings.irradiance(&support), bytes)
                    };
                    let seconds = trace_seconds + start.elapsed().as_secs_f64();
                    rows.push(CompareRow {
                        method,
                        photons,
                        segments: rays.len(),
                        radius: d,
                        r: if d > 0.0 { spacing / d } else { 0.0 },
                        q,
                        seconds,
                        memory_bytes: ray_bytes + index,
                        error: error_metrics(&estimate, reference),
                        auto_choice,
                    });
                    progress();
                }
            }
        }
    }
    Ok(rows)
}

/// Configurations (photons, radius, Q) where several DETP methods ran, and the fraction of
/// them in which auto's pick was within 10 % of the fastest.
pub fn auto_within_ten_percent(rows: &[CompareRow]) -> Option<(usize, f64)> {
    let mut groups: std::collections::BTreeMap<(u64, u32, u32), Vec<&CompareRow>> =
        Default::default();
    for row in rows.iter().filter(|r| r.method.is_detp()) {
        groups
            .entry((row.photons, row.radius.to_bits(), row.q.to_bits()))
            .or_default()
            .push(row);
    }
    let mut total = 0;
    let mut good = 0;
    for runs in groups.values().filter(|g| g.len() > 1) {
        let fastest = runs.iter().map(|r| r.seconds).fold(f64::INFINITY, f64::min);
        if let Some(chosen) = runs.iter().find(|r| r.method == runs[0].auto_choice) {
            total += 1;
            if chosen.seconds <= 1.1 * fastest {
                good += 1;
            }
        }
    }
    (total > 0).then(|| (total, good as f64 / total as f64))
}

/// The rows as the plots take them.
pub fn plot_rows(rows: &[CompareRow]) -> Vec<crate::output::plot::PlotRow> {
    rows.iter()
        .map(|r| crate::output::plot::PlotRow {
            method: if r.method == Method::SphereCache && r.q != 0.65 {
                format!("sphere-cache Q={}", r.q)
            } else {
                r.method.name().to_string()
            },
            detp: r.method.is_detp(),
            photons: r.photons,
            seconds: r.seconds,
            relative_rmse: r.error.relative_rmse,
            reference_noise: r.error.reference_noise,
            r: f64::from(r.r),
        })
        .collect()
}

/// The sweep as CSV.
pub fn csv(rows: &[CompareRow]) -> String {
    let mut out = String::from("method,photons,segments,radius_m,r,q,seconds,memory_bytes,relative_rmse,mean_bias,p95_relative_error,reference_noise,points,auto_choice\n");
    for r in rows {
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.method,
            r.photons,
            r.segments,
            r.radius,
            r.r,
            r.q,
            r.seconds,
            r.memory_bytes,
            r.error.relative_rmse,
            r.error.mean_bias,
            r.error.p95,
            r.error.reference_noise,
            r.error.points,
            r.auto_choice
        ));
    }
    out
}

/// The sweep as a Markdown table, with auto's record.
pub fn markdown(rows: &[CompareRow]) -> String {
    let mut out = String::from("| method | photons | d (m) | r = Δx/d | Q | time (s) | memory (MB) | relative RMSE | mean bias | p95 relative error | reference noise |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
    for r in rows {
        out.push_str(&format!(
            "| {} | {} | {:.4} | {:.2} | {} | {:.3} | {:.1} | {:.2} % | {:+.2} % | {:.2} % | {:.2} % |\n",
            r.method,
            r.photons,
            r.radius,
            r.r,
            r.q,
            r.seconds,
            r.memory_bytes as f64 / 1e6,
            100.0 * r.error.relative_rmse,
            100.0 * r.error.mean_bias,
            100.0 * r.error.p95,
            100.0 * r.error.reference_noise
        ));
    }
    if let Some((configs, share)) = auto_within_ten_percent(rows) {
        out.push_str(&format!("\n`--method auto` picked a method within 10 % of the fastest in {:.0} % of {configs} configurations.\n", 100.0 * share));
    }
    out
}
