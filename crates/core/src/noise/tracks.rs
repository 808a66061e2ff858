//! Track-structure components: fragmentation with ID switches, and ghost detections. Both keep
//! every original state value; new ids are assigned after all draws, ordered by (track id,
//! piece), so they do not depend on processing order.

use super::states::track_key;
use super::{Component, NoiseConfig};
use crate::rng::{exponential, normal, poisson, stream};
use crate::scenario::RawTrack;
use crate::scenario::STEP_SECONDS;
use glam::DVec3;
use rand::Rng;

fn next_free_id(tracks: &[RawTrack]) -> i32 {
    tracks
        .iter()
        .map(|t| t.id)
        .max()
        .map_or(0, |m| m.saturating_add(1))
}

/// Splits tracks at random steps; the first piece keeps the id, later pieces get new ones.
pub(crate) fn fragment(tracks: Vec<RawTrack>, cfg: &NoiseConfig, seed: u64) -> Vec<RawTrack> {
    let f = cfg.fragmentation;
    if f.rate_per_min <= 0.0 {
        return tracks;
    }
    let max_gap = (f.max_gap_s / STEP_SECONDS).round() as usize;
    let mut out = Vec::with_capacity(tracks.len());
    let mut pieces: Vec<(i32, usize, RawTrack)> = Vec::new();
    for t in &tracks {
        let n = t.states.len();
        let mut r = stream(seed, Component::Fragmentation.stream_id(), track_key(t.id));
        let minutes = n as f64 * STEP_SECONDS / 60.0;
        let k = poisson(&mut r, f.rate_per_min * minutes);
        if n < 3 || k == 0 {
            out.push(t.clone());
            continue;
        }
        // (break step, gap length) in local indices, sorted.
        let mut cuts: Vec<(usize, usize)> = (0..k)
            .map(|_| (r.random_range(1..n), r.random_range(0..=max_gap)))
            .collect();
        cuts.sort_unstable();
        let mut start = 0;
        let mut piece = 0;
        let mut first = true;
        for &(at, gap) in cuts.iter().chain(std::iter::once(&(n, 0))) {
            if at > start {
                let p = RawTrack {
                    id: t.id,
                    object_type: t.object_type,
                    first_step: t.first_step + start,
                    states: t.states[start..at].to_vec(),
                };
                if first {
                    out.push(p);
                    first = false;
                } else {
                    pieces.push((t.id, piece, p));
                    piece += 1;
                }
            }
            start = start.max((at + gap).min(n));
        }
    }
    pieces.sort_by_key(|(id, piece, _)| (*id, *piece));
    let mut id = next_free_id(&tracks);
    for (_, _, mut p) in pieces {
        p.id = id;
        id = id.saturating_add(1);
        out.push(p);
    }
    out
}

/// Appends ghost tracks that follow a host vehicle at a fixed offset for a short while.
pub(crate) fn add_ghosts(tracks: &mut Vec<RawTrack>, cfg: &NoiseConfig, seed: u64) {
    let g = cfg.ghosts;
    if g.rate_per_min <= 0.0 {
        return;
    }
    let mut ghosts: Vec<(i32, usize, RawTrack)> = Vec::new();
    for host in tracks.iter() {
        let n = host.states.len();
        if n == 0 {
            continue;
        }
        let mut r = stream(seed, Component::Ghosts.stream_id(), track_key(host.id));
        let minutes = n as f64 * STEP_SECONDS / 60.0;
        for k in 0..poisson(&mut r, g.rate_per_min * minutes) {
            let start = r.random_range(0..n);
            let steps = (exponential(&mut r, g.mean_duration_s).max(0.3) / STEP_SECONDS).ceil();
            let end = (start + steps as usize).min(n);
            let angle = r.random_range(0.0..std::f64::consts::TAU);
            let dist = g.offset_m * r.random_range(0.5..1.5);
            let (lon, lat) = (dist * angle.cos(), dist * angle.sin());
            let scale = r.random_range(0.5f32..1.0);
            let yaw = 0.05 * normal(&mut r);
            let states = host.states[start..end]
                .iter()
                .map(|s| {
                    let mut s = *s;
                    let (sin, cos) = f64::from(s.heading).sin_cos();
                    s.center += DVec3::new(lon * cos - lat * sin, lon * sin + lat * cos, 0.0);
                    s.size *= scale;
                    s.heading = (f64::from(s.heading) + yaw) as f32;
                    s
                })
                .collect();
            let t = RawTrack {
                id: host.id,
                object_type: host.object_type,
                first_step: host.first_step + start,
                states,
            };
            ghosts.push((host.id, k, t));
        }
    }
    ghosts.sort_by_key(|(id, k, _)| (*id, *k));
    let mut id = next_free_id(tracks);
    for (_, _, mut t) in ghosts {
        t.id = id;
        id = id.saturating_add(1);
        tracks.push(t);
    }
}
