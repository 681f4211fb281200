//! A committed triangle BVH — one mesh in world space plus meshes stored once and placed
//! by many instances — with closest-hit and occlusion queries, and the filter callbacks
//! through which a caller lets rays pass where a surface is cut out (alpha).
//!
//! Triangles get one id space: the world mesh's triangles first, then each instance's
//! triangles in turn (`base + primitive`). Hits report that id, the hit's geometric normal
//! in world space (Embree reports it in the instanced mesh's own frame) and barycentrics.
//!
//! Embree answers *which* triangle a ray meets; the distance, barycentrics and normal are
//! computed again here from that triangle's corners, in f64 by Möller–Trumbore in the
//! mesh's own frame. Embree's SIMD kernels (SSE2, SSE4.2, AVX, AVX2, AVX-512: picked by
//! the CPU, or by [`super::CONFIG_VARIABLE`]) differ in the last bit of t, u and v; this
//! arithmetic is the same instructions on every x86-64 CPU, so photon paths, clipped discs
//! and pictures do not depend on the node that traced them. What can still differ is the
//! triangle itself where a ray meets an edge or a vertex shared by two triangles within
//! rounding (docs/methods.md, "Determinism", measures how rarely).

use super::{ffi, version, Device, EmbreeError};
use glam::{Affine3A, Mat3A, Vec3};

/// The closest intersection of a ray with the triangle scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray (in units of the ray direction's length).
    pub t: f32,
    /// Id of the triangle (see the module docs).
    pub triangle: u32,
    /// Unnormalised geometric normal in world space, following the triangle's winding.
    pub normal: Vec3,
    /// Barycentric coordinates of the hit: weight of v1 is `u`, of v2 is `v`.
    pub u: f32,
    pub v: f32,
}

/// A hit as the version files read it off Embree.
pub(super) struct RawHit {
    pub t: f32,
    pub primitive: u32,
    /// Top-level geometry id of the instance hit, or `RTC_INVALID_GEOMETRY_ID`.
    pub instance: u32,
    pub normal: Vec3,
    pub u: f32,
    pub v: f32,
}

/// Decides whether a surface stops a ray where Embree found it: alpha cut-outs.
pub trait HitFilter: Send + Sync {
    /// Whether triangle `triangle` (an index into its mesh's own triangles) stops a ray at
    /// barycentric (`u`, `v`). `ray_tag` is the ray's own random bits (the query's tag
    /// mixed with the instance, so that instances decide independently).
    fn stops(&self, triangle: u32, u: f32, v: f32, ray_tag: u32) -> bool;
}

/// How much work Embree spends building the BVH, for faster queries later
/// (`RTCBuildQuality`): `Low` is a Morton-code build, `Medium` a binned SAH build, `High`
/// the SAH build with spatial splits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BuildQuality {
    Low,
    Medium,
    High,
}

impl BuildQuality {
    fn raw(self) -> ffi::RTCBuildQuality {
        match self {
            BuildQuality::Low => ffi::RTCBuildQuality::RTC_BUILD_QUALITY_LOW,
            BuildQuality::Medium => ffi::RTCBuildQuality::RTC_BUILD_QUALITY_MEDIUM,
            BuildQuality::High => ffi::RTCBuildQuality::RTC_BUILD_QUALITY_HIGH,
        }
    }
}

/// A mesh to build: vertex positions, triangles indexing them, and a filter if some of
/// its triangles may let rays through.
pub struct TriangleMesh<'a> {
    pub positions: &'a [Vec3],
    pub triangles: &'a [[u32; 3]],
    pub filter: Option<Box<dyn HitFilter>>,
}

/// A mesh stored once and placed by each of `transforms` (mesh frame → world).
pub struct InstancedMesh<'a> {
    pub mesh: TriangleMesh<'a>,
    pub transforms: &'a [Affine3A],
}

/// Where an instance puts its mesh: the first id of its triangles, which mesh (an index
/// into [`TriangleScene`]'s corners), world → mesh frame for rays, and mesh → world for
/// normals.
struct Placement {
    base: u32,
    mesh: usize,
    to_mesh: Affine3A,
    normal_matrix: Mat3A,
}

/// What a filter callback needs: boxed in the scene, its address given to Embree.
struct FilterSlot {
    filter: Box<dyn HitFilter>,
}

/// Triangles in an Embree BVH, ready for concurrent queries from many threads.
pub struct TriangleScene {
    device: Device,
    raw: ffi::RTCScene,
    /// Scenes of instanced meshes, released after `raw`.
    children: Vec<ffi::RTCScene>,
    /// Per instance (top-level geometry id − 1).
    instances: Vec<Placement>,
    /// Per mesh (the world mesh first, then each instanced one), each triangle's corners
    /// in the mesh's frame: what a hit is computed again from (see the module docs).
    corners: Vec<Vec<[Vec3; 3]>>,
    /// Kept alive for Embree's callbacks; never read from Rust after the build. Boxed
    /// each, because Embree holds their addresses and a growing Vec would move them.
    #[allow(clippy::vec_box)]
    _filters: Vec<Box<FilterSlot>>,
    triangle_count: usize,
}

// SAFETY: a committed RTCScene is immutable; Embree documents rtcIntersect1 on a committed
// scene as safe to call from any number of threads at once. Filters are `Send + Sync` and
// only read. The scenes are only released in Drop, which needs exclusive ownership.
unsafe impl Send for TriangleScene {}
// SAFETY: see `Send`: `&TriangleScene` only allows queries on the committed scene.
unsafe impl Sync for TriangleScene {}

impl Drop for TriangleScene {
    fn drop(&mut self) {
        // SAFETY: every handle came from rtcNewScene and is released exactly once, here;
        // the top scene first, as it refers to the children.
        unsafe {
            ffi::rtcReleaseScene(self.raw);
            for &child in &self.children {
                ffi::rtcReleaseScene(child);
            }
        }
    }
}

/// Mixes a query's tag with an instance id (splitmix64's finaliser).
fn mix(tag: u32, instance: u32) -> u32 {
    let mut z = (u64::from(tag) << 32 | u64::from(instance)).wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    (z ^ (z >> 31)) as u32
}

/// Embree's filter callback (intersect and occluded alike): a candidate hit the mesh's
/// filter says does not stop the ray is rejected, and traversal goes on past it.
unsafe extern "C" fn filter_callback(args: *const ffi::RTCFilterFunctionNArguments) {
    // SAFETY: Embree passes valid arguments for the duration of the callback: `valid` has
    // N entries, `ray` and `hit` point at N rays and hits in SOA layout (each field an
    // array of N 4-byte values, in the order of RTCRay and RTCHit), `context` is the query
    // context, and `geometryUserPtr` is the `FilterSlot` this module set, which the scene
    // keeps alive while it can be queried.
    unsafe {
        let args = &*args;
        let slot = &*(args.geometryUserPtr as *const FilterSlot);
        let n = args.N as usize;
        let ray = args.ray as *const u32;
        let hit = args.hit as *const u32;
        let instance = (*args.context).instID[0];
        for i in 0..n {
            let valid = args.valid.add(i);
            if *valid == 0 {
                continue;
            }
            // RTCRayN: org xyz, tnear, dir xyz, time, tfar, mask, id, flags.
            let tag = *ray.add(10 * n + i);
            // RTCHitN: Ng xyz, u, v, primID, geomID, instID….
            let u = f32::from_bits(*hit.add(3 * n + i));
            let v = f32::from_bits(*hit.add(4 * n + i));
            let primitive = *hit.add(5 * n + i);
            if !slot.filter.stops(primitive, u, v, mix(tag, instance)) {
                *valid = 0;
            }
        }
    }
}

impl TriangleScene {
    /// Builds the BVH over `triangles` (indices into `positions`), all opaque, at high
    /// quality.
    pub fn new(
        device: &Device,
        positions: &[Vec3],
        triangles: &[[u32; 3]],
    ) -> Result<TriangleScene, EmbreeError> {
        TriangleScene::build(
            device,
            TriangleMesh {
                positions,
                triangles,
                filter: None,
            },
            Vec::new(),
            BuildQuality::High,
        )
    }

    /// Builds the BVH of a world-space mesh and instanced meshes at `quality`. Indices
    /// must be in range and positions finite; this checks both, because Embree would read
    /// out of bounds or build garbage otherwise.
    pub fn build(
        device: &Device,
        world: TriangleMesh,
        instanced: Vec<InstancedMesh>,
        quality: BuildQuality,
    ) -> Result<TriangleScene, EmbreeError> {
        check_mesh(&world)?;
        let mut total = world.triangles.len() as u64;
        for m in &instanced {
            check_mesh(&m.mesh)?;
            if m.transforms.iter().any(|t| !t.is_finite()) {
                return Err(EmbreeError::Input(
                    "an instance transform is not finite".into(),
                ));
            }
            total += m.mesh.triangles.len() as u64 * m.transforms.len() as u64;
        }
        if total > u64::from(u32::MAX) || instanced.len() as u64 > u64::from(u32::MAX) - 2 {
            return Err(EmbreeError::Input(
                "more than 2^32 triangles with instances counted".into(),
            ));
        }
        // SAFETY: the device is live for the whole function (we hold a reference).
        let raw = unsafe { ffi::rtcNewScene(device.raw()) };
        device.take_error()?;
        let mut scene = TriangleScene {
            device: device.clone(),
            raw,
            children: Vec::new(),
            instances: Vec::new(),
            corners: vec![corners_of(&world)],
            _filters: Vec::new(),
            triangle_count: total as usize,
        };
        let mut next_id = world.triangles.len() as u32;
        if let Some(geometry) = scene.triangle_geometry(world)? {
            // SAFETY: live scene and geometry; id 0 is free in a new scene. The scene
            // takes a reference, so ours is released.
            unsafe {
                ffi::rtcAttachGeometryByID(raw, geometry, 0);
                ffi::rtcReleaseGeometry(geometry);
            }
        }
        for m in instanced {
            let count = m.mesh.triangles.len() as u32;
            let mesh = scene.corners.len();
            scene.corners.push(corners_of(&m.mesh));
            // SAFETY: the device is live.
            let child = unsafe { ffi::rtcNewScene(device.raw()) };
            device.take_error()?;
            scene.children.push(child);
            if let Some(geometry) = scene.triangle_geometry(m.mesh)? {
                // SAFETY: live handles; the child scene takes its reference to the
                // geometry, then is committed before any instance uses it.
                unsafe {
                    ffi::rtcAttachGeometry(child, geometry);
                    ffi::rtcReleaseGeometry(geometry);
                    ffi::rtcSetSceneBuildQuality(child, quality.raw());
                    ffi::rtcCommitScene(child);
                }
                device.take_error()?;
            }
            for transform in m.transforms {
                let id = scene.instances.len() as u32 + 1;
                let columns: [f32; 12] = transform.to_cols_array();
                // SAFETY: live handles; `columns` holds the 12 floats FLOAT3X4_COLUMN_MAJOR
                // reads, copied by Embree during the call; the top scene takes its
                // reference to the instance, so ours is released.
                unsafe {
                    let instance = ffi::rtcNewGeometry(
                        device.raw(),
                        ffi::RTCGeometryType::RTC_GEOMETRY_TYPE_INSTANCE,
                    );
                    device.take_error()?;
                    ffi::rtcSetGeometryInstancedScene(instance, child);
                    ffi::rtcSetGeometryTransform(
                        instance,
                        0,
                        ffi::RTCFormat::RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR,
                        columns.as_ptr().cast(),
                    );
                    ffi::rtcCommitGeometry(instance);
                    ffi::rtcAttachGeometryByID(raw, instance, id);
                    ffi::rtcReleaseGeometry(instance);
                }
                device.take_error()?;
                scene.instances.push(Placement {
                    base: next_id,
                    mesh,
                    to_mesh: transform.inverse(),
                    normal_matrix: transform.matrix3.inverse().transpose(),
                });
                next_id += count;
            }
        }
        // SAFETY: live scene; every geometry attached is committed.
        unsafe {
            ffi::rtcSetSceneBuildQuality(raw, quality.raw());
            ffi::rtcCommitScene(raw);
        }
        device.take_error()?;
        Ok(scene)
    }

    /// A committed triangle geometry of `mesh` with its filter set, or `None` for an empty
    /// mesh (Embree refuses empty buffers).
    fn triangle_geometry(
        &mut self,
        mesh: TriangleMesh,
    ) -> Result<Option<ffi::RTCGeometry>, EmbreeError> {
        if mesh.triangles.is_empty() {
            return Ok(None);
        }
        let device = &self.device;
        // SAFETY: every call gets live handles; buffer pointers returned by
        // rtcSetNewGeometryBuffer are checked for null and written within the sizes
        // requested (Embree allocates item_count * stride bytes, plus the padding it needs
        // for vector loads). The filter slot is boxed and kept in `self`, so the pointer
        // Embree holds stays valid as long as the scene can be queried.
        unsafe {
            let geometry = ffi::rtcNewGeometry(
                device.raw(),
                ffi::RTCGeometryType::RTC_GEOMETRY_TYPE_TRIANGLE,
            );
            device.take_error()?;
            let vertices = ffi::rtcSetNewGeometryBuffer(
                geometry,
                ffi::RTCBufferType::RTC_BUFFER_TYPE_VERTEX,
                0,
                ffi::RTCFormat::RTC_FORMAT_FLOAT3,
                3 * std::mem::size_of::<f32>(),
                mesh.positions.len(),
            ) as *mut [f32; 3];
            let indices = ffi::rtcSetNewGeometryBuffer(
                geometry,
                ffi::RTCBufferType::RTC_BUFFER_TYPE_INDEX,
                0,
                ffi::RTCFormat::RTC_FORMAT_UINT3,
                3 * std::mem::size_of::<u32>(),
                mesh.triangles.len(),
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
            let vertices = std::slice::from_raw_parts_mut(vertices, mesh.positions.len());
            for (slot, p) in vertices.iter_mut().zip(mesh.positions) {
                *slot = p.to_array();
            }
            std::slice::from_raw_parts_mut(indices, mesh.triangles.len())
                .copy_from_slice(mesh.triangles);
            if let Some(filter) = mesh.filter {
                let slot = Box::new(FilterSlot { filter });
                let pointer = &*slot as *const FilterSlot as *mut std::ffi::c_void;
                self._filters.push(slot);
                ffi::rtcSetGeometryUserData(geometry, pointer);
                ffi::rtcSetGeometryIntersectFilterFunction(geometry, Some(filter_callback));
                ffi::rtcSetGeometryOccludedFilterFunction(geometry, Some(filter_callback));
            }
            ffi::rtcCommitGeometry(geometry);
            if let Err(error) = device.take_error() {
                ffi::rtcReleaseGeometry(geometry);
                return Err(error);
            }
            Ok(Some(geometry))
        }
    }

    /// Number of triangles in the BVH, each instance's counted.
    pub fn triangle_count(&self) -> usize {
        self.triangle_count
    }

    /// Number of instances placed.
    pub fn instance_count(&self) -> usize {
        self.instances.len()
    }

    /// The device this scene was built on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// The hit Embree found, its distance, barycentrics and normal computed again from the
    /// triangle's corners (module docs), t kept within the query's (`t_near`, `t_far`).
    #[inline]
    fn resolve(&self, raw: RawHit, origin: Vec3, direction: Vec3, t_near: f32, t_far: f32) -> Hit {
        let placement = self
            .instances
            .get(raw.instance.wrapping_sub(1) as usize)
            .filter(|_| raw.instance != ffi::RTC_INVALID_GEOMETRY_ID);
        let (base, mesh, origin, direction) = match placement {
            Some(p) => (
                p.base,
                p.mesh,
                p.to_mesh.transform_point3(origin),
                p.to_mesh.transform_vector3(direction),
            ),
            None => (0, 0, origin, direction),
        };
        let corners = self.corners[mesh][raw.primitive as usize];
        let (t, u, v, normal) = match meet(corners, origin, direction) {
            Some((t, u, v, normal)) => (t.clamp(t_near, t_far), u, v, normal),
            // Parallel to the plane within rounding: Embree's own reading is all there is.
            None => (raw.t, raw.u, raw.v, raw.normal),
        };
        Hit {
            t,
            triangle: base + raw.primitive,
            normal: placement.map_or(normal, |p| p.normal_matrix * normal),
            u,
            v,
        }
    }

    /// Closest hit along `origin + t·direction` for t in (`t_near`, `t_far`).
    #[inline]
    pub fn intersect(&self, origin: Vec3, direction: Vec3, t_near: f32, t_far: f32) -> Option<Hit> {
        self.intersect_tagged(origin, direction, t_near, t_far, 0)
    }

    /// [`intersect`](Self::intersect) for a ray that carries its own random bits `tag`,
    /// with which partly covering surfaces (alpha BLEND) decide whether it passes.
    #[inline]
    pub fn intersect_tagged(
        &self,
        origin: Vec3,
        direction: Vec3,
        t_near: f32,
        t_far: f32,
        tag: u32,
    ) -> Option<Hit> {
        // SAFETY: `self.raw` is committed and alive while `self` is.
        let raw = unsafe { version::intersect1(self.raw, origin, direction, t_near, t_far, tag) };
        raw.map(|raw| self.resolve(raw, origin, direction, t_near, t_far))
    }

    /// Every triangle that has a point within `radius` of `centre`, perhaps with some that
    /// have none (Embree's point query tests the boxes of its BVH, not the triangles), as
    /// ids (module docs) into `out`, ascending and each once. False when they are not all
    /// there — more than `most` were found (the query stops then), or one could not be
    /// named (an instance this scene did not place) —, so that `out` proves nothing.
    pub fn triangles_near(
        &self,
        centre: Vec3,
        radius: f32,
        most: usize,
        out: &mut Vec<u32>,
    ) -> bool {
        out.clear();
        let mut gathered = Gathered {
            instances: &self.instances,
            ids: out,
            most,
            complete: true,
        };
        let mut query = ffi::RTCPointQuery {
            x: centre.x,
            y: centre.y,
            z: centre.z,
            time: 0.0,
            radius,
        };
        let mut context = version::point_query_context();
        // SAFETY: `self.raw` is committed and alive while `self` is; `query`, `context`
        // and `gathered` live on this frame for the call, which does not retain them, and
        // `gather_callback` reads `userPtr` as the `Gathered` it is.
        unsafe {
            ffi::rtcPointQuery(
                self.raw,
                &mut query,
                &mut context,
                Some(gather_callback),
                (&mut gathered as *mut Gathered).cast(),
            );
        }
        let complete = gathered.complete;
        // Spatial splits put a triangle in several leaves.
        out.sort_unstable();
        out.dedup();
        complete
    }

    /// Whether any triangle lies on `origin + t·direction` for t in (`t_near`, `t_far`):
    /// a shadow ray, cheaper than a closest hit since traversal stops at the first hit.
    #[inline]
    pub fn occluded(&self, origin: Vec3, direction: Vec3, t_near: f32, t_far: f32) -> bool {
        self.occluded_tagged(origin, direction, t_near, t_far, 0)
    }

    /// [`occluded`](Self::occluded) for a ray with its own random bits `tag`.
    #[inline]
    pub fn occluded_tagged(
        &self,
        origin: Vec3,
        direction: Vec3,
        t_near: f32,
        t_far: f32,
        tag: u32,
    ) -> bool {
        // SAFETY: `self.raw` is committed and alive while `self` is.
        unsafe { version::occluded1(self.raw, origin, direction, t_near, t_far, tag) }
    }
}

/// What [`TriangleScene::triangles_near`]'s callback fills.
struct Gathered<'a> {
    instances: &'a [Placement],
    ids: &'a mut Vec<u32>,
    most: usize,
    complete: bool,
}

/// Embree's point-query callback: called once for each triangle in a BVH leaf the query
/// reaches, it names the triangle in the scene's id space; once it has named too many, or
/// met one it cannot name, it shrinks the query to nothing, which ends it soon.
unsafe extern "C" fn gather_callback(args: *mut ffi::RTCPointQueryFunctionArguments) -> bool {
    // SAFETY: Embree passes valid arguments for the duration of the callback: `query` is
    // the query being run, which the callback may shrink; `context` is the query's context
    // with its instance stack; `userPtr` is the `Gathered` that `triangles_near` passed,
    // alive and borrowed by nobody else during the query.
    unsafe {
        let args = &*args;
        let gathered = &mut *(args.userPtr as *mut Gathered);
        if !gathered.complete {
            return false;
        }
        let context = &*args.context;
        let base = if context.instStackSize == 0 {
            Some(0)
        } else {
            gathered
                .instances
                .get(context.instID[0].wrapping_sub(1) as usize)
                .map(|p| p.base)
        };
        match base {
            Some(base) if gathered.ids.len() < gathered.most => {
                gathered.ids.push(base + args.primID);
                false
            }
            _ => {
                gathered.complete = false;
                (*args.query).radius = 0.0;
                true
            }
        }
    }
}

/// Each triangle's three corners, in the mesh's frame.
fn corners_of(mesh: &TriangleMesh) -> Vec<[Vec3; 3]> {
    mesh.triangles
        .iter()
        .map(|t| t.map(|i| mesh.positions[i as usize]))
        .collect()
}

/// Where the line `origin + t·direction` meets the plane of `corners`, by Möller–Trumbore
/// in f64: (t, u, v, the unnormalised normal (v1 − v0) × (v2 − v0)), Embree's conventions;
/// `None` when the line is parallel to the plane within rounding. Plain IEEE arithmetic with no fused
/// operations, so every CPU gives the same bits.
fn meet(corners: [Vec3; 3], origin: Vec3, direction: Vec3) -> Option<(f32, f32, f32, Vec3)> {
    let [v0, v1, v2] = corners.map(|c| c.as_dvec3());
    let (o, d) = (origin.as_dvec3(), direction.as_dvec3());
    let (e1, e2) = (v1 - v0, v2 - v0);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let s = o - v0;
    let q = s.cross(e1);
    let inverse = 1.0 / det;
    let (t, u, v) = (
        (e2.dot(q) * inverse) as f32,
        (s.dot(p) * inverse) as f32,
        (d.dot(q) * inverse) as f32,
    );
    // A line all but parallel to the plane: nothing finite to improve on.
    (t.is_finite() && u.is_finite() && v.is_finite()).then(|| (t, u, v, e1.cross(e2).as_vec3()))
}

fn check_mesh(mesh: &TriangleMesh) -> Result<(), EmbreeError> {
    if mesh.positions.len() > u32::MAX as usize || mesh.triangles.len() > u32::MAX as usize {
        return Err(EmbreeError::Input(
            "more than 2^32 vertices or triangles".into(),
        ));
    }
    let vertex_count = mesh.positions.len() as u32;
    if let Some(bad) = mesh
        .triangles
        .iter()
        .position(|t| t.iter().any(|&i| i >= vertex_count))
    {
        return Err(EmbreeError::Input(format!(
            "triangle {bad} indexes a vertex beyond the {vertex_count} given"
        )));
    }
    if mesh.positions.iter().any(|p| !p.is_finite()) {
        return Err(EmbreeError::Input("a vertex position is not finite".into()));
    }
    Ok(())
}
