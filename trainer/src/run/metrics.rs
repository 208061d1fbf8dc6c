//! Metrics under fixed names (cleanrl's). The run folder's `metrics.csv` is written by
//! [`crate::run`], one flushed row per epoch.
//!
//! Names: `global_step`, `losses/policy`, `losses/value`, `losses/entropy`,
//! `losses/approx_kl`, `losses/clipfrac`, `losses/imitation`, `charts/SPS`,
//! `charts/success_rate`, `charts/episodes`, `charts/episode_reward`, and, where evaluation
//! runs, `eval/success_rate`.
use crate::engine::ppo::UpdateStats;

/// One row of named values, in a fixed column order.
pub type Row = Vec<(&'static str, f64)>;

/// The loss columns of one PPO update.
pub fn loss_columns(s: &UpdateStats) -> Row {
    vec![
        ("losses/policy", s.policy),
        ("losses/value", s.value),
        ("losses/entropy", s.entropy),
        ("losses/approx_kl", s.approx_kl),
        ("losses/clipfrac", s.clipfrac),
        ("losses/imitation", s.imitation),
    ]
}
