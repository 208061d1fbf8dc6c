//! One run of any algorithm in a run folder, new or resumed: what `trainer train` and each
//! run of `trainer experiment` do.
use anyhow::{Result, anyhow};

use crate::ant::hgr::AntHgrTrainer;
use crate::config::{Algo, EnvName, RunConfig};
use crate::flat::FlatTrainer;
use crate::hgr::HgrTrainer;
use crate::hrac::HracTrainer;
use crate::run::{self, Algorithm, Curve, RunDir, RunOptions, RunSummary};
use crate::snn4hrl::SnnTrainer;

/// Builds the algorithm `cfg` names (from `checkpoint` when given, else new) and trains it
/// in `dir` until `opts.total_steps`. `announce` is called once the algorithm exists, with
/// the step it starts from.
pub fn train(
    cfg: &RunConfig,
    dir: &RunDir,
    checkpoint: Option<&[u8]>,
    opts: &RunOptions,
    announce: impl FnOnce(u64),
) -> Result<RunSummary> {
    let ck_path = dir.path(RunDir::CHECKPOINT);
    let ck_err = |e: String| anyhow!("{}: {e}", ck_path.display());
    fn go<A: Algorithm>(
        mut alg: A,
        dir: &RunDir,
        opts: &RunOptions,
        announce: impl FnOnce(u64),
    ) -> Result<RunSummary> {
        announce(alg.global_step());
        run::train(&mut alg, dir, opts)
    }
    match cfg.algo {
        // AntGather is trained with HGR only (validate refuses other algorithms on it).
        Algo::Hgr if cfg.env.name == EnvName::Ant => {
            let c = cfg.ant_config().map_err(|e| anyhow!(e))?;
            let alg = match checkpoint {
                Some(b) => AntHgrTrainer::restore(c, b).map_err(ck_err)?,
                None => AntHgrTrainer::new(c).map_err(|e| anyhow!(e))?,
            };
            go(alg, dir, opts, announce)
        }
        Algo::Flat => {
            let c = cfg.flat_config().map_err(|e| anyhow!(e))?;
            let alg = match checkpoint {
                Some(b) => FlatTrainer::restore(c, b).map_err(ck_err)?,
                None => FlatTrainer::new(c).map_err(|e| anyhow!(e))?,
            };
            go(alg, dir, opts, announce)
        }
        Algo::Hgr => {
            let c = cfg.hgr_config().map_err(|e| anyhow!(e))?;
            let alg = match checkpoint {
                Some(b) => HgrTrainer::restore(c, b).map_err(ck_err)?,
                None => {
                    let mut t = HgrTrainer::new(c).map_err(|e| anyhow!(e))?;
                    if let Some(src) = &cfg.student_from {
                        let path = std::path::Path::new(src).join(RunDir::CHECKPOINT);
                        let bytes = std::fs::read(&path).map_err(|e| {
                            anyhow!("student_from: could not read {}: {e}", path.display())
                        })?;
                        t.load_student(&bytes)
                            .map_err(|e| anyhow!("student_from {}: {e}", path.display()))?;
                    }
                    t
                }
            };
            go(alg, dir, opts, announce)
        }
        Algo::Hrac => {
            let c = cfg.hrac_config().map_err(|e| anyhow!(e))?;
            let alg = match checkpoint {
                Some(b) => HracTrainer::restore(c, b).map_err(ck_err)?,
                None => HracTrainer::new(c).map_err(|e| anyhow!(e))?,
            };
            go(alg, dir, opts, announce)
        }
        Algo::Snn4hrl => {
            let c = cfg.snn_config().map_err(|e| anyhow!(e))?;
            let alg = match checkpoint {
                Some(b) => SnnTrainer::restore(c, b).map_err(ck_err)?,
                None => SnnTrainer::new(c).map_err(|e| anyhow!(e))?,
            };
            go(alg, dir, opts, announce)
        }
    }
}

/// The run's options from its config (`title` names the algorithm, task, map and seed, or
/// AntGather; the curve is success rates on MazeBase, episode rewards on AntGather).
pub fn options(cfg: &RunConfig, progress: bool) -> RunOptions {
    let ant = cfg.env.name == EnvName::Ant;
    let variant = crate::variants::Variant::of(cfg).map_or(cfg.algo.name(), |v| v.name());
    RunOptions {
        total_steps: cfg.total_steps,
        checkpoint_every: cfg.checkpoint_every,
        plot_every: cfg.plot_every,
        title: if ant {
            // The run name carries the variant of the `[ant]` section's switches.
            format!("{} on AntGather", cfg.run_name())
        } else {
            format!(
                "{variant} on MazeBase task {} {}x{}, seed {}",
                cfg.env.task, cfg.env.width, cfg.env.height, cfg.seed
            )
        },
        curve: if ant { Curve::REWARD } else { Curve::SUCCESS },
        progress,
    }
}
