//! A job's live state on the coordinator and the gRPC `glidepath.v1.Coordinator`
//! service over it: actors register and beat (reporting steps and finished episodes,
//! receiving the curriculum's settings and the order to stop), the learner reports its
//! progress, and `Status` answers `coordinator status`.

use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use glidepath_proto::v1::coordinator_server::{Coordinator, CoordinatorServer};
use glidepath_proto::v1::{Accounting, ActorStatus, EpisodeSummary, Heartbeat, HeartbeatReply, JobStatus, LearnerReply, LearnerReport, RegisterActor, Registration, ReplayState, Restarts, StatusRequest};
use serde::{Deserialize, Serialize};
use tonic::{Request, Response, Status};

use crate::config::{CheckpointScore, Pacing};
use crate::curriculum::{Curriculum, CurriculumState};

/// The processes `coordinator up` supervises.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    Actor,
    Learner,
    Replay,
}

/// An actor that has not beaten for this long is counted dead.
pub const HEARTBEAT_TIMEOUT: Duration = Duration::from_secs(10);

#[derive(Clone, Debug)]
struct ActorRecord {
    last_beat: Instant,
    produced: u64,
    sent: u64,
    policy_version: u64,
    waiting_for_policy: bool,
    alive: bool,
    /// Its process has exited (it can never beat again); otherwise an actor counted dead
    /// by the heartbeat timeout — stopped, stalled or cut off — that beats again is
    /// counted alive again, so what it sends later is not counted lost as well.
    exited: bool,
    /// It said goodbye (a last beat) after sending everything.
    left: bool,
}

/// The replay processes of this job that died (the coordinator restarted them): what
/// they had accounted for at their last report.
#[derive(Clone, Debug, Default)]
struct EarlierReplays {
    count: u32,
    /// Their ledgers summed; what they held (`buffered`) is lost with them.
    accounting: Accounting,
    /// Per actor: up to where in its stream the latest of them that heard it had received.
    end_by_actor: BTreeMap<String, u64>,
}

/// Up to where in an actor's stream a replay process has received, if it heard from it.
fn received_up_to(r: &ReplayState, actor_id: &str) -> Option<u64> {
    let received = r.received_by_actor.get(actor_id)?;
    Some(r.first_position_by_actor.get(actor_id).copied().unwrap_or(0) + received + r.skipped_by_actor.get(actor_id).copied().unwrap_or(0))
}

impl EarlierReplays {
    /// A replay process's losses, given the ones before it: transitions of each actor it
    /// never received before the first frame it heard from it — sent while a predecessor
    /// was down, or, with no predecessor, before it received — and frames it missed
    /// after that one. Returns (replay restart, undelivered).
    fn losses_of(&self, r: &ReplayState) -> (u64, u64) {
        let before: u64 = r.first_position_by_actor.iter().map(|(id, first)| first.saturating_sub(self.end_by_actor.get(id).copied().unwrap_or(0))).sum();
        let skipped: u64 = r.skipped_by_actor.values().sum();
        if self.count > 0 { (before, skipped) } else { (0, before + skipped) }
    }

    /// Add a replay process that died, as last reported.
    fn retire(&mut self, r: &ReplayState) {
        let (restart, undelivered) = self.losses_of(r);
        let a = r.accounting.unwrap_or_default();
        self.accounting.add(&Accounting { produced: 0, buffered: 0, dropped_replay_restart: a.buffered + restart, dropped_undelivered: undelivered, ..a });
        for id in r.received_by_actor.keys() {
            if let Some(end) = received_up_to(r, id) {
                self.end_by_actor.insert(id.clone(), end);
            }
        }
        self.count += 1;
    }
}

/// What survives a restart of the coordinator (written to the run directory).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JobProgress {
    pub curriculum: CurriculumState,
    /// Environment steps of actors of earlier runs of this job (before a resume).
    pub earlier_env_steps: u64,
    pub episodes: u64,
    pub next_actor_index: u32,
}

pub struct JobState {
    job_id: String,
    run_config: String,
    curriculum: Option<Curriculum>,
    progress: JobProgress,
    actors: BTreeMap<String, ActorRecord>,
    /// Return and success of the latest episodes (success window).
    recent: VecDeque<(f64, bool, u32)>,
    success_window: usize,
    /// Episodes the return target averages over.
    return_window: usize,
    learner: LearnerReport,
    replay: Option<ReplayState>,
    earlier_replays: EarlierReplays,
    restarts: Restarts,
    rates: Rates,
    finished: Option<String>,
    /// (policy version, score) of versions whose episodes arrived since the last take.
    scores: BTreeMap<u64, f64>,
    /// How actors are told to pace themselves in heartbeat replies.
    pacing: Pacing,
    score: CheckpointScore,
}

/// Episodes a version's score averages over (the latest, ending with its own); no score
/// before `SCORE_MIN_EPISODES` episodes have ended.
pub const SCORE_WINDOW: usize = 20;
pub const SCORE_MIN_EPISODES: usize = 5;

/// Rates over a sliding window: heartbeats and learner reports arrive every 0.5–1 s, so
/// shorter windows would alternate between bursts and zeros.
const RATE_WINDOW: Duration = Duration::from_secs(5);

#[derive(Default)]
struct Rates {
    samples: VecDeque<(Instant, u64, u64)>,
    steps_per_second: f64,
    updates_per_second: f64,
    /// The first tick's (time, steps) and the latest time the steps grew: the mean over
    /// the job stops at its last step, not when the coordinator stops.
    first: Option<(Instant, u64)>,
    last_step_at: Option<Instant>,
    mean_steps_per_second: f64,
}

impl JobState {
    pub fn new(job_id: &str, run_config: String, curriculum: Option<Curriculum>, progress: JobProgress, success_window: usize) -> Self {
        Self {
            job_id: job_id.to_owned(),
            run_config,
            curriculum,
            progress,
            actors: BTreeMap::new(),
            recent: VecDeque::new(),
            success_window,
            return_window: 5,
            learner: LearnerReport::default(),
            replay: None,
            earlier_replays: EarlierReplays::default(),
            restarts: Restarts::default(),
            rates: Rates::default(),
            finished: None,
            scores: BTreeMap::new(),
            pacing: Pacing::Unpaced,
            score: CheckpointScore::MeanReturn,
        }
    }

    /// Pace the actors as `pacing` says, in every heartbeat reply.
    pub fn with_pacing(mut self, pacing: Pacing) -> Self {
        self.pacing = pacing;
        self
    }

    /// Average the return target over `window` episodes (5 unless set).
    pub fn with_return_window(mut self, window: usize) -> Self {
        self.return_window = window;
        self
    }

    /// Score policy versions by `score` (the mean return unless set).
    pub fn with_score(mut self, score: CheckpointScore) -> Self {
        self.score = score;
        self
    }

    pub fn env_steps(&self) -> u64 {
        self.progress.earlier_env_steps + self.actors.iter().map(|(id, a)| self.produced_by(id, a)).sum::<u64>()
    }

    /// Up to where in an actor's stream the replay processes have received (refused
    /// frames and frames skipped in between included): what it delivered.
    fn delivered_by(&self, actor_id: &str) -> u64 {
        self.replay.as_ref().and_then(|r| received_up_to(r, actor_id)).or_else(|| self.earlier_replays.end_by_actor.get(actor_id).copied()).unwrap_or(0)
    }

    /// What an actor stepped: its last heartbeat's count, or what the replay received
    /// from it where that is more (an actor killed after sending, before its next beat).
    fn produced_by(&self, actor_id: &str, a: &ActorRecord) -> u64 {
        a.produced.max(self.delivered_by(actor_id))
    }

    pub fn progress(&self) -> JobProgress {
        JobProgress { earlier_env_steps: self.env_steps(), ..self.progress.clone() }
    }

    pub fn curriculum_phase(&self) -> u32 {
        self.progress.curriculum.phase
    }

    pub fn curriculum_state(&self) -> &CurriculumState {
        &self.progress.curriculum
    }

    fn settings(&self) -> Option<glidepath_proto::v1::CurriculumSettings> {
        self.curriculum.as_ref().map(|c| self.progress.curriculum.settings(c, self.env_steps()))
    }

    /// The curriculum's last phase (0 without a curriculum, the phase episodes report).
    fn final_phase(&self) -> u32 {
        self.curriculum.as_ref().map_or(0, |c| c.phases.len().saturating_sub(1) as u32)
    }

    /// Success rate over the window, counting only episodes of the curriculum's last
    /// phase (all episodes without a curriculum); `None` until the window is full.
    pub fn final_phase_success_rate(&self) -> Option<f64> {
        let last = self.final_phase();
        let eligible: Vec<bool> = self.recent.iter().filter(|e| self.curriculum.is_none() || e.2 == last).map(|e| e.1).collect();
        (eligible.len() >= self.success_window).then(|| eligible.iter().rev().take(self.success_window).filter(|&&s| s).count() as f64 / self.success_window as f64)
    }

    /// Mean return of the last return-window episodes of the curriculum's last phase;
    /// `None` until that many have ended.
    pub fn final_phase_mean_return(&self) -> Option<f64> {
        let (last, window) = (self.final_phase(), self.return_window);
        let returns: Vec<f64> = self.recent.iter().rev().filter(|e| self.curriculum.is_none() || e.2 == last).take(window).map(|e| e.0).collect();
        (window > 0 && returns.len() == window).then(|| returns.iter().sum::<f64>() / window as f64)
    }

    /// Scores of policy versions to record in the checkpoint store: a version's score is
    /// the mean return of the last [`SCORE_WINDOW`] (at least [`SCORE_MIN_EPISODES`])
    /// episodes of the curriculum's final phase when such an episode acted with it ended —
    /// training episodes, exploration noise included (no separate evaluation episodes are
    /// run, so no actor time is spent on them). Before the final phase, nothing is scored.
    pub fn take_scores(&mut self) -> BTreeMap<u64, f64> {
        std::mem::take(&mut self.scores)
    }

    /// An episode an actor reported: counted, kept for the success window, observed by
    /// the curriculum, and — one of the final phase's — the score of the version that
    /// acted in it.
    pub fn record_episode(&mut self, e: &EpisodeSummary) {
        let env_steps = self.env_steps();
        self.progress.episodes += 1;
        self.recent.push_back((e.episode_return, e.success, e.curriculum_phase));
        while self.recent.len() > self.success_window.max(self.return_window).max(100) {
            self.recent.pop_front();
        }
        if let Some(c) = &self.curriculum {
            self.progress.curriculum.observe(c, e, env_steps);
        }
        // Returns of easier phases do not compare with the final phase's: only its
        // episodes score versions.
        let last = self.final_phase();
        if e.curriculum_phase != last {
            return;
        }
        let window = match self.score {
            CheckpointScore::MeanReturn => SCORE_WINDOW,
            CheckpointScore::SuccessRate => self.success_window,
        };
        let latest: Vec<(f64, bool)> = self.recent.iter().rev().filter(|r| r.2 == last).take(window).map(|r| (r.0, r.1)).collect();
        if latest.len() >= SCORE_MIN_EPISODES {
            let n = latest.len() as f64;
            let score = match self.score {
                CheckpointScore::MeanReturn => latest.iter().map(|r| r.0).sum::<f64>() / n,
                CheckpointScore::SuccessRate => latest.iter().filter(|r| r.1).count() as f64 / n,
            };
            self.scores.insert(e.policy_version, score);
        }
    }

    pub fn finish(&mut self, reason: &str) {
        self.finished.get_or_insert_with(|| reason.to_owned());
    }

    pub fn finished(&self) -> Option<&str> {
        self.finished.as_deref()
    }

    /// The replay's latest report. One from another replay process (another
    /// incarnation: the coordinator restarted it) retires the previous one: its counts
    /// stay, what it held is counted lost with it.
    pub fn set_replay_state(&mut self, state: ReplayState) {
        if let Some(old) = self.replay.take_if(|old| old.incarnation != state.incarnation) {
            self.earlier_replays.retire(&old);
        }
        self.replay = Some(state);
    }

    /// Transitions the live actors of this run, and those that left having sent
    /// everything, have sent that the replay has not yet received (for draining it at the
    /// end; what a killed actor sent last may never arrive).
    pub fn undelivered_yet(&self) -> u64 {
        self.actors.iter().filter(|(_, a)| a.alive || a.left).map(|(id, a)| a.sent.saturating_sub(self.delivered_by(id))).sum()
    }

    pub fn actors_alive(&self) -> usize {
        self.actors.values().filter(|a| a.alive).count()
    }

    /// Mark actors silent for longer than the timeout as dead; returns their ids.
    pub fn reap(&mut self, now: Instant) -> Vec<String> {
        let mut dead = Vec::new();
        for (id, a) in &mut self.actors {
            if a.alive && now.duration_since(a.last_beat) > HEARTBEAT_TIMEOUT {
                a.alive = false;
                dead.push(id.clone());
            }
        }
        dead
    }

    /// Mark an actor dead at once (its process exited).
    pub fn actor_exited(&mut self, actor_id: &str) {
        if let Some(a) = self.actors.get_mut(actor_id) {
            a.alive = false;
            a.exited = true;
        }
    }

    /// Count an unexpected exit of a supervised process that is being restarted.
    pub fn count_restart(&mut self, role: Role) {
        let r = &mut self.restarts;
        match role {
            Role::Actor => r.actors += 1,
            Role::Learner => r.learner += 1,
            Role::Replay => r.replay += 1,
        }
    }

    /// Update rates; call a few times a second.
    pub fn tick(&mut self, now: Instant) {
        let (steps, updates) = (self.env_steps(), self.learner.gradient_steps);
        let r = &mut self.rates;
        if r.samples.back().is_some_and(|s| steps > s.1) {
            r.last_step_at = Some(now);
        }
        let (t0, s0) = *r.first.get_or_insert((now, steps));
        if let Some(dt) = r.last_step_at.map(|t| t.duration_since(t0).as_secs_f64()).filter(|dt| *dt > 0.0) {
            r.mean_steps_per_second = steps.saturating_sub(s0) as f64 / dt;
        }
        r.samples.push_back((now, steps, updates));
        while r.samples.len() > 2 && r.samples.front().is_some_and(|s| now.duration_since(s.0) > RATE_WINDOW) {
            r.samples.pop_front();
        }
        if let Some(&(t, s, u)) = r.samples.front() {
            let dt = now.duration_since(t).as_secs_f64();
            if dt > 0.0 {
                r.steps_per_second = steps.saturating_sub(s) as f64 / dt;
                r.updates_per_second = updates.saturating_sub(u) as f64 / dt;
            }
        }
    }

    pub fn accounting(&self) -> Accounting {
        let mut a = self.earlier_replays.accounting;
        a.add(&self.replay.as_ref().and_then(|r| r.accounting).unwrap_or_default());
        let (restart, undelivered) = self.replay.as_ref().map_or((0, 0), |r| self.earlier_replays.losses_of(r));
        a.dropped_replay_restart += restart;
        a.dropped_undelivered += undelivered;
        a.produced = self.actors.iter().map(|(id, r)| self.produced_by(id, r)).sum();
        // What an actor stepped after the last transition a replay received: lost with
        // the actor if it died, not delivered if it left having sent everything.
        let tail = |left: bool| -> u64 { self.actors.iter().filter(|(_, r)| !r.alive && r.left == left).map(|(id, r)| self.produced_by(id, r) - self.delivered_by(id)).sum() };
        a.dropped_actor_died = tail(false);
        a.dropped_undelivered += tail(true);
        a
    }

    /// Everything `coordinator status` and the progress display show.
    pub fn snapshot(&self) -> JobStatus {
        let n = self.recent.len().max(1) as f64;
        let mean_return = self.recent.iter().map(|e| e.0).sum::<f64>() / n;
        let success_rate = self.recent.iter().filter(|e| e.1).count() as f64 / n;
        JobStatus {
            job_id: self.job_id.clone(),
            env_steps: self.env_steps(),
            steps_per_second: self.rates.steps_per_second,
            mean_steps_per_second: self.rates.mean_steps_per_second,
            policy_version: self.learner.policy_version,
            learner_updates: self.learner.gradient_steps,
            curriculum: self.settings(),
            mean_return,
            success_rate,
            actors_alive: self.actors_alive() as u32,
            accounting: Some(self.accounting()),
            updates_per_second: self.rates.updates_per_second,
            episodes: self.progress.episodes,
            curriculum_history_steps: self.progress.curriculum.history.iter().map(|h| h.env_step).collect(),
            finished: self.finished.is_some(),
            finish_reason: self.finished.clone().unwrap_or_default(),
            restarts: Some(self.restarts),
            replay_ratio: self.learner.replay_ratio,
            actors: self
                .actors
                .iter()
                .map(|(id, a)| ActorStatus {
                    actor_id: id.clone(),
                    alive: a.alive,
                    silent_s: a.last_beat.elapsed().as_secs_f64(),
                    policy_version: a.policy_version,
                    transitions_produced: a.produced,
                })
                .collect(),
        }
    }
}

/// The service; clones share the state.
#[derive(Clone)]
pub struct CoordinatorService {
    state: Arc<Mutex<JobState>>,
}

impl CoordinatorService {
    pub fn new(state: JobState) -> Self {
        Self { state: Arc::new(Mutex::new(state)) }
    }

    pub fn lock(&self) -> MutexGuard<'_, JobState> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    pub fn grpc(&self) -> CoordinatorServer<Self> {
        CoordinatorServer::new(self.clone())
    }
}

#[tonic::async_trait]
impl Coordinator for CoordinatorService {
    async fn register(&self, request: Request<RegisterActor>) -> Result<Response<Registration>, Status> {
        let r = request.into_inner();
        if r.actor_id.is_empty() {
            return Err(Status::invalid_argument("actor_id is empty"));
        }
        let mut s = self.lock();
        if s.finished.is_some() {
            return Err(Status::failed_precondition("the job has finished"));
        }
        if s.actors.get(&r.actor_id).is_some_and(|a| a.alive) {
            return Err(Status::already_exists(format!("actor {} is already registered and alive", r.actor_id)));
        }
        let actor_index = s.progress.next_actor_index;
        s.progress.next_actor_index += 1;
        s.actors.insert(r.actor_id, ActorRecord { last_beat: Instant::now(), produced: 0, sent: 0, policy_version: 0, waiting_for_policy: false, alive: true, exited: false, left: false });
        Ok(Response::new(Registration { job_id: s.job_id.clone(), run_config: s.run_config.clone(), actor_index, curriculum: s.settings() }))
    }

    async fn beat(&self, request: Request<Heartbeat>) -> Result<Response<HeartbeatReply>, Status> {
        let b = request.into_inner();
        let mut guard = self.lock();
        let s = &mut *guard;
        let Some(a) = s.actors.get_mut(&b.actor_id) else {
            return Err(Status::not_found(format!("actor {} is not registered (register first)", b.actor_id)));
        };
        if a.exited {
            return Err(Status::failed_precondition(format!("actor {} was counted dead (no heartbeat for {HEARTBEAT_TIMEOUT:?}); register again", b.actor_id)));
        }
        // Counters only grow: a reordered old beat cannot take transitions back.
        a.produced = a.produced.max(b.transitions_produced);
        a.sent = a.sent.max(b.transitions_sent);
        a.policy_version = b.policy_version;
        a.waiting_for_policy = b.waiting_for_policy;
        a.last_beat = Instant::now();
        // A last beat: the actor has flushed everything and leaves the job.
        a.alive = !b.last;
        a.left = b.last;
        for e in &b.episodes {
            s.record_episode(e);
        }
        let steps_per_version = s.pacing.per_actor(s.actors_alive()).unwrap_or(0);
        Ok(Response::new(HeartbeatReply { curriculum: s.settings(), stop: s.finished.is_some(), steps_per_version }))
    }

    async fn status(&self, _: Request<StatusRequest>) -> Result<Response<JobStatus>, Status> {
        Ok(Response::new(self.lock().snapshot()))
    }

    async fn report_learner(&self, request: Request<LearnerReport>) -> Result<Response<LearnerReply>, Status> {
        let mut s = self.lock();
        s.learner = request.into_inner();
        Ok(Response::new(LearnerReply { stop: s.finished.is_some() }))
    }
}

/// `coordinator status`'s text.
pub fn render_status(s: &JobStatus) -> String {
    let a = s.accounting.unwrap_or_default();
    let c = s.curriculum.clone().unwrap_or_default();
    let state = if s.finished { format!("finished ({})", s.finish_reason) } else { "running".to_owned() };
    let r = s.restarts.unwrap_or_default();
    // Actors that lag: silent for over two heartbeats, or acting with an old policy.
    let lagging: String = s
        .actors
        .iter()
        .filter(|x| x.alive && (x.silent_s > 1.0 || x.policy_version + 2 < s.policy_version))
        .map(|x| format!("\n\x20 {}: silent {:.1} s, policy v{} (learner v{})", x.actor_id, x.silent_s, x.policy_version, s.policy_version))
        .collect();
    let mut text = format!(
        "job {job}: {state}\n\
         env steps        {steps} ({sps:.0}/s now, {mean_sps:.0}/s over the run), {episodes} episodes, {alive} actors alive\n\
         learner          {updates} updates ({ups:.1}/s), policy version {version}, replay ratio {ratio:.2}\n\
         curriculum       phase {phase}: {name} (phase changes at steps {history:?})\n\
         last episodes    mean return {ret:.1}, success {success:.1} %\n\
         transitions      produced {produced}\n\
         \x20 consumed       {consumed} ({behind} collected by a policy behind the learner's)\n\
         \x20 buffered       {buffered}\n\
         \x20 dropped        stale {stale}, overflow {overflow}, actor died {died}, malformed {malformed}, replay restart {restart}, undelivered {undelivered}\n\
         \x20 in flight      {in_flight}\n\
         restarts         actors {ra}, learner {rl}, replay {rr}",
        job = s.job_id,
        steps = s.env_steps,
        sps = s.steps_per_second,
        mean_sps = s.mean_steps_per_second,
        episodes = s.episodes,
        alive = s.actors_alive,
        updates = s.learner_updates,
        ups = s.updates_per_second,
        version = s.policy_version,
        ratio = s.replay_ratio,
        phase = c.phase,
        name = c.phase_name,
        history = s.curriculum_history_steps,
        ret = s.mean_return,
        success = 100.0 * s.success_rate,
        produced = a.produced,
        consumed = a.consumed,
        behind = a.consumed_behind,
        buffered = a.buffered,
        stale = a.dropped_stale,
        overflow = a.dropped_overflow,
        died = a.dropped_actor_died,
        malformed = a.dropped_malformed,
        restart = a.dropped_replay_restart,
        undelivered = a.dropped_undelivered,
        in_flight = a.in_flight(),
        ra = r.actors,
        rl = r.learner,
        rr = r.replay,
    );
    if !lagging.is_empty() {
        text += &format!("\nlagging actors{lagging}");
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curriculum::{Advance, Phase};

    #[tokio::test]
    async fn a_silent_actor_is_counted_dead_until_it_beats_again_and_an_exited_one_for_good() {
        let service = CoordinatorService::new(JobState::new("t", String::new(), None, JobProgress::default(), 100));
        for id in ["stalled", "killed"] {
            service.register(Request::new(RegisterActor { actor_id: id.into(), ..Default::default() })).await.expect("register");
        }
        let beat = |id: &str, produced: u64, sent: u64| Heartbeat { actor_id: id.into(), transitions_produced: produced, transitions_sent: sent, ..Default::default() };
        service.beat(Request::new(beat("stalled", 100, 64))).await.expect("beat");
        service.beat(Request::new(beat("killed", 50, 0))).await.expect("beat");
        // The replay received one more frame from the killed actor than its last beat said.
        service.lock().set_replay_state(ReplayState { received_by_actor: [("killed".to_owned(), 64)].into(), ..Default::default() });
        service.lock().actor_exited("killed");
        let dead = service.lock().reap(Instant::now() + HEARTBEAT_TIMEOUT + Duration::from_secs(1));
        assert_eq!(dead, vec!["stalled".to_owned()]);
        let a = service.lock().accounting();
        // produced = 100 + max(50, 64); lost: the stalled one's 100 not received, none of the killed one's.
        assert_eq!((a.produced, a.dropped_actor_died, service.lock().actors_alive()), (164, 100, 0), "{a:?}");
        service.beat(Request::new(beat("stalled", 128, 128))).await.expect("a stalled actor that beats again is taken back");
        let a = service.lock().accounting();
        assert_eq!((a.produced, a.dropped_actor_died, service.lock().actors_alive()), (192, 0, 1), "{a:?}");
        assert!(service.beat(Request::new(beat("killed", 64, 64))).await.is_err(), "an exited actor's id stays dead");
    }

    #[tokio::test]
    async fn heartbeat_replies_share_the_pace_among_the_actors_alive() {
        let service = CoordinatorService::new(JobState::new("t", String::new(), None, JobProgress::default(), 100).with_pacing(Pacing::Shared(100)));
        let beat = |id: &str| Heartbeat { actor_id: id.into(), ..Default::default() };
        service.register(Request::new(RegisterActor { actor_id: "a".into(), ..Default::default() })).await.expect("register");
        assert_eq!(service.beat(Request::new(beat("a"))).await.expect("beat").into_inner().steps_per_version, 100, "one actor takes the whole share");
        for id in ["b", "c"] {
            service.register(Request::new(RegisterActor { actor_id: id.into(), ..Default::default() })).await.expect("register");
        }
        // Three actors: 34 each (rounded up, so the learner is never left waiting).
        assert_eq!(service.beat(Request::new(beat("b"))).await.expect("beat").into_inner().steps_per_version, 34);
        service.lock().actor_exited("c");
        assert_eq!(service.beat(Request::new(beat("a"))).await.expect("beat").into_inner().steps_per_version, 50, "a departed actor's share goes to the others");
        let fixed = CoordinatorService::new(JobState::new("t", String::new(), None, JobProgress::default(), 100).with_pacing(Pacing::PerActor(64)));
        let unpaced = CoordinatorService::new(JobState::new("t", String::new(), None, JobProgress::default(), 100));
        for (service, expected) in [(fixed, 64), (unpaced, 0)] {
            for id in ["a", "b"] {
                service.register(Request::new(RegisterActor { actor_id: id.into(), ..Default::default() })).await.expect("register");
            }
            assert_eq!(service.beat(Request::new(beat("a"))).await.expect("beat").into_inner().steps_per_version, expected);
        }
    }

    #[tokio::test]
    async fn a_restarted_replay_counts_what_the_dead_one_held_and_what_was_sent_meanwhile_as_lost() {
        let service = CoordinatorService::new(JobState::new("t", String::new(), None, JobProgress::default(), 100));
        for id in ["a", "b"] {
            service.register(Request::new(RegisterActor { actor_id: id.into(), ..Default::default() })).await.expect("register");
        }
        let beat = |id: &str, n: u64| Heartbeat { actor_id: id.into(), transitions_produced: n, transitions_sent: n, ..Default::default() };
        let map = |v: &[(&str, u64)]| v.iter().map(|(k, n)| ((*k).to_owned(), *n)).collect();
        let replay = |incarnation, consumed, buffered, received: &[(&str, u64)], first: &[(&str, u64)], skipped: &[(&str, u64)]| ReplayState {
            incarnation,
            accounting: Some(Accounting { consumed, buffered, ..Default::default() }),
            received_by_actor: map(received),
            first_position_by_actor: map(first),
            skipped_by_actor: map(skipped),
            ..Default::default()
        };
        // The first replay took a's first 80 transitions and b's 60, and trained on 100.
        service.lock().set_replay_state(replay(1, 100, 40, &[("a", 80), ("b", 60)], &[("a", 0), ("b", 0)], &[]));
        service.beat(Request::new(beat("a", 100))).await.expect("beat");
        service.beat(Request::new(beat("b", 60))).await.expect("beat");
        assert_eq!(service.lock().accounting().in_flight(), 20, "a's last 20 are on the way");
        // It died. Its successor first heard a at 120 (80 … 120 went to the dead one or to
        // no one), b where it left off, and missed one 8-transition frame of b's later; c
        // joined while it was down.
        service.register(Request::new(RegisterActor { actor_id: "c".into(), ..Default::default() })).await.expect("register");
        service.lock().set_replay_state(replay(2, 0, 74, &[("a", 30), ("b", 20), ("c", 24)], &[("a", 120), ("b", 60), ("c", 16)], &[("b", 8)]));
        service.beat(Request::new(beat("a", 150))).await.expect("beat");
        service.beat(Request::new(beat("b", 88))).await.expect("beat");
        service.beat(Request::new(beat("c", 40))).await.expect("beat");
        let a = service.lock().accounting();
        assert_eq!((a.produced, a.consumed, a.buffered), (278, 100, 74), "{a:?}");
        // Lost with the restart: the 40 the dead replay held, a's 40 and c's 16.
        assert_eq!((a.dropped_replay_restart, a.dropped_undelivered), (96, 8), "{a:?}");
        assert_eq!(a.in_flight(), 0, "{a:?}");
        assert_eq!(service.lock().undelivered_yet(), 0);
        // The same replay reporting again changes nothing.
        service.lock().set_replay_state(replay(2, 0, 74, &[("a", 30), ("b", 20), ("c", 24)], &[("a", 120), ("b", 60), ("c", 16)], &[("b", 8)]));
        assert_eq!(service.lock().accounting(), a);
    }

    #[tokio::test]
    async fn the_run_mean_rate_counts_the_pauses_the_recent_rate_leaves_out() {
        let service = CoordinatorService::new(JobState::new("t", String::new(), None, JobProgress::default(), 100));
        service.register(Request::new(RegisterActor { actor_id: "a".into(), ..Default::default() })).await.expect("register");
        let beat = |n: u64| Heartbeat { actor_id: "a".into(), transitions_produced: n, ..Default::default() };
        // Bursts of 1,000 steps in one second, then 9 s of waiting for an update, twice.
        let t0 = Instant::now();
        let at = |s: f64| t0 + Duration::from_secs_f64(s);
        for (time, produced) in [(0.0, 0), (1.0, 1_000), (10.0, 1_000), (11.0, 2_000)] {
            service.beat(Request::new(beat(produced))).await.expect("beat");
            service.lock().tick(at(time));
        }
        let s = service.lock().snapshot();
        assert!((s.mean_steps_per_second - 2_000.0 / 11.0).abs() < 1e-6, "{}", s.mean_steps_per_second);
        assert!(s.steps_per_second > 5.0 * s.mean_steps_per_second, "the recent rate sees only the burst: {}", s.steps_per_second);
        // After the last step the mean stays what the run did.
        service.lock().tick(at(30.0));
        assert!((service.lock().snapshot().mean_steps_per_second - 2_000.0 / 11.0).abs() < 1e-6);
        assert!(render_status(&service.lock().snapshot()).contains("182/s over the run"));
    }

    #[tokio::test]
    async fn only_final_phase_episodes_score_versions() {
        let phase = |name: &str, advance| Phase { name: name.into(), settings: Default::default(), advance, anneal_steps: 0, fall_back: None };
        // Two phases; the first advances after two episodes with any return.
        let curriculum = Curriculum { phases: vec![phase("easy", Some(Advance::MeanReturnAbove(f64::MIN))), phase("hard", None)], window: 2 };
        let service = CoordinatorService::new(JobState::new("t", String::new(), Some(curriculum), JobProgress::default(), 100));
        service.register(Request::new(RegisterActor { actor_id: "a".into(), ..Default::default() })).await.expect("register");
        let beat = |version: u64, phase: u32, episode_return: f64, n: usize| Heartbeat {
            actor_id: "a".into(),
            episodes: vec![EpisodeSummary { policy_version: version, curriculum_phase: phase, episode_return, ..Default::default() }; n],
            ..Default::default()
        };
        // Easy-phase episodes with high returns score nothing, however many.
        service.beat(Request::new(beat(1, 0, 100.0, 10))).await.expect("beat");
        assert!(service.lock().take_scores().is_empty());
        // Final-phase episodes score from the fifth on, averaging final-phase returns only.
        service.beat(Request::new(beat(2, 1, -10.0, 4))).await.expect("beat");
        assert!(service.lock().take_scores().is_empty(), "fewer than SCORE_MIN_EPISODES");
        service.beat(Request::new(beat(3, 1, -20.0, 1))).await.expect("beat");
        assert_eq!(service.lock().take_scores(), BTreeMap::from([(3, -12.0)]));
    }

    #[tokio::test]
    async fn success_rate_scoring_ranks_versions_by_successes_not_returns() {
        let service = CoordinatorService::new(
            JobState::new("t", String::new(), None, JobProgress::default(), 10).with_score(CheckpointScore::SuccessRate),
        );
        service.register(Request::new(RegisterActor { actor_id: "a".into(), ..Default::default() })).await.expect("register");
        let episode = |version: u64, episode_return: f64, success: bool| EpisodeSummary { policy_version: version, episode_return, success, ..Default::default() };
        let beat = |episodes: Vec<EpisodeSummary>| Heartbeat { actor_id: "a".into(), episodes, ..Default::default() };
        // Version 1 earns high returns and fails; version 2 lower returns and succeeds.
        service.beat(Request::new(beat(vec![episode(1, 50.0, false); 10]))).await.expect("beat");
        service.beat(Request::new(beat(vec![episode(2, 5.0, true); 5]))).await.expect("beat");
        // Each score is the success share of the latest 10 (the success window) episodes.
        assert_eq!(service.lock().take_scores(), BTreeMap::from([(1, 0.0), (2, 0.5)]));
    }

    /// Paper 003's stop rule: the mean return of the last five episodes, none before five.
    #[tokio::test]
    async fn the_return_target_averages_the_latest_episodes_of_the_window() {
        let service = CoordinatorService::new(JobState::new("t", String::new(), None, JobProgress::default(), 100).with_return_window(5));
        service.register(Request::new(RegisterActor { actor_id: "a".into(), ..Default::default() })).await.expect("register");
        let episode = |episode_return: f64| EpisodeSummary { policy_version: 1, episode_return, ..Default::default() };
        let beat = |returns: &[f64]| Heartbeat { actor_id: "a".into(), episodes: returns.iter().map(|&r| episode(r)).collect(), ..Default::default() };
        service.beat(Request::new(beat(&[-1000.0, -40.0, -40.0, -40.0]))).await.expect("beat");
        assert_eq!(service.lock().final_phase_mean_return(), None, "four of five episodes");
        service.beat(Request::new(beat(&[-40.0]))).await.expect("beat");
        assert_eq!(service.lock().final_phase_mean_return(), Some(-232.0));
        service.beat(Request::new(beat(&[-10.0]))).await.expect("beat");
        assert_eq!(service.lock().final_phase_mean_return(), Some(-34.0), "the oldest episode left the window");
    }
}
