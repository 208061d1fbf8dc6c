//! The PPO engine every HGR stage shares: GAE, and the clipped-surrogate update over shuffled
//! minibatches with RMSProp.
//!
//! Determinism: a minibatch is cut into chunks by its size alone ([`chunk_len`]), whatever
//! the thread count; each chunk's gradient is accumulated sample by sample into its own
//! buffer (in parallel), and the buffers are then added in chunk order. Every sum therefore
//! has one fixed order, and the same seed gives the same weights, bit for bit, on one thread
//! or many.
//!
//! Implementation details (what deviates from the paper, which does not spell PPO out):
//! the value loss is unclipped; advantages are normalised per minibatch over the samples that
//! carry PPO weight; the gradient's global norm is clipped to `max_grad_norm`; the learning
//! rate is constant.
use std::fmt;

use hgr_core::rng::Pcg32;
use rayon::prelude::*;

use crate::engine::grad::{ChunkScratch, Tensors};
use crate::engine::loss::{LossCoefs, LossStats, Target};
use crate::engine::optim::RmsProp;

/// The most samples a gradient chunk holds ([`chunk_len`]).
pub const CHUNK: usize = 512;

/// Samples per gradient chunk of a minibatch of `samples`: the unit of parallel work, a
/// function of the minibatch's size only, so that results do not depend on the number of
/// threads. The chunks come in an even number (1024 samples: two of 512) of equal size (the
/// last may be shorter), at most [`CHUNK`] each: few chunks mean few buffers to clear and
/// add, and an even number of equal ones keeps two threads equally busy.
pub fn chunk_len(samples: usize) -> usize {
    samples.div_ceil(2 * chunk_pairs(samples)).max(1)
}

/// Pairs of chunks a minibatch of `samples` is cut into ([`chunk_len`]; one pair at least).
fn chunk_pairs(samples: usize) -> usize {
    samples.div_ceil(2 * CHUNK).max(1)
}

/// PPO and optimiser settings. Defaults are the paper's where it gives them (RMSProp lr
/// 0.001, α 0.98, ε 1e-8; clipping 0.2) and common PPO practice elsewhere.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Discount factor γ.
    pub gamma: f32,
    /// GAE parameter λ.
    pub gae_lambda: f32,
    /// Surrogate clipping range ε (paper: 0.2).
    pub clip: f32,
    /// Value-loss coefficient.
    pub vf_coef: f32,
    /// Entropy-bonus coefficient (the paper's β = 0.01 for the monitor).
    pub ent_coef: f32,
    /// Global gradient-norm limit.
    pub max_grad_norm: f32,
    /// Passes over each batch.
    pub epochs: usize,
    /// Minibatches per pass.
    pub minibatches: usize,
    /// Normalise advantages per minibatch.
    pub norm_adv: bool,
    /// RMSProp learning rate (paper: 0.001).
    pub lr: f32,
    /// RMSProp smoothing α (paper: 0.98).
    pub rms_alpha: f32,
    /// RMSProp ε (paper: 1e-8).
    pub rms_eps: f32,
    /// Softmax temperature τ of a categorical policy (1): the policy that acts and is
    /// trained is `softmax(logits / τ)`; its greedy action does not depend on τ. Not part
    /// of a config file: set by the stage that samples with it (the student's fine-tuning,
    /// [`crate::algo::hgr::StudentFinetune`]), which must sample with the same τ.
    #[serde(skip)]
    pub temperature: f32,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            gamma: 0.99,
            gae_lambda: 0.95,
            clip: 0.2,
            vf_coef: 0.5,
            ent_coef: 0.01,
            max_grad_norm: 0.5,
            epochs: 4,
            minibatches: 4,
            norm_adv: true,
            lr: 0.001,
            rms_alpha: 0.98,
            rms_eps: 1e-8,
            temperature: 1.0,
        }
    }
}

impl PpoConfig {
    /// The loss coefficients.
    pub fn coefs(&self) -> LossCoefs {
        LossCoefs {
            clip: self.clip,
            vf: self.vf_coef,
            ent: self.ent_coef,
            inv_temp: 1.0 / self.temperature,
            gaussian_dims: usize::MAX,
        }
    }

    /// A fresh RMSProp for `params` with these settings.
    pub fn optimizer<T: Tensors + ?Sized>(&self, params: &T) -> RmsProp {
        RmsProp::new(params, self.lr, self.rms_alpha, self.rms_eps)
    }

    /// Checks every value, naming the first bad one.
    pub fn validate(&self) -> Result<(), String> {
        let unit = |name: &str, v: f32| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(format!("{name} must be in [0, 1], got {v}"))
            }
        };
        let positive = |name: &str, v: f32| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} must be positive and finite, got {v}"))
            }
        };
        let non_negative = |name: &str, v: f32| {
            if v >= 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} must be non-negative and finite, got {v}"))
            }
        };
        unit("gamma", self.gamma)?;
        unit("gae_lambda", self.gae_lambda)?;
        positive("clip", self.clip)?;
        non_negative("vf_coef", self.vf_coef)?;
        non_negative("ent_coef", self.ent_coef)?;
        positive("max_grad_norm", self.max_grad_norm)?;
        positive("lr", self.lr)?;
        unit("rms_alpha", self.rms_alpha)?;
        positive("rms_eps", self.rms_eps)?;
        positive("temperature", self.temperature)?;
        if self.epochs == 0 {
            return Err("epochs must be at least 1".into());
        }
        if self.minibatches == 0 {
            return Err("minibatches must be at least 1".into());
        }
        Ok(())
    }
}

/// A trainable actor-critic: a parameter set that can accumulate the loss gradient of one
/// sample.
pub trait PpoModel: Tensors + Send + Sync + Sized {
    /// Everything the model needs to recompute one sample's forward pass (observation,
    /// code, action taken).
    type Input: Sync;

    /// A value of the same shape with every parameter zero (a gradient buffer).
    fn zeroed(&self) -> Box<Self>;

    /// Adds `scale · ∇L_i` of sample `i` to `grad` and its loss terms to `stats`.
    #[allow(clippy::too_many_arguments)]
    fn sample_grad(
        &self,
        input: &Self::Input,
        target: &Target,
        coefs: &LossCoefs,
        scale: f32,
        grad: &mut Self,
        stats: &mut LossStats,
    ) -> Result<(), hgr_core::Error>;

    /// Writes into `grad` the gradient `scale · Σ ∇L_i` of the samples `inputs[idx[k]]`
    /// with targets `targets[k]` (summed in that order), and adds their loss terms to
    /// `stats`. `grad` and `scratch` are this chunk's buffer and working memory, which hold
    /// what the previous call left in them (a batched implementation may use that to clear
    /// only what it wrote). The default clears `grad` and calls [`PpoModel::sample_grad`]
    /// sample by sample.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn chunk_grad(
        &self,
        inputs: &[Self::Input],
        idx: &[u32],
        targets: &[Target],
        coefs: &LossCoefs,
        scale: f32,
        grad: &mut Self,
        scratch: &mut ChunkScratch,
        stats: &mut LossStats,
    ) -> Result<(), hgr_core::Error> {
        scratch.mark_all_written();
        grad.zero();
        for (&i, t) in idx.iter().zip(targets) {
            self.sample_grad(&inputs[i as usize], t, coefs, scale, grad, stats)?;
        }
        Ok(())
    }
}

/// A failure that stops training. A batch with a non-finite target is refused before any
/// step; a loss or gradient that turns non-finite stops the update before that minibatch's
/// step, so a non-finite value never reaches the weights through the optimiser (a caller
/// must not checkpoint after an error).
#[derive(Debug, Clone, PartialEq)]
pub enum TrainError {
    /// A loss or gradient became NaN or infinite.
    NonFinite {
        /// Index of the PPO update (batch) in the run.
        update: u64,
        /// Which quantity (`losses/policy`, `gradient`, ...).
        quantity: &'static str,
    },
    /// A forward pass rejected its input.
    Core(hgr_core::Error),
    /// An environment or game could not go on (the message says why).
    Game(String),
}

impl fmt::Display for TrainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TrainError::NonFinite { update, quantity } => write!(
                f,
                "{quantity} became NaN or infinite in PPO update {update}; training stopped \
                 before applying it"
            ),
            TrainError::Core(e) => write!(f, "forward pass failed: {e}"),
            TrainError::Game(e) => write!(f, "environment failed: {e}"),
        }
    }
}

impl std::error::Error for TrainError {}

impl From<hgr_core::Error> for TrainError {
    fn from(e: hgr_core::Error) -> Self {
        TrainError::Core(e)
    }
}

/// Means over one update (all epochs and minibatches) under the fixed metric names.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UpdateStats {
    /// `losses/policy`.
    pub policy: f64,
    /// `losses/value`.
    pub value: f64,
    /// `losses/entropy`.
    pub entropy: f64,
    /// `losses/approx_kl`.
    pub approx_kl: f64,
    /// `losses/clipfrac`.
    pub clipfrac: f64,
    /// `losses/imitation` (mean −log π over imitation samples; 0 without any).
    pub imitation: f64,
    /// Mean gradient norm before clipping.
    pub grad_norm: f64,
}

/// Generalised advantage estimation over one environment's `T` steps.
///
/// `done[t]` says the episode ended with step `t` (nothing is bootstrapped across it);
/// `bootstrap` is the value of the state after the last step. Writes advantages and returns
/// (`advantage + value`).
#[allow(clippy::too_many_arguments)]
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    done: &[bool],
    bootstrap: f32,
    gamma: f32,
    lambda: f32,
    advantages: &mut [f32],
    returns: &mut [f32],
) {
    // γ·[not done] as the per-step discount: the same products in the same order as the
    // textbook recursion (γ·1 = γ exactly, and a zero discount cuts value and trace).
    let discounts: Vec<f32> = done.iter().map(|&d| if d { 0.0 } else { gamma }).collect();
    gae_discounted(
        rewards, values, &discounts, bootstrap, lambda, advantages, returns,
    );
}

/// GAE with a discount of its own for every transition: `discounts[t]` multiplies the value
/// after step `t` (and the trace), and 0 ends an episode there. [`gae`] is the case of a
/// constant γ with 0 at episode ends; the monitor's return uses γ within a round and the
/// round discount (0.7) across rounds.
pub fn gae_discounted(
    rewards: &[f32],
    values: &[f32],
    discounts: &[f32],
    bootstrap: f32,
    lambda: f32,
    advantages: &mut [f32],
    returns: &mut [f32],
) {
    let n = rewards.len();
    let mut last = 0.0f32;
    for t in (0..n).rev() {
        let next_value = if t + 1 < n { values[t + 1] } else { bootstrap };
        let d = discounts[t];
        let delta = rewards[t] + d * next_value - values[t];
        last = delta + d * lambda * last;
        advantages[t] = last;
        returns[t] = last + values[t];
    }
}

/// Fisher–Yates shuffle of `0..n` with the run's PRNG.
pub fn permutation(n: usize, rng: &mut Pcg32) -> Vec<u32> {
    let mut idx: Vec<u32> = (0..n as u32).collect();
    for i in (1..n).rev() {
        let j = rng.below(i as u32 + 1) as usize;
        idx.swap(i, j);
    }
    idx
}

/// The gradient buffers of a model's PPO updates: one per chunk of a minibatch with its
/// working memory, and their sum. A trainer keeps them from one update to the next, so an
/// update neither allocates nor clears them again: a chunk's buffer holds what its last pass
/// left, which the chunk passes clear where they wrote ([`PpoModel::chunk_grad`]), and the
/// sum is read only where the reduction writes it (an optimiser's live columns, or whole
/// tensors).
pub struct UpdateBuffers<M> {
    chunks: Vec<(Box<M>, ChunkScratch)>,
    total: Option<Box<M>>,
}

impl<M> Default for UpdateBuffers<M> {
    fn default() -> Self {
        UpdateBuffers {
            chunks: Vec::new(),
            total: None,
        }
    }
}

impl<M> fmt::Debug for UpdateBuffers<M> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("UpdateBuffers")
            .field("chunks", &self.chunks.len())
            .finish_non_exhaustive()
    }
}

/// One PPO update: `cfg.epochs` passes over the batch in `cfg.minibatches` shuffled
/// minibatches, one RMSProp step each. `update` numbers the update for error messages.
/// [`update_with`] with buffers of its own.
#[allow(clippy::too_many_arguments)]
pub fn update<M: PpoModel>(
    model: &mut M,
    opt: &mut RmsProp,
    inputs: &[M::Input],
    targets: &[Target],
    cfg: &PpoConfig,
    rng: &mut Pcg32,
    update: u64,
) -> Result<UpdateStats, TrainError> {
    update_with(
        &mut UpdateBuffers::default(),
        model,
        opt,
        inputs,
        targets,
        cfg,
        rng,
        update,
    )
}

/// [`update`] in the gradient buffers `buffers`, which a caller keeps for the model's next
/// updates (the same bits as fresh buffers).
#[allow(clippy::too_many_arguments)]
pub fn update_with<M: PpoModel>(
    buffers: &mut UpdateBuffers<M>,
    model: &mut M,
    opt: &mut RmsProp,
    inputs: &[M::Input],
    targets: &[Target],
    cfg: &PpoConfig,
    rng: &mut Pcg32,
    update: u64,
) -> Result<UpdateStats, TrainError> {
    let coefs = cfg.coefs();
    update_with_coefs(
        buffers, model, opt, inputs, targets, cfg, &coefs, rng, update,
    )
}

/// [`update_with`] with the loss coefficients `coefs` in place of `cfg.coefs()` (a
/// policy that counts fewer components than it draws sets [`LossCoefs::gaussian_dims`]).
#[allow(clippy::too_many_arguments)]
pub fn update_with_coefs<M: PpoModel>(
    buffers: &mut UpdateBuffers<M>,
    model: &mut M,
    opt: &mut RmsProp,
    inputs: &[M::Input],
    targets: &[Target],
    cfg: &PpoConfig,
    coefs: &LossCoefs,
    rng: &mut Pcg32,
    update: u64,
) -> Result<UpdateStats, TrainError> {
    assert_eq!(inputs.len(), targets.len(), "one target per input");
    let n = inputs.len();
    let mut out = UpdateStats::default();
    if n == 0 {
        return Ok(out);
    }
    // A bad batch is refused whole, before any minibatch is applied.
    for (quantity, bad) in [
        (
            "advantages",
            targets.iter().any(|t| !t.advantage.is_finite()),
        ),
        ("returns", targets.iter().any(|t| !t.ret.is_finite())),
        (
            "log-probabilities",
            targets.iter().any(|t| !t.logp_old.is_finite()),
        ),
    ] {
        if bad {
            return Err(TrainError::NonFinite { update, quantity });
        }
    }
    let mb_size = n.div_ceil(cfg.minibatches);
    // At most this many chunks a minibatch (no minibatch is longer than `mb_size`).
    let n_chunks = 2 * chunk_pairs(mb_size);
    while buffers.chunks.len() < n_chunks {
        buffers
            .chunks
            .push((model.zeroed(), ChunkScratch::default()));
    }
    let total = buffers.total.get_or_insert_with(|| model.zeroed());
    let buffers = &mut buffers.chunks[..n_chunks];
    let mut mb_targets: Vec<Target> = Vec::with_capacity(mb_size);
    let mut sums = LossStats::default();
    let mut steps = 0u32;
    for _epoch in 0..cfg.epochs {
        let perm = permutation(n, rng);
        for mb in perm.chunks(mb_size) {
            mb_targets.clear();
            mb_targets.extend(mb.iter().map(|&i| targets[i as usize]));
            if cfg.norm_adv {
                normalise_advantages(&mut mb_targets);
            }
            let scale = 1.0 / mb.len() as f32;
            let chunk = chunk_len(mb.len());
            let model_ref = &*model;
            let results: Vec<Result<LossStats, hgr_core::Error>> = buffers
                .par_iter_mut()
                .zip(mb.par_chunks(chunk).zip(mb_targets.par_chunks(chunk)))
                .map(|((grad, scratch), (idx, tg))| {
                    chunk_grad(model_ref, inputs, idx, tg, coefs, scale, grad, scratch)
                })
                .collect();
            let used = mb.len().div_ceil(chunk);
            let mut stats = LossStats::default();
            for r in results.into_iter().take(used) {
                stats.add(&r?);
            }
            let grad = &mut **total;
            for (_, scratch) in &buffers[..used] {
                for (tensor, rows, columns) in scratch.written_columns() {
                    opt.note_written(tensor, rows, columns);
                }
            }
            // The reduction also gives the global norm (the same sums as `global_norm`).
            let norm = reduce_into(grad, &buffers[..used], &opt.live_runs());
            if !stats.is_finite() {
                return Err(TrainError::NonFinite {
                    update,
                    quantity: non_finite_quantity(&stats),
                });
            }
            if !norm.is_finite() {
                return Err(TrainError::NonFinite {
                    update,
                    quantity: "gradient",
                });
            }
            // Clipping scales the gradient as the optimiser reads it (the same products as
            // scaling it in place first).
            let clip = (norm > f64::from(cfg.max_grad_norm))
                .then(|| (f64::from(cfg.max_grad_norm) / (norm + 1e-6)) as f32);
            opt.step_scaled(model, grad, clip);
            sums.add(&stats);
            out.grad_norm += norm;
            steps += 1;
        }
    }
    let w = sums.weight.max(1e-12);
    out.policy = sums.policy / w;
    out.value = sums.value / w;
    out.entropy = sums.entropy / w;
    out.approx_kl = sums.approx_kl / w;
    out.clipfrac = sums.clipfrac / w;
    out.imitation = if sums.bc_samples > 0.0 {
        sums.imitation / sums.bc_samples
    } else {
        0.0
    };
    out.grad_norm /= f64::from(steps.max(1));
    if !model.all_finite() {
        return Err(TrainError::NonFinite {
            update,
            quantity: "weights",
        });
    }
    Ok(out)
}

/// The gradient of one chunk of samples, accumulated in sample order into `grad`.
#[allow(clippy::too_many_arguments)]
fn chunk_grad<M: PpoModel>(
    model: &M,
    inputs: &[M::Input],
    idx: &[u32],
    targets: &[Target],
    coefs: &LossCoefs,
    scale: f32,
    grad: &mut M,
    scratch: &mut ChunkScratch,
) -> Result<LossStats, hgr_core::Error> {
    crate::engine::simd::widest(
        #[inline(always)]
        || {
            let mut stats = LossStats::default();
            model.chunk_grad(
                inputs, idx, targets, coefs, scale, grad, scratch, &mut stats,
            )?;
            Ok(stats)
        },
    )
}

fn non_finite_quantity(s: &LossStats) -> &'static str {
    if !s.policy.is_finite() {
        "losses/policy"
    } else if !s.value.is_finite() {
        "losses/value"
    } else if !s.entropy.is_finite() {
        "losses/entropy"
    } else if !s.approx_kl.is_finite() {
        "losses/approx_kl"
    } else if !s.imitation.is_finite() {
        "losses/imitation"
    } else {
        "losses/clipfrac"
    }
}

/// Normalises the advantages of the samples with PPO weight to mean 0, std 1.
fn normalise_advantages(targets: &mut [Target]) {
    let (mut sum, mut count) = (0.0f64, 0.0f64);
    for t in targets.iter().filter(|t| t.w_ppo != 0.0) {
        sum += f64::from(t.advantage);
        count += 1.0;
    }
    if count < 2.0 {
        return;
    }
    let mean = sum / count;
    let mut sq = 0.0f64;
    for t in targets.iter().filter(|t| t.w_ppo != 0.0) {
        let d = f64::from(t.advantage) - mean;
        sq += d * d;
    }
    // Unbiased std, as torch.std.
    let std = (sq / (count - 1.0)).sqrt();
    for t in targets.iter_mut().filter(|t| t.w_ppo != 0.0) {
        t.advantage = ((f64::from(t.advantage) - mean) / (std + 1e-8)) as f32;
    }
}

pub use crate::engine::optim::BLOCK;

/// `total = parts[0] + parts[1] + …`, element by element in buffer order, in parallel over
/// fixed blocks of elements; returns the global L2 norm of `total`, summed as
/// [`global_norm`] sums it (each block's f64 squares in [`SqLanes`], blocks and tensors in
/// order), while each block is still in cache.
///
/// A tensor with `live` runs is reduced on those only: elsewhere every part holds `+0`, so
/// the sum there is `+0`, which the optimiser stepping the same live runs never reads (so
/// `total` may hold anything there, such as an earlier update's sums), and the squares
/// skipped are `+0`, which leaves every lane's partial sum of the norm as it was.
fn reduce_into<M: Tensors + Sync + Send>(
    total: &mut M,
    parts: &[(Box<M>, ChunkScratch)],
    live: &[Option<&[std::ops::Range<usize>]>],
) -> f64 {
    let sources: Vec<Vec<&[f32]>> = parts.iter().map(|(b, _)| b.tensors()).collect();
    let mut sq = 0.0f64;
    for (t, dst) in total.tensors_mut().into_iter().enumerate() {
        let runs = live.get(t).copied().flatten();
        let partial: Vec<f64> = dst
            .par_chunks_mut(BLOCK)
            .enumerate()
            .map(|(k, block)| {
                crate::engine::simd::widest(
                    #[inline(always)]
                    || {
                        let start = k * BLOCK;
                        let mut lanes = SqLanes::ZERO;
                        crate::engine::optim::for_live_parts(
                            start..start + block.len(),
                            runs,
                            #[inline(always)]
                            |r| {
                                let range = start + r.start..start + r.end;
                                let offset = r.start;
                                let block = &mut block[r];
                                reduce_part(block, &sources, t, range);
                                lanes.add(block, offset);
                            },
                        );
                        lanes.sum()
                    },
                )
            })
            .collect();
        sq += partial.iter().sum::<f64>();
    }
    sq.sqrt()
}

/// `block = Σ_p sources[p][t][range]`, in part order.
#[inline(always)]
fn reduce_part(
    block: &mut [f32],
    sources: &[Vec<&[f32]>],
    t: usize,
    range: std::ops::Range<usize>,
) {
    match sources {
        [] => block.fill(0.0),
        [only] => block.copy_from_slice(&only[t][range]),
        [first, second, rest @ ..] => {
            for ((x, a), b) in block
                .iter_mut()
                .zip(&first[t][range.clone()])
                .zip(&second[t][range.clone()])
            {
                *x = *a + *b;
            }
            for src in rest {
                for (x, y) in block.iter_mut().zip(&src[t][range.clone()]) {
                    *x += *y;
                }
            }
        }
    }
}

/// The f64 sum of squares of one block of a tensor in [`SqLanes::N`] lanes: element `i` of
/// the block goes to lane `i mod N` (each lane adds in element order), and the lanes are
/// added in a fixed pairwise tree. Independent lanes keep the additions' latency off the
/// critical path; every build (baseline or vector) does the same additions in the same
/// order, so the sum has the same bits everywhere.
#[derive(Clone, Copy)]
struct SqLanes([f64; SqLanes::N]);

impl SqLanes {
    /// Lanes: two AVX-512 registers of f64 (a block start is a multiple of it).
    const N: usize = 16;
    const ZERO: SqLanes = SqLanes([0.0; SqLanes::N]);

    /// Adds the squares of `part`, whose first element is element `offset` of the block.
    #[inline(always)]
    fn add(&mut self, part: &[f32], offset: usize) {
        let sq = |v: f32| f64::from(v) * f64::from(v);
        let head = ((Self::N - offset % Self::N) % Self::N).min(part.len());
        let (first, rest) = part.split_at(head);
        for (i, &v) in first.iter().enumerate() {
            self.0[(offset + i) % Self::N] += sq(v);
        }
        let mut body = rest.chunks_exact(Self::N);
        for c in &mut body {
            for (a, &v) in self.0.iter_mut().zip(c) {
                *a += sq(v);
            }
        }
        for (a, &v) in self.0.iter_mut().zip(body.remainder()) {
            *a += sq(v);
        }
    }

    /// The lanes' total: neighbours added pairwise, level by level.
    #[inline(always)]
    fn sum(self) -> f64 {
        let mut v = self.0;
        let mut n = Self::N;
        while n > 1 {
            n /= 2;
            for i in 0..n {
                v[i] = v[2 * i] + v[2 * i + 1];
            }
        }
        v[0]
    }
}

/// The f64 sum of squares of one block ([`SqLanes`]).
fn block_sq(block: &[f32]) -> f64 {
    let mut lanes = SqLanes::ZERO;
    lanes.add(block, 0);
    lanes.sum()
}

/// The global L2 norm of a gradient: f64 sums of squares per block of [`BLOCK`] elements
/// (in parallel), added in tensor and block order.
pub fn global_norm<T: Tensors + Sync>(grad: &T) -> f64 {
    let mut sq = 0.0f64;
    for t in grad.tensors() {
        let partial: Vec<f64> = t.par_chunks(BLOCK).map(block_sq).collect();
        sq += partial.iter().sum::<f64>();
    }
    sq.sqrt()
}
