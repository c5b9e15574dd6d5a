"""behave's bridge to a robot over NAOqi's own protocol (libqi: `pip install qi`).

`behave live --to naoqi://IP:PORT` starts it as

    python3 -c <this file> tcp://IP:PORT STATE_FILE ARMS_PROTECTION REST_ANGLES_JSON VMAX_JSON

and writes one JSON object a line to its standard input:

    {"seq": 12, "names": ["HipPitch", ...], "angles": [0.1, ...], "max_share": 0.8, "fixed": false}

and `{"bye": true}` once its own way back to rest has been sent.

It looks after the robot as people who stream to a Pepper do:

- **Prepared before the first command.** What it changes is saved first, to STATE_FILE (written
  atomically): Autonomous Life's state and its abilities (BasicAwareness, BackgroundMovement,
  ListeningMovement, SpeakingMovement), breathing, and the arms' external collision protection.
  Then the abilities off, Autonomous Life `disabled`, `wakeUp()` (which turns reflexes back on,
  so what follows comes after it), breathing off, the arms' protection as asked (`on`/`off`).
  The fall manager is never touched.
- **Commands that do not stop and go.** `setAngles` holds a reached target, so one share for all
  joints (fast enough for the largest step) makes every other joint arrive early and wait. Each
  joint gets its own call instead, at the share of its velocity limit (VMAX_JSON, rad/s) that
  takes it from where the robot says it is now (`getAngles(names, True)`) to the new target in
  HORIZON_S, a little more than the 100 ms until the next command: it is still moving when the
  next target comes, and being short of a target is made up at the next step (docs/live.md,
  "Smooth motion", measures the horizon). At most `max_share`; `fixed`: every joint at
  `max_share` (the stop-and-go, for comparison). Every call is asynchronous: a slow robot never
  blocks the reading of the next command; while three commands are still in flight a new one is
  skipped (`skip SEQ`).
- **Given back on every exit.** When its input closes (the loop ended, or behave was killed: the
  pipe closes with it), on SIGTERM, or on an error, what was saved is restored and STATE_FILE
  removed; unless behave said `bye` (its own way back to rest sent), the bridge first takes the
  arms and trunk slowly to the rest pose (a fifth of top speed). SIGINT is left to behave (a
  Ctrl-C in a terminal reaches both), which ends the session and closes the input. A bridge killed with -9 leaves STATE_FILE behind; the next bridge started with it
  restores that first (`restored`), then saves and prepares anew.

It prints `ready` once prepared, `ok SEQ` as each command completes, `sensed T A0 … A9` (the
robot's own joint angles, `getAngles(names, True)`, every 50 ms), `clipped CHAINS` when the robot
reports the arms' speed clipped near an obstacle, `restored previous` when a killed session's
state was put back first, `restored` once the robot is given back, and exits
non-zero on any error (the loop restarts it). Only numbers and joint names from behave reach the
robot; nothing read from the input is evaluated.
"""
import json
import os
import signal
import sys
import threading
import time

import qi

ABILITIES = ["BasicAwareness", "BackgroundMovement", "ListeningMovement", "SpeakingMovement"]
NAMES = [
    "HipPitch", "HeadPitch", "LShoulderPitch", "LShoulderRoll", "LElbowYaw",
    "LElbowRoll", "RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll",
]
MAX_IN_FLIGHT = 3
HORIZON_S = float(os.environ.get("BEHAVE_SHARE_HORIZON_S", "0.11"))
MIN_SHARE = 0.001
SENSE_WAIT_MS = 30
SLOW_SHARE = 0.2
SLOW_RETURN_S = 3.0
SENSE_EVERY_S = 0.05
CLIPPED_KEY = "ALMotion/Safety/ChainVelocityClipped"
out_lock = threading.Lock()


def say(line):
    with out_lock:
        print(line, flush=True)


def optional(session, name):
    """A service the robot may not have (a NAOqi without Autonomous Life, a simulator)."""
    try:
        return session.service(name)
    except Exception:
        return None


def save(session, motion):
    life = optional(session, "ALAutonomousLife")
    state = {"breath": bool(motion.getBreathEnabled("Body")),
             "arms_protection": bool(motion.getExternalCollisionProtectionEnabled("Arms"))}
    if life is not None:
        state["life"] = str(life.getState())
        state["abilities"] = {a: bool(life.getAutonomousAbilityEnabled(a)) for a in ABILITIES}
    return state


def write_state(path, state):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(state, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def restore(session, motion, state):
    """What `save` read, put back: breathing and the arms' protection, then the abilities and
    Autonomous Life's state last (it may move the robot, so the motors stay as they are until then)."""
    if "arms_protection" in state:
        motion.setExternalCollisionProtectionEnabled("Arms", bool(state["arms_protection"]))
    if "breath" in state:
        motion.setBreathEnabled("Body", bool(state["breath"]))
    life = optional(session, "ALAutonomousLife") if "life" in state else None
    if life is not None:
        for a, on in state.get("abilities", {}).items():
            if a in ABILITIES:
                life.setAutonomousAbilityEnabled(a, bool(on))
        if state["life"] in ("solitary", "interactive", "disabled", "safeguard"):
            life.setState(state["life"])


def prepare(session, motion, arms_protection):
    life = optional(session, "ALAutonomousLife")
    if life is not None:
        for a in ABILITIES:
            life.setAutonomousAbilityEnabled(a, False)
        life.setState("disabled")
    motion.wakeUp()
    motion.setBreathEnabled("Body", False)
    motion.setExternalCollisionProtectionEnabled("Arms", arms_protection)


class Stop(Exception):
    pass


def on_signal(signum, frame):
    raise Stop()


def sense(motion, stopped):
    while not stopped.is_set():
        t = time.time()
        try:
            angles = motion.getAngles(NAMES, True)
            say("sensed %.4f %s" % (t, " ".join("%.6f" % float(a) for a in angles)))
        except Exception:
            pass
        stopped.wait(max(0.0, SENSE_EVERY_S - (time.time() - t)))


def watch_clipping(memory, stopped):
    last = None
    while not stopped.is_set():
        try:
            value = memory.getData(CLIPPED_KEY)
            chains = [str(c) for c in value] if isinstance(value, (list, tuple)) else []
            if chains and chains != last:
                say("clipped %s" % ",".join(chains))
            last = chains
        except Exception:
            pass
        stopped.wait(0.5)


def slow_return(motion, rest):
    """The robot to `rest` at a fifth of top speed, waiting for it (at most SLOW_RETURN_S)."""
    motion.setAngles(NAMES, rest, SLOW_SHARE)
    deadline = time.time() + SLOW_RETURN_S
    while time.time() < deadline:
        now = motion.getAngles(NAMES, True)
        if max(abs(float(a) - b) for a, b in zip(now, rest)) < 0.02:
            return
        time.sleep(0.05)


def shares(motion, angles, previous, vmax, max_share, fixed):
    """Each joint's speed share for the step to `angles` (see the module's doc): from where the
    robot says it is, or — when it does not answer within SENSE_WAIT_MS (a slow robot must not
    hold the bridge up) — from the previous targets, as if they were reached."""
    if fixed:
        return [max_share] * len(angles)
    try:
        now = [float(a) for a in motion.getAngles(NAMES, True, _async=True).value(SENSE_WAIT_MS)]
    except Exception:
        now = previous or angles
    return [min(max_share, max(MIN_SHARE, abs(a - n) / (v * HORIZON_S))) for a, n, v in zip(angles, now, vmax)]


def main(url, state_file, arms_protection, rest, vmax):
    session = qi.Session()
    session.connect(url)
    motion = session.service("ALMotion")
    if os.path.exists(state_file):
        with open(state_file) as f:
            left = json.load(f)
        restore(session, motion, left)
        os.remove(state_file)
        say("restored previous")
    saved = save(session, motion)
    write_state(state_file, saved)
    stopped = threading.Event()
    try:
        prepare(session, motion, arms_protection)
        threading.Thread(target=sense, args=(motion, stopped), daemon=True).start()
        memory = optional(session, "ALMemory")
        if memory is not None:
            threading.Thread(target=watch_clipping, args=(memory, stopped), daemon=True).start()
        say("ready")
        in_flight = []
        previous = None
        bye = False
        for line in sys.stdin:
            cmd = json.loads(line)
            if cmd.get("bye"):
                bye = True
                continue
            seq = int(cmd["seq"])
            # A robot gone away fails the asynchronous calls instead of raising: leave, and the
            # loop starts a bridge again.
            if not session.isConnected():
                raise RuntimeError("the robot closed the connection")
            failed = [f for f in in_flight if f.isFinished() and f.hasError()]
            if failed:
                raise RuntimeError(failed[0].error())
            in_flight = [f for f in in_flight if not f.isFinished()]
            if len(in_flight) >= MAX_IN_FLIGHT:
                say("skip %d" % seq)
                continue
            names = [str(n) for n in cmd["names"]]
            angles = [float(a) for a in cmd["angles"]]
            max_share = min(1.0, max(MIN_SHARE, float(cmd["max_share"])))
            speeds = shares(motion, angles, previous, vmax, max_share, bool(cmd.get("fixed", False)))
            previous = angles
            calls = [motion.setAngles(n, a, s, _async=True) for n, a, s in zip(names, angles, speeds)]
            last = calls[-1]
            last.addCallback(lambda f, seq=seq: say("ok %d" % seq) if not f.hasError() else None)
            in_flight.append(last)
        if not bye:
            slow_return(motion, rest)
    finally:
        stopped.set()
        restore(session, motion, saved)
        os.remove(state_file)
        say("restored")


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        floats = lambda arg: [float(a) for a in json.loads(arg)]
        main(sys.argv[1], sys.argv[2], sys.argv[3] == "on", floats(sys.argv[4]), floats(sys.argv[5]))
    except Stop:
        sys.exit(0)
    except Exception as e:  # one line for the loop's log, then a non-zero exit
        print("error %s: %s" % (type(e).__name__, str(e).replace("\n", " ")), file=sys.stderr, flush=True)
        sys.exit(1)
