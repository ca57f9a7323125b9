//! Errors of the real-time machinery.

use std::path::PathBuf;

/// What went wrong setting up or reporting on the loop.
#[derive(Debug, thiserror::Error)]
pub enum RtError {
    /// A period of zero cannot define a schedule.
    #[error("the loop period must be at least 1 ns")]
    ZeroPeriod,
    /// The histogram bounds were rejected.
    #[error("cannot create a histogram up to {highest_ns} ns: {reason}")]
    Histogram {
        /// The requested highest trackable value.
        highest_ns: u64,
        /// The library's reason.
        reason: String,
    },
    /// The loop or logging thread could not be started.
    #[error("cannot start the {what} thread: {source}")]
    Spawn {
        /// Which thread.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The loop thread panicked or ended before reporting its set-up.
    #[error("the loop thread ended unexpectedly: {0}")]
    LoopThread(String),
    /// cyclictest could not be run or its output not understood.
    #[error("cyclictest: {0}")]
    Cyclictest(String),
    /// The SVG file could not be drawn or written.
    #[error("cannot write the SVG histogram {path}: {reason}")]
    Svg {
        /// The output file.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
}
