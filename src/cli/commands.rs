//! `detp info`, `detp trace` and `detp scene …`.

use super::progress;
use super::Failure;
use detp::embree::{Device, TriangleScene};
use detp::generate::{cornell, room, tree};
use detp::photon::{trace_photons, write_ray_file, RayFileHeader, TraceSettings, Tracer};
use detp::scene::{self, LightKind, LoadOptions, Projection, Scene};
use std::path::Path;
use std::time::Instant;

pub fn load_scene(path: &Path, allow_external_files: bool) -> Result<Scene, Failure> {
    scene::load(
        path,
        &LoadOptions {
            allow_external_files,
        },
    )
    .map_err(|e| Failure::Input(e.to_string()))
}

pub fn build_bvh(scene: &Scene) -> Result<TriangleScene, Failure> {
    let device = Device::new().map_err(|e| Failure::Internal(e.to_string()))?;
    TriangleScene::new(&device, &scene.positions, &scene.triangles)
        .map_err(|e| Failure::Internal(format!("{}: {e}", scene.source.display())))
}

fn rgb(v: glam::Vec3) -> String {
    format!("({:.4}, {:.4}, {:.4})", v.x, v.y, v.z)
}

pub fn info(path: &Path, allow_external_files: bool) -> Result<(), Failure> {
    let scene = load_scene(path, allow_external_files)?;
    let o = scene.origin;
    let half = 0.5 * (scene.bounds.max - scene.bounds.min).as_dvec3();
    println!("scene      {}", path.display());
    println!(
        "triangles  {} ({} vertices)",
        scene.triangles.len(),
        scene.positions.len()
    );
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
        println!(
            "  {:<24} albedo {}{emission}{sides}; {count} triangles",
            m.name,
            rgb(m.albedo)
        );
    }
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
    let emissive: Vec<u32> = (0..scene.triangles.len() as u32)
        .filter(|&t| scene.material_of(t).is_emissive())
        .collect();
    let emissive_power: glam::Vec3 = emissive
        .iter()
        .map(|&t| scene.triangle_emitted_power(t))
        .sum();
    println!(
        "emissive   {} triangles, power {} W",
        emissive.len(),
        rgb(emissive_power)
    );
    println!("total      {} W", rgb(scene.total_power()));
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
        "ignored    {} non-triangle primitives, {} materials' textures (factors used), {} light ranges; \
         metallic/roughness (surfaces are Lambertian)",
        r.non_triangle_primitives, r.ignored_textures, r.ignored_light_ranges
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
    allow_external_files: bool,
    memory_limit: u64,
) -> Result<(), Failure> {
    let scene = load_scene(path, allow_external_files)?;
    super::check_memory(
        &format!("storing the rays of {photons} photons"),
        detp::detp::memory::ray_store_bytes(&scene, photons, max_bounces),
        memory_limit,
        "lower --photons",
    )?;
    let bvh = build_bvh(&scene)?;
    let tracer = Tracer::new(&scene, &bvh);
    if tracer.emitters().is_empty() && photons > 0 {
        return Err(Failure::Input(format!(
            "{}: the scene has no lights and no emissive surfaces",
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

pub fn scene_cornell(out: &Path) -> Result<(), Failure> {
    cornell::cornell_box()
        .write(out)
        .map_err(|e| Failure::Input(format!("{}: cannot write ({e})", out.display())))?;
    println!("wrote {}", out.display());
    Ok(())
}

pub fn scene_room(out: &Path) -> Result<(), Failure> {
    let doc = room::room_scene();
    doc.write(out)
        .map_err(|e| Failure::Input(format!("{}: cannot write ({e})", out.display())))?;
    let triangles: usize = doc.meshes.iter().map(|m| m.indices.len() / 3).sum();
    println!("wrote {} ({triangles} triangles)", out.display());
    Ok(())
}
