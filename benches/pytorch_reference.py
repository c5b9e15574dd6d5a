#!/usr/bin/env python3
"""The network and workload of `behave bench`, in PyTorch on the CPU: what a researcher would
otherwise write, timed on the same machine (docs/PERFORMANCE.md cites the pairs).

Network (the paper's sizes, docs/model.md): encoder LSTM(25 -> 256), z = Linear(256 -> 128),
the decoder's initial state tanh(Linear(128 -> 2 x 512)), decoder LSTMCell([10 + 128] -> 512)
with z at every step, pose = Linear(512 -> 10); discriminator LSTM(10 -> 512) over 5 poses,
logit = Linear(512 -> 1) of its last state.

One training iteration (as src/model/bench.rs): a batch of 100 random windows; a rollout of
7 windows (l = 30, n = 5: 35 decoder steps), the 7 user windows encoded as one batch, the first
window decoded with teacher forcing (p = 0.5, one draw per step for the batch, on the first
n - 1 steps), each next window seeded by the last generated pose; a D step
(0.5 BCE(D(real), 1) + 0.5 BCE(D(generated, detached), 0)) and a G step
(100 MSE(first window) + 10 BCE(D(generated), 1)), each with global norm clipping at 1.0 and
Adam (lr 1e-5, eps 1e-8). Generation: one closed-loop step at batch 1 (encode 15 user poses,
decode one pose, read it back), fed back into the next.

usage: python3 benches/pytorch_reference.py [THREADS=2] [ITERATIONS=5]
prints one JSON line: {"train_ms_per_iter", "warm_up_ms", "generate_ms_per_step",
"peak_rss_mb", "threads", "iterations", "torch"}
"""
import json
import resource
import sys
import time

import torch
import torch.nn as nn

USER, ROBOT, Z, ENC, DEC, DISC = 25, 10, 128, 256, 512, 512
M, N, L, BATCH = 15, 5, 30, 100
WINDOWS = L // N + 1


class Generator(nn.Module):
    def __init__(self):
        super().__init__()
        self.encoder = nn.LSTM(USER, ENC, batch_first=True)
        self.to_z = nn.Linear(ENC, Z)
        self.init_state = nn.Linear(Z, 2 * DEC)
        self.decoder = nn.LSTMCell(ROBOT + Z, DEC)
        self.out = nn.Linear(DEC, ROBOT)

    def encode(self, users):
        """users [K, M, USER] -> z [K, Z]."""
        _, (h, _) = self.encoder(users)
        return self.to_z(h[-1])

    def decode(self, z, seed, steps, target=None, force=()):
        """Closed loop from `seed` [B, ROBOT]; where force[s], step s + 1 is fed target[:, s]."""
        hc = torch.tanh(self.init_state(z))
        h, c = hc[:, :DEC].contiguous(), hc[:, DEC:].contiguous()
        pose, poses = seed, []
        for s in range(steps):
            h, c = self.decoder(torch.cat([pose, z], dim=1), (h, c))
            y = self.out(h)
            poses.append(y)
            pose = target[:, s] if (target is not None and s < len(force) and force[s]) else y
        return torch.stack(poses, dim=1)

    def rollout(self, users, seed, target, force):
        """users [B, M + L, USER]: the first window (teacher forcing) and the last (for D)."""
        b = users.shape[0]
        windows = torch.cat([users[:, N * k:N * k + M] for k in range(WINDOWS)], dim=0)
        zs = self.encode(windows).view(WINDOWS, b, Z)
        first = self.decode(zs[0], seed, N, target, force)
        last, pose = first, first[:, -1]
        for k in range(1, WINDOWS):
            last = self.decode(zs[k], pose, N)
            pose = last[:, -1]
        return first, last

    def step(self, users, pose):
        return self.decode(self.encode(users), pose, 1)[:, 0]


class Discriminator(nn.Module):
    def __init__(self):
        super().__init__()
        self.lstm = nn.LSTM(ROBOT, DISC, batch_first=True)
        self.logit = nn.Linear(DISC, 1)

    def forward(self, poses):
        _, (h, _) = self.lstm(poses)
        return self.logit(h[-1])


def main():
    threads = int(sys.argv[1]) if len(sys.argv) > 1 else 2
    iterations = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    g, d = Generator(), Discriminator()
    opt_g = torch.optim.Adam(g.parameters(), lr=1e-5, eps=1e-8)
    opt_d = torch.optim.Adam(d.parameters(), lr=1e-5, eps=1e-8)
    bce = nn.BCEWithLogitsLoss()

    def iteration():
        users = torch.rand(BATCH, M + L, USER)
        seed, target, real = torch.rand(BATCH, ROBOT), torch.rand(BATCH, N, ROBOT), torch.rand(BATCH, N, ROBOT)
        force = [bool(x) for x in (torch.rand(N - 1) < 0.5)]
        first, last = g.rollout(users, seed, target, force)
        ones, zeros = torch.ones(BATCH, 1), torch.zeros(BATCH, 1)
        opt_d.zero_grad()
        loss_d = 0.5 * bce(d(real), ones) + 0.5 * bce(d(last.detach()), zeros)
        loss_d.backward()
        nn.utils.clip_grad_norm_(d.parameters(), 1.0)
        opt_d.step()
        opt_g.zero_grad()
        loss_g = 100.0 * nn.functional.mse_loss(first, target) + 10.0 * bce(d(last), ones)
        loss_g.backward()
        nn.utils.clip_grad_norm_(g.parameters(), 1.0)
        opt_g.step()

    started = time.perf_counter()
    iteration()
    warm_up_ms = (time.perf_counter() - started) * 1e3
    started = time.perf_counter()
    for _ in range(iterations):
        iteration()
    train_ms = (time.perf_counter() - started) * 1e3 / max(iterations, 1)

    warm, steps = 10, 200
    with torch.no_grad():
        users, pose = torch.rand(1, M, USER), torch.rand(1, ROBOT)
        for k in range(warm + steps):
            if k == warm:
                started = time.perf_counter()
            pose = g.step(users, pose)
            # A robot needs the pose every tick: reading it back is part of the step.
            _ = pose.tolist()
    generate_ms = (time.perf_counter() - started) * 1e3 / steps

    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps({
        "train_ms_per_iter": train_ms,
        "warm_up_ms": warm_up_ms,
        "generate_ms_per_step": generate_ms,
        "peak_rss_mb": peak_mb,
        "threads": threads,
        "iterations": iterations,
        "torch": torch.__version__,
    }))


if __name__ == "__main__":
    main()
