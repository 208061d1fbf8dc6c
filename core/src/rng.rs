//! The portable PRNG: PCG32 (XSH-RR, 64-bit state), as in O'Neill's reference `pcg32_random_r`.
//!
//! A seed means the same sequence on every target: only wrapping u64 arithmetic is used for
//! integers, and floats are built from integer bits. The trainer uses it too, one stream per
//! environment ([`Pcg32::for_stream`]).

use crate::Error;

const MULTIPLIER: u64 = 6_364_136_223_846_793_005;

/// SplitMix64 finaliser: spreads a seed over all 64 bits.
#[must_use]
pub const fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// PCG32 generator (state and stream increment).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pcg32 {
    state: u64,
    inc: u64,
}

impl Pcg32 {
    /// Seeds like the reference `pcg32_srandom_r(initstate, initseq)`.
    #[must_use]
    pub const fn new(initstate: u64, initseq: u64) -> Self {
        let mut rng = Pcg32 {
            state: 0,
            inc: (initseq << 1) | 1,
        };
        rng.advance();
        rng.state = rng.state.wrapping_add(initstate);
        rng.advance();
        rng
    }

    /// An independent stream `stream` of a run seeded with `seed` (one per environment, say).
    /// The seed is mixed so that neighbouring seeds and streams do not give related sequences.
    #[must_use]
    pub const fn for_stream(seed: u64, stream: u64) -> Self {
        Pcg32::new(splitmix64(seed ^ splitmix64(stream)), stream)
    }

    /// The generator's whole state, `(state, inc)`, for checkpoints: [`Pcg32::from_parts`]
    /// gives back a generator that continues the same sequence.
    #[must_use]
    pub const fn to_parts(&self) -> (u64, u64) {
        (self.state, self.inc)
    }

    /// A generator from [`Pcg32::to_parts`]. Every `state` is valid; `inc` must be odd, as
    /// every constructor makes it (an even increment would give a generator whose low bits
    /// have a short period), so an even one is [`Error::RngIncrement`].
    pub const fn from_parts(state: u64, inc: u64) -> Result<Self, Error> {
        if inc & 1 == 0 {
            return Err(Error::RngIncrement { inc });
        }
        Ok(Pcg32 { state, inc })
    }

    const fn advance(&mut self) {
        self.state = self.state.wrapping_mul(MULTIPLIER).wrapping_add(self.inc);
    }

    /// The next 32 random bits.
    #[inline]
    pub const fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.advance();
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// A uniform integer in `0..bound` without modulo bias (the reference `pcg32_boundedrand_r`).
    /// `bound == 0` gives 0.
    #[inline]
    pub fn below(&mut self, bound: u32) -> u32 {
        if bound == 0 {
            return 0;
        }
        let threshold = bound.wrapping_neg() % bound;
        loop {
            let r = self.next_u32();
            if r >= threshold {
                return r % bound;
            }
        }
    }

    /// A uniform `f32` in `[0, 1)` with 24 random bits.
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    /// A standard normal `f32` (Box–Muller with `libm`, one value per call).
    pub fn normal(&mut self) -> f32 {
        // 1 - u lies in (0, 1], so the logarithm is finite.
        let u1 = 1.0 - self.next_f32();
        let u2 = self.next_f32();
        libm::sqrtf(-2.0 * libm::logf(u1)) * libm::cosf(core::f32::consts::TAU * u2)
    }
}
