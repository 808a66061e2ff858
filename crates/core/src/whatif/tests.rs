use super::measure::{Kinematics, wave_speed_kmh};
use super::*;
use crate::policy::{ConstantSpeed, IdmParams, IdmPolicy};
use crate::scenario::{
    Lane, LaneType, MapFeature, MapFeatureKind, ObjectState, ObjectType, RoadEdge, Track,
};
use glam::{DVec3, Vec2, Vec3};

/// A vehicle at `x0` (current step 10), `y`, driving +x at `v` m/s throughout the log.
fn vehicle(id: i32, x0: f64, y: f64, v: f64) -> Track {
    let states = (0..91)
        .map(|t| ObjectState {
            center: DVec3::new(x0 + v * (t as f64 - 10.0) * 0.1, y, 0.5),
            size: Vec3::new(4.5, 2.0, 1.5),
            heading: 0.0,
            velocity: Vec2::new(v as f32, 0.0),
            valid: true,
            ..Default::default()
        })
        .collect();
    Track::new(id, ObjectType::Vehicle, states)
}

/// Tracks on a straight two-lane freeway (lanes at y = 0 and y = 4, from x = −50 m; road
/// edges at y = −2 and y = 6).
fn freeway(id: &str, tracks: Vec<Track>) -> Scenario {
    let edge = |fid: i64, from: f64, to: f64, y: f64| MapFeature {
        id: fid,
        kind: MapFeatureKind::RoadEdge(RoadEdge {
            edge_type: None,
            polyline: vec![DVec3::new(from, y, 0.0), DVec3::new(to, y, 0.0)],
        }),
    };
    let mut map_features: Vec<MapFeature> = [(1i64, 0.0), (2, 4.0)]
        .into_iter()
        .map(|(fid, y)| {
            let mut lane = Lane::new(
                LaneType::Freeway,
                vec![DVec3::new(-50.0, y, 0.0), DVec3::new(3000.0, y, 0.0)],
            );
            lane.speed_limit_mph = Some(200.0);
            MapFeature {
                id: fid,
                kind: MapFeatureKind::Lane(lane),
            }
        })
        .collect();
    // the road lies on an edge's left
    map_features.push(edge(3, -50.0, 3000.0, -2.0));
    map_features.push(edge(4, 3000.0, -50.0, 6.0));
    let timestamps = (0..91).map(|t| t as f64 * 0.1).collect();
    Scenario {
        map_features,
        sdc_track_index: Some(0),
        ..Scenario::new(id, timestamps, 10, tracks)
    }
}

/// Five vehicles at 20 m/s, centres 30 m apart (25.5 m bumper gaps) in lane 1, led by object
/// 100 at x = 200 m, and object 200 alone in lane 2.
fn platoon(id: &str) -> Scenario {
    let mut tracks: Vec<Track> = (0..5)
        .map(|i| vehicle(100 + i, 200.0 - 30.0 * i as f64, 0.0, 20.0))
        .collect();
    tracks.push(vehicle(200, 150.0, 4.0, 20.0));
    freeway(id, tracks)
}

fn cfg() -> WhatifConfig {
    WhatifConfig {
        rollouts: 2,
        resamples: 200,
        ..Default::default()
    }
}

fn forced(scenario: Scenario, leader: i32, cfg: &WhatifConfig) -> Selection {
    let cfg = WhatifConfig {
        scenario_id: Some(scenario.id.clone()),
        leader_id: Some(leader),
        ..cfg.clone()
    };
    select_scenes([Ok(scenario)], &cfg).unwrap()
}

#[test]
fn leader_selection_picks_the_documented_leader_and_errors_on_none() {
    // 100 leads 101 and 102 (25.5 m gaps): two followers. 101 leads only 102. 102 has no one
    // behind. 103 (lane 2) has 104 only 0.5 m behind: outside 8-45 m. 104 has no one behind.
    // 105 is too slow to lead (5 m/s) although 106 is 15.5 m behind it; 106's nearest
    // follower in lane (100) is 175.5 m behind.
    let sc = freeway(
        "rule",
        vec![
            vehicle(100, 200.0, 0.0, 20.0),
            vehicle(101, 170.0, 0.3, 20.0),
            vehicle(102, 140.0, -0.4, 20.0),
            vehicle(103, 300.0, 4.0, 20.0),
            vehicle(104, 295.0, 4.0, 20.0),
            vehicle(105, 400.0, 0.0, 5.0),
            vehicle(106, 380.0, 0.0, 20.0),
        ],
    );
    for seed in 0..20 {
        let c = WhatifConfig { seed, ..cfg() };
        let p = select_leader(&sc, &c).unwrap();
        assert_eq!((p.leader_id, p.follower_ids.clone()), (100, vec![101, 102]));
        assert_eq!(p.candidates, 1, "only 100 has two followers");
        assert_eq!((p.horizon_steps, p.event_step), (80, 10));
        assert_eq!(p.direction, [1.0, 0.0]);
        for g in &p.gaps_m {
            assert!((g - 25.5).abs() < 1e-9, "{:?}", p.gaps_m);
        }
        assert!((p.leader_speed - 20.0).abs() < 1e-9);
    }

    // five in a row: 100, 101 (three followers each) and 102 (two) are preferred, 103 (one)
    // is not; the seeded draw covers them and repeats itself
    let five = platoon("five");
    let pick = |seed| select_leader(&five, &WhatifConfig { seed, ..cfg() }).unwrap();
    let mut seen = std::collections::BTreeSet::new();
    for seed in 0..40 {
        let p = pick(seed);
        assert_eq!(p, pick(seed));
        assert_eq!(p.candidates, 3);
        let first = p.leader_id;
        let want: Vec<i32> = (first + 1..=(first + 3).min(104)).collect();
        assert_eq!(p.follower_ids, want);
        seen.insert(first);
    }
    assert_eq!(seen.into_iter().collect::<Vec<_>>(), vec![100, 101, 102]);

    // nobody fast enough: a typed error that states the rule, for one scene and a selection
    let slow = freeway(
        "slow",
        vec![vehicle(1, 100.0, 0.0, 5.0), vehicle(2, 80.0, 0.0, 5.0)],
    );
    let e = select_leader(&slow, &cfg()).unwrap_err();
    assert!(matches!(e, WhatifError::NoLeader { .. }), "{e}");
    let e = select_scenes([Ok(slow.clone()), Ok(slow)], &cfg())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no scenario of the 2 read") && e.contains(">= 10 m/s") && e.contains("8-45 m"),
        "{e}"
    );

    // a forced leader must exist, be simulated and have a follower in range
    let e = platoon_of(&sc, 102, &cfg()).unwrap_err().to_string();
    assert!(
        e.contains("object 102 cannot lead") && e.contains("no vehicle in its lane"),
        "{e}"
    );
    let e = platoon_of(&sc, 103, &cfg()).unwrap_err().to_string();
    assert!(e.contains("0.5 m behind, outside 8-45 m"), "{e}");
    let e = platoon_of(&sc, 999, &cfg()).unwrap_err().to_string();
    assert!(e.contains("no object has this id"), "{e}");
    // the speed rule does not bind a forced leader
    assert_eq!(
        platoon_of(&sc, 105, &cfg()).unwrap().follower_ids,
        vec![106]
    );
}

#[test]
fn the_sample_is_seeded_and_keeps_only_scenes_with_a_leader() {
    let scenes = |c: &WhatifConfig| {
        let all = (0..12).map(|i| {
            Ok(if i % 3 == 0 {
                freeway(&format!("s{i}"), vec![vehicle(1, 0.0, 0.0, 3.0)])
            } else {
                platoon(&format!("s{i}"))
            })
        });
        select_scenes(all, c).unwrap()
    };
    let c = WhatifConfig {
        scenarios: 4,
        ..cfg()
    };
    let a = scenes(&c);
    assert_eq!((a.scanned, a.eligible, a.scenes.len()), (12, 8, 4));
    let ids =
        |s: &Selection| -> Vec<String> { s.scenes.iter().map(|x| x.scenario.id.clone()).collect() };
    assert_eq!(ids(&a), ids(&scenes(&c)));
    assert!(
        ids(&a)
            .iter()
            .all(|id| id[1..].parse::<usize>().unwrap() % 3 != 0)
    );
    let other: Vec<_> = (0..10)
        .map(|seed| ids(&scenes(&WhatifConfig { seed, ..c.clone() })))
        .collect();
    assert!(
        other.iter().any(|o| *o != ids(&a)),
        "the seed changes the sample"
    );
    let e = select_scenes(
        [Ok(platoon("x"))],
        &WhatifConfig {
            scenario_id: Some("y".into()),
            ..cfg()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("scenario \"y\" is not among the 1 scenarios read"),
        "{e}"
    );
}

#[test]
fn idm_stops_the_first_follower_and_constant_speed_runs_into_the_leader() {
    let c = cfg();
    let sel = forced(platoon("platoon"), 100, &c);
    assert_eq!(sel.scenes[0].platoon.follower_ids, vec![101, 102, 103]);
    let idm_policy = IdmPolicy::new(IdmParams::default()).unwrap();
    let idm = evaluate_policy(&idm_policy, &sel.scenes, &c).unwrap();
    let cv = evaluate_policy(&ConstantSpeed, &sel.scenes, &c).unwrap();
    assert_eq!((idm.scenarios, idm.rollouts), (1, 2));

    // IDM: follower 1 stops behind the stopped leader, constant speed drives through it
    assert_eq!(idm.first_follower_collision_rate, 0.0);
    assert_eq!(idm.first_follower_stop_share, 1.0);
    assert_eq!(cv.first_follower_collision_rate, 1.0);
    assert_eq!(cv.first_follower_stop_share, 0.0);
    // without the brake nobody collides or stops
    for m in [&idm, &cv] {
        assert_eq!(
            m.first_follower_collision_rate_no_brake, 0.0,
            "{}",
            m.method
        );
        assert_eq!(m.first_follower_stop_share_no_brake, 0.0, "{}", m.method);
    }
    let val = |i: Option<crate::metrics::bootstrap::Interval>| i.expect("interval").mean;
    assert!(val(idm.min_gap_m) > 0.5, "{:?}", idm.min_gap_m);
    assert!(val(cv.min_gap_m) < -4.0, "overlapping: {:?}", cv.min_gap_m);
    let delay = val(idm.response_delay_s);
    assert!((0.0..=1.5).contains(&delay), "delay {delay}");
    assert_eq!((idm.responses, idm.no_response), (2, 0));
    assert!(cv.response_delay_s.is_none() && cv.no_response == 2);
    let peak = val(idm.peak_decel);
    assert!((2.0..=9.0).contains(&peak), "peak {peak}");
    assert!(val(cv.peak_decel) < 0.1);
    assert_eq!(val(idm.implausible_decel_share), 0.0);
    // follower 1 drops by nearly all its speed under IDM, not at all at constant speed
    let drop1 = val(idm.speed_drop[0]);
    assert!(drop1 > 17.0, "IDM drop {drop1}");
    assert!(val(idm.speed_drop_no_brake[0]) < drop1 - 10.0);
    assert!(val(cv.speed_drop[0]).abs() < 1e-6);
    // each follower drops less or as much as the one ahead, and the wave runs upstream
    let drops: Vec<f64> = idm.speed_drop.iter().map(|d| val(*d)).collect();
    assert!(
        drops[0] >= drops[1] && drops[1] >= drops[2] && drops[2] > 3.0,
        "{drops:?}"
    );
    let wave = val(idm.wave_speed_kmh);
    assert!((-40.0..=-5.0).contains(&wave), "IDM wave {wave} km/h");
    assert_eq!(idm.wave_rollouts, 2);
    assert!(cv.wave_speed_kmh.is_none());
    let median = val(idm.wave_speed_median_kmh);
    assert!(
        (-40.0..=-5.0).contains(&median),
        "IDM wave median {median} km/h"
    );
    assert!(cv.wave_speed_median_kmh.is_none());
    // IDM closes up to about its standstill gap s0 = 2.5 m behind the stopped car ahead;
    // at constant speed no follower slows, so no jam forms
    let jam = val(idm.jam_gap_m);
    assert!((2.0..=6.0).contains(&jam), "IDM jam gap {jam} m");
    assert!(cv.jam_gap_m.is_none());
    // realism of the one agent outside the platoon (object 200), braked or not
    for m in [&idm, &cv] {
        for r in [m.realism_non_platoon, m.realism_non_platoon_no_brake] {
            let r = val(r);
            assert!(r > 0.0 && r <= 1.0, "{} realism {r}", m.method);
        }
    }
    // the speed profile: the leader at 20 m/s (constant speed) before the brake, slower 0.5 s
    // into it, stopped 5 s after it
    for m in [&idm, &cv] {
        let leader = &m.speed_profile[0];
        assert_eq!(
            (leader.label.as_str(), leader.kind),
            ("leader", CurveKind::Brake)
        );
        assert_eq!((leader.points[0][0], leader.points.len()), (-1.0, 81));
        let at = |t: f64| {
            leader
                .points
                .iter()
                .find(|p| (p[0] - t).abs() < 1e-9)
                .unwrap()[1]
        };
        assert!(at(0.5) < at(-0.1) - 1.5 && at(5.0) < 1e-9, "{}", m.method);
    }
    assert!((cv.speed_profile[0].points[5][1] - 20.0).abs() < 1e-9);
    assert!(
        idm.speed_profile
            .iter()
            .any(|c| c.label == "follower 3 (no brake)")
    );

    // the report: JSON with the two plain numbers beside their intervals, and markdown
    let report = WhatifReport::new(&c, &sel, vec![idm, cv]);
    let json = serde_json::to_value(&report).unwrap();
    let m0 = &json["methods"][0];
    assert_eq!(m0["first_follower_collision_rate"].as_f64(), Some(0.0));
    assert_eq!(m0["first_follower_stop_share"].as_f64(), Some(1.0));
    assert_eq!(
        json["methods"][1]["first_follower_collision_rate"].as_f64(),
        Some(1.0)
    );
    assert!(m0["first_follower_stop_share_interval"]["lo"].is_f64());
    let back: WhatifReport = serde_json::from_value(json).unwrap();
    assert_eq!(back, report);
    let md = report.to_markdown();
    assert!(md.contains("| idm | 1 | 2 | 0.00 [0.00, 0.00] |"), "{md}");
    assert!(
        md.contains("| constant_speed | 1 | 2 | 1.00 [1.00, 1.00] |"),
        "{md}"
    );
}

/// The platoon of [`platoon`], its leader logging a slow-down from 20 to 12 m/s at 3 m/s²
/// from step 20 (1 s after the current step).
fn logged_slowdown() -> Scenario {
    let mut sc = platoon("logged");
    let lead = &mut sc.tracks[0];
    let (mut x, mut v) = (lead.states[19].center.x, 20.0);
    for t in 20..91 {
        v = (v - 0.3f64).max(12.0);
        x += v * 0.1;
        lead.states[t].center.x = x;
        lead.states[t].velocity = Vec2::new(v as f32, 0.0);
    }
    sc
}

#[test]
fn log_leader_mode_replays_the_logged_leader_and_reports_the_logs_drop() {
    let c = WhatifConfig {
        leader: LeaderMode::Log,
        horizon_steps: 300,
        ..cfg()
    };
    let sel = forced(logged_slowdown(), 100, &c);
    let p = &sel.scenes[0].platoon;
    // capped to the log's 80 future steps; the logged speed (trailing mean of 5 raw speeds
    // 19.7, 19.4, ...) is first 1 m/s below 20 m/s 15 steps after the current step (18.8)
    assert_eq!((p.horizon_steps, p.event_step), (80, 15));
    let idm_policy = IdmPolicy::new(IdmParams::default()).unwrap();
    for report in [
        evaluate_policy(&ConstantSpeed, &sel.scenes, &c).unwrap(),
        evaluate_policy(&idm_policy, &sel.scenes, &c).unwrap(),
    ] {
        let curve = |label: &str| {
            report
                .speed_profile
                .iter()
                .find(|c| c.label == label)
                .unwrap_or_else(|| panic!("{label}"))
                .points
                .clone()
        };
        // the simulated leader is the logged one, step for step
        let (sim, log) = (curve("leader"), curve("leader (log)"));
        assert_eq!(sim.len(), 81);
        for (a, b) in sim.iter().zip(&log) {
            assert_eq!(a[0], b[0]);
            assert!((a[1] - b[1]).abs() < 1e-9, "{a:?} vs {b:?}");
        }
        assert!((sim[80][1] - 12.0).abs() < 1e-6);
        // the logged followers keep 20 m/s: the log's drop is 0
        let logged = report.logged_speed_drop[0].unwrap().mean;
        assert!(logged.abs() < 1e-9, "{logged}");
        let drop = report.speed_drop[0].unwrap().mean;
        if report.method == "idm" {
            assert!(
                drop > 4.0,
                "IDM follower slows behind the logged leader: {drop}"
            );
            assert_eq!(report.first_follower_collision_rate, 0.0);
        } else {
            assert!(drop.abs() < 1e-6);
        }
    }
    let md = WhatifReport::new(&c, &sel, vec![]).to_markdown();
    assert!(
        md.contains("leader drives its logged future")
            && md.contains("horizon 8.0 s (capped to the log; 30.0 s asked)"),
        "{md}"
    );
    // a leader whose log does not slow down is no log-mode leader
    let e = select_leader(&platoon("steady"), &c)
        .unwrap_err()
        .to_string();
    assert!(e.contains("drops by >= 4 m/s"), "{e}");
}

#[test]
fn bad_settings_are_typed_errors() {
    for decel in [f64::NAN, 0.0, -3.0, 20.5, f64::INFINITY] {
        let e = WhatifConfig { decel, ..cfg() }.validate().unwrap_err();
        assert!(
            matches!(e, WhatifError::Config { field: "decel", .. }),
            "{decel}: {e}"
        );
    }
    assert!(
        WhatifConfig {
            decel: 20.0,
            ..cfg()
        }
        .validate()
        .is_ok()
    );
    let e = WhatifConfig {
        leader_id: Some(3),
        ..cfg()
    }
    .validate()
    .unwrap_err()
    .to_string();
    assert!(e.contains("--scenario-id"), "{e}");
    for h in [10, 601] {
        let e = WhatifConfig {
            horizon_steps: h,
            ..cfg()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(e.contains("2-60 s"), "{e}");
    }
    let e = evaluate_policy(&ConstantSpeed, &[], &cfg()).unwrap_err();
    assert!(matches!(e, WhatifError::EmptySelection { .. }), "{e}");
}

#[test]
fn speeds_are_token_means_and_the_wave_fit_is_a_slope() {
    // 0.5 s tokens at 20, then 15, then 15 m/s: the speed ramps over one token, the
    // acceleration reads the token's mean change (−10 m/s²), never before the change
    let mut s = vec![0.0];
    for k in 1..=15 {
        let v = if k <= 5 { 20.0 } else { 15.0 };
        s.push(s[k - 1] + v * 0.1);
    }
    let kin = Kinematics::new(&s, 20.0);
    assert!((kin.v[5] - 20.0).abs() < 1e-9);
    assert!((kin.v[6] - 19.0).abs() < 1e-9);
    assert!((kin.v[10] - 15.0).abs() < 1e-9);
    for k in 1..=5 {
        assert!(kin.a[k].abs() < 1e-9, "{k}: {}", kin.a[k]);
    }
    for k in 6..=10 {
        assert!((kin.a[k] + 10.0).abs() < 1e-9, "{k}: {}", kin.a[k]);
    }
    assert_eq!(kin.onset(1, 20.0, 1.0), Some(6));
    // the wave reached 30 m further back each second: −30 m/s = −108 km/h; and a wave found
    // further downstream later travels downstream (+)
    let w = wave_speed_kmh(&[(170.0, 0.0), (140.0, 1.0), (110.0, 2.0)]).unwrap();
    assert!((w + 108.0).abs() < 1e-9, "{w}");
    let w = wave_speed_kmh(&[(100.0, 0.0), (105.0, 1.0), (112.0, 2.0)]).unwrap();
    assert!(w > 0.0 && (w - 21.8).abs() < 0.1, "{w}");
    assert!(wave_speed_kmh(&[(170.0, 0.5)]).is_none());
    assert!(wave_speed_kmh(&[(170.0, 0.5), (140.0, 0.5)]).is_none());
}

#[test]
fn a_scene_wosac_cannot_score_has_no_realism_but_the_rest_stands() {
    let c = cfg();
    let mut sc = platoon("no-edges");
    sc.map_features
        .retain(|f| !matches!(f.kind, MapFeatureKind::RoadEdge(_)));
    let sel = forced(sc, 100, &c);
    let cv = evaluate_policy(&ConstantSpeed, &sel.scenes, &c).unwrap();
    assert_eq!(cv.first_follower_collision_rate, 1.0);
    assert!(cv.realism_non_platoon.is_none() && cv.realism_non_platoon_no_brake.is_none());
    assert_eq!(cv.realism_unscored, 1);
    let note = cv.realism_note.clone().unwrap();
    assert!(
        note.contains("no-edges") && note.contains("no road edges"),
        "{note}"
    );
    let md = WhatifReport::new(&c, &sel, vec![cv]).to_markdown();
    assert!(md.contains("realism not scored in 1 scenario(s)"), "{md}");
    // beyond the log there is nothing to compare with: no realism, and no error either
    let long = WhatifConfig {
        horizon_steps: 200,
        ..c
    };
    let sel = forced(platoon("long"), 100, &long);
    let cv = evaluate_policy(&ConstantSpeed, &sel.scenes, &long).unwrap();
    assert!(cv.realism_non_platoon.is_none());
    assert_eq!(
        (cv.realism_unscored, cv.speed_profile[0].points.len()),
        (0, 201)
    );
}
