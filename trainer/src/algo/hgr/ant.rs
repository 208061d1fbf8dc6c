//! HGR's AntGather environment ([`Gather`], paper IV-B): the monitor–student game on the
//! plain ant ([`AntGame`], through the one game loop), then the teacher on AntGather; the
//! algorithm is [`HgrTrainer`]'s, shared with MazeBase.
//!
//! - **Pretraining** (Algorithm 1): every environment plays whole games of K = 4 rounds on
//!   the ant without objects. The monitor makes T_M = 50 moves from the round's start; its
//!   final torso position is the target. The state goes back to the round's start and the
//!   student has T_S = 70 steps on `g = φ(s*) − φ(s_t)` (the difference encoder, eq. 7);
//!   it succeeds when its torso is within ε = 0.25 of the target's in x-y (checked before
//!   its first step and after each). Rewards, the auxiliary penalty, the relay and the 0.7
//!   round discount are [`crate::algo::game`]'s; imitation (α1) trains the student
//!   on the monitor's moves toward the same target.
//! - **Fine-tuning** (Algorithm 2): whole AntGather episodes of 1000 steps; the teacher sees
//!   all 145 values and proposes a code `z` every T_Tea = 50 steps (20 per episode), the
//!   student acts on `g = z − φ(s_t)` (the runtime's deployment rule), and both learn from
//!   the external reward.
//! - **Evaluation**: the exported blob runs greedily in `hgr-runtime` (observation →
//!   action) on AntGather episodes whose seeds training never uses; the mean episode reward
//!   is `eval/episode_reward`.
//!
//! Implementation details (what the paper leaves open, as built here):
//! - The ant's monitor has no STOP: its action set is the ant's 8 × 5 bins, so every turn
//!   is T_M moves (Algorithm 1 ends the turn at STOP *or* T_M; with torques only there is
//!   no natural "stop" action, and 41-logit heads would break the uniform head layout).
//! - Death (torso z outside [0.2, 1.0]) is the one external signal the game keeps (the
//!   spec's "−10 death penalty excepted"): a monitor that kills the ant gets −10 on its last
//!   move, the round ends with no student turn, its imitation samples are dropped and the
//!   next round starts fresh; a student that dies gets −10 on that step and fails.
//! - Observations are not normalised: the weight blob carries no normaliser, and a
//!   deployed agent must need nothing that is not in its blob.
//! - Whole games and whole episodes per iteration: between iterations nothing is in flight,
//!   so a checkpoint is the networks, optimisers, PRNG streams and failure counts.
use hgr_core::policy::{EncoderForm, MonitorActs, Obs, StudentActs, TeacherActs, code_from_action};
use hgr_core::rng::Pcg32;
use rayon::prelude::*;

use crate::algo::ant_oracle::oracle_code;
pub use crate::algo::game::GameConfig;
use crate::algo::game::{Decision, GamePlayers, GameProgress, GameRecord, RoundBook};
pub use crate::algo::hgr::Stage;
use crate::algo::hgr::settings::HgrSettings;
use crate::algo::hgr::{
    CodeMap, EpisodeSamples, GameSamples, HgrConfig, HgrEnv, HgrStats, HgrTrainer, MonitorSample,
    Nets, Sample, TRAINING_SEED_BIT, TaskDiagnostics, TeacherGoals, TeacherInputs, place_code,
};
use crate::engine::loss;
use crate::engine::ppo::TrainError;
use crate::env::GameEnv;
pub use crate::env::ant::GatherConfig;
use crate::env::ant::gather::{AntGather, EPISODE_STEPS, OBS_APPLES, OBS_BOMBS, OBS_GATHER};
use crate::env::ant::{AntGame, AntModel, AntState, BIN_TORQUES, N_BINS, N_HEADS, OBS_ANT};
use crate::nets::ant::{
    self as nets, AntGoal, AntMonitor, AntMonitorInput, AntObs, AntStudentInput, AntStudentModel,
    AntTeacher, AntTeacherInput, Bins, CODE, GatherObs, HIDDEN, LOGITS,
};
use crate::run::metrics::Row;

/// AntGather as an HGR environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Gather;

/// An HGR run on AntGather.
pub type AntHgrTrainer = HgrTrainer<Gather>;

/// Every setting of an HGR run on AntGather.
pub type AntHgrConfig = HgrConfig<GatherConfig>;

/// The paper's AntGather game: K 4, T_M 50, T_S 70, relay and penalty on, n 4, r 2, 0.7.
pub fn ant_game() -> GameConfig {
    HgrSettings::ant().game
}

impl HgrConfig<GatherConfig> {
    /// The ant's defaults ([`HgrSettings::ant`]) for a seed and budget; the pretraining
    /// budget is 40%.
    pub fn paper(seed: u64, total_steps: u64) -> Self {
        HgrSettings::ant().to_config(GatherConfig, seed, total_steps)
    }

    /// Checks every value, naming the first bad one by its key in the `[hgr]` section.
    pub fn validate(&self) -> Result<(), String> {
        self.validate_for::<Gather>()
    }
}

/// One environment slot: AntGather (whose ant also plays the games), the policy-sampling
/// stream, the stream of episode seeds and the game's failure count.
#[derive(Debug)]
pub struct Slot {
    env: AntGather,
    rng: Pcg32,
    seeds: Pcg32,
    book: RoundBook,
    /// The iteration's work between its pieces ([`HgrEnv::play_games`],
    /// [`HgrEnv::run_episodes`]); idle between iterations.
    pending: Pending,
}

/// A slot's iteration between two of its pieces (a game's round, a teacher's decision).
#[derive(Debug, Default)]
enum Pending {
    /// No iteration under way.
    #[default]
    Idle,
    /// Pretraining: the games so far.
    Games {
        record: GameRecord<AntObs, Bins>,
        /// Games finished.
        games: usize,
        /// The game under way.
        game: Option<GameProgress<AntState>>,
    },
    /// Fine-tuning: the episodes so far (`batch.episodes` counts the finished ones).
    Episodes {
        batch: EpisodeSamples<AntStudentInput, AntTeacherInput>,
        /// The episode under way.
        episode: Option<EpisodeRun>,
    },
}

/// An AntGather episode between two teacher decisions.
#[derive(Debug)]
struct EpisodeRun {
    /// The latest 145-value observation.
    full: GatherObs,
    /// Reward so far.
    total: f32,
    /// Whether the ant has died.
    died: bool,
}

impl Slot {
    /// A training seed (top bit set: evaluation never uses it).
    fn next_seed(&mut self) -> u64 {
        crate::env::ant::training_seed(&mut self.seeds)
    }
}

/// One environment slot between iterations.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct SlotCheckpoint {
    /// The policy-sampling stream.
    rng: (u64, u64),
    /// The stream of episode seeds.
    seeds: (u64, u64),
    /// The game's count of consecutive student failures.
    failures: u32,
}

/// Samples the 8 heads from `logits`, one draw each, and returns the bins and log π.
#[inline(always)]
pub(crate) fn sample_bins(
    logits: &[f32; LOGITS],
    rng: &mut Pcg32,
) -> Result<(Bins, f32), TrainError> {
    let mut bins = [0u8; N_HEADS];
    nets::action_layout().sample(logits, rng, &mut bins)?;
    let logp = loss::categorical_log_prob(logits, nets::action_layout(), &bins);
    Ok((bins, logp))
}

/// The first 125 values of a 145-value observation.
fn ant_part(full: &GatherObs) -> AntObs {
    let mut o = [0.0; OBS_ANT];
    o.copy_from_slice(&full[..OBS_ANT]);
    o
}

/// The samples of a slot's games.
fn game_samples(
    record: &GameRecord<AntObs, Bins>,
) -> GameSamples<AntMonitorInput, AntStudentInput> {
    let input = |obs: AntObs, target: AntObs, action: Bins| AntStudentInput {
        obs,
        goal: AntGoal::Target(target),
        action,
    };
    let mut out = GameSamples {
        monitor: record
            .monitor
            .iter()
            .map(|m| MonitorSample {
                input: AntMonitorInput {
                    obs: m.obs,
                    time: m.time,
                    action: m.decision.action,
                },
                logp: m.decision.logp,
                value: m.decision.value,
                reward: m.reward,
                discount: m.discount,
            })
            .collect(),
        student: record
            .student
            .iter()
            .map(|st| Sample {
                input: input(st.obs, st.target, st.decision.action),
                logp: st.decision.logp,
                value: st.decision.value,
                reward: st.reward,
                done: st.done,
            })
            .collect(),
        imitation: record
            .imitation
            .iter()
            .map(|im| input(im.obs, im.target, im.action))
            .collect(),
        steps: record.decisions() as u64,
        ..GameSamples::default()
    };
    for r in &record.rounds {
        out.rounds += 1;
        out.wins += u64::from(r.success);
        out.penalties += u64::from(r.penalised);
        out.relays += u64::from(r.relayed);
        out.deaths += u64::from(r.died);
    }
    out
}

impl HgrEnv for Gather {
    super::compiled_here!();
    const ALGO: &'static str = "hgr-ant";
    const ENV_GROUP: usize = 1;
    const SCORE: &'static str = "eval/episode_reward";
    type Config = GatherConfig;
    type ConfigFile = GatherConfig;
    type Monitor = AntMonitor;
    type Student = AntStudentModel;
    type Teacher = AntTeacher;
    type Slot = Slot;
    type SlotFile = SlotCheckpoint;
    type Shared = AntModel;
    type Eval = f64;
    type Diag = TaskDiagnostics;

    fn validate(cfg: &HgrConfig<GatherConfig>) -> Result<(), String> {
        if cfg.num_envs > 4096 {
            return Err(format!(
                "num_envs must be at most 4096, got {}",
                cfg.num_envs
            ));
        }
        if cfg.t_teacher.checked_mul(cfg.teacher_decisions) != Some(EPISODE_STEPS as usize) {
            return Err(format!(
                "teacher_decisions {}: t_teacher × teacher_decisions = {} × {} must be \
                 AntGather's episode of {EPISODE_STEPS} steps",
                cfg.teacher_decisions, cfg.t_teacher, cfg.teacher_decisions
            ));
        }
        if cfg.teacher_goals == TeacherGoals::Xy {
            if cfg.relative_codes {
                return Err(
                    "teacher_goals \"xy\" with relative_codes: x-y subgoals are \
                            absolute (set one of them)"
                        .into(),
                );
            }
            if cfg.teacher_imitation.coef > 0.0 {
                return Err(format!(
                    "teacher_goals \"xy\" with teacher_imitation.coef {}: the imitation \
                     targets are codes, not x-y subgoals (set one of them)",
                    cfg.teacher_imitation.coef
                ));
            }
        }
        cfg.game
            .validate_up_to(EPISODE_STEPS as usize)
            .map_err(|e| format!("game.{e}"))
    }

    fn shared(_: &HgrConfig<GatherConfig>) -> Result<AntModel, String> {
        crate::env::ant::load_model().map_err(|e| format!("{e:#}"))
    }

    fn init(
        cfg: &HgrConfig<GatherConfig>,
        init: &mut Pcg32,
    ) -> (Box<AntMonitor>, AntStudentModel, Box<AntTeacher>) {
        let monitor = nets::new_monitor(init);
        let student = AntStudentModel::new(init);
        let mut teacher = nets::new_teacher(init);
        if cfg.teacher_inputs == TeacherInputs::PoseAndSensors {
            // Their inputs are zeroed in every sample, so these weights get no gradient
            // and stay 0: the deployed teacher on the whole observation gives the same bits.
            let hidden = nets::HIDDEN;
            teacher.l1.as_mut_slice()[UNSEEN.start * hidden..UNSEEN.end * hidden].fill(0.0);
        }
        (monitor, student, teacher)
    }

    fn slot(cfg: &HgrConfig<GatherConfig>, model: &AntModel, i: usize) -> Result<Slot, String> {
        Ok(Slot {
            env: AntGather::new(std::sync::Arc::clone(model), TRAINING_SEED_BIT)
                .map_err(|e| format!("{e:#}"))?,
            rng: Pcg32::for_stream(cfg.seed, 2 + i as u64),
            seeds: Pcg32::for_stream(cfg.seed, 10_000 + i as u64),
            book: RoundBook::default(),
            pending: Pending::Idle,
        })
    }

    const PIECES: bool = true;

    /// One round of the slot's games: a round is at most T_M + T_S steps, where a slot's
    /// iteration (`games_per_iteration` games of K rounds) runs for hundreds.
    #[inline(always)]
    fn play_games(
        cfg: &HgrConfig<GatherConfig>,
        nets: Nets<'_, Gather>,
        slot: &mut Slot,
    ) -> Result<Option<GameSamples<AntMonitorInput, AntStudentInput>>, TrainError> {
        let (mut record, mut games, game) = match std::mem::take(&mut slot.pending) {
            Pending::Games {
                record,
                games,
                game,
            } => (record, games, game),
            _ => (GameRecord::default(), 0, None),
        };
        // The players' caches (the target's code) hold within a round, and a round is
        // played in one piece: fresh players each piece give the same decisions.
        let mut players = AntPlayers {
            monitor: nets.monitor,
            student: nets.student,
            rng: &mut slot.rng,
            target_code: None,
            m_acts: MonitorActs::ZERO,
            s_acts: StudentActs::ZERO,
        };
        let mut env = AntGame {
            ant: slot.env.ant_mut(),
            seeds: &mut slot.seeds,
        };
        let mut game = match game {
            Some(game) => game,
            None => GameProgress::begin(&mut slot.book, env.fresh().map_err(TrainError::Game)?),
        };
        let over = game
            .play_round(
                &cfg.game,
                &mut slot.book,
                &mut env,
                &mut players,
                &mut record,
            )
            .map_err(TrainError::Game)?;
        if over {
            games += 1;
        }
        if games < cfg.games_per_iteration {
            slot.pending = Pending::Games {
                record,
                games,
                game: (!over).then_some(game),
            };
            return Ok(None);
        }
        Ok(Some(game_samples(&record)))
    }

    /// One teacher decision (T_Tea steps) of the slot's episodes, of which there are 20
    /// an episode.
    #[inline(always)]
    fn run_episodes(
        cfg: &HgrConfig<GatherConfig>,
        nets: Nets<'_, Gather>,
        code_map: Option<&CodeMap>,
        train: bool,
        inv_temp: f32,
        slot: &mut Slot,
    ) -> Result<Option<EpisodeSamples<AntStudentInput, AntTeacherInput>>, TrainError> {
        let (mut batch, episode) = match std::mem::take(&mut slot.pending) {
            Pending::Episodes { batch, episode } => (batch, episode),
            _ => (EpisodeSamples::default(), None),
        };
        let mut episode = match episode {
            Some(run) => run,
            None => begin_episode(slot),
        };
        if !slot.env.done() {
            decide(
                nets.student,
                nets.teacher,
                cfg.t_teacher,
                train,
                Goals {
                    relative: cfg.relative_codes,
                    xy: cfg.teacher_goals == TeacherGoals::Xy,
                    map: code_map,
                },
                cfg.teacher_inputs,
                slot,
                inv_temp,
                (cfg.teacher_imitation.coef > 0.0).then_some(cfg.teacher_imitation.reach),
                (cfg.teacher_shaping > 0.0).then_some((cfg.teacher_shaping, cfg.teacher_ppo.gamma)),
                &mut episode,
                &mut batch,
            )?;
        }
        let over = slot.env.done();
        if over {
            batch.episodes += 1;
            batch.deaths += u64::from(episode.died);
            batch.reward += f64::from(episode.total);
        }
        if batch.episodes < cfg.episodes_per_iteration as u64 {
            slot.pending = Pending::Episodes {
                batch,
                episode: (!over).then_some(episode),
            };
            return Ok(None);
        }
        Ok(Some(batch))
    }

    /// The AntGather spec of the deployed agent (T_Tea from the config).
    fn spec(cfg: &HgrConfig<GatherConfig>) -> Result<hgr_runtime::Spec, hgr_runtime::Error> {
        let values: [f32; N_BINS] = core::array::from_fn(|k| BIN_TORQUES[k] as f32);
        hgr_runtime::Spec::new(
            hgr_runtime::Env::AntGather {
                student_obs: OBS_ANT as u32,
                teacher_obs: OBS_GATHER as u32,
            },
            EncoderForm::Difference,
            HIDDEN,
            CODE,
            cfg.t_teacher as u32,
            N_HEADS,
            N_BINS,
            &values,
        )
        .and_then(|spec| {
            spec.with_relative_codes(cfg.relative_codes)
                .with_xy_goals(cfg.teacher_goals == TeacherGoals::Xy)
        })
    }

    fn export_blob(t: &HgrTrainer<Gather>) -> Result<Vec<u8>, hgr_runtime::Error> {
        crate::run::export::blob(
            &t.spec()?,
            &t.student().phi,
            &t.student().student,
            t.teacher(),
        )
    }

    fn evaluate(t: &HgrTrainer<Gather>, blob: &[u8]) -> Result<(f64, TaskDiagnostics), TrainError> {
        let cfg = t.config();
        let summary = t
            .evaluate_blob(blob, cfg.eval_episodes, cfg.eval_seed_offset)
            .map_err(|e| TrainError::Game(format!("evaluation failed: {e}")))?;
        let diag = t
            .diagnose(
                2 * cfg.eval_episodes,
                cfg.eval_episodes,
                cfg.eval_seed_offset,
            )
            .map_err(|e| TrainError::Game(format!("diagnostics failed: {e}")))?;
        Ok((
            summary.reward,
            TaskDiagnostics {
                death_rate: summary.death_rate,
                apples: summary.apples,
                bombs: summary.bombs,
                ..diag
            },
        ))
    }

    fn score(reward: &f64) -> f64 {
        *reward
    }

    fn check_eval(reward: &f64) -> Result<(), String> {
        if reward.is_finite() {
            Ok(())
        } else {
            Err("checkpoint evaluation reward is not finite".into())
        }
    }

    /// Every ant run observes the same 125 values: any ant student fits.
    fn student_fits(
        _: &HgrConfig<GatherConfig>,
        _: &HgrConfig<GatherConfig>,
    ) -> Result<(), String> {
        Ok(())
    }

    fn check_blob(blob: &[u8]) -> Result<(), String> {
        hgr_runtime::AntGatherAgent::boxed()
            .load(blob)
            .map(|_| ())
            .map_err(|e| e.to_string())
    }

    fn report(last: Option<&f64>, fresh: Option<&TaskDiagnostics>, stats: &mut HgrStats) {
        stats.eval_episode_reward = last.copied().unwrap_or(f64::NAN);
        stats.diag = fresh.copied().unwrap_or(TaskDiagnostics::NONE);
        match stats.stage {
            // No task episodes in pretraining.
            Stage::Pretrain => stats.episode_reward = f64::NAN,
            // No success criterion on AntGather.
            Stage::Finetune => stats.success_rate = f64::NAN,
        }
    }

    /// The metrics row (same columns in both stages).
    fn row(s: &HgrStats) -> Row {
        let mut row = s.common_columns();
        row.extend([
            ("charts/SPS", s.sps),
            ("charts/success_rate", s.success_rate),
            ("charts/episode_reward", s.episode_reward),
            ("charts/death_rate", s.death_rate),
            ("game/penalty_rate", s.penalty_rate),
            ("game/relay_rate", s.relay_rate),
            ("eval/episode_reward", s.eval_episode_reward),
            ("eval/death_rate", s.diag.death_rate),
            ("eval/apples", s.diag.apples),
            ("eval/bombs", s.diag.bombs),
            ("diag/reach_rate", s.diag.reach_rate),
            ("diag/target_distance", s.diag.target_distance),
            ("diag/random_code_reward", s.diag.random_code_reward),
            ("diag/oracle_reward", s.diag.oracle_reward),
            ("teacher/losses/imitation", s.teacher.imitation),
        ]);
        row
    }

    fn config_file(c: &GatherConfig) -> GatherConfig {
        *c
    }

    fn config_of(f: &GatherConfig) -> Result<GatherConfig, String> {
        Ok(*f)
    }

    fn slot_file(s: &Slot) -> SlotCheckpoint {
        SlotCheckpoint {
            rng: s.rng.to_parts(),
            seeds: s.seeds.to_parts(),
            failures: s.book.failures,
        }
    }

    fn set_slot(
        cfg: &HgrConfig<GatherConfig>,
        slot: &mut Slot,
        saved: SlotCheckpoint,
        i: usize,
    ) -> Result<(), String> {
        let game = cfg.game;
        let failures = saved.failures;
        if game.auxiliary_penalty && failures >= game.penalty_after {
            return Err(format!(
                "checkpoint environment {i}: {failures} consecutive failures, but the \
                 penalty restarts the count at {}",
                game.penalty_after
            ));
        }
        let parts = |(s, i): (u64, u64)| {
            Pcg32::from_parts(s, i).map_err(|e| format!("checkpoint PRNG: {e}"))
        };
        slot.rng = parts(saved.rng)?;
        slot.seeds = parts(saved.seeds)?;
        slot.book = RoundBook::new(failures);
        Ok(())
    }

    fn value_head(student: &mut AntStudentModel) -> &mut [f32] {
        student.student.v.as_mut_slice()
    }

    fn teacher_log_std(teacher: &mut AntTeacher) -> &mut [f32] {
        &mut teacher.log_std
    }

    /// An x-y teacher's PPO counts the two code values its subgoal reads
    /// ([`hgr_core::subgoal::XY_CODES`]); the others are drawn but move nothing.
    fn teacher_coefs(cfg: &HgrConfig<GatherConfig>) -> loss::LossCoefs {
        let mut coefs = cfg.teacher_ppo.coefs();
        coefs.gaussian_dims = counted_codes(cfg.teacher_goals == TeacherGoals::Xy);
        coefs
    }
}

impl HgrTrainer<Gather> {
    /// The compiled ant model every environment shares.
    pub fn model(&self) -> &AntModel {
        self.shared()
    }

    /// The trainer's own greedy action on the 145-value observation `obs` at episode step
    /// `step`: the teacher's mean code `z` (through HSP's mapping) every T_Tea steps, kept
    /// in `z` between them, then the student's greedy bins on `g = z − φ(s)`. This is the
    /// deployment rule the runtime implements; a test holds the two to the same actions.
    /// With a code map ([`HgrTrainer::set_code_map`]) `z` goes through it first.
    pub fn greedy_action(
        &self,
        obs: &GatherObs,
        step: usize,
        z: &mut [f32; CODE],
    ) -> Result<Bins, hgr_core::Error> {
        greedy_bins(&self.greedy_parts(), obs, step, z)
    }

    fn greedy_parts(&self) -> GreedyParts<'_> {
        GreedyParts {
            student: self.student(),
            teacher: self.teacher(),
            t_teacher: self.config().t_teacher,
            goals: Goals {
                relative: self.config().relative_codes,
                xy: self.config().teacher_goals == TeacherGoals::Xy,
                map: self.code_map(),
            },
            inputs: self.config().teacher_inputs,
        }
    }

    /// `eval/episode_reward`: the exported agent loaded into `hgr-runtime` and run greedily
    /// for `episodes` AntGather episodes with seeds `seed_offset ..` (never training's);
    /// the mean episode reward. Episodes run in parallel and are summed in seed order.
    /// With a code map ([`HgrTrainer::set_code_map`]) the episodes run the trainer's
    /// [`HgrTrainer::greedy_action`] instead, map included.
    pub fn evaluate(&self, episodes: u64, seed_offset: u64) -> Result<f64, String> {
        let blob = self.export_blob().map_err(|e| e.to_string())?;
        Ok(self.evaluate_blob(&blob, episodes, seed_offset)?.reward)
    }

    /// [`HgrTrainer::evaluate`] of `blob`, this trainer's export, with the episodes' means
    /// (reward, apples, bombs, deaths).
    fn evaluate_blob(
        &self,
        blob: &[u8],
        episodes: u64,
        seed_offset: u64,
    ) -> Result<crate::env::ant::deploy::Summary, String> {
        let model = self.model();
        if self.code_map().is_none() {
            let mut agent = hgr_runtime::AntGatherAgent::boxed();
            agent.load(blob).map_err(|e| e.to_string())?;
            return crate::env::ant::deploy::evaluate(&agent, model, episodes, seed_offset);
        }
        let parts = self.greedy_parts();
        let outcomes: Vec<Result<crate::env::ant::deploy::Outcome, String>> = (0..episodes)
            .into_par_iter()
            .map(|i| {
                let seed = seed_offset.wrapping_add(i) & !TRAINING_SEED_BIT;
                evaluate_episode_in_trainer(&parts, model, seed)
            })
            .collect();
        crate::env::ant::deploy::Summary::of(outcomes)
    }

    /// The student's diagnostics ([`crate::algo::ant_oracle`]) as a metrics row has them.
    fn diagnose(
        &self,
        targets: u64,
        episodes: u64,
        seed_offset: u64,
    ) -> Result<TaskDiagnostics, String> {
        let d = self.diagnostics(targets, episodes, seed_offset)?;
        Ok(TaskDiagnostics {
            reach_rate: d.reach_rate,
            target_distance: d.target_distance,
            random_code_reward: d.random.reward,
            oracle_reward: d.oracle.reward,
            ..TaskDiagnostics::NONE
        })
    }

    /// The student's diagnostics ([`crate::algo::ant_oracle`]): `targets` reach targets and
    /// `episodes` task episodes of each kind, seeds from `seed_offset` (`trainer diagnose`).
    pub fn diagnostics(
        &self,
        targets: u64,
        episodes: u64,
        seed_offset: u64,
    ) -> Result<crate::algo::ant_oracle::AntDiagnostics, String> {
        let cfg = self.config();
        crate::algo::ant_oracle::diagnose(
            self.student(),
            self.monitor(),
            self.model(),
            crate::algo::ant_oracle::AntDiagSettings {
                t_monitor: cfg.game.t_monitor,
                t_student: cfg.game.t_student,
                t_teacher: cfg.t_teacher,
                targets,
                episodes,
                seed_offset,
            },
        )
    }

    /// The student's task episodes on the scripted subgoals among what the teacher's sensors
    /// see ([`crate::algo::ant_oracle::sensed_oracle`]), at most `step_limit` m away, on the
    /// seeds of [`HgrTrainer::diagnostics`]'s episodes.
    pub fn sensed_oracle(
        &self,
        episodes: u64,
        seed_offset: u64,
        step_limit: f64,
    ) -> Result<crate::env::ant::deploy::Summary, String> {
        let cfg = self.config();
        crate::algo::ant_oracle::sensed_oracle(
            self.student(),
            self.model(),
            crate::algo::ant_oracle::AntDiagSettings {
                t_monitor: cfg.game.t_monitor,
                t_student: cfg.game.t_student,
                t_teacher: cfg.t_teacher,
                targets: 0,
                episodes,
                seed_offset,
            },
            step_limit,
        )
    }

    /// The deployed agent's evaluation (`blob`, this trainer's export), with its means.
    pub fn evaluate_summary(
        &self,
        blob: &[u8],
        episodes: u64,
        seed_offset: u64,
    ) -> Result<crate::env::ant::deploy::Summary, String> {
        self.evaluate_blob(blob, episodes, seed_offset)
    }
}

/// What the trainer's greedy rule reads.
#[derive(Clone, Copy)]
struct GreedyParts<'a> {
    student: &'a AntStudentModel,
    teacher: &'a AntTeacher,
    t_teacher: usize,
    goals: Goals<'a>,
    inputs: TeacherInputs,
}

/// The observation values `hgr.teacher_inputs = "pose_and_sensors"` hides from the teacher:
/// the ant's joint velocities (`qvel`) and clipped contact forces.
const UNSEEN: core::ops::Range<usize> = crate::env::ant::OBS_QVEL..crate::env::ant::OBS_TORSO_ROT;

/// The teacher's view of `full` under `inputs` ([`UNSEEN`] zeroed for `pose_and_sensors`).
fn teacher_view(full: &GatherObs, inputs: TeacherInputs) -> GatherObs {
    let mut view = *full;
    if inputs == TeacherInputs::PoseAndSensors {
        view[UNSEEN].fill(0.0);
    }
    view
}

/// How many leading code values the teacher's policy counts (the rollout's log-probability
/// and the update's `LossCoefs::gaussian_dims`): the two an x-y subgoal reads, or all.
fn counted_codes(xy: bool) -> usize {
    if xy {
        hgr_core::subgoal::XY_CODES
    } else {
        CODE
    }
}

/// How a teacher's code becomes the code `z` the student acts on.
#[derive(Clone, Copy)]
struct Goals<'a> {
    /// `hgr.relative_codes`: the code is an offset from φ(s) at the decision.
    relative: bool,
    /// `hgr.teacher_goals = "xy"`: the code is an x-y subgoal that φ encodes.
    xy: bool,
    /// HRAC's projection, if any.
    map: Option<&'a CodeMap>,
}

impl Goals<'_> {
    /// `z` for `code` proposed at the student's observation `obs`: φ of the x-y subgoal
    /// with `xy`, then [`place_code`]; and φ(obs) when that computed it.
    fn place(
        &self,
        student: &AntStudentModel,
        obs: &AntObs,
        code: [f32; CODE],
    ) -> Result<([f32; CODE], Option<[f32; CODE]>), hgr_core::Error> {
        let code = if self.xy {
            let mut target = [0.0f32; OBS_ANT];
            hgr_core::subgoal::xy_subgoal(obs, &code, &mut target)?;
            student.phi.embed(Obs::Dense(&target))?
        } else {
            code
        };
        let mut now = None;
        let z = place_code(code, self.relative, self.map, || {
            let n = student.phi.embed(Obs::Dense(obs))?;
            now = Some(n);
            Ok::<_, hgr_core::Error>(n)
        })?;
        Ok((z, now))
    }
}

/// The trainer's greedy action ([`AntHgrTrainer::greedy_action`]).
fn greedy_bins(
    p: &GreedyParts<'_>,
    obs: &GatherObs,
    step: usize,
    z: &mut [f32; CODE],
) -> Result<Bins, hgr_core::Error> {
    let s = ant_part(obs);
    if step.is_multiple_of(p.t_teacher) {
        let view = teacher_view(obs, p.inputs);
        let code = p.teacher.greedy_code(Obs::Dense(&view))?;
        *z = p.goals.place(p.student, &s, code)?.0;
    }
    let mut acts = StudentActs::ZERO;
    p.student.greedy_bins(&s, &AntGoal::Code(*z), &mut acts)
}

/// One greedy episode of the trainer's rule on seed `seed`.
fn evaluate_episode_in_trainer(
    p: &GreedyParts<'_>,
    model: &AntModel,
    seed: u64,
) -> Result<crate::env::ant::deploy::Outcome, String> {
    let mut env =
        AntGather::new(std::sync::Arc::clone(model), seed).map_err(|e| format!("{e:#}"))?;
    let mut obs = [0.0f32; OBS_GATHER];
    let mut z = [0.0f32; CODE];
    let mut out = crate::env::ant::deploy::Outcome::default();
    let mut step = 0usize;
    while !env.done() {
        env.observe(&mut obs);
        let bins = greedy_bins(p, &obs, step, &mut z).map_err(|e| e.to_string())?;
        let tr = env
            .step(&crate::env::ant::action_of(&bins))
            .map_err(|e| e.to_string())?;
        out.reward += f64::from(tr.reward);
        out.died |= tr.died;
        out.steps += 1;
        step += 1;
    }
    crate::env::ant::deploy::count_caught(&env, &mut out, None);
    Ok(out)
}

/// The networks as the game's players on the ant, sampling with one environment's stream.
struct AntPlayers<'a> {
    monitor: &'a AntMonitor,
    student: &'a AntStudentModel,
    rng: &'a mut Pcg32,
    /// The last target with its code φ(s*): a round's student steps share one target.
    target_code: Option<(AntObs, [f32; CODE])>,
    m_acts: MonitorActs<HIDDEN, LOGITS>,
    s_acts: StudentActs<HIDDEN, LOGITS>,
}

impl GamePlayers<AntGame<'_>> for AntPlayers<'_> {
    #[inline(always)]
    fn monitor(&mut self, obs: &AntObs, time: f32) -> Result<Decision<Bins>, String> {
        self.monitor
            .forward(Obs::Dense(obs), time, &mut self.m_acts)
            .map_err(|e| e.to_string())?;
        let (bins, logp) = sample_bins(&self.m_acts.logits, self.rng).map_err(|e| e.to_string())?;
        Ok(Decision {
            action: bins,
            logp,
            value: self.m_acts.value,
        })
    }

    #[inline(always)]
    fn student(&mut self, obs: &AntObs, target: &AntObs) -> Result<Decision<Bins>, String> {
        let same = |a: &AntObs| {
            a.iter()
                .zip(target)
                .all(|(x, y)| x.to_bits() == y.to_bits())
        };
        let target_code = match &self.target_code {
            Some((cached, code)) if same(cached) => *code,
            _ => {
                let code = self
                    .student
                    .phi
                    .embed(Obs::Dense(target))
                    .map_err(|e| e.to_string())?;
                self.target_code = Some((*target, code));
                code
            }
        };
        let now = self
            .student
            .phi
            .embed(Obs::Dense(obs))
            .map_err(|e| e.to_string())?;
        let g: [f32; CODE] = core::array::from_fn(|k| target_code[k] - now[k]);
        self.student
            .student
            .forward(Obs::Dense(obs), &g, &mut self.s_acts)
            .map_err(|e| e.to_string())?;
        let (bins, logp) = sample_bins(&self.s_acts.logits, self.rng).map_err(|e| e.to_string())?;
        Ok(Decision {
            action: bins,
            logp,
            value: self.s_acts.value,
        })
    }
}

/// The teacher's raw action whose code ([`code_from_action`]) is `code` clipped to the
/// codes' range [−5, 5].
pub(crate) fn action_of_code(code: &[f32; CODE]) -> [f32; CODE] {
    code.map(|c| c.clamp(-5.0, 5.0) / 1.5)
}

/// The potential of `[hgr] teacher_shaping`: the apple sensor bins' sum minus the bomb
/// bins' in an AntGather observation (each bin 1 − d/6 m for its nearest object, 0 empty).
pub(crate) fn sensor_potential(full: &[f32; OBS_GATHER]) -> f32 {
    let apples: f32 = full[OBS_APPLES..OBS_BOMBS].iter().sum();
    let bombs: f32 = full[OBS_BOMBS..OBS_GATHER].iter().sum();
    apples - bombs
}

/// A teacher decision's reward `r` shaped by the potential: `r + c·(γ·Φ(s') − Φ(s))`, with
/// Φ(s') = 0 when the episode ended (`after` none), so that the shaping sums to −c·Φ(s₀)
/// over an episode whatever the teacher did (discounted: potential-based shaping keeps the
/// optimal policies).
pub(crate) fn shaped_reward(r: f32, coef: f32, gamma: f32, before: f32, after: Option<f32>) -> f32 {
    r + coef * (gamma * after.unwrap_or(0.0) - before)
}

/// A new AntGather episode in `slot` (its next training seed), observed.
fn begin_episode(slot: &mut Slot) -> EpisodeRun {
    let seed = slot.next_seed();
    slot.env.reset(seed);
    let mut full = [0.0f32; OBS_GATHER];
    slot.env.observe(&mut full);
    EpisodeRun {
        full,
        total: 0.0,
        died: false,
    }
}

/// One teacher decision of an AntGather episode and the student's steps under it (until
/// the episode ends): the teacher proposes a code (or, when nothing is trained, a
/// uniformly random code in [−5, 5]^K), `goals` turns it into `z` ([`Goals::place`]; a
/// code map only while training), and the student samples its actions on `g = z − φ(s)`
/// for `t_teacher` steps.
/// With `imitate` (the scripted subgoal's reach, m) and `train`, the decision also records
/// the scripted subgoal's code as a teacher imitation input (relative to φ(s) with
/// `relative`). With `shaping` (`[hgr] teacher_shaping` and the teacher's γ) the teacher's
/// sample is rewarded `r + c·(γ·Φ(s') − Φ(s))` ([`sensor_potential`]); the episode's total
/// stays the task reward.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn decide(
    student: &AntStudentModel,
    teacher: &AntTeacher,
    t_teacher: usize,
    train: bool,
    goals: Goals<'_>,
    inputs: TeacherInputs,
    slot: &mut Slot,
    inv_temp: f32,
    imitate: Option<f32>,
    shaping: Option<(f32, f32)>,
    episode: &mut EpisodeRun,
    batch: &mut EpisodeSamples<AntStudentInput, AntTeacherInput>,
) -> Result<(), TrainError> {
    let imitate = imitate.filter(|_| train);
    let full = &mut episode.full;
    let mut t_acts = TeacherActs::ZERO;
    let mut s_acts = StudentActs::ZERO;
    let teacher_obs = teacher_view(full, inputs);
    let (raw, z) = if train {
        teacher.forward(Obs::Dense(&teacher_obs), &mut t_acts)?;
        let raw = teacher.sample_action(&t_acts, &mut slot.rng);
        (raw, code_from_action(&raw))
    } else {
        let z: [f32; CODE] = core::array::from_fn(|_| slot.rng.next_f32() * 10.0 - 5.0);
        (z, z)
    };
    let goals = Goals {
        map: goals.map.filter(|_| train),
        ..goals
    };
    let obs = ant_part(full);
    // φ(s) of the decision, kept when `place_code` computes it.
    let (z, phi_now) = goals.place(student, &obs, z)?;
    let relative = goals.relative;
    let dims = counted_codes(goals.xy);
    if let Some(reach) = imitate {
        let mut code = oracle_code(student, &slot.env, &obs, f64::from(reach))?;
        // Relative codes: `place_code` computed φ(s), and the target is the offset.
        if let Some(now) = phi_now.filter(|_| relative) {
            for (c, n) in code.iter_mut().zip(now) {
                *c -= n;
            }
        }
        batch.teacher_imitation.push(AntTeacherInput {
            obs: teacher_obs,
            action: action_of_code(&code),
        });
    }
    let mut macro_reward = 0.0f32;
    for _ in 0..t_teacher {
        if slot.env.done() {
            break;
        }
        let obs = ant_part(full);
        let now = student.phi.embed(Obs::Dense(&obs))?;
        let g: [f32; CODE] = core::array::from_fn(|k| z[k] - now[k]);
        student.student.forward(Obs::Dense(&obs), &g, &mut s_acts)?;
        let logits = s_acts.logits.map(|l| l * inv_temp);
        let (bins, logp) = sample_bins(&logits, &mut slot.rng)?;
        let tr = slot
            .env
            .step(&crate::env::ant::action_of(&bins))
            .map_err(|e| TrainError::Game(e.to_string()))?;
        slot.env.observe(full);
        macro_reward += tr.reward;
        episode.died |= tr.died;
        batch.student.push(Sample {
            input: AntStudentInput {
                obs,
                goal: AntGoal::Code(z),
                action: bins,
            },
            logp,
            value: s_acts.value,
            reward: tr.reward,
            done: tr.done,
        });
    }
    episode.total += macro_reward;
    if train {
        let shaped = match shaping {
            Some((coef, gamma)) => shaped_reward(
                macro_reward,
                coef,
                gamma,
                sensor_potential(&teacher_obs),
                (!slot.env.done()).then(|| sensor_potential(full)),
            ),
            None => macro_reward,
        };
        batch.teacher.push(Sample {
            input: AntTeacherInput {
                obs: teacher_obs,
                action: raw,
            },
            logp: loss::gaussian_log_prob(
                &t_acts.mean[..dims],
                &teacher.log_std[..dims],
                &raw[..dims],
            ),
            value: t_acts.value,
            reward: shaped,
            done: slot.env.done(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sensor_potential_is_apples_seen_minus_bombs_seen() {
        use crate::env::ant::gather::{Kind, Object};
        let mut env = AntGather::new(crate::env::ant::load_model().unwrap(), 3).unwrap();
        env.reset(3);
        let [x, y, _] = env.ant().torso_pos();
        let h = env.ant().heading();
        let at = |d: f64, a: f64, kind| Object {
            x: x + d * (h + a).cos(),
            y: y + d * (h + a).sin(),
            kind,
        };
        let mut full = [0.0f32; OBS_GATHER];
        let mut potential = |objects: Vec<Object>| {
            env.set_objects(objects);
            env.observe(&mut full);
            sensor_potential(&full)
        };
        assert_eq!(potential(vec![]), 0.0);
        // An apple 3 m ahead reads 1 − 3/6; a bomb 1.5 m off to the left reads 0.75.
        let apple = potential(vec![at(3.0, 0.0, Kind::Apple)]);
        assert!((apple - 0.5).abs() < 1e-6, "{apple}");
        let both = potential(vec![at(3.0, 0.0, Kind::Apple), at(1.5, 1.0, Kind::Bomb)]);
        assert!((both - (0.5 - 0.75)).abs() < 1e-6, "{both}");
        // Behind the torso, out of sight: nothing.
        assert_eq!(
            potential(vec![at(2.0, std::f64::consts::PI, Kind::Apple)]),
            0.0
        );
    }

    #[test]
    fn the_shaping_rewards_approach_and_sums_to_the_start_potential() {
        // Coming nearer an apple pays; at γ = 1 the shaping over an episode telescopes
        // to −c·Φ(s₀), whatever the path.
        assert!((shaped_reward(0.0, 2.0, 1.0, 0.25, Some(0.5)) - 0.5).abs() < 1e-6);
        assert!((shaped_reward(1.0, 2.0, 1.0, 0.5, Some(0.25)) - 0.5).abs() < 1e-6);
        let phis = [0.3f32, 0.7, -0.2, 0.9];
        let total: f32 = (0..phis.len())
            .map(|k| shaped_reward(0.0, 1.5, 1.0, phis[k], phis.get(k + 1).copied()))
            .sum();
        assert!((total + 1.5 * phis[0]).abs() < 1e-6, "{total}");
        // Off (coef 0), the task reward passes through.
        assert_eq!(shaped_reward(-10.0, 0.0, 0.99, 0.4, None), -10.0);
    }

    #[test]
    fn action_of_code_inverts_the_teachers_code_map_on_its_range() {
        let codes: [f32; CODE] = core::array::from_fn(|k| k as f32 * 1.6 - 6.0);
        let back = code_from_action(&action_of_code(&codes));
        for (c, b) in codes.iter().zip(back) {
            assert!((c.clamp(-5.0, 5.0) - b).abs() < 1e-5, "{c} -> {b}");
        }
    }
}
