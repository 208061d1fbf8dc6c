//! The stable-toolchain counterpart of the `fuzz/` target: thousands of truncated,
//! bit-flipped and rewritten blobs go through the loader, which must return `Ok` or a typed
//! error, never panic, and leave the agent untouched on an error.
use hgr_core::rng::Pcg32;
use hgr_runtime::crc32::crc32;
use hgr_runtime::{Agent, Error};
use hgr_tests::{AnyAgent, CASES, blob_path};

/// Loads `blob` into an agent holding `before`, and checks the contract.
fn check<const O: usize, const H: usize, const K: usize, const A: usize>(
    agent: &mut Agent<O, H, K, A>,
    reference: &Agent<O, H, K, A>,
    blob: &[u8],
) -> Result<(), Error> {
    let result = agent.load(blob).map(|_| ());
    match result {
        Ok(()) => {
            // Whatever loaded is a valid agent that exports a blob which loads again.
            let spec = *agent.spec().unwrap();
            spec.validate().unwrap();
            let again = agent.to_vec().unwrap();
            assert_eq!(hgr_runtime::inspect(&again).unwrap(), spec);
            agent.clone_from(reference);
        }
        Err(e) => {
            assert!(!e.to_string().is_empty());
            assert!(agent == reference, "a failed load changed the agent ({e})");
        }
    }
    result
}

fn fix_crc(blob: &mut [u8]) {
    let n = blob.len() - 4;
    let crc = crc32(&blob[..n]);
    blob[n..].copy_from_slice(&crc.to_le_bytes());
}

fn tiny() -> Vec<u8> {
    std::fs::read(hgr_tests::fixtures_dir().join("v1/tiny.hgrb")).unwrap()
}

#[test]
fn every_truncation_of_a_blob_is_an_error() {
    let blob = tiny();
    let reference = Agent::<3, 2, 1, 2>::ZERO;
    let mut agent = reference.clone();
    for n in 0..blob.len() {
        assert!(
            check(&mut agent, &reference, &blob[..n]).is_err(),
            "length {n}"
        );
    }
    assert!(check(&mut agent, &reference, &blob).is_ok());
}

#[test]
fn every_single_bit_flip_is_an_error() {
    // CRC-32 catches every single-bit error; what sits before it must not panic first.
    let blob = tiny();
    let reference = Agent::<3, 2, 1, 2>::ZERO;
    let mut agent = reference.clone();
    for bit in 0..blob.len() * 8 {
        let mut b = blob.clone();
        b[bit / 8] ^= 1 << (bit % 8);
        assert!(check(&mut agent, &reference, &b).is_err(), "bit {bit}");
    }
}

#[test]
fn rewritten_blobs_with_valid_checksums_never_panic() {
    // With the checksum recomputed, the edits reach the header and shape checks.
    let blob = tiny();
    let mut reference = Agent::<3, 2, 1, 2>::ZERO;
    reference.load(&blob).unwrap();
    let mut agent = reference.clone();
    let mut rng = Pcg32::new(5, 0);
    let (mut ok, mut err) = (0, 0);
    for _ in 0..20_000 {
        let mut b = blob.clone();
        for _ in 0..=rng.below(3) {
            let at = rng.below(b.len() as u32 - 4) as usize;
            b[at] = match rng.below(3) {
                0 => b[at] ^ (1 << rng.below(8)),
                1 => rng.next_u32() as u8,
                _ => b[at].wrapping_add(1),
            };
        }
        // Sometimes cut or extend the blob too, keeping a checksum at its end.
        match rng.below(4) {
            0 => b.truncate(4 + rng.below(b.len() as u32 - 4) as usize),
            1 => b
                .splice(b.len() - 4..b.len() - 4, [rng.next_u32() as u8])
                .for_each(drop),
            _ => {}
        }
        if b.len() >= 4 {
            fix_crc(&mut b);
        }
        match check(&mut agent, &reference, &b) {
            Ok(()) => ok += 1,
            Err(_) => err += 1,
        }
    }
    // Both outcomes occur: weight edits load, header edits are refused.
    assert!(ok > 100 && err > 100, "ok {ok}, err {err}");
}

#[test]
fn corrupted_fixture_blobs_never_panic() {
    let blob = std::fs::read(blob_path(&CASES[0])).unwrap();
    let reference = AnyAgent::boxed();
    let mut agent = AnyAgent::boxed();
    let mut rng = Pcg32::new(11, 0);
    for i in 0..400 {
        let mut b = blob.clone();
        if i % 2 == 0 {
            b.truncate(rng.below(b.len() as u32) as usize);
        } else {
            let bit = rng.below(b.len() as u32 * 8) as usize;
            b[bit / 8] ^= 1 << (bit % 8);
        }
        assert!(check(&mut agent, &reference, &b).is_err());
    }
}
