//! Bias-free fixed-size layers and the slice kernels they run on.
//!
//! A [`Linear<IN, OUT>`] owns an `OUT × IN` nalgebra matrix; the size is part of the model,
//! so it is a const generic. The arithmetic lives in the non-generic [`kernels`], which work
//! on slices, so the code is not stamped out once per layer size.
//!
//! nalgebra stores matrices column-major: input `j`'s weights are one contiguous column.
//! Every product is accumulated column by column in increasing input order, starting from
//! `+0.0`. That single order is what makes the sparse path bit-identical to the dense one
//! for binary inputs (adding `w · 0` leaves an accumulator unchanged, `w · 1 = w` exactly),
//! and what lets the trainer's backward pass see exactly the activations inference computes.
use nalgebra::{ArrayStorage, SMatrix};

use crate::Error;

/// The slice kernels every layer runs on.
///
/// They never panic: sizes are taken from the slices, and the wrappers in [`Linear`] check
/// them. Passing slices of inconsistent lengths gives a meaningless result, not a panic.
pub mod kernels {
    use crate::Error;

    /// Rows accumulated together in registers: 32 f32 lanes are eight SSE registers, which
    /// leaves room for the weights and the broadcast input; hidden layers have 64 rows, so a
    /// column is read in two blocks. Fewer loop passes per column than with 16 rows (callgrind:
    /// 10.2k → 9.0k instructions for the 9×9 student forward).
    const BLOCK: usize = 32;

    /// Adds the weighted columns `Σ_j x_j · W[rows, j]` (j ascending) into one block of
    /// `B` output rows starting at `r0`. Each output element sees the same additions in the
    /// same order whatever the block size, so the result does not depend on `B`.
    #[cfg_attr(feature = "std", inline(always))]
    fn dense_block<const B: usize>(w: &[f32], x: &[f32], rows: usize, r0: usize, out: &mut [f32]) {
        let Some(out) = out.get_mut(r0..r0 + B) else {
            return;
        };
        let mut acc = [0.0f32; B];
        acc.copy_from_slice(out);
        for (column, &xj) in w.chunks_exact(rows).zip(x) {
            if let Some(part) = column.get(r0..r0 + B) {
                for (a, &wij) in acc.iter_mut().zip(part) {
                    *a += wij * xj;
                }
            }
        }
        out.copy_from_slice(&acc);
    }

    /// Like [`dense_block`] for a binary input given by its active indices.
    #[cfg_attr(feature = "std", inline(always))]
    fn sparse_block<const B: usize>(
        w: &[f32],
        active: &[u16],
        rows: usize,
        r0: usize,
        out: &mut [f32],
    ) -> Result<(), Error> {
        let Some(out) = out.get_mut(r0..r0 + B) else {
            return Ok(());
        };
        let mut acc = [0.0f32; B];
        acc.copy_from_slice(out);
        for &j in active {
            let start = usize::from(j) * rows + r0;
            let Some(part) = w.get(start..start + B) else {
                return Err(Error::ActiveIndexOutOfRange {
                    index: j,
                    inputs: w.len() / rows,
                });
            };
            for (a, &wij) in acc.iter_mut().zip(part) {
                *a += wij;
            }
        }
        out.copy_from_slice(&acc);
        Ok(())
    }

    /// `out = W x` for a column-major `W` with `out.len()` rows and `x.len()` columns.
    #[cfg_attr(feature = "std", inline(always))]
    pub fn dense(w: &[f32], x: &[f32], out: &mut [f32]) {
        out.fill(0.0);
        dense_add(w, x, out);
    }

    /// `out += W x`. For a layer of 32 rows or more (every hidden and first layer), each
    /// output row's products `w_ij x_j` are added in increasing `j` order, in register blocks
    /// of 32 rows. Small output layers, which would be bound by the latency of one long
    /// chain of additions, use other fixed orders: 2 to 31 rows are summed in one pass with
    /// one chain per row, and a single row (a value head) as a dot product of eight
    /// interleaved partial sums.
    #[cfg_attr(feature = "std", inline(always))]
    pub fn dense_add(w: &[f32], x: &[f32], out: &mut [f32]) {
        let rows = out.len();
        match rows {
            0 => {}
            1 => out[0] += dot(w, x),
            2..BLOCK => small_rows(w, x, out),
            _ => {
                let mut r0 = 0;
                while r0 + BLOCK <= rows {
                    dense_block::<BLOCK>(w, x, rows, r0, out);
                    r0 += BLOCK;
                }
                while r0 + 4 <= rows {
                    dense_block::<4>(w, x, rows, r0, out);
                    r0 += 4;
                }
                while r0 < rows {
                    dense_block::<1>(w, x, rows, r0, out);
                    r0 += 1;
                }
            }
        }
    }

    /// `out += W x` for fewer than 32 rows: one pass over the columns, one independent
    /// accumulator per row (columns in increasing order for each row).
    #[cfg_attr(feature = "std", inline(always))]
    fn small_rows(w: &[f32], x: &[f32], out: &mut [f32]) {
        let rows = out.len();
        let mut acc = [0.0f32; BLOCK];
        let acc = &mut acc[..rows.min(BLOCK)];
        acc.copy_from_slice(&out[..acc.len()]);
        for (column, &xj) in w.chunks_exact(rows).zip(x) {
            for (a, &wij) in acc.iter_mut().zip(column) {
                *a += wij * xj;
            }
        }
        out[..acc.len()].copy_from_slice(acc);
    }

    /// `Σ a_i b_i` with eight interleaved partial sums combined pairwise: a fixed order that
    /// vectorises.
    #[cfg_attr(feature = "std", inline(always))]
    pub fn dot(a: &[f32], b: &[f32]) -> f32 {
        let mut acc = [0.0f32; 8];
        let (ca, ra) = a.as_chunks::<8>();
        let (cb, rb) = b.as_chunks::<8>();
        for (x, y) in ca.iter().zip(cb) {
            for k in 0..8 {
                acc[k] += x[k] * y[k];
            }
        }
        let mut tail = 0.0f32;
        for (x, y) in ra.iter().zip(rb) {
            tail += x * y;
        }
        // The barrier keeps LLVM's SLP vectoriser from pairing lanes for the final sums,
        // which made it run the loop 2 lanes wide; with it the loop is one 4-wide (SSE) or
        // 8-wide (AVX) operation per chunk. Same arithmetic, same order, same bits.
        let acc = core::hint::black_box(acc);
        ((acc[0] + acc[4]) + (acc[2] + acc[6])) + ((acc[1] + acc[5]) + (acc[3] + acc[7])) + tail
    }

    /// `out = W x` for a binary `x` given by its active indices (ascending for bit-equality
    /// with [`dense`]): the sum of the active columns.
    #[cfg_attr(feature = "std", inline(always))]
    pub fn sparse(w: &[f32], active: &[u16], out: &mut [f32]) -> Result<(), Error> {
        out.fill(0.0);
        sparse_add(w, active, out)
    }

    /// `out += W x` for a binary `x` given by its active indices.
    ///
    /// Each output sees the additions in the order [`dense_add`] makes them, so the results
    /// are bit-identical to the dense product of the binary vector.
    #[cfg_attr(feature = "std", inline(always))]
    pub fn sparse_add(w: &[f32], active: &[u16], out: &mut [f32]) -> Result<(), Error> {
        let rows = out.len();
        if rows == 0 {
            return Ok(());
        }
        if rows == 1 {
            out[0] += sparse_dot(w, active)?;
            return Ok(());
        }
        let mut r0 = 0;
        while r0 + BLOCK <= rows {
            sparse_block::<BLOCK>(w, active, rows, r0, out)?;
            r0 += BLOCK;
        }
        while r0 + 4 <= rows {
            sparse_block::<4>(w, active, rows, r0, out)?;
            r0 += 4;
        }
        while r0 < rows {
            sparse_block::<1>(w, active, rows, r0, out)?;
            r0 += 1;
        }
        Ok(())
    }

    /// [`dot`] of `w` with the binary vector of `active` indices: the same eight lanes (by
    /// index modulo 8), the same tail and the same final order.
    fn sparse_dot(w: &[f32], active: &[u16]) -> Result<f32, Error> {
        let body = w.len() - w.len() % 8;
        let mut acc = [0.0f32; 8];
        let mut tail = 0.0f32;
        for &j in active {
            let j_usize = usize::from(j);
            let Some(&wj) = w.get(j_usize) else {
                return Err(Error::ActiveIndexOutOfRange {
                    index: j,
                    inputs: w.len(),
                });
            };
            if j_usize < body {
                acc[j_usize % 8] += wj;
            } else {
                tail += wj;
            }
        }
        Ok(
            ((acc[0] + acc[4]) + (acc[2] + acc[6]))
                + ((acc[1] + acc[5]) + (acc[3] + acc[7]))
                + tail,
        )
    }

    /// `tanh` in place ([`super::tanh`]).
    #[cfg_attr(feature = "std", inline(always))]
    pub fn tanh_in_place(x: &mut [f32]) {
        for v in x {
            *v = super::tanh(*v);
        }
    }

    /// ReLU in place (`max(x, 0)`, and `0` for `-0.0`).
    #[cfg_attr(feature = "std", inline(always))]
    pub fn relu_in_place(x: &mut [f32]) {
        for v in x {
            *v = if *v > 0.0 { *v } else { 0.0 };
        }
    }
}

/// `tanh(x)` as a rational function of odd degree 13 over even degree 6 on `[-7.9, 7.9]`
/// (the approximation Eigen and XLA use), `x` itself for `|x| < 0.0004`, `±1` beyond.
///
/// Only IEEE basic operations (`+ − × ÷`, compare) are used, each correctly rounded on
/// every target, so the result is the same bits on x86_64, wasm32 and thumbv7em — the
/// property `libm::tanhf` has too — but without branches on the value, so the compiler
/// vectorises a layer's activations. `libm::tanhf` costs about 9 ns a call here, more than a
/// whole student forward pass may take; this stays within a few ulp of it (tested). NaN
/// stays NaN.
#[cfg_attr(feature = "std", inline(always))]
#[must_use]
pub fn tanh(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_6e-3;
    const B4: f32 = 1.185_347_1e-4;
    const B6: f32 = 1.198_258_4e-6;
    // `clamp` keeps NaN as NaN.
    let c = x.clamp(-CLAMP, CLAMP);
    let x2 = c * c;
    let mut p = x2 * A13 + A11;
    p = x2 * p + A9;
    p = x2 * p + A7;
    p = x2 * p + A5;
    p = x2 * p + A3;
    p = x2 * p + A1;
    p *= c;
    let mut q = x2 * B6 + B4;
    q = x2 * q + B2;
    q = x2 * q + B0;
    let y = p / q;
    if x.abs() < 0.0004 { x } else { y }
}

/// Checks that a dense input has `expected` finite values.
pub(crate) fn check_dense(x: &[f32], expected: usize, what: &'static str) -> Result<(), Error> {
    if x.len() != expected {
        return Err(Error::InputLength {
            expected,
            found: x.len(),
        });
    }
    if x.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Error::NonFinite { what })
    }
}

/// A bias-free dense layer `y = W x` with `W ∈ R^{OUT × IN}`.
#[derive(Clone, PartialEq)]
pub struct Linear<const IN: usize, const OUT: usize> {
    w: SMatrix<f32, OUT, IN>,
}

impl<const IN: usize, const OUT: usize> core::fmt::Debug for Linear<IN, OUT> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "Linear<{IN}, {OUT}>")
    }
}

impl<const IN: usize, const OUT: usize> Default for Linear<IN, OUT> {
    fn default() -> Self {
        Self::ZERO
    }
}

impl<const IN: usize, const OUT: usize> Linear<IN, OUT> {
    /// The all-zero layer, usable in a `static` initialiser.
    pub const ZERO: Self = Linear {
        w: SMatrix::from_array_storage(ArrayStorage([[0.0; OUT]; IN])),
    };

    /// Wraps a weight matrix.
    #[must_use]
    pub const fn from_matrix(w: SMatrix<f32, OUT, IN>) -> Self {
        Linear { w }
    }

    /// The weight matrix.
    #[must_use]
    pub const fn matrix(&self) -> &SMatrix<f32, OUT, IN> {
        &self.w
    }

    /// The weight matrix, mutably.
    pub const fn matrix_mut(&mut self) -> &mut SMatrix<f32, OUT, IN> {
        &mut self.w
    }

    /// The weights in column-major order (`IN` columns of `OUT` values).
    #[must_use]
    pub fn as_slice(&self) -> &[f32] {
        self.w.as_slice()
    }

    /// The weights in column-major order, mutably.
    pub fn as_mut_slice(&mut self) -> &mut [f32] {
        self.w.as_mut_slice()
    }

    /// `out = W x` for a dense `x` of `IN` values.
    pub fn forward(&self, x: &[f32], out: &mut [f32; OUT]) -> Result<(), Error> {
        if x.len() != IN {
            return Err(Error::InputLength {
                expected: IN,
                found: x.len(),
            });
        }
        kernels::dense(self.as_slice(), x, out);
        Ok(())
    }

    /// `out = W x` for a binary `x` given by its active indices.
    pub fn forward_sparse(&self, active: &[u16], out: &mut [f32; OUT]) -> Result<(), Error> {
        kernels::sparse(self.as_slice(), active, out)
    }
}
