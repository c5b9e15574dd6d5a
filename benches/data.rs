//! Data benchmarks (`cargo bench --bench data`): `.joint` parsing throughput, and generation of
//! the embedded synthetic set. Figures go to docs/PERFORMANCE.md; compare the parser with
//! `python3 benches/json_load.py DIR` on the same files (the folder is printed).

use std::time::Instant;

use behave::data::Dataset;
use behave::data::format::JointFile;
use behave::data::scenario::PAPER_SCENARIOS;
use behave::data::synthetic::{self, SynthConfig};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn parse_bench(name: &str, files: &[Vec<u8>], dir: &std::path::Path) {
    let bytes: usize = files.iter().map(Vec::len).sum();
    let mut runs = Vec::new();
    for _ in 0..7 {
        let t = Instant::now();
        let mut frames = 0usize;
        for f in files {
            frames += JointFile::parse(f).expect("valid").frames.len();
        }
        std::hint::black_box(frames);
        runs.push(t.elapsed().as_secs_f64());
    }
    let s = median(runs);
    println!(
        "{{\"bench\":\"{name}\",\"files\":{},\"mb\":{:.1},\"median_s\":{:.4},\"mb_per_s\":{:.1},\"dir\":{:?}}}",
        files.len(),
        bytes as f64 / 1e6,
        s,
        bytes as f64 / 1e6 / s,
        dir.display().to_string()
    );
}

fn main() {
    // The files: 5 samples per scenario, 3 views each, kept for the Python comparison.
    let dir = std::env::temp_dir().join("behave-bench-joint");
    let config = SynthConfig::new(1, 5, PAPER_SCENARIOS.to_vec());
    std::fs::create_dir_all(&dir).expect("temp dir");
    synthetic::for_each_sample(&config, |s| -> Result<(), Box<dyn std::error::Error>> { Ok(synthetic::write_sample(&s, &dir)?) })
        .expect("write bench files");
    let mut files: Vec<Vec<u8>> = Vec::new();
    for entry in std::fs::read_dir(&dir).expect("read dir") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "joint") {
            files.push(std::fs::read(&path).expect("read"));
        }
    }
    parse_bench("parse_joint", &files, &dir);
    // The same content with a space after every `:` and `,` (as a pretty-printing writer would
    // leave it): the parser's general path, not its fast path for compact files.
    let spaced_dir = std::env::temp_dir().join("behave-bench-joint-spaced");
    std::fs::create_dir_all(&spaced_dir).expect("temp dir");
    let spaced: Vec<Vec<u8>> =
        files.iter().map(|f| f.iter().flat_map(|&b| if b == b':' || b == b',' { vec![b, b' '] } else { vec![b] }).collect()).collect();
    for (i, f) in spaced.iter().enumerate() {
        std::fs::write(spaced_dir.join(format!("{i:03}.joint")), f).expect("write spaced");
    }
    parse_bench("parse_joint_spaced", &spaced, &spaced_dir);

    let mut runs = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        let ds = Dataset::embedded().expect("embedded");
        std::hint::black_box(ds.samples.len());
        runs.push(t.elapsed().as_secs_f64());
    }
    println!("{{\"bench\":\"embedded_synthetic_140\",\"median_s\":{:.3}}}", median(runs));
}
