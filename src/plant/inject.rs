//! Fault injection: faults scheduled in model time that the plant applies to what it reads from
//! the driver, what its actuators deliver and what it publishes. Deterministic: a window is a
//! range of model steps, and noise comes from a seeded generator, so the same schedule on the
//! same inputs gives the same frames bit for bit. While any fault is active the plant raises
//! InjectedFault (PLANT_HEALTH), so every log shows it.
//!
//! Sensor faults change only what the bus carries (the model runs on); actuator faults change
//! the bar torque the model receives; a lost steering input makes the plant ignore the driver's
//! steering frames, so the command timeout and its fallback take over as for a real loss.

use rand::SeedableRng;
use rand::rngs::SmallRng;
use rand_distr::{Distribution, Normal};

use crate::bus::quantity::{Output, OutputValues};
use crate::can::Frame;

/// What a sensor fault does to one output quantity (in its bus unit: deg, N, km/h...).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SignalFault {
    /// Adds this value.
    Bias(f64),
    /// Multiplies by this factor.
    Scale(f64),
    /// Reads this value.
    Stuck(f64),
    /// Adds gaussian noise of this standard deviation.
    Noise(f64),
}

/// What a counter fault does on a protected output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CounterFault {
    /// The counter repeats its value from the fault's start.
    Frozen,
    /// The counter steps by this many extra values each frame.
    Jump(u64),
}

/// What an actuator fault does to the bar torque the model receives (both axles).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TorqueFault {
    /// Stays at the torque commanded when the fault began.
    Stuck,
    /// Limited to +-this torque, N m.
    Limit(f64),
    /// The sign is reversed.
    Reversed,
}

/// One fault.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// An output message (index into the profile's outputs) is not sent.
    Drop(usize),
    /// An output message repeats the values of the fault's start; its counter runs on (`false`)
    /// or repeats too (`true`).
    Freeze(usize, bool),
    /// An output quantity is corrupted on the bus.
    Signal(Output, SignalFault),
    /// The outputs go out this many model steps late (every message, values of an older tick).
    Latency(u64),
    /// A protected output message carries a wrong checksum.
    WrongChecksum(usize),
    /// A protected output message's counter misbehaves.
    Counter(usize, CounterFault),
    /// The bar actuators misbehave.
    Torque(TorqueFault),
    /// No plant frame at all.
    BusOff,
    /// The plant ignores the driver's steering frames.
    SteeringLost,
}

/// A fault and its window of model steps `[from, to)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scheduled {
    /// The fault.
    pub fault: Fault,
    /// First model step it is active in.
    pub from_step: u64,
    /// First model step after it.
    pub to_step: u64,
}

/// Most model steps of injected latency (the history is preallocated).
pub const MAX_LATENCY_STEPS: u64 = 500;

/// The schedule and what its faults hold while active. Built before the run; no allocation in
/// the step.
#[derive(Debug, Clone)]
pub struct Injector {
    faults: Vec<Active>,
    rng: SmallRng,
    /// The outputs of the last `MAX_LATENCY_STEPS` steps, for injected latency (empty without).
    history: Vec<OutputValues>,
    step: u64,
}

#[derive(Debug, Clone)]
struct Active {
    s: Scheduled,
    /// What the fault holds since it became active (cleared when it ends): the frozen outputs,
    /// the stuck torque, the frozen counter value or the jump's offset so far.
    held: Option<OutputValues>,
    torque: Option<[f64; 2]>,
    counter: Option<u64>,
    on: bool,
}

impl Default for Injector {
    fn default() -> Self {
        Self::new(Vec::new(), 0)
    }
}

impl Injector {
    /// An injector for `schedule`, noise seeded with `seed`.
    pub fn new(schedule: Vec<Scheduled>, seed: u64) -> Self {
        let latency = schedule
            .iter()
            .any(|s| matches!(s.fault, Fault::Latency(_)));
        Self {
            faults: schedule
                .into_iter()
                .map(|s| Active {
                    s,
                    held: None,
                    torque: None,
                    counter: None,
                    on: false,
                })
                .collect(),
            rng: SmallRng::seed_from_u64(seed),
            history: if latency {
                vec![OutputValues::default(); MAX_LATENCY_STEPS as usize + 1]
            } else {
                Vec::new()
            },
            step: 0,
        }
    }

    /// Whether the schedule has any fault.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty()
    }

    /// Moves to model step `step` (the step the tick runs, or the last one when not running):
    /// switches faults on and off. Returns whether any fault is active.
    pub fn at(&mut self, step: u64) -> bool {
        self.step = step;
        let mut any = false;
        for a in &mut self.faults {
            let on = (a.s.from_step..a.s.to_step).contains(&step);
            if on != a.on {
                a.on = on;
                (a.held, a.torque, a.counter) = (None, None, None);
            }
            any |= on;
        }
        any
    }

    /// Whether the plant should ignore a steering frame now.
    pub fn steering_lost(&self) -> bool {
        self.active()
            .any(|a| matches!(a.s.fault, Fault::SteeringLost))
    }

    /// The bar torque the actuators deliver for command `cmd` (N m per axle).
    pub fn torque(&mut self, cmd: [f64; 2]) -> [f64; 2] {
        let mut t = cmd;
        for a in self.faults.iter_mut().filter(|a| a.on) {
            let Fault::Torque(f) = a.s.fault else {
                continue;
            };
            match f {
                TorqueFault::Stuck => t = *a.torque.get_or_insert(cmd),
                TorqueFault::Limit(max) => t = t.map(|x| x.clamp(-max, max)),
                TorqueFault::Reversed => t = t.map(|x| -x),
            }
        }
        t
    }

    /// Corrupts the published values (`values`, in bus units) as the sensor faults say, and
    /// replaces them with an older step's for injected latency.
    pub fn sensors(&mut self, values: &mut OutputValues) {
        if !self.history.is_empty() {
            let n = self.history.len() as u64;
            self.history[(self.step % n) as usize] = *values;
            let delay = self
                .active()
                .filter_map(|a| match a.s.fault {
                    Fault::Latency(d) => Some(d.min(MAX_LATENCY_STEPS)),
                    _ => None,
                })
                .max();
            if let Some(d) = delay {
                *values = self.history[(self.step.saturating_sub(d) % n) as usize];
            }
        }
        for k in 0..self.faults.len() {
            if !self.faults[k].on {
                continue;
            }
            if let Fault::Signal(q, f) = self.faults[k].s.fault {
                let v = values.get(q);
                let corrupted = match f {
                    SignalFault::Bias(b) => v + b,
                    SignalFault::Scale(s) => v * s,
                    SignalFault::Stuck(x) => x,
                    SignalFault::Noise(sigma) => {
                        let n =
                            Normal::new(0.0, sigma.abs()).map_or(0.0, |n| n.sample(&mut self.rng));
                        v + n
                    }
                };
                values.set(q, corrupted);
            }
        }
    }

    /// What output message `k` is encoded from: the values of the freeze's start while frozen,
    /// else `values`.
    pub fn values_for<'a>(&'a mut self, k: usize, values: &'a OutputValues) -> &'a OutputValues {
        let i = self
            .faults
            .iter()
            .position(|a| a.on && matches!(a.s.fault, Fault::Freeze(m, _) if m == k));
        match i {
            Some(i) => self.faults[i].held.get_or_insert(*values),
            None => values,
        }
    }

    /// Whether output message `k` is sent at all now.
    pub fn sends(&self, k: usize) -> bool {
        !self.active().any(|a| match a.s.fault {
            Fault::BusOff => true,
            Fault::Drop(m) => m == k,
            _ => false,
        })
    }

    /// The counter value output message `k` is encoded with, for its own next value `next`.
    pub fn counter(&mut self, k: usize, next: u64) -> u64 {
        let mut c = next;
        for a in self.faults.iter_mut().filter(|a| a.on) {
            match a.s.fault {
                Fault::Counter(m, CounterFault::Frozen) | Fault::Freeze(m, true) if m == k => {
                    c = *a.counter.get_or_insert(next);
                }
                Fault::Counter(m, CounterFault::Jump(by)) if m == k => {
                    let offset = a.counter.unwrap_or(0) + by;
                    a.counter = Some(offset);
                    c = next.wrapping_add(offset);
                }
                _ => {}
            }
        }
        c
    }

    /// Damages an encoded frame of output message `k` (a wrong checksum).
    pub fn damage(&self, k: usize, frame: &mut Frame, checksum_byte: Option<usize>) {
        let wrong = self
            .active()
            .any(|a| matches!(a.s.fault, Fault::WrongChecksum(m) if m == k));
        if let (true, Some(b)) = (wrong, checksum_byte) {
            let mut data = [0u8; 64];
            let n = frame.data().len();
            data[..n].copy_from_slice(frame.data());
            if b < n {
                data[b] ^= 0x5A;
                let damaged = if frame.is_fd() {
                    Frame::fd(frame.can_id(), &data[..n], frame.bitrate_switch())
                } else {
                    Frame::classic(frame.can_id(), &data[..n])
                };
                if let Ok(f) = damaged {
                    *frame = f;
                }
            }
        }
    }

    fn active(&self) -> impl Iterator<Item = &Active> {
        self.faults.iter().filter(|a| a.on)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(fault: Fault) -> Injector {
        Injector::new(
            vec![Scheduled {
                fault,
                from_step: 10,
                to_step: 20,
            }],
            7,
        )
    }

    #[test]
    fn a_fault_acts_only_in_its_window() {
        let mut i = one(Fault::Torque(TorqueFault::Reversed));
        assert!(!i.at(9));
        assert_eq!(i.torque([100.0, -50.0]), [100.0, -50.0]);
        assert!(i.at(10));
        assert_eq!(i.torque([100.0, -50.0]), [-100.0, 50.0]);
        assert!(i.at(19));
        assert!(!i.at(20));
        assert_eq!(i.torque([100.0, -50.0]), [100.0, -50.0]);
    }

    #[test]
    fn stuck_torque_holds_the_command_of_the_fault_start() {
        let mut i = one(Fault::Torque(TorqueFault::Stuck));
        i.at(10);
        assert_eq!(i.torque([300.0, 200.0]), [300.0, 200.0]);
        i.at(11);
        assert_eq!(i.torque([0.0, 0.0]), [300.0, 200.0]);
        i.at(20);
        assert_eq!(i.torque([0.0, 0.0]), [0.0, 0.0]);
    }

    #[test]
    fn sensor_faults_change_the_bus_values() {
        let mut i = one(Fault::Signal(Output::RollAngle, SignalFault::Bias(2.0)));
        let mut v = OutputValues::default();
        v.set(Output::RollAngle, 1.0);
        i.at(10);
        i.sensors(&mut v);
        assert_eq!(v.get(Output::RollAngle), 3.0);
        // Noise is seeded: the same schedule gives the same values.
        let noisy = |seed| {
            let mut i = Injector::new(
                vec![Scheduled {
                    fault: Fault::Signal(Output::RollAngle, SignalFault::Noise(0.1)),
                    from_step: 0,
                    to_step: 100,
                }],
                seed,
            );
            (0..100)
                .map(|k| {
                    i.at(k);
                    let mut v = OutputValues::default();
                    v.set(Output::RollAngle, 0.0);
                    i.sensors(&mut v);
                    v.get(Output::RollAngle)
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(noisy(1), noisy(1));
        assert_ne!(noisy(1), noisy(2));
        let sd = (noisy(1).iter().map(|x| x * x).sum::<f64>() / 100.0).sqrt();
        assert!((0.05..0.2).contains(&sd), "{sd}");
    }

    #[test]
    fn latency_publishes_an_older_step() {
        let mut i = one(Fault::Latency(3));
        for step in 0..15 {
            i.at(step);
            let mut v = OutputValues::default();
            v.set(Output::RollAngle, step as f64);
            i.sensors(&mut v);
            let expected = if step >= 10 { step - 3 } else { step };
            assert_eq!(v.get(Output::RollAngle), expected as f64, "step {step}");
        }
    }

    #[test]
    fn counters_freeze_and_jump_and_messages_drop() {
        let mut i = one(Fault::Counter(0, CounterFault::Frozen));
        i.at(10);
        assert_eq!(i.counter(0, 5), 5);
        assert_eq!(i.counter(0, 6), 5);
        assert_eq!(i.counter(1, 6), 6);
        let mut i = one(Fault::Counter(0, CounterFault::Jump(2)));
        i.at(10);
        assert_eq!(i.counter(0, 5), 7);
        assert_eq!(i.counter(0, 6), 10);
        let mut i = one(Fault::Drop(3));
        i.at(10);
        assert!(!i.sends(3) && i.sends(2));
        let mut i = one(Fault::BusOff);
        i.at(10);
        assert!(!i.sends(0) && !i.sends(5));
    }
}
