//! A trainer built without its `ant` feature (`cargo test -p hgr-trainer
//! --no-default-features --test no_ant`, which `cargo xtask ci` runs on a machine whose
//! MuJoCo folder is empty): every way into AntGather is refused with a message naming the
//! feature, and no run folder is made. Built with the feature, this binary has no tests.
#![cfg(not(feature = "ant"))]
use std::path::Path;
use std::process::{Command, Output, Stdio};

/// Runs the `trainer` binary with `args` in `cwd`, stdin closed.
fn trainer(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_trainer"))
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .output()
        .expect("run the trainer binary")
}

/// `args` (with `config` written as a file and passed by `--config`) fails, saying which
/// feature it lacks, and leaves no `run` folder.
fn names_the_feature(args: &[&str], config: Option<(&str, &str)>) {
    let tmp = tempfile::tempdir().unwrap();
    let mut all: Vec<&str> = args.to_vec();
    if let Some((name, text)) = config {
        std::fs::write(tmp.path().join(name), text).unwrap();
        all.extend(["--config", name]);
    }
    let out = trainer(tmp.path(), &all);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{all:?} was accepted");
    assert!(err.contains("`ant` cargo feature"), "{all:?}:\n{err}");
    assert!(
        !tmp.path().join("run").exists(),
        "{all:?} made the run folder"
    );
}

#[test]
fn without_the_ant_feature_every_ant_command_names_the_feature() {
    names_the_feature(&["train", "--env", "ant", "--out", "run"], None);
    names_the_feature(
        &["train", "--out", "run"],
        Some(("c.toml", "[env]\nname = \"ant\"\n")),
    );
    names_the_feature(&["experiment", "ant-compare", "--out", "run"], None);
    names_the_feature(&["eval", "--env", "ant", "agent.hgrb"], None);
    names_the_feature(
        &[
            "replay",
            "--env",
            "ant",
            "agent.hgrb",
            "--svg",
            "run/episode.svg",
        ],
        None,
    );
}
