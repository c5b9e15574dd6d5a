//! The offscreen viewport on the software Vulkan device: stored snapshots of a fixed sample and
//! frame, checks that the comparison catches a missing or moved figure, FXAA's smoothing, and
//! `behave render`.
//!
//! Snapshot tolerance: a pixel differs when any channel differs by more than 24 of 255; a
//! snapshot fails when more than 0.1 % of its pixels differ. Generated and compared on lavapipe
//! (other renderers differ by a few pixels); `UPDATE_SNAPSHOTS=1` rewrites them.

use std::path::{Path, PathBuf};
use std::process::Command;

use behave::data::Dataset;
use behave::generate::Behaviour;
use behave::inspect::Shown;
use behave::render::scene::{BodyStyle, Layout, ViewOptions};
use behave::render::{Antialiasing, OrbitCamera, Renderer};
use behave::robot::PepperAngles;

use crate::support::{blue, orange, read_png, skip_without, teal};

const CHANNEL_TOLERANCE: u8 = 24;
const MAX_DIFFERING: f64 = 0.001;
const SIZE: [u32; 2] = [480, 320];
const SAMPLE: &str = "P003A005S001";

fn renderer() -> Option<Renderer> {
    match Renderer::headless() {
        Ok(r) => Some(r),
        Err(e) => {
            skip_without("BEHAVE_REQUIRE_GPU", &e.to_string());
            None
        }
    }
}

fn snapshot_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots").join(format!("{name}.png"))
}

/// Share of pixels that differ by more than the channel tolerance.
fn differing(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    let n = a.chunks(4).zip(b.chunks(4)).filter(|(p, q)| p.iter().zip(*q).any(|(x, y)| x.abs_diff(*y) > CHANNEL_TOLERANCE)).count();
    n as f64 / (a.len() / 4) as f64
}

fn check_snapshot(name: &str, rgba: &[u8], size: [u32; 2]) {
    let path = snapshot_path(name);
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        behave::render::write_png(&path, rgba, size).unwrap();
        eprintln!("wrote {}", path.display());
        return;
    }
    // A missing snapshot is a failure: writing it here would pass whatever was drawn.
    if !path.exists() {
        let new = path.with_extension("new.png");
        behave::render::write_png(&new, rgba, size).unwrap();
        panic!("{name}: no stored snapshot {}; look at {} and, if it is right, run with UPDATE_SNAPSHOTS=1", path.display(), new.display());
    }
    let (want, want_size) = read_png(&path);
    assert_eq!(want_size, size, "{name}: size");
    let d = differing(&want, rgba);
    if d > MAX_DIFFERING {
        let failed = path.with_extension("new.png");
        behave::render::write_png(&failed, rgba, size).unwrap();
        panic!("{name}: {:.2} % of pixels differ (tolerance {:.2} %); see {}", d * 100.0, MAX_DIFFERING * 100.0, failed.display());
    }
}

struct Fixture {
    user: Vec<Option<behave::data::placement::UserSkeleton>>,
    ground_truth: Behaviour,
    generated: Behaviour,
    frame: usize,
}

/// The sample's user and ground truth, and as "generated" a fixed, known behaviour (the ground
/// truth with the right arm raised), so snapshots do not depend on the network's numbers.
fn fixture() -> Fixture {
    let data = Dataset::open(Some(std::path::Path::new("embedded:paper"))).unwrap();
    let i = data.find(SAMPLE.parse().unwrap()).unwrap();
    let f = &data.samples[i].features;
    let ground_truth = Behaviour::ground_truth(f);
    let generated = Behaviour::from_raw_angles(f.robot.iter().map(|a| {
        let mut a = *a;
        a.set(behave::robot::PepperJoint::RShoulderPitch, -0.4);
        a
    }));
    let frame = behave::metrics::key_pose(&ground_truth.positions).unwrap();
    Fixture { user: behave::data::placement::user_frames(&data, i, ground_truth.len()).unwrap(), ground_truth, generated, frame }
}

fn draw(r: &mut Renderer, shown: &Shown<'_>, frame: usize, opts: &ViewOptions, filmstrip: bool) -> Vec<u8> {
    let scene = shown.scene(frame, opts, filmstrip);
    let camera = match (filmstrip, scene.bounds()) {
        (true, Some((lo, hi))) => OrbitCamera::filmstrip(lo, hi, SIZE[0] as f32 / SIZE[1] as f32),
        // Framed close so that every figure covers many pixels.
        (false, Some((lo, hi))) => {
            let d = OrbitCamera::default();
            OrbitCamera::framing(lo, hi, d.yaw, d.pitch, SIZE[0] as f32 / SIZE[1] as f32, d.fov_y)
        }
        _ => OrbitCamera::default(),
    };
    r.render(&scene, &camera, SIZE);
    r.read_rgba().unwrap().0
}

#[test]
fn viewport_snapshots_of_a_fixed_sample_and_frame() {
    let Some(mut r) = renderer() else { return };
    let fx = fixture();
    let shown = Shown {
        user: &fx.user,
        ground_truth: &fx.ground_truth,
        generated: Some(&fx.generated),
        draws: &[],
        solid: 0,
        key_gt: Some(fx.frame),
        key_gen: None,
        checkpoint_b: None,
    };
    let cases = [
        ("viewport-overlay-pepper", ViewOptions::default(), false),
        ("viewport-side-by-side-stick", ViewOptions { layout: Layout::SideBySide, style: BodyStyle::Stick, ..Default::default() }, false),
        ("viewport-filmstrip", ViewOptions::default(), true),
    ];
    for (name, opts, film) in cases {
        let rgba = draw(&mut r, &shown, fx.frame, &opts, film);
        assert!(blue(&rgba) > 300, "{name}: the user is drawn ({} blue pixels)", blue(&rgba));
        assert!(orange(&rgba) > 300, "{name}: the generated pose is drawn ({} orange pixels)", orange(&rgba));
        // Overlaid, the ground truth stays visible beside the generated pose (its own hue).
        assert!(teal(&rgba) > 150, "{name}: the ground truth is visible ({} teal pixels)", teal(&rgba));
        check_snapshot(name, &rgba, SIZE);
    }
}

#[test]
fn the_snapshot_comparison_catches_a_missing_or_moved_figure() {
    let Some(mut r) = renderer() else { return };
    let fx = fixture();
    let shown = Shown {
        user: &fx.user,
        ground_truth: &fx.ground_truth,
        generated: Some(&fx.generated),
        draws: &[],
        solid: 0,
        key_gt: Some(fx.frame),
        key_gen: None,
        checkpoint_b: None,
    };
    let opts = ViewOptions { layout: Layout::SideBySide, style: BodyStyle::Stick, ..Default::default() };
    let reference = draw(&mut r, &shown, fx.frame, &opts, false);
    // Each figure missing in turn.
    for (what, o) in [
        ("user", ViewOptions { show_user: false, ..opts }),
        ("ground truth", ViewOptions { show_ground_truth: false, ..opts }),
        ("generated", ViewOptions { show_generated: false, ..opts }),
    ] {
        let d = differing(&reference, &draw(&mut r, &shown, fx.frame, &o, false));
        assert!(d > MAX_DIFFERING, "without the {what} only {:.3} % differ", d * 100.0);
    }
    // The generated arm in another place.
    let other = Behaviour::from_raw_angles(fx.generated.angles.iter().map(|a| {
        let mut a = *a;
        a.set(behave::robot::PepperJoint::RShoulderPitch, 1.0);
        a
    }));
    let moved = Shown { generated: Some(&other), ..shown };
    let d = differing(&reference, &draw(&mut r, &moved, fx.frame, &opts, false));
    assert!(d > MAX_DIFFERING, "a moved arm changes only {:.3} %", d * 100.0);
    // And the same thing twice is the same picture.
    assert_eq!(differing(&reference, &draw(&mut r, &shown, fx.frame, &opts, false)), 0.0);
}

/// Luma (0–255) of every pixel.
fn luma(rgba: &[u8]) -> Vec<f64> {
    rgba.chunks(4).map(|p| 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64).collect()
}

/// Total variation of the luma: the sum of |differences| between neighbouring pixels, which
/// staircase edges raise and smoothing lowers.
fn total_variation(l: &[f64], [w, h]: [u32; 2]) -> f64 {
    let (w, h) = (w as usize, h as usize);
    let mut t = 0.0;
    for y in 0..h - 1 {
        for x in 0..w - 1 {
            t += (l[y * w + x + 1] - l[y * w + x]).abs() + (l[(y + 1) * w + x] - l[y * w + x]).abs();
        }
    }
    t
}

/// The largest luma difference in each pixel's 3×3 neighbourhood.
fn local_contrast(l: &[f64], [w, h]: [u32; 2]) -> Vec<f64> {
    let (w, h) = (w as i64, h as i64);
    (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| {
            let around =
                (-1..=1).flat_map(|dy| (-1..=1).map(move |dx| (x + dx, y + dy))).filter(|(x, y)| (0..w).contains(x) && (0..h).contains(y));
            let values: Vec<f64> = around.map(|(x, y)| l[(y * w + x) as usize]).collect();
            values.iter().cloned().fold(f64::MIN, f64::max) - values.iter().cloned().fold(f64::MAX, f64::min)
        })
        .collect()
}

#[test]
fn fxaa_smooths_the_edges_only_and_keeps_the_figures() {
    let Some(mut msaa) = renderer() else { return };
    let (mut off, mut fxaa) = (Renderer::headless_with(Antialiasing::Off).unwrap(), Renderer::headless_with(Antialiasing::Fxaa).unwrap());
    assert_eq!(
        (off.antialiasing(), fxaa.antialiasing(), msaa.antialiasing()),
        (Antialiasing::Off, Antialiasing::Fxaa, Antialiasing::Msaa4)
    );
    let fx = fixture();
    let shown = Shown {
        user: &fx.user,
        ground_truth: &fx.ground_truth,
        generated: Some(&fx.generated),
        draws: &[],
        solid: 0,
        key_gt: Some(fx.frame),
        key_gen: None,
        checkpoint_b: None,
    };
    let stick = ViewOptions { layout: Layout::SideBySide, style: BodyStyle::Stick, ..Default::default() };
    for (name, opts) in [("pepper", ViewOptions::default()), ("stick", stick)] {
        let (hard, soft, reference) = (
            draw(&mut off, &shown, fx.frame, &opts, false),
            draw(&mut fxaa, &shown, fx.frame, &opts, false),
            draw(&mut msaa, &shown, fx.frame, &opts, false),
        );
        let changed = differing(&hard, &soft);
        assert!(changed > 0.002 && changed < 0.08, "{name}: FXAA changed {:.2} % of the pixels", changed * 100.0);
        // Smoother, as multisampling is (the measure's sanity check).
        let (l_hard, l_soft) = (luma(&hard), luma(&soft));
        let tv = |l: &[f64]| total_variation(l, SIZE);
        assert!(tv(&luma(&reference)) < tv(&l_hard), "{name}: multisampling lowers the total variation");
        assert!(tv(&l_soft) < 0.97 * tv(&l_hard), "{name}: total variation {:.0} without FXAA, {:.0} with", tv(&l_hard), tv(&l_soft));
        // Only at edges: every pixel it changed had contrast around it (FXAA's own test is
        // 0.03 of full scale, 7.7 in luma).
        let contrast = local_contrast(&l_hard, SIZE);
        let flat_changed = l_hard.iter().zip(&l_soft).zip(&contrast).filter(|((a, b), c)| (*a - *b).abs() > 1.5 && **c < 5.0).count();
        assert_eq!(flat_changed, 0, "{name}: FXAA changed {flat_changed} pixels away from any edge");
        // Every figure is still drawn (thin bones blended into the background widen a little).
        for (what, count) in [("blue", blue as fn(&[u8]) -> usize), ("orange", orange)] {
            let (a, b) = (count(&hard) as f64, count(&soft) as f64);
            assert!((a - b).abs() < 0.25 * a, "{name}: {what} pixels {a} without FXAA, {b} with");
        }
    }
}

#[test]
fn depth_hides_what_is_behind() {
    let Some(mut r) = renderer() else { return };
    // A big orange ball in front of a big blue one, seen from behind the robot: all orange.
    let mut scene = behave::render::Scene::default();
    let cam = OrbitCamera { target: glam::Vec3::ZERO, yaw: 0.0, pitch: 0.0, distance: 3.0, ..OrbitCamera::default() };
    scene.ball(glam::Vec3::new(0.0, 0.0, -0.5), 0.5, [0.1, 0.2, 0.9, 1.0]);
    scene.ball(glam::Vec3::new(0.0, 0.0, 0.5), 0.4, [0.95, 0.45, 0.08, 1.0]);
    r.render(&scene, &cam, [64, 64]);
    let (rgba, _) = r.read_rgba().unwrap();
    let centre = &rgba[(32 * 64 + 32) * 4..(32 * 64 + 32) * 4 + 4];
    assert!(centre[0] > centre[2], "the nearer (orange) ball covers the farther: {centre:?}");
    // Drawn the other way round, the same.
    let swapped = behave::render::Scene { ellipsoids: scene.ellipsoids.iter().rev().copied().collect(), ..Default::default() };
    r.render(&swapped, &cam, [64, 64]);
    let (rgba2, _) = r.read_rgba().unwrap();
    assert_eq!(&rgba2[(32 * 64 + 32) * 4..(32 * 64 + 32) * 4 + 4], centre);
    let _ = PepperAngles::REST;
}

#[test]
fn behave_render_writes_a_png_of_the_asked_size_with_the_figures() {
    if renderer().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frame.png");
    let o = Command::new(env!("CARGO_BIN_EXE_behave"))
        .args(["render", "--sample", SAMPLE, "--size", "400x240", "--layout", "side-by-side", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (rgba, size) = read_png(&out);
    assert_eq!(size, [400, 240]);
    assert!(blue(&rgba) > 200 && orange(&rgba) > 200, "blue {} orange {}", blue(&rgba), orange(&rgba));
    let film = dir.path().join("film.png");
    let o = Command::new(env!("CARGO_BIN_EXE_behave"))
        .args(["render", "--sample", SAMPLE, "--filmstrip", "--size", "640x200", "--out", film.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(read_png(&film).1, [640, 200]);
    // Bad input: one line naming the problem, no file.
    let bad = dir.path().join("bad.png");
    for args in [
        vec!["render", "--sample", "P999A005S001", "--out", bad.to_str().unwrap()],
        vec!["render", "--sample", SAMPLE, "--frame", "100000", "--out", bad.to_str().unwrap()],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_behave")).args(&args).output().unwrap();
        assert!(!o.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(!bad.exists());
    }
    let o = Command::new(env!("CARGO_BIN_EXE_behave"))
        .args(["render", "--sample", SAMPLE, "--size", "12x12", "--out", bad.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("16 to 8192"));
    assert!(!bad.exists());
}

/// The filmstrip of a long sample (P001A001S001, 12.5 s: 27 poses) framed as the viewport frames
/// it: every figure inside the image, the users' row above the robots' row (the paper's Fig. 5),
/// and a snapshot of it.
#[test]
fn a_long_filmstrip_fits_the_view_with_the_users_above_the_robots() {
    let data = Dataset::open(Some(std::path::Path::new("embedded:paper"))).unwrap();
    let i = data.find("P001A001S001".parse().unwrap()).unwrap();
    let f = &data.samples[i].features;
    let ground_truth = Behaviour::ground_truth(f);
    let user = behave::data::placement::user_frames(&data, i, ground_truth.len()).unwrap();
    let key = behave::metrics::key_pose(&ground_truth.positions).ok();
    let shown = Shown {
        user: &user,
        ground_truth: &ground_truth,
        generated: Some(&ground_truth),
        draws: &[],
        solid: 0,
        key_gt: key,
        key_gen: key,
        checkpoint_b: None,
    };
    assert!(shown.filmstrip_frames().len() >= 25);
    let opts = ViewOptions::default();
    let scene = shown.scene(0, &opts, true);
    let (lo, hi) = scene.bounds().unwrap();
    for size in [SIZE, [1100, 620]] {
        let camera = OrbitCamera::filmstrip(lo, hi, size[0] as f32 / size[1] as f32);
        for p in scene.frustums.iter().flat_map(|p| [p.a, p.b]).chain(scene.ellipsoids.iter().map(|p| p.a)) {
            let [u, v] = camera.project(p, size[0] as f32, size[1] as f32).expect("in front of the camera");
            assert!((0.0..=size[0] as f32).contains(&u) && (0.0..=size[1] as f32).contains(&v), "{p} lands at ({u}, {v}) outside {size:?}");
        }
    }
    let user_color = behave::render::scene::colors::USER;
    let is_user = |p: &&behave::render::scene::Prim| p.color[..3] == user_color[..3];
    let is_robot = |p: &&behave::render::scene::Prim| p.color[..3] != user_color[..3] && p.color != behave::render::scene::colors::GRID;
    // 27 poses wrap into two bands; in each, the users' row stands above the robots' rows.
    let n = shown.filmstrip_frames().len();
    let rows = behave::render::scene::FilmRows::new(&opts, true);
    let slot = |i: usize| behave::render::scene::filmstrip_slot(i, n, &rows);
    assert!(slot(n - 1).y < slot(0).y, "the strip wraps: {} then {}", slot(0), slot(n - 1));
    for band in [slot(0).y, slot(n - 1).y] {
        let floor = band + behave::data::placement::FLOOR_Y - 0.1;
        let in_band = |p: &&behave::render::scene::Prim| p.a.y > floor && p.a.y < floor + rows.height() + 0.3;
        let user_low = scene.ellipsoids.iter().filter(is_user).filter(in_band).map(|p| p.a.y).fold(f32::MAX, f32::min);
        let robot_high = scene.ellipsoids.iter().filter(is_robot).filter(in_band).map(|p| p.a.y).fold(f32::MIN, f32::max);
        assert!(user_low > robot_high, "the users' row ({user_low}) stands above the robots' ({robot_high})");
    }
    let Some(mut r) = renderer() else { return };
    let camera = OrbitCamera::filmstrip(lo, hi, SIZE[0] as f32 / SIZE[1] as f32);
    r.render(&scene, &camera, SIZE);
    let rgba = r.read_rgba().unwrap().0;
    assert!(blue(&rgba) > 300 && orange(&rgba) > 300);
    check_snapshot("viewport-filmstrip-long", &rgba, SIZE);
}
