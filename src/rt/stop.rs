//! Ctrl-C, SIGTERM and SIGHUP as a stop request that the loop honours at its next tick boundary.
//!
//! `timeout`, systemd and docker stop a process with SIGTERM, a closed terminal sends SIGHUP: each
//! ends a run exactly like Ctrl-C (logs flushed and complete, summary printed, exit status 0).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Installs a handler for SIGINT, SIGTERM and SIGHUP (ctrlc's `termination` feature) that sets
/// the returned flag.
///
/// Pass the flag to [`super::Runner::run`] or [`super::spawn_loop`]: the loop finishes the tick in
/// progress and stops. ctrlc allows one handler per process, so call this once, from `main`.
pub fn stop_on_ctrl_c() -> Result<Arc<AtomicBool>, ctrlc::Error> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))?;
    Ok(stop)
}
