//! The pretraining game's bookkeeping with scripted players: rewards, the consecutive-failure
//! count and the auxiliary penalty, relay versus reset, the reset after K successes, and the
//! 0.7 discount of the monitor's return between rounds.
use std::collections::VecDeque;

use hgr_core::maze::{Action, State, Task};
use hgr_core::rng::Pcg32;
use hgr_trainer::algo::game::{Decision, GameConfig, GameRecord, GameRunner, Players};
use hgr_trainer::engine::ppo::gae_discounted;

const R: u8 = Action::Right as u8;
const U: u8 = Action::Up as u8;
const STOP: u8 = Action::Stop as u8;

/// Players that replay fixed action lists.
struct Script {
    monitor: VecDeque<u8>,
    student: VecDeque<u8>,
}

impl Script {
    fn new(monitor: &[u8], student: &[u8]) -> Self {
        Script {
            monitor: monitor.iter().copied().collect(),
            student: student.iter().copied().collect(),
        }
    }
}

fn decision(action: Option<u8>, who: &str) -> Result<Decision, String> {
    let action = action.ok_or_else(|| format!("{who} script ran out"))?;
    Ok(Decision {
        action,
        logp: 0.0,
        value: 0.0,
    })
}

impl Players for Script {
    fn monitor(&mut self, _obs: &[u16], _time: f32) -> Result<Decision, String> {
        decision(self.monitor.pop_front(), "monitor")
    }
    fn student(&mut self, _obs: &[u16], _target: &[u16]) -> Result<Decision, String> {
        decision(self.student.pop_front(), "student")
    }
}

/// An open 7×7 room, agent bottom-left, goal top-right (Task 1).
fn open_room() -> State {
    let map = concat!(
        " . . . . . . G\n",
        " . . . . . . .\n",
        " . . . . . . .\n",
        " . . . . . . .\n",
        " . . . . . . .\n",
        " . . . . . . .\n",
        "@. . . . . . .\n",
    );
    State::parse(map, Task::OneRoom, 40).unwrap()
}

fn runner(cfg: GameConfig) -> GameRunner {
    GameRunner::new(cfg, open_room().config(), Pcg32::new(1, 1)).with_fixed_start(open_room())
}

/// A runner whose fresh states are random layouts.
fn random_runner(cfg: GameConfig) -> GameRunner {
    GameRunner::new(cfg, open_room().config(), Pcg32::new(1, 1))
}

fn one_round(cfg: GameConfig) -> GameConfig {
    GameConfig { rounds: 1, ..cfg }
}

#[test]
fn student_success_rewards_student_not_monitor() {
    let mut r = runner(one_round(GameConfig::default()));
    let mut rec = GameRecord::default();
    // Monitor: right, right, STOP (3 decisions, 2 moves). Student: right, right.
    r.play_from(
        open_room(),
        &mut Script::new(&[R, R, STOP], &[R, R]),
        &mut rec,
    )
    .unwrap();
    assert_eq!(rec.monitor.len(), 3);
    assert_eq!(rec.student.len(), 2);
    let round = rec.rounds[0];
    assert!(round.success);
    assert_eq!(round.monitor_moves, 2);
    assert_eq!(round.student_steps, 2);
    assert_eq!(round.monitor_reward, 0.0);
    assert_eq!(
        rec.student.iter().map(|s| s.reward).collect::<Vec<_>>(),
        [0.0, 1.0]
    );
    assert!(rec.student[1].done && !rec.student[0].done);
    // The monitor's reward sits on its last decision (the STOP).
    assert_eq!(
        rec.monitor.iter().map(|s| s.reward).collect::<Vec<_>>(),
        [0.0, 0.0, 0.0]
    );
    // Time fractions of the monitor's decisions.
    assert_eq!(
        rec.monitor.iter().map(|s| s.time).collect::<Vec<_>>(),
        [0.0, 0.2, 0.4]
    );
    // Imitation: the two moves, toward the round's target.
    assert_eq!(rec.imitation.len(), 2);
    assert_eq!(rec.imitation[0].action, R);
    assert_eq!(rec.imitation[0].target, rec.student[0].target);
    assert_eq!(r.failures(), 0);
}

#[test]
fn student_failure_rewards_monitor_and_counts() {
    let mut r = runner(one_round(GameConfig::default()));
    let mut rec = GameRecord::default();
    // Monitor moves up once and stops; the student walks right for all 7 steps.
    r.play_from(open_room(), &mut Script::new(&[U, STOP], &[R; 7]), &mut rec)
        .unwrap();
    let round = rec.rounds[0];
    assert!(!round.success);
    assert_eq!(round.student_steps, 7);
    assert_eq!(round.monitor_reward, 1.0);
    assert!(rec.student.iter().all(|s| s.reward == 0.0));
    assert!(rec.student[6].done);
    assert_eq!(rec.monitor.last().unwrap().reward, 1.0);
    assert_eq!(r.failures(), 1);
}

#[test]
fn student_stop_ends_its_turn_and_the_monitor_may_use_all_moves() {
    let mut r = runner(one_round(GameConfig::default()));
    let mut rec = GameRecord::default();
    // Five monitor moves (no STOP decision needed), the student stops at once.
    r.play_from(open_room(), &mut Script::new(&[R; 5], &[STOP]), &mut rec)
        .unwrap();
    assert_eq!(rec.monitor.len(), 5);
    assert_eq!(rec.rounds[0].monitor_moves, 5);
    assert_eq!(rec.student.len(), 1);
    assert!(rec.student[0].done);
    assert!(!rec.rounds[0].success);
}

#[test]
fn target_equal_to_start_is_reached_before_the_student_acts() {
    let mut r = runner(one_round(GameConfig::default()));
    let mut rec = GameRecord::default();
    // The monitor stops at once: the student is already there, and takes no decision.
    r.play_from(open_room(), &mut Script::new(&[STOP], &[]), &mut rec)
        .unwrap();
    assert!(rec.rounds[0].success);
    assert_eq!(rec.rounds[0].student_steps, 0);
    assert!(rec.student.is_empty());
    assert_eq!(rec.rounds[0].monitor_reward, 0.0);

    // The monitor walks right and back: the target is the start again.
    let mut rec = GameRecord::default();
    r.play_from(
        open_room(),
        &mut Script::new(&[R, Action::Left as u8, STOP], &[]),
        &mut rec,
    )
    .unwrap();
    assert!(rec.rounds[0].success && rec.student.is_empty());
}

#[test]
fn student_stop_is_a_failure_even_next_to_the_target() {
    let mut r = runner(one_round(GameConfig::default()));
    let mut rec = GameRecord::default();
    r.play_from(open_room(), &mut Script::new(&[R, STOP], &[STOP]), &mut rec)
        .unwrap();
    assert!(!rec.rounds[0].success);
    assert_eq!(rec.student.len(), 1);
    assert_eq!(rec.student[0].reward, 0.0);
    assert!(rec.student[0].done);
}

#[test]
fn auxiliary_penalty_after_n_consecutive_failures_then_count_restarts() {
    let cfg = GameConfig {
        rounds: 6,
        ..GameConfig::default()
    };
    let mut r = runner(cfg);
    let mut rec = GameRecord::default();
    // Every round: monitor stops after one move up; the student stops without moving.
    let monitor: Vec<u8> = [U, STOP].repeat(6);
    let student = [STOP; 6];
    r.play_from(open_room(), &mut Script::new(&monitor, &student), &mut rec)
        .unwrap();
    let rewards: Vec<f32> = rec.rounds.iter().map(|r| r.monitor_reward).collect();
    // n = 4, r = 2: the fourth failure is penalised (1 − 2), then the count starts again.
    assert_eq!(rewards, [1.0, 1.0, 1.0, -1.0, 1.0, 1.0]);
    assert_eq!(
        rec.rounds.iter().map(|r| r.penalised).collect::<Vec<_>>(),
        [false, false, false, true, false, false]
    );
    assert_eq!(r.failures(), 2);
}

#[test]
fn a_success_resets_the_failure_count() {
    let cfg = GameConfig {
        rounds: 5,
        ..GameConfig::default()
    };
    let mut r = runner(cfg);
    let mut rec = GameRecord::default();
    // Fail, fail, fail, succeed (monitor STOP, student STOP), fail: no penalty anywhere.
    let monitor = [U, STOP, U, STOP, U, STOP, STOP, U, STOP];
    let student = [STOP, STOP, STOP, STOP, STOP];
    r.play_from(open_room(), &mut Script::new(&monitor, &student), &mut rec)
        .unwrap();
    let successes: Vec<bool> = rec.rounds.iter().map(|r| r.success).collect();
    assert_eq!(successes, [false, false, false, true, false]);
    assert!(rec.rounds.iter().all(|r| !r.penalised));
    assert_eq!(r.failures(), 1);
}

#[test]
fn penalty_switch_off_never_penalises() {
    let cfg = GameConfig {
        rounds: 8,
        auxiliary_penalty: false,
        ..GameConfig::default()
    };
    let mut r = runner(cfg);
    let mut rec = GameRecord::default();
    let monitor: Vec<u8> = [U, STOP].repeat(8);
    r.play_from(
        open_room(),
        &mut Script::new(&monitor, &[STOP; 8]),
        &mut rec,
    )
    .unwrap();
    assert!(
        rec.rounds
            .iter()
            .all(|r| r.monitor_reward == 1.0 && !r.penalised)
    );
}

#[test]
fn relay_continues_from_the_students_state_after_success_and_resets_after_failure() {
    let cfg = GameConfig {
        rounds: 3,
        ..GameConfig::default()
    };
    let mut r = runner(cfg);
    let mut rec = GameRecord::default();
    // Round 1: success at (1, 0). Round 2 starts there: monitor right, STOP; student right
    // → success at (2, 0). Round 3 starts at (2, 0).
    let monitor = [R, STOP, R, STOP, U, STOP];
    let student = [R, R, STOP];
    r.play_from(open_room(), &mut Script::new(&monitor, &student), &mut rec)
        .unwrap();
    let relayed: Vec<bool> = rec.rounds.iter().map(|r| r.relayed).collect();
    assert_eq!(relayed, [false, true, true]);
    // The relayed round's first observation is the previous student's final state: the
    // monitor's first observation in round 2 equals the student's target of round 1.
    assert_eq!(rec.monitor[2].obs, rec.student[0].target);
    assert_eq!(rec.monitor[4].obs, rec.student[1].target);

    // After a failure the next round is fresh.
    let mut rec = GameRecord::default();
    let monitor = [U, STOP, R, STOP, R, STOP];
    let student = [STOP, STOP, STOP];
    r.play_from(open_room(), &mut Script::new(&monitor, &student), &mut rec)
        .unwrap();
    assert_eq!(
        rec.rounds.iter().map(|r| r.relayed).collect::<Vec<_>>(),
        [false, false, false]
    );
    // Fresh here is the fixed start, not where the student ended.
    assert_eq!(rec.monitor[2].obs, rec.monitor[0].obs);
}

#[test]
fn relay_switch_off_starts_every_round_fresh() {
    let cfg = GameConfig {
        rounds: 3,
        relay: false,
        ..GameConfig::default()
    };
    let mut r = runner(cfg);
    let mut rec = GameRecord::default();
    r.play_from(
        open_room(),
        &mut Script::new(&[STOP; 3], &[STOP; 3]),
        &mut rec,
    )
    .unwrap();
    assert!(rec.rounds.iter().all(|r| r.success && !r.relayed));

    // With random fresh layouts, every round of a relay-off game starts somewhere new.
    let mut r = random_runner(cfg);
    let mut rec = GameRecord::default();
    r.play(&mut Script::new(&[STOP; 3], &[STOP; 3]), &mut rec)
        .unwrap();
    assert_ne!(rec.monitor[0].obs, rec.monitor[1].obs);
    assert_ne!(rec.monitor[1].obs, rec.monitor[2].obs);
}

#[test]
fn after_k_consecutive_successes_the_next_game_starts_fresh() {
    let cfg = GameConfig::default(); // K = 4
    let mut r = runner(cfg);
    let mut rec = GameRecord::default();
    r.play_from(
        open_room(),
        &mut Script::new(&[STOP; 8], &[STOP; 8]),
        &mut rec,
    )
    .unwrap();
    r.play(&mut Script::new(&[STOP; 4], &[STOP; 4]), &mut rec)
        .unwrap();
    let relayed: Vec<bool> = rec.rounds.iter().map(|r| r.relayed).collect();
    assert_eq!(relayed, [false, true, true, true, false, true, true, true]);
}

#[test]
fn monitor_return_crosses_rounds_with_discount_0_7() {
    let cfg = GameConfig {
        rounds: 3,
        auxiliary_penalty: false,
        ..GameConfig::default()
    };
    let mut r = runner(cfg);
    let mut rec = GameRecord::default();
    // Round 1 fails (monitor reward 1), round 2 succeeds (0), round 3 fails (1).
    let monitor = [U, STOP, STOP, R, STOP];
    let student = [STOP, STOP, STOP];
    r.play_from(open_room(), &mut Script::new(&monitor, &student), &mut rec)
        .unwrap();
    let discounts: Vec<Option<f32>> = rec.monitor.iter().map(|m| m.discount).collect();
    assert_eq!(discounts, [None, Some(0.7), Some(0.7), None, Some(0.0)]);
    // With zero values and λ = 1, γ = 0.9 the returns are the discounted reward sums:
    // decision 0: 0.9·(1 + 0.7·(0 + 0.7·0.9·1)).
    let gamma = 0.9f32;
    let rewards: Vec<f32> = rec.monitor.iter().map(|m| m.reward).collect();
    let disc: Vec<f32> = rec
        .monitor
        .iter()
        .map(|m| m.discount.unwrap_or(gamma))
        .collect();
    let values = vec![0.0; rewards.len()];
    let mut adv = vec![0.0; rewards.len()];
    let mut ret = vec![0.0; rewards.len()];
    gae_discounted(&rewards, &values, &disc, 0.0, 1.0, &mut adv, &mut ret);
    let want = [
        0.9 * (1.0 + 0.7 * (0.0 + 0.7 * 0.9 * 1.0)),
        1.0 + 0.7 * (0.0 + 0.7 * 0.9),
        0.7 * 0.9,
        0.9,
        1.0,
    ];
    for (g, w) in ret.iter().zip(want) {
        assert!((g - w).abs() < 1e-6, "{ret:?} vs {want:?}");
    }
}
