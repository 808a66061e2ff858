//! SMART in Burn: the next-token motion model of stopgo (docs/smart.md), its noise-aware losses,
//! batching of tokenized scenarios, training, rollout policy and export.
//!
//! One model type for every backend: the backend is chosen at run time through burn's
//! [`Device`](burn::tensor::Device) ([`backend::device`]).

pub mod backend;
pub mod config;
pub mod loss;
pub mod neighbour_slots;
pub mod smart;

pub use burn;
pub use config::SmartConfig;
pub use smart::Smart;
pub mod batch;
#[cfg(any(test, feature = "testing"))]
pub mod bench;
pub mod brake_teacher;
pub mod bundle;
pub mod closed_loop;
pub mod f16_file;
pub mod flops;
pub mod policy;
pub mod safety;
pub mod sampling;
#[cfg(any(test, feature = "testing"))]
pub mod testdata;
#[cfg(feature = "train")]
pub mod train;
