//! The AIR-Act2Act `.joint` file: Kinect v2 frames of six body slots, read and written.
//!
//! A file is a JSON array of frames; a frame is an array of exactly [`SLOTS`] body slots; a slot
//! is `null` or `{"type": .., "joints": [25 joints]}`; a joint has at least `x, y, z` (metres,
//! Kinect camera space) and usually `depthX, depthY, colorX, colorY` (pixels). Unknown fields are
//! ignored. A joint at exactly (0, 0, 0) was not tracked.
//!
//! The parser is written for this layout: it never builds a generic JSON tree, and it keeps track
//! of where it is (frame, body, joint, field) so that every error names the place.

use std::fmt::{self, Write as _};
use std::io::Write;
use std::path::{Path, PathBuf};

use glam::DVec3;

mod parse;

/// Body slots per frame, as the Kinect v2 SDK reports them.
pub const SLOTS: usize = 6;
/// Joints per body (Kinect v2).
pub const JOINTS: usize = 25;

/// The 25 Kinect v2 joints, in file order. The one source of truth for joint indices.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum KinectJoint {
    SpineBase = 0,
    SpineMid = 1,
    Neck = 2,
    Head = 3,
    ShoulderLeft = 4,
    ElbowLeft = 5,
    WristLeft = 6,
    HandLeft = 7,
    ShoulderRight = 8,
    ElbowRight = 9,
    WristRight = 10,
    HandRight = 11,
    HipLeft = 12,
    KneeLeft = 13,
    AnkleLeft = 14,
    FootLeft = 15,
    HipRight = 16,
    KneeRight = 17,
    AnkleRight = 18,
    FootRight = 19,
    SpineShoulder = 20,
    HandTipLeft = 21,
    ThumbLeft = 22,
    HandTipRight = 23,
    ThumbRight = 24,
}

impl KinectJoint {
    pub const ALL: [KinectJoint; JOINTS] = {
        use KinectJoint::*;
        [
            SpineBase,
            SpineMid,
            Neck,
            Head,
            ShoulderLeft,
            ElbowLeft,
            WristLeft,
            HandLeft,
            ShoulderRight,
            ElbowRight,
            WristRight,
            HandRight,
            HipLeft,
            KneeLeft,
            AnkleLeft,
            FootLeft,
            HipRight,
            KneeRight,
            AnkleRight,
            FootRight,
            SpineShoulder,
            HandTipLeft,
            ThumbLeft,
            HandTipRight,
            ThumbRight,
        ]
    };

    pub const fn index(self) -> usize {
        self as usize
    }

    pub fn name(self) -> &'static str {
        JOINT_NAMES[self as usize]
    }

    /// Bones of the Kinect skeleton (parent, child), for drawing.
    pub const BONES: [(KinectJoint, KinectJoint); 24] = {
        use KinectJoint::*;
        [
            (SpineBase, SpineMid),
            (SpineMid, SpineShoulder),
            (SpineShoulder, Neck),
            (Neck, Head),
            (SpineShoulder, ShoulderLeft),
            (ShoulderLeft, ElbowLeft),
            (ElbowLeft, WristLeft),
            (WristLeft, HandLeft),
            (HandLeft, HandTipLeft),
            (WristLeft, ThumbLeft),
            (SpineShoulder, ShoulderRight),
            (ShoulderRight, ElbowRight),
            (ElbowRight, WristRight),
            (WristRight, HandRight),
            (HandRight, HandTipRight),
            (WristRight, ThumbRight),
            (SpineBase, HipLeft),
            (HipLeft, KneeLeft),
            (KneeLeft, AnkleLeft),
            (AnkleLeft, FootLeft),
            (SpineBase, HipRight),
            (HipRight, KneeRight),
            (KneeRight, AnkleRight),
            (AnkleRight, FootRight),
        ]
    };
}

const JOINT_NAMES: [&str; JOINTS] = [
    "SpineBase",
    "SpineMid",
    "Neck",
    "Head",
    "ShoulderLeft",
    "ElbowLeft",
    "WristLeft",
    "HandLeft",
    "ShoulderRight",
    "ElbowRight",
    "WristRight",
    "HandRight",
    "HipLeft",
    "KneeLeft",
    "AnkleLeft",
    "FootLeft",
    "HipRight",
    "KneeRight",
    "AnkleRight",
    "FootRight",
    "SpineShoulder",
    "HandTipLeft",
    "ThumbLeft",
    "HandTipRight",
    "ThumbRight",
];

/// One tracked (or untracked) joint as stored in the file.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Joint {
    /// Camera space, metres: x to the sensor's left, y up, z away from the sensor.
    pub x: f32,
    pub y: f32,
    pub z: f32,
    /// Depth image position, pixels (512 × 424).
    pub depth_x: f32,
    pub depth_y: f32,
    /// Colour image position, pixels (1920 × 1080).
    pub color_x: f32,
    pub color_y: f32,
}

impl Joint {
    /// The Kinect marks an untracked joint by placing it at exactly the origin.
    pub fn is_tracked(&self) -> bool {
        !(self.x == 0.0 && self.y == 0.0 && self.z == 0.0)
    }

    pub fn position(&self) -> DVec3 {
        DVec3::new(self.x as f64, self.y as f64, self.z as f64)
    }
}

/// One body in one slot of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    /// The file's `type` field, kept so that a file is written back as it was read.
    pub body_type: Option<String>,
    pub joints: [Joint; JOINTS],
}

impl Body {
    pub fn joint(&self, joint: KinectJoint) -> &Joint {
        &self.joints[joint.index()]
    }
}

/// One Kinect frame: six body slots, each empty or holding a body.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Frame {
    pub bodies: [Option<Box<Body>>; SLOTS],
}

impl Frame {
    pub fn body(&self, slot: usize) -> Option<&Body> {
        self.bodies.get(slot).and_then(|b| b.as_deref())
    }
}

/// A whole `.joint` file.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct JointFile {
    pub frames: Vec<Frame>,
}

/// Where in a file something went wrong. Every field is optional: a truncated file may fail
/// before the first frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Place {
    pub frame: Option<usize>,
    pub body: Option<usize>,
    pub joint: Option<usize>,
    pub field: Option<&'static str>,
}

impl fmt::Display for Place {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts: Vec<String> = Vec::new();
        if let Some(frame) = self.frame {
            parts.push(format!("frame {frame}"));
        }
        if let Some(body) = self.body {
            parts.push(format!("body {body}"));
        }
        if let Some(joint) = self.joint {
            let name = JOINT_NAMES.get(joint).copied().unwrap_or("?");
            parts.push(format!("joint {joint} ({name})"));
        }
        if let Some(field) = self.field {
            parts.push(format!("field `{field}`"));
        }
        f.write_str(&parts.join(", "))
    }
}

/// A `.joint` file that could not be read: the file, the place in it and the cause, on one line.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    #[error("{path}: cannot read: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {error}")]
    Invalid { path: PathBuf, error: Box<Malformed> },
}

/// Bytes that are not a `.joint` file: where (frame, body, joint, field) and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Malformed {
    pub place: Place,
    pub message: String,
    /// The file's length when it ends inside a value (a copy or a download cut short): the
    /// message is then that, rather than what the parser expected next.
    pub cut_short_at: Option<usize>,
}

impl std::error::Error for Malformed {}

impl fmt::Display for Malformed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let place = self.place.to_string();
        match (self.cut_short_at, place.is_empty()) {
            (Some(byte), true) => write!(f, "ends before the first frame (byte {byte}): the file is cut short"),
            (Some(byte), false) => write!(f, "ends inside {place} (byte {byte}): the file is cut short"),
            (None, true) => f.write_str(&self.message),
            (None, false) => write!(f, "{place}: {}", self.message),
        }
    }
}

impl FormatError {
    pub fn place(&self) -> Option<Place> {
        match self {
            FormatError::Io { .. } => None,
            FormatError::Invalid { error, .. } => Some(error.place),
        }
    }
}

impl JointFile {
    /// Writes the file in the AIR-Act2Act layout, compact, with shortest round-trip numbers.
    pub fn write_to(&self, out: &mut impl Write) -> std::io::Result<()> {
        let mut buf = String::with_capacity(4096);
        out.write_all(b"[")?;
        for (i, frame) in self.frames.iter().enumerate() {
            buf.clear();
            if i > 0 {
                buf.push(',');
            }
            write_frame(&mut buf, frame);
            out.write_all(buf.as_bytes())?;
        }
        out.write_all(b"]\n")
    }

    /// Writes the file atomically: a temporary file beside `path`, then a rename, so a reader
    /// never sees half a file and an interrupted write leaves nothing behind under `path`.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        crate::fsutil::write_atomically(path, |w| self.write_to(w))
    }
}

/// One frame as the file writes it (a JSON array of six slots), appended to `buf`.
pub fn write_frame(buf: &mut String, frame: &Frame) {
    buf.push('[');
    for (s, slot) in frame.bodies.iter().enumerate() {
        if s > 0 {
            buf.push(',');
        }
        match slot {
            None => buf.push_str("null"),
            Some(body) => {
                buf.push_str("{\"type\":");
                match &body.body_type {
                    // serde_json escapes whatever string the file held.
                    Some(t) => buf.push_str(&serde_json::to_string(t).unwrap_or_else(|_| "null".into())),
                    None => buf.push_str("null"),
                }
                buf.push_str(",\"joints\":[");
                for (j, joint) in body.joints.iter().enumerate() {
                    if j > 0 {
                        buf.push(',');
                    }
                    // Rust's float Display is the shortest string that parses back to the same
                    // f32 and never uses an exponent, so it is valid JSON and round-trips.
                    let _ = write!(
                        buf,
                        "{{\"x\":{},\"y\":{},\"z\":{},\"depthX\":{},\"depthY\":{},\"colorX\":{},\"colorY\":{}}}",
                        finite(joint.x),
                        finite(joint.y),
                        finite(joint.z),
                        finite(joint.depth_x),
                        finite(joint.depth_y),
                        finite(joint.color_x),
                        finite(joint.color_y)
                    );
                }
                buf.push_str("]}");
            }
        }
    }
    buf.push(']');
}

/// JSON has no NaN or infinity; an untracked value is written as 0.
fn finite(v: f32) -> f32 {
    if v.is_finite() { v } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::parse::Parser;
    use super::*;

    fn joint_json(x: f32, y: f32, z: f32) -> String {
        format!("{{\"x\":{x},\"y\":{y},\"z\":{z},\"depthX\":1,\"depthY\":2,\"colorX\":3,\"colorY\":4,\"trackingState\":2}}")
    }

    fn body_json() -> String {
        let joints: Vec<String> = (0..JOINTS).map(|i| joint_json(i as f32 * 0.01, 0.5, 2.0)).collect();
        format!("{{\"type\":\"body\",\"extra\":[1,2,{{}}],\"joints\":[{}]}}", joints.join(","))
    }

    fn frame_json(slot1: bool) -> String {
        let b = if slot1 { body_json() } else { "null".into() };
        format!("[null,{b},null,null,null,null]")
    }

    #[test]
    fn parses_bodies_nulls_and_ignores_unknown_fields() {
        let text = format!("[{},{}]", frame_json(true), frame_json(false));
        let file = JointFile::parse(text.as_bytes()).unwrap();
        assert_eq!(file.frames.len(), 2);
        let body = file.frames[0].body(1).unwrap();
        assert_eq!(body.body_type.as_deref(), Some("body"));
        assert!((body.joint(KinectJoint::Head).x - 0.03).abs() < 1e-7);
        assert_eq!(body.joints[0].color_y, 4.0);
        assert!(file.frames[0].body(0).is_none());
        assert!(file.frames[1].body(1).is_none());
    }

    #[test]
    fn write_then_parse_round_trips_exactly() {
        let text = format!("[{},{}]", frame_json(true), frame_json(false));
        let file = JointFile::parse(text.as_bytes()).unwrap();
        let mut out = Vec::new();
        file.write_to(&mut out).unwrap();
        assert_eq!(JointFile::parse(&out).unwrap(), file);
    }

    #[test]
    fn untracked_joint_is_the_origin() {
        assert!(!Joint::default().is_tracked());
        assert!(Joint { z: 1.0, ..Default::default() }.is_tracked());
    }

    #[test]
    fn five_slots_name_the_frame() {
        let text = format!("[{},[null,null,null,null,null]]", frame_json(true));
        let Malformed { place, message: msg, .. } = JointFile::parse(text.as_bytes()).unwrap_err();
        assert_eq!(place.frame, Some(1));
        assert!(msg.contains("5 body slots"), "{msg}");
    }

    #[test]
    fn wrong_type_names_frame_body_joint_and_field() {
        let bad = frame_json(true).replacen("\"y\":0.5", "\"y\":\"high\"", 4);
        let text = format!("[{},{bad}]", frame_json(true));
        let Malformed { place, message: msg, .. } = JointFile::parse(text.as_bytes()).unwrap_err();
        assert_eq!((place.frame, place.body, place.joint, place.field), (Some(1), Some(1), Some(0), Some("y")));
        assert!(msg.contains("invalid type"), "{msg}");
    }

    #[test]
    fn number_parsing_matches_the_standard_library_exactly() {
        let mut rng = crate::rng::Rng::new(17);
        let mut texts: Vec<String> = Vec::new();
        for _ in 0..20000 {
            // Shortest representations of random f32 (what files hold) …
            let v = f32::from_bits(rng.next_u64() as u32);
            if v.is_finite() && v.abs() < 1e30 && v.abs() > 1e-30 {
                texts.push(format!("{v}"));
            }
            // … and arbitrary decimals, including halfway cases and long mantissas.
            let digits: String = (0..1 + rng.below(22)).map(|_| char::from(b'0' + rng.below(10) as u8)).collect();
            let point = rng.below(digits.len() + 1);
            let int = if point == 0 { "0" } else { &digits[..point] };
            let frac = if point == digits.len() { "0" } else { &digits[point..] };
            texts.push(format!("{int}.{frac}e{}", rng.below(40) as i32 - 20));
        }
        texts.extend(["0", "-0", "1", "16777217", "0.1", "3.4028235e38", "1e-45", "8388608.5", "16777216.000000001"].map(String::from));
        for t in texts {
            let mut p = Parser::new(t.as_bytes());
            let ours = p.number();
            let std: Result<f32, _> = t.parse();
            match (ours, std) {
                (Ok(a), Ok(b)) => assert_eq!(a.to_bits(), b.to_bits(), "{t}"),
                (Err(_), Ok(b)) => assert!(!b.is_finite(), "{t}"),
                (a, b) => panic!("{t}: {a:?} vs {b:?}"),
            }
        }
    }

    #[test]
    fn place_reads_as_a_sentence() {
        let p = Place { frame: Some(3), body: Some(1), joint: Some(3), field: Some("y") };
        assert_eq!(p.to_string(), "frame 3, body 1, joint 3 (Head), field `y`");
    }
}
