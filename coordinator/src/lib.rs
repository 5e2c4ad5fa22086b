//! Starts and supervises a job, steps curricula, stores and serves checkpoints.
//!
//! Empty until the training-service issue (issue 4); nothing here is used yet.
