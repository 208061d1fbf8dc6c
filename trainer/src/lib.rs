//! `hgr-trainer`: everything that needs `std` to train the core's networks.
//!
//! - [`grad`]: exact backward passes for the core's networks, and [`grad::Tensors`].
//! - [`loss`]: per-sample PPO/imitation losses and their gradients.
//! - [`optim`]: the RMSProp optimiser.
//! - [`ppo`]: GAE and the deterministic, parallel PPO update.
//! - [`maze_nets`]: the networks as trained on MazeBase (sparse inputs).
//! - [`flat`]: flat PPO on MazeBase, the no-hierarchy reference.
//! - [`hgr`]: HGR on MazeBase: pretraining, fine-tuning, the switches.
//! - [`game`]: the monitor–student game of pretraining (Algorithm 1) as bookkeeping.
//! - [`init`]: seeded weight initialisation.
//! - [`simd`]: runtime dispatch of the hot loops to AVX2 / AVX-512 builds.
//! - [`metrics`]: fixed metric names.
//! - [`ant`]: the MuJoCo ant and AntGather (paper IV-B).
//! - [`config`]: the run configuration as config files and checkpoints hold it.
//! - [`run`]: the run loop, run directory, checkpoints and resumption behind `trainer train`.
//! - [`variants`]: the paper's algorithms and ablations by name (`hsp`, `hgr-relay-only`, ...).
//! - [`hrac`]: HRAC, subgoals projected onto the k-step adjacent region with clarabel.
//! - [`snn4hrl`]: SNN4HRL, skills with a mutual-information bonus and a manager.
//! - [`launch`]: one run of any algorithm in a run folder, new or resumed.
//! - [`experiment`]: `trainer experiment NAME`: the paper's tables, runs in parallel,
//!   resumable; [`table`]: their statistics, Markdown and plots.
pub mod ant;
pub mod config;
pub mod experiment;
pub mod export;
pub mod flat;
pub mod game;
pub mod grad;
pub mod hgr;
pub mod hrac;
pub mod init;
pub mod launch;
pub mod loss;
pub mod maze_nets;
pub mod metrics;
pub mod optim;
pub mod oracle;
pub mod ppo;
pub mod run;
pub mod simd;
pub mod snn4hrl;
pub mod table;
pub mod variants;
