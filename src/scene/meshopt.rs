//! `EXT_meshopt_compression`: decodes the buffer views that carry it from their compressed
//! source (ATTRIBUTES, TRIANGLES and INDICES modes; NONE, OCTAHEDRAL, QUATERNION and
//! EXPONENTIAL filters) with meshoptimizer's own decoder (the `meshopt` crate), before any
//! accessor is read. It produces view bytes only; accessors are read elsewhere.

use super::SceneError;
use serde_json::Value;
use std::path::Path;

pub(super) const EXTENSION: &str = "EXT_meshopt_compression";

/// Most bytes one compressed byte may decode to: the vertex codec spends at least 2 bits
/// per byte of the stride per block of 256 vertices (version 1's zero encoding), the index
/// codecs at least a byte per triangle or per index, so a larger claim is a lie, and
/// allocating it a memory bomb.
const MAX_EXPANSION: usize = 1024;

/// Whether a buffer is a compression fallback: referred to only by compressed views and
/// possibly without data.
pub(super) fn is_fallback(buffer: &gltf::Buffer) -> bool {
    buffer
        .extension_value(EXTENSION)
        .and_then(|e| e.get("fallback"))
        .and_then(Value::as_bool)
        .unwrap_or(false)
}

/// The decoded bytes of each view that carries the extension (`None` for the others).
pub(super) fn decode_views(
    path: &Path,
    document: &gltf::Document,
    buffers: &[Vec<u8>],
) -> Result<Vec<Option<Vec<u8>>>, SceneError> {
    document
        .views()
        .map(|view| match view.extension_value(EXTENSION) {
            None => Ok(None),
            Some(ext) => decode_view(&view, ext, buffers)
                .map(Some)
                .map_err(|problem| {
                    SceneError::new(
                        path,
                        format!("buffer view {} ({EXTENSION}): {problem}", view.index()),
                    )
                }),
        })
        .collect()
}

fn decode_view(
    view: &gltf::buffer::View,
    ext: &Value,
    buffers: &[Vec<u8>],
) -> Result<Vec<u8>, String> {
    let number = |key: &str, default: Option<u64>| -> Result<usize, String> {
        match ext.get(key) {
            Some(v) => v
                .as_u64()
                .and_then(|n| usize::try_from(n).ok())
                .ok_or_else(|| format!("'{key}' is not a non-negative integer")),
            None => default
                .map(|n| n as usize)
                .ok_or_else(|| format!("'{key}' is missing")),
        }
    };
    let text = |key: &str, default: Option<&'static str>| -> Result<String, String> {
        match ext.get(key) {
            Some(v) => v
                .as_str()
                .map(String::from)
                .ok_or_else(|| format!("'{key}' is not a string")),
            None => default
                .map(String::from)
                .ok_or_else(|| format!("'{key}' is missing")),
        }
    };
    let buffer = number("buffer", None)?;
    let offset = number("byteOffset", Some(0))?;
    let length = number("byteLength", None)?;
    let stride = number("byteStride", None)?;
    let count = number("count", None)?;
    let mode = text("mode", None)?;
    let filter = text("filter", Some("NONE"))?;

    let data = buffers
        .get(buffer)
        .ok_or_else(|| format!("refers to buffer {buffer} of {}", buffers.len()))?;
    let source = offset
        .checked_add(length)
        .and_then(|end| data.get(offset..end))
        .ok_or_else(|| {
            format!(
                "compressed bytes {offset}..+{length} run past the {} bytes of buffer {buffer}",
                data.len()
            )
        })?;
    let size = count.checked_mul(stride);
    if size != Some(view.length()) {
        return Err(format!(
            "{count} elements of {stride} bytes do not make the view's {} bytes",
            view.length()
        ));
    }
    if view.length() > MAX_EXPANSION.saturating_mul(length).saturating_add(4096) {
        return Err(format!(
            "{length} compressed bytes cannot hold the {} bytes the view declares",
            view.length()
        ));
    }
    let decoded = match mode.as_str() {
        "ATTRIBUTES" => {
            let mut bytes = decode_attributes(source, count, stride)?;
            unfilter(&mut bytes, stride, &filter)?;
            bytes
        }
        "TRIANGLES" | "INDICES" => {
            if filter != "NONE" {
                return Err(format!("mode {mode} takes no filter, but has {filter}"));
            }
            if mode == "TRIANGLES" && count % 3 != 0 {
                return Err(format!(
                    "TRIANGLES with {count} indices, not a multiple of 3"
                ));
            }
            let triangles = mode == "TRIANGLES";
            match stride {
                2 => {
                    let indices: Vec<u16> = if triangles {
                        meshopt::decode_index_buffer(source, count)
                    } else {
                        meshopt::decode_index_sequence(source, count)
                    }
                    .map_err(|e| format!("cannot decode ({e})"))?;
                    indices.iter().flat_map(|i| i.to_le_bytes()).collect()
                }
                4 => {
                    let indices: Vec<u32> = if triangles {
                        meshopt::decode_index_buffer(source, count)
                    } else {
                        meshopt::decode_index_sequence(source, count)
                    }
                    .map_err(|e| format!("cannot decode ({e})"))?;
                    indices.iter().flat_map(|i| i.to_le_bytes()).collect()
                }
                _ => return Err(format!("mode {mode} with byte stride {stride} (2 or 4)")),
            }
        }
        _ => return Err(format!("unknown mode '{mode}'")),
    };
    Ok(decoded)
}

/// One vertex of `N` bytes, so that the decoder's element size is the stride.
#[derive(Clone, Copy)]
#[repr(transparent)]
struct Vertex<const N: usize>([u8; N]);

impl<const N: usize> Default for Vertex<N> {
    fn default() -> Self {
        Vertex([0; N])
    }
}

fn decode_vertices<const N: usize>(source: &[u8], count: usize) -> Result<Vec<u8>, String> {
    let vertices = meshopt::decode_vertex_buffer::<Vertex<N>>(source, count)
        .map_err(|e| format!("cannot decode ({e})"))?;
    Ok(vertices.iter().flat_map(|v| v.0).collect())
}

/// The vertex codec's strides: multiples of 4 up to 256 bytes.
fn decode_attributes(source: &[u8], count: usize, stride: usize) -> Result<Vec<u8>, String> {
    macro_rules! by_stride {
        ($($n:literal)*) => {
            match stride {
                $($n => decode_vertices::<$n>(source, count),)*
                _ => Err(format!(
                    "ATTRIBUTES with byte stride {stride} (a multiple of 4, at most 256)"
                )),
            }
        };
    }
    by_stride!(4 8 12 16 20 24 28 32 36 40 44 48 52 56 60 64 68 72 76 80 84 88 92 96 100 104
        108 112 116 120 124 128 132 136 140 144 148 152 156 160 164 168 172 176 180 184 188 192
        196 200 204 208 212 216 220 224 228 232 236 240 244 248 252 256)
}

/// Undoes an ATTRIBUTES filter in place, by meshoptimizer's decoders.
fn unfilter(bytes: &mut [u8], stride: usize, filter: &str) -> Result<(), String> {
    match (filter, stride) {
        ("NONE", _) => {}
        ("OCTAHEDRAL", 4) => {
            let mut v: Vec<[i8; 4]> = bytes
                .chunks_exact(4)
                .map(|c| [c[0], c[1], c[2], c[3]].map(|b| b as i8))
                .collect();
            meshopt::decode_filter_oct(&mut v);
            for (out, c) in bytes.chunks_exact_mut(4).zip(&v) {
                out.copy_from_slice(&c.map(|x| x as u8));
            }
        }
        ("OCTAHEDRAL", 8) | ("QUATERNION", 8) => {
            let mut v: Vec<[i16; 4]> = bytes
                .chunks_exact(8)
                .map(|c| std::array::from_fn(|k| i16::from_le_bytes([c[2 * k], c[2 * k + 1]])))
                .collect();
            if filter == "OCTAHEDRAL" {
                meshopt::decode_filter_oct(&mut v);
            } else {
                meshopt::decode_filter_quat(&mut v);
            }
            for (out, c) in bytes.chunks_exact_mut(8).zip(&v) {
                for (k, x) in c.iter().enumerate() {
                    out[2 * k..2 * k + 2].copy_from_slice(&x.to_le_bytes());
                }
            }
        }
        ("EXPONENTIAL", _) => {
            // Each 32-bit component decodes on its own, so one component per element will do.
            let mut v: Vec<[u32; 1]> = bytes
                .chunks_exact(4)
                .map(|c| [u32::from_le_bytes([c[0], c[1], c[2], c[3]])])
                .collect();
            meshopt::decode_filter_exp(&mut v);
            for (out, c) in bytes.chunks_exact_mut(4).zip(&v) {
                out.copy_from_slice(&c[0].to_le_bytes());
            }
        }
        ("OCTAHEDRAL", _) | ("QUATERNION", _) => {
            return Err(format!(
                "filter {filter} with byte stride {stride} (OCTAHEDRAL takes 4 or 8, QUATERNION 8)"
            ));
        }
        _ => return Err(format!("unknown filter '{filter}'")),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exponential_filter_decodes_mantissa_and_exponent() {
        // 2^-2 × 3 = 0.75: exponent −2 in the top byte, mantissa 3 in the low 24 bits.
        let encoded = ((-2i32 as u32) << 24) | 3;
        let mut bytes = encoded.to_le_bytes().to_vec();
        unfilter(&mut bytes, 4, "EXPONENTIAL").unwrap();
        assert_eq!(f32::from_le_bytes(bytes.try_into().unwrap()), 0.75);
    }

    #[test]
    fn vertex_codec_round_trips_at_a_wide_stride() {
        let vertices: Vec<Vertex<36>> = (0..100u8)
            .map(|i| {
                Vertex(std::array::from_fn(|k| {
                    i.wrapping_mul(7).wrapping_add(k as u8)
                }))
            })
            .collect();
        let encoded = meshopt::encode_vertex_buffer(&vertices).unwrap();
        let decoded = decode_attributes(&encoded, 100, 36).unwrap();
        let original: Vec<u8> = vertices.iter().flat_map(|v| v.0).collect();
        assert_eq!(decoded, original);
        assert!(decode_attributes(&encoded, 100, 38).is_err());
    }
}
