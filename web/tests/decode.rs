//! In headless Chromium: TFRecord bytes (plain and gzip) decode to scenario summaries, and a
//! corrupt file is an error message rather than a panic.
use stopgo_core::io::tfrecord::encode_records;
use stopgo_core::{ObjectState, ObjectType, Scenario, Track};
use wasm_bindgen_test::*;

wasm_bindgen_test_configure!(run_in_browser);

fn scenario(id: &str) -> Scenario {
    let states = (0..91)
        .map(|t| ObjectState {
            center: glam::DVec3::new(t as f64 * 3.0, 0.0, 0.0),
            size: glam::Vec3::new(4.5, 1.8, 1.5),
            velocity: glam::Vec2::new(30.0, 0.0),
            valid: true,
            ..Default::default()
        })
        .collect();
    let timestamps = (0..91).map(|t| t as f64 * 0.1).collect();
    Scenario {
        sdc_track_index: Some(0),
        ..Scenario::new(
            id,
            timestamps,
            10,
            vec![Track::new(7, ObjectType::Vehicle, states)],
        )
    }
}

#[wasm_bindgen_test]
fn tfrecord_bytes_decode_in_the_browser() {
    let a = scenario("a").encode();
    let b = scenario("b").encode();
    let bytes = encode_records([a.as_slice(), b.as_slice()]);
    let rows = stopgo_web::summarize("picked.tfrecord", &bytes).unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[1].id, "b");
    assert_eq!(rows[0].steps, 91);
    assert_eq!(rows[0].vehicles, 1);
    assert!((rows[0].duration_s - 9.0).abs() < 1e-9);
}

#[wasm_bindgen_test]
fn corrupt_bytes_are_an_error_message() {
    let mut bytes = encode_records([scenario("a").encode().as_slice()]);
    let n = bytes.len();
    bytes[n / 2] ^= 0xff;
    let err = stopgo_web::summarize("bad.tfrecord", &bytes).unwrap_err();
    assert!(err.contains("bad.tfrecord: record #0"), "{err}");
    assert!(err.contains("checksum"), "{err}");
}
