//! CPU-side neighbour slots for the dense attention of [`crate::smart`]: for every destination
//! node the nearest-K sources within a radius, plus SMART's relative pose features
//! `[distance, bearing of the source seen from the destination, relative heading]`.

use crate::smart::Slots;
use burn::tensor::{Device, Int, Tensor, TensorData};
use stopgo_core::geometry::{PlanePose, wrap_angle};

/// Feature channels of one edge, the most any slot kind uses (agent↔agent with velocity);
/// a [`SlotBuilder`] keeps its first `channels`.
pub const EDGE_CHANNELS: usize = 5;
/// Features of one edge, zero-padded to [`EDGE_CHANNELS`].
pub type EdgeFeatures = [f32; EDGE_CHANNELS];

/// SMART's relative feature of source `s` seen from destination `d`.
pub fn relative(d: PlanePose, s: PlanePose) -> [f32; 3] {
    let (dx, dy) = (s.x - d.x, s.y - d.y);
    let dist = (dx * dx + dy * dy).sqrt();
    let (c, si) = (d.heading.cos(), d.heading.sin());
    let bearing = (c * dy - si * dx).atan2(c * dx + si * dy);
    [dist, bearing, wrap_angle(s.heading - d.heading)]
}

/// Slots under construction on the CPU (`k` per destination node).
#[derive(Debug, Clone)]
pub struct SlotBuilder {
    pub k: usize,
    pub channels: usize,
    pub idx: Vec<i64>,
    pub mask: Vec<f32>,
    pub rel: Vec<f32>,
}

impl SlotBuilder {
    pub fn new(k: usize, channels: usize) -> Self {
        SlotBuilder {
            k,
            channels,
            idx: Vec::new(),
            mask: Vec::new(),
            rel: Vec::new(),
        }
    }

    /// Number of destination rows so far.
    pub fn rows(&self) -> usize {
        self.mask.len() / self.k.max(1)
    }

    /// Appends one destination row from `(source index, features)` (at most `k`, rest padded).
    pub fn push_row(&mut self, entries: &[(usize, EdgeFeatures)]) {
        for j in 0..self.k {
            match entries.get(j) {
                Some((s, f)) => {
                    self.idx.push(*s as i64);
                    self.mask.push(1.0);
                    self.rel.extend_from_slice(&f[..self.channels]);
                }
                None => {
                    self.idx.push(0);
                    self.mask.push(0.0);
                    self.rel.extend(std::iter::repeat_n(0.0, self.channels));
                }
            }
        }
    }

    /// Appends one destination row with entries at fixed slot positions `(slot, source,
    /// features)`; other slots are masked.
    pub fn push_slots(&mut self, entries: &[(usize, usize, EdgeFeatures)]) {
        let start = self.idx.len();
        self.push_row(&[]);
        for (slot, s, f) in entries {
            if *slot >= self.k {
                continue;
            }
            self.idx[start + slot] = *s as i64;
            self.mask[start + slot] = 1.0;
            let r = (start + slot) * self.channels;
            self.rel[r..r + self.channels].copy_from_slice(&f[..self.channels]);
        }
    }

    /// Appends a row of the `k` nearest candidates `(source, source pose)` within `radius` of
    /// `dst`.
    pub fn push_nearest(
        &mut self,
        dst: PlanePose,
        candidates: impl Iterator<Item = (usize, PlanePose)>,
        radius: f32,
    ) {
        // distances first (as `relative` computes them), the k nearest by (distance, source)
        // picked without sorting the rest, and the bearings only for those kept
        let mut near: Vec<(f32, usize, PlanePose)> = candidates
            .filter_map(|(s, p)| {
                let (dx, dy) = (p.x - dst.x, p.y - dst.y);
                let dist = (dx * dx + dy * dy).sqrt();
                (dist < radius).then_some((dist, s, p))
            })
            .collect();
        let order = |a: &(f32, usize, PlanePose), b: &(f32, usize, PlanePose)| {
            a.0.total_cmp(&b.0).then(a.1.cmp(&b.1))
        };
        if self.k > 0 && near.len() > self.k {
            near.select_nth_unstable_by(self.k - 1, order);
        }
        near.truncate(self.k);
        near.sort_by(order);
        let e: Vec<(usize, EdgeFeatures)> = near
            .into_iter()
            .map(|(_, s, p)| {
                let r = relative(dst, p);
                (s, [r[0], r[1], r[2], 0.0, 0.0])
            })
            .collect();
        self.push_row(&e);
    }

    /// Slots per row that some row uses: one past the last unmasked slot of any row (at
    /// least 1).
    pub fn used(&self) -> usize {
        let k = self.k.max(1);
        self.mask
            .chunks(k)
            .map(|row| row.iter().rposition(|&m| m > 0.0).map_or(0, |j| j + 1))
            .max()
            .unwrap_or(0)
            .max(1)
    }

    /// [`Self::to_tensors`] without the trailing slots no row uses ([`Self::used`]): a
    /// masked slot adds nothing to an attention (its weight is exactly zero), so the layers
    /// give the same output without it and skip its embedding and projections.
    pub fn to_tensors_trimmed(&self, device: &Device) -> Slots {
        let used = self.used();
        if used >= self.k {
            return self.to_tensors(device);
        }
        let mut t = SlotBuilder::new(used, self.channels);
        for r in 0..self.rows() {
            let (a, c) = (r * self.k, self.channels);
            t.idx.extend_from_slice(&self.idx[a..a + used]);
            t.mask.extend_from_slice(&self.mask[a..a + used]);
            t.rel.extend_from_slice(&self.rel[a * c..(a + used) * c]);
        }
        t.to_tensors(device)
    }

    /// Moves the slots to the device.
    pub fn to_tensors(&self, device: &Device) -> Slots {
        let n = self.rows();
        Slots {
            idx: Tensor::<1, Int>::from_data(
                TensorData::new(self.idx.clone(), [n * self.k]),
                device,
            ),
            mask: Tensor::from_data(TensorData::new(self.mask.clone(), [n, self.k]), device),
            rel: Tensor::from_data(
                TensorData::new(self.rel.clone(), [n, self.k, self.channels]),
                device,
            ),
        }
    }
}

/// A uniform grid over poses for radius queries: [`PoseGrid::near`] yields every pose within
/// `radius` (and some a little farther), so `push_nearest` over it keeps exactly the rows a
/// scan over all poses keeps, in time proportional to the neighbourhood instead of the scene.
#[derive(Debug, Clone)]
pub struct PoseGrid {
    cell: f32,
    cells: std::collections::HashMap<(i32, i32), Vec<usize>>,
}

impl PoseGrid {
    pub fn new(poses: &[PlanePose], cell: f32) -> Self {
        let cell = if cell.is_finite() && cell > 0.0 {
            cell
        } else {
            1.0
        };
        let mut cells: std::collections::HashMap<(i32, i32), Vec<usize>> = Default::default();
        for (i, p) in poses.iter().enumerate() {
            cells.entry(Self::key(cell, p)).or_default().push(i);
        }
        PoseGrid { cell, cells }
    }

    fn key(cell: f32, p: &PlanePose) -> (i32, i32) {
        // `as` saturates, so far-away or non-finite poses land in edge cells, never overflow
        ((p.x / cell).floor() as i32, (p.y / cell).floor() as i32)
    }

    /// Indices of the poses in the cells within `radius` of `p` (a superset of the poses
    /// within `radius`); every index when the radius spans too many cells.
    pub fn near(&self, p: PlanePose, radius: f32) -> Vec<usize> {
        let reach = (radius / self.cell).ceil();
        if !(reach.is_finite() && reach < 64.0) || self.cells.len() < 4 {
            let mut all: Vec<usize> = self.cells.values().flatten().copied().collect();
            all.sort_unstable();
            return all;
        }
        let r = reach as i32;
        let (cx, cy) = Self::key(self.cell, &p);
        let mut out = Vec::new();
        for dx in -r..=r {
            for dy in -r..=r {
                if let Some(v) = self
                    .cells
                    .get(&(cx.saturating_add(dx), cy.saturating_add(dy)))
                {
                    out.extend_from_slice(v);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_queries_keep_the_rows_of_a_full_scan() {
        let mut poses = Vec::new();
        let mut z = 17u64;
        for _ in 0..400 {
            z = z
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let x = (z >> 33) as f32 / (1u64 << 31) as f32 * 300.0 - 150.0;
            z = z
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let y = (z >> 33) as f32 / (1u64 << 31) as f32 * 40.0 - 20.0;
            poses.push(PlanePose { x, y, heading: 0.3 });
        }
        let grid = PoseGrid::new(&poses, 10.0);
        for radius in [5.0f32, 10.0, 20.0, 1e9] {
            let (mut a, mut b) = (SlotBuilder::new(8, 3), SlotBuilder::new(8, 3));
            for d in poses.iter().step_by(7) {
                let all = poses.iter().copied().enumerate();
                a.push_nearest(*d, all, radius);
                let near = grid.near(*d, radius).into_iter().map(|j| (j, poses[j]));
                b.push_nearest(*d, near, radius);
            }
            assert_eq!(a.idx, b.idx, "radius {radius}");
            assert_eq!(a.rel, b.rel);
            assert!(a.mask.iter().any(|m| *m > 0.0));
        }
    }

    #[test]
    fn relative_features_match_hand_values() {
        // destination at origin facing +y; source 3 m ahead and 4 m to its right.
        let d = PlanePose {
            x: 0.0,
            y: 0.0,
            heading: std::f32::consts::FRAC_PI_2,
        };
        let s = PlanePose {
            x: 4.0,
            y: 3.0,
            heading: 0.0,
        };
        let r = relative(d, s);
        assert!((r[0] - 5.0).abs() < 1e-6);
        assert!((r[1] - (-4.0f32).atan2(3.0)).abs() < 1e-6);
        assert!((r[2] + std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    }

    /// The partial selection keeps the rows the full scan and sort kept: same sources, order
    /// and features, equal distances (ties) included.
    #[test]
    fn the_nearest_k_are_those_a_full_sort_keeps() {
        let mut z = 5u64;
        let mut next = || {
            z = z
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (z >> 40) as f32 / (1u64 << 24) as f32
        };
        for case in 0..50 {
            let k = 1 + case % 9;
            let d = PlanePose {
                x: next() * 10.0,
                y: next() * 10.0,
                heading: next() * 6.0 - 3.0,
            };
            // a lattice: many candidates at exactly equal distances
            let cands: Vec<(usize, PlanePose)> = (0..40)
                .map(|i| {
                    let p = PlanePose {
                        x: d.x + ((i % 7) as f32 - 3.0) * 2.0,
                        y: d.y + ((i / 7) as f32 - 3.0) * 2.0,
                        heading: next(),
                    };
                    (i, p)
                })
                .collect();
            let mut got = SlotBuilder::new(k, 3);
            got.push_nearest(d, cands.iter().copied(), 7.0);
            let mut near: Vec<(f32, usize, EdgeFeatures)> = cands
                .iter()
                .filter_map(|&(s, p)| {
                    let r = relative(d, p);
                    (r[0] < 7.0).then_some((r[0], s, [r[0], r[1], r[2], 0.0, 0.0]))
                })
                .collect();
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            near.truncate(k);
            let mut want = SlotBuilder::new(k, 3);
            let rows: Vec<(usize, EdgeFeatures)> =
                near.into_iter().map(|(_, s, f)| (s, f)).collect();
            want.push_row(&rows);
            assert_eq!(got.idx, want.idx, "case {case}");
            assert_eq!(got.mask, want.mask, "case {case}");
            assert_eq!(got.rel, want.rel, "case {case}");
        }
    }

    /// Trimming keeps every row's used slots and drops only the trailing slots no row uses.
    #[test]
    fn trimmed_slots_drop_only_the_slots_no_row_uses() {
        let device = crate::backend::default_device().expect("backend");
        let f = |x: f32| [x, x + 0.5, x + 0.25, 0.0, 0.0];
        let mut b = SlotBuilder::new(6, 3);
        b.push_row(&[(4, f(1.0)), (2, f(2.0))]);
        b.push_row(&[]);
        b.push_slots(&[(0, 1, f(3.0)), (2, 5, f(4.0))]);
        assert_eq!(b.used(), 3);
        let t = b.to_tensors_trimmed(&device);
        assert_eq!(t.k(), 3);
        let ints = |x: Tensor<1, Int>| x.into_data().convert::<i64>().try_to_vec::<i64>().unwrap();
        let floats = |x: Tensor<2>| x.into_data().convert::<f32>().try_to_vec::<f32>().unwrap();
        assert_eq!(ints(t.idx), vec![4, 2, 0, 0, 0, 0, 1, 0, 5]);
        assert_eq!(floats(t.mask), vec![1., 1., 0., 0., 0., 0., 1., 0., 1.]);
        let rel = t
            .rel
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .unwrap();
        assert_eq!(&rel[..3], &[1.0, 1.5, 1.25]);
        assert_eq!(&rel[24..27], &[4.0, 4.5, 4.25]);
        // no row with an edge: one masked slot stays
        let mut empty = SlotBuilder::new(4, 3);
        empty.push_row(&[]);
        assert_eq!(empty.to_tensors_trimmed(&device).k(), 1);
    }

    #[test]
    fn nearest_keeps_k_closest_inside_radius() {
        let mut b = SlotBuilder::new(2, 3);
        let d = PlanePose::default();
        let cands = [(7, 5.0), (8, 1.0), (9, 3.0), (10, 50.0)].map(|(i, x)| {
            (
                i,
                PlanePose {
                    x,
                    y: 0.0,
                    heading: 0.0,
                },
            )
        });
        b.push_nearest(d, cands.into_iter(), 10.0);
        assert_eq!(b.idx, vec![8, 9]);
        assert_eq!(b.mask, vec![1.0, 1.0]);
        let mut b = SlotBuilder::new(3, 3);
        b.push_nearest(d, cands.into_iter(), 4.0);
        assert_eq!(b.idx, vec![8, 9, 0]);
        assert_eq!(b.mask, vec![1.0, 1.0, 0.0]);
        assert_eq!(&b.rel[3..6], &[3.0, 0.0, 0.0]);
    }
}
