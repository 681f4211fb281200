//! Discs as Embree user geometry in a second BVH: every segment traced through it meets
//! every disc it crosses.
//!
//! The bounds callback gives each disc its tight axis-aligned box, padded by 2⁻¹⁶ of its
//! size so that traversal rounding can only add candidates; the intersect callback tests
//! the candidate with the shared kernel ([`crate::geom::disc::crossing`]), hands each
//! crossing — the disc, the crossing point and the disc's tag, a value the caller gave it —
//! to the caller, and never reports a hit, so traversal goes on to the end of the segment
//! (tfar stays at the segment's end). The object BVH never splits user primitives, so
//! each disc is met at most once per segment.
//!
//! Each disc is kept with its tag in one 32-byte record aligned to 32 bytes, so that a
//! candidate costs one cache line, never two, and the caller's per-disc value comes with it.

use super::{ffi, version, Device, EmbreeError};
use crate::geom::disc::{crossing, Disc};
use glam::Vec3;
use std::ffi::c_void;

/// A disc and its tag: the record the callbacks read.
#[repr(C, align(32))]
#[derive(Debug, Clone, Copy)]
struct TaggedDisc {
    disc: Disc,
    tag: f32,
}

/// A crossing as the visitor gets it.
pub struct Crossing<'a> {
    /// The disc's index.
    pub index: u32,
    pub disc: &'a Disc,
    /// The crossing point relative to the disc's centre, and its squared distance from it.
    pub point: [f32; 3],
    pub distance_squared: f32,
    /// The disc's tag.
    pub tag: f32,
}

/// Discs in an Embree BVH.
pub struct DiscScene {
    _device: Device,
    raw: ffi::RTCScene,
    /// Read by the callbacks through the geometry's user pointer: boxed so its address is
    /// stable, and released only after the scene (see Drop).
    discs: Box<[TaggedDisc]>,
}

// SAFETY: the committed scene is immutable and Embree allows concurrent queries on it; the
// discs are only read. Per-query state lives in the caller's stack frame.
unsafe impl Send for DiscScene {}
// SAFETY: as for Send: `&DiscScene` only permits queries.
unsafe impl Sync for DiscScene {}

impl Drop for DiscScene {
    fn drop(&mut self) {
        // SAFETY: `raw` is released exactly once; no query can be running, since queries
        // borrow `self`. The discs box is dropped after this, when no callback can run.
        unsafe { ffi::rtcReleaseScene(self.raw) }
    }
}

/// What a query carries into the intersect callback. `base` must be first: Embree hands
/// the callback a pointer to it, which is cast back to the whole struct.
#[repr(C)]
pub(super) struct DiscQuery<'a> {
    pub base: version::QueryContext,
    pub origin: Vec3,
    pub direction: Vec3,
    pub t_end: f32,
    pub tests: u32,
    pub visit: &'a mut dyn FnMut(Crossing),
}

/// Relative padding of disc boxes and of the ray's far end: only adds candidates.
const PAD: f32 = 1.0 / 65536.0;

unsafe extern "C" fn disc_bounds(args: *const ffi::RTCBoundsFunctionArguments) {
    // SAFETY: Embree passes valid arguments; the user pointer is the discs' first element
    // (set in `DiscScene::new`) and primID is below the primitive count we declared.
    unsafe {
        let args = &*args;
        let disc = &(*(args.geometryUserPtr as *const TaggedDisc).add(args.primID as usize)).disc;
        let pad = PAD * (disc.radius + disc.centre.abs().max_element());
        let half = disc.half_extents() + Vec3::splat(pad);
        let (lo, hi) = (disc.centre - half, disc.centre + half);
        let out = &mut *args.bounds_o;
        out.lower_x = lo.x;
        out.lower_y = lo.y;
        out.lower_z = lo.z;
        out.upper_x = hi.x;
        out.upper_y = hi.y;
        out.upper_z = hi.z;
    }
}

unsafe extern "C" fn disc_intersect(args: *const ffi::RTCIntersectFunctionNArguments) {
    // SAFETY: Embree passes valid arguments for a single ray (N = 1: only rtcIntersect1 is
    // used on this scene); `context` is the `base` of the `DiscQuery` that `crossings`
    // built on its stack and that outlives the query; the user pointer and primID are as
    // in `disc_bounds`. Nothing here unwinds: the visitor only records.
    unsafe {
        let args = &*args;
        if args.N != 1 || *args.valid == 0 {
            return;
        }
        let query = &mut *(version::query_context_of(args) as *mut DiscQuery);
        let tagged = &*(args.geometryUserPtr as *const TaggedDisc).add(args.primID as usize);
        query.tests += 1;
        if let Some((point, distance_squared)) =
            crossing(query.origin, query.direction, query.t_end, &tagged.disc)
        {
            (query.visit)(Crossing {
                index: args.primID,
                disc: &tagged.disc,
                point,
                distance_squared,
                tag: tagged.tag,
            });
        }
        // No hit is ever reported, so traversal continues to the segment's end.
        version::miss(args);
    }
}

impl DiscScene {
    /// The BVH over `discs`, disc i tagged `tags[i]` (the two of the same length).
    pub fn new(device: &Device, discs: &[Disc], tags: &[f32]) -> Result<DiscScene, EmbreeError> {
        if discs.len() != tags.len() {
            return Err(EmbreeError::Input(format!(
                "{} discs with {} tags",
                discs.len(),
                tags.len()
            )));
        }
        if discs.len() > u32::MAX as usize - 1 {
            return Err(EmbreeError::Input("more than 2^32 - 1 discs".into()));
        }
        if discs
            .iter()
            .any(|d| !(d.centre.is_finite() && d.normal.is_finite() && d.radius.is_finite()))
        {
            return Err(EmbreeError::Input(
                "a disc has a non-finite centre, normal or radius".into(),
            ));
        }
        let discs: Box<[TaggedDisc]> = discs
            .iter()
            .zip(tags)
            .map(|(&disc, &tag)| TaggedDisc { disc, tag })
            .collect();
        // SAFETY: the device is live. The geometry's user pointer is the boxed discs, which
        // this DiscScene keeps (unmoved: a boxed slice's heap buffer never moves) until
        // after the scene is released; the callbacks only read it, within the count.
        let raw = unsafe {
            let raw = ffi::rtcNewScene(device.raw());
            device.take_error()?;
            if !discs.is_empty() {
                let geometry =
                    ffi::rtcNewGeometry(device.raw(), ffi::RTCGeometryType::RTC_GEOMETRY_TYPE_USER);
                ffi::rtcSetGeometryUserPrimitiveCount(geometry, discs.len() as u32);
                let user = discs.as_ptr() as *mut c_void;
                ffi::rtcSetGeometryUserData(geometry, user);
                ffi::rtcSetGeometryBoundsFunction(geometry, Some(disc_bounds), user);
                ffi::rtcSetGeometryIntersectFunction(geometry, Some(disc_intersect));
                ffi::rtcCommitGeometry(geometry);
                ffi::rtcAttachGeometry(raw, geometry);
                ffi::rtcReleaseGeometry(geometry);
            }
            // Robust traversal: no box is culled by the fast path's rounding.
            ffi::rtcSetSceneFlags(raw, ffi::RTCSceneFlags::RTC_SCENE_FLAG_ROBUST);
            ffi::rtcCommitScene(raw);
            raw
        };
        let scene = DiscScene {
            _device: device.clone(),
            raw,
            discs,
        };
        device.take_error()?;
        Ok(scene)
    }

    /// Discs in the scene.
    pub fn len(&self) -> usize {
        self.discs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.discs.is_empty()
    }

    /// Calls `visit` with every disc the segment crosses (by the shared kernel), in the
    /// order traversal meets them. Returns the number of ray–disc tests.
    pub fn crossings(
        &self,
        origin: Vec3,
        direction: Vec3,
        t_end: f32,
        visit: &mut dyn FnMut(Crossing),
    ) -> u32 {
        if self.discs.is_empty() || t_end.is_nan() || t_end < 0.0 {
            return 0;
        }
        let mut query = DiscQuery {
            base: version::new_query_context(),
            origin,
            direction,
            t_end,
            tests: 0,
            visit,
        };
        let t_far = t_end + PAD * (t_end + origin.abs().max_element());
        // SAFETY: the scene is committed and alive; `query` outlives the call and its
        // `base` is the first field of a #[repr(C)] struct, as the callback expects.
        unsafe {
            version::intersect1_with_context(
                self.raw,
                &mut query.base,
                origin,
                direction,
                0.0,
                t_far,
            )
        };
        query.tests
    }
}
