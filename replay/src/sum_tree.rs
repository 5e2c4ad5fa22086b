//! A binary sum tree over leaf priorities: O(log n) update and prefix-sum search.

/// Leaves are stored at `nodes[capacity ..]` of an implicit binary tree whose internal node
/// `i` holds the sum of its children `2i` and `2i + 1`; `capacity` is a power of two.
#[derive(Clone, Debug)]
pub struct SumTree {
    capacity: usize,
    nodes: Vec<f64>,
}

impl SumTree {
    /// A tree with at least `len` leaves, all zero.
    pub fn new(len: usize) -> Self {
        let capacity = len.max(1).next_power_of_two();
        Self { capacity, nodes: vec![0.0; 2 * capacity] }
    }

    /// Number of leaves (the capacity rounded up to a power of two).
    pub fn leaves(&self) -> usize {
        self.capacity
    }

    pub fn total(&self) -> f64 {
        self.nodes[1]
    }

    pub fn get(&self, leaf: usize) -> f64 {
        self.nodes[self.capacity + leaf]
    }

    /// Set one leaf's priority (finite, ≥ 0) and refresh its ancestors.
    pub fn set(&mut self, leaf: usize, priority: f64) {
        debug_assert!(priority.is_finite() && priority >= 0.0);
        let mut i = self.capacity + leaf;
        self.nodes[i] = priority;
        while i > 1 {
            i /= 2;
            self.nodes[i] = self.nodes[2 * i] + self.nodes[2 * i + 1];
        }
    }

    /// The leaf whose cumulative-priority interval contains `mass` ∈ [0, total): leaf `i`
    /// is found with probability `p_i / total` when `mass` is uniform.
    pub fn find(&self, mut mass: f64) -> usize {
        let mut i = 1;
        while i < self.capacity {
            let left = self.nodes[2 * i];
            if mass < left || self.nodes[2 * i + 1] == 0.0 {
                i *= 2;
            } else {
                mass -= left;
                i = 2 * i + 1;
            }
        }
        i - self.capacity
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn sampling_follows_priorities() {
        let p = [1.0, 0.0, 3.0, 6.0, 0.5];
        let mut tree = SumTree::new(p.len());
        for (i, v) in p.iter().enumerate() {
            tree.set(i, *v);
        }
        assert!((tree.total() - 10.5).abs() < 1e-12);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let n = 200_000;
        let mut counts = [0usize; 5];
        for _ in 0..n {
            counts[tree.find(rng.random::<f64>() * tree.total())] += 1;
        }
        for i in 0..p.len() {
            let expected = p[i] / 10.5;
            let seen = counts[i] as f64 / n as f64;
            assert!((seen - expected).abs() < 0.005, "leaf {i}: {seen} vs {expected}");
        }
        assert_eq!(counts[1], 0, "a zero-priority leaf is never drawn");
    }

    #[test]
    fn updates_keep_the_sum() {
        let mut tree = SumTree::new(6);
        for i in 0..6 {
            tree.set(i, i as f64);
        }
        tree.set(3, 10.0);
        assert!((tree.total() - (0.0 + 1.0 + 2.0 + 10.0 + 4.0 + 5.0)).abs() < 1e-12);
        assert_eq!(tree.find(3.0), 3);
        assert_eq!(tree.find(0.5), 1);
    }
}
