//! Seeded layout generation: the wall, the door and the start positions of Tasks 1–3.
//!
//! Integer arithmetic only, every draw through [`Pcg32::below`], so a seed gives the same
//! layout on every target. Rooms are open rectangles, so the shortest solution of a drawn
//! layout is a sum of Manhattan distances; a layout whose solution does not fit the step
//! limit is drawn again.
use super::{Config, NONE, State, Task};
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

/// Draws a cell of the rectangle `x0..x0 + cols` × `0..height` other than `skip` (a cell
/// index of the same map, or [`NONE`]), uniformly. `skip`, if given, must lie in the
/// rectangle; a rectangle of one cell with that cell skipped cannot happen here (rooms have
/// at least 5 cells).
fn draw_cell(rng: &mut Pcg32, x0: u8, cols: u8, height: u8, skip: u8) -> (u8, u8) {
    let n = u32::from(cols) * u32::from(height);
    // Room-local index: column-major like the map, so local order is map order.
    let skip_local = if skip == NONE {
        u32::MAX
    } else {
        u32::from(skip) - u32::from(x0) * u32::from(height)
    };
    let mut r = rng.below(if skip == NONE { n } else { n - 1 });
    if r >= skip_local {
        r += 1;
    }
    // r < cols·height ≤ 144, so both fit in u8.
    (
        x0 + (r / u32::from(height)) as u8,
        (r % u32::from(height)) as u8,
    )
}

impl State {
    /// The layout of `seed`: [`State::generate_with`] on stream [`LAYOUT_STREAM`] of the seed
    /// ([`Pcg32::for_stream`]).
    #[must_use]
    pub fn generate(config: Config, seed: u64) -> State {
        State::generate_with(config, &mut Pcg32::for_stream(seed, LAYOUT_STREAM))
    }

    /// A random start state of `config`'s task, drawn from `rng`, solvable within the step
    /// limit.
    ///
    /// Draw order of one attempt (a retry draws it all again):
    /// - Task 1: the agent among all cells, then the goal among the others.
    /// - Tasks 2 and 3: the wall column `x_w = 1 + below(W − 2)`, the door row `below(H)`,
    ///   the agent's side `below(2)` (0: left of the wall), the agent among the side's
    ///   cells, the key among the side's other cells, then (Task 3) the goal among the
    ///   other side's cells.
    ///
    /// Within a room, cells are numbered column-major (as the map is) and drawn with
    /// [`Pcg32::below`].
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
        let (w, h) = (self.width, self.height);
        if self.task == Task::OneRoom {
            let (ax, ay) = draw_cell(rng, 0, w, h, NONE);
            let agent = self.cell(ax, ay);
            let (gx, gy) = draw_cell(rng, 0, w, h, agent);
            self.agent_x = ax;
            self.agent_y = ay;
            self.goal = self.cell(gx, gy);
            return dist(ax, gx) + dist(ay, gy);
        }
        // w ≥ 5, so the wall has at least 3 possible columns and both rooms are non-empty.
        let wall_x = 1 + rng.below(u32::from(w - 2)) as u8;
        let door_y = rng.below(u32::from(h)) as u8;
        let agent_left = rng.below(2) == 0;
        for y in 0..h {
            if y != door_y {
                self.set_block(self.cell(wall_x, y));
            }
        }
        self.door = self.cell(wall_x, door_y);
        let left = (0, wall_x);
        let right = (wall_x + 1, w - wall_x - 1);
        let (near, far) = if agent_left {
            (left, right)
        } else {
            (right, left)
        };
        let (ax, ay) = draw_cell(rng, near.0, near.1, h, NONE);
        let agent = self.cell(ax, ay);
        let (kx, ky) = draw_cell(rng, near.0, near.1, h, agent);
        self.agent_x = ax;
        self.agent_y = ay;
        self.key = self.cell(kx, ky);
        // To the key, pick, to the door (the last move enters it from the near side).
        let mut length = dist(ax, kx) + dist(ay, ky) + 1 + dist(kx, wall_x) + dist(ky, door_y);
        if self.task == Task::DoorGoal {
            let (gx, gy) = draw_cell(rng, far.0, far.1, h, NONE);
            self.goal = self.cell(gx, gy);
            length += dist(wall_x, gx) + dist(door_y, gy);
        }
        length
    }

    /// Rearranges the last drawn layout so that it is solvable in [`Task::min_steps`]: the
    /// key (or, in Task 1, the goal) right next to the agent, the key next to the door on the
    /// agent's side, the goal next to the door on the other side. Keeps the wall and the
    /// door.
    fn compact(&mut self) {
        let h = self.height;
        // A vertical neighbour of row y: y + 1, or y − 1 at the top (h ≥ 5).
        let beside = |y: u8| if y + 1 < h { y + 1 } else { y - 1 };
        if self.task == Task::OneRoom {
            self.goal = self.cell(self.agent_x, beside(self.agent_y));
            return;
        }
        let (wall_x, door_y) = self.xy(self.door);
        let agent_left = self.agent_x < wall_x;
        let (near_x, far_x) = if agent_left {
            (wall_x - 1, wall_x + 1)
        } else {
            (wall_x + 1, wall_x - 1)
        };
        self.key = self.cell(near_x, door_y);
        self.agent_x = near_x;
        self.agent_y = beside(door_y);
        if self.task == Task::DoorGoal {
            self.goal = self.cell(far_x, door_y);
        }
    }
}
