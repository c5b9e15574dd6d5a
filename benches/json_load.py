"""Python's json.load on the same .joint files as `cargo bench --bench data` (the baseline of
docs/PERFORMANCE.md). Usage: python3 benches/json_load.py DIR"""
import json, os, sys, time, statistics

d = sys.argv[1]
paths = [os.path.join(d, f) for f in sorted(os.listdir(d)) if f.endswith(".joint")]
size = sum(os.path.getsize(p) for p in paths)
runs = []
for _ in range(5):
    t = time.perf_counter()
    for p in paths:
        with open(p) as f:
            json.load(f)
    runs.append(time.perf_counter() - t)
s = statistics.median(runs)
print(json.dumps({"bench": "python_json_load", "files": len(paths), "mb": round(size / 1e6, 1), "median_s": round(s, 4), "mb_per_s": round(size / 1e6 / s, 1)}))
