//! Glidepath coordinator: what a job keeps and serves besides training itself.
//!
//! - [`store`]: `CheckpointStore`, the versioned checkpoint directory of a run (keep the
//!   last K and the best by evaluation, atomic writes, hash-checked reads).
//! - [`checkpoints`]: the gRPC checkpoint service over a store (latest, fetch in chunks
//!   with a content hash, watch for new versions) and `CheckpointClient`, which actors use
//!   to pull and verify policies.

pub mod checkpoints;
pub mod store;
