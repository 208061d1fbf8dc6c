//! The PRNG against the reference sequence of O'Neill's `pcg32-demo`
//! (`pcg32_srandom_r(&rng, 42, 54)`), and the derived draws against committed values.
use hgr_core::rng::{Pcg32, splitmix64};

#[test]
fn pcg32_matches_reference_sequence() {
    let mut rng = Pcg32::new(42, 54);
    let got: Vec<u32> = (0..6).map(|_| rng.next_u32()).collect();
    assert_eq!(
        got,
        [
            0xa15c02b7, 0x7b47f409, 0xba1d3330, 0x83d2f293, 0xbfa4784b, 0xcbed606e
        ]
    );
}

#[test]
fn splitmix64_matches_reference() {
    // SplitMix64 with state 0: the first output of the reference generator.
    assert_eq!(splitmix64(0), 0xe220a8397b1dcdaf);
}

#[test]
fn below_is_in_range_and_uniform_enough() {
    let mut rng = Pcg32::new(7, 0);
    let mut counts = [0u32; 6];
    for _ in 0..60_000 {
        let v = rng.below(6);
        assert!(v < 6);
        counts[v as usize] += 1;
    }
    for c in counts {
        assert!((9_400..10_600).contains(&c), "counts {counts:?}");
    }
    assert_eq!(rng.below(0), 0);
}

#[test]
fn floats_are_in_unit_interval_and_normals_are_standard() {
    let mut rng = Pcg32::for_stream(3, 9);
    let n = 100_000;
    let (mut sum, mut sq) = (0.0f64, 0.0f64);
    for _ in 0..n {
        let u = rng.next_f32();
        assert!((0.0..1.0).contains(&u));
        let z = f64::from(rng.normal());
        assert!(z.is_finite());
        sum += z;
        sq += z * z;
    }
    let mean = sum / f64::from(n);
    let var = sq / f64::from(n) - mean * mean;
    assert!(mean.abs() < 0.02, "mean {mean}");
    assert!((var - 1.0).abs() < 0.02, "variance {var}");
}

#[test]
fn streams_differ_and_repeat() {
    let a: Vec<u32> = {
        let mut r = Pcg32::for_stream(1, 0);
        (0..4).map(|_| r.next_u32()).collect()
    };
    let b: Vec<u32> = {
        let mut r = Pcg32::for_stream(1, 1);
        (0..4).map(|_| r.next_u32()).collect()
    };
    let a2: Vec<u32> = {
        let mut r = Pcg32::for_stream(1, 0);
        (0..4).map(|_| r.next_u32()).collect()
    };
    assert_ne!(a, b);
    assert_eq!(a, a2);
}

#[test]
fn parts_round_trip_continues_the_sequence() {
    let mut rng = Pcg32::for_stream(5, 3);
    for _ in 0..10 {
        rng.next_u32();
    }
    let (state, inc) = rng.to_parts();
    let mut copy = Pcg32::from_parts(state, inc).unwrap();
    let a: Vec<u32> = (0..8).map(|_| rng.next_u32()).collect();
    let b: Vec<u32> = (0..8).map(|_| copy.next_u32()).collect();
    assert_eq!(a, b);
}

#[test]
fn from_parts_rejects_an_even_increment() {
    assert_eq!(
        Pcg32::from_parts(1, 54),
        Err(hgr_core::Error::RngIncrement { inc: 54 })
    );
    assert!(Pcg32::from_parts(0, 1).is_ok());
}
