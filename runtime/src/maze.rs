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
use crate::control::Control;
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

/// [`maze_rollout`] with the student's actions picked by `decoding`: a [`MazeEpisode`]
/// stepped by the agent until it is done.
#[cfg_attr(feature = "std", inline(always))]
pub fn maze_rollout_decoded<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    agent: &Agent<OBS, H, K, A>,
    seed: u64,
    task: Option<u8>,
    decoding: Decoding,
    sink: &mut dyn FnMut(MazeEvent<'_>) -> Result<(), Error>,
) -> Result<f32, Error> {
    let mut episode = MazeEpisode::generate(agent, seed, task, decoding)?;
    sink(MazeEvent::Start(episode.state()))?;
    while !episode.state().is_done() {
        episode.step(agent, sink)?;
    }
    Ok(episode.total())
}

/// One MazeBase episode played a step at a time: the maze, the controller's state and the
/// return so far. The agent is lent to each [`MazeEpisode::step`], so its owner may keep
/// it mutable between steps; a person's move ([`MazeEpisode::step_with`]) goes through the
/// same rules. [`maze_rollout_decoded`], and so every golden trace, is this stepped by
/// the agent until done.
#[derive(Debug, Clone)]
pub struct MazeEpisode<const K: usize, const A: usize> {
    state: State,
    /// `None` until the agent's first step, and again after a person's.
    control: Option<Control<K, A>>,
    decoding: Decoding,
    active: ActiveIndices,
    total: f32,
}

impl<const K: usize, const A: usize> MazeEpisode<K, A> {
    /// The episode of `seed` for `agent`: `State::generate` for the blob's size and task
    /// (`task` overrides the latter, as in [`maze_rollout`]) with the default step limit.
    pub fn generate<const OBS: usize, const H: usize>(
        agent: &Agent<OBS, H, K, A>,
        seed: u64,
        task: Option<u8>,
        decoding: Decoding,
    ) -> Result<Self, Error> {
        let Env::MazeBase {
            width,
            height,
            task: trained,
        } = agent.spec()?.env()
        else {
            return Err(Error::WrongEnvironment {
                expected: "MazeBase",
            });
        };
        let task = task.or(trained).ok_or(Error::NoTask)?;
        let config = Config::new(usize::from(width), usize::from(height), task)?;
        Ok(Self::new(State::generate(config, seed), decoding))
    }

    /// An episode from `state` (a generated or a parsed map). Any agent that steps it must
    /// have been trained on the maze's size ([`Error::MazeSize`] otherwise); a person can
    /// play any.
    #[must_use]
    pub fn new(state: State, decoding: Decoding) -> Self {
        MazeEpisode {
            state,
            control: None,
            decoding,
            active: ActiveIndices::new(),
            total: 0.0,
        }
    }

    /// The state now.
    #[must_use]
    pub const fn state(&self) -> &State {
        &self.state
    }

    /// The controller's state (the teacher's code, the student's goal and last logits), if
    /// the agent made the last step.
    #[must_use]
    pub const fn control(&self) -> Option<&Control<K, A>> {
        self.control.as_ref()
    }

    /// How the agent's actions are picked.
    #[must_use]
    pub const fn decoding(&self) -> Decoding {
        self.decoding
    }

    /// The return so far.
    #[must_use]
    pub const fn total(&self) -> f32 {
        self.total
    }

    /// The agent's step: the teacher proposes a code on the agent's first step (of the
    /// episode, or after a person's) and every T_Tea agent steps after, the student's
    /// action is picked by the episode's decoding and applied; the events go to `sink`. A
    /// step after the end, or by an agent of another maze size, is an error.
    #[cfg_attr(feature = "std", inline(always))]
    pub fn step<const OBS: usize, const H: usize>(
        &mut self,
        agent: &Agent<OBS, H, K, A>,
        sink: &mut dyn FnMut(MazeEvent<'_>) -> Result<(), Error>,
    ) -> Result<MazeStep, Error> {
        if self.state.is_done() {
            return Err(Error::Core(hgr_core::Error::MazeEpisodeOver));
        }
        let control = match &mut self.control {
            Some(control) => control,
            None => {
                let spec = agent.spec()?;
                let Env::MazeBase { width, height, .. } = spec.env() else {
                    return Err(Error::WrongEnvironment {
                        expected: "MazeBase",
                    });
                };
                let maze = (small(self.state.width()), small(self.state.height()));
                if maze != (width, height) {
                    return Err(Error::MazeSize {
                        agent: (width, height),
                        maze,
                    });
                }
                self.control.insert(Control::new(spec))
            }
        };
        let step = u32::from(self.state.steps());
        self.state.observe_active(&mut self.active);
        let obs = Obs::Sparse(self.active.as_slice());
        let mut actions = [0u8; 1];
        let decision = match self.decoding {
            Decoding::Greedy => control.act(agent, obs, &mut actions)?,
            Decoding::Effective => {
                control.act_masked(agent, obs, &self.state.effective_actions(), &mut actions)?
            }
        };
        if decision.teacher_acted {
            sink(MazeEvent::Teacher {
                step,
                code: control.code(),
            })?;
        }
        self.apply(step, Action::try_from(actions[0])?, sink)
    }

    /// A person's step: `action` is applied by the same rules, and the controller starts
    /// over, so the teacher proposes a new code on the agent's next step.
    pub fn step_with(
        &mut self,
        action: Action,
        sink: &mut dyn FnMut(MazeEvent<'_>) -> Result<(), Error>,
    ) -> Result<MazeStep, Error> {
        if self.state.is_done() {
            return Err(Error::Core(hgr_core::Error::MazeEpisodeOver));
        }
        self.control = None;
        self.apply(u32::from(self.state.steps()), action, sink)
    }

    #[cfg_attr(feature = "std", inline(always))]
    fn apply(
        &mut self,
        step: u32,
        action: Action,
        sink: &mut dyn FnMut(MazeEvent<'_>) -> Result<(), Error>,
    ) -> Result<MazeStep, Error> {
        let t = self.state.step(action)?;
        self.total += t.reward;
        let record = record(&self.state, step, action, t.reward, t.done);
        sink(MazeEvent::Step {
            record,
            state: &self.state,
        })?;
        Ok(record)
    }
}

/// What [`nearest_state`] found.
#[derive(Debug, Clone, Copy)]
pub struct Nearest {
    /// The reachable state whose φ is closest to the code.
    pub state: State,
    /// `‖z − φ(state)‖²`.
    pub distance: f32,
    /// The fewest steps that reach it.
    pub steps: u32,
    /// How many distinct states were within reach.
    pub reachable: usize,
}

/// The state a teacher's code points at, as far as it can be read back: of the states
/// reachable from `start` in at most `horizon` steps (T_Tea for one teacher period), the
/// one whose φ is closest to `code` in squared Euclidean distance (`z` plays `φ(s*)` in
/// both encoder forms; ties go to the fewest steps, then to action order). The distinct
/// states are kept in `scratch`; more than it holds is [`Error::OutputTooShort`].
pub fn nearest_state<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    agent: &Agent<OBS, H, K, A>,
    start: &State,
    code: &[f32],
    horizon: u32,
    scratch: &mut [State],
) -> Result<Nearest, Error> {
    let spec = agent.spec()?;
    let available = scratch.len();
    let full = |needed| Error::OutputTooShort {
        what: "reachable states",
        needed,
        available,
    };
    let mut first = *start;
    first.restart();
    *scratch.first_mut().ok_or(full(1))? = first;
    let (mut len, mut level_start) = (1usize, 0usize);
    // The step count at which each level begins, so the winner's distance in steps is known.
    let mut levels = [0usize; 64];
    let horizon = horizon.min(levels.len() as u32 - 1);
    for depth in 0..horizon {
        levels[depth as usize] = level_start;
        let level_end = len;
        for i in level_start..level_end {
            let from = scratch[i];
            if from.is_done() {
                continue;
            }
            for action in Action::ALL {
                if action == Action::Stop {
                    continue;
                }
                let mut next = from;
                next.step(action)?;
                if scratch[..len].iter().any(|s| s.matches(&next)) {
                    continue;
                }
                *scratch.get_mut(len).ok_or(full(len + 1))? = next;
                len += 1;
            }
        }
        level_start = level_end;
    }
    levels[horizon as usize] = level_start;
    let mut active = ActiveIndices::new();
    let mut best: Option<(usize, f32)> = None;
    for (i, s) in scratch[..len].iter().enumerate() {
        s.observe_active(&mut active);
        let all = active.as_slice();
        let split = all.partition_point(|&j| usize::from(j) < spec.student_obs());
        let phi = agent.embed(Obs::Sparse(&all[..split]))?;
        let d: f32 = code.iter().zip(phi).map(|(z, p)| (z - p) * (z - p)).sum();
        if best.is_none_or(|(_, b)| d < b) {
            best = Some((i, d));
        }
    }
    let (i, distance) = best.ok_or(full(1))?;
    let steps = levels[..=horizon as usize]
        .iter()
        .rposition(|&l| l <= i)
        .unwrap_or(0) as u32;
    Ok(Nearest {
        state: scratch[i],
        distance,
        steps,
        reachable: len,
    })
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
/// bits at every teacher decision, one `step` line per step, the return; with `frames`,
/// the maze after the start and after every step. Each event is written by
/// [`write_trace_event`], the return by [`write_trace_end`].
pub fn maze_trace<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    agent: &Agent<OBS, H, K, A>,
    seed: u64,
    task: Option<u8>,
    decoding: Decoding,
    frames: bool,
    out: &mut dyn Write,
) -> Result<(), Error> {
    let t_teacher = agent.spec()?.t_teacher();
    let total = maze_rollout_decoded(agent, seed, task, decoding, &mut |event| {
        write_trace_event(out, seed, t_teacher, decoding, frames, &event)
    })?;
    write_trace_end(out, total)
}

/// One event of a [`maze_trace`]: the header for the start (`seed` and `t_teacher` are
/// named in it), a `teacher` line, or a `step` line; with `frames`, the maze after the
/// start and after every step. The web page writes its episodes' traces with this too.
pub fn write_trace_event(
    out: &mut dyn Write,
    seed: u64,
    t_teacher: u32,
    decoding: Decoding,
    frames: bool,
    event: &MazeEvent<'_>,
) -> Result<(), Error> {
    match *event {
        MazeEvent::Start(state) => {
            write!(
                out,
                "# hgr maze-trace v1 size={}x{} task={} seed={seed} t_teacher={t_teacher} step_limit={}",
                state.width(),
                state.height(),
                state.task().number(),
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
}

/// The last line of a [`maze_trace`]: the episode's return, as bits.
pub fn write_trace_end(out: &mut dyn Write, total: f32) -> Result<(), Error> {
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
