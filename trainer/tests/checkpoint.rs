//! Flat PPO checkpoints in-process: a restored run continues with the same bits, and a
//! corrupt, truncated, foreign or mismatched checkpoint is refused with a reason.
use hgr_core::maze;
use hgr_trainer::flat::{FlatConfig, FlatTrainer};
use hgr_trainer::maze_nets::same_bits;
use hgr_trainer::run::{self, Algorithm};

fn small(seed: u64) -> FlatConfig {
    let mut cfg = FlatConfig::new(maze::Config::new(7, 7, 3).unwrap(), seed);
    cfg.num_envs = 12;
    cfg.n_steps = 16;
    cfg
}

#[test]
fn restored_flat_run_continues_bit_for_bit() {
    let mut a = FlatTrainer::new(small(3)).unwrap();
    for _ in 0..3 {
        a.iterate().unwrap();
    }
    let saved = a.checkpoint().unwrap();
    let mut b = FlatTrainer::restore(small(3), &saved).unwrap();
    assert_eq!(
        b.checkpoint().unwrap(),
        saved,
        "restore then save is the identity"
    );
    for _ in 0..3 {
        let ra = a.iterate().unwrap();
        let rb = b.iterate().unwrap();
        // Everything but the timing is the same.
        assert_eq!(ra.losses, rb.losses);
        assert_eq!(ra.episodes, rb.episodes);
    }
    assert!(same_bits(a.net(), b.net()));
    assert_eq!(a.checkpoint().unwrap(), b.checkpoint().unwrap());
    assert_eq!(Algorithm::global_step(&b), 6 * 12 * 16);
}

#[test]
fn damaged_or_foreign_checkpoints_are_refused_with_a_reason() {
    let mut t = FlatTrainer::new(small(3)).unwrap();
    t.iterate().unwrap();
    let saved = t.checkpoint().unwrap();
    let err = |bytes: &[u8], cfg: FlatConfig| FlatTrainer::restore(cfg, bytes).unwrap_err();

    let mut flipped = saved.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x40;
    assert!(err(&flipped, small(3)).contains("corrupt"));
    assert!(err(&saved[..saved.len() - 9], small(3)).contains("truncated"));
    assert!(err(b"not a checkpoint", small(3)).contains("magic"));
    assert!(err(&saved, small(4)).contains("another run"));
    let mut other = small(3);
    other.ppo.lr = 0.01;
    assert!(err(&saved, other).contains("another run"));

    // A well-formed envelope of another algorithm, and one whose payload is not a flat
    // checkpoint.
    let payload = run::unseal(&saved, "flat").unwrap();
    assert!(err(&run::seal("hgr", payload), small(3)).contains("`hgr`"));
    assert!(err(&run::seal("flat", &payload[..10]), small(3)).contains("does not decode"));
}
