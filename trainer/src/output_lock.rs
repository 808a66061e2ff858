//! One writer per output folder. A command that writes a folder (train, demo, sweep, curve,
//! data synth, data import-i24) first takes an exclusive OS lock (`flock`, through std's
//! `File::try_lock`) on `DIR/.stopgo.lock`. The OS drops the lock when the holder exits,
//! however it exits (kill -9 included), so a crash never leaves a stale lock. The file stays
//! behind on purpose: deleting it on exit would let a third process lock a new file while a
//! second still holds the old one. Readers (`eval`, `train --validate`, `curve` on a live run)
//! take no lock.

use anyhow::{Context, Result, bail};
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

/// The lock file's name inside a locked folder.
pub const LOCK_FILE: &str = ".stopgo.lock";

/// A held lock; dropping it (or the process ending) releases it.
#[derive(Debug)]
#[must_use = "the lock is released when dropped"]
pub struct OutputLock {
    _file: File,
}

/// Locks `dir` (created if missing) for `command`, or says who holds it.
pub fn lock_output(dir: &Path, command: &str) -> Result<OutputLock> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(LOCK_FILE);
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .with_context(|| format!("opening the lock file {}", path.display()))?;
    match file.try_lock() {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => {
            let mut holder = String::new();
            let _ = file.read_to_string(&mut holder);
            let holder = holder.trim();
            bail!(
                "{} is being written by another stopgo process ({}): one writer per output \
                 folder; wait for it to end or stop it, or choose another --out",
                dir.display(),
                if holder.is_empty() {
                    "pid not yet recorded"
                } else {
                    holder
                }
            );
        }
        Err(TryLockError::Error(e)) => {
            return Err(e).with_context(|| format!("locking {}", path.display()));
        }
    }
    // who holds it, for the next writer's error; best effort (the lock itself is what counts,
    // and a full disk must fail where the output is written, not here)
    let note = format!("pid {}, stopgo {command}\n", std::process::id());
    let _ = file
        .set_len(0)
        .and_then(|()| file.seek(SeekFrom::Start(0)).map(|_| ()))
        .and_then(|()| file.write_all(note.as_bytes()))
        .and_then(|()| file.flush());
    Ok(OutputLock { _file: file })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// A fresh scratch folder for one test.
    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("stopgo-lock-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_second_writer_is_refused_with_the_folder_and_pid_until_the_first_lets_go() {
        let tmp = scratch("second");
        let dir = tmp.join("run");
        let first = lock_output(&dir, "train").unwrap();
        let err = lock_output(&dir, "demo").unwrap_err().to_string();
        assert!(err.contains(&dir.display().to_string()), "{err}");
        assert!(
            err.contains(&format!("pid {}, stopgo train", std::process::id())),
            "{err}"
        );
        // another folder is free
        let _other = lock_output(&tmp.join("other"), "train").unwrap();
        drop(first);
        let again = lock_output(&dir, "demo").unwrap();
        let note = std::fs::read_to_string(dir.join(LOCK_FILE)).unwrap();
        assert_eq!(note, format!("pid {}, stopgo demo\n", std::process::id()));
        drop(again);
    }

    #[test]
    fn a_folder_that_cannot_be_made_is_a_clear_error() {
        let tmp = scratch("unmakeable");
        let file = tmp.join("plain-file");
        std::fs::write(&file, b"x").unwrap();
        let err = format!("{:#}", lock_output(&file.join("run"), "train").unwrap_err());
        assert!(err.contains("creating"), "{err}");
    }
}
