//! `detp irradiance`: irradiance at points by a DETP method or the photon map, written as
//! CSV, with optional run statistics as JSON. Also the estimate step `render` shares: the
//! whole run, one shard of it (writing its partial file), or the merge of all shards.

use super::commands::{build_bvh, load_scene};
use super::{check_memory, progress, Failure};
use detp::detp::points::{self, Points, Radius};
use detp::estimate::clip_file;
use detp::estimate::partial::{job_digest, write_partial_file, OpenPartialFile};
use detp::estimate::{Estimate, EstimateError, Options, PhaseClock, Shard};
use glam::DVec3;
use serde_json::json;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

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

/// The header of `detp irradiance`'s CSV: the point (world coordinates, m; unit normal),
/// the irradiance E (W/m², linear RGB), its statistical standard error `se`, the estimated
/// bias that remains `bias` (NaN where the estimator gives none), the error bar `err` =
/// √(se² + bias²) (W/m²) and the disc radius `d_m` the point was estimated at (m).
pub const CSV_COLUMNS: &str =
    "x,y,z,nx,ny,nz,E_r,E_g,E_b,se_r,se_g,se_b,bias_r,bias_g,bias_b,err_r,err_g,err_b,d_m";

/// Points with their estimates as CSV ([`CSV_COLUMNS`]).
pub fn points_csv(pts: &Points, estimate: &Estimate) -> String {
    let mut csv = format!("{CSV_COLUMNS}\n");
    let stated = estimate.stated_error();
    for (p, (w, n)) in pts.world.iter().zip(&pts.normals).enumerate() {
        let (x, y, z) = (coordinate(w.x), coordinate(w.y), coordinate(w.z));
        let (e, se, bias) = (
            estimate.irradiance[p],
            estimate.standard_error[p],
            estimate.bias[p],
        );
        let err = stated[p];
        let _ = writeln!(
            csv,
            "{x},{y},{z},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            n.x,
            n.y,
            n.z,
            e.x,
            e.y,
            e.z,
            se.x,
            se.y,
            se.z,
            bias.x,
            bias.y,
            bias.z,
            err.x,
            err.y,
            err.z,
            estimate.disc_radius[p]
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

/// How a run gets its estimate.
pub enum Sharding {
    /// Computed here, all of it.
    Whole,
    /// Shard `shard` of it, its part written to `partial`; `command` is the job's command
    /// line for the merge to rerun.
    Shard {
        shard: Shard,
        partial: PathBuf,
        /// A clip stage's files, one per shard of it; empty: clip here.
        clipped: Vec<PathBuf>,
        command: Vec<String>,
    },
    /// Shard `shard`'s share of the job's clipping, written to `file` (the first stage).
    ClipShare {
        shard: Shard,
        file: PathBuf,
        command: Vec<String>,
    },
    /// Combined from the parts of every shard.
    Merge(Merged),
}

/// The parts of a job, checked complete (one per shard, one job) by `detp merge`.
pub struct Merged {
    pub parts: Vec<(PathBuf, OpenPartialFile)>,
}

/// What the estimate step gave: the estimate, or (for a shard) its part's statistics.
pub enum Estimated {
    Whole(Box<Estimate>),
    Part(serde_json::Map<String, serde_json::Value>),
}

pub struct IrradianceArgs {
    pub sharding: Sharding,
    pub scene: PathBuf,
    pub points: PointSource,
    pub estimation: Options,
    pub outputs: Vec<Output>,
    /// Cut triangles to this edge length (m, or % of the diagonal) before taking vertices.
    pub refine: Option<Radius>,
    pub stats: Option<PathBuf>,
    /// Loading flags, and the light added to the scene (--sun, --sky).
    pub load: super::LoadFlags,
}

/// Bytes per vertex of a refined mesh while it is in use (position, normal, point, disc,
/// index entry, irradiance and error).
const BYTES_PER_REFINED_VERTEX: f64 = 160.0;

/// The mesh whose vertices carry values, when it is not the scene itself: the scene with
/// its instances copied into the world mesh (when `per_vertex` and it has instances: each
/// instance's vertices get their own light) and triangles cut to edges of at most `length`
/// (when asked), after memory checks; None when neither applies.
pub fn vertex_mesh(
    scene: &detp::scene::Scene,
    scene_path: &Path,
    length: Option<Radius>,
    memory_limit: u64,
    per_vertex: bool,
) -> Result<Option<detp::scene::Scene>, Failure> {
    let baked = if per_vertex && !scene.instanced.is_empty() {
        let vertices: usize = scene.positions.len()
            + scene
                .instanced
                .iter()
                .map(|m| m.positions.len() * m.transforms.len())
                .sum::<usize>();
        check_memory(
            &format!("values at the {vertices} vertices of every instance"),
            vertices as f64 * BYTES_PER_REFINED_VERTEX,
            memory_limit,
            "use --samples or --points (or render --at-pixels), which need no copy per instance",
        )?;
        Some(scene.baked())
    } else {
        None
    };
    let Some(length) = length else {
        return Ok(baked);
    };
    let scene = baked.as_ref().unwrap_or(scene);
    let metres = match length {
        Radius::Absolute(m) => m,
        Radius::Relative(f) => f * scene.bounds.diagonal(),
        Radius::Auto | Radius::Global => f32::NAN,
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

/// Most bytes a merge holds of the parts' batch sums at once; less under a smaller
/// `--max-memory`.
const MERGE_BLOCK_BYTES: u64 = 64 << 20;
/// What a merge holds per point besides the block, whatever the shard and batch counts:
/// the points, the shared areas and direct light, the estimate and its outputs (about
/// 830 B a point at 10⁵ Cornell points with 6 rings, measured, process included).
const MERGE_BYTES_PER_POINT: u64 = 1024;
/// A merge's memory with no points: the process, the scene, the parts' descriptions.
const MERGE_FIXED_BYTES: u64 = 32 << 20;

/// Points a merge reads of every part at a time: their sums as read, as numbers and as
/// the run's batches gathered (three copies) within the block's bytes, at least 1;
/// refused when even that would not fit in `memory_limit`.
fn merge_block_points(
    parts: &[(PathBuf, OpenPartialFile)],
    memory_limit: u64,
) -> Result<usize, Failure> {
    let budget = MERGE_BLOCK_BYTES.min(memory_limit / 8);
    let points = parts.first().map_or(0, |(_, f)| f.file.part.points) as u64;
    let need = MERGE_FIXED_BYTES + MERGE_BYTES_PER_POINT * points + budget;
    if need > memory_limit {
        return Err(Failure::Input(format!(
            "merging {points} points needs about {:.0} MB (32 MB, 1 KB a point and the block of sums read at a time), more than --max-memory {:.0} MB allows; nothing written",
            need as f64 / 1e6,
            memory_limit as f64 / 1e6
        )));
    }
    let per_point: u64 = parts
        .iter()
        .map(|(_, f)| 3 * 24 * f.file.part.levels as u64 * f.held.len() as u64)
        .sum();
    Ok((budget / per_point.max(1)).max(1) as usize)
}

/// Peak resident memory of this process so far (Linux `VmHWM`), in bytes.
fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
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
    let scene = load_scene(&args.scene, &args.load)?;
    phases.lap("load_seconds");
    let built = build_bvh(
        &scene,
        args.estimation.photons as f64 * detp::bvh::QUERIES_PER_PHOTON,
    )?;
    let bvh = &built.bvh;
    phases.lap("bvh_build_seconds");
    // Photons are traced in the scene as loaded; a refined copy only supplies the points
    // and the mesh the lit glTF carries.
    let refined = vertex_mesh(
        &scene,
        &args.scene,
        args.refine,
        args.estimation.memory_limit,
        matches!(args.points, PointSource::Vertices),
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
    let estimate = match estimate(
        &scene,
        bvh,
        &all_points,
        &args.estimation,
        &mut phases,
        &args.sharding,
        "irradiance",
    )? {
        Estimated::Whole(e) => *e,
        Estimated::Part(mut stats) => {
            built.record(&mut stats);
            return write_part_stats(args.stats.as_deref(), stats, phases);
        }
    };
    let back: Vec<DVec3> = back_point
        .iter()
        .map(|&p| {
            estimate
                .irradiance
                .get(p as usize)
                .copied()
                .unwrap_or(DVec3::ZERO)
        })
        .collect();
    let (method, radius) = (estimate.method, estimate.radius);
    let mut estimate = estimate;
    estimate.truncate(pts.len());
    let mut stats = std::mem::take(&mut estimate.stats);
    let irradiance = &estimate.irradiance;

    let mut written = Vec::new();
    for output in &args.outputs {
        let (path, result) = match output {
            Output::Csv(path) => (
                path,
                detp::atomic::write_bytes(path, points_csv(&pts, &estimate).as_bytes()),
            ),
            Output::LitGltf(path) => (
                path,
                detp::output::lit::lit_document(
                    mesh,
                    &detp::output::lit::VertexIrradiance {
                        front: irradiance,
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
    let kernel = match stats.get("k") {
        Some(k) if method == detp::detp::Method::PhotonMap => {
            format!("k = {k} ({})", args.estimation.k)
        }
        _ => {
            let smallest = estimate.disc_radius.iter().copied().fold(radius, f32::min);
            if smallest < radius {
                format!(
                    "d = {smallest:.5}–{radius:.5} m per point ({})",
                    args.estimation.radius
                )
            } else {
                format!("d = {radius:.5} m ({})", args.estimation.radius)
            }
        }
    };
    println!(
        "{}: {} points, {kernel}, mean E = ({:.5}, {:.5}, {:.5}) W/m²; wrote {}",
        method,
        pts.len(),
        mean.x,
        mean.y,
        mean.z,
        written.join(", ")
    );
    if let Some(path) = &args.stats {
        stats.insert("scene".into(), json!(args.scene.display().to_string()));
        stats.insert("points".into(), json!(pts.len()));
        built.record(&mut stats);
        stats.insert("phases".into(), serde_json::Value::Object(phases.seconds));
        stats.insert("peak_memory_bytes".into(), json!(peak_memory_bytes()));
        write_stats(path, &stats)?;
    }
    Ok(())
}

/// A shard's statistics (its part's counts and phase times), when asked for.
pub fn write_part_stats(
    path: Option<&Path>,
    mut stats: serde_json::Map<String, serde_json::Value>,
    phases: PhaseClock,
) -> Result<(), Failure> {
    if let Some(path) = path {
        stats.insert("phases".into(), serde_json::Value::Object(phases.seconds));
        stats.insert("peak_memory_bytes".into(), json!(peak_memory_bytes()));
        write_stats(path, &stats)?;
    }
    Ok(())
}

/// The library pipeline with progress bars, its notes printed and its errors mapped to
/// exit statuses; the pipeline's phase times join `phases`. By `sharding`: the whole
/// run; one shard, whose part is written (the job identified by the scene, the points,
/// the options and `command`, the subcommand's name); or the merge of the parts, which
/// must belong to this same job.
pub fn estimate(
    scene: &detp::scene::Scene,
    bvh: &detp::embree::TriangleScene,
    pts: &Points,
    options: &Options,
    phases: &mut PhaseClock,
    sharding: &Sharding,
    command: &str,
) -> Result<Estimated, Failure> {
    let bars = progress::PhaseBars::default();
    let report = |p: detp::estimate::Progress| bars.report(p);
    let result = match sharding {
        Sharding::Whole => detp::estimate::estimate(scene, bvh, pts, options, &report),
        Sharding::Shard {
            shard,
            partial,
            clipped,
            command: line,
        } => {
            let digest = job_digest(scene, pts, options, command);
            let shares = read_clip_shares(clipped, digest)?;
            let part = detp::estimate::estimate_shard(
                scene,
                bvh,
                pts,
                options,
                *shard,
                shares.as_deref(),
                &report,
            );
            bars.report(detp::estimate::Progress::End);
            let part = part?;
            write_partial_file(partial, digest, line, &part).map_err(|e| {
                Failure::Input(format!("{}: cannot write ({e})", partial.display()))
            })?;
            let held: Vec<String> = part.sums.iter().map(|(b, _)| b.to_string()).collect();
            if let Some(shares) = &shares {
                println!(
                    "shard {shard}: the discs' supports from {} clip shares",
                    shares.len()
                );
            }
            println!(
                "shard {shard}: batches {} of {}, {} points; wrote {}",
                held.join(","),
                part.batches,
                part.points,
                partial.display()
            );
            phases.absorb(part.phases.clone());
            let mut stats = part.setup_stats.clone();
            stats.insert("shard".into(), json!(shard.to_string()));
            stats.insert("batches_held".into(), json!(held));
            stats.insert("photons_traced".into(), json!(part.counts.photons_traced));
            stats.insert("segments_traced".into(), json!(part.counts.segments_traced));
            stats.insert("ray_disc_tests".into(), json!(part.counts.tests));
            stats.insert("crossings".into(), json!(part.counts.crossings));
            return Ok(Estimated::Part(stats));
        }
        Sharding::ClipShare {
            shard,
            file,
            command: line,
        } => {
            let stage = detp::estimate::clip_shard(scene, bvh, pts, options, *shard, &report);
            bars.report(detp::estimate::Progress::End);
            let stage = stage?;
            let digest = job_digest(scene, pts, options, command);
            let description = clip_file::description(line, &stage.stats, &stage.phases);
            let share = stage.share.as_ref();
            clip_file::write_clip_file(
                file,
                digest,
                (shard.index, shard.count),
                share,
                &description,
            )
            .map_err(|e| Failure::Input(format!("{}: cannot write ({e})", file.display())))?;
            match share {
                Some(s) => println!(
                    "clip shard {shard}: {} of {} discs clipped; wrote {}",
                    s.free_squared.len() / s.sectors as usize,
                    s.discs,
                    file.display()
                ),
                None => println!(
                    "clip shard {shard}: this run clips no discs (no sectors, or no discs); wrote {}",
                    file.display()
                ),
            }
            phases.absorb(stage.phases.clone());
            let mut stats = stage.stats;
            stats.insert("clip_shard".into(), json!(shard.to_string()));
            return Ok(Estimated::Part(stats));
        }
        Sharding::Merge(merged) => {
            let digest = job_digest(scene, pts, options, command);
            if let Some((path, _)) = merged.parts.iter().find(|(_, f)| f.file.digest != digest) {
                return Err(Failure::Input(format!(
                    "{}: the job it records no longer gives these points and options (was the scene or a points file changed, or a different --out kind asked for?); nothing written",
                    path.display()
                )));
            }
            let parts: Vec<detp::estimate::Partial> = merged
                .parts
                .iter()
                .map(|(_, f)| f.file.part.clone())
                .collect();
            let block = merge_block_points(&merged.parts, options.memory_limit)?;
            detp::estimate::finish_in_blocks(&parts, block, &mut |i, points| {
                merged.parts[i]
                    .1
                    .read_sums(points)
                    .map_err(|e| EstimateError::Input(e.to_string()))
            })
        }
    };
    bars.report(detp::estimate::Progress::End);
    let mut estimate = result?;
    for note in &estimate.notes {
        // A warning says the results may not be what the user meant: on stderr, where it
        // is seen when stdout is redirected.
        match note.strip_prefix("warning: ") {
            Some(warning) => eprintln!("detp: warning: {warning}"),
            None => println!("{note}"),
        }
    }
    if let Some(serde_json::Value::Object(inner)) = estimate.stats.remove("phases") {
        phases.absorb(inner);
    }
    Ok(Estimated::Whole(Box::new(estimate)))
}

/// The clip stage's shares from `paths` (None when none are given), each checked to be
/// of the job `digest`; the estimate checks that they are its discs' every share once.
fn read_clip_shares(
    paths: &[PathBuf],
    digest: u64,
) -> Result<Option<Vec<detp::detp::clip::ClipShare>>, Failure> {
    if paths.is_empty() {
        return Ok(None);
    }
    let mut shares = Vec::with_capacity(paths.len());
    for path in paths {
        let file = clip_file::read_clip_file(path).map_err(|e| Failure::Input(e.to_string()))?;
        if file.digest != digest {
            return Err(Failure::Input(format!(
                "{}: --clipped: this clip share is of another job (another scene, points or options); nothing written",
                path.display()
            )));
        }
        match file.share {
            Some(share) => shares.push(share),
            // The run clips nothing: the stage's files only say so.
            None => return Ok(None),
        }
    }
    Ok(Some(shares))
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
