//! MazeBase as the trainer's environments see it: the sparse observation form samples
//! carry, and the maze as a game environment ([`GameEnv`]) for pretraining.
use hgr_core::maze::{self, Action, ActiveIndices, State};
use hgr_core::rng::Pcg32;

use crate::env::GameEnv;

/// Most active indices a generated MazeBase observation has (12×12 Task 3: 11 wall blocks,
/// 4 corners, agent, door, goal, key, picked key), with room to spare.
pub const ACTIVE_CAP: usize = 32;

/// A sparse observation stored inline in a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SparseObs {
    active: [u16; ACTIVE_CAP],
    len: u8,
}

crate::wire_struct!(SparseObs { active, len });

impl SparseObs {
    /// Copies an observation; `None` if it has more than [`ACTIVE_CAP`] active indices.
    pub fn new(active: &[u16]) -> Option<SparseObs> {
        if active.len() > ACTIVE_CAP {
            return None;
        }
        let mut out = SparseObs {
            active: [0; ACTIVE_CAP],
            len: active.len() as u8,
        };
        out.active[..active.len()].copy_from_slice(active);
        Some(out)
    }

    /// From an observation buffer; an error naming the count if it does not fit.
    pub fn from_buffer(obs: &ActiveIndices) -> Result<SparseObs, String> {
        SparseObs::new(obs.as_slice()).ok_or_else(|| {
            format!(
                "observation has {} active indices, more than the {ACTIVE_CAP} a sample holds",
                obs.len()
            )
        })
    }

    /// The active indices, ascending.
    pub fn as_slice(&self) -> &[u16] {
        &self.active[..usize::from(self.len)]
    }
}

/// A maze in the pretraining game: the current state, the stream fresh layouts are drawn
/// from, and the observation buffer.
#[derive(Debug, Clone)]
pub struct MazeGame {
    maze: maze::Config,
    rng: Pcg32,
    state: State,
    obs: ActiveIndices,
    /// Every "fresh" state is this one instead of a random layout (scripted tests).
    fixed_start: Option<State>,
}

impl MazeGame {
    /// A game environment for `maze`, drawing fresh layouts from `rng`.
    pub fn new(maze: maze::Config, rng: Pcg32) -> Self {
        MazeGame {
            maze,
            rng,
            state: State::generate(maze, 0),
            obs: ActiveIndices::new(),
            fixed_start: None,
        }
    }

    /// Makes every fresh state a copy of `state`.
    pub fn set_fixed_start(&mut self, state: State) {
        self.fixed_start = Some(state);
    }

    /// The stream fresh layouts come from.
    pub fn rng(&self) -> Pcg32 {
        self.rng
    }

    /// Replaces the layout stream (from a checkpoint).
    pub fn set_rng(&mut self, rng: Pcg32) {
        self.rng = rng;
    }

    /// A fresh random training layout (or the fixed start).
    pub fn fresh_state(&mut self) -> State {
        if let Some(state) = self.fixed_start {
            return state;
        }
        State::generate_training(self.maze, &mut self.rng)
    }
}

impl GameEnv for MazeGame {
    type Obs = SparseObs;
    type Action = u8;
    type Snapshot = State;
    /// MazeBase has no death.
    const DEATH_REWARD: f32 = 0.0;

    #[inline(always)]
    fn is_stop(action: &u8) -> bool {
        *action == Action::Stop as u8
    }

    #[inline(always)]
    fn fresh(&mut self) -> Result<State, String> {
        Ok(self.fresh_state())
    }

    #[inline(always)]
    fn restore(&mut self, s: &State) {
        self.state = *s;
        self.state.restart();
    }

    #[inline(always)]
    fn snapshot(&self) -> State {
        self.state
    }

    #[inline(always)]
    fn observe(&mut self) -> Result<SparseObs, String> {
        self.state.observe_active(&mut self.obs);
        SparseObs::from_buffer(&self.obs)
    }

    /// Moves the agent, ignoring the task's completion and the step limit (pretraining
    /// plays on past both). Never dies.
    #[inline(always)]
    fn step(&mut self, action: &u8) -> Result<bool, String> {
        let action = Action::try_from(*action).map_err(|e| e.to_string())?;
        self.state.step(action).map_err(|e| e.to_string())?;
        self.state.restart();
        Ok(false)
    }

    /// Exact match (ε = 0).
    #[inline(always)]
    fn reached(&self, target: &State, _target_obs: &SparseObs) -> bool {
        self.state.matches(target)
    }
}

/// A checkpoint's record of the maze (to refuse another run's checkpoint, and to check a
/// `student_from` source's map).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct MazeFile {
    /// Task 1–3.
    pub task: u8,
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
    /// Step limit.
    pub step_limit: u16,
}

impl MazeFile {
    /// The record of `c`.
    pub fn of(c: &maze::Config) -> Self {
        MazeFile {
            task: c.task().number(),
            width: c.width(),
            height: c.height(),
            step_limit: c.step_limit(),
        }
    }

    /// The maze the record describes.
    pub fn config(&self) -> Result<maze::Config, String> {
        maze::Config::new(self.width, self.height, self.task)
            .and_then(|c| c.with_step_limit(self.step_limit))
            .map_err(|e| e.to_string())
    }
}
