//! How a DBC says a message is sent, in the interaction-layer attributes Vector's tools read:
//! `GenMsgSendType` (cyclic, on event, both, cyclic while active), `GenMsgCycleTime`,
//! `GenMsgCycleTimeFast`, `GenMsgStartDelayTime`, `GenMsgDelayTime` (the least gap between two
//! frames of an event message) and `GenMsgNrOfRepetition` (how many times an event is sent).
//!
//! `GenMsgSendType` is an enum whose list every maker writes their own way (Vector's
//! `Cyclic`, `Spontan`, `CyclicIfActive`, ..., Ford's `FixedPeriodic`, `Event`,
//! `EnabledPeriodic`, `EventPeriodic`, padded with `NotUsed` or `vector_leerstring`): the kind
//! is read from the value's name, never from its index.

use std::time::Duration;

/// When a message goes out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SendKind {
    /// Every cycle time.
    Cyclic,
    /// When a signal it carries changes (at least the delay time apart, repeated).
    OnEvent,
    /// Every cycle time, and at once when a signal changes.
    CyclicAndOnEvent,
    /// Every cycle time while a signal is at an active value (the fast cycle time, where
    /// given), else not.
    CyclicIfActive,
    /// Not sent by the interaction layer (`NoMsgSendType`, `NotUsed`).
    NotSent,
}

impl SendKind {
    /// The kind a `GenMsgSendType` value's name stands for (case, `_` and spaces ignored);
    /// `None` for a name that is none of the known spellings.
    pub fn from_name(name: &str) -> Option<Self> {
        let key: String = name
            .chars()
            .filter(|c| c.is_alphanumeric())
            .collect::<String>()
            .to_lowercase();
        Some(match key.as_str() {
            "cyclic" | "fixedperiodic" | "periodic" => Self::Cyclic,
            "spontan"
            | "spontaneous"
            | "event"
            | "onevent"
            | "onchange"
            | "onwrite"
            | "spontanwithdelay"
            | "spontanwithrepitition"
            | "spontanwithrepetition"
            | "onwritewithrepetition"
            | "onchangewithrepetition" => Self::OnEvent,
            "cyclicandspontan"
            | "cyclicandspontanwithdelay"
            | "cyclicandspontaneous"
            | "eventperiodic"
            | "cyclicandonchange"
            | "cyclicandonwrite" => Self::CyclicAndOnEvent,
            "cyclicifactive"
            | "cyclicifactivefast"
            | "enabledperiodic"
            | "ifactive"
            | "cyclicifactiveandspontanwd" => Self::CyclicIfActive,
            "nomsgsendtype" | "notused" | "vectorleerstring" | "none" | "" => Self::NotSent,
            _ => return None,
        })
    }

    /// Whether frames go out every cycle time (while active, for [`SendKind::CyclicIfActive`]).
    pub fn is_cyclic(self) -> bool {
        matches!(
            self,
            Self::Cyclic | Self::CyclicAndOnEvent | Self::CyclicIfActive
        )
    }

    /// Whether a changed signal sends a frame at once.
    pub fn on_event(self) -> bool {
        matches!(self, Self::OnEvent | Self::CyclicAndOnEvent)
    }
}

/// A message's send attributes, each resolved to the message's own value or the DBC's
/// default (`BA_DEF_DEF_`).
#[derive(Debug, Clone, PartialEq)]
pub struct SendSpec {
    /// `GenMsgSendType` as the DBC names it, when the DBC defines the attribute.
    pub kind_name: Option<String>,
    /// The kind that name stands for (`None`: no attribute, or a name of no known kind).
    pub kind: Option<SendKind>,
    /// `GenMsgCycleTimeFast`, when given and above 0.
    pub cycle_fast: Option<Duration>,
    /// `GenMsgStartDelayTime`: how long after the start the first frame goes out (0 when not
    /// given).
    pub start_delay: Duration,
    /// `GenMsgDelayTime`: the least gap between two frames of the message (0 when not given).
    pub min_gap: Duration,
    /// `GenMsgNrOfRepetition`: how many frames an event sends (at least 1).
    pub repetitions: u32,
}

impl Default for SendSpec {
    fn default() -> Self {
        Self {
            kind_name: None,
            kind: None,
            cycle_fast: None,
            start_delay: Duration::ZERO,
            min_gap: Duration::ZERO,
            repetitions: 1,
        }
    }
}

/// A number of milliseconds as a duration (`None` for a negative or non-finite one).
pub(super) fn millis(ms: f64) -> Option<Duration> {
    (ms.is_finite() && ms >= 0.0).then(|| Duration::from_secs_f64(ms / 1e3))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn send_types_are_read_by_their_names_in_every_spelling() {
        for (name, kind) in [
            ("Cyclic", SendKind::Cyclic),
            ("FixedPeriodic", SendKind::Cyclic),
            ("Spontan", SendKind::OnEvent),
            ("Event", SendKind::OnEvent),
            ("SpontanWithRepitition", SendKind::OnEvent),
            ("EventPeriodic", SendKind::CyclicAndOnEvent),
            ("CyclicAndSpontanWithDelay", SendKind::CyclicAndOnEvent),
            ("EnabledPeriodic", SendKind::CyclicIfActive),
            ("cyclic_if_active", SendKind::CyclicIfActive),
            ("NoMsgSendType", SendKind::NotSent),
            ("vector_leerstring", SendKind::NotSent),
            ("NotUsed", SendKind::NotSent),
        ] {
            assert_eq!(SendKind::from_name(name), Some(kind), "{name}");
        }
        assert_eq!(SendKind::from_name("WhenTheMoonIsFull"), None);
        assert!(SendKind::CyclicAndOnEvent.is_cyclic() && SendKind::CyclicAndOnEvent.on_event());
        assert!(!SendKind::OnEvent.is_cyclic() && !SendKind::Cyclic.on_event());
    }
}
