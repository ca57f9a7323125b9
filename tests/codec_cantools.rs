//! rollplant's codec agrees with the real cantools on `dbc/rollplant.dbc`.
//!
//! Needs `.venv` from `scripts/python-env.sh` (or `ROLLPLANT_PYTHON`); without it these tests
//! fail with that instruction rather than skip, because cantools is the suite's independent
//! checker of the codec. One Python process per direction: all cases go in one JSON batch.
//!
//! Values are chosen per signal: the DBC `[min|max]` ends, zero, the physical values of the raw
//! extremes, random values inside `[min|max]` and inside the raw range, every enum value and
//! the raw values past the last one, and (Rust to cantools only) values beyond the raw range,
//! which the codec must saturate.

mod common;

use std::collections::BTreeMap;
use std::time::Duration;

use rollplant::can::{
    AbarCmd, BarMode, BarState, Codec, DecodeError, FaultBits, Frame, Motion, PlantCtrl, PlantMode,
    PlantStatus, Position, RollState, RunCommand, SteerCmd, WheelLoads, e2e,
};
use serde_json::{Value, json};

type Values = BTreeMap<String, f64>;

const KMH: f64 = 3.6;

/// Signals whose typed field is an integer code (exact comparison, integer test values).
fn is_coded(signal: &str) -> bool {
    matches!(
        signal,
        "Counter"
            | "SteerCounterEcho"
            | "RunCommand"
            | "BarMode"
            | "Mode"
            | "TickCounter"
            | "OverrunCount"
    ) || FaultBits::NAMED.iter().any(|(_, n)| *n == signal)
}

fn run_cmd(raw: f64) -> Option<RunCommand> {
    [RunCommand::Pause, RunCommand::Run, RunCommand::Reset]
        .get(raw as usize)
        .copied()
}

fn bar_mode(raw: f64) -> Option<BarMode> {
    [BarMode::None, BarMode::Passive, BarMode::Active]
        .get(raw as usize)
        .copied()
}

fn plant_mode(raw: f64) -> Option<PlantMode> {
    [
        PlantMode::Idle,
        PlantMode::Running,
        PlantMode::Paused,
        PlantMode::Faulted,
    ]
    .get(raw as usize)
    .copied()
}

/// Builds the typed message from DBC-unit values and encodes it; `None` if the values cannot
/// be expressed in the typed message (an enum value the Rust enum does not have).
fn encode_typed(c: &Codec, name: &str, v: &Values) -> Option<Frame> {
    let g = |s: &str| v[s];
    let deg = |s: &str| v[s].to_radians();
    Some(match name {
        "STEER_CMD" => c.encode(&SteerCmd {
            road_wheel_angle: deg("RoadWheelAngle"),
            counter: g("Counter") as u8,
        }),
        "ABAR_CMD" => c.encode(&AbarCmd {
            bar_torque_front: g("BarTorqueFront"),
            bar_torque_rear: g("BarTorqueRear"),
            counter: g("Counter") as u8,
        }),
        "PLANT_CTRL" => c.encode(&PlantCtrl {
            run: run_cmd(g("RunCommand"))?,
            speed_setpoint: g("SpeedSetpoint") / KMH,
            bar_mode: bar_mode(g("BarMode"))?,
        }),
        "ROLL_STATE" => c.encode(&RollState {
            roll_angle: deg("RollAngle"),
            roll_rate: deg("RollRate"),
            lateral_accel: g("LateralAccel"),
            counter: g("Counter") as u8,
            steer_echo: g("SteerCounterEcho") as u8,
        }),
        "WHEEL_LOADS" => c.encode(&WheelLoads {
            front_left: g("WheelLoadFL"),
            front_right: g("WheelLoadFR"),
            rear_left: g("WheelLoadRL"),
            rear_right: g("WheelLoadRR"),
        }),
        "MOTION" => c.encode(&Motion {
            speed: g("Speed") / KMH,
            sideslip: deg("SideslipAngle"),
            yaw_rate: deg("YawRate"),
            pitch: deg("PitchAngle"),
        }),
        "POSITION" => c.encode(&Position {
            x: g("PositionX"),
            y: g("PositionY"),
        }),
        "BAR_STATE" => c.encode(&BarState {
            force_front: g("BarForceFront"),
            force_rear: g("BarForceRear"),
            load_transfer_front: g("LoadTransferFront"),
            load_transfer_rear: g("LoadTransferRear"),
        }),
        "PLANT_STATUS" => {
            let mut faults = FaultBits::NONE;
            for (bit, n) in FaultBits::NAMED {
                if g(n) != 0.0 {
                    faults |= bit;
                }
            }
            let lateness = g("WorstLatenessUs");
            c.encode(&PlantStatus {
                tick_counter: g("TickCounter") as u64,
                overrun_count: g("OverrunCount") as u32,
                worst_lateness: Duration::try_from_secs_f64(lateness * 1e-6).unwrap_or_default(),
                mode: plant_mode(g("Mode"))?,
                faults,
            })
        }
        other => panic!("no typed message for {other}"),
    })
}

/// Decodes a frame as the typed message `name` and returns its fields in DBC units.
fn decode_typed(c: &Codec, name: &str, f: &Frame) -> Result<Values, DecodeError> {
    let mut v = Values::new();
    let mut put = |s: &str, x: f64| {
        v.insert(s.to_owned(), x);
    };
    match name {
        "STEER_CMD" => {
            let m: SteerCmd = c.decode(f)?;
            put("RoadWheelAngle", m.road_wheel_angle.to_degrees());
            put("Counter", f64::from(m.counter));
        }
        "ABAR_CMD" => {
            let m: AbarCmd = c.decode(f)?;
            put("BarTorqueFront", m.bar_torque_front);
            put("BarTorqueRear", m.bar_torque_rear);
            put("Counter", f64::from(m.counter));
        }
        "PLANT_CTRL" => {
            let m: PlantCtrl = c.decode(f)?;
            put("RunCommand", run_index(m.run));
            put("SpeedSetpoint", m.speed_setpoint * KMH);
            put("BarMode", bar_index(m.bar_mode));
        }
        "ROLL_STATE" => {
            let m: RollState = c.decode(f)?;
            put("RollAngle", m.roll_angle.to_degrees());
            put("RollRate", m.roll_rate.to_degrees());
            put("LateralAccel", m.lateral_accel);
            put("Counter", f64::from(m.counter));
            put("SteerCounterEcho", f64::from(m.steer_echo));
        }
        "WHEEL_LOADS" => {
            let m: WheelLoads = c.decode(f)?;
            put("WheelLoadFL", m.front_left);
            put("WheelLoadFR", m.front_right);
            put("WheelLoadRL", m.rear_left);
            put("WheelLoadRR", m.rear_right);
        }
        "MOTION" => {
            let m: Motion = c.decode(f)?;
            put("Speed", m.speed * KMH);
            put("SideslipAngle", m.sideslip.to_degrees());
            put("YawRate", m.yaw_rate.to_degrees());
            put("PitchAngle", m.pitch.to_degrees());
        }
        "POSITION" => {
            let m: Position = c.decode(f)?;
            put("PositionX", m.x);
            put("PositionY", m.y);
        }
        "BAR_STATE" => {
            let m: BarState = c.decode(f)?;
            put("BarForceFront", m.force_front);
            put("BarForceRear", m.force_rear);
            put("LoadTransferFront", m.load_transfer_front);
            put("LoadTransferRear", m.load_transfer_rear);
        }
        "PLANT_STATUS" => {
            let m: PlantStatus = c.decode(f)?;
            put("TickCounter", m.tick_counter as f64);
            put("OverrunCount", f64::from(m.overrun_count));
            put("WorstLatenessUs", m.worst_lateness.as_secs_f64() * 1e6);
            put("Mode", plant_mode_index(m.mode));
            for (bit, n) in FaultBits::NAMED {
                put(n, f64::from(u8::from(m.faults.contains(bit))));
            }
        }
        other => panic!("no typed message for {other}"),
    }
    Ok(v)
}

fn run_index(r: RunCommand) -> f64 {
    match r {
        RunCommand::Pause => 0.0,
        RunCommand::Run => 1.0,
        RunCommand::Reset => 2.0,
    }
}

fn bar_index(b: BarMode) -> f64 {
    match b {
        BarMode::None => 0.0,
        BarMode::Passive => 1.0,
        BarMode::Active => 2.0,
    }
}

fn plant_mode_index(m: PlantMode) -> f64 {
    match m {
        PlantMode::Idle => 0.0,
        PlantMode::Running => 1.0,
        PlantMode::Paused => 2.0,
        PlantMode::Faulted => 3.0,
    }
}

/// A small deterministic generator (no dependency, same cases every run).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    fn between(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }

    fn int(&mut self, lo: f64, hi: f64) -> f64 {
        (lo + ((hi - lo + 1.0) * self.next()).floor()).min(hi)
    }
}

struct Case {
    message: String,
    values: Values,
    /// Inside the raw range, so cantools can encode it too.
    in_raw_span: bool,
}

/// Test values for one signal. `(value, in_raw_span)`.
fn signal_values(sig: &rollplant::can::dbc::SignalDef, rng: &mut Rng) -> Vec<(f64, bool)> {
    let l = sig.layout();
    let (min, max) = l.range();
    let (raw_lo, raw_hi) = l.raw_span();
    let mut out = Vec::new();
    if is_coded(sig.name()) {
        let (lo, hi) = (raw_lo.max(min), raw_hi.min(max));
        out.extend([lo, hi].map(|v| (v, true)));
        if sig.value_names().is_empty() {
            out.extend((0..4).map(|_| (rng.int(lo, hi), true)));
        } else {
            out.extend(sig.value_names().iter().map(|(raw, _)| (*raw as f64, true)));
            // Raw values past the table: encodable by cantools, rejected by rollplant.
            if max < raw_hi {
                out.extend([(max + 1.0, true), (raw_hi, true)]);
            }
        }
        return out;
    }
    out.extend([min, max, raw_lo, raw_hi].map(|v| (v, true)));
    if raw_lo <= 0.0 && 0.0 <= raw_hi {
        out.push((0.0, true));
    }
    out.extend((0..6).map(|_| (rng.between(min, max), true)));
    out.extend((0..3).map(|_| (rng.between(raw_lo, raw_hi), true)));
    let span = raw_hi - raw_lo;
    out.extend([raw_hi + 0.37 * span, raw_lo - 0.37 * span, 1e12, -1e12].map(|v| (v, false)));
    out
}

fn cases(codec: &Codec) -> Vec<Case> {
    let mut rng = Rng(0x5EED_CAFE_F00D_1234);
    let mut out = Vec::new();
    for m in codec.database().messages() {
        let inputs: Vec<_> = m
            .signals()
            .iter()
            .filter(|s| s.name() != "Checksum")
            .collect();
        for target in &inputs {
            for (value, in_raw_span) in signal_values(target, &mut rng) {
                // The other signals at a random valid value.
                let mut values = Values::new();
                for s in &inputs {
                    let (min, max) = s.layout().range();
                    let v = if is_coded(s.name()) {
                        match s.value_names().first() {
                            Some((raw, _)) => *raw as f64,
                            None => rng.int(min, max),
                        }
                    } else {
                        rng.between(min, max)
                    };
                    values.insert(s.name().to_owned(), v);
                }
                values.insert(target.name().to_owned(), value);
                out.push(Case {
                    message: m.name().to_owned(),
                    values,
                    in_raw_span,
                });
            }
        }
    }
    out
}

fn hex(f: &Frame) -> String {
    f.data().iter().map(|b| format!("{b:02X}")).collect()
}

fn from_hex(id: u16, s: &str) -> Frame {
    let bytes: Vec<u8> = (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect();
    Frame::new(u32::from(id), &bytes).unwrap()
}

fn values_of(v: &Value) -> Values {
    v.as_object()
        .unwrap()
        .iter()
        .map(|(k, x)| (k.clone(), x.as_f64().unwrap()))
        .collect()
}

fn dbc_arg() -> String {
    common::dbc_path().to_str().unwrap().to_owned()
}

#[test]
fn cantools_reads_the_dbc_as_rollplant_does() {
    let codec = Codec::embedded().unwrap();
    let reply = common::run_json("cantools_codec.py", &[&dbc_arg(), "describe"], &json!(null));
    eprintln!("cantools {}", reply["cantools_version"]);
    let theirs = reply["messages"].as_array().unwrap();
    let ours = codec.database().messages();
    assert_eq!(theirs.len(), ours.len(), "message count");
    for m in ours {
        let t = theirs
            .iter()
            .find(|t| t["name"] == m.name())
            .unwrap_or_else(|| panic!("cantools lacks {}", m.name()));
        assert_eq!(t["id"], u64::from(m.id()), "{} id", m.name());
        assert_eq!(t["extended"], false, "{}", m.name());
        assert_eq!(t["dlc"], u64::from(m.dlc()), "{} dlc", m.name());
        let cycle = m.cycle_time().map(|d| d.as_millis() as u64);
        assert_eq!(
            t["cycle_time_ms"].as_u64(),
            cycle,
            "{} GenMsgCycleTime",
            m.name()
        );
        let sigs = t["signals"].as_array().unwrap();
        assert_eq!(sigs.len(), m.signals().len(), "{} signal count", m.name());
        for s in m.signals() {
            let ts = sigs
                .iter()
                .find(|x| x["name"] == s.name())
                .unwrap_or_else(|| panic!("cantools lacks {}.{}", m.name(), s.name()));
            let l = s.layout();
            let what = format!("{}.{}", m.name(), s.name());
            assert_eq!(ts["start"], u64::from(l.start_bit()), "{what} start");
            assert_eq!(ts["length"], u64::from(l.bits()), "{what} length");
            assert_eq!(ts["little_endian"], true, "{what}");
            assert_eq!(ts["is_float"], false, "{what}");
            assert_eq!(ts["signed"], l.is_signed(), "{what} signed");
            assert_eq!(ts["scale"].as_f64(), Some(l.factor()), "{what} scale");
            assert_eq!(ts["offset"].as_f64(), Some(l.offset()), "{what} offset");
            assert_eq!(ts["min"].as_f64(), Some(l.range().0), "{what} min");
            assert_eq!(ts["max"].as_f64(), Some(l.range().1), "{what} max");
            assert_eq!(ts["unit"].as_str().unwrap_or(""), s.unit(), "{what} unit");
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
        }
    }
}

#[test]
fn cantools_decodes_what_rollplant_encodes() {
    let codec = Codec::embedded().unwrap();
    let cases: Vec<(Case, Frame)> = cases(&codec)
        .into_iter()
        .filter_map(|c| encode_typed(&codec, &c.message, &c.values).map(|f| (c, f)))
        .collect();
    let request: Vec<Value> = cases
        .iter()
        .map(|(_, f)| json!({"id": f.id(), "data": hex(f)}))
        .collect();
    let reply = common::run_json(
        "cantools_codec.py",
        &[&dbc_arg(), "decode"],
        &json!(request),
    );
    let reply = reply.as_array().unwrap();
    assert_eq!(reply.len(), cases.len());
    let mut saturated = 0;
    for ((case, frame), r) in cases.iter().zip(reply) {
        assert_eq!(r["name"], case.message.as_str());
        let m = codec.database().message(&case.message).unwrap();
        if m.signal("Checksum").is_ok() {
            assert_eq!(r["crc_ok"], true, "{} {frame}: CRC", case.message);
        }
        let theirs = values_of(&r["signals"]);
        for (name, &value) in &case.values {
            let l = m.signal(name).unwrap().layout();
            let (lo, hi) = l.raw_span();
            let expected = value.clamp(lo, hi);
            saturated += usize::from(expected != value);
            let got = theirs[name];
            let tol = if is_coded(name) {
                0.0
            } else {
                l.factor() / 2.0 + 1e-9 * expected.abs().max(1.0)
            };
            assert!(
                (got - expected).abs() <= tol,
                "{}.{name}: rollplant encoded {value} as {frame}, cantools reads {got}, \
                 expected {expected} +- {tol}",
                case.message
            );
        }
    }
    eprintln!(
        "{} frames encoded by rollplant agree with cantools ({saturated} saturated values)",
        cases.len()
    );
    assert!(saturated > 0, "no saturation case ran");
}

#[test]
fn rollplant_decodes_what_cantools_encodes() {
    let codec = Codec::embedded().unwrap();
    let cases: Vec<Case> = cases(&codec)
        .into_iter()
        .filter(|c| c.in_raw_span)
        .collect();
    let request: Vec<Value> = cases
        .iter()
        .map(|c| json!({"name": c.message, "signals": c.values}))
        .collect();
    let reply = common::run_json(
        "cantools_codec.py",
        &[&dbc_arg(), "encode"],
        &json!(request),
    );
    let reply = reply.as_array().unwrap();
    assert_eq!(reply.len(), cases.len());
    let (mut accepted, mut rejected) = (0, 0);
    for (case, r) in cases.iter().zip(reply) {
        let m = codec.database().message(&case.message).unwrap();
        let frame = from_hex(m.id(), r["data"].as_str().unwrap());
        let theirs = values_of(&r["signals"]);

        // Signal level: the same bits and the same physical value, to the last bit.
        let mut ours = [0u8; 8];
        for s in m.signals() {
            let l = s.layout();
            let mut data = [0u8; 8];
            data[..frame.len()].copy_from_slice(frame.data());
            assert_eq!(
                l.get(&data).to_bits(),
                theirs[s.name()].to_bits(),
                "{}.{} of {frame}: rollplant {} vs cantools {}",
                case.message,
                s.name(),
                l.get(&data),
                theirs[s.name()]
            );
            if let Some(v) = case.values.get(s.name()) {
                l.put(&mut ours, *v);
            }
        }
        if m.signal("Checksum").is_ok() {
            e2e::protect(&mut ours);
        }
        assert_eq!(
            &ours[..frame.len()],
            frame.data(),
            "{}: rollplant and cantools encode {:?} differently",
            case.message,
            case.values
        );

        // Typed level: SI fields, unit conversion, range checks.
        let out_of_range: Vec<&str> = m
            .signals()
            .iter()
            .filter(|s| {
                let v = theirs[s.name()];
                let names = s.value_names();
                !s.layout().in_range(v)
                    || (!names.is_empty() && !names.iter().any(|(raw, _)| *raw as f64 == v))
            })
            .map(|s| s.name())
            .collect();
        match decode_typed(&codec, &case.message, &frame) {
            Ok(typed) => {
                assert!(
                    out_of_range.is_empty(),
                    "{}: accepted {frame} although {out_of_range:?} are out of range",
                    case.message
                );
                for (name, &got) in &typed {
                    let l = m.signal(name).unwrap().layout();
                    let want = theirs[name];
                    let tight = 1e-9 * l.factor().max(want.abs() * 1e-6);
                    assert!(
                        (got - want).abs() <= tight,
                        "{}.{name}: rollplant {got} vs cantools {want}",
                        case.message
                    );
                    let input = case.values[name];
                    assert!(
                        (got - input).abs() <= l.factor() / 2.0 + 1e-9 * input.abs().max(1.0),
                        "{}.{name}: sent {input}, decoded {got}",
                        case.message
                    );
                }
                accepted += 1;
            }
            Err(DecodeError::OutOfRange { signal, value, .. }) => {
                assert!(
                    out_of_range.contains(&signal),
                    "{}: rejected {signal} = {value} of {frame}, out of range are {out_of_range:?}",
                    case.message
                );
                assert_eq!(value.to_bits(), theirs[signal].to_bits(), "{signal}");
                rejected += 1;
            }
            Err(e) => panic!("{}: {frame} from cantools: {e}", case.message),
        }
    }
    eprintln!(
        "{} frames encoded by cantools: {accepted} decoded by rollplant, {rejected} rejected as \
         out of range",
        cases.len()
    );
    assert!(accepted > 0 && rejected > 0);
}

#[test]
fn the_documented_out_of_range_commands() {
    let codec = Codec::embedded().unwrap();
    let request = json!([
        {"name": "STEER_CMD", "signals": {"RoadWheelAngle": 90.0, "Counter": 4}},
        {"name": "ABAR_CMD", "signals": {"BarTorqueFront": 5000.0, "BarTorqueRear": 0.0, "Counter": 0}},
        {"name": "PLANT_CTRL", "signals": {"RunCommand": 1, "SpeedSetpoint": 250.0, "BarMode": 1}},
    ]);
    let reply = common::run_json("cantools_codec.py", &[&dbc_arg(), "encode"], &request);
    let signals = ["RoadWheelAngle", "BarTorqueFront", "SpeedSetpoint"];
    let names = ["STEER_CMD", "ABAR_CMD", "PLANT_CTRL"];
    for ((r, signal), name) in reply.as_array().unwrap().iter().zip(signals).zip(names) {
        let m = codec.database().message(name).unwrap();
        let frame = from_hex(m.id(), r["data"].as_str().unwrap());
        match decode_typed(&codec, name, &frame) {
            Err(DecodeError::OutOfRange { signal: s, .. }) => assert_eq!(s, signal),
            other => panic!("{name} {frame}: {other:?}"),
        }
    }
}
