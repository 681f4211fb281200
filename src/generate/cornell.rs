//! The Cornell box, from the Cornell Program of Computer Graphics' published data
//! ("Cornell Box Data", graphics.cornell.edu/online/box/data.html): measured geometry in
//! millimetres (written in metres), reflectance spectra of the white, red and green
//! surfaces and the light's emission spectrum, converted to linear sRGB.
//!
//! Spectral to RGB: CIE 1931 2° colour matching functions in the analytic multi-lobe fit of
//! Wyman, Sloan & Shirley (JCGT 2013), integrated on the data's 4 nm grid over 400–700 nm,
//! XYZ to linear sRGB primaries, then divided per channel by the RGB of the equal-energy
//! spectrum, so a spectrally flat reflectance (or radiance) keeps its value in every
//! channel. The light is lowered 0.5 mm below the ceiling so the two are not coplanar.

use crate::output::gltf_writer::{CameraData, GltfDocument, MaterialData, MeshData};
use crate::scene::Projection;
use glam::{Mat3, Vec3};

/// Reflectance at 400, 404, …, 700 nm (76 samples).
const WHITE: [f32; 76] = [
    0.343, 0.445, 0.551, 0.624, 0.665, 0.687, 0.708, 0.723, 0.715, 0.710, 0.745, 0.758, 0.739,
    0.767, 0.777, 0.765, 0.751, 0.745, 0.748, 0.729, 0.745, 0.757, 0.753, 0.750, 0.746, 0.747,
    0.735, 0.732, 0.739, 0.734, 0.725, 0.721, 0.733, 0.725, 0.732, 0.743, 0.744, 0.748, 0.728,
    0.716, 0.733, 0.726, 0.713, 0.740, 0.754, 0.764, 0.752, 0.736, 0.734, 0.741, 0.740, 0.732,
    0.745, 0.755, 0.751, 0.744, 0.731, 0.733, 0.744, 0.731, 0.712, 0.708, 0.729, 0.730, 0.727,
    0.707, 0.703, 0.729, 0.750, 0.760, 0.751, 0.739, 0.724, 0.730, 0.740, 0.737,
];
const GREEN: [f32; 76] = [
    0.092, 0.096, 0.098, 0.097, 0.098, 0.095, 0.095, 0.097, 0.095, 0.094, 0.097, 0.098, 0.096,
    0.101, 0.103, 0.104, 0.107, 0.109, 0.112, 0.115, 0.125, 0.140, 0.160, 0.187, 0.229, 0.285,
    0.343, 0.390, 0.435, 0.464, 0.472, 0.476, 0.481, 0.462, 0.447, 0.441, 0.426, 0.406, 0.373,
    0.347, 0.337, 0.314, 0.285, 0.277, 0.266, 0.250, 0.230, 0.207, 0.186, 0.171, 0.160, 0.148,
    0.141, 0.136, 0.130, 0.126, 0.123, 0.121, 0.122, 0.119, 0.114, 0.115, 0.117, 0.117, 0.118,
    0.120, 0.122, 0.128, 0.132, 0.139, 0.144, 0.146, 0.150, 0.152, 0.157, 0.159,
];
const RED: [f32; 76] = [
    0.040, 0.046, 0.048, 0.053, 0.049, 0.050, 0.053, 0.055, 0.057, 0.056, 0.059, 0.057, 0.061,
    0.061, 0.060, 0.062, 0.062, 0.062, 0.061, 0.062, 0.060, 0.059, 0.057, 0.058, 0.058, 0.058,
    0.056, 0.055, 0.056, 0.059, 0.057, 0.055, 0.059, 0.059, 0.058, 0.059, 0.061, 0.061, 0.063,
    0.063, 0.067, 0.068, 0.072, 0.080, 0.090, 0.099, 0.124, 0.154, 0.192, 0.255, 0.287, 0.349,
    0.402, 0.443, 0.487, 0.513, 0.558, 0.584, 0.620, 0.606, 0.609, 0.651, 0.612, 0.610, 0.650,
    0.638, 0.627, 0.620, 0.630, 0.628, 0.642, 0.639, 0.657, 0.639, 0.635, 0.642,
];
/// The light's emission at 400, 500, 600, 700 nm (linear between), and its reflectance.
const LIGHT_EMISSION: [f32; 4] = [0.0, 8.0, 15.6, 18.4];
const LIGHT_REFLECTANCE: f32 = 0.78;

/// Piecewise Gaussian with different widths left and right of the mean.
fn lobe(lambda: f32, mean: f32, left: f32, right: f32) -> f32 {
    let s = if lambda < mean { left } else { right };
    (-0.5 * ((lambda - mean) / s).powi(2)).exp()
}

fn cie_xyz(lambda: f32) -> Vec3 {
    Vec3::new(
        1.056 * lobe(lambda, 599.8, 37.9, 31.0) + 0.362 * lobe(lambda, 442.0, 16.0, 26.7)
            - 0.065 * lobe(lambda, 501.1, 20.4, 26.2),
        0.821 * lobe(lambda, 568.8, 46.9, 40.5) + 0.286 * lobe(lambda, 530.9, 16.3, 31.1),
        1.217 * lobe(lambda, 437.0, 11.8, 36.0) + 0.681 * lobe(lambda, 459.0, 26.0, 13.8),
    )
}

fn xyz_to_linear_srgb() -> Mat3 {
    Mat3::from_cols(
        Vec3::new(3.240_454, -0.969_266, 0.055_643),
        Vec3::new(-1.537_139, 1.876_011, -0.204_026),
        Vec3::new(-0.498_531, 0.041_556, 1.057_225),
    )
}

/// Linear sRGB of a spectrum sampled at 400 + 4k nm, white-balanced to equal energy.
pub fn spectrum_to_rgb(samples: &[f32; 76]) -> Vec3 {
    let integrate = |f: &dyn Fn(usize) -> f32| -> Vec3 {
        (0..76)
            .map(|k| f(k) * cie_xyz(400.0 + 4.0 * k as f32))
            .sum()
    };
    let m = xyz_to_linear_srgb();
    let rgb = m * integrate(&|k| samples[k]);
    let white = m * integrate(&|_| 1.0);
    rgb / white
}

fn light_emission_samples() -> [f32; 76] {
    std::array::from_fn(|k| {
        let x = (4.0 * k as f32) / 100.0;
        let i = (x.floor() as usize).min(2);
        let f = x - i as f32;
        LIGHT_EMISSION[i] * (1.0 - f) + LIGHT_EMISSION[i + 1] * f
    })
}

/// Quads (corner order as published, in mm) of each surface group.
const FLOOR: [[f32; 3]; 4] = [
    [552.8, 0.0, 0.0],
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 559.2],
    [549.6, 0.0, 559.2],
];
const CEILING: [[f32; 3]; 4] = [
    [556.0, 548.8, 0.0],
    [556.0, 548.8, 559.2],
    [0.0, 548.8, 559.2],
    [0.0, 548.8, 0.0],
];
const BACK: [[f32; 3]; 4] = [
    [549.6, 0.0, 559.2],
    [0.0, 0.0, 559.2],
    [0.0, 548.8, 559.2],
    [556.0, 548.8, 559.2],
];
const RIGHT_WALL: [[f32; 3]; 4] = [
    [0.0, 0.0, 559.2],
    [0.0, 0.0, 0.0],
    [0.0, 548.8, 0.0],
    [0.0, 548.8, 559.2],
];
const LEFT_WALL: [[f32; 3]; 4] = [
    [552.8, 0.0, 0.0],
    [549.6, 0.0, 559.2],
    [556.0, 548.8, 559.2],
    [556.0, 548.8, 0.0],
];
const LIGHT: [[f32; 3]; 4] = [
    [343.0, 548.3, 227.0],
    [343.0, 548.3, 332.0],
    [213.0, 548.3, 332.0],
    [213.0, 548.3, 227.0],
];
const SHORT_BLOCK: [[[f32; 3]; 4]; 5] = [
    [
        [130.0, 165.0, 65.0],
        [82.0, 165.0, 225.0],
        [240.0, 165.0, 272.0],
        [290.0, 165.0, 114.0],
    ],
    [
        [290.0, 0.0, 114.0],
        [290.0, 165.0, 114.0],
        [240.0, 165.0, 272.0],
        [240.0, 0.0, 272.0],
    ],
    [
        [130.0, 0.0, 65.0],
        [130.0, 165.0, 65.0],
        [290.0, 165.0, 114.0],
        [290.0, 0.0, 114.0],
    ],
    [
        [82.0, 0.0, 225.0],
        [82.0, 165.0, 225.0],
        [130.0, 165.0, 65.0],
        [130.0, 0.0, 65.0],
    ],
    [
        [240.0, 0.0, 272.0],
        [240.0, 165.0, 272.0],
        [82.0, 165.0, 225.0],
        [82.0, 0.0, 225.0],
    ],
];
const TALL_BLOCK: [[[f32; 3]; 4]; 5] = [
    [
        [423.0, 330.0, 247.0],
        [265.0, 330.0, 296.0],
        [314.0, 330.0, 456.0],
        [472.0, 330.0, 406.0],
    ],
    [
        [423.0, 0.0, 247.0],
        [423.0, 330.0, 247.0],
        [472.0, 330.0, 406.0],
        [472.0, 0.0, 406.0],
    ],
    [
        [472.0, 0.0, 406.0],
        [472.0, 330.0, 406.0],
        [314.0, 330.0, 456.0],
        [314.0, 0.0, 456.0],
    ],
    [
        [314.0, 0.0, 456.0],
        [314.0, 330.0, 456.0],
        [265.0, 330.0, 296.0],
        [265.0, 0.0, 296.0],
    ],
    [
        [265.0, 0.0, 296.0],
        [265.0, 330.0, 296.0],
        [423.0, 330.0, 247.0],
        [423.0, 0.0, 247.0],
    ],
];

/// Which way a group's faces look: at a point (walls see the room's interior) or away from
/// one (a block's faces look out of the block).
#[derive(Clone, Copy)]
enum Facing {
    Towards(Vec3),
    AwayFrom(Vec3),
}

fn quads_mesh(name: &str, quads: &[[[f32; 3]; 4]], material: usize, facing: Facing) -> MeshData {
    let mut positions = Vec::new();
    let mut indices = Vec::new();
    for quad in quads {
        let base = positions.len() as u32;
        let corners: Vec<Vec3> = quad.iter().map(|c| Vec3::from(*c) * 0.001).collect();
        let normal = (corners[1] - corners[0]).cross(corners[2] - corners[0]);
        positions.extend(&corners);
        // The published winding is not uniform; orient every face explicitly.
        let centre = corners.iter().sum::<Vec3>() / 4.0;
        let wanted = match facing {
            Facing::Towards(p) => p - centre,
            Facing::AwayFrom(p) => centre - p,
        };
        if normal.dot(wanted) >= 0.0 {
            indices.extend([base, base + 1, base + 2, base, base + 2, base + 3]);
        } else {
            indices.extend([base, base + 2, base + 1, base, base + 3, base + 2]);
        }
    }
    MeshData {
        name: name.into(),
        positions,
        normals: None,
        indices,
        material,
        ..MeshData::default()
    }
}

/// The Cornell box as a glTF document.
pub fn cornell_box() -> GltfDocument {
    let white = spectrum_to_rgb(&WHITE);
    let red = spectrum_to_rgb(&RED);
    let green = spectrum_to_rgb(&GREEN);
    let emission = spectrum_to_rgb(&light_emission_samples()).max(Vec3::ZERO);
    let material = |name: &str, base_color: Vec3, emission: Vec3| MaterialData {
        name: name.into(),
        base_color: base_color.clamp(Vec3::ZERO, Vec3::ONE),
        emission,
        double_sided: false,
        ..MaterialData::default()
    };
    let inside = Facing::Towards(Vec3::new(0.278, 0.274, 0.280));
    let mut doc = GltfDocument {
        materials: vec![
            material("white", white, Vec3::ZERO),
            material("red", red, Vec3::ZERO),
            material("green", green, Vec3::ZERO),
            material("light", Vec3::splat(LIGHT_REFLECTANCE), emission),
        ],
        source_note: "Cornell Box Data, Cornell University Program of Computer Graphics; spectra converted to linear sRGB by detp".into(),
        ..GltfDocument::default()
    };
    doc.meshes = vec![
        quads_mesh("floor", &[FLOOR], 0, inside),
        quads_mesh("ceiling", &[CEILING], 0, inside),
        quads_mesh("back wall", &[BACK], 0, inside),
        quads_mesh("right wall (green)", &[RIGHT_WALL], 2, inside),
        quads_mesh("left wall (red)", &[LEFT_WALL], 1, inside),
        quads_mesh(
            "light",
            &[LIGHT],
            3,
            Facing::Towards(Vec3::new(0.278, 0.0, 0.280)),
        ),
        quads_mesh(
            "short block",
            &SHORT_BLOCK,
            0,
            Facing::AwayFrom(Vec3::new(0.186, 0.0825, 0.1685)),
        ),
        quads_mesh(
            "tall block",
            &TALL_BLOCK,
            0,
            Facing::AwayFrom(Vec3::new(0.3685, 0.165, 0.3515)),
        ),
    ];
    // Published camera: at (278, 273, −800) mm looking along +z, 35 mm lens, 25 mm film.
    doc.cameras.push(CameraData {
        name: "Cornell camera".into(),
        position: Vec3::new(0.278, 0.273, -0.800),
        forward: Vec3::Z,
        up: Vec3::Y,
        projection: Projection::Perspective {
            yfov: 2.0 * (12.5f32 / 35.0).atan(),
            aspect: Some(1.0),
        },
    });
    doc
}
