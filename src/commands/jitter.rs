//! `rollplant jitter`: the real-time loop (model and virtual bus) measured against cyclictest.

pub use crate::tools::jitter::JitterArgs;

/// `rollplant jitter`.
pub(super) fn command(a: JitterArgs) -> anyhow::Result<()> {
    let stop = crate::rt::stop_on_ctrl_c()?;
    crate::tools::jitter::run(&a, crate::tools::virtual_bench_workload()?, stop)?;
    Ok(())
}
