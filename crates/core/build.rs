//! Compiles our `.proto` files with protox (pure Rust, no system `protoc`) and prost.
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR")?).join("../../proto");
    let files = [
        "waymo_open_dataset/protos/scenario.proto",
        "waymo_open_dataset/protos/map.proto",
        "waymo_open_dataset/protos/sim_agents_submission.proto",
        "waymo_open_dataset/protos/sim_agents_metrics.proto",
    ];
    for f in &files {
        println!("cargo:rerun-if-changed={}", root.join(f).display());
    }
    let fds = protox::compile(files, [&root])?;
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    // The descriptor set lets the metrics module parse official config textprotos.
    std::fs::write(
        out.join("waymo_descriptor_set.bin"),
        prost::Message::encode_to_vec(&fds),
    )?;
    prost_build::Config::new().compile_fds(fds)?;
    Ok(())
}
