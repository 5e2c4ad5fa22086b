//! Neural-network building blocks on burn's pure-Rust `flex` CPU backend.
//!
//! Training runs on `Device::flex().autodiff()`, inference on `Device::flex()`. Weights
//! are initialised from our own seeded random stream (not burn's global one), so a run
//! is reproducible from its seed alone.

pub mod clip;
pub mod cnn;
pub mod distributions;
pub mod init;
pub mod lstm;
pub mod mlp;
pub mod params;

pub use burn::tensor::{Device, Int, Tensor, TensorData};
pub use clip::clip_grad_norm;
pub use cnn::{ConvLayer, ImageEncoder, ImageInput};
pub use distributions::{Categorical, DiagGaussian};
pub use init::Init;
pub use lstm::{LstmCell, LstmState};
pub use mlp::{Activation, Mlp, MlpConfig};

/// The device gradients are taken on.
pub fn train_device() -> Device {
    Device::flex().autodiff()
}

/// The device actors run inference on (no autodiff graph).
pub fn infer_device() -> Device {
    Device::flex()
}

/// A `[rows, cols]` tensor from row-major data.
pub fn matrix(data: &[f32], rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    debug_assert_eq!(data.len(), rows * cols);
    Tensor::from_data(TensorData::new(data.to_vec(), [rows, cols]), device)
}

/// A 1-D tensor.
pub fn vector(data: &[f32], device: &Device) -> Tensor<1> {
    Tensor::from_data(TensorData::new(data.to_vec(), [data.len()]), device)
}

/// A 1-D integer tensor.
pub fn int_vector(data: &[i64], device: &Device) -> Tensor<1, Int> {
    Tensor::from_data(TensorData::new(data.to_vec(), [data.len()]), device)
}

/// The values of a tensor, row-major.
pub fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_into_vec::<f32>().expect("float tensors hold f32 on the flex backend")
}

/// The single value of a one-element tensor.
pub fn scalar(t: Tensor<1>) -> f32 {
    values(t)[0]
}
