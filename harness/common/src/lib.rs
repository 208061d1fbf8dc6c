//! What both cross-target harnesses run: every fixture blob, loaded into one static agent,
//! replayed for each of its seeds straight into a [`Verify`] of the committed golden trace
//! (embedded at compile time from `fixtures/`), so the device needs no trace buffer.
#![no_std]
#![forbid(unsafe_code)]

use core::fmt::Write;

use hgr_runtime::maze::Decoding;
use hgr_runtime::trace::Verify;

/// One fixture case: its blob and, per seed, its golden trace.
#[derive(Debug)]
pub struct Case {
    /// The `fixtures/` folder name.
    pub name: &'static str,
    /// `agent.hgrb`.
    pub blob: &'static [u8],
    /// `(seed, seed-<N>.trace)`: the student's plain argmax.
    pub traces: &'static [(u64, &'static str)],
    /// `(seed, seed-<N>.effective.trace)`: the deployed agent's decoding (MazeBase).
    pub effective_traces: &'static [(u64, &'static str)],
}

include!("cases.rs");

/// Storage large enough for every fixture (the 9×9 maze's 567 inputs, AntGather's 40
/// logits), as `hgr_tests::AnyAgent` on the host.
pub type HarnessAgent = hgr_runtime::Agent<567, 64, 8, 40>;

/// Replays every case, writes one line per trace to `log`, returns the number of failures.
pub fn run_all(agent: &mut HarnessAgent, log: &mut dyn Write) -> u32 {
    let mut failures = 0;
    for case in CASES {
        if let Err(e) = agent.load(case.blob) {
            let _ = writeln!(log, "FAIL {}: {e}", case.name);
            failures += 1;
            continue;
        }
        let runs = [
            (case.traces, Decoding::Greedy, ""),
            (case.effective_traces, Decoding::Effective, " effective"),
        ];
        for (traces, decoding, label) in runs {
            for &(seed, expected) in traces {
                let mut verify = Verify::new(expected);
                let result =
                    hgr_runtime::rollout::replay_decoded(agent, seed, decoding, false, &mut verify);
                let _ = match (result, verify.finish()) {
                    (Err(e), _) => writeln!(log, "FAIL {} seed {seed}{label}: {e}", case.name),
                    (Ok(()), Err(line)) => writeln!(
                        log,
                        "FAIL {} seed {seed}{label}: differs at line {line}, expected `{}`",
                        case.name,
                        verify.expected_line(line)
                    ),
                    (Ok(()), Ok(())) => {
                        let _ = writeln!(log, "ok   {} seed {seed}{label}", case.name);
                        continue;
                    }
                };
                failures += 1;
            }
        }
    }
    let _ = writeln!(log, "{failures} failure(s)");
    failures
}
