//! Points moved onto the surface they were meant for, and points outside the scene's
//! bounds named: what a run does to points as users give them before it builds their
//! discs.
//!
//! Points taken from one copy of a scene and used on another — gltfpack's quantized copy
//! moves vertices by up to half a quantization step, 1e-5 to 1e-4 of the diagonal — lie a
//! hair off the surface: behind it, a point is lifted by the surface offset (about 2^-15 of
//! its coordinates) to a plane that still runs behind the surface, every sector ray meets
//! the surface's back, and the disc reads as sealed inside closed geometry (exactly 0). So
//! each point looks along its normal line, [`TOLERANCE_SHARE`] of the diagonal either way,
//! for the nearest surface whose front faces its normal (or any double-sided one), and
//! moves onto it. A point with no such surface that near stays where it is: a point truly
//! inside closed geometry stays sealed. A point outside the bounds (expanded by the
//! tolerance) sees nothing and reads 0; it is reported, so that a units or frame mistake
//! is not silent.
//!
//! This module uses `embree` (the triangle BVH), `scene` (which faces are front, the
//! bounds), `geom` and `detp::points`; it knows nothing of photons or estimators, and it
//! never changes the points it is given: the caller decides where the moved positions go.

use crate::detp::points::Points;
use crate::embree::TriangleScene;
use crate::geom::Aabb;
use crate::scene::Scene;
use glam::{DVec3, Vec3};
use rayon::prelude::*;

/// How far along its normal line, as a share of the scene's bounding-box diagonal, a point
/// looks for its surface: 1e-4. Quantization moves surfaces by 1e-5 to 1e-4 of the
/// diagonal (gltfpack's 14-bit positions by at most half a step, 3·10⁻⁵), while real
/// geometry a point could be mistaken for — the floor under a box standing on it, the
/// other face of a thin wall — is rarely that close.
pub const TOLERANCE_SHARE: f32 = 1e-4;

/// Moves shorter than this share of the diagonal are rounding, not a point off its
/// surface: a point sampled on a triangle, or a vertex, lies a few float ulps from it, and
/// the surface offset lifts it clear by far more. Such a point keeps its position to the
/// bit, so that points on their surfaces give the results they gave before snapping.
const ON_SURFACE_SHARE: f32 = 1e-6;

/// Surfaces a normal line may cross within the tolerance before the search gives up: the
/// faces of thin geometry, coplanar copies.
const MAX_CROSSINGS: usize = 16;

/// Where the points go, and what moving them did.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapped {
    /// Per point, in order, the position to use (scene frame): on its surface, or the
    /// point's own where it had none within the tolerance or was already on it.
    pub positions: Vec<Vec3>,
    /// Points moved.
    pub moved: usize,
    /// The longest move (m); 0 when none moved.
    pub largest_move: f32,
    /// How far along its normal a point looked (m).
    pub tolerance: f32,
    /// Indices of the points outside the scene's bounds expanded by the tolerance.
    pub outside_bounds: Vec<usize>,
}

/// Moves each point of `points` onto the nearest surface of `scene` (through `bvh`) on its
/// normal line within the tolerance whose front faces its normal, or that is double-sided.
/// The same points give the same positions whatever the thread count.
pub fn snap_to_surfaces(points: &Points, scene: &Scene, bvh: &TriangleScene) -> Snapped {
    let extent = scene.extent();
    let tolerance = TOLERANCE_SHARE * extent;
    let on_surface = ON_SURFACE_SHARE * extent;
    let moves: Vec<f32> = points
        .positions
        .par_iter()
        .zip(&points.normals)
        .map(
            |(&p, &n)| match surface_on_line(scene, bvh, p, n, tolerance) {
                Some(offset) if offset.abs() > on_surface => offset,
                _ => 0.0,
            },
        )
        .collect();
    let positions = points
        .positions
        .iter()
        .zip(&points.normals)
        .zip(&moves)
        .map(|((&p, &n), &offset)| if offset == 0.0 { p } else { p + n * offset })
        .collect();
    let expanded = Aabb {
        min: scene.bounds.min - Vec3::splat(tolerance),
        max: scene.bounds.max + Vec3::splat(tolerance),
    };
    Snapped {
        positions,
        moved: moves.iter().filter(|&&m| m != 0.0).count(),
        largest_move: moves.iter().fold(0.0f32, |a, &m| a.max(m.abs())),
        tolerance,
        outside_bounds: (0..points.len())
            .filter(|&i| !expanded.contains(points.positions[i]))
            .collect(),
    }
}

/// The signed distance along `n` from `p` to the nearest surface on the line through `p`
/// within `tolerance` either way that `p` may be on: one whose front faces `n`, or any
/// double-sided one not seen edge-on. One ray from `p − n·tolerance` to `p + n·tolerance`,
/// walked past the surfaces that do not qualify.
fn surface_on_line(
    scene: &Scene,
    bvh: &TriangleScene,
    p: Vec3,
    n: Vec3,
    tolerance: f32,
) -> Option<f32> {
    let start = p - n * tolerance;
    let mut t_near = 0.0f32;
    let mut nearest: Option<f32> = None;
    for _ in 0..MAX_CROSSINGS {
        let Some(hit) = bvh.intersect(start, n, t_near, 2.0 * tolerance) else {
            break;
        };
        let facing = scene.triangle_area_normal(hit.triangle).1.dot(n);
        let double_sided = scene.material_of(hit.triangle).double_sided;
        if facing > 0.0 || (double_sided && facing != 0.0) {
            let offset = hit.t - tolerance;
            if nearest.is_none_or(|o| offset.abs() < o.abs()) {
                nearest = Some(offset);
            }
            // Hits come in increasing t: none further on is nearer to p.
            if offset >= 0.0 {
                break;
            }
        }
        // Past this surface. Coplanar faces at one t (a box's bottom on the floor) are seen
        // one of them only; either way the point stays inside what it is inside.
        t_near = hit.t.next_up();
    }
    nearest
}

impl Snapped {
    /// What a run tells its user: how far points were moved, and a warning naming up to
    /// three of the points outside the bounds (index and world coordinates), which read 0.
    pub fn notes(&self, points: &Points, scene: &Scene) -> Vec<String> {
        let mut notes = Vec::new();
        if self.moved > 0 {
            notes.push(format!(
                "moved {} of {} points onto their surfaces, by at most {} (tolerance {}, {:e} of the diagonal)",
                self.moved,
                points.len(),
                length(self.largest_move),
                length(self.tolerance),
                TOLERANCE_SHARE
            ));
        }
        if !self.outside_bounds.is_empty() {
            let world = |p: Vec3| coordinates(p.as_dvec3() + scene.origin);
            let named: Vec<String> = self
                .outside_bounds
                .iter()
                .take(3)
                .map(|&i| format!("point {i} at {}", coordinates(points.world[i])))
                .collect();
            notes.push(format!(
                "warning: {} of {} points lie outside the scene's bounds [{} .. {}] m, e.g. {}: they read 0; check the units and frame of the points file",
                self.outside_bounds.len(),
                points.len(),
                world(scene.bounds.min),
                world(scene.bounds.max),
                named.join(", ")
            ));
        }
        notes
    }
}

/// A length in µm, mm or m, to three significant digits.
fn length(metres: f32) -> String {
    let m = f64::from(metres);
    let (value, unit) = if m < 1e-3 {
        (m * 1e6, "µm")
    } else if m < 1.0 {
        (m * 1e3, "mm")
    } else {
        (m, "m")
    };
    let decimals = if value >= 100.0 {
        0
    } else if value >= 10.0 {
        1
    } else {
        2
    };
    format!("{value:.decimals$} {unit}")
}

/// `(x, y, z)` with at most four decimals, trailing zeros dropped.
fn coordinates(p: DVec3) -> String {
    let short = |x: f64| {
        let text = format!("{x:.4}");
        let text = text.trim_end_matches('0').trim_end_matches('.');
        if text == "-0" {
            "0".to_string()
        } else {
            text.to_string()
        }
    };
    format!("({}, {}, {})", short(p.x), short(p.y), short(p.z))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::embree::{BuildQuality, Device};
    use crate::output::gltf_writer::{GltfDocument, MaterialData, MeshData};
    use crate::scene::{load, LoadOptions};

    /// A quad with corners `a`, `b`, `c`, `d`, counter-clockwise seen from its front.
    fn quad(corners: [Vec3; 4], material: usize) -> MeshData {
        MeshData {
            name: "quad".into(),
            positions: corners.to_vec(),
            normals: None,
            indices: vec![0, 1, 2, 0, 2, 3],
            material,
            ..MeshData::default()
        }
    }

    /// A 2 m floor at y = 0 facing up, a closed box [0.4, 0.6] × [0, 0.2] × [−0.1, 0.1]
    /// standing flush on it facing out, and a double-sided sheet at y = 0.3 over
    /// x ∈ [−0.8, −0.2], its front up.
    fn scene() -> (Scene, TriangleScene) {
        let v = Vec3::new;
        let (a, b) = (v(0.4, 0.0, -0.1), v(0.6, 0.2, 0.1));
        let mut meshes = vec![
            quad(
                [
                    v(-1.0, 0.0, -1.0),
                    v(-1.0, 0.0, 1.0),
                    v(1.0, 0.0, 1.0),
                    v(1.0, 0.0, -1.0),
                ],
                0,
            ),
            quad(
                [
                    v(-0.8, 0.3, -0.3),
                    v(-0.8, 0.3, 0.3),
                    v(-0.2, 0.3, 0.3),
                    v(-0.2, 0.3, -0.3),
                ],
                1,
            ),
        ];
        // The box's faces as (corner, two edges) wound so that edge1 × edge2 points out.
        let size = b - a;
        let (x, y, z) = (
            v(size.x, 0.0, 0.0),
            v(0.0, size.y, 0.0),
            v(0.0, 0.0, size.z),
        );
        for (corner, e1, e2) in [
            (a, x, z),
            (a + y, z, x),
            (a, z, y),
            (a + x, y, z),
            (a, y, x),
            (a + z, x, y),
        ] {
            meshes.push(quad(
                [corner, corner + e1, corner + e1 + e2, corner + e2],
                0,
            ));
        }
        let material = |name: &str, double_sided| MaterialData {
            name: name.into(),
            base_color: Vec3::splat(0.5),
            double_sided,
            ..MaterialData::default()
        };
        let doc = GltfDocument {
            meshes,
            materials: vec![material("single", false), material("double", true)],
            ..GltfDocument::default()
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("snap.glb");
        doc.write(&path).unwrap();
        let scene = load(&path, &LoadOptions::default()).unwrap();
        let device = Device::new().unwrap();
        let bvh = crate::bvh::build(&device, &scene, BuildQuality::Medium).unwrap();
        (scene, bvh)
    }

    fn points_at(scene: &Scene, at: &[(Vec3, Vec3)]) -> Points {
        Points {
            positions: at
                .iter()
                .map(|(p, _)| (p.as_dvec3() - scene.origin).as_vec3())
                .collect(),
            normals: at.iter().map(|(_, n)| *n).collect(),
            world: at.iter().map(|(p, _)| p.as_dvec3()).collect(),
        }
    }

    #[test]
    fn points_a_hair_off_their_surface_move_onto_it_and_others_stay() {
        let (scene, bvh) = scene();
        let tolerance = TOLERANCE_SHARE * scene.bounds.diagonal();
        let half = 0.5 * tolerance;
        let v = Vec3::new;
        let at = [
            // Behind the floor and in front of it by half the tolerance: onto it.
            (v(0.1, -half, 0.2), Vec3::Y),
            (v(0.1, half, 0.2), Vec3::Y),
            // Twice the tolerance behind: stays.
            (v(0.1, -2.0 * tolerance, 0.2), Vec3::Y),
            // On the floor: stays, to the bit.
            (v(0.1, 0.0, 0.2), Vec3::Y),
            // On the floor under the box, and in the middle of the box: stay.
            (v(0.5, 0.0, 0.0), Vec3::Y),
            (v(0.5, 0.1, 0.0), Vec3::Y),
            // Over the box's top, looking down at its back (single-sided): stays.
            (v(0.5, 0.2 + half, 0.0), -Vec3::Y),
            // Over the double-sided sheet, looking down at its back: onto it.
            (v(-0.5, 0.3 + half, 0.0), -Vec3::Y),
        ];
        let points = points_at(&scene, &at);
        let snapped = snap_to_surfaces(&points, &scene, &bvh);
        let world: Vec<Vec3> = snapped
            .positions
            .iter()
            .map(|p| (p.as_dvec3() + scene.origin).as_vec3())
            .collect();
        // f32 rounding of the hit, far below the tolerance.
        let rounding = 1e-6;
        for (i, expected_y) in [(0, 0.0), (1, 0.0), (7, 0.3)] {
            assert!(
                (world[i].y - expected_y).abs() < rounding,
                "point {i} at {}",
                world[i]
            );
            let across = (world[i] - at[i].0) * Vec3::new(1.0, 0.0, 1.0);
            assert!(across.length() < rounding);
        }
        for i in 2..7 {
            assert_eq!(snapped.positions[i], points.positions[i], "point {i}");
        }
        assert_eq!(snapped.moved, 3);
        assert!((snapped.largest_move - half).abs() < rounding);
        assert_eq!(snapped.tolerance, tolerance);
        // Twice the tolerance below the floor is below the bounds, too.
        assert_eq!(snapped.outside_bounds, vec![2]);
        let notes = snapped.notes(&points, &scene);
        assert!(notes[0].starts_with("moved 3 of 8 points"), "{notes:?}");
        assert!(
            notes[1].contains("e.g. point 2 at (0.1, -0.0006, 0.2)"),
            "{notes:?}"
        );
    }

    #[test]
    fn points_outside_the_bounds_are_named() {
        let (scene, bvh) = scene();
        let v = Vec3::new;
        let at = [
            (v(0.1, 0.0, 0.2), Vec3::Y),
            (v(5.0, 5.0, 5.0), Vec3::Y),
            (v(0.0, -0.5, 0.0), Vec3::Y),
        ];
        let points = points_at(&scene, &at);
        let snapped = snap_to_surfaces(&points, &scene, &bvh);
        assert_eq!(snapped.moved, 0);
        assert_eq!(snapped.outside_bounds, vec![1, 2]);
        let notes = snapped.notes(&points, &scene);
        assert_eq!(notes.len(), 1);
        assert_eq!(
            notes[0],
            "warning: 2 of 3 points lie outside the scene's bounds [(-1, 0, -1) .. (1, 0.3, 1)] m, \
             e.g. point 1 at (5, 5, 5), point 2 at (0, -0.5, 0): they read 0; check the units and \
             frame of the points file"
        );
    }

    #[test]
    fn the_same_points_snap_alike_on_any_thread_count() {
        let (scene, bvh) = scene();
        let tolerance = TOLERANCE_SHARE * scene.bounds.diagonal();
        let at: Vec<(Vec3, Vec3)> = (0..200)
            .map(|i| {
                let s = i as f32 / 200.0;
                let p = Vec3::new(1.8 * s - 0.9, (s - 0.5) * 1.5 * tolerance, 0.7 - s);
                (p, Vec3::new(0.1 * s, 1.0, -0.05).normalize())
            })
            .collect();
        let points = points_at(&scene, &at);
        let on = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| snap_to_surfaces(&points, &scene, &bvh))
        };
        let one = on(1);
        assert!(one.moved > 100, "{} moved", one.moved);
        assert_eq!(one, on(4));
    }

    #[test]
    fn lengths_and_coordinates_read_short() {
        assert_eq!(length(21.34e-6), "21.3 µm");
        assert_eq!(length(96.07e-6), "96.1 µm");
        assert_eq!(length(2.5e-3), "2.50 mm");
        assert_eq!(coordinates(DVec3::new(-0.28, 0.0, 5.0)), "(-0.28, 0, 5)");
        assert_eq!(
            coordinates(DVec3::new(-1e-9, 0.56, 0.27999)),
            "(0, 0.56, 0.28)"
        );
    }
}
