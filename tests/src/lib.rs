//! `hgr-tests`: golden rollouts and cross-target checks.
