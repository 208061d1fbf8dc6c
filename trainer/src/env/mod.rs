//! The environments the algorithms train on, and the traits the algorithms see them
//! through.
//!
//! - [`maze`]: MazeBase (the core's rules) with its sparse observation form.
//! - [`ant`]: the MuJoCo ant and AntGather (paper IV-B); the only user of MuJoCo.
#[cfg(feature = "ant")]
pub mod ant;
pub mod maze;

/// An environment as the monitor–student game of pretraining sees it
/// ([`crate::algo::game`]): a state to observe, move, save and go back to, a way to draw a
/// fresh start, and the game's success test.
pub trait GameEnv {
    /// The student's observation (MazeBase: sparse indices; the ant: its 125 values).
    type Obs: Copy;
    /// One action (MazeBase: an index; the ant: one bin per joint).
    type Action: Copy;
    /// A saved state the game goes back to (round starts, the relay).
    type Snapshot: Clone;
    /// Reward of a move that kills the agent (the ant's −10; never paid on MazeBase).
    const DEATH_REWARD: f32;

    /// Whether `action` is STOP (MazeBase's `stop`; the ant has none).
    fn is_stop(action: &Self::Action) -> bool;
    /// Draws a fresh start from the environment's own stream and returns it (the current
    /// state is then undefined until [`GameEnv::restore`]).
    fn fresh(&mut self) -> Result<Self::Snapshot, String>;
    /// Goes back to `s`.
    fn restore(&mut self, s: &Self::Snapshot);
    /// The current state.
    fn snapshot(&self) -> Self::Snapshot;
    /// The current observation.
    fn observe(&mut self) -> Result<Self::Obs, String>;
    /// One move; whether the agent died.
    fn step(&mut self, action: &Self::Action) -> Result<bool, String>;
    /// Whether the current state reaches the target (saved as `target`, observed as
    /// `target_obs`): exact match on MazeBase, torso x-y within ε on the ant.
    fn reached(&self, target: &Self::Snapshot, target_obs: &Self::Obs) -> bool;
    /// How far the current state is from the target, in the success test's unit (the ant:
    /// metres of torso x-y), for the game's progress reward; `None` where the test is an
    /// exact match (MazeBase).
    fn target_distance(&self, _target: &Self::Snapshot, _target_obs: &Self::Obs) -> Option<f32> {
        None
    }
}
