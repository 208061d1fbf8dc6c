//! HRAC on AntGather ([`Gather`] as an [`HracEnv`]): the radius sampled from monitor turns
//! on the plain ant (the module doc of [`crate::algo::hrac`] says how, and why the region
//! is a ball in code space rather than around the torso's x-y). The ant HGR trainer's
//! evaluation already runs the greedy agent through the code map, so its
//! `eval/episode_reward` is kept.
use std::sync::Arc;

use hgr_core::maze::TRAINING_SEED_BIT;
use hgr_core::policy::{MonitorActs, Obs};
use hgr_core::rng::Pcg32;

use super::{HracConfig, HracEnv, HracSettings, HracTrainer};
use crate::algo::hgr::{Gather, GatherConfig, HgrTrainer};
use crate::engine::ppo::TrainError;
use crate::env::ant::gather::EPISODE_STEPS;
use crate::env::ant::{Ant, AntModel, OBS_ANT};
use crate::nets::ant::{AntMonitor, AntPhi, CODE};

// The ant's codes go through HGR's code map: the two code sizes must agree.
const _: () = assert!(CODE == crate::algo::hgr::CODE);

/// An HRAC run on the ant in progress.
pub type AntHracTrainer = HracTrainer<Gather>;

/// An HRAC run on the ant: the ant's HGR settings (`[hgr]`; `--algo hrac` turns relay and
/// penalty off) plus the region's (`[hrac]`).
pub type AntHracConfig = HracConfig<GatherConfig>;

impl HracEnv for Gather {
    const HRAC_ALGO: &'static str = "hrac-ant";
    const SECTION: &'static str = "hrac";
    const SETTINGS: HracSettings = HracSettings::ANT;
    const EVAL_COLUMN: Option<&'static str> = None;

    fn check_k(k: usize) -> Result<(), String> {
        if k == 0 || k > EPISODE_STEPS as usize {
            return Err(format!(
                "k must be in 1..={EPISODE_STEPS} (an episode), got {k}"
            ));
        }
        Ok(())
    }

    fn check_samples(samples: usize) -> Result<(), String> {
        if samples == 0 || samples > 100_000 {
            return Err(format!("samples must be in 1..=100000, got {samples}"));
        }
        Ok(())
    }

    fn k_step_distances(
        t: &HgrTrainer<Gather>,
        k: usize,
        samples: usize,
        rng: &mut Pcg32,
    ) -> Result<Vec<f32>, TrainError> {
        k_step_distances(
            t.monitor(),
            &t.student().phi,
            t.model(),
            t.config().game.t_monitor,
            k,
            samples,
            rng,
        )
    }

    /// The mean episode reward of the ant HGR trainer's evaluation, with the code map.
    fn evaluate_projected(
        t: &HracTrainer<Gather>,
        episodes: u64,
        seed_offset: u64,
    ) -> Result<f64, TrainError> {
        t.inner()
            .evaluate(episodes, seed_offset)
            .map_err(|e| TrainError::Game(format!("evaluation failed: {e}")))
    }
}

/// The k-step code distances `‖φ(s_k) − φ(s_0)‖` of `samples` monitor turns (sampled
/// actions) from fresh resets of the plain ant with training seeds drawn from `rng`. The
/// monitor's time input is the fraction of its `t_monitor`-step turn used, restarting every
/// `t_monitor` moves; a turn ends early where the ant dies.
pub fn k_step_distances(
    monitor: &AntMonitor,
    phi: &AntPhi,
    model: &AntModel,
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
