//! Table 2 as a fair benchmark, end to end at a tiny budget (baselines and reference rows only):
//! reference rows, bootstrap intervals and scenario counts, the clean and observed test targets
//! side by side, a separate table on the real I-24 fixtures, and the what-if braking benchmark.

use serde_json::Value;
use std::path::Path;
use std::process::Command;
use stopgo_core::noise::{NoiseConfig, apply_to_scenario};

fn stopgo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stopgo"))
}

fn parse_json(p: &Path) -> Value {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

const METHODS: [&str; 5] = [
    "log replay",
    "log via vocabulary",
    "constant speed",
    "IDM",
    "token trigram",
];

fn realism(table: &Value, target: &str, method: &str) -> f64 {
    table[target]["methods"][method]["challenge_2025"]["bucketed_metrics"]["realism_meta_metric"]
        .as_f64()
        .unwrap_or_else(|| panic!("{target}/{method} has no realism"))
}

/// Every method present with a mean inside its 95 % interval and the target's scenario count.
fn check_target(table: &Value, target: &str) -> u64 {
    let t = &table[target];
    let n = t["scenarios"]
        .as_u64()
        .unwrap_or_else(|| panic!("{target}: {t}"));
    assert!(n >= 2, "{target}: {n} scenarios");
    for m in METHODS {
        let row = &t["methods"][m];
        assert_eq!(
            row["challenge_2025"]["num_scenarios"].as_u64(),
            Some(n),
            "{m}"
        );
        let r = realism(table, target, m);
        assert!(r > 0.0 && r <= 1.0, "{target}/{m}: realism {r}");
        let iv = &row["intervals"]["realism_meta_metric"];
        let (lo, hi) = (iv["lo"].as_f64().unwrap(), iv["hi"].as_f64().unwrap());
        assert!(
            lo <= r + 1e-6 && r <= hi + 1e-6,
            "{target}/{m}: {r} outside [{lo}, {hi}]"
        );
        assert_eq!(iv["n"].as_u64(), Some(n));
        assert_eq!(row["intervals"]["resamples"].as_u64(), Some(1000));
    }
    n
}

#[test]
fn demo_scores_reference_rows_with_intervals_on_every_target() {
    let out = std::env::temp_dir().join(format!("stopgo-bench-e2e-{}", std::process::id()));
    let data = out.join("data");
    // The built-in data the demo would make, plus its noisy test observation where the
    // generator does not write one itself.
    let ok = stopgo()
        .args(["data", "synth", "--hours", "0.5", "--seed", "3", "--quiet"])
        .args(["--noise", "i24-like", "--out"])
        .arg(&data)
        .status()
        .expect("runs stopgo")
        .success();
    assert!(ok);
    let observed = data.join("observed");
    if !observed.exists() {
        let test: Vec<_> = stopgo_core::io::scenario_files(std::slice::from_ref(&data))
            .unwrap()
            .into_iter()
            .filter(|f| f.file_name().unwrap().to_string_lossy().starts_with("test"))
            .collect();
        let clean = stopgo_core::io::read_scenarios(&test[0]).unwrap();
        let noisy: Vec<_> = clean
            .iter()
            .take(6)
            .enumerate()
            .map(|(i, s)| apply_to_scenario(s, &NoiseConfig::i24_like(), i as u64).unwrap())
            .collect();
        std::fs::create_dir_all(&observed).unwrap();
        stopgo_core::io::write_scenarios(&observed.join("test.tfrecord-00000-of-00001"), &noisy)
            .unwrap();
    }
    let key = serde_json::json!({"data": [], "hours": 0.5, "seed": 3, "noise": "i24-like"});
    std::fs::write(data.join("demo_data.json"), key.to_string()).unwrap();

    let real = stopgo_tests::fixture("i24/REC_i_RT_LINEAR_ST30.json");
    let mut cmd = stopgo();
    cmd.args(["demo", "--budget", "0.02", "--rollouts", "4", "--quiet"])
        .args([
            "--seed",
            "3",
            "--baselines-only",
            "--whatif-scenarios",
            "4",
            "--out",
        ])
        .arg(&out)
        .arg("--web-assets")
        .arg(out.join("web"));
    if let Some(r) = &real {
        cmd.arg("--real-test").arg(r);
    }
    assert!(cmd.status().expect("runs stopgo").success());

    let table = parse_json(&out.join("table2.json"));
    assert_eq!(
        table.as_object().unwrap().keys().collect::<Vec<_>>(),
        ["clean", "observed"]
    );
    check_target(&table, "clean");
    check_target(&table, "observed");
    // Log replay is the ceiling on the clean truth; every method sees the same scenarios.
    let log = realism(&table, "clean", "log replay");
    for m in METHODS {
        assert!(
            realism(&table, "clean", m) <= log + 1e-6,
            "{m} above log replay"
        );
    }
    assert_ne!(
        realism(&table, "clean", "IDM"),
        realism(&table, "observed", "IDM")
    );
    let md = std::fs::read_to_string(out.join("table2.md")).unwrap();
    assert!(md.contains("### clean test split") && md.contains("### observed test split"));
    assert!(md.contains("| log replay | "), "{md}");
    assert!(md.contains(" ["), "intervals in the markdown: {md}");

    // The trigram beats the unigram on held-out built-in tokens.
    let ng = parse_json(&out.join("ngram_summary.json"));
    let ce = &ng["val_cross_entropy"];
    let (tri, uni) = (
        ce["trigram"].as_f64().unwrap(),
        ce["unigram"].as_f64().unwrap(),
    );
    assert!(ce["tokens"].as_u64().unwrap() > 100, "{ng}");
    assert!(tri < uni, "trigram {tri} vs unigram {uni} nats/token");

    // `stopgo eval` gives the same scenario count and a 95 % interval around its mean.
    let test_file = stopgo_core::io::scenario_files(std::slice::from_ref(&data))
        .unwrap()
        .into_iter()
        .filter(|f| f.file_name().unwrap().to_string_lossy().starts_with("test"))
        .collect::<Vec<_>>();
    // `stopgo eval SUB` on the test shards (`extra` flags), its JSON report
    let eval = |sub: &str, extra: &[&str]| -> Vec<u8> {
        let eval = stopgo()
            .args(["eval", "--json", "--quiet", "--submission"])
            .arg(out.join("submissions").join(sub))
            .args(extra)
            .arg("--scenarios")
            .args(&test_file)
            .output()
            .expect("runs stopgo");
        assert!(
            eval.status.success(),
            "{}",
            String::from_utf8_lossy(&eval.stderr)
        );
        eval.stdout
    };
    let ev: Value = serde_json::from_slice(&eval("idm.binproto", &[])).unwrap();
    let n = table["clean"]["scenarios"].as_u64().unwrap();
    assert_eq!(ev["num_scenarios"].as_u64(), Some(n), "{ev}");
    let r = ev["bucketed_metrics"]["realism_meta_metric"]
        .as_f64()
        .unwrap();
    assert!((r - realism(&table, "clean", "IDM")).abs() < 1e-6);
    let iv = &ev["intervals"]["realism_meta_metric"];
    assert!(
        iv["lo"].as_f64().unwrap() <= r && r <= iv["hi"].as_f64().unwrap(),
        "{ev}"
    );
    assert_eq!(iv["n"].as_u64(), Some(n));

    // `stopgo compare` pairs per-scenario reports of `stopgo eval`: its mean differences are
    // the table's realism differences, with an interval around them.
    let per_scenario = |sub: &str| -> std::path::PathBuf {
        let file = out.join(sub.replace(".binproto", ".json"));
        std::fs::write(&file, eval(sub, &["--per-scenario"])).unwrap();
        file
    };
    let (idm, cv, log) = (
        per_scenario("idm.binproto"),
        per_scenario("constant-speed.binproto"),
        per_scenario("log-replay.binproto"),
    );
    let compare = stopgo()
        .arg("compare")
        .args([&log, &idm])
        .arg("--less")
        .args([&idm, &cv])
        .arg("--json")
        .output()
        .expect("runs stopgo");
    assert!(
        compare.status.success(),
        "{}",
        String::from_utf8_lossy(&compare.stderr)
    );
    let cmp: Value = serde_json::from_slice(&compare.stdout).unwrap();
    assert_eq!(cmp["scenarios"].as_u64(), Some(n), "{cmp}");
    let (r_log, r_idm, r_cv) = (
        realism(&table, "clean", "log replay"),
        realism(&table, "clean", "IDM"),
        realism(&table, "clean", "constant speed"),
    );
    let diffs = cmp["differences"].as_array().unwrap();
    assert_eq!(diffs.len(), 3, "{cmp}");
    for (d, want) in diffs
        .iter()
        .zip([r_log - r_idm, r_idm - r_cv, r_log - 2.0 * r_idm + r_cv])
    {
        let i = &d["difference"];
        let (mean, lo, hi) = (
            i["mean"].as_f64().unwrap(),
            i["lo"].as_f64().unwrap(),
            i["hi"].as_f64().unwrap(),
        );
        assert!((mean - want).abs() < 1e-5, "{d}: want {want}");
        assert!(lo <= mean && mean <= hi && lo < hi, "{d}");
    }
    // log replay scores above IDM on every resample of these scenarios
    assert!(
        diffs[0]["difference"]["lo"].as_f64().unwrap() > 0.0,
        "{cmp}"
    );
    let mismatch = stopgo()
        .args(["compare", "--metric", "no_such_field"])
        .args([&idm, &cv])
        .output()
        .expect("runs stopgo");
    assert!(!mismatch.status.success());
    let err = String::from_utf8_lossy(&mismatch.stderr);
    assert!(err.contains("no numeric field \"no_such_field\""), "{err}");

    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("paper's setting"), "{report}");

    // The what-if braking benchmark on the clean test split: IDM stops behind a leader braking
    // to a stop, constant speed runs into it.
    let whatif = parse_json(&out.join("whatif.json"));
    let md = std::fs::read_to_string(out.join("whatif.md")).unwrap();
    let png = std::fs::read(out.join("whatif.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG"));
    assert_eq!(whatif["config"]["seed"].as_u64(), Some(3));
    let scenes = whatif["scenes"].as_array().unwrap().len();
    assert!((1..=4).contains(&scenes), "{scenes} what-if scenes");
    let row = |m: &str| -> &Value {
        whatif["methods"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["method"] == m)
            .unwrap_or_else(|| panic!("no what-if row {m}: {md}"))
    };
    let field = |m: &str, k: &str| row(m)[k].as_f64().unwrap_or_else(|| panic!("{m}: {k}"));
    assert_eq!(whatif["methods"].as_array().unwrap().len(), 2, "{md}");
    assert!(
        field("IDM", "first_follower_stop_share")
            > field("constant speed", "first_follower_stop_share"),
        "{md}"
    );
    assert!(
        field("constant speed", "first_follower_collision_rate")
            > field("IDM", "first_follower_collision_rate"),
        "{md}"
    );
    assert!(
        md.contains("| IDM | ") && md.contains("| constant speed | "),
        "{md}"
    );
    assert!(
        report.contains("## What-if braking") && report.contains("(whatif.png)"),
        "{report}"
    );
    let idm_row = md.lines().find(|l| l.starts_with("| IDM | ")).unwrap();
    assert!(
        report.contains(idm_row),
        "the table in the report: {report}"
    );
    let stages = parse_json(&out.join("stages.json"));
    assert!(
        stages["stages"]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s[0] == "what-if braking"),
        "{stages}"
    );
    if real.is_some() {
        let t = parse_json(&out.join("table2_real_i24.json"));
        assert_eq!(t.as_object().unwrap().len(), 1);
        check_target(&t, "real_i24");
        assert!(report.contains("Table 2 on real I-24 data"));
    }
    std::fs::remove_dir_all(&out).ok();
}
