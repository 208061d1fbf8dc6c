//! The ant of the paper's AntGather benchmark (Section IV-B), simulated by MuJoCo through
//! `mujoco-rs`.
//!
//! - [`Ant`]: the plain ant in the walled arena, the self-play environment of pretraining
//!   (no objects; [`distance`] is its D and [`EPSILON`] its ε).
//! - [`gather::AntGather`]: the ant with apples and bombs, the fine-tuning task.
//!
//! The model is `assets/ant_gather.xml`, embedded in the binary. One [`Ant`] owns its
//! `MjData` and shares the compiled model through an [`Arc`], so that environments can run on
//! several threads.
use std::sync::Arc;

use anyhow::{Context, Result};
use hgr_core::rng::Pcg32;
use mujoco_rs::prelude::*;

pub mod deploy;
pub mod gather;

/// The ant and arena, as MJCF.
pub const ANT_XML: &str = include_str!("../../../assets/ant_gather.xml");

/// Values of `qpos`: the free root joint (position 3, quaternion 4) and 8 hinges.
pub const N_QPOS: usize = 15;
/// Values of `qvel`: 6 for the root and 8 hinges.
pub const N_QVEL: usize = 14;
/// Bodies of the model, the world included.
pub const N_BODIES: usize = 14;
/// Values of the clipped external contact forces, 6 per body.
pub const N_CFRC: usize = 6 * N_BODIES;
/// Length of the ant's observation: qpos, qvel, clipped cfrc_ext, torso rotation matrix (9)
/// and torso position (3). The student sees exactly these.
pub const OBS_ANT: usize = N_QPOS + N_QVEL + N_CFRC + 9 + 3;
/// Where each part of the observation starts.
pub const OBS_QPOS: usize = 0;
/// Start of `qvel` in the observation.
pub const OBS_QVEL: usize = OBS_QPOS + N_QPOS;
/// Start of the clipped `cfrc_ext` in the observation.
pub const OBS_CFRC: usize = OBS_QVEL + N_QVEL;
/// Start of the torso's rotation matrix (row-major, MuJoCo's `xmat`) in the observation.
pub const OBS_TORSO_ROT: usize = OBS_CFRC + N_CFRC;
/// Start of the torso's position (MuJoCo's `xpos`) in the observation.
pub const OBS_TORSO_POS: usize = OBS_TORSO_ROT + 9;

// `hgr_core::subgoal` (no_std, shared with the runtime) names this layout by its own
// constants: they must be these.
const _: () = assert!(
    hgr_core::subgoal::ANT_OBS == OBS_ANT
        && hgr_core::subgoal::ANT_QPOS_X == OBS_QPOS
        && hgr_core::subgoal::ANT_TORSO_ROT == OBS_TORSO_ROT
        && hgr_core::subgoal::ANT_TORSO_POS == OBS_TORSO_POS
);

/// Action heads, one per motor.
pub const N_HEADS: usize = 8;
/// Bins per action head.
pub const N_BINS: usize = 5;
/// The torque each bin stands for.
pub const BIN_TORQUES: [f64; N_BINS] = [-150.0, -75.0, 0.0, 75.0, 150.0];
/// The ant is dead when its torso's height leaves this range.
pub const TORSO_Z_RANGE: (f64, f64) = (0.2, 1.0);
/// Reward on the step the ant dies.
pub const DEATH_REWARD: f32 = -10.0;
/// Standard deviation of the reset noise on `qpos`.
pub const QPOS_NOISE: f64 = 0.01;
/// Standard deviation of the reset noise on `qvel`.
pub const QVEL_NOISE: f64 = 0.1;
/// Self-play success threshold on [`distance`].
pub const EPSILON: f32 = 0.25;

/// One action: a bin (`0..N_BINS`) per head.
pub type Action = [usize; N_HEADS];

/// An action bin outside `0..N_BINS`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BadBin {
    /// The head (motor) it was given for.
    pub head: usize,
    /// The bin given.
    pub bin: usize,
}

impl std::fmt::Display for BadBin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "action bin {} of head {} is out of range 0..{N_BINS}",
            self.bin, self.head
        )
    }
}

impl std::error::Error for BadBin {}

/// The motor torque of one action bin, or [`BadBin`] (head 0) if `bin >= N_BINS`.
pub fn bin_torque(bin: usize) -> Result<f64, BadBin> {
    BIN_TORQUES.get(bin).copied().ok_or(BadBin { head: 0, bin })
}

/// The action of one bin per head from the heads' `u8` choices.
#[must_use]
pub fn action_of(bins: &[u8; N_HEADS]) -> Action {
    core::array::from_fn(|k| usize::from(bins[k]))
}

/// D for self-play on the ant: the distance between the torsos' x-y positions of two
/// observations.
#[must_use]
pub fn distance(a: &[f32], b: &[f32]) -> f32 {
    xy_distance(a[OBS_TORSO_POS], a[OBS_TORSO_POS + 1], b)
}

/// The distance from the point (`x`, `y`) to the torso x-y of the observation `b`.
#[must_use]
fn xy_distance(x: f32, y: f32, b: &[f32]) -> f32 {
    let dx = x - b[OBS_TORSO_POS];
    let dy = y - b[OBS_TORSO_POS + 1];
    (dx * dx + dy * dy).sqrt()
}

/// Compiles the embedded model once; every environment shares it.
pub fn load_model() -> Result<Arc<MjModel>> {
    let model = MjModel::from_xml_string(ANT_XML).context("MuJoCo could not load the ant MJCF")?;
    Ok(Arc::new(model))
}

/// A saved simulation state (what the relay and the monitor's reset go back to): what the
/// physics reads, so that a restored state observes exactly what the saved one did.
#[derive(Debug, Clone, PartialEq)]
pub struct AntState {
    /// Generalised positions.
    pub qpos: [f64; N_QPOS],
    /// Generalised velocities.
    pub qvel: [f64; N_QVEL],
    /// The controls of the step that led here (they enter the contact forces the
    /// observation holds).
    pub ctrl: [f64; N_HEADS],
    /// The constraint solver's warm start (its starting accelerations; the contact forces
    /// it finds depend on it).
    pub qacc_warmstart: [f64; N_QVEL],
}

/// The plain ant: physics, reset noise, death and the 125-value observation.
#[derive(Debug)]
pub struct Ant {
    data: MjData<Arc<MjModel>>,
    torso: usize,
    init_qpos: [f64; N_QPOS],
    rng: Pcg32,
}

/// What one step did to the ant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AntStep {
    /// The torso left [`TORSO_Z_RANGE`] or the state stopped being finite.
    pub died: bool,
}

impl Ant {
    /// A new ant on `model`, reset with noise from `seed`.
    pub fn new(model: Arc<MjModel>, seed: u64) -> Result<Self> {
        let torso = model
            .name_to_id(MjtObjBase::mjOBJ_BODY, "torso")
            .context("the ant model has no `torso` body")?;
        anyhow::ensure!(
            model.ffi().nq as usize == N_QPOS
                && model.ffi().nv as usize == N_QVEL
                && model.ffi().nbody as usize == N_BODIES
                && model.ffi().nu as usize == N_HEADS,
            "the ant model has unexpected sizes"
        );
        let data = MjData::new(model);
        let mut init_qpos = [0.0; N_QPOS];
        init_qpos.copy_from_slice(data.qpos());
        let mut ant = Self {
            data,
            torso,
            init_qpos,
            rng: Pcg32::for_stream(seed, 0),
        };
        ant.reset(seed);
        Ok(ant)
    }

    /// Resets to the initial pose plus N(0, 0.01) on `qpos` and N(0, 0.1) on `qvel`, the
    /// noise drawn from `seed`.
    pub fn reset(&mut self, seed: u64) {
        self.rng = Pcg32::for_stream(seed, 0);
        self.data.reset();
        let mut state = AntState {
            qpos: self.init_qpos,
            qvel: [0.0; N_QVEL],
            ctrl: [0.0; N_HEADS],
            qacc_warmstart: [0.0; N_QVEL],
        };
        for q in &mut state.qpos {
            *q += QPOS_NOISE * f64::from(self.rng.normal());
        }
        for v in &mut state.qvel {
            *v = QVEL_NOISE * f64::from(self.rng.normal());
        }
        self.restore(&state);
    }

    /// The current state.
    #[must_use]
    pub fn state(&self) -> AntState {
        let mut state = AntState {
            qpos: [0.0; N_QPOS],
            qvel: [0.0; N_QVEL],
            ctrl: [0.0; N_HEADS],
            qacc_warmstart: [0.0; N_QVEL],
        };
        state.qpos.copy_from_slice(self.data.qpos());
        state.qvel.copy_from_slice(self.data.qvel());
        state.ctrl.copy_from_slice(self.data.ctrl());
        state
            .qacc_warmstart
            .copy_from_slice(self.data.qacc_warmstart());
        state
    }

    /// Goes back to `state` (positions, velocities, controls and the solver's warm start)
    /// and recomputes everything the observation reads: the same observation, bit for bit,
    /// as when the state was saved.
    pub fn restore(&mut self, state: &AntState) {
        self.data.qpos_mut().copy_from_slice(&state.qpos);
        self.data.qvel_mut().copy_from_slice(&state.qvel);
        self.data.ctrl_mut().copy_from_slice(&state.ctrl);
        self.data
            .qacc_warmstart_mut()
            .copy_from_slice(&state.qacc_warmstart);
        self.data.forward();
        self.data.rne_post_constraint();
    }

    /// Applies `action` for one 0.02 s step. A bin out of range is an error, and then
    /// nothing has changed.
    pub fn step(&mut self, action: &Action) -> Result<AntStep, BadBin> {
        let mut torques = [0.0; N_HEADS];
        for (head, (t, &bin)) in torques.iter_mut().zip(action).enumerate() {
            *t = bin_torque(bin).map_err(|_| BadBin { head, bin })?;
        }
        self.data.ctrl_mut().copy_from_slice(&torques);
        let bad_before = self.bad_state_warnings();
        // `mj_step` with RK4, minus work already done: it is checkPos, checkVel, a full
        // forward pass, checkAcc and the Runge-Kutta stages. The state has not moved since
        // the forward pass after the previous step (or `restore`), so its position and
        // velocity stages (kinematics, collisions, inertia, constraint set-up) still hold;
        // only the controls changed, and they enter in the acceleration stage. Unless a
        // check reset the data (then everything is recomputed), the same bits as `mj_step`
        // come out (tested against it).
        self.data.check_pos();
        self.data.check_vel();
        if self.bad_state_warnings() == bad_before {
            self.data.forward_skip(MjtStage::mjSTAGE_VEL, false);
        } else {
            self.data.forward();
        }
        self.data.check_acc();
        self.data.runge_kutta(4);
        // After an RK4 step the derived quantities (xpos, xmat, contacts) belong to the last
        // Runge-Kutta stage, not to the new qpos; one forward pass makes the observation
        // consistent (rllab does the same), and the next step starts from it. cfrc_ext is
        // only filled by the RNE post-constraint pass, which neither mj_step nor mj_forward
        // runs.
        self.data.forward();
        self.data.rne_post_constraint();
        // MuJoCo resets the data itself when the state blows up, and only counts a warning.
        let blew_up = self.bad_state_warnings() != bad_before;
        let finite = self.data.qpos().iter().all(|q| q.is_finite())
            && self.data.qvel().iter().all(|v| v.is_finite());
        let z = self.torso_pos()[2];
        let died = blew_up || !finite || !(TORSO_Z_RANGE.0..=TORSO_Z_RANGE.1).contains(&z);
        Ok(AntStep { died })
    }

    /// How often MuJoCo has found a bad position, velocity or acceleration.
    fn bad_state_warnings(&self) -> i64 {
        let warnings = self.data.warning();
        [
            MjtWarning::mjWARN_BADQPOS,
            MjtWarning::mjWARN_BADQVEL,
            MjtWarning::mjWARN_BADQACC,
        ]
        .iter()
        .map(|&w| i64::from(warnings[w as usize].number))
        .sum()
    }

    /// The torso's position (MuJoCo's `xpos`).
    #[must_use]
    pub fn torso_pos(&self) -> [f64; 3] {
        self.data.xpos()[self.torso]
    }

    /// The torso's heading: the yaw of its x axis in the world frame.
    #[must_use]
    pub fn heading(&self) -> f64 {
        let r = &self.data.xmat()[self.torso];
        r[3].atan2(r[0])
    }

    /// Writes the 125-value observation into `out[..OBS_ANT]`.
    pub fn observe(&self, out: &mut [f32]) {
        let out = &mut out[..OBS_ANT];
        let cast = |dst: &mut [f32], src: &[f64]| {
            for (d, &s) in dst.iter_mut().zip(src) {
                *d = s as f32;
            }
        };
        cast(&mut out[OBS_QPOS..OBS_QVEL], self.data.qpos());
        cast(&mut out[OBS_QVEL..OBS_CFRC], self.data.qvel());
        for (chunk, force) in out[OBS_CFRC..OBS_TORSO_ROT]
            .chunks_exact_mut(6)
            .zip(self.data.cfrc_ext())
        {
            for (d, &f) in chunk.iter_mut().zip(force) {
                *d = f.clamp(-1.0, 1.0) as f32;
            }
        }
        cast(
            &mut out[OBS_TORSO_ROT..OBS_TORSO_POS],
            &self.data.xmat()[self.torso],
        );
        cast(&mut out[OBS_TORSO_POS..OBS_ANT], &self.torso_pos());
    }

    /// The MuJoCo data, for tests and diagnostics.
    #[must_use]
    pub fn data(&self) -> &MjData<Arc<MjModel>> {
        &self.data
    }
}

/// A training episode seed from `seeds` (top bit set: evaluation seeds never have it).
pub fn training_seed(seeds: &mut Pcg32) -> u64 {
    let hi = u64::from(seeds.next_u32());
    ((hi << 32) | u64::from(seeds.next_u32())) | hgr_core::maze::TRAINING_SEED_BIT
}

/// The plain ant in the pretraining game: fresh starts are resets with seeds drawn from
/// `seeds`; success is the torso within [`EPSILON`] of the target's in x-y.
#[derive(Debug)]
pub struct AntGame<'a> {
    /// The ant.
    pub ant: &'a mut Ant,
    /// The stream of episode seeds.
    pub seeds: &'a mut Pcg32,
}

impl AntGame<'_> {
    /// The torso's x-y distance to the target observation's, in metres.
    #[inline(always)]
    fn torso_distance(&self, target_obs: &[f32; OBS_ANT]) -> f32 {
        // The observation's torso values are these positions cast to f32.
        let p = self.ant.torso_pos();
        xy_distance(p[0] as f32, p[1] as f32, target_obs)
    }
}

impl crate::env::GameEnv for AntGame<'_> {
    type Obs = [f32; OBS_ANT];
    type Action = [u8; N_HEADS];
    type Snapshot = AntState;
    const DEATH_REWARD: f32 = DEATH_REWARD;

    /// The ant's monitor has no STOP: every turn is T_M moves.
    #[inline(always)]
    fn is_stop(_: &[u8; N_HEADS]) -> bool {
        false
    }

    #[inline(always)]
    fn fresh(&mut self) -> Result<AntState, String> {
        let seed = training_seed(self.seeds);
        self.ant.reset(seed);
        Ok(self.ant.state())
    }

    #[inline(always)]
    fn restore(&mut self, s: &AntState) {
        self.ant.restore(s);
    }

    #[inline(always)]
    fn snapshot(&self) -> AntState {
        self.ant.state()
    }

    #[inline(always)]
    fn observe(&mut self) -> Result<[f32; OBS_ANT], String> {
        let mut obs = [0.0f32; OBS_ANT];
        self.ant.observe(&mut obs);
        Ok(obs)
    }

    #[inline(always)]
    fn step(&mut self, bins: &[u8; N_HEADS]) -> Result<bool, String> {
        Ok(self
            .ant
            .step(&action_of(bins))
            .map_err(|e| e.to_string())?
            .died)
    }

    #[inline(always)]
    fn reached(&self, _target: &AntState, target_obs: &[f32; OBS_ANT]) -> bool {
        self.torso_distance(target_obs) <= EPSILON
    }

    #[inline(always)]
    fn target_distance(&self, _target: &AntState, target_obs: &[f32; OBS_ANT]) -> Option<f32> {
        Some(self.torso_distance(target_obs))
    }
}

/// The compiled ant model every environment of a run shares (the algorithms hold it under
/// this name, so that only this module names MuJoCo's types).
pub type AntModel = Arc<MjModel>;

/// An AntGather run's environment settings: none beyond the paper's fixed task (the
/// `[env]` section names it; kept as a type so that the algorithms are generic over it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct GatherConfig;
