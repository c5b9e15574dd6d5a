//! The import check (`scripts/import-circles`, run by `.ci/run`) finds what it is for, on small
//! trees written here: a circle hidden behind a sibling's re-export, an import from a layer
//! above, a module file beside its folder; and passes a tree without them.

use std::path::Path;
use std::process::Command;

fn write(root: &Path, files: &[(&str, &str)]) {
    for (path, text) in files {
        let p = root.join(path);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }
}

/// The check's exit status and output on a tree.
fn check(files: &[(&str, &str)]) -> (bool, String) {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), files);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/import-circles");
    let out = Command::new("python3").arg(script).arg("--src").arg(dir.path()).output().expect("python3 runs the check");
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned())
}

const LIB: (&str, &str) = ("lib.rs", "pub mod app;\npub mod data;\npub mod render;\n");
const DATA: (&str, &str) = ("data/mod.rs", "pub fn frames() -> usize { 3 }\n");
const RENDER: (&str, &str) = ("render/mod.rs", "pub fn draw() -> usize { crate::data::frames() }\n");

#[test]
fn a_clean_tree_passes() {
    let app =
        ("app/mod.rs", "mod view;\nmod state;\npub use view::Tab;\npub fn open() -> state::State { state::State { tab: view::Tab } }\n");
    let view = ("app/view.rs", "pub struct Tab;\n");
    let state = ("app/state.rs", "pub struct State { pub tab: super::view::Tab }\n");
    let (ok, out) = check(&[LIB, DATA, RENDER, app, view, state]);
    assert!(ok, "{out}");
    assert!(out.contains("0 circular groups") && out.contains("0 imports from a layer above"), "{out}");
}

#[test]
fn a_circle_behind_a_siblings_re_export_is_found() {
    let app = ("app/mod.rs", "mod view;\nmod state;\nmod settings;\nmod train;\n");
    let view = ("app/view.rs", "pub enum Tab { Sample }\n");
    // state passes view's Tab on; settings names it through state, written inline in a type.
    let state = ("app/state.rs", "pub use super::view::Tab;\nuse super::train::Run;\npub struct State { pub run: Run }\n");
    let settings = ("app/settings.rs", "pub struct Settings { pub tab: super::state::Tab }\n");
    let train =
        ("app/train.rs", "pub struct Run;\npub fn path() { let _ = super::settings::Settings { tab: super::view::Tab::Sample }; }\n");
    let (ok, out) = check(&[LIB, DATA, RENDER, app, view, state, settings, train]);
    assert!(!ok, "{out}");
    assert!(out.contains("app/settings, app/state, app/train"), "{out}");
}

#[test]
fn an_import_from_a_layer_above_is_found() {
    let data = ("data/mod.rs", "pub fn frames() -> usize { crate::render::draw() }\n");
    let render = ("render/mod.rs", "pub fn draw() -> usize { 3 }\n");
    let app = ("app/mod.rs", "");
    let (ok, out) = check(&[LIB, data, render, app]);
    assert!(!ok, "{out}");
    assert!(out.contains("data (data) -> render (views)"), "{out}");
}

#[test]
fn a_module_file_beside_its_folder_is_found() {
    let app = ("app.rs", "mod view;\n");
    let view = ("app/view.rs", "pub struct Tab;\n");
    let (ok, out) = check(&[LIB, DATA, RENDER, app, view]);
    assert!(!ok, "{out}");
    assert!(out.contains("src/app.rs") || out.contains("app.rs"), "{out}");
}
