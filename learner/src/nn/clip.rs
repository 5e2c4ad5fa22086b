//! Global-norm gradient clipping (PyTorch's `clip_grad_norm_`), which burn lacks: burn
//! clips each tensor on its own, which changes the update's direction; scaling all
//! gradients by one factor keeps it.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;

use super::Tensor;

/// Scale all of `module`'s gradients so that their joint L2 norm is at most `max_norm`;
/// returns the norm before clipping (what SB3 and CleanRL log).
pub fn clip_grad_norm<M: Module>(module: &M, grads: GradientsParams, max_norm: f32) -> (GradientsParams, f32) {
    struct SumSquares<'a> {
        grads: &'a GradientsParams,
        total: Option<Tensor<1>>,
    }
    impl ModuleVisitor for SumSquares<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.get::<D>(param.id) {
                let s = g.powi_scalar(2).sum();
                self.total = Some(match self.total.take() {
                    Some(t) => t + s,
                    None => s,
                });
            }
        }
    }
    struct Scale {
        grads: GradientsParams,
        factor: f32,
    }
    impl ModuleVisitor for Scale {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.remove::<D>(param.id) {
                self.grads.register(param.id, g.mul_scalar(self.factor));
            }
        }
    }
    let mut sum = SumSquares { grads: &grads, total: None };
    module.visit(&mut sum);
    let norm = sum.total.map(|t| super::scalar(t).sqrt()).unwrap_or(0.0);
    // PyTorch adds 1e-6 to the norm so a zero gradient never divides by zero.
    let factor = max_norm / (norm + 1e-6);
    if factor >= 1.0 || !norm.is_finite() {
        return (grads, norm);
    }
    let mut scale = Scale { grads, factor };
    module.visit(&mut scale);
    (scale.grads, norm)
}
