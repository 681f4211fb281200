//! Reads vertex attributes and indices from glTF accessors: every component type glTF 2.0
//! and `KHR_mesh_quantization` allow for POSITION, NORMAL, TEXCOORD_n and COLOR_0,
//! normalized or not, with byte strides and sparse substitution. Every byte range is
//! checked before it is read, so a malformed accessor is an error naming the file and the
//! accessor, never a panic. It reads buffer view bytes from [`Views`] and knows nothing of
//! nodes, materials or the scene model.

use super::SceneError;
use gltf::accessor::{DataType, Dimensions};
use std::path::Path;

/// Most elements an accessor without a buffer view (all zeros, then its sparse values) may
/// have: its count is backed by no data, so a larger one is a memory bomb, not a mesh.
const MAX_ZERO_ELEMENTS: usize = 1 << 26;

/// The bytes of every buffer view: a range of its buffer, or what
/// `EXT_meshopt_compression` decoded into it.
pub(super) struct Views<'a> {
    buffers: &'a [Vec<u8>],
    /// Decoded bytes per view index, for the views that carry the compression extension.
    decoded: Vec<Option<Vec<u8>>>,
    /// Per buffer: whether it is a compression fallback, which holds no data.
    fallback: Vec<bool>,
}

impl<'a> Views<'a> {
    pub(super) fn new(
        buffers: &'a [Vec<u8>],
        decoded: Vec<Option<Vec<u8>>>,
        fallback: Vec<bool>,
    ) -> Views<'a> {
        Views {
            buffers,
            decoded,
            fallback,
        }
    }

    /// The view's bytes, or why they cannot be had.
    pub(super) fn bytes(&self, view: &gltf::buffer::View) -> Result<&[u8], String> {
        if let Some(Some(decoded)) = self.decoded.get(view.index()) {
            return Ok(decoded);
        }
        let buffer = view.buffer().index();
        if self.fallback.get(buffer).copied().unwrap_or(false) {
            return Err(format!(
                "buffer view {} lies in buffer {buffer}, an EXT_meshopt_compression fallback that \
                 holds no data, but is not compressed itself",
                view.index()
            ));
        }
        let data = &self.buffers[buffer];
        view.offset()
            .checked_add(view.length())
            .and_then(|end| data.get(view.offset()..end))
            .ok_or_else(|| {
                format!(
                    "buffer view {} (bytes {}..+{}) runs past the {} bytes of buffer {buffer}",
                    view.index(),
                    view.offset(),
                    view.length(),
                    data.len()
                )
            })
    }
}

/// What an accessor holds, for the types it may have and for messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Attribute {
    Position,
    Normal,
    TexCoord(u32),
    Color,
    Indices,
}

impl Attribute {
    pub(super) fn name(self) -> String {
        match self {
            Attribute::Position => "POSITION".into(),
            Attribute::Normal => "NORMAL".into(),
            Attribute::TexCoord(set) => format!("TEXCOORD_{set}"),
            Attribute::Color => "COLOR_0".into(),
            Attribute::Indices => "indices".into(),
        }
    }

    /// The types glTF 2.0 allows, and with `quantized` (the file requires
    /// `KHR_mesh_quantization`) the ones that extension adds.
    fn accepts(self, ty: DataType, dims: Dimensions, normalized: bool, quantized: bool) -> bool {
        use DataType::{F32, I16, I8, U16, U32, U8};
        let float = ty == F32 && !normalized;
        match self {
            Attribute::Position => {
                dims == Dimensions::Vec3
                    && (float || quantized && matches!(ty, I8 | U8 | I16 | U16))
            }
            Attribute::Normal => {
                dims == Dimensions::Vec3
                    && (float || quantized && normalized && matches!(ty, I8 | I16))
            }
            Attribute::TexCoord(_) => {
                dims == Dimensions::Vec2
                    && (float
                        || normalized && matches!(ty, U8 | U16)
                        || quantized && matches!(ty, I8 | U8 | I16 | U16))
            }
            Attribute::Color => {
                matches!(dims, Dimensions::Vec3 | Dimensions::Vec4)
                    && (float || normalized && matches!(ty, U8 | U16))
            }
            Attribute::Indices => {
                dims == Dimensions::Scalar && !normalized && matches!(ty, U8 | U16 | U32)
            }
        }
    }

    fn expected(self) -> &'static str {
        match self {
            Attribute::Position => {
                "f32 VEC3, or with KHR_mesh_quantization i8/u8/i16/u16 VEC3 (normalized or not)"
            }
            Attribute::Normal => "f32 VEC3, or with KHR_mesh_quantization normalized i8/i16 VEC3",
            Attribute::TexCoord(_) => {
                "f32 or normalized u8/u16 VEC2, or with KHR_mesh_quantization i8/u8/i16/u16 VEC2"
            }
            Attribute::Color => "f32 or normalized u8/u16, VEC3 or VEC4",
            Attribute::Indices => "u8, u16 or u32 SCALAR, not normalized",
        }
    }
}

/// Reads accessors of one file, checking each against its views first.
pub(super) struct Reader<'a> {
    pub path: &'a Path,
    pub views: &'a Views<'a>,
    /// The file requires `KHR_mesh_quantization`, so integer attribute types are allowed.
    pub quantized: bool,
}

impl Reader<'_> {
    fn error(&self, accessor: &gltf::Accessor, what: Attribute, problem: String) -> SceneError {
        SceneError::new(
            self.path,
            format!("accessor {} ({}): {problem}", accessor.index(), what.name()),
        )
    }

    /// Every element's component values as f32 (dequantized by glTF's rules for normalized
    /// integers), flat: `count × components` values.
    pub(super) fn floats(
        &self,
        accessor: &gltf::Accessor,
        what: Attribute,
    ) -> Result<Vec<f32>, SceneError> {
        let (ty, normalized) = (accessor.data_type(), accessor.normalized());
        let components = accessor.dimensions().multiplicity();
        let width = ty.size();
        let layout = self.layout(accessor, what)?;
        let mut out = vec![0.0f32; accessor.count() * components];
        layout.each(|i, bytes| {
            for (c, value) in out[i * components..(i + 1) * components]
                .iter_mut()
                .enumerate()
            {
                *value = component(&bytes[c * width..(c + 1) * width], ty, normalized);
            }
        });
        Ok(out)
    }

    pub(super) fn indices(&self, accessor: &gltf::Accessor) -> Result<Vec<u32>, SceneError> {
        let ty = accessor.data_type();
        let layout = self.layout(accessor, Attribute::Indices)?;
        let mut out = vec![0u32; accessor.count()];
        layout.each(|i, b| {
            out[i] = match ty {
                DataType::U8 => u32::from(b[0]),
                DataType::U16 => u32::from(u16::from_le_bytes([b[0], b[1]])),
                _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            };
        });
        Ok(out)
    }

    /// Checks the accessor's type and byte ranges, before anything is allocated for it.
    fn layout(&self, accessor: &gltf::Accessor, what: Attribute) -> Result<Layout<'_>, SceneError> {
        let err = |problem: String| self.error(accessor, what, problem);
        let (ty, dims, normalized) = (
            accessor.data_type(),
            accessor.dimensions(),
            accessor.normalized(),
        );
        if !what.accepts(ty, dims, normalized, self.quantized) {
            let norm = if normalized { "normalized " } else { "" };
            return Err(err(format!(
                "has component type {norm}{ty:?} {dims:?}; {} takes {}",
                what.name(),
                what.expected()
            )));
        }
        let count = accessor.count();
        let size = accessor.size();
        let base = match accessor.view() {
            Some(view) => {
                let stride = view.stride().unwrap_or(size);
                let bytes = self.range(&view, accessor.offset(), count, size, stride, &err)?;
                Some((bytes, stride))
            }
            None if accessor.sparse().is_none() => {
                return Err(err("has neither a buffer view nor sparse values".into()));
            }
            None if count > MAX_ZERO_ELEMENTS => {
                return Err(err(format!(
                    "declares {count} elements without a buffer view (at most \
                     {MAX_ZERO_ELEMENTS} are read)"
                )));
            }
            None => None,
        };
        let mut sparse_bytes = None;
        if let Some(sparse) = accessor.sparse() {
            let n = sparse.count();
            let indices = sparse.indices();
            let index_size = match indices.index_type() {
                gltf::accessor::sparse::IndexType::U8 => 1,
                gltf::accessor::sparse::IndexType::U16 => 2,
                gltf::accessor::sparse::IndexType::U32 => 4,
            };
            let index_bytes = self.range(
                &indices.view(),
                indices.offset(),
                n,
                index_size,
                index_size,
                &err,
            )?;
            let values = sparse.values();
            let value_bytes = self.range(&values.view(), values.offset(), n, size, size, &err)?;
            let targets: Vec<usize> = index_bytes
                .chunks_exact(index_size)
                .map(|b| match index_size {
                    1 => usize::from(b[0]),
                    2 => usize::from(u16::from_le_bytes([b[0], b[1]])),
                    _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize,
                })
                .collect();
            if let Some(bad) = targets.iter().find(|&&t| t >= count) {
                return Err(err(format!(
                    "sparse index {bad} is out of range for its {count} elements"
                )));
            }
            sparse_bytes = Some((targets, value_bytes));
        }
        Ok(Layout {
            count,
            size,
            base,
            sparse: sparse_bytes,
        })
    }

    /// The bytes of `count` elements of `size` bytes, `stride` apart, from `offset` in the
    /// view (starting at the first element).
    fn range<'v>(
        &'v self,
        view: &gltf::buffer::View,
        offset: usize,
        count: usize,
        size: usize,
        stride: usize,
        err: &dyn Fn(String) -> SceneError,
    ) -> Result<&'v [u8], SceneError> {
        let bytes = self.views.bytes(view).map_err(err)?;
        if count == 0 {
            return Ok(&[]);
        }
        if stride < size {
            return Err(err(format!(
                "buffer view {} has byte stride {stride}, less than the {size}-byte element",
                view.index()
            )));
        }
        let need = stride
            .checked_mul(count - 1)
            .and_then(|n| n.checked_add(size))
            .and_then(|n| n.checked_add(offset));
        match need {
            Some(end) if end <= bytes.len() => Ok(&bytes[offset..end]),
            _ => Err(err(format!(
                "{count} elements from byte {offset} do not fit in buffer view {} ({} bytes)",
                view.index(),
                bytes.len()
            ))),
        }
    }
}

/// Where a checked accessor's elements lie.
struct Layout<'v> {
    count: usize,
    /// Bytes per element.
    size: usize,
    /// The base elements' bytes and stride; zeros when the accessor has no buffer view.
    base: Option<(&'v [u8], usize)>,
    /// Sparse substitutes: element indices and their values' bytes.
    sparse: Option<(Vec<usize>, &'v [u8])>,
}

impl Layout<'_> {
    /// Calls `each(i, bytes)` with element i's bytes: every base element in order, then
    /// the sparse substitutes.
    fn each(&self, mut each: impl FnMut(usize, &[u8])) {
        match self.base {
            Some((bytes, stride)) => {
                for i in 0..self.count {
                    each(i, &bytes[i * stride..i * stride + self.size]);
                }
            }
            None => {
                let zeros = vec![0u8; self.size];
                for i in 0..self.count {
                    each(i, &zeros);
                }
            }
        }
        if let Some((targets, values)) = &self.sparse {
            for (k, &i) in targets.iter().enumerate() {
                each(i, &values[k * self.size..(k + 1) * self.size]);
            }
        }
    }
}

/// One component by glTF 2.0's rules: signed normalized c/(2ⁿ⁻¹−1) clamped at −1,
/// unsigned normalized c/(2ⁿ−1), integers as they are.
fn component(b: &[u8], ty: DataType, normalized: bool) -> f32 {
    match ty {
        DataType::I8 => {
            let c = f32::from(b[0] as i8);
            if normalized {
                (c / 127.0).max(-1.0)
            } else {
                c
            }
        }
        DataType::U8 => {
            let c = f32::from(b[0]);
            if normalized {
                c / 255.0
            } else {
                c
            }
        }
        DataType::I16 => {
            let c = f32::from(i16::from_le_bytes([b[0], b[1]]));
            if normalized {
                (c / 32767.0).max(-1.0)
            } else {
                c
            }
        }
        DataType::U16 => {
            let c = f32::from(u16::from_le_bytes([b[0], b[1]]));
            if normalized {
                c / 65535.0
            } else {
                c
            }
        }
        DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
        DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalized_integers_follow_the_gltf_rules() {
        assert_eq!(component(&[127], DataType::I8, true), 1.0);
        assert_eq!(component(&[0x80], DataType::I8, true), -1.0);
        assert_eq!(component(&[0x81], DataType::I8, true), -1.0);
        assert_eq!(component(&[0x80], DataType::I8, false), -128.0);
        assert_eq!(component(&[255], DataType::U8, true), 1.0);
        assert_eq!(component(&[51], DataType::U8, true), 0.2);
        assert_eq!(
            component(&(-32768i16).to_le_bytes(), DataType::I16, true),
            -1.0
        );
        assert_eq!(
            component(&16384u16.to_le_bytes(), DataType::U16, false),
            16384.0
        );
        assert_eq!(component(&65535u16.to_le_bytes(), DataType::U16, true), 1.0);
    }
}
