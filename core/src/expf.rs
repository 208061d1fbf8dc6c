//! `libm::expf`, bit for bit, several values at a time.
//!
//! The softmax of every categorical head calls `expf` once a logit, in the trainer's losses
//! and in sampling. `libm::expf` is scalar code with branches on the argument's range; one
//! call costs about as much as a whole head's other arithmetic. [`expf_lanes`] computes the
//! same function on a fixed number of lanes without branches: every lane runs the same
//! steps of `libm`'s algorithm (FreeBSD's `e_expf.c`: reduction by `k·ln 2` in two parts,
//! a degree-2 rational correction, and the scaling by `2^k`) and the range cases become
//! lane selections. The compiler turns it into vector code where the target has vectors,
//! and the result is the same bits as `libm::expf` on every lane, on every target (plain
//! IEEE f32 operations, none fused). Lanes outside the fast range (`|x| ≥ 87.34`, infinities
//! and NaN) are handed to `libm::expf` itself. A test compares the two on every f32.

// `libm`'s constants, by their bits.
/// `ln 2`, high part (its low bits are zero, so `k · LN2_HI` is exact): 6.9314575195e-1.
const LN2_HI: f32 = f32::from_bits(0x3f31_7200);
/// `ln 2 − LN2_HI`: 1.4286067653e-6.
const LN2_LO: f32 = f32::from_bits(0x35bf_be8e);
/// `1 / ln 2`: 1.4426950216.
const INV_LN2: f32 = f32::from_bits(0x3fb8_aa3b);
/// The rational correction's coefficients: 1.6666625440e-1 and −2.7667332906e-3.
const P1: f32 = f32::from_bits(0x3e2a_aa8f);
const P2: f32 = f32::from_bits(0xbb35_5215);

/// `|x|`'s bits from which `libm::expf` takes its overflow, underflow or NaN branches
/// (`|x| ≥ 87.336`).
const SPECIAL: u32 = 0x42ae_ac50;
/// `|x| > 1.5 ln 2`: `k` is `x / ln 2` rounded.
const BIG: u32 = 0x3f85_1592;
/// `|x| > 0.5 ln 2`: `k = ±1`.
const MID: u32 = 0x3eb1_7218;
/// `|x| ≤ 2⁻¹⁴`: the result is `1 + x`.
const TINY: u32 = 0x3900_0000;
/// `1.5 · 2²³`: adding and subtracting it rounds an f32 below 2²² to an integer.
const ROUND: f32 = 12_582_912.0;

/// `libm::expf(x[i])` for every lane `i`, with the same bits.
#[inline(always)]
#[must_use]
pub fn expf_lanes<const N: usize>(x: &[f32; N]) -> [f32; N] {
    let mut special = false;
    for &v in x {
        special |= (v.to_bits() & 0x7fff_ffff) >= SPECIAL;
    }
    if special {
        return core::array::from_fn(|i| libm::expf(x[i]));
    }
    let mut out = [0.0f32; N];
    for (o, &v) in out.iter_mut().zip(x) {
        *o = lane(v);
    }
    out
}

/// One lane of [`expf_lanes`], for `|v| < 87.336`.
#[inline(always)]
fn lane(v: f32) -> f32 {
    let bits = v.to_bits();
    let hx = bits & 0x7fff_ffff;
    let negative = bits >> 31 != 0;
    // `libm` computes `k` (the power of two split off) in one of three ways by range, and
    // with `k = 0` its reduction `hi = x − 0·LN2_HI`, `lo = 0·LN2_LO` leaves `x` as it is,
    // which is its `k = 0` branch; so one formula serves all three.
    //
    // For `|x| > 1.5 ln 2`, `k = (x / ln 2 ± ½) as i32`, truncated toward zero. Here `k` is
    // kept as a float: `(t + ROUND) − ROUND` rounds `t` (|t| < 2²²) to the nearest integer,
    // exactly, and a step back toward zero where that went past `t` truncates. (An `as i32`
    // of a vector is not one instruction before AVX-512: LLVM splits it into lanes.)
    let t = INV_LN2 * v + if negative { -0.5 } else { 0.5 };
    let nearest = (t + ROUND) - ROUND;
    let truncated = if negative {
        if nearest < t { nearest + 1.0 } else { nearest }
    } else if nearest > t {
        nearest - 1.0
    } else {
        nearest
    };
    let kf = if hx > BIG {
        truncated
    } else if hx > MID {
        if negative { -1.0 } else { 1.0 }
    } else {
        0.0
    };
    // `k`'s integer value, read off the bits of `kf + ROUND` (exact: |k| ≤ 126).
    let k = (kf + ROUND).to_bits().wrapping_sub(ROUND.to_bits());
    let hi = v - kf * LN2_HI;
    let lo = kf * LN2_LO;
    let r = hi - lo;
    let rr = r * r;
    let c = r - rr * (P1 + rr * P2);
    let y = 1.0 + (r * c / (2.0 - c) - lo + hi);
    // `|v| < 87.336` keeps `k` in −126..=126, where `libm`'s `scalbnf(y, k)` is the one
    // product `y · 2^k` (rounded once, to a subnormal where it is one).
    let scale = f32::from_bits(k.wrapping_add(0x7f) << 23);
    if hx > TINY { y * scale } else { 1.0 + v }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check(bits: u32) {
        let x = f32::from_bits(bits);
        let want = libm::expf(x);
        let got = expf_lanes(&[x])[0];
        assert!(
            got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
            "expf({x:e}) [{bits:#010x}]: {got:e} [{:#010x}], libm {want:e} [{:#010x}]",
            got.to_bits(),
            want.to_bits()
        );
    }

    #[test]
    fn range_edges_match_libm() {
        for edge in [SPECIAL, BIG, MID, TINY, 0, 0x7f80_0000, 0x7fc0_0000] {
            for d in 0..64u32 {
                for b in [edge.wrapping_sub(d), edge.wrapping_add(d)] {
                    check(b);
                    check(b | 0x8000_0000);
                }
            }
        }
    }

    #[test]
    fn special_lanes_beside_ordinary_ones() {
        let x: [f32; 13] = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.3,
            -2.5,
            -90.0,
            f32::NAN,
            88.0,
            f32::NEG_INFINITY,
            -17.25,
            1e-6,
            5.0,
        ];
        let out = expf_lanes(&x);
        for (&v, &o) in x.iter().zip(&out) {
            let want = libm::expf(v);
            assert!(o.to_bits() == want.to_bits() || (o.is_nan() && want.is_nan()));
        }
    }
}
