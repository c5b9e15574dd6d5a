//! One interaction's identity ([`SampleId`]), its three camera views ([`Camera`]) and the
//! recording itself ([`Sample`]): what every other part of `data` passes around.

use std::fmt;

use super::format::JointFile;
use super::scenario::ScenarioId;

/// One interaction's identity: performer (pair) P, scenario A, setup/repetition S. Samples sort
/// by scenario first, then performer and setup.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SampleId {
    pub performer: u16,
    pub scenario: ScenarioId,
    pub setup: u16,
}

impl Ord for SampleId {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (self.scenario, self.performer, self.setup).cmp(&(other.scenario, other.performer, other.setup))
    }
}

impl SampleId {
    /// The sample's name as one number (performer, scenario, setup), e.g. to name the latent
    /// draw of its episode.
    pub fn episode_key(self) -> u64 {
        (u64::from(self.performer) << 32) | (u64::from(self.scenario.0) << 16) | u64::from(self.setup)
    }
}

impl PartialOrd for SampleId {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl fmt::Display for SampleId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "P{:03}{}S{:03}", self.performer, self.scenario, self.setup)
    }
}

/// Text that is not a sample name.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("`{0}` is not a sample name (expected e.g. P001A005S001)")]
pub struct NotASampleId(pub String);

impl std::str::FromStr for SampleId {
    type Err = NotASampleId;
    /// Parses `PpppAaaaSsss` (three digits each, as AIR-Act2Act names its samples).
    fn from_str(s: &str) -> Result<SampleId, NotASampleId> {
        parse_sample_id(s).ok_or_else(|| NotASampleId(s.to_string()))
    }
}

fn digits(s: &str, prefix: char, len: usize) -> Option<(u16, &str)> {
    let rest = s.strip_prefix(prefix)?;
    let num = rest.get(..len)?;
    if !num.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((num.parse().ok()?, &rest[len..]))
}

fn parse_sample_id(s: &str) -> Option<SampleId> {
    let (performer, rest) = digits(s, 'P', 3)?;
    let (scenario, rest) = digits(rest, 'A', 3)?;
    let (setup, rest) = digits(rest, 'S', 3)?;
    rest.is_empty().then_some(SampleId { performer, scenario: ScenarioId(scenario), setup })
}

/// The three Kinect views of a sample (SPEC §1.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Camera {
    /// Beside the responder, filming the initiator (the user): user = body slot 1.
    C001 = 1,
    /// Beside the initiator, filming the responder (the future robot): responder = body slot 0.
    C002 = 2,
    /// A third view with both: slot 0 responder, slot 1 initiator.
    C003 = 3,
}

/// The user's body slot in C001.
pub const USER_SLOT: usize = 1;
/// The responder's body slot in C002.
pub const RESPONDER_SLOT: usize = 0;

impl Camera {
    pub const ALL: [Camera; 3] = [Camera::C001, Camera::C002, Camera::C003];

    /// `CcccPpppAaaaSsss.joint`.
    pub fn file_name(self, id: SampleId) -> String {
        format!("C{:03}{id}.joint", self as u16)
    }

    /// The camera and sample of a `.joint` file name, or `None` for any other name.
    pub fn parse_file_name(name: &str) -> Option<(Camera, SampleId)> {
        let stem = name.strip_suffix(".joint")?;
        let (cam, rest) = digits(stem, 'C', 3)?;
        let camera = match cam {
            1 => Camera::C001,
            2 => Camera::C002,
            3 => Camera::C003,
            _ => return None,
        };
        Some((camera, parse_sample_id(rest)?))
    }
}

impl fmt::Display for Camera {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "C{:03}", *self as u16)
    }
}

/// One interaction as recorded: the three views' raw frames, and where they came from (a path,
/// or a name such as `embedded:C001P001A005S001.joint` for generated data).
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    pub id: SampleId,
    pub c001: JointFile,
    pub c002: JointFile,
    pub c003: Option<JointFile>,
    pub sources: [String; 3],
}

impl Sample {
    pub fn source(&self, camera: Camera) -> &str {
        &self.sources[camera as usize - 1]
    }

    pub fn view(&self, camera: Camera) -> Option<&JointFile> {
        match camera {
            Camera::C001 => Some(&self.c001),
            Camera::C002 => Some(&self.c002),
            Camera::C003 => self.c003.as_ref(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_names_round_trip() {
        let id = SampleId { performer: 12, scenario: ScenarioId(5), setup: 3 };
        assert_eq!(id.to_string(), "P012A005S003");
        let name = Camera::C002.file_name(id);
        assert_eq!(name, "C002P012A005S003.joint");
        assert_eq!(Camera::parse_file_name(&name), Some((Camera::C002, id)));
        assert_eq!("P012A005S003".parse::<SampleId>().unwrap(), id);
    }

    #[test]
    fn other_names_are_not_samples() {
        for name in ["C004P001A001S001.joint", "C001P01A001S001.joint", "C001P001A001S001.json", "readme.txt", "C001P001A001S001x.joint"] {
            assert_eq!(Camera::parse_file_name(name), None, "{name}");
        }
    }
}
