//! The robot end of the live loop: a bridge process speaking NAOqi's own protocol through libqi
//! (PyPI `qi`, Python 3; `assets/naoqi/bridge.py`, built into the binary). The loop writes each
//! command as a JSON line to its standard input; the bridge calls `ALMotion.setAngles`. A robot
//! that goes away ends the bridge: the loop counts it, drops commands while it is down (they are
//! still recorded) and starts the bridge again every [`RETRY_S`] seconds.

use std::io::{BufRead, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::robot::{PepperAngles, PepperJoint};

/// The bridge's source.
pub const BRIDGE_PY: &str = include_str!("../../assets/naoqi/bridge.py");
/// Seconds between attempts to bring a lost robot back.
pub const RETRY_S: f64 = 2.0;

#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error("{url}: the NAOqi bridge needs python3 with libqi (`python3 -m pip install qi`): {why}")]
    Missing { url: String, why: String },
}

/// Whether `python3` here can import libqi (`Err` says why not).
pub fn check(url: &str) -> Result<(), BridgeError> {
    let o = Command::new("python3").args(["-c", "import qi"]).output();
    match o {
        Ok(o) if o.status.success() => Ok(()),
        Ok(o) => Err(BridgeError::Missing {
            url: url.to_string(),
            why: String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("import failed").to_string(),
        }),
        Err(e) => Err(BridgeError::Missing { url: url.to_string(), why: format!("python3: {e}") }),
    }
}

/// One bridge process to one robot, restarted when it ends.
pub struct Bridge {
    url: String,
    speed: f64,
    child: Option<Child>,
    stdin: Option<ChildStdin>,
    ready: Arc<AtomicBool>,
    last_error: Arc<Mutex<Option<String>>>,
    retry_at: Option<Instant>,
    seq: u64,
    /// Commands handed to the bridge.
    pub sent: u64,
    /// Commands dropped because the robot was not there.
    pub dropped: u64,
    /// Times the robot link went down.
    pub errors: u64,
}

impl Bridge {
    /// Starts the bridge to `url` (`tcp://IP:PORT`); `speed` is setAngles' fraction of top speed.
    pub fn new(url: String, speed: f64) -> Bridge {
        let mut b = Bridge {
            url,
            speed,
            child: None,
            stdin: None,
            ready: Arc::new(AtomicBool::new(false)),
            last_error: Arc::new(Mutex::new(None)),
            retry_at: None,
            seq: 0,
            sent: 0,
            dropped: 0,
            errors: 0,
        };
        b.start();
        b
    }

    fn start(&mut self) {
        self.ready.store(false, Ordering::Relaxed);
        let spawned = Command::new("python3")
            .args(["-c", BRIDGE_PY, &self.url])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn();
        let mut child = match spawned {
            Ok(c) => c,
            Err(e) => {
                self.down(format!("python3: {e}"));
                return;
            }
        };
        let (ready, last_error) = (self.ready.clone(), self.last_error.clone());
        if let Some(out) = child.stdout.take() {
            std::thread::spawn(move || {
                for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
                    if line == "ready" {
                        ready.store(true, Ordering::Relaxed);
                    }
                }
                ready.store(false, Ordering::Relaxed);
            });
        }
        if let Some(err) = child.stderr.take() {
            std::thread::spawn(move || {
                for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
                    if line.starts_with("error") {
                        *last_error.lock().unwrap_or_else(|e| e.into_inner()) = Some(line);
                    }
                }
            });
        }
        self.stdin = child.stdin.take();
        self.child = Some(child);
    }

    fn down(&mut self, why: String) {
        *self.last_error.lock().unwrap_or_else(|e| e.into_inner()) = Some(why);
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
        self.stdin = None;
        self.ready.store(false, Ordering::Relaxed);
        self.errors += 1;
        self.retry_at = Some(Instant::now() + Duration::from_secs_f64(RETRY_S));
    }

    /// Notices a bridge that ended and restarts it when its retry is due.
    pub fn poll(&mut self, now: Instant) {
        if let Some(c) = &mut self.child
            && let Ok(Some(status)) = c.try_wait()
        {
            let why = self.last_error.lock().ok().and_then(|e| e.clone()).unwrap_or_else(|| format!("the bridge exited ({status})"));
            self.down(why);
        }
        if self.child.is_none() && self.retry_at.is_some_and(|t| now >= t) {
            self.retry_at = None;
            self.start();
        }
    }

    /// Sends one command (dropped, and counted, while the robot is not there).
    pub fn send(&mut self, a: &PepperAngles) {
        if !self.ready.load(Ordering::Relaxed) {
            self.dropped += 1;
            return;
        }
        let Some(stdin) = &mut self.stdin else {
            self.dropped += 1;
            return;
        };
        self.seq += 1;
        let line = serde_json::json!({
            "seq": self.seq,
            "names": PepperJoint::ALL.iter().map(|j| j.name()).collect::<Vec<_>>(),
            "angles": a.clamped().0,
            "speed": self.speed,
        });
        let result = writeln!(stdin, "{line}").and_then(|_| stdin.flush());
        match result {
            Ok(()) => self.sent += 1,
            Err(e) => {
                self.dropped += 1;
                self.down(format!("the bridge stopped reading: {e}"));
            }
        }
    }

    /// `ready`, `connecting`, or `down: WHY`.
    pub fn state(&self) -> String {
        if self.ready.load(Ordering::Relaxed) {
            "ready".into()
        } else if self.child.is_some() {
            "connecting".into()
        } else {
            let why = self.last_error.lock().ok().and_then(|e| e.clone()).unwrap_or_default();
            format!("down: {why}")
        }
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        // Closing its input ends the bridge's loop; it is killed if it does not end at once.
        self.stdin = None;
        if let Some(mut c) = self.child.take() {
            let deadline = Instant::now() + Duration::from_millis(500);
            while Instant::now() < deadline {
                if let Ok(Some(_)) = c.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
