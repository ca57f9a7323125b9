//! The run as the ECU sees it on the bus: one [`Sample`] per ROLL_STATE, the form `simulate`
//! summarises, rebuilt from the decoded frames.
//!
//! The plant publishes once per tick in identifier order, ROLL_STATE first, and each tick is one
//! model step. So a ROLL_STATE opens the sample of its tick and the WHEEL_LOADS, MOTION, POSITION
//! and BAR_STATE frames after it belong to the same tick; a message that is not due in that tick
//! (WHEEL_LOADS every 2 ms, the others every 10 ms) keeps its last value, as a bus receiver
//! holds it. A sample is complete when the next ROLL_STATE arrives. Its time is the count of
//! ticks since the first sample times the ROLL_STATE period; a gap in ROLL_STATE's Counter is
//! counted as lost frames and advances the time by the frames missed.
//!
//! What the bus does not carry stays zero: yaw angle, longitudinal acceleration and the
//! delivered bar torque. The road-wheel angle is the command the frame's echo names.

use super::latency::Applied;
use crate::can::{BarState, Motion, Position, RollState, WheelLoads};
use crate::model::Outputs;
use crate::sim::Sample;

/// Builds samples from decoded frames into memory reserved up front.
#[derive(Debug, Clone)]
pub struct Observer {
    dt: f64,
    last_index: u64,
    samples: Vec<Sample>,
    held: Outputs,
    open: Option<(u64, Outputs)>,
    /// Index of the latest ROLL_STATE of the run.
    index: Option<u64>,
    next_counter: Option<u8>,
    lost: u64,
    overflow: u64,
    lag: Option<(i64, i64)>,
}

impl Observer {
    /// An observer for samples `dt` seconds apart, up to sample index `last_index` (so
    /// `last_index + 1` samples when none is lost).
    pub fn new(dt: f64, last_index: u64) -> Self {
        let capacity = usize::try_from(last_index.saturating_add(1)).unwrap_or(usize::MAX);
        Self {
            dt,
            last_index,
            samples: Vec::with_capacity(capacity),
            held: Outputs::default(),
            open: None,
            index: None,
            next_counter: None,
            lost: 0,
            overflow: 0,
            lag: None,
        }
    }

    fn close(&mut self) {
        if let Some((index, mut out)) = self.open.take() {
            let roll = (
                out.roll,
                out.roll_rate,
                out.lateral_accel,
                out.road_wheel_angle,
            );
            out = self.held;
            (
                out.roll,
                out.roll_rate,
                out.lateral_accel,
                out.road_wheel_angle,
            ) = roll;
            // Pushing within the reserved capacity never reallocates.
            if self.samples.len() < self.samples.capacity() {
                self.samples.push(Sample {
                    time: index as f64 * self.dt,
                    out,
                });
            } else {
                self.overflow += 1;
            }
        }
    }

    /// A ROLL_STATE of the run, computed with the command `applied`: closes the previous tick's
    /// sample and opens this tick's. Ignored once the run is complete.
    pub fn roll(&mut self, m: &RollState, applied: &Applied) {
        if self.is_complete() {
            return;
        }
        let index = match (self.index, self.next_counter) {
            (Some(previous), Some(expected)) => {
                let gap = u64::from(m.counter.wrapping_sub(expected) & 0x0F);
                self.lost += gap;
                previous + 1 + gap
            }
            _ => 0,
        };
        self.close();
        self.index = Some(index);
        self.next_counter = Some(crate::can::e2e::next_counter(m.counter));
        if index > self.last_index {
            return;
        }
        let lag = index as i64 - applied.rule_tick as i64;
        self.lag = Some(
            self.lag
                .map_or((lag, lag), |(lo, hi)| (lo.min(lag), hi.max(lag))),
        );
        let out = Outputs {
            roll: m.roll_angle,
            roll_rate: m.roll_rate,
            lateral_accel: m.lateral_accel,
            road_wheel_angle: applied.angle,
            ..Outputs::default()
        };
        self.open = Some((index, out));
    }

    /// WHEEL_LOADS (FL, FR, RL, RR).
    pub fn wheel_loads(&mut self, m: &WheelLoads) {
        self.held.wheel_load = [m.front_left, m.front_right, m.rear_left, m.rear_right];
    }

    /// MOTION.
    pub fn motion(&mut self, m: &Motion) {
        self.held.speed = m.speed;
        self.held.sideslip = m.sideslip;
        self.held.yaw_rate = m.yaw_rate;
        self.held.pitch = m.pitch;
    }

    /// POSITION.
    pub fn position(&mut self, m: &Position) {
        self.held.x = m.x;
        self.held.y = m.y;
    }

    /// BAR_STATE.
    pub fn bar_state(&mut self, m: &BarState) {
        self.held.bar_force = [m.force_front, m.force_rear];
        self.held.load_transfer_ratio = [m.load_transfer_front, m.load_transfer_rear];
    }

    /// Whether the run is over: a ROLL_STATE after the one at `last_index` has closed it.
    pub fn is_complete(&self) -> bool {
        self.index.is_some_and(|i| i > self.last_index)
    }

    /// The index of the latest ROLL_STATE of the run, if one has arrived.
    pub fn latest_index(&self) -> Option<u64> {
        self.index
    }

    /// Whether the first sample has been opened.
    pub fn has_started(&self) -> bool {
        self.index.is_some()
    }

    /// The index of the run's last sample.
    pub fn last_index(&self) -> u64 {
        self.last_index
    }

    /// The least and the most ticks by which a sample's steering lagged its rule time: the
    /// sample's tick minus the rule tick of the command the plant had applied. Each value is
    /// the delay of the steering at one sample; their spread is how unevenly it was delayed.
    pub fn steer_lag_ticks(&self) -> Option<(i64, i64)> {
        self.lag
    }

    /// ROLL_STATE frames missed (Counter gaps) during the run.
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// Closes the open sample and returns all of them.
    pub fn finish(mut self) -> Vec<Sample> {
        self.close();
        self.samples
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn roll(deg: f64, counter: u8) -> RollState {
        RollState {
            roll_angle: deg.to_radians(),
            roll_rate: 0.0,
            lateral_accel: 0.0,
            counter,
            steer_echo: 0,
        }
    }

    const A: Applied = Applied {
        seq: 0,
        angle: 0.0,
        rule_tick: 0,
    };

    fn loads(n: f64) -> WheelLoads {
        WheelLoads {
            front_left: n,
            front_right: n + 1.0,
            rear_left: n + 2.0,
            rear_right: n + 3.0,
        }
    }

    #[test]
    fn frames_after_a_roll_state_belong_to_its_tick() {
        let mut o = Observer::new(1e-3, 3);
        o.wheel_loads(&loads(100.0));
        o.roll(&roll(1.0, 7), &A);
        o.wheel_loads(&loads(200.0));
        o.roll(&roll(2.0, 8), &A);
        o.roll(&roll(3.0, 9), &A);
        o.wheel_loads(&loads(300.0));
        assert!(!o.is_complete());
        o.roll(&roll(4.0, 10), &A);
        o.roll(&roll(5.0, 11), &A);
        assert!(o.is_complete());
        let s = o.finish();
        assert_eq!(s.len(), 4);
        let loads: Vec<f64> = s.iter().map(|s| s.out.wheel_load[0]).collect();
        assert_eq!(loads, [200.0, 200.0, 300.0, 300.0]);
        assert!((s[3].time - 0.003).abs() < 1e-12);
        assert!((s[2].out.roll.to_degrees() - 3.0).abs() < 1e-12);
    }

    #[test]
    fn a_counter_gap_counts_lost_frames_and_keeps_time() {
        let mut o = Observer::new(1e-3, 10);
        o.roll(&roll(0.0, 14), &A);
        o.roll(&roll(0.0, 15), &A);
        o.roll(&roll(0.0, 2), &A); // 0 and 1 lost
        let s = o.finish();
        let times: Vec<u64> = s.iter().map(|s| (s.time * 1e3).round() as u64).collect();
        assert_eq!(times, [0, 1, 4]);
    }

    #[test]
    fn tracks_how_late_the_steering_was_applied() {
        let mut o = Observer::new(1e-3, 10);
        for (k, rule_tick) in [0u64, 0, 1, 3, 3, 4].into_iter().enumerate() {
            let a = Applied { rule_tick, ..A };
            o.roll(&roll(0.0, k as u8), &a);
        }
        assert_eq!(o.steer_lag_ticks(), Some((0, 1)));
    }

    #[test]
    fn a_gap_over_the_end_completes_the_run() {
        let mut o = Observer::new(1e-3, 3);
        o.roll(&roll(0.0, 0), &A);
        o.roll(&roll(0.0, 1), &A);
        o.roll(&roll(0.0, 6), &A);
        assert!(o.is_complete());
        o.roll(&roll(9.0, 7), &A);
        let s = o.finish();
        assert_eq!(s.len(), 2);
        assert!(s.iter().all(|s| s.out.roll == 0.0));
    }

    #[test]
    fn never_keeps_more_than_the_run() {
        let mut o = Observer::new(1e-3, 2);
        for k in 0..10u8 {
            o.roll(&roll(0.0, k), &A);
        }
        assert_eq!(o.lost(), 0);
        assert_eq!(o.finish().len(), 3);
    }
}
