//! The scene model: what light transport needs of a glTF 2.0 file, and nothing more.
//!
//! World-space triangles with shading normals, a Lambertian material per triangle
//! (diffuse albedo, emitted radiance), `KHR_lights_punctual` lights, cameras and bounds.
//! Geometry is stored in f32 relative to the centre of the scene's bounds (`origin`, kept
//! in f64), so a scene far from the world origin keeps its precision. Units follow
//! DESIGN.md: metres; point and spot intensity in W/sr, directional in W/m², emission as
//! radiance in W/(m²·sr), all linear RGB. This module reads files and builds the model; it
//! knows nothing of Embree, photons or discs.

mod accessor;
mod buffers;
mod extensions;
mod load;
mod meshopt;
mod refine;

pub use load::{load, load_bytes, LoadOptions};

use crate::geom::Aabb;
use glam::{DVec3, Vec2, Vec3, Vec4};
use std::f32::consts::PI;
use std::fmt;
use std::path::PathBuf;

/// A diffuse (Lambertian) material.
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    pub name: String,
    /// Diffuse reflectance per channel, in [0, 1] (glTF `baseColorFactor`).
    pub albedo: Vec3,
    /// Emitted radiance, W/(m²·sr) (`emissiveFactor` × `KHR_materials_emissive_strength`).
    pub emission: Vec3,
    /// Whether both faces emit (glTF `doubleSided`); every face reflects either way.
    pub double_sided: bool,
}

impl Material {
    pub fn is_emissive(&self) -> bool {
        self.emission.max_element() > 0.0
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LightKind {
    Point,
    /// Cone half-angles in radians; the falloff between them is KHR_lights_punctual's.
    Spot {
        inner_cone: f32,
        outer_cone: f32,
    },
    Directional,
}

/// A `KHR_lights_punctual` light, in the scene's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Light {
    pub name: String,
    pub kind: LightKind,
    /// Position (ignored for directional lights).
    pub position: Vec3,
    /// Unit direction the light travels along (spot axis, directional rays; the node's -Z).
    pub direction: Vec3,
    /// colour × intensity: W/sr for point and spot, W/m² for directional.
    pub intensity: Vec3,
}

impl Light {
    /// Spot falloff at cosθ from the axis, as KHR_lights_punctual defines it:
    /// clamp((cosθ − cos outer)/(cos inner − cos outer), 0, 1)². 1 for point lights.
    pub fn angular_falloff(&self, cos_theta: f32) -> f32 {
        match self.kind {
            LightKind::Spot {
                inner_cone,
                outer_cone,
            } => {
                let (cos_outer, ramp) = spot_ramp(inner_cone, outer_cone);
                let a = ((cos_theta - cos_outer) / ramp).clamp(0.0, 1.0);
                a * a
            }
            _ => 1.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Projection {
    /// Vertical field of view in radians; aspect ratio (width/height) when the file gives it.
    Perspective { yfov: f32, aspect: Option<f32> },
    /// Half extents of the view volume.
    Orthographic { xmag: f32, ymag: f32 },
}

/// A glTF camera placed by its node, in the scene's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Index in the file's `cameras` (a camera placed by two nodes appears twice).
    pub index: usize,
    pub name: String,
    pub position: Vec3,
    /// Unit view direction (the node's -Z) and up (the node's +Y).
    pub forward: Vec3,
    pub up: Vec3,
    pub projection: Projection,
}

/// What the loader dropped or ignored, so that nothing is silently used or lost.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LoadReport {
    /// Triangles with zero (or numerically zero) area, or repeated vertex indices.
    pub degenerate_triangles: usize,
    /// Triangles with a non-finite vertex position.
    pub non_finite_triangles: usize,
    /// Shading normals that were missing, zero or non-finite at a kept vertex and were
    /// replaced by the area-weighted geometric normal.
    pub replaced_normals: usize,
    /// Non-finite material, light or camera values that were replaced or dropped.
    pub non_finite_values: usize,
    /// Primitives in modes other than triangles, strips and fans (points, lines).
    pub non_triangle_primitives: usize,
    /// Materials whose base colour or emissive textures were ignored (factors used).
    pub ignored_textures: usize,
    /// Lights dropped: zero intensity or invalid parameters.
    pub dropped_lights: usize,
    /// Point and spot lights whose `range` cut-off was ignored (transport is physical).
    pub ignored_light_ranges: usize,
    /// Non-finite texture coordinates (replaced by 0) and vertex colours (replaced by
    /// white), one per vertex and attribute.
    pub replaced_vertex_values: usize,
    /// Extensions the file uses (optionally) that detp does not read, in the file's order.
    pub ignored_extensions: Vec<String>,
}

/// A scene ready for light transport.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The file it came from (for messages).
    pub source: PathBuf,
    /// World position of this scene's frame origin: the centre of the world bounds.
    pub origin: DVec3,
    /// Vertex positions relative to `origin`.
    pub positions: Vec<Vec3>,
    /// Unit shading normal per vertex.
    pub normals: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    /// Texture coordinates per vertex, sets 0 and 1 (`TEXCOORD_0`, `TEXCOORD_1`; zero where
    /// a primitive lacks the set). Empty when no primitive has any.
    pub texcoords: Vec<[Vec2; 2]>,
    /// Vertex colour per vertex (`COLOR_0`, linear RGBA; white where a primitive has none).
    /// Empty when no primitive has one.
    pub colors: Vec<Vec4>,
    /// Index into `materials` per triangle.
    pub triangle_materials: Vec<u32>,
    pub materials: Vec<Material>,
    pub lights: Vec<Light>,
    pub cameras: Vec<Camera>,
    /// Bounds of the positions, in the scene's frame.
    pub bounds: Aabb,
    pub report: LoadReport,
}

impl Scene {
    /// Radius of the sphere circumscribing the bounds (the sphere cache's outermost
    /// sphere, paper §2.2; also the disc a directional light emits from).
    pub fn bounding_radius(&self) -> f32 {
        0.5 * self.bounds.diagonal()
    }

    /// Characteristic length of the scene: the bounds' diagonal (1 for an empty scene, so
    /// that scale-relative tolerances stay finite).
    pub fn extent(&self) -> f32 {
        let d = self.bounds.diagonal();
        if d > 0.0 {
            d
        } else {
            1.0
        }
    }

    pub fn material_of(&self, triangle: u32) -> &Material {
        &self.materials[self.triangle_materials[triangle as usize] as usize]
    }

    pub fn triangle_vertices(&self, triangle: u32) -> [Vec3; 3] {
        self.triangles[triangle as usize].map(|i| self.positions[i as usize])
    }

    /// Area and unit geometric normal (from the winding) of a triangle.
    pub fn triangle_area_normal(&self, triangle: u32) -> (f32, Vec3) {
        let [a, b, c] = self.triangle_vertices(triangle);
        let cross = (b - a).cross(c - a);
        let length = cross.length();
        (0.5 * length, cross / length)
    }

    /// The shading normal at barycentric `weights` (of v0, v1, v2) of a triangle: its
    /// vertex normals interpolated and normalised, the geometric normal where they cancel.
    pub fn shading_normal(&self, triangle: u32, weights: Vec3) -> Vec3 {
        let [a, b, c] = self.triangles[triangle as usize].map(|v| self.normals[v as usize]);
        (a * weights.x + b * weights.y + c * weights.z)
            .normalize_or(self.triangle_area_normal(triangle).1)
    }

    /// Radiant power (W, RGB) a punctual light emits. A directional light is taken to
    /// emit through the disc of radius `bounding_radius` facing it, which covers the scene.
    pub fn light_power(&self, light: &Light) -> Vec3 {
        match light.kind {
            LightKind::Point => 4.0 * PI * light.intensity,
            LightKind::Spot {
                inner_cone,
                outer_cone,
            } => light.intensity * spot_solid_angle(inner_cone, outer_cone),
            LightKind::Directional => {
                let r = self.bounding_radius();
                PI * r * r * light.intensity
            }
        }
    }

    /// Radiant power (W, RGB) of one triangle: π·Le·area per emitting face.
    pub fn triangle_emitted_power(&self, triangle: u32) -> Vec3 {
        let material = self.material_of(triangle);
        if !material.is_emissive() {
            return Vec3::ZERO;
        }
        let faces = if material.double_sided { 2.0 } else { 1.0 };
        faces * PI * self.triangle_area_normal(triangle).0 * material.emission
    }

    /// Total emitted power of all lights and emissive triangles (W, RGB).
    pub fn total_power(&self) -> Vec3 {
        let punctual: Vec3 = self.lights.iter().map(|l| self.light_power(l)).sum();
        let emissive: Vec3 = (0..self.triangles.len() as u32)
            .map(|t| self.triangle_emitted_power(t))
            .sum();
        punctual + emissive
    }

    /// A 64-bit digest of everything light transport reads (geometry, materials, lights,
    /// frame), so that a ray file can be checked against the scene it is used with.
    pub fn content_hash(&self) -> u64 {
        let mut h = xxhash_rust::xxh3::Xxh3::new();
        let floats = |h: &mut xxhash_rust::xxh3::Xxh3, v: &[f32]| {
            for x in v {
                h.update(&x.to_le_bytes());
            }
        };
        for c in self.origin.to_array() {
            h.update(&c.to_le_bytes());
        }
        for p in &self.positions {
            floats(&mut h, &p.to_array());
        }
        for t in &self.triangles {
            for i in t {
                h.update(&i.to_le_bytes());
            }
        }
        for m in &self.triangle_materials {
            h.update(&m.to_le_bytes());
        }
        for m in &self.materials {
            floats(&mut h, &m.albedo.to_array());
            floats(&mut h, &m.emission.to_array());
            h.update(&[m.double_sided as u8]);
        }
        for l in &self.lights {
            let (kind, a, b) = match l.kind {
                LightKind::Point => (0u8, 0.0, 0.0),
                LightKind::Spot {
                    inner_cone,
                    outer_cone,
                } => (1, inner_cone, outer_cone),
                LightKind::Directional => (2, 0.0, 0.0),
            };
            h.update(&[kind]);
            floats(&mut h, &[a, b]);
            floats(&mut h, &l.position.to_array());
            floats(&mut h, &l.direction.to_array());
            floats(&mut h, &l.intensity.to_array());
        }
        h.digest()
    }
}

/// `(cos outer, ramp)`: the spot's falloff rises from 0 at cos outer to 1 at cos outer +
/// ramp, ramp = cos inner − cos outer but at least 10⁻³ (KHR_lights_punctual's guard).
pub fn spot_ramp(inner_cone: f32, outer_cone: f32) -> (f32, f32) {
    let cos_outer = outer_cone.cos();
    (cos_outer, (inner_cone.cos() - cos_outer).max(1e-3))
}

/// ∫ falloff dω of a KHR_lights_punctual spot: 2π[(1 − cos inner) + ramp/3], the
/// quadratic ramp integrating to a third of the band between the cones.
pub fn spot_solid_angle(inner_cone: f32, outer_cone: f32) -> f32 {
    let (cos_outer, ramp) = spot_ramp(inner_cone, outer_cone);
    2.0 * PI * ((1.0 - cos_outer - ramp) + ramp / 3.0)
}

/// Why a scene could not be loaded. Every variant names the file.
#[derive(Debug)]
pub struct SceneError {
    pub path: PathBuf,
    pub problem: String,
}

impl SceneError {
    pub(crate) fn new(path: impl Into<PathBuf>, problem: impl Into<String>) -> SceneError {
        SceneError {
            path: path.into(),
            problem: problem.into(),
        }
    }
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.problem)
    }
}

impl std::error::Error for SceneError {}
