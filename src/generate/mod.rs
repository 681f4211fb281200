//! Procedural and published test scenes, produced as glTF documents: the Cornell box from
//! Cornell's measured data, the paper's kind of tree scene (§3), a forest of such trees
//! (instanced or baked), and an interior lit by point lights close to its surfaces.
//!
//! Generators build an [`output::gltf_writer::GltfDocument`](crate::output::gltf_writer::GltfDocument)
//! and nothing else; they never touch the scene model or Embree, so what they write is
//! read back through the same loader as any user's file.

pub mod cornell;
pub mod forest;
pub mod room;
pub mod tree;
