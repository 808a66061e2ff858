//! Helpers shared by the end-to-end tests: locating the fixtures in `../shared/data`.

/// Path of a fixture under `../shared/data` (or `$STOPGO_SHARED/data`): `None` with a notice
/// when missing outside CI, a panic with `CI=true`. The locator lives in stopgo-core so that
/// its own unit tests use it too.
pub use stopgo_core::fixture::fixture;
