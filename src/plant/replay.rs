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
//!
//! An ECU's recording of a run (`rollplant ecu --record`) marks the directions the other way
//! round (its commands T, the plant's outputs R); the replay recognises it by those and refuses
//! it ([`ReplayError::EcuSide`]). A difference names its log record ([`Mismatch::record`]) and
//! [`differing_signals`] decodes both frames; FAULT_CTRL frames in the log are counted
//! ([`ReplayReport::fault_ctrl_frames`]), since a plant that does not allow fault injection
//! refuses them. A frame read on one of the plant's own output IDs (another node sent it) raises
//! BusConflict at its tick, as it did in the run.

use super::core::{Plant, TickTiming};
use super::fault_ctrl::{fault_ctrl_free, fault_ctrl_id};
use crate::bus::quantity::{Output, OutputValues};
use crate::bus::{BusProfile, FaultBits, MessageMap};
use crate::can::candump::{CandumpLine, Direction};
use crate::can::{CanId, Frame};

/// How a replay went.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    /// Ticks replayed.
    pub ticks: u64,
    /// Input frames fed.
    pub inputs: u64,
    /// Output frames compared.
    pub compared: u64,
    /// The first differences, in log order.
    pub mismatches: Vec<Mismatch>,
    /// All differences.
    pub mismatch_count: u64,
    /// FAULT_CTRL frames among the inputs (a plant that does not allow fault injection refuses
    /// them, and a run that took them is then not reproduced).
    pub fault_ctrl_frames: u64,
}

/// One output frame the replay did not reproduce.
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch {
    /// The tick.
    pub tick: u64,
    /// The log record (0-based index into the log given to [`replay`]) of the recorded frame;
    /// where the log has no frame there, the first record after the tick (the last record when
    /// none follows).
    pub record: usize,
    /// The recorded frame; `None` where the log has none (the replay sent one more).
    pub recorded: Option<Frame>,
    /// The replayed frame; `None` where the replay sent none.
    pub replayed: Option<Frame>,
}

/// One signal that differs between a recorded and a replayed frame of the same message.
#[derive(Debug, Clone, PartialEq)]
pub struct SignalDiff {
    /// The plant's quantity (its profile name).
    pub quantity: &'static str,
    /// The DBC signal that carries it (the quantity's name where the profile names none).
    pub signal: String,
    /// The quantity's unit.
    pub unit: &'static str,
    /// Its value in the recorded frame.
    pub recorded: f64,
    /// Its value in the replayed frame.
    pub replayed: f64,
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
    /// The log is the ECU's view of a run (`rollplant ecu --record`): the plant's output
    /// messages marked R, the commands marked T.
    #[error(
        "this is an ECU-side recording (as `rollplant ecu --record` writes it): {outputs_received} \
         frames of the plant's output messages ({output_names}) are marked R (received) and \
         {commands_sent} command frames ({command_names}) T (sent), the opposite of a plant's \
         log; replay needs the plant's log, from `rollplant run --candump FILE` or `rollplant \
         bench --plant-candump FILE`"
    )]
    EcuSide {
        /// Frames of output messages marked R.
        outputs_received: u64,
        /// Frames of command (input) messages marked T.
        commands_sent: u64,
        /// The output messages seen, by name.
        output_names: String,
        /// The command messages seen, by name.
        command_names: String,
    },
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
    without_environment(&mut a);
    without_environment(&mut b);
    // NaN (not carried) on both sides compares equal by bits.
    a.0.iter()
        .zip(&b.0)
        .all(|(x, y)| x.to_bits() == y.to_bits())
}

/// `v` without what the run's machine and surroundings decide ([`ENVIRONMENT`]).
fn without_environment(v: &mut OutputValues) {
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

/// The name of the output message with `id` in `profile`, if it is one.
pub fn output_name(profile: &BusProfile, id: CanId) -> Option<&str> {
    profile
        .outputs()
        .iter()
        .find(|m| m.id() == id)
        .map(|m| m.name())
}

/// The signals that differ between two frames of one output message, decoded with `profile`
/// (what the replay compares: the quantities a run's machine decides, like the overrun count,
/// are left out), their checksums not verified. Empty when the frames are not of one output
/// message, do not decode, or differ only in bits no quantity maps (a counter, a checksum).
pub fn differing_signals(
    profile: &BusProfile,
    recorded: &Frame,
    replayed: &Frame,
) -> Vec<SignalDiff> {
    if recorded.can_id() != replayed.can_id() {
        return Vec::new();
    }
    let Some(map) = profile
        .outputs()
        .iter()
        .find(|m| m.id() == recorded.can_id())
    else {
        return Vec::new();
    };
    // Without the checksum: an edited frame's is wrong, and what it carries still tells.
    let (mut a, mut b) = (OutputValues::default(), OutputValues::default());
    if map.decode_unprotected(recorded, &mut a.0).is_err()
        || map.decode_unprotected(replayed, &mut b.0).is_err()
    {
        return Vec::new();
    }
    without_environment(&mut a);
    without_environment(&mut b);
    let message = map.name();
    Output::ALL
        .iter()
        .filter(|q| a.get(**q).to_bits() != b.get(**q).to_bits())
        .map(|&q| SignalDiff {
            quantity: q.name(),
            signal: profile
                .mappings()
                .iter()
                .find(|(input, m)| !input && m.quantity == q.name() && m.message == message)
                .map_or_else(|| q.name().to_owned(), |(_, m)| m.signal.clone()),
            unit: q.unit(),
            recorded: a.get(q),
            replayed: b.get(q),
        })
        .collect()
}

/// Whether `log` is an ECU's view of a run: more frames of the plant's output messages marked R
/// than T, and more of its command messages marked T than R.
fn ecu_side(profile: &BusProfile, log: &[CandumpLine]) -> Option<ReplayError> {
    let names = |maps: &[MessageMap], dir: Direction| {
        let mut seen: Vec<&str> = Vec::new();
        for m in maps {
            if log
                .iter()
                .any(|r| r.direction == Some(dir) && r.frame.can_id() == m.id())
            {
                seen.push(m.name());
            }
        }
        seen.join(", ")
    };
    let count = |maps: &[MessageMap], dir: Direction| {
        log.iter()
            .filter(|r| r.direction == Some(dir) && maps.iter().any(|m| m.id() == r.frame.can_id()))
            .count() as u64
    };
    let (outputs, inputs) = (profile.outputs(), profile.inputs());
    let outputs_received = count(outputs, Direction::Received);
    let commands_sent = count(inputs, Direction::Transmitted);
    (outputs_received > count(outputs, Direction::Transmitted)
        && commands_sent > count(inputs, Direction::Received))
    .then(|| ReplayError::EcuSide {
        outputs_received,
        commands_sent,
        output_names: names(outputs, Direction::Received),
        command_names: names(inputs, Direction::Transmitted),
    })
}

/// One tick at `at`: compares what the plant sends with `recorded` (each with its log record);
/// `next_record` is the record a frame the log does not have is reported at.
fn step(
    plant: &mut Plant,
    at: u64,
    tick: u64,
    recorded: &[(usize, Frame)],
    next_record: usize,
    report: &mut ReplayReport,
) {
    let mut replayed = Vec::with_capacity(recorded.len());
    plant.tick(at, TickTiming::default(), &mut |f| replayed.push(*f));
    report.ticks += 1;
    for k in 0..recorded.len().max(replayed.len()) {
        let (a, b) = (recorded.get(k).copied(), replayed.get(k).copied());
        report.compared += 1;
        let equal = match (a, b) {
            (Some((_, a)), Some(b)) => same(plant, &a, &b),
            _ => false,
        };
        if !equal {
            report.mismatch_count += 1;
            if report.mismatches.len() < KEEP {
                report.mismatches.push(Mismatch {
                    tick,
                    record: a.map_or(next_record, |(r, _)| r),
                    recorded: a.map(|(_, f)| f),
                    replayed: b,
                });
            }
        }
    }
}

/// Replays `log` into `plant` (set up as the recorded run was) and compares the outputs.
pub fn replay(plant: &mut Plant, log: &[CandumpLine]) -> Result<ReplayReport, ReplayError> {
    if let Some(k) = log.iter().position(|r| r.direction.is_none()) {
        return Err(ReplayError::NoDirection(k + 1));
    }
    // Before the order of times: an ECU's record need not go forward.
    if let Some(e) = ecu_side(plant.profile(), log) {
        return Err(e);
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
    let fault_ctrl = fault_ctrl_free(plant.profile()).then(fault_ctrl_id);
    let mut report = ReplayReport {
        ticks: 0,
        inputs: 0,
        compared: 0,
        mismatches: Vec::new(),
        mismatch_count: 0,
        fault_ctrl_frames: log
            .iter()
            .filter(|r| {
                r.direction == Some(Direction::Received) && Some(r.frame.can_id()) == fault_ctrl
            })
            .count() as u64,
    };
    let period_ns = (plant.settings().dt * 1e9).round() as u64;
    let outputs: Vec<CanId> = plant.profile().outputs().iter().map(|m| m.id()).collect();
    // The log's ticks: runs of records with one time, each with the index of its first record.
    let mut groups: Vec<(u64, usize, &[CandumpLine])> = Vec::new();
    let (mut rest, mut start) = (log, 0);
    while let Some(first) = rest.first() {
        let t = first.timestamp_ns;
        let n = rest.iter().take_while(|r| r.timestamp_ns == t).count();
        let (group, tail) = rest.split_at(n);
        groups.push((t, start, group));
        rest = tail;
        start += n;
    }
    let publishes = |g: &[CandumpLine]| {
        g.iter()
            .any(|r| r.direction == Some(Direction::Transmitted))
    };
    // The last publishing tick (index, time), and the time of the last tick run.
    let mut anchor: Option<(u64, u64)> = None;
    let mut last_ns: Option<u64> = None;
    for (i, &(t, start, group)) in groups.iter().enumerate() {
        let recorded: Vec<(usize, Frame)> = group
            .iter()
            .enumerate()
            .filter(|(_, r)| r.direction == Some(Direction::Transmitted))
            .map(|(k, r)| (start + k, r.frame))
            .collect();
        // Where a frame the log lacks is reported: this group (its first record) for the
        // silent ticks before it, the record after it for this tick.
        let after = (start + group.len()).min(log.len() - 1);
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
                .find(|(_, _, g)| publishes(g))
                .map(|(t, _, _)| *t);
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
            step(plant, at, k, &[], start, &mut report);
            last_ns = Some(at);
        }
        for r in group
            .iter()
            .filter(|r| r.direction == Some(Direction::Received))
        {
            // A frame read on one of the plant's own output IDs was another node's (the run
            // raised BusConflict on it and did not apply it).
            if outputs.contains(&r.frame.can_id()) {
                plant.raise(FaultBits::BUS_CONFLICT);
            } else {
                plant.receive(&r.frame, t);
            }
            report.inputs += 1;
        }
        step(plant, t, tick, &recorded, after, &mut report);
        last_ns = Some(t);
        if !recorded.is_empty() {
            anchor = Some((tick, t));
        }
    }
    Ok(report)
}
