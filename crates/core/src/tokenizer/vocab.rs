//! The motion vocabulary: k-disks clustering of 0.5 s vehicle motions (docs/smart.md §2.2) and the
//! contour matching criterion (§2.4).
//!
//! k-disks: the stationary motion is the first centre; every further centre is a uniformly random
//! uncovered sample; its disk (all uncovered samples whose mean corner distance to the centre is
//! within the tolerance) becomes one token, the element-wise mean of the disk's motions. The
//! tolerance starts at [`VocabConfig::disk_radius`] and grows until the tokens cover
//! [`VocabConfig::coverage`] of the samples, so rare fast motions (36 m/s freeway traffic) get
//! tokens too. Each sampled motion is also added once from a slightly perturbed start pose,
//! steering back to the observed end ([`jitter`]): closed-loop matching always starts from such
//! an offset pose, and clean data (synthetic, smoothed tracks) otherwise lacks the small
//! correction motions, so accumulated poses drift (held-out synthetic freeway: p95 0.35 m
//! without, 0.07 m with). A grid over the end positions keeps each disk query local: a build is
//! O(samples + tokens · disk) per radius tried, not O(samples · tokens).

use super::prepare::{TokenizeOptions, prepare_track};
use super::{PlanePose, STEPS_PER_TOKEN, TOKEN_SECONDS, VEHICLE_BOX};
use crate::error::{Error, Result};
use crate::geometry::wrap_angle;
use crate::scenario::{ObjectType, Scenario};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::sync::OnceLock;

/// One motion token: poses reached after steps 1..=5, in the frame of the start pose
/// (x forward, y left).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MotionToken {
    pub poses: [PlanePose; STEPS_PER_TOKEN],
}

impl MotionToken {
    /// The motion that stays in place.
    pub fn stationary() -> Self {
        MotionToken {
            poses: [PlanePose::default(); STEPS_PER_TOKEN],
        }
    }

    /// Pose after the last step (in the start frame).
    pub fn end(&self) -> PlanePose {
        self.poses[STEPS_PER_TOKEN - 1]
    }
}

/// Settings of [`MotionVocab::build`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct VocabConfig {
    /// Number of tokens (the model's output classes).
    pub size: usize,
    /// Smallest k-disks tolerance, metres of mean corner distance (CAT-K: 0.05).
    pub disk_radius: f32,
    /// Most 0.5 s motions sampled from the data (reservoir sampling, seeded).
    pub max_samples: usize,
    pub seed: u64,
    /// Fraction of the sampled motions the tokens must cover; the tolerance grows until they do.
    pub coverage: f32,
    /// Motions faster than this (m/s) are treated as tracking errors and not sampled.
    pub max_sample_speed: f32,
    /// Matching box: length, width in metres (docs/smart.md §2.1 vehicle box).
    pub box_size: [f32; 2],
    /// Vehicles with fewer valid steps are not sampled (CAT-K: 30).
    pub min_valid_steps: usize,
    /// Extra copies of every sampled motion that start from a perturbed pose and steer back to
    /// the observed end pose: the corrections closed-loop matching needs (see [`jitter`]).
    pub jitter_copies: usize,
    /// Standard deviation of the start perturbation: forward (m), lateral (m), heading (rad).
    pub start_jitter: [f32; 3],
}

impl Default for VocabConfig {
    fn default() -> Self {
        VocabConfig {
            size: 512,
            disk_radius: 0.05,
            max_samples: 100_000,
            seed: 2,
            coverage: 0.999,
            max_sample_speed: 50.0,
            box_size: VEHICLE_BOX,
            min_valid_steps: 10,
            jitter_copies: 1,
            start_jitter: [0.1, 0.05, 0.01],
        }
    }
}

impl VocabConfig {
    /// Checks ranges; the error names the bad field.
    pub fn validate(&self) -> Result<()> {
        let bad =
            |what: &str, why: String| Err(Error::invalid(format!("vocab config {what}"), why));
        if self.size == 0 {
            return bad("size", "must be at least 1".into());
        }
        if !(self.disk_radius.is_finite() && self.disk_radius > 0.0) {
            return bad(
                "disk_radius",
                format!("{} is not a positive length", self.disk_radius),
            );
        }
        if self.max_samples == 0 {
            return bad("max_samples", "must be at least 1".into());
        }
        if !(self.coverage > 0.0 && self.coverage <= 1.0) {
            return bad("coverage", format!("{} is not in (0, 1]", self.coverage));
        }
        if !(self.max_sample_speed.is_finite() && self.max_sample_speed > 0.0) {
            return bad(
                "max_sample_speed",
                format!("{} is not positive", self.max_sample_speed),
            );
        }
        if !self.box_size.iter().all(|v| v.is_finite() && *v > 0.0) {
            return bad(
                "box_size",
                format!("{:?} is not two positive lengths", self.box_size),
            );
        }
        if !self.start_jitter.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return bad(
                "start_jitter",
                format!("{:?} is not three sigmas ≥ 0", self.start_jitter),
            );
        }
        Ok(())
    }
}

/// A motion as seen from a start pose perturbed by `delta` (in the start frame): it begins at
/// the identity, ends at the observed end pose, and removes the offset linearly over the steps.
/// Closed-loop matching starts every token from such an offset pose (the accumulated tokens are
/// never exactly on the data), so these motions are the ones it looks for.
pub fn jitter(
    motion: &[PlanePose; STEPS_PER_TOKEN],
    delta: PlanePose,
) -> [PlanePose; STEPS_PER_TOKEN] {
    std::array::from_fn(|f| {
        let w = 1.0 - (f + 1) as f32 / STEPS_PER_TOKEN as f32;
        let residual = PlanePose::new(w * delta.x, w * delta.y, w * delta.heading);
        delta.to_local(motion[f].compose(residual))
    })
}

/// What a built vocabulary is: its tokens and how they were made.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MotionVocab {
    pub tokens: Vec<MotionToken>,
    pub config: VocabConfig,
    /// The k-disks tolerance the build ended with, metres of mean corner distance.
    pub disk_radius_used: f32,
    /// Motions the clustering saw.
    pub samples: usize,
    /// Fraction of those motions inside some token's disk.
    pub coverage_reached: f32,
    /// Last-frame contours of the tokens in the start frame (derived; rebuilt after loading).
    #[serde(skip)]
    end_contours: OnceLock<Vec<[[f32; 2]; 4]>>,
}

impl PartialEq for MotionVocab {
    fn eq(&self, o: &Self) -> bool {
        self.tokens == o.tokens
            && self.config == o.config
            && self.disk_radius_used == o.disk_radius_used
            && self.samples == o.samples
            && self.coverage_reached == o.coverage_reached
    }
}

impl MotionVocab {
    /// A vocabulary from explicit tokens (token 0 should be the stationary one).
    pub fn from_tokens(tokens: Vec<MotionToken>, config: VocabConfig) -> Result<Self> {
        let v = MotionVocab {
            tokens,
            disk_radius_used: config.disk_radius,
            config,
            samples: 0,
            coverage_reached: 0.0,
            end_contours: OnceLock::new(),
        };
        v.validate()?;
        Ok(v)
    }

    /// k-disks over the 0.5 s vehicle motions of `scenarios`; deterministic for a seed.
    pub fn build(scenarios: &[Scenario], cfg: &VocabConfig) -> Result<Self> {
        cfg.validate()?;
        let samples = collect_samples(scenarios, cfg);
        if samples.len() <= 1 {
            return Err(Error::invalid(
                "motion vocabulary",
                "the scenarios contain no vehicle with a fully observed 0.5 s motion",
            ));
        }
        let pool = SamplePool::new(samples, cfg.box_size);
        let need = ((1.0 - cfg.coverage as f64) * pool.len() as f64).floor() as usize;
        let mut radius = cfg.disk_radius;
        let mut run = pool.k_disks(cfg.size, radius, cfg.seed);
        if run.uncovered > need {
            // Grow geometrically until covered, then bisect (log scale) between fail and success.
            let mut lo = radius;
            for _ in 0..60 {
                lo = radius;
                radius *= 1.6;
                run = pool.k_disks(cfg.size, radius, cfg.seed);
                if run.uncovered <= need {
                    break;
                }
            }
            let mut hi = radius;
            for _ in 0..10 {
                let mid = (lo * hi).sqrt();
                let r = pool.k_disks(cfg.size, mid, cfg.seed);
                if r.uncovered <= need {
                    hi = mid;
                    run = r;
                } else {
                    lo = mid;
                }
            }
            radius = hi;
        }
        let vocab = MotionVocab {
            coverage_reached: 1.0 - run.uncovered as f32 / pool.len() as f32,
            tokens: run.tokens,
            config: cfg.clone(),
            disk_radius_used: radius,
            samples: pool.len(),
            end_contours: OnceLock::new(),
        };
        vocab.validate()?;
        Ok(vocab)
    }

    /// Number of tokens.
    pub fn len(&self) -> usize {
        self.tokens.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tokens.is_empty()
    }

    /// Pretty JSON (what [`MotionVocab::save`] writes).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("vocabulary serializes")
    }

    /// Parses and checks a vocabulary written by [`MotionVocab::to_json`].
    pub fn from_json(s: &str) -> Result<Self> {
        let v: MotionVocab = serde_json::from_str(s)
            .map_err(|e| Error::invalid("motion vocabulary JSON", e.to_string()))?;
        v.validate()?;
        Ok(v)
    }

    /// Writes the JSON atomically.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        crate::io::write_atomic(path.as_ref(), self.to_json().as_bytes())
    }

    /// Reads a vocabulary file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let s = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_json(&s).map_err(|e| Error::invalid(path.display().to_string(), e.to_string()))
    }

    fn validate(&self) -> Result<()> {
        self.config.validate()?;
        if self.tokens.is_empty() {
            return Err(Error::invalid("motion vocabulary", "has no tokens"));
        }
        if let Some(i) = self
            .tokens
            .iter()
            .position(|t| !t.poses.iter().all(|p| p.is_finite()))
        {
            return Err(Error::invalid(
                "motion vocabulary",
                format!("token {i} has a non-finite pose"),
            ));
        }
        Ok(())
    }

    /// The 5 poses of `token` composed with the start pose `from` (scenario frame).
    /// Panics if `token >= len()`.
    pub fn apply(&self, token: usize, from: PlanePose) -> [PlanePose; STEPS_PER_TOKEN] {
        self.tokens[token].poses.map(|p| from.compose(p))
    }

    /// The pose `token` ends at when started from `from`.
    pub fn end_pose(&self, token: usize, from: PlanePose) -> PlanePose {
        from.compose(self.tokens[token].end())
    }

    /// The token whose end contour, started from `from`, is nearest (sum of corner distances)
    /// to the contour of `target`'s last pose (docs/smart.md §2.4; only the last frame is matched).
    pub fn nearest(&self, from: PlanePose, target: &[PlanePose; STEPS_PER_TOKEN]) -> usize {
        self.nearest_end(from, target[STEPS_PER_TOKEN - 1])
    }

    /// [`MotionVocab::nearest`] given only the target end pose.
    pub fn nearest_end(&self, from: PlanePose, end: PlanePose) -> usize {
        let [l, w] = self.config.box_size;
        let local = from.to_local(end);
        let target = local.contour(l, w);
        let contours = self.end_contours();
        // The box centre is the mean of the corners, so the summed corner distance is at least
        // 4 × the centre distance: start from the nearest centre and skip tokens whose bound
        // already exceeds the best distance (same result as the full scan, ties to lower ids).
        let centre_d2 = |t: &MotionToken| {
            let e = t.end();
            (e.x - local.x).powi(2) + (e.y - local.y).powi(2)
        };
        let mut seed = (0, f32::INFINITY);
        for (i, t) in self.tokens.iter().enumerate() {
            let b = centre_d2(t);
            if b < seed.1 {
                seed = (i, b);
            }
        }
        let mut best = (seed.0, super::contour_distance(&contours[seed.0], &target));
        for (i, (t, c)) in self.tokens.iter().zip(contours).enumerate() {
            if 16.0 * centre_d2(t) > best.1 * best.1 {
                continue;
            }
            let d = super::contour_distance(c, &target);
            if d < best.1 || (d == best.1 && i < best.0) {
                best = (i, d);
            }
        }
        best.0
    }

    /// The `k` tokens nearest to `end` from `from`, nearest first, with their contour distances.
    pub fn nearest_k(&self, from: PlanePose, end: PlanePose, k: usize) -> Vec<(usize, f32)> {
        let [l, w] = self.config.box_size;
        let target = from.to_local(end).contour(l, w);
        let mut all: Vec<(usize, f32)> = self
            .end_contours()
            .iter()
            .map(|c| super::contour_distance(c, &target))
            .enumerate()
            .collect();
        all.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        all.truncate(k);
        all
    }

    /// Last-frame contours of all tokens in their start frame, `[V][corner][xy]` (what SMART
    /// embeds as the token feature, docs/smart.md §4.3).
    pub fn end_contours(&self) -> &[[[f32; 2]; 4]] {
        self.end_contours.get_or_init(|| {
            let [l, w] = self.config.box_size;
            self.tokens.iter().map(|t| t.end().contour(l, w)).collect()
        })
    }

    /// Speed, m/s, of the token that moves farthest in 0.5 s.
    pub fn max_speed(&self) -> f32 {
        self.tokens
            .iter()
            .map(|t| t.end().x.hypot(t.end().y) / TOKEN_SECONDS)
            .fold(0.0, f32::max)
    }
}

/// Samples the 0.5 s motions (all start offsets, not only token boundaries) of every vehicle,
/// in the frame of their start pose; de-duplicated at 1 cm / 1 mrad, reservoir-sampled to
/// `max_samples`, with the stationary motion first.
fn collect_samples(scenarios: &[Scenario], cfg: &VocabConfig) -> Vec<[PlanePose; STEPS_PER_TOKEN]> {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5a3c_96e1_0f0f_7777);
    let mut seen_keys: HashSet<[i32; 3 * STEPS_PER_TOKEN]> = HashSet::new();
    let stationary = [PlanePose::default(); STEPS_PER_TOKEN];
    seen_keys.insert(sample_key(&stationary));
    let mut reservoir = Vec::new();
    let mut seen = 0usize;
    let max_disp = cfg.max_sample_speed * TOKEN_SECONDS;
    let opts = TokenizeOptions::default();
    for sc in scenarios {
        for track in sc
            .tracks
            .iter()
            .filter(|t| t.object_type == ObjectType::Vehicle)
        {
            if track.valid_steps() < cfg.min_valid_steps {
                continue;
            }
            let prep = prepare_track(track, sc.num_steps(), sc.current_index, &opts);
            for t in 0..prep.poses.len().saturating_sub(STEPS_PER_TOKEN) {
                if !prep.valid[t..=t + STEPS_PER_TOKEN].iter().all(|v| *v) {
                    continue;
                }
                let base = prep.poses[t];
                let seg: [PlanePose; STEPS_PER_TOKEN] =
                    std::array::from_fn(|f| base.to_local(prep.poses[t + 1 + f]));
                let end = seg[STEPS_PER_TOKEN - 1];
                if !seg.iter().all(|p| p.is_finite()) || end.x.hypot(end.y) > max_disp {
                    continue;
                }
                if !seen_keys.insert(sample_key(&seg)) {
                    continue;
                }
                let mut push = |m: [PlanePose; STEPS_PER_TOKEN], rng: &mut ChaCha8Rng| {
                    seen += 1;
                    if reservoir.len() < cfg.max_samples {
                        reservoir.push(m);
                    } else {
                        let j = rng.random_range(0..seen);
                        if j < cfg.max_samples {
                            reservoir[j] = m;
                        }
                    }
                };
                push(seg, &mut rng);
                for _ in 0..cfg.jitter_copies {
                    let [sx, sy, sh] = cfg.start_jitter;
                    let delta = PlanePose::new(
                        sx * rng.sample::<f32, _>(StandardNormal),
                        sy * rng.sample::<f32, _>(StandardNormal),
                        sh * rng.sample::<f32, _>(StandardNormal),
                    );
                    push(jitter(&seg, delta), &mut rng);
                }
            }
        }
    }
    let mut out = Vec::with_capacity(reservoir.len() + 1);
    out.push(stationary);
    out.extend(reservoir);
    out
}

fn sample_key(seg: &[PlanePose; STEPS_PER_TOKEN]) -> [i32; 3 * STEPS_PER_TOKEN] {
    let mut k = [0; 3 * STEPS_PER_TOKEN];
    for (f, p) in seg.iter().enumerate() {
        k[3 * f] = (p.x * 100.0).round() as i32;
        k[3 * f + 1] = (p.y * 100.0).round() as i32;
        k[3 * f + 2] = (p.heading * 1000.0).round() as i32;
    }
    k
}

/// Sampled motions with their end contours.
struct SamplePool {
    motions: Vec<[PlanePose; STEPS_PER_TOKEN]>,
    contours: Vec<[[f32; 2]; 4]>,
}

struct KDisksRun {
    tokens: Vec<MotionToken>,
    uncovered: usize,
}

impl SamplePool {
    fn new(motions: Vec<[PlanePose; STEPS_PER_TOKEN]>, [l, w]: [f32; 2]) -> Self {
        let contours = motions
            .iter()
            .map(|m| m[STEPS_PER_TOKEN - 1].contour(l, w))
            .collect();
        SamplePool { motions, contours }
    }

    fn len(&self) -> usize {
        self.motions.len()
    }

    /// One k-disks pass at a fixed tolerance. Sample 0 is the stationary motion and the first
    /// centre. The mean corner distance bounds the distance of the box centres (the mean of the
    /// corners), so disk members lie in the 3×3 grid cells (cell = radius) around the centre.
    fn k_disks(&self, size: usize, radius: f32, seed: u64) -> KDisksRun {
        let n = self.len();
        let cell = radius.max(1e-3);
        let key = |i: usize| {
            let e = self.motions[i][STEPS_PER_TOKEN - 1];
            ((e.x / cell).floor() as i32, (e.y / cell).floor() as i32)
        };
        let mut grid: HashMap<(i32, i32), Vec<u32>> = HashMap::new();
        for i in 0..n {
            grid.entry(key(i)).or_default().push(i as u32);
        }
        // Uncovered samples, with O(1) random pick and removal.
        let mut remaining: Vec<u32> = (0..n as u32).collect();
        let mut slot: Vec<u32> = (0..n as u32).collect();
        let mut alive = vec![true; n];
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut tokens = Vec::with_capacity(size);
        let limit = 4.0 * radius;
        while tokens.len() < size && !remaining.is_empty() {
            let centre = if tokens.is_empty() {
                0
            } else {
                remaining[rng.random_range(0..remaining.len())] as usize
            };
            let cc = &self.contours[centre];
            let (cx, cy) = key(centre);
            let mut members = Vec::new();
            for dx in -1..=1 {
                for dy in -1..=1 {
                    let Some(list) = grid.get_mut(&(cx + dx, cy + dy)) else {
                        continue;
                    };
                    list.retain(|&j| alive[j as usize]);
                    for &j in list.iter() {
                        if super::contour_distance(cc, &self.contours[j as usize]) <= limit {
                            members.push(j as usize);
                        }
                    }
                }
            }
            if !members.contains(&centre) {
                members.push(centre);
            }
            members.sort_unstable();
            for &j in &members {
                alive[j] = false;
                let s = slot[j] as usize;
                let last = *remaining.last().expect("member is remaining");
                remaining.swap_remove(s);
                if s < remaining.len() {
                    slot[last as usize] = s as u32;
                }
            }
            tokens.push(self.mean_token(&members));
        }
        KDisksRun {
            tokens,
            uncovered: remaining.len(),
        }
    }

    /// Element-wise mean of the members' motions (circular mean for headings).
    fn mean_token(&self, members: &[usize]) -> MotionToken {
        let mut acc = [[0f64; 4]; STEPS_PER_TOKEN];
        for &j in members {
            for (a, p) in acc.iter_mut().zip(&self.motions[j]) {
                a[0] += p.x as f64;
                a[1] += p.y as f64;
                a[2] += (p.heading as f64).sin();
                a[3] += (p.heading as f64).cos();
            }
        }
        let n = members.len() as f64;
        MotionToken {
            poses: acc.map(|a| {
                PlanePose::new(
                    (a[0] / n) as f32,
                    (a[1] / n) as f32,
                    wrap_angle(a[2].atan2(a[3]) as f32),
                )
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tokenizer::synthetic::freeway_scenario;
    use crate::tokenizer::{reconstruction_error, tokenize_agents};
    use std::f32::consts::PI;

    /// Straight tokens at 0, 1, …, 40 m/s.
    pub(crate) fn straight_vocab() -> MotionVocab {
        let tokens = (0..=40)
            .map(|v| MotionToken {
                poses: std::array::from_fn(|f| {
                    PlanePose::new(v as f32 * 0.1 * (f + 1) as f32, 0.0, 0.0)
                }),
            })
            .collect();
        MotionVocab::from_tokens(tokens, VocabConfig::default()).unwrap()
    }

    #[test]
    fn straight_token_from_heading_north_moves_plus_y() {
        let v = straight_vocab();
        let steps = v.apply(20, PlanePose::new(1.0, 2.0, PI / 2.0));
        for (f, p) in steps.iter().enumerate() {
            assert!((p.x - 1.0).abs() < 1e-5, "{p:?}");
            assert!((p.y - (2.0 + 2.0 * (f + 1) as f32)).abs() < 1e-5, "{p:?}");
            assert!((p.heading - PI / 2.0).abs() < 1e-6);
        }
        assert!((steps[4].y - 12.0).abs() < 1e-5);
        assert!((v.max_speed() - 40.0).abs() < 1e-4);
        // Matching: a 10.3 m forward target from heading π/2 is the 20 m/s token (10 m) not 21.
        let target = PlanePose::new(1.0, 12.3, PI / 2.0);
        assert_eq!(
            v.nearest_end(PlanePose::new(1.0, 2.0, PI / 2.0), target),
            21
        );
        let target = PlanePose::new(1.0, 12.2, PI / 2.0);
        assert_eq!(
            v.nearest_end(PlanePose::new(1.0, 2.0, PI / 2.0), target),
            20
        );
        let near = v.nearest_k(PlanePose::new(1.0, 2.0, PI / 2.0), target, 3);
        assert_eq!(
            near.iter().map(|n| n.0).collect::<Vec<_>>(),
            vec![20, 21, 19]
        );
        assert!((near[0].1 - 0.8).abs() < 1e-4, "4 corners × 0.2 m");
    }

    fn freeway_data(seed: u64, n: usize) -> Vec<Scenario> {
        (0..n)
            .map(|i| freeway_scenario(seed * 1000 + i as u64, 30, (25.0, 36.0)))
            .collect()
    }

    #[test]
    fn build_is_deterministic_covers_36_mps_and_round_trips() {
        let data = freeway_data(1, 6);
        let cfg = VocabConfig {
            size: 256,
            max_samples: 20_000,
            ..Default::default()
        };
        let a = MotionVocab::build(&data, &cfg).unwrap();
        let b = MotionVocab::build(&data, &cfg).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.len(), 256);
        assert_eq!(a.tokens[0], MotionToken::stationary());
        assert!(a.coverage_reached >= cfg.coverage, "{}", a.coverage_reached);
        assert!(a.max_speed() >= 36.0, "max speed {}", a.max_speed());
        assert!(a.max_speed() < 37.5, "max speed {}", a.max_speed());
        let c = MotionVocab::build(
            &data,
            &VocabConfig {
                seed: 9,
                ..cfg.clone()
            },
        )
        .unwrap();
        assert_ne!(a.tokens, c.tokens);

        let back = MotionVocab::from_json(&a.to_json()).unwrap();
        assert_eq!(back, a);
        let from = PlanePose::new(5.0, 1.0, 0.1);
        let end = PlanePose::new(20.0, 2.0, 0.12);
        assert_eq!(back.nearest_end(from, end), a.nearest_end(from, end));

        let dir = std::env::temp_dir().join(format!("stopgo-vocab-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("vocab.json");
        a.save(&path).unwrap();
        assert_eq!(MotionVocab::load(&path).unwrap(), a);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_36_mps_vehicle_reconstructs_with_small_error() {
        let mut data = freeway_data(2, 6);
        let fast = freeway_scenario(77, 1, (36.0, 36.0));
        // Make the test vehicle cruise (its manoeuvre may be a brake): overwrite with 36 m/s.
        let mut fast = fast;
        for (i, s) in fast.tracks[0].states.iter_mut().enumerate() {
            s.center.x = 36.0 * 0.1 * i as f64;
            s.center.y = 0.0;
            s.heading = 0.0;
            s.velocity = glam::Vec2::new(36.0, 0.0);
        }
        data.push(fast.clone());
        let vocab = MotionVocab::build(
            &data,
            &VocabConfig {
                size: 256,
                max_samples: 20_000,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(vocab.max_speed() >= 36.0, "{}", vocab.max_speed());
        let r = reconstruction_error(std::slice::from_ref(&fast), &vocab);
        assert_eq!(r.samples, 90);
        assert_eq!(r.fast_samples, 90);
        assert!(r.max_error_m < 0.3, "{r}");
        assert!(r.mean_error_m < 0.15, "{r}");
        let toks = tokenize_agents(&fast, &vocab, &[0]);
        assert!(toks.valid[0].iter().all(|v| *v));
    }

    #[test]
    fn jittered_motion_starts_offset_and_ends_on_the_data() {
        let motion: [PlanePose; 5] =
            std::array::from_fn(|f| PlanePose::new(3.0 * (f + 1) as f32, 0.0, 0.0));
        let delta = PlanePose::new(0.2, -0.1, 0.02);
        let j = jitter(&motion, delta);
        // Last pose: the observed end seen from the perturbed start.
        let end = delta.to_local(motion[4]);
        assert!((j[4].x - end.x).abs() < 1e-5 && (j[4].y - end.y).abs() < 1e-5);
        assert!((j[4].y - (0.1 - 14.8 * 0.02)).abs() < 0.01, "{:?}", j[4]);
        // First pose: 80 % of the offset still there, so close to the raw first step.
        let first = delta.to_local(motion[0].compose(PlanePose::new(0.16, -0.08, 0.016)));
        assert!((j[0].x - first.x).abs() < 1e-5 && (j[0].y - first.y).abs() < 1e-5);
        assert!((j[0].x - 3.0).abs() < 0.05);
    }

    #[test]
    fn pruned_nearest_equals_full_scan() {
        let vocab = MotionVocab::build(
            &freeway_data(4, 3),
            &VocabConfig {
                size: 128,
                ..Default::default()
            },
        )
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..2000 {
            let from = PlanePose::new(
                rng.random_range(-50.0..50.0),
                rng.random_range(-5.0..5.0),
                rng.random_range(-3.0..3.0),
            );
            let local = PlanePose::new(
                rng.random_range(-2.0..20.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-0.3..0.3),
            );
            let end = from.compose(local);
            let full = vocab.nearest_k(from, end, 1)[0];
            let got = vocab.nearest_end(from, end);
            let [l, w] = vocab.config.box_size;
            let d = crate::tokenizer::contour_distance(
                &vocab.end_contours()[got],
                &from.to_local(end).contour(l, w),
            );
            assert!(
                got == full.0 || (d - full.1).abs() < 1e-6,
                "{got} vs {full:?}"
            );
        }
    }

    #[test]
    fn bad_input_gives_errors_not_panics() {
        assert!(MotionVocab::from_json("{").is_err());
        assert!(MotionVocab::from_json(r#"{"tokens": [], "config": {}}"#).is_err());
        assert!(MotionVocab::load("/nonexistent/stopgo/vocab.json").is_err());
        let cfg = VocabConfig {
            disk_radius: -1.0,
            ..Default::default()
        };
        assert!(MotionVocab::build(&freeway_data(3, 1), &cfg).is_err());
        let mut empty = freeway_scenario(1, 0, (30.0, 30.0));
        empty.tracks.clear();
        let err = MotionVocab::build(&[empty], &VocabConfig::default()).unwrap_err();
        assert!(err.to_string().contains("no vehicle"), "{err}");
    }

    #[test]
    fn pool_exhausted_early_gives_fewer_tokens() {
        // One constant-speed vehicle: a handful of distinct motions only.
        let mut sc = freeway_scenario(5, 1, (30.0, 30.0));
        for (i, s) in sc.tracks[0].states.iter_mut().enumerate() {
            s.center.x = 3.0 * i as f64;
            s.center.y = 0.0;
            s.heading = 0.0;
        }
        let cfg = VocabConfig {
            jitter_copies: 0,
            ..Default::default()
        };
        let v = MotionVocab::build(&[sc], &cfg).unwrap();
        assert_eq!(v.len(), 2, "stationary + the 30 m/s motion");
        assert!((v.max_speed() - 30.0).abs() < 1e-3);
    }
}
