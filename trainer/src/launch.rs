//! One run of any algorithm in a run folder, new or resumed: what `trainer train` and each
//! run of `trainer experiment` do.
use anyhow::{Result, anyhow};

use crate::algo::flat::FlatTrainer;
#[cfg(feature = "ant")]
use crate::algo::hgr::ant::AntHgrTrainer;
use crate::algo::hgr::{Maze, MazeHgr};
use crate::algo::hrac::HracTrainer;
#[cfg(feature = "ant")]
use crate::algo::hrac::ant::AntHracTrainer;
use crate::algo::snn4hrl::SnnTrainer;
#[cfg(feature = "ant")]
use crate::algo::snn4hrl::ant::AntSnnTrainer;
use crate::config::{Algo, EnvName, RunConfig};
use crate::run::{self, Algorithm, Curve, RunDir, RunOptions, RunSummary};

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
    let mut alg = build(cfg, checkpoint).map_err(|e| match e {
        BuildError::Checkpoint(e) => anyhow!("{}: {e}", ck_path.display()),
        BuildError::Other(e) => e,
    })?;
    announce(alg.global_step());
    run::train(&mut *alg, dir, opts)
}

/// Why [`build`] failed: the checkpoint was refused, or anything else.
#[derive(Debug)]
pub enum BuildError {
    /// The checkpoint does not restore (the message says why).
    Checkpoint(String),
    /// The config, the environment or `student_from`.
    Other(anyhow::Error),
}

impl std::fmt::Display for BuildError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BuildError::Checkpoint(e) => write!(f, "{e}"),
            BuildError::Other(e) => write!(f, "{e:#}"),
        }
    }
}

impl std::error::Error for BuildError {}

/// The algorithm `cfg` names, restored from `checkpoint` when given, else new (with
/// `student_from`'s student loaded).
pub fn build(cfg: &RunConfig, checkpoint: Option<&[u8]>) -> Result<Box<dyn Algorithm>, BuildError> {
    let other = |e: String| BuildError::Other(anyhow!(e));
    fn boxed<A: Algorithm + 'static>(a: A) -> Box<dyn Algorithm> {
        Box::new(a)
    }
    Ok(match cfg.algo {
        #[cfg(not(feature = "ant"))]
        _ if cfg.env.name == EnvName::Ant => return Err(other(crate::config::NO_ANT.into())),
        // AntGather: HGR (and its variants), HRAC and SNN4HRL; validate refuses flat on it.
        #[cfg(feature = "ant")]
        Algo::Hrac if cfg.env.name == EnvName::Ant => {
            let c = cfg.ant_hrac_config().map_err(other)?;
            boxed(match checkpoint {
                Some(b) => AntHracTrainer::restore(c, b).map_err(BuildError::Checkpoint)?,
                None => AntHracTrainer::new(c).map_err(other)?,
            })
        }
        #[cfg(feature = "ant")]
        Algo::Snn4hrl if cfg.env.name == EnvName::Ant => {
            let c = cfg.ant_snn_config().map_err(other)?;
            boxed(match checkpoint {
                Some(b) => AntSnnTrainer::restore(c, b).map_err(BuildError::Checkpoint)?,
                None => AntSnnTrainer::new(c).map_err(other)?,
            })
        }
        #[cfg(feature = "ant")]
        Algo::Hgr if cfg.env.name == EnvName::Ant => {
            let c = cfg.ant_config().map_err(other)?;
            boxed(match checkpoint {
                Some(b) => AntHgrTrainer::restore(c, b).map_err(BuildError::Checkpoint)?,
                None => {
                    let mut t = AntHgrTrainer::new(c).map_err(other)?;
                    load_student_from(cfg, |bytes| t.load_student(bytes))?;
                    t
                }
            })
        }
        Algo::Flat => {
            let c = cfg.flat_config().map_err(other)?;
            boxed(match checkpoint {
                Some(b) => FlatTrainer::restore(c, b).map_err(BuildError::Checkpoint)?,
                None => FlatTrainer::new(c).map_err(other)?,
            })
        }
        Algo::Hgr => {
            let c = cfg.hgr_config().map_err(other)?;
            boxed(match checkpoint {
                Some(b) => MazeHgr::restore(c, b).map_err(BuildError::Checkpoint)?,
                None => {
                    let mut t = MazeHgr::new(c).map_err(other)?;
                    load_student_from(cfg, |bytes| t.load_student(bytes))?;
                    t
                }
            })
        }
        Algo::Hrac => {
            let c = cfg.hrac_config().map_err(other)?;
            boxed(match checkpoint {
                Some(b) => HracTrainer::<Maze>::restore(c, b).map_err(BuildError::Checkpoint)?,
                None => HracTrainer::<Maze>::new(c).map_err(other)?,
            })
        }
        Algo::Snn4hrl => {
            let c = cfg.snn_config().map_err(other)?;
            boxed(match checkpoint {
                Some(b) => SnnTrainer::restore(c, b).map_err(BuildError::Checkpoint)?,
                None => SnnTrainer::new(c).map_err(other)?,
            })
        }
    })
}

/// The run's options from its config (`title` names the algorithm, task, map and seed, or
/// AntGather; the curve is success rates on MazeBase, episode rewards on AntGather).
pub fn options(cfg: &RunConfig, progress: bool) -> RunOptions {
    let ant = cfg.env.name == EnvName::Ant;
    let variant = crate::algo::variants::Variant::of(cfg).map_or(cfg.algo.name(), |v| v.name());
    RunOptions {
        total_steps: cfg.total_steps,
        checkpoint_every: cfg.checkpoint_every,
        plot_every: cfg.plot_every,
        title: if ant {
            format!("{} on AntGather", cfg.run_name())
        } else {
            format!(
                "{variant} on MazeBase task {} {}x{}, seed {}",
                cfg.env.task, cfg.env.width, cfg.env.height, cfg.seed
            )
        },
        curve: if ant { Curve::REWARD } else { Curve::SUCCESS },
        progress,
        quiet: false,
    }
}

/// Reads `student_from`'s checkpoint, if the config names one, and hands it to `load` (a
/// fresh trainer's `load_student`); errors name the source's checkpoint.
fn load_student_from(
    cfg: &RunConfig,
    load: impl FnOnce(&[u8]) -> Result<(), String>,
) -> Result<(), BuildError> {
    let Some(src) = &cfg.student_from else {
        return Ok(());
    };
    let path = std::path::Path::new(src).join(RunDir::CHECKPOINT);
    let bytes = crate::run::read_capped(&path, crate::run::MAX_CHECKPOINT_BYTES, "a checkpoint")
        .map_err(|e| BuildError::Other(anyhow!("student_from: {e:#}")))?;
    load(&bytes).map_err(|e| BuildError::Other(anyhow!("student_from {}: {e}", path.display())))
}
