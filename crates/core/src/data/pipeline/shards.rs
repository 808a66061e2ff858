//! Scenarios written as TFRecord shards named by split.

use super::Split;
use crate::error::{Error, Result};
use crate::scenario::Scenario;
use std::path::{Path, PathBuf};

/// Writes `scenarios` as `{split}.tfrecord-{i:05}-of-{n:05}` files of at most `per_shard`
/// scenarios in `dir` (created if missing); no files when there are no scenarios.
pub fn write_shards(
    dir: &Path,
    split: Split,
    scenarios: &[Scenario],
    per_shard: usize,
) -> Result<Vec<PathBuf>> {
    if scenarios.is_empty() {
        return Ok(Vec::new());
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let per = per_shard.max(1);
    let n = scenarios.len().div_ceil(per);
    let mut paths = Vec::with_capacity(n);
    for (i, chunk) in scenarios.chunks(per).enumerate() {
        let path = dir.join(format!("{}.tfrecord-{i:05}-of-{n:05}", split.name()));
        crate::io::write_scenarios(&path, chunk)?;
        paths.push(path);
    }
    Ok(paths)
}
