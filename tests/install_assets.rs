//! What the Debian package installs beside the binary, checked against the command line
//! itself: a man page per command documenting every flag its `--help` lists, shell
//! completions that offer every command, and a `--version` naming the Embree it runs on.

use std::path::Path;
use std::process::{Command, Output};

fn detp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_detp"))
        .args(args)
        .output()
        .expect("detp runs")
}

fn stdout(args: &[&str]) -> String {
    let out = detp(args);
    assert!(
        out.status.success(),
        "detp {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("UTF-8 output")
}

/// The subcommands `detp [PATH…] --help` lists under "Commands:", without `help`.
fn subcommands(path: &[&str]) -> Vec<String> {
    let mut args = path.to_vec();
    args.push("--help");
    stdout(&args)
        .lines()
        .skip_while(|l| *l != "Commands:")
        .skip(1)
        .take_while(|l| !l.trim().is_empty())
        .filter_map(|l| l.split_whitespace().next())
        .filter(|name| *name != "help")
        .map(str::to_string)
        .collect()
}

/// Every command path a user can run: `[irradiance]`, `[scene, tree]`, …
fn command_paths() -> Vec<Vec<String>> {
    let mut paths = Vec::new();
    for top in subcommands(&[]) {
        let nested = subcommands(&[top.as_str()]);
        paths.push(vec![top.clone()]);
        for sub in nested {
            paths.push(vec![top.clone(), sub]);
        }
    }
    paths
}

/// The long flags (`--photons`) that `--help` lists for a command.
fn long_flags(path: &[String]) -> Vec<String> {
    let mut args: Vec<&str> = path.iter().map(String::as_str).collect();
    args.push("--help");
    stdout(&args)
        .lines()
        .filter(|l| l.trim_start().starts_with('-'))
        .filter_map(|l| {
            l.split([' ', ','])
                .find(|w| w.starts_with("--"))
                .map(|w| w.split('=').next().unwrap_or(w).to_string())
        })
        .collect()
}

#[test]
fn the_command_line_has_commands_to_check() {
    let paths = command_paths();
    for expected in [
        ["irradiance"].as_slice(),
        &["scene", "tree"],
        &["bench", "trace"],
    ] {
        assert!(
            paths.iter().any(|p| p == expected),
            "{expected:?} missing from {paths:?}"
        );
    }
}

#[test]
fn completions_offer_every_command_in_each_shell() {
    let bash = stdout(&["completions", "bash"]);
    let zsh = stdout(&["completions", "zsh"]);
    let fish = stdout(&["completions", "fish"]);
    for path in command_paths() {
        let name = path.last().expect("non-empty path");
        let parent = if path.len() == 1 {
            "detp".to_string()
        } else {
            format!("detp__subcmd__{}", path[0])
        };
        // bash: the case arm that moves from the parent command into this one.
        assert!(
            bash.contains(&format!("{parent},{name})")),
            "bash completion lacks {path:?}"
        );
        // zsh: the command with its description; fish: `-a NAME` under its parent.
        assert!(
            zsh.contains(&format!("'{name}:")),
            "zsh completion lacks {path:?}"
        );
        assert!(
            fish.contains(&format!("-a \"{name}\"")),
            "fish completion lacks {path:?}"
        );
    }
}

#[test]
fn a_man_page_per_command_documents_each_of_its_flags() {
    let dir = tempfile::tempdir().expect("temp dir");
    stdout(&[
        "generate-assets",
        "--out",
        dir.path().to_str().expect("UTF-8 path"),
    ]);
    let man = dir.path().join("man");
    let mut expected = Vec::new();
    let mut paths = vec![Vec::new()];
    paths.extend(command_paths());
    for path in paths {
        let page_name = match path.is_empty() {
            true => "detp.1".to_string(),
            false => format!("detp-{}.1", path.join("-")),
        };
        let page = std::fs::read_to_string(man.join(&page_name))
            .unwrap_or_else(|e| panic!("{page_name}: {e}"));
        // roff writes a hyphen as `\-`.
        let text = page.replace("\\-", "-");
        assert!(text.contains(".SH NAME"), "{page_name} has no NAME section");
        for flag in long_flags(&path) {
            assert!(text.contains(&flag), "{page_name} lacks {flag}");
        }
        expected.push(page_name);
    }
    let mut written: Vec<String> = std::fs::read_dir(&man)
        .expect("man folder")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    written.sort();
    expected.sort();
    assert_eq!(written, expected, "one page per command, nothing else");
    for script in ["detp.bash", "_detp", "detp.fish"] {
        let text = std::fs::read_to_string(dir.path().join("completions").join(script))
            .unwrap_or_else(|e| panic!("{script}: {e}"));
        assert!(
            text.contains("irradiance"),
            "{script} does not complete commands"
        );
    }
}

#[test]
fn generate_assets_into_an_impossible_folder_is_refused() {
    let file = tempfile::NamedTempFile::new().expect("temp file");
    let below_a_file = file.path().join("assets");
    let out = detp(&[
        "generate-assets",
        "--out",
        below_a_file.to_str().expect("UTF-8"),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let message = String::from_utf8_lossy(&out.stderr);
    assert!(
        message.contains(&below_a_file.display().to_string()),
        "message names the folder: {message}"
    );
    assert!(!message.contains("panicked"), "{message}");
}

/// The version the installed Embree headers declare (`RTC_VERSION_STRING`), which Debian
/// ships in the same source package as the library.
fn installed_embree_version() -> Option<String> {
    [
        "/usr/include/embree4/rtcore_config.h",
        "/usr/include/embree3/rtcore_config.h",
    ]
    .iter()
    .filter_map(|p| std::fs::read_to_string(Path::new(p)).ok())
    .find_map(|header| {
        header.lines().find_map(|l| {
            l.strip_prefix("#define RTC_VERSION_STRING \"")
                .and_then(|rest| rest.strip_suffix('"'))
                .map(str::to_string)
        })
    })
}

#[test]
fn version_names_the_linked_embree_its_simd_width_and_the_bindings() {
    let text = stdout(&["--version"]);
    assert!(
        text.starts_with(&format!("detp {}\n", env!("CARGO_PKG_VERSION"))),
        "{text}"
    );
    let embree = installed_embree_version().expect("Embree headers are installed for the build");
    assert!(
        text.contains(&format!("Embree {embree} (linked library)")),
        "{text}"
    );
    assert!(
        text.contains(&format!(
            "bindings generated from the Embree {embree} headers"
        )),
        "{text}"
    );
    let width: u32 = text
        .split_whitespace()
        .find_map(|w| w.strip_suffix("-wide"))
        .and_then(|w| w.parse().ok())
        .unwrap_or_else(|| panic!("no SIMD width in {text}"));
    assert!([4, 8, 16].contains(&width), "{text}");
}
