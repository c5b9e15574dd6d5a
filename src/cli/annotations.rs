//! `behave annotations list|export`: the failure-case annotations of a dataset, for scripts and
//! papers.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};

use crate::annotate::{self, Store};

#[derive(clap::Subcommand, Debug)]
pub enum AnnotationsCommand {
    /// Print the annotations, one line each (or JSON).
    List {
        /// The dataset folder (default: the embedded set, whose annotations live in the user's data folder).
        data: Option<PathBuf>,
        /// Only this tag.
        #[arg(long)]
        tag: Option<String>,
        /// Only samples whose name contains this.
        #[arg(long)]
        sample: Option<String>,
        #[arg(long)]
        json: bool,
    },
    /// Write the annotations as CSV and/or JSON files.
    Export {
        data: Option<PathBuf>,
        #[arg(long)]
        csv: Option<PathBuf>,
        #[arg(long)]
        json: Option<PathBuf>,
    },
}

pub fn run(c: AnnotationsCommand) -> Result<()> {
    match c {
        AnnotationsCommand::List { data, tag, sample, json } => {
            let store = Store::open(&annotate::path_for(data.as_deref()))?;
            let picked: Vec<&annotate::Annotation> = store
                .all()
                .iter()
                .filter(|a| tag.as_ref().is_none_or(|t| &a.tag == t))
                .filter(|a| sample.as_ref().is_none_or(|s| a.sample.contains(s.as_str())))
                .collect();
            let mut out = std::io::stdout().lock();
            if json {
                serde_json::to_writer_pretty(&mut out, &picked)?;
                writeln!(out)?;
            } else {
                writeln!(out, "{}: {} annotation(s)", store.path().display(), picked.len())?;
                for a in picked {
                    writeln!(
                        out,
                        "{}  {}  {:.1}-{:.1} s  [{}]  {}{}",
                        a.modified,
                        a.sample,
                        a.start_frame as f64 / 10.0,
                        a.end_frame as f64 / 10.0,
                        a.tag,
                        a.note,
                        a.checkpoint.as_ref().map(|c| format!("  ({c})")).unwrap_or_default()
                    )?;
                }
            }
            Ok(())
        }
        AnnotationsCommand::Export { data, csv, json } => {
            let store = Store::open(&annotate::path_for(data.as_deref()))?;
            if csv.is_none() && json.is_none() {
                anyhow::bail!("give --csv FILE and/or --json FILE");
            }
            if let Some(p) = &csv {
                crate::fsutil::write_atomically(p, |w| annotate::write_csv(w, store.all()))
                    .with_context(|| format!("{}: cannot write", p.display()))?;
                eprintln!("wrote {} ({} annotations)", p.display(), store.all().len());
            }
            if let Some(p) = &json {
                crate::fsutil::write_atomically(p, |w| {
                    serde_json::to_writer_pretty(&mut *w, store.all()).map_err(std::io::Error::other)?;
                    writeln!(w)
                })
                .with_context(|| format!("{}: cannot write", p.display()))?;
                eprintln!("wrote {}", p.display());
            }
            Ok(())
        }
    }
}
