//! Procedural and published test scenes, produced as glTF documents: the Cornell box from
//! Cornell's measured data, the paper's kind of tree scene (§3), a forest of such trees
//! (instanced or baked), an interior lit by point lights close to its surfaces, and a
//! dining room cluttered with objects at millimetre-to-centimetre scale.
//!
//! Generators build an [`output::gltf_writer::GltfDocument`](crate::output::gltf_writer::GltfDocument)
//! and nothing else; they never touch the scene model or Embree, so what they write is
//! read back through the same loader as any user's file.

pub mod cornell;
pub mod dining;
pub mod forest;
#[cfg(test)]
mod mesh_checks;
pub mod room;
pub mod tree;
