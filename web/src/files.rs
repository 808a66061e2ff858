//! Decoding the files the page is given: scenario TFRecords and submissions, with size limits
//! and messages that name the file. Hostile files (truncated, bit-flipped, declaring huge
//! lengths, random; tests/e2e/hostile.test.mjs) are errors that say so, never a panic, and a
//! declared length is never allocated beyond what the file can hold.

use stopgo_core::Scenario;
use stopgo_core::error::{Error, RecordFault};

/// Largest scenario file the page accepts, bytes.
pub const MAX_FILE_BYTES: usize = 512 << 20;
/// Most bytes a (gzip) file may inflate to, and the largest record accepted.
pub const MAX_DECOMPRESSED_BYTES: u64 = 1 << 30;
pub const MAX_RECORD_BYTES: u64 = 256 << 20;

/// Decodes a TFRecord file's bytes (plain or gzip) into scenarios; any bad record fails the
/// whole file with a message naming the file, record and offset.
pub fn decode_file(name: &str, bytes: &[u8]) -> Result<Vec<Scenario>, String> {
    if bytes.len() > MAX_FILE_BYTES {
        return Err(format!(
            "{name}: {} MB is larger than the {} MB the page accepts",
            bytes.len() >> 20,
            MAX_FILE_BYTES >> 20
        ));
    }
    let scenarios = stopgo_core::io::scenarios_from_bytes_capped(
        name,
        bytes,
        MAX_DECOMPRESSED_BYTES,
        record_cap(bytes),
    )
    .collect::<Result<Vec<_>, _>>()
    .map_err(|e| explain(e, bytes))?;
    if scenarios.is_empty() {
        return Err(format!(
            "{name}: no scenarios in this file (is it a TFRecord of Waymo Scenario protos?)"
        ));
    }
    Ok(scenarios)
}

/// Rollouts of a submission file: its method name and per-scenario rollouts.
pub fn decode_submission(
    name: &str,
    bytes: &[u8],
) -> Result<(String, Vec<stopgo_core::ScenarioRollouts>), String> {
    use prost::Message;
    if bytes.len() > MAX_FILE_BYTES {
        return Err(format!(
            "{name}: {} MB is larger than the {} MB the page accepts",
            bytes.len() >> 20,
            MAX_FILE_BYTES >> 20
        ));
    }
    let stem = name.split('.').next().unwrap_or(name).to_string();
    let out = if name.contains(".binproto") {
        if bytes.starts_with(&[0x1f, 0x8b]) {
            return Err(format!("{name}: gzip-compressed; gunzip it first"));
        }
        let sub = stopgo_core::Submission::decode(bytes).map_err(|e| match e {
            RecordFault::Decode { reason, .. } => format!(
                "{name}: not a SimAgentsChallengeSubmission .binproto{}: {reason}",
                hint(&reason).map(|h| format!(" ({h})")).unwrap_or_default()
            ),
            e => format!("{name}: {e}"),
        })?;
        let method = sub.meta.unique_method_name.clone().unwrap_or(stem);
        (method, sub.scenario_rollouts)
    } else {
        let mut all = vec![];
        let mut reader = stopgo_core::io::records_from_bytes(name, bytes)
            .with_max_record_bytes(record_cap(bytes));
        while let Some(rec) = reader.next_record() {
            let rec = rec.map_err(|e| explain(e, bytes))?;
            let r =
                stopgo_core::proto::ScenarioRollouts::decode(&rec.payload[..]).map_err(|e| {
                    let e = e.to_string();
                    format!(
                        "{name}: record #{} is not a ScenarioRollouts{}: {e}",
                        rec.index,
                        hint(&e).map(|h| format!(" ({h})")).unwrap_or_default()
                    )
                })?;
            all.push(stopgo_core::ScenarioRollouts::from(r));
        }
        (stem, all)
    };
    if out.1.is_empty() {
        return Err(format!("{name}: the submission holds no scenario rollouts"));
    }
    if let Some(r) = out
        .1
        .iter()
        .find(|r| r.scenario_id.is_empty() || r.joint_scenes.is_empty())
    {
        return Err(format!(
            "{name}: a ScenarioRollouts without {} (is this a submission?)",
            if r.scenario_id.is_empty() {
                "scenario_id"
            } else {
                "joint scenes"
            }
        ));
    }
    Ok(out)
}

fn is_gzip(bytes: &[u8]) -> bool {
    bytes.starts_with(&[0x1f, 0x8b])
}

/// The largest record length to accept in `bytes`: [`MAX_RECORD_BYTES`], and for a plain
/// (not gzip) file no more than the file itself, so that a header declaring a huge length in a
/// small file is refused before any buffer for it is reserved (see [`explain`]).
fn record_cap(bytes: &[u8]) -> u64 {
    if is_gzip(bytes) {
        MAX_RECORD_BYTES
    } else {
        MAX_RECORD_BYTES.min(bytes.len() as u64)
    }
}

/// A plain word for a decoder's low-level reason, where it has one.
fn hint(reason: &str) -> Option<&'static str> {
    const HINTS: [(&str, &str); 5] = [
        (
            "buffer underflow",
            "a length inside runs past the end of the data: the file is truncated or corrupt",
        ),
        ("deflate stream", "the gzip data is truncated or corrupt"),
        ("gzip stream", "the gzip data is truncated or corrupt"),
        ("gzip header", "the gzip data is truncated or corrupt"),
        (
            "deflate decompression",
            "the gzip data is truncated or corrupt",
        ),
    ];
    HINTS
        .iter()
        .find(|(k, _)| reason.contains(k))
        .map(|(_, h)| *h)
}

/// The message of a record error in `bytes`: a length over [`record_cap`] but not over
/// [`MAX_RECORD_BYTES`] is a record longer than the rest of the file (truncated), one over it
/// is refused naming that limit, and a decoder's low-level reason gets a plain word.
fn explain(e: Error, bytes: &[u8]) -> String {
    let e = match e {
        Error::Record {
            source_name,
            record,
            offset,
            fault: RecordFault::AbsurdLength { length, .. },
        } => Error::Record {
            fault: if length > MAX_RECORD_BYTES {
                RecordFault::AbsurdLength {
                    length,
                    limit: MAX_RECORD_BYTES,
                }
            } else {
                RecordFault::TruncatedPayload {
                    got: (bytes.len() as u64).saturating_sub(offset + 12),
                    expected: length,
                }
            },
            source_name,
            record,
            offset,
        },
        e => e,
    };
    let msg = e.to_string();
    match hint(&msg) {
        Some(h) => format!("{msg} ({h})"),
        None => msg,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use stopgo_core::io::tfrecord::{encode_records, masked_crc32c};

    /// A record header declaring `length` bytes (its checksum right), then `rest`.
    fn header(length: u64, rest: &[u8]) -> Vec<u8> {
        let mut b = length.to_le_bytes().to_vec();
        b.extend_from_slice(&masked_crc32c(&length.to_le_bytes()).to_le_bytes());
        b.extend_from_slice(rest);
        b
    }

    /// A small file declaring a record of 220 MB (under the cap) is truncated, one of 300 MB
    /// over the cap; as scenarios and as a TFRecord of rollouts alike.
    #[test]
    fn a_huge_declared_length_is_refused_naming_the_fault() {
        let short = header(220_000_000, &[7; 1024]);
        let e = decode_file("x.tfrecord", &short).unwrap_err();
        assert_eq!(
            e,
            "x.tfrecord: record #0 at byte offset 0: file ends inside the payload (1024 of 220000000 bytes)"
        );
        let e = decode_submission("x.tfrecord", &short).unwrap_err();
        assert!(
            e.contains("file ends inside the payload (1024 of 220000000 bytes)"),
            "{e}"
        );
        let huge = header(300_000_000, &[7; 1024]);
        for e in [
            decode_file("y.tfrecord", &huge).unwrap_err(),
            decode_submission("y.tfrecord", &huge).unwrap_err(),
        ] {
            assert!(
                e.contains("y.tfrecord: record #0 at byte offset 0: record length 300000000 bytes exceeds the limit of 268435456 bytes"),
                "{e}"
            );
        }
    }

    /// A length-delimited field running past the end is "truncated or corrupt", in a scenario
    /// record and in a .binproto; random bytes are "not a SimAgentsChallengeSubmission".
    #[test]
    fn protobuf_lengths_past_the_end_and_random_bytes_are_plain_errors() {
        // field 2 (tracks), length-delimited, declaring 300,000,000 bytes
        let mut field = vec![0x12, 0x80, 0xc6, 0x86, 0x8f, 0x01];
        field.extend_from_slice(&[1; 64]);
        let e = decode_file("s.tfrecord", &encode_records([field.as_slice()])).unwrap_err();
        assert!(e.starts_with("s.tfrecord: record #0"), "{e}");
        assert!(e.contains("buffer underflow (a length inside runs past the end of the data: the file is truncated or corrupt)"), "{e}");
        field[0] = 0x0a; // field 1 (scenario_rollouts) of a submission
        let e = decode_submission("s.binproto", &field).unwrap_err();
        assert!(e.starts_with("s.binproto: not a SimAgentsChallengeSubmission .binproto (a length inside runs past the end of the data: the file is truncated or corrupt): "), "{e}");
        let e = decode_submission("r.binproto", &[0x0f, 0xff, 0x3e, 0x00]).unwrap_err();
        assert!(
            e.starts_with("r.binproto: not a SimAgentsChallengeSubmission .binproto"),
            "{e}"
        );
    }

    /// A truncated gzip says so.
    #[test]
    fn a_truncated_gzip_is_named_as_such() {
        let path =
            std::env::temp_dir().join(format!("stopgo-web-{}.tfrecord.gz", std::process::id()));
        stopgo_core::io::write_records(
            &path,
            [(0..50_000u32).map(|i| (i * 7 % 251) as u8).collect()],
        )
        .unwrap();
        let z = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        let e = decode_file("t.tfrecord.gz", &z[..z.len() / 2]).unwrap_err();
        assert!(e.contains("the gzip data is truncated or corrupt"), "{e}");
    }
}
