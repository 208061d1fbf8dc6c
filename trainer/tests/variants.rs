//! The named variants against the mechanisms they name, with scripted players (no learning
//! runs): relay and penalty each change only their own part of the game, and the stage
//! switches only which stage trains.
use hgr_core::maze::{Action, State, Task};
use hgr_core::rng::Pcg32;
use hgr_trainer::algo::game::{
    Decision, GameConfig, GameRecord, GameRunner, Players, RoundSummary,
};
use hgr_trainer::algo::hgr::{HgrTrainer, MazeHgr, Stage};
use hgr_trainer::algo::variants::Variant;
use hgr_trainer::config::RunConfig;
use hgr_trainer::nets::maze::same_bits;

/// The monitor moves right once and stops, every round; the student always plays `student`
/// (right: it reaches the target; stop: it fails).
struct Fixed {
    moved: bool,
    student: u8,
}

impl Players for Fixed {
    fn monitor(&mut self, _obs: &[u16], _time: f32) -> Result<Decision, String> {
        let action = if self.moved {
            Action::Stop
        } else {
            Action::Right
        } as u8;
        self.moved = !self.moved;
        Ok(Decision {
            action,
            logp: 0.0,
            value: 0.0,
        })
    }
    fn student(&mut self, _obs: &[u16], _target: &[u16]) -> Result<Decision, String> {
        Ok(Decision {
            action: self.student,
            logp: 0.0,
            value: 0.0,
        })
    }
}

fn room() -> State {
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

fn play(game: GameConfig, student: Action) -> GameRecord {
    let mut runner =
        GameRunner::new(game, room().config(), Pcg32::new(1, 1)).with_fixed_start(room());
    let mut players = Fixed {
        moved: false,
        student: student as u8,
    };
    let mut record = GameRecord::default();
    for _ in 0..3 {
        runner.play(&mut players, &mut record).unwrap();
    }
    record
}

fn game_of(v: Variant) -> GameConfig {
    let mut cfg = RunConfig::default();
    v.apply(&mut cfg);
    cfg.hgr.game
}

fn without_rewards(rounds: &[RoundSummary]) -> Vec<(bool, usize, bool, usize)> {
    rounds
        .iter()
        .map(|r| (r.relayed, r.monitor_moves, r.success, r.student_steps))
        .collect()
}

#[test]
fn relay_and_penalty_each_change_only_their_own_mechanism() {
    let variants = [
        Variant::Hgr,
        Variant::Hsp,
        Variant::PenaltyOnly,
        Variant::RelayOnly,
    ];
    // (variant, relay expected, penalty expected) by the name alone.
    let named = [(true, true), (false, false), (false, true), (true, false)];
    let fail_hsp = play(game_of(Variant::Hsp), Action::Stop);
    let win_hsp = play(game_of(Variant::Hsp), Action::Right);
    for (v, (relay, penalty)) in variants.into_iter().zip(named) {
        let game = game_of(v);
        assert_eq!(
            (game.relay, game.auxiliary_penalty),
            (relay, penalty),
            "{}",
            v.name()
        );
        // A student that always fails: the relay has nothing to do, so only the penalty
        // can differ from HSP, and only in the monitor's rewards.
        let fail = play(game, Action::Stop);
        assert_eq!(
            fail.rounds.iter().any(|r| r.penalised),
            penalty,
            "{}: penalty fires iff named",
            v.name()
        );
        assert_eq!(
            without_rewards(&fail.rounds),
            without_rewards(&fail_hsp.rounds),
            "{}",
            v.name()
        );
        assert_eq!(fail.student, fail_hsp.student, "{}", v.name());
        if !penalty {
            assert_eq!(fail, fail_hsp, "{}", v.name());
        }
        // A student that always succeeds: the penalty never fires, so only the relay can
        // differ from HSP.
        let win = play(game, Action::Right);
        assert!(win.rounds.iter().all(|r| !r.penalised));
        assert_eq!(
            win.rounds.iter().any(|r| r.relayed),
            relay,
            "{}: relay happens iff named",
            v.name()
        );
        if !relay {
            assert_eq!(win, win_hsp, "{}", v.name());
        }
    }
}

fn small(v: Variant) -> RunConfig {
    let mut cfg = RunConfig::default();
    v.apply(&mut cfg);
    cfg.total_steps = 6_000;
    cfg.env.width = 7;
    cfg.env.height = 7;
    cfg.hgr.num_envs = 8;
    cfg.hgr.pretrain_steps = Some(3_000);
    cfg.hgr.eval_episodes = 10;
    cfg
}

/// Iterates until fine-tuning is next, then returns the trainer and the student before the
/// first fine-tuning iteration, and the trainer after it.
fn across_the_stage_boundary(v: Variant) -> (HgrTrainer, HgrTrainer) {
    let cfg = small(v).hgr_config().unwrap();
    let mut t = MazeHgr::new(cfg.clone()).unwrap();
    let mut stages = vec![];
    while t.stage() == Stage::Pretrain {
        stages.push(t.iterate().unwrap().stage);
    }
    let before = MazeHgr::restore(cfg, &t.checkpoint().unwrap()).unwrap();
    t.iterate().unwrap();
    (before, t)
}

#[test]
fn stage_switches_change_only_which_stage_trains() {
    // HGR: the fine-tuning iteration trains student and teacher.
    let (before, after) = across_the_stage_boundary(Variant::Hgr);
    assert!(!same_bits(before.student(), after.student()));
    assert!(!same_bits(before.teacher(), after.teacher()));
    // Without fine-tuning: pretraining as HGR's, bit for bit, then nothing trains.
    let (nf_before, nf_after) = across_the_stage_boundary(Variant::NoFinetune);
    assert!(
        same_bits(nf_before.student(), before.student()),
        "same pretraining as HGR"
    );
    assert!(same_bits(nf_before.monitor(), before.monitor()));
    assert!(same_bits(nf_before.student(), nf_after.student()));
    assert!(same_bits(nf_before.teacher(), nf_after.teacher()));
    // Without pretraining: fine-tuning from the first iteration, the monitor never trains.
    let cfg = small(Variant::NoPretrain).hgr_config().unwrap();
    let mut t = MazeHgr::new(cfg).unwrap();
    let fresh = MazeHgr::new(small(Variant::Hgr).hgr_config().unwrap()).unwrap();
    assert_eq!(t.stage(), Stage::Finetune);
    assert_eq!(t.iterate().unwrap().stage, Stage::Finetune);
    assert!(same_bits(t.monitor(), fresh.monitor()));
    assert!(!same_bits(t.student(), fresh.student()));
}
