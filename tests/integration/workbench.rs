//! The real workbench app driven headlessly with egui_kittest on the software Vulkan device:
//! it opens on the embedded data with the bundled checkpoint, a sample is picked by its label,
//! playback, stepping and key-pose jumps move the time as the metrics say, the layout toggles,
//! and a file dialog's answer (scripted) saves the viewport as PNG.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use behave::app::dialogs::{Pick, ScriptedDialogs};
use behave::app::{Command, Startup, Workbench};
use behave::render::scene::Layout;
use eframe::egui;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;

/// What the tests start the app with: the paper-sized set (140 samples keep each test's
/// evaluation short; the default set of 420 is opened by `the_benchmark_is_one_click`),
/// scripted dialogs, annotations in `notes_file`.
fn startup(dialogs: Arc<ScriptedDialogs>, notes_file: PathBuf, skip_baselines: bool) -> Startup {
    Startup {
        data: Some(PathBuf::from("embedded:paper")),
        dialogs: Some(dialogs),
        skip_baselines,
        embedded_annotations: Some(notes_file),
        ..Default::default()
    }
}

/// The app with scripted dialogs, its annotations in a temporary folder (returned: keep it).
fn harness(answers: Vec<(Pick, Option<PathBuf>)>) -> (Harness<'static, Workbench>, tempfile::TempDir) {
    harness_with_notes(answers, tempfile::tempdir().unwrap())
}

/// The same, its annotations in `notes` (`annotations.json` there, maybe written already).
fn harness_with_notes(answers: Vec<(Pick, Option<PathBuf>)>, notes: tempfile::TempDir) -> (Harness<'static, Workbench>, tempfile::TempDir) {
    let dialogs = Arc::new(ScriptedDialogs(Mutex::new(answers)));
    let notes_file = notes.path().join("annotations.json");
    let mut h = Harness::builder()
        .with_size(egui::vec2(1500.0, 950.0))
        .wgpu()
        .build_eframe(move |cc| Workbench::new(cc, startup(dialogs, notes_file, true)));
    wait_until(&mut h, "the data, the model and the evaluation", |w| {
        w.is_ready() && w.state.dataset.is_some() && w.state.evaluation.is_some()
    });
    (h, notes)
}

fn wait_until(h: &mut Harness<'static, Workbench>, what: &str, done: impl Fn(&Workbench) -> bool) {
    let started = Instant::now();
    while !done(h.state()) {
        assert!(started.elapsed() < Duration::from_secs(300), "timed out waiting for {what}; messages: {:?}", h.state().state.messages);
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    h.step();
}

#[test]
fn the_workbench_opens_plays_steps_and_jumps_to_key_poses() {
    let (mut h, _notes) = harness(Vec::new());
    {
        let w = h.state();
        assert_eq!(w.state.sample_names().len(), 140, "the paper-sized embedded set");
        assert!(w.state.model.is_some(), "the bundled checkpoint: {:?}", w.state.messages);
        assert!(w.state.current.is_some(), "a sample is shown from the start");
    }

    // Pick a sample by its label in the browser.
    // (One of the first rows: a click lands where the row is drawn, inside the scroll area.)
    let name = h.state().state.sample_names()[3].clone();
    h.get_by_label(&name).click();
    wait_until(&mut h, "the sample's user skeleton", |w| w.state.current.as_ref().is_some_and(|c| c.name == name && c.user.is_some()));
    let frames = h.state().state.playback.frames;
    assert!(frames > 10);
    assert_eq!(h.state().state.playback.frame(), 0);

    // Play advances the time.
    h.get_by_label("Play").click();
    h.run_steps(4);
    let played = h.state().state.playback.frame();
    assert!(played > 0 && h.state().state.playback.playing, "frame {played}");
    h.get_by_label("Pause").click();
    h.run_steps(1);
    assert!(!h.state().state.playback.playing);

    // Step moves exactly one frame.
    let before = h.state().state.playback.frame();
    h.get_by_label("Step forward").click();
    h.run_steps(1);
    assert_eq!(h.state().state.playback.frame(), (before + 1).min(frames - 1));
    h.get_by_label("Step back").click();
    h.run_steps(1);
    assert_eq!(h.state().state.playback.frame(), before);

    // Key-pose jumps land where the metrics module puts the key poses.
    let (gt, generated) = {
        let c = h.state().state.current.as_ref().unwrap();
        (
            behave::metrics::key_pose(&c.ground_truth().positions).unwrap(),
            behave::metrics::key_pose(&c.generated().unwrap().positions).unwrap(),
        )
    };
    h.get_by_label("Key pose (generated)").click();
    h.run_steps(1);
    assert_eq!(h.state().state.playback.frame(), generated);
    h.get_by_label("Key pose (ground truth)").click();
    h.run_steps(1);
    assert_eq!(h.state().state.playback.frame(), gt);

    // The keyboard: End, Home, →.
    h.key_press(egui::Key::End);
    h.run_steps(1);
    assert_eq!(h.state().state.playback.frame(), frames - 1);
    h.key_press(egui::Key::Home);
    h.run_steps(1);
    assert_eq!(h.state().state.playback.frame(), 0);
    h.key_press(egui::Key::ArrowRight);
    h.run_steps(1);
    assert_eq!(h.state().state.playback.frame(), 1);

    // The viewport toggles overlay / side by side.
    assert_eq!(h.state().state.view.options.layout, Layout::Overlay);
    h.get_by_label("Side by side").click();
    h.run_steps(1);
    assert_eq!(h.state().state.view.options.layout, Layout::SideBySide);
    h.get_by_label("Overlay").click();
    h.run_steps(1);
    assert_eq!(h.state().state.view.options.layout, Layout::Overlay);
}

#[test]
fn save_png_writes_the_viewport_through_the_dialog() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("view.png");
    let (mut h, _notes) = harness(vec![(Pick::SavePng, Some(out.clone()))]);
    h.get_by_label("Save PNG…").click();
    wait_until(&mut h, "the PNG", |_| out.exists());
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    assert!(h.state().state.messages.iter().any(|m| m.text.contains("saved")), "{:?}", h.state().state.messages);
}

#[test]
fn export_writes_the_naoqi_script_and_its_twin() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("shake.py");
    let (mut h, _notes) = harness(vec![(Pick::Export, Some(out.clone()))]);
    h.get_by_label("Export…").click();
    wait_until(&mut h, "the export", |_| out.exists() && out.with_extension("json").exists());
    let script = std::fs::read_to_string(&out).unwrap();
    let name = h.state().state.current.as_ref().unwrap().name.clone();
    assert!(script.contains(&name) && script.contains("angleInterpolation"), "{script:.300}");
}

#[test]
fn a_dataset_that_fails_to_load_is_reported_in_the_window() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("C001P001A005S001.joint"), b"[{not json").unwrap();
    std::fs::write(dir.path().join("C002P001A005S001.joint"), b"[]").unwrap();
    let (mut h, _notes) = harness(vec![(Pick::DataFolder, Some(dir.path().to_path_buf()))]);
    h.get_by_label("Open data…").click();
    wait_until(&mut h, "the error", |w| w.state.messages.iter().any(|m| m.text.contains("C001P001A005S001.joint")));
    // The embedded data is still there.
    assert_eq!(h.state().state.sample_names().len(), 140);
}

#[test]
fn annotate_from_the_timeline_list_jump_delete_undo() {
    let (mut h, notes) = harness(Vec::new());
    let file = notes.path().join("annotations.json");
    let name = h.state().state.current.as_ref().unwrap().name.clone();
    h.get_by_label("Annotations").click();
    h.run_steps(1);
    // A range from the timeline: step to frame 2, start; frame 5, end.
    for _ in 0..2 {
        h.get_by_label("Step forward").click();
        h.run_steps(1);
    }
    h.get_by_label("Start here").click();
    h.run_steps(1);
    for _ in 0..3 {
        h.get_by_label("Step forward").click();
        h.run_steps(1);
    }
    h.get_by_label("End here").click();
    h.run_steps(1);
    h.get_by_label("Add annotation").click();
    h.run_steps(2);
    let a = {
        let store = h.state().state.annotations.as_ref().expect("a store");
        assert_eq!(store.all().len(), 1);
        store.all()[0].clone()
    };
    assert_eq!((a.sample.as_str(), a.start_frame, a.end_frame), (name.as_str(), 2, 5));
    assert!(std::fs::read_to_string(&file).unwrap().contains(&name), "saved at once");

    // Listed; jump to it from elsewhere.
    h.get_by_label("Key pose (generated)").click();
    h.run_steps(1);
    h.get_by_label("Go").click();
    h.run_steps(1);
    assert_eq!(h.state().state.playback.frame(), 2);
    assert_eq!(h.state().state.current.as_ref().unwrap().name, name);

    // Delete, then undo.
    h.get_by_label("Delete").click();
    h.run_steps(1);
    assert!(h.state().state.annotations.as_ref().unwrap().all().is_empty());
    assert!(!std::fs::read_to_string(&file).unwrap().contains(&name));
    h.get_by_label("Undo").click();
    h.run_steps(1);
    assert_eq!(h.state().state.annotations.as_ref().unwrap().all(), std::slice::from_ref(&a));
    assert!(std::fs::read_to_string(&file).unwrap().contains(&name));
}

/// Runs the live handshake toward a preset to its end; the robot's right hand height and the
/// user's at the moment of the handshake, and the user's highest hand position.
fn live_handshake(h: &mut Harness<'static, Workbench>, preset: &str) -> (f32, f32, f32) {
    h.get_by_label(preset).click();
    h.run_steps(1);
    match h.query_by_label("Restart handshake") {
        Some(b) => b.click(),
        None => h.get_by_label("Start handshake").click(),
    }
    h.run_steps(1);
    wait_until(h, "the handshake to end", |w| w.state.handshake.live.is_some() && !w.state.handshake.running);
    let w = h.state();
    let live = w.state.handshake.live.as_ref().unwrap();
    // The robot's hand (where the real robot's would be) at the moment of the handshake.
    let b = live.behaviour(w.state.handshake.reach);
    let k = live.handshake_frame().unwrap();
    let robot = b.right_hand(k).y as f32;
    let user_then = live.user[k].as_ref().and_then(behave::data::placement::right_hand).unwrap().y;
    // Where the user's hand went: its highest point (the handshake), not its end (arm down).
    let user = live.user.iter().flatten().filter_map(behave::data::placement::right_hand).map(|p| p.y).fold(f32::MIN, f32::max);
    assert_eq!(w.state.current.as_ref().unwrap().name, "live handshake", "the viewport shows it");
    (robot, user_then, user)
}

#[test]
fn the_live_handshake_follows_a_preset_up_and_down() {
    let (mut h, _notes) = harness(Vec::new());
    h.get_by_label("Handshake").click();
    h.run_steps(1);
    // With reach (the default): the robot's hand goes up by at least 80 % of the user's hand's
    // move at the moment of the handshake. (The synthetic user holds a low hand higher than its
    // target, where a human responder who does not step could take it: for the 0.40 m between
    // the Low and High targets its hand moves ≈ 0.3 m; docs/handshake.md.)
    assert!(h.state().state.handshake.reach, "reach is on by default");
    let (robot_low, then_low, user_low) = live_handshake(&mut h, "Low");
    let (robot_high, then_high, user_high) = live_handshake(&mut h, "High");
    assert!(user_high > user_low + 0.2, "the user's hand goes where the preset says: {user_low} → {user_high}");
    let hand_move = then_high - then_low;
    assert!(hand_move > 0.2, "the user's hand at the handshake: {then_low} → {then_high}");
    assert!(
        robot_high - robot_low >= 0.8 * hand_move,
        "with reach the robot's hand follows: {robot_low} → {robot_high} for a hand move of {hand_move}"
    );
    // The learned poses alone (the box off) follow too, less far.
    h.get_by_label("Reach").click();
    h.run_steps(1);
    assert!(!h.state().state.handshake.reach);
    let (learned_low, ..) = live_handshake(&mut h, "Low");
    let (learned_high, ..) = live_handshake(&mut h, "High");
    assert!(learned_high > learned_low + 0.01, "the learned hand follows: {learned_low} → {learned_high}");
    // Reach meets the hand: nearer the user's hand at the handshake than the learned pose, at
    // both heights. (Since 2026-12-22 the learned hand rises as far as reach's between these
    // two presets, 0.22 m, from lower down: "follows further" no longer tells them apart.)
    for (reached, learned, hand) in [(robot_low, learned_low, then_low), (robot_high, learned_high, then_high)] {
        assert!(
            (reached - hand).abs() < (learned - hand).abs(),
            "reach meets the hand: {reached} against the learned {learned} for a hand at {hand}"
        );
    }
}

/// The viewport's "+ reach" draws a recorded handshake's generated behaviour with reach: during
/// the handshake the generated Pepper differs from the learned one; outside it (the first
/// frame) it is the same.
#[test]
fn the_viewport_draws_a_recorded_handshake_with_reach() {
    let (mut h, _notes) = harness(Vec::new());
    h.state_mut().command(Command::SelectByName("P010A005S001".into()));
    wait_until(&mut h, "the user", |w| w.state.current.as_ref().is_some_and(|c| c.user.is_some() && c.generated().is_some()));
    let scene_at = |h: &mut Harness<'static, Workbench>, frame: usize| {
        h.state_mut().command(Command::Seek(frame));
        h.run_steps(2);
        h.state().viewport().last_scene().cloned().expect("a scene")
    };
    let (plain_start, plain_mid) = (scene_at(&mut h, 0), scene_at(&mut h, 30));
    h.get_by_label("+ reach").click();
    h.run_steps(1);
    assert!(h.state().state.view.reach);
    let (reach_start, reach_mid) = (scene_at(&mut h, 0), scene_at(&mut h, 30));
    assert_eq!(plain_start, reach_start, "before the handshake nothing changes");
    assert_ne!(plain_mid, reach_mid, "during the handshake the arm reaches");
}

/// A folder with one unreadable sample opens with the rest; the browser says how many were
/// skipped.
#[test]
fn a_folder_with_one_broken_file_opens_with_the_rest_and_a_banner() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("data");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_behave"))
        .args(["synth", "--out", folder.to_str().unwrap(), "--per-scenario", "2", "--scenarios", "A001,A005,A006"])
        .output()
        .unwrap();
    assert!(o.status.success());
    let broken = folder.join("C002P002A006S001.joint");
    let bytes = std::fs::read(&broken).unwrap();
    std::fs::write(&broken, &bytes[..bytes.len() / 2]).unwrap();
    let (mut h, _notes) = harness(vec![(Pick::DataFolder, Some(folder.clone()))]);
    h.get_by_label("Open data…").click();
    wait_until(&mut h, "the folder", |w| w.state.sample_names().len() == 5);
    assert!(h.query_by_label("1 sample(s) skipped: they cannot be read (hover for which)").is_some(), "the banner");
    assert!(h.state().state.messages.iter().any(|m| m.text.contains("P002A006S001")), "{:?}", h.state().state.messages);
}

/// The Scenario scores tab names every method once above the charts (the model in colour, each
/// baseline in its grey), draws each bar's 95 % interval as a whisker, and keeps the charts
/// readable; a snapshot of the tab (on the paper-sized set, to keep the test short).
#[test]
fn the_scenario_scores_say_which_bar_is_which() {
    let dialogs = Arc::new(ScriptedDialogs(Mutex::new(Vec::new())));
    let notes = tempfile::tempdir().unwrap();
    let notes_file = notes.path().join("annotations.json");
    let mut h = Harness::builder()
        .with_size(egui::vec2(1500.0, 950.0))
        .wgpu()
        .build_eframe(move |cc| Workbench::new(cc, startup(dialogs, notes_file, false)));
    wait_until(&mut h, "the evaluation with the baselines", |w| w.is_ready() && w.state.baselines.is_some());
    {
        // What the whiskers are drawn from: every row of every method has its interval.
        let report = &h.state().state.baselines.as_ref().unwrap().report;
        assert!(report.scenarios.values().chain(report.baselines.values().flat_map(|b| b.scenarios.values())).all(|s| s.ci.is_some()));
    }
    h.get_by_label("Scenario scores").click();
    h.run_steps(3);
    for label in ["model", "baseline: stand-still", "baseline: mean-behaviour", "baseline: nearest-neighbour"] {
        assert!(h.query_by_label(label).is_some(), "the legend names {label}");
    }
    // Below the charts: recognition per scenario for every method, and the confusion matrix.
    for label in [
        "Recognised by the behaviour classifier (%)",
        "ground truth",
        "model's behaviours",
        "stand-still",
        "nearest-neighbour",
        "The model's confusion matrix (rows: the sample's class, columns: recognised)",
    ] {
        assert!(h.query_by_label(label).is_some(), "the recognition tables show {label}");
    }
    h.snapshot("scenario-scores");
}

/// The browser's "misrecognised" filter lists exactly the samples whose generated behaviour
/// the bundled classifier recognises as another class, and one click tags the selected one
/// with the class it was mistaken for.
#[test]
fn the_misrecognised_filter_lists_the_failure_candidates_and_one_click_tags_one() {
    let (mut h, notes) = harness(Vec::new());
    let (expected, others, wrong_class): (Vec<String>, Vec<String>, std::collections::BTreeMap<String, String>) = {
        let w = h.state();
        let report = &w.state.evaluation.as_ref().unwrap().report;
        assert!(report.recognition.is_some(), "the window's evaluation recognises behaviours");
        let mut wrong = std::collections::BTreeMap::new();
        let (mut expected, mut others) = (Vec::new(), Vec::new());
        for s in &report.samples {
            let class = s.recognised.clone().expect("every sample recognised");
            let truth = behave::recognition::class_of(s.scenario.parse().unwrap());
            if class != truth {
                wrong.insert(s.name.clone(), class);
                expected.push(s.name.clone());
            } else {
                others.push(s.name.clone());
            }
        }
        (expected, others, wrong)
    };
    assert!(!expected.is_empty(), "the bundled model misrecognises some behaviours (docs/results.md)");
    h.get_by_label("misrecognised").click();
    h.run_steps(3);
    let current = h.state().state.current.as_ref().unwrap().name.clone();
    for name in &expected {
        assert!(h.query_by_label(name).is_some(), "{name} is misrecognised but not listed");
    }
    for name in others.iter().filter(|n| **n != current) {
        assert!(h.query_by_label(name).is_none(), "{name} is recognised but listed");
    }
    h.get_by_label(&format!("{} of {} samples", expected.len(), expected.len() + others.len())).hover();

    // Select the first candidate and tag it.
    let name = expected[0].clone();
    h.get_by_label(&name).click();
    h.run_steps(2);
    assert_eq!(h.state().state.current.as_ref().unwrap().name, name);
    let tag = format!("misrecognised:{}", wrong_class[&name]);
    h.get_by_label(&format!("Tag as {tag}")).click();
    h.run_steps(2);
    let all = h.state().state.annotations.as_ref().expect("a store").all().to_vec();
    assert_eq!(all.len(), 1);
    assert_eq!((all[0].sample.as_str(), all[0].tag.as_str(), all[0].start_frame), (name.as_str(), tag.as_str(), 0));
    assert!(std::fs::read_to_string(notes.path().join("annotations.json")).unwrap().contains(&tag), "saved at once");
}

/// The Benchmark button opens the held-out benchmark (210 samples of performers P101–P130)
/// beside the embedded data, and Training set goes back.
#[test]
fn the_benchmark_is_one_click() {
    let (mut h, _notes) = harness(Vec::new());
    h.get_by_label("Benchmark").click();
    wait_until(&mut h, "the benchmark", |w| w.state.sample_names().len() == 210);
    assert!(h.state().state.sample_names().iter().all(|n| n[1..4].parse::<u16>().unwrap() >= 101), "no training performer");
    assert!(h.state().state.dataset.as_ref().unwrap().describe().starts_with("embedded benchmark"));
    h.get_by_label("Training set").click();
    wait_until(&mut h, "the embedded data again", |w| w.state.sample_names().len() == 420);
}

/// The browser's "Model" column says whether the loaded checkpoint was trained on a sample, not
/// the folder's own split: on the embedded set its training split is "trained"; on a folder of
/// other recordings every sample is "held out".
#[test]
fn the_browser_says_which_samples_the_checkpoint_has_seen() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("other");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_behave"))
        .args(["synth", "--out", folder.to_str().unwrap(), "--per-scenario", "2", "--seed", "9", "--scenarios", "A005,A006"])
        .output()
        .unwrap();
    assert!(o.status.success());
    let (mut h, _notes) = harness(vec![(Pick::DataFolder, Some(folder.clone()))]);
    {
        let report = &h.state().state.evaluation.as_ref().unwrap().report;
        for s in &report.samples {
            assert_eq!(s.seen_by_checkpoint, s.split == "train", "embedded set: {}", s.name);
        }
    }
    assert!(h.query_all_by_label("trained").count() > 0 && h.query_all_by_label("held out").count() > 0);
    h.get_by_label("Open data…").click();
    wait_until(&mut h, "the other folder, evaluated", |w| {
        w.state.sample_names().len() == 4 && w.state.evaluation.as_ref().is_some_and(|e| e.report.samples.len() == 4)
    });
    assert!(h.state().state.evaluation.as_ref().unwrap().report.samples.iter().all(|s| !s.seen_by_checkpoint));
    assert_eq!(h.query_all_by_label("trained").count(), 0, "nothing of another folder was trained on");
    assert_eq!(h.query_all_by_label("held out").count(), 4);
}

/// Panels push commands that the shell applies once per frame, in the order they were
/// pushed: the same commands pushed by a test drive the real app, and two commands in one
/// frame apply in order (select then seek lands on the frame; seek then select starts the
/// new sample at its beginning).
#[test]
fn commands_pushed_in_one_frame_apply_in_order() {
    use behave::app::{Edit, KeyPose, Selection, View};
    let (mut h, _notes) = harness(Vec::new());
    let names = h.state().state.sample_names();
    let (a, b) = (names[1].clone(), names[2].clone());
    let shown = |h: &Harness<'static, Workbench>| h.state().state.current.as_ref().map(|c| (c.selection, c.name.clone())).unwrap();

    // Select, then seek: both in one frame.
    h.state_mut().command(Command::SelectByName(a.clone()));
    h.state_mut().command(Command::Seek(5));
    h.step();
    assert_eq!(shown(&h), (Selection::Sample(1), a.clone()));
    assert_eq!(h.state().state.playback.frame(), 5, "the seek applies after the selection");

    // Seek, then select another sample: the new sample starts at its beginning.
    h.state_mut().command(Command::Seek(7));
    h.state_mut().command(Command::Select(2));
    h.step();
    assert_eq!(shown(&h), (Selection::Sample(2), b.clone()));
    assert_eq!(h.state().state.playback.frame(), 0, "selecting another sample after the seek starts it at 0");

    // Play, step, key-pose jump.
    h.state_mut().command(Command::Play);
    h.run_steps(3);
    assert!(h.state().state.playback.playing);
    h.state_mut().command(Command::Home);
    h.state_mut().command(Command::Step(1));
    h.state_mut().command(Command::Step(1));
    h.step();
    assert!(!h.state().state.playback.playing);
    assert_eq!(h.state().state.playback.frame(), 2);
    wait_until(&mut h, "the generated behaviour", |w| w.state.current.as_ref().is_some_and(|c| c.generated().is_some()));
    let (gt, generated) = h.state().state.key_poses();
    h.state_mut().command(Command::JumpTo(KeyPose::Generated));
    h.step();
    assert_eq!(Some(h.state().state.playback.frame()), generated);
    h.state_mut().command(Command::JumpTo(KeyPose::GroundTruth));
    h.step();
    assert_eq!(Some(h.state().state.playback.frame()), gt);

    // The layout, then the filmstrip on top of it.
    let view = h.state().state.view;
    let side = View { options: behave::render::scene::ViewOptions { layout: Layout::SideBySide, ..view.options }, ..view };
    h.state_mut().command(Command::SetView(side));
    h.state_mut().command(Command::SetView(View { filmstrip: true, ..side }));
    h.run_steps(2);
    assert_eq!(h.state().state.view.options.layout, Layout::SideBySide);
    assert!(h.state().state.view.filmstrip);

    // Annotate, then undo in the same frame: nothing is left.
    let add = Command::Annotate(Edit::Add { sample: b.clone(), range: (1, 4), tag: "other".into(), note: "from a test".into() });
    h.state_mut().command(add.clone());
    h.step();
    assert_eq!(h.state().state.annotations.as_ref().unwrap().all().len(), 1);
    h.state_mut().command(add);
    h.state_mut().command(Command::Annotate(Edit::Undo));
    h.step();
    let all = h.state().state.annotations.as_ref().unwrap().all().to_vec();
    assert_eq!(all.len(), 1, "the second add was undone in the same frame");
    assert_eq!((all[0].sample.as_str(), all[0].start_frame, all[0].end_frame, all[0].note.as_str()), (b.as_str(), 1, 4, "from a test"));

    // The live handshake is a selection of its own; leaving it returns to the sample.
    h.state_mut().command(Command::StartHandshake);
    h.step();
    assert_eq!(shown(&h).0, Selection::LiveHandshake { back_to: Some(2) });
    h.state_mut().command(Command::LeaveHandshake);
    h.step();
    assert_eq!(shown(&h), (Selection::Sample(2), b));
    assert!(h.state().state.handshake.live.is_none());

    // The browser lays out only the rows in view, and brings a sample selected elsewhere into it.
    let last = names.last().unwrap().clone();
    h.state_mut().command(Command::SelectByName(last.clone()));
    h.run_steps(3);
    assert!(h.query_by_label(&last).is_some(), "the selected last row is scrolled into view");
    assert!(h.query_by_label(&names[0]).is_none(), "the first row is out of view and not laid out");
}

/// Every corner of the box `lo`..`hi` projects inside a `size` view of `camera`.
fn inside(camera: &behave::render::OrbitCamera, (lo, hi): (glam::Vec3, glam::Vec3), [w, h]: [u32; 2]) -> Result<(), String> {
    let (w, h) = (w as f32, h as f32);
    for x in [lo.x, hi.x] {
        for y in [lo.y, hi.y] {
            for z in [lo.z, hi.z] {
                let p = glam::Vec3::new(x, y, z);
                match camera.project(p, w, h) {
                    Some([u, v]) if (0.0..=w).contains(&u) && (0.0..=h).contains(&v) => {}
                    at => return Err(format!("{p} lands at {at:?} in {w}×{h}")),
                }
            }
        }
    }
    Ok(())
}

/// How tall the filmstrip's user and generated robot are drawn, in pixels: in each column (a
/// pose), the vertical extent on screen of the user and of the generated robot; the medians
/// over the columns (a raised arm or a bow moves one column's figure, not the median).
fn drawn_heights(h: &Harness<'static, Workbench>) -> (f32, f32) {
    use behave::data::placement::FLOOR_Y;
    use behave::render::scene::{FILM_SPACING_M, FilmRows, colors, filmstrip_slot};
    let vp = h.state().viewport();
    let (scene, camera, [w, hh]) = (vp.last_scene().unwrap(), vp.camera(), vp.size().unwrap());
    let rows = FilmRows::new(&h.state().state.view.options, true);
    let points = scene
        .frustums
        .iter()
        .flat_map(|p| [(p.a, p.color), (p.b, p.color)])
        .chain(scene.ellipsoids.iter().flat_map(|p| [(p.a - glam::Vec3::Y * p.b.y, p.color), (p.a + glam::Vec3::Y * p.b.y, p.color)]));
    // One time caption a pose: the number of poses; each pose's slot, its user's row and its
    // generated robot's row.
    let n = vp.labels().iter().filter(|l| l.text.strip_suffix(" s").is_some_and(|t| t.parse::<f64>().is_ok())).count();
    let (generated, truth, user) = (rows.generated.unwrap(), rows.ground_truth.unwrap(), rows.user.unwrap());
    let figure_at = |p: glam::Vec3, figure: usize| {
        (0..n).find(|&i| {
            let slot = filmstrip_slot(i, n, &rows);
            let (lo, hi) = if figure == 0 { (user, user + 2.1) } else { (generated, truth) };
            (slot.x - p.x).abs() < FILM_SPACING_M * 0.5 && p.y > slot.y + FLOOR_Y + lo - 0.05 && p.y < slot.y + FLOOR_Y + hi - 0.05
        })
    };
    // Column → (user's top and bottom on screen, robot's).
    let mut columns: std::collections::BTreeMap<usize, [(f32, f32); 2]> = Default::default();
    for (p, color) in points {
        let Some([_, v]) = camera.project(p, w as f32, hh as f32) else { continue };
        let figure = match color {
            c if c[..3] == colors::USER[..3] => 0,
            c if c == colors::GRID => continue,
            _ => 1,
        };
        let Some(column) = figure_at(p, figure) else { continue };
        let e = &mut columns.entry(column).or_insert([(f32::MAX, f32::MIN); 2])[figure];
        *e = (e.0.min(v), e.1.max(v));
    }
    let median = |figure: usize| {
        let mut v: Vec<f32> = columns.values().map(|c| c[figure].1 - c[figure].0).filter(|d| *d > 0.0).collect();
        v.sort_by(f32::total_cmp);
        v[v.len() / 2]
    };
    (median(0), median(1))
}

/// No two captions over the view overlap.
fn no_label_overlaps(labels: &[behave::app::Label]) {
    for (i, a) in labels.iter().enumerate() {
        for b in &labels[i + 1..] {
            assert!(!a.rect.intersects(b.rect), "{:?} at {:?} overlaps {:?} at {:?}", a.text, a.rect, b.text, b.rect);
        }
    }
}

/// The filmstrip opens framed on its whole strip — the longest sample's, users' row included —
/// without "Reset camera"; the live handshake opens on its side view, where the two hands and
/// the target are seen apart; leaving either gives back the camera the sample had. Snapshots
/// of both.
#[test]
fn the_filmstrip_and_the_live_handshake_open_framed_and_give_the_camera_back() {
    use behave::app::{Framing, Selection};
    let (mut h, _notes) = harness(Vec::new());
    let longest = {
        let data = h.state().state.dataset.as_ref().unwrap();
        (0..data.samples.len()).max_by_key(|&i| data.samples[i].features.len()).unwrap()
    };
    h.state_mut().command(Command::Select(longest));
    wait_until(&mut h, "the longest sample's user", |w| {
        w.state.current.as_ref().is_some_and(|c| c.selection == Selection::Sample(longest) && c.user.is_some() && c.generated().is_some())
    });
    h.run_steps(2);
    let free = h.state().viewport().camera();

    h.get_by_label("Filmstrip").click();
    h.run_steps(3);
    let vp = h.state().viewport();
    assert_eq!(vp.framing(), Framing::Filmstrip(Selection::Sample(longest)));
    let bounds = vp.last_scene().and_then(|s| s.bounds()).expect("a strip was drawn");
    inside(&vp.camera(), bounds, vp.size().unwrap()).unwrap_or_else(|e| panic!("the first view of the strip cuts it: {e}"));
    // Readable: the robot drawn at its real height beside the user's (Pepper 1.2 m), and no
    // caption over another.
    let (user_px, robot_px) = drawn_heights(&h);
    assert!(robot_px >= 0.6 * user_px, "the robot is drawn {robot_px:.0} px tall against the user's {user_px:.0} px");
    no_label_overlaps(h.state().viewport().labels());
    assert!(h.state().viewport().labels().iter().any(|l| l.text.starts_with("key (")), "the key poses are named");
    h.snapshot("workbench-filmstrip");
    h.get_by_label("Filmstrip").click();
    h.run_steps(2);
    assert_eq!(h.state().viewport().framing(), Framing::Free);
    assert_eq!(h.state().viewport().camera(), free, "leaving the filmstrip gives the sample's camera back");

    // (The Handshake tab's button pushes this command; `the_live_handshake_follows_a_preset_up_and_down` clicks it.)
    h.state_mut().command(Command::StartHandshake);
    h.run_steps(1);
    assert!(h.state().state.handshake.live.is_some(), "started: {:?}", h.state().state.handshake.error);
    wait_until(&mut h, "the handshake to end", |w| w.state.handshake.live.is_some() && !w.state.handshake.running);
    // Back to the moment of the handshake, where the hands meet.
    let k = h.state().state.handshake.live.as_ref().unwrap().handshake_frame().expect("a handshake frame");
    h.state_mut().command(Command::Seek(k));
    h.run_steps(2);
    let vp = h.state().viewport();
    assert_eq!(vp.framing(), Framing::Handshake);
    assert_ne!(vp.camera(), free);
    let bounds = vp.last_scene().and_then(|s| s.bounds()).unwrap();
    inside(&vp.camera(), bounds, vp.size().unwrap()).unwrap_or_else(|e| panic!("the handshake is not all in view: {e}"));
    h.snapshot("workbench-live-handshake");
    h.state_mut().command(Command::LeaveHandshake);
    h.run_steps(2);
    assert_eq!(h.state().viewport().framing(), Framing::Free);
    assert_eq!(h.state().viewport().camera(), free, "leaving the live handshake gives the sample's camera back");
}

/// The Live tab runs `behave live` in the window: a stream sent to it shows the user and the
/// robot's commands in the view, the link's health in the tab, and Stop finishes the recording.
/// With `BEHAVE_DOCS_SCREENSHOT=1` it also writes docs/live.png.
#[test]
fn the_live_source_shows_a_streamed_user_and_the_robots_answer() {
    use behave::app::Tab;
    let (mut h, _notes) = harness(Vec::new());
    let rec = tempfile::tempdir().unwrap();
    h.state_mut().command(Command::SetTab(Tab::Live));
    h.state_mut().command(Command::SetLiveForm {
        from: "tcp://127.0.0.1:0".into(),
        to: String::new(),
        reach: true,
        record: rec.path().display().to_string(),
    });
    h.run_steps(2);
    h.get_by_label("Start live").click();
    wait_until(&mut h, "the loop listening", |w| !w.state.live.status.listening.is_empty());
    let url = behave::live::Endpoint::parse(&h.state().state.live.status.listening).unwrap();
    let data =
        behave::data::Dataset::synthetic(&behave::data::synthetic::SynthConfig::new(3, 1, vec![behave::data::ScenarioId(5)])).unwrap();
    let file = data.raw_sample(0).unwrap().unwrap().c001;
    let sender = std::thread::spawn(move || behave::live::stream(&file, &url, 1.0, 1));
    wait_until(&mut h, "30 live steps", |w| w.state.live.commanded.len() >= 30);
    let current = h.state().state.current.as_ref().unwrap();
    assert!(matches!(current.selection, behave::app::Selection::LiveStream { .. }));
    assert!(current.user.as_ref().unwrap().iter().flatten().count() > 20, "the user is shown");
    h.run_steps(2);
    assert!(h.state().viewport().last_scene().is_some_and(|s| !s.is_empty()));
    assert!(h.query_by_label("Stop live").is_some());
    if std::env::var("BEHAVE_DOCS_SCREENSHOT").as_deref() == Ok("1") {
        let image = h.render().expect("a render");
        image.save(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/live.png")).unwrap();
    }
    sender.join().unwrap().unwrap();
    h.get_by_label("Stop live").click();
    wait_until(&mut h, "the loop to stop", |w| !w.state.live.running());
    let outcome = h.state().state.live.outcome.clone().unwrap();
    assert!(matches!(&outcome, behave::app::live::Outcome::Stopped(o) if o.starts_with("recorded P900A000S001")), "{outcome:?}");
    assert!(rec.path().join("C002P900A000S001.joint").exists());
}

/// A checkpoint that samples: the window evaluates 8 draws of every sample, the viewport's
/// toolbar gains Seed and Resample, and Resample draws every sample again under the next seed
/// (other behaviours; draw 0 still the one drawn solid).
#[test]
fn a_sampling_checkpoint_shows_its_draws_and_resamples() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("few");
    let run = dir.path().join("run");
    let behave = |args: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_behave")).args(args).output().unwrap();
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    };
    behave(&["synth", "--out", folder.to_str().unwrap(), "--per-scenario", "2", "--seed", "9", "--scenarios", "A005,A006"]);
    behave(&[
        "train",
        "--data",
        "embedded:paper",
        "--preset",
        "tiny",
        "--epochs",
        "1",
        "--noise-dim",
        "4",
        "--set",
        "energy_weight=5",
        "--set",
        "max_batches=1",
        "--quiet",
        "--out",
        run.to_str().unwrap(),
    ]);
    let ck = run.join("best.ckpt");
    let (mut h, _notes) = harness(vec![(Pick::DataFolder, Some(folder.clone())), (Pick::Checkpoint, Some(ck.clone()))]);
    assert_eq!(h.query_all_by_label("Resample").count(), 0, "the bundled checkpoint is deterministic");
    h.get_by_label("Open data…").click();
    wait_until(&mut h, "the folder, evaluated", |w| w.state.evaluation.as_ref().is_some_and(|e| e.report.samples.len() == 4));
    h.get_by_label("Open checkpoint…").click();
    wait_until(&mut h, "the sampling checkpoint, evaluated", |w| {
        w.state.model.as_ref().is_some_and(|m| m.checkpoint.header.model.samples())
            && w.state.evaluation.as_ref().is_some_and(|e| e.results.iter().all(|r| r.draws.len() == 8))
    });
    let draws = |w: &Workbench| w.state.evaluation.as_ref().unwrap().results[0].draws.clone();
    let first = draws(h.state());
    assert_eq!(first[0], h.state().state.evaluation.as_ref().unwrap().results[0].generated, "draw 0 is drawn solid");
    assert!(first.windows(2).all(|p| p[0] != p[1]), "the draws differ");
    assert!(h.state().state.evaluation.as_ref().unwrap().report.samples.iter().all(|s| s.draws.is_some()));
    h.get_by_label("Seed");
    h.get_by_label("Resample").click();
    wait_until(&mut h, "the draws under seed 1", |w| {
        w.state.draw_seed == 1 && w.state.evaluation.as_ref().is_some_and(|e| e.results.iter().all(|r| r.draws.len() == 8))
    });
    assert_ne!(draws(h.state()), first, "another seed, other draws");
}

/// The Live tab's camera source: "Video or photo…" picks a photograph of a person, the loop
/// answers her, and the view shows the camera's image in its corner with her joints on it and
/// who the camera sees. The robot's last pose and the legend's time differ by a step or two
/// between runs; the snapshot allows for that many pixels. With `BEHAVE_DOCS_SCREENSHOT=1` it
/// also writes docs/live-camera.png (taken while running, the link's health in the tab).
#[test]
fn the_live_tab_takes_a_person_from_a_photograph() {
    use behave::app::Tab;
    let Some(photos) = crate::camera::photos() else { return };
    let (mut h, _notes) = harness(vec![(Pick::CameraFile, Some(photos.join("astronaut.png")))]);
    h.state_mut().command(Command::SetTab(Tab::Live));
    h.run_steps(2);
    h.get_by_label("Video or photo…").click();
    wait_until(&mut h, "the photograph as the source", |w| w.state.live.from.starts_with("image://"));
    h.get_by_label("Start live").click();
    wait_until(&mut h, "15 steps answering the photographed person", |w| {
        w.state.live.commanded.len() >= 15 && w.state.live.status.camera.as_ref().is_some_and(|c| c.thumb.is_some())
    });
    h.run_steps(3);
    let labels: Vec<String> = h.state().viewport().labels().iter().map(|l| l.text.clone()).collect();
    assert!(labels.iter().any(|l| l.starts_with("camera: the user at")), "{labels:?}");
    let camera = h.state().state.live.status.camera.clone().unwrap();
    assert_eq!((camera.people, camera.counts.no_person), (1, 0));
    assert!(h.query_by_label_contains("1 person at").is_some(), "the tab says who the camera sees");
    if std::env::var("BEHAVE_DOCS_SCREENSHOT").as_deref() == Ok("1") {
        let image = h.render().expect("a render");
        image.save(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/live-camera.png")).unwrap();
    }
    h.get_by_label("Stop live").click();
    wait_until(&mut h, "the loop to stop", |w| !w.state.live.running());
    h.run_steps(3);
    let options = egui_kittest::SnapshotOptions::new().max_failed_pixels(25_000usize);
    h.snapshot_options("workbench-live-camera", &options);
}

/// Suggested failures in the window: amber on the timeline, listed to review; A accepts the one
/// at the playhead, R rejects it, Ctrl+Z and the Undo button take either back, the row's
/// buttons do the same; the file holds what was decided.
#[test]
fn suggested_failures_are_reviewed_with_one_key_each_and_undone() {
    use behave::app::Tab;
    use behave::suggest::{FailureKind, Suggestion};
    let notes = tempfile::tempdir().unwrap();
    let file = notes.path().join("annotations.json");
    let found = |kind, range: (usize, usize), note: &str| Suggestion {
        sample: "P001A001S001".into(),
        kind,
        start_frame: range.0,
        end_frame: range.1,
        note: note.into(),
    };
    behave::annotate::Store::open(&file)
        .unwrap()
        .add_suggestions(
            &[
                found(FailureKind::StareForBow, (0, 20), "recognised as stare (97 %), a bow is due"),
                found(FailureKind::JointLimit, (30, 40), "RShoulderRoll held at its limit -1.562 rad for 1.1 s"),
            ],
            "earlier.ckpt",
        )
        .unwrap();
    let (mut h, _notes) = harness_with_notes(Vec::new(), notes);
    let tags = |h: &Harness<'static, Workbench>| -> Vec<String> {
        h.state().state.annotations.as_ref().unwrap().all().iter().map(|a| a.tag.clone()).collect()
    };
    let on_disk = || -> Vec<String> { behave::annotate::Store::open(&file).unwrap().all().iter().map(|a| a.tag.clone()).collect() };
    assert_eq!(tags(&h), ["suggested:stare-for-bow", "suggested:joint-limit"]);
    h.state_mut().command(Command::SelectByName("P001A001S001".into()));
    h.state_mut().command(Command::SetTab(Tab::Annotations));
    h.state_mut().command(Command::Seek(5));
    h.run_steps(3);
    h.key_press(egui::Key::A);
    h.run_steps(2);
    assert_eq!(tags(&h), ["stare-for-bow", "suggested:joint-limit"], "A accepts the one at the playhead");
    h.state_mut().command(Command::Seek(35));
    h.run_steps(2);
    h.key_press(egui::Key::R);
    h.run_steps(2);
    assert_eq!(tags(&h), ["stare-for-bow", "rejected:joint-limit"]);
    assert_eq!(on_disk(), tags(&h), "saved at once");
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(2);
    assert_eq!(tags(&h), ["stare-for-bow", "suggested:joint-limit"], "Ctrl+Z takes the rejection back");
    h.get_by_label("Reject").click();
    h.run_steps(2);
    assert_eq!(tags(&h), ["stare-for-bow", "rejected:joint-limit"], "the row's Reject");
    h.get_by_label("Undo").click();
    h.run_steps(2);
    assert_eq!(tags(&h), ["stare-for-bow", "suggested:joint-limit"], "the Undo button");
    assert_eq!(on_disk(), tags(&h));
    h.run_steps(2);
    h.snapshot("workbench-suggestions");
}

/// Scenario scores, "Annotated only": the annotated ranges per tag beside the rest (the same
/// report as `behave eval --annotated`), refreshed when an annotation is added.
#[test]
fn scenario_scores_switch_to_the_annotated_ranges() {
    use behave::app::Tab;
    let notes = tempfile::tempdir().unwrap();
    let file = notes.path().join("annotations.json");
    behave::annotate::Store::open(&file).unwrap().add("P001A001S001", (10, 30), "too late", "", None).unwrap();
    let (mut h, _notes) = harness_with_notes(Vec::new(), notes);
    h.state_mut().command(Command::SetTab(Tab::Scenarios));
    h.run_steps(2);
    assert!(h.query_by_label("annotated ranges").is_none());
    h.get_by_label("Annotated only").click();
    h.run_steps(3);
    assert_eq!(h.query_all_by_label("too late").count(), 2, "its ranges and the rest");
    h.get_by_label("annotated ranges");
    h.state_mut().command(Command::Annotate(behave::app::Edit::Add {
        sample: "P002A001S001".into(),
        range: (0, 5),
        tag: "jitter".into(),
        note: String::new(),
    }));
    h.run_steps(3);
    assert_eq!(h.query_all_by_label("jitter").count(), 2, "a new tag appears");
    h.get_by_label("Annotated only").click();
    h.run_steps(2);
    assert!(h.query_by_label("annotated ranges").is_none(), "back to the bars");
}

/// The A/B view: "Compare with…" opens checkpoint B beside the bundled A; both behaviours are
/// drawn (B thin, in its own colour, in the legend), the browser has B's S1–S3 and B − A, an
/// annotated failure is judged fixed or still failing under B as its rule says, the filter lists
/// the samples B fixed, still fails or fails newly, and Close B goes back to A alone.
#[test]
fn two_checkpoints_side_by_side_judge_the_annotated_failures() {
    use behave::app::VersusFilter;
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_behave"))
        .args(["train", "--data", "embedded:paper", "--preset", "tiny", "--epochs", "1", "--set", "max_batches=1", "--quiet", "--out"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (mut h, _notes) = harness(vec![(Pick::CheckpointB, Some(run.join("best.ckpt")))]);
    assert!(h.query_by_label("B − A").is_none());
    h.get_by_label("Compare with…").click();
    wait_until(&mut h, "checkpoint B evaluated and judged", |w| w.state.versus.as_ref().is_some_and(|v| v.report.is_some()));
    let findings = h.state().state.versus.as_ref().unwrap().findings.clone().unwrap();
    // An annotation on A's first failure, tagged with its rule: fixed or still failing under B,
    // as B's findings on that range say.
    let f = findings.0.first().expect("the bundled checkpoint fails somewhere on the paper-sized set").clone();
    h.state_mut().command(Command::Annotate(behave::app::Edit::Add {
        sample: f.sample.clone(),
        range: (f.start_frame, f.end_frame),
        tag: f.kind.name().into(),
        note: String::new(),
    }));
    h.run_steps(3);
    let report = h.state().state.versus.as_ref().unwrap().report.clone().unwrap();
    assert_eq!(report.annotated.len(), 1, "the new annotation is compared at once");
    let still =
        findings.1.iter().any(|g| g.sample == f.sample && g.kind == f.kind && g.start_frame <= f.end_frame && f.start_frame <= g.end_frame);
    let expected = if still { behave::ab::Outcome::StillFailing } else { behave::ab::Outcome::Fixed };
    assert_eq!(report.annotated[0].outcome, expected);
    h.get_by_label("B − A");
    h.get_by_label("B: S1 / S2 / S3");
    h.state_mut().command(Command::SelectByName(f.sample.clone()));
    h.run_steps(3);
    let legend: Vec<String> = h.state().viewport().labels().iter().map(|l| l.text.clone()).collect();
    assert!(legend.iter().any(|t| t == "B (thin)") && legend.iter().any(|t| t == "A (generated)"), "{legend:?}");
    no_label_overlaps(h.state().viewport().labels());
    // The filter (the browser's A/B menu) lists exactly the samples the report names.
    let total = h.state().state.dataset.as_ref().unwrap().samples.len();
    for filter in VersusFilter::ALL {
        let n = filter.count(&report);
        h.get_by_label_contains("A/B (B:").click();
        h.run_steps(2);
        let option = format!("{} under B ({n})", filter.name());
        h.get_by_label(&option).click();
        h.run_steps(3);
        h.get_by_label(&format!("{n} of {total} samples"));
    }
    h.get_by_label_contains("A/B (B:").click();
    h.run_steps(2);
    let annotated = if still { VersusFilter::StillFailing } else { VersusFilter::Fixed };
    h.get_by_label(&format!("{} under B (1)", annotated.name())).click();
    h.run_steps(3);
    h.get_by_label(&format!("1 of {total} samples"));
    h.state_mut().command(Command::JumpTo(behave::app::KeyPose::Generated));
    h.run_steps(3);
    h.snapshot("workbench-ab");
    h.get_by_label("Close B").click();
    h.run_steps(3);
    assert!(h.state().state.versus.is_none() && h.query_by_label("B − A").is_none(), "A alone again");
}
