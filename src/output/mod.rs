//! Files detp writes: glTF/GLB documents (generated scenes, lit scenes), rendered images
//! (EXR, PNG preview) and the compare plots.
//!
//! Writers take plain data and write it atomically (temporary file, then rename); they
//! make no decisions about light transport.

pub mod gltf_writer;
pub mod image;
pub mod lit;
pub mod plot;
