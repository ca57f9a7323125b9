//! `rollplant jitter`: the real-time loop (model and virtual bus) measured against cyclictest.

use std::path::PathBuf;

use super::args::RtArgs;
use crate::tools::jitter::JitterSettings;

/// Options of `rollplant jitter`.
#[derive(Debug, Clone, clap::Args)]
pub struct JitterArgs {
    /// Length of each loop run (and of each cyclictest run), in seconds. With --vs-cyclictest
    /// the command runs 2 x --pairs of them: about 6 x this with the default 3 pairs.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    pub seconds: f64,
    /// Loop period in microseconds (at least 1).
    #[arg(long, default_value_t = 1000, value_name = "US", value_parser = clap::value_parser!(u64).range(1..))]
    pub period_us: u64,
    /// Real-time set-up.
    #[command(flatten)]
    pub rt: RtArgs,
    /// Do not send a per-tick record to the logging thread (to see what logging costs).
    #[arg(long)]
    pub no_log: bool,
    /// Print one JSON object instead of the text report.
    #[arg(long)]
    pub json: bool,
    /// Also write the histograms to this SVG file.
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Compare with cyclictest under matched settings, run alternately with the loop.
    #[arg(long)]
    pub vs_cyclictest: bool,
    /// Loop/cyclictest pairs with --vs-cyclictest (at least 3: the order flips every pair, so a
    /// load that grows or fades during the sitting hits both alike).
    #[arg(long, default_value_t = 3, value_name = "N", value_parser = clap::value_parser!(u32).range(3..))]
    pub pairs: u32,
    /// The cyclictest program.
    #[arg(long, default_value = "cyclictest")]
    pub cyclictest: String,
}

impl JitterArgs {
    /// What these options ask to measure.
    pub fn settings(&self) -> JitterSettings {
        JitterSettings {
            seconds: self.seconds,
            period_us: self.period_us,
            rt: self.rt.options(),
            clock: self.rt.clock(),
            log_ticks: !self.no_log,
            json: self.json,
            svg: self.svg.clone(),
            vs_cyclictest: self.vs_cyclictest,
            pairs: self.pairs,
            cyclictest: self.cyclictest.clone(),
        }
    }
}

/// `rollplant jitter`.
pub(super) fn command(a: JitterArgs) -> anyhow::Result<()> {
    let stop = crate::rt::stop_on_ctrl_c()?;
    crate::tools::jitter::run(&a.settings(), crate::tools::virtual_bench_workload()?, stop)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: JitterArgs,
    }

    fn parse(line: &[&str]) -> Result<JitterArgs, clap::Error> {
        Cli::try_parse_from(std::iter::once("jitter").chain(line.iter().copied())).map(|c| c.args)
    }

    #[test]
    fn bad_arguments_are_refused_clearly() {
        assert!(parse(&["--period-us", "0"]).is_err());
        assert!(parse(&["--pairs", "2"]).is_err(), "at least three pairs");
        let s = parse(&["--seconds", "0.5", "--no-log", "--no-fifo"])
            .unwrap()
            .settings();
        assert_eq!(
            (s.seconds, s.log_ticks, s.rt.fifo_priority),
            (0.5, false, None)
        );
    }
}
