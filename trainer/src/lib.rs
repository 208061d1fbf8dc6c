//! `hgr-trainer`: everything that needs `std` to train the core's networks.
//!
//! From the bottom up (each layer imports only those below it):
//! - [`engine`]: gradients, losses, PPO, RMSProp, SIMD dispatch, initialisation.
//! - [`env`]: the environments (AntGather on MuJoCo; MazeBase is the core's).
//! - [`nets`]: the networks as trained on each environment.
//! - [`algo`]: the game, HGR, HRAC, SNN4HRL, flat PPO, the oracle and the variants.
//! - [`run`]: the run loop, run directory, metrics, checkpoints and export.
//! - [`config`]: the run configuration as config files and checkpoints hold it.
//! - [`launch`]: one run of any algorithm in a run folder, new or resumed.
//! - [`experiment`]: `trainer experiment NAME`: the paper's tables, runs in parallel,
//!   resumable; [`experiment::table`]: their statistics, Markdown and plots.
pub mod algo;
#[cfg(feature = "mpi")]
pub mod cluster;
pub mod config;
pub mod config_doc;
pub mod engine;
pub mod env;
pub mod experiment;
pub mod launch;
pub mod nets;
pub mod run;
