//! `--method auto` (paper §3, §5): pick the method from r = Δx/d and the number of
//! segments the sphere cache's innermost sphere would hold, by the zones this program
//! measured (docs/benchmarks.md): where discs are large against the spacing (r < 0.2), a
//! segment crosses tens of discs and detp's own disc BVH, which reads a leaf of eight
//! discs per candidate box, wins; the sphere cache only where they are larger still and
//! its innermost sphere's segments stay in cache; Embree's disc BVH, which tests one
//! tight box a disc, for smaller discs.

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

/// The choice and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    pub method: Method,
    pub r: f32,
    pub inner_segments: f64,
    pub reason: String,
}

/// Chooses for points spaced `spacing` apart (Δx), discs of radius `radius`, `segments`
/// segments and a scene of circumscribed radius `scene_radius`, with sphere ratio `q`.
pub fn choose(spacing: f32, radius: f32, segments: f64, scene_radius: f32, q: f32) -> Choice {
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
    let (method, reason) = if r < SPHERE_CACHE_BELOW_R && fits {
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
        assert_eq!(
            choose(0.02, 0.8, 3.5e5, 7.7, 0.65).method,
            Method::SphereCache
        );
        assert_eq!(
            choose(0.02, 0.01, 3.5e5, 7.7, 0.65).method,
            Method::DiscEmbree
        );
        assert_eq!(choose(0.02, 0.15, 3.5e5, 7.7, 0.65).method, Method::DiscBvh);
        // Huge ray counts push the inner sphere out of cache.
        assert_eq!(choose(0.02, 0.8, 1e9, 7.7, 0.65).method, Method::DiscBvh);
        assert_eq!(choose(0.02, 0.3, 3.5e5, 7.7, 0.65).method, Method::DiscBvh);
    }
}
