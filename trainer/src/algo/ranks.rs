//! A rollout's environment slots over the ranks of an MPI job (cargo feature `mpi`,
//! docs/cluster.md), for every algorithm: HGR and its variants, HRAC, SNN4HRL and flat PPO.
//!
//! The slots come in groups, the unit one rank's worker steps at a time (one slot for HGR,
//! whose slots step on their own; SNN4HRL's and flat PPO's groups, as in one process,
//! since their counts are summed per group). Each rank holds
//! every slot. The groups are dealt out as ranks free up: the job's counter
//! ([`crate::cluster`]'s `Units`) gives each group to the first rank that asks, so a rank
//! whose episodes ended early takes more groups and none waits on another's long episodes.
//! Then the ranks all-gather what each group gave (its result, or its error's text) and
//! its slots' states afterwards, so every rank holds every group's result, in group order,
//! and every slot's state, as one process stepping all of them would. A group's result does
//! not depend on which rank stepped it (its slots carry their own streams), so the update
//! that follows is the same on every rank and the same as one process's, whatever the
//! number of ranks and whoever stepped what.
use rayon::prelude::*;

use crate::cluster::{Units, all_gather_bytes};
use crate::engine::ppo::TrainError;
use crate::engine::wire::{Wire, WireError};

/// `step` on every group of `group` slots of `slots`, over the job's ranks; the groups'
/// results in group order. `save` gives a slot's state as bytes (`None` if it does not
/// encode), `load` puts a state another rank sent into slot `i`. `tallies` are counters
/// the steps add to on the side: each rank's additions reach every rank, so each ends as
/// one process's would. The first error in group order is every rank's error. `None` when
/// no training run is split over ranks.
pub(crate) fn over_ranks<S: Send, R: Wire + Send>(
    slots: &mut [S],
    group: usize,
    tallies: &[std::sync::Arc<std::sync::atomic::AtomicU64>],
    step: impl Fn(&mut [S]) -> Result<R, TrainError> + Sync,
    save: impl Fn(&S) -> Option<Vec<u8>>,
    mut load: impl FnMut(&mut S, &[u8], usize) -> Result<(), String>,
) -> Option<Result<Vec<R>, TrainError>> {
    let group = group.max(1);
    let n_groups = slots.len().div_ceil(group);
    let units = Units::open(n_groups)?;
    let rank = crate::cluster::job().map_or(0, |(r, _)| r);
    // Each worker thread takes groups until none is left; each group's slots are locked by
    // the one worker that was given it.
    let cells: Vec<std::sync::Mutex<&mut [S]>> =
        slots.chunks_mut(group).map(std::sync::Mutex::new).collect();
    use std::sync::atomic::Ordering::Relaxed;
    let before: Vec<u64> = tallies.iter().map(|t| t.load(Relaxed)).collect();
    let workers = rayon::current_num_threads().max(1);
    let taken: Vec<Vec<(usize, Result<R, TrainError>)>> = (0..workers)
        .into_par_iter()
        .map(|_| {
            let mut mine = Vec::new();
            while let Some(g) = units.next() {
                let mut cell = cells[g].lock().unwrap_or_else(|e| e.into_inner());
                mine.push((g, step(&mut cell)));
            }
            mine
        })
        .collect();
    drop(cells);
    let mut taken: Vec<(usize, Result<R, TrainError>)> = taken.into_iter().flatten().collect();
    taken.sort_by_key(|(g, _)| *g);

    // This rank's message: how many `None`s its workers saw, then each group it stepped
    // with its result and its slots' states.
    let mut bytes = Vec::new();
    (workers as u64).put(&mut bytes);
    let added: Vec<u64> = tallies
        .iter()
        .zip(&before)
        .map(|(t, b)| t.load(Relaxed).wrapping_sub(*b))
        .collect();
    added.put(&mut bytes);
    taken.len().put(&mut bytes);
    for (g, r) in &taken {
        g.put(&mut bytes);
        match r {
            Ok(v) => {
                bytes.push(0);
                v.put(&mut bytes);
            }
            Err(e) => {
                bytes.push(1);
                e.to_string().put(&mut bytes);
            }
        }
        for slot in &slots[g * group..((g + 1) * group).min(slots.len())] {
            // A state that does not encode is sent as none, and fails on every rank below.
            save(slot).put(&mut bytes);
        }
    }
    let all = all_gather_bytes(&bytes);
    let wire = |e: WireError| TrainError::Game(e.to_string());
    let mut results: Vec<Option<Result<R, TrainError>>> = (0..n_groups).map(|_| None).collect();
    let mut misses = 0u64;
    let mut outcome = Ok(());
    for (r, msg) in all.iter().enumerate() {
        let mut inp = &msg[..];
        let read = (|| -> Result<(), TrainError> {
            misses += u64::take(&mut inp).map_err(wire)?;
            let added: Vec<u64> = Wire::take(&mut inp).map_err(wire)?;
            if added.len() != tallies.len() {
                return Err(TrainError::Game(format!(
                    "rank {r} sent {} tallies, not {}",
                    added.len(),
                    tallies.len()
                )));
            }
            if r != rank {
                for (t, a) in tallies.iter().zip(added) {
                    t.fetch_add(a, Relaxed);
                }
            }
            let count = usize::take(&mut inp).map_err(wire)?;
            for _ in 0..count {
                let g = usize::take(&mut inp).map_err(wire)?;
                if g >= n_groups || results[g].is_some() {
                    return Err(TrainError::Game(format!(
                        "rank {r} sent group {g}, which it was not given"
                    )));
                }
                let result = match u8::take(&mut inp).map_err(wire)? {
                    0 => Ok(R::take(&mut inp).map_err(wire)?),
                    _ => {
                        let m = String::take(&mut inp).map_err(wire)?;
                        let (a, b) = (g * group, ((g + 1) * group).min(slots.len()) - 1);
                        let which = if a == b {
                            format!("environment {a}")
                        } else {
                            format!("environments {a}-{b}")
                        };
                        Err(TrainError::Game(format!("{which}, on rank {r}: {m}")))
                    }
                };
                results[g] = Some(result);
                for i in g * group..((g + 1) * group).min(slots.len()) {
                    let file: Option<Vec<u8>> = Wire::take(&mut inp).map_err(wire)?;
                    // Every rank, the sender too, fails on a state that did not encode.
                    let file = file.ok_or_else(|| {
                        TrainError::Game(format!(
                            "rank {r} could not encode environment {i}'s state"
                        ))
                    })?;
                    // A state that does not load fails on the ranks that read it, and
                    // their error ends the job.
                    if r != rank {
                        load(&mut slots[i], &file, i).map_err(|e| {
                            TrainError::Game(format!("environment {i}'s state from rank {r}: {e}"))
                        })?;
                    }
                }
            }
            Ok(())
        })();
        if let Err(e) = read {
            outcome = Err(e);
            break;
        }
    }
    // Every worker on every rank ended on one `None`: the counter's next batch starts past
    // them. A message that did not decode is an error on the rank that read it, and the job
    // then ends (the caller aborts), so the counter is not used again.
    units.close(misses);
    if let Err(e) = outcome {
        return Some(Err(e));
    }
    let mut out = Vec::with_capacity(n_groups);
    for (g, r) in results.into_iter().enumerate() {
        match r {
            Some(Ok(v)) => out.push(v),
            Some(Err(e)) => return Some(Err(e)),
            None => {
                return Some(Err(TrainError::Game(format!(
                    "no rank stepped environment group {g}"
                ))));
            }
        }
    }
    Some(Ok(out))
}
