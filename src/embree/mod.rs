//! Safe wrapper over Intel Embree (3.13 from Debian 12, 4.x from Debian 13): the device,
//! the triangle scene that photons are traced through with closest-hit queries, and the
//! disc scene (user geometry) that segments are traced through to find every disc they
//! cross.
//!
//! This is the only module of detp with `unsafe` and FFI; every `unsafe` block says why it
//! is sound. It knows nothing of glTF, photons or estimators: it takes plain arrays and
//! answers plain hits; the disc callback calls the shared kernel in `geom::disc`. The differences between Embree major versions (query arguments, hit
//! reporting, ray masks) stay inside the version files (`v3.rs`, `v4.rs`; `build.rs` picks one),
//! so no other module changes behaviour with the linked version.

mod device;
mod discs;
mod ffi;
mod triangles;
#[cfg(embree3)]
mod v3;
#[cfg(embree3)]
use v3 as version;
#[cfg(embree4)]
mod v4;
#[cfg(embree4)]
use v4 as version;

pub use device::{Device, EmbreeError, CONFIG_VARIABLE};
pub use discs::{Crossing, DiscScene};
pub use triangles::{BuildQuality, Hit, HitFilter, InstancedMesh, TriangleMesh, TriangleScene};
