//! RMSProp, as the paper trains every policy (lr 0.001, α 0.98, ε 1e-8), with PyTorch's
//! update rule: `v ← α v + (1 − α) g²`, `θ ← θ − lr · g / (√v + ε)`.
use rayon::prelude::*;

use crate::grad::Tensors;
use crate::ppo::BLOCK;

/// RMSProp state for one parameter set (one running mean of squares per parameter).
#[derive(Debug, Clone, PartialEq)]
pub struct RmsProp {
    /// Learning rate.
    pub lr: f32,
    /// Smoothing constant α.
    pub alpha: f32,
    /// Term added to the denominator.
    pub eps: f32,
    square_avg: Vec<Vec<f32>>,
}

impl RmsProp {
    /// A fresh optimiser for parameters shaped like `params`.
    pub fn new<T: Tensors + ?Sized>(params: &T, lr: f32, alpha: f32, eps: f32) -> Self {
        RmsProp {
            lr,
            alpha,
            eps,
            square_avg: params
                .tensors()
                .iter()
                .map(|t| vec![0.0; t.len()])
                .collect(),
        }
    }

    /// The running means of squares, tensor by tensor (for checkpoints).
    pub fn state(&self) -> &[Vec<f32>] {
        &self.square_avg
    }

    /// Restores the running means (from a checkpoint); the shapes must match.
    pub fn set_state(&mut self, state: Vec<Vec<f32>>) -> Result<(), String> {
        if state.len() != self.square_avg.len()
            || state
                .iter()
                .zip(&self.square_avg)
                .any(|(a, b)| a.len() != b.len())
        {
            return Err("optimiser state does not match the model's shapes".into());
        }
        self.square_avg = state;
        Ok(())
    }

    /// One step `params -= lr · grad / (√v + ε)`, element-wise, in parallel over fixed
    /// blocks (each element's arithmetic is the same whatever the split).
    pub fn step<T: Tensors + ?Sized>(&mut self, params: &mut T, grad: &T) {
        self.step_scaled(params, grad, None);
    }

    /// [`RmsProp::step`] with the gradient `scale · grad` when `scale` is given: each
    /// element's product is the one scaling `grad` in place first would store, without the
    /// pass over it.
    pub fn step_scaled<T: Tensors + ?Sized>(
        &mut self,
        params: &mut T,
        grad: &T,
        scale: Option<f32>,
    ) {
        let (alpha, lr, eps) = (self.alpha, self.lr, self.eps);
        for ((p, g), v) in params
            .tensors_mut()
            .into_iter()
            .zip(grad.tensors())
            .zip(self.square_avg.iter_mut())
        {
            p.par_chunks_mut(BLOCK)
                .zip(v.par_chunks_mut(BLOCK))
                .zip(g.par_chunks(BLOCK))
                .for_each(|((p, v), g)| {
                    crate::simd::widest(
                        #[inline(always)]
                        || match scale {
                            None => rmsprop_block(p, v, g, 1.0, false, alpha, lr, eps),
                            Some(s) => rmsprop_block(p, v, g, s, true, alpha, lr, eps),
                        },
                    )
                });
        }
    }
}

/// RMSProp on one block, with the gradient scaled by `s` when `scaled`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn rmsprop_block(
    p: &mut [f32],
    v: &mut [f32],
    g: &[f32],
    s: f32,
    scaled: bool,
    alpha: f32,
    lr: f32,
    eps: f32,
) {
    for ((pi, &gi), vi) in p.iter_mut().zip(g).zip(v.iter_mut()) {
        let gi = if scaled { gi * s } else { gi };
        *vi = alpha * *vi + (1.0 - alpha) * gi * gi;
        *pi -= lr * gi / (vi.sqrt() + eps);
    }
}
