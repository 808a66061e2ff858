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
    // quarter of the way from the floor to the peak (2.5e-4 if the cap were ignored), and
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
    let expect = 5e-6 + (5e-4 - 5e-6) * 0.25;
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
    let sub = stopgo_core::Submission::read_binproto(&sub).expect("submission decodes");
    assert_eq!(sub.scenario_rollouts.len(), 2);
    let scene = &sub.scenario_rollouts[0].joint_scenes[1];
    assert_eq!(scene.trajectories.len(), 4);
    assert!(
        scene
            .trajectories
            .iter()
            .all(|t| t.x.len() == 80 && t.x.iter().all(|v| v.is_finite()))
    );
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
