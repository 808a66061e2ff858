//! The rollout engine: N seeded rollouts × 80 steps of a policy, and submission output.
