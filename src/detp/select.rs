//! `--method auto` (paper §3, §5): pick the method from r = Δx/d and the number of
//! segments the sphere cache's innermost sphere would hold, by the zones this program
//! measured (docs/benchmarks.md, "The box tree"): below r = 1 the box tree, which scans
//! each cell's segments with all of its discs, took the least time of every method on
//! the Cornell box, the room and the tree (3× less than detp's disc BVH at r = 0.15 on the
//! Cornell box);
//! where its stored batch and lists would not fit in half the memory limit, the streaming
//! methods as before — detp's own disc BVH where discs are large against the spacing
//! (r < 0.2; the sphere cache where they are larger still and its innermost sphere's
//! segments stay in cache) — and Embree's disc BVH, which tests one tight box a disc, for
//! smaller discs.

use super::Method;

/// Segments of the innermost sphere that keep its arrays (32 B a segment) in a 1 MiB cache.
const CACHE_SEGMENTS: f64 = (1 << 20) as f64 / 32.0;
/// Below this r the sphere cache is kept: it beat Embree's disc BVH below r = 0.1, and lost
/// to detp's own at r = 0.05 and 0.03 (1.5× and 1.2× its wall time at 2 threads, Cornell
/// box, 10⁵ points), the gap closing as r falls; below 0.03 it was not measured.
const SPHERE_CACHE_BELOW_R: f32 = 0.03;
/// Below this r detp's own disc BVH took less thread time than Embree's in every
/// measured configuration (they tie at r ≈ 0.23 on the Cornell box).
const NATIVE_BVH_BELOW_R: f32 = 0.2;
/// Below this r the box tree took the least time of every method measured (10⁵ points,
/// wall time at 2 threads, lists kept at every other level: on the Cornell box 0.57× and
/// 0.86× disc-embree's at r = 0.52 and 1.03, and 1.22× at 2.05; in the room 0.43× at 0.23,
/// 0.52× at 0.35, 0.59× at 0.50 and a tie at 0.93; on the tree's vertices 0.59× disc-bvh's
/// at 0.13).
const BOX_TREE_BELOW_R: f32 = 1.0;

/// The choice and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    pub method: Method,
    pub r: f32,
    pub inner_segments: f64,
    pub reason: String,
}

/// Chooses for points spaced `spacing` apart (Δx), discs of radius `radius`, `segments`
/// segments and a scene of circumscribed radius `scene_radius`, with sphere ratio `q`;
/// `box_tree_fits` says whether the box tree's stored batch and lists fit in memory.
pub fn choose(
    spacing: f32,
    radius: f32,
    segments: f64,
    scene_radius: f32,
    q: f32,
    box_tree_fits: bool,
) -> Choice {
    let r = if radius > 0.0 {
        spacing / radius
    } else {
        f32::INFINITY
    };
    // The innermost sphere is the last radius r₀Qᵏ ≥ d, at most d/Q; uniformly spread
    // segments cross it in proportion to its radius squared (paper eq. 1).
    let inner = (radius / q).min(scene_radius);
    let inner_segments =
        segments * f64::from((inner / scene_radius.max(f32::MIN_POSITIVE)).powi(2));
    let fits = inner_segments <= CACHE_SEGMENTS;
    let (method, reason) = if r < BOX_TREE_BELOW_R && box_tree_fits {
        (
            Method::BoxTree,
            format!("r = Δx/d = {r:.3} < {BOX_TREE_BELOW_R}: each cell's segments are scanned by many discs, where the box tree was fastest in every configuration measured"),
        )
    } else if r < SPHERE_CACHE_BELOW_R && fits {
        (
            Method::SphereCache,
            format!("r = Δx/d = {r:.3} < {SPHERE_CACHE_BELOW_R}: discs much larger than the spacing, and the innermost sphere's ~{inner_segments:.0} segments fit in cache"),
        )
    } else if r < SPHERE_CACHE_BELOW_R {
        (Method::DiscBvh, format!("r = Δx/d = {r:.3} is small, but the innermost sphere would hold ~{inner_segments:.0} segments, beyond the cache; segments cross many discs, where detp's own disc BVH is fastest"))
    } else if r < NATIVE_BVH_BELOW_R {
        (Method::DiscBvh, format!("r = Δx/d = {r:.3} < {NATIVE_BVH_BELOW_R}: segments cross many discs, where detp's own disc BVH was fastest in every configuration measured"))
    } else {
        (Method::DiscEmbree, format!("r = Δx/d = {r:.3} ≥ {NATIVE_BVH_BELOW_R}: Embree's disc BVH was fastest in every such configuration measured"))
    };
    Choice {
        method,
        r,
        inner_segments,
        reason,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zones() {
        let without_box_tree =
            |spacing, radius, segments| choose(spacing, radius, segments, 7.7, 0.65, false).method;
        assert_eq!(without_box_tree(0.02, 0.8, 3.5e5), Method::SphereCache);
        assert_eq!(without_box_tree(0.02, 0.01, 3.5e5), Method::DiscEmbree);
        assert_eq!(without_box_tree(0.02, 0.15, 3.5e5), Method::DiscBvh);
        // Huge ray counts push the inner sphere out of cache.
        assert_eq!(without_box_tree(0.02, 0.8, 1e9), Method::DiscBvh);
        assert_eq!(without_box_tree(0.02, 0.3, 3.5e5), Method::DiscBvh);
        // Where the box tree fits, it takes every r below 1.
        for radius in [0.021, 0.051, 0.15, 0.8] {
            assert_eq!(
                choose(0.02, radius, 3.5e5, 7.7, 0.65, true).method,
                Method::BoxTree
            );
        }
        assert_eq!(
            choose(0.02, 0.019, 3.5e5, 7.7, 0.65, true).method,
            Method::DiscEmbree
        );
    }
}
