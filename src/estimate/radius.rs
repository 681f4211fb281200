//! Each point's disc radius, chosen from its own crossings, and the bias that remains —
//! statistics on the batches' ring sums, nothing else: no tracing, no geometry.
//!
//! Every disc counts its crossings at the nested radii dₗ = d/2ˡ (its rings,
//! [`crate::detp::clip::DiscSupport::ring`]); batch b's estimate at level l is
//! xᵦₗ = B·Pᵦₗ/Aₗ, the power within dₗ over the support cut at dₗ. Irradiance that is
//! smooth over the disc is estimated at every level without bias; where the disc reaches
//! other light (a lit surface beyond a pocket's rim, the far side of a shadow edge), the
//! larger levels drift away from the smaller ones. The batches' **paired** differences
//! xᵦₗ − xᵦₘ see the same photons at both radii, so the noise they share cancels and what
//! remains is the noise of the ring between them: that is what lets a test tell bias from
//! chance at each point (unpaired standard errors picked small discs by chance).
//!
//! The rule is Lepski's intersection of confidence intervals over the levels, largest
//! radius first: a level is taken when its mean agrees, within [`AGREEMENT`] paired
//! standard errors ([`AGREEMENT_WHERE_CLIPPED`] where geometry cut the outer disc's
//! support, the one place bias is likely), with every smaller level that holds enough
//! crossings to be trusted ([`MIN_EFFECTIVE_CROSSINGS`]); the largest level that does is
//! the point's radius. So an open surface keeps the largest disc (the least noise), and a
//! pocket shrinks its disc until the estimate stops moving.
//!
//! The bias that remains at the chosen level l is estimated from its paired difference Δ
//! with the next trusted smaller level m, read as the d² term of a smooth irradiance's
//! expansion (Richardson): |bias| ≈ |Δ|·dₗ²/(dₗ² − dₘ²). Δ carries the ring's noise too,
//! and that is kept on purpose: subtracting it (max(0, Δ² − σ_Δ²), an unbiased estimate of
//! bias²) left 7–8 % of points beyond two stated errors on the Cornell box and the room,
//! where bias the test cannot see (below its noise) and the batches' rough standard error
//! add up; with it, 4–5 % (docs/methods.md, "A radius for each point"). Where no smaller
//! level is trusted, the next larger one gives it the same way; a point whose rule left
//! the larger level takes the larger of the two readings, since its irradiance varies on
//! its own disc's scale (a slot's rim, a pocket's edge), where the smooth model's reading
//! from below alone claimed too little. With one level (the landing peer) nothing is
//! estimated: NaN.

use crate::detp::clip::level_squared;
use glam::DVec3;
use rayon::prelude::*;

/// Paired standard errors within which a level must agree with every trusted smaller one,
/// where the outer disc is whole (no geometry within d cut it). By chance alone, with
/// Gaussian batches, |t₁₅| exceeds 4.5 at odds of 4.2·10⁻⁴ and 5.5 at 6.1·10⁻⁵: with up to
/// five comparisons a point, one point in two runs of 256 leaves its disc at 4.5, one in
/// twelve runs at 5.5. Chosen by measurement on the Cornell box, the room and the dining
/// room (docs/methods.md, "A radius for each point").
pub const AGREEMENT: f64 = 5.5;
/// The same where geometry cuts the outer disc: there the bias a smaller disc escapes is
/// likely (a pocket, a slot, a seat by its slats), so the rule asks for less evidence.
pub const AGREEMENT_WHERE_CLIPPED: f64 = 4.5;
/// Effective crossings, (mean/se)² of the batch estimates, a level needs before it can
/// overrule a larger one: below it the batches' spread is too rough an estimate of the
/// noise (a disc with two crossings in sixteen batches reads "significantly" unlike its
/// neighbours by chance).
pub const MIN_EFFECTIVE_CROSSINGS: f64 = 64.0;
/// Batches a selection needs before it may leave the largest level.
const MIN_BATCHES_TO_SELECT: usize = 4;

/// How a run's radius is chosen per point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RadiusRule {
    /// The largest level at every point (a fixed `--radius`: the paper's one disc); the
    /// smaller levels only estimate its bias.
    Fixed,
    /// Lepski's rule on the paired differences (`--radius auto`).
    PerPoint,
}

/// Per point: the estimate at its chosen radius, with its statistical standard error and
/// the estimated bias that remains (W/m², RGB), and the level chosen.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointEstimates {
    pub irradiance: Vec<DVec3>,
    pub standard_error: Vec<DVec3>,
    /// Estimated |bias| at the chosen radius (W/m², RGB); NaN where not estimated.
    pub bias: Vec<DVec3>,
    /// Chosen level l: the point's disc radius is d/2ˡ.
    pub level: Vec<u8>,
}

impl PointEstimates {
    /// √(se² + bias²) per channel: the error bar that covers bias as well as noise (the
    /// standard error alone where the bias is not estimated).
    pub fn stated_error(&self) -> Vec<DVec3> {
        stated_error(&self.standard_error, &self.bias)
    }
}

/// √(se² + bias²) per point and channel; the standard error alone where the bias is NaN
/// (not estimated).
pub fn stated_error(standard_error: &[DVec3], bias: &[DVec3]) -> Vec<DVec3> {
    standard_error
        .iter()
        .zip(bias)
        .map(|(se, b)| {
            let b = if b.is_nan() { DVec3::ZERO } else { *b };
            (*se * *se + b * b).map(f64::sqrt)
        })
        .collect()
}

/// The estimates of `points` points from the ring sums of the batches done (`sums[b]`:
/// per point its `levels` ring sums, W), of a run of `batches` batches, with the support
/// areas per point and level (m²).
///
/// `crossing_power` is the power one crossing carries at most before bouncing (each
/// photon's emitted power, W, RGB): no point's standard error is taken below what one such
/// crossing more or less would move its estimate, so that a disc that saw no crossing (or
/// a handful, all alike) does not claim an exact 0. It is a property of the run, not of
/// the other points, so a point's estimate does not depend on which points run with it.
/// `whole_area` is the outer disc's area uncut, π d² (m²): a support below it is clipped.
pub fn choose(
    sums: &[Vec<DVec3>],
    batches: usize,
    areas: &[f64],
    levels: usize,
    rule: RadiusRule,
    crossing_power: DVec3,
    whole_area: f64,
) -> PointEstimates {
    let points = areas.len() / levels.max(1);
    let per_point: Vec<(DVec3, DVec3, DVec3, u8)> = (0..points)
        .into_par_iter()
        .map(|p| {
            let own = &areas[p * levels..(p + 1) * levels];
            point(sums, batches, own, p, rule, crossing_power, whole_area)
        })
        .collect();
    let mut out = PointEstimates::default();
    for (e, se, bias, level) in per_point {
        out.irradiance.push(e);
        out.standard_error.push(se);
        out.bias.push(bias);
        out.level.push(level);
    }
    out
}

/// Mean and standard error of the mean of per-batch values.
fn mean_and_se(values: impl Iterator<Item = DVec3> + Clone, k: usize) -> (DVec3, DVec3) {
    let mean = values.clone().sum::<DVec3>() / k as f64;
    if k < 2 {
        return (mean, DVec3::ZERO);
    }
    let var = values.map(|x| (x - mean) * (x - mean)).sum::<DVec3>() / (k - 1) as f64;
    (mean, (var / k as f64).map(f64::sqrt))
}

/// One point: its batch estimates per level, the chosen level, and the bias there.
fn point(
    sums: &[Vec<DVec3>],
    batches: usize,
    areas: &[f64],
    p: usize,
    rule: RadiusRule,
    crossing_power: DVec3,
    whole_area: f64,
) -> (DVec3, DVec3, DVec3, u8) {
    let levels = areas.len();
    let k = sums.len();
    if k == 0 || areas[0] <= 0.0 {
        let bias = if levels > 1 { DVec3::ZERO } else { DVec3::NAN };
        return (DVec3::ZERO, DVec3::ZERO, bias, 0);
    }
    // x[b·levels + l]: batch b's estimate within level l, the rings ≥ l added from the
    // innermost outwards.
    let mut x = vec![DVec3::ZERO; k * levels];
    for (b, batch) in sums.iter().enumerate() {
        let rings = &batch[p * levels..(p + 1) * levels];
        let mut within = DVec3::ZERO;
        for l in (0..levels).rev() {
            within += rings[l];
            if areas[l] > 0.0 {
                x[b * levels + l] = within * (batches as f64 / areas[l]);
            }
        }
    }
    let x = &x;
    let stats: Vec<(DVec3, DVec3)> = (0..levels)
        .map(|l| mean_and_se((0..k).map(move |b| x[b * levels + l]), k))
        .collect();
    let trusted: Vec<bool> = stats
        .iter()
        .zip(areas)
        .map(|((m, se), &a)| {
            let (m, se) = (m.element_sum(), se.element_sum());
            a > 0.0 && m > 0.0 && (se == 0.0 || (m / se).powi(2) >= MIN_EFFECTIVE_CROSSINGS)
        })
        .collect();
    let paired =
        |l: usize, m: usize| mean_and_se((0..k).map(|b| x[b * levels + l] - x[b * levels + m]), k);
    // Relative slack for the sum over sectors' rounding.
    let agreement = if areas[0] < whole_area * (1.0 - 1e-9) {
        AGREEMENT_WHERE_CLIPPED
    } else {
        AGREEMENT
    };
    let chosen = match rule {
        RadiusRule::Fixed => 0,
        RadiusRule::PerPoint if k < MIN_BATCHES_TO_SELECT => 0,
        RadiusRule::PerPoint => (0..levels)
            .find(|&l| {
                trusted[l]
                    && (l + 1..levels).filter(|&m| trusted[m]).all(|m| {
                        let (d, se) = paired(l, m);
                        d.element_sum().abs() <= agreement * se.element_sum()
                    })
            })
            .unwrap_or(0),
    };
    let (e, spread) = stats[chosen];
    let one_crossing = crossing_power * (batches as f64 / (areas[chosen] * k as f64));
    let se = spread.max(one_crossing);
    // Richardson from level m: the d² term's share of the chosen level's difference to it.
    let richardson = |m: usize| {
        let (d, _) = paired(chosen, m);
        let (own, other) = (level_squared(1.0, chosen), level_squared(1.0, m));
        d.abs() * (f64::from(own) / (f64::from(own) - f64::from(other)).abs())
    };
    let smaller = (chosen + 1..levels).find(|&m| trusted[m]);
    let bias = match (smaller, chosen.checked_sub(1)) {
        _ if levels == 1 => DVec3::NAN,
        (None, None) => DVec3::ZERO,
        (Some(m), None) => richardson(m),
        (None, Some(larger)) => richardson(larger),
        // A point that left a larger disc varies on its disc's own scale: its bias is
        // bounded by what both neighbours say.
        (Some(m), Some(larger)) => richardson(m).max(richardson(larger)),
    };
    (e, se, bias, chosen as u8)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detp::batches::BATCHES;

    /// Ring sums of one point over `k` batches from a per-level irradiance profile: ring r
    /// holds E(level r)·A_r − E(level r+1)·A_{r+1}, so level l reads `profile[l]` exactly,
    /// plus per-batch noise `noise(b, r)` on each ring.
    fn sums_for(
        profile: &[f64],
        areas: &[f64],
        k: usize,
        noise: impl Fn(usize, usize) -> f64,
    ) -> Vec<Vec<DVec3>> {
        let levels = profile.len();
        (0..k)
            .map(|b| {
                (0..levels)
                    .map(|r| {
                        let inner = if r + 1 < levels {
                            profile[r + 1] * areas[r + 1]
                        } else {
                            0.0
                        };
                        let power = (profile[r] * areas[r] - inner) / BATCHES as f64;
                        DVec3::splat(power * (1.0 + noise(b, r)))
                    })
                    .collect()
            })
            .collect()
    }

    /// [`choose`] for sums whose outer disc is whole (its support the disc's own area).
    fn whole_disc(
        sums: &[Vec<DVec3>],
        areas: &[f64],
        levels: usize,
        rule: RadiusRule,
        crossing_power: DVec3,
    ) -> PointEstimates {
        choose(sums, BATCHES, areas, levels, rule, crossing_power, areas[0])
    }

    fn areas(levels: usize) -> Vec<f64> {
        (0..levels)
            .map(|l| f64::from(level_squared(1.0, l)))
            .collect()
    }

    /// Deterministic ±1 noise of amplitude `a`.
    fn wiggle(a: f64) -> impl Fn(usize, usize) -> f64 {
        move |b, r| a * if (b * 7 + r * 3) % 2 == 0 { 1.0 } else { -1.0 }
    }

    #[test]
    fn a_clipped_disc_leaves_its_outer_level_on_less_evidence_than_a_whole_one() {
        let a = areas(3);
        // The outer disc reads 5 % above the two smaller levels, which agree exactly; the
        // outer ring's noise (±4.84 %, alternating by batch) puts that at 5 paired standard
        // errors: x_b0 − x_b1 = 0.05 + 0.8·n_b, se = 0.8·0.0484·√(16/15)/4.
        let sums = sums_for(&[1.05, 1.0, 1.0], &a, BATCHES, |b, r| {
            if r == 0 {
                0.0484 * if b % 2 == 0 { 1.0 } else { -1.0 }
            } else {
                0.0
            }
        });
        let t = 0.05 / (0.8 * 0.0484 * (16.0f64 / 15.0).sqrt() / 4.0);
        assert!(AGREEMENT_WHERE_CLIPPED < t && t < AGREEMENT, "{t}");
        let whole = whole_disc(&sums, &a, 3, RadiusRule::PerPoint, DVec3::ZERO);
        assert_eq!(whole.level, vec![0]);
        // The same crossings on a support that geometry cut to half the disc.
        let cut = choose(
            &sums,
            BATCHES,
            &a,
            3,
            RadiusRule::PerPoint,
            DVec3::ZERO,
            2.0 * a[0],
        );
        assert_eq!(cut.level, vec![1]);
        assert!((cut.irradiance[0].x - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_smooth_point_keeps_the_largest_disc_and_its_bias_is_small() {
        let a = areas(5);
        let sums = sums_for(&[2.0; 5], &a, BATCHES, wiggle(0.01));
        let got = whole_disc(&sums, &a, 5, RadiusRule::PerPoint, DVec3::ZERO);
        assert_eq!(got.level, vec![0]);
        assert!((got.irradiance[0].x - 2.0).abs() < 0.02);
        assert!(got.bias[0].x < 0.05, "{}", got.bias[0]);
    }

    #[test]
    fn a_pocket_shrinks_to_where_the_estimate_stops_moving() {
        // Lit surroundings inflate the two largest levels; from level 2 on the profile is
        // flat at the truth.
        let a = areas(5);
        let profile = [4.0, 2.5, 1.0, 1.0, 1.0];
        let sums = sums_for(&profile, &a, BATCHES, wiggle(0.002));
        let got = whole_disc(&sums, &a, 5, RadiusRule::PerPoint, DVec3::ZERO);
        assert_eq!(got.level, vec![2]);
        assert!((got.irradiance[0].x - 1.0).abs() < 0.01);
        // The fixed rule keeps the paper's disc and says how far off it is: Richardson
        // from level 1, (4 − 2.5)·4/3 = 2.
        let fixed = whole_disc(&sums, &a, 5, RadiusRule::Fixed, DVec3::ZERO);
        assert_eq!(fixed.level, vec![0]);
        assert!((fixed.bias[0].x - 2.0).abs() < 0.05, "{}", fixed.bias[0]);
        assert!((fixed.stated_error()[0].x - 2.0).abs() < 0.06);
    }

    #[test]
    fn a_smooth_quadratic_bias_is_estimated_by_richardson() {
        // E(d) = 1 + c·d²: the bias at level l is c·d_l², its estimate from levels l, l+1.
        let a = areas(4);
        let c = 0.4;
        let profile: Vec<f64> = (0..4).map(|l| 1.0 + c * a[l]).collect();
        let sums = sums_for(&profile, &a, BATCHES, |_, _| 0.0);
        let fixed = whole_disc(&sums, &a, 4, RadiusRule::Fixed, DVec3::ZERO);
        assert!((fixed.bias[0].x - c).abs() < 1e-9, "{}", fixed.bias[0]);
    }

    #[test]
    fn untrusted_small_discs_do_not_overrule_a_large_one() {
        // The smallest level saw almost nothing (a few batches with a crossing): it reads
        // far from the others, but is not trusted.
        let a = areas(3);
        let mut sums = sums_for(&[1.0, 1.0, 1.0], &a, BATCHES, wiggle(0.01));
        for (b, batch) in sums.iter_mut().enumerate() {
            batch[2] = if b % 8 == 0 {
                batch[2] * 8.0
            } else {
                DVec3::ZERO
            };
        }
        let got = whole_disc(&sums, &a, 3, RadiusRule::PerPoint, DVec3::ZERO);
        assert_eq!(got.level, vec![0]);
    }

    #[test]
    fn mean_and_standard_error_of_the_batches() {
        // Batch sums b for b = 0..3 over area 1 in a run of 16 batches: estimates 16·b,
        // mean 24, sample sd 16·√(5/3), se sd/2.
        let sums: Vec<Vec<DVec3>> = (0..4).map(|b| vec![DVec3::splat(f64::from(b))]).collect();
        let got = whole_disc(&sums, &[1.0], 1, RadiusRule::PerPoint, DVec3::ZERO);
        assert!((got.irradiance[0].x - 24.0).abs() < 1e-9);
        let sd = 16.0 * (5.0f64 / 3.0).sqrt();
        assert!((got.standard_error[0].x - sd / 2.0).abs() < 1e-9);
    }

    #[test]
    fn a_disc_that_saw_nothing_claims_one_crossings_worth() {
        // No crossing in any batch: E = 0, and its standard error is what one crossing of
        // the run's mean power would add, p̄·B/(A·k) = 0.5·16/(0.25·16).
        let a = [0.25];
        let sums = vec![vec![DVec3::ZERO]; BATCHES];
        let got = whole_disc(&sums, &a, 1, RadiusRule::Fixed, DVec3::splat(0.5));
        assert_eq!(got.irradiance[0], DVec3::ZERO);
        assert_eq!(got.standard_error[0], DVec3::splat(2.0));
        // A disc with plenty of crossings keeps its spread.
        let sums = sums_for(&[3.0], &a, BATCHES, wiggle(0.1));
        let plain = whole_disc(&sums, &a, 1, RadiusRule::Fixed, DVec3::ZERO);
        let floored = whole_disc(&sums, &a, 1, RadiusRule::Fixed, DVec3::splat(1e-3));
        assert_eq!(plain.standard_error, floored.standard_error);
    }

    #[test]
    fn one_level_estimates_no_bias() {
        let a = areas(1);
        let sums = sums_for(&[3.0], &a, BATCHES, wiggle(0.1));
        let got = whole_disc(&sums, &a, 1, RadiusRule::PerPoint, DVec3::ZERO);
        assert!(got.bias[0].is_nan());
        assert_eq!(got.stated_error(), got.standard_error);
    }
}
