//! The `trainer` binary: every bad option or config value is refused with a message naming
//! it, before any run folder exists; an unwritable output folder fails before training; and
//! a run killed with SIGKILL and resumed ends with the same bits as one that never stopped,
//! for flat PPO and for HGR.
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hgr_trainer::algo::flat::FlatTrainer;
use hgr_trainer::algo::hgr::MazeHgr;
use hgr_trainer::config::RunConfig;
use hgr_trainer::run::{Algorithm, RunDir};

use crate::util::{stderr, trainer};

/// Runs `args` expecting failure whose message contains every one of `needles`, and checks
/// that no run folder was made.
fn refused(args: &[&str], config: Option<(&str, &str)>, needles: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    let mut all: Vec<String> = args.iter().map(|s| (*s).to_owned()).collect();
    if let Some((name, text)) = config {
        fs::write(tmp.path().join(name), text).unwrap();
        all.extend(["--config".into(), name.into()]);
    }
    all.extend(["--out".into(), "run".into()]);
    let all: Vec<&str> = all.iter().map(String::as_str).collect();
    let out = trainer(tmp.path(), &all);
    let err = stderr(&out);
    assert!(!out.status.success(), "{all:?} was accepted");
    for n in needles {
        assert!(err.contains(n), "{all:?}: {n:?} not in the message:\n{err}");
    }
    assert!(
        !tmp.path().join("run").exists(),
        "{all:?} made the run folder"
    );
}

#[test]
fn bad_options_are_rejected_by_name() {
    let cases: &[(&[&str], &str)] = &[
        (&["train", "--size", "13"], "--size 13"),
        (&["train", "--size", "4"], "--size 4"),
        (&["train", "--task", "4"], "--task 4"),
        (&["train", "--task", "0"], "--task 0"),
        (&["train", "--threads", "0"], "--threads 0"),
        (&["train", "--steps", "0"], "--steps 0"),
        (&["train", "--env", "mars"], "--env mars"),
        (&["train", "--env", "ant", "--task", "2"], "--task"),
        (&["train", "--env", "ant", "--size", "7"], "--size"),
        (&["train", "--env", "ant", "--algo", "flat"], "--env ant"),
        (
            &[
                "train",
                "--env",
                "ant",
                "--steps",
                "10",
                "--pretrain-steps",
                "11",
            ],
            "--pretrain-steps 11",
        ),
        (&["experiment", "table13"], "unknown experiment"),
        (&["train", "--algo", "sac"], "--algo sac"),
        (&["train", "--seed", "abc"], "--seed"),
        (&["train", "--size", "-3"], "--size"),
        (&["train", "--threads", "-1"], "--threads"),
        (&["train", "--bogus"], "--bogus"),
        (
            &["train", "--resume", "somewhere", "--task", "1"],
            "--resume",
        ),
        (
            &["train", "--resume", "somewhere", "--no-relay"],
            "--resume",
        ),
        (&["train", "--algo", "flat", "--no-relay"], "--no-relay"),
        (
            &["train", "--algo", "flat", "--pretrain-steps", "5"],
            "--pretrain-steps",
        ),
        (
            &["train", "--steps", "1000", "--pretrain-steps", "5000"],
            "--pretrain-steps 5000",
        ),
        (&["train", "--pretrain-steps", "-1"], "--pretrain-steps"),
    ];
    for (args, needle) in cases {
        refused(args, None, &[needle]);
    }
}

#[test]
fn bad_config_values_are_rejected_by_key() {
    let cases: &[(&str, &str, &[&str])] = &[
        ("c.toml", "colour = 3\n", &["unknown field", "colour"]),
        (
            "c.toml",
            "[flat]\nn_envs = 3\n",
            &["unknown field", "n_envs"],
        ),
        ("c.toml", "[flat.ppo]\nlr = nan\n", &["flat.ppo.lr", "NaN"]),
        ("c.toml", "[flat.ppo]\ngamma = 1.5\n", &["flat.ppo.gamma"]),
        ("c.toml", "[flat.ppo]\nepochs = 0\n", &["flat.ppo.epochs"]),
        ("c.toml", "[flat]\nnum_envs = 0\n", &["flat.num_envs"]),
        (
            "c.toml",
            "[hgr]\nteacher_log_std = 3\n",
            &["teacher_log_std", "3"],
        ),
        (
            "c.toml",
            "[hgr.student_finetune]\nlr_scale = 0\n",
            &["student_finetune.lr_scale"],
        ),
        (
            "c.toml",
            "[hgr.student_finetune]\nlr_scale = nan\n",
            &["student_finetune.lr_scale", "NaN"],
        ),
        ("c.toml", "[env]\nwidth = 13\n", &["env.width 13"]),
        ("c.toml", "[env]\ntask = 7\n", &["env.task 7"]),
        ("c.toml", "[env]\nstep_limit = 2\n", &["env.step_limit 2"]),
        (
            "c.toml",
            "[env]\nname = \"mars\"\n",
            &["unknown variant", "mars"],
        ),
        // MazeBase's episodes are 40 steps: the ant's T_Tea would not fit.
        ("c.toml", "[hgr]\nt_teacher = 50\n", &["hgr.t_teacher"]),
        // The old shape's sections are refused, naming the new key.
        (
            "c.toml",
            "[ant]\nnum_envs = 2\n",
            &["[ant]", "retired", "[hgr]"],
        ),
        (
            "c.toml",
            "[ant_hrac]\nsamples = 2\n",
            &["[ant_hrac]", "retired", "[hrac]"],
        ),
        (
            "c.json",
            "{\"ant_snn4hrl\": {\"num_envs\": 2}}",
            &["[ant_snn4hrl]", "retired", "[snn4hrl]"],
        ),
        // Not a number: refused at once, by key.
        (
            "c.toml",
            "[hrac]\nquantile = nan\n",
            &["hrac.quantile", "NaN"],
        ),
        ("c.toml", "algo = \"sac\"\n", &["unknown variant", "sac"]),
        ("c.toml", "total_steps = 0\n", &["total_steps"]),
        ("c.toml", "checkpoint_every = 0\n", &["checkpoint_every"]),
        ("c.toml", "seed = \"one\"\n", &["seed"]),
        (
            "c.json",
            "{\"flat\": {\"ppo\": {\"lrr\": 1}}}",
            &["unknown field", "lrr"],
        ),
        (
            "c.json",
            "{\"flat\": {\"ppo\": {\"clip\": -1}}}",
            &["flat.ppo.clip"],
        ),
        // HGR's section, by key; the flat section is checked even when HGR runs.
        (
            "c.toml",
            "[hgr.game]\npenalty = 0.5\n",
            &["hgr.game.penalty"],
        ),
        ("c.toml", "[hgr.game]\nrounds = 0\n", &["hgr.game.rounds"]),
        (
            "c.toml",
            "[hgr.game]\nround_discount = 2.0\n",
            &["hgr.game.round_discount"],
        ),
        (
            "c.toml",
            "[hgr.game]\nrelay = 3\n",
            &["invalid type", "relay"],
        ),
        ("c.toml", "[hgr]\nnum_envs = 0\n", &["hgr.num_envs"]),
        ("c.toml", "[hgr]\nimitation = -1.0\n", &["hgr.imitation"]),
        (
            "c.toml",
            "total_steps = 1000\n[hgr]\npretrain_steps = 2000\n",
            &["hgr.pretrain_steps", "total_steps"],
        ),
        ("c.toml", "[hgr]\neval_every = 0\n", &["hgr.eval_every"]),
        (
            "c.toml",
            "[hgr]\neval_episodes = 0\n",
            &["hgr.eval_episodes"],
        ),
        (
            "c.toml",
            "[hgr]\neval_seed_offset = 9223372036854775807\n",
            &["hgr.eval_seed_offset"],
        ),
        (
            "c.toml",
            "[hgr]\nteacher_decisions = 10\n",
            &["hgr.teacher_decisions 10"],
        ),
        ("c.toml", "[env]\nstep_limit = 30\n", &["env.step_limit 30"]),
        ("c.toml", "[hgr]\nt_teacher = 0\n", &["hgr.t_teacher"]),
        (
            "c.toml",
            "[hgr.student_ppo]\nlr = -1.0\n",
            &["hgr.student_ppo.lr"],
        ),
        (
            "c.toml",
            "[hgr.teacher_ppo]\ngamma = 2.0\n",
            &["hgr.teacher_ppo.gamma"],
        ),
        (
            "c.toml",
            "[hgr.monitor_ppo]\nepochs = 0\n",
            &["hgr.monitor_ppo.epochs"],
        ),
        (
            "c.toml",
            "[hgr]\nrelay = true\n",
            &["unknown field", "relay"],
        ),
        (
            "c.toml",
            "algo = \"hgr\"\n[flat]\nnum_envs = 0\n",
            &["flat.num_envs"],
        ),
        (
            "c.toml",
            "algo = \"flat\"\n[hgr.game]\npenalty = 1.0\n",
            &["hgr.game.penalty"],
        ),
    ];
    for (name, text, needles) in cases {
        refused(&["train"], Some((name, text)), needles);
    }
    refused(
        &["train", "--config", "missing.toml"],
        None,
        &["missing.toml"],
    );
}

/// On AntGather the same sections, by key, checked for the ant (1000-step episodes).
#[cfg(feature = "ant")]
#[test]
fn bad_ant_config_values_are_rejected_by_key() {
    let cases: &[(&str, &str, &[&str])] = &[
        (
            "c.toml",
            "[env]\nname = \"ant\"\n[hgr]\nteacher_decisions = 10\n",
            &["hgr.teacher_decisions 10"],
        ),
        (
            "c.toml",
            "[env]\nname = \"ant\"\n[hgr.game]\nt_student = 0\n",
            &["hgr.game.t_student"],
        ),
        (
            "c.toml",
            "[env]\nname = \"ant\"\n[hgr.student_ppo]\nlr = -1\n",
            &["hgr.student_ppo.lr"],
        ),
        (
            "c.toml",
            "[env]\nname = \"ant\"\n[hgr]\nn_envs = 3\n",
            &["unknown field", "n_envs"],
        ),
        (
            "c.toml",
            "algo = \"flat\"\n[env]\nname = \"ant\"\n",
            &["algo flat", "not flat"],
        ),
        (
            "c.toml",
            "[env]\nname = \"ant\"\n[hrac]\nsamples = 0\n",
            &["hrac.samples"],
        ),
        (
            "c.toml",
            "[env]\nname = \"ant\"\n[snn4hrl]\ncell_size = -1\n",
            &["snn4hrl.cell_size"],
        ),
    ];
    for (name, text, needles) in cases {
        refused(&["train"], Some((name, text)), needles);
    }
}

#[test]
fn unwritable_or_occupied_output_folder_fails_before_training() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("file"), "a regular file").unwrap();
    let start = Instant::now();
    let out = trainer(tmp.path(), &["train", "--out", "file/run"]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("could not create the run folder file/run"),
        "{err}"
    );
    assert!(!err.contains("training"), "training started: {err}");
    assert!(start.elapsed() < Duration::from_secs(5));

    // A folder that holds a run is not overwritten.
    let run = tmp.path().join("run");
    fs::create_dir(&run).unwrap();
    fs::write(run.join("metrics.csv"), "global_step\n1\n").unwrap();
    let out = trainer(tmp.path(), &["train", "--out", "run"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--resume"), "{}", stderr(&out));
    assert_eq!(
        fs::read_to_string(run.join("metrics.csv")).unwrap(),
        "global_step\n1\n"
    );
}

/// 16 environments × 64 steps = 1024 steps an epoch, 120 epochs, a checkpoint every 5.
const CONFIG: &str = "\
algo = \"flat\"
total_steps = 122880
checkpoint_every = 5
plot_every = 20
[env]
task = 3
width = 7
height = 7
[flat]
num_envs = 16
n_steps = 64
";

fn without_sps(csv: &str) -> Vec<String> {
    let sps = csv
        .lines()
        .next()
        .unwrap()
        .split(',')
        .position(|c| c == "charts/SPS")
        .unwrap();
    csv.lines()
        .map(|l| {
            let mut v: Vec<&str> = l.split(',').collect();
            v.remove(sps);
            v.join(",")
        })
        .collect()
}

/// Trains `base` to the end into `whole` (one thread), and again into `killed` (two threads),
/// killed with SIGKILL once its first checkpoint exists; returns that checkpoint's path.
fn whole_and_killed_runs(dir: &Path, base: &[&str]) -> PathBuf {
    let out = trainer(dir, &[base, &["--threads", "1", "--out", "whole"]].concat());
    assert!(out.status.success(), "{}", stderr(&out));

    let mut child = Command::new(env!("CARGO_BIN_EXE_trainer"))
        .args([base, &["--threads", "2", "--out", "killed"]].concat())
        .current_dir(dir)
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let ckpt = dir.join("killed").join(RunDir::CHECKPOINT);
    let deadline = Instant::now() + Duration::from_secs(20);
    while !ckpt.exists() {
        assert!(Instant::now() < deadline, "no checkpoint appeared");
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before the kill"
    );
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    ckpt
}

/// Resumes `killed` on one thread, which must say it is resuming.
fn resume_killed_run(dir: &Path) {
    let out = trainer(dir, &["train", "--resume", "killed", "--threads", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("resuming"), "{}", stderr(&out));
}

#[test]
fn run_killed_with_sigkill_and_resumed_matches_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("c.toml"), CONFIG).unwrap();
    let base = ["train", "--config", "c.toml", "--seed", "5"];

    let ckpt = whole_and_killed_runs(tmp.path(), &base);

    // It really stopped mid-run: its last checkpoint is short of the end.
    let cfg_text = fs::read_to_string(tmp.path().join("killed").join(RunDir::CONFIG)).unwrap();
    let cfg = RunConfig::parse(&cfg_text, true).unwrap();
    let at_kill =
        FlatTrainer::restore(cfg.flat_config().unwrap(), &fs::read(&ckpt).unwrap()).unwrap();
    assert!(Algorithm::global_step(&at_kill) < cfg.total_steps);
    // Rows past the checkpoint, as a run killed between its row and its next checkpoint
    // leaves them (one whole, one cut off mid-line): the resume must drop both.
    let csv_path = tmp.path().join("killed").join(RunDir::METRICS);
    let mut csv = fs::read_to_string(&csv_path).unwrap();
    csv.push_str("999999999,0,0,0,0,0,0,1,0.5,1,0.5\n999999999,0,0");
    fs::write(&csv_path, csv).unwrap();

    resume_killed_run(tmp.path());

    let read = |run: &str, name: &str| fs::read(tmp.path().join(run).join(name)).unwrap();
    assert_eq!(
        read("whole", RunDir::CHECKPOINT),
        read("killed", RunDir::CHECKPOINT),
        "final checkpoints (weights, optimiser, environments, streams) differ"
    );
    let csv = |run: &str| String::from_utf8(read(run, RunDir::METRICS)).unwrap();
    assert_eq!(without_sps(&csv("whole")), without_sps(&csv("killed")));
    assert_eq!(csv("whole").lines().count(), 1 + 120);
    assert!(
        String::from_utf8(read("killed", RunDir::PLOT))
            .unwrap()
            .contains("<polyline")
    );

    // Resuming a finished run trains no further and changes nothing.
    let out = trainer(tmp.path(), &["train", "--resume", "killed"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(
        read("whole", RunDir::CHECKPOINT),
        read("killed", RunDir::CHECKPOINT)
    );
}

/// HGR on 7×7 with 8 environments: about 300 steps an epoch, pretraining for the first
/// 10 000 steps, a checkpoint every 3 epochs, a 20-episode evaluation every 4.
const HGR_CONFIG: &str = "\
total_steps = 20000
checkpoint_every = 3
plot_every = 10
[env]
task = 3
width = 7
height = 7
[hgr]
num_envs = 8
pretrain_steps = 10000
eval_every = 4
eval_episodes = 20
";

#[test]
fn hgr_run_killed_with_sigkill_and_resumed_matches_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("c.toml"), HGR_CONFIG).unwrap();
    // No --algo: HGR is the default.
    let base = ["train", "--config", "c.toml", "--seed", "5"];

    let ckpt = whole_and_killed_runs(tmp.path(), &base);

    let cfg_text = fs::read_to_string(tmp.path().join("killed").join(RunDir::CONFIG)).unwrap();
    let cfg = RunConfig::parse(&cfg_text, true).unwrap();
    assert_eq!(cfg.algo.name(), "hgr");
    // config.json holds the resolved pretraining budget.
    assert_eq!(cfg.hgr.pretrain_steps, Some(10_000));
    let at_kill = MazeHgr::restore(cfg.hgr_config().unwrap(), &fs::read(&ckpt).unwrap()).unwrap();
    assert!(Algorithm::global_step(&at_kill) < cfg.total_steps);
    assert!(
        !tmp.path().join("killed").join(RunDir::BLOB).exists(),
        "the blob is written at the end"
    );

    resume_killed_run(tmp.path());

    let read = |run: &str, name: &str| fs::read(tmp.path().join(run).join(name)).unwrap();
    assert_eq!(
        read("whole", RunDir::CHECKPOINT),
        read("killed", RunDir::CHECKPOINT),
        "final checkpoints (networks, optimisers, streams, counters) differ"
    );
    assert_eq!(read("whole", RunDir::BLOB), read("killed", RunDir::BLOB));
    let csv = |run: &str| String::from_utf8(read(run, RunDir::METRICS)).unwrap();
    assert_eq!(without_sps(&csv("whole")), without_sps(&csv("killed")));
    let header = csv("whole").lines().next().unwrap().to_owned();
    assert!(
        header.ends_with(
            ",eval/success_rate,eval/reach_rate,eval/oracle_success_rate,eval/greedy_success_rate"
        ),
        "{header}"
    );
    // Both stages ran, and every row has an evaluation.
    let stage_col = header.split(',').position(|c| c == "stage").unwrap();
    let stages: Vec<String> = csv("whole")
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(stage_col).unwrap().to_owned())
        .collect();
    assert!(stages.contains(&"0".into()) && stages.contains(&"1".into()));
    assert!(csv("whole").lines().skip(1).all(|l| {
        l.rsplit(',')
            .take(3)
            .all(|v| v.parse::<f64>().unwrap().is_finite())
    }));
    // The blob is the runtime's: it loads and names the run's maze.
    let spec = hgr_runtime::inspect(&read("whole", RunDir::BLOB)).unwrap();
    assert_eq!(
        spec.env(),
        hgr_runtime::Env::MazeBase {
            width: 7,
            height: 7,
            task: Some(3)
        }
    );
}

/// HGR on AntGather with 2 environments: pretraining for the first 2000 steps (games of up
/// to 480 steps each), then fine-tuning epochs of two 1000-step episodes, a checkpoint
/// every epoch, a one-episode evaluation every 2.
#[cfg(feature = "ant")]
const ANT_CONFIG: &str = "\
total_steps = 7000
checkpoint_every = 1
[hgr]
num_envs = 2
pretrain_steps = 2000
eval_every = 2
eval_episodes = 1
";

/// A run folder's resolved config and its checkpoint's bytes.
fn run_files(dir: &Path) -> (RunConfig, Vec<u8>) {
    let cfg =
        RunConfig::parse(&fs::read_to_string(dir.join(RunDir::CONFIG)).unwrap(), true).unwrap();
    (cfg, fs::read(dir.join(RunDir::CHECKPOINT)).unwrap())
}

/// Every epoch of the run in `dir` is a fine-tuning epoch (stage 1), and there is one.
fn assert_only_finetune_epochs(dir: &Path) {
    let csv = fs::read_to_string(dir.join(RunDir::METRICS)).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let stage = header.iter().position(|c| *c == "stage").unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert!(!rows.is_empty());
    assert!(rows.iter().all(|l| l.split(',').nth(stage) == Some("1")));
}

/// `base` with each case's options, then `--out bad`: refused with the case's message, and
/// no folder made.
fn refused_before_the_folder(dir: &Path, base: &[&str], cases: &[(&[&str], &str)]) {
    for (extra, needle) in cases {
        let mut all = base.to_vec();
        all.extend_from_slice(extra);
        all.extend(["--out", "bad"]);
        let out = trainer(dir, &all);
        assert!(!out.status.success(), "{all:?} was accepted");
        assert!(stderr(&out).contains(needle), "{all:?}: {}", stderr(&out));
        assert!(!dir.join("bad").exists(), "{all:?} made the folder");
    }
}

/// An AntGather run that only pretrains, for `--student-from`: 2 environments, 1500 steps.
#[cfg(feature = "ant")]
const ANT_SOURCE_CONFIG: &str = "\
[hgr]
num_envs = 2
finetune = false
eval_every = 1000
eval_episodes = 1
";

#[cfg(feature = "ant")]
#[test]
fn student_from_fine_tunes_an_ant_runs_pretrained_student() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("src.toml"), ANT_SOURCE_CONFIG).unwrap();
    let src = [
        "train",
        "--env",
        "ant",
        "--config",
        "src.toml",
        "--steps",
        "1500",
        "--pretrain-steps",
        "1500",
        "--out",
        "src",
    ];
    let out = trainer(tmp.path(), &src);
    assert!(out.status.success(), "{}", stderr(&out));
    // Fine-tuning only, the student frozen: two 1000-step episodes an epoch.
    let ft_toml = "[hgr]\nnum_envs = 2\nfinetune_student = false\neval_every = 1000\n\
                   eval_episodes = 1\n";
    fs::write(tmp.path().join("ft.toml"), ft_toml).unwrap();
    let ft = [
        "train",
        "--env",
        "ant",
        "--config",
        "ft.toml",
        "--steps",
        "2000",
        "--student-from",
        "src",
        "--out",
        "ft",
    ];
    let out = trainer(tmp.path(), &ft);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("its pretrained student (1500 steps)"),
        "{}",
        stderr(&out)
    );
    let load = |run: &str| {
        let (cfg, ck) = run_files(&tmp.path().join(run));
        let t = hgr_trainer::algo::hgr::AntHgrTrainer::restore(cfg.ant_config().unwrap(), &ck);
        (cfg, t.unwrap())
    };
    let (_, source) = load("src");
    let (ft_cfg, tuned) = load("ft");
    assert_eq!(ft_cfg.hgr.pretrain_steps, Some(0));
    // The frozen student is the source's, bit for bit; the new teacher has trained.
    use hgr_trainer::nets::maze::same_bits;
    assert!(same_bits(tuned.student(), source.student()));
    assert!(!same_bits(tuned.teacher(), source.teacher()));
    assert_only_finetune_epochs(&tmp.path().join("ft"));

    // A MazeBase run's checkpoint is not an ant student, and a pretraining budget is
    // refused; neither makes a folder.
    fs::write(tmp.path().join("maze.toml"), SOURCE_CONFIG).unwrap();
    let out = trainer(
        tmp.path(),
        &["train", "--config", "maze.toml", "--out", "maze"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let cases: &[(&[&str], &str)] = &[
        (&["--student-from", "maze"], "hgr-ant"),
        (
            &["--student-from", "src", "--pretrain-steps", "5"],
            "hgr.pretrain_steps 5: must be 0",
        ),
        (
            &["--student-from", "src", "--algo", "hrac"],
            "--student-from: for HGR only (this run is hrac)",
        ),
    ];
    refused_before_the_folder(
        tmp.path(),
        &["train", "--env", "ant", "--config", "ft.toml"],
        cases,
    );
}

#[cfg(feature = "ant")]
#[test]
fn ant_run_killed_with_sigkill_and_resumed_matches_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("c.toml"), ANT_CONFIG).unwrap();
    let base = ["train", "--env", "ant", "--config", "c.toml", "--seed", "3"];

    let ckpt = whole_and_killed_runs(tmp.path(), &base);

    let cfg_text = fs::read_to_string(tmp.path().join("killed").join(RunDir::CONFIG)).unwrap();
    let cfg = RunConfig::parse(&cfg_text, true).unwrap();
    assert_eq!(cfg.hgr.pretrain_steps, Some(2000));
    // The keys the file left out are the ant's.
    assert_eq!(cfg.hgr.game.t_monitor, 50);
    assert_eq!(cfg.hgr.t_teacher, 50);
    let at_kill = hgr_trainer::algo::hgr::ant::AntHgrTrainer::restore(
        cfg.ant_config().unwrap(),
        &fs::read(&ckpt).unwrap(),
    )
    .unwrap();
    assert!(Algorithm::global_step(&at_kill) < cfg.total_steps);

    resume_killed_run(tmp.path());

    let read = |run: &str, name: &str| fs::read(tmp.path().join(run).join(name)).unwrap();
    assert_eq!(
        read("whole", RunDir::CHECKPOINT),
        read("killed", RunDir::CHECKPOINT),
        "final checkpoints (networks, optimisers, streams, counters) differ"
    );
    assert_eq!(read("whole", RunDir::BLOB), read("killed", RunDir::BLOB));
    let csv = |run: &str| String::from_utf8(read(run, RunDir::METRICS)).unwrap();
    assert_eq!(without_sps(&csv("whole")), without_sps(&csv("killed")));
    let header = csv("whole").lines().next().unwrap().to_owned();
    for name in [
        "charts/episode_reward",
        "charts/death_rate",
        "eval/episode_reward",
    ] {
        assert!(
            header.split(',').any(|c| c == name),
            "{name} not in {header}"
        );
    }
    let col = |name: &str| header.split(',').position(|c| c == name).unwrap();
    let rows: Vec<Vec<String>> = csv("whole")
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    // Both stages ran; fine-tuning rows carry a finite per-epoch reward, every row an
    // evaluation.
    assert!(rows.iter().any(|r| r[col("stage")] == "0"));
    assert!(rows.iter().any(|r| r[col("stage")] == "1"));
    for r in &rows {
        assert!(
            r[col("eval/episode_reward")]
                .parse::<f64>()
                .unwrap()
                .is_finite()
        );
        if r[col("stage")] == "1" {
            let reward: f64 = r[col("charts/episode_reward")].parse().unwrap();
            assert!(reward.is_finite());
        }
    }
    let svg = String::from_utf8(read("whole", RunDir::PLOT)).unwrap();
    assert!(svg.contains("charts/episode_reward") && svg.contains("<polyline"));
    // The blob is the runtime's AntGather agent.
    let spec = hgr_runtime::inspect(&read("whole", RunDir::BLOB)).unwrap();
    assert_eq!(
        spec.env(),
        hgr_runtime::Env::AntGather {
            student_obs: 125,
            teacher_obs: 145
        }
    );
    assert_eq!(spec.t_teacher(), 50);
}

#[cfg(feature = "ant")]
#[test]
fn ant_variants_set_the_ant_sections_switches() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(
        tmp.path().join("c.toml"),
        "[hgr]\nnum_envs = 1\neval_episodes = 1\n",
    )
    .unwrap();
    let args = [
        "train", "--env", "ant", "--algo", "hsp", "--steps", "10", "--config", "c.toml",
    ];
    let out = trainer(tmp.path(), &args);
    assert!(out.status.success(), "{}", stderr(&out));
    // The default folder is named by the variant.
    let dir = tmp.path().join("runs").join("hsp-ant-seed1");
    let cfg =
        RunConfig::parse(&fs::read_to_string(dir.join(RunDir::CONFIG)).unwrap(), true).unwrap();
    assert!(!cfg.hgr.game.relay && !cfg.hgr.game.auxiliary_penalty);
    assert!(cfg.hgr.pretrain && cfg.hgr.finetune);
    assert!(dir.join(RunDir::BLOB).exists());
}

#[cfg(feature = "ant")]
#[test]
fn hrac_and_snn4hrl_train_on_the_ant_from_the_cli() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(
        tmp.path().join("c.toml"),
        "[hgr]\nnum_envs = 1\neval_episodes = 1\n[hrac]\nsamples = 2\n\
         [snn4hrl]\nnum_envs = 1\nskill_steps = 20\neval_episodes = 1\n",
    )
    .unwrap();
    for (algo, column) in [("hrac", "hrac/projected"), ("snn4hrl", "skills/mi_bonus")] {
        let args = [
            "train", "--env", "ant", "--algo", algo, "--steps", "2500", "--config", "c.toml",
        ];
        let out = trainer(tmp.path(), &args);
        assert!(out.status.success(), "{algo}: {}", stderr(&out));
        let dir = tmp.path().join("runs").join(format!("{algo}-ant-seed1"));
        let cfg =
            RunConfig::parse(&fs::read_to_string(dir.join(RunDir::CONFIG)).unwrap(), true).unwrap();
        assert_eq!(cfg.algo.name(), algo);
        let csv = fs::read_to_string(dir.join(RunDir::METRICS)).unwrap();
        assert!(
            csv.lines().next().unwrap().split(',').any(|c| c == column),
            "{algo}"
        );
        // Both stages ran.
        assert!(
            csv.lines()
                .skip(1)
                .any(|l| l.split(',').nth(1) == Some("1")),
            "{algo}"
        );
        assert!(dir.join(RunDir::CHECKPOINT).exists());
        assert!(!dir.join(RunDir::BLOB).exists(), "{algo} wrote a blob");
    }
    // HRAC's pretraining is HSP's on the ant.
    let cfg = RunConfig::parse(
        &fs::read_to_string(tmp.path().join("runs/hrac-ant-seed1").join(RunDir::CONFIG)).unwrap(),
        true,
    )
    .unwrap();
    assert!(!cfg.hgr.game.relay && !cfg.hgr.game.auxiliary_penalty);
}

/// A 7×7 Task 3 student pretrained for 6000 steps, then fine-tuned on Task 1 from it.
const SOURCE_CONFIG: &str = "\
total_steps = 6000
[env]
task = 3
width = 7
height = 7
[hgr]
num_envs = 4
pretrain_steps = 6000
eval_every = 100
eval_episodes = 5
";

#[test]
fn student_from_fine_tunes_another_runs_pretrained_student() {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("src.toml"), SOURCE_CONFIG).unwrap();
    let out = trainer(
        tmp.path(),
        &["train", "--config", "src.toml", "--out", "src"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    // The fine-tuning run: another task, a frozen student, no pretraining budget given.
    let ft_toml = "[env]\ntask = 1\nwidth = 7\nheight = 7\n[hgr]\nnum_envs = 4\n\
              finetune_student = false\neval_every = 100\neval_episodes = 5\n";
    fs::write(tmp.path().join("ft.toml"), ft_toml).unwrap();
    let args = [
        "train",
        "--config",
        "ft.toml",
        "--steps",
        "3000",
        "--student-from",
        "src",
        "--out",
        "ft",
    ];
    let out = trainer(tmp.path(), &args);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("its pretrained student ("),
        "{}",
        stderr(&out)
    );

    let load = |run: &str| {
        let (cfg, ck) = run_files(&tmp.path().join(run));
        let t = MazeHgr::restore(cfg.hgr_config().unwrap(), &ck);
        (cfg, t.unwrap())
    };
    let (src_cfg, src) = load("src");
    let (ft_cfg, ft) = load("ft");
    assert_eq!(src_cfg.student_from, None);
    let abs = tmp.path().join("src").canonicalize().unwrap();
    assert_eq!(ft_cfg.student_from.as_deref(), abs.to_str());
    assert_eq!(ft_cfg.hgr.pretrain_steps, Some(0));
    // The frozen student is the source's, bit for bit; the new teacher has trained.
    assert!(hgr_trainer::nets::maze::same_bits(
        ft.student(),
        src.student()
    ));
    assert!(!hgr_trainer::nets::maze::same_bits(
        ft.teacher(),
        src.teacher()
    ));
    // Every epoch is a fine-tuning epoch (stage 1).
    assert_only_finetune_epochs(&tmp.path().join("ft"));

    // A source that went on to fine-tune holds its fine-tuned student, and the run says so.
    let longer = SOURCE_CONFIG.replace("total_steps = 6000", "total_steps = 8000");
    fs::write(tmp.path().join("long.toml"), longer).unwrap();
    let out = trainer(
        tmp.path(),
        &["train", "--config", "long.toml", "--out", "long"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let mut again = args;
    again[6] = "long";
    again[8] = "ft-long";
    let out = trainer(tmp.path(), &again);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("which has fine-tuned for")
            && stderr(&out).contains("steps of pretraining"),
        "{}",
        stderr(&out)
    );
    // The first fine-tuning run kept its student frozen: it still holds the source's.
    again[6] = "ft";
    again[8] = "ft-frozen";
    let out = trainer(tmp.path(), &again);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("its student, which its fine-tuning left as it was"),
        "{}",
        stderr(&out)
    );

    // Sources that do not fit are refused before a run folder exists.
    let cases: &[(&[&str], &str)] = &[
        (&["--size", "9"], "its map is 7x7, this run's is 9x9"),
        (
            &["--pretrain-steps", "5"],
            "hgr.pretrain_steps 5: must be 0",
        ),
        (
            &["--algo", "flat"],
            "--student-from: for HGR only (this run is flat)",
        ),
    ];
    refused_before_the_folder(
        tmp.path(),
        &["train", "--config", "ft.toml", "--student-from", "src"],
        cases,
    );
    let diff = format!("{ft_toml}encoder = \"difference\"\n");
    fs::write(tmp.path().join("diff.toml"), diff).unwrap();
    let out = trainer(
        tmp.path(),
        &[
            "train",
            "--config",
            "diff.toml",
            "--student-from",
            "src",
            "--out",
            "bad",
        ],
    );
    assert!(stderr(&out).contains("TargetOnly encoder, this run's hgr.encoder is Difference"));
    let out = trainer(
        tmp.path(),
        &["train", "--student-from", "nowhere", "--out", "bad"],
    );
    assert!(
        stderr(&out).contains("no run checkpoint there"),
        "{}",
        stderr(&out)
    );
    assert!(!tmp.path().join("bad").exists());
}

/// `--help` of every subcommand succeeds, gives every option an explanation, and names each
/// option's default once (clap adds `[default: …]` for a `default_value_t`; a doc comment
/// that also wrote one printed it twice).
#[test]
fn every_subcommands_help_explains_its_options_and_names_each_default_once() {
    let tmp = tempfile::tempdir().unwrap();
    for sub in ["train", "experiment", "diagnose"] {
        let out = trainer(tmp.path(), &[sub, "--help"]);
        assert!(out.status.success(), "{sub} --help: {}", stderr(&out));
        let help = String::from_utf8_lossy(&out.stdout).into_owned();
        // Each option's block: its flag line and the explanation under it.
        let mut blocks: Vec<String> = Vec::new();
        for line in help.lines() {
            let indent = line.len() - line.trim_start().len();
            if line.trim_start().starts_with('-') && indent < 8 {
                blocks.push(format!("{line}\n"));
            } else if let Some(b) = blocks.last_mut().filter(|_| indent >= 8) {
                b.push_str(line);
                b.push('\n');
            }
        }
        assert!(blocks.len() >= 3, "{sub} --help lists its options:\n{help}");
        for block in &blocks {
            assert!(
                // The explanation is on the lines under the flag, or beside it (short help).
                block.lines().count() >= 2 || block.trim().contains("  "),
                "{sub}: option without an explanation: {block}"
            );
            assert!(
                block.matches("[default:").count() <= 1,
                "{sub}: a default named twice: {block}"
            );
        }
    }
}

#[test]
fn config_defaults_prints_a_config_file_of_the_defaults() {
    let tmp = tempfile::tempdir().unwrap();
    for (env, name) in [
        (None, hgr_trainer::config::EnvName::Maze),
        (Some("ant"), hgr_trainer::config::EnvName::Ant),
    ] {
        let mut args = vec!["config", "--defaults"];
        if let Some(e) = env {
            args.extend(["--env", e]);
        }
        let out = trainer(tmp.path(), &args);
        assert!(out.status.success(), "{}", stderr(&out));
        let text = String::from_utf8(out.stdout).unwrap();
        let read = RunConfig::parse(&text, false).unwrap();
        assert_eq!(read, RunConfig::defaults_for(name));
    }
    let out = trainer(tmp.path(), &["config", "--defaults", "--env", "mars"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--env mars"), "{}", stderr(&out));
}

/// `trainer plot` draws runs' curves and prints the table at the asked steps; a curve
/// without a label, a missing run or column is refused by name before the SVG is written.
#[test]
fn plot_draws_the_mean_of_runs_and_refuses_bad_curves_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    for (name, rows) in [
        ("a", "100,0,0.2\n200,1,0.4\n"),
        ("b", "100,0,0.4\n200,1,0.8\n"),
    ] {
        fs::create_dir(tmp.path().join(name)).unwrap();
        fs::write(
            tmp.path().join(name).join("metrics.csv"),
            format!("global_step,stage,eval/success_rate\n{rows}"),
        )
        .unwrap();
    }
    let out = trainer(
        tmp.path(),
        &["plot", "--out", "p.svg", "--at", "100,200", "HGR=a,b"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let table = String::from_utf8(out.stdout).unwrap();
    assert!(
        table.contains("| HGR | 0.300 ± 0.141 | 0.600 ± 0.283 | 2 |"),
        "{table}"
    );
    assert!(
        fs::read_to_string(tmp.path().join("p.svg"))
            .unwrap()
            .contains("HGR</text>")
    );
    for (args, needle) in [
        (
            &["plot", "--out", "q.svg", "a,b"][..],
            "a curve is LABEL=RUN",
        ),
        (&["plot", "--out", "q.svg", "X=a,missing"][..], "missing"),
        (
            &["plot", "--out", "q.svg", "--column", "nope", "X=a"][..],
            "no column nope",
        ),
    ] {
        let out = trainer(tmp.path(), args);
        assert!(!out.status.success(), "{args:?} was accepted");
        assert!(stderr(&out).contains(needle), "{args:?}: {}", stderr(&out));
        assert!(!tmp.path().join("q.svg").exists(), "{args:?} wrote the SVG");
    }
}
