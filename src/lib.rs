//! detp: global illumination by Density Estimation on the Tangent Plane (Lastra et al.),
//! with photons traced through glTF scenes by Intel Embree.
//!
//! Layers, imports pointing down only: `cli` (in the binary) → `report` / `generate` /
//! `render` → `estimate` (the pipeline: one call from points and options to irradiance,
//! standard errors and statistics; see its example) → `detp` / `reference` → `photon` →
//! `bvh` (a scene's Embree BVH with its alpha filter) → `scene` / `embree` → `geom`,
//! `atomic`. `embree` is the only module with `unsafe`.

pub mod atomic;
pub mod bvh;
pub mod detp;
pub mod embree;
pub mod estimate;
pub mod generate;
pub mod geom;
pub mod output;
pub mod photon;
pub mod reference;
pub mod render;
pub mod report;
pub mod scene;
