//! `rollplant replay`: a log recorded by `run --candump` replayed in lockstep, the outputs
//! checked bit for bit.

use std::path::PathBuf;

use anyhow::{Context, bail};

use super::args::BusArgs;
use crate::model::BarMode;

/// Options of `rollplant replay`.
#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The candump log (from `rollplant run --candump`).
    #[arg(long, value_name = "FILE")]
    pub log: PathBuf,
    /// Plant settings file the run used (default: the shipped one).
    #[arg(long, value_name = "FILE")]
    pub config: Option<String>,
    /// Vehicle parameter file the run used (default: the shipped one).
    #[arg(long, value_name = "FILE")]
    pub vehicle: Option<String>,
    /// Start speed the run used, km/h.
    #[arg(long, value_name = "V")]
    pub speed_kmh: Option<f64>,
    /// Bar mode the run started with.
    #[arg(long, value_enum)]
    pub bar: Option<BarMode>,
    /// The run took faults over the bus (`run --allow-fault-injection`): replay its
    /// FAULT_CTRL frames too.
    #[arg(long)]
    pub allow_fault_injection: bool,
    /// The bus profile the run used.
    #[command(flatten)]
    pub bus: BusArgs,
}

/// `rollplant replay`.
pub(super) fn command(a: ReplayArgs) -> anyhow::Result<()> {
    let mut plant = crate::config::plant_from(
        std::sync::Arc::new(a.bus.load()?),
        a.config.as_deref(),
        a.vehicle.as_deref(),
        a.speed_kmh,
        a.bar,
    )?;
    if a.allow_fault_injection {
        plant.allow_fault_injection().map_err(anyhow::Error::msg)?;
    }
    let file =
        std::fs::File::open(&a.log).with_context(|| format!("cannot open {}", a.log.display()))?;
    let log = crate::can::candump::read_log(std::io::BufReader::new(file))?;
    let r = crate::plant::replay(&mut plant, &log)?;
    println!(
        "replayed {} ticks, {} input frames; {} output frames compared, {} differ",
        r.ticks, r.inputs, r.compared, r.mismatch_count
    );
    for (tick, recorded, replayed) in &r.mismatches {
        println!("  tick {tick}: recorded {recorded:?}, replayed {replayed:?}");
    }
    if r.mismatch_count > 0 {
        bail!("the replay does not reproduce the recorded outputs");
    }
    Ok(())
}
