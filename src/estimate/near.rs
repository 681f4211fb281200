//! Path-traced light at the points where other geometry lies within the outer disc
//! radius d — a pocket under a bowl, a book's side in a gap, a chair seat by its slats.
//! There the irradiance changes on the scale of that geometry, a disc small enough to
//! follow it sees too few photons, and the bias left is what keeps a cluttered interior's
//! error above 1 % (docs/methods.md, "A radius for each point"). Such points take paths of
//! [`crate::reference`]'s tracer, and [`combine`] weighs them against the DETP value by
//! their stated errors.
//!
//! Which points take paths is fixed by the geometry and the run's photon count alone (the
//! nearest other geometry first, as many as the run's budget allows), and each point's
//! paths by the seed and its index, so every shard derives the same choice, traces the
//! chosen points it owns ([`Shard::points`]) and the merge gives the one-machine bits, at
//! any thread count and for every DETP method. This module traces and combines; it knows
//! nothing of batches, discs or the radius rule.

use super::partial::Shard;
use super::{EstimateError, NearPathCount, Options, Progress};
use crate::detp::points::Points;
use crate::detp::Method;
use crate::embree::TriangleScene;
use crate::reference::{self, ReferenceSettings, DEFAULT_TAIL_LIMIT};
use crate::scene::Scene;
use glam::{DVec3, Vec3};
use rayon::prelude::*;

/// Triangles one point query gathers at most: where more lie within reach (a leaf in a
/// crown, a finely meshed table top), the query looks again at a quarter of the distance,
/// so a point costs a few small queries however dense its surroundings.
const MOST_NEAR: usize = 256;
/// Cosine above which a triangle faces the way the point's surface does: with its plane
/// through the point, it is that surface (a coplanar neighbour), not other geometry.
const SAME_FACING: f32 = 0.999;
/// Distance from the point's tangent plane, as a share of the scene's diagonal, within
/// which a triangle's plane is the point's own surface (the snapping tolerance).
const PLANE_SHARE: f32 = 1e-4;
/// Decorrelates the points' paths from a reference run with the same seed.
const NEAR_SEED: u64 = 0x4E45_4152_5041_5448;
/// `--near-paths auto`: the paths each chosen point takes (before the heavy-tail rule).
pub const AUTO_PATHS_PER_POINT: u32 = 4096;
/// `--near-paths auto`: the run traces at most one path per this many photons (before the
/// heavy-tail rule), so the paths' share of a run's time stays bounded as the points grow:
/// the nearest other geometry first.
pub const PHOTONS_PER_AUTO_PATH: u64 = 32;

/// The paths of the points one part owns, and what the run chose.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NearPaths {
    /// Per point the part owns ([`Shard::points`], in order): the paths' irradiance and its
    /// standard error (W/m², RGB); both 0 where the point took none.
    pub irradiance: Vec<DVec3>,
    pub standard_error: Vec<DVec3>,
    pub counts: NearCounts,
}

/// What a run chose (the same in every part) and what a part traced.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NearCounts {
    /// Paths a chosen point takes before the heavy-tail rule (four times as many after it).
    pub paths_per_point: u32,
    /// The run's points with other geometry within d.
    pub near_points: u64,
    /// Of those, the points that take paths.
    pub chosen_points: u64,
    /// Paths the part traced, the heavy-tail rule's included.
    pub paths_traced: u64,
}

impl NearCounts {
    /// What the run chose, the same in every part (the paths traced add up instead).
    pub fn choice(self) -> NearCounts {
        NearCounts {
            paths_traced: 0,
            ..self
        }
    }

    pub fn to_array(self) -> [u64; 4] {
        [
            u64::from(self.paths_per_point),
            self.near_points,
            self.chosen_points,
            self.paths_traced,
        ]
    }

    pub fn from_array(a: [u64; 4]) -> NearCounts {
        NearCounts {
            paths_per_point: u32::try_from(a[0]).unwrap_or(u32::MAX),
            near_points: a[1],
            chosen_points: a[2],
            paths_traced: a[3],
        }
    }
}

/// The paths of the chosen points that `shard` owns, at the run's snapped `points`, whose
/// outer disc radius is `reach` (m), for a run of `photons` photons counted by `method`;
/// None where the run takes none (`--near-paths 0`, or auto with a peer, which states no
/// error bars to weigh the paths against).
#[allow(clippy::too_many_arguments)]
pub fn near_paths(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    options: &Options,
    shard: Shard,
    reach: f32,
    photons: u64,
    method: Method,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Option<NearPaths>, EstimateError> {
    let (per_point, budget) = match options.near_paths {
        NearPathCount::Fixed(0) => return Ok(None),
        NearPathCount::Fixed(n) if !method.is_detp() => {
            return Err(EstimateError::Input(format!(
                "--near-paths {n} combines the paths with a DETP method's error bars; --method {method} states none"
            )))
        }
        NearPathCount::Auto if !method.is_detp() => return Ok(None),
        NearPathCount::Fixed(n) => (n, usize::MAX),
        NearPathCount::Auto => (
            AUTO_PATHS_PER_POINT,
            usize::try_from(photons / PHOTONS_PER_AUTO_PATH / u64::from(AUTO_PATHS_PER_POINT))
                .unwrap_or(usize::MAX),
        ),
    };
    if budget == 0 {
        // Too few photons to afford one point's paths: nothing to rank.
        return Ok(None);
    }
    let (chosen, near_points, chosen_points) = choice(scene, bvh, points, reach, budget);
    let owned: Vec<usize> = shard.points(points.len()).collect();
    let traced: Vec<usize> = owned.iter().copied().filter(|&i| chosen[i]).collect();
    let result = trace(scene, bvh, points, &traced, per_point, options, progress);
    let mut paths = NearPaths {
        irradiance: vec![DVec3::ZERO; owned.len()],
        standard_error: vec![DVec3::ZERO; owned.len()],
        counts: NearCounts {
            paths_per_point: per_point,
            near_points,
            chosen_points,
            paths_traced: result.tails.iter().map(|t| u64::from(t.paths)).sum(),
        },
    };
    let mut k = 0;
    for (j, &i) in owned.iter().enumerate() {
        if chosen[i] {
            paths.irradiance[j] = result.irradiance[k];
            paths.standard_error[j] = result.standard_error[k];
            k += 1;
        }
    }
    Ok(Some(paths))
}

/// `per_point` paths (4× where the pilot shows a heavy tail) at each of `points`' points
/// `traced`, keyed by the seed and each point's index.
fn trace(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    traced: &[usize],
    per_point: u32,
    options: &Options,
    progress: &(dyn Fn(Progress) + Sync),
) -> reference::ReferenceResult {
    progress(Progress::Begin {
        phase: "path tracing the points by other geometry",
        total: traced.len() as u64,
        unit: "points",
    });
    let settings = ReferenceSettings {
        spp: per_point,
        max_spp: per_point.saturating_mul(4),
        tail_limit: DEFAULT_TAIL_LIMIT,
        seed: options.seed ^ NEAR_SEED,
        max_depth: u32::from(options.max_bounces),
    };
    let gathered = |of: &dyn Fn(usize) -> Vec3| traced.iter().map(|&i| of(i)).collect::<Vec<_>>();
    let result = reference::irradiance_of_indices(
        scene,
        bvh,
        &gathered(&|i| points.positions[i]),
        &gathered(&|i| points.normals[i]),
        &traced.iter().map(|&i| i as u64).collect::<Vec<_>>(),
        &settings,
        &|n| progress(Progress::Advance(n)),
    );
    progress(Progress::End);
    result
}

/// Which points take paths: those by other geometry within `reach`, the nearest first, at
/// most `budget` of them; with how many were by other geometry and how many were taken.
fn choice(
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    reach: f32,
    budget: usize,
) -> (Vec<bool>, u64, u64) {
    let distance = other_geometry_distance(scene, bvh, &points.positions, &points.normals, reach);
    let mut near: Vec<usize> = (0..distance.len())
        .filter(|&i| distance[i] < reach)
        .collect();
    let near_points = near.len() as u64;
    near.sort_by(|&a, &b| distance[a].total_cmp(&distance[b]).then(a.cmp(&b)));
    near.truncate(budget);
    let mut chosen = vec![false; distance.len()];
    for &i in &near {
        chosen[i] = true;
    }
    (chosen, near_points, near.len() as u64)
}

/// The run's note on its paths.
pub fn note(counts: &NearCounts, reach: f32) -> String {
    let left = counts.near_points - counts.chosen_points;
    let budget = if left > 0 {
        format!(
            "; the other {left} kept DETP's value alone (the run's budget: a path per {PHOTONS_PER_AUTO_PATH} photons, the nearest geometry first; --near-paths N takes them all)"
        )
    } else {
        String::new()
    };
    let points = match counts.chosen_points {
        1 => "the 1 point".to_string(),
        n => format!("each of {n} points"),
    };
    format!(
        "near paths: {} paths at {points} with other geometry within d = {reach:.5} m, combined with DETP by their error bars{budget}",
        counts.paths_per_point
    )
}

/// Each point's distance (m) to the nearest triangle within `reach` that is neither on the
/// point's own surface (coplanar and facing alike) nor wholly behind its tangent plane;
/// infinity where there is none. Where more than [`MOST_NEAR`] triangles lie within reach,
/// the distance is sought within a quarter of it, and so on: exact where such a triangle lies
/// within the last distance looked at, else that distance, a lower bound (the point counts
/// as by other geometry, ranked by the bound); 0 where even the snapping tolerance holds
/// too many.
pub fn other_geometry_distance(
    scene: &Scene,
    bvh: &TriangleScene,
    positions: &[Vec3],
    normals: &[Vec3],
    reach: f32,
) -> Vec<f32> {
    let tolerance = PLANE_SHARE * scene.bounds.diagonal();
    let other = |p: Vec3, n: Vec3, id: u32| {
        let corners = scene.triangle_vertices(id);
        let [a, b, c] = corners;
        let facing = (b - a).cross(c - a).normalize_or_zero();
        let own = facing.dot(n).abs() > SAME_FACING && (a - p).dot(facing).abs() < tolerance;
        let behind = corners.iter().all(|&v| (v - p).dot(n) < tolerance);
        (!own && !behind).then(|| (nearest_on_triangle(p, a, b, c) - p).length())
    };
    positions
        .par_iter()
        .zip(normals)
        .map_init(Vec::new, |ids, (&p, &n)| {
            let mut within = reach;
            while !bvh.triangles_near(p, within, MOST_NEAR, ids) {
                within *= 0.25;
                if within < tolerance {
                    return 0.0;
                }
            }
            let nearest = ids
                .iter()
                .filter_map(|&id| other(p, n, id))
                .fold(f32::INFINITY, f32::min);
            match nearest {
                x if x < within => x,
                _ if within < reach => within,
                _ => f32::INFINITY,
            }
        })
        .collect()
}

/// The point of triangle (a, b, c) nearest to `p` (Ericson, Real-Time Collision
/// Detection, §5.1.5: by the Voronoi region of `p`).
fn nearest_on_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denominator = 1.0 / (va + vb + vc);
    a + ab * (vb * denominator) + ac * (vc * denominator)
}

/// Combines each point's paths (`near`, every point's, as [`NearPaths`] holds a whole
/// run's) with its DETP value, standard error and bias, channel by channel, by weights
/// 1/err² (err = √(se² + bias²) for DETP, the paths' standard error for them): the combined
/// standard error and bias are the weighted ones, so the stated error is 1/√(Σ 1/err²). A
/// channel either side states as exact (0) keeps DETP's value: the paths reading 0 in a
/// pocket they did not find light in is no proof of darkness, and a point that took no
/// paths states 0 for them.
pub fn combine(near: &NearPaths, irradiance: &mut [DVec3], se: &mut [DVec3], bias: &mut [DVec3]) {
    for (i, (paths_e, paths_se)) in near.irradiance.iter().zip(&near.standard_error).enumerate() {
        (irradiance[i], se[i], bias[i]) =
            combined((irradiance[i], se[i], bias[i]), (*paths_e, *paths_se));
    }
}

/// DETP's (value, standard error, bias) and the paths' (value, standard error) combined
/// per channel by weights 1/err².
fn combined(detp: (DVec3, DVec3, DVec3), paths: (DVec3, DVec3)) -> (DVec3, DVec3, DVec3) {
    let (e, se, bias) = detp;
    let (path_e, path_se) = paths;
    let channel = |c: usize| {
        let err2 = se[c] * se[c] + bias[c] * bias[c];
        let path_err2 = path_se[c] * path_se[c];
        if !(err2 > 0.0 && path_err2 > 0.0) {
            return (e[c], se[c], bias[c]);
        }
        let (w, path_w) = (1.0 / err2, 1.0 / path_err2);
        let total = w + path_w;
        (
            (w * e[c] + path_w * path_e[c]) / total,
            (w * w * se[c] * se[c] + path_w * path_w * path_err2).sqrt() / total,
            w * bias[c] / total,
        )
    };
    let [r, g, b] = [0, 1, 2].map(channel);
    (
        DVec3::new(r.0, g.0, b.0),
        DVec3::new(r.1, g.1, b.1),
        DVec3::new(r.2, g.2, b.2),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_point_on_a_triangle_by_region() {
        let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::Y);
        // Above the inside: straight down.
        let p = Vec3::new(0.25, 0.25, 2.0);
        assert!((nearest_on_triangle(p, a, b, c) - Vec3::new(0.25, 0.25, 0.0)).length() < 1e-6);
        // Beyond a corner, beyond an edge, beyond the hypotenuse.
        assert_eq!(nearest_on_triangle(Vec3::new(-1.0, -1.0, 0.0), a, b, c), a);
        assert!(
            (nearest_on_triangle(Vec3::new(0.5, -1.0, 1.0), a, b, c) - Vec3::new(0.5, 0.0, 0.0))
                .length()
                < 1e-6
        );
        assert!(
            (nearest_on_triangle(Vec3::new(1.0, 1.0, 0.0), a, b, c) - Vec3::new(0.5, 0.5, 0.0))
                .length()
                < 1e-6
        );
    }

    #[test]
    fn weights_by_error_bars_give_the_harmonic_error() {
        // DETP 10 ± (se 3, bias 4: err 5), the paths 20 ± 5: equal weights.
        let (e, se, bias) = combined(
            (DVec3::splat(10.0), DVec3::splat(3.0), DVec3::splat(4.0)),
            (DVec3::splat(20.0), DVec3::splat(5.0)),
        );
        assert!((e.x - 15.0).abs() < 1e-12);
        let err = (se.x * se.x + bias.x * bias.x).sqrt();
        assert!((err - 1.0 / (2.0f64 / 25.0).sqrt()).abs() < 1e-12);
        // A channel either side states exact keeps DETP's.
        let (e, se, bias) = combined(
            (
                DVec3::new(1.0, 0.0, 2.0),
                DVec3::new(0.1, 0.0, 0.1),
                DVec3::ZERO,
            ),
            (DVec3::new(3.0, 5.0, 0.0), DVec3::new(0.1, 0.1, 0.0)),
        );
        assert_eq!((e.y, se.y, bias.y), (0.0, 0.0, 0.0));
        assert_eq!((e.z, se.z), (2.0, 0.1));
        assert!((e.x - 2.0).abs() < 1e-12);
    }
}
