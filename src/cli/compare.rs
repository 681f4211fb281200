//! `detp compare`: the speed-against-error sweep against a path-traced reference, written
//! as CSV, Markdown (with the headline) and plots.

use super::commands::{build_bvh, load_scene};
use super::irradiance::PointSource;
use super::reference::{read_reference, reference_csv};
use super::{progress, Failure};

use detp::reference::{irradiance, ReferenceSettings};
use detp::report::compare::{self, CompareSettings};
use std::path::{Path, PathBuf};

pub struct CompareArgs {
    pub scene: PathBuf,
    pub points: Option<PointSource>,
    pub reference: Option<PathBuf>,
    pub reference_spp: u32,
    pub settings: CompareSettings,
    pub out_dir: PathBuf,
    /// Loading flags, and the light added to the scene (--sun, --sky).
    pub load: super::LoadFlags,
}

fn write(path: &Path, text: &str) -> Result<(), Failure> {
    detp::atomic::write_bytes(path, text.as_bytes())
        .map_err(|e| Failure::Input(format!("{}: cannot write ({e})", path.display())))
}

pub fn run(args: &CompareArgs) -> Result<(), Failure> {
    let scene = load_scene(&args.scene, &args.load)?;
    // Path-traced references cast far more rays than the scene has triangles.
    let bvh = build_bvh(&scene, f64::INFINITY)?.bvh;
    std::fs::create_dir_all(&args.out_dir)
        .map_err(|e| Failure::Input(format!("{}: cannot create ({e})", args.out_dir.display())))?;
    let (pts, reference) = match (&args.reference, &args.points) {
        (Some(path), _) => read_reference(path, &scene)?,
        (None, Some(source)) => {
            let pts = source.load(&scene, args.settings.seed)?;
            let bar = progress::bar(pts.len() as u64, "points");
            bar.set_prefix("reference");
            let settings = ReferenceSettings {
                spp: args.reference_spp,
                max_spp: args.reference_spp.saturating_mul(16),
                tail_limit: detp::reference::DEFAULT_TAIL_LIMIT,
                seed: args.settings.seed ^ 0x5EED,
                max_depth: 100,
            };
            let reference = irradiance(
                &scene,
                &bvh,
                &pts.positions,
                &pts.normals,
                &settings,
                &|n| bar.inc(n),
            );
            bar.finish_and_clear();
            let path = args.out_dir.join("reference.csv");
            write(&path, &reference_csv(&pts, &reference))?;
            (pts, reference)
        }
        (None, None) => {
            return Err(Failure::Input(
                "give the points (--points, --vertices, --samples) or a --reference file".into(),
            ))
        }
    };
    if pts.is_empty() {
        return Err(Failure::Input(format!(
            "{}: no points to compare at",
            args.scene.display()
        )));
    }
    let s = &args.settings;
    let bar = progress::bar(compare::run_count(s) as u64, "runs");
    bar.set_prefix("compare");
    let result = compare::run(&scene, &bvh, &pts, &reference, s, &|| bar.inc(1))?;
    bar.finish_and_clear();
    write(
        &args.out_dir.join("compare.csv"),
        &compare::csv(&result.rows),
    )?;
    let table = compare::markdown(&result);
    write(&args.out_dir.join("compare.md"), &table)?;
    let name = format!(
        "{}, {} points",
        args.scene
            .file_stem()
            .map_or("scene".into(), |n| n.to_string_lossy().into_owned()),
        pts.len()
    );
    detp::output::plot::write_plots(&args.out_dir, &compare::plot_rows(&result.rows), &name)
        .map_err(Failure::Input)?;
    print!("{table}");
    println!(
        "wrote compare.csv, compare.md, error-vs-time.{{svg,png}}, time-vs-r.{{svg,png}} in {}",
        args.out_dir.display()
    );
    Ok(())
}
