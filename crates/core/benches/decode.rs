//! Decode throughput on the real WOMD fixture: TFRecord framing + CRCs + protobuf + typed model.
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::path::PathBuf;

fn fixture() -> Option<Vec<u8>> {
    let p: PathBuf =
        stopgo_core::fixture::shared_dir().join("data/womd/motion_data_one_scenario.tfrecord");
    std::fs::read(p).ok()
}

fn decode(c: &mut Criterion) {
    let Some(bytes) = fixture() else {
        eprintln!("fixture missing: skipping decode benchmark");
        return;
    };
    let mut g = c.benchmark_group("decode");
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    g.bench_function("tfrecord_framing_and_crc", |b| {
        b.iter(|| {
            stopgo_core::io::records_from_bytes("fixture", &bytes)
                .map(|r| r.unwrap().payload.len())
                .sum::<usize>()
        })
    });
    g.bench_function("scenario_typed", |b| {
        b.iter(|| {
            stopgo_core::io::scenarios_from_bytes("fixture", &bytes)
                .map(|s| s.unwrap().tracks.len())
                .sum::<usize>()
        })
    });
    g.finish();
}

criterion_group!(benches, decode);
criterion_main!(benches);
