//! stopgo core: everything that is not a neural network.
//!
//! The modules read as the data flow, ground floor first:
//! * [`proto`] (Waymo wire types) → [`scenario`] (typed scenarios, long trajectory sets and the
//!   cut between them) and [`submission`] (typed rollouts and the submission rules);
//!   [`error`], [`rng`] (seeded streams, samplers), [`geometry`] (angles, boxes, travel axis).
//! * [`io`] (TFRecord, gzip, I-24 MOTION JSON) and [`noise`] (the observation model ψ), which
//!   import nothing from the floors above (held by `tests/layering.rs`).
//! * [`map`] (freeway maps, lane geometry, map crop, lane fitting), [`data`] (synthetic
//!   generator, the I24-MSD scenario pipeline, driving statistics), [`tokenizer`] (motion and
//!   map tokens), [`policy`] (constant speed, IDM, n-gram, replays), [`rollout`] (the rollout
//!   engine, submission files) and [`metrics`] (WOSAC features, estimators, scores).
//! * [`whatif`] (the what-if braking benchmark: leader selection, braked rollouts, platoon
//!   measures and their report), on top of policies, rollouts and metrics.
//!
//! Nothing here depends on Burn, and the crate builds for `wasm32-unknown-unknown`.
//!
//! References: doc comments cite the fact sheets in the repository's `docs/` by section:
//! `docs/wosac.md` (WOSAC's wire format, submission rules and metrics as the official
//! `waymo-open-dataset` package computes them), `docs/smart.md` (SMART / CAT-K tokenization and
//! training), `docs/data.md` (I-24 MOTION JSON, I24-MSD processing) and `docs/idm.md` (SUMO's IDM).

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
pub mod whatif;

pub use error::{Error, Result};
pub use scenario::{ObjectState, ObjectType, Scenario, Track};
pub use submission::{JointScene, ScenarioRollouts, SimulatedTrajectory, Submission};
