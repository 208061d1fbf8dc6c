//! The hierarchical agent acting greedily in the core's MazeBase Key-Door model.
//!
//! An episode is `hgr_core::maze::State::generate(config, seed)` for the blob's size and
//! task (or a task the caller names) with the default step limit; every step the agent sees
//! the ascending active indices of the observation, the teacher proposes a code every T_Tea
//! steps and the student's action, picked from its logits by a [`Decoding`], is applied,
//! until the episode is done. The deployed agent's decoding is [`Decoding::Effective`]
//! (the largest logit among the actions that can change the state); plain greedy over all
//! actions gives the golden traces.
use core::fmt::Write;

use hgr_core::maze::{Action, ActiveIndices, Config, State};
use hgr_core::policy::Obs;

use crate::agent::Agent;
use crate::control::Controller;
use crate::error::Error;
use crate::spec::Env;
use crate::trace::write_bits;

/// The key as a trace records it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyState {
    /// The task has no key (Task 1).
    None,
    /// Lying on the map at `(x, y)`.
    OnMap(u8, u8),
    /// Held by the agent.
    Held,
}

/// The door as a trace records it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DoorState {
    /// The task has no door (Task 1).
    None,
    /// Closed.
    Closed,
    /// Opened (for good).
    Open,
}

/// One step of a MazeBase rollout, after the action was applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MazeStep {
    /// Step number, from 0.
    pub step: u32,
    /// The student's action.
    pub action: Action,
    /// The agent's cell `(x, y)` after the step.
    pub agent: (u8, u8),
    /// The key after the step.
    pub key: KeyState,
    /// The door after the step.
    pub door: DoorState,
    /// The step's reward.
    pub reward: f32,
    /// The episode ended on this step.
    pub done: bool,
}

/// What a rollout reports, in order.
#[derive(Debug, Clone, Copy)]
pub enum MazeEvent<'a> {
    /// The episode's start state.
    Start(&'a State),
    /// The teacher proposed code `code` at step `step` (before that step's action).
    Teacher {
        /// The step.
        step: u32,
        /// The code `z` (K values).
        code: &'a [f32],
    },
    /// A step was taken; `state` is the state after it.
    Step {
        /// The step's record.
        record: MazeStep,
        /// The state after the step.
        state: &'a State,
    },
}

fn small(v: usize) -> u8 {
    u8::try_from(v).unwrap_or(u8::MAX)
}

fn record(state: &State, step: u32, action: Action, reward: f32, done: bool) -> MazeStep {
    let (x, y) = state.agent();
    let has_door = state.task().number() >= 2;
    MazeStep {
        step,
        action,
        agent: (small(x), small(y)),
        key: match (state.holding_key(), state.key()) {
            (true, _) => KeyState::Held,
            (false, Some((kx, ky))) => KeyState::OnMap(small(kx), small(ky)),
            (false, None) => KeyState::None,
        },
        door: match (has_door, state.closed_door()) {
            (false, _) => DoorState::None,
            (true, Some(_)) => DoorState::Closed,
            (true, None) => DoorState::Open,
        },
        reward,
        done,
    }
}

/// How the deployed student's action is picked from its logits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Decoding {
    /// The largest logit among the actions that can change the state
    /// ([`State::effective_actions`], the action mask the environment gives): no move into a
    /// wall, the closed door without the key or off the map, and no `pick` off the key. A
    /// memoryless greedy student whose best action changed nothing would repeat it until
    /// the step limit; this one cannot. The deployed agent's rule: the trainer's
    /// `eval/success_rate` and `hgr-run eval`.
    #[default]
    Effective,
    /// The largest of all six logits (the golden traces).
    Greedy,
}

impl Decoding {
    /// The name `hgr-run` and the traces use.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Decoding::Effective => "effective",
            Decoding::Greedy => "greedy",
        }
    }
}

/// Runs one greedy episode for `seed` and reports every event to `sink`. `task` overrides
/// the blob's task (needed when the blob records none). Returns the episode's return.
#[cfg_attr(feature = "std", inline(always))]
pub fn maze_rollout<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    agent: &Agent<OBS, H, K, A>,
    seed: u64,
    task: Option<u8>,
    sink: &mut dyn FnMut(MazeEvent<'_>) -> Result<(), Error>,
) -> Result<f32, Error> {
    maze_rollout_decoded(agent, seed, task, Decoding::Greedy, sink)
}

/// [`maze_rollout`] with the student's actions picked by `decoding`.
#[cfg_attr(feature = "std", inline(always))]
pub fn maze_rollout_decoded<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    agent: &Agent<OBS, H, K, A>,
    seed: u64,
    task: Option<u8>,
    decoding: Decoding,
    sink: &mut dyn FnMut(MazeEvent<'_>) -> Result<(), Error>,
) -> Result<f32, Error> {
    let spec = *agent.spec()?;
    let Env::MazeBase {
        width,
        height,
        task: trained,
    } = spec.env()
    else {
        return Err(Error::WrongEnvironment {
            expected: "MazeBase",
        });
    };
    let task = task.or(trained).ok_or(Error::NoTask)?;
    let config = Config::new(usize::from(width), usize::from(height), task)?;
    let mut state = State::generate(config, seed);
    let mut controller = Controller::new(agent)?;
    let mut active = ActiveIndices::new();
    let mut actions = [0u8; 1];
    let mut total = 0.0f32;
    sink(MazeEvent::Start(&state))?;
    while !state.is_done() {
        state.observe_active(&mut active);
        let obs = Obs::Sparse(active.as_slice());
        let decision = match decoding {
            Decoding::Greedy => controller.act(obs, &mut actions)?,
            Decoding::Effective => {
                controller.act_masked(obs, &state.effective_actions(), &mut actions)?
            }
        };
        if decision.teacher_acted {
            sink(MazeEvent::Teacher {
                step: decision.step,
                code: controller.code(),
            })?;
        }
        let action = Action::try_from(actions[0])?;
        let t = state.step(action)?;
        total += t.reward;
        let record = record(&state, decision.step, action, t.reward, t.done);
        sink(MazeEvent::Step {
            record,
            state: &state,
        })?;
    }
    Ok(total)
}

/// Runs one episode into caller-provided storage; returns the number of steps written.
/// Storage shorter than the episode is [`Error::OutputTooShort`].
pub fn maze_rollout_into<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    agent: &Agent<OBS, H, K, A>,
    seed: u64,
    task: Option<u8>,
    steps: &mut [MazeStep],
) -> Result<usize, Error> {
    let mut n = 0;
    let available = steps.len();
    maze_rollout(agent, seed, task, &mut |event| {
        if let MazeEvent::Step { record, .. } = event {
            let slot = steps.get_mut(n).ok_or(Error::OutputTooShort {
                what: "maze steps",
                needed: n + 1,
                available,
            })?;
            *slot = record;
            n += 1;
        }
        Ok(())
    })?;
    Ok(n)
}

/// What [`evaluate`] measured over a set of episodes.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MazeEval {
    /// Episodes run.
    pub episodes: u64,
    /// Of those, episodes that completed the task.
    pub successes: u64,
    /// Sum of the episodes' returns.
    pub total_reward: f64,
}

impl MazeEval {
    /// Completed / run (0 when none ran).
    #[must_use]
    pub fn success_rate(&self) -> f64 {
        if self.episodes == 0 {
            0.0
        } else {
            self.successes as f64 / self.episodes as f64
        }
    }

    /// Mean return per episode (0 when none ran).
    #[must_use]
    pub fn mean_reward(&self) -> f64 {
        if self.episodes == 0 {
            0.0
        } else {
            self.total_reward / self.episodes as f64
        }
    }
}

/// Runs one episode per seed of `seeds` (with `task` overriding the blob's, as in
/// [`maze_rollout`]) with the student's actions picked by `decoding`, and counts the
/// completed ones. With [`Decoding::Effective`] this is both the trainer's
/// `eval/success_rate` and `hgr-run eval`, so the two always agree.
#[cfg_attr(feature = "std", inline(always))]
pub fn evaluate<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    agent: &Agent<OBS, H, K, A>,
    task: Option<u8>,
    decoding: Decoding,
    seeds: impl IntoIterator<Item = u64>,
) -> Result<MazeEval, Error> {
    evaluate_each(agent, task, decoding, seeds, &mut |_, _| {})
}

/// [`evaluate`], telling `episode` each seed and whether its episode completed the task,
/// in seed order (so a caller can list the layouts the agent fails on).
#[cfg_attr(feature = "std", inline(always))]
pub fn evaluate_each<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    agent: &Agent<OBS, H, K, A>,
    task: Option<u8>,
    decoding: Decoding,
    seeds: impl IntoIterator<Item = u64>,
    episode: &mut dyn FnMut(u64, bool),
) -> Result<MazeEval, Error> {
    let mut eval = MazeEval::default();
    for seed in seeds {
        let ret = maze_rollout_decoded(agent, seed, task, decoding, &mut |_| Ok(()))?;
        eval.episodes += 1;
        // The only reward is 1 on the step that completes the task, so a positive return
        // is a completed episode.
        let completed = ret > 0.0;
        eval.successes += u64::from(completed);
        eval.total_reward += f64::from(ret);
        episode(seed, completed);
    }
    Ok(eval)
}

/// The golden trace of a MazeBase episode: a header line, a `teacher` line with the code
/// bits at every teacher decision, one `step` line per step; with `frames`, the maze after
/// the start and after every step.
pub fn maze_trace<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    agent: &Agent<OBS, H, K, A>,
    seed: u64,
    task: Option<u8>,
    decoding: Decoding,
    frames: bool,
    out: &mut dyn Write,
) -> Result<(), Error> {
    let spec = *agent.spec()?;
    let total = maze_rollout_decoded(agent, seed, task, decoding, &mut |event| {
        match event {
            MazeEvent::Start(state) => {
                write!(
                    out,
                    "# hgr maze-trace v1 size={}x{} task={} seed={seed} t_teacher={} step_limit={}",
                    state.width(),
                    state.height(),
                    state.task().number(),
                    spec.t_teacher(),
                    state.step_limit()
                )?;
                // The golden traces are plain greedy and say nothing of it.
                if decoding != Decoding::Greedy {
                    write!(out, " decoding={}", decoding.name())?;
                }
                out.write_char('\n')?;
                if frames {
                    state.render(out)?;
                }
            }
            MazeEvent::Teacher { step, code } => {
                write!(out, "teacher step={step} z=")?;
                write_bits(out, code)?;
                out.write_char('\n')?;
            }
            MazeEvent::Step { record: r, state } => {
                write!(
                    out,
                    "step={} action={} pos={},{} key=",
                    r.step,
                    r.action.name(),
                    r.agent.0,
                    r.agent.1
                )?;
                match r.key {
                    KeyState::None => out.write_str("none")?,
                    KeyState::Held => out.write_str("held")?,
                    KeyState::OnMap(x, y) => write!(out, "{x},{y}")?,
                }
                let door = match r.door {
                    DoorState::None => "none",
                    DoorState::Closed => "closed",
                    DoorState::Open => "open",
                };
                writeln!(
                    out,
                    " door={door} reward={:08x} done={}",
                    r.reward.to_bits(),
                    u8::from(r.done)
                )?;
                if frames {
                    state.render(out)?;
                }
            }
        }
        Ok(())
    })?;
    writeln!(out, "return={:08x}", total.to_bits())?;
    Ok(())
}

/// The episode of `seed` for people (`hgr-run replay`): a header naming the maze and task,
/// one line per step with the action, the agent's cell, the key and the door and the reward
/// as a number, the teacher's decisions marked, the maze drawn after every step if `frames`
/// is set, and the outcome in words ("solved in 23 steps" / "failed: never picked the
/// key"). The golden traces are [`maze_trace`]'s, which keeps the exact bits.
pub fn maze_story<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    agent: &Agent<OBS, H, K, A>,
    seed: u64,
    task: Option<u8>,
    decoding: Decoding,
    frames: bool,
    out: &mut dyn Write,
) -> Result<(), Error> {
    let spec = *agent.spec()?;
    let (mut task_number, mut step_limit) = (0u8, 0u16);
    let (mut ever_held, mut ever_open, mut steps, mut solved) = (false, false, 0u32, false);
    let mut last_action = None;
    maze_rollout_decoded(agent, seed, task, decoding, &mut |event| {
        match event {
            MazeEvent::Start(state) => {
                task_number = state.task().number();
                step_limit = state.step_limit();
                let goal = match task_number {
                    1 => "reach the goal",
                    2 => "pick the key and open the door",
                    _ => "pick the key, open the door, reach the goal behind it",
                };
                writeln!(
                    out,
                    "maze {}x{}, task {task_number} ({goal}), seed {seed}; the teacher picks a \
                     subgoal every {} steps, at most {step_limit} steps; decoding {}",
                    state.width(),
                    state.height(),
                    spec.t_teacher(),
                    decoding.name()
                )?;
                if frames {
                    state.render(out)?;
                }
            }
            MazeEvent::Teacher { step, .. } => {
                writeln!(out, "-- teacher: new subgoal before step {}", step + 1)?;
            }
            MazeEvent::Step { record: r, state } => {
                steps = r.step + 1;
                ever_held |= r.key == KeyState::Held;
                ever_open |= r.door == DoorState::Open;
                solved |= r.reward > 0.0;
                last_action = Some(r.action);
                write!(
                    out,
                    "step {:>3}: {:<5} -> ({}, {})",
                    r.step + 1,
                    r.action.name(),
                    r.agent.0,
                    r.agent.1
                )?;
                match r.key {
                    KeyState::None => {}
                    KeyState::Held => out.write_str("  key held")?,
                    KeyState::OnMap(x, y) => write!(out, "  key at ({x}, {y})")?,
                }
                match r.door {
                    DoorState::None => {}
                    DoorState::Closed => out.write_str("  door closed")?,
                    DoorState::Open => out.write_str("  door open")?,
                }
                writeln!(out, "  reward {}", r.reward)?;
                if frames {
                    state.render(out)?;
                }
            }
        }
        Ok(())
    })?;
    if solved {
        writeln!(out, "solved in {steps} steps")?;
    } else {
        let why = if task_number >= 2 && !ever_held {
            "never picked the key"
        } else if task_number >= 2 && !ever_open {
            "picked the key, never opened the door"
        } else {
            // Task 2 is complete once the door is open, so what is left is the goal.
            "never reached the goal"
        };
        write!(out, "failed: {why} (")?;
        if last_action == Some(Action::Stop) {
            write!(out, "stopped after {steps} steps")?;
        } else {
            write!(out, "the step limit of {step_limit}")?;
        }
        writeln!(out, ")")?;
    }
    Ok(())
}
