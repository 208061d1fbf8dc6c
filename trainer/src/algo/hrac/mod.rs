//! HRAC: the teacher's subgoals restricted to the k-step adjacent region of the current
//! state (Zhang et al., "Generating adjacency-constrained subgoals in hierarchical
//! reinforcement learning"), on the same student, teacher and self-play pretraining as HSP
//! — one implementation, [`HracTrainer<E>`] around [`HgrTrainer<E>`], generic over the
//! environment ([`HracEnv`]: [`maze`] for MazeBase, [`ant`] for AntGather).
//!
//! # What is built
//! - **Pretraining**: HSP's asymmetric self-play (HGR's game with relay and penalty off, the
//!   `[hgr]` section's switches as set), so the only difference from HSP is the
//!   constraint.
//! - **Adjacent region**: in code space, where the teacher acts. The teacher's code stands
//!   for a target's `φ(s*)` (the student sees it as is with the target-only encoder, or as
//!   `z − φ(s)` with the difference form), so a subgoal is reachable in k steps when its
//!   code lies near `φ(s_t)`. The region is the ball `‖g − φ(s_t)‖ ≤ r` intersected
//!   with the box of valid codes `[−5, 5]^K` (the teacher's mapping `clip(0.3·a, −1, 1)·5`
//!   cannot leave it). Both are convex, so the region is.
//! - **Radius**: estimated once, when fine-tuning starts, from pretraining data: the pretrained
//!   monitor (the policy that proposed the pretraining targets) plays `samples` k-step turns
//!   ([`HracEnv::k_step_distances`]), and r is the `quantile` of `‖φ(s_k) − φ(s_0)‖` over
//!   them, on a stream of its own (900 001) so that the estimate is the same bits on resume.
//!   These sampling steps are a measurement of the pretrained policy, not training: they are
//!   not counted in the run's environment steps. `radius` in the config fixes r instead.
//! - **Projection**: every code the teacher proposes is replaced by its Euclidean projection
//!   onto the region, `argmin_x ‖x − p‖² s.t. ‖x − c‖ ≤ r, lo ≤ x ≤ hi`, a small
//!   second-order-cone program solved with `clarabel` ([`project_clarabel`]). [`project`]
//!   returns the closed-form answer where one exists (the point already inside; the ball's
//!   radial projection when it lies in the box; the box's clamp when it lies in the ball;
//!   each is then the projection onto the intersection) and calls the solver otherwise, which
//!   keeps the solver off the hot path without changing any answer (a test checks that both
//!   agree). If the ball misses the box (possible only if φ(s_t) lies far outside it) the
//!   region is empty and the box point nearest the centre is used. It reaches HGR's
//!   fine-tuning through its [`CodeMap`] hook.
//! - **Teacher learning**: PPO on its raw Gaussian action as in HGR; the projection is part
//!   of the teacher's environment (its log-probabilities are of the raw action).
//! - **Evaluation**: the greedy teacher + student on unseen seeds *with* the projection
//!   ([`HracTrainer::evaluate`]; MazeBase's `eval/success_rate`, AntGather's
//!   `eval/episode_reward`). The runtime's blob cannot carry the projection, so no
//!   `agent.blob` is written.
//!
//! # Where this differs from the original HRAC, and why
//! - The original learns an **adjacency network** (a siamese embedding trained on
//!   k-step reachability of states visited so far, with a contrastive loss) and adds a
//!   **hinge penalty** `max(‖ψ(g) − ψ(s)‖ − ε_k, 0)` to the high-level loss, so the
//!   constraint is soft and learned. Here the embedding is the pretrained φ itself and the
//!   constraint is hard (a projection). φ is already trained by pretraining to place
//!   states the student reaches from one another close together in code space, which is
//!   what the adjacency network is trained for; a second network would need its own
//!   reachability data and training loop that MazeBase's tiny budget does not pay for. A hard
//!   projection makes "the subgoal is adjacent" true by construction, instead of a penalty
//!   whose weight is a tuning knob; the issue asks for exactly this convex form.
//! - The original works on HIRO's off-policy TD3 with relabelled goals in the state space;
//!   here the teacher is the same on-policy PPO teacher as HGR and HSP, acting in code space,
//!   so that the comparison isolates the adjacency constraint.
//! - ε_k (the radius) is a quantile of k-step code distances under the pretrained monitor,
//!   not a threshold on a learned distance.
//!
//! # MazeBase
//! `[hrac]` beside `[hgr]`; k defaults to T_Tea = 5 (one teacher macro-step), 512 radius
//! samples, each a monitor turn from a fresh training layout. HGR's own evaluation of the
//! exported blob has no projection, so HRAC replaces `eval/success_rate` with its own.
//!
//! # AntGather
//! `[hrac]` beside `[hgr]`, with the ant's defaults; k defaults to T_Tea = 50, one teacher macro-step (the
//! original uses its high-level interval, 10 low-level steps in its ant tasks), 128 radius
//! samples, each a monitor turn of k moves from a fresh reset of the plain ant (its time
//! input runs over turns of T_M, as in the game; a turn in which the ant dies ends there
//! and counts with the distance it reached). The ant HGR trainer's evaluation already runs
//! its greedy agent through the code map, so `eval/episode_reward` is kept.
//!
//! The project's original design describes the ant's region as a ball around the current
//! *position* (torso x-y), where the original's ant subgoals (and its adjacency distances)
//! are x-y positions. That ball cannot be imposed here: the ant's teacher does not propose
//! an x-y point but a code `z` for the student's difference encoder (`g = z − φ(s)`, eq. 7),
//! and φ reads all 125 values, so there is no map from an x-y ball into codes (φ has no
//! inverse, and a code says nothing certain about the x-y position it leads to). A ball in
//! x-y would need a teacher acting in x-y, which is another architecture than the one HGR
//! and HSP are compared on. The code-space ball is the honest counterpart: with the
//! difference encoder it is simply `‖g‖ ≤ r` on the student's own goal input, i.e. the
//! teacher may only ask for as much change as the student is seen to make in k steps.
//! Because pretraining places states the student reaches from one another close in φ (its
//! reward is torso x-y proximity, D), a small code distance stands for a small x-y
//! displacement the student can reach, which is what HRAC's adjacency stands for.
#[cfg(feature = "ant")]
pub mod ant;
pub mod maze;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT,
    SolverStatus, SupportedConeT,
};
use hgr_core::maze as core_maze;
use hgr_core::rng::Pcg32;
use serde::{Deserialize, Serialize};

use crate::algo::hgr::{CODE, CodeMap, HgrConfig, HgrEnv, HgrTrainer, Maze, Stage};
use crate::engine::ppo::TrainError;
use crate::run::metrics::Row;

#[cfg(feature = "ant")]
pub use self::ant::{AntHracConfig, AntHracTrainer};

/// The box of valid codes: the teacher's mapping `clip(0.3·a, −1, 1)·5` lands in
/// `[−5, 5]^K`.
pub const CODE_BOUND: f64 = 5.0;

/// HRAC settings (`[hrac]`, on either environment). The defaults are the environment's
/// ([`HracEnv::SETTINGS`]): [`HracSettings::default`] is MazeBase's, [`HracSettings::ant`]
/// AntGather's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct HracSettings {
    /// k of the k-step adjacent region (default T_Tea: MazeBase 5, AntGather 50 — one
    /// teacher macro-step).
    pub k: usize,
    /// Quantile of k-step code distances that sets the radius (default 0.9).
    pub quantile: f64,
    /// Monitor turns sampled to estimate the radius (MazeBase 512, AntGather 128).
    pub samples: usize,
    /// A fixed radius instead of the estimate (default none).
    pub radius: Option<f32>,
}

impl Default for HracSettings {
    /// MazeBase's.
    fn default() -> Self {
        Self::for_env::<Maze>()
    }
}

impl HracSettings {
    /// Environment `E`'s defaults.
    pub fn for_env<E: HracEnv>() -> Self {
        E::SETTINGS
    }

    /// AntGather's defaults: k = T_Tea = 50 (one teacher macro-step), 128 radius samples.
    pub const ANT: HracSettings = HracSettings {
        k: 50,
        quantile: 0.9,
        samples: 128,
        radius: None,
    };

    /// AntGather's defaults ([`HracSettings::ANT`]).
    pub fn ant() -> Self {
        Self::ANT
    }

    /// Checks every value for environment `E` (its bounds on k and samples), naming the
    /// first bad one by its key.
    pub fn validate_for<E: HracEnv>(&self) -> Result<(), String> {
        E::check_k(self.k)?;
        if !(self.quantile > 0.0 && self.quantile <= 1.0) {
            return Err(format!("quantile must be in (0, 1], got {}", self.quantile));
        }
        E::check_samples(self.samples)?;
        if let Some(r) = self.radius
            && !(r.is_finite() && r > 0.0)
        {
            return Err(format!("radius must be positive and finite, got {r}"));
        }
        Ok(())
    }
}

/// An HRAC run's settings on the environment `C` describes: HGR's (pretraining, teacher,
/// student) plus the region's.
#[derive(Debug, Clone, PartialEq)]
pub struct HracConfig<C = core_maze::Config> {
    /// The HGR machinery (HRAC's defaults turn relay and penalty off: HSP's pretraining).
    pub hgr: HgrConfig<C>,
    /// The region.
    pub hrac: HracSettings,
}

/// What HRAC needs of an environment beyond HGR's [`HgrEnv`]. Implemented by
/// [`Maze`] ([`maze`]) and [`crate::algo::hgr::Gather`] ([`ant`]).
pub trait HracEnv: HgrEnv {
    /// The algorithm name in checkpoints and logs (`hrac`, `hrac-ant`).
    const HRAC_ALGO: &'static str;
    /// The config file's section of the region (`hrac`), which prefixes its messages.
    const SECTION: &'static str;
    /// The region's defaults.
    const SETTINGS: HracSettings;
    /// The metrics column that HRAC's own evaluation ([`HracEnv::evaluate_projected`])
    /// replaces, after the first iteration, every `eval_every`-th and the last; none where
    /// HGR's evaluation already runs the agent through the code map.
    const EVAL_COLUMN: Option<&'static str>;

    /// The environment's bounds on `k` (the message names the key).
    fn check_k(k: usize) -> Result<(), String>;
    /// The environment's bounds on `samples` (the message names the key).
    fn check_samples(samples: usize) -> Result<(), String>;
    /// The k-step code distances `‖φ(s_k) − φ(s_0)‖` of `samples` turns of `t`'s monitor,
    /// every draw from `rng`.
    fn k_step_distances(
        t: &HgrTrainer<Self>,
        k: usize,
        samples: usize,
        rng: &mut Pcg32,
    ) -> Result<Vec<f32>, TrainError>;
    /// The greedy teacher + student with `t`'s projection (none before the radius is known)
    /// on `episodes` unseen seeds from `seed_offset`: MazeBase's success fraction,
    /// AntGather's mean episode reward.
    fn evaluate_projected(
        t: &HracTrainer<Self>,
        episodes: u64,
        seed_offset: u64,
    ) -> Result<f64, TrainError>;
}

/// The Euclidean projection of `p` onto `{x : ‖x − c‖ ≤ r, lo ≤ x ≤ hi}` by `clarabel`, as
/// the second-order-cone program `min ½‖x‖² − pᵀx` s.t. `(r, x − c) ∈ SOC`, `x ≤ hi`,
/// `−x ≤ −lo`. An error if the solver does not report a solution (for example an empty
/// region).
pub fn project_clarabel(
    p: &[f64],
    c: &[f64],
    r: f64,
    lo: f64,
    hi: f64,
) -> Result<Vec<f64>, String> {
    let n = p.len();
    assert_eq!(c.len(), n, "point and centre have the same dimension");
    let identity = CscMatrix::<f64>::identity(n);
    let q: Vec<f64> = p.iter().map(|v| -v).collect();
    // Rows: x ≤ hi (n), −x ≤ −lo (n), then the cone (r; x − c) = b − A x with
    // A = [0; −I], b = [r; −c].
    let mut dense = vec![vec![0.0; n]; 3 * n + 1];
    for i in 0..n {
        dense[i][i] = 1.0;
        dense[n + i][i] = -1.0;
        dense[2 * n + 1 + i][i] = -1.0;
    }
    let a = CscMatrix::from(&dense);
    let mut b = vec![hi; n];
    b.extend(std::iter::repeat_n(-lo, n));
    b.push(r);
    b.extend(c.iter().map(|v| -v));
    let cones: [SupportedConeT<f64>; 2] = [NonnegativeConeT(2 * n), SecondOrderConeT(n + 1)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .map_err(|e| format!("clarabel settings: {e}"))?;
    let mut solver = DefaultSolver::new(&identity, &q, &a, &b, &cones, settings)
        .map_err(|e| format!("clarabel: {e:?}"))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(solver.solution.x.clone()),
        s => Err(format!("clarabel did not solve the projection: {s:?}")),
    }
}

/// The projection of `p` onto the region (closed form where one exists, [`project_clarabel`]
/// otherwise; module doc). When the region is empty, or the solver fails, the box point
/// nearest the centre.
pub fn project(p: &[f64], c: &[f64], r: f64, lo: f64, hi: f64) -> Vec<f64> {
    let dist = |x: &[f64]| {
        x.iter()
            .zip(c)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt()
    };
    let in_box = |x: &[f64]| x.iter().all(|v| (lo..=hi).contains(v));
    let clamp = |x: &[f64]| x.iter().map(|v| v.clamp(lo, hi)).collect::<Vec<f64>>();
    let centre_in_box = clamp(c);
    if dist(&centre_in_box) > r {
        return centre_in_box;
    }
    let d = dist(p);
    if d <= r && in_box(p) {
        return p.to_vec();
    }
    if d > r {
        let radial: Vec<f64> = p
            .iter()
            .zip(c)
            .map(|(a, b)| b + (a - b) * (r / d))
            .collect();
        if in_box(&radial) {
            return radial;
        }
    }
    let clamped = clamp(p);
    if dist(&clamped) <= r {
        return clamped;
    }
    project_clarabel(p, c, r, lo, hi).unwrap_or(centre_in_box)
}

/// The projection of the code `p` onto the ball of radius `r` around `c` intersected with
/// the code box `[−5, 5]^K` ([`project`] in f64, rounded back to f32). A `p` already inside
/// comes back bit for bit.
pub fn project_code(p: &[f32; CODE], c: &[f32; CODE], r: f32) -> [f32; CODE] {
    let (p64, c64): (Vec<f64>, Vec<f64>) = (
        p.iter().map(|&v| f64::from(v)).collect(),
        c.iter().map(|&v| f64::from(v)).collect(),
    );
    let x = project(&p64, &c64, f64::from(r), -CODE_BOUND, CODE_BOUND);
    core::array::from_fn(|i| x[i] as f32)
}

/// The region's code map for HGR's fine-tuning: proposals projected onto the ball of
/// radius `r` around φ(s_t) intersected with the code box; `moved` counts the proposals
/// the projection changed and `total` all of them.
pub(crate) fn code_map(r: f32, moved: Arc<AtomicU64>, total: Arc<AtomicU64>) -> CodeMap {
    let tallies = vec![moved.clone(), total.clone()];
    CodeMap(
        Arc::new(move |p: &[f32; CODE], c: &[f32; CODE]| {
            let out = project_code(p, c, r);
            total.fetch_add(1, Ordering::Relaxed);
            if out != *p {
                moved.fetch_add(1, Ordering::Relaxed);
            }
            out
        }),
        tallies,
    )
}

/// The `q`-quantile (nearest rank) of `values` (sorted in place; NaN-free input).
pub fn quantile(values: &mut [f32], q: f64) -> f32 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f32::total_cmp);
    let rank = ((q * values.len() as f64).ceil() as usize).clamp(1, values.len());
    values[rank - 1]
}

/// An HRAC run in progress on environment `E`: HGR's trainer with the projection as its
/// code map once the radius is known.
#[derive(Debug)]
pub struct HracTrainer<E: HracEnv = Maze> {
    cfg: HracConfig<E::Config>,
    inner: HgrTrainer<E>,
    /// The region's radius, once estimated (or fixed by `radius`).
    radius: Option<f32>,
    /// Proposals the projection moved, and all of them, this iteration (`hrac/projected`).
    moved: Arc<AtomicU64>,
    total: Arc<AtomicU64>,
    /// HRAC's own latest evaluation ([`HracEnv::EVAL_COLUMN`]; always none without one).
    last_eval: Option<f64>,
}

/// HRAC's checkpoint: HGR's sealed checkpoint, the radius and HRAC's latest evaluation.
#[derive(Debug, Serialize, Deserialize)]
struct HracCheckpoint {
    hrac: HracSettings,
    inner: Vec<u8>,
    radius: Option<f32>,
    last_eval: Option<f64>,
}

impl<E: HracEnv> HracTrainer<E> {
    /// The name in checkpoints and logs (`hrac`, `hrac-ant`).
    pub const ALGO: &'static str = E::HRAC_ALGO;

    /// A new run.
    pub fn new(cfg: HracConfig<E::Config>) -> Result<Self, String> {
        Self::validate(&cfg.hrac)?;
        let inner = HgrTrainer::<E>::new(cfg.hgr.clone())?;
        let mut t = Self::around(cfg, inner, None);
        if let Some(r) = t.cfg.hrac.radius {
            t.set_radius(r);
        }
        Ok(t)
    }

    /// The run `checkpoint` saved, for `cfg`.
    pub fn restore(cfg: HracConfig<E::Config>, bytes: &[u8]) -> Result<Self, String> {
        let ck: HracCheckpoint = crate::run::decode(bytes, E::HRAC_ALGO)?;
        crate::run::check_same_run(&ck.hrac, &cfg.hrac)?;
        Self::validate(&cfg.hrac)?;
        if E::EVAL_COLUMN.is_none() && ck.last_eval.is_some() {
            return Err("checkpoint has an HRAC evaluation, but this environment has none".into());
        }
        let inner = HgrTrainer::<E>::restore(cfg.hgr.clone(), &ck.inner)?;
        let mut t = Self::around(cfg, inner, ck.last_eval);
        if let Some(r) = ck.radius {
            if !(r.is_finite() && r > 0.0) {
                return Err(format!("checkpoint radius {r} is not positive and finite"));
            }
            t.set_radius(r);
        }
        Ok(t)
    }

    /// [`HracSettings::validate_for`] with the messages under `E`'s section.
    fn validate(s: &HracSettings) -> Result<(), String> {
        s.validate_for::<E>()
            .map_err(|e| format!("{}.{e}", E::SECTION))
    }

    /// A run around `inner` with no radius yet.
    fn around(cfg: HracConfig<E::Config>, inner: HgrTrainer<E>, last_eval: Option<f64>) -> Self {
        HracTrainer {
            cfg,
            inner,
            radius: None,
            moved: Arc::new(AtomicU64::new(0)),
            total: Arc::new(AtomicU64::new(0)),
            last_eval,
        }
    }

    /// The run's settings.
    pub fn config(&self) -> &HracConfig<E::Config> {
        &self.cfg
    }

    /// The region's radius, once known.
    pub fn radius(&self) -> Option<f32> {
        self.radius
    }

    /// The HGR machinery.
    pub fn inner(&self) -> &HgrTrainer<E> {
        &self.inner
    }

    fn set_radius(&mut self, r: f32) {
        self.radius = Some(r);
        self.inner.set_code_map(Some(code_map(
            r,
            Arc::clone(&self.moved),
            Arc::clone(&self.total),
        )));
    }

    /// Estimates the radius from the pretrained monitor and φ (module doc), on a stream of
    /// its own so that the estimate is the same bits on resume.
    fn estimate_radius(&self) -> Result<f32, TrainError> {
        let mut rng = Pcg32::for_stream(self.cfg.hgr.seed, 900_001);
        let mut d = E::k_step_distances(
            &self.inner,
            self.cfg.hrac.k,
            self.cfg.hrac.samples,
            &mut rng,
        )?;
        // A zero radius would pin every subgoal to the current code.
        Ok(quantile(&mut d, self.cfg.hrac.quantile).max(1e-3))
    }

    /// The greedy teacher + student with the projection (none before the radius is known)
    /// on `episodes` unseen seeds from `seed_offset` ([`HracEnv::evaluate_projected`]):
    /// MazeBase's success fraction, AntGather's mean episode reward.
    pub fn evaluate(&self, episodes: u64, seed_offset: u64) -> Result<f64, TrainError> {
        E::evaluate_projected(self, episodes, seed_offset)
    }

    /// One HGR iteration with the region in place once fine-tuning starts; the row is HGR's
    /// (with [`HracEnv::EVAL_COLUMN`] from [`HracTrainer::evaluate`]), plus `hrac/radius`
    /// and `hrac/projected` (the fraction of this iteration's proposals the projection
    /// moved).
    pub fn iterate(&mut self) -> Result<Row, TrainError> {
        if self.radius.is_none() && self.inner.stage() == Stage::Finetune {
            let r = self.estimate_radius()?;
            self.set_radius(r);
        }
        self.moved.store(0, Ordering::Relaxed);
        self.total.store(0, Ordering::Relaxed);
        let stats = self.inner.iterate()?;
        let mut row = E::row(&stats);
        if let Some(column) = E::EVAL_COLUMN {
            // On HGR's evaluation schedule.
            let it = self.inner.iteration();
            let cfg = &self.cfg.hgr;
            if it == 1 || it.is_multiple_of(cfg.eval_every) || self.inner.finished() {
                self.last_eval = Some(self.evaluate(cfg.eval_episodes, cfg.eval_seed_offset)?);
            }
            for (name, v) in &mut row {
                if *name == column {
                    *v = self.last_eval.unwrap_or(f64::NAN);
                }
            }
        }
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
        let ck = HracCheckpoint {
            hrac: self.cfg.hrac.clone(),
            inner: self.inner.checkpoint()?,
            radius: self.radius,
            last_eval: self.last_eval,
        };
        crate::run::encode(E::HRAC_ALGO, &ck)
    }
}

impl<E: HracEnv> crate::run::Algorithm for HracTrainer<E> {
    fn name(&self) -> &'static str {
        E::HRAC_ALGO
    }

    fn iterate(&mut self) -> Result<Row, TrainError> {
        HracTrainer::iterate(self)
    }

    fn global_step(&self) -> u64 {
        self.inner.global_step()
    }

    fn checkpoint(&self) -> anyhow::Result<Vec<u8>> {
        HracTrainer::checkpoint(self)
    }

    /// None: the runtime's agent has no subgoal projection, so a blob would deploy another
    /// agent than the one evaluated.
    fn export_blob(&self) -> anyhow::Result<Option<Vec<u8>>> {
        Ok(None)
    }

    /// [`HracTrainer::evaluate`]: greedy teacher, projection, the deployed student.
    fn evaluate_unseen(&self, episodes: u64, seed_offset: u64) -> Option<Result<f64, TrainError>> {
        Some(self.evaluate(episodes, seed_offset))
    }

    fn learned(&self) -> Vec<&[f32]> {
        crate::run::Algorithm::learned(&self.inner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The interior-point solver's answers are accurate to about 1e-5.
    const SOLVER_TOL: f64 = 1e-4;

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn a_point_inside_stays() {
        let (p, c) = ([0.5, -0.2, 0.1], [0.0, 0.0, 0.0]);
        let x = project_clarabel(&p, &c, 1.0, -5.0, 5.0).unwrap();
        assert!(close(&x, &p, SOLVER_TOL), "{x:?}");
        assert_eq!(project(&p, &c, 1.0, -5.0, 5.0), p.to_vec());
    }

    #[test]
    fn a_point_outside_the_ball_lands_on_its_boundary_along_the_ray_from_the_centre() {
        let (p, c) = ([4.0, 3.0], [1.0, -1.0]);
        // p − c = (3, 4), length 5: the projection is c + 2·(3, 4)/5.
        let want = [1.0 + 1.2, -1.0 + 1.6];
        let x = project_clarabel(&p, &c, 2.0, -5.0, 5.0).unwrap();
        assert!(close(&x, &want, SOLVER_TOL), "{x:?}");
        assert!(close(&project(&p, &c, 2.0, -5.0, 5.0), &want, 1e-12));
    }

    #[test]
    fn box_and_ball_both_active() {
        // Ball of radius 1 at the origin, box [−0.8, 0.8]²: the ball's radial projection of
        // p = (2.6, 1.2) leaves the box and the box's clamp (0.8, 0.8) leaves the ball, and
        // the answer is where x = 0.8 meets the circle, (0.8, 0.6): p − x = (1, 0) + 1·x, a
        // non-negative combination of the two active constraints' normals (KKT).
        let (p, c) = ([2.6, 1.2], [0.0, 0.0]);
        let want = [0.8, 0.6];
        let x = project_clarabel(&p, &c, 1.0, -0.8, 0.8).unwrap();
        assert!(close(&x, &want, SOLVER_TOL), "{x:?}");
        assert!(close(&project(&p, &c, 1.0, -0.8, 0.8), &want, SOLVER_TOL));
    }

    #[test]
    fn only_the_box_active() {
        let (p, c) = ([7.0, 0.2], [4.5, 0.0]);
        let want = [5.0, 0.2];
        let x = project_clarabel(&p, &c, 3.0, -5.0, 5.0).unwrap();
        assert!(close(&x, &want, SOLVER_TOL), "{x:?}");
        assert!(close(&project(&p, &c, 3.0, -5.0, 5.0), &want, 1e-12));
    }

    #[test]
    fn closed_forms_agree_with_the_solver_on_random_cases() {
        let mut rng = Pcg32::for_stream(7, 0);
        let mut u = || f64::from(rng.next_f32()) * 2.0 - 1.0;
        for _ in 0..200 {
            let p: Vec<f64> = (0..CODE).map(|_| 8.0 * u()).collect();
            let c: Vec<f64> = (0..CODE).map(|_| 4.0 * u()).collect();
            let r = 1.0 + 3.0 * u().abs();
            let fast = project(&p, &c, r, -5.0, 5.0);
            let slow = project_clarabel(&p, &c, r, -5.0, 5.0).unwrap();
            assert!(close(&fast, &slow, SOLVER_TOL), "{fast:?} vs {slow:?}");
        }
    }

    #[test]
    fn an_empty_region_gives_the_box_point_nearest_the_centre() {
        let x = project(&[0.0, 0.0], &[9.0, 0.0], 1.0, -5.0, 5.0);
        assert_eq!(x, vec![5.0, 0.0]);
    }

    #[test]
    fn quantile_is_nearest_rank() {
        let mut v = [5.0, 1.0, 4.0, 2.0, 3.0];
        assert_eq!(quantile(&mut v, 0.9), 5.0);
        assert_eq!(quantile(&mut v, 0.5), 3.0);
        assert_eq!(quantile(&mut v, 0.2), 1.0);
    }
}
