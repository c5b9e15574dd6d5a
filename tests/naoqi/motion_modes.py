"""How smoothly and how late the simulated Pepper follows behave's 10 Hz commands, for each way
the bridge can pass them on (docs/live.md, "Smooth motion"): the measurement behind the choice.

    python3 tests/naoqi/motion_modes.py BEHAVIOUR.json [BEHAVIOUR.json …] [--rounds N] [--modes A,B]

Each BEHAVIOUR.json is what `behave generate --out F.json` writes (each frame's `angles`, a
10 Hz step). For every mode it starts the bridge (assets/naoqi/bridge.py, as `behave live`
does) against a fresh simulated robot (sim_pepper.py, behave's joint table), sends the steps
at 10 Hz itself — rate-limited as the live loop does, to 0.8 of each joint's velocity limit a
step — so it knows when each step was given, and reads the robot's 50 Hz ticks back:

Over N rounds (`--rounds`, each with a new simulator and bridge, so the two 50 Hz loops meet
at another phase each time):

- **still**: the share of the ticks between two steps at which a joint stood still, over the
  joints and steps where the commanded motion went on (the step's target was somewhere else
  than the joint, and the next step's target somewhere else again) — the stop-and-go;
- **lag p95**: from the moment a step was given to the bridge until the joint was within 2 mrad
  of that step's target or past it (within a second), p95 over such joints and steps;
- **roughness**: the joints' mean absolute acceleration over the moving ticks (rad/s²): what a
  filter would take away.

Modes (`behave live --motion`, and the bridge's measuring knobs BEHAVE_SHARE_HORIZON_S,
BEHAVE_SHARE_LEAD, BEHAVE_BRIDGE_REACH_TICKS): `one-share` (every joint at 0.8, the
stop-and-go), `per-joint` (behave's default: each joint's share for a 100 ms horizon, its target
led half a step beyond), the same without the lead at the earlier 110 ms horizon and with other
leads, `interpolated` (setpoints at 50 Hz along the way, reaching each in one tick or 0.8), and
the default or interpolated behind a first-order low-pass on the steps (`+ema`, α = 0.5 a step,
as a teleoperation filters a pose estimator's jitter). Prints one
markdown table; run it on a quiet machine (the simulator's and the bridge's timing is the
measurement).
"""
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
BRIDGE = os.path.join(HERE, "..", "..", "assets", "naoqi", "bridge.py")
SIM = os.path.join(HERE, "sim_pepper.py")
NAMES = [
    "HipPitch", "HeadPitch", "LShoulderPitch", "LShoulderRoll", "LElbowYaw",
    "LElbowRoll", "RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll",
]
# behave's joint table (src/robot/mod.rs: PepperJoint::limits, max_velocity), as `behave live`
# passes it to the bridge and the integration tests to the simulator.
LIMITS = {
    "HipPitch": (-1.0385, 1.0385, 2.93), "HeadPitch": (-0.7069, 0.6370, 9.23),
    "LShoulderPitch": (-2.0857, 2.0857, 7.34), "LShoulderRoll": (0.0087, 1.5621, 9.23),
    "LElbowYaw": (-2.0857, 2.0857, 7.34), "LElbowRoll": (-1.5621, -0.0087, 9.23),
    "RShoulderPitch": (-2.0857, 2.0857, 7.34), "RShoulderRoll": (-1.5621, -0.0087, 9.23),
    "RElbowYaw": (-2.0857, 2.0857, 7.34), "RElbowRoll": (0.0087, 1.5621, 9.23),
}
VMAX = [LIMITS[n][2] for n in NAMES]
JOINTS = [list(LIMITS[n]) for n in NAMES]
REST = [0.0] * 10
STEP_S = 0.1
SPEED_FRACTION = 0.8
MODES = {  # name: (the bridge's environment, the commands' `motion`, the EMA's α or None)
    "one-share": ({}, "one-share", None),
    "per-joint": ({}, "per-joint", None),
    "per-joint without lead (horizon 110 ms)": ({"BEHAVE_SHARE_HORIZON_S": "0.11", "BEHAVE_SHARE_LEAD": "0"}, "per-joint", None),
    "per-joint lead 0.3": ({"BEHAVE_SHARE_LEAD": "0.3"}, "per-joint", None),
    "per-joint lead 1.0": ({"BEHAVE_SHARE_LEAD": "1.0"}, "per-joint", None),
    "interpolated": ({}, "interpolated", None),
    "interpolated reach 0.8 tick": ({"BEHAVE_BRIDGE_REACH_TICKS": "0.8"}, "interpolated", None),
    "per-joint+ema": ({}, "per-joint", 0.5),
    "interpolated+ema": ({}, "interpolated", 0.5),
}


def steps_of(path):
    with open(path) as f:
        b = json.load(f)
    assert b["layout"]["angle_names"] == NAMES and b["layout"]["hz"] == 10, path
    rows = [f["angles"] for f in b["frames"]]
    out, last = [], None
    for row in rows:
        row = [min(LIMITS[n][1], max(LIMITS[n][0], float(a))) for n, a in zip(NAMES, row)]
        if last is not None:  # the live loop's rate limit
            row = [l + max(-SPEED_FRACTION * v * STEP_S, min(SPEED_FRACTION * v * STEP_S, a - l)) for a, l, v in zip(row, last, VMAX)]
        out.append(row)
        last = row
    return out


def run(mode, steps, tmp):
    env_extra, motion, ema = MODES[mode]
    log = os.path.join(tmp, "%s.jsonl" % mode)
    sim = subprocess.Popen([sys.executable, SIM, log, "--limits", json.dumps(LIMITS)], stdin=subprocess.PIPE,
                           stdout=subprocess.PIPE, text=True)
    url = ""
    while not url.startswith("tcp://"):  # libqi may warn on standard output first
        url = sim.stdout.readline().strip()
    env = dict(os.environ, **env_extra)
    bridge = subprocess.Popen([sys.executable, "-c", open(BRIDGE).read(), url, os.path.join(tmp, mode + ".state"), "on",
                               json.dumps(REST), json.dumps(JOINTS)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
    while bridge.stdout.readline().strip() != "ready":
        pass
    given, filtered = [], None
    t = time.time()
    for seq, row in enumerate(steps):
        target = row if ema is None or filtered is None else [f + ema * (a - f) for a, f in zip(row, filtered)]
        filtered = target
        t += STEP_S
        time.sleep(max(0.0, t - time.time()))
        given.append((time.time(), row))
        bridge.stdin.write(json.dumps({"seq": seq, "names": NAMES, "angles": target, "max_share": SPEED_FRACTION, "motion": motion}) + "\n")
        bridge.stdin.flush()
    time.sleep(0.3)
    end = time.time()
    bridge.stdin.write(json.dumps({"bye": True}) + "\n")
    bridge.stdin.close()
    bridge.wait(timeout=30)
    sim.stdin.close()
    sim.wait(timeout=10)
    states = []
    with open(log) as f:
        for line in f:
            c = json.loads(line)
            if c["method"] == "state" and given[0][0] - 0.2 <= c["t"] <= end:
                states.append((c["t"], c["angles"]))
    return given, states


def measure(given, states):
    still = ticks = 0
    lags, rough = [], []
    for j in range(10):
        for (t0, s0), (t1, s1) in zip(given, given[1:]):
            a0, a1 = s0[j], s1[j]
            before = [s for t, s in states if t <= t0]
            if not before:
                continue
            at = before[-1][j]
            if abs(a0 - at) < 1e-3 or abs(a1 - a0) < 1e-3:
                continue
            inside = [s for t, s in states if t0 + 0.021 < t < t1 - 0.001]
            for p, q in zip(inside, inside[1:]):
                ticks += 1
                still += abs(q[j] - p[j]) < 1e-6
            for t, s in states:
                if t0 <= t <= t0 + 1.0 and (abs(s[j] - a0) < 2e-3 or (s[j] - a0) * (at - a0) < 0):
                    lags.append(t - t0)
                    break
        xs = [s[j] for _, s in states]
        for p, q, r in zip(xs, xs[1:], xs[2:]):
            if q != p or r != q:
                rough.append(abs(r - 2 * q + p) / 0.02 ** 2)
    lags.sort()
    return still / max(1, ticks), lags[min(len(lags) - 1, len(lags) * 95 // 100)], sum(rough) / max(1, len(rough)), ticks


def main():
    args = sys.argv[1:]
    rounds = int(args[args.index("--rounds") + 1]) if "--rounds" in args else 1
    modes = args[args.index("--modes") + 1].split(",") if "--modes" in args else list(MODES)
    files = [a for i, a in enumerate(args) if not a.startswith("--") and (i == 0 or args[i - 1] not in ("--rounds", "--modes"))]
    print("%d rounds a mode and recording: still (mean, the worst round) / lag p95 (median round) / roughness (mean)" % rounds)
    print("| mode | " + " | ".join(os.path.basename(f) for f in files) + " |")
    print("| --- |" + " ---: |" * len(files))
    with tempfile.TemporaryDirectory() as tmp:
        for mode in modes:
            cells = []
            for path in files:
                steps = steps_of(path)
                runs = [measure(*run(mode, steps, tmp)) for _ in range(rounds)]
                still = sum(r[0] for r in runs) / rounds
                worst = max(r[0] for r in runs)
                lag = sorted(r[1] for r in runs)[rounds // 2]
                rough = sum(r[2] for r in runs) / rounds
                cells.append("%.2f %% (worst %.2f %%) / %.0f ms / %.1f rad/s²" % (100 * still, 100 * worst, 1e3 * lag, rough))
            print("| %s | %s |" % (mode, " | ".join(cells)), flush=True)


if __name__ == "__main__":
    main()
