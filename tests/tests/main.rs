//! The one integration-test binary of `hgr-tests`.
mod capacity;
mod format;
mod golden;
mod mutate;
