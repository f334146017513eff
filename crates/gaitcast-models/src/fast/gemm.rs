//! Register-blocked f32 matrix products for the fused TCN step, written into buffers the
//! caller keeps across steps, in safe code that runs with AVX2+FMA where the CPU has them.
//!
//! burn-flex's `matmul` allocates a fresh output per product (at the TCN's shapes a 24 MB
//! logits buffer whose pages the kernel clears every step) and needs its operands as tensors;
//! the workspace forbids `unsafe_code`, so the `gemm` crate's raw-pointer API is out of
//! reach. These products are small in two of their three dimensions (16–64 channels, 5 taps,
//! 363 head outputs), so a plain register-blocked kernel without packing suffices: a
//! micro-tile of up to [`MR`] rows × 16 columns lives in twelve 8-lane registers while the
//! inner dimension streams through, B's rows (at most a few hundred kB) stay in L2.
//!
//! Two forms, both accumulating every output element in one fixed order (segment, then inner
//! index; crop pairs in order), so the result does not depend on the tiling or the number of
//! threads, and a seed fixes a training bit for bit:
//!
//! - [`rows_product`]: `C[m×n] (+)= A·B` where row `r` of A is the concatenation of
//!   `segments` slices a [`RowSource`] hands out (a dense matrix, or the taps of a dilated
//!   causal convolution read straight from its input, zeros before a crop's start: no im2col).
//! - [`tn_block`]: `C[i][j] (+)= Σ_pairs Σ_p A[a0+p][i] · B[b0+p][j]`, the transposed-A
//!   product of weight gradients, summed over (A row, B row, length) pairs (one per crop, the
//!   tap's shift between them).
//!
//! Vectorisation goes through [`crate::simd`]: [`dispatch`] runs an [`Op`] on AVX2+FMA when the
//! CPU has them, else on plain 8-value arrays with the same fused arithmetic ([`Fused`] lanes),
//! so both paths give identical bits. No global `target-cpu` flag is needed.

use std::array;

use crate::simd::{Fused, Op, dispatch};

/// Output columns of a micro-tile: two 8-lane vectors.
pub(crate) const NR: usize = 16;
/// Output rows of a micro-tile (12 accumulators + 2 B vectors + 1 broadcast = 15 registers).
pub(crate) const MR: usize = 6;
/// Inner rows per sweep of [`tn_block`]'s tiles.
const TN_RUN: usize = 64;

#[inline(always)]
fn v8(s: &[f32]) -> &[f32; 8] {
    s.first_chunk::<8>().expect("8 lanes")
}

#[inline(always)]
fn v8_mut(s: &mut [f32]) -> &mut [f32; 8] {
    s.first_chunk_mut::<8>().expect("8 lanes")
}

/// Where row `r` of A comes from in [`rows_product`]: `segments` slices of `seg_len` values
/// each, concatenated (B has `segments · seg_len` rows).
pub(crate) trait RowSource: Sync {
    /// `(segments, seg_len)`.
    fn shape(&self) -> (usize, usize);
    /// Segment `s` of row `r`, at least `seg_len` values.
    fn seg(&self, r: usize, s: usize) -> &[f32];
    /// Segment `s` of rows `r0..r0 + M`.
    #[inline(always)]
    fn strip<const M: usize>(&self, r0: usize, s: usize) -> [&[f32]; M] {
        array::from_fn(|i| self.seg(r0 + i, s))
    }
}

/// A dense row-major `[rows][k]` matrix.
pub(crate) struct Dense<'a> {
    pub a: &'a [f32],
    pub k: usize,
}

impl RowSource for Dense<'_> {
    #[inline(always)]
    fn shape(&self) -> (usize, usize) {
        (1, self.k)
    }
    #[inline(always)]
    fn seg(&self, r: usize, _s: usize) -> &[f32] {
        &self.a[r * self.k..(r + 1) * self.k]
    }
}

/// The taps of a dilated convolution over channels-last crops of `time` rows, read from its
/// input `x` (`[rows][c]`): segment `j` of row `r` is input row `r − shift(j)` when that lies in
/// the same crop, else zeros, where `shift(j) = (k − 1 − j)·d` (`causal`), or row
/// `r + shift(j)` (the adjoint, for the input gradient: `causal = false`).
pub(crate) struct Taps<'a> {
    pub x: &'a [f32],
    pub c: usize,
    pub time: usize,
    pub k: usize,
    pub d: usize,
    pub causal: bool,
    pub zeros: &'a [f32],
}

impl RowSource for Taps<'_> {
    #[inline(always)]
    fn shape(&self) -> (usize, usize) {
        (self.k, self.c)
    }
    #[inline(always)]
    fn seg(&self, r: usize, j: usize) -> &[f32] {
        let shift = (self.k - 1 - j) * self.d;
        let t = r % self.time;
        let src = if self.causal {
            (t >= shift).then(|| r - shift)
        } else {
            (t + shift < self.time).then(|| r + shift)
        };
        match src {
            Some(s) => &self.x[s * self.c..(s + 1) * self.c],
            None => &self.zeros[..self.c],
        }
    }
    /// One division for the strip: the rows' steps follow from the first's.
    #[inline(always)]
    fn strip<const M: usize>(&self, r0: usize, j: usize) -> [&[f32]; M] {
        let shift = (self.k - 1 - j) * self.d;
        let t0 = r0 % self.time;
        array::from_fn(|i| {
            let mut t = t0 + i;
            while t >= self.time {
                t -= self.time;
            }
            let r = r0 + i;
            let src = if self.causal {
                (t >= shift).then(|| r - shift)
            } else {
                (t + shift < self.time).then(|| r + shift)
            };
            match src {
                Some(s) => &self.x[s * self.c..(s + 1) * self.c],
                None => &self.zeros[..self.c],
            }
        })
    }
}

/// One micro-tile of [`rows_block`]: `M` rows of C (`c` starts at the first one's first value,
/// row stride `n`), columns `j0..j0+8·NV`; A's values for those rows packed as `[q][i]`
/// (`q` over every segment's values in order), B `[q][n]`.
#[inline(always)]
// Lane and row indices address several arrays at once: index loops read clearer here.
#[allow(clippy::needless_range_loop)]
fn rows_tile<L: Fused, const M: usize, const NV: usize>(
    l: L,
    packed: &[f32],
    b: &[f32],
    n: usize,
    j0: usize,
    c: &mut [f32],
    accumulate: bool,
) {
    let mut acc = [[l.zero(); NV]; M];
    if accumulate {
        for (i, row) in acc.iter_mut().enumerate() {
            for (v, a) in row.iter_mut().enumerate() {
                *a = l.load(v8(&c[i * n + j0 + 8 * v..]));
            }
        }
    }
    for (ap, brow) in packed.chunks_exact(M).zip(b.chunks_exact(n)) {
        let brow = &brow[j0..j0 + 8 * NV];
        let bv: [L::V; NV] = array::from_fn(|v| l.load(v8(&brow[8 * v..])));
        for i in 0..M {
            let av = l.splat(ap[i]);
            for v in 0..NV {
                acc[i][v] = l.madd(av, bv[v], acc[i][v]);
            }
        }
    }
    for (i, row) in acc.iter().enumerate() {
        for (v, a) in row.iter().enumerate() {
            l.store(*a, v8_mut(&mut c[i * n + j0 + 8 * v..]));
        }
    }
}

/// Columns `j0..n` (fewer than 8) of the `M` packed rows, one value at a time in the same
/// order.
#[inline(always)]
fn rows_tail<const M: usize>(
    packed: &[f32],
    b: &[f32],
    n: usize,
    j0: usize,
    c: &mut [f32],
    accumulate: bool,
) {
    for i in 0..M {
        for j in j0..n {
            let mut acc = if accumulate { c[i * n + j] } else { 0.0 };
            for (ap, brow) in packed.chunks_exact(M).zip(b.chunks_exact(n)) {
                acc = ap[i].mul_add(brow[j], acc);
            }
            c[i * n + j] = acc;
        }
    }
}

/// `M` rows starting at `r0`, every column: A's rows packed once into `packed`, then every
/// column tile.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn rows_strip<L: Fused, S: RowSource, const M: usize>(
    l: L,
    src: &S,
    r0: usize,
    b: &[f32],
    n: usize,
    c: &mut [f32],
    accumulate: bool,
    packed: &mut Vec<f32>,
) {
    let (segs, len) = src.shape();
    packed.clear();
    packed.resize(segs * len * M, 0.0);
    for s in 0..segs {
        let rows = src.strip::<M>(r0, s);
        let dst = &mut packed[s * len * M..(s + 1) * len * M];
        for (i, a) in rows.iter().enumerate() {
            for (d, &v) in dst.chunks_exact_mut(M).zip(&a[..len]) {
                d[i] = v;
            }
        }
    }
    let packed = &packed[..];
    let mut j0 = 0;
    while j0 + NR <= n {
        rows_tile::<L, M, 2>(l, packed, b, n, j0, c, accumulate);
        j0 += NR;
    }
    if j0 + 8 <= n {
        rows_tile::<L, M, 1>(l, packed, b, n, j0, c, accumulate);
        j0 += 8;
    }
    if j0 < n {
        rows_tail::<M>(packed, b, n, j0, c, accumulate);
    }
}

/// Rows `r0 .. r0 + c.len() / n` of `C = A·B` (or `C += A·B`), A's rows from `src`, B
/// row-major `[segments · seg_len][n]`, C row-major with `n` columns. One thread.
#[inline(always)]
pub(crate) fn rows_block_on<L: Fused, S: RowSource>(
    l: L,
    c: &mut [f32],
    n: usize,
    r0: usize,
    src: &S,
    b: &[f32],
    accumulate: bool,
) {
    let (segs, len) = src.shape();
    assert_eq!(b.len(), segs * len * n, "B of [{segs}·{len}][{n}]");
    let m = c.len() / n;
    let mut packed = Vec::with_capacity(segs * len * MR);
    let pk = &mut packed;
    let mut i = 0;
    while i + MR <= m {
        rows_strip::<L, S, MR>(l, src, r0 + i, b, n, &mut c[i * n..], accumulate, pk);
        i += MR;
    }
    let rest = &mut c[i * n..];
    let r = r0 + i;
    match m - i {
        0 => {}
        1 => rows_strip::<L, S, 1>(l, src, r, b, n, rest, accumulate, pk),
        2 => rows_strip::<L, S, 2>(l, src, r, b, n, rest, accumulate, pk),
        3 => rows_strip::<L, S, 3>(l, src, r, b, n, rest, accumulate, pk),
        4 => rows_strip::<L, S, 4>(l, src, r, b, n, rest, accumulate, pk),
        _ => rows_strip::<L, S, 5>(l, src, r, b, n, rest, accumulate, pk),
    }
}

struct RowsOp<'a, S> {
    c: &'a mut [f32],
    n: usize,
    r0: usize,
    src: &'a S,
    b: &'a [f32],
    accumulate: bool,
}

impl<S: RowSource> Op for RowsOp<'_, S> {
    type Out = ();
    #[inline(always)]
    fn run<L: Fused>(self, l: L) {
        rows_block_on(
            l,
            self.c,
            self.n,
            self.r0,
            self.src,
            self.b,
            self.accumulate,
        );
    }
}

/// [`rows_block_on`] on the best lanes available.
pub(crate) fn rows_block<S: RowSource>(
    c: &mut [f32],
    n: usize,
    r0: usize,
    src: &S,
    b: &[f32],
    accumulate: bool,
) {
    dispatch(RowsOp {
        c,
        n,
        r0,
        src,
        b,
        accumulate,
    });
}

/// `C[m×n] = A·B` (or `+=`) for all `m = c.len() / n` rows of `src`, split across threads in
/// whole micro-tiles.
pub(crate) fn rows_product<S: RowSource>(
    c: &mut [f32],
    n: usize,
    src: &S,
    b: &[f32],
    accumulate: bool,
) {
    let m = c.len() / n.max(1);
    let threads = super::kernels::threads().clamp(1, m.div_ceil(MR).max(1));
    // Below ~32 k multiply-adds per thread a thread costs more than it saves.
    let (segs, len) = src.shape();
    if threads == 1 || m * n * segs * len < 1 << 16 {
        rows_block(c, n, 0, src, b, accumulate);
        return;
    }
    let per = m.div_ceil(MR).div_ceil(threads) * MR;
    rayon::scope(|scope| {
        let mut chunks = c.chunks_mut(per * n).enumerate();
        // The first chunk on this thread, the others on new ones.
        let first = chunks.next();
        for (t, chunk) in chunks {
            scope.spawn(move |_| rows_block(chunk, n, t * per, src, b, accumulate));
        }
        if let Some((_, chunk)) = first {
            rows_block(chunk, n, 0, src, b, accumulate);
        }
    });
}

/// One micro-tile of [`tn_block`]: C rows `i0..i0+M` (relative to `c`'s first row), columns
/// `j0..j0+8·NV`.
#[inline(always)]
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
fn tn_tile<L: Fused, const M: usize, const NV: usize>(
    l: L,
    a: &[f32],
    lda: usize,
    a_col: usize,
    b: &[f32],
    ldb: usize,
    (a0, b0, len): (usize, usize, usize),
    j0: usize,
    c: &mut [f32],
    n: usize,
    accumulate: bool,
) {
    let mut acc = [[l.zero(); NV]; M];
    if accumulate {
        for (i, row) in acc.iter_mut().enumerate() {
            for (v, x) in row.iter_mut().enumerate() {
                *x = l.load(v8(&c[i * n + j0 + 8 * v..]));
            }
        }
    }
    let ar = a[a0 * lda..(a0 + len) * lda].chunks_exact(lda);
    let br = b[b0 * ldb..(b0 + len) * ldb].chunks_exact(ldb);
    for (arow, brow) in ar.zip(br) {
        let arow = &arow[a_col..a_col + M];
        let brow = &brow[j0..j0 + 8 * NV];
        let bv: [L::V; NV] = array::from_fn(|v| l.load(v8(&brow[8 * v..])));
        for i in 0..M {
            let av = l.splat(arow[i]);
            for v in 0..NV {
                acc[i][v] = l.madd(av, bv[v], acc[i][v]);
            }
        }
    }
    for (i, row) in acc.iter().enumerate() {
        for (v, x) in row.iter().enumerate() {
            l.store(*x, v8_mut(&mut c[i * n + j0 + 8 * v..]));
        }
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn tn_strip<L: Fused, const M: usize>(
    l: L,
    a: &[f32],
    lda: usize,
    a_col: usize,
    b: &[f32],
    ldb: usize,
    pair: (usize, usize, usize),
    c: &mut [f32],
    n: usize,
    accumulate: bool,
) {
    let mut j0 = 0;
    while j0 + NR <= n {
        tn_tile::<L, M, 2>(l, a, lda, a_col, b, ldb, pair, j0, c, n, accumulate);
        j0 += NR;
    }
    if j0 + 8 <= n {
        tn_tile::<L, M, 1>(l, a, lda, a_col, b, ldb, pair, j0, c, n, accumulate);
        j0 += 8;
    }
    let (a0, b0, len) = pair;
    for i in 0..M {
        for j in j0..n {
            let mut acc = if accumulate { c[i * n + j] } else { 0.0 };
            for p in 0..len {
                acc = a[(a0 + p) * lda + a_col + i].mul_add(b[(b0 + p) * ldb + j], acc);
            }
            c[i * n + j] = acc;
        }
    }
}

/// Rows `i_begin..i_end` of `C[i][j] = Σ_(a0, b0, len) Σ_p A[a0+p][i] · B[b0+p][j]` (`+=` with
/// `accumulate`) into `c` (those rows, `n` columns), A row-major with `lda` columns, B with
/// `ldb`. Pairs are summed in order (the first one initialises C unless `accumulate`), each
/// swept over every tile before the next, so a pair's rows (one crop) stay in cache. One
/// thread.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn tn_block_on<L: Fused>(
    l: L,
    c: &mut [f32],
    n: usize,
    i_range: (usize, usize),
    a: &[f32],
    lda: usize,
    b: &[f32],
    ldb: usize,
    pairs: &[(usize, usize, usize)],
    accumulate: bool,
) {
    let (i_begin, i_end) = i_range;
    let m = i_end - i_begin;
    assert_eq!(c.len(), m * n, "C of [{m}][{n}]");
    if pairs.is_empty() && !accumulate {
        c.fill(0.0);
    }
    // Each pair in runs of at most TN_RUN rows: a run's A and B rows (≤ 16 kB each at 64
    // channels) stay in L1 while every tile sweeps them.
    let runs = pairs.iter().flat_map(|&(a0, b0, len)| {
        (0..len)
            .step_by(TN_RUN)
            .map(move |p| (a0 + p, b0 + p, (len - p).min(TN_RUN)))
    });
    for (q, pair) in runs.enumerate() {
        let acc = accumulate || q > 0;
        let mut i = 0;
        while i + MR <= m {
            let ci = &mut c[i * n..(i + MR) * n];
            tn_strip::<L, MR>(l, a, lda, i_begin + i, b, ldb, pair, ci, n, acc);
            i += MR;
        }
        let rest = &mut c[i * n..];
        let col = i_begin + i;
        match m - i {
            0 => {}
            1 => tn_strip::<L, 1>(l, a, lda, col, b, ldb, pair, rest, n, acc),
            2 => tn_strip::<L, 2>(l, a, lda, col, b, ldb, pair, rest, n, acc),
            3 => tn_strip::<L, 3>(l, a, lda, col, b, ldb, pair, rest, n, acc),
            4 => tn_strip::<L, 4>(l, a, lda, col, b, ldb, pair, rest, n, acc),
            _ => tn_strip::<L, 5>(l, a, lda, col, b, ldb, pair, rest, n, acc),
        }
    }
}

struct TnOp<'a> {
    c: &'a mut [f32],
    n: usize,
    i_range: (usize, usize),
    a: &'a [f32],
    lda: usize,
    b: &'a [f32],
    ldb: usize,
    pairs: &'a [(usize, usize, usize)],
    accumulate: bool,
}

impl Op for TnOp<'_> {
    type Out = ();
    #[inline(always)]
    fn run<L: Fused>(self, l: L) {
        tn_block_on(
            l,
            self.c,
            self.n,
            self.i_range,
            self.a,
            self.lda,
            self.b,
            self.ldb,
            self.pairs,
            self.accumulate,
        );
    }
}

/// [`tn_block_on`] on the best lanes available.
#[allow(clippy::too_many_arguments)]
pub(crate) fn tn_block(
    c: &mut [f32],
    n: usize,
    i_range: (usize, usize),
    a: &[f32],
    lda: usize,
    b: &[f32],
    ldb: usize,
    pairs: &[(usize, usize, usize)],
    accumulate: bool,
) {
    dispatch(TnOp {
        c,
        n,
        i_range,
        a,
        lda,
        b,
        ldb,
        pairs,
        accumulate,
    });
}

/// The weight gradient of a dilated causal convolution over crops of `time` rows, in the
/// forward product's B layout: `dwt[(j·c_in + i)][o] = Σ_crops Σ_t x[t − shift(j)][i] ·
/// g[t][o]`, `x` the input `[rows][c_in]`, `g` the pre-activation gradient `[rows][c_out]`.
/// Threads split dwt's rows (each thread sweeps every crop for its rows).
#[allow(clippy::too_many_arguments)]
pub(crate) fn conv_weight_grad(
    dwt: &mut [f32],
    x: &[f32],
    c_in: usize,
    g: &[f32],
    c_out: usize,
    time: usize,
    k: usize,
    d: usize,
) {
    let rows = x.len() / c_in;
    let crops = rows / time;
    assert_eq!(dwt.len(), k * c_in * c_out, "dW of [{k}·{c_in}][{c_out}]");
    let pairs: Vec<Vec<(usize, usize, usize)>> = (0..k)
        .map(|j| {
            let shift = (k - 1 - j) * d;
            (0..crops)
                .filter(|_| shift < time)
                .map(|b| (b * time, b * time + shift, time - shift))
                .collect()
        })
        .collect();
    let total = k * c_in;
    let threads = super::kernels::threads().clamp(1, total.div_ceil(MR).max(1));
    let work = |chunk: &mut [f32], r_begin: usize| {
        let r_end = r_begin + chunk.len() / c_out;
        for (j, pj) in pairs.iter().enumerate() {
            let lo = r_begin.max(j * c_in);
            let hi = r_end.min((j + 1) * c_in);
            if lo >= hi {
                continue;
            }
            let part = &mut chunk[(lo - r_begin) * c_out..(hi - r_begin) * c_out];
            tn_block(
                part,
                c_out,
                (lo - j * c_in, hi - j * c_in),
                x,
                c_in,
                g,
                c_out,
                pj,
                false,
            );
        }
    };
    if threads == 1 || rows * total * c_out < 1 << 16 {
        work(dwt, 0);
        return;
    }
    let per = total.div_ceil(MR).div_ceil(threads) * MR;
    rayon::scope(|scope| {
        let mut chunks = dwt.chunks_mut(per * c_out).enumerate();
        let first = chunks.next();
        for (t, chunk) in chunks {
            let work = &work;
            scope.spawn(move |_| work(chunk, t * per));
        }
        if let Some((_, chunk)) = first {
            work(chunk, 0);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::init::ModelRng;
    use crate::simd::Plain;
    use crate::testutil::{max_diff, random};
    use rand::SeedableRng;

    #[test]
    fn rows_product_matches_the_naive_product_at_every_remainder() {
        let mut rng = ModelRng::seed_from_u64(11);
        // Rows and columns that exercise full tiles, the 8-wide tile, the scalar tail and every
        // short row strip; one large enough to split across threads.
        for &(m, k, n) in &[
            (1, 1, 1),
            (5, 3, 7),
            (13, 9, 16),
            (17, 20, 25),
            (6, 4, 40),
            (700, 80, 64),
        ] {
            let a = random(m * k, &mut rng);
            let b = random(k * n, &mut rng);
            let c0 = random(m * n, &mut rng);
            let naive: Vec<f32> = (0..m * n)
                .map(|q| {
                    (0..k)
                        .map(|p| f64::from(a[q / n * k + p]) * f64::from(b[p * n + q % n]))
                        .sum::<f64>() as f32
                })
                .collect();
            let mut c = vec![f32::NAN; m * n];
            rows_product(&mut c, n, &Dense { a: &a, k }, &b, false);
            assert!(max_diff(&c, &naive) < 1e-4, "{m}x{k}x{n}");
            let mut acc = c0.clone();
            rows_product(&mut acc, n, &Dense { a: &a, k }, &b, true);
            let want: Vec<f32> = c0.iter().zip(&naive).map(|(x, y)| x + y).collect();
            assert!(max_diff(&acc, &want) < 1e-4, "{m}x{k}x{n} accumulated");
            // The plain path gives the same bits as the dispatched one (both fused).
            let mut plain = vec![0f32; m * n];
            rows_block_on(Plain, &mut plain, n, 0, &Dense { a: &a, k }, &b, false);
            assert_eq!(plain, c, "{m}x{k}x{n}: plain and vector paths");
        }
    }

    #[test]
    fn taps_are_the_causal_convolution_and_its_adjoint() {
        let mut rng = ModelRng::seed_from_u64(12);
        let (crops, time, c, k, d, n) = (3, 23, 5, 3, 4, 18);
        let rows = crops * time;
        let x = random(rows * c, &mut rng);
        let w = random(k * c * n, &mut rng);
        let zeros = vec![0f32; c];
        let src = Taps {
            x: &x,
            c,
            time,
            k,
            d,
            causal: true,
            zeros: &zeros,
        };
        let mut got = vec![0f32; rows * n];
        rows_product(&mut got, n, &src, &w, false);
        for r in 0..rows {
            for o in 0..n {
                let mut want = 0f64;
                for j in 0..k {
                    let shift = (k - 1 - j) * d;
                    if r % time >= shift {
                        for i in 0..c {
                            want += f64::from(x[(r - shift) * c + i])
                                * f64::from(w[(j * c + i) * n + o]);
                        }
                    }
                }
                assert!(
                    (f64::from(got[r * n + o]) - want).abs() < 1e-4,
                    "row {r} col {o}"
                );
            }
        }
        // <conv(x), y> = <x, adjoint(y)>, the adjoint reading y's rows forward with B
        // rearranged to [(j, o)][i].
        let y = random(rows * n, &mut rng);
        let wb: Vec<f32> = (0..k * n * c)
            .map(|q| {
                let (j, o, i) = (q / (n * c), q / c % n, q % c);
                w[(j * c + i) * n + o]
            })
            .collect();
        let zn = vec![0f32; n];
        let adj = Taps {
            x: &y,
            c: n,
            time,
            k,
            d,
            causal: false,
            zeros: &zn,
        };
        let mut back = vec![0f32; rows * c];
        rows_product(&mut back, c, &adj, &wb, false);
        let lhs: f64 = got.iter().zip(&y).map(|(a, b)| f64::from(a * b)).sum();
        let rhs: f64 = x.iter().zip(&back).map(|(a, b)| f64::from(a * b)).sum();
        assert!((lhs - rhs).abs() < 1e-3, "{lhs} vs {rhs}");
    }

    #[test]
    fn conv_weight_grad_matches_the_naive_sum() {
        let mut rng = ModelRng::seed_from_u64(13);
        for &(crops, time, c_in, c_out, k, d) in &[
            (2, 9, 3, 5, 2, 3),
            (4, 40, 7, 20, 3, 2),
            (8, 300, 16, 32, 5, 2),
        ] {
            let rows = crops * time;
            let x = random(rows * c_in, &mut rng);
            let g = random(rows * c_out, &mut rng);
            let mut dwt = vec![f32::NAN; k * c_in * c_out];
            conv_weight_grad(&mut dwt, &x, c_in, &g, c_out, time, k, d);
            let mut want = vec![0f64; k * c_in * c_out];
            for r in 0..rows {
                for j in 0..k {
                    let shift = (k - 1 - j) * d;
                    if r % time >= shift {
                        for i in 0..c_in {
                            for o in 0..c_out {
                                want[(j * c_in + i) * c_out + o] +=
                                    f64::from(x[(r - shift) * c_in + i])
                                        * f64::from(g[r * c_out + o]);
                            }
                        }
                    }
                }
            }
            let want: Vec<f32> = want.into_iter().map(|v| v as f32).collect();
            assert!(
                max_diff(&dwt, &want) < 1e-3,
                "{crops}x{time} {c_in}->{c_out}"
            );
        }
    }
}
