//! Finishing, optional (`--near-paths N`): path-traced light at the points where other
//! geometry lies within the outer disc radius d — a pocket under a bowl, a book's side in a
//! gap, a chair seat by its slats. There the irradiance changes on the scale of that
//! geometry, a disc small enough to follow it sees too few photons, and the bias left is
//! what keeps a cluttered interior's error above 1 % (docs/methods.md, "A radius for each
//! point"). Each such point's N paths ([`crate::reference`]) are combined with its DETP
//! value by their stated errors. Which points are path-traced is fixed by the geometry
//! alone, and each point's paths by the seed and its index, so the result is the same at
//! any thread count and for every DETP method. This module reads the finished estimate and
//! the scene; it knows nothing of batches, discs or the radius rule.

use super::{Estimate, Options, Progress};
use crate::detp::points::Points;
use crate::embree::TriangleScene;
use crate::reference::{self, ReferenceSettings, DEFAULT_TAIL_LIMIT};
use crate::scene::Scene;
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use serde_json::json;
use std::time::Instant;

/// Triangles within reach beyond which a point counts as by other geometry without
/// measuring each (a leaf in a crown, a shelf of books).
const MOST_NEAR: usize = 256;
/// Cosine above which a triangle faces the way the point's surface does: with its plane
/// through the point, it is that surface (a coplanar neighbour), not other geometry.
const SAME_FACING: f32 = 0.999;
/// Distance from the point's tangent plane, as a share of the scene's diagonal, within
/// which a triangle's plane is the point's own surface (the snapping tolerance).
const PLANE_SHARE: f32 = 1e-4;
/// Decorrelates the points' paths from a reference run with the same seed.
const NEAR_SEED: u64 = 0x4E45_4152_5041_5448;

/// Whether each point has other geometry within `reach` of it: a triangle, not on the
/// point's own surface (coplanar and facing alike) nor wholly behind its tangent plane,
/// whose nearest point is nearer than `reach`.
pub fn by_other_geometry(
    scene: &Scene,
    bvh: &TriangleScene,
    positions: &[Vec3],
    normals: &[Vec3],
    reach: f32,
) -> Vec<bool> {
    let tolerance = PLANE_SHARE * scene.bounds.diagonal();
    positions
        .par_iter()
        .zip(normals)
        .map_init(Vec::new, |ids, (&p, &n)| {
            if !bvh.triangles_near(p, reach, MOST_NEAR, ids) {
                return true;
            }
            ids.iter().any(|&id| {
                let corners = scene.triangle_vertices(id);
                let [a, b, c] = corners;
                let facing = (b - a).cross(c - a).normalize_or_zero();
                let own =
                    facing.dot(n).abs() > SAME_FACING && (a - p).dot(facing).abs() < tolerance;
                let behind = corners.iter().all(|&v| (v - p).dot(n) < tolerance);
                !own && !behind && (nearest_on_triangle(p, a, b, c) - p).length() < reach
            })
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

/// Combines, at every point of `estimate` with other geometry within its outer radius,
/// `options.near_paths` path-traced paths (four times as many where a pilot of a quarter
/// of them shows a heavy tail, as `detp reference` does) with the DETP value, channel by
/// channel, by weights 1/err² (err = √(se² + bias²) for DETP, the paths' standard error
/// for them): the combined standard error and bias are the weighted ones, so the stated
/// error is 1/√(Σ 1/err²). A channel either side states as exact (0) keeps DETP's value: the paths
/// reading 0 in a pocket they did not find light in is no proof of darkness. `points`
/// are the run's points as given (snapped here as the run snapped them).
pub fn add_paths(
    estimate: &mut Estimate,
    scene: &Scene,
    bvh: &TriangleScene,
    points: &Points,
    options: &Options,
    progress: &(dyn Fn(Progress) + Sync),
) {
    if options.near_paths == 0 {
        return;
    }
    let start = Instant::now();
    let snapped = crate::detp::snap::snap_to_surfaces(points, scene, bvh);
    let near = by_other_geometry(
        scene,
        bvh,
        &snapped.positions,
        &points.normals,
        estimate.radius,
    );
    let chosen: Vec<usize> = (0..near.len()).filter(|&i| near[i]).collect();
    progress(Progress::Begin {
        phase: "path tracing the points by other geometry",
        total: chosen.len() as u64,
        unit: "points",
    });
    let settings = ReferenceSettings {
        spp: options.near_paths,
        max_spp: options.near_paths.saturating_mul(4),
        tail_limit: DEFAULT_TAIL_LIMIT,
        seed: options.seed ^ NEAR_SEED,
        max_depth: u32::from(options.max_bounces),
    };
    let traced = reference::irradiance_of_indices(
        scene,
        bvh,
        &chosen
            .iter()
            .map(|&i| snapped.positions[i])
            .collect::<Vec<_>>(),
        &chosen
            .iter()
            .map(|&i| points.normals[i])
            .collect::<Vec<_>>(),
        &chosen.iter().map(|&i| i as u64).collect::<Vec<_>>(),
        &settings,
        &|n| progress(Progress::Advance(n)),
    );
    progress(Progress::End);
    for (k, &i) in chosen.iter().enumerate() {
        let (e, se, bias) = combined(
            (
                estimate.irradiance[i],
                estimate.standard_error[i],
                estimate.bias[i],
            ),
            (traced.irradiance[k], traced.standard_error[k]),
        );
        estimate.irradiance[i] = e;
        estimate.standard_error[i] = se;
        estimate.bias[i] = bias;
    }
    estimate.notes.push(format!(
        "near paths: {} paths at each of {} points with other geometry within d = {:.5} m, combined with DETP by their error bars",
        options.near_paths,
        chosen.len(),
        estimate.radius
    ));
    estimate.stats.insert(
        "near_paths".into(),
        json!({"paths": options.near_paths, "points": chosen.len(),
               "seconds": start.elapsed().as_secs_f64()}),
    );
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
