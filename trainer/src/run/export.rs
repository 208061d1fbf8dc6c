//! Weight export: the trainer's one call into the runtime's blob encoder.
//!
//! The blob (format v1, `runtime/FORMAT.md`) is the only thing that crosses from training
//! to deployment; this module only names the spec and hands the networks to
//! `hgr_runtime::encode`, so the trainer cannot write a blob the runtime would not load.
use std::path::Path;

use anyhow::{Context, Result};
use hgr_core::policy::{Phi, Student, Teacher};
pub use hgr_runtime::{Env, Spec};

/// The blob of a trained agent (φ, student, teacher; the monitor is not deployed).
pub fn blob<const SO: usize, const TO: usize, const H: usize, const K: usize, const A: usize>(
    spec: &Spec,
    phi: &Phi<SO, H, K>,
    student: &Student<SO, H, K, A>,
    teacher: &Teacher<TO, H, K>,
) -> Result<Vec<u8>, hgr_runtime::Error> {
    hgr_runtime::encode::to_vec(spec, phi, student, teacher)
}

/// Writes the blob of a trained agent to `path`.
pub fn write<const SO: usize, const TO: usize, const H: usize, const K: usize, const A: usize>(
    path: &Path,
    spec: &Spec,
    phi: &Phi<SO, H, K>,
    student: &Student<SO, H, K, A>,
    teacher: &Teacher<TO, H, K>,
) -> Result<()> {
    let bytes = blob(spec, phi, student, teacher)
        .with_context(|| format!("could not encode the agent for {}", path.display()))?;
    std::fs::write(path, bytes).with_context(|| format!("could not write {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exported_maze_agent_loads_in_the_runtime() {
        let spec = Spec::maze_base(7, 7, Some(3)).unwrap();
        let mut phi = Box::new(Phi::<343, 64, 8>::ZERO);
        phi.l1.as_mut_slice()[5] = 0.5;
        let student = Box::new(Student::<343, 64, 8, 6>::ZERO);
        let teacher = Box::new(Teacher::<343, 64, 8>::ZERO);
        let bytes = blob(&spec, &phi, &student, &teacher).unwrap();
        let mut agent = hgr_runtime::Maze7Agent::boxed();
        assert_eq!(*agent.load(&bytes).unwrap(), spec);
        assert_eq!(
            agent.weight(hgr_runtime::format::LayerId::PhiL1, 5, 0),
            Some(0.5)
        );
    }
}
