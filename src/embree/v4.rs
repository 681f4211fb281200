//! Embree 4 specifics: `rtcIntersect1` takes `RTCIntersectArguments` (whose context user
//! callbacks receive), `RTCHit` and the query context carry `instPrimID` (4.3, instance
//! arrays), geometry masks are on (default mask 1, so rays set all bits), and a
//! user-geometry callback reports a miss by clearing `valid`.

use super::{ffi, triangles::RawHit};
use glam::Vec3;

const LEVELS: usize = ffi::RTC_MAX_INSTANCE_LEVEL_COUNT as usize;

/// The per-query context a user-geometry callback receives.
pub type QueryContext = ffi::RTCRayQueryContext;

/// `rtcInitRayQueryContext`, an inline C function bindgen cannot translate.
pub fn new_query_context() -> QueryContext {
    ffi::RTCRayQueryContext {
        instID: [ffi::RTC_INVALID_GEOMETRY_ID; LEVELS],
        instPrimID: [ffi::RTC_INVALID_GEOMETRY_ID; LEVELS],
    }
}

/// `rtcInitIntersectArguments`, likewise inline in C, with the caller's context.
fn intersect_arguments(context: *mut QueryContext) -> ffi::RTCIntersectArguments {
    ffi::RTCIntersectArguments {
        flags: ffi::RTCRayQueryFlags::RTC_RAY_QUERY_FLAG_INCOHERENT,
        feature_mask: ffi::RTCFeatureFlags::RTC_FEATURE_FLAG_ALL,
        context,
        filter: None,
        intersect: None,
    }
}

/// The query context of a user-geometry intersect callback.
///
/// # Safety
/// `args` must be the arguments Embree passed to the callback.
pub unsafe fn query_context_of(args: &ffi::RTCIntersectFunctionNArguments) -> *mut QueryContext {
    args.context
}

/// Embree 4 takes "no hit" as the callback clearing the ray's `valid` entry.
///
/// # Safety
/// `args` must be the arguments Embree passed to the callback, for one ray (N = 1).
pub unsafe fn miss(args: &ffi::RTCIntersectFunctionNArguments) {
    // SAFETY: for N = 1, `valid` points at one int that the callback may write.
    unsafe { *args.valid = 0 };
}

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
            // Embree 4 masks geometry by default (geometry mask 1): accept every geometry.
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
            instID: [ffi::RTC_INVALID_GEOMETRY_ID; LEVELS],
            instPrimID: [ffi::RTC_INVALID_GEOMETRY_ID; LEVELS],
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
    let mut args = intersect_arguments(context);
    // SAFETY: guaranteed by the caller; `rayhit` and `args` live on this frame for the call.
    unsafe { ffi::rtcIntersect1(scene, &mut rayhit, &mut args) };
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
    let mut context = new_query_context();
    let mut args = intersect_arguments(&mut context);
    // SAFETY: the caller guarantees a committed live scene; `rayhit`, `context` and `args`
    // are valid, exclusively borrowed and outlive the call, which does not retain them.
    unsafe { ffi::rtcIntersect1(scene, &mut rayhit, &mut args) };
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
    let mut context = new_query_context();
    // `rtcInitOccludedArguments`, inline in C.
    let mut args = ffi::RTCOccludedArguments {
        flags: ffi::RTCRayQueryFlags::RTC_RAY_QUERY_FLAG_INCOHERENT,
        feature_mask: ffi::RTCFeatureFlags::RTC_FEATURE_FLAG_ALL,
        context: &mut context,
        filter: None,
        occluded: None,
    };
    // SAFETY: the caller guarantees a committed live scene; `ray`, `context` and `args`
    // are valid, exclusively borrowed and outlive the call, which does not retain them.
    unsafe { ffi::rtcOccluded1(scene, &mut ray, &mut args) };
    ray.tfar == f32::NEG_INFINITY
}

/// A point query's context with an empty instance stack: `rtcInitPointQueryContext` is an
/// inline C function that bindgen cannot translate, so it is written out here.
pub fn point_query_context() -> ffi::RTCPointQueryContext {
    ffi::RTCPointQueryContext {
        world2inst: [[0.0; 16]; ffi::RTC_MAX_INSTANCE_LEVEL_COUNT as usize],
        inst2world: [[0.0; 16]; ffi::RTC_MAX_INSTANCE_LEVEL_COUNT as usize],
        instID: [ffi::RTC_INVALID_GEOMETRY_ID; ffi::RTC_MAX_INSTANCE_LEVEL_COUNT as usize],
        instPrimID: [ffi::RTC_INVALID_GEOMETRY_ID; ffi::RTC_MAX_INSTANCE_LEVEL_COUNT as usize],
        instStackSize: 0,
    }
}
