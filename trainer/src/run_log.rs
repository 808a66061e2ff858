//! The run log of `stopgo train`: the [`RunObserver`] that writes `metrics.csv` (per step),
//! `val.csv` (per epoch), `loss.png` and the progress bar of a run in its folder. A resumed
//! run keeps the rows up to its checkpoint's step.

use crate::progress;
use anyhow::{Context, Result};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use stopgo_model::train::Trainer;
use stopgo_model::train::run::{EpochRecord, RunObserver, StepRecord};

const METRICS_HEADER: &str = "step,epoch,loss,accuracy,lr,samples_per_s";
const VAL_HEADER: &str = "epoch,step,val_loss,val_accuracy,train_loss,train_accuracy,val_ce";

/// The files and the progress bar of one run ([module docs](self)).
pub struct RunLog {
    out: PathBuf,
    metrics: BufWriter<std::fs::File>,
    val: BufWriter<std::fs::File>,
    /// (step, loss) of every step, and (step, validation loss) of every epoch, for the plot.
    curve: Vec<(f64, f64)>,
    val_curve: Vec<(f64, f64)>,
    bar: indicatif::ProgressBar,
    closed_loop: bool,
}

impl RunLog {
    /// Opens the log of `trainer`'s run in `out`, keeping the rows up to its current step.
    pub fn open(out: &Path, trainer: &Trainer, quiet: bool) -> Result<Self> {
        let step = trainer.state.step;
        let metrics_path = out.join("metrics.csv");
        let val_path = out.join("val.csv");
        let metrics = csv_appender(&metrics_path, METRICS_HEADER, step)?;
        let val = csv_appender(&val_path, VAL_HEADER, step)?;
        let bar = progress::items(trainer.total_steps(), "train");
        if quiet {
            bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
        }
        bar.set_position(step);
        Ok(RunLog {
            out: out.to_path_buf(),
            metrics,
            val,
            curve: read_curve(&metrics_path),
            val_curve: read_val_curve(&val_path),
            bar,
            closed_loop: trainer.cfg.closed_loop.is_some(),
        })
    }

    pub fn metrics_path(&self) -> PathBuf {
        self.out.join("metrics.csv")
    }

    /// The run reached its end: the bar completes and the plot is redrawn.
    pub fn finish(&mut self) -> Result<()> {
        self.bar.finish();
        self.flush()?;
        self.plot()
    }

    /// The run was interrupted: the bar stays where it was.
    pub fn abandon(&self) {
        self.bar.abandon();
    }

    fn plot(&self) -> Result<()> {
        plot_curve(&self.out.join("loss.png"), &self.curve, &self.val_curve)
    }
}

impl RunObserver for RunLog {
    fn step(&mut self, r: &StepRecord) -> std::io::Result<()> {
        let s = &r.stats;
        let sps = r.scenes_per_s();
        writeln!(
            self.metrics,
            "{},{},{:.6},{:.6},{:.3e},{sps:.2}",
            r.step,
            r.epoch,
            s.loss,
            s.accuracy(),
            r.lr
        )?;
        self.curve.push((r.step as f64, s.loss));
        self.bar.set_position(r.step);
        let drift = if self.closed_loop {
            format!(" drift {:.2} m", s.drift_m)
        } else {
            String::new()
        };
        self.bar.set_message(format!(
            "loss {:.3} acc {:.1}%{drift} {sps:.1} scenes/s",
            s.loss,
            100.0 * s.accuracy()
        ));
        Ok(())
    }

    fn epoch(&mut self, r: &EpochRecord) -> std::io::Result<()> {
        let v = r.val.unwrap_or_default();
        writeln!(
            self.val,
            "{},{},{:.6},{:.6},{:.6},{:.6},{:.6}",
            r.epoch,
            r.step,
            v.loss,
            v.accuracy(),
            r.train_loss,
            r.train_accuracy,
            v.ce
        )?;
        self.val.flush()?;
        if let Some(v) = r.val {
            self.val_curve.push((r.step as f64, v.loss));
            self.bar.println(format!(
                "epoch {}: train loss {:.4} acc {:.1}% | val loss {:.4} (CE {:.4}) acc {:.1}%",
                r.epoch,
                r.train_loss,
                100.0 * r.train_accuracy,
                v.loss,
                v.ce,
                100.0 * v.accuracy()
            ));
        }
        self.metrics.flush()?;
        self.plot().map_err(std::io::Error::other)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.metrics.flush()
    }
}

/// Opens a CSV for appending, keeping only rows of steps before `from_step` (so a resumed run
/// does not duplicate rows written after its checkpoint).
fn csv_appender(path: &Path, header: &str, from_step: u64) -> Result<BufWriter<std::fs::File>> {
    let step_col = header.split(',').position(|c| c == "step").unwrap_or(0);
    let mut kept = vec![header.to_string()];
    if from_step > 0
        && let Ok(text) = std::fs::read_to_string(path)
    {
        for line in text.lines().skip(1) {
            let step: u64 = line
                .split(',')
                .nth(step_col)
                .and_then(|s| s.parse().ok())
                .unwrap_or(u64::MAX);
            if step <= from_step {
                // rows written before a column was added get an empty value for it
                let missing = header
                    .split(',')
                    .count()
                    .saturating_sub(line.split(',').count());
                kept.push(format!("{line}{}", ",".repeat(missing)));
            }
        }
    }
    // the kept rows reach the disk before training goes on (a temporary file renamed over the
    // old one), so a run killed before its next flush loses no row it had
    let text: String = kept.iter().map(|l| format!("{l}\n")).collect();
    stopgo_core::io::write_atomic(path, text.as_bytes())?;
    let f = std::fs::OpenOptions::new()
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    Ok(BufWriter::new(f))
}

fn read_curve(path: &Path) -> Vec<(f64, f64)> {
    read_cols(path, 0, 2)
}

fn read_val_curve(path: &Path) -> Vec<(f64, f64)> {
    read_cols(path, 1, 2)
}

fn read_cols(path: &Path, x: usize, y: usize) -> Vec<(f64, f64)> {
    std::fs::read_to_string(path)
        .map(|t| {
            t.lines()
                .skip(1)
                .filter_map(|l| {
                    let c: Vec<&str> = l.split(',').collect();
                    Some((c.get(x)?.parse().ok()?, c.get(y)?.parse().ok()?))
                })
                .collect()
        })
        .unwrap_or_default()
}

/// Loss curve as a PNG (training loss per step in blue, validation loss per epoch in red);
/// drawn without text so no font is needed.
fn plot_curve(path: &Path, train: &[(f64, f64)], val: &[(f64, f64)]) -> Result<()> {
    use plotters::prelude::*;
    if train.is_empty() {
        return Ok(());
    }
    let pts = train.iter().chain(val).filter(|p| p.1.is_finite());
    let (mut x1, mut y0, mut y1) = (1.0f64, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in pts {
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !y0.is_finite() {
        return Ok(());
    }
    if y1 - y0 < 1e-9 {
        y1 = y0 + 1.0;
    }
    // BitMapBackend picks the format from the extension: draw to `NAME.tmp.png`, then rename.
    let tmp = path.with_extension("tmp.png");
    {
        let root = BitMapBackend::new(&tmp, (800, 500)).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| anyhow::anyhow!("plot: {e}"))?;
        let mut chart = ChartBuilder::on(&root)
            .margin(20)
            .build_cartesian_2d(0.0..x1, y0..y1)
            .map_err(|e| anyhow::anyhow!("plot: {e}"))?;
        chart
            .draw_series(LineSeries::new(train.iter().copied(), &BLUE))
            .map_err(|e| anyhow::anyhow!("plot: {e}"))?;
        chart
            .draw_series(val.iter().map(|&p| Circle::new(p, 4, RED.filled())))
            .map_err(|e| anyhow::anyhow!("plot: {e}"))?;
        root.draw(&Rectangle::new([(0, 0), (799, 499)], BLACK.stroke_width(1)))
            .map_err(|e| anyhow::anyhow!("plot: {e}"))?;
        root.present().map_err(|e| anyhow::anyhow!("plot: {e}"))?;
    }
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A resumed run keeps the rows up to its checkpoint's step, on disk before anything is
    /// appended (a run killed before its next flush loses none), padded when a column was
    /// added since.
    #[test]
    fn resumed_csv_keeps_its_rows_on_disk_at_once() {
        let dir = std::env::temp_dir().join(format!("stopgo-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("val.csv");
        std::fs::write(&path, "epoch,step,loss\n1,10,3.5\n2,20,3.2\n3,30,3.1\n").unwrap();
        let mut w = csv_appender(&path, "epoch,step,loss,ce", 20).unwrap();
        let on_disk = std::fs::read_to_string(&path).unwrap();
        assert_eq!(on_disk, "epoch,step,loss,ce\n1,10,3.5,\n2,20,3.2,\n");
        writeln!(w, "3,30,3.0,2.9").unwrap();
        drop(w);
        let after = std::fs::read_to_string(&path).unwrap();
        assert!(after.ends_with("2,20,3.2,\n3,30,3.0,2.9\n"), "{after}");
        assert!(!path.with_extension("csv.tmp").exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
