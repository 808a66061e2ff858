//! The one error type of `stopgo-core`. Every message names what the user can fix: the file,
//! the record and byte offset, the scenario or object, the value found and the value expected.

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
