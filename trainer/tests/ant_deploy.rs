//! `trainer eval --env ant` and `trainer replay --env ant`: an exported AntGather blob played
//! greedily through hgr-runtime, with the same figures whatever the thread count, the same
//! reward as the trainer's own evaluation of the blob, and bad input refused by name.
use std::path::{Path, PathBuf};

use expect_test::expect;

use hgr_trainer::env::ant::deploy;
use hgr_trainer::env::ant::gather::{N_APPLES, N_BOMBS};
use hgr_trainer::env::ant::load_model;

fn blob() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/antgather-random/agent.hgrb")
}

/// An AntGather HGR agent trained for 8 M steps (seed 1, the teacher without an entropy
/// bonus; docs/results/ant-finetune).
fn trained() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/antgather-hgr/agent.hgrb")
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

/// The trained fixture's figures, golden: MuJoCo, the runtime's inference and the episode
/// rules together. A change that moves them changes what a deployed ant does.
#[test]
fn the_trained_fixture_gives_its_golden_figures() {
    let tmp = tempfile::tempdir().unwrap();
    let fixture = trained();
    let dir = fixture.parent().unwrap();
    let out = crate::util::trainer(
        dir,
        &[
            "eval",
            "--env",
            "ant",
            "agent.hgrb",
            "--episodes",
            "8",
            "--seed-offset",
            "1000000",
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    expect![[r#"
        agent.hgrb: 8 episodes (seeds 1000000..): mean reward 0.125, apples 0.125, bombs 0.000, deaths 0.0 %
    "#]]
    .assert_eq(&String::from_utf8(out.stdout).unwrap());

    let svg = tmp.path().join("ep.svg");
    let out = crate::util::trainer(
        dir,
        &[
            "replay",
            "--env",
            "ant",
            "agent.hgrb",
            "--seed",
            "1000004",
            "--svg",
            svg.to_str().unwrap(),
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    let (figures, _) = stdout.split_once("; drawn in").unwrap();
    expect!["seed 1000004: reward 1, apples 1, bombs 0, 1000 steps; 20 teacher decisions"]
        .assert_eq(figures);
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("reward 1 · apples 1 · bombs 0"), "{text}");
}

#[test]
fn diagnose_on_an_ant_run_prints_the_student_against_random_and_scripted_codes() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let run_s = run.to_str().unwrap();
    let out = crate::util::trainer(
        tmp.path(),
        &[
            "train",
            "--env",
            "ant",
            "--steps",
            "3000",
            "--threads",
            "1",
            "--out",
            run_s,
        ],
    );
    assert!(out.status.success(), "{}", crate::util::stderr(&out));
    // The evaluation's row has the diagnostics as columns.
    let csv = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let first: Vec<f64> = lines
        .next()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    for name in [
        "eval/death_rate",
        "diag/reach_rate",
        "diag/target_distance",
        "diag/random_code_reward",
        "diag/oracle_reward",
    ] {
        let at = header.iter().position(|h| *h == name).expect(name);
        assert!(first[at].is_finite(), "{name}: {}", first[at]);
    }

    let out = crate::util::trainer(tmp.path(), &["diagnose", run_s, "--episodes", "2"]);
    assert!(out.status.success(), "{}", crate::util::stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    for needle in [
        "2 unseen episodes",
        "| the trained teacher (greedy) |",
        "| uniformly random codes |",
        "| scripted subgoals (nearest clear apple) |",
        "| scripted subgoals, sensed objects only |",
        "reach rate (monitor targets after 50 moves",
        "lie farther than 0.25 m from their start",
        "the teacher's exploration noise",
    ] {
        assert!(text.contains(needle), "{needle}: {text}");
    }
    assert!(!text.contains("x-y subgoals"), "{text}");
    // The figures do not depend on the thread count.
    let one = crate::util::trainer(
        tmp.path(),
        &["diagnose", run_s, "--episodes", "2", "--threads", "1"],
    );
    assert!(one.status.success(), "{}", crate::util::stderr(&one));
    assert_eq!(String::from_utf8(one.stdout).unwrap(), text);
    for (args, needle) in [
        (vec!["diagnose", run_s, "--task", "2"], "--task 2"),
        (vec!["diagnose", run_s, "--episodes", "0"], "--episodes 0"),
        (vec!["diagnose", run_s, "--threads", "0"], "--threads 0"),
    ] {
        let out = crate::util::trainer(tmp.path(), &args);
        assert!(!out.status.success(), "{args:?}");
        assert!(crate::util::stderr(&out).contains(needle), "{args:?}");
    }
}

#[test]
fn diagnose_gives_an_xy_teacher_its_noise_in_metres_and_not_in_code_units() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("xy.toml");
    std::fs::write(
        &config,
        "[env]\nname = \"ant\"\n[hgr]\nteacher_goals = \"xy\"\n\
         teacher_inputs = \"pose_and_sensors\"\nfinetune_student = false\n",
    )
    .unwrap();
    let run = tmp.path().join("run");
    let run_s = run.to_str().unwrap();
    let out = crate::util::trainer(
        tmp.path(),
        &[
            "train",
            "--config",
            config.to_str().unwrap(),
            "--steps",
            "3000",
            "--threads",
            "1",
            "--out",
            run_s,
        ],
    );
    assert!(out.status.success(), "{}", crate::util::stderr(&out));
    let out = crate::util::trainer(tmp.path(), &["diagnose", run_s, "--episodes", "2"]);
    assert!(out.status.success(), "{}", crate::util::stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    // The code-scale line keeps the goals' norms; the x-y teacher's draws are not codes.
    assert!(text.contains("the scripted subgoals"), "{text}");
    assert!(!text.contains("exploration noise"), "{text}");
    assert!(
        text.contains("the teacher's codes are x-y subgoals: its noise moves them by 0.15 m"),
        "{text}"
    );
}
