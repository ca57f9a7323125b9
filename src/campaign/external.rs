//! Running one case against a plant another process runs (`rollplant test --plant external`,
//! the plant a `rollplant run --allow-fault-injection` on the same bus): the case's faults go to
//! it as FAULT_CTRL frames, rollplant's driver plays the case as in [`super::realtime`] (both
//! through [`super::driver`]), and the metrics come from what a monitor on the bus saw, since
//! the plant's own record is not ours.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use super::driver::{
    RealTime, abar_times_s, drive, faults_in_run, incomplete, rolled_over_in_run, run_start_ns,
};
use super::lockstep::{BenchTiming, CampaignBus, CaseRun, push_sample};
use super::metrics::{RIDE_METRICS, RunRecord};
use super::suite::Case;
use crate::bus::FaultBits;
use crate::bus::quantity::{Input, Output, OutputValues};
use crate::bus::supervision::RejectKind;
use crate::can::transport::{Event, IdFilter};
use crate::ecu::SessionPhase;
use crate::plant::fault_ctrl::FaultCtrl;
use crate::plant::inject::REMOTE_SLOTS;
use crate::rt::{Clock, MonotonicClock};

/// Why a plant in another process cannot run `case`, if it cannot: the case drives on a road of
/// its own, and that plant drives on the road it was started with (which the bus does not say).
pub fn cannot_run(case: &Case) -> Option<String> {
    if let Some((p, _)) = case.vehicle.first() {
        return Some(format!(
            "the case sets the vehicle's {}, but a plant in another process runs the vehicle it \
             was started with: run the case with an in-process plant",
            p.key
        ));
    }
    let road = case.road.as_ref()?;
    Some(format!(
        "the case drives on {}, but a plant in another process drives on the road it was \
         started with (the bus does not say which): run the case with an in-process plant, or \
         start the plant with `rollplant run --road {}` and leave `road` out of the case",
        road.file, road.file
    ))
}

/// Runs `case` against a plant another process runs: sends the case's faults as FAULT_CTRL
/// (every slot cleared first), drives the run, and measures it from what a monitor on the bus
/// saw (the plant's outputs held from frame to frame, one sample per plant step, on the
/// monitor's arrival times from the driver's Run command on).
pub fn run_case_external(
    case: &Case,
    bus: &CampaignBus,
    setup: &RealTime,
) -> anyhow::Result<CaseRun> {
    let dt = bus.dt();
    let period_ns = (dt * 1e9).round() as u64;
    let profile = Arc::clone(&bus.profile);
    if let Some(why) = cannot_run(case) {
        anyhow::bail!("{why}");
    }
    if case.faults.len() > REMOTE_SLOTS {
        anyhow::bail!(
            "{} faults: a plant in another process takes at most {REMOTE_SLOTS}",
            case.faults.len()
        );
    }
    let mut frames = Vec::new();
    for slot in 0..REMOTE_SLOTS {
        frames.push(FaultCtrl::Clear { slot });
    }
    for (slot, (_, s)) in case.faults.iter().enumerate() {
        frames.extend(FaultCtrl::for_scheduled(slot, s, &profile, dt)?);
    }
    let mut sender = setup.transport.open(&IdFilter::only(&[]))?;
    for f in &frames {
        sender
            .send(&f.encode())
            .map_err(|e| anyhow::anyhow!("cannot send FAULT_CTRL: {e}"))?;
    }

    let monitor_stop = Arc::new(AtomicBool::new(false));
    let mut monitor_bus = setup.transport.open(&IdFilter::all())?;
    let stop = Arc::clone(&monitor_stop);
    let monitor = std::thread::spawn(move || {
        let mut seen = Vec::with_capacity(1 << 16);
        while !stop.load(Ordering::Acquire) {
            match monitor_bus.recv() {
                Ok(Some(r)) => {
                    if let Event::Frame(f) = r.event {
                        seen.push((r.arrival_ns, f));
                    }
                }
                Ok(None) => std::thread::sleep(std::time::Duration::from_micros(100)),
                Err(_) => std::thread::sleep(std::time::Duration::from_millis(1)),
            }
        }
        seen
    });
    let clock = MonotonicClock::new();
    let anchor_ns = clock.now_ns();
    let report = drive(
        case,
        bus,
        setup,
        SessionPhase::after_plant(anchor_ns, period_ns, 0.5),
    );
    monitor_stop.store(true, Ordering::Release);
    let seen = monitor
        .join()
        .map_err(|_| anyhow::anyhow!("the bus monitor panicked"))?;
    let report = report?;

    let inputs = seen.iter().map(|(t, f)| (*t, f));
    let start_ns = run_start_ns(inputs.clone(), &profile);
    let abar_times_s = abar_times_s(inputs.clone(), &profile, start_ns);
    // One sample per plant step that put a frame on the bus (on the step grid: the arrival's
    // jitter is below half a period), holding each quantity's last value; the bus carries no
    // sample for a step it carried no frame of (BusOff).
    let mut samples = Vec::new();
    let mut held = OutputValues::default();
    let mut step_of_held = None;
    // Where the plant does not publish the delivered bar torque, the commanded one stands in,
    // from the first step whose frames arrive after the command: the plant reads a command at
    // its next tick, so one that arrives after a step's frames (an ECU's answer to them) is not
    // that step's torque.
    let torque_from_cmd = profile.output_message(Output::BarTorqueFront).is_none();
    let torques = [
        (Input::BarTorqueFront, Output::BarTorqueFront),
        (Input::BarTorqueRear, Output::BarTorqueRear),
    ];
    let mut commanded = [None; 2];
    for (t, f) in seen.iter().filter(|(t, _)| *t >= start_ns) {
        if torque_from_cmd && let Some((_, v)) = profile.decode_input(f) {
            for (c, (i, _)) in commanded.iter_mut().zip(torques) {
                if v.get(i).is_finite() {
                    *c = Some(v.get(i));
                }
            }
        }
        let Some((_, v)) = profile.decode_output(f) else {
            continue;
        };
        let step = ((t - start_ns) as f64 / period_ns as f64).round();
        if step_of_held != Some(step) {
            if let Some(previous) = step_of_held {
                push_sample(&mut samples, previous * dt, outputs_of(&held));
            }
            for (c, (_, o)) in commanded.iter_mut().zip(torques) {
                if let Some(x) = c.take() {
                    held.set(o, x);
                }
            }
        }
        step_of_held = Some(step);
        for q in Output::ALL {
            if v.get(*q).is_finite() {
                held.set(*q, v.get(*q));
            }
        }
    }
    if let Some(last) = step_of_held {
        push_sample(&mut samples, last * dt, outputs_of(&held));
    }
    let faults = faults_in_run(inputs.clone(), &profile, start_ns);
    // The bus has no rejection counts, but every rejection raises its kind's bit in the next
    // status window: a kind whose bit never came up had none; one that did, an unknown number.
    let mut unmeasured = unmeasured_from_bus(&profile);
    let mut rejected = Vec::new();
    for k in RejectKind::ALL {
        if faults.contains(k.fault()) {
            let why = format!(
                "the plant raised {} and the bus carries no count of its rejections",
                k.name()
            );
            let metrics = super::metrics::REJECTED
                .iter()
                .filter(|(_, n)| *n == k.name());
            unmeasured.extend(metrics.map(|(m, _)| ((*m).to_owned(), why.clone())));
            if !unmeasured.iter().any(|(m, _)| m == "rejected_frames") {
                unmeasured.push(("rejected_frames".to_owned(), why));
            }
        } else {
            rejected.push((k.name().to_owned(), 0));
        }
    }
    // The ECU's own messages: PLANT_HEALTH carries a bit for each, not the counts.
    for (bit, metrics) in [
        (
            FaultBits::ECU_MESSAGE_MISSING,
            &["ecu_message_timeouts"][..],
        ),
        (
            FaultBits::ECU_MESSAGE_INVALID,
            &[
                "ecu_message_rejected",
                "ecu_message_rejected_flood",
                "ecu_message_rejected_wrong_dlc",
                "ecu_message_rejected_bad_checksum",
                "ecu_message_rejected_counter_jump",
                "ecu_message_rejected_counter_frozen",
            ][..],
        ),
    ] {
        if faults.contains(bit) {
            let why = format!(
                "the plant raised {:?} and the bus carries no count of it",
                bit
            );
            unmeasured.extend(metrics.iter().map(|m| ((*m).to_owned(), why.clone())));
        }
    }
    let incomplete = incomplete(&report).or_else(|| {
        (!case.faults.is_empty() && !faults.contains(FaultBits::INJECTED_FAULT)).then(|| {
            "the plant never showed InjectedFault: start it with --allow-fault-injection".to_owned()
        })
    });
    Ok(CaseRun {
        record: RunRecord {
            samples,
            abar_times_s,
            faults,
            rejected,
            // A bit that never came up: none (otherwise unmeasured, above).
            ecu_timeouts: 0,
            ecu_rejected: Vec::new(),
            round_trip_us: report.latency_us,
            rollover_roll_rad: bus.vehicle.body.rollover_roll_rad,
            seats: bus.vehicle.seats.clone(),
            rolled_over_at_s: rolled_over_in_run(inputs, &profile, start_ns),
            timeouts: Vec::new(),
            unmeasured,
        },
        frames: seen,
        incomplete,
        timing: Some(BenchTiming {
            monotonic_s: [anchor_ns, clock.now_ns()].map(|t| t as f64 * 1e-9),
            driver: report.ecu_loop.clone(),
            driver_send_gaps: report.send_gaps.clone(),
            plant: None,
        }),
        bus: setup.transport.log_name(),
    })
}

/// The metrics a run measured from the bus cannot give, with why: those of quantities the
/// profile does not carry. (The bar torque, when the plant does not publish it, is ABAR_CMD's
/// command.)
fn unmeasured_from_bus(profile: &crate::bus::BusProfile) -> Vec<(String, String)> {
    let missing = |qs: &[Output]| {
        qs.iter()
            .copied()
            .find(|q| profile.output_message(*q).is_none())
    };
    use Output::*;
    let needs: [(&[&str], &[Output]); 7] = [
        (
            &["max_roll_deg", "max_roll_diff_deg", "rolled_over"],
            &[RollAngle],
        ),
        (&["max_roll_rate_dps"], &[RollRate]),
        (
            &["min_wheel_load_n", "min_wheel_load_wheel", "lift_off_s"],
            &[WheelLoadFl, WheelLoadFr, WheelLoadRl, WheelLoadRr],
        ),
        (&["max_ltr_front"], &[LoadTransferFront]),
        (&["max_ltr_rear"], &[LoadTransferRear]),
        (&["max_lateral_accel_mps2"], &[LateralAccel]),
        (&["final_x_m", "final_y_m"], &[PositionX, PositionY]),
    ];
    let mut unmeasured: Vec<(String, String)> = needs
        .iter()
        .filter_map(|(ms, qs)| Some((ms, missing(qs)?)))
        .flat_map(|(ms, q)| {
            let why = format!("the bus profile carries no {}", q.name());
            ms.iter().map(move |m| ((*m).to_owned(), why.clone()))
        })
        .collect();
    // The ride needs the body's accelerations, which no bus quantity carries.
    for &m in RIDE_METRICS
        .iter()
        .filter(|&&m| m != "dynamic_load_coefficient_max")
    {
        unmeasured.push((
            m.to_owned(),
            "the bus carries no body acceleration".to_owned(),
        ));
    }
    if missing(&[WheelLoadFl, WheelLoadFr, WheelLoadRl, WheelLoadRr]).is_some() {
        unmeasured.push((
            "dynamic_load_coefficient_max".to_owned(),
            "the bus profile carries no wheel loads".to_owned(),
        ));
    }
    unmeasured
}

/// The plant's outputs as the bus carries them (bus units) back in SI: the quantities the
/// campaign's metrics read.
fn outputs_of(v: &OutputValues) -> crate::model::Outputs {
    let rad = |q| v.get(q).to_radians();
    crate::model::Outputs {
        roll: rad(Output::RollAngle),
        roll_rate: rad(Output::RollRate),
        lateral_accel: v.get(Output::LateralAccel),
        wheel_load: [
            Output::WheelLoadFl,
            Output::WheelLoadFr,
            Output::WheelLoadRl,
            Output::WheelLoadRr,
        ]
        .map(|q| v.get(q)),
        load_transfer_ratio: [Output::LoadTransferFront, Output::LoadTransferRear]
            .map(|q| v.get(q)),
        x: v.get(Output::PositionX),
        y: v.get(Output::PositionY),
        bar_torque: [Output::BarTorqueFront, Output::BarTorqueRear].map(|q| v.get(q)),
        road_wheel_angle: rad(Output::RoadWheelAngle),
        speed: v.get(Output::Speed) / 3.6,
        ..Default::default()
    }
}
