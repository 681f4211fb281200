//! Embree 3 (Debian 12) and Embree 4 (Debian 13) give the same rays and the same
//! irradiance for the same seed: nothing outside `src/embree/` depends on the version.
//!
//! Run from the Embree 4 build with the Embree 3 build's outputs (CI does this through
//! `scripts/test-debian13`); the directory named by `DETP_EMBREE3_RESULTS` holds
//! `rays.bin` (`detp trace` of the Cornell box) and `irradiance.csv` (`detp irradiance
//! --samples 500 --seed 7 --method raw --radius 1%` on those rays, the default estimator).

mod common;

use common::*;
use detp::detp::points::{self, Radius};
use detp::detp::Method;
use detp::embree::Device;
use detp::estimate::{MethodChoice, Options};
use detp::photon::{read_ray_file, trace_photons, TraceSettings, Tracer};
use glam::DVec3;
use std::path::PathBuf;

#[test]
#[ignore = "needs the Embree 3 build's outputs: scripts/test-debian13 runs it in CI"]
fn embree_3_and_4_give_the_same_rays_and_irradiance() {
    let dir = PathBuf::from(std::env::var("DETP_EMBREE3_RESULTS").expect(
        "set DETP_EMBREE3_RESULTS to the folder with the Embree 3 build's rays.bin and irradiance.csv",
    ));
    let device = Device::new().unwrap();
    assert_eq!(
        device.version() / 10000,
        4,
        "run this from the Embree 4 build (got {})",
        device.version_string()
    );

    let scene = load_scene(&cornell_path());
    let (header, embree3_rays) = read_ray_file(&dir.join("rays.bin")).unwrap();
    assert_eq!(
        header.scene_hash,
        scene.content_hash(),
        "the Embree 3 rays were traced in this scene"
    );
    let bvh = bvh(&scene);
    let tracer = Tracer::new(&scene, &bvh);
    let settings = TraceSettings {
        photons: header.photons,
        seed: header.seed,
        max_bounces: header.max_bounces as u8,
    };
    let (rays, _) = trace_photons(&tracer, &settings, &|_| {});
    // Measured: Embree 3.13.5 and 4.3.3 return bit-identical hits here, so no float
    // reassociation has to be allowed for; report how far apart they are if that changes.
    if rays != embree3_rays {
        let n = rays.len().min(embree3_rays.len());
        let differing = (0..n)
            .filter(|&i| rays.get(i) != embree3_rays.get(i))
            .count();
        let worst = (0..n)
            .map(|i| {
                let (a, b) = (rays.get(i), embree3_rays.get(i));
                ((a.t_end - b.t_end).abs() / a.t_end.abs().max(1e-30))
                    .max((a.t_hit - b.t_hit).abs() / a.t_hit.abs().max(1e-30))
            })
            .fold(0.0f32, f32::max);
        panic!(
            "Embree 4 traced {} segments, Embree 3 {}; {differing} of the first {n} differ, \
             largest relative difference in t_hit/t_end {worst:e}",
            rays.len(),
            embree3_rays.len()
        );
    }

    // The Embree 3 build's irradiance at its points (from the CLI: the default estimator,
    // with direct light by occlusion queries and discs clipped by closest-hit rays),
    // recomputed here through the same pipeline by every method.
    let text = std::fs::read_to_string(dir.join("irradiance.csv")).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(rows.len() >= 100);
    // The CLI's `--samples 500 --seed 7`: area samples involve no Embree query.
    let pts = points::samples(&scene, rows.len(), 7);
    let expected: Vec<DVec3> = rows.iter().map(|r| DVec3::new(r[6], r[7], r[8])).collect();
    assert!(expected.iter().any(|e| e.x > 0.0));
    for method in [
        Method::Raw,
        Method::SphereCache,
        Method::DiscEmbree,
        Method::DiscOctree,
        Method::DiscBvh,
        Method::BoxTree,
    ] {
        let options = Options {
            method: MethodChoice::Fixed(method),
            rays: Some(dir.join("rays.bin")),
            radius: Radius::Relative(0.01),
            seed: 7,
            ..Options::default()
        };
        let e = detp::estimate::estimate(&scene, &bvh, &pts, &options, &|_| {})
            .unwrap()
            .irradiance;
        let worst = e
            .iter()
            .zip(&expected)
            .map(|(a, b)| ((*a - *b).abs() / b.abs().max(DVec3::splat(1e-300))).max_element())
            .fold(0.0f64, f64::max);
        // The same rays, the same pipeline: only the CSV's decimal round trip separates
        // the two, if the versions' hits and occlusions agree.
        assert!(
            worst <= 1e-12,
            "{method} on Embree 4 differs from Embree 3's by up to {worst:e} (relative)"
        );
    }
}
