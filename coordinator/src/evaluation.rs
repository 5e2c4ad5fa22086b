//! Checkpoints scored on evaluation episodes of their own, as Stable-Baselines3's
//! `EvalCallback` does: every `[evaluation] every_steps` environment steps the latest
//! stored policy flies `episodes` deterministic episodes from fixed starts, at the
//! curriculum's final settings and the evaluation's own, on a thread beside the job —
//! training goes on meanwhile.
//! The score ranks the versions in the checkpoint store (the best is kept) and the
//! results are the job's evaluation curve.
//!
//! Training episodes carry exploration noise and whatever phase the curriculum is in, and
//! a version's window of them mixes several versions; a fixed set of deterministic starts
//! compares every version on the same task.

use std::path::PathBuf;
use std::sync::mpsc;

use glidepath_actor::env::{EnvError, Tunable};
use glidepath_learner::Policy;
use glidepath_learner::checkpoint::CheckpointError;
use glidepath_learner::eval::{EvalError, Evaluation, evaluate_policy};

use crate::config::{CheckpointScore, EnvBuildError, EvaluationConfig, RunConfig, RunConfigError, WithEnvs};

#[derive(Debug, thiserror::Error)]
pub enum EvaluationError {
    #[error("evaluating policy version {version}: {source}")]
    Episodes { version: u64, source: EvalError },
    #[error("evaluating policy version {version}: loading it: {source}")]
    Load { version: u64, source: CheckpointError },
    #[error("the evaluation environment: {0}")]
    Env(#[from] EnvError),
    #[error("the evaluation environment: {0}")]
    Config(#[from] RunConfigError),
    #[error("the evaluation environment")]
    Build(#[from] EnvBuildError),
    #[error("starting the evaluation thread: {0}")]
    Spawn(std::io::Error),
    #[error("the evaluation thread stopped")]
    ThreadGone,
}

/// One evaluation of one stored version.
#[derive(Clone, Debug, PartialEq)]
pub struct EvaluationResult {
    pub version: u64,
    /// The job's environment steps when the evaluation was asked for.
    pub env_steps: u64,
    pub episodes: Evaluation,
}

impl EvaluationResult {
    /// What ranks this version in the store. A task without an outcome has no
    /// successes: its success rate scores 0, as its training episodes would.
    pub fn score(&self, score: CheckpointScore) -> f64 {
        match score {
            CheckpointScore::MeanReturn => self.episodes.mean,
            CheckpointScore::SuccessRate => self.episodes.success_rate().unwrap_or(0.0),
        }
    }
}

/// The job's environment as the evaluation flies it: every curriculum phase's settings
/// applied in order, as an actor holds them in the final phase, then `[evaluation]
/// settings`.
trait Evaluate {
    fn evaluate(&mut self, policy: &Policy, episodes: usize, seed: u64) -> Result<Evaluation, EvalError>;
}

impl<E: Tunable> Evaluate for E {
    fn evaluate(&mut self, policy: &Policy, episodes: usize, seed: u64) -> Result<Evaluation, EvalError> {
        evaluate_policy(self, policy, episodes, seed)
    }
}

fn final_phase_env(config: &RunConfig) -> Result<Box<dyn Evaluate>, EvaluationError> {
    struct FinalPhase<'a>(&'a RunConfig);
    impl WithEnvs for FinalPhase<'_> {
        type Output = Result<Box<dyn Evaluate>, EvaluationError>;
        fn with<E: Tunable + 'static>(self, envs: Vec<E>) -> Self::Output {
            let Some(mut env) = envs.into_iter().next() else { unreachable!("with_envs(1, ..) builds one environment") };
            for phase in self.0.curriculum()?.map(|c| c.phases).unwrap_or_default() {
                env.apply_settings(&phase.settings)?;
            }
            if let Some(e) = &self.0.evaluation {
                env.apply_settings(&e.settings)?;
            }
            Ok(Box::new(env))
        }
    }
    config.env.with_envs(1, FinalPhase(config))?
}

/// Evaluate the policy stored in `dir` as version `version`, `settings.episodes`
/// episodes from seed `settings.seed` on, in `config`'s final-phase environment.
pub fn evaluate_checkpoint(config: &RunConfig, settings: &EvaluationConfig, version: u64, dir: &std::path::Path, env_steps: u64) -> Result<EvaluationResult, EvaluationError> {
    let policy = Policy::load(dir).map_err(|source| EvaluationError::Load { version, source })?;
    let mut env = final_phase_env(config)?;
    let episodes = env.evaluate(&policy, settings.episodes, settings.seed).map_err(|source| EvaluationError::Episodes { version, source })?;
    Ok(EvaluationResult { version, env_steps, episodes })
}

struct Request {
    version: u64,
    dir: PathBuf,
    env_steps: u64,
}

/// The evaluation thread of a job, one evaluation at a time; evaluations that fall due
/// while one runs are skipped, not queued (SB3 evaluates at its callback's steps only).
pub struct Evaluator {
    settings: EvaluationConfig,
    requests: mpsc::Sender<Request>,
    results: mpsc::Receiver<(u64, Result<EvaluationResult, EvaluationError>)>,
    running: bool,
    next_at: u64,
}

impl Evaluator {
    /// The evaluator of `config`'s `[evaluation]`, `None` without one. `env_steps` are
    /// the steps already taken (a resumed job): the next evaluation is at the next multiple
    /// of `every_steps`. The environment is built once here, so that one that cannot be
    /// built fails before the job starts.
    pub fn spawn(config: &RunConfig, env_steps: u64) -> Result<Option<Self>, EvaluationError> {
        let Some(settings) = config.evaluation.clone() else { return Ok(None) };
        final_phase_env(config)?;
        let (requests, inbox) = mpsc::channel::<Request>();
        let (outbox, results) = mpsc::channel();
        let (config, worker_settings) = (config.clone(), settings.clone());
        std::thread::Builder::new()
            .name("evaluation".into())
            .spawn(move || {
                for r in inbox {
                    let result = evaluate_checkpoint(&config, &worker_settings, r.version, &r.dir, r.env_steps);
                    if outbox.send((r.version, result)).is_err() {
                        return;
                    }
                }
            })
            .map_err(EvaluationError::Spawn)?;
        let next_at = (env_steps / settings.every_steps + 1) * settings.every_steps;
        Ok(Some(Self { settings, requests, results, running: false, next_at }))
    }

    /// Whether an evaluation is due at `env_steps` and none is running.
    pub fn due(&self, env_steps: u64) -> bool {
        !self.running && env_steps >= self.next_at
    }

    /// Evaluate `version` (stored in `dir`, held there until its result is taken).
    pub fn start(&mut self, version: u64, dir: PathBuf, env_steps: u64) -> Result<(), EvaluationError> {
        self.requests.send(Request { version, dir, env_steps }).map_err(|_| EvaluationError::ThreadGone)?;
        self.running = true;
        self.next_at = (env_steps / self.settings.every_steps + 1) * self.settings.every_steps;
        Ok(())
    }

    /// The finished evaluation, if one has finished since the last call: the version it
    /// evaluated and its result.
    pub fn finished(&mut self) -> Option<(u64, Result<EvaluationResult, EvaluationError>)> {
        match self.results.try_recv() {
            Ok(done) => {
                self.running = false;
                Some(done)
            }
            Err(mpsc::TryRecvError::Empty) => None,
            Err(mpsc::TryRecvError::Disconnected) => self.running.then(|| {
                self.running = false;
                (0, Err(EvaluationError::ThreadGone))
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glidepath_actor::env::{CartPole, Env, GlideEnv};
    use crate::config::EnvSpec;
    use glidepath_learner::ppo::{Ppo, PpoConfig};
    use rand::SeedableRng;

    fn config(env: &str, extra: &str) -> RunConfig {
        let text = format!(
            "[job]\nname = \"t\"\ntotal_steps = 1000\n[env]\nkind = \"{env}\"\n[algorithm]\nkind = \"ppo\"\npreset = \"cartpole\"\n[evaluation]\nevery_steps = 100\nepisodes = 4\nseed = 7\n{extra}"
        );
        RunConfig::parse(&text, "test").expect("config")
    }

    fn stored_policy(env: &impl Env, tag: &str) -> PathBuf {
        let ppo = Ppo::new(PpoConfig::cartpole(), env.observation_space(), env.action_space(), 3).expect("ppo");
        let dir = std::env::temp_dir().join(format!("glidepath-evaluation-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        ppo.policy().expect("policy").save(&dir).expect("save");
        dir
    }

    /// The job's evaluation is `evaluate_policy` on fixed starts: the same episodes
    /// fly the same way every time, and other seeds are other episodes.
    #[test]
    fn a_checkpoint_is_scored_on_the_configured_starts() {
        let c = config("cartpole", "");
        let dir = stored_policy(&CartPole::new(), "cartpole");
        let settings = c.evaluation.clone().expect("evaluation");
        let a = evaluate_checkpoint(&c, &settings, 1, &dir, 500).expect("evaluation");
        assert_eq!((a.version, a.env_steps, a.episodes.returns.len()), (1, 500, 4));
        // CartPole pays 1 per step and has no outcome.
        assert_eq!(a.episodes.returns, a.episodes.lengths.iter().map(|&l| l as f64).collect::<Vec<_>>());
        assert_eq!((a.episodes.successes.clone(), a.score(CheckpointScore::SuccessRate)), (None, 0.0));
        assert_eq!(a.score(CheckpointScore::MeanReturn), a.episodes.mean);
        let policy = Policy::load(&dir).expect("load");
        assert_eq!(evaluate_policy(&mut CartPole::new(), &policy, 4, 7).expect("same"), a.episodes);
        assert_ne!(evaluate_policy(&mut CartPole::new(), &policy, 4, 8).expect("other").returns, a.episodes.returns);
        // A policy of another environment is refused by name.
        let pendulum = config("pendulum", "");
        let err = evaluate_checkpoint(&pendulum, &settings, 1, &dir, 500).unwrap_err();
        assert!(err.to_string().contains("version 1") && err.to_string().contains("observation"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A glide evaluation counts the configured success (lined up), at the curriculum's
    /// final settings.
    #[test]
    fn a_glide_evaluation_flies_the_final_phase_and_reports_its_outcomes() {
        let c = config("glide", "[curriculum]\nphases = [{ name = \"near\", settings = { spawn_radius_km = 0.5 } }, { name = \"far\", settings = { spawn_radius_km = 3.0 } }]\n");
        let EnvSpec::Glide { glide } = &c.env else { panic!("glide") };
        let dir = stored_policy(&GlideEnv::new(glide.clone()).expect("env"), "glide");
        let settings = EvaluationConfig { episodes: 3, ..c.evaluation.clone().expect("evaluation") };
        let r = evaluate_checkpoint(&c, &settings, 1, &dir, 0).expect("evaluation");
        assert_eq!(r.episodes.successes.as_ref().map(Vec::len), Some(3));
        // The same episodes flown by hand in the final phase's settings.
        let mut env = GlideEnv::new(glide.clone()).expect("env");
        env.apply_settings(&std::collections::BTreeMap::from([("spawn_radius_km".to_owned(), 3.0)])).expect("settings");
        let policy = Policy::load(&dir).expect("load");
        let by_hand = glidepath_actor::demo::evaluate::<std::io::Cursor<Vec<u8>>>(&mut env, 3, settings.seed, None, |_, obs| {
            policy.act(obs, &mut policy.initial_state(), false, true, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0)).map_err(|e| e.to_string())
        })
        .expect("flights");
        assert_eq!(r.episodes.successes, Some(by_hand.iter().map(|f| f.metrics.success).collect()));
        assert_eq!(r.episodes.returns, by_hand.iter().map(|f| f.metrics.episode_return).collect::<Vec<_>>());
        let _ = std::fs::remove_dir_all(&dir);
    }

    fn wait(e: &mut Evaluator) -> (u64, Result<EvaluationResult, EvaluationError>) {
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
        loop {
            if let Some(done) = e.finished() {
                return done;
            }
            assert!(std::time::Instant::now() < deadline, "no evaluation result within 60 s");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }

    #[test]
    fn evaluations_fall_due_every_n_steps_one_at_a_time() {
        let c = config("cartpole", "");
        let dir = stored_policy(&CartPole::new(), "due");
        let mut e = Evaluator::spawn(&c, 250).expect("spawn").expect("configured");
        assert!(!e.due(299) && e.due(300), "a resumed job evaluates at the next multiple");
        e.start(1, dir.clone(), 310).expect("start");
        assert!(!e.due(1000), "one at a time");
        let (version, result) = wait(&mut e);
        assert_eq!((version, result.expect("evaluates").env_steps), (1, 310));
        assert!(!e.due(399) && e.due(400));
        e.start(2, dir.join("missing"), 400).expect("start");
        let (version, result) = wait(&mut e);
        assert!(version == 2 && result.unwrap_err().to_string().contains("version 2"));
        assert!(Evaluator::spawn(&RunConfig { evaluation: None, ..c }, 0).expect("spawn").is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
