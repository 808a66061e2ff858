//! Interaction features (docs/wosac.md §4.5–4.7): signed distance to the nearest object (rounded
//! rectangles), collision indication, and time to collision with the vehicle in front.

use super::kinematic::planar_speed;
use crate::metrics::scene::SceneTensors;
use crate::scenario::ObjectType;

/// Distance given to invalid and self pairs, metres.
pub const EXTREMELY_LARGE_DISTANCE: f32 = 1e10;
/// Share of the shorter box side that is rounded off (2024+ configs).
pub const CORNER_ROUNDING_FACTOR: f32 = 0.7;
/// A signed distance below this is a collision.
pub const COLLISION_DISTANCE_THRESHOLD: f32 = 0.0;
/// Time to collision when nothing is being closed in on, seconds.
pub const MAXIMUM_TIME_TO_COLLISION: f32 = 5.0;
const MAX_HEADING_DIFF: f32 = 1.308_997; // 75°
const MAX_HEADING_DIFF_SMALL_OVERLAP: f32 = 0.174_532_92; // 10°
const SMALL_OVERLAP_THRESHOLD: f32 = 0.5;

/// A box in the ground plane: centre, length along the heading, width across it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Box2 {
    pub cx: f32,
    pub cy: f32,
    pub length: f32,
    pub width: f32,
    pub heading: f32,
}

impl Box2 {
    /// Corners counter-clockwise: front-left, rear-left, rear-right, front-right.
    pub fn corners(&self) -> [[f32; 2]; 4] {
        let (s, c) = self.heading.sin_cos();
        let (hl, hw) = (self.length / 2.0, self.width / 2.0);
        [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]
            .map(|(lx, ly)| [c * lx - s * ly + self.cx, s * lx + c * ly + self.cy])
    }

    /// The same box with its sides shortened by `2·shrink`.
    pub fn shrunk(&self, shrink: f32) -> Box2 {
        Box2 {
            length: self.length - 2.0 * shrink,
            width: self.width - 2.0 * shrink,
            ..*self
        }
    }
}

fn cross(a: [f32; 2], b: [f32; 2]) -> f32 {
    a[0] * b[1] - a[1] * b[0]
}

/// Index of the lowest corner (first on ties) and the unit direction of the edge leaving it.
fn downmost_edge(p: &[[f32; 2]; 4]) -> (usize, [f32; 2]) {
    let mut i = 0;
    for k in 1..4 {
        if p[k][1] < p[i][1] {
            i = k;
        }
    }
    let e = p[(i + 1) % 4];
    let d = [e[0] - p[i][0], e[1] - p[i][1]];
    let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
    (i, [d[0] / len, d[1] / len])
}

/// Minkowski sum of two counter-clockwise rectangles as an 8-vertex counter-clockwise polygon.
fn minkowski_sum(a: &[[f32; 2]; 4], b: &[[f32; 2]; 4]) -> [[f32; 2]; 8] {
    const ORDER_1: [usize; 8] = [0, 0, 1, 1, 2, 2, 3, 3];
    const ORDER_2: [usize; 8] = [0, 1, 1, 2, 2, 3, 3, 0];
    let (sa, da) = downmost_edge(a);
    let (sb, db) = downmost_edge(b);
    let (oa, ob) = if cross(da, db) >= 0.0 {
        (ORDER_2, ORDER_1)
    } else {
        (ORDER_1, ORDER_2)
    };
    std::array::from_fn(|k| {
        let pa = a[(oa[k] + sa) % 4];
        let pb = b[(ob[k] + sb) % 4];
        [pa[0] + pb[0], pa[1] + pb[1]]
    })
}

/// Signed distance from the origin to a counter-clockwise convex polygon (negative inside).
fn signed_distance_from_origin(poly: &[[f32; 2]; 8]) -> f32 {
    let mut inside = true;
    let mut best = f32::INFINITY;
    for i in 0..8 {
        let v = poly[i];
        let w = poly[(i + 1) % 8];
        let t = [w[0] - v[0], w[1] - v[1]];
        let len = (t[0] * t[0] + t[1] * t[1]).sqrt();
        let tu = [t[0] / len, t[1] / len];
        let normal = [-tu[1], tu[0]];
        let q = [-v[0], -v[1]];
        let perp = -normal[0] * q[0] - normal[1] * q[1];
        // NaN (degenerate edge) is not "<= 0", as in the reference.
        inside &= perp <= 0.0;
        let proj = (tu[0] * q[0] + tu[1] * q[1]) / len;
        if (0.0..=1.0).contains(&proj) {
            best = best.min(perp.abs());
        }
        best = best.min((q[0] * q[0] + q[1] * q[1]).sqrt());
    }
    if inside { -best } else { best }
}

/// Signed distance between two sharp rectangles: separation, or minus the penetration depth.
pub fn box_distance(a: &Box2, b: &Box2) -> f32 {
    let ca = a.corners();
    let cb = b.corners().map(|p| [-p[0], -p[1]]);
    signed_distance_from_origin(&minkowski_sum(&ca, &cb))
}

/// Signed distance between two boxes whose corners are rounded by `factor · min(L, W) / 2`.
pub fn rounded_box_distance(a: &Box2, b: &Box2, factor: f32) -> f32 {
    let ra = a.length.min(a.width) * factor / 2.0;
    let rb = b.length.min(b.width) * factor / 2.0;
    box_distance(&a.shrunk(ra), &b.shrunk(rb)) - ra - rb
}

fn box_at(s: &SceneTensors, o: usize, t: usize) -> Box2 {
    let i = s.at(o, t);
    Box2 {
        cx: s.x[i],
        cy: s.y[i],
        length: s.length[o],
        width: s.width[o],
        heading: s.heading[i],
    }
}

/// Distance from each evaluated object to its nearest other sim agent at every future step,
/// `[e · n_future + f]`; `1e10` where the object is invalid or nothing else is valid.
pub fn distance_to_nearest_object(s: &SceneTensors) -> Vec<f32> {
    let nf = s.n_future();
    let start = s.future_start();
    let mut out = vec![EXTREMELY_LARGE_DISTANCE; s.n_eval * nf];
    let half_diag: Vec<f32> = (0..s.n_objects)
        .map(|o| 0.5 * (s.length[o] * s.length[o] + s.width[o] * s.width[o]).sqrt())
        .collect();
    for f in 0..nf {
        let t = start + f;
        for e in 0..s.n_eval {
            if !s.valid[s.at(e, t)] {
                continue;
            }
            let be = box_at(s, e, t);
            let mut best = EXTREMELY_LARGE_DISTANCE;
            for o in 0..s.n_objects {
                if o == e || !s.valid[s.at(o, t)] {
                    continue;
                }
                let i = s.at(o, t);
                let (dx, dy) = (s.x[i] - be.cx, s.y[i] - be.cy);
                // The rounded boxes lie inside the full boxes: skip pairs that cannot win.
                let lower = (dx * dx + dy * dy).sqrt() - half_diag[e] - half_diag[o];
                if lower - 0.01 > best {
                    continue;
                }
                let d = rounded_box_distance(&be, &box_at(s, o, t), CORNER_ROUNDING_FACTOR);
                best = best.min(d);
            }
            out[e * nf + f] = best;
        }
    }
    out
}

/// Collision indication per evaluated object and future step: distance < 0.
pub fn collision_per_step(distances: &[f32]) -> Vec<bool> {
    distances
        .iter()
        .map(|d| *d < COLLISION_DISTANCE_THRESHOLD)
        .collect()
}

/// Time to collision with the object in front, per evaluated object and future step
/// `[e · n_future + f]`, capped at 5 s. Headings are compared unwrapped, speeds are 2D central
/// differences, only the other object's validity is checked.
pub fn time_to_collision(s: &SceneTensors) -> Vec<f32> {
    let nf = s.n_future();
    let start = s.future_start();
    let speeds: Vec<Vec<f32>> = (0..s.n_objects)
        .map(|o| planar_speed(s.x_of(o), s.y_of(o)))
        .collect();
    let mut out = vec![MAXIMUM_TIME_TO_COLLISION; s.n_eval * nf];
    for f in 0..nf {
        let t = start + f;
        for e in 0..s.n_eval {
            let ie = s.at(e, t);
            let (xe, ye, he) = (s.x[ie], s.y[ie], s.heading[ie]);
            let (sin_e, cos_e) = he.sin_cos();
            let (le, we) = (s.length[e], s.width[e]);
            let mut chosen: Option<(f32, usize)> = None;
            for o in 0..s.n_objects {
                let io = s.at(o, t);
                if o == e || !s.valid[io] {
                    continue;
                }
                let dh = (s.heading[io] - he).abs();
                if dh > MAX_HEADING_DIFF {
                    continue;
                }
                let (sin_d, cos_d) = dh.sin_cos();
                let (lo2, wo2) = (s.length[o] / 2.0, s.width[o] / 2.0);
                let long_off = lo2 * cos_d.abs() + wo2 * sin_d.abs();
                let lat_off = lo2 * sin_d.abs() + wo2 * cos_d.abs();
                let (dx, dy) = (s.x[io] - xe, s.y[io] - ye);
                let rx = cos_e * dx + sin_e * dy;
                let ry = -sin_e * dx + cos_e * dy;
                let long_dist = rx - le / 2.0 - long_off;
                let lat_overlap = ry.abs() - we / 2.0 - lat_off;
                let followed = long_dist > 0.0
                    && lat_overlap < 0.0
                    && (lat_overlap < -SMALL_OVERLAP_THRESHOLD
                        || dh <= MAX_HEADING_DIFF_SMALL_OVERLAP);
                if followed && chosen.is_none_or(|(d, _)| long_dist < d) {
                    chosen = Some((long_dist, o));
                }
            }
            if let Some((dist, o)) = chosen {
                let rel = speeds[e][t] - speeds[o][t];
                if rel > 0.0 {
                    out[e * nf + f] = (dist / rel).min(MAXIMUM_TIME_TO_COLLISION);
                }
            }
        }
    }
    out
}

/// Whether each evaluated object is a vehicle (the TTC and traffic-light masks).
pub fn is_vehicle(s: &SceneTensors) -> Vec<bool> {
    s.object_type[..s.n_eval]
        .iter()
        .map(|t| *t == ObjectType::Vehicle)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bx(cx: f32, cy: f32, length: f32, width: f32, heading: f32) -> Box2 {
        Box2 {
            cx,
            cy,
            length,
            width,
            heading,
        }
    }

    #[test]
    fn sharp_box_distance_hand_cases() {
        let pi = std::f32::consts::PI;
        let cases = [
            (bx(0., 0., 2., 1., 0.), bx(3., 0., 4., 1., 0.), 0.0),
            (bx(0., 0., 1., 1., 0.), bx(0., 1.5, 1., 2., 0.), 0.0),
            (bx(0., 0., 2., 1., pi / 2.), bx(1., 0., 1., 1., 0.), 0.0),
            (bx(6., 0., 2., 1., pi), bx(-6., 0., 2., 1., 0.), 10.0),
        ];
        for (a, b, want) in cases {
            let d = box_distance(&a, &b);
            assert!((d - want).abs() < 1e-5, "{a:?} {b:?}: {d}");
            let d = rounded_box_distance(&a, &b, 0.0);
            assert!((d - want).abs() < 1e-5);
        }
    }

    #[test]
    fn rounding_factor_hand_cases() {
        let a = bx(0., 0., 2., 2., 0.);
        let b = bx(4., 3., 6., 4., 0.);
        assert!(rounded_box_distance(&a, &b, 0.0).abs() < 1e-5);
        let d1 = rounded_box_distance(&a, &b, 1.0);
        assert!((d1 - (18f32.sqrt() - 3.0)).abs() < 1e-5, "{d1}");
        let d05 = rounded_box_distance(&a, &b, 0.5);
        assert!((d05 - (4.5f32.sqrt() - 1.5)).abs() < 1e-5, "{d05}");
    }

    #[test]
    fn overlapping_boxes_have_negative_distance() {
        // 4×2 boxes side by side, 1.5 m apart centre to centre: overlap 0.5 m (sharp).
        let a = bx(0., 0., 4., 2., 0.);
        let b = bx(0., 1.5, 4., 2., 0.);
        assert!((box_distance(&a, &b) + 0.5).abs() < 1e-5);
        assert!(rounded_box_distance(&a, &b, CORNER_ROUNDING_FACTOR) < 0.0);
        // Rotated overlap is also detected.
        let c = bx(1.0, 1.0, 4., 2., 0.8);
        assert!(box_distance(&a, &c) < 0.0);
    }

    fn scene(boxes: &[(f32, f32, f32, f32, f32)], speeds: &[f32], n_eval: usize) -> SceneTensors {
        // Each object moves along its heading at the given speed; 3 steps, current step 0.
        let n = boxes.len();
        let n_steps = 3;
        let mut s = SceneTensors {
            n_objects: n,
            n_steps,
            n_eval,
            current_index: 0,
            ids: (0..n as i32).collect(),
            object_type: vec![ObjectType::Vehicle; n],
            x: vec![],
            y: vec![],
            z: vec![0.0; n * n_steps],
            heading: vec![],
            valid: vec![true; n * n_steps],
            length: boxes.iter().map(|b| b.2).collect(),
            width: boxes.iter().map(|b| b.3).collect(),
            height: vec![1.5; n],
        };
        for (b, v) in boxes.iter().zip(speeds) {
            for t in 0..n_steps {
                let d = v * 0.1 * (t as f32 - 1.0);
                s.x.push(b.0 + d * b.4.cos());
                s.y.push(b.1 + d * b.4.sin());
                s.heading.push(b.4);
            }
        }
        s
    }

    #[test]
    fn ttc_grid_hand_case() {
        // Unit boxes on a 3 m grid, rows of three, speeds [10, 6, 1] per row.
        let mut boxes = vec![];
        let mut speeds = vec![];
        for row in 0..3 {
            for (col, v) in [10.0, 6.0, 1.0].into_iter().enumerate() {
                boxes.push((3.0 * col as f32, 3.0 * row as f32, 1.0, 1.0, 0.0));
                speeds.push(v);
            }
        }
        let s = scene(&boxes, &speeds, 9);
        let ttc = time_to_collision(&s);
        // Future step 0 is global step 1 (the middle one, where speeds are defined).
        for row in 0..3 {
            let got: Vec<f32> = (0..3).map(|c| ttc[(row * 3 + c) * 2]).collect();
            for (g, w) in got.iter().zip([2.0 / 4.0, 2.0 / 5.0, 5.0]) {
                assert!((g - w).abs() < 1e-3, "row {row}: {got:?}");
            }
        }
        // The last step has NaN speeds: always the maximum.
        assert!(ttc.iter().skip(1).step_by(2).all(|v| *v == 5.0));
    }

    #[test]
    fn ttc_lined_up_hand_case() {
        let boxes: Vec<_> = [0.0, 5.0, 10.0, 15.0]
            .iter()
            .map(|x| (*x, 0.0, 4.0, 2.0, 0.0))
            .collect();
        let s = scene(&boxes, &[6.0, 10.0, 3.0, 1.0], 4);
        let ttc = time_to_collision(&s);
        let got: Vec<f32> = (0..4).map(|e| ttc[e * 2]).collect();
        for (g, w) in got.iter().zip([5.0, 1.0 / 7.0, 1.0 / 2.0, 5.0]) {
            assert!((g - w).abs() < 1e-3, "{got:?}");
        }
    }

    #[test]
    fn follower_closing_at_known_speed() {
        // Follower 20 m behind (bumper gap 15.5 m), closing at 5 m/s → 3.1 s; opposite heading
        // and an invalid leader are not followed.
        let boxes = [
            (0.0, 0.0, 4.5, 2.0, 0.3),
            (20.0 * 0.3f32.cos(), 20.0 * 0.3f32.sin(), 4.5, 2.0, 0.3),
        ];
        let s = scene(&boxes, &[15.0, 10.0], 1);
        let ttc = time_to_collision(&s);
        assert!((ttc[0] - 15.5 / 5.0).abs() < 1e-3, "{}", ttc[0]);
        let mut inv = s.clone();
        let i = inv.at(1, 1);
        inv.valid[i] = false;
        assert_eq!(time_to_collision(&inv)[0], 5.0);
        let mut opposite = s.clone();
        for t in 0..3 {
            let i = opposite.at(1, t);
            opposite.heading[i] += std::f32::consts::PI;
        }
        assert_eq!(time_to_collision(&opposite)[0], 5.0);
    }

    #[test]
    fn nearest_object_and_collision() {
        let boxes = [
            (0.0, 0.0, 4.0, 2.0, 0.0),
            (0.0, 1.5, 4.0, 2.0, 0.0),
            (30.0, 0.0, 4.0, 2.0, 0.0),
        ];
        let s = scene(&boxes, &[0.0, 0.0, 0.0], 3);
        let d = distance_to_nearest_object(&s);
        assert!(d[0] < 0.0 && d[2] < 0.0, "{d:?}");
        let far = d[4];
        let want = rounded_box_distance(
            &bx(30.0, 0.0, 4.0, 2.0, 0.0),
            &bx(0.0, 0.0, 4.0, 2.0, 0.0),
            CORNER_ROUNDING_FACTOR,
        )
        .min(rounded_box_distance(
            &bx(30.0, 0.0, 4.0, 2.0, 0.0),
            &bx(0.0, 1.5, 4.0, 2.0, 0.0),
            CORNER_ROUNDING_FACTOR,
        ));
        assert!(
            (far - want).abs() < 1e-4 && (far - 26.0).abs() < 0.1,
            "{far}"
        );
        assert_eq!(
            collision_per_step(&d),
            [true, true, true, true, false, false]
        );
        let mut inv = s.clone();
        let i = inv.at(0, 1);
        inv.valid[i] = false;
        let d = distance_to_nearest_object(&inv);
        assert_eq!(d[0], EXTREMELY_LARGE_DISTANCE);
        assert!(d[2] > 25.0); // object 1's nearest is now far away
    }
}
