//! Reading and writing scenario files: TFRecord framing, transparent gzip, typed decoding.

pub mod manifest;
pub mod tfrecord;

pub use tfrecord::{Record, RecordReader, RecordWriter, masked_crc32c};

use crate::error::Error;
use crate::scenario::Scenario;
use crate::submission::Submission;
use flate2::read::MultiGzDecoder;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

pub(crate) const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// Counts bytes pulled from the underlying (possibly compressed) source, for progress bars.
#[derive(Debug, Clone, Default)]
pub struct ByteCounter(Arc<AtomicU64>);

impl ByteCounter {
    /// Bytes read so far.
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// A reader that adds what it reads to a [`ByteCounter`].
pub(crate) struct Counting<R> {
    pub(crate) inner: R,
    pub(crate) counter: ByteCounter,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.counter.0.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
}

/// A boxed byte source.
pub type Source<'a> = Box<dyn Read + Send + 'a>;

/// Opens a TFRecord file, decompressing gzip when the file starts with the gzip magic.
/// The counter reports raw file bytes consumed (compare with the file size for progress).
pub fn open_records(path: &Path) -> Result<(RecordReader<Source<'static>>, ByteCounter), Error> {
    let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
    let mut magic = [0u8; 2];
    let n = file.read(&mut magic).map_err(|e| Error::io(path, e))?;
    file.seek(SeekFrom::Start(0))
        .map_err(|e| Error::io(path, e))?;
    let counter = ByteCounter::default();
    let counted = Counting {
        inner: BufReader::with_capacity(1 << 16, file),
        counter: counter.clone(),
    };
    let src: Source<'static> = if n == 2 && magic == GZIP_MAGIC {
        Box::new(BufReader::new(MultiGzDecoder::new(counted)))
    } else {
        Box::new(counted)
    };
    Ok((RecordReader::new(src, path.display().to_string()), counter))
}

/// A TFRecord reader over in-memory bytes (e.g. a file picked in the browser); gzip is detected.
pub fn records_from_bytes<'a>(name: &str, bytes: &'a [u8]) -> RecordReader<Source<'a>> {
    let src: Source<'a> = if bytes.starts_with(&GZIP_MAGIC) {
        Box::new(MultiGzDecoder::new(bytes))
    } else {
        Box::new(bytes)
    };
    RecordReader::new(src, name)
}

/// A reader that fails once more than `limit` bytes came out of it (a cap on gunzip output).
struct Capped<R> {
    inner: R,
    read: u64,
    limit: u64,
}

impl<R: Read> Read for Capped<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.read += n as u64;
        if self.read > self.limit {
            return Err(std::io::Error::other(format!(
                "decompressed data exceeds the limit of {} MB",
                self.limit >> 20
            )));
        }
        Ok(n)
    }
}

/// [`scenarios_from_bytes`] with caps: at most `max_bytes` of (decompressed) record stream
/// and `max_record` bytes per record, each an error naming the limit when exceeded.
pub fn scenarios_from_bytes_capped<'a>(
    name: &str,
    bytes: &'a [u8],
    max_bytes: u64,
    max_record: u64,
) -> ScenarioReader<Source<'a>> {
    let src: Source<'a> = if bytes.starts_with(&GZIP_MAGIC) {
        Box::new(Capped {
            inner: MultiGzDecoder::new(bytes),
            read: 0,
            limit: max_bytes,
        })
    } else {
        Box::new(Capped {
            inner: bytes,
            read: 0,
            limit: max_bytes,
        })
    };
    ScenarioReader::new(RecordReader::new(src, name).with_max_record_bytes(max_record))
}

/// Reads a submission `.binproto` file (optionally gzip-compressed).
pub fn read_submission(path: &Path) -> Result<Submission, Error> {
    let bytes = read_maybe_gzip(path)?;
    Submission::decode(&bytes).map_err(|f| Error::Decode {
        source_name: path.display().to_string(),
        message: "SimAgentsChallengeSubmission",
        reason: f.to_string(),
    })
}

/// Reads a whole file, gunzipping it if it is gzip-compressed.
pub fn read_maybe_gzip(path: &Path) -> Result<Vec<u8>, Error> {
    let raw = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    if raw.starts_with(&GZIP_MAGIC) {
        let mut out = Vec::new();
        MultiGzDecoder::new(raw.as_slice())
            .read_to_end(&mut out)
            .map_err(|e| Error::io(path, e))?;
        Ok(out)
    } else {
        Ok(raw)
    }
}

/// Decodes each record of a TFRecord stream as a [`Scenario`].
///
/// Framing errors end the stream; a record that frames correctly but does not decode yields an
/// error and reading continues with the next record.
pub struct ScenarioReader<R> {
    records: RecordReader<R>,
}

impl<R: Read> ScenarioReader<R> {
    pub fn new(records: RecordReader<R>) -> Self {
        ScenarioReader { records }
    }

    /// Bytes of the record stream consumed so far.
    pub fn position(&self) -> u64 {
        self.records.position()
    }
}

impl<R: Read> Iterator for ScenarioReader<R> {
    type Item = Result<Scenario, Error>;

    fn next(&mut self) -> Option<Self::Item> {
        let rec = match self.records.next()? {
            Ok(r) => r,
            Err(e) => return Some(Err(e)),
        };
        Some(
            Scenario::decode(&rec.payload).map_err(|fault| Error::Record {
                source_name: self.records.source_name().to_string(),
                record: rec.index,
                offset: rec.offset,
                fault,
            }),
        )
    }
}

/// Opens a scenario TFRecord file (plain or gzip).
pub fn open_scenarios(
    path: &Path,
) -> Result<(ScenarioReader<Source<'static>>, ByteCounter), Error> {
    let (r, c) = open_records(path)?;
    Ok((ScenarioReader::new(r), c))
}

/// Reads every scenario of a file, failing on the first bad record.
pub fn read_scenarios(path: &Path) -> Result<Vec<Scenario>, Error> {
    open_scenarios(path)?.0.collect()
}

/// Decodes every scenario in an in-memory TFRecord (plain or gzip).
pub fn scenarios_from_bytes<'a>(name: &str, bytes: &'a [u8]) -> ScenarioReader<Source<'a>> {
    ScenarioReader::new(records_from_bytes(name, bytes))
}

/// Writes scenarios as a TFRecord file, gzip-compressed when the name ends in `.gz`.
/// The file is written under a temporary name and renamed at the end, so a failure never
/// leaves a half-written file in place of a good one.
pub fn write_scenarios<'a>(
    path: &Path,
    scenarios: impl IntoIterator<Item = &'a Scenario>,
) -> Result<usize, Error> {
    write_records(path, scenarios.into_iter().map(|s| s.encode()))
}

/// Writes already-encoded payloads as a TFRecord file (atomically, gzip for `.gz`).
pub fn write_records(
    path: &Path,
    payloads: impl IntoIterator<Item = Vec<u8>>,
) -> Result<usize, Error> {
    let tmp = temp_path(path);
    let result = (|| -> std::io::Result<usize> {
        let file = BufWriter::new(File::create(&tmp)?);
        let gz = path.extension().is_some_and(|e| e == "gz");
        let sink: Box<dyn Write> = if gz {
            Box::new(flate2::write::GzEncoder::new(
                file,
                flate2::Compression::default(),
            ))
        } else {
            Box::new(file)
        };
        let mut w = RecordWriter::new(sink);
        for p in payloads {
            w.write_record(&p)?;
        }
        let n = w.records();
        let mut sink = w.finish()?;
        sink.flush()?;
        drop(sink);
        Ok(n)
    })();
    match result {
        Ok(n) => {
            std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))?;
            Ok(n)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(Error::io(path, e))
        }
    }
}

/// Writes bytes to `path` atomically (temporary file + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let tmp = temp_path(path);
    if let Err(e) = std::fs::write(&tmp, bytes) {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(&tmp, e));
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// `dir` with `suffix` appended to its last component (`run/model` → `run/model.tmp`).
pub fn sibling(dir: &Path, suffix: &str) -> PathBuf {
    let mut name = dir.file_name().unwrap_or_default().to_os_string();
    name.push(suffix);
    dir.with_file_name(name)
}

/// Writes a folder as a whole: `fill` writes into `DIR.tmp` (emptied first), which then
/// replaces `dir` in one atomic swap where the OS has one (Linux), so a reader or a crash
/// sees the old folder or the new one, never a mix and never none. Elsewhere the previous
/// folder stays as `DIR.old` until the two renames are done. On an error `dir` is untouched
/// and the temporary folder is removed.
pub fn replace_dir<E: From<Error>>(
    dir: &Path,
    fill: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    replace_dir_keeping(dir, |_| true, fill)
}

/// [`replace_dir`] for a folder that holds more than the output: entries of `dir` whose name
/// `is_output` rejects (and that `fill` did not write) are carried into the new folder as
/// hard links before the swap, so only the output is replaced. An OS file lock held on a
/// carried file stays held: it belongs to the file, not to its name.
pub fn replace_dir_keeping<E: From<Error>>(
    dir: &Path,
    is_output: impl Fn(&str) -> bool,
    fill: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    let tmp = sibling(dir, ".tmp");
    let old = sibling(dir, ".old");
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    let filled = fill(&tmp).and_then(|()| {
        if dir.is_dir() {
            link_others(dir, &tmp, &is_output)?;
        }
        Ok(())
    });
    if let Err(e) = filled {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    if dir.exists() && exchange(&tmp, dir).is_ok() {
        // `tmp` now holds the previous folder
        std::fs::remove_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
        return Ok(());
    }
    if dir.exists() {
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(|e| Error::io(&old, e))?;
        }
        std::fs::rename(dir, &old).map_err(|e| Error::io(dir, e))?;
    }
    std::fs::rename(&tmp, dir).map_err(|e| Error::io(&tmp, e))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(|e| Error::io(&old, e))?;
    }
    Ok(())
}

/// Hard-links the entries of `from` that are not output and not in `to` into `to` (folders
/// recursively).
fn link_others(from: &Path, to: &Path, is_output: &dyn Fn(&str) -> bool) -> Result<(), Error> {
    for e in std::fs::read_dir(from).map_err(|e| Error::io(from, e))? {
        let e = e.map_err(|e| Error::io(from, e))?;
        let name = e.file_name();
        let (src, dst) = (e.path(), to.join(&name));
        if is_output(&name.to_string_lossy()) || dst.exists() {
            continue;
        }
        if src.is_dir() {
            std::fs::create_dir_all(&dst).map_err(|e| Error::io(&dst, e))?;
            link_others(&src, &dst, &|_| false)?;
        } else {
            std::fs::hard_link(&src, &dst).map_err(|e| Error::io(&dst, e))?;
        }
    }
    Ok(())
}

/// Swaps two paths in one step (Linux `renameat2(RENAME_EXCHANGE)`).
#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| {
        CString::new(p.as_os_str().as_bytes())
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))
    };
    let (ca, cb) = (c(a)?, c(b)?);
    // SAFETY: both are valid NUL-terminated paths that outlive the call.
    let r = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            ca.as_ptr(),
            libc::AT_FDCWD,
            cb.as_ptr(),
            libc::RENAME_EXCHANGE,
        )
    };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(not(target_os = "linux"))]
fn exchange(_a: &Path, _b: &Path) -> std::io::Result<()> {
    Err(std::io::Error::from(std::io::ErrorKind::Unsupported))
}

fn temp_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".tmp{}", std::process::id()));
    path.with_file_name(name)
}

/// Scenario files named by the user: files as given, directories expanded to the
/// `*.tfrecord*` files inside (sorted by name).
pub fn scenario_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, Error> {
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| Error::io(p, e))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    f.is_file()
                        && f.file_name()
                            .and_then(|n| n.to_str())
                            .is_some_and(|n| n.contains(".tfrecord"))
                })
                .collect();
            found.sort();
            if found.is_empty() {
                return Err(Error::invalid(
                    p.display().to_string(),
                    "directory contains no *.tfrecord files",
                ));
            }
            out.extend(found);
        } else if p.exists() {
            out.push(p.clone());
        } else {
            return Err(Error::io(
                p,
                std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or directory"),
            ));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gunzip_output_and_record_length_are_capped() {
        let payload = vec![7u8; 1 << 20];
        let raw = tfrecord::encode_records([payload.as_slice(), payload.as_slice()]);
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        gz.write_all(&raw).unwrap();
        let gz = gz.finish().unwrap();
        assert!(gz.len() < 100_000, "a small file that inflates to 2 MB");
        let err = |bytes: &[u8], max: u64, rec: u64| {
            scenarios_from_bytes_capped("x.gz", bytes, max, rec)
                .find_map(|r| r.err())
                .map(|e| e.to_string())
        };
        let e = err(&gz, 1 << 20, 1 << 30).expect("over the 1 MB cap");
        assert!(e.contains("exceeds the limit of 1 MB"), "{e}");
        let e = err(&raw, 1 << 30, 1000).expect("record over 1000 bytes");
        assert!(e.contains("exceeds the limit of 1000 bytes"), "{e}");
    }

    #[test]
    fn replace_dir_swaps_whole_folders_and_keeps_the_old_one_on_error() {
        let root = std::env::temp_dir().join(format!("stopgo-replace-{}", std::process::id()));
        let dir = root.join("model");
        let fill = |text: &'static str| {
            move |d: &Path| -> Result<(), Error> {
                std::fs::write(d.join("a"), text).map_err(|e| Error::io(d, e))
            }
        };
        replace_dir(&dir, fill("one")).unwrap();
        replace_dir(&dir, fill("two")).unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("a")).unwrap(), "two");
        let failed = replace_dir(&dir, |d: &Path| -> Result<(), Error> {
            std::fs::write(d.join("a"), "half").map_err(|e| Error::io(d, e))?;
            Err(Error::invalid("fill", "stopped"))
        });
        assert!(failed.is_err());
        assert_eq!(std::fs::read_to_string(dir.join("a")).unwrap(), "two");
        assert!(!sibling(&dir, ".tmp").exists() && !sibling(&dir, ".old").exists());
        std::fs::remove_dir_all(&root).ok();
    }

    #[test]
    fn replace_dir_keeping_replaces_only_the_output_and_a_held_lock_stays_held() {
        let root = std::env::temp_dir().join(format!("stopgo-keeping-{}", std::process::id()));
        let dir = root.join("data");
        std::fs::create_dir_all(dir.join("notes")).unwrap();
        for (f, text) in [
            ("a.tfrecord", "old"),
            ("b.tfrecord", "old"),
            ("notes/x", "mine"),
        ] {
            std::fs::write(dir.join(f), text).unwrap();
        }
        let lock = std::fs::File::create(dir.join("held.lock")).unwrap();
        lock.try_lock().unwrap();
        let is_output = |n: &str| n.ends_with(".tfrecord");
        replace_dir_keeping(&dir, is_output, |d: &Path| -> Result<(), Error> {
            std::fs::write(d.join("a.tfrecord"), "new").map_err(|e| Error::io(d, e))
        })
        .unwrap();
        assert_eq!(
            std::fs::read_to_string(dir.join("a.tfrecord")).unwrap(),
            "new"
        );
        assert!(
            !dir.join("b.tfrecord").exists(),
            "an old output not rewritten is gone"
        );
        assert_eq!(
            std::fs::read_to_string(dir.join("notes/x")).unwrap(),
            "mine"
        );
        let again = std::fs::File::open(dir.join("held.lock")).unwrap();
        assert!(
            matches!(again.try_lock(), Err(std::fs::TryLockError::WouldBlock)),
            "the lock held on the carried file is still held"
        );
        assert!(!sibling(&dir, ".tmp").exists());
        drop(lock);
        std::fs::remove_dir_all(&root).ok();
    }
}
