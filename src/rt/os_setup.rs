//! Best-effort real-time set-up of the loop thread: each step reports what it did, and a refusal
//! (EPERM in a container, a missing device file) is a warning, never a failure.

use std::fmt;
use std::fs::File;
use std::io::{self, Write};

use nix::sched::{CpuSet, sched_getaffinity, sched_setaffinity};
use nix::sys::mman::{MlockAllFlags, mlockall};
use nix::sys::prctl::set_timerslack;
use nix::unistd::Pid;

/// Which CPU to pin the loop thread to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CpuPin {
    /// Leave the affinity as inherited.
    None,
    /// The highest-numbered CPU this process may run on (the kernel tends to put less there).
    Last,
    /// This CPU.
    Cpu(usize),
}

impl CpuPin {
    /// The CPU this choice names on this machine, if any (`Last` resolved against the process's
    /// allowed CPUs).
    pub fn resolve(self) -> Option<usize> {
        match self {
            CpuPin::None => None,
            CpuPin::Cpu(cpu) => Some(cpu),
            CpuPin::Last => allowed_cpus().ok()?.last().copied(),
        }
    }
}

/// The real-time set-up to attempt. Each step can be turned off, e.g. to match a cyclictest run
/// with `--laptop` or without `-m`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RtOptions {
    /// SCHED_FIFO priority (1-99), or `None` to stay SCHED_OTHER. Default 80, as cyclictest runs.
    pub fifo_priority: Option<i32>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`, so no page fault can stall a tick. Default on.
    pub lock_memory: bool,
    /// CPU affinity. Default [`CpuPin::Last`].
    pub cpu: CpuPin,
    /// Hold `/dev/cpu_dma_latency` at 0 while the loop runs, keeping the CPU out of deep idle
    /// states. Default on.
    pub hold_dma_latency: bool,
    /// `PR_SET_TIMERSLACK` in ns for the loop thread (SCHED_OTHER threads get 50 us otherwise;
    /// SCHED_FIFO threads already get 0). Default `Some(1)`.
    pub timer_slack_ns: Option<u64>,
}

impl Default for RtOptions {
    fn default() -> Self {
        Self {
            fifo_priority: Some(80),
            lock_memory: true,
            cpu: CpuPin::Last,
            hold_dma_latency: true,
            timer_slack_ns: Some(1),
        }
    }
}

/// How one set-up step went.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StepOutcome {
    /// Done, with what was set.
    Applied(String),
    /// The system refused; the loop runs without it.
    Refused(String),
    /// Turned off by the options.
    Off,
}

/// One set-up step and its outcome.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SetupStep {
    /// What the step does, e.g. "SCHED_FIFO".
    pub name: &'static str,
    /// How it went.
    pub outcome: StepOutcome,
}

/// The outcome of every set-up step, in the order attempted.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SetupReport {
    /// The steps.
    pub steps: Vec<SetupStep>,
}

impl SetupReport {
    /// Whether any step was refused.
    pub fn has_refusals(&self) -> bool {
        self.steps
            .iter()
            .any(|s| matches!(s.outcome, StepOutcome::Refused(_)))
    }

    fn push(&mut self, name: &'static str, outcome: StepOutcome) {
        self.steps.push(SetupStep { name, outcome });
    }
}

impl fmt::Display for SetupReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for step in &self.steps {
            match &step.outcome {
                StepOutcome::Applied(what) => {
                    writeln!(f, "rt setup: {:<16} ok: {what}", step.name)?
                }
                StepOutcome::Refused(why) => {
                    writeln!(f, "rt setup: {:<16} WARNING, refused: {why}", step.name)?
                }
                StepOutcome::Off => writeln!(f, "rt setup: {:<16} off", step.name)?,
            }
        }
        Ok(())
    }
}

/// What must stay alive while the loop runs: the `/dev/cpu_dma_latency` request lasts as long as
/// the file is open.
#[derive(Debug, Default)]
pub struct RtGuard {
    _dma_latency: Option<File>,
}

const DMA_LATENCY_PATH: &str = "/dev/cpu_dma_latency";

/// Applies `options` to the calling thread (affinity, priority, timer slack) and the process
/// (memory lock, cpu_dma_latency). Call it on the loop thread before the first tick.
pub fn apply_rt_setup(options: &RtOptions) -> (SetupReport, RtGuard) {
    let mut report = SetupReport::default();
    report.push("CPU affinity", pin(options.cpu));
    report.push("SCHED_FIFO", fifo(options.fifo_priority));
    report.push("mlockall", lock_memory(options.lock_memory));
    report.push("timer slack", timer_slack(options.timer_slack_ns));
    let (outcome, dma) = hold_dma_latency(options.hold_dma_latency);
    report.push("cpu_dma_latency", outcome);
    (report, RtGuard { _dma_latency: dma })
}

/// The CPUs this process may run on.
fn allowed_cpus() -> nix::Result<Vec<usize>> {
    let set = sched_getaffinity(Pid::from_raw(0))?;
    Ok((0..CpuSet::count())
        .filter(|&c| set.is_set(c).unwrap_or(false))
        .collect())
}

fn pin(choice: CpuPin) -> StepOutcome {
    let allowed = match allowed_cpus() {
        Ok(cpus) => cpus,
        Err(e) => return StepOutcome::Refused(format!("sched_getaffinity: {e}")),
    };
    let cpu = match choice {
        CpuPin::None => return StepOutcome::Off,
        CpuPin::Last => match allowed.last() {
            Some(&cpu) => cpu,
            None => return StepOutcome::Refused("no CPU is allowed".into()),
        },
        CpuPin::Cpu(cpu) => cpu,
    };
    if !allowed.contains(&cpu) {
        return StepOutcome::Refused(format!(
            "CPU {cpu} is not among the allowed CPUs {allowed:?}"
        ));
    }
    let mut set = CpuSet::new();
    let pinned = set
        .set(cpu)
        .and_then(|()| sched_setaffinity(Pid::from_raw(0), &set));
    match pinned {
        Ok(()) => StepOutcome::Applied(format!("pinned to CPU {cpu}")),
        Err(e) => StepOutcome::Refused(format!("sched_setaffinity: {e}")),
    }
}

fn fifo(priority: Option<i32>) -> StepOutcome {
    let Some(priority) = priority else {
        return StepOutcome::Off;
    };
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // nix has no pthread_setschedparam (only process-wide calls), so this one stays libc.
    // SAFETY: `param` is a valid sched_param and pthread_self() is the calling thread.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if rc == 0 {
        StepOutcome::Applied(format!("priority {priority}"))
    } else {
        StepOutcome::Refused(format!(
            "pthread_setschedparam(SCHED_FIFO, {priority}): {}",
            io::Error::from_raw_os_error(rc)
        ))
    }
}

fn lock_memory(on: bool) -> StepOutcome {
    if !on {
        return StepOutcome::Off;
    }
    match mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE) {
        Ok(()) => StepOutcome::Applied("MCL_CURRENT | MCL_FUTURE".into()),
        Err(e) => StepOutcome::Refused(format!("mlockall: {e}")),
    }
}

fn timer_slack(slack_ns: Option<u64>) -> StepOutcome {
    let Some(slack_ns) = slack_ns else {
        return StepOutcome::Off;
    };
    match set_timerslack(slack_ns) {
        Ok(()) => StepOutcome::Applied(format!("{slack_ns} ns")),
        Err(e) => StepOutcome::Refused(format!("prctl(PR_SET_TIMERSLACK): {e}")),
    }
}

fn hold_dma_latency(on: bool) -> (StepOutcome, Option<File>) {
    if !on {
        return (StepOutcome::Off, None);
    }
    let opened = std::fs::OpenOptions::new()
        .write(true)
        .open(DMA_LATENCY_PATH)
        .and_then(|mut f| f.write_all(&0i32.to_ne_bytes()).map(|()| f));
    match opened {
        Ok(file) => (
            StepOutcome::Applied(format!("{DMA_LATENCY_PATH} held at 0 us")),
            Some(file),
        ),
        Err(e) => (
            StepOutcome::Refused(format!("{DMA_LATENCY_PATH}: {e}")),
            None,
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_step_off_touches_nothing() {
        let options = RtOptions {
            fifo_priority: None,
            lock_memory: false,
            cpu: CpuPin::None,
            hold_dma_latency: false,
            timer_slack_ns: None,
        };
        let (report, _guard) = apply_rt_setup(&options);
        assert_eq!(report.steps.len(), 5);
        assert!(report.steps.iter().all(|s| s.outcome == StepOutcome::Off));
    }

    #[test]
    fn an_impossible_request_is_a_warning_not_a_failure() {
        let options = RtOptions {
            cpu: CpuPin::Cpu(CpuSet::count() + 5),
            fifo_priority: Some(1000),
            lock_memory: false,
            hold_dma_latency: false,
            timer_slack_ns: None,
        };
        let (report, _guard) = apply_rt_setup(&options);
        assert!(report.has_refusals());
        let text = report.to_string();
        assert!(
            text.contains("CPU affinity") && text.contains("WARNING"),
            "{text}"
        );
        assert!(
            matches!(report.steps[1].outcome, StepOutcome::Refused(_)),
            "{text}"
        );
    }

    #[test]
    fn allowed_cpus_is_not_empty() {
        assert!(!allowed_cpus().unwrap().is_empty());
    }
}
