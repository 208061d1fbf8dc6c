//! The one integration-test binary of `hgr-tests`.
mod capacity;
mod decoding;
mod format;
mod golden;
mod mutate;
