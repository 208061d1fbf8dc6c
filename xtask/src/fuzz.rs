//! `cargo xtask fuzz [--seconds N] [--target NAME]`: a libFuzzer run of one `fuzz/` target on
//! stable Rust (see `docs/fuzzing.md`).
//!
//! cargo-fuzz needs nightly (`-Zsanitizer`); coverage-guided fuzzing does not. The target is
//! built with `-Cpasses=sancov-module` and LLVM's sanitizer-coverage options, which stable
//! rustc accepts, and libfuzzer-sys links libFuzzer's `main`. The build passes the host triple
//! as `--target`, so that RUSTFLAGS reach only the target's crates: without it they also
//! instrument build scripts and proc macros, which then fail to link (undefined
//! `__sanitizer_cov_*` symbols). There is no AddressSanitizer (it needs nightly); hgr-core and
//! hgr-runtime are `forbid(unsafe_code)`, so a bug shows as a panic: debug assertions and
//! overflow checks are on.
//!
//! The run starts from a copy of the committed seeds, `fuzz/corpus/NAME/`, in
//! `target/fuzz/corpus/NAME/`, which keeps what earlier runs found; a crashing input is left
//! in `target/fuzz/artifacts/`.
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{Context, Result, bail};

use super::{output, root, target_dir};

const USAGE: &str = "\
usage: cargo xtask fuzz [--seconds N] [--jobs J] [--target NAME]

  --seconds N    libFuzzer's -max_total_time (default 60)
  --jobs J       fuzzing processes at once (libFuzzer's -fork=J when above 1; default 1)
  --target NAME  the fuzz target, fuzz/fuzz_targets/NAME.rs (default load)";

/// sanitizer-coverage as cargo-fuzz sets it up (less `-Zsanitizer=address`), plus the
/// `fuzzing` cfg and debug assertions (hence overflow checks).
const RUSTFLAGS: [&str; 8] = [
    "-Cpasses=sancov-module",
    "-Cllvm-args=-sanitizer-coverage-level=4",
    "-Cllvm-args=-sanitizer-coverage-inline-8bit-counters",
    "-Cllvm-args=-sanitizer-coverage-pc-table",
    "-Cllvm-args=-sanitizer-coverage-trace-compares",
    "--cfg",
    "fuzzing",
    "-Cdebug-assertions",
];

/// What the command line asked for.
struct Options {
    seconds: u64,
    jobs: u64,
    target: String,
}

/// `v`, the value of option `name`, as a positive integer.
fn positive(name: &str, v: &str) -> Result<u64> {
    v.parse()
        .ok()
        .filter(|&n| n > 0)
        .with_context(|| format!("{name} `{v}`: not a positive integer"))
}

fn parse(args: &[String]) -> Result<Option<Options>> {
    let mut options = Options {
        seconds: 60,
        jobs: 1,
        target: "load".to_string(),
    };
    let mut args = args.iter();
    while let Some(arg) = args.next() {
        let mut value = || {
            args.next()
                .with_context(|| format!("`{arg}` needs a value\n\n{USAGE}"))
        };
        match arg.as_str() {
            "--seconds" => options.seconds = positive(arg, value()?)?,
            "--jobs" => options.jobs = positive(arg, value()?)?,
            "--target" => options.target = value()?.clone(),
            "-h" | "--help" => {
                println!("{USAGE}");
                return Ok(None);
            }
            other => bail!("unknown argument `{other}`\n\n{USAGE}"),
        }
    }
    Ok(Some(options))
}

/// `path` relative to the workspace root when it lies inside it, for messages.
fn shown(path: &Path) -> String {
    let root = root();
    path.strip_prefix(&root)
        .unwrap_or(path)
        .display()
        .to_string()
}

/// The digits right after the first `key` in `line` (spaces skipped).
fn number_after(line: &str, key: &str) -> Option<u64> {
    let rest = line[line.find(key)? + key.len()..].trim_start();
    let end = rest
        .find(|c: char| !c.is_ascii_digit())
        .unwrap_or(rest.len());
    rest[..end].parse().ok()
}

/// What libFuzzer's output said.
#[derive(Default)]
struct Report {
    /// Executions and seconds from the closing `Done N runs in S second(s)`.
    done: Option<(u64, u64)>,
    /// The last status line's execution count (`#N ...`) and coverage (`cov: C`).
    execs: Option<u64>,
    cov: Option<u64>,
    /// Inputs libFuzzer wrote (`Test unit written to PATH`).
    artifacts: Vec<String>,
}

impl Report {
    fn read(&mut self, line: &str) {
        if let Some(rest) = line.strip_prefix('#')
            && let Some(n) = number_after(rest, "")
        {
            self.execs = Some(n);
        }
        if let Some(c) = number_after(line, "cov: ") {
            self.cov = Some(c);
        }
        // -fork mode's last line: `INFO: exiting: CODE time: Ss`.
        if line.starts_with("INFO: exiting: ")
            && let (Some(runs), Some(secs)) = (self.execs, number_after(line, " time: "))
        {
            self.done = Some((runs, secs));
        }
        if line.starts_with("Done ")
            && let (Some(runs), Some(secs)) =
                (number_after(line, "Done "), number_after(line, " runs in "))
        {
            self.done = Some((runs, secs));
        }
        if let Some(i) = line.find("Test unit written to ") {
            self.artifacts
                .push(line[i + "Test unit written to ".len()..].trim().to_string());
        }
    }
}

/// `cargo xtask fuzz`: builds the target, runs libFuzzer, prints the summary; fails on a crash.
pub(crate) fn fuzz(args: &[String]) -> Result<()> {
    let Some(Options {
        seconds,
        jobs,
        target,
    }) = parse(args)?
    else {
        return Ok(());
    };
    let fuzz_dir = root().join("fuzz");
    if !fuzz_dir
        .join("fuzz_targets")
        .join(format!("{target}.rs"))
        .is_file()
    {
        bail!("no fuzz target `{target}`: fuzz/fuzz_targets/{target}.rs does not exist");
    }

    // Build. Its own target folder, so these flags never invalidate the main build.
    let host = output("rustc", &["-vV"])?
        .lines()
        .find_map(|l| l.strip_prefix("host: "))
        .map(str::to_string)
        .context("`rustc -vV` names no host")?;
    let build_dir = target_dir().join("fuzz-build");
    let rustflags = RUSTFLAGS.join(" ");
    let build = [
        "build",
        "--release",
        "--locked",
        "--manifest-path",
        "fuzz/Cargo.toml",
        "--bin",
        &target,
        "--target",
        &host,
    ];
    eprintln!(
        "$ CARGO_TARGET_DIR={} RUSTFLAGS='{rustflags}' cargo {}",
        shown(&build_dir),
        build.join(" ")
    );
    let status = Command::new("cargo")
        .args(build)
        .current_dir(root())
        .env("CARGO_TARGET_DIR", &build_dir)
        .env("RUSTFLAGS", &rustflags)
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .status()
        .context("could not start `cargo`")?;
    if !status.success() {
        bail!("building the fuzz target `{target}` failed with {status}");
    }
    let binary = build_dir.join(&host).join("release").join(&target);

    // A scratch corpus: the seeds copied over what earlier runs found.
    let corpus = target_dir().join("fuzz").join("corpus").join(&target);
    std::fs::create_dir_all(&corpus)
        .with_context(|| format!("could not create {}", corpus.display()))?;
    let seeds_dir = fuzz_dir.join("corpus").join(&target);
    let mut seeds = 0;
    if seeds_dir.is_dir() {
        for entry in std::fs::read_dir(&seeds_dir)
            .with_context(|| format!("could not read {}", seeds_dir.display()))?
        {
            let path = entry?.path();
            if path.is_file() {
                std::fs::copy(&path, corpus.join(path.file_name().expect("a file name")))
                    .with_context(|| format!("could not copy {}", path.display()))?;
                seeds += 1;
            }
        }
    }
    let artifacts = target_dir().join("fuzz").join("artifacts");
    std::fs::create_dir_all(&artifacts)
        .with_context(|| format!("could not create {}", artifacts.display()))?;
    eprintln!(
        "fuzz {target}: {seeds} seeds from {} into {}",
        shown(&seeds_dir),
        shown(&corpus)
    );

    // Run, echoing libFuzzer's output (all on stderr) as it comes.
    let mut run_args = vec![
        corpus.display().to_string(),
        format!("-max_total_time={seconds}"),
        format!("-artifact_prefix={}/", artifacts.display()),
    ];
    if jobs > 1 {
        run_args.push(format!("-fork={jobs}"));
    }
    eprintln!("$ {} {}", shown(&binary), run_args.join(" "));
    let t0 = Instant::now();
    let mut child = Command::new(&binary)
        .args(&run_args)
        .current_dir(root())
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("could not start {}", binary.display()))?;
    let mut report = Report::default();
    let mut stderr = BufReader::new(child.stderr.take().expect("stderr is piped"));
    let mut buf = Vec::new();
    while stderr
        .read_until(b'\n', &mut buf)
        .context("could not read libFuzzer's output")?
        > 0
    {
        let line = String::from_utf8_lossy(&buf);
        eprint!("{line}");
        report.read(line.trim_end());
        buf.clear();
    }
    let status = child.wait().context("libFuzzer did not finish")?;
    let elapsed = t0.elapsed().as_secs_f64().round() as u64;
    let done = report.done.or(report.execs.map(|execs| (execs, elapsed)));
    let summary = match (done, report.cov) {
        (Some((execs, secs)), Some(cov)) => {
            format!("fuzz {target}: {execs} execs in {secs} s, cov {cov}")
        }
        // libFuzzer stopped before its first status line: on a corpus input.
        _ => format!("fuzz {target}: stopped in {elapsed} s while reading the corpus"),
    };

    if let Some(artifact) = report.artifacts.first() {
        let artifact = shown(Path::new(artifact));
        let n = report.artifacts.len();
        let crashes = if n == 1 { "crash" } else { "crashes" };
        bail!(
            "{summary}, {n} {crashes}: {artifact}\n\
             reproduce: {} {artifact}",
            shown(&binary),
        );
    }
    if !status.success() {
        bail!("{summary}: libFuzzer failed with {status} and wrote no artifact");
    }
    if report.done.is_none() {
        bail!(
            "{summary}: libFuzzer exited without its closing `Done N runs` (or, with --jobs, \
             `INFO: exiting`) line"
        );
    }
    println!("{summary}, 0 crashes");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_libfuzzer_output() {
        let mut r = Report::default();
        for line in [
            "INFO: Seed: 312384457",
            "#52\tINITED cov: 406 ft: 697 corp: 48/621Kb exec/s: 0 rss: 32Mb",
            "#216933\tDONE   cov: 478 ft: 948 corp: 198/752Kb lim: 305117 exec/s: 19721 rss: 33Mb",
            "Done 216933 runs in 11 second(s)",
        ] {
            r.read(line);
        }
        assert_eq!(r.done, Some((216933, 11)));
        assert_eq!((r.execs, r.cov), (Some(216933), Some(478)));
        assert!(r.artifacts.is_empty());

        let mut f = Report::default();
        for line in [
            "INFO: -fork=2: 181 seed inputs, starting to fuzz in /tmp/libFuzzerTemp.dir",
            "#148964: cov: 490 ft: 963 corp: 181 exec/s: 74482 oom/timeout/crash: 0/0/0 time: 2s job: 1 dft_time: 0",
            "#2790194: cov: 491 ft: 966 corp: 183 exec/s: 142318 oom/timeout/crash: 0/0/0 time: 20s job: 7 dft_time: 0",
            "INFO: fuzzed for 20 seconds, wrapping up soon",
            "INFO: exiting: 0 time: 20s",
        ] {
            f.read(line);
        }
        assert_eq!(f.done, Some((2790194, 20)));
        assert_eq!(f.cov, Some(491));

        r.read("artifact_prefix='/w/target/fuzz/artifacts/'; Test unit written to /w/target/fuzz/artifacts/crash-da39a3ee");
        assert_eq!(r.artifacts, ["/w/target/fuzz/artifacts/crash-da39a3ee"]);
    }

    #[test]
    fn parses_options() {
        let args = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let o = parse(&args(&[])).unwrap().unwrap();
        assert_eq!((o.seconds, o.target.as_str()), (60, "load"));
        let o = parse(&args(&["--target", "load", "--seconds", "5"]))
            .unwrap()
            .unwrap();
        assert_eq!((o.seconds, o.jobs, o.target.as_str()), (5, 1, "load"));
        let o = parse(&args(&["--jobs", "2"])).unwrap().unwrap();
        assert_eq!((o.seconds, o.jobs), (60, 2));
        assert!(parse(&args(&["--jobs", "0"])).is_err());
        assert!(parse(&args(&["--seconds", "0"])).is_err());
        assert!(parse(&args(&["--seconds"])).is_err());
        assert!(parse(&args(&["--bogus"])).is_err());
    }
}
