//! HGR's settings as config files and checkpoints hold them (`[hgr]`, on either
//! environment): [`HgrSettings`], the serde form of [`HgrConfig`] without the environment,
//! seed and budget. Every key has a default ([`HgrSettings::default`] on MazeBase,
//! [`HgrSettings::ant`] on AntGather), a misspelt key is an error, and a partial
//! `[hgr.*_ppo]` section fills its other keys from that network's own defaults.
use hgr_core::maze;
use hgr_core::policy::EncoderForm;
use serde::{Deserialize, Serialize};

use crate::algo::game::GameConfig;
use crate::algo::hgr::{HgrConfig, StudentFinetune, TeacherGoals, TeacherImitation, TeacherInputs};
use crate::engine::ppo::PpoConfig;

/// HGR settings (`[hgr]`): [`HgrConfig`] without the environment, the seed and the step
/// budget, which are the run's.
///
/// A partial `[hgr.monitor_ppo]` (or student, teacher) section fills its other keys from
/// that network's own defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct HgrSettings {
    /// Parallel environments.
    pub num_envs: usize,
    /// Environment steps spent pretraining; absent: 40% of `total_steps`. The trainer
    /// writes the resolved number into `config.json`.
    pub pretrain_steps: Option<u64>,
    /// The monitor–student game.
    pub game: GameConfig,
    /// Games per environment per pretraining iteration.
    pub games_per_iteration: usize,
    /// Imitation coefficient α1 of the student on the monitor's moves (paper: 0.03).
    pub imitation: f32,
    /// Pretraining stage on (off: the "without pretraining" ablation).
    pub pretrain: bool,
    /// Fine-tuning stage on (off: the "without fine-tuning" ablation).
    pub finetune: bool,
    /// Fine-tuning trains the student too (the paper: on); off trains only the teacher.
    pub finetune_student: bool,
    /// How fine-tuning trains the student (`StudentFinetune`: entropy, advantages,
    /// discount, λ, temperature, rate, epochs, and the switch between the stages); its
    /// other PPO settings are `student_ppo`'s.
    pub student_finetune: StudentFinetune,
    /// Steps between teacher decisions, T_Tea (the paper's: MazeBase 5, AntGather 50 = T_M).
    pub t_teacher: usize,
    /// Teacher decisions per episode (MazeBase 8, AntGather 20; the episode is T_Tea × this).
    pub teacher_decisions: usize,
    /// Initial log-std of the teacher's Gaussian over raw actions (see `HgrConfig`).
    pub teacher_log_std: f32,
    /// Episodes per environment per fine-tuning iteration (MazeBase 4: fewer leave too few
    /// task successes per update while fine-tuning starts; AntGather 1 of 1000 steps).
    pub episodes_per_iteration: usize,
    /// Evaluate after the first epoch, every this many epochs and after the last.
    pub eval_every: u64,
    /// Greedy episodes per evaluation.
    pub eval_episodes: u64,
    /// First evaluation seed (evaluation seeds stay below 2^63; training's never do).
    pub eval_seed_offset: u64,
    /// agent.blob is the agent of the best evaluation (true), not the last iteration's.
    pub deploy_best: bool,
    /// PPO of the monitor (entropy β = 0.01). A partial section, like the other two,
    /// fills its other keys from this network's defaults.
    #[serde(deserialize_with = "monitor_ppo_section")]
    pub monitor_ppo: PpoConfig,
    /// PPO of the student and φ (entropy 0.01 in pretraining; fine-tuning's overrides are
    /// `student_finetune`).
    #[serde(deserialize_with = "student_ppo_section")]
    pub student_ppo: PpoConfig,
    /// PPO of the teacher (MazeBase without entropy bonus, AntGather with 0.01).
    #[serde(deserialize_with = "teacher_ppo_section")]
    pub teacher_ppo: PpoConfig,
    /// The target encoder of the student: `target_only` (the paper's MazeBase choice,
    /// g = φ(s*)) or `difference` (g = φ(s*) − φ(s), the paper's AntGather choice).
    pub encoder: EncoderFile,
    /// The teacher's codes as offsets from φ at its decision, z = φ(s_d) + code (default
    /// false: the paper's absolute codes). The blob records it; see docs/config.md.
    pub relative_codes: bool,
    /// The teacher's imitation of scripted subgoals in fine-tuning (AntGather only; default
    /// coef 0: off, the paper's teacher). See docs/config.md.
    pub teacher_imitation: TeacherImitation,
    /// Weight of the teacher's reward shaping from its sensors in fine-tuning (AntGather
    /// only; default 0: off, the paper's teacher). See docs/config.md.
    pub teacher_shaping: f32,
    /// What the teacher's code means: `codes` (default, the paper's: the target's code
    /// itself) or `xy` (AntGather only: an x-y subgoal in the torso's frame that φ
    /// encodes). See docs/config.md.
    pub teacher_goals: TeacherGoals,
    /// What the teacher sees: `all` (default, the paper's: the whole task observation) or
    /// `pose_and_sensors` (AntGather only: without the ant's joint velocities and contact
    /// forces). See docs/config.md.
    pub teacher_inputs: TeacherInputs,
}

/// A `[hgr.*_ppo]` section read over that network's own defaults: serde alone would fill
/// a partial section from [`PpoConfig::default`], and the networks' defaults differ (on MazeBase
/// the teacher has no entropy bonus). Binary formats (the checkpoint's copy of the config)
/// hold every key and read as they are.
fn ppo_section_over<'de, D: serde::Deserializer<'de>>(
    d: D,
    defaults: PpoConfig,
) -> Result<PpoConfig, D::Error> {
    use serde::de::Error;
    if !d.is_human_readable() {
        return PpoConfig::deserialize(d);
    }
    let given = serde_json::Map::<String, serde_json::Value>::deserialize(d)?;
    let mut merged = match serde_json::to_value(defaults) {
        Ok(serde_json::Value::Object(m)) => m,
        other => return Err(D::Error::custom(format!("PPO defaults: {other:?}"))),
    };
    merged.extend(given);
    serde_json::from_value(serde_json::Value::Object(merged)).map_err(D::Error::custom)
}

fn monitor_ppo_section<'de, D: serde::Deserializer<'de>>(d: D) -> Result<PpoConfig, D::Error> {
    ppo_section_over(d, HgrSettings::default().monitor_ppo)
}

fn student_ppo_section<'de, D: serde::Deserializer<'de>>(d: D) -> Result<PpoConfig, D::Error> {
    ppo_section_over(d, HgrSettings::default().student_ppo)
}

fn teacher_ppo_section<'de, D: serde::Deserializer<'de>>(d: D) -> Result<PpoConfig, D::Error> {
    ppo_section_over(d, HgrSettings::default().teacher_ppo)
}

/// The target-encoder form as a config value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum EncoderFile {
    /// g = φ(s*) (eq. 8).
    TargetOnly,
    /// g = φ(s*) − φ(s) (eq. 7).
    Difference,
}

impl From<EncoderForm> for EncoderFile {
    fn from(f: EncoderForm) -> Self {
        match f {
            EncoderForm::TargetOnly => EncoderFile::TargetOnly,
            EncoderForm::Difference => EncoderFile::Difference,
        }
    }
}

impl From<EncoderFile> for EncoderForm {
    fn from(f: EncoderFile) -> Self {
        match f {
            EncoderFile::TargetOnly => EncoderForm::TargetOnly,
            EncoderFile::Difference => EncoderForm::Difference,
        }
    }
}

/// A valid maze for the defaults of settings that do not depend on it.
fn placeholder_maze() -> maze::Config {
    maze::Config::new(9, 9, 3).unwrap_or_else(|_| unreachable!("9x9 task 3 is valid"))
}

impl Default for HgrSettings {
    fn default() -> Self {
        // The maze, seed and budget are placeholders: only the HGR fields are taken, and
        // the pretraining budget follows the run's total unless a file sets it.
        let mut file = HgrSettings::from(&HgrConfig::<maze::Config>::new(placeholder_maze(), 0, 0));
        file.pretrain_steps = None;
        file
    }
}

impl<C> From<&HgrConfig<C>> for HgrSettings {
    fn from(c: &HgrConfig<C>) -> Self {
        let HgrConfig {
            env: _,
            seed: _,
            num_envs,
            total_steps: _,
            pretrain_steps,
            ref game,
            games_per_iteration,
            imitation,
            pretrain,
            finetune,
            finetune_student,
            student_finetune,
            t_teacher,
            teacher_decisions,
            teacher_log_std,
            episodes_per_iteration,
            ref monitor_ppo,
            ref student_ppo,
            ref teacher_ppo,
            eval_every,
            eval_episodes,
            eval_seed_offset,
            deploy_best,
            encoder,
            relative_codes,
            teacher_imitation,
            teacher_shaping,
            teacher_goals,
            teacher_inputs,
        } = *c;
        HgrSettings {
            num_envs,
            pretrain_steps: Some(pretrain_steps),
            game: *game,
            games_per_iteration,
            imitation,
            pretrain,
            finetune,
            finetune_student,
            student_finetune,
            t_teacher,
            teacher_decisions,
            teacher_log_std,
            episodes_per_iteration,
            eval_every,
            eval_episodes,
            eval_seed_offset,
            deploy_best,
            monitor_ppo: monitor_ppo.clone(),
            student_ppo: student_ppo.clone(),
            teacher_ppo: teacher_ppo.clone(),
            encoder: encoder.into(),
            relative_codes,
            teacher_imitation,
            teacher_shaping,
            teacher_goals,
            teacher_inputs,
        }
    }
}

impl HgrSettings {
    /// AntGather's defaults (the paper's where it gives them): 16 environments, games of
    /// T_M = 50 and T_S = 70 with a progress reward of 5 per metre (not the paper's; without
    /// it the student ignores its goal, docs/experiments.md), one game and one episode per
    /// environment per iteration,
    /// T_Tea = 50 over 20 decisions (1000-step episodes), 8 evaluation episodes, the
    /// difference encoder g = φ(s*) − φ(s), and every PPO section at [`PpoConfig::default`].
    /// Fine-tuning keeps the student's pretraining PPO (no optimiser restart, no fresh
    /// value head), the teacher starts at log-std 0 with entropy 0.01, and the last agent
    /// is deployed.
    pub fn ant() -> Self {
        let ppo = PpoConfig::default();
        HgrSettings {
            num_envs: 16,
            pretrain_steps: None,
            game: GameConfig {
                t_monitor: 50,
                t_student: 70,
                progress_reward: 5.0,
                ..GameConfig::default()
            },
            games_per_iteration: 1,
            imitation: 0.03,
            pretrain: true,
            finetune: true,
            finetune_student: true,
            student_finetune: StudentFinetune {
                ent_coef: ppo.ent_coef,
                norm_adv: ppo.norm_adv,
                gamma: ppo.gamma,
                temperature: ppo.temperature,
                temperature_end: ppo.temperature,
                fresh_value: false,
                restart_optimizer: false,
                gae_lambda: ppo.gae_lambda,
                lr_scale: 1.0,
                epochs: 0,
            },
            t_teacher: 50,
            teacher_decisions: 20,
            teacher_log_std: 0.0,
            episodes_per_iteration: 1,
            eval_every: 10,
            eval_episodes: 8,
            eval_seed_offset: 0,
            deploy_best: false,
            monitor_ppo: ppo.clone(),
            student_ppo: ppo.clone(),
            teacher_ppo: ppo,
            encoder: EncoderFile::Difference,
            relative_codes: false,
            teacher_imitation: TeacherImitation::default(),
            teacher_shaping: 0.0,
            teacher_goals: TeacherGoals::Codes,
            teacher_inputs: TeacherInputs::All,
        }
    }

    /// The typed config for an environment, seed and step budget (not yet validated).
    pub fn to_config<C>(&self, env: C, seed: u64, total_steps: u64) -> HgrConfig<C> {
        let HgrSettings {
            num_envs,
            pretrain_steps,
            ref game,
            games_per_iteration,
            imitation,
            pretrain,
            finetune,
            finetune_student,
            student_finetune,
            t_teacher,
            teacher_decisions,
            teacher_log_std,
            episodes_per_iteration,
            eval_every,
            eval_episodes,
            eval_seed_offset,
            deploy_best,
            ref monitor_ppo,
            ref student_ppo,
            ref teacher_ppo,
            encoder,
            relative_codes,
            teacher_imitation,
            teacher_shaping,
            teacher_goals,
            teacher_inputs,
        } = *self;
        HgrConfig {
            env,
            seed,
            total_steps,
            num_envs,
            pretrain_steps: pretrain_steps
                .unwrap_or_else(|| HgrConfig::<C>::default_pretrain_steps(total_steps)),
            game: *game,
            games_per_iteration,
            imitation,
            pretrain,
            finetune,
            finetune_student,
            student_finetune,
            t_teacher,
            teacher_decisions,
            teacher_log_std,
            episodes_per_iteration,
            eval_every,
            eval_episodes,
            eval_seed_offset,
            deploy_best,
            monitor_ppo: monitor_ppo.clone(),
            student_ppo: student_ppo.clone(),
            teacher_ppo: teacher_ppo.clone(),
            encoder: encoder.into(),
            relative_codes,
            teacher_imitation,
            teacher_shaping,
            teacher_goals,
            teacher_inputs,
        }
    }
}
