//! Fuzzes the blob loader with `hgr-run`'s agent type. For any bytes:
//!
//! - `Agent::load` returns `Ok` or a typed error, never panics (debug assertions and
//!   overflow checks are on), and its message is not empty;
//! - `inspect` agrees: the same spec, or the same error, or (only) a valid blob too large for
//!   the agent type (`CapacityExceeded`);
//! - a failed load leaves the agent's spec as it was;
//! - a blob that loads re-encodes to exactly its own bytes (every agent has one byte form).
//!
//! Each input is tried as it is and, so that the fuzzer reaches the checks behind the
//! checksum without having to forge a CRC-32, once more with its last four bytes replaced by
//! the checksum of the rest. Built on stable Rust and run by `cargo xtask fuzz` (which passes
//! the sanitizer-coverage flags itself) on a copy of the seed corpus `corpus/load/`; see
//! `docs/fuzzing.md`.
#![no_main]

use std::sync::{LazyLock, Mutex};

use hgr_runtime::crc32::crc32;
use hgr_runtime::{Agent, Error};
use libfuzzer_sys::fuzz_target;

/// `hgr-run`'s agent type, so that every fixture and every blob `hgr-run` loads round-trips.
type FuzzAgent = Agent<1008, 64, 8, 64>;

/// One agent and one output buffer for every input: a failed load leaves the agent as it
/// was, a successful one overwrites all of it.
static STATE: LazyLock<Mutex<(Box<FuzzAgent>, Vec<u8>)>> =
    LazyLock::new(|| Mutex::new((Box::new(FuzzAgent::ZERO), vec![0; FuzzAgent::MAX_BLOB_LEN])));

/// Loads `blob` and checks the contract.
fn check(agent: &mut FuzzAgent, out: &mut [u8], blob: &[u8]) {
    let inspected = hgr_runtime::inspect(blob);
    let before = agent.spec().ok().copied();
    match agent.load(blob).copied() {
        Ok(spec) => {
            assert_eq!(inspected, Ok(spec), "inspect and load disagree");
            let n = agent.encode(out).expect("a loaded agent encodes");
            assert!(out[..n] == *blob, "a loaded blob re-encodes to other bytes");
        }
        Err(e) => {
            assert!(!e.to_string().is_empty());
            match inspected {
                // Valid, and too large for this type.
                Ok(spec) => assert!(
                    matches!(e, Error::CapacityExceeded { .. }),
                    "inspect accepted {spec:?}, load refused it: {e}"
                ),
                Err(i) => assert_eq!(i, e, "inspect and load refuse differently"),
            }
            assert_eq!(
                agent.spec().ok().copied(),
                before,
                "a failed load changed the agent"
            );
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let mut state = STATE.lock().unwrap_or_else(|e| e.into_inner());
    let (agent, out) = &mut *state;
    check(agent, out, data);
    if let Some(body) = data.len().checked_sub(4) {
        let crc = crc32(&data[..body]).to_le_bytes();
        if data[body..] != crc {
            let mut fixed = data.to_vec();
            fixed[body..].copy_from_slice(&crc);
            check(agent, out, &fixed);
        }
    }
});
