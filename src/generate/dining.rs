//! A cluttered interior whose geometry is hard for density estimation: a dining room with
//! a table set for six, six slatted chairs, a shelf unit of books and boxes, and four bare
//! point lights under the ceiling.
//!
//! The room is 8 m × 3 m × 6 m (x, y, z; metres, Y up), its corner at the origin and the
//! floor at y = 0, so its diagonal is 10.4 m while its clutter is millimetres to
//! centimetres: a disc sized for the room is larger than most objects on the table. The
//! table (2 m × 1.2 m, top at 0.76 m) stands in the middle; at each of its six places are
//! a plate, a bowl standing 1 mm above the plate, a glass and three pieces of cutlery, and
//! the middle holds a kettle, two cups and two tall boxes 1.5 cm apart. Six chairs with
//! 2.5 cm square legs and three slats in their backs stand around it, half under the top.
//! A shelf unit of five boards stands flush against the back wall (z = 0) with books and
//! storage boxes on four of them, 1 to 3 cm apart. The lights hang 0.5 m under the
//! ceiling, off the table to the sides, so almost every surface sees one directly (an
//! independent path-traced reference then converges in CPU-minutes) while the narrow gaps
//! between the books and between the two tall boxes see none: [`SHELF_POCKET`] and
//! [`TABLE_POCKET`] are lit only by light that found its way in after a bounce.
//!
//! What makes it hard: surfaces of opposite orientation millimetres apart (a glass's outer
//! and inner walls 2.5 mm apart, a plate's top and underside, cutlery 3 mm thick lying on
//! the table, a bowl's sheet 1 mm over a plate), where a disc on one must not count the
//! photons landing on the other; curved surfaces (lathes of 32 segments a few centimetres
//! across) that leave a disc's tangent plane within its radius; gaps of 1 to 3 cm whose
//! walls face each other, where a disc spans from one wall to the next; thin legs and
//! slats whose faces are narrower than a disc; and dark pockets beside brightly lit
//! surfaces, where photons that leak over an edge are the whole estimate.
//!
//! Walls, floor and ceiling are single-sided and look into the room, cut into quads that
//! meet in shared corner vertices; everything solid is closed and looks out: boxes, and
//! lathes of closed profiles — a glass is one closed surface (outer wall, rim, inner wall,
//! the top of its base), its cavity open at the top and its walls solid. The bowls are
//! single open sheets and double-sided.
//! Handles and spouts are left out: a spout meeting a curved body would be an
//! interpenetration, which leaves surfaces inside solids that no light reaches.
//!
//! It builds a [`GltfDocument`] and touches nothing else: not the scene model, not Embree,
//! so the room is read back through the same loader as any file. There is no randomness:
//! every run writes the same file.

use super::room::{
    box_mesh, empty_mesh, material, point_light, push_face, push_polygon, room_shell, Block,
};
use crate::output::gltf_writer::{CameraData, GltfDocument, MaterialData, MeshData};
use crate::scene::Projection;
use glam::Vec3;
use std::f32::consts::PI;

/// Inner size of the room; its corner is at the origin.
pub const ROOM_SIZE: Vec3 = Vec3::new(8.0, 3.0, 6.0);
/// Quads per axis of the room's surfaces (0.5 m each): every face that spans an axis cuts
/// it the same way, so walls, floor and ceiling meet in shared vertices without a crack.
const ROOM_CELLS: [u32; 3] = [16, 6, 12];

/// The table's top board; legs run from the floor to its underside.
pub const TABLE_TOP: Block = Block::new([3.0, 0.72, 2.4], [5.0, 0.76, 3.6]);
const TABLE_LEG_SIDE: f32 = 0.06;
const TABLE_LEG_INSET: f32 = 0.06;

/// Where the plates stand and which way their diner faces: two along each long side,
/// one at each end.
const PLACES: [(Vec3, Vec3); 6] = [
    (Vec3::new(3.5, 0.76, 2.6), Vec3::Z),
    (Vec3::new(4.5, 0.76, 2.6), Vec3::Z),
    (Vec3::new(3.5, 0.76, 3.4), Vec3::NEG_Z),
    (Vec3::new(4.5, 0.76, 3.4), Vec3::NEG_Z),
    (Vec3::new(3.2, 0.76, 3.0), Vec3::X),
    (Vec3::new(4.8, 0.76, 3.0), Vec3::NEG_X),
];
/// A glass's centre from its plate's, along the diner's right and forward.
const GLASS_OFFSET: (f32, f32) = (0.15, 0.17);
/// Cutlery as (name, lateral range, forward range, thickness) from the plate's centre,
/// lateral positive to the diner's right.
const CUTLERY: [(&str, [f32; 2], [f32; 2], f32); 3] = [
    ("knife", [0.155, 0.175], [-0.105, 0.105], 0.003),
    ("spoon", [0.185, 0.203], [-0.09, 0.09], 0.0025),
    ("fork", [-0.18, -0.155], [-0.095, 0.095], 0.003),
];
/// How far a bowl's bottom floats over its plate's well: a single sheet resting on a face
/// would coincide with it.
pub const BOWL_LIFT: f32 = 0.001;

/// Segments around every lathe: 11° each, so a glass of 3.5 cm radius bends 1.4 mm away
/// from its tangent plane within 1 cm.
pub const LATHE_SEGMENTS: u32 = 32;
/// Profiles as (radius, height) from the base, counter-clockwise around the solid in the
/// (r, y) half-plane: out along the bottom, up the outside, back in over the top. Each
/// starts and ends on the axis, so the surface is closed.
const PLATE_PROFILE: [(f32, f32); 10] = [
    (0.0, 0.0),
    (0.08, 0.0),
    (0.105, 0.006),
    (0.12, 0.011),
    (0.13, 0.016),
    (0.13, 0.02),
    (0.12, 0.0155),
    (0.105, 0.0105),
    (0.09, 0.006),
    (0.0, 0.006),
];
/// A tumbler: outer wall, a 2.5 mm rim, inner wall 2.5 mm inside the outer, an 8 mm base.
const GLASS_PROFILE: [(f32, f32); 9] = [
    (0.0, 0.0),
    (0.028, 0.0),
    (0.031, 0.003),
    (0.033, 0.03),
    (0.0355, 0.12),
    (0.033, 0.12),
    (0.0305, 0.03),
    (0.0285, 0.008),
    (0.0, 0.008),
];
/// A cup with 4 mm walls.
const CUP_PROFILE: [(f32, f32); 10] = [
    (0.0, 0.0),
    (0.028, 0.0),
    (0.034, 0.004),
    (0.039, 0.02),
    (0.042, 0.05),
    (0.043, 0.085),
    (0.039, 0.085),
    (0.038, 0.05),
    (0.035, 0.022),
    (0.0, 0.01),
];
/// A kettle's body, lid and knob.
const KETTLE_PROFILE: [(f32, f32); 17] = [
    (0.0, 0.0),
    (0.07, 0.0),
    (0.085, 0.008),
    (0.094, 0.03),
    (0.097, 0.06),
    (0.095, 0.095),
    (0.087, 0.125),
    (0.072, 0.15),
    (0.058, 0.163),
    (0.05, 0.166),
    (0.05, 0.17),
    (0.038, 0.176),
    (0.014, 0.181),
    (0.012, 0.183),
    (0.014, 0.198),
    (0.008, 0.204),
    (0.0, 0.205),
];
/// A bowl as one open sheet, from the middle of its flat bottom out to its rim; its front
/// looks out of the bowl.
const BOWL_PROFILE: [(f32, f32); 7] = [
    (0.0, 0.0),
    (0.025, 0.0),
    (0.042, 0.006),
    (0.055, 0.015),
    (0.065, 0.027),
    (0.072, 0.04),
    (0.075, 0.052),
];
const KETTLE_BASE: Vec3 = Vec3::new(4.15, 0.76, 3.0);
const CUP_BASES: [Vec3; 2] = [Vec3::new(4.38, 0.76, 2.9), Vec3::new(4.38, 0.76, 3.1)];
/// Two tall boxes in the middle of the table, 1.5 cm apart along x.
pub const CEREAL_BOX: Block = Block::new([3.72, 0.76, 2.9], [3.79, 1.04, 3.1]);
pub const TEA_TIN: Block = Block::new([3.805, 0.76, 2.94], [3.905, 0.96, 3.06]);
/// On the table in the gap between the cereal box and the tea tin, halfway along the
/// tin: every way out runs 6 cm along a slit 1.5 cm wide or 20 cm up it, and no light
/// stands in that slit's plane.
pub const TABLE_POCKET: Vec3 = Vec3::new(
    0.5 * (CEREAL_BOX.max.x + TEA_TIN.min.x),
    TABLE_TOP.max.y,
    0.5 * (TEA_TIN.min.z + TEA_TIN.max.z),
);
/// On the table near its long edge between two places, clear of everything: every light
/// shines on it.
pub const TABLE_OPEN: Vec3 = Vec3::new(4.0, TABLE_TOP.max.y, 2.5);

/// A chair's seat (square), its legs and back posts (square), its back's top rail and
/// slats; heights from the floor.
const SEAT_SIDE: f32 = 0.44;
const SEAT_HEIGHT: [f32; 2] = [0.42, 0.46];
const CHAIR_LEG_SIDE: f32 = 0.025;
const CHAIR_BACK_TOP: f32 = 0.95;
const BACK_RAIL_DEPTH: f32 = 0.07;
const SLATS: u32 = 3;
const SLAT_WIDTH: f32 = 0.04;
const SLAT_THICKNESS: f32 = 0.012;
/// How far a chair's seat reaches under the table top.
const SEAT_UNDER_TABLE: f32 = 0.12;

/// The shelf unit: two side panels and five boards between them, flush with the back wall.
const SHELF_PANELS: [Block; 2] = [
    Block::new([0.4, 0.0, 0.0], [0.42, 2.0, 0.32]),
    Block::new([2.38, 0.0, 0.0], [2.4, 2.0, 0.32]),
];
pub const SHELF_BOARDS: [Block; 5] = [
    Block::new([0.42, 0.0, 0.0], [2.38, 0.08, 0.32]),
    Block::new([0.42, 0.5, 0.0], [2.38, 0.52, 0.32]),
    Block::new([0.42, 1.0, 0.0], [2.38, 1.02, 0.32]),
    Block::new([0.42, 1.5, 0.0], [2.38, 1.52, 0.32]),
    Block::new([0.42, 1.98, 0.0], [2.38, 2.0, 0.32]),
];
/// Room left free at each end of a row of books, and behind it against the wall.
const ROW_MARGIN: f32 = 0.02;

/// A book or storage box standing on a board, and the gap to the next one.
#[derive(Debug, Clone, Copy)]
struct ShelfItem {
    width: f32,
    height: f32,
    depth: f32,
    gap: f32,
}

const fn shelved(width: f32, height: f32, depth: f32, gap: f32) -> ShelfItem {
    ShelfItem {
        width,
        height,
        depth,
        gap,
    }
}

/// What stands on the boards, left to right, over and over; each board's row starts at
/// its own place in the list so that no two rows look alike. Items wider than 10 cm are
/// storage boxes.
const SHELF_ITEMS: [ShelfItem; 14] = [
    shelved(0.03, 0.24, 0.17, 0.01),
    shelved(0.045, 0.26, 0.19, 0.02),
    shelved(0.025, 0.22, 0.16, 0.015),
    shelved(0.035, 0.28, 0.21, 0.01),
    shelved(0.04, 0.27, 0.22, 0.01),
    shelved(0.02, 0.21, 0.15, 0.03),
    shelved(0.26, 0.18, 0.26, 0.025),
    shelved(0.05, 0.3, 0.23, 0.02),
    shelved(0.03, 0.25, 0.18, 0.01),
    shelved(0.035, 0.23, 0.17, 0.015),
    shelved(0.028, 0.26, 0.2, 0.025),
    shelved(0.045, 0.29, 0.22, 0.01),
    shelved(0.032, 0.24, 0.19, 0.02),
    shelved(0.22, 0.24, 0.27, 0.03),
];
/// Where in `SHELF_ITEMS` the rows on boards 0–3 start.
const ROW_STARTS: [usize; 4] = [5, 9, 0, 2];

/// The `k`th item on `board`'s row.
const fn shelf_item(board: usize, k: usize) -> ShelfItem {
    SHELF_ITEMS[(ROW_STARTS[board] + k) % SHELF_ITEMS.len()]
}

/// Left side (x) of the `k`th item on `board`'s row. The layout and [`SHELF_POCKET`] both
/// come from here, so the pocket lies in a gap bit for bit.
const fn item_left(board: usize, k: usize) -> f32 {
    let mut x = SHELF_BOARDS[board].min.x + ROW_MARGIN;
    let mut i = 0;
    while i < k {
        let item = shelf_item(board, i);
        x += item.width + item.gap;
        i += 1;
    }
    x
}

const POCKET_BOARD: usize = 2;
const POCKET_ITEM: usize = 3;
/// On the middle board, in the 1 cm gap between its row's fourth and fifth books (28 and
/// 27 cm tall, 21 and 22 cm deep), 6 cm from the wall: 17 cm behind the nearer front.
pub const SHELF_POCKET: Vec3 = {
    let book = shelf_item(POCKET_BOARD, POCKET_ITEM);
    Vec3::new(
        item_left(POCKET_BOARD, POCKET_ITEM) + book.width + 0.5 * book.gap,
        SHELF_BOARDS[POCKET_BOARD].max.y,
        0.06,
    )
};

/// The point lights, 0.5 m under the ceiling at the corners of a 4 m × 3 m rectangle
/// around the table: off the table to the sides, and out of the planes of the gaps
/// around both pockets.
pub const LIGHTS: [Vec3; 4] = [
    Vec3::new(2.0, 2.5, 1.5),
    Vec3::new(6.0, 2.5, 1.5),
    Vec3::new(2.0, 2.5, 4.5),
    Vec3::new(6.0, 2.5, 4.5),
];
/// Point intensity of each light (W/sr).
pub const LIGHT_INTENSITY: f32 = 20.0;

/// The block spanning `lateral`, `height` and `ahead` in the frame at `origin` whose
/// forward axis is `forward` (±X or ±Z) and whose lateral axis is `forward` × Y (a
/// person's right when facing `forward`).
fn oriented_block(
    origin: Vec3,
    forward: Vec3,
    lateral: [f32; 2],
    height: [f32; 2],
    ahead: [f32; 2],
) -> Block {
    let right = forward.cross(Vec3::Y);
    let corner = |k: usize| origin + lateral[k] * right + height[k] * Vec3::Y + ahead[k] * forward;
    let (a, b) = (corner(0), corner(1));
    Block {
        min: a.min(b),
        max: a.max(b),
    }
}

/// Adds the surface swept by `profile` ((radius, height) from `base`) turned about the
/// vertical through `base`. Each band looks to the right of the profile's direction of
/// travel, out of the solid for a counter-clockwise profile; a point on the axis closes
/// its band into a fan.
fn push_lathe(mesh: &mut MeshData, base: Vec3, profile: &[(f32, f32)]) {
    // Angles by index modulo the segment count, so the seam closes bit for bit.
    let point = |(r, y): (f32, f32), k: u32| {
        if r == 0.0 {
            return base + Vec3::new(0.0, y, 0.0);
        }
        let phi = 2.0 * PI * (k % LATHE_SEGMENTS) as f32 / LATHE_SEGMENTS as f32;
        base + Vec3::new(r * phi.cos(), y, r * phi.sin())
    };
    for band in profile.windows(2) {
        let (from, to) = (band[0], band[1]);
        let (dr, dy) = (to.0 - from.0, to.1 - from.1);
        for k in 0..LATHE_SEGMENTS {
            let phi = 2.0 * PI * (k as f32 + 0.5) / LATHE_SEGMENTS as f32;
            let front = dy * Vec3::new(phi.cos(), 0.0, phi.sin()) - dr * Vec3::Y;
            let mut corners = vec![point(from, k)];
            if from.0 != 0.0 {
                corners.push(point(from, k + 1));
            }
            corners.push(point(to, k + 1));
            if to.0 != 0.0 {
                corners.push(point(to, k));
            }
            push_polygon(mesh, &corners, front);
        }
    }
}

fn lathe_mesh(name: &str, base: Vec3, profile: &[(f32, f32)], material: usize) -> MeshData {
    let mut mesh = empty_mesh(name, material);
    push_lathe(&mut mesh, base, profile);
    mesh
}

/// One closed mesh of all the boxes in `blocks`.
fn boxes_mesh(name: &str, blocks: &[Block], material: usize) -> MeshData {
    let mut mesh = empty_mesh(name, material);
    for block in blocks {
        for axis in 0..3 {
            for max in [false, true] {
                push_face(&mut mesh, block, axis, max, [1, 1], true);
            }
        }
    }
    mesh
}

/// A chair whose seat's middle is over `centre` (on the floor), facing `forward`: seat,
/// four legs, two back posts, the back's top rail and its slats.
fn chair_blocks(centre: Vec3, forward: Vec3) -> Vec<Block> {
    let half = 0.5 * SEAT_SIDE;
    let inner = half - CHAIR_LEG_SIDE;
    let at = |lateral, height, ahead| oriented_block(centre, forward, lateral, height, ahead);
    let mut blocks = vec![at([-half, half], SEAT_HEIGHT, [-half, half])];
    for lateral in [[-half, -inner], [inner, half]] {
        for ahead in [[-half, -inner], [inner, half]] {
            blocks.push(at(lateral, [0.0, SEAT_HEIGHT[0]], ahead));
        }
        blocks.push(at(
            lateral,
            [SEAT_HEIGHT[1], CHAIR_BACK_TOP],
            [-half, -inner],
        ));
    }
    let rail_bottom = CHAIR_BACK_TOP - BACK_RAIL_DEPTH;
    blocks.push(at(
        [-inner, inner],
        [rail_bottom, CHAIR_BACK_TOP],
        [-half, -inner],
    ));
    // Slats evenly spaced between the posts, centred in the posts' depth.
    let spacing = (2.0 * inner - SLATS as f32 * SLAT_WIDTH) / (SLATS + 1) as f32;
    let mid = -half + 0.5 * CHAIR_LEG_SIDE;
    let t = 0.5 * SLAT_THICKNESS;
    for s in 0..SLATS {
        let left = -inner + spacing + s as f32 * (SLAT_WIDTH + spacing);
        blocks.push(at(
            [left, left + SLAT_WIDTH],
            [SEAT_HEIGHT[1], rail_bottom],
            [mid - t, mid + t],
        ));
    }
    blocks
}

/// Chair seats' centres (on the floor) and the way each faces: towards the table, the
/// front of the seat under its top.
fn chairs() -> [(Vec3, Vec3); 6] {
    let out = 0.5 * SEAT_SIDE - SEAT_UNDER_TABLE;
    let (t, mid_z) = (&TABLE_TOP, TABLE_TOP.centre().z);
    [
        (Vec3::new(3.5, 0.0, t.min.z - out), Vec3::Z),
        (Vec3::new(4.5, 0.0, t.min.z - out), Vec3::Z),
        (Vec3::new(3.5, 0.0, t.max.z + out), Vec3::NEG_Z),
        (Vec3::new(4.5, 0.0, t.max.z + out), Vec3::NEG_Z),
        (Vec3::new(t.min.x - out, 0.0, mid_z), Vec3::X),
        (Vec3::new(t.max.x + out, 0.0, mid_z), Vec3::NEG_X),
    ]
}

/// The rows of books and boxes on boards 0–3, each item with its place in `SHELF_ITEMS`.
fn shelf_rows() -> Vec<(Block, usize)> {
    let mut items = Vec::new();
    for board in 0..ROW_STARTS.len() {
        let end = SHELF_BOARDS[board].max.x - ROW_MARGIN;
        let floor = SHELF_BOARDS[board].max.y;
        for k in 0.. {
            let (left, item) = (item_left(board, k), shelf_item(board, k));
            if left + item.width > end {
                break;
            }
            let back = SHELF_BOARDS[board].min.z + ROW_MARGIN;
            items.push((
                Block::new(
                    [left, floor, back],
                    [left + item.width, floor + item.height, back + item.depth],
                ),
                (ROW_STARTS[board] + k) % SHELF_ITEMS.len(),
            ));
        }
    }
    items
}

fn double_sided(mut m: MaterialData) -> MaterialData {
    m.double_sided = true;
    m
}

/// The dining room as a glTF document.
pub fn dining_scene() -> GltfDocument {
    const WALL: usize = 0;
    const ACCENT_WALL: usize = 1;
    const FLOOR: usize = 2;
    const CEILING: usize = 3;
    const TABLE: usize = 4;
    const CHAIR: usize = 5;
    const SHELF: usize = 6;
    const STORAGE_BOX: usize = 7;
    const PLATE: usize = 8;
    const BOWL: usize = 9;
    const GLASS: usize = 10;
    const CUTLERY_STEEL: usize = 11;
    const CUP: usize = 12;
    const KETTLE: usize = 13;
    const CEREAL: usize = 14;
    const TIN: usize = 15;
    const FIRST_BOOK: usize = 16;
    let materials = vec![
        material("wall", [0.72, 0.70, 0.65]),
        material("wall (green)", [0.45, 0.55, 0.48]),
        material("floor (wood)", [0.42, 0.30, 0.20]),
        material("ceiling", [0.78, 0.78, 0.76]),
        material("table", [0.45, 0.28, 0.16]),
        material("chair", [0.50, 0.36, 0.22]),
        material("shelf", [0.55, 0.40, 0.26]),
        material("storage box", [0.35, 0.33, 0.30]),
        material("plate", [0.78, 0.77, 0.74]),
        // A single sheet, seen and lit from inside and out.
        double_sided(material("bowl", [0.70, 0.45, 0.30])),
        material("glass", [0.60, 0.65, 0.65]),
        material("cutlery", [0.55, 0.55, 0.56]),
        material("cup", [0.25, 0.35, 0.60]),
        material("kettle", [0.65, 0.15, 0.12]),
        material("cereal box", [0.75, 0.60, 0.20]),
        material("tea tin", [0.20, 0.35, 0.30]),
        material("book (red)", [0.62, 0.18, 0.15]),
        material("book (blue)", [0.18, 0.28, 0.55]),
        material("book (green)", [0.22, 0.42, 0.28]),
        material("book (ochre)", [0.70, 0.55, 0.22]),
        material("book (cream)", [0.75, 0.72, 0.62]),
    ];
    let book_colours = materials.len() - FIRST_BOOK;

    let mut meshes = room_shell(
        ROOM_SIZE,
        ROOM_CELLS,
        [FLOOR, CEILING, WALL, ACCENT_WALL, WALL, WALL],
    );

    meshes.push(box_mesh("table top", &TABLE_TOP, TABLE));
    let (inset, side) = (TABLE_LEG_INSET, TABLE_LEG_SIDE);
    let legs: Vec<Block> = [
        (TABLE_TOP.min.x + inset, TABLE_TOP.min.z + inset),
        (TABLE_TOP.max.x - inset - side, TABLE_TOP.min.z + inset),
        (TABLE_TOP.min.x + inset, TABLE_TOP.max.z - inset - side),
        (
            TABLE_TOP.max.x - inset - side,
            TABLE_TOP.max.z - inset - side,
        ),
    ]
    .into_iter()
    .map(|(x, z)| Block {
        min: Vec3::new(x, 0.0, z),
        max: Vec3::new(x + side, TABLE_TOP.min.y, z + side),
    })
    .collect();
    meshes.push(boxes_mesh("table legs", &legs, TABLE));

    for (k, (plate, forward)) in PLACES.iter().enumerate() {
        let n = k + 1;
        meshes.push(lathe_mesh(
            &format!("plate {n}"),
            *plate,
            &PLATE_PROFILE,
            PLATE,
        ));
        let well = PLATE_PROFILE[PLATE_PROFILE.len() - 1].1;
        let bowl = *plate + Vec3::new(0.0, well + BOWL_LIFT, 0.0);
        meshes.push(lathe_mesh(&format!("bowl {n}"), bowl, &BOWL_PROFILE, BOWL));
        let right = forward.cross(Vec3::Y);
        let glass = *plate + GLASS_OFFSET.0 * right + GLASS_OFFSET.1 * *forward;
        meshes.push(lathe_mesh(
            &format!("glass {n}"),
            glass,
            &GLASS_PROFILE,
            GLASS,
        ));
        for (name, lateral, ahead, thickness) in CUTLERY {
            let block = oriented_block(*plate, *forward, lateral, [0.0, thickness], ahead);
            meshes.push(box_mesh(&format!("{name} {n}"), &block, CUTLERY_STEEL));
        }
    }
    meshes.push(lathe_mesh("kettle", KETTLE_BASE, &KETTLE_PROFILE, KETTLE));
    for (k, base) in CUP_BASES.iter().enumerate() {
        meshes.push(lathe_mesh(
            &format!("cup {}", k + 1),
            *base,
            &CUP_PROFILE,
            CUP,
        ));
    }
    meshes.push(box_mesh("cereal box", &CEREAL_BOX, CEREAL));
    meshes.push(box_mesh("tea tin", &TEA_TIN, TIN));

    for (k, (centre, forward)) in chairs().iter().enumerate() {
        meshes.push(boxes_mesh(
            &format!("chair {}", k + 1),
            &chair_blocks(*centre, *forward),
            CHAIR,
        ));
    }

    let mut unit = SHELF_PANELS.to_vec();
    unit.extend_from_slice(&SHELF_BOARDS);
    meshes.push(boxes_mesh("shelf unit", &unit, SHELF));
    for (k, (block, item)) in shelf_rows().iter().enumerate() {
        let (name, material) = if block.size().x > 0.1 {
            ("storage box", STORAGE_BOX)
        } else {
            ("book", FIRST_BOOK + item % book_colours)
        };
        meshes.push(box_mesh(&format!("{name} {}", k + 1), block, material));
    }

    let warm = Vec3::new(1.0, 0.92, 0.8);
    let lights = LIGHTS
        .iter()
        .enumerate()
        .map(|(k, &p)| point_light(&format!("light {}", k + 1), p, warm, LIGHT_INTENSITY))
        .collect();

    // From the front right corner, down onto the table.
    let eye = Vec3::new(6.6, 1.7, 5.4);
    let target = Vec3::new(4.0, 0.8, 3.0);
    GltfDocument {
        meshes,
        materials,
        lights,
        cameras: vec![CameraData {
            name: "dining view".into(),
            position: eye,
            forward: (target - eye).normalize(),
            up: Vec3::Y,
            projection: Projection::Perspective {
                yfov: 50f32.to_radians(),
                aspect: Some(1.5),
            },
        }],
        source_note: "detp scene dining".into(),
        ..GltfDocument::default()
    }
}

#[cfg(test)]
mod tests {
    use super::super::mesh_checks::{assert_closed_room_looking_in, open_edges, signed_volume};
    use super::*;

    #[test]
    fn the_room_is_a_closed_surface_looking_in() {
        assert_closed_room_looking_in(&dining_scene(), ROOM_SIZE);
    }

    #[test]
    fn objects_are_closed_and_look_out_except_the_open_bowls() {
        let doc = dining_scene();
        let mut bowls = 0;
        for mesh in &doc.meshes[6..] {
            let open = open_edges(&[mesh]);
            if mesh.name.starts_with("bowl") {
                bowls += 1;
                // Only the rim is open.
                assert_eq!(open.len(), LATHE_SEGMENTS as usize, "{}", mesh.name);
                let rim = mesh.positions.iter().map(|p| p.y).fold(f32::MIN, f32::max);
                assert!(open.iter().all(|(a, b)| a.y == rim && b.y == rim));
                continue;
            }
            assert!(open.is_empty(), "{} is not closed", mesh.name);
            assert!(signed_volume(mesh) > 0.0, "{} looks in", mesh.name);
        }
        assert_eq!(bowls, PLACES.len());
        let double: Vec<&str> = doc
            .materials
            .iter()
            .filter(|m| m.double_sided)
            .map(|m| m.name.as_str())
            .collect();
        assert_eq!(double, ["bowl"]);
    }

    /// A glass's walls: the volume between them is that of the two frusta and the base,
    /// so outer and inner surfaces are where the profile says.
    #[test]
    fn a_glass_holds_the_volume_of_its_walls() {
        let doc = dining_scene();
        let glass = doc.meshes.iter().find(|m| m.name == "glass 1").unwrap();
        use std::f64::consts::PI;
        let frustum = |r0: f64, r1: f64, h: f64| PI * h * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0;
        // The lathe's polygon of 32 sides has (32/2π)·sin(2π/32) of the circle's area.
        let n = f64::from(LATHE_SEGMENTS);
        let polygon = n / (2.0 * PI) * (2.0 * PI / n).sin();
        let p = GLASS_PROFILE.map(|(r, y)| (f64::from(r), f64::from(y)));
        let solid: f64 = p[..5]
            .windows(2)
            .map(|w| frustum(w[0].0, w[1].0, w[1].1 - w[0].1))
            .sum();
        let cavity: f64 = p[5..]
            .windows(2)
            .map(|w| frustum(w[0].0, w[1].0, w[0].1 - w[1].1))
            .sum();
        let expected = polygon * (solid - cavity);
        let v = signed_volume(glass);
        assert!((v - expected).abs() < 1e-3 * expected, "{v} vs {expected}");
    }

    #[test]
    fn everything_is_inside_the_room_and_normals_follow_the_winding() {
        let doc = dining_scene();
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
        assert!(
            (10_000..60_000).contains(&triangles),
            "{triangles} triangles"
        );
    }

    #[test]
    fn the_shelf_pocket_lies_in_a_one_centimetre_gap_between_tall_books() {
        let rows = shelf_rows();
        let p = SHELF_POCKET;
        let on_board: Vec<&Block> = rows
            .iter()
            .map(|(b, _)| b)
            .filter(|b| b.min.y == SHELF_BOARDS[POCKET_BOARD].max.y)
            .collect();
        let left = on_board
            .iter()
            .find(|b| b.max.x < p.x && p.x - b.max.x < 0.01)
            .unwrap();
        let right = on_board
            .iter()
            .find(|b| b.min.x > p.x && b.min.x - p.x < 0.01)
            .unwrap();
        assert!((right.min.x - left.max.x - 0.01).abs() < 1e-6);
        for book in [left, right] {
            assert!(book.size().y > 0.25 && book.max.z - p.z > 0.15);
            assert!(book.min.z < p.z);
        }
    }

    #[test]
    fn rows_fit_their_boards_with_gaps_of_one_to_three_centimetres() {
        let rows = shelf_rows();
        assert!(rows.len() > 60, "{} items", rows.len());
        for board in &SHELF_BOARDS[..4] {
            let row: Vec<&Block> = rows
                .iter()
                .map(|(b, _)| b)
                .filter(|b| b.min.y == board.max.y)
                .collect();
            assert!(row.len() > 10);
            for pair in row.windows(2) {
                let gap = pair[1].min.x - pair[0].max.x;
                assert!((0.0099..=0.0301).contains(&gap), "gap {gap}");
            }
            let above = SHELF_BOARDS.iter().find(|b| b.min.y > board.max.y).unwrap();
            for b in &row {
                assert!(b.min.x > board.min.x && b.max.x < board.max.x);
                assert!(b.max.y < above.min.y && b.max.z < board.max.z);
            }
        }
    }
}
