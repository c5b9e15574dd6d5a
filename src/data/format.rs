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
    #[error("{path}: {}{message}", place_prefix(.place))]
    Invalid { path: PathBuf, place: Place, message: String },
}

/// Bytes that are not a `.joint` file: where (frame, body, joint, field) and why.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{}{message}", place_prefix(.place))]
pub struct Malformed {
    pub place: Place,
    pub message: String,
}

fn place_prefix(place: &Place) -> String {
    let p = place.to_string();
    if p.is_empty() { p } else { format!("{p}: ") }
}

impl FormatError {
    pub fn place(&self) -> Option<Place> {
        match self {
            FormatError::Io { .. } => None,
            FormatError::Invalid { place, .. } => Some(*place),
        }
    }
}

impl JointFile {
    /// Reads and parses a `.joint` file.
    pub fn read(path: &Path) -> Result<JointFile, FormatError> {
        let bytes = std::fs::read(path).map_err(|source| FormatError::Io { path: path.to_path_buf(), source })?;
        Self::parse(&bytes).map_err(|Malformed { place, message }| FormatError::Invalid { path: path.to_path_buf(), place, message })
    }

    /// Parses the bytes of a `.joint` file. The error names the place and the cause.
    pub fn parse(bytes: &[u8]) -> Result<JointFile, Malformed> {
        if bytes.iter().all(|b| b.is_ascii_whitespace()) {
            return Err(Malformed { place: Place::default(), message: "file is empty".into() });
        }
        let mut parser = Parser::new(bytes);
        parser.file().map_err(|message| parser.located(message))
    }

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

/// Exact powers of ten in f64 (10^22 is the largest that is exact).
const POW10: [f64; 23] =
    [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22];

/// The leading ASCII digits of `bytes` appended to `acc` (wrapping: callers only trust the
/// value for at most 19 digits in all), and how many there were.
fn digits(bytes: &[u8], mut acc: u64) -> (u64, usize) {
    let mut n = 0;
    for &c in bytes {
        let d = c.wrapping_sub(b'0');
        if d > 9 {
            break;
        }
        acc = acc.wrapping_mul(10).wrapping_add(d as u64);
        n += 1;
    }
    (acc, n)
}

/// mantissa × 10^exp10 as a correctly rounded f32, when that is cheap to get exactly (Clinger's
/// fast path): mantissa ≤ 2^53 and |exp10| ≤ 22 give the correctly rounded f64 with one
/// operation; rounding that to f32 is then correct unless it lies exactly halfway between two
/// f32 (any f32 midpoint strictly between the decimal and its f64 would be a closer f64), in
/// which case — and for f32 subnormals — `None` sends the caller to the general algorithm.
fn fast_f32(mantissa: u64, exp10: i32, negative: bool) -> Option<f32> {
    if mantissa > 1 << 53 || exp10.unsigned_abs() > 22 {
        return None;
    }
    let m = mantissa as f64;
    let x = if exp10 >= 0 { m * POW10[exp10 as usize] } else { m / POW10[(-exp10) as usize] };
    // An f64 halfway between two normal f32 has exactly bit 28 set in its low 29 bits.
    if (x.to_bits() & 0x1FFF_FFFF) == 0x1000_0000 || (x != 0.0 && x < f32::MIN_POSITIVE as f64) {
        return None;
    }
    let f = x as f32;
    Some(if negative { -f } else { f })
}

/// The parser: a cursor over the bytes that knows the current frame, body, joint and field.
///
/// It is written for this one layout (arrays of slots of bodies of joints) rather than through a
/// generic JSON tree, which makes it several times faster than a generic parser; anything it
/// does not know (other fields, any JSON value) is skipped by a complete JSON skipper.
struct Parser<'a> {
    bytes: &'a [u8],
    pos: usize,
    place: Place,
}

/// Nesting beyond this inside an ignored field is refused (no stack overflow on hostile input).
const MAX_DEPTH: usize = 128;

/// What is wrong at the parser's position (the place is added by [`Parser::located`]).
#[derive(Debug)]
struct Why(String);

type Parse<T> = Result<T, Why>;

impl<'a> Parser<'a> {
    fn new(bytes: &'a [u8]) -> Parser<'a> {
        Parser { bytes, pos: 0, place: Place::default() }
    }

    /// The error with the place and the position.
    fn located(&self, Why(message): Why) -> Malformed {
        let upto = &self.bytes[..self.pos.min(self.bytes.len())];
        let line = upto.iter().filter(|&&b| b == b'\n').count() + 1;
        let column = upto.iter().rev().take_while(|&&b| b != b'\n').count() + 1;
        Malformed { place: self.place, message: format!("{message} (line {line}, column {column})") }
    }

    fn ws(&mut self) {
        while let Some(&b) = self.bytes.get(self.pos) {
            if b == b' ' || b == b'\n' || b == b'\r' || b == b'\t' {
                self.pos += 1;
            } else {
                break;
            }
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.bytes.get(self.pos).copied()
    }

    fn eof(what: &str) -> String {
        format!("the file ends early (EOF while parsing {what})")
    }

    fn found(&self) -> &'static str {
        match self.bytes.get(self.pos) {
            None => "the end of the file",
            Some(b'"') => "a string",
            Some(b'{') => "an object",
            Some(b'[') => "an array",
            Some(b't') | Some(b'f') => "a boolean",
            Some(b'n') => "null",
            Some(b'-' | b'0'..=b'9') => "a number",
            Some(_) => "an invalid character",
        }
    }

    fn expect(&mut self, byte: u8, what: &str) -> Parse<()> {
        match self.peek() {
            Some(b) if b == byte => {
                self.pos += 1;
                Ok(())
            }
            None => Err(Why(Self::eof(what))),
            Some(_) => Err(Why(format!("expected `{}` in {what}, found {}", byte as char, self.found()))),
        }
    }

    /// After an element of a list: `true` if another follows, `false` at `close`.
    fn more(&mut self, close: u8, what: &str) -> Parse<bool> {
        match self.peek() {
            Some(b',') => {
                self.pos += 1;
                Ok(true)
            }
            Some(b) if b == close => {
                self.pos += 1;
                Ok(false)
            }
            None => Err(Why(Self::eof(what))),
            Some(_) => Err(Why(format!("expected `,` or `{}` in {what}, found {}", close as char, self.found()))),
        }
    }

    fn literal(&mut self, word: &[u8]) -> bool {
        if self.bytes[self.pos..].starts_with(word) {
            self.pos += word.len();
            true
        } else {
            false
        }
    }

    /// A string's raw bytes between the quotes (escapes left in), and whether it had any.
    fn raw_string(&mut self) -> Parse<(&'a [u8], bool)> {
        self.expect(b'"', "a string")?;
        let start = self.pos;
        let mut escaped = false;
        loop {
            let rest = &self.bytes[self.pos.min(self.bytes.len())..];
            let Some(i) = rest.iter().position(|&b| b == b'"' || b == b'\\' || b < 0x20) else {
                self.pos = self.bytes.len();
                return Err(Why(Self::eof("a string")));
            };
            self.pos += i;
            match self.bytes[self.pos] {
                b'"' => {
                    self.pos += 1;
                    return Ok((&self.bytes[start..self.pos - 1], escaped));
                }
                b'\\' => {
                    escaped = true;
                    self.pos += 2;
                }
                _ => return Err(Why("control character inside a string".into())),
            }
        }
    }

    fn string(&mut self) -> Parse<String> {
        let start = self.pos;
        let (raw, escaped) = self.raw_string()?;
        if escaped {
            // Rare: let serde_json apply the escapes exactly.
            return serde_json::from_slice(&self.bytes[start..self.pos]).map_err(|e| Why(format!("invalid string: {e}")));
        }
        std::str::from_utf8(raw).map(str::to_owned).map_err(|_| Why("string is not UTF-8".into()))
    }

    /// A JSON number as f32 (correctly rounded); NaN, infinities and overflow are refused.
    fn number(&mut self) -> Parse<f32> {
        self.ws();
        let start = self.pos;
        let b = self.bytes;
        let mut p = start;
        let negative = b.get(p) == Some(&b'-');
        if negative {
            p += 1;
        }
        // Scan per the JSON grammar, gathering the digits into one integer on the way.
        let (mantissa, n_int) = digits(&b[p..], 0);
        p += n_int;
        if n_int == 0 {
            return Err(Why(match b.get(start) {
                Some(b'N' | b'I' | b'-') => {
                    let word: String =
                        b[start..].iter().take(9).take_while(|c| c.is_ascii_alphanumeric() || **c == b'-').map(|&c| c as char).collect();
                    format!("invalid number `{word}`: a coordinate must be a finite number")
                }
                _ => format!("invalid type: expected a number, found {}", self.found()),
            }));
        }
        let (mut mantissa, mut n_digits, mut exp10) = (mantissa, n_int, 0i32);
        if b.get(p) == Some(&b'.') {
            p += 1;
            let (m, n_frac) = digits(&b[p..], mantissa);
            if n_frac == 0 {
                self.pos = p;
                return Err(Why("invalid number: digits expected after `.`".into()));
            }
            p += n_frac;
            mantissa = m;
            n_digits += n_frac;
            exp10 = -(n_frac as i32);
        }
        if matches!(b.get(p), Some(b'e' | b'E')) {
            p += 1;
            let negative_exp = b.get(p) == Some(&b'-');
            if matches!(b.get(p), Some(b'+' | b'-')) {
                p += 1;
            }
            let (e, n_exp) = digits(&b[p..], 0);
            if n_exp == 0 {
                self.pos = p;
                return Err(Why("invalid number: digits expected in the exponent".into()));
            }
            p += n_exp;
            // Beyond 4 exponent digits the value is 0 or out of range anyway: leave it to std.
            let e = if n_exp > 4 { 99_999 } else { e as i32 };
            exp10 += if negative_exp { -e } else { e };
        }
        // Up to 19 digits fit in a u64 exactly; longer numbers take the general algorithm.
        let fast = if n_digits <= 19 { fast_f32(mantissa, exp10, negative) } else { None };
        let v = match fast {
            Some(v) => v,
            None => {
                // The scanned bytes are ASCII digits, signs, `.` and `e`: always UTF-8.
                let text = std::str::from_utf8(&b[start..p]).unwrap_or("");
                text.parse().map_err(|_| Why(format!("invalid number `{text}`")))?
            }
        };
        if !v.is_finite() {
            let text = String::from_utf8_lossy(&b[start..p]);
            return Err(Why(format!("{text} is not a finite coordinate (out of range)")));
        }
        self.pos = p;
        Ok(v)
    }

    /// Skips any JSON value.
    fn skip_value(&mut self, depth: usize) -> Parse<()> {
        if depth > MAX_DEPTH {
            return Err(Why(format!("nested more than {MAX_DEPTH} levels deep")));
        }
        match self.peek() {
            None => Err(Why(Self::eof("a value"))),
            Some(b'{') => {
                self.pos += 1;
                if self.peek() == Some(b'}') {
                    self.pos += 1;
                    return Ok(());
                }
                loop {
                    self.raw_string()?;
                    self.expect(b':', "an object")?;
                    self.skip_value(depth + 1)?;
                    if !self.more(b'}', "an object")? {
                        return Ok(());
                    }
                }
            }
            Some(b'[') => {
                self.pos += 1;
                if self.peek() == Some(b']') {
                    self.pos += 1;
                    return Ok(());
                }
                loop {
                    self.skip_value(depth + 1)?;
                    if !self.more(b']', "an array")? {
                        return Ok(());
                    }
                }
            }
            Some(b'"') => self.raw_string().map(|_| ()),
            Some(b'-' | b'0'..=b'9') => self.number().map(|_| ()),
            Some(_) => {
                if self.literal(b"true") || self.literal(b"false") || self.literal(b"null") {
                    Ok(())
                } else {
                    Err(Why(format!("expected a value, found {}", self.found())))
                }
            }
        }
    }

    fn file(&mut self) -> Parse<JointFile> {
        if self.peek() != Some(b'[') {
            return Err(Why(format!("expected a JSON array of frames, found {}", self.found())));
        }
        self.pos += 1;
        let mut frames = Vec::with_capacity(256);
        if self.peek() == Some(b']') {
            self.pos += 1;
        } else {
            loop {
                self.place = Place { frame: Some(frames.len()), ..Place::default() };
                frames.push(self.frame()?);
                self.place = Place::default();
                if !self.more(b']', "the array of frames")? {
                    break;
                }
            }
        }
        if self.peek().is_some() {
            return Err(Why(format!("unexpected {} after the array of frames", self.found())));
        }
        Ok(JointFile { frames })
    }

    fn frame(&mut self) -> Parse<Frame> {
        if self.peek() != Some(b'[') {
            return Err(Why(format!("invalid type: expected an array of {SLOTS} body slots, found {}", self.found())));
        }
        self.pos += 1;
        let mut frame = Frame::default();
        let mut n = 0usize;
        if self.peek() != Some(b']') {
            loop {
                self.place.body = Some(n);
                let body = self.slot()?;
                if n < SLOTS {
                    frame.bodies[n] = body;
                }
                n += 1;
                self.place.body = None;
                if !self.more(b']', "a frame")? {
                    break;
                }
            }
        } else {
            self.pos += 1;
        }
        if n != SLOTS {
            return Err(Why(format!("has {n} body slots, expected {SLOTS}")));
        }
        Ok(frame)
    }

    fn slot(&mut self) -> Parse<Option<Box<Body>>> {
        match self.peek() {
            Some(b'n') if self.literal(b"null") => Ok(None),
            Some(b'{') => self.body().map(|b| Some(Box::new(b))),
            None => Err(Why(Self::eof("a frame"))),
            Some(_) => Err(Why(format!("invalid type: expected null or a body object, found {}", self.found()))),
        }
    }

    fn body(&mut self) -> Parse<Body> {
        self.expect(b'{', "a body")?;
        let mut body_type = None;
        let mut joints = None;
        if self.peek() == Some(b'}') {
            self.pos += 1;
        } else {
            loop {
                let key = self.key()?;
                self.expect(b':', "a body")?;
                match key {
                    b"joints" => {
                        self.place.field = Some("joints");
                        joints = Some(self.joints()?);
                        self.place.field = None;
                        self.place.joint = None;
                    }
                    b"type" => {
                        self.place.field = Some("type");
                        body_type = match self.peek() {
                            Some(b'"') => Some(self.string()?),
                            _ => {
                                let start = self.pos;
                                self.skip_value(1)?;
                                let raw = String::from_utf8_lossy(&self.bytes[start..self.pos]).into_owned();
                                (raw != "null").then_some(raw)
                            }
                        };
                        self.place.field = None;
                    }
                    _ => self.skip_value(1)?,
                }
                if !self.more(b'}', "a body")? {
                    break;
                }
            }
        }
        let Some(joints) = joints else {
            return Err(Why("body has no `joints`".into()));
        };
        Ok(Body { body_type, joints })
    }

    /// An object key (escapes in keys are kept raw: no known key has any).
    fn key(&mut self) -> Parse<&'a [u8]> {
        match self.peek() {
            Some(b'"') => self.raw_string().map(|(k, _)| k),
            None => Err(Why(Self::eof("an object"))),
            Some(_) => Err(Why(format!("expected a field name, found {}", self.found()))),
        }
    }

    fn joints(&mut self) -> Parse<[Joint; JOINTS]> {
        if self.peek() != Some(b'[') {
            return Err(Why(format!("invalid type: expected an array of {JOINTS} joints, found {}", self.found())));
        }
        self.pos += 1;
        let mut joints = [Joint::default(); JOINTS];
        let mut n = 0usize;
        if self.peek() == Some(b']') {
            self.pos += 1;
        } else {
            loop {
                self.place.joint = Some(n);
                let joint = self.joint()?;
                if n < JOINTS {
                    joints[n] = joint;
                }
                n += 1;
                if !self.more(b']', "the joints")? {
                    break;
                }
            }
        }
        self.place.joint = None;
        if n != JOINTS {
            return Err(Why(format!("body has {n} joints, expected {JOINTS}")));
        }
        Ok(joints)
    }

    /// The usual layout, `{"x":…,"y":…,"z":…,"depthX":…,"depthY":…,"colorX":…,"colorY":…}`
    /// (any whitespace), read without a general key lookup; anything else goes back to the
    /// general path, which also reports errors.
    fn canonical_joint(&mut self) -> Option<Joint> {
        const KEYS: [&[u8]; 7] = [b"\"x\"", b"\"y\"", b"\"z\"", b"\"depthX\"", b"\"depthY\"", b"\"colorX\"", b"\"colorY\""];
        let save = self.pos;
        let mut v = [0.0f32; 7];
        for (i, (slot, key)) in v.iter_mut().zip(KEYS).enumerate() {
            let open = if i == 0 { b'{' } else { b',' };
            let ok = self.peek() == Some(open)
                && {
                    self.pos += 1;
                    self.ws();
                    self.bytes[self.pos..].starts_with(key)
                }
                && {
                    self.pos += key.len();
                    self.peek() == Some(b':')
                }
                && {
                    self.pos += 1;
                    self.number().map(|x| *slot = x).is_ok()
                };
            if !ok {
                self.pos = save;
                return None;
            }
        }
        if self.peek() != Some(b'}') {
            self.pos = save;
            return None;
        }
        self.pos += 1;
        Some(Joint { x: v[0], y: v[1], z: v[2], depth_x: v[3], depth_y: v[4], color_x: v[5], color_y: v[6] })
    }

    fn joint(&mut self) -> Parse<Joint> {
        if self.peek() != Some(b'{') {
            return Err(Why(format!("invalid type: expected a joint object with x, y, z, found {}", self.found())));
        }
        if let Some(j) = self.canonical_joint() {
            return Ok(j);
        }
        self.pos += 1;
        let mut j = Joint::default();
        let mut seen = [false; 3];
        if self.peek() == Some(b'}') {
            self.pos += 1;
        } else {
            loop {
                let key = self.key()?;
                self.expect(b':', "a joint")?;
                let (name, slot): (&'static str, Option<&mut f32>) = match key {
                    b"x" => ("x", Some(&mut j.x)),
                    b"y" => ("y", Some(&mut j.y)),
                    b"z" => ("z", Some(&mut j.z)),
                    b"depthX" => ("depthX", Some(&mut j.depth_x)),
                    b"depthY" => ("depthY", Some(&mut j.depth_y)),
                    b"colorX" => ("colorX", Some(&mut j.color_x)),
                    b"colorY" => ("colorY", Some(&mut j.color_y)),
                    _ => ("", None),
                };
                match slot {
                    Some(slot) => {
                        self.place.field = Some(name);
                        *slot = self.number()?;
                        self.place.field = None;
                        match name {
                            "x" => seen[0] = true,
                            "y" => seen[1] = true,
                            "z" => seen[2] = true,
                            _ => {}
                        }
                    }
                    None => self.skip_value(1)?,
                }
                if !self.more(b'}', "a joint")? {
                    break;
                }
            }
        }
        for (ok, name) in seen.iter().zip(["x", "y", "z"]) {
            if !ok {
                self.place.field = Some(name);
                return Err(Why(format!("missing field `{name}`")));
            }
        }
        Ok(j)
    }
}

#[cfg(test)]
mod tests {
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
        let Malformed { place, message: msg } = JointFile::parse(text.as_bytes()).unwrap_err();
        assert_eq!(place.frame, Some(1));
        assert!(msg.contains("5 body slots"), "{msg}");
    }

    #[test]
    fn wrong_type_names_frame_body_joint_and_field() {
        let bad = frame_json(true).replacen("\"y\":0.5", "\"y\":\"high\"", 4);
        let text = format!("[{},{bad}]", frame_json(true));
        let Malformed { place, message: msg } = JointFile::parse(text.as_bytes()).unwrap_err();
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
