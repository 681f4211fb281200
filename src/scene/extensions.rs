//! Which glTF extensions detp reads: a file that requires any other is refused with the
//! extension named and a way to convert it, before the glTF crate's validation can give a
//! vaguer message; optional extensions detp ignores are listed for `detp info`. It reads
//! the extension lists only, never the data they describe.

use super::SceneError;
use std::path::Path;

/// Extensions detp reads (or, for a texture transform, accepts as required).
pub(super) const READ: &[&str] = &[
    "KHR_mesh_quantization",
    super::meshopt::EXTENSION,
    "KHR_texture_transform",
    "KHR_materials_emissive_strength",
    "KHR_lights_punctual",
];

/// Refuses a file whose `extensionsRequired` names one detp does not read.
pub(super) fn check_required(path: &Path, document: &gltf::Document) -> Result<(), SceneError> {
    let unread: Vec<&str> = document
        .extensions_required()
        .filter(|e| !READ.contains(e))
        .collect();
    let Some(first) = unread.first() else {
        return Ok(());
    };
    let what = if unread.len() == 1 {
        format!("the file requires the glTF extension {first}")
    } else {
        format!(
            "the file requires the glTF extensions {}",
            unread.join(", ")
        )
    };
    let way_out = unread
        .iter()
        .map(|e| way_out(e))
        .collect::<Vec<_>>()
        .join("; ");
    Err(SceneError::new(
        path,
        format!("{what}, which detp does not read: {way_out}"),
    ))
}

/// How to make a file without the extension.
fn way_out(extension: &str) -> String {
    match extension {
        "KHR_draco_mesh_compression" => "decompress its Draco meshes first, e.g. \
            `npx @gltf-transform/cli copy in.glb out.glb` (glTF-Transform decodes Draco as it \
            reads), or re-export it without Draco"
            .into(),
        "KHR_texture_basisu" | "EXT_texture_webp" | "EXT_texture_avif" | "MSFT_texture_dds" => {
            format!("re-export it with PNG or JPEG textures instead of {extension}")
        }
        _ => format!("re-export it without {extension} (e.g. from Blender or glTF-Transform)"),
    }
}

/// The file's `extensionsUsed` that detp does not read, in the file's order.
pub(super) fn ignored(document: &gltf::Document) -> Vec<String> {
    document
        .extensions_used()
        .filter(|e| !READ.contains(e))
        .map(String::from)
        .collect()
}

/// Whether a file declares `KHR_mesh_quantization`, which allows integer vertex attributes
/// (the extension must be required; a file that lists it only as used is read alike).
pub(super) fn quantized(document: &gltf::Document) -> bool {
    document
        .extensions_required()
        .chain(document.extensions_used())
        .any(|e| e == "KHR_mesh_quantization")
}
