//! Glidepath coordinator: what a job keeps and serves besides training itself.
//!
//! - [`acting`]: the actor's loop (act, send, beat, follow policies and the curriculum,
//!   stop), the same over gRPC in the actor process and in one process.
//! - [`store`]: `CheckpointStore`, the versioned checkpoint directory of a run (keep the
//!   last K and the best by evaluation, atomic writes, hash-checked reads).
//! - [`checkpoints`]: the gRPC checkpoint service over a store (latest, fetch in chunks
//!   with a content hash, watch for new versions) and `CheckpointClient`, which actors use
//!   to pull and verify policies; learners publish through it.
//! - [`auth`]: the job token every call carries and the learner's publishing token.
//! - [`config`]: the run configuration (`run.toml`), validated before anything starts.
//! - [`curriculum`]: curricula as data (phases, advance conditions, annealing) and their
//!   state; presets of papers 004 and 000.
//! - [`evaluation`]: checkpoints scored on deterministic episodes from fixed starts, on
//!   a thread beside the job (SB3's `EvalCallback`).
//! - [`job`]: a job's live state and the gRPC coordinator service (registration,
//!   heartbeats, learner reports, status with the transition accounting).
//! - [`learning`]: the job's learner built from its run configuration and the one loop
//!   that drives every algorithm (publish, save, diagnostics, report); the learner process.
//! - [`metrics`]: the job's scalars as CSV and TensorBoard event files.
//! - [`replaying`]: the job's replay service built from its run configuration, and its
//!   gRPC service.
//! - [`serial_job`]: a run configuration's whole job in one thread (replay, learner and
//!   one actor in the serial runner's lockstep), for tests and debugging.
//! - [`threaded_job`]: the same job with its processes' parts on threads (actors over
//!   the job's transport, the replay with the learner or behind gRPC): the service tests.
//! - [`pilot`]: PILOT's import (ADS-B → data set, MDP, demonstrations) and evaluation.
//! - [`soak`]: the soak test's judgement: memory and throughput by window, the verdict.
//! - [`supervisor`]: child processes in their own process groups, bound to the
//!   coordinator's life, restarted with backoff.
//!
//! The binaries: `coordinator` (up, status, and the learner and replay processes) and
//! `actor`.

pub mod acting;
pub mod auth;
pub mod checkpoints;
pub mod config;
pub mod curriculum;
pub mod delay_relay;
pub mod evaluation;
pub mod f16_eval;
pub mod glide_eval;
pub mod job;
pub mod learning;
pub mod manual_flight;
pub mod metrics;
pub mod pilot;
pub mod pitch_demos;
pub mod pitch_eval;
pub mod ship_deck_eval;
pub mod replaying;
pub mod serial_job;
pub mod soak;
pub mod threaded_job;
pub mod store;
pub mod supervisor;
