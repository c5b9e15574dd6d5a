"""behave's bridge to a robot's ALMotion over NAOqi's own protocol (libqi: `pip install qi`).

`behave live --to naoqi://IP:PORT` starts it as `python3 -c <this file> tcp://IP:PORT` and
writes one JSON object a line to its standard input:

    {"seq": 12, "names": ["HeadYaw", ...], "angles": [0.1, ...], "speed": 0.8}

each becomes `ALMotion.setAngles(names, angles, speed)` (non-blocking on the robot: it moves
toward the angles at that fraction of its top speed). It prints `ready` once connected and the
motors are awake, `ok SEQ` after each call, and exits non-zero on any error (the loop restarts
it). Only numbers and joint names from behave reach the robot; nothing is evaluated.
"""
import json
import sys

import qi


def main(url):
    session = qi.Session()
    session.connect(url)
    motion = session.service("ALMotion")
    motion.wakeUp()
    print("ready", flush=True)
    for line in sys.stdin:
        cmd = json.loads(line)
        names = [str(n) for n in cmd["names"]]
        angles = [float(a) for a in cmd["angles"]]
        motion.setAngles(names, angles, float(cmd["speed"]))
        print("ok %d" % int(cmd["seq"]), flush=True)


if __name__ == "__main__":
    try:
        main(sys.argv[1])
    except Exception as e:  # one line for the loop's log, then a non-zero exit
        print("error %s: %s" % (type(e).__name__, str(e).replace("\n", " ")), file=sys.stderr, flush=True)
        sys.exit(1)
