//! WOSAC metrics on the official fixture (1 scenario, 32 rollouts × 50 agents × 80 steps),
//! single-threaded, plus the peak heap use of one scoring pass (counting allocator).
//!
//! `cargo bench -p stopgo-core --bench metrics`

use criterion::Criterion;
use std::alloc::{GlobalAlloc, Layout, System};
use std::hint::black_box;
use std::sync::atomic::{AtomicUsize, Ordering};
use stopgo_core::metrics::{self, MetricsConfig};

struct Counting;
static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = CURRENT.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        CURRENT.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn main() {
    let data = stopgo_core::fixture::shared_dir().join("data/womd");
    let scen = data.join("motion_data_one_scenario.tfrecord");
    let sub = data.join("test_submission.binproto");
    if !scen.exists() || !sub.exists() {
        eprintln!(
            "notice: WOSAC fixtures missing under {}, nothing to bench",
            data.display()
        );
        return;
    }
    let scenario = stopgo_core::io::read_scenarios(&scen)
        .expect("scenario")
        .remove(0);
    let rollouts = stopgo_core::io::read_submission(&sub)
        .expect("submission")
        .scenario_rollouts
        .remove(0);
    let config = MetricsConfig::challenge_2025();

    let before = CURRENT.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let m = metrics::score_scenario_single_threaded(&scenario, &rollouts, &config).expect("scores");
    let peak = PEAK.load(Ordering::Relaxed) - before;
    eprintln!(
        "metametric {:.5}; peak heap during one scoring pass: {:.2} MiB (inputs already loaded: {:.2} MiB)",
        m.metametric,
        peak as f64 / (1 << 20) as f64,
        before as f64 / (1 << 20) as f64
    );

    let mut c = Criterion::default().configure_from_args().sample_size(20);
    c.bench_function("wosac_score_fixture_32x50x80_single_thread", |b| {
        b.iter(|| {
            metrics::score_scenario_single_threaded(
                black_box(&scenario),
                black_box(&rollouts),
                &config,
            )
            .expect("scores")
        })
    });
    c.final_summary();
}
