//! Files that appear whole or not at all: written to a temporary file beside the target,
//! synced, then renamed into place, so an interrupted run never leaves a file that looks
//! complete. Knows nothing of what the bytes mean.

use std::fs::File;
use std::io::Write;
use std::path::Path;

/// Creates a temporary file beside `path`, lets `fill` write it, then renames it to `path`
/// with ordinary permissions (0644 on Unix, as a plain create would under the usual umask).
///
/// A `path` that is a device or a pipe (`--out /dev/null`, a FIFO another program reads) is
/// written in place: renaming over it would replace the device with a regular file.
pub fn write_file(
    path: &Path,
    fill: impl FnOnce(&mut File) -> std::io::Result<()>,
) -> std::io::Result<()> {
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir()) {
        let mut special = std::fs::OpenOptions::new().write(true).open(path)?;
        return fill(&mut special);
    }
    let folder = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    // A recognisable name, so that what an interrupted run leaves is plainly not output.
    let mut temp = tempfile::Builder::new()
        .prefix(".detp-partial-")
        .tempfile_in(folder)?;
    fill(temp.as_file_mut())?;
    temp.as_file().sync_all()?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        temp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    temp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

/// [`write_file`] with the whole content in memory.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_file(path, |f| f.write_all(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(unix)]
    #[test]
    fn a_pipe_is_written_in_place_and_stays_a_pipe() {
        use std::os::unix::fs::FileTypeExt;
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("out.fifo");
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(made.success());
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || std::fs::read(fifo).unwrap())
        };
        write_bytes(&fifo, b"segments").unwrap();
        // Checked before joining: a pipe renamed over would leave the reader waiting.
        assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
        assert_eq!(reader.join().unwrap(), b"segments");
    }

    #[test]
    fn a_regular_file_is_replaced_whole() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.csv");
        std::fs::write(&path, b"old contents, longer").unwrap();
        write_bytes(&path, b"new").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
        let leftovers = std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(leftovers, 1, "no temporary file left beside the output");
    }
}
