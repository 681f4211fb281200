//! `detp irradiance`: irradiance at points by a DETP method or the photon map, written as
//! CSV, with optional run statistics as JSON.

use super::commands::{build_bvh, load_scene};
use super::{check_memory, progress, Failure};
use detp::detp::batches::{BatchSums, BATCHES};
use detp::detp::disc_index::PhotonSubset;
use detp::detp::photon_map::PhotonMap;
use detp::detp::points::{self, Points, Radius};
use detp::detp::{disc_index, BuiltMethod, IndexReport, Method, MethodSettings};
use detp::embree::DiscScene;
use detp::photon::{read_ray_file, trace_photons, RaySet, TraceSettings, TraceStats, Tracer};
use glam::DVec3;
use serde_json::json;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Where the irradiance points come from.
pub enum PointSource {
    Vertices,
    Csv(PathBuf),
    Samples(usize),
}

impl PointSource {
    /// The points, in the scene's frame; `--samples` are seeded by `seed`.
    pub fn load(&self, scene: &detp::scene::Scene, seed: u64) -> Result<Points, Failure> {
        Ok(match self {
            PointSource::Vertices => points::vertices(scene),
            PointSource::Samples(n) => points::samples(scene, *n, seed),
            PointSource::Csv(path) => points::from_csv(path, scene).map_err(input)?,
        })
    }
}

/// Points with irradiance and standard error as CSV:
/// `x,y,z,nx,ny,nz,E_r,E_g,E_b,se_r,se_g,se_b` (world coordinates; W/m²).
pub fn points_csv(pts: &Points, irradiance: &[DVec3], standard_error: &[DVec3]) -> String {
    let mut csv = String::from("x,y,z,nx,ny,nz,E_r,E_g,E_b,se_r,se_g,se_b\n");
    for (((w, n), e), se) in pts
        .world
        .iter()
        .zip(&pts.normals)
        .zip(irradiance)
        .zip(standard_error)
    {
        let (x, y, z) = (coordinate(w.x), coordinate(w.y), coordinate(w.z));
        let _ = writeln!(
            csv,
            "{x},{y},{z},{},{},{},{},{},{},{},{},{}",
            n.x, n.y, n.z, e.x, e.y, e.z, se.x, se.y, se.z
        );
    }
    csv
}

/// A world coordinate as text: the f32 it equals when it does (vertices of a scene centred
/// at the origin), else in full f64.
pub fn coordinate(x: f64) -> String {
    let single = x as f32;
    if f64::from(single) == x {
        single.to_string()
    } else {
        x.to_string()
    }
}

/// `--method`: a method, or chosen from the scene and parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MethodArg {
    Auto,
    Fixed(Method),
}

/// How irradiance is estimated: shared by `detp irradiance` and `detp render`.
pub struct Estimation {
    pub method: MethodArg,
    pub photons: u64,
    pub radius: Radius,
    pub seed: u64,
    pub max_bounces: u8,
    pub q: f32,
    pub depth: Option<u32>,
    pub k: usize,
    pub rays: Option<PathBuf>,
    pub memory_limit: u64,
    /// Stop tracing once the 95th-percentile relative standard error is below this.
    pub target_error: Option<f64>,
}

/// Irradiance and standard error per point, with what the run measured.
pub struct Estimate {
    pub irradiance: Vec<DVec3>,
    pub standard_error: Vec<DVec3>,
    pub method: Method,
    pub radius: f32,
    pub stats: serde_json::Map<String, serde_json::Value>,
}

/// What `detp irradiance` writes, told by each `--out` file's extension.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    Csv(PathBuf),
    /// The scene with per-vertex irradiance (`.glb`, or `.gltf` with an embedded buffer).
    LitGltf(PathBuf),
}

impl Output {
    pub fn from_path(path: PathBuf) -> Result<Output, Failure> {
        let extension = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        match extension.as_deref() {
            Some("csv") => Ok(Output::Csv(path)),
            Some("glb" | "gltf") => Ok(Output::LitGltf(path)),
            _ => Err(Failure::Input(format!(
                "{}: cannot tell what to write; give a .csv, .glb or .gltf file",
                path.display()
            ))),
        }
    }
}

pub struct IrradianceArgs {
    pub scene: PathBuf,
    pub points: PointSource,
    pub estimation: Estimation,
    pub outputs: Vec<Output>,
    /// Cut triangles to this edge length (m, or % of the diagonal) before taking vertices.
    pub refine: Option<Radius>,
    pub stats: Option<PathBuf>,
    pub allow_external_files: bool,
}

/// Bytes per vertex of a refined mesh while it is in use (position, normal, point, disc,
/// index entry, irradiance and error).
const BYTES_PER_REFINED_VERTEX: f64 = 160.0;

/// The scene with triangles cut to edges of at most `length` (after a memory check), or
/// None when no refinement is asked for.
pub fn refine(
    scene: &detp::scene::Scene,
    scene_path: &Path,
    length: Option<Radius>,
    memory_limit: u64,
) -> Result<Option<detp::scene::Scene>, Failure> {
    let Some(length) = length else {
        return Ok(None);
    };
    let metres = match length {
        Radius::Absolute(m) => m,
        Radius::Relative(f) => f * scene.bounds.diagonal(),
        Radius::Auto => f32::NAN,
    };
    if !(metres.is_finite() && metres > 0.0) {
        return Err(Failure::Input(format!(
            "{}: --refine {length} gives {metres} m for this scene; give a length in metres",
            scene_path.display()
        )));
    }
    check_memory(
        &format!("refining to {metres:.4} m edges"),
        scene.refined_vertex_estimate(metres) as f64 * BYTES_PER_REFINED_VERTEX,
        memory_limit,
        "give a longer --refine length",
    )?;
    Ok(Some(scene.refined(metres)))
}

/// Peak resident memory of this process so far (Linux `VmHWM`), in bytes.
fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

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

    /// Records the time since the previous lap under `name`.
    pub fn lap(&mut self, name: &str) {
        self.record(name, self.last.elapsed().as_secs_f64());
    }

    /// Records `seconds` under `name` and restarts the clock.
    fn record(&mut self, name: &str, seconds: f64) {
        self.seconds.insert(name.to_string(), json!(seconds));
        self.last = Instant::now();
    }
}

fn input(e: impl std::fmt::Display) -> Failure {
    Failure::Input(e.to_string())
}

pub fn run(args: &IrradianceArgs) -> Result<(), Failure> {
    let mut phases = PhaseClock::start();
    if !matches!(args.points, PointSource::Vertices)
        && args.outputs.iter().any(|o| matches!(o, Output::LitGltf(_)))
    {
        return Err(Failure::Input(
            "a lit .glb/.gltf carries irradiance per vertex: give --vertices".into(),
        ));
    }
    if args.refine.is_some() && !matches!(args.points, PointSource::Vertices) {
        return Err(Failure::Input(
            "--refine cuts the mesh whose vertices are the points: give --vertices".into(),
        ));
    }
    let scene = load_scene(&args.scene, args.allow_external_files)?;
    let bvh = build_bvh(&scene)?;
    phases.lap("load_seconds");
    // Photons are traced in the scene as loaded; a refined copy only supplies the points
    // and the mesh the lit glTF carries.
    let refined = refine(
        &scene,
        &args.scene,
        args.refine,
        args.estimation.memory_limit,
    )?;
    let mesh = refined.as_ref().unwrap_or(&scene);
    let pts = args.points.load(mesh, args.estimation.seed)?;
    // A lit glTF shows both faces of double-sided surfaces, so their vertices are also
    // estimated on the back; the CSV keeps the points asked for.
    let mut all_points = std::borrow::Cow::Borrowed(&pts);
    let mut back_point = vec![u32::MAX; mesh.positions.len()];
    if args.outputs.iter().any(|o| matches!(o, Output::LitGltf(_))) {
        let double_sided = detp::output::lit::double_sided_vertices(mesh);
        for (v, _) in double_sided.iter().enumerate().filter(|(_, &d)| d) {
            let extended = all_points.to_mut();
            back_point[v] = extended.len() as u32;
            extended.positions.push(pts.positions[v]);
            extended.normals.push(-pts.normals[v]);
            extended.world.push(pts.world[v]);
        }
    }
    phases.lap("points_seconds");
    let estimate = estimate(
        &args.scene,
        &scene,
        &bvh,
        &all_points,
        &args.estimation,
        &mut phases,
    )?;
    let Estimate {
        mut irradiance,
        mut standard_error,
        method,
        radius,
        mut stats,
    } = estimate;
    let back: Vec<DVec3> = back_point
        .iter()
        .map(|&p| irradiance.get(p as usize).copied().unwrap_or(DVec3::ZERO))
        .collect();
    irradiance.truncate(pts.len());
    standard_error.truncate(pts.len());

    let mut written = Vec::new();
    for output in &args.outputs {
        let (path, result) = match output {
            Output::Csv(path) => (
                path,
                detp::atomic::write_bytes(
                    path,
                    points_csv(&pts, &irradiance, &standard_error).as_bytes(),
                ),
            ),
            Output::LitGltf(path) => (
                path,
                detp::output::lit::lit_document(
                    mesh,
                    &detp::output::lit::VertexIrradiance {
                        front: &irradiance,
                        back: &back,
                    },
                    format!(
                        "{} lit by detp irradiance --method {} --photons {} --radius {} --seed {}",
                        args.scene.display(),
                        method,
                        args.estimation.photons,
                        args.estimation.radius,
                        args.estimation.seed
                    ),
                )
                .write(path),
            ),
        };
        result.map_err(|e| Failure::Input(format!("{}: cannot write ({e})", path.display())))?;
        written.push(path.display().to_string());
    }
    phases.lap("write_seconds");

    let mean = irradiance.iter().copied().sum::<DVec3>() / irradiance.len().max(1) as f64;
    println!(
        "{}: {} points, d = {radius:.5} m ({}), mean E = ({:.5}, {:.5}, {:.5}) W/m²; wrote {}",
        method,
        pts.len(),
        args.estimation.radius,
        mean.x,
        mean.y,
        mean.z,
        written.join(", ")
    );
    if let Some(path) = &args.stats {
        stats.insert("scene".into(), json!(args.scene.display().to_string()));
        stats.insert("points".into(), json!(pts.len()));
        stats.insert("phases".into(), serde_json::Value::Object(phases.seconds));
        stats.insert("peak_memory_bytes".into(), json!(peak_memory_bytes()));
        write_stats(path, &stats)?;
    }
    Ok(())
}

/// Irradiance at `pts` by the chosen method, with the memory checks, progress bars and
/// statistics every command that estimates shares.
pub fn estimate(
    scene_path: &Path,
    scene: &detp::scene::Scene,
    bvh: &detp::embree::TriangleScene,
    pts: &Points,
    args: &Estimation,
    phases: &mut PhaseClock,
) -> Result<Estimate, Failure> {
    let radius = args.radius.resolve(scene, pts);
    if !(radius.is_finite() && radius > 0.0) {
        return Err(Failure::Input(format!(
            "{}: --radius {} gives {radius} m for this scene; give an absolute radius",
            scene_path.display(),
            args.radius
        )));
    }
    let discs = pts.discs(radius);
    // Segments the run will see: the ray file's, or the tracer's expectation.
    let segments_estimate =
        detp::detp::memory::segments_per_photon(scene, args.max_bounces) * args.photons as f64;
    let segments = match &args.rays {
        Some(path) => std::fs::metadata(path)
            .map(|m| m.len() as f64 / 45.0)
            .unwrap_or(segments_estimate),
        None => segments_estimate,
    };
    let method = match args.method {
        MethodArg::Fixed(m) => m,
        MethodArg::Auto => {
            let choice = detp::detp::select::choose(
                pts.mean_spacing(),
                radius,
                segments,
                scene.bounding_radius(),
                args.q,
            );
            println!("method auto: {} ({})", choice.method, choice.reason);
            choice.method
        }
    };
    let tracer = Tracer::new(scene, bvh);
    let settings = TraceSettings {
        photons: args.photons,
        seed: args.seed,
        max_bounces: args.max_bounces,
    };
    let device = bvh.device().clone();
    let stream = method == Method::DiscEmbree && args.rays.is_none();
    if args.rays.is_none() && tracer.emitters().is_empty() && args.photons > 0 {
        return Err(Failure::Input(format!(
            "{}: the scene has no lights and no emissive surfaces",
            scene_path.display()
        )));
    }

    let threads = rayon::current_num_threads();
    if !stream && args.rays.is_none() {
        check_memory(
            &format!("storing the rays of {} photons", args.photons),
            detp::detp::memory::ray_store_bytes(scene, args.photons, args.max_bounces),
            args.memory_limit,
            "lower --photons, or use --method disc-embree, which streams rays instead of storing them",
        )?;
    }
    let index_advice = match method {
        Method::DiscOctree => "lower --depth or --radius, or use --method disc-embree",
        Method::SphereCache | Method::PhotonMap => "lower --photons",
        _ => "use fewer points (--samples, --points)",
    };
    check_memory(
        &format!("the {} index over {} points", method, discs.len()),
        detp::detp::memory::index_bytes(
            &detp::detp::memory::IndexPlan {
                method,
                points: discs.len(),
                segments,
                radius,
                octree_depth: args.depth,
                q: args.q,
                threads,
            },
            scene,
        ),
        args.memory_limit,
        index_advice,
    )?;

    let mut stats = serde_json::Map::new();
    // Photons are dealt into interleaved batches: the irradiance is the mean of the batch
    // estimates and its standard error their spread; --target-error stops early.
    let mut sums = BatchSums::default();
    let mut tests = 0u64;
    let mut crossing_count = 0u64;
    let enough = |sums: &BatchSums| {
        args.target_error
            .is_some_and(|t| sums.done() >= 4 && sums.p95_relative_error(radius) <= t)
    };
    let irradiance_and_error: (Vec<DVec3>, Vec<DVec3>) = if stream {
        let disc_scene =
            DiscScene::new(&device, discs).map_err(|e| Failure::Internal(e.to_string()))?;
        phases.lap("index_build_seconds");
        let bar = progress::bar(args.photons, "photons");
        bar.set_prefix("tracing into discs");
        let mut traced = TraceStats::default();
        for b in 0..BATCHES as u64 {
            let subset = PhotonSubset {
                first: b,
                step: BATCHES as u64,
            };
            let (c, trace) =
                disc_index::estimate_streaming(&tracer, &settings, &disc_scene, subset, &|n| {
                    bar.inc(n)
                });
            traced.add(&trace);
            tests += c.tests;
            crossing_count += c.crossings;
            sums.push(c.power);
            if enough(&sums) {
                break;
            }
        }
        bar.finish_and_clear();
        phases.lap("trace_and_query_seconds");
        stats.insert("streamed".into(), json!(true));
        stats.insert("segments".into(), json!(traced.segments));
        stats.insert("photons".into(), json!(traced.photons));
        stats.insert("ray_memory_bytes".into(), json!(0));
        sums.irradiance(radius)
    } else {
        let rays: RaySet = match &args.rays {
            Some(path) => {
                let (header, rays) = read_ray_file(path).map_err(input)?;
                if header.scene_hash != scene.content_hash() {
                    return Err(Failure::Input(format!(
                        "{}: these rays were traced in another scene (or another version of {})",
                        path.display(),
                        scene_path.display()
                    )));
                }
                stats.insert("photons".into(), json!(header.photons));
                rays
            }
            None => {
                let bar = progress::bar(args.photons, "photons");
                bar.set_prefix("tracing");
                let (rays, trace) = trace_photons(&tracer, &settings, &|n| bar.inc(n));
                bar.finish_and_clear();
                stats.insert("photons".into(), json!(trace.photons));
                rays
            }
        };
        phases.lap("trace_seconds");
        stats.insert("segments".into(), json!(rays.len()));
        stats.insert("ray_memory_bytes".into(), json!(rays.memory_bytes()));
        if method == Method::PhotonMap {
            let map = PhotonMap::build(&rays);
            phases.lap("index_build_seconds");
            let e = map.irradiance(&rays, &pts.positions, &pts.normals, args.k);
            phases.lap("query_seconds");
            stats.insert("landings".into(), json!(map.landings()));
            stats.insert("k".into(), json!(args.k));
            // k nearest neighbours do not add up over batches: no standard error.
            let zero = vec![DVec3::ZERO; e.len()];
            (e, zero)
        } else {
            let method_settings = MethodSettings {
                q: args.q,
                octree_depth: args.depth,
                scene_radius: scene.bounding_radius(),
            };
            let built = BuiltMethod::build(method, &discs, &method_settings, &device)
                .map_err(|e| Failure::Internal(e.to_string()))?;
            phases.lap("index_build_seconds");
            let batches = detp::detp::batches::split(&rays);
            drop(rays);
            let mut report = None;
            for batch in &batches {
                let (c, r) = built.query(batch, false);
                tests += c.tests;
                crossing_count += c.crossings;
                sums.push(c.power);
                report = Some(r);
                if enough(&sums) {
                    break;
                }
            }
            phases.lap("query_seconds");
            let index = match report {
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
            };
            stats.insert("index".into(), index);
            sums.irradiance(radius)
        }
    };
    let (irradiance, standard_error) = irradiance_and_error;
    if method.is_detp() {
        stats.insert("ray_disc_tests".into(), json!(tests));
        stats.insert("crossings".into(), json!(crossing_count));
        stats.insert("batches".into(), json!(sums.done()));
        stats.insert(
            "photons_used".into(),
            json!(args.photons as f64 * sums.done() as f64 / BATCHES as f64),
        );
        stats.insert(
            "p95_relative_standard_error".into(),
            json!(sums.p95_relative_error(radius)),
        );
    }

    stats.insert("method".into(), json!(method.name()));
    stats.insert("radius_m".into(), json!(radius));
    stats.insert("seed".into(), json!(args.seed));
    stats.insert("q".into(), json!(args.q));
    stats.insert("threads".into(), json!(rayon::current_num_threads()));
    Ok(Estimate {
        irradiance,
        standard_error,
        method,
        radius,
        stats,
    })
}

/// Writes run statistics as pretty JSON.
pub fn write_stats(
    path: &Path,
    stats: &serde_json::Map<String, serde_json::Value>,
) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(stats).expect("JSON of plain values");
    detp::atomic::write_bytes(path, text.as_bytes())
        .map_err(|e| Failure::Input(format!("{}: cannot write ({e})", path.display())))
}
