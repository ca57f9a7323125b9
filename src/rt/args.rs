//! The real-time set-up options shared by `rollplant run` and `rollplant jitter`.

use super::{CpuPin, MonotonicClock, RtOptions};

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
    /// SCHED_FIFO priority.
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
