//! Discs clipped by the geometry around them: the disc's support.
//!
//! The paper's disc counts every crossing within d of the point, including light that
//! lands beyond a wall at a concave corner, under a cabinet beside a lit floor, or on the
//! lit side of a shadow edge cast by an object standing on the surface. Here each disc is
//! cut into K equal sectors; from the point, lifted off its surface by the scale-aware
//! offset, two rays per sector run along the sector's middle through the triangle BVH:
//! one in the tangent plane, to distance d, and one raised by [`RAISE_DEGREES`] towards
//! the normal, to where it has gone d along the plane. The first surface either meets
//! bounds the sector: its free radius is the distance along the plane to that surface (d
//! when nothing is met). The in-plane ray finds walls and objects standing on the surface;
//! the raised one finds a roof low over the point (a lamp a few millimetres below the
//! ceiling, a cabinet's side over the wall beside it) and, at 45°, cuts the sector at the
//! roof's height: under a roof the irradiance changes on that scale, not on d's (45° did
//! best of 30°, 45° and 60° in the room, docs/methods.md, "Accurate irradiance"). Then rays straight
//! down from the lifted plane, at quarter steps out to that distance and bisected where
//! they stop finding it, check that the point's own surface is still under the sector:
//! beyond a convex edge (a cabinet's top seen from near its rim) the plane is air, lit
//! unlike the surface, and the sector ends at the edge. A crossing at distance ρ from the
//! centre in sector k counts only when ρ ≤ free_k, and the estimate divides by the clipped
//! area A = Σₖ free_k²·π/K instead of πd², so a locally uniform irradiance is still
//! estimated without bias.
//!
//! Rays whose answer the triangles near the disc prove — a sector with nothing in reach, a
//! probe over a triangle's inside or over nothing — are not cast (`proofs.rs`, the default
//! [`Proofs::ProvenRaysSkipped`]): the same supports, bit for bit, for a fraction of the
//! rays.
//!
//! A point whose every sector ray meets the back of a single-sided surface, or whose ray
//! straight along its normal does, is inside closed geometry (the floor under a cabinet
//! standing on it, a wall inside a box pushed into it): it is sealed, its area is 0 and it
//! reads exactly 0.
//!
//! The admission test runs after the one ray–disc kernel and takes the crossing point
//! from the kernel's own arithmetic ([`crate::geom::disc::plane_meeting`]), so it is one
//! pure function of the segment and the disc: every method that calls it keeps the same
//! solution bit for bit. This module uses `geom`, `embree` (the triangle BVH) and `scene`
//! (which faces are front); it knows nothing of methods or photons.

use crate::embree::TriangleScene;
use crate::geom::disc::{meeting, Disc};
use crate::geom::{offset_off_surface, orthonormal_basis};
use crate::scene::Scene;
use glam::Vec3;
use proofs::Neighbourhood;
use rayon::prelude::*;
use std::f32::consts::PI;

mod proofs;

/// Sectors per disc by default: 32 (docs/methods.md, "Discs clipped by the geometry", for the measurements).
pub const DEFAULT_SECTORS: u32 = 32;
/// Elevation of each sector's second ray above the tangent plane.
pub const RAISE_DEGREES: f32 = 45.0;

/// Each disc's support: the whole disc, or the disc clipped per sector; and the nested
/// radii d/2ˡ, l < levels, at which the crossings are also counted (the rings of
/// [`DiscSupport::ring`]), so that each point's radius can be chosen from its own
/// crossings.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscSupport {
    /// Sectors per disc; 0 for whole discs.
    sectors: u32,
    /// Nested radii per disc: d, d/2, … d/2^(levels−1).
    levels: usize,
    /// Squared free radius per disc and sector (disc-major).
    free_squared: Vec<f32>,
    /// Per disc, the smallest squared free radius: a crossing within it counts whatever
    /// its sector, so most crossings are decided without finding their sector.
    inner_squared: Vec<f32>,
    /// Support area per disc and level (disc-major, m²).
    areas: Vec<f64>,
    /// Sector rays cast.
    rays_cast: u64,
}

impl DiscSupport {
    /// The paper's discs: every crossing counts, over πd².
    pub fn whole(discs: &[Disc]) -> DiscSupport {
        DiscSupport {
            sectors: 0,
            levels: 1,
            free_squared: Vec::new(),
            inner_squared: Vec::new(),
            areas: discs.iter().map(|d| disc_area(d.radius)).collect(),
            rays_cast: 0,
        }
    }

    /// Discs clipped in `sectors` sectors by the triangles of `scene` (through `bvh`).
    pub fn clipped(
        discs: &[Disc],
        scene: &Scene,
        bvh: &TriangleScene,
        sectors: u32,
        progress: &(dyn Fn(u64) + Sync),
    ) -> DiscSupport {
        if sectors == 0 {
            return DiscSupport::whole(discs);
        }
        let share = ClipShare::clipped(
            discs,
            scene,
            bvh,
            sectors,
            (0, 1),
            Proofs::ProvenRaysSkipped,
            progress,
        );
        DiscSupport::from_shares(discs, std::slice::from_ref(&share))
            .expect("one share of every disc")
    }

    /// The supports of `discs` from the shares of a clip stage, one per shard of N and
    /// each once (in any order): the same bits as [`DiscSupport::clipped`], which is one
    /// share of them all. Refused, saying why, when the shares do not cover exactly these
    /// discs.
    pub fn from_shares(discs: &[Disc], shares: &[ClipShare]) -> Result<DiscSupport, String> {
        let Some(first) = shares.first() else {
            return Err("no clip shares".into());
        };
        let (sectors, count) = (first.sectors, first.shard.1);
        if sectors == 0 {
            return Err("the clip shares hold no sectors".into());
        }
        let mut by_index: Vec<Option<&ClipShare>> = vec![None; count as usize];
        for share in shares {
            let (index, n) = share.shard;
            let radius = discs.first().map_or(share.radius, |d| d.radius);
            if n != count
                || index >= n
                || share.sectors != sectors
                || share.discs != discs.len()
                || share.radius.to_bits() != radius.to_bits()
            {
                return Err(format!(
                    "clip share {index}/{n} ({} discs of radius {} m, {} sectors) is not of this run ({} discs of radius {radius} m, {sectors} sectors, {count} shares)",
                    share.discs,
                    share.radius,
                    share.sectors,
                    discs.len()
                ));
            }
            let owned = (index as usize..discs.len())
                .step_by(count as usize)
                .count();
            if share.free_squared.len() != owned * sectors as usize {
                return Err(format!(
                    "clip share {index}/{n} holds {} sector radii for {owned} discs of {sectors} sectors",
                    share.free_squared.len()
                ));
            }
            let slot = &mut by_index[index as usize];
            if slot.replace(share).is_some() {
                return Err(format!("clip share {index}/{count} is given twice"));
            }
        }
        let missing: Vec<String> = (0..count)
            .filter(|&i| by_index[i as usize].is_none())
            .map(|i| format!("{i}/{count}"))
            .collect();
        if !missing.is_empty() {
            return Err(format!(
                "clip share {} not given: each shard of the clip stage is needed once",
                missing.join(", ")
            ));
        }
        let k = sectors as usize;
        let mut support = DiscSupport {
            sectors,
            levels: 1,
            free_squared: Vec::with_capacity(discs.len() * k),
            inner_squared: Vec::with_capacity(discs.len()),
            areas: Vec::with_capacity(discs.len()),
            rays_cast: shares.iter().map(|s| s.rays_cast).sum(),
        };
        let count = count as usize;
        for d in 0..discs.len() {
            let share = by_index[d % count].expect("every index checked present");
            let at = d / count * k;
            let free = &share.free_squared[at..at + k];
            // Σ free²·π/K, summed in sector order in f64.
            let area = free.iter().map(|&f| f64::from(f)).sum::<f64>() * std::f64::consts::PI
                / f64::from(sectors);
            support.areas.push(area);
            support
                .inner_squared
                .push(free.iter().copied().fold(f32::INFINITY, f32::min));
            support.free_squared.extend_from_slice(free);
        }
        Ok(support)
    }

    /// The same supports with crossings counted at `levels` nested radii d/2ˡ (1 to
    /// [`MAX_LEVELS`]): the area at level l is the support cut at d/2ˡ, Σₖ min(freeₖ,
    /// d/2ˡ)²·π/K, since the first surface met within d/2ˡ is the one met within d when it
    /// is nearer.
    pub fn with_levels(mut self, discs: &[Disc], levels: usize) -> DiscSupport {
        let levels = levels.clamp(1, MAX_LEVELS);
        let k = self.sectors as usize;
        self.areas = discs
            .iter()
            .enumerate()
            .flat_map(|(d, disc)| {
                let free = &self.free_squared;
                (0..levels).map(move |l| {
                    let cut = level_squared(disc.radius, l);
                    if k == 0 {
                        disc_area(disc.radius) / f64::from(1u32 << (2 * l))
                    } else {
                        free[d * k..(d + 1) * k]
                            .iter()
                            .map(|&f| f64::from(f.min(cut)))
                            .sum::<f64>()
                            * std::f64::consts::PI
                            / k as f64
                    }
                })
            })
            .collect();
        self.levels = levels;
        self
    }

    /// The same supports for the discs reordered: disc i of the result is disc `order[i]`
    /// of this one (`order` a permutation of the discs).
    pub fn permuted(&self, order: &[u32]) -> DiscSupport {
        let k = self.sectors as usize;
        let gather = |values: &[f32], per: usize| -> Vec<f32> {
            order
                .iter()
                .flat_map(|&d| &values[d as usize * per..(d as usize + 1) * per])
                .copied()
                .collect()
        };
        DiscSupport {
            sectors: self.sectors,
            levels: self.levels,
            free_squared: gather(&self.free_squared, k),
            inner_squared: if k == 0 {
                Vec::new()
            } else {
                gather(&self.inner_squared, 1)
            },
            areas: order
                .iter()
                .flat_map(|&d| {
                    &self.areas[d as usize * self.levels..(d as usize + 1) * self.levels]
                })
                .copied()
                .collect(),
            rays_cast: self.rays_cast,
        }
    }

    /// Sectors per disc (0: whole discs).
    pub fn sectors(&self) -> u32 {
        self.sectors
    }

    /// Nested radii each disc's crossings are counted at.
    pub fn levels(&self) -> usize {
        self.levels
    }

    /// Support area of each disc at each level (disc-major, m²): what its crossing power
    /// within that level's radius is divided by.
    pub fn areas(&self) -> &[f64] {
        &self.areas
    }

    /// Sector rays cast to clip the discs.
    pub fn rays_cast(&self) -> u64 {
        self.rays_cast
    }

    /// Discs whose support is empty (sealed inside geometry).
    pub fn sealed(&self) -> usize {
        self.areas
            .iter()
            .step_by(self.levels)
            .filter(|&&a| a == 0.0)
            .count()
    }

    /// Whether a segment that the kernel found crossing disc `index` (`disc`) crosses it
    /// within the support. Called only after the kernel said yes.
    #[inline]
    pub fn admits(&self, index: usize, disc: &Disc, origin: Vec3, direction: Vec3) -> bool {
        self.ring(index, disc, origin, direction).is_some()
    }

    /// The ring of disc `index` that a segment the kernel found crossing it falls in —
    /// the number of nested radii d/2ˡ, 1 ≤ l < levels, that still hold the crossing
    /// point, so that level l counts the rings ≥ l — or None outside the support. Called
    /// only after the kernel said yes.
    #[inline]
    pub fn ring(&self, index: usize, disc: &Disc, origin: Vec3, direction: Vec3) -> Option<usize> {
        if self.sectors == 0 && self.levels == 1 {
            return Some(0);
        }
        let (_, _, p, r2) = meeting(origin, direction, disc);
        self.ring_at(index, disc, p, r2, self.inner_squared(index), 0)
    }

    /// Disc `index`'s sectors that nothing cuts within `radius` (its disc's): bit k set when
    /// sector k's free radius is at least the radius, so that a crossing there — which the
    /// kernel found within the radius — counts without the sector's row. 0 for whole discs
    /// and for more than 64 sectors.
    pub fn uncut_sectors(&self, index: usize, radius: f32) -> u64 {
        let k = self.sectors as usize;
        if k == 0 || k > 64 {
            return 0;
        }
        let outer = radius * radius;
        self.free_squared[index * k..(index + 1) * k]
            .iter()
            .enumerate()
            .filter(|&(_, &free)| free >= outer)
            .fold(0, |mask, (sector, _)| mask | 1 << sector)
    }

    /// Disc `index`'s smallest squared free radius (0 for whole discs: unused there).
    #[inline]
    pub fn inner_squared(&self, index: usize) -> f32 {
        self.inner_squared.get(index).copied().unwrap_or(0.0)
    }

    /// [`DiscSupport::ring`] from the crossing point `p` (relative to the centre, from
    /// [`crate::geom::disc::crossing`]), its squared distance `r2`, the disc's
    /// [`DiscSupport::inner_squared`] `inner` and [`DiscSupport::uncut_sectors`] `uncut`
    /// (or 0), for a caller that holds them already.
    #[inline]
    pub fn ring_at(
        &self,
        index: usize,
        disc: &Disc,
        p: [f32; 3],
        r2: f32,
        inner: f32,
        uncut: u64,
    ) -> Option<usize> {
        self.ring_in_frame(index, disc, p, r2, inner, uncut, || {
            orthonormal_basis(disc.normal)
        })
    }

    /// Disc `index` (`disc`) ready for a scan of many segments: what each crossing's ring
    /// needs, worked out once.
    pub fn rings_of<'a>(&'a self, index: usize, disc: &'a Disc) -> DiscRings<'a> {
        DiscRings {
            support: self,
            index,
            disc,
            inner: self.inner_squared(index),
            uncut: self.uncut_sectors(index, disc.radius),
            frame: orthonormal_basis(disc.normal),
        }
    }

    /// [`DiscSupport::ring_at`] with the disc's sector frame from `frame`, which must give
    /// [`orthonormal_basis`] of its normal: the frame the sector rays were cast in.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn ring_in_frame(
        &self,
        index: usize,
        disc: &Disc,
        p: [f32; 3],
        r2: f32,
        inner: f32,
        uncut: u64,
        frame: impl FnOnce() -> (Vec3, Vec3),
    ) -> Option<usize> {
        // Scaling by 4ˡ is exact in f32, so every method sees the same ring.
        let outer = disc.radius * disc.radius;
        // r2·4ˡ grows with l, so the levels that hold the crossing are the first ones:
        // counted without a branch.
        let ring = (1..self.levels)
            .map(|l| usize::from(r2 * f32::from(1u16 << (2 * l)) <= outer))
            .sum();
        if self.sectors == 0 || r2 <= inner {
            return Some(ring);
        }
        let (t, b) = frame();
        let p = Vec3::from_array(p);
        let k = self.sectors as usize;
        let sector = sector_of(p.dot(t), p.dot(b), k);
        // The kernel found r2 ≤ d², which decides an uncut sector without loading its row.
        if uncut >> sector & 1 == 1 {
            return Some(ring);
        }
        (r2 <= self.free_squared[index * k + sector]).then_some(ring)
    }
}

/// One disc's support as a scan reads it ([`DiscSupport::rings_of`]).
pub struct DiscRings<'a> {
    support: &'a DiscSupport,
    index: usize,
    disc: &'a Disc,
    inner: f32,
    uncut: u64,
    frame: (Vec3, Vec3),
}

impl DiscRings<'_> {
    /// [`DiscSupport::ring_at`] of a crossing at `p` (relative to the centre), `r2` from
    /// it. Inlined whole into the caller, so that in a vectorised scan it is compiled with
    /// the scan's instruction set (its floor an instruction, not a call).
    #[inline(always)]
    pub fn ring(&self, p: [f32; 3], r2: f32) -> Option<usize> {
        let s = self.support;
        s.ring_in_frame(self.index, self.disc, p, r2, self.inner, self.uncut, || {
            self.frame
        })
    }
}

/// One shard's share of a clip stage: the free radii of the discs i with i mod N = I, so
/// that N machines clip a job's discs once between them instead of each clipping all of
/// them ([`DiscSupport::from_shares`] puts the shares together).
#[derive(Debug, Clone, PartialEq)]
pub struct ClipShare {
    /// (I, N).
    pub shard: (u32, u32),
    /// Sectors per disc (≥ 1).
    pub sectors: u32,
    /// Discs of the whole run.
    pub discs: usize,
    /// Their radius d (m): a sector nothing cuts has free radius d.
    pub radius: f32,
    /// Squared free radius per owned disc (increasing) and sector.
    pub free_squared: Vec<f32>,
    /// Sector rays cast.
    pub rays_cast: u64,
}

impl ClipShare {
    /// Shard `shard` = (I, N)'s share of `discs` clipped in `sectors` (≥ 1) sectors by the
    /// triangles of `scene` (through `bvh`).
    pub fn clipped(
        discs: &[Disc],
        scene: &Scene,
        bvh: &TriangleScene,
        sectors: u32,
        shard: (u32, u32),
        proofs: Proofs,
        progress: &(dyn Fn(u64) + Sync),
    ) -> ClipShare {
        let k = sectors.max(1) as usize;
        let owned: Vec<&Disc> = discs
            .iter()
            .skip(shard.0 as usize)
            .step_by(shard.1.max(1) as usize)
            .collect();
        // Each sector's middle direction as (cos, sin), the same f32 expressions for every
        // disc, worked out once.
        let middles: Vec<(f32, f32)> = (0..k)
            .map(|s| {
                let angle = -PI + (s as f32 + 0.5) * (2.0 * PI / k as f32);
                (angle.cos(), angle.sin())
            })
            .collect();
        let mut free_squared = vec![0.0; owned.len() * k];
        let rays_cast = free_squared
            .par_chunks_mut(k)
            .zip(owned.par_iter())
            .map_init(Scratch::new, |scratch, (free, disc)| {
                let rays = clip_disc(disc, scene, bvh, &middles, proofs, scratch, free);
                progress(1);
                rays
            })
            .sum();
        ClipShare {
            shard,
            sectors: k as u32,
            discs: discs.len(),
            radius: discs.first().map_or(0.0, |d| d.radius),
            rays_cast,
            free_squared,
        }
    }
}

/// What clipping one disc needs besides the disc, kept by each worker so that disc after
/// disc reuses the buffers.
struct Scratch {
    near: Neighbourhood,
    reached: Vec<bool>,
}

impl Scratch {
    fn new() -> Scratch {
        Scratch {
            near: Neighbourhood::empty(),
            reached: Vec::new(),
        }
    }
}

/// Writes into `free` the squared free radius of each sector of `disc`, whose middle
/// directions are `middles` (cos, sin), and returns the rays cast.
fn clip_disc(
    disc: &Disc,
    scene: &Scene,
    bvh: &TriangleScene,
    middles: &[(f32, f32)],
    proofs: Proofs,
    scratch: &mut Scratch,
    free: &mut [f32],
) -> u64 {
    let frame = orthonormal_basis(disc.normal);
    let origin = offset_off_surface(disc.centre, disc.normal, scene.extent());
    let (sin_raise, cos_raise) = RAISE_DEGREES.to_radians().sin_cos();
    let mut backs = 0;
    // The covering ray along the normal is always cast.
    let mut rays = 1;
    let near = match proofs {
        Proofs::EveryRayCast => None,
        Proofs::ProvenRaysSkipped => {
            scratch.near.gather(scene, bvh, disc, origin, frame);
            scratch
                .near
                .sectors_reached(middles.len(), &mut scratch.reached);
            Some(&scratch.near)
        }
    };
    rays += near.map_or(0, Neighbourhood::rays_cast);
    let whole_surface = near.is_some_and(Neighbourhood::surface_under_disc);
    for (s, (&(cos, sin), sector_free)) in middles.iter().zip(free.iter_mut()).enumerate() {
        let reached = near.is_none() || scratch.reached[s];
        if !reached && whole_surface {
            *sector_free = disc.radius * disc.radius;
            continue;
        }
        let along = (cos * frame.0 + sin * frame.1).normalize();
        let mut reach = disc.radius;
        if reached {
            rays += 2;
            if let Some(hit) = bvh.intersect(origin, along, 0.0, disc.radius) {
                // Only a disc whose every sector meets a back is sealed by them, so the
                // hit's side matters only while every sector before did.
                if backs == s {
                    let material = scene.material_of(hit.triangle);
                    let front = scene.triangle_area_normal(hit.triangle).1;
                    if !material.double_sided && front.dot(along) > 0.0 {
                        backs += 1;
                    }
                }
                reach = hit.t.min(disc.radius);
            }
            let raised = (cos_raise * along + sin_raise * disc.normal).normalize();
            // Short of the reach: a wall that stopped the sector ray stands at exactly its
            // end, where the kernels' last bit would decide.
            let raised_end = reach / cos_raise * RAISED_END_SHARE;
            if let Some(hit) = bvh.intersect(origin, raised, 0.0, raised_end) {
                reach = reach.min(hit.t * cos_raise);
            }
        }
        reach = surface_extent(bvh, origin, disc, along, reach, near, &mut rays);
        *sector_free = reach * reach;
    }
    if backs == middles.len() || covered_from_behind(scene, bvh, origin, disc.normal) {
        free.fill(0.0);
    }
    rays
}

/// The sector of `k` that the in-plane direction (x, y) lies in: ⌊(atan2(y, x) + π)·k/2π⌋
/// in f32, at most k − 1 — the sectors the clipping rays were cast through, by the exact
/// f32 expression that has always decided them.
///
/// `atan2f` dominated the support test, so the sector comes first from a polynomial
/// arctangent ([`approximate_atan2`], off by under [`ATAN_ERROR`] rad): away from a
/// sector boundary by more than what that error and both expressions' rounding can move
/// the value (a margin of [`SECTOR_MARGIN`]·k sectors, about 1/1600 of a sector at 32
/// sectors), both give the same ⌊·⌋; nearer a boundary, and for any direction the
/// polynomial cannot place (zero, NaN), the exact expression decides. So the answer is
/// always [`exact_sector`]'s; only its cost changes.
#[inline]
fn sector_of(x: f32, y: f32, k: usize) -> usize {
    let scale = k as f32 / (2.0 * PI);
    let value = (approximate_atan2(y, x) + PI) * scale;
    let margin = SECTOR_MARGIN * k as f32;
    let whole = value.floor();
    let fraction = value - whole;
    // Every comparison is false for NaN (the zero direction gives one), which falls
    // through to the exact expression, as do the two ends of the range (−π and π, where
    // atan2's sign of zero decides) and infinite or NaN components, which the polynomial's
    // min and max would hide.
    let finite = x.abs() + y.abs() < f32::INFINITY;
    if finite && fraction > margin && fraction < 1.0 - margin && whole >= 0.0 && whole < k as f32 {
        whole as usize
    } else {
        exact_sector(x, y, k)
    }
}

/// The sector by `atan2f`: the definition [`sector_of`] reproduces.
#[inline(never)]
fn exact_sector(x: f32, y: f32, k: usize) -> usize {
    let angle = y.atan2(x);
    (((angle + PI) * (k as f32 / (2.0 * PI))) as usize).min(k - 1)
}

/// Bound on |[`approximate_atan2`] − atan2| in radians, with room to spare: the polynomial's
/// error with its f32 rounding is under a quarter of it (checked at 2·10⁶ angles in the
/// tests).
const ATAN_ERROR: f32 = 1e-5;

/// Margin per sector count, in sectors (about 1.9·10⁻⁵): what the two expressions can
/// differ by is [`ATAN_ERROR`]·k/2π (the polynomial) plus atan2f's ulp of π, the rounding
/// of each + π (half an ulp of 2π) times k/2π, and of each product (half an ulp of a value
/// below k): under 2·10⁻⁶·k in all, a tenth of k·[`SECTOR_MARGIN`].
const SECTOR_MARGIN: f32 = 12.0 * ATAN_ERROR / (2.0 * PI);

/// atan2(y, x) in (−π, π] from a degree-11 odd minimax polynomial of atan on [0, 1]
/// (error under [`ATAN_ERROR`]); exact at neither end, which [`sector_of`] leaves to
/// atan2f.
#[inline(always)]
fn approximate_atan2(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let a = ax.min(ay) / ax.max(ay);
    let s = a * a;
    let mut r = a
        * (0.999_977_26
            + s * (-0.332_623_47
                + s * (0.193_543_46
                    + s * (-0.116_432_87 + s * (0.052_653_32 + s * -0.011_721_2)))));
    if ay > ax {
        r = std::f32::consts::FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 {
        -r
    } else {
        r
    }
}

/// The most nested radii a support counts crossings at (radii down to d/128).
pub const MAX_LEVELS: usize = 8;

/// (d/2ˡ)², exact in f32.
pub fn level_squared(radius: f32, level: usize) -> f32 {
    radius * radius / f32::from(1u16 << (2 * level))
}

/// Whether the first surface straight above the lifted point (along its normal) is the
/// back of a single-sided surface: the point is inside closed geometry even where its disc
/// reaches beyond the enclosure's walls in no direction — a floor point under a cabinet,
/// more than d from its sides, whose in-plane rays meet nothing.
fn covered_from_behind(scene: &Scene, bvh: &TriangleScene, origin: Vec3, normal: Vec3) -> bool {
    bvh.intersect(origin, normal, 0.0, f32::INFINITY)
        .is_some_and(|hit| {
            !scene.material_of(hit.triangle).double_sided
                && scene.triangle_area_normal(hit.triangle).1.dot(normal) > 0.0
        })
}

/// Proofs of the surface under a sector, at equal steps out to its reach.
const SURFACE_PROBES: u32 = 4;
/// Bisections between the last probe that found the surface and the first that did not.
const SURFACE_BISECTIONS: u32 = 3;
/// How far the raised ray runs, as a share of the way to where it has gone the sector's
/// reach along the plane: it looks for a roof nearer than the wall the sector ray met.
const RAISED_END_SHARE: f32 = 1.0 - 1.0 / 1024.0;
/// Where the last surface probe goes, as a share of the sector's reach.
const LAST_PROBE_SHARE: f32 = 1.0 - 1.0 / 256.0;
/// How far below the tangent plane, per unit of distance along it, the surface may fall
/// away and still count as under the disc (a slope of 14°: curved surfaces stay whole).
pub(super) const SURFACE_DROP: f32 = 0.25;

/// How far along `along`, up to `reach`, the disc's own surface lies under the sector:
/// rays straight down (−n) from the lifted plane look for it; where none finds it within
/// the lift plus [`SURFACE_DROP`] of the distance, the surface has ended — a convex edge,
/// a hole — and the plane beyond it is air, whose light is not this surface's. Counts the
/// rays cast into `rays`.
/// With the disc's `near` triangles, a probe whose answer they prove is answered without
/// casting it (`proofs.rs`): the same answer, one ray fewer.
fn surface_extent(
    bvh: &TriangleScene,
    origin: Vec3,
    disc: &Disc,
    along: Vec3,
    reach: f32,
    near: Option<&Neighbourhood>,
    rays: &mut u64,
) -> f32 {
    let lift = (origin - disc.centre).length();
    let found = |at: f32, rays: &mut u64| {
        let (start, length) = (origin + along * at, 2.0 * lift + SURFACE_DROP * at);
        if let Some(proven) = near.and_then(|near| near.probe(start, length)) {
            return proven;
        }
        *rays += 1;
        bvh.occluded(start, -disc.normal, 0.0, length)
    };
    let step = reach / SURFACE_PROBES as f32;
    if near.is_some_and(|near| near.surface_under(along, step, reach * LAST_PROBE_SHARE, lift)) {
        return reach;
    }
    for probe in 1..=SURFACE_PROBES {
        // The last probe stops short of the reach: where the sector ray met a wall standing
        // on the surface, a ray down at exactly that distance grazes the wall's foot, the
        // edge both share, which Embree's kernels answer differently by the last bit.
        let at = if probe == SURFACE_PROBES {
            reach * LAST_PROBE_SHARE
        } else {
            step * probe as f32
        };
        if !found(at, rays) {
            let (mut inside, mut outside) = (at - step, at);
            for _ in 0..SURFACE_BISECTIONS {
                let middle = 0.5 * (inside + outside);
                if found(middle, rays) {
                    inside = middle;
                } else {
                    outside = middle;
                }
            }
            return inside;
        }
    }
    reach
}

/// How the clipping rays are answered; both give the same supports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Proofs {
    /// Every ray is cast.
    EveryRayCast,
    /// A ray whose answer the triangles near the disc prove is answered without casting
    /// it (the default, `proofs.rs`): a sector whose rays can meet no triangle is free to
    /// d, a probe over a triangle's inside finds the surface, a probe over nothing finds
    /// none. A disc with nothing near it but its own surface casts one ray and one point
    /// query.
    ProvenRaysSkipped,
}

/// πd² in f64.
pub fn disc_area(radius: f32) -> f64 {
    std::f64::consts::PI * f64::from(radius) * f64::from(radius)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whole_discs_admit_everything_over_pi_d_squared() {
        let disc = Disc {
            centre: Vec3::ZERO,
            normal: Vec3::Y,
            radius: 0.5,
        };
        let support = DiscSupport::whole(&[disc]);
        assert!(support.admits(0, &disc, Vec3::new(0.4, 1.0, 0.0), -Vec3::Y));
        assert_eq!(support.areas()[0], std::f64::consts::PI * 0.25);
    }

    /// Directions at angle `theta` (f64) with lengths over many magnitudes.
    fn directions_at(theta: f64, out: &mut Vec<(f32, f32)>) {
        for scale in [1e-30f64, 1e-6, 0.37, 1.0, 2.5e3, 1e30] {
            out.push(((theta.cos() * scale) as f32, (theta.sin() * scale) as f32));
        }
    }

    #[test]
    fn sector_lookup_gives_atan2fs_sector_for_every_direction() {
        let mut rng = crate::photon::PhotonRng::for_photon(2024, 0);
        let specials = [
            0.0f32,
            -0.0,
            1e-40,
            -1e-40,
            1.0,
            -1.0,
            f32::MAX,
            f32::INFINITY,
        ];
        let mut fast = 0u64;
        let mut total = 0u64;
        for k in [1usize, 2, 3, 4, 7, 8, 16, 32, 64, 100, 1024] {
            let mut dirs = Vec::new();
            for &x in specials
                .iter()
                .chain(&[-f32::MAX, f32::NEG_INFINITY, f32::NAN])
            {
                for &y in specials
                    .iter()
                    .chain(&[-f32::MAX, f32::NEG_INFINITY, f32::NAN])
                {
                    dirs.push((x, y));
                }
            }
            let width = std::f64::consts::TAU / k as f64;
            let margin = f64::from(SECTOR_MARGIN) * k as f64;
            for j in 0..=k {
                let boundary = -std::f64::consts::PI + j as f64 * width;
                // On the boundary, a few ulps either side of it, and just outside the band
                // where the exact expression decides (the fast path's closest calls).
                for step in -4i32..=4 {
                    let (x, y) = (boundary.cos() as f32, boundary.sin() as f32);
                    dirs.push((x, f32::from_bits((y.to_bits() as i32 + step) as u32)));
                    dirs.push((f32::from_bits((x.to_bits() as i32 + step) as u32), y));
                }
                for f in [1.01, 1.5, 2.0, 3.0] {
                    directions_at(boundary + f * margin * width, &mut dirs);
                    directions_at(boundary - f * margin * width, &mut dirs);
                }
            }
            for _ in 0..200_000 {
                let theta = (f64::from(rng.uniform()) * 2.0 - 1.0) * std::f64::consts::PI;
                let length = 10f64.powf(f64::from(rng.uniform()) * 12.0 - 6.0);
                dirs.push(((theta.cos() * length) as f32, (theta.sin() * length) as f32));
            }
            for (x, y) in dirs {
                let want = exact_sector(x, y, k);
                assert_eq!(sector_of(x, y, k), want, "k {k}, direction ({x:e}, {y:e})");
                let value = (approximate_atan2(y, x) + PI) * (k as f32 / (2.0 * PI));
                let fraction = value - value.floor();
                total += 1;
                fast += u64::from(fraction > SECTOR_MARGIN * k as f32);
            }
        }
        // The cheap path decides nearly every direction (else the lookup gains nothing).
        assert!(fast as f64 > 0.95 * total as f64, "{fast} of {total}");
    }

    /// The ring as it was first written: the sector by atan2f, the free radius from the
    /// disc's row.
    fn ring_by_definition(
        support: &DiscSupport,
        index: usize,
        disc: &Disc,
        origin: Vec3,
        direction: Vec3,
    ) -> Option<usize> {
        let (_, _, [px, py, pz], r2) = crate::geom::disc::meeting(origin, direction, disc);
        let outer = disc.radius * disc.radius;
        let ring = (1..support.levels)
            .take_while(|&l| r2 * f32::from(1u16 << (2 * l)) <= outer)
            .count();
        let k = support.sectors as usize;
        if k == 0 {
            return Some(ring);
        }
        let row = &support.free_squared[index * k..(index + 1) * k];
        if r2 <= row.iter().copied().fold(f32::INFINITY, f32::min) {
            return Some(ring);
        }
        let (t, b) = orthonormal_basis(disc.normal);
        let p = Vec3::new(px, py, pz);
        let angle = p.dot(b).atan2(p.dot(t));
        let sector = (((angle + PI) * (k as f32 / (2.0 * PI))) as usize).min(k - 1);
        (r2 <= row[sector]).then_some(ring)
    }

    #[test]
    fn rings_of_random_crossings_are_those_of_the_definition() {
        let mut rng = crate::photon::PhotonRng::for_photon(99, 0);
        let mut u = move || rng.uniform();
        let mut looked_up = 0;
        for sectors in [4u32, 32, 96] {
            let k = sectors as usize;
            let discs: Vec<Disc> = (0..64)
                .map(|_| Disc {
                    centre: Vec3::new(u(), u(), u()) * 4.0,
                    normal: Vec3::new(u() - 0.5, u() - 0.5, u() - 0.5).normalize_or(Vec3::Z),
                    radius: 0.05 + u(),
                })
                .collect();
            // Rows as clipping leaves them: most sectors free to d, some cut, some discs
            // sealed.
            let mut free = Vec::new();
            for d in &discs {
                let sealed = u() < 0.1;
                for _ in 0..k {
                    let cut = if u() < 0.3 { u() } else { 1.0 };
                    free.push(if sealed {
                        0.0
                    } else {
                        (cut * d.radius).powi(2)
                    });
                }
            }
            let support = DiscSupport {
                sectors,
                levels: 1,
                inner_squared: free
                    .chunks(k)
                    .map(|row| row.iter().copied().fold(f32::INFINITY, f32::min))
                    .collect(),
                free_squared: free,
                areas: vec![0.0; discs.len()],
                rays_cast: 0,
            }
            .with_levels(&discs, 6);
            for _ in 0..100_000 {
                let index = (u() * discs.len() as f32) as usize % discs.len();
                let disc = &discs[index];
                let (t, b) = orthonormal_basis(disc.normal);
                let angle = (u() * 2.0 - 1.0) * PI;
                let at = disc.radius * u().sqrt();
                let point = disc.centre + at * (angle.cos() * t + angle.sin() * b);
                let origin = point + disc.normal * (0.1 + u()) + t * (u() - 0.5);
                let direction = (point - origin).normalize();
                let want = ring_by_definition(&support, index, disc, origin, direction);
                assert_eq!(support.ring(index, disc, origin, direction), want);
                // As a scan reads it, with the frame and uncut sectors worked out once.
                let (_, _, p, r2) = meeting(origin, direction, disc);
                assert_eq!(support.rings_of(index, disc).ring(p, r2), want);
                looked_up += usize::from(at * at > support.inner_squared[index]);
            }
        }
        assert!(looked_up > 100_000, "{looked_up} crossings needed a sector");
    }

    #[test]
    fn polynomial_arctangent_is_within_its_stated_error() {
        let mut worst = 0.0f64;
        for i in 0..2_000_001u32 {
            let theta = -std::f64::consts::PI + f64::from(i) * std::f64::consts::TAU / 2e6;
            let (x, y) = (theta.cos() as f32, theta.sin() as f32);
            let truth = f64::from(y).atan2(f64::from(x));
            let mut error = (f64::from(approximate_atan2(y, x)) - truth).abs();
            // ±π are one angle.
            error = error.min(std::f64::consts::TAU - error);
            worst = worst.max(error);
        }
        assert!(
            worst < f64::from(ATAN_ERROR) / 4.0,
            "worst error {worst:e} rad"
        );
    }

    #[test]
    fn sector_of_a_crossing_follows_its_angle() {
        // Half the sectors free to d, half free to d/2: a crossing at 0.7 d counts only on
        // the free side, whatever the sector count.
        let disc = Disc {
            centre: Vec3::ZERO,
            normal: Vec3::Y,
            radius: 1.0,
        };
        for sectors in [4u32, 32] {
            let k = sectors as usize;
            let frame = orthonormal_basis(disc.normal);
            let mut free = vec![1.0f32; k];
            free[..k / 2].fill(0.25);
            let support = DiscSupport {
                sectors,
                levels: 1,
                free_squared: free,
                inner_squared: vec![0.25],
                areas: vec![0.0],
                rays_cast: 0,
            };
            // Angles in (−π, 0) are the first half of the sectors.
            let towards = |angle: f32| 0.7 * (angle.cos() * frame.0 + angle.sin() * frame.1);
            for angle in [-2.5f32, -1.0, -0.2] {
                let p = towards(angle);
                assert!(!support.admits(0, &disc, p + Vec3::Y, -Vec3::Y), "{angle}");
            }
            for angle in [0.2f32, 1.0, 2.5] {
                let p = towards(angle);
                assert!(support.admits(0, &disc, p + Vec3::Y, -Vec3::Y), "{angle}");
            }
            // The uncut sectors are the free half, and deciding by them gives the row's
            // answer at every angle and distance the kernel admits.
            let uncut = support.uncut_sectors(0, disc.radius);
            assert_eq!(
                uncut,
                ((1u64 << k) - 1) & !((1u64 << (k / 2)) - 1),
                "{sectors}"
            );
            for step in 0..720 {
                let angle = -PI + step as f32 * (2.0 * PI / 720.0);
                for distance in [0.3f32, 0.5, 0.7, 1.0] {
                    let p = distance * (angle.cos() * frame.0 + angle.sin() * frame.1);
                    let r2 = p.length_squared();
                    if r2 > disc.radius * disc.radius {
                        continue; // the kernel would not have let it through
                    }
                    let by_row = support.ring_at(0, &disc, p.to_array(), r2, 0.25, 0);
                    let by_mask = support.ring_at(0, &disc, p.to_array(), r2, 0.25, uncut);
                    assert_eq!(
                        by_mask, by_row,
                        "{sectors} sectors, {angle} rad, {distance}"
                    );
                }
            }
        }
    }
}
