//! What an I-24 import read, kept and skipped ([`ImportSummary`]).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;

/// What the import read, kept and skipped.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ImportSummary {
    pub bytes_read: u64,
    /// Array elements seen.
    pub trajectories_read: usize,
    /// Trajectories that became tracks.
    pub trajectories_imported: usize,
    /// Skipped trajectories by reason.
    pub skipped: BTreeMap<String, usize>,
    /// The first few skips with the element index and id, for the user to look at.
    pub skip_examples: Vec<String>,
    pub samples_read: usize,
    /// Samples dropped because a value was null / not finite.
    pub samples_non_finite: usize,
    /// Samples dropped because their timestamp did not increase.
    pub samples_out_of_order: usize,
    /// Trajectories whose missing direction was taken from their motion.
    pub direction_inferred: usize,
    /// Trajectories without a usable size that got `default_size_ft`.
    pub default_size: usize,
    /// 10 Hz states written (valid and invalid).
    pub states: usize,
    /// Of these, steps left invalid because they fall in a gap longer than `max_gap_s`.
    pub states_in_gaps: usize,
    /// Tracks per direction name (`eb`, `wb`).
    pub tracks_by_direction: BTreeMap<String, usize>,
    /// Lane count found per direction.
    pub lanes_by_direction: BTreeMap<String, usize>,
}

impl ImportSummary {
    pub(super) fn skip(&mut self, element: usize, id: &str, reason: &str) {
        *self.skipped.entry(reason.to_string()).or_default() += 1;
        if self.skip_examples.len() < 20 {
            self.skip_examples
                .push(format!("trajectory #{element} (id {id}): {reason}"));
        }
    }

    /// Total skipped trajectories.
    pub fn skipped_total(&self) -> usize {
        self.skipped.values().sum()
    }

    /// Adds another file's summary to this one.
    pub fn merge(&mut self, o: &ImportSummary) {
        self.bytes_read += o.bytes_read;
        self.trajectories_read += o.trajectories_read;
        self.trajectories_imported += o.trajectories_imported;
        for (k, v) in &o.skipped {
            *self.skipped.entry(k.clone()).or_default() += v;
        }
        for e in &o.skip_examples {
            if self.skip_examples.len() < 20 {
                self.skip_examples.push(e.clone());
            }
        }
        self.samples_read += o.samples_read;
        self.samples_non_finite += o.samples_non_finite;
        self.samples_out_of_order += o.samples_out_of_order;
        self.direction_inferred += o.direction_inferred;
        self.default_size += o.default_size;
        self.states += o.states;
        self.states_in_gaps += o.states_in_gaps;
        for (k, v) in &o.tracks_by_direction {
            *self.tracks_by_direction.entry(k.clone()).or_default() += v;
        }
        for (k, v) in &o.lanes_by_direction {
            self.lanes_by_direction.insert(k.clone(), *v);
        }
    }
}

impl fmt::Display for ImportSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "  bytes read              {}", self.bytes_read)?;
        writeln!(f, "  trajectories read       {}", self.trajectories_read)?;
        writeln!(
            f,
            "  imported                {}",
            self.trajectories_imported
        )?;
        writeln!(f, "  skipped                 {}", self.skipped_total())?;
        for (k, v) in &self.skipped {
            writeln!(f, "    {k:<36} {v}")?;
        }
        writeln!(f, "  samples read            {}", self.samples_read)?;
        writeln!(f, "  samples non-finite      {}", self.samples_non_finite)?;
        writeln!(f, "  samples out of order    {}", self.samples_out_of_order)?;
        writeln!(f, "  direction inferred      {}", self.direction_inferred)?;
        writeln!(f, "  default size            {}", self.default_size)?;
        writeln!(
            f,
            "  10 Hz states            {} ({} invalid in gaps)",
            self.states, self.states_in_gaps
        )?;
        for (d, n) in &self.tracks_by_direction {
            let lanes = self.lanes_by_direction.get(d).copied().unwrap_or(0);
            writeln!(f, "  direction {d}            {n} tracks, {lanes} lanes")?;
        }
        Ok(())
    }
}
