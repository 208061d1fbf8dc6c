//! The blob format: byte-exact encoding of a tiny agent, the committed v1 blob that must
//! keep loading, round trips, and one test per loader error.
use hgr_core::policy::{EncoderForm, Obs, Phi, Student, Teacher};
use hgr_runtime::crc32::crc32;
use hgr_runtime::format::LayerId;
use hgr_runtime::{Agent, Controller, Env, Error, Maze7Agent, Maze9Agent, Spec};

/// The tiny agent's storage: observation 3, hidden 2, K 1, 2 logits.
type Tiny = Agent<3, 2, 1, 2>;

fn tiny_spec() -> Spec {
    Spec::new(
        Env::AntGather {
            student_obs: 2,
            teacher_obs: 3,
        },
        EncoderForm::Difference,
        2,
        1,
        2,
        1,
        2,
        &[-1.0, 1.0],
    )
    .unwrap()
}

/// Layer `n` (1-based, wire order) holds `n + 0.25·i` at column-major position `i`, so
/// every weight is exact in f32 and recognisable in a hex dump.
fn fill(slice: &mut [f32], n: u32) {
    for (i, w) in slice.iter_mut().enumerate() {
        *w = n as f32 + 0.25 * i as f32;
    }
}

fn tiny_blob() -> Vec<u8> {
    let mut phi = Phi::<2, 2, 1>::ZERO;
    let mut student = Student::<2, 2, 1, 2>::ZERO;
    let mut teacher = Teacher::<3, 2, 1>::ZERO;
    fill(phi.l1.as_mut_slice(), 1);
    fill(phi.l2.as_mut_slice(), 2);
    fill(student.w1.as_mut_slice(), 3);
    fill(student.w2.as_mut_slice(), 4);
    fill(student.wg.as_mut_slice(), 5);
    fill(student.pi.as_mut_slice(), 6);
    fill(student.v.as_mut_slice(), 7);
    fill(teacher.l1.as_mut_slice(), 8);
    fill(teacher.l2.as_mut_slice(), 9);
    fill(teacher.mean.as_mut_slice(), 10);
    fill(teacher.v.as_mut_slice(), 11);
    fill(&mut teacher.log_std, 12);
    hgr_runtime::encode::to_vec(&tiny_spec(), &phi, &student, &teacher).unwrap()
}

/// Recomputes the trailing CRC-32 after an edit, so the edit reaches the checks behind it.
fn fix_crc(blob: &mut [u8]) {
    let n = blob.len() - 4;
    let crc = crc32(&blob[..n]);
    blob[n..].copy_from_slice(&crc.to_le_bytes());
}

fn load_tiny(blob: &[u8]) -> Result<Spec, Error> {
    let mut agent = Tiny::ZERO;
    agent.load(blob).copied()
}

/// The tiny agent's blob, byte for byte (FORMAT.md walks through it).
const TINY_BYTES: &[u8] = &[
    // Preamble: magic "HGRB", version 1.
    0x48, 0x47, 0x52, 0x42, 0x01,
    // Env AntGather (tag 1) { student_obs 2, teacher_obs 3 }; encoder Difference (tag 1).
    0x01, 0x02, 0x03, 0x01, // hidden 2, K 1, T_Tea 2, heads 1, bins 2.
    0x02, 0x01, 0x02, 0x01, 0x02, // bin values: 2 × f32 LE: -1.0, 1.0.
    0x02, 0x00, 0x00, 0x80, 0xbf, 0x00, 0x00, 0x80, 0x3f,
    // 12 layer shapes (id, rows, cols).
    0x0c, 0x00, 0x02, 0x02, 0x01, 0x01, 0x02, 0x02, 0x02, 0x02, 0x03, 0x02, 0x02, 0x04, 0x02, 0x01,
    0x05, 0x02, 0x02, 0x06, 0x01, 0x02, 0x07, 0x02, 0x03, 0x08, 0x02, 0x02, 0x09, 0x01, 0x02, 0x0a,
    0x01, 0x02, 0x0b, 0x01, 0x01, // phi.l1: 16 bytes, 1.0 1.25 1.5 1.75.
    0x10, 0x00, 0x00, 0x80, 0x3f, 0x00, 0x00, 0xa0, 0x3f, 0x00, 0x00, 0xc0, 0x3f, 0x00, 0x00, 0xe0,
    0x3f, // phi.l2: 8 bytes, 2.0 2.25.
    0x08, 0x00, 0x00, 0x00, 0x40, 0x00, 0x00, 0x10, 0x40,
    // student.w1: 3.0 3.25 3.5 3.75.
    0x10, 0x00, 0x00, 0x40, 0x40, 0x00, 0x00, 0x50, 0x40, 0x00, 0x00, 0x60, 0x40, 0x00, 0x00, 0x70,
    0x40, // student.w2: 4.0 4.25 4.5 4.75.
    0x10, 0x00, 0x00, 0x80, 0x40, 0x00, 0x00, 0x88, 0x40, 0x00, 0x00, 0x90, 0x40, 0x00, 0x00, 0x98,
    0x40, // student.wg: 5.0 5.25.
    0x08, 0x00, 0x00, 0xa0, 0x40, 0x00, 0x00, 0xa8, 0x40,
    // student.pi: 6.0 6.25 6.5 6.75.
    0x10, 0x00, 0x00, 0xc0, 0x40, 0x00, 0x00, 0xc8, 0x40, 0x00, 0x00, 0xd0, 0x40, 0x00, 0x00, 0xd8,
    0x40, // student.v: 7.0 7.25.
    0x08, 0x00, 0x00, 0xe0, 0x40, 0x00, 0x00, 0xe8, 0x40,
    // teacher.l1: 24 bytes, 8.0 to 9.25.
    0x18, 0x00, 0x00, 0x00, 0x41, 0x00, 0x00, 0x04, 0x41, 0x00, 0x00, 0x08, 0x41, 0x00, 0x00, 0x0c,
    0x41, 0x00, 0x00, 0x10, 0x41, 0x00, 0x00, 0x14, 0x41,
    // teacher.l2: 9.0 9.25 9.5 9.75.
    0x10, 0x00, 0x00, 0x10, 0x41, 0x00, 0x00, 0x14, 0x41, 0x00, 0x00, 0x18, 0x41, 0x00, 0x00, 0x1c,
    0x41, // teacher.mean: 10.0 10.25.
    0x08, 0x00, 0x00, 0x20, 0x41, 0x00, 0x00, 0x24, 0x41, // teacher.v: 11.0 11.25.
    0x08, 0x00, 0x00, 0x30, 0x41, 0x00, 0x00, 0x34, 0x41, // teacher.log_std: 12.0.
    0x04, 0x00, 0x00, 0x40, 0x41, // CRC-32 of everything above, little-endian.
    0x31, 0x70, 0x69, 0x6a,
];

#[test]
fn tiny_blob_encodes_to_the_exact_bytes() {
    assert_eq!(tiny_blob(), TINY_BYTES);
    assert_eq!(
        hgr_runtime::encode::encoded_len(&tiny_spec()).unwrap(),
        TINY_BYTES.len()
    );
}

/// The committed v1 blob: it must keep loading, with the same spec and weights, whatever
/// the format grows into.
#[test]
fn committed_v1_blob_keeps_loading() {
    let blob = std::fs::read(hgr_tests::fixtures_dir().join("v1/tiny.hgrb")).unwrap();
    assert_eq!(blob, TINY_BYTES);
    let mut agent = Tiny::ZERO;
    let spec = *agent.load(&blob).unwrap();
    assert_eq!(spec, tiny_spec());
    assert_eq!(agent.weight(LayerId::PhiL1, 1, 0), Some(1.25));
    assert_eq!(agent.weight(LayerId::TeacherL1, 1, 2), Some(9.25));
    assert_eq!(agent.weight(LayerId::TeacherLogStd, 0, 0), Some(12.0));
    assert_eq!(agent.weight(LayerId::TeacherLogStd, 1, 0), None);
}

#[test]
fn load_then_encode_round_trips() {
    let mut agent = Tiny::ZERO;
    agent.load(TINY_BYTES).unwrap();
    assert_eq!(agent.to_vec().unwrap(), TINY_BYTES);
    let mut buf = [0u8; 300];
    let n = agent.encode(&mut buf).unwrap();
    assert_eq!(&buf[..n], TINY_BYTES);
    // A larger agent type holds the same blob and exports the same bytes.
    let mut big = Maze7Agent::boxed();
    big.load(TINY_BYTES).unwrap();
    assert_eq!(big.to_vec().unwrap(), TINY_BYTES);
}

#[test]
fn encoder_reports_a_short_buffer() {
    let mut agent = Tiny::ZERO;
    agent.load(TINY_BYTES).unwrap();
    let mut buf = [0u8; 100];
    assert_eq!(
        agent.encode(&mut buf),
        Err(Error::BufferTooSmall {
            needed: TINY_BYTES.len(),
            available: 100
        })
    );
    assert_eq!(Tiny::ZERO.encode(&mut buf), Err(Error::NotLoaded));
}

#[test]
fn tiny_agent_acts_as_computed_by_hand() {
    // teacher obs [1, 0, 0] (student sees [1, 0]): the difference encoder and the bin
    // values are exercised end to end on numbers small enough to follow.
    let mut agent = Tiny::ZERO;
    agent.load(TINY_BYTES).unwrap();
    let mut c = Controller::new(&agent).unwrap();
    let (mut actions, mut values) = ([0u8; 1], [0.0f32; 1]);
    let d = c
        .act_continuous(&[1.0, 0.0, 0.0], &mut actions, &mut values)
        .unwrap();
    assert!(d.teacher_acted);
    // Teacher: h1 = relu(col0 of l1) = [8, 8.25]; h2 = relu(l2 h1) has rows
    // 9·8 + 9.5·8.25 and 9.25·8 + 9.75·8.25; mean = 10·h2₀ + 10.25·h2₁ ≫ 1/0.3, so z = 5.
    assert_eq!(c.code(), &[5.0]);
    // All weights positive, so both logits grow with the same inputs and the second
    // (rows 6.25 and 6.75 > 6.0 and 6.5) wins: bin 1, value 1.0.
    assert_eq!(actions, [1]);
    assert_eq!(values, [1.0]);
    let phi = agent.phi().embed(Obs::Dense(&[1.0, 0.0, 0.0])).unwrap();
    assert_eq!(c.goal(), &[5.0 - phi[0]]);
    // Step 1 keeps z, step 2 asks the teacher again (T_Tea = 2).
    assert!(
        !c.act_continuous(&[0.0; 3], &mut actions, &mut values)
            .unwrap()
            .teacher_acted
    );
    assert!(
        c.act_continuous(&[0.0; 3], &mut actions, &mut values)
            .unwrap()
            .teacher_acted
    );
}

/// The tiny blob with encoder tag 3: the difference encoder with relative teacher codes.
#[test]
fn relative_codes_add_phi_at_each_teacher_decision() {
    let mut blob = TINY_BYTES.to_vec();
    assert_eq!(blob[8], 1, "the encoder tag");
    blob[8] = 3;
    fix_crc(&mut blob);
    let mut agent = Tiny::ZERO;
    let spec = *agent.load(&blob).unwrap();
    assert!(spec.relative_codes() && !tiny_spec().relative_codes());
    assert_eq!(spec, tiny_spec().with_relative_codes(true));
    assert_eq!(agent.to_vec().unwrap(), blob);
    let mut c = Controller::new(&agent).unwrap();
    let (mut actions, mut values) = ([0u8; 1], [0.0f32; 1]);
    // φ over the student's two values, padded to the storage's three.
    let phi = |obs: &[f32]| agent.phi().embed(Obs::Dense(obs)).unwrap()[0];
    // Step 0: the teacher's code 5 (as in the absolute test) is an offset from φ(s_0).
    assert!(
        c.act_continuous(&[1.0, 0.0, 0.0], &mut actions, &mut values)
            .unwrap()
            .teacher_acted
    );
    let z0 = 5.0 + phi(&[1.0, 0.0, 0.0]);
    assert_eq!(c.code(), &[z0]);
    assert_eq!(c.goal(), &[z0 - phi(&[1.0, 0.0, 0.0])]);
    // Step 1 keeps z; the goal follows the new state.
    c.act_continuous(&[0.0, 1.0, 0.0], &mut actions, &mut values)
        .unwrap();
    assert_eq!(c.code(), &[z0]);
    assert_eq!(c.goal(), &[z0 - phi(&[0.0, 1.0, 0.0])]);
    // Step 2: a new decision, relative to the state then.
    c.act_continuous(&[0.0, 1.0, 0.0], &mut actions, &mut values)
        .unwrap();
    let code = agent
        .teacher()
        .greedy_code(Obs::Dense(&[0.0, 1.0, 0.0]))
        .unwrap()[0];
    assert_eq!(c.code(), &[code + phi(&[0.0, 1.0, 0.0])]);
    // Tag 6 is no encoder.
    blob[8] = 6;
    fix_crc(&mut blob);
    assert_eq!(load_tiny(&blob), Err(Error::Malformed { what: "header" }));
}

#[test]
fn bad_magic_is_reported() {
    let mut blob = TINY_BYTES.to_vec();
    blob[0] = b'X';
    assert_eq!(load_tiny(&blob), Err(Error::BadMagic { found: *b"XGRB" }));
    assert_eq!(load_tiny(b"HG"), Err(Error::Truncated { what: "preamble" }));
}

#[test]
fn unknown_version_is_reported() {
    let mut blob = TINY_BYTES.to_vec();
    blob[4] = 2;
    assert_eq!(
        load_tiny(&blob),
        Err(Error::UnsupportedVersion {
            found: 2,
            supported: 1
        })
    );
}

#[test]
fn checksum_mismatch_is_reported() {
    let mut blob = TINY_BYTES.to_vec();
    blob[100] ^= 0x01;
    assert!(matches!(load_tiny(&blob), Err(Error::Checksum { .. })));
}

#[test]
fn trailing_bytes_are_reported() {
    let mut blob = TINY_BYTES.to_vec();
    blob.push(0);
    assert_eq!(load_tiny(&blob), Err(Error::TrailingBytes { count: 1 }));
}

#[test]
fn truncation_is_reported() {
    let n = TINY_BYTES.len();
    assert_eq!(
        load_tiny(&TINY_BYTES[..n - 2]),
        Err(Error::Truncated { what: "checksum" })
    );
    assert_eq!(
        load_tiny(&TINY_BYTES[..n - 10]),
        Err(Error::Truncated { what: "layer" })
    );
    assert_eq!(
        load_tiny(&TINY_BYTES[..20]),
        Err(Error::Truncated { what: "header" })
    );
}

#[test]
fn non_finite_weight_is_reported() {
    let mut blob = TINY_BYTES.to_vec();
    // phi.l1's second weight: after the 60-byte header, its length byte and one weight.
    assert_eq!(&blob[65..69], &1.25f32.to_le_bytes());
    blob[65..69].copy_from_slice(&f32::NAN.to_le_bytes());
    fix_crc(&mut blob);
    assert_eq!(
        load_tiny(&blob),
        Err(Error::NonFiniteWeight {
            layer: Some(LayerId::PhiL1),
            index: 1
        })
    );
}

#[test]
fn shape_mismatch_is_reported() {
    let mut blob = TINY_BYTES.to_vec();
    // The first listed shape is phi.l1 2×2 at bytes 24..27; claim 3 columns.
    assert_eq!(&blob[24..27], &[0x00, 0x02, 0x02]);
    blob[26] = 3;
    fix_crc(&mut blob);
    assert_eq!(
        load_tiny(&blob),
        Err(Error::ShapeMismatch {
            layer: LayerId::PhiL1,
            expected: (2, 2),
            found: (2, 3)
        })
    );
}

#[test]
fn invalid_header_is_reported() {
    let mut blob = TINY_BYTES.to_vec();
    // T_Tea (byte 11) = 0.
    blob[11] = 0;
    fix_crc(&mut blob);
    assert_eq!(
        load_tiny(&blob),
        Err(Error::InvalidHeader {
            what: "T_Tea must be positive"
        })
    );
}

#[test]
fn malformed_header_is_reported() {
    let mut blob = TINY_BYTES.to_vec();
    // Env tag 7 does not exist.
    blob[5] = 7;
    assert_eq!(load_tiny(&blob), Err(Error::Malformed { what: "header" }));
}

#[test]
fn sizes_beyond_capacity_are_reported() {
    // A 9×9 agent does not fit the 7×7 storage; the agent is left unchanged.
    let blob = hgr_tests::make_blob(&hgr_tests::Recipe {
        spec: || Spec::maze_base(9, 9, None),
        init_seed: 1,
    })
    .unwrap();
    let mut small = Maze7Agent::boxed();
    small.load(TINY_BYTES).unwrap();
    assert_eq!(
        small.load(&blob).map(|_| ()),
        Err(Error::CapacityExceeded {
            what: "student observation",
            needed: 567,
            capacity: 343
        })
    );
    assert_eq!(*small.spec().unwrap(), tiny_spec());
    let mut big = Maze9Agent::boxed();
    assert!(big.load(&blob).is_ok());
}

#[test]
fn every_error_displays_one_line() {
    let errors = [
        load_tiny(b"").unwrap_err(),
        load_tiny(b"nope").unwrap_err(),
        load_tiny(&[TINY_BYTES, &[1]].concat()).unwrap_err(),
        Error::NotLoaded,
    ];
    for e in errors {
        let text = e.to_string();
        assert!(!text.is_empty() && !text.contains('\n'), "{text:?}");
    }
}

/// Encoder tags 4 and 5 (x-y subgoals) name AntGather's 125-value student observation and
/// absolute codes: the tiny agent (2 student values, K 1) is refused with them, tag 6 does
/// not exist, and the paper's AntGather spec takes them and round-trips through a blob.
#[test]
fn xy_subgoal_tags_need_the_ants_observation() {
    for tag in [4u8, 5] {
        let mut blob = TINY_BYTES.to_vec();
        blob[8] = tag;
        fix_crc(&mut blob);
        let mut agent = Tiny::ZERO;
        assert!(
            matches!(agent.load(&blob), Err(Error::InvalidHeader { what }) if what.contains("x-y subgoals")),
            "tag {tag}: {:?}",
            agent.load(&blob)
        );
    }
    let mut blob = TINY_BYTES.to_vec();
    blob[8] = 6;
    fix_crc(&mut blob);
    let mut agent = Tiny::ZERO;
    assert!(matches!(agent.load(&blob), Err(Error::Malformed { .. })));
    let ant = Spec::ant_gather().unwrap();
    let xy = ant.with_xy_goals(true).unwrap();
    assert!(xy.xy_goals() && !ant.xy_goals());
    assert!(matches!(
        ant.with_relative_codes(true).with_xy_goals(true),
        Err(Error::InvalidHeader { .. })
    ));
    assert!(matches!(
        Spec::maze_base(7, 7, Some(3)).unwrap().with_xy_goals(true),
        Err(Error::InvalidHeader { .. })
    ));
    let mut agent = hgr_runtime::AntGatherAgent::boxed();
    agent.init_random(&xy, 3).unwrap();
    let bytes = agent.to_vec().unwrap();
    let mut back = hgr_runtime::AntGatherAgent::boxed();
    assert_eq!(*back.load(&bytes).unwrap(), xy);
    assert_eq!(back.to_vec().unwrap(), bytes);
}
