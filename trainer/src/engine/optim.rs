//! RMSProp, as the paper trains every policy (lr 0.001, α 0.98, ε 1e-8), with PyTorch's
//! update rule: `v ← α v + (1 − α) g²`, `θ ← θ − lr · g / (√v + ε)`.
//!
//! Live columns: a sparse first layer has columns no input of the run ever activates (a 9×9
//! map uses 567 of the 1008 input columns). Where the running mean `v` and the gradient `g`
//! are both `+0`, the step is an exact no-op: `α·(+0) + (1 − α)·(+0)·(+0) = +0` keeps `v`, and
//! `θ − lr·(+0)/(√(+0) + ε) = θ − (+0) = θ` keeps every `θ`, `−0` included. (`v` is never
//! `−0`: it starts at `+0` and adds non-negative terms.) So the PPO update tells the optimiser
//! which columns its gradients may write ([`RmsProp::note_written`]); a tensor so tracked
//! is stepped only on its live columns, those written at some time or holding a nonzero `v`.
//! Every other element would come out of the step unchanged, bit for bit.
use std::ops::Range;

use rayon::prelude::*;

use crate::engine::grad::Tensors;

/// Elements per parallel block of the element-wise passes over whole parameter sets
/// (reduction, clipping, norm, optimiser). Fixed, so no result depends on the thread count.
pub const BLOCK: usize = 8192;

/// RMSProp state for one parameter set (one running mean of squares per parameter).
#[derive(Debug, Clone)]
pub struct RmsProp {
    /// Learning rate.
    pub lr: f32,
    /// Smoothing constant α.
    pub alpha: f32,
    /// Term added to the denominator.
    pub eps: f32,
    square_avg: Vec<Vec<f32>>,
    /// Per tensor, its live columns when the update tracks them (`None`: every element is
    /// stepped). Derived state: equality and checkpoints ignore it.
    live: Vec<Option<Live>>,
}

impl PartialEq for RmsProp {
    fn eq(&self, other: &Self) -> bool {
        self.lr == other.lr
            && self.alpha == other.alpha
            && self.eps == other.eps
            && self.square_avg == other.square_avg
    }
}

/// The live columns of one tracked tensor (column-major, `rows` elements a column).
#[derive(Debug, Clone)]
struct Live {
    rows: usize,
    /// `marked[j]`: column `j` may hold a nonzero `v` or gradient.
    marked: Vec<bool>,
    /// The marked columns as ascending, disjoint element ranges.
    runs: Vec<Range<usize>>,
    /// `runs` lags behind `marked`.
    stale: bool,
}

impl Live {
    /// The columns of `v` (`rows` a column) with a nonzero element.
    fn from_state(v: &[f32], rows: usize) -> Live {
        let marked = v
            .chunks(rows)
            .map(|column| column.iter().any(|&x| x != 0.0))
            .collect();
        Live {
            rows,
            marked,
            runs: Vec::new(),
            stale: true,
        }
    }

    fn refresh(&mut self, len: usize) {
        if !self.stale {
            return;
        }
        self.runs.clear();
        for (j, &m) in self.marked.iter().enumerate() {
            if !m {
                continue;
            }
            let (start, end) = (j * self.rows, ((j + 1) * self.rows).min(len));
            match self.runs.last_mut() {
                Some(last) if last.end == start => last.end = end,
                _ => self.runs.push(start..end),
            }
        }
        self.stale = false;
    }
}

/// Calls `f` with the parts of the element range `block` (a block of a tensor) that lie in
/// `runs` (ascending, disjoint), as ranges relative to the block's start, in order; with the
/// whole block when `runs` is `None`.
#[inline(always)]
pub(crate) fn for_live_parts(
    block: Range<usize>,
    runs: Option<&[Range<usize>]>,
    mut f: impl FnMut(Range<usize>),
) {
    let Some(runs) = runs else {
        f(0..block.len());
        return;
    };
    // The first run that ends after the block starts.
    let first = runs.partition_point(|r| r.end <= block.start);
    for r in &runs[first..] {
        if r.start >= block.end {
            break;
        }
        let (s, e) = (r.start.max(block.start), r.end.min(block.end));
        f(s - block.start..e - block.start);
    }
}

impl RmsProp {
    /// A fresh optimiser for parameters shaped like `params`.
    pub fn new<T: Tensors + ?Sized>(params: &T, lr: f32, alpha: f32, eps: f32) -> Self {
        let square_avg: Vec<Vec<f32>> = params
            .tensors()
            .iter()
            .map(|t| vec![0.0; t.len()])
            .collect();
        RmsProp {
            lr,
            alpha,
            eps,
            live: vec![None; square_avg.len()],
            square_avg,
        }
    }

    /// Records that a gradient for tensor `tensor` (column-major, `rows` elements a column)
    /// may be nonzero in the given columns (`None`: anywhere), and starts tracking the
    /// tensor's live columns if it was not tracked. Untracked tensors are stepped whole.
    ///
    /// Once a tensor is tracked, every gradient later passed to a step must be `+0` outside
    /// the columns noted so far (the PPO update notes each chunk's written columns before
    /// its step; the chunk buffers never hold `−0`, as sums that start at `+0` cannot).
    pub fn note_written(&mut self, tensor: usize, rows: usize, columns: Option<&[u32]>) {
        let Some(v) = self.square_avg.get(tensor) else {
            return;
        };
        if rows == 0 || !v.len().is_multiple_of(rows) {
            return;
        }
        let live = self.live[tensor].get_or_insert_with(|| Live::from_state(v, rows));
        if live.rows != rows {
            // Another column shape than the one tracked: step the tensor whole from now on.
            live.marked.iter_mut().for_each(|m| *m = true);
            live.stale = true;
            return;
        }
        match columns {
            None => {
                if live.marked.iter().any(|m| !m) {
                    live.marked.iter_mut().for_each(|m| *m = true);
                    live.stale = true;
                }
            }
            Some(cols) => {
                for &j in cols {
                    if let Some(m) = live.marked.get_mut(j as usize)
                        && !*m
                    {
                        *m = true;
                        live.stale = true;
                    }
                }
            }
        }
    }

    /// The live element ranges of every tensor (`None`: the whole tensor), brought up to
    /// date with what [`RmsProp::note_written`] recorded.
    pub fn live_runs(&mut self) -> Vec<Option<&[Range<usize>]>> {
        for (live, v) in self.live.iter_mut().zip(&self.square_avg) {
            if let Some(l) = live {
                l.refresh(v.len());
            }
        }
        self.live
            .iter()
            .map(|l| l.as_ref().map(|l| l.runs.as_slice()))
            .collect()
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
        // Live columns are derived again from the restored means when tracking resumes.
        self.live.iter_mut().for_each(|l| *l = None);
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
        for (t, live) in self.live.iter_mut().enumerate() {
            if let Some(l) = live {
                l.refresh(self.square_avg[t].len());
            }
        }
        for (((p, g), v), live) in params
            .tensors_mut()
            .into_iter()
            .zip(grad.tensors())
            .zip(self.square_avg.iter_mut())
            .zip(&self.live)
        {
            let runs = live.as_ref().map(|l| l.runs.as_slice());
            p.par_chunks_mut(BLOCK)
                .zip(v.par_chunks_mut(BLOCK))
                .zip(g.par_chunks(BLOCK))
                .enumerate()
                .for_each(|(k, ((p, v), g))| {
                    crate::engine::simd::widest(
                        #[inline(always)]
                        || {
                            let block = k * BLOCK..k * BLOCK + p.len();
                            for_live_parts(
                                block,
                                runs,
                                #[inline(always)]
                                |r| {
                                    let (p, v, g) = (&mut p[r.clone()], &mut v[r.clone()], &g[r]);
                                    match scale {
                                        None => rmsprop_block(p, v, g, 1.0, false, alpha, lr, eps),
                                        Some(s) => rmsprop_block(p, v, g, s, true, alpha, lr, eps),
                                    }
                                },
                            )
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
