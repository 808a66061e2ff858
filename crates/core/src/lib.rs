//! stopgo core: everything that is not a neural network.
//!
//! The modules stand on floors, ground first; a module imports only from the floors below its
//! own (held by `tests/layering.rs`, which carries the same table; its test code may also use
//! `rollout` from `policy`):
//! 0. [`error`], [`fixture`] (the shared test-data locator), [`proto`] (Waymo wire types),
//!    [`rng`] (seeded streams, samplers).
//! 1. [`scenario`]: typed scenarios, long trajectory sets and the cut between them.
//! 2. [`geometry`] (angles, boxes, travel axis, point-to-segment projection) and
//!    [`submission`] (typed rollouts and the submission rules).
//! 3. [`io`] (TFRecord, gzip, checksums) and [`noise`] (the observation model ψ).
//! 4. [`map`] (freeway maps, lane geometry, map crop, lane fitting) and [`metrics`] (WOSAC
//!    features, estimators, scores).
//! 5. [`tokenizer`]: motion and map tokens.
//! 6. [`policy`]: constant speed, IDM, n-gram, replays.
//! 7. [`rollout`] (the rollout engine, submission files) and [`data`] (I-24 MOTION JSON import,
//!    synthetic generator, the I24-MSD scenario pipeline, driving statistics).
//! 8. [`whatif`]: the what-if braking benchmark (leader selection, braked rollouts, platoon
//!    measures and their report), on top of policies, rollouts and metrics.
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
