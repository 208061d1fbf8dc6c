//! `MazeEpisode`, the step-at-a-time episode the web page plays: stepped by the agent it
//! writes the golden traces; a person's step goes through the same rules and makes the
//! teacher plan anew; the wrong maze size or a reloaded agent is an error; and
//! `nearest_state` reads a teacher's code back as a reachable state.
use hgr_core::maze::{Action, Config, State};
use hgr_core::policy::Obs;
use hgr_runtime::Error;
use hgr_runtime::maze::{
    Decoding, MazeEpisode, MazeEvent, nearest_state, write_trace_end, write_trace_event,
};
use hgr_tests::{AnyAgent, CASES, blob_path, effective_trace_path, trace_path};

type Episode = MazeEpisode<8, 40>;

fn loaded(name: &str) -> Box<AnyAgent> {
    let case = CASES.iter().find(|c| c.name == name).unwrap();
    let mut agent = AnyAgent::boxed();
    agent
        .load(&std::fs::read(blob_path(case)).unwrap())
        .unwrap();
    agent
}

/// The trace of `episode` stepped by `agent` until done, through the page's writer.
fn play(agent: &AnyAgent, seed: u64, decoding: Decoding) -> String {
    let t_teacher = agent.spec().unwrap().t_teacher();
    let mut episode = Episode::generate(agent, seed, None, decoding).unwrap();
    let mut out = String::new();
    write_trace_event(
        &mut out,
        seed,
        t_teacher,
        decoding,
        false,
        &MazeEvent::Start(episode.state()),
    )
    .unwrap();
    while !episode.state().is_done() {
        episode
            .step(agent, &mut |e| {
                write_trace_event(&mut out, seed, t_teacher, decoding, false, &e)
            })
            .unwrap();
    }
    write_trace_end(&mut out, episode.total()).unwrap();
    out
}

#[test]
fn an_episode_stepped_by_the_agent_writes_the_golden_traces() {
    let name = "maze9-task3-hgr";
    let case = CASES.iter().find(|c| c.name == name).unwrap();
    let agent = loaded(name);
    for seed in 1..=3 {
        let greedy = std::fs::read_to_string(trace_path(case, seed)).unwrap();
        assert_eq!(play(&agent, seed, Decoding::Greedy), greedy, "seed {seed}");
        let effective = std::fs::read_to_string(effective_trace_path(case, seed)).unwrap();
        assert_eq!(
            play(&agent, seed, Decoding::Effective),
            effective,
            "seed {seed}"
        );
    }
}

#[test]
fn a_persons_step_follows_the_rules_and_the_teacher_plans_anew() {
    let agent = loaded("maze9-task3-hgr");
    let mut episode = Episode::generate(&agent, 1, None, Decoding::Effective).unwrap();
    let mut teacher_steps = Vec::new();
    let mut sink = |e: MazeEvent<'_>| {
        if let MazeEvent::Teacher { step, .. } = e {
            teacher_steps.push(step);
        }
        Ok(())
    };
    // Two agent steps: the teacher acts on the first only (T_Tea is 5).
    episode.step(&agent, &mut sink).unwrap();
    episode.step(&agent, &mut sink).unwrap();
    assert!(episode.control().is_some());
    // A person's move: the same rules as `State::step` on a copy.
    let mut expected = *episode.state();
    let t = expected.step(Action::Up).unwrap();
    let record = episode.step_with(Action::Up, &mut sink).unwrap();
    assert_eq!(record.step, 2);
    assert_eq!(record.reward, t.reward);
    assert!(episode.state().matches(&expected));
    assert!(episode.control().is_none());
    // The agent's next step asks the teacher again, at the episode's step 3.
    episode.step(&agent, &mut sink).unwrap();
    assert_eq!(teacher_steps, [0, 3]);
    // Playing on to the end, then one step too many, is an error, not a panic.
    while !episode.state().is_done() {
        episode.step(&agent, &mut |_| Ok(())).unwrap();
    }
    assert!(matches!(
        episode.step(&agent, &mut |_| Ok(())),
        Err(Error::Core(hgr_core::Error::MazeEpisodeOver))
    ));
    assert!(episode.step_with(Action::Up, &mut |_| Ok(())).is_err());
}

#[test]
fn another_maze_size_or_a_reloaded_agent_is_an_error() {
    let mut agent = loaded("maze9-task3-hgr");
    let small = State::generate(Config::new(7, 7, 3).unwrap(), 1);
    let mut episode = Episode::new(small, Decoding::Effective);
    assert_eq!(
        episode.step(&agent, &mut |_| Ok(())).unwrap_err(),
        Error::MazeSize {
            agent: (9, 9),
            maze: (7, 7)
        }
    );
    // A person can play it.
    episode.step_with(Action::Right, &mut |_| Ok(())).unwrap();
    let mut episode = Episode::generate(&agent, 2, None, Decoding::Greedy).unwrap();
    episode.step(&agent, &mut |_| Ok(())).unwrap();
    let case = CASES
        .iter()
        .find(|c| c.name == "maze9-task1-random")
        .unwrap();
    agent
        .load(&std::fs::read(blob_path(case)).unwrap())
        .unwrap();
    assert_eq!(
        episode.step(&agent, &mut |_| Ok(())).unwrap_err(),
        Error::AgentChanged
    );
}

#[test]
fn nearest_state_finds_the_reachable_state_whose_code_it_is_given() {
    let agent = loaded("maze9-task3-hgr");
    let start = State::generate(Config::new(9, 9, 3).unwrap(), 4);
    let mut scratch = vec![start; 1024];
    // Horizon 0: only the start.
    let near = nearest_state(&agent, &start, &[0.0; 8], 0, &mut scratch).unwrap();
    assert_eq!((near.reachable, near.steps), (1, 0));
    assert!(near.state.matches(&start));
    // The code of a state three moves away is found, at distance 0, within 5 steps.
    let mut target = start;
    let mut moved = 0;
    for action in [Action::Up, Action::Right, Action::Down, Action::Left].repeat(3) {
        if moved < 3 && target.effective_actions()[action as usize] {
            target.step(action).unwrap();
            moved += 1;
        }
    }
    let mut active = hgr_core::maze::ActiveIndices::new();
    target.observe_active(&mut active);
    let code = agent.embed(Obs::Sparse(active.as_slice())).unwrap();
    let near = nearest_state(&agent, &start, &code, 5, &mut scratch).unwrap();
    assert_eq!(near.distance, 0.0);
    assert!(near.steps <= 3, "{}", near.steps);
    let mut found = hgr_core::maze::ActiveIndices::new();
    near.state.observe_active(&mut found);
    assert_eq!(agent.embed(Obs::Sparse(found.as_slice())).unwrap(), code);
    assert!(near.reachable > 10, "{}", near.reachable);
    // Too little scratch is an error naming it.
    let err = nearest_state(&agent, &start, &code, 5, &mut scratch[..4]).unwrap_err();
    assert!(matches!(
        err,
        Error::OutputTooShort {
            what: "reachable states",
            ..
        }
    ));
}
