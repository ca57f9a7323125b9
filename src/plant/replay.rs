//! Lockstep replay of a recorded run: the same input frames, given by tick, must give the same
//! output frames, bit for bit.
//!
//! A log written by `rollplant run --candump` marks each frame R (read by the plant) or T (sent
//! by it), and every frame of one tick carries that tick's wake time. So the ticks are the
//! distinct times of the T frames, and each R frame belongs to the tick with its time. The replay
//! feeds each tick's inputs at the recorded time (command supervision sees the same times), ticks
//! the plant, and compares what it sends with what was recorded. A frame carrying the loop's
//! timing (overrun count, worst lateness: PLANT_STATUS on the default bus) is compared in every
//! other quantity it carries: those two measure the machine, which the log does not record.

use super::core::{Plant, TickTiming};
use crate::can::Frame;
use crate::can::candump::{Direction, LogRecord};
use crate::can::quantity::{Output, OutputValues};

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
    #[error("the log has no frames sent by the plant (T)")]
    NoTicks,
}

/// Most mismatches kept for the report.
const KEEP: usize = 10;

fn same(plant: &Plant, recorded: &Frame, replayed: &Frame) -> bool {
    let timing = [Output::OverrunCount, Output::WorstLatenessUs];
    let map = plant
        .profile()
        .outputs()
        .iter()
        .find(|m| m.id() == recorded.can_id());
    let Some(map) = map.filter(|m| timing.iter().any(|q| m.carries(q.index()))) else {
        return recorded == replayed;
    };
    let (mut a, mut b) = (OutputValues::default(), OutputValues::default());
    if map.decode(recorded, &mut a.0).is_err() || map.decode(replayed, &mut b.0).is_err() {
        return recorded == replayed;
    }
    for q in timing {
        a.set(q, 0.0);
        b.set(q, 0.0);
    }
    // NaN (not carried) on both sides compares equal by bits.
    a.0.iter()
        .zip(&b.0)
        .all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Replays `log` into `plant` (set up as the recorded run was) and compares the outputs.
pub fn replay(plant: &mut Plant, log: &[LogRecord]) -> Result<ReplayReport, ReplayError> {
    if let Some(k) = log.iter().position(|r| r.direction.is_none()) {
        return Err(ReplayError::NoDirection(k + 1));
    }
    let mut report = ReplayReport {
        ticks: 0,
        inputs: 0,
        compared: 0,
        mismatches: Vec::new(),
        mismatch_count: 0,
    };
    let mut rest = log;
    while !rest.is_empty() {
        let t = rest[0].timestamp_ns;
        let n = rest.iter().take_while(|r| r.timestamp_ns == t).count();
        let (group, tail) = rest.split_at(n);
        rest = tail;
        let recorded: Vec<Frame> = group
            .iter()
            .filter(|r| r.direction == Some(Direction::Transmitted))
            .map(|r| r.frame)
            .collect();
        // Inputs in a group with no outputs (not written by `rollplant run`) are fed at their own
        // time and read by the next tick.
        for r in group
            .iter()
            .filter(|r| r.direction == Some(Direction::Received))
        {
            plant.receive(&r.frame, t);
            report.inputs += 1;
        }
        if recorded.is_empty() {
            continue;
        }
        let mut replayed = Vec::with_capacity(recorded.len());
        plant.tick(t, TickTiming::default(), &mut |f| replayed.push(*f));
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
                    report.mismatches.push((report.ticks - 1, a, b));
                }
            }
        }
    }
    if report.ticks == 0 {
        return Err(ReplayError::NoTicks);
    }
    Ok(report)
}
