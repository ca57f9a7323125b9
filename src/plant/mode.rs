//! The plant's run state and the steering echo before any command: what the tick sets and the
//! publisher sends.

/// The plant's run state (the `mode` output: 0 Idle, 1 Running, 2 Paused, 3 Faulted).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantMode {
    /// Not started, or reset.
    Idle,
    /// Stepping in real time.
    Running,
    /// Frozen by a Pause command.
    Paused,
    /// Stopped by a fault such as a non-finite state.
    Faulted,
}

impl PlantMode {
    /// The code on the bus.
    pub fn code(self) -> u8 {
        match self {
            Self::Idle => 0,
            Self::Running => 1,
            Self::Paused => 2,
            Self::Faulted => 3,
        }
    }

    /// The mode of a code on the bus.
    pub fn from_code(code: f64) -> Option<Self> {
        match code {
            0.0 => Some(Self::Idle),
            1.0 => Some(Self::Running),
            2.0 => Some(Self::Paused),
            3.0 => Some(Self::Faulted),
            _ => None,
        }
    }
}

/// The steering counter echoed before any steering command was accepted: the value before 0,
/// so that an ECU counting from 0 sees the echo step on from it.
pub const NO_STEER_YET: u8 = 15;
