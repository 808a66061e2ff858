//! Faults survived (issue 28): one writer per output folder, killed processes.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn stopgo(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_stopgo"))
        .args(args)
        .output()
        .expect("stopgo runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A fresh scratch folder for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stopgo-faults-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Waits (up to 60 s) until `dir`'s lock file names `pid`.
fn wait_for_holder(dir: &Path, pid: u32) {
    let t0 = Instant::now();
    let want = format!("pid {pid},");
    while t0.elapsed() < Duration::from_secs(60) {
        if std::fs::read_to_string(dir.join(".stopgo.lock")).is_ok_and(|s| s.starts_with(&want)) {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("pid {pid} never took the lock of {}", dir.display());
}

#[test]
fn a_second_writer_is_refused_and_a_killed_holder_leaves_no_stale_lock() {
    let dir = scratch("lock");
    let out = dir.join("data");
    let o = out.to_str().unwrap();
    let mut first = Command::new(env!("CARGO_BIN_EXE_stopgo"))
        .args(["data", "synth", "--out", o, "--hours", "5", "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for_holder(&out, first.id());

    let (ok, _, err) = stopgo(&["data", "synth", "--out", o, "--hours", "0.01", "--quiet"]);
    assert!(!ok, "a second writer into a locked folder was accepted");
    assert!(err.contains(o), "{err}");
    assert!(err.contains(&format!("pid {}", first.id())), "{err}");
    assert!(err.contains("one writer per output folder"), "{err}");
    // a different command into the same folder is refused the same way
    let assets = dir.join("assets");
    let a = assets.to_str().unwrap();
    let (ok, _, err) = stopgo(&["demo", "--out", o, "--baselines-only", "--web-assets", a]);
    assert!(!ok && err.contains(&format!("pid {}", first.id())), "{err}");

    // kill -9: the OS drops the lock with the process, and the next writer goes ahead
    first.kill().unwrap();
    first.wait().unwrap();
    let (ok, stdout, err) = stopgo(&["data", "synth", "--out", o, "--hours", "0.01", "--quiet"]);
    assert!(ok, "{stdout}\n{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Tiny freeway shards (4 training scenes, 2 validation) for quick training runs.
fn write_shards(dir: &Path) {
    let scenes = |r: std::ops::Range<u64>| -> Vec<_> {
        r.map(|s| stopgo_model::testdata::freeway(s, 2, 2))
            .collect()
    };
    std::fs::create_dir_all(dir).unwrap();
    stopgo_core::io::write_scenarios(&dir.join("train-00000.tfrecord"), &scenes(0..4)).unwrap();
    stopgo_core::io::write_scenarios(&dir.join("val-00000.tfrecord"), &scenes(10..12)).unwrap();
}

/// `stopgo train` of a 32-token nano on `data` for 40 steps (20 epochs of 2), a checkpoint
/// after every step, one thread.
fn train_cmd(data: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_stopgo"));
    c.args(["train", "--data", data.to_str().unwrap(), "--out"])
        .arg(out)
        .args([
            "--config",
            "nano",
            "--batch-size",
            "2",
            "--vocab-size",
            "32",
        ])
        .args(["--epochs", "20", "--checkpoint-every", "1", "--quiet"])
        .args(extra)
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

/// Every file under `dir` (recursively) by relative path, for byte comparisons.
fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    fn walk(root: &Path, d: &Path, out: &mut Vec<(String, Vec<u8>)>) {
        for e in std::fs::read_dir(d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                let rel = p.strip_prefix(root).unwrap().display().to_string();
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    let mut v = Vec::new();
    walk(dir, dir, &mut v);
    v.sort();
    v
}

/// Each checkpoint file matches its checksum (a torn file would not).
fn assert_checkpoint_whole(ckpt: &Path) {
    use stopgo_core::io::manifest::{Manifest, read_checked};
    let sums = Manifest::read(ckpt).unwrap().expect("checksums.json");
    assert!(sums.files.len() >= 5, "{}", ckpt.display());
    for name in sums.files.keys() {
        if let Err(e) = read_checked(ckpt, name, Some(&sums)) {
            panic!("torn checkpoint file after a kill: {e}");
        }
    }
}

/// kill -9 at 24 seeded points of a training run (a third of them while a checkpoint is being
/// written), resuming each time with the same command: the final model, checkpoint and
/// metrics equal an uninterrupted run's byte for byte, and no checkpoint is ever torn.
#[cfg(unix)]
#[test]
fn train_killed_anywhere_resumes_to_the_same_bytes() {
    let root = scratch("kill-train");
    let data = root.join("data");
    write_shards(&data);
    let reference = root.join("reference");
    let t0 = Instant::now();
    let r = train_cmd(&data, &reference, &[]).output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let span = t0.elapsed().as_secs_f64();

    let out = root.join("killed");
    let step_s = span / 40.0;
    let steps_done = || {
        std::fs::read_to_string(out.join("metrics.csv")).map_or(0, |m| m.lines().count().max(1) - 1)
    };
    let (mut kills, mut in_checkpoint, mut runs) = (0usize, 0, 0);
    while kills < 24 {
        let resume = out.join("checkpoint").exists() || out.join("checkpoint.old").exists();
        let flag = if resume { "--resume" } else { "--overwrite" };
        let mut child = train_cmd(&data, &out, &[flag]).spawn().unwrap();
        runs += 1;
        // kill i falls in step 1 + 38·i/24 (while starting up when the run is past it), at a
        // seeded point inside the step, or (every third) inside that step's checkpoint write
        let target = 1 + kills * 38 / 24;
        let t = Instant::now();
        while steps_done() < target && t.elapsed().as_secs_f64() < span * 2.0 {
            std::thread::sleep(Duration::from_millis(2));
        }
        let tmp = out.join("checkpoint.tmp");
        if kills % 3 == 2 {
            let t = Instant::now();
            while !tmp.exists() && t.elapsed().as_secs_f64() < step_s * 4.0 {
                std::thread::sleep(Duration::from_millis(1));
            }
        } else {
            let u = (stopgo_core::rng::sub_seed(28, kills as u64) % 10_000) as f64 / 10_000.0;
            std::thread::sleep(Duration::from_secs_f64(u * step_s));
        }
        let writing = tmp.exists();
        if child.try_wait().unwrap().is_some() {
            break; // finished before the kill
        }
        child.kill().unwrap();
        child.wait().unwrap();
        kills += 1;
        in_checkpoint += usize::from(writing);
        for c in ["checkpoint", "checkpoint.old"] {
            if out.join(c).join("checksums.json").exists() {
                assert_checkpoint_whole(&out.join(c));
            }
        }
    }
    let r = train_cmd(&data, &out, &["--resume"]).output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    eprintln!(
        "{kills} kills ({in_checkpoint} inside a checkpoint write) over {runs} runs of a {span:.1} s run"
    );
    assert!(
        kills >= 20,
        "only {kills} kills landed before the run ended"
    );
    assert!(
        in_checkpoint >= 4,
        "only {in_checkpoint} kills inside a checkpoint write"
    );
    for sub in ["model", "checkpoint"] {
        let (a, b) = (tree(&reference.join(sub)), tree(&out.join(sub)));
        assert_eq!(a.len(), b.len(), "{sub}: files differ");
        for ((na, ba), (nb, bb)) in a.iter().zip(&b) {
            assert_eq!(na, nb);
            assert!(ba == bb, "{sub}/{na} differs from the uninterrupted run's");
        }
    }
    // the loss record too (all but the timing column)
    let rows = |p: &Path| -> Vec<String> {
        std::fs::read_to_string(p.join("metrics.csv"))
            .unwrap()
            .lines()
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect()
    };
    assert_eq!(rows(&reference), rows(&out));
    let _ = std::fs::remove_dir_all(&root);
}
