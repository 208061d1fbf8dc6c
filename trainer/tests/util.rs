//! Shared helpers for the trainer's tests.
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};

use hgr_core::rng::Pcg32;
use hgr_trainer::engine::grad::Tensors;

/// Runs the `trainer` binary with `args` in `cwd`, stdin closed, and waits for it.
pub(crate) fn trainer(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_trainer"))
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .output()
        .expect("run the trainer binary")
}

/// Starts the `trainer` binary with `args` in `cwd` (stdout discarded, stderr piped).
pub(crate) fn spawn_trainer(cwd: &Path, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_trainer"))
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the trainer binary")
}

/// A finished process's stderr as text.
pub(crate) fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Fills every parameter with uniform values in `[-scale, scale)`.
pub(crate) fn randomise<T: Tensors>(net: &mut T, rng: &mut Pcg32, scale: f32) {
    for t in net.tensors_mut() {
        for v in t {
            *v = (rng.next_f32() * 2.0 - 1.0) * scale;
        }
    }
}

/// Central finite differences of `loss` with respect to every parameter of `net`, compared
/// with `analytic` (same shape): `|a − fd| ≤ 2e-3 + 2e-2·|fd|` for all parameters.
pub(crate) fn check_all<T: Tensors + Clone>(net: &T, analytic: &T, loss: impl Fn(&T) -> f64) {
    let eps = 2e-3f32;
    let analytic: Vec<Vec<f32>> = analytic.tensors().iter().map(|t| t.to_vec()).collect();
    let mut probe = net.clone();
    let mut checked = 0;
    for (ti, tensor) in analytic.iter().enumerate() {
        for (k, &a) in tensor.iter().enumerate() {
            let orig = probe.tensors()[ti][k];
            probe.tensors_mut()[ti][k] = orig + eps;
            let up = loss(&probe);
            probe.tensors_mut()[ti][k] = orig - eps;
            let down = loss(&probe);
            probe.tensors_mut()[ti][k] = orig;
            let fd = (up - down) / (2.0 * f64::from(eps));
            let a = f64::from(a);
            assert!(
                (a - fd).abs() <= 2e-3 + 2e-2 * fd.abs(),
                "tensor {ti} element {k}: analytic {a} vs finite difference {fd}"
            );
            checked += 1;
        }
    }
    assert!(checked > 0);
}
