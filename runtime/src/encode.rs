//! Writing a blob: the encoder the trainer calls at export time.
//!
//! The header goes through postcard; each layer is written as postcard writes a byte slice
//! (a LEB128 varint length, then the bytes), the weights column-major over the layer's
//! actual shape as little-endian `f32`, so nothing but the output buffer ever holds a copy.
//! The loader reads those layers back with postcard itself, which the round-trip tests pin.
use hgr_core::policy::{EncoderForm, Phi, Student, Teacher};

use crate::Error;
use crate::crc32::Crc32;
use crate::format::{
    EncoderV1, EnvV1, HeaderV1, LayerShapeV1, MAGIC, MAX_HEADER, Preamble, VERSION,
};
use crate::model::{layer_views, storage_index};
use crate::spec::{Env, Spec};

/// The v1 header of `spec`.
fn header(spec: &Spec) -> Result<HeaderV1, Error> {
    let env = match spec.env() {
        Env::MazeBase {
            width,
            height,
            task,
        } => EnvV1::MazeBase {
            width,
            height,
            task,
        },
        Env::AntGather {
            student_obs,
            teacher_obs,
        } => EnvV1::AntGather {
            student_obs,
            teacher_obs,
        },
    };
    // `Spec::validate` refuses relative x-y subgoals, so the pair never has both.
    let encoder = match (spec.encoder(), spec.relative_codes(), spec.xy_goals()) {
        (EncoderForm::TargetOnly, _, true) => EncoderV1::TargetOnlyXy,
        (EncoderForm::Difference, _, true) => EncoderV1::DifferenceXy,
        (EncoderForm::TargetOnly, false, false) => EncoderV1::TargetOnly,
        (EncoderForm::Difference, false, false) => EncoderV1::Difference,
        (EncoderForm::TargetOnly, true, false) => EncoderV1::TargetOnlyRelative,
        (EncoderForm::Difference, true, false) => EncoderV1::DifferenceRelative,
    };
    let wire = |n: usize| {
        u32::try_from(n).map_err(|_| Error::InvalidHeader {
            what: "a size does not fit 32 bits",
        })
    };
    let mut bin_values = heapless::Vec::new();
    bin_values
        .extend_from_slice(spec.bin_values())
        .map_err(|_| Error::CapacityExceeded {
            what: "bin values",
            needed: spec.bin_values().len(),
            capacity: crate::format::MAX_BIN_VALUES,
        })?;
    let mut layers = heapless::Vec::new();
    for (id, rows, cols) in spec.layer_shapes() {
        // The vector holds exactly LAYER_COUNT shapes.
        let _ = layers.push(LayerShapeV1 { id, rows, cols });
    }
    Ok(HeaderV1 {
        env,
        encoder,
        hidden: wire(spec.hidden())?,
        k: wire(spec.k())?,
        t_teacher: spec.t_teacher(),
        heads: wire(spec.heads())?,
        bins: wire(spec.bins())?,
        bin_values,
        layers,
    })
}

/// Bytes of a LEB128 varint of `n` (postcard's length encoding).
fn varint_len(mut n: usize) -> usize {
    let mut len = 1;
    while n >= 0x80 {
        n >>= 7;
        len += 1;
    }
    len
}

/// The encoded preamble and header, in a stack buffer (they are a few hundred bytes).
fn head_bytes(spec: &Spec, buf: &mut [u8; MAX_HEADER]) -> Result<usize, Error> {
    let preamble = Preamble {
        magic: MAGIC,
        version: VERSION,
    };
    let header = header(spec)?;
    let overflow = |_| Error::InvalidHeader {
        what: "header does not fit the encoder's buffer",
    };
    let n = postcard::to_slice(&preamble, &mut buf[..])
        .map_err(overflow)?
        .len();
    let m = postcard::to_slice(&header, &mut buf[n..])
        .map_err(overflow)?
        .len();
    Ok(n + m)
}

/// The exact length of the blob of an agent with this spec.
pub fn encoded_len(spec: &Spec) -> Result<usize, Error> {
    spec.validate()?;
    let mut buf = [0; MAX_HEADER];
    let mut len = head_bytes(spec, &mut buf)?;
    for (_, rows, cols) in spec.layer_shapes() {
        let bytes = rows as usize * cols as usize * 4;
        len += varint_len(bytes) + bytes;
    }
    Ok(len + 4)
}

/// A cursor over the output buffer.
struct Out<'a> {
    buf: &'a mut [u8],
    pos: usize,
}

impl Out<'_> {
    fn put(&mut self, bytes: &[u8]) {
        // The caller checked the total length up front, so this always fits; `get_mut`
        // keeps an encoder bug from being a panic.
        if let Some(dst) = self.buf.get_mut(self.pos..self.pos + bytes.len()) {
            dst.copy_from_slice(bytes);
        }
        self.pos += bytes.len();
    }

    fn put_varint(&mut self, mut n: usize) {
        while n >= 0x80 {
            self.put(&[(n as u8 & 0x7F) | 0x80]);
            n >>= 7;
        }
        self.put(&[n as u8]);
    }
}

/// Encodes φ, student and teacher under `spec` into `out`; returns the blob's length.
///
/// The networks may be larger than `spec` says (capacity storage); only each layer's
/// `rows × cols` corner is written. A NaN or infinite weight is refused, so an exported
/// blob always loads.
pub fn encode<const SO: usize, const TO: usize, const H: usize, const K: usize, const A: usize>(
    spec: &Spec,
    phi: &Phi<SO, H, K>,
    student: &Student<SO, H, K, A>,
    teacher: &Teacher<TO, H, K>,
    out: &mut [u8],
) -> Result<usize, Error> {
    let needed = encoded_len(spec)?;
    spec.check_capacity(SO, TO, H, K, A)?;
    if out.len() < needed {
        return Err(Error::BufferTooSmall {
            needed,
            available: out.len(),
        });
    }
    let mut head = [0; MAX_HEADER];
    let head_len = head_bytes(spec, &mut head)?;
    let mut w = Out { buf: out, pos: 0 };
    w.put(&head[..head_len]);
    let views = layer_views(phi, student, teacher);
    for ((storage, rows_cap), (id, rows, cols)) in views.into_iter().zip(spec.layer_shapes()) {
        let (rows, cols) = (rows as usize, cols as usize);
        w.put_varint(rows * cols * 4);
        for col in 0..cols {
            for row in 0..rows {
                let index = col * rows + row;
                let v = storage_index(storage.len(), rows_cap, row, col)
                    .and_then(|i| storage.get(i))
                    .copied()
                    .ok_or(Error::CapacityExceeded {
                        what: id.name(),
                        needed: index + 1,
                        capacity: storage.len(),
                    })?;
                if !v.is_finite() {
                    return Err(Error::NonFiniteWeight {
                        layer: Some(id),
                        index,
                    });
                }
                w.put(&v.to_le_bytes());
            }
        }
    }
    let mut crc = Crc32::new();
    crc.update(w.buf.get(..w.pos).unwrap_or(&[]));
    w.put(&crc.finish().to_le_bytes());
    debug_assert_eq!(w.pos, needed);
    Ok(w.pos)
}

/// [`encode`] into a new `Vec` of exactly the blob's length.
#[cfg(feature = "alloc")]
pub fn to_vec<const SO: usize, const TO: usize, const H: usize, const K: usize, const A: usize>(
    spec: &Spec,
    phi: &Phi<SO, H, K>,
    student: &Student<SO, H, K, A>,
    teacher: &Teacher<TO, H, K>,
) -> Result<alloc::vec::Vec<u8>, Error> {
    let mut out = alloc::vec![0; encoded_len(spec)?];
    let n = encode(spec, phi, student, teacher, &mut out)?;
    out.truncate(n);
    Ok(out)
}
