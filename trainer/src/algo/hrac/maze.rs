//! HRAC on MazeBase ([`Maze`] as an [`HracEnv`]): the radius sampled from monitor turns on
//! fresh training layouts, and HRAC's own evaluation with the projection, which replaces
//! HGR's `eval/success_rate` (HGR evaluates the exported blob, which has no projection).
use hgr_core::heads;
use hgr_core::maze::{self, Action, ActiveIndices, State};
use hgr_core::policy::{MonitorActs, Obs};
use hgr_core::rng::Pcg32;

use super::{HracEnv, HracSettings, HracTrainer, project_code};
use crate::algo::hgr::{HgrTrainer, Maze, TRAINING_SEED_BIT};
use crate::engine::ppo::TrainError;
use crate::nets::maze::{self as maze_nets, CODE, MazeMonitor, MazePhi};

impl HracEnv for Maze {
    const HRAC_ALGO: &'static str = "hrac";
    const SECTION: &'static str = "hrac";
    /// k = T_Tea = 5 (one teacher macro-step), 512 radius samples.
    const SETTINGS: HracSettings = HracSettings {
        k: 5,
        quantile: 0.9,
        samples: 512,
        radius: None,
    };
    const EVAL_COLUMN: Option<&'static str> = Some("eval/success_rate");

    fn check_k(k: usize) -> Result<(), String> {
        if k == 0 || k > 64 {
            return Err(format!("k must be in 1..=64, got {k}"));
        }
        Ok(())
    }

    fn check_samples(samples: usize) -> Result<(), String> {
        if samples == 0 {
            return Err("samples must be at least 1".into());
        }
        Ok(())
    }

    fn k_step_distances(
        t: &HgrTrainer<Maze>,
        k: usize,
        samples: usize,
        rng: &mut Pcg32,
    ) -> Result<Vec<f32>, TrainError> {
        k_step_distances(
            t.monitor(),
            &t.student().phi,
            t.config().env,
            k,
            samples,
            rng,
        )
    }

    /// The fraction of episodes that completed the task.
    fn evaluate_projected(
        trainer: &HracTrainer<Maze>,
        episodes: u64,
        seed_offset: u64,
    ) -> Result<f64, TrainError> {
        let cfg = &trainer.config().hgr;
        let maze = maze::Config::with_task(cfg.env.width(), cfg.env.height(), cfg.env.task())?;
        let (student, teacher) = (trainer.inner().student(), trainer.inner().teacher());
        let r = trainer.radius();
        let mut obs = ActiveIndices::new();
        let mut successes = 0u64;
        for i in 0..episodes {
            let seed = seed_offset.wrapping_add(i) & !TRAINING_SEED_BIT;
            let mut state = State::generate(maze, seed);
            let mut code = [0.0f32; CODE];
            let mut t = 0usize;
            let mut done = false;
            while !state.is_done() {
                state.observe_active(&mut obs);
                let o = Obs::Sparse(obs.as_slice());
                if t.is_multiple_of(cfg.t_teacher) {
                    code = teacher.greedy_code(o)?;
                    if let Some(r) = r {
                        code = project_code(&code, &student.phi.embed(o)?, r);
                    }
                }
                // The student's goal from the code in the run's encoder form (the code is a
                // target code either way, so the region is the same).
                let g = student.code(
                    &maze_nets::Goal::teacher_code(cfg.encoder, code),
                    obs.as_slice(),
                )?;
                let mut acts = hgr_core::policy::StudentActs::ZERO;
                student.student.forward(o, &g, &mut acts)?;
                let a = crate::algo::oracle::deployed_action(&acts.logits, &state)?;
                let tr = state.step(a)?;
                done |= tr.completed;
                t += 1;
            }
            successes += u64::from(done);
        }
        Ok(if episodes == 0 {
            0.0
        } else {
            successes as f64 / episodes as f64
        })
    }
}

/// The k-step code distances `‖φ(s_k) − φ(s_0)‖` of `samples` turns of the monitor (sampled
/// actions; STOP keeps the state) from fresh training layouts of `maze`.
pub fn k_step_distances(
    monitor: &MazeMonitor,
    phi: &MazePhi,
    maze: maze::Config,
    k: usize,
    samples: usize,
    rng: &mut Pcg32,
) -> Result<Vec<f32>, TrainError> {
    let mut obs = ActiveIndices::new();
    let mut out = Vec::with_capacity(samples);
    for _ in 0..samples {
        let mut state = State::generate_training(maze, rng);
        state.observe_active(&mut obs);
        let start = phi.embed(Obs::Sparse(obs.as_slice()))?;
        for t in 0..k {
            state.observe_active(&mut obs);
            let mut acts = MonitorActs::ZERO;
            monitor.forward(Obs::Sparse(obs.as_slice()), t as f32 / k as f32, &mut acts)?;
            let a = heads::sample(&acts.logits, rng)?;
            let action = Action::ALL[a.min(maze::N_ACTIONS - 1)];
            if action != Action::Stop {
                state.step(action)?;
                state.restart();
            }
        }
        state.observe_active(&mut obs);
        let end = phi.embed(Obs::Sparse(obs.as_slice()))?;
        let d: f32 = start
            .iter()
            .zip(&end)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f32>()
            .sqrt();
        out.push(d);
    }
    Ok(out)
}
