//! The robot end of the live loop: a bridge process speaking NAOqi's own protocol through libqi
//! (PyPI `qi`, Python 3; `assets/naoqi/bridge.py`, built into the binary). The loop writes each
//! command as a JSON line to its standard input; the bridge calls `ALMotion.setAngles` joint by
//! joint, asynchronously, each joint at the speed share that takes it from where the robot says
//! it is to its target by the next step, aimed half a step beyond it (no stop-and-go; or 50 Hz
//! setpoints, [`MotionMode`]: the bridge's doc and docs/live.md, "Smooth motion"), and reads the
//! robot's own angles back. It
//! also prepares the robot and gives it back (Autonomous Life, breathing, the arms' collision
//! protection: saved to a state file first, restored on every exit, and by the next bridge after
//! a kill -9). A robot that goes away ends the bridge: the loop counts it, drops commands while it
//! is down (they are still recorded) and starts the bridge again every [`RETRY_S`] seconds —
//! unless the bridge says trying again cannot help (`fatal`, exit 3: a NAOqi 2.9 robot refused
//! the credentials, or its port speaks no TLS), which ends the loop with that line. A 2.9 robot's
//! user and password reach the bridge in its environment, never its command line.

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
/// How long the bridge may take to give the robot back when the loop ends (a slow return to
/// rest if the loop could not send its own, then the saved state restored).
const GIVE_BACK_S: f64 = 6.0;
/// The bridge's exit status when trying again cannot help (its `fatal` line says why).
const FATAL_EXIT: i32 = 3;

/// How the bridge passes each 10 Hz step on to `ALMotion.setAngles` (docs/live.md, "Smooth
/// motion", measures the three against the simulated robot).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum MotionMode {
    /// Each joint its own call a step, at the share of its velocity limit that takes it from
    /// where the robot says it is to the target in 110 ms: still moving when the next step
    /// comes.
    #[default]
    PerJoint,
    /// Setpoints at ALMotion's 50 Hz along the way from one step to the next, one call a tick
    /// for all joints (what people who interpolate on their side do; measured to stop now and
    /// then where its 50 Hz meets the robot's out of phase).
    Interpolated,
    /// Every joint at `--speed-fraction`: the stop-and-go of one share for all, for comparison.
    OneShare,
}

impl MotionMode {
    /// The name the bridge reads in each command's `motion`.
    pub fn name(self) -> &'static str {
        match self {
            MotionMode::PerJoint => "per-joint",
            MotionMode::Interpolated => "interpolated",
            MotionMode::OneShare => "one-share",
        }
    }
}

/// A NAOqi endpoint: `tcp://HOST:PORT` (NAOqi 2.5), or `tcps://HOST:PORT` with the user and
/// password NAOqi 2.8/2.9 asks for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NaoqiLink {
    pub url: String,
    pub credentials: Option<super::credentials::Credentials>,
}

/// What the bridge reports besides `ready`.
#[derive(Debug, Default)]
struct Reports {
    /// The robot's own angles read back, with the (Unix) time they were read.
    sensed: Vec<(f64, PepperAngles)>,
    /// Commands the bridge skipped because three were still in flight (a slow robot).
    skipped: u64,
    /// Commands the robot completed.
    completed: u64,
    /// Times the robot reported the arms' speed clipped near an obstacle, and the last chains.
    clipped: u64,
    clipped_chains: String,
    /// A previous session's saved state was restored before this one started.
    restored_previous: bool,
}

/// Where a robot's saved state is kept while a session runs: `$BEHAVE_CONFIG_DIR` (else the
/// user's config folder) `/robots/HOST_PORT.json`, so the next session to the same robot finds
/// what a killed one left.
pub fn state_file(url: &str) -> std::path::PathBuf {
    let name: String = url
        .trim_start_matches("tcps://")
        .trim_start_matches("tcp://")
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '.' { c } else { '_' })
        .collect();
    crate::fsutil::config_dir().unwrap_or_else(std::env::temp_dir).join("robots").join(format!("{name}.json"))
}

#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error("{url}: the NAOqi bridge needs python3 with libqi (`python3 -m pip install qi`): {why}")]
    Missing { url: String, why: String },
}

/// Whether `python3` here can import libqi (`Err` says why not).
pub fn check(url: &str) -> Result<(), BridgeError> {
    super::python::python_has("qi").map_err(|why| BridgeError::Missing { url: url.to_string(), why })
}

/// One bridge process to one robot, restarted when it ends.
pub struct Bridge {
    url: String,
    credentials: Option<super::credentials::Credentials>,
    speed: f64,
    arms_protection: bool,
    motion: MotionMode,
    state_file: std::path::PathBuf,
    reports: Arc<Mutex<Reports>>,

    child: Option<Child>,
    stdin: Option<ChildStdin>,
    ready: Arc<AtomicBool>,
    last_error: Arc<Mutex<Option<String>>>,
    /// The bridge's standard error, read until it closes (joined when the bridge exits, so its
    /// last line is in `last_error` before the exit is judged).
    stderr_reader: Option<std::thread::JoinHandle<()>>,
    /// Why the link cannot work (the bridge's `fatal` line): no retry.
    fatal: Option<String>,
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
    /// Starts the bridge to `link` (`tcp://IP:PORT`, or `tcps://` with credentials); `speed` is the largest share of a joint's
    /// top speed a command asks for; `arms_protection` is the arms' external collision
    /// protection during the session; `motion`: how each step reaches ALMotion.
    pub fn new(link: NaoqiLink, speed: f64, arms_protection: bool, motion: MotionMode) -> Bridge {
        let state_file = state_file(&link.url);
        let mut b = Bridge {
            url: link.url,
            credentials: link.credentials,
            speed,
            arms_protection,
            motion,
            state_file,
            reports: Arc::new(Mutex::new(Reports::default())),
            child: None,
            stdin: None,
            ready: Arc::new(AtomicBool::new(false)),
            last_error: Arc::new(Mutex::new(None)),
            stderr_reader: None,
            fatal: None,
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
        if let Some(dir) = self.state_file.parent() {
            let _ = std::fs::create_dir_all(dir);
        }
        let rest = serde_json::json!(PepperAngles::REST.0).to_string();
        // Each joint's limits and velocity limit: the bridge keeps a led target inside them.
        let joints = serde_json::json!(PepperJoint::ALL.map(|j| [j.limits().0, j.limits().1, j.max_velocity()])).to_string();
        let mut command = Command::new("python3");
        use super::credentials::{PASSWORD_ENV, USER_ENV};
        match &self.credentials {
            Some(c) => command.env(USER_ENV, &c.user).env(PASSWORD_ENV, c.password()),
            None => command.env_remove(USER_ENV).env_remove(PASSWORD_ENV),
        };
        let spawned = command
            .args(["-c", BRIDGE_PY, &self.url])
            .arg(&self.state_file)
            .arg(if self.arms_protection { "on" } else { "off" })
            .arg(rest)
            .arg(joints)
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
        let (ready, last_error, reports) = (self.ready.clone(), self.last_error.clone(), self.reports.clone());
        if let Some(out) = child.stdout.take() {
            std::thread::spawn(move || {
                for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
                    if line == "ready" {
                        ready.store(true, Ordering::Relaxed);
                    } else if let Ok(mut r) = reports.lock() {
                        take_report(&mut r, &line);
                    }
                }
                ready.store(false, Ordering::Relaxed);
            });
        }
        if let Some(err) = child.stderr.take() {
            self.stderr_reader = Some(std::thread::spawn(move || {
                for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
                    if line.starts_with("error") || line.starts_with("fatal ") {
                        *last_error.lock().unwrap_or_else(|e| e.into_inner()) = Some(line);
                    }
                }
            }));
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
            // Its standard error closed with it: what it said last is read in full first.
            if let Some(reader) = self.stderr_reader.take() {
                let _ = reader.join();
            }
            let said = self.last_error.lock().ok().and_then(|e| e.clone());
            let why = said.clone().unwrap_or_else(|| format!("the bridge exited ({status})"));
            if status.code() == Some(FATAL_EXIT) {
                self.fatal = Some(said.map_or(why.clone(), |s| s.trim_start_matches("fatal ").to_string()));
            }
            self.down(why);
            if self.fatal.is_some() {
                self.retry_at = None;
            }
        }
        if self.child.is_none() && self.retry_at.is_some_and(|t| now >= t) {
            self.retry_at = None;
            self.start();
        }
    }

    /// Why the link cannot work, once the bridge has said so (then it is not started again).
    pub fn fatal(&self) -> Option<String> {
        self.fatal.clone()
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
            "max_share": self.speed,
            "motion": self.motion.name(),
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

    /// Tells the bridge the loop's own way back to rest is sent (it then gives the robot back
    /// without a slow return of its own).
    pub fn bye(&mut self) {
        if let Some(stdin) = &mut self.stdin {
            let _ = writeln!(stdin, "{{\"bye\": true}}").and_then(|_| stdin.flush());
        }
    }

    /// The robot's own angles read back since the last call, with the Unix time of each.
    pub fn take_sensed(&mut self) -> Vec<(f64, PepperAngles)> {
        self.reports.lock().map(|mut r| std::mem::take(&mut r.sensed)).unwrap_or_default()
    }

    /// (skipped, completed, clipped) so far, the chains last clipped, and whether a killed
    /// session's state was restored first.
    pub fn counts(&self) -> (u64, u64, u64, String, bool) {
        self.reports.lock().map(|r| (r.skipped, r.completed, r.clipped, r.clipped_chains.clone(), r.restored_previous)).unwrap_or_default()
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

/// One line of the bridge's output other than `ready`.
fn take_report(r: &mut Reports, line: &str) {
    let mut words = line.split_whitespace();
    match words.next() {
        Some("sensed") => {
            let numbers: Vec<f64> = words.filter_map(|w| w.parse().ok()).collect();
            if numbers.len() == 1 + crate::robot::ANGLES && numbers.iter().all(|x| x.is_finite()) {
                let mut a = [0.0; crate::robot::ANGLES];
                a.copy_from_slice(&numbers[1..]);
                // Keep at most a minute's worth if nobody takes them.
                if r.sensed.len() < 1200 {
                    r.sensed.push((numbers[0], PepperAngles(a)));
                }
            }
        }
        Some("ok") => r.completed += 1,
        Some("skip") => r.skipped += 1,
        Some("clipped") => {
            r.clipped += 1;
            r.clipped_chains = words.collect::<Vec<_>>().join(" ");
        }
        Some("restored") if words.next() == Some("previous") => r.restored_previous = true,
        _ => {}
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        // Closing its input ends the bridge's loop, which gives the robot back; it is killed if
        // it does not end in time.
        self.stdin = None;
        if let Some(mut c) = self.child.take() {
            let deadline = Instant::now() + Duration::from_secs_f64(GIVE_BACK_S);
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
