//! The algorithms.
//!
//! - [`game`]: the monitor–student game of pretraining (Algorithm 1) as bookkeeping.
//! - [`hgr`]: HGR: pretraining, fine-tuning, the switches (and [`hgr::ant`] on AntGather).
//! - [`hrac`]: HRAC, subgoals projected onto the k-step adjacent region with clarabel.
//! - [`snn4hrl`]: SNN4HRL, skills with a mutual-information bonus and a manager.
//! - [`flat`]: flat PPO on MazeBase, the no-hierarchy reference.
//! - [`oracle`]: the planner's codes and the diagnostics built on them.
//! - [`ant_oracle`]: the same questions on AntGather (reach rate, random-code and scripted
//!   subgoal rewards).
//! - `ranks` (feature `mpi`): a rollout's slots over the ranks of an MPI job, for every
//!   algorithm.
//! - [`variants`]: the paper's algorithms and ablations by name (`hsp`, `hgr-relay-only`, ...).
#[cfg(feature = "ant")]
pub mod ant_oracle;
pub mod flat;
pub mod game;
pub mod hgr;
pub mod hrac;
pub mod oracle;
#[cfg(feature = "mpi")]
pub(crate) mod ranks;
pub mod snn4hrl;
pub mod variants;
