//! The one integration-test binary of `hgr-tests`.
mod architecture;
mod capacity;
mod decoding;
mod format;
mod golden;
mod mutate;
