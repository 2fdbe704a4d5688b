//! Files the learner writes into a run dir (`config.toml`, `summary.json`, `eval.json`,
//! `inspect.json`, `progress.csv`, `eval.csv`), written so that a crash, a full disk or a planted link loses
//! nothing: the new content goes to `NAME.tmp` (created afresh, never through a link), is
//! fsynced, and is renamed over `NAME` (a rename replaces a link at `NAME` instead of writing
//! through it); the directory is fsynced so the rename survives a power cut. A reader sees the
//! old file or the new one, never half of either.
use anyhow::{Context, Result};
use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

/// Replaces `path` with `bytes` as the module docs say.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = aside(path);
    match fs::remove_file(&tmp) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(e).with_context(|| format!("cannot remove {}", tmp.display()));
        }
        _ => {}
    }
    let mut file = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .with_context(|| format!("cannot create {}", tmp.display()))?;
    file.write_all(bytes)
        .and_then(|()| file.sync_all())
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    drop(file);
    fs::rename(&tmp, path).with_context(|| format!("cannot replace {}", path.display()))?;
    sync_path(path.parent().unwrap_or(Path::new(".")))
}

/// `path` opened to append, refusing to follow a link at `path` (`O_NOFOLLOW`).
pub fn append_no_follow(path: &Path) -> Result<File> {
    OpenOptions::new()
        .append(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(path)
        .with_context(|| format!("cannot open {} to append (not following a link there)", path.display()))
}

/// Appends `line` with one write, whole or not at all: a write cut short (a full disk) is
/// truncated away again, so the file never holds part of a row that a later write would run
/// into. The error says whether the cut worked.
pub fn append_whole(file: &mut File, line: &[u8]) -> Result<()> {
    let before = file.metadata().context("cannot stat the file")?.len();
    if let Err(e) = file.write_all(line) {
        let undone = match file.set_len(before) {
            Ok(()) => "nothing of it was kept".to_string(),
            Err(te) => format!("and cutting the partial row off failed too: {te}"),
        };
        return Err(anyhow::Error::new(e).context(undone));
    }
    Ok(())
}

/// fsync of a file or directory (a directory's entry list, so renames in it are durable).
pub fn sync_path(path: &Path) -> Result<()> {
    File::open(path)
        .and_then(|f| f.sync_all())
        .with_context(|| format!("cannot sync {}", path.display()))
}

/// `NAME.tmp` beside `path`.
fn aside(path: &Path) -> PathBuf {
    let mut name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".tmp");
    path.with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::symlink;

    #[test]
    fn a_link_at_the_target_is_replaced_not_written_through() {
        let dir = std::env::temp_dir().join(format!("soap-run-file-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        let outside = dir.join("outside");
        fs::write(&outside, "keep").unwrap();
        let target = dir.join("summary.json");
        symlink(&outside, &target).unwrap();
        // A stale, linked NAME.tmp is removed, not written through either.
        symlink(&outside, dir.join("summary.json.tmp")).unwrap();
        write_atomic(&target, b"{}").unwrap();
        assert_eq!(fs::read_to_string(&outside).unwrap(), "keep");
        assert!(!fs::symlink_metadata(&target).unwrap().file_type().is_symlink());
        assert_eq!(fs::read_to_string(&target).unwrap(), "{}");
        assert!(!dir.join("summary.json.tmp").exists());
        let log = dir.join("progress.csv");
        symlink(&outside, &log).unwrap();
        assert!(append_no_follow(&log).is_err(), "a link at progress.csv is refused");
        fs::remove_dir_all(&dir).unwrap();
    }
}
