//! The noise model ψ: seeded, composable corruption of clean trajectories.
