use super::*;
use crate::geometry::boxes_overlap;
use crate::map::crop::{densify, local_map};
use crate::map::{Freeway, FreewaySpec};
use crate::scenario::{
    MapFeatureKind, ObjectState, ObjectType, Presence, RawTrack, Scenario, TrajectorySet,
};
use glam::{DVec2, DVec3, Vec2, Vec3};

fn road() -> Freeway {
    Freeway::build(FreewaySpec {
        length: 1500.0,
        ..Default::default()
    })
}

/// A vehicle on `fw` from road position `s0` at `speed`, lateral offset `d(step)`.
fn vehicle(
    fw: &Freeway,
    id: i32,
    first_step: usize,
    n: usize,
    s0: f64,
    speed: f64,
    d: impl Fn(usize) -> f64,
) -> RawTrack {
    let states = (0..n)
        .map(|k| {
            let s = s0 + speed * k as f64 * 0.1;
            let (p, h) = fw.to_xy(s, d(k));
            ObjectState {
                center: p.extend(0.8),
                size: Vec3::new(4.5, 1.9, 1.6),
                heading: h as f32,
                velocity: Vec2::new((speed * h.cos()) as f32, (speed * h.sin()) as f32),
                valid: true,
                present: Presence::ALL,
            }
        })
        .collect();
    RawTrack {
        id,
        object_type: ObjectType::Vehicle,
        first_step,
        states,
    }
}

fn set_of(fw: &Freeway, tracks: Vec<RawTrack>) -> TrajectorySet {
    TrajectorySet {
        name: "hand".into(),
        start_time: 1_000_000.0,
        map_features: fw.features.clone(),
        tracks,
    }
}

#[test]
fn every_filter_triggers_and_is_counted() {
    let fw = road();
    let lane = |i| fw.lane_center_d(i);
    let l1 = lane(1);
    let tracks = vec![
        vehicle(&fw, 1, 0, 120, 100.0, 20.0, |_| l1),
        vehicle(&fw, 2, 0, 120, 140.0, 20.0, |_| lane(2)),
        // Too short: 5 valid steps.
        vehicle(&fw, 3, 0, 5, 200.0, 20.0, |_| l1),
        // Entirely off the road: 20 m left of the yellow line.
        vehicle(&fw, 4, 0, 120, 120.0, 20.0, |_| 20.0),
        // Grazing: centre 0.7 m beyond the left edge, box reaches onto the road.
        vehicle(&fw, 5, 0, 120, 160.0, 20.0, |_| 0.7),
        // Lateral jump: lane 0 → lane 3 within about 6 m of travel.
        vehicle(&fw, 6, 0, 120, 60.0, 20.0, |k| {
            if k < 50 {
                lane(0)
            } else if k < 53 {
                lane(0) - (k - 49) as f64 * 3.66
            } else {
                lane(3)
            }
        }),
        // Overlaps vehicle 1 (same lane, 2 m behind) and is listed later.
        vehicle(&fw, 7, 0, 120, 98.0, 20.0, |_| l1),
    ];
    let set = set_of(&fw, tracks);
    let (scen, sum) = build_scenarios(&set, &PipelineConfig::default());
    assert_eq!(sum.tracks_in, 7);
    assert_eq!(sum.too_short, 1);
    assert_eq!(sum.off_road, 1);
    assert_eq!(sum.lateral_jump, 1);
    assert_eq!(sum.tracks_kept, 4);
    assert_eq!(sum.windows, 1);
    assert_eq!(sum.overlapping, 1);
    assert_eq!(sum.scenarios, 1);
    let s = &scen[0];
    let ids: Vec<i32> = s.tracks.iter().map(|t| t.id).collect();
    assert_eq!(ids, vec![1, 2, 5]);
    assert_eq!(s.id, "hand-0-0");
    assert_eq!(s.num_steps(), 91);
    assert_eq!(s.current_index, 10);
    // All three are fully valid: one is the reference vehicle, the others are predicted.
    assert!(s.sdc_track_index.is_some());
    assert_eq!(s.tracks_to_predict.len(), 2);
    assert_eq!(sum.vehicles_kept, 3);
    assert!(sum.to_string().contains("removed: lateral jump"));
}

#[test]
fn a_slow_single_lane_change_is_not_a_jump() {
    let fw = road();
    let (a, b) = (fw.lane_center_d(0), fw.lane_center_d(1));
    // One lane over 4 s at 25 m/s (100 m): ordinary.
    let t = vehicle(&fw, 1, 0, 200, 100.0, 25.0, |k| {
        a + (b - a) * ((k as f64 - 50.0) / 40.0).clamp(0.0, 1.0)
    });
    let (_, sum) = build_scenarios(&set_of(&fw, vec![t]), &PipelineConfig::default());
    assert_eq!(sum.lateral_jump, 0);
    assert_eq!(sum.scenarios, 2);
}

#[test]
fn windows_have_10_hz_steps_at_most_32_vehicles_and_no_overlaps() {
    let fw = road();
    // 4 lanes × 20 vehicles, 25 m apart, for 30 s.
    let mut tracks = Vec::new();
    for lane in 0..4 {
        for k in 0..20 {
            let id = (lane * 20 + k + 1) as i32;
            let d = fw.lane_center_d(lane);
            tracks.push(vehicle(
                &fw,
                id,
                0,
                300,
                50.0 + 25.0 * k as f64 + 3.0 * lane as f64,
                15.0,
                move |_| d,
            ));
        }
    }
    let set = set_of(&fw, tracks);
    let cfg = PipelineConfig {
        window_stride: 50,
        ..Default::default()
    };
    let (scen, sum) = build_scenarios(&set, &cfg);
    // Windows start at 0, 50, 100, 150, 200 (209 + 91 = 300).
    assert_eq!(sum.windows, 5);
    // 80 vehicles per window in one connected run → 3 groups of 26–27.
    assert_eq!(sum.scenarios, 15);
    let mut ids: Vec<&str> = scen.iter().map(|s| s.id.as_str()).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), 15);
    for s in &scen {
        assert!(
            s.tracks.len() <= 32 && s.tracks.len() >= 26,
            "{}",
            s.tracks.len()
        );
        for w in s.timestamps.windows(2) {
            assert!((w[1] - w[0] - 0.1).abs() < 1e-9);
        }
        for step in 0..s.num_steps() {
            for (i, a) in s.tracks.iter().enumerate() {
                for b in &s.tracks[i + 1..] {
                    if let (Some(x), Some(y)) = (a.valid_state(step), b.valid_state(step)) {
                        assert!(!boxes_overlap(x, y));
                    }
                }
            }
        }
        assert!(s.tracks_to_predict.len() <= 8 && !s.tracks_to_predict.is_empty());
        // Densified map: every polyline has (n − 1)·11 + 1 points for some n.
        for f in &s.map_features {
            let n = f.kind.points().len();
            assert_eq!((n - 1) % 11, 0, "{} points", n);
        }
        assert!(
            s.map_features
                .iter()
                .any(|f| matches!(f.kind, MapFeatureKind::RoadEdge(_)))
        );
        // The group is a connected stretch: along-road neighbours within the group gap.
        let mut xs: Vec<f64> = s
            .tracks
            .iter()
            .filter_map(|t| t.valid_state(10).map(|st| st.center.x))
            .collect();
        xs.sort_by(f64::total_cmp);
        assert!(xs.windows(2).all(|w| w[1] - w[0] < 120.0));
    }
}

#[test]
fn cropping_and_densifying_keeps_lane_indices_consistent() {
    let fw = road();
    let lo = DVec2::new(-500.0, -100.0);
    let hi = DVec2::new(-300.0, 100.0);
    let m = local_map(&fw.features, lo, hi, 10);
    for f in &m {
        if let MapFeatureKind::Lane(l) = &f.kind {
            let n = l.polyline.len() as i32;
            for nb in l.left_neighbors.iter().chain(&l.right_neighbors) {
                assert!(nb.self_start_index.unwrap() >= 0 && nb.self_end_index.unwrap() < n);
                assert_eq!(nb.self_start_index, Some(0));
                assert_eq!(nb.self_end_index, Some(n - 1));
            }
            // Points span the crop box plus one coarse point (10 m) on each side.
            let xs: Vec<f64> = l.polyline.iter().map(|p| p.x).collect();
            assert!(xs[0] >= -290.0 - 1e-9 && *xs.last().unwrap() <= -510.0 + 1e-9);
        }
    }
    assert_eq!(
        densify(&[DVec3::ZERO, DVec3::new(11.0, 0.0, 0.0)], 10).len(),
        12
    );
}

#[test]
fn splits_do_not_share_time_and_shards_decode() {
    let fw = road();
    // 40 minutes of one vehicle per lane re-entering every 60 s.
    let mut tracks = Vec::new();
    let mut id = 1;
    for start in (0..24_000).step_by(600) {
        for lane in 0..4 {
            let d = fw.lane_center_d(lane);
            tracks.push(vehicle(
                &fw,
                id,
                start,
                600,
                10.0 + lane as f64 * 5.0,
                2.0,
                move |_| d,
            ));
            id += 1;
        }
    }
    let set = set_of(&fw, tracks);
    let split = SplitConfig {
        block_seconds: 120.0,
        ..Default::default()
    };
    let ranges = split_by_time(&set, &split);
    // Ranges tile the set without gaps or overlaps.
    assert_eq!(ranges[0].1.start, 0);
    assert_eq!(ranges.last().unwrap().1.end, set.end_step());
    assert!(
        ranges
            .windows(2)
            .all(|w| w[0].1.end == w[1].1.start && w[0].0 != w[1].0)
    );
    let (out, sum) = build_split_scenarios(&set, &PipelineConfig::default(), &split);
    assert!(!out.train.is_empty() && !out.val.is_empty() && !out.test.is_empty());
    assert_eq!(
        sum.scenarios,
        out.train.len() + out.val.len() + out.test.len()
    );
    assert_eq!(sum.tracks_in, set.tracks.len());
    let steps_of = |v: &[Scenario]| -> std::collections::BTreeSet<usize> {
        v.iter()
            .flat_map(|s| {
                let w0: usize = s.id.split('-').nth(1).unwrap().parse().unwrap();
                w0..w0 + s.num_steps()
            })
            .collect()
    };
    let (a, b, c) = (
        steps_of(&out.train),
        steps_of(&out.val),
        steps_of(&out.test),
    );
    assert!(a.is_disjoint(&b) && a.is_disjoint(&c) && b.is_disjoint(&c));
    // Train is the largest share.
    assert!(out.train.len() > out.val.len() && out.train.len() > out.test.len());

    let dir = std::env::temp_dir().join(format!("stopgo-shards-{}", std::process::id()));
    let paths = write_shards(&dir, Split::Train, &out.train, 7).unwrap();
    assert_eq!(paths.len(), out.train.len().div_ceil(7));
    let name = paths[0].file_name().unwrap().to_str().unwrap().to_string();
    assert_eq!(name, format!("train.tfrecord-00000-of-{:05}", paths.len()));
    let mut back = Vec::new();
    for p in &paths {
        back.extend(crate::io::read_scenarios(p).unwrap());
    }
    assert_eq!(back, out.train);
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(write_shards(&dir, Split::Val, &[], 7).unwrap().is_empty());
}

#[test]
fn overlap_test_is_exact_for_rotated_boxes() {
    let st = |x: f64, y: f64, h: f32| ObjectState {
        center: DVec3::new(x, y, 0.0),
        size: Vec3::new(4.0, 2.0, 1.5),
        heading: h,
        valid: true,
        ..Default::default()
    };
    assert!(boxes_overlap(&st(0.0, 0.0, 0.0), &st(3.9, 0.0, 0.0)));
    assert!(!boxes_overlap(&st(0.0, 0.0, 0.0), &st(4.1, 0.0, 0.0)));
    assert!(!boxes_overlap(&st(0.0, 0.0, 0.0), &st(0.0, 2.1, 0.0)));
    // Rotated 90°: extends 2 m along x, so 3.1 m apart still overlaps, 3.2 m does not... by 0.1.
    assert!(boxes_overlap(
        &st(0.0, 0.0, 0.0),
        &st(2.9, 0.0, std::f32::consts::FRAC_PI_2)
    ));
    assert!(!boxes_overlap(
        &st(0.0, 0.0, 0.0),
        &st(3.1, 0.0, std::f32::consts::FRAC_PI_2)
    ));
}

#[test]
fn splits_interleave_in_cycles_of_ten_blocks() {
    let cfg = SplitConfig::default();
    assert_eq!(cfg.blocks_per_cycle(), [8, 1, 1]);
    let mut test_positions = std::collections::BTreeSet::new();
    for cycle in 0..30i64 {
        let splits: Vec<Split> = (0..10)
            .map(|k| cfg.split_of_block(cycle * 10 + k))
            .collect();
        let count = |s: Split| splits.iter().filter(|&&x| x == s).count();
        assert_eq!(
            (count(Split::Train), count(Split::Val), count(Split::Test)),
            (8, 1, 1)
        );
        test_positions.insert(splits.iter().position(|&s| s == Split::Test).unwrap());
    }
    // The test block moves around inside the cycle (not always the same phase of traffic).
    assert!(test_positions.len() >= 5, "{test_positions:?}");
    // Another offset gives another order; odd shares round to tenths.
    let other = SplitConfig {
        offset: 1.0,
        ..SplitConfig::default()
    };
    assert!((0..100).any(|b| other.split_of_block(b) != cfg.split_of_block(b)));
    let odd = SplitConfig {
        fractions: [0.7, 0.15, 0.15],
        ..SplitConfig::default()
    };
    assert_eq!(odd.blocks_per_cycle().iter().sum::<usize>(), 10);
    assert_eq!(odd.blocks_per_cycle()[0], 7);
}

#[test]
fn shards_are_found_by_the_split_prefix_they_are_written_with() {
    for s in Split::ALL {
        let name = format!("{}.tfrecord-00000-of-00001", s.name());
        assert_eq!(Split::of_file_name(&name), Some(s));
        assert_eq!(
            Split::of_path(&std::path::Path::new("d").join(&name)),
            Some(s)
        );
    }
    assert_eq!(Split::of_file_name("summary.json"), None);
}

#[test]
fn test_shards_never_train() {
    let names = |v: &[std::path::PathBuf]| -> Vec<String> {
        v.iter().map(|p| p.display().to_string()).collect()
    };
    let files = [
        "test.tfrecord",
        "train-0.tfrecord",
        "other.tfrecord",
        "val.tfrecord",
    ];
    let s = SplitFiles::group(files.map(Into::into));
    assert_eq!(names(s.training()), ["train-0.tfrecord"]);
    assert_eq!(names(&s.val), ["val.tfrecord"]);
    assert_eq!(names(&s.test), ["test.tfrecord"]);
    // without train* shards the unnamed ones train, never val* or test*
    let s = SplitFiles::group(["test.tfrecord", "other.tfrecord", "val.tfrecord"].map(Into::into));
    assert_eq!(names(s.training()), ["other.tfrecord"]);
    let s = SplitFiles::group(["test.tfrecord", "val.tfrecord"].map(Into::into));
    assert!(s.training().is_empty() && !s.is_empty());
}
