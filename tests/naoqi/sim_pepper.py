"""A simulated Pepper for behave's tests: a standalone libqi session (NAOqi's own protocol, the
`qi` package) on 127.0.0.1 serving ALMotion, ALAutonomousLife and ALMemory as a robot answers
them, recording every call and state change, with the time it arrived, as one JSON line in the
file given (flushed per line).

    python3 sim_pepper.py CALLS.jsonl [PORT] [--delay S] [--limits JSON] [--clipped CHAIN]

- **It moves.** ALMotion integrates each joint at 50 Hz toward its latest target with
  `setAngles`' semantics: each call replaces the joint's target, the joint moves at the call's
  speed share of its velocity limit (`--limits`: `{"HipPitch": [lo, hi, vmax], …}`, behave's
  table; a joint without limits moves at 1 rad/s and is not clamped) and stops at the target.
  `getAngles(names, useSensors)` answers where the joints are; every tick's angles are written
  as a `state` line, so a test can see the motion the robot made between commands.
- **Its services keep state**: `ALAutonomousLife` (state `solitary`, every ability on at start),
  breathing and the arms' external collision protection (on at start), the fall manager (on;
  any call to change it is recorded, so a test can check none came). `wakeUp`, `rest`,
  `angleInterpolation`, `move` and `stopMove` are recorded.
- `--delay S`: every `setAngles` takes S seconds to answer (a robot on a slow network).
- `--clipped CHAIN`: ALMemory's `ALMotion/Safety/ChainVelocityClipped` reports CHAIN clipped.
- `--auth FILE`: a NAOqi 2.9 robot: its endpoint is `tcps://` with libqi's authentication, the
  user on FILE's first line and the password on its second (`naoqi29.py`; the plain session
  behind it keeps a free port of its own); every attempt is recorded as an `authenticate` line
  (the user and whether it was accepted, never the password).

Prints its endpoint (tcp://127.0.0.1:PORT, or tcps://… with --auth) on the first line of
standard output, then serves until its standard input closes.
"""
import json
import sys
import threading
import time

import qi

TICK_S = 0.02
NAMES = [
    "HipPitch", "HeadPitch", "LShoulderPitch", "LShoulderRoll", "LElbowYaw",
    "LElbowRoll", "RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll",
]


class Log:
    def __init__(self, path):
        self.out = open(path, "a", buffering=1)
        self.lock = threading.Lock()

    def write(self, method, **args):
        with self.lock:
            self.out.write(json.dumps(dict(method=method, t=time.time(), **args)) + "\n")


class Motion:
    def __init__(self, log, limits, delay):
        self.log, self.limits, self.delay = log, limits, delay
        self.lock = threading.Lock()
        self.angles = {n: 0.0 for n in NAMES}
        self.targets = {}  # joint -> (target, rad/s)
        self.breath = True
        self.arms_protection = True
        self.fall_manager = True
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self):
        next_t = time.time()
        while True:
            with self.lock:
                for n, (target, speed) in list(self.targets.items()):
                    a = self.angles[n]
                    step = speed * TICK_S
                    if abs(target - a) <= step:
                        self.angles[n] = target
                        del self.targets[n]
                    else:
                        self.angles[n] = a + step if target > a else a - step
                state = [self.angles[n] for n in NAMES]
            self.log.write("state", angles=state)
            next_t += TICK_S
            time.sleep(max(0.0, next_t - time.time()))

    def _clamp(self, name, angle):
        if name in self.limits:
            lo, hi, _ = self.limits[name]
            return min(hi, max(lo, angle))
        return angle

    def setAngles(self, names, angles, speed):
        names = [names] if isinstance(names, str) else list(names)
        angles = [angles] if isinstance(angles, (int, float)) else list(angles)
        speed = float(speed)
        self.log.write("setAngles", names=names, angles=[float(a) for a in angles], speed=speed)
        if self.delay:
            time.sleep(self.delay)
        with self.lock:
            for n, a in zip(names, angles):
                vmax = self.limits[n][2] if n in self.limits else 1.0
                self.angles.setdefault(n, 0.0)
                self.targets[n] = (self._clamp(n, float(a)), max(0.0, min(1.0, speed)) * vmax)

    def getAngles(self, names, use_sensors):
        names = [names] if isinstance(names, str) else list(names)
        with self.lock:
            return [float(self.angles.get(n, 0.0)) for n in names]

    def wakeUp(self):
        self.log.write("wakeUp")

    def rest(self):
        self.log.write("rest")

    def getBreathEnabled(self, chain):
        return self.breath

    def setBreathEnabled(self, chain, on):
        self.breath = bool(on)
        self.log.write("setBreathEnabled", chain=str(chain), on=bool(on))

    def getExternalCollisionProtectionEnabled(self, chain):
        return self.arms_protection

    def setExternalCollisionProtectionEnabled(self, chain, on):
        self.arms_protection = bool(on)
        self.log.write("setExternalCollisionProtectionEnabled", chain=str(chain), on=bool(on))

    def getFallManagerEnabled(self):
        return self.fall_manager

    def setFallManagerEnabled(self, on):
        self.fall_manager = bool(on)
        self.log.write("setFallManagerEnabled", on=bool(on))

    def angleInterpolation(self, names, angleLists, timeLists, isAbsolute):
        self.log.write(
            "angleInterpolation",
            names=list(names),
            angleLists=[[float(a) for a in l] for l in angleLists],
            timeLists=[[float(t) for t in l] for l in timeLists],
            isAbsolute=bool(isAbsolute),
        )

    def move(self, x, y, theta):
        self.log.write("move", x=float(x), y=float(y), theta=float(theta))

    def stopMove(self):
        self.log.write("stopMove")


class AutonomousLife:
    def __init__(self, log):
        self.log = log
        self.state = "solitary"
        self.abilities = {a: True for a in ["BasicAwareness", "BackgroundMovement", "ListeningMovement", "SpeakingMovement"]}

    def getState(self):
        return self.state

    def setState(self, state):
        self.state = str(state)
        self.log.write("setState", state=self.state)

    def getAutonomousAbilityEnabled(self, name):
        return self.abilities.get(str(name), False)

    def setAutonomousAbilityEnabled(self, name, on):
        self.abilities[str(name)] = bool(on)
        self.log.write("setAutonomousAbilityEnabled", ability=str(name), on=bool(on))


class Memory:
    def __init__(self, clipped):
        self.clipped = clipped

    def getData(self, key):
        if key == "ALMotion/Safety/ChainVelocityClipped":
            return [self.clipped] if self.clipped else []
        raise RuntimeError("no data for %s" % key)


def main():
    args = sys.argv[1:]
    opt = lambda name, default: args[args.index(name) + 1] if name in args else default
    positional = [a for i, a in enumerate(args) if not a.startswith("--") and (i == 0 or not args[i - 1].startswith("--"))]
    log = Log(positional[0])
    port = int(positional[1]) if len(positional) > 1 else 0
    limits = {k: tuple(v) for k, v in json.loads(opt("--limits", "{}")).items()}
    session = qi.Session()
    # Behind a 2.9 front (--auth) the plain session takes a free port and the front `port`.
    session.listenStandalone("tcp://127.0.0.1:%d" % (0 if "--auth" in args else port))
    session.registerService("ALMotion", Motion(log, limits, float(opt("--delay", "0"))))
    session.registerService("ALAutonomousLife", AutonomousLife(log))
    session.registerService("ALMemory", Memory(opt("--clipped", "")))
    endpoint = [e for e in session.endpoints() if e.startswith("tcp://127.0.0.1")][0]
    if "--auth" in args:
        import naoqi29
        with open(opt("--auth", "")) as f:
            user, password = f.readline().strip(), f.readline().strip()
        front = naoqi29.Front(int(endpoint.rsplit(":", 1)[1]), user, password,
                              lambda who, ok: log.write("authenticate", user=who, accepted=ok), port)
        endpoint = front.url
    print(endpoint, flush=True)
    sys.stdin.read()


if __name__ == "__main__":
    main()
