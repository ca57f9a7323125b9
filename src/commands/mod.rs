//! The commands: one file per `rollplant` command, each with its clap arguments, its wiring of
//! the rooms below, its text output and its exit status. The only room that knows clap, writes
//! files by path (CSV, candump logs, reports) and starts viewers (`live`); `main.rs` parses
//! [`Cli`] and calls [`run()`].

pub mod analyze;
pub mod args;
pub mod bench;
pub mod bus;
pub mod ecu;
pub mod jitter;
mod model;
pub mod recorder;
pub mod replay;
pub mod reproduce;
pub mod road;
pub mod run;
pub mod sidecar;
pub mod simulate;
pub mod test;
mod values;

use anyhow::bail;
use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// The command line.
#[derive(Parser)]
#[command(
    name = "rollplant",
    version,
    about = "Real-time HIL vehicle plant: roll, wheel loads and stabilizer bars"
)]
pub struct Cli {
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands.
#[derive(Subcommand)]
pub enum Command {
    /// Run a steering rule offline, faster than real time, and summarise it.
    Simulate(simulate::SimulateArgs),
    /// The paper's four cases beside its figures, with plots like its Figures 6-11.
    Reproduce(reproduce::ReproduceArgs),
    /// Know the vehicle: its modes, steady-state cornering and closed-form checks.
    Analyze(analyze::AnalyzeArgs),
    /// Run the plant against a CAN bus in real time (Ctrl-C stops it at a tick boundary).
    Run(run::RunArgs),
    /// Replay a log recorded by `run --candump` in lockstep and check the outputs, bit for bit.
    Replay(replay::ReplayArgs),
    /// Measure the real-time loop (model and virtual bus) against cyclictest.
    Jitter(jitter::JitterArgs),
    /// Play the ECU against a running plant: PLANT_CTRL, STEER_CMD along a rule, optionally the
    /// active-bar PID; report the run, the round-trip latency and the loop's timing.
    Ecu(ecu::EcuArgs),
    /// Plant and ECU together (vcan0 if it exists, else the in-process virtual bus).
    Bench(bench::BenchArgs),
    /// Bus profiles: check how a profile maps the plant onto its DBC.
    #[command(subcommand)]
    Bus(bus::BusCommand),
    /// Road files: check each section and the class an ISO 8608 profile measures.
    #[command(subcommand)]
    Road(road::RoadCommand),
    /// Run a test campaign against an ECU: the suite's cases with their injected faults, each
    /// judged on its expectations. Exit status 0 when every case passes, 1 when any fails, 2
    /// when the suite could not run. `rollplant test merge` merges the reports of a campaign's
    /// shards (`--shard K/N`).
    Test(test::TestArgs),
}

/// Runs `command`.
pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Simulate(a) => simulate::command(a),
        Command::Reproduce(a) => reproduce::command(a),
        Command::Analyze(a) => analyze::command(a),
        Command::Run(a) => run::command(a),
        Command::Replay(a) => replay::command(a),
        Command::Jitter(a) => jitter::command(a),
        Command::Ecu(a) => ecu::command(a),
        Command::Bench(a) => bench::command(a),
        Command::Bus(c) => bus::command(c),
        Command::Road(c) => road::command(c),
        Command::Test(a) => test::command(a),
    }
}

/// A run that ended in a rollover: reported (summary, JSON) and then the exit status 3, so that
/// a script tells it from a run that completed (0) and one that could not run (1).
#[derive(Debug, thiserror::Error)]
#[error("rolled over at {0:.3} s")]
struct RolledOver(f64);

/// The exit status of a run that rolled over.
const EXIT_ROLLED_OVER: u8 = 3;

/// A run whose logs could not all be written: it ran to its end and printed its summary, but a
/// log (CSV, candump, MCAP) is incomplete; exit status 4.
#[derive(Debug, thiserror::Error)]
#[error("the run is complete but {0}")]
struct LogIncomplete(String);

/// The exit status of a run with an incomplete log.
const EXIT_LOG_INCOMPLETE: u8 = 4;

/// A campaign that ran and had failing cases: exit status 1.
#[derive(Debug, thiserror::Error)]
#[error("{0} of {1} cases failed")]
struct CasesFailed(usize, usize);

/// A campaign that could not run (bad suite, no bus, ...): exit status 2.
#[derive(Debug, thiserror::Error)]
#[error("the suite could not run")]
struct SuiteNotRun;

/// Shards' reports that could not be merged (`rollplant test merge`): exit status 2.
#[derive(Debug, thiserror::Error)]
#[error("the shards could not be merged")]
struct ShardsNotMerged;

/// The exit status of a campaign that could not run (or whose shards could not be merged).
const EXIT_SUITE_NOT_RUN: u8 = 2;

/// The process's exit status for a command's outcome; an error is printed to stderr first.
pub fn exit_code(outcome: anyhow::Result<()>) -> ExitCode {
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_text(&e));
            if e.downcast_ref::<RolledOver>().is_some() {
                ExitCode::from(EXIT_ROLLED_OVER)
            } else if e.downcast_ref::<LogIncomplete>().is_some() {
                ExitCode::from(EXIT_LOG_INCOMPLETE)
            } else if e.downcast_ref::<SuiteNotRun>().is_some()
                || e.downcast_ref::<ShardsNotMerged>().is_some()
            {
                ExitCode::from(EXIT_SUITE_NOT_RUN)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

/// The error and its causes on one line, each cause once (many messages already quote theirs).
fn error_text(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let cause = cause.to_string();
        if !text.contains(&cause) {
            text = format!("{text}: {cause}");
        }
    }
    text
}

/// A run that did not reach its duration is never a success: the error says whether the plant
/// was lost, and when.
fn incomplete(complete: bool, lost_at_s: Option<f64>) -> anyhow::Result<()> {
    match (complete, lost_at_s) {
        (true, _) => Ok(()),
        (false, Some(t)) => bail!("plant lost at {t:.3} s: the run did not reach its duration"),
        (false, None) => bail!("the run did not reach its duration"),
    }
}
