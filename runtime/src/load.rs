//! Loading a blob into caller-owned storage.
//!
//! Two passes over the blob, none over a copy of it. The first decodes the preamble and the
//! header, walks the layers as borrowed byte slices, checks the CRC-32, the trailing bytes,
//! that every value had its one canonical byte form, every size, every shape and every
//! weight's finiteness. Only then does the second pass zero the agent and stream each
//! layer's weights, 4 bytes at a time, straight into its matrix. No second agent, and no
//! copy of a layer, ever exists on the stack.
//!
//! The decoder is written here rather than postcard's, which accepts over-long varints
//! (`81 00` for `1`), so that exactly one byte form loads for each agent: load, then encode,
//! gives back the input bytes.
use hgr_core::policy::EncoderForm;

use crate::Error;
use crate::crc32::crc32;
use crate::format::{
    EncoderV1, EnvV1, HeaderV1, LAYER_COUNT, LayerId, LayerShapeV1, MAGIC, MAX_BIN_VALUES, VERSION,
};
use crate::model::{Agent, layer_views_mut, storage_index};
use crate::spec::{Env, Spec};

/// A blob that passed every check: its spec and each layer's weight bytes.
#[derive(Debug)]
pub(crate) struct Checked<'a> {
    pub(crate) spec: Spec,
    pub(crate) layers: [&'a [u8]; LAYER_COUNT],
}

/// A cursor that decodes postcard's encodings (`FORMAT.md`) from the front of a blob.
///
/// A value in a non-canonical form (an over-long varint, an `Option` byte other than 0 or 1)
/// is decoded all the same, so that the walk reaches the checksum, and the first one is kept
/// for [`check`] to report once the checksum has passed: a corrupt file is reported as
/// corrupt.
struct Reader<'a> {
    rest: &'a [u8],
    /// The part being read, for [`Error::Truncated`] and [`Error::Malformed`].
    part: &'static str,
    /// The first value met in a non-canonical form.
    non_canonical: Option<Error>,
}

impl<'a> Reader<'a> {
    /// The next `n` bytes.
    fn take(&mut self, n: usize) -> Result<&'a [u8], Error> {
        if self.rest.len() < n {
            return Err(Error::Truncated { what: self.part });
        }
        let (head, tail) = self.rest.split_at(n);
        self.rest = tail;
        Ok(head)
    }

    /// One raw byte (a `u8`).
    fn byte(&mut self) -> Result<u8, Error> {
        let b = self.take(1)?;
        Ok(b.first().copied().unwrap_or(0))
    }

    /// A little-endian `f32`.
    fn f32(&mut self) -> Result<f32, Error> {
        let mut bytes = [0; 4];
        bytes.copy_from_slice(self.take(4)?);
        Ok(f32::from_le_bytes(bytes))
    }

    /// Keeps `e` if it is the first non-canonical form met.
    fn note(&mut self, e: Error) {
        self.non_canonical.get_or_insert(e);
    }

    /// An unsigned LEB128 varint of at most 32 bits (at most 5 bytes, the fifth holding 4
    /// bits). A final `0x00` after a continuation byte is over-long, hence non-canonical.
    fn varint(&mut self, field: &'static str, layer: Option<usize>) -> Result<u32, Error> {
        let mut value = 0u32;
        for i in 0..5 {
            let b = self.byte()?;
            value |= u32::from(b & 0x7F) << (7 * i);
            if b & 0x80 == 0 {
                if i == 4 && b > 0x0F {
                    break;
                }
                if i > 0 && b == 0 {
                    self.note(Error::NonCanonicalVarint { field, layer });
                }
                return Ok(value);
            }
        }
        Err(Error::Malformed { what: self.part })
    }

    /// A varint that counts bytes or items.
    fn len(&mut self, field: &'static str, layer: Option<usize>) -> Result<usize, Error> {
        let n = self.varint(field, layer)?;
        usize::try_from(n).map_err(|_| Error::Malformed { what: self.part })
    }

    /// An `Option<u8>`: `0`, or `1` then the byte.
    fn option_u8(&mut self, field: &'static str) -> Result<Option<u8>, Error> {
        match self.byte()? {
            0 => Ok(None),
            1 => Ok(Some(self.byte()?)),
            found => {
                self.note(Error::NonCanonicalOption { field, found });
                Ok(Some(self.byte()?))
            }
        }
    }

    /// The v1 header after the preamble, in `FORMAT.md`'s order.
    fn header(&mut self) -> Result<HeaderV1, Error> {
        let malformed = Error::Malformed { what: self.part };
        let env = match self.varint("env", None)? {
            0 => EnvV1::MazeBase {
                width: self.byte()?,
                height: self.byte()?,
                task: self.option_u8("task")?,
            },
            1 => EnvV1::AntGather {
                student_obs: self.varint("student_obs", None)?,
                teacher_obs: self.varint("teacher_obs", None)?,
            },
            _ => return Err(malformed),
        };
        let encoder = match self.varint("encoder", None)? {
            0 => EncoderV1::TargetOnly,
            1 => EncoderV1::Difference,
            2 => EncoderV1::TargetOnlyRelative,
            3 => EncoderV1::DifferenceRelative,
            4 => EncoderV1::TargetOnlyXy,
            5 => EncoderV1::DifferenceXy,
            _ => return Err(malformed),
        };
        let hidden = self.varint("hidden", None)?;
        let k = self.varint("k", None)?;
        let t_teacher = self.varint("t_teacher", None)?;
        let heads = self.varint("heads", None)?;
        let bins = self.varint("bins", None)?;
        let n = self.len("bin_values.len", None)?;
        if n > MAX_BIN_VALUES {
            return Err(malformed);
        }
        let mut bin_values = heapless::Vec::new();
        for _ in 0..n {
            bin_values.push(self.f32()?).map_err(|_| malformed)?;
        }
        let n = self.len("layers.len", None)?;
        if n > LAYER_COUNT {
            return Err(malformed);
        }
        let mut layers = heapless::Vec::new();
        for layer in 0..n {
            let tag = self.varint("id", Some(layer))?;
            let id = usize::try_from(tag)
                .ok()
                .and_then(LayerId::from_tag)
                .ok_or(malformed)?;
            let rows = self.varint("rows", Some(layer))?;
            let cols = self.varint("cols", Some(layer))?;
            layers
                .push(LayerShapeV1 { id, rows, cols })
                .map_err(|_| malformed)?;
        }
        Ok(HeaderV1 {
            env,
            encoder,
            hidden,
            k,
            t_teacher,
            heads,
            bins,
            bin_values,
            layers,
        })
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
    let (encoder, relative, xy) = match header.encoder {
        EncoderV1::TargetOnly => (EncoderForm::TargetOnly, false, false),
        EncoderV1::Difference => (EncoderForm::Difference, false, false),
        EncoderV1::TargetOnlyRelative => (EncoderForm::TargetOnly, true, false),
        EncoderV1::DifferenceRelative => (EncoderForm::Difference, true, false),
        EncoderV1::TargetOnlyXy => (EncoderForm::TargetOnly, false, true),
        EncoderV1::DifferenceXy => (EncoderForm::Difference, false, true),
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
    .and_then(|spec| spec.with_relative_codes(relative).with_xy_goals(xy))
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
    let mut r = Reader {
        rest: blob.get(4..).unwrap_or(&[]),
        part: "preamble",
        non_canonical: None,
    };
    let version = r.varint("version", None)?;
    if version != VERSION {
        return Err(Error::UnsupportedVersion {
            found: version,
            supported: VERSION,
        });
    }
    r.part = "header";
    let header = r.header()?;

    // Walk the layers the header lists, to find the checksum; their number and shapes are
    // checked after the checksum, so that a corrupt file is reported as corrupt.
    r.part = "layer";
    let mut layers: [&[u8]; LAYER_COUNT] = [&[]; LAYER_COUNT];
    for (layer, slot) in layers.iter_mut().enumerate().take(header.layers.len()) {
        let n = r.len("weights.len", Some(layer))?;
        *slot = r.take(n)?;
    }
    let rest = r.rest;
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
    if let Some(e) = r.non_canonical {
        return Err(e);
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
mod tests;
