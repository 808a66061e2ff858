//! Lane-sorted IDM stepping: each lane keeps its vehicles front to back in flat arrays, so a
//! vehicle's leader is simply the previous entry and a step is one pass without allocation.

use super::IdmParams;
use crate::error::{Error, Result};

/// Vehicles on one lane, sorted by front-bumper position, frontmost first.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimLane {
    /// Lane length, m.
    pub length: f64,
    /// Vehicles leaving the end re-enter at the start (ring road); otherwise they drive off.
    pub periodic: bool,
    /// Front-bumper arc position, m.
    pub pos: Vec<f64>,
    /// Speed, m/s.
    pub speed: Vec<f64>,
    /// Vehicle length, m.
    pub veh_len: Vec<f64>,
    /// Desired speed, m/s.
    pub v0: Vec<f64>,
    /// Caller's vehicle ids, kept aligned with the other arrays.
    pub id: Vec<u32>,
}

impl SimLane {
    /// An empty lane.
    pub fn new(length: f64, periodic: bool) -> Self {
        SimLane {
            length,
            periodic,
            ..Default::default()
        }
    }

    /// Adds a vehicle; call [`LaneSim::sort`] (or keep insertion order front to back).
    pub fn push(&mut self, id: u32, pos: f64, speed: f64, veh_len: f64, v0: f64) {
        self.id.push(id);
        self.pos.push(pos);
        self.speed.push(speed);
        self.veh_len.push(veh_len);
        self.v0.push(v0);
    }

    /// Number of vehicles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether the lane is empty.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    fn sort_front_to_back(&mut self) {
        if self.pos.windows(2).all(|w| w[0] >= w[1]) {
            return;
        }
        let mut order: Vec<usize> = (0..self.len()).collect();
        order.sort_by(|&a, &b| self.pos[b].total_cmp(&self.pos[a]));
        let permute = |v: &mut Vec<f64>| *v = order.iter().map(|&i| v[i]).collect();
        permute(&mut self.pos);
        permute(&mut self.speed);
        permute(&mut self.veh_len);
        permute(&mut self.v0);
        self.id = order.iter().map(|&i| self.id[i]).collect();
    }
}

/// A multi-lane IDM simulation without lane changes.
#[derive(Debug, Clone)]
pub struct LaneSim {
    pub params: IdmParams,
    pub lanes: Vec<SimLane>,
    /// Step length, s.
    pub dt: f64,
    next: Vec<f64>,
}

impl LaneSim {
    /// A simulation of `lanes` (sorted here) stepping `dt` seconds.
    pub fn new(params: IdmParams, mut lanes: Vec<SimLane>, dt: f64) -> Result<Self> {
        params.validate()?;
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(Error::invalid("step length", format!("dt = {dt} s")));
        }
        for (i, l) in lanes.iter_mut().enumerate() {
            let n = l.len();
            if [l.speed.len(), l.veh_len.len(), l.v0.len(), l.id.len()] != [n; 4] {
                return Err(Error::invalid(
                    format!("lane {i}"),
                    "vehicle arrays differ in length",
                ));
            }
            if l.periodic && (l.length.is_nan() || l.length <= 0.0) {
                return Err(Error::invalid(
                    format!("lane {i}"),
                    "a ring needs a positive length",
                ));
            }
            l.sort_front_to_back();
        }
        let cap = lanes.iter().map(SimLane::len).max().unwrap_or(0);
        Ok(LaneSim {
            params,
            lanes,
            dt,
            next: Vec::with_capacity(cap),
        })
    }

    /// Total number of vehicles.
    pub fn vehicles(&self) -> usize {
        self.lanes.iter().map(SimLane::len).sum()
    }

    /// Re-sorts every lane front to back (after editing positions by hand).
    pub fn sort(&mut self) {
        self.lanes.iter_mut().for_each(SimLane::sort_front_to_back);
    }

    /// Advances every vehicle by one step; leaders are taken from the previous step.
    pub fn step(&mut self) {
        let (p, dt) = (self.params, self.dt);
        for lane in &mut self.lanes {
            step_lane(&p, dt, lane, &mut self.next);
        }
    }
}

fn step_lane(p: &IdmParams, dt: f64, lane: &mut SimLane, next: &mut Vec<f64>) {
    let n = lane.len();
    if n == 0 {
        return;
    }
    next.clear();
    // Frontmost vehicle: on a ring its leader is the rearmost one, one lap ahead.
    let first = if lane.periodic {
        let gap = lane.pos[n - 1] + lane.length - lane.veh_len[n - 1] - lane.pos[0];
        Some((gap, lane.speed[n - 1]))
    } else {
        None
    };
    next.push(p.next_speed(lane.speed[0], lane.v0[0], first, dt));
    for i in 1..n {
        let gap = lane.pos[i - 1] - lane.veh_len[i - 1] - lane.pos[i];
        next.push(p.next_speed(
            lane.speed[i],
            lane.v0[i],
            Some((gap, lane.speed[i - 1])),
            dt,
        ));
    }
    let mut sorted = true;
    for (i, &v) in next.iter().enumerate() {
        lane.pos[i] += p.advance(lane.speed[i], v, dt);
        lane.speed[i] = v;
        if i > 0 && lane.pos[i] > lane.pos[i - 1] {
            sorted = false;
        }
    }
    if lane.periodic {
        // Vehicles past the end wrap to the start and become the rearmost.
        let wrapped = lane.pos.iter().take_while(|&&x| x >= lane.length).count();
        if wrapped > 0 {
            for x in &mut lane.pos[..wrapped] {
                *x -= lane.length;
            }
            lane.pos.rotate_left(wrapped);
            lane.speed.rotate_left(wrapped);
            lane.veh_len.rotate_left(wrapped);
            lane.v0.rotate_left(wrapped);
            lane.id.rotate_left(wrapped);
        }
    } else {
        let gone = lane.pos.iter().take_while(|&&x| x >= lane.length).count();
        if gone > 0 {
            lane.pos.drain(..gone);
            lane.speed.drain(..gone);
            lane.veh_len.drain(..gone);
            lane.v0.drain(..gone);
            lane.id.drain(..gone);
        }
    }
    if !sorted {
        lane.sort_front_to_back();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ring of `n` equally spaced vehicles at speed `v`, one of them slowed to `v_slow`.
    fn ring(n: usize, length: f64, v: f64, v_slow: f64) -> LaneSim {
        let params = IdmParams {
            v0: 30.0,
            t: 1.5,
            s0: 2.0,
            a: 0.73,
            b: 1.67,
            ..IdmParams::default()
        };
        let mut lane = SimLane::new(length, true);
        for i in 0..n {
            let speed = if i == 0 { v_slow } else { v };
            lane.push(
                i as u32,
                length - i as f64 * length / n as f64 - 1.0,
                speed,
                5.0,
                30.0,
            );
        }
        LaneSim::new(params, vec![lane], 0.1).unwrap()
    }

    #[test]
    fn uniform_ring_stays_uniform_and_open_road_drains() {
        let mut sim = ring(10, 500.0, 10.0, 10.0);
        for _ in 0..100 {
            sim.step();
        }
        let s = &sim.lanes[0].speed;
        let (lo, hi) = s
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        assert!(hi - lo < 1e-9, "speeds spread {lo}..{hi}");
        assert!(lo > 10.0, "free-ish ring accelerates, got {lo}");

        let mut lane = SimLane::new(100.0, false);
        lane.push(7, 90.0, 20.0, 4.5, 30.0);
        lane.push(8, 50.0, 20.0, 4.5, 30.0);
        let mut sim = LaneSim::new(IdmParams::default(), vec![lane], 0.1).unwrap();
        for _ in 0..10 {
            sim.step();
        }
        assert_eq!(
            sim.lanes[0].id,
            vec![8],
            "the front vehicle drove off the end"
        );
    }

    /// Speed field on a 1 m grid around the ring (each cell: the nearest vehicle behind it).
    fn speed_field(l: &SimLane) -> Vec<f64> {
        let cells = l.length as usize;
        (0..cells)
            .map(|c| {
                // Sorted front to back: the first vehicle at or behind x, else (wrapping) the
                // frontmost one.
                let x = c as f64;
                l.speed[l.pos.iter().position(|&p| p <= x).unwrap_or(0)]
            })
            .collect()
    }

    #[test]
    fn stop_and_go_wave_travels_upstream() {
        // 60 vehicles on a 1.2 km ring (gap 15 m, equilibrium ≈ 8.6 m/s: string-unstable).
        let (n, length) = (60, 1200.0);
        let mut sim = ring(n, length, 8.6, 0.0);
        let lag_steps = 20; // 2 s between compared speed fields
        let mut fields = Vec::new();
        for step in 0..6000 {
            sim.step();
            if step >= 3000 && step % lag_steps == 0 {
                fields.push(speed_field(&sim.lanes[0]));
            }
        }
        let l = &sim.lanes[0];
        let vmin = l.speed.iter().cloned().fold(f64::MAX, f64::min);
        let vmax = l.speed.iter().cloned().fold(f64::MIN, f64::max);
        assert!(
            vmin < 2.0 && vmax > 12.0,
            "stop-and-go expected, speeds {vmin}..{vmax}"
        );
        // Shift (m) that best maps each speed field onto the next one 2 s later.
        let cells = fields[0].len() as i64;
        let mut shifts = Vec::new();
        for w in fields.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            let ma = a.iter().sum::<f64>() / cells as f64;
            let mb = b.iter().sum::<f64>() / cells as f64;
            let best = (-40i64..=40)
                .map(|s| {
                    let c: f64 = (0..cells)
                        .map(|x| {
                            (a[x as usize] - ma) * (b[(x + s).rem_euclid(cells) as usize] - mb)
                        })
                        .sum();
                    (s, c)
                })
                .fold(
                    (0, f64::MIN),
                    |best, sc| if sc.1 > best.1 { sc } else { best },
                );
            shifts.push(best.0 as f64);
        }
        let wave_speed =
            shifts.iter().sum::<f64>() / shifts.len() as f64 / (lag_steps as f64 * 0.1);
        assert!(
            (-8.0..-1.5).contains(&wave_speed),
            "wave speed {wave_speed} m/s (upstream is negative)"
        );
        // No vehicle ever drove through another.
        for w in l.pos.windows(2) {
            assert!(w[0] >= w[1]);
        }
    }
}
