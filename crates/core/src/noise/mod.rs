//! The noise model ψ: seeded, composable corruption of clean trajectories.
//!
//! [`NoiseConfig`] holds one intensity per component; [`apply_to_set`] corrupts a
//! [`TrajectorySet`] and [`apply_to_scenario`] a single [`Scenario`] (the browser's noise panel).
//! Every component draws from its own ChaCha stream keyed by (seed, component, track id), so the
//! result does not depend on iteration order, and a component at intensity zero is skipped: the
//! `clean` preset is the identity.

mod drift;
mod map_misalignment;
mod states;

pub(crate) use states::smooth_error;
mod tracks;

use crate::error::{Error, Result};
use crate::rng;
use crate::scenario::{ObjectState, RawTrack, Scenario, Track, TrajectorySet};
use serde::{Deserialize, Serialize};

/// Position error of a reconstructed track, split along and across the vehicle's heading: a
/// smooth error (knots `correlation_s` apart joined by cubics) plus small per-frame noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PositionJitter {
    /// Stationary standard deviation along the heading, metres (the intensity).
    pub sigma_m: f64,
    /// Across-heading sigma as a fraction of `sigma_m`.
    pub lateral_ratio: f64,
    /// Time scale of the smooth error (knot spacing), seconds.
    pub correlation_s: f64,
    /// Per-frame independent error along the heading, metres (across: times `lateral_ratio`).
    pub frame_sigma_m: f64,
}

/// Heading error: smooth (like the position error) plus per-frame noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeadingNoise {
    /// Stationary standard deviation, radians (the intensity).
    pub sigma_rad: f64,
    /// Time scale of the smooth error, seconds.
    pub correlation_s: f64,
    /// Per-frame independent error, radians.
    pub frame_sigma_rad: f64,
}

/// Box-size error: a per-track bias plus per-frame jitter of half that size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SizeNoise {
    /// Relative standard deviation of the per-track bias of length, width and height (the intensity).
    pub rel_sigma: f64,
}

/// Single missed detections.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DroppedFrames {
    /// Probability that a valid step is dropped (the intensity).
    pub rate: f64,
}

/// Bursts of missed detections (a truck hides the car behind it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Occlusion {
    /// Bursts per track-minute (the intensity).
    pub rate_per_min: f64,
    /// Mean burst length, seconds (exponentially distributed).
    pub mean_duration_s: f64,
}

/// Tracks broken in pieces; every piece after a break carries a new id (an ID switch).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Fragmentation {
    /// Breaks per track-minute (the intensity).
    pub rate_per_min: f64,
    /// Longest unobserved gap at a break, seconds (uniform from 0).
    pub max_gap_s: f64,
}

/// Spurious detections shadowing a real vehicle (split boxes, reflections).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ghosts {
    /// Ghost tracks per track-minute (the intensity).
    pub rate_per_min: f64,
    /// Mean ghost lifetime, seconds (exponential, at least 0.3 s).
    pub mean_duration_s: f64,
    /// Typical distance from the host vehicle, metres.
    pub offset_m: f64,
}

/// Slow camera-pole tilt: each pole's tilt error wanders slowly, displacing points away from
/// the pole by `(h² + d²)/h · δθ` at ground distance `d` (pole height `h`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationDrift {
    /// Standard deviation of the tilt error, radians (the intensity).
    pub tilt_rad: f64,
    /// Correlation time of the tilt, seconds.
    pub correlation_s: f64,
    /// Distance between camera poles along the road, metres.
    pub pole_spacing_m: f64,
    /// Camera height above the road, metres.
    pub pole_height_m: f64,
    /// Tracks stitched across cameras (as I-24 MOTION's reconstruction does): the error
    /// blends between neighbouring poles instead of jumping at a handover.
    pub stitched: bool,
}

/// The map as a whole shifted and rotated against the tracks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapMisalignment {
    /// Standard deviation of the offset per axis, metres (the intensity).
    pub offset_m: f64,
    /// Standard deviation of the rotation about the map's centre, degrees.
    pub rotation_deg: f64,
}

/// One intensity per ψ component. Missing fields in JSON take the `i24-like` values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseConfig {
    pub position_jitter: PositionJitter,
    pub heading_noise: HeadingNoise,
    pub size_noise: SizeNoise,
    pub dropped_frames: DroppedFrames,
    pub occlusion: Occlusion,
    pub fragmentation: Fragmentation,
    pub ghosts: Ghosts,
    pub calibration_drift: CalibrationDrift,
    pub map_misalignment: MapMisalignment,
}

macro_rules! defaults_from_preset {
    ($($t:ident . $f:ident),* $(,)?) => {
        $(impl Default for $t {
            fn default() -> Self {
                NoiseConfig::i24_like().$f
            }
        })*
    };
}
defaults_from_preset!(
    PositionJitter.position_jitter,
    HeadingNoise.heading_noise,
    SizeNoise.size_noise,
    DroppedFrames.dropped_frames,
    Occlusion.occlusion,
    Fragmentation.fragmentation,
    Ghosts.ghosts,
    CalibrationDrift.calibration_drift,
    MapMisalignment.map_misalignment,
);

impl Default for NoiseConfig {
    fn default() -> Self {
        NoiseConfig::i24_like()
    }
}

/// The components of ψ, in the order they are applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Component {
    SizeNoise,
    HeadingNoise,
    PositionJitter,
    CalibrationDrift,
    DroppedFrames,
    Occlusion,
    Fragmentation,
    Ghosts,
    MapMisalignment,
}

impl Component {
    pub const ALL: [Component; 9] = [
        Component::SizeNoise,
        Component::HeadingNoise,
        Component::PositionJitter,
        Component::CalibrationDrift,
        Component::DroppedFrames,
        Component::Occlusion,
        Component::Fragmentation,
        Component::Ghosts,
        Component::MapMisalignment,
    ];

    /// snake_case name, as in the config JSON.
    pub fn name(self) -> &'static str {
        match self {
            Component::SizeNoise => "size_noise",
            Component::HeadingNoise => "heading_noise",
            Component::PositionJitter => "position_jitter",
            Component::CalibrationDrift => "calibration_drift",
            Component::DroppedFrames => "dropped_frames",
            Component::Occlusion => "occlusion",
            Component::Fragmentation => "fragmentation",
            Component::Ghosts => "ghosts",
            Component::MapMisalignment => "map_misalignment",
        }
    }

    /// Unit of the intensity (for slider labels).
    pub fn unit(self) -> &'static str {
        match self {
            Component::SizeNoise => "relative σ",
            Component::HeadingNoise => "rad σ",
            Component::PositionJitter => "m σ",
            Component::CalibrationDrift => "rad σ tilt",
            Component::DroppedFrames => "probability per step",
            Component::Occlusion | Component::Fragmentation | Component::Ghosts => {
                "per track-minute"
            }
            Component::MapMisalignment => "m σ",
        }
    }

    /// Upper end of a sensible slider range (the `heavy` value times two).
    pub fn max_intensity(self) -> f64 {
        2.0 * NoiseConfig::heavy().intensity(self)
    }

    /// Stream id of the component's random numbers.
    fn stream_id(self) -> u64 {
        self as u64 + 1
    }
}

impl NoiseConfig {
    /// No corruption at all: ψ is the identity.
    pub fn clean() -> Self {
        NoiseConfig {
            position_jitter: PositionJitter {
                sigma_m: 0.0,
                lateral_ratio: 0.4,
                correlation_s: 4.0,
                frame_sigma_m: 0.0,
            },
            heading_noise: HeadingNoise {
                sigma_rad: 0.0,
                correlation_s: 4.0,
                frame_sigma_rad: 0.0,
            },
            size_noise: SizeNoise { rel_sigma: 0.0 },
            dropped_frames: DroppedFrames { rate: 0.0 },
            occlusion: Occlusion {
                rate_per_min: 0.0,
                mean_duration_s: 1.0,
            },
            fragmentation: Fragmentation {
                rate_per_min: 0.0,
                max_gap_s: 1.0,
            },
            ghosts: Ghosts {
                rate_per_min: 0.0,
                mean_duration_s: 1.5,
                offset_m: 4.0,
            },
            calibration_drift: CalibrationDrift {
                tilt_rad: 0.0,
                correlation_s: 900.0,
                pole_spacing_m: 100.0,
                pole_height_m: 15.0,
                stitched: true,
            },
            map_misalignment: MapMisalignment {
                offset_m: 0.0,
                rotation_deg: 0.0,
            },
        }
    }

    /// Noise of the order seen in I-24 MOTION reconstructions (the default), calibrated on
    /// the real I-24 fixtures (`stopgo data compare`): reconstructed tracks are smooth, so the
    /// position error is mostly slow (decimetres over seconds) with millimetre frame noise.
    pub fn i24_like() -> Self {
        let mut c = Self::clean();
        c.position_jitter.sigma_m = 0.3;
        c.heading_noise.sigma_rad = 0.003;
        c.size_noise.rel_sigma = 0.05;
        c.dropped_frames.rate = 0.01;
        c.occlusion.rate_per_min = 0.5;
        c.fragmentation.rate_per_min = 0.2;
        c.ghosts.rate_per_min = 0.1;
        c.calibration_drift.tilt_rad = 0.001;
        c.map_misalignment.offset_m = 0.3;
        c.map_misalignment.rotation_deg = 0.05;
        c
    }

    /// Strong noise, for robustness studies.
    pub fn heavy() -> Self {
        let mut c = Self::clean();
        c.position_jitter.sigma_m = 1.0;
        c.position_jitter.correlation_s = 1.5;
        c.position_jitter.frame_sigma_m = 0.1;
        c.heading_noise.sigma_rad = 0.08;
        c.heading_noise.correlation_s = 1.0;
        c.heading_noise.frame_sigma_rad = 0.02;
        c.size_noise.rel_sigma = 0.15;
        c.dropped_frames.rate = 0.05;
        c.occlusion.rate_per_min = 2.0;
        c.fragmentation.rate_per_min = 1.0;
        c.ghosts.rate_per_min = 0.5;
        c.calibration_drift.tilt_rad = 0.004;
        c.calibration_drift.stitched = false;
        c.map_misalignment.offset_m = 1.0;
        c.map_misalignment.rotation_deg = 0.2;
        c
    }

    /// Preset by name: `clean`, `i24-like` (also `i24_like`, `default`) or `heavy`.
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "clean" => Ok(Self::clean()),
            "i24-like" | "i24_like" | "default" => Ok(Self::i24_like()),
            "heavy" => Ok(Self::heavy()),
            other => Err(Error::invalid(
                "noise preset",
                format!("unknown preset {other:?}; expected clean, i24-like or heavy"),
            )),
        }
    }

    /// A config from JSON: either a whole config or `{"intensities": {component: value}}`
    /// (the page's sliders: one value per named component, the others off).
    pub fn from_json(json: &str) -> Result<Self> {
        let bad = |reason: String| Error::invalid("noise config", reason);
        let v: serde_json::Value = serde_json::from_str(json).map_err(|e| bad(e.to_string()))?;
        let Some(map) = v.get("intensities").and_then(|m| m.as_object()) else {
            return serde_json::from_value(v).map_err(|e| bad(e.to_string()));
        };
        let mut cfg = Self::clean();
        for (name, value) in map {
            let c = Component::ALL
                .iter()
                .find(|c| c.name() == name)
                .ok_or_else(|| bad(format!("unknown noise component {name:?}")))?;
            let x = value
                .as_f64()
                .filter(|x| x.is_finite() && *x >= 0.0)
                .ok_or_else(|| {
                    bad(format!(
                        "{name}: intensity must be a number ≥ 0, got {value}"
                    ))
                })?;
            cfg.set_intensity(*c, x);
        }
        Ok(cfg)
    }

    /// A config with only one component switched on at `intensity` (for tests and the browser).
    pub fn only(component: Component, intensity: f64) -> Self {
        let mut c = Self::clean();
        c.set_intensity(component, intensity);
        c
    }

    /// The intensity of a component.
    pub fn intensity(&self, component: Component) -> f64 {
        match component {
            Component::SizeNoise => self.size_noise.rel_sigma,
            Component::HeadingNoise => self.heading_noise.sigma_rad,
            Component::PositionJitter => self.position_jitter.sigma_m,
            Component::CalibrationDrift => self.calibration_drift.tilt_rad,
            Component::DroppedFrames => self.dropped_frames.rate,
            Component::Occlusion => self.occlusion.rate_per_min,
            Component::Fragmentation => self.fragmentation.rate_per_min,
            Component::Ghosts => self.ghosts.rate_per_min,
            Component::MapMisalignment => self.map_misalignment.offset_m,
        }
    }

    /// Sets a component's intensity. Map misalignment scales its rotation along with the offset
    /// (0.05° per 0.3 m, as in `i24-like`).
    pub fn set_intensity(&mut self, component: Component, value: f64) {
        let v = if value.is_finite() {
            value.max(0.0)
        } else {
            0.0
        };
        match component {
            Component::SizeNoise => self.size_noise.rel_sigma = v,
            Component::HeadingNoise => self.heading_noise.sigma_rad = v,
            Component::PositionJitter => self.position_jitter.sigma_m = v,
            Component::CalibrationDrift => self.calibration_drift.tilt_rad = v,
            Component::DroppedFrames => self.dropped_frames.rate = v.min(1.0),
            Component::Occlusion => self.occlusion.rate_per_min = v,
            Component::Fragmentation => self.fragmentation.rate_per_min = v,
            Component::Ghosts => self.ghosts.rate_per_min = v,
            Component::MapMisalignment => {
                self.map_misalignment.offset_m = v;
                self.map_misalignment.rotation_deg = v * (0.05 / 0.3);
            }
        }
    }

    /// Whether every component is off.
    pub fn is_clean(&self) -> bool {
        Component::ALL.iter().all(|&c| self.intensity(c) == 0.0)
            && self.map_misalignment.rotation_deg == 0.0
    }

    /// Checks the shape parameters (intensities are clamped, shapes must be positive).
    pub fn validate(&self) -> Result<()> {
        let checks = [
            (
                "position_jitter.correlation_s",
                self.position_jitter.correlation_s,
            ),
            (
                "heading_noise.correlation_s",
                self.heading_noise.correlation_s,
            ),
            (
                "calibration_drift.correlation_s",
                self.calibration_drift.correlation_s,
            ),
            (
                "calibration_drift.pole_spacing_m",
                self.calibration_drift.pole_spacing_m,
            ),
            (
                "calibration_drift.pole_height_m",
                self.calibration_drift.pole_height_m,
            ),
            ("occlusion.mean_duration_s", self.occlusion.mean_duration_s),
            ("ghosts.mean_duration_s", self.ghosts.mean_duration_s),
        ];
        for (name, v) in checks {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(
                    "noise config",
                    format!("{name} must be a positive number, got {v}"),
                ));
            }
        }
        let nonneg = [
            (
                "position_jitter.lateral_ratio",
                self.position_jitter.lateral_ratio,
            ),
            ("fragmentation.max_gap_s", self.fragmentation.max_gap_s),
            (
                "position_jitter.frame_sigma_m",
                self.position_jitter.frame_sigma_m,
            ),
            (
                "heading_noise.frame_sigma_rad",
                self.heading_noise.frame_sigma_rad,
            ),
            ("ghosts.offset_m", self.ghosts.offset_m),
            (
                "map_misalignment.rotation_deg",
                self.map_misalignment.rotation_deg,
            ),
        ];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(
                    "noise config",
                    format!("{name} must be zero or positive, got {v}"),
                ));
            }
        }
        for c in Component::ALL {
            let v = self.intensity(c);
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(
                    "noise config",
                    format!("{} intensity must be zero or positive, got {v}", c.name()),
                ));
            }
        }
        Ok(())
    }
}

/// Corrupts a trajectory set. `seed` selects the noise realisation.
pub fn apply_to_set(set: &TrajectorySet, cfg: &NoiseConfig, seed: u64) -> Result<TrajectorySet> {
    cfg.validate()?;
    let seed = rng::mix64(seed ^ rng::hash_str(&set.name));
    let poles = drift::Poles::new(cfg, &set.map_features, &set.tracks, set.end_step(), seed);
    let mut tracks: Vec<RawTrack> = set
        .tracks
        .iter()
        .map(|t| {
            let mut t = t.clone();
            states::corrupt_track(&mut t, cfg, seed, poles.as_ref());
            t
        })
        .collect();
    tracks = tracks::fragment(tracks, cfg, seed);
    tracks::add_ghosts(&mut tracks, cfg, seed);
    let mut map_features = set.map_features.clone();
    map_misalignment::misalign(&mut map_features, cfg, seed);
    Ok(TrajectorySet {
        name: set.name.clone(),
        start_time: set.start_time,
        map_features,
        tracks,
    })
}

/// Corrupts one scenario (all tracks share its time grid). Tracks keep their indices, so
/// `tracks_to_predict` and the SDC stay valid; fragments and ghosts are appended.
pub fn apply_to_scenario(scenario: &Scenario, cfg: &NoiseConfig, seed: u64) -> Result<Scenario> {
    let n = scenario.num_steps();
    let set = TrajectorySet {
        name: scenario.id.clone(),
        start_time: scenario.timestamps.first().copied().unwrap_or(0.0),
        map_features: scenario.map_features.clone(),
        tracks: scenario
            .tracks
            .iter()
            .map(|t| RawTrack {
                id: t.id,
                object_type: t.object_type,
                first_step: 0,
                states: t.states.clone(),
            })
            .collect(),
    };
    let noisy = apply_to_set(&set, cfg, seed)?;
    let pad = |t: &RawTrack| -> Vec<ObjectState> {
        let mut v = vec![ObjectState::invalid(); n];
        for (i, s) in t.states.iter().enumerate() {
            if let Some(slot) = v.get_mut(t.first_step + i) {
                *slot = *s;
            }
        }
        v
    };
    // Fragments are emitted in track order with the first piece keeping the original id.
    let mut out = scenario.clone();
    out.map_features = noisy.map_features;
    for t in &mut out.tracks {
        t.states = vec![ObjectState::invalid(); n];
    }
    let mut extra = Vec::new();
    for t in &noisy.tracks {
        match scenario.tracks.iter().position(|o| o.id == t.id) {
            Some(i) => out.tracks[i].states = pad(t),
            None => extra.push(Track {
                id: t.id,
                object_type: t.object_type,
                states: pad(t),
            }),
        }
    }
    out.tracks.extend(extra);
    Ok(out)
}

#[cfg(test)]
pub(crate) mod tests;
