//! The `hgr-run` binary on the committed fixture blobs: `eval` prints the figure
//! `hgr_runtime::maze::evaluate` computes in-process, lists the failed seeds on request,
//! accepts another task than the trained one, and refuses a wrong size, a non-MazeBase
//! blob, a bad file or an out-of-range argument with one line on stderr and a non-zero
//! exit. Blob files are read with a size cap: a huge file, `/dev/zero` and an endless pipe
//! are refused at the cap. Loading a blob allocates nothing. (The crate's module graph is
//! checked for import circles by `hgr-tests`.)
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use hgr_runtime::Maze9Agent;

/// The system allocator, counting the allocations each thread makes while its count is on.
struct Counting;

thread_local! {
    /// `Some(n)`: this thread counts, `n` allocations so far.
    static ALLOCATIONS: std::cell::Cell<Option<usize>> = const { std::cell::Cell::new(None) };
}

// SAFETY: every call goes straight to `System`; the count is a thread-local `Cell` of a
// `Copy` value with a const initialiser, which never allocates.
unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get().map(|n| n + 1)));
        // SAFETY: the caller's contract is `System`'s.
        unsafe { std::alloc::System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        // SAFETY: the caller's contract is `System`'s.
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Runs `f`, returning how many allocations it made on this thread.
fn allocations(f: impl FnOnce()) -> usize {
    ALLOCATIONS.with(|c| c.set(Some(0)));
    f();
    ALLOCATIONS.with(|c| c.take()).unwrap_or(0)
}

fn fixture(case: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../fixtures")
        .join(case)
        .join("agent.hgrb")
}

/// The random 9×9 Task 1 fixture: its path, and the agent loaded in-process.
fn random_maze9() -> (PathBuf, Box<Maze9Agent>) {
    let blob = fixture("maze9-task1-random");
    let mut agent = Maze9Agent::boxed();
    agent.load(&std::fs::read(&blob).unwrap()).unwrap();
    (blob, agent)
}

fn hgr_run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hgr-run"))
        .args(args)
        .output()
        .expect("run the hgr-run binary")
}

/// Runs `args` expecting failure with exactly one stderr line that contains every needle.
fn refused(args: &[&str], needles: &[&str]) {
    let out = hgr_run(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} was accepted");
    assert_eq!(err.lines().count(), 1, "{args:?}: not one line:\n{err}");
    assert!(out.stdout.is_empty(), "{args:?} printed a result");
    for n in needles {
        assert!(err.contains(n), "{args:?}: {n:?} not in {err:?}");
    }
}

#[test]
fn eval_prints_the_success_rate_of_the_runtime_evaluation() {
    let (blob, agent) = random_maze9();
    let path = blob.to_str().unwrap();
    for task in ["1", "3"] {
        let out = hgr_run(&[
            "eval",
            path,
            "--task",
            task,
            "--size",
            "9",
            "--episodes",
            "300",
            "--seed-offset",
            "5",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let expected = hgr_runtime::maze::evaluate(
            &*agent,
            Some(task.parse().unwrap()),
            hgr_runtime::maze::Decoding::Effective,
            5..305,
        )
        .unwrap();
        assert_eq!(expected.episodes, 300);
        let stdout = String::from_utf8(out.stdout).unwrap();
        let line = format!(
            "success_rate {:.4} ({} of 300)",
            expected.success_rate(),
            expected.successes
        );
        assert!(stdout.contains(&line), "{line:?} not in:\n{stdout}");
        assert!(stdout.contains(&format!(
            "task {task}, 300 episodes (effective decoding) on seeds 5..305"
        )));
        assert!(stdout.contains(&format!("mean_reward {:.4}", expected.mean_reward())));
        if task == "1" {
            // The trained task: the random fixture solves some layouts, so the count is a
            // real figure, not a constant zero.
            assert!(expected.successes > 0);
        }
    }
}

#[test]
fn eval_refuses_bad_input_with_one_line() {
    let maze7 = fixture("maze7-task3-random");
    let maze7 = maze7.to_str().unwrap();
    let ant = fixture("antgather-random");
    let ant = ant.to_str().unwrap();
    let eval = |blob: &str, rest: &[&str]| -> Vec<String> {
        ["eval", blob]
            .iter()
            .chain(rest)
            .map(|s| (*s).to_owned())
            .collect()
    };
    let cases: &[(Vec<String>, &[&str])] = &[
        (
            eval(maze7, &["--task", "3", "--size", "9"]),
            &["--size 9", "7x7"],
        ),
        (eval(ant, &["--task", "3", "--size", "9"]), &["AntGather"]),
        (
            eval("no-such.blob", &["--task", "3", "--size", "9"]),
            &["no-such.blob"],
        ),
        (
            eval(env!("CARGO_MANIFEST_DIR"), &["--task", "3", "--size", "9"]),
            &["could not read"],
        ),
        (
            eval(maze7, &["--task", "4", "--size", "7"]),
            &["--task", "4"],
        ),
        (
            eval(maze7, &["--task", "3", "--size", "13"]),
            &["--size", "13"],
        ),
        (eval(maze7, &["--task", "3"]), &["--size"]),
        (
            eval(maze7, &["--task", "3", "--size", "7", "--episodes", "0"]),
            &["--episodes"],
        ),
        (
            eval(
                maze7,
                &[
                    "--task",
                    "3",
                    "--size",
                    "7",
                    "--seed-offset",
                    "9223372036854775800",
                    "--episodes",
                    "10",
                ],
            ),
            &["--seed-offset", "2^63"],
        ),
    ];
    let mut cases = cases.to_vec();
    cases.push((
        eval(
            maze7,
            &["--task", "3", "--size", "7", "--decoding", "sideways"],
        ),
        &["--decoding", "sideways"],
    ));
    for (args, needles) in &cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&args, needles);
    }
    // A file that is not a blob.
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml");
    refused(
        &eval(manifest.to_str().unwrap(), &["--task", "3", "--size", "7"])
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
        &["could not load", "HGRB"],
    );
}

#[test]
fn eval_lists_the_failed_seeds_it_is_asked_for() {
    // The random fixture completes some Task 1 layouts and fails others: the listed seeds
    // are the first failures of the runtime's own rollouts, and the count is all of them.
    let (blob, agent) = random_maze9();
    let path = blob.to_str().unwrap();
    let decoding = hgr_runtime::maze::Decoding::Effective;
    let failed: Vec<u64> = (5..305)
        .filter(|&seed| {
            let ret = hgr_runtime::maze::maze_rollout_decoded(
                &*agent,
                seed,
                Some(1),
                decoding,
                &mut |_| Ok(()),
            )
            .unwrap();
            ret <= 0.0
        })
        .collect();
    assert!(
        failed.len() > 4 && failed.len() < 300,
        "the fixture both completes and fails layouts ({} failures)",
        failed.len()
    );
    let run = |failures: &str| {
        let mut args = vec![
            "eval",
            path,
            "--task",
            "1",
            "--size",
            "9",
            "--episodes",
            "300",
            "--seed-offset",
            "5",
        ];
        if !failures.is_empty() {
            args.extend(["--failures", failures]);
        }
        let out = hgr_run(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let first: Vec<String> = failed.iter().take(4).map(u64::to_string).collect();
    let stdout = run("4");
    let line = format!(
        "failed seeds (first 4 of {}): {}",
        failed.len(),
        first.join(" ")
    );
    assert!(stdout.contains(&line), "{line:?} not in:\n{stdout}");
    // The blob's task, so the hint replays the first of them as eval played it.
    let hint = format!(
        "watch one: hgr-run replay {path} --seed {} --decoding effective --frames",
        failed[0]
    );
    assert!(stdout.contains(&hint), "{hint:?} not in:\n{stdout}");
    // Asking for more than there are lists them all.
    let all: Vec<String> = failed.iter().map(u64::to_string).collect();
    assert!(stdout_has(
        &run("1000"),
        &format!(
            "failed seeds (first {n} of {n}): {}",
            all.join(" "),
            n = failed.len()
        )
    ));
    // Without the option, no list.
    assert!(!run("").contains("failed seeds"));
}

fn stdout_has(stdout: &str, line: &str) -> bool {
    stdout.lines().any(|l| l == line)
}

/// An empty scratch folder for one test, under Cargo's temporary folder for this target.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The cap as the refusal states it.
fn cap_needle() -> String {
    format!("{}-byte cap for an agent blob", hgr_runtime::MAX_BLOB_BYTES)
}

#[test]
fn a_blob_file_over_the_cap_is_refused_without_reading_it() {
    let dir = scratch("oversized");
    // Sparse files: no disk space, and reading one would take seconds and 2 GiB of memory.
    let big = dir.join("big");
    std::fs::File::create(&big)
        .unwrap()
        .set_len(2 << 30)
        .unwrap();
    let big = big.to_str().unwrap();
    let start = Instant::now();
    refused(
        &["replay", big, "--seed", "1"],
        &[&format!(
            "{big}: 2147483648 bytes is more than the {}",
            cap_needle()
        )],
    );
    refused(
        &["eval", big, "--task", "1", "--size", "9"],
        &[big, "2147483648 bytes", &cap_needle()],
    );
    assert!(
        start.elapsed() < Duration::from_secs(5),
        "refusing took {:?}",
        start.elapsed()
    );
    let cap = hgr_runtime::MAX_BLOB_BYTES as u64;
    // The cap itself is allowed (the zeros are then not a blob); one byte more is not.
    let at_cap = dir.join("at-cap");
    std::fs::File::create(&at_cap)
        .unwrap()
        .set_len(cap)
        .unwrap();
    refused(
        &["replay", at_cap.to_str().unwrap()],
        &["could not load", "HGRB"],
    );
    let over = dir.join("over-cap");
    std::fs::File::create(&over)
        .unwrap()
        .set_len(cap + 1)
        .unwrap();
    refused(
        &["replay", over.to_str().unwrap()],
        &[&format!(
            "{} bytes is more than the {}",
            cap + 1,
            cap_needle()
        )],
    );
}

#[cfg(unix)]
#[test]
fn dev_zero_is_read_only_up_to_the_cap() {
    // Under a 2 GiB address-space limit, so that a reader without a cap fails on its own
    // instead of taking the machine's memory.
    let out = Command::new("sh")
        .args([
            "-c",
            "ulimit -v 2097152 && exec \"$0\" replay /dev/zero --seed 1",
            env!("CARGO_BIN_EXE_hgr-run"),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert_eq!(err.lines().count(), 1, "not one line:\n{err}");
    assert!(
        err.contains(&format!("/dev/zero: more than the {}", cap_needle())),
        "{err:?}"
    );
}

#[cfg(unix)]
#[test]
fn a_pipe_is_read_only_up_to_the_cap() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_hgr-run"))
        .args(["replay", "/dev/stdin"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    // 8 MiB of zeros; the writes fail with a broken pipe once hgr-run stops reading.
    let writer = std::thread::spawn(move || {
        let chunk = vec![0u8; 1 << 16];
        let mut written = 0usize;
        for _ in 0..128 {
            if stdin.write_all(&chunk).is_err() {
                break;
            }
            written += chunk.len();
        }
        written
    });
    let out = child.wait_with_output().unwrap();
    let written = writer.join().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains(&format!("/dev/stdin: more than the {}", cap_needle())),
        "{err:?}"
    );
    assert!(written < 8 << 20, "hgr-run read all {written} bytes");
}

#[test]
fn a_fixture_blob_still_replays_its_golden_trace() {
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/maze7-task3-random");
    let out = hgr_run(&[
        "replay",
        case.join("agent.hgrb").to_str().unwrap(),
        "--seed",
        "1",
        "--trace",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let golden = std::fs::read_to_string(case.join("seed-1.trace")).unwrap();
    assert_eq!(String::from_utf8(out.stdout).unwrap(), golden);
}

#[test]
fn an_inference_error_is_printed_once() {
    // Finite but huge teacher weights: the blob loads, and the teacher's mean overflows to
    // infinity on the first step, which the inference core refuses.
    let mut agent = hgr_runtime::Maze7Agent::boxed();
    agent
        .load(&std::fs::read(fixture("maze7-task3-random")).unwrap())
        .unwrap();
    let mut teacher = agent.teacher().clone();
    teacher.l1.as_mut_slice().fill(1e30);
    teacher.l2.as_mut_slice().fill(1e30);
    teacher.mean.as_mut_slice().fill(1e30);
    let blob = hgr_runtime::encode::to_vec(
        agent.spec().unwrap(),
        agent.phi(),
        agent.student(),
        &teacher,
    )
    .unwrap();
    let path = scratch("inference").join("overflow.hgrb");
    std::fs::write(&path, blob).unwrap();
    let path = path.to_str().unwrap();
    let cause = "teacher mean contains a NaN or infinite value";
    for args in [
        &["replay", path, "--seed", "1"][..],
        &[
            "eval",
            path,
            "--task",
            "3",
            "--size",
            "7",
            "--episodes",
            "2",
        ],
    ] {
        let out = hgr_run(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} was accepted");
        assert_eq!(err.lines().count(), 1, "{args:?}: not one line:\n{err}");
        assert!(err.contains("inference failed"), "{err:?}");
        assert_eq!(err.matches(cause).count(), 1, "{args:?}: {err:?}");
    }
}

#[test]
fn loading_a_blob_allocates_nothing() {
    // The count sees an allocation made while it is on.
    assert_eq!(allocations(|| drop(std::hint::black_box(vec![0u8; 16]))), 1);
    let blob = std::fs::read(fixture("maze9-task1-random")).unwrap();
    let mut agent = Maze9Agent::boxed();
    assert_eq!(allocations(|| assert!(agent.load(&blob).is_ok())), 0);
    assert_eq!(
        allocations(|| assert!(hgr_runtime::inspect(&blob).is_ok())),
        0
    );
    // A refused blob neither.
    let mut bad = blob.clone();
    bad[4] = 0x81;
    bad.insert(5, 0);
    assert_eq!(allocations(|| assert!(agent.load(&bad).is_err())), 0);
}

#[test]
fn replay_tells_the_episode_in_words_and_agrees_with_eval() {
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/maze9-task3-hgr");
    let blob = case.join("agent.hgrb");
    let blob = blob.to_str().unwrap();
    for seed in 1_000_000u64..1_000_004 {
        let s = seed.to_string();
        let out = hgr_run(&["replay", blob, "--seed", &s]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert!(
            lines[0].starts_with(&format!("maze 9x9, task 3 (pick the key, open the door, reach the goal behind it), seed {seed}")),
            "{text}"
        );
        assert_eq!(lines[1], "-- teacher: new subgoal before step 1", "{text}");
        let steps = lines.iter().filter(|l| l.starts_with("step ")).count();
        assert!(
            lines
                .iter()
                .filter(|l| l.starts_with("step "))
                .all(|l| l.contains("  reward "))
        );
        let last = *lines.last().unwrap();
        // The words agree with the runtime's evaluation of the same seed.
        let eval = hgr_run(&[
            "eval",
            blob,
            "--task",
            "3",
            "--size",
            "9",
            "--episodes",
            "1",
            "--seed-offset",
            &s,
        ]);
        let eval = String::from_utf8(eval.stdout).unwrap();
        if last.starts_with("solved") {
            assert_eq!(last, format!("solved in {steps} steps"));
            assert!(eval.contains("success_rate 1.0000"), "{eval}");
        } else {
            assert!(last.starts_with("failed: "), "{text}");
            assert!(eval.contains("success_rate 0.0000"), "{eval}");
        }
    }
    // The random-init fixture fails, and says where.
    let random =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/maze7-task3-random/agent.hgrb");
    let out = hgr_run(&["replay", random.to_str().unwrap(), "--seed", "1"]);
    let text = String::from_utf8(out.stdout).unwrap();
    let last = text.lines().last().unwrap();
    assert!(last.starts_with("failed: never picked the key ("), "{text}");
}
