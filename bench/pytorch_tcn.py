#!/usr/bin/env python3
"""PyTorch reference for gaitcast's TCN training step.

The same network as crates/gaitcast-models/src/tcn.rs with its defaults (TcnConfig::new(2)):
three residual blocks of two causal dilated convolutions (kernel 5, dilations 1, 2, 4,
channels 16/32/64, ReLU and dropout 0.1 after each), a 1x1 convolution on the residual path
where the channel count changes, ReLU after the sum, and a per-timestep head of
(2N+1) x 3 = 363 logits (N = 60). 66,363 parameters (asserted).

The training step is gaitcast's (crates/gaitcast-models/src/train.rs, batch.rs) at the default
TrainConfig: a batch of 32 crops, each M + L = 56 + 512 = 568 input samples of 2 features, the
first M outputs dropped (history), the mean cross-entropy over every (step, offset) target of the
target window (offsets without a target ignored), AdamW (lr 1e-3, weight decay 1e-2). The data
is synthetic with the same shapes: random walks for the inputs, piecewise-constant labels for
the targets; speed does not depend on the values.

Prints one line per measurement and a final machine-readable line:

    RESULT pytorch step_s=<median s/step> step_min_s=<min s/step> epoch_s=<s of one epoch>

Per-step times are blocks of --steps steps (seconds / steps), after --warmup untimed steps, the
median and the minimum over --reps blocks, as crates/gaitcast-models/examples/bench.rs does
(there a block is one epoch capped at --steps steps). The minimum is the least disturbed by
other work on a shared machine.

Usage: python3 bench/pytorch_tcn.py [--threads 2] [--steps 10] [--reps 3] [--warmup 10]
                                    [--steps-per-epoch 12] [--batch 32] [--crop 512]
"""

import argparse
import statistics
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

FEATURES = 2
CLASSES = 3
TARGET_HALF = 60  # N
WINDOW = 2 * TARGET_HALF + 1  # 121 offsets
CHANNELS = [16, 32, 64]
DILATIONS = [1, 2, 4]
KERNEL = 5
DROPOUT = 0.1
RECEPTIVE_FIELD = 1 + 2 * (KERNEL - 1) * sum(DILATIONS)  # 57 = M + 1
HISTORY = RECEPTIVE_FIELD - 1  # M = 56
EXPECTED_PARAMETERS = 66_363


class CausalConv(nn.Module):
    """A dilated convolution with (k-1)*d zeros on the left only."""

    def __init__(self, c_in, c_out, kernel, dilation):
        super().__init__()
        self.left = (kernel - 1) * dilation
        self.conv = nn.Conv1d(c_in, c_out, kernel, dilation=dilation)
        nn.init.xavier_uniform_(self.conv.weight)

    def forward(self, x):
        return self.conv(F.pad(x, (self.left, 0)))


class TemporalBlock(nn.Module):
    def __init__(self, c_in, c_out, kernel, dilation, dropout):
        super().__init__()
        self.conv1 = CausalConv(c_in, c_out, kernel, dilation)
        self.conv2 = CausalConv(c_out, c_out, kernel, dilation)
        self.drop = nn.Dropout(dropout)
        self.downsample = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else None

    def forward(self, x):
        h = self.drop(F.relu(self.conv1(x)))
        h = self.drop(F.relu(self.conv2(h)))
        res = x if self.downsample is None else self.downsample(x)
        return F.relu(h + res)


class Tcn(nn.Module):
    """[batch, features, time] -> logits [batch, time - skip, 2N+1, classes]."""

    def __init__(self):
        super().__init__()
        blocks, c_in = [], FEATURES
        for c_out, d in zip(CHANNELS, DILATIONS):
            blocks.append(TemporalBlock(c_in, c_out, KERNEL, d, DROPOUT))
            c_in = c_out
        self.blocks = nn.Sequential(*blocks)
        # The per-step head: one matrix product over all steps (a 1x1 convolution).
        self.head = nn.Linear(c_in, WINDOW * CLASSES)

    def forward(self, x, skip=0):
        h = self.blocks(x)[:, :, skip:]  # [b, c, t]
        z = self.head(h.transpose(1, 2))  # [b, t, window * classes]
        b, t, _ = z.shape
        return z.reshape(b, t, WINDOW, CLASSES)


def synthetic_data(samples, seed):
    """One long stretch of inputs [features, samples] and its labels [samples]."""
    g = torch.Generator().manual_seed(seed)
    x = torch.cumsum(torch.randn(FEATURES, samples, generator=g), dim=1) * 0.1
    labels = torch.empty(samples, dtype=torch.long)
    t = 0
    while t < samples:
        seg = int(torch.randint(40, 400, (1,), generator=g))
        labels[t : t + seg] = int(torch.randint(0, CLASSES, (1,), generator=g))
        t += seg
    return x, labels


def make_batch(x, labels, starts, input_len, skip):
    """Inputs [b, features, input_len] and targets [b, input_len - skip, 2N+1] (-1: none)."""
    xs = torch.stack([x[:, s : s + input_len] for s in starts])
    out_len = input_len - skip
    offsets = torch.arange(-TARGET_HALF, TARGET_HALF + 1)
    ys = []
    for s in starts:
        steps = torch.arange(s + skip, s + skip + out_len).unsqueeze(1) + offsets  # [t, w]
        valid = (steps >= 0) & (steps < labels.numel())
        y = torch.where(valid, labels[steps.clamp(0, labels.numel() - 1)], -1)
        ys.append(y)
    return xs, torch.stack(ys)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=10, help="steps per timed block")
    ap.add_argument("--reps", type=int, default=3, help="timed blocks")
    ap.add_argument("--warmup", type=int, default=10, help="untimed steps first")
    ap.add_argument(
        "--steps-per-epoch",
        type=int,
        default=0,
        help="optimiser steps of one epoch (gaitcast's count on the synthetic protocol); "
        "0: no epoch timing",
    )
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--crop", type=int, default=512, help="scored steps per crop (L)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    net = Tcn()
    params = sum(p.numel() for p in net.parameters())
    assert params == EXPECTED_PARAMETERS, f"{params} parameters, gaitcast's TCN has 66363"
    net.train()
    optim = torch.optim.AdamW(net.parameters(), lr=1e-3, weight_decay=1e-2)

    input_len = HISTORY + args.crop
    x, labels = synthetic_data(200_000, args.seed)
    g = torch.Generator().manual_seed(args.seed + 1)

    def step():
        starts = torch.randint(0, x.shape[1] - input_len, (args.batch,), generator=g).tolist()
        xb, yb = make_batch(x, labels, starts, input_len, HISTORY)
        optim.zero_grad(set_to_none=True)
        logits = net(xb, skip=HISTORY)  # [b, L, 121, 3]
        loss = F.cross_entropy(logits.reshape(-1, CLASSES), yb.reshape(-1), ignore_index=-1)
        loss.backward()
        optim.step()
        return loss.item()

    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads; TCN {params} params; "
        f"batch {args.batch} x ({HISTORY} + {args.crop}) samples, logits "
        f"[{args.batch}, {args.crop}, {WINDOW}, {CLASSES}]"
    )
    # As gaitcast's bench: a warm-up block, then `reps` timed blocks of `steps` steps; the
    # per-step time of a block is its seconds / steps.
    for _ in range(args.warmup):
        step()
    per_step = []
    for _ in range(args.reps):
        t0 = time.perf_counter()
        for _ in range(args.steps):
            step()
        per_step.append((time.perf_counter() - t0) / args.steps)
    med, best = statistics.median(per_step), min(per_step)
    print(
        f"  per step: median {med * 1e3:.1f} ms, min {best * 1e3:.1f} ms "
        f"({args.reps} blocks of {args.steps} steps after {args.warmup} warm-up steps)"
    )
    epoch_s = float("nan")
    if args.steps_per_epoch > 0:
        t0 = time.perf_counter()
        for _ in range(args.steps_per_epoch):
            step()
        epoch_s = time.perf_counter() - t0
        print(f"  one epoch: {args.steps_per_epoch} steps in {epoch_s:.2f} s")
    print(f"RESULT pytorch step_s={med:.6f} step_min_s={best:.6f} epoch_s={epoch_s:.4f}")


if __name__ == "__main__":
    main()
