//! The PPO update: errors on non-finite losses without touching the weights.
use hgr_core::rng::Pcg32;
use hgr_trainer::engine::grad::{ChunkScratch, Tensors};
use hgr_trainer::engine::loss::{LossCoefs, LossStats, Target};
use hgr_trainer::engine::ppo::{self, PpoConfig, PpoModel, TrainError};
use hgr_trainer::nets::maze::{self as maze_nets, MonitorInput, SparseObs, same_bits};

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
        hgr_trainer::engine::grad::Tensors::tensors(n)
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

/// The monitor with its batched chunk passes, but reporting no written columns, so that the
/// PPO update reduces and steps every element: the reference of the live-column passes.
struct Untracked(Box<maze_nets::MazeMonitor>);

impl Tensors for Untracked {
    fn tensors(&self) -> Vec<&[f32]> {
        self.0.tensors()
    }
    fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        self.0.tensors_mut()
    }
}

impl PpoModel for Untracked {
    type Input = MonitorInput;

    fn zeroed(&self) -> Box<Self> {
        Box::new(Untracked(self.0.zeroed()))
    }

    fn sample_grad(
        &self,
        input: &MonitorInput,
        target: &Target,
        coefs: &LossCoefs,
        scale: f32,
        grad: &mut Self,
        stats: &mut LossStats,
    ) -> Result<(), hgr_core::Error> {
        self.0
            .sample_grad(input, target, coefs, scale, &mut grad.0, stats)
    }

    fn chunk_grad(
        &self,
        inputs: &[MonitorInput],
        idx: &[u32],
        targets: &[Target],
        coefs: &LossCoefs,
        scale: f32,
        grad: &mut Self,
        scratch: &mut ChunkScratch,
        stats: &mut LossStats,
    ) -> Result<(), hgr_core::Error> {
        let r = self.0.chunk_grad(
            inputs,
            idx,
            targets,
            coefs,
            scale,
            &mut grad.0,
            scratch,
            stats,
        );
        scratch.track(None, None);
        r
    }
}

/// A batch whose observations use only the input columns below `cols` (as a small map uses
/// the first columns of the capacity), with a varied action, time and advantage.
fn narrow_batch(n: usize, cols: u16, rng: &mut Pcg32) -> (Vec<MonitorInput>, Vec<Target>) {
    let inputs = (0..n)
        .map(|_| {
            let mut active: Vec<u16> = (0..12).map(|_| rng.below(u32::from(cols)) as u16).collect();
            active.sort_unstable();
            active.dedup();
            MonitorInput {
                obs: SparseObs::new(&active).unwrap(),
                time: rng.next_f32(),
                action: rng.below(6) as u8,
            }
        })
        .collect();
    let targets = (0..n)
        .map(|_| Target {
            logp_old: -1.79,
            advantage: rng.next_f32() * 2.0 - 1.0,
            ret: rng.next_f32(),
            w_ppo: 1.0,
            w_bc: 0.0,
        })
        .collect();
    (inputs, targets)
}

/// The reduction and RMSProp over the live first-layer columns only (those some chunk wrote
/// or whose running mean is nonzero) give the weights, optimiser state and statistics of the
/// passes over every element, bit for bit: while the live set grows from batch to batch, and
/// after the optimiser state is restored (its live columns derived again from the means).
#[test]
fn live_column_passes_match_the_passes_over_every_element() {
    let mut rng = Pcg32::new(11, 3);
    let net = maze_nets::new_monitor(&mut rng);
    let mut tracked = net.clone();
    let mut dense = Untracked(net);
    // A short last minibatch, and fewer chunks in it than buffers.
    let cfg = PpoConfig {
        epochs: 2,
        ..PpoConfig::default()
    };
    let mut opt_t = cfg.optimizer(&*tracked);
    let mut opt_d = cfg.optimizer(&dense);
    let (mut rng_t, mut rng_d) = (Pcg32::new(5, 5), Pcg32::new(5, 5));
    let mut data = Pcg32::new(9, 9);
    // 4097 samples: minibatches of 1025 in four chunks, the last (1022) in two.
    for (u, (n, cols)) in [
        (1000usize, 60u16),
        (700, 200),
        (1100, 200),
        (900, 567),
        (4097, 567),
    ]
    .into_iter()
    .enumerate()
    {
        if u == 2 {
            // Resume: a fresh optimiser with the saved means.
            let mut restored = cfg.optimizer(&*tracked);
            restored.set_state(opt_t.state().to_vec()).unwrap();
            opt_t = restored;
        }
        let (inputs, targets) = narrow_batch(n, cols, &mut data);
        let st = ppo::update(
            &mut *tracked,
            &mut opt_t,
            &inputs,
            &targets,
            &cfg,
            &mut rng_t,
            u as u64,
        )
        .unwrap();
        let sd = ppo::update(
            &mut dense, &mut opt_d, &inputs, &targets, &cfg, &mut rng_d, u as u64,
        )
        .unwrap();
        assert_eq!(st, sd, "update {u}: statistics");
        assert!(same_bits(&*tracked, &*dense.0), "update {u}: weights");
        let bits = |o: &hgr_trainer::engine::optim::RmsProp| -> Vec<Vec<u32>> {
            o.state()
                .iter()
                .map(|v| v.iter().map(|x| x.to_bits()).collect())
                .collect()
        };
        assert_eq!(bits(&opt_t), bits(&opt_d), "update {u}: optimiser state");
    }
    // The columns no sample ever activated are untouched: no gradient, no running mean.
    let h = maze_nets::HIDDEN;
    let dead = &opt_t.state()[0][567 * h..maze_nets::OBS_CAP * h];
    assert!(dead.iter().all(|&v| v.to_bits() == 0));
}

/// `loss::categorical` on the ant's 8 × 5 heads, compiled into `simd::widest` (the closure
/// must be `#[inline(always)]`, as the PPO update's is: a closure that is not inlined is
/// compiled without the vector features, and the comparison would prove nothing).
#[cfg(feature = "ant")]
fn ant_categorical(logits: &[[f32; 40]], actions: &[[u8; 8]]) -> Vec<u32> {
    use hgr_trainer::nets::ant::action_layout;
    let coefs = PpoConfig::default().coefs();
    let t = Target {
        logp_old: -8.0,
        advantage: 0.7,
        ret: 0.3,
        w_ppo: 1.0,
        w_bc: 0.0,
    };
    let mut out = Vec::new();
    for (l, a) in logits.iter().zip(actions) {
        let mut d = [0.0f32; 40];
        let mut stats = LossStats::default();
        let v = hgr_trainer::engine::simd::widest(
            #[inline(always)]
            || {
                hgr_trainer::engine::loss::categorical(
                    l,
                    action_layout(),
                    a,
                    0.1,
                    &t,
                    &coefs,
                    1.0 / 150.0,
                    &mut d,
                    &mut stats,
                )
            },
        );
        out.extend(d.iter().map(|x| x.to_bits()));
        out.extend([v.to_bits(), (stats.entropy as f32).to_bits()]);
    }
    out
}

#[cfg(feature = "ant")]
#[test]
fn categorical_on_the_ant_heads_gives_the_baseline_bits() {
    // The AVX-512 build of `fold(NEG_INFINITY, f32::max)` over a 5-value head once left
    // out the head's last value: the softmax was shifted by the wrong maximum, which moved
    // the gradient by an ulp or two, and turned it into NaN when the last logit was large.
    let mut rng = Pcg32::new(3, 5);
    let mut logits: Vec<[f32; 40]> = (0..2000)
        .map(|_| core::array::from_fn(|_| (rng.next_f32() - 0.5) * 0.2))
        .collect();
    let mut last_largest = [0.0f32; 40];
    for head in last_largest.chunks_exact_mut(5) {
        head[4] = 100.0;
    }
    logits.push(last_largest);
    let actions: Vec<[u8; 8]> = logits
        .iter()
        .map(|_| core::array::from_fn(|_| (rng.next_u32() % 5) as u8))
        .collect();
    let widest = ant_categorical(&logits, &actions);
    let baseline =
        hgr_trainer::engine::simd::baseline_pool(1).install(|| ant_categorical(&logits, &actions));
    let differing = widest.iter().zip(&baseline).filter(|(a, b)| a != b).count();
    assert_eq!(
        differing,
        0,
        "{differing} of {} values differ",
        widest.len()
    );
    assert!(widest.iter().all(|&b| f32::from_bits(b).is_finite()));
}

/// A minibatch's chunks: an even number of equal ones (the last may be shorter) of at most
/// `CHUNK` samples, as few as that allows, and never more than the update's buffers.
#[test]
fn chunks_are_few_even_and_equal() {
    for (n, len) in [
        (1, 1),
        (2, 1),
        (3, 2),
        (559, 280),
        (1024, 512),
        (1025, 257),
        (1052, 263),
    ] {
        assert_eq!(ppo::chunk_len(n), len, "{n} samples");
    }
    for n in 1..5000usize {
        let len = ppo::chunk_len(n);
        let chunks = n.div_ceil(len);
        assert!(len <= ppo::CHUNK, "{n}: chunks of {len}");
        assert!(
            chunks <= 2 * n.div_ceil(2 * ppo::CHUNK),
            "{n}: {chunks} chunks"
        );
        assert!(n < 2 || chunks % 2 == 0, "{n}: {chunks} chunks");
        assert!(len * (chunks - 1) < n, "{n}: an empty chunk");
    }
}
