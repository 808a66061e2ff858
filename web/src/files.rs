//! Decoding the files the page is given: scenario TFRecords and submissions, with size limits
//! and messages that name the file.

use stopgo_core::Scenario;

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
        MAX_RECORD_BYTES,
    )
    .collect::<Result<Vec<_>, _>>()
    .map_err(|e| e.to_string())?;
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
        let sub = stopgo_core::Submission::decode(bytes).map_err(|e| format!("{name}: {e}"))?;
        let method = sub.meta.unique_method_name.clone().unwrap_or(stem);
        (method, sub.scenario_rollouts)
    } else {
        let mut all = vec![];
        let mut reader = stopgo_core::io::records_from_bytes(name, bytes);
        while let Some(rec) = reader.next_record() {
            let rec = rec.map_err(|e| e.to_string())?;
            let r =
                stopgo_core::proto::ScenarioRollouts::decode(&rec.payload[..]).map_err(|e| {
                    format!(
                        "{name}: record #{} is not a ScenarioRollouts: {e}",
                        rec.index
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
