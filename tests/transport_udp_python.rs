//! rollplant's `udp_multicast` against the real python-can (from .venv): frames both ways at
//! 1 kHz, python-can's odd frames, and `python -m can.logger` recording what rollplant sends.
//! Each test runs in its own network namespace (see common/netns.rs).

mod common;

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use common::netns;
use common::transport::only;
use rollplant::can::transport::{ErrorKind, Event, IdFilter, Transport, UdpMulticast};
use rollplant::can::{CanId, Frame};

const PEER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/udp_peer.py");

fn payload(seq: u16) -> [u8; 8] {
    let mut d = [0u8; 8];
    d[..2].copy_from_slice(&seq.to_le_bytes());
    for (k, b) in d[2..].iter_mut().enumerate() {
        *b = (u32::from(seq) * 7 + k as u32) as u8;
    }
    d
}

/// Lines of a child's stdout, read on a thread so the test loop never blocks on them.
fn lines(out: ChildStdout) -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

fn wait_for(rx: &mpsc::Receiver<String>, what: &str, child: &mut Child) -> String {
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        if let Ok(line) = rx.recv_timeout(Duration::from_millis(100)) {
            if line.contains(what) {
                return line;
            }
            println!("python: {line}");
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("python exited ({status}) before printing {what:?}");
        }
    }
    let _ = child.kill();
    panic!("python did not print {what:?} within 30 s");
}

/// What the plant read from python-can.
#[derive(Default)]
struct Seen {
    got: Vec<u16>,
    bad: usize,
    errors: Vec<rollplant::can::transport::BusError>,
    end_marker: bool,
}

impl Seen {
    fn poll(&mut self, plant: &mut UdpMulticast) {
        while let Some(r) = plant.recv().unwrap() {
            assert!(r.timestamp.is_some());
            match r.event {
                Event::Frame(f) if f.data() == [0xFF] => self.end_marker = true,
                Event::Frame(f) => {
                    let seq = u16::from_le_bytes([f.data()[0], f.data()[1]]);
                    if f.id() == 0x100 && f.data() == payload(seq) {
                        self.got.push(seq);
                    } else {
                        self.bad += 1;
                    }
                }
                Event::Error(e) => self.errors.push(e),
            }
        }
    }
}

fn exchange_at_1khz(channel: &str) {
    const COUNT: u16 = 2000;
    let py = common::python();
    let mut plant =
        UdpMulticast::open_channel(Some(channel), &only(&[0x100])).expect("open udp_multicast");
    let mut child = Command::new(&py)
        .arg(PEER)
        .args(["--channel", &plant.group().ip().to_string()])
        .args(["--count", &COUNT.to_string(), "--rate", "1000"])
        .args(["--send-id", "0x100", "--expect-id", "0x200"])
        .args(["--expect-count", &COUNT.to_string()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("start python peer");
    let out = lines(child.stdout.take().unwrap());
    wait_for(&out, "READY", &mut child);
    writeln!(child.stdin.as_mut().unwrap(), "GO").unwrap();

    // The plant's side: one frame per 1 ms tick, reading what arrived each tick.
    let mut seen = Seen::default();
    let start = Instant::now();
    for seq in 0..COUNT {
        let due = start + Duration::from_millis(u64::from(seq));
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        plant
            .send(&Frame::new(0x200, &payload(seq)).unwrap())
            .unwrap();
        seen.poll(&mut plant);
    }
    let send_duration = start.elapsed();
    let deadline = Instant::now() + Duration::from_secs(20);
    while !seen.end_marker && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(1));
        seen.poll(&mut plant);
    }
    let summary = wait_for(&out, "\"received\"", &mut child);
    assert!(child.wait().unwrap().success());
    let c = plant.counters();
    let field = |k: &str| -> String {
        let at = summary.find(&format!("\"{k}\": ")).expect(k) + k.len() + 4;
        summary[at..]
            .split([',', '}'])
            .next()
            .unwrap()
            .trim()
            .to_owned()
    };
    println!(
        "udp_multicast {channel} at 1 kHz: python-can -> rollplant {}/{COUNT}, rollplant -> python-can {}/{COUNT} \
         (python-can {}, rollplant sent {COUNT} in {:.3} s, python sent in {} s)",
        seen.got.len(),
        field("received"),
        field("python_can"),
        send_duration.as_secs_f64(),
        field("send_duration_s"),
    );
    let Seen {
        got,
        bad,
        errors,
        end_marker,
    } = seen;
    assert!(end_marker, "python's end marker never arrived");
    assert_eq!(bad, 0);
    assert!(
        got.windows(2).all(|w| w[0] < w[1]),
        "out of order or duplicated"
    );
    assert_eq!(got.len(), usize::from(COUNT), "frames from python-can lost");
    assert_eq!(
        field("received"),
        COUNT.to_string(),
        "frames to python-can lost: {summary}"
    );
    assert_eq!(field("bad"), "0", "{summary}");
    // python-can's error frame (ACK | BUSOFF) is reported and counted by kind; its extended-ID
    // 0x100 (not the standard 0x100 the plant reads), remote and out-of-filter frames are
    // ignored; our own 2000 echoes are skipped.
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(errors[0].is(ErrorKind::NoAck) && errors[0].is(ErrorKind::BusOff));
    assert_eq!(c.errors_of(ErrorKind::NoAck), 1);
    assert_eq!(c.ignored, 3);
    assert_eq!(c.own_echoes, u64::from(COUNT));
    assert_eq!(c.malformed, 0);
    assert_eq!(c.frames_out, u64::from(COUNT));
    assert_eq!(c.frames_in, u64::from(COUNT) + 1);
}

#[test]
fn python_can_exchange_1khz_default_ipv6_group() {
    if netns::enter("python_can_exchange_1khz_default_ipv6_group") {
        exchange_at_1khz("ff15:7079:7468:6f6e:6465:6d6f:6d63:6173");
    }
}

#[test]
fn python_can_exchange_1khz_ipv4_group() {
    if netns::enter("python_can_exchange_1khz_ipv4_group") {
        exchange_at_1khz("239.74.163.2");
    }
}

/// A frame as udp_peer.py reports it (python-can's `Message` fields).
fn from_python(m: &serde_json::Value) -> Frame {
    let raw = m["id"].as_u64().unwrap() as u32;
    let id = if m["extended"].as_bool().unwrap() {
        CanId::extended(raw).unwrap()
    } else {
        CanId::standard(raw as u16).unwrap()
    };
    let hex = m["data"].as_str().unwrap();
    let data: Vec<u8> = (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
        .collect();
    assert_eq!(m["dlc"].as_u64().unwrap() as usize, data.len(), "{m}");
    assert_eq!(m["error"], false, "{m}");
    assert_eq!(m["remote"], false, "{m}");
    assert_eq!(m["esi"], false, "{m}");
    if m["fd"].as_bool().unwrap() {
        Frame::fd(id, &data, m["brs"].as_bool().unwrap()).unwrap()
    } else {
        assert_eq!(m["brs"], false, "{m}");
        Frame::classic(id, &data).unwrap()
    }
}

fn exchange_fd_and_extended(channel: &str) {
    let py = common::python();
    let mut plant = UdpMulticast::open_channel(Some(channel), &IdFilter::all()).unwrap();
    let mut child = Command::new(&py)
        .arg(PEER)
        .args(["--mode", "fd", "--channel", &plant.group().ip().to_string()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("start python peer");
    let out = lines(child.stdout.take().unwrap());
    wait_for(&out, "READY", &mut child);
    writeln!(child.stdin.as_mut().unwrap(), "GO").unwrap();

    let ext = |raw| CanId::extended(raw).unwrap();
    let std_id = |raw| CanId::standard(raw).unwrap();
    let fd64: Vec<u8> = (0..64u8).map(|i| i.wrapping_mul(29) ^ 0x5A).collect();
    let ours = [
        Frame::classic(ext(0x0CF0_0400), &[0xDE, 0xAD, 0xBE, 0xEF]).unwrap(),
        Frame::fd(std_id(0x456), &fd64, true).unwrap(),
        Frame::fd(ext(0x1ABC_DEF0), &fd64[..48], false).unwrap(),
        Frame::fd(ext(0x0000_0456), &fd64[..20], true).unwrap(),
        Frame::fd(std_id(0x000), &[], false).unwrap(),
    ];
    for f in &ours {
        plant.send(f).unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    // What python-can sent, until its end marker (0x7FE).
    let mut theirs = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline {
        match plant.recv().unwrap() {
            Some(r) => match r.event {
                Event::Frame(f) if f.id() == 0x7FE && !f.is_extended() => break,
                Event::Frame(f) => theirs.push(f),
                Event::Error(e) => panic!("unexpected error frame {e:?}"),
            },
            None => std::thread::sleep(Duration::from_millis(1)),
        }
    }
    plant.send(&Frame::new(0x7FD, &[0xFF]).unwrap()).unwrap();
    let summary = wait_for(&out, "\"received\"", &mut child);
    assert!(child.wait().unwrap().success());
    let report: serde_json::Value = serde_json::from_str(&summary).unwrap();
    assert_eq!(report["end_marker"], true, "{report}");
    let python_sent: Vec<Frame> = report["sent"]
        .as_array()
        .unwrap()
        .iter()
        .map(from_python)
        .collect();
    let python_got: Vec<Frame> = report["received"]
        .as_array()
        .unwrap()
        .iter()
        .map(from_python)
        .collect();
    println!(
        "udp_multicast {channel}: python-can {} -> rollplant {}/{} extended/FD frames, rollplant -> python-can {}/{}",
        report["python_can"],
        theirs.len(),
        python_sent.len(),
        python_got.len(),
        ours.len()
    );
    // Both sides agree on every field and every byte, both ways.
    assert_eq!(theirs, python_sent);
    assert_eq!(python_got, ours);
    assert!(
        python_sent
            .iter()
            .any(|f| f.is_fd() && f.len() == 64 && f.bitrate_switch())
    );
    assert!(python_sent.iter().any(|f| f.is_extended() && !f.is_fd()));
    let c = plant.counters();
    assert_eq!((c.malformed, c.ignored), (0, 0));
}

#[test]
fn python_can_exchanges_extended_and_fd_frames_ipv4() {
    if netns::enter("python_can_exchanges_extended_and_fd_frames_ipv4") {
        exchange_fd_and_extended("239.74.163.2");
    }
}

#[test]
fn python_can_exchanges_extended_and_fd_frames_default_ipv6_group() {
    if netns::enter("python_can_exchanges_extended_and_fd_frames_default_ipv6_group") {
        exchange_fd_and_extended("ff15:7079:7468:6f6e:6465:6d6f:6d63:6173");
    }
}

#[test]
fn can_logger_records_what_rollplant_sends() {
    if !netns::enter("can_logger_records_what_rollplant_sends") {
        return;
    }
    let py = common::python();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("udp-can-logger");
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("rollplant.log");
    let _ = std::fs::remove_file(&log);
    let mut logger = Command::new(&py)
        .args([
            "-u",
            "-m",
            "can.logger",
            "-i",
            "udp_multicast",
            "-c",
            "239.74.163.2",
        ])
        .arg("-f")
        .arg(&log)
        .stdout(Stdio::piped())
        .spawn()
        .expect("start can.logger");
    let out = lines(logger.stdout.take().unwrap());
    wait_for(&out, "Can Logger", &mut logger);
    let mut plant = UdpMulticast::open_channel(Some("239.74.163.2"), &IdFilter::all()).unwrap();
    let sent: Vec<Frame> = (0..20u8)
        .map(|i| {
            Frame::new(
                0x300 + u32::from(i),
                &payload(u16::from(i))[..usize::from(i % 9)],
            )
            .unwrap()
        })
        .collect();
    for f in &sent {
        plant.send(f).unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    // can.logger buffers its file (8 KiB), so its progress shows only once a buffer is flushed:
    // keep sending filler frames (0x7FF) until our 20 are on disk, then stop it as a user does
    // (Ctrl-C). Nothing here depends on timing: the wait ends on what the file holds.
    let filler = Frame::new(0x7FF, &[0xEE; 8]).unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        if text.lines().count() >= sent.len() {
            break;
        }
        plant.send(&filler).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    // SAFETY: kill(2) on the pid of a child we started and have not reaped.
    unsafe { libc::kill(logger.id() as libc::pid_t, libc::SIGINT) };
    let status = logger.wait().unwrap();
    let text = std::fs::read_to_string(&log).unwrap();
    // candump log lines: "(1700000000.000100) vcan0 301#0100"
    let logged: Vec<String> = text
        .lines()
        .map(|l| l.split_whitespace().nth(2).unwrap_or("").to_owned())
        .filter(|f| *f != filler.to_string())
        .collect();
    let expected: Vec<String> = sent.iter().map(|f| f.to_string()).collect();
    println!(
        "can.logger recorded {}/{} frames rollplant sent (exit {status}); log at {}",
        logged.len(),
        sent.len(),
        log.display()
    );
    assert_eq!(logged, expected, "log:\n{text}");
}
