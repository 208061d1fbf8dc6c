//! `hgr-runtime`: the deployment side of hgr. It loads exported weight blobs into storage
//! the caller owns and runs the hierarchical agent (teacher every T_Tea steps, student every
//! step) greedily, deterministically and without allocating.
//!
//! - [`format`]: the versioned wire types of blob format v1 (`FORMAT.md` is the spec).
//! - [`spec`]: what a header says about an agent (environment, sizes, encoder, T_Tea,
//!   action discretization), validated.
//! - [`agent`]: [`Agent`], the capacity-sized φ + student + teacher, and its aliases.
//! - [`load`]: checking and loading blobs; [`encode`]: writing them (the trainer's export).
//! - [`init`]: seeded random agents for fixtures.
//! - [`control`]: observation → action for a host simulator; [`maze`]: MazeBase rollouts.
//! - [`rollout`]: the golden rollouts; [`trace`]: their text format and a checker.
//! - [`crc32`]: the blob checksum.
//! - [`error`]: the one [`Error`] enum.
//! - [`file`] (feature `std`): [`read_capped`], reading a user's file with a size cap
//!   ([`MAX_BLOB_BYTES`] for a blob).
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

#[cfg(feature = "alloc")]
extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

pub mod agent;
pub mod control;
pub mod crc32;
pub mod encode;
pub mod error;
#[cfg(feature = "std")]
pub mod file;
pub mod format;
pub mod init;
pub mod load;
pub mod maze;
mod model;
pub mod rollout;
pub mod spec;
pub mod trace;

pub use agent::{Agent, AntGatherAgent, Maze7Agent, Maze9Agent};
pub use control::{Control, Controller, Decision};
pub use error::Error;
#[cfg(feature = "std")]
pub use file::{ReadError, read_capped};
pub use format::MAX_BLOB_BYTES;
pub use load::inspect;
pub use spec::{Env, Spec};
