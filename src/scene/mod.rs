//! The scene model: what light transport needs of a glTF 2.0 file, and nothing more.
//!
//! World-space triangles with shading normals, a Lambertian material per triangle
//! (diffuse albedo, emitted radiance), `KHR_lights_punctual` lights, cameras and bounds,
//! and the light a caller may add to a scene that carries none: a sun (a directional
//! light, [`Scene::with_sun`]) and a uniform sky ([`Scene::with_sky`]).
//! Geometry is stored in f32 relative to the centre of the scene's bounds (`origin`, kept
//! in f64), so a scene far from the world origin keeps its precision. Units follow
//! DESIGN.md: metres; point and spot intensity in W/sr, directional in W/m², emission as
//! radiance in W/(m²·sr), all linear RGB. This module reads files and builds the model; it
//! knows nothing of Embree, photons or discs.

mod accessor;
mod buffers;
mod emissive;
mod extensions;
mod images;
mod instances;
mod load;
mod meshopt;
mod refine;
mod texture;

pub use emissive::CellGrid;
pub use instances::{InstancedMesh, Located, MeshView};
pub use load::{load, load_bytes, LoadOptions};
pub use texture::{Texture, TextureRef, UvTransform, Wrap};

use crate::geom::Aabb;
use glam::{DVec3, Vec2, Vec3, Vec4};
use std::f32::consts::PI;
use std::fmt;
use std::path::PathBuf;

/// How a material's base-colour alpha makes it let light through (glTF `alphaMode`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AlphaMode {
    /// Every ray stops (alpha ignored).
    Opaque,
    /// A ray passes where alpha < `cutoff` (`alphaCutoff`, default 0.5).
    Mask { cutoff: f32 },
    /// Alpha is coverage: a ray passes with probability 1 − alpha.
    Blend,
}

/// A diffuse (Lambertian) material.
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    pub name: String,
    /// Diffuse reflectance factor per channel, in [0, 1] (glTF `baseColorFactor` RGB); the
    /// albedo at a point is this × the base-colour texture × COLOR_0 ([`Scene::albedo_at`]).
    pub albedo: Vec3,
    /// `baseColorFactor` alpha, in [0, 1].
    pub opacity: f32,
    pub base_color_texture: Option<TextureRef>,
    /// Emitted radiance factor, W/(m²·sr) (`emissiveFactor` ×
    /// `KHR_materials_emissive_strength`); × the emissive texture where there is one.
    pub emission: Vec3,
    pub emissive_texture: Option<TextureRef>,
    pub alpha_mode: AlphaMode,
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

/// A uniform sky: the same radiance from every direction above the horizon (the XZ plane;
/// +Y is up, as in glTF), none from below. Its light enters the scene from outside its
/// bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sky {
    /// W/(m²·sr), RGB.
    pub radiance: Vec3,
}

impl Sky {
    /// The radiance arriving from unit direction `towards` (pointing at the sky).
    pub fn radiance_towards(&self, towards: Vec3) -> Vec3 {
        if towards.y > 0.0 {
            self.radiance
        } else {
            Vec3::ZERO
        }
    }
}

/// The name [`Scene::with_sun`] gives its light.
pub const SUN_NAME: &str = "sun (--sun)";

/// What to tell a user whose scene has no light: how to add one.
pub const NO_LIGHT_ADVICE: &str = "light it with --sun AZIMUTH,ELEVATION[,IRRADIANCE] \
     (a directional light: degrees, W/m²) or --sky RADIANCE (a uniform sky, W/(m²·sr))";

/// The unit direction from the scene towards a sun at `azimuth_degrees` (0 towards −Z,
/// glTF's forward; 90 towards +X) and `elevation_degrees` above the horizontal XZ plane.
pub fn sun_direction(azimuth_degrees: f32, elevation_degrees: f32) -> Vec3 {
    let (az, el) = (azimuth_degrees.to_radians(), elevation_degrees.to_radians());
    Vec3::new(az.sin() * el.cos(), el.sin(), -az.cos() * el.cos()).normalize()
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
    /// Meshes stored once and placed by several instances (their triangles follow the
    /// world mesh's in the id space; see `instances`).
    pub instanced: Vec<InstancedMesh>,
    /// Decoded images the materials refer to, each once however many materials use it.
    pub textures: Vec<Texture>,
    pub lights: Vec<Light>,
    /// A uniform sky around the scene, when the caller added one ([`Scene::with_sky`]).
    pub sky: Option<Sky>,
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

    #[inline]
    pub fn material_of(&self, triangle: u32) -> &Material {
        if (triangle as usize) < self.triangles.len() {
            return &self.materials[self.triangle_materials[triangle as usize] as usize];
        }
        &self.materials[self.locate(triangle).material() as usize]
    }

    /// A triangle's corners in the scene frame.
    #[inline]
    pub fn triangle_vertices(&self, triangle: u32) -> [Vec3; 3] {
        if (triangle as usize) < self.triangles.len() {
            return self.triangles[triangle as usize].map(|i| self.positions[i as usize]);
        }
        self.locate(triangle).vertices()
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
        let [a, b, c] = self.locate(triangle).normals();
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

    /// Radiant power (W, RGB) the sky sends into the sphere circumscribing the bounds:
    /// through the disc of radius R facing each direction ω of the upper hemisphere flows
    /// L·πR² per steradian, so 2π·πR²·L in all.
    pub fn sky_power(&self) -> Vec3 {
        self.sky.map_or(Vec3::ZERO, |sky| {
            let r = self.bounding_radius();
            2.0 * PI * PI * r * r * sky.radiance
        })
    }

    /// Whether anything emits: a light, an emissive surface or the sky.
    pub fn has_light(&self) -> bool {
        self.total_power().max_element() > 0.0
    }

    /// This scene with a sun added: a directional light named [`SUN_NAME`] at
    /// `azimuth_degrees` (0 towards −Z, increasing towards +X) and `elevation_degrees`
    /// above the horizontal plane, giving `irradiance` W/m² on a surface facing it. The
    /// caller validates the numbers (finite, elevation in (0, 90], irradiance > 0).
    pub fn with_sun(
        mut self,
        azimuth_degrees: f32,
        elevation_degrees: f32,
        irradiance: f32,
    ) -> Scene {
        self.lights.push(Light {
            name: SUN_NAME.to_string(),
            kind: LightKind::Directional,
            position: Vec3::ZERO,
            direction: -sun_direction(azimuth_degrees, elevation_degrees),
            intensity: Vec3::splat(irradiance),
        });
        self
    }

    /// This scene under a uniform sky of `radiance` W/(m²·sr) (grey) from every direction
    /// above the horizon; it replaces any sky it had.
    pub fn with_sky(mut self, radiance: f32) -> Scene {
        self.sky = Some(Sky {
            radiance: Vec3::splat(radiance),
        });
        self
    }

    /// Total emitted power of all lights, emissive triangles and the sky (W, RGB).
    pub fn total_power(&self) -> Vec3 {
        let punctual: Vec3 = self.lights.iter().map(|l| self.light_power(l)).sum();
        let emissive: Vec3 = self
            .emissive_triangles()
            .into_iter()
            .map(|t| self.triangle_emitted_power(t))
            .sum();
        punctual + emissive + self.sky_power()
    }

    /// A 64-bit digest of everything light transport reads (geometry, materials, lights,
    /// sky, frame), so that a ray file can be checked against the scene it is used with.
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
        let texture_ref = |h: &mut xxhash_rust::xxh3::Xxh3, t: &Option<TextureRef>| match t {
            None => h.update(&[0]),
            Some(t) => {
                h.update(&[1, t.texcoord, t.nearest as u8]);
                h.update(&t.texture.to_le_bytes());
                for w in t.wrap {
                    h.update(&[w as u8]);
                }
                if let Some(m) = t.transform {
                    floats(h, &m.m);
                }
            }
        };
        for m in &self.materials {
            floats(&mut h, &m.albedo.to_array());
            floats(&mut h, &[m.opacity]);
            floats(&mut h, &m.emission.to_array());
            h.update(&[m.double_sided as u8]);
            texture_ref(&mut h, &m.base_color_texture);
            texture_ref(&mut h, &m.emissive_texture);
            match m.alpha_mode {
                AlphaMode::Opaque => h.update(&[0]),
                AlphaMode::Mask { cutoff } => {
                    h.update(&[1]);
                    floats(&mut h, &[cutoff]);
                }
                AlphaMode::Blend => h.update(&[2]),
            }
        }
        for t in &self.textures {
            h.update(&t.digest().to_le_bytes());
        }
        for uv in &self.texcoords {
            floats(&mut h, &[uv[0].x, uv[0].y, uv[1].x, uv[1].y]);
        }
        for c in &self.colors {
            floats(&mut h, &c.to_array());
        }
        for m in &self.instanced {
            for p in &m.positions {
                floats(&mut h, &p.to_array());
            }
            for t in &m.triangles {
                for i in t {
                    h.update(&i.to_le_bytes());
                }
            }
            for i in &m.triangle_materials {
                h.update(&i.to_le_bytes());
            }
            for uv in &m.texcoords {
                floats(&mut h, &[uv[0].x, uv[0].y, uv[1].x, uv[1].y]);
            }
            for c in &m.colors {
                floats(&mut h, &c.to_array());
            }
            for t in &m.transforms {
                floats(&mut h, &t.to_cols_array());
            }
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
        if let Some(sky) = &self.sky {
            h.update(b"sky");
            floats(&mut h, &sky.radiance.to_array());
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
