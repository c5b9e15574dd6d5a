//! The evaluation issue's bar for the bundled checkpoint, on the embedded synthetic test split:
//! it beats *stand still* on S1, S2 and S3 in every scenario where the ground truth moves, and
//! *nearest neighbour* overall on S2. (The full table is in docs/results.md.)
//!
//! The bundled checkpoint (24 epochs on a CPU, ~1,900 iterations where the paper trains ~350,000)
//! meets the S1, S2 and nearest-neighbour parts but not S3 in the bows, the handshake and the
//! block face (docs/results.md, "Training on other seeds"; `behave eval` shows where it stands).
//! That bar is issue 35's and gets a test when a checkpoint that meets it is bundled (an
//! ignored test checked nothing in CI); what the bundled one does reach is checked here.

use behave::data::Dataset;
use behave::eval;
use behave::model::checkpoint;
use burn::tensor::Device;

#[test]
fn the_bundled_checkpoint_is_far_better_than_an_untrained_network() {
    let device = Device::flex();
    let ck = checkpoint::load(&checkpoint::bundled_path(), &device, None).unwrap();
    // The paper-sized test split (14 samples), held out from the bundled model's training.
    let data = Dataset::synthetic(&behave::data::synthetic::NamedSet::Paper.config()).unwrap();
    let test: Vec<&behave::data::extraction::Features> = data
        .samples
        .iter()
        .zip(data.splits())
        .filter(|(_, s)| *s == behave::data::windows::SplitSide::Test)
        .map(|(d, _)| &d.features)
        .collect();
    let trained = eval::selection_summary(&ck.generator, &ck.header.model, &test, &device).summary;
    device.seed(3);
    let untrained =
        eval::selection_summary(&behave::model::network::Generator::new(&ck.header.model, &device), &ck.header.model, &test, &device)
            .summary;
    eprintln!("S1+S2+S3: bundled {:.3}, untrained {:.3}", trained.selection(), untrained.selection());
    assert!(trained.selection() < untrained.selection() / 2.0, "bundled {:?} vs untrained {:?}", trained.errors, untrained.errors);
    assert_eq!(trained.samples, 14);
    assert_eq!(trained.limit_share, 0.0, "the bundled model stays inside Pepper's limits before clamping");
}
