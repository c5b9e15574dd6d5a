"""behave's bridge to Lab Streaming Layer (PyPI `pylsl`, which ships liblsl in its wheel).

    python3 -c <this file> in NAME     # an LSL skeleton stream named NAME → JSON lines on stdout
    python3 -c <this file> out NAME JOINT_NAMES_JSON   # JSON lines on stdin → an LSL stream named NAME

The stream (documented in docs/live.md, "Lab Streaming Layer"): type `Mocap`, 450 float32
channels at a nominal 30 Hz, one sample a Kinect v2 frame in the recordings' body schema: six body
slots × the 25 Kinect v2 joints in Kinect order × x, y, z in camera space (metres: x to the
sensor's left, y up, z away), channel (slot × 25 + joint) × 3 + axis, labelled
`s{slot}_{Joint}_{x|y|z}`; a joint at exactly 0, 0, 0 is untracked, and a slot whose 75 values are
all 0 (or NaN) holds no body. The sample's LSL timestamp is the frame's time.

`in` resolves the stream by name (waiting for it), then prints each sample as one line of
behave's live format (`{"t": …, "bodies": [null, {"joints": [{"x": …, "y": …, "z": …}, …]}, …]}`)
and exits when the outlet goes away (behave sees its sender disconnect). `out` creates the
outlet, waits (at most 10 s) for a consumer, prints `ready`, pushes every line's bodies at
`t` seconds after it started, and keeps the outlet open a second after its input ends so the
last samples are pulled. Only numbers cross; nothing read is evaluated.
"""
import json
import math
import sys
import time

import pylsl

JOINTS_PER_BODY = 25
SLOTS = 6
CHANNELS = SLOTS * JOINTS_PER_BODY * 3


def bodies_of(sample):
    bodies = []
    for s in range(SLOTS):
        values = sample[s * 75:(s + 1) * 75]
        if all(v == 0.0 or math.isnan(v) for v in values):
            bodies.append(None)
            continue
        joints = []
        for j in range(JOINTS_PER_BODY):
            x, y, z = values[3 * j:3 * j + 3]
            if any(math.isnan(v) for v in (x, y, z)):
                x = y = z = 0.0
            joints.append({"x": float(x), "y": float(y), "z": float(z)})
        bodies.append({"joints": joints})
    return bodies


def sample_of(bodies):
    out = [0.0] * CHANNELS
    for s, body in enumerate(bodies[:SLOTS]):
        if not body:
            continue
        for j, joint in enumerate(body.get("joints", [])[:JOINTS_PER_BODY]):
            for a, axis in enumerate("xyz"):
                out[(s * 25 + j) * 3 + a] = float(joint.get(axis, 0.0))
    return out


def inlet(name):
    while True:
        found = pylsl.resolve_byprop("name", name, timeout=1.0)
        if found:
            break
    info = found[0]
    if info.channel_count() != CHANNELS:
        print("error: LSL stream %r has %d channels, expected %d (6 slots x 25 joints x 3)" % (name, info.channel_count(), CHANNELS),
              file=sys.stderr, flush=True)
        sys.exit(2)
    stream = pylsl.StreamInlet(info, recover=False)
    stream.open_stream(timeout=10.0)
    while True:
        try:
            sample, t = stream.pull_sample(timeout=1.0)
        except pylsl.LostError:
            return
        if sample is None:
            continue
        print(json.dumps({"t": t, "bodies": bodies_of(sample)}, separators=(",", ":")), flush=True)


def outlet(name, joints):
    info = pylsl.StreamInfo(name, "Mocap", CHANNELS, 30.0, pylsl.cf_float32, "behave-" + name)
    channels = info.desc().append_child("channels")
    for s in range(SLOTS):
        for j in joints:
            for axis in "xyz":
                c = channels.append_child("channel")
                c.append_child_value("label", "s%d_%s_%s" % (s, j, axis))
                c.append_child_value("unit", "metres")
                c.append_child_value("type", "Position" + axis.upper())
    out = pylsl.StreamOutlet(info)
    out.wait_for_consumers(10.0)
    print("ready", flush=True)
    start = pylsl.local_clock()
    for line in sys.stdin:
        frame = json.loads(line)
        out.push_sample(sample_of(frame.get("bodies", [])), start + float(frame["t"]))
    time.sleep(1.0)


if __name__ == "__main__":
    try:
        if sys.argv[1] == "in":
            inlet(sys.argv[2])
        else:
            outlet(sys.argv[2], json.loads(sys.argv[3]))
    except KeyboardInterrupt:
        pass
    except Exception as e:  # one line, then a non-zero exit
        print("error %s: %s" % (type(e).__name__, str(e).replace("\n", " ")), file=sys.stderr, flush=True)
        sys.exit(1)
