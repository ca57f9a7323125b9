//! Options several commands share.

use crate::bus::BusProfile;
use crate::bus::profile::ProfileError;
use crate::can::transport::{Endpoint, Interface};
use crate::live::{DEFAULT_FOXGLOVE, LiveOptions};
use crate::rt::{CpuPin, MonotonicClock, RtOptions};
use std::path::PathBuf;

/// The `--bus PROFILE` option, shared by every command that speaks to a bus.
#[derive(Debug, Clone, Default, PartialEq, Eq, clap::Args)]
pub struct BusArgs {
    /// Bus profile (TOML) mapping the plant onto a DBC (default: the compiled-in
    /// hil-config/bus/rollplant.toml on dbc/rollplant.dbc).
    #[arg(long = "bus", value_name = "PROFILE")]
    pub profile: Option<PathBuf>,
}

impl BusArgs {
    /// Loads the profile these options name.
    pub fn load(&self) -> Result<BusProfile, ProfileError> {
        BusProfile::load(self.profile.as_deref())
    }
}

/// The `--config FILE` and `--vehicle FILE` options of the commands that run the plant on a bus
/// (`run`, `bench`), each defaulting to its shipped file.
#[derive(Debug, Clone, Default, PartialEq, Eq, clap::Args)]
pub struct PlantFilesArgs {
    /// Plant settings file (default: the shipped hil-config/plant.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<String>,
    /// Vehicle parameter file (default: the shipped hil-config/vehicle.toml).
    #[arg(long, value_name = "FILE")]
    pub vehicle: Option<String>,
}

/// The `--road FILE` option of every command that drives the car.
#[derive(Debug, Clone, Default, PartialEq, Eq, clap::Args)]
pub struct RoadArgs {
    /// Road under the wheels: a road file (hil-config/roads/*.toml) or a measured road as CSV
    /// `s_m,z_left_m,z_right_m[,mu_left,mu_right]` (default: flat and dry, the paper's road).
    #[arg(long = "road", value_name = "FILE")]
    pub road: Option<String>,
}

impl RoadArgs {
    /// The road these options name, if any.
    pub fn load(&self) -> Result<Option<crate::config::Road>, crate::config::ConfigError> {
        self.road
            .as_deref()
            .map(crate::config::load_road)
            .transpose()
    }

    /// `vehicle` on the road these options name (unchanged without `--road`).
    pub fn apply(&self, vehicle: crate::model::Vehicle) -> anyhow::Result<crate::model::Vehicle> {
        Ok(match self.load()? {
            Some(road) => vehicle.with_road(road.table),
            None => vehicle,
        })
    }
}

/// The `--interface` / `--channel` options, as python-can's tools spell them.
#[derive(Clone, Debug, PartialEq, Eq, clap::Args)]
pub struct TransportArgs {
    /// CAN interface, by python-can's names.
    #[arg(long, value_enum, default_value_t = Interface::Virtual)]
    pub interface: Interface,
    /// Channel: SocketCAN interface (vcan0), multicast group (239.74.163.2) or virtual bus name.
    #[arg(long)]
    pub channel: Option<String>,
}

impl TransportArgs {
    /// The bus these options name.
    pub fn endpoint(&self) -> Endpoint {
        Endpoint {
            interface: self.interface,
            channel: self.channel.clone(),
        }
    }
}

/// Real-time set-up on the command line: each step can be turned off (for example to match
/// cyclictest's settings, or where the system refuses it).
#[derive(Debug, Clone, clap::Args)]
pub struct RtArgs {
    /// CPU to pin the loop (and cyclictest) to; default the last CPU.
    #[arg(long, conflicts_with = "no_affinity")]
    pub cpu: Option<usize>,
    /// Do not pin to a CPU.
    #[arg(long)]
    pub no_affinity: bool,
    /// SCHED_FIFO priority, 1 to 99.
    #[arg(long, default_value_t = 80, value_parser = clap::value_parser!(i32).range(1..=99))]
    pub priority: i32,
    /// Stay SCHED_OTHER instead of SCHED_FIFO.
    #[arg(long)]
    pub no_fifo: bool,
    /// Do not mlockall.
    #[arg(long)]
    pub no_mlock: bool,
    /// Do not hold /dev/cpu_dma_latency at 0 (cyclictest's --laptop).
    #[arg(long, alias = "laptop")]
    pub no_dma_latency: bool,
    /// Do not set the loop thread's timer slack to 1 ns.
    #[arg(long)]
    pub no_timer_slack: bool,
    /// Sleep until this many microseconds before each deadline, then spin (0: sleep all the way).
    #[arg(long, default_value_t = 0)]
    pub spin_us: u64,
}

impl RtArgs {
    /// The set-up these options ask for.
    pub fn options(&self) -> RtOptions {
        RtOptions {
            fifo_priority: (!self.no_fifo).then_some(self.priority),
            lock_memory: !self.no_mlock,
            cpu: match (self.no_affinity, self.cpu) {
                (true, _) => CpuPin::None,
                (false, Some(cpu)) => CpuPin::Cpu(cpu),
                (false, None) => CpuPin::Last,
            },
            hold_dma_latency: !self.no_dma_latency,
            timer_slack_ns: (!self.no_timer_slack).then_some(1),
        }
    }

    /// The loop's clock, with the spin margin asked for.
    pub fn clock(&self) -> MonotonicClock {
        MonotonicClock::with_spin_margin(self.spin_us * 1000)
    }
}

/// Options for watching a run.
#[derive(Debug, Clone, clap::Args)]
pub struct LiveArgs {
    /// Record the run as an MCAP file (topics /vehicle/state, /vehicle/wheels, /vehicle/inputs,
    /// /plant/status, /vehicle/scene, /tf at the sample rate, /can/frames: every frame in and
    /// out).
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
    /// Serve the same topics live over the Foxglove WebSocket protocol on ADDR (HOST:PORT,
    /// default 127.0.0.1:8765); open ws://ADDR in Foxglove.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = DEFAULT_FOXGLOVE)]
    pub foxglove: Option<String>,
    /// Sample rate of the recording and the streams, Hz; it must divide the loop rate.
    #[arg(long, value_name = "HZ", default_value_t = 100.0)]
    pub foxglove_rate: f64,
    /// Send one JSON object per sample over UDP to PlotJuggler's UDP server (JSON parser).
    #[arg(long, value_name = "HOST:PORT")]
    pub plotjuggler: Option<String>,
}

impl LiveArgs {
    /// What these options ask to record or stream.
    pub fn options(&self) -> LiveOptions {
        LiveOptions {
            mcap: self.mcap.clone(),
            foxglove: self.foxglove.clone(),
            rate_hz: self.foxglove_rate,
            plotjuggler: self.plotjuggler.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        t: TransportArgs,
        #[command(flatten)]
        rt: RtArgs,
    }

    fn parse(line: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("x").chain(line.iter().copied()))
    }

    #[test]
    fn clap_accepts_the_python_can_spelling() {
        let cli = parse(&["--interface", "udp_multicast"]).unwrap();
        assert_eq!(cli.t.interface, Interface::UdpMulticast);
        assert_eq!(cli.t.channel, None);
        let cli = parse(&["--interface", "socketcan", "--channel", "vcan0"]).unwrap();
        assert_eq!(cli.t.endpoint().channel.as_deref(), Some("vcan0"));
        assert!(parse(&["--interface", "slcan"]).is_err());
    }

    #[test]
    fn rt_options_map_onto_the_rt_setup() {
        assert_eq!(parse(&[]).unwrap().rt.options(), RtOptions::default());
        let o = parse(&[
            "--no-fifo",
            "--no-mlock",
            "--laptop",
            "--no-affinity",
            "--no-timer-slack",
        ])
        .unwrap()
        .rt
        .options();
        assert_eq!(
            (o.fifo_priority, o.lock_memory, o.hold_dma_latency),
            (None, false, false)
        );
        assert_eq!((o.cpu, o.timer_slack_ns), (CpuPin::None, None));
        assert_eq!(
            parse(&["--cpu", "0"]).unwrap().rt.options().cpu,
            CpuPin::Cpu(0)
        );
    }

    #[test]
    fn bad_rt_options_are_refused() {
        assert!(parse(&["--priority", "0"]).is_err());
        assert!(parse(&["--priority", "100"]).is_err());
        assert!(parse(&["--cpu", "1", "--no-affinity"]).is_err());
    }
}
