//! `behave stream` → `behave live` over loopback (TCP, UDP, an LSL outlet): the same angles as
//! `behave generate`, a
//! simulated Pepper served over a real libqi session (`tests/naoqi/sim_pepper.py`: it moves as
//! setAngles moves a robot) receiving the loop's commands (and the offline export's call), the
//! robot prepared and given back on every exit, its motion smooth, a slow robot, fuzzed input
//! counted without a stop, silence and reconnection, a kill −9 that loses nothing recorded,
//! Ctrl-C that finishes the recording, and a NAOqi 2.9 robot's TLS port with its credentials.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use behave::data::format::JointFile;
use behave::robot::PepperJoint;
use behave::robot::kinematics::UpperBody;

pub(crate) fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_behave"));
    c.env("BURN_DEVICE", "flex");
    c
}

/// A synthetic C001 file whose first frame's user is tracked, copied alone into `dir` (so
/// `behave generate --user` starts the robot at rest, as the live loop does).
fn a_user_file(dir: &Path, scenario: &str) -> PathBuf {
    let data = dir.join("data");
    let o = bin().args(["synth", "--per-scenario", "3", "--seed", "11", "--scenarios", scenario, "--out"]).arg(&data).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut names: Vec<PathBuf> = std::fs::read_dir(&data)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.file_name().unwrap().to_str().unwrap().starts_with("C001"))
        .collect();
    names.sort();
    for p in names {
        let f = JointFile::read(&p).unwrap();
        if f.frames[0].body(1).and_then(UpperBody::from_body).is_some() {
            let out = dir.join(p.file_name().unwrap());
            std::fs::copy(&p, &out).unwrap();
            return out;
        }
    }
    panic!("no sample with a tracked first frame");
}

/// A synthetic C001 file of `scenario`, copied alone into `dir`.
fn any_user_file(dir: &Path, scenario: &str) -> PathBuf {
    let data = dir.join("data");
    let o = bin().args(["synth", "--per-scenario", "1", "--seed", "11", "--scenarios", scenario, "--out"]).arg(&data).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let p = std::fs::read_dir(&data)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.file_name().unwrap().to_str().unwrap().starts_with("C001"))
        .unwrap();
    let out = dir.join(p.file_name().unwrap());
    std::fs::copy(&p, &out).unwrap();
    out
}

/// A running `behave live` and the address it listens on.
pub(crate) struct Live {
    child: Child,
    pub(crate) url: String,
    stderr: std::sync::mpsc::Receiver<String>,
    _config: Option<tempfile::TempDir>,
}

impl Live {
    /// `behave live ARGS` with a configuration folder of its own (where the robot's saved
    /// state goes while it runs).
    pub(crate) fn start(args: &[&str]) -> Live {
        let config = tempfile::tempdir().unwrap();
        let mut live = Live::start_with(config.path(), args);
        live._config = Some(config);
        live
    }

    /// `behave live ARGS` with `config` as its configuration folder.
    fn start_with(config: &Path, args: &[&str]) -> Live {
        let mut child =
            bin().arg("live").args(args).env("BEHAVE_CONFIG_DIR", config).stderr(Stdio::piped()).stdout(Stdio::null()).spawn().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        let err = child.stderr.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let deadline = Instant::now() + Duration::from_secs(60);
        let url = loop {
            let Ok(line) = rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) else {
                let _ = child.kill();
                let _ = child.wait();
                panic!("`behave live` never said where it listens");
            };
            if let Some(url) = line.strip_prefix("listening on ") {
                break url.to_string();
            }
        };
        Live { child, url, stderr: rx, _config: None }
    }

    pub(crate) fn wait(mut self) -> Vec<String> {
        let status = self.child.wait().unwrap();
        let lines: Vec<String> = self.stderr.iter().collect();
        assert!(status.success(), "behave live: {status}\n{}", lines.join("\n"));
        lines
    }
}

fn stream(file: &Path, url: &str, extra: &[&str]) {
    let o = bin().arg("stream").arg(file).args(["--to", url]).args(extra).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn generated_angles(behaviour: &serde_json::Value, episode: usize, key: &str) -> Vec<Vec<f64>> {
    behaviour["episodes"][episode][key]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["angles"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect())
        .collect()
}

pub(crate) fn link_log(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

pub(crate) fn last_health(log: &[serde_json::Value]) -> &serde_json::Value {
    &log.iter().rev().find(|l| l.get("health").is_some()).expect("a health line")["health"]
}

#[test]
fn a_streamed_recording_gives_the_angles_generate_gives_and_is_recorded_as_a_sample() {
    let dir = tempfile::tempdir().unwrap();
    let user = a_user_file(dir.path(), "A005");
    let gen_path = dir.path().join("gen.json");
    let o = bin().args(["generate", "--user"]).arg(&user).arg("--out").arg(&gen_path).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let generated: serde_json::Value = serde_json::from_slice(&std::fs::read(&gen_path).unwrap()).unwrap();
    let want: Vec<Vec<f64>> = generated["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["angles"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect())
        .collect();

    let have_lsl = Command::new("python3").args(["-c", "import pylsl"]).output().is_ok_and(|o| o.status.success());
    if !have_lsl {
        crate::support::skip_without("BEHAVE_REQUIRE_PYTHON", "no python3 with pylsl (python3 -m pip install pylsl)");
    }
    let schemes: &[&str] = if have_lsl { &["tcp", "udp", "lsl"] } else { &["tcp", "udp"] };
    for &scheme in schemes {
        let rec = dir.path().join(format!("rec-{scheme}"));
        let rec_s = rec.to_str().unwrap().to_string();
        // An LSL stream is found by its name on the network: one of this test run's own.
        let from = if scheme == "lsl" { format!("lsl://behave-test-{}", std::process::id()) } else { format!("{scheme}://127.0.0.1:0") };
        let mut args = vec!["--from", from.as_str(), "--record", rec_s.as_str(), "--quiet"];
        // UDP has no disconnect: the loop stops once it has rested after the stream.
        if scheme != "udp" {
            args.push("--exit-on-disconnect");
        } else {
            args.extend(["--seconds", "6"]);
        }
        let live = Live::start(&args);
        stream(&user, &live.url, &["--speed", "4"]);
        live.wait();
        let behaviour: serde_json::Value =
            serde_json::from_slice(&std::fs::read(rec.join("P900A000S001.behaviour.json")).unwrap()).unwrap();
        let got = generated_angles(&behaviour, 0, "generated");
        assert!(got.len() >= want.len(), "{scheme}: {} of {} frames", got.len(), want.len());
        for (k, (a, b)) in got.iter().zip(&want).enumerate() {
            for (x, y) in a.iter().zip(b) {
                assert!((x - y).abs() < 1e-3, "{scheme}, frame {k}: live {x} vs generate {y}");
            }
        }
        // The recording opens as a dataset: its user is the file streamed.
        let o = bin().args(["data", "stats", "--json"]).arg(&rec).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let stats: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(stats["samples"].as_array().map(Vec::len), Some(1), "{stats}");
        let views: Vec<String> = std::fs::read_dir(&rec).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
        for v in ["C001P900A000S001.joint", "C002P900A000S001.joint", "C003P900A000S001.joint", "P900A000S001.link.jsonl"] {
            assert!(views.iter().any(|n| n == v), "{v} in {views:?}");
        }
        let log = link_log(&rec.join("P900A000S001.link.jsonl"));
        let h = last_health(&log);
        assert_eq!(h["counters"]["frames"].as_u64(), Some(JointFile::read(&user).unwrap().frames.len() as u64), "{scheme}: {h}");
        assert_eq!(h["counters"]["steps"].as_u64(), Some(want.len() as u64), "{scheme}: {h}");
    }
}

/// Lines that are bad by construction (none can parse as a frame).
fn fuzzed(valid: &str, rng: &mut behave::rng::Rng, tcp: bool) -> Vec<u8> {
    let truncated = valid.as_bytes()[..rng.below(valid.len())].to_vec();
    // A frame without a body has no joint to spoil: truncated instead.
    let spoil = |from: &str, to: &str| if valid.contains(from) { valid.replacen(from, to, 1).into_bytes() } else { truncated.clone() };
    let mut line: Vec<u8> = match rng.below(7) {
        0 => truncated.clone(),
        1 => valid.replacen("\"t\":", "\"t\":\"", 1).into_bytes(),
        2 => spoil("\"x\":", "\"x\":NaN,\"q\":"),
        3 => spoil("\"y\":", "\"y\":1e999,\"q\":"),
        4 => (0..rng.below(2000) + 1).map(|_| (rng.below(255) as u8).max(1)).chain([0xff]).collect(),
        5 => {
            // Far beyond a line's limit (TCP), or a datagram's worth of JSON that never closes.
            let n = if tcp { 70_000 + rng.below(30_000) } else { 60_000 };
            std::iter::once(b'[').chain(std::iter::repeat_n(b'1', n)).collect()
        }
        _ => spoil("{\"x\"", "{\"y\":[],\"x\":{}, \"z\""),
    };
    line.retain(|&b| b != b'\n');
    line
}

#[test]
fn ten_thousand_fuzzed_lines_are_counted_and_the_steps_keep_their_rate() {
    let dir = tempfile::tempdir().unwrap();
    let user = a_user_file(dir.path(), "A006");
    let file = JointFile::read(&user).unwrap();
    let frames = 150.min(file.frames.len());
    for scheme in ["tcp", "udp"] {
        let log_path = dir.path().join(format!("{scheme}.link.jsonl"));
        let from = format!("{scheme}://127.0.0.1:0");
        let log_s = log_path.to_str().unwrap().to_string();
        let mut args = vec!["--from", from.as_str(), "--log", log_s.as_str(), "--quiet", "--exit-on-disconnect"];
        if scheme == "udp" {
            args.extend(["--seconds", "9"]);
        }
        let live = Live::start(&args);
        let addr: std::net::SocketAddr = live.url.split_once("://").unwrap().1.parse().unwrap();
        let mut rng = behave::rng::Rng::new(7);
        let mut tcp = (scheme == "tcp").then(|| std::net::TcpStream::connect(addr).unwrap());
        let udp = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut send = |bytes: &[u8]| match &mut tcp {
            Some(c) => {
                c.write_all(bytes).unwrap();
                c.write_all(b"\n").unwrap();
            }
            None => {
                udp.send_to(bytes, addr).unwrap();
            }
        };
        let started = Instant::now();
        let mut bad = 0;
        for i in 0..frames {
            let due = started + Duration::from_secs_f64(i as f64 / 30.0);
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
            let valid = behave::live::wire::write_line(i as f64 / 30.0, &file.frames[i]);
            send(valid.as_bytes());
            // 10,000 bad lines spread over the frames.
            let n = (10_000 * (i + 1)) / frames - (10_000 * i) / frames;
            for _ in 0..n {
                send(&fuzzed(&valid, &mut rng, scheme == "tcp"));
                bad += 1;
            }
        }
        assert_eq!(bad, 10_000);
        drop(tcp);
        live.wait();
        let log = link_log(&log_path);
        let h = last_health(&log);
        let c = &h["counters"];
        let counted: u64 = c["bad"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
        let steps = c["steps"].as_u64().unwrap();
        let expected_steps = frames.div_ceil(3) as u64;
        if scheme == "tcp" {
            assert_eq!(counted, 10_000, "every bad line counted: {h}");
            assert_eq!(c["frames"].as_u64(), Some(frames as u64), "{h}");
            assert_eq!(steps, expected_steps, "{h}");
        } else {
            // Loopback UDP may drop datagrams under a flood; whatever arrived is counted, and
            // nearly every step ran.
            assert!(c["lines"].as_u64().unwrap() == counted + c["frames"].as_u64().unwrap() + c["out_of_order"].as_u64().unwrap(), "{h}");
            assert!(steps * 10 >= expected_steps * 9, "{steps} of {expected_steps} steps: {h}");
        }
        // The steps ran at the sender's 10 Hz while the flood came in: one health line a second.
        let rates: Vec<f64> = log.iter().filter_map(|l| l.get("health")).filter_map(|h| h["step_hz"].as_f64()).collect();
        assert!(rates.iter().any(|r| (8.0..=12.0).contains(r)), "{scheme}: step rates {rates:?}");
    }
}

#[test]
fn silence_rests_the_robot_and_a_sender_that_comes_back_starts_a_new_episode() {
    let dir = tempfile::tempdir().unwrap();
    let user = a_user_file(dir.path(), "A008");
    let rec = dir.path().join("rec");
    let live = Live::start(&[
        "--from",
        "tcp://127.0.0.1:0",
        "--record",
        rec.to_str().unwrap(),
        "--hold-after",
        "0.2",
        "--rest-after",
        "0.6",
        "--seconds",
        "12",
        "--quiet",
    ]);
    stream(&user, &live.url, &["--speed", "4"]);
    std::thread::sleep(Duration::from_secs(3));
    stream(&user, &live.url, &["--speed", "4"]);
    live.wait();
    let log = link_log(&rec.join("P900A000S001.link.jsonl"));
    let events: Vec<&str> = log.iter().filter_map(|l| l["event"].as_str()).collect();
    for e in ["connected", "disconnected", "silent", "resting", "at_rest", "episode"] {
        assert!(events.contains(&e), "{e} in {events:?}");
    }
    assert_eq!(events.iter().filter(|e| **e == "connected").count(), 2, "{events:?}");
    let behaviour: serde_json::Value = serde_json::from_slice(&std::fs::read(rec.join("P900A000S001.behaviour.json")).unwrap()).unwrap();
    assert_eq!(behaviour["episodes"].as_array().unwrap().len(), 2);
    // The second episode starts where the first left the robot: at rest.
    let second = generated_angles(&behaviour, 1, "commanded");
    let rest = behave::robot::PepperAngles::REST.0;
    for (a, b) in second[0].iter().zip(rest) {
        assert!((a - b).abs() < 1e-9);
    }
}

#[test]
fn a_killed_session_loses_nothing_it_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let user = a_user_file(dir.path(), "A006");
    let rec = dir.path().join("rec");
    let mut live = Live::start(&["--from", "tcp://127.0.0.1:0", "--record", rec.to_str().unwrap(), "--quiet"]);
    stream(&user, &live.url, &["--speed", "4"]);
    std::thread::sleep(Duration::from_millis(300));
    live.child.kill().unwrap(); // SIGKILL: no chance to finish
    live.child.wait().unwrap();
    assert!(!rec.join("C001P900A000S001.joint").exists());
    let o = bin().args(["live", "--finish"]).arg(&rec).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c001 = JointFile::read(&rec.join("C001P900A000S001.joint")).unwrap();
    assert_eq!(c001.frames.len(), JointFile::read(&user).unwrap().frames.len(), "every frame received was kept");
    let o = bin().args(["data", "stats", "--json"]).arg(&rec).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // Ctrl-C (SIGINT): the loop stops cleanly, exits 0 and writes the views itself.
    let rec2 = dir.path().join("rec2");
    let live = Live::start(&["--from", "tcp://127.0.0.1:0", "--record", rec2.to_str().unwrap(), "--quiet"]);
    stream(&user, &live.url, &["--speed", "4"]);
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: a signal to the child this test started and still owns.
    assert_eq!(unsafe { libc::kill(live.child.id() as i32, libc::SIGINT) }, 0);
    live.wait();
    let c001 = JointFile::read(&rec2.join("C001P900A000S001.joint")).unwrap();
    assert_eq!(c001.frames.len(), JointFile::read(&user).unwrap().frames.len());
    assert!(rec2.join("P900A000S001.behaviour.json").exists());
}

/// The simulated Pepper (`tests/naoqi/sim_pepper.py`), serving until dropped.
struct SimPepper {
    child: Child,
    url: String,
    calls: PathBuf,
}

/// behave's joint table as the simulator reads it: `{"HipPitch": [lo, hi, vmax], …}`.
fn limits_json() -> String {
    let m: serde_json::Map<String, serde_json::Value> = PepperJoint::ALL
        .iter()
        .map(|j| (j.name().to_string(), serde_json::json!([j.limits().0, j.limits().1, j.max_velocity()])))
        .collect();
    serde_json::Value::Object(m).to_string()
}

impl SimPepper {
    /// A simulated robot named `name` (its calls in `name.jsonl`) on `port` (0: a free one),
    /// with the simulator's `extra` options (`--delay S`, `--clipped CHAIN`).
    fn start(dir: &Path, name: &str, port: u16, extra: &[&str]) -> Option<SimPepper> {
        let have_qi = Command::new("python3").args(["-c", "import qi"]).output().is_ok_and(|o| o.status.success());
        if !have_qi {
            crate::support::skip_without("BEHAVE_REQUIRE_PYTHON", "no python3 with libqi (python3 -m pip install qi)");
            return None;
        }
        let calls = dir.join(format!("{name}.jsonl"));
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/naoqi/sim_pepper.py");
        let mut child = Command::new("python3")
            .arg(script)
            .arg(&calls)
            .arg(port.to_string())
            .args(["--limits", &limits_json()])
            .args(extra)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // libqi logs to standard output too: the endpoint is the line that is one (tcps://
        // for a 2.9 robot, `--auth`).
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines().map_while(Result::ok);
        let line = lines.find(|l| l.starts_with("tcp://") || l.starts_with("tcps://")).expect("the simulator's endpoint");
        // Whatever it logs later is read (a closed pipe would end it).
        std::thread::spawn(move || lines.for_each(drop));
        let url = line.trim().split_once("://").expect("an endpoint").1.to_string();
        Some(SimPepper { child, url, calls })
    }

    fn all(&self) -> Vec<serde_json::Value> {
        let text = std::fs::read_to_string(&self.calls).unwrap_or_default();
        // The last line may be being written.
        text.lines().filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()).collect()
    }

    fn calls(&self, method: &str) -> Vec<serde_json::Value> {
        self.all().into_iter().filter(|c| c["method"] == method).collect()
    }

    /// Waits until the bridge has prepared the robot (its arms' protection set, the last step).
    fn wait_prepared(&self, n: usize) {
        let deadline = Instant::now() + Duration::from_secs(30);
        while self.calls("setExternalCollisionProtectionEnabled").len() < n {
            assert!(Instant::now() < deadline, "the bridge never prepared the simulated robot");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for SimPepper {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The state changes of a robot's calls, in order: (method, what).
fn state_changes(calls: &[serde_json::Value]) -> Vec<(String, String)> {
    calls
        .iter()
        .filter_map(|c| {
            let m = c["method"].as_str()?;
            let what = match m {
                "setState" => c["state"].as_str()?.to_string(),
                "setAutonomousAbilityEnabled" => format!("{} {}", c["ability"].as_str()?, c["on"]),
                "setBreathEnabled" | "setExternalCollisionProtectionEnabled" | "setFallManagerEnabled" => c["on"].to_string(),
                "wakeUp" => String::new(),
                "setAngles" => "…".into(),
                _ => return None,
            };
            Some((m.to_string(), what))
        })
        .fold(Vec::new(), |mut v: Vec<(String, String)>, c| {
            // Runs of commands read as one.
            if !(c.0 == "setAngles" && v.last().is_some_and(|l| l.0 == "setAngles")) {
                v.push(c);
            }
            v
        })
}

/// What the bridge must do to a robot over one session: the abilities off, Autonomous Life
/// disabled, wakeUp, breathing off and the arms' protection set *before* the first command;
/// after the last, everything back as it was (breathing, protection, abilities, life's state);
/// the fall manager never touched.
fn assert_prepared_and_given_back(calls: &[serde_json::Value], protection: bool) {
    // The session's own calls: from the first ability switched off (an export's calls before it
    // are not the session's).
    let mut changes = state_changes(calls);
    let start = changes.iter().position(|c| c.0 == "setAutonomousAbilityEnabled").expect("the robot was prepared");
    changes.drain(..start);
    let first_command = changes.iter().position(|c| c.0 == "setAngles").expect("commands reached the robot");
    let last_command = changes.iter().rposition(|c| c.0 == "setAngles").unwrap();
    let before: Vec<&(String, String)> = changes[..first_command].iter().collect();
    let after: Vec<&(String, String)> = changes[last_command + 1..].iter().collect();
    let abilities = ["BasicAwareness", "BackgroundMovement", "ListeningMovement", "SpeakingMovement"];
    let want_before: Vec<(String, String)> = abilities
        .iter()
        .map(|a| ("setAutonomousAbilityEnabled".to_string(), format!("{a} false")))
        .chain([
            ("setState".into(), "disabled".into()),
            ("wakeUp".into(), String::new()),
            ("setBreathEnabled".into(), "false".into()),
            ("setExternalCollisionProtectionEnabled".into(), protection.to_string()),
        ])
        .collect();
    assert_eq!(before.iter().map(|c| (*c).clone()).collect::<Vec<_>>(), want_before, "prepared before the first command: {changes:?}");
    let want_after: Vec<(String, String)> =
        [("setExternalCollisionProtectionEnabled".to_string(), "true".to_string()), ("setBreathEnabled".into(), "true".into())]
            .into_iter()
            .chain(abilities.iter().map(|a| ("setAutonomousAbilityEnabled".to_string(), format!("{a} true"))))
            .chain([("setState".into(), "solitary".into())])
            .collect();
    assert_eq!(after.iter().map(|c| (*c).clone()).collect::<Vec<_>>(), want_after, "given back after the last command: {changes:?}");
    assert!(!changes.iter().any(|c| c.0 == "setFallManagerEnabled"), "the fall manager was touched: {changes:?}");
}

/// Each joint's commands: (arrival time, target, speed share), in order.
fn joint_commands(calls: &[serde_json::Value]) -> Vec<Vec<(f64, f64, f64)>> {
    let mut out = vec![Vec::new(); PepperJoint::ALL.len()];
    for c in calls.iter().filter(|c| c["method"] == "setAngles") {
        let names = c["names"].as_array().unwrap();
        let angles = c["angles"].as_array().unwrap();
        for (n, a) in names.iter().zip(angles) {
            let j = PepperJoint::ALL.iter().position(|j| j.name() == n.as_str().unwrap()).expect("a Pepper joint");
            out[j].push((c["t"].as_f64().unwrap(), a.as_f64().unwrap(), c["speed"].as_f64().unwrap()));
        }
    }
    out
}

/// The robot's own motion, 50 Hz: (time, the ten angles).
fn states(calls: &[serde_json::Value]) -> Vec<(f64, Vec<f64>)> {
    calls
        .iter()
        .filter(|c| c["method"] == "state")
        .map(|c| (c["t"].as_f64().unwrap(), c["angles"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()))
        .collect()
}

/// When the session of a recorded `behaviour.json` started, on the simulator's clock. Each of its
/// sensed readings (`wall` seconds since the start, stamped by the bridge just before it asks)
/// holds the simulator's angles of the ticks from some k to some m (one tick while the robot
/// moves, a run of them while it stands), so it was answered before tick m + 1: the start is no
/// later than t_m+1 − wall, and over a hundred readings the earliest such bound is within a
/// fraction of a tick of it. (Tick k gives a lower bound only less the call's own latency, which
/// a loaded machine stretches: it checks the two agree within 50 ms.)
fn session_start(states: &[(f64, Vec<f64>)], behaviour: &serde_json::Value) -> f64 {
    let (mut lower, mut upper, mut placed) = (f64::MIN, f64::MAX, 0);
    for r in behaviour["robot"]["sensed"].as_array().unwrap() {
        let wall = r["wall"].as_f64().unwrap();
        let read: Vec<f64> = r["angles"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let same: Vec<usize> = (0..states.len()).filter(|&i| states[i].1.iter().zip(&read).all(|(a, b)| (a - b).abs() < 2e-6)).collect();
        let (Some(&k), Some(&m)) = (same.first(), same.last()) else { continue };
        if m - k + 1 != same.len() || m + 1 >= states.len() {
            continue; // the same angles at two moments: no place on the clock
        }
        lower = lower.max(states[k].0 - wall);
        upper = upper.min(states[m + 1].0 - wall);
        placed += 1;
    }
    assert!(placed >= 20, "only {placed} sensed readings place the session on the robot's clock");
    assert!(lower <= upper + 0.05, "the readings disagree on the clock: {lower} … {upper}");
    upper
}

/// How smoothly the robot moved on the way the loop commanded, and how late — against behave's
/// own commands (the recording's, placed on the simulator's clock by [`session_start`]), so any
/// way of passing them on is judged alike: for every joint and every command whose target is
/// somewhere else than the joint was when it was given, followed by a command to somewhere else
/// again (the commanded motion goes on), the 50 Hz ticks between the two at which the joint stood
/// still, over all such ticks; and each such command's lag, from when the loop gave it until the
/// joint is within 2 mrad of its target or has passed it (within a second; a target left behind
/// by a turn is not counted), in seconds.
fn smoothness(calls: &[serde_json::Value], behaviour: &serde_json::Value) -> (f64, Vec<f64>) {
    let states = states(calls);
    let start = session_start(&states, behaviour);
    let commands: Vec<(f64, Vec<f64>)> = behaviour["robot"]["commanded"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| (start + c["wall"].as_f64().unwrap(), c["angles"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()))
        .collect();
    // The loop drops (and counts) what it steps before the bridge says it is ready: judged from
    // the first command the robot got.
    let first = calls.iter().find(|c| c["method"] == "setAngles").expect("the robot was commanded")["t"].as_f64().unwrap();
    let commands: Vec<(f64, Vec<f64>)> = commands.into_iter().filter(|(t, _)| *t > first - 0.05).collect();
    let (mut still, mut ticks, mut lags) = (0usize, 0usize, Vec::new());
    for j in 0..PepperJoint::ALL.len() {
        for w in commands.windows(2) {
            let ((t0, a0), (t1, a1)) = ((w[0].0, w[0].1[j]), (w[1].0, w[1].1[j]));
            let Some(at) = states.iter().rev().find(|(t, _)| *t <= t0).map(|(_, s)| s[j]) else { continue };
            if (a0 - at).abs() < 1e-3 || (a1 - a0).abs() < 1e-3 {
                continue;
            }
            let inside: Vec<&(f64, Vec<f64>)> = states.iter().filter(|(t, _)| *t > t0 + 0.021 && *t < t1 - 0.001).collect();
            for pair in inside.windows(2) {
                ticks += 1;
                if (pair[1].1[j] - pair[0].1[j]).abs() < 1e-6 {
                    still += 1;
                }
            }
            let there = |s: f64| (s - a0).abs() < 2e-3 || (s - a0) * (at - a0) < 0.0;
            if let Some((t, _)) = states.iter().find(|(t, s)| *t >= t0 && *t <= t0 + 1.0 && there(s[j])) {
                lags.push(t - t0);
            }
        }
    }
    assert!(ticks > 100, "too few moving ticks to judge: {ticks}");
    (still as f64 / ticks as f64, lags)
}

fn p95(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[(v.len() * 95 / 100).min(v.len() - 1)]
}

#[test]
fn a_simulated_pepper_over_libqi_receives_the_live_commands_at_10_hz_and_the_exports_call() {
    let dir = tempfile::tempdir().unwrap();
    let Some(robot) = SimPepper::start(dir.path(), "robot", 0, &[]) else { return };
    let to = format!("naoqi://{}", robot.url);

    // The offline export plays through the same library.
    let script = dir.path().join("m.py");
    let o = bin().args(["export", "--sample", "P003A005S001", "--format", "naoqi", "--out"]).arg(&script).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (host, port) = robot.url.rsplit_once(':').unwrap();
    let o = Command::new("python3").arg(&script).args([host, port]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let calls = robot.calls("angleInterpolation");
    assert_eq!(calls.len(), 1);
    let twin: serde_json::Value = serde_json::from_slice(&std::fs::read(script.with_extension("json")).unwrap()).unwrap();
    assert_eq!(calls[0]["names"], twin["motion"]["names"]);
    assert_eq!(calls[0]["angleLists"].as_array().unwrap().len(), 10);
    assert_eq!(calls[0]["timeLists"][0].as_array().unwrap().len(), twin["motion"]["timeLists"][0].as_array().unwrap().len());
    // With reach the base steps toward the hand: `move` key by key beside the angles, then stop.
    let reach = dir.path().join("reach.py");
    let o = bin().args(["export", "--sample", "P003A005S001", "--reach", "--format", "naoqi", "--out"]).arg(&reach).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new("python3").arg(&reach).args([host, port]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let twin: serde_json::Value = serde_json::from_slice(&std::fs::read(reach.with_extension("json")).unwrap()).unwrap();
    let keys = twin["motion"]["base"]["times"].as_array().expect("the base moves").len();
    assert_eq!(robot.calls("angleInterpolation").len(), 2);
    assert_eq!(robot.calls("move").len(), keys - 1, "one velocity per key");
    assert!(!robot.calls("stopMove").is_empty());

    // The live loop: 32 s of a recording at its own speed, recorded.
    let user = a_user_file(dir.path(), "A010");
    let file = JointFile::read(&user).unwrap();
    let repeat = (32.0 * 30.0 / file.frames.len() as f64).ceil() as usize;
    let rec = dir.path().join("rec");
    let live =
        Live::start(&["--from", "tcp://127.0.0.1:0", "--to", &to, "--record", rec.to_str().unwrap(), "--exit-on-disconnect", "--quiet"]);
    robot.wait_prepared(1);
    stream(&user, &live.url, &["--repeat", &repeat.to_string()]);
    live.wait();
    let all = robot.all();
    assert_prepared_and_given_back(&all, true);
    // Each joint its own call, every 100 ms, inside its limits (a target led beyond the step
    // too), at a share of at most the speed fraction: the robot's own motion never faster than
    // that share of each joint's velocity limit, at any 50 Hz tick.
    let states = states(&all);
    for (k, j) in PepperJoint::ALL.iter().enumerate() {
        for w in states.windows(2) {
            let d = (w[1].1[k] - w[0].1[k]).abs();
            assert!(d <= j.max_velocity() * 0.8 * 0.02 + 1e-9, "{j:?} moved {d} rad in one tick");
        }
    }
    for (j, cmds) in PepperJoint::ALL.iter().zip(joint_commands(&all)) {
        let times: Vec<f64> = cmds.iter().map(|c| c.0).collect();
        assert!(times.windows(2).all(|w| w[1] >= w[0]), "in order");
        let (lo, hi) = j.limits();
        for &(_, a, share) in &cmds {
            assert!(a >= lo - 1e-9 && a <= hi + 1e-9, "{j:?} {a}");
            assert!(share > 0.0 && share <= 0.8 + 1e-9, "{j:?} share {share}");
        }
        // 10 Hz ± 10 % over the 30 s the stream lasted (the way back to rest at the end excluded).
        let t0 = times[0];
        let in_30 = times.iter().filter(|t| **t - t0 < 30.0).count();
        assert!((270..=330).contains(&in_30), "{j:?}: {in_30} commands in the first 30 s");
        let gaps: Vec<f64> = times.windows(2).take(in_30 - 1).map(|w| w[1] - w[0]).collect();
        let mean = gaps.iter().sum::<f64>() / gaps.len() as f64;
        assert!((0.09..=0.11).contains(&mean), "{j:?}: mean interval {mean:.4} s");
    }
    // The recording holds the robot's own angles beside the commands.
    let behaviour: serde_json::Value = serde_json::from_slice(&std::fs::read(rec.join("P900A000S001.behaviour.json")).unwrap()).unwrap();
    let sensed = behaviour["robot"]["sensed"].as_array().unwrap();
    let told = behaviour["robot"]["commanded"].as_array().unwrap();
    assert!(sensed.len() >= 500, "{} sensed readings in 32 s (every 50 ms)", sensed.len());
    assert!(told.len() >= 300, "{} commands", told.len());
}

/// The robot is prepared before the first command and given back on every way a session ends:
/// the stream's end, Ctrl-C, and a kill −9 of behave and its bridge together (then the next
/// session restores what the killed one left before it prepares the robot again); `--arms-protection
/// off` turns the protection off for the session; the robot's clip reports reach the status.
#[test]
fn the_robot_is_prepared_and_given_back_on_every_exit() {
    let dir = tempfile::tempdir().unwrap();
    let Some(robot) = SimPepper::start(dir.path(), "robot", 0, &["--clipped", "RArm"]) else { return };
    let to = format!("naoqi://{}", robot.url);
    let config = dir.path().join("config");
    let state_file = config.join("robots").join(format!("{}.json", robot.url.replace(':', "_")));
    let user = a_user_file(dir.path(), "A005");
    let since = |n: usize| robot.all().split_off(n);

    // The stream ends.
    let log = dir.path().join("link.jsonl");
    let live = Live::start_with(
        &config,
        &["--from", "tcp://127.0.0.1:0", "--to", &to, "--log", log.to_str().unwrap(), "--exit-on-disconnect", "--quiet"],
    );
    robot.wait_prepared(1);
    assert!(state_file.exists(), "the state is saved while the session runs: {}", state_file.display());
    stream(&user, &live.url, &[]);
    live.wait();
    assert_prepared_and_given_back(&robot.all(), true);
    assert!(!state_file.exists(), "the saved state is removed once restored");
    let log = link_log(&log);
    assert!(last_health(&log)["robot_clipped"].as_u64().unwrap() >= 1, "the robot's clip report reaches the status");
    assert!(log.iter().any(|l| l["event"] == "arms_clipped"), "and the link log");

    // Ctrl-C, with the arms' protection off for the session.
    let n = robot.all().len();
    let live = Live::start_with(&config, &["--from", "tcp://127.0.0.1:0", "--to", &to, "--arms-protection", "off", "--quiet"]);
    robot.wait_prepared(3);
    let url = live.url.clone();
    let u = user.clone();
    let sender = std::thread::spawn(move || stream(&u, &url, &[]));
    std::thread::sleep(Duration::from_secs(3));
    assert_eq!(unsafe { libc::kill(live.child.id() as i32, libc::SIGINT) }, 0);
    live.wait();
    let _ = sender.join();
    assert_prepared_and_given_back(&since(n), false);
    assert!(!state_file.exists());

    // kill −9 of behave and its bridge: nothing is given back then …
    let n = robot.all().len();
    let mut live = Live::start_with(&config, &["--from", "tcp://127.0.0.1:0", "--to", &to, "--quiet"]);
    robot.wait_prepared(5);
    let pid = live.child.id() as i32;
    let children = std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children")).unwrap_or_default();
    for child in children.split_whitespace() {
        unsafe { libc::kill(child.parse().unwrap(), libc::SIGKILL) };
    }
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let _ = live.child.wait();
    std::thread::sleep(Duration::from_millis(500));
    let killed = state_changes(&since(n));
    assert_eq!(killed.last().map(|c| c.0.as_str()), Some("setExternalCollisionProtectionEnabled"), "left prepared: {killed:?}");
    assert!(state_file.exists(), "the killed session's saved state is left for the next one");
    // … and the next session restores it first, then prepares the robot anew.
    let n = robot.all().len();
    let live = Live::start_with(
        &config,
        &[
            "--from",
            "tcp://127.0.0.1:0",
            "--to",
            &to,
            "--log",
            dir.path().join("next.jsonl").to_str().unwrap(),
            "--exit-on-disconnect",
            "--quiet",
        ],
    );
    robot.wait_prepared(7);
    stream(&user, &live.url, &[]);
    live.wait();
    let next = state_changes(&since(n));
    let restored: Vec<(String, String)> = next.iter().take(7).cloned().collect();
    assert_eq!(restored.last(), Some(&("setState".to_string(), "solitary".to_string())), "restored first: {next:?}");
    assert!(restored.contains(&("setBreathEnabled".to_string(), "true".to_string())), "{next:?}");
    let log = link_log(&dir.path().join("next.jsonl"));
    assert!(log.iter().any(|l| l["event"] == "robot_restored_previous"), "the link log says so");
    assert!(!state_file.exists());
    assert!(!robot.all().iter().any(|c| c["method"] == "setFallManagerEnabled"));
}

/// Over a recorded handshake and a bow the simulated robot moves continuously: between
/// consecutive steps of a commanded motion its joints stand still at almost no 50 Hz tick (0–0.06 %
/// measured on an idle machine, 2 % beside the whole test suite; the bar here leaves room for a
/// loaded CI machine), where one share for all joints (`--motion one-share`, the old way) stands them
/// still at nearly every tick; and it is where it was told within 150 ms of the command (p95).
/// docs/live.md, "Smooth motion", has the figures.
#[test]
fn the_robot_moves_smoothly_and_keeps_up_with_the_commands() {
    let dir = tempfile::tempdir().unwrap();
    let Some(robot) = SimPepper::start(dir.path(), "robot", 0, &[]) else { return };
    let to = format!("naoqi://{}", robot.url);
    let mut prepared = 0;
    let mut run = |scenario: &str, extra: &[&str]| {
        let sub = dir.path().join(format!("{scenario}{}", extra.join("")));
        std::fs::create_dir_all(&sub).unwrap();
        let user = any_user_file(&sub, scenario);
        let rec = sub.join("rec");
        let n = robot.all().len();
        let mut args =
            vec!["--from", "tcp://127.0.0.1:0", "--to", &to, "--record", rec.to_str().unwrap(), "--exit-on-disconnect", "--quiet"];
        args.extend(extra);
        let live = Live::start(&args);
        prepared += 1;
        robot.wait_prepared(prepared);
        stream(&user, &live.url, &[]);
        live.wait();
        let behaviour: serde_json::Value =
            serde_json::from_slice(&std::fs::read(rec.join("P900A000S001.behaviour.json")).unwrap()).unwrap();
        (robot.all().split_off(n), behaviour)
    };
    let (calls, behaviour) = run("A005", &["--motion", "one-share"]);
    let (fixed, _) = smoothness(&calls, &behaviour);
    eprintln!("A005, one share for all: still {:.2} % of moving ticks", fixed * 100.0);
    assert!(fixed > 0.5, "one share for all should stop and go: still {:.1} %", fixed * 100.0);
    for scenario in ["A005", "A001"] {
        let (calls, behaviour) = run(scenario, &[]);
        let (still, lags) = smoothness(&calls, &behaviour);
        let lag = p95(lags);
        eprintln!("{scenario}: still {:.2} % of moving ticks, lag p95 {:.0} ms", still * 100.0, lag * 1e3);
        assert!(still <= 0.05, "{scenario}: the joints stood still at {:.1} % of the ticks of a continuing motion", still * 100.0);
        assert!(still < fixed / 10.0, "{scenario}: {:.1} % still against one share's {:.1} %", still * 100.0, fixed * 100.0);
        assert!(lag <= 0.150, "{scenario}: the robot was where it was told {:.0} ms after the command (p95)", lag * 1e3);
    }
    // Interpolated: one call for all ten joints every 20 ms (ALMotion's rate), each setpoint a
    // short way along from the one before (in the joints' limits; a tick's share of a step's
    // rate limit, never more than a step's — with room for a late tick on a loaded machine), and
    // the robot, fed so, ends where the last setpoint put it.
    let (calls, behaviour) = run("A005", &["--motion", "interpolated"]);
    let (still, lags) = smoothness(&calls, &behaviour);
    let lag = p95(lags);
    eprintln!("A005 interpolated: still {:.2} % of moving ticks, lag p95 {:.0} ms", still * 100.0, lag * 1e3);
    assert!(lag <= 0.150, "interpolated: the robot was where it was told {:.0} ms after the command (p95)", lag * 1e3);
    let setpoints: Vec<&serde_json::Value> =
        calls.iter().filter(|c| c["method"] == "setAngles" && c["names"].as_array().is_some_and(|n| n.len() == 10)).collect();
    assert!(setpoints.len() > 100, "{} setpoints", setpoints.len());
    let mut gaps: Vec<f64> = setpoints.windows(2).map(|w| w[1]["t"].as_f64().unwrap() - w[0]["t"].as_f64().unwrap()).collect();
    let gap = p95(gaps.clone());
    gaps.sort_by(f64::total_cmp);
    let median = gaps[gaps.len() / 2];
    eprintln!("A005 interpolated: {} setpoints, every {:.1} ms (median), p95 {:.1} ms", setpoints.len(), median * 1e3, gap * 1e3);
    assert!((0.015..=0.025).contains(&median), "setpoints every {:.1} ms", median * 1e3);
    for w in setpoints.windows(2) {
        for (j, joint) in PepperJoint::ALL.iter().enumerate() {
            let (a, b) = (w[0]["angles"][j].as_f64().unwrap(), w[1]["angles"][j].as_f64().unwrap());
            let (lo, hi) = joint.limits();
            assert!((lo - 1e-9..=hi + 1e-9).contains(&b), "{joint} at {b}");
            assert!((b - a).abs() <= 0.8 * joint.max_velocity() * 0.1 + 1e-6, "{joint}: {a} → {b} in one setpoint");
        }
    }
    let last = setpoints.last().unwrap();
    let (end_t, end) = states(&calls).into_iter().rfind(|(t, _)| *t < last["t"].as_f64().unwrap() + 0.3).unwrap();
    assert!(end_t > last["t"].as_f64().unwrap(), "the robot ticked after the last setpoint");
    for (j, joint) in PepperJoint::ALL.iter().enumerate() {
        let told = last["angles"][j].as_f64().unwrap();
        assert!((end[j] - told).abs() < 0.02, "{joint}: at {} 0.3 s after the last setpoint {told}", end[j]);
    }
}

/// A robot that answers slowly (200 ms a call, one at a time): every step still runs on time
/// (the calls are asynchronous; while three commands are still in flight the next is skipped and
/// counted), and the robot is commanded all along.
#[test]
fn a_slow_robot_does_not_slow_the_loop() {
    let dir = tempfile::tempdir().unwrap();
    let Some(robot) = SimPepper::start(dir.path(), "slow", 0, &["--delay", "0.2"]) else { return };
    let to = format!("naoqi://{}", robot.url);
    let user = a_user_file(dir.path(), "A005");
    let file = JointFile::read(&user).unwrap();
    let repeat = (12.0 * 30.0 / file.frames.len() as f64).ceil() as usize;
    let log = dir.path().join("link.jsonl");
    let live =
        Live::start(&["--from", "tcp://127.0.0.1:0", "--to", &to, "--log", log.to_str().unwrap(), "--exit-on-disconnect", "--quiet"]);
    robot.wait_prepared(1);
    stream(&user, &live.url, &["--repeat", &repeat.to_string()]);
    live.wait();
    let log = link_log(&log);
    let h = last_health(&log);
    let steps = h["counters"]["steps"].as_u64().unwrap() as usize;
    assert_eq!(steps, (file.frames.len() * repeat).div_ceil(3), "every step ran: {h}");
    let rates: Vec<f64> = log.iter().filter_map(|l| l.get("health")).filter_map(|h| h["step_hz"].as_f64()).filter(|r| *r > 0.0).collect();
    let inner = &rates[1..rates.len().saturating_sub(1)];
    assert!(inner.iter().all(|r| (9.0..=11.0).contains(r)), "10 steps a second throughout: {rates:?}");
    // The slow robot got the commands (answered concurrently, or skipped and counted when
    // three are still in flight).
    let sent = h["robot_commands"].as_u64().unwrap() as usize;
    assert!(sent + h["robot_skipped"].as_u64().unwrap() as usize >= steps, "{h}");
    // A robot that serves one call at a time at 200 ms takes 2 s for a command's ten joint calls:
    // it gets what it can take (measured: 10 commands of 146), the rest are skipped and counted.
    let calls = robot.calls("setAngles");
    eprintln!("slow robot: {steps} steps, {sent} commands sent, {} skipped, {} joint calls arrived", h["robot_skipped"], calls.len());
    assert!(h["robot_skipped"].as_u64().unwrap() > 0, "{h}");
    let times: Vec<f64> = calls.iter().map(|c| c["t"].as_f64().unwrap()).collect();
    assert!(times.windows(2).all(|w| w[1] - w[0] < 1.5), "the robot was commanded all along, not only at the start");
}

/// The robot goes away mid-session and comes back on the same address: the loop goes on
/// stepping, shows the link down, counts it, and the bridge reconnects to the new robot.
#[test]
fn a_robot_that_goes_away_and_comes_back_is_shown_and_the_loop_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let Some(first) = SimPepper::start(dir.path(), "first", 0, &[]) else { return };
    let port: u16 = first.url.rsplit_once(':').unwrap().1.parse().unwrap();
    let user = a_user_file(dir.path(), "A005");
    let file = JointFile::read(&user).unwrap();
    let repeat = (14.0 * 30.0 / file.frames.len() as f64).ceil() as usize;
    let log = dir.path().join("link.jsonl");
    let to = format!("naoqi://127.0.0.1:{port}");
    let live =
        Live::start(&["--from", "tcp://127.0.0.1:0", "--to", &to, "--log", log.to_str().unwrap(), "--exit-on-disconnect", "--quiet"]);
    first.wait_prepared(1);
    let url = live.url.clone();
    let user_path = user.clone();
    let sender = std::thread::spawn(move || stream(&user_path, &url, &["--repeat", &repeat.to_string()]));
    std::thread::sleep(Duration::from_secs(3));
    let before = first.calls("setAngles").len();
    assert!(before >= 200, "{before} joint commands before the robot went away");
    drop(first);
    std::thread::sleep(Duration::from_secs(3));
    let second = SimPepper::start(dir.path(), "second", port, &[]).expect("libqi is here");
    sender.join().unwrap();
    live.wait();
    let after = second.calls("setAngles").len();
    assert!(after >= 200, "{after} joint commands to the robot that came back");
    let log = link_log(&log);
    let h = last_health(&log);
    assert!(h["robot_errors"].as_u64().unwrap() >= 1, "{h}");
    let down: Vec<&str> =
        log.iter().filter_map(|l| l.get("health")).filter_map(|h| h["robot"].as_str()).filter(|r| r.starts_with("down")).collect();
    assert!(!down.is_empty(), "the link log shows the robot down");
    let steps = h["counters"]["steps"].as_u64().unwrap() as usize;
    assert_eq!(steps, (file.frames.len() * repeat).div_ceil(3), "every step ran while the robot was away: {h}");
}

/// An LSL stream of another layout (3 channels, not 450) ends `behave live` at once with one
/// line naming the stream and the cause, rather than a loop waiting for frames that cannot come.
#[test]
fn an_lsl_stream_of_another_layout_is_refused_in_one_line() {
    let have_lsl = Command::new("python3").args(["-c", "import pylsl"]).output().is_ok_and(|o| o.status.success());
    if !have_lsl {
        crate::support::skip_without("BEHAVE_REQUIRE_PYTHON", "no python3 with pylsl (python3 -m pip install pylsl)");
        return;
    }
    let name = format!("behave-test-narrow-{}", std::process::id());
    let outlet = "import pylsl, sys, time\n\
        o = pylsl.StreamOutlet(pylsl.StreamInfo(sys.argv[1], 'Mocap', 3, 30, 'float32', sys.argv[1]))\n\
        end = time.time() + 40\n\
        while time.time() < end:\n    o.push_sample([0.0, 1.0, 2.0]); time.sleep(1 / 30)\n";
    let mut outlet = Command::new("python3").args(["-c", outlet, &name]).spawn().unwrap();
    let started = std::time::Instant::now();
    let o = bin().args(["live", "--from", &format!("lsl://{name}"), "--seconds", "30", "--quiet"]).output().unwrap();
    let _ = outlet.kill();
    let _ = outlet.wait();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains(&format!("lsl://{name}: LSL stream '{name}' has 3 channels, expected 450")), "{err}");
    // (Beside behave's "listening on" and liblsl's own log line.)
    assert_eq!(err.lines().filter(|l| l.starts_with("error")).count(), 1, "one error line: {err}");
    assert!(err.trim().lines().last().is_some_and(|l| l.starts_with("error: lsl://")), "{err}");
    assert!(started.elapsed() < std::time::Duration::from_secs(20), "refused in {:?}, not after --seconds", started.elapsed());
}

/// A file only its owner reads, holding `text`.
fn private_file(path: &Path, text: &str) -> PathBuf {
    std::fs::write(path, text).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600)).unwrap();
    }
    path.to_path_buf()
}

/// NAOqi 2.9: the simulated robot behind a TLS front that authenticates as a 2.9 robot's port
/// does (`tests/naoqi/naoqi29.py`). The right credentials, from a file or the environment, give
/// a session like 2.5's (prepared, commanded, given back); wrong ones end `behave live` at once
/// with one line saying the robot refused them (no retry); none, or a file others can read, are
/// refused before anything starts; the password is in no output, log or recording.
#[test]
fn a_naoqi_2_9_robot_takes_the_right_credentials_and_refuses_wrong_ones_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let secret = "pepper-S3cret-29";
    let right = private_file(&dir.path().join("right"), &format!("nao\n{secret}\n"));
    let wrong = private_file(&dir.path().join("wrong"), "nao\nnot-it\n");
    let Some(robot) = SimPepper::start(dir.path(), "robot29", 0, &["--auth", right.to_str().unwrap()]) else { return };
    let to = format!("naoqis://{}", robot.url);
    let live_cmd = |config: &Path| {
        let mut c = bin();
        c.arg("live").env("BEHAVE_CONFIG_DIR", config);
        for v in ["BEHAVE_NAOQI_CREDENTIALS", "BEHAVE_NAOQI_USER", "BEHAVE_NAOQI_PASSWORD"] {
            c.env_remove(v);
        }
        c
    };
    let mut said = String::new();

    // The right ones from a file: a whole session, recorded.
    let user = a_user_file(dir.path(), "A005");
    let rec = dir.path().join("rec");
    let live = Live::start(&[
        "--from",
        "tcp://127.0.0.1:0",
        "--to",
        &to,
        "--credentials",
        right.to_str().unwrap(),
        "--record",
        rec.to_str().unwrap(),
        "--exit-on-disconnect",
        "--quiet",
    ]);
    robot.wait_prepared(1);
    stream(&user, &live.url, &["--speed", "4"]);
    said.push_str(&live.wait().join("\n"));
    assert_prepared_and_given_back(&robot.all(), true);
    let accepted = |robot: &SimPepper| robot.calls("authenticate").iter().filter(|c| c["accepted"] == true).count();
    assert_eq!(accepted(&robot), 1);

    // From the environment.
    let config = tempfile::tempdir().unwrap();
    let o = live_cmd(config.path())
        .args(["--from", "tcp://127.0.0.1:0", "--to", &to, "--seconds", "3", "--quiet"])
        .env("BEHAVE_NAOQI_USER", "nao")
        .env("BEHAVE_NAOQI_PASSWORD", secret)
        .output()
        .unwrap();
    said.push_str(&String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("robot ready"), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(accepted(&robot), 2);

    // Wrong ones: one line with the robot's answer, at once, and no second try.
    let attempts = robot.calls("authenticate").len();
    let started = Instant::now();
    let o = live_cmd(config.path())
        .args(["--from", "tcp://127.0.0.1:0", "--to", &to, "--credentials", wrong.to_str().unwrap(), "--seconds", "30"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!o.status.success(), "{err}");
    assert!(started.elapsed() < Duration::from_secs(15), "refused after {:?}, not at once", started.elapsed());
    let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(errors.len(), 1, "{err}");
    assert!(
        errors[0].starts_with(&format!("error: tcps://{}: the robot refused the user 'nao': Authentication failed", robot.url)),
        "{err}"
    );
    // libqi's own attempt and the bridge's look at the robot's answer: one start, no retry.
    assert_eq!(robot.calls("authenticate").len() - attempts, 2, "tried again");
    assert_eq!(accepted(&robot), 2);

    // None, or a file others can read: refused before anything starts.
    let o = live_cmd(config.path()).args(["--from", "tcp://127.0.0.1:0", "--to", &to, "--seconds", "3"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains(&format!("{to}: NAOqi 2.8/2.9 wants a user and a password")), "{err}");
    let open = dir.path().join("open");
    std::fs::copy(&right, &open).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o644)).unwrap();
    }
    let o = live_cmd(config.path())
        .args(["--from", "tcp://127.0.0.1:0", "--to", &to, "--seconds", "3", "--credentials", open.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!o.status.success() && err.contains("readable by others (mode 644)"), "{err}");
    said.push_str(&err);
    assert_eq!(robot.calls("authenticate").len() - attempts, 2, "refused before connecting");

    // The password nowhere: what behave said, the recording (its link log included), the
    // robot's own record.
    let mut written = vec![said];
    for f in std::fs::read_dir(&rec).unwrap().flatten() {
        written.push(String::from_utf8_lossy(&std::fs::read(f.path()).unwrap()).to_string());
    }
    written.push(std::fs::read_to_string(&robot.calls).unwrap());
    assert!(written.len() >= 4);
    for w in &written {
        assert!(!w.contains(secret), "the password was written: {}", &w[..w.len().min(300)]);
    }
}
