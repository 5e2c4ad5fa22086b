//! The learner's error types.

use glidepath_actor::env::EnvError;

/// A configuration value that cannot be used, naming its key.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("invalid configuration `{key}`: {reason}")]
pub struct ConfigError {
    pub key: String,
    pub reason: String,
}

impl ConfigError {
    pub fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { key: key.into(), reason: reason.into() }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("environment failed")]
    Env(#[from] EnvError),
    #[error("replay buffer refused")]
    Replay(#[from] glidepath_replay::ReplayError),
    /// Training stops before the bad update is applied, so the model (and any checkpoint
    /// saved from it) is the last good one.
    #[error("{what} became non-finite ({value}) at update {update}; training stopped before applying it")]
    NonFinite { what: &'static str, value: f32, update: u64 },
    #[error("the environment's {which} space {space} is not supported by {algorithm}")]
    UnsupportedSpace { which: &'static str, space: String, algorithm: &'static str },
    #[error("the policy cannot act here")]
    Checkpoint(#[from] crate::checkpoint::CheckpointError),
    #[error("training state {path}: {reason}")]
    State { path: std::path::PathBuf, reason: String },
    /// A rollout whose parts do not fit this learner (the actors' policy was another).
    #[error("rollout cannot be trained on: its {what} has {found} values, this learner needs {expected}")]
    Rollout { what: &'static str, found: usize, expected: usize },
    #[error("replay service")]
    ReplayAccess(#[from] glidepath_replay::AccessError),
    #[error("the replay service refused a frame of this process's own actor: {0}")]
    Refused(glidepath_proto::wire::Rejection),
    #[error("sending to the replay service")]
    Transport(#[from] glidepath_proto::transport::TransportError),
}

/// Checks shared by the algorithms' `validate` methods.
pub(crate) mod check {
    use super::ConfigError;

    pub fn positive(key: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 { Ok(()) } else { Err(ConfigError::new(key, format!("must be a positive number, got {v}"))) }
    }

    pub fn non_negative(key: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(ConfigError::new(key, format!("must be ≥ 0, got {v}"))) }
    }

    /// A discount factor: γ ∈ (0, 1].
    pub fn discount(key: &str, v: f64) -> Result<(), ConfigError> {
        if v > 0.0 && v <= 1.0 { Ok(()) } else { Err(ConfigError::new(key, format!("must be in (0, 1], got {v}"))) }
    }

    /// λ-like factors and rates: [0, 1].
    pub fn unit(key: &str, v: f64) -> Result<(), ConfigError> {
        if (0.0..=1.0).contains(&v) { Ok(()) } else { Err(ConfigError::new(key, format!("must be in [0, 1], got {v}"))) }
    }

    pub fn at_least_one(key: &str, v: usize) -> Result<(), ConfigError> {
        if v >= 1 { Ok(()) } else { Err(ConfigError::new(key, "must be at least 1")) }
    }

    /// A [`StepSchedule`](crate::schedule::StepSchedule): steps rising from above 0, each
    /// value passing `value`.
    pub fn step_schedule(key: &str, points: &[(u64, f64)], value: fn(&str, f64) -> Result<(), ConfigError>) -> Result<(), ConfigError> {
        let mut last_step = 0;
        for (i, &(step, v)) in points.iter().enumerate() {
            if step <= last_step {
                return Err(ConfigError::new(key, format!("point {i} is at step {step}: the steps must rise from above 0")));
            }
            value(key, v)?;
            last_step = step;
        }
        Ok(())
    }

    pub fn widths(key: &str, v: &[usize]) -> Result<(), ConfigError> {
        if v.iter().all(|w| *w > 0) { Ok(()) } else { Err(ConfigError::new(key, format!("layer widths must be positive, got {v:?}"))) }
    }
}

/// Parse a TOML configuration, refusing unknown keys (the config structs deny them) and
/// reporting the offending key and line.
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| {
        let msg = e.message().to_string();
        // toml names unknown keys in its message ("unknown field `lr`, expected one of …").
        let key = msg.split('`').nth(1).unwrap_or("<document>").to_string();
        ConfigError::new(key, msg)
    })
}
