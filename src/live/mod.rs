//! Live: a person in front of the robot. A skeleton stream comes in over TCP or UDP (one JSON
//! frame a line or datagram, [`wire`]), the checkpoint's generator answers at 10 Hz in closed
//! loop ([`session`]), the commands go to Pepper's `ALMotion` over NAOqi's own protocol through a
//! small libqi bridge ([`naoqi`]), and the whole session is recorded as a dataset sample
//! ([`record`]). The user may also be a person at a camera ([`camera`]: MediaPipe's landmarks
//! made Kinect joints). `behave stream` sends a recording, or a camera, the same way.

pub mod bench;
pub mod camera;
pub mod credentials;
pub mod lsl;
pub mod naoqi;
pub mod python;
pub mod record;
pub mod session;
pub mod wire;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::robot::PepperAngles;
pub use naoqi::{MotionMode, NaoqiLink};
use session::{Counters, LiveLoop, Notice, Phase};

/// Why the live loop or the stream could not start or went wrong (one line each).
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("{url}: {why}")]
    Url { url: String, why: String },
    #[error("{url}: cannot listen: {source}")]
    Listen { url: String, source: std::io::Error },
    #[error("{url}: cannot send: {source}")]
    Send { url: String, source: std::io::Error },
    #[error(transparent)]
    Record(#[from] record::RecordError),
    #[error(transparent)]
    Robot(#[from] naoqi::BridgeError),
    #[error(transparent)]
    Lsl(#[from] lsl::LslError),
    #[error(transparent)]
    Camera(#[from] camera::CameraError),
    #[error(transparent)]
    Credentials(#[from] credentials::CredentialsError),
    #[error("{0}")]
    Source(String),
    /// The robot link failed in a way trying again cannot mend (wrong credentials, no TLS).
    #[error("{0}")]
    RobotLink(String),
}

/// Where a stream comes from or goes to.
#[derive(Clone, Debug, PartialEq)]
pub enum Endpoint {
    Tcp(SocketAddr),
    Udp(SocketAddr),
    /// A Lab Streaming Layer stream by name ([`lsl`]).
    Lsl(String),
    /// A camera, video or photograph through MediaPipe ([`camera`]): only ever a source.
    Camera(camera::CameraInput),
}

impl Endpoint {
    /// `tcp://HOST:PORT`, `udp://HOST:PORT`, `lsl://NAME`, or `camera://N`, `video://FILE`,
    /// `image://FILE` (a source only).
    pub fn parse(url: &str) -> Result<Endpoint, LiveError> {
        let bad = |why: &str| LiveError::Url { url: url.to_string(), why: why.to_string() };
        if let Some(source) = camera::CameraSource::parse(url) {
            return source.map(|s| Endpoint::Camera(camera::CameraInput::new(s))).map_err(|why| bad(&why));
        }
        if let Some(name) = url.strip_prefix("lsl://") {
            return if lsl::valid_name(name) {
                Ok(Endpoint::Lsl(name.to_string()))
            } else {
                Err(bad("an LSL stream's name is letters, digits, `_`, `.` and `-`"))
            };
        }
        let (scheme, rest) = url.split_once("://").ok_or_else(|| bad("expected tcp://HOST:PORT, udp://HOST:PORT or lsl://NAME"))?;
        let addr = rest
            .to_socket_addrs()
            .map_err(|e| bad(&format!("not HOST:PORT ({e})")))?
            .next()
            .ok_or_else(|| bad("the host has no address"))?;
        match scheme {
            "tcp" => Ok(Endpoint::Tcp(addr)),
            "udp" => Ok(Endpoint::Udp(addr)),
            _ => Err(bad("the scheme is tcp, udp, lsl, camera, video or image")),
        }
    }

    pub fn url(&self) -> String {
        match self {
            Endpoint::Tcp(a) => format!("tcp://{a}"),
            Endpoint::Udp(a) => format!("udp://{a}"),
            Endpoint::Lsl(name) => format!("lsl://{name}"),
            Endpoint::Camera(c) => c.source.url(),
        }
    }
}

/// What the reader threads hand the loop.
#[derive(Debug)]
pub enum Incoming {
    Line(Vec<u8>, Instant),
    TooLong(usize),
    Connected(String),
    Disconnected(String),
    /// The camera's state after a line of its bridge (camera sources only).
    Camera(Box<camera::CameraStatus>),
    /// The camera bridge printed a line behave does not understand.
    CameraLine(String),
    /// The source cannot be read at all (an LSL stream of another layout): the loop ends with
    /// this error rather than wait for frames that cannot come.
    Failed(String),
}

/// What a loop listens on: the address bound, or an LSL inlet's bridge (stopped when dropped).
pub struct Listening {
    pub url: String,
    bridge: Option<std::process::Child>,
}

impl Drop for Listening {
    fn drop(&mut self) {
        if let Some(mut c) = self.bridge.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Binds `ep` and reads it on a thread of its own; returns what it listens on (port 0 gives a
/// free one; an LSL stream is read through its bridge, whose lines arrive as a TCP sender's do:
/// connected at the first, disconnected when the outlet goes away).
pub fn listen(ep: &Endpoint, tx: Sender<Incoming>) -> Result<Listening, LiveError> {
    match ep {
        Endpoint::Lsl(name) => {
            let (child, out, said) = lsl::inlet(name)?;
            let url = ep.url();
            let peer = url.clone();
            std::thread::Builder::new()
                .name("live-lsl".into())
                .spawn(move || {
                    // The bridge prints nothing until the stream is found: connected then.
                    // Its output ending before that is the stream refused (its error said).
                    let mut out = std::io::BufReader::new(out);
                    if !matches!(std::io::BufRead::fill_buf(&mut out), Ok(b) if !b.is_empty()) {
                        let why = said.last_line().unwrap_or_else(|| "the LSL bridge ended".into());
                        let _ = tx.send(Incoming::Failed(format!("{peer}: {}", why.trim_start_matches("error: "))));
                        return;
                    }
                    if tx.send(Incoming::Connected(peer.clone())).is_ok() {
                        read_lines(out, &tx);
                        let _ = tx.send(Incoming::Disconnected(peer));
                    }
                })
                .map_err(|source| LiveError::Listen { url: url.clone(), source })?;
            Ok(Listening { url, bridge: Some(child) })
        }
        Endpoint::Camera(input) => {
            let (child, out) = camera::spawn(input)?;
            let url = ep.url();
            let mut reader = camera::CameraReader::new(input.clone());
            std::thread::Builder::new()
                .name("live-camera".into())
                .spawn(move || read_camera(&mut reader, out, &tx))
                .map_err(|source| LiveError::Listen { url: url.clone(), source })?;
            Ok(Listening { url, bridge: Some(child) })
        }
        _ => {
            let bound = bind(ep, tx)?;
            let url = match ep {
                Endpoint::Udp(_) => Endpoint::Udp(bound),
                _ => Endpoint::Tcp(bound),
            }
            .url();
            Ok(Listening { url, bridge: None })
        }
    }
}

/// The camera bridge's lines as the loop's: connected when the source opens, each frame a line
/// of the live format stamped when it was captured (so the lag the loop measures starts at the
/// camera), the camera's status after each, disconnected at the end.
fn read_camera(reader: &mut camera::CameraReader, out: std::process::ChildStdout, tx: &Sender<Incoming>) {
    let source = reader.status.source.clone();
    let mut first: Option<f64> = None;
    let mut connected = false;
    for line in camera::lines(out) {
        let msg = match reader.line(&line) {
            Ok(camera::CameraItem::Event) => {
                if !connected && reader.status.state.starts_with("opened") {
                    connected = true;
                    if tx.send(Incoming::Connected(source.clone())).is_err() {
                        return;
                    }
                }
                None
            }
            Ok(camera::CameraItem::Frame { captured, frame, .. }) => {
                let t0 = *first.get_or_insert(captured);
                let age = Duration::from_secs_f64((unix_now() - captured).clamp(0.0, 10.0));
                let at = Instant::now().checked_sub(age).unwrap_or_else(Instant::now);
                Some(Incoming::Line(wire::write_line(captured - t0, &frame).into_bytes(), at))
            }
            Err(why) => Some(Incoming::CameraLine(why)),
        };
        if let Some(m) = msg
            && tx.send(m).is_err()
        {
            return;
        }
        if tx.send(Incoming::Camera(Box::new(reader.status.clone()))).is_err() {
            return;
        }
    }
    let _ = tx.send(Incoming::Disconnected(source));
}

/// Binds a TCP or UDP endpoint and reads it on a thread of its own; returns the address bound.
pub fn bind(ep: &Endpoint, tx: Sender<Incoming>) -> Result<SocketAddr, LiveError> {
    let err = |source| LiveError::Listen { url: ep.url(), source };
    match ep {
        Endpoint::Lsl(_) | Endpoint::Camera(_) => unreachable!("an LSL stream or a camera is not bound"),
        Endpoint::Tcp(addr) => {
            let listener = TcpListener::bind(addr).map_err(err)?;
            let bound = listener.local_addr().map_err(err)?;
            std::thread::Builder::new()
                .name("live-tcp".into())
                .spawn(move || {
                    // One sender at a time; a sender that goes away may come back.
                    for conn in listener.incoming() {
                        let Ok(conn) = conn else { continue };
                        let peer = conn.peer_addr().map(|a| a.to_string()).unwrap_or_default();
                        if tx.send(Incoming::Connected(peer.clone())).is_err() {
                            return;
                        }
                        read_lines(conn, &tx);
                        if tx.send(Incoming::Disconnected(peer)).is_err() {
                            return;
                        }
                    }
                })
                .map_err(err)?;
            Ok(bound)
        }
        Endpoint::Udp(addr) => {
            let socket = UdpSocket::bind(addr).map_err(err)?;
            let bound = socket.local_addr().map_err(err)?;
            std::thread::Builder::new()
                .name("live-udp".into())
                .spawn(move || {
                    let mut buf = vec![0u8; 65536];
                    loop {
                        let Ok((n, _)) = socket.recv_from(&mut buf) else { continue };
                        let at = Instant::now();
                        let msg = if n > wire::MAX_LINE { Incoming::TooLong(n) } else { Incoming::Line(trim(&buf[..n]).to_vec(), at) };
                        if tx.send(msg).is_err() {
                            return;
                        }
                    }
                })
                .map_err(err)?;
            Ok(bound)
        }
    }
}

fn trim(b: &[u8]) -> &[u8] {
    let end = b.iter().rposition(|c| !c.is_ascii_whitespace()).map_or(0, |i| i + 1);
    &b[..end]
}

/// Splits a TCP stream into lines, never holding more than [`wire::MAX_LINE`] of one: a longer
/// line is skipped to its end and reported once.
fn read_lines(mut conn: impl Read, tx: &Sender<Incoming>) {
    let mut line: Vec<u8> = Vec::with_capacity(16 * 1024);
    let mut skipping: Option<usize> = None;
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        let n = match conn.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        let at = Instant::now();
        let mut rest = &buf[..n];
        while !rest.is_empty() {
            let (chunk, ended) = match rest.iter().position(|&b| b == b'\n') {
                Some(i) => (&rest[..i], true),
                None => (rest, false),
            };
            rest = if ended { &rest[chunk.len() + 1..] } else { &[] };
            if let Some(skipped) = &mut skipping {
                *skipped += chunk.len();
            } else if line.len() + chunk.len() > wire::MAX_LINE {
                skipping = Some(line.len() + chunk.len());
                line.clear();
            } else {
                line.extend_from_slice(chunk);
            }
            if ended {
                let msg = match skipping.take() {
                    Some(n) => Incoming::TooLong(n),
                    None => Incoming::Line(trim(&line).to_vec(), at),
                };
                line.clear();
                if tx.send(msg).is_err() {
                    return;
                }
            }
        }
    }
    if !line.is_empty() && skipping.is_none() {
        let _ = tx.send(Incoming::Line(trim(&line).to_vec(), Instant::now()));
    }
}

/// Where the commands go.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RobotTarget {
    /// Nowhere (the loop still runs, shows and records).
    None,
    /// A robot's (or a simulated one's) NAOqi.
    Naoqi(NaoqiLink),
}

impl RobotTarget {
    /// `naoqi://HOST[:PORT]` (NAOqi 2.5, plain TCP, port 9559 by default) or
    /// `naoqis://HOST[:PORT]` (2.8/2.9: TLS and a user and a password, port 9503 by default),
    /// the credentials from `credentials_file` or else the environment
    /// ([`credentials::Credentials::from_env`]).
    pub fn parse(url: &str, credentials_file: Option<&std::path::Path>) -> Result<RobotTarget, LiveError> {
        let bad = |why: &str| LiveError::Url { url: url.to_string(), why: why.to_string() };
        let (secure, rest) = match (url.strip_prefix("naoqis://"), url.strip_prefix("naoqi://")) {
            (Some(rest), _) => (true, rest),
            (None, Some(rest)) => (false, rest),
            _ => return Err(bad("expected naoqi://IP[:PORT] (NAOqi 2.5) or naoqis://IP[:PORT] (2.8/2.9)")),
        };
        if let Some((_, host)) = rest.rsplit_once('@') {
            // The URL is not echoed back: it holds the password.
            let shown = format!("{}***@{host}", if secure { "naoqis://" } else { "naoqi://" });
            return Err(LiveError::Url {
                url: shown,
                why: format!(
                    "a user or password does not go in the URL (the process list and the shell's history would show it): \
                 --credentials FILE, or {} and {}",
                    credentials::USER_ENV,
                    credentials::PASSWORD_ENV
                ),
            });
        }
        let (host, port) = match rest.rsplit_once(':') {
            Some((h, p)) => (h, p.parse::<u16>().map_err(|_| bad("the port is a number"))?),
            None => (rest, if secure { 9503 } else { 9559 }),
        };
        if host.is_empty() || !host.chars().all(|c| c.is_ascii_alphanumeric() || ".-_[]:".contains(c)) {
            return Err(bad("the host is a name or an IP address"));
        }
        if !secure {
            if credentials_file.is_some() {
                return Err(bad(
                    "--credentials is for naoqis:// (NAOqi 2.8/2.9): naoqi:// is plain TCP and would carry the password unencrypted",
                ));
            }
            return Ok(RobotTarget::Naoqi(NaoqiLink { url: format!("tcp://{host}:{port}"), credentials: None }));
        }
        let credentials = match credentials_file {
            Some(file) => credentials::Credentials::from_file(file)?,
            None => credentials::Credentials::from_env()?.ok_or_else(|| {
                bad(&format!(
                    "NAOqi 2.8/2.9 wants a user and a password: --credentials FILE (the user on its first line, the password on \
                     its second), or {} and {} (the robot's default user is `nao`)",
                    credentials::USER_ENV,
                    credentials::PASSWORD_ENV
                ))
            })?,
        };
        Ok(RobotTarget::Naoqi(NaoqiLink { url: format!("tcps://{host}:{port}"), credentials: Some(credentials) }))
    }
}

/// Everything `behave live` is told.
#[derive(Clone, Debug)]
pub struct LiveOptions {
    pub from: Endpoint,
    pub to: RobotTarget,
    pub session: session::LiveConfig,
    /// Record into this folder (a dataset folder: the session becomes a sample).
    pub record: Option<record::SessionFiles>,
    /// Write the link log here (beside the recording when recording).
    pub link_log: Option<std::path::PathBuf>,
    /// Stop when the first sender disconnects (TCP), for scripts and tests.
    pub exit_on_disconnect: bool,
    /// Stop after this many seconds.
    pub max_seconds: Option<f64>,
    /// The arms' external collision protection while the session runs (on: NAOqi's default;
    /// it slows or stops the arms near a person, i.e. at every handshake).
    pub arms_protection: bool,
    /// How each step reaches ALMotion (per joint, the default; interpolated; one share for all).
    pub motion: naoqi::MotionMode,
}

/// What the loop shows while it runs (the window's Live source reads it).
#[derive(Clone, Debug, Default)]
pub struct LiveStatus {
    pub listening: String,
    pub phase: Option<Phase>,
    pub counters: Counters,
    /// Frames and steps a second over the last second.
    pub frame_hz: f64,
    pub step_hz: f64,
    /// Packet in → command out over the last second (ms): median and largest.
    pub lag_ms_p50: f64,
    pub lag_ms_max: f64,
    pub sender: Option<String>,
    /// The robot link: `none`, `connecting`, `ready`, or why it is down.
    pub robot: String,
    pub robot_commands: u64,
    pub robot_errors: u64,
    /// Commands the bridge skipped because the robot had three still in flight (it answers slowly).
    pub robot_skipped: u64,
    /// Times the robot reported the arms' speed clipped near an obstacle (external collision
    /// protection), and the chains it named last.
    pub robot_clipped: u64,
    pub robot_clipped_chains: String,
    /// A killed session's robot state was restored before this session prepared the robot.
    pub robot_restored_previous: bool,
    /// The newest user frame and command, for the view, and the robot's own angles read back.
    pub user: Option<crate::data::placement::UserSkeleton>,
    pub commanded: Option<PepperAngles>,
    pub sensed: Option<PepperAngles>,
    /// A camera source's state: what it sees and what it has given (camera sources only).
    pub camera: Option<camera::CameraStatus>,
}

/// A running loop's handle: its status, and a flag that stops it.
#[derive(Clone, Default)]
pub struct LiveHandle {
    pub status: Arc<Mutex<LiveStatus>>,
    pub stop: Arc<AtomicBool>,
}

impl LiveHandle {
    pub fn snapshot(&self) -> LiveStatus {
        self.status.lock().map(|s| s.clone()).unwrap_or_default()
    }
}

/// The one-line summary of a status (the command line prints it every second).
pub fn status_line(s: &LiveStatus) -> String {
    let clipped =
        if s.robot_clipped > 0 { format!(", arms clipped {} times ({})", s.robot_clipped, s.robot_clipped_chains) } else { String::new() };
    let skipped = if s.robot_skipped > 0 { format!(", {} skipped (robot slow)", s.robot_skipped) } else { String::new() };
    let camera = s.camera.as_ref().map(|c| format!(", camera: {}", camera_summary(c))).unwrap_or_default();
    format!(
        "{:?}: {:.1} frames/s, {:.1} steps/s, lag {:.1} ms (max {:.1}), frames {}, bad {}, out of order {}, no user {}, robot {} ({} sent{skipped}){clipped}{camera}",
        s.phase.unwrap_or(Phase::Waiting),
        s.frame_hz,
        s.step_hz,
        s.lag_ms_p50,
        s.lag_ms_max,
        s.counters.frames,
        s.counters.bad_total(),
        s.counters.out_of_order,
        s.counters.no_user,
        s.robot,
        s.robot_commands
    )
}

/// A camera's state in one line: who is in view and what it has given.
pub fn camera_summary(c: &camera::CameraStatus) -> String {
    let n = &c.counts;
    let people = match c.people {
        0 => "nobody in view".to_string(),
        1 => "1 person".to_string(),
        _ => format!("2 people, the {} is the user", c.chosen),
    };
    let at = c.distance_m.map(|d| format!(" at {d:.1} m")).unwrap_or_default();
    format!(
        "{}; {people}{at}; {} frames: {} without a person, {} with two, {} partly out of view, {} dark, lost {} times",
        c.state, n.frames, n.no_person, n.two_people, n.partial, n.dark, n.lost
    )
}

/// Where a run's frames, steps, commands and events go: the recording, the link log, the robot.
struct Outputs {
    started: Instant,
    /// The same moment on the wall clock (the bridge stamps what it reads back in Unix time).
    started_unix: f64,
    recorder: Option<record::Recorder>,
    log: Option<record::LineLog>,
    robot: Option<naoqi::Bridge>,
}

impl Outputs {
    /// Seconds since the run started.
    fn wall(&self, at: Instant) -> f64 {
        at.duration_since(self.started).as_secs_f64()
    }

    fn event(&mut self, at: Instant, what: &str, detail: serde_json::Value) {
        let wall = self.wall(at);
        if let Some(l) = &mut self.log {
            let _ = l.line(&serde_json::json!({ "wall": (wall * 1e4).round() / 1e4, "event": what, "detail": detail }).to_string());
        }
    }

    /// The robot's own angles read back since the last call, into the recording and the status.
    fn sensed(&mut self, status: &mut LiveStatus) -> Result<(), LiveError> {
        let Some(r) = &mut self.robot else { return Ok(()) };
        for (unix, a) in r.take_sensed() {
            status.sensed = Some(a);
            if let Some(rec) = &mut self.recorder {
                rec.sensed(unix - self.started_unix, &a)?;
            }
        }
        Ok(())
    }

    fn health(&mut self, at: Instant, status: &LiveStatus) {
        let wall = self.wall(at);
        if let Some(l) = &mut self.log {
            let _ = l.line(&health_json(wall, status).to_string());
        }
    }

    /// A command outside a step (holding, going to rest) to the robot and the recording.
    fn command(&mut self, at: Instant, c: &crate::robot::PepperAngles) -> Result<(), LiveError> {
        if let Some(r) = &mut self.robot {
            r.send(c);
        }
        let wall = self.wall(at);
        if let Some(rec) = &mut self.recorder {
            rec.command(wall, c)?;
        }
        Ok(())
    }
}

/// The run's status and what happened over the last second.
struct Tally {
    status: LiveStatus,
    second: Window,
    /// The robot's clip reports and restore already written to the link log.
    logged_clipped: u64,
    logged_restored: bool,
}

/// One line from the sender through the loop: its frame recorded, its steps to the robot and the
/// recording, the view's status updated.
fn take_line(
    live: &mut LiveLoop,
    out: &mut Outputs,
    tally: &mut Tally,
    handle: &LiveHandle,
    bytes: &[u8],
    at: Instant,
) -> Result<(), LiveError> {
    let step = live.on_line(bytes, at);
    tally.second.frames += u64::from(step.accepted.is_some());
    let wall = out.wall(at);
    if let (Some(rec), Some(f)) = (&mut out.recorder, &step.accepted) {
        rec.frame(wall, f)?;
    }
    if let Some(f) = &step.accepted
        && let Some(b) = f.frame.body(live.config().user_slot)
    {
        tally.status.user = Some(crate::data::placement::scene_skeleton(b));
    }
    for s in &step.steps {
        if let Some(r) = &mut out.robot {
            r.send(&s.commanded);
        }
        let done = Instant::now();
        tally.second.lags.push(done.duration_since(at).as_secs_f64() * 1e3);
        tally.second.steps += 1;
        let wall = out.wall(done);
        if let Some(rec) = &mut out.recorder {
            rec.step(wall, s)?;
        }
        tally.status.commanded = Some(s.commanded);
    }
    for n in &step.notices {
        note(out, at, n);
    }
    // The view follows every step (the rest of the status once a second).
    if !step.steps.is_empty()
        && let Ok(mut shared) = handle.status.lock()
    {
        shared.user = tally.status.user;
        shared.commanded = tally.status.commanded;
        shared.sensed = tally.status.sensed;
        shared.camera.clone_from(&tally.status.camera);
        shared.counters = live.counters.clone();
        shared.phase = Some(live.phase());
    }
    Ok(())
}

/// Runs the loop until stopped; returns the finished recording's summary, if recording.
pub fn run(
    mut live: LiveLoop,
    opts: &LiveOptions,
    handle: &LiveHandle,
    mut on_status: impl FnMut(&LiveStatus),
) -> Result<Option<record::Finished>, LiveError> {
    let started = Instant::now();
    let (tx, rx) = std::sync::mpsc::channel();
    let listener = listen(&opts.from, tx)?;
    let listening = listener.url.clone();
    let mut out = Outputs {
        started,
        recorder: opts.record.clone().map(record::Recorder::create).transpose()?,
        log: opts.link_log.as_deref().map(record::LineLog::create).transpose()?,
        robot: match &opts.to {
            RobotTarget::None => None,
            RobotTarget::Naoqi(link) => {
                Some(naoqi::Bridge::new(link.clone(), live.config().speed_fraction, opts.arms_protection, opts.motion))
            }
        },
        started_unix: unix_now(),
    };
    out.event(started, "listening", serde_json::json!(listening));
    let mut tally = Tally {
        status: LiveStatus { listening, robot: "none".into(), ..LiveStatus::default() },
        second: Window::default(),
        logged_clipped: 0,
        logged_restored: false,
    };
    if let Ok(mut s) = handle.status.lock() {
        *s = tally.status.clone();
    }
    on_status(&tally.status);
    let mut next_report = started + Duration::from_secs(1);
    let mut first_sender_gone = false;
    loop {
        let now = Instant::now();
        if handle.stop.load(Ordering::Relaxed) || first_sender_gone || opts.max_seconds.is_some_and(|s| out.wall(now) >= s) {
            break;
        }
        if let Some(r) = &mut out.robot {
            r.poll(now);
            if let Some(why) = r.fatal() {
                out.event(now, "robot_failed", serde_json::json!(why));
                return Err(LiveError::RobotLink(why));
            }
        }
        match rx.recv_timeout(Duration::from_millis(20)) {
            Ok(Incoming::Line(bytes, at)) => take_line(&mut live, &mut out, &mut tally, handle, &bytes, at)?,
            Ok(Incoming::TooLong(n)) => {
                for n in &live.on_bad(wire::BadLine::TooLong(n)).notices {
                    note(&mut out, now, n);
                }
            }
            Ok(Incoming::Connected(peer)) => {
                live.sender_connected();
                out.event(now, "connected", serde_json::json!(peer));
                tally.status.sender = Some(peer);
            }
            Ok(Incoming::Camera(c)) => {
                camera_events(&mut out, now, tally.status.camera.as_ref(), &c);
                tally.status.camera = Some(*c);
            }
            Ok(Incoming::CameraLine(why)) => out.event(now, "camera_bad_line", serde_json::json!(why)),
            Ok(Incoming::Failed(why)) => {
                out.event(now, "source_failed", serde_json::json!(why));
                return Err(LiveError::Source(why));
            }
            Ok(Incoming::Disconnected(peer)) => {
                out.event(now, "disconnected", serde_json::json!(peer));
                tally.status.sender = None;
                first_sender_gone = opts.exit_on_disconnect;
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        let now = Instant::now();
        let (commands, notices) = live.on_idle(now);
        for c in &commands {
            out.command(now, c)?;
            tally.status.commanded = Some(*c);
        }
        for n in &notices {
            note(&mut out, now, n);
        }
        out.sensed(&mut tally.status)?;
        if now >= next_report {
            next_report += Duration::from_secs(1);
            tally.second.report(&mut tally.status);
            refresh(&mut tally.status, &live, out.robot.as_ref());
            if tally.status.robot_clipped > tally.logged_clipped {
                tally.logged_clipped = tally.status.robot_clipped;
                out.event(
                    now,
                    "arms_clipped",
                    serde_json::json!({ "chains": tally.status.robot_clipped_chains, "times": tally.status.robot_clipped }),
                );
            }
            if tally.status.robot_restored_previous && !tally.logged_restored {
                tally.logged_restored = true;
                out.event(now, "robot_restored_previous", serde_json::json!("a killed session's robot state was restored first"));
            }
            out.health(now, &tally.status);
            if let Ok(mut s) = handle.status.lock() {
                *s = tally.status.clone();
            }
            on_status(&tally.status);
        }
    }
    // Back to rest before the link closes, at the same limits and 10 Hz; then the bridge gives
    // the robot back (what it changed, restored).
    for c in &live.to_rest() {
        out.command(Instant::now(), c)?;
        if out.robot.is_some() {
            std::thread::sleep(Duration::from_secs_f64(session::STEP_S));
        }
    }
    if let Some(r) = &mut out.robot {
        r.bye();
    }
    out.sensed(&mut tally.status)?;
    let mut status = tally.status;
    refresh(&mut status, &live, out.robot.as_ref());
    out.health(Instant::now(), &status);
    out.event(Instant::now(), "stopped", serde_json::Value::Null);
    drop(out.robot.take());
    let finished = out.recorder.take().map(record::Recorder::finish).transpose()?;
    if let Ok(mut s) = handle.status.lock() {
        *s = status;
    }
    Ok(finished)
}

/// What changed at the camera, into the link log: its state (opened, lost, ended), a second
/// person coming into view or going, the first dark frame of a run of them.
fn camera_events(out: &mut Outputs, at: Instant, before: Option<&camera::CameraStatus>, now: &camera::CameraStatus) {
    if before.is_none_or(|b| b.state != now.state) {
        out.event(at, "camera", serde_json::json!(now.state));
    }
    let people_before = before.map_or(0, |b| b.people);
    if (people_before >= 2) != (now.people >= 2) {
        out.event(at, "camera_people", serde_json::json!({ "people": now.people, "user": now.chosen }));
    }
    if now.dark && !before.is_some_and(|b| b.dark) {
        out.event(at, "camera_dark", serde_json::json!({ "frames": now.counts.dark }));
    }
}

/// The loop's and the robot link's state into the status (once a second, and at the end).
fn refresh(status: &mut LiveStatus, live: &LiveLoop, robot: Option<&naoqi::Bridge>) {
    status.phase = Some(live.phase());
    status.counters = live.counters.clone();
    if let Some(r) = robot {
        status.robot = r.state();
        status.robot_commands = r.sent;
        status.robot_errors = r.errors;
        let (skipped, _, clipped, chains, restored) = r.counts();
        (status.robot_skipped, status.robot_clipped, status.robot_clipped_chains, status.robot_restored_previous) =
            (skipped, clipped, chains, restored);
    }
}

/// A notice of the loop as an event of the link log.
fn note(out: &mut Outputs, at: Instant, n: &Notice) {
    let (what, detail) = match n {
        Notice::EpisodeStarted { episode, t } => ("episode", serde_json::json!({ "episode": episode, "t": t })),
        Notice::BadLine(e) => ("bad_line", serde_json::json!({ "kind": e.kind(), "why": e.to_string() })),
        Notice::OutOfOrder { t, last } => ("out_of_order", serde_json::json!({ "t": t, "last": last })),
        Notice::ClockReset { t, last } => ("clock_reset", serde_json::json!({ "t": t, "last": last })),
        Notice::Reanchored { t, missed } => ("reanchored", serde_json::json!({ "t": t, "missed_steps": missed })),
        Notice::Silent => ("silent", serde_json::Value::Null),
        Notice::UserGone => ("user_gone", serde_json::Value::Null),
        Notice::Resumed { after_s } => ("resumed", serde_json::json!({ "after_s": after_s })),
        Notice::Resting => ("resting", serde_json::Value::Null),
        Notice::AtRest => ("at_rest", serde_json::Value::Null),
    };
    out.event(at, what, detail);
}

/// Seconds since the Unix epoch.
fn unix_now() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}

fn health_json(wall_s: f64, s: &LiveStatus) -> serde_json::Value {
    serde_json::json!({
        "wall": (wall_s * 1e4).round() / 1e4,
        "health": {
            "phase": format!("{:?}", s.phase.unwrap_or(Phase::Waiting)),
            "frame_hz": s.frame_hz, "step_hz": s.step_hz,
            "lag_ms_p50": s.lag_ms_p50, "lag_ms_max": s.lag_ms_max,
            "counters": s.counters,
            "robot": s.robot, "robot_commands": s.robot_commands, "robot_errors": s.robot_errors,
            "robot_skipped": s.robot_skipped, "robot_clipped": s.robot_clipped, "robot_clipped_chains": s.robot_clipped_chains,
            "robot_restored_previous": s.robot_restored_previous,
            "camera": s.camera.as_ref().map(|c| serde_json::json!({ "state": c.state, "people": c.people, "counts": c.counts })),
        }
    })
}

/// What happened over the last second.
#[derive(Default)]
struct Window {
    frames: u64,
    steps: u64,
    lags: Vec<f64>,
}

impl Window {
    fn report(&mut self, s: &mut LiveStatus) {
        s.frame_hz = self.frames as f64;
        s.step_hz = self.steps as f64;
        self.lags.sort_by(f64::total_cmp);
        s.lag_ms_p50 = self.lags.get(self.lags.len() / 2).copied().unwrap_or(0.0);
        s.lag_ms_max = self.lags.last().copied().unwrap_or(0.0);
        *self = Window::default();
    }
}

/// Where `behave stream` sends lines: a TCP connection (a listener not up yet is waited for,
/// 5 s), a UDP address, or an LSL outlet.
enum LineSender {
    Tcp(TcpStream),
    Udp(UdpSocket, SocketAddr),
    Lsl(lsl::Outlet),
}

impl LineSender {
    fn open(to: &Endpoint) -> Result<LineSender, LiveError> {
        let send_err = |source| LiveError::Send { url: to.url(), source };
        Ok(match to {
            Endpoint::Lsl(name) => LineSender::Lsl(lsl::Outlet::open(name)?),
            Endpoint::Tcp(addr) => {
                let deadline = Instant::now() + Duration::from_secs(5);
                let conn = loop {
                    match TcpStream::connect(addr) {
                        Ok(c) => break c,
                        Err(e) if Instant::now() >= deadline => return Err(send_err(e)),
                        Err(_) => std::thread::sleep(Duration::from_millis(50)),
                    }
                };
                conn.set_nodelay(true).map_err(send_err)?;
                LineSender::Tcp(conn)
            }
            Endpoint::Udp(addr) => {
                let bind: SocketAddr = if addr.is_ipv4() { "0.0.0.0:0".parse().expect("v4") } else { "[::]:0".parse().expect("v6") };
                LineSender::Udp(UdpSocket::bind(bind).map_err(send_err)?, *addr)
            }
            Endpoint::Camera(_) => {
                return Err(LiveError::Url { url: to.url(), why: "a camera is a source: send to tcp://, udp:// or lsl://".into() });
            }
        })
    }

    fn send(&mut self, mut line: String) -> std::io::Result<()> {
        match self {
            LineSender::Tcp(c) => {
                line.push('\n');
                c.write_all(line.as_bytes())
            }
            LineSender::Lsl(o) => o.send(&line),
            LineSender::Udp(s, addr) => s.send_to(line.as_bytes(), *addr).map(|_| ()),
        }
    }
}

/// Sends `file` to `to` at its own 30 Hz (× `speed`), `repeat` times over (the sender's clock
/// running on), each frame one line or datagram stamped with its time.
pub fn stream(file: &crate::data::format::JointFile, to: &Endpoint, speed: f64, repeat: usize) -> Result<usize, LiveError> {
    let mut out = LineSender::open(to)?;
    let started = Instant::now();
    let period = 1.0 / crate::data::extraction::SOURCE_HZ as f64;
    let mut sent = 0;
    for (i, frame) in file.frames.iter().cycle().take(file.frames.len() * repeat).enumerate() {
        let t = i as f64 * period;
        let due = started + Duration::from_secs_f64(t / speed);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        out.send(wire::write_line(t, frame)).map_err(|source| LiveError::Send { url: to.url(), source })?;
        sent += 1;
    }
    Ok(sent)
}

/// Sends a camera's user to `to` as it comes (each frame stamped with when it was captured,
/// from 0), until the source ends or `stop` is set; `on_status` sees the camera's state after
/// every frame. Returns the frames sent.
pub fn stream_camera(
    input: &camera::CameraInput,
    to: &Endpoint,
    stop: &AtomicBool,
    mut on_status: impl FnMut(&camera::CameraStatus),
) -> Result<usize, LiveError> {
    // The bridge first, the receiver once the source has opened: a file the bridge cannot read
    // is said as such, not as a receiver that is not there.
    let (mut child, lines) = camera::spawn(input)?;
    let mut out: Option<LineSender> = None;
    let mut reader = camera::CameraReader::new(input.clone());
    let mut first = None;
    let mut sent = 0;
    let mut result = Ok(());
    for line in camera::lines(lines) {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        if out.is_none() {
            match LineSender::open(to) {
                Ok(o) => out = Some(o),
                Err(e) => {
                    result = Err(e);
                    break;
                }
            }
        }
        match reader.line(&line) {
            Ok(camera::CameraItem::Frame { captured, frame, .. }) => {
                let t0 = *first.get_or_insert(captured);
                let Some(o) = out.as_mut() else { break };
                if let Err(source) = o.send(wire::write_line(captured - t0, &frame)) {
                    result = Err(LiveError::Send { url: to.url(), source });
                    break;
                }
                sent += 1;
            }
            Ok(camera::CameraItem::Event) => {}
            Err(why) => eprintln!("{}: {why}", input.source.url()),
        }
        on_status(&reader.status);
    }
    let _ = child.kill();
    let status = child.wait();
    result?;
    // The bridge's own refusal (a file it cannot read) is an error, not an empty stream.
    match status {
        Ok(s) if !s.success() && sent == 0 && !stop.load(Ordering::Relaxed) => Err(LiveError::Camera(camera::CameraError {
            source_name: input.source.url(),
            why: "the camera bridge stopped before the first frame (its error is above)".into(),
        })),
        _ => Ok(sent),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn url_of(t: &RobotTarget) -> &str {
        match t {
            RobotTarget::Naoqi(link) => &link.url,
            RobotTarget::None => "",
        }
    }

    #[test]
    fn naoqi_urls_take_each_versions_port_and_never_a_password() {
        assert_eq!(url_of(&RobotTarget::parse("naoqi://10.0.0.5", None).unwrap()), "tcp://10.0.0.5:9559");
        assert_eq!(url_of(&RobotTarget::parse("naoqi://pepper.local:9600", None).unwrap()), "tcp://pepper.local:9600");
        let creds = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(creds.path(), "nao\nsecret\n").unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(creds.path(), std::fs::Permissions::from_mode(0o600)).unwrap();
        }
        let t = RobotTarget::parse("naoqis://10.0.0.5", Some(creds.path())).unwrap();
        assert_eq!(url_of(&t), "tcps://10.0.0.5:9503");
        assert!(matches!(&t, RobotTarget::Naoqi(NaoqiLink { credentials: Some(c), .. }) if c.user == "nao"));
        assert!(!format!("{t:?}").contains("secret"));
        assert_eq!(url_of(&RobotTarget::parse("naoqis://10.0.0.5:9600", Some(creds.path())).unwrap()), "tcps://10.0.0.5:9600");
        for (url, file, want) in [
            ("naoqis://nao:secret@10.0.0.5", Some(creds.path()), "naoqis://***@10.0.0.5: a user or password does not go in the URL"),
            ("naoqi://nao@10.0.0.5", None, "naoqi://***@10.0.0.5: a user or password does not go in the URL"),
            ("naoqi://10.0.0.5", Some(creds.path()), "would carry the password unencrypted"),
            ("tcps://10.0.0.5:9503", None, "expected naoqi://"),
            ("naoqis://10.0.0.5:x", Some(creds.path()), "the port is a number"),
        ] {
            let e = RobotTarget::parse(url, file).unwrap_err().to_string();
            assert!((url.contains('@') || e.starts_with(url)) && e.contains(want) && !e.contains("secret"), "{url}: {e}");
        }
    }
}
