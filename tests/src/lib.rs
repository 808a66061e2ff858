//! Helpers shared by the end-to-end tests: locating the fixtures in `../shared/data`.

use std::path::PathBuf;

/// The workspace root (parent of this crate's directory).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests crate lives inside the workspace")
        .to_path_buf()
}

/// Path of a fixture under `../shared/data` (or `$STOPGO_SHARED/data`): `None` with a notice
/// when missing outside CI, a panic with `CI=true`. The locator lives in stopgo-core so that
/// its own unit tests use it too.
pub use stopgo_core::fixture::fixture;
