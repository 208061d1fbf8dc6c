//! A fixed-size byte form of [`State`], for checkpoints: the trainer saves every
//! environment mid-episode and must get back exactly the state it had.
//!
//! Decoding checks every field, so bytes that no generated or parsed state (nor any state
//! stepped from one) can have come back as [`Error::MazeBytes`] naming the offset, never as a
//! state that breaks the model's invariants (an agent inside a wall, a cell off the map).
//!
//! Layout, [`STATE_BYTES`] bytes (integers little-endian):
//!
//! | offset | size | field |
//! | --- | --- | --- |
//! | 0 | 1 | format version, [`STATE_FORMAT`] |
//! | 1 | 1 | width W (5..=12) |
//! | 2 | 1 | height H (5..=12) |
//! | 3 | 1 | task (1, 2, 3) |
//! | 4 | 2 | step limit (at least the task's minimum) |
//! | 6 | 2 | steps taken (at most the step limit) |
//! | 8 | 1 | flags: bit 0 the agent holds the key, bit 1 the episode is done |
//! | 9 | 1 | agent x |
//! | 10 | 1 | agent y |
//! | 11 | 1 | closed door cell `x·H + y`, or 255 for none |
//! | 12 | 1 | goal cell, or 255 |
//! | 13 | 1 | key cell while on the map, or 255 |
//! | 14 | 18 | block set: bit `c % 8` of byte `c / 8` is cell `c` (144 cells) |
use super::{Board, Error, MAX_CELLS, NONE, State, Task};

/// Length of [`State::to_bytes`].
pub const STATE_BYTES: usize = 32;
/// The format version in byte 0.
pub const STATE_FORMAT: u8 = 1;

const BLOCKS_AT: usize = 14;
const BLOCK_BYTES: usize = MAX_CELLS / 8;
const _: () = assert!(BLOCKS_AT + BLOCK_BYTES == STATE_BYTES && MAX_CELLS.is_multiple_of(8));

const HOLDING_KEY: u8 = 1;
const DONE: u8 = 2;

fn bad(offset: usize, reason: &'static str) -> Error {
    Error::MazeBytes { offset, reason }
}

impl State {
    /// The state as [`STATE_BYTES`] bytes (layout in the module doc).
    #[must_use]
    pub fn to_bytes(&self) -> [u8; STATE_BYTES] {
        let mut out = [0u8; STATE_BYTES];
        out[0] = STATE_FORMAT;
        out[1] = self.board.width;
        out[2] = self.board.height;
        out[3] = self.task.number();
        out[4..6].copy_from_slice(&self.step_limit.to_le_bytes());
        out[6..8].copy_from_slice(&self.steps.to_le_bytes());
        out[8] = (u8::from(self.holding_key) * HOLDING_KEY) | (u8::from(self.done) * DONE);
        out[9] = self.agent_x;
        out[10] = self.agent_y;
        out[11] = self.board.door;
        out[12] = self.board.goal;
        out[13] = self.board.key;
        for cell in 0..MAX_CELLS {
            if self.is_block_cell(cell as u8) {
                out[BLOCKS_AT + cell / 8] |= 1 << (cell % 8);
            }
        }
        out
    }

    /// The state [`State::to_bytes`] wrote. Anything else, a wrong length, an unknown
    /// version, a field out of range or a combination the rules cannot reach (the agent on
    /// a block or a closed door, two objects on one cell, a held key still on the map, a
    /// step counter past the limit, an episode at its limit not marked done) is
    /// [`Error::MazeBytes`].
    pub fn from_bytes(bytes: &[u8]) -> Result<State, Error> {
        if bytes.len() != STATE_BYTES {
            return Err(bad(bytes.len(), "maze state must be exactly 32 bytes"));
        }
        if bytes[0] != STATE_FORMAT {
            return Err(bad(0, "unknown maze state format version"));
        }
        let (width, height) = (bytes[1], bytes[2]);
        let size_ok = |n: u8| (super::MIN_SIZE..=super::MAX_SIZE).contains(&usize::from(n));
        if !size_ok(width) {
            return Err(bad(1, "width outside 5..=12"));
        }
        if !size_ok(height) {
            return Err(bad(2, "height outside 5..=12"));
        }
        let task = Task::try_from(bytes[3]).map_err(|_| bad(3, "task is not 1, 2 or 3"))?;
        let step_limit = u16::from_le_bytes([bytes[4], bytes[5]]);
        if step_limit < task.min_steps() {
            return Err(bad(4, "step limit below the task's shortest solution"));
        }
        let steps = u16::from_le_bytes([bytes[6], bytes[7]]);
        if steps > step_limit {
            return Err(bad(6, "steps taken exceed the step limit"));
        }
        let flags = bytes[8];
        if flags & !(HOLDING_KEY | DONE) != 0 {
            return Err(bad(8, "unknown flag bits"));
        }
        let done = flags & DONE != 0;
        // Only a step ends an episode, and a step both counts and ends it at the limit.
        if done && steps == 0 {
            return Err(bad(8, "an episode with no steps cannot be done"));
        }
        if !done && steps == step_limit {
            return Err(bad(8, "an episode at its step limit must be done"));
        }
        let cells = width * height;
        let mut blocks = [0u64; 4];
        for (i, &b) in bytes[BLOCKS_AT..].iter().enumerate() {
            for bit in 0..8 {
                if b >> bit & 1 == 1 {
                    let cell = i * 8 + bit;
                    if cell >= usize::from(cells) {
                        return Err(bad(BLOCKS_AT + i, "a block lies off the map"));
                    }
                    blocks[cell / 64] |= 1 << (cell % 64);
                }
            }
        }
        let state = State {
            board: Board {
                blocks,
                width,
                height,
                door: bytes[11],
                goal: bytes[12],
                key: bytes[13],
            },
            task,
            agent_x: bytes[9],
            agent_y: bytes[10],
            holding_key: flags & HOLDING_KEY != 0,
            done,
            steps,
            step_limit,
        };
        if state.agent_x >= width {
            return Err(bad(9, "agent x off the map"));
        }
        if state.agent_y >= height {
            return Err(bad(10, "agent y off the map"));
        }
        let objects = [
            (11, state.board.door),
            (12, state.board.goal),
            (13, state.board.key),
        ];
        for (offset, cell) in objects {
            if cell == NONE {
                continue;
            }
            if cell >= cells {
                return Err(bad(offset, "object cell off the map"));
            }
            if state.is_block_cell(cell) {
                return Err(bad(offset, "object on a block"));
            }
        }
        for (i, &(offset, a)) in objects.iter().enumerate() {
            if a != NONE && objects[..i].iter().any(|&(_, b)| b == a) {
                return Err(bad(offset, "two objects on one cell"));
            }
        }
        let agent = state.cell(state.agent_x, state.agent_y);
        if state.is_block_cell(agent) {
            return Err(bad(9, "agent on a block"));
        }
        if agent == state.board.door {
            return Err(bad(9, "agent on the closed door"));
        }
        if state.holding_key && state.board.key != NONE {
            return Err(bad(
                8,
                "the agent holds the key and the key lies on the map",
            ));
        }
        Ok(state)
    }
}
