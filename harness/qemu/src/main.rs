//! The golden rollouts on thumbv7em-none-eabihf: runs under `qemu-system-arm -machine
//! mps2-an386` with semihosting, prints one line per trace and exits with status 0 only if
//! every trace matched (a panic exits with failure too), so a mismatch fails CI.
#![no_std]
#![no_main]
#![forbid(unsafe_code)]

use core::fmt::Write;

use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hio};
use hgr_harness_common::{HarnessAgent, run_all};
use static_cell::ConstStaticCell;

/// The agent's caller-owned storage (about 450 KiB), placed by the linker, never built on
/// the stack: `ConstStaticCell` hands out its `&'static mut` once, without `unsafe`.
static AGENT: ConstStaticCell<HarnessAgent> = ConstStaticCell::new(HarnessAgent::ZERO);

/// Semihosting stdout, or a sink that drops the text if the host has none.
struct Out(Option<hio::HostStream>);

impl Write for Out {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        match &mut self.0 {
            Some(h) => h.write_str(s),
            None => Ok(()),
        }
    }
}

#[entry]
fn main() -> ! {
    let mut out = Out(hio::hstdout().ok());
    let agent = AGENT.take();
    let failures = run_all(agent, &mut out);
    debug::exit(if failures == 0 {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {}
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    let mut out = Out(hio::hstdout().ok());
    let _ = writeln!(out, "panic: {info}");
    debug::exit(debug::EXIT_FAILURE);
    loop {}
}
