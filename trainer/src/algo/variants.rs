//! The algorithms of the paper's tables by name: HGR, its baselines (HSP, HRAC, SNN4HRL),
//! its mechanism ablations (only penalty, only relay) and stage ablations (without
//! fine-tuning, without pretraining), plus flat PPO.
//!
//! HSP and the four ablations are HGR's own code with switches ([`crate::algo::game::GameConfig`]'s
//! `relay` and `auxiliary_penalty`, [`crate::algo::hgr::HgrConfig`]'s `pretrain` and `finetune`);
//! [`Variant::apply`] sets exactly the switches a name stands for and nothing else, so
//! `trainer train --algo hsp` and the experiments' HSP rows are one configuration.
use crate::config::{Algo, RunConfig};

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

    /// Sets the run's algorithm and the switches this variant names; every other value of
    /// `cfg` is left as it is.
    pub fn apply(self, cfg: &mut RunConfig) {
        let (algo, relay, penalty, pretrain, finetune) = match self {
            Variant::Hgr => (Algo::Hgr, true, true, true, true),
            Variant::Hsp => (Algo::Hgr, false, false, true, true),
            Variant::PenaltyOnly => (Algo::Hgr, false, true, true, true),
            Variant::RelayOnly => (Algo::Hgr, true, false, true, true),
            Variant::NoFinetune => (Algo::Hgr, true, true, true, false),
            Variant::NoPretrain => (Algo::Hgr, true, true, false, true),
            Variant::Hrac => (Algo::Hrac, false, false, true, true),
            Variant::Snn4hrl => {
                cfg.algo = Algo::Snn4hrl;
                return;
            }
            Variant::Flat => {
                cfg.algo = Algo::Flat;
                return;
            }
        };
        cfg.algo = algo;
        cfg.hgr.game.relay = relay;
        cfg.hgr.game.auxiliary_penalty = penalty;
        cfg.hgr.pretrain = pretrain;
        cfg.hgr.finetune = finetune;
    }

    /// The variant a config is, if it has a name: the algorithm, and for HGR the one
    /// combination of switches [`Variant::apply`] sets.
    pub fn of(cfg: &RunConfig) -> Option<Variant> {
        match cfg.algo {
            Algo::Flat => Some(Variant::Flat),
            Algo::Snn4hrl => Some(Variant::Snn4hrl),
            Algo::Hrac => Some(Variant::Hrac),
            Algo::Hgr => {
                let (g, h) = (&cfg.hgr.game, &cfg.hgr);
                Variant::ALL.into_iter().find(|v| {
                    let mut probe = cfg.clone();
                    v.apply(&mut probe);
                    probe.algo == Algo::Hgr
                        && probe.hgr.game.relay == g.relay
                        && probe.hgr.game.auxiliary_penalty == g.auxiliary_penalty
                        && probe.hgr.pretrain == h.pretrain
                        && probe.hgr.finetune == h.finetune
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The switches of a config: (relay, penalty, pretrain, finetune).
    fn switches(c: &RunConfig) -> (bool, bool, bool, bool) {
        (
            c.hgr.game.relay,
            c.hgr.game.auxiliary_penalty,
            c.hgr.pretrain,
            c.hgr.finetune,
        )
    }

    #[test]
    fn each_variant_changes_exactly_the_switches_it_names() {
        let base = RunConfig::default();
        let hgr = switches(&base);
        assert_eq!(hgr, (true, true, true, true));
        let expect = [
            (Variant::Hgr, (true, true, true, true)),
            (Variant::Hsp, (false, false, true, true)),
            (Variant::PenaltyOnly, (false, true, true, true)),
            (Variant::RelayOnly, (true, false, true, true)),
            (Variant::NoFinetune, (true, true, true, false)),
            (Variant::NoPretrain, (true, true, false, true)),
        ];
        for (v, want) in expect {
            let mut c = base.clone();
            v.apply(&mut c);
            assert_eq!(switches(&c), want, "{}", v.name());
            // Nothing else moved: putting the switches back gives the default config.
            let mut back = c.clone();
            Variant::Hgr.apply(&mut back);
            assert_eq!(back, base, "{}", v.name());
            assert_eq!(Variant::of(&c), Some(v));
            assert_eq!(Variant::from_name(v.name()), Some(v));
            c.validate().unwrap();
        }
    }

    #[test]
    fn run_names_follow_the_variant() {
        let mut c = RunConfig::default();
        Variant::Hsp.apply(&mut c);
        assert_eq!(c.run_name(), "hsp-maze-task3-9x9-seed1");
        Variant::Hrac.apply(&mut c);
        assert_eq!(c.run_name(), "hrac-maze-task3-9x9-seed1");
        // A combination without a name keeps the algorithm's.
        let mut odd = RunConfig::default();
        odd.hgr.game.relay = false;
        odd.hgr.finetune = false;
        assert_eq!(Variant::of(&odd), None);
        assert_eq!(odd.run_name(), "hgr-maze-task3-9x9-seed1");
    }
}
