//! Faults survived (issue 28): one writer per output folder, killed processes.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::stopgo;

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
    train_cmd_with(data, out, "20", "1", extra)
}

/// [`train_cmd`] for `epochs` epochs with a checkpoint every `every` steps.
fn train_cmd_with(data: &Path, out: &Path, epochs: &str, every: &str, extra: &[&str]) -> Command {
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
        .args(["--epochs", epochs, "--checkpoint-every", every, "--quiet"])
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

/// The output files of `dir` by relative path, leaving out the lock file and the files named
/// in `volatile` (records with timings), which are only required to exist.
fn outputs(dir: &Path, volatile: &[&str]) -> Vec<(String, Vec<u8>)> {
    if !dir.exists() {
        return Vec::new();
    }
    let all = tree(dir);
    for v in volatile {
        assert!(
            all.iter().any(|(n, _)| n == v),
            "{} lacks {v} after a kill",
            dir.display()
        );
    }
    all.into_iter()
        .filter(|(n, _)| !n.ends_with(".stopgo.lock") && !volatile.contains(&n.as_str()))
        .collect()
}

/// Kills `command(out)` with -9 at `points` seeded moments of its `span` seconds. After each
/// kill, `out` must hold exactly the old output or exactly the new one; a last run finishes
/// and leaves the new one. Returns (kills, kills that found the new output already there).
fn kill_anywhere(
    name: &str,
    command: &dyn Fn(&Path) -> Command,
    out: &Path,
    new: &Path,
    volatile: &[&str],
    points: usize,
) -> (usize, usize) {
    let t0 = Instant::now();
    let r = command(new).output().unwrap();
    assert!(
        r.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&r.stderr)
    );
    let span = t0.elapsed().as_secs_f64();
    let (old_files, new_files) = (outputs(out, volatile), outputs(new, volatile));
    assert!(
        !old_files.is_empty() && old_files != new_files,
        "{name}: old equals new"
    );
    let (mut kills, mut found_new, mut inside) = (0, 0, 0);
    let staging = stopgo_core::io::sibling(out, ".tmp");
    for i in 0..points {
        let mut child = command(out).spawn().unwrap();
        let u = (stopgo_core::rng::sub_seed(7, i as u64) % 10_000) as f64 / 10_000.0;
        if i % 2 == 0 {
            // while the new output is being written aside
            let t = Instant::now();
            while !staging.exists() && t.elapsed().as_secs_f64() < span * 3.0 + 1.0 {
                std::thread::sleep(Duration::from_micros(200));
            }
            std::thread::sleep(Duration::from_secs_f64(u * span / 4.0));
        } else {
            std::thread::sleep(Duration::from_secs_f64(u * span));
        }
        if child.try_wait().unwrap().is_none() {
            inside += usize::from(staging.exists());
            child.kill().unwrap();
            kills += 1;
        }
        child.wait().unwrap();
        let now = outputs(out, volatile);
        assert!(
            now == old_files || now == new_files,
            "{name}: after kill {i} at {:.2} s the output is neither the old nor the new one: {:?}",
            u * span,
            now.iter().map(|(n, _)| n).collect::<Vec<_>>()
        );
        found_new += usize::from(now == new_files && now != old_files);
        if now == new_files {
            // start over from the old output, so that every kill can tear something
            let _ = std::fs::remove_dir_all(out);
            copy_tree(&old_files, out);
            for v in volatile {
                std::fs::write(out.join(v), b"{}").unwrap();
            }
        }
    }
    let r = command(out).output().unwrap();
    assert!(
        r.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(
        outputs(out, volatile) == new_files,
        "{name}: the rerun's output differs"
    );
    eprintln!(
        "{name}: {kills} kills in {points} runs of {span:.2} s ({inside} while writing aside), \
         {found_new} found the new output"
    );
    assert!(
        inside >= 2,
        "{name}: only {inside} kills while the output was being written"
    );
    (kills, found_new)
}

fn copy_tree(files: &[(String, Vec<u8>)], to: &Path) {
    for (n, b) in files {
        let p = to.join(n);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, b).unwrap();
    }
}

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_stopgo"));
    c.stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

/// `data synth`, `export` and `data import-i24` killed with -9 at 6 points each: the folder
/// holds the old complete output or the new one, never a mix, and a rerun finishes.
#[cfg(unix)]
#[test]
fn outputs_killed_anywhere_are_old_or_new_never_a_mix() {
    let root = scratch("kill-outputs");
    // data synth: an old dataset (seed 1) replaced by another (seed 2, longer)
    let synth = |seed: &'static str, hours: &'static str| {
        move |out: &Path| {
            let mut c = bin();
            c.args(["data", "synth", "--out"]).arg(out);
            c.args(["--hours", hours, "--seed", seed, "--quiet"]);
            c
        }
    };
    let data = root.join("data");
    assert!(synth("1", "0.02")(&data).status().unwrap().success());
    let (k, _) = kill_anywhere(
        "data synth",
        &synth("2", "0.04"),
        &data,
        &root.join("data-new"),
        &["summary.json"],
        6,
    );
    assert!(k >= 5, "{k} kills");

    // export: an f32 model replaced by the f16 one of the same checkpoint
    let run = root.join("run");
    let shards = root.join("shards");
    write_shards(&shards);
    let r = train_cmd(&shards, &run, &["--max-steps", "2"])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let ckpt = run.join("model");
    let export = |half: bool| {
        let ckpt = ckpt.clone();
        move |out: &Path| {
            let mut c = bin();
            c.args(["export", "--checkpoint"])
                .arg(&ckpt)
                .arg("--out")
                .arg(out);
            if half {
                c.arg("--half");
            }
            c
        }
    };
    let model = root.join("model");
    assert!(export(false)(&model).status().unwrap().success());
    let (k, _) = kill_anywhere(
        "export",
        &export(true),
        &model,
        &root.join("model-new"),
        &[],
        6,
    );
    assert!(k >= 5, "{k} kills");

    // import-i24: a stride-30 import replaced (--overwrite) by a stride-20 one
    if let Some(json) = stopgo_tests::fixture("i24/REC_i_RT_LINEAR_ST30.json") {
        let import = |stride: &'static str| {
            let json = json.clone();
            move |out: &Path| {
                let mut c = bin();
                c.args(["data", "import-i24"])
                    .arg(&json)
                    .arg("--out")
                    .arg(out);
                c.args(["--stride", stride, "--overwrite"]);
                c
            }
        };
        let shards = root.join("i24");
        assert!(import("30")(&shards).status().unwrap().success());
        let new = root.join("i24-new");
        let (k, _) = kill_anywhere(
            "import-i24",
            &import("20"),
            &shards,
            &new,
            &["summary.json"],
            6,
        );
        assert!(k >= 5, "{k} kills");
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// A small tmpfs mounted for one test, unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    /// `None` with a notice where the test cannot mount (not root, no mount rights).
    fn mount(dir: &Path, megabytes: u32) -> Option<Tmpfs> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={megabytes}m"), "tmpfs"])
            .arg(dir)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            eprintln!("notice: cannot mount a tmpfs here (needs root): full-disk test skipped");
            return None;
        }
        Some(Tmpfs(dir.to_path_buf()))
    }

    /// Fills the file system to the last byte.
    fn fill(&self) {
        use std::io::Write;
        let mut f = std::fs::File::create(self.0.join("filler")).unwrap();
        let chunk = vec![0u8; 1 << 16];
        while f.write_all(&chunk).and_then(|()| f.flush()).is_ok() {}
        let mut byte = [0u8; 1];
        while f.write_all(&byte).is_ok() {
            byte[0] = 1;
        }
    }

    fn free(&self) {
        std::fs::remove_file(self.0.join("filler")).unwrap();
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// Temporary files left anywhere under `dir`.
fn strays(dir: &Path) -> Vec<String> {
    tree(dir)
        .into_iter()
        .map(|(n, _)| n)
        .filter(|n| n.contains(".tmp") || n.contains(".part"))
        .collect()
}

/// `train`, `export`, `rollout` and `data synth` on a full disk: each stops with an error that
/// says the disk is full, and the previous checkpoint, model, submission and dataset are
/// byte-for-byte intact, loadable, with no temporary files left; with space again the same
/// training command goes on.
#[cfg(unix)]
#[test]
fn a_full_disk_is_a_clear_error_and_the_previous_output_survives() {
    let root = scratch("full-disk");
    let Some(disk) = Tmpfs::mount(&root.join("disk"), 80) else {
        if std::env::var("CI").is_ok_and(|v| v == "true") && is_root() {
            panic!("CI runs as root but could not mount a tmpfs");
        }
        return;
    };
    let d = disk.0.clone();
    let shards = d.join("shards");
    write_shards(&shards);
    let run = d.join("run");
    let r = train_cmd(&shards, &run, &["--max-steps", "2"])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let ok = |mut c: Command| {
        let r = c.output().unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    };
    let export = |half: bool| {
        let mut c = bin();
        c.args(["export", "--checkpoint"]).arg(run.join("model"));
        c.arg("--out").arg(d.join("export"));
        if half {
            c.arg("--half");
        }
        c
    };
    ok(export(false));
    let val = shards.join("val-00000.tfrecord");
    let rollout = |seed: &str| {
        let mut c = bin();
        c.args(["rollout", "--policy", "cv", "--data"]).arg(&val);
        c.arg("--out").arg(d.join("sub.binproto"));
        c.args(["--rollouts", "4", "--seed", seed, "--quiet"]);
        c
    };
    ok(rollout("1"));
    let synth = |seed: &str| {
        let mut c = bin();
        c.args(["data", "synth", "--out"]).arg(d.join("synth"));
        c.args(["--hours", "0.02", "--seed", seed, "--quiet"]);
        c
    };
    ok(synth("1"));
    let before = tree(&d);

    disk.fill();
    let train_more = || train_cmd(&shards, &run, &["--resume", "--max-steps", "4"]);
    for (name, mut c) in [
        ("train", train_more()),
        ("export", export(true)),
        ("rollout", rollout("2")),
        ("data synth", synth("2")),
    ] {
        let r = c.output().unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "{name} succeeded on a full disk");
        assert!(err.contains("the disk is full"), "{name}: {err}");
        eprintln!(
            "{name} on a full disk: {}",
            err.trim_end().lines().last().unwrap_or("")
        );
        assert!(
            err.contains(&d.display().to_string()),
            "{name} names no path: {err}"
        );
        let ours = |n: &str| n != "filler" && !n.ends_with(".stopgo.lock");
        let after: Vec<_> = tree(&d).into_iter().filter(|(n, _)| ours(n)).collect();
        let kept: Vec<_> = before.iter().filter(|(n, _)| ours(n)).cloned().collect();
        let changed: Vec<&String> = after
            .iter()
            .filter(|f| !kept.contains(f))
            .chain(kept.iter().filter(|f| !after.contains(f)))
            .map(|(n, _)| n)
            .collect();
        assert!(
            changed.is_empty(),
            "{name} changed what was there: {changed:?}"
        );
    }
    assert!(strays(&d).is_empty(), "{:?}", strays(&d));
    // still loadable: the checkpoint and the exported model export again elsewhere
    let elsewhere = root.join("elsewhere");
    for src in [run.join("checkpoint"), d.join("export")] {
        let mut c = bin();
        c.args(["export", "--checkpoint"])
            .arg(&src)
            .arg("--out")
            .arg(&elsewhere);
        ok(c);
    }
    disk.free();
    let r = train_more().output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    drop(disk);
    let _ = std::fs::remove_dir_all(&root);
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| o.stdout.starts_with(b"0\n"))
}

/// `demo` killed with -9 at 5 seeded points of its data stage: its data folder is empty or a
/// complete dataset (every shard reads to the end, the summary is there), never a part; the
/// same command then runs the whole demo.
#[cfg(unix)]
#[test]
fn a_demo_killed_in_its_data_stage_leaves_no_partial_dataset_and_reruns() {
    let root = scratch("kill-demo");
    let (out, assets) = (root.join("demo"), root.join("assets"));
    let demo = || {
        let mut c = bin();
        c.arg("demo")
            .arg("--out")
            .arg(&out)
            .arg("--web-assets")
            .arg(&assets);
        c.args(["--baselines-only", "--budget", "0.01", "--rollouts", "4"]);
        c
    };
    let data = out.join("data");
    let staging = stopgo_core::io::sibling(&data, ".tmp");
    let complete = |dir: &Path| {
        let mut c = bin();
        c.args(["inspect", "--json"]).arg(dir);
        dir.join("summary.json").exists() && c.status().unwrap().success()
    };
    let mut kills = 0;
    for i in 0..5u64 {
        let mut child = demo().spawn().unwrap();
        let t = Instant::now();
        while !staging.exists() && t.elapsed() < Duration::from_secs(120) {
            std::thread::sleep(Duration::from_millis(5));
        }
        let u = (stopgo_core::rng::sub_seed(5, i) % 10_000) as f64 / 10_000.0;
        std::thread::sleep(Duration::from_secs_f64(u * 3.0));
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap();
            kills += 1;
        }
        child.wait().unwrap();
        let empty = outputs(&data, &[]).is_empty(); // at most the lock file
        assert!(
            empty || complete(&data),
            "after kill {i} the demo's data folder is a partial dataset"
        );
    }
    assert!(kills >= 5, "{kills} kills");
    let r = demo().output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(complete(&data) && out.join("table2.md").exists());
    let _ = std::fs::remove_dir_all(&root);
}

/// While `train` writes a run, a second `train --resume` into it is refused naming its pid
/// (the finding), and readers of the run keep working: `train --validate` and an
/// `export` of its checkpoint.
#[cfg(unix)]
#[test]
fn a_live_run_refuses_a_second_trainer_and_serves_its_readers() {
    let root = scratch("live-run");
    let data = root.join("data");
    write_shards(&data);
    let run = root.join("run");
    let r = train_cmd(&data, &run, &["--max-steps", "2"])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    // the live writer: a long run that saves no checkpoint while the readers read
    let mut live = train_cmd_with(
        &data,
        &run,
        "100000",
        "100000",
        &["--resume", "--max-steps", "100000"],
    )
    .spawn()
    .unwrap();
    wait_for_holder(&run, live.id());

    let r = train_cmd(&data, &run, &["--resume"]).output().unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success(), "a second trainer was accepted");
    assert!(
        err.contains(&format!("pid {}, stopgo train", live.id())),
        "{err}"
    );
    assert!(err.contains(&run.display().to_string()), "{err}");

    let r = train_cmd(&data, &run, &["--validate"]).output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let mut export = bin();
    export
        .args(["export", "--checkpoint"])
        .arg(run.join("checkpoint"));
    export.arg("--out").arg(root.join("exported"));
    let r = export.output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    if live.try_wait().unwrap().is_some() {
        let r = live.wait_with_output().unwrap();
        panic!(
            "the live run stopped: {}",
            String::from_utf8_lossy(&r.stderr)
        );
    }
    live.kill().unwrap();
    live.wait().unwrap();
    let _ = std::fs::remove_dir_all(&root);
}
