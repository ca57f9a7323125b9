//! rollplant's candump logs are read the same by `socketcan::dump::Reader`, python-can, cantools
//! (its log reader and the `cantools decode` command) and can-utils' `log2asc`, extended-ID and
//! CAN FD lines included, and rollplant reads what python-can writes.
//!
//! The python-can and cantools parts need `.venv` from `scripts/python-env.sh` (or
//! `ROLLPLANT_PYTHON`), the log2asc part can-utils (`scripts/install-deps.sh --test`); each fails
//! with that instruction without it.

mod common;

use std::fs;
use std::path::PathBuf;

use common::bus::Bus;
use rollplant::bus::quantity::{Output, OutputValues};
use rollplant::can::candump::{CandumpLine, CandumpWriter, Direction, read_log};
use rollplant::can::{CanId, Frame};
use serde_json::{Value, json};
use socketcan::EmbeddedFrame;

/// One frame of every message of the DBC, 1.5 ms apart from an epoch-like start.
fn sample(bus: &Bus) -> Vec<(u64, Frame)> {
    let mut out = OutputValues::default();
    let values = [
        (Output::RollAngle, 2.5),
        (Output::RollRate, -4.0),
        (Output::LateralAccel, 5.5),
        (Output::SteerCounterEcho, 7.0),
        (Output::WheelLoadFl, 3500.0),
        (Output::WheelLoadFr, 5100.5),
        (Output::WheelLoadRl, 0.0),
        (Output::WheelLoadRr, 4400.0),
        (Output::Speed, 79.2),
        (Output::Sideslip, 0.57),
        (Output::YawRate, -11.46),
        (Output::PitchAngle, 0.229),
        (Output::PositionX, 1234.567),
        (Output::PositionY, -89.001),
        (Output::BarForceFront, 2100.0),
        (Output::BarForceRear, -1500.0),
        (Output::LoadTransferFront, 0.42),
        (Output::LoadTransferRear, -0.9999),
        (Output::TickCounter, 123_456.0),
        (Output::OverrunCount, 2.0),
        (Output::WorstLatenessUs, 345.0),
        (Output::Mode, 1.0),
        (Output::FaultWheelLiftOff, 1.0),
    ];
    for (q, v) in values {
        out.set(q, v);
    }
    let mut frames = vec![
        bus.steer(10.0, 1),
        bus.abar(1200.0, -800.25, 9),
        bus.ctrl(1.0, 80.0, 2.0),
    ];
    frames.extend(
        bus.profile
            .outputs()
            .iter()
            .map(|m| m.encode(&out.0, 15, 0)),
    );
    frames
        .into_iter()
        .enumerate()
        .map(|(i, f)| (1_700_000_000_000_100_000 + i as u64 * 1_500_000, f))
        .collect()
}

fn temp(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name)
}

fn write_sample(name: &str) -> (PathBuf, Vec<(u64, Frame)>) {
    let frames = sample(&Bus::new());
    let path = temp(name);
    let mut w = CandumpWriter::new(fs::File::create(&path).unwrap());
    for (t, f) in &frames {
        w.write(*t, "vcan0", f).unwrap();
    }
    w.into_inner().unwrap();
    (path, frames)
}

fn hex(data: &[u8]) -> String {
    data.iter().map(|b| format!("{b:02X}")).collect()
}

#[test]
fn socketcan_dump_reader_agrees() {
    let (path, frames) = write_sample("socketcan.log");
    let theirs: Vec<_> = socketcan::dump::Reader::from_file(&path)
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(theirs.len(), frames.len());
    let ours = read_log(fs::read(&path).unwrap().as_slice()).unwrap();
    for (((t, f), r), mine) in frames.iter().zip(&theirs).zip(&ours) {
        assert_eq!(r.t_us, t / 1000);
        assert_eq!(r.device, "vcan0");
        let socketcan::CanAnyFrame::Normal(df) = &r.frame else {
            panic!("not a data frame: {r}");
        };
        assert_eq!(
            df.id(),
            socketcan::Id::Standard(socketcan::StandardId::new(f.id() as u16).unwrap())
        );
        assert_eq!(df.data(), f.data());
        // socketcan's rendering of the record parses back to ours.
        let line = r.to_string();
        assert_eq!(rollplant::can::candump::parse_line(&line).unwrap(), *mine);
    }
}

#[test]
fn python_can_reads_rollplant_logs() {
    let (path, frames) = write_sample("python-can-read.log");
    let reply = common::run_json(
        "candump_python_can.py",
        &["read", path.to_str().unwrap()],
        &json!(null),
    );
    let theirs = reply.as_array().unwrap();
    assert_eq!(theirs.len(), frames.len());
    for ((t, f), r) in frames.iter().zip(theirs) {
        assert_eq!(r["timestamp_us"], t / 1000, "{r}");
        assert_eq!(r["channel"], "vcan0");
        assert_eq!(r["id"], u64::from(f.id()));
        assert_eq!(r["extended"], false);
        assert_eq!(r["data"], hex(f.data()));
    }
}

#[test]
fn rollplant_reads_python_can_logs() {
    let frames = sample(&Bus::new());
    let path = temp("python-can-written.log");
    let request: Vec<Value> = frames
        .iter()
        .map(|(t, f)| {
            json!({"timestamp_us": t / 1000, "channel": "vcan0", "id": f.id(), "data": hex(f.data())})
        })
        .collect();
    common::run_json(
        "candump_python_can.py",
        &["write", path.to_str().unwrap()],
        &json!(request),
    );
    let ours = read_log(fs::read(&path).unwrap().as_slice()).unwrap();
    assert_eq!(ours.len(), frames.len());
    for ((t, f), r) in frames.iter().zip(&ours) {
        assert_eq!(
            *r,
            CandumpLine {
                timestamp_ns: t / 1000 * 1000,
                interface: "vcan0".into(),
                frame: *f,
                // python-can 4.6 appends the direction of every frame.
                direction: Some(Direction::Transmitted),
            }
        );
    }
}

#[test]
fn cantools_decode_reads_rollplant_logs() {
    let (path, frames) = write_sample("cantools-decode.log");
    let log = fs::read_to_string(&path).unwrap();
    let dbc = common::dbc_path();
    let out = common::run(
        &[
            "-m",
            "cantools",
            "decode",
            "--single-line",
            dbc.to_str().unwrap(),
        ],
        &log,
    );
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), frames.len(), "{out}");
    let expected = [
        "STEER_CMD(RoadWheelAngle: 10.0 deg, Counter: 1, Checksum: 73)",
        "ABAR_CMD(BarTorqueFront: 1200.0 N m, BarTorqueRear: -800.25 N m, Counter: 9",
        "PLANT_CTRL(RunCommand: Run, BarMode: Active, SpeedSetpoint: 80.0 km/h)",
        "ROLL_STATE(RollAngle: 2.5 deg, RollRate: -4.0 deg/s, LateralAccel: 5.5 m/s2, Counter: 15, SteerCounterEcho: 7",
        "WHEEL_LOADS(WheelLoadFL: 3500.0 N, WheelLoadFR: 5100.5 N, WheelLoadRL: 0.0 N",
        "MOTION(Speed: 79.2 km/h",
        "POSITION(PositionX: 1234.567 m, PositionY: -89.001 m)",
        "BAR_STATE(BarForceFront: 2100 N, BarForceRear: -1500 N, LoadTransferFront: 0.42",
        "PLANT_STATUS(TickCounter: 123456, OverrunCount: 2, WorstLatenessUs: 345 us, Mode: Running",
    ];
    for (line, want) in lines.iter().zip(expected) {
        assert!(
            line.contains(want),
            "cantools decode printed\n  {line}\nexpected it to contain\n  {want}"
        );
    }
    assert!(lines[8].contains("WheelLiftOff: 1") && lines[8].contains("Rollover: 0"));
}

/// Frames of every kind: classic and CAN FD (with and without bit-rate switch, up to 64 bytes),
/// standard and extended IDs (one extended ID below 0x800, which only the ID width tells apart).
fn mixed_sample() -> Vec<(u64, Frame)> {
    let ext = |raw| CanId::extended(raw).unwrap();
    let std_id = |raw| CanId::standard(raw).unwrap();
    let fd64: Vec<u8> = (0..64u8).map(|i| i.wrapping_mul(73) ^ 0xA5).collect();
    let frames = [
        Frame::classic(std_id(0x200), &[0xF6, 0xD7, 0x04, 0xE2, 0, 0, 0, 0]).unwrap(),
        Frame::classic(ext(0x18DA_F110), &[0x02, 0x10, 0x03]).unwrap(),
        Frame::classic(ext(0x123), &[]).unwrap(),
        Frame::fd(std_id(0x123), &fd64, true).unwrap(),
        Frame::fd(ext(0x1FFF_FFFF), &fd64[..12], false).unwrap(),
        Frame::fd(std_id(0x7FF), &[], false).unwrap(),
        Frame::fd(ext(0x0CF0_0400), &fd64[..48], true).unwrap(),
        Frame::fd(std_id(0x001), &fd64[..5], true).unwrap(),
        Frame::classic(ext(0), &[0xFF; 8]).unwrap(),
    ];
    frames
        .into_iter()
        .enumerate()
        .map(|(i, f)| (1_700_000_000_000_100_000 + i as u64 * 1_500_000, f))
        .collect()
}

fn write_mixed(name: &str) -> (PathBuf, Vec<(u64, Frame)>) {
    let frames = mixed_sample();
    let path = temp(name);
    let mut w = CandumpWriter::new(fs::File::create(&path).unwrap());
    for (t, f) in &frames {
        w.write(*t, "vcan0", f).unwrap();
    }
    w.into_inner().unwrap();
    (path, frames)
}

#[test]
fn extended_and_fd_lines_are_written_as_candump_writes_them() {
    let (path, _) = write_mixed("mixed-lines.log");
    let text = fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[1], "(1700000000.001600) vcan0 18DAF110#021003");
    assert_eq!(lines[2], "(1700000000.003100) vcan0 00000123#");
    assert!(
        lines[3].starts_with("(1700000000.004600) vcan0 123##1A5"),
        "{}",
        lines[3]
    );
    assert_eq!(lines[5], "(1700000000.007600) vcan0 7FF##0");
}

#[test]
fn socketcan_dump_reader_agrees_on_extended_and_fd_lines() {
    let (path, frames) = write_mixed("socketcan-mixed.log");
    let theirs: Vec<_> = socketcan::dump::Reader::from_file(&path)
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    let ours = read_log(fs::read(&path).unwrap().as_slice()).unwrap();
    assert_eq!(theirs.len(), frames.len());
    for (((t, f), r), mine) in frames.iter().zip(&theirs).zip(&ours) {
        assert_eq!(r.t_us, t / 1000);
        let (id, data, fd_brs) = match &r.frame {
            socketcan::CanAnyFrame::Normal(d) => (d.id(), d.data(), None),
            socketcan::CanAnyFrame::Fd(d) => (d.id(), d.data(), Some(d.is_brs())),
            other => panic!("not a data frame: {other:?}"),
        };
        let want = if f.is_extended() {
            socketcan::Id::Extended(socketcan::ExtendedId::new(f.id()).unwrap())
        } else {
            socketcan::Id::Standard(socketcan::StandardId::new(f.id() as u16).unwrap())
        };
        assert_eq!(id, want, "{f}");
        assert_eq!(data, f.data(), "{f}");
        assert_eq!(fd_brs, f.is_fd().then_some(f.bitrate_switch()), "{f}");
        // socketcan writes FD flags with FDF set (`##5`); we read that back as the same frame.
        let line = r.to_string();
        assert_eq!(
            rollplant::can::candump::parse_line(&line).unwrap(),
            *mine,
            "{line}"
        );
    }
}

#[test]
fn python_can_reads_extended_and_fd_lines() {
    let (path, frames) = write_mixed("python-can-mixed-read.log");
    let reply = common::run_json(
        "candump_python_can.py",
        &["read", path.to_str().unwrap()],
        &json!(null),
    );
    let theirs = reply.as_array().unwrap();
    assert_eq!(theirs.len(), frames.len());
    for ((t, f), r) in frames.iter().zip(theirs) {
        assert_eq!(r["timestamp_us"], t / 1000, "{r}");
        assert_eq!(r["channel"], "vcan0");
        assert_eq!(r["id"], u64::from(f.id()), "{r}");
        assert_eq!(r["extended"], f.is_extended(), "{r}");
        assert_eq!(r["fd"], f.is_fd(), "{r}");
        assert_eq!(r["brs"], f.bitrate_switch(), "{r}");
        assert_eq!(r["esi"], false, "{r}");
        assert_eq!(
            (r["remote"].clone(), r["error"].clone()),
            (json!(false), json!(false))
        );
        assert_eq!(r["dlc"], f.len(), "{r}");
        assert_eq!(r["data"], hex(f.data()), "{r}");
    }
}

#[test]
fn cantools_reads_extended_and_fd_lines() {
    let (path, frames) = write_mixed("cantools-mixed-read.log");
    let reply = common::run_json(
        "candump_python_can.py",
        &["cantools", path.to_str().unwrap()],
        &json!(null),
    );
    let theirs = reply.as_array().unwrap();
    assert_eq!(
        theirs.len(),
        frames.len(),
        "cantools skipped lines: {reply}"
    );
    for ((t, f), r) in frames.iter().zip(theirs) {
        assert_eq!(r["timestamp_us"], t / 1000, "{r}");
        assert_eq!(r["channel"], "vcan0");
        assert_eq!(r["id"], u64::from(f.id()), "{r}");
        assert_eq!(r["extended"], f.is_extended(), "{r}");
        assert_eq!(r["remote"], false, "{r}");
        assert_eq!(r["data"], hex(f.data()), "{r}");
    }
}

#[test]
fn log2asc_reads_extended_and_fd_lines() {
    let (path, frames) = write_mixed("log2asc-mixed.log");
    // -f: every frame as a CANFD line, so classic and FD frames show the same fields.
    let out = std::process::Command::new("log2asc")
        .arg("-f")
        .arg("-I")
        .arg(&path)
        .arg("vcan0")
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run log2asc ({e}): install can-utils (scripts/install-deps.sh --test)")
        });
    assert!(out.status.success(), "log2asc: {}", out.status);
    let text = String::from_utf8(out.stdout).unwrap();
    // `   0.001500 CANFD   1 Rx   18DAF110x   0 0 3  3 02 10 03   130000 ...`: ID ("x" for
    // extended), BRS, ESI, DLC code, length, data.
    let rows: Vec<Vec<&str>> = text
        .lines()
        .map(|l| l.split_whitespace().collect::<Vec<_>>())
        .filter(|t| t.get(1) == Some(&"CANFD"))
        .collect();
    assert_eq!(rows.len(), frames.len(), "{text}");
    for ((t, f), row) in frames.iter().zip(&rows) {
        let secs: f64 = row[0].parse().unwrap();
        let expected = (t - frames[0].0) as f64 / 1e9;
        assert!((secs - expected).abs() < 1e-6, "{row:?}");
        let id = if f.is_extended() {
            format!("{:X}x", f.id())
        } else {
            format!("{:X}", f.id())
        };
        assert_eq!(row[4], id, "{row:?}");
        assert_eq!(
            row[5],
            if f.bitrate_switch() { "1" } else { "0" },
            "{row:?}"
        );
        assert_eq!(row[6], "0", "{row:?}");
        let len: usize = row[8].parse().unwrap();
        assert_eq!(len, f.len(), "{row:?}");
        assert_eq!(row[9..9 + len].concat(), hex(f.data()), "{row:?}");
    }
}

#[test]
fn rollplant_reads_python_can_extended_and_fd_logs() {
    let frames = mixed_sample();
    let path = temp("python-can-mixed-written.log");
    let request: Vec<Value> = frames
        .iter()
        .map(|(t, f)| {
            json!({
                "timestamp_us": t / 1000,
                "channel": "vcan0",
                "id": f.id(),
                "extended": f.is_extended(),
                "fd": f.is_fd(),
                "brs": f.bitrate_switch(),
                "data": hex(f.data()),
            })
        })
        .collect();
    common::run_json(
        "candump_python_can.py",
        &["write", path.to_str().unwrap()],
        &json!(request),
    );
    let text = fs::read_to_string(&path).unwrap();
    assert!(text.contains(" 18DAF110#021003 T\n"), "{text}");
    let ours = read_log(text.as_bytes()).unwrap();
    assert_eq!(ours.len(), frames.len());
    for ((t, f), r) in frames.iter().zip(&ours) {
        assert_eq!(
            *r,
            CandumpLine {
                timestamp_ns: t / 1000 * 1000,
                interface: "vcan0".into(),
                frame: *f,
                direction: Some(Direction::Transmitted),
            }
        );
    }
}

/// What `socketcan::dump` (4.0.0) does differently from our reader, the reasons src/can/candump.rs
/// keeps its own parser. If one of these starts failing, the crate changed: revisit that choice.
#[test]
fn socketcan_dump_gaps_that_keep_our_parser() {
    let theirs = |line: &str| {
        socketcan::dump::Reader::from_reader(line.as_bytes())
            .next_record()
            .map(|r| r.map(|r| r.frame))
    };
    use rollplant::can::candump::{LineError, parse_line};
    // A CAN FD payload of 9 bytes, which no DLC code gives: padded to 12 there, an error here.
    let nine = "(1700000000.000000) can0 123##0001122334455667788";
    let Ok(Some(socketcan::CanAnyFrame::Fd(padded))) = theirs(nine) else {
        panic!("socketcan::dump read {nine:?} differently")
    };
    assert_eq!(padded.data().len(), 12);
    assert_eq!(parse_line(nine), Err(LineError::BadFdLength(9)));
    // One error for every frame problem, without the offending text.
    for (line, ours) in [
        ("(1.000000) can0 800#00", LineError::BadId("800".into())),
        ("(1.000000) can0 100#0", LineError::BadData("0".into())),
        (
            "(1.000000) can0 100##G00",
            LineError::BadFdFlags("100##G00".into()),
        ),
    ] {
        assert!(
            matches!(
                theirs(line),
                Err(socketcan::dump::ParseError::InvalidCanFrame)
            ),
            "{line}"
        );
        assert_eq!(parse_line(line), Err(ours), "{line}");
    }
    // Text after the direction field is ignored there, an error here.
    let trailing = "(1.000000) can0 100#00 T extra";
    assert!(matches!(theirs(trailing), Ok(Some(_))));
    assert_eq!(
        parse_line(trailing),
        Err(LineError::Trailing("extra".into()))
    );
    // A tab between fields, or a blank line, is an error there.
    assert!(theirs("(1.000000)\tcan0 100#00").is_err());
    assert!(parse_line("(1.000000)\tcan0 100#00").is_ok());
    assert!(theirs("\n").is_err());
    assert_eq!(
        read_log("\n(1.000000) can0 100#00\n".as_bytes())
            .unwrap()
            .len(),
        1
    );
}
