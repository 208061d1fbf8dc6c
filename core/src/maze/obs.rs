//! The binary observation: dense, and as ascending active indices.
//!
//! Index `(x·H + y)·7 + channel`. The sparse first layer of the networks
//! ([`crate::nn::kernels::sparse`]) is bit-identical to the dense product only for ascending
//! indices, so [`ActiveIndices`] is always sorted.
//!
//! The active list is built for speed, since it runs on every environment step. The buffer
//! caches the "base", the sorted indices of everything but the agent (blocks, corners, door,
//! goal, key), and rebuilds it only when one of those changes (a reset, `pick`, the door
//! opening); the check is one comparison of the layout key per call. A call then only inserts
//! the agent's one or two indices into the base.
//!
//! Insertion works on 16-index chunks: the rank of a value is a branchless count over whole
//! chunks (vectorised), and the runs between inserted values are copied a chunk at a time.
//! Lists are padded with `u16::MAX` (larger than any index) for a chunk past their end, and
//! positions are masked to `0..256`, so no chunk slice needs a bounds check.
use super::{Board, CHANNELS, Channel, Error, MAX_CELLS, NONE, State};

/// Most active indices an observation can have: every cell a block, the four corners, and
/// the five dynamic features.
pub const MAX_ACTIVE: usize = MAX_CELLS + 4 + 5;

/// Indices counted and copied at a time.
const CHUNK: usize = 16;
/// Capacity of the internal arrays: every position is below 256 (masked with `0xFF`) and a
/// chunk may start at any of them.
const BUF: usize = 256 + CHUNK;
const _: () = assert!(MAX_ACTIVE + CHUNK <= 256);

/// A sorted index list, padded with `u16::MAX` for at least a chunk past `len`.
#[derive(Debug, Clone)]
struct List {
    items: [u16; BUF],
    len: usize,
}

impl List {
    const EMPTY: List = List {
        items: [u16::MAX; BUF],
        len: 0,
    };

    /// Number of items below `v` (which is below `u16::MAX`): the padding counts for none.
    #[inline(always)]
    fn rank(&self, v: u16) -> usize {
        let chunks = self.len / CHUNK + 1;
        self.items
            .chunks_exact(CHUNK)
            .take(chunks)
            // u16 lanes: a chunk counts at most 16.
            .map(|c| usize::from(c.iter().map(|&x| u16::from(x < v)).sum::<u16>()))
            .sum()
    }

    /// Sets the length to `len` and restores the padding after it.
    #[inline(always)]
    fn finish(&mut self, len: usize) {
        self.len = len;
        self.items[len & 0xFF..][..CHUNK].fill(u16::MAX);
    }
}

/// Copies `len` items of `src` from `from` to `dst` at `to`, a chunk at a time; it may write
/// up to a chunk past the run, which the caller overwrites or ignores.
#[inline(always)]
fn copy_run(src: &[u16; BUF], from: usize, dst: &mut [u16; BUF], to: usize, len: usize) {
    let mut k = 0;
    while k < len {
        dst[(to + k) & 0xFF..][..CHUNK].copy_from_slice(&src[(from + k) & 0xFF..][..CHUNK]);
        k += CHUNK;
    }
}

/// `out = big ∪ small`, sorted, for a short ascending `small` whose values are not in `big`.
#[inline(always)]
fn merge_into(big: &List, small: &[u16], out: &mut List) {
    let (mut from, mut to) = (0, 0);
    for &v in small {
        let at = big.rank(v);
        copy_run(&big.items, from, &mut out.items, to, at - from);
        to += at - from;
        from = at;
        out.items[to & 0xFF] = v;
        to += 1;
    }
    copy_run(&big.items, from, &mut out.items, to, big.len - from);
    out.finish(to + big.len - from);
}

/// Compare-exchange of two slots.
#[inline(always)]
fn sort2(v: &mut [u16; 8], i: usize, j: usize) {
    let (a, b) = (v[i], v[j]);
    v[i] = a.min(b);
    v[j] = a.max(b);
}

/// A caller-owned buffer for the active-index observation ([`State::observe_active`]).
///
/// Also caches what stays fixed between steps (see the module doc), which is why one buffer
/// is reused per environment rather than made per call. About 1.7 KiB; no heap.
#[derive(Debug, Clone)]
pub struct ActiveIndices {
    /// The observation.
    out: List,
    /// Everything but the agent, for `board`.
    base: List,
    board: Board,
    /// Scratch: the blocks of `board`, sorted.
    blocks: List,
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
            out: List::EMPTY,
            base: List::EMPTY,
            board: Board::NONE,
            blocks: List::EMPTY,
        }
    }

    /// The active indices of the last observation, ascending (empty before the first).
    #[must_use]
    pub fn as_slice(&self) -> &[u16] {
        &self.out.items[..self.out.len]
    }

    /// Number of active indices.
    #[must_use]
    pub const fn len(&self) -> usize {
        self.out.len
    }

    /// No observation written yet.
    #[must_use]
    pub const fn is_empty(&self) -> bool {
        self.out.len == 0
    }

    /// Rebuilds the base for `board`.
    fn cache_base(&mut self, board: &Board) {
        // The blocks, in increasing order from the bit set: one index per set bit.
        let blocks = &mut self.blocks.items;
        let mut n_blocks = 0;
        for (w, &word) in board.blocks.iter().enumerate() {
            let mut word = word;
            while word != 0 {
                let cell = w as u16 * 64 + word.trailing_zeros() as u16;
                word &= word - 1;
                blocks[n_blocks & 0xFF] = cell * CHANNELS as u16 + Channel::Block as u16;
                n_blocks += 1;
            }
        }
        self.blocks.finish(n_blocks);
        // The other indices, sorted: the corners are ascending by construction, the door,
        // goal and key go through a sorting network (absent ones are `u16::MAX` and sort
        // last), and the two runs merge without branches.
        let at = |cell: u8, channel: Channel| {
            if cell == NONE {
                u16::MAX
            } else {
                u16::from(cell) * CHANNELS as u16 + channel as u16
            }
        };
        let h = u16::from(board.height);
        let n_cells = u16::from(board.width) * h;
        let corner = |cell: u16| cell * CHANNELS as u16 + Channel::Corner as u16;
        let corners = [
            corner(0),
            corner(h - 1),
            corner(n_cells - h),
            corner(n_cells - 1),
            u16::MAX,
            u16::MAX,
            u16::MAX,
            u16::MAX,
        ];
        let mut objects = [u16::MAX; 8];
        objects[0] = at(board.door, Channel::Door);
        objects[1] = at(board.goal, Channel::Goal);
        objects[2] = at(board.key, Channel::Key);
        sort2(&mut objects, 0, 1);
        sort2(&mut objects, 1, 2);
        sort2(&mut objects, 0, 1);
        let n_objects = usize::from(board.door != NONE)
            + usize::from(board.goal != NONE)
            + usize::from(board.key != NONE);
        let mut small = [u16::MAX; 8];
        merge_branchless(&corners, &objects, 4 + n_objects, &mut small, 7);
        let n_base = n_blocks + 4 + n_objects;
        merge_branchless(
            &self.blocks.items,
            &small,
            n_base,
            &mut self.base.items,
            0xFF,
        );
        self.base.finish(n_base);
        self.board = *board;
    }
}

/// Writes the first `n` items of the union of two ascending, `u16::MAX`-terminated lists
/// into `out`, without branches: each step takes the smaller head. `n` must not exceed the
/// lists' combined length (before the terminators), so neither runs past its end. Positions
/// in `a` and `out` are masked with `mask` (a constant after inlining, `len − 1` or smaller),
/// which lets the compiler drop the bounds checks.
#[inline(always)]
fn merge_branchless<const LA: usize, const LO: usize>(
    a: &[u16; LA],
    b: &[u16; 8],
    n: usize,
    out: &mut [u16; LO],
    mask: usize,
) {
    let (mut i, mut j) = (0, 0);
    for k in 0..n {
        let (x, y) = (a[i & mask], b[j & 7]);
        let take_b = y < x;
        out[k & mask] = x.min(y);
        j += usize::from(take_b);
        i += usize::from(!take_b);
    }
}

impl State {
    /// Writes the observation as its active indices, ascending, into `out`.
    ///
    /// Reuse one buffer per environment: it keeps what does not change between steps.
    #[inline]
    pub fn observe_active(&self, out: &mut ActiveIndices) {
        if out.board != self.board {
            out.cache_base(&self.board);
        }
        let agent = u16::from(self.cell(self.agent_x, self.agent_y)) * CHANNELS as u16;
        let agent = [
            agent + Channel::Agent as u16,
            agent + Channel::PickedKey as u16,
        ];
        let n_agent = 1 + usize::from(self.holding_key);
        merge_into(&out.base, &agent[..n_agent], &mut out.out);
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
