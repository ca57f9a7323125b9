//! rollplant's generic DBC codec agrees with the real cantools, bit for bit, on every message of
//! `dbc/rollplant.dbc`, of the seven opendbc vehicle databases in `dbc/opendbc/` (copies of
//! `../shared/dbc/`) and of `tests/dbc/codec-features.dbc` (CAN FD, extended IDs, floats,
//! simple and extended multiplexing: what the vehicle files do not all have).
//!
//! Needs `.venv` from `scripts/python-env.sh` (or `ROLLPLANT_PYTHON`); without it these tests
//! fail with that instruction rather than skip, because cantools is the suite's independent
//! checker of the codec. One Python process per DBC and direction: all cases go in one batch.
//!
//! Per message, random raw values for every signal in the frame (integers anywhere in what the
//! bits hold, up to 2^52 in magnitude so that f64 carries them exactly; finite floats), with the
//! multiplexors set to values that select signals, so each multiplexed page is exercised:
//! 1. rollplant and cantools encode the same physical values into the same bytes;
//! 2. cantools decodes rollplant's bytes to the same signals and values, within half a step;
//! 3. rollplant decodes cantools' bytes to the same raw values and physical values.

mod common;

use std::collections::BTreeMap;
use std::path::PathBuf;

use rollplant::can::dbc::{Database, MessageDef};
use rollplant::can::{ByteOrder, ValueKind};
use serde_json::{Value, json};

/// A small deterministic generator (no dependency, same cases every run).
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn below(&mut self, n: u64) -> u64 {
        if n == 0 { 0 } else { self.next_u64() % n }
    }
}

/// Largest raw magnitude used: f64 holds every integer up to 2^53.
const RAW_LIMIT: i64 = 1 << 52;

fn dbc_files() -> Vec<PathBuf> {
    let repo = common::repo();
    let mut files = vec![
        repo.join("dbc/rollplant.dbc"),
        repo.join("tests/dbc/codec-features.dbc"),
    ];
    let mut opendbc: Vec<PathBuf> = std::fs::read_dir(repo.join("dbc/opendbc"))
        .expect("dbc/opendbc")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "dbc"))
        .collect();
    opendbc.sort();
    assert_eq!(opendbc.len(), 7, "the seven opendbc files of ../shared/dbc");
    files.extend(opendbc);
    files
}

fn load(path: &PathBuf) -> Database {
    let bytes = std::fs::read(path).unwrap();
    Database::parse(&rollplant::can::dbc::decode_text(&bytes))
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A random raw value the signal's bits hold (and f64 carries exactly), as the bits to write
/// and the physical value they stand for.
fn random_value(m: &MessageDef, k: usize, rng: &mut Rng) -> (u64, f64) {
    let l = m.signals()[k].layout();
    match l.kind() {
        ValueKind::Float32 => {
            let x = f32::from_bits(rng.next_u64() as u32);
            let x = if x.is_finite() { x } else { 1.5 };
            (
                u64::from(x.to_bits()),
                l.get(&f32_frame(l, x, m.frame_len())),
            )
        }
        ValueKind::Float64 => {
            let x = f64::from_bits(rng.next_u64());
            let x = if x.is_finite() { x } else { -2.25 };
            (x.to_bits(), x * l.factor() + l.offset())
        }
        _ => {
            let lo = l.raw_min().max(-RAW_LIMIT);
            let hi = l.raw_max().min(RAW_LIMIT);
            // Half the time the ends or zero, to reach the corners.
            let raw = match rng.below(8) {
                0 => lo,
                1 => hi,
                2 => 0i64.clamp(lo, hi),
                _ => lo + rng.below((hi - lo) as u64 + 1) as i64,
            };
            let mask = if l.bits() == 64 {
                u64::MAX
            } else {
                (1u64 << l.bits()) - 1
            };
            (raw as u64 & mask, l.raw_to_physical(raw))
        }
    }
}

fn f32_frame(l: rollplant::can::SignalLayout, x: f32, len: usize) -> Vec<u8> {
    let mut d = vec![0u8; len];
    l.put_bits(&mut d, u64::from(x.to_bits()));
    d
}

/// The values a multiplexor must hold to select at least one signal.
fn selecting_values(m: &MessageDef, switch: usize) -> Vec<u64> {
    let mut v: Vec<u64> = m
        .signals()
        .iter()
        .filter_map(|s| s.multiplexed())
        .filter(|c| c.switch == switch)
        .flat_map(|c| c.ranges.iter().flat_map(|&(a, b)| a..=b.min(a + 64)))
        .collect();
    v.sort_unstable();
    v.dedup();
    v
}

struct Case {
    message: usize,
    /// Physical values of the signals in the frame.
    values: BTreeMap<String, f64>,
    /// The raw bits of each, as rollplant wrote them.
    raw: BTreeMap<String, u64>,
    data: Vec<u8>,
}

/// One random frame of `m`: multiplexors first (each set to a value that selects something),
/// then every signal present under them.
fn case(m: &MessageDef, index: usize, rng: &mut Rng) -> Case {
    let mut data = vec![0u8; m.frame_len()];
    let mut values = BTreeMap::new();
    let mut raw = BTreeMap::new();
    let mut done = vec![false; m.signals().len()];
    // Multiplexor chains are short; each pass settles one more level.
    for _ in 0..=m.signals().len() {
        let mut progress = false;
        for (k, s) in m.signals().iter().enumerate() {
            if done[k] || !m.is_present(k, &data) {
                continue;
            }
            // Only once its own switch is settled.
            if let Some(c) = s.multiplexed()
                && !done[c.switch]
            {
                continue;
            }
            let l = s.layout();
            let (bits, phys) = if s.is_multiplexor() {
                let options = selecting_values(m, k);
                let v = if options.is_empty() {
                    random_value(m, k, rng).0
                } else {
                    options[rng.below(options.len() as u64) as usize]
                };
                (v, l.raw_to_physical(v as i64))
            } else {
                random_value(m, k, rng)
            };
            l.put_bits(&mut data, bits);
            values.insert(s.name().to_owned(), phys);
            raw.insert(s.name().to_owned(), bits);
            done[k] = true;
            progress = true;
        }
        if !progress {
            break;
        }
    }
    Case {
        message: index,
        values,
        raw,
        data,
    }
}

fn hex(d: &[u8]) -> String {
    d.iter().map(|b| format!("{b:02X}")).collect()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

/// Half a raw step (0 for floats, which must agree exactly up to the factor's rounding).
fn tolerance(l: &rollplant::can::SignalLayout, value: f64) -> f64 {
    if l.is_float() {
        value.abs() * 1e-12
    } else {
        l.factor().abs() / 2.0 + value.abs() * 1e-12
    }
}

#[derive(Default)]
struct Tally {
    messages: usize,
    frames: usize,
    signals: usize,
    multiplexed_frames: usize,
    fd_frames: usize,
    extended_frames: usize,
    motorola_signals: usize,
    float_signals: usize,
}

#[test]
fn cantools_reads_every_dbc_as_rollplant_does() {
    let mut compared = 0;
    for path in dbc_files() {
        let db = load(&path);
        let reply = common::run_json(
            "cantools_codec.py",
            &[path.to_str().unwrap(), "describe"],
            &json!(null),
        );
        let theirs = reply["messages"].as_array().unwrap();
        let name = path.file_name().unwrap().to_string_lossy();
        assert_eq!(theirs.len(), db.messages().len(), "{name}: message count");
        for m in db.messages() {
            let t = theirs
                .iter()
                .find(|t| t["name"] == m.name())
                .unwrap_or_else(|| panic!("{name}: cantools lacks {}", m.name()));
            let what = format!("{name} {}", m.name());
            assert_eq!(t["id"], u64::from(m.id().raw()), "{what} id");
            assert_eq!(t["extended"], m.id().is_extended(), "{what} extended");
            assert_eq!(t["fd"], m.is_fd(), "{what} CAN FD");
            assert_eq!(t["length"], m.len() as u64, "{what} length");
            assert_eq!(
                t["cycle_time_ms"].as_f64().filter(|&c| c > 0.0),
                m.cycle_time().map(|d| d.as_secs_f64() * 1e3),
                "{what} GenMsgCycleTime"
            );
            // GenMsgSendType by its name (cantools resolves the enum index the same way).
            assert_eq!(
                t["send_type"].as_str(),
                m.send().kind_name.as_deref(),
                "{what} GenMsgSendType"
            );
            if let Some(kind) = t["send_type"].as_str() {
                assert!(
                    m.send().kind.is_some(),
                    "{what}: send type {kind} is none rollplant knows"
                );
            }
            let sigs = t["signals"].as_array().unwrap();
            assert_eq!(sigs.len(), m.signals().len(), "{what} signal count");
            for s in m.signals() {
                let ts = sigs
                    .iter()
                    .find(|x| x["name"] == s.name())
                    .unwrap_or_else(|| panic!("{what}: cantools lacks {}", s.name()));
                let l = s.layout();
                let what = format!("{what}.{}", s.name());
                assert_eq!(ts["start"], u64::from(l.start_bit()), "{what} start");
                assert_eq!(ts["length"], u64::from(l.bits()), "{what} length");
                assert_eq!(
                    ts["little_endian"],
                    l.byte_order() == ByteOrder::Intel,
                    "{what} order"
                );
                assert_eq!(ts["is_float"], l.is_float(), "{what} float");
                if !l.is_float() {
                    assert_eq!(ts["signed"], l.is_signed(), "{what} signed");
                }
                assert_eq!(ts["scale"].as_f64(), Some(l.factor()), "{what} scale");
                assert_eq!(ts["offset"].as_f64(), Some(l.offset()), "{what} offset");
                let range = match (ts["min"].as_f64(), ts["max"].as_f64()) {
                    (Some(a), Some(b)) if a != 0.0 || b != 0.0 => Some((a, b)),
                    _ => None,
                };
                assert_eq!(range, l.range(), "{what} [min|max]");
                assert_eq!(ts["unit"].as_str().unwrap_or(""), s.unit(), "{what} unit");
                assert_eq!(
                    ts["is_multiplexer"].as_bool().unwrap(),
                    s.is_multiplexor(),
                    "{what} multiplexor"
                );
                match s.multiplexed() {
                    None => assert!(ts["multiplexer_signal"].is_null(), "{what} plain"),
                    Some(c) => {
                        assert_eq!(
                            ts["multiplexer_signal"],
                            m.signals()[c.switch].name(),
                            "{what} switch"
                        );
                        let ids: Vec<u64> = ts["multiplexer_ids"]
                            .as_array()
                            .unwrap()
                            .iter()
                            .map(|v| v.as_u64().unwrap())
                            .collect();
                        let ours: Vec<u64> = c.ranges.iter().flat_map(|&(a, b)| a..=b).collect();
                        assert_eq!(ids, ours, "{what} multiplexer ids");
                    }
                }
                if let Some(r) = ts["raw_initial"].as_f64() {
                    assert_eq!(s.start_raw(), Some(r), "{what} GenSigStartValue");
                }
                let choices: BTreeMap<i64, String> = s.value_names().iter().cloned().collect();
                let theirs: BTreeMap<i64, String> = ts["choices"]
                    .as_object()
                    .map(|o| {
                        o.iter()
                            .map(|(k, v)| (k.parse().unwrap(), v.as_str().unwrap().to_owned()))
                            .collect()
                    })
                    .unwrap_or_default();
                assert_eq!(theirs, choices, "{what} VAL_");
                compared += 1;
            }
        }
    }
    println!("cantools and rollplant read {compared} signals alike");
}

#[test]
fn every_frame_agrees_with_cantools_bit_for_bit() {
    let mut rng = Rng(0x5EED_CAFE_F00D_1234);
    let mut total = Tally::default();
    for path in dbc_files() {
        let db = load(&path);
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let mut cases = Vec::new();
        for (k, m) in db.messages().iter().enumerate() {
            if m.signals().is_empty() {
                continue;
            }
            // More frames for multiplexed messages (one page each is not enough) and for the
            // features file (its floats and FD layouts are rare elsewhere).
            let n = match (
                name.as_str(),
                m.signals().iter().any(|s| s.is_multiplexor()),
            ) {
                ("codec-features.dbc", _) => 40,
                (_, true) => 12,
                _ => 4,
            };
            cases.extend((0..n).map(|_| case(m, k, &mut rng)));
        }
        let request: Vec<Value> = cases
            .iter()
            .map(|c| {
                json!({
                    "name": db.messages()[c.message].name(),
                    "values": c.values,
                    "data": hex(&c.data),
                })
            })
            .collect();
        let reply = common::run_json(
            "cantools_codec.py",
            &[path.to_str().unwrap(), "roundtrip"],
            &json!(request),
        );
        let reply = reply.as_array().unwrap();
        assert_eq!(reply.len(), cases.len());
        let mut t = Tally::default();
        let mut seen = std::collections::BTreeSet::new();
        for (c, r) in cases.iter().zip(reply) {
            let m = &db.messages()[c.message];
            let what = format!("{name} {}", m.name());
            seen.insert(c.message);
            // 1. The same bytes (cantools writes the DBC length; the rest is FD padding).
            let theirs = unhex(r["data"].as_str().unwrap());
            assert_eq!(
                hex(&c.data[..m.len()]),
                hex(&theirs),
                "{what}: values {:?}",
                c.values
            );
            assert!(c.data[m.len()..].iter().all(|&b| b == 0), "{what} padding");
            // 2. cantools decodes rollplant's bytes to the same signals and values.
            let decoded = r["decoded"].as_object().unwrap();
            let names: Vec<&String> = decoded.keys().collect();
            let ours: Vec<&String> = c.values.keys().collect();
            assert_eq!(names, ours, "{what}: signals in the frame");
            for (s, v) in &c.values {
                let l = m.signal(s).unwrap().layout();
                let got = decoded[s].as_f64().unwrap();
                assert!(
                    (got - v).abs() <= tolerance(&l, *v),
                    "{what}.{s}: cantools decoded {got}, rollplant encoded {v}"
                );
            }
            // 3. rollplant decodes cantools' bytes to the same raw bits and values.
            let mut padded = theirs.clone();
            padded.resize(m.frame_len(), 0);
            for (k, s) in m.signals().iter().enumerate() {
                let present = m.is_present(k, &padded);
                assert_eq!(
                    present,
                    c.values.contains_key(s.name()),
                    "{what}.{}: presence",
                    s.name()
                );
                if !present {
                    continue;
                }
                let l = s.layout();
                assert_eq!(
                    l.get_bits(&padded),
                    c.raw[s.name()],
                    "{what}.{} raw",
                    s.name()
                );
                let v = c.values[s.name()];
                let got = l.get(&padded);
                assert!(
                    (got - v).abs() <= tolerance(&l, v) || (got.is_nan() && v.is_nan()),
                    "{what}.{}: rollplant decoded {got}, expected {v}",
                    s.name()
                );
                t.signals += 1;
                t.motorola_signals += usize::from(l.byte_order() == ByteOrder::Motorola);
                t.float_signals += usize::from(l.is_float());
            }
            t.frames += 1;
            t.multiplexed_frames += usize::from(m.signals().iter().any(|s| s.is_multiplexor()));
            t.fd_frames += usize::from(m.is_fd());
            t.extended_frames += usize::from(m.id().is_extended());
        }
        t.messages = seen.len();
        println!(
            "{name}: {} messages, {} frames ({} multiplexed, {} CAN FD, {} extended ID), {} signals \
             ({} Motorola, {} float) agree with cantools",
            t.messages,
            t.frames,
            t.multiplexed_frames,
            t.fd_frames,
            t.extended_frames,
            t.signals,
            t.motorola_signals,
            t.float_signals
        );
        total.messages += t.messages;
        total.frames += t.frames;
        total.signals += t.signals;
        total.multiplexed_frames += t.multiplexed_frames;
        total.fd_frames += t.fd_frames;
        total.extended_frames += t.extended_frames;
        total.motorola_signals += t.motorola_signals;
        total.float_signals += t.float_signals;
    }
    println!(
        "in all: {} messages, {} frames ({} multiplexed, {} CAN FD, {} extended ID), {} signal values \
         ({} Motorola, {} float), every byte equal both ways",
        total.messages,
        total.frames,
        total.multiplexed_frames,
        total.fd_frames,
        total.extended_frames,
        total.signals,
        total.motorola_signals,
        total.float_signals
    );
    // The features the vehicle files lack were all reached.
    assert!(total.fd_frames > 0 && total.extended_frames > 0 && total.float_signals > 0);
    assert!(total.multiplexed_frames > 50 && total.motorola_signals > 1000);
}
