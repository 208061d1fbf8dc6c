//! `hgr-trainer`: everything that needs `std` to train the core's networks.
//!
//! - [`grad`]: exact backward passes for the core's networks, and [`grad::Tensors`].
//! - [`loss`]: per-sample PPO/imitation losses and their gradients.
//! - [`optim`]: the RMSProp optimiser.
//! - [`ppo`]: GAE and the deterministic, parallel PPO update.
pub mod grad;
pub mod loss;
pub mod optim;
pub mod ppo;
