//! HGR's MazeBase environment ([`Maze`]): the sparse networks, the game on [`MazeGame`]
//! through [`GameRunner`], task episodes on the core's rules, and the evaluation of the
//! deployed blob in `hgr-runtime` with the oracle's diagnostics.
use hgr_core::heads;
use hgr_core::maze::{self, Action, ActiveIndices, State};
use hgr_core::policy::{EncoderForm, MonitorActs, Obs, StudentActs, TeacherActs, code_from_action};
use hgr_core::rng::Pcg32;
use rayon::prelude::*;

use crate::algo::game::{Decision, GameConfig, GameRecord, GameRunner, Players};
use crate::algo::hgr::{
    CodeMap, EpisodeSamples, GameSamples, HgrConfig, HgrEnv, HgrStats, HgrTrainer, MonitorSample,
    Nets, Sample, StudentFinetune, TRAINING_SEED_BIT, clear_unused_columns, place_code,
};
use crate::engine::loss;
use crate::engine::ppo::{PpoConfig, TrainError};
use crate::env::maze::MazeFile;
use crate::nets::maze::{
    self as maze_nets, CODE, Goal, MazeMonitor, MazeTeacher, MonitorInput, SparseObs, StudentInput,
    StudentModel, TeacherInput,
};
use crate::run::metrics::Row;

/// MazeBase as an HGR environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Maze;

/// One environment slot: the game runner (pretraining), the task state (fine-tuning) and
/// the policy-sampling stream.
#[derive(Debug, Clone)]
pub struct Slot {
    runner: GameRunner,
    rng: Pcg32,
    obs: ActiveIndices,
}

/// One environment slot between iterations.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct SlotCheckpoint {
    /// The game runner's layout stream.
    runner_rng: (u64, u64),
    /// The game runner's count of consecutive student failures.
    failures: u32,
    /// The slot's policy-sampling stream.
    rng: (u64, u64),
}

/// The figures of one evaluation, reported again until the next.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EvalFigures {
    /// `eval/success_rate`.
    pub success_rate: f64,
    /// `eval/reach_rate`.
    pub reach_rate: f64,
    /// `eval/oracle_success_rate`.
    pub oracle_success_rate: f64,
    /// `eval/greedy_success_rate`.
    pub greedy_success_rate: f64,
}

/// The runtime's agent for the trainer's MazeBase networks.
type RuntimeAgent =
    hgr_runtime::Agent<{ maze_nets::OBS_CAP }, { maze_nets::HIDDEN }, CODE, { maze::N_ACTIONS }>;

impl HgrConfig<maze::Config> {
    /// The paper's settings for a map and task, with `total_steps` of which 40% pretrain.
    pub fn new(maze: maze::Config, seed: u64, total_steps: u64) -> Self {
        HgrConfig {
            env: maze,
            seed,
            num_envs: 64,
            total_steps,
            pretrain_steps: Self::default_pretrain_steps(total_steps),
            game: GameConfig::default(),
            games_per_iteration: 2,
            imitation: 0.03,
            pretrain: true,
            finetune: true,
            finetune_student: true,
            student_finetune: StudentFinetune::default(),
            t_teacher: 5,
            teacher_decisions: 8,
            teacher_log_std: -3.0,
            episodes_per_iteration: 4,
            monitor_ppo: PpoConfig {
                ent_coef: 0.01,
                ..PpoConfig::default()
            },
            student_ppo: PpoConfig::default(),
            // No entropy bonus (the paper gives one only to the monitor): the teacher's is
            // a Gaussian's, unbounded, and its codes are clipped to [−5, 5], so a bonus
            // widens the Gaussian without limit (11 → 37 nats in 10 M steps of Task 3 9×9)
            // and the codes become random corners of the box.
            teacher_ppo: PpoConfig {
                ent_coef: 0.0,
                ..PpoConfig::default()
            },
            eval_every: 10,
            eval_episodes: 200,
            eval_seed_offset: 0,
            deploy_best: true,
            encoder: EncoderForm::TargetOnly,
            relative_codes: false,
            teacher_imitation: super::TeacherImitation::default(),
            teacher_shaping: 0.0,
            teacher_goals: super::TeacherGoals::Codes,
            teacher_inputs: super::TeacherInputs::All,
        }
    }

    /// The map and task.
    pub fn maze(&self) -> maze::Config {
        self.env
    }

    /// Checks every value, naming the first bad one by its field path.
    pub fn validate(&self) -> Result<(), String> {
        self.validate_for::<Maze>()
    }
}

impl HgrEnv for Maze {
    super::compiled_here!();
    const ALGO: &'static str = "hgr";
    const ENV_GROUP: usize = 4;
    type Config = maze::Config;
    type ConfigFile = MazeFile;
    type Monitor = MazeMonitor;
    type Student = StudentModel;
    type Teacher = MazeTeacher;
    type Slot = Slot;
    type SlotFile = SlotCheckpoint;
    type Shared = ();
    type Eval = EvalFigures;
    type Diag = ();

    fn validate(cfg: &HgrConfig<maze::Config>) -> Result<(), String> {
        if cfg.episode_steps() > usize::from(u16::MAX) {
            return Err(format!(
                "teacher_decisions {}: t_teacher × teacher_decisions = {} steps is too long an \
                 episode (at most {})",
                cfg.teacher_decisions,
                cfg.episode_steps(),
                u16::MAX
            ));
        }
        cfg.game.validate().map_err(|e| format!("game.{e}"))?;
        if cfg.teacher_imitation.coef != 0.0 {
            return Err(format!(
                "teacher_imitation.coef {}: the scripted subgoals are AntGather's; MazeBase \
                 has none (leave it 0)",
                cfg.teacher_imitation.coef
            ));
        }
        if cfg.teacher_inputs != super::TeacherInputs::All {
            return Err(
                "teacher_inputs \"pose_and_sensors\": it drops the ant's velocities and \
                 contact forces; MazeBase has none (leave it \"all\")"
                    .into(),
            );
        }
        if cfg.teacher_goals != super::TeacherGoals::Codes {
            return Err(
                "teacher_goals \"xy\": x-y subgoals move the ant's torso; MazeBase has none \
                 (leave it \"codes\")"
                    .into(),
            );
        }
        if cfg.teacher_shaping != 0.0 {
            return Err(format!(
                "teacher_shaping {}: the shaping reads AntGather's sensors; MazeBase has none \
                 (leave it 0)",
                cfg.teacher_shaping
            ));
        }
        maze::Config::with_task(cfg.env.width(), cfg.env.height(), cfg.env.task())
            .and_then(|c| c.with_step_limit(cfg.episode_steps() as u16))
            .map_err(|e| {
                format!(
                    "teacher_decisions {}: an episode of t_teacher × teacher_decisions = {} \
                     steps is not a valid step limit: {e}",
                    cfg.teacher_decisions,
                    cfg.episode_steps()
                )
            })?;
        Ok(())
    }

    fn shared(_: &HgrConfig<maze::Config>) -> Result<(), String> {
        Ok(())
    }

    fn init(
        cfg: &HgrConfig<maze::Config>,
        init: &mut Pcg32,
    ) -> (Box<MazeMonitor>, StudentModel, Box<MazeTeacher>) {
        let obs_len = cfg.env.obs_len();
        let mut monitor = maze_nets::new_monitor(init);
        // The monitor's time input is the capacity's last column: keep it, clear the rest.
        let time_column = monitor.l1.as_slice()[maze_nets::OBS_CAP * maze_nets::HIDDEN..].to_vec();
        clear_unused_columns(&mut monitor.l1, obs_len);
        monitor.l1.as_mut_slice()[maze_nets::OBS_CAP * maze_nets::HIDDEN..]
            .copy_from_slice(&time_column);
        let mut student = StudentModel::new(init);
        clear_unused_columns(&mut student.phi.l1, obs_len);
        clear_unused_columns(&mut student.student.w1, obs_len);
        let mut teacher = maze_nets::new_teacher(init);
        clear_unused_columns(&mut teacher.l1, obs_len);
        (monitor, student, teacher)
    }

    fn slot(cfg: &HgrConfig<maze::Config>, _: &(), i: usize) -> Result<Slot, String> {
        let maze = cfg
            .env
            .with_step_limit(cfg.episode_steps() as u16)
            .map_err(|e| e.to_string())?;
        Ok(Slot {
            runner: GameRunner::new(cfg.game, maze, Pcg32::for_stream(cfg.seed, 1000 + i as u64)),
            rng: Pcg32::for_stream(cfg.seed, 2 + i as u64),
            obs: ActiveIndices::new(),
        })
    }

    #[inline(always)]
    fn play_games(
        cfg: &HgrConfig<maze::Config>,
        nets: Nets<'_, Maze>,
        slot: &mut Slot,
    ) -> Result<Option<GameSamples<MonitorInput, StudentInput>>, TrainError> {
        // A MazeBase iteration is short games: one piece.
        let form = cfg.encoder;
        let mut record = GameRecord::default();
        let mut players = NetPlayers {
            monitor: nets.monitor,
            student: nets.student,
            form,
            rng: &mut slot.rng,
            target_code: None,
        };
        for _ in 0..cfg.games_per_iteration {
            slot.runner
                .play(&mut players, &mut record)
                .map_err(TrainError::Game)?;
        }
        let mut out = GameSamples {
            steps: record.decisions() as u64,
            ..GameSamples::default()
        };
        for r in &record.rounds {
            out.rounds += 1;
            out.wins += u64::from(r.success);
            out.penalties += u64::from(r.penalised);
            out.relays += u64::from(r.relayed);
        }
        out.monitor = record
            .monitor
            .iter()
            .map(|m| MonitorSample {
                input: MonitorInput {
                    obs: m.obs,
                    time: m.time,
                    action: m.decision.action,
                },
                logp: m.decision.logp,
                value: m.decision.value,
                reward: m.reward,
                discount: m.discount,
            })
            .collect();
        out.student = record
            .student
            .iter()
            .map(|s| Sample {
                input: StudentInput {
                    obs: s.obs,
                    goal: Goal::target(form, s.target),
                    action: s.decision.action,
                },
                logp: s.decision.logp,
                value: s.decision.value,
                reward: s.reward,
                done: s.done,
            })
            .collect();
        if cfg.imitation > 0.0 {
            out.imitation = record
                .imitation
                .iter()
                .map(|im| StudentInput {
                    obs: im.obs,
                    goal: Goal::target(form, im.target),
                    action: im.action,
                })
                .collect();
        }
        Ok(Some(out))
    }

    #[inline(always)]
    fn run_episodes(
        cfg: &HgrConfig<maze::Config>,
        nets: Nets<'_, Maze>,
        code_map: Option<&CodeMap>,
        train: bool,
        inv_temp: f32,
        slot: &mut Slot,
    ) -> Result<Option<EpisodeSamples<StudentInput, TeacherInput>>, TrainError> {
        // One piece, as for the games.
        let mut batch = EpisodeSamples::default();
        for _ in 0..cfg.episodes_per_iteration {
            let state = slot.runner.fresh_state();
            run_episode(
                nets.student,
                nets.teacher,
                cfg.encoder,
                state,
                cfg.t_teacher,
                train,
                cfg.relative_codes,
                code_map,
                inv_temp,
                slot,
                &mut batch,
            )?;
        }
        Ok(Some(batch))
    }

    fn spec(cfg: &HgrConfig<maze::Config>) -> Result<hgr_runtime::Spec, hgr_runtime::Error> {
        let m = &cfg.env;
        hgr_runtime::Spec::new(
            hgr_runtime::Env::MazeBase {
                width: m.width() as u8,
                height: m.height() as u8,
                task: Some(m.task().number()),
            },
            cfg.encoder,
            maze_nets::HIDDEN,
            CODE,
            cfg.t_teacher as u32,
            1,
            maze::N_ACTIONS,
            &[],
        )
        .map(|spec| spec.with_relative_codes(cfg.relative_codes))
    }

    fn export_blob(t: &HgrTrainer<Maze>) -> Result<Vec<u8>, hgr_runtime::Error> {
        crate::run::export::blob(
            &t.spec()?,
            &t.student().phi,
            &t.student().student,
            t.teacher(),
        )
    }

    fn evaluate(t: &HgrTrainer<Maze>, blob: &[u8]) -> Result<(EvalFigures, ()), TrainError> {
        let cfg = t.config();
        let (episodes, offset) = (cfg.eval_episodes, cfg.eval_seed_offset);
        let eval = |decoding| {
            evaluate_blob(blob, episodes, offset, decoding)
                .map_err(|e| TrainError::Game(format!("evaluation failed: {e}")))
        };
        let rate = eval(hgr_runtime::maze::Decoding::Effective)?;
        let greedy_rate = eval(hgr_runtime::maze::Decoding::Greedy)?;
        let oracle = t
            .diagnose(cfg.eval_episodes, cfg.eval_seed_offset)
            .map_err(|e| TrainError::Game(format!("oracle diagnostics failed: {e}")))?;
        let figures = EvalFigures {
            success_rate: rate,
            greedy_success_rate: greedy_rate,
            reach_rate: oracle.reach_rate,
            oracle_success_rate: oracle.oracle_success_rate,
        };
        Ok((figures, ()))
    }

    fn score(eval: &EvalFigures) -> f64 {
        eval.success_rate
    }

    const SCORE: &'static str = "eval/success_rate";

    fn check_eval(e: &EvalFigures) -> Result<(), String> {
        for (name, rate) in [
            ("success rate", e.success_rate),
            ("reach rate", e.reach_rate),
            ("oracle success rate", e.oracle_success_rate),
        ] {
            if !(0.0..=1.0).contains(&rate) {
                return Err(format!(
                    "checkpoint evaluation {name} {rate} is not in [0, 1]"
                ));
            }
        }
        Ok(())
    }

    fn student_fits(
        saved: &HgrConfig<maze::Config>,
        cfg: &HgrConfig<maze::Config>,
    ) -> Result<(), String> {
        let (w, h) = (cfg.env.width(), cfg.env.height());
        let (sw, sh) = (saved.env.width(), saved.env.height());
        if (sw, sh) != (w, h) {
            return Err(format!(
                "its map is {sw}x{sh}, this run's is {w}x{h} (the observation layouts differ)"
            ));
        }
        Ok(())
    }

    fn check_blob(blob: &[u8]) -> Result<(), String> {
        RuntimeAgent::boxed()
            .load(blob)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }

    fn report(last: Option<&EvalFigures>, _: Option<&()>, stats: &mut HgrStats) {
        // MazeBase's stats have no NaN where the row has no column: the agent never dies,
        // pretraining has no task episodes, and AntGather's reward evaluation and diagnostics do
        // not run.
        stats.death_rate = 0.0;
        stats.eval_episode_reward = 0.0;
        stats.diag = crate::algo::hgr::TaskDiagnostics {
            death_rate: 0.0,
            apples: 0.0,
            bombs: 0.0,
            reach_rate: 0.0,
            target_distance: 0.0,
            random_code_reward: 0.0,
            oracle_reward: 0.0,
        };
        if stats.stage == crate::algo::hgr::Stage::Pretrain {
            stats.episode_reward = 0.0;
        }
        stats.eval_success_rate = last.map_or(f64::NAN, |e| e.success_rate);
        stats.eval_greedy_success_rate = last.map_or(f64::NAN, |e| e.greedy_success_rate);
        stats.oracle = crate::algo::oracle::OracleReport {
            reach_rate: last.map_or(f64::NAN, |e| e.reach_rate),
            oracle_success_rate: last.map_or(f64::NAN, |e| e.oracle_success_rate),
        };
    }

    /// The metrics row (same columns in both stages).
    fn row(s: &HgrStats) -> Row {
        let mut row = s.common_columns();
        row.extend([
            ("charts/SPS", s.sps),
            ("charts/success_rate", s.success_rate),
            ("charts/episode_reward", s.episode_reward),
            ("game/penalty_rate", s.penalty_rate),
            ("game/relay_rate", s.relay_rate),
            ("eval/success_rate", s.eval_success_rate),
            ("eval/reach_rate", s.oracle.reach_rate),
            ("eval/oracle_success_rate", s.oracle.oracle_success_rate),
            ("eval/greedy_success_rate", s.eval_greedy_success_rate),
        ]);
        row
    }

    fn config_file(c: &maze::Config) -> MazeFile {
        MazeFile::of(c)
    }

    fn config_of(f: &MazeFile) -> Result<maze::Config, String> {
        f.config()
    }

    fn slot_file(s: &Slot) -> SlotCheckpoint {
        let (runner_rng, failures) = s.runner.state();
        SlotCheckpoint {
            runner_rng: runner_rng.to_parts(),
            failures,
            rng: s.rng.to_parts(),
        }
    }

    fn set_slot(
        cfg: &HgrConfig<maze::Config>,
        slot: &mut Slot,
        saved: SlotCheckpoint,
        i: usize,
    ) -> Result<(), String> {
        let game = cfg.game;
        // The penalty restarts the count when it reaches n, so a higher count is no
        // state a run can be in.
        if game.auxiliary_penalty && saved.failures >= game.penalty_after {
            return Err(format!(
                "checkpoint environment {i}: {} consecutive failures, but the penalty \
                 restarts the count at {}",
                saved.failures, game.penalty_after
            ));
        }
        let parts = |(s, i): (u64, u64)| {
            Pcg32::from_parts(s, i).map_err(|e| format!("checkpoint PRNG: {e}"))
        };
        slot.runner
            .set_state(parts(saved.runner_rng)?, saved.failures);
        slot.rng = parts(saved.rng)?;
        Ok(())
    }

    fn value_head(student: &mut StudentModel) -> &mut [f32] {
        student.student.v.as_mut_slice()
    }

    fn teacher_log_std(teacher: &mut MazeTeacher) -> &mut [f32] {
        &mut teacher.log_std
    }
}

impl HgrTrainer<Maze> {
    /// `eval/success_rate`: the exported agent loaded into `hgr-runtime` and run as deployed
    /// (`Decoding::Effective`) for `episodes` layouts with seeds `seed_offset ..`, which
    /// training never uses (its layout seeds all have the top bit set).
    pub fn evaluate(&self, episodes: u64, seed_offset: u64) -> Result<f64, hgr_runtime::Error> {
        self.evaluate_with(
            episodes,
            seed_offset,
            hgr_runtime::maze::Decoding::Effective,
        )
    }

    /// [`HgrTrainer::evaluate`] with the student's actions picked by `decoding`
    /// (`Greedy`: `eval/greedy_success_rate`).
    pub fn evaluate_with(
        &self,
        episodes: u64,
        seed_offset: u64,
        decoding: hgr_runtime::maze::Decoding,
    ) -> Result<f64, hgr_runtime::Error> {
        evaluate_blob(&self.export_blob()?, episodes, seed_offset, decoding)
    }

    /// The student measured with a planner in the teacher's place ([`crate::algo::oracle`]):
    /// reach targets T_M optimal steps ahead within T_S steps, and task episodes with the
    /// planner's codes every T_Tea steps, on the layouts of seeds `seed_offset ..` (like
    /// [`HgrTrainer::evaluate`]).
    pub fn diagnose(
        &self,
        episodes: u64,
        seed_offset: u64,
    ) -> Result<crate::algo::oracle::OracleReport, hgr_core::Error> {
        let maze = self
            .cfg
            .env
            .with_step_limit(self.cfg.episode_steps() as u16)?;
        let settings = crate::algo::oracle::OracleSettings {
            form: self.cfg.encoder,
            horizon: self.cfg.game.t_monitor,
            t_student: self.cfg.game.t_student,
            t_teacher: self.cfg.t_teacher,
        };
        let start = seed_offset & !TRAINING_SEED_BIT;
        let end = start.saturating_add(episodes).min(TRAINING_SEED_BIT);
        crate::algo::oracle::diagnose(&self.student, maze, settings, start..end)
    }
}

/// The success rate of an exported MazeBase agent's `blob` on `episodes` seeds from
/// `seed_offset` (training's top bit cleared), with the deployed decoding: `hgr-run eval`'s
/// figure.
pub fn evaluate_deployed_blob(
    blob: &[u8],
    episodes: u64,
    seed_offset: u64,
) -> Result<f64, hgr_runtime::Error> {
    evaluate_blob(
        blob,
        episodes,
        seed_offset,
        hgr_runtime::maze::Decoding::Effective,
    )
}

/// [`HgrTrainer::evaluate`] of an exported agent's `blob`.
fn evaluate_blob(
    blob: &[u8],
    episodes: u64,
    seed_offset: u64,
    decoding: hgr_runtime::maze::Decoding,
) -> Result<f64, hgr_runtime::Error> {
    let mut agent = RuntimeAgent::boxed();
    agent.load(blob)?;
    // The same function `hgr-run eval` calls, so the two figures are one figure.
    let seeds: Vec<u64> = (0..episodes)
        .map(|i| seed_offset.wrapping_add(i) & !TRAINING_SEED_BIT)
        .collect();
    // Blocks of seeds in parallel, their episode and success counts added (integers: the
    // same figure as one call over every seed).
    let agent = &*agent;
    let parts: Vec<Result<hgr_runtime::maze::MazeEval, hgr_runtime::Error>> = seeds
        .par_chunks(crate::algo::oracle::EVAL_BLOCK)
        .map(|block| {
            crate::engine::simd::widest(
                #[inline(always)]
                || hgr_runtime::maze::evaluate(agent, None, decoding, block.iter().copied()),
            )
        })
        .collect();
    let mut eval = hgr_runtime::maze::MazeEval::default();
    for part in parts {
        let part = part?;
        eval.episodes += part.episodes;
        eval.successes += part.successes;
        eval.total_reward += part.total_reward;
    }
    Ok(eval.success_rate())
}

/// The networks as the game's players, sampling with one environment's stream.
struct NetPlayers<'a> {
    monitor: &'a MazeMonitor,
    student: &'a StudentModel,
    form: EncoderForm,
    rng: &'a mut Pcg32,
    /// The last target with its code φ(s*) (target-only form): a round's student steps
    /// share one target.
    target_code: Option<(SparseObs, [f32; CODE])>,
}

impl Players for NetPlayers<'_> {
    #[inline(always)]
    fn monitor(&mut self, obs: &[u16], time: f32) -> Result<Decision, String> {
        let mut acts = MonitorActs::ZERO;
        self.monitor
            .forward(Obs::Sparse(obs), time, &mut acts)
            .map_err(|e| e.to_string())?;
        decide(&acts.logits, acts.value, self.rng)
    }

    #[inline(always)]
    fn student(&mut self, obs: &[u16], target: &[u16]) -> Result<Decision, String> {
        let g = match &self.target_code {
            Some((cached, code))
                if self.form == EncoderForm::TargetOnly && cached.as_slice() == target =>
            {
                *code
            }
            _ => {
                let g = self
                    .student
                    .phi
                    .encode(self.form, Obs::Sparse(target), Obs::Sparse(obs))
                    .map_err(|e| e.to_string())?;
                if self.form == EncoderForm::TargetOnly {
                    self.target_code = SparseObs::new(target).map(|t| (t, g));
                }
                g
            }
        };
        let mut acts = StudentActs::ZERO;
        self.student
            .student
            .forward(Obs::Sparse(obs), &g, &mut acts)
            .map_err(|e| e.to_string())?;
        decide(&acts.logits, acts.value, self.rng)
    }
}

fn decide(logits: &[f32], value: f32, rng: &mut Pcg32) -> Result<Decision, String> {
    let a = heads::sample(logits, rng).map_err(|e| e.to_string())?;
    let action = a as u8;
    Ok(Decision {
        action,
        logp: loss::categorical_log_prob(logits, maze_nets::action_layout(), &[action]),
        value,
    })
}

/// One task episode: the teacher proposes a code every `t_teacher` steps (or, when the
/// teacher is not trained, a uniformly random code), the student samples its actions on it.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn run_episode(
    student: &StudentModel,
    teacher: &MazeTeacher,
    form: EncoderForm,
    mut state: State,
    t_teacher: usize,
    train_teacher: bool,
    relative: bool,
    code_map: Option<&CodeMap>,
    inv_temp: f32,
    slot: &mut Slot,
    batch: &mut EpisodeSamples<StudentInput, TeacherInput>,
) -> Result<(), TrainError> {
    let mut t_acts = TeacherActs::ZERO;
    let mut s_acts = StudentActs::ZERO;
    let mut total = 0.0f32;
    let mut completed = false;
    while !state.is_done() {
        state.observe_active(&mut slot.obs);
        let obs = SparseObs::from_buffer(&slot.obs).map_err(TrainError::Game)?;
        let (raw, code) = if train_teacher {
            teacher.forward(Obs::Sparse(obs.as_slice()), &mut t_acts)?;
            let raw = teacher.sample_action(&t_acts, &mut slot.rng);
            (raw, code_from_action(&raw))
        } else {
            let code: [f32; CODE] = core::array::from_fn(|_| slot.rng.next_f32() * 10.0 - 5.0);
            (code, code)
        };
        let map = code_map.filter(|_| train_teacher);
        let code = place_code(code, relative, map, || {
            student.phi.embed(Obs::Sparse(obs.as_slice()))
        })?;
        let mut macro_reward = 0.0f32;
        for _ in 0..t_teacher {
            if state.is_done() {
                break;
            }
            state.observe_active(&mut slot.obs);
            let s_obs = SparseObs::from_buffer(&slot.obs).map_err(TrainError::Game)?;
            let goal = Goal::teacher_code(form, code);
            let g = student.code(&goal, s_obs.as_slice())?;
            student
                .student
                .forward(Obs::Sparse(s_obs.as_slice()), &g, &mut s_acts)?;
            let logits = s_acts.logits.map(|l| l * inv_temp);
            let a = heads::sample(&logits, &mut slot.rng)?;
            let action = a as u8;
            let logp = loss::categorical_log_prob(&logits, maze_nets::action_layout(), &[action]);
            let tr = state.step(Action::ALL[a.min(maze::N_ACTIONS - 1)])?;
            macro_reward += tr.reward;
            completed |= tr.completed;
            batch.student.push(Sample {
                input: StudentInput {
                    obs: s_obs,
                    goal,
                    action,
                },
                logp,
                value: s_acts.value,
                reward: tr.reward,
                done: tr.done,
            });
        }
        total += macro_reward;
        if train_teacher {
            batch.teacher.push(Sample {
                input: TeacherInput { obs, action: raw },
                logp: loss::gaussian_log_prob(&t_acts.mean, &teacher.log_std, &raw),
                value: t_acts.value,
                reward: macro_reward,
                done: state.is_done(),
            });
        }
    }
    batch.episodes += 1;
    batch.successes += u64::from(completed);
    batch.reward += f64::from(total);
    Ok(())
}
