//! The one integration-test binary of `hgr-trainer`.
mod flat;
mod gae;
mod game;
mod gradcheck;
mod ppo;
mod util;
