//! Any bytes through the I-24 MOTION JSON importer: trajectory sets or a typed error, never a
//! panic, and never more than the documented limits allow (time span, road length).
#![no_main]
use libfuzzer_sys::fuzz_target;
use stopgo_core::data::i24::{ImportConfig, limits, read_i24};

fuzz_target!(|data: &[u8]| {
    let Ok((sets, sum)) = read_i24(data, "fuzz.json", &ImportConfig::default(), &mut |_| {}) else {
        return;
    };
    assert!(sum.trajectories_imported > 0);
    for set in &sets {
        for t in &set.tracks {
            let end = (t.first_step + t.states.len()) as f64 / 10.0;
            assert!(end <= limits::MAX_SET_SECONDS + 1.0, "{end} s");
            assert!(t.states.len() as f64 <= limits::MAX_TRACK_SECONDS * 10.0 + 2.0);
        }
    }
});
