//! Analytic FLOP count of one SMART forward (multiply–add = 2 FLOPs), over the dense slots
//! the model actually computes (masked slots included). Training ≈ 3× the forward.

use crate::config::{MAP_SHAPE_POINTS, SmartConfig};
use crate::smart::TOKEN_FEATURES;

/// Sizes of one forward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForwardShape {
    /// Agent nodes (agents × token steps, or agents in a rollout step).
    pub nodes: usize,
    /// Map tokens encoded in this forward (0 in a rollout step: the map is cached).
    pub map_tokens: usize,
    /// Map tokens whose keys/values are projected per agent block (cached in rollouts: 0).
    pub map_sources: usize,
    /// Rows of the token tables embedded (V · tables in training, 0 in a cached rollout).
    pub token_rows: usize,
}

fn lin(rows: usize, d_in: usize, d_out: usize) -> f64 {
    2.0 * rows as f64 * d_in as f64 * d_out as f64
}

fn fourier(c: &SmartConfig, rows: usize, n_in: usize) -> f64 {
    let d = c.d_model;
    let per_input = lin(rows, 2 * c.fourier_bands + 1, d) + lin(rows, d, d);
    n_in as f64 * per_input + lin(rows, d, d)
}

fn mlp_embedding(c: &SmartConfig, rows: usize, d_in: usize) -> f64 {
    let d = c.d_model;
    lin(rows, d_in, 128) + lin(rows, 128, d) + lin(rows, d, d)
}

/// One attention layer: `n` destinations, `k` slots, `ns` source nodes projected.
fn attention(c: &SmartConfig, n: usize, k: usize, ns: usize) -> f64 {
    let (d, w) = (c.d_model, c.attn_width());
    let e = n * k;
    lin(n, d, w) // q
        + 2.0 * lin(ns, d, w) // k, v of sources
        + 2.0 * lin(e, d, w) // k_r, v_r per slot
        + 2.0 * 2.0 * e as f64 * w as f64 // scores and weighted sum
        + lin(n, w + d, w) // gate
        + lin(n, d, w) // self
        + lin(n, w, d) // out
        + lin(n, d, 4 * d)
        + lin(n, 4 * d, d)
}

/// FLOPs of one forward of `shape`.
pub fn forward_flops(c: &SmartConfig, s: ForwardShape) -> f64 {
    let d = c.d_model;
    let n = s.nodes;
    let mut f = 0.0;
    if s.map_tokens > 0 {
        let m = s.map_tokens;
        f += mlp_embedding(c, m, 2 * MAP_SHAPE_POINTS);
        f += fourier(c, m * c.pl2pl_neighbours, 3);
        f += c.map_layers as f64 * attention(c, m, c.pl2pl_neighbours, m);
    }
    f += mlp_embedding(c, s.token_rows, TOKEN_FEATURES);
    f += lin(n, 3, d) + lin(n, d, d); // shape MLP
    f += fourier(c, n, 2);
    f += mlp_embedding(c, n, 2 * d);
    f += fourier(c, n * c.time_span, 4);
    f += fourier(c, n * c.pl2a_neighbours, 3);
    f += fourier(c, n * c.a2a_neighbours, c.a2a_channels());
    f += c.agent_layers as f64
        * (attention(c, n, c.time_span, n)
            + attention(c, n, c.pl2a_neighbours, s.map_sources)
            + attention(c, n, c.a2a_neighbours, n));
    f += lin(n, d, d) + lin(n, d, c.vocab_size);
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_flops_and_scaling() {
        assert_eq!(lin(3, 4, 5), 120.0);
        let c = SmartConfig::tiny();
        let s = |nodes| ForwardShape {
            nodes,
            map_tokens: 0,
            map_sources: 0,
            token_rows: 0,
        };
        // with no map and no token table, a forward is linear in the node count
        let a = forward_flops(&c, s(10));
        let b = forward_flops(&c, s(20));
        assert!((b / a - 2.0).abs() < 1e-9);
    }
}
