//! The golden rollouts on wasm32-unknown-unknown, no_std: `run()` replays every fixture
//! and returns the number of mismatches; its log goes out through the imported
//! `env.hgr_log(ptr, len)`, which `run.mjs` (node) prints.
#![no_std]

use core::fmt::Write;

use hgr_harness_common::{HarnessAgent, run_all};
use static_cell::ConstStaticCell;

/// The agent's caller-owned storage, in the module's data segment.
static AGENT: ConstStaticCell<HarnessAgent> = ConstStaticCell::new(HarnessAgent::ZERO);

// `safe fn`: passing a pointer and a length to the host cannot break Rust's invariants;
// the host only reads that many bytes of this module's memory.
unsafe extern "C" {
    safe fn hgr_log(ptr: *const u8, len: usize);
}

/// Sends log text to the host.
struct Log;

impl Write for Log {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        hgr_log(s.as_ptr(), s.len());
        Ok(())
    }
}

/// Replays every fixture once; a second call finds the storage taken and fails.
#[unsafe(no_mangle)]
pub extern "C" fn run() -> u32 {
    match AGENT.try_take() {
        Some(agent) => run_all(agent, &mut Log),
        None => u32::MAX,
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    core::arch::wasm32::unreachable()
}
