//! The live server (`--foxglove [ADDR]`): the Foxglove WebSocket protocol v1 (subprotocol
//! `foxglove.websocket.v1`), JSON messages with JSON schemas, the same topics as the MCAP
//! recording, over plain `ws://` (sync `tungstenite`, no TLS).
//!
//! Threads: the recorder thread (this [`Sink`], fed like the other recorders) turns samples and
//! frames into messages, serialises each one once for all the viewers subscribed to its
//! channel and hands it to each of them over a bounded queue with `try_send`; an acceptor thread
//! takes connections; one thread per viewer does the handshake, sends `serverInfo` and
//! `advertise`, reads `subscribe`/`unsubscribe` and writes `messageData` on a non-blocking socket
//! with a bounded write buffer. A viewer that does not read fills its socket, then its write
//! buffer: it is then congested, and its messages are dropped and counted (without being
//! serialised for it) until its buffer has drained; nothing else waits for it.
//!
//! Per the protocol: channel ids are the topic's index plus one; a `messageData` frame is the
//! opcode 0x01, the subscription id (u32 LE), the message's log time (u64 LE, ns) and the JSON.

use super::messages::{FrameDecoder, SampleMessages, TOPIC_COUNT, TopicId, topics};
use super::scene::{Geometry, Scene};
use super::{Item, RecorderCounts, Sink};
use anyhow::Context;
use crossbeam_channel::{Receiver, Sender, TryRecvError, TrySendError};
use serde_json::{Value, json};
use std::net::{SocketAddr, TcpListener, TcpStream, ToSocketAddrs};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message, WebSocket};

/// The subprotocol of the Foxglove WebSocket protocol v1.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// The `messageData` opcode.
pub const MESSAGE_DATA: u8 = 0x01;
/// Messages queued per viewer before its messages are dropped.
const CLIENT_QUEUE: usize = 4096;
/// Bytes a viewer's connection buffers beyond its socket before its messages are dropped.
const WRITE_BUFFER_MAX: usize = 1 << 20;
/// Viewers served at once; further connections are closed.
const MAX_CLIENTS: usize = 16;
/// How long a viewer's thread waits for work before it looks at its socket again.
const POLL: Duration = Duration::from_millis(5);
/// How long a viewer is given at the end of the run to take what is buffered for it.
const CLOSE_TIMEOUT: Duration = Duration::from_millis(500);
/// The kernel's send buffer per viewer, bytes (fixed, so a stalled viewer holds little).
const SOCKET_SEND_BUFFER: usize = 256 * 1024;
/// How long a handshake may take, in all: a connection that has not completed it by then is
/// closed, however slowly it trickles bytes.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(2);
/// Connections still in their handshake, at most: a new one closes the oldest beyond this, so
/// that connections that never handshake cannot keep a real viewer out (its handshake takes
/// milliseconds).
const MAX_PENDING: usize = MAX_CLIENTS / 2;

/// One serialised message for the viewers subscribed to its channel.
struct Outgoing {
    topic: usize,
    log_time_ns: u64,
    payload: Arc<[u8]>,
}

/// A viewer's subscriptions: per topic 0 (none) or `1 << 32 | subscription id`.
struct Subscriptions([AtomicU64; TOPIC_COUNT]);

impl Subscriptions {
    fn new() -> Self {
        Self(std::array::from_fn(|_| AtomicU64::new(0)))
    }

    fn id(&self, topic: usize) -> Option<u32> {
        let v = self.0[topic].load(Ordering::Acquire);
        (v >> 32 == 1).then_some(v as u32)
    }
}

/// What the recorder thread holds of a viewer.
struct Viewer {
    tx: Sender<Outgoing>,
    subs: Arc<Subscriptions>,
    /// Its connection's write buffer is full (set and cleared by its thread).
    congested: Arc<AtomicBool>,
    /// Its thread has ended.
    gone: bool,
}

/// Counters shared by the threads.
#[derive(Default)]
struct Shared {
    stop: AtomicBool,
    written: AtomicU64,
    dropped: AtomicU64,
    errors: AtomicU64,
    clients: AtomicU64,
    /// The connections still in their handshake: (id, accepted at, a handle to close it).
    pending: std::sync::Mutex<Vec<(u64, std::time::Instant, TcpStream)>>,
}

impl Shared {
    /// Closes the pending handshakes past their deadline, and the oldest beyond `keep`.
    fn close_pending(&self, keep: usize) {
        let mut pending = self.pending.lock().unwrap_or_else(|e| e.into_inner());
        let now = std::time::Instant::now();
        pending.retain(|(_, since, s)| {
            let late = now.duration_since(*since) > HANDSHAKE_TIMEOUT;
            if late {
                let _ = s.shutdown(std::net::Shutdown::Both);
            }
            !late
        });
        while pending.len() > keep {
            let (_, _, s) = pending.remove(0);
            let _ = s.shutdown(std::net::Shutdown::Both);
            self.errors.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// The handshake of connection `id` is over (done or failed).
    fn handshake_over(&self, id: u64) {
        let mut pending = self.pending.lock().unwrap_or_else(|e| e.into_inner());
        pending.retain(|(k, _, _)| *k != id);
    }
}

/// The server: a [`Sink`] that serves what it is given to the connected viewers.
pub struct FoxgloveServer {
    addr: SocketAddr,
    shared: Arc<Shared>,
    acceptor: Option<JoinHandle<()>>,
    joining: Receiver<Viewer>,
    viewers: Vec<Viewer>,
    scene: Scene,
    decoder: FrameDecoder,
    buf: Vec<u8>,
}

impl FoxgloveServer {
    /// Listens on `addr` (HOST:PORT) and starts accepting viewers.
    pub fn bind(
        addr: &str,
        profile: &crate::bus::BusProfile,
        geometry: Geometry,
    ) -> anyhow::Result<Self> {
        let to = addr
            .to_socket_addrs()
            .with_context(|| format!("--foxglove {addr}: not a HOST:PORT address"))?
            .next()
            .with_context(|| format!("--foxglove {addr}: the host has no address"))?;
        let listener =
            TcpListener::bind(to).with_context(|| format!("--foxglove {addr}: cannot listen"))?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let shared = Arc::new(Shared::default());
        let (join_tx, joining) = crossbeam_channel::bounded(MAX_CLIENTS);
        let hello = Arc::new(hello_messages());
        let acceptor = {
            let shared = Arc::clone(&shared);
            std::thread::Builder::new()
                .name("foxglove-accept".into())
                .spawn(move || accept_loop(listener, shared, join_tx, hello))
                .context("cannot start the Foxglove acceptor thread")?
        };
        Ok(Self {
            addr,
            shared,
            acceptor: Some(acceptor),
            joining,
            viewers: Vec::new(),
            scene: Scene::new(geometry),
            decoder: FrameDecoder::new(profile),
            buf: Vec::with_capacity(4096),
        })
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Serialises `message` once and queues it for every viewer subscribed to `topic`; a
    /// congested viewer (its buffers full) loses it without it being serialised for it.
    fn publish(&mut self, topic: TopicId, log_time_ns: u64, message: &impl serde::Serialize) {
        let k = topic as usize;
        let mut payload: Option<Arc<[u8]>> = None;
        let mut gone = false;
        for v in &mut self.viewers {
            if v.subs.id(k).is_none() {
                continue;
            }
            if v.congested.load(Ordering::Acquire) {
                self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            let payload = match &payload {
                Some(p) => Arc::clone(p),
                None => {
                    self.buf.clear();
                    if serde_json::to_writer(&mut self.buf, message).is_err() {
                        self.shared.errors.fetch_add(1, Ordering::Relaxed);
                        return;
                    }
                    let p: Arc<[u8]> = Arc::from(&self.buf[..]);
                    payload = Some(Arc::clone(&p));
                    p
                }
            };
            let out = Outgoing {
                topic: k,
                log_time_ns,
                payload,
            };
            match v.tx.try_send(out) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => {
                    self.shared.dropped.fetch_add(1, Ordering::Relaxed);
                }
                Err(TrySendError::Disconnected(_)) => {
                    v.gone = true;
                    gone = true;
                }
            }
        }
        if gone {
            self.viewers.retain(|v| !v.gone);
        }
    }
}

impl Sink for FoxgloveServer {
    fn record(&mut self, item: &Item) -> Result<(), String> {
        while let Ok(v) = self.joining.try_recv() {
            self.viewers.push(v);
        }
        match item {
            Item::Sample {
                log_time_ns,
                sample,
                status,
            } => {
                let t = *log_time_ns;
                // The scene keeps the trajectory whether anyone watches or not.
                let (scene, tf) = self.scene.update(sample, t);
                if self.viewers.is_empty() {
                    return Ok(());
                }
                let m = SampleMessages::of(sample, status);
                self.publish(TopicId::State, t, &m.state);
                self.publish(TopicId::Wheels, t, &m.wheels);
                self.publish(TopicId::Inputs, t, &m.inputs);
                self.publish(TopicId::Status, t, &m.status);
                self.publish(TopicId::Tf, t, &tf);
                self.publish(TopicId::Scene, t, &scene);
            }
            Item::Frame {
                log_time_ns,
                received,
                frame,
            } => {
                let k = TopicId::Frames as usize;
                if self.viewers.iter().any(|v| v.subs.id(k).is_some()) {
                    let m = self.decoder.message(frame, *received);
                    self.publish(TopicId::Frames, *log_time_ns, &m);
                }
            }
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), String> {
        // Closing the queues lets each viewer's thread send what it has and close; the flag
        // stops the acceptor (and a viewer thread that has not registered its queue yet).
        self.viewers.clear();
        while self.joining.try_recv().is_ok() {}
        self.shared.stop.store(true, Ordering::Release);
        if let Some(a) = self.acceptor.take() {
            a.join()
                .map_err(|_| "the Foxglove acceptor thread panicked".to_string())?;
        }
        Ok(())
    }

    fn counts(&self) -> RecorderCounts {
        RecorderCounts {
            written: self.shared.written.load(Ordering::Acquire),
            dropped: self.shared.dropped.load(Ordering::Acquire),
            errors: self.shared.errors.load(Ordering::Acquire),
            clients: self.shared.clients.load(Ordering::Acquire),
            failed: None,
        }
    }
}

/// `serverInfo` and `advertise`, as sent to every viewer.
fn hello_messages() -> [String; 2] {
    let session = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let info = json!({
        "op": "serverInfo",
        "name": concat!("rollplant ", env!("CARGO_PKG_VERSION")),
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": {},
        "sessionId": session.to_string(),
    });
    let channels: Vec<Value> = topics()
        .into_iter()
        .enumerate()
        .map(|(k, t)| {
            json!({
                "id": k + 1,
                "topic": t.topic,
                "encoding": "json",
                "schemaName": t.schema_name,
                "schema": String::from_utf8(t.schema).expect("schemas are JSON text"),
                "schemaEncoding": "jsonschema",
            })
        })
        .collect();
    let advertise = json!({ "op": "advertise", "channels": channels });
    [info.to_string(), advertise.to_string()]
}

fn accept_loop(
    listener: TcpListener,
    shared: Arc<Shared>,
    join_tx: Sender<Viewer>,
    hello: Arc<[String; 2]>,
) {
    let mut threads: Vec<JoinHandle<()>> = Vec::new();
    let mut next_id = 0u64;
    while !shared.stop.load(Ordering::Acquire) {
        shared.close_pending(MAX_PENDING);
        match listener.accept() {
            Ok((stream, _)) => {
                // Make room for this one's handshake first: the oldest pending one goes.
                shared.close_pending(MAX_PENDING - 1);
                threads.retain(|t| !t.is_finished());
                if threads.len() >= MAX_CLIENTS {
                    shared.errors.fetch_add(1, Ordering::Relaxed);
                    drop(stream);
                    continue;
                }
                let Ok(handle) = stream.try_clone() else {
                    shared.errors.fetch_add(1, Ordering::Relaxed);
                    continue;
                };
                next_id += 1;
                let id = next_id;
                shared
                    .pending
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push((id, std::time::Instant::now(), handle));
                let (sh, tx, hi) = (Arc::clone(&shared), join_tx.clone(), Arc::clone(&hello));
                match std::thread::Builder::new()
                    .name("foxglove-viewer".into())
                    .spawn(move || serve(stream, id, &sh, &tx, &hi))
                {
                    Ok(t) => threads.push(t),
                    Err(_) => {
                        shared.errors.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(_) => {
                shared.errors.fetch_add(1, Ordering::Relaxed);
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }
    for t in threads {
        let _ = t.join();
    }
}

/// One viewer's connection, until it closes, fails or the server stops.
fn serve(
    stream: TcpStream,
    id: u64,
    shared: &Shared,
    join_tx: &Sender<Viewer>,
    hello: &[String; 2],
) {
    let handshaken = handshake(stream);
    shared.handshake_over(id);
    let Ok(mut ws) = handshaken else {
        shared.errors.fetch_add(1, Ordering::Relaxed);
        return;
    };
    shared.clients.fetch_add(1, Ordering::Relaxed);
    let subs = Arc::new(Subscriptions::new());
    let congested = Arc::new(AtomicBool::new(false));
    let (tx, rx) = crossbeam_channel::bounded::<Outgoing>(CLIENT_QUEUE);
    let mut alive = hello
        .iter()
        .all(|h| write(&mut ws, Message::text(h.clone())) != Written::Failed);
    if alive
        && join_tx
            .try_send(Viewer {
                tx,
                subs: Arc::clone(&subs),
                congested: Arc::clone(&congested),
                gone: false,
            })
            .is_err()
    {
        alive = false;
    }
    let mut frame = Vec::with_capacity(4096);
    // Until the viewer leaves, or the server closes the queue at the end of the run (or, should
    // the queue outlive that, the stop flag).
    let mut closing = false;
    let mut stop_seen: Option<std::time::Instant> = None;
    while alive && !closing {
        if shared.stop.load(Ordering::Acquire) {
            let seen = *stop_seen.get_or_insert_with(std::time::Instant::now);
            if seen.elapsed() > CLOSE_TIMEOUT {
                break;
            }
        }
        // Queued messages first, then whatever the viewer sent.
        let mut next = match rx.recv_timeout(POLL) {
            Ok(o) => Some(o),
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => None,
            Err(crossbeam_channel::RecvTimeoutError::Disconnected) => {
                closing = true;
                None
            }
        };
        while let Some(out) = next {
            if let Some(id) = subs.id(out.topic) {
                frame.clear();
                frame.push(MESSAGE_DATA);
                frame.extend_from_slice(&id.to_le_bytes());
                frame.extend_from_slice(&out.log_time_ns.to_le_bytes());
                frame.extend_from_slice(&out.payload);
                match write(&mut ws, Message::binary(frame.clone())) {
                    Written::Queued => {
                        shared.written.fetch_add(1, Ordering::Relaxed);
                    }
                    Written::Full => {
                        shared.dropped.fetch_add(1, Ordering::Relaxed);
                        congested.store(true, Ordering::Release);
                    }
                    Written::Failed => {
                        alive = false;
                        break;
                    }
                }
            }
            next = match rx.try_recv() {
                Ok(o) => Some(o),
                Err(TryRecvError::Empty) => None,
                Err(TryRecvError::Disconnected) => {
                    closing = true;
                    None
                }
            };
        }
        if !alive {
            break;
        }
        match ws.flush() {
            // All written out: the viewer reads again.
            Ok(()) => congested.store(false, Ordering::Release),
            Err(tungstenite::Error::Io(e)) if e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(_) => break,
        }
        loop {
            match ws.read() {
                Ok(Message::Text(t)) => handle_request(t.as_str(), &subs),
                Ok(Message::Close(_)) => {
                    alive = false;
                    break;
                }
                Ok(_) => {}
                Err(tungstenite::Error::Io(e)) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    break;
                }
                Err(_) => {
                    alive = false;
                    break;
                }
            }
        }
    }
    // The messages still queued are lost with the viewer.
    shared.dropped.fetch_add(rx.len() as u64, Ordering::Relaxed);
    drop(rx);
    if alive {
        // The run is over: what is buffered goes out, then a close frame, for as long as the
        // viewer takes them within CLOSE_TIMEOUT.
        let deadline = std::time::Instant::now() + CLOSE_TIMEOUT;
        let mut closed = false;
        while std::time::Instant::now() < deadline {
            if !closed {
                closed = ws.close(None).is_ok();
            }
            match ws.flush() {
                Ok(()) if closed => break,
                Ok(()) => {}
                Err(tungstenite::Error::Io(e)) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                Err(_) => break,
            }
            std::thread::sleep(POLL);
        }
    }
}

#[derive(Debug, PartialEq, Eq)]
enum Written {
    /// In the socket or the connection's write buffer.
    Queued,
    /// The write buffer is full: dropped.
    Full,
    /// The connection failed.
    Failed,
}

fn write(ws: &mut WebSocket<TcpStream>, m: Message) -> Written {
    match ws.write(m) {
        Ok(()) => Written::Queued,
        // The frame is buffered; the socket takes it later.
        Err(tungstenite::Error::Io(e)) if e.kind() == std::io::ErrorKind::WouldBlock => {
            Written::Queued
        }
        Err(tungstenite::Error::WriteBufferFull(_)) => Written::Full,
        Err(_) => Written::Failed,
    }
}

/// The WebSocket handshake, accepted only with the protocol's subprotocol; then non-blocking.
fn handshake(stream: TcpStream) -> anyhow::Result<WebSocket<TcpStream>> {
    stream.set_nonblocking(false)?;
    stream.set_read_timeout(Some(HANDSHAKE_TIMEOUT))?;
    stream.set_write_timeout(Some(HANDSHAKE_TIMEOUT))?;
    stream.set_nodelay(true)?;
    socket2::SockRef::from(&stream).set_send_buffer_size(SOCKET_SEND_BUFFER)?;
    let config = WebSocketConfig::default()
        .max_write_buffer_size(WRITE_BUFFER_MAX)
        .write_buffer_size(0)
        .max_message_size(Some(1 << 16))
        .max_frame_size(Some(1 << 16));
    let callback = |req: &tungstenite::handshake::server::Request,
                    mut resp: tungstenite::handshake::server::Response| {
        let offered = req
            .headers()
            .get_all("Sec-WebSocket-Protocol")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(','))
            .any(|p| p.trim() == SUBPROTOCOL);
        if !offered {
            let mut e = tungstenite::handshake::server::ErrorResponse::new(Some(format!(
                "this server speaks the subprotocol {SUBPROTOCOL} only"
            )));
            *e.status_mut() = tungstenite::http::StatusCode::BAD_REQUEST;
            return Err(e);
        }
        resp.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            tungstenite::http::HeaderValue::from_static(SUBPROTOCOL),
        );
        Ok(resp)
    };
    let ws = tungstenite::accept_hdr_with_config(stream, callback, Some(config))
        .map_err(|e| anyhow::anyhow!("handshake: {e}"))?;
    ws.get_ref().set_nonblocking(true)?;
    Ok(ws)
}

/// Applies a viewer's `subscribe` or `unsubscribe`; anything else is ignored.
fn handle_request(text: &str, subs: &Subscriptions) {
    let Ok(v) = serde_json::from_str::<Value>(text) else {
        return;
    };
    match v["op"].as_str() {
        Some("subscribe") => {
            for s in v["subscriptions"].as_array().into_iter().flatten() {
                let (Some(id), Some(channel)) = (s["id"].as_u64(), s["channelId"].as_u64()) else {
                    continue;
                };
                let Ok(id) = u32::try_from(id) else { continue };
                if (1..=TOPIC_COUNT as u64).contains(&channel) {
                    subs.0[channel as usize - 1].store(1 << 32 | u64::from(id), Ordering::Release);
                }
            }
        }
        Some("unsubscribe") => {
            for id in v["subscriptionIds"].as_array().into_iter().flatten() {
                let Some(id) = id.as_u64().and_then(|i| u32::try_from(i).ok()) else {
                    continue;
                };
                for k in 0..TOPIC_COUNT {
                    if subs.id(k) == Some(id) {
                        subs.0[k].store(0, Ordering::Release);
                    }
                }
            }
        }
        _ => {}
    }
}
