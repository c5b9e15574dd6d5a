"""A fake ALMotion for behave's tests: a standalone libqi session (NAOqi's own protocol, the
`qi` package) on 127.0.0.1 serving a service named ALMotion that records every call, with the
time it arrived, as one JSON line in the file given (flushed per call).

    python3 fake_almotion.py CALLS.jsonl [PORT]

prints its endpoint (tcp://127.0.0.1:PORT) on the first line of standard output, then serves
until its standard input closes.
"""
import json
import sys
import time

import qi


class FakeMotion:
    def __init__(self, path):
        self.out = open(path, "a", buffering=1)

    def _record(self, method, **args):
        self.out.write(json.dumps(dict(method=method, t=time.time(), **args)) + "\n")

    def wakeUp(self):
        self._record("wakeUp")

    def rest(self):
        self._record("rest")

    def setAngles(self, names, angles, speed):
        self._record("setAngles", names=list(names), angles=[float(a) for a in angles], speed=float(speed))

    def angleInterpolation(self, names, angleLists, timeLists, isAbsolute):
        self._record(
            "angleInterpolation",
            names=list(names),
            angleLists=[[float(a) for a in l] for l in angleLists],
            timeLists=[[float(t) for t in l] for l in timeLists],
            isAbsolute=bool(isAbsolute),
        )

    def move(self, x, y, theta):
        self._record("move", x=float(x), y=float(y), theta=float(theta))

    def stopMove(self):
        self._record("stopMove")


def main():
    port = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    session = qi.Session()
    session.listenStandalone("tcp://127.0.0.1:%d" % port)
    session.registerService("ALMotion", FakeMotion(sys.argv[1]))
    endpoint = [e for e in session.endpoints() if e.startswith("tcp://127.0.0.1")][0]
    print(endpoint, flush=True)
    sys.stdin.read()


if __name__ == "__main__":
    main()
