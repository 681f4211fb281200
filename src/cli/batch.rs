//! `detp batch`: the jobs of a TOML file, each run as the `detp` command it describes,
//! into its own results folder; resumable, with a summary at the end.
//!
//! A job is complete when its folder holds `stats.json` naming the same arguments and every
//! output with the size it recorded. Outputs are written atomically and `stats.json` last,
//! so a job killed midway is simply run again, and a complete one is never redone.
//! A job with a `shard` key (`"I/N"`, or a list of them) is one shard of a run: it writes
//! only its `.partial` output, for `detp merge` to turn into the other outputs it lists.

use super::{execute, progress, Cli, Command, Failure};
use clap::Parser;
use serde_json::json;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Commands a job may run.
const COMMANDS: [&str; 4] = ["irradiance", "render", "reference", "trace"];
/// Flags whose values are paths, resolved against the jobs file's folder.
const PATH_FLAGS: [&str; 2] = ["points", "rays"];
/// Keys of a job that are not flags of its command.
const JOB_KEYS: [&str; 4] = ["name", "command", "scene", "outputs"];

/// One job after expansion: its folder name, and the command line that runs it.
#[derive(Debug)]
struct Job {
    name: String,
    command: String,
    /// `detp COMMAND SCENE --flag value …`, without outputs.
    arguments: Vec<String>,
    outputs: Vec<String>,
}

/// What became of a job.
enum Outcome {
    Done { seconds: f64 },
    Skipped,
    Failed { seconds: f64, message: String },
}

fn problem(file: &Path, message: impl std::fmt::Display) -> Failure {
    Failure::Input(format!("{}: {message}", file.display()))
}

/// A TOML value as a flag value; arrays are expanded before this.
fn flag_text(value: &toml::Value) -> Option<String> {
    match value {
        toml::Value::String(s) => Some(s.clone()),
        toml::Value::Integer(i) => Some(i.to_string()),
        toml::Value::Float(x) => Some(x.to_string()),
        _ => None,
    }
}

/// A name safe as a folder: letters, digits, `.`, `_`, `-`; others become `_`.
fn folder_name(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The jobs of the file, with list-valued flags expanded into one job per combination.
fn read_jobs(file: &Path, table: &toml::Table) -> Result<Vec<Job>, Failure> {
    let base = file.parent().unwrap_or(Path::new(""));
    let defaults = match table.get("defaults") {
        None => toml::Table::new(),
        Some(toml::Value::Table(t)) => t.clone(),
        Some(_) => return Err(problem(file, "'defaults' must be a table")),
    };
    for key in table.keys() {
        if !["defaults", "job", "results"].contains(&key.as_str()) {
            return Err(problem(
                file,
                format!("unknown key '{key}' (expected results, [defaults] and [[job]])"),
            ));
        }
    }
    let Some(toml::Value::Array(entries)) = table.get("job") else {
        return Err(problem(file, "no jobs: add [[job]] tables"));
    };
    let mut jobs: Vec<Job> = Vec::new();
    for (number, entry) in entries.iter().enumerate() {
        let at = format!("job {}", number + 1);
        let toml::Value::Table(own) = entry else {
            return Err(problem(file, format!("{at} is not a table")));
        };
        let mut merged = defaults.clone();
        merged.extend(own.clone());
        let text = |key: &str| -> Result<String, Failure> {
            match merged.get(key) {
                Some(toml::Value::String(s)) if !s.is_empty() => Ok(s.clone()),
                Some(_) => Err(problem(file, format!("{at}: '{key}' must be a string"))),
                None => Err(problem(file, format!("{at}: '{key}' is missing"))),
            }
        };
        let name = text("name")?;
        if name.starts_with('.') {
            return Err(problem(
                file,
                format!("{at}: a job's name may not start with '.'"),
            ));
        }
        let at = format!("job '{name}'");
        let command = match merged.get("command") {
            None => "irradiance".to_string(),
            Some(_) => text("command")?,
        };
        if !COMMANDS.contains(&command.as_str()) {
            return Err(problem(
                file,
                format!(
                    "{at}: command '{command}' is not one of {}",
                    COMMANDS.join(", ")
                ),
            ));
        }
        let scene = base.join(text("scene")?);
        let outputs: Vec<String> = match merged.get("outputs") {
            Some(toml::Value::Array(list)) if !list.is_empty() => list
                .iter()
                .map(|o| match o.as_str() {
                    Some(s) if !s.starts_with('.') && !s.is_empty() && folder_name(s) == s => {
                        Ok(s.to_string())
                    }
                    _ => Err(problem(
                        file,
                        format!("{at}: outputs are plain file names (letters, digits, . _ -; not starting with .)"),
                    )),
                })
                .collect::<Result<_, _>>()?,
            _ => {
                return Err(problem(
                    file,
                    format!("{at}: 'outputs' must list the files to write"),
                ))
            }
        };
        // Flags in a fixed order (the TOML table's), lists expanded as a product.
        let mut combinations: Vec<(Vec<String>, Vec<String>)> = vec![(Vec::new(), Vec::new())];
        for (key, value) in merged
            .iter()
            .filter(|(k, _)| !JOB_KEYS.contains(&k.as_str()))
        {
            if [
                "threads",
                "max-memory",
                "out",
                "stats",
                "preview",
                "hit-points",
            ]
            .contains(&key.as_str())
            {
                return Err(problem(
                    file,
                    format!(
                        "{at}: '{key}' is set by detp batch (outputs go in 'outputs'; give --threads and --max-memory to detp batch)"
                    ),
                ));
            }
            let choices: Vec<&toml::Value> = match value {
                toml::Value::Array(list) if !list.is_empty() => list.iter().collect(),
                toml::Value::Array(_) => {
                    return Err(problem(file, format!("{at}: '{key}' is an empty list")))
                }
                other => vec![other],
            };
            let expands = choices.len() > 1;
            let mut next = Vec::new();
            for (flags, suffix) in &combinations {
                for choice in &choices {
                    let mut flags = flags.clone();
                    let mut suffix = suffix.clone();
                    match choice {
                        toml::Value::Boolean(true) => flags.push(format!("--{key}")),
                        toml::Value::Boolean(false) => {}
                        other => {
                            let Some(mut value) = flag_text(other) else {
                                return Err(problem(
                                    file,
                                    format!("{at}: '{key}' must be a string, number or true/false"),
                                ));
                            };
                            if expands {
                                suffix.push(folder_name(&value));
                            }
                            if PATH_FLAGS.contains(&key.as_str()) {
                                value = base.join(value).display().to_string();
                            }
                            flags.push(format!("--{key}"));
                            flags.push(value);
                        }
                    }
                    next.push((flags, suffix));
                }
            }
            combinations = next;
        }
        for (flags, suffix) in combinations {
            let mut job_name = folder_name(&name);
            for s in &suffix {
                job_name.push('-');
                job_name.push_str(s);
            }
            if jobs.iter().any(|j| j.name == job_name) {
                return Err(problem(
                    file,
                    format!("two jobs are named '{job_name}'; names must be unique"),
                ));
            }
            let mut arguments = vec![
                "detp".to_string(),
                command.clone(),
                scene.display().to_string(),
            ];
            arguments.extend(flags);
            jobs.push(Job {
                name: job_name,
                command: command.clone(),
                arguments,
                outputs: outputs.clone(),
            });
        }
    }
    Ok(jobs)
}

impl Job {
    /// Whether the job is one shard of a run (a `shard` key): it then writes only its
    /// `.partial` output, and its other outputs are what `detp merge` will write.
    fn is_shard(&self) -> bool {
        self.arguments.iter().any(|a| a == "--shard")
    }

    /// The outputs this job itself writes.
    fn written(&self) -> Vec<&String> {
        self.outputs
            .iter()
            .filter(|o| !self.is_shard() || o.ends_with(PARTIAL))
            .collect()
    }
}

/// The extension of a shard's partial-sums output.
const PARTIAL: &str = ".partial";

/// The full command line of a job writing into `folder`.
fn command_line(job: &Job, folder: &Path) -> Result<Vec<String>, String> {
    let mut line = job.arguments.clone();
    let path = |f: &String| folder.join(f).display().to_string();
    let (partials, outputs): (Vec<&String>, Vec<&String>) =
        job.outputs.iter().partition(|o| o.ends_with(PARTIAL));
    match (job.is_shard(), partials.as_slice()) {
        (true, [partial]) => line.extend(["--partial".into(), path(partial)]),
        (true, _) => return Err("a shard job lists one .partial output, for its part".into()),
        (false, []) => {}
        (false, _) => return Err("a .partial output is written by a shard: add a shard key".into()),
    }
    match job.command.as_str() {
        "render" => {
            let ending = |ext: &str| -> Vec<&String> {
                outputs
                    .iter()
                    .copied()
                    .filter(|o| o.ends_with(ext))
                    .collect()
            };
            let (exr, png, csv) = (ending(".exr"), ending(".png"), ending(".csv"));
            if exr.len() != 1
                || png.len() > 1
                || csv.len() > 1
                || exr.len() + png.len() + csv.len() != outputs.len()
            {
                return Err("a render job writes one .exr, at most one .png (its preview) and at most one .csv (its pixels' visible points)".into());
            }
            line.extend(["--out".into(), path(exr[0])]);
            if let Some(p) = png.first() {
                line.extend(["--preview".into(), path(p)]);
            }
            if let Some(p) = csv.first() {
                line.extend(["--hit-points".into(), path(p)]);
            }
        }
        "irradiance" => {
            for o in &outputs {
                line.extend(["--out".into(), path(o)]);
            }
        }
        _ => {
            if job.outputs.len() != 1 {
                return Err(format!("a {} job writes one output", job.command));
            }
            line.extend(["--out".into(), path(&job.outputs[0])]);
        }
    }
    if ["irradiance", "render"].contains(&job.command.as_str()) {
        line.extend([
            "--stats".into(),
            folder.join(RUN_STATS).display().to_string(),
        ]);
    }
    Ok(line)
}

/// The command's own statistics, folded into `stats.json` and removed.
const RUN_STATS: &str = ".run-stats.json";
const STATS: &str = "stats.json";

/// Identifies a job's arguments (the folder is left out: results may move).
fn spec_hash(job: &Job) -> String {
    let text = format!(
        "{}\0{}\0{}",
        env!("CARGO_PKG_VERSION"),
        job.arguments.join("\0"),
        job.outputs.join("\0")
    );
    format!("{:016x}", xxhash_rust::xxh3::xxh3_64(text.as_bytes()))
}

/// Whether the folder holds this job's complete results from an earlier run.
fn complete(job: &Job, folder: &Path) -> bool {
    let Ok(text) = std::fs::read_to_string(folder.join(STATS)) else {
        return false;
    };
    let Ok(stats) = serde_json::from_str::<serde_json::Value>(&text) else {
        return false;
    };
    if stats["spec"] != json!(spec_hash(job)) {
        return false;
    }
    job.written().into_iter().all(|o| {
        let recorded = stats["outputs"]
            .as_array()
            .and_then(|list| list.iter().find(|e| e["file"] == json!(o)))
            .and_then(|e| e["bytes"].as_u64());
        let actual = std::fs::metadata(folder.join(o)).map(|m| m.len()).ok();
        recorded.is_some() && recorded == actual
    })
}

fn run_job(job: &Job, folder: &Path, memory_limit: u64) -> Result<(), Failure> {
    std::fs::create_dir_all(folder)
        .map_err(|e| Failure::Input(format!("{}: cannot create ({e})", folder.display())))?;
    // No stale record may vouch for outputs this run is about to replace.
    match std::fs::remove_file(folder.join(STATS)) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(Failure::Input(format!(
                "{}: cannot remove ({e})",
                folder.join(STATS).display()
            )))
        }
        _ => {}
    }
    // What an interrupted earlier run left: temporaries that never became outputs.
    if let Ok(entries) = std::fs::read_dir(folder) {
        for entry in entries.flatten() {
            if entry
                .file_name()
                .to_string_lossy()
                .starts_with(".detp-partial-")
            {
                let _ = std::fs::remove_file(entry.path());
            }
        }
    }
    let line = command_line(job, folder).map_err(Failure::Input)?;
    let cli = Cli::try_parse_from(&line).map_err(|e| {
        let text = e.render().to_string();
        Failure::Input(
            text.lines()
                .find(|l| !l.trim().is_empty())
                .unwrap_or("invalid arguments")
                .trim_start_matches("error: ")
                .to_string(),
        )
    })?;
    if cli.threads.is_some()
        || cli.max_memory.is_some()
        || matches!(cli.command, Command::Batch { .. })
    {
        return Err(Failure::Input(
            "threads, max-memory and batch belong to detp batch itself".into(),
        ));
    }
    let start = Instant::now();
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        execute(cli.command, memory_limit, &line)
    }))
    .unwrap_or_else(|_| Err(Failure::Internal("the job panicked".into())));
    outcome?;
    let seconds = start.elapsed().as_secs_f64();
    let run_stats = std::fs::read_to_string(folder.join(RUN_STATS))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    let _ = std::fs::remove_file(folder.join(RUN_STATS));
    let mut outputs = Vec::new();
    for o in job.written() {
        let bytes = std::fs::metadata(folder.join(o))
            .map_err(|e| {
                Failure::Internal(format!("{}: not written ({e})", folder.join(o).display()))
            })?
            .len();
        outputs.push(json!({"file": o, "bytes": bytes}));
    }
    let stats = json!({
        "job": job.name,
        "command": job.command,
        "arguments": line,
        "spec": spec_hash(job),
        "seconds": seconds,
        "outputs": outputs,
        "run": run_stats,
    });
    let text = serde_json::to_string_pretty(&stats).expect("JSON of plain values");
    detp::atomic::write_bytes(&folder.join(STATS), text.as_bytes()).map_err(|e| {
        Failure::Input(format!(
            "{}: cannot write ({e})",
            folder.join(STATS).display()
        ))
    })
}

pub fn run(file: &Path, results: Option<&Path>, memory_limit: u64) -> Result<(), Failure> {
    let text =
        std::fs::read_to_string(file).map_err(|e| problem(file, format!("cannot read ({e})")))?;
    let table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| problem(file, e.to_string().trim_end()))?;
    let jobs = read_jobs(file, &table)?;
    let results: PathBuf = match (results, table.get("results")) {
        (Some(dir), _) => dir.to_path_buf(),
        (None, Some(toml::Value::String(dir))) => file.parent().unwrap_or(Path::new("")).join(dir),
        (None, Some(_)) => return Err(problem(file, "'results' must be a folder name")),
        (None, None) => {
            let stem = file.file_stem().unwrap_or_default().to_string_lossy();
            file.with_file_name(format!("{stem}-results"))
        }
    };

    // Every bar from here on joins the overall one's display.
    progress::shared();
    let overall = progress::styled(
        jobs.len() as u64,
        "jobs [{bar:40}] {pos}/{len} {msg} (elapsed {elapsed})",
    );
    let mut outcomes = Vec::new();
    for job in &jobs {
        overall.set_message(job.name.clone());
        let folder = results.join(&job.name);
        let outcome = if complete(job, &folder) {
            Outcome::Skipped
        } else {
            println!("job {}: {}", job.name, job.arguments[1..].join(" "));
            let start = Instant::now();
            match run_job(job, &folder, memory_limit) {
                Ok(()) => Outcome::Done {
                    seconds: start.elapsed().as_secs_f64(),
                },
                Err(Failure::Input(m) | Failure::Internal(m)) => {
                    eprintln!("detp: job {} failed: {m}", job.name);
                    Outcome::Failed {
                        seconds: start.elapsed().as_secs_f64(),
                        message: m,
                    }
                }
            }
        };
        outcomes.push(outcome);
        overall.inc(1);
    }
    overall.finish_and_clear();

    let mut table_text =
        String::from("| job | status | seconds | outputs |\n| --- | --- | ---: | --- |\n");
    for (job, outcome) in jobs.iter().zip(&outcomes) {
        let (status, seconds) = match outcome {
            Outcome::Done { seconds } => ("done".to_string(), format!("{seconds:.2}")),
            Outcome::Skipped => ("skipped (complete)".to_string(), "-".to_string()),
            Outcome::Failed { seconds, message } => {
                (format!("FAILED: {message}"), format!("{seconds:.2}"))
            }
        };
        let _ = writeln!(
            table_text,
            "| {} | {status} | {seconds} | {} |",
            job.name,
            job.outputs.join(", ")
        );
    }
    let failed = outcomes
        .iter()
        .filter(|o| matches!(o, Outcome::Failed { .. }))
        .count();
    let skipped = outcomes
        .iter()
        .filter(|o| matches!(o, Outcome::Skipped))
        .count();
    println!("\n{table_text}");
    println!(
        "{} jobs: {} done, {skipped} skipped as complete, {failed} failed; results in {}",
        jobs.len(),
        jobs.len() - skipped - failed,
        results.display()
    );
    if results.is_dir() {
        let _ = detp::atomic::write_bytes(&results.join("summary.md"), table_text.as_bytes());
    }
    if failed > 0 {
        return Err(Failure::Input(format!(
            "{failed} of {} jobs failed (see above)",
            jobs.len()
        )));
    }
    Ok(())
}
