//! WOSAC metrics in the browser build: the demo scenario must score exactly as natively.
//! `cargo test -p stopgo-web --target wasm32-unknown-unknown` (headless Chromium).

use stopgo_core::metrics::{self, DEMO_EXPECTED, MetricsConfig, fixture};
use wasm_bindgen_test::*;

wasm_bindgen_test_configure!(run_in_browser);

#[wasm_bindgen_test]
fn demo_scenario_scores_match_native_numbers() {
    let scenario = fixture::scenario();
    for (n, want) in DEMO_EXPECTED {
        let rollouts = fixture::rollouts(n);
        let m = metrics::score_scenario(&scenario, &rollouts, &MetricsConfig::challenge_2025())
            .expect("demo scores");
        for ((name, got), want) in m.fields().iter().zip(want) {
            // Same f32 operations as natively; only libm's sin/cos may differ by an ulp.
            assert!(
                (got - want).abs() <= 1e-6,
                "{n} rollouts: {name} = {got:?} in the browser, {want:?} natively"
            );
        }
    }
}

#[wasm_bindgen_test]
fn textproto_configs_parse_in_the_browser() {
    let text = "linear_speed: { histogram: { min_val: 0 max_val: 25 num_bins: 10 } }";
    let err = MetricsConfig::from_textproto(text).unwrap_err().to_string();
    assert!(err.contains("missing"), "{err}");
    let round = MetricsConfig::from_proto(
        &MetricsConfig::challenge_2025().to_proto(),
        "challenge_2025",
    )
    .expect("round trip");
    assert_eq!(round, MetricsConfig::challenge_2025());
}
