//! The image half of a multi-input policy (SB3's `MultiInputPolicy`: a `CombinedExtractor`
//! runs a CNN over each image and flattens the vectors): observations whose first values
//! are a picture and whose rest is a vector. The CNN's features and the vector, joined,
//! are what the actor and critic MLPs take.

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::activation;
use burn::tensor::module::conv2d;
use burn::tensor::ops::ConvOptions;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::init::{Init, orthogonal};
use super::mlp::linear;
use super::{Device, Tensor, TensorData};

/// One convolution: `filters` square kernels of side `kernel`, moved by `stride`, no
/// padding, ReLU after.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConvLayer {
    pub filters: usize,
    pub kernel: usize,
    pub stride: usize,
}

/// Where the picture is in the observation and the CNN that reads it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageInput {
    /// The picture: the observation's first `channels × height × width` values, channel
    /// by channel, each row-major.
    pub channels: usize,
    pub height: usize,
    pub width: usize,
    pub conv: Vec<ConvLayer>,
    /// The linear layer after the convolutions (ReLU after it).
    pub features: usize,
}

impl ImageInput {
    /// Nature DQN's CNN (SB3's `NatureCNN`: 32 8×8/4, 64 4×4/2, 64 3×3/1, 512 features)
    /// cut to a quarter of its filters and 128 features, so that PPO's 1,280 minibatches
    /// per 8,192-step update stay within minutes on two cores.
    pub fn small_nature(channels: usize, height: usize, width: usize) -> Self {
        let conv = vec![ConvLayer { filters: 8, kernel: 8, stride: 4 }, ConvLayer { filters: 16, kernel: 4, stride: 2 }, ConvLayer { filters: 16, kernel: 3, stride: 1 }];
        Self { channels, height, width, conv, features: 128 }
    }

    /// The picture's values.
    pub fn len(&self) -> usize {
        self.channels * self.height * self.width
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// (channels, height, width) after each convolution; `None` where a kernel no longer
    /// fits or a layer has a zero size.
    pub fn shapes(&self) -> Option<Vec<(usize, usize, usize)>> {
        let mut shape = (self.channels, self.height, self.width);
        let mut out = Vec::with_capacity(self.conv.len());
        for c in &self.conv {
            if c.filters == 0 || c.kernel == 0 || c.stride == 0 || c.kernel > shape.1 || c.kernel > shape.2 {
                return None;
            }
            shape = (c.filters, (shape.1 - c.kernel) / c.stride + 1, (shape.2 - c.kernel) / c.stride + 1);
            out.push(shape);
        }
        Some(out)
    }

    /// Why this CNN cannot read the observations of `obs_dim` values, if it cannot.
    pub fn problem(&self, obs_dim: usize) -> Option<String> {
        if self.is_empty() || self.features == 0 {
            return Some(format!("channels, height, width and features must be positive, got {self:?}"));
        }
        if self.len() > obs_dim {
            return Some(format!("a {}×{}×{} picture is {} values, the observation only {obs_dim}", self.channels, self.height, self.width, self.len()));
        }
        if self.shapes().is_none() {
            return Some(format!("the convolutions {:?} do not fit a {}×{} picture", self.conv, self.height, self.width));
        }
        None
    }

    /// The features the encoder gives an MLP: the CNN's and the vector's.
    pub fn output(&self, obs_dim: usize) -> usize {
        self.features + obs_dim - self.len()
    }

    pub fn init(&self, device: &Device, rng: &mut impl Rng) -> ImageEncoder {
        let gain = std::f32::consts::SQRT_2;
        let mut input = self.channels;
        let conv = self
            .conv
            .iter()
            .map(|c| {
                let fan_in = input * c.kernel * c.kernel;
                // [filters, in, k, k]: each filter one row of an orthogonal matrix (SB3's
                // orthogonal init of every conv and linear layer, gain √2).
                let w = orthogonal(c.filters, fan_in, gain, rng);
                input = c.filters;
                Conv {
                    weight: Param::from_tensor(Tensor::from_data(TensorData::new(w, [c.filters, fan_in / (c.kernel * c.kernel), c.kernel, c.kernel]), device)),
                    bias: Param::from_tensor(Tensor::from_data(TensorData::new(vec![0.0f32; c.filters], [c.filters]), device)),
                    stride: c.stride,
                }
            })
            .collect();
        let (f, h, w) = *self.shapes().expect("checked by problem()").last().unwrap_or(&(self.channels, self.height, self.width));
        ImageEncoder { conv, linear: linear(f * h * w, self.features, Init::Orthogonal { gain }, device, rng), shape: [self.channels, self.height, self.width] }
    }
}

#[derive(Module, Debug)]
pub struct Conv {
    pub weight: Param<Tensor<4>>,
    pub bias: Param<Tensor<1>>,
    #[module(skip)]
    pub stride: usize,
}

#[derive(Module, Debug)]
pub struct ImageEncoder {
    pub conv: Vec<Conv>,
    pub linear: Linear,
    #[module(skip)]
    pub shape: [usize; 3],
}

impl ImageEncoder {
    /// `[batch, obs_dim]` observations → `[batch, features + vector]`: the CNN's
    /// features of the picture, then the observation's remaining values as they are.
    pub fn forward(&self, obs: Tensor<2>) -> Tensor<2> {
        let [b, d] = obs.dims();
        let [c, h, w] = self.shape;
        let n = c * h * w;
        let mut x: Tensor<4> = obs.clone().slice([0..b, 0..n]).reshape([b, c, h, w]);
        for layer in &self.conv {
            x = activation::relu(conv2d(x, layer.weight.val(), Some(layer.bias.val()), ConvOptions::new([layer.stride; 2], [0, 0], [1, 1], 1)));
        }
        let [_, f, fh, fw] = x.dims();
        let features = activation::relu(self.linear.forward(x.reshape([b, f * fh * fw])));
        if n == d { features } else { Tensor::cat(vec![features, obs.slice([0..b, n..d])], 1) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{infer_device, matrix, train_device, values};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn the_encoder_reads_the_picture_and_passes_the_vector_through() {
        let cnn = ImageInput::small_nature(1, 64, 64);
        assert_eq!(cnn.shapes(), Some(vec![(8, 15, 15), (16, 6, 6), (16, 4, 4)]));
        assert_eq!(cnn.problem(64 * 64 + 21), None);
        assert!(cnn.problem(100).is_some_and(|p| p.contains("4096 values")));
        assert!(ImageInput { height: 6, width: 6, ..cnn.clone() }.problem(64).is_some_and(|p| p.contains("do not fit")));
        let device = infer_device();
        let enc = cnn.init(&device, &mut ChaCha8Rng::seed_from_u64(0));
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let obs: Vec<f32> = (0..3 * (4096 + 2)).map(|_| rng.random::<f32>()).collect();
        let out = values(enc.forward(matrix(&obs, 3, 4098, &device)));
        assert_eq!(out.len(), 3 * 130);
        for r in 0..3 {
            assert_eq!(&out[r * 130 + 128..(r + 1) * 130], &obs[r * 4098 + 4096..(r + 1) * 4098], "row {r}: the vector part unchanged");
            assert!(out[r * 130..r * 130 + 128].iter().any(|v| *v > 0.0), "row {r}: features");
        }
        // The features depend on the picture: a changed picture changes them.
        let mut other = obs.clone();
        other[..4096].iter_mut().for_each(|v| *v = 1.0 - *v);
        let out2 = values(enc.forward(matrix(&other, 3, 4098, &device)));
        assert!(out[..128].iter().zip(&out2[..128]).any(|(a, b)| (a - b).abs() > 1e-3));
    }

    #[test]
    fn gradients_reach_every_convolution() {
        let device = train_device();
        let cnn = ImageInput::small_nature(1, 40, 40);
        let enc = cnn.init(&device, &mut ChaCha8Rng::seed_from_u64(0));
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let obs: Vec<f32> = (0..4 * 1601).map(|_| rng.random::<f32>()).collect();
        let loss = enc.forward(matrix(&obs, 4, 1601, &device)).sum();
        let grads = loss.backward();
        for (i, c) in enc.conv.iter().enumerate() {
            let g = c.weight.val().grad(&grads).expect("a gradient");
            assert!(values(g).iter().any(|v| v.abs() > 0.0), "conv {i} gets no gradient");
        }
    }
}
