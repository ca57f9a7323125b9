//! An in-process bus, like python-can's `virtual` interface: endpoints opened on the same channel
//! name hear what the others send, not what they send themselves. Frames travel as they are
//! (classic or CAN FD, standard or extended ID); each receiver's [`IdFilter`] picks by [`CanId`](crate::can::CanId).
//!
//! Each endpoint has a bounded receive queue (allocated when it is opened). A sender never waits:
//! when a receiver's queue is full the frame is dropped for that receiver and counted in the
//! receiver's [`Counters::rx_overruns`], as a CAN controller counts an RX overflow, while the
//! sender carries on as on a real bus.
//!
//! A received frame's [`Received::arrival_ns`] is its send time on `CLOCK_MONOTONIC`.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock, Weak};
use std::time::SystemTime;

use crossbeam_channel::{Receiver, Sender, TrySendError};

use super::{
    Counters, Event, IdFilter, Interface, Received, RecvError, SendError, Transport, monotonic_ns,
};
use crate::can::Frame;

/// Receive queue length of an endpoint opened with [`VirtualBus::open`]: one second of a busy
/// 1 kHz bus, well beyond what one loop tick needs.
pub const DEFAULT_QUEUE_LEN: usize = 1024;
pub(super) const DEFAULT_CHANNEL: &str = "default";

struct Peer {
    id: u64,
    filter: IdFilter,
    queue: Sender<Received>,
    overruns: Arc<AtomicU64>,
}

#[derive(Default)]
struct Bus {
    peers: Mutex<Vec<Peer>>,
}

impl Bus {
    fn peers(&self) -> MutexGuard<'_, Vec<Peer>> {
        // A panic elsewhere while holding the lock leaves the list itself intact.
        self.peers.lock().unwrap_or_else(|p| p.into_inner())
    }
}

fn registry() -> MutexGuard<'static, HashMap<String, Weak<Bus>>> {
    static BUSES: OnceLock<Mutex<HashMap<String, Weak<Bus>>>> = OnceLock::new();
    BUSES
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|p| p.into_inner())
}

/// One endpoint on a named in-process bus.
pub struct VirtualBus {
    bus: Arc<Bus>,
    id: u64,
    queue: Receiver<Received>,
    overruns: Arc<AtomicU64>,
    counters: Counters,
    /// Frames sent from here carry the wall clock's times (see [`VirtualBus::untimed`]).
    timed: bool,
}

impl std::fmt::Debug for VirtualBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VirtualBus")
            .field("id", &self.id)
            .finish_non_exhaustive()
    }
}

impl VirtualBus {
    /// Joins bus `channel` (none: the default bus) with a queue of [`DEFAULT_QUEUE_LEN`] frames.
    pub fn open(channel: Option<&str>, filter: &IdFilter) -> Self {
        Self::with_queue_len(channel, filter, DEFAULT_QUEUE_LEN)
    }

    /// Joins bus `channel` with a receive queue of `queue_len` frames (at least 1).
    pub fn with_queue_len(channel: Option<&str>, filter: &IdFilter, queue_len: usize) -> Self {
        static NEXT_ID: AtomicU64 = AtomicU64::new(0);
        let name = channel.unwrap_or(DEFAULT_CHANNEL);
        let bus = {
            let mut reg = registry();
            reg.retain(|_, b| b.strong_count() > 0);
            match reg.get(name).and_then(Weak::upgrade) {
                Some(b) => b,
                None => {
                    let b = Arc::new(Bus::default());
                    reg.insert(name.to_owned(), Arc::downgrade(&b));
                    b
                }
            }
        };
        let id = NEXT_ID.fetch_add(1, Ordering::Relaxed);
        let (tx, rx) = crossbeam_channel::bounded(queue_len.max(1));
        let overruns = Arc::new(AtomicU64::new(0));
        bus.peers().push(Peer {
            id,
            filter: filter.clone(),
            queue: tx,
            overruns: Arc::clone(&overruns),
        });
        Self {
            bus,
            id,
            queue: rx,
            overruns,
            counters: Counters::default(),
            timed: true,
        }
    }

    /// This endpoint's frames go out without times (no receive timestamp, arrival 0): for a
    /// loop on a manual clock (lockstep), where a receiver times a frame by its own tick and
    /// the wall clock means nothing. Reading the clock twice per frame was a few per cent of a
    /// lockstep campaign's time.
    pub fn untimed(mut self) -> Self {
        self.timed = false;
        self
    }
}

impl Drop for VirtualBus {
    fn drop(&mut self) {
        let id = self.id;
        self.bus.peers().retain(|p| p.id != id);
    }
}

impl Transport for VirtualBus {
    fn recv_within(&mut self, _junk_budget: &mut u32) -> Result<Option<Received>, RecvError> {
        // Nothing is skipped here: the filter is applied when a frame is sent.
        match self.queue.try_recv() {
            Ok(r) => {
                self.counters.frames_in += 1;
                Ok(Some(r))
            }
            Err(_) => Ok(None),
        }
    }

    fn send(&mut self, frame: &Frame) -> Result<(), SendError> {
        // Timed when sent: the virtual bus delivers at once, so that is its arrival time.
        let item = Received {
            event: Event::Frame(*frame),
            timestamp: self.timed.then(SystemTime::now),
            arrival_ns: if self.timed { monotonic_ns() } else { 0 },
        };
        for p in self.bus.peers().iter() {
            if p.id == self.id || !p.filter.contains(frame.can_id()) {
                continue;
            }
            if let Err(TrySendError::Full(_)) = p.queue.try_send(item) {
                p.overruns.fetch_add(1, Ordering::Relaxed);
            }
        }
        self.counters.frames_out += 1;
        Ok(())
    }

    fn counters(&self) -> Counters {
        Counters {
            rx_overruns: self.overruns.load(Ordering::Relaxed),
            ..self.counters
        }
    }

    fn interface(&self) -> Interface {
        Interface::Virtual
    }
}
