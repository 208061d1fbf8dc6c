//! Loading a blob into caller-owned storage.
//!
//! Two passes over the blob, none over a copy of it. The first decodes the preamble and the
//! header with postcard, walks the layers as borrowed byte slices, checks the CRC-32, the
//! trailing bytes, every size, every shape and every weight's finiteness. Only then does the
//! second pass zero the agent and stream each layer's weights, 4 bytes at a time, straight
//! into its matrix. No second agent, and no copy of a layer, ever exists on the stack.
use hgr_core::policy::EncoderForm;

use crate::Error;
use crate::crc32::crc32;
use crate::format::{EncoderV1, EnvV1, HeaderV1, LAYER_COUNT, MAGIC, Preamble, VERSION};
use crate::model::{Agent, layer_views_mut, storage_index};
use crate::spec::{Env, Spec};

/// A blob that passed every check: its spec and each layer's weight bytes.
#[derive(Debug)]
pub(crate) struct Checked<'a> {
    pub(crate) spec: Spec,
    pub(crate) layers: [&'a [u8]; LAYER_COUNT],
}

/// Maps a postcard error while reading `what`.
fn decode_error(e: postcard::Error, what: &'static str) -> Error {
    match e {
        postcard::Error::DeserializeUnexpectedEnd => Error::Truncated { what },
        _ => Error::Malformed { what },
    }
}

/// The spec a v1 header describes, validated.
fn spec_from_header(header: &HeaderV1) -> Result<Spec, Error> {
    let env = match header.env {
        EnvV1::MazeBase {
            width,
            height,
            task,
        } => Env::MazeBase {
            width,
            height,
            task,
        },
        EnvV1::AntGather {
            student_obs,
            teacher_obs,
        } => Env::AntGather {
            student_obs,
            teacher_obs,
        },
    };
    let encoder = match header.encoder {
        EncoderV1::TargetOnly => EncoderForm::TargetOnly,
        EncoderV1::Difference => EncoderForm::Difference,
    };
    let size = |v: u32| {
        usize::try_from(v).map_err(|_| Error::InvalidHeader {
            what: "a size does not fit this target's usize",
        })
    };
    Spec::new(
        env,
        encoder,
        size(header.hidden)?,
        size(header.k)?,
        header.t_teacher,
        size(header.heads)?,
        size(header.bins)?,
        &header.bin_values,
    )
}

/// Checks a blob completely without touching any agent (see the module docs for the order).
pub(crate) fn check(blob: &[u8]) -> Result<Checked<'_>, Error> {
    let Some(magic) = blob.get(..4) else {
        return Err(Error::Truncated { what: "preamble" });
    };
    if magic != MAGIC {
        let mut found = [0; 4];
        found.copy_from_slice(magic);
        return Err(Error::BadMagic { found });
    }
    let (preamble, rest) =
        postcard::take_from_bytes::<Preamble>(blob).map_err(|e| decode_error(e, "preamble"))?;
    if preamble.version != VERSION {
        return Err(Error::UnsupportedVersion {
            found: preamble.version,
            supported: VERSION,
        });
    }
    let (header, mut rest) =
        postcard::take_from_bytes::<HeaderV1>(rest).map_err(|e| decode_error(e, "header"))?;

    // Walk the layers the header lists, to find the checksum; their number and shapes are
    // checked after the checksum, so that a corrupt file is reported as corrupt.
    let mut layers: [&[u8]; LAYER_COUNT] = [&[]; LAYER_COUNT];
    for slot in layers.iter_mut().take(header.layers.len()) {
        let (bytes, after) =
            postcard::take_from_bytes::<&[u8]>(rest).map_err(|e| decode_error(e, "layer"))?;
        *slot = bytes;
        rest = after;
    }
    let body_len = blob.len() - rest.len();
    let Some(stored) = rest.get(..4) else {
        return Err(Error::Truncated { what: "checksum" });
    };
    let stored = u32::from_le_bytes([stored[0], stored[1], stored[2], stored[3]]);
    let computed = crc32(blob.get(..body_len).unwrap_or(&[]));
    if stored != computed {
        return Err(Error::Checksum { stored, computed });
    }
    if rest.len() > 4 {
        return Err(Error::TrailingBytes {
            count: rest.len() - 4,
        });
    }

    let spec = spec_from_header(&header)?;
    if header.layers.len() != LAYER_COUNT {
        return Err(Error::LayerCount {
            expected: LAYER_COUNT,
            found: header.layers.len(),
        });
    }
    for (index, ((&(id, rows, cols), listed), bytes)) in spec
        .layer_shapes()
        .iter()
        .zip(&header.layers)
        .zip(&layers)
        .enumerate()
    {
        if listed.id != id {
            return Err(Error::LayerIdMismatch {
                index,
                expected: id,
                found: listed.id,
            });
        }
        if listed.rows != rows || listed.cols != cols {
            return Err(Error::ShapeMismatch {
                layer: id,
                expected: (rows, cols),
                found: (listed.rows, listed.cols),
            });
        }
        // `validate` made sure this product fits.
        let expected = rows as usize * cols as usize * 4;
        if bytes.len() != expected {
            return Err(Error::LayerLength {
                layer: id,
                expected,
                found: bytes.len(),
            });
        }
        for (index, chunk) in bytes.chunks_exact(4).enumerate() {
            let v = f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
            if !v.is_finite() {
                return Err(Error::NonFiniteWeight {
                    layer: Some(id),
                    index,
                });
            }
        }
    }
    Ok(Checked { spec, layers })
}

/// Checks a blob and returns its spec, without loading it anywhere (for tools that pick an
/// agent type from the header, like `hgr-run`).
pub fn inspect(blob: &[u8]) -> Result<Spec, Error> {
    check(blob).map(|c| c.spec)
}

/// Loads a blob into `agent` (see [`Agent::load`]).
pub(crate) fn load_into<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    agent: &mut Agent<OBS, H, K, A>,
    blob: &[u8],
) -> Result<(), Error> {
    let checked = check(blob)?;
    checked.spec.check_capacity(OBS, OBS, H, K, A)?;
    agent.clear();
    let shapes = checked.spec.layer_shapes();
    let views = layer_views_mut(&mut agent.phi, &mut agent.student, &mut agent.teacher);
    for (((storage, rows_cap), (id, rows, _)), bytes) in
        views.into_iter().zip(shapes).zip(checked.layers)
    {
        let rows = rows as usize;
        // The wire is column-major over the actual shape: weight `n` is row `n % rows` of
        // column `n / rows`.
        for (n, chunk) in bytes.chunks_exact(4).enumerate() {
            let index = storage_index(storage.len(), rows_cap, n % rows, n / rows);
            let Some(slot) = index.and_then(|i| storage.get_mut(i)) else {
                // Unreachable after `check_capacity`; reported rather than assumed (the
                // agent is then cleared, not half-loaded with a valid spec).
                return Err(Error::CapacityExceeded {
                    what: id.name(),
                    needed: n + 1,
                    capacity: storage.len(),
                });
            };
            *slot = f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
        }
    }
    agent.spec = checked.spec;
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::string::ToString;
    use std::vec::Vec;

    use super::*;
    use crate::format::{LAYERS_V1, LayerId};

    /// The committed tiny blob (`FORMAT.md` walks through its bytes).
    const TINY: &[u8] = include_bytes!("../../fixtures/v1/tiny.hgrb");

    /// Recomputes the trailing CRC-32 after an edit, so the edit reaches the checks behind it.
    fn fix_crc(blob: &mut [u8]) {
        let n = blob.len() - 4;
        let crc = crc32(&blob[..n]);
        blob[n..].copy_from_slice(&crc.to_le_bytes());
    }

    fn edited(edit: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
        let mut blob = TINY.to_vec();
        edit(&mut blob);
        fix_crc(&mut blob);
        blob
    }

    #[test]
    fn a_wrong_layer_id_is_named() {
        // Layer 2 (student.w1, 2×2) listed with phi.l1's tag 0: its shape is right, its id
        // is not. The shapes start at byte 24, three bytes each.
        assert_eq!(TINY[30..33], [2, 2, 2]);
        let blob = edited(|b| b[30] = 0);
        let e = inspect(&blob).unwrap_err();
        assert_eq!(
            e.to_string(),
            "layer 2 has id `phi.l1`, expected `student.w1`"
        );
        assert_eq!(
            e,
            Error::LayerIdMismatch {
                index: 2,
                expected: LayerId::StudentW1,
                found: LayerId::PhiL1
            }
        );
        // Every other id at every position is named the same way.
        for (index, &expected) in LAYERS_V1.iter().enumerate() {
            for found in LAYERS_V1.into_iter().filter(|&id| id != expected) {
                let blob = edited(|b| b[24 + 3 * index] = found as u8);
                assert_eq!(
                    inspect(&blob),
                    Err(Error::LayerIdMismatch {
                        index,
                        expected,
                        found
                    })
                );
            }
        }
    }

    #[test]
    fn the_v1_layer_order_is_the_wire_order() {
        let spec = Spec::maze_base(7, 7, Some(3)).unwrap();
        let ids: [_; LAYER_COUNT] = spec.layer_shapes().map(|(id, _, _)| id);
        assert_eq!(ids, LAYERS_V1);
    }
}
