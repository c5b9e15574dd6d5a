//! The live stream's line: one JSON object a line (TCP) or a datagram (UDP), a timestamp and
//! the bodies of one Kinect frame in the AIR-Act2Act schema the `.joint` parser reads:
//!
//! ```json
//! {"t": 12.0333, "bodies": [null, {"joints": [{"x": 0.12, "y": -0.31, "z": 2.41}, …25]}]}
//! ```
//!
//! `t` is the sender's clock in seconds (any origin, increasing); `bodies` holds up to six body
//! slots (`null` or a body, missing slots are empty), a body exactly 25 joints in Kinect v2
//! order with at least `x, y, z` (camera space, metres; exactly 0, 0, 0 is untracked). Depth and
//! colour pixels and a `type` are kept when present; any other field is ignored. The user is body
//! slot 1, as in the recordings' C001 (docs/workflows.md shows a sender).

use std::fmt::Write as _;

use crate::data::format::{Body, Frame, JOINTS, Joint, SLOTS};

/// The longest line or datagram read (a 25-joint frame of six bodies with every field is
/// about 14 kB); a longer one is refused whole.
pub const MAX_LINE: usize = 64 * 1024;

/// One frame of the stream.
#[derive(Clone, Debug, PartialEq)]
pub struct LiveFrame {
    /// The sender's time (s).
    pub t: f64,
    pub frame: Frame,
}

/// Why a line was refused: counted, logged, and the loop goes on.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum BadLine {
    #[error("line of {0} bytes is longer than {MAX_LINE}")]
    TooLong(usize),
    #[error("not UTF-8 JSON: {0}")]
    Json(String),
    #[error("`t` is {0}: not a finite time")]
    Time(f64),
    #[error("{0} body slots (at most {SLOTS})")]
    Slots(usize),
    #[error("body {body}: {joints} joints (a Kinect v2 body has {JOINTS})")]
    Joints { body: usize, joints: usize },
    #[error("body {body}, joint {joint}, field `{field}`: {value} is not finite")]
    NotFinite { body: usize, joint: usize, field: &'static str, value: f64 },
}

impl BadLine {
    /// A short name of the kind, for the link log's counters.
    pub fn kind(&self) -> &'static str {
        match self {
            BadLine::TooLong(_) => "too_long",
            BadLine::Json(_) => "json",
            BadLine::Time(_) => "time",
            BadLine::Slots(_) => "slots",
            BadLine::Joints { .. } => "joints",
            BadLine::NotFinite { .. } => "not_finite",
        }
    }
}

#[derive(serde::Deserialize)]
struct WireFrame {
    t: f64,
    bodies: Vec<Option<WireBody>>,
}

#[derive(serde::Deserialize)]
struct WireBody {
    #[serde(rename = "type", default)]
    body_type: Option<String>,
    joints: Vec<WireJoint>,
}

#[derive(serde::Deserialize)]
struct WireJoint {
    x: f64,
    y: f64,
    z: f64,
    #[serde(rename = "depthX", default)]
    depth_x: f64,
    #[serde(rename = "depthY", default)]
    depth_y: f64,
    #[serde(rename = "colorX", default)]
    color_x: f64,
    #[serde(rename = "colorY", default)]
    color_y: f64,
}

/// Parses one line or datagram (a trailing `\r\n` is allowed).
pub fn parse_line(bytes: &[u8]) -> Result<LiveFrame, BadLine> {
    if bytes.len() > MAX_LINE {
        return Err(BadLine::TooLong(bytes.len()));
    }
    let wire: WireFrame = serde_json::from_slice(bytes).map_err(|e| BadLine::Json(e.to_string()))?;
    if !wire.t.is_finite() {
        return Err(BadLine::Time(wire.t));
    }
    if wire.bodies.len() > SLOTS {
        return Err(BadLine::Slots(wire.bodies.len()));
    }
    let mut frame = Frame::default();
    for (slot, body) in wire.bodies.into_iter().enumerate() {
        let Some(body) = body else { continue };
        if body.joints.len() != JOINTS {
            return Err(BadLine::Joints { body: slot, joints: body.joints.len() });
        }
        let mut joints = [Joint::default(); JOINTS];
        for (j, (w, out)) in body.joints.iter().zip(joints.iter_mut()).enumerate() {
            let fields = [
                ("x", w.x),
                ("y", w.y),
                ("z", w.z),
                ("depthX", w.depth_x),
                ("depthY", w.depth_y),
                ("colorX", w.color_x),
                ("colorY", w.color_y),
            ];
            // A value beyond f32 (e.g. 1e300) would become infinite in the file's precision.
            if let Some(&(field, value)) = fields.iter().find(|(_, v)| !(*v as f32).is_finite()) {
                return Err(BadLine::NotFinite { body: slot, joint: j, field, value });
            }
            *out = Joint {
                x: w.x as f32,
                y: w.y as f32,
                z: w.z as f32,
                depth_x: w.depth_x as f32,
                depth_y: w.depth_y as f32,
                color_x: w.color_x as f32,
                color_y: w.color_y as f32,
            };
        }
        frame.bodies[slot] = Some(Box::new(Body { body_type: body.body_type, joints }));
    }
    Ok(LiveFrame { t: wire.t, frame })
}

/// The line for one frame (without the newline): what `behave stream` sends.
pub fn write_line(t: f64, frame: &Frame) -> String {
    let mut s = String::with_capacity(4096);
    // `{:?}` of an f64 is its shortest round-trip form, always with a digit after the point.
    let _ = write!(s, "{{\"t\":{t:?},\"bodies\":");
    crate::data::format::write_frame(&mut s, frame);
    s.push('}');
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::synthetic::SynthConfig;

    fn a_frame() -> Frame {
        let data = crate::data::Dataset::synthetic(&SynthConfig::new(4, 1, vec![crate::data::scenario::ScenarioId(6)])).unwrap();
        let raw = data.raw_sample(0).unwrap().unwrap();
        raw.c001.frames[3].clone()
    }

    #[test]
    fn a_written_line_parses_back_to_the_same_frame() {
        let frame = a_frame();
        for t in [0.0, 1.0 / 30.0, 12345.678901, -3.5] {
            let line = write_line(t, &frame);
            assert!(!line.contains('\n'));
            let back = parse_line(line.as_bytes()).unwrap();
            assert_eq!(back.t, t);
            assert_eq!(back.frame, frame);
        }
    }

    #[test]
    fn fewer_slots_are_empty_and_extra_fields_are_ignored() {
        let joints: Vec<String> = (0..JOINTS).map(|j| format!("{{\"x\":{j}.5,\"y\":1,\"z\":2,\"trackingState\":2}}")).collect();
        let line = format!("{{\"t\":1,\"source\":\"kinect\",\"bodies\":[null,{{\"joints\":[{}]}}]}}\r\n", joints.join(","));
        let f = parse_line(line.as_bytes()).unwrap();
        assert!(f.frame.body(0).is_none());
        assert_eq!(f.frame.body(1).unwrap().joints[3].x, 3.5);
        assert!((2..SLOTS).all(|s| f.frame.body(s).is_none()));
    }

    #[test]
    fn bad_lines_say_what_is_wrong() {
        let body = |n: usize, x: &str| {
            let joints: Vec<String> = (0..n).map(|_| format!("{{\"x\":{x},\"y\":1,\"z\":2}}")).collect();
            format!("{{\"joints\":[{}]}}", joints.join(","))
        };
        let cases: Vec<(String, &str)> = vec![
            ("".into(), "json"),
            ("{\"t\":1}".into(), "json"),
            ("{\"t\":\"now\",\"bodies\":[]}".into(), "json"),
            ("{\"t\":NaN,\"bodies\":[]}".into(), "json"),
            ("{\"t\":1e999,\"bodies\":[]}".into(), "json"),
            (format!("{{\"t\":1,\"bodies\":[{}]}}", ["null"; 7].join(",")), "slots"),
            (format!("{{\"t\":1,\"bodies\":[null,{}]}}", body(24, "0.1")), "joints"),
            (format!("{{\"t\":1,\"bodies\":[null,{}]}}", body(25, "1e300")), "not_finite"),
            (format!("{{\"t\":1,\"bodies\":[null,{}]}}", body(25, "true")), "json"),
            ("x".repeat(MAX_LINE + 1), "too_long"),
        ];
        for (line, kind) in cases {
            let err = parse_line(line.as_bytes()).unwrap_err();
            assert_eq!(err.kind(), kind, "{err}");
            assert!(!err.to_string().contains('\n'));
        }
        assert!(parse_line(&[0xff, 0xfe, 0x00, 0x7b]).is_err());
    }
}
