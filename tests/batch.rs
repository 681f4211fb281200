//! `detp batch`: jobs run into their folders, a failing job does not stop the others, and a
//! rerun after an interruption — simulated, and a real kill — completes only what is
//! missing, with the same results.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant, SystemTime};

fn batch(jobs: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_detp"))
        .args(["batch", jobs.to_str().unwrap()])
        .output()
        .expect("run detp batch")
}

fn jobs_file(dir: &Path, slow_photons: &str) -> PathBuf {
    let scene = common::cornell_path();
    let text = format!(
        r#"
results = "out"

[defaults]
scene = "{scene}"
photons = "1e5"

[[job]]
name = "vertices"
vertices = true
method = ["disc-embree", "raw"]
outputs = ["irradiance.csv", "lit.glb"]

[[job]]
name = "slow"
samples = 200
photons = "{slow_photons}"
outputs = ["irradiance.csv"]

[[job]]
name = "picture"
command = "render"
at-pixels = true
width = 24
outputs = ["image.exr", "preview.png", "pixels.csv"]

[[job]]
name = "broken"
scene = "no-such-scene.gltf"
vertices = true
outputs = ["e.csv"]
"#,
        scene = scene.display()
    );
    let path = dir.join("jobs.toml");
    std::fs::write(&path, text).unwrap();
    path
}

const JOBS: [&str; 4] = ["vertices-disc-embree", "vertices-raw", "slow", "picture"];

fn modified(path: &Path) -> SystemTime {
    std::fs::metadata(path).unwrap().modified().unwrap()
}

fn snapshot(out: &Path) -> Vec<(PathBuf, Vec<u8>, SystemTime)> {
    let mut files = Vec::new();
    for job in JOBS {
        for entry in std::fs::read_dir(out.join(job)).unwrap() {
            let path = entry.unwrap().path();
            files.push((path.clone(), std::fs::read(&path).unwrap(), modified(&path)));
        }
    }
    files.sort();
    files
}

#[test]
fn jobs_run_fail_alone_and_resume() {
    let dir = tempfile::tempdir().unwrap();
    let jobs = jobs_file(dir.path(), "1e5");
    let out = dir.path().join("out");

    let first = batch(&jobs);
    let stdout = String::from_utf8_lossy(&first.stdout);
    let stderr = String::from_utf8_lossy(&first.stderr);
    assert_eq!(
        first.status.code(),
        Some(2),
        "a job failed: {stdout}\n{stderr}"
    );
    assert!(
        stderr.contains("job broken failed") && stderr.contains("no-such-scene.gltf"),
        "{stderr}"
    );
    for job in JOBS {
        assert!(stdout.contains(&format!("| {job} | done |")), "{stdout}");
        let stats: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join(job).join("stats.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(stats["job"], job);
        for o in stats["outputs"].as_array().unwrap() {
            let file = out.join(job).join(o["file"].as_str().unwrap());
            assert_eq!(
                std::fs::metadata(&file).unwrap().len(),
                o["bytes"].as_u64().unwrap()
            );
        }
    }
    assert!(
        stdout.contains("4 done, 0 skipped as complete, 1 failed"),
        "{stdout}"
    );
    // The list of methods expanded into two jobs with the same solution.
    assert_eq!(
        std::fs::read(out.join("vertices-raw/irradiance.csv")).unwrap(),
        std::fs::read(out.join("vertices-disc-embree/irradiance.csv")).unwrap()
    );
    let render_stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("picture/stats.json")).unwrap())
            .unwrap();
    assert_eq!(
        render_stats["run"]["width"], 24,
        "the command's own statistics are kept"
    );
    // The .csv output is the picture's visible points, a row per pixel on the scene.
    let pixels = std::fs::read_to_string(out.join("picture/pixels.csv")).unwrap();
    assert!(pixels.starts_with("x,y,z,nx,ny,nz\n"));
    assert_eq!(
        pixels.lines().count() as u64 - 1,
        render_stats["run"]["pixels_on_scene"].as_u64().unwrap()
    );
    assert!(std::fs::read_to_string(out.join("summary.md"))
        .unwrap()
        .contains("| picture | done |"));

    // A rerun redoes nothing that is complete: same bytes, same modification times.
    let before = snapshot(&out);
    let second = batch(&jobs);
    let stdout = String::from_utf8_lossy(&second.stdout);
    assert!(
        stdout.contains("0 done, 4 skipped as complete, 1 failed"),
        "{stdout}"
    );
    assert_eq!(snapshot(&out), before);

    // Simulated interruption of "picture": its record and one output gone, a temporary
    // file left behind as a killed write leaves it.
    std::fs::remove_file(out.join("picture/stats.json")).unwrap();
    std::fs::remove_file(out.join("picture/image.exr")).unwrap();
    std::fs::write(out.join("picture/.detp-partial-x1"), b"half an image").unwrap();
    let exr_before = before
        .iter()
        .find(|f| f.0.ends_with("image.exr"))
        .unwrap()
        .1
        .clone();
    let third = batch(&jobs);
    let stdout = String::from_utf8_lossy(&third.stdout);
    assert!(
        stdout.contains("1 done, 3 skipped as complete, 1 failed"),
        "{stdout}"
    );
    assert!(stdout.contains("| picture | done |"), "{stdout}");
    assert_eq!(
        std::fs::read(out.join("picture/image.exr")).unwrap(),
        exr_before,
        "same seed, same picture"
    );
    assert!(
        !out.join("picture/.detp-partial-x1").exists(),
        "the leftover is cleared"
    );
    for (path, bytes, time) in before
        .iter()
        .filter(|f| !f.0.starts_with(out.join("picture")))
    {
        assert_eq!(&std::fs::read(path).unwrap(), bytes);
        assert_eq!(&modified(path), time, "{} was rewritten", path.display());
    }

    // Editing a job's parameters makes it incomplete; the others stay done.
    let text = std::fs::read_to_string(&jobs)
        .unwrap()
        .replace("width = 24", "width = 20");
    std::fs::write(&jobs, text).unwrap();
    let fourth = batch(&jobs);
    let stdout = String::from_utf8_lossy(&fourth.stdout);
    assert!(
        stdout.contains("1 done, 3 skipped as complete, 1 failed"),
        "{stdout}"
    );
    assert!(stdout.contains("| picture | done |"), "{stdout}");
}

#[test]
fn a_batch_killed_midway_completes_only_what_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    // "slow" traces enough photons (seconds) to be killed while it runs.
    let jobs = jobs_file(dir.path(), "3e7");
    let out = dir.path().join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_detp"))
        .args(["batch", jobs.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let done = |job: &str| out.join(job).join("stats.json").exists();
    while !(done("vertices-disc-embree") && done("vertices-raw")) {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "the first jobs never finished"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the batch ended before it was killed"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // Give "slow" a moment to start, then kill the whole batch.
    std::thread::sleep(Duration::from_millis(300));
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!done("slow"), "killed while 'slow' was running");
    assert!(
        !out.join("slow/irradiance.csv").exists(),
        "no half-written output"
    );
    assert!(!done("picture"));
    let first_jobs: Vec<(PathBuf, SystemTime)> = ["vertices-disc-embree", "vertices-raw"]
        .iter()
        .map(|j| out.join(j).join("irradiance.csv"))
        .map(|p| (p.clone(), modified(&p)))
        .collect();

    let rerun = batch(&jobs);
    let stdout = String::from_utf8_lossy(&rerun.stdout);
    assert!(
        stdout.contains("| vertices-disc-embree | skipped (complete) |"),
        "{stdout}"
    );
    assert!(
        stdout.contains("| vertices-raw | skipped (complete) |"),
        "{stdout}"
    );
    assert!(
        stdout.contains("| slow | done |") && stdout.contains("| picture | done |"),
        "{stdout}"
    );
    assert!(done("slow") && done("picture"));
    for (path, time) in first_jobs {
        assert_eq!(modified(&path), time, "{} was redone", path.display());
    }
}

#[test]
fn a_bad_jobs_file_is_refused_with_its_name_and_place() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("[[job]\nname = 1", "jobs.toml"),
        ("[[job]]\nname = \"a\"\nscene = \"s.gltf\"\n", "'outputs'"),
        ("[[job]]\nname = \"a\"\nscene = \"s.gltf\"\ncommand = \"compare\"\noutputs = [\"x\"]\n", "not one of"),
        ("[[job]]\nname = \"a\"\nscene = \"s.gltf\"\nthreads = 2\noutputs = [\"x.csv\"]\n", "'threads'"),
        ("[[job]]\nname = \"a\"\nscene = \"s.gltf\"\noutputs = [\"../x.csv\"]\n", "plain file names"),
        ("[[job]]\nname = \"a\"\nscene = \"s.gltf\"\noutputs = [\"x.csv\"]\n[[job]]\nname = \"a\"\nscene = \"s.gltf\"\noutputs = [\"x.csv\"]\n", "unique"),
        ("title = \"x\"\n", "unknown key 'title'"),
        ("[[job]]\nname = \"..\"\nscene = \"s.gltf\"\noutputs = [\"x.csv\"]\n", "start with '.'"),
        ("[[job]]\nname = \"a\"\nscene = \"s.gltf\"\noutputs = [\"..\"]\n", "plain file names"),
    ];
    for (text, expected) in cases {
        let path = dir.path().join("jobs.toml");
        std::fs::write(&path, text).unwrap();
        let run = batch(&path);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{text}: {stderr}");
        assert!(
            stderr.contains("jobs.toml") && stderr.contains(expected),
            "{text}: {stderr}"
        );
    }
    let missing = batch(&dir.path().join("none.toml"));
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("none.toml"));
}
