//! An interior whose light is hard for density estimation: a closed room with cabinets,
//! two wall shelves each with a point light 1 cm under its board, a table with a few
//! objects on it, and a ceiling lamp whose point light sits inside a shade open at both ends.
//!
//! The room is 5 m × 2.7 m × 4 m (x, y, z; metres, Y up), its corner at the origin and the
//! floor at y = 0. Walls, floor and ceiling are single-sided and look into the room; every
//! object is a closed box (or prism) looking out, except the shade, which is open above and
//! below and double-sided. Contacts are exact: cabinets and legs stand on the floor plane, boards and
//! one cabinet are flush with a wall, objects lie on the table top. What makes it hard is
//! the light: the shelf lights put a near-singular hot spot on the boards' undersides, the
//! lamp throws light only through its two openings — a pool on the table and floor, a spot
//! on the ceiling — so most of the walls are lit indirectly, its shade's inside holds a hot
//! ring close to the light, and the flush contacts hide surfaces that must get no light.
//! (The shade is open above so that the independent path-traced reference converges here
//! at all: with the ceiling lit only after two bounces it needed ~50 CPU-minutes for 0.5 %.)
//!
//! It builds a [`GltfDocument`] and touches nothing else: not the scene model, not Embree,
//! so the room is read back through the same loader as any file. There is no randomness:
//! every run writes the same file.

use crate::output::gltf_writer::{
    CameraData, GltfDocument, LightData, MaterialData, MeshData, PunctualLight,
};
use crate::scene::Projection;
use glam::Vec3;
use std::f32::consts::PI;

/// Inner size of the room; its corner is at the origin.
pub const ROOM_SIZE: Vec3 = Vec3::new(5.0, 2.7, 4.0);
/// Quads per axis of the room's surfaces: every face of the room that spans an axis cuts
/// it the same way, so walls, floor and ceiling meet in shared corner vertices and the
/// room has no crack a photon could slip through.
const ROOM_CELLS: [u32; 3] = [10, 6, 8];

/// An axis-aligned box in the room's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Block {
    pub min: Vec3,
    pub max: Vec3,
}

impl Block {
    pub(super) const fn new(min: [f32; 3], max: [f32; 3]) -> Block {
        Block {
            min: Vec3::from_array(min),
            max: Vec3::from_array(max),
        }
    }

    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }

    pub fn centre(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }
}

/// Cabinets standing on the floor. The first is flush with the back wall (z = 0), under the
/// first shelf like a kitchen counter; the second leaves a 4 cm gap to the left wall; the
/// third, tall, stands free.
pub const CABINETS: [Block; 3] = [
    Block::new([0.3, 0.0, 0.0], [1.5, 0.9, 0.6]),
    Block::new([0.04, 0.0, 1.6], [0.54, 1.1, 2.6]),
    Block::new([4.1, 0.0, 0.3], [4.7, 2.0, 0.9]),
];
/// Boards 1.2 m × 0.02 m × 0.3 m flush with the back wall.
pub const SHELVES: [Block; 2] = [
    Block::new([0.3, 1.45, 0.0], [1.5, 1.47, 0.3]),
    Block::new([2.2, 1.6, 0.0], [3.4, 1.62, 0.3]),
];
/// How far below its board's underside each shelf light hangs.
pub const SHELF_LIGHT_DROP: f32 = 0.01;
/// Shelf lights sit 10 cm from the wall: off the board's centre, so that the ray straight
/// up from them meets the underside inside a triangle rather than on its diagonal.
const SHELF_LIGHT_DEPTH: f32 = 0.1;
/// Point intensity of each shelf light (W/sr).
pub const SHELF_LIGHT_INTENSITY: f32 = 1.0;
/// The table's top board; legs run from the floor to its underside.
pub const TABLE_TOP: Block = Block::new([1.8, 0.71, 1.6], [3.2, 0.75, 2.4]);
const TABLE_LEG_SIDE: f32 = 0.05;
const TABLE_LEG_INSET: f32 = 0.05;
/// The lamp's point light, inside the shade, above the table a little off its middle: the
/// vertical through it then meets the table top inside a triangle, not on its diagonal.
pub const LAMP_LIGHT: Vec3 = Vec3::new(2.45, 2.08, 1.95);
/// Point intensity of the lamp (W/sr).
pub const LAMP_INTENSITY: f32 = 40.0;
/// The shade: an eight-sided frustum around the lamp's vertical axis, open at both ends.
const SHADE_SIDES: u32 = 8;
const SHADE_BOTTOM: (f32, f32) = (1.95, 0.28);
const SHADE_TOP: (f32, f32) = (2.25, 0.12);
const CORD_SIDE: f32 = 0.012;

/// Where shelf `board`'s light hangs.
pub fn shelf_light(board: &Block) -> Vec3 {
    Vec3::new(
        board.centre().x,
        board.min.y - SHELF_LIGHT_DROP,
        board.min.z + SHELF_LIGHT_DEPTH,
    )
}

/// Adds a flat convex polygon, its front looking along `front` (corners in either order).
pub(super) fn push_polygon(mesh: &mut MeshData, corners: &[Vec3], front: Vec3) {
    let n = (corners[1] - corners[0]).cross(corners[2] - corners[0]);
    let flip = n.dot(front) < 0.0;
    let normal = if flip { -n } else { n }.normalize();
    let base = mesh.positions.len() as u32;
    mesh.positions.extend_from_slice(corners);
    mesh.normals
        .get_or_insert_with(Vec::new)
        .extend(std::iter::repeat_n(normal, corners.len()));
    for k in 1..corners.len() as u32 - 1 {
        if flip {
            mesh.indices.extend([base, base + k + 1, base + k]);
        } else {
            mesh.indices.extend([base, base + k, base + k + 1]);
        }
    }
}

/// Point of `block` with coordinate `t[axis]` ∈ [0, 1] across it along each axis. Ends
/// come out exactly as `min` and `max`, so faces built from the same block share edges
/// bit for bit.
pub(super) fn lerp_in(block: &Block, t: Vec3) -> Vec3 {
    (Vec3::ONE - t) * block.min + t * block.max
}

/// Adds the face of `block` across `axis` on its `max` side (else its `min` side), cut
/// into `cells` quads along the two other axes (taken in cyclic order after `axis`),
/// its front looking along ±`axis` as `outward` says.
pub(super) fn push_face(
    mesh: &mut MeshData,
    block: &Block,
    axis: usize,
    max: bool,
    cells: [u32; 2],
    outward: bool,
) {
    let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
    let mut front = Vec3::ZERO;
    front[axis] = if max == outward { 1.0 } else { -1.0 };
    let corner = |i: u32, j: u32| {
        let mut t = Vec3::ZERO;
        t[axis] = if max { 1.0 } else { 0.0 };
        t[a] = i as f32 / cells[0] as f32;
        t[b] = j as f32 / cells[1] as f32;
        lerp_in(block, t)
    };
    for j in 0..cells[1] {
        for i in 0..cells[0] {
            push_polygon(
                mesh,
                &[
                    corner(i, j),
                    corner(i + 1, j),
                    corner(i + 1, j + 1),
                    corner(i, j + 1),
                ],
                front,
            );
        }
    }
}

/// The six faces of a room of inner size `size` (corner at the origin) looking in: floor,
/// ceiling, left, right, back and front wall, with `materials` in that order. Faces that
/// span an axis cut it into the same `cells`, so they meet in shared corner vertices and
/// the room has no crack a photon could slip through.
pub(super) fn room_shell(size: Vec3, cells: [u32; 3], materials: [usize; 6]) -> Vec<MeshData> {
    let room = Block {
        min: Vec3::ZERO,
        max: size,
    };
    let names = [
        "floor",
        "ceiling",
        "left wall",
        "right wall",
        "back wall",
        "front wall",
    ];
    names
        .iter()
        .zip(materials)
        .enumerate()
        .map(|(k, (name, material))| {
            let (axis, max) = ([1, 1, 0, 0, 2, 2][k], k % 2 == 1);
            let mut mesh = empty_mesh(name, material);
            let face_cells = [cells[(axis + 1) % 3], cells[(axis + 2) % 3]];
            push_face(&mut mesh, &room, axis, max, face_cells, false);
            mesh
        })
        .collect()
}

pub(super) fn empty_mesh(name: &str, material: usize) -> MeshData {
    MeshData {
        name: name.into(),
        normals: Some(Vec::new()),
        material,
        ..MeshData::default()
    }
}

/// A closed box looking out, one quad per face.
pub(super) fn box_mesh(name: &str, block: &Block, material: usize) -> MeshData {
    let mut mesh = empty_mesh(name, material);
    for axis in 0..3 {
        for max in [false, true] {
            push_face(&mut mesh, block, axis, max, [1, 1], true);
        }
    }
    mesh
}

/// A closed triangular prism lying along x on the plane y = `base.min.y`: its ridge runs
/// over the middle of the base's z range at the base's full height.
fn prism_mesh(name: &str, base: &Block, material: usize) -> MeshData {
    let mut mesh = empty_mesh(name, material);
    let ridge_z = base.centre().z;
    let section = |x: f32| {
        [
            Vec3::new(x, base.min.y, base.min.z),
            Vec3::new(x, base.min.y, base.max.z),
            Vec3::new(x, base.max.y, ridge_z),
        ]
    };
    let (left, right) = (section(base.min.x), section(base.max.x));
    push_polygon(&mut mesh, &left, Vec3::NEG_X);
    push_polygon(&mut mesh, &right, Vec3::X);
    let inside = base.centre() - Vec3::new(0.0, 0.25 * base.size().y, 0.0);
    for k in 0..3 {
        let next = (k + 1) % 3;
        let quad = [left[k], left[next], right[next], right[k]];
        let middle = quad.iter().sum::<Vec3>() / 4.0;
        let mut front = middle - inside;
        front.x = 0.0;
        push_polygon(&mut mesh, &quad, front);
    }
    mesh
}

/// The lamp shade: the frustum's sides, open at both ends.
fn shade_mesh(material: usize) -> MeshData {
    let mut mesh = empty_mesh("lamp shade", material);
    let ring = |(y, r): (f32, f32)| -> Vec<Vec3> {
        (0..SHADE_SIDES)
            .map(|k| {
                let phi = 2.0 * PI * k as f32 / SHADE_SIDES as f32;
                Vec3::new(
                    LAMP_LIGHT.x + r * phi.cos(),
                    y,
                    LAMP_LIGHT.z + r * phi.sin(),
                )
            })
            .collect()
    };
    let (bottom, top) = (ring(SHADE_BOTTOM), ring(SHADE_TOP));
    for k in 0..SHADE_SIDES as usize {
        let next = (k + 1) % SHADE_SIDES as usize;
        let quad = [bottom[k], bottom[next], top[next], top[k]];
        let mut out = quad.iter().sum::<Vec3>() / 4.0 - LAMP_LIGHT;
        out.y = 0.0;
        push_polygon(&mut mesh, &quad, out);
    }
    mesh
}

pub(super) fn material(name: &str, rgb: [f32; 3]) -> MaterialData {
    MaterialData {
        name: name.into(),
        base_color: Vec3::from_array(rgb),
        ..MaterialData::default()
    }
}

pub(super) fn point_light(
    name: &str,
    position: Vec3,
    color: Vec3,
    intensity: f32,
) -> PunctualLight {
    PunctualLight {
        name: name.into(),
        kind: LightData::Point,
        color,
        intensity,
        position,
        direction: Vec3::NEG_Y,
    }
}

/// The room as a glTF document.
pub fn room_scene() -> GltfDocument {
    const WALL: usize = 0;
    const BLUE_WALL: usize = 1;
    const FLOOR: usize = 2;
    const CEILING: usize = 3;
    const CABINET_WHITE: usize = 4;
    const CABINET_GREEN: usize = 5;
    const SHELF: usize = 6;
    const TABLE: usize = 7;
    const TABLE_LEGS: usize = 8;
    const RED_BOX: usize = 9;
    const BLUE_CUBE: usize = 10;
    const PRISM: usize = 11;
    const SHADE: usize = 12;
    const CORD: usize = 13;
    let mut materials = vec![
        material("wall", [0.72, 0.70, 0.65]),
        material("wall (blue)", [0.40, 0.50, 0.65]),
        material("floor (wood)", [0.42, 0.30, 0.20]),
        material("ceiling", [0.78, 0.78, 0.76]),
        material("cabinet (white)", [0.65, 0.63, 0.58]),
        material("cabinet (green)", [0.22, 0.40, 0.30]),
        material("shelf", [0.55, 0.40, 0.26]),
        material("table", [0.45, 0.28, 0.16]),
        material("table legs", [0.20, 0.20, 0.20]),
        material("red box", [0.70, 0.20, 0.15]),
        material("blue cube", [0.20, 0.30, 0.65]),
        material("yellow prism", [0.75, 0.62, 0.20]),
        material("lamp shade", [0.70, 0.66, 0.55]),
        material("lamp cord", [0.20, 0.20, 0.20]),
    ];
    // A lamp shade is seen and lit from inside and out.
    materials[SHADE].double_sided = true;

    let mut meshes = room_shell(
        ROOM_SIZE,
        ROOM_CELLS,
        [FLOOR, CEILING, BLUE_WALL, WALL, WALL, WALL],
    );

    let cabinet_materials = [CABINET_WHITE, CABINET_GREEN, CABINET_WHITE];
    for (k, (block, &material)) in CABINETS.iter().zip(&cabinet_materials).enumerate() {
        meshes.push(box_mesh(&format!("cabinet {}", k + 1), block, material));
    }
    for (k, board) in SHELVES.iter().enumerate() {
        meshes.push(box_mesh(&format!("shelf {}", k + 1), board, SHELF));
    }

    meshes.push(box_mesh("table top", &TABLE_TOP, TABLE));
    let inset = TABLE_LEG_INSET;
    let side = TABLE_LEG_SIDE;
    for (k, (x, z)) in [
        (TABLE_TOP.min.x + inset, TABLE_TOP.min.z + inset),
        (TABLE_TOP.max.x - inset - side, TABLE_TOP.min.z + inset),
        (TABLE_TOP.min.x + inset, TABLE_TOP.max.z - inset - side),
        (
            TABLE_TOP.max.x - inset - side,
            TABLE_TOP.max.z - inset - side,
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let leg = Block {
            min: Vec3::new(x, 0.0, z),
            max: Vec3::new(x + side, TABLE_TOP.min.y, z + side),
        };
        meshes.push(box_mesh(&format!("table leg {}", k + 1), &leg, TABLE_LEGS));
    }
    // On the table, clear of its middle so that the lamp shines straight down onto the top.
    let top = TABLE_TOP.max.y;
    meshes.push(box_mesh(
        "red box",
        &Block::new([1.95, top, 1.8], [2.25, top + 0.2, 2.05]),
        RED_BOX,
    ));
    meshes.push(box_mesh(
        "blue cube",
        &Block::new([2.75, top, 2.1], [2.9, top + 0.15, 2.25]),
        BLUE_CUBE,
    ));
    meshes.push(prism_mesh(
        "yellow prism",
        &Block::new([2.3, top, 1.65], [2.7, top + 0.15, 1.83]),
        PRISM,
    ));

    meshes.push(shade_mesh(SHADE));
    let h = 0.5 * CORD_SIDE;
    meshes.push(box_mesh(
        "lamp cord",
        &Block {
            min: Vec3::new(LAMP_LIGHT.x - h, SHADE_TOP.0, LAMP_LIGHT.z - h),
            max: Vec3::new(LAMP_LIGHT.x + h, ROOM_SIZE.y, LAMP_LIGHT.z + h),
        },
        CORD,
    ));

    let warm = Vec3::new(1.0, 0.9, 0.75);
    let mut lights = vec![point_light(
        "ceiling lamp",
        LAMP_LIGHT,
        warm,
        LAMP_INTENSITY,
    )];
    for (k, board) in SHELVES.iter().enumerate() {
        lights.push(point_light(
            &format!("shelf light {}", k + 1),
            shelf_light(board),
            Vec3::new(1.0, 0.95, 0.88),
            SHELF_LIGHT_INTENSITY,
        ));
    }

    // From near the front wall, over the table, towards the back wall's shelves and the
    // counter cabinet under them.
    let eye = Vec3::new(2.9, 1.65, 3.85);
    let target = Vec3::new(2.0, 0.9, 0.6);
    GltfDocument {
        meshes,
        materials,
        lights,
        cameras: vec![CameraData {
            name: "room view".into(),
            position: eye,
            forward: (target - eye).normalize(),
            up: Vec3::Y,
            projection: Projection::Perspective {
                yfov: 60f32.to_radians(),
                aspect: Some(1.5),
            },
        }],
        source_note: "detp scene room".into(),
        ..GltfDocument::default()
    }
}

#[cfg(test)]
mod tests {
    use super::super::mesh_checks::{assert_closed_room_looking_in, open_edges, signed_volume};
    use super::*;

    #[test]
    fn the_room_is_a_closed_surface_looking_in() {
        assert_closed_room_looking_in(&room_scene(), ROOM_SIZE);
    }

    #[test]
    fn objects_are_closed_and_look_out_except_the_open_shade() {
        let doc = room_scene();
        for mesh in &doc.meshes[6..] {
            let open = open_edges(&[mesh]);
            if mesh.name == "lamp shade" {
                assert_eq!(open.len(), 2 * SHADE_SIDES as usize);
                assert!(open
                    .iter()
                    .all(|(a, b)| a.y == b.y && (a.y == SHADE_BOTTOM.0 || a.y == SHADE_TOP.0)));
                continue;
            }
            assert!(open.is_empty(), "{} is not closed", mesh.name);
            assert!(signed_volume(mesh) > 0.0, "{} looks in", mesh.name);
        }
        let by_name = |n: &str| doc.meshes.iter().find(|m| m.name == n).unwrap();
        for (k, block) in CABINETS.iter().enumerate() {
            let v = signed_volume(by_name(&format!("cabinet {}", k + 1)));
            let s = block.size().as_dvec3();
            assert!((v - s.x * s.y * s.z).abs() < 1e-6 * v);
        }
    }

    #[test]
    fn everything_is_inside_the_room_and_normals_follow_the_winding() {
        let doc = room_scene();
        for mesh in &doc.meshes {
            let normals = mesh.normals.as_ref().unwrap();
            assert_eq!(normals.len(), mesh.positions.len());
            for p in &mesh.positions {
                assert!(
                    p.cmpge(Vec3::ZERO).all() && p.cmple(ROOM_SIZE).all(),
                    "{}",
                    mesh.name
                );
            }
            for t in mesh.indices.chunks(3) {
                let [a, b, c] = [0, 1, 2].map(|k| mesh.positions[t[k] as usize]);
                let n = (b - a).cross(c - a).normalize();
                assert!(n.dot(normals[t[0] as usize]) > 0.9999, "{}", mesh.name);
            }
        }
        let triangles: usize = doc.meshes.iter().map(|m| m.indices.len() / 3).sum();
        assert!(triangles < 2000, "{triangles} triangles");
    }
}
