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
    EncoderForm, Monitor, MonitorActs, Obs, Phi, PhiActs, Student, StudentActs, Teacher,
    TeacherActs,
};

/// A network's tensors as owned vectors, in [`Tensors`] order (for checkpoints).
pub fn tensors_of<T: Tensors + ?Sized>(net: &T) -> Vec<Vec<f32>> {
    net.tensors().iter().map(|t| t.to_vec()).collect()
}

/// Copies saved tensors into a network, checking shapes and finiteness; `what` names the
/// network in the error.
pub fn load_tensors<T: Tensors + ?Sized>(
    net: &mut T,
    saved: &[Vec<f32>],
    what: &str,
) -> Result<(), String> {
    {
        let mut tensors = net.tensors_mut();
        if tensors.len() != saved.len()
            || tensors.iter().zip(saved).any(|(a, b)| a.len() != b.len())
        {
            return Err(format!("checkpoint {what} shapes do not match the model"));
        }
        for (dst, src) in tensors.iter_mut().zip(saved) {
            dst.copy_from_slice(src);
        }
    }
    if !net.all_finite() {
        return Err(format!("checkpoint {what} has a NaN or infinite weight"));
    }
    Ok(())
}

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

/// Register-tiled products over a block of samples (sample-major rows), for the batched
/// passes of a chunk.
///
/// Every output element is one chain of additions in a fixed order whatever the tile shape
/// (so the AVX-512, AVX2 and baseline builds, which tile differently, give the same bits):
/// [`batch::matmul`] adds `w · x` in increasing input order from `+0.0`, which is the core's
/// order for a hidden layer, so its outputs are bit-identical to `kernels::dense` per sample;
/// [`batch::matmul_tn_acc`] adds one sample after the other onto the gradient.
///
/// The backward products ([`batch::matmul_fused`] for `Wᵀd`, and the gradient products of
/// [`batch::matmul_tn_acc`]) take each step `acc + a·b` as one fused multiply-add
/// (`f32::mul_add`, rounded once): the same bits on every build (`crate::engine::simd`), and half the
/// arithmetic instructions of a multiply then an add. The forward product stays unfused, to
/// keep the core's bits. So the batched gradients differ from the per-sample backward passes
/// above (which are unfused) in rounding only; the finite-difference tests check both.
pub mod batch {
    /// Register tile of the products: `R` rows by `C` samples or columns. One shape for
    /// every instruction set: a tile only groups outputs, each still summed in its own fixed
    /// order, so the shape does not change the bits, and one shape (not one per vector
    /// width, chosen at run time) keeps each product's code to one copy in each of the
    /// instruction-set contexts it is inlined into. 16 × 4 is 8 ymm accumulators with AVX2,
    /// 4 zmm with AVX-512, 16 xmm on the baseline.
    macro_rules! by_lanes {
        ($f:ident::<_, _>($($arg:expr),* $(,)?)) => {
            $f::<16, 4>($($arg),*)
        };
        ($f:ident::<_, _, $fused:literal>($($arg:expr),* $(,)?)) => {
            $f::<16, 4, $fused>($($arg),*)
        };
    }

    /// `out[s·rows + r] = Σ_t w[t·rows + r] · x[s·k + t]` for every sample `s` of `x` (`k`
    /// values each): `W x` for a column-major `W` of `rows` rows and `k` columns, each output
    /// accumulated in increasing `t` from `+0.0`.
    #[inline(always)]
    pub fn matmul(w: &[f32], rows: usize, x: &[f32], k: usize, out: &mut [f32]) {
        by_lanes!(matmul_tiled::<_, _, false>(w, rows, x, k, out))
    }

    /// [`matmul`] with each step `acc + w·x` one fused multiply-add (rounded once), for
    /// the backward products, which need not match the core's forward bits.
    #[inline(always)]
    pub fn matmul_fused(w: &[f32], rows: usize, x: &[f32], k: usize, out: &mut [f32]) {
        by_lanes!(matmul_tiled::<_, _, true>(w, rows, x, k, out))
    }

    #[inline(always)]
    fn matmul_tiled<const R: usize, const C: usize, const FUSED: bool>(
        w: &[f32],
        rows: usize,
        x: &[f32],
        k: usize,
        out: &mut [f32],
    ) {
        if rows == 0 || k == 0 {
            out.fill(0.0);
            return;
        }
        let n = (out.len() / rows).min(x.len() / k);
        let w = &w[..rows * k];
        let mut s0 = 0;
        while s0 + C <= n {
            matmul_samples::<R, C, FUSED>(w, rows, x, k, out, s0);
            s0 += C;
        }
        while s0 < n {
            matmul_samples::<R, 1, FUSED>(w, rows, x, k, out, s0);
            s0 += 1;
        }
    }

    /// Rows in tiles of `R`, then of 8, then one by one, for the `C` samples from `s0`.
    #[inline(always)]
    fn matmul_samples<const R: usize, const C: usize, const FUSED: bool>(
        w: &[f32],
        rows: usize,
        x: &[f32],
        k: usize,
        out: &mut [f32],
        s0: usize,
    ) {
        let xs: [&[f32]; C] = core::array::from_fn(|c| &x[(s0 + c) * k..(s0 + c + 1) * k]);
        let mut r0 = 0;
        while r0 + R <= rows {
            matmul_tile::<R, C, FUSED>(w, rows, k, &xs, out, s0, r0);
            r0 += R;
        }
        while r0 + 8 <= rows {
            matmul_tile::<8, C, FUSED>(w, rows, k, &xs, out, s0, r0);
            r0 += 8;
        }
        while r0 < rows {
            matmul_tile::<1, C, FUSED>(w, rows, k, &xs, out, s0, r0);
            r0 += 1;
        }
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn matmul_tile<const R: usize, const C: usize, const FUSED: bool>(
        w: &[f32],
        rows: usize,
        k: usize,
        xs: &[&[f32]; C],
        out: &mut [f32],
        s0: usize,
        r0: usize,
    ) {
        // Every input slice is re-cut to exactly `k` values and the loop runs over at most
        // `k` columns, so the compiler sees `t < k` and drops the checks from the loop.
        let xs: [&[f32]; C] = core::array::from_fn(|c| &xs[c][..k]);
        let mut acc = [[0.0f32; R]; C];
        for (t, column) in w.chunks_exact(rows).take(k).enumerate() {
            let Some(wc) = column[r0..].first_chunk::<R>() else {
                unreachable!("r0 + R <= rows")
            };
            for c in 0..C {
                let b = xs[c][t];
                for r in 0..R {
                    acc[c][r] = if FUSED {
                        wc[r].mul_add(b, acc[c][r])
                    } else {
                        acc[c][r] + wc[r] * b
                    };
                }
            }
        }
        for (c, a) in acc.iter().enumerate() {
            out[(s0 + c) * rows + r0..][..R].copy_from_slice(a);
        }
    }

    /// `g[j·rows + r] += Σ_s d[s·rows + r] · x[s·k + j]` over the `n` samples in order: the
    /// gradient `Σ_s d_s x_sᵀ` of a layer (column-major, `k` columns of `rows`), each element
    /// adding one sample after the other.
    #[inline(always)]
    pub fn matmul_tn_acc(d: &[f32], rows: usize, x: &[f32], k: usize, n: usize, g: &mut [f32]) {
        by_lanes!(matmul_tn_tiled::<_, _>(d, rows, x, k, n, g))
    }

    #[inline(always)]
    fn matmul_tn_tiled<const R: usize, const C: usize>(
        d: &[f32],
        rows: usize,
        x: &[f32],
        k: usize,
        n: usize,
        g: &mut [f32],
    ) {
        if rows == 0 || k == 0 || n == 0 {
            return;
        }
        let d = &d[..n * rows];
        let x = &x[..n * k];
        let g = &mut g[..rows * k];
        let mut j0 = 0;
        while j0 + C <= k {
            matmul_tn_columns::<R, C>(d, rows, x, k, g, j0);
            j0 += C;
        }
        while j0 < k {
            matmul_tn_columns::<R, 1>(d, rows, x, k, g, j0);
            j0 += 1;
        }
    }

    /// Rows in tiles of `R`, then of 8, then one by one, for the `C` columns from `j0`.
    #[inline(always)]
    fn matmul_tn_columns<const R: usize, const C: usize>(
        d: &[f32],
        rows: usize,
        x: &[f32],
        k: usize,
        g: &mut [f32],
        j0: usize,
    ) {
        let mut r0 = 0;
        while r0 + R <= rows {
            matmul_tn_tile::<R, C>(d, rows, x, k, g, j0, r0);
            r0 += R;
        }
        while r0 + 8 <= rows {
            matmul_tn_tile::<8, C>(d, rows, x, k, g, j0, r0);
            r0 += 8;
        }
        while r0 < rows {
            matmul_tn_tile::<1, C>(d, rows, x, k, g, j0, r0);
            r0 += 1;
        }
    }

    #[inline(always)]
    fn matmul_tn_tile<const R: usize, const C: usize>(
        d: &[f32],
        rows: usize,
        x: &[f32],
        k: usize,
        g: &mut [f32],
        j0: usize,
        r0: usize,
    ) {
        let mut acc = [[0.0f32; R]; C];
        for (c, a) in acc.iter_mut().enumerate() {
            a.copy_from_slice(&g[(j0 + c) * rows + r0..][..R]);
        }
        // Two samples a pass (half the loop's counting), one after the other.
        let (mut d_pairs, mut x_pairs) = (d.chunks_exact(2 * rows), x.chunks_exact(2 * k));
        for (dd, xx) in (&mut d_pairs).zip(&mut x_pairs) {
            let ((d0, d1), (x0, x1)) = (dd.split_at(rows), xx.split_at(k));
            tn_add_sample(&mut acc, d0, x0, r0, j0);
            tn_add_sample(&mut acc, d1, x1, r0, j0);
        }
        let (d_last, x_last) = (d_pairs.remainder(), x_pairs.remainder());
        if d_last.len() == rows && x_last.len() == k {
            tn_add_sample(&mut acc, d_last, x_last, r0, j0);
        }
        for (c, a) in acc.iter().enumerate() {
            g[(j0 + c) * rows + r0..][..R].copy_from_slice(a);
        }
    }

    /// `acc[c][r] += ds[r0 + r] · xs[j0 + c]`: one sample's part of a gradient tile.
    #[inline(always)]
    fn tn_add_sample<const R: usize, const C: usize>(
        acc: &mut [[f32; R]; C],
        ds: &[f32],
        xs: &[f32],
        r0: usize,
        j0: usize,
    ) {
        let Some(dv) = ds[r0..].first_chunk::<R>() else {
            unreachable!("r0 + R <= rows")
        };
        let Some(xv) = xs[j0..].first_chunk::<C>() else {
            unreachable!("j0 + C <= k")
        };
        for c in 0..C {
            for r in 0..R {
                acc[c][r] = dv[r].mul_add(xv[c], acc[c][r]);
            }
        }
    }

    /// `t[r·cols + c] = m[c·rows + r]`: the transpose of a column-major `rows × cols` matrix
    /// (so `t` is its column-major transpose).
    #[inline(always)]
    pub fn transpose(m: &[f32], rows: usize, cols: usize, t: &mut [f32]) {
        if rows == 0 {
            return;
        }
        for (c, column) in m.chunks_exact(rows).take(cols).enumerate() {
            for (r, &v) in column.iter().enumerate() {
                t[r * cols + c] = v;
            }
        }
    }
}

/// Samples per block of the batched passes: the activations of one block (four
/// `BLOCK × H` arrays, 64 KiB for H = 64) stay in the near caches.
pub const SUB_BLOCK: usize = 64;

/// Which columns of a first-layer gradient buffer may be nonzero, so that clearing the
/// buffer touches only those and not the whole input capacity.
#[derive(Debug, Default, Clone)]
pub struct Columns {
    /// Columns that may be nonzero.
    dirty: Vec<u32>,
    /// `marked[j]`: column `j` is in `dirty`.
    marked: Vec<bool>,
    /// Every column may be nonzero (after a dense input).
    all: bool,
}

impl Columns {
    /// The columns that may be nonzero (`None`: any column).
    fn written(&self) -> Option<&[u32]> {
        (!self.all).then_some(self.dirty.as_slice())
    }

    /// Records that column `j` may be nonzero.
    fn touch(&mut self, j: usize) {
        if let Some(m) = self.marked.get_mut(j) {
            if !*m {
                *m = true;
                self.dirty.push(j as u32);
            }
        } else {
            self.all = true;
        }
    }

    /// Zeroes the gradient `g` (`ROWS` per column) where it may be nonzero.
    fn clear<const ROWS: usize>(&mut self, g: &mut [f32]) {
        let cols = g.len() / ROWS.max(1);
        if self.all {
            g.fill(0.0);
        }
        for &j in &self.dirty {
            let j = j as usize;
            // A fixed-size column: the stores inline, not a `memset` call a column.
            if !self.all
                && let Some(column) = g
                    .get_mut(j * ROWS..)
                    .and_then(|c| c.first_chunk_mut::<ROWS>())
            {
                *column = [0.0; ROWS];
            }
            self.marked[j] = false;
        }
        self.dirty.clear();
        self.all = false;
        self.marked.resize(cols, false);
    }

    /// `g += d xᵀ` for the input `x` of one sample (`g` column-major with `d.len()` rows),
    /// recording the columns written.
    #[inline(always)]
    fn add<const ROWS: usize>(&mut self, g: &mut [f32], d: &[f32], obs: Obs<'_>) {
        let Some(d) = d.first_chunk::<ROWS>() else {
            unreachable!("ROWS values a sample")
        };
        match obs {
            Obs::Dense(x) => {
                kernels::outer_add(g, d, x);
                self.all = true;
            }
            Obs::Sparse(active) => {
                for &j in active {
                    let ju = usize::from(j);
                    // Columns past the matrix are ignored (the forward pass rejected them).
                    if let Some(column) = g
                        .get_mut(ju * ROWS..)
                        .and_then(|c| c.first_chunk_mut::<ROWS>())
                    {
                        for (gij, &dv) in column.iter_mut().zip(d) {
                            *gij += dv;
                        }
                        if !self.marked[ju] {
                            self.marked[ju] = true;
                            self.dirty.push(u32::from(j));
                        }
                    }
                }
            }
        }
    }
}

/// Working memory of the batched passes over one chunk, kept with the chunk's gradient
/// buffer from one minibatch to the next: the activations of a block of samples, transposed
/// weights, and which first-layer columns of the buffer may be nonzero.
#[derive(Debug, Default, Clone)]
pub struct ChunkScratch {
    /// Hidden-layer input per sample: `h1` (and for the student the code after it).
    x2: Vec<f32>,
    h2: Vec<f32>,
    d2: Vec<f32>,
    /// `dL/dx2` per sample.
    d1: Vec<f32>,
    logits: Vec<f32>,
    values: Vec<f32>,
    /// `dL/dlogits` then `dL/dvalue` per sample.
    d_heads: Vec<f32>,
    /// The hidden layer's weights transposed (`dL/dx2 = W2ᵀ d2` as a product of the same
    /// form), and for the student `[W2 | Wg]` side by side.
    l2: Vec<f32>,
    l2_t: Vec<f32>,
    /// Gradient of `[W2 | Wg]` (student).
    l2_grad: Vec<f32>,
    /// The heads' rows (policy rows, then the value row), each contiguous over `h2`.
    heads_t: Vec<f32>,
    /// Their gradients in the same layout.
    heads_grad: Vec<f32>,
    /// The policy head padded to 8 rows (empty when it has more), and its logits per sample.
    pi_pad: Vec<f32>,
    padded_logits: Vec<f32>,
    /// φ (student): hidden activations, codes, `dL/dcode`, `dL/dhidden`, `l2` transposed.
    phi_h: Vec<f32>,
    phi_code: Vec<f32>,
    phi_d_code: Vec<f32>,
    phi_dh: Vec<f32>,
    phi_l2_t: Vec<f32>,
    /// A block's dense inputs side by side (the state, and φ's targets), for the batched
    /// first layers; φ's pass on the state (difference form): hidden activations and codes
    /// (its `dL/dhidden` reuses `phi_dh`); the student's first-layer activations before they
    /// join the code.
    x1: Vec<f32>,
    t1: Vec<f32>,
    now_h: Vec<f32>,
    now_code: Vec<f32>,
    h1: Vec<f32>,
    /// The first layer's written columns (the monitor's or student's, and φ's).
    first: Columns,
    phi_first: Columns,
    /// Where `first` and `phi_first` are in the model's [`Tensors`] order (tensor index,
    /// rows a column), when the model says so ([`ChunkScratch::track`]).
    first_at: Option<(usize, usize)>,
    phi_first_at: Option<(usize, usize)>,
}

impl ChunkScratch {
    /// Records that the buffer this scratch goes with may be nonzero anywhere (after a pass
    /// that does not track what it writes, such as clearing it and running the per-sample
    /// backward passes), so that the next batched pass clears it whole.
    pub fn mark_all_written(&mut self) {
        self.first.all = true;
        self.phi_first.all = true;
    }

    /// Says which tensors of the model (indices in its [`Tensors`] order, with `rows`
    /// elements a column) the batched pass's first layer and φ's first layer are, so that
    /// [`ChunkScratch::written_columns`] can report them.
    pub fn track(&mut self, first: Option<(usize, usize)>, phi_first: Option<(usize, usize)>) {
        self.first_at = first;
        self.phi_first_at = phi_first;
    }

    /// The tracked tensors with the columns the last pass may have written in them
    /// (`None`: any column): `(tensor index, rows a column, columns)`. Every other element
    /// of a tracked tensor is `+0` in this chunk's buffer.
    pub fn written_columns(&self) -> impl Iterator<Item = (usize, usize, Option<&[u32]>)> {
        [
            self.first_at.map(|(t, r)| (t, r, self.first.written())),
            self.phi_first_at
                .map(|(t, r)| (t, r, self.phi_first.written())),
        ]
        .into_iter()
        .flatten()
    }
}

/// Grows `v` to `n` values.
fn ensure(v: &mut Vec<f32>, n: usize) {
    if v.len() < n {
        v.resize(n, 0.0);
    }
}

/// The heads' part of the backward pass for a block of `m` samples: `d_heads` holds each
/// sample's `dL/dlogits` then `dL/dvalue` (`n_rows` values), `heads_t` and `heads_grad` the
/// head rows (policy rows, then the value row, each over the hidden layer). Adds each
/// sample's `dl_a · h2` to the rows' gradients, sample after sample, and writes `dL/dh2`
/// (`Σ_a dl_a · row_a` from `+0.0`, rows in order) back through tanh into `d2`.
#[inline(always)]
fn heads_block_backward(
    heads_t: &[f32],
    heads_grad: &mut [f32],
    h2: &[f32],
    d_heads: &[f32],
    n_rows: usize,
    m: usize,
    d2: &mut [f32],
) {
    let h = h2.len() / m.max(1);
    batch::matmul_tn_acc(h2, h, d_heads, n_rows, m, heads_grad);
    batch::matmul_fused(heads_t, h, &d_heads[..m * n_rows], n_rows, d2);
    for (d, y) in d2.chunks_exact_mut(h).zip(h2.chunks_exact(h)) {
        kernels::tanh_backward(y, d);
    }
}

/// Rows of the padded policy head ([`pad_policy`]).
const PAD_ROWS: usize = 8;

/// From this many rows on, the core's dense kernel sums each output in increasing input
/// order from `+0.0` (its register blocks of 32 rows), which is [`batch::matmul`]'s order,
/// so a policy head this wide (the ant's 8 × 5 logits) is one product over the block.
const WIDE_HEAD: usize = 32;

/// The policy head's columns (`a` rows each, `h` columns) padded to [`PAD_ROWS`] rows with
/// zeros, into `out` (`h · PAD_ROWS` values), for [`heads_block_forward`]; nothing when `a` is
/// not in `2..=PAD_ROWS` (then the core's kernel runs on the head as it is).
#[inline(always)]
fn pad_policy(pi: &[f32], a: usize, h: usize, out: &mut Vec<f32>) {
    out.clear();
    if !(2..=PAD_ROWS).contains(&a) {
        return;
    }
    out.resize(h * PAD_ROWS, 0.0);
    for (dst, src) in out.chunks_exact_mut(PAD_ROWS).zip(pi.chunks_exact(a)) {
        dst[..a].copy_from_slice(src);
    }
}

/// The core's policy and value heads for a block of `m` samples (hidden activations `h2`,
/// `h` values each), with the core's bits: `a` logits a sample into `logits`, the values
/// into `values`. With a padded head (`pi_pad` from [`pad_policy`], non-empty) the logits of
/// the whole block are one [`batch::matmul`] over the 8 padded rows, whose register tiles
/// run several samples' chains side by side (one sample's chain of 64 dependent additions
/// would wait on the adder's latency): each logit still adds `w_ta · h_t` in increasing `t`
/// from `+0.0`, the order of the core's small-output kernel, and the padding rows are
/// dropped. `padded` is scratch of `m · 8` values.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn heads_block_forward(
    pi: &[f32],
    pi_pad: &[f32],
    v: &[f32],
    h2: &[f32],
    m: usize,
    logits: &mut [f32],
    values: &mut [f32],
    padded: &mut [f32],
) {
    use hgr_core::nn::kernels as core_k;
    let h = h2.len() / m.max(1);
    let a = logits.len() / m.max(1);
    for ((hs, out), value) in h2
        .chunks_exact(h)
        .zip(logits.chunks_exact_mut(a))
        .zip(values.iter_mut())
        .take(m)
    {
        if pi_pad.is_empty() && a < WIDE_HEAD {
            core_k::dense(pi, hs, out);
        }
        let mut vs = [0.0f32];
        core_k::dense(v, hs, &mut vs);
        *value = vs[0];
    }
    if pi_pad.is_empty() && a >= WIDE_HEAD {
        // The core sums a head of this many rows in increasing `t` from `+0.0` too.
        batch::matmul(pi, a, &h2[..m * h], h, &mut logits[..m * a]);
    } else if !pi_pad.is_empty() {
        let padded = &mut padded[..m * PAD_ROWS];
        batch::matmul(pi_pad, PAD_ROWS, &h2[..m * h], h, padded);
        for (out, p) in logits
            .chunks_exact_mut(a)
            .zip(padded.chunks_exact(PAD_ROWS))
        {
            out.copy_from_slice(&p[..a]);
        }
    }
}

/// The monitor's first layer for one sample, as [`Monitor::forward`] computes it:
/// `h = tanh(W_obs s + w_time τ)` (`obs_w` the observation columns, `time_w` the time column).
#[inline(always)]
fn monitor_first_layer(
    obs_w: &[f32],
    time_w: &[f32],
    obs: Obs<'_>,
    time: f32,
    h: &mut [f32],
) -> Result<(), hgr_core::Error> {
    use hgr_core::nn::kernels as core_k;
    if !time.is_finite() {
        return Err(hgr_core::Error::NonFinite {
            what: "time fraction",
        });
    }
    match obs {
        Obs::Dense(x) => {
            let n_obs = obs_w.len() / h.len().max(1);
            if x.len() != n_obs {
                return Err(hgr_core::Error::InputLength {
                    expected: n_obs,
                    found: x.len(),
                });
            }
            core_k::dense(obs_w, x, h);
        }
        Obs::Sparse(active) => core_k::sparse(obs_w, active, h)?,
    }
    core_k::dense_add(time_w, &[time], h);
    core_k::tanh_in_place(h);
    Ok(())
}

/// The monitor's forward pass for the `m = values.len()` samples `input(0..m)` with the
/// core's bits: the first layer per sample into `h1`, the hidden layer batched into `h2`
/// (`m · H` values each), then [`heads_block_forward`] (`pi_pad` from [`pad_policy`],
/// `padded` its scratch).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn monitor_block_forward<'a, const IN: usize, const H: usize, const A: usize>(
    net: &Monitor<IN, H, A>,
    input: impl Fn(usize) -> (Obs<'a>, f32),
    dense: Option<&[f32]>,
    h1: &mut [f32],
    h2: &mut [f32],
    pi_pad: &[f32],
    logits: &mut [f32],
    values: &mut [f32],
    padded: &mut [f32],
) -> Result<(), hgr_core::Error> {
    use hgr_core::nn::kernels as core_k;
    let m = values.len();
    let n_obs = IN.saturating_sub(1);
    let (obs_w, time_w) = net.l1.as_slice().split_at(n_obs * H);
    if let Some(x) = dense {
        // The core's `W_obs s` over the block, then its `+ w_time τ` and tanh per sample.
        batch::matmul(obs_w, H, &x[..m * n_obs], n_obs, &mut h1[..m * H]);
        for (i, h) in h1.chunks_exact_mut(H).take(m).enumerate() {
            let time = input(i).1;
            if !time.is_finite() {
                return Err(hgr_core::Error::NonFinite {
                    what: "time fraction",
                });
            }
            core_k::dense_add(time_w, &[time], h);
            core_k::tanh_in_place(h);
        }
    } else {
        for (i, h) in h1.chunks_exact_mut(H).take(m).enumerate() {
            let (obs, time) = input(i);
            monitor_first_layer(obs_w, time_w, obs, time, h)?;
        }
    }
    batch::matmul(net.l2.as_slice(), H, h1, H, h2);
    for h in h2.chunks_exact_mut(H) {
        core_k::tanh_in_place(h);
    }
    heads_block_forward(
        net.pi.as_slice(),
        pi_pad,
        net.v.as_slice(),
        h2,
        m,
        logits,
        values,
        padded,
    );
    Ok(())
}

/// The monitor's forward pass over a block of samples with the core's bits (each sample's
/// logits and value are those [`Monitor::forward`] gives): the first layer per sample, the
/// hidden layer and the policy head batched ([`batch::matmul`]), so that a rollout stepping
/// several environments in lockstep runs the products at the vector units' throughput
/// rather than at the latency of one sample's chains of additions.
#[derive(Debug, Default, Clone)]
pub struct MonitorBlock {
    h1: Vec<f32>,
    h2: Vec<f32>,
    pi_pad: Vec<f32>,
    padded: Vec<f32>,
    logits: Vec<f32>,
    values: Vec<f32>,
}

impl MonitorBlock {
    /// Working memory for blocks of up to `m` samples of `net`, with its policy head padded
    /// (the weights must not change while the block is used).
    pub fn new<const IN: usize, const H: usize, const A: usize>(
        net: &Monitor<IN, H, A>,
        m: usize,
    ) -> Self {
        let mut pi_pad = Vec::new();
        pad_policy(net.pi.as_slice(), A, H, &mut pi_pad);
        MonitorBlock {
            h1: vec![0.0; m * H],
            h2: vec![0.0; m * H],
            pi_pad,
            padded: vec![0.0; m * PAD_ROWS],
            logits: vec![0.0; m * A],
            values: vec![0.0; m],
        }
    }

    /// The forward pass of `net` (whose policy head [`MonitorBlock::new`] took) on samples
    /// `input(0..m)`; `m` at most the block size. Then [`MonitorBlock::logits`] and
    /// [`MonitorBlock::value`] hold the outputs.
    #[inline(always)]
    pub fn forward<'a, const IN: usize, const H: usize, const A: usize>(
        &mut self,
        net: &Monitor<IN, H, A>,
        m: usize,
        input: impl Fn(usize) -> (Obs<'a>, f32),
    ) -> Result<(), hgr_core::Error> {
        let m = m.min(self.values.len());
        monitor_block_forward(
            net,
            input,
            None,
            &mut self.h1[..m * H],
            &mut self.h2[..m * H],
            &self.pi_pad,
            &mut self.logits[..m * A],
            &mut self.values[..m],
            &mut self.padded,
        )
    }

    /// Sample `i`'s logits from the last [`MonitorBlock::forward`].
    pub fn logits(&self, i: usize) -> &[f32] {
        let a = self.logits.len() / self.values.len().max(1);
        &self.logits[i * a..(i + 1) * a]
    }

    /// Sample `i`'s value from the last [`MonitorBlock::forward`].
    pub fn value(&self, i: usize) -> f32 {
        self.values[i]
    }
}

/// The gradient of a chunk of `n` monitor samples, written into `grad` (which must hold
/// this buffer's previous gradient or zeros: only the first-layer columns `scratch` marks
/// are cleared). `input(i)` gives sample `i`'s observation and time fraction, `loss(i,
/// logits, value, d_logits)` writes `dL_i/dlogits` and returns `dL_i/dvalue`; it is called
/// for the samples in order.
///
/// The forward pass is the core's (bit-identical activations); the backward pass is
/// [`monitor_backward`]'s arithmetic over blocks of [`SUB_BLOCK`] samples with register-tiled
/// products, every gradient element summed over the samples in order.
#[inline(always)]
pub fn monitor_chunk_grad<'a, const IN: usize, const H: usize, const A: usize>(
    net: &Monitor<IN, H, A>,
    n: usize,
    input: impl Fn(usize) -> (Obs<'a>, f32),
    mut loss: impl FnMut(usize, &[f32; A], f32, &mut [f32; A]) -> f32,
    grad: &mut Monitor<IN, H, A>,
    scratch: &mut ChunkScratch,
) -> Result<(), hgr_core::Error> {
    let n_obs = IN.saturating_sub(1);
    let sc = scratch;
    for v in [&mut sc.x2, &mut sc.h2, &mut sc.d2, &mut sc.d1] {
        ensure(v, SUB_BLOCK * H);
    }
    ensure(&mut sc.logits, SUB_BLOCK * A);
    ensure(&mut sc.padded_logits, SUB_BLOCK * PAD_ROWS);
    ensure(&mut sc.values, SUB_BLOCK);
    ensure(&mut sc.d_heads, SUB_BLOCK * (A + 1));
    ensure(&mut sc.l2_t, H * H);
    ensure(&mut sc.heads_t, (A + 1) * H);
    sc.heads_grad.clear();
    sc.heads_grad.resize((A + 1) * H, 0.0);
    // The first layer's columns, the time column (the last) included, are tracked whole.
    sc.first.clear::<H>(grad.l1.as_mut_slice());
    sc.first.touch(n_obs);
    grad.l2.as_mut_slice().fill(0.0);
    batch::transpose(net.l2.as_slice(), H, H, &mut sc.l2_t);
    batch::transpose(net.pi.as_slice(), A, H, &mut sc.heads_t[..A * H]);
    sc.heads_t[A * H..(A + 1) * H].copy_from_slice(net.v.as_slice());
    pad_policy(net.pi.as_slice(), A, H, &mut sc.pi_pad);
    let mut s0 = 0;
    while s0 < n {
        let m = SUB_BLOCK.min(n - s0);
        let h1 = &mut sc.x2[..m * H];
        let h2 = &mut sc.h2[..m * H];
        let d2 = &mut sc.d2[..m * H];
        let d1 = &mut sc.d1[..m * H];
        // Forward: the core's first layer (batched over dense inputs, per sample over
        // sparse ones), the hidden layer and heads batched.
        let dense = gather_dense(m, n_obs, |i| Some(input(s0 + i).0), &mut sc.x1)?;
        let obs_x = dense.then(|| &sc.x1[..m * n_obs]);
        monitor_block_forward(
            net,
            |i| input(s0 + i),
            obs_x,
            h1,
            h2,
            &sc.pi_pad,
            &mut sc.logits[..m * A],
            &mut sc.values[..m],
            &mut sc.padded_logits,
        )?;
        // Loss gradients, sample by sample in order.
        for (i, dh) in sc.d_heads.chunks_exact_mut(A + 1).take(m).enumerate() {
            let Some(l) = sc.logits[i * A..].first_chunk::<A>() else {
                unreachable!("A logits a sample")
            };
            let Some(dl) = dh.first_chunk_mut::<A>() else {
                unreachable!("A + 1 values a sample")
            };
            dh[A] = loss(s0 + i, l, sc.values[i], dl);
        }
        heads_block_backward(
            &sc.heads_t,
            &mut sc.heads_grad,
            h2,
            &sc.d_heads,
            A + 1,
            m,
            d2,
        );
        batch::matmul_tn_acc(d2, H, h1, H, m, grad.l2.as_mut_slice());
        batch::matmul_fused(&sc.l2_t, H, d2, H, d1);
        let (obs_g, time_g) = grad.l1.as_mut_slice().split_at_mut(n_obs * H);
        for (i, (d, h)) in d1.chunks_exact_mut(H).zip(h1.chunks_exact(H)).enumerate() {
            kernels::tanh_backward(h, d);
            kernels::outer_add(time_g, d, &[input(s0 + i).1]);
        }
        first_block_backward::<H>(
            obs_g,
            m,
            obs_x,
            |i| Some(input(s0 + i).0),
            d1,
            &mut sc.first,
        );
        s0 += m;
    }
    let (pi_g, v_g) = sc.heads_grad.split_at(A * H);
    batch::transpose(pi_g, H, A, grad.pi.as_mut_slice());
    grad.v.as_mut_slice().copy_from_slice(v_g);
    Ok(())
}

/// One student sample of a chunk: the state, and either a target state for φ to encode
/// (`Ok`; gradients reach φ) or a given code (`Err`).
pub type StudentSample<'a, const K: usize> = (Obs<'a>, Result<Obs<'a>, [f32; K]>);

/// Copies the dense inputs `obs(0..m)` (`k` values each) side by side into `buf` (a
/// sample's row zero where `obs` gives `None`), checking them as the core's first layer
/// does. Returns false, with `buf` unspecified, when any input is sparse: then the first
/// layer runs sample by sample.
#[inline(always)]
fn gather_dense<'a>(
    m: usize,
    k: usize,
    obs: impl Fn(usize) -> Option<Obs<'a>>,
    buf: &mut Vec<f32>,
) -> Result<bool, hgr_core::Error> {
    ensure(buf, m * k);
    for (i, row) in buf.chunks_exact_mut(k).take(m).enumerate() {
        match obs(i) {
            Some(Obs::Dense(x)) => {
                if x.len() != k {
                    return Err(hgr_core::Error::InputLength {
                        expected: k,
                        found: x.len(),
                    });
                }
                if !x.iter().all(|v| v.is_finite()) {
                    return Err(hgr_core::Error::NonFinite {
                        what: "observation",
                    });
                }
                row.copy_from_slice(x);
            }
            Some(Obs::Sparse(_)) => return Ok(false),
            None => row.fill(0.0),
        }
    }
    Ok(true)
}

/// A first layer `tanh(W x)` (`H` rows) over a block of `m` samples into `h` (`m · H`): one
/// [`batch::matmul`] over the gathered dense inputs `dense` (the core's sums, in its
/// order, so the core's bits), or the core's kernel sample by sample (`None`). A sample
/// whose `obs` is `None` gets zeros.
#[inline(always)]
fn first_block_forward<'a, const H: usize>(
    w: &[f32],
    m: usize,
    dense: Option<&[f32]>,
    obs: impl Fn(usize) -> Option<Obs<'a>>,
    h: &mut [f32],
) -> Result<(), hgr_core::Error> {
    use hgr_core::nn::kernels as core_k;
    let h = &mut h[..m * H];
    if let Some(x) = dense {
        let k = w.len() / H;
        batch::matmul(w, H, &x[..m * k], k, h);
    } else {
        for (i, hi) in h.chunks_exact_mut(H).enumerate() {
            match obs(i) {
                Some(o) => first_layer_forward(w, o, hi)?,
                None => hi.fill(0.0),
            }
        }
    }
    for hi in h.chunks_exact_mut(H) {
        core_k::tanh_in_place(hi);
    }
    Ok(())
}

/// A first layer's gradient `g += Σ_i d_i x_iᵀ` over a block (`d` is `dL/d(W x)`, `m · H`):
/// one [`batch::matmul_tn_acc`] over the gathered dense inputs, or sample by sample through
/// `columns` (which records what it writes). Samples whose `obs` is `None` add nothing.
#[inline(always)]
fn first_block_backward<'a, const H: usize>(
    g: &mut [f32],
    m: usize,
    dense: Option<&[f32]>,
    obs: impl Fn(usize) -> Option<Obs<'a>>,
    d: &[f32],
    columns: &mut Columns,
) {
    if let Some(x) = dense {
        let k = g.len() / H;
        batch::matmul_tn_acc(d, H, x, k, m, g);
        columns.all = true;
    } else {
        for (i, di) in d.chunks_exact(H).take(m).enumerate() {
            if let Some(o) = obs(i) {
                columns.add::<H>(g, di, o);
            }
        }
    }
}

/// φ's backward pass over a block of `m = d_code.len() / K` samples: `l2`'s gradient from
/// `dL/dcode` and the hidden activations `h`, `dL/dhidden` into the scratch `dh` (through
/// `l2_t`, φ's `l2` transposed, and tanh), then the first layer's ([`first_block_backward`]).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn phi_block_backward<'a, const OBS: usize, const H: usize, const K: usize>(
    l2_t: &[f32],
    h: &[f32],
    d_code: &[f32],
    dh: &mut [f32],
    grad_phi: &mut Phi<OBS, H, K>,
    dense: Option<&[f32]>,
    obs: impl Fn(usize) -> Option<Obs<'a>>,
    columns: &mut Columns,
) {
    let m = d_code.len() / K.max(1);
    batch::matmul_tn_acc(d_code, K, h, H, m, grad_phi.l2.as_mut_slice());
    batch::matmul_fused(l2_t, H, d_code, K, dh);
    for (d, hi) in dh.chunks_exact_mut(H).zip(h.chunks_exact(H)) {
        kernels::tanh_backward(hi, d);
    }
    first_block_backward::<H>(grad_phi.l1.as_mut_slice(), m, dense, obs, dh, columns);
}

/// The gradient of a chunk of `n` student samples with the student's code from φ or given,
/// written into `grad_student` and `grad_phi` (as [`monitor_chunk_grad`] does: only the
/// first-layer columns `scratch` marks are cleared); `input(i)` is sample `i`, `loss` as for
/// [`monitor_chunk_grad`]. `form` is the target encoder (eq. 7 or 8): with
/// [`EncoderForm::Difference`] the code is `φ(s*) − φ(s)` (or `z − φ(s)` for a given `z`),
/// so φ's gradient also flows through the state; with [`EncoderForm::TargetOnly`] it is
/// `φ(s*)` (or `z`), and φ's gradient is zero when no sample has a target.
///
/// The arithmetic is [`student_backward`] then [`phi_backward`]'s over blocks of samples;
/// the hidden layer `W2 h1 + Wg g` is one product with `[W2 | Wg]` over `[h1, g]`, which is
/// the core's order, so the forward activations are the core's bits. Dense inputs go
/// through the first layers as products over the block too (a block of sparse inputs, the
/// maze's, takes the core's sparse kernel sample by sample).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn student_chunk_grad<'a, const OBS: usize, const H: usize, const K: usize, const A: usize>(
    student: &Student<OBS, H, K, A>,
    phi: &Phi<OBS, H, K>,
    form: EncoderForm,
    n: usize,
    input: impl Fn(usize) -> StudentSample<'a, K>,
    mut loss: impl FnMut(usize, &[f32; A], f32, &mut [f32; A]) -> f32,
    grad_student: &mut Student<OBS, H, K, A>,
    grad_phi: &mut Phi<OBS, H, K>,
    scratch: &mut ChunkScratch,
) -> Result<(), hgr_core::Error> {
    let diff = matches!(form, EncoderForm::Difference);
    let x_len = H + K;
    let sc = scratch;
    ensure(&mut sc.x2, SUB_BLOCK * x_len);
    ensure(&mut sc.d1, SUB_BLOCK * x_len);
    ensure(&mut sc.h1, SUB_BLOCK * H);
    ensure(&mut sc.h2, SUB_BLOCK * H);
    ensure(&mut sc.d2, SUB_BLOCK * H);
    ensure(&mut sc.logits, SUB_BLOCK * A);
    ensure(&mut sc.padded_logits, SUB_BLOCK * PAD_ROWS);
    ensure(&mut sc.values, SUB_BLOCK);
    ensure(&mut sc.d_heads, SUB_BLOCK * (A + 1));
    ensure(&mut sc.l2, H * x_len);
    ensure(&mut sc.l2_t, H * x_len);
    ensure(&mut sc.heads_t, (A + 1) * H);
    ensure(&mut sc.phi_h, SUB_BLOCK * H);
    ensure(&mut sc.phi_dh, SUB_BLOCK * H);
    ensure(&mut sc.phi_d_code, SUB_BLOCK * K);
    ensure(&mut sc.phi_code, SUB_BLOCK * K);
    ensure(&mut sc.phi_l2_t, H * K);
    if diff {
        ensure(&mut sc.now_h, SUB_BLOCK * H);
        ensure(&mut sc.now_code, SUB_BLOCK * K);
    }
    sc.heads_grad.clear();
    sc.heads_grad.resize((A + 1) * H, 0.0);
    sc.l2_grad.clear();
    sc.l2_grad.resize(H * x_len, 0.0);
    sc.first.clear::<H>(grad_student.w1.as_mut_slice());
    sc.phi_first.clear::<H>(grad_phi.l1.as_mut_slice());
    grad_phi.l2.as_mut_slice().fill(0.0);
    // [W2 | Wg]: the columns of W2, then those of Wg (column-major, H rows).
    sc.l2[..H * H].copy_from_slice(student.w2.as_slice());
    sc.l2[H * H..H * x_len].copy_from_slice(student.wg.as_slice());
    batch::transpose(&sc.l2[..H * x_len], H, x_len, &mut sc.l2_t);
    batch::transpose(student.pi.as_slice(), A, H, &mut sc.heads_t[..A * H]);
    sc.heads_t[A * H..(A + 1) * H].copy_from_slice(student.v.as_slice());
    pad_policy(student.pi.as_slice(), A, H, &mut sc.pi_pad);
    batch::transpose(phi.l2.as_slice(), K, H, &mut sc.phi_l2_t);
    let state = |i: usize| Some(input(i).0);
    let target = |i: usize| input(i).1.ok();
    let mut s0 = 0;
    while s0 < n {
        let m = SUB_BLOCK.min(n - s0);
        let any_target = (0..m).any(|i| input(s0 + i).1.is_ok());
        // The block's dense inputs side by side (None: a sparse block).
        let obs_dense = gather_dense(m, OBS, |i| state(s0 + i), &mut sc.x1)?;
        let target_dense = any_target && gather_dense(m, OBS, |i| target(s0 + i), &mut sc.t1)?;
        let obs_x = obs_dense.then(|| &sc.x1[..m * OBS]);
        let target_x = target_dense.then(|| &sc.t1[..m * OBS]);
        // Forward: the first layers of φ and the student (batched over dense inputs, the
        // core's kernel sample by sample otherwise), then φ's codes and the hidden layer
        // batched (the core's sums, in its order).
        first_block_forward::<H>(
            student.w1.as_slice(),
            m,
            obs_x,
            |i| state(s0 + i),
            &mut sc.h1,
        )?;
        let codes = &mut sc.phi_code[..m * K];
        if any_target {
            first_block_forward::<H>(
                phi.l1.as_slice(),
                m,
                target_x,
                |i| target(s0 + i),
                &mut sc.phi_h,
            )?;
            batch::matmul(phi.l2.as_slice(), K, &sc.phi_h[..m * H], H, codes);
        }
        if diff {
            first_block_forward::<H>(
                phi.l1.as_slice(),
                m,
                obs_x,
                |i| state(s0 + i),
                &mut sc.now_h,
            )?;
            batch::matmul(
                phi.l2.as_slice(),
                K,
                &sc.now_h[..m * H],
                H,
                &mut sc.now_code[..m * K],
            );
        }
        let x2 = &mut sc.x2[..m * x_len];
        for (i, ((x, code), h1)) in x2
            .chunks_exact_mut(x_len)
            .zip(codes.chunks_exact(K))
            .zip(sc.h1.chunks_exact(H))
            .enumerate()
        {
            let (hx, g) = x.split_at_mut(H);
            hx.copy_from_slice(h1);
            match input(s0 + i).1 {
                Ok(_) => g.copy_from_slice(code),
                Err(given) => g.copy_from_slice(&given),
            }
            if diff {
                for (gk, nk) in g.iter_mut().zip(&sc.now_code[i * K..(i + 1) * K]) {
                    *gk -= nk;
                }
            }
            if !g.iter().all(|v| v.is_finite()) {
                return Err(hgr_core::Error::NonFinite { what: "code" });
            }
        }
        let h2 = &mut sc.h2[..m * H];
        let d2 = &mut sc.d2[..m * H];
        let d1 = &mut sc.d1[..m * x_len];
        batch::matmul(&sc.l2[..H * x_len], H, x2, x_len, h2);
        for h in h2.chunks_exact_mut(H) {
            hgr_core::nn::kernels::tanh_in_place(h);
        }
        heads_block_forward(
            student.pi.as_slice(),
            &sc.pi_pad,
            student.v.as_slice(),
            h2,
            m,
            &mut sc.logits[..m * A],
            &mut sc.values[..m],
            &mut sc.padded_logits,
        );
        for (i, dh) in sc.d_heads.chunks_exact_mut(A + 1).take(m).enumerate() {
            let Some(l) = sc.logits[i * A..].first_chunk::<A>() else {
                unreachable!("A logits a sample")
            };
            let Some(dl) = dh.first_chunk_mut::<A>() else {
                unreachable!("A + 1 values a sample")
            };
            dh[A] = loss(s0 + i, l, sc.values[i], dl);
        }
        heads_block_backward(
            &sc.heads_t,
            &mut sc.heads_grad,
            h2,
            &sc.d_heads,
            A + 1,
            m,
            d2,
        );
        // [dW2 | dWg] += d2 [h1, g]ᵀ, and [dL/dh1, dL/dg] = [W2 | Wg]ᵀ d2.
        batch::matmul_tn_acc(d2, H, x2, x_len, m, &mut sc.l2_grad);
        batch::matmul_fused(&sc.l2_t, x_len, d2, H, d1);
        // dL/dh1 (back through tanh, kept where h1 was) and φ's dL/dcode at the target:
        // dL/dg for samples with a target, zero for a given code.
        for (i, (d, x)) in d1
            .chunks_exact_mut(x_len)
            .zip(x2.chunks_exact(x_len))
            .enumerate()
        {
            let (dh1, dg) = d.split_at_mut(H);
            kernels::tanh_backward(&x[..H], dh1);
            sc.h1[i * H..(i + 1) * H].copy_from_slice(dh1);
            let dc = &mut sc.phi_d_code[i * K..(i + 1) * K];
            if input(s0 + i).1.is_ok() {
                dc.copy_from_slice(dg);
            } else {
                dc.fill(0.0);
            }
        }
        first_block_backward::<H>(
            grad_student.w1.as_mut_slice(),
            m,
            obs_x,
            |i| state(s0 + i),
            &sc.h1[..m * H],
            &mut sc.first,
        );
        if any_target {
            phi_block_backward::<OBS, H, K>(
                &sc.phi_l2_t,
                &sc.phi_h[..m * H],
                &sc.phi_d_code[..m * K],
                &mut sc.phi_dh[..m * H],
                grad_phi,
                target_x,
                |i| target(s0 + i),
                &mut sc.phi_first,
            );
        }
        if diff {
            // Through −φ(s): dL/dcode = −dL/dg for every sample.
            for (dc, d) in sc
                .phi_d_code
                .chunks_exact_mut(K)
                .zip(d1.chunks_exact(x_len))
                .take(m)
            {
                for (c, &v) in dc.iter_mut().zip(&d[H..]) {
                    *c = -v;
                }
            }
            phi_block_backward::<OBS, H, K>(
                &sc.phi_l2_t,
                &sc.now_h[..m * H],
                &sc.phi_d_code[..m * K],
                &mut sc.phi_dh[..m * H],
                grad_phi,
                obs_x,
                |i| state(s0 + i),
                &mut sc.phi_first,
            );
        }
        s0 += m;
    }
    let (w2_g, wg_g) = sc.l2_grad[..H * x_len].split_at(H * H);
    grad_student.w2.as_mut_slice().copy_from_slice(w2_g);
    grad_student.wg.as_mut_slice().copy_from_slice(wg_g);
    let (pi_g, v_g) = sc.heads_grad.split_at(A * H);
    batch::transpose(pi_g, H, A, grad_student.pi.as_mut_slice());
    grad_student.v.as_mut_slice().copy_from_slice(v_g);
    Ok(())
}

/// The core's first layer `out = W x` for either input form (with its checks).
#[inline(always)]
fn first_layer_forward(w: &[f32], obs: Obs<'_>, out: &mut [f32]) -> Result<(), hgr_core::Error> {
    use hgr_core::nn::kernels as core_k;
    match obs {
        Obs::Dense(x) => {
            let expected = w.len() / out.len().max(1);
            if x.len() != expected {
                return Err(hgr_core::Error::InputLength {
                    expected,
                    found: x.len(),
                });
            }
            if !x.iter().all(|v| v.is_finite()) {
                return Err(hgr_core::Error::NonFinite {
                    what: "observation",
                });
            }
            core_k::dense(w, x, out);
            Ok(())
        }
        Obs::Sparse(active) => core_k::sparse(w, active, out),
    }
}
