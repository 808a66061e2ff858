//! `stopgo data import-i24` → `stopgo inspect` → `stopgo data stats` on a real I-24 fixture.

mod common;
use common::stopgo;

use stopgo_tests::fixture;

#[test]
fn import_inspect_and_stats() {
    let Some(json) = fixture("i24/REC_i_RT_LINEAR_ST30.json") else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("stopgo-data-cli-{}", std::process::id()));
    let out = dir.join("shards");
    let (ok, stdout, stderr) = stopgo(&[
        "data",
        "import-i24",
        json.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--stride",
        "30",
    ]);
    assert!(ok, "{stdout}\n{stderr}");
    assert!(stdout.contains("removed: lateral jump"), "{stdout}");
    assert!(stdout.contains("trajectories read       49"), "{stdout}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let n = summary["filters"]["scenarios"].as_u64().unwrap();
    assert!(n >= 20, "{n} scenarios");
    let shard = out.join("train.tfrecord-00000-of-00001");
    assert!(shard.exists());

    let (ok, stdout, stderr) = stopgo(&["inspect", "--json", out.to_str().unwrap()]);
    assert!(ok, "{stderr}");
    let rep: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    // 60 s split blocks: the 68 s recording spreads over more than one split's shard.
    let files = rep.as_array().unwrap();
    let sum = |f: &dyn Fn(&serde_json::Value) -> Option<u64>| -> u64 {
        files.iter().map(|r| f(r).unwrap_or(0)).sum()
    };
    assert_eq!(sum(&|r| r["scenarios"].as_u64()), n);
    assert_eq!(sum(&|r| r["steps"]["91"].as_u64()), n);

    let plots = dir.join("plots");
    let (ok, stdout, stderr) = stopgo(&[
        "data",
        "stats",
        out.to_str().unwrap(),
        "--plots",
        plots.to_str().unwrap(),
        "--json",
    ]);
    assert!(ok, "{stderr}");
    let st: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let slow = st["fraction_below_3_mps"].as_f64().unwrap();
    assert!(slow > 0.15 && slow < 0.5, "{slow}");
    assert!((st["dt_min"].as_f64().unwrap() - 0.1).abs() < 1e-9);
    for f in [
        "vehicles_per_scenario.png",
        "speed_distribution.png",
        "trajectories.png",
    ] {
        let bytes = std::fs::read(plots.join(f)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{f}");
        assert!(bytes.len() > 2000, "{f}: {} bytes", bytes.len());
    }

    // Bad input: a clear error, no panic, and the dataset already there stays as it was.
    let listing = || {
        let mut v: Vec<String> = std::fs::read_dir(&out)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n != ".stopgo.lock") // the writer's lock (trainer/src/output_lock.rs)
            .collect();
        v.sort();
        v
    };
    let before = listing();
    let summary_before = std::fs::read(out.join("summary.json")).unwrap();
    let (ok, _, stderr) = stopgo(&[
        "data",
        "import-i24",
        json.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(
        stderr.contains(out.to_str().unwrap()) && stderr.contains("--overwrite"),
        "{stderr}"
    );
    let bad = dir.join("bad.json");
    std::fs::write(&bad, "{\"not\": \"an array\"}").unwrap();
    let skipped = dir.join("skipped.json");
    std::fs::write(&skipped, r#"[{"timestamp": [1, 2]}, {"timestamp": [0, 1e6], "x_position": [0, 9], "y_position": [1, 1], "direction": 1}]"#).unwrap();
    for (file, want) in [(&bad, "line 1"), (&skipped, "none of its 2 trajectories")] {
        let (ok, _, stderr) = stopgo(&[
            "data",
            "import-i24",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--overwrite",
        ]);
        assert!(!ok);
        assert!(stderr.contains(want), "{stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert_eq!(listing(), before);
        assert_eq!(
            std::fs::read(out.join("summary.json")).unwrap(),
            summary_before
        );
    }
    assert!(
        stopgo(&[
            "data",
            "import-i24",
            skipped.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--overwrite"
        ])
        .2
        .contains("more than the limit of 3600 s")
    );
    // --overwrite replaces the whole set: no shard of the old one is left beside the new
    let (ok, stdout, stderr) = stopgo(&[
        "data",
        "import-i24",
        json.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--per-shard",
        "2",
        "--overwrite",
    ]);
    assert!(ok, "{stdout}\n{stderr}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let mut listed: Vec<String> = summary["shards"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            std::path::Path::new(p.as_str().unwrap())
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    listed.push("summary.json".into());
    listed.sort();
    assert_eq!(listing(), listed);
    assert!(!shard.exists(), "old shard left beside the new set");
    std::fs::remove_dir_all(&dir).unwrap();
}
