//! The one integration-test binary of `hgr-core`.
mod heads;
mod networks;
mod rng;
mod sparse;
