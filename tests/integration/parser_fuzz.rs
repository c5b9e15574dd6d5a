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

/// A file cut short anywhere (a copy or a download that stopped) says so, with the frame and
/// the byte where it ends — not what the parser expected next, which reads like another fault.
#[test]
fn every_truncation_of_a_valid_file_says_where_it_is_cut() {
    let base = valid_text(3);
    let mut rng = Rng::new(20);
    let random = (0..20).map(|_| 1 + rng.below(base.len() - 3));
    for cut in (1..base.len() - 2).step_by(37).chain(random) {
        let err = JointFile::parse(&base[..cut]).expect_err("a cut file is an error");
        assert_eq!(err.cut_short_at, Some(cut), "cut at {cut}: {err}");
        let text = err.to_string();
        assert!(text.contains(&format!("(byte {cut}): the file is cut short")), "cut at {cut}: {text}");
        assert!(text.contains("frame ") || text.contains("before the first frame"), "cut at {cut}: {text}");
    }
    // Damage that is not a cut keeps naming the place and the field.
    let broken = String::from_utf8(base.clone()).unwrap().replacen("\"y\":", "\"y\":\"up\",\"w\":", 1);
    let err = JointFile::parse(broken.as_bytes()).unwrap_err();
    assert_eq!(err.cut_short_at, None, "{err}");
    let text = err.to_string();
    assert!(text.starts_with("frame 0, body ") && text.contains("joint 0 (SpineBase), field `y`: invalid type"), "{text}");
}
