"""behave's bridge to a robot over NAOqi's own protocol (libqi: `pip install qi`).

`behave live --to naoqi://IP:PORT` starts it as

    python3 -c <this file> tcp://IP:PORT STATE_FILE ARMS_PROTECTION REST_ANGLES_JSON JOINTS_JSON

(JOINTS_JSON: each joint's `[lower, upper, velocity limit]`, radians and rad/s, in NAMES' order)

(`--to naoqis://IP:PORT`, NAOqi 2.8/2.9: `tcps://IP:PORT`, with the user and the password in the
environment, BEHAVE_NAOQI_USER and BEHAVE_NAOQI_PASSWORD, never on a command line), and writes one JSON object a line to its standard input:

    {"seq": 12, "names": ["HipPitch", ...], "angles": [0.1, ...], "max_share": 0.8, "motion": "per-joint"}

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
  joint gets its own call instead, at the share of its velocity limit (JOINTS_JSON) that takes it
  from where the robot says it is now (`getAngles(names, True)`) to the new target in HORIZON_S,
  the 100 ms until the next command — and aimed LEAD (half) a step beyond that target, inside
  the joint's limits, so a next command that comes late finds the joint still moving, not
  standing at the target, and one on time retargets it from where it should be (a
  robot whose commands stop overshoots the last target by at most half a step). Being short of
  a target is made up at the next step (docs/live.md, "Smooth motion", measures the horizon
  and the lead). At most `max_share`. `motion` "one-share": every joint
  at `max_share` (the stop-and-go, for comparison); "interpolated": setpoints at 50 Hz along the
  way instead (`Pacer`; measured against the shares in docs/live.md). Every call is
  asynchronous: a slow robot never blocks the reading of the next command; while three commands
  are still in flight a new one is skipped (`skip SEQ`; interpolated: a step replaced before a
  setpoint of it went out).
- **Given back on every exit.** When its input closes (the loop ended, or behave was killed: the
  pipe closes with it), on SIGTERM, or on an error, what was saved is restored and STATE_FILE
  removed; unless behave said `bye` (its own way back to rest sent), the bridge first takes the
  arms and trunk slowly to the rest pose (a fifth of top speed). SIGINT is left to behave (a
  Ctrl-C in a terminal reaches both), which ends the session and closes the input. A bridge killed with -9 leaves STATE_FILE behind; the next bridge started with it
  restores that first (`restored`), then saves and prepares anew.

- **NAOqi 2.8/2.9.** Over `tcps://` it authenticates as libqi's clients do (a client
  authenticator whose first data is `{"user": …, "token": password}`). When the connection fails,
  libqi says only "disconnected"; the bridge then finds the cause itself, step by step: nothing
  listening (refused: the loop tries again, a robot may be starting), no TLS (`fatal`: a 2.5
  robot speaks plain `naoqi://`), or the robot's own answer to the credentials (`fatal`: the
  error text it sends). The password is never printed.

It prints `ready` once prepared, `ok SEQ` as each command completes, `sensed T A0 … A9` (the
robot's own joint angles, `getAngles(names, True)`, every 50 ms), `clipped CHAINS` when the robot
reports the arms' speed clipped near an obstacle, `restored previous` when a killed session's
state was put back first, `restored` once the robot is given back, and exits
non-zero on any error (the loop restarts it), with `fatal CAUSE` and exit 3 when trying again
cannot help (wrong credentials, no TLS). Only numbers and joint names from behave reach the
robot; nothing read from the input is evaluated.
"""
import json
import os
import signal
import socket
import ssl
import struct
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
HORIZON_S = float(os.environ.get("BEHAVE_SHARE_HORIZON_S", "0.1"))
LEAD = float(os.environ.get("BEHAVE_SHARE_LEAD", "0.5"))
INTERPOLATE_HZ = 50.0  # ALMotion's own loop
STEP_S = 0.1  # behave's step
REACH_TICKS = float(os.environ.get("BEHAVE_BRIDGE_REACH_TICKS", "1.0"))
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


def shares(motion, angles, previous, joints, max_share, one_share):
    """Each joint's speed share for the step to `angles` (see the module's doc): from where the
    robot says it is, or — when it does not answer within SENSE_WAIT_MS (a slow robot must not
    hold the bridge up) — from the previous targets, as if they were reached."""
    if one_share:
        return angles, [max_share] * len(angles)
    try:
        now = [float(a) for a in motion.getAngles(NAMES, True, _async=True).value(SENSE_WAIT_MS)]
    except Exception:
        now = previous or angles
    speeds = [min(max_share, max(MIN_SHARE, abs(a - n) / (j[2] * HORIZON_S))) for a, n, j in zip(angles, now, joints)]
    led = [min(j[1], max(j[0], a + LEAD * (a - n))) for a, n, j in zip(angles, now, joints)]
    return led, speeds


class Pacer:
    """The interpolated way, for comparison: each of behave's 10 Hz targets cut into
    INTERPOLATE_HZ setpoints along the line from where the interpolation stood when the target
    came to the target, which it reaches STEP_S later. One call a tick for all ten joints, at the
    share that takes the joint farthest from its setpoint (where the robot says it is) there in a
    tick; a tick whose previous
    call has not been answered is left out (a slow robot). The first target is approached from
    where the robot says it is."""

    def __init__(self, motion, joints, session_over):
        self.motion, self.vmax, self.session_over = motion, [j[2] for j in joints], session_over
        self.stopped = threading.Event()
        self.lock = threading.Lock()
        self.plan = None  # (arrived, start, goal, max_share, seq)
        self.sent = None
        self.carried = -1  # the last step a call carried
        self.error = None
        threading.Thread(target=self.run, daemon=True).start()

    def _at(self, plan, t):
        arrived, start, goal = plan[0], plan[1], plan[2]
        f = min(1.0, max(0.0, (t - arrived) / STEP_S))
        return [s + (g - s) * f for s, g in zip(start, goal)]

    def stop(self):
        """No setpoint after this (the way back to rest comes next)."""
        self.stopped.set()
        time.sleep(2.0 / INTERPOLATE_HZ)

    def command(self, seq, angles, max_share):
        now = time.time()
        if self.plan is None:
            self.sent = [float(a) for a in self.motion.getAngles(NAMES, True)]
        with self.lock:
            if self.plan is not None and self.plan[4] > self.carried:
                say("skip %d" % self.plan[4])  # replaced before the robot took a setpoint of it
            start = self._at(self.plan, now) if self.plan else self.sent
            self.plan = (now, start, angles, max_share, seq)

    def run(self):
        dt = 1.0 / INTERPOLATE_HZ
        next_t = time.time()
        call = None
        while not (self.stopped.is_set() or self.session_over.is_set()):
            next_t += dt
            time.sleep(max(0.0, next_t - time.time()))
            with self.lock:
                plan = self.plan
            if plan is None or (call is not None and not call.isFinished()):
                continue
            if call is not None and call.hasError():
                self.error = call.error()
                return
            point = self._at(plan, time.time() + dt)
            if point == self.sent:
                continue
            try:  # from where the robot says it is: a joint behind its setpoints catches up
                before = [float(a) for a in self.motion.getAngles(NAMES, True, _async=True).value(SENSE_WAIT_MS // 3)]
            except Exception:
                before = self.sent or point
            share = max(abs(p - b) / (v * REACH_TICKS * dt) for p, b, v in zip(point, before, self.vmax))
            call = self.motion.setAngles(NAMES, point, min(plan[3], max(MIN_SHARE, share)), _async=True)
            with self.lock:
                self.sent = point
                if plan[4] > self.carried:
                    self.carried = plan[4]
                    call.addCallback(lambda f, seq=plan[4]: say("ok %d" % seq) if not f.hasError() else None)


class Fatal(Exception):
    """A cause that trying again cannot mend."""


class Authenticator:
    def __init__(self, user, password):
        self.user, self.password = user, password

    def initialAuthData(self):
        return {"user": self.user, "token": self.password}


class AuthenticatorFactory:
    def __init__(self, user, password):
        self.user, self.password = user, password

    def newAuthenticator(self):
        return Authenticator(self.user, self.password)


def _qi_string(text):
    enc = text.encode("utf-8")
    return struct.pack("<I", len(enc)) + enc


def _dynamic_string(body):
    """The text of a libqi dynamic value that holds a string (signature "s"), else None."""
    try:
        n = struct.unpack_from("<I", body, 0)[0]
        if body[4:4 + n] != b"s":
            return None
        m = struct.unpack_from("<I", body, 4 + n)[0]
        return body[8 + n:8 + n + m].decode("utf-8", "replace")
    except struct.error:
        return None


def why_not_connected(url, user, password, qi_error):
    """What stopped a `tcps://` connection, found with the protocol's own first steps: a TCP
    connection, the TLS handshake, then libqi's authentication call (service 0, action 8, a
    capability map with auth_user and auth_token) and the robot's answer to it."""
    host, port = url[len("tcps://"):].rsplit(":", 1)
    host = host.strip("[]")
    try:
        raw = socket.create_connection((host, int(port)), timeout=5)
    except ConnectionRefusedError:
        return RuntimeError("%s: refused (nothing listens there; NAOqi 2.8/2.9 listens on 9503, 2.5 on plain naoqi://IP:9559)" % url)
    except OSError as e:
        return RuntimeError("%s: cannot reach the robot: %s" % (url, e))
    tls = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    tls.check_hostname = False  # as libqi: a robot's certificate is its own, self-signed
    tls.verify_mode = ssl.CERT_NONE
    try:
        conn = tls.wrap_socket(raw, server_hostname=host)
    except (ssl.SSLError, OSError) as e:
        raw.close()
        return Fatal("%s: TLS handshake failed (%s): not a NAOqi 2.8/2.9 TLS port; a 2.5 robot speaks plain naoqi://" % (url, e))
    with conn:
        caps = {"auth_user": user, "auth_token": password}
        payload = struct.pack("<I", len(caps)) + b"".join(
            _qi_string(k) + _qi_string("s") + _qi_string(v) for k, v in sorted(caps.items()))
        header = struct.pack("<IIIHBBIII", 0x42ADDE42, 1, len(payload), 0, 1, 0, 0, 0, 8)
        try:
            conn.settimeout(5)
            conn.sendall(header + payload)
            head = b""
            while len(head) < 28:
                chunk = conn.recv(28 - len(head))
                if not chunk:
                    return Fatal("%s: the robot closed the connection at authentication (user %r): wrong user or password?" % (url, user))
                head += chunk
            magic, _, size, _, kind = struct.unpack_from("<IIIHB", head)
            body = b""
            while len(body) < size:
                chunk = conn.recv(size - len(body))
                if not chunk:
                    break
                body += chunk
        except OSError as e:
            return RuntimeError("%s: the robot did not answer the authentication: %s" % (url, e))
    if magic != 0x42ADDE42:
        return Fatal("%s: not a libqi endpoint (it answered something else)" % url)
    if kind == 3:  # libqi's error reply: the reason as a dynamic string
        reason = _dynamic_string(body) or "no reason given"
        if password:
            reason = reason.replace(password, "***")
        return Fatal("%s: the robot refused the user %r: %s" % (url, user, reason))
    return RuntimeError("%s: authenticated, then libqi failed: %s" % (url, qi_error))


def connect(url):
    """A session to the robot; over tcps:// authenticated with the environment's credentials."""
    session = qi.Session()
    user, password = os.environ.get("BEHAVE_NAOQI_USER"), os.environ.get("BEHAVE_NAOQI_PASSWORD")
    secure = url.startswith("tcps://")
    if secure:
        if not user or password is None:
            raise Fatal("%s: NAOqi 2.8/2.9 wants a user and a password, none given" % url)
        session.setClientAuthenticatorFactory(AuthenticatorFactory(user, password))
    try:
        session.connect(url)
    except Exception as e:
        if not secure:
            raise
        raise why_not_connected(url, user, password, str(e))
    return session


def main(url, state_file, arms_protection, rest, joints):
    session = connect(url)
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
        pacer = None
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
            way = str(cmd.get("motion", "per-joint"))
            if way == "interpolated":
                pacer = pacer or Pacer(motion, joints, stopped)
                if pacer.error:
                    raise RuntimeError(pacer.error)
                pacer.command(seq, angles, max_share)
                continue
            targets, speeds = shares(motion, angles, previous, joints, max_share, way == "one-share")
            previous = angles
            calls = [motion.setAngles(n, a, s, _async=True) for n, a, s in zip(names, targets, speeds)]
            last = calls[-1]
            last.addCallback(lambda f, seq=seq: say("ok %d" % seq) if not f.hasError() else None)
            in_flight.append(last)
        if pacer is not None:
            pacer.stop()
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
        joints = [[float(x) for x in j] for j in json.loads(sys.argv[5])]
        main(sys.argv[1], sys.argv[2], sys.argv[3] == "on", floats(sys.argv[4]), joints)
    except Stop:
        sys.exit(0)
    except Fatal as e:
        print("fatal %s" % str(e).replace("\n", " "), file=sys.stderr, flush=True)
        sys.exit(3)
    except Exception as e:  # one line for the loop's log, then a non-zero exit
        print("error %s: %s" % (type(e).__name__, str(e).replace("\n", " ")), file=sys.stderr, flush=True)
        sys.exit(1)
