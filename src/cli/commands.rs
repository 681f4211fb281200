//! `detp info`, `detp trace` and `detp scene …`.

use super::progress;
use super::{Failure, LoadFlags};
use detp::embree::{BuildQuality, Device, EmbreeError, TriangleScene};
use detp::generate::{cornell, dining, forest, room, tree};
use detp::output::gltf_writer::GltfDocument;
use detp::photon::{trace_photons, write_ray_file, RayFileHeader, TraceSettings, Tracer};
use detp::scene::{self, AlphaMode, LightKind, LoadOptions, Projection, Scene, NO_LIGHT_ADVICE};
use serde_json::json;
use std::path::Path;
use std::time::Instant;

/// The scene for light transport: the file, with the sun and sky of the flags added.
pub fn load_scene(path: &Path, flags: &LoadFlags) -> Result<Scene, Failure> {
    let mut scene = scene::load(
        path,
        &LoadOptions {
            allow_external_files: flags.allow_external_files,
        },
    )
    .map_err(|e| Failure::Input(e.to_string()))?;
    if let Some(sun) = flags.light.sun {
        scene = scene.with_sun(sun.azimuth, sun.elevation, sun.irradiance);
    }
    if let Some(radiance) = flags.light.sky {
        scene = scene.with_sky(radiance);
    }
    Ok(scene)
}

/// The scene's triangle BVH, with the build quality it was given and the seconds it took.
pub struct BuiltBvh {
    pub bvh: TriangleScene,
    pub quality: BuildQuality,
    pub seconds: f64,
}

impl BuiltBvh {
    /// Notes the quality chosen and the triangles built in a run's statistics (the build
    /// time is the `bvh_build_seconds` phase).
    pub fn record(&self, stats: &mut serde_json::Map<String, serde_json::Value>) {
        stats.insert("bvh_quality".into(), json!(quality_name(self.quality)));
        stats.insert("bvh_triangles".into(), json!(self.bvh.triangle_count()));
    }
}

pub fn quality_name(quality: BuildQuality) -> &'static str {
    match quality {
        BuildQuality::Low => "low",
        BuildQuality::Medium => "medium",
        BuildQuality::High => "high",
    }
}

/// Builds the scene's triangle BVH at `--bvh-quality`, which `auto` resolves from the
/// `expected_rays` the run will cast.
pub fn build_bvh(scene: &Scene, expected_rays: f64) -> Result<BuiltBvh, Failure> {
    let built_triangles = scene.triangles.len()
        + scene
            .instanced
            .iter()
            .map(|m| m.triangles.len())
            .sum::<usize>();
    let quality = super::bvh_quality().resolve(built_triangles, expected_rays);
    let device = Device::new().map_err(|e| match e {
        // A device config the user set that Embree cannot take.
        EmbreeError::Input(message) => Failure::Input(message),
        other => Failure::Internal(other.to_string()),
    })?;
    let start = Instant::now();
    let bvh = detp::bvh::build(&device, scene, quality)
        .map_err(|e| Failure::Internal(format!("{}: {e}", scene.source.display())))?;
    Ok(BuiltBvh {
        bvh,
        quality,
        seconds: start.elapsed().as_secs_f64(),
    })
}

fn rgb(v: glam::Vec3) -> String {
    format!("({:.4}, {:.4}, {:.4})", v.x, v.y, v.z)
}

pub fn info(path: &Path, flags: &LoadFlags) -> Result<(), Failure> {
    let scene = load_scene(path, flags)?;
    let o = scene.origin;
    let half = 0.5 * (scene.bounds.max - scene.bounds.min).as_dvec3();
    println!("scene      {}", path.display());
    if scene.instanced.is_empty() {
        println!(
            "triangles  {} ({} vertices)",
            scene.triangles.len(),
            scene.positions.len()
        );
    } else {
        let unique: usize = scene.instanced.iter().map(|m| m.triangles.len()).sum();
        let instances: usize = scene.instanced.iter().map(|m| m.transforms.len()).sum();
        println!(
            "triangles  {} placed: {} in the world mesh ({} vertices) and {} instances of {} \
             meshes, {unique} unique triangles stored once",
            scene.triangle_count(),
            scene.triangles.len(),
            scene.positions.len(),
            instances,
            scene.instanced.len(),
        );
        for m in &scene.instanced {
            println!(
                "  {:<24} {} triangles × {} instances",
                m.name,
                m.triangles.len(),
                m.transforms.len()
            );
        }
    }
    if scene.bounds.is_empty() {
        println!("bounds     empty");
    } else {
        let (lo, hi) = (o - half, o + half);
        println!(
            "bounds     ({:.4}, {:.4}, {:.4}) to ({:.4}, {:.4}, {:.4}) m; diagonal {:.4} m",
            lo.x,
            lo.y,
            lo.z,
            hi.x,
            hi.y,
            hi.z,
            scene.bounds.diagonal()
        );
    }
    let mut per_material = vec![0usize; scene.materials.len()];
    for &m in &scene.triangle_materials {
        per_material[m as usize] += 1;
    }
    for mesh in &scene.instanced {
        for &m in &mesh.triangle_materials {
            per_material[m as usize] += mesh.transforms.len();
        }
    }
    println!(
        "materials  {} used of {}",
        per_material.iter().filter(|&&n| n > 0).count(),
        scene.materials.len()
    );
    for (m, count) in scene.materials.iter().zip(&per_material) {
        if *count == 0 {
            continue;
        }
        let emission = if m.is_emissive() {
            format!(", emission {} W/(m²·sr)", rgb(m.emission))
        } else {
            String::new()
        };
        let sides = if m.double_sided { ", double-sided" } else { "" };
        let texture = |what: &str, t: &Option<detp::scene::TextureRef>| match t {
            Some(t) => {
                let image = &scene.textures[t.texture as usize];
                format!(
                    " × {what} texture '{}' ({} × {}, TEXCOORD_{})",
                    image.name, image.width, image.height, t.texcoord
                )
            }
            None => String::new(),
        };
        let alpha = match m.alpha_mode {
            AlphaMode::Opaque => String::new(),
            AlphaMode::Mask { cutoff } => format!(", alpha MASK at {cutoff}"),
            AlphaMode::Blend => ", alpha BLEND (coverage)".to_string(),
        };
        println!(
            "  {:<24} albedo {}{}{emission}{}{sides}{alpha}; {count} triangles",
            m.name,
            rgb(m.albedo),
            texture("base colour", &m.base_color_texture),
            texture("emissive", &m.emissive_texture),
        );
    }
    let texels: usize = scene.textures.iter().map(|t| t.texels.len()).sum();
    println!(
        "textures   {} images decoded, {:.1} MB; vertex colours {}",
        scene.textures.len(),
        (4 * texels) as f64 / 1e6,
        if scene.colors.is_empty() { "no" } else { "yes" }
    );
    println!("lights     {} punctual", scene.lights.len());
    for light in &scene.lights {
        let (kind, unit) = match light.kind {
            LightKind::Point => ("point".to_string(), "W/sr"),
            LightKind::Spot {
                inner_cone,
                outer_cone,
            } => (
                format!(
                    "spot (cones {:.1}°–{:.1}°)",
                    inner_cone.to_degrees(),
                    outer_cone.to_degrees()
                ),
                "W/sr",
            ),
            LightKind::Directional => ("directional".to_string(), "W/m²"),
        };
        let power = scene.light_power(light);
        println!(
            "  {:<24} {kind}, intensity {} {unit}, power {} W",
            light.name,
            rgb(light.intensity),
            rgb(power)
        );
    }
    let emissive = scene.emissive_triangles();
    let emissive_power: glam::Vec3 = emissive
        .iter()
        .map(|&t| scene.triangle_emitted_power(t))
        .sum();
    println!(
        "emissive   {} triangles, power {} W",
        emissive.len(),
        rgb(emissive_power)
    );
    if let Some(sky) = &scene.sky {
        println!(
            "sky        uniform radiance {} W/(m²·sr) above the horizon, power {} W into the bounding sphere",
            rgb(sky.radiance),
            rgb(scene.sky_power())
        );
    }
    println!("total      {} W", rgb(scene.total_power()));
    if !scene.has_light() {
        println!(
            "no light   nothing emits: irradiance, render, trace, reference and compare refuse this scene; \
             {NO_LIGHT_ADVICE}"
        );
    }
    println!("cameras    {}", scene.cameras.len());
    for c in &scene.cameras {
        let projection = match c.projection {
            Projection::Perspective { yfov, .. } => {
                format!("perspective, vertical fov {:.2}°", yfov.to_degrees())
            }
            Projection::Orthographic { xmag, ymag } => format!("orthographic {xmag} × {ymag} m"),
        };
        let p = c.position.as_dvec3() + o;
        println!(
            "  {:<3} {:<20} {projection}, at ({:.4}, {:.4}, {:.4}) m",
            c.index, c.name, p.x, p.y, p.z
        );
    }
    let r = &scene.report;
    println!("dropped    {} degenerate triangles, {} with non-finite vertices, {} lights, {} non-finite values",
        r.degenerate_triangles, r.non_finite_triangles, r.dropped_lights, r.non_finite_values);
    println!(
        "replaced   {} missing or invalid normals by geometric normals, {} non-finite texture \
         coordinates or vertex colours by defaults",
        r.replaced_normals, r.replaced_vertex_values
    );
    println!(
        "ignored    {} non-triangle primitives, {} light ranges; metallic/roughness and normal \
         maps (surfaces are Lambertian)",
        r.non_triangle_primitives, r.ignored_light_ranges
    );
    if !r.ignored_extensions.is_empty() {
        println!(
            "ignored extensions: {} (optional; detp reads the scene without them)",
            r.ignored_extensions.join(", ")
        );
    }
    Ok(())
}

pub fn trace(
    path: &Path,
    photons: u64,
    seed: u64,
    max_bounces: u8,
    out: &Path,
    load: &LoadFlags,
    memory_limit: u64,
) -> Result<(), Failure> {
    let scene = load_scene(path, load)?;
    super::check_memory(
        &format!("storing the rays of {photons} photons"),
        detp::detp::memory::ray_store_bytes(&scene, photons, max_bounces),
        memory_limit,
        "lower --photons",
    )?;
    let built = build_bvh(&scene, photons as f64 * detp::bvh::QUERIES_PER_PHOTON)?;
    let bvh = &built.bvh;
    let tracer = Tracer::new(&scene, bvh);
    if tracer.emitters().is_empty() && photons > 0 {
        return Err(Failure::Input(format!(
            "{}: the scene has no lights and no emissive surfaces: {NO_LIGHT_ADVICE}",
            path.display()
        )));
    }
    let settings = TraceSettings {
        photons,
        seed,
        max_bounces,
    };
    let bar = progress::bar(photons, "photons");
    bar.set_prefix("tracing");
    let start = Instant::now();
    let (rays, stats) = trace_photons(&tracer, &settings, &|n| bar.inc(n));
    let seconds = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let header = RayFileHeader {
        photons,
        seed,
        scene_hash: scene.content_hash(),
        origin: scene.origin,
        max_bounces: u32::from(max_bounces),
    };
    write_ray_file(out, &header, &rays).map_err(|e| Failure::Input(e.to_string()))?;
    let emitted = stats.emitted_power;
    println!(
        "built the triangle BVH ({} quality, {} triangles) in {:.3} s; Embree holds {:.1} MB \
         ({:.0} B a triangle), {:.1} MB at its peak",
        quality_name(built.quality),
        bvh.triangle_count(),
        built.seconds,
        bvh.device().memory_bytes() as f64 / 1e6,
        bvh.device().memory_bytes() as f64 / bvh.triangle_count().max(1) as f64,
        bvh.device().memory_peak_bytes() as f64 / 1e6,
    );
    println!(
        "traced {} photons in {:.3} s ({:.0} photons/s): {} segments, {} Embree rays; \
         emitted ({:.4}, {:.4}, {:.4}) W, cut off at {} bounces {:.3e} W",
        stats.photons,
        seconds,
        stats.photons as f64 / seconds.max(1e-9),
        stats.segments,
        stats.rays_cast,
        emitted.x,
        emitted.y,
        emitted.z,
        max_bounces,
        stats.truncated_power.element_sum()
    );
    println!(
        "wrote {} ({:.1} MB)",
        out.display(),
        rays.memory_bytes() as f64 / 1e6
    );
    Ok(())
}

pub fn scene_tree(triangles: u64, seed: u64, out: &Path) -> Result<(), Failure> {
    let settings = tree::TreeSettings {
        triangles: triangles as usize,
        seed,
    };
    let doc = tree::tree_scene(&settings).ok_or_else(|| {
        Failure::Input(format!(
            "--triangles {triangles}: a tree needs at least {} triangles",
            tree::MIN_TRIANGLES
        ))
    })?;
    doc.write(out)
        .map_err(|e| Failure::Input(format!("{}: cannot write ({e})", out.display())))?;
    println!("wrote {} ({triangles} triangles)", out.display());
    Ok(())
}

pub fn scene_forest(settings: &forest::ForestSettings, out: &Path) -> Result<(), Failure> {
    let doc = forest::forest_scene(settings).ok_or_else(|| {
        Failure::Input(format!(
            "--triangles-per-tree {}: a tree needs at least {} triangles",
            settings.triangles_per_tree,
            tree::MIN_TRIANGLES - 2
        ))
    })?;
    doc.write(out)
        .map_err(|e| Failure::Input(format!("{}: cannot write ({e})", out.display())))?;
    let per_tree: usize = doc.meshes[1..].iter().map(|m| m.indices.len() / 3).sum();
    let per_tree = if settings.baked {
        per_tree / settings.trees.max(1)
    } else {
        per_tree
    };
    println!(
        "wrote {} ({} trees of {per_tree} triangles{})",
        out.display(),
        settings.trees,
        if settings.baked {
            ", baked"
        } else {
            ", instanced"
        }
    );
    Ok(())
}

pub fn scene_cornell(out: &Path) -> Result<(), Failure> {
    cornell::cornell_box()
        .write(out)
        .map_err(|e| Failure::Input(format!("{}: cannot write ({e})", out.display())))?;
    println!("wrote {}", out.display());
    Ok(())
}

pub fn scene_room(out: &Path) -> Result<(), Failure> {
    write_counted(&room::room_scene(), out)
}

pub fn scene_dining(out: &Path) -> Result<(), Failure> {
    write_counted(&dining::dining_scene(), out)
}

/// Writes `doc` and says how many triangles it holds.
fn write_counted(doc: &GltfDocument, out: &Path) -> Result<(), Failure> {
    doc.write(out)
        .map_err(|e| Failure::Input(format!("{}: cannot write ({e})", out.display())))?;
    let triangles: usize = doc.meshes.iter().map(|m| m.indices.len() / 3).sum();
    println!("wrote {} ({triangles} triangles)", out.display());
    Ok(())
}
