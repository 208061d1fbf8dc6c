//! The trainer on MPI ranks (feature `mpi`), through `mpirun --oversubscribe` on this one
//! machine. `trainer experiment`: two ranks write the tables, blobs and checkpoints of one
//! process and both ranks run runs; ranks given different settings refuse on every rank; a
//! killed rank ends the job with a message, and no rank hangs. `trainer train`: one run on
//! 1, 2, 3 and 4 ranks is the one-process run bit for bit (MazeBase and AntGather HGR; flat
//! PPO, SNN4HRL and HRAC on 3 ranks, also where the groups do not split evenly), a run
//! stopped on 4 ranks resumes on 2 to the same bits, and mismatched ranks are refused on
//! every rank.
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// One `mpirun` job at a time: OpenMPI's launchers started side by side by the test
/// threads were seen to stall each other's start past a minute.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// `mpirun` with what OpenMPI needs here: CI runs as root, and two ranks share two cores.
fn mpirun() -> Command {
    let mut c = Command::new("mpirun");
    c.env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .arg("--oversubscribe")
        .stdin(Stdio::null());
    c
}

const TRAINER: &str = env!("CARGO_BIN_EXE_trainer");

/// A small Table IV: four algorithms, one seed, 30 000 steps each.
fn table_args(out: &str) -> Vec<String> {
    [
        "experiment",
        "compare-task1",
        "--seeds",
        "1",
        "--steps",
        "30000",
        "--jobs",
        "1",
        "--threads",
        "1",
        "--out",
        out,
    ]
    .map(String::from)
    .to_vec()
}

/// Waits for `child` at most `limit`; kills it and fails if it takes longer.
fn wait_within(mut child: std::process::Child, limit: Duration) -> Output {
    let t0 = Instant::now();
    loop {
        if child.try_wait().expect("poll mpirun").is_some() {
            return child.wait_with_output().expect("collect mpirun's output");
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            panic!("mpirun did not end within {} s", limit.as_secs());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// `metrics.csv` without its wall-clock column (`charts/SPS`).
fn metrics_without_speed(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut rows = text
        .lines()
        .map(|l| l.split(',').map(String::from).collect::<Vec<_>>());
    let header = rows.next().unwrap();
    let sps = header.iter().position(|h| h == "charts/SPS").unwrap();
    std::iter::once(header.clone())
        .chain(rows)
        .map(|mut r| {
            r.remove(sps);
            r
        })
        .collect()
}

#[test]
fn an_experiment_on_two_ranks_is_the_experiment_in_one_process() {
    let _serial = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let one = Command::new(TRAINER)
        .args(table_args("one"))
        .current_dir(tmp.path())
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        one.status.success(),
        "{}",
        String::from_utf8_lossy(&one.stderr)
    );
    let two = mpirun()
        .args(["-np", "2", TRAINER])
        .args(table_args("two"))
        .current_dir(tmp.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let two = wait_within(two, Duration::from_secs(300));
    let err = String::from_utf8_lossy(&two.stderr);
    assert!(two.status.success(), "{err}");
    // Rank 0 handed runs to both ranks.
    assert!(
        err.contains("(rank 0)") && err.contains("(rank 1)"),
        "{err}"
    );
    // The tables, once, by rank 0: the same bytes as one process's.
    assert_eq!(one.stdout, two.stdout);
    for f in ["compare-task1.md", "table4.md", "table4.csv"] {
        let (a, b) = (
            tmp.path().join("one").join(f),
            tmp.path().join("two").join(f),
        );
        assert_eq!(std::fs::read(a).unwrap(), std::fs::read(b).unwrap(), "{f}");
    }
    for run in ["hgr", "hsp", "hrac", "snn4hrl"] {
        let folder = format!("runs/{run}-task1-9x9-seed1");
        let (a, b) = (
            tmp.path().join("one").join(&folder),
            tmp.path().join("two").join(&folder),
        );
        for f in ["checkpoint.bin", "deployed.json", "config.json"] {
            assert_eq!(
                std::fs::read(a.join(f)).unwrap(),
                std::fs::read(b.join(f)).unwrap(),
                "{folder}/{f}"
            );
        }
        assert_eq!(
            metrics_without_speed(&a.join("metrics.csv")),
            metrics_without_speed(&b.join("metrics.csv")),
            "{folder}/metrics.csv"
        );
    }
    // A rerun on two ranks skips every run and writes the same table.
    let again = mpirun()
        .args(["-np", "2", TRAINER])
        .args(table_args("two"))
        .current_dir(tmp.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let again = wait_within(again, Duration::from_secs(120));
    assert!(again.status.success());
    assert_eq!(
        String::from_utf8_lossy(&again.stderr)
            .matches("finished already, skipped")
            .count(),
        4
    );
    assert_eq!(again.stdout, one.stdout);
}

#[test]
fn ranks_given_different_settings_refuse_on_every_rank() {
    let _serial = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let mut other = table_args("out");
    other[5] = "40000".into();
    let child = mpirun()
        .args(["-np", "1", TRAINER])
        .args(table_args("out"))
        .arg(":")
        .args(["-np", "1", TRAINER])
        .args(other)
        .current_dir(tmp.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = wait_within(child, Duration::from_secs(60));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    for rank in 0..2 {
        assert!(
            err.contains(&format!(
                "rank {rank}: the ranks were not given the same experiment"
            )),
            "rank {rank}: {err}"
        );
    }
    assert!(err.contains("rank(s) 1 differ from rank 0"), "{err}");
    // Nothing was written.
    assert!(!tmp.path().join("out").exists());
}

#[test]
fn a_killed_rank_ends_the_job_with_a_message() {
    let _serial = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let mut args = table_args("out");
    // Runs long enough to be killed in the middle of.
    args[5] = "5000000".into();
    let mut child = mpirun()
        .args(["-np", "2", TRAINER])
        .args(args)
        .current_dir(tmp.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut log = String::new();
    let mut victim = None;
    let t0 = Instant::now();
    while victim.is_none() && t0.elapsed() < Duration::from_secs(60) {
        if let Ok(line) = rx.recv_timeout(Duration::from_millis(200)) {
            // Another rank's line may share this one.
            victim = line.find("rank 1 of 2: pid ").and_then(|at| {
                let rest = &line[at + "rank 1 of 2: pid ".len()..];
                let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
                digits.parse::<u32>().ok()
            });
            log.push_str(&line);
            log.push('\n');
        }
    }
    let pid = victim.unwrap_or_else(|| panic!("rank 1 never said its pid:\n{log}"));
    // Let rank 1 start its run, then kill it.
    std::thread::sleep(Duration::from_secs(2));
    let killed = Command::new("kill")
        .args(["-KILL", &pid.to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let t1 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            t1.elapsed() < Duration::from_secs(60),
            "the job did not end within 60 s of rank 1's death"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    while let Ok(line) = rx.recv_timeout(Duration::from_secs(2)) {
        log.push_str(&line);
        log.push('\n');
    }
    assert!(!status.success(), "{log}");
    // OpenMPI's launcher names the rank and how it ended.
    assert!(
        log.contains("rank 1") && (log.contains("signal 9") || log.contains("Killed")),
        "{log}"
    );
}

/// Runs `trainer train ARGS --out OUT` on `np` ranks (`None`: one process, no launcher).
fn train(dir: &Path, np: Option<usize>, args: &[&str], out: &str) -> Output {
    let mut c = match np {
        None => {
            let mut c = Command::new(TRAINER);
            c.stdin(Stdio::null());
            c
        }
        Some(n) => {
            let mut c = mpirun();
            c.args(["-np", &n.to_string(), TRAINER]);
            c
        }
    };
    let child = c
        .arg("train")
        .args(args)
        .args(["--threads", "1", "--out", out])
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let done = wait_within(child, Duration::from_secs(900));
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    done
}

/// The run folders `a` and `b` hold the same run: checkpoint, blob (for the algorithms
/// that export one) and metrics but SPS.
fn same_run(a: &Path, b: &Path) {
    for f in ["checkpoint.bin", "agent.blob", "config.json"] {
        let (x, y) = (std::fs::read(a.join(f)).ok(), std::fs::read(b.join(f)).ok());
        assert!(f == "agent.blob" || x.is_some(), "{}: no {f}", a.display());
        assert_eq!(x, y, "{} against {}: {f}", a.display(), b.display());
    }
    assert_eq!(
        metrics_without_speed(&a.join("metrics.csv")),
        metrics_without_speed(&b.join("metrics.csv"))
    );
}

#[test]
fn one_maze_hgr_run_on_1_2_3_and_4_ranks_is_the_one_process_run() {
    let _serial = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    // 60 000 steps: pretraining (the game, with relay and penalty) and fine-tuning. Its 64
    // slots, dealt out one by one, do not split evenly over 3 ranks.
    let args = ["--steps", "60000"];
    train(tmp.path(), None, &args, "one");
    for np in [1, 2, 3, 4] {
        let out = format!("np{np}");
        let done = train(tmp.path(), Some(np), &args, &out);
        same_run(&tmp.path().join("one"), &tmp.path().join(&out));
        // Rank 0 alone speaks, and only rank 0's folder exists.
        let err = String::from_utf8_lossy(&done.stderr);
        assert_eq!(err.matches("done: ").count(), 1, "{err}");
    }
}

#[cfg(feature = "ant")]
#[test]
fn one_ant_hgr_run_on_1_2_and_4_ranks_is_the_one_process_run() {
    let _serial = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let args = ["--env", "ant", "--steps", "20000"];
    train(tmp.path(), None, &args, "one");
    for np in [1, 2, 4] {
        let out = format!("np{np}");
        train(tmp.path(), Some(np), &args, &out);
        same_run(&tmp.path().join("one"), &tmp.path().join(&out));
    }
}

#[test]
fn flat_snn4hrl_and_hrac_runs_on_3_ranks_are_their_one_process_runs() {
    let _serial = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let mut runs: Vec<(&str, Vec<&str>)> = vec![
        ("flat", vec!["--algo", "flat", "--steps", "60000"]),
        ("snn4hrl", vec!["--algo", "snn4hrl", "--steps", "60000"]),
        ("hrac", vec!["--algo", "hrac", "--steps", "60000"]),
    ];
    if cfg!(feature = "ant") {
        runs.push((
            "ant-snn4hrl",
            vec!["--env", "ant", "--algo", "snn4hrl", "--steps", "20000"],
        ));
        runs.push((
            "ant-hrac",
            vec!["--env", "ant", "--algo", "hrac", "--steps", "20000"],
        ));
    }
    for (name, args) in runs {
        let (one, split) = (format!("{name}-one"), format!("{name}-np3"));
        train(tmp.path(), None, &args, &one);
        train(tmp.path(), Some(3), &args, &split);
        same_run(&tmp.path().join(&one), &tmp.path().join(&split));
    }
}

#[test]
fn a_run_stopped_on_4_ranks_resumes_on_2_to_the_one_process_bits() {
    let _serial = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let args = ["--steps", "200000"];
    train(tmp.path(), None, &args, "one");
    let mut job = mpirun()
        .args(["-np", "4", TRAINER, "train"])
        .args(args)
        .args(["--threads", "1", "--out", "split"])
        .current_dir(tmp.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Stop the job once it has written a checkpoint, before it ends.
    let checkpoint = tmp.path().join("split/checkpoint.bin");
    let t0 = Instant::now();
    while !checkpoint.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "no checkpoint within 120 s"
        );
        assert!(
            job.try_wait().unwrap().is_none(),
            "the run ended before it could be stopped"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    job.kill().unwrap();
    job.wait().unwrap();
    std::thread::sleep(Duration::from_secs(1));
    let resumed = mpirun()
        .args([
            "-np",
            "2",
            TRAINER,
            "train",
            "--resume",
            "split",
            "--threads",
            "1",
        ])
        .current_dir(tmp.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let resumed = wait_within(resumed, Duration::from_secs(900));
    let err = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{err}");
    assert!(err.contains("resuming"), "{err}");
    same_run(&tmp.path().join("one"), &tmp.path().join("split"));
}

#[test]
fn a_training_run_refuses_mismatched_ranks_on_every_rank() {
    let _serial = one_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| {
        let child = mpirun()
            .args(args)
            .current_dir(tmp.path())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let out = wait_within(child, Duration::from_secs(60));
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    // Another seed on rank 1: both ranks refuse.
    let err = run(&[
        "-np", "1", TRAINER, "train", "--steps", "20000", "--out", "a", ":", "-np", "1", TRAINER,
        "train", "--steps", "20000", "--seed", "2", "--out", "a",
    ]);
    for rank in 0..2 {
        assert!(
            err.contains(&format!(
                "rank {rank}: the ranks were not given the same run"
            )),
            "{err}"
        );
    }
    assert!(!tmp.path().join("a").exists(), "a was written");
}
