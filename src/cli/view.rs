//! `behave view` (the workbench window) and `behave render` (the viewport to PNG, headless).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::data::synthetic::NamedSet;
use crate::data::{Dataset, SampleId};
use crate::generate::{self, Behaviour};
use crate::inspect::{self, Shown};
use crate::render::scene::{BodyStyle, Layout, ViewOptions};
use crate::render::{Antialiasing, OrbitCamera, Renderer};

/// Options of `behave view`.
#[derive(clap::Args, Debug)]
pub struct ViewArgs {
    /// An AIR-Act2Act folder or a named set (default: `embedded:benchmark`, the held-out benchmark
    /// `behave eval` scores, so the first figures seen are honest ones; `embedded`: the training set).
    pub data: Option<PathBuf>,
    /// A checkpoint (default: the bundled one).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Checkpoint B, drawn and scored beside the first (the A/B view: both behaviours, both
    /// rows' figures and their difference, annotated failures fixed / still / newly failing).
    #[arg(long, value_name = "B")]
    pub compare: Option<PathBuf>,
    /// Select this sample at start (e.g. P001A005S001).
    #[arg(long)]
    pub sample: Option<String>,
    /// And go to this frame (10 Hz; default: the generated key pose).
    #[arg(long)]
    pub frame: Option<usize>,
    /// Save a screenshot of the window to this PNG once everything is loaded and drawn, then exit.
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    /// Start the live handshake toward a preset: left, right, high, low or middle.
    #[arg(long, value_parser = ["left", "right", "high", "low", "middle"])]
    pub handshake: Option<String>,
    /// Benchmark: once loaded, play the sample for N frames, print the frame times, exit.
    #[arg(long, value_name = "N")]
    pub measure: Option<usize>,
    /// With --measure: while a training run (quick preset, wgpu) goes on in the background.
    #[arg(long, requires = "measure")]
    pub while_training: bool,
}

pub fn view(a: ViewArgs) -> Result<()> {
    let data = a.data.unwrap_or_else(|| PathBuf::from(NamedSet::Benchmark.name()));
    if crate::data::dataset::named(&data).is_none() && !data.is_dir() {
        bail!("{}: not a folder (nor `embedded`, `embedded:paper` or `embedded:benchmark`)", data.display());
    }
    crate::app::run(crate::app::Startup {
        data: Some(data),
        checkpoint: a.checkpoint,
        checkpoint_b: a.compare,
        sample: a.sample,
        frame: a.frame,
        screenshot: a.screenshot,
        measure_frames: a.measure.map(|n| n.max(10)),
        handshake: a.handshake,
        measure_while_training: a.while_training,
        ..Default::default()
    })
}

/// Options of `behave render`.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// An AIR-Act2Act folder (default: the embedded synthetic set).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// A checkpoint (default: the bundled one).
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Draw only the user and the ground truth (no generation).
    #[arg(long, conflicts_with = "checkpoint")]
    pub no_model: bool,
    /// Draw the generated behaviour with reach (its hand retargeted to the user's).
    #[arg(long, conflicts_with = "no_model")]
    pub reach: bool,
    /// The sample, e.g. P001A005S001.
    #[arg(long)]
    pub sample: String,
    /// Frame at 10 Hz (default: the generated key pose, or the ground truth's without a model).
    #[arg(long)]
    pub frame: Option<usize>,
    /// Poses every 0.5 s side by side (the paper's Fig. 5) instead of one frame.
    #[arg(long)]
    pub filmstrip: bool,
    /// Image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    pub size: [u32; 2],
    #[arg(long, value_enum, default_value_t = Layout::Overlay)]
    pub layout: Layout,
    #[arg(long, value_enum, default_value_t = BodyStyle::Pepper)]
    pub style: BodyStyle,
    /// Anti-aliasing: 4× multisampling, the FXAA post-process pass, or none.
    #[arg(long, value_enum, default_value_t = Antialiasing::Msaa4)]
    pub antialiasing: Antialiasing,
    /// The PNG to write.
    #[arg(long)]
    pub out: PathBuf,
}

fn parse_size(s: &str) -> Result<[u32; 2]> {
    let (w, h) = s.split_once(['x', 'X', '×']).ok_or_else(|| anyhow::anyhow!("{s}: expected WIDTHxHEIGHT, e.g. 1280x720"))?;
    let n = |v: &str| v.trim().parse::<u32>().ok().filter(|n| (16..=8192).contains(n));
    match (n(w), n(h)) {
        (Some(w), Some(h)) => Ok([w, h]),
        _ => anyhow::bail!("{s}: width and height must be whole numbers from 16 to 8192"),
    }
}

/// A sample's figures for rendering: ground truth, generated (when a model is given), user.
pub struct Prepared {
    pub name: String,
    pub user: Vec<Option<crate::data::placement::UserSkeleton>>,
    pub ground_truth: Behaviour,
    pub generated: Option<Behaviour>,
    pub key_gt: Option<usize>,
    pub key_gen: Option<usize>,
}

impl Prepared {
    /// The generated behaviour with reach (its hand retargeted to the user's, step by step).
    pub fn with_reach(mut self) -> Prepared {
        if let Some(g) = &self.generated {
            let (b, _) = generate::reach::apply(g, &generate::reach::user_hands(&self.user));
            self.key_gen = crate::metrics::key_pose(&b.positions).ok();
            self.generated = Some(b);
        }
        self
    }

    pub fn shown(&self) -> Shown<'_> {
        Shown {
            user: &self.user,
            ground_truth: &self.ground_truth,
            generated: self.generated.as_ref(),
            draws: &[],
            solid: 0,
            key_gt: self.key_gt,
            key_gen: self.key_gen,
            checkpoint_b: None,
        }
    }
}

/// Loads the dataset, finds the sample, generates its behaviour with the checkpoint.
pub fn prepare(data: Option<&Path>, checkpoint: Option<&Path>, no_model: bool, sample: &str) -> Result<Prepared> {
    let id: SampleId = sample.parse().map_err(|e| anyhow::anyhow!("--sample {sample}: {e}"))?;
    let dataset = Dataset::open(data)?;
    let index = dataset.find(id).with_context(|| format!("{}: no sample {id}", dataset.describe()))?;
    let features = &dataset.samples[index].features;
    let ground_truth = Behaviour::ground_truth(features);
    let generated = if no_model {
        None
    } else {
        let device = burn::tensor::Device::flex();
        let path = checkpoint.map(Path::to_path_buf).unwrap_or_else(crate::model::checkpoint::bundled_path);
        let model = inspect::LoadedModel::load(&path, &device)?;
        let ck = &model.checkpoint;
        generate::generate(&ck.generator, &ck.header.model, &[features], generate::Draw::default(), &device, |_, _| {}).pop()
    };
    let key_gt = crate::metrics::key_pose(&ground_truth.positions).ok();
    let key_gen = generated.as_ref().and_then(|g| crate::metrics::key_pose(&g.positions).ok());
    let user = crate::data::placement::user_frames(&dataset, index, ground_truth.len())?;
    Ok(Prepared { name: id.to_string(), user, ground_truth, generated, key_gt, key_gen })
}

/// The camera `behave render` uses: the workbench's default, or the whole strip from the front.
pub fn camera_for(scene: &crate::render::Scene, filmstrip: bool, size: [u32; 2]) -> OrbitCamera {
    match (filmstrip, scene.bounds()) {
        (true, Some((lo, hi))) => OrbitCamera::filmstrip(lo, hi, size[0] as f32 / size[1] as f32),
        _ => OrbitCamera::default(),
    }
}

pub fn render(a: RenderArgs) -> Result<()> {
    let mut p = prepare(a.data.as_deref(), a.checkpoint.as_deref(), a.no_model, &a.sample)?;
    if a.reach {
        p = p.with_reach();
    }
    let frames = p.ground_truth.len();
    let frame = a.frame.or(p.key_gen).or(p.key_gt).unwrap_or(0);
    if frame >= frames {
        bail!("--frame {frame}: {} has {frames} frames (0..{})", p.name, frames.saturating_sub(1));
    }
    let opts = ViewOptions { layout: a.layout, style: a.style, ..ViewOptions::default() };
    let scene = p.shown().scene(frame, &opts, a.filmstrip);
    let camera = camera_for(&scene, a.filmstrip, a.size);
    let mut r = Renderer::headless_with(a.antialiasing)?;
    r.render(&scene, &camera, a.size);
    let (rgba, size) = r.read_rgba()?;
    crate::render::write_png(&a.out, &rgba, size)?;
    eprintln!("{}: {} frame {frame} ({:.1} s), {}×{}", a.out.display(), p.name, frame as f64 / 10.0, size[0], size[1]);
    Ok(())
}

/// `behave bench --render`: median time of one offscreen frame of the viewport (all three
/// figures, Pepper bodies, floor) at `size`, waiting for the GPU each frame; the time cycles
/// through the sample so every frame differs.
pub fn bench_render(frames: usize, size: [u32; 2], json: bool) -> Result<()> {
    for aa in Antialiasing::ALL {
        bench_render_with(frames, size, aa, json)?;
    }
    Ok(())
}

fn bench_render_with(frames: usize, size: [u32; 2], aa: Antialiasing, json: bool) -> Result<()> {
    let p = prepare(None, None, false, "P003A005S001")?;
    let mut r = Renderer::headless_with(aa)?;
    let opts = ViewOptions::default();
    let camera = OrbitCamera::default();
    let shown = p.shown();
    let mut times = Vec::with_capacity(frames);
    let mut primitives = 0;
    for k in 0..frames + 3 {
        let scene = shown.scene(k % shown.frames(), &opts, false);
        primitives = scene.len();
        let t = std::time::Instant::now();
        r.render(&scene, &camera, size);
        r.wait();
        // The first frames build pipelines and targets.
        if k >= 3 {
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let p90 = times[(times.len() * 9 / 10).min(times.len() - 1)];
    let adapter = r.adapter.clone().unwrap_or_default();
    if json {
        println!(
            "{}",
            serde_json::json!({"render": adapter, "size": size, "antialiasing": aa, "frames": times.len(), "primitives": primitives, "median_ms": median, "p90_ms": p90})
        );
    } else {
        println!(
            "viewport {}×{}, anti-aliasing {} on {adapter}: median {median:.2} ms, p90 {p90:.2} ms over {} frames ({primitives} primitives)",
            size[0],
            size[1],
            aa.label(),
            times.len()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_bad_ones_say_why() {
        assert_eq!(parse_size("1280x720").unwrap(), [1280, 720]);
        assert_eq!(parse_size("64X48").unwrap(), [64, 48]);
        assert!(parse_size("1280").unwrap_err().to_string().contains("WIDTHxHEIGHT"));
        assert!(parse_size("0x10").unwrap_err().to_string().contains("16 to 8192"));
    }
}
