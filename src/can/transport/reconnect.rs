//! A transport that survives the loss of its interface: [`Reconnecting`] wraps a SocketCAN or
//! `udp_multicast` endpoint and, when the interface disappears (ENODEV, ENXIO), goes down
//! (ENETDOWN), loses its route (ENETUNREACH, EADDRNOTAVAIL) or the controller reports bus-off
//! (a SocketCAN error frame with `CAN_ERR_BUSOFF`), hands the dead endpoint to a helper thread, which
//! drops it and opens a new one every [`RETRY`] until that works, then hands it back through a
//! channel.
//!
//! The loop thread never waits: while the bus is lost, [`Transport::recv`] looks once at the
//! helper's channel and returns `Ok(None)`, and [`Transport::send`] drops the frame, counts it in
//! [`Outages::frames_not_sent`] and returns [`SendError::Io`] with ENETDOWN. Nothing on the loop
//! side allocates (the channels are bounded and preallocated; `io::Error::from_raw_os_error`
//! holds the errno inline); opening, and freeing the dead endpoint, happen on the helper thread.
//! [`Transport::lost`] says whether the bus is lost now (the plant raises BusLost while it is),
//! [`Transport::outages`] counts the outages and their lengths, and [`Transport::counters`] adds
//! up every endpoint's counters.

use std::io;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};

use super::{
    Counters, ErrorKind, Event, IdFilter, Interface, OpenError, Received, RecvError, SendError,
    SocketCan, Transport, UdpMulticast,
};
use crate::can::Frame;

/// How often the helper thread tries to open the interface again while it is lost.
pub const RETRY: Duration = Duration::from_millis(100);

/// Opens a new endpoint; called on the helper thread only.
pub type Opener = Box<dyn FnMut() -> Result<Box<dyn Transport>, OpenError> + Send>;

/// Takes the helper thread's reports (bus lost and why, back after how long); called on the
/// helper thread only, never on the loop's.
pub type Reporter = Box<dyn FnMut(&str) + Send>;

/// Why the bus was lost.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Cause {
    /// A receive or send call failed with this errno.
    Errno(i32),
    /// The controller reported bus-off.
    BusOff,
}

impl std::fmt::Display for Cause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Cause::Errno(e) => write!(f, "{}", io::Error::from_raw_os_error(*e)),
            Cause::BusOff => f.write_str("the controller went bus-off"),
        }
    }
}

type Dead = (Box<dyn Transport>, Cause);

/// How many outages [`Outages::spans`] keeps: the first ones (every outage is counted).
pub const SPANS_KEPT: usize = 8;

/// One outage: when the loop found the bus lost and when it had it back, on the wall clock, so
/// that a test or a bench log can match it to what happened to the interface.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct OutageSpan {
    /// When a receive or send found the bus lost, s since the Unix epoch.
    pub lost_at_s: f64,
    /// When the loop took the reopened endpoint, s since the Unix epoch; `None` while lost.
    pub back_at_s: Option<f64>,
    /// Why: `bus-off`, or the errno (`ENODEV`, `ENXIO`, `ENETDOWN`, `ENETUNREACH`,
    /// `EADDRNOTAVAIL`).
    pub cause: &'static str,
}

/// The outages of a reconnecting transport.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Outages {
    /// Times the bus was lost (the last one may still be going on).
    pub count: u64,
    /// The first [`SPANS_KEPT`] outages, in order (a list of the kept ones in JSON).
    #[serde(serialize_with = "kept_spans")]
    pub spans: [Option<OutageSpan>; SPANS_KEPT],
    /// Their total length, s (an ongoing one up to now).
    pub total_s: f64,
    /// The longest, s.
    pub longest_s: f64,
    /// The bus is lost now.
    pub ongoing: bool,
    /// Frames dropped because the bus was lost when they were due.
    pub frames_not_sent: u64,
    /// Attempts to open it again that failed.
    pub reopen_failures: u64,
}

impl Outages {
    /// One line for a summary.
    pub fn text(&self) -> String {
        format!(
            "{} (total {:.3} s, longest {:.3} s{}; {} frames not sent, {} failed re-opens)",
            self.count,
            self.total_s,
            self.longest_s,
            if self.ongoing {
                ", lost at the end"
            } else {
                ""
            },
            self.frames_not_sent,
            self.reopen_failures,
        )
    }
}

fn kept_spans<S: serde::Serializer>(
    spans: &[Option<OutageSpan>; SPANS_KEPT],
    s: S,
) -> Result<S::Ok, S::Error> {
    s.collect_seq(spans.iter().flatten())
}

/// Seconds since the Unix epoch now (the loop reads the vDSO clock; nothing allocates).
fn wall_clock_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

impl Cause {
    fn name(self) -> &'static str {
        match self {
            Cause::BusOff => "bus-off",
            Cause::Errno(libc::ENODEV) => "ENODEV",
            Cause::Errno(libc::ENXIO) => "ENXIO",
            Cause::Errno(libc::ENETDOWN) => "ENETDOWN",
            Cause::Errno(libc::ENETUNREACH) => "ENETUNREACH",
            Cause::Errno(libc::EADDRNOTAVAIL) => "EADDRNOTAVAIL",
            Cause::Errno(_) => "other errno",
        }
    }
}

/// Whether an OS error means the interface is gone, down or unreachable (as opposed to a full
/// queue or a bad frame).
pub fn is_lost(e: &io::Error) -> bool {
    matches!(
        e.raw_os_error(),
        Some(libc::ENODEV | libc::ENXIO | libc::ENETDOWN | libc::ENETUNREACH | libc::EADDRNOTAVAIL)
    )
}

/// A transport that reopens its interface when it is lost; see the module doc.
pub struct Reconnecting {
    inner: Option<Box<dyn Transport>>,
    interface: Interface,
    /// Dead endpoints, to the helper (which drops them and starts reopening). `None` only in
    /// `drop`.
    dead: Option<Sender<Dead>>,
    /// New endpoints, from the helper.
    fresh: Receiver<Box<dyn Transport>>,
    helper: Option<JoinHandle<()>>,
    /// The counters of the endpoints that were lost.
    base: Counters,
    lost_since: Option<Instant>,
    count: u64,
    total: Duration,
    longest: Duration,
    frames_not_sent: u64,
    reopen_failures: Arc<AtomicU64>,
    spans: [Option<OutageSpan>; SPANS_KEPT],
}

impl std::fmt::Debug for Reconnecting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reconnecting")
            .field("interface", &self.interface)
            .field("lost", &self.lost_since.is_some())
            .finish_non_exhaustive()
    }
}

impl Reconnecting {
    /// Wraps `first`; when it is lost, the helper thread calls `open` every `retry` until it
    /// gives a new endpoint.
    pub fn new(first: Box<dyn Transport>, open: Opener, retry: Duration) -> io::Result<Self> {
        Self::reporting(first, open, retry, None)
    }

    /// Like [`Reconnecting::new`], and the helper thread tells `report` when the bus is lost
    /// (why, and why the first attempt to reopen failed) and when it is back.
    pub fn reporting(
        first: Box<dyn Transport>,
        open: Opener,
        retry: Duration,
        report: Option<Reporter>,
    ) -> io::Result<Self> {
        let interface = first.interface();
        let (dead_tx, dead_rx) = crossbeam_channel::bounded::<Dead>(1);
        let (fresh_tx, fresh_rx) = crossbeam_channel::bounded::<Box<dyn Transport>>(1);
        let reopen_failures = Arc::new(AtomicU64::new(0));
        let failures = Arc::clone(&reopen_failures);
        let helper = std::thread::Builder::new()
            .name("bus-reopen".into())
            .spawn(move || helper(open, retry, report, &dead_rx, &fresh_tx, &failures))?;
        Ok(Self {
            inner: Some(first),
            interface,
            dead: Some(dead_tx),
            fresh: fresh_rx,
            helper: Some(helper),
            base: Counters::default(),
            lost_since: None,
            count: 0,
            total: Duration::ZERO,
            longest: Duration::ZERO,
            frames_not_sent: 0,
            reopen_failures,
            spans: [None; SPANS_KEPT],
        })
    }

    /// The bus is lost: the endpoint goes to the helper, and the outage starts now.
    fn lose(&mut self, cause: Cause) {
        let Some(t) = self.inner.take() else {
            return;
        };
        add(&mut self.base, t.counters());
        self.lost_since = Some(Instant::now());
        if let Some(span) = self.spans.get_mut(self.count as usize) {
            *span = Some(OutageSpan {
                lost_at_s: wall_clock_s(),
                back_at_s: None,
                cause: cause.name(),
            });
        }
        self.count += 1;
        if let Some(dead) = &self.dead {
            // Capacity 1 and at most one dead endpoint in flight (the next one can only die
            // after the helper handed over its replacement); if the helper is gone the endpoint
            // comes back here and is dropped (freed, not allocated).
            let _ = dead.try_send((t, cause));
        }
    }

    /// Takes a new endpoint from the helper, if it has one: the outage ends.
    fn poll_fresh(&mut self) {
        if self.inner.is_some() {
            return;
        }
        if let Ok(t) = self.fresh.try_recv() {
            if let Some(since) = self.lost_since.take() {
                let d = since.elapsed();
                self.total += d;
                self.longest = self.longest.max(d);
            }
            if let Some(Some(span)) = self.spans.get_mut(self.count as usize - 1) {
                span.back_at_s = Some(wall_clock_s());
            }
            self.inner = Some(t);
        }
    }
}

fn helper(
    mut open: Opener,
    retry: Duration,
    mut report: Option<Reporter>,
    dead: &Receiver<Dead>,
    fresh: &Sender<Box<dyn Transport>>,
    failures: &AtomicU64,
) {
    let mut say = |text: &str| {
        if let Some(r) = &mut report {
            r(text)
        }
    };
    while let Ok((t, cause)) = dead.recv() {
        let since = Instant::now();
        drop(t);
        say(&format!(
            "bus lost ({cause}): BusLost raised, reopening every {} ms",
            retry.as_millis()
        ));
        let mut attempts = 0u64;
        loop {
            match dead.recv_timeout(retry) {
                Err(RecvTimeoutError::Timeout) => {}
                // The wrapper is gone; an endpoint arriving here while one is being reopened
                // cannot happen (the loop has none to lose), but is dropped all the same.
                Err(RecvTimeoutError::Disconnected) => return,
                Ok(t) => drop(t),
            }
            attempts += 1;
            match open() {
                Ok(t) => {
                    if fresh.send(t).is_err() {
                        return;
                    }
                    say(&format!(
                        "bus back after {:.3} s ({attempts} attempts to reopen)",
                        since.elapsed().as_secs_f64()
                    ));
                    break;
                }
                Err(e) => {
                    if attempts == 1 {
                        say(&format!("cannot reopen yet: {e}"));
                    }
                    failures.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }
}

impl Drop for Reconnecting {
    fn drop(&mut self) {
        // The helper notices the closed channel within one retry period (or at once when
        // idle) and ends.
        drop(self.dead.take());
        if let Some(h) = self.helper.take() {
            let _ = h.join();
        }
    }
}

impl Transport for Reconnecting {
    fn recv_within(&mut self, junk_budget: &mut u32) -> Result<Option<Received>, RecvError> {
        self.poll_fresh();
        let Some(t) = self.inner.as_mut() else {
            return Ok(None);
        };
        match t.recv_within(junk_budget) {
            Err(RecvError(e)) if is_lost(&e) => {
                self.lose(Cause::Errno(e.raw_os_error().unwrap_or(0)));
                Ok(None)
            }
            Ok(Some(r)) => {
                // Only the kernel's error frames come from our own controller; an error frame
                // on udp_multicast is another node's report about its own.
                if let Event::Error(e) = r.event
                    && e.is(ErrorKind::BusOff)
                    && self.interface == Interface::Socketcan
                {
                    self.lose(Cause::BusOff);
                }
                Ok(Some(r))
            }
            other => other,
        }
    }

    fn send(&mut self, frame: &Frame) -> Result<(), SendError> {
        self.poll_fresh();
        let Some(t) = self.inner.as_mut() else {
            self.frames_not_sent += 1;
            return Err(SendError::Io(io::Error::from_raw_os_error(libc::ENETDOWN)));
        };
        match t.send(frame) {
            Err(SendError::Io(e)) if is_lost(&e) => {
                self.lose(Cause::Errno(e.raw_os_error().unwrap_or(0)));
                self.frames_not_sent += 1;
                Err(SendError::Io(e))
            }
            other => other,
        }
    }

    fn counters(&self) -> Counters {
        let mut c = self.base;
        if let Some(t) = &self.inner {
            add(&mut c, t.counters());
        }
        c
    }

    fn interface(&self) -> Interface {
        self.interface
    }

    fn lost(&self) -> bool {
        self.inner.is_none()
    }

    fn outages(&self) -> Outages {
        let ongoing = self.lost_since.map(|s| s.elapsed());
        let current = ongoing.unwrap_or(Duration::ZERO);
        Outages {
            count: self.count,
            spans: self.spans,
            total_s: (self.total + current).as_secs_f64(),
            longest_s: self.longest.max(current).as_secs_f64(),
            ongoing: ongoing.is_some(),
            frames_not_sent: self.frames_not_sent,
            reopen_failures: self.reopen_failures.load(Ordering::Relaxed),
        }
    }
}

/// Adds `b` to `a`, field by field (the destructuring stops compiling when a field is added,
/// so none is forgotten).
fn add(a: &mut Counters, b: Counters) {
    let Counters {
        frames_in,
        frames_out,
        error_frames,
        error_kinds,
        queue_full_drops,
        rx_overruns,
        ignored,
        own_echoes,
        malformed,
        io_errors,
        fd_unsupported,
        rx_overflow_drops,
        rx_buffer_bytes,
    } = b;
    a.frames_in += frames_in;
    a.frames_out += frames_out;
    a.error_frames += error_frames;
    for (x, y) in a.error_kinds.iter_mut().zip(error_kinds) {
        *x += y;
    }
    a.queue_full_drops += queue_full_drops;
    a.rx_overruns += rx_overruns;
    a.ignored += ignored;
    a.own_echoes += own_echoes;
    a.malformed += malformed;
    a.io_errors += io_errors;
    a.fd_unsupported += fd_unsupported;
    a.rx_overflow_drops += rx_overflow_drops;
    // A setting of the endpoint, not a count: the current endpoint's.
    a.rx_buffer_bytes = rx_buffer_bytes;
}

/// Whether SocketCAN interface `channel` is up with a carrier: a bus-off controller has none,
/// a down interface has none either (reading `carrier` fails then).
fn has_carrier(channel: &str) -> bool {
    !channel.contains('/')
        && std::fs::read_to_string(format!("/sys/class/net/{channel}/carrier"))
            .is_ok_and(|s| s.trim() == "1")
}

/// Opens like [`super::open`], wrapped in [`Reconnecting`] for `socketcan` and `udp_multicast`
/// (the in-process virtual bus cannot be lost and is returned as it is). The first open must
/// work: a missing interface at start is an error, not an outage.
pub fn open_reconnecting(
    interface: Interface,
    channel: Option<&str>,
    filter: &IdFilter,
) -> Result<Box<dyn Transport>, OpenError> {
    let first = super::open(interface, channel, filter)?;
    let filter = filter.clone();
    let opener: Opener = match interface {
        Interface::Virtual => return Ok(first),
        Interface::Socketcan => {
            let channel = channel.unwrap_or_default().to_owned();
            Box::new(move || {
                if !has_carrier(&channel) {
                    return Err(OpenError::Io {
                        interface: Interface::Socketcan,
                        channel: channel.clone(),
                        source: io::Error::from_raw_os_error(libc::ENETDOWN),
                    });
                }
                Ok(Box::new(SocketCan::open(&channel, &filter)?) as Box<dyn Transport>)
            })
        }
        Interface::UdpMulticast => {
            let channel = channel.map(str::to_owned);
            Box::new(move || {
                Ok(
                    Box::new(UdpMulticast::open_channel(channel.as_deref(), &filter)?)
                        as Box<dyn Transport>,
                )
            })
        }
    };
    let spawn_err = |source| OpenError::Io {
        interface,
        channel: channel.unwrap_or_default().to_owned(),
        source,
    };
    let name = format!("{interface} {}", channel.unwrap_or("(default)"));
    let report: Reporter = Box::new(move |text: &str| eprintln!("warning: {name}: {text}"));
    Ok(Box::new(
        Reconnecting::reporting(first, opener, RETRY, Some(report)).map_err(spawn_err)?,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::transport::BusError;
    use std::collections::VecDeque;
    use std::sync::Mutex;

    /// What a fake endpoint does on each call, in order; when the script is empty it works
    /// (recv: nothing waiting, send: sent).
    #[derive(Debug)]
    enum Step {
        RecvErr(i32),
        RecvBusOff,
        SendErr(i32),
    }

    struct Fake {
        script: VecDeque<Step>,
        sent: Arc<Mutex<Vec<Frame>>>,
        counters: Counters,
    }

    impl Fake {
        fn boxed(script: Vec<Step>, sent: &Arc<Mutex<Vec<Frame>>>) -> Box<dyn Transport> {
            Box::new(Self {
                script: script.into(),
                sent: Arc::clone(sent),
                counters: Counters::default(),
            })
        }
    }

    impl Transport for Fake {
        fn recv_within(&mut self, _junk: &mut u32) -> Result<Option<Received>, RecvError> {
            match self.script.front() {
                Some(Step::RecvErr(e)) => {
                    let e = *e;
                    self.script.pop_front();
                    self.counters.io_errors += 1;
                    Err(RecvError(io::Error::from_raw_os_error(e)))
                }
                Some(Step::RecvBusOff) => {
                    self.script.pop_front();
                    let e = BusError {
                        class: ErrorKind::BusOff.class_bit(),
                        data: [0; 8],
                    };
                    self.counters.count_error(&e);
                    Ok(Some(Received {
                        event: Event::Error(e),
                        timestamp: None,
                        arrival_ns: 0,
                    }))
                }
                _ => Ok(None),
            }
        }

        fn send(&mut self, frame: &Frame) -> Result<(), SendError> {
            if let Some(Step::SendErr(e)) = self.script.front() {
                let e = *e;
                self.script.pop_front();
                return self
                    .counters
                    .count_send(Err::<(), _>(io::Error::from_raw_os_error(e)));
            }
            self.sent.lock().unwrap().push(*frame);
            self.counters.frames_out += 1;
            Ok(())
        }

        fn counters(&self) -> Counters {
            self.counters
        }

        fn interface(&self) -> Interface {
            Interface::Socketcan
        }
    }

    fn frame() -> Frame {
        Frame::new(0x200, &[1, 2]).unwrap()
    }

    /// A wrapper around `first` whose opener fails `failures` times, then opens `then`.
    fn wrapper(
        first: Box<dyn Transport>,
        failures: u32,
        then: Vec<Box<dyn Transport>>,
        retry: Duration,
    ) -> (Reconnecting, Arc<AtomicU64>) {
        let calls = Arc::new(AtomicU64::new(0));
        let c = Arc::clone(&calls);
        let mut left = failures;
        let mut then: VecDeque<_> = then.into();
        let opener: Opener = Box::new(move || {
            c.fetch_add(1, Ordering::Relaxed);
            if left > 0 {
                left -= 1;
                return Err(OpenError::Io {
                    interface: Interface::Socketcan,
                    channel: "fake".into(),
                    source: io::Error::from_raw_os_error(libc::ENODEV),
                });
            }
            then.pop_front().ok_or_else(|| OpenError::Io {
                interface: Interface::Socketcan,
                channel: "fake".into(),
                source: io::Error::from_raw_os_error(libc::ENODEV),
            })
        });
        (Reconnecting::new(first, opener, retry).unwrap(), calls)
    }

    /// Calls recv every millisecond, as the loop does, until `done` or 5 s (a liveness bound).
    fn poll_until(w: &mut Reconnecting, done: impl Fn(&Reconnecting) -> bool) -> Duration {
        let start = Instant::now();
        while !done(w) && start.elapsed() < Duration::from_secs(5) {
            let _ = w.recv();
            std::thread::sleep(Duration::from_millis(1));
        }
        assert!(
            done(w),
            "gave up after {:?}: {:?}",
            start.elapsed(),
            w.outages()
        );
        start.elapsed()
    }

    #[test]
    fn a_lost_interface_is_reopened_after_failed_attempts() {
        let sent = Arc::new(Mutex::new(Vec::new()));
        let first = Fake::boxed(vec![Step::RecvErr(libc::ENODEV)], &sent);
        let second = Fake::boxed(vec![], &sent);
        let retry = Duration::from_millis(20);
        let (mut w, calls) = wrapper(first, 3, vec![second], retry);
        assert!(!w.lost());
        w.send(&frame()).unwrap();
        assert!(
            w.recv().unwrap().is_none(),
            "the loss is not an error to the loop"
        );
        assert!(w.lost());
        assert_eq!(w.outages().count, 1);
        assert!(w.outages().ongoing);
        // While lost: nothing received, frames dropped and counted, no call waits.
        let t = Instant::now();
        assert!(w.recv().unwrap().is_none());
        let err = w.send(&frame()).unwrap_err();
        assert!(t.elapsed() < Duration::from_millis(5), "{:?}", t.elapsed());
        assert!(matches!(err, SendError::Io(ref e) if e.raw_os_error() == Some(libc::ENETDOWN)));
        let took = poll_until(&mut w, |w| !w.lost());
        // Three failures, then success: four attempts, one retry period apart.
        assert_eq!(calls.load(Ordering::Relaxed), 4);
        assert!(took >= retry * 3, "{took:?}");
        let o = w.outages();
        assert_eq!((o.count, o.ongoing, o.reopen_failures), (1, false, 3));
        // Its span, on the wall clock, as long as the outage.
        let span = o.spans[0].expect("the outage's span");
        assert_eq!(span.cause, "ENODEV");
        let back = span.back_at_s.expect("back");
        assert!(
            (back - span.lost_at_s - o.total_s).abs() < 0.005,
            "{span:?} {o:?}"
        );
        assert!(o.spans[1].is_none());
        assert!(o.total_s >= (retry * 4).as_secs_f64() * 0.9, "{o:?}");
        assert_eq!(o.longest_s, o.total_s);
        assert!(o.frames_not_sent >= 1);
        // Publishing resumes on the new endpoint; the counters add up both.
        let before = sent.lock().unwrap().len();
        w.send(&frame()).unwrap();
        assert_eq!(sent.lock().unwrap().len(), before + 1);
        let c = w.counters();
        assert_eq!(c.io_errors, 1);
        assert_eq!(c.frames_out, before as u64 + 1);
    }

    #[test]
    fn send_errors_that_mean_a_lost_interface_start_an_outage_others_do_not() {
        let sent = Arc::new(Mutex::new(Vec::new()));
        let first = Fake::boxed(
            vec![
                Step::SendErr(libc::ENOBUFS),
                Step::SendErr(libc::EINVAL),
                Step::SendErr(libc::ENETUNREACH),
            ],
            &sent,
        );
        let (mut w, _) = wrapper(
            first,
            0,
            vec![Fake::boxed(vec![Step::SendErr(libc::ENETDOWN)], &sent)],
            Duration::from_millis(10),
        );
        assert!(matches!(w.send(&frame()), Err(SendError::QueueFull)));
        assert!(matches!(w.send(&frame()), Err(SendError::Io(_))));
        assert!(!w.lost(), "a full queue or a bad frame is not an outage");
        assert!(w.send(&frame()).is_err());
        assert!(w.lost());
        poll_until(&mut w, |w| !w.lost());
        // The new endpoint goes down at once: a second outage.
        assert!(w.send(&frame()).is_err());
        assert!(w.lost());
        let o = w.outages();
        assert_eq!(o.count, 2);
        let [Some(a), Some(b)] = [o.spans[0], o.spans[1]] else {
            panic!("two spans: {o:?}");
        };
        assert_eq!((a.cause, b.cause), ("ENETUNREACH", "ENETDOWN"));
        assert!(a.back_at_s.is_some_and(|t| t <= b.lost_at_s) && b.back_at_s.is_none());
        // In JSON, the kept spans only, the ongoing one with no return.
        let json = serde_json::to_value(o).unwrap();
        assert_eq!(json["spans"].as_array().unwrap().len(), 2, "{json}");
        assert_eq!(json["spans"][1]["back_at_s"], serde_json::Value::Null);
        assert_eq!(w.counters().queue_full_drops, 1);
    }

    #[test]
    fn bus_off_is_an_outage_and_the_error_frame_is_still_reported() {
        let sent = Arc::new(Mutex::new(Vec::new()));
        let first = Fake::boxed(vec![Step::RecvBusOff], &sent);
        let (mut w, _) = wrapper(
            first,
            1,
            vec![Fake::boxed(vec![], &sent)],
            Duration::from_millis(10),
        );
        let r = w.recv().unwrap().expect("the error frame");
        assert!(matches!(r.event, Event::Error(e) if e.is(ErrorKind::BusOff)));
        assert!(w.lost());
        poll_until(&mut w, |w| !w.lost());
        assert_eq!(w.counters().errors_of(ErrorKind::BusOff), 1);
        assert_eq!(w.outages().reopen_failures, 1);
        assert_eq!(w.outages().spans[0].map(|s| s.cause), Some("bus-off"));
    }

    #[test]
    fn dropping_the_wrapper_during_an_outage_ends_the_helper() {
        let sent = Arc::new(Mutex::new(Vec::new()));
        let first = Fake::boxed(vec![Step::RecvErr(libc::ENETDOWN)], &sent);
        let (mut w, _) = wrapper(first, u32::MAX, vec![], Duration::from_millis(10));
        let _ = w.recv();
        assert!(w.lost());
        std::thread::sleep(Duration::from_millis(30));
        let t = Instant::now();
        drop(w);
        assert!(t.elapsed() < Duration::from_secs(1), "{:?}", t.elapsed());
    }

    #[test]
    fn lost_means_gone_down_or_unreachable() {
        for e in [libc::ENODEV, libc::ENXIO, libc::ENETDOWN, libc::ENETUNREACH] {
            assert!(is_lost(&io::Error::from_raw_os_error(e)), "{e}");
        }
        for e in [libc::ENOBUFS, libc::EAGAIN, libc::EINVAL, libc::EMSGSIZE] {
            assert!(!is_lost(&io::Error::from_raw_os_error(e)), "{e}");
        }
    }
}
