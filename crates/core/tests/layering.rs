//! The ground floor holds: no module under `io/`, `noise/`, `scenario/` or `error.rs` imports
//! from the floors above it (`data/`, `metrics/`).

use std::path::{Path, PathBuf};

const GROUND: [&str; 4] = ["io", "noise", "scenario", "error.rs"];
const ABOVE: [&str; 2] = ["data", "metrics"];

fn rust_files(path: &Path, out: &mut Vec<PathBuf>) {
    if path.is_dir() {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(path)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for p in entries {
            rust_files(&p, out);
        }
    } else if path.extension().is_some_and(|e| e == "rs") {
        out.push(path.to_path_buf());
    }
}

/// Paths to an upper floor in one line of code: `crate::data…`, `super::super::metrics…`, or a
/// `crate::{…}` group naming one.
fn upward(line: &str) -> Option<&'static str> {
    let code = line.split("//").next().unwrap_or("");
    ABOVE.into_iter().find(|m| {
        code.contains(&format!("crate::{m}"))
            || code.contains(&format!("super::super::{m}"))
            || (code.contains("crate::{")
                && code
                    .split(|c: char| !c.is_alphanumeric() && c != '_')
                    .any(|w| w == *m))
    })
}

#[test]
fn the_ground_floor_imports_nothing_from_above() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    for g in GROUND {
        rust_files(&src.join(g), &mut files);
    }
    assert!(
        files.len() > 10,
        "found only {} files under {src:?}",
        files.len()
    );
    let mut found = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for (i, line) in text.lines().enumerate() {
            if let Some(m) = upward(line) {
                let rel = f.strip_prefix(&src).unwrap().display();
                found.push(format!("{rel}:{}: imports {m}: {}", i + 1, line.trim()));
            }
        }
    }
    assert!(found.is_empty(), "upward imports:\n{}", found.join("\n"));
}

#[test]
fn the_check_sees_the_forms_it_looks_for() {
    assert_eq!(upward("use crate::data::RawTrack;"), Some("data"));
    assert_eq!(
        upward("x: crate::metrics::SubmissionErrors,"),
        Some("metrics")
    );
    assert_eq!(upward("use crate::{data, io};"), Some("data"));
    assert_eq!(
        upward("use crate::scenario::Track; // not crate::data"),
        None
    );
    assert_eq!(upward("let data = 1;"), None);
}
