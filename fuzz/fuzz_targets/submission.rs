//! Any bytes through the submission decoder: a value or a typed error, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(s) = stopgo_core::Submission::decode(data) {
        let bytes = s.encode();
        let again = stopgo_core::Submission::decode(&bytes).expect("re-decode");
        assert_eq!(again.encode(), bytes);
    }
});
