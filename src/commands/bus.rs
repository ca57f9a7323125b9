//! `rollplant bus`: bus profiles, checked against their DBC; the quantities a profile can map.

use std::path::PathBuf;

use clap::Subcommand;

/// The `rollplant bus` commands.
#[derive(Subcommand)]
pub enum BusCommand {
    /// Load a bus profile and its DBC and print, for each mapped quantity, message, ID,
    /// signal, byte order, range, resolution and period; fail on what a run would trip over.
    Check {
        /// The profile (TOML), e.g. hil-config/bus/rollplant.toml.
        profile: PathBuf,
    },
    /// List the quantities a profile can map (with their numbers, FAULT_CTRL's Target for the
    /// signal faults) and the fault kinds (with FAULT_CTRL's Kind codes).
    Quantities,
}

/// `rollplant bus check` and `rollplant bus quantities`.
pub(super) fn command(c: BusCommand) -> anyhow::Result<()> {
    match c {
        BusCommand::Check { profile } => {
            let p = crate::bus::BusProfile::load(Some(&profile))?;
            print!("{}", p.report());
        }
        BusCommand::Quantities => print!("{}", crate::plant::fault_ctrl::catalogue_text()),
    }
    Ok(())
}
