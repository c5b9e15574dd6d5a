//! The bundled checkpoint is a working model: it loads on the CPU, says what it is, fits the
//! size budget, and generates better than an untrained network on the samples it was validated on.

use behave::data::Dataset;
use behave::data::windows::SplitSide;
use behave::model::batch::WindowSet;
use behave::model::checkpoint;
use behave::model::network::Generator;
use behave::model::training::validation_mse;
use behave::model::{ModelConfig, Variant};
use burn::tensor::Device;

#[test]
fn the_bundled_checkpoint_loads_and_beats_an_untrained_network() {
    let path = checkpoint::bundled_path();
    let size = std::fs::metadata(&path).unwrap().len();
    assert!(size <= 8 * 1024 * 1024, "{size} bytes");
    let model = ModelConfig::paper(Variant::Full);
    let device = Device::flex();
    let ck = checkpoint::load(&path, &device, Some(&model)).unwrap();
    assert_eq!(ck.header.model, model);
    assert!(ck.header.data.dataset.starts_with("embedded synthetic set"), "{}", ck.header.data.dataset);
    assert!(ck.header.epoch >= 1);

    // The set and side it was validated and selected on, as its header names them.
    let config = behave::data::synthetic::SynthConfig::from_description(&ck.header.data.dataset).expect("a named embedded set");
    let ds = Dataset::synthetic(&config).unwrap();
    let sides = ds.splits();
    let side = if ck.header.data.selected_on == "test" { SplitSide::Test } else { SplitSide::Validation };
    let held_out: Vec<&behave::data::extraction::Features> =
        ds.samples.iter().zip(&sides).filter(|(_, s)| **s == side).map(|(d, _)| &d.features).collect();
    let set = WindowSet::new(held_out.iter().copied(), &model);
    assert_eq!(set.len(), ck.header.data.validation_windows, "the same held-out side it was validated on");
    let trained = validation_mse(&ck.generator, &model, &set, &device);
    device.seed(3);
    let untrained = validation_mse(&Generator::new(&model, &device), &model, &set, &device);
    eprintln!("closed-loop validation MSE: bundled {trained:.5}, untrained {untrained:.5}");
    assert!(trained < untrained / 5.0, "bundled {trained} vs untrained {untrained}");
    // The run recorded the selection score of the epoch it kept; generation is deterministic,
    // so it re-measures: S1 + S2 + S3 on the test side for checkpoints selected the paper's
    // way, the whole selection score (recognition, the handshake sweep) on the validation side.
    let recorded = ck.header.validation.expect("the bundled checkpoint records its validation");
    let measured = if side == SplitSide::Test {
        behave::eval::selection_summary(&ck.generator, &model, &held_out, &device).summary.selection()
    } else {
        let data = behave::model::job::TrainingData::new(&ds, &model);
        behave::model::job::Selector::new(&data, &model, &device).score(&ck.generator).value()
    };
    assert!((recorded - measured).abs() < 1e-4, "recorded selection score {recorded}, measured {measured}");
}

/// `behave eval` with its caches in `home` (only the bundled checkpoint's copy is written there).
fn eval_in(home: &std::path::Path) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_behave"))
        .args(["eval", "--quiet", "--scenarios", "A005", "--baseline", "stand-still", "--no-recognition"])
        .env("HOME", home)
        .env("XDG_CACHE_HOME", home.join("cache"))
        .env("BURN_DEVICE", "flex")
        .output()
        .unwrap()
}

/// The one copy of the bundled checkpoint in a cache folder.
fn cached_copy(home: &std::path::Path) -> std::path::PathBuf {
    let base = home.join("cache/behave");
    let dirs: Vec<_> = std::fs::read_dir(&base)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_string_lossy().starts_with("bundled-"))
        .collect();
    assert_eq!(dirs.len(), 1, "{dirs:?}");
    dirs[0].join("full.ckpt")
}

/// A damaged copy (same length, other bytes; or cut short) is found and rewritten from the
/// binary's own bytes by the next command, which then succeeds.
#[test]
fn a_damaged_bundled_copy_is_rewritten_and_the_next_eval_succeeds() {
    use std::os::unix::fs::PermissionsExt;
    let shipped = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/checkpoints/full.ckpt")).unwrap();
    let home = tempfile::tempdir().unwrap();
    let o = eval_in(home.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let copy = cached_copy(home.path());
    assert_eq!(std::fs::read(&copy).unwrap(), shipped);
    let dir = copy.parent().unwrap();
    assert_eq!(std::fs::metadata(dir).unwrap().permissions().mode() & 0o077, 0, "the copy's folder is private");
    let damaged = |bytes: &mut Vec<u8>| {
        let n = bytes.len();
        for b in &mut bytes[n / 2..n / 2 + 4096] {
            *b ^= 0x5A;
        }
    };
    for damage in [damaged as fn(&mut Vec<u8>), |b: &mut Vec<u8>| b.truncate(b.len() / 3)] {
        let mut bytes = shipped.clone();
        damage(&mut bytes);
        std::fs::write(&copy, &bytes).unwrap();
        let o = eval_in(home.path());
        assert!(o.status.success(), "the eval after the damage: {}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(std::fs::read(&copy).unwrap(), shipped, "the copy is the binary's again");
    }
}

/// A cache folder that other users may write to (or that is a link) is not trusted: the
/// copy goes to a fresh private folder instead, and the command succeeds.
#[test]
fn a_bundled_folder_others_can_write_to_is_not_used() {
    use std::os::unix::fs::PermissionsExt;
    let home = tempfile::tempdir().unwrap();
    // Where the copy would go, prepared by "someone else": world-writable, holding a bad file.
    let o = eval_in(home.path());
    assert!(o.status.success());
    let copy = cached_copy(home.path());
    let dir = copy.parent().unwrap().to_path_buf();
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
    std::fs::write(&copy, b"not a checkpoint").unwrap();
    let o = eval_in(home.path());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(&copy).unwrap(), b"not a checkpoint", "the untrusted folder is left alone, not used");
}
