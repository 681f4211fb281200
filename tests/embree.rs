//! The Embree wrapper against hand-computed hits, and its refusals.

use detp::embree::{Device, TriangleScene};
use glam::Vec3;

#[test]
fn closest_hit_on_known_triangles() {
    let device = Device::new().unwrap();
    assert!(
        matches!(device.version() / 10000, 3 | 4),
        "version {}",
        device.version_string()
    );
    // Two triangles in the planes z = 1 and z = 3.
    let positions = [
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(2.0, 0.0, 1.0),
        Vec3::new(0.0, 2.0, 1.0),
        Vec3::new(0.0, 0.0, 3.0),
        Vec3::new(2.0, 0.0, 3.0),
        Vec3::new(0.0, 2.0, 3.0),
    ];
    let scene = TriangleScene::new(&device, &positions, &[[0, 1, 2], [3, 4, 5]]).unwrap();
    assert_eq!(scene.triangle_count(), 2);
    let origin = Vec3::new(0.5, 0.25, 0.0);
    let hit = scene
        .intersect(origin, Vec3::Z, 0.0, f32::INFINITY)
        .unwrap();
    assert_eq!(hit.triangle, 0);
    assert!((hit.t - 1.0).abs() < 1e-6);
    // Barycentrics: p = v0 + u (v1 − v0) + v (v2 − v0) = (2u, 2v).
    assert!((hit.u - 0.25).abs() < 1e-6 && (hit.v - 0.125).abs() < 1e-6);
    // Winding (v0, v1, v2) counter-clockwise seen from +z: the normal is +z.
    assert!(hit.normal.normalize().distance(Vec3::Z) < 1e-6);
    // Starting past the first plane finds the second; tfar short of both finds none.
    let second = scene
        .intersect(origin, Vec3::Z, 1.5, f32::INFINITY)
        .unwrap();
    assert_eq!(second.triangle, 1);
    assert!((second.t - 3.0).abs() < 1e-6);
    assert!(scene.intersect(origin, Vec3::Z, 0.0, 0.9).is_none());
    assert!(
        scene
            .intersect(Vec3::new(1.5, 1.5, 0.0), Vec3::Z, 0.0, f32::INFINITY)
            .is_none(),
        "outside the triangles"
    );
}

#[test]
fn bad_input_is_an_error_not_a_crash() {
    let device = Device::new().unwrap();
    let positions = [Vec3::ZERO, Vec3::X, Vec3::Y];
    let err = TriangleScene::new(&device, &positions, &[[0, 1, 3]])
        .err()
        .unwrap();
    assert!(err.to_string().contains("beyond the 3"), "{err}");
    let err = TriangleScene::new(
        &device,
        &[Vec3::ZERO, Vec3::X, Vec3::new(f32::NAN, 0.0, 0.0)],
        &[[0, 1, 2]],
    )
    .err()
    .unwrap();
    assert!(err.to_string().contains("not finite"), "{err}");
    // An empty scene is valid and hits nothing.
    let empty = TriangleScene::new(&device, &[], &[]).unwrap();
    assert!(empty
        .intersect(Vec3::ZERO, Vec3::X, 0.0, f32::INFINITY)
        .is_none());
}

/// Distance from `p` to the triangle `[a, b, c]`, in f64: the closest point by the
/// triangle's Voronoi regions (Ericson, Real-Time Collision Detection, §5.1.5).
fn distance_to_triangle(p: glam::DVec3, [a, b, c]: [glam::DVec3; 3]) -> f64 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return p.distance(a);
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return p.distance(b);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return p.distance(a + ab * (d1 / (d1 - d3)));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return p.distance(c);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return p.distance(a + ac * (d2 / (d2 - d6)));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return p.distance(b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))));
    }
    let denominator = 1.0 / (va + vb + vc);
    p.distance(a + ab * (vb * denominator) + ac * (vc * denominator))
}

#[test]
fn point_queries_find_every_triangle_within_reach_instances_too() {
    use detp::embree::{BuildQuality, InstancedMesh, TriangleMesh};
    use glam::{Affine3A, Quat};
    let device = Device::new().unwrap();
    let mut rng = detp::photon::PhotonRng::for_photon(77, 0);
    let mut u = move || rng.uniform();
    let mut soup = |count: usize, size: f32| -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let positions: Vec<Vec3> = (0..count)
            .flat_map(|_| {
                let at = Vec3::new(u(), u(), u()) * 4.0 - 2.0;
                let mut corner = || at + (Vec3::new(u(), u(), u()) - 0.5) * size;
                [corner(), corner(), corner()]
            })
            .collect();
        let triangles = (0..count as u32)
            .map(|i| [3 * i, 3 * i + 1, 3 * i + 2])
            .collect();
        (positions, triangles)
    };
    let (world_positions, world_triangles) = soup(600, 0.4);
    let (mesh_positions, mesh_triangles) = soup(200, 0.3);
    // A rotation with a non-uniform scale: no similarity, which Embree's point query
    // answers through the instance's box.
    let transforms = [
        Affine3A::from_translation(Vec3::new(0.5, 0.0, 0.0)),
        Affine3A::from_scale_rotation_translation(
            Vec3::new(1.0, 0.4, 2.0),
            Quat::from_rotation_y(0.7),
            Vec3::new(-0.3, 0.2, 0.1),
        ),
    ];
    let scene = TriangleScene::build(
        &device,
        TriangleMesh {
            positions: &world_positions,
            triangles: &world_triangles,
            filter: None,
        },
        vec![InstancedMesh {
            mesh: TriangleMesh {
                positions: &mesh_positions,
                triangles: &mesh_triangles,
                filter: None,
            },
            transforms: &transforms,
        }],
        BuildQuality::High,
    )
    .unwrap();
    // Every triangle's world corners, in the scene's id order: the world mesh's, then
    // each instance's.
    let mut corners: Vec<[glam::DVec3; 3]> = world_triangles
        .iter()
        .map(|t| t.map(|i| world_positions[i as usize].as_dvec3()))
        .collect();
    for transform in &transforms {
        corners.extend(mesh_triangles.iter().map(|t| {
            t.map(|i| {
                transform
                    .transform_point3(mesh_positions[i as usize])
                    .as_dvec3()
            })
        }));
    }
    let mut found = Vec::new();
    let mut instanced_found = 0;
    for _ in 0..300 {
        let centre = Vec3::new(u(), u(), u()) * 4.4 - 2.2;
        let radius = 0.02 + 0.3 * u();
        assert!(scene.triangles_near(centre, radius, usize::MAX, &mut found));
        assert!(
            found.windows(2).all(|w| w[0] < w[1]),
            "ascending, each once"
        );
        for (id, triangle) in corners.iter().enumerate() {
            let distance = distance_to_triangle(centre.as_dvec3(), *triangle);
            if distance <= f64::from(radius) * (1.0 - 1e-4) {
                assert!(
                    found.binary_search(&(id as u32)).is_ok(),
                    "triangle {id}, {distance} m from {centre}, not found within {radius} m"
                );
                instanced_found += usize::from(id >= world_triangles.len());
            }
        }
        // A cap below what lies within reach stops the query and says so.
        if found.len() > 1 {
            assert!(!scene.triangles_near(centre, radius, found.len() - 1, &mut found));
        }
    }
    assert!(
        instanced_found > 50,
        "{instanced_found} instanced triangles in reach"
    );
}
