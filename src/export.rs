//! Taking a behaviour to a real Pepper: the `ALMotion.angleInterpolation(names, angleLists,
//! timeLists, True)` call that plays it, as a Python script and as JSON with the same content.
//! Angles are clamped into Pepper's limits; times start at 10 Hz and are stretched wherever a
//! step would move a joint faster than its URDF velocity limit; the motion starts from and ends
//! at Pepper's rest pose.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::data::extraction::MODEL_HZ;
use crate::generate::Behaviour;
use crate::robot::{ANGLES, PepperAngles, PepperJoint};

/// Shortest time to move between the rest pose and the behaviour (s): no jump at the start.
pub const REST_TRANSITION_MIN_S: f64 = 1.5;
/// Share of a joint's velocity limit a step may use (a margin for NAOqi's interpolation, which
/// accelerates and decelerates inside a step).
pub const VELOCITY_SHARE: f64 = 0.8;

/// The arguments of one `angleInterpolation` call, and how its timing was made.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct NaoqiMotion {
    /// NAOqi joint names.
    pub names: Vec<String>,
    /// Per joint: the angles (radians) at each key time.
    pub angle_lists: Vec<Vec<f64>>,
    /// Per joint: the key times (seconds from the call), strictly increasing.
    pub time_lists: Vec<Vec<f64>>,
    pub is_absolute: bool,
    /// Steps of the behaviour (1-based, as frames after the first) whose 0.1 s had to be
    /// stretched to respect a velocity limit.
    #[serde(rename = "slowed_steps")]
    pub slowed_steps: Vec<usize>,
    /// Duration of the behaviour at 10 Hz, and as exported (including the moves from and to
    /// the rest pose).
    #[serde(rename = "duration_10hz_s")]
    pub duration_10hz_s: f64,
    #[serde(rename = "duration_s")]
    pub duration_s: f64,
    /// Frames whose angles were outside Pepper's limits and were clamped.
    #[serde(rename = "clamped_frames")]
    pub clamped_frames: usize,
    /// Where the base goes (a reach that steps toward the user's hand); absent when it stays.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub base: Option<BaseMotion>,
}

/// The base's path, on the same key times as the angles: positions in NAOqi's FRAME_ROBOT as it
/// was at the start (x forward, y left, metres), played as `ALMotion.move` velocities from key
/// to key (the robot does not turn).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BaseMotion {
    pub times: Vec<f64>,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
}

/// The shortest time (s) to go from `a` to `b` without any joint above `VELOCITY_SHARE` of its
/// limit.
pub fn min_step_time(a: &PepperAngles, b: &PepperAngles) -> f64 {
    PepperJoint::ALL.iter().map(|&j| (b.get(j) - a.get(j)).abs() / (j.max_velocity() * VELOCITY_SHARE)).fold(0.0, f64::max)
}

/// A frame whose angle is NaN or infinite (a motion for a real robot never carries one).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("frame {frame} ({:.1} s): {joint} is {value}; a motion for the robot cannot carry a non-finite angle", *frame as f64 / MODEL_HZ as f64)]
pub struct NonFiniteAngle {
    pub frame: usize,
    pub joint: PepperJoint,
    pub value: f64,
}

/// Why a behaviour could not be exported (each names the file).
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("{}: {source}", path.display())]
    Motion { path: PathBuf, source: NonFiniteAngle },
    #[error("{}: name the script .py (its JSON twin is written beside it as .json)", path.display())]
    TwinIsScript { path: PathBuf },
    #[error("{}: name it .py (NAOqi), .csv or .json", path.display())]
    UnknownFormat { path: PathBuf },
    #[error("{}: cannot write: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },
}

/// The motion for `frames` (10 Hz): rest → frames → rest; with `base` (one per frame, the
/// robot's frame, empty when the base stays) the base's path on the same key times, back at its
/// start by the end. A NaN or infinite angle is refused (naming the frame and the joint): a
/// motion for a real robot never carries one.
pub fn naoqi_motion(frames: &[PepperAngles], base: &[glam::DVec3]) -> Result<NaoqiMotion, NonFiniteAngle> {
    for (frame, a) in frames.iter().enumerate() {
        if let Some(&joint) = PepperJoint::ALL.iter().find(|j| !a.get(**j).is_finite()) {
            return Err(NonFiniteAngle { frame, joint, value: a.get(joint) });
        }
    }
    let clamped_frames = frames.iter().filter(|a| !a.in_limits()).count();
    let poses: Vec<PepperAngles> = frames.iter().map(PepperAngles::clamped).collect();
    let step = 1.0 / MODEL_HZ as f64;
    let mut keys: Vec<(f64, PepperAngles)> = Vec::with_capacity(poses.len() + 1);
    let mut slowed_steps = Vec::new();
    let mut t = 0.0;
    let mut prev = PepperAngles::REST;
    for (i, pose) in poses.iter().enumerate() {
        let need = min_step_time(&prev, pose);
        let dt = if i == 0 {
            need.max(REST_TRANSITION_MIN_S)
        } else if need > step {
            slowed_steps.push(i);
            need
        } else {
            step
        };
        t += dt;
        keys.push((t, *pose));
        prev = *pose;
    }
    // The way back to rest also brings the base home, at no more than half its top speed on
    // average (NAOqi accelerates and brakes inside the segment).
    let home = base.last().map_or(0.0, |b| b.length() / (0.5 * crate::robot::base::MAX_SPEED_MPS));
    t += min_step_time(&prev, &PepperAngles::REST).max(REST_TRANSITION_MIN_S).max(home);
    keys.push((t, PepperAngles::REST));
    let base = (!base.is_empty()).then(|| {
        // The robot's frame (x right, z back) → FRAME_ROBOT (x forward, y left); the first key
        // (the first frame) is where the base starts.
        let at = |i: usize| base.get(i).copied().unwrap_or_default();
        let n = keys.len();
        BaseMotion {
            times: std::iter::once(0.0).chain(keys.iter().map(|k| round6(k.0))).collect(),
            x: std::iter::once(0.0).chain((0..n).map(|i| if i + 1 == n { 0.0 } else { round6(-at(i).z) })).collect(),
            y: std::iter::once(0.0).chain((0..n).map(|i| if i + 1 == n { 0.0 } else { round6(-at(i).x) })).collect(),
        }
    });
    Ok(NaoqiMotion {
        names: PepperJoint::ALL.iter().map(|j| j.name().to_string()).collect(),
        angle_lists: (0..ANGLES).map(|k| keys.iter().map(|(_, a)| round6(a.0[k])).collect()).collect(),
        time_lists: (0..ANGLES).map(|_| keys.iter().map(|(t, _)| round6(*t)).collect()).collect(),
        is_absolute: true,
        slowed_steps,
        duration_10hz_s: poses.len().saturating_sub(1) as f64 * step,
        duration_s: round6(t),
        clamped_frames,
        base,
    })
}

/// Six decimals: what the files carry (µrad and µs), so script and JSON agree exactly (and no
/// `-0.000000`: adding +0 turns −0 into +0).
fn round6(v: f64) -> f64 {
    (v * 1e6).round() / 1e6 + 0.0
}

fn py_list(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{x:.6}")).collect();
    format!("[{}]", items.join(", "))
}

/// `text` as a Python string literal (`u"…"`, the same string in Python 2.7 and 3) made of
/// printable ASCII only: `"` and `\` escaped, every other character outside 0x20–0x7E written
/// as `\xNN`, `\uNNNN` or `\UNNNNNNNN`. No line break of any kind (`\n`, `\r`, U+2028, a form
/// feed, …) reaches the file, so text from a file name, a note or a dataset can end neither the
/// literal nor the line: it stays data.
pub fn python_str(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 3);
    out.push_str("u\"");
    for c in text.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            ' '..='~' => out.push(c),
            c if (c as u32) < 0x100 => out.push_str(&format!("\\x{:02x}", c as u32)),
            c if (c as u32) < 0x10000 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push_str(&format!("\\U{:08x}", c as u32)),
        }
    }
    out.push('"');
    out
}

/// The Python 3 script: connects to the robot over NAOqi's own protocol (libqi's `qi` package,
/// the library the live loop's bridge uses), wakes it, plays the motion, rests. `header` lines say what produced it; they reach the script
/// only as the string literals of its `source` list ([`python_str`]), never in a comment.
pub fn python_script(m: &NaoqiMotion, header: &[String]) -> String {
    let mut s = String::new();
    s.push_str("#!/usr/bin/env python3\n# -*- coding: utf-8 -*-\n");
    s.push_str("# A behaviour for Pepper, written by behave. What it was made from is in `source` below\n# (and in the JSON file beside this one).\n");
    s.push_str(&format!(
        "#\n# Angles are clamped to Pepper's joint limits ({} frame(s) needed it). Key times start at 10 Hz;\n\
         # {} step(s) were slowed so that no joint exceeds {:.0} % of its URDF velocity limit\n\
         # (HipPitch 2.93 rad/s, HeadPitch 9.23, ShoulderPitch and ElbowYaw 7.34, ShoulderRoll and ElbowRoll 9.23).\n\
         # The behaviour lasts {:.1} s at 10 Hz and {:.1} s as exported, with the moves from and back to the rest pose.\n\
         #\n# Usage: python3 {{this file}} [ROBOT_IP] [PORT]   (libqi: python3 -m pip install qi; default 127.0.0.1 9559)\n\n",
        m.clamped_frames,
        m.slowed_steps.len(),
        VELOCITY_SHARE * 100.0,
        m.duration_10hz_s,
        m.duration_s
    ));
    s.push_str("import sys\n\n");
    s.push_str("source = [\n");
    for line in header {
        s.push_str(&format!("    {},\n", python_str(line)));
    }
    s.push_str("]\n\n");
    s.push_str(&format!("names = {:?}\n\n", m.names));
    s.push_str("angleLists = [\n");
    for l in &m.angle_lists {
        s.push_str(&format!("    {},\n", py_list(l)));
    }
    s.push_str("]\n\ntimeLists = [\n");
    for l in &m.time_lists {
        s.push_str(&format!("    {},\n", py_list(l)));
    }
    s.push_str("]\n\nisAbsolute = True\n\n");
    let Some(base) = &m.base else {
        s.push_str(
            "\ndef main(ip=\"127.0.0.1\", port=9559):\n\
             \x20   import qi\n\
             \x20   session = qi.Session()\n\
             \x20   session.connect(\"tcp://%s:%d\" % (ip, port))\n\
             \x20   motion = session.service(\"ALMotion\")\n\
             \x20   motion.wakeUp()\n\
             \x20   print(\"playing %d joints, %.1f s\" % (len(names), timeLists[0][-1]))\n\
             \x20   motion.angleInterpolation(names, angleLists, timeLists, isAbsolute)\n\
             \x20   motion.rest()\n\
             \n\n\
             if __name__ == \"__main__\":\n\
             \x20   args = sys.argv[1:]\n\
             \x20   main(args[0] if args else \"127.0.0.1\", int(args[1]) if len(args) > 1 else 9559)\n",
        );
        return s;
    };
    s.push_str("# The base steps toward the user's hand and back (FRAME_ROBOT at the start: x forward, y left,\n# metres), key by key with the angles.\n");
    s.push_str(&format!("baseTimes = {}\n", py_list(&base.times)));
    s.push_str(&format!("baseX = {}\n", py_list(&base.x)));
    s.push_str(&format!("baseY = {}\n\n", py_list(&base.y)));
    s.push_str(
        "\ndef drive(motion, start):\n\
         \x20   import time\n\
         \x20   for k in range(1, len(baseTimes)):\n\
         \x20       dt = baseTimes[k] - baseTimes[k - 1]\n\
         \x20       motion.move((baseX[k] - baseX[k - 1]) / dt, (baseY[k] - baseY[k - 1]) / dt, 0.0)\n\
         \x20       delay = start + baseTimes[k] - time.time()\n\
         \x20       if delay > 0:\n\
         \x20           time.sleep(delay)\n\
         \x20   motion.stopMove()\n\
         \n\n\
         def main(ip=\"127.0.0.1\", port=9559):\n\
         \x20   import time\n\
         \x20   import qi\n\
         \x20   session = qi.Session()\n\
         \x20   session.connect(\"tcp://%s:%d\" % (ip, port))\n\
         \x20   motion = session.service(\"ALMotion\")\n\
         \x20   motion.wakeUp()\n\
         \x20   print(\"playing %d joints and the base, %.1f s\" % (len(names), timeLists[0][-1]))\n\
         \x20   task = motion.angleInterpolation(names, angleLists, timeLists, isAbsolute, _async=True)\n\
         \x20   try:\n\
         \x20       drive(motion, time.time())\n\
         \x20   finally:\n\
         \x20       motion.stopMove()\n\
         \x20   task.wait()\n\
         \x20   motion.rest()\n\
         \n\n\
         if __name__ == \"__main__\":\n\
         \x20   args = sys.argv[1:]\n\
         \x20   main(args[0] if args else \"127.0.0.1\", int(args[1]) if len(args) > 1 else 9559)\n",
    );
    s
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// A Python script calling ALMotion.angleInterpolation, and its JSON twin (same name, .json).
    Naoqi,
    /// Time, the ten angles, the FK positions.
    Csv,
    Json,
}

impl Format {
    /// The format a file name asks for: `.py` NAOqi, `.csv`, `.json`.
    pub fn from_path(path: &Path) -> Option<Format> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "py" => Some(Format::Naoqi),
            "csv" => Some(Format::Csv),
            "json" => Some(Format::Json),
            _ => None,
        }
    }
}

/// Where the NAOqi JSON twin of a script goes.
pub fn naoqi_json_path(script: &Path) -> PathBuf {
    script.with_extension("json")
}

/// Writes `behaviour` in `format` to `out` (atomically; the NAOqi twin too). `source` says what
/// produced it, for the files' headers.
pub fn write_behaviour(behaviour: &Behaviour, format: Format, out: &Path, source: &[String]) -> Result<Vec<PathBuf>, ExportError> {
    let write = |path: &Path, bytes: &[u8]| -> Result<(), ExportError> {
        crate::fsutil::write_atomically(path, |w| w.write_all(bytes))
            .map_err(|source| ExportError::Write { path: path.to_path_buf(), source })
    };
    let pretty = |json: &serde_json::Value| format!("{}\n", serde_json::to_string_pretty(json).expect("a JSON value always serialises"));
    match format {
        Format::Naoqi => {
            let m = naoqi_motion(&behaviour.angles, &behaviour.base)
                .map_err(|source| ExportError::Motion { path: out.to_path_buf(), source })?;
            let twin = naoqi_json_path(out);
            if twin == out {
                return Err(ExportError::TwinIsScript { path: out.to_path_buf() });
            }
            write(&twin, pretty(&serde_json::json!({ "source": source, "motion": m })).as_bytes())?;
            write(out, python_script(&m, source).as_bytes())?;
            Ok(vec![out.to_path_buf(), twin])
        }
        Format::Csv => {
            let mut bytes = Vec::new();
            behaviour.write_csv(&mut bytes).map_err(|source| ExportError::Write { path: out.to_path_buf(), source })?;
            write(out, &bytes)?;
            Ok(vec![out.to_path_buf()])
        }
        Format::Json => {
            let json = serde_json::json!({ "source": source, "layout": crate::generate::layout_json(), "frames": behaviour.frames_json() });
            write(out, pretty(&json).as_bytes())?;
            Ok(vec![out.to_path_buf()])
        }
    }
}

/// What a script's top level is, in order (kind and name), as the tests of its structure expect.
pub const EXPECTED_STATEMENTS: [&str; 8] =
    ["Import sys", "Assign source", "Assign names", "Assign angleLists", "Assign timeLists", "Assign isAbsolute", "FunctionDef main", "If"];

/// Whether a `python3` with `ast` is here (for the tests that parse scripts).
pub fn python_here() -> bool {
    std::process::Command::new("python3").arg("-c").arg("import ast").output().is_ok_and(|o| o.status.success())
}

/// The top-level statements of a Python file (kind and name) and its `source` list, as Python 3's
/// `ast` reads them (for tests: panics when Python cannot parse the file).
pub fn parse_script(path: &Path) -> (Vec<String>, Vec<String>) {
    let prog = r#"
import ast, json, sys
tree = ast.parse(open(sys.argv[1], encoding="utf-8").read())
out, source = [], None
for n in tree.body:
    if isinstance(n, ast.Assign):
        name = n.targets[0].id
        out.append("Assign " + name)
        if name == "source":
            source = ast.literal_eval(n.value)
    elif isinstance(n, ast.ImportFrom):
        out.append("ImportFrom " + n.module)
    elif isinstance(n, ast.Import):
        out.append("Import " + ",".join(a.name for a in n.names))
    elif isinstance(n, ast.FunctionDef):
        out.append("FunctionDef " + n.name)
    else:
        out.append(type(n).__name__)
print(json.dumps({"statements": out, "source": source}))
"#;
    let o = std::process::Command::new("python3").arg("-c").arg(prog).arg(path).output().expect("python3");
    assert!(o.status.success(), "python3 could not parse {}: {}", path.display(), String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let list = |k: &str| v[k].as_array().map(|a| a.iter().filter_map(|x| x.as_str().map(str::to_string)).collect()).unwrap_or_default();
    (list("statements"), list("source"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wave(n: usize, speed: f64) -> Vec<PepperAngles> {
        (0..n)
            .map(|i| {
                let mut a = PepperAngles::REST;
                a.set(PepperJoint::RShoulderPitch, 1.0 - 0.8 * (i as f64 * speed).sin());
                a.set(PepperJoint::HipPitch, -0.3 * (i as f64 * speed * 0.5).sin());
                a
            })
            .collect()
    }

    fn check(m: &NaoqiMotion) {
        assert_eq!(m.names.len(), ANGLES);
        assert_eq!(m.angle_lists.len(), ANGLES);
        assert_eq!(m.time_lists.len(), ANGLES);
        for (k, j) in PepperJoint::ALL.iter().enumerate() {
            let (lo, hi) = j.limits();
            let (a, t) = (&m.angle_lists[k], &m.time_lists[k]);
            assert_eq!(a.len(), t.len());
            assert!(a.iter().all(|v| (lo - 1e-6..=hi + 1e-6).contains(v)), "{j} inside its limits");
            assert!(t.windows(2).all(|w| w[1] > w[0]) && t[0] > 0.0, "times strictly increase");
            let mut prev = (0.0, PepperAngles::REST.get(*j));
            for (&ti, &ai) in t.iter().zip(a) {
                let v = (ai - prev.1).abs() / (ti - prev.0);
                assert!(v <= j.max_velocity() + 1e-3, "{j}: {v} rad/s");
                prev = (ti, ai);
            }
        }
    }

    #[test]
    fn slow_behaviours_keep_10_hz_and_start_and_end_at_rest() {
        let m = naoqi_motion(&wave(30, 0.05), &[]).unwrap();
        check(&m);
        assert!(m.slowed_steps.is_empty());
        let t = &m.time_lists[0];
        assert!(t[0] >= REST_TRANSITION_MIN_S);
        for w in t[..t.len() - 1].windows(2) {
            assert!((w[1] - w[0] - 0.1).abs() < 1e-6);
        }
        for (k, l) in m.angle_lists.iter().enumerate() {
            assert!((l.last().unwrap() - PepperAngles::REST.0[k]).abs() < 1e-6, "ends at rest");
        }
    }

    #[test]
    fn fast_steps_are_slowed_to_the_velocity_limits_and_reported() {
        let m = naoqi_motion(&wave(40, 1.7), &[]).unwrap();
        check(&m);
        assert!(!m.slowed_steps.is_empty());
        assert!(m.duration_s > m.duration_10hz_s + 2.0 * REST_TRANSITION_MIN_S - 1e-9);
    }

    #[test]
    fn out_of_limit_angles_are_clamped_and_counted() {
        let mut a = PepperAngles::REST;
        a.set(PepperJoint::HipPitch, -3.0);
        let m = naoqi_motion(&[a, a], &[]).unwrap();
        check(&m);
        assert_eq!(m.clamped_frames, 2);
        assert!((m.angle_lists[0][0] - PepperJoint::HipPitch.limits().0).abs() < 1e-6);
    }

    #[test]
    fn the_script_carries_the_same_numbers_as_the_json() {
        let m = naoqi_motion(&wave(12, 0.3), &[]).unwrap();
        let s = python_script(&m, &["made by a test".into()]);
        assert!(s.contains("    u\"made by a test\",\n"));
        assert!(s.contains("angleInterpolation(names, angleLists, timeLists, isAbsolute)"));
        for l in &m.angle_lists {
            assert!(s.contains(&py_list(l)));
        }
        let json = serde_json::to_value(&m).unwrap();
        assert_eq!(json["angleLists"].as_array().unwrap().len(), ANGLES);
        assert_eq!(json["timeLists"][3].as_array().unwrap().len(), m.time_lists[3].len());
    }

    /// Lines made to break out of a comment or a string literal in Python.
    const HOSTILE: [&str; 7] = [
        "checkpoint: a\rprint(\"INJECTED\")\r#.ckpt",
        "dataset: x\nimport os; os.system('touch pwned')",
        "note: \u{2028}print(1)\u{2029}\u{85}\u{c}\u{b}",
        "quotes \" ' \"\"\" ''' and \\ backslash \\\" end\\",
        "unicode: ünïcödé 日本 \u{1F916} \u{0}",
        "tab\there",
        "",
    ];

    #[test]
    fn python_literals_are_printable_ascii_and_nothing_else() {
        for h in HOSTILE {
            let lit = python_str(h);
            assert!(lit.bytes().all(|b| (0x20..=0x7e).contains(&b)), "{lit}");
            assert!(lit.starts_with("u\"") && lit.ends_with('"'));
        }
    }

    #[test]
    fn a_non_finite_angle_is_refused_with_its_frame_and_joint() {
        let mut frames = wave(5, 0.1);
        frames[3].set(PepperJoint::RElbowRoll, f64::NAN);
        let e = naoqi_motion(&frames, &[]).unwrap_err();
        assert_eq!((e.frame, e.joint), (3, PepperJoint::RElbowRoll));
        assert!(e.to_string().contains("frame 3 (0.3 s): RElbowRoll is NaN"), "{e}");
        frames[3].set(PepperJoint::RElbowRoll, f64::INFINITY);
        assert!(naoqi_motion(&frames, &[]).unwrap_err().to_string().contains("RElbowRoll is inf"));
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("m.py");
        let b = Behaviour {
            angles: frames.clone(),
            positions: frames.iter().map(PepperAngles::forward_kinematics).collect(),
            outside_limits: vec![false; frames.len()],
            base: Vec::new(),
        };
        let e = write_behaviour(&b, Format::Naoqi, &out, &[]).unwrap_err().to_string();
        assert!(e.starts_with(&out.display().to_string()) && e.lines().count() == 1, "{e}");
        assert!(std::fs::read_dir(dir.path()).unwrap().next().is_none(), "nothing written");
    }

    /// Python's own parser reads the script as exactly the expected statements, and `source`
    /// as exactly the lines given, whatever they hold (where a Python 3 is installed).
    #[test]
    fn hostile_metadata_stays_data_in_the_parsed_script() {
        if !python_here() {
            eprintln!("skipped: no python3");
            return;
        }
        let m = naoqi_motion(&wave(8, 0.2), &[]).unwrap();
        let header: Vec<String> = HOSTILE.iter().map(|s| s.to_string()).collect();
        let script = python_script(&m, &header);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.py");
        std::fs::write(&path, &script).unwrap();
        let (statements, source) = parse_script(&path);
        assert_eq!(statements, EXPECTED_STATEMENTS, "{script}");
        assert_eq!(source, header);
    }

    /// A reach that steps: the base's path rides on the angles' key times, in NAOqi's robot
    /// frame (x forward, y left), starts and ends at home, and the script drives it with
    /// `ALMotion.move` beside a non-blocking `angleInterpolation` (parsed by Python where present).
    #[test]
    fn a_stepping_base_is_exported_on_the_same_key_times() {
        let frames = wave(20, 0.2);
        // Forward (−z) and to the right (+x), then back.
        let base: Vec<glam::DVec3> = (0..20).map(|i| glam::DVec3::new(0.01, 0.0, -0.02) * (10.0 - (i as f64 - 10.0).abs())).collect();
        let m = naoqi_motion(&frames, &base).unwrap();
        let b = m.base.as_ref().expect("the base moves");
        assert_eq!(b.times.len(), m.time_lists[0].len() + 1);
        assert_eq!(&b.times[1..], &m.time_lists[0][..]);
        assert_eq!((b.x[0], b.y[0], *b.x.last().unwrap(), *b.y.last().unwrap()), (0.0, 0.0, 0.0, 0.0));
        assert!((b.x[11] - 0.2).abs() < 1e-9 && (b.y[11] + 0.1).abs() < 1e-9, "frame 10: forward 0.2, right 0.1: {} {}", b.x[11], b.y[11]);
        assert!(naoqi_motion(&frames, &[]).unwrap().base.is_none());
        let script = python_script(&m, &["made by a test".into()]);
        assert!(script.contains("motion.angleInterpolation(names, angleLists, timeLists, isAbsolute, _async=True)"));
        assert!(script.contains(&format!("baseX = {}", py_list(&b.x))));
        let json = serde_json::to_value(&m).unwrap();
        assert_eq!(json["base"]["times"].as_array().unwrap().len(), b.times.len());
        if python_here() {
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("m.py");
            std::fs::write(&path, &script).unwrap();
            let (statements, _) = parse_script(&path);
            let mut expected: Vec<&str> = EXPECTED_STATEMENTS[..6].to_vec();
            expected.extend(["Assign baseTimes", "Assign baseX", "Assign baseY", "FunctionDef drive", "FunctionDef main", "If"]);
            assert_eq!(statements, expected, "{script}");
        }
    }
}
