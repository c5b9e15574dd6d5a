//! A live session, recorded as a dataset sample: while it runs, a journal (one JSON line per
//! accepted frame, step and command, flushed as written, so a kill −9 loses at most the line
//! being written); when it ends, the `.joint` triplet the recordings have — C001 the user as
//! received (slot 1), C002 the robot as commanded (its nine joints by forward kinematics, slot
//! 0, one frame per C001 frame), C003 both from the side — and the behaviour as `generate`
//! writes it. A journal whose session was killed is finished by `behave live --finish DIR` (and
//! by the next `behave live --record DIR`). The folder then opens like any other dataset.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use glam::DVec3;

use super::session::Step;
use super::wire;
use crate::data::format::{Body, Frame, JOINTS, Joint, JointFile};
use crate::data::synthetic::Kinect;
use crate::data::{Camera, RESPONDER_SLOT, SampleId, USER_SLOT};
use crate::generate::Behaviour;
use crate::robot::PepperAngles;
use crate::robot::kinematics::PaperJoint;

/// Why a recording could not be written or finished (each names the file).
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: line {line}: {message}", path.display())]
    Journal { path: PathBuf, line: usize, message: String },
    #[error("{}: holds no frame with a user: nothing to write as a sample", path.display())]
    Empty { path: PathBuf },
}

/// The files of one recorded session in its folder.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionFiles {
    pub dir: PathBuf,
    pub id: SampleId,
}

impl SessionFiles {
    pub fn journal(&self) -> PathBuf {
        self.dir.join(format!("{}.journal.jsonl", self.id))
    }
    pub fn link_log(&self) -> PathBuf {
        self.dir.join(format!("{}.link.jsonl", self.id))
    }
    pub fn behaviour(&self) -> PathBuf {
        self.dir.join(format!("{}.behaviour.json", self.id))
    }
    pub fn view(&self, camera: Camera) -> PathBuf {
        self.dir.join(camera.file_name(self.id))
    }

    /// The first free id `P900A{scenario}S001…` in `dir` (no view and no journal of it there).
    pub fn next_free(dir: &Path, performer: u16, scenario: crate::data::scenario::ScenarioId) -> SessionFiles {
        (1..=999)
            .map(|setup| SessionFiles { dir: dir.to_path_buf(), id: SampleId { performer, scenario, setup } })
            .find(|s| !s.journal().exists() && !s.view(Camera::C001).exists())
            .unwrap_or(SessionFiles { dir: dir.to_path_buf(), id: SampleId { performer, scenario, setup: 999 } })
    }

    /// Journals in `dir` whose session never wrote its views (killed before it ended).
    pub fn unfinished(dir: &Path) -> Vec<SessionFiles> {
        let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
        let mut out: Vec<SessionFiles> = entries
            .flatten()
            .filter_map(|e| {
                let name = e.file_name().to_str()?.to_string();
                let id = name.strip_suffix(".journal.jsonl")?;
                let (_, id) = Camera::parse_file_name(&format!("C001{id}.joint"))?;
                Some(SessionFiles { dir: dir.to_path_buf(), id })
            })
            .filter(|s| !s.view(Camera::C001).exists())
            .collect();
        out.sort_by_key(|s| s.id);
        out
    }
}

/// An append-only JSON-lines file, each line flushed to the OS as it is written.
pub struct LineLog {
    path: PathBuf,
    file: std::fs::File,
}

impl LineLog {
    pub fn create(path: &Path) -> Result<LineLog, RecordError> {
        let io = |source| RecordError::Io { path: path.to_path_buf(), source };
        if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d).map_err(io)?;
        }
        let file = std::fs::OpenOptions::new().create(true).append(true).open(path).map_err(io)?;
        Ok(LineLog { path: path.to_path_buf(), file })
    }

    /// Writes one line in one `write` call (a kill leaves whole lines and at most one torn one).
    pub fn line(&mut self, json: &str) -> Result<(), RecordError> {
        let mut buf = Vec::with_capacity(json.len() + 1);
        buf.extend_from_slice(json.as_bytes());
        buf.push(b'\n');
        self.file.write_all(&buf).map_err(|source| RecordError::Io { path: self.path.clone(), source })
    }
}

/// The journal of a running session.
pub struct Recorder {
    pub files: SessionFiles,
    journal: LineLog,
}

impl Recorder {
    pub fn create(files: SessionFiles) -> Result<Recorder, RecordError> {
        let journal = LineLog::create(&files.journal())?;
        Ok(Recorder { files, journal })
    }

    pub fn frame(&mut self, wall_s: f64, frame: &wire::LiveFrame) -> Result<(), RecordError> {
        let line = wire::write_line(frame.t, &frame.frame);
        self.journal.line(&format!("{{\"wall\":{wall_s:.4},\"frame\":{line}}}"))
    }

    pub fn step(&mut self, wall_s: f64, s: &Step) -> Result<(), RecordError> {
        let v = serde_json::json!({
            "wall": (wall_s * 1e4).round() / 1e4,
            "step": {
                "episode": s.episode, "index": s.index, "t": s.t, "user_tracked": s.user_tracked,
                "generated": s.generated.0, "commanded": s.commanded.0,
                "reach_weight": s.reach_weight, "base": [s.base.x, s.base.z],
            }
        });
        self.journal.line(&v.to_string())
    }

    /// A command that is no step of the generator (the way back to rest).
    pub fn command(&mut self, wall_s: f64, a: &PepperAngles) -> Result<(), RecordError> {
        self.journal.line(&serde_json::json!({ "wall": (wall_s * 1e4).round() / 1e4, "command": a.0 }).to_string())
    }

    /// The robot's own angles read back (`wall_s`: when they were read).
    pub fn sensed(&mut self, wall_s: f64, a: &PepperAngles) -> Result<(), RecordError> {
        self.journal.line(&serde_json::json!({ "wall": (wall_s * 1e4).round() / 1e4, "sensed": a.0 }).to_string())
    }

    /// Writes the views and the behaviour; the journal stays beside them.
    pub fn finish(self) -> Result<Finished, RecordError> {
        drop(self.journal);
        finish(&self.files)
    }
}

/// What a finished session holds.
#[derive(Clone, Debug, PartialEq)]
pub struct Finished {
    pub files: SessionFiles,
    pub frames: usize,
    pub steps: usize,
    pub episodes: usize,
    /// A torn last line (the session was killed while writing it) was left out.
    pub torn_line: bool,
}

/// One journal line.
enum Entry {
    Frame(wire::LiveFrame),
    Step { wall: f64, episode: usize, generated: PepperAngles, commanded: PepperAngles, base: DVec3 },
    Command(f64, PepperAngles),
    Sensed(f64, PepperAngles),
}

fn angles(v: &serde_json::Value) -> Option<PepperAngles> {
    let a = v.as_array()?;
    let mut out = [0.0; crate::robot::ANGLES];
    if a.len() != out.len() {
        return None;
    }
    for (o, x) in out.iter_mut().zip(a) {
        *o = x.as_f64()?;
    }
    Some(PepperAngles(out))
}

fn read_journal(path: &Path) -> Result<(Vec<Entry>, bool), RecordError> {
    let io = |source| RecordError::Io { path: path.to_path_buf(), source };
    let file = std::fs::File::open(path).map_err(io)?;
    let lines: Vec<Vec<u8>> = std::io::BufReader::new(file).split(b'\n').collect::<Result<_, _>>().map_err(io)?;
    let mut out = Vec::new();
    let mut torn = false;
    let n = lines.len();
    for (i, line) in lines.iter().enumerate() {
        if line.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        let bad = |message: String| RecordError::Journal { path: path.to_path_buf(), line: i + 1, message };
        let v: serde_json::Value = match serde_json::from_slice(line) {
            Ok(v) => v,
            // The last line may be torn by a kill: left out. Anywhere else it is damage.
            Err(_) if i + 1 == n => {
                torn = true;
                continue;
            }
            Err(e) => return Err(bad(e.to_string())),
        };
        let wall = v["wall"].as_f64().unwrap_or(0.0);
        if let Some(f) = v.get("frame") {
            let frame = wire::parse_line(f.to_string().as_bytes()).map_err(|e| bad(e.to_string()))?;
            out.push(Entry::Frame(frame));
        } else if let Some(s) = v.get("step") {
            let (Some(generated), Some(commanded)) = (angles(&s["generated"]), angles(&s["commanded"])) else {
                return Err(bad("a step without its ten angles".into()));
            };
            let base = s["base"].as_array().map(|b| DVec3::new(b[0].as_f64().unwrap_or(0.0), 0.0, b[1].as_f64().unwrap_or(0.0)));
            let episode = s["episode"].as_u64().unwrap_or(0) as usize;
            out.push(Entry::Step { wall, episode, generated, commanded, base: base.unwrap_or_default() });
        } else if let Some(c) = v.get("command") {
            out.push(Entry::Command(wall, angles(c).ok_or_else(|| bad("a command without its ten angles".into()))?));
        } else if let Some(c) = v.get("sensed") {
            out.push(Entry::Sensed(wall, angles(c).ok_or_else(|| bad("sensed angles without all ten".into()))?));
        } else {
            return Err(bad("neither a frame, a step, a command nor sensed angles".into()));
        }
    }
    Ok((out, torn))
}

/// Height of Pepper's torso origin (its hip pitch joint) above the floor, for the views.
const TORSO_HEIGHT_M: f64 = 0.82;

/// The robot's nine joints (FK of `a`, the base at `base`) in the recordings' world (the
/// responder at the origin facing +z, y up from the floor).
fn robot_world(a: &PepperAngles, base: DVec3) -> [DVec3; 9] {
    let ub = a.forward_kinematics();
    // The robot's frame faces −z: half a turn about y puts it facing the user at +z.
    std::array::from_fn(|i| {
        let p = ub.0[i] + base;
        DVec3::new(-p.x, p.y + TORSO_HEIGHT_M, -p.z)
    })
}

fn body_of(points: &[(PaperJoint, DVec3)], cam: &Kinect) -> Box<Body> {
    let mut joints = [Joint::default(); JOINTS];
    for (j, p) in points {
        joints[j.kinect().index()] = cam.joint(*p);
    }
    Box::new(Body { body_type: Some("body".into()), joints })
}

/// Rebuilds the views and the behaviour of a session from its journal.
pub fn finish(files: &SessionFiles) -> Result<Finished, RecordError> {
    let journal = files.journal();
    let (entries, torn_line) = read_journal(&journal)?;
    // The cameras: C001 is the robot's own (at it, looking at the user), C002 films the robot
    // from where the user stands, C003 from the side.
    let c001_cam = Kinect::looking(DVec3::new(0.0, 1.0, 0.0), DVec3::new(0.0, 1.0, 1.0));
    let c002_cam = Kinect::looking(DVec3::new(0.3, 1.0, 2.2), DVec3::new(0.0, 0.9, 0.0));
    let c003_cam = Kinect::looking(DVec3::new(2.6, 1.05, 1.1), DVec3::new(0.0, 0.9, 1.1));
    let (mut c001, mut c002, mut c003) = (JointFile::default(), JointFile::default(), JointFile::default());
    let mut robot = PepperAngles::REST;
    let mut base = DVec3::ZERO;
    let mut episodes: Vec<(Vec<PepperAngles>, Vec<PepperAngles>)> = Vec::new();
    let mut steps = 0;
    let mut any_user = false;
    // What the robot was told and what it did, on the session's clock.
    let (mut told, mut sensed): (Vec<serde_json::Value>, Vec<serde_json::Value>) = (Vec::new(), Vec::new());
    for e in &entries {
        match e {
            Entry::Frame(f) => {
                let mut user = Frame::default();
                user.bodies[USER_SLOT] = f.frame.bodies[USER_SLOT].clone();
                any_user |= user.bodies[USER_SLOT].is_some();
                // C001 as received: every body the sender sent.
                c001.frames.push(f.frame.clone());
                let joints = robot_world(&robot, base);
                let points: Vec<(PaperJoint, DVec3)> = PaperJoint::ALL.iter().map(|&j| (j, joints[j as usize])).collect();
                let mut robot_frame = Frame::default();
                robot_frame.bodies[RESPONDER_SLOT] = Some(body_of(&points, &c002_cam));
                c002.frames.push(robot_frame);
                let mut side = Frame::default();
                side.bodies[RESPONDER_SLOT] = Some(body_of(&points, &c003_cam));
                if let Some(b) = &f.frame.bodies[USER_SLOT] {
                    let mut joints = [Joint::default(); JOINTS];
                    for (k, j) in b.joints.iter().enumerate() {
                        if j.is_tracked() {
                            joints[k] = c003_cam.joint(c001_cam.to_world(j.position()));
                        }
                    }
                    side.bodies[USER_SLOT] = Some(Box::new(Body { body_type: b.body_type.clone(), joints }));
                }
                c003.frames.push(side);
            }
            Entry::Step { wall, episode, generated, commanded, base: b } => {
                told.push(serde_json::json!({ "wall": wall, "angles": commanded.0 }));
                if *episode >= episodes.len() {
                    // The episode starts where the robot is.
                    episodes.resize_with(episode + 1, || (vec![robot], vec![robot]));
                }
                episodes[*episode].0.push(*generated);
                episodes[*episode].1.push(*commanded);
                robot = *commanded;
                base = *b;
                steps += 1;
            }
            Entry::Command(wall, a) => {
                told.push(serde_json::json!({ "wall": wall, "angles": a.0 }));
                robot = *a;
            }
            Entry::Sensed(wall, a) => sensed.push(serde_json::json!({ "wall": wall, "angles": a.0 })),
        }
    }
    if !any_user {
        return Err(RecordError::Empty { path: journal });
    }
    for (camera, file) in [(Camera::C001, &c001), (Camera::C002, &c002), (Camera::C003, &c003)] {
        let path = files.view(camera);
        file.write(&path).map_err(|source| RecordError::Io { path, source })?;
    }
    let doc = serde_json::json!({
        "sample": files.id.to_string(),
        "layout": crate::generate::layout_json(),
        "note": "per episode: `generated` is the generator's output as `behave generate` records it (the first frame is where the robot was), `commanded` what the robot was told (reach, velocity limits)",
        "episodes": episodes.iter().map(|(g, c)| serde_json::json!({
            "generated": Behaviour::from_raw_angles(g.iter().copied()).frames_json(),
            "commanded": Behaviour::from_raw_angles(c.iter().copied()).frames_json(),
        })).collect::<Vec<_>>(),
        "robot": {
            "note": "every command the robot was told (steps and the way back to rest) and its own angles as read back (getAngles with sensors, every 50 ms), each at `wall` seconds since the session started; `sensed` is empty without a robot",
            "commanded": told,
            "sensed": sensed,
        },
    });
    let path = files.behaviour();
    crate::fsutil::write_atomically(&path, |w| {
        serde_json::to_writer(&mut *w, &doc).map_err(std::io::Error::other)?;
        writeln!(w)
    })
    .map_err(|source| RecordError::Io { path, source })?;
    Ok(Finished { files: files.clone(), frames: c001.frames.len(), steps, episodes: episodes.len(), torn_line })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::extraction::Features;
    use crate::data::scenario::ScenarioId;

    #[test]
    fn the_robot_view_gives_back_the_commanded_angles() {
        let dir = tempfile::tempdir().unwrap();
        let files = SessionFiles::next_free(dir.path(), 900, ScenarioId(0));
        assert_eq!(files.id.to_string(), "P900A000S001");
        let data = crate::data::Dataset::synthetic(&crate::data::synthetic::SynthConfig::new(5, 1, vec![ScenarioId(6)])).unwrap();
        let raw = data.raw_sample(0).unwrap().unwrap();
        let truth = &data.samples[0].features;
        let mut rec = Recorder::create(files.clone()).unwrap();
        let n = raw.c001.frames.len().min(120);
        for i in 0..n {
            let f = wire::LiveFrame { t: i as f64 / 30.0, frame: raw.c001.frames[i].clone() };
            rec.frame(i as f64 / 30.0, &f).unwrap();
            if i % 3 == 0 {
                let a = truth.robot[i / 3].clamped();
                let step = Step {
                    episode: 0,
                    index: i / 3,
                    t: f.t,
                    user_tracked: true,
                    generated: a,
                    commanded: a,
                    reach_weight: 0.0,
                    base: DVec3::ZERO,
                };
                rec.step(0.0, &step).unwrap();
            }
        }
        let done = rec.finish().unwrap();
        assert_eq!(done.frames, n);
        // A torn line at the end (a kill mid-write) is left out, and the rest is kept.
        std::fs::OpenOptions::new().append(true).open(files.journal()).unwrap().write_all(b"{\"wall\":1,\"fra").unwrap();
        assert!(finish(&files).unwrap().torn_line);
        let loaded = crate::data::Dataset::load_dir(dir.path()).unwrap();
        assert_eq!(loaded.samples.len(), 1);
        let f: &Features = &loaded.samples[0].features;
        assert_eq!(f.user, truth.user[..f.len()].to_vec(), "C001 is the user as received");
        // Frame 3k of C002 shows the command of step k − 1 (the pose for step k).
        for k in 1..f.len() {
            let want = truth.robot[k - 1].clamped();
            for (a, b) in f.robot[k].0.iter().zip(want.0) {
                assert!((a - b).abs() < 1e-3, "frame {k}: {a} vs {b}");
            }
        }
    }
}
