//! Multi-layer perceptrons with configurable widths and activations.

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::activation;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::init::{Init, linear_weights};
use super::{Device, Tensor, TensorData};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    Tanh,
    Relu,
    /// Slope 0.01 for negative inputs (PyTorch's default).
    LeakyRelu,
}

impl Activation {
    pub fn apply<const D: usize>(self, x: Tensor<D>) -> Tensor<D> {
        match self {
            Activation::Tanh => tanh(x),
            Activation::Relu => activation::relu(x),
            Activation::LeakyRelu => activation::leaky_relu(x, 0.01),
        }
    }
}

/// tanh(x) = 2σ(2x) − 1. Profiling PPO on the flex backend showed 57 % of the time in
/// libm's `tanhf`/`expm1f`; the sigmoid op costs one `expf` and has a fused backward,
/// and the identity is exact (up to rounding) for every finite x.
pub fn tanh<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    activation::sigmoid(x.mul_scalar(2.0)).mul_scalar(2.0).sub_scalar(1.0)
}

/// Shape and initialisation of an MLP: `input → hidden[0] → … → output`, the activation
/// after every hidden layer and none after the output layer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MlpConfig {
    pub input: usize,
    pub hidden: Vec<usize>,
    pub output: usize,
    pub activation: Activation,
    pub hidden_init: Init,
    pub output_init: Init,
}

impl MlpConfig {
    pub fn new(input: usize, hidden: &[usize], output: usize, activation: Activation) -> Self {
        Self { input, hidden: hidden.to_vec(), output, activation, hidden_init: Init::TorchDefault, output_init: Init::TorchDefault }
    }

    pub fn with_init(mut self, hidden: Init, output: Init) -> Self {
        self.hidden_init = hidden;
        self.output_init = output;
        self
    }

    pub fn init(&self, device: &Device, rng: &mut impl Rng) -> Mlp {
        let widths: Vec<usize> = std::iter::once(self.input).chain(self.hidden.iter().copied()).chain([self.output]).collect();
        let last = widths.len() - 2;
        let layers = widths
            .windows(2)
            .enumerate()
            .map(|(i, w)| linear(w[0], w[1], if i == last { self.output_init } else { self.hidden_init }, device, rng))
            .collect();
        Mlp { layers, activation: self.activation }
    }
}

/// A linear layer drawn from `rng`.
pub fn linear(fan_in: usize, fan_out: usize, init: Init, device: &Device, rng: &mut impl Rng) -> Linear {
    let (w, b) = linear_weights(fan_in, fan_out, init, rng);
    linear_from(w, Some(b), fan_in, fan_out, device)
}

/// A linear layer with the given row-major `[fan_in, fan_out]` weights and bias.
pub fn linear_from(w: Vec<f32>, b: Option<Vec<f32>>, fan_in: usize, fan_out: usize, device: &Device) -> Linear {
    Linear {
        weight: Param::from_tensor(Tensor::from_data(TensorData::new(w, [fan_in, fan_out]), device)),
        bias: b.map(|b| Param::from_tensor(Tensor::from_data(TensorData::new(b, [fan_out]), device))),
    }
}

#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    #[module(skip)]
    pub activation: Activation,
}

impl Mlp {
    pub fn forward<const D: usize>(&self, mut x: Tensor<D>) -> Tensor<D> {
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(x);
            if i < last {
                x = self.activation.apply(x);
            }
        }
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{infer_device, values, vector};

    #[test]
    fn tanh_by_sigmoid_matches_tanh() {
        let xs: Vec<f32> = (-400..=400).map(|i| i as f32 * 0.05).chain([-1e30, 1e30, 0.0]).collect();
        let ys = values(tanh(vector(&xs, &infer_device())));
        for (x, y) in xs.iter().zip(ys) {
            assert!((y - x.tanh()).abs() < 2e-7, "tanh({x}) = {y}, expected {}", x.tanh());
        }
    }
}
