//! GAE against its definition as a plain double loop: `Â_t = Σ_k (γλ)^k δ_{t+k}`, cut at
//! the end of an episode.
use hgr_core::rng::Pcg32;
use hgr_trainer::engine::ppo::gae;

fn reference(
    rewards: &[f32],
    values: &[f32],
    done: &[bool],
    bootstrap: f32,
    gamma: f64,
    lambda: f64,
) -> Vec<f64> {
    let n = rewards.len();
    let value_after = |t: usize| -> f64 {
        if done[t] {
            0.0
        } else if t + 1 < n {
            f64::from(values[t + 1])
        } else {
            f64::from(bootstrap)
        }
    };
    (0..n)
        .map(|t| {
            let mut adv = 0.0;
            let mut factor = 1.0;
            for k in t..n {
                let delta = f64::from(rewards[k]) + gamma * value_after(k) - f64::from(values[k]);
                adv += factor * delta;
                if done[k] {
                    break;
                }
                factor *= gamma * lambda;
            }
            adv
        })
        .collect()
}

#[test]
fn gae_matches_the_plain_double_loop() {
    let mut rng = Pcg32::new(5, 5);
    for case in 0..200 {
        let n = 1 + (case % 40);
        let rewards: Vec<f32> = (0..n).map(|_| (rng.below(3) as f32) - 1.0).collect();
        let values: Vec<f32> = (0..n).map(|_| rng.next_f32() * 2.0 - 1.0).collect();
        let done: Vec<bool> = (0..n).map(|_| rng.below(5) == 0).collect();
        let bootstrap = rng.next_f32();
        let (gamma, lambda) = (0.99f32, 0.95f32);
        let mut adv = vec![0.0; n];
        let mut ret = vec![0.0; n];
        gae(
            &rewards, &values, &done, bootstrap, gamma, lambda, &mut adv, &mut ret,
        );
        let want = reference(
            &rewards,
            &values,
            &done,
            bootstrap,
            f64::from(gamma),
            f64::from(lambda),
        );
        for t in 0..n {
            assert!(
                (f64::from(adv[t]) - want[t]).abs() < 1e-4,
                "case {case} t {t}: {} vs {}",
                adv[t],
                want[t]
            );
            assert_eq!(ret[t], adv[t] + values[t]);
        }
    }
}
