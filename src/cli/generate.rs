//! `behave generate`: one interaction's behaviour in closed loop, as JSON or CSV.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};

use crate::data::SampleId;
use crate::data::extraction;
use crate::data::format::JointFile;
use crate::data::scenario::ScenarioId;
use crate::data::{Dataset, RESPONDER_SLOT, USER_SLOT};
use crate::generate::Behaviour;
use crate::model::Backend;

use super::common::{checkpoint_info, load_checkpoint, output_kind, prefer_cpu_default, write_file};

/// What `behave generate` is asked for.
pub(super) struct GenerateArgs {
    pub(super) checkpoint: Option<PathBuf>,
    pub(super) sample: Option<SampleId>,
    pub(super) data: Option<PathBuf>,
    pub(super) user: Option<PathBuf>,
    pub(super) out: PathBuf,
    pub(super) backend: Backend,
    /// Draws 0..samples under `seed` of a generator that samples.
    pub(super) seed: u64,
    pub(super) samples: usize,
}

pub(super) fn generate(a: GenerateArgs) -> Result<()> {
    let GenerateArgs { checkpoint, sample, data, user, out, backend, seed, samples } = a;
    let out = out.as_path();
    let kind = output_kind(out)?;
    prefer_cpu_default(backend);
    let device = backend.device().map_err(|e| anyhow::anyhow!(e))?;
    let (ck_path, ck) = load_checkpoint(checkpoint.as_deref(), &device)?;
    let model = ck.header.model;
    // The interaction: a dataset sample (with its ground truth) or a user file alone.
    let (features, source, with_truth) = if let Some(user) = &user {
        let file = JointFile::read(user)?;
        let name = user.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let id = crate::data::Camera::parse_file_name(&name).map(|(_, id)| id).unwrap_or(SampleId {
            performer: 0,
            scenario: ScenarioId(0),
            setup: 0,
        });
        let start = responder_start(user).unwrap_or(crate::robot::PepperAngles::REST);
        let f = extraction::Features::user_only(&file, &user.display().to_string(), USER_SLOT, id, start)?;
        (f, serde_json::json!({ "user": user.display().to_string() }), false)
    } else {
        let Some(name) = sample else { bail!("give --sample NAME or --user FILE") };
        let dataset = Dataset::open(data.as_deref())?;
        let Some(i) = dataset.find(name) else {
            bail!("{}: no sample {name} (see `behave data stats --json` for the names)", dataset.describe());
        };
        (dataset.samples[i].features.clone(), serde_json::json!({ "dataset": dataset.describe(), "sample": name.to_string() }), true)
    };
    if samples > 1 && !model.samples() {
        bail!(
            "{}: a deterministic checkpoint has one behaviour per input (--samples {samples} would repeat it); train one that samples with `behave train --noise-dim`",
            ck_path.display()
        );
    }
    let started = std::time::Instant::now();
    let draws: Vec<Behaviour> = (0..samples.max(1) as u64)
        .map(|index| {
            let draw = crate::generate::Draw { seed, index };
            crate::generate::generate(&ck.generator, &model, &[&features], draw, &device, |_, _| {}).remove(0)
        })
        .collect();
    let generated = &draws[0];
    let seconds = started.elapsed().as_secs_f64() / draws.len() as f64;
    let truth = with_truth.then(|| Behaviour::ground_truth(&features));
    let score = |b: &Behaviour| truth.as_ref().and_then(|t| crate::metrics::score(&t.trajectory(), &b.trajectory()).ok());
    let scores = score(generated);
    match kind {
        // Several draws: one block of rows per draw, a leading `draw` column.
        "csv" if draws.len() > 1 => write_file(out, |w| {
            for (k, b) in draws.iter().enumerate() {
                let mut text = Vec::new();
                b.write_csv(&mut text)?;
                let text = String::from_utf8(text).map_err(std::io::Error::other)?;
                for (i, line) in text.lines().enumerate() {
                    match i {
                        0 if k == 0 => writeln!(w, "draw,{line}")?,
                        0 => {}
                        _ => writeln!(w, "{k},{line}")?,
                    }
                }
            }
            Ok(())
        })?,
        "csv" => write_file(out, |w| generated.write_csv(w))?,
        _ => {
            let mut doc = serde_json::json!({
                "checkpoint": checkpoint_info(&ck_path, &ck),
                "source": source,
                "layout": crate::generate::layout_json(),
                "frames": generated.frames_json(),
                "ground_truth": truth.as_ref().map(Behaviour::frames_json),
                "scores": scores,
            });
            if model.samples() {
                // Every draw (the first is `frames`), and their spread.
                let positions: Vec<&[crate::robot::kinematics::UpperBody]> = draws.iter().map(|b| b.positions.as_slice()).collect();
                doc["seed"] = seed.into();
                doc["samples"] = draws.len().into();
                doc["spread"] = crate::metrics::spread(&positions).into();
                doc["energy_score"] = truth.as_ref().map(|t| crate::metrics::energy_score(&t.positions, &positions)).into();
                doc["draws"] = draws
                    .iter()
                    .enumerate()
                    .map(|(k, b)| serde_json::json!({ "draw": k, "frames": b.frames_json(), "scores": score(b) }))
                    .collect();
            }
            write_file(out, |w| {
                serde_json::to_writer(&mut *w, &doc).map_err(std::io::Error::other)?;
                writeln!(w)
            })?;
        }
    }
    let realtime = generated.len() as f64 / crate::data::extraction::MODEL_HZ as f64 / seconds.max(1e-9);
    eprintln!(
        "{}{} steps ({:.1} s of interaction) generated in {:.3} s ({:.0}x real time){}; wrote {}",
        if draws.len() > 1 { format!("{} draws of ", draws.len()) } else { String::new() },
        generated.len(),
        Behaviour::seconds(generated.len()),
        seconds,
        realtime,
        scores.map(|s| format!("; S1 {:.3} S2 {:.3} S3 {:.3}", s.s1, s.s2, s.s3)).unwrap_or_default(),
        out.display()
    );
    Ok(())
}

/// The responder's first pose from the C002 file beside a C001 file, if there is one.
pub(super) fn responder_start(user: &Path) -> Option<crate::robot::PepperAngles> {
    let name = user.file_name()?.to_str()?;
    let (cam, id) = crate::data::Camera::parse_file_name(name)?;
    if cam != crate::data::Camera::C001 {
        return None;
    }
    let c002 = user.with_file_name(crate::data::Camera::C002.file_name(id));
    let file = JointFile::read(&c002).ok()?;
    extraction::robot_angles(&file, RESPONDER_SLOT)?.into_iter().flatten().next()
}
