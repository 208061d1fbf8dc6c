//! The checked byte form of maze states: round trips over generated and stepped states, the
//! exact bytes of one map, and rejection (never a panic) of bytes no reachable state has.
use hgr_core::Error;
use hgr_core::maze::{Action, Config, STATE_BYTES, State, Task};
use hgr_core::rng::Pcg32;
use proptest::prelude::*;
use proptest::test_runner::{Config as PropConfig, RngAlgorithm, TestRng, TestRunner};

const MAP: &str = concat!(
    " . . # . G\n",
    " . . # . .\n",
    " . . D . .\n",
    " . K # . .\n",
    "@. . # . .\n",
);

fn parsed() -> State {
    State::parse(MAP, Task::DoorGoal, 40).unwrap()
}

fn offset_of(bytes: &[u8]) -> usize {
    match State::from_bytes(bytes) {
        Err(Error::MazeBytes { offset, .. }) => offset,
        other => panic!("expected MazeBytes, got {other:?}"),
    }
}

#[test]
fn state_bytes_of_a_parsed_map_are_exact() {
    let s = parsed();
    let b = s.to_bytes();
    // Wall at x = 2 (cells 10..15, door at y = 2 = cell 12), key at (1, 1) = cell 6,
    // goal at (4, 4) = cell 24.
    let mut expected = [0u8; STATE_BYTES];
    expected[..14].copy_from_slice(&[1, 5, 5, 3, 40, 0, 0, 0, 0, 0, 0, 12, 24, 6]);
    // Cells 10, 11, 13, 14: byte 1 bits 2, 3, 5, 6.
    expected[15] = 0b0110_1100;
    assert_eq!(b, expected);
    assert_eq!(State::from_bytes(&b), Ok(s));
}

#[test]
fn state_bytes_round_trip_along_random_rollouts() {
    let mut rng = Pcg32::for_stream(9, 0);
    for task in 1..=3 {
        for size in [5, 7, 9, 12] {
            let config = Config::new(size, size + usize::from(size < 12), task).unwrap();
            for seed in 0..20 {
                let mut s = State::generate(config, seed);
                loop {
                    let back = State::from_bytes(&s.to_bytes());
                    assert_eq!(back, Ok(s), "{s}");
                    if s.is_done() {
                        break;
                    }
                    s.step(Action::ALL[rng.below(6) as usize]).unwrap();
                }
            }
        }
    }
}

#[test]
fn state_bytes_reject_impossible_fields() {
    let good = parsed().to_bytes();
    let with = |i: usize, v: u8| {
        let mut b = good;
        b[i] = v;
        b
    };
    assert_eq!(offset_of(&good[..31]), 31);
    assert_eq!(offset_of(&with(0, 2)), 0);
    assert_eq!(offset_of(&with(1, 13)), 1);
    assert_eq!(offset_of(&with(2, 4)), 2);
    assert_eq!(offset_of(&with(3, 0)), 3);
    assert_eq!(offset_of(&with(4, 3)), 4); // limit 3 < 4 for Task 3
    assert_eq!(offset_of(&with(6, 41)), 6); // steps past the limit
    assert_eq!(offset_of(&with(8, 4)), 8); // unknown flag
    assert_eq!(offset_of(&with(8, 2)), 8); // done with no steps
    assert_eq!(offset_of(&with(9, 5)), 9); // agent x off the map
    assert_eq!(offset_of(&with(10, 5)), 10);
    assert_eq!(offset_of(&with(9, 2)), 9); // agent (2, 0) is a block
    assert_eq!(offset_of(&with(13, 12)), 13); // key on the door
    assert_eq!(offset_of(&with(12, 11)), 12); // goal on a block
    assert_eq!(offset_of(&with(11, 25)), 11); // door off the map (25 cells)
    assert_eq!(offset_of(&with(8, 1)), 8); // holding the key that lies on the map
    let mut off_map = good;
    off_map[14 + 3] = 0b10; // cell 25 of a 25-cell map
    assert_eq!(offset_of(&off_map), 17);
    let mut at_limit = with(6, 40);
    at_limit[7] = 0;
    assert_eq!(offset_of(&at_limit), 8); // at the limit but not done
    // Agent on the closed door: door moved to the agent's cell (0, 0) = 0.
    assert_eq!(offset_of(&with(11, 0)), 9);
}

#[test]
fn state_bytes_never_panic_and_accepted_bytes_round_trip() {
    let good = parsed().to_bytes();
    let mut runner = TestRunner::new_with_rng(
        PropConfig {
            cases: 2000,
            ..PropConfig::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &[5; 32]),
    );
    let strategy = (0..STATE_BYTES, any::<u8>(), 0..STATE_BYTES, any::<u8>());
    runner
        .run(&strategy, |(i, a, j, b)| {
            let mut bytes = good;
            bytes[i] = a;
            bytes[j] = b;
            if let Ok(s) = State::from_bytes(&bytes) {
                prop_assert_eq!(s.to_bytes(), bytes);
            }
            Ok(())
        })
        .unwrap();
}
