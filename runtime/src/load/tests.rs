//! The loader's refusals of non-canonical and mislabelled blobs, and the round-trip
//! identity (load, then encode, gives back the input bytes) as property tests.
use std::boxed::Box;
use std::string::ToString;
use std::vec::Vec;

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

use super::*;
use crate::format::{LAYERS_V1, LayerId};
use crate::model::layer_views_mut;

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

/// A proptest runner with a fixed seed, so a failure always reproduces.
fn runner(cases: u32) -> TestRunner {
    TestRunner::new_with_rng(
        Config {
            cases,
            ..Config::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &[31; 32]),
    )
}

/// Storage for every spec [`specs`] makes: MazeBase up to 6×6 (252 inputs), hidden 6, K 3,
/// 12 logits.
type Small = Agent<252, 6, 3, 12>;

/// Valid specs of every shape: both environments (a MazeBase task or none), both encoders
/// (absolute or relative codes), small sizes, any T_Tea (varints of one to five bytes) and
/// any finite bin values.
fn specs() -> impl Strategy<Value = Spec> {
    let maze = (5u8..=6, 5u8..=6, proptest::option::of(1u8..=3)).prop_map(|(w, h, task)| {
        (
            Env::MazeBase {
                width: w,
                height: h,
                task,
            },
            1usize,
            crate::spec::MAZE_ACTIONS,
            Vec::new(),
        )
    });
    let finite = any::<u32>()
        .prop_map(f32::from_bits)
        .prop_filter("finite", |v| v.is_finite());
    let ant = (1u32..=6, 0u32..=2, 1usize..=3, 1usize..=4)
        .prop_flat_map(move |(s, extra, heads, bins)| {
            (
                Just((s, s + extra, heads, bins)),
                proptest::collection::vec(finite.clone(), bins),
            )
        })
        .prop_map(|((s, t, heads, bins), values)| {
            (
                Env::AntGather {
                    student_obs: s,
                    teacher_obs: t,
                },
                heads,
                bins,
                values,
            )
        });
    (
        prop_oneof![maze, ant],
        (any::<bool>(), any::<bool>()),
        1usize..=6,
        1usize..=3,
        prop_oneof![1u32..=200, any::<u32>().prop_map(|t| t.max(1))],
    )
        .prop_map(
            |((env, heads, bins, values), (diff, relative), hidden, k, t_teacher)| {
                let encoder = if diff {
                    EncoderForm::Difference
                } else {
                    EncoderForm::TargetOnly
                };
                Spec::new(env, encoder, hidden, k, t_teacher, heads, bins, &values)
                    .unwrap()
                    .with_relative_codes(relative)
            },
        )
}

/// The blob of a seeded random agent for `spec`, with the first of phi.l1's weights set
/// to any finite bit patterns (`-0.0`, subnormals, the largest values).
fn blob_of(spec: &Spec, seed: u64, weights: &[u32]) -> Vec<u8> {
    let mut agent = Box::new(Small::ZERO);
    agent.init_random(spec, seed).unwrap();
    let (_, rows, cols) = spec.layer_shapes()[0];
    let (storage, rows_cap) =
        layer_views_mut(&mut agent.phi, &mut agent.student, &mut agent.teacher)
            .into_iter()
            .next()
            .unwrap();
    let (rows, cols) = (rows as usize, cols as usize);
    for (n, &bits) in weights.iter().enumerate().take(rows * cols) {
        let v = f32::from_bits(bits);
        if v.is_finite() {
            let i = storage_index(storage.len(), rows_cap, n % rows, n / rows).unwrap();
            storage[i] = v;
        }
    }
    let mut blob = std::vec![0; crate::encode::encoded_len(spec).unwrap()];
    agent.encode(&mut blob).unwrap();
    blob
}

/// Loads `blob` and, if it loads, returns the blob its agent encodes to.
fn reencode(blob: &[u8]) -> Result<Vec<u8>, Error> {
    let mut agent = Box::new(Small::ZERO);
    agent.load(blob)?;
    let mut out = std::vec![0; blob.len() + 64];
    let n = agent.encode(&mut out).unwrap();
    out.truncate(n);
    Ok(out)
}

#[test]
fn every_encoded_agent_loads_and_re_encodes_to_the_same_bytes() {
    let strategy = (
        specs(),
        any::<u64>(),
        proptest::collection::vec(any::<u32>(), 0..8),
    );
    runner(512)
        .run(&strategy, |(spec, seed, weights)| {
            let blob = blob_of(&spec, seed, &weights);
            prop_assert_eq!(inspect(&blob), Ok(spec));
            prop_assert_eq!(reencode(&blob), Ok(blob));
            Ok(())
        })
        .unwrap();
}

/// One edit of a blob's bytes before its checksum.
#[derive(Debug, Clone)]
enum Edit {
    /// Set byte `at` (modulo the length) to a value.
    Set(usize, u8),
    /// Flip one bit.
    Flip(usize, u8),
    /// Continue the byte at `at` (`| 0x80`) into a new `0x00`: over-long if it ends a varint.
    Overlong(usize),
    /// Insert a byte.
    Insert(usize, u8),
    /// Remove a byte.
    Remove(usize),
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    // Half the positions in the header and the first layer lengths, where the varints are.
    let at = prop_oneof![0usize..80, any::<usize>()];
    let edit = prop_oneof![
        (at.clone(), any::<u8>()).prop_map(|(a, v)| Edit::Set(a, v)),
        (at.clone(), 0u8..8).prop_map(|(a, b)| Edit::Flip(a, b)),
        at.clone().prop_map(Edit::Overlong),
        (at.clone(), any::<u8>()).prop_map(|(a, v)| Edit::Insert(a, v)),
        at.prop_map(Edit::Remove),
    ];
    proptest::collection::vec(edit, 1..4)
}

/// `blob` with `edits` applied to its body and the checksum recomputed.
fn apply(blob: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut body = blob[..blob.len() - 4].to_vec();
    for edit in edits {
        let n = body.len().max(1);
        match *edit {
            Edit::Set(a, v) if !body.is_empty() => body[a % n] = v,
            Edit::Flip(a, bit) if !body.is_empty() => body[a % n] ^= 1 << bit,
            Edit::Overlong(a) if !body.is_empty() && body[a % n] & 0x80 == 0 => {
                body[a % n] |= 0x80;
                body.insert(a % n + 1, 0);
            }
            Edit::Insert(a, v) => body.insert(a % (body.len() + 1), v),
            Edit::Remove(a) if !body.is_empty() => {
                body.remove(a % n);
            }
            _ => {}
        }
    }
    body.extend_from_slice(&crc32(&body).to_le_bytes());
    body
}

#[test]
fn every_edited_blob_that_loads_re_encodes_to_its_own_bytes() {
    // The round-trip identity over whatever the edits make: a blob that loads has exactly
    // one byte form, its own. Weight edits mostly load, header edits mostly do not.
    let strategy = (specs(), any::<u64>(), edits());
    runner(4096)
        .run(&strategy, |(spec, seed, edits)| {
            let edited = apply(&blob_of(&spec, seed, &[]), &edits);
            if let Ok(again) = reencode(&edited) {
                prop_assert_eq!(again, edited);
            }
            Ok(())
        })
        .unwrap();
}

/// Bytes of the unsigned LEB128 varint of `n`.
fn varint_len(n: u32) -> usize {
    (1..5).find(|&b| n < 1 << (7 * b)).unwrap_or(5)
}

/// Every varint of the blob of `spec`, from `FORMAT.md`'s layout: the byte that ends it,
/// how many bytes it has, its field and its layer.
fn varints(spec: &Spec) -> Vec<(usize, usize, &'static str, Option<usize>)> {
    let mut out = Vec::new();
    let mut at = 4;
    let mut push = |at: &mut usize, v: u32, field, layer| {
        let n = varint_len(v);
        out.push((*at + n - 1, n, field, layer));
        *at += n;
    };
    push(&mut at, 1, "version", None);
    match spec.env() {
        Env::MazeBase { task, .. } => {
            push(&mut at, 0, "env", None);
            at += 3 + usize::from(task.is_some());
        }
        Env::AntGather {
            student_obs,
            teacher_obs,
        } => {
            push(&mut at, 1, "env", None);
            push(&mut at, student_obs, "student_obs", None);
            push(&mut at, teacher_obs, "teacher_obs", None);
        }
    }
    let encoder = u32::from(spec.encoder() == EncoderForm::Difference)
        + 2 * u32::from(spec.relative_codes())
        + 4 * u32::from(spec.xy_goals());
    push(&mut at, encoder, "encoder", None);
    let size = |n: usize| u32::try_from(n).unwrap();
    push(&mut at, size(spec.hidden()), "hidden", None);
    push(&mut at, size(spec.k()), "k", None);
    push(&mut at, spec.t_teacher(), "t_teacher", None);
    push(&mut at, size(spec.heads()), "heads", None);
    push(&mut at, size(spec.bins()), "bins", None);
    let values = spec.bin_values().len();
    push(&mut at, size(values), "bin_values.len", None);
    at += 4 * values;
    push(&mut at, size(LAYER_COUNT), "layers.len", None);
    for (layer, (id, rows, cols)) in spec.layer_shapes().into_iter().enumerate() {
        push(&mut at, id as u32, "id", Some(layer));
        push(&mut at, rows, "rows", Some(layer));
        push(&mut at, cols, "cols", Some(layer));
    }
    for (layer, (_, rows, cols)) in spec.layer_shapes().into_iter().enumerate() {
        let bytes = rows * cols * 4;
        push(&mut at, bytes, "weights.len", Some(layer));
        at += bytes as usize;
    }
    out.push((at, 0, "checksum", None));
    out
}

#[test]
fn an_overlong_form_of_any_varint_is_refused_and_named() {
    let strategy = (
        specs(),
        any::<u64>(),
        any::<prop::sample::Index>(),
        1usize..=4,
    );
    runner(2048)
        .run(&strategy, |(spec, seed, pick, extra)| {
            let blob = blob_of(&spec, seed, &[]);
            let mut fields = varints(&spec);
            // The layout above ends exactly at the checksum: it is the blob's.
            prop_assert_eq!(fields.pop().map(|f| f.0 + 4), Some(blob.len()));
            let (end, len, field, layer) = *pick.get(&fields);
            // A u32 varint has at most five bytes.
            let extra = extra.min(5 - len);
            prop_assume!(extra > 0);
            let mut b = blob[..blob.len() - 4].to_vec();
            for i in 0..extra {
                b[end + i] |= 0x80;
                b.insert(end + i + 1, 0);
            }
            b.extend_from_slice(&crc32(&b).to_le_bytes());
            prop_assert_eq!(inspect(&b), Err(Error::NonCanonicalVarint { field, layer }));
            Ok(())
        })
        .unwrap();
}
