//! The clip stage's file: one shard's share of a sharded job's disc clipping
//! ([`crate::detp::clip::ClipShare`]), written by `--clip-share` and read by every trace
//! shard through `--clipped`, so that the job clips each disc once instead of once a
//! shard.
//!
//! Layout (version 1), all little-endian:
//!
//! | offset | size | field |
//! | --- | --- | --- |
//! | 0 | 8 | magic `DETPCLIP` |
//! | 8 | 4 | format version (u32, 1) |
//! | 12 | 4 | shard index I (u32) |
//! | 16 | 4 | shard count N (u32) |
//! | 20 | 4 | sectors K per disc (u32; 0: the run does not clip, nothing follows the description) |
//! | 24 | 8 | job digest (u64, [`super::partial::job_digest`]) |
//! | 32 | 8 | discs P of the run (u64) |
//! | 40 | 4 | disc radius d (f32, m) |
//! | 44 | 4 | 0 (reserved) |
//! | 48 | 8 | sector rays cast (u64) |
//! | 56 | 8 | description size m in bytes (u64) |
//! | 64 | m | description, JSON: the command, notes, statistics, phase times |
//! | … | | per disc i with i mod N = I, increasing: ⌈K/8⌉ bytes, bit k set where sector k's free radius is below d, then for those sectors in order its squared free radius (f32, m²); a sector not set is free to d |
//! | end | 8 | XXH3-64 of every byte before it |
//!
//! A disc nothing cuts takes ⌈K/8⌉ bytes (4 at 32 sectors), a disc cut all round 4 + 4K.
//! Files are written whole or not at all ([`crate::atomic`]); reading checks the checksum
//! and every size before it trusts a count. This module knows the file, not how the share
//! is computed.

use crate::detp::clip::ClipShare;
use serde_json::json;
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

pub const CLIP_FILE_VERSION: u32 = 1;
/// The first 8 bytes of every clip file.
pub const CLIP_FILE_MAGIC: &[u8; 8] = b"DETPCLIP";
const HEADER_BYTES: usize = 64;

/// A clip file as read: the job it belongs to and its share.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipFile {
    pub digest: u64,
    pub shard: (u32, u32),
    /// None when the run does not clip.
    pub share: Option<ClipShare>,
    pub description: serde_json::Value,
}

#[derive(Debug)]
pub struct ClipFileError {
    pub path: PathBuf,
    pub problem: String,
}

impl fmt::Display for ClipFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.problem)
    }
}

impl std::error::Error for ClipFileError {}

/// Writes shard `shard`'s `share` (None: the run does not clip) of the job `digest` to
/// `path`, atomically, with `description` (plain JSON: command, statistics).
pub fn write_clip_file(
    path: &Path,
    digest: u64,
    shard: (u32, u32),
    share: Option<&ClipShare>,
    description: &serde_json::Value,
) -> std::io::Result<()> {
    let text = serde_json::to_vec(description).expect("JSON of plain values");
    let (sectors, discs, radius, rays) = share.map_or((0, 0, 0.0, 0), |s| {
        (s.sectors, s.discs, s.radius, s.rays_cast)
    });
    let mut out = Vec::with_capacity(HEADER_BYTES + text.len() + 16);
    out.extend_from_slice(CLIP_FILE_MAGIC);
    out.extend_from_slice(&CLIP_FILE_VERSION.to_le_bytes());
    out.extend_from_slice(&shard.0.to_le_bytes());
    out.extend_from_slice(&shard.1.to_le_bytes());
    out.extend_from_slice(&sectors.to_le_bytes());
    out.extend_from_slice(&digest.to_le_bytes());
    out.extend_from_slice(&(discs as u64).to_le_bytes());
    out.extend_from_slice(&radius.to_bits().to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&rays.to_le_bytes());
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(&text);
    if let Some(share) = share {
        let k = share.sectors as usize;
        let free = radius * radius;
        for disc in share.free_squared.chunks_exact(k) {
            let mut mask = vec![0u8; k.div_ceil(8)];
            for (s, &f) in disc.iter().enumerate() {
                if f != free {
                    mask[s / 8] |= 1 << (s % 8);
                }
            }
            out.extend_from_slice(&mask);
            for &f in disc.iter().filter(|&&f| f != free) {
                out.extend_from_slice(&f.to_bits().to_le_bytes());
            }
        }
    }
    let checksum = xxhash_rust::xxh3::xxh3_64(&out);
    out.extend_from_slice(&checksum.to_le_bytes());
    crate::atomic::write_file(path, |f| f.write_all(&out))
}

/// Little-endian reads that fail instead of running past the end.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        let s = self.bytes.get(self.at..self.at.checked_add(n)?)?;
        self.at += n;
        Some(s)
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
}

/// Reads a clip file, checking its checksum, header and every count.
pub fn read_clip_file(path: &Path) -> Result<ClipFile, ClipFileError> {
    let fail = |problem: String| ClipFileError {
        path: path.to_path_buf(),
        problem,
    };
    let bytes = std::fs::read(path).map_err(|e| fail(format!("cannot read ({e})")))?;
    if bytes.len() < HEADER_BYTES + 8 || &bytes[..8] != CLIP_FILE_MAGIC {
        return Err(fail("not a detp clip file (no DETPCLIP header)".into()));
    }
    let (body, tail) = bytes.split_at(bytes.len() - 8);
    if xxhash_rust::xxh3::xxh3_64(body).to_le_bytes() != tail {
        return Err(fail(
            "damaged or truncated: the checksum does not match".into(),
        ));
    }
    let damaged = || fail("damaged: its counts run past its end".into());
    let mut r = Reader { bytes: body, at: 8 };
    let version = r.u32().ok_or_else(damaged)?;
    if version != CLIP_FILE_VERSION {
        return Err(fail(format!(
            "clip file version {version}; this detp reads version {CLIP_FILE_VERSION}"
        )));
    }
    let header = (|| {
        Some((
            r.u32()?,
            r.u32()?,
            r.u32()?,
            r.u64()?,
            r.u64()?,
            f32::from_bits(r.u32()?),
            r.u32()?,
            r.u64()?,
            r.u64()?,
        ))
    })();
    let (index, count, sectors, digest, discs, radius, reserved, rays, described) =
        header.ok_or_else(damaged)?;
    if count == 0 || index >= count || reserved != 0 {
        return Err(fail(format!(
            "shard {index}/{count} is not a valid clip share"
        )));
    }
    let text = r.take(described as usize).ok_or_else(damaged)?;
    let description: serde_json::Value =
        serde_json::from_slice(text).map_err(|e| fail(format!("damaged description ({e})")))?;
    let share = if sectors == 0 {
        None
    } else {
        let owned = (index as u64..discs).step_by(count as usize).count();
        let free_squared =
            read_free_squared(&mut r, owned, sectors as usize, radius).ok_or_else(damaged)?;
        Some(ClipShare {
            shard: (index, count),
            sectors,
            discs: discs as usize,
            radius,
            free_squared,
            rays_cast: rays,
        })
    };
    if r.at != body.len() {
        return Err(fail(format!(
            "damaged: {} bytes past its shares",
            body.len() - r.at
        )));
    }
    Ok(ClipFile {
        digest,
        shard: (index, count),
        share,
        description,
    })
}

/// The squared free radii of `owned` discs of `k` sectors, each disc a mask of the sectors
/// stored and their values (the others are free to `radius`); `None` where the counts
/// run past the file's end.
fn read_free_squared(r: &mut Reader, owned: usize, k: usize, radius: f32) -> Option<Vec<f32>> {
    // Every owned disc takes at least its mask: a count the file cannot hold is refused
    // before anything that large is allocated.
    if (owned as u128) * (k.div_ceil(8) as u128) > (r.bytes.len() - r.at) as u128 {
        return None;
    }
    let free = radius * radius;
    let mut free_squared = Vec::with_capacity(owned * k);
    for _ in 0..owned {
        let mask = r.take(k.div_ceil(8))?.to_vec();
        for s in 0..k {
            if mask[s / 8] & (1 << (s % 8)) != 0 {
                free_squared.push(f32::from_bits(r.u32()?));
            } else {
                free_squared.push(free);
            }
        }
    }
    Some(free_squared)
}

/// The description a clip file records: the command and the stage's statistics.
pub fn description(
    command: &[String],
    stats: &serde_json::Map<String, serde_json::Value>,
    phases: &serde_json::Map<String, serde_json::Value>,
) -> serde_json::Value {
    json!({"command": command, "stats": stats, "phases": phases})
}

#[cfg(test)]
mod tests {
    use super::*;

    fn share() -> ClipShare {
        let d2 = 0.25f32 * 0.25;
        // Disc 1 of 3 (shard 1/2) is the only one owned, cut in sectors 0 and 9 of 10.
        let mut free = vec![d2; 10];
        free[0] = 0.01;
        free[9] = 0.0;
        ClipShare {
            shard: (1, 2),
            sectors: 10,
            discs: 3,
            radius: 0.25,
            free_squared: free,
            rays_cast: 193,
        }
    }

    #[test]
    fn a_share_reads_back_bit_for_bit_and_damage_is_refused() {
        let dir = std::env::temp_dir().join(format!("detp-clip-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.clip");
        let s = share();
        write_clip_file(&path, 42, (1, 2), Some(&s), &json!({"command": ["x"]})).unwrap();
        let read = read_clip_file(&path).unwrap();
        assert_eq!(read.share.as_ref(), Some(&s));
        assert_eq!((read.digest, read.shard), (42, (1, 2)));
        // Two mask bytes and two radii for the one disc.
        let header_and_text = HEADER_BYTES
            + serde_json::to_vec(&json!({"command": ["x"]}))
                .unwrap()
                .len();
        let size = std::fs::metadata(&path).unwrap().len() as usize;
        assert_eq!(size, header_and_text + 2 + 8 + 8);
        let mut bytes = std::fs::read(&path).unwrap();
        bytes[header_and_text + 3] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        let e = read_clip_file(&path).unwrap_err();
        assert!(e.problem.contains("checksum"), "{e}");
        std::fs::write(&path, &bytes[..40]).unwrap();
        assert!(read_clip_file(&path)
            .unwrap_err()
            .problem
            .contains("not a detp clip file"));
        write_clip_file(&path, 7, (0, 3), None, &json!({})).unwrap();
        assert_eq!(read_clip_file(&path).unwrap().share, None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
