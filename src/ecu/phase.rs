//! Where the ECU loop's releases sit relative to the plant's.
//!
//! Two free-running 1 kHz loops meet at a random phase, and the round trip of a command (sent by
//! the ECU, read at the plant's next release, answered after its step) takes whatever that phase
//! leaves, from almost nothing to a whole period. A bench locks the phase instead:
//! - `rollplant bench` runs both loops in one process on one CLOCK_MONOTONIC, so the ECU's
//!   releases are put on the plant's grid shifted by a fraction of the period (default half);
//! - `rollplant ecu --align` listens to the plant's frames first, estimates the phase of their
//!   arrivals on its own clock (the 10th percentile around their circular mean, modulo the
//!   period of the plant's most frequent message: 1 ms, the plant's tick, on rollplant's own
//!   bus), and anchors its releases that fraction of that period later.

use std::time::{Duration, Instant, SystemTime};

use serde::Serialize;

use crate::can::transport::{Event, Transport};
use crate::rt::{Clock, MonotonicClock};

/// How an ECU session places its loop's releases.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionPhase {
    /// The grid `anchor_ns + k * period` of CLOCK_MONOTONIC the releases go on; `None` runs
    /// free (release 0 one period after start).
    #[serde(skip)]
    pub anchor_ns: Option<u64>,
    /// The ECU's releases after the plant's (bench) or after the plant's frame arrivals
    /// (`--align`), in periods; `None` when free-running.
    pub offset_periods: Option<f64>,
    /// How the phase was chosen, for the report.
    pub how: String,
}

impl SessionPhase {
    /// A free-running loop.
    pub fn free() -> Self {
        Self {
            anchor_ns: None,
            offset_periods: None,
            how: "free-running (the phase to the plant is whatever the start gave)".into(),
        }
    }

    /// `offset` periods after the releases of a loop anchored at `plant_anchor_ns` in this
    /// process (`rollplant bench`).
    pub fn after_plant(plant_anchor_ns: u64, period_ns: u64, offset: f64) -> Self {
        Self {
            anchor_ns: Some(plant_anchor_ns + offset_ns(offset, period_ns)),
            offset_periods: Some(offset),
            how: format!("{offset:.2} period after the plant's releases (one process, one clock)"),
        }
    }
}

/// The offset `offset` periods as ns, `offset` in [0, 1).
fn offset_ns(offset: f64, period_ns: u64) -> u64 {
    (offset * period_ns as f64).round() as u64 % period_ns.max(1)
}

/// Checks an offset given on the command line: a fraction of the period in [0, 1).
pub fn parse_offset(s: &str) -> Result<f64, String> {
    let x: f64 = s
        .parse()
        .map_err(|_| format!("`{s}` is not a number of periods"))?;
    if (0.0..1.0).contains(&x) {
        Ok(x)
    } else {
        Err(format!("{x} is outside [0, 1) periods"))
    }
}

/// Frames the alignment averages over, at most.
const ALIGN_FRAMES: usize = 400;

/// Listens to the plant's frames on `bus` until `ALIGN_FRAMES` arrived (at least 0.2 s) or
/// `timeout` passed, and returns the phase that puts the ECU's releases `offset` periods after
/// their arrivals, with the arrival phase itself. Frames read here are not played.
///
/// Each frame's arrival is its receive timestamp (the kernel's for socketcan and udp_multicast)
/// moved from CLOCK_REALTIME to CLOCK_MONOTONIC, else the time it was read. The plant sends all
/// its frames of a tick within microseconds of its release plus its step, so their arrival phase
/// is the plant's release phase plus that small constant, plus the plant's wake-up lateness.
/// That lateness only ever delays: the phase taken is the arrivals' 10th percentile around
/// their circular mean (the on-time ticks), not the mean, which a loaded plant's late wake-ups
/// drag later (measured beside stress-ng: round trips of 391 and 406 us instead of about 500).
pub fn align_to_plant(
    bus: &mut dyn Transport,
    period_ns: u64,
    offset: f64,
    timeout: Duration,
) -> anyhow::Result<SessionPhase> {
    let clock = MonotonicClock::new();
    let realtime_minus_monotonic = realtime_ns() as i128 - i128::from(clock.now_ns());
    let start = Instant::now();
    let (mut sin, mut cos, mut n) = (0.0_f64, 0.0_f64, 0_usize);
    let mut phases_ns = Vec::with_capacity(ALIGN_FRAMES * 8);
    while n < ALIGN_FRAMES || start.elapsed() < Duration::from_millis(200) {
        if start.elapsed() > timeout {
            break;
        }
        match bus.recv() {
            Ok(Some(r)) if matches!(r.event, Event::Frame(_)) => {
                let at = match r.timestamp {
                    Some(ts) => (system_ns(ts) as i128 - realtime_minus_monotonic).max(0) as u64,
                    None => clock.now_ns(),
                };
                phases_ns.push(at % period_ns);
                let angle = std::f64::consts::TAU * (at % period_ns) as f64 / period_ns as f64;
                sin += angle.sin();
                cos += angle.cos();
                n += 1;
            }
            Ok(Some(_)) => {}
            Ok(None) | Err(_) => std::thread::sleep(Duration::from_micros(50)),
        }
    }
    if n == 0 {
        anyhow::bail!(
            "--align: no frame from the plant within {:.1} s, nothing to align to",
            timeout.as_secs_f64()
        );
    }
    let mean = sin.atan2(cos).rem_euclid(std::f64::consts::TAU);
    let mean_ns = (mean / std::f64::consts::TAU * period_ns as f64).round() as i64;
    // Each arrival relative to the mean, in [-P/2, P/2): the 10th percentile of those.
    let p = period_ns as i64;
    let mut around: Vec<i64> = phases_ns
        .iter()
        .map(|&x| (x as i64 - mean_ns + p / 2).rem_euclid(p) - p / 2)
        .collect();
    around.sort_unstable();
    let early = around[around.len() / 10];
    let arrival_ns = (mean_ns + early).rem_euclid(p) as u64;
    // How tightly the arrivals cluster: 1 when all share one phase, 0 when spread evenly.
    let concentration = sin.hypot(cos) / n as f64;
    Ok(SessionPhase {
        anchor_ns: Some(arrival_ns + offset_ns(offset, period_ns)),
        offset_periods: Some(offset),
        how: format!(
            "{offset:.2} period after the plant's frame arrivals (--align: {n} frames arrived \
             at {:.0} us of the period, their 10th percentile; mean {:.0} us, concentration \
             {concentration:.2})",
            arrival_ns as f64 / 1e3,
            mean_ns as f64 / 1e3
        ),
    })
}

fn realtime_ns() -> u64 {
    system_ns(SystemTime::now())
}

fn system_ns(t: SystemTime) -> u64 {
    t.duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::Frame;
    use crate::can::transport::{IdFilter, VirtualBus};

    #[test]
    fn offsets_are_fractions_of_a_period() {
        assert_eq!(parse_offset("0.5"), Ok(0.5));
        assert_eq!(parse_offset("0"), Ok(0.0));
        assert!(parse_offset("1").is_err());
        assert!(parse_offset("-0.1").is_err());
        assert!(parse_offset("half").is_err());
        let p = SessionPhase::after_plant(3_000_000, 1_000_000, 0.5);
        assert_eq!(p.anchor_ns, Some(3_500_000));
    }

    #[test]
    fn align_finds_the_phase_of_a_periodic_sender() {
        // A sender on the virtual bus (which stamps the send time) at a fixed phase of 300 us.
        let name = format!("align-test-{}", std::process::id());
        let mut plant = VirtualBus::open(Some(&name), &IdFilter::all());
        let mut ecu = VirtualBus::open(Some(&name), &IdFilter::all());
        let period = 1_000_000;
        let sender = std::thread::spawn(move || {
            let clock = MonotonicClock::new();
            let frame = Frame::new(0x200, &[0; 8]).unwrap();
            let t0 = clock.now_ns() / period * period + 2 * period;
            for k in 0..400 {
                clock.sleep_until(t0 + k * period + 300_000);
                plant.send(&frame).unwrap();
            }
        });
        let phase = align_to_plant(&mut ecu, period, 0.5, Duration::from_secs(5)).unwrap();
        sender.join().unwrap();
        let anchor = phase.anchor_ns.unwrap();
        // 300 us + 500 us, within the sender's wake-up jitter on a loaded machine.
        let err = anchor as i64 - 800_000;
        assert!(err.abs() < 150_000, "anchor {anchor} ns: {}", phase.how);
    }

    #[test]
    fn align_without_a_plant_is_a_clear_error() {
        let name = format!("align-none-{}", std::process::id());
        let mut ecu = VirtualBus::open(Some(&name), &IdFilter::all());
        let e = align_to_plant(&mut ecu, 1_000_000, 0.5, Duration::from_millis(300)).unwrap_err();
        assert!(e.to_string().contains("no frame from the plant"), "{e}");
    }
}
