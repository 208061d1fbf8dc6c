//! HGR on AntGather: the exported blob in the runtime gives the trainer's own greedy
//! actions, the weights do not depend on the thread count, a checkpoint resumes bit for
//! bit, the difference-encoder student's backward pass matches finite differences, and
//! the game keeps its bookkeeping on the ant.
use hgr_core::policy::Obs;
use hgr_core::rng::Pcg32;
use hgr_trainer::algo::game::{
    Decision, GameConfig, GamePlayers, GameRecord, RoundBook, play_game,
};
use hgr_trainer::algo::hgr::ant::{AntHgrConfig, AntHgrTrainer, GatherConfig, Stage};
use hgr_trainer::algo::hgr::settings::HgrSettings;
use hgr_trainer::algo::hgr::{TeacherGoals, TeacherInputs};
use hgr_trainer::engine::grad::Tensors;
use hgr_trainer::engine::loss::{self, LossStats, Target};
use hgr_trainer::engine::ppo::{PpoConfig, PpoModel};
use hgr_trainer::env::GameEnv;
use hgr_trainer::env::ant::gather::{AntGather, OBS_GATHER};
use hgr_trainer::env::ant::{
    Ant, AntGame, OBS_ANT, OBS_QVEL, OBS_TORSO_ROT, action_of, distance, load_model,
};
use hgr_trainer::nets::ant::{AntGoal, AntStudentInput, AntStudentModel, CODE, action_layout};

use crate::util::{check_all, randomise};

/// Two environments, a pretraining budget of one iteration, one evaluation episode.
fn small(seed: u64) -> AntHgrConfig {
    let settings = HgrSettings {
        num_envs: 3,
        pretrain_steps: Some(1),
        eval_episodes: 1,
        ..HgrSettings::ant()
    };
    settings.to_config(GatherConfig, seed, 1_000_000)
}

/// One pretraining and one fine-tuning iteration on `threads` threads.
fn two_iterations(cfg: AntHgrConfig, threads: usize) -> AntHgrTrainer {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    two_iterations_on(cfg, pool)
}

/// [`two_iterations`] on `pool`.
fn two_iterations_on(cfg: AntHgrConfig, pool: rayon::ThreadPool) -> AntHgrTrainer {
    let mut t = AntHgrTrainer::new(cfg).unwrap();
    pool.install(|| {
        assert_eq!(t.stage(), Stage::Pretrain);
        let s = t.iterate().unwrap();
        assert!(s.success_rate.is_finite() && s.episode_reward.is_nan());
        // The first iteration evaluates, and its row has the diagnostics.
        let d = s.diag;
        for rate in [d.death_rate, d.reach_rate] {
            assert!((0.0..=1.0).contains(&rate), "{d:?}");
        }
        assert!(
            d.target_distance > 0.0 && d.apples >= 0.0 && d.bombs >= 0.0,
            "{d:?}"
        );
        for r in [d.random_code_reward, d.oracle_reward] {
            assert!((-18.0..=8.0).contains(&r), "{d:?}");
        }
        assert_eq!(t.stage(), Stage::Finetune);
        let s = t.iterate().unwrap();
        assert!(s.episode_reward.is_finite() && s.success_rate.is_nan());
        assert!(s.eval_episode_reward.is_finite());
        // The second does not: its row carries the reward forward, not the diagnostics.
        assert!(s.diag.reach_rate.is_nan() && s.diag.oracle_reward.is_nan());
    });
    t
}

fn bits<T: Tensors + ?Sized>(net: &T) -> Vec<u32> {
    net.tensors()
        .iter()
        .flat_map(|t| t.iter().map(|v| v.to_bits()))
        .collect()
}

#[test]
fn ant_hgr_weights_do_not_depend_on_the_thread_count() {
    // The rollouts deal the slots' pieces (rounds, teacher decisions) to the threads as
    // they free up: three threads for three slots as well as one and two.
    let one = two_iterations(small(4), 1);
    for threads in [2, 3] {
        let other = two_iterations(small(4), threads);
        assert_eq!(bits(one.monitor()), bits(other.monitor()), "{threads}");
        assert_eq!(bits(one.student()), bits(other.student()), "{threads}");
        assert_eq!(bits(one.teacher()), bits(other.teacher()), "{threads}");
        assert_eq!(one.global_step(), other.global_step(), "{threads}");
    }
    // Training moved every network away from its initial weights.
    let fresh = AntHgrTrainer::new(small(4)).unwrap();
    assert_ne!(bits(one.monitor()), bits(fresh.monitor()));
    assert_ne!(bits(one.student()), bits(fresh.student()));
    assert_ne!(bits(one.teacher()), bits(fresh.teacher()));
}

#[test]
fn ant_hgr_vector_builds_give_the_baseline_bits() {
    // The ant's dense 125/145-value inputs and 8 × 5 heads run the same `simd::widest`
    // paths as the maze's networks: the baseline build must give the same checkpoint.
    let widest = two_iterations(small(4), 1);
    let baseline = two_iterations_on(small(4), hgr_trainer::engine::simd::baseline_pool(1));
    assert_eq!(bits(widest.monitor()), bits(baseline.monitor()));
    assert_eq!(bits(widest.student()), bits(baseline.student()));
    assert_eq!(bits(widest.teacher()), bits(baseline.teacher()));
    assert_eq!(widest.checkpoint().unwrap(), baseline.checkpoint().unwrap());
}

#[test]
fn ant_hgr_checkpoint_resumes_bit_for_bit() {
    let whole = two_iterations(small(6), 2);
    let mut first = AntHgrTrainer::new(small(6)).unwrap();
    first.iterate().unwrap();
    let bytes = first.checkpoint().unwrap();
    let mut resumed = AntHgrTrainer::restore(small(6), &bytes).unwrap();
    resumed.iterate().unwrap();
    assert_eq!(whole.checkpoint().unwrap(), resumed.checkpoint().unwrap());
    // Another run's checkpoint is refused, naming why.
    let err = AntHgrTrainer::restore(small(7), &bytes).unwrap_err();
    assert!(err.contains("another run"), "{err}");
}

#[test]
fn exported_ant_blob_in_the_runtime_gives_the_trainers_greedy_actions() {
    let absolute = same_greedy_actions_in_the_runtime(small(9));
    // Relative codes (z = φ(s_d) + code): the blob says so, and the runtime adds φ as the
    // trainer does, bit for bit.
    let mut cfg = small(9);
    cfg.relative_codes = true;
    let relative = same_greedy_actions_in_the_runtime(cfg);
    assert_ne!(absolute, relative, "relative codes changed no teacher code");
    // X-y subgoals (z = φ of the observation with the torso moved): the blob says so, and
    // the runtime moves the torso and encodes it as the trainer does, bit for bit.
    let mut cfg = small(9);
    cfg.teacher_goals = TeacherGoals::Xy;
    let xy = same_greedy_actions_in_the_runtime(cfg);
    assert_ne!(absolute, xy, "x-y subgoals changed no teacher code");
    // A teacher that does not see the ant's velocities and contact forces: the runtime,
    // which feeds it the whole observation, gives the same bits.
    let mut cfg = small(9);
    cfg.teacher_goals = TeacherGoals::Xy;
    cfg.teacher_inputs = TeacherInputs::PoseAndSensors;
    let pose = same_greedy_actions_in_the_runtime(cfg);
    assert_ne!(xy, pose, "hiding inputs changed no teacher code");
}

#[test]
fn a_pose_and_sensors_teacher_ignores_velocities_and_contact_forces() {
    let mut cfg = small(9);
    cfg.teacher_inputs = TeacherInputs::PoseAndSensors;
    let trained = two_iterations(cfg.clone(), 2);
    let fresh = AntHgrTrainer::new(cfg).unwrap();
    // Their first-layer weights start and stay at 0; the others train.
    let hidden = trained.teacher().l1.as_slice().len() / OBS_GATHER;
    let column = |t: &AntHgrTrainer, j: usize| {
        t.teacher().l1.as_slice()[j * hidden..(j + 1) * hidden].to_vec()
    };
    for j in 0..OBS_GATHER {
        let unseen = (OBS_QVEL..OBS_TORSO_ROT).contains(&j);
        assert_eq!(
            column(&trained, j).iter().all(|&w| w == 0.0),
            unseen,
            "input {j}"
        );
        // The pose's values are never all zero, so their columns always get a gradient.
        if j < OBS_QVEL {
            assert_ne!(
                column(&trained, j),
                column(&fresh, j),
                "input {j} did not train"
            );
        }
    }
    // So its code does not move when they do.
    let env = AntGather::new(load_model().unwrap(), 5).unwrap();
    let mut obs = [0.0f32; OBS_GATHER];
    env.observe(&mut obs);
    let code = trained.teacher().greedy_code(Obs::Dense(&obs)).unwrap();
    let mut shaken = obs;
    for (k, v) in shaken[OBS_QVEL..OBS_TORSO_ROT].iter_mut().enumerate() {
        *v += 3.0 + k as f32;
    }
    assert_eq!(
        trained.teacher().greedy_code(Obs::Dense(&shaken)).unwrap(),
        code
    );
    // The whole observation's teacher does move.
    let all = two_iterations(small(9), 2);
    assert_ne!(
        all.teacher().greedy_code(Obs::Dense(&shaken)).unwrap(),
        all.teacher().greedy_code(Obs::Dense(&obs)).unwrap()
    );
    let err = maze_error(HgrSettings {
        teacher_inputs: TeacherInputs::PoseAndSensors,
        ..HgrSettings::default()
    });
    assert!(
        err.contains("teacher_inputs") && err.contains("MazeBase"),
        "{err}"
    );
}

#[test]
fn an_xy_teacher_trains_only_the_two_code_values_its_subgoal_reads() {
    use hgr_core::subgoal::XY_CODES;
    // The mean head's weights into code value `k`, and its log-std.
    let head = |t: &AntHgrTrainer, k: usize| {
        let w = t.teacher().mean.as_slice();
        let mut row: Vec<f32> = w.iter().skip(k).step_by(CODE).copied().collect();
        row.push(t.teacher().log_std[k]);
        row
    };
    let mut cfg = small(9);
    cfg.teacher_goals = TeacherGoals::Xy;
    let fresh = AntHgrTrainer::new(cfg.clone()).unwrap();
    let trained = two_iterations(cfg, 2);
    for k in 0..CODE {
        assert_eq!(
            head(&trained, k) == head(&fresh, k),
            k >= XY_CODES,
            "code value {k}"
        );
    }
    // With codes the student reads whole, every value trains.
    let fresh = AntHgrTrainer::new(small(9)).unwrap();
    let trained = two_iterations(small(9), 2);
    for k in 0..CODE {
        assert_ne!(head(&trained, k), head(&fresh, k), "code value {k}");
    }
}

/// Runs the runtime's controller on `cfg`'s trained agent beside the trainer's greedy rule
/// for 300 steps, asserting the same bins and codes each step; returns the codes.
fn same_greedy_actions_in_the_runtime(cfg: AntHgrConfig) -> Vec<u32> {
    let relative = cfg.relative_codes;
    let xy = cfg.teacher_goals == TeacherGoals::Xy;
    let trainer = two_iterations(cfg, 2);
    let blob = trainer.export_blob().unwrap();
    let mut agent = hgr_runtime::AntGatherAgent::boxed();
    let spec = *agent.load(&blob).unwrap();
    assert_eq!(spec, trainer.spec().unwrap());
    assert_eq!(spec.relative_codes(), relative);
    assert_eq!(spec.xy_goals(), xy);
    assert_eq!(spec.t_teacher(), 50);
    assert_eq!(spec.bin_values(), &[-150.0, -75.0, 0.0, 75.0, 150.0]);
    let mut controller = hgr_runtime::Controller::new(&*agent).unwrap();
    let mut env = AntGather::new(load_model().unwrap(), 12).unwrap();
    let mut obs = [0.0f32; OBS_GATHER];
    let mut z = [0.0f32; CODE];
    let (mut runtime_bins, mut torques) = ([0u8; 8], [0.0f32; 8]);
    let mut distinct = std::collections::BTreeSet::new();
    let mut codes = Vec::new();
    for step in 0..300 {
        if env.done() {
            break;
        }
        env.observe(&mut obs);
        let ours = trainer.greedy_action(&obs, step, &mut z).unwrap();
        let d = controller
            .act_continuous(&obs, &mut runtime_bins, &mut torques)
            .unwrap();
        assert_eq!(d.teacher_acted, step % 50 == 0);
        assert_eq!(ours, runtime_bins, "step {step}");
        for (k, &b) in ours.iter().enumerate() {
            assert_eq!(
                f64::from(torques[k]),
                hgr_trainer::env::ant::BIN_TORQUES[usize::from(b)]
            );
        }
        assert_eq!(
            controller.code(),
            &z[..],
            "step {step}: teacher codes differ"
        );
        if d.teacher_acted {
            codes.extend(z.iter().map(|v| v.to_bits()));
        }
        if d.teacher_acted && xy {
            // The subgoal moves the torso by the teacher's first two mapped values.
            let code = trainer.teacher().greedy_code(Obs::Dense(&obs)).unwrap();
            let mut target = [0.0f32; OBS_ANT];
            hgr_core::subgoal::xy_subgoal(&obs[..OBS_ANT], &code, &mut target).unwrap();
            let want = trainer.student().phi.embed(Obs::Dense(&target)).unwrap();
            assert_eq!(z, want, "step {step}: z is not φ of the x-y subgoal");
        }
        distinct.insert(ours);
        env.step(&action_of(&ours)).unwrap();
    }
    assert!(distinct.len() > 1, "the agent never changed its action");
    codes
}

#[test]
fn ant_student_difference_backward_matches_finite_differences() {
    // The student on g = φ(s*) − φ(s) (and g = z − φ(s)): the imitation loss's gradient
    // reaches φ through both terms.
    let mut rng = Pcg32::new(8, 1);
    let mut net = AntStudentModel::new(&mut rng);
    randomise(&mut net, &mut rng, 0.15);
    let obs: [f32; OBS_ANT] = core::array::from_fn(|_| rng.next_f32() * 2.0 - 1.0);
    let target: [f32; OBS_ANT] = core::array::from_fn(|_| rng.next_f32() * 2.0 - 1.0);
    let code: [f32; CODE] = core::array::from_fn(|_| rng.next_f32() * 4.0 - 2.0);
    let action = [0u8, 1, 2, 3, 4, 0, 2, 4];
    let t = Target {
        w_ppo: 0.0,
        w_bc: 1.0,
        ..Target::default()
    };
    let coefs = PpoConfig::default().coefs();
    for goal in [AntGoal::Target(target), AntGoal::Code(code)] {
        let input = AntStudentInput { obs, goal, action };
        let mut grad = net.zeroed();
        let mut stats = LossStats::default();
        net.sample_grad(&input, &t, &coefs, 1.0, &mut grad, &mut stats)
            .unwrap();
        check_all(&net, &*grad, |n: &AntStudentModel| {
            let g = n.code(&obs, &goal).unwrap();
            let mut acts = hgr_core::policy::StudentActs::ZERO;
            n.student.forward(Obs::Dense(&obs), &g, &mut acts).unwrap();
            -f64::from(loss::categorical_log_prob(
                &acts.logits,
                action_layout(),
                &action,
            ))
        });
    }
}

#[test]
fn ant_config_refuses_bad_values_by_key() {
    let bad = |f: fn(&mut HgrSettings), needle: &str| {
        let mut s = HgrSettings::ant();
        f(&mut s);
        let err = s.to_config(GatherConfig, 1, 1000).validate().unwrap_err();
        assert!(err.contains(needle), "{needle:?} not in {err:?}");
    };
    bad(|s| s.teacher_decisions = 19, "teacher_decisions 19");
    bad(|s| s.t_teacher = 0, "t_teacher");
    bad(|s| s.game.t_student = 0, "game.t_student");
    bad(|s| s.game.penalty = 1.0, "game.penalty");
    bad(|s| s.num_envs = 0, "num_envs");
    bad(|s| s.pretrain_steps = Some(1001), "pretrain_steps");
    bad(|s| s.teacher_ppo.clip = -1.0, "teacher_ppo.clip");
    bad(|s| s.imitation = f32::NAN, "imitation");
    bad(|s| s.eval_seed_offset = u64::MAX, "eval_seed_offset");
    // The paper's values are the defaults.
    let d = HgrSettings::ant();
    assert_eq!(
        (d.game.t_monitor, d.game.t_student, d.game.rounds),
        (50, 70, 4)
    );
    assert_eq!((d.t_teacher, d.teacher_decisions), (50, 20));
    assert!(d.game.relay && d.game.auxiliary_penalty && d.pretrain && d.finetune);
    assert_eq!(d.imitation, 0.03);
    assert_eq!(d.monitor_ppo.ent_coef, 0.01);
}

#[test]
fn ant_switches_pick_the_stages_and_the_game_rules() {
    // Without pretraining the first iteration fine-tunes; without fine-tuning nothing is
    // trained after pretraining (the student is driven by random codes).
    let mut cfg = small(2);
    cfg.pretrain = false;
    let mut t = AntHgrTrainer::new(cfg).unwrap();
    assert_eq!(t.stage(), Stage::Finetune);
    let before = (bits(t.student()), bits(t.teacher()));
    t.iterate().unwrap();
    assert_ne!(before, (bits(t.student()), bits(t.teacher())));

    let mut cfg = small(2);
    cfg.finetune = false;
    let mut t = AntHgrTrainer::new(cfg).unwrap();
    t.iterate().unwrap();
    assert_eq!(t.stage(), Stage::Finetune);
    let before = (bits(t.student()), bits(t.teacher()));
    let s = t.iterate().unwrap();
    assert!(s.episode_reward.is_finite());
    assert_eq!(before, (bits(t.student()), bits(t.teacher())));

    // HSP: relay and penalty off. Every round starts fresh and none is penalised.
    let mut cfg = small(2);
    cfg.num_envs = 4;
    cfg.games_per_iteration = 2;
    cfg.game.relay = false;
    cfg.game.auxiliary_penalty = false;
    let s = AntHgrTrainer::new(cfg).unwrap().iterate().unwrap();
    assert_eq!((s.relay_rate, s.penalty_rate), (0.0, 0.0));
}

#[test]
fn round_book_keeps_the_penalty_and_relay_rules() {
    let cfg = GameConfig::default();
    let mut book = RoundBook::default();
    book.start_game();
    // n = 4 consecutive failures: the fourth is penalised (R'_M = 1 − 2) and the count
    // restarts; a failure never relays.
    for k in 1..=4 {
        let (reward, penalised, relay) = book.close_round(&cfg, false);
        assert_eq!((penalised, relay), (k == 4, false), "failure {k}");
        assert_eq!(reward, if k == 4 { -1.0 } else { 1.0 });
    }
    assert_eq!(book.failures, 0);
    // A success resets the count and relays, until K = 4 in a row: the fourth starts fresh.
    book.close_round(&cfg, false);
    let relays: Vec<bool> = (0..5).map(|_| book.close_round(&cfg, true).2).collect();
    assert_eq!(relays, [true, true, true, false, true]);
    assert_eq!(book.failures, 0);
    // Off switches: no penalty, no relay.
    let off = GameConfig {
        relay: false,
        auxiliary_penalty: false,
        ..cfg
    };
    let mut book = RoundBook::new(3);
    assert_eq!(book.close_round(&off, false), (1.0, false, false));
    assert_eq!(book.close_round(&off, true), (0.0, false, false));
}

#[test]
fn ant_diagnostics_do_not_depend_on_the_thread_count() {
    let t = AntHgrTrainer::new(small(5)).unwrap();
    let on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| t.diagnostics(6, 3, 1_000_000).unwrap())
    };
    let one = on(1);
    assert_eq!(one, on(2));
    // Seeds are evaluation seeds: another offset is another measurement.
    assert_eq!(one.random.episodes, 3);
    assert!((0.0..=1.0).contains(&one.reach_rate), "{one:?}");
}

#[test]
fn the_reach_rate_splits_into_targets_within_epsilon_and_the_farther_ones() {
    // A target within ε of its start counts as reached before the student moves, so the
    // reach rate is the near share plus the far share times the far reach rate.
    let t = AntHgrTrainer::new(small(5)).unwrap();
    let d = t.diagnostics(24, 1, 1_000_000).unwrap();
    assert!((0.0..=1.0).contains(&d.far_share), "{d:?}");
    assert!((0.0..=1.0).contains(&d.far_reach_rate), "{d:?}");
    let split = (1.0 - d.far_share) + d.far_share * d.far_reach_rate;
    assert!((d.reach_rate - split).abs() < 1e-12, "{d:?}: {split}");
    // An untrained monitor's 50 moves leave some targets farther than ε (0.25 m).
    assert!(d.far_share > 0.0, "{d:?}");
    // The torso moves under 2 m in a 70-step turn, so it cannot gain more than that.
    assert!(
        d.far_progress.is_finite() && d.far_progress.abs() < 2.0,
        "{d:?}"
    );
    // Targets that moved, and subgoals that move the torso, give goals away from 0 under a
    // fresh φ (whose first layer reads the torso's x-y).
    for norm in [d.target_goal_norm, d.oracle_goal_norm] {
        assert!(norm.is_finite() && norm > 0.0, "{d:?}");
    }
}

/// A tensor-by-tensor comparison of a batched gradient with the per-sample sum.
fn assert_close<T: Tensors>(got: &T, want: &T, what: &str) {
    for (t, (x, y)) in got.tensors().iter().zip(want.tensors()).enumerate() {
        for (k, (a, b)) in x.iter().zip(y).enumerate() {
            assert!(
                (a - b).abs() <= 1e-5 + 1e-4 * b.abs(),
                "{what}: tensor {t} element {k}: {a} vs {b}"
            );
        }
    }
}

/// `model`'s batched chunk pass on `inputs[idx]` against its per-sample passes summed in the
/// same order: the loss sums bit-identical, the gradients within [`assert_close`].
fn check_chunk<M: PpoModel>(
    model: &M,
    inputs: &[M::Input],
    idx: &[u32],
    targets: &[Target],
    grad: &mut M,
    scratch: &mut hgr_trainer::engine::grad::ChunkScratch,
    what: &str,
) {
    let coefs = PpoConfig::default().coefs();
    let mut got = LossStats::default();
    model
        .chunk_grad(inputs, idx, targets, &coefs, 0.5, grad, scratch, &mut got)
        .unwrap();
    let (mut want_grad, mut want) = (model.zeroed(), LossStats::default());
    for (&i, t) in idx.iter().zip(targets) {
        model
            .sample_grad(
                &inputs[i as usize],
                t,
                &coefs,
                0.5,
                &mut want_grad,
                &mut want,
            )
            .unwrap();
    }
    assert_eq!(format!("{got:?}"), format!("{want:?}"), "{what}");
    assert_close(grad, &*want_grad, what);
}

/// Random PPO and imitation targets for `n` samples.
fn random_targets(n: usize, rng: &mut Pcg32) -> Vec<Target> {
    (0..n)
        .map(|k| {
            if k % 5 == 4 {
                Target {
                    w_ppo: 0.0,
                    w_bc: 0.5,
                    ..Target::default()
                }
            } else {
                Target {
                    logp_old: -12.0 + rng.next_f32(),
                    advantage: rng.next_f32() * 2.0 - 1.0,
                    ret: rng.next_f32() * 2.0 - 1.0,
                    w_ppo: 1.0,
                    w_bc: 0.0,
                }
            }
        })
        .collect()
}

/// The ant's batched passes (student + φ in the difference form, the monitor; dense first
/// layers as products over blocks) against the per-sample backward passes summed, on three
/// chunks of more than one block through one buffer (the second with codes only): the loss sums are bit-identical (so
/// the forward activations are the core's bits) and the gradients agree to rounding.
#[test]
fn ant_batched_chunk_grads_match_the_per_sample_sum() {
    use hgr_trainer::engine::grad::{ChunkScratch, SUB_BLOCK};
    use hgr_trainer::nets::ant::{AntMonitorInput, new_monitor};
    let mut rng = Pcg32::new(9, 3);
    let mut student = AntStudentModel::new(&mut rng);
    randomise(&mut student, &mut rng, 0.15);
    let monitor = new_monitor(&mut rng);
    let vec_of = |rng: &mut Pcg32| -> [f32; OBS_ANT] {
        core::array::from_fn(|_| rng.next_f32() * 2.0 - 1.0)
    };
    let (mut s_grad, mut m_grad) = (student.zeroed(), monitor.zeroed());
    let (mut s_scratch, mut m_scratch) = (ChunkScratch::default(), ChunkScratch::default());
    // Mixed goals, then a chunk of codes only (fine-tuning's), then mixed again.
    for round in 0..3 {
        let n = SUB_BLOCK + 29 + 40 * round;
        let s_inputs: Vec<AntStudentInput> = (0..n)
            .map(|k| AntStudentInput {
                obs: vec_of(&mut rng),
                goal: if round == 1 || k % 3 == 2 {
                    AntGoal::Code(core::array::from_fn(|_| rng.next_f32() * 4.0 - 2.0))
                } else {
                    AntGoal::Target(vec_of(&mut rng))
                },
                action: core::array::from_fn(|_| (rng.next_u32() % 5) as u8),
            })
            .collect();
        let m_inputs: Vec<AntMonitorInput> = (0..n)
            .map(|_| AntMonitorInput {
                obs: vec_of(&mut rng),
                time: rng.next_f32(),
                action: core::array::from_fn(|_| (rng.next_u32() % 5) as u8),
            })
            .collect();
        let targets = random_targets(n, &mut rng);
        // Shuffled indices, as a minibatch's.
        let mut idx: Vec<u32> = (0..n as u32).collect();
        for k in (1..n).rev() {
            idx.swap(k, rng.next_u32() as usize % (k + 1));
        }

        let what = format!("student round {round}");
        check_chunk(
            &student,
            &s_inputs,
            &idx,
            &targets,
            &mut s_grad,
            &mut s_scratch,
            &what,
        );
        let what = format!("monitor round {round}");
        check_chunk(
            &*monitor,
            &m_inputs,
            &idx,
            &targets,
            &mut m_grad,
            &mut m_scratch,
            &what,
        );
    }
}

/// Uniformly random bins for both players (their choices do not depend on rewards).
struct RandomPlayers(Pcg32);

impl<'a> GamePlayers<AntGame<'a>> for RandomPlayers {
    fn monitor(&mut self, _obs: &[f32; OBS_ANT], _time: f32) -> Result<Decision<[u8; 8]>, String> {
        Ok(self.decide())
    }

    fn student(
        &mut self,
        _obs: &[f32; OBS_ANT],
        _target: &[f32; OBS_ANT],
    ) -> Result<Decision<[u8; 8]>, String> {
        Ok(self.decide())
    }
}

impl RandomPlayers {
    fn decide(&mut self) -> Decision<[u8; 8]> {
        let action = core::array::from_fn(|_| self.0.below(5) as u8);
        Decision {
            action,
            logp: 0.0,
            value: 0.0,
        }
    }
}

/// Two games of random play on the ant with the given progress reward.
fn random_games(progress_reward: f32) -> GameRecord<[f32; OBS_ANT], [u8; 8]> {
    let cfg = GameConfig {
        t_monitor: 50,
        t_student: 70,
        progress_reward,
        ..GameConfig::default()
    };
    cfg.validate_up_to(1000).unwrap();
    let mut ant = Ant::new(load_model().unwrap(), 3).unwrap();
    let mut seeds = Pcg32::for_stream(3, 1);
    let mut env = AntGame {
        ant: &mut ant,
        seeds: &mut seeds,
    };
    let mut players = RandomPlayers(Pcg32::for_stream(3, 2));
    let mut book = RoundBook::default();
    let mut record = GameRecord::default();
    for _ in 0..2 {
        let start = env.fresh().unwrap();
        play_game(&cfg, &mut book, &mut env, start, &mut players, &mut record).unwrap();
    }
    record
}

#[test]
fn the_progress_reward_pays_each_move_the_torso_distance_it_gained() {
    let c = 2.5f32;
    let off = random_games(0.0);
    let on = random_games(c);
    // The reward does not change what is played.
    assert_eq!(off.rounds.len(), on.rounds.len());
    assert_eq!(off.student.len(), on.student.len());
    assert!(
        off.student.len() > 70,
        "{} student steps",
        off.student.len()
    );
    let mut paid = 0;
    for (k, (a, b)) in off.student.iter().zip(&on.student).enumerate() {
        assert_eq!((a.obs, a.target, a.decision), (b.obs, b.target, b.decision));
        assert_eq!(a.done, b.done);
        // Off, the reward is the paper's: R_S (0 or 1) plus the death reward.
        assert!(
            [0.0, 1.0, -10.0, -9.0].contains(&a.reward),
            "step {k}: {}",
            a.reward
        );
        if a.done {
            continue;
        }
        // Within a turn the next step's observation is where this move ended.
        let next = &on.student[k + 1];
        let gained = distance(&b.obs, &b.target) - distance(&next.obs, &b.target);
        assert_eq!(b.reward, a.reward + c * gained, "step {k}");
        paid += usize::from(gained != 0.0);
    }
    assert!(paid > 70, "{paid} moves changed the distance");
}

#[test]
fn the_progress_reward_is_refused_on_mazebase_and_when_negative_or_nan() {
    let with = |progress_reward| GameConfig {
        progress_reward,
        ..GameConfig::default()
    };
    let e = with(1.0).validate().unwrap_err();
    assert!(
        e.contains("progress_reward") && e.contains("MazeBase"),
        "{e}"
    );
    assert!(with(0.0).validate().is_ok());
    for bad in [-1.0, f32::NAN, f32::INFINITY] {
        let e = with(bad).validate_up_to(1000).unwrap_err();
        assert!(e.contains("progress_reward"), "{e}");
    }
    assert!(with(4.0).validate_up_to(1000).is_ok());
}

#[test]
fn teacher_imitation_pulls_the_teacher_toward_the_scripted_subgoals() {
    use hgr_trainer::algo::hgr::TeacherImitation;
    // Fine-tuning from the first iteration, the teacher imitating the scripted subgoal's
    // code at every decision: −log π_T(a*) falls as its Gaussian narrows onto them.
    let run = |imitation: TeacherImitation, iterations: usize| {
        let mut cfg = small(5);
        cfg.pretrain = false;
        cfg.teacher_imitation = imitation;
        let mut t = AntHgrTrainer::new(cfg).unwrap();
        let losses: Vec<f64> = (0..iterations)
            .map(|_| t.iterate().unwrap().teacher.imitation)
            .collect();
        let log_std = t.teacher().log_std.iter().sum::<f32>() / CODE as f32;
        (losses, log_std)
    };
    let on = TeacherImitation {
        coef: 1.0,
        ..TeacherImitation::default()
    };
    let (losses, narrowed) = run(on, 8);
    assert!(
        losses.iter().all(|l| l.is_finite() && *l != 0.0),
        "{losses:?}"
    );
    let (first, last) = (losses[0], losses[losses.len() - 1]);
    assert!(
        last < first - 0.3,
        "imitation loss {first} -> {last}: {losses:?}"
    );
    // Off by default: no imitation samples, so no imitation loss, and PPO alone leaves the
    // Gaussian wider.
    let (off, wide) = run(TeacherImitation::default(), 8);
    assert!(off.iter().all(|l| *l == 0.0), "{off:?}");
    assert!(
        narrowed < wide - 0.05,
        "mean log-std {narrowed} imitating, {wide} not"
    );
    // `steps` ends it: 1 step of fine-tuning, so only the first iteration imitates.
    let (once, _) = run(
        TeacherImitation {
            steps: Some(1),
            ..on
        },
        2,
    );
    assert!(once[0] > 0.0 && once[1] == 0.0, "{once:?}");
}

/// The error `settings` get on a 7×7 Task 3 maze (they must be refused there).
fn maze_error(settings: HgrSettings) -> String {
    let cfg = settings.to_config(hgr_core::maze::Config::new(7, 7, 3).unwrap(), 1, 1000);
    cfg.validate().unwrap_err()
}

#[test]
fn teacher_imitation_is_refused_on_mazebase_and_with_bad_values() {
    use hgr_trainer::algo::hgr::TeacherImitation;
    let bad = |t: TeacherImitation, needle: &str| {
        let s = HgrSettings {
            teacher_imitation: t,
            ..HgrSettings::ant()
        };
        let err = s.to_config(GatherConfig, 1, 1000).validate().unwrap_err();
        assert!(err.contains(needle), "{needle:?} not in {err:?}");
    };
    let d = TeacherImitation::default();
    bad(
        TeacherImitation { coef: -1.0, ..d },
        "teacher_imitation.coef",
    );
    bad(
        TeacherImitation {
            coef: f32::NAN,
            ..d
        },
        "teacher_imitation.coef",
    );
    bad(
        TeacherImitation { reach: 0.0, ..d },
        "teacher_imitation.reach",
    );
    bad(
        TeacherImitation {
            reach: f32::INFINITY,
            ..d
        },
        "teacher_imitation.reach",
    );
    let err = maze_error(HgrSettings {
        teacher_imitation: TeacherImitation { coef: 0.5, ..d },
        ..HgrSettings::default()
    });
    assert!(
        err.contains("teacher_imitation.coef") && err.contains("MazeBase"),
        "{err}"
    );
}

#[test]
fn teacher_shaping_trains_the_teacher_on_its_sensors_and_reports_the_task_reward() {
    // Fine-tuning from the first iteration: the first rollout is the same bits with and
    // without the shaping (it only enters the teacher's update), so the reported epoch
    // reward is the same, while the teacher's update, and the teacher after it, differ.
    let run = |shaping: f32| {
        let mut cfg = small(6);
        cfg.pretrain = false;
        cfg.teacher_shaping = shaping;
        let mut t = AntHgrTrainer::new(cfg).unwrap();
        let s = t.iterate().unwrap();
        (s.episode_reward, s.teacher.value, t.teacher().log_std)
    };
    let (plain_reward, plain_value, plain_std) = run(0.0);
    let (shaped_reward, shaped_value, shaped_std) = run(2.0);
    assert!(plain_reward.is_finite());
    assert_eq!(plain_reward.to_bits(), shaped_reward.to_bits());
    assert_ne!(plain_value.to_bits(), shaped_value.to_bits());
    assert_ne!(plain_std, shaped_std);
}

#[test]
fn teacher_shaping_is_refused_on_mazebase_and_when_negative_or_nan() {
    for bad in [-1.0, f32::NAN, f32::INFINITY] {
        let s = HgrSettings {
            teacher_shaping: bad,
            ..HgrSettings::ant()
        };
        let err = s.to_config(GatherConfig, 1, 1000).validate().unwrap_err();
        assert!(err.contains("teacher_shaping"), "{err}");
    }
    let ok = HgrSettings {
        teacher_shaping: 1.0,
        ..HgrSettings::ant()
    };
    assert!(ok.to_config(GatherConfig, 1, 1000).validate().is_ok());
    let err = maze_error(HgrSettings {
        teacher_shaping: 1.0,
        ..HgrSettings::default()
    });
    assert!(
        err.contains("teacher_shaping") && err.contains("MazeBase"),
        "{err}"
    );
}

#[test]
fn xy_teacher_goals_are_refused_on_mazebase_and_beside_relative_codes_or_imitation() {
    use hgr_trainer::algo::hgr::TeacherImitation;
    let xy = HgrSettings {
        teacher_goals: TeacherGoals::Xy,
        ..HgrSettings::ant()
    };
    assert!(xy.to_config(GatherConfig, 1, 1000).validate().is_ok());
    let refused = |s: HgrSettings, needle: &str| {
        let err = s.to_config(GatherConfig, 1, 1000).validate().unwrap_err();
        assert!(
            err.contains("teacher_goals") && err.contains(needle),
            "{needle:?} not in {err:?}"
        );
    };
    refused(
        HgrSettings {
            relative_codes: true,
            ..xy.clone()
        },
        "relative_codes",
    );
    refused(
        HgrSettings {
            teacher_imitation: TeacherImitation {
                coef: 1.0,
                ..TeacherImitation::default()
            },
            ..xy.clone()
        },
        "teacher_imitation.coef",
    );
    let err = maze_error(HgrSettings {
        teacher_goals: TeacherGoals::Xy,
        ..HgrSettings::default()
    });
    assert!(
        err.contains("teacher_goals") && err.contains("MazeBase"),
        "{err}"
    );
}
