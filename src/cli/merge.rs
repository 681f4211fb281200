//! `detp merge`: the parts of a sharded run, checked to be one job's complete set, handed
//! to the job's own command (recorded in every part), which then writes its outputs from
//! them through the same writers as the one-machine run. Nothing is written before the
//! whole set has been read and checked.

use super::irradiance::Merged;
use super::{execute_sharded, progress, Cli, Command, Failure};
use clap::Parser;
use detp::estimate::clip_file::{read_clip_file, CLIP_FILE_MAGIC};
use detp::estimate::partial::{open_partial_file, OpenPartialFile};
use std::collections::HashMap;
use std::path::PathBuf;

pub struct MergeArgs {
    pub parts: Vec<PathBuf>,
    pub out: Vec<PathBuf>,
    pub stats: Option<PathBuf>,
    pub preview: Option<PathBuf>,
    pub check: bool,
}

/// `argv` without the flags `names` (each `--name value` or `--name=value`).
fn without(argv: &[String], names: &[&str]) -> Vec<String> {
    let mut out = Vec::new();
    let mut skip_value = false;
    for arg in argv {
        if std::mem::take(&mut skip_value) {
            continue;
        }
        let named = names.iter().find(|n| {
            arg.strip_prefix("--")
                .is_some_and(|rest| rest == **n || rest.starts_with(&format!("{n}=")))
        });
        match named {
            Some(n) => skip_value = arg.len() == n.len() + 2,
            None => out.push(arg.clone()),
        }
    }
    out
}

/// The job's command line as a shard records it: without what is the shard's own
/// (`--shard`, `--partial`, `--clip-share`, `--clipped`, `--stats`) or changes no result (`--threads`, `--max-memory`,
/// `--bvh-quality`).
pub fn job_command(argv: &[String]) -> Vec<String> {
    without(
        argv,
        &[
            "shard",
            "partial",
            "clip-share",
            "clipped",
            "stats",
            "threads",
            "max-memory",
            "bvh-quality",
        ],
    )
}

fn read_all(paths: &[PathBuf]) -> Vec<(PathBuf, Result<OpenPartialFile, String>)> {
    let bar = progress::bar(paths.len() as u64, "parts");
    bar.set_prefix("reading parts");
    let files = paths
        .iter()
        .map(|p| {
            let file = open_partial_file(p).map_err(|e| e.to_string());
            bar.inc(1);
            (p.clone(), file)
        })
        .collect();
    bar.finish_and_clear();
    files
}

/// The parts, refused unless they are one job's shards 0 … N−1, each once.
fn complete_set(
    files: Vec<(PathBuf, OpenPartialFile)>,
) -> Result<Vec<(PathBuf, OpenPartialFile)>, Failure> {
    // The job is the one most parts belong to (the first file's on a tie, else the
    // larger key, so that the message never depends on hashing order).
    let mut votes: HashMap<(u64, u32, usize), usize> = HashMap::new();
    for (_, f) in &files {
        *votes
            .entry((f.file.digest, f.file.part.shard.count, f.file.part.batches))
            .or_default() += 1;
    }
    let first = &files[0].1;
    let job = votes
        .iter()
        .max_by_key(|(key, n)| {
            (
                **n,
                **key
                    == (
                        first.file.digest,
                        first.file.part.shard.count,
                        first.file.part.batches,
                    ),
                **key,
            )
        })
        .map(|(key, _)| *key)
        .expect("at least one part");
    for (path, f) in &files {
        if (f.file.digest, f.file.part.shard.count, f.file.part.batches) != job {
            return Err(Failure::Input(format!(
                "{}: a part of another job (shard {} of job {:016x}; the others are of {} shards of job {:016x}); nothing written",
                path.display(),
                f.file.part.shard,
                f.file.digest,
                job.1,
                job.0
            )));
        }
    }
    let count = job.1;
    let mut by_index: Vec<Option<&PathBuf>> = vec![None; count as usize];
    for (path, f) in &files {
        let slot = &mut by_index[f.file.part.shard.index as usize];
        if let Some(other) = slot {
            return Err(Failure::Input(format!(
                "{} and {} are both shard {}; give each shard once; nothing written",
                other.display(),
                path.display(),
                f.file.part.shard
            )));
        }
        *slot = Some(path);
    }
    let missing: Vec<String> = by_index
        .iter()
        .enumerate()
        .filter(|(_, p)| p.is_none())
        .map(|(i, _)| format!("{i}/{count}"))
        .collect();
    if !missing.is_empty() {
        return Err(Failure::Input(format!(
            "shard {} of job {:016x} missing (given: {}); nothing written",
            missing.join(", "),
            job.0,
            files
                .iter()
                .map(|(p, _)| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let mut files = files;
    files.sort_by_key(|(_, f)| f.file.part.shard.index);
    Ok(files)
}

/// The job's command with the merge's own outputs in place of the recorded ones.
fn merge_command(recorded: &[String], args: &MergeArgs) -> Vec<String> {
    let mut line = recorded.to_vec();
    if !args.out.is_empty() {
        line = without(&line, &["out"]);
        for o in &args.out {
            line.extend(["--out".into(), o.display().to_string()]);
        }
    }
    if let Some(p) = &args.preview {
        line = without(&line, &["preview"]);
        line.extend(["--preview".into(), p.display().to_string()]);
    }
    if let Some(s) = &args.stats {
        line.extend(["--stats".into(), s.display().to_string()]);
    }
    line
}

/// Whether `path` begins as a clip stage's file does.
fn is_clip_file(path: &std::path::Path) -> bool {
    use std::io::Read;
    let mut magic = [0u8; 8];
    std::fs::File::open(path).is_ok_and(|mut f| f.read_exact(&mut magic).is_ok())
        && &magic == CLIP_FILE_MAGIC
}

pub fn run(args: &MergeArgs, memory_limit: u64) -> Result<(), Failure> {
    let read = read_all(&args.parts);
    if args.check {
        let mut damaged = 0;
        for (path, file) in &read {
            match file {
                Ok(f) => println!(
                    "{}: shard {} of job {:016x}, batches {}, {} points, traced by {}: ok",
                    path.display(),
                    f.file.part.shard,
                    f.file.digest,
                    f.held
                        .iter()
                        .map(|b| b.to_string())
                        .collect::<Vec<_>>()
                        .join(","),
                    f.file.part.points,
                    f.file.part.kernels
                ),
                Err(_) if is_clip_file(path) => match read_clip_file(path) {
                    Ok(c) => println!(
                        "{}: clip share {}/{} of job {:016x}, {}: ok",
                        path.display(),
                        c.shard.0,
                        c.shard.1,
                        c.digest,
                        c.share
                            .map_or("the run clips no discs".to_string(), |s| format!(
                                "{} of {} discs in {} sectors",
                                s.free_squared.len() / s.sectors as usize,
                                s.discs,
                                s.sectors
                            ))
                    ),
                    Err(e) => {
                        damaged += 1;
                        println!("{e}");
                    }
                },
                Err(e) => {
                    damaged += 1;
                    println!("{e}");
                }
            }
        }
        return match damaged {
            0 => Ok(()),
            n => Err(Failure::Input(format!(
                "{n} of {} parts damaged",
                read.len()
            ))),
        };
    }
    let mut files = Vec::new();
    for (path, file) in read {
        files.push((
            path,
            file.map_err(|e| Failure::Input(format!("{e}; nothing written")))?,
        ));
    }
    let files = complete_set(files)?;
    let kernels: std::collections::BTreeSet<&str> = files
        .iter()
        .map(|(_, f)| f.file.part.kernels.as_str())
        .collect();
    if kernels.len() > 1 {
        println!(
            "the parts were traced by different Embree kernels ({}): detp computes every hit in its own arithmetic, so they agree but where a ray meets an edge shared by two triangles within rounding (about one photon in 10⁵ to 10⁶; docs/cluster-runs.md)",
            kernels.into_iter().collect::<Vec<_>>().join("; ")
        );
    }
    let line = merge_command(&files[0].1.file.command, args);
    let cli = Cli::try_parse_from(&line).map_err(|e| {
        Failure::Input(format!(
            "{}: the command it records does not parse ({})",
            files[0].0.display(),
            e.render().to_string().lines().next().unwrap_or("invalid")
        ))
    })?;
    if !matches!(cli.command, Command::Irradiance(_) | Command::Render(_)) {
        return Err(Failure::Input(format!(
            "{}: records a command other than irradiance or render",
            files[0].0.display()
        )));
    }
    execute_sharded(
        cli.command,
        memory_limit,
        &line,
        Some(Merged { parts: files }),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recorded_commands_drop_the_shards_own_flags_in_both_spellings() {
        let argv: Vec<String> = [
            "detp",
            "--threads",
            "2",
            "irradiance",
            "s.gltf",
            "--shard=1/4",
            "--partial",
            "p",
            "--out",
            "a.csv",
            "--stats",
            "x.json",
            "--bvh-quality=high",
            "--photons",
            "1e5",
        ]
        .map(String::from)
        .to_vec();
        assert_eq!(
            job_command(&argv),
            [
                "detp",
                "irradiance",
                "s.gltf",
                "--out",
                "a.csv",
                "--photons",
                "1e5"
            ]
        );
    }
}
