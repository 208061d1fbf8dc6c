//! The planner of the oracle diagnostics, and the diagnostics on a learning run.
use std::collections::{HashSet, VecDeque};

use hgr_core::maze::{self, Action, State, Task};
use hgr_trainer::algo::hgr::{HgrConfig, MazeHgr, Stage};
use hgr_trainer::algo::oracle::solve;

/// Runs `plan` from `s`; whether its last step (and only it) completes the task.
fn completes(s: &State, plan: &[Action]) -> bool {
    let mut s = *s;
    for (i, &a) in plan.iter().enumerate() {
        s.restart();
        if s.step(a).unwrap().completed != (i + 1 == plan.len()) {
            return false;
        }
    }
    true
}

/// The length of the shortest solution by a plain BFS over whole states (hashing every
/// field but the step counter), independent of the planner's node numbering.
fn shortest_len(s: &State) -> Option<usize> {
    let mut start = *s;
    start.restart();
    let mut seen = HashSet::from([start]);
    let mut queue = VecDeque::from([(start, 0usize)]);
    while let Some((cur, d)) = queue.pop_front() {
        for a in Action::ALL {
            let mut n = cur;
            let t = n.step(a).unwrap();
            if t.completed {
                return Some(d + 1);
            }
            n.restart();
            if a != Action::Stop && seen.insert(n) {
                queue.push_back((n, d + 1));
            }
        }
    }
    None
}

#[test]
fn the_plan_of_a_drawn_map_is_the_shortest() {
    let map = concat!(
        " . . # . G\n",
        " . . # . .\n",
        " . . D . .\n",
        " . K # . .\n",
        "@. . # . .\n",
    );
    let s = State::parse(map, Task::DoorGoal, 40).unwrap();
    let plan = solve(&s).unwrap();
    // right, up, pick, up, right, right (opens the door), right, up, up.
    assert_eq!(plan.len(), 9, "{plan:?}");
    assert_eq!(plan[2], Action::Pick);
    assert!(completes(&s, &plan));
}

#[test]
fn a_map_without_a_solution_has_no_plan() {
    // The key lies behind the closed door.
    let map = concat!(
        " . . # . G\n",
        " . . # . .\n",
        " . . D . .\n",
        " . . # . K\n",
        "@. . # . .\n",
    );
    let s = State::parse(map, Task::DoorGoal, 40).unwrap();
    assert_eq!(solve(&s), None);
}

#[test]
fn plans_match_a_plain_bfs_on_generated_layouts() {
    for (size, task) in [(5, 1), (7, 2), (7, 3), (9, 3), (12, 3)] {
        let cfg = maze::Config::new(size, size, task).unwrap();
        for seed in 0..40 {
            let s = State::generate(cfg, seed);
            let plan = solve(&s).unwrap();
            assert!(completes(&s, &plan), "{size} task {task} seed {seed}");
            assert_eq!(
                Some(plan.len()),
                shortest_len(&s),
                "{size} task {task} seed {seed}"
            );
        }
    }
}

#[test]
fn pretraining_raises_the_students_reach_rate() {
    let mut cfg = HgrConfig::new(maze::Config::new(7, 7, 1).unwrap(), 3, 600_000);
    cfg.pretrain_steps = 300_000;
    cfg.eval_every = 1_000;
    let mut t = MazeHgr::new(cfg).unwrap();
    let before = t.diagnose(200, 0).unwrap();
    while t.stage() == Stage::Pretrain {
        t.iterate().unwrap();
    }
    let after = t.diagnose(200, 0).unwrap();
    assert!(
        after.reach_rate > before.reach_rate + 0.3,
        "reach rate {} -> {}",
        before.reach_rate,
        after.reach_rate
    );
    assert!((0.0..=1.0).contains(&after.oracle_success_rate));
}

#[test]
fn phase_rates_agree_with_the_evaluation_and_the_oracle_and_are_ordered() {
    use hgr_trainer::algo::oracle::{Proposer, StudentPolicy, phases};
    let policy = |greedy: bool| {
        if greedy {
            StudentPolicy::Greedy
        } else {
            StudentPolicy::Sampled { temperature: 1.0 }
        }
    };
    let mut cfg = HgrConfig::new(maze::Config::new(5, 5, 3).unwrap(), 4, 60_000);
    cfg.num_envs = 8;
    cfg.pretrain_steps = 50_000;
    cfg.eval_every = 1_000;
    let mut t = MazeHgr::new(cfg.clone()).unwrap();
    while !t.finished() {
        t.iterate().unwrap();
    }
    let n = 150;
    let seeds = || 0..n;
    let rates_of = |p: Proposer, policy: StudentPolicy| {
        phases(
            t.student(),
            t.teacher(),
            cfg.encoder,
            cfg.env,
            cfg.t_teacher,
            p,
            policy,
            seeds(),
            9,
        )
        .unwrap()
    };
    let rates = |p: Proposer, greedy: bool| rates_of(p, policy(greedy));
    // The greedy teacher is the deployed agent: the runtime's evaluation on the same seeds.
    let deployed = rates(Proposer::Teacher, true);
    assert_eq!(deployed.episodes, n);
    assert_eq!(deployed.success, t.evaluate(n, 0).unwrap());
    // The greedy planner row is the oracle diagnostic.
    let planner = rates(Proposer::Planner, true);
    assert_eq!(
        planner.success,
        t.diagnose(n, 0).unwrap().oracle_success_rate
    );
    for p in Proposer::ALL {
        for greedy in [true, false] {
            let r = rates(p, greedy);
            // Task 3: the door opens only with the key, the goal lies behind the door.
            let (key, door) = (r.key_picked.unwrap(), r.door_opened.unwrap());
            assert!(
                r.success <= door && door <= key && key <= 1.0,
                "{p:?} {greedy}: {r:?}"
            );
            // Loops are counted among the failed episodes only.
            assert!(r.looped <= 1.0 - r.success + 1e-12, "{p:?} {greedy}: {r:?}");
            assert!((0.0..=1.0).contains(&r.stopped), "{p:?} {greedy}: {r:?}");
            // Deterministic given the sampling seed.
            assert_eq!(r, rates(p, greedy));
        }
    }
    // A cold softmax samples (almost always) the most likely action of all.
    let unmasked = rates_of(Proposer::Teacher, StudentPolicy::Unmasked);
    // The unmasked row is `eval/greedy_success_rate`.
    assert_eq!(
        unmasked.success,
        t.evaluate_with(n, 0, hgr_runtime::maze::Decoding::Greedy)
            .unwrap()
    );
    let cold = phases(
        t.student(),
        t.teacher(),
        cfg.encoder,
        cfg.env,
        cfg.t_teacher,
        Proposer::Teacher,
        StudentPolicy::Sampled { temperature: 0.01 },
        seeds(),
        9,
    )
    .unwrap();
    assert!(
        (cold.success - unmasked.success).abs() <= 0.02,
        "{cold:?} vs greedy {unmasked:?}"
    );
    // Task 2 ends when the door opens: its success is the door rate, and some episodes
    // get there.
    let mut opened = 0.0;
    for p in Proposer::ALL {
        for greedy in [true, false] {
            let r = phases(
                t.student(),
                t.teacher(),
                cfg.encoder,
                maze::Config::new(5, 5, 2).unwrap(),
                cfg.t_teacher,
                p,
                policy(greedy),
                seeds(),
                9,
            )
            .unwrap();
            assert_eq!(Some(r.success), r.door_opened, "{p:?} {greedy}: {r:?}");
            assert!(r.success <= r.key_picked.unwrap(), "{p:?} {greedy}: {r:?}");
            opened += r.success;
        }
    }
    assert!(opened > 0.0, "no task 2 episode opened the door");
    // Task 1 has no key and no door.
    let r = phases(
        t.student(),
        t.teacher(),
        cfg.encoder,
        maze::Config::new(5, 5, 1).unwrap(),
        cfg.t_teacher,
        Proposer::Uniform,
        StudentPolicy::Sampled { temperature: 0.5 },
        seeds(),
        9,
    )
    .unwrap();
    assert_eq!((r.key_picked, r.door_opened), (None, None));
}
