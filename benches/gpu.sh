#!/usr/bin/env bash
# The GPU figures of docs/PERFORMANCE.md, in one run on a machine with a real GPU (see there):
# builds (release), runs `behave bench --backend wgpu`, one epoch of the paper-sized synthetic set
# on wgpu, and the window's frame time while training under Xvfb; prints each figure.
#   bash benches/gpu.sh [WORK_DIR]      (default: a new temporary folder)
set -euo pipefail
cd "$(dirname "$0")/.."
work="${1:-$(mktemp -d)}"
mkdir -p "$work"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/behave-target}"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"

echo "== build (release)"
start=$(date +%s)
cargo build --release --locked --bin behave
behave="$CARGO_TARGET_DIR/release/behave"
echo "build: $(( $(date +%s) - start )) s"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null || echo "(no nvidia-smi)"

echo "== behave bench --backend wgpu"
"$behave" bench --backend wgpu --iters 10
"$behave" bench --backend wgpu --iters 10 --json > "$work/bench-wgpu.json"
"$behave" bench --backend cpu --iters 5 --json > "$work/bench-cpu.json"
cat "$work/bench-wgpu.json" "$work/bench-cpu.json"

echo "== one epoch of the paper-sized synthetic set on wgpu"
"$behave" synth --out "$work/paper-set" --per-scenario 250
start=$(date +%s.%N)
"$behave" train --data "$work/paper-set" --preset paper --set epochs=1 --backend wgpu --out "$work/run"
end=$(date +%s.%N)
awk -v a="$start" -v b="$end" 'BEGIN { printf "epoch (whole command, with loading and validation): %.1f s\n", b - a }'
tail -n 1 "$work/run/train.jsonl"

echo "== the window while training (Xvfb)"
if command -v xvfb-run >/dev/null; then
  xvfb-run -a -s "-screen 0 1600x1000x24" "$behave" view --measure 100 --while-training 2>&1 | tail -n 5
else
  echo "(no xvfb-run: skipped)"
fi
echo "files in $work"
