//! The fuzz target's seed corpus, `fuzz/corpus/load/` (written by `fuzz/seeds.py`), is what
//! its file names say: `ok-*` loads into the fuzz target's agent type (`hgr-run`'s) and
//! re-encodes to its own bytes, `bad-<variant>-*` is refused with that [`Error`] variant, and
//! every error the loader returns has a seed. So a seed the Python encoder got wrong fails
//! here rather than sitting in the corpus as one more refused input.
use std::collections::BTreeSet;
use std::path::PathBuf;

use hgr_runtime::{Agent, Error};

/// The fuzz target's (and `hgr-run`'s) agent type.
type FuzzAgent = Agent<1008, 64, 8, 64>;

/// Every error variant the loader returns.
const LOAD_ERRORS: [&str; 15] = [
    "Truncated",
    "BadMagic",
    "UnsupportedVersion",
    "Malformed",
    "NonCanonicalVarint",
    "NonCanonicalOption",
    "Checksum",
    "TrailingBytes",
    "InvalidHeader",
    "LayerCount",
    "LayerIdMismatch",
    "ShapeMismatch",
    "LayerLength",
    "NonFiniteWeight",
    "CapacityExceeded",
];

fn corpus_dir() -> PathBuf {
    hgr_tests::fixtures_dir().join("../fuzz/corpus/load")
}

/// The variant's name: the `Debug` form up to its fields.
fn variant(e: &Error) -> String {
    let debug = format!("{e:?}");
    debug
        .split(|c: char| !c.is_ascii_alphanumeric())
        .next()
        .unwrap_or_default()
        .to_string()
}

#[test]
fn fuzz_seeds_load_or_are_refused_as_named() {
    let mut agent = Box::new(FuzzAgent::ZERO);
    let mut out = vec![0; FuzzAgent::MAX_BLOB_LEN];
    let (mut ok, mut refused) = (0, BTreeSet::new());
    let mut entries: Vec<_> = std::fs::read_dir(corpus_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for path in entries {
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        let blob = std::fs::read(&path).unwrap();
        let result = agent.load(&blob).copied();
        if name.starts_with("ok-") {
            let spec = result.unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(hgr_runtime::inspect(&blob), Ok(spec), "{name}");
            let n = agent.encode(&mut out).unwrap();
            assert!(out[..n] == blob[..], "{name} re-encodes to other bytes");
            ok += 1;
        } else if let Some(rest) = name.strip_prefix("bad-") {
            let expected = rest.split('-').next().unwrap();
            let e = result.expect_err(&name);
            assert_eq!(variant(&e), expected, "{name}: {e}");
            refused.insert(expected.to_string());
        } else {
            panic!("{name}: a seed's name starts with `ok-` or `bad-`");
        }
    }
    assert!(ok >= 8, "{ok} valid seeds");
    let missing: Vec<_> = LOAD_ERRORS
        .iter()
        .filter(|v| !refused.contains(**v))
        .collect();
    assert!(missing.is_empty(), "no seed is refused with {missing:?}");
}

#[test]
fn fuzz_seeds_hold_the_current_fixtures() {
    let mut copies = 0;
    for case in hgr_tests::CASES {
        let copy = corpus_dir().join(format!("ok-fixture-{}.hgrb", case.name));
        let Ok(copy) = std::fs::read(&copy) else {
            // One copy per header shape: maze9-task1-random is maze9-task3-hgr's shape.
            continue;
        };
        assert!(
            copy == std::fs::read(hgr_tests::blob_path(case)).unwrap(),
            "fuzz/corpus/load/ has an old copy of {}: rerun `python3 fuzz/seeds.py`",
            case.name
        );
        copies += 1;
    }
    assert_eq!(copies, hgr_tests::CASES.len() - 1);
    let tiny = std::fs::read(corpus_dir().join("ok-fixture-tiny.hgrb")).unwrap();
    assert_eq!(
        tiny,
        std::fs::read(hgr_tests::fixtures_dir().join("v1/tiny.hgrb")).unwrap()
    );
}
