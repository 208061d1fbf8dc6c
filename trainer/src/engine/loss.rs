//! Per-sample PPO losses and their exact gradients with respect to the network outputs.
//!
//! The loss of one sample `i` is
//!
//! ```text
//! L_i = w_ppo · ( −min(r·Â, clip(r, 1−ε, 1+ε)·Â) + c_v · ½(V − R)² − c_e · H )
//!     + w_bc  · ( −log π(a) )
//! ```
//!
//! with `r = exp(log π(a) − log π_old(a))`. The per-sample weights let one batch mix PPO
//! samples with imitation samples (the student's α1 term on the monitor's trajectory): an
//! imitation sample has `w_ppo = 0` and `w_bc = α1`. For categorical heads `log π(a)` and `H`
//! are summed over the heads; for the teacher's Gaussian over the code components.
use hgr_core::heads::{HeadLayout, for_each_weight, max_logit};

/// The PPO coefficients that shape the loss.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossCoefs {
    /// Clipping range ε of the surrogate.
    pub clip: f32,
    /// Value-loss coefficient c_v.
    pub vf: f32,
    /// Entropy-bonus coefficient c_e.
    pub ent: f32,
    /// `1 / τ` of a categorical policy's softmax temperature τ: the policy is
    /// `softmax(logits / τ)` (1: the plain softmax; the Gaussian ignores it).
    pub inv_temp: f32,
    /// How many leading components of a Gaussian action the policy counts (its
    /// log-probability, entropy and gradients); the rest are drawn but move nothing.
    /// `usize::MAX`: all of them (categorical policies ignore it).
    pub gaussian_dims: usize,
}

/// What a sample is trained toward, fixed when the batch is collected.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Target {
    /// `log π_old(a)` of the behaviour policy.
    pub logp_old: f32,
    /// Advantage Â (normalised per minibatch by the update when configured).
    pub advantage: f32,
    /// Return target R for the value head.
    pub ret: f32,
    /// Weight of the PPO terms (1 for an ordinary sample).
    pub w_ppo: f32,
    /// Weight of the imitation term `−log π(a)` (0 for an ordinary sample).
    pub w_bc: f32,
}

/// Sums of per-sample loss terms over a minibatch (divide by `weight` for means).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LossStats {
    /// Σ w_ppo · clipped surrogate loss.
    pub policy: f64,
    /// Σ w_ppo · ½(V − R)².
    pub value: f64,
    /// Σ w_ppo · H.
    pub entropy: f64,
    /// Σ w_ppo · ((r − 1) − log r), the low-variance KL estimate.
    pub approx_kl: f64,
    /// Σ w_ppo · [|r − 1| > ε].
    pub clipfrac: f64,
    /// Σ w_bc · (−log π(a)).
    pub imitation: f64,
    /// Σ w_ppo.
    pub weight: f64,
    /// Number of samples with w_bc > 0.
    pub bc_samples: f64,
}

impl LossStats {
    /// Adds another set of sums (fixed order is the caller's business).
    pub fn add(&mut self, o: &LossStats) {
        self.policy += o.policy;
        self.value += o.value;
        self.entropy += o.entropy;
        self.approx_kl += o.approx_kl;
        self.clipfrac += o.clipfrac;
        self.imitation += o.imitation;
        self.weight += o.weight;
        self.bc_samples += o.bc_samples;
    }

    /// Whether every sum is finite.
    pub fn is_finite(&self) -> bool {
        [
            self.policy,
            self.value,
            self.entropy,
            self.approx_kl,
            self.clipfrac,
            self.imitation,
        ]
        .iter()
        .all(|v| v.is_finite())
    }
}

/// `dL/dlog π(a)` of the PPO and imitation terms, and the loss statistics of those terms.
#[inline(always)]
fn logp_grad(logp: f32, t: &Target, c: &LossCoefs, stats: &mut LossStats) -> f32 {
    let log_ratio = logp - t.logp_old;
    let ratio = libm::expf(log_ratio);
    let unclipped = ratio * t.advantage;
    let clipped = ratio.clamp(1.0 - c.clip, 1.0 + c.clip) * t.advantage;
    let mut d = 0.0;
    if t.w_ppo != 0.0 {
        // min(unclipped, clipped); the unclipped branch carries the gradient.
        let surrogate = if unclipped <= clipped {
            d -= t.w_ppo * unclipped;
            unclipped
        } else {
            clipped
        };
        let w = f64::from(t.w_ppo);
        stats.policy -= w * f64::from(surrogate);
        stats.approx_kl += w * f64::from((ratio - 1.0) - log_ratio);
        if (ratio - 1.0).abs() > c.clip {
            stats.clipfrac += w;
        }
        stats.weight += w;
    }
    if t.w_bc != 0.0 {
        d -= t.w_bc;
        stats.imitation -= f64::from(t.w_bc) * f64::from(logp);
        stats.bc_samples += 1.0;
    }
    d
}

/// Value-head gradient and statistics.
#[inline(always)]
fn value_grad(value: f32, t: &Target, c: &LossCoefs, stats: &mut LossStats) -> f32 {
    if t.w_ppo == 0.0 {
        return 0.0;
    }
    let err = value - t.ret;
    stats.value += f64::from(t.w_ppo) * 0.5 * f64::from(err) * f64::from(err);
    t.w_ppo * c.vf * err
}

/// Loss gradient of one sample for categorical heads. Writes `scale · dL/dlogits` into
/// `d_logits` and returns `scale · dL/dvalue`; adds the unscaled terms to `stats`.
///
/// `log_probs` is scratch of the logits' length. Logits are assumed finite (the forward
/// pass of a finite network on a valid input).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn categorical(
    logits: &[f32],
    layout: HeadLayout,
    actions: &[u8],
    value: f32,
    t: &Target,
    c: &LossCoefs,
    scale: f32,
    d_logits: &mut [f32],
    stats: &mut LossStats,
) -> f32 {
    if c.inv_temp != 1.0 {
        // π = softmax(l / τ): the plain loss of the scaled logits, its gradient times 1/τ.
        let plain = LossCoefs {
            inv_temp: 1.0,
            ..*c
        };
        let mut scaled = [0.0f32; MAX_CACHED];
        let mut heap = Vec::new();
        let scaled: &mut [f32] = if logits.len() <= MAX_CACHED {
            &mut scaled[..logits.len()]
        } else {
            heap.resize(logits.len(), 0.0);
            &mut heap
        };
        for (s, &l) in scaled.iter_mut().zip(logits) {
            *s = l * c.inv_temp;
        }
        let d_value = categorical_plain(
            scaled, layout, actions, value, t, &plain, scale, d_logits, stats,
        );
        for d in d_logits.iter_mut() {
            *d *= c.inv_temp;
        }
        return d_value;
    }
    categorical_plain(logits, layout, actions, value, t, c, scale, d_logits, stats)
}

/// [`categorical`] at temperature 1 (`c.inv_temp` is not read). Not recursive, so that it
/// inlines into the vector builds of the passes that call it.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn categorical_plain(
    logits: &[f32],
    layout: HeadLayout,
    actions: &[u8],
    value: f32,
    t: &Target,
    c: &LossCoefs,
    scale: f32,
    d_logits: &mut [f32],
    stats: &mut LossStats,
) -> f32 {
    let bins = layout.bins();
    // Pass 1: log π(a) and the entropy, summed over the heads (the PPO terms need the total
    // before any head's gradient). One `expf` a logit: with w = exp(l − max) and Σ w = Z,
    // H = ln Z − Σ w (l − max) / Z. The weights and each head's terms are kept for pass 2
    // when they fit the fixed scratch (they always do for the maze's one head of 6); else
    // pass 2 recomputes them, which gives the same values.
    let cached = logits.len() <= MAX_CACHED && layout.heads() <= MAX_CACHED_HEADS;
    let mut weights = [0.0f32; MAX_CACHED];
    let mut terms_cache = [HeadTerms::EMPTY; MAX_CACHED_HEADS];
    let mut logp = 0.0f32;
    let mut entropy = 0.0f32;
    for (d, (head, &a)) in logits.chunks_exact(bins).zip(actions).enumerate() {
        let terms = if cached {
            HeadTerms::with_weights(head, &mut weights[d * bins..(d + 1) * bins])
        } else {
            HeadTerms::new(head)
        };
        logp += head[usize::from(a).min(bins - 1)] - terms.max - terms.log_total;
        entropy += terms.entropy;
        if cached {
            terms_cache[d] = terms;
        }
    }
    let d_logp = logp_grad(logp, t, c, stats);
    stats.entropy += f64::from(t.w_ppo) * f64::from(entropy);
    let d_ent = -t.w_ppo * c.ent;
    // Pass 2, per head: dlogp/dl_j = [j = a] − p_j; dH_d/dl_j = −p_j (log p_j + H_d).
    for (d, ((head, out), &a)) in logits
        .chunks_exact(bins)
        .zip(d_logits.chunks_exact_mut(bins))
        .zip(actions)
        .enumerate()
    {
        let terms = if cached {
            terms_cache[d]
        } else {
            HeadTerms::new(head)
        };
        let inv_total = 1.0 / terms.total;
        for (j, (o, &l)) in out.iter_mut().zip(head).enumerate() {
            let w = if cached {
                weights[d * bins + j]
            } else {
                libm::expf(l - terms.max)
            };
            let p = w * inv_total;
            let lp = l - terms.max - terms.log_total;
            let onehot = if j == usize::from(a) { 1.0 } else { 0.0 };
            *o = scale * (d_logp * (onehot - p) + d_ent * (-p * (lp + terms.entropy)));
        }
    }
    scale * value_grad(value, t, c, stats)
}

/// Logits whose softmax weights [`categorical`] keeps between its passes.
const MAX_CACHED: usize = 64;

/// Heads whose terms [`categorical`] keeps between its passes (the ant's 8; the scratch is
/// cleared for every sample, so it is kept small).
const MAX_CACHED_HEADS: usize = 8;

/// A head's softmax normaliser and entropy.
#[derive(Clone, Copy)]
struct HeadTerms {
    max: f32,
    total: f32,
    log_total: f32,
    entropy: f32,
}

impl HeadTerms {
    const EMPTY: HeadTerms = HeadTerms {
        max: 0.0,
        total: 0.0,
        log_total: 0.0,
        entropy: 0.0,
    };

    fn new(head: &[f32]) -> Self {
        let mut weights = [0.0f32; MAX_CACHED];
        if head.len() <= MAX_CACHED {
            return Self::with_weights(head, &mut weights[..head.len()]);
        }
        let max = max_logit(head);
        let (mut total, mut weighted) = (0.0f32, 0.0f32);
        for &l in head {
            let w = libm::expf(l - max);
            total += w;
            weighted += w * (l - max);
        }
        Self::finish(max, total, weighted)
    }

    /// [`HeadTerms::new`], also writing each logit's weight `exp(l − max)`.
    #[inline(always)]
    fn with_weights(head: &[f32], weights: &mut [f32]) -> Self {
        let max = max_logit(head);
        let (mut total, mut weighted) = (0.0f32, 0.0f32);
        let n = head.len().min(weights.len());
        for_each_weight(&head[..n], max, |i, w| {
            weights[i] = w;
            total += w;
            weighted += w * (head[i] - max);
        });
        Self::finish(max, total, weighted)
    }

    #[inline(always)]
    fn finish(max: f32, total: f32, weighted: f32) -> Self {
        let log_total = libm::logf(total);
        HeadTerms {
            max,
            total,
            log_total,
            entropy: log_total - weighted / total,
        }
    }
}

/// `½ ln(2π)`.
const HALF_LN_TAU: f32 = 0.918_938_5;

/// Loss gradient of one sample for a diagonal Gaussian over `action` with `mean` and
/// `log_std`. Writes `scale · dL/dmean` and `scale · dL/dlog_std`, returns
/// `scale · dL/dvalue`.
#[allow(clippy::too_many_arguments)]
pub fn gaussian(
    mean: &[f32],
    log_std: &[f32],
    action: &[f32],
    value: f32,
    t: &Target,
    c: &LossCoefs,
    scale: f32,
    d_mean: &mut [f32],
    d_log_std: &mut [f32],
    stats: &mut LossStats,
) -> f32 {
    let logp = gaussian_log_prob(mean, log_std, action);
    let entropy: f32 = log_std.iter().map(|&l| l + 0.5 + HALF_LN_TAU).sum();
    let d_logp = logp_grad(logp, t, c, stats);
    stats.entropy += f64::from(t.w_ppo) * f64::from(entropy);
    let d_ent = -t.w_ppo * c.ent;
    for k in 0..mean.len() {
        let inv_var = libm::expf(-2.0 * log_std[k]);
        let diff = action[k] - mean[k];
        d_mean[k] = scale * d_logp * diff * inv_var;
        d_log_std[k] = scale * (d_logp * (diff * diff * inv_var - 1.0) + d_ent);
    }
    scale * value_grad(value, t, c, stats)
}

/// `log N(action; mean, exp(log_std)²)`, summed over the components.
pub fn gaussian_log_prob(mean: &[f32], log_std: &[f32], action: &[f32]) -> f32 {
    let mut logp = 0.0f32;
    for ((&m, &ls), &a) in mean.iter().zip(log_std).zip(action) {
        let z = (a - m) * libm::expf(-ls);
        logp += -0.5 * z * z - ls - HALF_LN_TAU;
    }
    logp
}

/// `Σ_heads log softmax(logits_d)[a_d]`.
#[inline(always)]
pub fn categorical_log_prob(logits: &[f32], layout: HeadLayout, actions: &[u8]) -> f32 {
    let bins = layout.bins();
    let mut logp = 0.0f32;
    for (head, &a) in logits.chunks_exact(bins).zip(actions) {
        let max = max_logit(head);
        let mut total = 0.0f32;
        for_each_weight(head, max, |_, w| total += w);
        logp += head[usize::from(a).min(bins - 1)] - max - libm::logf(total);
    }
    logp
}
