//! A person at a camera as the live loop's user: a small bridge process (OpenCV capture and
//! MediaPipe Pose, PyPI `mediapipe==0.10.14`, whose wheel ships its models; `assets/camera/
//! bridge.py`, built into the binary) prints each frame's landmarks; here they become the
//! Kinect's 25 joints ([`landmarks`]), filtered against jitter, and a frame of the live format
//! with the user in slot 1. What a camera gives besides a person (nobody, two people, half a
//! person, a dark frame, a camera unplugged) is counted in [`CameraStatus`] and shown; the loop
//! sees a frame without a user and holds, then rests, as for a silent stream.

pub mod landmarks;

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::Arc;

use landmarks::{BodyFilter, KinectBody, LANDMARKS, Landmark, OneEuro, PinholeCamera};

use crate::data::format::Frame;

/// The bridge's source.
pub const BRIDGE_PY: &str = include_str!("../../../assets/camera/bridge.py");

/// A frame darker than this mean brightness (0-255) counts as dark.
pub const DARK_LUMA: f64 = 20.0;

/// Why the camera could not be used (one line).
#[derive(Debug, thiserror::Error)]
#[error("{source_name}: {why}")]
pub struct CameraError {
    pub source_name: String,
    pub why: String,
}

/// What the bridge reads.
#[derive(Clone, Debug, PartialEq)]
pub enum CameraSource {
    /// A camera by OpenCV's index (0: the laptop's own).
    Camera(u32),
    /// A video file, played at its own rate (frames the bridge is too slow for are dropped).
    Video(PathBuf),
    /// A photograph, sent again and again.
    Image(PathBuf),
}

impl CameraSource {
    /// `camera://N`, `video://FILE` or `image://FILE`; `None` for another scheme.
    pub fn parse(url: &str) -> Option<Result<CameraSource, String>> {
        if let Some(n) = url.strip_prefix("camera://") {
            return Some(n.parse::<u32>().map(CameraSource::Camera).map_err(|_| "a camera is a number (0 is the first)".to_string()));
        }
        for (scheme, make) in [("video://", CameraSource::Video as fn(PathBuf) -> CameraSource), ("image://", CameraSource::Image)] {
            if let Some(p) = url.strip_prefix(scheme) {
                return Some(if p.is_empty() { Err("the file is missing".to_string()) } else { Ok(make(PathBuf::from(p))) });
            }
        }
        None
    }

    /// A file as a source: a photograph by its extension, otherwise a video.
    pub fn of_file(path: PathBuf) -> CameraSource {
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
        if ["png", "jpg", "jpeg", "bmp", "webp", "tif", "tiff"].contains(&ext.as_str()) {
            CameraSource::Image(path)
        } else {
            CameraSource::Video(path)
        }
    }

    pub fn url(&self) -> String {
        match self {
            CameraSource::Camera(n) => format!("camera://{n}"),
            CameraSource::Video(p) => format!("video://{}", p.display()),
            CameraSource::Image(p) => format!("image://{}", p.display()),
        }
    }
}

/// Which person is the user when the camera sees two.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Choose {
    /// The larger shoulder span in the image.
    #[default]
    Nearest,
    /// The shoulders nearer the image's centre.
    Central,
}

impl Choose {
    pub fn name(self) -> &'static str {
        match self {
            Choose::Nearest => "nearest",
            Choose::Central => "central",
        }
    }
}

/// A camera source and how to read it.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraInput {
    pub source: CameraSource,
    /// The camera's horizontal field of view (degrees): the distance estimate scales with it.
    pub fov_deg: f64,
    pub choose: Choose,
    /// Image: frames to send; video: times to play it.
    pub repeat: usize,
    /// Image: frames a second; video: instead of its own rate.
    pub fps: Option<f64>,
    /// Width of the small image shown in the window (0: none).
    pub thumb: u32,
    pub filter: OneEuro,
}

/// A photograph's frames when nothing says how many: until the loop stops it.
pub const UNTIL_STOPPED: usize = 1 << 40;

impl CameraInput {
    pub fn new(source: CameraSource) -> CameraInput {
        // A photograph is shown until the loop stops; a video played once.
        let repeat = if matches!(source, CameraSource::Image(_)) { UNTIL_STOPPED } else { 1 };
        CameraInput {
            source,
            fov_deg: landmarks::DEFAULT_FOV_DEG,
            choose: Choose::Nearest,
            repeat,
            fps: None,
            thumb: 128,
            filter: OneEuro::default(),
        }
    }
}

/// A small colour image of the camera's view (RGB, row by row).
#[derive(Clone, Debug, PartialEq)]
pub struct Thumb {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

/// What the camera has given so far: the window shows it, the link log keeps it.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct CameraCounts {
    pub frames: u64,
    /// Frames without a person (or without both shoulders in view).
    pub no_person: u64,
    /// Frames with two people in view (the user chosen by the rule).
    pub two_people: u64,
    /// Frames with part of the user's upper body out of view.
    pub partial: u64,
    /// Frames with the torso's base out of view (inferred).
    pub torso_inferred: u64,
    /// Frames darker than [`DARK_LUMA`].
    pub dark: u64,
    /// Times the camera stopped giving frames.
    pub lost: u64,
    /// Frame-to-frame motion of the user's joints, mean over joints and frames (mm), as
    /// MediaPipe gives them and after the one-euro filter: on a still person, the jitter.
    pub raw_motion_mm: f64,
    pub filtered_motion_mm: f64,
    #[serde(skip)]
    motion_frames: u64,
}

/// The camera's state for the window.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CameraStatus {
    pub source: String,
    /// `opened 640×480 at 30 fps`, `lost: …`, `ended`.
    pub state: String,
    pub counts: CameraCounts,
    /// People in view in the last frame (2: two or more) and the rule that chose the user.
    pub people: u8,
    pub chosen: &'static str,
    /// The last frame was dark.
    pub dark: bool,
    /// The user's estimated distance (m) and share of joints inferred, last frame.
    pub distance_m: Option<f64>,
    pub thumb: Option<Arc<Thumb>>,
    /// The user's joints in the last frame's image (pixels of the full frame) and its size.
    pub user_pixels: Option<Vec<[f32; 2]>>,
    pub frame_size: [u32; 2],
}

/// One line from the bridge.
#[derive(serde::Deserialize)]
struct BridgeLine {
    #[serde(default)]
    event: Option<String>,
    #[serde(default)]
    why: Option<String>,
    #[serde(default)]
    t: f64,
    #[serde(default)]
    w: u32,
    #[serde(default)]
    h: u32,
    #[serde(default)]
    fps: f64,
    #[serde(default)]
    luma: f64,
    #[serde(default)]
    people: u8,
    #[serde(default)]
    pose: Option<BridgePose>,
    #[serde(default)]
    thumb: Option<BridgeThumb>,
}

#[derive(serde::Deserialize)]
struct BridgePose {
    world: Vec<[f64; 4]>,
    image: Vec<[f64; 3]>,
}

#[derive(serde::Deserialize)]
struct BridgeThumb {
    w: usize,
    h: usize,
    rgb: String,
}

/// What one bridge line gives the loop.
#[derive(Clone, Debug, PartialEq)]
pub enum CameraItem {
    /// A frame captured at `captured` (Unix seconds): the user in slot 1, or no body.
    Frame { captured: f64, frame: Box<Frame>, user: Option<Box<KinectBody>> },
    /// The source opened, was lost, or ended (the status says which).
    Event,
}

/// Turns the bridge's lines into frames and keeps the camera's status.
pub struct CameraReader {
    input: CameraInput,
    filter: BodyFilter,
    /// The last frame's joints, as given and filtered (for the motion figures).
    last: Option<(Joints, Joints)>,
    pub status: CameraStatus,
}

/// A body's joints, Kinect camera space (`None`: untracked).
type Joints = [Option<glam::DVec3>; crate::data::format::JOINTS];

/// Mean distance (mm) between the joints tracked in both.
fn mean_motion(a: &[Option<glam::DVec3>], b: &[Option<glam::DVec3>]) -> Option<f64> {
    let d: Vec<f64> = a.iter().zip(b).filter_map(|(a, b)| Some((a.as_ref()? - b.as_ref()?).length() * 1e3)).collect();
    (!d.is_empty()).then(|| d.iter().sum::<f64>() / d.len() as f64)
}

impl CameraReader {
    pub fn new(input: CameraInput) -> CameraReader {
        let status = CameraStatus { source: input.source.url(), chosen: input.choose.name(), ..CameraStatus::default() };
        CameraReader { filter: BodyFilter::new(input.filter), input, last: None, status }
    }

    /// One line of the bridge; `Err` says why the line is not one (the bridge and behave disagree).
    pub fn line(&mut self, bytes: &[u8]) -> Result<CameraItem, String> {
        let l: BridgeLine = serde_json::from_slice(bytes).map_err(|e| format!("a camera bridge line that is not one: {e}"))?;
        if let Some(event) = &l.event {
            self.status.state = match event.as_str() {
                "opened" => format!("opened {}×{} at {:.0} fps", l.w, l.h, l.fps),
                "lost" => {
                    self.status.counts.lost += 1;
                    self.filter.reset();
                    self.last = None;
                    format!("lost: {}", l.why.as_deref().unwrap_or("no frames"))
                }
                "end" => "ended".to_string(),
                other => other.to_string(),
            };
            return Ok(CameraItem::Event);
        }
        let s = &mut self.status;
        s.counts.frames += 1;
        s.frame_size = [l.w, l.h];
        s.people = l.people;
        s.dark = l.luma < DARK_LUMA;
        s.counts.dark += u64::from(s.dark);
        if l.people >= 2 {
            s.counts.two_people += 1;
        }
        if let Some(t) = &l.thumb
            && let Some(rgb) = base64_decode(&t.rgb)
            && rgb.len() == t.w * t.h * 3
        {
            s.thumb = Some(Arc::new(Thumb { width: t.w, height: t.h, rgb }));
        }
        let camera = PinholeCamera { width: l.w.max(1), height: l.h.max(1), fov_deg: self.input.fov_deg };
        let user = l.pose.as_ref().and_then(landmarks_of).and_then(|lm| landmarks::to_kinect(&lm, &camera));
        let mut frame = Frame::default();
        let user = match user {
            Some(mut body) => {
                let raw = body.joints;
                self.filter.apply(l.t, &mut body.joints);
                if let Some((raw_before, before)) = &self.last
                    && let (Some(r), Some(f)) = (mean_motion(&raw, raw_before), mean_motion(&body.joints, before))
                {
                    let c = &mut s.counts;
                    c.motion_frames += 1;
                    let n = c.motion_frames as f64;
                    c.raw_motion_mm += (r - c.raw_motion_mm) / n;
                    c.filtered_motion_mm += (f - c.filtered_motion_mm) / n;
                }
                self.last = Some((raw, body.joints));
                s.counts.partial += u64::from(body.partial());
                s.counts.torso_inferred += u64::from(body.torso_inferred);
                s.distance_m = Some(body.distance_m);
                s.user_pixels = Some(body.pixels.to_vec());
                frame.bodies[crate::data::USER_SLOT] = Some(Box::new(body.to_body()));
                Some(Box::new(body))
            }
            None => {
                s.counts.no_person += 1;
                s.distance_m = None;
                s.user_pixels = None;
                self.filter.reset();
                self.last = None;
                None
            }
        };
        Ok(CameraItem::Frame { captured: l.t, frame: Box::new(frame), user })
    }
}

fn landmarks_of(p: &BridgePose) -> Option<[Landmark; LANDMARKS]> {
    if p.world.len() != LANDMARKS || p.image.len() != LANDMARKS {
        return None;
    }
    let mut out = [Landmark::default(); LANDMARKS];
    for (o, (w, i)) in out.iter_mut().zip(p.world.iter().zip(&p.image)) {
        if !w.iter().chain(i.iter()).all(|v| v.is_finite()) {
            return None;
        }
        *o = Landmark { world: glam::DVec3::new(w[0], w[1], w[2]), image: [i[0] as f32, i[1] as f32], visibility: w[3] as f32 };
    }
    Some(out)
}

/// Standard base64 (the thumbnail's bytes); `None` if it is not.
fn base64_decode(s: &str) -> Option<Vec<u8>> {
    let value = |c: u8| -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        } as u32)
    };
    let bytes = s.trim_end_matches('=').as_bytes();
    let mut out = Vec::with_capacity(bytes.len() * 3 / 4);
    for chunk in bytes.chunks(4) {
        let mut acc = 0u32;
        for (k, &c) in chunk.iter().enumerate() {
            acc |= value(c)? << (18 - 6 * k);
        }
        let n = match chunk.len() {
            4 => 3,
            3 => 2,
            2 => 1,
            _ => return None,
        };
        out.extend_from_slice(&acc.to_be_bytes()[1..=n]);
    }
    Some(out)
}

/// Whether `python3` here has what the camera needs (`Err` says why not).
pub fn check(source: &str) -> Result<(), CameraError> {
    super::python::python_has("cv2, mediapipe").map_err(|why| CameraError {
        source_name: source.to_string(),
        why: format!("the camera needs python3 with mediapipe==0.10.14 (bash scripts/setup): {why}"),
    })
}

/// Starts the bridge on `input`; its lines come out of the returned stdout.
pub fn spawn(input: &CameraInput) -> Result<(Child, ChildStdout), CameraError> {
    let name = input.source.url();
    check(&name)?;
    let (kind, arg) = match &input.source {
        CameraSource::Camera(n) => ("camera", n.to_string()),
        CameraSource::Video(p) | CameraSource::Image(p) => {
            if !p.is_file() {
                return Err(CameraError { source_name: name, why: "no such file".into() });
            }
            (if matches!(input.source, CameraSource::Video(_)) { "video" } else { "image" }, p.display().to_string())
        }
    };
    let mut cmd = Command::new("python3");
    // The file name is an argument, never part of the program.
    cmd.args(["-c", BRIDGE_PY, kind, &arg, "--repeat", &input.repeat.to_string(), "--choose", input.choose.name()]);
    cmd.args(["--thumb", &input.thumb.to_string()]);
    if let Some(fps) = input.fps {
        cmd.args(["--fps", &fps.to_string()]);
    }
    // MediaPipe and TensorFlow Lite talk on stderr at start; only the bridge's own errors matter.
    let mut child = cmd
        .env("GLOG_minloglevel", "2")
        .env("TF_CPP_MIN_LOG_LEVEL", "3")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| CameraError { source_name: name.clone(), why: format!("python3: {e}") })?;
    if let Some(err) = child.stderr.take() {
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                if let Some(why) = line.strip_prefix("error: ") {
                    eprintln!("camera bridge: {why}");
                }
            }
        });
    }
    let out = child.stdout.take().ok_or_else(|| CameraError { source_name: name, why: "the camera bridge has no output".into() })?;
    Ok((child, out))
}

/// The bridge's lines, one at a time (the longest a thumbnail line gets is a few tens of kB).
pub fn lines(out: ChildStdout) -> impl Iterator<Item = Vec<u8>> {
    BufReader::with_capacity(256 * 1024, out).split(b'\n').map_while(Result::ok)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_round_trips_what_python_writes() {
        assert_eq!(base64_decode("").unwrap(), b"");
        assert_eq!(base64_decode("TQ==").unwrap(), b"M");
        assert_eq!(base64_decode("TWE=").unwrap(), b"Ma");
        assert_eq!(base64_decode("TWFu").unwrap(), b"Man");
        assert_eq!(base64_decode("AP8Q/w==").unwrap(), vec![0, 255, 16, 255]);
        assert!(base64_decode("T").is_none() && base64_decode("TW*u").is_none());
    }

    #[test]
    fn sources_parse_and_print_back() {
        for url in ["camera://0", "camera://3", "video:///tmp/a b.mp4", "image://astronaut.png"] {
            assert_eq!(CameraSource::parse(url).unwrap().unwrap().url(), url);
        }
        assert!(CameraSource::parse("camera://front").unwrap().is_err());
        assert!(CameraSource::parse("video://").unwrap().is_err());
        assert!(CameraSource::parse("tcp://1.2.3.4:5").is_none());
    }

    #[test]
    fn what_a_camera_gives_is_counted() {
        let mut r = CameraReader::new(CameraInput::new(CameraSource::Camera(0)));
        assert_eq!(r.line(br#"{"event":"opened","source":"camera","w":640,"h":480,"fps":30}"#).unwrap(), CameraItem::Event);
        assert_eq!(r.status.state, "opened 640×480 at 30 fps");
        // Nobody, in the dark.
        let item = r.line(br#"{"t":1.0,"n":0,"w":640,"h":480,"luma":4.0,"pose":null,"people":0,"chosen":"nearest"}"#).unwrap();
        let CameraItem::Frame { frame, user, .. } = item else { panic!("a frame") };
        assert!(user.is_none() && frame.bodies.iter().all(|b| b.is_none()));
        r.line(br#"{"event":"lost","why":"camera 0 gives no frames (unplugged?)"}"#).unwrap();
        r.line(br#"{"t":2.0,"n":1,"w":640,"h":480,"luma":90,"pose":null,"people":2,"thumb":{"w":2,"h":1,"rgb":"AAAA//8A"}}"#).unwrap();
        let c = &r.status.counts;
        assert_eq!((c.frames, c.no_person, c.dark, c.lost, c.two_people), (2, 2, 1, 1, 1));
        assert_eq!(r.status.thumb.as_ref().unwrap().rgb, vec![0, 0, 0, 255, 255, 0]);
        assert!(r.status.state.starts_with("lost: camera 0"));
        // A pose of the wrong size is no person, a line that is not JSON an error.
        r.line(br#"{"t":3.0,"w":640,"h":480,"luma":90,"pose":{"world":[[0,0,0,1]],"image":[[0,0,1]]},"people":1}"#).unwrap();
        assert_eq!(r.status.counts.no_person, 3);
        assert!(r.line(b"{").is_err());
    }
}
