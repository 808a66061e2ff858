//! Model hyper-parameters. Three presets: `paper` (≈ 8 M parameters, 512 tokens), `tiny` and
//! `nano` (≈ 1 M, for the browser). Field meanings follow SMART / CAT-K (see docs/smart.md §4.7).

use serde::{Deserialize, Serialize};

/// Number of agent type rows (vehicle, pedestrian, cyclist).
pub const AGENT_TYPES: usize = 3;
/// Points per map token shape fed to the map token embedding (resampled, local frame).
pub const MAP_SHAPE_POINTS: usize = 11;

/// Architecture of one SMART decoder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SmartConfig {
    /// Preset name (`paper`, `tiny`, `nano`) or `custom`.
    pub name: String,
    /// Hidden width d.
    pub d_model: usize,
    pub num_heads: usize,
    pub head_dim: usize,
    /// Learnable Fourier frequencies per continuous input.
    pub fourier_bands: usize,
    pub map_layers: usize,
    /// Agent blocks, each = temporal + map→agent + agent↔agent attention.
    pub agent_layers: usize,
    pub dropout: f64,
    /// Motion vocabulary size V (the head's width).
    pub vocab_size: usize,
    /// Token embedding tables: 3 = one per agent type (SMART), 1 = shared.
    pub token_tables: usize,
    /// Rows of the map token kind embedding.
    pub map_kinds: usize,
    /// Map↔map radius (m) and neighbour cap.
    pub pl2pl_radius: f32,
    pub pl2pl_neighbours: usize,
    /// Map→agent radius (m) and nearest-K cap per agent node.
    pub pl2a_radius: f32,
    pub pl2a_neighbours: usize,
    /// Agent↔agent radius (m) and nearest-K cap per agent node.
    pub a2a_radius: f32,
    pub a2a_neighbours: usize,
    /// Temporal window in token steps (6 = 3 s).
    pub time_span: usize,
    /// Probability of dropping a history node from the temporal graph while training.
    pub hist_drop_prob: f64,
    /// Also give every token a learned embedding row of its own, added to the one computed
    /// from its contour (which alone must resolve centimetre differences through an MLP).
    /// Absent in older config files, which read as `false`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub token_ids: bool,
    /// Give every agent↔agent edge the source's velocity relative to the destination, in the
    /// destination's frame (closing speed, what car following reacts to), besides SMART's
    /// relative pose. Absent in older config files, which read as `false`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub a2a_velocity: bool,
}

impl SmartConfig {
    /// SMART-tiny's architecture (d 128, 8×16 heads, 3 map layers) with a 512-token head and
    /// one more agent block and map layer, giving 7,926,720 parameters: the "8 M, 512 tokens"
    /// setting named for the I24-MSD paper (no source defines it exactly, docs/smart.md §15).
    pub fn paper() -> Self {
        SmartConfig {
            name: "paper".into(),
            d_model: 128,
            num_heads: 8,
            head_dim: 16,
            fourier_bands: 64,
            map_layers: 4,
            agent_layers: 7,
            dropout: 0.1,
            vocab_size: 512,
            token_tables: 3,
            map_kinds: stopgo_core::tokenizer::MapTokenKind::COUNT,
            pl2pl_radius: 10.0,
            pl2pl_neighbours: 16,
            pl2a_radius: 30.0,
            pl2a_neighbours: 32,
            a2a_radius: 60.0,
            a2a_neighbours: 16,
            time_span: 6,
            hist_drop_prob: 0.1,
            token_ids: false,
            a2a_velocity: false,
        }
    }

    /// The original SMART-tiny (CAT-K `smart.yaml`: 2048 tokens, 6 agent blocks, 3 map layers);
    /// used to check the parameter count against the analytic 7,001,024 of docs/smart.md §4.8.
    pub fn smart_tiny_7m() -> Self {
        SmartConfig {
            name: "smart-tiny-7m".into(),
            map_layers: 3,
            agent_layers: 6,
            vocab_size: 2048,
            map_kinds: 19,
            ..Self::paper()
        }
    }

    /// A small model for CPU training and fast rollouts (d 64, 2 agent blocks).
    pub fn tiny() -> Self {
        SmartConfig {
            name: "tiny".into(),
            d_model: 64,
            num_heads: 4,
            head_dim: 16,
            fourier_bands: 32,
            map_layers: 1,
            agent_layers: 2,
            pl2pl_neighbours: 8,
            pl2a_neighbours: 16,
            a2a_neighbours: 8,
            ..Self::paper()
        }
    }

    /// SMART-nano-1M's shape (d 64, 4×8 heads, 2 map + 4 agent layers, 2 s window) with the
    /// 512-token head: ≈ 1.06 M parameters, the browser model. Radii 10/20/60 m: at freeway
    /// gaps the same-lane leader is beyond 20 m for most agents, so agents see each other to
    /// 60 m (nano's original 20 m reached the leader for 1.4 % of training agents). Per-token
    /// embedding rows (+98,304 parameters): with them the first-pass training loss at 400–800
    /// scenes seen fell from 4.21 to 3.75 (batch 2, runs/RECIPE.md).
    pub fn nano() -> Self {
        SmartConfig {
            name: "nano".into(),
            d_model: 64,
            num_heads: 4,
            head_dim: 8,
            fourier_bands: 64,
            map_layers: 2,
            agent_layers: 4,
            pl2a_radius: 20.0,
            a2a_radius: 60.0,
            time_span: 4,
            pl2pl_neighbours: 8,
            pl2a_neighbours: 16,
            a2a_neighbours: 8,
            token_ids: true,
            ..Self::paper()
        }
    }

    /// nano made cheaper for straight freeways: 16 Fourier bands per relative-position input
    /// (64 in nano, where those embeddings are about half of an agent step's FLOPs) and the 8
    /// nearest map tokens per agent (16 in nano); same width, layers and radii.
    pub fn freeway() -> Self {
        SmartConfig {
            name: "freeway".into(),
            fourier_bands: 16,
            pl2a_neighbours: 8,
            ..Self::nano()
        }
    }

    /// Preset by name.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "freeway" => Some(Self::freeway()),
            "paper" => Some(Self::paper()),
            "tiny" => Some(Self::tiny()),
            "nano" => Some(Self::nano()),
            "smart-tiny-7m" => Some(Self::smart_tiny_7m()),
            _ => None,
        }
    }

    /// Checks the architecture before any tensor is built: one line naming the first bad field.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("d_model", self.d_model),
            ("num_heads", self.num_heads),
            ("head_dim", self.head_dim),
            ("fourier_bands", self.fourier_bands),
            ("vocab_size", self.vocab_size),
            ("token_tables", self.token_tables),
            ("map_kinds", self.map_kinds),
            ("time_span", self.time_span),
        ];
        for (name, v) in positive {
            if v == 0 {
                return Err(format!("model config: {name} must be at least 1, got 0"));
            }
        }
        for (name, v, max) in [
            ("d_model", self.d_model, 4096),
            ("num_heads", self.num_heads, 256),
            ("head_dim", self.head_dim, 1024),
            ("fourier_bands", self.fourier_bands, 1024),
            ("vocab_size", self.vocab_size, 65_536),
            ("map_layers", self.map_layers, 64),
            ("agent_layers", self.agent_layers, 64),
            ("time_span", self.time_span, 64),
            ("pl2pl_neighbours", self.pl2pl_neighbours, 1024),
            ("pl2a_neighbours", self.pl2a_neighbours, 1024),
            ("a2a_neighbours", self.a2a_neighbours, 1024),
        ] {
            if v > max {
                return Err(format!(
                    "model config: {name} {v} exceeds the limit of {max}"
                ));
            }
        }
        if !(self.token_tables == 1 || self.token_tables == AGENT_TYPES) {
            return Err(format!(
                "model config: token_tables must be 1 or {AGENT_TYPES}, got {}",
                self.token_tables
            ));
        }
        if self.map_kinds < stopgo_core::tokenizer::MapTokenKind::COUNT {
            return Err(format!(
                "model config: map_kinds must be at least {}, got {}",
                stopgo_core::tokenizer::MapTokenKind::COUNT,
                self.map_kinds
            ));
        }
        for (name, p) in [
            ("dropout", self.dropout),
            ("hist_drop_prob", self.hist_drop_prob),
        ] {
            if !(0.0..1.0).contains(&p) {
                return Err(format!("model config: {name} must be in [0, 1), got {p}"));
            }
        }
        for (name, r) in [
            ("pl2pl_radius", self.pl2pl_radius),
            ("pl2a_radius", self.pl2a_radius),
            ("a2a_radius", self.a2a_radius),
        ] {
            if !(r.is_finite() && r > 0.0) {
                return Err(format!(
                    "model config: {name} must be a positive number, got {r}"
                ));
            }
        }
        Ok(())
    }

    /// Feature channels of an agent↔agent edge: relative pose, plus relative velocity.
    pub fn a2a_channels(&self) -> usize {
        if self.a2a_velocity { 5 } else { 3 }
    }

    /// Width of the attention projections (heads × head_dim).
    pub fn attn_width(&self) -> usize {
        self.num_heads * self.head_dim
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_bad_fields_get_one_line() {
        for name in ["paper", "tiny", "nano", "freeway", "smart-tiny-7m"] {
            SmartConfig::preset(name)
                .expect("preset")
                .validate()
                .expect(name);
        }
        let bad = |f: fn(&mut SmartConfig)| {
            let mut c = SmartConfig::nano();
            f(&mut c);
            c.validate().expect_err("invalid")
        };
        let e = bad(|c| c.num_heads = 0);
        assert!(e.contains("num_heads") && !e.contains('\n'), "{e}");
        assert!(bad(|c| c.dropout = 1.5).contains("dropout"));
        assert!(bad(|c| c.d_model = 1 << 20).contains("limit of 4096"));
        assert!(bad(|c| c.token_tables = 2).contains("token_tables"));
        assert!(bad(|c| c.a2a_radius = f32::NAN).contains("a2a_radius"));
    }
}
