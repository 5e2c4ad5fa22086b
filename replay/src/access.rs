//! How a learner reaches the replay service: [`ReplayAccess`], implemented by
//! [`LocalReplay`] (the service and the transport receiver in the learner's own process:
//! tests, debugging, `in_process` jobs) and by [`RemoteReplay`](crate::remote::RemoteReplay)
//! (the replay process over gRPC). The learner's loop is the same code for both.

use std::time::Duration;

use glidepath_proto::transport::{FrameReceiver, TransportError};
use glidepath_proto::v1::{EpisodeSummary, ReplayState, TransitionBatch};
use glidepath_proto::wire::Rejection;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::buffer::{Batch, ReplayError};
use crate::demonstrations::{DemoError, Demonstrations};
use crate::service::{Ingested, ReplayService};

#[derive(Debug, thiserror::Error)]
pub enum AccessError {
    #[error(transparent)]
    Replay(#[from] ReplayError),
    #[error("transport failed")]
    Transport(#[from] TransportError),
    #[error("replay service at {endpoint}: {status}")]
    Rpc { endpoint: String, status: Box<tonic::Status> },
    #[error("cannot reach the replay service at {endpoint}")]
    Connect { endpoint: String, source: tonic::transport::Error },
    #[error("replay service sent a malformed batch: {0}")]
    Malformed(String),
    #[error("replay service sent unreadable demonstrations")]
    Demonstrations(#[from] DemoError),
    /// The replay became unreachable during the call and answered again later (it was
    /// restarted, or stalled): the call was not made. Progress has been re-read; the
    /// learner goes on with its next call.
    #[error("the replay service at {endpoint} was unreachable and has come back; the call was dropped")]
    Reconnected { endpoint: String },
}

/// Transitions the replay service has received (valid or not) and can sample now.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ReplayProgress {
    pub received: u64,
    pub stored: usize,
    /// Which replay process this is ([`ReplayState::incarnation`](glidepath_proto::v1::ReplayState)):
    /// a change means the replay restarted with nothing stored and its counts from zero.
    /// Always 0 in-process.
    pub incarnation: u64,
}

/// What one [`ReplayAccess::pump`] brought in. A remote replay reports episodes and
/// refused frames elsewhere (the coordinator and the replay process's log), so only
/// [`LocalReplay`] fills them.
#[derive(Debug, Default)]
pub struct Pumped {
    pub progress: ReplayProgress,
    pub episodes: Vec<EpisodeSummary>,
    pub rejected: Vec<Rejection>,
}

pub trait ReplayAccess: Send {
    /// Let in what the actors sent, waiting up to `wait` when nothing has arrived.
    fn pump(&mut self, wait: Duration) -> Result<Pumped, AccessError>;
    /// A training minibatch drawn with an RNG seeded by `seed` (reproducible draws
    /// whichever side of a process boundary the buffer is on).
    fn sample(&mut self, batch: usize, beta: f64, seed: u64) -> Result<Batch, AccessError>;
    fn update_priorities(&mut self, indices: &[usize], td_errors: &[f32]) -> Result<(), AccessError>;
    /// The oldest queued rollout batch (on-policy storage) whose policy is at most the
    /// storage's `max_policy_lag` versions older than `learner_version`; older ones are
    /// dropped as stale on the way. `None` when nothing usable is queued.
    fn next_rollout(&mut self, learner_version: u64) -> Result<Option<TransitionBatch>, AccessError>;
    /// The job's expert demonstrations (GAIL / AIRL), `None` when the service holds none.
    fn demonstrations(&mut self) -> Result<Option<Demonstrations>, AccessError>;
    /// The latest progress seen (updated by `pump` and `sample`).
    fn progress(&self) -> ReplayProgress;
    /// Where the service stands now, its ledger included: what the State call answers.
    fn state(&mut self) -> Result<ReplayState, AccessError>;
}

/// The replay service inside the learner's process, fed by the transport receiver.
pub struct LocalReplay {
    service: ReplayService,
    receiver: Box<dyn FrameReceiver>,
}

impl LocalReplay {
    pub fn new(service: ReplayService, receiver: Box<dyn FrameReceiver>) -> Self {
        Self { service, receiver }
    }

    pub fn service(&self) -> &ReplayService {
        &self.service
    }
}

impl ReplayAccess for LocalReplay {
    fn pump(&mut self, wait: Duration) -> Result<Pumped, AccessError> {
        let mut out = Pumped::default();
        let service = &mut self.service;
        self.receiver.receive(wait, &mut |frame| match service.ingest(frame) {
            Ingested::Transitions(_) => {}
            Ingested::Episode(e) => out.episodes.push(e),
            Ingested::Rejected(r) => out.rejected.push(r),
        })?;
        out.progress = self.progress();
        Ok(out)
    }

    fn sample(&mut self, batch: usize, beta: f64, seed: u64) -> Result<Batch, AccessError> {
        Ok(self.service.sample(batch, beta, &mut ChaCha8Rng::seed_from_u64(seed))?)
    }

    fn update_priorities(&mut self, indices: &[usize], td_errors: &[f32]) -> Result<(), AccessError> {
        Ok(self.service.update_priorities(indices, td_errors)?)
    }

    fn next_rollout(&mut self, learner_version: u64) -> Result<Option<TransitionBatch>, AccessError> {
        self.service.set_policy_version(learner_version);
        Ok(self.service.next_rollout())
    }

    fn demonstrations(&mut self) -> Result<Option<Demonstrations>, AccessError> {
        Ok(self.service.demonstrations().cloned())
    }

    fn progress(&self) -> ReplayProgress {
        ReplayProgress { received: self.service.ledger().received, stored: self.service.len(), incarnation: 0 }
    }

    fn state(&mut self) -> Result<ReplayState, AccessError> {
        Ok(self.service.state(0))
    }
}
