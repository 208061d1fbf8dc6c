//! The MazeBase Key-Door model: golden rule cases, layout goldens, solvability by
//! breadth-first search and the observation properties.
//!
//! Rule cases live in `tests/maze_cases/`: `NAME.maze` is the input (a task, an optional
//! step limit, an action list and an ASCII map), `NAME.trace` the expected maps, rewards and
//! done flags after each step. Refresh with `UPDATE_EXPECT=1 cargo test -p hgr-core`, then
//! read the diff: the traces are the specification of the rules.
use std::cell::RefCell;
use std::collections::{HashSet, VecDeque};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use expect_test::expect_file;
use hgr_core::Error;
use hgr_core::maze::{
    Action, ActiveIndices, CHANNELS, Channel, Config, DEFAULT_STEP_LIMIT, MAX_SIZE, MIN_SIZE,
    N_ACTIONS, State, Task,
};
use hgr_core::rng::Pcg32;
use proptest::prelude::*;
use proptest::test_runner::{Config as PropConfig, RngAlgorithm, TestRng, TestRunner};

/// A proptest runner with a fixed seed, so a failure always reproduces.
fn runner(cases: u32) -> TestRunner {
    TestRunner::new_with_rng(
        PropConfig {
            cases,
            ..PropConfig::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &[11; 32]),
    )
}

fn cases_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/maze_cases")
}

fn render(state: &State) -> String {
    let mut s = String::new();
    state.render(&mut s).unwrap();
    s
}

fn dense(state: &State) -> Vec<f32> {
    let mut v = vec![0.0; state.obs_len()];
    state.observe_dense(&mut v).unwrap();
    v
}

/// Runs one rule case and writes its trace.
fn run_case(input: &str) -> String {
    let mut task = None;
    let mut limit = DEFAULT_STEP_LIMIT;
    let mut actions = Vec::new();
    let mut lines = input.lines().peekable();
    while let Some(line) = lines.peek() {
        if line.starts_with("//") {
        } else if let Some(n) = line.strip_prefix("task ") {
            task = Some(Task::try_from(n.parse::<u8>().unwrap()).unwrap());
        } else if let Some(n) = line.strip_prefix("limit ") {
            limit = n.parse().unwrap();
        } else if let Some(list) = line.strip_prefix("actions") {
            actions = list
                .split_whitespace()
                .map(|a| Action::from_name(a).unwrap_or_else(|| panic!("unknown action {a}")))
                .collect();
        } else {
            break;
        }
        lines.next();
    }
    let map: String = lines.map(|l| format!("{l}\n")).collect();
    let task = task.expect("a case needs a `task N` line");
    let mut state = State::parse(&map, task, limit).unwrap();
    let mut out = String::new();
    writeln!(out, "task {}, step limit {limit}", task.number()).unwrap();
    writeln!(out, "start").unwrap();
    out.push_str(&render(&state));
    for (i, &action) in actions.iter().enumerate() {
        match state.step(action) {
            Ok(t) => {
                writeln!(
                    out,
                    "step {} {}: reward {}, done {}, completed {}",
                    i + 1,
                    action.name(),
                    t.reward,
                    t.done,
                    t.completed
                )
                .unwrap();
                out.push_str(&render(&state));
            }
            Err(e) => writeln!(out, "step {} {}: error: {e}", i + 1, action.name()).unwrap(),
        }
    }
    out
}

#[test]
fn maze_rule_cases_match_golden_traces() {
    let mut inputs: Vec<PathBuf> = std::fs::read_dir(cases_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "maze"))
        .collect();
    inputs.sort();
    // The cases the issue asks for; a lost file must fail the test, not shrink it.
    assert!(inputs.len() >= 10, "only {} rule cases", inputs.len());
    for input in inputs {
        let text = std::fs::read_to_string(&input).unwrap();
        let trace = run_case(&text);
        expect_file![input.with_extension("trace")].assert_eq(&trace);
    }
}

#[test]
fn maze_layouts_match_golden() {
    let mut out = String::new();
    for (w, h, task) in [
        (7, 7, 1),
        (7, 7, 2),
        (7, 7, 3),
        (9, 9, 1),
        (9, 9, 2),
        (9, 9, 3),
        (5, 5, 3),
        (12, 12, 3),
        (12, 5, 2),
        (5, 12, 3),
    ] {
        let config = Config::new(w, h, task).unwrap();
        for seed in [0, 1, 2] {
            writeln!(out, "{w}x{h} task {task} seed {seed}").unwrap();
            out.push_str(&render(&State::generate(config, seed)));
        }
    }
    expect_file!["maze_cases/layouts.golden"].assert_eq(&out);
}

/// The length of the shortest action sequence that completes the task within the step
/// limit, found by breadth-first search over the real rules, or `None`.
fn shortest_solution(start: &State) -> Option<u16> {
    let key = |s: &State| (s.agent(), s.holding_key(), s.key(), s.closed_door());
    let mut seen = HashSet::from([key(start)]);
    let mut queue = VecDeque::from([*start]);
    while let Some(state) = queue.pop_front() {
        if state.is_done() {
            continue;
        }
        for action in &Action::ALL[..5] {
            let mut next = state;
            let t = next.step(*action).unwrap();
            if t.completed {
                return Some(next.steps());
            }
            if seen.insert(key(&next)) {
                queue.push_back(next);
            }
        }
    }
    None
}

fn all_configs() -> Vec<Config> {
    let mut configs = Vec::new();
    for w in MIN_SIZE..=MAX_SIZE {
        for h in MIN_SIZE..=MAX_SIZE {
            for task in 1..=3 {
                configs.push(Config::new(w, h, task).unwrap());
            }
        }
    }
    configs
}

/// Checks a start state's layout invariants (the generator's promises).
fn check_layout(s: &State) -> Result<(), TestCaseError> {
    let free = |p: Option<(usize, usize)>| {
        p.is_none_or(|(x, y)| !s.is_block(x, y) && Some((x, y)) != s.closed_door())
    };
    let (ax, ay) = s.agent();
    prop_assert!(free(Some((ax, ay))));
    prop_assert!(free(s.key()) && free(s.goal()));
    prop_assert!(s.key() != Some(s.agent()) && s.goal() != Some(s.agent()));
    prop_assert!(s.key().is_none() || s.key() != s.goal());
    prop_assert!(!s.holding_key() && s.steps() == 0 && !s.is_done());
    match s.task() {
        Task::OneRoom => {
            prop_assert!(s.goal().is_some() && s.key().is_none() && s.closed_door().is_none());
            prop_assert!((0..s.width()).all(|x| (0..s.height()).all(|y| !s.is_block(x, y))));
        }
        Task::OpenDoor | Task::DoorGoal => {
            let (dx, dy) = s.closed_door().unwrap();
            prop_assert!((1..=s.width() - 2).contains(&dx));
            for x in 0..s.width() {
                for y in 0..s.height() {
                    prop_assert_eq!(s.is_block(x, y), x == dx && y != dy);
                }
            }
            let (kx, _) = s.key().unwrap();
            prop_assert_eq!(kx < dx, ax < dx, "key and agent on one side");
            match s.goal() {
                Some((gx, _)) => {
                    prop_assert!(s.task() == Task::DoorGoal);
                    prop_assert_eq!(gx < dx, ax > dx, "goal on the far side");
                }
                None => prop_assert!(s.task() == Task::OpenDoor),
            }
        }
    }
    Ok(())
}

#[test]
fn every_generated_maze_is_solvable_within_the_step_limit() {
    // A sweep over every size and task, plus random seeds.
    let configs = all_configs();
    for config in &configs {
        for seed in 0..40 {
            let s = State::generate(*config, seed);
            check_layout(&s).unwrap();
            let n = shortest_solution(&s);
            assert!(
                n.is_some_and(|n| n <= config.step_limit()),
                "{config:?} seed {seed} unsolvable:\n{s}"
            );
        }
    }
    runner(1000)
        .run(&(0..configs.len(), any::<u64>()), |(c, seed)| {
            let s = State::generate(configs[c], seed);
            check_layout(&s)?;
            prop_assert!(shortest_solution(&s).is_some(), "unsolvable:\n{}", s);
            Ok(())
        })
        .unwrap();
}

#[test]
fn short_step_limits_still_give_solvable_mazes() {
    // Tight limits force redraws and, at the task minimum, the compact fallback.
    for task in [Task::OneRoom, Task::OpenDoor, Task::DoorGoal] {
        for (w, h) in [(5, 5), (12, 12), (12, 5)] {
            for limit in [task.min_steps(), task.min_steps() + 1, 8, 15] {
                let config = Config::with_task(w, h, task)
                    .unwrap()
                    .with_step_limit(limit)
                    .unwrap();
                for seed in 0..30 {
                    let s = State::generate(config, seed);
                    check_layout(&s).unwrap();
                    let n = shortest_solution(&s);
                    assert!(n.is_some_and(|n| n <= limit), "limit {limit}:\n{s}");
                }
            }
        }
    }
}

#[test]
fn same_seed_gives_same_layout() {
    for config in all_configs() {
        for seed in [0, 7, u64::MAX] {
            assert_eq!(State::generate(config, seed), State::generate(config, seed));
        }
        let mut a = Pcg32::new(3, 4);
        let mut b = Pcg32::new(3, 4);
        assert_eq!(
            State::generate_with(config, &mut a),
            State::generate_with(config, &mut b)
        );
    }
    // Seeds do matter: 9x9 Task 3 over 50 seeds gives many layouts.
    let config = Config::new(9, 9, 3).unwrap();
    let distinct: HashSet<String> = (0..50)
        .map(|seed| render(&State::generate(config, seed)))
        .collect();
    assert!(distinct.len() > 45);
}

/// Counts of the active cells of one channel in a dense observation.
fn channel_count(obs: &[f32], channel: Channel) -> usize {
    obs.chunks_exact(CHANNELS)
        .filter(|c| c[channel as usize] == 1.0)
        .count()
}

/// The dense vector of a list of active indices.
fn densify(active: &[u16], len: usize) -> Vec<f32> {
    let mut v = vec![0.0; len];
    for &i in active {
        v[usize::from(i)] = 1.0;
    }
    v
}

#[test]
fn observation_properties_hold_on_random_walks() {
    let configs = all_configs();
    // One buffer for every case, so its static-index cache sees layouts change under it.
    let buf = RefCell::new(ActiveIndices::new());
    let strategy = (
        0..configs.len(),
        any::<u64>(),
        proptest::collection::vec(0u8..N_ACTIONS as u8, 1..120),
    );
    runner(600)
        .run(&strategy, |(c, seed, actions)| {
            let mut state = State::generate(configs[c], seed);
            let start = state;
            let mut steps = 0;
            for a in actions {
                // A walk mostly of moves and picks, so that episodes get long.
                let action = Action::try_from(a).unwrap();
                if action == Action::Stop && steps % 3 != 0 {
                    continue;
                }
                if state.is_done() {
                    state = State::generate(configs[c], seed ^ steps);
                }
                let before = state;
                let t = state.step(action).unwrap();
                steps += 1;
                prop_assert_eq!(t.reward, if t.completed { 1.0 } else { 0.0 });
                prop_assert!(!t.completed || t.done);

                let obs = dense(&state);
                prop_assert!(obs.iter().all(|&v| v == 0.0 || v == 1.0));
                prop_assert_eq!(channel_count(&obs, Channel::Agent), 1);
                let on_map = channel_count(&obs, Channel::Key);
                let held = channel_count(&obs, Channel::PickedKey);
                prop_assert!(on_map + held <= 1, "key on the map and held");
                if state.task() != Task::OneRoom {
                    prop_assert_eq!(on_map + held, 1, "key lost");
                }
                prop_assert_eq!(channel_count(&obs, Channel::Corner), 4);

                let mut buf = buf.borrow_mut();
                state.observe_active(&mut buf);
                let active = buf.as_slice();
                prop_assert!(active.windows(2).all(|w| w[0] < w[1]), "not ascending");
                prop_assert_eq!(&densify(active, obs.len()), &obs);

                // matches() is exactly observation equality.
                for other in [before, start] {
                    prop_assert_eq!(state.matches(&other), dense(&other) == obs);
                }
                // The ASCII map is a faithful picture of what is observed.
                let parsed = State::parse(&render(&state), state.task(), state.step_limit());
                prop_assert!(parsed.unwrap().matches(&state));
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn snapshot_steps_restore_gives_back_the_observation() {
    let configs = all_configs();
    let buf = RefCell::new(ActiveIndices::new());
    let strategy = (
        0..configs.len(),
        any::<u64>(),
        proptest::collection::vec(0u8..5, 0..30),
        proptest::collection::vec(0u8..N_ACTIONS as u8, 1..30),
    );
    runner(500)
        .run(&strategy, |(c, seed, prefix, walk)| {
            let mut state = State::generate(configs[c], seed);
            for a in prefix {
                if state.is_done() {
                    break;
                }
                state.step(Action::try_from(a).unwrap()).unwrap();
            }
            let snapshot = state.snapshot();
            let obs = dense(&state);
            let mut buf = buf.borrow_mut();
            state.observe_active(&mut buf);
            let active = buf.as_slice().to_vec();
            for a in walk {
                if state.is_done() {
                    break;
                }
                state.step(Action::try_from(a).unwrap()).unwrap();
            }
            state.restore(&snapshot);
            prop_assert_eq!(state, snapshot);
            prop_assert_eq!(dense(&state), obs);
            state.observe_active(&mut buf);
            prop_assert_eq!(buf.as_slice(), &active[..]);
            Ok(())
        })
        .unwrap();
}

#[test]
fn render_then_parse_round_trips() {
    for config in all_configs() {
        for seed in 0..5 {
            let s = State::generate(config, seed);
            let map = render(&s);
            let parsed = State::parse(&map, s.task(), s.step_limit()).unwrap();
            assert_eq!(parsed, s, "{map}");
            assert_eq!(format!("{s}"), map);
            // Windows line ends and trailing blank lines parse the same.
            let crlf = format!("{}\r\n\r\n", map.replace('\n', "\r\n"));
            assert_eq!(State::parse(&crlf, s.task(), s.step_limit()).unwrap(), s);
        }
    }
}

#[test]
fn bad_sizes_tasks_limits_and_actions_are_errors() {
    assert_eq!(
        Config::new(4, 7, 1),
        Err(Error::MazeSize {
            width: 4,
            height: 7
        })
    );
    assert_eq!(
        Config::new(7, 13, 1),
        Err(Error::MazeSize {
            width: 7,
            height: 13
        })
    );
    assert_eq!(
        Config::new(usize::MAX, 7, 1),
        Err(Error::MazeSize {
            width: usize::MAX,
            height: 7
        })
    );
    for task in [0, 4, 255] {
        assert_eq!(Config::new(7, 7, task), Err(Error::MazeTask { task }));
    }
    assert_eq!(
        Config::new(7, 7, 3).unwrap().with_step_limit(3),
        Err(Error::MazeStepLimit {
            limit: 3,
            minimum: 4
        })
    );
    assert_eq!(
        Config::new(7, 7, 1).unwrap().with_step_limit(0),
        Err(Error::MazeStepLimit {
            limit: 0,
            minimum: 1
        })
    );
    for index in 6..=255u8 {
        assert_eq!(
            Action::try_from(index),
            Err(Error::MazeAction {
                index: usize::from(index)
            })
        );
    }
    assert_eq!(
        Action::try_from(usize::MAX),
        Err(Error::MazeAction { index: usize::MAX })
    );
    let mut state = State::generate(Config::new(7, 7, 2).unwrap(), 1);
    let mut buf = vec![0.0; state.obs_len() + 1];
    assert_eq!(
        state.observe_dense(&mut buf),
        Err(Error::MazeObsLength {
            expected: 7 * 7 * 7,
            found: 7 * 7 * 7 + 1
        })
    );
    state.step(Action::Stop).unwrap();
    assert_eq!(state.step(Action::Up), Err(Error::MazeEpisodeOver));
    // Every error names its problem.
    let msg = Error::MazeTask { task: 9 }.to_string();
    assert!(msg.contains("task 9"), "{msg}");
}

#[test]
fn actions_and_channels_are_in_design_order() {
    let names: Vec<&str> = Action::ALL.iter().map(|a| a.name()).collect();
    assert_eq!(names, ["up", "down", "left", "right", "pick", "stop"]);
    for (i, a) in Action::ALL.iter().enumerate() {
        assert_eq!(*a as usize, i);
        assert_eq!(Action::try_from(i as u8), Ok(*a));
        assert_eq!(Action::from_name(a.name()), Some(*a));
    }
    let names: Vec<&str> = Channel::ALL.iter().map(|c| c.name()).collect();
    assert_eq!(
        names,
        [
            "agent",
            "block",
            "corner",
            "door",
            "goal",
            "key",
            "picked_key"
        ]
    );
    // Index (x·H + y)·7 + channel: the agent at (2, 3) of a 5×6 map, holding the key.
    let map = " . . . . .
 . . . . .
 . .&. . .
 . . . . .
 . . . . .
 . . . . G
";
    let s = State::parse(map, Task::OneRoom, 40).unwrap();
    assert_eq!((s.width(), s.height(), s.agent()), (5, 6, (2, 3)));
    let mut buf = ActiveIndices::new();
    s.observe_active(&mut buf);
    let cell = |x: u16, y: u16| (x * 6 + y) * 7;
    assert_eq!(
        buf.as_slice(),
        [
            cell(0, 0) + 2,
            cell(0, 5) + 2,
            cell(2, 3),
            cell(2, 3) + 6,
            cell(4, 0) + 2,
            cell(4, 0) + 4,
            cell(4, 5) + 2,
        ]
    );
}

#[test]
fn malformed_maps_are_errors_not_panics() {
    // Five-cell rows: each cell is an agent marker and an object.
    let e = " . . . . .";
    let map = |rows: [&str; 5]| rows.join("\n");
    let bad: Vec<(String, &str)> = vec![
        (String::new(), "size"),
        (
            " . . . .\n . . . .\n .@. . .\n . . . .\n . . . .".into(),
            "size",
        ),
        ([e, e, " .@. . . .", e].join("\n"), "size"),
        (map([e, " . . . .", " .@. . . .", e, e]), "as many"),
        (map([" . . . . . ", e, " .@. . . .", e, e]), "two"),
        (map([e, e, e, e, e]), "no agent"),
        (
            map([" . . . .@.", e, " .@. . . .", e, e]),
            "more than one agent",
        ),
        (map([e, e, " .x. . . .", e, e]), "unknown agent marker"),
        (map([e, e, " .@# . . .", e, e]), "block"),
        (map([e, e, " .@D . . .", e, e]), "closed door"),
        (map([e, e, " .&. . . .", " . . K . .", e]), "holds the key"),
        (
            map([e, " . . . K .", " .@. . . .", " . . K . .", e]),
            "more than one key",
        ),
        (
            map([e, " . . . G .", " .@. . . .", " . . G . .", e]),
            "more than one goal",
        ),
        (
            map([e, " . . . D .", " .@. . . .", " . . D . .", e]),
            "more than one door",
        ),
        (map([e, e, " .@. . . x", e, e]), "unknown object"),
        (map([e, e, " .@. . .\u{e9}", e, e]), "unknown object"),
    ];
    for (map, what) in &bad {
        let err = State::parse(map, Task::OneRoom, 40).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains(what), "{map:?}: {msg}");
    }
    let ok = map([e, e, " .@. . . .", e, " . . . . G"]);
    assert!(State::parse(&ok, Task::OneRoom, 40).is_ok());
    // A step limit below the task's minimum is refused for parsed maps too.
    assert!(matches!(
        State::parse(&ok, Task::DoorGoal, 2),
        Err(Error::MazeStepLimit { .. })
    ));
    // Arbitrary bytes never panic.
    runner(2000)
        .run(&proptest::collection::vec(any::<u8>(), 0..200), |bytes| {
            let text = String::from_utf8_lossy(&bytes);
            let _ = State::parse(&text, Task::DoorGoal, 40);
            Ok(())
        })
        .unwrap();
    runner(2000)
        .run(
            &proptest::collection::vec(prop::sample::select(&b" .#DKG@&\n"[..]), 0..160),
            |bytes| {
                let text = String::from_utf8(bytes).unwrap();
                if let Ok(s) = State::parse(&text, Task::DoorGoal, 40) {
                    // Whatever parses, renders back to a map that parses to the same state.
                    let again = State::parse(&render(&s), s.task(), s.step_limit());
                    prop_assert_eq!(again.unwrap(), s);
                }
                Ok(())
            },
        )
        .unwrap();
}

#[test]
fn state_is_a_small_copy_value() {
    // Snapshots are taken on every relay round and monitor reset: keep them a cache line.
    assert!(std::mem::size_of::<State>() <= 64);
    let s = State::generate(Config::new(12, 12, 3).unwrap(), 9);
    let copy = s;
    assert_eq!(copy, s);
}

#[test]
fn restart_clears_the_clock_only() {
    let config = Config::new(7, 7, 1).unwrap().with_step_limit(2).unwrap();
    let mut s = State::generate(config, 5);
    let before = s;
    s.step(Action::Pick).unwrap();
    let t = s.step(Action::Pick).unwrap();
    assert!(t.done && !t.completed && s.steps() == 2);
    s.restart();
    assert_eq!(s, before);
}

/// `effective_actions` marks exactly the actions whose step changes the observed state or
/// completes the task (and `stop`): checked on random walks over every size and task, with
/// the key picked and doors opened along the way.
#[test]
fn effective_actions_are_the_actions_that_change_something() {
    let configs = all_configs();
    let (changed, idle) = (std::cell::Cell::new(0u32), std::cell::Cell::new(0u32));
    runner(300)
        .run(&(0..configs.len(), any::<u64>()), |(c, seed)| {
            let mut s = State::generate(configs[c], seed);
            let mut rng = Pcg32::new(seed, 3);
            for _ in 0..60 {
                let effective = s.effective_actions();
                for a in Action::ALL {
                    let mut t = s;
                    let tr = t.step(a).unwrap();
                    let moved = a == Action::Stop || tr.completed || !t.matches(&s);
                    prop_assert_eq!(effective[a as usize], moved, "{:?} in\n{}", a, s);
                    if a != Action::Stop {
                        let count = if moved { &changed } else { &idle };
                        count.set(count.get() + 1);
                    }
                }
                // Walk on with an effective move or pick, never stop.
                let a = Action::ALL[rng.below(N_ACTIONS as u32 - 1) as usize];
                if s.step(a).unwrap().done {
                    break;
                }
            }
            Ok(())
        })
        .unwrap();
    // Both kinds were seen many times, so the check above had something to tell apart.
    let (changed, idle) = (changed.get(), idle.get());
    assert!(
        changed > 1000 && idle > 1000,
        "changed {changed}, idle {idle}"
    );
}
