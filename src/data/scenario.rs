//! The interaction scenarios of AIR-Act2Act: what the initiator does and how the responder
//! (the future robot) reacts. Unknown scenario IDs are valid; they are shown by their ID.

use std::fmt;

/// A scenario ID such as `A005`. Any number is valid; only some have a known meaning.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ScenarioId(pub u16);

impl fmt::Display for ScenarioId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "A{:03}", self.0)
    }
}

/// Text that is not a scenario ID.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("`{0}` is not a scenario ID (expected e.g. A005)")]
pub struct NotAScenarioId(pub String);

impl std::str::FromStr for ScenarioId {
    type Err = NotAScenarioId;
    fn from_str(s: &str) -> Result<Self, NotAScenarioId> {
        let digits = s.strip_prefix('A').or_else(|| s.strip_prefix('a')).unwrap_or(s);
        digits.parse::<u16>().map(ScenarioId).map_err(|_| NotAScenarioId(s.to_string()))
    }
}

/// What is known about a scenario: the initiator's action, the responder's behaviour, and the
/// sample length of the paper's Table 1 (seconds, mean and standard deviation) where it has one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScenarioInfo {
    pub id: ScenarioId,
    pub initiator: &'static str,
    pub responder: &'static str,
    /// The responder's social behaviour in one word (bow, stare, handshake, hug, block face).
    pub behaviour: &'static str,
    pub duration_s: Option<(f64, f64)>,
}

/// The dataset README's table; A011 is the paper's "walks around → stares", which has no ID
/// there. Durations are the paper's Table 1.
pub const SCENARIOS: [ScenarioInfo; 11] = [
    info(1, "enters into the service area", "bows", "bow", Some((9.9, 1.7))),
    info(2, "stands still without a purpose", "stares", "stare", Some((5.2, 0.7))),
    info(3, "calls the robot / approaches", "approaches", "approach", None),
    info(4, "stares at the robot / scratches head", "scratches head", "scratch", None),
    info(5, "lifts arm to shake hands", "shakes hands", "handshake", Some((5.0, 0.6))),
    info(6, "covers face and cries", "stretches hands to hug", "hug", Some((7.2, 2.0))),
    info(7, "raises hand for a high-five", "high-fives", "high-five", None),
    info(8, "threatens to hit", "blocks face with arms", "block face", Some((5.0, 0.7))),
    info(9, "beckons / leaves", "follows", "follow", None),
    info(10, "turns back and walks to the door", "bows", "bow", Some((5.7, 1.2))),
    info(11, "walks around", "stares", "stare", Some((5.7, 0.9))),
];

const fn info(
    n: u16,
    initiator: &'static str,
    responder: &'static str,
    behaviour: &'static str,
    duration_s: Option<(f64, f64)>,
) -> ScenarioInfo {
    ScenarioInfo { id: ScenarioId(n), initiator, responder, behaviour, duration_s }
}

/// The paper's seven scenarios, in the order of its Table 1.
pub const PAPER_SCENARIOS: [ScenarioId; 7] =
    [ScenarioId(1), ScenarioId(11), ScenarioId(2), ScenarioId(5), ScenarioId(6), ScenarioId(8), ScenarioId(10)];

impl ScenarioId {
    pub fn info(self) -> Option<&'static ScenarioInfo> {
        SCENARIOS.iter().find(|s| s.id == self)
    }

    /// "A005 shake hands" style label; unknown IDs are just their ID.
    pub fn label(self) -> String {
        match self.info() {
            Some(i) => format!("{self} {} -> {}", i.initiator, i.responder),
            None => self.to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_parse_and_print() {
        assert_eq!("A005".parse::<ScenarioId>().unwrap(), ScenarioId(5));
        assert_eq!(ScenarioId(11).to_string(), "A011");
        assert!("shake".parse::<ScenarioId>().is_err());
    }

    #[test]
    fn unknown_ids_are_kept_and_shown_by_id() {
        assert!(ScenarioId(42).info().is_none());
        assert_eq!(ScenarioId(42).label(), "A042");
    }

    #[test]
    fn paper_scenarios_all_have_durations() {
        for id in PAPER_SCENARIOS {
            assert!(id.info().and_then(|i| i.duration_s).is_some(), "{id}");
        }
    }
}
