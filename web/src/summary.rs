//! The explorer's list of scenarios: one summary row per scenario of the loaded files.

use crate::files::decode_file;
use crate::scene::DrawnScene;
use stopgo_core::Scenario;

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
    /// Mean speed over valid vehicle states, m/s.
    pub mean_speed: f64,
    /// Share of valid vehicle states below 3 m/s (queued traffic).
    pub slow_share: f64,
}

impl ScenarioSummary {
    pub fn of(s: &Scenario) -> Self {
        let vehicles: Vec<_> = s
            .tracks
            .iter()
            .filter(|t| t.object_type == stopgo_core::ObjectType::Vehicle)
            .collect();
        let scene = DrawnScene::from_log(s);
        let (mut sum, mut n, mut slow) = (0.0, 0usize, 0usize);
        for t in scene
            .tracks
            .iter()
            .filter(|t| t.object_type == stopgo_core::ObjectType::Vehicle)
        {
            for k in 0..t.poses.len() {
                if let Some(v) = t.speed(k, scene.dt) {
                    sum += v;
                    n += 1;
                    slow += usize::from(v < 3.0);
                }
            }
        }
        ScenarioSummary {
            id: s.id.clone(),
            steps: s.num_steps(),
            current_index: s.current_index,
            tracks: s.tracks.len(),
            vehicles: vehicles.len(),
            map_features: s.map_features.len(),
            duration_s: s.duration(),
            mean_speed: if n > 0 { sum / n as f64 } else { 0.0 },
            slow_share: if n > 0 { slow as f64 / n as f64 } else { 0.0 },
        }
    }
}

/// Decodes a TFRecord file's bytes (plain or gzip) into scenario summaries.
pub fn summarize(name: &str, bytes: &[u8]) -> Result<Vec<ScenarioSummary>, String> {
    Ok(decode_file(name, bytes)?
        .iter()
        .map(ScenarioSummary::of)
        .collect())
}
