//! Rendered pictures as files: linear RGB radiance as OpenEXR (through the `exr` crate,
//! ZIP-compressed scan lines, f32 or f16), and a tone-mapped sRGB PNG preview. Both are
//! written atomically. Pixels come row by row from the top; this module computes none.

use glam::Vec3;
use std::io::Cursor;
use std::path::Path;

/// Sample type of the EXR channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Precision {
    Float,
    Half,
}

/// Writes `pixels` (`width × height`, linear radiance W/(m²·sr)) as an RGB EXR.
pub fn write_exr(
    path: &Path,
    width: u32,
    height: u32,
    pixels: &[Vec3],
    precision: Precision,
    comment: &str,
) -> std::io::Result<()> {
    use exr::prelude::*;
    let (w, h) = (width as usize, height as usize);
    assert_eq!(pixels.len(), w * h, "one value per pixel");
    let encoding = Encoding {
        compression: Compression::ZIP16,
        blocks: Blocks::ScanLines,
        line_order: LineOrder::Increasing,
    };
    let mut attributes = LayerAttributes::named("");
    attributes.comments = Some(Text::from(comment));
    attributes.software_name = Some(Text::from(concat!("detp ", env!("CARGO_PKG_VERSION"))));
    let at = |p: Vec2<usize>| pixels[p.y() * w + p.x()];
    let mut bytes = Cursor::new(Vec::new());
    let written = match precision {
        Precision::Float => Image::from_layer(Layer::new(
            (w, h),
            attributes,
            encoding,
            SpecificChannels::rgb(|p: Vec2<usize>| {
                let c = at(p);
                (c.x, c.y, c.z)
            }),
        ))
        .write()
        .non_parallel()
        .to_buffered(&mut bytes),
        Precision::Half => Image::from_layer(Layer::new(
            (w, h),
            attributes,
            encoding,
            SpecificChannels::rgb(|p: Vec2<usize>| {
                let c = at(p);
                (f16::from_f32(c.x), f16::from_f32(c.y), f16::from_f32(c.z))
            }),
        ))
        .write()
        .non_parallel()
        .to_buffered(&mut bytes),
    };
    written.map_err(std::io::Error::other)?;
    crate::atomic::write_bytes(path, bytes.get_ref())
}

/// Luminance of linear Rec. 709 RGB.
pub fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

/// The preview's automatic exposure: Reinhard's key, mapping the log-average luminance
/// of the lit pixels to 0.18. 1 when no pixel is lit.
pub fn auto_exposure(pixels: &[Vec3]) -> f32 {
    let logs: Vec<f64> = pixels
        .iter()
        .map(|&c| luminance(c))
        .filter(|&l| l > 0.0 && l.is_finite())
        .map(|l| f64::from(l).ln())
        .collect();
    if logs.is_empty() {
        return 1.0;
    }
    let log_average = (logs.iter().sum::<f64>() / logs.len() as f64).exp();
    (0.18 / log_average) as f32
}

/// The preview's tone map of one linear value: scaled by `exposure`, clipped to [0, 1],
/// then encoded with the sRGB transfer function and rounded to 8 bits.
pub fn tone_map(linear: f32, exposure: f32) -> u8 {
    let x = (linear * exposure).clamp(0.0, 1.0);
    let encoded = if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    };
    (encoded * 255.0).round() as u8
}

/// Writes the tone-mapped preview as an 8-bit sRGB PNG.
pub fn write_png_preview(
    path: &Path,
    width: u32,
    height: u32,
    pixels: &[Vec3],
    exposure: f32,
) -> std::io::Result<()> {
    let rgb: Vec<u8> = pixels
        .iter()
        .flat_map(|c| c.to_array().map(|x| tone_map(x, exposure)))
        .collect();
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        encoder
            .add_text_chunk(
                "Comment".into(),
                format!("detp preview: sRGB(clip(exposure * linear radiance)), exposure {exposure} sr m^2/W"),
            )
            .map_err(std::io::Error::other)?;
        let mut writer = encoder.write_header().map_err(std::io::Error::other)?;
        writer
            .write_image_data(&rgb)
            .map_err(std::io::Error::other)?;
    }
    crate::atomic::write_bytes(path, &bytes)
}
