//! The one locator of the shared test fixtures: `$STOPGO_SHARED/data`, else `../shared/data`
//! beside the workspace. With `CI=true` a missing fixture panics (the test fails) instead of
//! skipping, so CI can never pass by skipping.

use std::path::PathBuf;

/// The shared folder (`$STOPGO_SHARED`, else `../shared` beside the workspace root).
pub fn shared_dir() -> PathBuf {
    std::env::var_os("STOPGO_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"))
}

/// Path of `data/REL` in the shared folder, `None` (with a notice) when it is missing outside
/// CI; a panic naming it with `CI=true`.
pub fn fixture(rel: &str) -> Option<PathBuf> {
    let p = shared_dir().join("data").join(rel);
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
