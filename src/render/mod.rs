//! Pictures of a scene lit by DETP: a glTF camera (or one framing the bounds), primary
//! rays through Embree on a stratified k × k grid in each pixel (k = 1: the centre), and
//! the radiance each pixel sees, the mean over its samples of
//! `L = Le + albedo/π · E`, from irradiance that the caller computed at the points this
//! module asks for: the scene's vertices the picture shows (interpolated barycentrically)
//! or the visible hit points themselves — all of them, or anchors every N-th sample with
//! the bounced light between them interpolated ([`stride`]). It traces no photons and
//! estimates nothing.
//!
//! Sides: a pixel sees the side of a triangle its ray arrives at. Irradiance is asked for
//! on that side (the vertex normal, or its negation for a back face), and emission counts
//! on the front face, or on both for a double-sided material, as photon emission does.
//!
//! A sample whose ray leaves the scene shows the sky's radiance (`Scene::sky`) where the
//! ray goes up, and black where it goes down or the scene has no sky.

pub mod stride;

use crate::detp::points::Points;
use crate::embree::TriangleScene;
use crate::scene::{Camera, Projection, Scene};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::f32::consts::PI;

/// Where a picture is taken from and how rays leave the camera, in the scene's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    pub name: String,
    pub position: Vec3,
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    pub lens: Lens,
    pub width: u32,
    pub height: u32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Lens {
    /// Half-height of the image plane at unit distance (tan(yfov/2)) and the image's
    /// width/height.
    Pinhole { tan_half_fov: f32, aspect: f32 },
    /// Half extents of the view volume (m).
    Orthographic { xmag: f32, ymag: f32 },
}

/// Vertical field of view of the camera [`View::framing`] makes.
pub const FRAMING_FOV: f32 = 0.7;

impl View {
    /// The view of a glTF camera. The vertical field of view is the camera's; the
    /// horizontal one follows the image's shape, as glTF asks when no aspect ratio is given.
    pub fn from_camera(camera: &Camera, width: u32, height: u32) -> View {
        let forward = camera.forward.normalize();
        let right = forward.cross(camera.up).normalize();
        let lens = match camera.projection {
            Projection::Perspective { yfov, .. } => Lens::Pinhole {
                tan_half_fov: (0.5 * yfov).tan(),
                aspect: width as f32 / height as f32,
            },
            Projection::Orthographic { xmag, ymag } => Lens::Orthographic {
                xmag: xmag.abs(),
                ymag: ymag.abs(),
            },
        };
        View {
            name: camera.name.clone(),
            position: camera.position,
            forward,
            right,
            up: right.cross(forward),
            lens,
            width,
            height,
        }
    }

    /// A pinhole camera looking at the centre of the bounds from above and in front
    /// (along −Z, 30° down), far enough for the bounding sphere to fit the picture.
    pub fn framing(scene: &Scene, width: u32, height: u32) -> View {
        let forward = Vec3::new(0.0, -0.5, -0.866).normalize();
        let aspect = width as f32 / height as f32;
        let half_fov = 0.5 * FRAMING_FOV;
        // The narrower of the two half angles must hold the sphere.
        let half_narrow = half_fov.min((half_fov.tan() * aspect).atan());
        let radius = scene.bounding_radius().max(f32::MIN_POSITIVE);
        let distance = radius / half_narrow.sin();
        let right = forward.cross(Vec3::Y).normalize();
        View {
            name: "automatic".into(),
            position: scene.bounds.centre() - distance * forward,
            forward,
            right,
            up: right.cross(forward),
            lens: Lens::Pinhole {
                tan_half_fov: half_fov.tan(),
                aspect,
            },
            width,
            height,
        }
    }

    /// The ray through the point (`fx`, `fy`) ∈ [0, 1)² of pixel (`x`, `y`), `y` counted
    /// down from the top row: origin and unit direction.
    pub fn ray(&self, x: u32, y: u32, fx: f32, fy: f32) -> (Vec3, Vec3) {
        let sx = 2.0 * (x as f32 + fx) / self.width as f32 - 1.0;
        let sy = 1.0 - 2.0 * (y as f32 + fy) / self.height as f32;
        match self.lens {
            Lens::Pinhole {
                tan_half_fov,
                aspect,
            } => {
                let d = self.forward
                    + (sx * tan_half_fov * aspect) * self.right
                    + (sy * tan_half_fov) * self.up;
                (self.position, d.normalize())
            }
            Lens::Orthographic { xmag, ymag } => (
                self.position + (sx * xmag) * self.right + (sy * ymag) * self.up,
                self.forward,
            ),
        }
    }
}

/// What the ray through a pixel's centre hits first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelHit {
    pub triangle: u32,
    /// Weights of the triangle's three vertices at the hit.
    pub weights: Vec3,
    /// The hit point, in the scene's frame.
    pub position: Vec3,
    /// Whether the ray arrives at the face its winding makes the front.
    pub front: bool,
}

/// The first hit of each of the `k × k` stratified sample rays of every pixel (pixel by
/// pixel, row by row from the top; samples row by row within a pixel, at the centres of
/// the k × k cells); `None` where a ray leaves the scene.
pub fn primary_hits(
    scene: &Scene,
    bvh: &TriangleScene,
    view: &View,
    k: u32,
) -> Vec<Option<PixelHit>> {
    let per_pixel = (k * k) as usize;
    (0..view.width as usize * view.height as usize * per_pixel)
        .into_par_iter()
        .map(|i| {
            let (origin, direction) = sample_ray(view, k, i);
            let hit = bvh.intersect(origin, direction, 0.0, f32::INFINITY)?;
            let (_, normal) = scene.triangle_area_normal(hit.triangle);
            Some(PixelHit {
                triangle: hit.triangle,
                weights: Vec3::new(1.0 - hit.u - hit.v, hit.u, hit.v),
                position: origin + hit.t * direction,
                front: direction.dot(normal) < 0.0,
            })
        })
        .collect()
}

/// The index in the order of [`primary_hits`] of the sample at column `x`, row `y` of
/// the whole picture's `width·k` × `height·k` sample grid.
pub fn sample_at(width: u32, k: u32, x: usize, y: usize) -> usize {
    let (k, width) = (k as usize, width as usize);
    ((y / k) * width + x / k) * k * k + (y % k) * k + x % k
}

/// The ray of sample `i` in the order of [`primary_hits`].
fn sample_ray(view: &View, k: u32, i: usize) -> (Vec3, Vec3) {
    let per_pixel = (k * k) as usize;
    let (pixel, sample) = ((i / per_pixel) as u32, (i % per_pixel) as u32);
    view.ray(
        pixel % view.width,
        pixel / view.width,
        ((sample % k) as f32 + 0.5) / k as f32,
        ((sample / k) as f32 + 0.5) / k as f32,
    )
}

/// Puts the sky's radiance in the direction of each sample whose ray left the scene (a
/// `None` of `hits`, from [`primary_hits`] with the same `view` and `k`) into `radiance`;
/// nothing without a sky.
pub fn show_sky(
    scene: &Scene,
    view: &View,
    k: u32,
    hits: &[Option<PixelHit>],
    radiance: &mut [Vec3],
) {
    let Some(sky) = scene.sky else {
        return;
    };
    radiance
        .par_iter_mut()
        .zip(hits)
        .enumerate()
        .filter(|(_, (_, hit))| hit.is_none())
        .for_each(|(i, (l, _))| *l = sky.radiance_towards(sample_ray(view, k, i).1));
}

/// No point for this vertex side.
const NONE: u32 = u32::MAX;

/// The vertices a picture shows, each on the side(s) it is seen from, as irradiance points.
pub struct VisibleVertices {
    pub points: Points,
    /// Per scene vertex: the index in `points` of its front and back side, or `u32::MAX`.
    sides: Vec<[u32; 2]>,
}

impl VisibleVertices {
    /// The vertices of every triangle some pixel hits, on the side it is hit from; only
    /// those, so that a large scene seen in part costs only what the picture needs.
    pub fn of(scene: &Scene, hits: &[Option<PixelHit>]) -> VisibleVertices {
        let mut sides = vec![[NONE; 2]; scene.positions.len()];
        let mut points = Points::default();
        for hit in hits.iter().flatten() {
            let side = usize::from(!hit.front);
            for v in scene.triangles[hit.triangle as usize] {
                let slot = &mut sides[v as usize][side];
                if *slot == NONE {
                    *slot = points.len() as u32;
                    let p = scene.positions[v as usize];
                    let n = scene.normals[v as usize];
                    points.positions.push(p);
                    points.normals.push(if hit.front { n } else { -n });
                    points.world.push(p.as_dvec3() + scene.origin);
                }
            }
        }
        VisibleVertices { points, sides }
    }

    /// Radiance per pixel with the irradiance at `self.points` interpolated over each hit
    /// triangle.
    pub fn radiance(
        &self,
        scene: &Scene,
        hits: &[Option<PixelHit>],
        irradiance: &[DVec3],
    ) -> Vec<Vec3> {
        hits.par_iter()
            .map(|hit| {
                let Some(hit) = hit else {
                    return Vec3::ZERO;
                };
                let side = usize::from(!hit.front);
                let e = scene.triangles[hit.triangle as usize]
                    .iter()
                    .zip(hit.weights.to_array())
                    .map(|(&v, w)| irradiance[self.sides[v as usize][side] as usize] * f64::from(w))
                    .sum::<DVec3>();
                surface_radiance(scene, hit, e)
            })
            .collect()
    }
}

/// The visible hit points themselves as irradiance points, one per pixel that hits the
/// scene, with the interpolated shading normal turned to the side the ray arrives at.
/// Returns the points and, per pixel, its point's index (`u32::MAX` for a miss).
pub fn hit_points(scene: &Scene, hits: &[Option<PixelHit>]) -> (Points, Vec<u32>) {
    let mut points = Points::default();
    let mut of_pixel = Vec::with_capacity(hits.len());
    for hit in hits {
        let Some(hit) = hit else {
            of_pixel.push(NONE);
            continue;
        };
        of_pixel.push(points.len() as u32);
        let shading = scene.shading_normal(hit.triangle, hit.weights);
        points.positions.push(hit.position);
        points
            .normals
            .push(if hit.front { shading } else { -shading });
        points.world.push(hit.position.as_dvec3() + scene.origin);
    }
    (points, of_pixel)
}

/// Radiance per pixel from the irradiance at the points [`hit_points`] made.
pub fn radiance_at_hits(
    scene: &Scene,
    hits: &[Option<PixelHit>],
    of_pixel: &[u32],
    irradiance: &[DVec3],
) -> Vec<Vec3> {
    hits.par_iter()
        .zip(of_pixel)
        .map(|(hit, &point)| match hit {
            Some(hit) => surface_radiance(scene, hit, irradiance[point as usize]),
            None => Vec3::ZERO,
        })
        .collect()
}

/// `Le + albedo/π · E` (W/(m²·sr)) seen at a hit, `Le` on emitting faces only.
fn surface_radiance(scene: &Scene, hit: &PixelHit, e: DVec3) -> Vec3 {
    let material = scene.material_of(hit.triangle);
    let (u, v) = (hit.weights.y, hit.weights.z);
    let emitted = if hit.front || material.double_sided {
        scene.emission_at(hit.triangle, u, v)
    } else {
        Vec3::ZERO
    };
    emitted + scene.albedo_at(hit.triangle, u, v) * e.as_vec3() / PI
}

/// Pixel values as the mean of each pixel's `samples` consecutive values (a box filter).
pub fn pixel_means(radiance: &[Vec3], samples: usize) -> Vec<Vec3> {
    radiance
        .chunks(samples)
        .map(|c| c.iter().sum::<Vec3>() / samples as f32)
        .collect()
}
