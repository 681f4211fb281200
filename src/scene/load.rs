//! glTF 2.0 (`.gltf` with external or embedded buffers, `.glb`) to [`Scene`].
//!
//! The node hierarchy is walked in f64, every mesh primitive in TRIANGLES, TRIANGLE_STRIP
//! or TRIANGLE_FAN mode (indexed or not) becomes world-space triangles, and whatever is
//! degenerate or non-finite is dropped and counted in the [`LoadReport`]. Vertex
//! attributes (positions, normals, two texture coordinate sets, a vertex colour) are read
//! by `accessor.rs`, quantized or `EXT_meshopt_compression`-compressed, and checked against
//! their buffers before they are read, so a malformed file is an error naming the file,
//! never a panic or an out-of-bounds read. A file that requires an extension detp does not
//! read is refused, naming it.
//!
//! Memory: the loader holds each array in one form at a time. A GLB's binary chunk is the
//! file's own bytes (never a copy), dropped once every attribute is read; normals are kept
//! as the f32 the scene stores; compaction works in place; the f64 positions are dropped
//! as their f32 form is made. The peak, while the largest primitive is read, is the file,
//! the f64 world positions (24 B a vertex) and that primitive's attributes as read
//! (tests/load_memory.rs bounds it).

use super::accessor::{Attribute, Reader, Views};
use super::buffers::load_buffers;
use super::images::{read_materials, MaterialSet};
use super::{extensions, meshopt};
use super::{
    AlphaMode, Camera, InstancedMesh, Light, LightKind, LoadReport, Material, Projection, Scene,
    SceneError,
};
use crate::geom::Aabb;
use glam::{Affine3A, DMat3, DMat4, DVec3, Vec2, Vec3, Vec4};
use gltf::mesh::Mode;
use gltf::Semantic;
use std::path::Path;

/// Choices the caller makes about what a scene file may do.
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    /// Let buffer URIs name files outside the scene's folder (absolute or `../` paths).
    pub allow_external_files: bool,
}

/// World-space geometry gathered before the frame is chosen.
struct Gathered {
    positions: Vec<DVec3>,
    /// Unit shading normal per vertex, normalised in f64 and rounded to the f32 the scene
    /// keeps; zero where the file gives none usable (a rounded unit vector never is).
    /// Empty until a primitive has normals.
    normals: Vec<Vec3>,
    /// Texture coordinate sets 0 and 1 per vertex; empty until a primitive has either, then
    /// zero for the vertices of primitives without.
    texcoords: Vec<[Vec2; 2]>,
    /// Vertex colour (linear RGBA) per vertex; empty until a primitive has one, then white
    /// for the vertices of primitives without.
    colors: Vec<Vec4>,
    triangles: Vec<[u32; 3]>,
    triangle_materials: Vec<u32>,
}

impl Gathered {
    fn new() -> Gathered {
        Gathered {
            positions: Vec::new(),
            normals: Vec::new(),
            texcoords: Vec::new(),
            colors: Vec::new(),
            triangles: Vec::new(),
            triangle_materials: Vec::new(),
        }
    }
}

/// How many nodes of `scene`'s tree place each mesh (a node reached twice counts once:
/// the walk refuses such files anyway).
fn mesh_uses(document: &gltf::Document, scene: &gltf::Scene) -> Vec<u32> {
    let mut uses = vec![0u32; document.meshes().len()];
    let mut seen = vec![false; document.nodes().len()];
    let mut stack: Vec<gltf::Node> = scene.nodes().collect();
    while let Some(node) = stack.pop() {
        if std::mem::replace(&mut seen[node.index()], true) {
            continue;
        }
        if let Some(mesh) = node.mesh() {
            uses[mesh.index()] += 1;
        }
        stack.extend(node.children());
    }
    uses
}

/// Loads a glTF scene for light transport.
pub fn load(path: &Path, options: &LoadOptions) -> Result<Scene, SceneError> {
    let bytes =
        std::fs::read(path).map_err(|e| SceneError::new(path, format!("cannot read ({e})")))?;
    load_owned(path, bytes, options)
}

/// Loads a glTF scene from its bytes; `path` names it in messages, and relative buffer
/// URIs are resolved beside it.
pub fn load_bytes(path: &Path, bytes: &[u8], options: &LoadOptions) -> Result<Scene, SceneError> {
    load_owned(path, bytes.to_vec(), options)
}

fn load_owned(path: &Path, bytes: Vec<u8>, options: &LoadOptions) -> Result<Scene, SceneError> {
    check_glb_header(path, &bytes)?;
    let (document, blob) = parse(path, bytes)?;
    extensions::check_required(path, &document)?;
    validate(path, &document)?;
    let buffers = load_buffers(path, &document, blob, options.allow_external_files)?;
    let decoded = meshopt::decode_views(path, &document, &buffers)?;
    let fallback = document
        .buffers()
        .map(|b| meshopt::is_fallback(&b))
        .collect();
    let views = Views::new(&buffers, decoded, fallback);
    let reader = Reader {
        path,
        views: &views,
        quantized: extensions::quantized(&document),
    };
    let mut report = LoadReport {
        ignored_extensions: extensions::ignored(&document),
        ..LoadReport::default()
    };

    let MaterialSet {
        mut materials,
        textures,
    } = read_materials(
        path,
        &document,
        &buffers,
        options.allow_external_files,
        &mut report,
    )?;
    let default_material = materials.len() as u32;
    materials.push(Material {
        name: "glTF default material".into(),
        albedo: Vec3::ONE,
        opacity: 1.0,
        base_color_texture: None,
        emission: Vec3::ZERO,
        emissive_texture: None,
        alpha_mode: AlphaMode::Opaque,
        double_sided: false,
    });

    let scene = document
        .default_scene()
        .or_else(|| document.scenes().next())
        .ok_or_else(|| SceneError::new(path, "the file defines no scene"))?;

    let mut gathered = Gathered::new();
    // A mesh that several nodes place is gathered once, in its own frame, and instanced.
    let uses = mesh_uses(&document, &scene);
    let mut placed: std::collections::BTreeMap<usize, Placed> = Default::default();
    let mut lights = Vec::new();
    let mut cameras = Vec::new();
    let mut stack: Vec<(gltf::Node, DMat4)> = scene.nodes().map(|n| (n, DMat4::IDENTITY)).collect();
    let mut visited = vec![false; document.nodes().len()];
    while let Some((node, parent)) = stack.pop() {
        if std::mem::replace(&mut visited[node.index()], true) {
            return Err(SceneError::new(
                path,
                format!(
                    "node {} is reached twice: the node hierarchy is not a tree",
                    node.index()
                ),
            ));
        }
        let local = node.transform().matrix().map(|c| c.map(f64::from));
        let world = parent * DMat4::from_cols_array_2d(&local);
        if !world.is_finite() {
            report.non_finite_values += 1;
            continue;
        }
        if let Some(mesh) = node.mesh() {
            // Mirroring nodes are baked: their winding flips, which an instance cannot.
            let instance = uses[mesh.index()] > 1 && DMat3::from_mat4(world).determinant() > 0.0;
            if instance && !placed.contains_key(&mesh.index()) {
                let mut own = Gathered::new();
                for primitive in mesh.primitives() {
                    gather_primitive(
                        &reader,
                        &primitive,
                        &DMat4::IDENTITY,
                        default_material,
                        &mut own,
                        &mut report,
                    )?;
                }
                let name = mesh
                    .name()
                    .map_or_else(|| format!("mesh {}", mesh.index()), String::from);
                placed.insert(
                    mesh.index(),
                    Placed {
                        name,
                        mesh: own,
                        worlds: Vec::new(),
                    },
                );
            }
            match placed.get_mut(&mesh.index()) {
                Some(p) if instance => p.worlds.push(world),
                _ => {
                    for primitive in mesh.primitives() {
                        gather_primitive(
                            &reader,
                            &primitive,
                            &world,
                            default_material,
                            &mut gathered,
                            &mut report,
                        )?;
                    }
                }
            }
        }
        if let Some(light) = node.light() {
            if let Some(light) = read_light(&light, &world, &mut report) {
                lights.push((light, world));
            }
        }
        if let Some(camera) = node.camera() {
            if let Some(camera) = read_camera(&camera, &world, &mut report) {
                cameras.push((camera, world));
            }
        }
        stack.extend(node.children().map(|c| (c, world)));
    }
    // Every attribute is gathered: the file's bytes need not outlive the walk.
    drop(views);
    drop(buffers);
    let placed = placed.into_values().collect();
    let mut scene = finish(path, gathered, placed, materials, lights, cameras, report);
    scene.textures = textures;
    Ok(scene)
}

/// The document, and a GLB's binary chunk: the file's own bytes, moved to the chunk's start
/// in place, so the file is never held twice.
fn parse(path: &Path, mut bytes: Vec<u8>) -> Result<(gltf::Document, Option<Vec<u8>>), SceneError> {
    let invalid =
        |e: gltf::Error| SceneError::new(path, format!("not a valid glTF 2.0 file ({e})"));
    let json = |slice: &[u8]| {
        gltf::json::deserialize::from_slice(slice)
            .map(gltf::Document::from_json_without_validation)
            .map_err(|e| invalid(e.into()))
    };
    if !bytes.starts_with(b"glTF") {
        return Ok((json(&bytes)?, None));
    }
    let glb = gltf::Glb::from_slice(&bytes).map_err(invalid)?;
    let document = json(&glb.json)?;
    // The BIN chunk's data follows the 12-byte file header, the JSON chunk's 8-byte header
    // and data, and its own 8-byte header.
    let bin = glb.bin.as_deref().map(|bin| {
        let start = 12 + 8 + glb.json.len() + 8;
        debug_assert!(std::ptr::eq(bytes[start..].as_ptr(), bin.as_ptr()));
        start..start + bin.len()
    });
    drop(glb);
    let blob = bin.map(|chunk| {
        bytes.truncate(chunk.end);
        bytes.drain(..chunk.start);
        bytes
    });
    Ok((document, blob))
}

/// A GLB's declared length must cover its 12-byte header and lie within the file: the glTF
/// crate subtracts the header size from it unchecked (found by fuzzing).
fn check_glb_header(path: &Path, bytes: &[u8]) -> Result<(), SceneError> {
    if !bytes.starts_with(b"glTF") {
        return Ok(());
    }
    let declared = bytes
        .get(8..12)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
    match declared {
        Some(n) if (12..=bytes.len()).contains(&n) => Ok(()),
        Some(n) => Err(SceneError::new(
            path,
            format!(
                "not a valid glTF 2.0 file (the GLB header declares {n} bytes; the file has {})",
                bytes.len()
            ),
        )),
        None => Err(SceneError::new(
            path,
            "not a valid glTF 2.0 file (truncated GLB header)",
        )),
    }
}

/// The glTF crate's validation, less its checks of POSITION `min`/`max` (many exporters
/// omit them or write them wrong — non-finite with broken vertices — and detp computes its
/// own bounds from the vertices it keeps) and of `extensionsRequired` (the crate knows
/// none of the mesh extensions; `extensions::check_required` has refused the ones detp
/// does not read). Every other violation is an error, listed.
fn validate(path: &Path, document: &gltf::Document) -> Result<(), SceneError> {
    use gltf::json::validation::Validate;
    let root = document.as_json();
    // The crate's validation indexes a primitive's POSITION accessor before checking the
    // index (found by fuzzing): check every attribute's accessor index first.
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, primitive) in mesh.primitives.iter().enumerate() {
            for index in primitive.attributes.values() {
                if index.value() >= root.accessors.len() {
                    return Err(SceneError::new(
                        path,
                        format!(
                            "invalid glTF: mesh {m} primitive {p} refers to accessor {} of {}",
                            index.value(),
                            root.accessors.len()
                        ),
                    ));
                }
            }
        }
    }
    let mut problems = Vec::new();
    root.validate(root, gltf::json::Path::new, &mut |at, error| {
        let at = at();
        let bounds = at.as_str().ends_with(".min") || at.as_str().ends_with(".max");
        let required = at.as_str().starts_with("extensionsRequired");
        if !bounds && !required {
            problems.push(format!("{at}: {error}"));
        }
    });
    if problems.is_empty() {
        return Ok(());
    }
    let shown = problems
        .iter()
        .take(5)
        .cloned()
        .collect::<Vec<_>>()
        .join("; ");
    let more = problems.len().saturating_sub(5);
    let tail = if more > 0 {
        format!(" (and {more} more)")
    } else {
        String::new()
    };
    Err(SceneError::new(
        path,
        format!("invalid glTF: {shown}{tail}"),
    ))
}

fn read_light(
    light: &gltf::khr_lights_punctual::Light,
    world: &DMat4,
    report: &mut LoadReport,
) -> Option<Light> {
    let intensity = Vec3::from(light.color()) * light.intensity();
    let name = light
        .name()
        .map_or_else(|| format!("light {}", light.index()), String::from);
    let kind = match light.kind() {
        gltf::khr_lights_punctual::Kind::Point => LightKind::Point,
        gltf::khr_lights_punctual::Kind::Directional => LightKind::Directional,
        gltf::khr_lights_punctual::Kind::Spot {
            inner_cone_angle,
            outer_cone_angle,
        } => {
            let valid = inner_cone_angle.is_finite()
                && outer_cone_angle.is_finite()
                && 0.0 <= inner_cone_angle
                && inner_cone_angle < outer_cone_angle
                && outer_cone_angle <= std::f32::consts::FRAC_PI_2;
            if !valid {
                report.dropped_lights += 1;
                return None;
            }
            LightKind::Spot {
                inner_cone: inner_cone_angle,
                outer_cone: outer_cone_angle,
            }
        }
    };
    if !intensity.is_finite() {
        report.non_finite_values += 1;
        report.dropped_lights += 1;
        return None;
    }
    if intensity.max_element() <= 0.0 {
        report.dropped_lights += 1;
        return None;
    }
    if light.range().is_some() && kind != LightKind::Directional {
        report.ignored_light_ranges += 1;
    }
    let direction = world.transform_vector3(DVec3::NEG_Z).normalize_or_zero();
    if direction == DVec3::ZERO && kind != LightKind::Point {
        report.dropped_lights += 1;
        return None;
    }
    Some(Light {
        name,
        kind,
        position: Vec3::ZERO,
        direction: direction.as_vec3(),
        intensity: intensity.max(Vec3::ZERO),
    })
}

fn read_camera(camera: &gltf::Camera, world: &DMat4, report: &mut LoadReport) -> Option<Camera> {
    let projection = match camera.projection() {
        gltf::camera::Projection::Perspective(p) => Projection::Perspective {
            yfov: p.yfov(),
            aspect: p.aspect_ratio(),
        },
        gltf::camera::Projection::Orthographic(o) => Projection::Orthographic {
            xmag: o.xmag(),
            ymag: o.ymag(),
        },
    };
    let forward = world.transform_vector3(DVec3::NEG_Z).normalize_or_zero();
    let up = world.transform_vector3(DVec3::Y).normalize_or_zero();
    let finite = match projection {
        Projection::Perspective { yfov, aspect } => {
            yfov.is_finite() && aspect.is_none_or(f32::is_finite)
        }
        Projection::Orthographic { xmag, ymag } => xmag.is_finite() && ymag.is_finite(),
    };
    if !finite || forward == DVec3::ZERO || up == DVec3::ZERO {
        report.non_finite_values += 1;
        return None;
    }
    Some(Camera {
        index: camera.index(),
        name: camera
            .name()
            .map_or_else(|| format!("camera {}", camera.index()), String::from),
        // Placed in the scene's frame by `finish`, which knows the origin.
        position: Vec3::ZERO,
        forward: forward.as_vec3(),
        up: up.as_vec3(),
        projection,
    })
}

fn gather_primitive(
    reader: &Reader,
    primitive: &gltf::Primitive,
    world: &DMat4,
    default_material: u32,
    out: &mut Gathered,
    report: &mut LoadReport,
) -> Result<(), SceneError> {
    let path = reader.path;
    let mode = primitive.mode();
    if !matches!(
        mode,
        Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
    ) {
        report.non_triangle_primitives += 1;
        return Ok(());
    }
    let position_accessor = primitive
        .get(&Semantic::Positions)
        .ok_or_else(|| SceneError::new(path, "a mesh primitive has no POSITION attribute"))?;
    let local_positions = reader.floats(&position_accessor, Attribute::Position)?;
    let vertex_count = position_accessor.count();
    // Another attribute's values, flat, with its component count.
    let attribute = |semantic: Semantic, what: Attribute| {
        let Some(accessor) = primitive.get(&semantic) else {
            return Ok(None);
        };
        let values = reader.floats(&accessor, what)?;
        if accessor.count() != vertex_count {
            return Err(SceneError::new(
                path,
                format!(
                    "a primitive's {} and POSITION counts differ ({} and {vertex_count})",
                    what.name(),
                    accessor.count()
                ),
            ));
        }
        Ok(Some((values, accessor.dimensions().multiplicity())))
    };
    let local_normals = attribute(Semantic::Normals, Attribute::Normal)?;
    let uv = [
        attribute(Semantic::TexCoords(0), Attribute::TexCoord(0))?,
        attribute(Semantic::TexCoords(1), Attribute::TexCoord(1))?,
    ];
    let color = attribute(Semantic::Colors(0), Attribute::Color)?;
    let indices: Vec<u32> = match primitive.indices() {
        Some(accessor) => reader.indices(&accessor)?,
        None => (0..vertex_count as u32).collect(),
    };
    if let Some(bad) = indices.iter().find(|&&i| i as usize >= vertex_count) {
        return Err(SceneError::new(
            path,
            format!("a primitive's index {bad} is out of range for its {vertex_count} vertices"),
        ));
    }

    let base = out.positions.len();
    reserve_for(&mut out.positions, base + vertex_count);
    // Once any primitive has the attribute, every vertex gets a value.
    let with_normals = local_normals.is_some() || !out.normals.is_empty();
    let with_texcoords = uv.iter().any(Option::is_some) || !out.texcoords.is_empty();
    let with_colors = color.is_some() || !out.colors.is_empty();
    if with_normals {
        reserve_for(&mut out.normals, base + vertex_count);
        out.normals.resize(base, Vec3::ZERO);
    }
    if with_texcoords {
        reserve_for(&mut out.texcoords, base + vertex_count);
        out.texcoords.resize(base, [Vec2::ZERO; 2]);
    }
    if with_colors {
        reserve_for(&mut out.colors, base + vertex_count);
        out.colors.resize(base, Vec4::ONE);
    }
    let normal_matrix = DMat3::from_mat4(*world).inverse().transpose();
    for (i, p) in local_positions.chunks_exact(3).enumerate() {
        let p = DVec3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        out.positions.push(world.transform_point3(p));
        if with_normals {
            let n = local_normals
                .as_ref()
                .map(|(normals, _)| {
                    let n = &normals[3 * i..3 * i + 3];
                    let n = DVec3::new(f64::from(n[0]), f64::from(n[1]), f64::from(n[2]));
                    (normal_matrix * n).normalize_or_zero()
                })
                .filter(|n| n.is_finite() && *n != DVec3::ZERO);
            out.normals.push(n.map_or(Vec3::ZERO, DVec3::as_vec3));
        }
        if with_texcoords {
            let set = |s: &Option<(Vec<f32>, usize)>, report: &mut LoadReport| {
                s.as_ref().map_or(Vec2::ZERO, |(v, _)| {
                    let t = Vec2::new(v[2 * i], v[2 * i + 1]);
                    if t.is_finite() {
                        t
                    } else {
                        report.replaced_vertex_values += 1;
                        Vec2::ZERO
                    }
                })
            };
            out.texcoords
                .push([set(&uv[0], report), set(&uv[1], report)]);
        }
        if with_colors {
            let c = color.as_ref().map_or(Vec4::ONE, |(v, components)| {
                let c = &v[components * i..components * (i + 1)];
                let c = Vec4::new(c[0], c[1], c[2], c.get(3).copied().unwrap_or(1.0));
                if c.is_finite() {
                    c
                } else {
                    report.replaced_vertex_values += 1;
                    Vec4::ONE
                }
            });
            out.colors.push(c);
        }
    }
    let flat = local_normals.is_none();
    // Each array is dropped once read, so the peak holds one form of the data at a time.
    drop((local_positions, local_normals, uv, color));
    let flip = DMat3::from_mat4(*world).determinant() < 0.0;
    let material = primitive
        .material()
        .index()
        .map_or(default_material, |i| i as u32);
    let mut triangles = assemble_triangles(mode, &indices);
    drop(indices);
    if flip {
        for tri in &mut triangles {
            tri.swap(1, 2);
        }
    }
    if flat {
        split_creases(&mut triangles, base, out);
    }
    let base = base as u32;
    let total = out.triangles.len() + triangles.len();
    reserve_for(&mut out.triangles, total);
    reserve_for(&mut out.triangle_materials, total);
    out.triangles
        .extend(triangles.iter().map(|tri| tri.map(|i| base + i)));
    out.triangle_materials
        .extend(std::iter::repeat_n(material, triangles.len()));
    Ok(())
}

/// Unit normals closer than this (cos 1°) face the same way: a measured quad bent by half
/// a degree (the Cornell box's left wall) or quantization noise is no crease.
const SAME_FACING: f64 = 0.999_847_7;

/// A primitive without normals is flat-shaded (glTF 2.0, "Meshes"): a vertex that
/// triangles facing different ways share (gltfpack welds them, for one) gets a copy per
/// facing, so that the geometric normal `finish` gives each copy is its triangles' own.
/// `triangles` index the primitive's vertices, which start at `base` in `out`.
fn split_creases(triangles: &mut [[u32; 3]], base: usize, out: &mut Gathered) {
    const NONE: u32 = u32::MAX;
    let vertex_count = out.positions.len() - base;
    // The original of each copy, in the order they are made: copy k is vertex
    // `vertex_count + k`. Copies are appended once all are known, so that the arrays grow
    // once.
    let mut originals: Vec<u32> = Vec::new();
    // Per vertex, copies included: the triangle whose facing it takes (its normal is
    // recomputed when compared: a copy has its original's position, so it is the same),
    // and the vertex's next copy; NONE for none.
    let mut facing = vec![NONE; vertex_count];
    let mut next_copy = vec![NONE; vertex_count];
    let positions = &out.positions[base..];
    let unit_normal = |tri: [u32; 3], originals: &[u32]| {
        let [a, b, c] = tri.map(|i| {
            let i = i as usize;
            let original = i
                .checked_sub(vertex_count)
                .map_or(i, |k| originals[k] as usize);
            positions[original]
        });
        (b - a).cross(c - a).normalize_or_zero()
    };
    for t in 0..triangles.len() {
        let n = unit_normal(triangles[t], &originals);
        if n == DVec3::ZERO {
            continue; // degenerate or non-finite: `finish` drops it
        }
        for corner in 0..3 {
            let original = triangles[t][corner] as usize;
            if facing[original] == NONE {
                facing[original] = t as u32;
                continue;
            }
            // The original, then its copies in the order they were made.
            let mut at = original;
            loop {
                let m = unit_normal(triangles[facing[at] as usize], &originals);
                if m.dot(n) > SAME_FACING {
                    break;
                }
                if next_copy[at] == NONE {
                    let copy = vertex_count + originals.len();
                    originals.push(original as u32);
                    facing.push(t as u32);
                    next_copy.push(NONE);
                    next_copy[at] = copy as u32;
                    at = copy;
                    break;
                }
                at = next_copy[at] as usize;
            }
            triangles[t][corner] = at as u32;
        }
    }
    drop((facing, next_copy));
    let total = out.positions.len() + originals.len();
    reserve_for(&mut out.positions, total);
    for &v in &originals {
        out.positions.push(out.positions[base + v as usize]);
    }
    if !out.normals.is_empty() {
        reserve_for(&mut out.normals, total);
        out.normals.resize(out.positions.len(), Vec3::ZERO);
    }
    if !out.texcoords.is_empty() {
        reserve_for(&mut out.texcoords, total);
        for &v in &originals {
            out.texcoords.push(out.texcoords[base + v as usize]);
        }
    }
    if !out.colors.is_empty() {
        reserve_for(&mut out.colors, total);
        for &v in &originals {
            out.colors.push(out.colors[base + v as usize]);
        }
    }
}

/// Room for `total` values, growing by at least an eighth rather than Vec's doubling:
/// these arrays are the loader's largest, and their spare room counts at its peak.
fn reserve_for<T>(values: &mut Vec<T>, total: usize) {
    if values.capacity() < total {
        let len = values.len();
        values.reserve_exact((total - len).max(len / 8));
    }
}

/// Triangles of a primitive by the glTF 2.0 rules for each topology.
fn assemble_triangles(mode: Mode, v: &[u32]) -> Vec<[u32; 3]> {
    match mode {
        Mode::Triangles => v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        Mode::TriangleStrip => (0..v.len().saturating_sub(2))
            .map(|i| {
                if i % 2 == 0 {
                    [v[i], v[i + 1], v[i + 2]]
                } else {
                    [v[i], v[i + 2], v[i + 1]]
                }
            })
            .collect(),
        Mode::TriangleFan => (0..v.len().saturating_sub(2))
            .map(|i| [v[i + 1], v[i + 2], v[0]])
            .collect(),
        _ => Vec::new(),
    }
}

/// A gathered mesh with its bad triangles dropped and its vertices compacted, still in
/// f64 in the frame it was gathered in.
struct Compact {
    positions: Vec<DVec3>,
    /// As in [`Gathered`]: zero where the file gave none usable; empty when it gave none.
    normals: Vec<Vec3>,
    texcoords: Vec<[Vec2; 2]>,
    colors: Vec<Vec4>,
    triangles: Vec<[u32; 3]>,
    triangle_materials: Vec<u32>,
}

/// Drops bad triangles and renumbers the vertices in order of first use by the rest,
/// dropping the unused: all in place, so that no array is held twice.
fn compact(gathered: Gathered, report: &mut LoadReport) -> Compact {
    let Gathered {
        mut positions,
        mut normals,
        mut texcoords,
        mut colors,
        mut triangles,
        mut triangle_materials,
    } = gathered;
    // Vertices after the last primitive with the attribute have the default too.
    if !normals.is_empty() {
        normals.resize(positions.len(), Vec3::ZERO);
    }
    if !texcoords.is_empty() {
        texcoords.resize(positions.len(), [Vec2::ZERO; 2]);
    }
    if !colors.is_empty() {
        colors.resize(positions.len(), Vec4::ONE);
    }
    let mut kept = 0;
    for t in 0..triangles.len() {
        let tri = triangles[t];
        let [a, b, c] = tri.map(|i| positions[i as usize]);
        if !(a.is_finite() && b.is_finite() && c.is_finite()) {
            report.non_finite_triangles += 1;
            continue;
        }
        let longest = (b - a)
            .length_squared()
            .max((c - a).length_squared())
            .max((c - b).length_squared());
        let twice_area = (b - a).cross(c - a).length();
        // Below this the triangle's height is under ~1e-7 of its longest edge: no f32 ray
        // test can tell its plane, and its normal is noise.
        if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] || twice_area <= 1e-7 * longest
        {
            report.degenerate_triangles += 1;
            continue;
        }
        triangles[kept] = tri;
        triangle_materials[kept] = triangle_materials[t];
        kept += 1;
    }
    triangles.truncate(kept);
    triangle_materials.truncate(kept);

    // Each vertex's new index: used ones in order of first use, then the unused.
    let mut remap = vec![u32::MAX; positions.len()];
    let mut used = 0;
    for i in triangles.iter_mut().flatten() {
        let new = &mut remap[*i as usize];
        if *new == u32::MAX {
            *new = used;
            used += 1;
        }
        *i = *new;
    }
    for (unused, new) in (used..).zip(remap.iter_mut().filter(|new| **new == u32::MAX)) {
        *new = unused;
    }
    // Applied as a permutation, cycle by cycle: each swap puts one vertex in its place.
    for i in 0..remap.len() {
        while remap[i] as usize != i {
            let j = remap[i] as usize;
            positions.swap(i, j);
            if !normals.is_empty() {
                normals.swap(i, j);
            }
            if !texcoords.is_empty() {
                texcoords.swap(i, j);
            }
            if !colors.is_empty() {
                colors.swap(i, j);
            }
            remap.swap(i, j);
        }
    }
    let used = used as usize;
    positions.truncate(used);
    normals.truncate(used);
    texcoords.truncate(used);
    colors.truncate(used);
    // These go into the scene as they are.
    texcoords.shrink_to_fit();
    colors.shrink_to_fit();
    triangles.shrink_to_fit();
    triangle_materials.shrink_to_fit();
    Compact {
        positions,
        normals,
        texcoords,
        colors,
        triangles,
        triangle_materials,
    }
}

/// A compacted mesh's positions relative to `offset` in f32, and a unit normal for every
/// vertex: the file's, or the area-weighted geometric normal where it gave none usable.
/// Each f64 array is dropped as its f32 replacement is made.
fn to_f32(
    positions: Vec<DVec3>,
    normals: Vec<Vec3>,
    triangles: &[[u32; 3]],
    offset: DVec3,
    report: &mut LoadReport,
) -> (Vec<Vec3>, Vec<Vec3>) {
    let positions: Vec<Vec3> = positions
        .into_iter()
        .map(|p| (p - offset).as_vec3())
        .collect();
    let mut shading = vec![Vec3::ZERO; positions.len()];
    for tri in triangles {
        let [a, b, c] = tri.map(|i| positions[i as usize]);
        let weighted = (b - a).cross(c - a);
        for &i in tri {
            shading[i as usize] += weighted;
        }
    }
    for (i, n) in shading.iter_mut().enumerate() {
        match normals.get(i) {
            Some(&file) if file != Vec3::ZERO => *n = file,
            _ => {
                report.replaced_normals += 1;
                *n = n.normalize_or(Vec3::Y);
            }
        }
    }
    (positions, shading)
}

/// A mesh that several nodes place, gathered once in its own frame, with the world
/// matrices of its nodes.
struct Placed {
    name: String,
    mesh: Gathered,
    worlds: Vec<DMat4>,
}

/// Drops bad triangles, compacts the vertices, chooses the frame (the centre of all
/// geometry's world bounds, instances included) and converts to f32.
fn finish(
    path: &Path,
    gathered: Gathered,
    placed: Vec<Placed>,
    materials: Vec<Material>,
    lights: Vec<(Light, DMat4)>,
    mut cameras: Vec<(Camera, DMat4)>,
    mut report: LoadReport,
) -> Scene {
    let world = compact(gathered, &mut report);
    let placed: Vec<(String, Compact, Vec<DMat4>)> = placed
        .into_iter()
        .map(|p| (p.name, compact(p.mesh, &mut report), p.worlds))
        .filter(|(_, mesh, _)| !mesh.triangles.is_empty())
        .collect();
    let mut low = DVec3::splat(f64::INFINITY);
    let mut high = DVec3::splat(f64::NEG_INFINITY);
    for &p in &world.positions {
        (low, high) = (low.min(p), high.max(p));
    }
    for (_, mesh, worlds) in &placed {
        for matrix in worlds {
            for &p in &mesh.positions {
                let q = matrix.transform_point3(p);
                (low, high) = (low.min(q), high.max(q));
            }
        }
    }
    let origin = if low.x <= high.x {
        0.5 * (low + high)
    } else {
        DVec3::ZERO
    };
    let Compact {
        positions,
        normals,
        texcoords,
        colors,
        triangles,
        triangle_materials,
    } = world;
    let (positions, normals) = to_f32(positions, normals, &triangles, origin, &mut report);
    let to_frame = DMat4::from_translation(-origin);
    let instanced: Vec<InstancedMesh> = placed
        .into_iter()
        .map(|(name, mesh, worlds)| {
            let (positions, normals) = to_f32(
                mesh.positions,
                mesh.normals,
                &mesh.triangles,
                DVec3::ZERO,
                &mut report,
            );
            InstancedMesh {
                name,
                positions,
                normals,
                texcoords: mesh.texcoords,
                colors: mesh.colors,
                triangles: mesh.triangles,
                triangle_materials: mesh.triangle_materials,
                transforms: worlds
                    .iter()
                    .map(|w| Affine3A::from_mat4((to_frame * *w).as_mat4()))
                    .collect(),
            }
        })
        .collect();

    let lights = lights
        .into_iter()
        .map(|(mut light, world)| {
            light.position = (world.w_axis.truncate() - origin).as_vec3();
            light
        })
        .collect();
    // In the file's camera order (nodes are visited depth first from a stack), so that a
    // camera's index is the one glTF gives it.
    cameras.sort_by_key(|(camera, _): &(Camera, DMat4)| camera.index);
    let cameras = cameras
        .into_iter()
        .map(|(mut camera, world)| {
            camera.position = (world.w_axis.truncate() - origin).as_vec3();
            camera
        })
        .collect();
    let mut bounds = Aabb::from_points(&positions);
    for mesh in &instanced {
        for t in &mesh.transforms {
            for &p in &mesh.positions {
                bounds = bounds.grown(t.transform_point3(p));
            }
        }
    }
    Scene {
        source: path.to_path_buf(),
        origin,
        positions,
        normals,
        triangles,
        texcoords,
        colors,
        triangle_materials,
        materials,
        instanced,
        textures: Vec::new(),
        lights,
        sky: None,
        cameras,
        bounds,
        report,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strips_and_fans_follow_the_gltf_rules() {
        let v = [10, 11, 12, 13, 14];
        assert_eq!(
            assemble_triangles(Mode::TriangleStrip, &v),
            vec![[10, 11, 12], [11, 13, 12], [12, 13, 14]]
        );
        assert_eq!(
            assemble_triangles(Mode::TriangleFan, &v),
            vec![[11, 12, 10], [12, 13, 10], [13, 14, 10]]
        );
        assert_eq!(assemble_triangles(Mode::Triangles, &v), vec![[10, 11, 12]]);
    }
}
