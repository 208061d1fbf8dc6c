//! The trained bits of every algorithm on every environment it supports, pinned.
//!
//! Each case trains a short run through [`launch::build`] and [`run::train`] (the path of
//! `trainer train`, checkpoints included) and compares a digest of every learned tensor
//! (weights, then optimiser running means: [`Algorithm::learned`]) with a committed value.
//! A change that moves a pin must say so, and why, in its commit; refresh the values with
//! `UPDATE_EXPECT=1 cargo test -p hgr-trainer --test integration pins`.
//!
//! The cases cross both stages of HGR (pretraining, then fine-tuning) and the baselines'
//! stages, on small maps and few environments so that the whole file runs in seconds, except
//! the 400 k-step Task 3 9×9 reference run, whose exported `agent.blob` is pinned by its
//! SHA-256 (the digest `sha256sum agent.blob` prints).
use expect_test::{Expect, expect};
use hgr_trainer::algo::variants::Variant;
use hgr_trainer::config::RunConfig;
use hgr_trainer::launch;
use hgr_trainer::run::{self, RunDir};
use sha2::Digest;

/// Trains `cfg` in a fresh run folder; "steps S epochs E digest D", and the folder.
fn train(cfg: &RunConfig) -> (String, tempfile::TempDir) {
    cfg.validate().unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let dir = RunDir::create(&tmp.path().join("run")).unwrap();
    dir.write_config(&cfg.to_json()).unwrap();
    let mut alg = launch::build(cfg, None).unwrap();
    let summary = run::train(&mut *alg, &dir, &launch::options(cfg, false)).unwrap();
    let digest = run::digest(&alg.learned());
    (
        format!(
            "steps {} epochs {} digest {digest:016x}",
            summary.global_step, summary.epochs
        ),
        tmp,
    )
}

fn check(cfg: &RunConfig, want: Expect) {
    want.assert_eq(&train(cfg).0);
}

/// A MazeBase run of `variant`: Task 3 on 7×7, 8 environments, half the budget pretraining.
fn maze(variant: Variant) -> RunConfig {
    let mut cfg = RunConfig::parse(
        r#"
        seed = 3
        total_steps = 6000
        [env]
        name = "maze"
        task = 3
        width = 7
        height = 7
        [hgr]
        num_envs = 8
        pretrain_steps = 3000
        eval_episodes = 10
        [flat]
        num_envs = 8
        [snn4hrl]
        num_envs = 8
        pretrain_steps = 3000
        eval_episodes = 10
        "#,
        false,
    )
    .unwrap();
    variant.apply(&mut cfg);
    cfg
}

/// An AntGather run of `variant`: 3 environments, one pretraining iteration, then
/// fine-tuning (or the manager) to the budget.
#[cfg(feature = "ant")]
fn ant(variant: Variant) -> RunConfig {
    let mut cfg = RunConfig::parse(
        r#"
        seed = 4
        total_steps = 4000
        [env]
        name = "ant"
        [hgr]
        num_envs = 3
        pretrain_steps = 1
        eval_episodes = 1
        [snn4hrl]
        num_envs = 3
        pretrain_steps = 1
        eval_episodes = 1
        "#,
        false,
    )
    .unwrap();
    variant.apply(&mut cfg);
    cfg
}

#[test]
fn pin_maze_hgr() {
    check(
        &maze(Variant::Hgr),
        expect!["steps 6228 epochs 15 digest 119a6c26417f9d44"],
    );
}

#[test]
fn pin_maze_hsp() {
    check(
        &maze(Variant::Hsp),
        expect!["steps 6272 epochs 15 digest 375c8823cdf28e00"],
    );
}

#[test]
fn pin_maze_penalty_only() {
    check(
        &maze(Variant::PenaltyOnly),
        expect!["steps 6262 epochs 16 digest d3f919acb683d3a0"],
    );
}

#[test]
fn pin_maze_relay_only() {
    check(
        &maze(Variant::RelayOnly),
        expect!["steps 6272 epochs 17 digest 8fafce3581626dbf"],
    );
}

#[test]
fn pin_maze_no_finetune() {
    check(
        &maze(Variant::NoFinetune),
        expect!["steps 6036 epochs 19 digest 8a6e37afc8226603"],
    );
}

#[test]
fn pin_maze_no_pretrain() {
    check(
        &maze(Variant::NoPretrain),
        expect!["steps 6188 epochs 26 digest df46d6baf56eda82"],
    );
}

#[test]
fn pin_maze_flat() {
    check(
        &maze(Variant::Flat),
        expect!["steps 6144 epochs 12 digest df6fa2b1c3f185c5"],
    );
}

#[test]
fn pin_maze_hrac() {
    check(
        &maze(Variant::Hrac),
        expect!["steps 6622 epochs 13 digest 7f4313add1ba230c"],
    );
}

#[test]
fn pin_maze_snn4hrl() {
    check(
        &maze(Variant::Snn4hrl),
        expect!["steps 6132 epochs 32 digest f4d17f25915226d5"],
    );
}

#[cfg(feature = "ant")]
#[test]
fn pin_ant_hgr() {
    check(
        &ant(Variant::Hgr),
        expect!["steps 4043 epochs 9 digest 915cc5886a65b767"],
    );
}

#[cfg(feature = "ant")]
#[test]
fn pin_ant_hsp() {
    check(
        &ant(Variant::Hsp),
        expect!["steps 4446 epochs 7 digest ff7ede9dd2d761e3"],
    );
}

#[cfg(feature = "ant")]
#[test]
fn pin_ant_hrac() {
    check(
        &ant(Variant::Hrac),
        expect!["steps 4018 epochs 4 digest 45ced704a5d9d99e"],
    );
}

#[cfg(feature = "ant")]
#[test]
fn pin_ant_snn4hrl() {
    check(
        &ant(Variant::Snn4hrl),
        expect!["steps 4276 epochs 5 digest 7cf389bf1de5667d"],
    );
}

/// The reference run of the project's history: `trainer train --env maze --task 3 --size 9
/// --seed 1 --steps 400000` with every default. Its `agent.blob` is pinned by SHA-256, so
/// `sha256sum runs/…/agent.blob` checks a CLI run against it.
#[test]
fn pin_reference_400k_task3_9x9_agent_blob() {
    let cfg = RunConfig {
        seed: 1,
        total_steps: 400_000,
        ..RunConfig::default()
    };
    let (state, tmp) = train(&cfg);
    let blob = std::fs::read(tmp.path().join("run").join(RunDir::BLOB)).unwrap();
    let sha: String = sha2::Sha256::digest(&blob)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    expect![[r#"
        steps 406683 epochs 79 digest 097922c17bfc4b37
        agent.blob sha256 246dcb9ef65cef1bce34630a90bd72b83457457eb50119aaed37def7b16c35cc"#]]
    .assert_eq(&format!("{state}\nagent.blob sha256 {sha}"));
}
