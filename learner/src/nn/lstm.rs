//! An LSTM cell stepped one time step at a time, so that its state can be reset in the
//! middle of a sequence where an episode starts (burn's `Lstm` runs whole sequences).

use burn::module::Module;
use burn::nn::Linear;
use burn::tensor::activation;
use rand::Rng;

use super::mlp::{linear_from, tanh};
use super::{Device, Tensor};

#[derive(Module, Debug)]
pub struct LstmCell {
    /// Input to the four gates (i, f, g, o), with the gates' bias.
    pub input: Linear,
    /// Hidden state to the four gates; its bias is redundant with `input`'s and dropped.
    pub recurrent: Linear,
    #[module(skip)]
    pub hidden_size: usize,
}

/// The (hidden, cell) state, each `[batch, hidden]`.
#[derive(Clone, Debug)]
pub struct LstmState {
    pub hidden: Tensor<2>,
    pub cell: Tensor<2>,
}

impl LstmState {
    pub fn zeros(batch: usize, hidden: usize, device: &Device) -> Self {
        Self { hidden: Tensor::zeros([batch, hidden], device), cell: Tensor::zeros([batch, hidden], device) }
    }
}

impl LstmCell {
    /// PyTorch's `nn.LSTM` initialisation (uniform ±1/√hidden), which sb3-contrib keeps.
    pub fn init(input_size: usize, hidden_size: usize, device: &Device, rng: &mut impl Rng) -> Self {
        let bound = 1.0 / (hidden_size as f32).sqrt();
        let gates = 4 * hidden_size;
        let mut uniform = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.random_range(-bound..=bound)).collect() };
        let (w_in, bias, w_rec) = (uniform(input_size * gates), uniform(gates), uniform(hidden_size * gates));
        Self {
            input: linear_from(w_in, Some(bias), input_size, gates, device),
            recurrent: linear_from(w_rec, None, hidden_size, gates, device),
            hidden_size,
        }
    }

    /// One step. `episode_start` (`[batch]`, 1.0 where a new episode begins) zeroes the
    /// state of those rows before it is used, so no memory leaks across episodes.
    pub fn step(&self, x: Tensor<2>, state: LstmState, episode_start: Tensor<1>) -> LstmState {
        self.step_projected(self.input.forward(x), state, episode_start)
    }

    /// [`step`](Self::step) with the input already projected to the gates (`x·W + b`),
    /// so a sequence can project all its inputs in one matrix product.
    pub fn step_projected(&self, input_gates: Tensor<2>, state: LstmState, episode_start: Tensor<1>) -> LstmState {
        let [b, _] = input_gates.dims();
        let h = self.hidden_size;
        let keep = episode_start.neg().add_scalar(1.0).reshape([b, 1]);
        let (hidden, cell) = (state.hidden.mul(keep.clone()), state.cell.mul(keep));
        let gates = input_gates + self.recurrent.forward(hidden);
        let i = activation::sigmoid(gates.clone().slice([0..b, 0..h]));
        let f = activation::sigmoid(gates.clone().slice([0..b, h..2 * h]));
        let g = tanh(gates.clone().slice([0..b, 2 * h..3 * h]));
        let o = activation::sigmoid(gates.slice([0..b, 3 * h..4 * h]));
        let cell = f.mul(cell) + i.mul(g);
        let hidden = o.mul(tanh(cell.clone()));
        LstmState { hidden, cell }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{infer_device, matrix, values, vector};
    use rand::SeedableRng;

    #[test]
    fn episode_start_resets_the_state() {
        let dev = infer_device();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let cell = LstmCell::init(3, 8, &dev, &mut rng);
        let x = matrix(&[0.5, -1.0, 2.0, 0.1, 0.2, 0.3], 2, 3, &dev);
        let mut s = LstmState::zeros(2, 8, &dev);
        for _ in 0..5 {
            s = cell.step(x.clone(), s, vector(&[0.0, 0.0], &dev));
        }
        // Row 0 restarts, row 1 carries on: row 0 must equal a fresh start, row 1 must not.
        let after = cell.step(x.clone(), s, vector(&[1.0, 0.0], &dev));
        let fresh = cell.step(x, LstmState::zeros(2, 8, &dev), vector(&[0.0, 0.0], &dev));
        let (a, f) = (values(after.hidden), values(fresh.hidden));
        assert_eq!(&a[..8], &f[..8]);
        assert!(a[8..].iter().zip(&f[8..]).any(|(p, q)| (p - q).abs() > 1e-4));
    }

    #[test]
    fn gradients_match_finite_differences() {
        use crate::nn::params::{export, import};
        use crate::nn::train_device;
        use burn::module::Module;
        let dev = train_device();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let cell = LstmCell::init(2, 3, &dev, &mut rng);
        let x = [0.7f32, -0.4, 0.2, 0.9];
        // Loss: sum of the hidden state after three steps of a batch of two.
        let loss_of = |c: &LstmCell| {
            let mut s = LstmState::zeros(2, 3, &dev);
            for _ in 0..3 {
                s = c.step(matrix(&x, 2, 2, &dev), s, vector(&[0.0, 0.0], &dev));
            }
            s.hidden.sum()
        };
        let grads = loss_of(&cell).backward();
        let analytic = values(cell.recurrent.weight.val().grad(&grads).expect("weight has a gradient"));
        let base = export(&cell.valid());
        let eps = 1e-2f32;
        for k in [0usize, 5, 17, 30] {
            let probe = |delta: f32| {
                let mut t = base.clone();
                t.get_mut("recurrent.weight").expect("named").values[k] += delta;
                crate::nn::scalar(loss_of(&import(LstmCell::init(2, 3, &dev, &mut rand_chacha::ChaCha8Rng::seed_from_u64(9)), &t).expect("same shape")))
            };
            let numeric = (probe(eps) - probe(-eps)) / (2.0 * eps);
            assert!((numeric - analytic[k]).abs() < 2e-3 + 1e-2 * analytic[k].abs(), "dW[{k}]: numeric {numeric}, analytic {}", analytic[k]);
        }
    }
}
