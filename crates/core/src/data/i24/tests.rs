use super::*;

fn read(json: &str) -> Result<(Vec<TrajectorySet>, ImportSummary)> {
    read_i24(
        json.as_bytes(),
        "test.json",
        &ImportConfig::default(),
        &mut |_| {},
    )
}

fn traj(n: usize, dt: f64, v_ftps: f64, dir: i32) -> String {
    let t: Vec<String> = (0..n)
        .map(|i| format!("{}", 1000.0 + i as f64 * dt))
        .collect();
    let x: Vec<String> = (0..n)
        .map(|i| format!("{}", 5000.0 + dir as f64 * v_ftps * i as f64 * dt))
        .collect();
    let y: Vec<String> = (0..n).map(|_| "18.0".to_string()).collect();
    format!(
        r#"{{"_id": {{"$oid": "abc"}}, "timestamp": [{}], "x_position": [{}], "y_position": [{}], "length": 15.0, "width": 6.0, "height": 5.0, "direction": {dir}, "flags": ["x"]}}"#,
        t.join(","),
        x.join(","),
        y.join(",")
    )
}

#[test]
fn converts_units_centres_and_resamples_to_10_hz() {
    // 25 Hz, westbound at 50 ft/s, back centre at x = 5000 ft at t = 1000 s.
    let (sets, sum) = read(&format!("[{}]", traj(101, 0.04, 50.0, -1))).unwrap();
    assert_eq!(sum.trajectories_imported, 1);
    let set = &sets[0];
    assert_eq!(set.name, "test-wb");
    assert!((set.start_time - 1000.0).abs() < 1e-9);
    let tr = &set.tracks[0];
    assert_eq!(tr.states.len(), 41); // 4 s at 10 Hz, both ends
    let s0 = &tr.states[0];
    // Centre is half a length ahead of the back (towards -x for westbound).
    assert!((s0.center.x - (5000.0 - 7.5) * FT).abs() < 1e-6);
    assert!((s0.center.y - 18.0 * FT).abs() < 1e-9);
    let s10 = &tr.states[10];
    assert!((s10.center.x - (5000.0 - 7.5 - 50.0) * FT).abs() < 1e-6);
    assert!((s10.velocity.x as f64 + 50.0 * FT).abs() < 1e-3);
    assert!((s10.heading as f64 - std::f64::consts::PI).abs() < 1e-3);
    assert!((s0.length() as f64 - 15.0 * FT).abs() < 1e-5);
    // 12 ft lanes from y = 0: y = 18 ft is lane 1; one lane seen.
    assert_eq!(sum.lanes_by_direction["wb"], 1);
}

#[test]
fn gaps_longer_than_the_limit_become_invalid_steps() {
    // Samples at 0..1 s and 2..3 s: the second between 1 and 2 s is a 1 s gap.
    let mut t = vec![];
    for i in 0..=10 {
        t.push(1000.0 + i as f64 * 0.1);
    }
    for i in 20..=30 {
        t.push(1000.0 + i as f64 * 0.1);
    }
    let x: Vec<f64> = t.iter().map(|t| 100.0 + (t - 1000.0) * 30.0).collect();
    let json = format!(
        r#"[{{"timestamp": {:?}, "x_position": {:?}, "y_position": {:?}, "length": 15, "width": 6, "height": 5, "direction": 1}}]"#,
        t,
        x,
        vec![6.0; t.len()]
    );
    let (sets, sum) = read(&json).unwrap();
    let st = &sets[0].tracks[0].states;
    assert_eq!(st.len(), 31);
    assert_eq!(st.iter().filter(|s| !s.valid).count(), 9);
    assert_eq!(sum.states_in_gaps, 9);
    assert!(st[10].valid && !st[11].valid && !st[19].valid && st[20].valid);
    // Eastbound: y mirrored so lanes lie right of travel.
    assert!((st[0].center.y + 6.0 * FT).abs() < 1e-9);
}

#[test]
fn corrupt_elements_are_counted_skips() {
    let good = traj(30, 0.04, 40.0, -1);
    let json = format!(
        r#"[{good},
        {{"timestamp": [1, 2], "x_position": [1, 2]}},
        {{"timestamp": [1, 2, 3], "x_position": [1, 2], "y_position": [1, 2, 3], "direction": -1}},
        {{"timestamp": [], "x_position": [], "y_position": [], "direction": -1}},
        {{"timestamp": "soon", "x_position": [1], "y_position": [1], "direction": -1}},
        {{"timestamp": [1, 2], "x_position": [1, "a"], "y_position": [1, 2], "direction": -1}},
        {{"timestamp": [1, 2], "x_position": [1, 2], "y_position": [1, 2], "direction": 3}},
        {{"timestamp": [1000.0, 1000.1], "x_position": [null, null], "y_position": [1, 2], "direction": -1}},
        {{"timestamp": [1, 2], "x_position": [1, 2], "y_position": [1, 2], "length": [1], "width": [1, 2, 3], "direction": -1}},
        42, "text", null, [1, 2]]"#
    );
    let (sets, sum) = read(&json).unwrap();
    assert_eq!(sum.trajectories_read, 13);
    assert_eq!(sum.trajectories_imported, 1);
    assert_eq!(sets[0].tracks.len(), 1);
    assert_eq!(sum.skipped_total(), 12);
    let has = |k: &str| sum.skipped.get(k).copied().unwrap_or(0);
    assert_eq!(has("missing y_position"), 1);
    assert_eq!(
        has("timestamp, x_position and y_position differ in length"),
        1
    );
    assert_eq!(has("zero-length trajectory"), 1);
    assert_eq!(has("timestamp is a string, not an array of numbers"), 1);
    assert_eq!(
        has("x_position is an array with non-number elements, not an array of numbers"),
        1
    );
    assert_eq!(has("direction 3 is not +1 or -1"), 1);
    assert_eq!(has("no sample with finite values"), 1);
    assert_eq!(has("width has 3 values for 2 timestamps"), 1);
    assert_eq!(has("element is a number, not an object"), 1);
    assert_eq!(has("element is a string, not an object"), 1);
    assert_eq!(has("element is null, not an object"), 1);
    assert_eq!(has("element is an array, not an object"), 1);
    assert_eq!(sum.samples_non_finite, 2);
}

#[test]
fn nulls_inside_arrays_drop_samples_and_missing_direction_is_inferred() {
    let json = r#"[{"timestamp": [1000.0, 1000.04, 1000.08, 1000.12, 1000.16, 1000.2],
        "x_position": [500, 498, null, 494, 492, 490], "y_position": [30, 30, 30, 30, 30, 30],
        "length": 15, "width": 6, "height": 5}]"#;
    let (sets, sum) = read(json).unwrap();
    assert_eq!(sum.samples_non_finite, 1);
    assert_eq!(sum.direction_inferred, 1);
    assert_eq!(sets[0].name, "test-wb");
    assert!(sets[0].tracks[0].states.iter().all(|s| s.valid));
}

#[test]
fn malformed_json_is_a_typed_error_with_position() {
    for (json, what) in [
        (r#"{"timestamp": [1]}"#, "invalid type"),
        ("[{\"timestamp\": [1, 2],, }]", "key must be a string"),
        ("[{\"timestamp\": [1, Nope]}]", "expected"),
        ("[{\"timestamp\": [1, 2]", "EOF"),
        ("[] trailing", "trailing"),
    ] {
        match read(json) {
            Err(Error::Json { line, reason, .. }) => {
                assert_eq!(line, 1);
                assert!(reason.contains(what), "{json}: {reason}");
            }
            other => panic!("{json}: expected a JSON error, got {other:?}"),
        }
    }
}

#[test]
fn python_nan_and_infinity_become_missing_samples() {
    let json = r#"[{"_id": "NaN-in-a-string", "timestamp": [1000.0, 1000.04, 1000.08, 1000.12],
        "x_position": [500, NaN, 496, -Infinity], "y_position": [30, 30, Infinity, 30],
        "length": 15, "width": 6, "height": 5, "direction": -1}]"#;
    let (sets, sum) = read(json).unwrap();
    assert_eq!(sum.samples_non_finite, 3);
    assert_eq!(sets[0].tracks.len(), 1);
    // Byte-at-a-time reads split every token across reads.
    struct OneByte<'a>(&'a [u8]);
    impl Read for OneByte<'_> {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            if self.0.is_empty() || buf.is_empty() {
                return Ok(0);
            }
            buf[0] = self.0[0];
            self.0 = &self.0[1..];
            Ok(1)
        }
    }
    let mut out = String::new();
    NonFiniteAsNull::new(OneByte(br#"[NaN, -1.5, -Infinity, "a\"NaN", Infinity]"#))
        .read_to_string(&mut out)
        .unwrap();
    assert_eq!(out, r#"[null, -1.5, null, "a\"NaN", null]"#);
}

#[test]
fn absurd_values_are_refused_naming_value_and_limit() {
    let one = |t: &str, x: &str| {
        format!(
            r#"{{"timestamp": {t}, "x_position": {x}, "y_position": [1, 1], "length": 15, "width": 6, "height": 5, "direction": 1}}"#
        )
    };
    // each alone: skipped with a reason, and a file of nothing but skips is an error
    for (t, x, want) in [
        ("[0, 1e6]", "[0, 10]", "more than the limit of 3600 s"),
        ("[-1e300, 1e300]", "[0, 10]", "outside the limit of ±1e10 s"),
        ("[1000, 1001]", "[0, 1e9]", "outside the limit of ±1e7 ft"),
    ] {
        let e = read(&format!("[{}]", one(t, x))).unwrap_err().to_string();
        assert!(e.contains(want) && e.contains("none of its 1"), "{e}");
    }
    let e = read(&format!(
        "[{}]",
        one("[1000, 1000.5]", "[0, 10]").replace("\"length\": 15", "\"length\": 1e300")
    ))
    .unwrap_err()
    .to_string();
    assert!(e.contains("length 1e300 ft exceeds the limit"), "{e}");
    // together: two short trajectories a week or 1000 km apart
    let far_time = format!(
        "[{},{}]",
        one("[1000, 1001]", "[0, 10]"),
        one("[605800, 605801]", "[0, 10]")
    );
    let e = read(&far_time).unwrap_err().to_string();
    assert!(
        e.contains("eb trajectories span") && e.contains("86400"),
        "{e}"
    );
    let far_road = format!(
        "[{},{}]",
        one("[1000, 1001]", "[0, 10]"),
        one("[1000, 1001]", "[3e6, 3e6]")
    );
    let e = read(&far_road).unwrap_err().to_string();
    assert!(e.contains("ft of road") && e.contains("328084"), "{e}");
    let e = read("[]").unwrap_err().to_string();
    assert!(e.contains("no trajectories"), "{e}");
}

#[test]
fn lane_fit_finds_yellow_line_and_count() {
    let mut h = BTreeMap::new();
    // Lanes 72..120 ft (centres 78, 90, 102, 114) as in the westbound fixtures.
    for c in [78.0, 90.0, 102.0, 114.0] {
        for k in -6..=6 {
            *h.entry(((c + k as f64 * 0.5) * 2.0) as i64).or_insert(0) +=
                100 - 10 * (k as i64).unsigned_abs();
        }
    }
    let cfg = ImportConfig::default();
    let (yellow, lanes) = fit_lanes(&h, cfg.lane_width_ft, cfg.min_lanes, cfg.max_lanes);
    assert_eq!(lanes, 4);
    assert!((yellow - 72.0).abs() < 0.3, "{yellow}");
}
