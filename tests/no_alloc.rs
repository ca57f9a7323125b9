//! After start-up, encoding, decoding and supervising never allocate: what the 1 kHz loop does
//! with the codec is counted by a global allocator that tallies this thread's allocations.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use rollplant::can::supervision::{CommandKind, RxConfig, RxSupervisor};
use rollplant::can::{
    AbarCmd, BarMode, BarState, Codec, FaultBits, Frame, Motion, PlantCtrl, PlantMode, PlantStatus,
    Position, RollState, RunCommand, SteerCmd, WheelLoads,
};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

/// One loop tick's worth of codec work at tick `i`; returns a value so nothing is optimised out.
fn tick(codec: &Codec, sup: &mut RxSupervisor, i: u64) -> u64 {
    let now = i * 1_000_000;
    let c = (i % 16) as u8;
    let angle = (i as f64 * 0.01).sin() * 0.5;
    let mut sum = 0u64;
    // What the ECU sends, good and bad, through the supervisor.
    let steer = codec.encode(&SteerCmd {
        road_wheel_angle: if i.is_multiple_of(50) { 2.0 } else { angle },
        counter: if i.is_multiple_of(70) {
            c.wrapping_add(3)
        } else {
            c
        },
    });
    let abar = codec.encode(&AbarCmd {
        bar_torque_front: 100.0,
        bar_torque_rear: -100.0,
        counter: c,
    });
    let ctrl = codec.encode(&PlantCtrl {
        run: RunCommand::Run,
        speed_setpoint: 20.0,
        bar_mode: BarMode::Active,
    });
    let junk = Frame::new(0x100, &[0xFF; 5]).unwrap();
    let unknown = Frame::new(0x7AB, &[1, 2, 3]).unwrap();
    for f in [&steer, &abar, &ctrl, &junk, &unknown, &steer] {
        match sup.accept(f, now) {
            Ok(_) => sum += 1,
            Err(r) => sum += r.kind() as u64,
        }
    }
    sup.note_error_frames(i % 2);
    sum += u64::from(sup.check_timeouts(now).any());
    // What the plant publishes, and the bench decodes.
    let frames = [
        codec.encode(&RollState {
            roll_angle: angle * 0.1,
            roll_rate: 0.2,
            lateral_accel: 3.0,
            counter: c,
            steer_echo: c,
        }),
        codec.encode(&WheelLoads {
            front_left: 4000.0,
            front_right: 3000.0,
            rear_left: 3500.0,
            rear_right: f64::NAN,
        }),
        codec.encode(&Motion {
            speed: 20.0,
            sideslip: 0.01,
            yaw_rate: 0.1,
            pitch: 0.0,
        }),
        codec.encode(&Position {
            x: i as f64,
            y: -(i as f64),
        }),
        codec.encode(&BarState {
            force_front: 10.0,
            force_rear: 20.0,
            load_transfer_front: 0.5,
            load_transfer_rear: 1.5,
        }),
        codec.encode(&PlantStatus {
            tick_counter: i,
            overrun_count: 1,
            worst_lateness: std::time::Duration::from_micros(i),
            mode: PlantMode::Running,
            faults: sup.take_window_faults() | FaultBits::ROLLOVER,
        }),
    ];
    for f in &frames {
        sum += u64::from(codec.decode::<RollState>(f).is_ok());
        sum += u64::from(codec.decode::<WheelLoads>(f).is_ok());
        sum += u64::from(codec.decode::<Motion>(f).is_ok());
        sum += u64::from(codec.decode::<Position>(f).is_ok());
        sum += u64::from(codec.decode::<BarState>(f).is_ok());
        sum += u64::from(codec.decode::<PlantStatus>(f).is_ok());
    }
    sum
}

#[test]
fn the_loop_path_does_not_allocate() {
    let codec = Codec::embedded().unwrap();
    let mut sup = RxSupervisor::new(&codec, RxConfig::default());
    sup.set_required(CommandKind::Steer, true, 0);
    let start_up = allocations();
    assert!(start_up > 0, "the counting allocator is not in use");

    let before = allocations();
    let mut sum = 0;
    for i in 0..5_000 {
        sum += tick(&codec, &mut sup, i);
    }
    let during = allocations() - before;
    assert_eq!(
        during, 0,
        "{during} allocations in 5000 ticks (checksum {sum})"
    );
    // The ticks did the work they claim: good, bad and unknown frames were all seen.
    let counts = sup.counts();
    assert!(counts.accepted(CommandKind::Steer) > 4_000);
    assert!(counts.rejected_total() > 10_000);
}
