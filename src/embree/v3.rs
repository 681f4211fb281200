//! Embree 3 specifics: the intersect context and ray/hit layout that `rtcIntersect1` takes,
//! and how a user-geometry callback finds its query context and reports a miss.

use super::{ffi, triangles::RawHit};
use glam::Vec3;

/// Embree 3 needs one `RTCIntersectContext` per query; `rtcInitIntersectContext` is an
/// inline C function that bindgen cannot translate, so it is written out here.
fn intersect_context() -> ffi::RTCIntersectContext {
    ffi::RTCIntersectContext {
        flags: ffi::RTCIntersectContextFlags::RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT,
        filter: None,
        instID: [ffi::RTC_INVALID_GEOMETRY_ID; ffi::RTC_MAX_INSTANCE_LEVEL_COUNT as usize],
    }
}

/// The per-query context a user-geometry callback receives.
pub type QueryContext = ffi::RTCIntersectContext;

pub fn new_query_context() -> QueryContext {
    intersect_context()
}

/// The query context of a user-geometry intersect callback.
///
/// # Safety
/// `args` must be the arguments Embree passed to the callback.
pub unsafe fn query_context_of(args: &ffi::RTCIntersectFunctionNArguments) -> *mut QueryContext {
    args.context
}

/// Embree 3 takes "no hit" as the callback leaving the ray and hit untouched.
///
/// # Safety
/// `args` must be the arguments Embree passed to the callback.
pub unsafe fn miss(_args: &ffi::RTCIntersectFunctionNArguments) {}

fn empty_rayhit(
    origin: Vec3,
    direction: Vec3,
    t_near: f32,
    t_far: f32,
    tag: u32,
) -> ffi::RTCRayHit {
    ffi::RTCRayHit {
        ray: ffi::RTCRay {
            org_x: origin.x,
            org_y: origin.y,
            org_z: origin.z,
            tnear: t_near,
            dir_x: direction.x,
            dir_y: direction.y,
            dir_z: direction.z,
            time: 0.0,
            tfar: t_far,
            // Embree 3 ignores masks unless built with them; all bits set is right for both.
            mask: u32::MAX,
            // The ray's own random bits, which alpha filters read (coverage).
            id: tag,
            flags: 0,
        },
        hit: ffi::RTCHit {
            Ng_x: 0.0,
            Ng_y: 0.0,
            Ng_z: 0.0,
            u: 0.0,
            v: 0.0,
            primID: ffi::RTC_INVALID_GEOMETRY_ID,
            geomID: ffi::RTC_INVALID_GEOMETRY_ID,
            instID: [ffi::RTC_INVALID_GEOMETRY_ID; ffi::RTC_MAX_INSTANCE_LEVEL_COUNT as usize],
        },
    }
}

/// `rtcIntersect1` with a caller-made context (which user-geometry callbacks receive).
///
/// # Safety
/// `scene` must be a committed, live scene and `context` valid for the whole call.
pub unsafe fn intersect1_with_context(
    scene: ffi::RTCScene,
    context: *mut QueryContext,
    origin: Vec3,
    direction: Vec3,
    t_near: f32,
    t_far: f32,
) {
    let mut rayhit = empty_rayhit(origin, direction, t_near, t_far, 0);
    // SAFETY: guaranteed by the caller; `rayhit` lives on this frame for the call.
    unsafe { ffi::rtcIntersect1(scene, context, &mut rayhit) };
}

/// Closest hit of the ray `origin + t·direction`, t in (`t_near`, `t_far`), the ray
/// carrying `tag` for filters.
///
/// # Safety
/// `scene` must be a committed, live scene.
#[inline]
pub unsafe fn intersect1(
    scene: ffi::RTCScene,
    origin: Vec3,
    direction: Vec3,
    t_near: f32,
    t_far: f32,
    tag: u32,
) -> Option<RawHit> {
    let mut rayhit = empty_rayhit(origin, direction, t_near, t_far, tag);
    let mut context = intersect_context();
    // SAFETY: the caller guarantees a committed live scene; `context` and `rayhit` are
    // valid, exclusively borrowed and outlive the call, which does not retain them.
    unsafe { ffi::rtcIntersect1(scene, &mut context, &mut rayhit) };
    if rayhit.hit.geomID == ffi::RTC_INVALID_GEOMETRY_ID {
        return None;
    }
    Some(RawHit {
        t: rayhit.ray.tfar,
        primitive: rayhit.hit.primID,
        instance: rayhit.hit.instID[0],
        normal: Vec3::new(rayhit.hit.Ng_x, rayhit.hit.Ng_y, rayhit.hit.Ng_z),
        u: rayhit.hit.u,
        v: rayhit.hit.v,
    })
}

/// Whether anything lies on the ray `origin + t·direction`, t in (`t_near`, `t_far`):
/// `rtcOccluded1`, which stops at the first hit found (Embree marks it by setting tfar
/// to −∞).
///
/// # Safety
/// `scene` must be a committed, live scene.
#[inline]
pub unsafe fn occluded1(
    scene: ffi::RTCScene,
    origin: Vec3,
    direction: Vec3,
    t_near: f32,
    t_far: f32,
    tag: u32,
) -> bool {
    let mut ray = empty_rayhit(origin, direction, t_near, t_far, tag).ray;
    let mut context = intersect_context();
    // SAFETY: the caller guarantees a committed live scene; `context` and `ray` are valid,
    // exclusively borrowed and outlive the call, which does not retain them.
    unsafe { ffi::rtcOccluded1(scene, &mut context, &mut ray) };
    ray.tfar == f32::NEG_INFINITY
}

/// A point query's context with an empty instance stack: `rtcInitPointQueryContext` is an
/// inline C function that bindgen cannot translate, so it is written out here.
pub fn point_query_context() -> ffi::RTCPointQueryContext {
    ffi::RTCPointQueryContext {
        world2inst: [[0.0; 16]; ffi::RTC_MAX_INSTANCE_LEVEL_COUNT as usize],
        inst2world: [[0.0; 16]; ffi::RTC_MAX_INSTANCE_LEVEL_COUNT as usize],
        instID: [ffi::RTC_INVALID_GEOMETRY_ID; ffi::RTC_MAX_INSTANCE_LEVEL_COUNT as usize],
        instStackSize: 0,
    }
}
