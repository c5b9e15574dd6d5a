//! Synthetic human–human interactions in the AIR-Act2Act format (SPEC §1.2): the seven
//! scenarios of the paper, performed by people of varied proportions and styles, filmed by
//! three Kinect-like cameras with their noise, dropouts and field of view.
//!
//! The real dataset cannot ship, so this is the project's default data. Everything is
//! deterministic from a seed: a sample depends only on (seed, sample ID), a performer's body and
//! style only on (seed, performer), so samples can be generated one at a time and streamed.

pub mod human;
pub mod scenes;

use std::path::Path;

use glam::{DMat3, DVec3};

use self::human::{HumanPose, Proportions};
use self::scenes::{Actor, HandshakeTarget, Scene, Style};
use crate::data::extraction::SOURCE_HZ;
use crate::data::format::{Body, Frame, JOINTS, Joint, JointFile, KinectJoint};
use crate::data::scenario::PAPER_SCENARIOS;
use crate::data::{Camera, RESPONDER_SLOT, Sample, SampleId, ScenarioId, USER_SLOT};
use crate::rng::Rng;

/// AIR-Act2Act has 50 performer pairs; sample k of a scenario is performer k mod 50 + 1,
/// setup k div 50 + 1.
pub const PERFORMERS: usize = 50;

/// What to generate.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthConfig {
    pub seed: u64,
    pub per_scenario: usize,
    pub scenarios: Vec<ScenarioId>,
    /// The first performer's number: sets with different ones have no performer in common (a
    /// performer's body and style come from the seed and the number).
    pub first_performer: u16,
}

/// The sets the binary rebuilds, by the name a data option takes (`--data embedded:benchmark`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NamedSet {
    /// `embedded`: the training set (60 per scenario, seed 1), the default wherever a dataset
    /// is read except `behave eval`.
    Embedded,
    /// `embedded:paper`: its first 20 performers, the 20-per-scenario set of earlier versions,
    /// whose test split is the paper-sized one of 14 samples (2 a scenario).
    Paper,
    /// `embedded:benchmark`: held out from everything (its own seed and performers P101–P130),
    /// 30 per scenario, evaluated whole; `behave eval`'s default.
    Benchmark,
}

impl NamedSet {
    pub const ALL: [NamedSet; 3] = [NamedSet::Embedded, NamedSet::Paper, NamedSet::Benchmark];

    pub fn name(self) -> &'static str {
        match self {
            NamedSet::Embedded => "embedded",
            NamedSet::Paper => "embedded:paper",
            NamedSet::Benchmark => "embedded:benchmark",
        }
    }

    /// What the set is for, in a few words (the window says it beside the name).
    pub fn role(self) -> &'static str {
        match self {
            NamedSet::Embedded => "the training set the bundled model was fitted on",
            NamedSet::Paper => "the first 20 performers of the training set",
            NamedSet::Benchmark => "held out: nothing was trained or selected on it (what behave eval scores)",
        }
    }

    /// The set a data option names, if it names one (`embedded`, `embedded:paper`,
    /// `embedded:benchmark`); anything else is a folder.
    pub fn parse(text: &str) -> Option<NamedSet> {
        NamedSet::ALL.into_iter().find(|n| n.name() == text)
    }

    pub fn config(self) -> SynthConfig {
        let paper = PAPER_SCENARIOS.to_vec();
        match self {
            NamedSet::Embedded => SynthConfig { seed: 1, per_scenario: 60, scenarios: paper, first_performer: 1 },
            NamedSet::Paper => SynthConfig { seed: 1, per_scenario: 20, scenarios: paper, first_performer: 1 },
            NamedSet::Benchmark => SynthConfig { seed: 2027, per_scenario: 30, scenarios: paper, first_performer: 101 },
        }
    }

    /// Which named set `config` is, if any.
    pub fn of(config: &SynthConfig) -> Option<NamedSet> {
        NamedSet::ALL.into_iter().find(|n| n.config() == *config)
    }
}

impl SynthConfig {
    /// The embedded default dataset ([`NamedSet::Embedded`]).
    pub fn embedded() -> SynthConfig {
        NamedSet::Embedded.config()
    }

    /// `per_scenario` samples of each of `scenarios`, from performer 1.
    pub fn new(seed: u64, per_scenario: usize, scenarios: Vec<ScenarioId>) -> SynthConfig {
        SynthConfig { seed, per_scenario, scenarios, first_performer: 1 }
    }

    pub fn ids(&self) -> Vec<SampleId> {
        let mut ids = Vec::with_capacity(self.per_scenario * self.scenarios.len());
        for &scenario in &self.scenarios {
            for k in 0..self.per_scenario {
                let performer = (k % PERFORMERS) as u16 + self.first_performer.max(1);
                ids.push(SampleId { performer, scenario, setup: (k / PERFORMERS + 1) as u16 });
            }
        }
        ids.sort();
        ids.dedup();
        ids
    }

    /// A description that is also the set's identity (checkpoints record it, and
    /// [`SynthConfig::from_description`] reads it back).
    pub fn describe(&self) -> String {
        let performers = if self.first_performer <= 1 { String::new() } else { format!(", performers from P{:03}", self.first_performer) };
        let name = match NamedSet::of(self) {
            Some(NamedSet::Benchmark) => "embedded benchmark",
            _ => "embedded synthetic set",
        };
        format!("{name} (seed {}{performers}, {} per scenario, {} scenarios)", self.seed, self.per_scenario, self.scenarios.len())
    }

    /// The named set whose description this is (what a checkpoint's header records).
    pub fn from_description(text: &str) -> Option<SynthConfig> {
        NamedSet::ALL.into_iter().map(NamedSet::config).find(|c| c.describe() == text)
    }
}

/// A scenario the generator has no script for.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("scenario {0} cannot be synthesised (known: A001, A002, A005, A006, A008, A010, A011)")]
pub struct UnsupportedScenario(pub ScenarioId);

/// The two people of a performer pair, stable across scenarios and setups.
pub fn cast(seed: u64, performer: u16) -> (Actor, Actor) {
    let mut rng = Rng::derive(seed, &[0xB0D1, performer as u64]);
    let actor = |rng: &mut Rng| {
        let height = rng.uniform(1.5, 1.9);
        Actor { body: Proportions::from_height(height, rng), style: Style::draw(rng) }
    };
    let initiator = actor(&mut rng);
    let responder = actor(&mut rng);
    (initiator, responder)
}

/// The scripted scene of one sample.
pub fn scene(seed: u64, id: SampleId) -> Result<Scene, UnsupportedScenario> {
    let (init, resp) = cast(seed, id.performer);
    let mut rng = sample_rng(seed, id);
    let (init, resp) = (vary(init, &mut rng), vary(resp, &mut rng));
    scenes::build(id.scenario, init, resp, &mut rng).ok_or(UnsupportedScenario(id.scenario))
}

fn sample_rng(seed: u64, id: SampleId) -> Rng {
    Rng::derive(seed, &[id.scenario.0 as u64, id.performer as u64, id.setup as u64])
}

/// A person is not the same twice: small per-sample changes of style.
fn vary(mut a: Actor, rng: &mut Rng) -> Actor {
    a.style.tempo *= rng.uniform(0.93, 1.07);
    a.style.amplitude *= rng.uniform(0.93, 1.07);
    a.style.delay_s = (a.style.delay_s + rng.uniform(-0.1, 0.1)).clamp(0.3, 1.0);
    a
}

/// One synthetic sample: the scene filmed by the three cameras.
pub fn generate(seed: u64, id: SampleId) -> Result<Sample, UnsupportedScenario> {
    let scene = scene(seed, id)?;
    let mut rng = sample_rng(seed, id);
    // Skip the draws the scene made: the filming uses its own stream.
    let mut film = Rng::derive(rng.next_u64(), &[0xF11A]);
    Ok(film_scene(&scene, id, &mut film).0)
}

/// A sample of the handshake scenario with the initiator's hand going to `target` — the
/// parametric "lift arm to shake hands" user, for demonstrations and sweeps.
pub fn handshake_sample(seed: u64, id: SampleId, target: HandshakeTarget) -> Sample {
    handshake_sample_filmed(seed, id, target).0
}

/// [`handshake_sample`] and where its front camera (C001) stood: the sample's user can then be
/// placed exactly where it was relative to the responder, as the responder's own sensor would
/// see it (C001 stands beside the responder, so its view is shifted and turned).
pub fn handshake_sample_filmed(seed: u64, id: SampleId, target: HandshakeTarget) -> (Sample, FrontCamera) {
    let (init, resp) = cast(seed, id.performer);
    let mut rng = sample_rng(seed, id);
    let duration = rng.normal_clamped(5.0, 0.6, 2.0);
    let scene = scenes::handshake(init, resp, duration, target, &mut rng);
    let mut film = Rng::derive(rng.next_u64(), &[0xF11A]);
    let (sample, cams) = film_scene(&scene, id, &mut film);
    (sample, FrontCamera(cams[0]))
}

/// The pose of a sample's C001 camera in the synthetic world (the responder stands at the
/// origin facing +z, y up from the floor).
#[derive(Clone, Copy, Debug)]
pub struct FrontCamera(Kinect);

impl FrontCamera {
    /// A point C001 measured (its camera space) in the world.
    pub fn to_world(&self, camera: DVec3) -> DVec3 {
        self.0.to_world(camera)
    }
}

/// A Kinect v2 camera: position and axes in the world (rows: x = the sensor's left, y = up,
/// z = away from the sensor).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Kinect {
    position: DVec3,
    rotation: DMat3,
}

/// Kinect v2 depth intrinsics (512 × 424) and colour intrinsics (1920 × 1080), approximately.
const DEPTH: (f64, f64, f64) = (365.5, 256.0, 212.0);
const COLOR: (f64, f64, f64) = (1081.4, 960.0, 540.0);

impl Kinect {
    /// A camera at `position` looking at `target` (the world's y up).
    pub(crate) fn looking(position: DVec3, target: DVec3) -> Kinect {
        let f = (target - position).normalize();
        let x = DVec3::Y.cross(f).normalize();
        let y = f.cross(x);
        Kinect { position, rotation: DMat3::from_cols(x, y, f).transpose() }
    }

    fn to_camera(self, p: DVec3) -> DVec3 {
        self.rotation * (p - self.position)
    }

    /// A point of this camera's space in the world.
    pub(crate) fn to_world(self, camera: DVec3) -> DVec3 {
        self.rotation.transpose() * camera + self.position
    }

    /// Whether a body whose torso is at `p` (world) is tracked: inside the 70° × 60° field of
    /// view and the 0.5–4.5 m range.
    fn sees(&self, p: DVec3) -> bool {
        let c = self.to_camera(p);
        (0.5..=4.5).contains(&c.z) && c.x.abs() < c.z * 0.66 && c.y.abs() < c.z * 0.55
    }

    /// What the camera records of a world point (camera space and both images' pixels).
    pub(crate) fn joint(&self, p: DVec3) -> Joint {
        let c = self.to_camera(p);
        let z = c.z.max(0.05);
        // Kinect images are mirrored: the sensor's left (+x) is the image's right.
        let px = |(f, cx, cy): (f64, f64, f64)| ((cx + f * c.x / z) as f32, (cy - f * c.y / z) as f32);
        let (dx, dy) = px(DEPTH);
        let (cx, cy) = px(COLOR);
        Joint { x: c.x as f32, y: c.y as f32, z: c.z as f32, depth_x: dx, depth_y: dy, color_x: cx, color_y: cy }
    }
}

/// The three cameras of a sample, placed as in AIR-Act2Act (SPEC §1.1) with per-sample jitter:
/// C001 beside the responder filming the initiator, C002 beside the initiator filming the
/// responder, C003 from the side.
fn cameras(rng: &mut Rng, initiator: DVec3) -> [Kinect; 3] {
    let side = if rng.chance(0.5) { 1.0 } else { -1.0 };
    let height = |rng: &mut Rng| rng.uniform(0.8, 1.1);
    let gap = initiator.z.clamp(0.8, 3.0);
    let c001 = Kinect::looking(
        DVec3::new(side * rng.uniform(0.25, 0.45), height(rng), -rng.uniform(0.1, 0.3)),
        DVec3::new(initiator.x + rng.uniform(-0.15, 0.15), rng.uniform(0.8, 1.0), gap + 0.3),
    );
    let c002 = Kinect::looking(
        DVec3::new(initiator.x - side * rng.uniform(0.35, 0.55), height(rng), gap + rng.uniform(0.15, 0.35)),
        DVec3::new(rng.uniform(-0.1, 0.1), rng.uniform(0.8, 1.0), 0.0),
    );
    let c003 = Kinect::looking(DVec3::new(side * rng.uniform(2.2, 3.0), height(rng) + 0.15, gap * 0.5), DVec3::new(0.0, 0.9, gap * 0.5));
    [c001, c002, c003]
}

/// Depth noise of a Kinect: temporally correlated (AR(1)), larger along the viewing axis and at
/// the extremities, a few millimetres.
struct Noise {
    sigma_m: f64,
    state: Vec<DVec3>,
}

impl Noise {
    fn new(rng: &mut Rng) -> Noise {
        Noise { sigma_m: rng.uniform(0.005, 0.01), state: vec![DVec3::ZERO; JOINTS] }
    }

    fn step(&mut self, rng: &mut Rng) {
        const RHO: f64 = 0.6;
        let k = (1.0 - RHO * RHO).sqrt();
        for (j, s) in self.state.iter_mut().enumerate() {
            let extremity = if is_extremity(j) { 1.5 } else { 1.0 };
            let sd = self.sigma_m * extremity;
            let e = DVec3::new(rng.normal(), rng.normal(), 1.5 * rng.normal()) * sd;
            *s = *s * RHO + e * k;
        }
    }
}

fn is_extremity(j: usize) -> bool {
    use KinectJoint::*;
    [HandLeft, HandRight, HandTipLeft, HandTipRight, ThumbLeft, ThumbRight, FootLeft, FootRight, AnkleLeft, AnkleRight]
        .iter()
        .any(|k| k.index() == j)
}

/// Body dropouts: a tracked body sometimes vanishes for a few frames.
struct Dropout {
    left: usize,
}

impl Dropout {
    fn lost(&mut self, rng: &mut Rng) -> bool {
        if self.left > 0 {
            self.left -= 1;
            return true;
        }
        if rng.chance(0.003) {
            self.left = rng.below(4);
            return true;
        }
        false
    }
}

/// One person as one camera sees it in one frame.
fn observe(cam: &Kinect, joints: &[DVec3; JOINTS], noise: &Noise, rng: &mut Rng) -> Box<Body> {
    let mut out = [Joint::default(); JOINTS];
    for (j, p) in joints.iter().enumerate() {
        // Noise is in camera space: rotate it out of the camera into the world.
        let noisy = *p + cam.rotation.transpose() * noise.state[j];
        let untracked = if is_extremity(j) { rng.chance(0.004) } else { rng.chance(0.0003) };
        out[j] = if untracked { Joint::default() } else { cam.joint(noisy) };
    }
    Box::new(Body { body_type: Some("body".into()), joints: out })
}

fn film_scene(scene: &Scene, id: SampleId, rng: &mut Rng) -> (Sample, [Kinect; 3]) {
    let frames = (scene.duration_s * SOURCE_HZ as f64).round().max(2.0) as usize;
    let (init_mid, _) = (scene.poses)(scene.duration_s * 0.5);
    let cams = cameras(rng, init_mid.root);
    let mut files = [JointFile::default(), JointFile::default(), JointFile::default()];
    // Per camera and person: (noise, dropout).
    let mut noise: Vec<Noise> = (0..6).map(|_| Noise::new(rng)).collect();
    let mut drops: Vec<Dropout> = (0..6).map(|_| Dropout { left: 0 }).collect();
    for f in 0..frames {
        let t = f as f64 / SOURCE_HZ as f64;
        let (initiator, responder) = (scene.poses)(t);
        let people: [(usize, &HumanPose, &Proportions); 2] =
            [(RESPONDER_SLOT, &responder, &scene.responder.body), (USER_SLOT, &initiator, &scene.initiator.body)];
        for (c, cam) in cams.iter().enumerate() {
            let mut frame = Frame::default();
            for (p, (slot, pose, body)) in people.iter().enumerate() {
                let k = c * 2 + p;
                noise[k].step(rng);
                let lost = drops[k].lost(rng);
                if lost || !cam.sees(pose.root) {
                    continue;
                }
                frame.bodies[*slot] = Some(observe(cam, &pose.joints(body), &noise[k], rng));
            }
            files[c].frames.push(frame);
        }
    }
    let [c001, c002, c003] = files;
    let sample = Sample { id, c001, c002, c003: Some(c003), sources: Camera::ALL.map(|c| format!("embedded:{}", c.file_name(id))) };
    (sample, cams)
}

/// Generates every sample of `config`, in order, handing each to `sink` as soon as it exists
/// (so the paper-sized set never sits in memory at once).
pub fn for_each_sample<E>(config: &SynthConfig, mut sink: impl FnMut(Sample) -> Result<(), E>) -> Result<(), E>
where
    E: From<UnsupportedScenario>,
{
    for id in config.ids() {
        sink(generate(config.seed, id)?)?;
    }
    Ok(())
}

/// Writes one sample's three views into `dir` (atomically, file by file).
pub fn write_sample(sample: &Sample, dir: &Path) -> std::io::Result<()> {
    for cam in Camera::ALL {
        if let Some(view) = sample.view(cam) {
            view.write(&dir.join(cam.file_name(sample.id)))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_sets_parse_describe_and_read_back_and_the_benchmark_shares_no_performer() {
        for set in NamedSet::ALL {
            assert_eq!(NamedSet::parse(set.name()), Some(set));
            let c = set.config();
            assert_eq!(NamedSet::of(&c), Some(set));
            assert_eq!(SynthConfig::from_description(&c.describe()), Some(c.clone()), "{}", c.describe());
            assert_eq!(c.ids().len(), c.per_scenario * 7);
        }
        for other in ["embedded:", "Embedded", "embedded:bench", "./embedded", ""] {
            assert_eq!(NamedSet::parse(other), None, "{other:?}");
        }
        // The description of the set earlier checkpoints were trained on is unchanged.
        assert_eq!(NamedSet::Paper.config().describe(), "embedded synthetic set (seed 1, 20 per scenario, 7 scenarios)");
        // The paper set is the embedded set's first 20 performers; the benchmark shares none.
        let embedded = NamedSet::Embedded.config().ids();
        let paper = NamedSet::Paper.config().ids();
        assert!(paper.iter().all(|id| embedded.contains(id)));
        let training: std::collections::BTreeSet<u16> = embedded.iter().map(|id| id.performer).collect();
        let benchmark = NamedSet::Benchmark.config();
        assert_ne!(benchmark.seed, NamedSet::Embedded.config().seed);
        assert!(benchmark.ids().iter().all(|id| !training.contains(&id.performer) && id.performer >= 101));
        // A sample depends on the seed and its name only: the same in both sets.
        let id = paper[3];
        assert_eq!(generate(1, id).unwrap(), generate(NamedSet::Embedded.config().seed, id).unwrap());
    }

    #[test]
    fn same_seed_same_sample_other_seed_other_sample() {
        let id = SampleId { performer: 3, scenario: ScenarioId(5), setup: 1 };
        let a = generate(1, id).unwrap();
        let b = generate(1, id).unwrap();
        assert_eq!(a, b);
        assert_ne!(generate(2, id).unwrap().c002, a.c002);
    }

    #[test]
    fn performers_keep_their_bodies_across_scenarios() {
        let (i1, r1) = cast(1, 4);
        let (i2, _) = cast(1, 5);
        assert_eq!(cast(1, 4).0.body, i1.body);
        assert_ne!(i1.body, i2.body);
        assert!((1.5..=1.9).contains(&i1.body.height) && (1.5..=1.9).contains(&r1.body.height));
    }

    #[test]
    fn unknown_scenarios_are_refused() {
        let id = SampleId { performer: 1, scenario: ScenarioId(42), setup: 1 };
        assert_eq!(generate(1, id).unwrap_err(), UnsupportedScenario(ScenarioId(42)));
    }

    #[test]
    fn slots_follow_the_dataset_conventions() {
        let id = SampleId { performer: 2, scenario: ScenarioId(2), setup: 1 };
        let s = generate(1, id).unwrap();
        let tracked = |f: &JointFile, slot: usize| f.frames.iter().filter(|fr| fr.body(slot).is_some()).count();
        let n = s.c001.frames.len();
        assert!(tracked(&s.c001, USER_SLOT) > n * 9 / 10, "C001 films the user in slot 1");
        assert!(tracked(&s.c002, RESPONDER_SLOT) > n * 9 / 10, "C002 films the responder in slot 0");
        let c003 = s.c003.as_ref().unwrap();
        assert!(tracked(c003, 0) > n * 9 / 10 && tracked(c003, 1) > n * 9 / 10, "C003 sees both");
    }
}
