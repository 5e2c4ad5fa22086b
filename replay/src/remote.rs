//! The replay service as its own process: [`ReplayServer`] takes frames from the
//! transport on a thread of its own and answers the learner's gRPC calls
//! (`glidepath.v1.Replay`: Sample, UpdatePriorities, State, NextRollout,
//! Demonstrations); [`RemoteReplay`] is the
//! learner's side, a blocking [`ReplayAccess`] over that service.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use glidepath_proto::transport::{FrameReceiver, TransportError};
use glidepath_proto::v1::replay_client::ReplayClient;
use glidepath_proto::v1::replay_server::{Replay, ReplayServer as ReplayGrpc};
use glidepath_proto::v1::{DemonstrationsReply, DemonstrationsRequest, PriorityUpdate, ReplayState, ReplayStateRequest, RolloutReply, RolloutRequest, SampleRequest, SampledBatch, TransitionBatch};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tonic::transport::{Channel, Endpoint};
use tonic::{Request, Response, Status};

use crate::access::{AccessError, Pumped, ReplayAccess, ReplayProgress};
use crate::buffer::{Batch, ReplayError};
use crate::demonstrations::Demonstrations;
use crate::service::{Ingested, ReplayService};

/// The replay service shared by the frame pump and the gRPC handlers.
#[derive(Clone)]
pub struct ReplayServer {
    service: Arc<Mutex<ReplayService>>,
    /// Drawn at start: tells the coordinator and the learner that a replay restarted.
    incarnation: u64,
}

impl ReplayServer {
    pub fn new(service: ReplayService) -> Self {
        Self { service: Arc::new(Mutex::new(service)), incarnation: rand::random::<u64>().max(1) }
    }

    pub fn incarnation(&self) -> u64 {
        self.incarnation
    }

    fn lock(&self) -> MutexGuard<'_, ReplayService> {
        self.service.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Ingest frames from `receiver` on a new thread until `stop` is set. Refused frames
    /// are counted by the service's ledger; `on_rejected` hears of each (for logging).
    pub fn pump(&self, mut receiver: Box<dyn FrameReceiver>, stop: Arc<AtomicBool>, mut on_rejected: impl FnMut(&glidepath_proto::wire::Rejection) + Send + 'static) -> JoinHandle<Result<(), TransportError>> {
        let server = self.clone();
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                receiver.receive(Duration::from_millis(100), &mut |frame| {
                    if let Ingested::Rejected(r) = server.lock().ingest(frame) {
                        on_rejected(&r);
                    }
                })?;
            }
            Ok(())
        })
    }

    pub fn state(&self) -> ReplayState {
        self.state_of(&self.lock())
    }

    fn state_of(&self, service: &ReplayService) -> ReplayState {
        service.state(self.incarnation)
    }

    /// The gRPC service for a `tonic` server.
    pub fn grpc(&self) -> ReplayGrpc<Self> {
        // Sampled batches of large observations pass the 4 MiB default.
        ReplayGrpc::new(self.clone()).max_decoding_message_size(64 << 20).max_encoding_message_size(64 << 20)
    }
}

fn status_of(e: ReplayError) -> Status {
    match e {
        ReplayError::Config { .. } => Status::failed_precondition(e.to_string()),
        other => Status::invalid_argument(other.to_string()),
    }
}

#[tonic::async_trait]
impl Replay for ReplayServer {
    async fn sample(&self, request: Request<SampleRequest>) -> Result<Response<SampledBatch>, Status> {
        let r = request.into_inner();
        if r.incarnation != 0 && r.incarnation != self.incarnation {
            return Err(Status::aborted(format!("this replay process ({:016x}) is not the one the learner last heard from ({:016x}): it restarted", self.incarnation, r.incarnation)));
        }
        let service = self.lock();
        let b = service.sample(r.batch_size as usize, r.beta, &mut ChaCha8Rng::seed_from_u64(r.seed)).map_err(status_of)?;
        Ok(Response::new(SampledBatch {
            len: b.indices.len() as u32,
            indices: b.indices.iter().map(|&i| i as u64).collect(),
            obs: b.obs,
            actions: b.actions,
            rewards: b.rewards,
            next_obs: b.next_obs,
            terminated: b.terminated,
            discounts: b.discounts,
            weights: b.weights,
            state: Some(self.state_of(&service)),
        }))
    }

    async fn update_priorities(&self, request: Request<PriorityUpdate>) -> Result<Response<ReplayState>, Status> {
        let r = request.into_inner();
        let indices: Vec<usize> = r.indices.iter().map(|&i| usize::try_from(i).unwrap_or(usize::MAX)).collect();
        let mut service = self.lock();
        // Priorities of transitions sampled from an earlier replay process: that ring is gone.
        if r.incarnation == self.incarnation {
            service.update_priorities(&indices, &r.td_errors).map_err(status_of)?;
        }
        Ok(Response::new(self.state_of(&service)))
    }

    async fn next_rollout(&self, request: Request<RolloutRequest>) -> Result<Response<RolloutReply>, Status> {
        let mut service = self.lock();
        service.set_policy_version(request.into_inner().learner_version);
        let batch = service.next_rollout();
        Ok(Response::new(RolloutReply { batch, state: Some(self.state_of(&service)) }))
    }

    async fn demonstrations(&self, _: Request<DemonstrationsRequest>) -> Result<Response<DemonstrationsReply>, Status> {
        let mcap = match self.lock().demonstrations() {
            Some(d) => Some(d.to_mcap().map_err(|e| Status::internal(format!("cannot encode the demonstrations: {e}")))?),
            None => None,
        };
        Ok(Response::new(DemonstrationsReply { mcap }))
    }

    async fn state(&self, _: Request<ReplayStateRequest>) -> Result<Response<ReplayState>, Status> {
        // `produced` is the actors' count: the coordinator, which hears their heartbeats,
        // fills it in.
        Ok(Response::new(self.state()))
    }
}

/// The learner's blocking handle on a replay process. A replay that becomes unreachable
/// (restarted by the coordinator, say) is waited for up to the connection's patience;
/// calls made meanwhile fail with [`AccessError::Reconnected`] once it answers again, and
/// [`ReplayProgress::incarnation`] tells the learner that its contents started afresh.
pub struct RemoteReplay {
    runtime: tokio::runtime::Runtime,
    client: ReplayClient<Channel>,
    endpoint: String,
    progress: ReplayProgress,
    patience: Duration,
    /// Set when the learner is told to stop: waiting for the replay ends at once.
    interrupt: Option<Arc<AtomicBool>>,
}

/// Whether a failed call means the replay process is not there (down, restarting, or
/// the connection cut), as opposed to a refusal by a running replay.
fn unreachable(status: &Status) -> bool {
    matches!(status.code(), tonic::Code::Unavailable | tonic::Code::Unknown | tonic::Code::Cancelled)
}

/// Whether a replay answered that it is not the process the learner knew (it restarted).
fn restarted(status: &Status) -> bool {
    status.code() == tonic::Code::Aborted
}

impl RemoteReplay {
    /// Connect to the replay service at `endpoint` (e.g. `http://127.0.0.1:50052`),
    /// retrying for up to `patience` while it starts — and later, whenever it becomes
    /// unreachable, waiting as long for it to come back.
    pub fn connect(endpoint: &str, patience: Duration) -> Result<Self, AccessError> {
        let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().map_err(|e| AccessError::Malformed(format!("cannot start a runtime: {e}")))?;
        let connect = |source| AccessError::Connect { endpoint: endpoint.to_owned(), source };
        let target = Endpoint::from_shared(endpoint.to_owned()).map_err(connect)?;
        let deadline = std::time::Instant::now() + patience;
        let channel = runtime.block_on(async {
            loop {
                match target.connect().await {
                    Ok(c) => return Ok(c),
                    Err(e) if std::time::Instant::now() >= deadline => return Err(connect(e)),
                    Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
                }
            }
        })?;
        let client = ReplayClient::new(channel).max_decoding_message_size(64 << 20).max_encoding_message_size(64 << 20);
        Ok(Self { runtime, client, endpoint: endpoint.to_owned(), progress: ReplayProgress::default(), patience, interrupt: None })
    }

    /// Stop waiting for an unreachable replay as soon as `flag` is set (a learner told to
    /// stop — SIGTERM — must not wait out the patience first).
    pub fn interrupted_by(mut self, flag: Arc<AtomicBool>) -> Self {
        self.interrupt = Some(flag);
        self
    }

    /// The error for a failed call: a refusal as it came, or — where the replay was
    /// unreachable, or answered that it restarted — [`AccessError::Reconnected`] once it
    /// answers again (its progress re-read), or the last failure when it stays away past
    /// the patience.
    fn failed(&mut self, status: Status) -> AccessError {
        if !unreachable(&status) && !restarted(&status) {
            return AccessError::Rpc { endpoint: self.endpoint.clone(), status: Box::new(status) };
        }
        let deadline = std::time::Instant::now() + self.patience;
        let mut last = status;
        while std::time::Instant::now() < deadline && !self.interrupt.as_ref().is_some_and(|f| f.load(Ordering::Relaxed)) {
            let mut client = self.client.clone();
            match self.runtime.block_on(async move {
                tokio::time::sleep(Duration::from_millis(100)).await;
                client.state(ReplayStateRequest {}).await
            }) {
                Ok(state) => {
                    self.note(Some(&state.into_inner()));
                    return AccessError::Reconnected { endpoint: self.endpoint.clone() };
                }
                Err(s) if unreachable(&s) => last = s,
                Err(s) => return AccessError::Rpc { endpoint: self.endpoint.clone(), status: Box::new(s) },
            }
        }
        AccessError::Rpc { endpoint: self.endpoint.clone(), status: Box::new(last) }
    }

    fn note(&mut self, state: Option<&ReplayState>) {
        if let Some(s) = state {
            self.progress = ReplayProgress { received: s.received, stored: s.stored as usize, incarnation: s.incarnation };
        }
    }
}

impl ReplayAccess for RemoteReplay {
    fn pump(&mut self, wait: Duration) -> Result<Pumped, AccessError> {
        let mut client = self.client.clone();
        let state = self.runtime.block_on(async move {
            tokio::time::sleep(wait).await;
            client.state(ReplayStateRequest {}).await
        });
        match state {
            Ok(state) => self.note(Some(&state.into_inner())),
            // Back after an outage: the progress is re-read, nothing else was asked.
            Err(s) => match self.failed(s) {
                AccessError::Reconnected { .. } => {}
                e => return Err(e),
            },
        }
        Ok(Pumped { progress: self.progress, ..Pumped::default() })
    }

    fn sample(&mut self, batch: usize, beta: f64, seed: u64) -> Result<Batch, AccessError> {
        let mut client = self.client.clone();
        let request = SampleRequest { batch_size: batch as u32, beta, seed, incarnation: self.progress.incarnation };
        let b = match self.runtime.block_on(client.sample(request)) {
            Ok(b) => b.into_inner(),
            Err(s) => return Err(self.failed(s)),
        };
        self.note(b.state.as_ref());
        let n = b.len as usize;
        if b.indices.len() != n || b.rewards.len() != n || b.terminated.len() != n || b.discounts.len() != n || b.weights.len() != n || b.obs.len() != b.next_obs.len() {
            return Err(AccessError::Malformed(format!("{n} transitions with arrays of other lengths")));
        }
        Ok(Batch {
            indices: b.indices.iter().map(|&i| i as usize).collect(),
            obs: b.obs,
            actions: b.actions,
            rewards: b.rewards,
            next_obs: b.next_obs,
            terminated: b.terminated,
            discounts: b.discounts,
            weights: b.weights,
        })
    }

    fn update_priorities(&mut self, indices: &[usize], td_errors: &[f32]) -> Result<(), AccessError> {
        let mut client = self.client.clone();
        let request = PriorityUpdate { indices: indices.iter().map(|&i| i as u64).collect(), td_errors: td_errors.to_vec(), incarnation: self.progress.incarnation };
        match self.runtime.block_on(client.update_priorities(request)) {
            Ok(state) => self.note(Some(&state.into_inner())),
            Err(s) => return Err(self.failed(s)),
        }
        Ok(())
    }

    fn next_rollout(&mut self, learner_version: u64) -> Result<Option<TransitionBatch>, AccessError> {
        let mut client = self.client.clone();
        let reply = match self.runtime.block_on(client.next_rollout(RolloutRequest { learner_version })) {
            Ok(r) => r.into_inner(),
            Err(s) => return Err(self.failed(s)),
        };
        self.note(reply.state.as_ref());
        // The replay process validated the frame when it arrived; the learner still checks
        // the shapes it relies on when it turns the batch into a rollout.
        Ok(reply.batch)
    }

    fn demonstrations(&mut self) -> Result<Option<Demonstrations>, AccessError> {
        let mut client = self.client.clone();
        let reply = match self.runtime.block_on(client.demonstrations(DemonstrationsRequest {})) {
            Ok(r) => r.into_inner(),
            Err(s) => return Err(self.failed(s)),
        };
        // Decoded with the same checks as a file from outside.
        Ok(reply.mcap.map(|bytes| Demonstrations::from_mcap(&bytes)).transpose()?)
    }

    fn progress(&self) -> ReplayProgress {
        self.progress
    }

    fn state(&mut self) -> Result<ReplayState, AccessError> {
        let mut client = self.client.clone();
        match self.runtime.block_on(client.state(ReplayStateRequest {})) {
            Ok(state) => {
                let state = state.into_inner();
                self.note(Some(&state));
                Ok(state)
            }
            Err(s) => Err(self.failed(s)),
        }
    }
}
