//! `behave bench --live`: the live loop's latency, packet in → angles out, over loopback TCP
//! as `behave live` runs it (the same reader thread, parser and loop): a sender thread sends an
//! embedded handshake at 30 Hz stamped with when it sent each frame; the time from that send to
//! the step's command is one sample.

use std::io::Write;
use std::sync::mpsc::RecvTimeoutError;
use std::time::{Duration, Instant};

use super::session::{LiveConfig, LiveLoop};
use super::{Endpoint, Incoming, LiveError};
use crate::data::format::JointFile;
use crate::model::ModelConfig;
use crate::model::host::HostGenerator;

/// Latency figures of one configuration (milliseconds).
#[derive(Clone, Debug, serde::Serialize)]
pub struct LatencyReport {
    pub reach: bool,
    pub steps: usize,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
    /// The generator's step alone (the loop's work without the link), median.
    pub step_p50_ms: f64,
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// Runs `steps` steps (at 10 Hz: `steps / 10` seconds) of `file` through the loop.
pub fn latency(
    model: ModelConfig,
    generator: HostGenerator,
    file: &JointFile,
    reach: bool,
    steps: usize,
) -> Result<LatencyReport, LiveError> {
    let (tx, rx) = std::sync::mpsc::channel();
    let addr = super::bind(&Endpoint::Tcp("127.0.0.1:0".parse().expect("address")), tx)?;
    let frames = steps * 3;
    let mut live = LiveLoop::new(model, generator, LiveConfig { reach, ..LiveConfig::default() });
    let file = file.clone();
    let sender = std::thread::spawn(move || -> std::io::Result<Vec<Instant>> {
        let mut conn = std::net::TcpStream::connect(addr)?;
        conn.set_nodelay(true)?;
        let started = Instant::now();
        let mut sent = Vec::with_capacity(frames);
        for i in 0..frames {
            let due = started + Duration::from_secs_f64(i as f64 / 30.0);
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
            let mut line = super::wire::write_line(i as f64 / 30.0, &file.frames[i % file.frames.len()]);
            line.push('\n');
            sent.push(Instant::now());
            conn.write_all(line.as_bytes())?;
        }
        Ok(sent)
    });
    let mut done: Vec<(f64, Instant, f64)> = Vec::new();
    loop {
        match rx.recv_timeout(Duration::from_secs(2)) {
            Ok(Incoming::Line(bytes, at)) => {
                let t0 = Instant::now();
                let out = live.on_line(&bytes, at);
                let work = t0.elapsed().as_secs_f64() * 1e3;
                for s in out.steps {
                    done.push((s.t, Instant::now(), work));
                }
            }
            Ok(Incoming::Disconnected(_)) => break,
            Ok(_) => {}
            Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => break,
        }
    }
    let sent = sender
        .join()
        .map_err(|_| LiveError::Send { url: format!("tcp://{addr}"), source: std::io::Error::other("the sender panicked") })?;
    let sent = sent.map_err(|source| LiveError::Send { url: format!("tcp://{addr}"), source })?;
    let mut lat: Vec<f64> = done
        .iter()
        .filter_map(|(t, at, _)| sent.get((t * 30.0).round() as usize).map(|s| at.duration_since(*s).as_secs_f64() * 1e3))
        .collect();
    let mut work: Vec<f64> = done.iter().map(|d| d.2).collect();
    lat.sort_by(f64::total_cmp);
    work.sort_by(f64::total_cmp);
    Ok(LatencyReport {
        reach,
        steps: lat.len(),
        p50_ms: percentile(&lat, 0.5),
        p99_ms: percentile(&lat, 0.99),
        max_ms: lat.last().copied().unwrap_or(0.0),
        step_p50_ms: percentile(&work, 0.5),
    })
}

/// The camera path's latency (milliseconds): frame captured → angles out, and the part of it
/// before behave has the frame (capture, MediaPipe, the pipe).
#[derive(Clone, Debug, serde::Serialize)]
pub struct CameraLatencyReport {
    pub steps: usize,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub landmarks_p50_ms: f64,
    pub landmarks_p99_ms: f64,
    pub frames: u64,
    pub no_person: u64,
    pub frame_hz: f64,
    /// The joints' frame-to-frame motion as MediaPipe gives them and filtered (mm).
    pub raw_motion_mm: f64,
    pub filtered_motion_mm: f64,
}

/// Plays `input` through the camera bridge into the loop until it ends.
pub fn camera_latency(
    model: ModelConfig,
    generator: HostGenerator,
    input: &super::camera::CameraInput,
) -> Result<CameraLatencyReport, LiveError> {
    let (tx, rx) = std::sync::mpsc::channel();
    let _listening = super::listen(&Endpoint::Camera(input.clone()), tx)?;
    let mut live = LiveLoop::new(model, generator, LiveConfig::default());
    let (mut lat, mut read) = (Vec::new(), Vec::new());
    let mut status = None;
    let (mut first, mut last) = (None, None);
    loop {
        match rx.recv_timeout(Duration::from_secs(30)) {
            Ok(Incoming::Line(bytes, at)) => {
                read.push(at.elapsed().as_secs_f64() * 1e3);
                first.get_or_insert(at);
                last = Some(at);
                for _ in live.on_line(&bytes, at).steps {
                    lat.push(at.elapsed().as_secs_f64() * 1e3);
                }
            }
            Ok(Incoming::Camera(c)) => status = Some(*c),
            Ok(Incoming::Disconnected(_)) => break,
            Ok(_) => {}
            Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => break,
        }
    }
    let status = status.unwrap_or_default();
    lat.sort_by(f64::total_cmp);
    read.sort_by(f64::total_cmp);
    let span = match (first, last) {
        (Some(a), Some(b)) => b.duration_since(a).as_secs_f64(),
        _ => 0.0,
    };
    Ok(CameraLatencyReport {
        steps: lat.len(),
        p50_ms: percentile(&lat, 0.5),
        p99_ms: percentile(&lat, 0.99),
        landmarks_p50_ms: percentile(&read, 0.5),
        landmarks_p99_ms: percentile(&read, 0.99),
        frames: status.counts.frames,
        no_person: status.counts.no_person,
        raw_motion_mm: status.counts.raw_motion_mm,
        filtered_motion_mm: status.counts.filtered_motion_mm,
        frame_hz: if span > 0.0 { (read.len().saturating_sub(1)) as f64 / span } else { 0.0 },
    })
}
