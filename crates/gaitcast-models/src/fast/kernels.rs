//! The plain-buffer kernels of the fused TCN step: matrix products on burn-flex, the dilated
//! causal im2col and its adjoint, and the target-window loss fused with the head's bias.
//!
//! Activations are channels-last, `[rows][channels]` with `rows = batch · time`, so a causal
//! tap is a contiguous slice of the row `shift` steps earlier and the head's rows need no
//! transpose. The products go through burn-flex's `matmul` on plain (non-autodiff) tensors:
//! it calls the `gemm` crate (runtime-dispatched AVX2/AVX-512 microkernels, rayon across
//! threads) with the operands' strides, so a transposed operand is a view, not a copy, and the
//! workspace keeps `unsafe_code = "forbid"`. The buffers are moved into the tensors and taken
//! back out, so a product copies nothing but its result.
//!
//! These would belong in burn-flex as a fused causal conv1d (channels-last im2col) and a
//! softmax-cross-entropy-with-bias kernel; they are kept separate from the network code and
//! tested on their own for that reason.

use burn::prelude::*;

/// A row-major matrix operand: its buffer and `[rows, cols]` as stored.
pub(crate) struct Mat<'a> {
    pub data: &'a mut Vec<f32>,
    pub rows: usize,
    pub cols: usize,
    /// Use the transpose of the stored matrix.
    pub t: bool,
}

impl<'a> Mat<'a> {
    pub fn new(data: &'a mut Vec<f32>, rows: usize, cols: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            t: false,
        }
    }

    pub fn t(data: &'a mut Vec<f32>, rows: usize, cols: usize) -> Self {
        Self {
            data,
            rows,
            cols,
            t: true,
        }
    }

    /// `[rows, cols]` of the operand as used.
    fn dims(&self) -> [usize; 2] {
        if self.t {
            [self.cols, self.rows]
        } else {
            [self.rows, self.cols]
        }
    }
}

/// Lends `m`'s buffer to a tensor (no copy), transposed as asked.
fn lend(m: &mut Mat<'_>, device: &Device) -> Tensor<2> {
    assert_eq!(
        m.data.len(),
        m.rows * m.cols,
        "matrix buffer of {} for [{}, {}]",
        m.data.len(),
        m.rows,
        m.cols
    );
    let data = std::mem::take(m.data);
    let t = Tensor::<2>::from_data(TensorData::new(data, [m.rows, m.cols]), device);
    if m.t { t.transpose() } else { t }
}

/// Takes a tensor's buffer back (no copy when the tensor is the only owner and contiguous).
fn take_back(t: Tensor<2>) -> Vec<f32> {
    t.into_data()
        .try_into_vec::<f32>()
        .expect("an f32 tensor built from f32 data")
}

/// `a · b` (each possibly transposed); the operands' buffers are returned to them.
pub(crate) fn matmul(device: &Device, mut a: Mat<'_>, mut b: Mat<'_>) -> Vec<f32> {
    let [m, k] = a.dims();
    let [k2, n] = b.dims();
    assert_eq!(k, k2, "matmul: inner dimensions {k} and {k2}");
    let ta = lend(&mut a, device);
    let tb = lend(&mut b, device);
    let out = ta.clone().matmul(tb.clone());
    // Undo the transposes so the buffers come back in their stored layout.
    *a.data = take_back(if a.t { ta.transpose() } else { ta });
    *b.data = take_back(if b.t { tb.transpose() } else { tb });
    let out = take_back(out);
    debug_assert_eq!(out.len(), m * n);
    out
}

/// Worker threads for the memory-bound passes: `RAYON_NUM_THREADS` when set (the cap burn's
/// pool and the GEMMs obey), else the machine's parallelism.
pub(crate) fn threads() -> usize {
    std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Runs `f(first_unit, chunk)` over `data` cut into about equal runs of whole units of
/// `unit` values, one per thread. Every element is computed on its own, so the result does not
/// depend on the number of threads.
pub(crate) fn par_units<F>(data: &mut [f32], unit: usize, f: F)
where
    F: Fn(usize, &mut [f32]) + Sync,
{
    let units = data.len() / unit.max(1);
    let n = threads().clamp(1, units.max(1));
    // Below ~64k values a thread costs more than it saves.
    if n == 1 || data.len() < 1 << 16 {
        f(0, data);
        return;
    }
    let per = units.div_ceil(n);
    std::thread::scope(|scope| {
        for (i, chunk) in data.chunks_mut(per * unit).enumerate() {
            let f = &f;
            scope.spawn(move || f(i * per, chunk));
        }
    });
}

/// The causal taps of a dilated convolution over crops of `time` steps: row `r = b·time + t`
/// of the result holds, for each tap `j` in `0..k`, the `c` channels of input row
/// `r − (k−1−j)·d` (zeros when that step lies before the crop's start). Layout
/// `[rows][k][c]`, written into `out` (resized).
pub(crate) fn im2col(x: &[f32], time: usize, c: usize, k: usize, d: usize, out: &mut Vec<f32>) {
    let rows = x.len() / c;
    let ck = c * k;
    out.clear();
    out.resize(rows * ck, 0.0);
    par_units(out, ck, |r0, part| {
        for (i, dst) in part.chunks_exact_mut(ck).enumerate() {
            let r = r0 + i;
            let t = r % time;
            for j in 0..k {
                let shift = (k - 1 - j) * d;
                if t >= shift {
                    let src = (r - shift) * c;
                    dst[j * c..(j + 1) * c].copy_from_slice(&x[src..src + c]);
                }
            }
        }
    });
}

/// The adjoint of [`im2col`]: adds each tap's column block back onto the row it was read from.
/// `dx` is overwritten (`rows × c`). Crops are independent, so threads split at crop bounds.
pub(crate) fn col2im(dcol: &[f32], time: usize, c: usize, k: usize, d: usize, dx: &mut Vec<f32>) {
    let ck = c * k;
    let rows = dcol.len() / ck;
    dx.clear();
    dx.resize(rows * c, 0.0);
    par_units(dx, time * c, |crop0, part| {
        let r0 = crop0 * time;
        for local in 0..part.len() / c {
            let r = r0 + local;
            let t = r % time;
            let src = &dcol[r * ck..(r + 1) * ck];
            for j in 0..k {
                let shift = (k - 1 - j) * d;
                if t >= shift {
                    let dst = &mut part[(local - shift) * c..(local - shift + 1) * c];
                    for (o, &g) in dst.iter_mut().zip(&src[j * c..(j + 1) * c]) {
                        *o += g;
                    }
                }
            }
        }
    });
}

/// Column sums of a `[rows][cols]` matrix, accumulated in f64 in row order (deterministic).
pub(crate) fn col_sums(m: &[f32], cols: usize, out: &mut [f32]) {
    let mut acc = vec![0f64; cols];
    for row in m.chunks_exact(cols) {
        for (a, &v) in acc.iter_mut().zip(row) {
            *a += f64::from(v);
        }
    }
    for (o, a) in out.iter_mut().zip(acc) {
        *o = a as f32;
    }
}

/// Rows per unit of work of [`head_loss`]; blocks are summed in order whatever the threads.
const LOSS_BLOCK_ROWS: usize = 8192;

/// Loss sum and count of a batch, from [`head_loss`].
pub(crate) struct HeadLoss {
    pub sum: f64,
    pub count: usize,
}

/// The target-window cross-entropy over `z + bias` (rows of `classes` logits, `bias` repeating
/// every `bias.len()` values), with `z` overwritten by the gradient of the mean,
/// `(softmax − onehot) / count` (0 on rows without a target), and `dbias` by its column sums.
///
/// The same arithmetic as [`crate::loss::window_cross_entropy`], but in place (the logits are
/// never held twice) and with the head's bias folded in, so the head's product needs no
/// separate bias pass and its bias gradient no separate reduction.
pub(crate) fn head_loss(
    z: &mut [f32],
    bias: &[f32],
    targets: &[i8],
    classes: usize,
    dbias: &mut [f32],
) -> HeadLoss {
    let width = bias.len();
    assert!(
        classes > 0 && width.is_multiple_of(classes),
        "bias of whole rows"
    );
    assert_eq!(z.len(), targets.len() * classes, "one target per row");
    assert!(z.len().is_multiple_of(width), "whole head rows");
    let count = targets.iter().filter(|&&y| y >= 0).count();
    let scale = if count == 0 { 0.0 } else { 1.0 / count as f32 };
    let per_head_row = width / classes;
    // Blocks of whole head rows, so every block's bias gradient lines up with `bias`.
    let block_rows = LOSS_BLOCK_ROWS.div_ceil(per_head_row) * per_head_row;
    let blocks = targets.len().div_ceil(block_rows);
    let mut sums = vec![0f64; blocks];
    let mut dbs = vec![vec![0f64; width]; blocks];
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, blocks.max(1));
    let per_thread = blocks.div_ceil(threads).max(1);
    std::thread::scope(|scope| {
        let mut zs = z.chunks_mut(per_thread * block_rows * classes);
        let mut ys = targets.chunks(per_thread * block_rows);
        for (part_sums, part_dbs) in sums.chunks_mut(per_thread).zip(dbs.chunks_mut(per_thread)) {
            let (Some(zt), Some(yt)) = (zs.next(), ys.next()) else {
                break;
            };
            scope.spawn(move || {
                let zb = zt.chunks_mut(block_rows * classes);
                let yb = yt.chunks(block_rows);
                for (((s, db), zb), yb) in part_sums.iter_mut().zip(part_dbs).zip(zb).zip(yb) {
                    *s = loss_block(zb, yb, bias, classes, scale, db);
                }
            });
        }
    });
    let mut acc = vec![0f64; width];
    for db in &dbs {
        for (a, &v) in acc.iter_mut().zip(db) {
            *a += v;
        }
    }
    for (o, a) in dbias.iter_mut().zip(acc) {
        *o = a as f32;
    }
    HeadLoss {
        sum: sums.iter().sum(),
        count,
    }
}

fn loss_block(
    z: &mut [f32],
    y: &[i8],
    bias: &[f32],
    classes: usize,
    scale: f32,
    db: &mut [f64],
) -> f64 {
    let width = bias.len();
    let mut sum = 0f64;
    let mut e = vec![0f32; classes];
    for (head_row, ys) in z.chunks_exact_mut(width).zip(y.chunks(width / classes)) {
        for (i, (row, &target)) in head_row.chunks_exact_mut(classes).zip(ys).enumerate() {
            if target < 0 {
                row.fill(0.0);
                continue;
            }
            let b = &bias[i * classes..(i + 1) * classes];
            let mut max = f32::NEG_INFINITY;
            for (v, &bv) in row.iter_mut().zip(b) {
                *v += bv;
                max = max.max(*v);
            }
            let mut total = 0f32;
            for (ec, &v) in e.iter_mut().zip(row.iter()) {
                *ec = (v - max).exp();
                total += *ec;
            }
            let target = target as usize;
            sum += f64::from(max + total.ln() - row[target]);
            let inv = scale / total;
            for (gc, &ec) in row.iter_mut().zip(&e) {
                *gc = ec * inv;
            }
            row[target] -= scale;
            for (d, &g) in db[i * classes..(i + 1) * classes]
                .iter_mut()
                .zip(row.iter())
            {
                *d += f64::from(g);
            }
        }
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::init::ModelRng;
    use crate::loss::window_cross_entropy;
    use rand::{Rng, SeedableRng};

    fn random(n: usize, rng: &mut ModelRng) -> Vec<f32> {
        (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()
    }

    #[test]
    fn matmul_of_every_transpose_matches_the_naive_product() {
        let device = Device::flex();
        let mut rng = ModelRng::seed_from_u64(4);
        let (m, k, n) = (37, 19, 23);
        let a = random(m * k, &mut rng);
        let b = random(k * n, &mut rng);
        let naive: Vec<f32> = (0..m * n)
            .map(|i| (0..k).map(|p| a[i / n * k + p] * b[p * n + i % n]).sum())
            .collect();
        let transpose = |v: &[f32], r: usize, c: usize| -> Vec<f32> {
            (0..r * c).map(|i| v[(i % r) * c + i / r]).collect()
        };
        for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
            let mut av = if ta { transpose(&a, m, k) } else { a.clone() };
            let mut bv = if tb { transpose(&b, k, n) } else { b.clone() };
            let (a0, b0) = (av.clone(), bv.clone());
            let am = if ta {
                Mat::t(&mut av, k, m)
            } else {
                Mat::new(&mut av, m, k)
            };
            let bm = if tb {
                Mat::t(&mut bv, n, k)
            } else {
                Mat::new(&mut bv, k, n)
            };
            let out = matmul(&device, am, bm);
            let d = out
                .iter()
                .zip(&naive)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f32::max);
            assert!(d < 1e-5, "transposes {ta} {tb}: off by {d}");
            assert_eq!((av, bv), (a0, b0), "operands handed back unchanged");
        }
    }

    #[test]
    fn col2im_is_the_adjoint_of_im2col() {
        // <im2col(x), y> = <x, col2im(y)> for random x, y: the two are transposes.
        let mut rng = ModelRng::seed_from_u64(5);
        let (time, c, k, d) = (11, 3, 4, 2);
        let rows = 2 * time;
        let x = random(rows * c, &mut rng);
        let y = random(rows * c * k, &mut rng);
        let mut col = Vec::new();
        im2col(&x, time, c, k, d, &mut col);
        let mut back = Vec::new();
        col2im(&y, time, c, k, d, &mut back);
        let lhs: f64 = col.iter().zip(&y).map(|(a, b)| f64::from(a * b)).sum();
        let rhs: f64 = x.iter().zip(&back).map(|(a, b)| f64::from(a * b)).sum();
        assert!((lhs - rhs).abs() < 1e-4, "{lhs} vs {rhs}");
        // The last tap is the row itself; the first reaches (k−1)·d back, within the crop.
        assert_eq!(&col[(k - 1) * c..k * c], &x[0..c]);
        let r = time + 7; // step 7 of crop 1
        assert_eq!(
            &col[r * c * k..r * c * k + c],
            &x[(r - 6) * c..(r - 6) * c + c]
        );
        let r0 = time + 5; // step 5 of crop 1: 6 back is before the crop, zeros
        assert!(col[r0 * c * k..r0 * c * k + c].iter().all(|&v| v == 0.0));
    }

    #[test]
    fn threaded_im2col_and_col2im_equal_the_plain_loops() {
        // Large enough for par_units to split across threads.
        let mut rng = ModelRng::seed_from_u64(7);
        let (crops, time, c, k, d) = (5, 300, 16, 5, 4);
        let rows = crops * time;
        let x = random(rows * c, &mut rng);
        let mut col = Vec::new();
        im2col(&x, time, c, k, d, &mut col);
        let mut want = vec![0f32; rows * c * k];
        for r in 0..rows {
            for j in 0..k {
                let shift = (k - 1 - j) * d;
                if r % time >= shift {
                    for ch in 0..c {
                        want[(r * k + j) * c + ch] = x[(r - shift) * c + ch];
                    }
                }
            }
        }
        assert_eq!(col, want);
        let mut dx = Vec::new();
        col2im(&want, time, c, k, d, &mut dx);
        let mut back = vec![0f32; rows * c];
        for r in 0..rows {
            for j in 0..k {
                let shift = (k - 1 - j) * d;
                if r % time >= shift {
                    for ch in 0..c {
                        back[(r - shift) * c + ch] += want[(r * k + j) * c + ch];
                    }
                }
            }
        }
        assert_eq!(dx, back);
    }

    #[test]
    fn head_loss_equals_the_reference_loss_with_the_bias_added() {
        let mut rng = ModelRng::seed_from_u64(6);
        let (classes, offsets, steps) = (3, 5, 4001);
        let width = classes * offsets;
        let bias = random(width, &mut rng);
        let z = random(steps * width, &mut rng);
        let targets: Vec<i8> = (0..steps * offsets)
            .map(|_| rng.random_range(-1i8..3))
            .collect();
        let with_bias: Vec<f32> = z
            .iter()
            .enumerate()
            .map(|(i, v)| v + bias[i % width])
            .collect();
        let reference = window_cross_entropy(&with_bias, &targets, classes, true);
        let mut ours = z.clone();
        let mut db = vec![0f32; width];
        let got = head_loss(&mut ours, &bias, &targets, classes, &mut db);
        assert_eq!(got.count, reference.count);
        assert!((got.sum - reference.sum).abs() < 1e-6 * reference.sum.abs().max(1.0));
        let g = reference.grad.expect("asked for");
        let d = ours
            .iter()
            .zip(&g)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(d < 1e-7, "gradients differ by {d}");
        for (i, &v) in db.iter().enumerate() {
            let want: f32 = g.iter().skip(i).step_by(width).sum();
            assert!((v - want).abs() < 1e-5, "bias {i}: {v} vs {want}");
        }
    }
}
