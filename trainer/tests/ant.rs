//! The MuJoCo ant and AntGather: observation size and layout against MuJoCo's own arrays,
//! sensor bins for hand-placed objects, catching and its rewards, death, reset determinism,
//! the action mapping, real contact forces, the end of an episode and exact restores.
use hgr_core::rng::Pcg32;
use hgr_trainer::env::ant::gather::{
    AntGather, EPISODE_STEPS, Kind, N_APPLES, N_BOMBS, OBS_APPLES, OBS_BOMBS, OBS_GATHER, Object,
    StepError, place_objects, sensors,
};
use hgr_trainer::env::ant::{
    Action, Ant, BIN_TORQUES, BadBin, DEATH_REWARD, EPSILON, N_BINS, N_CFRC, OBS_ANT, OBS_CFRC,
    OBS_QPOS, OBS_QVEL, OBS_TORSO_POS, OBS_TORSO_ROT, bin_torque, distance, load_model,
};

/// All motors off.
const IDLE: Action = [2; 8];

fn random_action(rng: &mut Pcg32) -> Action {
    let mut action = IDLE;
    for bin in &mut action {
        *bin = rng.below(N_BINS as u32) as usize;
    }
    action
}

fn observation(env: &AntGather) -> Vec<f32> {
    let mut obs = vec![f32::NAN; OBS_GATHER];
    env.observe(&mut obs);
    obs
}

fn apple(x: f64, y: f64) -> Object {
    Object {
        x,
        y,
        kind: Kind::Apple,
    }
}

fn bomb(x: f64, y: f64) -> Object {
    Object {
        x,
        y,
        kind: Kind::Bomb,
    }
}

#[test]
fn observation_is_125_plus_20_in_the_documented_layout() {
    assert_eq!(OBS_ANT, 125);
    assert_eq!(OBS_GATHER, 145);
    assert_eq!(
        (OBS_QPOS, OBS_QVEL, OBS_CFRC, OBS_TORSO_ROT, OBS_TORSO_POS),
        (0, 15, 29, 113, 122)
    );
    let model = load_model().unwrap();
    let mut env = AntGather::new(model, 5).unwrap();
    let mut rng = Pcg32::new(5, 0);
    for _ in 0..20 {
        env.step(&random_action(&mut rng)).unwrap();
    }
    let obs = observation(&env);
    assert!(obs.iter().all(|v| v.is_finite()));
    let data = env.ant().data();
    let torso = 1;
    let as_f32 = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<_>>();
    assert_eq!(obs[OBS_QPOS..OBS_QVEL], as_f32(data.qpos())[..]);
    assert_eq!(obs[OBS_QVEL..OBS_CFRC], as_f32(data.qvel())[..]);
    let cfrc: Vec<f64> = data
        .cfrc_ext()
        .iter()
        .flatten()
        .map(|f| f.clamp(-1.0, 1.0))
        .collect();
    assert_eq!(cfrc.len(), N_CFRC);
    assert_eq!(obs[OBS_CFRC..OBS_TORSO_ROT], as_f32(&cfrc)[..]);
    assert_eq!(
        obs[OBS_TORSO_ROT..OBS_TORSO_POS],
        as_f32(&data.xmat()[torso])[..]
    );
    // The torso position slice is MuJoCo's xpos of the torso, which is also the free joint's
    // position in qpos.
    assert_eq!(obs[OBS_TORSO_POS..OBS_ANT], as_f32(&data.xpos()[torso])[..]);
    assert_eq!(obs[OBS_TORSO_POS..OBS_ANT], obs[OBS_QPOS..OBS_QPOS + 3]);
    // The sensor bins are those of the objects seen from the torso.
    let [x, y, _] = env.ant().torso_pos();
    let (apples, bombs) = sensors(x, y, env.ant().heading(), env.objects());
    assert_eq!(obs[OBS_APPLES..OBS_BOMBS], apples);
    assert_eq!(obs[OBS_BOMBS..OBS_GATHER], bombs);
}

#[test]
fn sensor_bins_for_hand_placed_objects() {
    // Each case: torso x, y, heading; the objects; the expected (bin, intensity) readings.
    type Case = (
        f64,
        f64,
        f64,
        Vec<Object>,
        Vec<(usize, f32)>,
        Vec<(usize, f32)>,
    );
    let pi = std::f64::consts::PI;
    let cases: Vec<Case> = vec![
        // Straight ahead is the middle bin; intensity 1 − d/6.
        (0.0, 0.0, 0.0, vec![apple(3.0, 0.0)], vec![(5, 0.5)], vec![]),
        // θ = −π/2 (the right-hand edge) is bin 0; θ = +π/2 is outside the half-circle.
        (
            0.0,
            0.0,
            0.0,
            vec![apple(0.0, -2.0), apple(0.0, 2.0)],
            vec![(0, (1.0 - 2.0 / 6.0) as f32)],
            vec![],
        ),
        // Behind the ant, and at or beyond the range of 6, nothing is seen.
        (
            0.0,
            0.0,
            0.0,
            vec![bomb(-3.0, 0.0), bomb(6.0, 0.0), bomb(4.0, 4.5)],
            vec![],
            vec![],
        ),
        // Just inside the range.
        (
            0.0,
            0.0,
            0.0,
            vec![bomb(5.4, 0.0)],
            vec![],
            vec![(5, (1.0 - 5.4 / 6.0) as f32)],
        ),
        // The nearest object of a kind decides its bin, whatever the order.
        (
            0.0,
            0.0,
            0.0,
            vec![apple(4.0, 0.0), apple(1.5, 0.0)],
            vec![(5, 0.75)],
            vec![],
        ),
        (
            0.0,
            0.0,
            0.0,
            vec![apple(1.5, 0.0), apple(4.0, 0.0)],
            vec![(5, 0.75)],
            vec![],
        ),
        // Apples and bombs have their own bins.
        (
            0.0,
            0.0,
            0.0,
            vec![apple(3.0, 0.0), bomb(1.5, 0.0)],
            vec![(5, 0.5)],
            vec![(5, 0.75)],
        ),
        // 45° to the left: θ = π/4, bin ⌊(3π/4)/(π/10)⌋ = 7.
        (
            0.0,
            0.0,
            0.0,
            vec![apple(2.0, 2.0)],
            vec![(7, (1.0 - 8f64.sqrt() / 6.0) as f32)],
            vec![],
        ),
        // The heading and the torso's position count: facing +y from (1, 1).
        (
            1.0,
            1.0,
            pi / 2.0,
            vec![apple(1.0, 4.0), bomb(4.0, 1.0)],
            vec![(5, 0.5)],
            vec![(0, 0.5)],
        ),
        // Facing −x, an object at +x is behind.
        (
            0.0,
            0.0,
            pi,
            vec![apple(3.0, 0.0), bomb(-3.0, 0.0)],
            vec![],
            vec![(5, 0.5)],
        ),
    ];
    for (i, (x, y, heading, objects, want_apples, want_bombs)) in cases.into_iter().enumerate() {
        let (apples, bombs) = sensors(x, y, heading, &objects);
        let expand = |pairs: &[(usize, f32)]| {
            let mut bins = [0.0f32; 10];
            for &(b, v) in pairs {
                bins[b] = v;
            }
            bins
        };
        assert_eq!(apples, expand(&want_apples), "case {i}: apple bins");
        assert_eq!(bombs, expand(&want_bombs), "case {i}: bomb bins");
    }
}

#[test]
fn objects_are_placed_from_the_seed_on_the_even_grid() {
    for seed in 0..20 {
        let objects = place_objects(seed);
        assert_eq!(objects, place_objects(seed));
        assert_eq!(objects.len(), N_APPLES + N_BOMBS);
        let apples = objects.iter().filter(|o| o.kind == Kind::Apple).count();
        assert_eq!(apples, N_APPLES);
        for (i, o) in objects.iter().enumerate() {
            for c in [o.x, o.y] {
                assert!([-6.0, -4.0, -2.0, 0.0, 2.0, 4.0].contains(&c), "{o:?}");
            }
            assert!(o.x * o.x + o.y * o.y >= 4.0, "{o:?}");
            assert!(objects[..i].iter().all(|p| (p.x, p.y) != (o.x, o.y)));
        }
    }
    assert_ne!(place_objects(1), place_objects(2));
}

#[test]
fn apple_gives_plus_one_bomb_minus_one_and_both_are_removed() {
    let model = load_model().unwrap();
    let mut env = AntGather::new(model, 2).unwrap();
    let [x, y, _] = env.ant().torso_pos();
    let far = apple(x + 5.0, y);
    env.set_objects(vec![apple(x + 0.5, y), far]);
    let step = env.step(&IDLE).unwrap();
    assert_eq!(step.reward, 1.0);
    assert!(!step.done && !step.died);
    assert_eq!(env.objects(), &[far]);
    let [x, y, _] = env.ant().torso_pos();
    env.set_objects(vec![bomb(x, y - 0.5), far]);
    let step = env.step(&IDLE).unwrap();
    assert_eq!(step.reward, -1.0);
    assert_eq!(env.objects(), &[far]);
    // Nothing left within reach: no reward.
    assert_eq!(env.step(&IDLE).unwrap().reward, 0.0);
}

#[test]
fn death_gives_minus_ten_and_ends_the_episode() {
    let model = load_model().unwrap();
    // Too high: the torso above z = 1.
    let mut env = AntGather::new(model.clone(), 3).unwrap();
    env.set_objects(vec![]);
    let mut state = env.ant().state();
    state.qpos[2] = 1.5;
    env.ant_mut().restore(&state);
    let step = env.step(&IDLE).unwrap();
    assert_eq!(step.reward, DEATH_REWARD);
    assert!(step.died && step.done && env.done());
    // Too low: the torso below z = 0.2.
    let mut env = AntGather::new(model, 3).unwrap();
    env.set_objects(vec![]);
    let mut state = env.ant().state();
    state.qpos[2] = 0.1;
    env.ant_mut().restore(&state);
    let step = env.step(&IDLE).unwrap();
    assert!(step.died && step.done);
    assert_eq!(step.reward, DEATH_REWARD);
}

#[test]
fn a_step_after_the_episode_ended_is_an_error_and_done_stays_latched() {
    let model = load_model().unwrap();
    // Ended by death.
    let mut env = AntGather::new(model.clone(), 3).unwrap();
    let mut state = env.ant().state();
    state.qpos[2] = 1.5;
    env.ant_mut().restore(&state);
    assert!(env.step(&IDLE).unwrap().done);
    let before = observation(&env);
    for _ in 0..3 {
        assert_eq!(
            env.step(&IDLE).unwrap_err(),
            StepError::EpisodeOver { steps: 1 }
        );
        assert!(env.done());
        assert_eq!(env.steps(), 1);
        assert_eq!(observation(&env), before);
    }
    // Ended by the step limit.
    let mut env = AntGather::new(model, 4).unwrap();
    env.set_objects(vec![]);
    for _ in 0..EPISODE_STEPS {
        env.step(&IDLE).unwrap();
    }
    let e = env.step(&IDLE).unwrap_err();
    assert_eq!(
        e,
        StepError::EpisodeOver {
            steps: EPISODE_STEPS
        }
    );
    assert!(e.to_string().contains("reset"), "{e}");
    assert!(env.done());
    // A reset starts a new episode.
    env.reset(4);
    assert!(!env.done());
    env.step(&IDLE).unwrap();
}

#[test]
fn a_restored_state_observes_exactly_what_the_stepped_state_observed() {
    // The plain ant (no episode end), so that random torques can run for 300 steps.
    let model = load_model().unwrap();
    let mut ant = Ant::new(model.clone(), 21).unwrap();
    let mut other = Ant::new(model, 22).unwrap();
    let mut rng = Pcg32::new(5, 5);
    let bits = |ant: &Ant| {
        let mut o = [0.0f32; OBS_ANT];
        ant.observe(&mut o);
        o.iter().map(|v| v.to_bits()).collect::<Vec<u32>>()
    };
    let mut synced = false;
    let mut contacts = 0;
    for t in 1..=300 {
        // Moderate torques (±75 or 0), which keep the ant on its feet and in contact.
        let action: Action = core::array::from_fn(|_| 1 + rng.below(3) as usize);
        ant.step(&action).unwrap();
        // The restored ant, stepped with the same action, reaches the same state.
        if synced {
            other.step(&action).unwrap();
            assert_eq!(bits(&ant), bits(&other), "step {t}");
            assert_eq!(ant.state(), other.state(), "step {t}");
            synced = false;
        }
        if t % 25 != 0 {
            continue;
        }
        // Another ant restored to this state sees the same 125 values, contact forces
        // included.
        other.restore(&ant.state());
        assert_eq!(bits(&ant), bits(&other), "step {t}");
        let mut o = [0.0f32; OBS_ANT];
        ant.observe(&mut o);
        contacts += usize::from(o[OBS_CFRC..OBS_TORSO_ROT].iter().any(|&c| c != 0.0));
        synced = true;
    }
    // The check means something: restored states with contact forces are among them.
    assert!(
        contacts >= 4,
        "{contacts} of 12 restored states had contact forces"
    );
}

#[test]
fn idle_ant_lives_the_whole_episode_and_stops_at_1000_steps() {
    let model = load_model().unwrap();
    let mut env = AntGather::new(model, 4).unwrap();
    env.set_objects(vec![]);
    for t in 1..=EPISODE_STEPS {
        let step = env.step(&IDLE).unwrap();
        assert!(!step.died, "died at step {t}");
        assert_eq!(step.done, t == EPISODE_STEPS, "step {t}");
    }
}

#[test]
fn reset_is_deterministic_per_seed() {
    let model = load_model().unwrap();
    let run = |env: &mut AntGather| {
        let mut rng = Pcg32::new(9, 9);
        let mut trace = observation(env);
        for _ in 0..30 {
            let step = env.step(&random_action(&mut rng)).unwrap();
            trace.push(step.reward);
            trace.extend(observation(env));
            // Random torques flip the ant within a few dozen steps; the episode ends there.
            if step.done {
                break;
            }
        }
        trace.iter().map(|v| v.to_bits()).collect::<Vec<u32>>()
    };
    let mut a = AntGather::new(model.clone(), 11).unwrap();
    let mut b = AntGather::new(model.clone(), 11).unwrap();
    let mut c = AntGather::new(model, 12).unwrap();
    let first = run(&mut a);
    assert_eq!(first, run(&mut b));
    assert_ne!(first, run(&mut c));
    assert_ne!(a.objects(), c.objects());
    // A used environment reset to the seed replays the fresh one exactly.
    c.reset(11);
    assert_eq!(c.steps(), 0);
    assert_eq!(first, run(&mut c));
    // The reset noise is really there: the start differs from the model's rest pose.
    let qpos = a.ant().state().qpos;
    a.reset(11);
    assert_ne!(a.ant().state().qpos, qpos);
    assert_ne!(a.ant().state().qpos[2], 0.55);
    assert!((a.ant().state().qpos[2] - 0.55).abs() < 0.05);
}

#[test]
fn action_bins_map_to_the_five_torques() {
    assert_eq!(BIN_TORQUES, [-150.0, -75.0, 0.0, 75.0, 150.0]);
    for (bin, &torque) in BIN_TORQUES.iter().enumerate() {
        assert_eq!(bin_torque(bin), Ok(torque));
    }
    let model = load_model().unwrap();
    let mut ant = Ant::new(model, 1).unwrap();
    let action = [0, 1, 2, 3, 4, 4, 0, 2];
    ant.step(&action).unwrap();
    assert_eq!(
        ant.data().ctrl(),
        &[-150.0, -75.0, 0.0, 75.0, 150.0, 150.0, -150.0, 0.0]
    );
}

#[test]
fn action_bin_out_of_range_is_an_error_that_changes_nothing() {
    assert_eq!(bin_torque(5), Err(BadBin { head: 0, bin: 5 }));
    let model = load_model().unwrap();
    let mut env = AntGather::new(model, 3).unwrap();
    let before = observation(&env);
    let err = env.step(&[2, 2, 2, 7, 2, 2, 2, 2]).unwrap_err();
    assert_eq!(err, StepError::BadBin(BadBin { head: 3, bin: 7 }));
    assert!(err.to_string().contains("bin 7 of head 3"), "{err}");
    assert_eq!(env.steps(), 0);
    assert_eq!(observation(&env), before);
    assert!(env.ant().data().ctrl().iter().all(|&c| c == 0.0));
}

#[test]
fn contact_forces_are_nonzero_while_standing() {
    let model = load_model().unwrap();
    let mut env = AntGather::new(model, 6).unwrap();
    for _ in 0..50 {
        assert!(!env.step(&IDLE).unwrap().died);
    }
    let obs = observation(&env);
    let contact = &obs[OBS_CFRC..OBS_TORSO_ROT];
    let nonzero = contact.iter().filter(|f| f.abs() > 1e-3).count();
    assert!(nonzero >= 4, "only {nonzero} non-zero contact force values");
    // The world body (the first 6 values) carries no external force of its own.
    assert!(contact[..6].iter().all(|&f| f == 0.0));
}

#[test]
fn plain_ant_distance_is_the_torso_xy_distance() {
    let model = load_model().unwrap();
    let ant = Ant::new(model, 7).unwrap();
    let mut a = vec![0.0; OBS_ANT];
    ant.observe(&mut a);
    assert_eq!(distance(&a, &a), 0.0);
    let mut b = a.clone();
    b[OBS_TORSO_POS] += 0.3;
    b[OBS_TORSO_POS + 1] += 0.4;
    // Height does not count.
    b[OBS_TORSO_POS + 2] += 10.0;
    assert!((distance(&a, &b) - 0.5).abs() < 1e-6);
    assert!(distance(&a, &b) > EPSILON);
}

#[test]
fn ant_step_gives_the_bits_of_mj_step_then_forward() {
    // The environment skips the position and velocity stages of the forward pass that
    // `mj_step` would repeat; the state, contacts and forces must still be those of
    // `mj_step` followed by `mj_forward` and `mj_rnePostConstraint`, bit for bit.
    use mujoco_rs::prelude::MjData;
    let model = load_model().unwrap();
    let mut ant = Ant::new(model.clone(), 21).unwrap();
    let mut reference = MjData::new(model);
    let start = ant.state();
    reference.qpos_mut().copy_from_slice(&start.qpos);
    reference.qvel_mut().copy_from_slice(&start.qvel);
    reference.forward();
    reference.rne_post_constraint();
    let mut rng = Pcg32::new(21, 3);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let mut steps = 0;
    for _ in 0..400 {
        let action = random_action(&mut rng);
        let died = ant.step(&action).unwrap().died;
        for (c, &b) in reference.ctrl_mut().iter_mut().zip(&action) {
            *c = BIN_TORQUES[b];
        }
        reference.step();
        reference.forward();
        reference.rne_post_constraint();
        let data = ant.data();
        assert_eq!(
            bits(data.qpos()),
            bits(reference.qpos()),
            "qpos, step {steps}"
        );
        assert_eq!(
            bits(data.qvel()),
            bits(reference.qvel()),
            "qvel, step {steps}"
        );
        assert_eq!(
            bits(data.qacc()),
            bits(reference.qacc()),
            "qacc, step {steps}"
        );
        assert_eq!(
            bits(data.cfrc_ext().as_flattened()),
            bits(reference.cfrc_ext().as_flattened()),
            "cfrc_ext, step {steps}"
        );
        assert_eq!(
            bits(data.xpos().as_flattened()),
            bits(reference.xpos().as_flattened()),
            "xpos, step {steps}"
        );
        steps += 1;
        if died {
            break;
        }
    }
    assert!(steps >= 20, "the ant died after {steps} steps");
}
