//! What an installation of detp ships beside the binary, made from the command-line
//! definitions themselves so that they cannot drift from `--help`: man pages (clap_mangen)
//! and shell completions (clap_complete). Computes nothing and touches no scene.

use super::{command_line, Failure};
use clap_complete::Shell;
use std::io::Write;
use std::path::Path;

/// The shells whose completions the Debian package installs, with the file name each
/// one's completion directory expects.
const PACKAGED_SHELLS: [(Shell, &str); 3] = [
    (Shell::Bash, "detp.bash"),
    (Shell::Zsh, "_detp"),
    (Shell::Fish, "detp.fish"),
];

/// Writes the completion script for `shell` to `out`.
pub fn completions(shell: Shell, out: &mut dyn Write) {
    clap_complete::generate(shell, &mut command_line(), "detp", out);
}

/// Writes `DIR/man/detp.1` and one page per command (`detp-irradiance.1`,
/// `detp-scene-tree.1`, …), and `DIR/completions/` for bash, zsh and fish; each file is
/// written whole or not at all.
pub fn generate(dir: &Path) -> Result<(), Failure> {
    let man_dir = dir.join("man");
    let completion_dir = dir.join("completions");
    for folder in [&man_dir, &completion_dir] {
        std::fs::create_dir_all(folder).map_err(|e| {
            Failure::Input(format!(
                "{}: cannot create the folder ({e})",
                folder.display()
            ))
        })?;
    }
    let write = |path: &Path, bytes: &[u8]| {
        detp::atomic::write_bytes(path, bytes)
            .map_err(|e| Failure::Input(format!("{}: cannot write ({e})", path.display())))
    };

    let mut command = command_line().disable_help_subcommand(true);
    command.build();
    let mut pages = 0;
    let mut pending = vec![command];
    while let Some(command) = pending.pop() {
        pending.extend(
            command
                .get_subcommands()
                .filter(|c| !c.is_hide_set())
                .cloned(),
        );
        let page = clap_mangen::Man::new(command);
        let mut roff = Vec::new();
        page.render(&mut roff)
            .map_err(|e| Failure::Internal(format!("man page rendering: {e}")))?;
        write(&man_dir.join(page.get_filename()), &roff)?;
        pages += 1;
    }
    for (shell, name) in PACKAGED_SHELLS {
        let mut script = Vec::new();
        completions(shell, &mut script);
        write(&completion_dir.join(name), &script)?;
    }
    println!(
        "wrote {pages} man pages to {} and bash, zsh and fish completions to {}",
        man_dir.display(),
        completion_dir.display()
    );
    Ok(())
}
