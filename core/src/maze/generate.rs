//! Seeded layout generation: the wall, the door and the start positions of Tasks 1–3.
//!
//! Integer arithmetic only, every draw through [`Pcg32::below`], so a seed gives the same
//! layout on every target. Resets are frequent (random actions stop an episode after six
//! steps on average), so a room cell becomes `(x, y)` by a reciprocal multiply rather than
//! a division, and the wall is written as one bit mask. Rooms are open rectangles, so the shortest solution of a drawn
//! layout is a sum of Manhattan distances; a layout whose solution does not fit the step
//! limit is drawn again.
use super::{Config, MAX_CELLS, MAX_SIZE, MIN_SIZE, State, Task};
use crate::rng::Pcg32;

/// The PCG32 stream [`State::generate`] draws a seed's layout from (`"maze"` in ASCII).
pub const LAYOUT_STREAM: u64 = 0x6d61_7a65;

/// How many layouts [`State::generate_with`] draws before it falls back to the compact
/// layout that is solvable in [`Task::min_steps`].
pub const LAYOUT_ATTEMPTS: u32 = 64;

/// `|a − b|` of two coordinates.
const fn dist(a: u8, b: u8) -> u16 {
    a.abs_diff(b) as u16
}

/// `⌊2¹⁶ / h⌋ + 1` for every height: `(r · RECIP[h]) >> 16` is `r / h` for every cell
/// number `r < 144` and `h ≤ 12`, since the error term `r / 2¹⁶` stays below `1 / h` (checked
/// exhaustively at compile time below).
const RECIP: [u32; 16] = {
    let mut t = [0; 16];
    let mut h = 1;
    while h < 16 {
        t[h] = (1 << 16) / h as u32 + 1;
        h += 1;
    }
    t
};

/// `(r / h, r % h)` for a room-local cell number `r < 144`, without a division.
#[inline]
const fn split(r: u32, h: u8) -> (u8, u8) {
    let x = (r * RECIP[(h & 15) as usize]) >> 16;
    (x as u8, (r - x * h as u32) as u8)
}

// The compiler checks `split` against `/` and `%` for every cell of every allowed height.
const _: () = {
    let mut h = MIN_SIZE as u8;
    while h <= MAX_SIZE as u8 {
        let mut r = 0;
        while r < MAX_CELLS as u32 {
            let (x, y) = split(r, h);
            assert!(x as u32 == r / h as u32 && y as u32 == r % h as u32);
            r += 1;
        }
        h += 1;
    }
};

/// A uniform cell of the rectangle `x0..x0 + cols` × `0..h`: one draw among its cells,
/// numbered column-major.
#[inline]
fn draw_cell(rng: &mut Pcg32, x0: u8, cols: u8, h: u8) -> (u8, u8) {
    let (x, y) = split(rng.below(u32::from(cols) * u32::from(h)), h);
    (x0 + x, y)
}

/// A uniform cell of the rectangle `x0..x0 + cols` × `0..h` other than `(sx, sy)`, which lies
/// in it: a draw among the other `cols·h − 1` cells, numbered column-major.
#[inline]
fn draw_other_cell(rng: &mut Pcg32, x0: u8, cols: u8, h: u8, (sx, sy): (u8, u8)) -> (u8, u8) {
    let n = u32::from(cols) * u32::from(h);
    let skip = u32::from(sx - x0) * u32::from(h) + u32::from(sy);
    let mut r = rng.below(n - 1);
    if r >= skip {
        r += 1;
    }
    let (x, y) = split(r, h);
    (x0 + x, y)
}

/// The bit that separates training layouts from evaluation layouts: training draws every
/// layout seed with it set ([`State::generate_training`]), evaluation (`hgr-run eval`, the
/// trainer's `eval/success_rate`) only uses seeds without it, so it never meets a layout
/// training saw.
pub const TRAINING_SEED_BIT: u64 = 1 << 63;

impl State {
    /// The layout of `seed`: [`State::generate_with`] on stream [`LAYOUT_STREAM`] of the seed
    /// ([`Pcg32::for_stream`]).
    #[must_use]
    pub fn generate(config: Config, seed: u64) -> State {
        State::generate_with(config, &mut Pcg32::for_stream(seed, LAYOUT_STREAM))
    }

    /// A training layout: [`State::generate`] for a 64-bit seed drawn from `rng` (two
    /// `next_u32`, high word first) with [`TRAINING_SEED_BIT`] set.
    #[must_use]
    pub fn generate_training(config: Config, rng: &mut Pcg32) -> State {
        let seed = (u64::from(rng.next_u32()) << 32) | u64::from(rng.next_u32());
        State::generate(config, seed | TRAINING_SEED_BIT)
    }

    /// A random start state of `config`'s task, drawn from `rng`, solvable within the step
    /// limit.
    ///
    /// Every draw is [`Pcg32::below`]; a cell of a room is one draw among the room's cells,
    /// numbered column-major (as the map is), and the second object of a room one draw among
    /// the other cells. Draw order of one attempt (a retry draws it all again):
    /// - Task 1: the agent among all cells, then the goal among the others.
    /// - Tasks 2 and 3: the wall column `x_w = 1 + below(W − 2)`, the door row `below(H)`,
    ///   the agent's side `below(2)` (0: left of the wall), the agent among the side's
    ///   cells, the key among the side's other cells, then (Task 3) the goal among the
    ///   other side's cells.
    ///
    /// This order is a compatibility contract: golden fixtures elsewhere in the workspace
    /// record rollouts on these layouts.
    #[must_use]
    pub fn generate_with(config: Config, rng: &mut Pcg32) -> State {
        let mut state = State::empty(config);
        for _ in 0..LAYOUT_ATTEMPTS {
            if state.draw(rng) <= config.step_limit {
                return state;
            }
        }
        state.compact();
        state
    }

    /// Draws one layout into `self` (overwriting the previous attempt) and returns the
    /// length of its shortest solution.
    fn draw(&mut self, rng: &mut Pcg32) -> u16 {
        let config = self.config();
        *self = State::empty(config);
        let (w, h) = (self.board.width, self.board.height);
        if self.task == Task::OneRoom {
            let (ax, ay) = draw_cell(rng, 0, w, h);
            let (gx, gy) = draw_other_cell(rng, 0, w, h, (ax, ay));
            self.agent_x = ax;
            self.agent_y = ay;
            self.board.goal = self.cell(gx, gy);
            return dist(ax, gx) + dist(ay, gy);
        }
        // w ≥ 5, so the wall has at least 3 possible columns and both rooms are non-empty.
        let wall_x = 1 + rng.below(u32::from(w - 2)) as u8;
        let door_y = rng.below(u32::from(h)) as u8;
        let agent_left = rng.below(2) == 0;
        // The wall column as one bit mask at bit `x_w·H` of the block set; it spans at most
        // two of its 64-bit words.
        let column = ((1u128 << h) - 1) & !(1u128 << door_y);
        let start = u32::from(wall_x) * u32::from(h);
        let wide = column << (start & 63);
        let word = (start >> 6) as usize;
        self.board.blocks[word & 3] = wide as u64;
        self.board.blocks[(word + 1) & 3] = (wide >> 64) as u64;
        self.board.door = self.cell(wall_x, door_y);
        let left = (0, wall_x);
        let right = (wall_x + 1, w - wall_x - 1);
        let (near, far) = if agent_left {
            (left, right)
        } else {
            (right, left)
        };
        let (ax, ay) = draw_cell(rng, near.0, near.1, h);
        let (kx, ky) = draw_other_cell(rng, near.0, near.1, h, (ax, ay));
        self.agent_x = ax;
        self.agent_y = ay;
        self.board.key = self.cell(kx, ky);
        // To the key, pick, to the door (the last move enters it from the near side).
        let mut length = dist(ax, kx) + dist(ay, ky) + 1 + dist(kx, wall_x) + dist(ky, door_y);
        if self.task == Task::DoorGoal {
            let (gx, gy) = draw_cell(rng, far.0, far.1, h);
            self.board.goal = self.cell(gx, gy);
            length += dist(wall_x, gx) + dist(door_y, gy);
        }
        length
    }

    /// Rearranges the last drawn layout so that it is solvable in [`Task::min_steps`]: the
    /// key (or, in Task 1, the goal) right next to the agent, the key next to the door on the
    /// agent's side, the goal next to the door on the other side. Keeps the wall and the
    /// door.
    fn compact(&mut self) {
        let h = self.board.height;
        // A vertical neighbour of row y: y + 1, or y − 1 at the top (h ≥ 5).
        let beside = |y: u8| if y + 1 < h { y + 1 } else { y - 1 };
        if self.task == Task::OneRoom {
            self.board.goal = self.cell(self.agent_x, beside(self.agent_y));
            return;
        }
        let (wall_x, door_y) = self.xy(self.board.door);
        let agent_left = self.agent_x < wall_x;
        let (near_x, far_x) = if agent_left {
            (wall_x - 1, wall_x + 1)
        } else {
            (wall_x + 1, wall_x - 1)
        };
        self.board.key = self.cell(near_x, door_y);
        self.agent_x = near_x;
        self.agent_y = beside(door_y);
        if self.task == Task::DoorGoal {
            self.board.goal = self.cell(far_x, door_y);
        }
    }
}
