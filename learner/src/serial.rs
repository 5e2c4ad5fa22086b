//! The serial runner: one actor and one learner in one thread, joined by the in-process
//! transport and the replay service, in lockstep — the actor acts once, the learner takes
//! every update that is now due, and the actor acts with each new policy at once. It is
//! the service's loop with the process boundaries taken out (frames are still encoded,
//! validated and stored by the replay service), so each algorithm has one implementation
//! whichever way it runs: [`Td3::learn`](crate::td3::Td3::learn),
//! [`Ppo::learn`](crate::ppo::Ppo::learn) and
//! [`AdversarialTrainer::learn`](crate::adversarial::AdversarialTrainer::learn) are this
//! runner.

use std::time::Duration;

use glidepath_proto::transport::FrameSender;
use glidepath_proto::v1::EpisodeSummary;
use glidepath_proto::wire::FrameStream;

use crate::acting::ServiceActor;
use crate::error::TrainError;
use crate::trainer::{Learner, TrainerError};

/// The actor id the serial runner's frames carry.
pub const SERIAL_ACTOR: &str = "serial/0";

/// Act and train until the actor has taken `total_steps` environment steps (summed over
/// its environments); after every act and the updates it made due, `on_act` sees the
/// learner and the episodes that ended in it. The learner's replay must receive what
/// `sender` sends.
pub fn run<L: Learner + ?Sized>(
    actor: &mut dyn ServiceActor,
    learner: &mut L,
    sender: &mut dyn FrameSender,
    total_steps: u64,
    mut on_act: impl FnMut(&L, &[EpisodeSummary]),
) -> Result<(), TrainError> {
    let mut stream = FrameStream::new(SERIAL_ACTOR);
    actor.set_pace(None);
    while actor.steps() < total_steps {
        let out = actor.act()?;
        if let Some(batch) = out.batch {
            sender.send(&stream.transitions(batch))?;
        }
        train_due(actor, learner, sender, &mut stream)?;
        on_act(learner, &out.episodes);
    }
    if let Some(batch) = actor.flush() {
        sender.send(&stream.transitions(batch))?;
        train_due(actor, learner, sender, &mut stream)?;
    }
    Ok(())
}

/// Every update the frames received so far allow; the actor switches to the newest policy.
fn train_due<L: Learner + ?Sized>(actor: &mut dyn ServiceActor, learner: &mut L, sender: &mut dyn FrameSender, stream: &mut FrameStream) -> Result<(), TrainError> {
    loop {
        let tick = learner.round(Duration::ZERO).map_err(|e| match e {
            TrainerError::Train(e) => e,
            TrainerError::Replay(e) => TrainError::ReplayAccess(e),
        })?;
        // One process, one build: a refused frame is a bug, not a network's doing.
        if let Some(rejection) = tick.rejected.into_iter().next() {
            return Err(TrainError::Refused(rejection));
        }
        if let Some(policy) = tick.published.into_iter().last() {
            if let Some(cut) = actor.set_policy(policy)? {
                sender.send(&stream.transitions(cut))?;
            }
        }
        if tick.updates == 0 {
            return Ok(());
        }
    }
}
