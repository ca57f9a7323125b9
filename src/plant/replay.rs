//! Lockstep replay of a recorded run: the same input frames, given by tick, must give the same
//! output frames, bit for bit.
//!
//! A log written by `rollplant run --candump` marks each frame R (read by the plant) or T (sent
//! by it), and every frame of one tick carries that tick's wake time. A tick that published
//! has T frames, one that read frames has R frames; a tick with neither leaves no line. The
//! publishing schedule is fixed by tick index (each message every so many ticks), so the ticks
//! between two that published are known exactly: the replay runs them, feeds each R group to the
//! tick its time says (in proportion between the publishing ticks around it),
//! feeds each tick's inputs at the recorded time (command supervision sees the same times),
//! and compares what every tick sends with what was recorded (nothing, for the silent ones).
//! With rollplant's own bus (ROLL_STATE every tick) every tick is in the log and the placement
//! is exact. On a bus that publishes less often the log does not say which tick read a frame
//! between two publishing ticks, only when; a tick that woke late, or skipped releases, can
//! put such a frame one tick off, and the replay then reports the differences it causes (seen
//! here in 1 of 2 runs on the VW profile, which publishes every 20 ms; tests/python_ecu_vw_mlb.rs
//! replays a variant that publishes every tick). The log would need the tick index to be exact.
//! A frame carrying what the run's machine and surroundings decide (overrun count, worst
//! lateness, caught-up steps, kernel receive drops, and the RealTimeViolation, RxOverflow,
//! LogWriteError and BusLost bits: PLANT_STATUS and PLANT_HEALTH on the default bus) is compared
//! in every other quantity it carries: the log does not record those.

use super::core::{Plant, TickTiming};
use crate::bus::FaultBits;
use crate::bus::quantity::{Output, OutputValues};
use crate::can::Frame;
use crate::can::candump::{CandumpLine, Direction};

/// How a replay went.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    /// Ticks replayed.
    pub ticks: u64,
    /// Input frames fed.
    pub inputs: u64,
    /// Output frames compared.
    pub compared: u64,
    /// The first differences: (tick, recorded, replayed); `None` where one side has no frame.
    pub mismatches: Vec<(u64, Option<Frame>, Option<Frame>)>,
    /// All differences.
    pub mismatch_count: u64,
}

/// Why a log cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A line has no R/T direction field.
    #[error(
        "log record {0} has no direction field (R or T): record it with `rollplant run --candump`"
    )]
    NoDirection(usize),
    /// No output frames at all.
    #[error("the log has no frames sent by the plant (T): it is not a plant's log")]
    NoTicks,
    /// A record is older than the one before it.
    #[error(
        "log record {record} is {back_us} us older than record {} before it: a plant's log only \
         goes forward (a merged or edited log?)",
        record - 1
    )]
    Backwards {
        /// The record (1-based, counting records).
        record: usize,
        /// How much older, us.
        back_us: u64,
    },
}

/// Most mismatches kept for the report.
const KEEP: usize = 10;

/// Outputs that depend on the run's real time and surroundings (loop timing, kernel drops, log
/// and interface failures), not on its inputs: a replay cannot reproduce them and ignores them.
const ENVIRONMENT: [Output; 8] = [
    Output::OverrunCount,
    Output::WorstLatenessUs,
    Output::CaughtUpSteps,
    Output::RxDrops,
    Output::FaultRealTimeViolation,
    Output::FaultRxOverflow,
    Output::FaultLogWriteError,
    Output::FaultBusLost,
];

/// The fault bits of [`ENVIRONMENT`].
fn environment_faults() -> u32 {
    (FaultBits::REAL_TIME_VIOLATION
        | FaultBits::RX_OVERFLOW
        | FaultBits::LOG_WRITE_ERROR
        | FaultBits::BUS_LOST)
        .bits()
}

fn same(plant: &Plant, recorded: &Frame, replayed: &Frame) -> bool {
    let map = plant
        .profile()
        .outputs()
        .iter()
        .find(|m| m.id() == recorded.can_id());
    let Some(map) = map.filter(|m| {
        ENVIRONMENT
            .iter()
            .chain(&[Output::FaultBits])
            .any(|q| m.carries(q.index()))
    }) else {
        return recorded == replayed;
    };
    let (mut a, mut b) = (OutputValues::default(), OutputValues::default());
    if map.decode(recorded, &mut a.0).is_err() || map.decode(replayed, &mut b.0).is_err() {
        return recorded == replayed;
    }
    for v in [&mut a, &mut b] {
        for q in ENVIRONMENT {
            v.set(q, 0.0);
        }
        // The whole fault word, where mapped, without the environment's bits.
        let word = v.get(Output::FaultBits);
        if word.is_finite() && word >= 0.0 {
            v.set(
                Output::FaultBits,
                f64::from(word as u32 & !environment_faults()),
            );
        }
    }
    // NaN (not carried) on both sides compares equal by bits.
    a.0.iter()
        .zip(&b.0)
        .all(|(x, y)| x.to_bits() == y.to_bits())
}

/// One tick at `at`: compares what the plant sends with `recorded`.
fn step(plant: &mut Plant, at: u64, tick: u64, recorded: &[Frame], report: &mut ReplayReport) {
    let mut replayed = Vec::with_capacity(recorded.len());
    plant.tick(at, TickTiming::default(), &mut |f| replayed.push(*f));
    report.ticks += 1;
    for k in 0..recorded.len().max(replayed.len()) {
        let (a, b) = (recorded.get(k).copied(), replayed.get(k).copied());
        report.compared += 1;
        let equal = match (a, b) {
            (Some(a), Some(b)) => same(plant, &a, &b),
            _ => false,
        };
        if !equal {
            report.mismatch_count += 1;
            if report.mismatches.len() < KEEP {
                report.mismatches.push((tick, a, b));
            }
        }
    }
}

/// Replays `log` into `plant` (set up as the recorded run was) and compares the outputs.
pub fn replay(plant: &mut Plant, log: &[CandumpLine]) -> Result<ReplayReport, ReplayError> {
    if let Some(k) = log.iter().position(|r| r.direction.is_none()) {
        return Err(ReplayError::NoDirection(k + 1));
    }
    if let Some(k) = log
        .windows(2)
        .position(|w| w[1].timestamp_ns < w[0].timestamp_ns)
    {
        return Err(ReplayError::Backwards {
            record: k + 2,
            back_us: (log[k].timestamp_ns - log[k + 1].timestamp_ns) / 1000,
        });
    }
    if !log
        .iter()
        .any(|r| r.direction == Some(Direction::Transmitted))
    {
        return Err(ReplayError::NoTicks);
    }
    let mut report = ReplayReport {
        ticks: 0,
        inputs: 0,
        compared: 0,
        mismatches: Vec::new(),
        mismatch_count: 0,
    };
    let period_ns = (plant.settings().dt * 1e9).round() as u64;
    // The log's ticks: runs of records with one time.
    let mut groups: Vec<(u64, &[CandumpLine])> = Vec::new();
    let mut rest = log;
    while let Some(first) = rest.first() {
        let t = first.timestamp_ns;
        let n = rest.iter().take_while(|r| r.timestamp_ns == t).count();
        let (group, tail) = rest.split_at(n);
        groups.push((t, group));
        rest = tail;
    }
    let publishes = |g: &[CandumpLine]| {
        g.iter()
            .any(|r| r.direction == Some(Direction::Transmitted))
    };
    // The last publishing tick (index, time), and the time of the last tick run.
    let mut anchor: Option<(u64, u64)> = None;
    let mut last_ns: Option<u64> = None;
    for (i, &(t, group)) in groups.iter().enumerate() {
        let recorded: Vec<Frame> = group
            .iter()
            .filter(|r| r.direction == Some(Direction::Transmitted))
            .map(|r| r.frame)
            .collect();
        let mut next_due = plant.next_tick();
        while !plant.publishes_at(next_due) {
            next_due += 1;
        }
        // A publishing group is the next publishing tick. A reading-only one lies between the
        // last publishing tick and the next, placed by its time between theirs.
        let tick = if !recorded.is_empty() {
            next_due
        } else {
            let next_time = groups[i + 1..]
                .iter()
                .find(|(_, g)| publishes(g))
                .map(|(t, _)| *t);
            let guess = match (anchor, next_time) {
                (Some((ka, ta)), Some(tb)) if tb > ta => {
                    let f = t.saturating_sub(ta) as f64 / (tb - ta) as f64;
                    ka + (f * (next_due - ka) as f64).round() as u64
                }
                (Some((ka, ta)), _) => {
                    ka + (t.saturating_sub(ta) as f64 / period_ns as f64).round() as u64
                }
                (None, _) => plant.next_tick(),
            };
            guess.min(next_due.saturating_sub(1)).max(plant.next_tick())
        };
        // The silent ticks before it: no frames in, none expected out.
        while plant.next_tick() < tick {
            let k = plant.next_tick();
            let at = last_ns.map_or(t, |l| (l + period_ns).min(t));
            step(plant, at, k, &[], &mut report);
            last_ns = Some(at);
        }
        for r in group
            .iter()
            .filter(|r| r.direction == Some(Direction::Received))
        {
            plant.receive(&r.frame, t);
            report.inputs += 1;
        }
        step(plant, t, tick, &recorded, &mut report);
        last_ns = Some(t);
        if !recorded.is_empty() {
            anchor = Some((tick, t));
        }
    }
    Ok(report)
}
