//! Any bytes through the TFRecord reader (plain and gzip paths) and the Scenario decoder:
//! must return values or typed errors, never panic, hang or over-allocate.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut ok = 0usize;
    for r in stopgo_core::io::scenarios_from_bytes("fuzz", data) {
        match r {
            Ok(s) => {
                ok += 1;
                // Re-encoding what decoded must decode again to the same bytes (bytes, not
                // values: NaN payloads are legal and never compare equal).
                let bytes = s.encode();
                let again = stopgo_core::Scenario::decode(&bytes).expect("re-decode");
                assert_eq!(again.encode(), bytes);
            }
            Err(e) => {
                let _ = e.to_string();
            }
        }
    }
    let _ = ok;
    // The payload decoder on its own, without framing.
    let _ = stopgo_core::Scenario::decode(data);
});
