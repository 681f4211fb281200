//! `detp compare`: the speed-against-error sweep against a path-traced reference, written
//! as CSV, Markdown (with the headline) and plots.

use super::commands::{build_bvh, load_scene};
use super::irradiance::PointSource;
use super::{progress, Failure};
use detp::detp::points::Points;
use detp::reference::{irradiance, ReferenceResult, ReferenceSettings};
use detp::report::compare::{self, CompareSettings};
use glam::DVec3;
use std::path::{Path, PathBuf};

pub struct CompareArgs {
    pub scene: PathBuf,
    pub points: Option<PointSource>,
    pub reference: Option<PathBuf>,
    pub reference_spp: u32,
    pub settings: CompareSettings,
    pub out_dir: PathBuf,
    pub allow_external_files: bool,
}

/// Reads a `detp reference` CSV: its points and its irradiance with standard errors.
fn read_reference(
    path: &Path,
    scene: &detp::scene::Scene,
) -> Result<(Points, ReferenceResult), Failure> {
    let err = |m: String| Failure::Input(format!("{}: {m}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| err(format!("cannot read ({e})")))?;
    let mut lines = text.lines();
    if lines.next().map(str::trim) != Some("x,y,z,nx,ny,nz,E_r,E_g,E_b,se_r,se_g,se_b") {
        return Err(err("not a detp reference file (expected the header x,y,z,nx,ny,nz,E_r,E_g,E_b,se_r,se_g,se_b)".into()));
    }
    let mut pts = Points::default();
    let mut result = ReferenceResult::default();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| err(format!("line {}: not numbers", i + 2)))?;
        if v.len() != 12 || v.iter().any(|x| !x.is_finite()) {
            return Err(err(format!("line {}: expected 12 finite values", i + 2)));
        }
        let world = DVec3::new(v[0], v[1], v[2]);
        pts.positions.push((world - scene.origin).as_vec3());
        pts.normals.push(
            glam::Vec3::new(v[3] as f32, v[4] as f32, v[5] as f32).normalize_or(glam::Vec3::Y),
        );
        pts.world.push(world);
        result.irradiance.push(DVec3::new(v[6], v[7], v[8]));
        result.standard_error.push(DVec3::new(v[9], v[10], v[11]));
    }
    Ok((pts, result))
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
                spp: args.reference_spp,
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
            let text = super::irradiance::points_csv(
                &pts,
                &reference.irradiance,
                &reference.standard_error,
            );
            write(&path, &text)?;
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
