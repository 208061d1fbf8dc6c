//! Bad input to the trainer, case by case (docs/reliability.md's table): each test first
//! reproduces what used to go wrong, then checks the refusal names the problem, and that
//! nothing was written where a check failed.
//!
//! F1 non-numbers in any section, F2 `student_from` in a file, F3 counts without a bound,
//! F4 thread counts, F5 two writers on one run folder, F6 unbounded reads, F7 a damaged
//! `metrics.csv`, F8 messages and leftover temporary files.
use std::fs;
use std::path::Path;
use std::process::{Child, Output};
use std::time::{Duration, Instant};

use hgr_trainer::algo::flat::FlatTrainer;
use hgr_trainer::config::RunConfig;
use hgr_trainer::run::{self, Algorithm, RunDir};

use crate::util::{spawn_trainer as spawn, stderr, trainer};

/// `train --config c.toml ARGS --out run` with `config` as c.toml must fail with every one of
/// `needles` in its message and leave no run folder, twice (a rerun meets the same check,
/// not an "already holds a run").
fn refused_config(config: &str, args: &[&str], needles: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("c.toml"), config).unwrap();
    let all = [&["train", "--config", "c.toml"], args, &["--out", "run"]].concat();
    for _ in 0..2 {
        let start = Instant::now();
        let out = trainer(tmp.path(), &all);
        let err = stderr(&out);
        assert!(!out.status.success(), "{config:?} {args:?} was accepted");
        for n in needles {
            assert!(err.contains(n), "{config:?}: {n:?} not in:\n{err}");
        }
        assert!(
            !tmp.path().join("run").exists(),
            "{config:?} made the folder"
        );
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "{config:?} was slow"
        );
    }
}

#[test]
fn f1_non_numbers_in_any_section_are_refused_by_key_before_the_folder() {
    // Each was written to config.json as `null` (or, for the radius, read as "no radius"),
    // so the run trained and then could not resume.
    for (text, key) in [
        ("[hrac]\nquantile = nan\n", "hrac.quantile"),
        ("[snn4hrl]\nproxy = nan\n", "snn4hrl.proxy"),
        ("[hrac]\nradius = nan\n", "hrac.radius"),
        ("[hgr.student_ppo]\nlr = nan\n", "hgr.student_ppo.lr"),
        ("[flat.ppo]\nlr = inf\n", "flat.ppo.lr"),
    ] {
        refused_config(text, &["--task", "1", "--size", "7"], &[key]);
    }
}

#[test]
fn f2_a_student_from_in_the_file_is_checked_before_the_folder() {
    refused_config(
        "student_from = \"/nonexistent\"\n[hgr]\npretrain_steps = 0\n",
        &[],
        &["student_from /nonexistent: no run checkpoint there"],
    );
    // A folder that is a run of the wrong kind: its checkpoint does not hold a student.
    let tmp = tempfile::tempdir().unwrap();
    fs::create_dir(tmp.path().join("src")).unwrap();
    fs::write(tmp.path().join("src").join(RunDir::CHECKPOINT), b"junk").unwrap();
    let text = format!(
        "student_from = \"{}\"\n[hgr]\npretrain_steps = 0\n",
        tmp.path().join("src").display()
    );
    refused_config(&text, &[], &["student_from", "checkpoint"]);
}

#[test]
fn f3_huge_counts_are_refused_with_their_bound_before_the_folder() {
    // Each aborted (a 524 GB allocation, a capacity overflow) after the folder existed, or
    // hung without logging an epoch.
    for (text, json, needle) in [
        (
            "[hgr]\nnum_envs = 100000000\n",
            false,
            "hgr.num_envs 100000000: at most 4096",
        ),
        (
            "algo = \"flat\"\n[flat]\nnum_envs = 100000000\n",
            false,
            "flat.num_envs 100000000: at most 4096",
        ),
        (
            "[hgr.teacher_ppo]\nminibatches = 5000\n",
            false,
            "hgr.teacher_ppo.minibatches 5000: at most 256",
        ),
        (
            r#"{"hgr": {"num_envs": 18446744073709551615}}"#,
            true,
            "hgr.num_envs 18446744073709551615: at most 4096",
        ),
        (
            "total_steps = 9000000000000000\n",
            false,
            "total_steps 9000000000000000: at most 1000000000000",
        ),
    ] {
        let tmp = tempfile::tempdir().unwrap();
        let name = if json { "c.json" } else { "c.toml" };
        fs::write(tmp.path().join(name), text).unwrap();
        let out = trainer(tmp.path(), &["train", "--config", name, "--out", "run"]);
        assert!(!out.status.success(), "{text}");
        assert!(stderr(&out).contains(needle), "{text}: {}", stderr(&out));
        assert!(!tmp.path().join("run").exists(), "{text} made the folder");
    }
}

#[test]
fn f4_thread_and_job_counts_are_bounded() {
    let tmp = tempfile::tempdir().unwrap();
    for (args, needle) in [
        (
            &["train", "--threads", "18446744073709551615", "--out", "run"][..],
            "--threads 18446744073709551615: at most 256",
        ),
        (
            &["train", "--threads", "257", "--out", "run"][..],
            "--threads 257: at most 256",
        ),
        (
            &["experiment", "table1", "--jobs", "100000", "--out", "run"][..],
            "--jobs 100000: at most 256",
        ),
        (
            &[
                "experiment",
                "table1",
                "--jobs",
                "16",
                "--threads",
                "17",
                "--out",
                "run",
            ][..],
            "at most 256 threads in all",
        ),
    ] {
        let out = trainer(tmp.path(), args);
        assert!(!out.status.success(), "{args:?}");
        assert!(stderr(&out).contains(needle), "{args:?}: {}", stderr(&out));
        assert!(!tmp.path().join("run").exists());
    }
}

/// A flat run on Task 1 7×7 of `steps` steps, 16 × 64 a epoch, a checkpoint every 5.
fn flat_config(steps: u64) -> String {
    format!(
        "algo = \"flat\"\ntotal_steps = {steps}\ncheckpoint_every = 5\n[env]\ntask = 1\n\
         width = 7\nheight = 7\n[flat]\nnum_envs = 16\nn_steps = 64\n"
    )
}

/// Waits until `path` exists (the run has got that far).
fn wait_for(path: &Path, child: &mut Child) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while !path.exists() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before {} appeared",
            path.display()
        );
        assert!(
            Instant::now() < deadline,
            "{} did not appear",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn f5_two_trainers_started_at_once_on_one_folder_leave_one_consistent_run() {
    // Both used to pass the "holds a run" check and share config.json.tmp: the survivor
    // trained one seed under the other's config.
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("c.toml"), flat_config(20_480)).unwrap();
    for trial in 0..5 {
        let out = format!("d{trial}");
        let args = |seed: &'static str| {
            [
                "train",
                "--config",
                "c.toml",
                "--seed",
                seed,
                "--threads",
                "1",
                "--out",
            ]
            .into_iter()
            .map(str::to_owned)
            .chain([out.clone()])
            .collect::<Vec<_>>()
        };
        let (a, b) = (args("5"), args("6"));
        let (a, b): (Vec<&str>, Vec<&str>) = (
            a.iter().map(String::as_str).collect(),
            b.iter().map(String::as_str).collect(),
        );
        let children = [spawn(tmp.path(), &a), spawn(tmp.path(), &b)];
        let outs: Vec<Output> = children
            .into_iter()
            .map(|c| c.wait_with_output().unwrap())
            .collect();
        let won: Vec<&Output> = outs.iter().filter(|o| o.status.success()).collect();
        assert_eq!(
            won.len(),
            1,
            "trial {trial}: {} trainers trained",
            won.len()
        );
        let lost = outs.iter().find(|o| !o.status.success()).unwrap();
        let err = stderr(lost);
        assert!(
            err.contains("is in use: process") || err.contains("already holds a run"),
            "trial {trial}: {err}"
        );
        // The folder is one run: its config's seed is the checkpoint's, so it resumes.
        let dir = tmp.path().join(&out);
        let cfg =
            RunConfig::parse(&fs::read_to_string(dir.join(RunDir::CONFIG)).unwrap(), true).unwrap();
        let ck = fs::read(dir.join(RunDir::CHECKPOINT)).unwrap();
        FlatTrainer::restore(cfg.flat_config().unwrap(), &ck)
            .unwrap_or_else(|e| panic!("trial {trial}: {e}"));
        let again = trainer(tmp.path(), &["train", "--resume", &out]);
        assert!(again.status.success(), "trial {trial}: {}", stderr(&again));
    }
}

#[test]
fn f5_a_resume_of_a_running_run_is_refused_naming_its_process_and_a_killed_ones_lock_is_free() {
    // Both used to run to the end, the resumer's metrics.csv rewrite sending the other's
    // rows to a deleted file.
    let tmp = tempfile::tempdir().unwrap();
    fs::write(tmp.path().join("c.toml"), flat_config(122_880)).unwrap();
    let mut child = spawn(
        tmp.path(),
        &[
            "train",
            "--config",
            "c.toml",
            "--threads",
            "1",
            "--out",
            "d",
        ],
    );
    let dir = tmp.path().join("d");
    wait_for(&dir.join(RunDir::CHECKPOINT), &mut child);
    for args in [
        &["train", "--resume", "d"][..],
        &["train", "--config", "c.toml", "--out", "d"][..],
    ] {
        let out = trainer(tmp.path(), args);
        assert!(
            !out.status.success(),
            "{args:?} was accepted beside a running trainer"
        );
        let err = stderr(&out);
        assert!(
            err.contains(&format!("is in use: process {} is writing", child.id())),
            "{args:?}: {err}"
        );
    }
    assert!(child.try_wait().unwrap().is_none(), "the trainer stopped");
    child.kill().unwrap(); // SIGKILL: the lock file stays, the lock goes with the process.
    child.wait().unwrap();
    assert!(dir.join(RunDir::LOCK).exists());
    let out = trainer(tmp.path(), &["train", "--resume", "d", "--threads", "1"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stderr(&out).contains("resuming"), "{}", stderr(&out));
}

#[test]
fn f5_a_run_folder_has_one_writer_in_process_too() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("d");
    let first = RunDir::create(&root).unwrap();
    first.write_config(&RunConfig::default().to_json()).unwrap();
    let pid = std::process::id();
    for e in [
        RunDir::create(&root).unwrap_err(),
        RunDir::resume(&root).unwrap_err(),
    ] {
        assert!(
            format!("{e:#}").contains(&format!("is in use: process {pid}")),
            "{e:#}"
        );
    }
    // Readers need no lock.
    RunDir::open(&root).unwrap().read_config().unwrap();
    let clone = first.clone();
    drop(first);
    assert!(RunDir::resume(&root).is_err(), "a clone holds the lock");
    drop(clone);
    RunDir::resume(&root).unwrap();
}

#[test]
fn f6_configs_checkpoints_and_metrics_are_read_with_a_cap() {
    let tmp = tempfile::tempdir().unwrap();
    // A config from /dev/zero used to be read forever; a 2 GiB one whole.
    let start = Instant::now();
    let out = trainer(
        tmp.path(),
        &["train", "--config", "/dev/zero", "--out", "run"],
    );
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("more than the 1048576-byte cap for a config"),
        "{}",
        stderr(&out)
    );
    let big = tmp.path().join("big.toml");
    fs::File::create(&big).unwrap().set_len(2 << 30).unwrap();
    let out = trainer(
        tmp.path(),
        &["train", "--config", "big.toml", "--out", "run"],
    );
    assert!(
        stderr(&out).contains("2147483648 bytes is more than the 1048576-byte cap for a config"),
        "{}",
        stderr(&out)
    );
    assert!(!tmp.path().join("run").exists());
    assert!(start.elapsed() < Duration::from_secs(10));

    // A run folder whose checkpoint or metrics.csv is huge: refused by size, unread.
    for (name, cap, what) in [
        (
            RunDir::CHECKPOINT,
            run::MAX_CHECKPOINT_BYTES,
            "a checkpoint",
        ),
        (RunDir::METRICS, run::MAX_METRICS_BYTES, "a metrics.csv"),
        (RunDir::CONFIG, run::MAX_CONFIG_BYTES, "a config"),
    ] {
        let d = tmp.path().join(format!("run-{name}"));
        fs::create_dir(&d).unwrap();
        let cfg = RunConfig::parse(&flat_config(10_240), false).unwrap();
        fs::write(d.join(RunDir::CONFIG), cfg.to_json()).unwrap();
        fs::File::create(d.join(name))
            .unwrap()
            .set_len(cap + 1)
            .unwrap();
        let out = trainer(tmp.path(), &["train", "--resume", d.to_str().unwrap()]);
        assert!(!out.status.success(), "{name}");
        let want = format!(
            "{} bytes is more than the {cap}-byte cap for {what}",
            cap + 1
        );
        assert!(stderr(&out).contains(&want), "{name}: {}", stderr(&out));
    }
}

/// A finished flat run of 40 epochs in `dir/name` (a checkpoint every 5).
fn finished_run(dir: &Path, name: &str) -> std::path::PathBuf {
    fs::write(dir.join("c.toml"), flat_config(40_960)).unwrap();
    let out = trainer(dir, &["train", "--config", "c.toml", "--out", name]);
    assert!(out.status.success(), "{}", stderr(&out));
    dir.join(name)
}

#[test]
fn f7_a_row_written_onto_a_torn_one_is_an_error_naming_its_line() {
    let tmp = tempfile::tempdir().unwrap();
    let d = finished_run(tmp.path(), "d");
    let csv_path = d.join(RunDir::METRICS);
    let csv = fs::read_to_string(&csv_path).unwrap();
    let header_fields = csv.lines().next().unwrap().split(',').count();
    // Row 3 (line 4) cut in the middle of a value, and row 4 appended to it: the next row
    // after a truncation while training.
    let lines: Vec<&str> = csv.lines().collect();
    let torn = &lines[3][..lines[3].len() - 3];
    let mut damaged: Vec<String> = lines[..3].iter().map(|l| l.to_string()).collect();
    damaged.push(format!("{torn}{}", lines[4]));
    damaged.extend(lines[5..].iter().map(|l| l.to_string()));
    fs::write(&csv_path, damaged.join("\n") + "\n").unwrap();
    let fields = damaged[3].split(',').count();
    assert!(fields > header_fields);
    let out = trainer(tmp.path(), &["train", "--resume", "d"]);
    assert!(
        !out.status.success(),
        "resume accepted a {fields}-field row"
    );
    let want = format!("line 4: {fields} fields under a header of {header_fields}");
    assert!(stderr(&out).contains(&want), "{}", stderr(&out));

    // A value that is not a number, named by its column.
    let mut bad: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    let mut row: Vec<&str> = lines[2].split(',').collect();
    row[1] = "x1";
    bad[2] = row.join(",");
    fs::write(&csv_path, bad.join("\n") + "\n").unwrap();
    let col = lines[0].split(',').nth(1).unwrap();
    let out = trainer(tmp.path(), &["train", "--resume", "d"]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains(&format!("line 3: {col} = `x1` is not a number")),
        "{}",
        stderr(&out)
    );

    // A torn last row, as a kill leaves it, is cut back and the run resumes.
    let mut torn_end = csv.clone();
    torn_end.push_str("40960,0.1,0.");
    fs::write(&csv_path, torn_end).unwrap();
    let out = trainer(tmp.path(), &["train", "--resume", "d"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(fs::read_to_string(&csv_path).unwrap(), csv);
}

#[test]
fn f8_another_runs_checkpoint_names_the_fields_that_differ() {
    let tmp = tempfile::tempdir().unwrap();
    let d = finished_run(tmp.path(), "d");
    let ck = fs::read(d.join(RunDir::CHECKPOINT)).unwrap();
    let mut cfg = RunConfig::parse(&flat_config(40_960), false).unwrap();
    cfg.flat.num_envs = 8;
    cfg.flat.ppo.lr *= 2.0;
    let e = FlatTrainer::restore(cfg.flat_config().unwrap(), &ck).unwrap_err();
    assert!(e.starts_with("checkpoint belongs to another run: "), "{e}");
    assert!(
        e.contains("num_envs is 16 there, 8 in the run's config"),
        "{e}"
    );
    assert!(e.contains("lr is "), "{e}");
    assert!(e.len() < 300, "{} bytes: {e}", e.len());
    // The restored trainer itself is fine with its own config.
    let own = RunConfig::parse(&flat_config(40_960), false).unwrap();
    let t = FlatTrainer::restore(own.flat_config().unwrap(), &ck).unwrap();
    assert_eq!(Algorithm::global_step(&t), 40_960);
}

#[test]
fn f8_a_failed_atomic_write_leaves_no_temporary_file_and_a_resume_clears_stale_ones() {
    let tmp = tempfile::tempdir().unwrap();
    // The rename fails: the target is a folder that is not empty.
    let target = tmp.path().join("x");
    fs::create_dir(&target).unwrap();
    fs::write(target.join("inside"), "").unwrap();
    assert!(run::write_atomic(&target, b"new").is_err());
    assert!(
        !tmp.path().join("x.tmp").exists(),
        "the temporary file stayed"
    );

    // A killed write's temporary files go when the run resumes (they could keep a full
    // disk full); the run's own files stay.
    let d = finished_run(tmp.path(), "d");
    for stale in ["checkpoint.bin.tmp", "metrics.csv.tmp", "config.json.tmp"] {
        fs::write(d.join(stale), vec![0u8; 4096]).unwrap();
    }
    let dir = RunDir::resume(&d).unwrap();
    for stale in ["checkpoint.bin.tmp", "metrics.csv.tmp", "config.json.tmp"] {
        assert!(!d.join(stale).exists(), "{stale} stayed");
    }
    assert!(dir.read_checkpoint().unwrap().is_some());
}
