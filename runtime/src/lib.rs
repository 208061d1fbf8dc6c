//! `hgr-runtime`: loads exported weight blobs and runs deployment-style rollouts.
#![cfg_attr(not(test), no_std)]
#![forbid(unsafe_code)]
