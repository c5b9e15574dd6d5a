//! What the viewport shows, as primitives: the user's Kinect skeleton where it stands in front
//! of the robot, the ground-truth and generated Pepper poses (stick figure with the paper's link
//! lengths, and/or a stylised Pepper body with its proportions), the floor grid, and the
//! filmstrip of Fig. 5. Pure geometry; [`super::Renderer`] draws it.

use glam::{DVec3, Vec3};

use std::path::PathBuf;

use crate::data::dataset::DataError;
use crate::data::extraction::DOWNSAMPLE;
use crate::data::format::{JOINTS, JointFile, KinectJoint};
use crate::data::{Dataset, USER_SLOT};
use crate::robot::PepperAngles;
use crate::robot::kinematics::{Links, PaperJoint, UpperBody};

/// Height of the robot's torso (the hip pitch joint) above the floor, metres: the frames of
/// the scene put that torso at the origin (x right, y up, z back; the robot faces −z).
pub const FLOOR_Y: f32 = -0.62;

/// One drawn primitive: a frustum from `a` (radius `ra`) to `b` (radius `rb`), or an
/// ellipsoid at `a` with radii `b`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prim {
    pub a: Vec3,
    pub ra: f32,
    pub b: Vec3,
    pub rb: f32,
    /// Linear RGBA; alpha < 1 is drawn in the translucent pass.
    pub color: [f32; 4],
}

/// Everything to draw in one frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scene {
    pub frustums: Vec<Prim>,
    pub ellipsoids: Vec<Prim>,
}

impl Scene {
    pub fn bone(&mut self, a: Vec3, b: Vec3, r: f32, color: [f32; 4]) {
        self.frustums.push(Prim { a, ra: r, b, rb: r, color });
    }

    pub fn frustum(&mut self, a: Vec3, ra: f32, b: Vec3, rb: f32, color: [f32; 4]) {
        self.frustums.push(Prim { a, ra, b, rb, color });
    }

    pub fn ball(&mut self, centre: Vec3, r: f32, color: [f32; 4]) {
        self.ellipsoids.push(Prim { a: centre, ra: 0.0, b: Vec3::splat(r), rb: 0.0, color });
    }

    pub fn ellipsoid(&mut self, centre: Vec3, radii: Vec3, color: [f32; 4]) {
        self.ellipsoids.push(Prim { a: centre, ra: 0.0, b: radii, rb: 0.0, color });
    }

    pub fn len(&self) -> usize {
        self.frustums.len() + self.ellipsoids.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The bounding box of everything but the floor (min, max), if anything is drawn.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let on_floor = |p: &&Prim| p.a.y <= FLOOR_Y + 1e-3 && p.b.y <= FLOOR_Y + 1e-3;
        let points = self.frustums.iter().filter(|p| !on_floor(p)).flat_map(|p| [p.a, p.b]).chain(self.ellipsoids.iter().map(|p| p.a));
        points.fold(None, |acc, p| match acc {
            None => Some((p, p)),
            Some((lo, hi)) => Some((lo.min(p), hi.max(p))),
        })
    }
}

/// The figures' colours (linear RGB), distinct in colour and in lightness.
pub mod colors {
    pub const USER: [f32; 4] = [0.18, 0.42, 0.92, 1.0];
    pub const GENERATED: [f32; 4] = [0.96, 0.45, 0.08, 1.0];
    pub const GENERATED_KEY: [f32; 4] = [1.0, 0.16, 0.05, 1.0];
    /// The other draws of a generator that samples: the generated orange, dimmed toward the
    /// background, drawn as thin sticks behind the one solid draw.
    pub const GENERATED_DRAW: [f32; 4] = [0.52, 0.3, 0.14, 1.0];
    /// Teal: apart from the user's blue, the generated orange and Pepper's white at a glance.
    pub const GROUND_TRUTH: [f32; 4] = [0.08, 0.72, 0.62, 1.0];
    pub const GROUND_TRUTH_KEY: [f32; 4] = [0.0, 0.45, 0.38, 1.0];
    pub const PEPPER_WHITE: [f32; 4] = [0.93, 0.93, 0.95, 1.0];
    pub const GRID: [f32; 4] = [0.42, 0.44, 0.48, 1.0];
    pub const BACKGROUND: [f64; 4] = [0.085, 0.09, 0.105, 1.0];
}

/// How the two robot poses share the viewport.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
pub enum Layout {
    /// Both at the robot's place, the ground truth as a thin teal ghost (its stick figure).
    #[default]
    Overlay,
    /// The generated pose to the robot's left, the ground truth to its right.
    SideBySide,
}

/// How a Pepper pose is drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
pub enum BodyStyle {
    /// The paper's stick figure (what the metrics measure).
    Stick,
    /// A stylised Pepper body built from primitives, with the stick figure's joints on it.
    #[default]
    Pepper,
}

/// What to draw, besides the poses themselves.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViewOptions {
    pub layout: Layout,
    pub style: BodyStyle,
    pub show_user: bool,
    pub show_ground_truth: bool,
    pub show_generated: bool,
    pub grid: bool,
}

impl Default for ViewOptions {
    fn default() -> Self {
        ViewOptions {
            layout: Layout::Overlay,
            style: BodyStyle::Pepper,
            show_user: true,
            show_ground_truth: true,
            show_generated: true,
            grid: true,
        }
    }
}

/// Lateral offset of each robot pose in the side-by-side layout (metres).
pub const SIDE_BY_SIDE_M: f32 = 0.45;

/// A user skeleton in the scene's frame: the 25 Kinect joints (None: not tracked).
pub type UserSkeleton = [Option<Vec3>; JOINTS];

/// The user (a body slot of a C001 file) in the scene's frame at every 30 Hz frame. C001
/// stands beside the responder and films the user, so the camera's frame (x the sensor's left,
/// y up, z away) turned half a turn about y is the robot's (x right, y up, z back, facing −z);
/// the skeleton is then lifted so that its lowest tracked foot stands on the floor. A file
/// from elsewhere is placed by the same rule: what a camera at the robot would see.
pub fn user_track(file: &JointFile, slot: usize) -> Vec<Option<UserSkeleton>> {
    let bodies = placed_track(file, slot, c001_to_scene);
    // The floor under the user: the lowest foot over the recording (a foot of a person who
    // sits or jumps is still near it most of the time).
    let feet = bodies.iter().flatten().flat_map(|s| [s[KinectJoint::FootLeft.index()], s[KinectJoint::FootRight.index()]]).flatten();
    let lowest = feet.map(|p| p.y).fold(f32::INFINITY, f32::min);
    let lift = if lowest.is_finite() { FLOOR_Y - lowest } else { 0.0 };
    bodies.into_iter().map(|b| b.map(|s| s.map(|p| p.map(|p| p + Vec3::Y * lift)))).collect()
}

/// A point of C001's camera space in the scene (half a turn about y; see [`user_track`]).
fn c001_to_scene(p: DVec3) -> Vec3 {
    Vec3::new(-p.x as f32, p.y as f32, -p.z as f32)
}

/// One body C001 sees, in the scene's frame, not yet stood on the floor (a live frame: the
/// loop lifts it by the lowest foot seen so far).
pub fn scene_skeleton(body: &crate::data::format::Body) -> UserSkeleton {
    placed_body(body, c001_to_scene)
}

fn placed_body(b: &crate::data::format::Body, to_scene: impl Fn(DVec3) -> Vec3) -> UserSkeleton {
    let mut s: UserSkeleton = [None; JOINTS];
    for j in KinectJoint::ALL {
        let joint = b.joint(j);
        s[j.index()] = joint.is_tracked().then(|| to_scene(joint.position()));
    }
    s
}

/// A body slot of a file with every tracked joint placed in the scene by `to_scene` (camera
/// space → scene), at every 30 Hz frame.
pub fn placed_track(file: &JointFile, slot: usize, to_scene: impl Fn(DVec3) -> Vec3) -> Vec<Option<UserSkeleton>> {
    file.frames.iter().map(|f| f.body(slot).map(|b| placed_body(b, &to_scene))).collect()
}

/// One moment of a sample: what each figure does then.
#[derive(Clone, Copy, Debug, Default)]
pub struct Moment<'a> {
    pub user: Option<&'a UserSkeleton>,
    pub ground_truth: Option<&'a PepperAngles>,
    pub generated: Option<&'a PepperAngles>,
    /// This frame is the key pose of B_gt / B_gen: drawn thick and dark.
    pub ground_truth_key: bool,
    pub generated_key: bool,
    /// Where the generated robot's base stands, relative to where it started (a reach may step
    /// toward the user's hand); zero for every learned behaviour.
    pub generated_base: Vec3,
    /// The other draws' poses of a generator that samples (faint ghosts beside the solid one);
    /// empty otherwise.
    pub draws: Ghosts<'a>,
}

/// The poses of a sampling generator's other draws at one frame: `behaviours[k].angles[frame]`
/// for every k but `solid`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Ghosts<'a> {
    pub behaviours: &'a [crate::generate::Behaviour],
    pub frame: usize,
    pub solid: usize,
}

impl<'a> Ghosts<'a> {
    pub fn poses(&self) -> impl Iterator<Item = &'a PepperAngles> + '_ {
        self.behaviours.iter().enumerate().filter(|(k, _)| *k != self.solid).filter_map(|(_, b)| b.angles.get(self.frame))
    }
}

/// The other draws as thin sticks at `at`.
fn draw_draws(scene: &mut Scene, ghosts: &Ghosts<'_>, at: Vec3) {
    for a in ghosts.poses() {
        draw_ghost(scene, a, at, colors::GENERATED_DRAW, false, BodyStyle::Stick);
    }
}

/// The scene of one moment.
pub fn moment_scene(m: &Moment<'_>, opts: &ViewOptions) -> Scene {
    let mut scene = Scene::default();
    if opts.grid {
        floor_grid(&mut scene, 3.0, 0.5);
    }
    if opts.show_user
        && let Some(user) = m.user
    {
        draw_user(&mut scene, user, Vec3::ZERO);
    }
    let (gen_at, gt_at) = match opts.layout {
        Layout::Overlay => (Vec3::ZERO, Vec3::ZERO),
        Layout::SideBySide => (Vec3::new(-SIDE_BY_SIDE_M, 0.0, 0.0), Vec3::new(SIDE_BY_SIDE_M, 0.0, 0.0)),
    };
    let both = opts.show_generated && m.generated.is_some();
    if opts.show_ground_truth
        && let Some(a) = m.ground_truth
    {
        let color = if m.ground_truth_key { colors::GROUND_TRUTH_KEY } else { colors::GROUND_TRUTH };
        if both && opts.layout == Layout::Overlay {
            draw_ghost(&mut scene, a, gt_at, color, m.ground_truth_key, opts.style);
        } else {
            draw_pepper(&mut scene, a, gt_at, color, 1.0, m.ground_truth_key, opts.style);
        }
    }
    if opts.show_generated
        && let Some(a) = m.generated
    {
        draw_draws(&mut scene, &m.draws, gen_at + m.generated_base);
        let color = if m.generated_key { colors::GENERATED_KEY } else { colors::GENERATED };
        draw_pepper(&mut scene, a, gen_at + m.generated_base, color, 1.0, m.generated_key, opts.style);
    }
    scene
}

/// One pose of a filmstrip.
#[derive(Clone, Copy, Debug)]
pub struct FilmFrame<'a> {
    pub moment: Moment<'a>,
}

/// Spacing of filmstrip poses along x (metres).
pub const FILM_SPACING_M: f32 = 0.75;
/// How far the filmstrip's row of users is lifted above the robots' row (metres): the user's
/// feet stand above the robots' heads, as the paper's Fig. 5 puts the human above the robot.
pub const FILM_USER_ROW_LIFT: f32 = 1.3;

/// Where pose `i` of `n` stands along x in a filmstrip (time runs along −x in the robot's
/// frame: a viewer in front of the robot sees it run left to right).
pub fn filmstrip_x(i: usize, n: usize) -> f32 {
    let n = n.max(1) as f32;
    -(i as f32 - (n - 1.0) * 0.5) * FILM_SPACING_M
}

/// The paper's Fig. 5: poses every 0.5 s laid out left to right (along −x as the robot sees
/// it, so time runs left to right for a camera in front), robots in a row, key poses drawn
/// thick. The users form a second row above the robots ([`FILM_USER_ROW_LIFT`]), each above its
/// robot and turned half a turn about its own vertical so that it faces the camera as it faced
/// the robot (its right hand on the viewer's left, as with a person in front of you).
pub fn filmstrip_scene(frames: &[FilmFrame<'_>], opts: &ViewOptions) -> Scene {
    let mut scene = Scene::default();
    let n = frames.len().max(1) as f32;
    let width = FILM_SPACING_M * n;
    if opts.grid {
        let half = width * 0.5 + 0.5;
        for i in 0..=((half * 2.0 / 0.5) as i32) {
            let x = -half + i as f32 * 0.5;
            scene.bone(Vec3::new(x, FLOOR_Y, -0.6), Vec3::new(x, FLOOR_Y, 1.1), 0.003, colors::GRID);
        }
        for z in [-0.5_f32, 0.0, 0.5, 1.0] {
            scene.bone(Vec3::new(-half, FLOOR_Y, z), Vec3::new(half, FLOOR_Y, z), 0.003, colors::GRID);
        }
    }
    for (i, f) in frames.iter().enumerate() {
        let at = Vec3::new(filmstrip_x(i, frames.len()), 0.0, 0.0);
        let m = &f.moment;
        if opts.show_user
            && let Some(user) = m.user
            && let Some(torso) = user[KinectJoint::SpineBase.index()]
        {
            let turned: UserSkeleton = user.map(|p| p.map(|p| Vec3::new(2.0 * torso.x - p.x, p.y, 2.0 * torso.z - p.z)));
            let shift = Vec3::new(at.x - torso.x, FILM_USER_ROW_LIFT, -torso.z);
            draw_user(&mut scene, &turned, shift);
        }
        let both = opts.show_generated && m.generated.is_some();
        if opts.show_ground_truth
            && let Some(a) = m.ground_truth
        {
            let color = if m.ground_truth_key { colors::GROUND_TRUTH_KEY } else { colors::GROUND_TRUTH };
            if both {
                draw_ghost(&mut scene, a, at, color, m.ground_truth_key, BodyStyle::Stick);
            } else {
                draw_pepper(&mut scene, a, at, color, 1.0, m.ground_truth_key, BodyStyle::Stick);
            }
        }
        if opts.show_generated
            && let Some(a) = m.generated
        {
            draw_draws(&mut scene, &m.draws, at + m.generated_base);
            let color = if m.generated_key { colors::GENERATED_KEY } else { colors::GENERATED };
            draw_pepper(&mut scene, a, at + m.generated_base, color, 1.0, m.generated_key, BodyStyle::Stick);
        }
    }
    scene
}

fn floor_grid(scene: &mut Scene, half: f32, step: f32) {
    let n = (2.0 * half / step).round() as i32;
    for i in 0..=n {
        let t = -half + i as f32 * step;
        scene.bone(Vec3::new(t, FLOOR_Y, -half - 1.0), Vec3::new(t, FLOOR_Y, half - 1.0), 0.003, colors::GRID);
        scene.bone(Vec3::new(-half, FLOOR_Y, t - 1.0), Vec3::new(half, FLOOR_Y, t - 1.0), 0.003, colors::GRID);
    }
    // The robot's spot, so the origin of the measurements is visible.
    scene.frustum(Vec3::new(0.0, FLOOR_Y - 0.002, 0.0), 0.3, Vec3::new(0.0, FLOOR_Y, 0.0), 0.3, [0.2, 0.21, 0.24, 1.0]);
}

fn with_alpha(c: [f32; 4], alpha: f32) -> [f32; 4] {
    [c[0], c[1], c[2], c[3] * alpha]
}

fn v(p: DVec3) -> Vec3 {
    p.as_vec3()
}

/// The user's skeleton: the Kinect bones that are tracked at both ends.
fn draw_user(scene: &mut Scene, user: &UserSkeleton, shift: Vec3) {
    for (a, b) in KinectJoint::BONES {
        if let (Some(pa), Some(pb)) = (user[a.index()], user[b.index()]) {
            scene.bone(pa + shift, pb + shift, 0.014, colors::USER);
        }
    }
    for (i, p) in user.iter().enumerate() {
        if let Some(p) = p {
            let r = if i == KinectJoint::Head.index() { 0.075 } else { 0.022 };
            scene.ball(*p + shift, r, colors::USER);
        }
    }
}

/// A Pepper pose at `at`: the stick figure with the paper's lengths always (it is what the
/// metrics see), and in [`BodyStyle::Pepper`] a stylised body around it.
fn draw_pepper(scene: &mut Scene, angles: &PepperAngles, at: Vec3, color: [f32; 4], alpha: f32, key: bool, style: BodyStyle) {
    let stick = angles.forward_kinematics();
    let (bone_r, joint_r) = if key { (0.02, 0.032) } else { (0.011, 0.02) };
    let col = with_alpha(color, alpha);
    if style == BodyStyle::Pepper {
        draw_pepper_body(scene, angles, at, color, alpha, key);
    }
    let p = |j: PaperJoint| v(stick.get(j)) + at;
    for (a, b, _) in crate::robot::kinematics::BONES {
        scene.bone(p(a), p(b), bone_r, col);
    }
    for j in PaperJoint::ALL {
        let r = if j == PaperJoint::Head { joint_r * 1.4 } else { joint_r };
        scene.ball(p(j), r, col);
    }
}

/// The ground truth overlaid on the generated pose: its stick figure alone, opaque, so that it
/// shows wherever the two differ. Over the Pepper body it is thick (the body around the
/// generated pose is thicker still, so it stays on top where they agree); over the generated
/// stick figure it is thinner than that one, for the same reason.
fn draw_ghost(scene: &mut Scene, angles: &PepperAngles, at: Vec3, color: [f32; 4], key: bool, style: BodyStyle) {
    let stick = angles.forward_kinematics();
    let (bone_r, joint_r) = match (style, key) {
        (BodyStyle::Pepper, false) => (0.016, 0.026),
        (BodyStyle::Pepper, true) => (0.022, 0.034),
        (BodyStyle::Stick, false) => (0.008, 0.015),
        (BodyStyle::Stick, true) => (0.013, 0.022),
    };
    let p = |j: PaperJoint| v(stick.get(j)) + at;
    for (a, b, _) in crate::robot::kinematics::BONES {
        scene.bone(p(a), p(b), bone_r, color);
    }
    for j in PaperJoint::ALL {
        let r = if j == PaperJoint::Head { joint_r * 1.4 } else { joint_r };
        scene.ball(p(j), r, color);
    }
}

/// Pepper from primitives, posed by the same angles with Pepper's proportions: the tapered
/// base (fixed to the floor), the trunk leaning by HipPitch, the head, the arms with hands.
/// The body's colour is Pepper's white tinted by the figure's colour.
fn draw_pepper_body(scene: &mut Scene, angles: &PepperAngles, at: Vec3, tint: [f32; 4], alpha: f32, key: bool) {
    let body = angles.forward_kinematics_with(&Links::PEPPER);
    let mix = if key { 0.55 } else { 0.35 };
    let shell = std::array::from_fn::<f32, 4, _>(|i| if i == 3 { alpha } else { colors::PEPPER_WHITE[i] * (1.0 - mix) + tint[i] * mix });
    // Translucent shells would hide the stick figure inside; keep them lighter still.
    let shell = if alpha < 1.0 { with_alpha(shell, 0.5) } else { shell };
    let p = |j: PaperJoint| v(body.get(j)) + at;
    let floor = Vec3::new(at.x, FLOOR_Y, at.z);
    // Base: a wide skirt on the floor narrowing to the hip.
    scene.frustum(floor, 0.24, at + Vec3::new(0.0, -0.08, 0.0), 0.09, shell);
    scene.ellipsoid(at, Vec3::new(0.11, 0.07, 0.1), shell);
    // Trunk: narrow at the hip, wide at the chest, rounded shoulders.
    let (torso, neck) = (p(PaperJoint::Torso), p(PaperJoint::SpineShoulder));
    let chest = torso + (neck - torso) * 0.75;
    scene.frustum(torso, 0.085, chest, 0.13, shell);
    scene.frustum(chest, 0.13, neck, 0.07, shell);
    // Head: slightly taller than wide, on a short neck.
    let head = p(PaperJoint::Head);
    scene.bone(neck, neck + (head - neck) * 0.4, 0.035, shell);
    scene.ellipsoid(head, Vec3::new(0.1, 0.11, 0.1), shell);
    for (s, e, w) in
        [(PaperJoint::LShoulder, PaperJoint::LElbow, PaperJoint::LWrist), (PaperJoint::RShoulder, PaperJoint::RElbow, PaperJoint::RWrist)]
    {
        let (ps, pe, pw) = (p(s), p(e), p(w));
        scene.ball(ps, 0.05, shell);
        scene.frustum(ps, 0.045, pe, 0.038, shell);
        scene.ball(pe, 0.038, shell);
        scene.frustum(pe, 0.038, pw, 0.03, shell);
        // The hand continues the forearm.
        let dir = (pw - pe).normalize_or_zero();
        scene.ellipsoid(pw + dir * 0.045, Vec3::splat(0.04), shell);
    }
}

/// The stick-figure joint positions of a pose as placed in a scene at `at` (for tests and for
/// hit-testing in the window).
pub fn placed_joints(angles: &PepperAngles, at: Vec3) -> [Vec3; 9] {
    let ub: UpperBody = angles.forward_kinematics();
    ub.0.map(|p| v(p) + at)
}

/// The user of sample `index` at the model's 10 Hz (every third Kinect frame, as the poses are
/// extracted), `frames` long; an untracked frame shows the last tracked skeleton.
pub fn user_frames(dataset: &Dataset, index: usize, frames: usize) -> Result<Vec<Option<UserSkeleton>>, DataError> {
    let raw = dataset.raw_sample(index).ok_or_else(|| DataError::Empty { path: PathBuf::from(dataset.describe()) })??;
    let track = user_track(&raw.c001, USER_SLOT);
    let mut last = None;
    let mut out = Vec::with_capacity(frames);
    for i in 0..frames {
        if let Some(Some(s)) = track.get(i * DOWNSAMPLE) {
            last = Some(*s);
        }
        out.push(last);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::synthetic;
    use crate::data::{SampleId, ScenarioId, USER_SLOT};

    fn count(scene: &Scene, color: [f32; 3]) -> usize {
        scene.frustums.iter().chain(&scene.ellipsoids).filter(|p| p.color[..3] == color).count()
    }

    #[test]
    fn every_figure_is_drawn_and_hiding_one_removes_only_it() {
        let gt = PepperAngles::REST;
        let generated = PepperAngles::REST;
        let m = Moment { ground_truth: Some(&gt), generated: Some(&generated), ..Default::default() };
        let opts = ViewOptions { style: BodyStyle::Stick, grid: false, ..Default::default() };
        let all = moment_scene(&m, &opts);
        assert_eq!(count(&all, colors::GENERATED[..3].try_into().unwrap()), 8 + 9);
        assert_eq!(count(&all, colors::GROUND_TRUTH[..3].try_into().unwrap()), 8 + 9);
        let no_gt = moment_scene(&m, &ViewOptions { show_ground_truth: false, ..opts });
        assert_eq!(count(&no_gt, colors::GROUND_TRUTH[..3].try_into().unwrap()), 0);
        assert_eq!(count(&no_gt, colors::GENERATED[..3].try_into().unwrap()), 8 + 9);
    }

    #[test]
    fn overlay_ghost_side_by_side_apart() {
        let a = PepperAngles::REST;
        let m = Moment { ground_truth: Some(&a), generated: Some(&a), ..Default::default() };
        let opts = ViewOptions { style: BodyStyle::Pepper, grid: false, ..Default::default() };
        let overlay = moment_scene(&m, &opts);
        // The ground truth is an opaque teal stick figure with no body shell around it; over
        // the generated stick figure it is the thinner of the two.
        let gt: Vec<&Prim> =
            overlay.frustums.iter().chain(&overlay.ellipsoids).filter(|p| p.color[..3] == colors::GROUND_TRUTH[..3]).collect();
        assert_eq!(gt.len(), 8 + 9);
        assert!(gt.iter().all(|p| p.color[3] == 1.0));
        let sticks = moment_scene(&m, &ViewOptions { style: BodyStyle::Stick, ..opts });
        let generated_bone = sticks.frustums.iter().find(|p| p.color[..3] == colors::GENERATED[..3]).unwrap().ra;
        assert!(sticks.frustums.iter().filter(|p| p.color[..3] == colors::GROUND_TRUTH[..3]).all(|p| p.ra < generated_bone));
        let side = moment_scene(&m, &ViewOptions { layout: Layout::SideBySide, ..opts });
        let torso_x = |c: [f32; 4]| side.ellipsoids.iter().find(|p| p.color[..3] == c[..3]).unwrap().a.x;
        assert!((torso_x(colors::GENERATED) + SIDE_BY_SIDE_M).abs() < 1e-6);
        assert!((torso_x(colors::GROUND_TRUTH) - SIDE_BY_SIDE_M).abs() < 1e-6);
    }

    #[test]
    fn key_poses_are_thicker() {
        let a = PepperAngles::REST;
        let opts = ViewOptions { style: BodyStyle::Stick, grid: false, ..Default::default() };
        let plain = moment_scene(&Moment { generated: Some(&a), ..Default::default() }, &opts);
        let key = moment_scene(&Moment { generated: Some(&a), generated_key: true, ..Default::default() }, &opts);
        assert!(key.frustums[0].ra > plain.frustums[0].ra * 1.5);
    }

    #[test]
    fn the_synthetic_user_stands_on_the_floor_in_front_of_the_robot() {
        let id = SampleId { performer: 1, scenario: ScenarioId(5), setup: 1 };
        let sample = synthetic::generate(7, id).unwrap();
        let track = user_track(&sample.c001, USER_SLOT);
        let last = track.iter().rev().flatten().next().expect("the user is tracked");
        let torso = last[KinectJoint::SpineBase.index()].unwrap();
        let head = last[KinectJoint::Head.index()].unwrap();
        // A handshake happens at arm's length in front of the robot (−z), upright.
        assert!((-2.0..-0.5).contains(&torso.z), "torso at {torso}");
        assert!(torso.x.abs() < 0.6, "torso at {torso}");
        assert!(head.y > torso.y + 0.4);
        let feet = [last[KinectJoint::FootLeft.index()], last[KinectJoint::FootRight.index()]];
        let low = feet.iter().flatten().map(|p| p.y).fold(f32::INFINITY, f32::min);
        assert!((low - FLOOR_Y).abs() < 0.1, "feet at {low}");
    }

    #[test]
    fn the_pepper_body_follows_the_angles() {
        let mut raised = PepperAngles::REST;
        raised.set(crate::robot::PepperJoint::RShoulderPitch, -1.2);
        let opts = ViewOptions { grid: false, ..Default::default() };
        let high = |a: &PepperAngles| {
            let s = moment_scene(&Moment { generated: Some(a), ..Default::default() }, &opts);
            s.bounds().unwrap().1.y
        };
        assert!(high(&raised) > high(&PepperAngles::REST) + 0.1);
        let j = placed_joints(&raised, Vec3::ZERO);
        assert!(j[PaperJoint::RWrist as usize].y > j[PaperJoint::RShoulder as usize].y);
    }

    #[test]
    fn user_frames_follow_the_features_length() {
        let data = Dataset::synthetic(&crate::data::synthetic::SynthConfig::new(2, 1, vec![crate::data::ScenarioId(5)])).unwrap();
        let n = data.samples[0].features.len();
        let u = user_frames(&data, 0, n).unwrap();
        assert_eq!(u.len(), n);
        assert!(u.iter().filter(|s| s.is_some()).count() > n / 2);
    }
}
