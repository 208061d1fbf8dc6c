//! The ASCII map: a renderer for people and a parser for tests, in the same format.
//!
//! One line per row, the top line is `y = H − 1` (so [`super::Action::Up`] moves up the
//! page). Each cell is two characters: the agent marker, then what lies on the cell.
//!
//! | marker | meaning |   | object | meaning |
//! | --- | --- | --- | --- | --- |
//! | ` ` | no agent | | `.` | floor (an opened door is floor) |
//! | `@` | the agent | | `#` | block |
//! | `&` | the agent, holding the key | | `D` | closed door |
//! | | | | `K` | key |
//! | | | | `G` | goal |
//!
//! So a 5 × 5 map with the agent on the bottom-left corner holding the key reads
//!
//! ```text
//!  . . # . G
//!  . . # . .
//!  . . D . .
//!  . . # . .
//! &. . # . .
//! ```
//!
//! Corners are not drawn: they are always the map's four corner cells. The marker comes
//! first so that no line ends in a space. The parser accepts `\n` or `\r\n` line ends and
//! ignores empty lines after the map.
use core::fmt;

use super::{Config, Error, NONE, State, Task};

impl State {
    /// Writes the map in the ASCII format of this module, one `\n`-terminated line per row.
    pub fn render(&self, out: &mut dyn fmt::Write) -> fmt::Result {
        for y in (0..self.board.height).rev() {
            for x in 0..self.board.width {
                let cell = self.cell(x, y);
                let marker = match ((x, y) == (self.agent_x, self.agent_y), self.holding_key) {
                    (false, _) => ' ',
                    (true, false) => '@',
                    (true, true) => '&',
                };
                let object = if self.is_block_cell(cell) {
                    '#'
                } else if cell == self.board.door {
                    'D'
                } else if cell == self.board.key {
                    'K'
                } else if cell == self.board.goal {
                    'G'
                } else {
                    '.'
                };
                out.write_char(marker)?;
                out.write_char(object)?;
            }
            out.write_char('\n')?;
        }
        Ok(())
    }

    /// Reads a map in the ASCII format of this module as the start of an episode of `task`
    /// with `step_limit` (step counter 0).
    ///
    /// The map must be rectangular, `5..=12` cells each way, with exactly one agent (not on a
    /// block or the closed door), at most one key, goal and door, and not a held key and a
    /// key on the map at once.
    pub fn parse(map: &str, task: Task, step_limit: u16) -> Result<State, Error> {
        let parse_err = |line: usize, column: usize, reason: &'static str| Error::MazeParse {
            line,
            column,
            reason,
        };
        // Trailing empty lines are not rows.
        let map = map.trim_end_matches(['\n', '\r']);
        let rows = || map.split('\n').map(|l| l.strip_suffix('\r').unwrap_or(l));
        let first = rows().next().unwrap_or("");
        if first.len() % 2 != 0 {
            return Err(parse_err(
                1,
                first.len(),
                "a line must have two characters per cell",
            ));
        }
        let height = rows().count();
        let width = first.len() / 2;
        let config = Config::with_task(width, height, task)?.with_step_limit(step_limit)?;
        let mut state = State::empty(config);
        let mut agents = 0;
        for (row, line) in rows().enumerate() {
            let line_no = row + 1;
            if line.len() != 2 * width {
                return Err(parse_err(
                    line_no,
                    line.len().min(2 * width) + 1,
                    "every line must have as many cells as the first",
                ));
            }
            // height ≤ MAX_SIZE, so the row and column numbers fit in u8.
            let y = (height - 1 - row) as u8;
            for (x, pair) in line.as_bytes().chunks_exact(2).enumerate() {
                let x = x as u8;
                let column = 2 * usize::from(x) + 1;
                let cell = state.cell(x, y);
                let (marker, object) = (pair[0], pair[1]);
                let place = |slot: &mut u8, what: &'static str| {
                    if *slot != NONE {
                        return Err(parse_err(line_no, column + 1, what));
                    }
                    *slot = cell;
                    Ok(())
                };
                match object {
                    b'.' => {}
                    b'#' => state.set_block(cell),
                    b'D' => place(&mut state.board.door, "more than one door")?,
                    b'K' => place(&mut state.board.key, "more than one key")?,
                    b'G' => place(&mut state.board.goal, "more than one goal")?,
                    _ => {
                        return Err(parse_err(
                            line_no,
                            column + 1,
                            "unknown object (expected one of . # D K G)",
                        ));
                    }
                }
                match marker {
                    b' ' => continue,
                    b'@' => {}
                    b'&' => state.holding_key = true,
                    _ => {
                        return Err(parse_err(
                            line_no,
                            column,
                            "unknown agent marker (expected space, @ or &)",
                        ));
                    }
                }
                agents += 1;
                if agents > 1 {
                    return Err(parse_err(line_no, column, "more than one agent"));
                }
                if matches!(object, b'#' | b'D') {
                    return Err(parse_err(
                        line_no,
                        column,
                        "the agent cannot stand on a block or a closed door",
                    ));
                }
                state.agent_x = x;
                state.agent_y = y;
            }
        }
        if agents == 0 {
            return Err(parse_err(0, 0, "no agent (@ or &) on the map"));
        }
        if state.holding_key && state.board.key != NONE {
            return Err(parse_err(
                0,
                0,
                "the agent holds the key (&) and the key is on the map (K)",
            ));
        }
        Ok(state)
    }
}

impl fmt::Display for State {
    /// The ASCII map ([`State::render`]).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.render(f)
    }
}
