//! The networks as the trainer trains them, per environment: input forms, fan-ins and the
//! PPO models over the core's monitor, student, φ and teacher.
//!
//! - [`maze`]: MazeBase (sparse inputs, with batched chunk passes).
//! - [`ant`]: AntGather (dense 125/145-value inputs, 8 × 5 action heads).
#[cfg(feature = "ant")]
pub mod ant;
pub mod maze;
