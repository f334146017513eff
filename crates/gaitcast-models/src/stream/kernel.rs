//! The arithmetic of the fast streaming path, written once over a [`Lanes`] instruction set.
//!
//! Every layer of the streamer is a matrix–vector product `out = b + Σⱼ xⱼ · W[j]` whose input
//! `x` is gathered from ring buffers (a convolution's `k` taps) and whose weights are laid out
//! once, at load time, as a [`Panel`]: the outputs padded to whole vectors of [`LANES`] and cut
//! into groups of at most [`MAX_GROUP`] vectors, each group stored input-major (`[j][vector]`),
//! all panels of a network back to back in one arena in the order a push reads them. A group's
//! pass keeps its outputs in registers, broadcasts one input at a time and reads its weights as
//! one contiguous stream: one FMA per weight, each weight read once per sample. The network's
//! 66 k weights (265 KB) do not fit the L1 cache, so the stream from L2 sets the floor.
//!
//! The lanes are [`crate::simd`]'s: the streamer runs a push inside [`crate::simd::Avx2::run`] where the CPU
//! has AVX2 + FMA, and everything here is `#[inline(always)]`, so it is compiled in that
//! context too: the explicit vector operations and the plain loops (ReLU, the softmax, [`exp`])
//! that LLVM vectorises there. [`crate::simd::Portable`] is the same code over `[f32; 8]` with separate
//! multiply and add, for machines without AVX2 (and to test the layouts against).

use std::array;

use crate::simd::{LANES, Lanes, Tile};

/// The most output vectors one pass keeps in registers: 8 accumulators of the 16 ymm registers.
pub(super) const MAX_GROUP: usize = 8;

/// One group of a panel: `vecs` output vectors from vector `first` on, weights at `at`.
#[derive(Debug, Clone)]
struct Group {
    first: usize,
    vecs: usize,
    at: usize,
}

/// A matrix–vector product laid out for the kernel (see the module docs). The weights live in
/// the network's arena; the panel holds where, and its padded bias.
#[derive(Debug, Clone)]
pub(super) struct Panel {
    n_in: usize,
    n_out: usize,
    bias: Vec<Tile>,
    groups: Vec<Group>,
}

impl Panel {
    /// Lays out `W` (`weight(j, o)` for input `j`, output `o`) and `bias` at the end of `arena`.
    pub(super) fn build(
        arena: &mut Vec<Tile>,
        n_in: usize,
        n_out: usize,
        weight: impl Fn(usize, usize) -> f32,
        bias: &[f32],
    ) -> Self {
        let vecs = n_out.div_ceil(LANES);
        let mut padded = vec![[0f32; LANES]; vecs];
        for (o, &b) in bias.iter().enumerate().take(n_out) {
            padded[o / LANES][o % LANES] = b;
        }
        let mut groups = Vec::with_capacity(vecs.div_ceil(MAX_GROUP));
        let mut first = 0;
        while first < vecs {
            let width = (vecs - first).min(MAX_GROUP);
            let at = arena.len();
            for j in 0..n_in {
                for v in first..first + width {
                    arena.push(array::from_fn(|l| {
                        let o = v * LANES + l;
                        if o < n_out { weight(j, o) } else { 0.0 }
                    }));
                }
            }
            groups.push(Group {
                first,
                vecs: width,
                at,
            });
            first += width;
        }
        Self {
            n_in,
            n_out,
            bias: padded,
            groups,
        }
    }

    pub(super) fn n_out(&self) -> usize {
        self.n_out
    }

    /// Output vectors (the padded output length over [`LANES`]).
    pub(super) fn vecs(&self) -> usize {
        self.bias.len()
    }
}

/// A panel's input: `starts.len()` segments of `len` values of `base`, one after the other
/// (a convolution's taps in its ring, oldest first; a dense layer's one vector).
#[derive(Clone, Copy)]
pub(super) struct Segments<'a> {
    pub base: &'a [f32],
    pub starts: &'a [usize],
    pub len: usize,
}

/// `out = bias + W · x` over all of `panel`'s groups; `out` has [`Panel::vecs`] vectors.
#[inline(always)]
pub(super) fn gemv<L: Lanes>(
    l: L,
    arena: &[Tile],
    panel: &Panel,
    x: Segments<'_>,
    out: &mut [Tile],
) {
    debug_assert_eq!(x.starts.len() * x.len, panel.n_in);
    for g in &panel.groups {
        let w = &arena[g.at..g.at + g.vecs * panel.n_in];
        let b = &panel.bias[g.first..g.first + g.vecs];
        let o = &mut out[g.first..g.first + g.vecs];
        // Narrow groups take inputs S at a time into S sets of accumulators, so about eight
        // FMA chains are in flight whatever the width (FMA latency 4 × 2 pipes).
        match g.vecs {
            8 => group::<L, 8, 1>(l, w, b, x, o),
            7 => group::<L, 7, 1>(l, w, b, x, o),
            6 => group::<L, 6, 1>(l, w, b, x, o),
            5 => group::<L, 5, 1>(l, w, b, x, o),
            4 => group::<L, 4, 2>(l, w, b, x, o),
            3 => group::<L, 3, 2>(l, w, b, x, o),
            2 => group::<L, 2, 4>(l, w, b, x, o),
            _ => group::<L, 1, 8>(l, w, b, x, o),
        }
    }
}

/// One group: `N` output vectors, `S` sets of accumulators.
#[inline(always)]
fn group<L: Lanes, const N: usize, const S: usize>(
    l: L,
    w: &[Tile],
    bias: &[Tile],
    x: Segments<'_>,
    out: &mut [Tile],
) {
    let (rows, _) = w.as_chunks::<N>();
    let mut acc = [[l.splat(0.0); N]; S];
    for (k, &start) in x.starts.iter().enumerate() {
        let xs = &x.base[start..start + x.len];
        let rs = &rows[k * x.len..(k + 1) * x.len];
        let (xq, xr) = xs.as_chunks::<S>();
        let (rq, rr) = rs.as_chunks::<S>();
        for (xq, rq) in xq.iter().zip(rq) {
            for s in 0..S {
                let b = l.splat(xq[s]);
                for v in 0..N {
                    acc[s][v] = l.madd(b, l.load(&rq[s][v]), acc[s][v]);
                }
            }
        }
        for (&xv, r) in xr.iter().zip(rr) {
            let b = l.splat(xv);
            for v in 0..N {
                acc[0][v] = l.madd(b, l.load(&r[v]), acc[0][v]);
            }
        }
    }
    for v in 0..N {
        let mut sum = l.load(&bias[v]);
        for set in &acc {
            sum = l.add(sum, set[v]);
        }
        l.store(sum, &mut out[v]);
    }
}

/// The sum of every value of `arena`, read once in order with eight vector accumulators: the
/// memory traffic of a push (each weight read once) without its arithmetic, the floor the
/// benchmarks set a push against.
#[inline(always)]
pub(super) fn read_all<L: Lanes>(l: L, arena: &[Tile]) -> f32 {
    let (chunks, rest) = arena.as_chunks::<MAX_GROUP>();
    let mut acc = [l.splat(0.0); MAX_GROUP];
    for chunk in chunks {
        for (a, tile) in acc.iter_mut().zip(chunk) {
            *a = l.add(*a, l.load(tile));
        }
    }
    for (a, tile) in acc.iter_mut().zip(rest) {
        *a = l.add(*a, l.load(tile));
    }
    let mut total = [0f32; LANES];
    let sum = acc.iter().fold(l.splat(0.0), |s, &a| l.add(s, a));
    l.store(sum, &mut total);
    total.iter().sum()
}

/// `x ← max(x, 0)`.
#[inline(always)]
pub(super) fn relu(x: &mut [f32]) {
    for v in x {
        *v = v.max(0.0);
    }
}

/// `out ← max(a + b, 0)`: a residual block's output.
#[inline(always)]
pub(super) fn add_relu(a: &[f32], b: &[f32], out: &mut [f32]) {
    for ((o, &a), &b) in out.iter_mut().zip(a).zip(b) {
        *o = (a + b).max(0.0);
    }
}

/// `eˣ` for `x ≤ 0` (a softmax's shifted logits) to about one ulp: Cephes' `expf` — `x` split
/// as `n·ln 2 + r`, a degree-7 polynomial in `r`, `2ⁿ` put together from its bits. Plain
/// arithmetic, so a loop of it vectorises, where `f32::exp` is a libm call per value. Below −87
/// the result is e⁻⁸⁷ (≈ 1.6e-38: a probability that is zero to any caller); NaN stays NaN.
#[inline(always)]
#[allow(clippy::excessive_precision)] // Cephes' constants as published (ln 2's high part is exact)
pub(super) fn exp<L: Lanes>(l: L, x: f32) -> f32 {
    // 1.5 · 2²³: adding it rounds to an integer held in the low mantissa bits.
    const ROUND: f32 = 12_582_912.0;
    const LN2_HI: f32 = 0.693_359_375;
    const LN2_LO: f32 = -2.121_944_4e-4;
    #[allow(clippy::neg_cmp_op_on_partial_ord)] // written so that NaN passes through
    let x = if x < -87.0 { -87.0 } else { x };
    let t = l.madd1(x, std::f32::consts::LOG2_E, ROUND);
    let n = t - ROUND;
    // Wrapping, so that overflow checks (on in the dev profile) add no branch to the loop.
    let k = (t.to_bits() as i32).wrapping_sub(ROUND.to_bits() as i32);
    let r = l.madd1(n, -LN2_HI, x);
    let r = l.madd1(n, -LN2_LO, r);
    let mut p = 1.987_569_2e-4;
    p = l.madd1(p, r, 1.398_199_9e-3);
    p = l.madd1(p, r, 8.333_452e-3);
    p = l.madd1(p, r, 4.166_579_6e-2);
    p = l.madd1(p, r, 1.666_666_5e-1);
    p = l.madd1(p, r, 0.5); // Cephes' 5.0000001201e-1, which is 0.5 in f32
    let p = l.madd1(p, r * r, r) + 1.0;
    // 2ᵏ: k ≥ −126 for x ≥ −87, so the exponent field k + 127 is that of a normal number.
    p * f32::from_bits((k.wrapping_add(127) << 23) as u32)
}

/// Probabilities `[offset][class]` of class-major logits `[class][offset]` (`window` offsets
/// each): per offset the shifted exponentials over their sum. `scratch` holds `window` values,
/// `e` `classes · window`.
#[inline(always)]
pub(super) fn softmax_class_major<L: Lanes>(
    l: L,
    logits: &[f32],
    window: usize,
    scratch: &mut [f32],
    e: &mut [f32],
    probs: &mut [f32],
) {
    let classes = probs.len() / window;
    if classes == 3 {
        // The paper's three classes in one pass, everything in registers: per offset the
        // maximum, the three exponentials, their sum's reciprocal and the interleaved store
        // (the same operations in the same order as the passes below, so the same bits).
        let (a, rest) = logits.split_at(window);
        let (b, rest) = rest.split_at(window);
        let (rows, _) = probs.as_chunks_mut::<3>();
        for (((row, &a), &b), &c) in rows.iter_mut().zip(a).zip(b).zip(&rest[..window]) {
            let m = f32::NEG_INFINITY.max(a).max(b).max(c);
            let (ea, eb, ec) = (exp(l, a - m), exp(l, b - m), exp(l, c - m));
            let s = 1.0 / (0.0 + ea + eb + ec);
            *row = [ea * s, eb * s, ec * s];
        }
        return;
    }
    let rows = || logits.chunks_exact(window).take(classes);
    let max = &mut scratch[..window];
    max.fill(f32::NEG_INFINITY);
    for row in rows() {
        for (m, &v) in max.iter_mut().zip(row) {
            *m = m.max(v);
        }
    }
    for (row, e) in rows().zip(e.chunks_exact_mut(window)) {
        for ((e, &v), &m) in e.iter_mut().zip(row).zip(max.iter()) {
            *e = exp(l, v - m);
        }
    }
    // The maxima are spent: the same buffer takes the sums' reciprocals.
    let inv = max;
    inv.fill(0.0);
    for e in e.chunks_exact(window) {
        for (s, &v) in inv.iter_mut().zip(e) {
            *s += v;
        }
    }
    for s in inv.iter_mut() {
        *s = 1.0 / *s;
    }
    // Class-major to offset-major: a zip over each class's row, which LLVM turns into vector
    // shuffles; the plain scatter over `o · classes + c` took 0.3 µs, most of the softmax (and
    // with the dev profile's overflow checks on its index arithmetic more).
    match classes {
        3 => {
            let (rows, _) = probs.as_chunks_mut::<3>();
            let (a, rest) = e.split_at(window);
            let (b, c) = rest.split_at(window);
            for ((((row, &a), &b), &c), &s) in rows.iter_mut().zip(a).zip(b).zip(c).zip(inv.iter())
            {
                *row = [a * s, b * s, c * s];
            }
        }
        2 => {
            let (rows, _) = probs.as_chunks_mut::<2>();
            let (a, b) = e.split_at(window);
            for (((row, &a), &b), &s) in rows.iter_mut().zip(a).zip(b).zip(inv.iter()) {
                *row = [a * s, b * s];
            }
        }
        _ => {
            for (c, e) in e.chunks_exact(window).enumerate() {
                for ((row, &v), &s) in probs.chunks_exact_mut(classes).zip(e).zip(inv.iter()) {
                    row[c] = v * s;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[cfg(target_arch = "x86_64")]
    use crate::simd::Avx2;
    use crate::simd::Portable;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn exp_is_within_two_ulp_of_libm_on_both_instruction_sets() {
        let xs: Vec<f32> = (0..=200_000)
            .map(|i| -90.0 * i as f32 / 200_000.0)
            .chain([0.0, -0.0, -1e-30, -87.0, -86.999])
            .collect();
        let check = |name: &str, got: &[f32]| {
            for (&x, &y) in xs.iter().zip(got) {
                let want = x.max(-87.0).exp();
                let rel = ((y - want) / want).abs();
                assert!(
                    rel < 2.5e-7,
                    "{name}: exp({x}) = {y}, libm {want}, rel {rel}"
                );
            }
        };
        let portable: Vec<f32> = xs.iter().map(|&x| exp(Portable, x)).collect();
        check("portable", &portable);
        #[cfg(target_arch = "x86_64")]
        if let Some(avx) = Avx2::detect() {
            let fused: Vec<f32> = avx.run(
                #[inline(always)]
                |l| xs.iter().map(|&x| exp(l, x)).collect(),
            );
            check("avx2", &fused);
        }
        assert!(exp(Portable, f32::NAN).is_nan());
    }

    /// A dense layer of random weights through a panel, against the plain sum.
    fn panel_matches_the_plain_product<L: Lanes>(l: L, n_in: usize, n_out: usize, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let w: Vec<f32> = (0..n_in * n_out)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let b: Vec<f32> = (0..n_out).map(|_| rng.random_range(-1.0..1.0)).collect();
        // Three segments at scattered places of a larger buffer, like a ring's taps.
        let seg = n_in / 3;
        let base: Vec<f32> = (0..10 * seg + 7)
            .map(|_| rng.random_range(-2.0..2.0))
            .collect();
        let starts = [5 * seg + 3, 2, 9 * seg + 1];
        let mut arena = vec![[7.0; LANES]; 3]; // a panel need not start the arena
        let panel = Panel::build(&mut arena, n_in, n_out, |j, o| w[o * n_in + j], &b);
        assert_eq!(panel.vecs(), n_out.div_ceil(LANES));
        let mut out = vec![[f32::NAN; LANES]; panel.vecs()];
        let x = Segments {
            base: &base,
            starts: &starts,
            len: seg,
        };
        gemv(l, &arena, &panel, x, &mut out);
        let xs: Vec<f32> = starts
            .iter()
            .flat_map(|&s| base[s..s + seg].iter().copied())
            .collect();
        let flat = out.as_flattened();
        for o in 0..n_out {
            let want = b[o] + (0..n_in).map(|j| w[o * n_in + j] * xs[j]).sum::<f32>();
            assert!(
                (flat[o] - want).abs() < 1e-4,
                "{n_in}→{n_out}, output {o}: {} vs {want}",
                flat[o]
            );
        }
        assert!(flat[n_out..].iter().all(|&v| v == 0.0), "padding is zero");
    }

    #[test]
    fn panels_compute_the_product_at_every_group_width() {
        // Output widths that give every group width 1..=8 and several groups (363 = the head).
        for (i, &(n_in, n_out)) in [
            (3, 5),
            (6, 16),
            (9, 24),
            (30, 32),
            (12, 40),
            (15, 48),
            (21, 56),
            (60, 64),
            (3 * 64, 363),
            (6, 65),
        ]
        .iter()
        .enumerate()
        {
            panel_matches_the_plain_product(Portable, n_in, n_out, i as u64);
            #[cfg(target_arch = "x86_64")]
            if let Some(avx) = Avx2::detect() {
                avx.run(
                    #[inline(always)]
                    |l| panel_matches_the_plain_product(l, n_in, n_out, i as u64),
                );
            }
        }
    }

    #[test]
    fn softmax_of_class_major_logits_is_the_per_offset_softmax() {
        for classes in [2, 3, 4] {
            softmax_matches_f64(Portable, 13, classes);
            #[cfg(target_arch = "x86_64")]
            if let Some(avx) = Avx2::detect() {
                avx.run(
                    #[inline(always)]
                    |l| softmax_matches_f64(l, 13, classes),
                );
            }
        }
    }

    fn softmax_matches_f64<L: Lanes>(l: L, window: usize, classes: usize) {
        let mut rng = ChaCha8Rng::seed_from_u64(classes as u64);
        let logits: Vec<f32> = (0..window * classes)
            .map(|_| rng.random_range(-30.0..30.0))
            .collect();
        let mut scratch = vec![0.0; window];
        let mut e = vec![0.0; window * classes];
        let mut probs = vec![0.0; window * classes];
        softmax_class_major(l, &logits, window, &mut scratch, &mut e, &mut probs);
        for o in 0..window {
            let l: Vec<f64> = (0..classes)
                .map(|c| logits[c * window + o] as f64)
                .collect();
            let m = l.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let sum: f64 = l.iter().map(|v| (v - m).exp()).sum();
            for c in 0..classes {
                let want = (l[c] - m).exp() / sum;
                let got = probs[o * classes + c] as f64;
                assert!(
                    (got - want).abs() < 1e-6,
                    "offset {o} class {c}: {got} vs {want}"
                );
            }
        }
    }
}
