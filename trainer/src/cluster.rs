//! One process of an MPI job (cargo feature `mpi`, through `rsmpi` and the system's MPI,
//! OpenMPI on Debian): which rank this is, how many there are, whether they agree on what
//! they were asked to do, and the experiment queue that spreads a table's runs over them
//! (docs/cluster.md).
//!
//! A process joins MPI only when an MPI launcher started it (`mpirun`, `srun`: their
//! environment variables say so), so the same binary run by hand is an ordinary process.
//! Every rank runs the same command line; [`Cluster::agree`] checks that they parsed the
//! same settings before any rank writes anything, and a mismatch is an error on every rank
//! (each sees every rank's digest), never a hang.
use std::sync::{Mutex, OnceLock};

use anyhow::{Context, Result, bail};
use mpi::Threading;
use mpi::datatype::PartitionMut;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use sha2::{Digest, Sha256};

/// The environment variables an MPI launcher sets in every process it starts: OpenMPI's
/// `mpirun`, PMIx (Slurm's `srun --mpi=pmix`) and PMI-2.
const LAUNCHER_VARS: [&str; 3] = ["OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK"];

/// `(rank, size)` once this process's training run is split over the job's ranks.
static JOB: OnceLock<(usize, usize)> = OnceLock::new();

/// `(rank, size)` of the MPI job this process's training run is split over
/// ([`Cluster::split_training`]), when it has more than one rank: what the trainers ask
/// to split a run's environments. `None` in `trainer experiment`, whose ranks each train
/// runs of their own.
pub fn job() -> Option<(usize, usize)> {
    JOB.get().copied().filter(|&(_, size)| size > 1)
}

/// Adds `add` to the counter in rank 0's window `win` and returns what it held before
/// (one atomic `MPI_Fetch_and_op`, completed by a flush before it returns).
fn fetch_add(win: mpi::ffi::MPI_Win, add: u64) -> u64 {
    let mut old = 0u64;
    #[allow(unsafe_code)]
    // SAFETY: `add` and `old` outlive the call, which the flush completes; the window
    // holds one u64 on rank 0 and lives until `Cluster` is dropped.
    unsafe {
        check(
            mpi::ffi::MPI_Fetch_and_op(
                (&add as *const u64).cast(),
                (&mut old as *mut u64).cast(),
                mpi::ffi::RSMPI_UINT64_T,
                0,
                0,
                mpi::ffi::RSMPI_SUM,
                win,
            ),
            "MPI_Fetch_and_op",
        );
        check(mpi::ffi::MPI_Win_flush(0, win), "MPI_Win_flush");
    }
    old
}

/// The job's work counter: one `u64` in rank 0's memory that every rank advances with an
/// atomic fetch-and-add (MPI one-sided, `MPI_Fetch_and_op` in a passive-target epoch that
/// lasts the whole run), so a rank that finishes its rollouts early takes the next ones
/// without rank 0 having to answer. On one node OpenMPI's `osc/sm` adds in shared memory;
/// between nodes the network's atomics (UCX) do it.
struct Counter {
    win: mpi::ffi::MPI_Win,
    /// The counter's value when the current batch of work began (the same on every rank).
    base: u64,
}

// SAFETY: an `MPI_Win` is a handle; the mutex below makes its calls one at a time, as
// `MPI_THREAD_SERIALIZED` asks.
#[allow(unsafe_code)]
unsafe impl Send for Counter {}

/// The counter of a split training run ([`Cluster::split_training`]); `None` otherwise.
static COUNTER: Mutex<Option<Counter>> = Mutex::new(None);

/// Panics with the MPI call's name when it did not succeed (the default error handler ends
/// the job first, so this is a last resort).
fn check(code: std::os::raw::c_int, call: &str) {
    if code != mpi::ffi::MPI_SUCCESS as std::os::raw::c_int {
        panic!("{call} failed with MPI error code {code}");
    }
}

/// One batch of units shared out over the ranks: [`Units::next`] gives each unit index in
/// `0..units` to exactly one caller on one rank, and then `None` to every further call.
/// Every rank must open the same batches in the same order, and close each
/// ([`Units::close`]) with the number of callers that saw `None` on every rank.
pub(crate) struct Units {
    units: u64,
}

impl Units {
    /// Opens the next batch of `units` units; `None` when no training run is split.
    pub(crate) fn open(units: usize) -> Option<Units> {
        COUNTER.lock().unwrap_or_else(|e| e.into_inner()).as_ref()?;
        Some(Units {
            units: units as u64,
        })
    }

    /// The next unit no caller on any rank has had, or `None` when all are taken.
    pub(crate) fn next(&self) -> Option<usize> {
        let mut guard = COUNTER.lock().unwrap_or_else(|e| e.into_inner());
        let c = guard.as_mut()?;
        let old = fetch_add(c.win, 1);
        let k = old.wrapping_sub(c.base);
        (k < self.units).then_some(k as usize)
    }

    /// Closes the batch: `misses` is how many calls of [`Units::next`] returned `None`, over
    /// all ranks (each added one to the counter past the batch).
    pub(crate) fn close(self, misses: u64) {
        let mut guard = COUNTER.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(c) = guard.as_mut() {
            c.base = c.base.wrapping_add(self.units).wrapping_add(misses);
        }
    }
}

/// Every rank's `mine`, in rank order; every rank of the job must call it, with its own.
/// Callable from any thread (one at a time: `MPI_THREAD_SERIALIZED`).
pub fn all_gather_bytes(mine: &[u8]) -> Vec<Vec<u8>> {
    let world = SimpleCommunicator::world();
    let n = world.size() as usize;
    let mut lens = vec![0u64; n];
    world.all_gather_into(&(mine.len() as u64), &mut lens[..]);
    let counts: Vec<mpi::Count> = lens.iter().map(|&l| l as mpi::Count).collect();
    let displs: Vec<mpi::Count> = counts
        .iter()
        .scan(0, |acc, &c| {
            let d = *acc;
            *acc += c;
            Some(d)
        })
        .collect();
    let total: usize = lens.iter().map(|&l| l as usize).sum();
    if total == 0 {
        // MPI refuses a gather of nothing at all.
        return vec![Vec::new(); n];
    }
    let mut buf = vec![0u8; total];
    {
        let mut partition = PartitionMut::new(&mut buf[..], &counts[..], &displs[..]);
        world.all_gather_varcount_into(mine, &mut partition);
    }
    let mut out = Vec::with_capacity(n);
    let mut at = 0;
    for &l in &lens {
        out.push(buf[at..at + l as usize].to_vec());
        at += l as usize;
    }
    out
}

/// This process's place in an MPI job.
pub struct Cluster {
    // Finalises MPI when dropped, after every communicator use.
    _universe: mpi::environment::Universe,
    world: SimpleCommunicator,
    rank: usize,
    size: usize,
}

impl Drop for Cluster {
    /// Frees the work counter (collective, like its making) before MPI is finalised.
    fn drop(&mut self) {
        if std::thread::panicking() {
            // The other ranks may be in an exchange, not here: freeing would wait forever.
            return;
        }
        let counter = COUNTER.lock().unwrap_or_else(|e| e.into_inner()).take();
        if let Some(mut c) = counter {
            #[allow(unsafe_code)]
            // SAFETY: the window was made by `split_training` and is freed once.
            unsafe {
                check(mpi::ffi::MPI_Win_unlock_all(c.win), "MPI_Win_unlock_all");
                check(mpi::ffi::MPI_Win_free(&mut c.win), "MPI_Win_free");
            }
        }
    }
}

impl std::fmt::Debug for Cluster {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Cluster {{ rank: {}, size: {} }}", self.rank, self.size)
    }
}

impl Cluster {
    /// Joins the MPI job this process was started in; `None` when no launcher started it.
    /// One thread at a time calls MPI (the experiment queue's main thread, a training run's
    /// iteration on its pool's thread, or its worker threads taking slots from the work
    /// counter under the counter's mutex), so it asks for `MPI_THREAD_SERIALIZED`.
    pub fn join() -> Result<Option<Cluster>> {
        if !LAUNCHER_VARS.iter().any(|v| std::env::var_os(v).is_some()) {
            return Ok(None);
        }
        let (universe, threading) = mpi::initialize_with_threading(Threading::Serialized)
            .context("MPI was initialised already")?;
        if threading < Threading::Serialized {
            bail!("the MPI library gives thread support {threading:?}; hgr needs Serialized");
        }
        let world = universe.world();
        let (rank, size) = (world.rank() as usize, world.size() as usize);
        Ok(Some(Cluster {
            _universe: universe,
            world,
            rank,
            size,
        }))
    }

    /// Makes this process's training runs split their environments over the job's ranks
    /// ([`job`]): every rank must then train the same run. Collective: every rank calls it
    /// once; it makes the job's work counter.
    pub fn split_training(&self) {
        if JOB.set((self.rank, self.size)).is_err() {
            return;
        }
        use mpi::raw::AsRaw;
        let mut win = mpi::ffi::MPI_Win(std::ptr::null_mut());
        let mut base_ptr: *mut u64 = std::ptr::null_mut();
        let bytes = if self.rank == 0 { 8 } else { 0 };
        #[allow(unsafe_code)]
        // SAFETY: MPI allocates the window's memory (8 bytes on rank 0) and writes its
        // address and handle into the two locals; the epoch opened here ends in `drop`.
        unsafe {
            check(
                mpi::ffi::MPI_Win_allocate(
                    bytes,
                    8,
                    mpi::ffi::RSMPI_INFO_NULL,
                    self.world.as_raw(),
                    (&mut base_ptr as *mut *mut u64).cast(),
                    &mut win,
                ),
                "MPI_Win_allocate",
            );
            check(
                mpi::ffi::MPI_Win_lock_all(mpi::ffi::MPI_MODE_NOCHECK as i32, win),
                "MPI_Win_lock_all",
            );
        }
        let mut counter = Counter { win, base: 0 };
        // The memory starts as whatever it held: rank 0 reads it (adding 0) and every rank
        // takes that as the first batch's base.
        let mut base = if self.rank == 0 { fetch_add(win, 0) } else { 0 };
        self.world.process_at_rank(0).broadcast_into(&mut base);
        counter.base = base;
        *COUNTER.lock().unwrap_or_else(|e| e.into_inner()) = Some(counter);
    }

    /// This process's rank, from 0.
    pub fn rank(&self) -> usize {
        self.rank
    }

    /// Ranks in the job.
    pub fn size(&self) -> usize {
        self.size
    }

    /// The cores this rank may use: the machine's, shared among the job's ranks on it
    /// (`OMPI_COMM_WORLD_LOCAL_SIZE`, or `SLURM_NTASKS_PER_NODE`), at least 1.
    pub fn cores(&self) -> usize {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let local = ["OMPI_COMM_WORLD_LOCAL_SIZE", "SLURM_NTASKS_PER_NODE"]
            .iter()
            .find_map(|v| std::env::var(v).ok()?.parse::<usize>().ok())
            .unwrap_or(1);
        (cores / local.max(1)).max(1)
    }

    /// Checks that every rank was given the same `what` (its canonical text): each rank's
    /// SHA-256 goes to every rank, so a mismatch is the same error everywhere, naming the
    /// ranks that differ from rank 0.
    pub fn agree(&self, what: &str, text: &str) -> Result<()> {
        let mine: [u8; 32] = Sha256::digest(text.as_bytes()).into();
        let mut all = vec![0u8; 32 * self.size];
        self.world.all_gather_into(&mine[..], &mut all[..]);
        let differ: Vec<String> = all
            .chunks_exact(32)
            .enumerate()
            .filter(|(_, d)| *d != &all[..32])
            .map(|(r, _)| r.to_string())
            .collect();
        if !differ.is_empty() {
            bail!(
                "the ranks were not given the same {what}: rank(s) {} differ from rank 0 \
                 (every rank must run the same command line with the same files)",
                differ.join(", ")
            );
        }
        Ok(())
    }

    /// Every rank's `value`, in rank order, into `out` (one entry per rank).
    pub(crate) fn all_gather(&self, value: u64, out: &mut [u64]) {
        self.world.all_gather_into(&value, out);
    }

    /// Waits until every rank gets here.
    pub fn barrier(&self) {
        self.world.barrier();
    }

    /// Ends the whole job (every rank) with `code`: what a rank does after an error that
    /// the others may be waiting on, so that nothing hangs.
    pub fn abort(&self, code: i32) -> ! {
        self.world.abort(code)
    }

    /// Sends `bytes` to `rank` with `tag`.
    pub(crate) fn send(&self, rank: usize, tag: i32, bytes: &[u8]) {
        self.world
            .process_at_rank(rank as i32)
            .send_with_tag(bytes, tag);
    }

    /// Receives a message with `tag` from `rank` (any rank if `None`); returns the sender
    /// and the bytes.
    pub(crate) fn receive(&self, rank: Option<usize>, tag: i32) -> (usize, Vec<u8>) {
        let (bytes, status) = match rank {
            Some(r) => self
                .world
                .process_at_rank(r as i32)
                .receive_vec_with_tag::<u8>(tag),
            None => self.world.any_process().receive_vec_with_tag::<u8>(tag),
        };
        (status.source_rank() as usize, bytes)
    }
}
