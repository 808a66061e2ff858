//! `stopgo train` → `--resume` → `stopgo export` on synthetic freeway shards.

use std::path::Path;
use std::process::Command;

fn stopgo(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_stopgo"))
        .args(args)
        .output()
        .expect("run stopgo")
}

fn write_shards(dir: &Path) {
    let train: Vec<_> = (0..4)
        .map(|s| stopgo_model::testdata::freeway(s, 2, 2))
        .collect();
    let val: Vec<_> = (10..12)
        .map(|s| stopgo_model::testdata::freeway(s, 2, 2))
        .collect();
    stopgo_core::io::write_scenarios(&dir.join("train-00000.tfrecord"), &train).expect("train");
    stopgo_core::io::write_scenarios(&dir.join("val-00000.tfrecord"), &val).expect("val");
    let test = [stopgo_model::testdata::freeway(20, 2, 2)];
    stopgo_core::io::write_scenarios(&dir.join("test-00000.tfrecord"), &test).expect("test");
}

/// `stopgo train` of a nano model on the shards in `data`, batches of 2, 32 tokens, quiet.
fn nano_train<'a>(data: &'a str, out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec![
        "train",
        "--data",
        data,
        "--out",
        out,
        "--config",
        "nano",
        "--batch-size",
        "2",
        "--vocab-size",
        "32",
        "--quiet",
    ];
    v.extend_from_slice(extra);
    v
}

#[test]
fn train_resume_export() {
    let root = std::env::temp_dir().join(format!("stopgo-train-cli-{}", std::process::id()));
    let data = root.join("data");
    let out = root.join("run");
    let web = root.join("web");
    std::fs::create_dir_all(&data).expect("mkdir");
    write_shards(&data);
    let (d, o) = (data.to_str().expect("utf8"), out.to_str().expect("utf8"));
    let common = nano_train(
        d,
        o,
        &["--loss", "sce", "--epochs", "2", "--checkpoint-every", "1"],
    );
    let mut first: Vec<&str> = common.to_vec();
    first.extend(["--max-steps", "3"]);
    let r = stopgo(&first);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(out.join("checkpoint/model.bpk").exists());
    assert!(out.join("checkpoint/optim.bpk").exists());
    // The 3-step cap is the schedule's length: the third step runs at lr_at(2 of 3), a
    // quarter of the way from the floor to the peak (near the peak if the cap were ignored), and
    // the capped run ends with a validation pass (epoch 1 at step 2, then step 3).
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).expect("metrics");
    let lrs: Vec<f64> = metrics
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .nth(4)
                .and_then(|s| s.parse().ok())
                .expect("lr")
        })
        .collect();
    assert_eq!(lrs.len(), 3);
    let expect = 1e-5 + (1e-3 - 1e-5) * 0.25;
    assert!((lrs[2] - expect).abs() < 1e-7, "{lrs:?}");
    let val = std::fs::read_to_string(out.join("val.csv")).expect("val");
    assert_eq!(val.lines().count(), 3, "{val}");
    assert!(val.lines().nth(2).expect("row").contains(",3,"), "{val}");
    let r = stopgo(&[common.as_slice(), &["--resume", "--max-steps", "4"]].concat());
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).expect("metrics");
    let steps: Vec<u64> = metrics
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .next()
                .and_then(|s| s.parse().ok())
                .expect("step")
        })
        .collect();
    assert_eq!(
        steps,
        vec![1, 2, 3, 4],
        "2 epochs × 2 steps, no duplicates after resume"
    );
    let val = std::fs::read_to_string(out.join("val.csv")).expect("val");
    assert_eq!(val.lines().count(), 4, "{val}");
    assert!(std::fs::metadata(out.join("loss.png")).expect("png").len() > 100);
    assert!(out.join("model/config.json").exists());
    // an f16 snapshot after every validation pass (steps 2, 3 and 4), for learning curves
    let mut snaps: Vec<String> = std::fs::read_dir(out.join("snapshots"))
        .expect("snapshots")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    snaps.sort();
    assert_eq!(snaps, ["step-000002", "step-000003", "step-000004"]);
    let snap_cfg =
        std::fs::read_to_string(out.join("snapshots/step-000003/config.json")).expect("config");
    assert!(
        snap_cfg.contains("\"steps\": 3") && snap_cfg.contains("\"f16\""),
        "{snap_cfg}"
    );
    // a snapshot exports like a checkpoint, with its run's records
    let snap_out = root.join("snap-export");
    let r = stopgo(&[
        "export",
        "--checkpoint",
        out.join("snapshots/step-000003").to_str().expect("utf8"),
        "--out",
        snap_out.to_str().expect("utf8"),
        "--half",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let exported = std::fs::read_to_string(snap_out.join("config.json")).expect("config");
    assert!(exported.contains("\"steps\": 3"), "{exported}");
    assert!(snap_out.join("val.csv").is_file() && snap_out.join("metrics.csv").is_file());
    // `stopgo curve` scores each snapshot on the test split and reads val.csv's CE
    let r = stopgo(&[
        "curve",
        "--run",
        o,
        "--data",
        d,
        "--scenarios",
        "1",
        "--rollouts",
        "2",
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let csv = std::fs::read_to_string(out.join("curve/curve.csv")).expect("curve.csv");
    let rows = |kind: &str| csv.lines().filter(|l| l.starts_with(kind)).count();
    assert_eq!((rows("val_ce,"), rows("test_realism,")), (3, 3), "{csv}");
    // scenes seen = steps × batch size (2)
    assert!(csv.contains("test_realism,4,8,"), "{csv}");
    let md = String::from_utf8_lossy(&r.stdout);
    assert!(
        md.contains("| constant speed |") && md.contains("realism above IDM"),
        "{md}"
    );
    assert!(
        out.join("curve/curve-realism.png").exists() && out.join("curve/curve-ce.png").exists()
    );
    // `stopgo tune` ranks sampling settings on the validation split, paired with the default
    let model = out.join("model");
    let m = model.to_str().expect("utf8");
    let tune = |extra: &[&str]| {
        let base = [
            "tune",
            "--model",
            m,
            "--data",
            d,
            "--scenarios",
            "2",
            "--rollouts",
            "2",
        ];
        stopgo(&[base.as_slice(), extra, &["--quiet"]].concat())
    };
    let r = tune(&["--top-k", "1,3", "--temperature", "1"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let table = String::from_utf8_lossy(&r.stdout);
    assert_eq!(
        table.lines().filter(|l| l.starts_with("| top_k=")).count(),
        2,
        "{table}"
    );
    assert!(
        table.contains("| model's own |") && table.contains("on 2 validation scenarios"),
        "{table}"
    );
    let r = tune(&["--top-k", "0"]);
    assert!(!r.status.success());
    assert!(
        stderr(&r).contains("top-k must be at least 1"),
        "{}",
        stderr(&r)
    );
    // --validate reports the checkpoint's plain cross-entropy, the number val.csv's last row
    // (the pass at step 4) recorded, and writes nothing
    let records = || {
        let files = ["metrics.csv", "val.csv", "loss.png"].map(|f| std::fs::read(out.join(f)).ok());
        (snapshot(&out.join("checkpoint")), files)
    };
    let before = records();
    let r = stopgo(&["train", "--data", d, "--out", o, "--validate", "--quiet"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let line = String::from_utf8_lossy(&r.stdout).to_string();
    assert!(line.starts_with("step 4: val sce loss "), "{line}");
    let number_after = |key: &str| -> f64 {
        let rest = &line[line.find(key).expect(key) + key.len()..];
        let end = rest.find([',', ' ']).unwrap_or(rest.len());
        rest[..end].parse().expect("number")
    };
    let (loss, ce) = (number_after("loss "), number_after("cross-entropy "));
    let last: Vec<f64> = val
        .lines()
        .last()
        .expect("row")
        .split(',')
        .map(|c| c.parse().unwrap_or(f64::NAN))
        .collect();
    assert_eq!(last.len(), 7, "{val}");
    assert!(
        (last[6] - ce).abs() < 1e-3,
        "val.csv CE {} vs --validate {ce}",
        last[6]
    );
    assert!(
        (last[2] - loss).abs() < 1e-3,
        "val.csv loss {} vs {loss}",
        last[2]
    );
    assert!(
        ce > 0.0 && (ce - loss).abs() > 1e-3,
        "sce loss {loss} vs CE {ce}"
    );
    assert!(records() == before, "--validate wrote into the run");

    let w = web.to_str().expect("utf8");
    let ck = out.join("model");
    let r = stopgo(&[
        "export",
        "--checkpoint",
        ck.to_str().expect("utf8"),
        "--out",
        w,
        "--half",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let cfg = std::fs::read_to_string(web.join("config.json")).expect("config");
    assert!(cfg.contains("\"f16\""), "{cfg}");
    assert!(web.join("vocab.json").exists() && web.join("model.bpk").exists());
    // the run's records travel with the exported model
    for f in ["metrics.csv", "val.csv", "loss.png"] {
        let (a, b) = (std::fs::read(out.join(f)), std::fs::read(web.join(f)));
        assert!(
            a.is_ok() && a.ok() == b.ok(),
            "{f} not copied beside the model"
        );
    }

    // The trained model drives `stopgo rollout` like the baselines, from the export too.
    let sub = root.join("smart.binproto");
    let spec = format!("smart:{w}");
    let r = stopgo(&[
        "rollout",
        "--policy",
        &spec,
        "--data",
        data.join("val-00000.tfrecord").to_str().expect("utf8"),
        "--rollouts",
        "2",
        "--out",
        sub.to_str().expect("utf8"),
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let sub = stopgo_core::io::read_submission(&sub).expect("submission decodes");
    assert_eq!(sub.scenario_rollouts.len(), 2);
    let scene = &sub.scenario_rollouts[0].joint_scenes[1];
    assert_eq!(scene.trajectories.len(), 4);
    assert!(
        scene
            .trajectories
            .iter()
            .all(|t| t.x.len() == 80 && t.x.iter().all(|v| v.is_finite()))
    );
    // an export with a stored sampling: `smart:DIR` samples that way (top-1 rolls every
    // seed out alike, where the default top-5 does not)
    let greedy = root.join("greedy");
    let g = greedy.to_str().expect("utf8");
    let ckm = ck.to_str().expect("utf8");
    let export_sampling = |spec: &str| {
        stopgo(&[
            "export",
            "--checkpoint",
            ckm,
            "--out",
            g,
            "--sampling",
            spec,
        ])
    };
    let r = export_sampling("top_k=0");
    assert!(
        !r.status.success() && stderr(&r).contains("top-k must be at least 1"),
        "{}",
        stderr(&r)
    );
    assert!(!greedy.exists());
    let r = export_sampling("top_k=1");
    assert!(r.status.success(), "{}", stderr(&r));
    let cfg = std::fs::read_to_string(greedy.join("config.json")).expect("config");
    assert!(cfg.contains("\"sampling\""), "{cfg}");
    let greedy_sub = root.join("greedy.binproto");
    let r = stopgo(&[
        "rollout",
        "--policy",
        &format!("smart:{g}"),
        "--data",
        data.join("val-00000.tfrecord").to_str().expect("utf8"),
        "--rollouts",
        "2",
        "--out",
        greedy_sub.to_str().expect("utf8"),
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    let greedy_sub = stopgo_core::io::read_submission(&greedy_sub).expect("submission");
    let scenes = &greedy_sub.scenario_rollouts[0].joint_scenes;
    assert_eq!(scenes[0].trajectories, scenes[1].trajectories);
    let scenes = &sub.scenario_rollouts[0].joint_scenes;
    assert_ne!(scenes[0].trajectories, scenes[1].trajectories);

    // a model folder saved before checksums existed: rolls out after a warning naming it,
    // and an export in place writes its checksums (an export into a checkpoint is refused)
    std::fs::remove_file(web.join("checksums.json")).expect("remove checksums");
    let r = stopgo(&[
        "rollout",
        "--policy",
        &spec,
        "--data",
        data.join("val-00000.tfrecord").to_str().expect("utf8"),
        "--rollouts",
        "2",
        "--out",
        root.join("smart2.binproto").to_str().expect("utf8"),
        "--quiet",
    ]);
    let e = stderr(&r);
    assert!(r.status.success(), "{e}");
    assert!(
        e.contains(&format!("warning: {w} has no checksums.json")) && e.contains("unchecked"),
        "{e}"
    );
    let r = stopgo(&["export", "--checkpoint", w, "--out", w, "--half"]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(web.join("checksums.json").exists());
    let ckd = out.join("checkpoint");
    let ckd = ckd.to_str().expect("utf8");
    let r = stopgo(&["export", "--checkpoint", w, "--out", ckd]);
    assert!(!r.status.success() && stderr(&r).contains("holds a training checkpoint"));
    let r = stopgo(&[
        "rollout",
        "--policy",
        "smart:/no/such/model",
        "--data",
        d,
        "--out",
        "x.binproto",
    ]);
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("/no/such/model"));

    let bad = stopgo(&[
        "train",
        "--data",
        root.join("missing").to_str().expect("utf8"),
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("missing"));
    let _ = std::fs::remove_dir_all(&root);
}

/// Ctrl-C (SIGINT) during training saves a checkpoint at the step it stopped, and `--resume`
/// picks up from there.
#[cfg(unix)]
#[test]
fn ctrl_c_saves_a_checkpoint() {
    let root = std::env::temp_dir().join(format!("stopgo-ctrlc-{}", std::process::id()));
    let data = root.join("data");
    let out = root.join("run");
    std::fs::create_dir_all(&data).expect("mkdir");
    write_shards(&data);
    let (d, o) = (data.to_str().expect("utf8"), out.to_str().expect("utf8"));
    let args = nano_train(
        d,
        o,
        &["--epochs", "100000", "--checkpoint-every", "1000000"],
    );
    let child = Command::new(env!("CARGO_BIN_EXE_stopgo"))
        .args(args)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    // metrics.csv is created after the handler is installed, right before the first step
    let t0 = std::time::Instant::now();
    while !out.join("metrics.csv").exists() {
        assert!(t0.elapsed().as_secs() < 120, "training did not start");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(kill.success());
    let r = child.wait_with_output().expect("wait");
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    assert!(err.contains("interrupted at step"), "{err}");
    let state = std::fs::read_to_string(out.join("checkpoint/train_state.json")).expect("state");
    let v: serde_json::Value = serde_json::from_str(&state).expect("json");
    let step = v["step"].as_u64().expect("step");
    assert!((1..100_000).contains(&step), "{state}");
    assert!(
        err.contains(&format!("interrupted at step {step}")),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

fn stderr(r: &std::process::Output) -> String {
    String::from_utf8_lossy(&r.stderr).into_owned()
}

/// Every file of a checkpoint folder, by name.
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .expect("checkpoint dir")
        .flatten()
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).expect("read"),
            )
        })
        .collect();
    v.sort();
    v
}

/// A folder with a run is refused without --resume/--overwrite; --resume keeps its loss and
/// model; a flipped byte is named; a diverged loss leaves the checkpoint as it was.
#[test]
fn a_run_folder_is_never_lost() {
    let root = std::env::temp_dir().join(format!("stopgo-train-safe-{}", std::process::id()));
    let data = root.join("data");
    let out = root.join("run");
    std::fs::create_dir_all(&data).expect("mkdir");
    write_shards(&data);
    let (d, o) = (data.to_str().expect("utf8"), out.to_str().expect("utf8"));
    for (flag, value) in [
        ("--batch-size", "0"),
        ("--lr", "-1"),
        ("--epochs", "0"),
        ("--max-steps", "0"),
    ] {
        let r = stopgo(&nano_train(d, o, &[flag, value]));
        assert!(!r.status.success(), "{flag} {value} accepted");
        assert!(stderr(&r).contains(flag), "{flag}: {}", stderr(&r));
        assert!(!out.join("metrics.csv").exists());
    }
    let first = nano_train(d, o, &["--max-steps", "2", "--checkpoint-every", "1000"]);
    let r = stopgo(&first);
    assert!(r.status.success(), "{}", stderr(&r));
    let ckpt = out.join("checkpoint");
    assert!(ckpt.join("checksums.json").exists() && out.join("model/checksums.json").exists());
    let before = snapshot(&ckpt);

    // the same command again: refused, nothing touched
    let r = stopgo(&first);
    let e = stderr(&r);
    assert!(!r.status.success(), "{e}");
    assert!(
        e.contains(o) && e.contains("--resume") && e.contains("--overwrite"),
        "{e}"
    );
    assert_eq!(snapshot(&ckpt), before);

    // --resume with another loss or model: an error naming both
    let r = stopgo(&nano_train(d, o, &["--resume", "--loss", "ce"]));
    let e = stderr(&r);
    assert!(
        !r.status.success() && e.contains("--loss ce") && e.contains("(ls)"),
        "{e}"
    );
    let r = stopgo(&[
        "train", "--data", d, "--out", o, "--resume", "--config", "tiny", "--quiet",
    ]);
    let e = stderr(&r);
    assert!(
        !r.status.success() && e.contains("--config tiny") && e.contains("(nano)"),
        "{e}"
    );

    // one flipped byte in the optimizer state: named, not resumed
    let optim = ckpt.join("optim.bpk");
    let good = std::fs::read(&optim).expect("optim");
    let mut bad = good.clone();
    let mid = bad.len() / 2;
    bad[mid] ^= 0x40;
    std::fs::write(&optim, &bad).expect("write");
    let r = stopgo(&nano_train(d, o, &["--resume", "--max-steps", "3"]));
    let e = stderr(&r);
    assert!(
        !r.status.success() && e.contains("optim.bpk") && e.contains("checksum mismatch"),
        "{e}"
    );
    std::fs::write(&optim, &good).expect("restore");

    // a learning rate that overflows the parameters: the run stops on the non-finite loss
    // and the last good checkpoint stays byte for byte
    let r = stopgo(&nano_train(
        d,
        o,
        &["--resume", "--lr", "1e38", "--max-steps", "12"],
    ));
    let e = stderr(&r);
    assert!(!r.status.success(), "{e}");
    assert!(e.contains("--lr 1e38 replaces"), "{e}");
    assert!(
        e.contains("training diverged") && e.contains("untouched"),
        "{e}"
    );
    assert_eq!(
        snapshot(&ckpt),
        before,
        "checkpoint changed by a diverged run"
    );

    // --overwrite starts afresh
    let r = stopgo(&nano_train(d, o, &["--max-steps", "1", "--overwrite"]));
    assert!(r.status.success(), "{}", stderr(&r));
    let rows = std::fs::read_to_string(out.join("metrics.csv")).expect("metrics");
    assert_eq!(rows.lines().count(), 2, "{rows}");
    let _ = std::fs::remove_dir_all(&root);
}

/// `rollout` removes its temporaries when a later file fails; `eval --strict` refuses a
/// submission that covers only some scenarios or has the wrong rollout count.
#[test]
fn rollout_cleans_up_and_strict_eval_refuses_partial_submissions() {
    let root = std::env::temp_dir().join(format!("stopgo-rollout-safe-{}", std::process::id()));
    let data = root.join("data");
    std::fs::create_dir_all(&data).expect("mkdir");
    let two: Vec<_> = (0..2)
        .map(|s| stopgo_model::testdata::freeway(s, 2, 2))
        .collect();
    let a = data.join("a.tfrecord");
    stopgo_core::io::write_scenarios(&a, &two).expect("a");
    std::fs::write(
        data.join("b.tfrecord"),
        b"not a tfrecord at all, long enough",
    )
    .expect("b");
    let subs = root.join("subs");
    std::fs::create_dir_all(&subs).expect("mkdir");
    let sub = subs.join("cv.binproto");
    let s = sub.to_str().expect("utf8");
    let r = stopgo(&[
        "rollout",
        "--policy",
        "cv",
        "--data",
        data.to_str().expect("utf8"),
        "--out",
        s,
        "--quiet",
    ]);
    assert!(!r.status.success(), "{}", stderr(&r));
    let left: Vec<_> = std::fs::read_dir(&subs).expect("subs").flatten().collect();
    assert!(left.is_empty(), "left behind: {left:?}");

    let aa = a.to_str().expect("utf8");
    let r = stopgo(&[
        "rollout",
        "--policy",
        "cv",
        "--data",
        aa,
        "--out",
        s,
        "--max-scenarios",
        "1",
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    let eval = |extra: &[&str]| {
        let mut v = vec!["eval", "--scenarios", aa, "--submission", s, "--quiet"];
        v.extend_from_slice(extra);
        stopgo(&v)
    };
    assert!(
        eval(&[]).status.success(),
        "lenient eval scores the covered scenario"
    );
    let r = eval(&["--strict"]);
    let e = stderr(&r);
    assert!(!r.status.success(), "{e}");
    assert!(
        e.contains("1 scenario(s) without rollouts") && e.contains(&two[1].id),
        "{e}"
    );
    let r = stopgo(&[
        "rollout",
        "--policy",
        "cv",
        "--data",
        aa,
        "--out",
        s,
        "--rollouts",
        "31",
        "--quiet",
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    let r = eval(&["--strict"]);
    assert!(!r.status.success(), "31 rollouts pass --strict");
    let r = stopgo(&[
        "rollout",
        "--policy",
        "cv",
        "--data",
        aa,
        "--out",
        s,
        "--rollouts",
        "100000000",
    ]);
    let e = stderr(&r);
    assert!(
        !r.status.success() && e.contains("--rollouts 100000000 is outside 1..=1024"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// Every `train` flag given with `--resume` takes effect with a printed line or is refused
/// with the flag and the saved value; the refused ones leave the checkpoint as it was.
#[test]
fn resume_applies_or_refuses_every_flag() {
    let root = std::env::temp_dir().join(format!("stopgo-train-resume-{}", std::process::id()));
    let data = root.join("data");
    let out = root.join("run");
    std::fs::create_dir_all(&data).expect("mkdir");
    write_shards(&data);
    let (d, o) = (data.to_str().expect("utf8"), out.to_str().expect("utf8"));
    // 4 training scenes in batches of 2: 2 steps per epoch; 2 epochs, capped at 2 steps
    let first = nano_train(d, o, &["--epochs", "2", "--max-steps", "2", "--seed", "3"]);
    let r = stopgo(&first);
    assert!(r.status.success(), "{}", stderr(&r));
    let ckpt = out.join("checkpoint");
    let before = snapshot(&ckpt);
    let resume = |extra: &[&str]| {
        let mut v = vec!["train", "--data", d, "--out", o, "--resume", "--quiet"];
        v.extend_from_slice(extra);
        stopgo(&v)
    };
    for (args, saved) in [
        (&["--batch-size", "4"][..], "(2)"),
        (&["--seed", "5"][..], "(3)"),
        (&["--vocab-size", "16"][..], "(32, "),
        (&["--no-dropout"][..], "dropout"),
        (&["--max-scenarios", "2"][..], "4 scenes"),
        (&["--max-steps", "1"][..], "step 2"),
        (&["--keyframe-weight", "10"][..], "no keyframe weighting"),
        (&["--braking-scenes", "4"][..], "no braking-scene repeats"),
    ] {
        let r = resume(args);
        let e = stderr(&r);
        assert!(!r.status.success(), "{args:?} accepted: {e}");
        // one error line naming the flag and the saved value, and no note of a change
        let last = e.trim().lines().last().unwrap_or_default();
        assert!(
            last.starts_with("error: ") && last.contains(&args.join(" ")) && last.contains(saved),
            "{args:?}: {e}"
        );
        assert!(!e.contains("note:"), "{args:?}: {e}");
        assert_eq!(snapshot(&ckpt), before, "{args:?} changed the checkpoint");
    }
    // the saved values given again are fine, and so is another --checkpoint-every
    let r = resume(&[
        "--batch-size",
        "2",
        "--seed",
        "3",
        "--vocab-size",
        "32",
        "--epochs",
        "2",
        "--max-steps",
        "2",
        "--checkpoint-every",
        "40",
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(!stderr(&r).contains("note:"), "{}", stderr(&r));
    // more epochs and a higher cap extend the run, saying so (and how the schedule moves)
    let r = resume(&["--epochs", "3", "--max-steps", "6"]);
    let e = stderr(&r);
    assert!(r.status.success(), "{e}");
    assert!(
        e.contains("--epochs 3 replaces the checkpoint's 2")
            && e.contains("--max-steps 6 replaces the checkpoint's cap (2)")
            && e.contains("now ends at step 6 (was 2)")
            && e.contains("learning rate at step 2"),
        "{e}"
    );
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).expect("metrics");
    assert_eq!(metrics.lines().count(), 1 + 6, "{metrics}");
    let tc = std::fs::read_to_string(ckpt.join("train_config.json")).expect("train config");
    assert!(
        tc.contains("\"epochs\": 3") && tc.contains("\"max_steps\": 6"),
        "{tc}"
    );

    // a checkpoint saved before checksums and the scene count (like runs/nano-ls-long at step
    // 120): resumes after a warning, the training set checked through its steps per epoch
    let st = ckpt.join("train_state.json");
    let state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&st).expect("state")).expect("state json");
    assert_eq!(state["train_scenes"], 4, "{state}");
    let old =
        serde_json::json!({"step": state["step"], "steps_per_epoch": state["steps_per_epoch"]});
    std::fs::write(&st, old.to_string()).expect("old state");
    std::fs::remove_file(ckpt.join("checksums.json")).expect("remove checksums");
    let r = resume(&["--max-scenarios", "2"]);
    let e = stderr(&r);
    assert!(
        !r.status.success() && e.contains("--max-scenarios 2") && e.contains("2 steps per epoch"),
        "{e}"
    );
    let r = resume(&[
        "--epochs",
        "4",
        "--max-steps",
        "7",
        "--checkpoint-every",
        "40",
    ]);
    let e = stderr(&r);
    assert!(r.status.success(), "{e}");
    assert!(
        e.contains("has no checksums.json") && e.contains("unchecked"),
        "{e}"
    );
    assert!(
        ckpt.join("checksums.json").exists(),
        "the next save writes the checksums"
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// The data rows of a run's metrics.csv without the speed column (the last), by step.
fn metric_rows(run: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(run.join("metrics.csv")).expect("metrics");
    text.lines()
        .skip(1)
        .map(|l| l.rsplit_once(',').expect("columns").0.to_string())
        .collect()
}

/// `--warm-start` branches a run at its checkpoint: the branch keeps the source's schedule,
/// vocabulary and history and trains on with its own loss; with the source's loss it is the
/// source resumed, step for step; the same command continues it; a folder holding another run
/// is refused.
#[test]
fn a_warm_start_branches_a_run_with_another_loss() {
    let root = std::env::temp_dir().join(format!("stopgo-train-branch-{}", std::process::id()));
    let data = root.join("data");
    std::fs::create_dir_all(&data).expect("mkdir");
    write_shards(&data);
    let d = data.to_str().expect("utf8");
    let path = |name: &str| root.join(name).to_str().expect("utf8").to_string();
    let (src, ce, ls) = (path("src"), path("ce"), path("ls"));
    let base = ["--loss", "ls", "--epochs", "2", "--seed", "3"];
    let r = stopgo(&[nano_train(d, &src, &base).as_slice(), &["--max-steps", "2"]].concat());
    assert!(r.status.success(), "{}", stderr(&r));
    let branch = |from: &str, out: &str, loss: &str| {
        let mut v = nano_train(d, out, &["--loss", loss, "--max-steps", "4"]);
        v.extend(["--warm-start", from]);
        stopgo(&v)
    };
    let r = branch(&src, &ce, "ce");
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(
        stderr(&r).contains("with loss ce (was ls)"),
        "{}",
        stderr(&r)
    );
    let r = branch(&src, &ls, "ls");
    assert!(r.status.success(), "{}", stderr(&r));
    // the source itself resumed to the same end
    let r = stopgo(
        &[
            nano_train(d, &src, &base).as_slice(),
            &["--resume", "--max-steps", "4"],
        ]
        .concat(),
    );
    assert!(r.status.success(), "{}", stderr(&r));

    let (src_rows, ce_rows, ls_rows) = (
        metric_rows(Path::new(&src)),
        metric_rows(Path::new(&ce)),
        metric_rows(Path::new(&ls)),
    );
    assert_eq!(src_rows.len(), 4, "{src_rows:?}");
    assert_eq!(
        ls_rows, src_rows,
        "a branch with the source's loss is the source resumed"
    );
    assert_eq!(
        ce_rows[..2],
        src_rows[..2],
        "the branch keeps the source's history"
    );
    let lr = |row: &str| row.split(',').nth(4).expect("lr").to_string();
    let loss = |row: &str| row.split(',').nth(2).expect("loss").to_string();
    for i in 2..4 {
        assert_eq!(lr(&ce_rows[i]), lr(&src_rows[i]), "same schedule");
        assert_ne!(loss(&ce_rows[i]), loss(&src_rows[i]), "another loss");
    }
    let cfg = std::fs::read_to_string(root.join("ce/checkpoint/train_config.json")).expect("cfg");
    assert!(cfg.contains("\"Ce\""), "{cfg}");
    let state = std::fs::read_to_string(root.join("ce/checkpoint/train_state.json")).expect("st");
    assert!(state.contains("\"step\": 4"), "{state}");
    let record = std::fs::read_to_string(root.join("ce/warm_start.json")).expect("record");
    assert!(
        record.contains("\"step\": 2") && record.contains("\"from_loss\": \"ls\""),
        "{record}"
    );
    assert_eq!(
        std::fs::read(root.join("src/checkpoint/train_state.json")).expect("src state"),
        std::fs::read(root.join("ls/checkpoint/train_state.json")).expect("ls state"),
    );

    // the same command again continues the finished branch and loses nothing
    let before = std::fs::read(root.join("ce/checkpoint/model.bpk")).expect("model");
    let r = branch(&src, &ce, "ce");
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(
        stderr(&r).contains("continuing the branch"),
        "{}",
        stderr(&r)
    );
    assert_eq!(metric_rows(Path::new(&ce)), ce_rows);
    assert_eq!(
        std::fs::read(root.join("ce/checkpoint/model.bpk")).expect("model"),
        before
    );
    // a folder holding a run that is not this branch (here the source's own) is refused
    let r = branch(&src, &src, "ce");
    assert!(!r.status.success());
    assert!(
        stderr(&r).contains("already holds a training run"),
        "{}",
        stderr(&r)
    );
    assert_eq!(metric_rows(Path::new(&src)), src_rows);
    // a source without a checkpoint is named
    let r = branch(&path("nowhere"), &path("new"), "ce");
    assert!(!r.status.success());
    assert!(stderr(&r).contains("nowhere"), "{}", stderr(&r));
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_fine_tune_starts_from_a_model_in_closed_loop_and_continues() {
    let root = std::env::temp_dir().join(format!("stopgo-train-finetune-{}", std::process::id()));
    let data = root.join("data");
    std::fs::create_dir_all(&data).expect("mkdir");
    write_shards(&data);
    let d = data.to_str().expect("utf8");
    let path = |name: &str| root.join(name).to_str().expect("utf8").to_string();
    let (src, ft) = (path("src"), path("ft"));
    let r = stopgo(&nano_train(d, &src, &["--loss", "ls", "--max-steps", "2"]));
    assert!(r.status.success(), "{}", stderr(&r));
    let model = format!("{src}/model");
    let fine = |extra: &[&str]| {
        let mut v = vec![
            "train",
            "--data",
            d,
            "--out",
            &ft,
            "--fine-tune",
            &model,
            "--loss",
            "ce",
            "--lr",
            "5e-5",
            "--closed-loop",
            "--closed-loop-top-k",
            "8",
            "--quiet",
        ];
        v.extend_from_slice(extra);
        stopgo(&v)
    };
    let r = fine(&["--max-steps", "1"]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(stderr(&r).contains("closed loop (CAT-K)"), "{}", stderr(&r));
    let cfg = std::fs::read_to_string(root.join("ft/checkpoint/train_config.json")).expect("cfg");
    assert!(
        cfg.contains("\"closed_loop\"") && cfg.contains("\"top_k\": 8"),
        "{cfg}"
    );
    // a new run: step 1 of its own schedule, with the source's vocabulary
    assert_eq!(metric_rows(Path::new(&ft)).len(), 1);
    assert_eq!(
        std::fs::read(root.join("src/model/vocab.json")).expect("src vocab"),
        std::fs::read(root.join("ft/checkpoint/vocab.json")).expect("ft vocab"),
    );
    let record = std::fs::read_to_string(root.join("ft/fine_tune.json")).expect("record");
    assert!(record.contains("\"from_steps\": 2"), "{record}");
    // the same command with a later end continues it
    let r = fine(&["--max-steps", "2"]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(
        stderr(&r).contains("continuing the fine-tuning"),
        "{}",
        stderr(&r)
    );
    assert_eq!(metric_rows(Path::new(&ft)).len(), 2);
    // another source into the same folder is refused and leaves the run as it was
    let other = format!("{src}/checkpoint");
    let r = stopgo(&[
        "train",
        "--data",
        d,
        "--out",
        &ft,
        "--fine-tune",
        &other,
        "--quiet",
    ]);
    assert!(!r.status.success());
    assert!(stderr(&r).contains("is fine-tuning"), "{}", stderr(&r));
    assert_eq!(metric_rows(Path::new(&ft)).len(), 2);
    let _ = std::fs::remove_dir_all(&root);
}
