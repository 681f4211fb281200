//! Textures of the scene model and the surface values looked up through them: decoded
//! images (PNG, JPEG), how a material refers to one (texture coordinate set, sampler wrap
//! and filter, `KHR_texture_transform`), and, per surface point, the albedo
//! (baseColorTexture × baseColorFactor × COLOR_0), the emitted radiance (emissiveTexture ×
//! emissiveFactor × strength) and the coverage that alpha modes make of the base colour's
//! alpha.
//!
//! Colour texels stay 8-bit sRGB as the file stores them (4 bytes a texel) and are decoded
//! to linear through a table at lookup, so that bilinear filtering blends linear values.
//! Nothing here decodes files or knows of Embree: the loader hands in decoded pixels.

use super::{AlphaMode, Scene};
use glam::{Vec2, Vec3, Vec4};
use std::sync::OnceLock;

/// A decoded image: 8-bit RGBA texels, rows from the top (glTF's UV origin is the image's
/// top-left corner).
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    /// What the file calls it (image name or URI), for messages.
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub texels: Vec<[u8; 4]>,
}

/// How texture coordinates outside [0, 1] map onto the image (glTF sampler wrap modes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Wrap {
    #[default]
    Repeat,
    ClampToEdge,
    MirroredRepeat,
}

/// `KHR_texture_transform` as the 2 × 3 affine map `uv' = T · R · S · uv` the extension
/// defines (rotation counter-clockwise of the UVs, i.e. of the image clockwise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UvTransform {
    /// Rows of the map: `u' = m[0]·u + m[1]·v + m[2]`, `v' = m[3]·u + m[4]·v + m[5]`.
    pub m: [f32; 6],
}

impl UvTransform {
    pub fn new(offset: [f32; 2], rotation: f32, scale: [f32; 2]) -> UvTransform {
        let (s, c) = rotation.sin_cos();
        UvTransform {
            m: [
                c * scale[0],
                s * scale[1],
                offset[0],
                -s * scale[0],
                c * scale[1],
                offset[1],
            ],
        }
    }

    pub fn apply(&self, uv: Vec2) -> Vec2 {
        let m = &self.m;
        Vec2::new(
            m[0] * uv.x + m[1] * uv.y + m[2],
            m[3] * uv.x + m[4] * uv.y + m[5],
        )
    }
}

/// A material's use of a texture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TextureRef {
    /// Index into `Scene::textures`.
    pub texture: u32,
    /// Texture coordinate set (0 or 1; `KHR_texture_transform` may override it).
    pub texcoord: u8,
    /// Wrap along u (S) and v (T).
    pub wrap: [Wrap; 2],
    /// Nearest-texel lookup (sampler magFilter NEAREST); bilinear otherwise.
    pub nearest: bool,
    pub transform: Option<UvTransform>,
}

/// sRGB-encoded byte → linear value (IEC 61966-2-1).
fn srgb_table() -> &'static [f32; 256] {
    static TABLE: OnceLock<[f32; 256]> = OnceLock::new();
    TABLE.get_or_init(|| {
        std::array::from_fn(|i| {
            let c = i as f32 / 255.0;
            if c <= 0.04045 {
                c / 12.92
            } else {
                ((c + 0.055) / 1.055).powf(2.4)
            }
        })
    })
}

fn wrap_index(i: i64, size: u32, wrap: Wrap) -> usize {
    let n = i64::from(size);
    let j = match wrap {
        Wrap::Repeat => i.rem_euclid(n),
        Wrap::ClampToEdge => i.clamp(0, n - 1),
        Wrap::MirroredRepeat => {
            let period = i.rem_euclid(2 * n);
            if period < n {
                period
            } else {
                2 * n - 1 - period
            }
        }
    };
    j as usize
}

impl Texture {
    /// A texel as linear RGB (decoded from sRGB) and linear alpha.
    fn linear(&self, x: usize, y: usize) -> Vec4 {
        let [r, g, b, a] = self.texels[y * self.width as usize + x];
        let table = srgb_table();
        Vec4::new(
            table[r as usize],
            table[g as usize],
            table[b as usize],
            f32::from(a) / 255.0,
        )
    }

    /// Linear RGBA at texture coordinates `uv` (texel centres at half-integers, as in
    /// OpenGL), bilinear unless `nearest`.
    pub fn sample(&self, uv: Vec2, wrap: [Wrap; 2], nearest: bool) -> Vec4 {
        if self.texels.is_empty() {
            return Vec4::ONE;
        }
        // Fold huge coordinates into range first, so that f32 → i64 stays exact.
        let fold = |t: f32, wrap: Wrap| match wrap {
            Wrap::Repeat => t.rem_euclid(1.0),
            Wrap::MirroredRepeat => t.rem_euclid(2.0),
            Wrap::ClampToEdge => t.clamp(-1.0, 2.0),
        };
        let x = fold(uv.x, wrap[0]) * self.width as f32 - 0.5;
        let y = fold(uv.y, wrap[1]) * self.height as f32 - 0.5;
        if !(x.is_finite() && y.is_finite()) {
            return self.linear(0, 0);
        }
        if nearest {
            let xi = wrap_index((x + 0.5).floor() as i64, self.width, wrap[0]);
            let yi = wrap_index((y + 0.5).floor() as i64, self.height, wrap[1]);
            return self.linear(xi, yi);
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let xs = [
            wrap_index(x0, self.width, wrap[0]),
            wrap_index(x0 + 1, self.width, wrap[0]),
        ];
        let ys = [
            wrap_index(y0, self.height, wrap[1]),
            wrap_index(y0 + 1, self.height, wrap[1]),
        ];
        let top = self
            .linear(xs[0], ys[0])
            .lerp(self.linear(xs[1], ys[0]), fx);
        let bottom = self
            .linear(xs[0], ys[1])
            .lerp(self.linear(xs[1], ys[1]), fx);
        top.lerp(bottom, fy)
    }

    /// Mean linear RGBA over all texels (for estimates that need one value, such as the
    /// expected path length; never for transport).
    pub fn mean(&self) -> Vec4 {
        if self.texels.is_empty() {
            return Vec4::ONE;
        }
        let mut sum = glam::DVec4::ZERO;
        for y in 0..self.height as usize {
            for x in 0..self.width as usize {
                sum += self.linear(x, y).as_dvec4();
            }
        }
        (sum / self.texels.len() as f64).as_vec4()
    }

    /// A digest of the pixels, for the scene's content hash.
    pub fn digest(&self) -> u64 {
        let mut h = xxhash_rust::xxh3::Xxh3::new();
        h.update(&self.width.to_le_bytes());
        h.update(&self.height.to_le_bytes());
        for t in &self.texels {
            h.update(t);
        }
        h.digest()
    }
}

impl Scene {
    /// Texture coordinates of set `set` at barycentric (`u`, `v`) of a triangle (weights of
    /// its second and third vertex, as Embree reports them).
    fn texcoord_at(&self, triangle: u32, set: u8, u: f32, v: f32) -> Vec2 {
        let at = self.locate(triangle);
        if at.mesh.texcoords.is_empty() {
            return Vec2::ZERO;
        }
        let [a, b, c] = at.mesh.triangles[at.primitive]
            .map(|i| at.mesh.texcoords[i as usize][usize::from(set.min(1))]);
        a * (1.0 - u - v) + b * u + c * v
    }

    fn lookup(&self, texture: &TextureRef, triangle: u32, u: f32, v: f32) -> Vec4 {
        let uv = self.texcoord_at(triangle, texture.texcoord, u, v);
        let uv = texture.transform.map_or(uv, |t| t.apply(uv));
        self.textures[texture.texture as usize].sample(uv, texture.wrap, texture.nearest)
    }

    fn vertex_colour_at(&self, triangle: u32, u: f32, v: f32) -> Vec4 {
        let at = self.locate(triangle);
        if at.mesh.colors.is_empty() {
            return Vec4::ONE;
        }
        let [a, b, c] = at.mesh.triangles[at.primitive].map(|i| at.mesh.colors[i as usize]);
        a * (1.0 - u - v) + b * u + c * v
    }

    /// Base colour (linear RGBA) at barycentric (`u`, `v`) of a triangle: factor × texture
    /// × COLOR_0.
    fn base_colour_at(&self, triangle: u32, u: f32, v: f32) -> Vec4 {
        let material = self.material_of(triangle);
        let mut colour = material.albedo.extend(material.opacity);
        if let Some(texture) = &material.base_color_texture {
            colour *= self.lookup(texture, triangle, u, v);
        }
        colour * self.vertex_colour_at(triangle, u, v)
    }

    /// Diffuse albedo at barycentric (`u`, `v`) of a triangle, each channel in [0, 1].
    #[inline]
    pub fn albedo_at(&self, triangle: u32, u: f32, v: f32) -> Vec3 {
        let material = self.material_of(triangle);
        if material.base_color_texture.is_none()
            && self.colors.is_empty()
            && self.instanced.iter().all(|m| m.colors.is_empty())
        {
            return material.albedo;
        }
        self.base_colour_at(triangle, u, v)
            .truncate()
            .clamp(Vec3::ZERO, Vec3::ONE)
    }

    /// Emitted radiance (W/(m²·sr), RGB) at barycentric (`u`, `v`) of a triangle.
    #[inline]
    pub fn emission_at(&self, triangle: u32, u: f32, v: f32) -> Vec3 {
        let material = self.material_of(triangle);
        match &material.emissive_texture {
            None => material.emission,
            Some(texture) => material.emission * self.lookup(texture, triangle, u, v).truncate(),
        }
    }

    /// Whether any triangle's material covers partly (BLEND), so that whether a ray passes
    /// is random and a shadow ray's answer must be averaged.
    pub fn has_partial_coverage(&self) -> bool {
        self.uses_material(|m| m.alpha_mode == AlphaMode::Blend)
    }

    fn uses_material(&self, test: impl Fn(&super::Material) -> bool) -> bool {
        let mut used = vec![false; self.materials.len()];
        let instanced = self.instanced.iter().flat_map(|m| &m.triangle_materials);
        for &m in self.triangle_materials.iter().chain(instanced) {
            used[m as usize] = true;
        }
        self.materials
            .iter()
            .zip(used)
            .any(|(m, used)| used && test(m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checker() -> Texture {
        // 2 × 2: black, white / white, black (sRGB 0 and 255 are linear 0 and 1).
        Texture {
            name: "checker".into(),
            width: 2,
            height: 2,
            texels: vec![[0, 0, 0, 255], [255; 4], [255; 4], [0, 0, 0, 0]],
        }
    }

    #[test]
    fn srgb_decoding_matches_the_standard_at_hand_computed_values() {
        let t = srgb_table();
        assert_eq!(t[0], 0.0);
        assert!((t[255] - 1.0).abs() < 1e-6);
        // 188/255 = 0.737 → ((0.737 + 0.055)/1.055)^2.4 = 0.5029.
        assert!((t[188] - 0.5029).abs() < 1e-3, "{}", t[188]);
        // Below the knee: 10/255/12.92 = 0.003035.
        assert!((t[10] - 0.003035).abs() < 1e-5);
    }

    #[test]
    fn bilinear_lookup_blends_texel_centres_and_wraps() {
        let t = checker();
        let w = [Wrap::Repeat; 2];
        // Texel centres.
        assert_eq!(t.sample(Vec2::new(0.25, 0.25), w, false).x, 0.0);
        assert_eq!(t.sample(Vec2::new(0.75, 0.25), w, false).x, 1.0);
        // Halfway between all four centres: the mean.
        let mid = t.sample(Vec2::new(0.5, 0.5), w, false);
        assert!((mid.x - 0.5).abs() < 1e-6 && (mid.w - 0.75).abs() < 1e-6);
        // Repeat: one period on is the same point.
        assert_eq!(
            t.sample(Vec2::new(1.25, -0.75), w, false),
            t.sample(Vec2::new(0.25, 0.25), w, false)
        );
        // Clamp: far outside reads the edge texel.
        let c = [Wrap::ClampToEdge; 2];
        assert_eq!(t.sample(Vec2::new(-5.0, 0.25), c, false).x, 0.0);
        assert_eq!(t.sample(Vec2::new(9.0, 0.25), c, false).x, 1.0);
        // Mirrored: u = 1.25 mirrors to 0.75.
        let m = [Wrap::MirroredRepeat; 2];
        assert_eq!(t.sample(Vec2::new(1.25, 0.25), m, false).x, 1.0);
        // Nearest: a point just inside the second texel reads it whole.
        assert_eq!(t.sample(Vec2::new(0.51, 0.1), w, true).x, 1.0);
    }

    #[test]
    fn texture_transform_follows_the_extension() {
        // Rotation by 90°: (u, v) → (v, −u) before the offset, per the extension's matrix.
        let t = UvTransform::new([0.5, 0.0], std::f32::consts::FRAC_PI_2, [2.0, 1.0]);
        let out = t.apply(Vec2::new(1.0, 0.0));
        assert!((out - Vec2::new(0.5, -2.0)).length() < 1e-6, "{out}");
        let out = t.apply(Vec2::new(0.0, 1.0));
        assert!((out - Vec2::new(1.5, 0.0)).length() < 1e-6, "{out}");
    }
}
