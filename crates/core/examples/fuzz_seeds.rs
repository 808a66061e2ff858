//! Writes small seed inputs for the fuzz targets from the WOMD fixture:
//! `cargo run -p stopgo-core --example fuzz_seeds -- FIXTURE.tfrecord SUBMISSION.binproto OUT_DIR`.
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [scenario, submission, out] = args.as_slice() else {
        return Err("usage: fuzz_seeds FIXTURE.tfrecord SUBMISSION.binproto OUT_DIR".into());
    };
    std::fs::create_dir_all(out)?;
    let mut s = stopgo_core::io::read_scenarios(scenario)?.remove(0);
    s.tracks.truncate(4);
    s.map_features.retain(|f| f.kind.points().len() < 40);
    s.map_features.truncate(12);
    s.dynamic_map_states.truncate(3);
    s.tracks_to_predict.clear();
    s.sdc_track_index = Some(0);
    let payload = s.encode();
    std::fs::write(out.join("scenario.bin"), &payload)?;
    std::fs::write(
        out.join("scenario.tfrecord"),
        stopgo_core::io::tfrecord::encode_records([payload.as_slice(), payload.as_slice()]),
    )?;
    let mut sub = stopgo_core::io::read_submission(submission)?;
    for r in &mut sub.scenario_rollouts {
        r.joint_scenes.truncate(2);
        for j in &mut r.joint_scenes {
            j.trajectories.truncate(3);
        }
    }
    std::fs::write(out.join("submission.bin"), sub.encode())?;
    println!("seeds written to {}", out.display());
    Ok(())
}
