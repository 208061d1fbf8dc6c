//! `hgr_core::expf` against `libm::expf` on every f32, as the trainer runs it: compiled for
//! the widest vector instructions of this CPU (`simd::widest`) and for the baseline.
use hgr_trainer::engine::simd;

/// Compares the lanes form with `libm::expf` on every bit pattern in `range` (a multiple of
/// 16 long), 16 lanes a call; returns the first mismatch.
#[inline(always)]
fn first_mismatch(range: std::ops::Range<u64>) -> Option<(u32, u32, u32)> {
    let mut start = range.start;
    while start < range.end {
        let x: [f32; 16] = std::array::from_fn(|i| f32::from_bits((start + i as u64) as u32));
        let got = hgr_core::expf::expf_lanes(&x);
        for (i, (&v, &g)) in x.iter().zip(&got).enumerate() {
            let want = libm::expf(v);
            if g.to_bits() != want.to_bits() && !(g.is_nan() && want.is_nan()) {
                return Some(((start + i as u64) as u32, g.to_bits(), want.to_bits()));
            }
        }
        start += 16;
    }
    None
}

#[test]
fn expf_lanes_is_libm_on_every_f32() {
    // Two threads, one half of the bit patterns each; the widest build on both.
    let half = 1u64 << 31;
    let found: Vec<Option<(u32, u32, u32)>> = std::thread::scope(|s| {
        let parts: Vec<_> = (0..2u64)
            .map(|p| {
                s.spawn(move || {
                    simd::widest(
                        #[inline(always)]
                        || first_mismatch(p * half..(p + 1) * half),
                    )
                })
            })
            .collect();
        parts
            .into_iter()
            .map(|h| h.join().expect("no panic"))
            .collect()
    });
    if let Some((bits, got, want)) = found.into_iter().flatten().next() {
        panic!(
            "expf({:e}) [{bits:#010x}] ({}): {got:#010x}, libm {want:#010x}",
            f32::from_bits(bits),
            simd::selected()
        );
    }
}

#[test]
fn expf_lanes_is_libm_in_the_baseline_build() {
    // Every 257th pattern, on the baseline pool (no AVX): the same bits without vectors.
    let pool = simd::baseline_pool(1);
    let mismatch = pool.install(|| {
        simd::widest(|| {
            (0..1u64 << 32)
                .step_by(257 * 16)
                .find_map(|s| first_mismatch(s..s + 16))
        })
    });
    assert_eq!(mismatch, None, "{}", simd::selected());
}
