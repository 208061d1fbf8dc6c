//! The one integration-test binary of `hgr-core`.
mod heads;
mod maze;
mod networks;
mod rng;
mod sparse;
