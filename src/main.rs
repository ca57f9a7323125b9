//! The rollplant command line: parses arguments and hands each subcommand to the library.

use clap::{Parser, Subcommand};
use rollplant::rt;

#[derive(Parser)]
#[command(version, about = "Real-time hardware-in-the-loop vehicle plant")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Measure the real-time loop's release lateness, period jitter and step time.
    Jitter(rt::jitter::JitterArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Jitter(args) => {
            let stop = rt::stop_on_ctrl_c()?;
            rt::jitter::run(&args, rt::jitter::stand_in_workload(), stop)?;
        }
    }
    Ok(())
}
