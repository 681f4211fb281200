//! `detp bench trace`: photon tracing speed against Embree's raw closest-hit rate on the
//! same triangles and against the tracer's own recorded queries replayed, and the tracer's
//! own work timed with Embree's answers read back, at 1 and 2 threads, in one process so
//! the ratios are comparable.

use super::commands::{build_bvh, load_scene};
use super::Failure;
use super::{LightFlags, LoadFlags};
use detp::detp::clip::DEFAULT_SECTORS;
use detp::detp::clip::{ClipShare, DiscSupport, Proofs};
use detp::detp::memory::HELD_SEGMENT_BYTES;
use detp::detp::points::{self, Points, Radius};
use detp::detp::scan::{scan, SegmentSlices};
use detp::detp::{BuiltMethod, IndexReport, Method, MethodSettings};
use detp::embree::{Device, EmbreeError, Hit, TriangleScene};
use detp::estimate::direct::{direct_irradiance, DirectSamples};
use detp::generate::tree;
use detp::geom::Disc;
use detp::photon::{
    trace_photons, trace_subset, trace_subset_into, PhotonRng, PhotonSubset, RaySet, TraceSettings,
    Tracer, TRACE_CHUNK,
};
use detp::scene::Scene;
use detp::scene::NO_LIGHT_ADVICE;
use glam::Vec3;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// CPU time this process's live threads have run (s), from the kernel's per-thread
/// accounting: the thread time of a phase is its difference, whatever else shares the
/// machine (wall-clock time × threads counts the time other jobs took from it). None where
/// /proc does not provide it.
fn thread_seconds() -> Option<f64> {
    let mut ns = 0u64;
    for task in std::fs::read_dir("/proc/self/task").ok()? {
        let stat = std::fs::read_to_string(task.ok()?.path().join("schedstat")).ok()?;
        ns += stat.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(ns as f64 * 1e-9)
}

/// Random rays: origins uniform in the bounds, directions uniform on the sphere.
fn random_rays(scene: &Scene, count: usize) -> Vec<(Vec3, Vec3, f32)> {
    (0..count as u64)
        .map(|i| {
            let mut rng = PhotonRng::for_photon(12345, i);
            let u = Vec3::new(rng.uniform(), rng.uniform(), rng.uniform());
            let origin = scene.bounds.min + u * (scene.bounds.max - scene.bounds.min);
            let z = 1.0 - 2.0 * rng.uniform();
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = std::f32::consts::TAU * rng.uniform();
            (origin, Vec3::new(r * phi.cos(), r * phi.sin(), z), 0.0)
        })
        .collect()
}

/// The closest-hit queries photons 0..n make — origin, direction and the ray's tag, as the
/// tracer asks them — and the BVH's answers, chunk by chunk in the tracer's chunks.
struct RecordedQueries {
    queries: Vec<Vec<(Vec3, Vec3, u32)>>,
    answers: Vec<Vec<Option<Hit>>>,
}

impl RecordedQueries {
    fn record(
        tracer: &Tracer,
        bvh: &TriangleScene,
        settings: &TraceSettings,
        keep_from: u8,
    ) -> Self {
        let (queries, answers) = (0..settings.photons.div_ceil(TRACE_CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut queries = Vec::new();
                let mut answers = Vec::new();
                for index in chunk_photons(c, settings.photons) {
                    tracer.trace_photon_answered(
                        index,
                        settings,
                        keep_from,
                        &mut |_| {},
                        &mut |origin, direction, tag| {
                            let hit =
                                bvh.intersect_tagged(origin, direction, 0.0, f32::INFINITY, tag);
                            queries.push((origin, direction, tag));
                            answers.push(hit);
                            hit
                        },
                    );
                }
                (queries, answers)
            })
            .unzip();
        RecordedQueries { queries, answers }
    }

    fn len(&self) -> usize {
        self.queries.iter().map(Vec::len).sum()
    }
}

/// Indices of the photons in chunk `chunk` of a run of `photons`, as the tracer chunks them.
fn chunk_photons(chunk: u64, photons: u64) -> std::ops::Range<u64> {
    chunk * TRACE_CHUNK..((chunk + 1) * TRACE_CHUNK).min(photons)
}

/// Closest hits a second of `rays` (origin, direction, t_near), on the current pool.
fn raw_embree_rate(bvh: &TriangleScene, rays: &[(Vec3, Vec3, f32)]) -> f64 {
    let start = Instant::now();
    let hits: usize = rays
        .par_chunks(4096)
        .map(|chunk| {
            chunk
                .iter()
                .filter(|(o, d, t_near)| {
                    // Every field read, as a tracer reads them.
                    std::hint::black_box(bvh.intersect(*o, *d, *t_near, f32::INFINITY)).is_some()
                })
                .count()
        })
        .sum();
    let seconds = start.elapsed().as_secs_f64();
    std::hint::black_box(hits);
    rays.len() as f64 / seconds
}

/// Seconds to ask Embree the tracer's very queries again, chunk by chunk on the current
/// pool, each hit read back as the tracer reads it.
fn replay_seconds(bvh: &TriangleScene, recorded: &RecordedQueries) -> f64 {
    let start = Instant::now();
    let hits: usize = recorded
        .queries
        .par_iter()
        .map(|chunk| {
            chunk
                .iter()
                .filter(|&&(origin, direction, tag)| {
                    std::hint::black_box(bvh.intersect_tagged(
                        origin,
                        direction,
                        0.0,
                        f32::INFINITY,
                        tag,
                    ))
                    .is_some()
                })
                .count()
        })
        .sum();
    std::hint::black_box(hits);
    start.elapsed().as_secs_f64()
}

/// `work` of photons 0..`photons` summed, in the tracer's chunks on the current pool.
fn per_photon_chunks(photons: u64, work: impl Fn(u64) -> u64 + Sync) -> u64 {
    (0..photons.div_ceil(TRACE_CHUNK))
        .into_par_iter()
        .map(|c| chunk_photons(c, photons).map(&work).sum::<u64>())
        .sum()
}

/// Seconds to draw every photon's emission (emitter, origin, direction, power) alone.
fn emission_seconds(tracer: &Tracer, settings: &TraceSettings) -> f64 {
    let start = Instant::now();
    let emitted = per_photon_chunks(settings.photons, |index| {
        let mut rng = PhotonRng::for_photon(settings.seed, index);
        let sample = tracer
            .emitters()
            .emit(tracer.scene(), index, settings.photons, &mut rng);
        u64::from(std::hint::black_box(sample).is_some())
    });
    std::hint::black_box(emitted);
    start.elapsed().as_secs_f64()
}

/// Seconds to trace every photon with each query answered from `recorded` instead of
/// Embree, handing the segments to a sink that keeps none: the tracer's own arithmetic
/// (emission and bounces), the same instructions on the same values, without a query.
fn answered_trace_seconds(
    tracer: &Tracer,
    settings: &TraceSettings,
    keep_from: u8,
    recorded: &RecordedQueries,
) -> f64 {
    let start = Instant::now();
    let landed: u64 = recorded
        .answers
        .par_iter()
        .enumerate()
        .map(|(c, answers)| {
            let mut answers = answers.iter();
            let mut landed = 0u64;
            for index in chunk_photons(c as u64, settings.photons) {
                tracer.trace_photon_answered(
                    index,
                    settings,
                    keep_from,
                    &mut |s| landed += u64::from(std::hint::black_box(s).landed),
                    &mut |_, _, _| {
                        // The same seed asks the same queries in the same order.
                        *answers.next().expect("one recorded answer per query")
                    },
                );
            }
            landed
        })
        .sum();
    std::hint::black_box(landed);
    start.elapsed().as_secs_f64()
}

/// Seconds to trace every photon handing its segments to a sink that keeps none: the
/// tracer without segment storage.
fn unstored_trace_seconds(tracer: &Tracer, settings: &TraceSettings, keep_from: u8) -> f64 {
    let start = Instant::now();
    let segments = per_photon_chunks(settings.photons, |index| {
        let mut landed = 0u64;
        tracer.trace_photon(index, settings, keep_from, &mut |s| {
            landed += u64::from(std::hint::black_box(s).landed)
        });
        landed
    });
    std::hint::black_box(segments);
    start.elapsed().as_secs_f64()
}

/// Which segments a run keeps: every one (`detp trace`'s ray files, the paper's methods)
/// or those that have bounced at least once (irradiance and render, whose direct light is
/// computed by shadow rays: the default).
const KEPT_FROM: [(u8, &str); 2] = [(0, "all"), (1, "bounced (default)")];

/// One mode's and thread count's medians: seconds per run of each part.
struct TraceTimes {
    keep_from: u8,
    threads: usize,
    random_rate: f64,
    queries: f64,
    stored: f64,
    /// Seconds per run: the replayed queries, emission alone, the tracer with Embree's
    /// answers read back (its own arithmetic), tracing without storing, the whole tracer
    /// (into a store whose memory it reuses, as batch after batch does), and the whole
    /// tracer into fresh memory (the first batch of a process).
    replay: f64,
    emission: f64,
    answered: f64,
    unstored: f64,
    full: f64,
    fresh: f64,
}

impl TraceTimes {
    fn ratio(&self) -> f64 {
        self.replay / self.full
    }

    /// The tracer's own work: emission, bounce arithmetic and storing segments.
    fn own(&self) -> f64 {
        self.answered + self.full - self.unstored
    }
}

pub fn trace(
    scene_path: Option<&Path>,
    photons: u64,
    repeats: usize,
    light: &LightFlags,
) -> Result<(), Failure> {
    let repeats = repeats.max(1);
    let (_temp, path) = tree_or(scene_path)?;
    let scene = load_scene(&path, &LoadFlags::local(light.clone()))?;
    let bvh = build_bvh(&scene, photons as f64 * detp::bvh::QUERIES_PER_PHOTON)?.bvh;
    let tracer = Tracer::new(&scene, &bvh);
    if tracer.emitters().is_empty() {
        return Err(Failure::Input(format!(
            "{}: the scene has no lights and no emissive surfaces: {NO_LIGHT_ADVICE}",
            path.display()
        )));
    }
    let random = random_rays(&scene, 1_000_000);
    let settings = TraceSettings {
        photons,
        seed: 1,
        max_bounces: 100,
    };
    let (_, traced) = trace_photons(&tracer, &settings, &|_| {});
    println!(
        "scene {} ({} triangles), {photons} photons per run ({:.2} segments a photon), median \
         of {repeats} runs",
        path.display(),
        scene.triangle_count(),
        traced.segments as f64 / photons.max(1) as f64,
    );
    let mut rows = Vec::new();
    for (keep_from, _) in KEPT_FROM {
        let recorded = RecordedQueries::record(&tracer, &bvh, &settings, keep_from);
        for threads in [1usize, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map_err(|e| Failure::Internal(e.to_string()))?;
            let mut runs: [Vec<f64>; 7] = Default::default();
            let mut store = RaySet::default();
            let mut stored = 0;
            pool.install(|| {
                for _ in 0..repeats {
                    runs[0].push(raw_embree_rate(&bvh, &random));
                    runs[1].push(replay_seconds(&bvh, &recorded));
                    runs[2].push(emission_seconds(&tracer, &settings));
                    runs[3].push(answered_trace_seconds(
                        &tracer, &settings, keep_from, &recorded,
                    ));
                    runs[4].push(unstored_trace_seconds(&tracer, &settings, keep_from));
                    let start = Instant::now();
                    trace_subset_into(
                        &tracer,
                        &settings,
                        PhotonSubset::ALL,
                        keep_from,
                        &|_| {},
                        &mut store,
                    );
                    runs[5].push(start.elapsed().as_secs_f64());
                    stored = std::hint::black_box(store.len());
                    let start = Instant::now();
                    let (fresh, _) =
                        trace_subset(&tracer, &settings, PhotonSubset::ALL, keep_from, &|_| {});
                    runs[6].push(start.elapsed().as_secs_f64());
                    std::hint::black_box(fresh.len());
                }
            });
            let [random_rate, replay, emission, answered, unstored, full, fresh] = runs.map(median);
            rows.push(TraceTimes {
                keep_from,
                threads,
                random_rate,
                queries: recorded.len() as f64,
                stored: stored as f64,
                replay,
                emission,
                answered,
                unstored,
                full,
                fresh,
            });
        }
    }
    let kept = |r: &TraceTimes| {
        KEPT_FROM
            .iter()
            .find(|(k, _)| *k == r.keep_from)
            .map_or("", |(_, name)| name)
    };
    println!(
        "| segments kept | threads | Embree queries a photon | Embree, random rays | Embree, \
         the tracer's queries replayed | tracer, Embree queries | tracer / replayed | \
         photons/s | segments stored/s |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for r in &rows {
        println!(
            "| {} | {} | {:.2} | {:.2} M/s | {:.2} M/s | {:.2} M/s | {:.2} | {:.2} M | {:.2} M |",
            kept(r),
            r.threads,
            r.queries / photons.max(1) as f64,
            r.random_rate / 1e6,
            r.queries / r.replay / 1e6,
            r.queries / r.full / 1e6,
            r.ratio(),
            photons as f64 / r.full / 1e6,
            r.stored / r.full / 1e6,
        );
    }
    println!();
    println!(
        "where a photon's time goes (wall-clock ns a photon; parts by difference of runs; \
         \"together\": what Embree and the tracer's arithmetic cost run interleaved beyond \
         each alone; ceiling: tracer / replayed were the tracer's own work free of that):"
    );
    println!(
        "| segments kept | threads | Embree queries | emission | bounce arithmetic | together | \
         storing segments | whole tracer | fresh store's page faults (first run) | own work / \
         Embree | ceiling |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let ns = 1e9 / photons.max(1) as f64;
    for r in &rows {
        println!(
            "| {} | {} | {:.0} | {:.0} | {:.0} | {:+.0} | {:.0} | {:.0} | +{:.0} | {:.2} | {:.2} |",
            kept(r),
            r.threads,
            r.replay * ns,
            r.emission * ns,
            (r.answered - r.emission) * ns,
            (r.unstored - r.answered - r.replay) * ns,
            (r.full - r.unstored) * ns,
            r.full * ns,
            (r.fresh - r.full) * ns,
            r.own() / r.replay,
            r.replay / (r.replay + r.own()),
        );
    }
    Ok(())
}

/// What `detp bench irradiance` sweeps.
pub struct IrradianceBench {
    pub scene: Option<PathBuf>,
    pub photons: Vec<u64>,
    pub radii: Vec<Radius>,
    /// Keep every k-th vertex (1 = all): varies nP at fixed geometry.
    pub every: Vec<usize>,
    pub methods: Vec<Method>,
    pub repeats: usize,
    /// raw is skipped above this many ray–disc tests.
    pub max_raw_tests: f64,
    /// A series (method, threads, points) stops growing d or nR after a run this long.
    pub cap_seconds: f64,
    /// disc-octree depth (None: down to the disc diameter, §4.2).
    pub octree_depth: Option<u32>,
    /// Light added to the scene (--sun, --sky).
    pub light: LightFlags,
    /// Measure only the cost of clipping discs and of direct light.
    pub parts_only: bool,
    /// Points sampled uniformly over the surface area instead of the vertices.
    pub samples: Option<usize>,
    /// Discs clipped in [`DEFAULT_SECTORS`] sectors, as `detp irradiance` counts them,
    /// instead of the paper's whole discs.
    pub clipped: bool,
    /// Nested radii counted, one row each (`detp irradiance` counts `AUTO_LEVELS`).
    pub rings: Vec<usize>,
}

struct Row {
    rings: usize,
    threads: usize,
    segments: usize,
    points: usize,
    r: f32,
    d: f32,
    method: Method,
    seconds: f64,
    build: f64,
    /// Thread time of the queries alone (all threads, build excluded), median of the runs.
    query_cpu: f64,
    index_bytes: u64,
    tests: u64,
    crossings: u64,
}

/// Bytes a method's own structure held (besides the rays and discs every method reads).
/// `embree_before` is what Embree held before the run (the triangle BVH), so only the disc
/// BVH's peak is counted.
fn index_bytes(report: &IndexReport, device: &Device, embree_before: u64, threads: usize) -> u64 {
    match report {
        IndexReport::Raw => 0,
        // One chain per thread.
        IndexReport::SphereCache(s) => {
            (s.peak_chain_segments as f64 * HELD_SEGMENT_BYTES) as u64 * threads as u64
        }
        // One path of lists per thread.
        IndexReport::BoxTree(s) => {
            (s.peak_path_segments as f64 * HELD_SEGMENT_BYTES) as u64 * threads as u64
        }
        IndexReport::DiscEmbree { discs } => {
            device.memory_peak_bytes().saturating_sub(embree_before)
                + (*discs * std::mem::size_of::<Disc>()) as u64
        }
        IndexReport::DiscOctree { bytes, .. } | IndexReport::DiscBvh { bytes, .. } => *bytes as u64,
    }
}

fn tree_or(path: Option<&Path>) -> Result<(Option<tempfile::TempDir>, PathBuf), Failure> {
    match path {
        Some(p) => Ok((None, p.to_path_buf())),
        None => {
            let temp = tempfile::tempdir().map_err(|e| Failure::Internal(e.to_string()))?;
            let p = temp.path().join("tree.glb");
            let doc =
                tree::tree_scene(&tree::TreeSettings::default()).expect("default tree is valid");
            doc.write(&p)
                .map_err(|e| Failure::Internal(e.to_string()))?;
            Ok((Some(temp), p))
        }
    }
}

/// The sphere cache's inner loop alone, on a list the size of an innermost sphere's
/// (4096 segments, 116 kB: cache-resident, as in the sphere cache), 1 thread: ray–disc
/// tests per second, median of 5.
fn inner_loop_rate(rays: &RaySet, discs: &[Disc]) -> f64 {
    let n = rays.len().min(4096);
    let slices = SegmentSlices {
        ox: &rays.origin_x[..n],
        oy: &rays.origin_y[..n],
        oz: &rays.origin_z[..n],
        dx: &rays.dir_x[..n],
        dy: &rays.dir_y[..n],
        dz: &rays.dir_z[..n],
        t_end: &rays.t_end[..n],
    };
    let sample: Vec<&Disc> = discs
        .iter()
        .step_by((discs.len() / 2048).max(1))
        .take(2048)
        .collect();
    let rates = (0..5)
        .map(|_| {
            let start = Instant::now();
            let mut hits = 0usize;
            for d in &sample {
                scan(&slices, d, |_| hits += 1);
            }
            std::hint::black_box(hits);
            (sample.len() * n) as f64 / start.elapsed().as_secs_f64()
        })
        .collect();
    median(rates)
}

pub fn irradiance(b: &IrradianceBench) -> Result<(), Failure> {
    let (_temp, path) = tree_or(b.scene.as_deref())?;
    let scene = load_scene(&path, &LoadFlags::local(b.light.clone()))?;
    let most_photons = b.photons.iter().copied().max().unwrap_or(0);
    let bvh = build_bvh(&scene, most_photons as f64 * detp::bvh::QUERIES_PER_PHOTON)?.bvh;
    let tracer = Tracer::new(&scene, &bvh);
    let device = bvh.device().clone();
    let all = match b.samples {
        Some(n) => points::samples(&scene, n, 1),
        None => points::vertices(&scene),
    };
    println!(
        "scene {} ({} triangles, {} {}); {} discs; median of {} runs; index = the method's own structure",
        path.display(),
        scene.triangles.len(),
        all.len(),
        if b.samples.is_some() { "sampled points" } else { "vertices" },
        if b.clipped {
            format!("clipped ({DEFAULT_SECTORS} sectors)")
        } else {
            "whole".into()
        },
        b.repeats
    );
    let mut rows = Vec::new();
    let mut stopped: std::collections::HashSet<(usize, Method, usize, usize)> = Default::default();
    let mut photon_sets = Vec::new();
    for &photons in &b.photons {
        let (rays, _) = trace_photons(
            &tracer,
            &TraceSettings {
                photons,
                seed: 1,
                max_bounces: 100,
            },
            &|_| {},
        );
        photon_sets.push(rays);
    }
    support_and_direct_costs(&scene, &bvh, &all, b.repeats);
    if b.parts_only {
        return Ok(());
    }
    let inner = inner_loop_rate(
        photon_sets.last().expect("at least one photon count"),
        &all.discs(0.01 * scene.bounds.diagonal()),
    );
    println!(
        "sphere-cache inner loop (kernel over SoA segments, 1 thread): {:.2} G ray-disc tests/s",
        inner / 1e9
    );
    println!();
    println!("| rings | threads | segments | points | r = Δx/d | d (m) | method | time (s) | build (s) | index (MB) | tests | crossings/segment | M segments/s/thread | G tests/s/core | query thread time (s) | ns thread time/crossing |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| Failure::Internal(e.to_string()))?;
        for rays in &photon_sets {
            for &every in &b.every {
                let pts = Points {
                    positions: all.positions.iter().step_by(every).copied().collect(),
                    normals: all.normals.iter().step_by(every).copied().collect(),
                    world: Vec::new(),
                };
                let spacing = pool.install(|| pts.mean_spacing());
                for radius in &b.radii {
                    let d = radius.resolve(&scene, &pts);
                    let discs = pts.discs(d);
                    // The paper's whole discs: the methods' own cost, compared as in §3; or
                    // the supports `detp irradiance` counts in.
                    let sectors = if b.clipped {
                        DiscSupport::clipped(&discs, &scene, &bvh, DEFAULT_SECTORS, &|_| {})
                    } else {
                        DiscSupport::whole(&discs)
                    };
                    for (&method, &rings) in b
                        .methods
                        .iter()
                        .flat_map(|m| b.rings.iter().map(move |r| (m, r)))
                    {
                        let support = sectors.clone().with_levels(&discs, rings);
                        let series = (threads, method, pts.len(), rings);
                        if stopped.contains(&series) {
                            continue;
                        }
                        if method == Method::Raw
                            && (rays.len() * discs.len()) as f64 > b.max_raw_tests
                        {
                            continue;
                        }
                        let settings = MethodSettings {
                            q: 0.65,
                            octree_depth: b.octree_depth,
                            scene_radius: scene.bounding_radius(),
                        };
                        let mut times = Vec::new();
                        let mut query_cpu = Vec::new();
                        let mut last = None;
                        for _ in 0..b.repeats.max(1) {
                            device.reset_memory_peak();
                            let embree_before = device.memory_bytes();
                            let start = Instant::now();
                            let (built, build) = pool
                                .install(|| {
                                    let built = BuiltMethod::build(
                                        method, &discs, &support, &settings, &device,
                                    )?;
                                    Ok::<_, EmbreeError>((built, start.elapsed().as_secs_f64()))
                                })
                                .map_err(|e| Failure::Internal(e.to_string()))?;
                            let cpu_before = thread_seconds();
                            let (crossings, report) = pool.install(|| built.query(rays, false));
                            if let (Some(before), Some(after)) = (cpu_before, thread_seconds()) {
                                query_cpu.push(after - before);
                            }
                            times.push(start.elapsed().as_secs_f64());
                            let bytes = index_bytes(&report, &device, embree_before, threads);
                            last = Some((crossings, build, bytes));
                            if times[0] > b.cap_seconds {
                                break;
                            }
                        }
                        let (crossings, build, bytes) = last.expect("ran at least once");
                        let row = Row {
                            rings,
                            threads,
                            segments: rays.len(),
                            points: discs.len(),
                            r: spacing / d,
                            d,
                            method,
                            seconds: median(times),
                            build,
                            query_cpu: if query_cpu.is_empty() {
                                f64::NAN
                            } else {
                                median(query_cpu)
                            },
                            index_bytes: bytes,
                            tests: crossings.tests,
                            crossings: crossings.crossings,
                        };
                        if row.seconds > b.cap_seconds {
                            stopped.insert(series);
                        }
                        println!(
                            "| {} | {} | {} | {} | {:.2} | {:.4} | {} | {:.3} | {:.3} | {:.1} | {:.3e} | {:.2} | {:.3} | {:.3} | {:.3} | {:.1} |",
                            row.rings,
                            row.threads,
                            row.segments,
                            row.points,
                            row.r,
                            row.d,
                            row.method,
                            row.seconds,
                            row.build,
                            row.index_bytes as f64 / 1e6,
                            row.tests as f64,
                            row.crossings as f64 / row.segments.max(1) as f64,
                            row.segments as f64 / row.seconds / threads as f64 / 1e6,
                            row.tests as f64 / row.seconds / threads as f64 / 1e9,
                            row.query_cpu,
                            row.query_cpu * 1e9 / row.crossings.max(1) as f64
                        );
                        rows.push(row);
                    }
                }
            }
        }
    }
    print_zones(&rows);
    Ok(())
}

/// What the accurate estimator adds to DETP, per point: clipping each disc (two rays per
/// sector) and direct light by shadow rays, at 2 threads, medians of `repeats` runs.
fn support_and_direct_costs(scene: &Scene, bvh: &TriangleScene, pts: &Points, repeats: usize) {
    let d = 0.01 * scene.bounds.diagonal();
    let discs = pts.discs(d);
    println!(
        "clipping {} discs of d = 1 % of the diagonal, and direct light at the same points:",
        discs.len()
    );
    println!();
    println!("| part | rays per point | time (s) | µs per point | M rays/s |");
    println!("| --- | --- | --- | --- | --- |");
    let row = |part: String, rays: f64, times: Vec<f64>| {
        let t = median(times);
        let n = discs.len().max(1) as f64;
        println!(
            "| {part} | {:.1} | {t:.3} | {:.2} | {:.2} |",
            rays / n,
            t / n * 1e6,
            rays / t / 1e6
        );
    };
    // Each sector count both ways, in alternation, so that the machine's drift falls on
    // both alike; the supports must be the same bits.
    for sectors in [8u32, 16, 32, 64] {
        let mut times = [Vec::new(), Vec::new()];
        let mut shares: [Option<ClipShare>; 2] = [None, None];
        for _ in 0..repeats.max(1) {
            for (way, proofs) in [Proofs::EveryRayCast, Proofs::ProvenRaysSkipped]
                .into_iter()
                .enumerate()
            {
                let start = Instant::now();
                let share =
                    ClipShare::clipped(&discs, scene, bvh, sectors, (0, 1), proofs, &|_| {});
                times[way].push(start.elapsed().as_secs_f64());
                shares[way] = Some(share);
            }
        }
        let [rays, proven] = shares.map(|s| s.expect("at least one run"));
        let same = if rays.free_squared == proven.free_squared {
            "same supports"
        } else {
            "SUPPORTS DIFFER"
        };
        let [ray_times, proven_times] = times;
        row(
            format!("clip, {sectors} sectors, every ray cast"),
            rays.rays_cast as f64,
            ray_times,
        );
        row(
            format!("clip, {sectors} sectors, proven rays skipped ({same})"),
            proven.rays_cast as f64,
            proven_times,
        );
    }
    let mut times = Vec::new();
    let mut rays = 0;
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        let direct = direct_irradiance(
            scene,
            bvh,
            &pts.positions,
            &pts.normals,
            DirectSamples::Auto,
            1,
            &|_| {},
        );
        times.push(start.elapsed().as_secs_f64());
        rays = direct.shadow_rays;
    }
    row("direct light (auto samples)".into(), rays as f64, times);
    println!();
}

/// Which method was fastest in each of the paper's zones of r = Δx/d (§3): over all
/// methods, and between the two the paper compares (sphere cache, octree).
fn print_zones(rows: &[Row]) {
    let mut groups: std::collections::BTreeMap<(usize, usize, usize, u32), Vec<&Row>> =
        Default::default();
    // The zones compare methods at the first ring count asked for.
    let rings = rows.first().map_or(1, |r| r.rings);
    for row in rows.iter().filter(|r| r.rings == rings) {
        groups
            .entry((row.threads, row.segments, row.points, row.d.to_bits()))
            .or_default()
            .push(row);
    }
    let zone_of = |r: f32| {
        if r <= 2.0 {
            0
        } else if r < 6.0 {
            1
        } else {
            2
        }
    };
    let mut overall: [std::collections::BTreeMap<Method, usize>; 3] = Default::default();
    let mut paper: [std::collections::BTreeMap<Method, usize>; 3] = Default::default();
    for runs in groups.values() {
        let fastest = |keep: &dyn Fn(Method) -> bool| {
            runs.iter()
                .filter(|r| keep(r.method))
                .min_by(|a, b| a.seconds.total_cmp(&b.seconds))
                .map(|r| (zone_of(r.r), r.method))
        };
        if let Some((z, m)) = fastest(&|m| m != Method::Raw) {
            *overall[z].entry(m).or_default() += 1;
        }
        let pair = runs
            .iter()
            .filter(|r| matches!(r.method, Method::SphereCache | Method::DiscOctree))
            .count();
        if pair == 2 {
            if let Some((z, m)) =
                fastest(&|m| matches!(m, Method::SphereCache | Method::DiscOctree))
            {
                *paper[z].entry(m).or_default() += 1;
            }
        }
    }
    let list = |counts: &std::collections::BTreeMap<Method, usize>| {
        counts
            .iter()
            .map(|(m, n)| format!("{m} ({n})"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    println!();
    println!("| zone | fastest of all methods (configurations) | sphere cache vs octree, the paper's pair (configurations) |");
    println!("| --- | --- | --- |");
    for (z, name) in ["r ≤ 2", "2 < r < 6", "r ≥ 6"].iter().enumerate() {
        println!("| {name} | {} | {} |", list(&overall[z]), list(&paper[z]));
    }
}
