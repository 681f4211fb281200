//! The statistics of one point's paths: mean, standard error, and how far one path can
//! move them — the diagnostic for samples too heavy-tailed for their sample variance.
//!
//! Why a diagnostic: a sample variance is only as good as the samples that reveal the tail.
//! When a rare path carries much of the mean, the variance is set by the few such paths
//! seen, and the standard error claims a precision the estimate does not have. Dropping
//! the largest path moves the mean by (e_max − mean)/(n − 1); in standard errors that is
//! about z_max/√n for a light-tailed sample (0.06 at 4 096 normal paths) and about 1 when
//! one path makes the whole variance. Plain arithmetic on plain numbers: it knows nothing
//! of scenes or paths.

use glam::DVec3;

/// A point's tail diagnostic, on the mean of the RGB channels.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Tail {
    /// Paths the estimate is made of.
    pub paths: u32,
    /// The largest path's share of the sum of all paths (1/paths when they are all equal).
    pub max_share: f64,
    /// How many standard errors the estimate would move without its largest path: at most
    /// √(n/(n − 1)), reached when that path alone makes the sample variance; 0 when there
    /// is no variance.
    pub max_shift: f64,
}

/// Running sums over a point's paths.
#[derive(Default)]
pub(super) struct PathStats {
    n: u32,
    sum: DVec3,
    sum2: DVec3,
    /// Sums and maximum of the channel mean, for the diagnostic.
    grey_sum: f64,
    grey_sum2: f64,
    grey_max: f64,
}

impl PathStats {
    pub(super) fn add(&mut self, e: DVec3) {
        let grey = e.element_sum() / 3.0;
        self.n += 1;
        self.sum += e;
        self.sum2 += e * e;
        self.grey_sum += grey;
        self.grey_sum2 += grey * grey;
        self.grey_max = if self.n == 1 {
            grey
        } else {
            self.grey_max.max(grey)
        };
    }

    fn count(&self) -> f64 {
        f64::from(self.n.max(1))
    }

    pub(super) fn mean(&self) -> DVec3 {
        self.sum / self.count()
    }

    /// Standard error of the mean, from the unbiased sample variance.
    pub(super) fn standard_error(&self) -> DVec3 {
        let m = self.count();
        let mean = self.mean();
        let variance = ((self.sum2 / m - mean * mean) * (m / (m - 1.0).max(1.0))).max(DVec3::ZERO);
        (variance / m).map(f64::sqrt)
    }

    pub(super) fn tail(&self) -> Tail {
        let m = self.count();
        let mean = self.grey_sum / m;
        let variance = ((self.grey_sum2 / m - mean * mean) * (m / (m - 1.0).max(1.0))).max(0.0);
        let se = (variance / m).sqrt();
        let shift = (self.grey_max - mean) / (m - 1.0).max(1.0);
        Tail {
            paths: self.n,
            max_share: if self.grey_sum > 0.0 {
                self.grey_max / self.grey_sum
            } else {
                0.0
            },
            max_shift: if se > 0.0 && shift > 0.0 {
                shift / se
            } else {
                0.0
            },
        }
    }
}
