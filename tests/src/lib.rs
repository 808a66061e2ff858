//! Helpers shared by the end-to-end tests: locating the fixtures in `../shared/data`.

use std::path::PathBuf;

/// The workspace root (parent of this crate's directory).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests crate lives inside the workspace")
        .to_path_buf()
}

/// Path of a fixture under `../shared/data` (or `$STOPGO_SHARED/data`).
///
/// Returns `None` when it is missing outside CI (the caller skips with a notice); with
/// `CI=true` a missing fixture panics, so CI can never pass by skipping.
pub fn fixture(rel: &str) -> Option<PathBuf> {
    let shared = std::env::var_os("STOPGO_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("../shared"));
    let p = shared.join("data").join(rel);
    if p.exists() {
        return Some(p);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!(
            "fixture {} is missing (CI=true makes this a failure)",
            p.display()
        );
    }
    eprintln!("notice: fixture {} missing, skipping", p.display());
    None
}
