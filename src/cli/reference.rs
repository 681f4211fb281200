//! `detp reference`: path-traced irradiance with a standard error and a tail diagnostic
//! per point, the independent truth DETP is compared against; and its CSV, written here
//! and read back by `detp compare`.

use super::commands::{build_bvh, load_scene};
use super::irradiance::{coordinate, PointSource};
use super::{progress, Failure};
use detp::detp::points::Points;
use detp::reference::{irradiance, ReferenceResult, ReferenceSettings, Tail};
use glam::DVec3;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

/// The columns every reference file starts with (what `detp irradiance` also writes).
const COLUMNS: &str = "x,y,z,nx,ny,nz,E_r,E_g,E_b,se_r,se_g,se_b";
/// The tail diagnostic after them.
const TAIL_COLUMNS: &str = "spp,max_share,max_shift";

/// The reference as CSV: `COLUMNS` then `TAIL_COLUMNS` (world coordinates; W/m²).
pub fn reference_csv(pts: &Points, result: &ReferenceResult) -> String {
    let mut csv = format!("{COLUMNS},{TAIL_COLUMNS}\n");
    for ((((w, n), e), se), t) in pts
        .world
        .iter()
        .zip(&pts.normals)
        .zip(&result.irradiance)
        .zip(&result.standard_error)
        .zip(&result.tails)
    {
        let (x, y, z) = (coordinate(w.x), coordinate(w.y), coordinate(w.z));
        let _ = writeln!(
            csv,
            "{x},{y},{z},{},{},{},{},{},{},{},{},{},{},{},{}",
            n.x, n.y, n.z, e.x, e.y, e.z, se.x, se.y, se.z, t.paths, t.max_share, t.max_shift
        );
    }
    csv
}

/// Reads a reference CSV: its points, and its irradiance with standard errors and (when
/// the file has the columns: files of earlier versions do not) tail diagnostics.
pub fn read_reference(
    path: &Path,
    scene: &detp::scene::Scene,
) -> Result<(Points, ReferenceResult), Failure> {
    let err = |m: String| Failure::Input(format!("{}: {m}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| err(format!("cannot read ({e})")))?;
    let mut lines = text.lines();
    let header = lines.next().map(str::trim);
    let with_tails = format!("{COLUMNS},{TAIL_COLUMNS}");
    let columns = match header {
        Some(h) if h == COLUMNS => 12,
        Some(h) if h == with_tails => 15,
        _ => {
            return Err(err(format!(
                "not a detp reference file (expected the header {COLUMNS}, optionally followed by ,{TAIL_COLUMNS})"
            )))
        }
    };
    let mut pts = Points::default();
    let mut result = ReferenceResult::default();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| err(format!("line {}: not numbers", i + 2)))?;
        if v.len() != columns || v.iter().any(|x| !x.is_finite()) {
            return Err(err(format!(
                "line {}: expected {columns} finite values",
                i + 2
            )));
        }
        let world = DVec3::new(v[0], v[1], v[2]);
        pts.positions.push((world - scene.origin).as_vec3());
        pts.normals.push(
            glam::Vec3::new(v[3] as f32, v[4] as f32, v[5] as f32).normalize_or(glam::Vec3::Y),
        );
        pts.world.push(world);
        result.irradiance.push(DVec3::new(v[6], v[7], v[8]));
        result.standard_error.push(DVec3::new(v[9], v[10], v[11]));
        if columns == 15 {
            if v[12] < 0.0 || v[12].fract() != 0.0 || v[12] > f64::from(u32::MAX) {
                return Err(err(format!("line {}: spp is not a path count", i + 2)));
            }
            result.tails.push(Tail {
                paths: v[12] as u32,
                max_share: v[13],
                max_shift: v[14],
            });
        }
    }
    Ok((pts, result))
}

pub fn run(
    scene_path: &Path,
    points: &PointSource,
    settings: &ReferenceSettings,
    out: &Path,
    load: &super::LoadFlags,
) -> Result<(), Failure> {
    let scene = load_scene(scene_path, load)?;
    if !scene.has_light() {
        return Err(Failure::Input(format!(
            "{}: the scene has no lights and no emissive surfaces: {}",
            scene_path.display(),
            detp::scene::NO_LIGHT_ADVICE
        )));
    }
    // Path tracing casts far more rays than the scene has triangles.
    let bvh = build_bvh(&scene, f64::INFINITY)?.bvh;
    let pts = points.load(&scene, settings.seed)?;
    let bar = progress::bar(pts.len() as u64, "points");
    bar.set_prefix("path tracing");
    let start = Instant::now();
    let result = irradiance(&scene, &bvh, &pts.positions, &pts.normals, settings, &|n| {
        bar.inc(n)
    });
    bar.finish_and_clear();
    detp::atomic::write_bytes(out, reference_csv(&pts, &result).as_bytes())
        .map_err(|e| Failure::Input(format!("{}: cannot write ({e})", out.display())))?;
    let relative: Vec<f64> = result
        .irradiance
        .iter()
        .zip(&result.standard_error)
        .filter(|(e, _)| e.x > 0.0)
        .map(|(e, se)| se.x / e.x)
        .collect();
    let median = {
        let mut r = relative.clone();
        r.sort_by(f64::total_cmp);
        r.get(r.len() / 2).copied().unwrap_or(0.0)
    };
    let pilot = if settings.adaptive() {
        format!(" (+ {}-path pilots)", settings.pilot_paths())
    } else {
        String::new()
    };
    println!(
        "reference: {} points × {} paths{pilot} in {:.2} s, median relative standard error {:.2} %; wrote {}",
        pts.len(),
        settings.spp,
        start.elapsed().as_secs_f64(),
        100.0 * median,
        out.display()
    );
    let extended = if settings.adaptive() {
        format!(
            "{} points heavy-tailed in their pilots took {} paths; ",
            result.extended(settings.spp),
            settings.max_spp
        )
    } else {
        String::new()
    };
    println!(
        "reference: {extended}{} points heavy-tailed (max_shift > {}: their standard errors rest on a few paths)",
        result.heavy_tailed(settings.tail_limit),
        settings.tail_limit
    );
    Ok(())
}
