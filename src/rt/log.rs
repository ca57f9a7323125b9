//! Hand-off of log records from the loop to a background thread over a bounded channel.
//!
//! The loop side only ever calls `try_send`: a full channel drops the record and counts it, so a
//! slow disk or terminal can never stall a tick. Records are plain `Copy` structs; formatting and
//! I/O happen on the logging thread.
//!
//! The logging thread polls instead of blocking in `recv`: a receiver parked in `recv` makes every
//! `try_send` wake it with a futex system call from the loop thread, while a polled channel makes
//! `try_send` a plain write into preallocated memory.

use crossbeam_channel::{Sender, TryRecvError, TrySendError};
use std::thread::JoinHandle;
use std::time::Duration;

use super::RtError;

/// The loop's end of the logging channel.
#[derive(Debug)]
pub struct LogSink<R> {
    tx: Option<Sender<R>>,
    sent: u64,
    dropped: u64,
}

impl<R> LogSink<R> {
    /// A sink with no consumer: every record is counted as dropped.
    pub fn none() -> Self {
        Self {
            tx: None,
            sent: 0,
            dropped: 0,
        }
    }

    /// Queues `record` without blocking; returns false (and counts a drop) when the channel is
    /// full or the consumer is gone.
    pub fn send(&mut self, record: R) -> bool {
        let accepted = match &self.tx {
            Some(tx) => match tx.try_send(record) {
                Ok(()) => true,
                Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => false,
            },
            None => false,
        };
        if accepted {
            self.sent += 1;
        } else {
            self.dropped += 1;
        }
        accepted
    }

    /// Records accepted by the channel.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Records dropped because the channel was full or closed.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// The logging thread; it ends once every [`LogSink`] feeding it has been dropped.
#[derive(Debug)]
pub struct LogThread {
    handle: JoinHandle<u64>,
}

impl LogThread {
    /// Waits until the channel is drained and closed; returns the number of records consumed.
    pub fn join(self) -> Result<u64, RtError> {
        self.handle
            .join()
            .map_err(|_| RtError::LoopThread("the logging thread panicked".into()))
    }
}

/// Starts a logging thread that passes each record to `consume`, fed by a channel of `capacity`
/// records allocated here, before the loop starts. The thread drains the channel, then sleeps for
/// `poll` when it is empty; `capacity` must cover the records of at least one `poll` interval.
pub fn spawn_logger<R, F>(
    capacity: usize,
    poll: Duration,
    mut consume: F,
) -> Result<(LogSink<R>, LogThread), RtError>
where
    R: Copy + Send + 'static,
    F: FnMut(R) + Send + 'static,
{
    let (tx, rx) = crossbeam_channel::bounded(capacity.max(1));
    let handle = std::thread::Builder::new()
        .name("rt-log".into())
        .spawn(move || {
            let mut consumed = 0u64;
            loop {
                match rx.try_recv() {
                    Ok(record) => {
                        consume(record);
                        consumed += 1;
                    }
                    Err(TryRecvError::Empty) => std::thread::sleep(poll),
                    Err(TryRecvError::Disconnected) => return consumed,
                }
            }
        })
        .map_err(|source| RtError::Spawn {
            what: "logging",
            source,
        })?;
    let sink = LogSink {
        tx: Some(tx),
        sent: 0,
        dropped: 0,
    };
    Ok((sink, LogThread { handle }))
}
