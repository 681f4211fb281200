//! Resolves a glTF file's buffers: the GLB binary chunk, base64 `data:` URIs, and files
//! beside the scene. Refuses network URIs (never fetched) and paths that leave the
//! scene's folder unless explicitly allowed, and checks declared sizes against what is
//! really there before allocating. An `EXT_meshopt_compression` fallback buffer is not
//! read: only compressed views refer to it, and it may have no data at all.

use super::SceneError;
use base64::Engine;
use std::path::{Component, Path};

/// Reads every buffer of `document` into memory, in index order.
pub fn load_buffers(
    path: &Path,
    document: &gltf::Document,
    blob: Option<Vec<u8>>,
    allow_external_files: bool,
) -> Result<Vec<Vec<u8>>, SceneError> {
    let folder = path.parent().unwrap_or(Path::new("."));
    let mut blob = blob;
    let mut buffers = Vec::new();
    for buffer in document.buffers() {
        if super::meshopt::is_fallback(&buffer) {
            buffers.push(Vec::new());
            continue;
        }
        let declared = buffer.length();
        let what = format!("buffer {}", buffer.index());
        let data = match buffer.source() {
            gltf::buffer::Source::Bin => blob.take().ok_or_else(|| {
                SceneError::new(
                    path,
                    format!("{what} refers to a GLB binary chunk that is absent"),
                )
            })?,
            gltf::buffer::Source::Uri(uri) => read_uri(folder, uri, declared, allow_external_files)
                .map_err(|problem| SceneError::new(path, format!("{what}: {problem}")))?,
        };
        if data.len() < declared {
            return Err(SceneError::new(
                path,
                format!(
                    "{what} declares {declared} bytes but holds only {}",
                    data.len()
                ),
            ));
        }
        buffers.push(data);
    }
    Ok(buffers)
}

pub(super) fn read_uri(
    folder: &Path,
    uri: &str,
    declared: usize,
    allow_external_files: bool,
) -> Result<Vec<u8>, String> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (_, payload) = rest
            .split_once(";base64,")
            .ok_or("a data: URI without ';base64,' is not supported")?;
        // Base64 holds 3 bytes per 4 characters: a far larger declared size is a lie.
        if declared > payload.len() / 4 * 3 + 3 {
            return Err(format!(
                "declares {declared} bytes but its data: URI holds at most {}",
                payload.len() / 4 * 3
            ));
        }
        return base64::engine::general_purpose::STANDARD
            .decode(payload.trim_end())
            .map_err(|e| format!("invalid base64 in data: URI ({e})"));
    }
    if let Some((scheme, _)) = uri.split_once(':') {
        if scheme.len() > 1
            && scheme
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "+.-".contains(c))
        {
            return Err(format!(
                "URI '{uri}' uses the '{scheme}:' scheme; detp reads only files beside the scene \
                 and data: URIs, and never fetches from the network"
            ));
        }
    }
    let decoded =
        urlencoding::decode(uri).map_err(|_| format!("URI '{uri}' is not valid UTF-8"))?;
    let relative = Path::new(decoded.as_ref());
    let escapes = relative.is_absolute()
        || relative.components().any(|c| {
            matches!(
                c,
                Component::ParentDir | Component::RootDir | Component::Prefix(_)
            )
        });
    if escapes && !allow_external_files {
        return Err(format!(
            "URI '{uri}' points outside the scene's folder; pass --allow-external-files to read it"
        ));
    }
    let file = folder.join(relative);
    let size = std::fs::metadata(&file)
        .map_err(|e| format!("cannot read '{}' ({e})", file.display()))?
        .len();
    if (size as u128) < declared as u128 {
        return Err(format!(
            "declares {declared} bytes but '{}' holds only {size}",
            file.display()
        ));
    }
    std::fs::read(&file).map_err(|e| format!("cannot read '{}' ({e})", file.display()))
}
