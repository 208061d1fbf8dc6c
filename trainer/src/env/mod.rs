//! The environments the algorithms train on.
//!
//! - [`ant`]: the MuJoCo ant and AntGather (paper IV-B); the only user of MuJoCo.
//!
//! MazeBase itself is `hgr_core::maze`; its trainer-side observation form lives in
//! [`crate::nets::maze`].
pub mod ant;
