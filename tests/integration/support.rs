//! What several test modules share: reading a PNG back, the figures' colours, and the rule for
//! a missing tool (a skip on a developer's machine that lacks it, a failure where the
//! environment says it is required — `.cargo/config.toml` says so for every `cargo test`).

use std::path::Path;

/// A PNG's RGBA pixels and size (any PNG this project writes is 8-bit RGBA).
pub fn read_png(path: &Path) -> (Vec<u8>, [u32; 2]) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let decoder = png::Decoder::new(std::io::BufReader::new(file));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    assert_eq!(info.color_type, png::ColorType::Rgba, "{}", path.display());
    (buf, [info.width, info.height])
}

/// Pixels whose hue is clearly the user's blue (shading scales all channels, so compare ratios).
pub fn blue(rgba: &[u8]) -> usize {
    rgba.chunks(4).filter(|p| p[2] > 50 && p[2] as f32 > 1.6 * p[0] as f32 && p[2] as f32 > 1.2 * p[1] as f32).count()
}

/// Pixels of the generated pose's orange.
pub fn orange(rgba: &[u8]) -> usize {
    rgba.chunks(4).filter(|p| p[0] > 60 && p[0] as f32 > 1.12 * p[1] as f32 && p[1] as f32 > 1.05 * p[2] as f32).count()
}

/// Pixels of the ground truth's teal (green and blue well above red, green leading).
pub fn teal(rgba: &[u8]) -> usize {
    rgba.chunks(4).filter(|p| p[1] > 60 && p[1] as f32 > 2.0 * p[0] as f32 && p[2] as f32 > 1.6 * p[0] as f32 && p[1] >= p[2]).count()
}

/// Whether the test may go on without `what`: it may not (a panic naming `var`) when `var` is
/// `1`; otherwise it says it skips and returns false.
pub fn skip_without(var: &str, why: &str) -> bool {
    assert!(std::env::var(var).as_deref() != Ok("1"), "{var}=1 but {why}");
    eprintln!("skipping: {why} (set {var}=1 to make this a failure)");
    false
}

/// The wgpu device, or `None` (a skip, or a failure where `BEHAVE_REQUIRE_GPU` says the GPU is
/// required) where it cannot be made.
pub fn wgpu() -> Option<burn::tensor::Device> {
    match behave::model::Backend::Wgpu.device() {
        Ok(d) => Some(d),
        Err(e) => {
            skip_without("BEHAVE_REQUIRE_GPU", &e.to_string());
            None
        }
    }
}
