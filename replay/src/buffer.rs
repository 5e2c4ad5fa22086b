//! The transition store: a ring of fixed capacity in flat arrays (no per-transition
//! allocation), sampled uniformly or in proportion to priority.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::sum_tree::SumTree;

/// One transition as the learner sees it. `discount` is γ^k for a k-step transition,
/// so the TD target is `reward + discount · (1 − terminated) · V(next_obs)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Transition {
    pub obs: Vec<f32>,
    pub action: Vec<f32>,
    pub reward: f32,
    pub next_obs: Vec<f32>,
    /// The episode reached a terminal state (not a time-limit cut, which bootstraps).
    pub terminated: bool,
    pub discount: f32,
}

impl Transition {
    pub fn as_ref(&self) -> TransitionRef<'_> {
        TransitionRef { obs: &self.obs, action: &self.action, reward: self.reward, next_obs: &self.next_obs, terminated: self.terminated, discount: self.discount }
    }
}

/// A [`Transition`] borrowed from wherever it lies (a decoded batch), for storing without
/// a copy into owned vectors first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransitionRef<'a> {
    pub obs: &'a [f32],
    pub action: &'a [f32],
    pub reward: f32,
    pub next_obs: &'a [f32],
    pub terminated: bool,
    pub discount: f32,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReplayError {
    #[error("transition field `{field}` has {got} values, the buffer stores {expected}")]
    Shape { field: &'static str, expected: usize, got: usize },
    #[error("transition field `{0}` is not finite")]
    NonFinite(&'static str),
    #[error("cannot sample {want} transitions from a buffer holding {have}")]
    NotEnough { have: usize, want: usize },
    #[error("priority update for index {index}, but the buffer holds {len}")]
    BadIndex { index: usize, len: usize },
    #[error("TD error {0} for a priority update is not finite")]
    BadPriority(f32),
    #[error("invalid replay setting `{key}`: {reason}")]
    Config { key: &'static str, reason: String },
}

/// Proportional prioritization settings (Schaul et al. 2016, Table 3 / §3.4 defaults for
/// the proportional variant: α = 0.6, β annealed from 0.4 to 1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Priority {
    pub alpha: f64,
    pub beta_start: f64,
    /// Added to |δ| so no transition's probability becomes zero.
    pub epsilon: f64,
}

impl Default for Priority {
    fn default() -> Self {
        Self { alpha: 0.6, beta_start: 0.4, epsilon: 1e-6 }
    }
}

impl Priority {
    /// β at training progress `fraction` ∈ [0, 1], annealed linearly to 1.
    pub fn beta(&self, fraction: f64) -> f64 {
        self.beta_start + (1.0 - self.beta_start) * fraction.clamp(0.0, 1.0)
    }
}

struct Prioritized {
    settings: Priority,
    tree: SumTree,
    /// Largest priority so far; new transitions get it so each is replayed at least once soon.
    max_priority: f64,
}

/// A sampled minibatch, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Batch {
    pub indices: Vec<usize>,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub next_obs: Vec<f32>,
    /// 1.0 where terminal.
    pub terminated: Vec<f32>,
    pub discounts: Vec<f32>,
    /// Importance-sampling weights (all 1 for uniform replay), normalised by their maximum.
    pub weights: Vec<f32>,
}

pub struct ReplayBuffer {
    capacity: usize,
    obs_dim: usize,
    act_dim: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<bool>,
    discounts: Vec<f32>,
    len: usize,
    next: usize,
    prioritized: Option<Prioritized>,
}

impl ReplayBuffer {
    /// Uniform replay of `capacity` transitions.
    pub fn uniform(capacity: usize, obs_dim: usize, act_dim: usize) -> Result<Self, ReplayError> {
        if capacity == 0 {
            return Err(ReplayError::Config { key: "buffer_size", reason: "must be at least 1".into() });
        }
        Ok(Self {
            capacity,
            obs_dim,
            act_dim,
            obs: vec![0.0; capacity * obs_dim],
            actions: vec![0.0; capacity * act_dim],
            rewards: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * obs_dim],
            terminated: vec![false; capacity],
            discounts: vec![0.0; capacity],
            len: 0,
            next: 0,
            prioritized: None,
        })
    }

    /// Proportional prioritized replay.
    pub fn prioritized(capacity: usize, obs_dim: usize, act_dim: usize, settings: Priority) -> Result<Self, ReplayError> {
        if !(settings.alpha >= 0.0 && settings.alpha.is_finite()) {
            return Err(ReplayError::Config { key: "alpha", reason: format!("must be ≥ 0, got {}", settings.alpha) });
        }
        if !(0.0..=1.0).contains(&settings.beta_start) {
            return Err(ReplayError::Config { key: "beta_start", reason: format!("must be in [0, 1], got {}", settings.beta_start) });
        }
        if !(settings.epsilon > 0.0 && settings.epsilon.is_finite()) {
            return Err(ReplayError::Config { key: "epsilon", reason: format!("must be > 0, got {}", settings.epsilon) });
        }
        let mut b = Self::uniform(capacity, obs_dim, act_dim)?;
        b.prioritized = Some(Prioritized { settings, tree: SumTree::new(capacity), max_priority: 1.0 });
        Ok(b)
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    pub fn is_prioritized(&self) -> bool {
        self.prioritized.is_some()
    }

    /// Bytes of storage per transition slot (arrays and, if prioritized, the sum tree).
    pub fn bytes_per_transition(&self) -> f64 {
        let floats = 2 * self.obs_dim + self.act_dim + 2;
        let tree = self.prioritized.as_ref().map_or(0.0, |p| (2 * p.tree.leaves() * 8) as f64 / self.capacity as f64);
        (floats * 4 + 1) as f64 + tree
    }

    /// Store a transition, overwriting the oldest when full. Malformed transitions are
    /// refused and leave the buffer unchanged.
    pub fn push(&mut self, t: &Transition) -> Result<(), ReplayError> {
        self.push_ref(t.as_ref())
    }

    /// [`ReplayBuffer::push`] from borrowed slices.
    pub fn push_ref(&mut self, t: TransitionRef<'_>) -> Result<(), ReplayError> {
        let check = |field, got: usize, expected| if got == expected { Ok(()) } else { Err(ReplayError::Shape { field, expected, got }) };
        check("obs", t.obs.len(), self.obs_dim)?;
        check("next_obs", t.next_obs.len(), self.obs_dim)?;
        check("action", t.action.len(), self.act_dim)?;
        for (name, ok) in [
            ("obs", t.obs.iter().all(|v| v.is_finite())),
            ("next_obs", t.next_obs.iter().all(|v| v.is_finite())),
            ("action", t.action.iter().all(|v| v.is_finite())),
            ("reward", t.reward.is_finite()),
            ("discount", t.discount.is_finite()),
        ] {
            if !ok {
                return Err(ReplayError::NonFinite(name));
            }
        }
        let i = self.next;
        self.obs[i * self.obs_dim..(i + 1) * self.obs_dim].copy_from_slice(t.obs);
        self.next_obs[i * self.obs_dim..(i + 1) * self.obs_dim].copy_from_slice(t.next_obs);
        self.actions[i * self.act_dim..(i + 1) * self.act_dim].copy_from_slice(t.action);
        self.rewards[i] = t.reward;
        self.terminated[i] = t.terminated;
        self.discounts[i] = t.discount;
        if let Some(p) = &mut self.prioritized {
            let priority = p.max_priority.powf(p.settings.alpha);
            p.tree.set(i, priority);
        }
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        Ok(())
    }

    /// Draw `batch` transitions (with replacement). `beta` is the importance-sampling
    /// exponent for prioritized replay (ignored for uniform).
    pub fn sample(&self, batch: usize, beta: f64, rng: &mut impl Rng) -> Result<Batch, ReplayError> {
        if batch == 0 || self.len == 0 || batch > self.len {
            return Err(ReplayError::NotEnough { have: self.len, want: batch });
        }
        let (indices, weights) = match &self.prioritized {
            None => ((0..batch).map(|_| rng.random_range(0..self.len)).collect(), vec![1.0; batch]),
            Some(p) => {
                // Stratified: one draw from each of `batch` equal slices of the total mass,
                // which lowers the variance of the batch's composition (Schaul et al. App. B.2.1).
                let total = p.tree.total();
                let segment = total / batch as f64;
                let indices: Vec<usize> = (0..batch)
                    .map(|k| {
                        let mass = segment * (k as f64 + rng.random::<f64>());
                        p.tree.find(mass.min(total * (1.0 - 1e-12))).min(self.len - 1)
                    })
                    .collect();
                // w_i = (N · P(i))^−β, divided by the largest weight in the batch so that
                // weights only ever scale updates down (Schaul et al. §3.4).
                let n = self.len as f64;
                let raw: Vec<f64> = indices.iter().map(|i| (n * p.tree.get(*i) / total).powf(-beta)).collect();
                let max = raw.iter().copied().fold(0.0, f64::max);
                (indices, raw.iter().map(|w| (w / max) as f32).collect())
            }
        };
        let (o, a) = (self.obs_dim, self.act_dim);
        let rows = |src: &[f32], w: usize| -> Vec<f32> { indices.iter().flat_map(|i| src[i * w..(i + 1) * w].iter().copied()).collect() };
        Ok(Batch {
            obs: rows(&self.obs, o),
            actions: rows(&self.actions, a),
            rewards: rows(&self.rewards, 1),
            next_obs: rows(&self.next_obs, o),
            terminated: indices.iter().map(|i| if self.terminated[*i] { 1.0 } else { 0.0 }).collect(),
            discounts: rows(&self.discounts, 1),
            weights,
            indices,
        })
    }

    /// Set the priorities of sampled transitions from their TD errors: p = (|δ| + ε)^α.
    /// A no-op for uniform replay.
    pub fn update_priorities(&mut self, indices: &[usize], td_errors: &[f32]) -> Result<(), ReplayError> {
        let len = self.len;
        let Some(p) = &mut self.prioritized else { return Ok(()) };
        if let Some(&index) = indices.iter().find(|i| **i >= len) {
            return Err(ReplayError::BadIndex { index, len });
        }
        if let Some(&bad) = td_errors.iter().find(|d| !d.is_finite()) {
            return Err(ReplayError::BadPriority(bad));
        }
        for (i, d) in indices.iter().zip(td_errors) {
            let priority = d.abs() as f64 + p.settings.epsilon;
            p.max_priority = p.max_priority.max(priority);
            p.tree.set(*i, priority.powf(p.settings.alpha));
        }
        Ok(())
    }

    /// The prioritization settings, if any.
    pub fn priority_settings(&self) -> Option<Priority> {
        self.prioritized.as_ref().map(|p| p.settings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn t(x: f32) -> Transition {
        Transition { obs: vec![x, x], action: vec![x], reward: x, next_obs: vec![x + 1.0, x + 1.0], terminated: false, discount: 0.99 }
    }

    #[test]
    fn ring_overwrites_the_oldest_and_refuses_bad_input() {
        let mut b = ReplayBuffer::uniform(3, 2, 1).unwrap();
        for i in 0..5 {
            b.push(&t(i as f32)).unwrap();
        }
        assert_eq!(b.len(), 3);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let s = b.sample(3, 1.0, &mut rng).unwrap();
        assert!(s.rewards.iter().all(|r| *r >= 2.0), "{:?}", s.rewards);
        assert_eq!(b.push(&Transition { obs: vec![0.0], ..t(0.0) }), Err(ReplayError::Shape { field: "obs", expected: 2, got: 1 }));
        assert_eq!(b.push(&Transition { reward: f32::NAN, ..t(0.0) }), Err(ReplayError::NonFinite("reward")));
        assert_eq!(b.len(), 3);
        assert!(matches!(b.sample(4, 1.0, &mut rng), Err(ReplayError::NotEnough { have: 3, want: 4 })));
    }

    #[test]
    fn prioritized_sampling_follows_td_errors_and_weights_correct_it() {
        let mut b = ReplayBuffer::prioritized(8, 2, 1, Priority { alpha: 1.0, beta_start: 0.4, epsilon: 1e-6 }).unwrap();
        for i in 0..8 {
            b.push(&t(i as f32)).unwrap();
        }
        b.update_priorities(&[0, 1, 2, 3, 4, 5, 6, 7], &[1.0, 1.0, 2.0, 4.0, 1.0, 1.0, 2.0, 4.0]).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut counts = [0usize; 4];
        for _ in 0..5000 {
            for i in b.sample(8, 1.0, &mut rng).unwrap().indices {
                counts[i % 4] += 1;
            }
        }
        let total: usize = counts.iter().sum();
        for (i, p) in [0.125, 0.125, 0.25, 0.5].iter().enumerate() {
            assert!((counts[i] as f64 / total as f64 - p).abs() < 0.01, "{counts:?}");
        }
        // With β = 1 the weights undo the sampling bias exactly: w ∝ 1/p.
        let s = b.sample(8, 1.0, &mut rng).unwrap();
        for (i, w) in s.indices.iter().zip(&s.weights) {
            let expected = [1.0, 1.0, 0.5, 0.25][*i % 4];
            assert!((w - expected).abs() < 1e-5, "index {i} weight {w}");
        }
        assert_eq!(b.update_priorities(&[9], &[1.0]), Err(ReplayError::BadIndex { index: 9, len: 8 }));
        assert!(matches!(b.update_priorities(&[0], &[f32::NAN]), Err(ReplayError::BadPriority(_))));
    }

    #[test]
    fn beta_anneals_to_one() {
        let p = Priority::default();
        assert_eq!(p.beta(0.0), 0.4);
        assert_eq!(p.beta(1.0), 1.0);
        assert_eq!(p.beta(2.0), 1.0);
    }
}
