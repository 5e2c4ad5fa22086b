//! Rollout queue, uniform and prioritized replay, expert-demonstration store.
//!
//! Empty until the training-service issue (issue 4); nothing here is used yet.
