//! `detp compare`: the speed-against-error sweep, written as CSV, Markdown and plots.

use super::commands::{build_bvh, load_scene};
use super::irradiance::PointSource;
use super::reference::{read_reference, reference_csv};
use super::{progress, Failure};
use detp::detp::Method;
use detp::reference::{irradiance, ReferenceSettings};
use detp::report::compare::{self, CompareSettings};
use std::path::{Path, PathBuf};

pub struct CompareArgs {
    pub scene: PathBuf,
    pub points: Option<PointSource>,
    pub reference: Option<PathBuf>,
    pub spp: u32,
    pub settings: CompareSettings,
    pub out_dir: PathBuf,
    pub allow_external_files: bool,
}

fn write(path: &Path, text: &str) -> Result<(), Failure> {
    detp::atomic::write_bytes(path, text.as_bytes())
        .map_err(|e| Failure::Input(format!("{}: cannot write ({e})", path.display())))
}

pub fn run(args: &CompareArgs) -> Result<(), Failure> {
    let scene = load_scene(&args.scene, args.allow_external_files)?;
    let bvh = build_bvh(&scene)?;
    std::fs::create_dir_all(&args.out_dir)
        .map_err(|e| Failure::Input(format!("{}: cannot create ({e})", args.out_dir.display())))?;
    let (pts, reference) = match (&args.reference, &args.points) {
        (Some(path), _) => read_reference(path, &scene)?,
        (None, Some(source)) => {
            let pts = source.load(&scene, args.settings.seed)?;
            let bar = progress::bar(pts.len() as u64, "points");
            bar.set_prefix("reference");
            let settings = ReferenceSettings {
                spp: args.spp,
                max_spp: args.spp.saturating_mul(16),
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
    let per_radius = s.methods.len()
        + if s.methods.contains(&Method::SphereCache) {
            s.q_values.len() - 1
        } else {
            0
        };
    let bar = progress::bar(
        (s.photons.len() * s.radii.len() * per_radius) as u64,
        "runs",
    );
    bar.set_prefix("compare");
    let rows = compare::run(&scene, &bvh, &pts, &reference, s, &|| bar.inc(1))
        .map_err(|e| Failure::Internal(e.to_string()))?;
    bar.finish_and_clear();
    write(&args.out_dir.join("compare.csv"), &compare::csv(&rows))?;
    let table = compare::markdown(&rows);
    write(&args.out_dir.join("compare.md"), &table)?;
    let name = args
        .scene
        .file_stem()
        .map_or("scene".into(), |n| n.to_string_lossy().into_owned());
    detp::output::plot::write_plots(&args.out_dir, &compare::plot_rows(&rows), &name)
        .map_err(Failure::Input)?;
    print!("{table}");
    println!(
        "wrote compare.csv, compare.md, error-vs-time.{{svg,png}}, time-vs-r.{{svg,png}} in {}",
        args.out_dir.display()
    );
    Ok(())
}
