#!/usr/bin/env python3
"""behave against PyTorch on this machine, alternated: each round runs `behave bench --backend
cpu --json` and then benches/pytorch_reference.py (the same network and workload), so that a
noisy hour hits both alike; prints every pair and the medians. The ratios in
docs/PERFORMANCE.md come from this command.

usage: python3 benches/vs_pytorch.py [--rounds 6] [--iters 5] [--threads 2] [--behave PATH [--behave PATH2]]
(PATH: a release build; two of them alternate with PyTorch in every round, and their ratio is
printed; default $CARGO_TARGET_DIR/release/behave, else target/release/behave;
`cargo build --release` first. PyTorch: `pip install torch==2.15.0`.)
"""
import argparse
import json
import os
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))


def default_behave():
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(HERE, "..", "target"))
    return os.path.join(target, "release", "behave")


def run_json(cmd):
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
        sys.exit(f"error: {' '.join(cmd)}: exit {done.returncode}: {last}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=6)
    p.add_argument("--iters", type=int, default=5)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--behave", action="append",
                   help="a behave binary; give it twice (before, after) to alternate two builds with PyTorch")
    a = p.parse_args()
    bins = a.behave or [default_behave()]
    for b in bins:
        if not os.access(b, os.X_OK):
            sys.exit(f"error: {b}: no behave binary (cargo build --release, or --behave PATH)")
    names = [f"behave{i + 1}" if len(bins) > 1 else "behave" for i in range(len(bins))]
    print(f"{'round':>5} " + " ".join(f"{n + ' ms':>11}" for n in names) + f" {'pytorch ms':>11} "
          + " ".join(f"{'ratio' + str(i + 1) if len(bins) > 1 else 'ratio':>7}" for i in range(len(bins)))
          + " " + " ".join(f"{'gen ' + n:>12}" for n in names) + f" {'gen pytorch':>12}")
    rows = []
    for r in range(1, a.rounds + 1):
        ours = [run_json([b, "bench", "--backend", "cpu", "--iters", str(a.iters), "--json"]) for b in bins]
        theirs = run_json([sys.executable, os.path.join(HERE, "pytorch_reference.py"), str(a.threads), str(a.iters)])
        train = [o["train_ms_per_iter"] for o in ours]
        gen = [o["generate_ms_per_step"] for o in ours]
        rows.append((train, theirs["train_ms_per_iter"], gen, theirs["generate_ms_per_step"]))
        print(f"{r:>5} " + " ".join(f"{t:>11.1f}" for t in train) + f" {theirs['train_ms_per_iter']:>11.1f} "
              + " ".join(f"{t / theirs['train_ms_per_iter']:>7.2f}" for t in train) + " "
              + " ".join(f"{g:>12.3f}" for g in gen) + f" {theirs['generate_ms_per_step']:>12.3f}", flush=True)
    med = statistics.median
    print(f"engine: {ours[0]['engine']}; torch {theirs['torch']}, {a.threads} threads, {a.iters} iterations a run")
    for i, (n, b) in enumerate(zip(names, bins)):
        train = med(t[i] / pt for t, pt, _, _ in rows)
        gen = med(g[i] / pg for _, _, g, pg in rows)
        print(f"{n} ({b}): training median {med(t[i] for t, _, _, _ in rows):.1f} ms, "
              f"median of per-round ratios {train:.2f}x PyTorch; generation {gen:.2f}x PyTorch")
    print(f"PyTorch: training median {med(pt for _, pt, _, _ in rows):.1f} ms")
    if len(bins) > 1:
        for i in range(1, len(bins)):
            t = med(tr[i] / tr[0] for tr, _, _, _ in rows)
            g = med(ge[i] / ge[0] for _, _, ge, _ in rows)
            print(f"{names[i]} / {names[0]}, per round (median): training {t:.2f}x, generation {g:.2f}x")


if __name__ == "__main__":
    main()
