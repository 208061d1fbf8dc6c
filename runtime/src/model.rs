//! The agent's storage: the [`Agent`] struct and its aliases, the methods that only touch
//! its storage, and the layer views that the loader, the encoder and the initialiser use.
//!
//! `load`, `encode` and `init` build on this module, and [`crate::agent`] (these items'
//! public path, whose docs explain the zero-padded capacity layout) builds on all four,
//! adding the methods that call them; so the imports point one way.
use hgr_core::policy::{Phi, Student, Teacher};

use crate::Error;
use crate::format::{LAYER_COUNT, LAYERS_V1, LayerId, MAX_HEADER};
use crate::spec::Spec;

/// A deployed hierarchical agent with capacities `OBS` (observation values, student and
/// teacher), `H` (hidden width), `K` (code size) and `A` (logits).
///
/// It is large (the 9×9 MazeBase agent is about 435 KiB), so it lives in storage the caller
/// owns: a `static` initialised with [`Agent::ZERO`] on a device, or [`Agent::boxed`] on a
/// host. [`Agent::load`] fills it from a blob in place.
#[derive(Debug, Clone, PartialEq)]
pub struct Agent<const OBS: usize, const H: usize, const K: usize, const A: usize> {
    pub(crate) spec: Spec,
    pub(crate) phi: Phi<OBS, H, K>,
    pub(crate) student: Student<OBS, H, K, A>,
    pub(crate) teacher: Teacher<OBS, H, K>,
}

/// The paper's 7×7 MazeBase agent: observation 7·7·7 = 343, hidden 64, K 8, 6 actions.
pub type Maze7Agent = Agent<343, 64, 8, 6>;
/// The paper's 9×9 MazeBase agent: observation 9·9·7 = 567, hidden 64, K 8, 6 actions.
pub type Maze9Agent = Agent<567, 64, 8, 6>;
/// The paper's AntGather agent: teacher observation 145 (student 125), hidden 64, K 8,
/// 8 heads × 5 bins.
pub type AntGatherAgent = Agent<145, 64, 8, 40>;

/// One layer's weights as capacity storage: the column-major slice and its row capacity.
pub(crate) type LayerView<'a> = (&'a [f32], usize);
/// One layer's weights as mutable capacity storage.
pub(crate) type LayerViewMut<'a> = (&'a mut [f32], usize);

/// The v1 layers of a φ, student and teacher, in wire order. The student's and teacher's
/// observation capacities may differ (the trainer's AntGather nets are 125 and 145 wide).
pub(crate) fn layer_views<
    'a,
    const SO: usize,
    const TO: usize,
    const H: usize,
    const K: usize,
    const A: usize,
>(
    phi: &'a Phi<SO, H, K>,
    student: &'a Student<SO, H, K, A>,
    teacher: &'a Teacher<TO, H, K>,
) -> [LayerView<'a>; LAYER_COUNT] {
    [
        (phi.l1.as_slice(), H),
        (phi.l2.as_slice(), K),
        (student.w1.as_slice(), H),
        (student.w2.as_slice(), H),
        (student.wg.as_slice(), H),
        (student.pi.as_slice(), A),
        (student.v.as_slice(), 1),
        (teacher.l1.as_slice(), H),
        (teacher.l2.as_slice(), H),
        (teacher.mean.as_slice(), K),
        (teacher.v.as_slice(), 1),
        (&teacher.log_std[..], K),
    ]
}

/// [`layer_views`], mutably.
pub(crate) fn layer_views_mut<
    'a,
    const SO: usize,
    const TO: usize,
    const H: usize,
    const K: usize,
    const A: usize,
>(
    phi: &'a mut Phi<SO, H, K>,
    student: &'a mut Student<SO, H, K, A>,
    teacher: &'a mut Teacher<TO, H, K>,
) -> [LayerViewMut<'a>; LAYER_COUNT] {
    [
        (phi.l1.as_mut_slice(), H),
        (phi.l2.as_mut_slice(), K),
        (student.w1.as_mut_slice(), H),
        (student.w2.as_mut_slice(), H),
        (student.wg.as_mut_slice(), H),
        (student.pi.as_mut_slice(), A),
        (student.v.as_mut_slice(), 1),
        (teacher.l1.as_mut_slice(), H),
        (teacher.l2.as_mut_slice(), H),
        (teacher.mean.as_mut_slice(), K),
        (teacher.v.as_mut_slice(), 1),
        (&mut teacher.log_std[..], K),
    ]
}

/// The storage index of weight `(row, col)` of a layer with row capacity `rows_cap`, if the
/// storage has it.
pub(crate) fn storage_index(len: usize, rows_cap: usize, row: usize, col: usize) -> Option<usize> {
    let i = col.checked_mul(rows_cap)?.checked_add(row)?;
    (row < rows_cap && i < len).then_some(i)
}

impl<const OBS: usize, const H: usize, const K: usize, const A: usize> Agent<OBS, H, K, A> {
    /// An agent with nothing loaded and every weight zero; usable in a `static` initialiser,
    /// so a device keeps the agent in `.bss`/`.data` and never builds it on the stack.
    pub const ZERO: Self = Agent {
        spec: Spec::EMPTY,
        phi: Phi::ZERO,
        student: Student::ZERO,
        teacher: Teacher::ZERO,
    };

    /// An upper bound on the length of any blob this agent type can load: every layer at
    /// full capacity, each with a 5-byte length, after the largest possible header.
    pub const MAX_BLOB_LEN: usize = {
        let floats = 3 * H * OBS + 2 * H * H + A * H + 3 * K * H + 2 * H + K;
        MAX_HEADER + 4 * floats + 5 * LAYER_COUNT + 4
    };

    /// An agent with nothing loaded, on the heap.
    ///
    /// `Box::new` of a constant: optimised builds write it straight into the allocation;
    /// an unoptimised build may pass it through the stack once (435 KiB for the 9×9 agent),
    /// which the main thread's stack holds. Avoiding that would need `unsafe`
    /// (`Box::new_zeroed`), which this crate forbids.
    #[cfg(feature = "alloc")]
    #[must_use]
    pub fn boxed() -> alloc::boxed::Box<Self> {
        alloc::boxed::Box::new(Self::ZERO)
    }

    /// The loaded agent's spec, or [`Error::NotLoaded`].
    pub fn spec(&self) -> Result<&Spec, Error> {
        if self.spec == Spec::EMPTY {
            Err(Error::NotLoaded)
        } else {
            Ok(&self.spec)
        }
    }

    /// φ (capacity-sized; see [`crate::agent`] for how padding behaves).
    #[must_use]
    pub const fn phi(&self) -> &Phi<OBS, H, K> {
        &self.phi
    }

    /// The student.
    #[must_use]
    pub const fn student(&self) -> &Student<OBS, H, K, A> {
        &self.student
    }

    /// The teacher.
    #[must_use]
    pub const fn teacher(&self) -> &Teacher<OBS, H, K> {
        &self.teacher
    }

    /// Zeroes every weight and forgets the spec, without building a second agent.
    pub fn clear(&mut self) {
        for (storage, _) in layer_views_mut(&mut self.phi, &mut self.student, &mut self.teacher) {
            storage.fill(0.0);
        }
        self.spec = Spec::EMPTY;
    }

    /// The weight `(row, col)` of a layer in the loaded agent, if inside the actual shape.
    #[must_use]
    pub fn weight(&self, layer: LayerId, row: usize, col: usize) -> Option<f32> {
        let spec = self.spec().ok()?;
        let position = LAYERS_V1.iter().position(|&l| l == layer)?;
        let (_, rows, cols) = spec.layer_shapes()[position];
        if row >= rows as usize || col >= cols as usize {
            return None;
        }
        let (storage, rows_cap) = layer_views(&self.phi, &self.student, &self.teacher)[position];
        storage
            .get(storage_index(storage.len(), rows_cap, row, col)?)
            .copied()
    }
}
