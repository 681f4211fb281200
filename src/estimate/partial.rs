//! Shards of a run and the partial-sums file they write: what one shard of a run
//! computed, for `detp merge` to combine into exactly what the whole run gives.
//!
//! A shard I of N takes the run's photon batches b with b mod N = I (a run has 16
//! interleaved batches unless it asks for more, so N ≤ the batch count), and the direct
//! light of the points i with i mod N = I: per-point work is split like the per-photon
//! work, so no shard waits on one that also lights every point. Every shard derives the
//! same radius, method and disc supports (all deterministic from the scene, points and
//! options); shard 0 carries the support areas.
//!
//! Layout (version 4), all little-endian:
//!
//! | offset | size | field |
//! | --- | --- | --- |
//! | 0 | 8 | magic `DETPPART` |
//! | 8 | 4 | format version (u32, 1) |
//! | 12 | 4 | shard index I (u32) |
//! | 16 | 4 | shard count N (u32) |
//! | 20 | 4 | photon batches B of the run (u32) |
//! | 24 | 8 | job digest (u64, [`job_digest`]) |
//! | 32 | 8 | points P (u64) |
//! | 40 | 4 | batches held h (u32) |
//! | 44 | 4 | flags (u32): bit 0 the support areas follow (shard 0), bit 1 the direct light of the shard's points follows, bit 2 each point's radius is chosen from its crossings, bit 3 the paths of the shard's points by other geometry follow |
//! | 48 | 4 | nested radii L a disc counts at (u32, 1 to 8) |
//! | 52 | 4 | 0 (reserved) |
//! | 56 | 8 | description size m in bytes (u64) |
//! | 64 | m | description, JSON: the command to rerun, photons, method, radius, the Embree kernels that traced it, notes, statistics, counts, phase times |
//! | 64 + m | 4h | the batches held (u32 each, increasing) |
//! | … | 24 P L h | per batch held, per point and ring: Σ power of the crossing segments r, g, b (f64, W) |
//! | … | 8 P L | with bit 0: each point's support area per level (f64, m²) |
//! | … | 48 Pᵢ | with bit 1, for the shard's Pᵢ points (i mod N = I, increasing): their direct irradiance r, g, b, then their standard errors r, g, b (f64, W/m²) |
//! | … | 48 Pᵢ | with bit 3, for the same points: their path-traced irradiance r, g, b, then their standard errors r, g, b (f64, W/m²; 0 where a point took no paths) |
//! | end | 8 | XXH3-64 of every byte before it |
//!
//! Files are written whole or not at all ([`crate::atomic`]); reading checks the size the
//! header implies against the file before allocating, and the checksum. This module
//! knows the pipeline's parts, not how they are computed or combined.

use super::direct::DirectLight;
use super::near::{NearCounts, NearPaths};
use super::radius::RadiusRule;
use super::Options;
use crate::detp::clip::MAX_LEVELS;
use crate::detp::points::Points;
use crate::detp::Method;
use crate::scene::Scene;
use glam::DVec3;
use serde_json::json;
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

pub const PARTIAL_FILE_VERSION: u32 = 4;
const MAGIC: &[u8; 8] = b"DETPPART";
const HEADER_BYTES: usize = 64;

/// Which batches one machine traces: shard `index` of `count` takes the batches b with
/// b mod count = index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    /// The whole run on one machine.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// The batches of a run of `batches` that this shard traces, in increasing order.
    pub fn batches(&self, batches: usize) -> impl Iterator<Item = usize> {
        (self.index as usize..batches).step_by(self.count.max(1) as usize)
    }

    /// Whether this shard carries the per-point data every shard derives alike (the
    /// support areas).
    pub fn carries_shared(&self) -> bool {
        self.index == 0
    }

    /// The points of `count` whose per-point work (direct light) this shard does: i with
    /// i mod N = I, increasing.
    pub fn points(&self, count: usize) -> impl Iterator<Item = usize> {
        (self.index as usize..count).step_by(self.count.max(1) as usize)
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(text: &str) -> Result<Shard, String> {
        let bad = || format!("'{text}' is not a shard: give I/N with 0 ≤ I < N, e.g. 0/4");
        let (i, n) = text.trim().split_once('/').ok_or_else(bad)?;
        let index: u32 = i.trim().parse().map_err(|_| bad())?;
        let count: u32 = n.trim().parse().map_err(|_| bad())?;
        if index < count {
            Ok(Shard { index, count })
        } else {
            Err(bad())
        }
    }
}

/// Counts a part adds to the run's statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PartCounts {
    pub tests: u64,
    pub crossings: u64,
    pub photons_traced: u64,
    pub segments_traced: u64,
    pub stored_segments: u64,
}

impl PartCounts {
    pub fn add(&mut self, other: &PartCounts) {
        self.tests += other.tests;
        self.crossings += other.crossings;
        self.photons_traced += other.photons_traced;
        self.segments_traced += other.segments_traced;
        self.stored_segments += other.stored_segments;
    }
}

/// The per-point data every shard derives but only shard 0 carries.
#[derive(Debug, Clone, PartialEq)]
pub struct Shared {
    /// Each point's support area per level (point-major, m²).
    pub areas: Vec<f64>,
}

/// What one shard of a run computed.
#[derive(Debug, Clone, PartialEq)]
pub struct Partial {
    pub shard: Shard,
    /// Photon batches of the run.
    pub batches: usize,
    /// Photons of the run.
    pub photons: u64,
    pub points: usize,
    pub method: Method,
    /// Outer disc radius (m).
    pub radius: f32,
    /// Nested radii d/2ˡ each disc counts its crossings at.
    pub levels: usize,
    pub rule: RadiusRule,
    /// Each photon's emitted power (W, RGB).
    pub photon_power: DVec3,
    pub streamed: bool,
    pub from_ray_file: bool,
    /// The Embree kernels that traced it ([`crate::embree::Device::kernels`]).
    pub kernels: String,
    pub notes: Vec<String>,
    /// Statistics fixed before tracing.
    pub setup_stats: serde_json::Map<String, serde_json::Value>,
    pub counts: PartCounts,
    /// The index's report after the last batch this part queried, with that batch.
    pub index_report: Option<(usize, serde_json::Value)>,
    /// Seconds per phase of this part.
    pub phases: serde_json::Map<String, serde_json::Value>,
    pub shared: Option<Shared>,
    /// The direct light of this shard's points ([`Shard::points`]), in their order; None
    /// with `--direct detp`.
    pub direct: Option<DirectLight>,
    /// The paths of this shard's points by other geometry, in their order; None where the
    /// run takes none.
    pub near: Option<NearPaths>,
    /// `(b, power)`: batch b's Σ crossing power per point and ring (W, RGB; point-major),
    /// batches increasing.
    pub sums: Vec<(usize, Vec<DVec3>)>,
}

/// A partial file as read: the job it belongs to and its part.
#[derive(Debug, Clone, PartialEq)]
pub struct PartialFile {
    pub digest: u64,
    /// The command line that made it, without its `--shard`, `--out` and `--stats`.
    pub command: Vec<String>,
    pub part: Partial,
}

#[derive(Debug)]
pub struct PartialFileError {
    pub path: PathBuf,
    pub problem: String,
}

impl fmt::Display for PartialFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.problem)
    }
}

impl std::error::Error for PartialFileError {}

/// Identifies a job: the scene's content, the points (frame positions, normals and world
/// coordinates), the command and every option that changes the result.
pub fn job_digest(scene: &Scene, points: &Points, options: &Options, command: &str) -> u64 {
    let mut h = xxhash_rust::xxh3::Xxh3::new();
    h.update(&PARTIAL_FILE_VERSION.to_le_bytes());
    h.update(command.as_bytes());
    h.update(&scene.content_hash().to_le_bytes());
    h.update(&(points.len() as u64).to_le_bytes());
    for v in points.positions.iter().chain(&points.normals) {
        for x in v.to_array() {
            h.update(&x.to_bits().to_le_bytes());
        }
    }
    for w in &points.world {
        for x in w.to_array() {
            h.update(&x.to_bits().to_le_bytes());
        }
    }
    // Debug forms are exact for these (integers, and floats printed to round trip).
    let settings = format!(
        "{:?}|{}|{}|{}|{}|{}|{:?}|{}|{}|{:?}|{}|{}|{}",
        options.method,
        options.photons,
        options.radius,
        options.seed,
        options.max_bounces,
        options.q,
        options.octree_depth,
        options.k,
        options.direct,
        options.direct_samples,
        options.clip_sectors,
        options.batches,
        options.near_paths,
    );
    h.update(settings.as_bytes());
    h.digest()
}

fn vectors(out: &mut Vec<u8>, values: &[DVec3]) {
    for v in values {
        for x in v.to_array() {
            out.extend_from_slice(&x.to_le_bytes());
        }
    }
}

/// Writes `part` of the job `digest` (made by `command`) to `path`, atomically.
pub fn write_partial_file(
    path: &Path,
    digest: u64,
    command: &[String],
    part: &Partial,
) -> std::io::Result<()> {
    let description = json!({
        "command": command,
        "photons": part.photons,
        "method": part.method.name(),
        "radius_m": part.radius,
        "photon_power_w": part.photon_power.to_array(),
        "streamed": part.streamed,
        "from_ray_file": part.from_ray_file,
        "kernels": part.kernels,
        "notes": part.notes,
        "setup_stats": part.setup_stats,
        "counts": [part.counts.tests, part.counts.crossings, part.counts.photons_traced,
                   part.counts.segments_traced, part.counts.stored_segments],
        "index_report": part.index_report,
        "phases": part.phases,
        "direct_counts": part.direct.as_ref().map(|d| [d.shadow_rays, d.area_samples]),
        "near_counts": part.near.as_ref().map(|n| n.counts.to_array()),
    });
    let description = serde_json::to_vec(&description).expect("JSON of plain values");
    let flags = u32::from(part.shared.is_some())
        | if part.direct.is_some() { 2 } else { 0 }
        | if part.rule == RadiusRule::PerPoint {
            4
        } else {
            0
        }
        | if part.near.is_some() { 8 } else { 0 };
    let mut out = Vec::with_capacity(
        HEADER_BYTES
            + description.len()
            + part.sums.len() * (4 + 24 * part.points * part.levels)
            + 64,
    );
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&PARTIAL_FILE_VERSION.to_le_bytes());
    out.extend_from_slice(&part.shard.index.to_le_bytes());
    out.extend_from_slice(&part.shard.count.to_le_bytes());
    out.extend_from_slice(&(part.batches as u32).to_le_bytes());
    out.extend_from_slice(&digest.to_le_bytes());
    out.extend_from_slice(&(part.points as u64).to_le_bytes());
    out.extend_from_slice(&(part.sums.len() as u32).to_le_bytes());
    out.extend_from_slice(&flags.to_le_bytes());
    out.extend_from_slice(&(part.levels as u32).to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&(description.len() as u64).to_le_bytes());
    out.extend_from_slice(&description);
    for (b, _) in &part.sums {
        out.extend_from_slice(&(*b as u32).to_le_bytes());
    }
    for (_, power) in &part.sums {
        vectors(&mut out, power);
    }
    if let Some(shared) = &part.shared {
        for a in &shared.areas {
            out.extend_from_slice(&a.to_le_bytes());
        }
    }
    if let Some(d) = &part.direct {
        vectors(&mut out, &d.irradiance);
        vectors(&mut out, &d.standard_error);
    }
    if let Some(n) = &part.near {
        vectors(&mut out, &n.irradiance);
        vectors(&mut out, &n.standard_error);
    }
    let checksum = xxhash_rust::xxh3::xxh3_64(&out);
    out.extend_from_slice(&checksum.to_le_bytes());
    crate::atomic::write_file(path, |f| f.write_all(&out))
}

/// Little-endian reads from a byte slice whose size was checked up front.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Cursor<'_> {
    fn take(&mut self, n: usize) -> &[u8] {
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        s
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take(4).try_into().expect("4 bytes"))
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take(8).try_into().expect("8 bytes"))
    }
    fn f64(&mut self) -> f64 {
        f64::from_bits(self.u64())
    }
    fn vectors(&mut self, n: usize) -> Vec<DVec3> {
        (0..n)
            .map(|_| DVec3::new(self.f64(), self.f64(), self.f64()))
            .collect()
    }
}

/// Bytes read at a time while a file's checksum is computed.
const CHECK_CHUNK: usize = 1 << 20;

/// An opened partial file: everything but its batch sums, which
/// [`OpenPartialFile::read_sums`] reads a block of points at a time, so that a merge holds
/// one block of every part instead of every part whole.
#[derive(Debug)]
pub struct OpenPartialFile {
    /// The job and the part, with no sums read yet (`part.sums` empty).
    pub file: PartialFile,
    /// The batches the part holds, increasing.
    pub held: Vec<usize>,
    path: PathBuf,
    /// Byte offset of the sums.
    sums_at: u64,
}

impl OpenPartialFile {
    /// Batch by batch held, the sums of `points` (each point's L rings): `(b, power)`.
    pub fn read_sums(
        &self,
        points: std::ops::Range<usize>,
    ) -> Result<Vec<(usize, Vec<DVec3>)>, PartialFileError> {
        use std::io::{Read, Seek, SeekFrom};
        let fail = |e: std::io::Error| PartialFileError {
            path: self.path.clone(),
            problem: format!("cannot read ({e})"),
        };
        let part = &self.file.part;
        let row = 24 * part.levels as u64;
        let batch_bytes = row * part.points as u64;
        let mut f = std::fs::File::open(&self.path).map_err(fail)?;
        let mut buffer = vec![0u8; (row as usize) * points.len()];
        let mut out = Vec::with_capacity(self.held.len());
        for (h, &b) in self.held.iter().enumerate() {
            let at = self.sums_at + h as u64 * batch_bytes + row * points.start as u64;
            f.seek(SeekFrom::Start(at)).map_err(fail)?;
            f.read_exact(&mut buffer).map_err(fail)?;
            let mut c = Cursor {
                bytes: &buffer,
                at: 0,
            };
            out.push((b, c.vectors(points.len() * part.levels)));
        }
        Ok(out)
    }
}

/// Reads a partial file whole, checking its size, checksum and contents.
pub fn read_partial_file(path: &Path) -> Result<PartialFile, PartialFileError> {
    let open = open_partial_file(path)?;
    let sums = open.read_sums(0..open.file.part.points)?;
    let mut file = open.file;
    file.part.sums = sums;
    Ok(file)
}

/// Opens a partial file: checks its size against its header and its checksum (reading it
/// through once, a chunk at a time), and reads all of it but the batch sums.
pub fn open_partial_file(path: &Path) -> Result<OpenPartialFile, PartialFileError> {
    use std::io::{Read, Seek, SeekFrom};
    let fail = |problem: String| PartialFileError {
        path: path.to_path_buf(),
        problem,
    };
    let io = |e: std::io::Error| fail(format!("cannot read ({e})"));
    let mut f = std::fs::File::open(path).map_err(io)?;
    let size = f.metadata().map_err(io)?.len();
    let (header, bytes) = Header::read(&mut f, size).map_err(fail)?;
    verify_checksum(&mut f, &bytes, size).map_err(fail)?;
    if header.count == 0
        || header.index >= header.count
        || header.batches < 2
        || header.held as usize > header.batches
    {
        return Err(fail(format!(
            "shard {}/{} of {} batches holding {} is not a valid part",
            header.index, header.count, header.batches, header.held
        )));
    }
    let (held, described_bytes) = (header.held, header.described);
    // Everything before the sums, then everything after them.
    let mut read_at = |at: u64, n: usize| -> Result<Vec<u8>, PartialFileError> {
        let mut bytes = vec![0u8; n];
        f.seek(SeekFrom::Start(at)).map_err(io)?;
        f.read_exact(&mut bytes).map_err(io)?;
        Ok(bytes)
    };
    let front = read_at(
        HEADER_BYTES as u64,
        described_bytes as usize + 4 * held as usize,
    )?;
    let sums_at = HEADER_BYTES as u64 + described_bytes + 4 * held;
    let back_at = sums_at + held * 24 * header.slots() as u64;
    let back = read_at(back_at, (size - 8 - back_at) as usize)?;
    let mut c = Cursor {
        bytes: &front,
        at: 0,
    };
    let text = c.take(described_bytes as usize);
    let d: serde_json::Value =
        serde_json::from_slice(text).map_err(|e| fail(format!("damaged description ({e})")))?;
    let described = Described::of(&d)
        .map_err(|what| fail(format!("damaged description: no valid '{what}'")))?;
    let mut held_batches = Vec::with_capacity(held as usize);
    for _ in 0..held {
        let b = c.u32() as usize;
        if b >= header.batches || held_batches.last().is_some_and(|&last| last >= b) {
            return Err(fail(format!("batch {b} is out of order or range")));
        }
        held_batches.push(b);
    }
    let slots = header.points as usize * header.levels as usize;
    let mut c = Cursor {
        bytes: &back,
        at: 0,
    };
    let shared = (header.flags & 1 != 0).then(|| Shared {
        areas: (0..slots).map(|_| c.f64()).collect(),
    });
    let owned = header.owned() as usize;
    let direct = (header.flags & 2 != 0).then(|| DirectLight {
        irradiance: c.vectors(owned),
        standard_error: c.vectors(owned),
        shadow_rays: described.direct_counts[0],
        area_samples: described.direct_counts[1],
    });
    let near = (header.flags & 8 != 0).then(|| NearPaths {
        irradiance: c.vectors(owned),
        standard_error: c.vectors(owned),
        counts: NearCounts::from_array(described.near_counts),
    });
    let command = described.command.clone();
    let part = described.into_part(&header, shared, direct, near);
    Ok(OpenPartialFile {
        file: PartialFile {
            digest: header.digest,
            command,
            part,
        },
        held: held_batches,
        path: path.to_path_buf(),
        sums_at,
    })
}

/// A partial file's fixed-size header, checked against the file's size.
struct Header {
    index: u32,
    count: u32,
    batches: usize,
    digest: u64,
    points: u64,
    held: u64,
    flags: u32,
    levels: u32,
    /// Zero in every valid file.
    reserved: u32,
    /// Bytes of the JSON description.
    described: u64,
}

impl Header {
    /// Reads the header of a file of `size` bytes and checks that the rest of the file is
    /// as long as it says: the header and its bytes, or what is wrong.
    fn read(f: &mut std::fs::File, size: u64) -> Result<(Header, [u8; HEADER_BYTES]), String> {
        use std::io::Read;
        let mut bytes = [0u8; HEADER_BYTES];
        if size < (HEADER_BYTES + 8) as u64
            || f.read_exact(&mut bytes).is_err()
            || &bytes[..8] != MAGIC
        {
            return Err("not a detp partial file (no DETPPART header)".into());
        }
        let mut c = Cursor {
            bytes: &bytes,
            at: 8,
        };
        let version = c.u32();
        if version != PARTIAL_FILE_VERSION {
            return Err(format!(
                "partial file version {version}; this detp reads version {PARTIAL_FILE_VERSION}"
            ));
        }
        let header = Header {
            index: c.u32(),
            count: c.u32(),
            batches: c.u32() as usize,
            digest: c.u64(),
            points: c.u64(),
            held: u64::from(c.u32()),
            flags: c.u32(),
            levels: c.u32(),
            reserved: c.u32(),
            described: c.u64(),
        };
        let (shared, direct, near) = (
            header.flags & 1 != 0,
            header.flags & 2 != 0,
            header.flags & 8 != 0,
        );
        let slots = header.slots();
        // Sizes in u128, so that no header, however damaged, overflows them.
        let expected = HEADER_BYTES as u128
            + u128::from(header.described)
            + u128::from(header.held) * (4 + 24 * slots)
            + if shared { 8 * slots } else { 0 }
            + 48 * u128::from(header.owned()) * u128::from(u8::from(direct) + u8::from(near))
            + 8;
        let levels_valid = (1..=MAX_LEVELS as u32).contains(&header.levels) && header.reserved == 0;
        if expected != u128::from(size) || header.flags > 15 || !levels_valid {
            return Err(format!(
                "damaged or truncated: the header implies {expected} bytes, the file has {size}"
            ));
        }
        Ok((header, bytes))
    }

    /// Ring sums per batch: points × levels.
    fn slots(&self) -> u128 {
        u128::from(self.points) * u128::from(self.levels)
    }

    /// Points this shard owns (its direct light's and paths').
    fn owned(&self) -> u64 {
        if self.count > 0 && self.points > u64::from(self.index) {
            (self.points - u64::from(self.index) - 1) / u64::from(self.count) + 1
        } else {
            0
        }
    }
}

/// Checks a file's trailing checksum over all bytes before it, reading it through a chunk
/// at a time after its `header`: what is wrong, if anything.
fn verify_checksum(
    f: &mut std::fs::File,
    header: &[u8; HEADER_BYTES],
    size: u64,
) -> Result<(), String> {
    use std::io::Read;
    let io = |e: std::io::Error| format!("cannot read ({e})");
    let mut hasher = xxhash_rust::xxh3::Xxh3::new();
    hasher.update(header);
    let mut chunk = vec![0u8; CHECK_CHUNK];
    let mut left = size - HEADER_BYTES as u64 - 8;
    while left > 0 {
        let n = left.min(CHECK_CHUNK as u64) as usize;
        f.read_exact(&mut chunk[..n]).map_err(io)?;
        hasher.update(&chunk[..n]);
        left -= n as u64;
    }
    let mut tail = [0u8; 8];
    f.read_exact(&mut tail).map_err(io)?;
    if hasher.digest().to_le_bytes() != tail {
        return Err("damaged: the checksum does not match".into());
    }
    Ok(())
}

/// What a partial file's JSON description holds.
struct Described {
    command: Vec<String>,
    method: Method,
    photons: u64,
    radius: f32,
    photon_power: DVec3,
    streamed: bool,
    from_ray_file: bool,
    kernels: String,
    notes: Vec<String>,
    setup_stats: serde_json::Map<String, serde_json::Value>,
    counts: PartCounts,
    index_report: Option<(usize, serde_json::Value)>,
    phases: serde_json::Map<String, serde_json::Value>,
    direct_counts: [u64; 2],
    near_counts: [u64; 4],
}

impl Described {
    /// The part the description and `header` describe, holding `shared`, `direct` and
    /// `near`, and no sums yet.
    fn into_part(
        self,
        header: &Header,
        shared: Option<Shared>,
        direct: Option<DirectLight>,
        near: Option<NearPaths>,
    ) -> Partial {
        Partial {
            shard: Shard {
                index: header.index,
                count: header.count,
            },
            batches: header.batches,
            photons: self.photons,
            points: header.points as usize,
            method: self.method,
            radius: self.radius,
            levels: header.levels as usize,
            photon_power: self.photon_power,
            rule: if header.flags & 4 != 0 {
                RadiusRule::PerPoint
            } else {
                RadiusRule::Fixed
            },
            streamed: self.streamed,
            from_ray_file: self.from_ray_file,
            kernels: self.kernels,
            notes: self.notes,
            setup_stats: self.setup_stats,
            counts: self.counts,
            index_report: self.index_report,
            phases: self.phases,
            shared,
            direct,
            near,
            sums: Vec::new(),
        }
    }

    /// The description's fields, or the name of the first one missing or malformed.
    fn of(d: &serde_json::Value) -> Result<Described, &'static str> {
        let object = |key: &'static str| match &d[key] {
            serde_json::Value::Object(m) => Ok(m.clone()),
            _ => Err(key),
        };
        let [tests, crossings, photons_traced, segments_traced, stored_segments]: [u64; 5] =
            serde_json::from_value(d["counts"].clone()).map_err(|_| "counts")?;
        Ok(Described {
            command: serde_json::from_value(d["command"].clone()).map_err(|_| "command")?,
            method: d["method"]
                .as_str()
                .and_then(|m| m.parse().ok())
                .ok_or("method")?,
            photons: d["photons"].as_u64().ok_or("photons")?,
            radius: d["radius_m"].as_f64().ok_or("radius_m")? as f32,
            photon_power: serde_json::from_value::<[f64; 3]>(d["photon_power_w"].clone())
                .map(DVec3::from_array)
                .map_err(|_| "photon_power_w")?,
            streamed: d["streamed"].as_bool().ok_or("streamed")?,
            from_ray_file: d["from_ray_file"].as_bool().ok_or("from_ray_file")?,
            kernels: d["kernels"].as_str().ok_or("kernels")?.to_string(),
            notes: serde_json::from_value(d["notes"].clone()).map_err(|_| "notes")?,
            setup_stats: object("setup_stats")?,
            counts: PartCounts {
                tests,
                crossings,
                photons_traced,
                segments_traced,
                stored_segments,
            },
            index_report: serde_json::from_value(d["index_report"].clone())
                .map_err(|_| "index_report")?,
            phases: object("phases")?,
            direct_counts: serde_json::from_value(d["direct_counts"].clone()).unwrap_or([0, 0]),
            near_counts: serde_json::from_value(d["near_counts"].clone()).unwrap_or([0; 4]),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_take_interleaved_batches() {
        let s: Shard = "1/3".parse().unwrap();
        assert_eq!(s, Shard { index: 1, count: 3 });
        assert_eq!(s.batches(8).collect::<Vec<_>>(), vec![1, 4, 7]);
        assert!("3/3".parse::<Shard>().is_err());
        assert!("1-3".parse::<Shard>().is_err());
        // Every batch is in exactly one shard of N.
        for n in 1..=5u32 {
            let mut all: Vec<usize> = (0..n)
                .flat_map(|i| Shard { index: i, count: n }.batches(16))
                .collect();
            all.sort_unstable();
            assert_eq!(all, (0..16).collect::<Vec<_>>());
        }
    }
}
