//! The memory-bound helpers of the fused TCN step: the thread split of elementwise passes,
//! deterministic column sums, and the target-window loss fused with the head's bias (the
//! matrix products are in [`super::gemm`]).
//!
//! Activations are channels-last, `[rows][channels]` with `rows = batch · time`, so a causal
//! tap is a contiguous slice of the row `shift` steps earlier and the head's rows need no
//! transpose.
//!
//! The loss would belong in burn-flex as a softmax-cross-entropy-with-bias kernel; it is kept
//! separate from the network code and tested on its own for that reason.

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
    rayon::scope(|scope| {
        let mut chunks = data.chunks_mut(per * unit).enumerate();
        // The first chunk on this thread, the others on new ones.
        let first = chunks.next();
        for (i, chunk) in chunks {
            let f = &f;
            scope.spawn(move |_| f(i * per, chunk));
        }
        if let Some((_, chunk)) = first {
            f(0, chunk);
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

/// Runs `f(crop, values)` on each crop of `crop_len` values of `data` (on every thread, in
/// whole crops), then, with `sums`, writes the column sums of the result (`cols` columns) there:
/// each crop summed in f64 in row order, the crops' sums added in crop order and rounded once,
/// so the result does not depend on the number of threads. The pass that computes a gradient
/// also sums its bias's gradient, while the crop is in cache.
pub(crate) fn crops_then_col_sums<F>(
    data: &mut [f32],
    crop_len: usize,
    cols: usize,
    sums: Option<&mut [f32]>,
    f: F,
) where
    F: Fn(usize, &mut [f32]) + Sync,
{
    let crops = data.len() / crop_len.max(1);
    let mut partial = vec![0f64; if sums.is_some() { crops * cols } else { 0 }];
    let want = sums.is_some();
    let run = |c0: usize, part: &mut [f32], acc: &mut [f64]| {
        for (i, crop) in part.chunks_exact_mut(crop_len).enumerate() {
            f(c0 + i, crop);
            if want {
                let a = &mut acc[i * cols..(i + 1) * cols];
                for row in crop.chunks_exact(cols) {
                    for (s, &v) in a.iter_mut().zip(row) {
                        *s += f64::from(v);
                    }
                }
            }
        }
    };
    let n = threads().clamp(1, crops.max(1));
    if n == 1 || data.len() < 1 << 16 {
        run(0, data, &mut partial);
    } else {
        let per = crops.div_ceil(n);
        let width = if want { per * cols } else { 0 };
        let mut accs: Vec<&mut [f64]> = if want {
            partial.chunks_mut(width).collect()
        } else {
            (0..n).map(|_| &mut [][..]).collect()
        };
        rayon::scope(|scope| {
            let run = &run;
            let mut chunks = data
                .chunks_mut(per * crop_len)
                .zip(accs.iter_mut())
                .enumerate();
            let first = chunks.next();
            for (t, (chunk, acc)) in chunks {
                scope.spawn(move |_| run(t * per, chunk, acc));
            }
            if let Some((_, (chunk, acc))) = first {
                run(0, chunk, acc);
            }
        });
    }
    if let Some(sums) = sums {
        let mut total = vec![0f64; cols];
        for crop in partial.chunks_exact(cols) {
            for (t, &v) in total.iter_mut().zip(crop) {
                *t += v;
            }
        }
        for (o, t) in sums.iter_mut().zip(total) {
            *o = t as f32;
        }
    }
}

/// Rows per unit of work of [`head_loss`]; blocks are summed in order whatever the threads.
#[cfg(test)]
const LOSS_BLOCK_ROWS: usize = 8192;

/// Loss sum and count of a batch, from [`head_loss`].
#[cfg(test)]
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
/// separate bias pass and its bias gradient no separate reduction. The fused step runs
/// [`loss_block`] tile by tile instead; this whole-batch form is the reference the tests check
/// it against.
#[cfg(test)]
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
    rayon::scope(|scope| {
        let mut zs = z.chunks_mut(per_thread * block_rows * classes);
        let mut ys = targets.chunks(per_thread * block_rows);
        for (part_sums, part_dbs) in sums.chunks_mut(per_thread).zip(dbs.chunks_mut(per_thread)) {
            let (Some(zt), Some(yt)) = (zs.next(), ys.next()) else {
                break;
            };
            scope.spawn(move |_| {
                let zb = zt.chunks_mut(block_rows * classes);
                let yb = yt.chunks(block_rows);
                let mut scratch = Vec::new();
                for (((s, db), zb), yb) in part_sums.iter_mut().zip(part_dbs).zip(zb).zip(yb) {
                    *s = loss_tile(zb, width, yb, bias, classes, scale, db, &mut scratch);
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

/// The loss of [`head_loss`] over whole head rows of `z` (row width `bias.len()`), in place;
/// returns the loss sum and adds the bias gradient into `db`.
pub(crate) fn loss_block(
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

/// `ln 2` split in two for the range reductions of [`exp_neg`] and [`ln_pos`] (Cephes).
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;

/// `exp(x)` for `x <= 0` (clamped at −87, where it is below 2⁻¹²⁵), Cephes' `expf`
/// polynomial: within 2 ulp of libm's, in plain arithmetic LLVM vectorises across lanes.
#[inline(always)]
fn exp_neg(x: f32) -> f32 {
    let x = fmax(x, -87.0);
    let n = (x * std::f32::consts::LOG2_E).round_ties_even();
    let r = x - n * LN2_HI - n * LN2_LO;
    let mut p = 1.987_569_1e-4f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5;
    let y = p * r * r + r + 1.0;
    // 2ⁿ from the integer-valued n without a (saturating, hence scalar) float-to-int cast:
    // adding 1.5·2²³ puts n in the low mantissa bits.
    let n_bits = (n + 12_582_912.0).to_bits().wrapping_sub(0x4b40_0000);
    y * f32::from_bits(n_bits.wrapping_add(127) << 23)
}

/// `max(a, b)` as a compare and select (no NaN handling, which `f32::max`'s costs a scalar
/// fallback in vector code); the loss's inputs are finite.
#[inline(always)]
fn fmax(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// `ln(x)` for a positive normal `x`, Cephes' `logf` polynomial (branch-free).
#[inline(always)]
fn ln_pos(x: f32) -> f32 {
    let bits = x.to_bits();
    let mut e = ((bits >> 23) & 0xff) as i32 - 126;
    let mut m = f32::from_bits((bits & 0x007f_ffff) | 0x3f00_0000);
    let small = m < std::f32::consts::FRAC_1_SQRT_2;
    e -= i32::from(small);
    m = if small { m + m - 1.0 } else { m - 1.0 };
    let z = m * m;
    let mut y = 7.037_683_6e-2f32;
    y = y * m - 1.151_461e-1;
    y = y * m + 1.167_699_9e-1;
    y = y * m - 1.242_014_1e-1;
    y = y * m + 1.424_932_3e-1;
    y = y * m - 1.666_805_8e-1;
    y = y * m + 2.000_071_4e-1;
    y = y * m - 2.499_999_4e-1;
    y = y * m + 3.333_333e-1;
    y = y * m * z;
    let ef = e as f32;
    y += ef * LN2_LO;
    y -= 0.5 * z;
    m + y + ef * LN2_HI
}

/// One target of three classes (`z` with the bias added): the loss and, in `z`, the gradient
/// `(softmax − onehot) · scale`; zeros and no loss without a target.
#[inline(always)]
fn target3(z: &mut [f32; 3], y: i8, scale: f32) -> f32 {
    let m = fmax(fmax(z[0], z[1]), z[2]);
    let e = [exp_neg(z[0] - m), exp_neg(z[1] - m), exp_neg(z[2] - m)];
    let total = e[0] + e[1] + e[2];
    let zt = match y {
        0 => z[0],
        1 => z[1],
        _ => z[2],
    };
    let loss = if y >= 0 { m + ln_pos(total) - zt } else { 0.0 };
    let inv = if y >= 0 { scale / total } else { 0.0 };
    for (c, (g, &ec)) in z.iter_mut().zip(&e).enumerate() {
        let hit = if y >= 0 && y as usize == c {
            scale
        } else {
            0.0
        };
        *g = ec * inv - hit;
    }
    loss
}

/// [`loss_block`] for three classes over one head row, eight targets at a time; the bias
/// gradient is added into `db` (f32, one tile's worth).
#[inline(always)]
// The lane index addresses several arrays at once: index loops read clearer here.
#[allow(clippy::needless_range_loop)]
fn loss_row3(row: &mut [f32], ys: &[i8], bias: &[f32], scale: f32, db: &mut [f32]) -> f64 {
    let mut sum = 0f64;
    let full = ys.len() / 8 * 8;
    for q0 in (0..full).step_by(8) {
        let zr = &mut row[q0 * 3..q0 * 3 + 24];
        let br = &bias[q0 * 3..q0 * 3 + 24];
        let dr = &mut db[q0 * 3..q0 * 3 + 24];
        let yr = &ys[q0..q0 + 8];
        // Eight targets in lanes (classes apart), so that every step below is one vector op.
        let mut a = [[0f32; 8]; 3];
        for (l, (zl, bl)) in zr.chunks_exact(3).zip(br.chunks_exact(3)).enumerate() {
            for c in 0..3 {
                a[c][l] = zl[c] + bl[c];
            }
        }
        // Plain loops: closures (`array::from_fn`) would not inherit the vector context.
        let mut m = [0f32; 8];
        let mut e = [[0f32; 8]; 3];
        let mut total = [0f32; 8];
        let mut ln = [0f32; 8];
        let mut y = [0i32; 8];
        for l in 0..8 {
            m[l] = fmax(fmax(a[0][l], a[1][l]), a[2][l]);
        }
        for c in 0..3 {
            for l in 0..8 {
                e[c][l] = exp_neg(a[c][l] - m[l]);
            }
        }
        for l in 0..8 {
            total[l] = e[0][l] + e[1][l] + e[2][l];
            ln[l] = ln_pos(total[l]);
            y[l] = i32::from(yr[l]);
        }
        let mut loss = [0f32; 8];
        let mut inv = [0f32; 8];
        for l in 0..8 {
            let zt = if y[l] == 0 {
                a[0][l]
            } else if y[l] == 1 {
                a[1][l]
            } else {
                a[2][l]
            };
            let valid = y[l] >= 0;
            loss[l] = if valid { m[l] + ln[l] - zt } else { 0.0 };
            inv[l] = if valid { scale / total[l] } else { 0.0 };
        }
        let mut g = [[0f32; 8]; 3];
        for (c, gc) in g.iter_mut().enumerate() {
            for l in 0..8 {
                let hit = if y[l] == c as i32 { scale } else { 0.0 };
                gc[l] = e[c][l] * inv[l] - hit;
            }
        }
        for (l, (zl, dl)) in zr
            .chunks_exact_mut(3)
            .zip(dr.chunks_exact_mut(3))
            .enumerate()
        {
            for c in 0..3 {
                zl[c] = g[c][l];
                dl[c] += g[c][l];
            }
        }
        for &v in &loss {
            sum += f64::from(v);
        }
    }
    for q in full..ys.len() {
        let zr = &mut row[q * 3..q * 3 + 3];
        let mut z = [
            zr[0] + bias[q * 3],
            zr[1] + bias[q * 3 + 1],
            zr[2] + bias[q * 3 + 2],
        ];
        sum += f64::from(target3(&mut z, ys[q], scale));
        zr.copy_from_slice(&z);
        for c in 0..3 {
            db[q * 3 + c] += z[c];
        }
    }
    sum
}

struct LossTile<'a> {
    z: &'a mut [f32],
    stride: usize,
    ys: &'a [i8],
    bias: &'a [f32],
    classes: usize,
    scale: f32,
    db: &'a mut [f64],
    scratch: &'a mut Vec<f32>,
}

impl crate::simd::Op for LossTile<'_> {
    type Out = f64;
    #[inline(always)]
    fn run<L: crate::simd::Fused>(self, _l: L) -> f64 {
        let width = self.bias.len();
        let per_row = width / self.classes;
        let mut sum = 0f64;
        if self.classes == 3 {
            self.scratch.clear();
            self.scratch.resize(width, 0.0);
            for (zr, yr) in self
                .z
                .chunks_exact_mut(self.stride)
                .zip(self.ys.chunks_exact(per_row))
            {
                sum += loss_row3(&mut zr[..width], yr, self.bias, self.scale, self.scratch);
            }
            for (d, &v) in self.db.iter_mut().zip(self.scratch.iter()) {
                *d += f64::from(v);
            }
        } else {
            for (zr, yr) in self
                .z
                .chunks_exact_mut(self.stride)
                .zip(self.ys.chunks_exact(per_row))
            {
                sum += loss_block(
                    &mut zr[..width],
                    yr,
                    self.bias,
                    self.classes,
                    self.scale,
                    self.db,
                );
            }
        }
        sum
    }
}

/// The loss over a tile of head rows (`z` rows of `stride` values, the first `bias.len()` of
/// them logits without the bias), in place as [`loss_block`] does; the bias gradient is added
/// into `db`. Three classes take a vectorised path (polynomial exp and ln, the tile's bias
/// gradient summed in f32 before it joins `db`). Returns the loss sum.
#[allow(clippy::too_many_arguments)]
pub(crate) fn loss_tile(
    z: &mut [f32],
    stride: usize,
    ys: &[i8],
    bias: &[f32],
    classes: usize,
    scale: f32,
    db: &mut [f64],
    scratch: &mut Vec<f32>,
) -> f64 {
    crate::simd::dispatch(LossTile {
        z,
        stride,
        ys,
        bias,
        classes,
        scale,
        db,
        scratch,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::init::ModelRng;
    use crate::loss::window_cross_entropy;
    use crate::testutil::{max_diff, random};
    use rand::{Rng, SeedableRng};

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
        let d = max_diff(&ours, &g);
        assert!(d < 1e-7, "gradients differ by {d}");
        for (i, &v) in db.iter().enumerate() {
            let want: f32 = g.iter().skip(i).step_by(width).sum();
            assert!((v - want).abs() < 1e-5, "bias {i}: {v} vs {want}");
        }
    }

    #[test]
    fn the_vector_loss_over_padded_rows_equals_the_reference_loss() {
        // 21 offsets: two runs of eight targets and five on their own per row; rows padded
        // from 63 to 64 values, as the fused head stores them. Logits far apart (up to ±30)
        // reach deep into exp's range.
        let mut rng = ModelRng::seed_from_u64(8);
        let (classes, offsets, steps, stride) = (3, 21, 301, 64);
        let width = classes * offsets;
        let bias = random(width, &mut rng);
        let z: Vec<f32> = (0..steps * width)
            .map(|_| 30.0 * rng.random_range(-1.0f32..1.0))
            .collect();
        let targets: Vec<i8> = (0..steps * offsets)
            .map(|_| rng.random_range(-1i8..3))
            .collect();
        let with_bias: Vec<f32> = z
            .iter()
            .enumerate()
            .map(|(i, v)| v + bias[i % width])
            .collect();
        let reference = window_cross_entropy(&with_bias, &targets, classes, true);
        let scale = 1.0 / reference.count as f32;
        let mut padded = vec![f32::NAN; steps * stride];
        for (dst, src) in padded.chunks_exact_mut(stride).zip(z.chunks_exact(width)) {
            dst[..width].copy_from_slice(src);
        }
        let mut db = vec![0f64; width];
        let mut scratch = Vec::new();
        let sum = loss_tile(
            &mut padded,
            stride,
            &targets,
            &bias,
            classes,
            scale,
            &mut db,
            &mut scratch,
        );
        assert!(
            (sum - reference.sum).abs() < 1e-5 * reference.sum.abs(),
            "{sum} vs {}",
            reference.sum
        );
        let g = reference.grad.expect("asked for");
        for (row, (got, want)) in padded
            .chunks_exact(stride)
            .zip(g.chunks_exact(width))
            .enumerate()
        {
            let d = max_diff(&got[..width], want);
            assert!(d < 1e-5 * scale, "row {row}: gradients differ by {d}");
            assert!(got[width].is_nan(), "the padding is not touched");
        }
        for (i, &v) in db.iter().enumerate() {
            let want: f32 = g.iter().skip(i).step_by(width).sum();
            assert!((v as f32 - want).abs() < 1e-6, "bias {i}: {v} vs {want}");
        }
    }
}
