//! stopgo core: everything that is not a neural network.
//!
//! The modules read as the data flow: [`proto`] (Waymo wire types) → [`scenario`] and
//! [`submission`] (typed domain model) → [`io`] (TFRecord, gzip) → later: maps, noise, data
//! pipeline, tokenizer, policies, rollouts and metrics. Nothing here depends on Burn, and the
//! crate builds for `wasm32-unknown-unknown`.

pub mod data;
pub mod error;
pub mod fixture;
pub mod geometry;
pub mod io;
pub mod map;
pub mod metrics;
pub mod noise;
pub mod policy;
pub mod proto;
pub mod rng;
pub mod rollout;
pub mod scenario;
pub mod submission;
pub mod tokenizer;

pub use error::{Error, Result};
pub use scenario::{ObjectState, ObjectType, Scenario, Track};
pub use submission::{JointScene, ScenarioRollouts, SimulatedTrajectory, Submission};
