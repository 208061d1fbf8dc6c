//! Fuzzes the blob loader: any bytes must give `Ok` or a typed error, never a panic, and a
//! blob that loads must re-encode to a blob that loads to the same spec. Seed the corpus
//! with `fixtures/v1/tiny.hgrb` (`cargo fuzz run load corpus ../fixtures/v1`).
#![no_main]

use hgr_runtime::Agent;
use libfuzzer_sys::fuzz_target;

/// Small enough to reset per input, large enough for tiny and odd-sized blobs.
type FuzzAgent = Agent<64, 16, 8, 16>;

fuzz_target!(|data: &[u8]| {
    let mut agent = FuzzAgent::ZERO;
    if let Ok(spec) = agent.load(data).copied() {
        let mut out = [0u8; 1 << 16];
        let n = agent.encode(&mut out).expect("a loaded agent encodes");
        assert_eq!(hgr_runtime::inspect(&out[..n]).expect("re-encoded blob loads"), spec);
    }
});
