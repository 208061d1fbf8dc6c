//! The loader's refusals of non-canonical and mislabelled blobs.
use std::string::ToString;
use std::vec::Vec;

use super::*;
use crate::format::{LAYERS_V1, LayerId};

/// The committed tiny blob (`FORMAT.md` walks through its bytes).
const TINY: &[u8] = include_bytes!("../../../fixtures/v1/tiny.hgrb");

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

/// `blob` with the varint ending at byte `at` written one byte longer: its last byte
/// continued (`| 0x80`) into a final `0x00`. Same value, another byte form.
fn overlong(blob: &[u8], at: usize) -> Vec<u8> {
    assert_eq!(blob[at] & 0x80, 0, "byte {at} does not end a varint");
    let mut b = blob.to_vec();
    b[at] |= 0x80;
    b.insert(at + 1, 0);
    fix_crc(&mut b);
    b
}

/// Every varint of the tiny blob: the byte that ends it, its field and its layer.
fn tiny_varints() -> Vec<(usize, &'static str, Option<usize>)> {
    let mut v = std::vec![(4, "version", None), (5, "env", None)];
    v.extend([(6, "student_obs", None), (7, "teacher_obs", None)]);
    v.push((8, "encoder", None));
    for (i, field) in ["hidden", "k", "t_teacher", "heads", "bins"]
        .iter()
        .enumerate()
    {
        v.push((9 + i, field, None));
    }
    // Two bin values (8 bytes) follow their length.
    v.extend([(14, "bin_values.len", None), (23, "layers.len", None)]);
    for layer in 0..LAYER_COUNT {
        for (i, field) in ["id", "rows", "cols"].iter().enumerate() {
            v.push((24 + 3 * layer + i, field, Some(layer)));
        }
    }
    // The weights start after the 60-byte header, each a 1-byte length then the bytes.
    let mut at = 60;
    for layer in 0..LAYER_COUNT {
        v.push((at, "weights.len", Some(layer)));
        at += 1 + usize::from(TINY[at]);
    }
    assert_eq!(at + 4, TINY.len());
    v
}

#[test]
fn an_overlong_version_is_refused() {
    // `81 00` is version 1 in two bytes.
    let blob = overlong(TINY, 4);
    assert_eq!(blob[4..6], [0x81, 0x00]);
    assert_eq!(
        inspect(&blob).unwrap_err().to_string(),
        "non-canonical varint in `version` (a blob has exactly one byte form)"
    );
    assert_eq!(
        inspect(&blob),
        Err(Error::NonCanonicalVarint {
            field: "version",
            layer: None
        })
    );
    // Behind a wrong checksum, the file is reported as corrupt.
    let mut corrupt = blob;
    let n = corrupt.len();
    corrupt[n - 1] ^= 1;
    assert!(matches!(inspect(&corrupt), Err(Error::Checksum { .. })));
}

#[test]
fn an_overlong_layer_length_is_refused() {
    // phi.l1's 16 weight bytes, length `90 00` instead of `10`.
    let blob = overlong(TINY, 60);
    assert_eq!(blob[60..62], [0x90, 0x00]);
    assert_eq!(
        inspect(&blob).unwrap_err().to_string(),
        "non-canonical varint in `weights.len` of layer 0 (a blob has exactly one byte form)"
    );
    assert_eq!(
        inspect(&blob),
        Err(Error::NonCanonicalVarint {
            field: "weights.len",
            layer: Some(0)
        })
    );
}

#[test]
fn every_overlong_varint_of_the_tiny_blob_is_refused_and_named() {
    for (at, field, layer) in tiny_varints() {
        let mut text = std::format!("non-canonical varint in `{field}`");
        if let Some(layer) = layer {
            text += &std::format!(" of layer {layer}");
        }
        text += " (a blob has exactly one byte form)";
        // One to four needless bytes: a u32 varint has at most five.
        let mut blob = TINY.to_vec();
        let mut end = at;
        for extra in 1..=4 {
            blob = overlong(&blob, end);
            end += 1;
            let got = inspect(&blob).map_err(|e| e.to_string());
            assert_eq!(got, Err(text.clone()), "byte {at}, {extra} extra");
        }
        // A sixth byte is past any u32.
        assert_eq!(
            inspect(&overlong(&blob, end)).map(|_| ()),
            Err(Error::Malformed {
                what: if at < 5 {
                    "preamble"
                } else if at < 60 {
                    "header"
                } else {
                    "layer"
                }
            }),
            "byte {at}"
        );
    }
}

/// A small MazeBase blob that records task 2: `[magic, version, env tag 0, width,
/// height, Some = 1, task, ...]`.
fn maze_blob() -> Vec<u8> {
    let spec = Spec::new(
        Env::MazeBase {
            width: 5,
            height: 5,
            task: Some(2),
        },
        EncoderForm::TargetOnly,
        2,
        1,
        3,
        1,
        crate::spec::MAZE_ACTIONS,
        &[],
    )
    .unwrap();
    let mut agent = std::boxed::Box::new(Agent::<175, 2, 1, 6>::ZERO);
    agent.init_random(&spec, 7).unwrap();
    let mut blob = std::vec![0; crate::encode::encoded_len(&spec).unwrap()];
    agent.encode(&mut blob).unwrap();
    assert_eq!(blob[5..10], [0, 5, 5, 1, 2]);
    blob
}

#[test]
fn an_option_byte_other_than_0_or_1_is_refused() {
    for byte in 2..=255 {
        let mut blob = maze_blob();
        blob[8] = byte;
        fix_crc(&mut blob);
        assert_eq!(
            inspect(&blob).unwrap_err().to_string(),
            std::format!(
                "non-canonical Option byte {byte:#04x} in `task`: it must be 0 (none) or 1 (some)"
            )
        );
        assert_eq!(
            inspect(&blob),
            Err(Error::NonCanonicalOption {
                field: "task",
                found: byte
            })
        );
    }
    // `None` and `Some` both load.
    let mut none = maze_blob();
    none[8] = 0;
    none.remove(9);
    fix_crc(&mut none);
    assert!(inspect(&none).is_ok());
    assert!(inspect(&maze_blob()).is_ok());
}

#[test]
fn the_v1_layer_order_is_the_wire_order() {
    let spec = Spec::maze_base(7, 7, Some(3)).unwrap();
    let ids: [_; LAYER_COUNT] = spec.layer_shapes().map(|(id, _, _)| id);
    assert_eq!(ids, LAYERS_V1);
}
