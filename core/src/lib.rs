//! `hgr-core`: the part of hgr that runs everywhere.
//!
//! Everything here is `no_std`, allocates nothing and never panics on bad input: the same
//! code runs inside the trainer on a host, in a browser (wasm32) and on a microcontroller
//! (thumbv7em), and gives the same bits on each, because all float work is plain IEEE f32 in
//! a fixed order and every transcendental function comes from `libm`.
//!
//! - [`nn`]: bias-free fixed-size layers over nalgebra matrices, their slice kernels
//!   (dense and sparse-binary first layer) and the activations.
//! - [`policy`]: φ, the target encoder, the student (eq. 13), the monitor and the teacher.
//! - [`heads`]: categorical action heads, greedy and sampled action choice.
//! - [`expf`]: `libm::expf` on several lanes at once, bit for bit (the softmax's cost).
//! - [`maze`]: the MazeBase Key-Door model (Tasks 1–3), its observations and ASCII maps.
//! - [`rng`]: the portable PRNG (PCG32) every seed in hgr goes through.
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod error;
pub mod expf;
pub mod heads;
pub mod maze;
pub mod nn;
pub mod policy;
pub mod rng;
pub mod subgoal;

pub use error::Error;
