//! HRAC and SNN4HRL on AntGather: the projection keeps the ant's codes in the adjacent
//! region, both trainers give the same weights on any thread count and resume bit for bit,
//! the mutual-information bonus reads the x-y grid, and bad settings are refused by key.
use hgr_core::policy::Obs;
use hgr_core::rng::Pcg32;
use hgr_trainer::algo::hgr::ant::{Gather, GatherConfig, Stage};
use hgr_trainer::algo::hgr::settings::HgrSettings;
use hgr_trainer::algo::hrac::ant::{AntHracConfig, AntHracTrainer};
use hgr_trainer::algo::hrac::{CODE_BOUND, HracSettings, project_code};
use hgr_trainer::algo::snn4hrl::SnnSettings;
use hgr_trainer::algo::snn4hrl::ant::{AntSnnConfig, AntSnnTrainer, cell_of, mi_bonus};
use hgr_trainer::engine::grad::Tensors;
use hgr_trainer::env::ant::gather::{AntGather, OBS_GATHER};
use hgr_trainer::env::ant::{OBS_ANT, load_model};
use hgr_trainer::nets::ant::CODE;
use hgr_trainer::run::metrics::Row;

fn bits<T: Tensors + ?Sized>(net: &T) -> Vec<u32> {
    net.tensors()
        .iter()
        .flat_map(|t| t.iter().map(|v| v.to_bits()))
        .collect()
}

fn col(row: &Row, name: &str) -> f64 {
    row.iter()
        .find(|(n, _)| *n == name)
        .unwrap_or_else(|| panic!("no column {name}"))
        .1
}

/// HSP's pretraining on 3 environments for one iteration, then fine-tuning; 8 radius
/// samples, one evaluation episode.
fn small_hrac(seed: u64) -> AntHracConfig {
    let mut settings = HgrSettings {
        num_envs: 3,
        pretrain_steps: Some(1),
        eval_episodes: 1,
        ..HgrSettings::ant()
    };
    settings.game.relay = false;
    settings.game.auxiliary_penalty = false;
    AntHracConfig {
        hgr: settings.to_config(GatherConfig, seed, 1_000_000),
        hrac: HracSettings {
            samples: 8,
            ..HracSettings::ant()
        },
    }
}

fn on_threads<T>(threads: usize, f: impl FnOnce() -> T + Send) -> T
where
    T: Send,
{
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// [`on_threads`] on a pool whose workers run the baseline build.
fn on_baseline<T>(threads: usize, f: impl FnOnce() -> T + Send) -> T
where
    T: Send,
{
    hgr_trainer::engine::simd::baseline_pool(threads).install(f)
}

/// Pretraining, then fine-tuning with the region.
fn hrac_two_iterations(threads: usize) -> (AntHracTrainer, Row) {
    on_threads(threads, || {
        let mut t = AntHracTrainer::new(small_hrac(5)).unwrap();
        assert_eq!(t.inner().stage(), Stage::Pretrain);
        let first = t.iterate().unwrap();
        assert_eq!(
            (col(&first, "stage"), col(&first, "hrac/radius")),
            (0.0, 0.0)
        );
        assert!(t.radius().is_none());
        let row = t.iterate().unwrap();
        (t, row)
    })
}

#[test]
fn ant_hrac_projection_keeps_codes_inside_the_region_and_a_code_inside_stays() {
    // Centres are φ of real ant states, proposals the codes the teacher can emit.
    let trainer = AntHracTrainer::new(small_hrac(3)).unwrap();
    let phi = &trainer.inner().student().phi;
    let mut env = AntGather::new(load_model().unwrap(), 4).unwrap();
    let mut obs = [0.0f32; OBS_GATHER];
    let mut rng = Pcg32::new(11, 3);
    let (mut moved, mut kept) = (0, 0);
    for step in 0..60 {
        env.observe(&mut obs);
        let c = phi.embed(Obs::Dense(&obs[..OBS_ANT])).unwrap();
        for r in [0.05f32, 0.5, 3.0] {
            let p: [f32; CODE] = core::array::from_fn(|_| rng.next_f32() * 10.0 - 5.0);
            let x = project_code(&p, &c, r);
            let d = x
                .iter()
                .zip(&c)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f32>()
                .sqrt();
            assert!(
                d <= r * (1.0 + 1e-4) + 1e-5,
                "step {step}: ‖x − c‖ = {d} > r = {r}"
            );
            assert!(
                x.iter().all(|v| v.abs() <= CODE_BOUND as f32),
                "{x:?} leaves the box"
            );
            moved += usize::from(x != p);
            // A point strictly inside the region comes back bit for bit.
            let inside: [f32; CODE] =
                core::array::from_fn(|i| (c[i] + (x[i] - c[i]) * 0.5).clamp(-4.9, 4.9));
            let di = inside
                .iter()
                .zip(&c)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f32>()
                .sqrt();
            if di < r * 0.99 {
                assert_eq!(project_code(&inside, &c, r), inside);
                kept += 1;
            }
            // The projection is idempotent: its answer is in the region.
            let again = project_code(&x, &c, r);
            let moved_again = again
                .iter()
                .zip(&x)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max);
            assert!(moved_again <= 1e-4, "{moved_again}");
        }
        if env.step(&[step % 5; 8]).unwrap().done {
            env.reset(step as u64);
        }
    }
    assert!(moved > 100 && kept > 100, "moved {moved}, kept {kept}");
}

#[test]
fn ant_hrac_weights_do_not_depend_on_the_thread_count_and_the_region_binds() {
    let (one, row) = hrac_two_iterations(1);
    let (two, _) = hrac_two_iterations(2);
    assert_eq!(one.checkpoint().unwrap(), two.checkpoint().unwrap());
    // Fine-tuning estimated a radius from the pretrained monitor and projected proposals.
    let r = one.radius().unwrap();
    assert!(r.is_finite() && r > 1e-3, "{r}");
    assert_eq!(col(&row, "stage"), 1.0);
    assert_eq!(col(&row, "hrac/radius"), f64::from(r));
    let projected = col(&row, "hrac/projected");
    assert!(projected > 0.0 && projected <= 1.0, "{projected}");
    assert!(col(&row, "eval/episode_reward").is_finite());
    assert!(col(&row, "charts/episode_reward").is_finite());
    // A fixed radius skips the estimate.
    let mut cfg = small_hrac(5);
    cfg.hrac.radius = Some(0.75);
    assert_eq!(AntHracTrainer::new(cfg).unwrap().radius(), Some(0.75));
}

#[test]
fn ant_hrac_checkpoint_resumes_bit_for_bit() {
    let (whole, _) = hrac_two_iterations(2);
    let mut first = AntHracTrainer::new(small_hrac(5)).unwrap();
    first.iterate().unwrap();
    let bytes = first.checkpoint().unwrap();
    let mut resumed = AntHracTrainer::restore(small_hrac(5), &bytes).unwrap();
    resumed.iterate().unwrap();
    assert_eq!(whole.checkpoint().unwrap(), resumed.checkpoint().unwrap());
    // Resumed after the radius is known, the next iteration matches too.
    let mut a = AntHracTrainer::restore(small_hrac(5), &whole.checkpoint().unwrap()).unwrap();
    assert_eq!(a.radius(), whole.radius());
    let mut b = whole;
    a.iterate().unwrap();
    b.iterate().unwrap();
    assert_eq!(a.checkpoint().unwrap(), b.checkpoint().unwrap());
    // Another region's checkpoint is refused, naming why.
    let mut other = small_hrac(5);
    other.hrac.quantile = 0.5;
    let err = AntHracTrainer::restore(other, &bytes).unwrap_err();
    assert!(err.contains("another run"), "{err}");
}

/// Skills on 3 environments, one 40-step rollout each for one iteration, then the manager.
fn small_snn(seed: u64) -> AntSnnConfig {
    AntSnnConfig {
        seed,
        total_steps: 1_000_000,
        snn: SnnSettings {
            num_envs: 3,
            pretrain_steps: Some(1),
            skill_steps: 40,
            eval_episodes: 1,
            ..SnnSettings::ant()
        },
    }
}

fn snn_two_iterations(threads: usize) -> (AntSnnTrainer, Row, Row) {
    on_threads(threads, snn_two_iterations_here)
}

/// [`snn_two_iterations`] on the current pool.
fn snn_two_iterations_here() -> (AntSnnTrainer, Row, Row) {
    let mut t = AntSnnTrainer::new(small_snn(8)).unwrap();
    assert!(t.pretraining());
    let fresh = (bits(t.skills()), bits(t.manager()));
    let pre = t.iterate().unwrap();
    assert!(!t.pretraining());
    let skills = bits(t.skills());
    assert_ne!(skills, fresh.0, "pretraining left the skills as they were");
    assert_eq!(bits(t.manager()), fresh.1, "pretraining moved the manager");
    let manager = t.iterate().unwrap();
    assert_eq!(
        bits(t.skills()),
        skills,
        "the manager stage moved the frozen skills"
    );
    assert_ne!(bits(t.manager()), fresh.1, "the manager did not learn");
    (t, pre, manager)
}

#[test]
fn ant_snn4hrl_vector_builds_give_the_baseline_bits() {
    let (widest, _, _) = snn_two_iterations(1);
    let (baseline, _, _) = on_baseline(1, snn_two_iterations_here);
    assert_eq!(bits(widest.skills()), bits(baseline.skills()));
    assert_eq!(bits(widest.manager()), bits(baseline.manager()));
    assert_eq!(widest.checkpoint().unwrap(), baseline.checkpoint().unwrap());
}

#[test]
fn ant_snn4hrl_weights_do_not_depend_on_the_thread_count() {
    let (one, pre, manager) = snn_two_iterations(1);
    let (two, _, _) = snn_two_iterations(2);
    assert_eq!(one.checkpoint().unwrap(), two.checkpoint().unwrap());
    assert_eq!(col(&pre, "stage"), 0.0);
    assert!(col(&pre, "skills/proxy_reward") > 0.0);
    assert!(col(&pre, "skills/mi_bonus") <= 0.0);
    assert!(col(&pre, "skills/cells") >= 1.0);
    assert_eq!(col(&manager, "stage"), 1.0);
    assert!(col(&manager, "charts/episode_reward").is_finite());
    assert!(col(&manager, "eval/episode_reward").is_finite());
    // One rollout per environment, then one episode each (both cut short where the ant
    // died).
    let pre_steps = col(&pre, "global_step") as u64;
    assert!(pre_steps > 0 && pre_steps <= 120, "{pre_steps}");
    let episode_steps = one.global_step() - pre_steps;
    assert!(
        episode_steps > 0 && episode_steps <= 3 * 1000,
        "{episode_steps}"
    );
}

#[test]
fn ant_snn4hrl_checkpoint_resumes_bit_for_bit() {
    let (whole, _, _) = snn_two_iterations(2);
    let mut first = AntSnnTrainer::new(small_snn(8)).unwrap();
    first.iterate().unwrap();
    let bytes = first.checkpoint().unwrap();
    let mut resumed = AntSnnTrainer::restore(small_snn(8), &bytes).unwrap();
    resumed.iterate().unwrap();
    assert_eq!(whole.checkpoint().unwrap(), resumed.checkpoint().unwrap());
    let err = AntSnnTrainer::restore(small_snn(9), &bytes).unwrap_err();
    assert!(err.contains("another run"), "{err}");
}

#[test]
fn ant_mi_bonus_reads_the_xy_grid() {
    // Cells are squares of the given side on the x-y displacement, floored on both sides
    // of zero.
    assert_eq!(cell_of(0.2, 0.7, 1.0), cell_of(0.9, 0.1, 1.0));
    assert_ne!(cell_of(-0.1, 0.5, 1.0), cell_of(0.1, 0.5, 1.0));
    assert_ne!(cell_of(0.5, -0.1, 1.0), cell_of(0.5, 0.1, 1.0));
    assert_ne!(cell_of(0.5, 2.0, 1.0), cell_of(2.0, 0.5, 1.0));
    assert_eq!(cell_of(1.2, 0.0, 0.5), cell_of(1.4, 0.4, 0.5));
    assert_ne!(cell_of(1.2, 0.0, 0.5), cell_of(1.6, 0.0, 0.5));
    // Far beyond the arena the index clamps instead of wrapping.
    assert_eq!(cell_of(1e9, 0.0, 1.0), cell_of(1e10, 0.0, 1.0));
    assert_ne!(cell_of(1e9, 0.0, 1.0), cell_of(-1e9, 0.0, 1.0));
    // Skill 0 walks east, skill 1 north, and both pass the start cell: the bonus is 0
    // where one skill owns the cell and ln ½ where both were.
    let path = |z: usize, dir: (f32, f32)| {
        (0..3).map(move |k| {
            (
                z,
                cell_of(dir.0 * k as f32 * 1.1, dir.1 * k as f32 * 1.1, 1.0),
            )
        })
    };
    let steps: Vec<(usize, u32)> = path(0, (1.0, 0.0)).chain(path(1, (0.0, 1.0))).collect();
    let b = mi_bonus(&steps, 0.5);
    let half = 0.5 * 0.5f32.ln();
    let want = [half, 0.0, 0.0, half, 0.0, 0.0];
    for (got, want) in b.iter().zip(want) {
        assert!((got - want).abs() < 1e-6, "{b:?}");
    }
}

#[test]
fn ant_baseline_settings_refuse_bad_values_by_key() {
    let bad_hrac = |f: fn(&mut HracSettings), needle: &str| {
        let mut s = HracSettings::ant();
        f(&mut s);
        let err = s.validate_for::<Gather>().unwrap_err();
        assert!(err.contains(needle), "{needle:?} not in {err:?}");
    };
    bad_hrac(|s| s.k = 0, "k must");
    bad_hrac(|s| s.k = 1001, "k must");
    bad_hrac(|s| s.quantile = 0.0, "quantile");
    bad_hrac(|s| s.quantile = f64::NAN, "quantile");
    bad_hrac(|s| s.samples = 0, "samples");
    bad_hrac(|s| s.radius = Some(-1.0), "radius");
    let bad_snn = |f: fn(&mut SnnSettings), needle: &str| {
        let mut s = SnnSettings::ant();
        f(&mut s);
        let cfg = AntSnnConfig {
            seed: 1,
            total_steps: 1000,
            snn: s,
        };
        let err = cfg.validate().unwrap_err();
        assert!(err.contains(needle), "{needle:?} not in {err:?}");
        assert!(AntSnnTrainer::new(cfg).unwrap_err().contains(needle));
    };
    bad_snn(|s| s.decisions = 19, "decisions 19");
    bad_snn(|s| s.t_manager = 0, "t_manager");
    bad_snn(|s| s.num_envs = 0, "num_envs");
    bad_snn(|s| s.skill_steps = 0, "skill_steps");
    bad_snn(|s| s.cell_size = 0.0, "cell_size");
    bad_snn(|s| s.mi_coef = -1.0, "mi_coef");
    bad_snn(|s| s.proxy = f32::INFINITY, "proxy");
    bad_snn(|s| s.pretrain_steps = Some(1001), "pretrain_steps");
    bad_snn(|s| s.eval_seed_offset = u64::MAX, "eval_seed_offset");
    bad_snn(|s| s.manager_ppo.clip = -1.0, "manager_ppo.clip");
    // Through the run config, the messages carry the section's name.
    use hgr_trainer::config::{EnvName, RunConfig};
    for (text, needle) in [
        (
            "[env]\nname = \"ant\"\n[hrac]\nquantile = 2.0\n",
            "hrac.quantile",
        ),
        (
            "[env]\nname = \"ant\"\n[snn4hrl]\ndecisions = 10\n",
            "snn4hrl.decisions 10",
        ),
        (
            "algo = \"hrac\"\n[env]\nname = \"ant\"\n[hrac]\nk = 1001\n",
            "hrac.k",
        ),
    ] {
        let err = RunConfig::parse(text, false)
            .unwrap()
            .validate()
            .unwrap_err();
        assert!(err.contains(needle), "{needle:?} not in {err:?}");
    }
    let err = RunConfig::parse("[env]\nname = \"ant\"\n[snn4hrl]\nskils = 3\n", false).unwrap_err();
    assert!(err.contains("skils"), "{err}");
    // The defaults: k = T_Tea, the manager every T_Tea steps for 20 choices, 6 skills.
    let (h, s) = (HracSettings::ant(), SnnSettings::ant());
    assert_eq!((h.k, h.quantile), (50, 0.9));
    // A section's missing keys take the run's environment's defaults.
    let text = "[hrac]\nsamples = 3\n";
    let cfg = RunConfig::parse(text, false).unwrap();
    assert_eq!((cfg.hrac.k, cfg.hrac.samples), (5, 3));
    let cfg = RunConfig::parse_for(text, false, Some(EnvName::Ant)).unwrap();
    assert_eq!((cfg.hrac.k, cfg.hrac.samples), (50, 3));
    assert_eq!(RunConfig::defaults_for(EnvName::Ant).hrac, h);
    assert_eq!((s.t_manager, s.decisions), (50, 20));
    assert_eq!(hgr_trainer::nets::ant::SKILLS, 6);
    assert_eq!(s.manager_ppo.ent_coef, 0.01);
}
