//! What the viewport shows, as primitives: the user's Kinect skeleton where it stands in front
//! of the robot, the ground-truth and generated Pepper poses (stick figure with the paper's link
//! lengths, and/or a stylised Pepper body with its proportions), the floor grid, and the
//! filmstrip of Fig. 5. Pure geometry; [`super::Renderer`] draws it.

use glam::{DVec3, Vec3};

use crate::data::format::KinectJoint;
use crate::data::placement::{FLOOR_Y, UserSkeleton};
use crate::robot::PepperAngles;
use crate::robot::kinematics::{Links, PaperJoint, UpperBody};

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
    /// Violet: checkpoint B's behaviour beside A's orange (the A/B view), as a thin figure.
    pub const CHECKPOINT_B: [f32; 4] = [0.62, 0.36, 0.95, 1.0];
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
    /// Checkpoint B's pose (the A/B view): a thin violet figure where the generated stands.
    pub checkpoint_b: Option<&'a PepperAngles>,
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
        if let Some(b) = m.checkpoint_b {
            draw_ghost(&mut scene, b, gen_at, colors::CHECKPOINT_B, false, BodyStyle::Stick);
        }
    }
    scene
}

/// One pose of a filmstrip.
#[derive(Clone, Copy, Debug)]
pub struct FilmFrame<'a> {
    pub moment: Moment<'a>,
}

/// Spacing of filmstrip poses along x (metres): Pepper's shoulders are 0.3 m apart and a hug's
/// arms reach about 0.35 m to each side, so neighbours do not touch.
pub const FILM_SPACING_M: f32 = 0.9;
/// Vertical gap between the filmstrip's rows (metres), from the top of one row's tallest figure
/// to the next row's floor.
const FILM_ROW_GAP_M: f32 = 0.25;
/// Pepper's height over the floor (1.21 m), rounded up: a robot row's height.
const PEPPER_ROW_M: f32 = 1.25;
/// A standing adult's row (the synthetic performers are 1.55–1.9 m tall).
const USER_ROW_M: f32 = 1.95;

/// The rows of a filmstrip, bottom up, each figure at true scale on its own floor: the
/// generated robot, the ground truth, the user (as the paper's Fig. 5 puts the human above the
/// robot). Each value is how far that row is lifted above the scene's floor; `None`: not shown.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FilmRows {
    pub generated: Option<f32>,
    pub ground_truth: Option<f32>,
    pub user: Option<f32>,
}

impl FilmRows {
    /// The rows `opts` shows (the generated row only where there is a generated behaviour).
    pub fn new(opts: &ViewOptions, has_generated: bool) -> FilmRows {
        let mut lift = 0.0;
        let mut row = |shown: bool, height: f32| {
            shown.then(|| {
                let at = lift;
                lift += height + FILM_ROW_GAP_M;
                at
            })
        };
        let generated = row(opts.show_generated && has_generated, PEPPER_ROW_M);
        let ground_truth = row(opts.show_ground_truth, PEPPER_ROW_M);
        let user = row(opts.show_user, USER_ROW_M);
        FilmRows { generated, ground_truth, user }
    }

    /// The height of the rows together (metres), gaps included.
    pub fn height(&self) -> f32 {
        self.named().last().map_or(0.0, |&(_, lift, h)| lift + h)
    }

    /// Each shown row's name, lift and height, bottom up.
    pub fn named(&self) -> Vec<(&'static str, f32, f32)> {
        [("generated", self.generated, PEPPER_ROW_M), ("ground truth", self.ground_truth, PEPPER_ROW_M), ("user", self.user, USER_ROW_M)]
            .into_iter()
            .filter_map(|(n, l, h)| l.map(|l| (n, l, h)))
            .collect()
    }
}

/// At most this many poses side by side: a longer strip wraps into bands, one under the other
/// as lines of text are, so that a 13-s sample's 29 poses are drawn half again as large in a
/// window of the default shape (16:10) as in one long band.
pub const FILM_BAND_POSES: usize = 16;
/// The gap between two bands (metres).
const FILM_BAND_GAP_M: f32 = 0.6;

/// Where pose `i` of `n` stands in a filmstrip: its column's foot on the scene's floor, before
/// any row's lift. Time runs along −x in the robot's frame (a viewer in front of the robot sees
/// it run left to right), and a strip of more than [`FILM_BAND_POSES`] wraps into bands of
/// equal length, the first on top.
pub fn filmstrip_slot(i: usize, n: usize, rows: &FilmRows) -> Vec3 {
    let n = n.max(1);
    let bands = n.div_ceil(FILM_BAND_POSES);
    let per_band = n.div_ceil(bands);
    let (band, j) = (i / per_band, i % per_band);
    let x = -(j as f32 - (per_band as f32 - 1.0) * 0.5) * FILM_SPACING_M;
    let y = (bands - 1 - band.min(bands - 1)) as f32 * (rows.height() + FILM_BAND_GAP_M);
    Vec3::new(x, y, 0.0)
}

/// The paper's Fig. 5 at true scale: poses every 0.5 s laid out left to right (along −x as the
/// robot sees it, so time runs left to right for a camera in front; a long strip in bands,
/// [`filmstrip_slot`]), in rows ([`FilmRows`]): the
/// generated Pepper, the ground truth's above it, the user above both — every figure at its real
/// size (Pepper 1.2 m on its base, the user as recorded), key poses drawn thick. Robots are drawn
/// with Pepper's body whatever the style, so that their height is the robot's. Each user is
/// turned half a turn about its own vertical so that it faces the camera as it faced the robot
/// (its right hand on the viewer's left, as with a person in front of you).
pub fn filmstrip_scene(frames: &[FilmFrame<'_>], opts: &ViewOptions) -> Scene {
    let mut scene = Scene::default();
    let n = frames.len();
    let rows = FilmRows::new(opts, frames.iter().any(|f| f.moment.generated.is_some()));
    if opts.grid {
        // Each row's floor under each pose, with a short tick toward the camera.
        for i in 0..n {
            let slot = filmstrip_slot(i, n, &rows);
            for (_, lift, _) in rows.named() {
                let at = slot + Vec3::new(0.0, FLOOR_Y + lift, 0.0);
                let half = Vec3::X * FILM_SPACING_M * 0.5;
                scene.bone(at - half, at + half, 0.004, colors::GRID);
                scene.bone(at - Vec3::Z * 0.3, at + Vec3::Z * 0.3, 0.003, colors::GRID);
            }
        }
    }
    for (i, f) in frames.iter().enumerate() {
        let slot = filmstrip_slot(i, n, &rows);
        let (x, base) = (slot.x, slot.y);
        let m = &f.moment;
        if let Some(lift) = rows.user
            && let Some(user) = m.user
            && let Some(torso) = user[KinectJoint::SpineBase.index()]
        {
            let turned: UserSkeleton = user.map(|p| p.map(|p| Vec3::new(2.0 * torso.x - p.x, p.y, 2.0 * torso.z - p.z)));
            let shift = Vec3::new(x - torso.x, base + lift, -torso.z);
            draw_user(&mut scene, &turned, shift);
        }
        if let Some(lift) = rows.ground_truth
            && let Some(a) = m.ground_truth
        {
            let color = if m.ground_truth_key { colors::GROUND_TRUTH_KEY } else { colors::GROUND_TRUTH };
            draw_pepper(&mut scene, a, Vec3::new(x, base + lift, 0.0), color, 1.0, m.ground_truth_key, BodyStyle::Pepper);
        }
        if let Some(lift) = rows.generated
            && let Some(a) = m.generated
        {
            let at = Vec3::new(x, base + lift, 0.0) + m.generated_base;
            draw_draws(&mut scene, &m.draws, at);
            let color = if m.generated_key { colors::GENERATED_KEY } else { colors::GENERATED };
            draw_pepper(&mut scene, a, at, color, 1.0, m.generated_key, BodyStyle::Pepper);
            if let Some(b) = m.checkpoint_b {
                draw_ghost(&mut scene, b, at - m.generated_base, colors::CHECKPOINT_B, false, BodyStyle::Stick);
            }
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
    let floor = Vec3::new(at.x, at.y + FLOOR_Y, at.z);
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

    /// The filmstrip at true scale: every robot (ground truth and generated, each in its own
    /// row) at least 0.6 of the user's height (Pepper 1.2 m against a 1.55–1.9 m adult), the
    /// rows apart, the user's row on top.
    #[test]
    fn the_filmstrip_draws_robot_and_user_at_the_same_scale_in_rows() {
        let id = SampleId { performer: 2, scenario: ScenarioId(1), setup: 1 };
        let sample = synthetic::generate(7, id).unwrap();
        let track = crate::data::placement::user_track(&sample.c001, USER_SLOT);
        let users: Vec<UserSkeleton> = track.iter().flatten().step_by(15).take(6).copied().collect();
        let mut bow = PepperAngles::REST;
        bow.set(crate::robot::PepperJoint::HipPitch, -0.5);
        let frames: Vec<FilmFrame<'_>> = users
            .iter()
            .map(|u| FilmFrame {
                moment: Moment { user: Some(u), ground_truth: Some(&PepperAngles::REST), generated: Some(&bow), ..Default::default() },
            })
            .collect();
        let opts = ViewOptions { grid: false, style: BodyStyle::Stick, ..Default::default() };
        let rows = FilmRows::new(&opts, true);
        let (g, t, u) = (rows.generated.unwrap(), rows.ground_truth.unwrap(), rows.user.unwrap());
        assert!(g < t && t < u, "{rows:?}");
        let scene = filmstrip_scene(&frames, &opts);
        // Each row's vertical extent, from the primitives standing on its floor.
        let extent = |lift: f32, height: f32| {
            let (lo, hi) = (FLOOR_Y + lift - 0.05, FLOOR_Y + lift + height + 0.1);
            let ys = scene
                .frustums
                .iter()
                .flat_map(|p| [p.a.y, p.b.y])
                .chain(scene.ellipsoids.iter().flat_map(|p| [p.a.y - p.b.y, p.a.y + p.b.y]))
                .filter(|y| (lo..hi).contains(y));
            ys.fold((f32::MAX, f32::MIN), |(a, b), y| (a.min(y), b.max(y)))
        };
        let user = extent(u, 2.0);
        let truth = extent(t, 1.3);
        let generated = extent(g, 1.3);
        let user_h = user.1 - user.0;
        assert!((1.4..2.0).contains(&user_h), "the user is {user_h} m tall");
        for (name, (lo, hi)) in [("ground truth", truth), ("generated", generated)] {
            assert!((hi - lo) >= 0.6 * user_h, "{name}: {} m against the user's {user_h} m", hi - lo);
            assert!((hi - lo) < 1.3, "{name}: {} m is taller than Pepper", hi - lo);
        }
        // The rows do not run into each other.
        assert!(generated.1 < FLOOR_Y + t && truth.1 < FLOOR_Y + u, "{generated:?} {truth:?} {rows:?}");
    }
}
