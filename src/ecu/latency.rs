//! Round-trip latency of the steering: a STEER_CMD to the first ROLL_STATE that reflects it.

use hdrhistogram::Histogram;

use crate::rt::Percentiles;
use crate::rt::stats::{HISTOGRAM_MAX_NS, fixed_histogram};

/// Commands awaiting their echo, at most.
const PENDING: usize = 64;

#[derive(Debug, Clone, Copy, Default)]
struct Pending {
    seq: u64,
    counter: u8,
    sent_ns: u64,
    angle: f64,
    rule_tick: u64,
}

/// A command the plant has applied, as a ROLL_STATE's echo revealed it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Applied {
    /// The ECU's sequence number of the command (0 for the first STEER_CMD it sent).
    pub seq: u64,
    /// Its road-wheel angle, rad.
    pub angle: f64,
    /// The tick of the steering rule it played (0 before the run).
    pub rule_tick: u64,
    /// Other pending commands carried the same counter (see [`LatencyMeter`]).
    pub ambiguous: bool,
}

/// How the commands' round trips ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct LatencyCounts {
    /// Commands whose own counter came back in a ROLL_STATE.
    pub echoed: u64,
    /// Commands read in the same tick as a newer one (timed by the newer one's echo).
    pub overtaken: u64,
    /// Commands pushed out unanswered.
    pub unanswered: u64,
    /// Commands still waiting at the end.
    pub pending: u64,
    /// Echoes that matched more than one pending command (see [`LatencyMeter`]).
    pub ambiguous: u64,
}

/// Times STEER_CMD round trips by the echo in ROLL_STATE. Fixed memory: nothing allocates after
/// [`LatencyMeter::new`].
///
/// # Definition
/// A ROLL_STATE *reflects* a STEER_CMD when the plant computed it in a tick that had already
/// accepted that command or a newer one. Its `SteerCounterEcho` says which: the counter of the
/// last STEER_CMD the plant accepted before the tick's model step. That tick applied the command's
/// road-wheel angle before stepping and publishes the state after the step, so the frame is the
/// first whose content depends on it: its LateralAccel (the tyres have no relaxation length) and
/// RollRate at once; its RollAngle as soon as the roll exceeds the 0.005 deg resolution (for a
/// 3 deg steering step at 75 km/h, 6 ms later, tests/steer_echo.rs).
///
/// The latency of a command is the receive time of the first ROLL_STATE whose echo is that
/// command or a newer one, minus the time just before the command was sent. Both are
/// CLOCK_REALTIME: the transport's receive timestamp (the kernel's for socketcan and
/// udp_multicast, the sender's clock for the in-process bus), so the ECU's own polling period is
/// not in the figure. It contains the wait for the plant's next tick (up to one period, set by
/// the phase between the two loops), the plant's wake-up lateness, its step up to the
/// ROLL_STATE and the transport both ways.
///
/// A command is *overtaken* when the plant read it and a newer one in the same tick: the echo
/// skips it, and it is timed by the ROLL_STATE that echoes the newer one (that frame was also
/// computed after the plant read it). A command still unanswered when 64 newer ones have been
/// sent is dropped as unanswered (the plant would long have timed STEER_CMD out).
///
/// Matching an echo: the newest pending command with that counter sent before the frame was
/// received. Counters repeat every 16 commands, so when 16 or more commands were pending (the
/// plant read none for 16 periods or more: a stall) several carry the echoed counter. The newest
/// is then still right if the plant accepted every command it read, as it applies the last; but
/// a plant that dropped part of such a backlog (rollplant's flood limit does, past about 30
/// commands) applied an older one, which the 4-bit echo cannot name. Such echoes are counted as
/// *ambiguous*, and the [`Applied`] they return says so; the latencies they record are right
/// either way, as every command they time was read before the frame was computed.
#[derive(Debug, Clone)]
pub struct LatencyMeter {
    ring: [Pending; PENDING],
    /// Index of the oldest pending command.
    head: usize,
    len: usize,
    histogram: Histogram<u64>,
    counts: LatencyCounts,
}

impl LatencyMeter {
    /// An empty meter with its histogram allocated.
    pub fn new() -> Self {
        Self {
            ring: [Pending::default(); PENDING],
            head: 0,
            len: 0,
            // Latencies above the loops' histogram range (10 s) are clamped.
            histogram: fixed_histogram(HISTOGRAM_MAX_NS).expect("fixed, valid histogram bounds"),
            counts: LatencyCounts::default(),
        }
    }

    /// Notes a STEER_CMD: the ECU's sequence number, its counter, the CLOCK_REALTIME time just
    /// before it was sent (ns), its road-wheel angle (rad) and the rule tick it played.
    pub fn sent(&mut self, seq: u64, counter: u8, sent_ns: u64, angle: f64, rule_tick: u64) {
        if self.len == PENDING {
            self.head = (self.head + 1) % PENDING;
            self.len -= 1;
            self.counts.unanswered += 1;
        }
        self.ring[(self.head + self.len) % PENDING] = Pending {
            seq,
            counter: counter & 0x0F,
            sent_ns,
            angle,
            rule_tick,
        };
        self.len += 1;
    }

    /// A ROLL_STATE echoing `echo`, received at `rx_ns` (CLOCK_REALTIME): times every pending
    /// command it reflects and returns the newest, or `None` if it reflects no pending command
    /// (the plant has read nothing new since the last echo).
    pub fn echo(&mut self, echo: u8, rx_ns: u64) -> Option<Applied> {
        let echo = echo & 0x0F;
        let hit = (0..self.len).rev().find(|&k| {
            let p = &self.ring[(self.head + k) % PENDING];
            p.counter == echo && p.sent_ns <= rx_ns
        })?;
        for k in 0..=hit {
            let p = self.ring[(self.head + k) % PENDING];
            self.histogram
                .saturating_record(rx_ns.saturating_sub(p.sent_ns).max(1));
        }
        let ambiguous = (0..hit).any(|k| self.ring[(self.head + k) % PENDING].counter == echo);
        self.counts.echoed += 1;
        self.counts.overtaken += hit as u64;
        self.counts.ambiguous += u64::from(ambiguous);
        let newest = self.ring[(self.head + hit) % PENDING];
        self.head = (self.head + hit + 1) % PENDING;
        self.len -= hit + 1;
        Some(Applied {
            seq: newest.seq,
            angle: newest.angle,
            rule_tick: newest.rule_tick,
            ambiguous,
        })
    }

    /// The round-trip latencies so far, us.
    pub fn percentiles(&self) -> Percentiles {
        Percentiles::of(&self.histogram)
    }

    /// How many round trips were timed.
    pub fn timed(&self) -> u64 {
        self.histogram.len()
    }

    /// How the commands' round trips ended.
    pub fn counts(&self) -> LatencyCounts {
        LatencyCounts {
            pending: self.len as u64,
            ..self.counts
        }
    }
}

impl Default for LatencyMeter {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const US: u64 = 1_000;

    #[test]
    fn times_each_command_to_its_echo() {
        let mut m = LatencyMeter::new();
        m.sent(0, 0, 1_000 * US, 0.1, 0);
        assert_eq!(
            m.echo(15, 1_100 * US),
            None,
            "a stale echo reflects nothing"
        );
        let a = m.echo(0, 1_300 * US).unwrap();
        assert_eq!((a.seq, a.angle, a.ambiguous), (0, 0.1, false));
        assert_eq!(
            m.echo(0, 1_400 * US),
            None,
            "the second frame with the same echo"
        );
        assert_eq!(m.timed(), 1);
        assert!((m.percentiles().max - 300.0).abs() < 1.0);
    }

    #[test]
    fn an_overtaken_command_is_timed_by_the_newer_echo() {
        let mut m = LatencyMeter::new();
        m.sent(0, 3, 1_000 * US, 0.0, 0);
        m.sent(1, 4, 1_900 * US, 0.0, 0);
        let a = m.echo(4, 2_100 * US).unwrap();
        assert_eq!(a.seq, 1);
        let c = m.counts();
        assert_eq!((c.echoed, c.overtaken, c.pending), (1, 1, 0));
        let p = m.percentiles();
        assert!((p.max - 1100.0).abs() < 2.0 && p.p50 < 1100.0, "{p:?}");
    }

    #[test]
    fn a_frame_received_before_the_send_matches_nothing() {
        let mut m = LatencyMeter::new();
        m.sent(0, 5, 2_000 * US, 0.0, 0);
        assert_eq!(m.echo(5, 1_999 * US), None);
        assert_eq!(m.counts().pending, 1);
    }

    #[test]
    fn counters_repeat_every_16_and_the_newest_match_wins() {
        let mut m = LatencyMeter::new();
        // The plant stalls for 20 commands, then reads them all at once.
        for seq in 0..20u64 {
            m.sent(seq, (seq % 16) as u8, seq * 1_000 * US, seq as f64, 0);
        }
        let a = m.echo(19 % 16, 20_500 * US).unwrap();
        assert_eq!((a.seq, a.ambiguous), (19, true));
        let c = m.counts();
        assert_eq!(
            (c.echoed, c.overtaken, c.pending, c.ambiguous),
            (1, 19, 0, 1)
        );
        assert!(
            (m.percentiles().max - 20_500.0).abs() < 20.0,
            "the stall is in the figures"
        );
    }

    #[test]
    fn unanswered_commands_fall_out_of_the_ring() {
        let mut m = LatencyMeter::new();
        for seq in 0..(PENDING as u64 + 10) {
            m.sent(seq, (seq % 16) as u8, seq, 0.0, 0);
        }
        let c = m.counts();
        assert_eq!((c.unanswered, c.pending), (10, PENDING as u64));
    }
}
