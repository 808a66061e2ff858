//! `checksums.json` in a model or checkpoint folder: size and CRC32C of each file, written last
//! and checked on load, so a flipped byte or a half-copied folder is an error naming the file.
//!
//! A folder without the file (saved before checksums existed) still loads, unchecked, after a
//! warning naming it ([`read_or_warn`]): refusing would strand every model and checkpoint saved
//! by earlier versions (a checkpoint gains the file with the next save of a resumed run, a model
//! folder with `stopgo export`). Nothing refuses a missing manifest; a manifest that is there
//! but does not list a file, or lists other bytes, is always an error.

use crate::error::Error;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// File name of the manifest inside the folder.
pub const MANIFEST_FILE: &str = "checksums.json";

/// Size and CRC32C of one file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileSum {
    pub bytes: u64,
    pub crc32c: u32,
}

impl FileSum {
    pub fn of(bytes: &[u8]) -> Self {
        FileSum {
            bytes: bytes.len() as u64,
            crc32c: crc32c::crc32c(bytes),
        }
    }
}

/// Checksums of the files of one folder, by file name.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Manifest {
    pub files: BTreeMap<String, FileSum>,
}

impl Manifest {
    /// Sums `names` as they are now in `dir`.
    pub fn of_files(dir: &Path, names: &[&str]) -> Result<Self, Error> {
        let mut files = BTreeMap::new();
        for n in names {
            let p = dir.join(n);
            let bytes = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
            files.insert(n.to_string(), FileSum::of(&bytes));
        }
        Ok(Manifest { files })
    }

    /// Writes `dir/checksums.json` atomically.
    pub fn write(&self, dir: &Path) -> Result<(), Error> {
        let json = serde_json::to_string_pretty(self)
            .map_err(|e| Error::invalid(MANIFEST_FILE, e.to_string()))?;
        super::write_atomic(&dir.join(MANIFEST_FILE), json.as_bytes())
    }

    /// `dir/checksums.json`, or `None` when the folder has none.
    pub fn read(dir: &Path) -> Result<Option<Self>, Error> {
        // a missing folder is not an old one: say so instead of warning of missing checksums
        if !dir.is_dir() {
            let reason = if dir.exists() {
                "is not a folder"
            } else {
                "no such folder"
            };
            return Err(Error::invalid(dir.display().to_string(), reason));
        }
        let p = dir.join(MANIFEST_FILE);
        match std::fs::read(&p) {
            Ok(b) => serde_json::from_slice(&b)
                .map(Some)
                .map_err(|e| Error::invalid(p.display().to_string(), e.to_string())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(Error::io(&p, e)),
        }
    }

    /// Checks the bytes read from `dir/name` against the manifest.
    pub fn check(&self, dir: &Path, name: &str, bytes: &[u8]) -> Result<(), Error> {
        let path = dir.join(name).display().to_string();
        let Some(want) = self.files.get(name) else {
            return Err(Error::invalid(
                path,
                format!("not listed in {MANIFEST_FILE}"),
            ));
        };
        let got = FileSum::of(bytes);
        if got != *want {
            return Err(Error::invalid(
                path,
                format!(
                    "checksum mismatch ({} bytes, CRC32C {:08x}; {MANIFEST_FILE} says {} bytes, \
                     {:08x}): the file is damaged or was changed after saving",
                    got.bytes, got.crc32c, want.bytes, want.crc32c
                ),
            ));
        }
        Ok(())
    }
}

/// The warning for a folder without checksums (see the module notes).
pub fn missing_warning(dir: &Path) -> String {
    format!(
        "warning: {} has no {MANIFEST_FILE} (saved before checksums existed): its files load \
         unchecked; saving the folder again writes one",
        dir.display()
    )
}

/// [`Manifest::read`], printing [`missing_warning`] on stderr (once per folder and process)
/// when the folder has no manifest.
pub fn read_or_warn(dir: &Path) -> Result<Option<Manifest>, Error> {
    static WARNED: std::sync::Mutex<Vec<std::path::PathBuf>> = std::sync::Mutex::new(Vec::new());
    let m = Manifest::read(dir)?;
    if m.is_none()
        && let Ok(mut w) = WARNED.lock()
        && !w.iter().any(|d| d == dir)
    {
        w.push(dir.to_path_buf());
        eprintln!("{}", missing_warning(dir));
    }
    Ok(m)
}

/// Reads `dir/name`, checked against `manifest` when there is one.
pub fn read_checked(dir: &Path, name: &str, manifest: Option<&Manifest>) -> Result<Vec<u8>, Error> {
    let p = dir.join(name);
    let bytes = std::fs::read(&p).map_err(|e| Error::io(&p, e))?;
    if let Some(m) = manifest {
        m.check(dir, name, &bytes)?;
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flipped_byte_is_an_error_naming_the_file() {
        let d = std::env::temp_dir().join(format!("stopgo-manifest-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("a.bin"), [1u8, 2, 3]).unwrap();
        std::fs::write(d.join("b.json"), b"{}").unwrap();
        assert_eq!(Manifest::read(&d).unwrap(), None);
        assert_eq!(read_or_warn(&d).unwrap(), None);
        let w = missing_warning(&d);
        assert!(
            w.starts_with("warning: ")
                && w.contains(&d.display().to_string())
                && w.contains("checksums.json")
                && w.contains("unchecked"),
            "{w}"
        );
        Manifest::of_files(&d, &["a.bin", "b.json"])
            .unwrap()
            .write(&d)
            .unwrap();
        let m = Manifest::read(&d).unwrap().expect("written");
        assert_eq!(read_checked(&d, "a.bin", Some(&m)).unwrap(), [1, 2, 3]);
        std::fs::write(d.join("a.bin"), [1u8, 2, 4]).unwrap();
        let e = read_checked(&d, "a.bin", Some(&m)).unwrap_err().to_string();
        assert!(
            e.contains("a.bin") && e.contains("checksum mismatch"),
            "{e}"
        );
        let e = read_checked(&d, "b.json", Some(&Manifest::default()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("not listed"), "{e}");
        // a mistyped folder is named as missing, with no warning of old checksums
        let typo = d.join("step-200");
        let e = read_or_warn(&typo).unwrap_err().to_string();
        assert!(
            e.contains("step-200") && e.contains("no such folder"),
            "{e}"
        );
        let e = Manifest::read(&d.join("a.bin")).unwrap_err().to_string();
        assert!(e.contains("not a folder"), "{e}");
        std::fs::remove_dir_all(&d).ok();
    }
}
