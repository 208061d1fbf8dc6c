//! The deployed agent: φ, student and teacher in storage whose sizes are compile-time
//! capacities, plus the [`Spec`] of what is actually loaded.
//!
//! The actual sizes (from a blob's header) may be smaller than the capacities. A layer's
//! actual `rows × cols` weights sit in the top-left corner of its capacity matrix and every
//! other weight is `+0.0`. That makes the capacity-sized forward pass give the same bits as
//! an exact-sized one: the core's kernels accumulate from `+0.0` in increasing column order,
//! an IEEE sum that starts at `+0.0` is never `−0.0` (round-to-nearest gives `+0.0` for
//! `x + (−x)` and for `+0.0 + −0.0`), so adding the `±0.0` products of the padding columns
//! never changes an accumulator; padded rows come out `+0.0`, `tanh` and ReLU keep them
//! there, and only the first `heads · bins` logits are read. A test compares against
//! exact-sized core networks.
//!
//! The struct, its aliases and the methods that only touch its storage live in the private
//! `model` module, which `load`, `encode` and `init` build on; this module re-exports them
//! and adds the methods that call those three, so the imports point one way.
use crate::Error;
use crate::model::layer_views_mut;
pub use crate::model::{Agent, AntGatherAgent, Maze7Agent, Maze9Agent};
use crate::spec::Spec;

impl<const OBS: usize, const H: usize, const K: usize, const A: usize> Agent<OBS, H, K, A> {
    /// Loads a blob into this agent, in place: every check of [`crate::load`] runs before
    /// the storage is touched, so on an error the agent is unchanged.
    pub fn load(&mut self, blob: &[u8]) -> Result<&Spec, Error> {
        crate::load::load_into(self, blob)?;
        Ok(&self.spec)
    }

    /// Replaces the agent by a seeded random initialisation for `spec` (see
    /// [`crate::init`]); the random-init fixtures and tests use it.
    pub fn init_random(&mut self, spec: &Spec, seed: u64) -> Result<(), Error> {
        spec.validate()?;
        spec.check_capacity(OBS, OBS, H, K, A)?;
        self.clear();
        crate::init::fill_random(
            spec,
            seed,
            layer_views_mut(&mut self.phi, &mut self.student, &mut self.teacher),
        )?;
        self.spec = *spec;
        Ok(())
    }

    /// φ(s), the target encoder's code for a student observation (the first `student_obs`
    /// values, or the active indices below it).
    pub fn embed(&self, obs: hgr_core::policy::Obs<'_>) -> Result<[f32; K], Error> {
        self.spec()?;
        Ok(self.phi.embed(obs)?)
    }

    /// The blob of this agent, written into `out`; returns its length.
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, Error> {
        crate::encode::encode(self.spec()?, &self.phi, &self.student, &self.teacher, out)
    }

    /// The blob of this agent in a new `Vec`.
    #[cfg(feature = "alloc")]
    pub fn to_vec(&self) -> Result<alloc::vec::Vec<u8>, Error> {
        crate::encode::to_vec(self.spec()?, &self.phi, &self.student, &self.teacher)
    }
}

#[cfg(test)]
mod tests {
    use hgr_core::policy::EncoderForm;

    use crate::Agent;
    use crate::spec::{Env, Spec};

    #[test]
    fn max_blob_len_bounds_the_largest_blob_an_agent_type_loads() {
        // `hgr-run`'s agent type at full capacity: 1008 inputs, hidden 64, K 8, 8 × 8 logits.
        type Cli = Agent<1008, 64, 8, 64>;
        let values = [0.5; 8];
        let full = Spec::new(
            Env::AntGather {
                student_obs: 1008,
                teacher_obs: 1008,
            },
            EncoderForm::Difference,
            64,
            8,
            u32::MAX,
            8,
            8,
            &values,
        )
        .unwrap();
        let len = crate::encode::encoded_len(&full).unwrap();
        assert!(len <= Cli::MAX_BLOB_LEN, "{len} > {}", Cli::MAX_BLOB_LEN);
        // The bound is tight up to the header and length slack.
        assert!(Cli::MAX_BLOB_LEN - len < 512 + 60, "{len}");
        // The figure `MAX_BLOB_BYTES`'s docs quote (`hgr-run` asserts it fits the cap).
        assert_eq!(Cli::MAX_BLOB_LEN, 830_560);
        let mut agent = std::boxed::Box::new(Cli::ZERO);
        agent.init_random(&full, 1).unwrap();
        let mut blob = std::vec![0; len];
        assert_eq!(agent.encode(&mut blob).unwrap(), len);
        let mut again = std::boxed::Box::new(Cli::ZERO);
        again.load(&blob).unwrap();
    }
}
