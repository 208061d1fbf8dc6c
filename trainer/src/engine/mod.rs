//! The training engine: exact gradients, losses, PPO, RMSProp, SIMD dispatch and seeded
//! initialisation. Nothing here knows an environment or an algorithm.
//!
//! - [`grad`]: exact backward passes for the core's networks, and [`grad::Tensors`].
//! - [`loss`]: per-sample PPO/imitation losses and their gradients.
//! - [`optim`]: the RMSProp optimiser.
//! - [`ppo`]: GAE and the deterministic, parallel PPO update.
//! - [`simd`]: runtime dispatch of the hot loops to AVX2 / AVX-512 builds.
//! - [`init`]: seeded weight initialisation.
pub mod grad;
pub mod init;
pub mod loss;
pub mod optim;
pub mod ppo;
pub mod simd;
pub mod wire;
