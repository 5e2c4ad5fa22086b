//! The environment interface (in the spirit of Gymnasium), its spaces, the glide guidance
//! environments of paper 004, paper 003's F-16 heading-and-altitude task, paper 001's
//! transport pitch task, paper 002's ship-deck landing, Gymnasium's
//! classic-control reference tasks, and the
//! vectorised runner, and what the training service needs of an environment ([`Tunable`]).

pub mod classic;
pub mod f16;
pub mod glide;
pub mod pitch;
pub mod ship_deck;
pub mod space;
pub mod tunable;
pub mod vector;
pub mod wrappers;

pub use classic::{CartPole, Pendulum};
pub use glide::{EpisodeMetrics, GlideConfig, GlideEnv, GlideInfo, GlideReward, GlideSettings, GlideSuccess, GlideVariant, HeadingAction, Interval, Outcome, RunwayGeometry};
pub use space::Space;
pub use tunable::Tunable;
pub use vector::{VecEnv, VecStep};
pub use wrappers::WithoutReward;

/// Errors an environment reports instead of producing garbage.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EnvError {
    #[error("action {action:?} is outside the action space {space}: {reason}")]
    InvalidAction { action: Vec<f32>, space: String, reason: String },
    #[error("invalid environment setting `{field}`: {reason}")]
    InvalidSetting { field: String, reason: String },
    #[error("step() called before reset() or after the episode ended; call reset()")]
    NeedsReset,
    #[error("the simulation produced a non-finite observation ({0}); the episode is void")]
    NonFinite(String),
}

/// One transition's result.
#[derive(Clone, Debug, PartialEq)]
pub struct Step<I> {
    pub obs: Vec<f32>,
    pub reward: f64,
    /// The episode reached a terminal state of the task.
    pub terminated: bool,
    /// The episode was cut by a time limit.
    pub truncated: bool,
    pub info: I,
}

/// A Gymnasium-style environment: deterministic for a given seed.
///
/// Actions are flat `f32` slices: a `Box` action has one value per dimension; a
/// `Discrete` action is one value holding the integer index.
pub trait Env {
    /// Per-reset options (Gymnasium's `options`): settings applied from this episode on.
    type Options;
    type Info;

    fn observation_space(&self) -> &Space;
    fn action_space(&self) -> &Space;
    /// Start an episode. `Some(seed)` reseeds the environment's random stream; `None`
    /// continues it.
    fn reset(&mut self, seed: Option<u64>, options: Option<&Self::Options>) -> Result<Vec<f32>, EnvError>;
    fn step(&mut self, action: &[f32]) -> Result<Step<Self::Info>, EnvError>;
    /// Which of a `Discrete` space's actions may be taken from the current state
    /// (sb3-contrib's `action_masks`), one flag per action; `None`: every action, always.
    /// An environment that masks never excludes every action.
    fn action_mask(&self) -> Option<Vec<bool>> {
        None
    }
}
