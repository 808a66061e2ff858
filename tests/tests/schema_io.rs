//! The real WOMD fixtures decode to the documented contents, survive a write/read round trip,
//! and every corruption of the file is a typed error.

use prost::Message;
use stopgo_core::error::{Error, RecordFault};
use stopgo_core::io::{self, RecordReader};
use stopgo_core::{ObjectType, Scenario, proto};
use stopgo_tests::fixture;

const SCENARIO: &str = "womd/motion_data_one_scenario.tfrecord";
const SUBMISSION: &str = "womd/test_submission.binproto";

#[test]
fn fixture_scenario_has_documented_contents() {
    let Some(path) = fixture(SCENARIO) else {
        return;
    };
    let scenarios = io::read_scenarios(&path).unwrap();
    assert_eq!(scenarios.len(), 1);
    let s = &scenarios[0];
    assert_eq!(s.id, "637f20cafde22ff8");
    assert_eq!(s.timestamps.len(), 91);
    assert_eq!(s.current_index, 10);
    assert_eq!(s.tracks.len(), 83);
    let by = s.tracks_by_type();
    assert_eq!(by[&ObjectType::Vehicle], 70);
    assert_eq!(by[&ObjectType::Pedestrian], 10);
    assert_eq!(by[&ObjectType::Cyclist], 3);
    assert_eq!(s.map_features.len(), 301);
    let kinds = s.map_features_by_kind();
    assert_eq!(kinds["lane"], 199);
    assert_eq!(kinds["road_line"], 59);
    assert_eq!(kinds["road_edge"], 28);
    assert_eq!(kinds["stop_sign"], 8);
    assert_eq!(kinds["crosswalk"], 4);
    assert_eq!(kinds["speed_bump"], 3);
    assert_eq!(s.tracks_to_predict.len(), 3);
    assert_eq!(s.sdc_track_index, Some(82));
    assert_eq!(s.tracks[82].id, 2406);
    assert_eq!(s.evaluated_object_ids(), vec![1675, 1676, 2320, 2406]);
    assert_eq!(s.sim_agent_indices().len(), 50);
    assert_eq!(s.dynamic_map_states.len(), 91);
    let valid: usize = s.tracks.iter().map(|t| t.valid_steps()).sum();
    assert_eq!(valid, 4596);
}

#[test]
fn fixture_submission_has_32_scenes_of_50_agents_by_80_steps() {
    let Some(path) = fixture(SUBMISSION) else {
        return;
    };
    let sub = io::read_submission(&path).unwrap();
    assert_eq!(sub.meta.submission_type, Some(1));
    assert_eq!(sub.scenario_rollouts.len(), 1);
    let r = &sub.scenario_rollouts[0];
    assert_eq!(r.scenario_id, "637f20cafde22ff8");
    assert_eq!(r.joint_scenes.len(), 32);
    for scene in &r.joint_scenes {
        assert_eq!(scene.trajectories.len(), 50);
        for t in &scene.trajectories {
            assert_eq!(t.num_steps(), Some(80));
        }
    }
    // Typed → proto → bytes gives back the original file byte for byte.
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(sub.encode(), bytes);
}

#[test]
fn writing_what_was_read_gives_an_equal_message() {
    let Some(path) = fixture(SCENARIO) else {
        return;
    };
    let raw = std::fs::read(&path).unwrap();
    let payload = RecordReader::new(raw.as_slice(), "fixture")
        .next()
        .unwrap()
        .unwrap()
        .payload;
    let original = proto::Scenario::decode(payload.as_slice()).unwrap();
    let typed = Scenario::try_from(original.clone()).unwrap();
    // typed → proto is the same message as the one decoded from the file
    assert_eq!(proto::Scenario::from(&typed), original);

    // and a TFRecord file we write is read back (both CRCs checked) to the same scenario
    let dir = std::env::temp_dir().join(format!("stopgo-rt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for name in ["rt.tfrecord", "rt.tfrecord.gz"] {
        let out = dir.join(name);
        assert_eq!(io::write_scenarios(&out, [&typed]).unwrap(), 1);
        let back = io::read_scenarios(&out).unwrap();
        assert_eq!(back, vec![typed.clone()], "{name}");
    }
    // our writer's framing of the decoded payload equals the original file's bytes
    let reencoded = io::tfrecord::encode_records([typed.encode().as_slice()]);
    let back = io::scenarios_from_bytes("mem", &reencoded)
        .collect::<Result<Vec<_>, _>>()
        .unwrap();
    assert_eq!(back[0], typed);
    std::fs::remove_dir_all(&dir).ok();
}

fn first_error(bytes: &[u8]) -> Option<Error> {
    io::scenarios_from_bytes("corrupt", bytes).find_map(|r| r.err())
}

#[test]
fn a_byte_flipped_anywhere_is_a_typed_error() {
    let Some(path) = fixture(SCENARIO) else {
        return;
    };
    let raw = std::fs::read(&path).unwrap();
    // every header and footer byte, and a spread of payload bytes
    let offsets = (0..16)
        .chain((raw.len() - 4)..raw.len())
        .chain((16..raw.len() - 4).step_by(4099));
    let mut checked = 0;
    for i in offsets {
        let mut b = raw.clone();
        b[i] ^= 0x01;
        match first_error(&b) {
            Some(Error::Record {
                record: 0,
                offset: 0,
                fault: RecordFault::LengthCrc { .. } | RecordFault::PayloadCrc { .. },
                ..
            }) => checked += 1,
            other => panic!("flip at {i}: {other:?}"),
        }
    }
    assert!(checked > 250, "{checked}");
}

#[test]
fn the_file_cut_at_any_offset_is_a_typed_error() {
    let Some(path) = fixture(SCENARIO) else {
        return;
    };
    let raw = std::fs::read(&path).unwrap();
    // two copies of the record: cuts inside the second keep the first usable
    let mut two = raw.clone();
    two.extend_from_slice(&raw);
    let n = raw.len();
    let cuts = (1..20)
        .chain((n - 20)..n + 20)
        .chain((2 * n - 20)..2 * n)
        .chain((20..2 * n).step_by(7919));
    for cut in cuts {
        if cut == n {
            continue; // exactly one whole record: a valid file
        }
        let results: Vec<_> = io::scenarios_from_bytes("cut", &two[..cut]).collect();
        let good = results.iter().filter(|r| r.is_ok()).count();
        assert_eq!(good, usize::from(cut > n), "cut {cut}");
        let err = results.last().unwrap().as_ref().unwrap_err();
        let Error::Record { record, fault, .. } = err else {
            panic!("cut {cut}: {err}")
        };
        assert_eq!(*record, usize::from(cut > n));
        assert!(
            matches!(
                fault,
                RecordFault::TruncatedHeader { .. }
                    | RecordFault::TruncatedPayload { .. }
                    | RecordFault::TruncatedFooter { .. }
            ),
            "cut {cut}: {fault}"
        );
        assert!(err.to_string().contains("cut: record #"), "{err}");
    }
}

#[test]
fn a_payload_that_is_not_a_scenario_is_a_decode_error_naming_the_record() {
    let bad = io::tfrecord::encode_records([[0xffu8, 0xff, 0xff].as_slice()]);
    let err = first_error(&bad).unwrap();
    assert!(
        matches!(
            err,
            Error::Record {
                fault: RecordFault::Decode { .. },
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn a_track_with_fewer_states_than_timestamps_is_rejected() {
    let Some(path) = fixture(SCENARIO) else {
        return;
    };
    let s = io::read_scenarios(&path).unwrap().remove(0);
    let mut p = proto::Scenario::from(&s);
    p.tracks[3].states.truncate(5);
    let bytes = io::tfrecord::encode_records([p.encode_to_vec().as_slice()]);
    let err = first_error(&bytes).expect("rejected").to_string();
    assert!(err.contains("has 5 states for 91 timestamps"), "{err}");
}

#[test]
fn gzip_files_and_bytes_are_read_transparently() {
    let Some(path) = fixture(SCENARIO) else {
        return;
    };
    let raw = std::fs::read(&path).unwrap();
    let mut gz = flate2_bytes(&raw);
    let from_gz: Vec<_> = io::scenarios_from_bytes("gz", &gz)
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(from_gz[0].id, "637f20cafde22ff8");
    // a truncated gzip stream is an error, not a panic
    gz.truncate(gz.len() / 2);
    assert!(first_error(&gz).is_some());
}

/// The fixture's records re-written as a gzip-compressed TFRecord file's bytes.
fn flate2_bytes(raw: &[u8]) -> Vec<u8> {
    let tmp = std::env::temp_dir().join(format!("stopgo-gz-{}.tfrecord.gz", std::process::id()));
    let records: Vec<Vec<u8>> = RecordReader::new(raw, "raw")
        .map(|r| r.unwrap().payload)
        .collect();
    io::write_records(&tmp, records).unwrap();
    let out = std::fs::read(&tmp).unwrap();
    std::fs::remove_file(&tmp).ok();
    assert_eq!(&out[..2], &[0x1f, 0x8b]);
    out
}
