//! Experience replay for off-policy learners: a fixed-capacity ring of transitions with
//! uniform or proportional prioritized sampling (Schaul et al. 2016, arXiv:1511.05952),
//! and n-step return accumulation.
//!
//! - [`buffer`]: the transition store, uniform and prioritized sampling.
//! - [`sum_tree`]: the sum tree behind proportional sampling.
//! - [`nstep`]: turns a stream of one-step transitions into n-step ones.
//!
//! The service that puts this behind the transport comes with the training-service issue.

pub mod buffer;
pub mod nstep;
pub mod sum_tree;

pub use buffer::{Batch, Priority, ReplayBuffer, ReplayError, Transition};
pub use nstep::NStep;
pub use sum_tree::SumTree;
