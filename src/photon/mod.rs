//! Photon tracing: lights sampled in proportion to their power, diffuse bounces with
//! Russian roulette, and every path kept as ray segments (paper §2.1) in a compact
//! structure-of-arrays [`RaySet`], which can be saved to and read from a ray file.
//!
//! Uses the scene model and the Embree triangle scene; knows nothing of discs or
//! irradiance estimators, which consume its segments.

mod emit;
mod rayfile;
mod rays;
mod rng;
mod trace;

pub use emit::{cosine_hemisphere, EmissionSample, Emitter, EmitterTable};
pub use rayfile::{read_ray_file, write_ray_file, RayFileError, RayFileHeader, RAY_FILE_VERSION};
pub use rays::{RaySet, Segment, BYTES_PER_SEGMENT};
pub use rng::PhotonRng;
pub use trace::{
    trace_photons, trace_subset, trace_subset_into, PhotonSubset, TraceSettings, TraceStats,
    Tracer, TRACE_CHUNK,
};
