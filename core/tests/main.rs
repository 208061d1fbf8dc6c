//! The one integration-test binary of `hgr-core`.
mod heads;
mod maze;
mod maze_bytes;
mod networks;
mod rng;
mod sparse;
