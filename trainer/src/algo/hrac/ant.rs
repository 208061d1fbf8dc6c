//! HRAC on AntGather: the ant's HGR trainer with HSP's pretraining, and every teacher code
//! projected onto the k-step adjacent region of the current state in fine-tuning (the
//! MazeBase version, its projection and its differences from the original HRAC are in
//! [`crate::algo::hrac`]; this module says only what is particular to the ant).
//!
//! # What is built
//! - **Pretraining**: [`AntHgrTrainer`]'s monitor–student game on the plain ant with the
//!   `[ant]` section's switches; `--algo hrac` turns relay and penalty off, so the
//!   pretraining is HSP's and the only difference from HSP is the constraint.
//! - **Adjacent region, in code space**: the ball `‖z − φ(s_t)‖ ≤ r` around the current
//!   state's code, intersected with the code box `[−5, 5]^K`, exactly as on MazeBase. The
//!   issue (and DESIGN.md) describe the ant's region as a ball around the current *position*
//!   (torso x-y). That ball cannot be imposed here: the ant's teacher does not propose an
//!   x-y point but a code `z` for the student's difference encoder (`g = z − φ(s)`, eq. 7),
//!   and φ reads all 125 values, so there is no map from an x-y ball into codes (φ has no
//!   inverse, and a code says nothing certain about the x-y position it leads to). A ball in
//!   x-y would need a teacher acting in x-y, which is another architecture than the one
//!   HGR and HSP are compared on. The code-space ball is the honest counterpart: with the
//!   difference encoder it is simply `‖g‖ ≤ r` on the student's own goal input, i.e. the
//!   teacher may only ask for as much change as the student is seen to make in k steps.
//!   Because pretraining places states the student reaches from one another close in φ
//!   (its reward is torso x-y proximity, D), a small code distance stands for a small
//!   x-y displacement the student can reach, which is what HRAC's adjacency stands for.
//! - **Radius**: estimated once, when fine-tuning starts: the pretrained monitor (the
//!   policy that proposed every pretraining target) plays `samples` turns of k moves from
//!   fresh resets of the plain ant (its time input runs over turns of T_M, as in the game),
//!   and r is the `quantile` of `‖φ(s_k) − φ(s_0)‖`. A turn in which the ant dies ends
//!   there and counts with the distance it reached. `radius` fixes r instead. These
//!   sampling steps are not counted in the run's environment steps (as on MazeBase): they
//!   are a measurement of the pretrained policy, not training.
//! - **Projection**: [`crate::algo::hrac::project_code`] (clarabel's second-order-cone program,
//!   with its closed forms), through the same [`crate::algo::hgr::CodeMap`] hook as on MazeBase.
//!   The ant's teacher learns by PPO on its raw Gaussian action; the map is part of its
//!   environment.
//! - **Evaluation**: `eval/episode_reward` is the greedy teacher + student with the
//!   projection, in the trainer ([`AntHgrTrainer::greedy_action`] with the map); the
//!   runtime's blob has no projection, so no `agent.blob` is written.
//!
//! # Where this differs from the original HRAC on the ant
//! As on MazeBase (no learned adjacency network, a hard projection instead of the hinge
//! penalty, the on-policy PPO teacher in code space instead of TD3 in state space), plus
//! the code-space ball above where the original's ant subgoals (and its adjacency
//! distances) are x-y positions. k defaults to T_Tea = 50, one teacher macro-step (the
//! original uses its high-level interval, 10 low-level steps in its ant tasks).
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use hgr_core::maze::TRAINING_SEED_BIT;
use hgr_core::policy::{MonitorActs, Obs};
use hgr_core::rng::Pcg32;
use mujoco_rs::prelude::MjModel;
use serde::{Deserialize, Serialize};

use crate::algo::hgr::ant::{AntHgrConfig, AntHgrTrainer, Stage};
use crate::algo::hrac::quantile;
use crate::engine::ppo::TrainError;
use crate::env::ant::gather::EPISODE_STEPS;
use crate::env::ant::{Ant, OBS_ANT};
use crate::nets::ant::{AntMonitor, AntPhi, CODE};
use crate::run::metrics::Row;

// The ant's codes go through MazeBase's code map: the two code sizes must agree.
const _: () = assert!(CODE == crate::nets::maze::CODE);

/// HRAC's region on the ant (`[ant_hrac]` in a config file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AntHracSettings {
    /// k of the k-step adjacent region (default T_Tea = 50: one teacher macro-step).
    pub k: usize,
    /// Quantile of k-step code distances that sets the radius (default 0.9).
    pub quantile: f64,
    /// Monitor turns sampled to estimate the radius.
    pub samples: usize,
    /// A fixed radius instead of the estimate.
    pub radius: Option<f32>,
}

impl Default for AntHracSettings {
    fn default() -> Self {
        AntHracSettings {
            k: 50,
            quantile: 0.9,
            samples: 128,
            radius: None,
        }
    }
}

impl AntHracSettings {
    /// Checks every value, naming the first bad one by its key.
    pub fn validate(&self) -> Result<(), String> {
        if self.k == 0 || self.k > EPISODE_STEPS as usize {
            return Err(format!(
                "k must be in 1..={EPISODE_STEPS} (an episode), got {}",
                self.k
            ));
        }
        if !(self.quantile > 0.0 && self.quantile <= 1.0) {
            return Err(format!("quantile must be in (0, 1], got {}", self.quantile));
        }
        if self.samples == 0 || self.samples > 100_000 {
            return Err(format!(
                "samples must be in 1..=100000, got {}",
                self.samples
            ));
        }
        if let Some(r) = self.radius
            && !(r.is_finite() && r > 0.0)
        {
            return Err(format!("radius must be positive and finite, got {r}"));
        }
        Ok(())
    }
}

/// An HRAC run on the ant: the ant's HGR settings plus the region's.
#[derive(Debug, Clone, PartialEq)]
pub struct AntHracConfig {
    /// The ant's HGR machinery (`--algo hrac` turns relay and penalty off).
    pub hgr: AntHgrConfig,
    /// The region.
    pub hrac: AntHracSettings,
}

/// The k-step code distances `‖φ(s_k) − φ(s_0)‖` of `samples` monitor turns (sampled
/// actions) from fresh resets of the plain ant with training seeds drawn from `rng`. The
/// monitor's time input is the fraction of its `t_monitor`-step turn used, restarting every
/// `t_monitor` moves; a turn ends early where the ant dies.
pub fn k_step_distances(
    monitor: &AntMonitor,
    phi: &AntPhi,
    model: &Arc<MjModel>,
    t_monitor: usize,
    k: usize,
    samples: usize,
    rng: &mut Pcg32,
) -> Result<Vec<f32>, TrainError> {
    let err = |e: String| TrainError::Game(format!("hrac radius: {e}"));
    let mut ant =
        Ant::new(Arc::clone(model), TRAINING_SEED_BIT).map_err(|e| err(format!("{e:#}")))?;
    let mut obs = [0.0f32; OBS_ANT];
    let mut acts = MonitorActs::ZERO;
    let mut out = Vec::with_capacity(samples);
    let t_monitor = t_monitor.max(1);
    for _ in 0..samples {
        let seed =
            ((u64::from(rng.next_u32()) << 32) | u64::from(rng.next_u32())) | TRAINING_SEED_BIT;
        ant.reset(seed);
        ant.observe(&mut obs);
        let start = phi.embed(Obs::Dense(&obs))?;
        for t in 0..k {
            let time = (t % t_monitor) as f32 / t_monitor as f32;
            monitor.forward(Obs::Dense(&obs), time, &mut acts)?;
            let (bins, _) = crate::algo::hgr::ant::sample_bins(&acts.logits, rng)?;
            let died = ant
                .step(&crate::env::ant::action_of(&bins))
                .map_err(|e| err(e.to_string()))?
                .died;
            ant.observe(&mut obs);
            if died {
                break;
            }
        }
        let end = phi.embed(Obs::Dense(&obs))?;
        let d: f32 = start
            .iter()
            .zip(&end)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f32>()
            .sqrt();
        if !d.is_finite() {
            return Err(err(format!("a k-step code distance is {d}")));
        }
        out.push(d);
    }
    Ok(out)
}

/// An HRAC run on the ant in progress.
#[derive(Debug)]
pub struct AntHracTrainer {
    cfg: AntHracConfig,
    inner: AntHgrTrainer,
    radius: Option<f32>,
    moved: Arc<AtomicU64>,
    total: Arc<AtomicU64>,
}

/// The checkpoint: the ant HGR trainer's sealed checkpoint and the radius.
#[derive(Debug, Serialize, Deserialize)]
struct AntHracCheckpoint {
    hrac: AntHracSettings,
    inner: Vec<u8>,
    radius: Option<f32>,
}

impl AntHracTrainer {
    /// The name in checkpoints and logs.
    pub const ALGO: &'static str = "hrac-ant";

    /// A new run.
    pub fn new(cfg: AntHracConfig) -> Result<Self, String> {
        cfg.hrac.validate().map_err(|e| format!("ant_hrac.{e}"))?;
        let inner = AntHgrTrainer::new(cfg.hgr.clone())?;
        let mut t = AntHracTrainer {
            cfg,
            inner,
            radius: None,
            moved: Arc::new(AtomicU64::new(0)),
            total: Arc::new(AtomicU64::new(0)),
        };
        if let Some(r) = t.cfg.hrac.radius {
            t.set_radius(r);
        }
        Ok(t)
    }

    /// The region's radius, once known.
    pub fn radius(&self) -> Option<f32> {
        self.radius
    }

    /// The ant HGR machinery.
    pub fn inner(&self) -> &AntHgrTrainer {
        &self.inner
    }

    fn set_radius(&mut self, r: f32) {
        self.radius = Some(r);
        self.inner.set_code_map(Some(crate::algo::hrac::code_map(
            r,
            Arc::clone(&self.moved),
            Arc::clone(&self.total),
        )));
    }

    /// Estimates the radius from the pretrained monitor and φ (module doc), on a stream of
    /// its own so that the estimate is the same bits on resume.
    fn estimate_radius(&self) -> Result<f32, TrainError> {
        let mut rng = Pcg32::for_stream(self.cfg.hgr.seed, 900_001);
        let mut d = k_step_distances(
            self.inner.monitor(),
            &self.inner.student().phi,
            self.inner.model(),
            self.cfg.hgr.game.t_monitor,
            self.cfg.hrac.k,
            self.cfg.hrac.samples,
            &mut rng,
        )?;
        // A zero radius would pin every subgoal to the current code.
        Ok(quantile(&mut d, self.cfg.hrac.quantile).max(1e-3))
    }

    /// One ant HGR iteration with the region in place once fine-tuning starts; the row is
    /// the ant HGR row (its evaluation with the projection once there is a radius) plus
    /// `hrac/radius` and `hrac/projected` (the fraction of this iteration's proposals the
    /// projection moved).
    pub fn iterate(&mut self) -> Result<Row, TrainError> {
        if self.radius.is_none() && self.inner.stage() == Stage::Finetune {
            let r = self.estimate_radius()?;
            self.set_radius(r);
        }
        self.moved.store(0, Ordering::Relaxed);
        self.total.store(0, Ordering::Relaxed);
        let mut row =
            <crate::algo::hgr::Gather as crate::algo::hgr::HgrEnv>::row(&self.inner.iterate()?);
        let (moved, total) = (
            self.moved.load(Ordering::Relaxed),
            self.total.load(Ordering::Relaxed),
        );
        row.push(("hrac/radius", f64::from(self.radius.unwrap_or(0.0))));
        row.push((
            "hrac/projected",
            if total == 0 {
                0.0
            } else {
                moved as f64 / total as f64
            },
        ));
        Ok(row)
    }

    /// Everything to continue bit for bit.
    pub fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        let ck = AntHracCheckpoint {
            hrac: self.cfg.hrac.clone(),
            inner: self.inner.checkpoint()?,
            radius: self.radius,
        };
        crate::run::encode(Self::ALGO, &ck)
    }

    /// The run `checkpoint` saved, for `cfg`.
    pub fn restore(cfg: AntHracConfig, bytes: &[u8]) -> Result<Self, String> {
        let ck: AntHracCheckpoint = crate::run::decode(bytes, Self::ALGO)?;
        crate::run::check_same_run(&ck.hrac, &cfg.hrac)?;
        cfg.hrac.validate().map_err(|e| format!("ant_hrac.{e}"))?;
        let inner = AntHgrTrainer::restore(cfg.hgr.clone(), &ck.inner)?;
        let mut t = AntHracTrainer {
            cfg,
            inner,
            radius: None,
            moved: Arc::new(AtomicU64::new(0)),
            total: Arc::new(AtomicU64::new(0)),
        };
        if let Some(r) = ck.radius {
            if !(r.is_finite() && r > 0.0) {
                return Err(format!("checkpoint radius {r} is not positive and finite"));
            }
            t.set_radius(r);
        }
        Ok(t)
    }
}

impl crate::run::Algorithm for AntHracTrainer {
    fn name(&self) -> &'static str {
        Self::ALGO
    }

    fn iterate(&mut self) -> Result<Row, TrainError> {
        AntHracTrainer::iterate(self)
    }

    fn global_step(&self) -> u64 {
        self.inner.global_step()
    }

    fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        AntHracTrainer::checkpoint(self)
    }

    /// None: the runtime's agent has no subgoal projection, so a blob would deploy another
    /// agent than the one evaluated.
    fn export_blob(&self) -> anyhow::Result<Option<Vec<u8>>> {
        Ok(None)
    }

    fn learned(&self) -> Vec<&[f32]> {
        crate::run::Algorithm::learned(&self.inner)
    }
}
