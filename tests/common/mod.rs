//! Shared helpers for the integration tests: small scenes written as real glTF files and
//! loaded back through the public loader.
#![allow(dead_code)]

pub mod exr_reader;

use detp::embree::{Device, TriangleScene};
use detp::output::gltf_writer::{GltfDocument, LightData, MaterialData, MeshData, PunctualLight};
use detp::scene::{load, LoadOptions, Scene};
use glam::Vec3;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the `detp` binary with `args`.
pub fn detp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_detp"))
        .args(args)
        .output()
        .expect("run detp")
}

/// Runs `detp` and fails the test, with its stderr, unless it succeeds.
pub fn detp_ok(args: &[&str]) -> Output {
    let out = detp(args);
    assert!(
        out.status.success(),
        "detp {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Rows of a `detp irradiance` CSV (`x,y,z,nx,ny,nz,E_r,E_g,E_b,se_r,se_g,se_b`, then
/// `bias_r,bias_g,bias_b,err_r,err_g,err_b,d_m`), its header checked.
pub fn irradiance_rows(path: &Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).expect("irradiance CSV written");
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some(
            "x,y,z,nx,ny,nz,E_r,E_g,E_b,se_r,se_g,se_b,bias_r,bias_g,bias_b,err_r,err_g,err_b,d_m"
        ),
        "{}",
        path.display()
    );
    lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// The committed Cornell box.
pub fn cornell_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/cornell-box.gltf")
}

pub fn write(dir: &Path, name: &str, doc: &GltfDocument) -> PathBuf {
    let path = dir.join(name);
    doc.write(&path).expect("write test scene");
    path
}

pub fn load_scene(path: &Path) -> Scene {
    load(path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// The scene's BVH at the quality runs of the tests' size get (`auto`).
pub fn bvh(scene: &Scene) -> TriangleScene {
    let device = Device::new().expect("Embree device");
    detp::bvh::build(&device, scene, detp::embree::BuildQuality::Medium).expect("BVH")
}

/// A square of side `side` in the plane y = `height`, centred on the y axis, front face
/// looking along `up_sign` × +Y.
pub fn square(name: &str, height: f32, side: f32, material: usize, up_sign: f32) -> MeshData {
    let h = 0.5 * side;
    let positions = vec![
        Vec3::new(-h, height, -h),
        Vec3::new(h, height, -h),
        Vec3::new(h, height, h),
        Vec3::new(-h, height, h),
    ];
    // (−h,−h) → (−h,+h) → (+h,+h) is counter-clockwise seen from above.
    let indices = if up_sign > 0.0 {
        vec![0, 3, 2, 0, 2, 1]
    } else {
        vec![0, 1, 2, 0, 2, 3]
    };
    MeshData {
        name: name.into(),
        positions,
        normals: None,
        indices,
        material,
        ..MeshData::default()
    }
}

pub fn material(name: &str, albedo: f32) -> MaterialData {
    MaterialData {
        name: name.into(),
        base_color: Vec3::splat(albedo),
        emission: Vec3::ZERO,
        double_sided: false,
        ..MaterialData::default()
    }
}

pub fn point_light(position: Vec3, intensity: f32) -> PunctualLight {
    PunctualLight {
        name: "point".into(),
        kind: LightData::Point,
        color: Vec3::ONE,
        intensity,
        position,
        direction: Vec3::NEG_Y,
    }
}

/// The six faces of the cube [−1, 1]³ as (centre, u, v): the face is centre ± u ± v, and
/// −centre is its inward normal.
pub fn cube_faces() -> Vec<(Vec3, Vec3, Vec3)> {
    let axes = [
        (Vec3::X, Vec3::Y, Vec3::Z),
        (Vec3::Y, Vec3::Z, Vec3::X),
        (Vec3::Z, Vec3::X, Vec3::Y),
    ];
    axes.iter()
        .flat_map(|&(n, u, v)| [(-n, u, v), (n, u, v)])
        .collect()
}

/// A cube face wound so that its front side looks at the cube's centre.
pub fn inward_face(centre: Vec3, u: Vec3, v: Vec3, material: usize) -> MeshData {
    let corners = [
        centre - u - v,
        centre + u - v,
        centre + u + v,
        centre - u + v,
    ];
    let inward = (corners[1] - corners[0])
        .cross(corners[2] - corners[0])
        .dot(-centre)
        > 0.0;
    let indices = if inward {
        vec![0, 1, 2, 0, 2, 3]
    } else {
        vec![0, 2, 1, 0, 3, 2]
    };
    MeshData {
        name: "face".into(),
        positions: corners.to_vec(),
        normals: None,
        indices,
        material,
        ..MeshData::default()
    }
}

/// The closed cube [−1, 1]³, every face looking in.
pub fn closed_cube(material: usize) -> Vec<MeshData> {
    cube_faces()
        .into_iter()
        .map(|(c, u, v)| inward_face(c, u, v, material))
        .collect()
}

/// Points at world positions with normals, in `scene`'s frame.
pub fn points_at(scene: &Scene, at: &[(Vec3, Vec3)]) -> detp::detp::points::Points {
    detp::detp::points::Points {
        positions: at
            .iter()
            .map(|(p, _)| (p.as_dvec3() - scene.origin).as_vec3())
            .collect(),
        normals: at.iter().map(|(_, n)| n.normalize()).collect(),
        world: at.iter().map(|(p, _)| p.as_dvec3()).collect(),
    }
}

/// A black 20 m floor at y = 0 under a point light of `intensity` W/sr at `height`, written
/// to `dir`: the direct light alone, known in closed form.
pub fn black_plane_scene(dir: &Path, height: f32, intensity: f32) -> PathBuf {
    let doc = GltfDocument {
        meshes: vec![square("floor", 0.0, 20.0, 0, 1.0)],
        materials: vec![material("black", 0.0)],
        lights: vec![point_light(Vec3::new(0.0, height, 0.0), intensity)],
        ..GltfDocument::default()
    };
    write(dir, "plane.gltf", &doc)
}

/// Whether Debian's gltfpack is on PATH; without it a test says so and passes, unless
/// DETP_REQUIRE_GLTFPACK=1 (as in CI), when it fails.
pub fn gltfpack_available() -> bool {
    let found = Command::new("gltfpack").arg("-h").output().is_ok_and(|o| {
        String::from_utf8_lossy(&o.stdout).contains("gltfpack")
            || String::from_utf8_lossy(&o.stderr).contains("gltfpack")
    });
    if !found {
        assert!(
            std::env::var("DETP_REQUIRE_GLTFPACK").as_deref() != Ok("1"),
            "gltfpack is not on PATH, and DETP_REQUIRE_GLTFPACK=1 requires it"
        );
        eprintln!("SKIPPED: gltfpack is not on PATH (set DETP_REQUIRE_GLTFPACK=1 to require it)");
    }
    found
}

/// Runs gltfpack on `input` into `output` with `extra` flags, which must succeed.
pub fn gltfpack(input: &Path, output: &Path, extra: &[&str]) {
    let run = Command::new("gltfpack")
        .args(extra)
        .arg("-i")
        .arg(input)
        .arg("-o")
        .arg(output)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "gltfpack {extra:?} failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
}

/// Asserts that `scene`'s one camera, a perspective one, sees every named target (world
/// coordinates): in front of it, inside its picture, and not hidden behind anything.
pub fn assert_camera_sees(scene: &Scene, bvh: &TriangleScene, targets: &[(&str, Vec3)]) {
    assert_eq!(scene.cameras.len(), 1);
    let camera = &scene.cameras[0];
    let detp::scene::Projection::Perspective { yfov, aspect } = camera.projection else {
        panic!("a perspective camera");
    };
    let aspect = aspect.expect("an aspect ratio");
    let forward = camera.forward.normalize();
    let right = forward.cross(camera.up).normalize();
    let up = right.cross(forward);
    let half_height = (0.5 * yfov).tan();
    for &(name, target) in targets {
        let p = (target.as_dvec3() - scene.origin).as_vec3();
        let to = p - camera.position;
        let depth = to.dot(forward);
        assert!(depth > 0.0, "{name} is behind the camera");
        let (x, y) = (to.dot(right) / depth, to.dot(up) / depth);
        assert!(
            y.abs() < half_height && x.abs() < half_height * aspect,
            "{name} is outside the picture ({x}, {y})"
        );
        let hit = bvh
            .intersect(camera.position, to.normalize(), 0.0, f32::INFINITY)
            .unwrap();
        assert!(
            (hit.t - to.length()).abs() < 1e-4,
            "{name} is hidden: {} m along, {} m away",
            hit.t,
            to.length()
        );
    }
}

/// `detp scene NAME` written into `dir` as `NAME.glb`.
pub fn write_generated(dir: &Path, name: &str) -> PathBuf {
    let path = dir.join(format!("{name}.glb"));
    detp_ok(&["scene", name, "--out", path.to_str().unwrap()]);
    path
}

/// `detp scene NAME`, loaded, with its triangle BVH.
pub fn generated(name: &str) -> (Scene, TriangleScene) {
    let dir = tempfile::tempdir().unwrap();
    let scene = load_scene(&write_generated(dir.path(), name));
    let bvh = bvh(&scene);
    (scene, bvh)
}

/// A point of a generator's frame (world coordinates) in the loaded scene's frame.
pub fn in_frame(scene: &Scene, p: Vec3) -> Vec3 {
    (p.as_dvec3() - scene.origin).as_vec3()
}

pub fn material_name(scene: &Scene, triangle: u32) -> &str {
    &scene.material_of(triangle).name
}

/// A quad with corners `a`, `b`, `c`, `d` (counter-clockwise seen from its front).
pub fn quad(name: &str, corners: [Vec3; 4], material: usize) -> MeshData {
    MeshData {
        name: name.into(),
        positions: corners.to_vec(),
        normals: None,
        indices: vec![0, 1, 2, 0, 2, 3],
        material,
        ..MeshData::default()
    }
}

/// The six faces of the box [min, max], facing out.
pub fn outward_box(min: Vec3, max: Vec3, material: usize) -> Vec<MeshData> {
    let c = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
    let (a, b) = (min, max);
    vec![
        quad(
            "bottom",
            [
                c(a.x, a.y, a.z),
                c(b.x, a.y, a.z),
                c(b.x, a.y, b.z),
                c(a.x, a.y, b.z),
            ],
            material,
        ),
        quad(
            "top",
            [
                c(a.x, b.y, a.z),
                c(a.x, b.y, b.z),
                c(b.x, b.y, b.z),
                c(b.x, b.y, a.z),
            ],
            material,
        ),
        quad(
            "left",
            [
                c(a.x, a.y, a.z),
                c(a.x, a.y, b.z),
                c(a.x, b.y, b.z),
                c(a.x, b.y, a.z),
            ],
            material,
        ),
        quad(
            "right",
            [
                c(b.x, a.y, a.z),
                c(b.x, b.y, a.z),
                c(b.x, b.y, b.z),
                c(b.x, a.y, b.z),
            ],
            material,
        ),
        quad(
            "back",
            [
                c(a.x, a.y, a.z),
                c(a.x, b.y, a.z),
                c(b.x, b.y, a.z),
                c(b.x, a.y, a.z),
            ],
            material,
        ),
        quad(
            "front",
            [
                c(a.x, a.y, b.z),
                c(b.x, a.y, b.z),
                c(b.x, b.y, b.z),
                c(a.x, b.y, b.z),
            ],
            material,
        ),
    ]
}
