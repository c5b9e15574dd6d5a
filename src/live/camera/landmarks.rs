//! From MediaPipe's 33 body landmarks to the Kinect v2's 25 joints in camera space, so that the
//! model sees the same kind of user pose it was trained on (docs/live.md, "A laptop camera",
//! has the table joint by joint and what differs from a Kinect, measured).
//!
//! MediaPipe gives each landmark twice: in metres about the hips' midpoint ("world": x to the
//! image's right, y down, z away from the camera) and in the image (normalised u, v), with a
//! visibility. Kinect camera space is x to the sensor's left, y up, z away. The world skeleton
//! gives the shape; where it stands comes from a pinhole camera: the shoulders' span (and the
//! torso's length, when the hips are in view) in metres against the same in pixels gives the
//! distance, the shoulders' midpoint in the image gives the direction.

use glam::DVec3;

use crate::data::format::{Body, JOINTS, Joint, KinectJoint};

/// MediaPipe Pose's landmark count.
pub const LANDMARKS: usize = 33;

/// A landmark below this visibility, or outside the image, is sent untracked (0, 0, 0). Between
/// it and [`VISIBLE`] it is sent as the Kinect sends an occluded joint it infers: with its
/// position, counted as inferred (the recordings the model learnt from have such joints too).
pub const VISIBILITY_MIN: f32 = 0.1;
/// MediaPipe's own drawing threshold: at or above it a landmark counts as seen.
pub const VISIBLE: f32 = 0.5;
/// How far outside the image (share of its size) a landmark still counts as in it.
const FRAME_MARGIN: f32 = 0.02;
/// The distance estimate is kept within this range (metres).
pub const DISTANCE_RANGE_M: (f64, f64) = (0.3, 8.0);
/// A laptop camera's horizontal field of view when none is given (degrees; most are 55-70).
pub const DEFAULT_FOV_DEG: f64 = 60.0;

/// One landmark: MediaPipe's world position (metres, x right, y down, z away), its place in
/// the image (0..1 across and down) and its visibility.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Landmark {
    pub world: DVec3,
    pub image: [f32; 2],
    pub visibility: f32,
}

/// The camera, as a pinhole: image size (pixels) and horizontal field of view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinholeCamera {
    pub width: u32,
    pub height: u32,
    pub fov_deg: f64,
}

impl PinholeCamera {
    /// Focal length in pixels.
    pub fn focal_px(&self) -> f64 {
        self.width as f64 / 2.0 / (self.fov_deg.to_radians() / 2.0).tan()
    }
}

/// How much of a landmark the camera saw.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Seen {
    Visible,
    /// In the image but occluded or unsure: sent, counted.
    Inferred,
    /// Out of the image or below [`VISIBILITY_MIN`]: sent as untracked.
    No,
}

fn seen(l: &Landmark) -> Seen {
    let inside = l.image.iter().all(|&c| (-FRAME_MARGIN..=1.0 + FRAME_MARGIN).contains(&c));
    match l.visibility {
        v if !inside || v < VISIBILITY_MIN => Seen::No,
        v if v < VISIBLE => Seen::Inferred,
        _ => Seen::Visible,
    }
}

/// A person's 25 Kinect joints made from the landmarks, and what was estimated on the way.
#[derive(Clone, Debug, PartialEq)]
pub struct KinectBody {
    /// Camera space, Kinect axes (metres); `None` is untracked.
    pub joints: [Option<DVec3>; JOINTS],
    /// Each joint's place in the image (pixels), for the recording's colour fields.
    pub pixels: [[f32; 2]; JOINTS],
    /// The shoulders' distance from the camera (metres).
    pub distance_m: f64,
    /// The hips were not in view: the torso's base is MediaPipe's estimate from the rest.
    pub torso_inferred: bool,
    /// Joints sent as inferred (in the image, occluded) and untracked.
    pub inferred: usize,
    pub untracked: usize,
}

impl KinectBody {
    /// Part of the upper body is out of the image (or the torso's base had to be inferred).
    pub fn partial(&self) -> bool {
        use KinectJoint as K;
        self.torso_inferred
            || [K::ElbowLeft, K::WristLeft, K::ElbowRight, K::WristRight, K::Head].iter().any(|j| self.joints[j.index()].is_none())
    }

    /// As a body of the recordings' format (untracked joints at 0, 0, 0).
    pub fn to_body(&self) -> Body {
        let mut joints = [Joint::default(); JOINTS];
        for (j, (p, px)) in joints.iter_mut().zip(self.joints.iter().zip(&self.pixels)) {
            if let Some(p) = p {
                *j = Joint { x: p.x as f32, y: p.y as f32, z: p.z as f32, depth_x: 0.0, depth_y: 0.0, color_x: px[0], color_y: px[1] };
            }
        }
        Body { body_type: Some("camera".into()), joints }
    }
}

/// Where the Kinect's spine and head points lie, from the synthetic bodies' proportions (shares
/// of standing height, src/data/synthetic/human.rs): SpineBase 0.02 above the hip joints, the
/// shoulder line 0.276 above SpineBase, SpineMid at 0.145 and SpineShoulder at 0.288; the Neck
/// 0.045 and the Head's centre 0.11 above SpineShoulder.
const SPINE_BASE_ABOVE_HIPS: f64 = 0.02 / 0.296;
const SPINE_MID: f64 = 0.145 / 0.276;
const SPINE_SHOULDER: f64 = 0.288 / 0.276;
const NECK_TO_HEAD: f64 = 0.045 / 0.11;
/// Kinect's hand point lies this share of the way from the wrist to the knuckles.
const HAND_TO_KNUCKLES: f64 = 0.6;

/// The Kinect joints of one person, or `None` when the shoulders are not both in view (without
/// them there is no user pose and no distance).
pub fn to_kinect(lm: &[Landmark; LANDMARKS], camera: &PinholeCamera) -> Option<KinectBody> {
    let s = |i: usize| seen(&lm[i]);
    let w = |i: usize| lm[i].world;
    if s(11) == Seen::No || s(12) == Seen::No {
        return None;
    }
    let (sw, sh) = (camera.width as f64, camera.height as f64);
    let px = |i: usize| glam::DVec2::new(lm[i].image[0] as f64 * sw, lm[i].image[1] as f64 * sh);
    let f = camera.focal_px();
    // Distance: metres over pixels across the image plane (the world skeleton's x, y).
    let span_m = (w(11) - w(12)).truncate().length();
    let span_px = (px(11) - px(12)).length();
    let hips_seen = s(23) != Seen::No && s(24) != Seen::No;
    let mid_hip = (w(23) + w(24)) / 2.0;
    let mid_shoulder = (w(11) + w(12)) / 2.0;
    let mut estimates = Vec::with_capacity(2);
    if span_px > 8.0 && span_m > 0.05 {
        estimates.push(f * span_m / span_px);
    }
    if hips_seen {
        let torso_m = (mid_shoulder - mid_hip).truncate().length();
        let torso_px = ((px(11) + px(12)) / 2.0 - (px(23) + px(24)) / 2.0).length();
        if torso_px > 8.0 && torso_m > 0.05 {
            estimates.push(f * torso_m / torso_px);
        }
    }
    if estimates.is_empty() {
        return None;
    }
    let distance_m = (estimates.iter().sum::<f64>() / estimates.len() as f64).clamp(DISTANCE_RANGE_M.0, DISTANCE_RANGE_M.1);
    // The shoulders' midpoint in camera axes (x right, y down, z away) at that distance.
    let c = (px(11) + px(12)) / 2.0;
    let anchor = DVec3::new((c.x - sw / 2.0) * distance_m / f, (c.y - sh / 2.0) * distance_m / f, distance_m);
    // MediaPipe's axes (x right, y down) to the Kinect's (x left, y up), placed at the anchor.
    let place = |p: DVec3| {
        let q = anchor + (p - mid_shoulder);
        DVec3::new(-q.x, -q.y, q.z)
    };
    let pixel_of = |p: DVec3| -> [f32; 2] {
        // Kinect axes back to the image.
        let (x, y) = (-p.x, -p.y);
        [(x * f / p.z + sw / 2.0) as f32, (y * f / p.z + sh / 2.0) as f32]
    };
    let mut joints: [Option<DVec3>; JOINTS] = [None; JOINTS];
    let mut inferred = 0;
    let mut set = |j: KinectJoint, p: Option<DVec3>, how: Seen| {
        if how == Seen::Inferred {
            inferred += 1;
        }
        joints[j.index()] = if how == Seen::No { None } else { p.map(place) };
    };
    let worst = |a: Seen, b: Seen| match (a, b) {
        (Seen::No, _) | (_, Seen::No) => Seen::No,
        (Seen::Inferred, _) | (_, Seen::Inferred) => Seen::Inferred,
        _ => Seen::Visible,
    };
    use KinectJoint as K;
    // The spine: from MediaPipe's hips (its world origin, estimated even out of view) to the
    // shoulders. Without it there is no user pose at all, so an out-of-view torso base is sent
    // (counted: `torso_inferred`), unlike any other joint.
    let spine_base = mid_hip + (mid_shoulder - mid_hip) * SPINE_BASE_ABOVE_HIPS;
    let up = mid_shoulder - spine_base;
    let spine_shoulder = spine_base + up * SPINE_SHOULDER;
    let shoulders = worst(s(11), s(12));
    let hips = if hips_seen { worst(s(23), s(24)) } else { Seen::Inferred };
    set(K::SpineBase, Some(spine_base), hips);
    set(K::SpineMid, Some(spine_base + up * SPINE_MID), hips);
    set(K::SpineShoulder, Some(spine_shoulder), shoulders);
    // The head's centre: between the ears, or the nose when the ears are not both seen.
    let (head, head_seen) = match (s(7), s(8)) {
        (a, b) if a != Seen::No && b != Seen::No => (Some((w(7) + w(8)) / 2.0), worst(a, b)),
        _ => (Some(w(0)), s(0)),
    };
    set(K::Head, head, head_seen);
    set(K::Neck, head.map(|h| spine_shoulder + (h - spine_shoulder) * NECK_TO_HEAD), head_seen);
    // Arms and legs: MediaPipe's left is the person's left, as the Kinect's is.
    for (shoulder, elbow, wrist, hand, tip, thumb, mp) in [
        (K::ShoulderLeft, K::ElbowLeft, K::WristLeft, K::HandLeft, K::HandTipLeft, K::ThumbLeft, [11, 13, 15, 17, 19, 21]),
        (K::ShoulderRight, K::ElbowRight, K::WristRight, K::HandRight, K::HandTipRight, K::ThumbRight, [12, 14, 16, 18, 20, 22]),
    ] {
        let [ms, me, mw, pinky, index, mthumb] = mp;
        set(shoulder, Some(w(ms)), s(ms));
        set(elbow, Some(w(me)), s(me));
        set(wrist, Some(w(mw)), s(mw));
        let knuckles = (w(pinky) + w(index)) / 2.0;
        set(hand, Some(w(mw) + (knuckles - w(mw)) * HAND_TO_KNUCKLES), worst(s(mw), worst(s(pinky), s(index))));
        set(tip, Some(w(index)), s(index));
        set(thumb, Some(w(mthumb)), s(mthumb));
    }
    for (j, i) in [
        (K::HipLeft, 23),
        (K::KneeLeft, 25),
        (K::AnkleLeft, 27),
        (K::FootLeft, 31),
        (K::HipRight, 24),
        (K::KneeRight, 26),
        (K::AnkleRight, 28),
        (K::FootRight, 32),
    ] {
        set(j, Some(w(i)), s(i));
    }
    let untracked = joints.iter().filter(|j| j.is_none()).count();
    let mut pixels = [[0.0f32; 2]; JOINTS];
    for (p, j) in pixels.iter_mut().zip(&joints) {
        if let Some(j) = j {
            *p = pixel_of(*j);
        }
    }
    Some(KinectBody { joints, pixels, distance_m, torso_inferred: !hips_seen, inferred, untracked })
}

/// The one-euro filter (Casiez, Roussel & Vogel, CHI 2012): a low-pass whose cut-off rises with
/// speed, so a still person's jitter is smoothed and a moving hand is not held back.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OneEuro {
    /// Cut-off at rest (Hz) and how much it rises per m/s.
    pub min_cutoff: f64,
    pub beta: f64,
    /// Cut-off of the speed's own estimate (Hz).
    pub d_cutoff: f64,
}

impl Default for OneEuro {
    /// MediaPipe's tracker already smooths; this takes what is left (the astronaut photograph
    /// sent again and again: joints' frame-to-frame motion 1.5 → 1.0 mm, docs/live.md) and lets
    /// a hand moving at 1 m/s lag less than two frames.
    fn default() -> Self {
        OneEuro { min_cutoff: 1.0, beta: 2.0, d_cutoff: 1.0 }
    }
}

fn alpha(cutoff: f64, dt: f64) -> f64 {
    let tau = 1.0 / (2.0 * std::f64::consts::PI * cutoff);
    1.0 / (1.0 + tau / dt)
}

/// One filtered point.
#[derive(Clone, Copy, Debug)]
struct Filtered {
    t: f64,
    x: DVec3,
    dx: DVec3,
}

/// The filter over a body's 25 joints; an untracked joint starts again when it comes back.
#[derive(Clone, Debug)]
pub struct BodyFilter {
    params: OneEuro,
    state: [Option<Filtered>; JOINTS],
}

impl BodyFilter {
    pub fn new(params: OneEuro) -> BodyFilter {
        BodyFilter { params, state: [None; JOINTS] }
    }

    /// Forgets everything (a new person, or none for a while).
    pub fn reset(&mut self) {
        self.state = [None; JOINTS];
    }

    /// Filters `joints` seen at time `t` (seconds) in place.
    pub fn apply(&mut self, t: f64, joints: &mut [Option<DVec3>; JOINTS]) {
        for (j, st) in joints.iter_mut().zip(self.state.iter_mut()) {
            let Some(x) = *j else {
                *st = None;
                continue;
            };
            let next = match *st {
                Some(prev) if t > prev.t && t - prev.t < 1.0 => {
                    let dt = t - prev.t;
                    let dx = (x - prev.x) / dt;
                    let dx = prev.dx + (dx - prev.dx) * alpha(self.params.d_cutoff, dt);
                    let cutoff = self.params.min_cutoff + self.params.beta * dx.length();
                    Filtered { t, x: prev.x + (x - prev.x) * alpha(cutoff, dt), dx }
                }
                _ => Filtered { t, x, dx: DVec3::ZERO },
            };
            *j = Some(next.x);
            *st = Some(next);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::synthetic::human::{HumanPose, LegAngles, Proportions};
    use crate::robot::kinematics::{ArmAngles, UpperBody};

    const CAMERA: PinholeCamera = PinholeCamera { width: 640, height: 480, fov_deg: 60.0 };

    /// A standing adult (1.70 m) 2 m in front of a camera at 1.0 m, facing it.
    fn person(left: ArmAngles, right: ArmAngles) -> [DVec3; JOINTS] {
        let body = Proportions::from_height(1.70, &mut crate::rng::Rng::new(3));
        let pose = HumanPose {
            root: DVec3::new(0.1, body.pelvis_height, 0.0),
            yaw: 0.0,
            trunk_pitch: 0.0,
            trunk_roll: 0.0,
            head_pitch: 0.0,
            left_arm: left,
            right_arm: right,
            left_leg: LegAngles::default(),
            right_leg: LegAngles::default(),
        };
        // The camera at (0, 1, 2.5) looks along −z: its left is −x.
        pose.joints(&body).map(|p| DVec3::new(-p.x, p.y - 1.0, 2.5 - p.z))
    }

    /// What MediaPipe would report for that person: landmarks on the Kinect's joints (hips
    /// wider, the head's points around its centre), world about the hips, image by the pinhole.
    fn landmarks_of(k: &[DVec3; JOINTS], camera: &PinholeCamera) -> [Landmark; LANDMARKS] {
        use KinectJoint as K;
        let j = |x: K| k[x.index()];
        let mut world = [DVec3::ZERO; LANDMARKS];
        let side = (j(K::ShoulderLeft) - j(K::ShoulderRight)).normalize();
        let head = j(K::Head);
        world[0] = head + DVec3::new(0.0, -0.03, -0.09);
        for (i, eye) in world.iter_mut().enumerate().take(7).skip(1) {
            *eye = head + side * if i <= 3 { 0.03 } else { -0.03 } + DVec3::new(0.0, 0.01, -0.08);
        }
        world[7] = head + side * 0.075;
        world[8] = head - side * 0.075;
        world[9] = head + side * 0.02 + DVec3::new(0.0, -0.06, -0.08);
        world[10] = head - side * 0.02 + DVec3::new(0.0, -0.06, -0.08);
        for (l, r, kl, kr) in [
            (11, 12, K::ShoulderLeft, K::ShoulderRight),
            (13, 14, K::ElbowLeft, K::ElbowRight),
            (15, 16, K::WristLeft, K::WristRight),
            (17, 18, K::HandLeft, K::HandRight),
            (19, 20, K::HandTipLeft, K::HandTipRight),
            (21, 22, K::ThumbLeft, K::ThumbRight),
            (25, 26, K::KneeLeft, K::KneeRight),
            (27, 28, K::AnkleLeft, K::AnkleRight),
            (29, 30, K::AnkleLeft, K::AnkleRight),
            (31, 32, K::FootLeft, K::FootRight),
        ] {
            world[l] = j(kl);
            world[r] = j(kr);
        }
        world[23] = j(K::HipLeft) + side * 0.03;
        world[24] = j(K::HipRight) - side * 0.03;
        let f = camera.focal_px();
        let mid_hip = (world[23] + world[24]) / 2.0;
        world.map(|p| Landmark {
            // Kinect axes to MediaPipe's (x right, y down), about the hips.
            world: DVec3::new(-(p.x - mid_hip.x), -(p.y - mid_hip.y), p.z - mid_hip.z),
            image: [
                ((-p.x * f / p.z + camera.width as f64 / 2.0) / camera.width as f64) as f32,
                ((-p.y * f / p.z + camera.height as f64 / 2.0) / camera.height as f64) as f32,
            ],
            visibility: 0.99,
        })
    }

    fn arm(pitch: f64, roll: f64, yaw: f64, elbow: f64) -> ArmAngles {
        ArmAngles { shoulder_pitch: pitch, shoulder_roll: roll, elbow_yaw: yaw, elbow_roll: elbow }
    }

    fn angle_deg(a: DVec3, b: DVec3) -> f64 {
        a.normalize().dot(b.normalize()).clamp(-1.0, 1.0).acos().to_degrees()
    }

    fn as_body(joints: &[DVec3; JOINTS]) -> Body {
        let mut b = Body { body_type: None, joints: [Joint::default(); JOINTS] };
        for (j, p) in b.joints.iter_mut().zip(joints) {
            (j.x, j.y, j.z) = (p.x as f32, p.y as f32, p.z as f32);
        }
        b
    }

    #[test]
    fn poses_come_back_as_the_kinect_would_give_them() {
        let down_l = arm(1.5, 0.12, -1.2, -0.4);
        let down_r = arm(1.5, -0.12, 1.2, 0.4);
        let cases = [
            ("T-pose", arm(0.0, 1.4, 0.0, -0.05), arm(0.0, -1.4, 0.0, 0.05)),
            ("arms down", down_l, down_r),
            ("right hand raised for a handshake", down_l, arm(0.35, -0.15, 1.0, 0.9)),
        ];
        for (name, l, r) in cases {
            let kinect = person(l, r);
            let mapped = to_kinect(&landmarks_of(&kinect, &CAMERA), &CAMERA).expect("a person");
            let truth = UpperBody::from_body(&as_body(&kinect)).expect("tracked");
            let got = UpperBody::from_body(&mapped.to_body()).expect("every upper-body joint sent");
            for (k, (a, b)) in truth.bone_directions().iter().zip(got.bone_directions().iter()).enumerate() {
                let d = angle_deg(*a, *b);
                assert!(d < 15.0, "{name}: bone {k} off by {d:.1}°");
            }
            // Distance: the pinhole puts the shoulders where they are.
            let sl = mapped.joints[KinectJoint::ShoulderLeft.index()].unwrap();
            assert!((sl - kinect[KinectJoint::ShoulderLeft.index()]).length() < 0.1, "{name}: {sl}");
            assert!(!mapped.torso_inferred && !mapped.partial() && mapped.untracked == 0, "{name}");
        }
    }

    #[test]
    fn left_is_the_persons_left_and_up_is_up() {
        let kinect = person(arm(1.5, 0.12, -1.2, -0.4), arm(0.35, -0.15, 1.0, 0.9));
        let m = to_kinect(&landmarks_of(&kinect, &CAMERA), &CAMERA).unwrap();
        let at = |j: KinectJoint| m.joints[j.index()].unwrap();
        // Facing the camera, the person's right is the Kinect's +x; the head is up.
        assert!(at(KinectJoint::ShoulderRight).x > at(KinectJoint::ShoulderLeft).x);
        assert!(at(KinectJoint::Head).y > at(KinectJoint::SpineShoulder).y);
        assert!(at(KinectJoint::SpineShoulder).y > at(KinectJoint::SpineMid).y);
        assert!(at(KinectJoint::SpineMid).y > at(KinectJoint::SpineBase).y);
        // The raised right hand is above the lowered left one, nearer the camera.
        assert!(at(KinectJoint::WristRight).y > at(KinectJoint::WristLeft).y);
        assert!(at(KinectJoint::WristRight).z < at(KinectJoint::WristLeft).z);
    }

    #[test]
    fn the_distance_scales_with_the_field_of_view_and_stays_in_range() {
        let kinect = person(arm(1.5, 0.1, -1.2, -0.4), arm(1.5, -0.1, 1.2, 0.4));
        let lm = landmarks_of(&kinect, &CAMERA);
        let d60 = to_kinect(&lm, &CAMERA).unwrap().distance_m;
        let wider = PinholeCamera { fov_deg: 90.0, ..CAMERA };
        let d90 = to_kinect(&lm, &wider).unwrap().distance_m;
        // A wider lens at the same image: a shorter focal length, the person nearer.
        let ratio = wider.focal_px() / CAMERA.focal_px();
        assert!((d90 / d60 - ratio).abs() < 1e-9, "{d90} / {d60} vs {ratio}");
        assert!((d60 - kinect[KinectJoint::ShoulderLeft.index()].z).abs() < 0.1, "{d60}");
        for fov in [1.0, 179.0] {
            let d = to_kinect(&lm, &PinholeCamera { fov_deg: fov, ..CAMERA }).unwrap().distance_m;
            assert!((DISTANCE_RANGE_M.0..=DISTANCE_RANGE_M.1).contains(&d), "{fov}: {d}");
        }
    }

    #[test]
    fn unseen_landmarks_are_untracked_and_a_missing_shoulder_is_no_person() {
        let kinect = person(arm(1.5, 0.1, -1.2, -0.4), arm(1.5, -0.1, 1.2, 0.4));
        let mut lm = landmarks_of(&kinect, &CAMERA);
        // The legs below the image, the left wrist occluded, the right elbow unsure.
        for leg in &mut lm[25..=32] {
            leg.image[1] = 1.3;
        }
        lm[15].visibility = 0.05;
        lm[14].visibility = 0.3;
        let m = to_kinect(&lm, &CAMERA).unwrap();
        assert!(m.joints[KinectJoint::WristLeft.index()].is_none());
        assert!(m.joints[KinectJoint::KneeLeft.index()].is_none() && m.joints[KinectJoint::FootRight.index()].is_none());
        assert!(m.joints[KinectJoint::ElbowRight.index()].is_some());
        assert!(m.partial());
        // Knees, ankles, feet, the left wrist and the hand beyond it; the right elbow inferred.
        assert_eq!((m.inferred, m.untracked), (1, 8));
        let b = m.to_body();
        assert!(!b.joint(KinectJoint::WristLeft).is_tracked());
        // Hips out of view: the torso's base is still sent, and said to be inferred.
        lm[23].image[1] = 1.2;
        let m = to_kinect(&lm, &CAMERA).unwrap();
        assert!(m.torso_inferred && m.joints[KinectJoint::SpineBase.index()].is_some());
        lm[12].visibility = 0.0;
        assert!(to_kinect(&lm, &CAMERA).is_none());
    }

    #[test]
    fn the_filter_smooths_jitter_and_follows_motion() {
        let mut rng = crate::rng::Rng::new(9);
        let mut filter = BodyFilter::new(OneEuro::default());
        let (mut raw_sq, mut out_sq, mut n) = (0.0, 0.0, 0);
        let mut last = DVec3::ZERO;
        for k in 0..300 {
            let t = k as f64 / 30.0;
            // A still joint with 1 cm of noise, then moving at 1 m/s.
            let truth = if k < 150 { DVec3::new(0.0, 1.0, 2.0) } else { DVec3::new((k - 150) as f64 / 30.0, 1.0, 2.0) };
            let noisy = truth + DVec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.01;
            let mut joints = [None; JOINTS];
            joints[3] = Some(noisy);
            filter.apply(t, &mut joints);
            let got = joints[3].unwrap();
            if (30..150).contains(&k) {
                raw_sq += (noisy - truth).length_squared();
                out_sq += (got - truth).length_squared();
                n += 1;
            }
            last = got - truth;
        }
        let (raw, out) = ((raw_sq / n as f64).sqrt(), (out_sq / n as f64).sqrt());
        assert!(out < raw / 2.0, "jitter {raw:.4} → {out:.4}");
        // Moving at 1 m/s, it lags less than two frames' travel.
        assert!(last.x.abs() < 2.0 / 30.0, "{last}");
        // An untracked joint starts afresh.
        let mut joints = [None; JOINTS];
        filter.apply(10.0, &mut joints);
        joints[3] = Some(DVec3::new(5.0, 0.0, 0.0));
        filter.apply(10.1, &mut joints);
        assert_eq!(joints[3], Some(DVec3::new(5.0, 0.0, 0.0)));
    }
}
