//! Model hyper-parameters. Three presets: `paper` (≈ 8 M parameters, 512 tokens), `tiny` and
//! `nano` (≈ 1 M, for the browser). Field meanings follow SMART / CAT-K (see smart.md §4.7).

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
}

impl SmartConfig {
    /// SMART-tiny's architecture (d 128, 8×16 heads, 3 map layers) with a 512-token head and
    /// one more agent block and map layer, giving 7,926,720 parameters: the "8 M, 512 tokens"
    /// setting named for the I24-MSD paper (no source defines it exactly, smart.md §15).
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
        }
    }

    /// The original SMART-tiny (CAT-K `smart.yaml`: 2048 tokens, 6 agent blocks, 3 map layers);
    /// used to check the parameter count against the analytic 7,001,024 of smart.md §4.8.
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
    /// 60 m (nano's original 20 m reached the leader for 1.4 % of training agents).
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
            ..Self::paper()
        }
    }

    /// Preset by name.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "paper" => Some(Self::paper()),
            "tiny" => Some(Self::tiny()),
            "nano" => Some(Self::nano()),
            "smart-tiny-7m" => Some(Self::smart_tiny_7m()),
            _ => None,
        }
    }

    /// Width of the attention projections (heads × head_dim).
    pub fn attn_width(&self) -> usize {
        self.num_heads * self.head_dim
    }
}
