//! Lab Streaming Layer, in and out, through a small bridge process (PyPI `pylsl`, which ships
//! liblsl in its wheel; `assets/lsl/bridge.py`, built into the binary) rather than the `lsl`
//! crate, which builds liblsl from source with CMake on every cold build. The stream's layout
//! (450 float32 channels: six body slots × 25 Kinect joints × x, y, z) is the bridge's doc and
//! docs/live.md's. `in` turns a skeleton outlet into the live loop's JSON lines on the bridge's
//! standard output; `out` turns lines written to its standard input into an outlet.

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use crate::data::format::KinectJoint;

/// Why an LSL stream could not be opened (one line: the stream and the cause).
#[derive(Debug, thiserror::Error)]
#[error("{url}: {why}")]
pub struct LslError {
    pub url: String,
    pub why: String,
}

/// The bridge's source.
pub const BRIDGE_PY: &str = include_str!("../../assets/lsl/bridge.py");

/// How long an outlet waits for its first consumer.
const CONSUMER_WAIT_S: u64 = 15;

/// A stream name as LSL names go, and as this bridge takes it: letters, digits, `_ . -`.
pub fn valid_name(name: &str) -> bool {
    !name.is_empty() && name.len() <= 128 && name.chars().all(|c| c.is_ascii_alphanumeric() || "_.-".contains(c))
}

/// Whether `python3` here can import pylsl (`Err` says why not).
pub fn check(url: &str) -> Result<(), LslError> {
    super::python::python_has("pylsl").map_err(|why| LslError {
        url: url.to_string(),
        why: format!("LSL needs python3 with pylsl (`python3 -m pip install pylsl`): {why}"),
    })
}

/// What a bridge wrote to its standard error: passed on to ours as it comes, the last line kept
/// (the cause, when the bridge gives up).
#[derive(Clone, Default)]
pub struct BridgeErrors(std::sync::Arc<std::sync::Mutex<Option<String>>>);

impl BridgeErrors {
    fn follow(&self, from: std::process::ChildStderr) {
        let last = self.0.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(from).lines().map_while(Result::ok) {
                // A bridge's own error becomes behave's (one line); anything else passes.
                if !line.starts_with("error: ") {
                    eprintln!("{line}");
                }
                if let Ok(mut l) = last.lock() {
                    *l = Some(line);
                }
            }
        });
    }

    /// The last line, waiting a moment for it (the bridge writes it just before it exits).
    pub fn last_line(&self) -> Option<String> {
        let deadline = Instant::now() + Duration::from_millis(500);
        loop {
            let line = self.0.lock().ok().and_then(|l| l.clone());
            if line.is_some() || Instant::now() >= deadline {
                return line;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// The `in` bridge for the stream `name`: its lines come out of the returned stdout, its
/// errors are followed in the returned [`BridgeErrors`].
pub fn inlet(name: &str) -> Result<(Child, ChildStdout, BridgeErrors), LslError> {
    let url = format!("lsl://{name}");
    check(&url)?;
    let mut child = Command::new("python3")
        .args(["-c", BRIDGE_PY, "in", name])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| LslError { url: url.clone(), why: format!("python3: {e}") })?;
    let said = BridgeErrors::default();
    if let Some(e) = child.stderr.take() {
        said.follow(e);
    }
    let out = child.stdout.take().ok_or_else(|| LslError { url, why: "the LSL bridge has no output".into() })?;
    Ok((child, out, said))
}

/// An LSL outlet named `name` that lines written to it are pushed to, once a consumer is there.
pub struct Outlet {
    child: Child,
    stdin: Option<ChildStdin>,
}

impl Outlet {
    pub fn open(name: &str) -> Result<Outlet, LslError> {
        let url = format!("lsl://{name}");
        check(&url)?;
        let joints = serde_json::json!(KinectJoint::ALL.map(|j| j.name())).to_string();
        let mut child = Command::new("python3")
            .args(["-c", BRIDGE_PY, "out", name, &joints])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| LslError { url: url.clone(), why: format!("python3: {e}") })?;
        let stdout = child.stdout.take();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in stdout.into_iter().flat_map(|o| BufReader::new(o).lines().map_while(Result::ok)) {
                if line == "ready" {
                    let _ = tx.send(());
                }
            }
        });
        let deadline = Instant::now() + Duration::from_secs(CONSUMER_WAIT_S + 5);
        if rx.recv_timeout(deadline.saturating_duration_since(Instant::now())).is_err() {
            let _ = child.kill();
            let _ = child.wait();
            return Err(LslError { url, why: "the LSL outlet did not start".into() });
        }
        let stdin = child.stdin.take();
        Ok(Outlet { child, stdin })
    }

    /// Pushes one line of the live format.
    pub fn send(&mut self, line: &str) -> std::io::Result<()> {
        let stdin = self.stdin.as_mut().ok_or_else(|| std::io::Error::other("the LSL outlet is closed"))?;
        writeln!(stdin, "{line}")?;
        stdin.flush()
    }
}

impl Drop for Outlet {
    fn drop(&mut self) {
        // Its input closed, the bridge keeps the outlet a second for the last samples, then ends.
        self.stdin = None;
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
