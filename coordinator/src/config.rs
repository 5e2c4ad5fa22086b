//! The run configuration (`run.toml`): everything a job's processes need, validated
//! before anything starts. Unknown keys are refused by name (serde's
//! `deny_unknown_fields` on every table); [`RunConfig::glide_default`] is the embedded
//! job `coordinator up` runs without a file. deploy/run-config.md documents every key.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glidepath_actor::env::f16::{HeadingAltitudeConfig, HeadingAltitudeEnv};
use glidepath_actor::env::pitch::{PitchConfig, PitchEnv};
use glidepath_actor::env::ship_deck::{ShipDeckConfig, ShipDeckEnv};
use glidepath_actor::env::{CartPole, Env, EnvError, GlideConfig, GlideEnv, Pendulum, Space, Tunable};
use glidepath_actor::pilot::env::{ApproachDynamics, ApproachEnv, ApproachSettings};
use glidepath_actor::pilot::kinematic::KinematicModel;
use glidepath_actor::pilot::mdp::{EmpiricalMdp, MdpConfig, MdpError};
use glidepath_learner::adversarial::{AdversarialConfig, Adversary, AirlReward};
use glidepath_learner::demonstrations::{DemoSource, Demonstrations};
use glidepath_learner::ppo::PpoConfig;
use glidepath_learner::recurrent_ppo::RecurrentPpoConfig;
use glidepath_learner::td3::Td3Config;
use glidepath_proto::transport::TransportConfig;
use glidepath_proto::transport::iceoryx2::Iceoryx2Config;
use glidepath_proto::transport::zenoh::ZenohConfig;
use serde::{Deserialize, Serialize};

use crate::curriculum::{Curriculum, CurriculumError};

#[derive(Debug, thiserror::Error)]
pub enum RunConfigError {
    #[error("cannot read the run configuration {path}")]
    Read { path: String, source: std::io::Error },
    #[error("run configuration {path}: {message}")]
    Parse { path: String, message: String },
    #[error("run configuration: `{key}` {reason}")]
    Invalid { key: String, reason: String },
    #[error("run configuration: {0}")]
    Curriculum(#[from] CurriculumError),
}

fn invalid(key: &str, reason: impl Into<String>) -> RunConfigError {
    RunConfigError::Invalid { key: key.to_owned(), reason: reason.into() }
}

/// Every curriculum phase's settings applied both ways an actor may hold them — over the
/// environment's own (an actor that joins in that phase) and over what the phases before
/// left (one that went through them) — each through `apply`, whose error names the phase.
fn check_phase_settings<S: Clone>(base: &S, c: &Curriculum, mut apply: impl FnMut(&S, &BTreeMap<String, f64>) -> Result<S, EnvError>) -> Result<(), RunConfigError> {
    let mut accumulated = base.clone();
    for (i, p) in c.phases.iter().enumerate() {
        let named = |e: EnvError| invalid(&format!("curriculum.phases[{i}] (\"{}\")", p.name), e.to_string());
        apply(base, &p.settings).map_err(named)?;
        accumulated = apply(&accumulated, &p.settings).map_err(named)?;
    }
    Ok(())
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    pub job: JobConfig,
    #[serde(default)]
    pub grpc: GrpcConfig,
    #[serde(default = "default_transport")]
    pub transport: TransportConfig,
    #[serde(default)]
    pub actors: ActorsConfig,
    pub env: EnvSpec,
    pub algorithm: AlgorithmSpec,
    /// A preset name or phases; none runs the environment's settings unchanged.
    #[serde(default)]
    pub curriculum: Option<CurriculumSpec>,
    #[serde(default)]
    pub checkpoints: CheckpointsConfig,
    /// Separate deterministic evaluation episodes that score checkpoints (Stable-Baselines3's
    /// `EvalCallback`); without it, versions are scored on training episodes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evaluation: Option<EvaluationConfig>,
}

/// `[evaluation]`: every `every_steps` environment steps the coordinator flies the latest
/// stored policy, deterministically, on `episodes` episodes from fixed starts (episode `k`
/// reset with seed `seed + k`) at the curriculum's final settings, while training goes on.
/// That score ranks the versions (the best is kept), and `job.success_target` applies to
/// its success rate instead of the training episodes'.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvaluationConfig {
    /// SB3's `eval_freq`, in environment steps of all actors together.
    pub every_steps: u64,
    /// SB3's `n_eval_episodes`.
    pub episodes: usize,
    /// The first start's seed. Away from `coordinator eval`'s starts (1,000,000 on): the
    /// starts that pick the best version are not the ones that report it.
    pub seed: u64,
    /// Environment settings (name → value) applied over the curriculum's final ones: the
    /// held-out conditions (SB3's separate `eval_env`), e.g. a moving deck in a sea state
    /// the job trained without.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub settings: BTreeMap<String, f64>,
}

impl Default for EvaluationConfig {
    fn default() -> Self {
        Self { every_steps: 100_000, episodes: 50, seed: 2_000_000, settings: BTreeMap::new() }
    }
}

/// Same-host jobs default to shared memory.
fn default_transport() -> TransportConfig {
    TransportConfig::Iceoryx2(Iceoryx2Config::default())
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobConfig {
    /// Names the job: its default run directory and, with `instance`, its transport keys.
    pub name: String,
    /// A random id `coordinator up` gives every job it starts (and keeps in run.toml for
    /// `--resume`): two jobs of one name on one host or zenoh network — two seeds of one
    /// preset — never see each other's frames.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instance: Option<String>,
    #[serde(default)]
    pub seed: u64,
    /// Environment steps (all actors together) after which the job ends.
    pub total_steps: u64,
    /// End early when the success rate over the last `success_window` episodes of the
    /// curriculum's last phase reaches this.
    #[serde(default)]
    pub success_target: Option<f64>,
    #[serde(default = "default_success_window")]
    pub success_window: usize,
    /// End early when the mean return of the last `return_window` episodes of the
    /// curriculum's last phase reaches this (paper 003 Table 4: −50 over five).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub return_target: Option<f64>,
    #[serde(default = "default_return_window")]
    pub return_window: usize,
}

fn default_success_window() -> usize {
    100
}

fn default_return_window() -> usize {
    5
}

impl JobConfig {
    /// What names this job's services on the transport.
    pub fn transport_key(&self) -> String {
        match &self.instance {
            Some(instance) => format!("{}-{instance}", self.name),
            None => self.name.clone(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GrpcConfig {
    /// Where the coordinator serves Checkpoints and Coordinator (127.0.0.1: this host
    /// only; bind a routable address to let actors on other hosts join).
    pub coordinator: String,
    /// Where the replay process serves the learner: a loopback address (the learner runs
    /// on the coordinator's host).
    pub replay: String,
    /// A file holding the job token every gRPC call must carry (the environment variable
    /// `GLIDEPATH_TOKEN` takes precedence); required when `coordinator` is not a loopback
    /// address (`crate::auth`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub token_file: Option<PathBuf>,
    /// Serve the coordinator's gRPC over TLS (deploy/tls.md); absent: plain HTTP/2.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tls: Option<TlsConfig>,
}

impl Default for GrpcConfig {
    fn default() -> Self {
        Self { coordinator: "127.0.0.1:50051".into(), replay: "127.0.0.1:50052".into(), token_file: None, tls: None }
    }
}

/// TLS for the coordinator's gRPC. Paths are resolved beside the run configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsConfig {
    /// The coordinator's certificate (chain), PEM.
    pub cert_file: PathBuf,
    /// Its private key, PEM.
    pub key_file: PathBuf,
    /// The certificate authority the job's own learner and actors verify it against.
    pub ca_file: PathBuf,
    /// The name the certificate carries (a DNS name or an IP address in its
    /// subjectAltName) that local clients check.
    #[serde(default = "TlsConfig::default_server_name")]
    pub server_name: String,
}

impl TlsConfig {
    fn default_server_name() -> String {
        "localhost".into()
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActorsConfig {
    /// Actor processes `coordinator up` starts on this host: absent, one per core; 0,
    /// none (every actor joins from another host with `actor --coordinator URL`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub count: Option<usize>,
    /// Environments each actor steps as one vector.
    pub envs_per_actor: usize,
    /// Transitions per frame sent to the replay service.
    pub batch_len: usize,
}

impl Default for ActorsConfig {
    fn default() -> Self {
        Self { count: None, envs_per_actor: 4, batch_len: 256 }
    }
}

impl ActorsConfig {
    /// Actor processes `coordinator up` starts.
    pub fn processes(&self) -> usize {
        self.count.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
    }
}

/// How off-policy actors are paced to the learner (`RunConfig::pacing`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Pacing {
    /// Actors step freely.
    #[default]
    Unpaced,
    /// Each actor takes this many steps per policy version.
    PerActor(u64),
    /// The actors alive share this many steps per policy version.
    Shared(u64),
}

impl Pacing {
    /// Steps per policy version for each of `actors` actors (`None`: unpaced).
    pub fn per_actor(self, actors: usize) -> Option<u64> {
        match self {
            Pacing::Unpaced => None,
            Pacing::PerActor(n) => Some(n),
            Pacing::Shared(n) => Some(n.div_ceil(actors.max(1) as u64).max(1)),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum EnvSpec {
    /// Paper 004's engines-off glide environments.
    Glide {
        #[serde(default)]
        glide: GlideConfig,
    },
    /// Gymnasium's Pendulum-v1 (a fast reference task for checks of the service).
    Pendulum,
    /// Gymnasium's CartPole-v1 (discrete actions: the reference task of PPO jobs).
    #[serde(rename = "cartpole")]
    CartPole,
    /// CartPole-v1 observing only position and angle (rl-zoo's CartPoleNoVel-v1): the
    /// reference task of recurrent-PPO jobs.
    #[serde(rename = "cartpole_no_velocity")]
    CartPoleNoVelocity,
    /// Paper 003 §4.1: the F-16 from 30,000 ft to heading 0° and 27,000 ft in 30 s.
    #[serde(rename = "f16_heading_altitude")]
    F16HeadingAltitude {
        #[serde(default)]
        task: HeadingAltitudeConfig,
    },
    /// Paper 001: the CALC transport's pitch from its 7.68° trim to 5° in turbulence,
    /// elevator only; the observation a subset of Table 1.
    #[serde(rename = "transport_pitch")]
    TransportPitch {
        #[serde(default)]
        task: PitchConfig,
    },
    /// Paper 002: land a multirotor on a ship's deck (Table 1's actions or the
    /// continuous variant; §4.2.5's reward).
    #[serde(rename = "ship_deck")]
    ShipDeck {
        #[serde(default)]
        task: ShipDeckConfig,
    },
    /// PILOT (paper 000): the empirical approach MDP of an imported data set,
    /// reward-free (AIRL supplies the reward).
    Approach {
        /// `dataset.json` as `coordinator pilot import` writes it; a relative path is
        /// relative to the configuration file. The MDP is saved beside it (`mdp.json`)
        /// and rebuilt when the data set or `mdp` change.
        dataset: PathBuf,
        #[serde(default)]
        mdp: MdpConfig,
        /// Settings of the first episodes (the curriculum changes them by name).
        #[serde(default)]
        settings: ApproachSettings,
        /// Time limit of an episode, s (one step per second).
        #[serde(default = "default_approach_max_steps")]
        max_steps: usize,
        /// `empirical` (the MDP's observed transitions, paper 000) or `kinematic` (a
        /// point-mass model with the data's rates; the MDP judges the steps).
        #[serde(default)]
        dynamics: ApproachDynamics,
    },
}

/// Ten minutes: twice what a 15 NM approach takes at 180 kt.
fn default_approach_max_steps() -> usize {
    600
}

impl EnvSpec {
    /// Where a PILOT job's MDP is saved: beside its data set.
    pub fn mdp_file(dataset: &Path) -> PathBuf {
        dataset.with_file_name("mdp.json")
    }
}

/// What is done with a job's environments, whatever their type. [`EnvSpec::with_envs`]
/// is the one place a run configuration becomes environments: the actor process, the
/// evaluator and the spaces all go through it.
pub trait WithEnvs {
    type Output;
    fn with<E: Tunable + 'static>(self, envs: Vec<E>) -> Self::Output;
}

#[derive(Debug, thiserror::Error)]
pub enum EnvBuildError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error("env.dataset: the PILOT data set {path}")]
    Mdp { path: PathBuf, source: MdpError },
}

impl EnvSpec {
    /// `n` environments of this kind, handed to `f`.
    pub fn with_envs<F: WithEnvs>(&self, n: usize, f: F) -> Result<F::Output, EnvBuildError> {
        Ok(match self {
            EnvSpec::Glide { glide } => f.with((0..n).map(|_| GlideEnv::new(glide.clone())).collect::<Result<Vec<_>, _>>()?),
            EnvSpec::Pendulum => f.with((0..n).map(|_| Pendulum::new()).collect()),
            EnvSpec::CartPole => f.with((0..n).map(|_| CartPole::new()).collect()),
            EnvSpec::CartPoleNoVelocity => f.with((0..n).map(|_| CartPole::velocity_masked()).collect()),
            EnvSpec::F16HeadingAltitude { task } => f.with((0..n).map(|_| HeadingAltitudeEnv::new(task.clone())).collect::<Result<Vec<_>, _>>()?),
            EnvSpec::TransportPitch { task } => f.with((0..n).map(|_| PitchEnv::new(task.clone())).collect::<Result<Vec<_>, _>>()?),
            EnvSpec::ShipDeck { task } => f.with((0..n).map(|_| ShipDeckEnv::new(task.clone())).collect::<Result<Vec<_>, _>>()?),
            EnvSpec::Approach { dataset, mdp, settings, max_steps, dynamics } => {
                // `coordinator up` saved the MDP before anything started: this reads it
                // (an actor on another host with a copy of the data set builds the same).
                let (mdp, _) = EmpiricalMdp::load_or_build(dataset, mdp, &EnvSpec::mdp_file(dataset)).map_err(|source| EnvBuildError::Mdp { path: dataset.clone(), source })?;
                let model = match dynamics {
                    ApproachDynamics::Empirical => None,
                    ApproachDynamics::Kinematic => Some(std::sync::Arc::new(
                        KinematicModel::from_steps(&mdp.steps, mdp.grid.width[glidepath_actor::pilot::features::index::H], mdp.success_nm).map_err(|e| EnvError::InvalidSetting { field: "dynamics".into(), reason: e.to_string() })?,
                    )),
                };
                let mdp = std::sync::Arc::new(mdp);
                let env = |_| {
                    let e = ApproachEnv::new(mdp.clone(), settings.clone(), *max_steps)?;
                    Ok::<_, EnvError>(match &model {
                        Some(m) => e.with_kinematic_dynamics(m.clone()),
                        None => e,
                    })
                };
                f.with((0..n).map(env).collect::<Result<Vec<_>, _>>()?)
            }
        })
    }

    /// The job's observation and action spaces, from one environment of its kind (without
    /// building a PILOT MDP: its spaces are fixed).
    pub fn spaces(&self) -> Result<(Space, Space), EnvError> {
        fn of(e: &impl Env) -> (Space, Space) {
            (e.observation_space().clone(), e.action_space().clone())
        }
        Ok(match self {
            EnvSpec::Glide { glide } => of(&GlideEnv::new(glide.clone())?),
            EnvSpec::Pendulum => of(&Pendulum::new()),
            EnvSpec::CartPole => of(&CartPole::new()),
            EnvSpec::CartPoleNoVelocity => of(&CartPole::velocity_masked()),
            EnvSpec::F16HeadingAltitude { task } => of(&HeadingAltitudeEnv::new(task.clone())?),
            EnvSpec::TransportPitch { task } => of(&PitchEnv::new(task.clone())?),
            EnvSpec::ShipDeck { task } => of(&ShipDeckEnv::new(task.clone())?),
            EnvSpec::Approach { .. } => ApproachEnv::spaces(),
        })
    }

    pub fn name(&self) -> &'static str {
        match self {
            EnvSpec::Glide { .. } => "glide",
            EnvSpec::Pendulum => "pendulum",
            EnvSpec::CartPole => "cartpole",
            EnvSpec::CartPoleNoVelocity => "cartpole_no_velocity",
            EnvSpec::F16HeadingAltitude { .. } => "f16_heading_altitude",
            EnvSpec::TransportPitch { .. } => "transport_pitch",
            EnvSpec::ShipDeck { .. } => "ship_deck",
            EnvSpec::Approach { .. } => "approach",
        }
    }

    /// What demonstrations recorded on this environment say of their source.
    pub fn demo_source(&self) -> DemoSource {
        let observations = match self {
            EnvSpec::TransportPitch { task } => task.observation_names(),
            _ => vec![],
        };
        DemoSource { env: self.name().to_string(), observations }
    }

    /// Why `demos` cannot train a job on this environment: a partial recording, or one
    /// made on another environment or observation. Demonstrations that do not name their
    /// source are judged by their sizes alone (where they are used).
    pub fn refuses(&self, demos: &Demonstrations) -> Option<String> {
        if demos.partial {
            return Some("it is a partial recording (it stopped before its last episode ended); record the demonstrations again or leave it out".into());
        }
        let job = self.demo_source();
        match &demos.source {
            Some(found) if *found != job => Some(format!("it was recorded on {found}, the job flies {job}")),
            _ => None,
        }
    }

    pub fn setting_names(&self) -> &'static [&'static str] {
        match self {
            EnvSpec::Glide { .. } => GlideEnv::SETTINGS,
            EnvSpec::Pendulum => Pendulum::SETTINGS,
            EnvSpec::CartPole | EnvSpec::CartPoleNoVelocity => CartPole::SETTINGS,
            EnvSpec::F16HeadingAltitude { .. } => HeadingAltitudeEnv::SETTINGS,
            EnvSpec::TransportPitch { .. } => PitchEnv::SETTINGS,
            EnvSpec::ShipDeck { .. } => ShipDeckEnv::SETTINGS,
            EnvSpec::Approach { .. } => ApproachEnv::SETTINGS,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum AlgorithmSpec {
    /// TD3 / DDPG through the replay service.
    Td3 {
        /// Hyper-parameters start from this preset: `paper_004` (RLlib's settings in
        /// paper 004, Appendix 1), `pendulum` (rl-baselines3-zoo) or `sb3` (SB3 defaults).
        #[serde(default)]
        preset: Td3Preset,
        /// Hyper-parameters changed from the preset, by `Td3Config` field name.
        #[serde(default)]
        set: toml::Table,
        /// Publish a new policy every this many gradient steps.
        #[serde(default = "default_publish_every")]
        publish_every: u64,
        /// Each actor takes at most this many steps per policy version after its warm-up,
        /// so actors cannot outrun the learner's replay ratio; 0 runs actors free. Left
        /// out, it is what keeps the configured replay ratio with this many actors
        /// ([`RunConfig::steps_per_version`]).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        steps_per_version: Option<u64>,
    },
    /// PPO through the replay service's on-policy queue.
    Ppo {
        /// Hyper-parameters start from this preset: `cartpole` (rl-baselines3-zoo's
        /// CartPole-v1) or `sb3` (SB3 defaults).
        #[serde(default)]
        preset: PpoPreset,
        /// Hyper-parameters changed from the preset, by `PpoConfig` field name. `n_envs`
        /// is the environments one update trains on; left out, it is every local actor's
        /// environments (`actors.envs_per_actor` × actor processes).
        #[serde(default)]
        set: toml::Table,
        /// Rollouts of policies more than this many versions older than the learner's are
        /// dropped as stale; 0 is synchronous PPO.
        #[serde(default)]
        max_policy_lag: u64,
        /// Rollout batches the replay service queues at most (the oldest is dropped).
        #[serde(default = "default_max_queued")]
        max_queued: usize,
        /// GAIL / AIRL: a discriminator trained on expert demonstrations makes the reward
        /// PPO trains on; the environment's reward is only reported.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        imitation: Option<ImitationSpec>,
        /// Train on the reward an earlier GAIL / AIRL job learned, frozen.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        learned_reward: Option<LearnedRewardSpec>,
    },
    /// Recurrent PPO (LSTM policies) through the replay service's on-policy queue,
    /// synchronously: the learner rebuilds each rollout's LSTM states with the model the
    /// actors collected it with.
    RecurrentPpo {
        /// Hyper-parameters start from this preset: `cartpole_no_velocity` (rl-zoo's
        /// CartPoleNoVel-v1), `paper_000` (Table 3, R-PPO column) or `sb3` (sb3-contrib's
        /// RecurrentPPO defaults).
        #[serde(default)]
        preset: RecurrentPpoPreset,
        /// Hyper-parameters changed from the preset: `lstm_hidden_size`, `bptt_len`, or
        /// any `PpoConfig` field name. `n_envs` is derived as for PPO.
        #[serde(default)]
        set: toml::Table,
        /// Rollout batches the replay service queues at most (the oldest is dropped).
        #[serde(default = "default_max_queued")]
        max_queued: usize,
        /// Train on the reward an earlier GAIL / AIRL job learned, frozen (paper 000's
        /// R-PPO stage).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        learned_reward: Option<LearnedRewardSpec>,
        /// Clone expert demonstrations before the first update (a fresh job only).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        behaviour_cloning: Option<BehaviourCloningSpec>,
    },
}

/// `[algorithm] preset` of a TD3 job: where its hyper-parameters start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Td3Preset {
    #[default]
    #[serde(rename = "paper_004")]
    Paper004,
    #[serde(rename = "pendulum")]
    Pendulum,
    #[serde(rename = "sb3")]
    Sb3,
    #[serde(rename = "paper_003")]
    Paper003,
}

impl Td3Preset {
    pub fn config(self) -> Td3Config {
        match self {
            Td3Preset::Paper004 => Td3Config::paper_004(),
            Td3Preset::Paper003 => Td3Config::paper_003(),
            Td3Preset::Pendulum => Td3Config::pendulum(),
            Td3Preset::Sb3 => Td3Config::default(),
        }
    }
}

/// `[algorithm] preset` of a PPO job.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PpoPreset {
    #[default]
    Cartpole,
    Sb3,
}

impl PpoPreset {
    pub fn config(self) -> PpoConfig {
        match self {
            PpoPreset::Cartpole => PpoConfig::cartpole(),
            PpoPreset::Sb3 => PpoConfig::default(),
        }
    }
}

/// `[algorithm] preset` of a recurrent-PPO job.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum RecurrentPpoPreset {
    #[default]
    #[serde(rename = "cartpole_no_velocity")]
    CartpoleNoVelocity,
    #[serde(rename = "paper_000")]
    Paper000,
    #[serde(rename = "sb3")]
    Sb3,
}

impl RecurrentPpoPreset {
    pub fn config(self) -> RecurrentPpoConfig {
        match self {
            RecurrentPpoPreset::CartpoleNoVelocity => RecurrentPpoConfig::cartpole_no_velocity(),
            RecurrentPpoPreset::Paper000 => RecurrentPpoConfig::paper_000(),
            RecurrentPpoPreset::Sb3 => RecurrentPpoConfig::default(),
        }
    }
}

/// `[algorithm.imitation] adversary`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AdversaryName {
    Gail,
    Airl,
    AirlStateOnly,
}

impl AdversaryName {
    pub fn adversary(self) -> Adversary {
        match self {
            AdversaryName::Gail => Adversary::Gail,
            AdversaryName::Airl => Adversary::Airl { state_only: false },
            AdversaryName::AirlStateOnly => Adversary::Airl { state_only: true },
        }
    }
}

/// `[algorithm.imitation] preset`: where the discriminator's settings start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ImitationPreset {
    #[default]
    #[serde(rename = "cartpole")]
    Cartpole,
    #[serde(rename = "paper_000")]
    Paper000,
    #[serde(rename = "paper_001")]
    Paper001,
    #[serde(rename = "pendulum")]
    Pendulum,
}

impl ImitationPreset {
    pub fn config(self, adversary: Adversary) -> AdversarialConfig {
        match self {
            ImitationPreset::Cartpole => AdversarialConfig::cartpole(adversary),
            ImitationPreset::Paper000 => AdversarialConfig { adversary, ..AdversarialConfig::paper_000_airl() },
            ImitationPreset::Paper001 => AdversarialConfig::paper_001(adversary),
            ImitationPreset::Pendulum => AdversarialConfig::pendulum(adversary),
        }
    }
}

/// `[algorithm.behaviour_cloning]`: the policy starts as a clone of the experts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BehaviourCloningSpec {
    /// Expert demonstrations (MCAP, as `Demonstrations::save` writes them); a relative path
    /// is relative to the configuration file.
    pub demonstrations: PathBuf,
    /// Passes over the demonstrations.
    pub epochs: usize,
    /// Train every piece of a demonstrated episode from a cleared LSTM state too, as an
    /// environment that starts episodes anywhere along the demonstrations needs.
    #[serde(default)]
    pub from_cleared_states: bool,
    /// Weight of the same cloning loss kept beside PPO's in every update after it
    /// (`Ppo::keep_behaviour_cloning`); 0: cloning before training only.
    #[serde(default)]
    pub keep_coef: f32,
}

/// `[algorithm.learned_reward]`: the reward network a GAIL / AIRL job saved, applied to
/// every rollout in place of the environment's reward, never trained further.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnedRewardSpec {
    /// The file a GAIL / AIRL job writes, `RUN_DIR/reward.safetensors`; a relative path is
    /// relative to the configuration file.
    pub file: PathBuf,
    /// AIRL: `logit_ratio` (f − log π), `survival_bonus` (softplus(f − log π), positive,
    /// for episodes that end early) or `shaped` (f alone). Left out: the form the AIRL job
    /// trained with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub form: Option<AirlReward>,
    /// AIRL: whether the reward takes the −log π(a|s) of the policy being trained, as the
    /// AIRL generator's did (maximum-entropy RL, under which f is the recovered reward).
    /// Off by default: on LFPG it kept the R-PPO policy stochastic enough that the
    /// curriculum never left its first phase, and it did not stop the one-action collapse
    /// (BENCHMARKS "The frozen reward with the policy's entropy").
    #[serde(default)]
    pub policy_entropy: bool,
}

/// `[algorithm.imitation]` of a PPO job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImitationSpec {
    /// `gail`, `airl` or `airl_state_only` (AIRL with g(s), the disentangled reward).
    pub adversary: AdversaryName,
    /// Discriminator settings start from this preset: `cartpole`, `paper_000` (Table 3),
    /// `paper_001` (Table 2) or `pendulum`. The generator is `[algorithm]`'s PPO.
    #[serde(default)]
    pub preset: ImitationPreset,
    /// Discriminator settings changed from the preset, by `AdversarialConfig` field name.
    #[serde(default)]
    pub set: toml::Table,
    /// Expert demonstrations (MCAP, as `Demonstrations::save` writes them); a relative
    /// path is relative to the configuration file. The replay process loads them.
    pub demonstrations: PathBuf,
}

fn default_max_queued() -> usize {
    64
}

fn default_publish_every() -> u64 {
    100
}

/// A preset's hyper-parameters with `set` on top, by field name (unknown names refused).
/// `key` names the `set` table in errors.
fn with_overrides<C: Serialize + serde::de::DeserializeOwned>(base: &C, set: &toml::Table, key: &str, what: &str) -> Result<C, RunConfigError> {
    let mut table = toml::Table::try_from(base).map_err(|e| invalid("algorithm", e.to_string()))?;
    for (k, v) in set {
        // A field the preset leaves unset (`None`) is absent from its table: whether
        // the name exists is for the config type (every one refuses unknown fields) to say.
        let mut probe = table.clone();
        probe.insert(k.clone(), v.clone());
        if let Err(e) = probe.try_into::<C>() {
            if e.message().starts_with("unknown field") {
                return Err(invalid(&format!("{key}.{k}"), format!("is not a {what} hyper-parameter")));
            }
        }
        table.insert(k.clone(), v.clone());
    }
    table.try_into().map_err(|e: toml::de::Error| invalid(key, e.message().to_owned()))
}

impl AlgorithmSpec {
    pub fn name(&self) -> &'static str {
        match self {
            AlgorithmSpec::Td3 { .. } => "td3",
            AlgorithmSpec::Ppo { imitation: None, .. } => "ppo",
            AlgorithmSpec::Ppo { imitation: Some(i), .. } if i.adversary == AdversaryName::Gail => "gail",
            AlgorithmSpec::Ppo { imitation: Some(_), .. } => "airl",
            AlgorithmSpec::RecurrentPpo { .. } => "recurrent_ppo",
        }
    }

    /// The TD3 hyper-parameters: preset, then `set` on top (unknown names refused).
    pub fn td3(&self) -> Result<Td3Config, RunConfigError> {
        let AlgorithmSpec::Td3 { preset, set, .. } = self else {
            return Err(invalid("algorithm.kind", format!("is `{}`, not td3", self.name())));
        };
        let config: Td3Config = with_overrides(&preset.config(), set, "algorithm.set", "TD3")?;
        config.validate().map_err(|e| invalid(&format!("algorithm.set.{}", e.key), e.reason))?;
        Ok(config)
    }
}

/// `preset = "paper_004"`, or `phases = [...]` (and optionally `window`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurriculumSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phases: Option<Vec<crate::curriculum::Phase>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<usize>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CheckpointsConfig {
    /// Newest versions kept on disk (the best by evaluation is kept as well).
    pub keep_last: usize,
    /// How often the learner saves what a restarted learner continues from — TD3/DDPG's
    /// whole training state, a GAIL / AIRL job's reward network — and at its stop, s.
    /// A learner killed between saves repeats at most this much training.
    pub learner_state_every_s: f64,
    /// What ranks the versions for "the best": see `CheckpointScore`.
    pub score: CheckpointScore,
}

impl Default for CheckpointsConfig {
    fn default() -> Self {
        Self { keep_last: 5, learner_state_every_s: 10.0, score: CheckpointScore::MeanReturn }
    }
}

/// How a policy version is scored from the final curriculum phase's training episodes
/// acted with it (the checkpoint store keeps the best beside the last K).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CheckpointScore {
    /// Mean return of the latest final-phase episodes.
    #[default]
    MeanReturn,
    /// Share of successes (glide: at-target) over the job's success window. For rewards
    /// whose return depends on where an episode starts as much as on how it ends — the
    /// potential-shaped glide reward sums to per_km · d_0 — the return ranks start
    /// distances, not policies (BENCHMARKS.md, "Glide PPO at one decision per second").
    SuccessRate,
}

/// The job `coordinator up` runs without a configuration file.
pub const GLIDE_DEFAULT: &str = include_str!("../default-run.toml");

impl RunConfig {
    pub fn glide_default() -> Result<Self, RunConfigError> {
        Self::parse(GLIDE_DEFAULT, "<embedded default>")
    }

    pub fn load(path: &Path) -> Result<Self, RunConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| RunConfigError::Read { path: path.display().to_string(), source })?;
        let mut config = Self::parse(&text, &path.display().to_string())?;
        // Absolute, so that run.toml (written into the run directory) and the processes
        // that read it find the same file.
        let beside = |p: &mut PathBuf| {
            if p.is_relative() {
                let joined = path.parent().unwrap_or(Path::new(".")).join(&*p);
                *p = std::path::absolute(&joined).unwrap_or(joined);
            }
        };
        if let AlgorithmSpec::Ppo { imitation: Some(i), .. } = &mut config.algorithm {
            beside(&mut i.demonstrations);
        }
        if let AlgorithmSpec::Ppo { learned_reward: Some(r), .. } | AlgorithmSpec::RecurrentPpo { learned_reward: Some(r), .. } = &mut config.algorithm {
            beside(&mut r.file);
        }
        if let AlgorithmSpec::RecurrentPpo { behaviour_cloning: Some(b), .. } = &mut config.algorithm {
            beside(&mut b.demonstrations);
        }
        if let EnvSpec::Approach { dataset, .. } = &mut config.env {
            beside(dataset);
        }
        if let Some(f) = &mut config.grpc.token_file {
            beside(f);
        }
        if let Some(t) = &mut config.grpc.tls {
            for f in [&mut t.cert_file, &mut t.key_file, &mut t.ca_file] {
                beside(f);
            }
        }
        if let TransportConfig::Zenoh(ZenohConfig { config_file: Some(f), .. }) = &mut config.transport {
            beside(f);
        }
        Ok(config)
    }

    /// The URL the job's own processes reach the coordinator at (`https` with TLS).
    pub fn coordinator_url(&self) -> String {
        format!("{}://{}", if self.grpc.tls.is_some() { "https" } else { "http" }, self.grpc.coordinator)
    }

    /// Parse and validate; `origin` names the text in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, RunConfigError> {
        let config: Self = toml::from_str(text).map_err(|e| RunConfigError::Parse { path: origin.to_owned(), message: e.to_string() })?;
        config.validate()?;
        Ok(config)
    }

    pub fn to_toml(&self) -> Result<String, RunConfigError> {
        toml::to_string(self).map_err(|e| invalid("(whole file)", e.to_string()))
    }

    /// The curriculum, presets resolved; `None` when the job has none.
    pub fn curriculum(&self) -> Result<Option<Curriculum>, RunConfigError> {
        let Some(spec) = &self.curriculum else { return Ok(None) };
        let mut c = match (&spec.preset, &spec.phases) {
            (Some(p), None) => Curriculum::preset(p)?,
            (None, Some(phases)) => Curriculum { phases: phases.clone(), window: 100 },
            _ => return Err(invalid("curriculum", "needs exactly one of `preset` and `phases`")),
        };
        if let Some(w) = spec.window {
            c.window = w;
        }
        Ok(Some(c))
    }

    /// The PPO hyper-parameters: preset, then `set` on top, with `n_envs` the
    /// environments of every local actor unless `set` names it.
    pub fn ppo(&self) -> Result<PpoConfig, RunConfigError> {
        let AlgorithmSpec::Ppo { preset, set, .. } = &self.algorithm else {
            return Err(invalid("algorithm.kind", format!("is `{}`, not ppo", self.algorithm.name())));
        };
        let mut base = preset.config();
        base.n_envs = self.actors.envs_per_actor * self.actors.processes().max(1);
        let config: PpoConfig = with_overrides(&base, set, "algorithm.set", "PPO")?;
        config.validate().map_err(|e| invalid(&format!("algorithm.set.{}", e.key), e.reason))?;
        Ok(config)
    }

    /// The recurrent-PPO hyper-parameters: preset, then `set` on top (the LSTM's keys
    /// and PPO's), with `n_envs` derived as for PPO.
    pub fn recurrent_ppo(&self) -> Result<RecurrentPpoConfig, RunConfigError> {
        let AlgorithmSpec::RecurrentPpo { preset, set, .. } = &self.algorithm else {
            return Err(invalid("algorithm.kind", format!("is `{}`, not recurrent_ppo", self.algorithm.name())));
        };
        let mut base = preset.config();
        base.ppo.n_envs = self.actors.envs_per_actor * self.actors.processes().max(1);
        let (mut lstm, mut ppo) = (toml::Table::new(), toml::Table::new());
        for (k, v) in set {
            let table = if k == "lstm_hidden_size" || k == "bptt_len" { &mut lstm } else { &mut ppo };
            table.insert(k.clone(), v.clone());
        }
        let with_lstm: RecurrentPpoConfig = with_overrides(&base, &lstm, "algorithm.set", "recurrent PPO")?;
        let config = RecurrentPpoConfig { ppo: with_overrides(&base.ppo, &ppo, "algorithm.set", "recurrent PPO")?, ..with_lstm };
        config.validate().map_err(|e| invalid(&format!("algorithm.set.{}", e.key.trim_start_matches("ppo.")), e.reason))?;
        Ok(config)
    }

    /// The PPO settings an on-policy actor collects with (PPO's, or recurrent PPO's).
    pub fn on_policy_ppo(&self) -> Result<PpoConfig, RunConfigError> {
        match &self.algorithm {
            AlgorithmSpec::RecurrentPpo { .. } => Ok(self.recurrent_ppo()?.ppo),
            _ => self.ppo(),
        }
    }

    /// `[algorithm.behaviour_cloning]` of a recurrent-PPO job.
    pub fn behaviour_cloning(&self) -> Option<&BehaviourCloningSpec> {
        match &self.algorithm {
            AlgorithmSpec::RecurrentPpo { behaviour_cloning, .. } => behaviour_cloning.as_ref(),
            _ => None,
        }
    }

    /// `[algorithm.learned_reward]` of a PPO or recurrent-PPO job.
    pub fn learned_reward(&self) -> Option<&LearnedRewardSpec> {
        match &self.algorithm {
            AlgorithmSpec::Ppo { learned_reward, .. } | AlgorithmSpec::RecurrentPpo { learned_reward, .. } => learned_reward.as_ref(),
            AlgorithmSpec::Td3 { .. } => None,
        }
    }

    /// The GAIL / AIRL discriminator settings (with the job's PPO as the generator) and
    /// the demonstrations file; `None` for jobs without `[algorithm.imitation]`.
    pub fn imitation(&self) -> Result<Option<(AdversarialConfig, &Path)>, RunConfigError> {
        let AlgorithmSpec::Ppo { imitation: Some(spec), .. } = &self.algorithm else { return Ok(None) };
        let mut base = spec.preset.config(spec.adversary.adversary());
        if spec.set.contains_key("generator") || spec.set.contains_key("adversary") {
            return Err(invalid("algorithm.imitation.set", "sets the discriminator only: the generator is [algorithm]'s PPO, the adversary `adversary`"));
        }
        base.generator = self.ppo()?;
        let config: AdversarialConfig = with_overrides(&base, &spec.set, "algorithm.imitation.set", "discriminator")?;
        config.validate().map_err(|e| invalid(&format!("algorithm.imitation.set.{}", e.key), e.reason))?;
        Ok(Some((config, &spec.demonstrations)))
    }

    /// How TD3/DDPG actors are paced to the learner's versions: the configured steps per
    /// actor, or `publish_every` gradient steps' worth of transitions at the configured
    /// replay ratio shared among the actors alive.
    pub fn pacing(&self) -> Result<Pacing, RunConfigError> {
        let AlgorithmSpec::Td3 { publish_every, steps_per_version, .. } = &self.algorithm else { return Ok(Pacing::Unpaced) };
        Ok(match steps_per_version {
            Some(0) => Pacing::Unpaced,
            Some(n) => Pacing::PerActor(*n),
            None => {
                let td3 = self.algorithm.td3()?;
                let transitions_per_step = (td3.train_freq * td3.n_envs) as f64 / td3.gradient_steps as f64;
                Pacing::Shared((*publish_every as f64 * transitions_per_step).ceil().max(1.0) as u64)
            }
        })
    }

    /// Steps each actor may take per policy version before the coordinator says how many
    /// actors share the job (`None`: unpaced): as if the configured local actors were all
    /// (one when none run here).
    pub fn steps_per_version(&self) -> Result<Option<u64>, RunConfigError> {
        Ok(self.pacing()?.per_actor(self.actors.processes()))
    }

    /// Every phase's settings must be valid as actors will hold them: an actor refuses
    /// them only when the phase begins, too late for the job to start. An actor that
    /// joins in a phase applies that phase's settings over the environment's own; one that
    /// went through the phases before holds what they left (a setting a phase leaves out
    /// keeps its value): both are checked.
    fn validate_phase_settings(&self, c: &Curriculum) -> Result<(), RunConfigError> {
        match &self.env {
            EnvSpec::Glide { glide } => check_phase_settings(&glide.settings, c, |s, named| s.with_named(named)),
            EnvSpec::Approach { settings, .. } => check_phase_settings(settings, c, |s, named| s.with_named(named)),
            EnvSpec::ShipDeck { task } => check_phase_settings(&task.settings, c, |s, named| s.with_named(named, &task.ship)),
            _ => Ok(()),
        }
    }

    /// `[evaluation] settings`: names the environment knows, and values valid over the
    /// final phase's (where the environment checks its settings without being built).
    fn validate_evaluation_settings(&self, e: &EvaluationConfig) -> Result<(), RunConfigError> {
        if e.settings.is_empty() {
            return Ok(());
        }
        let known = self.env.setting_names();
        if let Some(k) = e.settings.keys().find(|k| !known.contains(&k.as_str())) {
            return Err(invalid(&format!("evaluation.settings.{k}"), format!("is not a setting of the {} environment (known: {})", self.env.name(), known.join(", "))));
        }
        let phases = self.curriculum()?.map(|c| c.phases).unwrap_or_default();
        let named = |r: Result<(), EnvError>| r.map_err(|err| invalid("evaluation.settings", err.to_string()));
        match &self.env {
            EnvSpec::ShipDeck { task } => named((|| {
                let mut s = task.settings.clone();
                for p in &phases {
                    s = s.with_named(&p.settings, &task.ship)?;
                }
                s.with_named(&e.settings, &task.ship).map(|_| ())
            })()),
            EnvSpec::Glide { glide } => named((|| {
                let mut s = glide.settings.clone();
                for p in &phases {
                    s = s.with_named(&p.settings)?;
                }
                s.with_named(&e.settings).map(|_| ())
            })()),
            _ => Ok(()),
        }
    }

    /// A PILOT job's settings, and every curriculum phase's as an actor would hold them
    /// ([`check_phase_settings`]), against the data set's MDP: a phase whose starts no recorded state satisfies (say,
    /// `near_start_nm` closer than the success distance) is refused before the job starts,
    /// not when the curriculum reaches it.
    pub fn check_approach_settings(&self, mdp: std::sync::Arc<EmpiricalMdp>) -> Result<(), RunConfigError> {
        let EnvSpec::Approach { settings, max_steps, .. } = &self.env else { return Ok(()) };
        let mut env = ApproachEnv::new(mdp, settings.clone(), *max_steps).map_err(|e| invalid("env.settings", e.to_string()))?;
        match self.curriculum()? {
            Some(c) => check_phase_settings(settings, &c, |s, named| {
                let phase = s.with_named(named)?;
                env.set_settings(phase.clone())?;
                Ok(phase)
            }),
            None => Ok(()),
        }
    }

    pub fn validate(&self) -> Result<(), RunConfigError> {
        let j = &self.job;
        if j.name.is_empty() || !j.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
            return Err(invalid("job.name", format!("`{}` must be non-empty letters, digits, '-' or '_' (it names transport keys)", j.name)));
        }
        if let Some(i) = &j.instance {
            if i.is_empty() || !i.chars().all(|c| c.is_ascii_alphanumeric()) {
                return Err(invalid("job.instance", format!("`{i}` must be non-empty letters and digits (coordinator up writes it)")));
            }
        }
        if j.total_steps == 0 {
            return Err(invalid("job.total_steps", "must be at least 1"));
        }
        if let Some(t) = j.success_target {
            if !(t > 0.0 && t <= 1.0) {
                return Err(invalid("job.success_target", format!("is a rate in (0, 1], got {t}")));
            }
        }
        if j.success_window == 0 {
            return Err(invalid("job.success_window", "must be at least 1 episode"));
        }
        if let Some(t) = j.return_target {
            if !t.is_finite() {
                return Err(invalid("job.return_target", format!("must be a finite return, got {t}")));
            }
        }
        if j.return_window == 0 {
            return Err(invalid("job.return_window", "must be at least 1 episode"));
        }
        for (key, addr) in [("grpc.coordinator", &self.grpc.coordinator), ("grpc.replay", &self.grpc.replay)] {
            let parsed = addr.parse::<std::net::SocketAddr>().map_err(|e| invalid(key, format!("`{addr}` is not an IP:port address ({e})")))?;
            if key == "grpc.replay" && !parsed.ip().is_loopback() {
                return Err(invalid(key, format!("`{addr}` is not a loopback address: the replay serves the learner on this host only")));
            }
        }
        if let Some(e) = &self.evaluation {
            if e.every_steps == 0 {
                return Err(invalid("evaluation.every_steps", "must be at least 1 environment step"));
            }
            if e.episodes == 0 {
                return Err(invalid("evaluation.episodes", "must be at least 1 episode"));
            }
        }
        if self.checkpoints.keep_last == 0 {
            return Err(invalid("checkpoints.keep_last", "must be at least 1"));
        }
        if !(self.checkpoints.learner_state_every_s.is_finite() && self.checkpoints.learner_state_every_s > 0.0) {
            return Err(invalid("checkpoints.learner_state_every_s", format!("must be a positive number of seconds, got {}", self.checkpoints.learner_state_every_s)));
        }
        if let Some(b) = self.behaviour_cloning()
            && !(b.keep_coef.is_finite() && b.keep_coef >= 0.0)
        {
            return Err(invalid("algorithm.behaviour_cloning.keep_coef", format!("is a weight of 0 or more, got {}", b.keep_coef)));
        }
        if self.actors.envs_per_actor == 0 {
            return Err(invalid("actors.envs_per_actor", "must be at least 1"));
        }
        if self.actors.batch_len == 0 {
            return Err(invalid("actors.batch_len", "must be at least 1"));
        }
        if let EnvSpec::Glide { glide } = &self.env {
            // Building it trims the aircraft: a setting it cannot fly (a glide speed below
            // the stall, say) is refused here, not by actors failing on every restart.
            GlideEnv::new(glide.clone()).map_err(|e| invalid("env.glide", e.to_string()))?;
        }
        if let EnvSpec::Approach { settings, max_steps, .. } = &self.env {
            settings.validate().map_err(|e| invalid("env.settings", e.to_string()))?;
            if *max_steps == 0 {
                return Err(invalid("env.max_steps", "must be at least 1"));
            }
        }
        match &self.algorithm {
            AlgorithmSpec::Td3 { publish_every, .. } => {
                self.algorithm.td3()?;
                if *publish_every == 0 {
                    return Err(invalid("algorithm.publish_every", "must be at least 1"));
                }
            }
            AlgorithmSpec::Ppo { max_queued, imitation, learned_reward, .. } => {
                self.ppo()?;
                self.imitation()?;
                if imitation.is_some() && learned_reward.is_some() {
                    return Err(invalid("algorithm.learned_reward", "a GAIL / AIRL job learns its reward; a frozen one is for a later stage"));
                }
                if *max_queued == 0 {
                    return Err(invalid("algorithm.max_queued", "must be at least 1"));
                }
            }
            AlgorithmSpec::RecurrentPpo { max_queued, .. } => {
                self.recurrent_ppo()?;
                if *max_queued == 0 {
                    return Err(invalid("algorithm.max_queued", "must be at least 1"));
                }
            }
        }
        if self.on_policy_ppo().is_ok_and(|p| p.mask_actions) && !matches!(self.env, EnvSpec::Approach { .. }) {
            return Err(invalid("algorithm.set.mask_actions", format!("the {} environment gives no action masks (the approach environment does)", self.env.name())));
        }
        if let Some(c) = self.curriculum()? {
            c.validate(self.env.setting_names())?;
            self.validate_phase_settings(&c)?;
        }
        // After the phases: the evaluation's settings apply over theirs.
        if let Some(e) = &self.evaluation {
            self.validate_evaluation_settings(e)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_default_is_the_landing_ppo_job() {
        let c = RunConfig::glide_default().expect("default parses");
        let EnvSpec::Glide { glide } = &c.env else { panic!("a glide job") };
        assert_eq!((glide.variant, glide.agent_hz, glide.heading_action), (glidepath_actor::env::GlideVariant::Default, 1.0, glidepath_actor::env::HeadingAction::AboutRunway));
        assert!(matches!(glide.reward, glidepath_actor::env::GlideReward::Landing { .. }));
        assert_eq!(glide.success, glidepath_actor::env::GlideSuccess::LinedUp);
        assert_eq!(c.checkpoints.score, CheckpointScore::SuccessRate);
        assert_eq!(c.evaluation, Some(EvaluationConfig { every_steps: 200_000, episodes: 50, seed: 2_000_000, settings: BTreeMap::new() }));
        assert!(c.grpc.coordinator.starts_with("127.0.0.1:"));
        // It survives a round trip (the coordinator hands it to actors as TOML).
        assert_eq!(RunConfig::parse(&c.to_toml().expect("toml"), "round trip").expect("parses"), c);
    }

    #[test]
    fn the_wind_preset_is_the_default_in_wind_with_the_plan_observed() {
        let c = RunConfig::parse(include_str!("../../deploy/glide-wind-ppo.toml"), "deploy/glide-wind-ppo.toml").expect("parses");
        let d = RunConfig::glide_default().expect("default");
        let (EnvSpec::Glide { glide }, EnvSpec::Glide { glide: calm }) = (&c.env, &d.env) else { panic!("glide jobs") };
        assert!(glide.observe_plan && glide.variant == glidepath_actor::env::GlideVariant::Wind);
        assert_eq!((glide.settings.wind_speed_fpm.max, glide.settings.wind_from_deg.len()), (3000.0, 1));
        assert_eq!((&glide.reward, glide.agent_hz, glide.heading_action, glide.success), (&calm.reward, calm.agent_hz, calm.heading_action, calm.success));
        assert_eq!((&c.algorithm, &c.evaluation, &c.checkpoints), (&d.algorithm, &d.evaluation, &d.checkpoints));
    }

    #[test]
    fn paper_004s_own_setting_is_a_shipped_preset() {
        let text = include_str!("../../deploy/glide-td3-paper004.toml");
        let c = RunConfig::parse(text, "deploy/glide-td3-paper004.toml").expect("parses");
        assert!(matches!(&c.env, EnvSpec::Glide { glide } if glide.variant == glidepath_actor::env::GlideVariant::Default && glide.agent_hz == 5.0));
        assert_eq!(c.algorithm.td3().expect("td3"), Td3Config { normalize_obs: true, ..Td3Config::paper_004() });
        assert_eq!(c.curriculum().expect("curriculum"), Some(Curriculum::paper_004(false)));
    }

    #[test]
    fn the_wind_curriculum_preset_steps_speed_bands_then_directions_and_an_unknown_preset_is_named() {
        let wind = GLIDE_DEFAULT.replace("variant = \"default\"", "variant = \"wind\"") + "\n[curriculum]\npreset = \"glide_wind\"\n";
        let c = RunConfig::parse(&wind, "t").expect("parses").curriculum().expect("curriculum").expect("some");
        let last = c.phases.last().expect("phases");
        assert_eq!((last.settings["wind_speed_max_fpm"], last.settings["wind_from_min_deg"], last.settings["wind_from_max_deg"]), (3000.0, 0.0, 360.0));
        assert_eq!(c.phases[2].settings["wind_from_max_deg"], 90.0);
        let e = RunConfig::parse(&wind.replace("glide_wind", "glide_gale"), "t").expect_err("refused").to_string();
        assert!(e.contains("glide_gale"), "{e}");
    }

    #[test]
    fn every_curriculum_phase_is_validated_before_the_job_starts_naming_phase_and_key() {
        let text = include_str!("../../deploy/glide-ppo.toml").replace("settings = { spawn_radius_km = 1.5 }", "settings = { spawn_radius_km = -0.5 }");
        let e = RunConfig::parse(&text, "t").expect_err("refused").to_string();
        assert!(e.contains("curriculum.phases[2]") && e.contains("spawn 1.5 km") && e.contains("spawn_radius_km"), "{e}");
        // Settings add up over phases: a minimum raised above a maximum set earlier.
        let text = include_str!("../../deploy/glide-ppo.toml")
            .replace("settings = { spawn_radius_km = 0.5 }", "settings = { spawn_radius_km = 0.5, initial_altitude_max_ft = 3000.0 }")
            .replace("settings = { spawn_radius_km = 2.0 }", "settings = { spawn_radius_km = 2.0, initial_altitude_min_ft = 3200.0 }");
        let e = RunConfig::parse(&text, "t").expect_err("refused").to_string();
        assert!(e.contains("curriculum.phases[3]") && e.contains("initial_altitude_ft"), "{e}");
    }

    #[test]
    fn the_shipped_ppo_glide_job_parses_and_derives_its_environments_per_update() {
        let text = include_str!("../../deploy/glide-ppo.toml");
        let c = RunConfig::parse(text, "deploy/glide-ppo.toml").expect("parses");
        let ppo = c.ppo().expect("ppo");
        assert_eq!(ppo.n_envs, 4 * c.actors.processes());
        assert_eq!((ppo.batch_size, ppo.n_epochs, ppo.learning_rate, ppo.normalize_obs), (64, 10, 3e-4, true));
        assert!(c.algorithm.td3().is_err() && c.steps_per_version().expect("none").is_none());
        // The three choices BENCHMARKS.md measured against paper 004's setup: one decision
        // per second, potential shaping, and phases that advance on the at-target rate.
        let EnvSpec::Glide { glide } = &c.env else { panic!("a glide job") };
        assert_eq!((glide.variant, glide.agent_hz), (glidepath_actor::env::GlideVariant::Default, 1.0));
        assert_eq!(glide.reward, glidepath_actor::env::GlideReward::Potential { gamma: 1.0, per_km: 10.0 });
        let curriculum = c.curriculum().expect("valid").expect("phases");
        let radii: Vec<f64> = curriculum.phases.iter().map(|p| p.settings["spawn_radius_km"]).collect();
        assert_eq!(radii, [0.5, 1.0, 1.5, 2.0], "Table 3's spawn radii");
        assert!(curriculum.phases[..3].iter().all(|p| p.advance == Some(crate::curriculum::Advance::SuccessRateAtLeast(0.5))));
        assert_eq!(c.checkpoints.score, CheckpointScore::SuccessRate);
        // An explicit n_envs wins; unknown PPO names and presets are refused by name.
        let set = text.replace("normalize_obs = true", "normalize_obs = true\nn_envs = 3");
        assert_eq!(RunConfig::parse(&set, "t").expect("parses").ppo().expect("ppo").n_envs, 3);
        let bad = text.replace("normalize_obs = true", "normalize_obs = true\nlearning_rat = 1.0");
        assert!(RunConfig::parse(&bad, "t").expect_err("unknown").to_string().contains("algorithm.set.learning_rat"));
        // A field the preset leaves unset (SB3: no target KL) can be set.
        let set = text.replace("normalize_obs = true", "normalize_obs = true\ntarget_kl = 0.02");
        assert_eq!(RunConfig::parse(&set, "t").expect("parses").ppo().expect("ppo").target_kl, Some(0.02));
        let bad = text.replace("preset = \"sb3\"", "preset = \"atari\"");
        // Presets are names the parser knows: an unknown one is refused with the list.
        let e = RunConfig::parse(&bad, "t").expect_err("preset").to_string();
        assert!(e.contains("unknown variant `atari`, expected `cartpole` or `sb3`"), "{e}");
        let bad = text.replace("[algorithm.set]", "max_queued = 0\n\n[algorithm.set]");
        assert!(RunConfig::parse(&bad, "t").expect_err("queue").to_string().contains("algorithm.max_queued"));
    }

    #[test]
    fn recurrent_ppo_jobs_take_lstm_and_ppo_keys_and_name_bad_ones() {
        let text = include_str!("../../deploy/glide-ppo.toml")
            .replace("kind = \"ppo\"\npreset = \"sb3\"", "kind = \"recurrent_ppo\"\npreset = \"paper_000\"")
            .replace("normalize_obs = true", "normalize_obs = true\nlstm_hidden_size = 32\nn_steps = 512");
        let c = RunConfig::parse(&text, "t").expect("parses");
        let r = c.recurrent_ppo().expect("recurrent");
        assert_eq!((r.lstm_hidden_size, r.ppo.n_steps, r.ppo.pi.clone(), r.ppo.n_envs), (32, 512, vec![128, 128], 4 * c.actors.processes()));
        assert_eq!((c.on_policy_ppo().expect("ppo settings"), c.algorithm.name()), (r.ppo, "recurrent_ppo"));
        assert!(c.ppo().is_err() && c.imitation().expect("none").is_none());
        for (bad, key) in [
            (text.replace("lstm_hidden_size = 32", "lstm_hiden_size = 32"), "algorithm.set.lstm_hiden_size"),
            (text.replace("lstm_hidden_size = 32", "lstm_hidden_size = 0"), "algorithm.set.lstm_hidden_size"),
            (text.replace("n_steps = 512", "n_steps = 0"), "algorithm.set.n_steps"),
            (text.replace("preset = \"paper_000\"", "preset = \"atari\""), "unknown variant `atari`, expected one of `cartpole_no_velocity`, `paper_000`, `sb3`"),
        ] {
            let e = RunConfig::parse(&bad, "t").expect_err(key).to_string();
            assert!(e.contains(key), "{key}: {e}");
        }
    }

    #[test]
    fn imitation_jobs_take_the_generator_from_ppo_and_name_bad_keys() {
        let text = include_str!("../../deploy/glide-ppo.toml").replace(
            "[curriculum]",
            "[algorithm.imitation]\nadversary = \"airl\"\npreset = \"paper_000\"\ndemonstrations = \"experts.mcap\"\nset = { disc_batch_size = 128 }\n\n[curriculum]",
        );
        let c = RunConfig::parse(&text, "t").expect("parses");
        let (adv, path) = c.imitation().expect("valid").expect("an imitation job");
        assert_eq!(adv.adversary, Adversary::Airl { state_only: false });
        assert_eq!((adv.disc_batch_size, adv.hidden.clone(), adv.disc_updates_per_round), (128, vec![256, 128, 64], 2));
        assert_eq!(adv.generator, c.ppo().expect("ppo"), "the generator is [algorithm]'s PPO, not the preset's");
        assert_eq!((path, c.algorithm.name()), (Path::new("experts.mcap"), "airl"));
        assert_eq!(RunConfig::parse(&c.to_toml().expect("toml"), "round trip").expect("parses"), c);
        for (bad, key) in [
            (text.replace("disc_batch_size = 128", "disc_batch_sise = 128"), "algorithm.imitation.set.disc_batch_sise"),
            (text.replace("disc_batch_size = 128", "disc_batch_size = 0"), "algorithm.imitation.set.disc_batch_size"),
            (text.replace("disc_batch_size = 128", "generator = {}"), "algorithm.imitation.set"),
            (text.replace("adversary = \"airl\"", "adversary = \"gan\""), "unknown variant `gan`, expected one of `gail`, `airl`, `airl_state_only`"),
            (text.replace("preset = \"paper_000\"", "preset = \"atari\""), "unknown variant `atari`, expected one of `cartpole`, `paper_000`, `paper_001`, `pendulum`"),
        ] {
            let e = RunConfig::parse(&bad, "t").expect_err(key).to_string();
            assert!(e.contains(key), "{key}: {e}");
        }
        // A relative demonstrations path is relative to the configuration file.
        let dir = std::env::temp_dir().join(format!("imitation-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        std::fs::write(dir.join("run.toml"), &text).expect("write");
        let loaded = RunConfig::load(&dir.join("run.toml")).expect("loads");
        assert_eq!(loaded.imitation().expect("valid").expect("imitation").1, dir.join("experts.mcap"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_shipped_pilot_airl_job_parses_with_table_3_and_the_paper_000_curriculum_fits_it() {
        let text = include_str!("../../deploy/pilot-airl.toml");
        let c = RunConfig::parse(text, "deploy/pilot-airl.toml").expect("parses");
        let ppo = c.ppo().expect("ppo");
        assert_eq!((ppo.n_steps, ppo.batch_size, ppo.n_epochs, ppo.gamma, ppo.gae_lambda, ppo.target_kl), (2048, 64, 5, 0.995, 0.97, Some(0.02)));
        let (airl, _) = c.imitation().expect("valid").expect("imitation");
        assert_eq!((airl.hidden.clone(), airl.disc_updates_per_round, airl.airl_reward, airl.generator_bc_epochs), (vec![256, 128, 64], 2, AirlReward::SurvivalBonus, 10));
        // The accepted configuration runs without §6.2's curriculum; the curriculum's
        // preset is one table away and fits the environment.
        assert!(c.curriculum().expect("valid").is_none());
        let staged = RunConfig::parse(&format!("{text}\n[curriculum]\npreset = \"paper_000\"\n"), "t").expect("with the curriculum");
        staged.curriculum().expect("valid").expect("preset").validate(staged.env.setting_names()).expect("the preset's settings are the approach environment's");
        let EnvSpec::Approach { mdp, settings, .. } = &c.env else { panic!("{:?}", c.env) };
        assert_eq!((mdp.fallback_radius, mdp.neighbours, settings.max_start_nm, settings.heading_tolerance_deg), (10.0, 5, 15.0, 10.0));
        assert_eq!(c.env.name(), "approach");
        // The shipped generator flies the kinematic model; without the key, the empirical
        // MDP; anything else is refused.
        assert!(matches!(c.env, EnvSpec::Approach { dynamics: ApproachDynamics::Kinematic, .. }));
        let empirical = RunConfig::parse(&text.replace("dynamics = \"kinematic\"", ""), "t").expect("empirical");
        assert!(matches!(empirical.env, EnvSpec::Approach { dynamics: ApproachDynamics::Empirical, .. }));
        let bad = text.replace("dynamics = \"kinematic\"", "dynamics = \"jsbsim\"");
        assert!(RunConfig::parse(&bad, "t").expect_err("dynamics").to_string().contains("unknown variant `jsbsim`"));
        let bad = text.replace("kind = \"approach\"", "kind = \"approach\"\nmax_steps = 0");
        assert!(RunConfig::parse(&bad, "t").expect_err("limit").to_string().contains("env.max_steps"));
        let bad = text.replace("kind = \"approach\"", "kind = \"approach\"\nsettings = { near_start_ratio = 2.0 }");
        assert!(RunConfig::parse(&bad, "t").expect_err("ratio").to_string().contains("near_start_ratio"));
    }

    /// A curriculum phase no recorded start satisfies is refused with the configuration,
    /// naming the phase, before a job starts (not when the curriculum reaches it).
    #[test]
    fn a_pilot_phase_no_start_state_satisfies_is_refused_against_the_data() {
        use glidepath_actor::pilot::approach::{Approach, ApproachFix};
        // Two straight-in approaches from 10 and 9 NM on a 3° path, one fix a second.
        let approach = |name: &str, from: f64| {
            let fixes = (0..(from / (140.0 / 3600.0)) as usize - 20)
                .map(|k| {
                    let d = from - 140.0 * k as f64 / 3600.0;
                    ApproachFix { time_s: k as f64, lat_deg: 0.0, lon_deg: 0.0, along_nm: d, cross_nm: 0.0, height_ft: d * 318.4, groundspeed_kt: 140.0, track_deg: 90.0, vertical_rate_fpm: -742.0 }
                })
                .collect();
            Approach { flight: name.into(), callsign: None, runway: "T".into(), fixes }
        };
        let aps = [approach("a", 10.0), approach("b", 9.0)];
        let mdp = std::sync::Arc::new(EmpiricalMdp::build(aps.iter().map(|a| (a, 90.0)), MdpConfig::default()).expect("mdp"));
        let text = include_str!("../../deploy/pilot-airl.toml");
        let phases = |near: f64| format!("{text}\n[curriculum]\n[[curriculum.phases]]\nname = \"near\"\nsettings = {{ near_start_ratio = 1.0, near_start_nm = {near} }}\nadvance = {{ success_rate_at_least = 0.7 }}\n[[curriculum.phases]]\nname = \"far\"\nsettings = {{ near_start_ratio = 0.0 }}\n");
        let fits = RunConfig::parse(&phases(5.0), "t").expect("parses");
        fits.check_approach_settings(mdp.clone()).expect("starts within 5 NM exist");
        // Valid on its own (0 < 0.5 ≤ 15), but every recorded state lies farther out
        // than the success distance... or nearer than it: none in between.
        let empty = RunConfig::parse(&phases(mdp.success_nm * 0.5), "t").expect("parses: the settings alone are valid");
        let e = empty.check_approach_settings(mdp).expect_err("no start").to_string();
        assert!(e.contains("curriculum.phases[0] (\"near\")") && e.contains("near_start_nm") && e.contains("no expert state"), "{e}");
    }

    #[test]
    fn the_shipped_pilot_rppo_job_takes_table_3_and_the_airl_stages_reward_file() {
        let text = include_str!("../../deploy/pilot-rppo.toml");
        let c = RunConfig::parse(text, "deploy/pilot-rppo.toml").expect("parses");
        let r = c.recurrent_ppo().expect("recurrent ppo");
        assert_eq!((r.ppo.n_epochs, r.ppo.gamma, r.ppo.target_kl, r.ppo.normalize_obs), (10, 0.99, Some(0.03), true));
        assert_eq!((r.ppo.batch_size, r.bptt_len, r.lstm_hidden_size), (2048, 8, 64), "the documented deviations from Table 3");
        assert!(r.ppo.mask_actions, "the accepted configuration masks the actions the data do not support");
        let EnvSpec::Approach { mdp: stage_mdp, settings, .. } = &c.env else { panic!("{:?}", c.env) };
        assert_eq!((settings.first_fix_ratio, settings.start_offset_cells, stage_mdp.neighbours), (0.5, 15.0, 5));
        let airl = RunConfig::parse(include_str!("../../deploy/pilot-airl.toml"), "t").expect("parses");
        let EnvSpec::Approach { mdp: airl_mdp, .. } = &airl.env else { panic!() };
        assert_eq!((airl_mdp.fallback_radius, airl_mdp.neighbours), (stage_mdp.fallback_radius, stage_mdp.neighbours), "both stages step the same MDP");
        let spec = c.learned_reward().expect("a learned reward");
        assert_eq!((spec.file.as_path(), spec.form, spec.policy_entropy), (Path::new("../runs/pilot-airl/reward.safetensors"), None, false));
        let entropy = text.replace("reward.safetensors\"", "reward.safetensors\"\npolicy_entropy = true");
        assert!(RunConfig::parse(&entropy, "t").expect("parses").learned_reward().expect("a learned reward").policy_entropy);
        // The form is one a frozen reward has; a typo is named.
        let shaped = text.replace("reward.safetensors\"", "reward.safetensors\"\nform = \"shaped\"");
        assert_eq!(RunConfig::parse(&shaped, "t").expect("parses").learned_reward().and_then(|s| s.form), Some(AirlReward::Shaped));
        let bad = text.replace("reward.safetensors\"", "reward.safetensors\"\nform = \"shapd\"");
        assert!(RunConfig::parse(&bad, "t").expect_err("form").to_string().contains("shapd"));
        // Relative to the configuration file, as the data set is.
        let dir = std::env::temp_dir().join(format!("rppo-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        std::fs::write(dir.join("run.toml"), text).expect("write");
        let loaded = RunConfig::load(&dir.join("run.toml")).expect("loads");
        assert_eq!(loaded.learned_reward().map(|s| s.file.clone()), Some(std::path::absolute(dir.join("../runs/pilot-airl/reward.safetensors")).expect("absolute")));
        // The preset learns from the reward alone: no cloning.
        assert!(c.behaviour_cloning().is_none(), "issue 28's transfer test: no behaviour cloning");
        let EnvSpec::Approach { mdp, .. } = &c.env else { panic!("{:?}", c.env) };
        assert_eq!(mdp.start_flights, glidepath_actor::pilot::mdp::StartFlights::TrainAndValidation);
        // Cloning, when asked for, reads its demonstrations beside the file too.
        let cloned = text.replace("[algorithm.learned_reward]", "[algorithm.behaviour_cloning]\ndemonstrations = \"experts.mcap\"\nepochs = 7\n\n[algorithm.learned_reward]");
        std::fs::write(dir.join("run.toml"), &cloned).expect("write");
        let bc = RunConfig::load(&dir.join("run.toml")).expect("loads").behaviour_cloning().cloned().expect("behaviour cloning");
        assert_eq!((bc.demonstrations, bc.epochs, bc.from_cleared_states), (std::path::absolute(dir.join("experts.mcap")).expect("absolute"), 7, false));
        let cleared = RunConfig::parse(&cloned.replace("epochs = 7", "epochs = 7\nfrom_cleared_states = true"), "t").expect("parses");
        assert!(cleared.behaviour_cloning().is_some_and(|b| b.from_cleared_states && b.keep_coef == 0.0));
        let kept = RunConfig::parse(&cloned.replace("epochs = 7", "epochs = 7\nkeep_coef = 0.5"), "t").expect("parses");
        assert!(kept.behaviour_cloning().is_some_and(|b| b.keep_coef == 0.5));
        let negative = RunConfig::parse(&cloned.replace("epochs = 7", "epochs = 7\nkeep_coef = -1"), "t").expect_err("a negative weight").to_string();
        assert!(negative.contains("keep_coef"), "{negative}");
        let typo = cloned.replace("epochs = 7", "epoch = 7");
        assert!(RunConfig::parse(&typo, "t").expect_err("typo").to_string().contains("epoch"));
        let _ = std::fs::remove_dir_all(&dir);
        // An AIRL job learns its reward: it cannot also train on a frozen one.
        let airl = include_str!("../../deploy/pilot-airl.toml").replace("[checkpoints]", "[algorithm.learned_reward]\nfile = \"r.safetensors\"\n\n[checkpoints]");
        assert!(RunConfig::parse(&airl, "t").expect_err("both").to_string().contains("algorithm.learned_reward"));
        // Action masking: for the approach environment, which gives masks (AIRL's
        // discriminator then needs them in the demonstrations: checked when they load).
        let mask = |text: &str| text.replace("[algorithm.set]", "[algorithm.set]\nmask_actions = true");
        let unmasked = include_str!("../../deploy/pilot-rppo.toml").replace("mask_actions = true", "mask_actions = false");
        assert!(!RunConfig::parse(&unmasked, "t").expect("parses").recurrent_ppo().expect("recurrent PPO").ppo.mask_actions);
        let e = RunConfig::parse(&mask(include_str!("../../deploy/glide-ppo.toml")), "t").expect_err("refused").to_string();
        assert!(e.contains("mask_actions"), "{e}");
        let airl = RunConfig::parse(&mask(include_str!("../../deploy/pilot-airl.toml")), "t").expect("a masked AIRL generator");
        assert!(airl.imitation().expect("valid").expect("imitation").0.generator.mask_actions);
    }

    #[test]
    fn the_f16_task_takes_paper_003s_defaults_and_names_bad_keys() {
        let base = "[job]\nname = \"f16\"\nseed = 0\ntotal_steps = 1000\n\n[env]\nkind = \"f16_heading_altitude\"\n\n[algorithm]\nkind = \"td3\"\n";
        let c = RunConfig::parse(base, "t").expect("parses");
        assert_eq!(c.env, EnvSpec::F16HeadingAltitude { task: HeadingAltitudeConfig::default() });
        assert!(c.env.setting_names().is_empty());
        let text = base.replace("kind = \"f16_heading_altitude\"\n", "kind = \"f16_heading_altitude\"\ntask = { reward = \"logarithmic\", max_steps = 50 }\n");
        let c = RunConfig::parse(&text, "t").expect("a task table");
        let EnvSpec::F16HeadingAltitude { task } = &c.env else { panic!("{:?}", c.env) };
        assert_eq!((task.reward, task.max_steps), (glidepath_actor::env::f16::RewardForm::Logarithmic, 50));
        let typo = base.replace("kind = \"f16_heading_altitude\"\n", "kind = \"f16_heading_altitude\"\ntask = { max_step = 50 }\n");
        assert!(RunConfig::parse(&typo, "t").expect_err("typo").to_string().contains("max_step"));
        let bad = base.replace("kind = \"f16_heading_altitude\"\n", "kind = \"f16_heading_altitude\"\ntask = { sample_time_s = 0.013 }\n");
        let e = RunConfig::parse(&bad, "t").map(|c| c.env.spaces().map(|_| ())).expect("parses");
        assert!(e.expect_err("refused").to_string().contains("sample_time_s"));
        // The scenarios' keys: waypoints and Table 6's noise, a negative variance named.
        let scenario = base.replace("kind = \"f16_heading_altitude\"\n", "kind = \"f16_heading_altitude\"\ntask = { reference = { kind = \"waypoints\", count = 4 }, sensor_noise = { rates_var = 0.02 } }\n");
        let c = RunConfig::parse(&scenario, "t").expect("a scenario");
        let EnvSpec::F16HeadingAltitude { task } = &c.env else { panic!("{:?}", c.env) };
        assert!(matches!(&task.reference, glidepath_actor::env::f16::Reference::Waypoints(p) if p.count == 4 && p.reach_radius_m == 1000.0));
        assert_eq!(task.sensor_noise.map(|n| (n.rates_var, n.altitude_var_m2)), Some((0.02, 1.0)));
        let noisy = scenario.replace("rates_var = 0.02", "rates_var = -0.02");
        let e = RunConfig::parse(&noisy, "t").map(|c| c.env.spaces().map(|_| ())).expect("parses");
        assert!(e.expect_err("refused").to_string().contains("sensor_noise.rates_var"));
    }

    fn e_settings_with_max_steps(c: &RunConfig) -> BTreeMap<String, f64> {
        let mut s = c.evaluation.as_ref().expect("evaluation").settings.clone();
        s.insert("max_steps".into(), 700.0);
        s
    }

    /// deploy/ship-deck-ppo.toml is paper 002's §4.3 PPO on the stationary deck, with the
    /// MaxSteps schedule and a moving-deck evaluation; bad settings are named.
    #[test]
    fn the_shipped_ship_deck_job_is_paper_002s_ppo_and_its_bad_settings_are_named() {
        let text = include_str!("../../deploy/ship-deck-ppo.toml");
        let c = RunConfig::parse(text, "deploy/ship-deck-ppo.toml").expect("parses");
        let p = c.ppo().expect("ppo");
        assert_eq!((p.n_envs * p.n_steps, p.batch_size, p.n_epochs, p.gamma, p.gae_lambda, p.clip_range, p.ent_coef, p.learning_rate), (8192, 64, 10, 0.99, 0.95, 0.2, 0.01, 3e-4));
        assert_eq!(p.lr_schedule, glidepath_learner::schedule::Schedule::LinearTo(1e-6));
        assert_eq!((p.gamma_at(2_000_000), p.gamma_at(3_000_000)), (0.99, 0.999), "γ 0.99 while it learns to land, then 0.999");
        let EnvSpec::ShipDeck { task } = &c.env else { panic!("{:?}", c.env) };
        assert_eq!((task.settings.vessel_speed_mps, task.settings.sea_state_max), (0.0, 0), "a calm sea until the curriculum says otherwise");
        let phases = c.curriculum().expect("valid").expect("a curriculum").phases;
        assert_eq!(phases.iter().map(|p| p.settings["max_steps"]).collect::<Vec<_>>(), vec![4500.0, 4500.0, 3000.0, 2000.0, 1400.0, 1000.0, 700.0, 700.0, 700.0, 700.0, 700.0, 700.0]);
        let preset = crate::curriculum::Curriculum::paper_002().phases;
        assert_eq!((phases[0].settings["spawn_distance_max_m"], phases[1].settings["spawn_distance_max_m"]), (40.0, 160.0), "near starts first, then the paper's");
        for (p, q) in phases[1..6].iter().zip(&preset) {
            assert_eq!((p.settings["max_steps"], &p.advance), (q.settings["max_steps"], &q.advance), "the preset's MaxSteps schedule");
            assert_eq!(p.settings["vessel_speed_mps"], 1.0);
        }
        let mut trained = e_settings_with_max_steps(&c);
        trained.insert("max_touchdown_descent_mps".into(), 0.4);
        assert_eq!(phases[11].settings, trained, "the last phase flies the evaluation's conditions, and lands below 0.4 m/s");
        assert!(phases[7..11].iter().all(|p| p.settings["max_touchdown_descent_mps"] == 0.5), "the phases before it land below §4.2.5's 0.5 m/s");
        assert_eq!(c.evaluation.as_ref().map(|e| e.settings["max_touchdown_descent_mps"]), Some(0.5), "the evaluation judges by §4.2.5's limit");
        assert!(phases[8..].iter().all(|p| p.fall_back == Some(crate::curriculum::FallBack::SuccessRateBelow(0.2))) && phases[..8].iter().all(|p| p.fall_back.is_none()), "the moving-deck phases fall back");
        let e = c.evaluation.as_ref().expect("evaluation");
        assert_eq!((e.every_steps, e.settings["vessel_speed_mps"], e.settings["sea_state_max"]), (25_000, 2.5, 5.0));
        assert_eq!(c.env.spaces().expect("spaces").1, Space::Discrete { n: 9 });
        let refused = |from: &str, to: &str| RunConfig::parse(&text.replace(from, to), "t").expect_err("refused").to_string();
        let e = refused("settings = { vessel_speed_mps = 2.5, sea_state_min = 3, sea_state_max = 5", "settings = { vessel_speed_mps = 2.5, sea_state_min = 3, sea_state_max = 8");
        assert!(e.contains("evaluation.settings") && e.contains("sea_state_max") && e.contains("outside the model's range"), "{e}");
        let e = refused("vessel_speed_mps = 2.5", "vessel_speed_mps = 25.0");
        assert!(e.contains("vessel_speed_mps") && e.contains("beyond the vessel's limits"), "{e}");
        let e = refused("settings = { vessel_speed_mps", "settings = { deck_speed = 1.0, vessel_speed_mps");
        assert!(e.contains("evaluation.settings.deck_speed"), "{e}");
        let e = refused("[3_000_000, 0.999]", "[1_000_000, 0.999]");
        assert!(e.contains("gamma_schedule") && e.contains("must rise"), "{e}");
        let e = refused("max_touchdown_descent_mps = 0.4", "max_touchdown_descent_mps = 0.0");
        assert!(e.contains("curriculum.phases[11]") && e.contains("max_touchdown_descent_mps"), "{e}");
        let e = refused("shaping_per_m = 0.05", "shaping_per_m = 0.05\nsea_state = 4");
        assert!(e.contains("sea_state"), "an unknown task key: {e}");
        let e = refused("settings = { max_steps = 3000, vessel_speed_mps = 1.0 }", "settings = { max_steps = 3000, sea_state_max = 9 }");
        assert!(e.contains("curriculum.phases[2]") && e.contains("sea_state_max"), "{e}");
    }

    /// deploy/f16-heading-altitude.toml is paper 003: Table 2's DDPG, Table 4's budget and
    /// stop, Table 3's penalties with the altitude in hundreds of feet.
    #[test]
    fn the_shipped_f16_job_is_paper_003s_ddpg_with_its_stop_rule() {
        let c = RunConfig::parse(include_str!("../../deploy/f16-heading-altitude.toml"), "deploy/f16-heading-altitude.toml").expect("parses");
        assert_eq!(c.algorithm.td3().expect("td3"), Td3Config::paper_003());
        let t = Td3Config::paper_003();
        assert_eq!((t.batch_size, t.actor_lr, t.critic_lr, t.max_grad_norm, t.exploration_decay, t.twin_q, t.policy_delay, t.smooth_target_policy), (256, 1e-3, 1e-3, Some(1.0), 1e-5, false, 1, false));
        assert_eq!((c.job.total_steps, c.job.return_target, c.job.return_window), (750_000, Some(-50.0), 5));
        assert_eq!(c.env, EnvSpec::F16HeadingAltitude { task: HeadingAltitudeConfig::default() });
        let bad = include_str!("../../deploy/f16-heading-altitude.toml").replace("return_window = 5", "return_window = 0");
        assert!(RunConfig::parse(&bad, "t").expect_err("refused").to_string().contains("job.return_window"));
    }

    /// deploy/transport-pitch-{gail,airl}.toml are paper 001: Table 2's generator and
    /// discriminator on the [θt, q, θ] task; demonstrations of another task are refused.
    #[test]
    fn the_shipped_pitch_jobs_are_paper_001s_and_refuse_other_tasks_demonstrations() {
        use glidepath_actor::env::pitch::PitchObservation;
        use glidepath_learner::nn::Activation;
        for (file, text, adversary) in [
            ("deploy/transport-pitch-gail.toml", include_str!("../../deploy/transport-pitch-gail.toml"), Adversary::Gail),
            ("deploy/transport-pitch-airl.toml", include_str!("../../deploy/transport-pitch-airl.toml"), Adversary::Airl { state_only: true }),
        ] {
            let c = RunConfig::parse(text, file).expect("parses");
            let EnvSpec::TransportPitch { task } = &c.env else { panic!("{:?}", c.env) };
            assert_eq!(task.observations, [PitchObservation::ThetaT, PitchObservation::Q, PitchObservation::Theta]);
            let (adv, _) = c.imitation().expect("valid").expect("imitation");
            assert_eq!((adv.adversary, adv.hidden.as_slice(), adv.disc_updates_per_round, adv.disc_batch_size, adv.disc_lr), (adversary, &[100, 100][..], 30, 2048, 3e-4));
            let g = &adv.generator;
            assert_eq!(g.batch_size, 2048);
            assert_eq!((g.n_steps * c.actors.envs_per_actor, g.gamma, g.gae_lambda, g.learning_rate, g.max_grad_norm, g.n_epochs), (2048, 0.99, 0.98, 3e-4, 0.5, 10));
            assert_eq!((g.pi.as_slice(), g.vf.as_slice(), g.activation), (&[64, 64][..], &[64, 64][..], Activation::Tanh));
            assert_eq!(c.job.total_steps, 300_000);
            // Demonstrations know their task: another observation set, another
            // environment, or a partial recording cannot train this job.
            let mut demos = Demonstrations::new(3, 1);
            demos.push(&[0.0; 3], &[0.0], &[0.0; 3], true, false);
            demos.source = Some(c.env.demo_source());
            assert_eq!(c.env.refuses(&demos), None);
            demos.source = Some(DemoSource { env: "transport_pitch".into(), observations: vec!["theta_t".into(), "nz".into(), "theta".into()] });
            let e = c.env.refuses(&demos).expect("refused");
            assert!(e.contains("[theta_t, nz, theta]") && e.contains("[theta_t, q, theta]"), "{e}");
            demos.source = Some(DemoSource { env: "pendulum".into(), observations: vec![] });
            assert!(c.env.refuses(&demos).expect("refused").contains("`pendulum`"));
            demos.source = None;
            demos.partial = true;
            assert!(c.env.refuses(&demos).expect("refused").contains("partial"));
        }
        let typo = include_str!("../../deploy/transport-pitch-gail.toml").replace("\"theta_t\", \"q\"", "\"theta_t\", \"pitch_rate\"");
        assert!(RunConfig::parse(&typo, "t").expect_err("typo").to_string().contains("pitch_rate"));
    }

    #[test]
    fn unknown_and_invalid_keys_are_named() {
        let base = include_str!("../../deploy/glide-td3-paper004.toml");
        let cases = [
            (base.replace("[job]", "[job]\nbatch = 3"), "batch"),
            (base.replace("preset = \"paper_004\"\n\n[checkpoints]", "preset = \"paper_004\"\nwindo = 5\n\n[checkpoints]"), "windo"),
            (base.replace("[actors]", "[actors]\nenvs = 3"), "envs"),
            (base.replace("normalize_obs = true", "normalize_obs = true\nbatch_sise = 64"), "algorithm.set.batch_sise"),
            (base.replace("normalize_obs = true", "normalize_obs = true\nbatch_size = 0"), "batch_size"),
            (base.replace("total_steps = ", "total_steps = 0 #"), "job.total_steps"),
            (base.replace("preset = \"paper_004\"\n\n[checkpoints]", "preset = \"paper_000\"\n\n[checkpoints]"), "phases[0].settings.heading_tolerance_deg"),
            (base.replace("coordinator = \"127.0.0.1:50051\"", "coordinator = \"localhost\""), "grpc.coordinator"),
            (base.replace("variant = \"default\"", "variant = \"default\"\nautopilot = { target_ias_kt = 20.0 }"), "autopilot.target_ias_kt"),
        ];
        for (text, key) in cases {
            let err = RunConfig::parse(&text, "test").expect_err(key).to_string();
            assert!(err.contains(key), "error for {key} does not name it: {err}");
        }
    }
}
