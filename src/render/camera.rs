//! The viewport's orbit camera: yaw and pitch about a target, a distance, and pan.

use glam::{Mat4, Vec3};

/// An orbit camera looking at `target`. Yaw 0 looks along −z (from behind the robot, which
/// faces −z); pitch > 0 looks down.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCamera {
    pub target: Vec3,
    pub yaw: f32,
    pub pitch: f32,
    pub distance: f32,
    /// Vertical field of view, radians.
    pub fov_y: f32,
}

impl Default for OrbitCamera {
    /// Three-quarter view from the robot's left, a little in front of it, so that the robot, the
    /// user in front of it and the floor between them are all in view.
    fn default() -> Self {
        OrbitCamera { target: Vec3::new(0.0, 0.15, -0.8), yaw: 1.95, pitch: 0.22, distance: 4.3, fov_y: 0.75 }
    }
}

impl OrbitCamera {
    pub const MIN_DISTANCE: f32 = 0.3;
    pub const MAX_DISTANCE: f32 = 30.0;

    pub fn eye(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        self.target + Vec3::new(-sy * cp, sp, cy * cp) * self.distance
    }

    /// World → clip space (wgpu conventions: depth 0..1).
    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        let view = glam::camera::rh::view::look_at_mat4(self.eye(), self.target, Vec3::Y);
        let proj = glam::camera::rh::proj::directx::perspective(self.fov_y, aspect.max(1e-3), 0.05, 100.0);
        proj * view
    }

    /// Orbits by a drag of (dx, dy) points.
    pub fn orbit(&mut self, dx: f32, dy: f32) {
        self.yaw += dx * 0.008;
        self.pitch = (self.pitch + dy * 0.008).clamp(-1.45, 1.45);
    }

    /// Moves the target in the view plane by a drag of (dx, dy) points of a view `height` tall.
    pub fn pan(&mut self, dx: f32, dy: f32, height: f32) {
        let forward = (self.target - self.eye()).normalize();
        let right = forward.cross(Vec3::Y).normalize_or_zero();
        let up = right.cross(forward);
        let per_point = 2.0 * self.distance * (self.fov_y * 0.5).tan() / height.max(1.0);
        self.target += (-right * dx + up * dy) * per_point;
    }

    /// Zooms by `steps` (positive = closer), geometrically.
    pub fn zoom(&mut self, steps: f32) {
        self.distance = (self.distance * (-steps * 0.1).exp()).clamp(Self::MIN_DISTANCE, Self::MAX_DISTANCE);
    }

    /// A camera from (`yaw`, `pitch`) that shows the box `lo`..`hi` whole in a view of
    /// `aspect` (width / height).
    pub fn framing(lo: Vec3, hi: Vec3, yaw: f32, pitch: f32, aspect: f32, fov_y: f32) -> OrbitCamera {
        let base = OrbitCamera { target: (lo + hi) * 0.5, yaw, pitch, distance: 1.0, fov_y };
        // The box's half extents along the camera's right, up and forward axes.
        let forward = (base.target - base.eye()).normalize();
        let right = forward.cross(Vec3::Y).normalize_or_zero();
        let up = right.cross(forward);
        let half = (hi - lo) * 0.5;
        let extent = |axis: Vec3| half.x * axis.x.abs() + half.y * axis.y.abs() + half.z * axis.z.abs();
        let tan_v = (base.fov_y * 0.5).tan();
        let tan_h = tan_v * aspect.max(0.1);
        let distance = (extent(right) / tan_h).max(extent(up) / tan_v) * 1.08 + extent(forward);
        OrbitCamera { distance: distance.clamp(Self::MIN_DISTANCE, Self::MAX_DISTANCE), ..base }
    }

    /// The filmstrip's camera: from the front, a little above, with a narrow field of view so
    /// that the rows stay nearly flat; a strip too long to fit within [`Self::MAX_DISTANCE`]
    /// at that view widens it until the whole strip fits.
    pub fn filmstrip(lo: Vec3, hi: Vec3, aspect: f32) -> OrbitCamera {
        let mut camera = OrbitCamera::framing(lo, hi, std::f32::consts::PI, 0.22, aspect, 0.3);
        for fov in [0.4, 0.55, 0.7, 0.9, 1.1] {
            if camera.distance < Self::MAX_DISTANCE {
                break;
            }
            camera = OrbitCamera::framing(lo, hi, std::f32::consts::PI, 0.22, aspect, fov);
        }
        camera
    }

    /// The live handshake's camera: from the robot's right (the side of the hand it shakes
    /// with), a little toward its front and from above, so that the robot's hand, the user's and the target
    /// between the two bodies are seen apart rather than against either body; framed on
    /// `lo`..`hi` (the robot, the user and the target).
    pub fn handshake(lo: Vec3, hi: Vec3, aspect: f32) -> OrbitCamera {
        OrbitCamera::framing(lo, hi, -1.77, 0.18, aspect, 0.75)
    }

    /// The ray (origin on the near plane, unit direction) through pixel (`x`, `y`) of a
    /// `width` × `height` image: for picking and dragging things in the view.
    pub fn ray(&self, x: f32, y: f32, width: f32, height: f32) -> (Vec3, Vec3) {
        let inv = self.view_proj(width / height).inverse();
        let (nx, ny) = (x / width * 2.0 - 1.0, 1.0 - y / height * 2.0);
        let near = inv.project_point3(Vec3::new(nx, ny, 0.0));
        let far = inv.project_point3(Vec3::new(nx, ny, 1.0));
        (near, (far - near).normalize_or_zero())
    }

    /// Where a world point lands in a `width` × `height` image (pixels, y down), if in front.
    pub fn project(&self, p: Vec3, width: f32, height: f32) -> Option<[f32; 2]> {
        let c = self.view_proj(width / height) * p.extend(1.0);
        (c.w > 1e-6).then(|| [(c.x / c.w * 0.5 + 0.5) * width, (0.5 - c.y / c.w * 0.5) * height])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_projects_to_the_centre_whatever_the_orbit() {
        let mut cam = OrbitCamera::default();
        for _ in 0..20 {
            cam.orbit(37.0, -11.0);
            cam.zoom(0.7);
            let [x, y] = cam.project(cam.target, 640.0, 480.0).unwrap();
            assert!((x - 320.0).abs() < 1e-2 && (y - 240.0).abs() < 1e-2, "{x} {y}");
            assert!((-1.45..=1.45).contains(&cam.pitch));
            assert!((OrbitCamera::MIN_DISTANCE..=OrbitCamera::MAX_DISTANCE).contains(&cam.distance));
        }
    }

    #[test]
    fn dragging_right_moves_the_scene_right_on_screen() {
        let mut cam = OrbitCamera::default();
        let p = Vec3::ZERO;
        let before = cam.project(p, 800.0, 600.0).unwrap();
        cam.pan(50.0, 0.0, 600.0);
        let after = cam.project(p, 800.0, 600.0).unwrap();
        assert!((after[0] - before[0] - 50.0).abs() < 5.0, "{before:?} → {after:?}");
    }

    #[test]
    fn a_framed_box_is_inside_the_image() {
        let (lo, hi) = (Vec3::new(-3.0, -0.6, -1.5), Vec3::new(3.0, 0.6, 0.2));
        let cam = OrbitCamera::framing(lo, hi, std::f32::consts::PI, 0.2, 16.0 / 9.0, 0.75);
        for x in [lo.x, hi.x] {
            for y in [lo.y, hi.y] {
                for z in [lo.z, hi.z] {
                    let [u, v] = cam.project(Vec3::new(x, y, z), 1600.0, 900.0).unwrap();
                    assert!((0.0..=1600.0).contains(&u) && (0.0..=900.0).contains(&v), "{u} {v}");
                }
            }
        }
    }

    /// Robot at the origin facing −z, the user 1.1 m in front, the two right hands meeting
    /// half-way at 1 m: from the handshake camera the hands are in view, clear of both torsos
    /// on screen, and the target is not hidden behind either body.
    #[test]
    fn the_handshake_camera_shows_the_hands_apart_from_the_bodies() {
        let (w, h) = (900.0, 600.0);
        let robot_torso = Vec3::new(0.0, 0.0, 0.0);
        let user_torso = Vec3::new(0.0, 0.35, -1.1);
        let target = Vec3::new(0.2, 0.05, -0.5);
        let robot_hand = Vec3::new(0.18, 0.02, -0.4);
        let (lo, hi) = (Vec3::new(-0.35, -0.85, -1.3), Vec3::new(0.4, 0.9, 0.2));
        let cam = OrbitCamera::handshake(lo, hi, w / h);
        let at = |p: Vec3| cam.project(p, w, h).unwrap();
        for p in [robot_torso, user_torso, target, robot_hand] {
            let [u, v] = at(p);
            assert!((0.0..=w).contains(&u) && (0.0..=h).contains(&v), "{p} at {u} {v}");
        }
        // Horizontally the hands sit between the two torsos, each torso well away.
        let [rt, ut, tg, rh] = [robot_torso, user_torso, target, robot_hand].map(|p| at(p)[0]);
        let (left, right) = (rt.min(ut), rt.max(ut));
        eprintln!("torsos at {rt:.0} and {ut:.0}, target at {tg:.0}, robot's hand at {rh:.0} of {w}");
        assert!(right - left > 0.2 * w, "the bodies are seen apart: {rt} {ut}");
        for x in [tg, rh] {
            assert!(x > left + 0.05 * w && x < right - 0.05 * w, "a hand at {x} between {left} and {right}");
        }
    }

    #[test]
    fn the_ray_through_a_projected_point_passes_through_it() {
        let cam = OrbitCamera::default();
        for p in [Vec3::new(0.2, 0.3, -1.0), Vec3::new(-0.5, -0.4, 0.3), cam.target] {
            let [u, v] = cam.project(p, 800.0, 600.0).unwrap();
            let (o, d) = cam.ray(u, v, 800.0, 600.0);
            let off = (p - o) - d * (p - o).dot(d);
            assert!(off.length() < 1e-3, "{p}: {off}");
        }
    }

    #[test]
    fn up_is_up_on_screen() {
        let cam = OrbitCamera::default();
        let low = cam.project(Vec3::new(0.0, -0.5, 0.0), 800.0, 600.0).unwrap();
        let high = cam.project(Vec3::new(0.0, 0.5, 0.0), 800.0, 600.0).unwrap();
        assert!(high[1] < low[1]);
    }
}
