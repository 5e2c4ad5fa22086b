//! Curricula as data: ordered phases, each with environment settings (name → value, as
//! the environment's [`Tunable`](glidepath_actor::env::Tunable) names them) and a
//! condition to advance, optionally annealed linearly from the previous phase's values,
//! optionally with a condition to fall back to the previous phase.
//! [`CurriculumState`] steps through them from the episodes the actors report; the
//! coordinator hands the current settings to actors with every heartbeat reply.

use std::collections::{BTreeMap, VecDeque};

use glidepath_proto::v1::{CurriculumSettings, EpisodeSummary};
use serde::{Deserialize, Serialize};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CurriculumError {
    #[error("curriculum.{field}: {reason}")]
    Invalid { field: String, reason: String },
    #[error("unknown curriculum preset `{0}` (known: paper_004, paper_004_wind, glide_wind, paper_000, paper_002)")]
    UnknownPreset(String),
}

/// When a phase is done.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Advance {
    /// Mean episode return over the window above this.
    MeanReturnAbove(f64),
    /// Share of successful episodes over the window at or above this.
    SuccessRateAtLeast(f64),
    /// The window's successful episodes, at least half of it, took fewer steps than this
    /// on average (paper 002's MaxSteps schedule: the horizon shortens as landings come
    /// faster).
    SuccessfulLengthBelow(f64),
}

/// When a phase goes back to the one before it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum FallBack {
    /// Share of successful episodes over the window below this: the step to this phase
    /// was too large and the policy has stopped succeeding (paper 002's job stopped
    /// landing for good when its ship sped up; easier settings give it successes to
    /// learn from again).
    SuccessRateBelow(f64),
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Phase {
    pub name: String,
    pub settings: BTreeMap<String, f64>,
    /// Leave the phase when this holds; the last phase has none.
    #[serde(default)]
    pub advance: Option<Advance>,
    /// Reach `settings` linearly from the previous phase's values over this many
    /// environment steps after the phase starts (paper 000 Eq. 9); 0 switches at once.
    #[serde(default)]
    pub anneal_steps: u64,
    /// Go back to the previous phase when this holds over a full window; the phase is
    /// then entered again as at its start (its anneal too).
    #[serde(default)]
    pub fall_back: Option<FallBack>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Curriculum {
    pub phases: Vec<Phase>,
    /// Episodes (of the current phase) the advance condition averages over. RLlib's
    /// `episode_reward_mean`, which paper 004's thresholds were read from, smooths over
    /// the last 100 episodes (`metrics_num_episodes_for_smoothing`).
    #[serde(default = "default_window")]
    pub window: usize,
}

fn default_window() -> usize {
    100
}

fn settings(pairs: &[(&str, f64)]) -> BTreeMap<String, f64> {
    pairs.iter().map(|&(k, v)| (k.to_owned(), v)).collect()
}

impl Curriculum {
    pub fn preset(name: &str) -> Result<Self, CurriculumError> {
        match name {
            "paper_004" => Ok(Self::paper_004(false)),
            "paper_004_wind" => Ok(Self::paper_004(true)),
            "paper_000" => Ok(Self::paper_000()),
            "paper_002" => Ok(Self::paper_002()),
            "glide_wind" => Ok(Self::glide_wind()),
            other => Err(CurriculumError::UnknownPreset(other.to_owned())),
        }
    }

    /// Paper 004 §5.5 item 7 and Tables 3–4: five phases entered when the mean reward
    /// passes −900, −750, −600, −300; the target spawn radius grows 0.5 → 2 km and, in
    /// the `Wind` environment, the steady wind range 0 → 3000 ft/min.
    pub fn paper_004(wind: bool) -> Self {
        const RADIUS_KM: [f64; 5] = [0.5, 1.0, 1.5, 2.0, 2.0];
        const WIND_FPM: [f64; 5] = [0.0, 600.0, 1200.0, 2100.0, 3000.0];
        const ENTER_ABOVE: [f64; 4] = [-900.0, -750.0, -600.0, -300.0];
        let phases = (0..5)
            .map(|p| {
                let mut s = vec![("spawn_radius_km", RADIUS_KM[p])];
                let mut name = format!("spawn {} km", RADIUS_KM[p]);
                if wind {
                    s.extend([("wind_speed_min_fpm", 0.0), ("wind_speed_max_fpm", WIND_FPM[p])]);
                    name += &format!(", wind ≤ {} ft/min", WIND_FPM[p]);
                }
                Phase { name, settings: settings(&s), advance: ENTER_ABOVE.get(p).map(|&t| Advance::MeanReturnAbove(t)), anneal_steps: 0, fall_back: None }
            })
            .collect();
        Self { phases, window: default_window() }
    }

    /// Wind phases for the landing job (Glidepath's): speed bands of steady wind from
    /// the east — a crosswind on the runway heading 0 of training — up to paper 004's
    /// 3000 ft/min, then the directions it blows from widened to half and then all of the
    /// compass. Each advances once 80 % of 100 episodes succeed.
    pub fn glide_wind() -> Self {
        let phase = |name: &str, max_fpm: f64, from: (f64, f64), advance: bool| Phase {
            name: name.to_owned(),
            settings: settings(&[("wind_speed_min_fpm", 0.0), ("wind_speed_max_fpm", max_fpm), ("wind_from_min_deg", from.0), ("wind_from_max_deg", from.1)]),
            advance: advance.then_some(Advance::SuccessRateAtLeast(0.8)),
            anneal_steps: 0,
            fall_back: None,
        };
        Self {
            phases: vec![
                phase("≤ 600 ft/min from 090°", 600.0, (90.0, 90.0), true),
                phase("≤ 1500 ft/min from 090°", 1500.0, (90.0, 90.0), true),
                phase("≤ 3000 ft/min from 090°", 3000.0, (90.0, 90.0), true),
                phase("≤ 3000 ft/min from 000–180°", 3000.0, (0.0, 180.0), true),
                phase("≤ 3000 ft/min from any direction", 3000.0, (0.0, 360.0), false),
            ],
            window: default_window(),
        }
    }

    /// Paper 002 §4.2.5: MaxSteps from 4,500 down to 700 "as the agent began to
    /// consistently complete episodes in fewer steps". The paper gives neither the steps
    /// between nor the rule: here each phase is left when the window's landings (at least
    /// half of it) average under 60 % of the next phase's limit, so the shorter horizon
    /// still holds them.
    pub fn paper_002() -> Self {
        const MAX_STEPS: [f64; 6] = [4500.0, 3000.0, 2000.0, 1400.0, 1000.0, 700.0];
        Self {
            phases: MAX_STEPS
                .iter()
                .enumerate()
                .map(|(i, &m)| Phase {
                    name: format!("MaxSteps {m}"),
                    settings: settings(&[("max_steps", m)]),
                    advance: MAX_STEPS.get(i + 1).map(|next| Advance::SuccessfulLengthBelow(0.6 * next)),
                    anneal_steps: 0,
                    fall_back: None,
                })
                .collect(),
            window: default_window(),
        }
    }

    /// Paper 000 §6.2: start within 5 NM with a 20° heading tolerance, extended to 15 NM
    /// and tightened to 15° then 10°, the share of near starts annealed linearly (Eq. 9).
    /// The paper gives neither the advance criteria nor r₀, r₁: the success rates (0.7)
    /// and ratios (1.0 → 0.2) and anneal lengths here are Glidepath's choice.
    pub fn paper_000() -> Self {
        let phase = |name: &str, nm: f64, tol: f64, near: f64, anneal_steps: u64, advance: Option<f64>| Phase {
            name: name.to_owned(),
            settings: settings(&[("max_start_nm", nm), ("heading_tolerance_deg", tol), ("near_start_ratio", near)]),
            advance: advance.map(Advance::SuccessRateAtLeast),
            anneal_steps,
            fall_back: None,
        };
        Self {
            phases: vec![
                phase("near, 20°", 5.0, 20.0, 1.0, 0, Some(0.7)),
                phase("full, 20°", 15.0, 20.0, 0.5, 200_000, Some(0.7)),
                phase("full, 15°", 15.0, 15.0, 0.3, 200_000, Some(0.7)),
                phase("full, 10°", 15.0, 10.0, 0.2, 200_000, None),
            ],
            window: default_window(),
        }
    }

    /// Refuse empty curricula, non-finite values, and setting names outside `known`.
    pub fn validate(&self, known: &[&str]) -> Result<(), CurriculumError> {
        let bad = |field: String, reason: String| Err(CurriculumError::Invalid { field, reason });
        if self.phases.is_empty() {
            return bad("phases".into(), "needs at least one phase".into());
        }
        if self.window == 0 {
            return bad("window".into(), "must be at least 1 episode".into());
        }
        for (i, p) in self.phases.iter().enumerate() {
            for (k, v) in &p.settings {
                if !known.contains(&k.as_str()) {
                    return bad(format!("phases[{i}].settings.{k}"), format!("is not a setting of this environment (known: {})", known.join(", ")));
                }
                if !v.is_finite() {
                    return bad(format!("phases[{i}].settings.{k}"), format!("must be finite, got {v}"));
                }
            }
            let threshold = match p.advance {
                Some(Advance::MeanReturnAbove(t) | Advance::SuccessRateAtLeast(t) | Advance::SuccessfulLengthBelow(t)) => t,
                None => 0.0,
            };
            if !threshold.is_finite() {
                return bad(format!("phases[{i}].advance"), format!("threshold must be finite, got {threshold}"));
            }
            if p.anneal_steps > 0 && i == 0 {
                return bad("phases[0].anneal_steps".into(), "the first phase has no previous one to anneal from".into());
            }
            if let Some(FallBack::SuccessRateBelow(t)) = p.fall_back {
                let field = format!("phases[{i}].fall_back");
                let Some(previous) = i.checked_sub(1).and_then(|j| self.phases.get(j)) else {
                    return bad(field, "the first phase has no previous one to fall back to".into());
                };
                if !(t > 0.0 && t < 1.0) {
                    return bad(field, format!("success_rate_below must lie in (0, 1), got {t}"));
                }
                if let Some(Advance::SuccessRateAtLeast(a)) = p.advance
                    && t >= a
                {
                    return bad(field, format!("success_rate_below {t} must be under the phase's advance at {a}"));
                }
                // Going back sends the previous phase's settings over the actors' current
                // ones: each setting this phase changes must be set there to be undone.
                if let Some(k) = p.settings.keys().find(|k| !previous.settings.contains_key(*k)) {
                    return bad(field, format!("the previous phase `{}` does not set `{k}`, so falling back would not undo it", previous.name));
                }
            }
        }
        Ok(())
    }
}

/// A phase change: `phase` was entered at `env_step`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PhaseChange {
    pub phase: u32,
    pub env_step: u64,
}

/// Where a job is in its curriculum; saved with the job and in checkpoint metadata.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurriculumState {
    pub phase: u32,
    pub history: Vec<PhaseChange>,
    /// (return, success, length) of the current phase's latest episodes.
    #[serde(skip)]
    window: VecDeque<(f64, bool, u32)>,
}

impl Default for CurriculumState {
    fn default() -> Self {
        Self { phase: 0, history: vec![PhaseChange { phase: 0, env_step: 0 }], window: VecDeque::new() }
    }
}

impl CurriculumState {
    /// The form stored in checkpoint metadata.
    pub fn mark(&self, curriculum: &Curriculum) -> glidepath_learner::checkpoint::CurriculumMark {
        glidepath_learner::checkpoint::CurriculumMark {
            phase: self.phase,
            phase_name: curriculum.phases.get(self.phase as usize).map(|p| p.name.clone()).unwrap_or_default(),
            phase_started_at_step: self.history.iter().map(|h| h.env_step).collect(),
        }
    }

    /// Take one finished episode; returns the new phase when this episode completed the
    /// current one, or met its condition to fall back. Episodes run under another phase's
    /// settings do not count.
    pub fn observe(&mut self, curriculum: &Curriculum, episode: &EpisodeSummary, env_step: u64) -> Option<u32> {
        if episode.curriculum_phase != self.phase {
            return None;
        }
        self.window.push_back((episode.episode_return, episode.success, episode.length));
        while self.window.len() > curriculum.window {
            self.window.pop_front();
        }
        let phase = curriculum.phases.get(self.phase as usize)?;
        let full = self.window.len() == curriculum.window;
        let n = self.window.len() as f64;
        let success_rate = self.window.iter().filter(|w| w.1).count() as f64 / n;
        let done = full
            && match phase.advance {
                Some(Advance::MeanReturnAbove(t)) => self.window.iter().map(|w| w.0).sum::<f64>() / n > t,
                Some(Advance::SuccessRateAtLeast(t)) => success_rate >= t,
                Some(Advance::SuccessfulLengthBelow(t)) => {
                    let lengths: Vec<f64> = self.window.iter().filter(|w| w.1).map(|w| f64::from(w.2)).collect();
                    2 * lengths.len() >= self.window.len() && lengths.iter().sum::<f64>() < t * lengths.len() as f64
                }
                None => false,
            };
        let fall_back = full
            && self.phase > 0
            && match phase.fall_back {
                Some(FallBack::SuccessRateBelow(t)) => success_rate < t,
                None => false,
            };
        let next = if done && (self.phase as usize) + 1 < curriculum.phases.len() {
            self.phase + 1
        } else if fall_back {
            self.phase - 1
        } else {
            return None;
        };
        self.phase = next;
        self.window.clear();
        self.history.push(PhaseChange { phase: self.phase, env_step });
        Some(self.phase)
    }

    /// The settings actors run now: the current phase's, or on the way to them while the
    /// phase anneals.
    pub fn settings(&self, curriculum: &Curriculum, env_step: u64) -> CurriculumSettings {
        let i = (self.phase as usize).min(curriculum.phases.len().saturating_sub(1));
        let Some(phase) = curriculum.phases.get(i) else { return CurriculumSettings::default() };
        let mut values = phase.settings.clone();
        if let (true, Some(prev), Some(entered)) = (phase.anneal_steps > 0 && i > 0, curriculum.phases.get(i.wrapping_sub(1)), self.history.last()) {
            let t = (env_step.saturating_sub(entered.env_step) as f64 / phase.anneal_steps as f64).min(1.0);
            for (k, v) in values.iter_mut() {
                if let Some(&from) = prev.settings.get(k) {
                    *v = (1.0 - t) * from + t * *v;
                }
            }
        }
        CurriculumSettings { phase: i as u32, phase_name: phase.name.clone(), settings: values.into_iter().collect() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(phase: u32, ret: f64, success: bool) -> EpisodeSummary {
        EpisodeSummary { curriculum_phase: phase, episode_return: ret, success, ..EpisodeSummary::default() }
    }

    #[test]
    fn paper_002_shortens_the_horizon_as_landings_come_faster() {
        let c = Curriculum::paper_002();
        assert_eq!(c.phases.first().unwrap().settings["max_steps"], 4500.0);
        assert_eq!(c.phases.last().unwrap().settings["max_steps"], 700.0);
        let mut s = CurriculumState::default();
        let ep = |success: bool, length: u32| EpisodeSummary { curriculum_phase: 0, success, length, ..EpisodeSummary::default() };
        // Fast crashes are no reason to shorten it: fewer than half landed.
        for i in 0..200 {
            assert_eq!(s.observe(&c, &ep(i % 3 == 0, 300), 1), None);
        }
        // Landings slower than 60 % of 3000 steps neither.
        let mut s = CurriculumState::default();
        for _ in 0..200 {
            assert_eq!(s.observe(&c, &ep(true, 1900), 2), None);
        }
        let advanced = (0..100).filter_map(|_| s.observe(&c, &ep(true, 1500), 3)).next();
        assert_eq!(advanced, Some(1));
        assert_eq!(s.settings(&c, 3).settings["max_steps"], 3000.0);
        c.validate(&["max_steps"]).unwrap();
    }

    #[test]
    fn paper_004_advances_at_its_thresholds_and_only_on_full_windows_of_the_phase() {
        let c = Curriculum::paper_004(true);
        let mut s = CurriculumState::default();
        // 99 episodes above −900 are not a full window.
        for _ in 0..99 {
            assert_eq!(s.observe(&c, &episode(0, -850.0, false), 10), None);
        }
        // Episodes of another phase are ignored.
        assert_eq!(s.observe(&c, &episode(3, 0.0, false), 10), None);
        assert_eq!(s.observe(&c, &episode(0, -850.0, false), 11), Some(1));
        let now = s.settings(&c, 11);
        assert_eq!(now.settings["spawn_radius_km"], 1.0);
        assert_eq!(now.settings["wind_speed_max_fpm"], 600.0);
        // −800 is not above phase 1's −750.
        for _ in 0..200 {
            assert_eq!(s.observe(&c, &episode(1, -800.0, false), 20), None);
        }
        for _ in 0..100 {
            s.observe(&c, &episode(1, -700.0, false), 30);
        }
        assert_eq!(s.phase, 2);
        assert_eq!(s.history.iter().map(|h| (h.phase, h.env_step)).collect::<Vec<_>>(), vec![(0, 0), (1, 11), (2, 30)]);
        // The last phase never advances.
        for (p, r) in [(2, -500.0), (3, -100.0), (4, 0.0)] {
            for _ in 0..100 {
                s.observe(&c, &episode(p, r, true), 40);
            }
        }
        assert_eq!(s.phase, 4);
        assert_eq!(s.settings(&c, 40).settings["wind_speed_max_fpm"], 3000.0);
    }

    #[test]
    fn annealed_phase_moves_linearly_from_the_previous_settings() {
        let c = Curriculum::paper_000();
        let mut s = CurriculumState::default();
        for _ in 0..100 {
            s.observe(&c, &episode(0, 0.0, true), 1_000);
        }
        assert_eq!(s.phase, 1);
        let at = |step| s.settings(&c, step).settings["near_start_ratio"];
        assert_eq!(at(1_000), 1.0);
        assert!((at(101_000) - 0.75).abs() < 1e-12, "{}", at(101_000));
        assert_eq!(at(10_000_000), 0.5);
        // Success below 0.7 does not advance.
        for i in 0..300 {
            s.observe(&c, &episode(1, 0.0, i % 2 == 0), 2_000);
        }
        assert_eq!(s.phase, 1);
    }

    /// Two phases of a ship's speed, the second falling back below 20 % successes.
    fn with_fall_back(toml_fall_back: &str) -> Result<Curriculum, CurriculumError> {
        let text = format!(
            "window = 10\n[[phases]]\nname = \"slow\"\nsettings = {{ vessel_speed_mps = 1.0, sea_state_max = 2 }}\nadvance = {{ success_rate_at_least = 0.7 }}\n[[phases]]\nname = \"fast\"\nsettings = {{ vessel_speed_mps = 1.5, sea_state_max = 3 }}\nadvance = {{ success_rate_at_least = 0.7 }}\n{toml_fall_back}\n[[phases]]\nname = \"last\"\nsettings = {{ vessel_speed_mps = 2.5 }}\n"
        );
        let c: Curriculum = toml::from_str(&text).expect("parses");
        c.validate(&["vessel_speed_mps", "sea_state_max"]).map(|()| c)
    }

    #[test]
    fn a_phase_that_stops_succeeding_falls_back_to_the_one_before_and_comes_again() {
        let c = with_fall_back("fall_back = { success_rate_below = 0.2 }").expect("valid");
        let mut s = CurriculumState::default();
        let run = |s: &mut CurriculumState, phase: u32, n: usize, success: bool, step: u64| (0..n).filter_map(|_| s.observe(&c, &episode(phase, 0.0, success), step)).last();
        assert_eq!(run(&mut s, 0, 10, true, 100), Some(1));
        // 9 failures are not a full window; a 10th falls back, on the previous settings.
        assert_eq!(run(&mut s, 1, 9, false, 200), None);
        assert_eq!(s.observe(&c, &episode(1, 0.0, false), 210), Some(0));
        assert_eq!(s.settings(&c, 210).settings, vec![("sea_state_max".to_owned(), 2.0), ("vessel_speed_mps".to_owned(), 1.0)].into_iter().collect());
        // Episodes still arriving from the phase left do not count in the one entered.
        assert_eq!(run(&mut s, 1, 20, false, 220), None);
        assert_eq!(run(&mut s, 0, 10, true, 300), Some(1));
        // Two successes in ten (20 %) is not below 20 %: the phase holds.
        for i in 0..30 {
            assert_eq!(s.observe(&c, &episode(1, 0.0, i % 5 == 0), 400), None);
        }
        assert_eq!(s.history.iter().map(|h| (h.phase, h.env_step)).collect::<Vec<_>>(), vec![(0, 0), (1, 100), (0, 210), (1, 300)]);
        // Without the condition the phase never goes back.
        let c = with_fall_back("").expect("valid");
        let mut s = CurriculumState::default();
        assert_eq!((0..10).filter_map(|_| s.observe(&c, &episode(0, 0.0, true), 1)).last(), Some(1));
        assert_eq!((0..50).filter_map(|_| s.observe(&c, &episode(1, 0.0, false), 2)).last(), None);
    }

    #[test]
    fn a_fall_back_is_refused_where_it_could_not_undo_its_phase() {
        let e = with_fall_back("fall_back = { success_rate_below = 0.8 }").expect_err("not under the advance");
        assert!(e.to_string().contains("phases[1].fall_back") && e.to_string().contains("under the phase's advance"), "{e}");
        let e = with_fall_back("fall_back = { success_rate_below = 0.0 }").expect_err("never holds");
        assert!(e.to_string().contains("(0, 1)"), "{e}");
        let e = toml::from_str::<Phase>("name = \"p\"\nsettings = {}\nfall_back = { success_below = 0.2 }").expect_err("unknown condition").to_string();
        assert!(e.contains("success_below"), "{e}");
        let mut c = with_fall_back("fall_back = { success_rate_below = 0.2 }").expect("valid");
        c.phases[0].settings.remove("sea_state_max");
        let e = c.validate(&["vessel_speed_mps", "sea_state_max"]).expect_err("phase 0 leaves the sea state out");
        assert!(e.to_string().contains("`slow` does not set `sea_state_max`"), "{e}");
        c.phases[0].fall_back = Some(FallBack::SuccessRateBelow(0.2));
        c.phases[0].settings.insert("sea_state_max".into(), 2.0);
        let e = c.validate(&["vessel_speed_mps", "sea_state_max"]).expect_err("no phase before the first");
        assert!(e.to_string().contains("phases[0].fall_back"), "{e}");
    }

    #[test]
    fn validation_names_the_unknown_setting() {
        let c = Curriculum::paper_000();
        let err = c.validate(&["spawn_radius_km"]).expect_err("glide has no start distance");
        assert!(err.to_string().contains("phases[0].settings.heading_tolerance_deg"), "{err}");
        assert!(Curriculum::paper_004(true).validate(&["spawn_radius_km", "wind_speed_min_fpm", "wind_speed_max_fpm"]).is_ok());
        assert!(matches!(Curriculum::preset("paper_999"), Err(CurriculumError::UnknownPreset(_))));
    }
}
