//! `detp render`: a picture of the scene lit by DETP, as EXR (linear radiance) with an
//! optional PNG preview.

use super::commands::{build_bvh, load_scene};
use super::irradiance::{coordinate, estimate, write_part_stats, write_stats, Estimated, Sharding};
use super::{check_memory, Failure};
use detp::detp::points::Points;
use detp::estimate::direct::{direct_irradiance, DirectSamples};
use detp::estimate::{DirectMode, Estimate, Options, PhaseClock, Progress};
use detp::output::image::{self, Precision};
use detp::render::{self, stride, View, VisibleVertices};
use detp::scene::{Projection, Scene};
use glam::DVec3;
use serde_json::json;
use std::path::PathBuf;

pub struct RenderArgs {
    pub sharding: Sharding,
    pub scene: PathBuf,
    pub camera: Option<String>,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub at_pixels: bool,
    /// With `at_pixels`: discs at every this-many samples along each axis, the bounced
    /// light interpolated between (1: a disc every sample).
    pub pixel_stride: u32,
    /// Samples per pixel side: k × k stratified rays per pixel.
    pub samples_side: u32,
    /// Cut triangles to this edge length (m, or % of the diagonal) before taking vertices.
    pub refine: Option<detp::detp::points::Radius>,
    pub out: PathBuf,
    pub precision: Precision,
    pub preview: Option<PathBuf>,
    pub exposure: Option<f32>,
    /// Where to write the samples' visible points as a points CSV.
    pub hit_points: Option<PathBuf>,
    pub stats: Option<PathBuf>,
    pub estimation: Options,
    /// Loading flags, and the light added to the scene (--sun, --sky).
    pub load: super::LoadFlags,
}

/// Largest width or height accepted.
const MAX_SIDE: u32 = 16384;
/// Bytes per pixel sample while rendering: hit, point, disc, irradiance, radiance.
const BYTES_PER_SAMPLE: f64 = 160.0;

/// The view `--camera` names (index or name), else the scene's first camera, else one
/// framing the bounds; with the image size from the flags and the camera's aspect ratio.
fn choose_view(args: &RenderArgs, scene: &Scene) -> Result<View, Failure> {
    let camera = match &args.camera {
        None => scene.cameras.first(),
        Some(wanted) => {
            let found = match wanted.parse::<usize>() {
                Ok(i) => scene.cameras.iter().find(|c| c.index == i),
                Err(_) => scene.cameras.iter().find(|c| &c.name == wanted),
            };
            if found.is_none() {
                let names: Vec<String> = scene
                    .cameras
                    .iter()
                    .map(|c| format!("{} '{}'", c.index, c.name))
                    .collect();
                return Err(Failure::Input(format!(
                    "{}: no camera '{wanted}'; the scene has {}",
                    args.scene.display(),
                    if names.is_empty() {
                        "none (leave --camera out for an automatic one)".to_string()
                    } else {
                        names.join(", ")
                    }
                )));
            }
            found
        }
    };
    let aspect = match camera.map(|c| c.projection) {
        Some(Projection::Perspective {
            aspect: Some(a), ..
        }) if a > 0.0 => a,
        Some(Projection::Orthographic { xmag, ymag }) if xmag != 0.0 && ymag != 0.0 => {
            (xmag / ymag).abs()
        }
        _ => 1.0,
    };
    let (width, height) = match (args.width, args.height) {
        (Some(w), Some(h)) => (w, h),
        (Some(w), None) => (w, (w as f32 / aspect).round().max(1.0) as u32),
        (None, Some(h)) => ((h as f32 * aspect).round().max(1.0) as u32, h),
        (None, None) => (512, (512.0 / aspect).round().max(1.0) as u32),
    };
    if !(1..=MAX_SIDE).contains(&width) || !(1..=MAX_SIDE).contains(&height) {
        return Err(Failure::Input(format!(
            "the image would be {width} × {height} pixels; each side must be 1 to {MAX_SIDE}"
        )));
    }
    Ok(match camera {
        Some(c) => View::from_camera(c, width, height),
        None => View::framing(scene, width, height),
    })
}

/// The visible points as a points CSV (x,y,z,nx,ny,nz, world coordinates), written whole
/// or not at all.
fn write_hit_points(path: &std::path::Path, points: &Points) -> Result<(), Failure> {
    use std::fmt::Write;
    let mut csv = String::from("x,y,z,nx,ny,nz\n");
    for (w, n) in points.world.iter().zip(&points.normals) {
        let (x, y, z) = (coordinate(w.x), coordinate(w.y), coordinate(w.z));
        let _ = writeln!(csv, "{x},{y},{z},{},{},{}", n.x, n.y, n.z);
    }
    detp::atomic::write_bytes(path, csv.as_bytes())
        .map_err(|e| Failure::Input(format!("{}: cannot write ({e})", path.display())))
}

/// Irradiance at every hit point, with discs only where [`render::stride`] says and the
/// bounced light interpolated between them; the direct light at every point. Returns the
/// estimate of the first pass's discs (its statistics and choices are the run's) and the
/// irradiance per point.
fn strided(
    scene: &Scene,
    bvh: &detp::embree::TriangleScene,
    points: &Points,
    of_sample: &[u32],
    view: &View,
    args: &RenderArgs,
    phases: &mut PhaseClock,
) -> Result<(Estimate, Vec<DVec3>), Failure> {
    let k = args.samples_side;
    let plan = stride::plan(
        points,
        of_sample,
        (view.width * k) as usize,
        (view.height * k) as usize,
        args.pixel_stride as usize,
        |x, y| render::sample_at(view.width, k, x, y),
    );
    let options = &args.estimation;
    let whole = |pts: &Points, options: &Options, phases: &mut PhaseClock| match estimate(
        scene,
        bvh,
        pts,
        options,
        phases,
        &Sharding::Whole,
        "render --at-pixels",
    )? {
        Estimated::Whole(e) => Ok(*e),
        Estimated::Part(_) => Err(Failure::Internal("a whole run gave a part".into())),
    };
    // The first pass keeps its rays where they fit, so that the second counts them instead
    // of tracing the same photons again: the same bits either way.
    let keeping = Options {
        keep_rays: true,
        ..options.clone()
    };
    let mut first = whole(&points.subset(&plan.discs), &keeping, phases)?;
    let kept_rays = first.kept_rays.take();
    let mut values = PointValues::new(points.len());
    values.keep(&plan.discs, &first);
    let (between, own): (Vec<&stride::Between>, Vec<&stride::Between>) = plan
        .between
        .iter()
        .partition(|b| b.within_discs(points, &values.disc_radius));
    let own: Vec<u32> = own.iter().map(|b| b.point).collect();
    let second_from_kept = !own.is_empty() && kept_rays.is_some();
    if !own.is_empty() {
        // The same photons again, for the samples whose anchors' discs turned out too small.
        let again = Options {
            kept_rays,
            ..options.clone()
        };
        let mut second = PhaseClock::start();
        let e = whole(&points.subset(&own), &again, &mut second)?;
        values.keep(&own, &e);
    }
    phases.lap("second_pass_seconds");
    let between_points: Vec<u32> = between.iter().map(|b| b.point).collect();
    let direct = match (&first.direct, options.direct) {
        (Some(_), DirectMode::ShadowRays) => {
            let at = points.subset(&between_points);
            let bars = super::progress::PhaseBars::default();
            bars.report(Progress::Begin {
                phase: "direct light between discs",
                total: at.len() as u64,
                unit: "points",
            });
            let d = direct_irradiance(
                scene,
                bvh,
                &at.positions,
                &at.normals,
                between_direct_samples(options.direct_samples),
                options.seed ^ BETWEEN_SEED,
                &|n| bars.report(Progress::Advance(n)),
            );
            bars.report(Progress::End);
            Some(d)
        }
        _ => None,
    };
    for (i, b) in between.iter().enumerate() {
        let own_direct = direct.as_ref().map_or(DVec3::ZERO, |d| d.irradiance[i]);
        values.irradiance[b.point as usize] = own_direct + b.mix(&values.bounced);
    }
    phases.lap("between_seconds");
    println!(
        "pixel stride {}: discs at {} of {} points ({} in a second pass), the bounced light of the other {} interpolated",
        args.pixel_stride,
        plan.discs.len() + own.len(),
        points.len(),
        own.len(),
        between.len()
    );
    let stats = &mut first.stats;
    stats.insert("pixel_stride".into(), json!(args.pixel_stride));
    stats.insert("second_pass_from_kept_rays".into(), json!(second_from_kept));
    stats.insert("disc_points".into(), json!(plan.discs.len() + own.len()));
    stats.insert("second_pass_points".into(), json!(own.len()));
    stats.insert("interpolated_points".into(), json!(between.len()));
    if let Some(d) = &direct {
        stats.insert(
            "direct_between".into(),
            json!({"shadow_rays": d.shadow_rays, "area_samples": d.area_samples}),
        );
    }
    Ok((first, values.irradiance))
}

/// Per point of a strided picture: its irradiance, the part of it that has bounced, and
/// the radius its disc chose (0 before it has one).
struct PointValues {
    irradiance: Vec<DVec3>,
    bounced: Vec<DVec3>,
    disc_radius: Vec<f32>,
}

impl PointValues {
    fn new(points: usize) -> PointValues {
        PointValues {
            irradiance: vec![DVec3::ZERO; points],
            bounced: vec![DVec3::ZERO; points],
            disc_radius: vec![0.0; points],
        }
    }

    /// Takes the values of `e`, estimated at the points `indices`.
    fn keep(&mut self, indices: &[u32], e: &Estimate) {
        for (j, &p) in indices.iter().enumerate() {
            let p = p as usize;
            let direct = e.direct.as_ref().map_or(DVec3::ZERO, |d| d.irradiance[j]);
            self.irradiance[p] = e.irradiance[j];
            self.bounced[p] = e.irradiance[j] - direct;
            self.disc_radius[p] = e.disc_radius[j];
        }
    }
}

/// Relative standard error the direct light of the interpolated samples is taken to, with
/// `--direct-samples auto`: their bounced light is interpolated, a few per cent from the
/// truth, so the discs' 0.5 % would spend most of a strided picture's shadow rays on
/// digits the picture does not have. Measured on the main job's picture (4·10⁶ photons,
/// stride 3): the direct light between discs 3.3–4.0 → 1.8–2.1 s, its error against a
/// 1.6·10⁷-photon picture 2.960 → 2.964 % RMS (docs/rendering.md).
const BETWEEN_RELATIVE_ERROR: f64 = 0.02;

/// The direct-light samples of the interpolated samples: `auto` to
/// [`BETWEEN_RELATIVE_ERROR`], a fixed count as given.
fn between_direct_samples(samples: DirectSamples) -> DirectSamples {
    match samples {
        DirectSamples::Auto => DirectSamples::Within(BETWEEN_RELATIVE_ERROR),
        other => other,
    }
}

/// Seeds the direct light between discs apart from the discs' own (which is keyed by the
/// same point indices, counted in another list).
const BETWEEN_SEED: u64 = 0x9e37_79b9_7f4a_7c15;

pub fn run(args: &RenderArgs) -> Result<(), Failure> {
    if args.pixel_stride > 1 && !args.at_pixels {
        return Err(Failure::Input(
            "--pixel-stride spaces the discs of --at-pixels; without it irradiance is taken at vertices".into(),
        ));
    }
    if args.pixel_stride > 1 && !matches!(args.sharding, Sharding::Whole) {
        return Err(Failure::Input(
            "--pixel-stride decides after the first pass which samples need their own disc, which a shard cannot: shard with --pixel-stride 1".into(),
        ));
    }
    if args.pixel_stride > 1 && args.estimation.target_error.is_some() {
        return Err(Failure::Input(
            "--pixel-stride may need a second pass on the photons the first one used, which --target-error leaves open: give --photons, or --pixel-stride 1".into(),
        ));
    }
    if args.at_pixels && args.refine.is_some() {
        return Err(Failure::Input(
            "--refine cuts the mesh for vertex values; --at-pixels estimates at the hit points and needs none"
                .into(),
        ));
    }
    let mut phases = PhaseClock::start();
    let scene = load_scene(&args.scene, &args.load)?;
    let view = choose_view(args, &scene)?;
    let samples_per_pixel = (args.samples_side * args.samples_side) as usize;
    let samples = u64::from(view.width) * u64::from(view.height) * samples_per_pixel as u64;
    check_memory(
        &format!(
            "a {} × {} picture with {samples_per_pixel} samples per pixel",
            view.width, view.height
        ),
        samples as f64 * BYTES_PER_SAMPLE,
        args.estimation.memory_limit,
        "lower --width, --height or --spp",
    )?;
    phases.lap("load_seconds");
    let photon_rays = args.estimation.photons as f64 * detp::bvh::QUERIES_PER_PHOTON;
    let built = build_bvh(&scene, photon_rays + samples as f64)?;
    let bvh = &built.bvh;
    // Vertex values come from the refined mesh when asked, so primary rays must find its
    // triangles; photons are traced in the scene itself either way.
    let refined = super::irradiance::vertex_mesh(
        &scene,
        &args.scene,
        args.refine,
        args.estimation.memory_limit,
        !args.at_pixels,
    )?;
    let mesh = refined.as_ref().unwrap_or(&scene);
    let mesh_bvh = match &refined {
        Some(r) => Some(build_bvh(r, samples as f64)?.bvh),
        None => None,
    };
    phases.lap("bvh_build_seconds");

    let hits = render::primary_hits(
        mesh,
        mesh_bvh.as_ref().unwrap_or(bvh),
        &view,
        args.samples_side,
    );
    let covered = hits
        .chunks(samples_per_pixel)
        .filter(|pixel| pixel.iter().any(Option::is_some))
        .count();
    if covered == 0 {
        eprintln!(
            "detp: warning: camera '{}' sees none of {}",
            view.name,
            args.scene.display()
        );
    }
    phases.lap("primary_rays_seconds");
    // The visible points, once: the discs at pixels and the --hit-points file share them.
    let visible_points =
        (args.at_pixels || args.hit_points.is_some()).then(|| render::hit_points(mesh, &hits));
    if let (Some(path), Some((points, _))) = (&args.hit_points, &visible_points) {
        write_hit_points(path, points)?;
    }

    let (radiance, estimate, points) = if let (true, Some((points, of_sample))) =
        (args.at_pixels && args.pixel_stride > 1, &visible_points)
    {
        let (e, irradiance) = strided(&scene, bvh, points, of_sample, &view, args, &mut phases)?;
        (
            render::radiance_at_hits(mesh, &hits, of_sample, &irradiance),
            e,
            points.len(),
        )
    } else if let (true, Some((points, of_pixel))) = (args.at_pixels, &visible_points) {
        let e = match estimate(
            &scene,
            bvh,
            points,
            &args.estimation,
            &mut phases,
            &args.sharding,
            "render --at-pixels",
        )? {
            Estimated::Whole(e) => *e,
            Estimated::Part(mut stats) => {
                built.record(&mut stats);
                return write_part_stats(args.stats.as_deref(), stats, phases);
            }
        };
        (
            render::radiance_at_hits(mesh, &hits, of_pixel, &e.irradiance),
            e,
            points.len(),
        )
    } else {
        let visible = VisibleVertices::of(mesh, &hits);
        let e = match estimate(
            &scene,
            bvh,
            &visible.points,
            &args.estimation,
            &mut phases,
            &args.sharding,
            "render",
        )? {
            Estimated::Whole(e) => *e,
            Estimated::Part(mut stats) => {
                built.record(&mut stats);
                return write_part_stats(args.stats.as_deref(), stats, phases);
            }
        };
        (
            visible.radiance(mesh, &hits, &e.irradiance),
            e,
            visible.points.len(),
        )
    };
    let mut radiance = radiance;
    render::show_sky(mesh, &view, args.samples_side, &hits, &mut radiance);
    let radiance = render::pixel_means(&radiance, samples_per_pixel);
    phases.lap("shading_seconds");

    let comment = format!(
        "linear radiance W/(m^2 sr), Rec. 709 primaries; {} from camera '{}'; irradiance by {} at {}, d = {} m",
        args.scene.display(),
        view.name,
        estimate.method,
        if args.at_pixels { "each sample's hit point" } else { "vertices, interpolated" },
        estimate.radius
    );
    image::write_exr(
        &args.out,
        view.width,
        view.height,
        &radiance,
        args.precision,
        &comment,
    )
    .map_err(|e| Failure::Input(format!("{}: cannot write ({e})", args.out.display())))?;
    let exposure = args
        .exposure
        .unwrap_or_else(|| image::auto_exposure(&radiance));
    if let Some(path) = &args.preview {
        image::write_png_preview(path, view.width, view.height, &radiance, exposure)
            .map_err(|e| Failure::Input(format!("{}: cannot write ({e})", path.display())))?;
    }
    phases.lap("write_seconds");

    let preview = match &args.preview {
        Some(p) => format!(" and {} (exposure {exposure:.4} sr·m²/W)", p.display()),
        None => String::new(),
    };
    println!(
        "{} × {} pixels × {samples_per_pixel} samples from camera '{}', {covered} pixels on the scene; irradiance by {} at {points} {}, d = {:.5} m; wrote {}{preview}",
        view.width,
        view.height,
        view.name,
        estimate.method,
        if args.at_pixels { "hit points" } else { "vertices" },
        estimate.radius,
        args.out.display(),
    );
    if let Some(path) = &args.stats {
        let mut stats = estimate.stats;
        stats.insert("scene".into(), json!(args.scene.display().to_string()));
        stats.insert("camera".into(), json!(view.name));
        stats.insert("width".into(), json!(view.width));
        stats.insert("height".into(), json!(view.height));
        stats.insert("samples_per_pixel".into(), json!(samples_per_pixel));
        stats.insert("pixels_on_scene".into(), json!(covered));
        stats.insert(
            "irradiance_at".into(),
            json!(if args.at_pixels {
                "hit points"
            } else {
                "vertices"
            }),
        );
        stats.insert("points".into(), json!(points));
        stats.insert("preview_exposure".into(), json!(exposure));
        built.record(&mut stats);
        stats.insert("phases".into(), serde_json::Value::Object(phases.seconds));
        write_stats(path, &stats)?;
    }
    Ok(())
}
