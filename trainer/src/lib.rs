//! `hgr-trainer`: everything that needs `std` to train the core's networks.
