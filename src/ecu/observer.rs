//! The run as the ECU sees it on the bus: one [`Sample`] per frame of the clock message (the
//! output message that carries `roll_angle_deg`: ROLL_STATE on the default bus), the form
//! `simulate` summarises, rebuilt from the decoded frames.
//!
//! The plant publishes once per tick in identifier order and each tick is one model step. So a
//! clock frame opens the sample of its tick and the frames after it belong to the same tick; a
//! message that is not due in that tick keeps its last value, as a bus receiver holds it. A
//! sample is complete when the next clock frame arrives. Its time is the instant the frame
//! describes, the end of its tick's model step: one plus the count of ticks since the first
//! sample, times the clock message's period (`simulate`'s sample of the same instant); a gap in the clock message's counter
//! (when it has one) is counted as lost frames and advances the time by the frames missed.
//!
//! What the bus does not carry stays zero. The road-wheel angle is the command the frame's
//! echo names.

use super::latency::Applied;
use crate::bus::quantity::OutputValues;
use crate::model::Outputs;
use crate::plant::outputs_from_values;
use crate::sim::Sample;

/// Builds samples from decoded frames into memory reserved up front.
#[derive(Debug, Clone)]
pub struct Observer {
    dt: f64,
    last_index: u64,
    samples: Vec<Sample>,
    held: OutputValues,
    open: Option<(u64, OutputValues, f64)>,
    /// Index of the latest clock frame of the run.
    index: Option<u64>,
    /// The counter expected next, and the counter's modulo.
    next_counter: Option<(u64, u64)>,
    lost: u64,
    overflow: u64,
    lag: Option<(i64, i64)>,
    ambiguous: u64,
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
            held: OutputValues::default(),
            open: None,
            index: None,
            next_counter: None,
            lost: 0,
            overflow: 0,
            lag: None,
            ambiguous: 0,
        }
    }

    fn close(&mut self) {
        if let Some((index, clock, angle)) = self.open.take() {
            let mut out = Outputs::default();
            outputs_from_values(&self.held, &mut out);
            outputs_from_values(&clock, &mut out);
            out.road_wheel_angle = angle;
            // Pushing within the reserved capacity never reallocates.
            if self.samples.len() < self.samples.capacity() {
                self.samples.push(Sample {
                    // The frame is the state after its tick's step.
                    time: (index + 1) as f64 * self.dt,
                    out,
                });
            } else {
                self.overflow += 1;
            }
        }
    }

    /// A clock frame of the run with its decoded values and its counter (with the counter's
    /// modulo), computed with the command `applied`: closes the previous tick's sample and
    /// opens this tick's. Ignored once the run is complete.
    pub fn clock(&mut self, values: &OutputValues, counter: Option<(u64, u64)>, applied: &Applied) {
        if self.is_complete() {
            return;
        }
        let index = match (self.index, self.next_counter, counter) {
            (Some(previous), Some((expected, m)), Some((c, _))) => {
                let gap = (c % m + m - expected % m) % m;
                self.lost += gap;
                previous + 1 + gap
            }
            (Some(previous), _, _) => previous + 1,
            _ => 0,
        };
        self.close();
        self.index = Some(index);
        self.next_counter = counter.map(|(c, m)| ((c + 1) % m.max(1), m.max(1)));
        if index > self.last_index {
            return;
        }
        self.ambiguous += u64::from(applied.ambiguous);
        let lag = index as i64 - applied.rule_tick as i64;
        self.lag = Some(
            self.lag
                .map_or((lag, lag), |(lo, hi)| (lo.min(lag), hi.max(lag))),
        );
        self.open = Some((index, *values, applied.angle));
    }

    /// Any other output frame's decoded values (NaN where the frame carries nothing): held
    /// until a newer frame replaces them.
    pub fn hold(&mut self, values: &OutputValues) {
        for (h, v) in self.held.0.iter_mut().zip(values.0) {
            if !v.is_nan() {
                *h = v;
            }
        }
    }

    /// Whether the run is over: a clock frame after the one at `last_index` has closed it.
    pub fn is_complete(&self) -> bool {
        self.index.is_some_and(|i| i > self.last_index)
    }

    /// The index of the latest clock frame of the run, if one has arrived.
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

    /// Samples whose applied command came from an ambiguous echo (see
    /// [`super::LatencyMeter`]): their steering and lag may name a newer command than the one
    /// the plant applied.
    pub fn ambiguous(&self) -> u64 {
        self.ambiguous
    }

    /// Clock frames missed (counter gaps) during the run.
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
    use crate::bus::quantity::Output;

    fn roll(deg: f64) -> OutputValues {
        let mut v = OutputValues::default();
        v.set(Output::RollAngle, deg);
        v
    }

    const A: Applied = Applied {
        seq: 0,
        angle: 0.0,
        rule_tick: 0,
        ambiguous: false,
    };

    fn c(counter: u64) -> Option<(u64, u64)> {
        Some((counter, 16))
    }

    fn loads(n: f64) -> OutputValues {
        let mut v = OutputValues::default();
        for (k, q) in Output::WHEEL_LOADS.into_iter().enumerate() {
            v.set(q, n + k as f64);
        }
        v
    }

    #[test]
    fn frames_after_a_clock_frame_belong_to_its_tick() {
        let mut o = Observer::new(1e-3, 3);
        o.hold(&loads(100.0));
        o.clock(&roll(1.0), c(7), &A);
        o.hold(&loads(200.0));
        o.clock(&roll(2.0), c(8), &A);
        o.clock(&roll(3.0), c(9), &A);
        o.hold(&loads(300.0));
        assert!(!o.is_complete());
        o.clock(&roll(4.0), c(10), &A);
        o.clock(&roll(5.0), c(11), &A);
        assert!(o.is_complete());
        let s = o.finish();
        assert_eq!(s.len(), 4);
        let loads: Vec<f64> = s.iter().map(|s| s.out.wheel_load[0]).collect();
        assert_eq!(loads, [200.0, 200.0, 300.0, 300.0]);
        assert!((s[3].time - 0.004).abs() < 1e-12, "after the 4th step");
        assert!((s[2].out.roll.to_degrees() - 3.0).abs() < 1e-12);
    }

    #[test]
    fn a_counter_gap_counts_lost_frames_and_keeps_time() {
        let mut o = Observer::new(1e-3, 10);
        o.clock(&roll(0.0), c(14), &A);
        o.clock(&roll(0.0), c(15), &A);
        o.clock(&roll(0.0), c(2), &A); // 0 and 1 lost
        let s = o.finish();
        let times: Vec<u64> = s.iter().map(|s| (s.time * 1e3).round() as u64).collect();
        assert_eq!(times, [1, 2, 5]);
        // Without a counter each frame is the next tick.
        let mut o = Observer::new(1e-3, 10);
        for _ in 0..3 {
            o.clock(&roll(0.0), None, &A);
        }
        assert_eq!(o.finish().len(), 3);
    }

    #[test]
    fn tracks_how_late_the_steering_was_applied() {
        let mut o = Observer::new(1e-3, 10);
        for (k, rule_tick) in [0u64, 0, 1, 3, 3, 4].into_iter().enumerate() {
            let a = Applied { rule_tick, ..A };
            o.clock(&roll(0.0), c(k as u64), &a);
        }
        assert_eq!(o.steer_lag_ticks(), Some((0, 1)));
    }

    #[test]
    fn a_gap_over_the_end_completes_the_run() {
        let mut o = Observer::new(1e-3, 3);
        o.clock(&roll(0.0), c(0), &A);
        o.clock(&roll(0.0), c(1), &A);
        o.clock(&roll(0.0), c(6), &A);
        assert!(o.is_complete());
        o.clock(&roll(9.0), c(7), &A);
        let s = o.finish();
        assert_eq!(s.len(), 2);
        assert!(s.iter().all(|s| s.out.roll == 0.0));
    }

    #[test]
    fn never_keeps_more_than_the_run() {
        let mut o = Observer::new(1e-3, 2);
        for k in 0..10 {
            o.clock(&roll(0.0), c(k), &A);
        }
        assert_eq!(o.lost(), 0);
        assert_eq!(o.finish().len(), 3);
    }
}
