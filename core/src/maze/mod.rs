//! The MazeBase Key-Door model of the paper's discrete experiments (Section IV-A), with no heap.
//!
//! A grid of `W × H` cells (`5..=12` each; the paper uses 7×7 and 9×9). Cell `(x, y)` has
//! `x` growing to the right and `y` growing upwards ([`Action::Up`] is `y + 1`); its index is
//! `cell = x·H + y`, so the observation index of channel `c` is `cell·7 + c` (x-major).
//!
//! - [`Config`]: size, task and step limit, validated once.
//! - [`State`]: the whole episode state, a 56-byte `Copy` value. Snapshot and restore (the
//!   relay and the monitor's reset) are plain copies; [`State::matches`] is the self-play
//!   distance `D(s, s*) ≤ ε` with `ε = 0`, i.e. equal observations.
//! - [`State::step`]: the rules. [`State::generate`]: seeded layouts.
//! - [`State::observe_dense`] and [`State::observe_active`] (into an [`ActiveIndices`]
//!   buffer): the binary observation, dense or as ascending active indices.
//! - [`State::render`] and [`State::parse`]: the ASCII map for people and for tests.
//! - [`State::to_bytes`] and [`State::from_bytes`]: a checked fixed-size byte form, for
//!   checkpoints.
//!
//! # Rules
//! A move into a block or off the map does nothing (the step still counts). The door cell is
//! impassable without the key; stepping onto it with the key opens it for good. `pick` on the
//! key's cell takes the key off the map; the agent holds it for the rest of the episode.
//! `stop` ends the episode. The reward is 1 on the step that completes the task, else 0; the
//! episode ends there, on `stop`, or when the step counter reaches the step limit. Stepping a
//! finished episode is [`Error::MazeEpisodeOver`].
//!
//! # Decisions the design leaves open
//! - **The door channel marks a closed door.** Once opened, the door cell is plain floor in
//!   the observation (and in the ASCII map). So an opened and a closed door look different,
//!   and two reachable states with equal observations behave the same: the agent keeps the
//!   key, which is all a closed door asks for. [`State::matches`] is therefore a true state
//!   comparison up to the step counter.
//! - **The agent's side is random.** In Tasks 2 and 3 a fair coin puts the agent and the key
//!   in the room left or right of the wall; the goal (Task 3) is in the other room. Both rooms
//!   are open rectangles at least one column wide, so the key is always reachable and the
//!   door is always reachable from the key.
//! - **How positions are drawn** (see [`State::generate_with`] for the exact order): integers
//!   only, through [`crate::rng::Pcg32::below`]; the second object of a room is
//!   drawn among the room's cells minus the first, so objects are distinct without
//!   rejection. A layout whose shortest solution exceeds the step limit is drawn again (up to [`LAYOUT_ATTEMPTS`]
//!   times); if every attempt fails, which only a step limit far below the default can
//!   cause, the last wall is kept and the objects are put next to each other and the door,
//!   which is solvable in the task's minimum number of steps ([`Task::min_steps`]), and
//!   [`Config`] refuses limits below that minimum. So every generated maze is solvable within
//!   its step limit.
//! - **Task 1 has no blocks**: the one room is the whole map, whose edge is the wall.
//! - **Corner cells** carry only the `corner` feature; generated walls never touch them
//!   (`x_w ∈ [1, W−2]`), and parsed maps may put any glyph there.
use crate::Error;

mod ascii;
mod bytes;
mod generate;
mod obs;

pub use bytes::{STATE_BYTES, STATE_FORMAT};
pub use generate::{LAYOUT_ATTEMPTS, LAYOUT_STREAM, TRAINING_SEED_BIT};
pub use obs::{ActiveIndices, MAX_ACTIVE};

/// Smallest allowed width or height.
pub const MIN_SIZE: usize = 5;
/// Largest allowed width or height.
pub const MAX_SIZE: usize = 12;
/// Number of feature channels per cell.
pub const CHANNELS: usize = 7;
/// Largest number of cells (`MAX_SIZE²`).
pub const MAX_CELLS: usize = MAX_SIZE * MAX_SIZE;
/// Largest observation length (`MAX_CELLS × CHANNELS`).
pub const MAX_OBS_LEN: usize = MAX_CELLS * CHANNELS;
/// Number of actions.
pub const N_ACTIONS: usize = 6;
/// The default step limit: 8 teacher decisions × `t_teacher` 5.
pub const DEFAULT_STEP_LIMIT: u16 = 40;

/// "No cell": an absent key, goal or door. Larger than any cell index (at most 143).
const NONE: u8 = u8::MAX;

/// The feature channels of a cell, in observation order.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Channel {
    /// The agent stands here.
    Agent = 0,
    /// A wall cell.
    Block = 1,
    /// One of the four corner cells of the map.
    Corner = 2,
    /// The closed door.
    Door = 3,
    /// The goal (Tasks 1 and 3).
    Goal = 4,
    /// The key, while it lies on the map.
    Key = 5,
    /// Set on the agent's cell while it holds the key.
    PickedKey = 6,
}

impl Channel {
    /// All channels in observation order.
    pub const ALL: [Channel; CHANNELS] = [
        Channel::Agent,
        Channel::Block,
        Channel::Corner,
        Channel::Door,
        Channel::Goal,
        Channel::Key,
        Channel::PickedKey,
    ];

    /// The channel's name as the design writes it (`"picked_key"`, say).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Channel::Agent => "agent",
            Channel::Block => "block",
            Channel::Corner => "corner",
            Channel::Door => "door",
            Channel::Goal => "goal",
            Channel::Key => "key",
            Channel::PickedKey => "picked_key",
        }
    }
}

/// The six actions, in head order.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Action {
    /// `y + 1`.
    Up = 0,
    /// `y − 1`.
    Down = 1,
    /// `x − 1`.
    Left = 2,
    /// `x + 1`.
    Right = 3,
    /// Pick up the key if the agent stands on it.
    Pick = 4,
    /// End the episode (the monitor's STOP).
    Stop = 5,
}

impl Action {
    /// All actions in head order.
    pub const ALL: [Action; N_ACTIONS] = [
        Action::Up,
        Action::Down,
        Action::Left,
        Action::Right,
        Action::Pick,
        Action::Stop,
    ];

    /// The action's name (`"up"`, …, `"stop"`).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Action::Up => "up",
            Action::Down => "down",
            Action::Left => "left",
            Action::Right => "right",
            Action::Pick => "pick",
            Action::Stop => "stop",
        }
    }

    /// The action called `name` (as [`Action::name`] writes it), if any.
    #[must_use]
    pub fn from_name(name: &str) -> Option<Action> {
        Action::ALL.into_iter().find(|a| a.name() == name)
    }
}

impl TryFrom<u8> for Action {
    type Error = Error;

    fn try_from(index: u8) -> Result<Self, Error> {
        Action::try_from(usize::from(index))
    }
}

impl TryFrom<usize> for Action {
    type Error = Error;

    /// The action with head index `index` (what [`crate::heads::greedy`] returns).
    fn try_from(index: usize) -> Result<Self, Error> {
        Action::ALL
            .get(index)
            .copied()
            .ok_or(Error::MazeAction { index })
    }
}

/// The three tasks of the paper.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Task {
    /// Task 1: one room; done when the agent stands on the goal.
    OneRoom = 1,
    /// Task 2: a wall with a door, the key on the agent's side; done when the door opens.
    OpenDoor = 2,
    /// Task 3: as Task 2 with the goal behind the door; done when the agent stands on it.
    DoorGoal = 3,
}

impl Task {
    /// The task's number (1, 2 or 3).
    #[must_use]
    pub const fn number(self) -> u8 {
        self as u8
    }

    /// The fewest steps any layout of this task can be solved in: 1 move to the goal (Task 1);
    /// a move to the key, `pick`, a move onto the door (Task 2); and one more move to the goal
    /// (Task 3). Step limits below it are refused.
    #[must_use]
    pub const fn min_steps(self) -> u16 {
        match self {
            Task::OneRoom => 1,
            Task::OpenDoor => 3,
            Task::DoorGoal => 4,
        }
    }
}

impl TryFrom<u8> for Task {
    type Error = Error;

    fn try_from(task: u8) -> Result<Self, Error> {
        match task {
            1 => Ok(Task::OneRoom),
            2 => Ok(Task::OpenDoor),
            3 => Ok(Task::DoorGoal),
            _ => Err(Error::MazeTask { task }),
        }
    }
}

/// A validated maze configuration: size, task and step limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Config {
    width: u8,
    height: u8,
    task: Task,
    step_limit: u16,
}

impl Config {
    /// A `width × height` maze of task `task` (1, 2 or 3) with the default step limit (40).
    pub fn new(width: usize, height: usize, task: u8) -> Result<Config, Error> {
        let task = Task::try_from(task)?;
        Config::with_task(width, height, task)
    }

    /// As [`Config::new`] with an already typed task.
    pub fn with_task(width: usize, height: usize, task: Task) -> Result<Config, Error> {
        let ok = |n: usize| (MIN_SIZE..=MAX_SIZE).contains(&n);
        if !ok(width) || !ok(height) {
            return Err(Error::MazeSize { width, height });
        }
        // Both fit in a u8: checked just above.
        Ok(Config {
            width: width as u8,
            height: height as u8,
            task,
            step_limit: DEFAULT_STEP_LIMIT,
        })
    }

    /// The same configuration with another step limit; it must be at least
    /// [`Task::min_steps`], so that every generated layout stays solvable.
    pub fn with_step_limit(self, step_limit: u16) -> Result<Config, Error> {
        let minimum = self.task.min_steps();
        if step_limit < minimum {
            return Err(Error::MazeStepLimit {
                limit: step_limit,
                minimum,
            });
        }
        Ok(Config { step_limit, ..self })
    }

    /// Width W.
    #[must_use]
    pub const fn width(self) -> usize {
        self.width as usize
    }

    /// Height H.
    #[must_use]
    pub const fn height(self) -> usize {
        self.height as usize
    }

    /// The task.
    #[must_use]
    pub const fn task(self) -> Task {
        self.task
    }

    /// The step limit.
    #[must_use]
    pub const fn step_limit(self) -> u16 {
        self.step_limit
    }

    /// Observation length `W·H·7`.
    #[must_use]
    pub const fn obs_len(self) -> usize {
        self.width() * self.height() * CHANNELS
    }
}

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// 1 on the step that completes the task, else 0.
    pub reward: f32,
    /// The episode has ended (completed, `stop`, or the step limit).
    pub done: bool,
    /// This step completed the task.
    pub completed: bool,
}

/// Everything in the observation but the agent: the map and the objects on it.
///
/// Kept together, in a fixed layout, because [`ActiveIndices`] caches the observation's
/// indices for one `Board` and compares it on every step; with `repr(C)` and the bytes
/// adjacent, that comparison compiles to a few wide loads.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Board {
    /// Bit `cell` of the 256-bit set is a block. Four words, so that `cell >> 6` of a `u8`
    /// cell indexes it without a bounds check.
    blocks: [u64; 4],
    width: u8,
    height: u8,
    /// The closed door's cell, or [`NONE`] (no door, or opened).
    door: u8,
    /// The goal's cell, or [`NONE`] (Task 2).
    goal: u8,
    /// The key's cell while it lies on the map, else [`NONE`].
    key: u8,
}

impl Board {
    /// No board: width 0, so it equals no real one (an empty cache).
    const NONE: Board = Board {
        blocks: [0; 4],
        width: 0,
        height: 0,
        door: NONE,
        goal: NONE,
        key: NONE,
    };
}

/// The whole state of an episode: layout, positions, key and door, step counter.
///
/// A small `Copy` value (56 bytes), so a snapshot is `let snap = state;` and a restore
/// `state = snap;`. `PartialEq` compares everything, the step counter included;
/// [`State::matches`] compares what the agent observes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct State {
    board: Board,
    task: Task,
    agent_x: u8,
    agent_y: u8,
    holding_key: bool,
    done: bool,
    steps: u16,
    step_limit: u16,
}

impl State {
    /// An empty map of the configuration: no blocks, agent at `(0, 0)`, nothing else.
    /// Generation and parsing start from it.
    const fn empty(config: Config) -> State {
        State {
            board: Board {
                blocks: [0; 4],
                width: config.width,
                height: config.height,
                door: NONE,
                goal: NONE,
                key: NONE,
            },
            task: config.task,
            agent_x: 0,
            agent_y: 0,
            holding_key: false,
            done: false,
            steps: 0,
            step_limit: config.step_limit,
        }
    }

    /// The cell index `x·H + y` of `(x, y)`.
    #[inline]
    const fn cell(&self, x: u8, y: u8) -> u8 {
        x * self.board.height + y
    }

    /// `(x, y)` of a cell index.
    #[inline]
    const fn xy(&self, cell: u8) -> (u8, u8) {
        (cell / self.board.height, cell % self.board.height)
    }

    #[inline]
    const fn is_block_cell(&self, cell: u8) -> bool {
        (self.board.blocks[(cell >> 6) as usize] >> (cell & 63)) & 1 == 1
    }

    const fn set_block(&mut self, cell: u8) {
        self.board.blocks[(cell >> 6) as usize] |= 1 << (cell & 63);
    }

    const fn opt_xy(&self, cell: u8) -> Option<(usize, usize)> {
        if cell == NONE {
            None
        } else {
            let (x, y) = self.xy(cell);
            Some((x as usize, y as usize))
        }
    }

    /// The configuration this state was made with.
    #[must_use]
    pub const fn config(&self) -> Config {
        Config {
            width: self.board.width,
            height: self.board.height,
            task: self.task,
            step_limit: self.step_limit,
        }
    }

    /// Width W.
    #[must_use]
    pub const fn width(&self) -> usize {
        self.board.width as usize
    }

    /// Height H.
    #[must_use]
    pub const fn height(&self) -> usize {
        self.board.height as usize
    }

    /// The task.
    #[must_use]
    pub const fn task(&self) -> Task {
        self.task
    }

    /// Observation length `W·H·7`.
    #[must_use]
    pub const fn obs_len(&self) -> usize {
        self.config().obs_len()
    }

    /// The agent's `(x, y)`.
    #[must_use]
    pub const fn agent(&self) -> (usize, usize) {
        (self.agent_x as usize, self.agent_y as usize)
    }

    /// The key's `(x, y)` while it lies on the map.
    #[must_use]
    pub const fn key(&self) -> Option<(usize, usize)> {
        self.opt_xy(self.board.key)
    }

    /// The goal's `(x, y)`, if the map has one.
    #[must_use]
    pub const fn goal(&self) -> Option<(usize, usize)> {
        self.opt_xy(self.board.goal)
    }

    /// The door's `(x, y)` while it is closed.
    #[must_use]
    pub const fn closed_door(&self) -> Option<(usize, usize)> {
        self.opt_xy(self.board.door)
    }

    /// The agent holds the key.
    #[must_use]
    pub const fn holding_key(&self) -> bool {
        self.holding_key
    }

    /// `(x, y)` is a block. Cells off the map are not.
    #[must_use]
    pub const fn is_block(&self, x: usize, y: usize) -> bool {
        x < self.width() && y < self.height() && self.is_block_cell(self.cell(x as u8, y as u8))
    }

    /// `(x, y)` is one of the four corner cells.
    #[must_use]
    pub const fn is_corner(&self, x: usize, y: usize) -> bool {
        (x == 0 || x + 1 == self.width()) && (y == 0 || y + 1 == self.height())
    }

    /// Steps taken in this episode.
    #[must_use]
    pub const fn steps(&self) -> u16 {
        self.steps
    }

    /// The step limit.
    #[must_use]
    pub const fn step_limit(&self) -> u16 {
        self.step_limit
    }

    /// The episode has ended.
    #[must_use]
    pub const fn is_done(&self) -> bool {
        self.done
    }

    /// Starts a new episode from this state (step counter 0, not done), keeping the layout,
    /// the positions and the key and door. For the relay, which continues from a reached
    /// state.
    pub const fn restart(&mut self) {
        self.steps = 0;
        self.done = false;
    }

    /// `D(s, s*) ≤ ε` with `ε = 0`: the two observations are equal. Compares the fields the
    /// observation is made of (size, blocks, agent, held key, key, goal, closed door), each
    /// stored in one canonical form, so this is exactly dense-vector equality without
    /// building either vector. The step counter is not observed and not compared.
    #[must_use]
    pub fn matches(&self, other: &State) -> bool {
        self.board == other.board
            && self.agent_x == other.agent_x
            && self.agent_y == other.agent_y
            && self.holding_key == other.holding_key
    }

    /// Which actions can have an effect here (indexed by `Action as usize`): a move onto a
    /// cell of the map that is not a block, and not the closed door unless the agent holds
    /// the key; `pick` on the key's cell; `stop` always. Every other action leaves the state
    /// as it was (only the step counter moves). Read off what the observation shows, so a
    /// deployed agent's environment can give it as an action mask
    /// ([`crate::heads::greedy_among`]).
    #[must_use]
    pub fn effective_actions(&self) -> [bool; N_ACTIONS] {
        let (x, y) = (self.agent_x, self.agent_y);
        let (w, h) = (self.board.width, self.board.height);
        let enterable = |x: u8, y: u8| {
            let cell = self.cell(x, y);
            !self.is_block_cell(cell) && (cell != self.board.door || self.holding_key)
        };
        let mut out = [false; N_ACTIONS];
        out[Action::Up as usize] = y + 1 < h && enterable(x, y + 1);
        out[Action::Down as usize] = y > 0 && enterable(x, y - 1);
        out[Action::Left as usize] = x > 0 && enterable(x - 1, y);
        out[Action::Right as usize] = x + 1 < w && enterable(x + 1, y);
        out[Action::Pick as usize] = self.board.key != NONE && self.board.key == self.cell(x, y);
        out[Action::Stop as usize] = true;
        out
    }

    /// Applies one action (see the module doc for the rules).
    #[inline]
    pub fn step(&mut self, action: Action) -> Result<Transition, Error> {
        if self.done {
            return Err(Error::MazeEpisodeOver);
        }
        let (x, y) = (self.agent_x, self.agent_y);
        let completed = match action {
            Action::Up if y + 1 < self.board.height => self.enter(x, y + 1),
            Action::Down if y > 0 => self.enter(x, y - 1),
            Action::Left if x > 0 => self.enter(x - 1, y),
            Action::Right if x + 1 < self.board.width => self.enter(x + 1, y),
            Action::Pick => {
                if self.board.key == self.cell(x, y) {
                    self.board.key = NONE;
                    self.holding_key = true;
                }
                false
            }
            // A move off the map, or stop.
            _ => false,
        };
        self.steps += 1;
        self.done = completed || action == Action::Stop || self.steps >= self.step_limit;
        Ok(Transition {
            reward: if completed { 1.0 } else { 0.0 },
            done: self.done,
            completed,
        })
    }

    /// Moves the agent onto `(x, y)` (on the map) if the cell lets it; returns whether that
    /// completed the task.
    #[inline]
    fn enter(&mut self, x: u8, y: u8) -> bool {
        let cell = self.cell(x, y);
        if self.is_block_cell(cell) {
            return false;
        }
        let mut opened = false;
        if cell == self.board.door {
            if !self.holding_key {
                return false;
            }
            self.board.door = NONE;
            opened = true;
        }
        self.agent_x = x;
        self.agent_y = y;
        match self.task {
            Task::OpenDoor => opened,
            Task::OneRoom | Task::DoorGoal => cell == self.board.goal,
        }
    }

    /// A copy of the state (the relay's and the monitor's snapshot).
    #[must_use]
    pub const fn snapshot(&self) -> State {
        *self
    }

    /// Puts a snapshot back.
    pub const fn restore(&mut self, snapshot: &State) {
        *self = *snapshot;
    }
}
