//! The main job end to end at a tiny budget: every artefact exists and parses.

use std::path::Path;
use std::process::Command;

fn stopgo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stopgo"))
}

fn parse_json(p: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn png(p: &Path) {
    let b = std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    assert!(
        b.len() > 1000 && b.starts_with(b"\x89PNG"),
        "{} is not a PNG",
        p.display()
    );
}

#[test]
fn demo_at_a_tiny_budget_writes_every_artefact() {
    let out = std::env::temp_dir().join(format!("stopgo-demo-e2e-{}", std::process::id()));
    let web = out.join("web-assets");
    let status = stopgo()
        .args([
            "demo",
            "--budget",
            "0.02",
            "--rollouts",
            "4",
            "--quiet",
            "--seed",
            "3",
            "--losses",
            "ce,ls",
        ])
        .arg("--out")
        .arg(&out)
        .arg("--web-assets")
        .arg(&web)
        .args(
            std::env::var("STOPGO_DEMO_TEST_ARGS")
                .unwrap_or_default()
                .split_whitespace(),
        )
        .status()
        .expect("runs stopgo");
    assert!(status.success());

    // Table 2 in all three forms, with every method and sane numbers.
    let table = parse_json(&out.join("table2.json"));
    let table = &table["clean"]["methods"];
    let methods: Vec<&String> = table.as_object().unwrap().keys().collect();
    assert!(methods.iter().any(|m| *m == "IDM") && methods.iter().any(|m| *m == "constant speed"));
    let smart = methods.iter().filter(|m| m.starts_with("SMART")).count();
    assert_eq!(smart, 2, "one SMART row per trained loss: {methods:?}");
    for (m, v) in table.as_object().unwrap() {
        let r = v["challenge_2025"]["bucketed_metrics"]["realism_meta_metric"]
            .as_f64()
            .unwrap();
        assert!(r > 0.0 && r <= 1.0, "{m}: realism {r}");
        assert!(
            v["freeway"]["bucketed_metrics"]["min_ade"]
                .as_f64()
                .unwrap()
                >= 0.0
        );
    }
    let md = std::fs::read_to_string(out.join("table2.md")).unwrap();
    let rows = md.lines().filter(|l| l.starts_with("| ")).count();
    let sections = md.lines().filter(|l| l.starts_with("### ")).count();
    assert_eq!(rows, sections * (1 + methods.len()), "{md}");
    png(&out.join("table2.png"));

    // Report, stage times, data summary, time-space diagrams, submissions.
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## Table 2") && report.contains("timespace-logged.png"));
    png(&out.join("timespace-logged.png"));
    png(&out.join("timespace-simulated-idm.png"));
    let stages = parse_json(&out.join("stages.json"));
    assert!(stages["stages"].as_array().unwrap().len() >= 5);
    // the two losses trained at once, each in its own `stopgo train` process with its log
    let names: Vec<&str> = stages["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s[0].as_str().unwrap())
        .collect();
    assert!(
        names.contains(&"train SMART (ce, ls), one process each"),
        "{names:?}"
    );
    for loss in ["ce", "ls"] {
        let log = std::fs::read_to_string(out.join(format!("models/{loss}-nano/train.log")))
            .expect("train.log");
        assert!(log.contains("model nano"), "{log}");
    }
    let summary = parse_json(&out.join("data/summary.json"));
    assert!(summary["splits"]["test"]["scenarios"].as_u64().unwrap() > 0);
    let sub = stopgo_core::io::read_submission(&out.join("submissions/idm.binproto")).unwrap();
    assert!(!sub.scenario_rollouts.is_empty());
    assert_eq!(sub.scenario_rollouts[0].joint_scenes.len(), 4);
    let params = parse_json(&out.join("idm_params.json"));
    assert!(params["v0"].as_f64().unwrap() > 0.0, "{params}");
    // The table's IDM row is what `stopgo eval` computes from the written submission (the
    // test shards hold more scenarios than were rolled out: those are skipped).
    let tests: Vec<_> = std::fs::read_dir(out.join("data"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("test"))
        .collect();
    assert!(!tests.is_empty());
    let eval = stopgo()
        .args(["eval", "--json", "--quiet", "--scenarios"])
        .args(&tests)
        .arg("--submission")
        .arg(out.join("submissions/idm.binproto"))
        .output()
        .expect("runs stopgo eval");
    assert!(
        eval.status.success(),
        "{}",
        String::from_utf8_lossy(&eval.stderr)
    );
    let scored: serde_json::Value = serde_json::from_slice(&eval.stdout).unwrap();
    let (t, e) = (
        &table["IDM"]["challenge_2025"]["bucketed_metrics"],
        &scored["bucketed_metrics"],
    );
    for k in ["realism_meta_metric", "kinematic_metrics", "min_ade"] {
        let (a, b) = (t[k].as_f64().unwrap(), e[k].as_f64().unwrap());
        assert!((a - b).abs() < 1e-5, "{k}: table {a}, eval {b}");
    }
    assert_eq!(
        scored["num_scenarios"].as_u64(),
        table["IDM"]["challenge_2025"]["num_scenarios"].as_u64()
    );
    // the report says which data the IDM fit used
    let with_ngsim = std::env::var("STOPGO_DEMO_TEST_ARGS").is_ok_and(|a| a.contains("--ngsim"));
    let fit_line = if with_ngsim {
        "IDM fit: training split plus NGSIM"
    } else {
        "IDM fit: training split only"
    };
    assert!(report.contains(fit_line), "{report}");

    // Web assets: sample scenarios that decode, IDM parameters.
    let sample = stopgo_core::io::read_scenarios(&web.join("sample.tfrecord")).unwrap();
    assert!(!sample.is_empty());
    parse_json(&web.join("idm_params.json"));
    // The exported browser model (f16 nano) with its training curve.
    let cfg = parse_json(&web.join("smart/config.json"));
    assert_eq!(cfg["model"]["name"], "nano");
    assert_eq!(cfg["precision"], "f16");
    parse_json(&web.join("smart/vocab.json"));
    assert!(
        std::fs::metadata(web.join("smart/model.bpk"))
            .unwrap()
            .len()
            > 100_000
    );
    png(&out.join("models/ls-nano/loss.png"));
    assert!(
        std::fs::read_to_string(out.join("models/ce-nano/metrics.csv"))
            .unwrap()
            .lines()
            .count()
            > 2
    );
    std::fs::remove_dir_all(&out).ok();
}

/// The noise sweep end to end at a tiny budget: one loss, three ψ levels, table and plot.
#[test]
fn sweep_at_a_tiny_budget_scores_every_noise_level() {
    let out = std::env::temp_dir().join(format!("stopgo-sweep-e2e-{}", std::process::id()));
    let sweep = || {
        let mut c = stopgo();
        c.args([
            "sweep",
            "--budget",
            "0.02",
            "--losses",
            "ce",
            "--rollouts",
            "2",
            "--quiet",
        ])
        .arg("--out")
        .arg(&out);
        c
    };
    let status = sweep().status().expect("runs stopgo");
    assert!(status.success());
    let cells = parse_json(&out.join("sweep.json"));
    let cells = cells.as_array().unwrap();
    assert_eq!(cells.len(), 3, "clean, i24-like, heavy × ce");
    let noises: Vec<&str> = cells.iter().map(|c| c["noise"].as_str().unwrap()).collect();
    assert_eq!(noises, ["clean", "i24-like", "heavy"]);
    for c in cells {
        let r = c["scores"]["challenge_2025"]["bucketed_metrics"]["realism_meta_metric"]
            .as_f64()
            .unwrap();
        assert!(r > 0.0 && r <= 1.0, "{c}");
    }
    // The noisy levels train on different observations than the clean one.
    let curve =
        |n: &str| std::fs::read_to_string(out.join(n).join("models/ce-nano/metrics.csv")).unwrap();
    assert_ne!(curve("clean"), curve("heavy"));
    let md = std::fs::read_to_string(out.join("sweep.md")).unwrap();
    assert!(md.contains("| SMART (CE) |"), "{md}");
    assert!(md.contains(" ["), "realism with its interval: {md}");
    png(&out.join("sweep.png"));

    // Rerun into the same folder: data and models are kept, not made again, and the scores
    // are the same seeded rollouts of the same models.
    let model = |n: &str| out.join(n).join("models/ce-nano/model/model.bpk");
    let stamp = |n: &str| std::fs::metadata(model(n)).unwrap().modified().unwrap();
    let before: Vec<_> = ["clean", "i24-like", "heavy"].map(stamp).into();
    let first = parse_json(&out.join("sweep.json"));
    let rerun = sweep().output().expect("runs stopgo");
    assert!(rerun.status.success());
    let log = String::from_utf8_lossy(&rerun.stderr);
    assert_eq!(log.matches("reusing the data").count(), 3, "{log}");
    assert_eq!(log.matches("models/ce-nano (ce)").count(), 3, "{log}");
    let after: Vec<_> = ["clean", "i24-like", "heavy"].map(stamp).into();
    assert_eq!(before, after, "the models were not trained again");
    let again = parse_json(&out.join("sweep.json"));
    let realism = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|c| {
                c["scores"]["challenge_2025"]["bucketed_metrics"]["realism_meta_metric"]
                    .as_f64()
                    .unwrap()
            })
            .collect()
    };
    assert_eq!(realism(&again), realism(&first));
    std::fs::remove_dir_all(&out).ok();
}

/// `demo --data` on the real I-24 MOTION JSON fixture: imported, split, every method scored.
#[test]
fn demo_runs_on_real_i24_json() {
    let Some(json) = stopgo_tests::fixture("i24/REC_ii_Bhat.json") else {
        return;
    };
    let out = std::env::temp_dir().join(format!("stopgo-demo-i24-{}", std::process::id()));
    let status = stopgo()
        .args([
            "demo",
            "--budget",
            "0.02",
            "--rollouts",
            "2",
            "--losses",
            "ce",
            "--quiet",
        ])
        .arg("--data")
        .arg(&json)
        .arg("--out")
        .arg(&out)
        .arg("--web-assets")
        .arg(out.join("web"))
        .status()
        .expect("runs stopgo");
    assert!(status.success());
    let table = parse_json(&out.join("table2.json"));
    let methods: Vec<&String> = table["clean"]["methods"]
        .as_object()
        .unwrap()
        .keys()
        .collect();
    assert_eq!(
        methods.len(),
        6,
        "3 references, 2 baselines, 1 SMART: {methods:?}"
    );
    // The import's 60 s blocks give named train*/test* shards (else an 80/10/10 cut).
    let test_files: Vec<_> = std::fs::read_dir(out.join("data"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("test"))
        .collect();
    assert!(!test_files.is_empty());
    assert!(
        test_files
            .iter()
            .map(|f| stopgo_core::io::read_scenarios(f).unwrap().len())
            .sum::<usize>()
            > 0
    );
    std::fs::remove_dir_all(&out).ok();
}
