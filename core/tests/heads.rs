//! Action choice: the tie rule, sampling frequencies, log-softmax and bad input.
use hgr_core::Error;
use hgr_core::heads::{HeadLayout, greedy, log_softmax, sample};
use hgr_core::rng::Pcg32;

#[test]
fn greedy_takes_the_largest_and_ties_go_to_the_lowest_index() {
    assert_eq!(greedy(&[0.1, 0.7, 0.3]).unwrap(), 1);
    assert_eq!(greedy(&[0.5, 0.9, 0.9, 0.2]).unwrap(), 1);
    assert_eq!(greedy(&[2.0, 2.0, 2.0]).unwrap(), 0);
    assert_eq!(greedy(&[-1.0, -3.0, -1.0]).unwrap(), 0);
    // -0.0 and 0.0 compare equal: a tie, so the lower index.
    assert_eq!(greedy(&[-0.0, 0.0]).unwrap(), 0);
}

#[test]
fn greedy_rejects_nan_and_empty() {
    assert_eq!(
        greedy(&[0.0, f32::NAN]),
        Err(Error::NonFinite { what: "logits" })
    );
    assert!(greedy(&[]).is_err());
    assert!(greedy(&[f32::INFINITY]).is_err());
}

#[test]
fn multi_head_greedy_and_layout_errors() {
    let layout = HeadLayout::new(2, 3).unwrap();
    let mut actions = [0u8; 2];
    layout
        .greedy(&[0.0, 1.0, 1.0, 5.0, -1.0, 5.0], &mut actions)
        .unwrap();
    assert_eq!(actions, [1, 0]);
    assert!(layout.greedy(&[0.0; 5], &mut actions).is_err());
    assert!(HeadLayout::new(0, 3).is_err());
}

#[test]
fn sampling_follows_softmax() {
    let logits = [0.0f32, 1.0, 2.0];
    let z: f64 = logits.iter().map(|&l| f64::from(l).exp()).sum();
    let mut rng = Pcg32::new(11, 3);
    let mut counts = [0u32; 3];
    let n = 200_000;
    for _ in 0..n {
        counts[sample(&logits, &mut rng).unwrap()] += 1;
    }
    for (i, &c) in counts.iter().enumerate() {
        let p = f64::from(logits[i]).exp() / z;
        let freq = f64::from(c) / f64::from(n);
        assert!((freq - p).abs() < 0.005, "action {i}: {freq} vs {p}");
    }
}

#[test]
fn sampling_is_deterministic_per_seed() {
    let logits = [0.3f32, -0.2, 0.9, 0.0, 0.1, -1.0];
    let draw = |seed| {
        let mut rng = Pcg32::new(seed, 0);
        (0..32)
            .map(|_| sample(&logits, &mut rng).unwrap())
            .collect::<Vec<_>>()
    };
    assert_eq!(draw(5), draw(5));
    assert_ne!(draw(5), draw(6));
}

#[test]
fn log_softmax_matches_f64() {
    let logits = [1.5f32, -0.25, 0.0, 3.0];
    let mut out = [0.0f32; 4];
    log_softmax(&logits, &mut out).unwrap();
    let m = 3.0f64;
    let lse = m + logits
        .iter()
        .map(|&l| (f64::from(l) - m).exp())
        .sum::<f64>()
        .ln();
    for (o, &l) in out.iter().zip(&logits) {
        assert!((f64::from(*o) - (f64::from(l) - lse)).abs() < 1e-6);
    }
}

#[test]
fn greedy_among_takes_the_largest_allowed_logit() {
    use hgr_core::heads::greedy_among;
    let logits = [0.1, 0.9, 0.5, 0.5, -2.0];
    assert_eq!(greedy_among(&logits, &[true; 5]).unwrap(), 1);
    assert_eq!(
        greedy_among(&logits, &[true, false, true, true, true]).unwrap(),
        2,
        "a tie among the allowed goes to the lowest index"
    );
    assert_eq!(
        greedy_among(&logits, &[false, false, false, false, true]).unwrap(),
        4
    );
    // A short mask allows nothing past its end; an empty one allows nothing, which falls
    // back to plain greedy.
    assert_eq!(greedy_among(&logits, &[true]).unwrap(), 0);
    assert_eq!(greedy_among(&logits, &[]).unwrap(), 1);
    assert_eq!(greedy_among(&logits, &[false; 5]).unwrap(), 1);
    assert_eq!(
        greedy_among(&[0.0, f32::NAN], &[true, false]),
        Err(Error::NonFinite { what: "logits" }),
        "a NaN is refused even where the mask would skip it"
    );
}
