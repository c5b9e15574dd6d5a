//! The trainer's and the run loop's tests.

use super::trainer::*;
use super::*;
use crate::model::ModelConfig;
use crate::model::batch::{Batch, Seed, WindowSet};
use crate::model::network::Discriminator;
use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::{Device, Tensor};

#[test]
fn bce_matches_its_definition() {
    let dev = Device::flex();
    let logits = Tensor::<2>::from_floats([[0.0], [2.0], [-3.0]], &dev);
    let real = bce_with_logits(logits.clone(), true).into_scalar::<f32>() as f64;
    let fake = bce_with_logits(logits, false).into_scalar::<f32>() as f64;
    let sig = |x: f64| 1.0 / (1.0 + (-x).exp());
    let want_real = -([0.0, 2.0, -3.0].iter().map(|&x| sig(x).ln()).sum::<f64>()) / 3.0;
    let want_fake = -([0.0, 2.0, -3.0].iter().map(|&x| (1.0 - sig(x)).ln()).sum::<f64>()) / 3.0;
    assert!((real - want_real).abs() < 1e-5, "{real} {want_real}");
    assert!((fake - want_fake).abs() < 1e-5, "{fake} {want_fake}");
}

#[test]
fn the_selection_score_adds_what_recognition_and_the_handshake_miss() {
    let s = SelectionScore { s: [0.02, 0.15, 0.08], recognised: None, handshake_r: None };
    assert!((s.value() - 0.25).abs() < 1e-12, "S1 + S2 + S3 alone without the others");
    let perfect = SelectionScore { recognised: Some(1.0), handshake_r: Some(1.0), ..s };
    assert!((perfect.value() - 0.25).abs() < 1e-12);
    let one_missed = SelectionScore { recognised: Some(34.0 / 35.0), ..perfect };
    assert!((one_missed.value() - perfect.value() - RECOGNITION_WEIGHT / 35.0).abs() < 1e-12);
    // Worse recognition or a handshake that follows less always costs; r below −1 is −1.
    let weak = SelectionScore { handshake_r: Some(0.8), ..perfect };
    assert!(weak.value() > perfect.value() && one_missed.value() > perfect.value());
    let anti = SelectionScore { handshake_r: Some(-3.0), ..perfect };
    assert!((anti.value() - perfect.value() - 2.0 * HANDSHAKE_WEIGHT).abs() < 1e-12);
}

#[test]
fn every_preset_is_valid_and_nonsense_is_named() {
    for p in [Preset::Paper, Preset::Quick, Preset::Tiny] {
        TrainConfig::preset(p).validate().unwrap();
    }
    let q = TrainConfig::quick();
    for (c, want) in [
        (TrainConfig { batch_size: 0, ..q.clone() }, "batch_size = 0: must be at least 1"),
        (TrainConfig { batch_size: 99_999_999_999, ..q.clone() }, "batch_size = 99999999999: must be at most 4096"),
        (TrainConfig { epochs: 1_000_000_000, ..q.clone() }, "epochs = 1000000000: must be at most 100000"),
        (TrainConfig { epochs: 0, ..q.clone() }, "epochs = 0"),
        (TrainConfig { lr_generator: 0.0, ..q.clone() }, "lr_generator = 0: must be a positive number"),
        (TrainConfig { lr_discriminator: f64::NAN, ..q.clone() }, "lr_discriminator = NaN"),
        (TrainConfig { teacher_forcing: 1.5, ..q.clone() }, "teacher_forcing = 1.5: must be a probability in [0, 1]"),
        (TrainConfig { rollout_seeds: -0.1, ..q.clone() }, "rollout_seeds = -0.1"),
        (TrainConfig { adam_beta2: 1.0, ..q.clone() }, "adam_beta2 = 1: must be in [0, 1)"),
        (TrainConfig { seed_noise: -1.0, ..q.clone() }, "seed_noise = -1"),
        (TrainConfig { clip_norm: 0.0, ..q.clone() }, "clip_norm = 0"),
        (TrainConfig { lr_decay_to: 0.0, ..q.clone() }, "lr_decay_to = 0"),
        (TrainConfig { seed_noise_to: 1.5, ..q.clone() }, "seed_noise_to = 1.5: must be in [0, 1]"),
        (TrainConfig { mse_weight: 0.0, adversarial_weight: 0.0, ..q.clone() }, "would learn nothing"),
        (TrainConfig { position_weight: -1.0, ..q.clone() }, "position_weight = -1: must be zero or positive"),
        (TrainConfig { position_scenarios: vec!["handshake".into()], ..q.clone() }, "position_scenarios: `handshake` is not a scenario ID"),
        (
            TrainConfig { position_joints: vec!["Torso".into()], ..q.clone() },
            "position_joints: `Torso` is not one of SpineShoulder, Head, LShoulder, LElbow, LWrist, RShoulder, RElbow, RWrist",
        ),
        (TrainConfig { seed_lag: 15, ..q.clone() }, "seed_lag = 15"),
        (TrainConfig { scenario_repeats: [("B5".into(), 2)].into(), ..q.clone() }, "scenario_repeats: `B5` is not a scenario ID"),
        (TrainConfig { scenario_repeats: [("A005".into(), 0)].into(), ..q.clone() }, "scenario_repeats.A005 = 0: must be 1 to 10"),
    ] {
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains(want), "{e}");
    }
}

#[test]
fn presets_differ_where_documented() {
    let p = TrainConfig::paper();
    assert_eq!((p.epochs, p.batch_size, p.lr_generator, p.adam_epsilon), (300, 100, 1e-5, 1e-8));
    assert!(TrainConfig::quick().epochs < p.epochs);
    // The paper's rate is constant; the quick one decays from 1 to 1/100 along a half cosine.
    assert!([0.0, 0.3, 1.0].iter().all(|&x| p.lr_factor(x) == 1.0));
    assert_eq!((p.seed_noise, TrainConfig::quick().seed_noise), (0.0, 0.1));
    let q = TrainConfig::quick();
    assert!((q.lr_factor(0.0) - 1.0).abs() < 1e-12 && (q.lr_factor(1.0) - 0.01).abs() < 1e-12);
    assert!((q.lr_factor(0.5) - 0.505).abs() < 1e-12);
    let mut last = f64::INFINITY;
    for k in 0..=20 {
        let f = q.lr_factor(k as f64 / 20.0);
        assert!(f <= last && (0.01..=1.0).contains(&f), "monotone and bounded at {k}: {f}");
        last = f;
    }
    // A header written before the schedule existed reads as constant.
    let old: TrainConfig = toml::from_str("epochs = 3").unwrap();
    assert_eq!((old.lr_decay_to, old.seed_noise_to), (1.0, 1.0));
    // The seed noise: constant by default (exactly), fading along the same cosine when asked.
    assert!([0.0, 0.4, 1.0].iter().all(|&x| q.seed_noise_at(x) == q.seed_noise));
    let fading = TrainConfig { seed_noise_to: 0.0, ..q.clone() };
    assert_eq!((fading.seed_noise_at(0.0), fading.seed_noise_at(1.0)), (0.1, 0.0));
    assert!((fading.seed_noise_at(0.5) - 0.05).abs() < 1e-12);
}

#[test]
fn toml_overrides_any_value_and_rejects_unknown_ones() {
    let c: TrainConfig = toml::from_str("epochs = 3\nlr_generator = 0.01").unwrap();
    assert_eq!((c.epochs, c.lr_generator, c.batch_size), (3, 0.01, 100));
    assert!(toml::from_str::<TrainConfig>("epoch = 3").is_err());
}

/// D's update path (cat, BCE, backward, global clipping, Adam) must be able to learn: on two
/// clearly different kinds of window, at the quick preset's D learning rate, L_D falls well
/// below chance (ln 2 ≈ 0.693).
#[test]
fn the_discriminator_learns_to_separate_two_kinds_of_window() {
    let dev = Device::flex().autodiff();
    dev.seed(3);
    let model = ModelConfig::paper(crate::model::Variant::Full);
    let c = TrainConfig::quick();
    let mut d = Discriminator::new(&model, &dev);
    let mut opt = c.adam();
    let (b, n, r) = (16, model.windows.n, model.robot_dim);
    let mut first = None;
    let mut last = 0.0;
    for _ in 0..60 {
        let real = Tensor::<3>::random([b, n, r], burn::tensor::Distribution::Normal(0.2, 0.1), &dev);
        let fake = Tensor::<3>::random([b, n, r], burn::tensor::Distribution::Normal(-0.2, 0.1), &dev);
        let (next, loss) = discriminator_step(d, &mut opt, real, fake, &c);
        d = next;
        first.get_or_insert(loss);
        last = loss;
    }
    let first = first.unwrap();
    assert!((first - 0.693).abs() < 0.05, "starts at chance: {first}");
    assert!(last < 0.35, "L_D after 60 steps: {last} (from {first})");
    // Its accuracy says the same: fresh windows of each kind are told apart, and a pair of
    // identical sets cannot be (every window is on one side of 0, so half are right).
    let real = Tensor::<3>::random([b, n, r], burn::tensor::Distribution::Normal(0.2, 0.1), &dev);
    let fake = Tensor::<3>::random([b, n, r], burn::tensor::Distribution::Normal(-0.2, 0.1), &dev);
    let (_, _, right) = discriminator_loss(&d, real.clone(), fake, 0.5);
    assert!(right >= 0.9, "D tells {right} of fresh windows apart");
    let (_, _, same) = discriminator_loss(&d, real.clone(), real, 0.5);
    assert!((same - 0.5).abs() < 1e-9, "the same windows on both sides: {same}");
}

/// Cutting the batch into shards on threads, or computing the gradients with the host engine,
/// is the same update as burn's autodiff on one batch: same losses, same parameters after
/// the step (up to float rounding of sums in another order).
#[test]
fn a_step_in_shards_equals_a_step_on_the_whole_batch() {
    let dev = Device::flex();
    let model = ModelConfig::paper(crate::model::Variant::Full);
    let c = TrainConfig { lr_generator: 1e-3, lr_discriminator: 1e-3, ..TrainConfig::quick() };
    let mut whole = Trainer::new(model, c.clone(), dev.clone());
    let mut shards = Trainer::new(model, c.clone(), dev.clone());
    shards.generator = whole.generator.clone();
    shards.discriminator = whole.discriminator.clone();
    whole.shards = 1;
    shards.shards = 2;
    let ad = dev.clone().autodiff();
    let u = burn::tensor::Distribution::Uniform(-1.0, 1.0);
    let (b, m, n, l) = (50, model.windows.m, model.windows.n, model.windows.l);
    let batch = Batch {
        users: Tensor::random([b, m + l, model.user_dim], u, &ad),
        seed: Tensor::random([b, 1, model.robot_dim], u, &ad),
        target: Tensor::random([b, n, model.robot_dim], u, &ad),
        future: Tensor::random([b, n, model.robot_dim], u, &ad),
        scenarios: vec![crate::data::scenario::ScenarioId(5); b],
    };
    assert_eq!(batch.clone().shards(2).iter().map(|(r, _)| *r).collect::<Vec<_>>(), vec![25, 25]);
    let probe = (Tensor::<3>::random([4, m, model.user_dim], u, &dev), Tensor::<3>::random([4, 1, model.robot_dim], u, &dev));
    let out =
        |t: &Trainer| t.generator.valid().step(probe.0.clone(), probe.1.clone(), None).into_data().iter::<f32>().collect::<Vec<f32>>();
    let before = out(&whole);
    let a = whole.step(batch.clone());
    let s = shards.step(batch);
    let (ya, ys) = (out(&whole), out(&shards));
    let moved = ya.iter().zip(&before).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max);
    assert!(moved > 1e-3, "the step changes the generator ({moved})");
    for (what, other, y) in [("shards", s, ys)] {
        for (x, y) in
            [(a.generator, other.generator), (a.discriminator, other.discriminator), (a.mse, other.mse), (a.adversarial, other.adversarial)]
        {
            assert!((x - y).abs() < 1e-5 * x.abs().max(1.0), "{what}: losses {a:?} vs {other:?}");
        }
        let diff = ya.iter().zip(&y).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max);
        assert!(diff < 1e-4, "{what}: outputs after the step differ by {diff}");
    }
}

/// With the MSE and adversarial terms off, the position term alone moves the generated poses'
/// joints toward the recorded ones: its gradient reaches the generator through the forward
/// kinematics.
#[test]
fn the_position_term_alone_teaches_the_joint_positions() {
    let dev = Device::flex();
    let model = ModelConfig::paper(crate::model::Variant::NoGan);
    let c = TrainConfig { mse_weight: 0.0, adversarial_weight: 0.0, position_weight: 1000.0, teacher_forcing: 0.0, ..TrainConfig::quick() };
    let mut t = Trainer::new(model, c.clone(), dev.clone());
    let ad = dev.clone().autodiff();
    let u = burn::tensor::Distribution::Uniform(-0.6, 0.6);
    let (b, m, n, l) = (32, model.windows.m, model.windows.n, model.windows.l);
    let batch = Batch {
        users: Tensor::random([b, m + l, model.user_dim], u, &ad),
        seed: Tensor::random([b, 1, model.robot_dim], u, &ad),
        // One pose for every window and step: something a few steps can learn.
        target: Tensor::<3>::random([1, 1, model.robot_dim], u, &ad).repeat_dim(0, b).repeat_dim(1, n),
        future: Tensor::random([b, n, model.robot_dim], u, &ad),
        scenarios: vec![crate::data::scenario::ScenarioId(5); b],
    };
    let first = t.step(batch.clone());
    let mut last = first;
    for _ in 0..8 {
        last = t.step(batch.clone());
    }
    assert!(first.position > 0.0 && last.position.is_finite());
    assert!(last.position < 0.5 * first.position, "position error {} → {}", first.position, last.position);
    assert!((first.generator - 1000.0 * first.position).abs() < 1e-3 * first.generator, "{first:?}");
    let mut paper = Trainer::new(model, TrainConfig::quick(), Device::flex());
    assert_eq!(paper.step(batch.clone()).position, 0.0, "not computed when its weight is 0");
    // Limited to the handshakes' right wrists: the batch's A005 windows are scored, and
    // the same windows labelled A001 are not.
    let limited = TrainConfig { position_scenarios: vec!["A005".into()], position_joints: vec!["RWrist".into()], ..c };
    let mut on_handshakes = Trainer::new(model, limited.clone(), dev.clone());
    assert!(on_handshakes.step(batch.clone()).position > 0.0);
    let bows = Batch { scenarios: vec![crate::data::scenario::ScenarioId(1); b], ..batch };
    let mut elsewhere = Trainer::new(model, limited, dev);
    assert_eq!(elsewhere.step(bows).position, 0.0, "no window of the scenarios asked: nothing scored");
}

/// Every parameter of `module` set to a fixed pattern (no random stream involved), as
/// autodiff leaves.
fn patterned<M: Module>(module: M, device: &Device) -> M {
    struct Pattern<'a>(usize, &'a Device);
    impl ModuleMapper for Pattern<'_> {
        fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
            self.0 += 1;
            let k = self.0 as f32;
            let device = self.1.clone();
            param.map(|t| {
                let shape = t.shape();
                let values: Vec<f32> = (0..shape.num_elements()).map(|i| 0.3 * (0.37 * i as f32 + 1.3 * k).sin()).collect();
                Tensor::<D>::from_data(burn::tensor::TensorData::new(values, shape), &device).require_grad()
            })
        }
    }
    module.map(&mut Pattern(0, device))
}

fn parameter_values<M: Module>(module: &M) -> Vec<f32> {
    struct Collect(Vec<f32>);
    impl ModuleVisitor for Collect {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            self.0.extend(param.val().into_data().iter::<f32>());
        }
    }
    let mut c = Collect(Vec::new());
    module.visit(&mut c);
    c.0
}

/// One training step of a small full-variant network from fixed parameters on a fixed
/// batch: losses and every parameter after the step, as `tests/golden/one_step.json`
/// holds them. The file was written by the host training engine (before it was deleted,
/// `UPDATE_GOLDEN=1`); the step today must reproduce it within 1e-4.
#[test]
fn one_training_step_reproduces_the_golden_file() {
    let dev = Device::flex();
    let model = ModelConfig {
        encoder_hidden: 16,
        z_dim: 8,
        decoder_hidden: 24,
        discriminator_hidden: 16,
        ..ModelConfig::paper(crate::model::Variant::Full)
    };
    let c = TrainConfig { lr_generator: 1e-3, lr_discriminator: 1e-3, seed: 3, ..TrainConfig::paper() };
    let mut t = Trainer::new(model, c, dev.clone());
    let ad = dev.clone().autodiff();
    t.generator = patterned(t.generator.clone(), &ad);
    t.discriminator = t.discriminator.clone().map(|d| patterned(d, &ad));
    t.shards = 1;
    let (b, m, n, l) = (6, model.windows.m, model.windows.n, model.windows.l);
    let pattern = |shape: [usize; 3], k: f32| {
        let values: Vec<f32> = (0..shape.iter().product::<usize>()).map(|i| (0.11 * i as f32 + k).sin()).collect();
        Tensor::<3>::from_data(burn::tensor::TensorData::new(values, shape), &ad)
    };
    let batch = Batch {
        users: pattern([b, m + l, model.user_dim], 0.1),
        seed: pattern([b, 1, model.robot_dim], 0.2),
        target: pattern([b, n, model.robot_dim], 0.3),
        future: pattern([b, n, model.robot_dim], 0.4),
        scenarios: vec![crate::data::scenario::ScenarioId(5); b],
    };
    let losses = t.step(batch);
    let now = serde_json::json!({
        "losses": [losses.mse, losses.adversarial, losses.generator, losses.discriminator],
        "generator": parameter_values(&t.generator),
        "discriminator": t.discriminator.as_ref().map(parameter_values).unwrap_or_default(),
    });
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/one_step.json");
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        std::fs::write(&path, serde_json::to_string(&now).unwrap()).unwrap();
    }
    let golden: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    for key in ["losses", "generator", "discriminator"] {
        let (a, g) = (now[key].as_array().unwrap(), golden[key].as_array().unwrap());
        assert_eq!(a.len(), g.len(), "{key}: sizes");
        let worst = a
            .iter()
            .zip(g)
            .map(|(x, y)| (x.as_f64().unwrap() - y.as_f64().unwrap()).abs() / y.as_f64().unwrap().abs().max(1.0))
            .fold(0.0, f64::max);
        assert!(worst < 1e-4, "{key}: off the golden step by {worst}");
    }
    let moved = parameter_values(&patterned(t.generator.clone(), &ad))
        .iter()
        .zip(now["generator"].as_array().unwrap())
        .map(|(p, q)| (*p as f64 - q.as_f64().unwrap()).abs())
        .fold(0.0, f64::max);
    assert!(moved > 5e-4, "the step moved the parameters ({moved})");
}

/// With every window seeded from rollouts, a batch's seeds are the current generator's
/// closed-loop poses (not the ground truth) once the epoch's rollouts exist; with lags only,
/// earlier ground-truth poses; the paper's settings draw nothing and seed with R_t.
#[test]
fn rollout_seeds_come_from_the_generators_own_closed_loop() {
    use crate::data::synthetic::SynthConfig;
    use crate::data::{Dataset, ScenarioId};
    let dev = Device::flex();
    let ds = Dataset::synthetic(&SynthConfig::new(2, 2, vec![ScenarioId(10)])).unwrap();
    let model = ModelConfig::paper(crate::model::Variant::Full);
    let set = WindowSet::new(ds.samples.iter().map(|s| &s.features), &model);
    let indices: Vec<usize> = vec![3, 20, 41, set.len() - 1];
    let seeds = |b: Batch| b.seed.into_data().iter::<f32>().collect::<Vec<f32>>();
    let truth = seeds(set.batch(&indices, &dev));
    let mut t = Trainer::new(model, TrainConfig { rollout_seeds: 1.0, ..TrainConfig::paper() }, dev.clone());
    assert_eq!(seeds(t.batch(&set, &indices)), truth, "no rollouts yet: the ground truth");
    t.refresh_rollouts(&set);
    let from_rollouts = seeds(t.batch(&set, &indices));
    let expected = seeds(set.batch_with_seeds(&indices, &[Seed::Rollout; 4], Some(&set.rollouts(&t.generator.valid(), &[], &dev)), &dev));
    assert_eq!(from_rollouts, expected);
    let off = from_rollouts.iter().zip(&truth).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(off > 1e-3, "an untrained generator's rollout is not the ground truth ({off})");
    let mut paper = Trainer::new(model, TrainConfig::paper(), dev.clone());
    paper.refresh_rollouts(&set);
    assert!(paper.rollouts.is_none(), "nothing generated when rollout seeds are off");
    assert_eq!(seeds(paper.batch(&set, &indices)), truth);
    let mut lagged = Trainer::new(model, TrainConfig { seed_lag: 4, ..TrainConfig::paper() }, dev);
    assert_ne!(seeds(lagged.batch(&set, &indices)), truth, "lagged seeds are earlier poses");
}

/// The offset moves a window's seed, targets and real future by the same amount per window
/// and angle, about its sd, and leaves every other window's values apart.
#[test]
fn offset_noise_shifts_seed_targets_and_future_alike() {
    let dev = Device::flex();
    let model = ModelConfig::paper(crate::model::Variant::Full);
    let u = burn::tensor::Distribution::Uniform(-0.5, 0.5);
    let (b, m, n, l, r) = (64, model.windows.m, model.windows.n, model.windows.l, model.robot_dim);
    let batch = Batch {
        users: Tensor::random([b, m + l, model.user_dim], u, &dev),
        seed: Tensor::random([b, 1, r], u, &dev),
        target: Tensor::random([b, n, r], u, &dev),
        future: Tensor::random([b, n, r], u, &dev),
        scenarios: vec![crate::data::scenario::ScenarioId(5); b],
    };
    let values3 = |t: Tensor<3>| t.into_data().iter::<f32>().collect::<Vec<f32>>();
    let mut t = Trainer::new(model, TrainConfig { offset_noise: 0.2, ..TrainConfig::paper() }, dev.clone());
    let moved = t.perturb_seed(batch.clone());
    let seed = values3(moved.seed.clone()).iter().zip(values3(batch.seed.clone())).map(|(a, b)| a - b).collect::<Vec<f32>>();
    for (after, before) in [(moved.target.clone(), batch.target.clone()), (moved.future.clone(), batch.future.clone())] {
        let shift: Vec<f32> = values3(after).iter().zip(values3(before)).map(|(a, b)| a - b).collect();
        for w in 0..b {
            for k in 0..n {
                for a in 0..r {
                    let (s, d) = (seed[w * r + a], shift[(w * n + k) * r + a]);
                    assert!((s - d).abs() < 1e-5, "window {w} step {k} angle {a}: seed moved {s}, target {d}");
                }
            }
        }
    }
    let sd = (seed.iter().map(|d| d * d).sum::<f32>() / seed.len() as f32).sqrt();
    assert!((0.17..0.23).contains(&sd), "offsets of about the sd: {sd}");
    let distinct = seed.iter().map(|v| v.to_bits()).collect::<std::collections::HashSet<_>>().len();
    assert!(distinct > seed.len() * 9 / 10, "one offset per window and angle, not one for all");
    assert_eq!(values3(moved.users), values3(batch.users.clone()), "user poses untouched");
    let mut again = Trainer::new(model, TrainConfig { offset_noise: 0.2, ..TrainConfig::paper() }, dev.clone());
    assert_eq!(values3(again.perturb_seed(batch.clone()).seed), values3(moved.seed), "repeatable with the seed");
    let mut none = Trainer::new(model, TrainConfig::paper(), dev);
    assert_eq!(values3(none.perturb_seed(batch.clone()).seed), values3(batch.seed), "no noise, no change");
}

/// Seed noise changes what the first decoder step sees (so the loss), repeats with the
/// seed, and leaves the batch's own tensors alone.
#[test]
fn seed_noise_perturbs_the_seed_repeatably() {
    let dev = Device::flex();
    let model = ModelConfig::paper(crate::model::Variant::NoGan);
    let ad = dev.clone().autodiff();
    let u = burn::tensor::Distribution::Uniform(-0.5, 0.5);
    let (b, m, n, l) = (8, model.windows.m, model.windows.n, model.windows.l);
    let batch = Batch {
        users: Tensor::random([b, m + l, model.user_dim], u, &ad),
        seed: Tensor::random([b, 1, model.robot_dim], u, &ad),
        target: Tensor::random([b, n, model.robot_dim], u, &ad),
        future: Tensor::random([b, n, model.robot_dim], u, &ad),
        scenarios: vec![crate::data::scenario::ScenarioId(5); b],
    };
    let seed_before: Vec<f32> = batch.seed.clone().into_data().iter::<f32>().collect();
    // One set of initial models for every run: a trainer draws its weights from the device's
    // generator, which tests on other threads of this process draw from (and reseed) too.
    let initial = Trainer::new(model, TrainConfig::quick(), dev.clone());
    let first_loss = |sd: f64| {
        let trainer = || {
            let mut t = Trainer::new(model, TrainConfig { seed_noise: sd, teacher_forcing: 0.0, ..TrainConfig::quick() }, dev.clone());
            t.shards = 1;
            t.generator = initial.generator.clone();
            t.discriminator = initial.discriminator.clone();
            t
        };
        let perturbed: Vec<f32> = trainer().perturb_seed(batch.clone()).seed.into_data().iter::<f32>().collect();
        (trainer().step(batch.clone()).mse, perturbed)
    };
    let (clean, same) = first_loss(0.0);
    assert_eq!(same, seed_before, "no noise, no change");
    let (noisy, moved) = first_loss(0.2);
    let (again, moved_again) = first_loss(0.2);
    assert_eq!((noisy, &moved), (again, &moved_again), "repeatable with the seed");
    let shift: Vec<f32> = moved.iter().zip(&seed_before).map(|(a, b)| a - b).collect();
    let sd = (shift.iter().map(|d| d * d).sum::<f32>() / shift.len() as f32).sqrt();
    assert!((0.1..0.35).contains(&sd), "the seeds moved by about the noise's sd: {sd}");
    assert!((noisy - clean).abs() > 1e-7, "the loss sees the noise: {clean} vs {noisy}");
    let after: Vec<f32> = batch.seed.into_data().iter::<f32>().collect();
    assert_eq!(after, seed_before);
}

/// The energy score as defined: mean distance to the target minus half the mean distance
/// between draws, over whole windows with the unsquared norm; one draw repeated scores its
/// error, and draws from the target's own distribution beat its mean (the score is proper).
#[test]
fn the_energy_score_matches_its_definition_and_prefers_the_true_spread() {
    let dev = Device::flex();
    let (k, b, n, r) = (3, 2, 2, 2);
    let x: Vec<f32> = (0..k * b * n * r).map(|i| ((i * 37 % 11) as f32 - 5.0) / 4.0).collect();
    let y: Vec<f32> = (0..b * n * r).map(|i| ((i * 13 % 7) as f32 - 3.0) / 3.0).collect();
    let draws = Tensor::<3>::from_data(burn::tensor::TensorData::new(x.clone(), [k * b, n, r]), &dev);
    let target = Tensor::<3>::from_data(burn::tensor::TensorData::new(y.clone(), [b, n, r]), &dev);
    let got = energy_score(draws, target.clone(), k).into_scalar::<f32>() as f64;
    let w = n * r;
    let row = |j: usize, i: usize| &x[(j * b + i) * w..(j * b + i + 1) * w];
    let dist = |a: &[f32], c: &[f32]| a.iter().zip(c).map(|(p, q)| ((p - q) as f64).powi(2)).sum::<f64>().sqrt();
    let mut want = 0.0;
    for i in 0..b {
        let acc = (0..k).map(|j| dist(row(j, i), &y[i * w..(i + 1) * w])).sum::<f64>() / k as f64;
        let mut spread = 0.0;
        for j in 0..k {
            for l in 0..k {
                spread += dist(row(j, i), row(l, i));
            }
        }
        want += acc - 0.5 * spread / (k * (k - 1)) as f64;
    }
    want /= b as f64;
    assert!((got - want).abs() < 1e-5, "energy score {got}, by hand {want}");
    // One draw repeated: the spread term is 0 and the score is the mean unsquared error.
    let same = Tensor::<3>::from_data(burn::tensor::TensorData::new(x[..b * w].to_vec(), [b, n, r]), &dev).repeat_dim(0, 2);
    let alone = energy_score(same, target.clone(), 2).into_scalar::<f32>() as f64;
    let err = (0..b).map(|i| dist(row(0, i), &y[i * w..(i + 1) * w])).sum::<f64>() / b as f64;
    assert!((alone - err).abs() < 1e-4, "{alone} vs {err}");
    // Targets ±1 at random: draws of ±1 (the true distribution) score 0.5 in expectation, the
    // mean (0) scores 1, though the mean has the lower squared error.
    let mut rng = crate::rng::Rng::new(3);
    let mut sign = || if rng.chance(0.5) { 1.0f32 } else { -1.0 };
    let windows = 4000;
    let targets: Vec<f32> = (0..windows).map(|_| sign()).collect();
    let sampled: Vec<f32> = (0..2 * windows).map(|_| sign()).collect();
    let target = Tensor::<3>::from_data(burn::tensor::TensorData::new(targets, [windows, 1, 1]), &dev);
    let sampler = Tensor::<3>::from_data(burn::tensor::TensorData::new(sampled, [2 * windows, 1, 1]), &dev);
    let es_sampler = energy_score(sampler, target.clone(), 2).into_scalar::<f32>() as f64;
    let es_mean = energy_score(Tensor::zeros([2 * windows, 1, 1], &dev), target, 2).into_scalar::<f32>() as f64;
    assert!((es_mean - 1.0).abs() < 1e-3, "{es_mean}");
    assert!((es_sampler - 0.5).abs() < 0.05 && es_sampler < es_mean, "sampler {es_sampler}, mean {es_mean}");
}

/// A sampling generator's step with the energy score: K rollouts a window, the term in L_G as
/// weighted, and its gradient reaching the latent's map; refused for a deterministic one.
#[test]
fn the_energy_term_trains_the_latent_map_of_a_sampling_generator() {
    let dev = Device::flex();
    let model = ModelConfig::paper(crate::model::Variant::NoGan).with_noise(4);
    let c = TrainConfig { mse_weight: 0.0, energy_weight: 10.0, energy_draws: 3, teacher_forcing: 0.0, ..TrainConfig::quick() };
    assert_eq!(c.draws_per_window(), 3);
    let mut t = Trainer::new(model, c, dev.clone());
    let ad = dev.autodiff();
    let u = burn::tensor::Distribution::Uniform(-0.6, 0.6);
    let (b, m, n, l) = (8, model.windows.m, model.windows.n, model.windows.l);
    let batch = Batch {
        users: Tensor::random([b, m + l, model.user_dim], u, &ad),
        seed: Tensor::random([b, 1, model.robot_dim], u, &ad),
        target: Tensor::random([b, n, model.robot_dim], u, &ad),
        future: Tensor::random([b, n, model.robot_dim], u, &ad),
        scenarios: vec![crate::data::scenario::ScenarioId(5); b],
    };
    let weights = |t: &Trainer| -> Vec<f32> {
        t.generator.decoder.from_noise.as_ref().expect("a latent map").weight.val().into_data().iter::<f32>().collect()
    };
    let before = weights(&t);
    let losses = t.step(batch);
    assert!(losses.energy > 0.0 && losses.energy.is_finite(), "{losses:?}");
    assert!((losses.generator - 10.0 * losses.energy).abs() < 1e-3 * losses.generator, "{losses:?}");
    let moved = before.iter().zip(weights(&t)).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
    assert!(moved > 0.0, "the latent's map is trained");
    assert!(TrainConfig { energy_draws: 1, ..TrainConfig::quick() }.validate().unwrap_err().0.contains("energy_draws = 1"));
    assert!(TrainConfig { energy_draws: 17, ..TrainConfig::quick() }.validate().is_err());
}

/// A D that reads velocities is told apart by them alone: two kinds of window with the same
/// poses, one still and one shaking, are separated by it and not by a D of poses alone.
/// During the warm-up G is held and D trained; after it both are.
#[test]
fn a_discriminator_that_reads_velocities_and_its_warm_up() {
    let dev = Device::flex().autodiff();
    dev.seed(5);
    let model = ModelConfig::paper(crate::model::Variant::Full).with_discriminator_velocities(true);
    assert_eq!(model.discriminator_input(), 2 * model.robot_dim);
    let (b, n, r) = (16, model.windows.n, model.robot_dim);
    // The same set of poses in both; the "fake" windows alternate between two of them.
    let still = |v: f32| Tensor::<3>::full([b, n, r], v, &dev);
    let shaking = || {
        let rows: Vec<f32> = (0..b * n * r).map(|i| if (i / r) % 2 == 0 { 0.3 } else { -0.3 }).collect();
        Tensor::<3>::from_data(burn::tensor::TensorData::new(rows, [b, n, r]), &dev)
    };
    let c = TrainConfig::quick();
    let accuracy = |model: ModelConfig| {
        let mut d = Discriminator::new(&model, &dev);
        let mut opt = c.adam();
        for _ in 0..40 {
            let real = Tensor::cat(vec![still(0.3).slice([0..b / 2, 0..n, 0..r]), still(-0.3).slice([0..b / 2, 0..n, 0..r])], 0);
            d = discriminator_step(d, &mut opt, real, shaking(), &c).0;
        }
        let real = Tensor::cat(vec![still(0.3).slice([0..b / 2, 0..n, 0..r]), still(-0.3).slice([0..b / 2, 0..n, 0..r])], 0);
        discriminator_loss(&d, real, shaking(), 0.5).2
    };
    let with = accuracy(model);
    assert!(with >= 0.95, "a D reading velocities tells still from shaking windows: {with}");
    let without = accuracy(model.with_discriminator_velocities(false));
    assert!(without < 0.9, "a D of poses alone hardly can (the same poses, in another order): {without}");

    // The warm-up: G's parameters unchanged, D's changed, before it ends; G trained after.
    let plain = Device::flex();
    let config = TrainConfig { discriminator_warmup: 0.5, ..TrainConfig::quick() };
    let mut t = Trainer::new(model, config, plain.clone());
    let u = burn::tensor::Distribution::Uniform(-0.6, 0.6);
    let (m, l) = (model.windows.m, model.windows.l);
    let batch = || Batch {
        users: Tensor::random([8, m + l, model.user_dim], u, &dev),
        seed: Tensor::random([8, 1, r], u, &dev),
        target: Tensor::random([8, n, r], u, &dev),
        future: Tensor::random([8, n, r], u, &dev),
        scenarios: vec![crate::data::scenario::ScenarioId(5); 8],
    };
    let (g0, d0) = (parameter_values(&t.generator), parameter_values(t.discriminator.as_ref().unwrap()));
    t.position = 0.2;
    let losses = t.step(batch());
    assert_eq!((losses.generator, losses.mse), (0.0, 0.0), "G's loss is not computed in the warm-up");
    assert_eq!(parameter_values(&t.generator), g0, "G is held");
    assert_ne!(parameter_values(t.discriminator.as_ref().unwrap()), d0, "D is trained");
    t.position = 0.6;
    let losses = t.step(batch());
    assert!(losses.generator > 0.0);
    assert_ne!(parameter_values(&t.generator), g0, "after the warm-up G is trained");
    assert!(
        TrainConfig { discriminator_warmup: 0.6, ..TrainConfig::quick() }.validate().unwrap_err().0.contains("discriminator_warmup = 0.6")
    );
}
