//! Flat PPO and HGR checkpoints in-process: a restored run continues with the same bits,
//! and a corrupt, truncated, foreign or mismatched checkpoint is refused with a reason.
use hgr_core::maze;
use hgr_trainer::algo::flat::{FlatConfig, FlatTrainer};
use hgr_trainer::algo::hgr::{HgrConfig, HgrStats, MazeHgr, Stage};
use hgr_trainer::nets::maze::same_bits;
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

/// Both stages in a few seconds: 8 environments, pretraining for half of 6000 steps, a
/// short evaluation every 3 iterations.
fn small_hgr(seed: u64) -> HgrConfig {
    let mut cfg = HgrConfig::new(maze::Config::new(7, 7, 3).unwrap(), seed, 6_000);
    cfg.num_envs = 8;
    cfg.pretrain_steps = 3_000;
    cfg.eval_every = 3;
    cfg.eval_episodes = 20;
    cfg
}

/// A row without its timing column, which is the one value a replay may change.
fn without_sps(stats: &HgrStats) -> HgrStats {
    HgrStats { sps: 0.0, ..*stats }
}

#[test]
fn restored_hgr_run_spanning_both_stages_ends_with_the_same_weights() {
    let mut whole = MazeHgr::new(small_hgr(3)).unwrap();
    let mut cut = MazeHgr::new(small_hgr(3)).unwrap();
    // `cut` goes through a checkpoint mid-pretraining and again after its first fine-tuning
    // iteration, so both stages continue from a restored run.
    let mut restored_in = vec![];
    while !whole.finished() {
        let stage = whole.stage();
        let a = whole.iterate().unwrap();
        let b = cut.iterate().unwrap();
        assert_eq!(
            without_sps(&a),
            without_sps(&b),
            "iteration {}",
            whole.iteration()
        );
        if whole.iteration() == 2 || (stage == Stage::Finetune && !restored_in.contains(&stage)) {
            let bytes = cut.checkpoint().unwrap();
            cut = MazeHgr::restore(small_hgr(3), &bytes).unwrap();
            assert_eq!(
                cut.checkpoint().unwrap(),
                bytes,
                "restore then save is the identity"
            );
            restored_in.push(stage);
        }
    }
    assert_eq!(restored_in, [Stage::Pretrain, Stage::Finetune]);
    assert!(cut.finished());
    assert!(same_bits(whole.monitor(), cut.monitor()));
    assert!(same_bits(whole.student(), cut.student()));
    assert!(same_bits(whole.teacher(), cut.teacher()));
    assert_eq!(whole.checkpoint().unwrap(), cut.checkpoint().unwrap());
    assert_eq!(whole.export_blob().unwrap(), cut.export_blob().unwrap());
}

#[test]
fn hgr_checkpoint_of_another_run_or_algorithm_is_refused() {
    let mut t = MazeHgr::new(small_hgr(3)).unwrap();
    t.iterate().unwrap();
    let saved = t.checkpoint().unwrap();
    let err = |bytes: &[u8], cfg: HgrConfig| MazeHgr::restore(cfg, bytes).unwrap_err();
    assert!(err(&saved, small_hgr(4)).contains("another run"));
    let mut hsp = small_hgr(3).hsp();
    hsp.game.relay = true;
    assert!(err(&saved, hsp).contains("another run"));
    let mut flipped = saved.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x40;
    assert!(err(&flipped, small_hgr(3)).contains("corrupt"));

    let flat = FlatTrainer::new(small(3)).unwrap().checkpoint().unwrap();
    assert!(err(&flat, small_hgr(3)).contains("`flat`"));
    let payload = run::unseal(&saved, "hgr").unwrap();
    assert!(err(&run::seal("hgr", &payload[..20]), small_hgr(3)).contains("does not decode"));
    // A checkpoint of another format version names which side is older.
    for (delta, says) in [(1i32, "a newer build"), (-1, "an older build")] {
        let mut other = saved.clone();
        let v = (i32::from(run::CHECKPOINT_VERSION) + delta) as u16;
        other[8..10].copy_from_slice(&v.to_le_bytes());
        let e = run::unseal(&other, "hgr").unwrap_err();
        assert!(
            e.contains(says) && e.contains(&format!("version {v}")),
            "{e}"
        );
    }
}

/// Every checkpoint payload embeds config sections of [`RunConfig`] (HGR's `[env]` and
/// `[hgr]`, the baselines' own), and postcard has no field names: a field added to any of
/// them makes old checkpoints undecodable. This pins the layout of the default config to
/// the format version, so such a change fails here until `CHECKPOINT_VERSION` is bumped
/// (and the pinned checksum with it); an old checkpoint is then refused by its version. A
/// changed default value trips it too: bump then as well, or re-pin if the layout is the same.
#[test]
fn config_layout_is_pinned_to_the_format_version() {
    let bytes = postcard::to_allocvec(&hgr_trainer::config::RunConfig::default()).unwrap();
    let crc = hgr_runtime::crc32::crc32(&bytes);
    let pinned: (u16, u32) = (13, 0xc0de_636f);
    assert_eq!(
        (run::CHECKPOINT_VERSION, crc),
        pinned,
        "the checkpointed default config changed, in layout or in a default ({} bytes, CRC-32 {crc:#010x}): bump \
         hgr_trainer::run::CHECKPOINT_VERSION and pin the new pair here",
        bytes.len()
    );
}
