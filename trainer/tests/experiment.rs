//! `trainer experiment`: rerunning skips finished runs and resumes stopped ones to the same
//! bits as runs that never stopped (HRAC and SNN4HRL checkpoints included), and a folder of
//! another run is refused.
use std::path::Path;

use hgr_trainer::config::{EnvName, RunConfig};
use hgr_trainer::experiment::{self, RunSpec, Settings, Status};
use hgr_trainer::run::RunDir;

fn settings() -> Settings {
    let mut base = RunConfig::default();
    base.hgr.num_envs = 8;
    base.hgr.eval_episodes = 10;
    base.snn4hrl.num_envs = 8;
    base.snn4hrl.eval_episodes = 10;
    base.hrac.samples = 32;
    Settings {
        seeds: 1,
        steps: Some(8_000),
        size: 7,
        jobs: 2,
        threads: 1,
        base,
        ant_base: RunConfig::defaults_for(EnvName::Ant),
    }
}

fn runs() -> Vec<RunSpec> {
    let runs = experiment::by_name("compare-task1")
        .unwrap()
        .runs(&settings())
        .unwrap();
    let picked: Vec<RunSpec> = runs
        .into_iter()
        .filter(|r| r.folder.starts_with("hrac") || r.folder.starts_with("snn4hrl"))
        .collect();
    assert_eq!(picked.len(), 2);
    picked
}

/// metrics.csv without the timing column.
fn metrics(dir: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(dir.join(RunDir::METRICS)).unwrap();
    let rows: Vec<Vec<String>> = text
        .lines()
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    let sps = rows[0].iter().position(|c| c == "charts/SPS").unwrap();
    rows.into_iter()
        .map(|mut r| {
            r.remove(sps);
            r
        })
        .collect()
}

#[test]
fn rerun_skips_finished_runs_and_resumes_stopped_ones_bit_for_bit() {
    let runs = runs();
    let a = tempfile::tempdir().unwrap();
    let s = experiment::execute(&runs, a.path(), 2, 1).unwrap();
    assert_eq!(s, [Status::Started, Status::Started]);
    // Each finished run has its deployed figure, evaluated in the trainer (no blob).
    let deployed: Vec<experiment::Deployed> = runs
        .iter()
        .map(|r| {
            let text = std::fs::read_to_string(a.path().join(&r.folder).join(experiment::DEPLOYED))
                .unwrap();
            serde_json::from_str(&text).unwrap()
        })
        .collect();
    for d in &deployed {
        assert_eq!((d.episodes, d.seed_offset), (1000, 1_000_000), "{d:?}");
        assert_eq!(d.how, "trainer, from the checkpoint");
        assert!((0.0..=1.0).contains(&d.score), "{d:?}");
    }
    // A stale figure (other episodes) is evaluated again on a rerun, to the same value.
    let stale = a.path().join(&runs[0].folder).join(experiment::DEPLOYED);
    std::fs::write(
        &stale,
        r#"{"episodes":5,"seed_offset":0,"score":7.0,"how":"x"}"#,
    )
    .unwrap();
    let s = experiment::execute(&runs, a.path(), 2, 1).unwrap();
    assert_eq!(s, [Status::Skipped, Status::Skipped]);
    let again: experiment::Deployed =
        serde_json::from_str(&std::fs::read_to_string(&stale).unwrap()).unwrap();
    assert_eq!(again, deployed[0]);

    // Stopped halfway (a run of half the steps leaves its checkpoint), then resumed.
    let b = tempfile::tempdir().unwrap();
    for r in &runs {
        let dir = RunDir::create(&b.path().join(&r.folder)).unwrap();
        dir.write_config(&r.config.to_json()).unwrap();
        let mut opts = hgr_trainer::launch::options(&r.config, false);
        opts.total_steps = r.config.total_steps / 2;
        hgr_trainer::launch::train(&r.config, &dir, None, &opts, |_| {}).unwrap();
    }
    let s = experiment::execute(&runs, b.path(), 1, 2).unwrap();
    assert_eq!(s, [Status::Resumed, Status::Resumed]);
    for r in &runs {
        let (da, db) = (a.path().join(&r.folder), b.path().join(&r.folder));
        assert_eq!(metrics(&da), metrics(&db), "{}", r.folder);
        assert_eq!(
            std::fs::read(da.join(RunDir::CHECKPOINT)).unwrap(),
            std::fs::read(db.join(RunDir::CHECKPOINT)).unwrap(),
            "{}",
            r.folder
        );
    }

    // The tables come out of the finished runs.
    let exp = experiment::Experiment {
        name: "t".into(),
        tables: experiment::by_name("compare-task1").unwrap().tables,
    };
    let mut table = exp.tables[0].clone();
    table.rows.retain(|r| r.key == "hrac" || r.key == "snn4hrl");
    let exp = experiment::Experiment {
        name: "t".into(),
        tables: vec![table],
    };
    let out = a
        .path()
        .parent()
        .unwrap()
        .join(format!("exp-out-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    let _ = std::fs::remove_dir_all(out.join("runs"));
    std::os::unix::fs::symlink(a.path(), out.join("runs")).unwrap();
    let md = experiment::report(&exp, &settings(), &out).unwrap();
    assert!(
        md.contains("| HRAC |") && md.contains("| SNN4HRL |"),
        "{md}"
    );
    // The deployed column holds each run's figure (one seed: ± 0).
    assert!(md.contains("Deployed success, 1000 unseen layouts"), "{md}");
    for (r, d) in runs.iter().zip(&deployed) {
        let label = if r.folder.starts_with("hrac") {
            "HRAC"
        } else {
            "SNN4HRL"
        };
        let line = md
            .lines()
            .find(|l| l.starts_with(&format!("| {label} |")))
            .unwrap();
        assert!(
            line.contains(&format!("| {:.3} ± 0.000 | 1 |", d.score)),
            "{line}"
        );
    }
    assert!(out.join("table4.svg").is_file() && out.join("table4.csv").is_file());
    std::fs::remove_dir_all(&out).unwrap();

    // A folder that holds another run is refused, not overwritten.
    let mut other = runs[0].clone();
    other.config.seed = 99;
    let e = experiment::execute(&[other], a.path(), 1, 1).unwrap_err();
    assert!(format!("{e:#}").contains("another config"), "{e:#}");
}

#[cfg(feature = "ant")]
#[test]
fn the_antgather_tables_run_hgr_on_the_ant_with_the_variants_switches() {
    use hgr_trainer::experiment::{Settings, by_name};
    let s = Settings {
        seeds: 2,
        steps: Some(100_000),
        size: 9,
        jobs: 1,
        threads: 1,
        base: RunConfig::default(),
        ant_base: RunConfig::defaults_for(EnvName::Ant),
    };
    let abl = by_name("ant-ablation").unwrap();
    let runs = abl.runs(&s).unwrap();
    assert_eq!(runs.len(), 6 * 2);
    for r in &runs {
        assert_eq!(r.config.env.name, EnvName::Ant, "{}", r.folder);
        assert!(r.folder.contains("-ant-seed"), "{}", r.folder);
        assert_eq!(r.config.hgr.pretrain_steps, Some(40_000));
    }
    let by = |f: &str| runs.iter().find(|r| r.folder == f).unwrap();
    let hsp = &by("hsp-ant-seed1").config.hgr;
    assert!(!hsp.game.relay && !hsp.game.auxiliary_penalty && hsp.pretrain && hsp.finetune);
    let nf = &by("hgr-no-finetune-ant-seed2").config.hgr;
    assert!(nf.game.relay && nf.game.auxiliary_penalty && !nf.finetune);
    let sweep = by_name("table10").unwrap().runs(&s).unwrap();
    let tm: Vec<(usize, usize)> = sweep
        .iter()
        .filter(|r| r.config.seed == 1)
        .map(|r| (r.config.hgr.game.t_monitor, r.config.hgr.game.t_student))
        .collect();
    assert_eq!(tm, [(30, 50), (50, 70), (70, 90), (90, 110)]);
    let cmp = by_name("ant-compare").unwrap();
    let keys: Vec<&str> = cmp.tables[0].rows.iter().map(|r| r.key.as_str()).collect();
    assert_eq!(keys, ["snn4hrl", "hsp", "hrac", "hgr"]);
    let labels: Vec<&str> = cmp.tables[0]
        .rows
        .iter()
        .map(|r| r.label.as_str())
        .collect();
    assert_eq!(labels, ["SNN4HRL", "HSP", "HRAC", "HGR"]);
    let runs = cmp.runs(&s).unwrap();
    assert_eq!(runs.len(), 4 * 2);
    let by = |f: &str| runs.iter().find(|r| r.folder == f).unwrap();
    let hrac = &by("hrac-ant-seed2").config;
    assert_eq!(hrac.algo, hgr_trainer::config::Algo::Hrac);
    assert_eq!(hrac.env.name, EnvName::Ant);
    // HRAC's pretraining is HSP's.
    assert!(!hrac.hgr.game.relay && !hrac.hgr.game.auxiliary_penalty && hrac.hgr.pretrain);
    let snn = &by("snn4hrl-ant-seed1").config;
    assert_eq!(snn.algo, hgr_trainer::config::Algo::Snn4hrl);
    assert_eq!(snn.env.name, EnvName::Ant);
}

#[test]
fn antgather_tables_read_episode_rewards() {
    use hgr_trainer::experiment::table::{Measure, RunCurve};
    let csv = "global_step,stage,charts/success_rate,charts/episode_reward,eval/episode_reward\n\
               10,0,0.5,0,0\n20,1,0.0,-2.5,-1\n30,1,0.0,1.5,0.5\n";
    let c = RunCurve::parse_measure(csv, &Measure::ANT).unwrap();
    assert_eq!(c.epochs, [(20.0, -2.5), (30.0, 1.5)]);
    assert_eq!(c.max_reward(), 1.5);
    // All-negative epochs keep their maximum (the ant dies in most early episodes).
    let csv = "global_step,stage,charts/episode_reward,eval/episode_reward\n\
               10,1,-9.5,-10\n20,1,-7.25,-8\n";
    let neg = RunCurve::parse_measure(csv, &Measure::ANT).unwrap();
    assert_eq!(neg.max_reward(), -7.25);
    assert_eq!(c.average_reward(), -0.5);
    assert_eq!(c.final_success, 0.5);
}

#[cfg(feature = "ant")]
#[test]
fn ant_compare_reruns_resume_hrac_and_snn4hrl_bit_for_bit_and_table11_has_four_rows() {
    use hgr_trainer::config::Algo;
    let mut ant_base = RunConfig::defaults_for(EnvName::Ant);
    ant_base.hgr.num_envs = 2;
    ant_base.hgr.eval_episodes = 1;
    ant_base.hrac.samples = 4;
    ant_base.snn4hrl.num_envs = 2;
    ant_base.snn4hrl.skill_steps = 50;
    ant_base.snn4hrl.eval_episodes = 1;
    let s = Settings {
        seeds: 1,
        steps: Some(6_000),
        size: 9,
        jobs: 1,
        threads: 1,
        base: RunConfig::default(),
        ant_base,
    };
    let exp = experiment::by_name("table11").unwrap();
    let all = exp.runs(&s).unwrap();
    assert_eq!(all.len(), 4);
    let runs: Vec<RunSpec> = all
        .into_iter()
        .filter(|r| matches!(r.config.algo, Algo::Hrac | Algo::Snn4hrl))
        .collect();
    assert_eq!(runs.len(), 2);
    let a = tempfile::tempdir().unwrap();
    let st = experiment::execute(&runs, a.path(), 2, 1).unwrap();
    assert_eq!(st, [Status::Started, Status::Started]);
    // Stopped halfway (HRAC in fine-tuning with its radius, SNN4HRL on its manager), then
    // resumed on another thread count.
    let b = tempfile::tempdir().unwrap();
    for r in &runs {
        let dir = RunDir::create(&b.path().join(&r.folder)).unwrap();
        dir.write_config(&r.config.to_json()).unwrap();
        let mut opts = hgr_trainer::launch::options(&r.config, false);
        opts.total_steps = r.config.total_steps / 2;
        hgr_trainer::launch::train(&r.config, &dir, None, &opts, |_| {}).unwrap();
    }
    let st = experiment::execute(&runs, b.path(), 1, 2).unwrap();
    assert_eq!(st, [Status::Resumed, Status::Resumed]);
    for r in &runs {
        let (da, db) = (a.path().join(&r.folder), b.path().join(&r.folder));
        assert_eq!(metrics(&da), metrics(&db), "{}", r.folder);
        assert_eq!(
            std::fs::read(da.join(RunDir::CHECKPOINT)).unwrap(),
            std::fs::read(db.join(RunDir::CHECKPOINT)).unwrap(),
            "{}",
            r.folder
        );
        // No blob: the runtime has neither the projection nor the manager.
        assert!(!da.join(RunDir::BLOB).exists(), "{}", r.folder);
        let header = metrics(&da)[0].clone();
        let has = |c: &str| header.iter().any(|h| h == c);
        assert!(has("eval/episode_reward") && has("charts/episode_reward"));
        assert!(has(if r.config.algo == Algo::Hrac {
            "hrac/radius"
        } else {
            "skills/mi_bonus"
        }));
    }
    // The table reads the rows it has runs for.
    let mut table = exp.tables[0].clone();
    table.rows.retain(|r| r.key == "hrac" || r.key == "snn4hrl");
    let part = experiment::Experiment {
        name: "t".into(),
        tables: vec![table],
    };
    let out = tempfile::tempdir().unwrap();
    std::os::unix::fs::symlink(a.path(), out.path().join("runs")).unwrap();
    let md = experiment::report(&part, &s, out.path()).unwrap();
    assert!(
        md.contains("| HRAC |") && md.contains("| SNN4HRL |"),
        "{md}"
    );
}

/// An HGR run's deployed figure is its agent.blob in the runtime with the deployed decoding
/// on the 1000 layouts from seed 10⁶: the runtime's own evaluation of the blob, called here
/// directly, gives the same success rate.
#[test]
fn a_finished_hgr_run_is_deployed_on_1000_unseen_layouts_through_the_runtime() {
    let runs = experiment::by_name("compare-task1")
        .unwrap()
        .runs(&settings())
        .unwrap();
    let hgr: Vec<RunSpec> = runs
        .into_iter()
        .filter(|r| r.folder.starts_with("hgr-"))
        .collect();
    assert_eq!(hgr.len(), 1);
    let a = tempfile::tempdir().unwrap();
    experiment::execute(&hgr, a.path(), 1, 2).unwrap();
    let dir = a.path().join(&hgr[0].folder);
    let d: experiment::Deployed =
        serde_json::from_str(&std::fs::read_to_string(dir.join(experiment::DEPLOYED)).unwrap())
            .unwrap();
    assert_eq!((d.episodes, d.seed_offset), (1000, 1_000_000));
    assert_eq!(d.how, "agent.blob in hgr-runtime");
    let blob = std::fs::read(dir.join(RunDir::BLOB)).unwrap();
    // The runtime's agent at the trainer's input capacity (the blob of a 7×7 run fits it).
    let mut agent = hgr_runtime::Agent::<{ hgr_trainer::nets::maze::OBS_CAP }, 64, 8, 6>::boxed();
    agent.load(&blob).unwrap();
    let want = hgr_runtime::maze::evaluate(
        &*agent,
        None,
        hgr_runtime::maze::Decoding::Effective,
        1_000_000..1_001_000,
    )
    .unwrap();
    assert_eq!(want.episodes, 1000);
    assert_eq!(d.score, want.success_rate());
}
