//! n-step returns: R = Σ_{k<n} γ^k r_{t+k}, bootstrapping from s_{t+n} with discount γ^n,
//! cut short where the episode ends.

use std::collections::VecDeque;

use crate::buffer::Transition;

/// Accumulates one environment's one-step transitions and emits n-step ones.
#[derive(Clone, Debug)]
pub struct NStep {
    n: usize,
    gamma: f32,
    window: VecDeque<Transition>,
}

impl NStep {
    /// `n = 1` passes transitions through unchanged.
    pub fn new(n: usize, gamma: f32) -> Self {
        Self { n: n.max(1), gamma, window: VecDeque::with_capacity(n) }
    }

    /// Feed the next one-step transition (its `discount` is ignored and set here); returns
    /// the n-step transitions now complete. `episode_end` is true at a terminal state or a
    /// time-limit cut, which flushes the window.
    pub fn push(&mut self, t: Transition, episode_end: bool) -> Vec<Transition> {
        self.window.push_back(t);
        let mut out = Vec::new();
        if self.window.len() == self.n {
            out.push(self.head());
            self.window.pop_front();
        }
        if episode_end {
            out.extend(self.drain());
        }
        out
    }

    /// Everything in the window as shorter transitions (as an episode end would), for an
    /// actor that stops or pauses mid-episode; the window restarts empty.
    pub fn drain(&mut self) -> Vec<Transition> {
        let mut out = Vec::with_capacity(self.window.len());
        while !self.window.is_empty() {
            out.push(self.head());
            self.window.pop_front();
        }
        out
    }

    /// The transition starting at the window's front, spanning the whole window.
    fn head(&self) -> Transition {
        let first = &self.window[0];
        let last = self.window.back().expect("window is not empty");
        let mut reward = 0.0;
        let mut discount = 1.0;
        for t in &self.window {
            reward += discount * t.reward;
            discount *= self.gamma;
        }
        Transition { obs: first.obs.clone(), action: first.action.clone(), reward, next_obs: last.next_obs.clone(), terminated: last.terminated, discount }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(i: usize, terminated: bool) -> Transition {
        Transition { obs: vec![i as f32], action: vec![0.0], reward: 1.0, next_obs: vec![i as f32 + 1.0], terminated, discount: 0.0 }
    }

    #[test]
    fn three_step_returns_with_episode_end() {
        let mut acc = NStep::new(3, 0.5);
        assert!(acc.push(step(0, false), false).is_empty());
        assert!(acc.push(step(1, false), false).is_empty());
        let a = acc.push(step(2, false), false);
        assert_eq!(a.len(), 1);
        assert_eq!((a[0].obs[0], a[0].next_obs[0], a[0].reward, a[0].discount), (0.0, 3.0, 1.75, 0.125));
        // The episode ends at step 3: the window [1, 2, 3] and its shorter tails flush.
        let b = acc.push(step(3, true), true);
        let summary: Vec<_> = b.iter().map(|t| (t.obs[0], t.next_obs[0], t.reward, t.discount, t.terminated)).collect();
        assert_eq!(summary, vec![(1.0, 4.0, 1.75, 0.125, true), (2.0, 4.0, 1.5, 0.25, true), (3.0, 4.0, 1.0, 0.5, true)]);
        assert!(acc.push(step(10, false), false).is_empty(), "the window restarts after an episode end");
    }

    #[test]
    fn a_drained_window_gives_its_shorter_returns_and_restarts() {
        let mut acc = NStep::new(3, 0.5);
        acc.push(step(0, false), false);
        acc.push(step(1, false), false);
        let held: Vec<_> = acc.drain().iter().map(|t| (t.obs[0], t.next_obs[0], t.reward, t.discount)).collect();
        assert_eq!(held, vec![(0.0, 2.0, 1.5, 0.25), (1.0, 2.0, 1.0, 0.5)]);
        assert!(acc.drain().is_empty());
        assert!(acc.push(step(2, false), false).is_empty());
    }
}
