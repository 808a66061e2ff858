//! The one error type of `stopgo-core`. Every message names what the user can fix: the file,
//! the record and byte offset, the scenario or object, the value found and the value expected.

use std::fmt;
use std::path::PathBuf;

/// Result alias used across the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What went wrong with one TFRecord record.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RecordFault {
    #[error("file ends inside the record header ({got} of 12 bytes)")]
    TruncatedHeader { got: usize },
    #[error("file ends inside the payload ({got} of {expected} bytes)")]
    TruncatedPayload { got: u64, expected: u64 },
    #[error("file ends inside the payload checksum ({got} of 4 bytes)")]
    TruncatedFooter { got: usize },
    #[error(
        "length checksum mismatch (stored {stored:#010x}, computed {computed:#010x}): corrupt length field"
    )]
    LengthCrc { stored: u32, computed: u32 },
    #[error(
        "payload checksum mismatch (stored {stored:#010x}, computed {computed:#010x}): corrupt payload"
    )]
    PayloadCrc { stored: u32, computed: u32 },
    #[error("record length {length} bytes exceeds the limit of {limit} bytes")]
    AbsurdLength { length: u64, limit: u64 },
    #[error("payload does not decode as {message}: {reason}")]
    Decode {
        message: &'static str,
        reason: String,
    },
    #[error("payload decodes but is not a valid {message}: {reason}")]
    Invalid {
        message: &'static str,
        reason: String,
    },
    #[error("read failed: {0}")]
    Io(String),
}

/// Errors of `stopgo-core`.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// One record of a TFRecord stream is bad; records before it were fine.
    #[error("{source_name}: record #{record} at byte offset {offset}: {fault}")]
    Record {
        source_name: String,
        record: usize,
        offset: u64,
        fault: RecordFault,
    },
    /// A whole (non-TFRecord) protobuf file does not decode.
    #[error("{source_name}: not a {message}: {reason}")]
    Decode {
        source_name: String,
        message: &'static str,
        reason: String,
    },
    /// A decoded message violates the schema's rules (indices out of range, unknown enums).
    #[error("invalid {what}: {reason}")]
    Invalid { what: String, reason: String },
    /// A JSON input (I-24 MOTION trajectories) is malformed where reading cannot continue.
    #[error("{source_name}: line {line}, column {column} (in trajectory #{element}): {reason}")]
    Json {
        source_name: String,
        line: usize,
        column: usize,
        /// 0-based index of the array element being read.
        element: usize,
        reason: String,
    },
    /// A submission's rollouts break the WOSAC submission rules (every problem listed).
    #[error(transparent)]
    Submission(#[from] SubmissionErrors),
}

impl Error {
    /// Shorthand for [`Error::Invalid`].
    pub fn invalid(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Invalid {
            what: what.into(),
            reason: reason.into(),
        }
    }

    /// Shorthand for [`Error::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}

/// One thing wrong with a submission. `scene` is the joint-scene index.
#[derive(Debug, Clone, PartialEq)]
pub enum SubmissionProblem {
    MissingScenarioId,
    ScenarioIdMismatch {
        expected: String,
        found: String,
    },
    WrongRolloutCount {
        expected: String,
        found: usize,
    },
    WrongStepCount {
        scene: usize,
        object_id: i32,
        field: &'static str,
        expected: usize,
        found: usize,
    },
    NotASimAgent {
        scene: usize,
        object_id: i32,
    },
    MissingAgent {
        scene: usize,
        object_id: i32,
    },
    DuplicateAgent {
        scene: usize,
        object_id: i32,
    },
    NonFinite {
        scene: usize,
        object_id: i32,
        field: &'static str,
        step: usize,
        value: f32,
    },
}

impl fmt::Display for SubmissionProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use SubmissionProblem::*;
        match self {
            MissingScenarioId => write!(f, "scenario_id is not set"),
            ScenarioIdMismatch { expected, found } => {
                write!(f, "scenario_id is {found:?}, the scenario is {expected:?}")
            }
            WrongRolloutCount { expected, found } => {
                write!(f, "{found} joint scenes, expected {expected}")
            }
            WrongStepCount {
                scene,
                object_id,
                field,
                expected,
                found,
            } => write!(
                f,
                "joint scene {scene}, object {object_id}: {field} has {found} steps, expected {expected}"
            ),
            NotASimAgent { scene, object_id } => write!(
                f,
                "joint scene {scene}: object {object_id} is not a sim agent (not valid at the current step)"
            ),
            MissingAgent { scene, object_id } => {
                write!(f, "joint scene {scene}: sim agent {object_id} is missing")
            }
            DuplicateAgent { scene, object_id } => {
                write!(
                    f,
                    "joint scene {scene}: object {object_id} appears more than once"
                )
            }
            NonFinite {
                scene,
                object_id,
                field,
                step,
                value,
            } => write!(
                f,
                "joint scene {scene}, object {object_id}: {field}[{step}] is {value}"
            ),
        }
    }
}

/// Every problem found in one scenario's rollouts.
#[derive(Debug, Clone, PartialEq)]
pub struct SubmissionErrors {
    pub scenario_id: String,
    pub problems: Vec<SubmissionProblem>,
}

impl fmt::Display for SubmissionErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        const SHOWN: usize = 20;
        write!(
            f,
            "rollouts for scenario {:?} break the submission rules ({} problem{}):",
            self.scenario_id,
            self.problems.len(),
            if self.problems.len() == 1 { "" } else { "s" }
        )?;
        for p in self.problems.iter().take(SHOWN) {
            write!(f, "\n  - {p}")?;
        }
        if self.problems.len() > SHOWN {
            write!(f, "\n  ... and {} more", self.problems.len() - SHOWN)?;
        }
        Ok(())
    }
}

impl std::error::Error for SubmissionErrors {}
