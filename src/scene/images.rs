//! glTF materials to the scene model's [`Material`]s, with the images their base-colour and
//! emissive textures use decoded once each (PNG and JPEG, by the `image` crate) into
//! [`Texture`]s. Image bytes come from buffer views or from URIs resolved as buffers are
//! (files beside the scene, `data:` URIs, never the network).

use super::buffers::read_uri;
use super::{AlphaMode, LoadReport, Material, SceneError, Texture, TextureRef, UvTransform, Wrap};
use glam::Vec3;
use std::collections::HashMap;
use std::path::Path;

/// The materials of a document and the textures they use.
pub struct MaterialSet {
    pub materials: Vec<Material>,
    pub textures: Vec<Texture>,
}

fn finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Reads every material of `document`, decoding each image a used texture refers to once.
pub fn read_materials(
    path: &Path,
    document: &gltf::Document,
    buffers: &[Vec<u8>],
    allow_external_files: bool,
    report: &mut LoadReport,
) -> Result<MaterialSet, SceneError> {
    let mut decoder = Decoder {
        path,
        buffers,
        allow_external_files,
        by_image: HashMap::new(),
        textures: Vec::new(),
    };
    let mut materials = Vec::new();
    for m in document.materials() {
        materials.push(read_material(&m, &mut decoder, report)?);
    }
    Ok(MaterialSet {
        materials,
        textures: decoder.textures,
    })
}

struct Decoder<'a> {
    path: &'a Path,
    buffers: &'a [Vec<u8>],
    allow_external_files: bool,
    /// glTF image index → index in `textures`.
    by_image: HashMap<usize, u32>,
    textures: Vec<Texture>,
}

impl Decoder<'_> {
    fn reference(&mut self, info: &gltf::texture::Info) -> Result<TextureRef, SceneError> {
        let texture = info.texture();
        let image = texture.source();
        let index = match self.by_image.get(&image.index()) {
            Some(&i) => i,
            None => {
                let decoded = self.decode(&image)?;
                self.textures.push(decoded);
                let i = (self.textures.len() - 1) as u32;
                self.by_image.insert(image.index(), i);
                i
            }
        };
        let sampler = texture.sampler();
        let wrap = |mode: gltf::texture::WrappingMode| match mode {
            gltf::texture::WrappingMode::Repeat => Wrap::Repeat,
            gltf::texture::WrappingMode::ClampToEdge => Wrap::ClampToEdge,
            gltf::texture::WrappingMode::MirroredRepeat => Wrap::MirroredRepeat,
        };
        let transform = info.texture_transform();
        let texcoord = transform
            .as_ref()
            .and_then(|t| t.tex_coord())
            .unwrap_or(info.tex_coord());
        let transform = transform
            .map(|t| UvTransform::new(t.offset(), t.rotation(), t.scale()))
            .filter(|t| finite(&t.m));
        Ok(TextureRef {
            texture: index,
            texcoord: texcoord.min(1) as u8,
            wrap: [wrap(sampler.wrap_s()), wrap(sampler.wrap_t())],
            nearest: sampler.mag_filter() == Some(gltf::texture::MagFilter::Nearest),
            transform,
        })
    }

    fn decode(&self, image: &gltf::Image) -> Result<Texture, SceneError> {
        let name = image
            .name()
            .map(String::from)
            .or_else(|| match image.source() {
                gltf::image::Source::Uri { uri, .. } if !uri.starts_with("data:") => {
                    Some(uri.to_string())
                }
                _ => None,
            })
            .unwrap_or_else(|| format!("image {}", image.index()));
        let what = format!("image {} ('{name}')", image.index());
        let err = |problem: String| SceneError::new(self.path, format!("{what}: {problem}"));
        let bytes: std::borrow::Cow<[u8]> = match image.source() {
            gltf::image::Source::View { view, .. } => {
                let buffer = &self.buffers[view.buffer().index()];
                let end = view.offset().checked_add(view.length());
                match end {
                    Some(end) if end <= buffer.len() => {
                        std::borrow::Cow::Borrowed(&buffer[view.offset()..end])
                    }
                    _ => {
                        return Err(err(format!(
                            "buffer view {} runs past its buffer's {} bytes",
                            view.index(),
                            buffer.len()
                        )))
                    }
                }
            }
            gltf::image::Source::Uri { uri, .. } => {
                let folder = self.path.parent().unwrap_or(Path::new("."));
                std::borrow::Cow::Owned(
                    read_uri(folder, uri, 0, self.allow_external_files).map_err(err)?,
                )
            }
        };
        let format = image::guess_format(&bytes).map_err(|_| {
            err(
                "not a PNG or JPEG image (detp decodes those two; convert the texture, \
                 e.g. with `gltf-transform png in.glb out.glb`)"
                    .into(),
            )
        })?;
        if !matches!(format, image::ImageFormat::Png | image::ImageFormat::Jpeg) {
            return Err(err(format!(
                "{format:?} images are not decoded by detp (PNG and JPEG are); convert the \
                 texture, e.g. with `gltf-transform png in.glb out.glb`"
            )));
        }
        let decoded = image::load_from_memory_with_format(&bytes, format)
            .map_err(|e| err(format!("cannot decode ({e})")))?
            .to_rgba8();
        let (width, height) = decoded.dimensions();
        Ok(Texture {
            name,
            width,
            height,
            texels: decoded.pixels().map(|p| p.0).collect(),
        })
    }
}

fn read_material(
    m: &gltf::Material,
    decoder: &mut Decoder,
    report: &mut LoadReport,
) -> Result<Material, SceneError> {
    let pbr = m.pbr_metallic_roughness();
    let base = pbr.base_color_factor();
    let (albedo, opacity) = if finite(&base) {
        (
            Vec3::new(base[0], base[1], base[2]).clamp(Vec3::ZERO, Vec3::ONE),
            base[3].clamp(0.0, 1.0),
        )
    } else {
        report.non_finite_values += 1;
        (Vec3::ZERO, 1.0)
    };
    let strength = m.emissive_strength().unwrap_or(1.0);
    let factor = m.emissive_factor();
    let emission = if finite(&factor) && strength.is_finite() {
        (Vec3::from(factor) * strength).max(Vec3::ZERO)
    } else {
        report.non_finite_values += 1;
        Vec3::ZERO
    };
    let base_color_texture = pbr
        .base_color_texture()
        .map(|info| decoder.reference(&info))
        .transpose()?;
    // An emissive texture only matters where its factor emits.
    let emissive_texture = match m.emissive_texture() {
        Some(info) if emission.max_element() > 0.0 => Some(decoder.reference(&info)?),
        _ => None,
    };
    let alpha_mode = match m.alpha_mode() {
        gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
        gltf::material::AlphaMode::Mask => {
            let cutoff = m.alpha_cutoff().unwrap_or(0.5);
            if cutoff.is_finite() {
                AlphaMode::Mask { cutoff }
            } else {
                report.non_finite_values += 1;
                AlphaMode::Mask { cutoff: 0.5 }
            }
        }
        gltf::material::AlphaMode::Blend => AlphaMode::Blend,
    };
    Ok(Material {
        name: m.name().map_or_else(
            || format!("material {}", m.index().unwrap_or(0)),
            String::from,
        ),
        albedo,
        opacity,
        base_color_texture,
        emission,
        emissive_texture,
        alpha_mode,
        double_sided: m.double_sided(),
    })
}
