//! `behave view --screenshot` in a real window under Xvfb: the image is written, is not blank,
//! and shows the three figures (the user in blue, the generated pose in orange, the ground
//! truth in teal) of a benchmark sample — P102 is a benchmark performer, so the window opened
//! on `embedded:benchmark` with no data given. Needs `xvfb-run`; with `BEHAVE_REQUIRE_DISPLAY=1` (the default in
//! `.cargo/config.toml`) its absence fails.

use std::process::Command;

use crate::support::{blue, orange, read_png, skip_without, teal};

#[test]
fn view_screenshot_under_xvfb_shows_the_three_figures() {
    if Command::new("xvfb-run").arg("--help").output().is_err() {
        skip_without("BEHAVE_REQUIRE_DISPLAY", "xvfb-run is missing");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let shot = dir.path().join("window.png");
    let o = Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1600x1000x24", env!("CARGO_BIN_EXE_behave"), "view", "--sample", "P102A005S001", "--screenshot"])
        .arg(&shot)
        .env("BEHAVE_CONFIG_DIR", dir.path().join("config"))
        .output()
        .unwrap();
    assert!(o.status.success(), "behave view failed: {}", String::from_utf8_lossy(&o.stderr));
    let (rgba, [w, h]) = read_png(&shot);
    assert!(w >= 800 && h >= 500, "{w}×{h}");
    // egui's panels are greys and its accents blue-grey: none of them passes as teal. The
    // toolbar's "Ground truth" label and the legend's swatch are teal too, so the ground truth
    // is counted below them: in the rows from a fifth to three quarters of the window's height,
    // where the figures stand and no teal text is.
    let (blue, orange) = (blue(&rgba), orange(&rgba));
    let row = 4 * w as usize;
    let teal = teal(&rgba[row * (h as usize / 5)..row * (3 * h as usize / 4)]);
    eprintln!("pixels: blue {blue}, orange {orange}, teal (figure rows) {teal}");
    let distinct: std::collections::HashSet<[u8; 4]> = rgba.chunks(4).map(|p| [p[0], p[1], p[2], p[3]]).collect();
    assert!(distinct.len() > 200, "a blank image ({} colours)", distinct.len());
    assert!(blue > 500, "the user ({blue} blue pixels)");
    assert!(orange > 500, "the generated pose ({orange} orange pixels)");
    // At the generated key pose the orange body covers most of the thin ground truth (102 teal
    // pixels with the model bundled on 2026-12-22; 0 with the ground truth not drawn).
    assert!(teal > 50, "the ground truth ({teal} teal pixels)");
    // Settings were remembered where asked.
    assert!(dir.path().join("config/workbench.json").exists());
}
