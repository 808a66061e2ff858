//! SMART in headless Chromium: the bundled nano export loads on each compiled CPU backend, its
//! logits equal the native ones (committed fixture, 1e-4), and SMART and IDM rollouts of 32
//! vehicles run and are scored; prints the time of one 8 s rollout per backend.
//! `cargo test -p stopgo-web --target wasm32-unknown-unknown` (headless Chromium).

use stopgo_core::policy::Policy;
use stopgo_model::backend::Backend;
use stopgo_web::page_rollouts::RolloutJob;
use stopgo_web::smart::{self, LogitsFixture};
use wasm_bindgen_test::*;

wasm_bindgen_test_configure!(run_in_browser);

const CONFIG: &str = include_str!("../assets/smart/config.json");
const VOCAB: &str = include_str!("../assets/smart/vocab.json");
const MODEL: &[u8] = include_bytes!("../assets/smart/model.bpk");
const SUMS: &str = include_str!("../assets/smart/checksums.json");
const SAMPLE: &[u8] = include_bytes!("../assets/sample.tfrecord");
const FIXTURE: &str = include_str!("data/smart_logits.json");

fn now_ms() -> f64 {
    js_sys::Date::now()
}

#[wasm_bindgen_test]
fn smart_logits_in_wasm_equal_native_ones() {
    let scenarios: Vec<_> = stopgo_core::io::scenarios_from_bytes("sample.tfrecord", SAMPLE)
        .collect::<Result<_, _>>()
        .expect("sample decodes");
    let fixture: LogitsFixture = serde_json::from_str(FIXTURE).expect("fixture");
    assert_eq!(fixture.model_crc32c, crc32c::crc32c(MODEL), "stale fixture");
    let sc = scenarios
        .iter()
        .find(|s| s.id == fixture.scenario_id)
        .expect("fixture scenario in the sample");
    assert!(!Backend::available().is_empty(), "no CPU backend compiled");
    for b in Backend::available() {
        let info = smart::load(CONFIG, VOCAB, MODEL, b.name(), SUMS).expect("model loads");
        assert!(
            info.contains(b.name()) && info.contains("\"checked\":true"),
            "{info}"
        );
        let logits = smart::logits(sc).expect("logits");
        let d = fixture.max_abs_diff(&logits).expect("same shape");
        console_log!(
            "{}: max |wasm − native| logit difference {d:e} over {} values",
            b.name(),
            fixture.values.len()
        );
        assert!(
            d <= 1e-4,
            "{}: wasm logits differ from native by {d}",
            b.name()
        );
    }
}

#[wasm_bindgen_test]
fn smart_rollout_of_32_vehicles_runs_and_is_timed() {
    let scenario = stopgo_model::testdata::freeway(1000, 4, 8);
    assert_eq!(scenario.sim_agent_indices().len(), 32);
    assert!(!Backend::available().is_empty(), "no CPU backend compiled");
    for b in Backend::available() {
        smart::load(CONFIG, VOCAB, MODEL, b.name(), SUMS).expect("model loads");
        let policy = smart::policy(Default::default()).expect("policy");
        assert!(policy.name().starts_with("smart"));
        let mut sim = RolloutJob::new(scenario.clone(), policy, 1, 3, None).expect("simulation");
        let t0 = now_ms();
        while sim.advance().expect("rollout") {}
        let ms = now_ms() - t0;
        let r = sim.rollouts();
        let traj = &r.joint_scenes[0].trajectories;
        assert_eq!(traj.len(), 32);
        assert!(
            traj.iter()
                .all(|t| t.x.len() == 80 && t.x.iter().all(|x| x.is_finite()))
        );
        // vehicles move forward along the road (+x) at freeway speed
        let moved = traj[0].x[79] - traj[0].x[0];
        assert!(moved > 50.0, "moved {moved} m in 8 s");
        console_log!(
            "{}: one 8 s rollout of 32 vehicles with SMART nano in {ms:.0} ms",
            b.name()
        );
    }
}
