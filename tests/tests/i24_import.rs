//! I-24 MOTION fixtures → 10 Hz trajectory sets → I24-MSD scenarios.

use stopgo_core::data::i24::{ImportConfig, ImportSummary, import_i24_file};
use stopgo_core::data::{DatasetStats, PipelineConfig, build_scenarios};
use stopgo_core::geometry::boxes_overlap;
use stopgo_core::scenario::TrajectorySet;
use stopgo_core::{Error, Scenario};
use stopgo_tests::fixture;

fn import(name: &str) -> Option<(Vec<TrajectorySet>, ImportSummary)> {
    let path = fixture(&format!("i24/{name}"))?;
    let mut last = 0;
    let out = import_i24_file(&path, &ImportConfig::default(), &mut |read, total| {
        assert!(read >= last && read <= total);
        last = read;
    })
    .expect("fixture imports");
    assert_eq!(out.1.bytes_read, std::fs::metadata(&path).unwrap().len());
    Some(out)
}

fn scenarios(sets: &[TrajectorySet]) -> Vec<Scenario> {
    let mut all = Vec::new();
    for set in sets {
        let (s, sum) = build_scenarios(set, &PipelineConfig::default());
        println!("{}:\n{sum}", set.name);
        all.extend(s);
    }
    all
}

fn check_scenarios(all: &[Scenario]) -> DatasetStats {
    assert!(!all.is_empty());
    let mut stats = DatasetStats::default();
    for s in all {
        stats.add(s);
        assert_eq!(s.num_steps(), 91);
        assert_eq!(s.current_index, 10);
        assert!(s.tracks.len() <= 32 && !s.tracks.is_empty());
        assert!(s.sdc_track_index.is_some_and(|i| i < s.tracks.len()));
        for w in s.timestamps.windows(2) {
            assert!((w[1] - w[0] - 0.1).abs() < 1e-9, "{:?}", w);
        }
        for t in &s.tracks {
            assert!(t.valid_state(s.current_index).is_some());
            for st in t.states.iter().filter(|st| st.valid) {
                let v = st.speed();
                assert!((0.0..=45.0).contains(&v), "{}: speed {v}", s.id);
                assert!(st.length() > 2.0 && st.length() < 25.0 && st.width() > 1.0);
            }
        }
        for step in 0..s.num_steps() {
            for (i, a) in s.tracks.iter().enumerate() {
                for b in &s.tracks[i + 1..] {
                    if let (Some(x), Some(y)) = (a.valid_state(step), b.valid_state(step)) {
                        assert!(
                            !boxes_overlap(x, y),
                            "{} step {step}: {} overlaps {}",
                            s.id,
                            a.id,
                            b.id
                        );
                    }
                }
            }
        }
        let lanes = s
            .map_features
            .iter()
            .filter(|f| f.kind.name() == "lane")
            .count();
        assert!(lanes >= 4, "{}: {lanes} lanes", s.id);
    }
    stats
}

#[test]
fn bhat_snow_file_imports_both_directions() {
    let Some((sets, sum)) = import("REC_ii_Bhat.json") else {
        return;
    };
    println!("{sum}");
    assert_eq!(sum.trajectories_read, 107);
    assert_eq!(sum.trajectories_imported, 107);
    assert_eq!(sum.tracks_by_direction["wb"], 38);
    assert_eq!(sum.tracks_by_direction["eb"], 69);
    assert_eq!(sum.lanes_by_direction["wb"], 4);
    assert_eq!(sum.lanes_by_direction["eb"], 4);
    assert_eq!(sets.len(), 2);
    // 25 Hz → 10 Hz: about 0.4 states per raw sample.
    let ratio = sum.states as f64 / sum.samples_read as f64;
    assert!((0.35..0.45).contains(&ratio), "{ratio}");
    let all = scenarios(&sets);
    let stats = check_scenarios(&all);
    // Snow: slow traffic, but moving.
    assert!(
        stats.mean_speed() > 5.0 && stats.mean_speed() < 20.0,
        "{}",
        stats.mean_speed()
    );
}

#[test]
fn stop_and_go_file_has_mass_below_3_mps() {
    let Some((sets, sum)) = import("REC_i_RT_LINEAR_ST30.json") else {
        return;
    };
    println!("{sum}");
    assert_eq!(sum.trajectories_imported, 49);
    assert_eq!(sets.len(), 1);
    assert_eq!(sets[0].name, "REC_i_RT_LINEAR_ST30-wb");
    // Speeds of the 10 Hz tracks themselves.
    let (mut slow, mut all_states) = (0usize, 0usize);
    for t in &sets[0].tracks {
        for s in t.states.iter().filter(|s| s.valid) {
            all_states += 1;
            slow += usize::from(s.speed() < 3.0);
        }
    }
    let track_fraction = slow as f64 / all_states as f64;
    let all = scenarios(&sets);
    let stats = check_scenarios(&all);
    let scen_fraction = stats.fraction_below(3.0);
    println!("fraction below 3 m/s: tracks {track_fraction:.3}, scenarios {scen_fraction:.3}");
    // docs/data.md §3: 25 % of the raw samples are below 3 m/s.
    assert!((0.18..0.32).contains(&track_fraction), "{track_fraction}");
    assert!(scen_fraction > 0.15, "{scen_fraction}");
    assert!(
        stats.speed_max > 25.0,
        "free flow also present: {}",
        stats.speed_max
    );
}

#[test]
fn corrupt_file_is_a_typed_error() {
    let dir = std::env::temp_dir().join(format!("stopgo-i24-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("bad.json");
    // Cut off inside the second trajectory.
    std::fs::write(&p, "[{\"timestamp\": [1.0, NaN]}, {\"timestamp\": [1.0, 2").unwrap();
    match import_i24_file(&p, &ImportConfig::default(), &mut |_, _| {}) {
        Err(Error::Json {
            source_name,
            element,
            ..
        }) => {
            assert!(source_name.ends_with("bad.json"));
            assert_eq!(element, 1);
        }
        other => panic!("expected a JSON error, got {other:?}"),
    }
    match import_i24_file(
        &dir.join("missing.json"),
        &ImportConfig::default(),
        &mut |_, _| {},
    ) {
        Err(Error::Io { .. }) => {}
        other => panic!("expected an IO error, got {other:?}"),
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
