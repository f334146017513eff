//! The head fused with the target-window loss and its backward, tile by tile, so the
//! `[batch · steps, 363]` logits never exist whole.

use std::time::Instant;

use super::{FastTcn, gemm, kernels};

/// One row group's share of the fused head: its head-weight and bias gradients and loss sum.
#[derive(Debug, Default)]
pub(super) struct HeadPart {
    /// `[head_in][padded head_out]`.
    dw: Vec<f32>,
    db: Vec<f64>,
    loss: f64,
}

/// The head runs over tiles of this many scored steps of one crop: the tile's logits
/// (`64 × 368` values, 94 kB) stay in L2 from their product through the loss to the two
/// gradient products, so the `[batch · steps, 363]` logits never exist whole.
const HEAD_TILE: usize = 64;
/// Row groups of the fused head. Fixed (not the number of threads), so the head's gradient
/// sums in the same order however many threads there are.
const HEAD_GROUPS: usize = 8;

impl FastTcn {
    /// The head fused with the loss, tile by tile (see [`HEAD_TILE`]): logits, softmax
    /// cross-entropy with the bias (the logits become their own gradient in place), the
    /// gradient at the last block's output into `self.grads.out` and the head's weight and bias
    /// gradients into their slots. Returns the loss sum and count.
    pub(super) fn head(
        &mut self,
        targets: &[i8],
        size: usize,
        time: usize,
        skip: usize,
    ) -> (f64, usize) {
        let t0 = Instant::now();
        let steps = time - skip;
        let (c, hp, ho, classes) = (self.head_in, self.head_pad, self.head_out, self.classes);
        let per_row = ho / classes;
        assert_eq!(
            targets.len(),
            size * steps * per_row,
            "one target per scored step and offset"
        );
        let count = targets.iter().filter(|&&y| y >= 0).count();
        let scale = if count == 0 { 0.0 } else { 1.0 / count as f32 };
        let groups = HEAD_GROUPS.min(size).max(1);
        self.head_parts.resize_with(groups, HeadPart::default);
        for part in &mut self.head_parts {
            part.dw.clear();
            part.dw.resize(c * hp, 0.0);
            part.db.clear();
            part.db.resize(ho, 0.0);
            part.loss = 0.0;
        }
        let bounds: Vec<usize> = (0..=groups).map(|g| g * size / groups).collect();
        let rows = size * time;
        self.grads.out.clear();
        self.grads.out.resize(rows * c, 0.0);
        // Each group's crops, gradient rows and share, handed to threads round-robin.
        let mut work: Vec<Vec<(usize, &mut HeadPart, &mut [f32])>> = Vec::new();
        let threads = kernels::threads().clamp(1, groups);
        work.resize_with(threads, Vec::new);
        let mut rest: &mut [f32] = &mut self.grads.out;
        for (g, part) in self.head_parts.iter_mut().enumerate() {
            let (mine, tail) =
                std::mem::take(&mut rest).split_at_mut((bounds[g + 1] - bounds[g]) * time * c);
            rest = tail;
            work[g % threads].push((g, part, mine));
        }
        let last = &self.acts[self.blocks.len() - 1].out;
        let (head_fwd, head_bwd) = (&self.head_fwd, &self.head_bwd);
        let bias = &self.slots[self.head_b].value;
        let bounds = &bounds;
        let run = |list: Vec<(usize, &mut HeadPart, &mut [f32])>| {
            let mut z = vec![0f32; HEAD_TILE * hp];
            let mut scratch = Vec::new();
            for (g, part, out) in list {
                for b in bounds[g]..bounds[g + 1] {
                    for t0 in (0..steps).step_by(HEAD_TILE) {
                        let t1 = (t0 + HEAD_TILE).min(steps);
                        let n = t1 - t0;
                        let row0 = b * time + skip + t0;
                        let zt = &mut z[..n * hp];
                        let hs = &last[row0 * c..(row0 + n) * c];
                        gemm::rows_block(zt, hp, 0, &gemm::Dense { a: hs, k: c }, head_fwd, false);
                        let ys = &targets[(b * steps + t0) * per_row..(b * steps + t1) * per_row];
                        part.loss += kernels::loss_tile(
                            zt,
                            hp,
                            ys,
                            bias,
                            classes,
                            scale,
                            &mut part.db,
                            &mut scratch,
                        );
                        gemm::tn_block(&mut part.dw, hp, (0, c), hs, c, zt, hp, &[(0, 0, n)], true);
                        let local = (b - bounds[g]) * time + skip + t0;
                        gemm::rows_block(
                            &mut out[local * c..(local + n) * c],
                            c,
                            0,
                            &gemm::Dense { a: zt, k: hp },
                            head_bwd,
                            false,
                        );
                    }
                }
            }
        };
        if threads == 1 {
            for list in work {
                run(list);
            }
        } else {
            rayon::scope(|scope| {
                let mut lists = work.into_iter();
                let first = lists.next();
                for list in lists {
                    let run = &run;
                    scope.spawn(move |_| run(list));
                }
                if let Some(list) = first {
                    run(list);
                }
            });
        }
        // The groups' shares, summed in group order.
        let mut loss = 0f64;
        let mut db = vec![0f64; ho];
        let gw = &mut self.slots[self.head_w].grad;
        gw.clear();
        gw.resize(c * ho, 0.0);
        for part in &self.head_parts {
            loss += part.loss;
            for (a, &v) in db.iter_mut().zip(&part.db) {
                *a += v;
            }
            for (dst, src) in gw.chunks_exact_mut(ho).zip(part.dw.chunks_exact(hp)) {
                for (d, &s) in dst.iter_mut().zip(&src[..ho]) {
                    *d += s;
                }
            }
        }
        for (o, a) in self.slots[self.head_b].grad.iter_mut().zip(db) {
            *o = a as f32;
        }
        self.timings.head_and_loss += t0.elapsed();
        (loss, count)
    }
}
