//! Deterministic rollouts whose traces are the golden files: what `hgr-run replay`
//! prints, what `hgr-tests` compares and what the wasm32 and thumbv7em harnesses check.
//!
//! For MazeBase the golden rollout is the seed's episode ([`crate::maze`]). For a
//! continuous environment (AntGather) the golden rollout is the controller fed
//! [`OBS_STEPS`] synthetic observations drawn from the seed ([`obs_trace`]), since the
//! MuJoCo simulator is host-only; it pins the dense path, the difference encoder and the
//! bin mapping.
use core::fmt::Write;

use hgr_core::rng::Pcg32;

use crate::agent::Agent;
use crate::control::Controller;
use crate::error::Error;
use crate::spec::Env;
use crate::trace::write_bits;

/// Steps of a synthetic-observation trace: three teacher periods of AntGather's T_Tea 50
/// minus a bit, so the teacher acts three times.
pub const OBS_STEPS: u32 = 120;
/// The PCG32 stream the synthetic observations are drawn from.
pub const OBS_STREAM: u64 = 0x6f62_7374;
/// Most heads a trace line prints.
const MAX_HEADS: usize = 64;

/// Writes the golden trace of `agent` for `seed`: [`crate::maze::maze_trace`] for MazeBase
/// (the blob's task), [`obs_trace`] of [`OBS_STEPS`] steps for a continuous environment.
pub fn replay<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    agent: &Agent<OBS, H, K, A>,
    seed: u64,
    out: &mut dyn Write,
) -> Result<(), Error> {
    replay_with(agent, seed, false, out)
}

/// [`replay`], with the maze drawn after every step when `frames` is set (MazeBase; the
/// frames are for people and not part of the golden traces).
pub fn replay_with<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    agent: &Agent<OBS, H, K, A>,
    seed: u64,
    frames: bool,
    out: &mut dyn Write,
) -> Result<(), Error> {
    replay_decoded(agent, seed, crate::maze::Decoding::Greedy, frames, out)
}

/// [`replay_with`] with a MazeBase student's actions picked by `decoding` (the trace's
/// header names any decoding but plain greedy; a continuous agent ignores it).
pub fn replay_decoded<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    agent: &Agent<OBS, H, K, A>,
    seed: u64,
    decoding: crate::maze::Decoding,
    frames: bool,
    out: &mut dyn Write,
) -> Result<(), Error> {
    match agent.spec()?.env() {
        Env::MazeBase { .. } => crate::maze::maze_trace(agent, seed, None, decoding, frames, out),
        Env::AntGather { .. } => obs_trace(agent, seed, OBS_STEPS, out),
    }
}

/// The trace of a continuous-action agent fed `steps` observations, each value uniform in
/// `[−1, 1)` from `Pcg32::for_stream(seed, OBS_STREAM)`, in order.
///
/// One line per step: `step`, the greedy bin of every head, their continuous values and
/// the code `g` the student acted on; before it, when the teacher acted, a `teacher` line
/// with its code `z`.
pub fn obs_trace<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    agent: &Agent<OBS, H, K, A>,
    seed: u64,
    steps: u32,
    out: &mut dyn Write,
) -> Result<(), Error> {
    let mut controller = Controller::new(agent)?;
    let spec = *controller.spec();
    let heads = spec.heads();
    if heads > MAX_HEADS {
        return Err(Error::CapacityExceeded {
            what: "trace heads",
            needed: heads,
            capacity: MAX_HEADS,
        });
    }
    let n_obs = spec.teacher_obs();
    if n_obs > OBS {
        return Err(Error::CapacityExceeded {
            what: "teacher observation",
            needed: n_obs,
            capacity: OBS,
        });
    }
    writeln!(
        out,
        "# hgr obs-trace v1 env={} seed={seed} steps={steps} t_teacher={}",
        spec.env().name(),
        spec.t_teacher()
    )?;
    let mut rng = Pcg32::for_stream(seed, OBS_STREAM);
    let mut obs = [0.0f32; OBS];
    let mut actions = [0u8; MAX_HEADS];
    let mut values = [0.0f32; MAX_HEADS];
    for _ in 0..steps {
        for v in &mut obs[..n_obs] {
            *v = 2.0 * rng.next_f32() - 1.0;
        }
        let d = controller.act_continuous(&obs[..n_obs], &mut actions, &mut values)?;
        if d.teacher_acted {
            write!(out, "teacher step={} z=", d.step)?;
            write_bits(out, controller.code())?;
            out.write_char('\n')?;
        }
        write!(out, "step={} actions=", d.step)?;
        for (i, a) in actions[..heads].iter().enumerate() {
            if i > 0 {
                out.write_char(',')?;
            }
            write!(out, "{a}")?;
        }
        out.write_str(" values=")?;
        write_bits(out, &values[..heads])?;
        out.write_str(" g=")?;
        write_bits(out, controller.goal())?;
        out.write_char('\n')?;
    }
    Ok(())
}
