//! The algorithms of the paper's tables by name: HGR, its baselines (HSP, HRAC, SNN4HRL),
//! its mechanism ablations (only penalty, only relay) and stage ablations (without
//! fine-tuning, without pretraining), plus flat PPO.
//!
//! HSP and the four ablations are HGR's own code with switches ([`crate::algo::game::GameConfig`]'s
//! `relay` and `auxiliary_penalty`, [`crate::algo::hgr::HgrConfig`]'s `pretrain` and `finetune`);
//! `Variant::apply` (in [`crate::config`], which owns the run config) sets exactly the
//! switches a name stands for and nothing else, so
//! `trainer train --algo hsp` and the experiments' HSP rows are one configuration.

/// A named algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Variant {
    /// HGR: both mechanisms, both stages.
    Hgr,
    /// HSP: relay and penalty off.
    Hsp,
    /// Only the auxiliary penalty (relay off).
    PenaltyOnly,
    /// Only the state relay (penalty off).
    RelayOnly,
    /// Without the fine-tuning stage (the pretrained student on random codes).
    NoFinetune,
    /// Without the pretraining stage (teacher and student from scratch).
    NoPretrain,
    /// HRAC: HSP's pretraining, the teacher's codes projected onto the adjacent region.
    Hrac,
    /// SNN4HRL: skills with a mutual-information bonus, then a manager.
    Snn4hrl,
    /// Flat PPO, the no-hierarchy reference.
    Flat,
}

impl Variant {
    /// Every variant, in the order the CLI lists them.
    pub const ALL: [Variant; 9] = [
        Variant::Hgr,
        Variant::Hsp,
        Variant::PenaltyOnly,
        Variant::RelayOnly,
        Variant::NoFinetune,
        Variant::NoPretrain,
        Variant::Hrac,
        Variant::Snn4hrl,
        Variant::Flat,
    ];

    /// The name on the command line and in run folders.
    pub const fn name(self) -> &'static str {
        match self {
            Variant::Hgr => "hgr",
            Variant::Hsp => "hsp",
            Variant::PenaltyOnly => "hgr-penalty-only",
            Variant::RelayOnly => "hgr-relay-only",
            Variant::NoFinetune => "hgr-no-finetune",
            Variant::NoPretrain => "hgr-no-pretrain",
            Variant::Hrac => "hrac",
            Variant::Snn4hrl => "snn4hrl",
            Variant::Flat => "flat",
        }
    }

    /// The row label in the paper's tables.
    pub const fn label(self) -> &'static str {
        match self {
            Variant::Hgr => "HGR",
            Variant::Hsp => "HSP",
            Variant::PenaltyOnly => "Only+Auxiliary Penalty",
            Variant::RelayOnly => "Only+Relay",
            Variant::NoFinetune => "HGR(without fine-tuning stage)",
            Variant::NoPretrain => "HGR(without pretraining stage)",
            Variant::Hrac => "HRAC",
            Variant::Snn4hrl => "SNN4HRL",
            Variant::Flat => "Flat PPO",
        }
    }

    /// The variant called `name`.
    pub fn from_name(name: &str) -> Option<Variant> {
        Variant::ALL.into_iter().find(|v| v.name() == name)
    }

    /// The names, comma-separated (for messages).
    pub fn names() -> String {
        Variant::ALL.map(Variant::name).join(", ")
    }
}
