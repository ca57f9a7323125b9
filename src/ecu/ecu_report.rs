//! What an ECU session reports: the case, the run's summary from the decoded frames, the
//! round-trip latency, the counts and the loop's timing, as text or JSON.

use serde::Serialize;

use super::controller::Controller;
use super::latency::LatencyCounts;
use super::phase::SessionPhase;
use crate::model::BarMode;
use crate::rt::{LoopTiming, Percentiles, Stalls};
use crate::sim::{Figure, Sample, Summary};

/// The case a session plays, in edge units, for the report.
#[derive(Debug, Clone, Serialize)]
pub struct SessionCase {
    /// The rule's name.
    pub maneuver: String,
    /// Speed, km/h.
    pub speed_kmh: f64,
    /// Bar mode.
    pub bar: BarMode,
    /// Control law.
    pub controller: Controller,
    /// Model time of the run, s.
    pub duration_s: f64,
}

/// What an ECU session reports.
#[derive(Debug, Clone, Serialize)]
pub struct EcuReport {
    /// What was played.
    pub case: SessionCase,
    /// The bus, as `interface channel`.
    pub bus: String,
    /// The run's summary from the decoded frames; `None` if no sample arrived.
    pub summary: Option<Summary>,
    /// Figures of the summary the bus profile carries no signal for: not measured (they read
    /// 0 in `summary`, and the text leaves them out).
    pub not_on_bus: Vec<Figure>,
    /// Whether the clock message carries the steering counter echo: without it the round trip
    /// and the steering lag are not measured (`latency_us` reads 0, `steer_lag_ticks` none).
    pub steer_echo: bool,
    /// Samples received (one per plant tick of the run).
    pub samples: usize,
    /// Samples a complete run has.
    pub expected_samples: u64,
    /// Whether the run reached its duration.
    pub complete: bool,
    /// When the plant was lost mid-run (its last new frame, run time), s.
    pub plant_lost_at_s: Option<f64>,
    /// ROLL_STATE frames lost during the run (Counter gaps).
    pub lost_roll_frames: u64,
    /// The least and the most ticks by which a sample's steering lagged its rule time (the
    /// sample's tick minus the rule tick of the command the plant had applied).
    pub steer_lag_ticks: Option<(i64, i64)>,
    /// Samples whose applied command came from an ambiguous echo (the plant read 16 or more
    /// commands in one tick); their steering and lag assume it applied the newest.
    pub ambiguous_samples: u64,
    /// Round-trip latency, us: STEER_CMD sent to the first ROLL_STATE that reflects it.
    pub latency_us: Percentiles,
    /// How the STEER_CMD round trips ended.
    pub latency_counts: LatencyCounts,
    /// Frames sent per command message.
    pub frames_sent: Vec<(String, u64)>,
    /// Per command message, the gaps between its consecutive sends of more than two of its
    /// periods (their ends on CLOCK_REALTIME, s): what the plant saw of the ECU's stalls.
    pub send_gaps: Vec<(String, Stalls)>,
    /// Frames received per plant message.
    pub frames_received: Vec<(String, u64)>,
    /// Frames that did not decode.
    pub bad_frames: u64,
    /// Failed sends and receives.
    pub bus_errors: u64,
    /// Error frames reported by the bus.
    pub error_frames: u64,
    /// Fault bits the plant reported during the run.
    pub plant_faults: String,
    /// Overruns the plant reported during the run.
    pub plant_overruns: u64,
    /// The ECU loop's timing.
    pub ecu_loop: LoopTiming,
    /// Where the ECU loop's releases sat relative to the plant's.
    pub phase: SessionPhase,
    /// Log records dropped because the recording thread fell behind.
    pub log_dropped: u64,
    /// The samples themselves.
    #[serde(skip)]
    pub run: Vec<Sample>,
}

impl EcuReport {
    /// The report as text: the `simulate` summary, then latency, counts and timing.
    pub fn text(&self) -> String {
        let c = &self.case;
        let lower = |d: &dyn std::fmt::Debug| format!("{d:?}").to_lowercase();
        let mut t = format!(
            "ECU: {} at {} km/h, {}, controller {}, {} s, on {}\n",
            c.maneuver,
            c.speed_kmh,
            c.bar.label(),
            lower(&c.controller),
            c.duration_s,
            self.bus
        );
        match &self.summary {
            Some(s) => t += &s.text_without(&self.not_on_bus),
            None => t += "no samples: the plant never answered the run's steering\n",
        }
        if let Some(at) = self.plant_lost_at_s {
            t += &format!(
                "PLANT LOST            at {at:.3} s: no new frame for the connect timeout\n"
            );
        }
        let p = &self.latency_us;
        let n = &self.latency_counts;
        let list = |v: &[(String, u64)]| {
            v.iter()
                .map(|(n, c)| format!("{n} {c}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let no_echo = "not measured (the bus carries no steering counter echo)";
        let round_trip = if self.steer_echo {
            format!(
                "p50 {:.1}, p99 {:.1}, p99.9 {:.1}, max {:.1} us over {} STEER_CMD ({} echoed, {} \
                 read in one tick with a newer one, {} unanswered)\n\
                 \x20                     (STEER_CMD sent -> receipt of the first ROLL_STATE the \
                 plant computed after reading it)",
                p.p50,
                p.p99,
                p.p999,
                p.max,
                n.echoed + n.overtaken,
                n.echoed,
                n.overtaken,
                n.unanswered,
            )
        } else {
            no_echo.to_owned()
        };
        let lag = match self.steer_lag_ticks {
            _ if !self.steer_echo => no_echo.to_owned(),
            Some((lo, hi)) => format!(
                "{lo} to {hi} ticks (plant tick of each sample minus the rule tick of the command \
                 it applied){}",
                match self.ambiguous_samples {
                    0 => String::new(),
                    n => format!(
                        "; {n} samples after a stall of 16+ ticks assume the newest command"
                    ),
                }
            ),
            None => "-".into(),
        };
        t += &format!(
            "samples               {} of {}{}, {} ROLL_STATE frames lost\n\
             steering lag          {lag}\n\
             round trip            {round_trip}\n\
             plant during the run  faults {}, overruns reported {}\n\
             ECU sent              {}\n\
             ECU received          {} ({} bad, {} bus errors, {} error frames)\n\
             ECU loop              {}\n\
             ECU phase             {}\n",
            self.samples,
            self.expected_samples,
            if self.complete { "" } else { " (INCOMPLETE)" },
            self.lost_roll_frames,
            self.plant_faults,
            self.plant_overruns,
            list(&self.frames_sent),
            list(&self.frames_received),
            self.bad_frames,
            self.bus_errors,
            self.error_frames,
            self.ecu_loop.line(),
            self.phase.how,
        );
        let gaps: Vec<String> = self
            .frames_sent
            .iter()
            .zip(&self.send_gaps)
            .filter(|((_, sent), _)| *sent > 0)
            .map(|((name, _), (_, g))| match g.count {
                0 => format!("{name} 0"),
                n => format!("{name} {n} (longest {:.1} ms)", g.longest_ms()),
            })
            .collect();
        t += &format!(
            "ECU send gaps         {} (over 2 periods between consecutive sends)\n",
            gaps.join(", ")
        );
        if self.log_dropped > 0 {
            t += &format!("record: {} frames dropped\n", self.log_dropped);
        }
        t
    }
}
