//! `rollplant bus`: bus profiles, checked against their DBC; the quantities a profile can map.

use std::path::PathBuf;

use clap::Subcommand;

use crate::can::bus_load::Bitrate;

/// The `rollplant bus` commands.
#[derive(Subcommand)]
pub enum BusCommand {
    /// Load a bus profile and its DBC and print, for each mapped quantity, message, ID,
    /// signal, byte order, range, resolution and period; fail on what a run would trip over.
    Check {
        /// The profile (TOML), e.g. hil-config/bus/rollplant.toml.
        profile: PathBuf,
        /// Also print the worst-case bus load of the mapped messages at this nominal bit rate,
        /// bit/s (10 kbit/s to 1 Mbit/s; e.g. 500000), and warn above 70 %.
        #[arg(long, value_name = "BIT/S")]
        bitrate: Option<f64>,
        /// The CAN FD data phase's bit rate, bit/s, for FD frames with the bit-rate switch
        /// (up to 8 Mbit/s, at least --bitrate; default: --bitrate).
        #[arg(long, value_name = "BIT/S", requires = "bitrate")]
        data_bitrate: Option<f64>,
    },
    /// List the quantities a profile can map (with their numbers, FAULT_CTRL's Target for the
    /// signal faults) and the fault kinds (with FAULT_CTRL's Kind codes).
    Quantities,
}

/// `rollplant bus check` and `rollplant bus quantities`.
pub(super) fn command(c: BusCommand) -> anyhow::Result<()> {
    match c {
        BusCommand::Check {
            profile,
            bitrate,
            data_bitrate,
        } => {
            let p = crate::bus::BusProfile::load(Some(&profile))?;
            print!("{}", p.report());
            if let Some(nominal) = bitrate {
                if !(10e3..=1e6).contains(&nominal) {
                    anyhow::bail!("--bitrate {nominal} bit/s is outside [10000, 1000000] bit/s");
                }
                if let Some(d) = data_bitrate
                    && !(nominal..=8e6).contains(&d)
                {
                    anyhow::bail!(
                        "--data-bitrate {d} bit/s is outside [{nominal}, 8000000] bit/s (at \
                         least --bitrate)"
                    );
                }
                let rate = Bitrate {
                    nominal_bps: nominal,
                    data_bps: data_bitrate,
                };
                print!("{}", p.load_report(&rate));
            }
        }
        BusCommand::Quantities => print!("{}", crate::plant::fault_ctrl::catalogue_text()),
    }
    Ok(())
}
