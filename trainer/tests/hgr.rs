//! HGR on MazeBase: both stages run, the stage switches, and the same seed gives the same
//! weights on one thread or two.
use hgr_core::maze;
use hgr_trainer::algo::hgr::{HgrConfig, HgrTrainer, MazeHgr, Stage, StudentFinetune};
use hgr_trainer::nets::maze::same_bits;

fn small(seed: u64) -> HgrConfig {
    let mut cfg = HgrConfig::new(maze::Config::new(7, 7, 3).unwrap(), seed, 6_000);
    cfg.num_envs = 8;
    cfg.pretrain_steps = 3_000;
    cfg
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool")
}

fn run(cfg: HgrConfig, threads: usize) -> (HgrTrainer, Vec<Stage>) {
    run_on(cfg, pool(threads))
}

fn run_on(cfg: HgrConfig, pool: rayon::ThreadPool) -> (HgrTrainer, Vec<Stage>) {
    let mut t = MazeHgr::new(cfg).unwrap();
    let mut stages = vec![];
    pool.install(|| {
        while !t.finished() {
            stages.push(t.iterate().unwrap().stage);
        }
    });
    (t, stages)
}

#[test]
fn hgr_runs_both_stages_and_is_thread_count_independent() {
    let (a, stages) = run(small(3), 1);
    let (b, _) = run(small(3), 2);
    assert!(stages.contains(&Stage::Pretrain) && stages.contains(&Stage::Finetune));
    let first_finetune = stages.iter().position(|s| *s == Stage::Finetune).unwrap();
    assert!(
        stages[first_finetune..]
            .iter()
            .all(|s| *s == Stage::Finetune)
    );
    assert!(same_bits(a.student(), b.student()));
    assert!(same_bits(a.teacher(), b.teacher()));
    assert!(same_bits(a.monitor(), b.monitor()));
    let (c, _) = run(small(4), 2);
    assert!(!same_bits(a.student(), c.student()));
}

#[test]
fn without_pretraining_only_finetunes_and_without_finetuning_trains_no_teacher() {
    let mut cfg = small(5);
    cfg.pretrain = false;
    let (t, stages) = run(cfg, 2);
    assert!(stages.iter().all(|s| *s == Stage::Finetune));
    let fresh = MazeHgr::new(small(5)).unwrap();
    assert!(
        same_bits(t.monitor(), fresh.monitor()),
        "the monitor never trains"
    );

    let mut cfg = small(5);
    cfg.finetune = false;
    let (t, _) = run(cfg, 2);
    assert!(
        same_bits(t.teacher(), fresh.teacher()),
        "the teacher never trains"
    );
    assert!(
        !same_bits(t.student(), fresh.student()),
        "pretraining trained the student"
    );
}

#[test]
fn bad_configs_are_rejected_by_name() {
    let mut cfg = small(1);
    cfg.pretrain_steps = cfg.total_steps + 1;
    assert!(MazeHgr::new(cfg).unwrap_err().contains("pretrain_steps"));
    let mut cfg = small(1);
    cfg.game.penalty = 0.5;
    assert!(MazeHgr::new(cfg).unwrap_err().contains("penalty"));
    let mut cfg = small(1);
    cfg.student_ppo.lr = f32::NAN;
    assert!(MazeHgr::new(cfg).unwrap_err().contains("student_ppo.lr"));
    let mut cfg = small(1);
    cfg.student_finetune.ent_coef = -0.1;
    assert!(
        MazeHgr::new(cfg)
            .unwrap_err()
            .contains("student_finetune.ent_coef")
    );
    let mut cfg = small(1);
    cfg.student_finetune.gamma = 1.5;
    assert!(
        MazeHgr::new(cfg)
            .unwrap_err()
            .contains("student_finetune.gamma")
    );
}

#[test]
fn evaluation_runs_the_exported_blob_in_the_runtime() {
    let (t, _) = run(small(6), 2);
    let blob = t.export_blob().unwrap();
    let spec = hgr_runtime::inspect(&blob).unwrap();
    assert_eq!(spec, t.spec().unwrap());
    let a = t.evaluate(50, 0).unwrap();
    let b = t.evaluate(50, 0).unwrap();
    assert!((0.0..=1.0).contains(&a));
    assert_eq!(a, b);
}

#[test]
fn every_row_reports_the_latest_evaluation_on_unseen_seeds() {
    let mut cfg = small(7);
    cfg.eval_every = 4;
    cfg.eval_episodes = 30;
    let mut t = MazeHgr::new(cfg.clone()).unwrap();
    let mut columns = None;
    let mut last = f64::NAN;
    while !t.finished() {
        let stats = t.iterate().unwrap();
        let row = <hgr_trainer::algo::hgr::Maze as hgr_trainer::algo::hgr::HgrEnv>::row(&stats);
        let names: Vec<&str> = row.iter().map(|(n, _)| *n).collect();
        assert!(names.contains(&"eval/success_rate"));
        // The columns are the same in both stages (the CSV header is fixed).
        assert_eq!(*columns.get_or_insert_with(|| names.clone()), names);
        assert!((0.0..=1.0).contains(&stats.eval_success_rate));
        last = stats.eval_success_rate;
    }
    // The last iteration evaluates, so the final row is the finished agent's figure.
    assert_eq!(
        last,
        t.evaluate(cfg.eval_episodes, cfg.eval_seed_offset).unwrap()
    );
}

#[test]
fn hgr_vector_builds_give_the_baseline_bits() {
    let (widest, _) = run(small(8), 2);
    let (baseline, _) = run_on(small(8), hgr_trainer::engine::simd::baseline_pool(2));
    assert!(same_bits(widest.student(), baseline.student()));
    assert!(same_bits(widest.teacher(), baseline.teacher()));
    assert!(same_bits(widest.monitor(), baseline.monitor()));
}

#[test]
fn a_difference_encoder_run_deploys_g_as_z_minus_phi_of_the_state() {
    use hgr_core::maze::{ActiveIndices, State};
    use hgr_core::policy::{EncoderForm, Obs};
    use hgr_trainer::nets::maze::{self as maze_nets, Goal};
    let mut cfg = small(8);
    cfg.encoder = EncoderForm::Difference;
    let (t, stages) = run(cfg.clone(), 2);
    assert!(stages.contains(&Stage::Pretrain) && stages.contains(&Stage::Finetune));
    let (t1, _) = run(cfg, 1);
    assert!(same_bits(t.student(), t1.student()));
    let blob = t.export_blob().unwrap();
    assert_eq!(
        hgr_runtime::inspect(&blob).unwrap().encoder(),
        EncoderForm::Difference
    );
    let mut agent = hgr_runtime::Agent::<
        { maze_nets::OBS_CAP },
        { maze_nets::HIDDEN },
        { maze_nets::CODE },
        { maze::N_ACTIONS },
    >::boxed();
    agent.load(&blob).unwrap();
    let mut ctl = hgr_runtime::Controller::new(&agent).unwrap();
    let mut state = State::generate(t.config().env, 3);
    let mut obs = ActiveIndices::new();
    let mut action = [0u8];
    for step in 0..6 {
        state.observe_active(&mut obs);
        ctl.act(Obs::Sparse(obs.as_slice()), &mut action).unwrap();
        // The trainer's own code of the teacher's z in this state.
        let z: [f32; maze_nets::CODE] = ctl.code().try_into().unwrap();
        let g = t
            .student()
            .code(&Goal::CodeDiff(z), obs.as_slice())
            .unwrap();
        assert_eq!(ctl.goal(), &g[..], "step {step}");
        assert_ne!(g, z, "φ(s) is subtracted");
        if state
            .step(maze::Action::ALL[action[0] as usize])
            .unwrap()
            .done
        {
            break;
        }
    }
    assert!((0.0..=1.0).contains(&t.evaluate(20, 0).unwrap()));
}

#[test]
fn a_frozen_student_keeps_its_pretrained_weights_while_the_teacher_learns() {
    let mut cfg = small(9);
    cfg.finetune_student = false;
    let mut t = MazeHgr::new(cfg.clone()).unwrap();
    while t.stage() == Stage::Pretrain {
        t.iterate().unwrap();
    }
    let pretrained = t.student().clone();
    let teacher_before = t.teacher().clone();
    while !t.finished() {
        assert_eq!(t.iterate().unwrap().stage, Stage::Finetune);
    }
    assert!(same_bits(t.student(), &pretrained), "the student is frozen");
    assert!(
        !same_bits(t.teacher(), &teacher_before),
        "the teacher learns"
    );
    // With the paper's setting the student does change in fine-tuning.
    cfg.finetune_student = true;
    let (paper, _) = run(cfg, 2);
    assert!(!same_bits(paper.student(), &pretrained));
}

#[test]
fn student_finetune_settings_reach_fine_tuning_and_leave_pretraining_alone() {
    // `student_finetune` (entropy 0.001, raw advantages, discount 0.99, softmax temperature
    // 1 by default) is the student's PPO in fine-tuning only: a run that differs from
    // the default in any one of them pretrains the same bits and then parts.
    let cfg = small(6);
    let ppo = cfg.student_finetune.ppo(&cfg.student_ppo);
    assert_eq!(
        (ppo.ent_coef, ppo.norm_adv, ppo.gamma),
        (0.001, false, 0.99)
    );
    let f = &cfg.student_finetune;
    assert_eq!((f.temperature, f.temperature_end), (1.0, 1.0));
    assert_eq!(ppo.lr, cfg.student_ppo.lr);
    assert_eq!(cfg.student_ppo.ent_coef, 0.01, "pretraining keeps its own");
    type Tweak = (&'static str, fn(&mut StudentFinetune));
    assert!(!f.fresh_value && f.restart_optimizer);
    assert_eq!((f.lr_scale, f.epochs), (1.0, 0));
    assert_eq!(ppo.epochs, cfg.student_ppo.epochs);
    assert_eq!(ppo.gae_lambda, cfg.student_ppo.gae_lambda);
    let tweaks: [Tweak; 10] = [
        ("ent_coef", |f| f.ent_coef = 0.01),
        ("norm_adv", |f| f.norm_adv = true),
        ("gamma", |f| f.gamma = 0.95),
        ("temperature", |f| f.temperature = 0.5),
        ("temperature_end", |f| f.temperature_end = 0.5),
        ("fresh_value", |f| f.fresh_value = true),
        ("restart_optimizer", |f| f.restart_optimizer = false),
        ("gae_lambda", |f| f.gae_lambda = 0.99),
        ("lr_scale", |f| f.lr_scale = 0.5),
        ("epochs", |f| f.epochs = 2),
    ];
    let mut a = MazeHgr::new(cfg.clone()).unwrap();
    let mut others: Vec<HgrTrainer> = tweaks
        .iter()
        .map(|(_, tweak)| {
            let mut other = cfg.clone();
            tweak(&mut other.student_finetune);
            MazeHgr::new(other).unwrap()
        })
        .collect();
    while a.stage() == Stage::Pretrain {
        a.iterate().unwrap();
        for ((name, _), b) in tweaks.iter().zip(&mut others) {
            b.iterate().unwrap();
            let mut theirs = b.student().clone();
            if *name == "fresh_value" && b.stage() == Stage::Finetune {
                // It zeroes the value head as the last pretraining iteration ends;
                // everything else is the same.
                theirs.student.v = a.student().student.v.clone();
            }
            assert!(
                same_bits(a.student(), &theirs),
                "{name} changes pretraining"
            );
        }
    }
    while !a.finished() {
        a.iterate().unwrap();
        for b in &mut others {
            b.iterate().unwrap();
        }
    }
    for ((name, _), b) in tweaks.iter().zip(&others) {
        assert!(
            !same_bits(a.student(), b.student()),
            "student_finetune.{name} does not reach fine-tuning"
        );
        assert!(
            same_bits(a.monitor(), b.monitor()),
            "the monitor only pretrains"
        );
    }
}

#[test]
fn the_teachers_initial_log_std_is_the_configs_and_only_fine_tuning_sees_it() {
    assert_eq!(small(5).teacher_log_std, -3.0, "the default");
    let mut wide = small(5);
    wide.teacher_log_std = 0.0;
    let mut a = MazeHgr::new(small(5)).unwrap();
    let mut b = MazeHgr::new(wide).unwrap();
    assert!(a.teacher().log_std.iter().all(|&l| l == -3.0));
    assert!(b.teacher().log_std.iter().all(|&l| l == 0.0));
    let mut rest = b.teacher().clone();
    rest.log_std = a.teacher().log_std;
    assert!(
        same_bits(a.teacher(), &rest),
        "nothing else of the teacher differs"
    );
    while a.stage() == Stage::Pretrain {
        a.iterate().unwrap();
        b.iterate().unwrap();
        assert!(
            same_bits(a.student(), b.student()),
            "pretraining is the same"
        );
    }
    while !a.finished() {
        a.iterate().unwrap();
        b.iterate().unwrap();
    }
    assert!(!same_bits(a.student(), b.student()), "fine-tuning parts");
}

#[test]
fn fine_tuning_steps_at_the_scaled_rate_in_a_run_without_pretraining() {
    // With no pretraining the whole run is fine-tuning: `lr_scale` 0.5 over lr 0.002 and
    // lr 0.001 itself train the same bits, and differ from lr 0.002.
    let mut base = small(3);
    base.pretrain = false;
    base.total_steps = 3_000;
    let with = |lr: f32, scale: f32| {
        let mut cfg = base.clone();
        cfg.student_ppo.lr = lr;
        cfg.student_finetune.lr_scale = scale;
        run(cfg, 1).0
    };
    let (scaled, plain, fast) = (with(0.002, 0.5), with(0.001, 1.0), with(0.002, 1.0));
    assert!(same_bits(scaled.student(), plain.student()));
    assert!(!same_bits(scaled.student(), fast.student()));
    // Kept from the game, the optimiser also steps at fine-tuning's rate: lr_scale
    // changes the student trained after the switch.
    let mut keep = small(3);
    keep.student_finetune.restart_optimizer = false;
    let mut slow = keep.clone();
    slow.student_finetune.lr_scale = 0.25;
    let (a, b) = (run(keep, 1).0, run(slow, 1).0);
    assert!(!same_bits(a.student(), b.student()));
}

#[test]
fn a_fresh_value_head_starts_fine_tuning_at_zero_and_leaves_the_rest() {
    let mut on = small(4);
    on.student_finetune.fresh_value = true;
    let mut a = MazeHgr::new(on.clone()).unwrap();
    let mut b = MazeHgr::new(small(4)).unwrap();
    while a.stage() == Stage::Pretrain {
        a.iterate().unwrap();
        b.iterate().unwrap();
    }
    let (sa, sb) = (&a.student().student, &b.student().student);
    assert!(
        sa.v.as_slice().iter().all(|&w| w == 0.0),
        "the value head is zeroed"
    );
    assert!(
        sb.v.as_slice().iter().any(|&w| w != 0.0),
        "off, it is the pretrained one"
    );
    let mut rest = b.student().clone();
    rest.student.v = sa.v.clone();
    assert!(same_bits(a.student(), &rest), "nothing else changes");
    // A frozen student keeps its value head: it is not trained, so it stays as pretrained.
    on.finetune_student = false;
    let mut frozen = MazeHgr::new(on).unwrap();
    while frozen.stage() == Stage::Pretrain {
        frozen.iterate().unwrap();
    }
    assert!(same_bits(frozen.student(), b.student()));
}

#[test]
fn a_tempered_student_samples_the_distribution_it_trains() {
    // With τ ≠ 1 the rollout samples from softmax(logits / τ) and stores that
    // log-probability, and PPO's ratio is against the same tempered policy. With a learning
    // rate too small to move the weights, every ratio of the first fine-tuning update is
    // then 1 up to rounding: its KL estimate and clip fraction are ~0. (Had the rollout
    // sampled at τ = 0.3 and the loss used τ = 1, the log-ratios would be of the size of
    // the logits' spread.)
    for tau in [1.0, 0.3] {
        let mut cfg = small(8);
        cfg.pretrain = false;
        cfg.student_ppo.lr = 1e-20;
        cfg.student_finetune.temperature = tau;
        cfg.student_finetune.temperature_end = tau;
        let stats = MazeHgr::new(cfg).unwrap().iterate().unwrap();
        assert_eq!(stats.stage, Stage::Finetune);
        assert!(
            stats.student.approx_kl < 1e-6 && stats.student.clipfrac == 0.0,
            "τ {tau}: {:?}",
            stats.student
        );
        assert!(stats.student.entropy > 0.1, "τ {tau}: {:?}", stats.student);
    }
    // The schedule: linear from `temperature` to `temperature_end` over fine-tuning.
    let f = StudentFinetune {
        temperature: 1.0,
        temperature_end: 0.3,
        ..StudentFinetune::default()
    };
    assert_eq!(f.temperature_at(0.0), 1.0);
    assert!((f.temperature_at(0.5) - 0.65).abs() < 1e-6);
    assert!((f.temperature_at(1.0) - 0.3).abs() < 1e-6);
    assert!((f.temperature_at(2.0) - 0.3).abs() < 1e-6);
}

#[test]
fn the_deployed_blob_is_the_best_evaluations_agent_and_survives_a_resume() {
    use hgr_trainer::run::Algorithm;
    let mut cfg = small(9);
    cfg.env = maze::Config::new(5, 5, 1).unwrap();
    cfg.total_steps = 40_000;
    cfg.pretrain_steps = 20_000;
    cfg.eval_every = 3;
    cfg.eval_episodes = 60;
    assert!(cfg.deploy_best, "on by default");
    let mut t = MazeHgr::new(cfg.clone()).unwrap();
    // Every evaluation's figure and the agent it evaluated, in order.
    let mut evals: Vec<(f64, Vec<u8>)> = vec![];
    while !t.finished() {
        let stats = t.iterate().unwrap();
        let it = t.iteration();
        if it == 1 || it.is_multiple_of(cfg.eval_every) || t.finished() {
            evals.push((stats.eval_success_rate, t.export_blob().unwrap()));
        }
    }
    let best = evals.iter().map(|e| e.0).fold(f64::MIN, f64::max);
    let rates: Vec<f64> = evals.iter().map(|e| e.0).collect();
    assert!(best > 0.0, "nothing learned: {rates:?}");
    // The latest of the evaluations with the best figure.
    let (_, want) = evals.iter().rev().find(|e| e.0 == best).unwrap();
    let (rate, _, blob) = t.best_agent().unwrap();
    assert_eq!(rate, best, "{rates:?}");
    assert_eq!(blob, want.as_slice());
    assert_eq!(Algorithm::export_blob(&t).unwrap().unwrap(), *want);
    if evals.last().unwrap().0 < best {
        assert_ne!(
            t.export_blob().unwrap(),
            *want,
            "the last agent is another one"
        );
    }
    // A checkpoint keeps it.
    let restored = MazeHgr::restore(cfg.clone(), &t.checkpoint().unwrap()).unwrap();
    assert_eq!(restored.best_agent(), t.best_agent());
    // Off: the last iteration's agent, and no best kept.
    let mut last = cfg;
    last.deploy_best = false;
    let mut u = MazeHgr::new(last).unwrap();
    while !u.finished() {
        u.iterate().unwrap();
    }
    assert!(u.best_agent().is_none());
    assert_eq!(
        Algorithm::export_blob(&u).unwrap().unwrap(),
        u.export_blob().unwrap()
    );
}
