//! A committed triangle BVH and its closest-hit query.

use super::{ffi, version, Device, EmbreeError};
use glam::Vec3;

/// The closest intersection of a ray with the triangle scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray (in units of the ray direction's length).
    pub t: f32,
    /// Index of the triangle in the arrays the scene was built from.
    pub triangle: u32,
    /// Unnormalised geometric normal, following the triangle's winding (v0, v1, v2).
    pub normal: Vec3,
    /// Barycentric coordinates of the hit: weight of v1 is `u`, of v2 is `v`.
    pub u: f32,
    pub v: f32,
}

/// Triangles in an Embree BVH, ready for concurrent queries from many threads.
pub struct TriangleScene {
    device: Device,
    raw: ffi::RTCScene,
    triangle_count: usize,
}

// SAFETY: a committed RTCScene is immutable; Embree documents rtcIntersect1 on a committed
// scene as safe to call from any number of threads at once. The scene is only released in
// Drop, which needs exclusive ownership.
unsafe impl Send for TriangleScene {}
// SAFETY: see `Send`: `&TriangleScene` only allows queries on the committed scene.
unsafe impl Sync for TriangleScene {}

impl Drop for TriangleScene {
    fn drop(&mut self) {
        // SAFETY: `raw` came from rtcNewScene and is released exactly once, here.
        unsafe { ffi::rtcReleaseScene(self.raw) }
    }
}

impl TriangleScene {
    /// Builds the BVH over `triangles` (indices into `positions`). Indices must be in range;
    /// the scene model guarantees it, and this checks it again because Embree would read
    /// out of bounds otherwise.
    pub fn new(
        device: &Device,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
    ) -> Result<TriangleScene, EmbreeError> {
        if positions.len() > u32::MAX as usize || triangles.len() > u32::MAX as usize {
            return Err(EmbreeError::Input(
                "more than 2^32 vertices or triangles".into(),
            ));
        }
        let vertex_count = positions.len() as u32;
        if let Some(bad) = triangles
            .iter()
            .position(|t| t.iter().any(|&i| i >= vertex_count))
        {
            return Err(EmbreeError::Input(format!(
                "triangle {bad} indexes a vertex beyond the {vertex_count} given"
            )));
        }
        if positions.iter().any(|p| !p.is_finite()) {
            return Err(EmbreeError::Input("a vertex position is not finite".into()));
        }
        // SAFETY: the device is live for the whole function (we hold a reference).
        let raw = unsafe { ffi::rtcNewScene(device.raw()) };
        device.take_error()?;
        let scene = TriangleScene {
            device: device.clone(),
            raw,
            triangle_count: triangles.len(),
        };
        // SAFETY: every call below gets live handles; buffer pointers returned by
        // rtcSetNewGeometryBuffer are checked for null and written within the sizes
        // requested (Embree allocates item_count * stride bytes, plus the padding it needs
        // for vector loads). The geometry is released after it is attached, so the scene
        // holds the only reference.
        unsafe {
            let geometry = ffi::rtcNewGeometry(
                device.raw(),
                ffi::RTCGeometryType::RTC_GEOMETRY_TYPE_TRIANGLE,
            );
            device.take_error()?;
            if !triangles.is_empty() {
                let vertices = ffi::rtcSetNewGeometryBuffer(
                    geometry,
                    ffi::RTCBufferType::RTC_BUFFER_TYPE_VERTEX,
                    0,
                    ffi::RTCFormat::RTC_FORMAT_FLOAT3,
                    3 * std::mem::size_of::<f32>(),
                    positions.len(),
                ) as *mut [f32; 3];
                let indices = ffi::rtcSetNewGeometryBuffer(
                    geometry,
                    ffi::RTCBufferType::RTC_BUFFER_TYPE_INDEX,
                    0,
                    ffi::RTCFormat::RTC_FORMAT_UINT3,
                    3 * std::mem::size_of::<u32>(),
                    triangles.len(),
                ) as *mut [u32; 3];
                if let Err(error) = device.take_error() {
                    ffi::rtcReleaseGeometry(geometry);
                    return Err(error);
                }
                if vertices.is_null() || indices.is_null() {
                    ffi::rtcReleaseGeometry(geometry);
                    return Err(EmbreeError::Api {
                        code: ffi::RTCError::RTC_ERROR_OUT_OF_MEMORY.0,
                        message: "no memory for the triangle buffers".into(),
                    });
                }
                let vertices = std::slice::from_raw_parts_mut(vertices, positions.len());
                for (slot, p) in vertices.iter_mut().zip(positions) {
                    *slot = p.to_array();
                }
                std::slice::from_raw_parts_mut(indices, triangles.len()).copy_from_slice(triangles);
                ffi::rtcCommitGeometry(geometry);
                ffi::rtcAttachGeometry(raw, geometry);
            }
            ffi::rtcReleaseGeometry(geometry);
            ffi::rtcSetSceneBuildQuality(raw, ffi::RTCBuildQuality::RTC_BUILD_QUALITY_HIGH);
            ffi::rtcCommitScene(raw);
        }
        device.take_error()?;
        Ok(scene)
    }

    /// Number of triangles in the BVH.
    pub fn triangle_count(&self) -> usize {
        self.triangle_count
    }

    /// The device this scene was built on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Closest hit along `origin + t·direction` for t in (`t_near`, `t_far`).
    #[inline]
    pub fn intersect(&self, origin: Vec3, direction: Vec3, t_near: f32, t_far: f32) -> Option<Hit> {
        // SAFETY: `self.raw` is committed and alive while `self` is.
        unsafe { version::intersect1(self.raw, origin, direction, t_near, t_far) }
    }

    /// Whether any triangle lies on `origin + t·direction` for t in (`t_near`, `t_far`):
    /// a shadow ray, cheaper than a closest hit since traversal stops at the first hit.
    #[inline]
    pub fn occluded(&self, origin: Vec3, direction: Vec3, t_near: f32, t_far: f32) -> bool {
        // SAFETY: `self.raw` is committed and alive while `self` is.
        unsafe { version::occluded1(self.raw, origin, direction, t_near, t_far) }
    }
}
