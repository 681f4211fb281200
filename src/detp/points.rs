//! Irradiance points — mesh vertices, a CSV file, or area-uniform samples — and the disc
//! radius, absolute or relative to the scene.
//!
//! Points and normals are in the scene's frame (world minus `Scene::origin`). A point on a
//! double-sided surface gets the side its normal says: the disc counts the light arriving
//! at that side only.

use crate::geom::disc::Disc;
use crate::photon::PhotonRng;
use crate::scene::Scene;
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// Distinct positions above which [`Points::mean_spacing`] averages over a sample of them.
pub const SPACING_SAMPLE: usize = 1 << 16;

/// Points with unit normals, in the scene's frame, and where they are in the world.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Points {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    /// World coordinates: as read for CSV points, else frame position + scene origin.
    pub world: Vec<DVec3>,
}

impl Points {
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// The points `indices`, in that order.
    pub fn subset(&self, indices: &[u32]) -> Points {
        let pick = |i: &u32| *i as usize;
        Points {
            positions: indices.iter().map(|i| self.positions[pick(i)]).collect(),
            normals: indices.iter().map(|i| self.normals[pick(i)]).collect(),
            world: indices.iter().map(|i| self.world[pick(i)]).collect(),
        }
    }

    /// Mean distance from each distinct position to the nearest other one: the paper's Δx
    /// (§3), which with the disc radius gives r = Δx/d. Coincident points (a vertex shared
    /// by two meshes, or asked for on both sides of a surface) count once, so that they do
    /// not pull Δx to zero. 0 for fewer than two distinct positions.
    ///
    /// Above [`SPACING_SAMPLE`] distinct positions the mean is taken over every k-th of
    /// them in sorted order (each still against all the others), so that a run of millions
    /// of points — and every shard of it — does not spend seconds on a number that only
    /// chooses the method; its sampling error is about σ/(Δx·√65 536), some 0.4 % for a
    /// spread of spacings as wide as their mean.
    pub fn mean_spacing(&self) -> f32 {
        let mut coords: Vec<[f32; 3]> = self.positions.iter().map(|p| p.to_array()).collect();
        coords.sort_by(|a, b| {
            a.iter()
                .zip(b)
                .map(|(x, y)| x.total_cmp(y))
                .find(|o| o.is_ne())
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        coords.dedup();
        if coords.len() < 2 {
            return 0.0;
        }
        let tree = kiddo::ImmutableKdTree::<f32, 3>::new_from_slice(&coords);
        let two = std::num::NonZero::new(2).expect("2 is not zero");
        let step = coords.len().div_ceil(SPACING_SAMPLE);
        let sampled: Vec<&[f32; 3]> = coords.iter().step_by(step).collect();
        let distances: Vec<f64> = sampled
            .par_iter()
            .map(|&p| {
                let nearest = tree.nearest_n::<kiddo::SquaredEuclidean>(p, two);
                f64::from(
                    nearest
                        .iter()
                        .map(|n| n.distance)
                        .fold(0.0f32, f32::max)
                        .sqrt(),
                )
            })
            .collect();
        // Summed in sorted order, so the result does not depend on the thread count.
        let total: f64 = distances.iter().sum();
        (total / sampled.len() as f64) as f32
    }

    /// One disc of radius `radius` per point.
    pub fn discs(&self, radius: f32) -> Vec<Disc> {
        self.positions
            .iter()
            .zip(&self.normals)
            .map(|(&centre, &normal)| Disc {
                centre,
                normal,
                radius,
            })
            .collect()
    }
}

/// The scene's vertices with their shading normals (the paper's setting, §3).
pub fn vertices(scene: &Scene) -> Points {
    Points {
        positions: scene.positions.clone(),
        normals: scene.normals.clone(),
        world: scene
            .positions
            .iter()
            .map(|p| p.as_dvec3() + scene.origin)
            .collect(),
    }
}

/// `n` points uniformly distributed over the scene's surface area, with the interpolated
/// shading normal; the same seed gives the same points. Memory grows with the world
/// mesh's triangles plus the instances, not with the instanced triangles: a point picks a
/// world triangle or an instance by area, and within an instance a triangle by the areas
/// it has there.
pub fn samples(scene: &Scene, n: usize, seed: u64) -> Points {
    // Parts: each world-mesh triangle, then each instance whole (its first triangle id and
    // its triangle count).
    let mut parts: Vec<(u32, u32)> = (0..scene.triangles.len() as u32).map(|t| (t, 1)).collect();
    let mut first = scene.triangles.len() as u32;
    for mesh in &scene.instanced {
        for _ in &mesh.transforms {
            parts.push((first, mesh.triangles.len() as u32));
            first += mesh.triangles.len() as u32;
        }
    }
    let area_of = |t: u32| f64::from(scene.triangle_area_normal(t).0);
    let mut cdf = Vec::with_capacity(parts.len());
    let mut total = 0.0f64;
    for &(first, count) in &parts {
        total += (first..first + count).map(area_of).sum::<f64>();
        cdf.push(total);
    }
    let mut points = Points::default();
    if total <= 0.0 {
        return points;
    }
    for i in 0..n as u64 {
        let mut rng = PhotonRng::for_photon(seed ^ 0x5A4D_504C_4553, i);
        let u = rng.uniform_f64() * total;
        let k = cdf.partition_point(|&c| c <= u).min(cdf.len() - 1);
        let (first, count) = parts[k];
        let t = if count == 1 {
            first
        } else {
            // Within the instance, by the areas its transform gives.
            let below = if k == 0 { 0.0 } else { cdf[k - 1] };
            let mut left = u - below;
            let mut pick = first + count - 1;
            for t in first..first + count {
                left -= area_of(t);
                if left < 0.0 {
                    pick = t;
                    break;
                }
            }
            pick
        };
        let [a, b, c] = scene.triangle_vertices(t);
        let su = rng.uniform().sqrt();
        let v = rng.uniform();
        let (w0, w1, w2) = (1.0 - su, su * (1.0 - v), su * v);
        let p = a * w0 + b * w1 + c * w2;
        points.positions.push(p);
        points.world.push(p.as_dvec3() + scene.origin);
        points
            .normals
            .push(scene.shading_normal(t, Vec3::new(w0, w1, w2)));
    }
    points
}

/// A problem with a points file, naming it and the line.
#[derive(Debug)]
pub struct PointsError {
    pub path: PathBuf,
    pub problem: String,
}

impl fmt::Display for PointsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.problem)
    }
}

impl std::error::Error for PointsError {}

/// Reads points from a CSV file with the header `x,y,z,nx,ny,nz` (world coordinates).
pub fn from_csv(path: &Path, scene: &Scene) -> Result<Points, PointsError> {
    let error = |problem: String| PointsError {
        path: path.to_path_buf(),
        problem,
    };
    let text = std::fs::read_to_string(path).map_err(|e| error(format!("cannot read ({e})")))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let header: Vec<String> = match lines.next() {
        Some((_, h)) => h
            .split(',')
            .map(|c| c.trim().to_ascii_lowercase())
            .collect(),
        None => {
            return Err(error(
                "empty file; expected the header x,y,z,nx,ny,nz".into(),
            ))
        }
    };
    if header != ["x", "y", "z", "nx", "ny", "nz"] {
        return Err(error(format!(
            "the header is '{}', expected x,y,z,nx,ny,nz",
            header.join(",")
        )));
    }
    let mut points = Points::default();
    for (number, line) in lines {
        let line_no = number + 1;
        let values: Vec<&str> = line.split(',').map(str::trim).collect();
        if values.len() != 6 {
            return Err(error(format!(
                "line {line_no}: {} values, expected 6",
                values.len()
            )));
        }
        let mut v = [0.0f64; 6];
        for (slot, text) in v.iter_mut().zip(&values) {
            *slot = text
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| error(format!("line {line_no}: '{text}' is not a finite number")))?;
        }
        let normal = DVec3::new(v[3], v[4], v[5]);
        if normal.length() < 1e-12 {
            return Err(error(format!("line {line_no}: the normal is zero")));
        }
        let world = DVec3::new(v[0], v[1], v[2]);
        points.positions.push((world - scene.origin).as_vec3());
        points.world.push(world);
        points.normals.push(normal.normalize().as_vec3());
    }
    Ok(points)
}

/// The disc radius: absolute (metres), a fraction of the scene's bounding-box diagonal, or
/// from the points themselves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Radius {
    Absolute(f32),
    /// Fraction of the diagonal (`1%` is 0.01).
    Relative(f32),
    /// Chosen from the data: by the estimation pipeline from the photon density
    /// (`estimate::auto_radius`); by [`Radius::resolve`] (the benchmarks, which have no
    /// photon pilot) as half the mean distance between neighbouring points, the paper's
    /// trade-off between bias and variance (§2.1).
    Auto,
    /// `Auto`'s outer radius at every point: one radius for the whole scene, sized from
    /// the photon density (the paper's one disc; the default before each point chose its
    /// own). [`Radius::resolve`] takes it as `Auto`.
    Global,
}

impl Radius {
    pub fn resolve(self, scene: &Scene, points: &Points) -> f32 {
        match self {
            Radius::Absolute(r) => r,
            Radius::Relative(f) => f * scene.bounds.diagonal(),
            Radius::Auto | Radius::Global => 0.5 * points.mean_spacing(),
        }
    }
}

impl FromStr for Radius {
    type Err = String;
    fn from_str(s: &str) -> Result<Radius, String> {
        match s.trim() {
            "auto" => return Ok(Radius::Auto),
            "global" => return Ok(Radius::Global),
            _ => {}
        }
        let bad = || {
            format!("'{s}' is not a radius: give metres (0.01), a percentage of the scene's diagonal (1%), auto or global")
        };
        let (number, relative) = match s.strip_suffix('%') {
            Some(n) => (n, true),
            None => (s, false),
        };
        let x: f32 = number.trim().parse().map_err(|_| bad())?;
        if !(x.is_finite() && x > 0.0) {
            return Err(format!("the radius must be positive and finite, not '{s}'"));
        }
        Ok(if relative {
            Radius::Relative(x / 100.0)
        } else {
            Radius::Absolute(x)
        })
    }
}

impl fmt::Display for Radius {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Radius::Absolute(r) => write!(f, "{r} m"),
            Radius::Relative(x) => write!(f, "{}% of the diagonal", x * 100.0),
            Radius::Auto => f.write_str("auto, from the photon density"),
            Radius::Global => f.write_str("global, auto's outer radius at every point"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spacing_of_a_grid() {
        let mut points = Points::default();
        for i in 0..10 {
            for j in 0..10 {
                points
                    .positions
                    .push(Vec3::new(i as f32 * 0.5, j as f32 * 0.5, 0.0));
            }
        }
        assert!((points.mean_spacing() - 0.5).abs() < 1e-6);
        assert_eq!(Points::default().mean_spacing(), 0.0);
    }

    #[test]
    fn spacing_of_many_points_from_a_sample_of_them() {
        // A 300 × 300 grid: above the sample size, every point's neighbour is still at 0.5.
        let mut grid = Points::default();
        for i in 0..300 {
            for j in 0..300 {
                grid.positions
                    .push(Vec3::new(i as f32 * 0.5, 0.0, j as f32 * 0.5));
            }
        }
        assert!(grid.positions.len() > SPACING_SAMPLE);
        assert!((grid.mean_spacing() - 0.5).abs() < 1e-6);
        // 2·10⁵ uniform points in the unit square: a Poisson process of density λ has a
        // mean nearest-neighbour distance of 1/(2√λ) (the border adds a little).
        let mut rng = crate::photon::PhotonRng::for_photon(11, 0);
        let n = 200_000;
        let uniform = Points {
            positions: (0..n)
                .map(|_| Vec3::new(rng.uniform(), rng.uniform(), 0.0))
                .collect(),
            ..Points::default()
        };
        let expected = 1.0 / (2.0 * (n as f32).sqrt());
        let relative = uniform.mean_spacing() / expected - 1.0;
        assert!(relative.abs() < 0.02, "{relative}");
    }

    #[test]
    fn radius_parsing() {
        assert_eq!("0.01".parse::<Radius>(), Ok(Radius::Absolute(0.01)));
        assert_eq!("1%".parse::<Radius>(), Ok(Radius::Relative(0.01)));
        assert!("-1".parse::<Radius>().is_err());
        assert!("0%".parse::<Radius>().is_err());
        assert!("abc".parse::<Radius>().is_err());
        assert_eq!("auto".parse::<Radius>(), Ok(Radius::Auto));
        assert_eq!(" global".parse::<Radius>(), Ok(Radius::Global));
    }
}
