//! `cargo xtask`: hgr's one task runner.
//!
//! - `setup`: everything a fresh machine needs (rustup targets, system packages, the MuJoCo
//!   shared library).
//! - `ci`: `setup`, then formatting, clippy, every test, and the no_std builds for the
//!   embedded targets: exactly what `.ci/run` runs.
//! - `bench`: the benchmarks, summarised into `target/bench/summary.json`.
//! - `demo`: the README's main job: train HGR on MazeBase Task 3 9×9, replay the exported
//!   blob with `hgr-run` and evaluate it on unseen seeds.
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

mod fuzz;
mod web;

/// The targets `hgr-core` and `hgr-runtime` must build for with no default features.
const EMBEDDED_TARGETS: [&str; 2] = ["thumbv7em-none-eabihf", "wasm32-unknown-unknown"];
/// The no_std crates.
const NO_STD_PACKAGES: [&str; 2] = ["hgr-core", "hgr-runtime"];

const USAGE: &str = "\
usage: cargo xtask <command>

commands:
  setup   install what a fresh machine needs (rustup targets, system packages, MuJoCo)
  ci      setup, then fmt check, clippy -D warnings, embedded builds, 60 s of fuzzing, all tests
  bench   run the benchmarks and write target/bench/summary.json
  demo    train HGR on MazeBase task 3 9x9 (50 M steps; --quick: 3 M) into target/demo/,
          replay the blob on an unseen maze, evaluate it on 1000 unseen mazes
  golden  regenerate fixtures/ (random-init blobs, golden traces, harness case index)
  cross   replay the golden traces on wasm32 (node) and thumbv7em (qemu-system-arm)
  fuzz    libFuzzer (stable) on a fuzz target: [--seconds N] [--target load]; docs/fuzzing.md
  web     build the MazeBase page into target/web/; --serve [--port N] serves it on
          localhost, --check tests it in headless Chromium (docs/web.md)";

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("setup") => setup(),
        Some("ci") => ci(),
        Some("bench") => bench(&args[1..]),
        Some("demo") => demo(&args[1..]),
        Some("golden") => golden(),
        Some("cross") => cross_targets(),
        Some("fuzz") => fuzz::fuzz(&args[1..]),
        Some("web") => web::web(&args[1..]),
        Some("-h" | "--help" | "help") | None => {
            println!("{USAGE}");
            Ok(())
        }
        Some(other) => bail!("unknown command `{other}`\n\n{USAGE}"),
    }
}

/// The workspace root (the parent of this crate's folder).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives one level below the workspace root")
        .to_path_buf()
}

/// Cargo's target folder: `CARGO_TARGET_DIR` if set, else `target/` in the workspace root.
fn target_dir() -> PathBuf {
    match std::env::var_os("CARGO_TARGET_DIR") {
        Some(dir) => root().join(dir),
        None => root().join("target"),
    }
}

/// Runs a command in the workspace root, echoing it, and fails with its exit status.
fn run(program: &str, args: &[&str]) -> Result<()> {
    run_with(program, args, &[])
}

/// [`run`] with extra environment variables.
fn run_with(program: &str, args: &[&str], env: &[(&str, &str)]) -> Result<()> {
    eprintln!("$ {program} {}", args.join(" "));
    let status = Command::new(program)
        .args(args)
        .envs(env.iter().copied())
        .current_dir(root())
        .status()
        .with_context(|| format!("could not start `{program}`"))?;
    if !status.success() {
        bail!("`{program} {}` failed with {status}", args.join(" "));
    }
    Ok(())
}

/// Runs a command and returns its standard output.
fn output(program: &str, args: &[&str]) -> Result<String> {
    let out = Command::new(program)
        .args(args)
        .current_dir(root())
        .output()
        .with_context(|| format!("could not start `{program}`"))?;
    if !out.status.success() {
        bail!(
            "`{program} {}` failed with {}: {}",
            args.join(" "),
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

fn setup() -> Result<()> {
    let installed = output("rustup", &["target", "list", "--installed"])?;
    for target in EMBEDDED_TARGETS {
        if installed.lines().any(|l| l.trim() == target) {
            eprintln!("rustup target {target}: installed");
        } else {
            run("rustup", &["target", "add", target])?;
        }
    }
    setup_system_packages()?;
    setup_mujoco()?;
    Ok(())
}

/// The MuJoCo release `mujoco-rs` 7.0.0 binds.
const MUJOCO_VERSION: &str = "3.17.0";

/// Where the MuJoCo shared library lives: `target/mujoco/lib` in the workspace root, whatever
/// `CARGO_TARGET_DIR` says, because `.cargo/config.toml` points `HGR_MUJOCO_LIB_DIR` at this
/// fixed folder (the trainer's build script adds it to the link search path; mujoco-rs links
/// the stand-in `trainer/mujoco-link/libmujoco.so`, which names `libmujoco.so.3.17.0`) and
/// the trainer's binaries carry it as their rpath.
fn mujoco_lib_dir() -> PathBuf {
    root().join("target").join("mujoco").join("lib")
}

/// Puts `libmujoco.so.3.17.0` (and the `libmujoco.so` link `mujoco-rs` links against) into
/// [`mujoco_lib_dir`], taken from the `mujoco==3.17.0` Python wheel: pip downloads the wheel
/// for this machine (no install) and the library is unzipped from it. Skipped when present.
fn setup_mujoco() -> Result<()> {
    let dir = mujoco_lib_dir();
    let versioned = dir.join(format!("libmujoco.so.{MUJOCO_VERSION}"));
    let link = dir.join("libmujoco.so");
    if versioned.is_file() && link.is_file() {
        eprintln!("mujoco {MUJOCO_VERSION}: installed in {}", dir.display());
        return Ok(());
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("could not create {}", dir.display()))?;
    if !versioned.is_file() {
        let download = dir.join("wheel");
        if download.exists() {
            std::fs::remove_dir_all(&download)
                .with_context(|| format!("could not clear {}", download.display()))?;
        }
        let download_str = download.to_str().context("target folder is not UTF-8")?;
        let requirement = format!("mujoco=={MUJOCO_VERSION}");
        run(
            "python3",
            &[
                "-m",
                "pip",
                "download",
                "--no-deps",
                "--only-binary=:all:",
                &requirement,
                "-d",
                download_str,
            ],
        )?;
        let wheel = std::fs::read_dir(&download)
            .with_context(|| format!("could not read {}", download.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .find(|p| p.extension().is_some_and(|e| e == "whl"))
            .with_context(|| format!("pip left no wheel in {}", download.display()))?;
        // Written under a temporary name and renamed, so an interrupted set-up never leaves a
        // truncated library that a later run would take as installed.
        let partial = dir.join("libmujoco.so.partial");
        let member = format!("mujoco/libmujoco.so.{MUJOCO_VERSION}");
        let script = "import sys, zipfile\n\
                      data = zipfile.ZipFile(sys.argv[1]).read(sys.argv[2])\n\
                      open(sys.argv[3], 'wb').write(data)\n";
        run(
            "python3",
            &[
                "-c",
                script,
                wheel.to_str().context("wheel path is not UTF-8")?,
                &member,
                partial.to_str().context("target folder is not UTF-8")?,
            ],
        )?;
        std::fs::rename(&partial, &versioned)
            .with_context(|| format!("could not move the library to {}", versioned.display()))?;
        std::fs::remove_dir_all(&download)
            .with_context(|| format!("could not remove {}", download.display()))?;
    }
    if link.symlink_metadata().is_ok() {
        std::fs::remove_file(&link)
            .with_context(|| format!("could not remove the stale {}", link.display()))?;
    }
    std::os::unix::fs::symlink(format!("libmujoco.so.{MUJOCO_VERSION}"), &link)
        .with_context(|| format!("could not link {}", link.display()))?;
    eprintln!("mujoco {MUJOCO_VERSION}: installed in {}", dir.display());
    Ok(())
}

/// Wall-clock time of each step of [`ci`], printed at the end (where CI's time goes).
#[derive(Default)]
struct StepTimes(Vec<(String, std::time::Duration)>);

impl StepTimes {
    fn time<T>(&mut self, name: &str, step: impl FnOnce() -> Result<T>) -> Result<T> {
        let start = std::time::Instant::now();
        let out = step();
        self.0.push((name.to_owned(), start.elapsed()));
        out
    }

    fn summary(&self) -> String {
        let total: f64 = self.0.iter().map(|(_, d)| d.as_secs_f64()).sum();
        let steps: Vec<String> = self
            .0
            .iter()
            .map(|(n, d)| format!("{n} {:.0} s", d.as_secs_f64()))
            .collect();
        format!("ci: {:.0} s in all: {}", total, steps.join(", "))
    }
}

fn ci() -> Result<()> {
    let mut t = StepTimes::default();
    t.time("setup", setup)?;
    t.time("fmt", || run("cargo", &["fmt", "--all", "--", "--check"]))?;
    t.time("clippy", || {
        run(
            "cargo",
            &[
                "clippy",
                "--workspace",
                "--all-targets",
                "--features",
                "hgr-trainer/mpi",
                "--",
                "-D",
                "warnings",
            ],
        )
    })?;
    t.time("embedded builds", || {
        for target in EMBEDDED_TARGETS {
            for package in NO_STD_PACKAGES {
                run(
                    "cargo",
                    &[
                        "build",
                        "--release",
                        "--package",
                        package,
                        "--no-default-features",
                        "--target",
                        target,
                    ],
                )?;
            }
        }
        Ok(())
    })?;
    t.time("cross", cross_targets)?;
    // The web page in headless Chromium (its checks join the test total below).
    let web = t.time("web", || {
        let dir = web::build()?;
        web::check(&dir, None)
    })?;
    // The blob loader under libFuzzer for a bounded time, from the committed seed corpus
    // (docs/fuzzing.md; `cargo xtask fuzz --seconds N` for longer): two processes for 30 s,
    // one per core, the same fuzzing time as one for 60 s.
    t.time("fuzz", || {
        fuzz::fuzz(&["--seconds", "30", "--jobs", "2"].map(String::from))
    })?;
    // Tests last, closing with one total over every test binary, so that the log's last
    // line says how many tests ran (cargo's own last line is often a doc-test binary's
    // "0 passed").
    let (mut passed, mut failed) = t.time("tests", || {
        run_tests(
            &["test", "--workspace", "--features", "hgr-trainer/mpi"],
            &[],
        )
    })?;
    (passed, failed) = (passed + web.passed, failed + web.failed);
    // The trainer without its `ant` feature, on a machine without MuJoCo: its library
    // folder points at an empty one, so anything that still linked MuJoCo would fail.
    let no_mujoco = target_dir().join("no-mujoco");
    std::fs::create_dir_all(&no_mujoco)
        .with_context(|| format!("could not create {}", no_mujoco.display()))?;
    let no_mujoco = no_mujoco
        .to_str()
        .context("the target folder is not UTF-8")?;
    let env = [
        ("HGR_MUJOCO_LIB_DIR", no_mujoco),
        ("MUJOCO_DYNAMIC_LINK_DIR", no_mujoco),
    ];
    let clippy = [
        "clippy",
        "--package",
        "hgr-trainer",
        "--no-default-features",
        "--all-targets",
        "--",
        "-D",
        "warnings",
    ];
    t.time("clippy without ant", || run_with("cargo", &clippy, &env))?;
    // Its own tests: the library's unit tests and `tests/no_ant.rs` (every AntGather command
    // refused by name). The integration tests ran above on the same code, which the feature
    // only adds to, so they are not built a second time; the trainer is built unoptimised
    // here (the dependencies are the optimised ones above), which none of these needs.
    let (p, f) = t.time("tests without ant", || {
        run_tests(
            &[
                "--config",
                "profile.test.package.hgr-trainer.opt-level=0",
                "test",
                "--package",
                "hgr-trainer",
                "--no-default-features",
                "--lib",
                "--bins",
                "--test",
                "no_ant",
            ],
            &env,
        )
    })?;
    (passed, failed) = (passed + p, failed + f);
    println!("{}", t.summary());
    println!("ci: {passed} passed, {failed} failed");
    if failed > 0 {
        bail!("{failed} tests failed");
    }
    Ok(())
}

/// Runs `cargo <args>` (a test command), echoing its output, and adds up the
/// `test result: … N passed; M failed` lines of every test binary.
fn run_tests(args: &[&str], env: &[(&str, &str)]) -> Result<(u64, u64)> {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    eprintln!("$ cargo {}", args.join(" "));
    let mut child = Command::new("cargo")
        .args(args)
        .envs(env.iter().copied())
        .current_dir(root())
        .stdout(Stdio::piped())
        .spawn()
        .context("could not start `cargo`")?;
    let stdout = child.stdout.take().context("no stdout from cargo test")?;
    let (mut passed, mut failed) = (0u64, 0u64);
    for line in BufReader::new(stdout).lines() {
        let line = line.context("could not read cargo test's output")?;
        println!("{line}");
        if let Some(rest) = line.strip_prefix("test result: ") {
            let count = |word: &str| -> u64 {
                rest.split(';')
                    .find_map(|part| part.trim().strip_suffix(word))
                    .and_then(|n| n.trim().rsplit(' ').next()?.parse().ok())
                    .unwrap_or(0)
            };
            passed += count(" passed");
            failed += count(" failed");
        }
    }
    let status = child.wait().context("cargo test did not finish")?;
    if !status.success() {
        bail!("`cargo {}` failed with {status}", args.join(" "));
    }
    Ok((passed, failed))
}

/// Runs the benchmarks (all, or those of the packages named with `-p`) and summarises the
/// criterion results of this run into `target/bench/summary.json`.
///
/// `cargo xtask bench mpi` measures the MPI speedups alone (`mpi_speedups`).
/// `cargo xtask bench web` measures the web page alone: `web.wasm_bytes` (the module's
/// size) and `web.step_us` (one agent step in headless Chromium, µs, the median of five
/// batches of 2000); a full run adds them to the rest.
fn bench(args: &[String]) -> Result<()> {
    let mut summary = BTreeMap::new();
    let only = |name: &str| args.len() == 1 && args[0] == name;
    let (web_only, mpi_only) = (only("web"), only("mpi"));
    if !web_only && !mpi_only {
        criterion_summary(args, &mut summary)?;
    }
    if mpi_only || args.is_empty() {
        mpi_speedups(&mut summary)?;
    }
    if web_only || args.is_empty() {
        let dir = web::build()?;
        let checked = web::check(&dir, Some(5))?;
        if checked.failed > 0 {
            bail!("the web page's checks failed; no web figures");
        }
        summary.insert("web.wasm_bytes".to_string(), web::wasm_bytes(&dir)? as f64);
        if let Some(us) = checked.step_us {
            summary.insert("web.step_us".to_string(), us);
        }
    }
    let out_dir = target_dir().join("bench");
    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("could not create {}", out_dir.display()))?;
    let path = out_dir.join("summary.json");
    let json = serde_json::to_string_pretty(&summary)?;
    std::fs::write(&path, format!("{json}\n"))
        .with_context(|| format!("could not write {}", path.display()))?;
    println!("{json}");
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// One HGR run on 1 and on 2 MPI ranks of one thread each, in one sitting, for each
/// environment: `mpi.maze_speedup_np2` (MazeBase Task 3 9×9, 2 M steps, whole run),
/// `mpi.ant_speedup_np2` (AntGather, 200 000 steps, whole run) and
/// `mpi.ant_rollout_speedup_np2` (the same runs' rollouts alone, from the `rollouts:` line
/// rank 0 prints). Medians of three alternating pairs.
fn mpi_speedups(summary: &mut BTreeMap<String, f64>) -> Result<()> {
    run(
        "cargo",
        &[
            "build",
            "--release",
            "-p",
            "hgr-trainer",
            "--features",
            "mpi",
            "--bin",
            "trainer",
        ],
    )?;
    let trainer = target_dir().join("release/trainer");
    let scratch = target_dir().join("bench/mpi");
    let time_run = |np: usize, args: &[&str], tag: &str| -> Result<(f64, f64)> {
        let out = scratch.join(tag);
        let _ = std::fs::remove_dir_all(&out);
        std::fs::create_dir_all(&scratch)?;
        let t0 = std::time::Instant::now();
        let o = Command::new("mpirun")
            .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
            .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
            .args(["--oversubscribe", "-np", &np.to_string()])
            .arg(&trainer)
            .arg("train")
            .args(args)
            .args(["--threads", "1", "--out"])
            .arg(&out)
            .output()
            .context("could not start mpirun")?;
        let wall = t0.elapsed().as_secs_f64();
        let err = String::from_utf8_lossy(&o.stderr);
        if !o.status.success() {
            bail!("the MPI benchmark run failed: {err}");
        }
        let rollouts = err
            .lines()
            .find_map(|l| {
                l.strip_prefix("rollouts: ")?
                    .strip_suffix(" s")?
                    .parse()
                    .ok()
            })
            .context("no `rollouts:` line from the run")?;
        Ok((wall, rollouts))
    };
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    for (env, args) in [
        ("maze", &["--steps", "2000000"][..]),
        ("ant", &["--env", "ant", "--steps", "200000"][..]),
    ] {
        let (mut whole, mut rollout) = (Vec::new(), Vec::new());
        for i in 0..3 {
            let (w1, r1) = time_run(1, args, &format!("{env}-np1-{i}"))?;
            let (w2, r2) = time_run(2, args, &format!("{env}-np2-{i}"))?;
            eprintln!(
                "mpi {env}: np 1 {w1:.1} s (rollouts {r1:.1} s), np 2 {w2:.1} s (rollouts {r2:.1} s)"
            );
            whole.push(w1 / w2);
            rollout.push(r1 / r2);
        }
        summary.insert(format!("mpi.{env}_speedup_np2"), median(whole));
        if env == "ant" {
            summary.insert("mpi.ant_rollout_speedup_np2".to_string(), median(rollout));
        } else {
            summary.insert("mpi.maze_rollout_speedup_np2".to_string(), median(rollout));
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
    Ok(())
}

/// The criterion benchmarks (all, or those `args` name) and their derived ratios.
fn criterion_summary(args: &[String], summary: &mut BTreeMap<String, f64>) -> Result<()> {
    let criterion_dir = target_dir().join("criterion");
    // Only this run's results go into the summary.
    if criterion_dir.exists() {
        std::fs::remove_dir_all(&criterion_dir)
            .with_context(|| format!("could not clear {}", criterion_dir.display()))?;
    }
    // The trainer's benchmarks link MuJoCo.
    setup_mujoco()?;
    // The AntGather training benchmark writes its paired ratio here (it is not a criterion
    // measurement); only this run's goes into the summary.
    let paired = target_dir().join("tmp").join(ANT_PAIRED_FILE);
    if paired.exists() {
        std::fs::remove_file(&paired)
            .with_context(|| format!("could not clear {}", paired.display()))?;
    }
    let mut cargo_args = vec!["bench"];
    if args.is_empty() {
        cargo_args.push("--workspace");
    } else {
        cargo_args.extend(args.iter().map(String::as_str));
    }
    run("cargo", &cargo_args)?;

    collect_criterion(&criterion_dir, summary)?;
    if summary.is_empty() {
        bail!(
            "no benchmark results found under {}",
            criterion_dir.display()
        );
    }
    // AntGather's cost over bare MuJoCo on the same model in the same run (issue 7's target
    // is at most 1.10): the time per step of the environment over that of `mj_step` alone.
    if let (Some(env), Some(raw)) = (
        summary.get("trainer.ant_env_sps"),
        summary.get("trainer.ant_raw_sps"),
    ) {
        let ratio = raw / env;
        summary.insert("trainer.ant_env_over_raw".to_string(), ratio);
    }
    // HGR training on AntGather against the physics it needs, in the same run (issue 26's
    // target is at least 0.80): the training rate over bare MuJoCo's on two threads.
    if let (Some(train), Some(raw)) = (
        summary.get("trainer.ant_train_sps"),
        summary.get("trainer.ant_raw_sps"),
    ) {
        let ratio = train / (2.0 * raw);
        summary.insert("trainer.ant_train_over_physics".to_string(), ratio);
    }
    // The same ratio with each training sample timed between stretches of bare MuJoCo on
    // the same two threads (the median over pairs), which the host's swings move less.
    if paired.exists() {
        let text = std::fs::read_to_string(&paired)
            .with_context(|| format!("could not read {}", paired.display()))?;
        let ratio: f64 = text
            .trim()
            .parse()
            .with_context(|| format!("no ratio in {}: {text:?}", paired.display()))?;
        summary.insert("trainer.ant_train_over_physics_paired".to_string(), ratio);
    }
    Ok(())
}

/// The file under `target/tmp` where `trainer/benches/trainer.rs` leaves the paired
/// AntGather ratio.
const ANT_PAIRED_FILE: &str = "ant_train_over_physics_paired";

/// Walks criterion's output for `new/benchmark.json` files. The benchmark id `group/name`
/// becomes the key `group.name`; the value is the median time per iteration in nanoseconds,
/// or, for a benchmark with an element throughput, the median elements per second.
fn collect_criterion(dir: &Path, summary: &mut BTreeMap<String, f64>) -> Result<()> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(_) => return Ok(()),
    };
    for entry in entries {
        let path = entry?.path();
        if !path.is_dir() {
            continue;
        }
        let meta = path.join("new/benchmark.json");
        if meta.is_file() {
            let read = |p: &Path| -> Result<serde_json::Value> {
                let text = std::fs::read_to_string(p)
                    .with_context(|| format!("could not read {}", p.display()))?;
                serde_json::from_str(&text).with_context(|| format!("bad JSON in {}", p.display()))
            };
            let info = read(&meta)?;
            let estimates = read(&path.join("new/estimates.json"))?;
            let id = info["full_id"]
                .as_str()
                .with_context(|| format!("no full_id in {}", meta.display()))?;
            let median_ns = estimates["median"]["point_estimate"]
                .as_f64()
                .with_context(|| format!("no median in {}", path.display()))?;
            let value = match info["throughput"]["Elements"].as_f64() {
                Some(elements) => elements / (median_ns * 1e-9),
                None => median_ns,
            };
            summary.insert(id.replace('/', "."), value);
        } else {
            collect_criterion(&path, summary)?;
        }
    }
    Ok(())
}

/// The demo's training budget in environment steps: HGR's default for Task 3 9×9 (20 M
/// steps of the pretraining game, then 30 M of fine-tuning), where the deployed agent
/// solves ≥ 90 % of unseen layouts (docs/results/demo.md).
const DEMO_STEPS: &str = "50000000";
/// `--quick`: a pipeline check (the agent it deploys still fails most layouts).
const QUICK_STEPS: &str = "3000000";

/// `cargo xtask demo`'s options.
#[derive(Debug, PartialEq, Eq)]
struct DemoOptions {
    /// `--quick`: the pipeline check's budget.
    quick: bool,
    /// `--seed N`: the run's seed (1).
    seed: u64,
}

/// Parses `[--quick] [--seed N]`.
fn demo_options(args: &[String]) -> Result<DemoOptions> {
    let usage = || {
        format!(
            "usage: cargo xtask demo [--quick] [--seed N]  (got {})",
            args.join(" ")
        )
    };
    let mut o = DemoOptions {
        quick: false,
        seed: 1,
    };
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--quick" => o.quick = true,
            "--seed" => {
                let v = it
                    .next()
                    .with_context(|| format!("--seed needs a value; {}", usage()))?;
                o.seed = v
                    .parse()
                    .with_context(|| format!("--seed `{v}`: not a whole number; {}", usage()))?;
            }
            _ => bail!("{}", usage()),
        }
    }
    Ok(o)
}

/// The README's main job: HGR on MazeBase Task 3 9×9 with the default settings on every
/// core, then the exported blob replayed on an unseen layout (the maze drawn after every
/// step) and evaluated (the deployed agent's decoding, greedy among the actions that change
/// the state) on 1000 seeds that neither training nor the choice of the deployed agent used.
/// The binaries are built first, so the training time is training alone. The run folder is
/// removed first, so the demo can be rerun.
fn demo(args: &[String]) -> Result<()> {
    let DemoOptions { quick, seed } = demo_options(args)?;
    let steps = if quick { QUICK_STEPS } else { DEMO_STEPS };
    let seed = seed.to_string();
    let name = format!("hgr-maze-task3-9x9-seed{seed}");
    let dir = target_dir().join("demo").join(name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir)
            .with_context(|| format!("could not remove the previous demo {}", dir.display()))?;
    }
    let out = dir.to_str().context("target folder is not UTF-8")?;
    // The trainer links MuJoCo.
    setup_mujoco()?;
    let t0 = std::time::Instant::now();
    run(
        "cargo",
        &[
            "build",
            "--release",
            "-p",
            "hgr-trainer",
            "--bin",
            "trainer",
        ],
    )?;
    run(
        "cargo",
        &[
            "build",
            "--release",
            "-p",
            "hgr-runtime",
            "--features",
            "std",
            "--bin",
            "hgr-run",
        ],
    )?;
    let built = t0.elapsed();
    let release = target_dir().join("release");
    let trainer = release.join("trainer");
    let hgr_run = release.join("hgr-run");
    let (trainer, hgr_run) = (
        trainer.to_str().context("target folder is not UTF-8")?,
        hgr_run.to_str().context("target folder is not UTF-8")?,
    );
    let t1 = std::time::Instant::now();
    run(
        trainer,
        &[
            "train", "--algo", "hgr", "--env", "maze", "--task", "3", "--size", "9", "--seed",
            &seed, "--steps", steps, "--out", out,
        ],
    )?;
    let trained = t1.elapsed();
    let blob = dir.join("agent.blob");
    let blob = blob.to_str().context("target folder is not UTF-8")?;
    // One layout neither training nor the choice of the deployed agent saw.
    run(
        hgr_run,
        &[
            "replay",
            blob,
            "--seed",
            "1000000",
            "--frames",
            "--decoding",
            "effective",
        ],
    )?;
    run(
        hgr_run,
        &[
            "eval",
            blob,
            "--task",
            "3",
            "--size",
            "9",
            "--episodes",
            "1000",
            // Not the trainer's evaluation seeds (0 ..), which chose the deployed agent.
            "--seed-offset",
            "1000000",
        ],
    )?;
    eprintln!(
        "demo: trained HGR for {steps} steps in {:.0} s (the build before it: {:.0} s); run \
         folder {} (config.json, metrics.csv, curve.svg, checkpoint.bin, agent.blob){}",
        trained.as_secs_f64(),
        built.as_secs_f64(),
        dir.display(),
        if quick {
            "; --quick is a pipeline check: expect the agent to fail most layouts"
        } else {
            ""
        }
    );
    Ok(())
}

/// Installs the system packages the tests need, those not installed yet: `qemu-system-arm`
/// (the thumbv7em golden rollouts), `chromium` and `chromium-driver` (the web page's
/// browser test), `libopenmpi-dev`, `openmpi-bin` and `libclang-dev` (the trainer's `mpi`
/// feature: rsmpi's bindings are generated against OpenMPI's headers with libclang).
fn setup_system_packages() -> Result<()> {
    // (package, whether its recommended packages are wanted: Chromium's fonts are)
    let wanted = [
        ("qemu-system-arm", false),
        ("chromium", true),
        ("chromium-driver", true),
        ("libopenmpi-dev", false),
        ("openmpi-bin", false),
        ("libclang-dev", false),
    ];
    let installed = |package: &str| {
        Command::new("dpkg-query")
            .args(["-W", "-f=${Status}", package])
            .output()
            .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("install ok installed"))
    };
    let missing: Vec<_> = wanted
        .into_iter()
        .filter(|(package, _)| {
            let here = installed(package);
            if here {
                eprintln!("{package}: installed");
            }
            !here
        })
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    apt_get(&["update"])?;
    for recommends in [false, true] {
        let packages: Vec<&str> = missing
            .iter()
            .filter(|m| m.1 == recommends)
            .map(|m| m.0)
            .collect();
        if packages.is_empty() {
            continue;
        }
        let mut args = vec!["install", "-y"];
        if !recommends {
            args.push("--no-install-recommends");
        }
        args.extend(packages);
        apt_get(&args)?;
    }
    Ok(())
}

/// Runs apt-get non-interactively: CI has no terminal, so no package may ask a question.
fn apt_get(args: &[&str]) -> Result<()> {
    eprintln!("$ apt-get {}", args.join(" "));
    let status = Command::new("apt-get")
        .args(args)
        .env("DEBIAN_FRONTEND", "noninteractive")
        .status()
        .context("could not start `apt-get`")?;
    if !status.success() {
        bail!("`apt-get {}` failed with {status}", args.join(" "));
    }
    Ok(())
}

/// Regenerates `fixtures/` on purpose: the golden tests of `hgr-tests` with
/// `UPDATE_EXPECT=1` rewrite the random-init blobs from their recipes, every golden trace
/// and `harness/common/src/cases.rs`. `fixtures/v1/` is frozen and never rewritten.
fn golden() -> Result<()> {
    eprintln!("$ UPDATE_EXPECT=1 cargo test -p hgr-tests --test integration golden::");
    let status = Command::new("cargo")
        .args([
            "test",
            "-p",
            "hgr-tests",
            "--test",
            "integration",
            "golden::",
        ])
        .env("UPDATE_EXPECT", "1")
        .current_dir(root())
        .status()
        .context("could not start `cargo`")?;
    if !status.success() {
        bail!("regenerating the golden fixtures failed with {status}");
    }
    Ok(())
}

/// Runs a command in `dir`, echoing it, and fails with its exit status.
fn run_in(dir: &Path, program: &str, args: &[&str]) -> Result<()> {
    eprintln!("$ (cd {}) {program} {}", dir.display(), args.join(" "));
    let status = Command::new(program)
        .args(args)
        .current_dir(dir)
        .env("CARGO_TARGET_DIR", target_dir().join("harness"))
        .status()
        .with_context(|| format!("could not start `{program}`"))?;
    if !status.success() {
        bail!("`{program} {}` failed with {status}", args.join(" "));
    }
    Ok(())
}

/// The golden rollouts on the embedded targets: the `harness/` workspace (excluded from
/// the root one) built for wasm32-unknown-unknown and run under node, and built for
/// thumbv7em-none-eabihf and run under qemu-system-arm (mps2-an386, semihosting). Each
/// replays every `fixtures/` case against its committed trace and exits non-zero on any
/// difference.
fn cross_targets() -> Result<()> {
    let harness = root().join("harness");
    run_in(
        &harness,
        "cargo",
        &[
            "build",
            "--release",
            "-p",
            "hgr-harness-wasm",
            "--target",
            "wasm32-unknown-unknown",
        ],
    )?;
    let wasm = target_dir().join("harness/wasm32-unknown-unknown/release/hgr_harness_wasm.wasm");
    let wasm = wasm.to_str().context("target folder is not UTF-8")?;
    run_in(&harness, "node", &["wasm/run.mjs", wasm])?;
    // The runner (qemu-system-arm) and the linker script come from harness/qemu/.cargo.
    run_in(
        &harness.join("qemu"),
        "cargo",
        &["run", "--release", "--target", "thumbv7em-none-eabihf"],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(a: &[&str]) -> Vec<String> {
        a.iter().map(|s| (*s).to_string()).collect()
    }

    #[test]
    fn demo_options_parse_and_bad_ones_are_refused_by_name() {
        let o = |a: &[&str]| demo_options(&args(a));
        assert_eq!(
            o(&[]).unwrap(),
            DemoOptions {
                quick: false,
                seed: 1
            }
        );
        assert_eq!(
            o(&["--seed", "3", "--quick"]).unwrap(),
            DemoOptions {
                quick: true,
                seed: 3
            }
        );
        let err = |a: &[&str]| format!("{:#}", o(a).unwrap_err());
        assert!(err(&["--seed"]).contains("--seed needs a value"));
        assert!(err(&["--seed", "x"]).contains("--seed `x`"));
        assert!(err(&["--fast"]).contains("usage: cargo xtask demo"));
    }
}
