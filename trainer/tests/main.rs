//! The one integration-test binary of `hgr-trainer`.
mod gae;
mod gradcheck;
mod util;
