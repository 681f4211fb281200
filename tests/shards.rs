//! Sharded runs: the parts of `--shard I/N` merged by `detp merge`, in any order, give the
//! one-machine run's files byte for byte (CSV, lit glTF, EXR), whatever the shard count
//! and thread count; an incomplete, repeated, damaged or foreign set is refused with exit
//! status 2, naming the file, and nothing is written.

mod common;

use common::{cornell_path, detp, detp_ok};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn text(path: &Path) -> String {
    path.display().to_string()
}

/// `detp` with `args` at `threads` rayon threads, which must succeed.
fn detp_threads(threads: usize, args: &[String]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_detp"))
        .env("RAYON_NUM_THREADS", threads.to_string())
        .args(args)
        .output()
        .expect("run detp");
    assert!(
        out.status.success(),
        "detp {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs the job `job` (a command line without `detp`) as `count` shards at `threads`
/// threads, writing `dir/NAME-I.partial`; returns the parts in the order `order` gives.
fn shards(
    dir: &Path,
    name: &str,
    job: &[String],
    count: u32,
    threads: usize,
    order: &[u32],
) -> Vec<PathBuf> {
    for i in 0..count {
        let mut args = job.to_vec();
        args.extend([
            "--shard".into(),
            format!("{i}/{count}"),
            "--partial".into(),
            text(&dir.join(format!("{name}-{i}.partial"))),
        ]);
        detp_threads(threads, &args);
    }
    order
        .iter()
        .map(|i| dir.join(format!("{name}-{i}.partial")))
        .collect()
}

/// `detp merge PARTS --out OUT…`.
fn merge_args(parts: &[PathBuf], outs: &[&Path]) -> Vec<String> {
    let mut args: Vec<String> = vec!["merge".into()];
    args.extend(parts.iter().map(|p| text(p)));
    for o in outs {
        args.extend(["--out".into(), text(o)]);
    }
    args
}

fn merge(parts: &[PathBuf], outs: &[&Path]) -> Output {
    let args = merge_args(parts, outs);
    detp(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// `detp merge PARTS --out OUT… --stats STATS`, which must succeed.
fn merge_with_stats(parts: &[PathBuf], outs: &[&Path], stats: &Path) {
    let mut args = merge_args(parts, outs);
    args.extend(["--stats".into(), text(stats)]);
    detp_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|s| s.to_string()).collect()
}

/// The irradiance job used throughout: 200 sampled points of the Cornell box.
fn csv_job(out: &Path, extra: &[&str]) -> Vec<String> {
    let mut job = strings(&[
        "irradiance",
        &text(&cornell_path()),
        "--samples",
        "200",
        "--photons",
        "6e4",
        "--out",
        &text(out),
    ]);
    job.extend(strings(extra));
    job
}

fn same_bytes(a: &Path, b: &Path) {
    let (x, y) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    assert!(!x.is_empty(), "{} is empty", a.display());
    assert!(x == y, "{} and {} differ", a.display(), b.display());
}

/// Run statistics without what differs between any two runs (times, memory, threads).
fn lasting_stats(path: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    for key in ["phases", "peak_memory_bytes", "threads"] {
        v.as_object_mut().unwrap().remove(key);
    }
    v
}

#[test]
fn four_shards_in_any_order_merge_to_the_single_run_csv_glb_and_exr() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();

    // Vertices, written as CSV and as the lit scene (back faces of double-sided surfaces
    // included, since the job's outputs ask for a glTF).
    let single_csv = d.join("single.csv");
    let single_glb = d.join("single.glb");
    let mut job = strings(&[
        "irradiance",
        &text(&cornell_path()),
        "--vertices",
        "--refine",
        "5%",
        "--photons",
        "6e4",
        "--out",
        &text(&single_csv),
        "--out",
        &text(&single_glb),
    ]);
    let mut whole = job.clone();
    whole.extend(strings(&["--stats", &text(&d.join("single.json"))]));
    detp_threads(2, &whole);
    let parts = shards(d, "lit", &job, 4, 2, &[2, 0, 3, 1]);
    let (csv, glb, json) = (d.join("m.csv"), d.join("m.glb"), d.join("m.json"));
    merge_with_stats(&parts, &[&csv, &glb], &json);
    same_bytes(&single_csv, &csv);
    same_bytes(&single_glb, &glb);
    assert_eq!(lasting_stats(&d.join("single.json")), lasting_stats(&json));

    // Without --out the merge writes the job's own outputs.
    std::fs::remove_file(&single_csv).unwrap();
    std::fs::remove_file(&single_glb).unwrap();
    let status = merge(&parts, &[]);
    assert!(status.status.success());
    same_bytes(&csv, &single_csv);
    same_bytes(&glb, &single_glb);

    // A picture with a disc at every pixel.
    let single_exr = d.join("single.exr");
    job = strings(&[
        "render",
        &text(&cornell_path()),
        "--at-pixels",
        "--width",
        "24",
        "--height",
        "18",
        "--photons",
        "6e4",
        "--out",
        &text(&single_exr),
    ]);
    detp_threads(2, &job);
    let parts = shards(d, "picture", &job, 4, 2, &[3, 1, 0, 2]);
    let exr = d.join("m.exr");
    let out = merge(&parts, &[&exr]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    same_bytes(&single_exr, &exr);
}

#[test]
fn one_two_and_three_shards_and_every_sharded_method_give_the_single_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let single = d.join("single.csv");
    detp_threads(2, &csv_job(&single, &[]));
    for (count, order) in [(1, vec![0]), (2, vec![1, 0]), (3, vec![2, 0, 1])] {
        let merged = d.join(format!("merged-{count}.csv"));
        let parts = shards(
            d,
            &format!("n{count}"),
            &csv_job(&single, &[]),
            count,
            2,
            &order,
        );
        let out = merge(&parts, &[&merged]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        same_bytes(&single, &merged);
    }
    // Each method and light model takes the same path through the batches.
    for (name, extra) in [
        ("raw", vec!["--method", "raw"]),
        ("sphere", vec!["--method", "sphere-cache"]),
        ("octree", vec!["--method", "disc-octree", "--clip", "off"]),
        ("landing", vec!["--method", "landing", "--radius", "2%"]),
        ("pure", vec!["--direct", "detp", "--batches", "24"]),
    ] {
        let single = d.join(format!("{name}.csv"));
        detp_threads(2, &csv_job(&single, &extra));
        let parts = shards(d, name, &csv_job(&single, &extra), 3, 2, &[1, 2, 0]);
        let merged = d.join(format!("{name}-merged.csv"));
        let out = merge(&parts, &[&merged]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        same_bytes(&single, &merged);
    }
}

#[test]
fn shards_traced_at_one_thread_merge_to_the_run_at_two() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let single = d.join("single.csv");
    detp_threads(2, &csv_job(&single, &[]));
    let parts = shards(d, "t1", &csv_job(&single, &[]), 4, 1, &[0, 1, 2, 3]);
    let merged = d.join("merged.csv");
    let out = merge(&parts, &[&merged]);
    assert!(out.status.success());
    same_bytes(&single, &merged);
}

#[test]
fn shards_trace_their_own_points_paths_and_merge_to_the_single_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let single = d.join("single.csv");
    let stats = d.join("single.json");
    let job = |out: &Path| csv_job(out, &["--near-paths", "64"]);
    let mut whole = job(&single);
    whole.extend(strings(&["--stats", &text(&stats)]));
    detp_threads(2, &whole);
    let chosen = lasting_stats(&stats)["near_paths"]["points"]
        .as_u64()
        .unwrap();
    assert!(
        chosen > 0,
        "no point of the Cornell box is by other geometry"
    );
    let parts = shards(d, "near", &job(&single), 3, 2, &[1, 2, 0]);
    let (merged, merged_stats) = (d.join("merged.csv"), d.join("merged.json"));
    merge_with_stats(&parts, &[&merged], &merged_stats);
    same_bytes(&single, &merged);
    assert_eq!(
        lasting_stats(&stats)["near_paths"],
        lasting_stats(&merged_stats)["near_paths"]
    );
}

/// Runs a merge expected to be refused: exit 2, `named` in the message, no output.
fn refused(parts: &[PathBuf], named: &str, out: &Path) {
    let result = merge(parts, &[out]);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains(named), "'{named}' not in: {stderr}");
    assert!(!out.exists(), "{} was written", out.display());
    let leftovers: Vec<_> = std::fs::read_dir(out.parent().unwrap())
        .unwrap()
        .flatten()
        .filter(|e| {
            e.file_name()
                .to_string_lossy()
                .starts_with(".detp-partial-")
        })
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn missing_repeated_foreign_and_damaged_parts_are_refused_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let single = d.join("single.csv");
    let out = d.join("merged.csv");
    for count in [1u32, 2, 3, 4] {
        let order: Vec<u32> = (0..count).collect();
        let parts = shards(
            d,
            &format!("job{count}"),
            &csv_job(&single, &[]),
            count,
            2,
            &order,
        );
        let name = |i: usize| parts[i].file_name().unwrap().to_string_lossy().to_string();

        // Missing: each one left out in turn (a single shard cannot be left out: the
        // merge needs at least one part).
        for leave_out in (0..count as usize).filter(|_| count > 1) {
            let some: Vec<PathBuf> = (0..count as usize)
                .filter(|&i| i != leave_out)
                .map(|i| parts[i].clone())
                .collect();
            refused(&some, &format!("shard {leave_out}/{count}"), &out);
        }
        // Repeated.
        let mut twice = parts.clone();
        twice.push(parts[count as usize - 1].clone());
        refused(&twice, &name(count as usize - 1), &out);

        // Foreign: a shard of a job with another seed, in place of this job's (or, for a
        // single shard, beside it).
        let pick = u32::from(count > 1);
        let other = shards(
            d,
            &format!("other{count}"),
            &csv_job(&single, &["--seed", "2"]),
            count,
            2,
            &[pick],
        );
        let mut mixed = parts.clone();
        if count == 1 {
            mixed.push(other[0].clone());
        } else {
            mixed[1] = other[0].clone();
        }
        refused(&mixed, &text(&other[0]), &out);

        // Damaged: one byte flipped, in the sums and in the header.
        for at in [0.5, 0.02] {
            let damaged = d.join(format!("damaged{count}.partial"));
            let mut bytes = std::fs::read(&parts[0]).unwrap();
            let i = (bytes.len() as f64 * at) as usize;
            bytes[i] ^= 0x10;
            std::fs::write(&damaged, &bytes).unwrap();
            let mut with_damaged = parts.clone();
            with_damaged[0] = damaged.clone();
            refused(&with_damaged, &text(&damaged), &out);
        }
        // Truncated.
        let cut = d.join(format!("cut{count}.partial"));
        let bytes = std::fs::read(&parts[0]).unwrap();
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let mut with_cut = parts.clone();
        with_cut[0] = cut.clone();
        refused(&with_cut, &text(&cut), &out);

        // And the complete set merges.
        let good = merge(&parts, &[&out]);
        assert!(
            good.status.success(),
            "{}",
            String::from_utf8_lossy(&good.stderr)
        );
        std::fs::remove_file(&out).unwrap();
    }
}

#[test]
fn parts_whose_points_file_changed_since_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let points = d.join("points.csv");
    let csv = "x,y,z,nx,ny,nz\n0.2,0,0.2,0,1,0\n0.3,0,0.25,0,1,0\n";
    std::fs::write(&points, csv).unwrap();
    let job = strings(&[
        "irradiance",
        &text(&cornell_path()),
        "--points",
        &text(&points),
        "--photons",
        "6e4",
        "--out",
        &text(&d.join("e.csv")),
    ]);
    let parts = shards(d, "p", &job, 2, 2, &[0, 1]);
    std::fs::write(&points, csv.replace("0.3,0,", "0.31,0,")).unwrap();
    refused(&parts, &text(&parts[0]), &d.join("e.csv"));
}

#[test]
fn runs_that_cannot_be_sharded_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let csv = d.join("x.csv");
    for (extra, reason) in [
        (vec!["--target-error", "5%"], "--target-error"),
        (vec!["--method", "photon-map"], "photon-map"),
        (vec!["--shard", "0/17"], "--batches 17"),
    ] {
        let mut args = csv_job(&csv, &extra);
        if !extra.contains(&"--shard") {
            args.extend(strings(&["--shard", "0/2"]));
        }
        args.extend(strings(&["--partial", &text(&d.join("p.partial"))]));
        let out = detp(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert!(stderr.contains(reason), "'{reason}' not in: {stderr}");
        assert!(!d.join("p.partial").exists());
    }
}

#[test]
fn batch_jobs_with_a_shard_key_write_parts_that_merge_to_the_single_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let single = d.join("single.csv");
    detp_threads(2, &csv_job(&single, &[]));
    let jobs = d.join("jobs.toml");
    std::fs::write(
        &jobs,
        format!(
            r#"
results = "out"

[[job]]
name = "frame"
scene = "{}"
samples = 200
photons = "6e4"
shard = ["0/2", "1/2"]
outputs = ["irradiance.csv", "part.partial"]
"#,
            text(&cornell_path())
        ),
    )
    .unwrap();
    let first = detp_ok(&["batch", &text(&jobs)]);
    assert!(String::from_utf8_lossy(&first.stdout).contains("2 done"));
    let parts = [
        d.join("out/frame-1_2/part.partial"),
        d.join("out/frame-0_2/part.partial"),
    ];
    // A shard job writes its part only.
    assert!(!d.join("out/frame-0_2/irradiance.csv").exists());
    let merged = d.join("merged.csv");
    let out = merge(&parts, &[&merged]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    same_bytes(&single, &merged);
    // A rerun finds both parts complete.
    let again = detp_ok(&["batch", &text(&jobs)]);
    assert!(String::from_utf8_lossy(&again.stdout).contains("2 skipped as complete"));
}

#[test]
fn each_shard_lights_only_its_own_points_and_together_they_cast_the_single_runs_rays() {
    // The Cornell box's light is an emissive quad: its direct light is sampled until each
    // point's own error is small, so shadow rays differ per point; every shard must cast
    // exactly the rays of its points, the sum being the one-machine run's.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let single = d.join("single.csv");
    let mut whole = csv_job(&single, &[]);
    whole.extend(strings(&["--stats", &text(&d.join("single.json"))]));
    detp_threads(2, &whole);
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("single.json")).unwrap()).unwrap();
    let single_rays = stats["direct"]["shadow_rays"].as_u64().unwrap();

    let parts = shards(
        d,
        "direct",
        &csv_job(&d.join("unused.csv"), &[]),
        3,
        1,
        &[0, 1, 2],
    );
    let mut rays = 0;
    for (i, path) in parts.iter().enumerate() {
        let part = detp::estimate::partial::read_partial_file(path)
            .unwrap()
            .part;
        let direct = part
            .direct
            .expect("every shard carries its points' direct light");
        // 200 points over 3 shards: points i ≡ I (mod 3).
        assert_eq!(direct.irradiance.len(), [67, 67, 66][i], "shard {i}");
        assert_eq!(part.shared.is_some(), i == 0, "shard {i}");
        assert!(
            direct.shadow_rays > 0 && direct.shadow_rays < single_rays,
            "shard {i}"
        );
        rays += direct.shadow_rays;
    }
    assert_eq!(rays, single_rays);
    let merged = d.join("merged.csv");
    detp_ok(&[
        "merge",
        &text(&parts[2]),
        &text(&parts[0]),
        &text(&parts[1]),
        "--out",
        &text(&merged),
    ]);
    same_bytes(&single, &merged);
}

#[test]
fn a_merge_reads_the_parts_block_by_block_within_max_memory() {
    // 10⁵ points × 6 rings × 16 batches × 24 B: 230 MB of batch sums over the 8 parts. The
    // merge reads them a block of points at a time, within 160 MB (its bound: 32 MB, 1 KB a
    // point and the block of sums it reads at once), and must still write the one-machine
    // bytes; below its bound it refuses.
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let job = |out: &Path| {
        strings(&[
            "irradiance",
            &text(&cornell_path()),
            "--samples",
            "100000",
            "--photons",
            "1e5",
            "--clip",
            "off",
            "--out",
            &text(out),
        ])
    };
    let single = d.join("single.csv");
    detp_threads(2, &job(&single));
    let parts = shards(
        d,
        "big",
        &job(&d.join("unused.csv")),
        8,
        2,
        &[5, 2, 7, 0, 1, 6, 3, 4],
    );
    let sums_bytes = 100_000u64 * 6 * 16 * 24;
    let part_bytes: u64 = parts
        .iter()
        .map(|p| std::fs::metadata(p).unwrap().len())
        .sum();
    assert!(part_bytes > sums_bytes, "{part_bytes} B of parts");
    let (merged, stats) = (d.join("merged.csv"), d.join("merged.json"));
    let limit = 160_000_000;
    assert!(limit < sums_bytes);
    let mut args: Vec<String> = strings(&["--max-memory", &limit.to_string(), "merge"]);
    args.extend(parts.iter().map(|p| text(p)));
    args.extend(strings(&[
        "--out",
        &text(&merged),
        "--stats",
        &text(&stats),
    ]));
    detp_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    same_bytes(&single, &merged);
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let peak = stats["peak_memory_bytes"].as_u64().unwrap();
    assert!(
        peak < limit,
        "the merge peaked at {peak} B, above --max-memory {limit} B"
    );

    let mut args: Vec<String> = strings(&["--max-memory", "100MB", "merge"]);
    args.extend(parts.iter().map(|p| text(p)));
    args.extend(strings(&["--out", &text(&d.join("refused.csv"))]));
    let out = detp(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--max-memory"), "{stderr}");
    assert!(!d.join("refused.csv").exists());
}

#[test]
fn clip_shares_in_any_order_put_together_the_supports_of_clipping_every_disc() {
    use detp::detp::clip::{ClipShare, DiscSupport, Proofs};
    // The room: walls, shelves and cabinets cut many sectors, and some points are sealed.
    let (scene, bvh) = common::generated("room");
    let points = detp::detp::points::samples(&scene, 301, 5);
    let discs = points.discs(0.05 * scene.bounds.diagonal());
    let whole = DiscSupport::clipped(&discs, &scene, &bvh, 32, &|_| {});
    let share = |i| {
        ClipShare::clipped(
            &discs,
            &scene,
            &bvh,
            32,
            (i, 3),
            Proofs::ProvenRaysSkipped,
            &|_| {},
        )
    };
    let shares = [share(2), share(0), share(1)];
    assert_eq!(
        shares
            .iter()
            .map(|s| s.free_squared.len() / 32)
            .collect::<Vec<_>>(),
        [100, 101, 100]
    );
    let cut = whole
        .areas()
        .iter()
        .filter(|&&a| a < detp::detp::clip::disc_area(discs[0].radius))
        .count();
    assert!(
        cut > 30,
        "only {cut} of 301 discs are cut: the test needs clutter"
    );
    assert_eq!(DiscSupport::from_shares(&discs, &shares).unwrap(), whole);
    assert_eq!(
        shares.iter().map(|s| s.rays_cast).sum::<u64>(),
        whole.rays_cast()
    );
    let missing = DiscSupport::from_shares(&discs, &shares[..2]).unwrap_err();
    assert!(missing.contains("clip share 1/3 not given"), "{missing}");
    let twice = [share(0), share(0), share(1)];
    let repeated = DiscSupport::from_shares(&discs, &twice).unwrap_err();
    assert!(repeated.contains("0/3 is given twice"), "{repeated}");
    let other = ClipShare::clipped(
        &discs[1..],
        &scene,
        &bvh,
        32,
        (2, 3),
        Proofs::ProvenRaysSkipped,
        &|_| {},
    );
    let foreign = DiscSupport::from_shares(&discs, &[share(0), share(1), other]).unwrap_err();
    assert!(foreign.contains("is not of this run"), "{foreign}");
}

#[test]
fn a_clip_stage_clips_each_disc_once_and_its_trace_shards_merge_to_the_single_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let room = common::write_generated(d, "room");
    let job = |out: &Path| {
        strings(&[
            "irradiance",
            &text(&room),
            "--samples",
            "300",
            "--photons",
            "6e4",
            "--out",
            &text(out),
        ])
    };
    let single = d.join("single.csv");
    let mut whole = job(&single);
    whole.extend(strings(&["--stats", &text(&d.join("single.json"))]));
    detp_threads(2, &whole);
    let single_stats = lasting_stats(&d.join("single.json"));

    // The stage: 3 shards, each clipping the discs i ≡ I (mod 3) and nothing else.
    let out = d.join("job.csv");
    let mut clip_rays = 0;
    let mut clipped = Vec::new();
    for i in 0..3 {
        let file = d.join(format!("clip-{i}.clip"));
        let stats = d.join(format!("clip-{i}.json"));
        let mut args = job(&out);
        args.extend(strings(&[
            "--shard",
            &format!("{i}/3"),
            "--clip-share",
            &text(&file),
            "--stats",
            &text(&stats),
        ]));
        let printed = String::from_utf8_lossy(&detp_threads(1, &args).stdout).to_string();
        assert!(printed.contains("100 of 300 discs clipped"), "{printed}");
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
        assert_eq!(s["clip"]["discs_clipped"], 100);
        clip_rays += s["clip"]["rays"].as_u64().unwrap();
        clipped.extend(["--clipped".to_string(), text(&file)]);
    }
    assert_eq!(single_stats["clip"]["rays"].as_u64(), Some(clip_rays));
    assert!(!out.exists(), "a clip shard writes no output");
    // `detp merge --check` reads clip files: sound, then one byte changed in a copy.
    let checked = detp_ok(&["merge", "--check", &clipped[1]]);
    assert!(String::from_utf8_lossy(&checked.stdout).contains("clip share 0/3 of job"));
    let damaged = d.join("damaged.clip");
    let mut bytes = std::fs::read(&clipped[1]).unwrap();
    let last = bytes.len() - 9;
    bytes[last] ^= 1;
    std::fs::write(&damaged, &bytes).unwrap();
    let refused = detp(&["merge", "--check", &text(&damaged)]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stdout).contains("checksum does not match"));

    // Trace shards (4 of them: the stages need not have the same count) clip nothing.
    let mut parts = Vec::new();
    for i in 0..4 {
        let part = d.join(format!("trace-{i}.partial"));
        let mut args = job(&out);
        args.extend(strings(&[
            "--shard",
            &format!("{i}/4"),
            "--partial",
            &text(&part),
        ]));
        args.extend(clipped.iter().cloned());
        args.extend(strings(&[
            "--stats",
            &text(&d.join(format!("trace-{i}.json"))),
        ]));
        let printed = String::from_utf8_lossy(&detp_threads(1, &args).stdout).to_string();
        assert!(printed.contains("supports from 3 clip shares"), "{printed}");
        parts.push(part);
    }
    let merged_stats = d.join("merged.json");
    parts.reverse();
    merge_with_stats(&parts, &[&out], &merged_stats);
    same_bytes(&single, &out);
    assert_eq!(lasting_stats(&merged_stats), single_stats);

    // A trace shard given an incomplete or foreign stage refuses, naming what is wrong.
    let part = d.join("refused.partial");
    let mut args = job(&out);
    args.extend(strings(&["--shard", "0/4", "--partial", &text(&part)]));
    let mut short = args.clone();
    short.extend(clipped[..4].iter().cloned());
    let refused = detp(&short.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("clip share 2/3 not given"));
    let mut foreign = job(&out);
    foreign[3] = "301".into();
    foreign.extend(strings(&["--shard", "0/4", "--partial", &text(&part)]));
    foreign.extend(clipped.iter().cloned());
    let refused = detp(&foreign.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("clip share is of another job"));
    assert!(!part.exists(), "nothing written by a refused shard");
}
