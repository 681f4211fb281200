//! Counter-based randomness: each photon's stream depends only on (seed, photon index), so
//! results do not depend on how photons are spread over threads.

use rand_core::RngCore;
use rand_pcg::Pcg64Mcg;

/// The random stream of one photon.
pub struct PhotonRng(Pcg64Mcg);

impl PhotonRng {
    /// The stream for photon `index` of a run seeded with `seed`. The key (an odd-constant
    /// multiple of the index, a bijection, xor the seed) fills the 128-bit generator state
    /// through two SplitMix64 finalisers, each a bijection, so distinct photons of one seed
    /// never share a state, and the state's low bit (forced to 1 by the MCG) carries no key.
    pub fn for_photon(seed: u64, index: u64) -> PhotonRng {
        let key = seed.rotate_left(32) ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let high = u128::from(splitmix64(key));
        let low = u128::from(splitmix64(key ^ 0xD1B5_4A32_D192_ED03));
        PhotonRng(Pcg64Mcg::new(high << 64 | low))
    }

    /// Uniform in [0, 1), with 24 random bits (every f32 step of that interval).
    #[inline]
    pub fn uniform(&mut self) -> f32 {
        (self.0.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    /// 32 random bits, for rays that carry their own (see `TriangleScene::intersect_tagged`).
    #[inline]
    pub fn bits(&mut self) -> u32 {
        self.0.next_u32()
    }

    /// Uniform in [0, 1) with 53 random bits, for choices among many items.
    #[inline]
    pub fn uniform_f64(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }
}

/// SplitMix64's output function (Steele, Lea & Flood 2014): a bijection of u64 that
/// spreads every input bit over the output.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<f32> = (0..4)
            .map({
                let mut r = PhotonRng::for_photon(7, 3);
                move |_| r.uniform()
            })
            .collect();
        let b: Vec<f32> = (0..4)
            .map({
                let mut r = PhotonRng::for_photon(7, 3);
                move |_| r.uniform()
            })
            .collect();
        let c: Vec<f32> = (0..4)
            .map({
                let mut r = PhotonRng::for_photon(7, 4);
                move |_| r.uniform()
            })
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn uniform_mean_and_range() {
        let mut r = PhotonRng::for_photon(1, 0);
        let n = 100_000;
        let mut sum = 0.0f64;
        for _ in 0..n {
            let u = r.uniform();
            assert!((0.0..1.0).contains(&u));
            sum += f64::from(u);
        }
        // Mean of U(0,1) has standard error sqrt(1/12/n) ≈ 0.0009; allow 5 of them.
        assert!((sum / n as f64 - 0.5).abs() < 5.0 * (1.0f64 / 12.0 / n as f64).sqrt());
    }
}
