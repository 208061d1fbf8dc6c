//! Exact backward passes for the core's networks.
//!
//! Each network's gradient is stored in a value of the network's own type (every field a
//! [`Linear`] of the same shape), so the optimiser walks parameters and gradients in the
//! same order through [`Tensors`]. The backward passes read the activations the core's
//! forward pass wrote (`*Acts`), so what is differentiated is exactly what is deployed.
//!
//! The derivative of the core's `tanh` is taken as `1 − y²`; the core's rational `tanh` is
//! within 5e-7 of the true function, so this is exact to f32 rounding (the finite-difference
//! tests check it).
use hgr_core::nn::Linear;
use hgr_core::policy::{
    Monitor, MonitorActs, Obs, Phi, PhiActs, Student, StudentActs, Teacher, TeacherActs,
};

/// A parameter set seen as a fixed-order list of flat tensors.
pub trait Tensors {
    /// The tensors, in a fixed order.
    fn tensors(&self) -> Vec<&[f32]>;
    /// The tensors, mutably, in the same order.
    fn tensors_mut(&mut self) -> Vec<&mut [f32]>;

    /// Sets every parameter to zero.
    fn zero(&mut self) {
        for t in self.tensors_mut() {
            t.fill(0.0);
        }
    }

    /// `self += other`, tensor by tensor, element by element.
    fn add_assign(&mut self, other: &Self) {
        for (a, b) in self.tensors_mut().into_iter().zip(other.tensors()) {
            for (x, y) in a.iter_mut().zip(b) {
                *x += *y;
            }
        }
    }

    /// Number of parameters.
    fn n_params(&self) -> usize {
        self.tensors().iter().map(|t| t.len()).sum()
    }

    /// Whether every parameter is finite.
    fn all_finite(&self) -> bool {
        self.tensors()
            .iter()
            .all(|t| t.iter().all(|v| v.is_finite()))
    }
}

impl<const OBS: usize, const H: usize, const K: usize> Tensors for Phi<OBS, H, K> {
    fn tensors(&self) -> Vec<&[f32]> {
        vec![self.l1.as_slice(), self.l2.as_slice()]
    }
    fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        vec![self.l1.as_mut_slice(), self.l2.as_mut_slice()]
    }
}

impl<const OBS: usize, const H: usize, const K: usize, const A: usize> Tensors
    for Student<OBS, H, K, A>
{
    fn tensors(&self) -> Vec<&[f32]> {
        vec![
            self.w1.as_slice(),
            self.w2.as_slice(),
            self.wg.as_slice(),
            self.pi.as_slice(),
            self.v.as_slice(),
        ]
    }
    fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        vec![
            self.w1.as_mut_slice(),
            self.w2.as_mut_slice(),
            self.wg.as_mut_slice(),
            self.pi.as_mut_slice(),
            self.v.as_mut_slice(),
        ]
    }
}

impl<const IN: usize, const H: usize, const A: usize> Tensors for Monitor<IN, H, A> {
    fn tensors(&self) -> Vec<&[f32]> {
        vec![
            self.l1.as_slice(),
            self.l2.as_slice(),
            self.pi.as_slice(),
            self.v.as_slice(),
        ]
    }
    fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        vec![
            self.l1.as_mut_slice(),
            self.l2.as_mut_slice(),
            self.pi.as_mut_slice(),
            self.v.as_mut_slice(),
        ]
    }
}

impl<const OBS: usize, const H: usize, const K: usize> Tensors for Teacher<OBS, H, K> {
    fn tensors(&self) -> Vec<&[f32]> {
        vec![
            self.l1.as_slice(),
            self.l2.as_slice(),
            self.mean.as_slice(),
            self.v.as_slice(),
            &self.log_std,
        ]
    }
    fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        vec![
            self.l1.as_mut_slice(),
            self.l2.as_mut_slice(),
            self.mean.as_mut_slice(),
            self.v.as_mut_slice(),
            &mut self.log_std,
        ]
    }
}

/// Slice kernels of the backward passes (column-major weights, like the core's).
pub mod kernels {
    /// `G += dy xᵀ` for a column-major `G` with `dy.len()` rows and `x.len()` columns.
    #[inline(always)]
    pub fn outer_add(g: &mut [f32], dy: &[f32], x: &[f32]) {
        let rows = dy.len();
        if rows == 0 {
            return;
        }
        for (column, &xj) in g.chunks_exact_mut(rows).zip(x) {
            if xj != 0.0 {
                for (gij, &d) in column.iter_mut().zip(dy) {
                    *gij += d * xj;
                }
            }
        }
    }

    /// `G += dy xᵀ` for a binary `x` given by its active indices: `dy` added to each
    /// active column. Indices past the matrix are ignored (the forward pass rejected them).
    #[inline(always)]
    pub fn sparse_outer_add(g: &mut [f32], dy: &[f32], active: &[u16]) {
        let rows = dy.len();
        for &j in active {
            let start = usize::from(j) * rows;
            if let Some(column) = g.get_mut(start..start + rows) {
                for (gij, &d) in column.iter_mut().zip(dy) {
                    *gij += d;
                }
            }
        }
    }

    /// `out = Wᵀ dy`: one dot product per column of `W`, with eight partial sums combined
    /// in a fixed order (so it vectorises and still gives the same bits everywhere).
    #[inline(always)]
    pub fn matvec_t(w: &[f32], dy: &[f32], out: &mut [f32]) {
        let rows = dy.len();
        if rows == 0 {
            out.fill(0.0);
            return;
        }
        for (o, column) in out.iter_mut().zip(w.chunks_exact(rows)) {
            *o = dot(column, dy);
        }
    }

    /// `out += Wᵀ dy`.
    #[inline(always)]
    pub fn matvec_t_add(w: &[f32], dy: &[f32], out: &mut [f32]) {
        let rows = dy.len();
        if rows == 0 {
            return;
        }
        for (o, column) in out.iter_mut().zip(w.chunks_exact(rows)) {
            *o += dot(column, dy);
        }
    }

    /// The core's dot product (eight interleaved partial sums, a fixed final order).
    pub use hgr_core::nn::kernels::dot;

    /// `dx = dy ⊙ (1 − y²)`: back through `y = tanh(x)`, in place on `dy`.
    #[inline(always)]
    pub fn tanh_backward(y: &[f32], dy: &mut [f32]) {
        for (d, &v) in dy.iter_mut().zip(y) {
            *d *= 1.0 - v * v;
        }
    }

    /// Back through `y = relu(x)` in place on `dy`: zero where `y` is zero.
    #[inline(always)]
    pub fn relu_backward(y: &[f32], dy: &mut [f32]) {
        for (d, &v) in dy.iter_mut().zip(y) {
            if v <= 0.0 {
                *d = 0.0;
            }
        }
    }
}

/// `grad += d(out)/d(W) · d_out` for a first layer `out = W x` on either input form.
#[inline(always)]
fn first_layer_backward<const IN: usize, const OUT: usize>(
    grad: &mut Linear<IN, OUT>,
    obs: Obs<'_>,
    d_out: &[f32],
) {
    match obs {
        Obs::Dense(x) => kernels::outer_add(grad.as_mut_slice(), d_out, x),
        Obs::Sparse(active) => kernels::sparse_outer_add(grad.as_mut_slice(), d_out, active),
    }
}

/// Back through the policy and value heads over a hidden layer `h`: accumulates the head
/// gradients and returns `dL/dh` in `dh`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn heads_backward<const H: usize, const A: usize>(
    pi: &Linear<H, A>,
    v: &Linear<H, 1>,
    h: &[f32; H],
    d_logits: &[f32; A],
    d_value: f32,
    grad_pi: &mut Linear<H, A>,
    grad_v: &mut Linear<H, 1>,
    dh: &mut [f32; H],
) {
    kernels::outer_add(grad_pi.as_mut_slice(), d_logits, h);
    kernels::outer_add(grad_v.as_mut_slice(), &[d_value], h);
    kernels::matvec_t(pi.as_slice(), d_logits, dh);
    for (d, &w) in dh.iter_mut().zip(v.as_slice()) {
        *d += w * d_value;
    }
}

/// Accumulates into `grad` the gradient of a loss with `dL/dlogits = d_logits` and
/// `dL/dvalue = d_value` for one monitor pass (`acts` from the forward pass on `obs`,
/// `time`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn monitor_backward<const IN: usize, const H: usize, const A: usize>(
    net: &Monitor<IN, H, A>,
    obs: Obs<'_>,
    time: f32,
    acts: &MonitorActs<H, A>,
    d_logits: &[f32; A],
    d_value: f32,
    grad: &mut Monitor<IN, H, A>,
) {
    let mut dh2 = [0.0f32; H];
    heads_backward(
        &net.pi,
        &net.v,
        &acts.h2,
        d_logits,
        d_value,
        &mut grad.pi,
        &mut grad.v,
        &mut dh2,
    );
    kernels::tanh_backward(&acts.h2, &mut dh2);
    kernels::outer_add(grad.l2.as_mut_slice(), &dh2, &acts.h1);
    let mut dh1 = [0.0f32; H];
    kernels::matvec_t(net.l2.as_slice(), &dh2, &mut dh1);
    kernels::tanh_backward(&acts.h1, &mut dh1);
    let n_obs = IN.saturating_sub(1);
    let (obs_cols, time_col) = grad.l1.as_mut_slice().split_at_mut(n_obs * H);
    match obs {
        Obs::Dense(x) => kernels::outer_add(obs_cols, &dh1, x),
        Obs::Sparse(active) => kernels::sparse_outer_add(obs_cols, &dh1, active),
    }
    kernels::outer_add(time_col, &dh1, &[time]);
}

/// Accumulates the student's gradient for one pass and returns `dL/dg` (for φ).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn student_backward<const OBS: usize, const H: usize, const K: usize, const A: usize>(
    net: &Student<OBS, H, K, A>,
    obs: Obs<'_>,
    g: &[f32; K],
    acts: &StudentActs<H, A>,
    d_logits: &[f32; A],
    d_value: f32,
    grad: &mut Student<OBS, H, K, A>,
) -> [f32; K] {
    let mut dh2 = [0.0f32; H];
    heads_backward(
        &net.pi,
        &net.v,
        &acts.h2,
        d_logits,
        d_value,
        &mut grad.pi,
        &mut grad.v,
        &mut dh2,
    );
    kernels::tanh_backward(&acts.h2, &mut dh2);
    kernels::outer_add(grad.w2.as_mut_slice(), &dh2, &acts.h1);
    kernels::outer_add(grad.wg.as_mut_slice(), &dh2, g);
    let mut dg = [0.0f32; K];
    kernels::matvec_t(net.wg.as_slice(), &dh2, &mut dg);
    let mut dh1 = [0.0f32; H];
    kernels::matvec_t(net.w2.as_slice(), &dh2, &mut dh1);
    kernels::tanh_backward(&acts.h1, &mut dh1);
    first_layer_backward(&mut grad.w1, obs, &dh1);
    dg
}

/// Accumulates φ's gradient for one pass with `dL/dcode = d_code`.
#[inline(always)]
pub fn phi_backward<const OBS: usize, const H: usize, const K: usize>(
    net: &Phi<OBS, H, K>,
    obs: Obs<'_>,
    acts: &PhiActs<H, K>,
    d_code: &[f32; K],
    grad: &mut Phi<OBS, H, K>,
) {
    kernels::outer_add(grad.l2.as_mut_slice(), d_code, &acts.hidden);
    let mut dh = [0.0f32; H];
    kernels::matvec_t(net.l2.as_slice(), d_code, &mut dh);
    kernels::tanh_backward(&acts.hidden, &mut dh);
    first_layer_backward(&mut grad.l1, obs, &dh);
}

/// Accumulates the teacher's gradient for `dL/dmean`, `dL/dlog_std` and `dL/dvalue`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn teacher_backward<const OBS: usize, const H: usize, const K: usize>(
    net: &Teacher<OBS, H, K>,
    obs: Obs<'_>,
    acts: &TeacherActs<H, K>,
    d_mean: &[f32; K],
    d_log_std: &[f32; K],
    d_value: f32,
    grad: &mut Teacher<OBS, H, K>,
) {
    let mut dh2 = [0.0f32; H];
    heads_backward(
        &net.mean,
        &net.v,
        &acts.h2,
        d_mean,
        d_value,
        &mut grad.mean,
        &mut grad.v,
        &mut dh2,
    );
    for (g, d) in grad.log_std.iter_mut().zip(d_log_std) {
        *g += d;
    }
    kernels::relu_backward(&acts.h2, &mut dh2);
    kernels::outer_add(grad.l2.as_mut_slice(), &dh2, &acts.h1);
    let mut dh1 = [0.0f32; H];
    kernels::matvec_t(net.l2.as_slice(), &dh2, &mut dh1);
    kernels::relu_backward(&acts.h1, &mut dh1);
    first_layer_backward(&mut grad.l1, obs, &dh1);
}
