//! Re-simulation of a recorded glide episode: read what an MCAP recording
//! ([`crate::record`]) holds of one episode — the environment's configuration, the reset
//! seed, every action and the rigid-body state after each step — fly the same actions in
//! a fresh environment, and compare every step's state with the recording bit for bit.
//! A difference means the simulation is not deterministic (or the recording is not of
//! this build's physics): the first step and value that differ are reported.

use std::collections::BTreeMap;

use glidepath_mcap_read::{for_each_record, McapReadError};
use mcap::records::Record;
use serde::Deserialize;

use crate::env::{Env, EnvError, GlideEnv};
use crate::record::{body_row, EpisodeStart, BODY_FIELDS, EPISODE_START_TOPIC, STEP_TOPIC};

#[derive(Debug, thiserror::Error)]
pub enum ResimulationError {
    #[error(transparent)]
    Read(#[from] McapReadError),
    #[error("not a Glidepath glide recording with re-simulation data: it has no {EPISODE_START_TOPIC} messages")]
    NotARecording,
    #[error("the recording has no episode {requested} (it holds episodes {available})")]
    NoEpisode { requested: u32, available: String },
    #[error("a {topic} message is malformed: {reason}")]
    Malformed { topic: &'static str, reason: String },
    #[error("episode {0} is incomplete: its reset state was not recorded")]
    NoSteps(u32),
    #[error("the recorded configuration does not parse back to the same values")]
    InexactConfig,
    #[error("the recorded configuration is refused: {0}")]
    Env(#[from] EnvError),
}

/// One recorded step: the action taken (empty for the reset) and the state after it.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedStep {
    pub action: Vec<f32>,
    pub body: [f64; 13],
}

/// Everything one episode's recording holds for a re-simulation.
#[derive(Clone, Debug)]
pub struct RecordedEpisode {
    pub start: EpisodeStart,
    /// The reset state first, then one per step.
    pub steps: Vec<RecordedStep>,
}

#[derive(Deserialize)]
struct StepFields {
    episode: u32,
    action: Vec<f32>,
    body_bits: [u64; 13],
}

/// Read episode `episode` of an MCAP recording.
pub fn read_episode(bytes: &[u8], episode: u32) -> Result<RecordedEpisode, ResimulationError> {
    let (mut channels, mut start, mut steps, mut episodes) = (BTreeMap::new(), None, Vec::new(), Vec::new());
    for_each_record(bytes, |record| {
        match record {
            Record::Channel(c) => {
                channels.insert(c.id, c.topic.clone());
            }
            Record::Message { header, data } => match channels.get(&header.channel_id).map(String::as_str) {
                Some(EPISODE_START_TOPIC) => {
                    // Re-serialising the parsed configuration must give back the recorded
                    // values: one that did not parse exactly would re-simulate another episode.
                    let value: serde_json::Value = serde_json::from_slice(&data).map_err(|e| malformed(EPISODE_START_TOPIC, e))?;
                    let s: EpisodeStart = serde_json::from_value(value.clone()).map_err(|e| malformed(EPISODE_START_TOPIC, e))?;
                    episodes.push(s.episode);
                    if s.episode == episode {
                        if serde_json::to_value(&s.config).map_err(|e| malformed(EPISODE_START_TOPIC, e))? != value["config"] {
                            return Err(ResimulationError::InexactConfig);
                        }
                        start = Some(s);
                    }
                }
                Some(STEP_TOPIC) => {
                    let s: StepFields = serde_json::from_slice(&data).map_err(|e| malformed(STEP_TOPIC, e))?;
                    if s.episode == episode {
                        steps.push(RecordedStep { action: s.action, body: s.body_bits.map(f64::from_bits) });
                    }
                }
                _ => {}
            },
            _ => {}
        }
        Ok(())
    })?;
    if episodes.is_empty() {
        return Err(ResimulationError::NotARecording);
    }
    let Some(start) = start else {
        let available = match (episodes.iter().min(), episodes.iter().max()) {
            (Some(lo), Some(hi)) => format!("{lo}–{hi}"),
            _ => String::new(),
        };
        return Err(ResimulationError::NoEpisode { requested: episode, available });
    };
    if steps.is_empty() {
        return Err(ResimulationError::NoSteps(episode));
    }
    Ok(RecordedEpisode { start, steps })
}

fn malformed(topic: &'static str, e: serde_json::Error) -> ResimulationError {
    ResimulationError::Malformed { topic, reason: e.to_string() }
}

/// What a re-simulation found.
#[derive(Clone, Debug, PartialEq)]
pub enum Resimulation {
    /// Every recorded state was reproduced exactly (`steps` after the reset).
    Identical { steps: usize },
    /// The first difference: at `step` (0 is the reset), in `field`.
    Differs { step: usize, field: &'static str, recorded: f64, simulated: f64 },
    /// The simulation ended the episode before the recording did, or went on after it.
    Length { recorded: usize, simulated: usize },
}

/// Fly `episode`'s actions again from its configuration and seed, comparing every state.
pub fn resimulate(episode: &RecordedEpisode) -> Result<Resimulation, ResimulationError> {
    let mut env = GlideEnv::new(episode.start.config.clone())?;
    env.reset(Some(episode.start.seed), None)?;
    let compare = |step: usize, env: &GlideEnv| {
        let simulated = body_row(env.body_state());
        let recorded = episode.steps[step].body;
        (0..13).find(|&i| simulated[i].to_bits() != recorded[i].to_bits()).map(|i| Resimulation::Differs {
            step,
            field: BODY_FIELDS[i],
            recorded: recorded[i],
            simulated: simulated[i],
        })
    };
    if let Some(d) = compare(0, &env) {
        return Ok(d);
    }
    for k in 1..episode.steps.len() {
        let step = env.step(&episode.steps[k].action)?;
        if let Some(d) = compare(k, &env) {
            return Ok(d);
        }
        let ended = step.terminated || step.truncated;
        if ended != (k + 1 == episode.steps.len()) {
            return Ok(Resimulation::Length { recorded: episode.steps.len() - 1, simulated: k });
        }
    }
    Ok(Resimulation::Identical { steps: episode.steps.len() - 1 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demo::evaluate;
    use crate::env::{GlideConfig, GlideSettings};
    use crate::guidance::DubinsGuidance;
    use crate::record::EpisodeRecorder;

    /// Two episodes of the baseline in paper wind with turbulence, recorded.
    fn recording() -> Vec<u8> {
        let settings = GlideSettings { turbulence_w20_kt: 15.0, ..GlideSettings::paper_phase(3) };
        let mut env = GlideEnv::new(GlideConfig { agent_hz: 1.0, settings, ..GlideConfig::default() }).unwrap();
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut rec = EpisodeRecorder::new(&mut buf).unwrap();
        let guidance = DubinsGuidance::default();
        evaluate(&mut env, 2, 40, Some(&mut rec), |e, _| Ok(guidance.act(e))).unwrap();
        rec.finish().unwrap();
        buf.into_inner()
    }

    #[test]
    fn a_recorded_episode_resimulates_bit_for_bit_and_a_changed_action_is_found() {
        let bytes = recording();
        for k in 0..2 {
            let episode = read_episode(&bytes, k).unwrap();
            assert_eq!(episode.start.seed, 40 + u64::from(k));
            assert!(episode.steps.len() > 100, "a glide of minutes at 1 Hz: {} steps", episode.steps.len());
            assert_eq!(resimulate(&episode).unwrap(), Resimulation::Identical { steps: episode.steps.len() - 1 });
        }
        // One action nudged by one f32 step: the state after it differs, and no earlier one.
        let mut episode = read_episode(&bytes, 1).unwrap();
        let a = &mut episode.steps[50].action[0];
        *a = f32::from_bits(a.to_bits() + 1);
        match resimulate(&episode).unwrap() {
            Resimulation::Differs { step, .. } => assert_eq!(step, 50),
            other => panic!("a changed action went unnoticed: {other:?}"),
        }
        // Another seed is another episode from its first state.
        let mut episode = read_episode(&bytes, 0).unwrap();
        episode.start.seed += 1;
        assert!(matches!(resimulate(&episode).unwrap(), Resimulation::Differs { step: 0, .. }));
    }

    #[test]
    fn files_that_are_not_recordings_or_are_truncated_are_clear_errors() {
        let bytes = recording();
        assert!(matches!(read_episode(&bytes, 7), Err(ResimulationError::NoEpisode { requested: 7, .. })), "{:?}", read_episode(&bytes, 7).err());
        assert!(matches!(read_episode(b"episode,step\n1,2\n", 0), Err(ResimulationError::Read(McapReadError::NoMagic))));
        let truncated = &bytes[..bytes.len() / 2];
        let e = read_episode(truncated, 1).err().expect("a truncated file is refused");
        assert!(matches!(e, ResimulationError::Read(_) | ResimulationError::NoEpisode { .. }), "{e}");
        // An MCAP file of something else.
        let mut other = std::io::Cursor::new(Vec::new());
        let mut w = mcap::Writer::new(&mut other).unwrap();
        let schema = w.add_schema("x", "jsonschema", b"{}").unwrap();
        let channel = w.add_channel(schema, "/other", "json", &Default::default()).unwrap();
        w.write_to_known_channel(&mcap::records::MessageHeader { channel_id: channel, sequence: 1, log_time: 0, publish_time: 0 }, b"{}").unwrap();
        w.finish().unwrap();
        drop(w);
        assert!(matches!(read_episode(&other.into_inner(), 0), Err(ResimulationError::NotARecording)));
    }

    mod fuzz {
        use super::*;
        use proptest::prelude::*;

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(64))]
            /// Damaged recordings (bytes flipped, cut short) read as errors or as
            /// episodes, never as a panic.
            #[test]
            fn damaged_recordings_never_panic(cut in 0.0f64..1.0, flips in proptest::collection::vec((0.0f64..1.0, any::<u8>()), 0..8)) {
                thread_local!(static BYTES: Vec<u8> = recording());
                let mut bytes = BYTES.with(|b| b.clone());
                for (at, v) in flips {
                    let i = ((bytes.len() - 1) as f64 * at) as usize;
                    bytes[i] ^= v;
                }
                bytes.truncate(((bytes.len() as f64) * cut) as usize + 1);
                let _ = read_episode(&bytes, 1);
            }
        }
    }
}
