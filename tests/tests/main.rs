//! The one integration-test binary of `hgr-tests`.
mod architecture;
mod capacity;
mod decoding;
mod episode;
mod format;
mod fuzz_seeds;
mod golden;
mod mutate;
