//! Where the ECU loop's releases sit relative to the plant's.
//!
//! Two free-running 1 kHz loops meet at a random phase, and the round trip of a command (sent by
//! the ECU, read at the plant's next release, answered after its step) takes whatever that phase
//! leaves, from almost nothing to a whole period. A bench locks the phase instead:
//! - `rollplant bench` runs both loops in one process on one CLOCK_MONOTONIC, so the ECU's
//!   releases are put on the plant's grid shifted by a fraction of the period (default half);
//! - `rollplant ecu --align` listens to the plant's frames first, estimates the phase of their
//!   arrivals on its own clock (modulo the period of the plant's most frequent message: 1 ms,
//!   the plant's tick, on rollplant's own bus; where the arrivals are densest, the on-time
//!   ones: `on_time_phase`), and anchors its releases that fraction of that period later.

use std::time::{Duration, Instant};

use serde::Serialize;

use crate::can::transport::{ArrivalClock, Event, Transport};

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

/// Frames the alignment looks at, at most.
const ALIGN_FRAMES: usize = 400;

/// Listens to the plant's frames on `bus` until `ALIGN_FRAMES` arrived (at least 0.2 s) or
/// `timeout` passed, and returns the phase that puts the ECU's releases `offset` periods after
/// their arrivals, with the arrival phase itself. Frames read here are not played.
///
/// Each frame's arrival is its receive timestamp (the kernel's for socketcan and udp_multicast)
/// moved from CLOCK_REALTIME to CLOCK_MONOTONIC as the transports move it ([`ArrivalClock`]),
/// else the time it was read. The plant sends all its frames of a tick within microseconds of
/// its release plus its step, so their arrival phase is the plant's release phase plus that
/// small constant, plus the plant's wake-up lateness. That lateness only ever delays and
/// spreads the late frames over the period (a frame most of a period late wraps round to look
/// early), while the on-time ones share one phase; so the phase taken is where the arrivals are
/// densest: the start of the shortest arc of the period that holds a tenth of them
/// (`on_time_phase`). The 10th percentile around the circular mean, used before, was dragged
/// round by the late ones beside stress-ng: 158 us before the sender's due time.
pub fn align_to_plant(
    bus: &mut dyn Transport,
    period_ns: u64,
    offset: f64,
    timeout: Duration,
) -> anyhow::Result<SessionPhase> {
    let mut clock = ArrivalClock::new();
    let start = Instant::now();
    let mut phases_ns = Vec::with_capacity(ALIGN_FRAMES * 8);
    while phases_ns.len() < ALIGN_FRAMES || start.elapsed() < Duration::from_millis(200) {
        if start.elapsed() > timeout {
            break;
        }
        match bus.recv() {
            Ok(Some(r)) if matches!(r.event, Event::Frame(_)) => {
                phases_ns.push(clock.arrival_ns(r.timestamp) % period_ns);
            }
            Ok(Some(_)) => {}
            Ok(None) | Err(_) => std::thread::sleep(Duration::from_micros(50)),
        }
    }
    let Some(arc) = on_time_phase(&mut phases_ns, period_ns) else {
        anyhow::bail!(
            "--align: no frame from the plant within {:.1} s, nothing to align to",
            timeout.as_secs_f64()
        );
    };
    Ok(SessionPhase {
        anchor_ns: Some((arc.start_ns + offset_ns(offset, period_ns)) % period_ns),
        offset_periods: Some(offset),
        how: format!(
            "{offset:.2} period after the plant's frame arrivals (--align: {} frames arrived \
             at {:.0} us of the period, the start of the shortest arc holding a tenth of them, \
             {:.0} us long)",
            phases_ns.len(),
            arc.start_ns as f64 / 1e3,
            arc.len_ns as f64 / 1e3
        ),
    })
}

/// The shortest arc of the period holding a tenth of the arrivals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HalfArc {
    /// Its start, ns into the period: the arrivals' phase.
    pub start_ns: u64,
    /// Its length, ns: the spread of the on-time arrivals.
    pub len_ns: u64,
}

/// The shortest arc of the period (circular) that holds a tenth of `phases_ns` (each in
/// `[0, period_ns)`; sorted here): where the arrivals are densest, the on-time ones when at least
/// a tenth are on time. `None` without arrivals.
pub fn on_time_phase(phases_ns: &mut [u64], period_ns: u64) -> Option<HalfArc> {
    let n = phases_ns.len();
    phases_ns.sort_unstable();
    let share = n.div_ceil(10);
    (0..n)
        .map(|i| {
            let (start, last) = (phases_ns[i], i + share - 1);
            let len_ns = if last < n {
                phases_ns[last] - start
            } else {
                phases_ns[last - n] + period_ns - start
            };
            HalfArc {
                start_ns: start,
                len_ns,
            }
        })
        .min_by_key(|a| a.len_ns)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::Frame;
    use crate::can::transport::{IdFilter, VirtualBus};
    use crate::rt::{Clock, MonotonicClock};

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
    fn the_on_time_phase_ignores_late_arrivals_however_late() {
        let period = 1_000_000;
        // 40 % on time at 300 us (within 5 us), 60 % late by up to 1.2 periods: a third of
        // those wrap round to look early, which dragged a circular mean round.
        let mut x: Vec<u64> = (0..1000u64)
            .map(|k| {
                let late = if k % 5 < 2 {
                    k % 5_000
                } else {
                    (k * 7_919 % 1_000) * 1_200
                };
                (300_000 + late) % period
            })
            .collect();
        let arc = on_time_phase(&mut x, period).unwrap();
        assert!(
            (300_000..300_001).contains(&arc.start_ns) && arc.len_ns < 1_000,
            "{arc:?}"
        );
        // An arc across the period's end (a tenth of 5 is one arrival: any; of 20, two).
        let mut y: Vec<u64> = (0..18).map(|k| 100_000 + k * 50_000).collect();
        y.extend([999_000, 100]);
        assert_eq!(
            on_time_phase(&mut y, period),
            Some(HalfArc {
                start_ns: 999_000,
                len_ns: 1_100
            })
        );
        assert_eq!(on_time_phase(&mut [], period), None);
    }

    #[test]
    fn align_finds_the_phase_of_a_periodic_sender() {
        // A sender on the virtual bus (which stamps the send time) due at 300 us of each
        // period, at the plant's SCHED_FIFO priority where the system grants it. It measures
        // when each send really was, so that whatever the machine's load delayed is measured,
        // not tolerated: the phase found must be where at least a tenth of the sends were, and
        // where the same estimate puts the sender's own measurement of them.
        let name = format!("align-test-{}", std::process::id());
        let mut plant = VirtualBus::open(Some(&name), &IdFilter::all());
        let mut ecu = VirtualBus::open(Some(&name), &IdFilter::all());
        let period = 1_000_000u64;
        let sender = std::thread::spawn(move || {
            let (setup, _guard) = crate::rt::apply_rt_setup(&crate::rt::RtOptions {
                fifo_priority: Some(80),
                lock_memory: false,
                cpu: crate::rt::CpuPin::None,
                hold_dma_latency: false,
                timer_slack_ns: Some(1),
            });
            let fifo = !setup.has_refusals();
            let clock = MonotonicClock::new();
            let frame = Frame::new(0x200, &[0; 8]).unwrap();
            let t0 = clock.now_ns() / period * period + 2 * period;
            let mut sends = Vec::with_capacity(400);
            for k in 0..400 {
                let due = t0 + k * period + 300_000;
                clock.sleep_until(due);
                let before = clock.now_ns() - due;
                plant.send(&frame).unwrap();
                sends.push((before, clock.now_ns() - due));
            }
            (fifo, sends)
        });
        let phase = align_to_plant(&mut ecu, period, 0.5, Duration::from_secs(5)).unwrap();
        let (fifo, sends) = sender.join().unwrap();
        // The phase found, as lateness after the due time, in [0, P).
        let found = (phase.anchor_ns.unwrap() + period - 500_000 - 300_000) % period;
        // 20 us either side for the realtime-to-monotonic conversion of the bus's stamps
        // (ArrivalClock's offset, from the closest of three bracketed reads: microseconds).
        let slack = 20_000;
        let near = |&(before, after): &(u64, u64)| {
            let from = (before + period - slack % period) % period;
            let width = after - before + 2 * slack;
            width >= period || (found + period - from) % period <= width
        };
        let at_found = sends.iter().filter(|s| near(s)).count();
        let on_time = sends.iter().filter(|s| s.1 < slack).count();
        println!(
            "found {found} ns after the due time; of {} sends (SCHED_FIFO {fifo}) {at_found} were \
             there, {on_time} within {slack} ns of the due time: {}",
            sends.len(),
            phase.how
        );
        assert!(
            at_found * 10 >= sends.len(),
            "found {found} ns after the due time, where only {at_found} of {} sends were: {}",
            sends.len(),
            phase.how
        );
        // The same estimate on the sender's own measurement of its sends (their lateness, mod
        // P): the phase found from the bus's stamps must be that one.
        let mut measured: Vec<u64> = sends.iter().map(|(b, a)| (b + a) / 2 % period).collect();
        let truth = on_time_phase(&mut measured, period).unwrap();
        let apart = (found + period - truth.start_ns) % period;
        let apart = apart.min(period - apart);
        assert!(
            apart <= slack + truth.len_ns,
            "found {found} ns after the due time, {apart} ns from where the sender measured its \
             densest tenth of sends ({} ns, {} ns long): {}",
            truth.start_ns,
            truth.len_ns,
            phase.how
        );
    }

    #[test]
    fn align_without_a_plant_is_a_clear_error() {
        let name = format!("align-none-{}", std::process::id());
        let mut ecu = VirtualBus::open(Some(&name), &IdFilter::all());
        let e = align_to_plant(&mut ecu, 1_000_000, 0.5, Duration::from_millis(300)).unwrap_err();
        assert!(e.to_string().contains("no frame from the plant"), "{e}");
    }
}
