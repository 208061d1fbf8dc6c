//! The networks as trained on MazeBase, and their per-sample PPO gradients.
//!
//! MazeBase observations are binary and sparse, so every first layer is fed the active
//! indices (forward and backward). The input width is the capacity of the largest map
//! (12×12×7 = 1008); a smaller map uses the first `W·H·7` columns and leaves the rest at
//! zero, so one compiled network type serves every size.
use hgr_core::heads::HeadLayout;
use hgr_core::maze::{self, ActiveIndices};
use hgr_core::policy::{Monitor, MonitorActs, Obs};
use hgr_core::rng::Pcg32;

use crate::grad::{self, Tensors};
use crate::init;
use crate::loss::{self, LossCoefs, LossStats, Target};
use crate::ppo::PpoModel;

/// Input capacity of MazeBase networks: the largest map's observation length.
pub const OBS_CAP: usize = maze::MAX_OBS_LEN;
/// Hidden width of every network (paper: 64).
pub const HIDDEN: usize = 64;
/// Most active indices a generated MazeBase observation has (12×12 Task 3: 11 wall blocks,
/// 4 corners, agent, door, goal, key, picked key), with room to spare.
pub const ACTIVE_CAP: usize = 32;
/// Expected number of active inputs, the effective fan-in of a sparse first layer.
pub const TYPICAL_ACTIVE: usize = 16;

/// The monitor (and the flat PPO agent): two tanh layers over the observation and the time
/// fraction, six actions (the environment's `stop` is the monitor's STOP) and a value.
pub type MazeMonitor = Monitor<{ OBS_CAP + 1 }, HIDDEN, { maze::N_ACTIONS }>;

/// The one-head layout of MazeBase actions.
pub fn action_layout() -> HeadLayout {
    match HeadLayout::new(1, maze::N_ACTIONS) {
        Ok(l) => l,
        Err(_) => unreachable!("1 × 6 is a valid layout"),
    }
}

/// A sparse observation stored inline in a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SparseObs {
    active: [u16; ACTIVE_CAP],
    len: u8,
}

impl SparseObs {
    /// Copies an observation; `None` if it has more than [`ACTIVE_CAP`] active indices.
    pub fn new(active: &[u16]) -> Option<SparseObs> {
        if active.len() > ACTIVE_CAP {
            return None;
        }
        let mut out = SparseObs {
            active: [0; ACTIVE_CAP],
            len: active.len() as u8,
        };
        out.active[..active.len()].copy_from_slice(active);
        Some(out)
    }

    /// From an observation buffer; an error naming the count if it does not fit.
    pub fn from_buffer(obs: &ActiveIndices) -> Result<SparseObs, String> {
        SparseObs::new(obs.as_slice()).ok_or_else(|| {
            format!(
                "observation has {} active indices, more than the {ACTIVE_CAP} a sample holds",
                obs.len()
            )
        })
    }

    /// The active indices, ascending.
    pub fn as_slice(&self) -> &[u16] {
        &self.active[..usize::from(self.len)]
    }
}

/// One monitor/flat-agent sample: observation, time fraction, action taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorInput {
    /// The state.
    pub obs: SparseObs,
    /// Fraction of the step budget used before acting.
    pub time: f32,
    /// Action taken.
    pub action: u8,
}

/// A freshly initialised monitor-shaped network.
pub fn new_monitor(rng: &mut Pcg32) -> Box<MazeMonitor> {
    let mut net = Box::new(MazeMonitor::ZERO);
    init::uniform(&mut net.l1, TYPICAL_ACTIVE, 1.0, rng);
    init::uniform(&mut net.l2, HIDDEN, 1.0, rng);
    init::uniform(&mut net.pi, HIDDEN, 0.01, rng);
    init::uniform(&mut net.v, HIDDEN, 1.0, rng);
    net
}

impl PpoModel for MazeMonitor {
    type Input = MonitorInput;

    fn zeroed(&self) -> Box<Self> {
        Box::new(MazeMonitor::ZERO)
    }

    fn sample_grad(
        &self,
        input: &MonitorInput,
        target: &Target,
        coefs: &LossCoefs,
        scale: f32,
        grad: &mut Self,
        stats: &mut LossStats,
    ) -> Result<(), hgr_core::Error> {
        let obs = Obs::Sparse(input.obs.as_slice());
        let mut acts = MonitorActs::ZERO;
        self.forward(obs, input.time, &mut acts)?;
        let mut d_logits = [0.0f32; maze::N_ACTIONS];
        let d_value = loss::categorical(
            &acts.logits,
            action_layout(),
            &[input.action],
            acts.value,
            target,
            coefs,
            scale,
            &mut d_logits,
            stats,
        );
        grad::monitor_backward(self, obs, input.time, &acts, &d_logits, d_value, grad);
        Ok(())
    }
}

/// Checks that two parameter sets are bit-identical (for determinism tests and resume).
pub fn same_bits<T: Tensors>(a: &T, b: &T) -> bool {
    a.tensors()
        .iter()
        .zip(b.tensors())
        .all(|(x, y)| x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()))
}
