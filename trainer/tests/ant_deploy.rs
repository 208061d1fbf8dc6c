//! `trainer eval --env ant` and `trainer replay --env ant`: an exported AntGather blob played
//! greedily through hgr-runtime, with the same figures whatever the thread count, the same
//! reward as the trainer's own evaluation of the blob, and bad input refused by name.
use std::path::{Path, PathBuf};

use hgr_trainer::env::ant::deploy;
use hgr_trainer::env::ant::gather::{N_APPLES, N_BOMBS};
use hgr_trainer::env::ant::load_model;

fn blob() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/antgather-random/agent.hgrb")
}

fn trainer(args: &[&str]) -> std::process::Output {
    crate::util::trainer(Path::new("."), args)
}

fn agent() -> Box<hgr_runtime::AntGatherAgent> {
    let mut a = hgr_runtime::AntGatherAgent::boxed();
    a.load(&std::fs::read(blob()).unwrap()).unwrap();
    a
}

#[test]
fn an_episode_counts_what_it_caught_and_its_trace_is_the_episode() {
    let (agent, model) = (agent(), load_model().unwrap());
    let mut trace = deploy::Trace::default();
    let o = deploy::play(&agent, &model, 7, Some(&mut trace)).unwrap();
    assert_eq!(o, deploy::play(&agent, &model, 7, None).unwrap());
    assert_eq!(trace.path.len(), o.steps as usize + 1);
    assert_eq!(trace.objects.len(), N_APPLES + N_BOMBS);
    let caught = |apple: bool| {
        trace
            .objects
            .iter()
            .filter(|(ob, at)| {
                at.is_some() && (ob.kind == hgr_trainer::env::ant::gather::Kind::Apple) == apple
            })
            .count() as u32
    };
    assert_eq!((caught(true), caught(false)), (o.apples, o.bombs));
    let death = if o.died { -10.0 } else { 0.0 };
    assert_eq!(o.reward, f64::from(o.apples) - f64::from(o.bombs) + death);
    // The teacher decides every T_Tea = 50 steps, from the first.
    assert_eq!(trace.subgoals.len(), (o.steps as usize).div_ceil(50));
    assert!(
        trace
            .subgoals
            .iter()
            .enumerate()
            .all(|(i, s)| s.0 == 50 * i as u32)
    );
    let svg = deploy::svg(&trace, "t");
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert_eq!(svg.matches("<circle").count(), N_APPLES + N_BOMBS + 1);
    assert_eq!(svg.matches("<polyline").count(), 1);
}

#[test]
fn eval_prints_the_same_figures_on_one_thread_and_two() {
    let b = blob();
    let b = b.to_str().unwrap();
    let run = |threads: &str| {
        let out = trainer(&[
            "eval",
            "--env",
            "ant",
            b,
            "--episodes",
            "6",
            "--threads",
            threads,
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let one = run("1");
    assert_eq!(one, run("2"));
    // The printed mean is the library's, which is the trainer's eval/episode_reward rule.
    let s = deploy::evaluate(&agent(), &load_model().unwrap(), 6, 1_000_000).unwrap();
    assert!(
        one.contains(&format!(
            "mean reward {:.3}, apples {:.3}",
            s.reward, s.apples
        )),
        "{one}"
    );
    assert!(one.contains("6 episodes"), "{one}");
}

#[test]
fn replay_draws_the_episode_and_bad_input_is_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let b = blob();
    let b = b.to_str().unwrap();
    let svg = tmp.path().join("ep.svg");
    let out = trainer(&[
        "replay",
        "--env",
        "ant",
        b,
        "--seed",
        "3",
        "--svg",
        svg.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        text.contains("<polyline") && text.contains("seed 3"),
        "{text}"
    );

    // A corrupt blob, a MazeBase environment, an empty evaluation.
    let bad = tmp.path().join("bad.hgrb");
    let mut bytes = std::fs::read(blob()).unwrap();
    let n = bytes.len();
    bytes[n / 2] ^= 0x40;
    std::fs::write(&bad, bytes).unwrap();
    for (args, needle) in [
        (
            vec!["eval", "--env", "ant", bad.to_str().unwrap()],
            "checksum",
        ),
        (vec!["eval", "--env", "maze", b], "hgr-run eval"),
        (
            vec!["eval", "--env", "ant", b, "--episodes", "0"],
            "--episodes 0",
        ),
        (
            vec!["eval", "--env", "ant", b, "--threads", "100000"],
            "--threads 100000",
        ),
    ] {
        let out = trainer(&args);
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.to_lowercase().contains(needle), "{args:?}: {err}");
    }
}
