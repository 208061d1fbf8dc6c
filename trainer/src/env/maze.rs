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

/// Its count, then only the active indices: the rest of the array is zeros (every
/// constructor goes through [`SparseObs::new`]), and decodes as zeros.
impl crate::engine::wire::Wire for SparseObs {
    fn put(&self, out: &mut Vec<u8>) {
        out.push(self.len);
        for v in self.as_slice() {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    fn take(inp: &mut &[u8]) -> Result<Self, crate::engine::wire::WireError> {
        use crate::engine::wire::WireError;
        let (&len, rest) = inp.split_first().ok_or(WireError("it ends early"))?;
        let n = usize::from(len);
        if n > ACTIVE_CAP {
            return Err(WireError("an observation with too many active indices"));
        }
        let body = rest.get(..2 * n).ok_or(WireError("it ends early"))?;
        let mut active = [0u16; ACTIVE_CAP];
        for (a, b) in active.iter_mut().zip(body.chunks_exact(2)) {
            *a = u16::from_le_bytes([b[0], b[1]]);
        }
        *inp = &rest[2 * n..];
        Ok(SparseObs { active, len })
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::wire::Wire;

    #[test]
    fn a_sparse_observation_crosses_the_wire_bit_for_bit() {
        for active in [&[][..], &[3, 17, 400], &[7; ACTIVE_CAP]] {
            let obs = SparseObs::new(active).unwrap();
            let mut bytes = Vec::new();
            obs.put(&mut bytes);
            assert_eq!(bytes.len(), 1 + 2 * active.len(), "only the active indices");
            let mut inp = &bytes[..];
            assert_eq!(SparseObs::take(&mut inp).unwrap(), obs);
            assert!(inp.is_empty());
            for cut in 0..bytes.len() {
                assert!(SparseObs::take(&mut &bytes[..cut]).is_err(), "prefix {cut}");
            }
        }
        // A count past the capacity is refused, not read.
        assert!(SparseObs::take(&mut &[ACTIVE_CAP as u8 + 1, 0, 0][..]).is_err());
    }
}
