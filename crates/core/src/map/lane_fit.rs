//! Roads read off observed traffic: the lane grid that explains lateral positions, and the
//! straight freeway of one travel direction built on it.

use super::{Freeway, FreewaySpec};
use glam::DVec2;
use std::collections::BTreeMap;

/// The left edge of the lane grid (the left yellow line) and the lane count that best explain
/// a histogram of lateral positions: bin `b` holds positions in `[b / 2, (b + 1) / 2)`, in the
/// unit of `lane_width` (feet for I-24 MOTION).
pub fn fit_lanes(
    hist: &BTreeMap<i64, u64>,
    lane_width: f64,
    min_lanes: usize,
    max_lanes: usize,
) -> (f64, usize) {
    let w = lane_width.max(1.0);
    let total: u64 = hist.values().sum();
    if total == 0 {
        return (0.0, min_lanes.max(1));
    }
    // Offset of the lane grid: centres should collect the samples (score by distance to centre).
    let mut best = (f64::INFINITY, 0.0);
    for step in 0..(w * 4.0) as usize {
        let o = step as f64 * 0.25;
        let cost: f64 = hist
            .iter()
            .map(|(&b, &n)| {
                let y = b as f64 / 2.0 + 0.25;
                let r = (y - o).rem_euclid(w) - w / 2.0;
                n as f64 * r * r
            })
            .sum();
        // Prefer the documented convention (y = 0 at the yellow line) on near ties.
        let cost = cost * if step == 0 { 0.97 } else { 1.0 };
        if cost < best.0 {
            best = (cost, o);
        }
    }
    let o = best.1;
    let quantile = |q: f64| -> f64 {
        let target = (q * total as f64).ceil() as u64;
        let mut seen = 0;
        for (&b, &n) in hist {
            seen += n;
            if seen >= target.max(1) {
                return b as f64 / 2.0 + 0.25;
            }
        }
        hist.keys().next_back().map_or(0.0, |&b| b as f64 / 2.0)
    };
    let (lo, hi) = (quantile(0.005), quantile(0.995));
    let first = ((lo - o) / w).floor();
    let last = ((hi - o) / w).floor();
    let lanes = ((last - first) as usize + 1).clamp(min_lanes.max(1), max_lanes.max(1));
    (o + first * w, lanes)
}

/// The straight freeway under one travel direction's traffic, metres: `direction` −1 runs
/// towards −x (lanes to the right of travel, the left yellow line at `+yellow`), +1 towards +x
/// (the yellow line at `−yellow`); the road covers `x_min..x_max`.
pub fn direction_freeway(
    direction: i32,
    lanes: usize,
    lane_width: f64,
    yellow: f64,
    x_min: f64,
    x_max: f64,
) -> Freeway {
    let y_sign = if direction < 0 { 1.0 } else { -1.0 };
    Freeway::build(FreewaySpec {
        lanes,
        lane_width,
        length: (x_max - x_min).max(1.0),
        curvature: 0.0,
        heading: if direction < 0 {
            std::f64::consts::PI
        } else {
            0.0
        },
        origin: DVec2::new(if direction < 0 { x_max } else { x_min }, y_sign * yellow),
        ..Default::default()
    })
}
