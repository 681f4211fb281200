//! Point sorting along the Z-order (Lebesgue) curve, as paper §4.1: the points' bounding
//! cube is cut into 2⁴⁸ cells, 16 bits per coordinate, and each cell's bits are
//! interleaved x, y, z from the most significant down.

use glam::Vec3;

/// Spreads the 16 low bits of `v` so that bit i lands at bit 3i.
fn spread(v: u64) -> u64 {
    let mut x = v & 0xFFFF;
    x = (x | (x << 32)) & 0x001F_0000_0000_FFFF;
    x = (x | (x << 16)) & 0x001F_0000_FF00_00FF;
    x = (x | (x << 8)) & 0x100F_00F0_0F00_F00F;
    x = (x | (x << 4)) & 0x10C3_0C30_C30C_30C3;
    x = (x | (x << 2)) & 0x1249_2492_4924_9249;
    x
}

/// The 48-bit Morton code of cell (x, y, z): bits … x₁y₁z₁ x₀y₀z₀.
pub fn code(x: u16, y: u16, z: u16) -> u64 {
    (spread(u64::from(x)) << 2) | (spread(u64::from(y)) << 1) | spread(u64::from(z))
}

/// Indices of `points` in Z-order (ties by index, so the order is deterministic).
pub fn order(points: &[Vec3]) -> Vec<u32> {
    sorted(points).into_iter().map(|(_, i)| i).collect()
}

/// `(code, index)` of `points` in Z-order: [`order`] with each point's code.
pub fn sorted(points: &[Vec3]) -> Vec<(u64, u32)> {
    if points.is_empty() {
        return Vec::new();
    }
    let lo = points
        .iter()
        .fold(Vec3::splat(f32::INFINITY), |a, &p| a.min(p));
    let hi = points
        .iter()
        .fold(Vec3::splat(f32::NEG_INFINITY), |a, &p| a.max(p));
    let side = (hi - lo).max_element();
    let scale = if side > 0.0 { 65535.0 / side } else { 0.0 };
    let cell = |c: f32| (c * scale).clamp(0.0, 65535.0) as u16;
    let mut keyed: Vec<(u64, u32)> = points
        .iter()
        .enumerate()
        .map(|(i, &p)| {
            let q = p - lo;
            (code(cell(q.x), cell(q.y), cell(q.z)), i as u32)
        })
        .collect();
    keyed.sort_unstable();
    keyed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interleaves_as_the_paper_describes() {
        // 3 bits per coordinate: x = 0b101, y = 0b011, z = 0b110 → x2y2z2 x1y1z1 x0y0z0
        // = 101 011 110 read column-wise: (1,0,1)(0,1,1)(1,1,0) = 0b101_011_110.
        assert_eq!(code(0b101, 0b011, 0b110), 0b101_011_110);
        assert_eq!(code(u16::MAX, u16::MAX, u16::MAX), (1u64 << 48) - 1);
    }

    #[test]
    fn order_visits_octants_in_z_order() {
        // The eight corners of a cube come out in z-order of (x, y, z) bits.
        let mut corners = Vec::new();
        for i in (0..8).rev() {
            corners.push(Vec3::new(
                (i >> 2 & 1) as f32,
                (i >> 1 & 1) as f32,
                (i & 1) as f32,
            ));
        }
        let o = order(&corners);
        let visited: Vec<u32> = o
            .iter()
            .map(|&k| {
                let p = corners[k as usize];
                (p.x as u32) << 2 | (p.y as u32) << 1 | p.z as u32
            })
            .collect();
        assert_eq!(visited, (0..8).collect::<Vec<u32>>());
    }
}
