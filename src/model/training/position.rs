//! The position term of L_G (beyond the paper): Pepper's forward kinematics on the network's
//! scaled angles, as tensors, so the generator can be trained on the joint positions that
//! S1–S3 score and not only on the angles.
//!
//! The angle MSE weighs every angle alike in the limits' scaling; a hand's place depends on
//! the shoulder far more than on the elbow's yaw, and on the elbow's yaw not at all when the
//! arm is straight. The chain is [`PepperAngles::forward_kinematics`]'s, with the paper's link
//! lengths (the metrics' chain); a unit test holds the two together.

use burn::tensor::Tensor;

use crate::robot::kinematics::Links;
use crate::robot::{ANGLES, PepperJoint};

/// The eight joints that move (the torso is the origin), each [B, n, 1] per coordinate, in
/// [`crate::robot::kinematics::PaperJoint`]'s order without the torso: spine shoulder, head,
/// left shoulder, elbow, wrist, right shoulder, elbow, wrist.
pub(super) struct Positions {
    pub joints: Vec<[Tensor<3>; 3]>,
}

/// The joint positions (metres, body frame: x right, y up, z back) of poses in the network's
/// scaled angles `poses` [B, n, 10] (each limit range mapped onto [−1, 1]).
pub(super) fn forward_kinematics(poses: Tensor<3>) -> Positions {
    let [b, n, r] = poses.dims();
    debug_assert_eq!(r, ANGLES, "the position term needs the angle encoding");
    let angle = |j: PepperJoint| {
        let (lo, hi) = j.limits();
        let i = j.index();
        poses.clone().slice([0..b, 0..n, i..i + 1]).mul_scalar((hi - lo) / 2.0).add_scalar((hi + lo) / 2.0)
    };
    let links = Links::PAPER;
    let hip = angle(PepperJoint::HipPitch);
    let head_lean = hip.clone() - angle(PepperJoint::HeadPitch);
    let zero = hip.zeros_like();
    let spine = [zero.clone(), hip.clone().cos().mul_scalar(links.trunk), hip.sin().mul_scalar(links.trunk)];
    let head = [
        spine[0].clone(),
        spine[1].clone() + head_lean.clone().cos().mul_scalar(links.head),
        spine[2].clone() + head_lean.sin().mul_scalar(links.head),
    ];
    let mut joints = vec![spine.clone(), head];
    for (side, first) in [(-1.0, PepperJoint::LShoulderPitch), (1.0, PepperJoint::RShoulderPitch)] {
        let base = first.index();
        let a = |k: usize| angle(PepperJoint::ALL[base + k]);
        let (upper, fore) = arm_directions(a(0), a(1), a(2), a(3));
        let shoulder = [spine[0].clone().add_scalar(side * links.shoulder), spine[1].clone(), spine[2].clone()];
        let elbow = along(&shoulder, &upper, links.upper_arm);
        let wrist = along(&elbow, &fore, links.forearm);
        joints.extend([shoulder, elbow, wrist]);
    }
    Positions { joints }
}

fn along(from: &[Tensor<3>; 3], direction: &[Tensor<3>; 3], length: f64) -> [Tensor<3>; 3] {
    std::array::from_fn(|k| from[k].clone() + direction[k].clone().mul_scalar(length))
}

/// Unit upper-arm and forearm directions in the body frame, as
/// [`crate::robot::kinematics::ArmAngles::directions`]: the shoulder turns by pitch about
/// NAOqi's Y, then roll about the pitched Z; the forearm leaves the elbow at the elbow roll,
/// turned about the upper arm by the elbow yaw.
fn arm_directions(pitch: Tensor<3>, roll: Tensor<3>, yaw: Tensor<3>, bend: Tensor<3>) -> ([Tensor<3>; 3], [Tensor<3>; 3]) {
    let (sp, cp) = (pitch.clone().sin(), pitch.cos());
    let (sr, cr) = (roll.clone().sin(), roll.cos());
    let (sb, cb) = (bend.clone().sin(), bend.cos());
    // The forearm in the shoulder's frame (NAOqi axes: X forward, Y left, Z up).
    let (lx, ly, lz) = (cb, sb.clone() * yaw.clone().cos(), sb * yaw.sin());
    // Rows of Ry(pitch)·Rz(roll).
    let rotate = |x: Tensor<3>, y: Tensor<3>, z: Tensor<3>| -> [Tensor<3>; 3] {
        [
            cp.clone() * cr.clone() * x.clone() - cp.clone() * sr.clone() * y.clone() + sp.clone() * z.clone(),
            sr.clone() * x.clone() + cr.clone() * y.clone(),
            sp.clone().neg() * cr.clone() * x + sp.clone() * sr.clone() * y + cp.clone() * z,
        ]
    };
    // R·X, written out: no rotation of a constant vector.
    let upper = [cp.clone() * cr.clone(), sr.clone(), sp.clone().neg() * cr.clone()];
    let fore = rotate(lx, ly, lz);
    (to_body(upper), to_body(fore))
}

/// NAOqi axes (X forward, Y left, Z up) → the body frame (x right, y up, z back).
fn to_body([x, y, z]: [Tensor<3>; 3]) -> [Tensor<3>; 3] {
    [y.neg(), z, x.neg()]
}

/// The mean squared distance per coordinate (m²) between the joint positions of two sets of
/// poses in the scaled angles, [B, n, 10] each, over the joints at `joints` (positions in
/// [`super::MOVING_JOINTS`]). With `windows`, a [B, 1, 1] weight per window (1 scored, 0 not),
/// the mean is still over all B windows: a window that is not scored adds zero.
pub(super) fn position_mse(generated: Tensor<3>, target: Tensor<3>, joints: &[usize], windows: Option<Tensor<3>>) -> Tensor<1> {
    assert!(!joints.is_empty(), "the position term scores at least one joint");
    let (a, b) = (forward_kinematics(generated), forward_kinematics(target));
    let mut sum: Option<Tensor<3>> = None;
    for (j, (p, q)) in a.joints.into_iter().zip(b.joints).enumerate() {
        if !joints.contains(&j) {
            continue;
        }
        for (x, y) in p.into_iter().zip(q) {
            let e = (x - y).square();
            sum = Some(match sum.take() {
                Some(s) => s + e,
                None => e,
            });
        }
    }
    let mut sum = sum.expect("a joint").div_scalar((3 * joints.len()) as f64);
    if let Some(w) = windows {
        sum = sum * w;
    }
    sum.mean()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::robot::PepperAngles;
    use burn::tensor::{Device, TensorData};

    fn tensor(rows: &[[f32; ANGLES]]) -> Tensor<3> {
        let v: Vec<f32> = rows.iter().flatten().copied().collect();
        Tensor::from_data(TensorData::new(v, [1, rows.len(), ANGLES]), &Device::flex())
    }

    fn values(t: &Tensor<3>) -> Vec<f32> {
        t.clone().into_data().iter::<f32>().collect()
    }

    #[test]
    fn the_tensor_chain_is_the_metrics_chain() {
        // Random poses anywhere in the limits: every joint where PepperAngles' own forward
        // kinematics puts it.
        let mut rng = Rng::new(5);
        let rows: Vec<[f32; ANGLES]> = (0..64).map(|_| std::array::from_fn(|_| rng.uniform(-1.0, 1.0) as f32)).collect();
        let fk = forward_kinematics(tensor(&rows));
        let moving = super::super::MOVING_JOINTS;
        assert_eq!(fk.joints.len(), moving.len());
        let got: Vec<[Vec<f32>; 3]> = fk.joints.iter().map(|j| std::array::from_fn(|k| values(&j[k]))).collect();
        for (t, row) in rows.iter().enumerate() {
            let want = PepperAngles::from_scaled(row).forward_kinematics();
            for (j, joint) in moving.iter().enumerate() {
                let p = want.get(*joint);
                for (k, w) in [p.x, p.y, p.z].into_iter().enumerate() {
                    let g = got[j][k][t] as f64;
                    assert!((g - w).abs() < 1e-5, "pose {t}, {joint:?} coordinate {k}: {g} against {w}");
                }
            }
        }
    }

    #[test]
    fn the_position_error_is_zero_for_the_same_poses_and_grows_with_the_shoulder() {
        let rest = PepperAngles::REST.scaled();
        let mut raised = rest;
        raised[PepperJoint::RShoulderPitch.index()] -= 0.2;
        let mut wrist_turned = rest;
        wrist_turned[PepperJoint::RElbowYaw.index()] -= 0.2;
        let all: Vec<usize> = (0..8).collect();
        let e = |a: [f32; ANGLES], b: [f32; ANGLES]| position_mse(tensor(&[a]), tensor(&[b]), &all, None).into_scalar::<f32>();
        assert!(e(rest, rest).abs() < 1e-12);
        // The same step in the scaled units moves the hand further at the shoulder than at the
        // elbow's yaw: what the angle MSE cannot tell.
        assert!(e(rest, raised) > 2.0 * e(rest, wrist_turned), "{} vs {}", e(rest, raised), e(rest, wrist_turned));
        assert!(e(rest, raised) > 0.0);
    }

    #[test]
    fn the_term_splits_over_joints_and_windows() {
        // Over joints it is the mean of each joint's own term; over windows, the terms of two
        // complementary masks add up to the unmasked term (a masked window counts zero, and
        // the mean stays over the whole batch).
        let mut rng = Rng::new(9);
        let mut random = |b: usize| {
            let v: Vec<f32> = (0..b * 5 * ANGLES).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
            Tensor::<3>::from_data(TensorData::new(v, [b, 5, ANGLES]), &Device::flex())
        };
        let (g, t) = (random(4), random(4));
        let value = |joints: &[usize], w: Option<[f32; 4]>| {
            let w = w.map(|w| Tensor::<3>::from_data(TensorData::new(w.to_vec(), [4, 1, 1]), &Device::flex()));
            position_mse(g.clone(), t.clone(), joints, w).into_scalar::<f32>() as f64
        };
        let all: Vec<usize> = (0..8).collect();
        let whole = value(&all, None);
        let by_joint: f64 = (0..8).map(|j| value(&[j], None)).sum::<f64>() / 8.0;
        assert!((whole - by_joint).abs() < 1e-6 * whole, "{whole} vs {by_joint}");
        let wrist = value(&[7], None);
        let halves = value(&[7], Some([1.0, 0.0, 1.0, 0.0])) + value(&[7], Some([0.0, 1.0, 0.0, 1.0]));
        assert!((wrist - halves).abs() < 1e-6 * wrist, "{wrist} vs {halves}");
        assert_eq!(value(&[7], Some([0.0; 4])), 0.0);
        assert!(value(&[7], Some([1.0, 0.0, 0.0, 0.0])) < wrist);
    }
}
