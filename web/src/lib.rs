//! The browser side of stopgo: a thin wasm-bindgen surface over `stopgo-core`.

use wasm_bindgen::prelude::*;

/// Summary of one scenario, as shown in the explorer's list.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ScenarioSummary {
    pub id: String,
    pub steps: usize,
    pub current_index: usize,
    pub tracks: usize,
    pub vehicles: usize,
    pub map_features: usize,
    pub duration_s: f64,
}

/// Decodes a TFRecord file's bytes (plain or gzip) into scenario summaries.
pub fn summarize(name: &str, bytes: &[u8]) -> Result<Vec<ScenarioSummary>, String> {
    stopgo_core::io::scenarios_from_bytes(name, bytes)
        .map(|s| {
            let s = s.map_err(|e| e.to_string())?;
            Ok(ScenarioSummary {
                vehicles: s
                    .tracks
                    .iter()
                    .filter(|t| t.object_type == stopgo_core::ObjectType::Vehicle)
                    .count(),
                id: s.id.clone(),
                steps: s.num_steps(),
                current_index: s.current_index,
                tracks: s.tracks.len(),
                map_features: s.map_features.len(),
                duration_s: s.duration(),
            })
        })
        .collect()
}

/// JavaScript entry: scenario summaries as a JSON string, or an error message.
#[wasm_bindgen(js_name = summarizeScenarios)]
pub fn summarize_scenarios(name: &str, bytes: &[u8]) -> Result<String, JsError> {
    let rows = summarize(name, bytes).map_err(|e| JsError::new(&e))?;
    serde_json::to_string(&rows).map_err(|e| JsError::new(&e.to_string()))
}
