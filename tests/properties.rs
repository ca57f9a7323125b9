//! Property tests: the decoder and the receive supervisor take any frame (any ID, any DLC, any
//! bytes, any time) without panicking, and accept only commands within their physical ranges;
//! on the default bus profile;
//! encoding saturates and round-trips; candump lines parse without panicking and round-trip.

use std::sync::LazyLock;

use proptest::prelude::*;
use rollplant::bus::BusProfile;
use rollplant::bus::quantity::{Input, InputValues, Output, OutputValues};
use rollplant::bus::supervision::{Commands, RejectKind, RxConfig, RxSupervisor};
use rollplant::can::candump::{CandumpWriter, parse_line, read_log};
use rollplant::can::{Frame, e2e};

const STEER_MAX_DEG: f64 = 40.0;
const TORQUE_MAX: f64 = 3000.0;
const SPEED_MAX_KMH: f64 = 200.0;

/// Parsed once: the DBC parse is the slow part of a debug build, not what is under test.
fn profile() -> &'static BusProfile {
    static PROFILE: LazyLock<BusProfile> = LazyLock::new(|| BusProfile::embedded().unwrap());
    &PROFILE
}

fn protect(bytes: &mut [u8; 8]) {
    bytes[7] = e2e::crc8_sae_j1850(&bytes[..7]);
}

/// Frames biased towards the plant's identifiers and DLCs, half of them with a valid CRC, so
/// that the deeper checks are reached rather than every frame stopping at the identifier.
fn frame() -> impl Strategy<Value = Frame> {
    let id = prop_oneof![
        3 => prop::sample::select(vec![0x100u32, 0x101, 0x102]),
        1 => prop::sample::select(vec![0x200u32, 0x201, 0x202, 0x203, 0x204, 0x205]),
        1 => 0u32..=0x7FF,
    ];
    let dlc = prop_oneof![3 => Just(8usize), 1 => Just(3usize), 1 => 0usize..=8];
    (id, dlc, any::<[u8; 8]>(), any::<bool>()).prop_map(|(id, dlc, mut bytes, fix_crc)| {
        if fix_crc {
            protect(&mut bytes);
        }
        Frame::new(id, &bytes[..dlc]).unwrap()
    })
}

#[derive(Debug, Clone)]
enum Event {
    Frame(Frame, u64),
    Timeouts(u64),
    ErrorFrames(u64),
    Require(usize, bool),
}

fn event() -> impl Strategy<Value = Event> {
    // Time steps from 0 (a burst) to seconds, and now and then a huge jump.
    let dt = prop_oneof![
        4 => 0u64..2_000_000,
        1 => 0u64..5_000_000_000,
        1 => any::<u64>(),
    ];
    prop_oneof![
        8 => (frame(), dt.clone()).prop_map(|(f, dt)| Event::Frame(f, dt)),
        1 => dt.prop_map(Event::Timeouts),
        1 => (0u64..5).prop_map(Event::ErrorFrames),
        1 => (0usize..3, any::<bool>()).prop_map(|(k, r)| Event::Require(k, r)),
    ]
}

/// Every known input value within its physical range (NaN: not carried).
fn in_physical_range(v: &InputValues) -> bool {
    let ok = |q: Input, lo: f64, hi: f64| {
        let x = v.get(q);
        x.is_nan() || (lo..=hi).contains(&x)
    };
    let code = |q: Input| {
        let x = v.get(q);
        x.is_nan() || [0.0, 1.0, 2.0].contains(&x)
    };
    ok(Input::RoadWheelAngle, -STEER_MAX_DEG, STEER_MAX_DEG)
        && ok(Input::BarTorqueFront, -TORQUE_MAX, TORQUE_MAX)
        && ok(Input::BarTorqueRear, -TORQUE_MAX, TORQUE_MAX)
        && ok(Input::SpeedSetpoint, 0.0, SPEED_MAX_KMH)
        && code(Input::RunCommand)
        && code(Input::BarMode)
}

/// Every command an accepted frame carries within its physical range, in SI units (the
/// limits converted, not the values, so that the comparison is exact at the limits).
fn commands_in_physical_range(c: &Commands) -> bool {
    let ok = |x: Option<f64>, lo: f64, hi: f64| x.is_none_or(|x| (lo..=hi).contains(&x));
    let code = |x: Option<f64>| x.is_none_or(|x| [0.0, 1.0, 2.0].contains(&x));
    let steer_max = STEER_MAX_DEG.to_radians();
    ok(c.road_wheel_angle, -steer_max, steer_max)
        && ok(c.bar_torque[0], -TORQUE_MAX, TORQUE_MAX)
        && ok(c.bar_torque[1], -TORQUE_MAX, TORQUE_MAX)
        && ok(c.speed_setpoint, 0.0, SPEED_MAX_KMH / 3.6)
        && code(c.run_command)
        && code(c.bar_mode)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn supervisor_never_panics_and_accepts_only_valid_commands(
        events in prop::collection::vec(event(), 1..300),
    ) {
        let p = profile();
        let mut sup = RxSupervisor::new(p, RxConfig::default());
        let mut now = 0u64;
        let mut fed = 0u64;
        for e in events {
            match e {
                Event::Frame(f, dt) => {
                    now = now.wrapping_add(dt);
                    fed += 1;
                    if let Ok(a) = sup.accept(&f, now) {
                        let v = a.commands;
                        prop_assert!(commands_in_physical_range(&v), "{f} accepted as {v:?}");
                    }
                }
                Event::Timeouts(dt) => {
                    now = now.wrapping_add(dt);
                    sup.check_timeouts(now, |_| {});
                }
                Event::ErrorFrames(n) => sup.note_error_frames(n),
                Event::Require(k, r) => sup.set_required(k, r, now),
            }
        }
        let c = sup.counts();
        let accepted: u64 = (0..p.inputs().len()).map(|k| c.accepted(k)).sum();
        prop_assert_eq!(accepted + c.rejected_total() + c.synchronising(), fed);
        let _ = sup.take_window_faults();
    }

    /// Arrival times in any order (a transport's timestamps can step back: a clock offset
    /// re-measured, frames from two sockets), with counters that step by one, and
    /// resynchronisations between: no panic, and every frame is counted once.
    #[test]
    fn supervisor_takes_arrival_times_in_any_order(
        times in prop::collection::vec((any::<u64>(), any::<bool>()), 1..200),
    ) {
        let mut sup = RxSupervisor::new(profile(), RxConfig::default());
        for (i, (t, resync)) in times.iter().enumerate() {
            let mut d = [0u8; 8];
            d[6] = (i % 16) as u8;
            protect(&mut d);
            let _ = sup.accept(&Frame::new(0x100, &d).unwrap(), *t);
            sup.check_timeouts(t.wrapping_mul(3), |_| {});
            if *resync {
                sup.resynchronise();
            }
        }
        let c = sup.counts();
        prop_assert_eq!(c.accepted(0) + c.rejected_total() + c.synchronising(), times.len() as u64);
    }

    /// With a good CRC and counter, a STEER_CMD is accepted exactly when its raw angle, read
    /// here from the bits independently of the codec, is within +-40 deg.
    #[test]
    fn steer_acceptance_is_exactly_the_range_check(
        payloads in prop::collection::vec(any::<[u8; 6]>(), 1..100),
    ) {
        let mut sup = RxSupervisor::new(profile(), RxConfig::default());
        for (i, p) in payloads.iter().enumerate() {
            let mut d = [0u8; 8];
            d[..6].copy_from_slice(p);
            d[6] = (d[6] & 0xF0) | (i % 16) as u8;
            protect(&mut d);
            let f = Frame::new(0x100, &d).unwrap();
            let raw = i32::from_le_bytes([d[0], d[1], d[2] & 0x0F, 0]) << 12 >> 12;
            let deg = f64::from(raw) * 0.001;
            let result = sup.accept(&f, i as u64 * 1_000_000);
            if i == 0 {
                // Held until the next frame shows the counter advancing.
                prop_assert_eq!(result.unwrap_err().kind(), RejectKind::Synchronising);
            } else if deg.abs() <= STEER_MAX_DEG {
                let angle = result.ok().filter(|a| a.message == 0).and_then(|a| a.commands.road_wheel_angle);
                let accepted = angle.is_some_and(|rad| (rad.to_degrees() - deg).abs() < 1e-9);
                prop_assert!(accepted, "{f} ({deg} deg) gave {result:?}");
            } else {
                prop_assert_eq!(result.unwrap_err().kind(), RejectKind::OutOfRange);
            }
        }
    }

    #[test]
    fn decoders_never_panic_and_commands_stay_in_range(f in frame()) {
        let p = profile();
        // The decoder checks each signal's DBC range (codes are the supervisor's).
        if let Some((_, v)) = p.decode_input(&f) {
            let mut v = v;
            v.set(Input::RunCommand, f64::NAN);
            v.set(Input::BarMode, f64::NAN);
            prop_assert!(in_physical_range(&v), "{f} decoded as {v:?}");
        }
        let _ = p.decode_output(&f);
    }

    /// Any float, NaN and infinities included, encodes without panicking into a value the
    /// raw bits hold, and an in-range value comes back within half a step.
    #[test]
    fn encoding_saturates_and_round_trips(
        angle in any::<f64>(),
        rate in -5.0f64..5.0,
        accel in any::<f64>(),
        counter in any::<u8>(),
    ) {
        let roll_state = &profile().outputs()[0];
        prop_assert_eq!(roll_state.name(), "ROLL_STATE");
        let mut v = OutputValues::default();
        v.set(Output::RollAngle, angle);
        v.set(Output::RollRate, rate);
        v.set(Output::LateralAccel, accel);
        v.set(Output::SteerCounterEcho, f64::from(counter) + 3.0);
        let f = roll_state.encode(&v.0, u64::from(counter), 0);
        // NaN leaves the signal at its start value (0); the decoder then reads 0.
        let mut back = OutputValues::default();
        roll_state.decode(&f, &mut back.0).unwrap();
        prop_assert_eq!(roll_state.counter_of(&f), Some(u64::from(counter % 16)));
        prop_assert_eq!(back.get(Output::SteerCounterEcho), f64::from((u16::from(counter) + 3) % 16));
        prop_assert!((back.get(Output::RollRate) - rate).abs() <= 0.005 + 1e-12);
        let deg = back.get(Output::RollAngle);
        prop_assert!((-163.84 - 1e-9..=163.835 + 1e-9).contains(&deg));
        if angle.is_finite() && angle.abs() < 163.8 {
            prop_assert!((deg - angle).abs() <= 0.0025 + 1e-12);
        }
        let lat = back.get(Output::LateralAccel);
        if accel.is_nan() {
            prop_assert_eq!(lat, 0.0);
        } else if accel >= 32.767 {
            prop_assert!((lat - 32.767).abs() < 1e-9);
        } else if accel <= -32.768 {
            prop_assert!((lat + 32.768).abs() < 1e-9);
        }
    }

    #[test]
    fn candump_parser_never_panics(line in "\\PC*") {
        let _ = parse_line(&line);
    }

    #[test]
    fn candump_parser_never_panics_on_near_misses(
        line in "\\(?[0-9]{0,12}\\.?[0-9]{0,10}\\)? ?[a-z0-9]{0,6} ?[0-9A-Fa-fR#]{0,20} ?[RTx]?",
    ) {
        let _ = parse_line(&line);
    }

    #[test]
    fn candump_round_trips(
        records in prop::collection::vec(
            (0u64..=u64::MAX / 2, "[a-z][a-z0-9]{0,14}", 0u32..=0x7FF, prop::collection::vec(any::<u8>(), 0..=8)),
            0..50,
        ),
    ) {
        let mut w = CandumpWriter::new(Vec::new());
        for (t, iface, id, data) in &records {
            w.write(*t, iface, &Frame::new(*id, data).unwrap()).unwrap();
        }
        let text = w.into_inner().unwrap();
        let back = read_log(text.as_slice()).unwrap();
        prop_assert_eq!(back.len(), records.len());
        for ((t, iface, id, data), r) in records.iter().zip(&back) {
            prop_assert_eq!(r.timestamp_ns, t / 1000 * 1000);
            prop_assert_eq!(&r.interface, iface);
            prop_assert_eq!(r.frame.id(), *id);
            prop_assert_eq!(r.frame.data(), data.as_slice());
        }
    }
}
