//! Golden rollouts: every `fixtures/<case>/` blob replayed for its seeds must give its
//! committed trace exactly (floats as bits). `UPDATE_EXPECT=1` (what `cargo xtask golden`
//! sets) rewrites the random-init blobs from their recipes, the traces and the harnesses'
//! case index instead.
use std::path::Path;

use expect_test::expect_file;
use hgr_runtime::{AntGatherAgent, Env, Maze7Agent, Maze9Agent};
use hgr_tests::{
    AnyAgent, CASES, blob_path, effective_trace_path, harness_index, make_blob, replay,
    replay_effective, trace_path,
};

fn updating() -> bool {
    std::env::var_os("UPDATE_EXPECT").is_some()
}

/// Compares a binary file with what it should hold, or rewrites it when updating.
fn check_bytes(path: &Path, bytes: &[u8]) {
    if updating() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, bytes).unwrap();
        return;
    }
    let committed = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        committed == bytes,
        "{} differs from what its recipe makes ({} vs {} bytes); run `cargo xtask golden` \
         if the change is intended",
        path.display(),
        committed.len(),
        bytes.len()
    );
}

#[test]
fn fixtures_replay_exactly() {
    let mut agent = AnyAgent::boxed();
    for case in CASES {
        if let Some(recipe) = &case.recipe {
            // The recipe pins random initialisation and the encoder as well.
            check_bytes(&blob_path(case), &make_blob(recipe).unwrap());
        }
        let blob = std::fs::read(blob_path(case)).unwrap();
        for &seed in case.seeds {
            let trace = replay(&mut agent, &blob, seed).unwrap();
            expect_file![trace_path(case, seed)].assert_eq(&trace);
        }
        for &seed in case.effective_seeds {
            let trace = replay_effective(&mut agent, &blob, seed).unwrap();
            assert!(
                trace
                    .lines()
                    .next()
                    .unwrap()
                    .ends_with(" decoding=effective")
            );
            expect_file![effective_trace_path(case, seed)].assert_eq(&trace);
        }
    }
}

#[test]
fn traces_do_not_depend_on_the_agent_capacity() {
    let mut any = AnyAgent::boxed();
    let mut maze7 = Maze7Agent::boxed();
    let mut maze9 = Maze9Agent::boxed();
    let mut ant = AntGatherAgent::boxed();
    for case in CASES {
        let blob = match &case.recipe {
            Some(recipe) => make_blob(recipe).unwrap(),
            None => std::fs::read(blob_path(case)).unwrap(),
        };
        let spec = hgr_runtime::inspect(&blob).unwrap();
        for &seed in case.seeds {
            let exact = match spec.env() {
                Env::MazeBase { width: 7, .. } => replay(&mut maze7, &blob, seed),
                Env::MazeBase { .. } => replay(&mut maze9, &blob, seed),
                Env::AntGather { .. } => replay(&mut ant, &blob, seed),
            }
            .unwrap();
            assert_eq!(
                exact,
                replay(&mut any, &blob, seed).unwrap(),
                "{}",
                case.name
            );
        }
    }
}

#[test]
fn harness_index_is_current() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../harness/common/src/cases.rs");
    expect_file![path].assert_eq(&harness_index());
}
