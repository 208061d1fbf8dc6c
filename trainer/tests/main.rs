//! The one integration-test binary of `hgr-trainer`.
#[cfg(feature = "ant")]
mod ant;
#[cfg(feature = "ant")]
mod ant_baselines;
#[cfg(feature = "ant")]
mod ant_deploy;
#[cfg(feature = "ant")]
mod ant_hgr;
mod checkpoint;
mod cli;
mod experiment;
mod expf;
mod flat;
mod gae;
mod game;
mod gradcheck;
mod hgr;
#[cfg(feature = "mpi")]
mod mpi;
mod oracle;
mod pins;
mod ppo;
mod reliability;
mod util;
mod variants;
