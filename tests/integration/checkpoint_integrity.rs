//! Checkpoints that can be trusted after a crash or a copy: a flipped byte anywhere, or a file
//! cut short, is refused with one line naming the file; never loaded as changed weights.

use behave::model::checkpoint::{self, CheckpointError};
use burn::tensor::Device;

#[test]
fn no_flipped_byte_loads_silently() {
    let bytes = std::fs::read(checkpoint::bundled_path()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("flipped.ckpt");
    let device = Device::flex();
    checkpoint::load(&checkpoint::bundled_path(), &device, None).expect("the bundled checkpoint loads");
    // The header ends where the first section starts: a quarter of the flips land in the magic
    // line, the length and the JSON header (where a changed digit would be valid JSON).
    let header_end = 24 + u32::from_le_bytes(bytes[20..24].try_into().unwrap()) as usize;
    let mut rng = behave::rng::Rng::new(20_261_215);
    let mut kinds = std::collections::BTreeMap::<&str, usize>::new();
    for k in 0..240 {
        let pos = if k % 4 == 0 { rng.below(header_end) } else { rng.below(bytes.len()) };
        let xor = 1 + rng.below(255) as u8;
        let mut b = bytes.clone();
        b[pos] ^= xor;
        std::fs::write(&path, &b).unwrap();
        match checkpoint::load(&path, &device, None) {
            Ok(_) => panic!("byte {pos} xor {xor:#04x} loaded without a word"),
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.starts_with(&path.display().to_string()) && msg.lines().count() == 1, "{msg}");
                *kinds
                    .entry(match e {
                        CheckpointError::Corrupt { .. } => "checksum",
                        CheckpointError::Foreign { .. } => "magic",
                        CheckpointError::Truncated { .. } => "length",
                        _ => "other",
                    })
                    .or_default() += 1;
            }
        }
        assert!(checkpoint::read_header(&path).is_err(), "byte {pos}: the header alone is refused too");
    }
    assert!(kinds["checksum"] > 150, "most flips are caught by the checksum: {kinds:?}");
    // Cut short anywhere: refused as truncated or corrupted.
    for len in [0, 10, 30, header_end, header_end + 1, bytes.len() / 2, bytes.len() - 4, bytes.len() - 1] {
        std::fs::write(&path, &bytes[..len]).unwrap();
        let e = checkpoint::load(&path, &device, None).err().unwrap_or_else(|| panic!("{len} bytes loaded"));
        assert!(e.to_string().lines().count() == 1, "{e}");
    }
}
