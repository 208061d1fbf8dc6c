//! Runtime CPU dispatch for the hot loops: the same Rust code, compiled a second and a third
//! time with AVX-512 and with AVX2 + FMA enabled, chosen by what the CPU supports.
//!
//! The arithmetic does not change with the vector width: the kernels fix every sum's order,
//! and Rust never fuses a multiply and an add on its own. Where a kernel asks for a fused
//! multiply-add (`f32::mul_add`, the backward products of [`crate::engine::grad::batch`]), the
//! result is the exactly rounded `a·b + c` on every build: one instruction with FMA, a
//! correctly rounded library call in the baseline build. So the AVX-512, AVX2 and baseline
//! builds of a loop give the same bits (the determinism tests run whichever this machine
//! picks, and [`baseline_pool`] lets a test compare against the baseline build).
//!
//! The baseline switch belongs to the threads of one pool, not to the process: a test
//! that runs the baseline build must not change what a test running beside it computes
//! (the test binary runs tests in parallel; a process-wide switch once made an unrelated
//! AntGather resume test flaky, see [`baseline_pool`]).
use std::cell::Cell;

thread_local! {
    /// This thread runs the baseline build ([`baseline_pool`]'s workers).
    static BASELINE: Cell<bool> = const { Cell::new(false) };
}

/// A rayon pool of `threads` workers on which [`widest`] runs the baseline build (for tests
/// comparing the builds): run the work with `pool.install`. Every other thread keeps the
/// widest build, so runs on other pools, at the same time, are unaffected.
pub fn baseline_pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .start_handler(|_| BASELINE.with(|b| b.set(true)))
        .build()
        .expect("baseline thread pool")
}

/// The instruction set [`widest`] uses on this thread.
pub fn selected() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    if !BASELINE.with(Cell::get) {
        if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("fma")
        {
            return "avx512f";
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return "avx2";
        }
    }
    "baseline"
}

/// Runs `f` compiled for the widest vector instructions this CPU has. `f` and what it calls
/// must be inlined into it to profit (the trainer's hot paths are `#[inline]`).
#[inline]
pub fn widest<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    match selected() {
        // SAFETY: `selected` returned "avx512f" only after detecting AVX-512F and FMA on this CPU.
        "avx512f" => return unsafe { with_avx512(f) },
        // SAFETY: `selected` returned "avx2" only after detecting AVX2 and FMA on this CPU.
        "avx2" => return unsafe { with_avx2(f) },
        _ => {}
    }
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
fn with_avx512<R>(f: impl FnOnce() -> R) -> R {
    f()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn with_avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}
