//! Publishing the plant's state by the DBC's message periods.

use crate::can::{
    BarState, CanMessage, Codec, Frame, Motion, PlantStatus, Position, RollState, WheelLoads, e2e,
};
use crate::model::Outputs;

/// Encodes the state messages when their periods are due, on the tick grid.
#[derive(Debug, Clone)]
pub struct Publisher {
    /// Period of each output message in ticks: ROLL_STATE, WHEEL_LOADS, MOTION, POSITION,
    /// BAR_STATE, PLANT_STATUS.
    period_ticks: [u64; 6],
    /// Frames sent per output message, in the same order.
    sent: [u64; 6],
    roll_counter: u8,
}

/// The output messages in publishing order, as named in the DBC.
pub const OUTPUT_NAMES: [&str; 6] = [
    "ROLL_STATE",
    "WHEEL_LOADS",
    "MOTION",
    "POSITION",
    "BAR_STATE",
    "PLANT_STATUS",
];

fn ticks<M: CanMessage>(codec: &Codec, dt: f64) -> u64 {
    let period = codec.layout::<M>().period().as_secs_f64();
    ((period / dt).round() as u64).max(1)
}

impl Publisher {
    /// A publisher for a loop of period `dt` seconds.
    pub fn new(codec: &Codec, dt: f64) -> Self {
        Self {
            period_ticks: [
                ticks::<RollState>(codec, dt),
                ticks::<WheelLoads>(codec, dt),
                ticks::<Motion>(codec, dt),
                ticks::<Position>(codec, dt),
                ticks::<BarState>(codec, dt),
                ticks::<PlantStatus>(codec, dt),
            ],
            sent: [0; 6],
            roll_counter: 15,
        }
    }

    /// Frames sent so far per output message, with the message names.
    pub fn sent(&self) -> [(&'static str, u64); 6] {
        std::array::from_fn(|k| (OUTPUT_NAMES[k], self.sent[k]))
    }

    /// Whether PLANT_STATUS is due at `tick` (the status window closes then).
    pub fn status_due(&self, tick: u64) -> bool {
        tick.is_multiple_of(self.period_ticks[5])
    }

    /// Encodes every message due at `tick` and hands each frame to `send`, in ID order.
    /// `steer_echo` is the counter of the last STEER_CMD applied in this tick (ROLL_STATE's
    /// `SteerCounterEcho`).
    pub fn publish(
        &mut self,
        codec: &Codec,
        tick: u64,
        out: &Outputs,
        status: &PlantStatus,
        steer_echo: u8,
        send: &mut impl FnMut(&Frame),
    ) {
        let period = self.period_ticks;
        let sent = &mut self.sent;
        let mut due = |k: usize| {
            let d = tick.is_multiple_of(period[k]);
            sent[k] += u64::from(d);
            d
        };
        if due(0) {
            self.roll_counter = e2e::next_counter(self.roll_counter);
            send(&codec.encode(&RollState {
                roll_angle: out.roll,
                roll_rate: out.roll_rate,
                lateral_accel: out.lateral_accel,
                counter: self.roll_counter,
                steer_echo,
            }));
        }
        if due(1) {
            let l = out.wheel_load;
            send(&codec.encode(&WheelLoads {
                front_left: l[0],
                front_right: l[1],
                rear_left: l[2],
                rear_right: l[3],
            }));
        }
        if due(2) {
            send(&codec.encode(&Motion {
                speed: out.speed,
                sideslip: out.sideslip,
                yaw_rate: out.yaw_rate,
                pitch: out.pitch,
            }));
        }
        if due(3) {
            send(&codec.encode(&Position { x: out.x, y: out.y }));
        }
        if due(4) {
            send(&codec.encode(&BarState {
                force_front: out.bar_force[0],
                force_rear: out.bar_force[1],
                load_transfer_front: out.load_transfer_ratio[0],
                load_transfer_rear: out.load_transfer_ratio[1],
            }));
        }
        if due(5) {
            send(&codec.encode(status));
        }
    }
}

/// The frames the plant would have published during an offline run, with their times (ns from
/// the start of the run): the same schedule and encoding as the real-time loop, a fault-free
/// running status, and no STEER_CMD read (the steering came from the rule, not the bus).
pub fn offline_frames(codec: &Codec, samples: &[crate::sim::Sample], dt: f64) -> Vec<(u64, Frame)> {
    let mut publisher = Publisher::new(codec, dt);
    let mut frames = Vec::new();
    for (tick, s) in samples.iter().enumerate() {
        let mut faults = crate::can::FaultBits::NONE;
        if s.out.wheel_lifted().iter().any(|&l| l) {
            faults |= crate::can::FaultBits::WHEEL_LIFT_OFF;
        }
        if s.out.rolling_over() {
            faults |= crate::can::FaultBits::ROLLOVER;
        }
        let status = PlantStatus {
            tick_counter: tick as u64,
            overrun_count: 0,
            worst_lateness: std::time::Duration::ZERO,
            mode: crate::can::PlantMode::Running,
            faults,
        };
        let time_ns = (s.time * 1e9).round() as u64;
        let echo = super::core::NO_STEER_YET;
        publisher.publish(codec, tick as u64, &s.out, &status, echo, &mut |f| {
            frames.push((time_ns, *f))
        });
    }
    frames
}
