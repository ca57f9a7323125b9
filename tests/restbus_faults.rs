//! Disturbances on restbus messages: every message fault kind of the campaigns (drop, freeze,
//! freeze_counter, period_scale, counter_frozen, counter_jump, wrong_checksum, checksum_value /
//! _freeze / _random / _offset, with a frame count) on the restbus of
//! `hil-config/bus/vw-mlb.toml`, the plant stepped by hand. Each test looks at the frames
//! before, during and after the fault's window: undisturbed before, disturbed as the kind says
//! during, undisturbed again after. ESP_05 (20 ms, AUTOSAR E2E Profile 2 with DataID 0x07) is
//! the protected message; Motor_03 (10 ms, counter only) carries the plant's tick counter in
//! MO_Drehzahl_01 for the freezes (a test variant of the profile), so that its bytes change
//! every frame.

mod common;

use std::sync::Arc;

use rollplant::bus::BusProfile;
use rollplant::campaign::load_suite;
use rollplant::can::Frame;
use rollplant::config::load_plant;
use rollplant::model::{Vehicle, VehicleParams};
use rollplant::plant::fault_ctrl::FaultCtrl;
use rollplant::plant::inject::{ChecksumFault, CounterFault, Fault, Injector, Scheduled};
use rollplant::plant::{Plant, TickTiming};

/// The fault's window, model steps of 1 ms.
const FROM: u64 = 200;
const TO: u64 = 400;
const TICKS: u64 = 600;

fn profile() -> Arc<BusProfile> {
    let repo = common::repo();
    let shipped = std::fs::read_to_string(repo.join("hil-config/bus/vw-mlb.toml")).unwrap();
    let text = shipped
        .replace(
            "dbc = \"../../dbc/opendbc/vw_mlb.dbc\"",
            &format!("dbc = {:?}", repo.join("dbc/opendbc/vw_mlb.dbc")),
        )
        .replace(
            "\"Motor_03.MO_Drehzahl_01\" = 1500",
            "\"Motor_03.MO_Drehzahl_01\" = { quantity = \"tick_counter\", factor = 0.25 }",
        );
    assert_ne!(text, shipped);
    // One file per test process: nextest runs the tests of this binary side by side.
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("vw-mlb-restbus-faults-{}.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    Arc::new(BusProfile::load(Some(&path)).unwrap())
}

/// The fault-naming index of restbus message `name`.
fn index(profile: &BusProfile, name: &str) -> usize {
    let k = profile.sent_message_named(name).unwrap();
    assert!(profile.sent_message(k).unwrap().restbus, "{name}");
    k
}

fn plant(profile: &Arc<BusProfile>) -> Plant {
    Plant::new(
        Vehicle::new(VehicleParams::paper()),
        Arc::clone(profile),
        load_plant(None).unwrap(),
    )
}

/// The frames of restbus message `name` over TICKS ticks, with their ticks, with `fault` over
/// [FROM, TO).
fn frames_with(profile: &Arc<BusProfile>, fault: Option<Fault>, name: &str) -> Vec<(u64, Frame)> {
    let mut p = plant(profile);
    if let Some(fault) = fault {
        p.inject(Injector::new(
            vec![Scheduled {
                fault,
                from_step: FROM,
                to_step: TO,
            }],
            5,
        ));
    }
    run(&mut p, profile, name, &mut |_, _| {})
}

fn run(
    p: &mut Plant,
    profile: &BusProfile,
    name: &str,
    before_tick: &mut dyn FnMut(u64, &mut Plant),
) -> Vec<(u64, Frame)> {
    let id = profile.sent_message(index(profile, name)).unwrap().id;
    let mut out = Vec::new();
    for tick in 0..TICKS {
        before_tick(tick, p);
        p.tick(tick * 1_000_000, TickTiming::default(), &mut |f| {
            if f.can_id() == id {
                out.push((tick, *f));
            }
        });
    }
    out
}

struct Judged {
    tick: u64,
    counter: u64,
    checksum_ok: bool,
    data: Vec<u8>,
}

fn judge(profile: &BusProfile, name: &str, frames: &[(u64, Frame)]) -> Vec<Judged> {
    let m = profile.sent_message(index(profile, name)).unwrap();
    let p = m.protected.expect("a protected restbus message");
    frames
        .iter()
        .map(|(tick, f)| {
            let counter = p.counter.get_bits(f.data());
            Judged {
                tick: *tick,
                counter,
                checksum_ok: p.protection.verify(f.data(), counter).is_ok(),
                data: f.data().to_vec(),
            }
        })
        .collect()
}

fn phases(j: &[Judged]) -> (Vec<&Judged>, Vec<&Judged>, Vec<&Judged>) {
    let before = j.iter().filter(|f| f.tick < FROM).collect();
    let during = j.iter().filter(|f| (FROM..TO).contains(&f.tick)).collect();
    let after = j.iter().filter(|f| f.tick >= TO).collect();
    (before, during, after)
}

fn gaps(j: &[&Judged]) -> Vec<u64> {
    j.windows(2).map(|w| w[1].tick - w[0].tick).collect()
}

fn steps(j: &[&Judged]) -> Vec<u64> {
    j.windows(2)
        .map(|w| (w[1].counter + 16 - w[0].counter) % 16)
        .collect()
}

/// The undisturbed ESP_05 and Motor_03: every 20 / 10 ms, counter stepping by one, checksum
/// valid (the reference the disturbed runs differ from).
#[test]
fn undisturbed_restbus_frames_step_their_counter_and_carry_a_valid_checksum() {
    let p = profile();
    let esp = judge(&p, "ESP_05", &frames_with(&p, None, "ESP_05"));
    let all: Vec<&Judged> = esp.iter().collect();
    assert_eq!(all.len(), 30);
    assert!(gaps(&all).iter().all(|&g| g == 20), "{:?}", gaps(&all));
    assert!(steps(&all).iter().all(|&s| s == 1), "{:?}", steps(&all));
    assert!(all.iter().all(|f| f.checksum_ok));
    let motor = judge(&p, "Motor_03", &frames_with(&p, None, "Motor_03"));
    assert_eq!(motor.len(), 60);
    // The live tick counter changes the bytes of every frame.
    assert!(motor.windows(2).all(|w| w[0].data[2..4] != w[1].data[2..4]));
}

#[test]
fn drop_silences_a_restbus_message_for_its_window_and_its_counter_runs_on() {
    let p = profile();
    let k = index(&p, "ESP_05");
    let j = judge(
        &p,
        "ESP_05",
        &frames_with(&p, Some(Fault::Drop(k)), "ESP_05"),
    );
    let (before, during, after) = phases(&j);
    assert_eq!((before.len(), during.len(), after.len()), (10, 0, 10));
    // The 10 frames due in the window were lost with their counter values.
    assert_eq!((after[0].counter + 16 - before[9].counter) % 16, 11);
    assert!(steps(&after).iter().all(|&s| s == 1));
    assert!(j.iter().all(|f| f.checksum_ok));
}

#[test]
fn freeze_holds_a_restbus_message_s_values_and_freeze_counter_its_counter_too() {
    let p = profile();
    let k = index(&p, "Motor_03");
    for with_counter in [false, true] {
        let j = judge(
            &p,
            "Motor_03",
            &frames_with(&p, Some(Fault::Freeze(k, with_counter)), "Motor_03"),
        );
        let (before, during, after) = phases(&j);
        assert_eq!((before.len(), during.len(), after.len()), (20, 20, 20));
        // MO_Drehzahl_01, bytes 2-3, carries the tick counter: held in the window.
        assert!(during.iter().all(|f| f.data[2..4] == during[0].data[2..4]));
        assert_ne!(during[0].data[2..4], before[19].data[2..4]);
        assert!(after.windows(2).all(|w| w[0].data[2..4] != w[1].data[2..4]));
        let expected = if with_counter { 0 } else { 1 };
        assert!(
            steps(&during).iter().all(|&s| s == expected),
            "freeze_counter {with_counter}: {:?}",
            steps(&during)
        );
        assert!(steps(&after).iter().all(|&s| s == 1));
    }
}

#[test]
fn period_scale_stretches_or_shortens_a_restbus_message_s_period_for_its_window() {
    let p = profile();
    let k = index(&p, "ESP_05");
    for (factor, period, frames) in [(2.0, 40, 5), (0.5, 10, 20)] {
        let j = judge(
            &p,
            "ESP_05",
            &frames_with(&p, Some(Fault::PeriodScale(k, factor)), "ESP_05"),
        );
        let (before, during, after) = phases(&j);
        assert_eq!(before.len(), 10);
        assert_eq!(during.len(), frames, "factor {factor}");
        assert!(
            gaps(&during).iter().all(|&g| g == period),
            "factor {factor}: {:?}",
            gaps(&during)
        );
        assert!(gaps(&before).iter().all(|&g| g == 20));
        assert!(gaps(&after).iter().all(|&g| g == 20));
        // Every frame sent is a valid one with the next counter value.
        assert!(steps(&j.iter().collect::<Vec<_>>()).iter().all(|&s| s == 1));
        assert!(j.iter().all(|f| f.checksum_ok));
    }
}

#[test]
fn counter_faults_freeze_or_jump_a_restbus_counter_with_a_valid_checksum() {
    let p = profile();
    let k = index(&p, "ESP_05");
    let j = judge(
        &p,
        "ESP_05",
        &frames_with(&p, Some(Fault::Counter(k, CounterFault::Frozen)), "ESP_05"),
    );
    let (before, during, after) = phases(&j);
    assert_eq!(during.len(), 10);
    assert!(steps(&during).iter().all(|&s| s == 0));
    assert_eq!((during[0].counter + 16 - before[9].counter) % 16, 1);
    assert!(steps(&after).iter().all(|&s| s == 1));
    // Sealed with the counter it carries: the checksum stays valid, only the counter is wrong.
    assert!(j.iter().all(|f| f.checksum_ok));

    let j = judge(
        &p,
        "ESP_05",
        &frames_with(&p, Some(Fault::Counter(k, CounterFault::Jump(3))), "ESP_05"),
    );
    let (_, during, after) = phases(&j);
    assert!(
        steps(&during).iter().all(|&s| s == 4),
        "{:?}",
        steps(&during)
    );
    assert!(steps(&after).iter().all(|&s| s == 1));
    assert!(j.iter().all(|f| f.checksum_ok));
}

#[test]
fn checksum_faults_corrupt_a_restbus_checksum_as_their_kind_says() {
    let p = profile();
    let k = index(&p, "ESP_05");
    let clean = judge(&p, "ESP_05", &frames_with(&p, None, "ESP_05"));
    for fault in [
        Fault::WrongChecksum(k),
        Fault::Checksum(k, ChecksumFault::Value(0x11), 0),
        Fault::Checksum(k, ChecksumFault::Freeze, 0),
        Fault::Checksum(k, ChecksumFault::Random, 0),
        Fault::Checksum(k, ChecksumFault::Offset(1), 0),
    ] {
        let j = judge(&p, "ESP_05", &frames_with(&p, Some(fault), "ESP_05"));
        let (before, during, after) = phases(&j);
        assert_eq!((before.len(), during.len(), after.len()), (10, 10, 10));
        assert!(
            before.iter().chain(&after).all(|f| f.checksum_ok),
            "{fault:?}"
        );
        // The counter and every other byte as without the fault.
        for (f, c) in j.iter().zip(&clean) {
            assert_eq!(f.data[1..], c.data[1..], "{fault:?}");
        }
        let right: Vec<u8> = clean
            .iter()
            .filter(|c| (FROM..TO).contains(&c.tick))
            .map(|c| c.data[0])
            .collect();
        let got: Vec<u8> = during.iter().map(|f| f.data[0]).collect();
        match fault {
            Fault::WrongChecksum(_) => {
                assert!(got.iter().zip(&right).all(|(g, r)| *g == r ^ 0x5A));
            }
            Fault::Checksum(_, ChecksumFault::Value(v), _) => assert!(got.iter().all(|g| *g == v)),
            Fault::Checksum(_, ChecksumFault::Freeze, _) => {
                assert!(got.iter().all(|g| *g == right[0]), "{got:?}");
                // The first frame's checksum is right; the held byte is wrong for the others.
                assert!(during[0].checksum_ok);
                assert!(
                    during[1..].iter().all(|f| !f.checksum_ok),
                    "{got:?} {right:?}"
                );
                continue;
            }
            Fault::Checksum(_, ChecksumFault::Random, _) => {
                // Seeded: never the right byte, and not one value held.
                assert!(got.iter().zip(&right).all(|(g, r)| g != r));
                assert!(got.windows(2).any(|w| w[0] != w[1]), "{got:?}");
            }
            Fault::Checksum(_, ChecksumFault::Offset(o), _) => {
                assert!(got.iter().zip(&right).all(|(g, r)| *g == r.wrapping_add(o)));
            }
            _ => unreachable!(),
        }
        assert!(during.iter().all(|f| !f.checksum_ok), "{fault:?}");
    }
}

#[test]
fn a_checksum_fault_with_a_count_corrupts_only_that_many_frames_of_its_window() {
    let p = profile();
    let k = index(&p, "ESP_05");
    let j = judge(
        &p,
        "ESP_05",
        &frames_with(
            &p,
            Some(Fault::Checksum(k, ChecksumFault::Random, 3)),
            "ESP_05",
        ),
    );
    let (before, during, after) = phases(&j);
    assert!(before.iter().chain(&after).all(|f| f.checksum_ok));
    let bad: Vec<bool> = during.iter().map(|f| !f.checksum_ok).collect();
    assert_eq!(
        bad,
        [
            true, true, true, false, false, false, false, false, false, false
        ]
    );
}

/// The same faults from a suite, by the restbus message's name, and over FAULT_CTRL by its
/// identifier (a checksum fault's count on the When page).
#[test]
fn suites_and_fault_ctrl_name_restbus_messages() {
    let p = profile();
    let k = index(&p, "ESP_05");
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"));
    let suite = |fault: &str| {
        let text = format!(
            "name = \"restbus-faults\"\n[[case]]\nname = \"a\"\nmaneuver = \"paper-fig5\"\nbar = \"passive\"\nspeed_kmh = 75\n\
             duration_s = 1.0\nexpect = []\n[[case.fault]]\n{fault}\nfrom_s = 0.2\nto_s = 0.4\n"
        );
        let path = dir.join(format!("restbus-faults-{}.toml", std::process::id()));
        std::fs::write(&path, text).unwrap();
        load_suite(&path, &p, 0.001)
    };
    let s =
        suite("kind = \"checksum_offset\"\nmessage = \"ESP_05\"\nvalue = 7\ncount = 2").unwrap();
    let (_, scheduled) = &s.cases[0].faults[0];
    assert_eq!(
        scheduled.fault,
        Fault::Checksum(k, ChecksumFault::Offset(7), 2)
    );
    assert_eq!((scheduled.from_step, scheduled.to_step), (200, 400));
    let s = suite("kind = \"drop\"\nmessage = \"Klemmen_Status_01\"").unwrap();
    assert_eq!(
        s.cases[0].faults[0].1.fault,
        Fault::Drop(index(&p, "Klemmen_Status_01"))
    );
    // Neither an output nor a restbus message: the error names it and says where to look.
    let e = suite("kind = \"drop\"\nmessage = \"Motor_20\"")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("`Motor_20` is not a message the plant sends")
            && e.contains("nor a restbus message of the profile"),
        "{e}"
    );
    let e = suite("kind = \"drop\"\nmessage = \"ESP_05\"\ncount = 2")
        .unwrap_err()
        .to_string();
    assert!(e.contains("count") && e.contains("takes no count"), "{e}");
    let e = suite("kind = \"checksum_value\"\nmessage = \"ESP_05\"\nvalue = 300")
        .unwrap_err()
        .to_string();
    assert!(e.contains("[0, 255]"), "{e}");

    // Over FAULT_CTRL: the suite's fault as frames, taken by a plant that allows them.
    let s =
        suite("kind = \"checksum_offset\"\nmessage = \"ESP_05\"\nvalue = 7\ncount = 2").unwrap();
    let [set, when] = FaultCtrl::for_scheduled(2, &s.cases[0].faults[0].1, &p, 0.001).unwrap();
    assert!(matches!(when, FaultCtrl::ScheduleCounted { count: 2, .. }));
    let FaultCtrl::Set { target, .. } = set else {
        panic!("{set:?}")
    };
    assert_eq!(u32::from(target), p.sent_message(k).unwrap().id.raw());
    let mut remote = plant(&p);
    remote.allow_fault_injection().unwrap();
    let frames = run(&mut remote, &p, "ESP_05", &mut |tick, plant| {
        if tick == 0 {
            plant.receive(&set.encode(), 0);
            plant.receive(&when.encode(), 0);
        }
    });
    let j = judge(&p, "ESP_05", &frames);
    let (before, during, after) = phases(&j);
    assert_eq!(during.len(), 10);
    assert!(before.iter().chain(&after).all(|f| f.checksum_ok));
    let bad: Vec<bool> = during.iter().map(|f| !f.checksum_ok).collect();
    assert_eq!(bad[..3], [true, true, false]);
    assert!(bad[2..].iter().all(|b| !b));
}

/// A lockstep campaign on vw-mlb whose case drops the restbus's ESP_05 for 0.2 s: the case's
/// candump log (`--report`) has no ESP_05 frame in the window and one every 20 ms around it,
/// the other restbus messages go on, and the case sees InjectedFault.
#[test]
fn a_lockstep_campaign_drops_a_restbus_message_for_its_case_s_window() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("restbus-drop-campaign");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let suite = dir.join("suite.toml");
    std::fs::write(
        &suite,
        "name = \"restbus-drop\"\n[[case]]\nname = \"esp05-dropped\"\nmaneuver = \"paper-fig5\"\n\
         speed_kmh = 75\nbar = \"passive\"\nduration_s = 2.0\n[[case.fault]]\nkind = \"drop\"\n\
         message = \"ESP_05\"\nfrom_s = 1.0\nto_s = 1.2\n[[case.expect]]\n\
         metric = \"plant_faults\"\nincludes = [\"InjectedFault\"]\n",
    )
    .unwrap();
    let report = dir.join("report");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .arg("test")
        .arg(&suite)
        .args(["--lockstep", "--bus"])
        .arg(common::repo().join("hil-config/bus/vw-mlb.toml"))
        .arg("--report")
        .arg(&report)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("PASS esp05-dropped"), "{text}");
    let log = std::fs::read_to_string(report.join("esp05-dropped.log")).unwrap();
    let times = |id: &str| -> Vec<f64> {
        log.lines()
            .filter(|l| l.contains(&format!(" {id}#")))
            .map(|l| {
                let t = l.split(')').next().unwrap().trim_start_matches('(');
                t.parse::<f64>().unwrap()
            })
            .collect()
    };
    let esp05 = times("106");
    let in_window = |t: &&f64| (1.0..1.2).contains(*t);
    assert!(!esp05.iter().any(|t| in_window(&t)), "{esp05:?}");
    let gaps: Vec<i64> = esp05
        .windows(2)
        .map(|w| ((w[1] - w[0]) * 1e3).round() as i64)
        .collect();
    // 20 ms apart but for the one gap of the 10 dropped frames.
    assert_eq!(
        gaps.iter().filter(|&&g| g != 20).collect::<Vec<_>>(),
        [&220],
        "{gaps:?}"
    );
    let motor03 = times("105");
    assert_eq!(
        motor03.iter().filter(in_window).count(),
        20,
        "Motor_03 goes on"
    );
}
