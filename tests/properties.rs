//! Property tests: the decoder and the receive supervisor take any frame (any ID, any DLC, any
//! bytes, any time) without panicking, and accept only commands within their physical ranges;
//! encoding saturates and round-trips; candump lines parse without panicking and round-trip.

use std::sync::LazyLock;

use proptest::prelude::*;
use rollplant::can::candump::{CandumpWriter, parse_line, read_log};
use rollplant::can::supervision::{Command, CommandKind, RejectKind, RxConfig, RxSupervisor};
use rollplant::can::{
    AbarCmd, BarState, Codec, Frame, Motion, PlantCtrl, PlantStatus, Position, RollState, SteerCmd,
    WheelLoads, e2e,
};

const STEER_MAX_DEG: f64 = 40.0;
const TORQUE_MAX: f64 = 3000.0;
const SPEED_MAX_KMH: f64 = 200.0;

/// Parsed once: the DBC parse is the slow part of a debug build, not what is under test.
fn codec() -> &'static Codec {
    static CODEC: LazyLock<Codec> = LazyLock::new(|| Codec::embedded().unwrap());
    &CODEC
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
            e2e::protect(&mut bytes);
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

fn in_physical_range(cmd: &Command) -> bool {
    match cmd {
        Command::Steer(s) => s.road_wheel_angle.abs() <= STEER_MAX_DEG.to_radians() + 1e-12,
        Command::Abar(a) => {
            a.bar_torque_front.abs() <= TORQUE_MAX && a.bar_torque_rear.abs() <= TORQUE_MAX
        }
        Command::Ctrl(c) => (0.0..=SPEED_MAX_KMH / 3.6 + 1e-12).contains(&c.speed_setpoint),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn supervisor_never_panics_and_accepts_only_valid_commands(
        events in prop::collection::vec(event(), 1..300),
    ) {
        let codec = codec();
        let mut sup = RxSupervisor::new(codec, RxConfig::default());
        let mut now = 0u64;
        let mut fed = 0u64;
        for e in events {
            match e {
                Event::Frame(f, dt) => {
                    now = now.wrapping_add(dt);
                    fed += 1;
                    if let Ok(cmd) = sup.accept(&f, now) {
                        prop_assert!(in_physical_range(&cmd), "{f} accepted as {cmd:?}");
                    }
                }
                Event::Timeouts(dt) => {
                    now = now.wrapping_add(dt);
                    sup.check_timeouts(now);
                }
                Event::ErrorFrames(n) => sup.note_error_frames(n),
                Event::Require(k, r) => sup.set_required(CommandKind::ALL[k], r, now),
            }
        }
        let c = sup.counts();
        let accepted: u64 = CommandKind::ALL.iter().map(|k| c.accepted(*k)).sum();
        prop_assert_eq!(accepted + c.rejected_total(), fed);
        let _ = sup.take_window_faults();
    }

    /// With a good CRC and counter, a STEER_CMD is accepted exactly when its raw angle, read
    /// here from the bits independently of the codec, is within +-40 deg.
    #[test]
    fn steer_acceptance_is_exactly_the_range_check(
        payloads in prop::collection::vec(any::<[u8; 6]>(), 1..100),
    ) {
        let codec = codec();
        let mut sup = RxSupervisor::new(codec, RxConfig::default());
        for (i, p) in payloads.iter().enumerate() {
            let mut d = [0u8; 8];
            d[..6].copy_from_slice(p);
            d[6] = (d[6] & 0xF0) | (i % 16) as u8;
            e2e::protect(&mut d);
            let f = Frame::new(0x100, &d).unwrap();
            let raw = i32::from_le_bytes([d[0], d[1], d[2] & 0x0F, 0]) << 12 >> 12;
            let deg = f64::from(raw) * 0.001;
            let result = sup.accept(&f, i as u64 * 1_000_000);
            if deg.abs() <= STEER_MAX_DEG {
                let accepted = matches!(result, Ok(Command::Steer(s))
                    if (s.road_wheel_angle.to_degrees() - deg).abs() < 1e-9);
                prop_assert!(accepted, "{f} ({deg} deg) gave {result:?}");
            } else {
                prop_assert_eq!(result.unwrap_err().kind(), RejectKind::OutOfRange);
            }
        }
    }

    #[test]
    fn decoders_never_panic_and_commands_stay_in_range(f in frame()) {
        let c = codec();
        if let Ok(s) = c.decode::<SteerCmd>(&f) {
            prop_assert!(in_physical_range(&Command::Steer(s)));
        }
        if let Ok(a) = c.decode::<AbarCmd>(&f) {
            prop_assert!(in_physical_range(&Command::Abar(a)));
        }
        if let Ok(p) = c.decode::<PlantCtrl>(&f) {
            prop_assert!(in_physical_range(&Command::Ctrl(p)));
        }
        let _ = c.decode::<RollState>(&f);
        let _ = c.decode::<WheelLoads>(&f);
        let _ = c.decode::<Motion>(&f);
        let _ = c.decode::<Position>(&f);
        let _ = c.decode::<BarState>(&f);
        let _ = c.decode::<PlantStatus>(&f);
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
        let c = codec();
        let f = c.encode(&RollState { roll_angle: angle, roll_rate: rate, lateral_accel: accel, counter, steer_echo: counter.wrapping_add(3) });
        let back: RollState = c.decode(&f).unwrap();
        prop_assert_eq!(back.counter, counter % 16);
        prop_assert_eq!(back.steer_echo, counter.wrapping_add(3) % 16);
        prop_assert!((back.roll_rate - rate).abs() <= 0.005f64.to_radians() + 1e-12);
        let deg = back.roll_angle.to_degrees();
        prop_assert!((-163.84 - 1e-9..=163.835 + 1e-9).contains(&deg));
        if angle.is_finite() && angle.to_degrees().abs() < 163.8 {
            prop_assert!((back.roll_angle - angle).abs() <= 0.0025f64.to_radians() + 1e-12);
        }
        if accel.is_nan() {
            prop_assert_eq!(back.lateral_accel, 0.0);
        } else if accel >= 32.767 {
            prop_assert!((back.lateral_accel - 32.767).abs() < 1e-9);
        } else if accel <= -32.768 {
            prop_assert!((back.lateral_accel + 32.768).abs() < 1e-9);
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
