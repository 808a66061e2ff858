//! Prost types generated from `proto/waymo_open_dataset/protos/*.proto` (package
//! `waymo.open_dataset`), wire-compatible with Waymo's own messages.
#![allow(clippy::all, missing_docs)]

include!(concat!(env!("OUT_DIR"), "/waymo.open_dataset.rs"));

/// Encoded `FileDescriptorSet` of our protos, for reflection (text-format configs).
pub const DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/waymo_descriptor_set.bin"));
