//! Seeded random initialisation: the random-init fixtures (`fixtures/*-random`) and tests.
//!
//! Every weight of a layer with `fan_in` columns is uniform in `±1/√fan_in` (PyTorch's
//! default for `nn.Linear`), drawn column-major from its own PCG32 stream
//! `Pcg32::for_stream(seed, layer)`, so each layer's weights depend only on the seed and
//! the layer's position. The teacher's log-std starts at 0, as in the paper.
use hgr_core::rng::Pcg32;

use crate::Error;
use crate::format::{LAYER_COUNT, LayerId};
use crate::model::{LayerViewMut, storage_index};
use crate::spec::Spec;

/// Fills the actual shape of each layer (the storage must be zero outside it).
pub(crate) fn fill_random(
    spec: &Spec,
    seed: u64,
    views: [LayerViewMut<'_>; LAYER_COUNT],
) -> Result<(), Error> {
    for (stream, ((storage, rows_cap), (id, rows, cols))) in
        views.into_iter().zip(spec.layer_shapes()).enumerate()
    {
        if id == LayerId::TeacherLogStd {
            continue;
        }
        let (rows, cols) = (rows as usize, cols as usize);
        let mut rng = Pcg32::for_stream(seed, stream as u64);
        // `sqrtf` is correctly rounded on every target, so the bound is the same bits.
        let bound = 1.0 / libm::sqrtf(cols as f32);
        for col in 0..cols {
            for row in 0..rows {
                let len = storage.len();
                let slot = storage_index(len, rows_cap, row, col)
                    .and_then(|i| storage.get_mut(i))
                    .ok_or(Error::CapacityExceeded {
                        what: id.name(),
                        needed: col * rows_cap + row + 1,
                        capacity: len,
                    })?;
                *slot = (2.0 * rng.next_f32() - 1.0) * bound;
            }
        }
    }
    Ok(())
}
