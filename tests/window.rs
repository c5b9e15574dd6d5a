//! `behave view --screenshot` in a real window under Xvfb: the image is written, is not blank,
//! and shows the three figures (the user in blue, the generated pose in orange, the ground
//! truth in grey). Needs `xvfb-run`; with `BEHAVE_REQUIRE_DISPLAY=1` (CI) its absence fails.

use std::process::Command;

fn read_png(path: &std::path::Path) -> (Vec<u8>, [u32; 2]) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (buf, [info.width, info.height])
}

#[test]
fn view_screenshot_under_xvfb_shows_the_three_figures() {
    if Command::new("xvfb-run").arg("--help").output().is_err() {
        assert!(std::env::var("BEHAVE_REQUIRE_DISPLAY").as_deref() != Ok("1"), "BEHAVE_REQUIRE_DISPLAY=1 but xvfb-run is missing");
        eprintln!("skipping: no xvfb-run");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let shot = dir.path().join("window.png");
    let o = Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1600x1000x24", env!("CARGO_BIN_EXE_behave"), "view", "--sample", "P003A005S001", "--screenshot"])
        .arg(&shot)
        .env("BEHAVE_CONFIG_DIR", dir.path().join("config"))
        .output()
        .unwrap();
    assert!(o.status.success(), "behave view failed: {}", String::from_utf8_lossy(&o.stderr));
    let (rgba, [w, h]) = read_png(&shot);
    assert!(w >= 800 && h >= 500, "{w}×{h}");
    let px = rgba.chunks(4);
    let blue = px.clone().filter(|p| p[2] > 50 && p[2] as f32 > 1.6 * p[0] as f32 && p[2] as f32 > 1.2 * p[1] as f32).count();
    let orange = px.clone().filter(|p| p[0] > 60 && p[0] as f32 > 1.12 * p[1] as f32 && p[1] as f32 > 1.05 * p[2] as f32).count();
    let grey = px.clone().filter(|p| (p[0] as i32 - p[2] as i32).abs() < 12 && (p[0] as i32 - p[1] as i32).abs() < 12 && (70..200).contains(&p[0])).count();
    let distinct: std::collections::HashSet<[u8; 4]> = rgba.chunks(4).map(|p| [p[0], p[1], p[2], p[3]]).collect();
    assert!(distinct.len() > 200, "a blank image ({} colours)", distinct.len());
    assert!(blue > 500, "the user ({blue} blue pixels)");
    assert!(orange > 500, "the generated pose ({orange} orange pixels)");
    assert!(grey > 500, "the ground truth ({grey} grey pixels)");
    // Settings were remembered where asked.
    assert!(dir.path().join("config/workbench.json").exists());
}
