#!/usr/bin/env python3
"""behave against PyTorch on this machine, alternated: each round runs `behave bench --backend
cpu --json` and then benches/pytorch_reference.py (the same network and workload), so that a
noisy hour hits both alike; prints every pair and the medians. The ratios in
docs/PERFORMANCE.md come from this command.

usage: python3 benches/vs_pytorch.py [--rounds 6] [--iters 5] [--threads 2] [--behave PATH]
(PATH: a release build, default $CARGO_TARGET_DIR/release/behave, else target/release/behave;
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
    p.add_argument("--behave", default=default_behave())
    a = p.parse_args()
    if not os.access(a.behave, os.X_OK):
        sys.exit(f"error: {a.behave}: no behave binary (cargo build --release, or --behave PATH)")
    rows = []
    print(f"{'round':>5} {'behave ms':>10} {'pytorch ms':>11} {'ratio':>6} {'gen behave':>11} {'gen pytorch':>12}")
    for r in range(1, a.rounds + 1):
        ours = run_json([a.behave, "bench", "--backend", "cpu", "--iters", str(a.iters), "--json"])
        theirs = run_json([sys.executable, os.path.join(HERE, "pytorch_reference.py"), str(a.threads), str(a.iters)])
        row = (ours["train_ms_per_iter"], theirs["train_ms_per_iter"], ours["generate_ms_per_step"], theirs["generate_ms_per_step"])
        rows.append(row)
        print(f"{r:>5} {row[0]:>10.1f} {row[1]:>11.1f} {row[0] / row[1]:>6.2f} {row[2]:>11.3f} {row[3]:>12.3f}", flush=True)
    med = statistics.median
    train = med(o / t for o, t, _, _ in rows)
    gen = med(o / t for _, _, o, t in rows)
    print(f"engine: {ours['engine']}; torch {theirs['torch']}, {a.threads} threads, {a.iters} iterations a run")
    print(f"training: behave median {med(r[0] for r in rows):.1f} ms, PyTorch median {med(r[1] for r in rows):.1f} ms, "
          f"median of per-round ratios {train:.2f}x PyTorch")
    print(f"generation (one step at batch 1): median of per-round ratios {gen:.2f}x PyTorch")


if __name__ == "__main__":
    main()
