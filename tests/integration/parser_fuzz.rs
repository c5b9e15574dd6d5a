//! The parser survives anything: random bytes and mutated valid files either parse or give an
//! error with a message — never a panic — and whatever parses is finite and well-formed.

use behave::data::format::{JOINTS, JointFile, SLOTS};
use behave::data::synthetic;
use behave::data::{SampleId, ScenarioId};
use behave::rng::Rng;

fn valid_text(frames: usize) -> Vec<u8> {
    let id = SampleId { performer: 4, scenario: ScenarioId(6), setup: 1 };
    let mut s = synthetic::generate(3, id).unwrap();
    s.c003.as_mut().unwrap().frames.truncate(frames);
    let mut out = Vec::new();
    s.c003.unwrap().write_to(&mut out).unwrap();
    out
}

fn check(bytes: &[u8]) {
    match JointFile::parse(bytes) {
        Ok(file) => {
            for f in &file.frames {
                assert_eq!(f.bodies.len(), SLOTS);
                for b in f.bodies.iter().flatten() {
                    assert_eq!(b.joints.len(), JOINTS);
                    assert!(b.joints.iter().all(|j| j.x.is_finite() && j.y.is_finite() && j.z.is_finite()));
                }
            }
        }
        Err(e) => assert!(!e.message.is_empty()),
    }
}

const TOKENS: [&[u8]; 14] =
    [b"null", b"[", b"]", b"{", b"}", b",", b":", b"\"x\"", b"1e999", b"NaN", b"-0", b"\"joints\"", b"true", b"\"\\u0000\""];

#[test]
fn random_bytes_never_panic() {
    let mut rng = Rng::new(1);
    for _ in 0..3000 {
        let len = rng.below(200);
        let bytes: Vec<u8> = (0..len).map(|_| rng.below(256) as u8).collect();
        check(&bytes);
        // Random sequences of JSON tokens reach deeper into the grammar.
        let tokens: Vec<u8> = (0..rng.below(60)).flat_map(|_| TOKENS[rng.below(TOKENS.len())].to_vec()).collect();
        check(&tokens);
    }
}

#[test]
fn mutated_valid_files_never_panic() {
    let base = valid_text(3);
    assert!(JointFile::parse(&base).is_ok());
    let mut rng = Rng::new(2);
    for _ in 0..4000 {
        let mut b = base.clone();
        for _ in 0..1 + rng.below(4) {
            let at = rng.below(b.len());
            match rng.below(5) {
                0 => b[at] = rng.below(256) as u8,
                1 => {
                    b.remove(at);
                }
                2 => {
                    let t = TOKENS[rng.below(TOKENS.len())];
                    b.splice(at..at, t.iter().copied());
                }
                3 => b.truncate(at),
                _ => {
                    // Duplicate a chunk (adds slots, joints or fields).
                    let end = (at + rng.below(400)).min(b.len());
                    let chunk = b[at..end].to_vec();
                    b.splice(at..at, chunk);
                }
            }
            if b.is_empty() {
                break;
            }
        }
        check(&b);
    }
}

#[test]
fn every_truncation_of_a_valid_file_is_an_error() {
    let base = valid_text(2);
    for cut in (0..base.len() - 2).step_by(37) {
        assert!(JointFile::parse(&base[..cut]).is_err(), "cut at {cut}");
    }
}
