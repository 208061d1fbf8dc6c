//! Categorical action heads: the layout of "D + 1 output heads", greedy and sampled choice,
//! and log-softmax.
//!
//! A policy's logits are `heads × bins` values, head-major: head `d` owns
//! `logits[d·bins .. (d+1)·bins]`. MazeBase has one head of 6 actions, AntGather eight heads
//! of 5 torque bins. The value head is separate (one scalar per network).
use crate::Error;
use crate::rng::Pcg32;

/// How a policy's logits split into categorical heads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeadLayout {
    heads: usize,
    bins: usize,
}

impl HeadLayout {
    /// A layout of `heads` heads with `bins` choices each; both must be at least 1.
    pub const fn new(heads: usize, bins: usize) -> Result<Self, Error> {
        if heads == 0 || bins == 0 {
            return Err(Error::HeadLayout {
                heads,
                bins,
                logits: heads.saturating_mul(bins),
            });
        }
        Ok(HeadLayout { heads, bins })
    }

    /// Number of heads (D).
    #[must_use]
    pub const fn heads(self) -> usize {
        self.heads
    }

    /// Choices per head.
    #[must_use]
    pub const fn bins(self) -> usize {
        self.bins
    }

    /// Total number of logits.
    #[must_use]
    pub const fn logits(self) -> usize {
        self.heads * self.bins
    }

    fn check(self, logits: &[f32], actions: &[u8]) -> Result<(), Error> {
        if logits.len() != self.logits() || actions.len() != self.heads || self.bins > 256 {
            return Err(Error::HeadLayout {
                heads: self.heads,
                bins: self.bins,
                logits: logits.len(),
            });
        }
        Ok(())
    }

    /// Greedy choice for every head into `actions` (one per head).
    pub fn greedy(self, logits: &[f32], actions: &mut [u8]) -> Result<(), Error> {
        self.check(logits, actions)?;
        for (head, a) in logits.chunks_exact(self.bins).zip(actions.iter_mut()) {
            *a = greedy(head)? as u8;
        }
        Ok(())
    }

    /// Sampled choice for every head, heads in order, one PRNG draw each.
    pub fn sample(self, logits: &[f32], rng: &mut Pcg32, actions: &mut [u8]) -> Result<(), Error> {
        self.check(logits, actions)?;
        for (head, a) in logits.chunks_exact(self.bins).zip(actions.iter_mut()) {
            *a = sample(head, rng)? as u8;
        }
        Ok(())
    }
}

fn check_logits(logits: &[f32]) -> Result<(), Error> {
    if logits.is_empty() {
        return Err(Error::InputLength {
            expected: 1,
            found: 0,
        });
    }
    if logits.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Error::NonFinite { what: "logits" })
    }
}

/// The index of the largest logit; ties go to the lowest index.
pub fn greedy(logits: &[f32]) -> Result<usize, Error> {
    check_logits(logits)?;
    let mut best = 0;
    for (i, &v) in logits.iter().enumerate().skip(1) {
        // Strictly greater: an equal later value never wins.
        if v > logits[best] {
            best = i;
        }
    }
    Ok(best)
}

/// [`greedy`] among the actions `allowed` marks (an action mask; indices past `allowed`
/// are not allowed): the allowed index of the largest logit, ties to the lowest. With no
/// action allowed it is [`greedy`] over all of them, so a mask can never leave an agent
/// without an action.
pub fn greedy_among(logits: &[f32], allowed: &[bool]) -> Result<usize, Error> {
    check_logits(logits)?;
    let mut best: Option<usize> = None;
    for (i, (&v, &ok)) in logits.iter().zip(allowed).enumerate() {
        if ok && best.is_none_or(|b| v > logits[b]) {
            best = Some(i);
        }
    }
    match best {
        Some(b) => Ok(b),
        None => greedy(logits),
    }
}

/// The largest of `logits` (`-∞` for none; a NaN is passed over), by plain comparisons in
/// index order.
///
/// Not `fold(f32::NEG_INFINITY, f32::max)`: compiled for AVX-512 (the trainer's
/// `simd::widest`, Rust 1.95 with LLVM 22.1), that fold over a 5-value head becomes a
/// 4-lane `vmaxps` and a shortcut, taken when the first four hold no NaN, that skips the
/// fifth value; the baseline build is right. The softmax was then shifted by the wrong
/// maximum, which changed the bits of every term computed from it and overflowed when the
/// left-out logit was large. A `>` comparison is not `maxnum`, so it is not lowered that
/// way; for finite values it gives the same maximum.
#[inline(always)]
#[must_use]
pub fn max_logit(logits: &[f32]) -> f32 {
    let mut max = f32::NEG_INFINITY;
    for &l in logits {
        if l > max {
            max = l;
        }
    }
    max
}

/// Samples an index with probability `softmax(logits)`, using one `next_f32` draw.
///
/// The weights `exp(l - max)` are summed in index order and the draw is scaled by the
/// total, so no division and no normalised probability vector is needed.
#[inline(always)]
pub fn sample(logits: &[f32], rng: &mut Pcg32) -> Result<usize, Error> {
    check_logits(logits)?;
    let max = max_logit(logits);
    let mut total = 0.0f32;
    for_each_weight(logits, max, |_, w| total += w);
    let u = rng.next_f32() * total;
    let mut cumulative = 0.0f32;
    let mut last_positive = 0;
    let mut chosen = None;
    for_each_weight(logits, max, |i, w| {
        if chosen.is_some() {
            return;
        }
        if w > 0.0 {
            last_positive = i;
        }
        cumulative += w;
        if u < cumulative {
            chosen = Some(i);
        }
    });
    // Without a choice only through rounding, when u lands on the total.
    Ok(chosen.unwrap_or(last_positive))
}

/// Calls `f(i, libm::expf(logits[i] − max))` for every logit in index order, the
/// exponentials computed eight at a time ([`crate::expf::expf_lanes`], the same bits): the
/// softmax weights of a head shifted by `max`, for sampling, log-softmax and the trainer's
/// losses.
#[inline(always)]
pub fn for_each_weight(logits: &[f32], max: f32, mut f: impl FnMut(usize, f32)) {
    const W: usize = 8;
    for (g, group) in logits.chunks(W).enumerate() {
        let mut shifted = [0.0f32; W];
        for (s, &l) in shifted.iter_mut().zip(group) {
            *s = l - max;
        }
        let weights = crate::expf::expf_lanes(&shifted);
        for (j, &w) in weights.iter().take(group.len()).enumerate() {
            f(g * W + j, w);
        }
    }
}

/// `out = log_softmax(logits)`, computed as `l - max - ln Σ exp(l - max)`.
pub fn log_softmax(logits: &[f32], out: &mut [f32]) -> Result<(), Error> {
    check_logits(logits)?;
    if out.len() != logits.len() {
        return Err(Error::InputLength {
            expected: logits.len(),
            found: out.len(),
        });
    }
    let max = max_logit(logits);
    let mut total = 0.0f32;
    for_each_weight(logits, max, |_, w| total += w);
    let log_total = libm::logf(total);
    for (o, &l) in out.iter_mut().zip(logits) {
        *o = l - max - log_total;
    }
    Ok(())
}
