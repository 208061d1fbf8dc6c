//! The binary observation: dense, and as ascending active indices.
//!
//! Index `(x·H + y)·7 + channel`. The sparse first layer of the networks
//! ([`crate::nn::kernels::sparse`]) is bit-identical to the dense product only for ascending
//! indices, so [`ActiveIndices`] is always sorted.
//!
//! The active list is built for speed, since it runs on every environment step: the static
//! part (blocks and corners, fixed for an episode) is sorted once per layout and cached in
//! the buffer; each call sorts the at most five dynamic indices (agent, picked key, door,
//! goal, key) with a sorting network and merges them in without branches.
use super::{CHANNELS, Channel, Error, MAX_CELLS, NONE, State};

/// Most active indices an observation can have: every cell a block, the four corners, and
/// the five dynamic features.
pub const MAX_ACTIVE: usize = MAX_CELLS + 4 + 5;

/// Capacity of the internal arrays: a power of two above [`MAX_ACTIVE`] plus a sentinel, so
/// that a `u8` position indexes them without a bounds check.
const CAP: usize = 256;
const _: () = assert!(MAX_ACTIVE < CAP);

/// A caller-owned buffer for the active-index observation ([`State::observe_active`]).
///
/// Also caches the sorted static indices of the last layout it saw, which is why it is
/// reused across steps rather than made per call. About 1 KiB; no heap.
#[derive(Debug, Clone)]
pub struct ActiveIndices {
    /// The observation: `out[..len]`, ascending.
    out: [u16; CAP],
    len: usize,
    /// Sorted static indices followed by a `u16::MAX` sentinel.
    statics: [u16; CAP],
    n_static: usize,
    /// The layout `statics` belongs to (`None` before the first call).
    layout: Option<([u64; 4], u8, u8)>,
}

impl Default for ActiveIndices {
    fn default() -> Self {
        ActiveIndices::new()
    }
}

impl ActiveIndices {
    /// An empty buffer.
    #[must_use]
    pub const fn new() -> ActiveIndices {
        ActiveIndices {
            out: [0; CAP],
            len: 0,
            statics: [u16::MAX; CAP],
            n_static: 0,
            layout: None,
        }
    }

    /// The active indices of the last observation, ascending (empty before the first).
    #[must_use]
    pub fn as_slice(&self) -> &[u16] {
        &self.out[..self.len]
    }

    /// Number of active indices.
    #[must_use]
    pub const fn len(&self) -> usize {
        self.len
    }

    /// No observation written yet.
    #[must_use]
    pub const fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Sorts the blocks and corners of `state`'s layout into `statics`.
    fn cache_statics(&mut self, state: &State) {
        let h = state.height;
        let n_cells = u16::from(state.width) * u16::from(h);
        let corners = [0, u16::from(h) - 1, n_cells - u16::from(h), n_cells - 1];
        let mut n = 0;
        // Cells in increasing order: the set bits of the blocks, and the corners.
        let mut cells = state.blocks;
        for c in corners {
            cells[usize::from(c >> 6)] |= 1 << (c & 63);
        }
        for (word_idx, mut word) in cells.into_iter().enumerate() {
            while word != 0 {
                let cell = word_idx as u16 * 64 + word.trailing_zeros() as u16;
                word &= word - 1;
                let base = cell * CHANNELS as u16;
                // Cells are < 144, so `cell as u8` is exact.
                if state.is_block_cell(cell as u8) {
                    self.statics[n & 0xFF] = base + Channel::Block as u16;
                    n += 1;
                }
                if corners.contains(&cell) {
                    self.statics[n & 0xFF] = base + Channel::Corner as u16;
                    n += 1;
                }
            }
        }
        self.statics[n & 0xFF] = u16::MAX;
        self.n_static = n;
        self.layout = Some((state.blocks, state.width, h));
    }
}

/// Compare-exchange of two slots of the dynamic list.
#[inline(always)]
fn sort2(v: &mut [u16; 8], i: usize, j: usize) {
    let (a, b) = (v[i], v[j]);
    v[i] = a.min(b);
    v[j] = a.max(b);
}

impl State {
    /// Writes the observation as its active indices, ascending, into `out`.
    ///
    /// Reuse one buffer per environment: it keeps the layout's static indices between calls.
    #[inline]
    pub fn observe_active(&self, out: &mut ActiveIndices) {
        if out.layout != Some((self.blocks, self.width, self.height)) {
            out.cache_statics(self);
        }
        let absent = u16::MAX;
        let at = |cell: u8, channel: Channel| {
            if cell == NONE {
                absent
            } else {
                u16::from(cell) * CHANNELS as u16 + channel as u16
            }
        };
        let agent = self.cell(self.agent_x, self.agent_y);
        // Slots 5..8 stay `u16::MAX`: sentinels of the merge.
        let mut dynamic = [absent; 8];
        dynamic[0] = at(agent, Channel::Agent);
        dynamic[1] = if self.holding_key {
            at(agent, Channel::PickedKey)
        } else {
            absent
        };
        dynamic[2] = at(self.door, Channel::Door);
        dynamic[3] = at(self.goal, Channel::Goal);
        dynamic[4] = at(self.key, Channel::Key);
        let n_dynamic = 1
            + usize::from(self.holding_key)
            + usize::from(self.door != NONE)
            + usize::from(self.goal != NONE)
            + usize::from(self.key != NONE);
        // The optimal 9-comparator sorting network for 5 values; absent ones sort last.
        for (i, j) in [
            (0, 3),
            (1, 4),
            (0, 2),
            (1, 3),
            (0, 1),
            (2, 4),
            (1, 2),
            (3, 4),
            (2, 3),
        ] {
            sort2(&mut dynamic, i, j);
        }
        // Branchless merge: both lists end in sentinels, so neither runs out early, and a
        // static and a dynamic index are never equal (different channels).
        let total = out.n_static + n_dynamic;
        let (mut i, mut j) = (0usize, 0usize);
        for k in 0..total {
            let a = out.statics[i & 0xFF];
            let b = dynamic[j & 7];
            let take_dynamic = b < a;
            out.out[k & 0xFF] = a.min(b);
            j += usize::from(take_dynamic);
            i += usize::from(!take_dynamic);
        }
        out.len = total;
    }

    /// Writes the dense binary observation (`W·H·7` values, 0.0 or 1.0) into `out`.
    ///
    /// Built cell by cell, independently of [`State::observe_active`], so each checks the
    /// other.
    pub fn observe_dense(&self, out: &mut [f32]) -> Result<(), Error> {
        let expected = self.obs_len();
        if out.len() != expected {
            return Err(Error::MazeObsLength {
                expected,
                found: out.len(),
            });
        }
        out.fill(0.0);
        for (cell, features) in out.chunks_exact_mut(CHANNELS).enumerate() {
            let (x, y) = (cell / self.height(), cell % self.height());
            let here = Some((x, y));
            let mut set = |channel: Channel, on: bool| {
                if on {
                    features[channel as usize] = 1.0;
                }
            };
            set(Channel::Agent, self.agent() == (x, y));
            set(Channel::Block, self.is_block(x, y));
            set(Channel::Corner, self.is_corner(x, y));
            set(Channel::Door, self.closed_door() == here);
            set(Channel::Goal, self.goal() == here);
            set(Channel::Key, self.key() == here);
            set(
                Channel::PickedKey,
                self.holding_key && self.agent() == (x, y),
            );
        }
        Ok(())
    }
}
