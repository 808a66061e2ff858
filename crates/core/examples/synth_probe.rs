//! Runs a synthetic freeway (config JSON from argv[1], or the I-24 default for argv[2] hours)
//! and prints speed statistics, the wave speed and a coarse time-space map.

use stopgo_core::data::synth::{self, SynthConfig};
use stopgo_core::data::waves::{WaveConfig, wave_speed};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let cfg: SynthConfig = match args.get(1).map(String::as_str) {
        Some("default") | None => {
            SynthConfig::i24(1, args.get(2).and_then(|h| h.parse().ok()).unwrap_or(0.5))
        }
        Some("dump") => {
            println!(
                "{}",
                serde_json::to_string_pretty(&SynthConfig::i24(1, 0.5))?
            );
            return Ok(());
        }
        Some(path) => serde_json::from_str(&std::fs::read_to_string(path)?)?,
    };
    let t0 = std::time::Instant::now();
    let mut states = 0usize;
    let out = synth::run(
        &cfg,
        |c| {
            states += c.clean.tracks.iter().map(|t| t.states.len()).sum::<usize>();
            Ok(())
        },
        |_| {},
    )?;
    let el = t0.elapsed().as_secs_f64();
    let f = &out.field;
    println!(
        "{:.1}s wall, {} vehicles, {} states, mean {:.1} m/s, <3 m/s {:.1}%, chunks {}",
        el,
        out.vehicles,
        states,
        out.mean_speed,
        100.0 * out.share_below_3,
        out.chunks
    );
    let ramp = cfg.road.on_ramp.map_or(cfg.road.length, |r| r.position);
    let wc = WaveConfig {
        to_m: ramp - 100.0,
        ..WaveConfig::default()
    };
    println!("wave: {:?}", wave_speed(f, &wc));
    // rows: position (top = downstream), cols: time per minute
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let bs = (env("PROBE_DS", 250.0) / f.ds) as usize;
    let bt = (env("PROBE_DT", 60.0) / f.dt) as usize;
    let t_from = (env("PROBE_T0", 0.0) / f.dt) as usize / bt;
    let t_to = ((env("PROBE_T1", 1e9) / f.dt) as usize / bt).min(f.n_t / bt);
    for ib in (0..f.n_s / bs).rev() {
        let mut line = format!("{:5.0} ", ib as f64 * bs as f64 * f.ds);
        for jb in t_from..t_to {
            let (mut s, mut n) = (0.0, 0);
            for i in ib * bs..(ib + 1) * bs {
                for j in jb * bt..(jb + 1) * bt {
                    if let Some(m) = f.mean(i, j) {
                        s += m;
                        n += 1;
                    }
                }
            }
            let c = if n == 0 {
                ' '
            } else {
                let m = s / n as f64;
                if m < 5.0 {
                    '#'
                } else if m < 10.0 {
                    '+'
                } else if m < 20.0 {
                    '-'
                } else {
                    '.'
                }
            };
            line.push(c);
        }
        println!("{line}");
    }
    Ok(())
}
