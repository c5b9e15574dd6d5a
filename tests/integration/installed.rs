//! A copy of the built binary, run from another folder with the source tree out of reach, finds
//! the bundled checkpoint (it is inside the binary): `behave eval` scores with it and the
//! workbench opens on it. The source tree is hidden under an empty tmpfs in a private mount
//! namespace (`unshare -m`), which needs root; with `BEHAVE_REQUIRE_NAMESPACES=1` (CI) a
//! machine without root, `unshare` or `xvfb-run` fails the test instead of skipping it.

use std::process::Command;

fn can_hide_the_source_tree() -> Result<(), String> {
    let uid = Command::new("id").arg("-u").output().map_err(|e| format!("id: {e}"))?;
    if String::from_utf8_lossy(&uid.stdout).trim() != "0" {
        return Err("not root".into());
    }
    for tool in ["unshare", "xvfb-run"] {
        if Command::new("sh").args(["-c", &format!("command -v {tool}")]).output().map(|o| !o.status.success()).unwrap_or(true) {
            return Err(format!("no {tool}"));
        }
    }
    Ok(())
}

#[test]
fn a_copied_binary_evaluates_and_opens_the_workbench_with_the_source_tree_hidden() {
    if let Err(why) = can_hide_the_source_tree() {
        crate::support::skip_without("BEHAVE_REQUIRE_NAMESPACES", &why);
        return;
    }
    let work = tempfile::tempdir().unwrap();
    let binary = work.path().join("behave");
    std::fs::copy(env!("CARGO_BIN_EXE_behave"), &binary).unwrap();
    let src = env!("CARGO_MANIFEST_DIR");
    // Paths travel as environment variables, never inside the script's text.
    let script = r#"set -e
mount -t tmpfs tmpfs "$SRC"
if [ -e "$SRC/Cargo.toml" ]; then echo "the source tree is still visible" >&2; exit 3; fi
cd "$WORK"
./behave eval --no-baselines --quiet --json eval.json
xvfb-run -a -s "-screen 0 1600x1000x24" ./behave view --sample P003A005S001 --screenshot shot.png
"#;
    let o = Command::new("unshare")
        .args(["-m", "--propagation", "private", "sh", "-c", script])
        .current_dir(work.path())
        .env("SRC", src)
        .env("WORK", work.path())
        .env("HOME", work.path())
        .env("XDG_CACHE_HOME", work.path().join("cache"))
        .env("BEHAVE_CONFIG_DIR", work.path().join("config"))
        .output()
        .unwrap();
    assert!(o.status.success(), "in the namespace: {}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    // Outside the namespace the source tree is still there.
    assert!(std::path::Path::new(src).join("Cargo.toml").exists());

    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(work.path().join("eval.json")).unwrap()).unwrap();
    let text = report.to_string();
    assert!(text.contains("full"), "the report names the bundled full-variant checkpoint: {}", &text[..text.len().min(400)]);
    let rows = report["samples"].as_array().map(|a| a.len()).unwrap_or(0);
    assert!(rows > 0, "per-sample results: {}", &text[..text.len().min(400)]);
    // The bundled checkpoint and its log were written from the binary into the cache.
    let cached: Vec<_> = std::fs::read_dir(work.path().join("cache/behave")).unwrap().flatten().map(|e| e.path()).collect();
    assert!(cached.iter().any(|d| d.join("full.ckpt").exists() && d.join("train.jsonl").exists()), "{cached:?}");

    // The window showed a generated pose (orange), so the checkpoint loaded.
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(work.path().join("shot.png")).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    let orange = buf.chunks(4).filter(|p| p[0] > 60 && p[0] as f32 > 1.12 * p[1] as f32 && p[1] as f32 > 1.05 * p[2] as f32).count();
    assert!(orange > 500, "the generated pose ({orange} orange pixels)");
}
