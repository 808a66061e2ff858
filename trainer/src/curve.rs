//! `stopgo curve`: learning curves of a training run — validation cross-entropy and test
//! realism against training scenes seen, with the token trigram, constant speed and IDM
//! drawn as the lines to cross.

use crate::plots::{Labels, line_chart};
use crate::scoring::{MethodScores, sample_scenarios, score_policy, slug};
use crate::train::{SNAPSHOTS_DIR, WarmStart, warm_start_of};
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use stopgo_core::data::SplitFiles;
use stopgo_core::policy::ngram::TokenNgram;

/// Score every snapshot of a run (OUT/snapshots/step-N, kept by `stopgo train` after each
/// epoch and every `--snapshot-every` steps) on a seeded sample of the clean test split, read
/// the run's validation cross-entropy from `val.csv`, and write `curve.csv`, `curve.md`,
/// `curve-ce.png` and `curve-realism.png`. Scores are cached per snapshot in the output
/// folder, so running it again after more training scores only the new snapshots. A run branched
/// with `stopgo train --warm-start` starts its curve with its trunk: the source run's points up
/// to the branch step (the source's own cached scores are reused).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Run folder of `stopgo train` (with `snapshots/`, `val.csv`, `checkpoint/`).
    #[arg(long)]
    pub run: PathBuf,
    /// Data folder the run trained on (its `test*` shards are scored, its `val*` shards give
    /// the trigram's cross-entropy).
    #[arg(long)]
    pub data: PathBuf,
    /// Test scenarios, a seeded sample as `stopgo demo` draws it.
    #[arg(long, default_value_t = 16)]
    pub scenarios: usize,
    /// Rollouts per scenario.
    #[arg(long, default_value_t = 32)]
    pub rollouts: usize,
    /// Seed of the test sample and of the rollouts.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// IDM parameters (`stopgo calibrate idm`, or a demo's `idm_params.json`); SUMO's
    /// defaults without it.
    #[arg(long)]
    pub idm: Option<PathBuf>,
    /// Token trigram (`stopgo vocab ngram`, or a demo's `ngram.json`) for the trigram's lines.
    #[arg(long)]
    pub ngram: Option<PathBuf>,
    /// Output folder (default RUN/curve).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub quiet: bool,
}

/// One method's realism on the curve's test sample (cached as JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Point {
    method: String,
    scenarios: usize,
    rollouts: usize,
    seed: u64,
    realism: f64,
    lo: f64,
    hi: f64,
    min_ade: f64,
}

impl Point {
    fn of(s: &MethodScores, scenarios: usize, rollouts: usize, seed: u64) -> Point {
        let b = &s.challenge_2025.bucketed_metrics;
        let r = f64::from(b.realism_meta_metric);
        let (lo, hi) = s
            .intervals
            .realism_meta_metric
            .as_ref()
            .map_or((r, r), |i| (i.lo, i.hi));
        Point {
            method: s.method.clone(),
            scenarios,
            rollouts,
            seed,
            realism: r,
            lo,
            hi,
            min_ade: f64::from(b.min_ade),
        }
    }
}

/// A validation pass of the run: step and plain cross-entropy (nats per token).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValPoint {
    pub step: u64,
    pub ce: f64,
}

/// The rows of `val.csv` that carry a cross-entropy (older rows leave `val_ce` empty).
pub fn read_val_ce(path: &Path) -> Result<Vec<ValPoint>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let (Some(step_col), Some(ce_col)) = (col("step"), col("val_ce")) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        let cell = |c: usize| cells.get(c).map(|s| s.trim()).unwrap_or("");
        if cell(ce_col).is_empty() {
            continue;
        }
        let bad = || format!("{} line {}: {line:?}", path.display(), i + 2);
        let step = cell(step_col).parse().with_context(bad)?;
        let ce: f64 = cell(ce_col).parse().with_context(bad)?;
        if ce.is_finite() {
            out.push(ValPoint { step, ce });
        }
    }
    Ok(out)
}

/// Snapshot folders of a run by step, ascending.
pub fn snapshots(run: &Path) -> Result<Vec<(u64, PathBuf)>> {
    let dir = run.join(SNAPSHOTS_DIR);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for e in entries {
        let e = e.with_context(|| format!("listing {}", dir.display()))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some(step) = name.strip_prefix("step-").and_then(|s| s.parse().ok()) {
            out.push((step, e.path()));
        }
    }
    out.sort();
    Ok(out)
}

/// The point cached in `file` if it was scored on the sample `key` (scenarios, rollouts, seed).
fn cached_point(file: &Path, key: (usize, usize, u64)) -> Option<Point> {
    let text = std::fs::read_to_string(file).ok()?;
    let p = serde_json::from_str::<Point>(&text).ok()?;
    ((p.scenarios, p.rollouts, p.seed) == key).then_some(p)
}

/// The trunk of a warm-started branch: the source run's points up to the branch step. Its
/// snapshots are scored by `score(step, snapshot, cache file)`, with the source's own curve cache
/// as the file where it holds this sample; cached source scores whose snapshots are gone are kept.
fn trunk_points(
    ws: &WarmStart,
    out: &Path,
    key: (usize, usize, u64),
    mut score: impl FnMut(u64, &Path, &Path) -> Result<Point>,
) -> Result<BTreeMap<u64, Point>> {
    let src_curve = ws.from.join("curve");
    let mut points = BTreeMap::new();
    for (step, dir) in snapshots(&ws.from)?
        .into_iter()
        .filter(|(s, _)| *s <= ws.step)
    {
        let name = format!("step-{step:06}.json");
        let cached = src_curve.join(&name);
        let file = if cached_point(&cached, key).is_some() {
            cached
        } else {
            out.join(&name)
        };
        points.insert(step, score(step, &dir, &file)?);
    }
    if src_curve.is_dir() {
        for (step, p) in cached_scores(&src_curve, key)? {
            if step <= ws.step {
                points.entry(step).or_insert(p);
            }
        }
    }
    Ok(points)
}

/// Scores cached in `out` as `step-N.json` for the sample `key` (scenarios, rollouts, seed).
fn cached_scores(out: &Path, key: (usize, usize, u64)) -> Result<Vec<(u64, Point)>> {
    let mut found = Vec::new();
    for e in std::fs::read_dir(out).with_context(|| format!("listing {}", out.display()))? {
        let path = e
            .with_context(|| format!("listing {}", out.display()))?
            .path();
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        let Some(step) = name
            .as_deref()
            .and_then(|n| n.strip_prefix("step-")?.strip_suffix(".json")?.parse().ok())
        else {
            continue;
        };
        if let Ok(text) = std::fs::read_to_string(&path)
            && let Ok(p) = serde_json::from_str::<Point>(&text)
            && (p.scenarios, p.rollouts, p.seed) == key
        {
            found.push((step, p));
        }
    }
    Ok(found)
}

/// The first step at which `values` (step, value) pass `line` (`below`: drop under it).
pub fn first_crossing(values: &[(u64, f64)], line: f64, below: bool) -> Option<u64> {
    values
        .iter()
        .find(|(_, v)| if below { *v < line } else { *v > line })
        .map(|(s, _)| *s)
}

fn batch_size(run: &Path) -> Result<u64> {
    let path = run.join("checkpoint").join("train_config.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    v.get("batch_size")
        .and_then(|b| b.as_u64())
        .filter(|&b| b > 0)
        .with_context(|| format!("{} has no batch_size", path.display()))
}

pub fn run(a: Args) -> Result<()> {
    let out = a.out.clone().unwrap_or_else(|| a.run.join("curve"));
    let batch = batch_size(&a.run)?;
    let snaps = snapshots(&a.run)?;
    let val = read_val_ce(&a.run.join("val.csv"))?;
    if snaps.is_empty() && val.is_empty() {
        bail!(
            "{} has no snapshots and no validation cross-entropy yet (train with a build that \
             keeps OUT/snapshots, and let it reach an epoch's end or --snapshot-every)",
            a.run.display()
        );
    }
    if a.scenarios == 0 || a.rollouts == 0 {
        bail!("--scenarios and --rollouts must be at least 1");
    }
    let _lock = crate::output_lock::lock_output(&out, "curve")?;
    let splits = SplitFiles::in_dir(&a.data)?;
    if splits.test.is_empty() {
        bail!("{} has no test* shards", a.data.display());
    }
    let test = sample_scenarios(&splits.test, Some(a.scenarios), a.seed)?;
    let n = test.len();
    let key = (n, a.rollouts, a.seed);
    // One cached score per method and sample; a cache of another sample is recomputed.
    let score = |label: &str, spec: &str, file: &Path| -> Result<Point> {
        if let Some(p) = cached_point(file, key) {
            return Ok(p);
        }
        if !a.quiet {
            eprintln!(
                "scoring {label} on {n} test scenarios × {} rollouts",
                a.rollouts
            );
        }
        let policy = crate::rollout::policy_from_spec(spec)?;
        let (s, _) = score_policy(
            policy.as_ref(),
            label,
            &test,
            (a.rollouts, a.seed),
            a.quiet,
            |_| Ok(()),
        )?;
        let p = Point::of(&s, n, a.rollouts, a.seed);
        stopgo_core::io::write_atomic(file, serde_json::to_string_pretty(&p)?.as_bytes())?;
        Ok(p)
    };
    let mut refs: Vec<Point> = Vec::new();
    let idm = a
        .idm
        .as_ref()
        .map_or("idm".to_string(), |p| format!("idm:{}", p.display()));
    let mut ref_specs = vec![("constant speed", "cv".to_string()), ("IDM", idm)];
    if let Some(ng) = &a.ngram {
        ref_specs.push(("token trigram", format!("ngram:{}", ng.display())));
    }
    for (label, spec) in &ref_specs {
        refs.push(score(
            label,
            spec,
            &out.join(format!("ref-{}.json", slug(label))),
        )?);
    }
    let trunk = warm_start_of(&a.run)?;
    let mut points = match &trunk {
        Some(ws) => {
            let p = trunk_points(ws, &out, key, |step, dir, file| {
                let spec = format!("smart:{}", dir.display());
                score(&format!("SMART step {step} (trunk)"), &spec, file)
            })?;
            if p.is_empty() {
                eprintln!(
                    "warning: {} was branched from {} at step {}, which has no snapshots or \
                     cached scores here: the curve starts at the branch",
                    a.run.display(),
                    ws.from.display(),
                    ws.step
                );
            }
            p
        }
        None => BTreeMap::new(),
    };
    for (step, dir) in &snaps {
        let label = format!("SMART step {step}");
        let spec = format!("smart:{}", dir.display());
        let p = score(&label, &spec, &out.join(format!("step-{step:06}.json")))?;
        points.insert(*step, p);
    }
    // Snapshots are not committed: a step scored earlier whose folder is gone keeps its point.
    let gone = cached_scores(&out, key)?
        .into_iter()
        .filter(|(step, _)| !points.contains_key(step))
        .collect::<Vec<_>>();
    if !gone.is_empty() && !a.quiet {
        let steps: Vec<String> = gone.iter().map(|(s, _)| s.to_string()).collect();
        eprintln!(
            "steps {} come from their cached scores (snapshot folders gone)",
            steps.join(", ")
        );
    }
    points.extend(gone);
    let smart: Vec<(u64, Point)> = points.into_iter().collect();
    let trigram_ce = match &a.ngram {
        Some(ng) if !splits.val.is_empty() => Some(trigram_val_ce(ng, &splits.val, &out)?),
        _ => None,
    };
    let table = report(
        &a,
        trunk.as_ref(),
        batch,
        &val,
        &smart,
        &refs,
        trigram_ce,
        n,
    );
    write_csv(&out.join("curve.csv"), batch, &val, &smart)?;
    plot(&out, trunk.as_ref(), batch, &val, &smart, &refs, trigram_ce)?;
    stopgo_core::io::write_atomic(&out.join("curve.md"), table.as_bytes())?;
    print!("{table}");
    eprintln!("curves in {}", out.display());
    Ok(())
}

/// The trigram's cross-entropy on the validation split (cached beside the curve).
fn trigram_val_ce(ngram: &Path, val: &[PathBuf], out: &Path) -> Result<f64> {
    let cache = out.join("trigram-val-ce.json");
    let size = std::fs::metadata(ngram)
        .with_context(|| format!("reading {}", ngram.display()))?
        .len();
    #[derive(Serialize, Deserialize)]
    struct Cached {
        ngram: String,
        bytes: u64,
        trigram: f64,
        tokens: usize,
    }
    let name = ngram.display().to_string();
    if let Ok(text) = std::fs::read_to_string(&cache)
        && let Ok(c) = serde_json::from_str::<Cached>(&text)
        && c.ngram == name
        && c.bytes == size
    {
        return Ok(c.trigram);
    }
    let model = TokenNgram::load(ngram)?;
    let scenes = sample_scenarios(val, None, 0)?;
    let ce = model.cross_entropy_on(&scenes);
    let c = Cached {
        ngram: name,
        bytes: size,
        trigram: ce.trigram,
        tokens: ce.tokens,
    };
    stopgo_core::io::write_atomic(&cache, serde_json::to_string_pretty(&c)?.as_bytes())?;
    Ok(ce.trigram)
}

#[allow(clippy::too_many_arguments)]
fn report(
    a: &Args,
    trunk: Option<&WarmStart>,
    batch: u64,
    val: &[ValPoint],
    smart: &[(u64, Point)],
    refs: &[Point],
    trigram_ce: Option<f64>,
    n: usize,
) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "# Learning curves of {}\n\nScenes seen = steps × batch size ({batch}). Realism: WOSAC \
         2025 on {n} clean test scenarios (seeded sample, seed {}), {} rollouts, 95 % bootstrap \
         intervals. Validation CE: nats per target token over the whole validation split.\n",
        a.run.display(),
        a.seed,
        a.rollouts
    );
    if let Some(ws) = trunk {
        let _ = writeln!(
            t,
            "Warm start: steps up to {} are the trunk {} (loss {}); later steps are this \
             branch (loss {}).\n",
            ws.step,
            ws.from.display(),
            ws.from_loss,
            ws.loss
        );
    }
    let _ = writeln!(
        t,
        "| step | scenes seen | val CE | realism | 95 % interval | minADE |"
    );
    let _ = writeln!(t, "|---|---|---|---|---|---|");
    let mut steps: Vec<u64> = val
        .iter()
        .map(|v| v.step)
        .chain(smart.iter().map(|s| s.0))
        .collect();
    steps.sort();
    steps.dedup();
    for s in steps {
        let ce = val
            .iter()
            .find(|v| v.step == s)
            .map_or("".into(), |v| format!("{:.3}", v.ce));
        let (r, i, ade) =
            smart
                .iter()
                .find(|p| p.0 == s)
                .map_or(("".into(), "".into(), "".into()), |(_, p)| {
                    (
                        format!("{:.3}", p.realism),
                        format!("[{:.3}, {:.3}]", p.lo, p.hi),
                        format!("{:.2}", p.min_ade),
                    )
                });
        let _ = writeln!(t, "| {s} | {} | {ce} | {r} | {i} | {ade} |", s * batch);
    }
    let _ = writeln!(
        t,
        "\n| reference | realism | 95 % interval | minADE |\n|---|---|---|---|"
    );
    for p in refs {
        let _ = writeln!(
            t,
            "| {} | {:.3} | [{:.3}, {:.3}] | {:.2} |",
            p.method, p.realism, p.lo, p.hi, p.min_ade
        );
    }
    let _ = writeln!(
        t,
        "\n**Crossings** (first step whose point estimate passes the reference):\n"
    );
    let not_yet = |what: &str, steps: &[u64]| {
        steps.last().map_or(format!("no {what} yet"), |s| {
            format!("not yet (last {what} at step {s})")
        })
    };
    if let Some(line) = trigram_ce {
        let pts: Vec<(u64, f64)> = val.iter().map(|v| (v.step, v.ce)).collect();
        let when = first_crossing(&pts, line, true).map_or(
            not_yet(
                "validation pass with a CE",
                &val.iter().map(|v| v.step).collect::<Vec<_>>(),
            ),
            |s| format!("step {s} ({} scenes)", s * batch),
        );
        let _ = writeln!(
            t,
            "- val CE below the token trigram's {line:.3} nats: {when}"
        );
    }
    let pts: Vec<(u64, f64)> = smart.iter().map(|(s, p)| (*s, p.realism)).collect();
    for r in refs {
        let when = first_crossing(&pts, r.realism, false).map_or(
            not_yet("snapshot", &smart.iter().map(|s| s.0).collect::<Vec<_>>()),
            |s| format!("step {s} ({} scenes)", s * batch),
        );
        let _ = writeln!(t, "- realism above {} ({:.3}): {when}", r.method, r.realism);
    }
    t
}

fn write_csv(path: &Path, batch: u64, val: &[ValPoint], smart: &[(u64, Point)]) -> Result<()> {
    let mut t = String::from("kind,step,scenes_seen,value,lo,hi\n");
    for v in val {
        let _ = writeln!(t, "val_ce,{},{},{:.6},,", v.step, v.step * batch, v.ce);
    }
    for (s, p) in smart {
        let _ = writeln!(
            t,
            "test_realism,{s},{},{:.6},{:.6},{:.6}",
            s * batch,
            p.realism,
            p.lo,
            p.hi
        );
    }
    stopgo_core::io::write_atomic(path, t.as_bytes())?;
    Ok(())
}

fn plot(
    out: &Path,
    trunk: Option<&WarmStart>,
    batch: u64,
    val: &[ValPoint],
    smart: &[(u64, Point)],
    refs: &[Point],
    trigram_ce: Option<f64>,
) -> Result<()> {
    let x = |s: u64| (s * batch) as f64;
    let xs: Vec<f64> = val
        .iter()
        .map(|v| x(v.step))
        .chain(smart.iter().map(|s| x(s.0)))
        .collect();
    let (x0, x1) = (
        xs.iter().copied().fold(f64::INFINITY, f64::min).min(0.0),
        xs.iter().copied().fold(0.0, f64::max).max(1.0),
    );
    let flat = |y: f64| vec![(x0, y), (x1, y)];
    let mut ce = vec![(
        "SMART val CE".to_string(),
        val.iter().map(|v| (x(v.step), v.ce)).collect::<Vec<_>>(),
    )];
    if let Some(line) = trigram_ce {
        ce.push((format!("token trigram {line:.3}"), flat(line)));
    }
    let labels = Labels {
        title: "validation cross-entropy",
        x: "training scenes seen",
        y: "nats per token",
    };
    line_chart(&out.join("curve-ce.png"), (800, 450), &labels, &ce, false)?;
    let realism = |keep: &dyn Fn(u64) -> bool| -> Vec<(f64, f64)> {
        smart
            .iter()
            .filter(|(s, _)| keep(*s))
            .map(|(s, p)| (x(*s), p.realism))
            .collect()
    };
    let mut real = match trunk {
        // the branch's line starts at the trunk's last point, so the two join
        Some(ws) => {
            let trunk_line = realism(&|s| s <= ws.step);
            let mut branch_line: Vec<(f64, f64)> = trunk_line.last().copied().into_iter().collect();
            branch_line.extend(realism(&|s| s > ws.step));
            vec![
                (
                    format!("SMART test realism, trunk ({})", ws.from_loss),
                    trunk_line,
                ),
                (
                    format!("SMART test realism, branch ({})", ws.loss),
                    branch_line,
                ),
            ]
        }
        None => vec![("SMART test realism".to_string(), realism(&|_| true))],
    };
    for r in refs {
        real.push((format!("{} {:.3}", r.method, r.realism), flat(r.realism)));
    }
    let labels = Labels {
        title: "test realism (WOSAC 2025)",
        x: "training scenes seen",
        y: "realism meta-metric",
    };
    line_chart(
        &out.join("curve-realism.png"),
        (800, 450),
        &labels,
        &real,
        false,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cached SMART point on the sample (`scenarios`, 32 rollouts, seed 7).
    fn point(scenarios: usize, realism: f64) -> Point {
        Point {
            method: "SMART".into(),
            scenarios,
            rollouts: 32,
            seed: 7,
            realism,
            lo: realism - 0.03,
            hi: realism + 0.03,
            min_ade: 1.5,
        }
    }

    #[test]
    fn val_ce_rows_skip_passes_without_it() {
        let dir = std::env::temp_dir().join(format!("stopgo-curve-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("val.csv");
        std::fs::write(
            &p,
            "epoch,step,val_loss,val_accuracy,train_loss,train_accuracy,val_ce\n\
             1,610,3.87,0.12,3.68,0.16,\n2,1220,3.30,0.22,3.40,0.20,2.750000\n",
        )
        .unwrap();
        assert_eq!(
            read_val_ce(&p).unwrap(),
            [ValPoint {
                step: 1220,
                ce: 2.75
            }]
        );
        std::fs::write(&p, "epoch,step,val_ce\n1,x,2.0\n").unwrap();
        let e = read_val_ce(&p).unwrap_err();
        assert!(format!("{e:#}").contains("line 2"), "{e:#}");
        std::fs::remove_dir_all(&dir).ok();
    }

    /// A cached step score is found by its file name, only for the same sample; other files
    /// and other samples are left out.
    #[test]
    fn cached_step_scores_are_kept_for_their_own_sample() {
        let dir = std::env::temp_dir().join(format!("stopgo-curve-cache-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let put = |name: &str, p: &Point| {
            std::fs::write(dir.join(name), serde_json::to_string(p).unwrap()).unwrap();
        };
        put("step-000400.json", &point(24, 0.74));
        put("step-002000.json", &point(24, 0.82));
        put("step-000800.json", &point(16, 0.78));
        put("ref-idm.json", &point(24, 0.89));
        std::fs::write(dir.join("step-001200.json"), "{ not json").unwrap();
        let mut got = cached_scores(&dir, (24, 32, 7)).unwrap();
        got.sort_by_key(|(s, _)| *s);
        assert_eq!(got, [(400, point(24, 0.74)), (2000, point(24, 0.82))]);
        std::fs::remove_dir_all(&dir).ok();
    }

    /// A branch's trunk is the source's points up to the branch step: its snapshots scored
    /// (into the source's cache when that holds the sample, else the branch's), and cached
    /// scores whose snapshots are gone; later source points belong to the source, not the trunk.
    #[test]
    fn a_branch_curve_starts_with_its_trunk_up_to_the_branch_step() {
        let root = std::env::temp_dir().join(format!("stopgo-curve-trunk-{}", std::process::id()));
        let (src, out) = (root.join("source"), root.join("branch-curve"));
        for d in [
            "snapshots/step-000400",
            "snapshots/step-000800",
            "snapshots/step-004300",
            "curve",
        ] {
            std::fs::create_dir_all(src.join(d)).unwrap();
        }
        std::fs::create_dir_all(&out).unwrap();
        let put = |name: &str, p: &Point| {
            let file = src.join("curve").join(name);
            std::fs::write(file, serde_json::to_string(p).unwrap()).unwrap();
        };
        put("step-000400.json", &point(24, 0.74)); // this sample: scored into the source's cache
        put("step-000800.json", &point(16, 0.78)); // another sample: scored into the branch's
        put("step-002000.json", &point(24, 0.82)); // snapshot gone: its cached point is kept
        put("step-004400.json", &point(24, 0.89)); // after the branch step: not the trunk's
        let ws = WarmStart {
            from: src.clone(),
            step: 4207,
            from_loss: "ls".into(),
            loss: "ce".into(),
        };
        let mut scored = Vec::new();
        let got = trunk_points(&ws, &out, (24, 32, 7), |step, dir, file| {
            assert!(
                dir.ends_with(format!("step-{step:06}")),
                "{}",
                dir.display()
            );
            scored.push((step, file.to_path_buf()));
            Ok(point(24, 0.70 + step as f64 * 1e-5))
        })
        .unwrap();
        assert_eq!(
            scored,
            [
                (400, src.join("curve/step-000400.json")),
                (800, out.join("step-000800.json"))
            ]
        );
        let steps: Vec<u64> = got.keys().copied().collect();
        assert_eq!(steps, [400, 800, 2000]);
        assert!((got[&2000].realism - 0.82).abs() < 1e-12);
        assert!((got[&800].realism - 0.708).abs() < 1e-12);

        // a source that is not here gives an empty trunk, not an error
        let gone = WarmStart {
            from: root.join("elsewhere"),
            ..ws
        };
        assert!(
            trunk_points(&gone, &out, (24, 32, 7), |_, _, _| unreachable!())
                .unwrap()
                .is_empty()
        );
        std::fs::remove_dir_all(&root).ok();
    }

    #[test]
    fn crossings_are_the_first_step_past_the_line() {
        let ce = [(610, 3.1), (1220, 2.6), (1830, 2.1), (2440, 2.0)];
        assert_eq!(first_crossing(&ce, 2.2, true), Some(1830));
        assert_eq!(first_crossing(&ce, 1.5, true), None);
        let realism = [(610, 0.70), (1220, 0.75), (1830, 0.91)];
        assert_eq!(first_crossing(&realism, 0.706, false), Some(1220));
        assert_eq!(first_crossing(&realism, 0.893, false), Some(1830));
        assert_eq!(first_crossing(&realism, 0.95, false), None);
    }
}
