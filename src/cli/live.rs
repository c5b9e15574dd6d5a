//! `behave live` (a skeleton stream in, the generator at 10 Hz, Pepper over NAOqi out, the
//! session recorded) and `behave stream` (a recording sent as such a stream).

use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::Ordering;

use anyhow::{Result, bail};

use crate::data::format::JointFile;
use crate::data::scenario::ScenarioId;
use crate::live::record::SessionFiles;
use crate::live::session::{LiveConfig, LiveLoop};
use crate::live::{Endpoint, LiveHandle, LiveOptions, RobotTarget};

#[derive(clap::Args, Debug)]
pub struct LiveArgs {
    /// Where the skeleton stream comes in: tcp://HOST:PORT (one JSON frame a line),
    /// udp://HOST:PORT (one a datagram; port 0 picks a free one, printed), lsl://NAME (a Lab
    /// Streaming Layer outlet of that name, 450 channels: docs/live.md), or a person at a
    /// camera through MediaPipe: camera://N (0: the laptop's own), video://FILE, image://FILE.
    /// Not needed with --finish.
    #[arg(long, required_unless_present = "finish")]
    pub from: Option<String>,
    #[command(flatten)]
    pub camera: CameraArgs,
    /// Where the commands go: naoqi://IP[:PORT] (NAOqi 2.5: ALMotion.setAngles over libqi, port
    /// 9559 by default) or naoqis://IP[:PORT] (NAOqi 2.8/2.9: TLS with a user and a password,
    /// port 9503 by default). Without it the loop runs, shows and records only.
    #[arg(long)]
    pub to: Option<String>,
    /// The user and password for --to naoqis://: a file with the user on its first line and the
    /// password on its second, readable by you only. Without it: $BEHAVE_NAOQI_CREDENTIALS (such
    /// a file), or $BEHAVE_NAOQI_USER and $BEHAVE_NAOQI_PASSWORD. Never the password itself.
    #[arg(long, value_name = "FILE")]
    pub credentials: Option<PathBuf>,
    /// A checkpoint (default: the bundled one).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Retarget the handshake so the robot's hand meets the user's (docs/handshake.md).
    #[arg(long)]
    pub reach: bool,
    /// Record the session into this dataset folder as a sample (P900A000S001, …): the .joint
    /// triplet, the generated behaviour and the link log.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// The recording's scenario label, e.g. A005 (default A000: not labelled).
    #[arg(long, default_value = "A000")]
    pub scenario: ScenarioId,
    /// The link log (JSON lines: events and health every second); with --record it goes beside
    /// the recording.
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// The user's body slot in the stream (the recordings' C001: 1).
    #[arg(long, default_value_t = crate::data::USER_SLOT, value_parser = super::common::whole_in::<0, 5>)]
    pub user_slot: usize,
    /// Share of each joint's velocity limit a command may use; each joint's setAngles speed is
    /// the share that covers its step in 100 ms, at most this (docs/live.md, "Smooth motion").
    #[arg(long, default_value_t = crate::export::VELOCITY_SHARE)]
    pub speed_fraction: f64,
    /// The arms' external collision protection while streaming: `on` (NAOqi's default) slows or
    /// stops the arms near a person, which a handshake always is (the status says when the robot
    /// reports it); `off` for a supervised demonstration. Restored to what it was on exit.
    #[arg(long, default_value = "on", value_parser = ["on", "off"])]
    pub arms_protection: String,
    /// How each 10 Hz step reaches ALMotion: `per-joint` (each joint at the share that keeps it
    /// moving until the next step), `interpolated` (50 Hz setpoints between steps) or
    /// `one-share` (every joint at --speed-fraction: the stop-and-go, for comparison); measured
    /// in docs/live.md, "Smooth motion".
    #[arg(long, value_enum, default_value_t = crate::live::MotionMode::PerJoint)]
    pub motion: crate::live::MotionMode,
    /// Seconds without a frame before the robot holds.
    #[arg(long, default_value_t = 0.5)]
    pub hold_after: f64,
    /// Seconds without a frame before the robot returns to rest.
    #[arg(long, default_value_t = 3.0)]
    pub rest_after: f64,
    /// Seed of a sampling checkpoint's draws: episode k answers with draw k under it (one draw
    /// a whole episode; a deterministic checkpoint ignores it).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Stop when the first TCP sender disconnects.
    #[arg(long)]
    pub exit_on_disconnect: bool,
    /// Stop after this many seconds.
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Finish the sessions in this folder that were killed before they wrote their views, and exit.
    #[arg(long, conflicts_with_all = ["from", "to", "record"])]
    pub finish: Option<PathBuf>,
    /// No status line every second.
    #[arg(long)]
    pub quiet: bool,
}

/// How a camera source is read (camera://, video://, image:// and `behave stream --camera`).
#[derive(clap::Args, Debug)]
pub struct CameraArgs {
    /// The camera's horizontal field of view in degrees: the user's distance is estimated from
    /// their size in the image with it (docs/live.md, "A laptop camera").
    #[arg(long, default_value_t = crate::live::camera::landmarks::DEFAULT_FOV_DEG)]
    pub fov: f64,
    /// Which of two people in view is the user: the nearest or the most central.
    #[arg(long, default_value = "nearest", value_parser = ["nearest", "central"])]
    pub choose: String,
    /// A photograph: frames a second it is sent at (default 30); a video: instead of its own rate.
    #[arg(long)]
    pub fps: Option<f64>,
}

impl CameraArgs {
    /// The camera input for `source`, with these settings and `repeat`.
    pub fn input(&self, source: crate::live::camera::CameraSource, repeat: usize) -> Result<crate::live::camera::CameraInput> {
        if !(self.fov.is_finite() && (10.0..=170.0).contains(&self.fov)) {
            bail!("--fov {}: a field of view in degrees, 10 to 170", self.fov);
        }
        if let Some(f) = self.fps
            && !(f.is_finite() && (0.1..=240.0).contains(&f))
        {
            bail!("--fps {f}: 0.1 to 240 frames a second");
        }
        let mut input = crate::live::camera::CameraInput::new(source);
        input.fov_deg = self.fov;
        input.choose = if self.choose == "central" { crate::live::camera::Choose::Central } else { crate::live::camera::Choose::Nearest };
        input.fps = self.fps;
        input.repeat = repeat;
        Ok(input)
    }
}

#[derive(clap::Args, Debug)]
pub struct StreamArgs {
    /// A .joint file (C001: the user in slot 1); or --camera, --video, --image.
    #[arg(required_unless_present_any = ["camera_index", "video", "image"])]
    pub file: Option<PathBuf>,
    /// A camera by number (0: the laptop's own): the person in front of it, through MediaPipe.
    #[arg(long = "camera", conflicts_with_all = ["file", "video", "image"])]
    pub camera_index: Option<u32>,
    /// A video file of a person, played at its own rate (as a camera would give it).
    #[arg(long, conflicts_with_all = ["file", "image"])]
    pub video: Option<PathBuf>,
    /// A photograph of a person, sent --repeat times at --fps.
    #[arg(long, conflicts_with = "file")]
    pub image: Option<PathBuf>,
    #[command(flatten)]
    pub camera: CameraArgs,
    /// tcp://HOST:PORT, udp://HOST:PORT, or lsl://NAME (an LSL outlet of that name, which
    /// starts sending once a consumer is there).
    #[arg(long)]
    pub to: String,
    /// Faster (2) or slower (0.5) than the recording's 30 Hz.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Send the recording (or play the video, or the photograph's frames) this many times over,
    /// its clock running on.
    #[arg(long, default_value_t = 1, value_parser = super::common::whole_in::<1, 100_000>)]
    pub repeat: usize,
}

pub fn stream(a: StreamArgs) -> Result<()> {
    if !(a.speed.is_finite() && a.speed > 0.0 && a.speed <= 1000.0) {
        bail!("--speed {}: must be above 0 and at most 1000", a.speed);
    }
    let to = Endpoint::parse(&a.to)?;
    use crate::live::camera::CameraSource;
    let source = match (&a.camera_index, &a.video, &a.image) {
        (Some(n), _, _) => Some(CameraSource::Camera(*n)),
        (_, Some(v), _) => Some(CameraSource::Video(v.clone())),
        (_, _, Some(i)) => Some(CameraSource::Image(i.clone())),
        _ => None,
    };
    if let Some(source) = source {
        let input = a.camera.input(source, a.repeat)?;
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = stop.clone();
        let _ = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed));
        let mut last = std::time::Instant::now();
        let mut summary = String::new();
        let sent = crate::live::stream_camera(&input, &to, &stop, |s| {
            summary = crate::live::camera_summary(s);
            if last.elapsed().as_secs_f64() >= 1.0 {
                last = std::time::Instant::now();
                eprintln!("{summary}");
            }
        })?;
        eprintln!("sent {sent} frames of {} to {} ({summary})", input.source.url(), to.url());
        return Ok(());
    }
    let path = a.file.as_ref().expect("clap requires a file without a camera");
    let file = JointFile::read(path)?;
    let sent = crate::live::stream(&file, &to, a.speed, a.repeat)?;
    eprintln!("sent {sent} frames of {} to {}", path.display(), to.url());
    Ok(())
}

/// Writes the views of the sessions in `dir` that were killed before they could; a session
/// that cannot be finished is an error (`--finish`) or a warning (before a new recording).
/// Returns how many were finished.
fn finish_unfinished(dir: &std::path::Path, fail: bool) -> Result<usize> {
    let mut finished = 0;
    for s in SessionFiles::unfinished(dir) {
        match crate::live::record::finish(&s) {
            Ok(done) => {
                finished += 1;
                let torn = if done.torn_line { " (a torn last line was left out)" } else { "" };
                eprintln!("finished {}: {} frames, {} steps{torn}", s.id, done.frames, done.steps);
            }
            Err(e) if fail => return Err(e.into()),
            Err(e) => eprintln!("warning: {e}"),
        }
    }
    Ok(finished)
}

fn finish_all(dir: &std::path::Path) -> Result<()> {
    if finish_unfinished(dir, true)? == 0 {
        eprintln!("{}: no unfinished session", dir.display());
    }
    Ok(())
}

pub fn live(a: LiveArgs) -> Result<()> {
    if let Some(dir) = &a.finish {
        return finish_all(dir);
    }
    for (name, v) in [("--hold-after", a.hold_after), ("--rest-after", a.rest_after)] {
        if !(v.is_finite() && v > 0.0) {
            bail!("{name} {v}: must be a positive number of seconds");
        }
    }
    if !(a.speed_fraction.is_finite() && a.speed_fraction > 0.0 && a.speed_fraction <= 1.0) {
        bail!("--speed-fraction {}: must be above 0 and at most 1", a.speed_fraction);
    }
    let from = match Endpoint::parse(a.from.as_deref().unwrap_or_default())? {
        Endpoint::Camera(c) => {
            let input = a.camera.input(c.source, c.repeat)?;
            crate::live::camera::check(&input.source.url())?;
            Endpoint::Camera(input)
        }
        ep => ep,
    };
    let to = match &a.to {
        Some(url) => RobotTarget::parse(url, a.credentials.as_deref())?,
        None => RobotTarget::None,
    };
    if let RobotTarget::Naoqi(link) = &to {
        crate::live::naoqi::check(&link.url)?;
    }
    let device = burn::tensor::Device::flex();
    let path = a.checkpoint.clone().unwrap_or_else(crate::model::checkpoint::bundled_path);
    let model = crate::inspect::LoadedModel::load(&path, &device)?;
    let record = match &a.record {
        Some(dir) => {
            std::fs::create_dir_all(dir).map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", dir.display()))?;
            // A session killed earlier is finished first, so nothing of it is lost.
            finish_unfinished(dir, false)?;
            Some(SessionFiles::next_free(dir, 900, a.scenario))
        }
        None => None,
    };
    let link_log = record.as_ref().map(SessionFiles::link_log).or(a.log.clone());
    let opts = LiveOptions {
        from,
        to,
        session: LiveConfig {
            user_slot: a.user_slot,
            reach: a.reach,
            speed_fraction: a.speed_fraction,
            hold_s: a.hold_after,
            rest_after_s: a.rest_after.max(a.hold_after),
            seed: a.seed,
        },
        record,
        link_log,
        exit_on_disconnect: a.exit_on_disconnect,
        max_seconds: a.seconds,
        arms_protection: a.arms_protection == "on",
        motion: a.motion,
    };
    let ck = &model.checkpoint;
    let live = LiveLoop::new(ck.header.model, crate::model::host::HostGenerator::new(&ck.generator), opts.session);
    let handle = LiveHandle::default();
    let stop = handle.stop.clone();
    // Ctrl-C (and SIGTERM) end the loop cleanly: back to rest, the recording finished.
    let _ = ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed));
    let quiet = a.quiet;
    let mut announced = false;
    let finished = crate::live::run(live, &opts, &handle, |s| {
        if !announced {
            announced = true;
            eprintln!("listening on {}", s.listening);
            return;
        }
        if !quiet {
            eprintln!("{}", crate::live::status_line(s));
        }
    })?;
    let s = handle.snapshot();
    eprintln!("stopped: {}", crate::live::status_line(&s));
    if let Some(f) = finished {
        eprintln!(
            "recorded {} in {}: {} frames, {} steps, {} episode(s) (open it with `behave view --data {}`)",
            f.files.id,
            f.files.dir.display(),
            f.frames,
            f.steps,
            f.episodes,
            f.files.dir.display()
        );
    }
    Ok(())
}

/// `behave bench --live`: packet in → angles out, without and with reach.
pub fn bench(steps: usize, json: bool) -> Result<()> {
    let device = burn::tensor::Device::flex();
    let model = crate::inspect::LoadedModel::load(&crate::model::checkpoint::bundled_path(), &device)?;
    let data = crate::data::Dataset::embedded()?;
    let Some(i) = data.samples.iter().position(|s| s.id.scenario == ScenarioId(5)) else { bail!("the embedded set has no handshake") };
    let Some(raw) = data.raw_sample(i) else { bail!("the embedded set has no sample {i}") };
    let raw = raw?;
    let ck = &model.checkpoint;
    let mut reports = Vec::new();
    for reach in [false, true] {
        let host = crate::model::host::HostGenerator::new(&ck.generator);
        reports.push(crate::live::bench::latency(ck.header.model, host, &raw.c001, reach, steps)?);
    }
    let mut out = std::io::stdout().lock();
    if json {
        serde_json::to_writer(&mut out, &reports)?;
        writeln!(out)?;
    } else {
        for r in &reports {
            writeln!(
                out,
                "live loop{}: packet in -> angles out p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms over {} steps (loopback TCP, 30 Hz in; the loop's own work p50 {:.2} ms), {}",
                if r.reach { " with reach" } else { "" },
                r.p50_ms,
                r.p99_ms,
                r.max_ms,
                r.steps,
                r.step_p50_ms,
                raw.id
            )?;
        }
    }
    Ok(())
}

/// `behave bench --live --camera-video FILE`: frame captured → angles out through the camera
/// bridge and the loop, on this machine's CPU.
pub fn bench_camera(video: &std::path::Path, json: bool) -> Result<()> {
    let device = burn::tensor::Device::flex();
    let model = crate::inspect::LoadedModel::load(&crate::model::checkpoint::bundled_path(), &device)?;
    let ck = &model.checkpoint;
    let source = crate::live::camera::CameraSource::of_file(video.to_path_buf());
    let mut input = crate::live::camera::CameraInput::new(source);
    // A photograph: ten seconds of it (its jitter is all there is to see).
    if matches!(input.source, crate::live::camera::CameraSource::Image(_)) {
        input.repeat = 300;
    }
    let host = crate::model::host::HostGenerator::new(&ck.generator);
    let r = crate::live::bench::camera_latency(ck.header.model, host, &input)?;
    let mut out = std::io::stdout().lock();
    if json {
        serde_json::to_writer(&mut out, &r)?;
        writeln!(out)?;
    } else {
        writeln!(
            out,
            "camera: frame captured -> angles out p50 {:.1} ms, p99 {:.1} ms over {} steps; captured -> landmarks read p50 {:.1} ms, p99 {:.1} ms; {:.1} frames/s of {} ({} frames, {} without a person); joints' frame-to-frame motion {:.1} mm as given, {:.1} mm filtered",
            r.p50_ms,
            r.p99_ms,
            r.steps,
            r.landmarks_p50_ms,
            r.landmarks_p99_ms,
            r.frame_hz,
            video.display(),
            r.frames,
            r.no_person,
            r.raw_motion_mm,
            r.filtered_motion_mm
        )?;
    }
    Ok(())
}
