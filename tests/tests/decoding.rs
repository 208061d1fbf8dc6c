//! The deployed agent's decoding (`Decoding::Effective`): on the fixture blobs it never
//! takes an action that cannot change the state, where plain greedy does; masks that do not
//! fit the agent are errors.
use hgr_core::maze::{Action, State};
use hgr_core::policy::Obs;
use hgr_runtime::maze::{Decoding, MazeEvent, maze_rollout_decoded};
use hgr_runtime::{Controller, Error};
use hgr_tests::{AnyAgent, CASES, blob_path};

/// `(actions taken that the state before marked ineffective, steps, return)` of one
/// episode.
fn ineffective_steps(agent: &AnyAgent, seed: u64, decoding: Decoding) -> (u32, u32, f32) {
    let (mut before, mut bad, mut steps) = (None::<State>, 0, 0);
    let ret = maze_rollout_decoded(agent, seed, None, decoding, &mut |event| {
        match event {
            MazeEvent::Start(s) => before = Some(*s),
            MazeEvent::Step { record, state } => {
                let prev = before.expect("a start before every step");
                bad += u32::from(!prev.effective_actions()[record.action as usize]);
                steps += 1;
                before = Some(*state);
            }
            MazeEvent::Teacher { .. } => {}
        }
        Ok(())
    })
    .unwrap();
    (bad, steps, ret)
}

#[test]
fn effective_decoding_never_wastes_a_step_where_greedy_does() {
    let mut agent = AnyAgent::boxed();
    let mut greedy_bad = 0;
    let mut differ = 0;
    for name in ["maze7-task3-random", "maze9-task1-random"] {
        let case = CASES.iter().find(|c| c.name == name).unwrap();
        agent
            .load(&std::fs::read(blob_path(case)).unwrap())
            .unwrap();
        for seed in 0..40 {
            let (bad, steps, ret) = ineffective_steps(&agent, seed, Decoding::Effective);
            assert_eq!(bad, 0, "{name} seed {seed}: an ineffective action");
            let (g_bad, g_steps, g_ret) = ineffective_steps(&agent, seed, Decoding::Greedy);
            greedy_bad += g_bad;
            differ += u32::from((steps, ret.to_bits()) != (g_steps, g_ret.to_bits()));
        }
    }
    // The random blobs' greedy students push into walls, so the check above has teeth.
    assert!(greedy_bad > 100, "greedy wasted only {greedy_bad} steps");
    assert!(differ > 0);
}

#[test]
fn masks_that_do_not_fit_the_agent_are_errors() {
    let mut agent = AnyAgent::boxed();
    let maze = CASES
        .iter()
        .find(|c| c.name == "maze7-task3-random")
        .unwrap();
    agent
        .load(&std::fs::read(blob_path(maze)).unwrap())
        .unwrap();
    let state = State::generate(hgr_core::maze::Config::new(7, 7, 3).unwrap(), 5);
    let mut active = hgr_core::maze::ActiveIndices::new();
    state.observe_active(&mut active);
    let mut c = Controller::new(&agent).unwrap();
    let mut actions = [0u8; 1];
    assert_eq!(
        c.act_masked(Obs::Sparse(active.as_slice()), &[true; 5], &mut actions),
        Err(Error::ActionMask {
            heads: 1,
            bins: 6,
            found: 5
        })
    );
    // Only `stop` allowed: the mask decides.
    let mut only_stop = [false; 6];
    only_stop[Action::Stop as usize] = true;
    c.act_masked(Obs::Sparse(active.as_slice()), &only_stop, &mut actions)
        .unwrap();
    assert_eq!(actions[0], Action::Stop as u8);

    let ant = CASES.iter().find(|c| c.name == "antgather-random").unwrap();
    agent.load(&std::fs::read(blob_path(ant)).unwrap()).unwrap();
    let spec = *agent.spec().unwrap();
    let obs = vec![0.0f32; spec.teacher_obs()];
    let mut c = Controller::new(&agent).unwrap();
    let mut actions = [0u8; 8];
    let e = c
        .act_masked(Obs::Dense(&obs), &[true; 5], &mut actions)
        .unwrap_err();
    assert!(matches!(e, Error::ActionMask { heads: 8, .. }), "{e}");
    assert!(e.to_string().contains("one head"), "{e}");
}
