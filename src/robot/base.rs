//! Pepper's base: the omnidirectional wheels that let the robot step toward a hand its arm
//! cannot reach. A step stays in the floor plane and does not turn (the robot keeps facing the
//! user); it moves within a speed and an acceleration limit and comes to rest where it is sent,
//! without overshooting, as NAOqi's `ALMotion.move` does with its move configuration.
//!
//! Points are in the frame the robot started in (x right, y up, z back; it faces −z), which is
//! where the reach reads the user's hand (odometry keeps the robot's own readings there).

use glam::DVec3;

/// Top speed of a step (m/s): NAOqi's default `MaxVelXY` for Pepper as we read its move
/// configuration (0.35 m/s; not measured on a robot).
pub const MAX_SPEED_MPS: f64 = 0.35;
/// Top acceleration and deceleration (m/s²): the top of NAOqi's `MaxAccXY` range as we read it.
pub const MAX_ACCEL_MPS2: f64 = 0.55;
/// The farthest a reach takes the base from where the robot started (m): a step toward the
/// user, never a walk.
pub const MAX_TRAVEL_M: f64 = 0.5;

/// The floor-plane part of a vector.
fn flat(v: DVec3) -> DVec3 {
    DVec3::new(v.x, 0.0, v.z)
}

/// Where the base must stand (relative to where it started) so that `target` is within
/// `comfort` of the shoulder, the shortest move in the floor plane that does it; `shoulder` is
/// where the shoulder is with the base at its start. Zero when the target is already that
/// close. A target higher or lower than `comfort` from the shoulder is brought within `full`
/// (the stretched arm) instead, and one beyond even that gets the base under it. At most
/// [`MAX_TRAVEL_M`] long.
pub fn step_toward(target: DVec3, shoulder: DVec3, comfort: f64, full: f64) -> DVec3 {
    let d = target - shoulder;
    if d.length() <= comfort {
        return DVec3::ZERO;
    }
    let reach = if d.y.abs() < 0.95 * comfort { comfort } else { full.max(comfort) };
    let h = flat(d);
    let allowed = (reach * reach - d.y * d.y).max(0.0).sqrt();
    let len = h.length();
    if len <= allowed || len < 1e-12 {
        return DVec3::ZERO;
    }
    let step = h / len * (len - allowed);
    if step.length() > MAX_TRAVEL_M { step.normalize() * MAX_TRAVEL_M } else { step }
}

/// How close the base's centre may come to the user's body (floor plane, metres): Pepper's
/// base reaches about 0.25 m from its centre, a person's trunk about 0.15 m from the spine, and
/// 0.2 m are left between them.
pub const MIN_CLEARANCE_M: f64 = 0.6;

/// `step` shortened (along itself) so that the base, once there, keeps [`MIN_CLEARANCE_M`] from
/// `body` (the user's spine, in the frame the robot started in). A base already closer than
/// that does not step at all.
pub fn keep_clear(step: DVec3, body: DVec3) -> DVec3 {
    let body = flat(body);
    let clear = |k: f64| body.distance(step * k) >= MIN_CLEARANCE_M;
    if clear(1.0) {
        return step;
    }
    if !clear(0.0) {
        return DVec3::ZERO;
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if clear(mid) { lo = mid } else { hi = mid }
    }
    step * lo
}

/// Where the base is and how fast it moves (floor plane; y is always 0).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Base {
    pub offset: DVec3,
    pub velocity: DVec3,
}

impl Base {
    /// One step of `dt` seconds toward `goal` (floor plane): the speed stays within
    /// [`MAX_SPEED_MPS`] and changes by at most [`MAX_ACCEL_MPS2`]·dt, and it is never more
    /// than what still stops at the goal with that deceleration.
    pub fn step(&mut self, goal: DVec3, dt: f64) {
        // A goal that is not a place (from an untracked hand) sends the base home.
        let goal = if goal.is_finite() { flat(goal) } else { DVec3::ZERO };
        let e = goal - self.offset;
        let dist = e.length();
        let max_dv = MAX_ACCEL_MPS2 * dt;
        let speed = MAX_SPEED_MPS.min(braking_speed(dist, max_dv, dt));
        let wanted = if dist > 1e-12 { e / dist * speed } else { DVec3::ZERO };
        let dv = wanted - self.velocity;
        let dv = if dv.length() > max_dv { dv * (max_dv / dv.length()) } else { dv };
        self.velocity += dv;
        self.offset += self.velocity * dt;
        // Arrived (to rounding): at rest exactly there, so that "home" is exactly the start.
        if (self.offset - goal).length() < 1e-9 && self.velocity.length() <= max_dv {
            self.offset = goal;
            self.velocity = DVec3::ZERO;
        }
        if self.offset.length() > MAX_TRAVEL_M {
            self.offset = self.offset.normalize() * MAX_TRAVEL_M;
        }
    }

    pub fn is_at_rest_at_start(&self) -> bool {
        self.offset == DVec3::ZERO && self.velocity == DVec3::ZERO
    }
}

/// The fastest speed for this step from which `dist` is covered exactly and the base is at rest
/// at its end, slowing by `max_dv` per step of `dt`: the discrete √(2ad). With m whole steps of
/// braking after this one, dt·Σᵢ₌₀..ₘ (v − i·max_dv) = dist; the m whose v lies in
/// [m·max_dv, (m+1)·max_dv) is the one. Taking it every step lands on the goal.
fn braking_speed(dist: f64, max_dv: f64, dt: f64) -> f64 {
    let mut m = 0.0f64;
    loop {
        let v = (dist / dt + max_dv * m * (m + 1.0) * 0.5) / (m + 1.0);
        if v < (m + 1.0) * max_dv || m > 1e6 {
            return v.max(m * max_dv);
        }
        m += 1.0;
    }
}

/// Largest speed (m/s) and acceleration (m/s²) of a base path sampled every `dt` seconds
/// (starting and ending at rest is not assumed).
pub fn speed_and_acceleration(path: &[DVec3], dt: f64) -> (f64, f64) {
    let v: Vec<DVec3> = path.windows(2).map(|w| (w[1] - w[0]) / dt).collect();
    let speed = v.iter().map(|v| v.length()).fold(0.0, f64::max);
    // The first step starts from rest.
    let accel = std::iter::once(v.first().map_or(0.0, |v| v.length() / dt))
        .chain(v.windows(2).map(|w| (w[1] - w[0]).length() / dt))
        .fold(0.0, f64::max);
    (speed, accel)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_target_in_reach_needs_no_step_and_one_beyond_it_the_shortest() {
        let s = DVec3::new(0.15, 0.3, 0.06);
        assert_eq!(step_toward(s + DVec3::new(0.0, 0.0, -0.3), s, 0.32, 0.35), DVec3::ZERO);
        // 0.6 m straight ahead at shoulder height: 0.28 m forward.
        let b = step_toward(s + DVec3::new(0.0, 0.0, -0.6), s, 0.32, 0.35);
        assert!((b - DVec3::new(0.0, 0.0, -0.28)).length() < 1e-12, "{b}");
        // Ahead and below: the horizontal part shrinks to what the height leaves.
        let t = s + DVec3::new(0.3, -0.2, -0.4);
        let b = step_toward(t, s, 0.32, 0.35);
        assert!(((t - (s + b)).length() - 0.32).abs() < 1e-9 && b.y == 0.0);
        // High above the shoulder: within the stretched arm; higher than that: right under it.
        let high = s + DVec3::new(0.3, 0.31, -0.4);
        assert!(((high - (s + step_toward(high, s, 0.32, 0.35))).length() - 0.35).abs() < 1e-9);
        let above = s + DVec3::new(0.3, 0.4, -0.2);
        assert!((step_toward(above, s, 0.32, 0.35) - DVec3::new(0.3, 0.0, -0.2)).length() < 1e-12);
        assert!(b.normalize().dot(flat(t - s).normalize()) > 1.0 - 1e-12, "toward the target");
        // Never farther than a step.
        assert!((step_toward(s + DVec3::new(0.0, 0.0, -3.0), s, 0.32, 0.35).length() - MAX_TRAVEL_M).abs() < 1e-12);
    }

    #[test]
    fn a_step_keeps_clear_of_the_users_body() {
        let body = DVec3::new(0.1, 0.4, -1.0);
        // Short of it: unchanged.
        let short = DVec3::new(0.0, 0.0, -0.3);
        assert_eq!(keep_clear(short, body), short);
        // Too far: cut to the clearance, along the same line.
        let long = DVec3::new(0.05, 0.0, -0.6);
        let cut = keep_clear(long, body);
        assert!((flat(body).distance(cut) - MIN_CLEARANCE_M).abs() < 1e-6, "{cut}");
        assert!(cut.normalize().dot(long.normalize()) > 1.0 - 1e-12 && cut.length() < long.length());
        // Already too close: no step.
        assert_eq!(keep_clear(long, DVec3::new(0.0, 0.0, -0.5)), DVec3::ZERO);
    }

    #[test]
    fn the_base_arrives_without_overshoot_within_its_speed_and_acceleration() {
        for goal in [DVec3::new(0.0, 0.0, -0.3), DVec3::new(0.2, 0.0, -0.1), DVec3::new(-0.02, 0.0, 0.01), DVec3::new(0.35, 0.0, -0.35)] {
            let mut b = Base::default();
            let mut path = vec![b.offset];
            for _ in 0..60 {
                b.step(goal, 0.1);
                path.push(b.offset);
                // Never past the goal along the way to it.
                assert!(b.offset.dot(goal.normalize()) <= goal.length() + 1e-9, "{goal}: {}", b.offset);
            }
            assert!((b.offset - goal).length() < 1e-6 && b.velocity.length() < 1e-6, "{goal}: {b:?}");
            let (v, a) = speed_and_acceleration(&path, 0.1);
            assert!(v <= MAX_SPEED_MPS + 1e-9 && a <= MAX_ACCEL_MPS2 + 1e-9, "{goal}: {v} m/s, {a} m/s²");
        }
        // Sent back while moving: it brakes, then returns, within the same limits.
        let mut b = Base::default();
        let mut path = vec![b.offset];
        for i in 0..80 {
            b.step(if i < 8 { DVec3::new(0.0, 0.0, -0.4) } else { DVec3::ZERO }, 0.1);
            path.push(b.offset);
        }
        let (v, a) = speed_and_acceleration(&path, 0.1);
        assert!(v <= MAX_SPEED_MPS + 1e-9 && a <= MAX_ACCEL_MPS2 + 1e-9, "{v} {a}");
        assert!(b.offset.length() < 1e-6);
    }
}
