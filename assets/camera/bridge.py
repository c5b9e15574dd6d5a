"""behave's camera bridge: a camera, a video or a photograph in, MediaPipe's body landmarks out.

    python3 -c <this file> camera INDEX [options]   # a webcam (OpenCV's device index: 0 is the laptop's own)
    python3 -c <this file> video FILE [options]     # a video file, played at its own frame rate
    python3 -c <this file> image FILE [options]     # a photograph, shown again and again

    --repeat N      image: frames to send (default 1); video: times to play it (default 1)
    --fps F         image: frames a second (default 30); video: instead of the file's own
    --choose RULE   nearest (default) or central: which person is the user when there are two
    --thumb W       width of the small colour image sent every third frame (0: none; default 128)

One JSON object a line on stdout (behave reads them; `src/live/camera/` documents the fields):
an `opened` event with the source's size and rate, then one line a frame captured:
`{"t": capture time (Unix s), "n": frame, "w": ..., "h": ..., "luma": mean brightness 0-255,
"people": people in view (0, 1, 2 = two or more), "chosen": the rule that picked the user,
"pose": {"world": 33 x [x, y, z, visibility], "image": 33 x [u, v, visibility]} or null,
"thumb": {"w", "h", "rgb": base64 of w*h*3 bytes}}` (thumb every third frame). A camera that
stops giving frames (unplugged) gives a `lost` event and is reopened every second (`opened`
again when it is back); the end of a video or of the image's repeats gives `end`.

MediaPipe 0.10.14's `solutions.pose` (model complexity 1: the landmark model the wheel ships, so
nothing is downloaded) tracks one person from frame to frame. Every tenth frame the image is
searched again with the tracked person hidden, to see whether a second person is there; of the
two, the user is the nearer (the larger shoulder span in the image) or the more central one, and
the other one is hidden from the tracker until the next search. Only numbers cross; nothing
read is evaluated.
"""
import base64
import json
import os
import sys
import time

SEARCH_EVERY = 10
THUMB_EVERY = 3
# Landmarks that say where a person is in the image (shoulders, elbows, wrists, hips).
BODY = (11, 12, 13, 14, 15, 16, 23, 24)


def fail(msg, code=2):
    print("error: " + msg, file=sys.stderr, flush=True)
    sys.exit(code)


def emit(obj):
    sys.stdout.write(json.dumps(obj, separators=(",", ":")) + "\n")
    sys.stdout.flush()


def parse(argv):
    if len(argv) < 2 or argv[0] not in ("camera", "video", "image"):
        fail("usage: camera INDEX | video FILE | image FILE [--repeat N] [--fps F] [--choose nearest|central] [--thumb W]")
    opts = {"kind": argv[0], "source": argv[1], "repeat": 1, "fps": None, "choose": "nearest", "thumb": 128}
    rest = argv[2:]
    while rest:
        key = rest.pop(0)
        if not rest:
            fail("%s needs a value" % key)
        value = rest.pop(0)
        try:
            if key == "--repeat":
                opts["repeat"] = max(1, int(value))
            elif key == "--fps":
                opts["fps"] = float(value)
                if not (0.1 <= opts["fps"] <= 240):
                    raise ValueError(value)
            elif key == "--choose":
                if value not in ("nearest", "central"):
                    raise ValueError(value)
                opts["choose"] = value
            elif key == "--thumb":
                opts["thumb"] = max(0, min(320, int(value)))
            else:
                fail("unknown option %s" % key)
        except ValueError:
            fail("%s %s: not a valid value" % (key, value))
    return opts


class People:
    """One tracker for the user, one search for a second person, and the choice between them."""

    def __init__(self, choose):
        import mediapipe as mp
        pose = mp.solutions.pose
        self.tracker = pose.Pose(static_image_mode=False, model_complexity=1, smooth_landmarks=True)
        self.search = pose.Pose(static_image_mode=True, model_complexity=1)
        self.choose = choose
        self.hidden = None  # the other person's box (x0, y0, x1, y1), normalised
        self.people = 0
        self.frame = 0

    @staticmethod
    def box(landmarks):
        """The person's box in the image (normalised), from the head to below the hips, clamped to the image."""
        xs = [landmarks[i].x for i in BODY + tuple(range(11))]
        ys = [landmarks[i].y for i in BODY + tuple(range(11))]
        x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
        pad_x, pad_y = 0.25 * (x1 - x0) + 0.03, 0.15 * (y1 - y0) + 0.03
        return (max(0.0, x0 - pad_x), max(0.0, y0 - pad_y), min(1.0, x1 + pad_x), min(1.0, y1 + pad_y))

    @staticmethod
    def a_person(landmarks, beside):
        """A second detection counts when both its shoulders are seen inside the image, apart,
        and not inside the first person's box (the search finds bits of the hidden one otherwise)."""
        l, r = landmarks[11], landmarks[12]
        inside = all(0.0 <= c <= 1.0 for c in (l.x, l.y, r.x, r.y))
        if not inside or l.visibility < 0.5 or r.visibility < 0.5 or abs(l.x - r.x) < 0.03:
            return False
        cx, cy = (l.x + r.x) / 2, (l.y + r.y) / 2
        x0, y0, x1, y1 = beside
        return not (x0 <= cx <= x1 and y0 <= cy <= y1)

    @staticmethod
    def hide(rgb, box):
        h, w = rgb.shape[:2]
        x0, y0, x1, y1 = box
        x0, x1 = max(0, int(x0 * w)), min(w, int(x1 * w) + 1)
        y0, y1 = max(0, int(y0 * h)), min(h, int(y1 * h) + 1)
        out = rgb.copy()
        if x1 > x0 and y1 > y0:
            out[y0:y1, x0:x1] = 127
        return out

    def score(self, landmarks, aspect):
        """Larger is more the user: shoulder span in the image (nearest), or closeness to the centre."""
        l, r = landmarks[11], landmarks[12]
        if self.choose == "nearest":
            return ((l.x - r.x) * aspect) ** 2 + (l.y - r.y) ** 2
        cx, cy = (l.x + r.x) / 2, (l.y + r.y) / 2
        return -((cx - 0.5) ** 2 + (cy - 0.5) ** 2)

    def process(self, rgb):
        h, w = rgb.shape[:2]
        aspect = w / h
        self.frame += 1
        seen = self.tracker.process(self.hide(rgb, self.hidden) if self.hidden else rgb)
        if self.frame % SEARCH_EVERY == 1 or seen.pose_landmarks is None:
            self.hidden = None
            self.people = 0
            if seen.pose_landmarks is not None:
                self.people = 1
                mine = seen.pose_landmarks.landmark
                other = self.search.process(self.hide(rgb, self.box(mine)))
                if other.pose_landmarks is not None and self.a_person(other.pose_landmarks.landmark, self.box(mine)):
                    self.people = 2
                    theirs = other.pose_landmarks.landmark
                    if self.score(theirs, aspect) > self.score(mine, aspect):
                        # The other one is the user: hide the tracked one and track again.
                        self.hidden = self.box(mine)
                        seen = self.tracker.process(self.hide(rgb, self.hidden))
                        if seen.pose_landmarks is None:
                            seen = other
                    else:
                        self.hidden = self.box(theirs)
        if seen.pose_landmarks is None or seen.pose_world_landmarks is None:
            return None
        world = [[round(p.x, 4), round(p.y, 4), round(p.z, 4), round(p.visibility, 3)] for p in seen.pose_world_landmarks.landmark]
        image = [[round(p.x, 5), round(p.y, 5), round(p.visibility, 3)] for p in seen.pose_landmarks.landmark]
        return {"world": world, "image": image}


def thumb_of(cv2, rgb, width):
    h, w = rgb.shape[:2]
    tw = width
    th = max(1, round(h * tw / w))
    small = cv2.resize(rgb, (tw, th), interpolation=cv2.INTER_AREA)
    return {"w": tw, "h": th, "rgb": base64.b64encode(small.tobytes()).decode("ascii")}


def frames(opts, cv2):
    """Yields (capture time, RGB frame) and emits the source's events."""
    kind = opts["kind"]
    if kind == "image":
        bgr = cv2.imread(opts["source"], cv2.IMREAD_COLOR)
        if bgr is None:
            fail("%s: not an image OpenCV can read" % opts["source"])
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        fps = opts["fps"] or 30.0
        emit({"event": "opened", "source": "image", "w": rgb.shape[1], "h": rgb.shape[0], "fps": fps})
        start = time.monotonic()
        for i in range(opts["repeat"]):
            due = start + i / fps
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            yield time.time(), rgb
        return
    if kind == "video":
        if not os.path.isfile(opts["source"]):
            fail("%s: no such video file" % opts["source"])
        for _ in range(opts["repeat"]):
            cap = cv2.VideoCapture(opts["source"])
            if not cap.isOpened():
                fail("%s: not a video OpenCV can read" % opts["source"])
            fps = opts["fps"] or cap.get(cv2.CAP_PROP_FPS) or 30.0
            w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
            emit({"event": "opened", "source": "video", "w": w, "h": h, "fps": fps})
            start = time.monotonic()
            index = 0
            while True:
                # As a camera would: the frame due now; frames the bridge was too slow for are dropped.
                due_index = int((time.monotonic() - start) * fps)
                while index < due_index:
                    if not cap.grab():
                        break
                    index += 1
                ok, bgr = cap.read()
                if not ok:
                    break
                index += 1
                captured = time.time()
                yield captured, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
                wait = start + index / fps - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
            cap.release()
        return
    try:
        device = int(opts["source"])
    except ValueError:
        fail("camera %s: a camera is a number (0 is the first)" % opts["source"])
    cap = None
    while True:
        if cap is None:
            cap = cv2.VideoCapture(device)
            if not cap.isOpened():
                cap.release()
                cap = None
                emit({"event": "lost", "why": "camera %d cannot be opened" % device})
                time.sleep(1.0)
                continue
            # The newest frame, not one queued behind the bridge.
            cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
            emit({"event": "opened", "source": "camera", "w": int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
                  "h": int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)), "fps": cap.get(cv2.CAP_PROP_FPS) or 30.0})
        ok, bgr = cap.read()
        if not ok:
            cap.release()
            cap = None
            emit({"event": "lost", "why": "camera %d gives no frames (unplugged?)" % device})
            time.sleep(1.0)
            continue
        yield time.time(), cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def main():
    opts = parse(sys.argv[1:])
    try:
        import cv2
        import numpy
        import mediapipe  # noqa: F401
    except ImportError as e:
        fail("the camera needs python3 with mediapipe==0.10.14 (bash scripts/setup): %s" % e)
    people = People(opts["choose"])
    n = 0
    try:
        for captured, rgb in frames(opts, cv2):
            rgb = numpy.ascontiguousarray(rgb)
            line = {"t": round(captured, 6), "n": n, "w": rgb.shape[1], "h": rgb.shape[0],
                    "luma": round(float(rgb.mean()), 1)}
            line["pose"] = people.process(rgb)
            line["people"] = people.people
            line["chosen"] = opts["choose"]
            if opts["thumb"] and n % THUMB_EVERY == 0:
                line["thumb"] = thumb_of(cv2, rgb, opts["thumb"])
            emit(line)
            n += 1
        emit({"event": "end", "frames": n})
    except (BrokenPipeError, KeyboardInterrupt):
        pass


if __name__ == "__main__":
    main()
