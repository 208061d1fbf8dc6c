//! The PPO update: errors on non-finite losses without touching the weights.
use hgr_core::rng::Pcg32;
use hgr_trainer::loss::Target;
use hgr_trainer::maze_nets::{self, MonitorInput, SparseObs, same_bits};
use hgr_trainer::ppo::{self, PpoConfig, TrainError};

fn batch(n: usize) -> (Vec<MonitorInput>, Vec<Target>) {
    let inputs = (0..n)
        .map(|i| MonitorInput {
            obs: SparseObs::new(&[(i % 50) as u16, 100 + (i % 7) as u16]).unwrap(),
            time: (i % 10) as f32 / 10.0,
            action: (i % 6) as u8,
        })
        .collect();
    let targets = (0..n)
        .map(|i| Target {
            logp_old: -1.79,
            advantage: (i % 5) as f32 - 2.0,
            ret: 0.5,
            w_ppo: 1.0,
            w_bc: 0.0,
        })
        .collect();
    (inputs, targets)
}

#[test]
fn nan_advantage_refuses_the_batch_naming_update_and_quantity() {
    let mut rng = Pcg32::new(1, 1);
    let mut net = maze_nets::new_monitor(&mut rng);
    let before = net.clone();
    let cfg = PpoConfig::default();
    let mut opt = cfg.optimizer(&*net);
    let (inputs, mut targets) = batch(512);
    targets[300].advantage = f32::NAN;
    let err = ppo::update(&mut *net, &mut opt, &inputs, &targets, &cfg, &mut rng, 17).unwrap_err();
    assert_eq!(
        err,
        TrainError::NonFinite {
            update: 17,
            quantity: "advantages"
        }
    );
    assert!(err.to_string().contains("update 17"));
    assert!(same_bits(&*net, &before), "weights must be untouched");
}

#[test]
fn infinite_return_is_named() {
    let mut rng = Pcg32::new(2, 1);
    let mut net = maze_nets::new_monitor(&mut rng);
    let cfg = PpoConfig::default();
    let mut opt = cfg.optimizer(&*net);
    let (inputs, mut targets) = batch(256);
    targets[3].ret = f32::INFINITY;
    let err = ppo::update(&mut *net, &mut opt, &inputs, &targets, &cfg, &mut rng, 0).unwrap_err();
    assert_eq!(
        err,
        TrainError::NonFinite {
            update: 0,
            quantity: "returns"
        }
    );
}

#[test]
fn nan_weight_stops_at_the_loss_before_any_step() {
    let mut rng = Pcg32::new(4, 1);
    let mut net = maze_nets::new_monitor(&mut rng);
    net.v.as_mut_slice()[5] = f32::NAN;
    let before = net.clone();
    let cfg = PpoConfig::default();
    let mut opt = cfg.optimizer(&*net);
    let (inputs, targets) = batch(256);
    let err = ppo::update(&mut *net, &mut opt, &inputs, &targets, &cfg, &mut rng, 3).unwrap_err();
    assert_eq!(
        err,
        TrainError::NonFinite {
            update: 3,
            quantity: "losses/value"
        }
    );
    let bits = |n: &maze_nets::MazeMonitor| {
        hgr_trainer::grad::Tensors::tensors(n)
            .iter()
            .flat_map(|t| t.iter().map(|v| v.to_bits()))
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&net), bits(&before));
}

#[test]
fn an_update_changes_the_weights_and_reduces_the_loss() {
    let mut rng = Pcg32::new(3, 1);
    let mut net = maze_nets::new_monitor(&mut rng);
    let cfg = PpoConfig::default();
    let mut opt = cfg.optimizer(&*net);
    let (inputs, targets) = batch(1024);
    let first = ppo::update(&mut *net, &mut opt, &inputs, &targets, &cfg, &mut rng, 0).unwrap();
    let mut last = first;
    for u in 1..10 {
        last = ppo::update(&mut *net, &mut opt, &inputs, &targets, &cfg, &mut rng, u).unwrap();
    }
    assert!(
        last.value < first.value,
        "{} !< {}",
        last.value,
        first.value
    );
}

#[test]
fn config_validation_names_the_field() {
    let cfg = PpoConfig {
        gamma: 1.5,
        ..PpoConfig::default()
    };
    assert!(cfg.validate().unwrap_err().contains("gamma"));
    let cfg = PpoConfig {
        epochs: 0,
        ..PpoConfig::default()
    };
    assert!(cfg.validate().unwrap_err().contains("epochs"));
}
