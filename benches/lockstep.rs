//! The lockstep campaign against the model's own speed (issue 22): the shipped suite
//! (`hil-config/tests/active-bar.toml`, 17 cases, 62 s of model time) run in lockstep on one
//! core, beside `sim::simulate` over the same cases (the same vehicle, road, steering rule, speed,
//! bar and duration each), in one sitting. The target: lockstep at least half the simulator's
//! speed. And the sweep suite (`hil-config/tests/sweep.toml`, 424 variants) with `--jobs 1` and
//! `--jobs 2`: on 2 cores at least 1.8x. `scripts/bench-lockstep.sh` runs this and prints the
//! ratios from criterion's estimates.

use std::path::Path;
use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use rollplant::bus::BusProfile;
use rollplant::campaign::{BuiltinEcu, CampaignBus, Case, Mode, Suite, load_suite, run_cases};
use rollplant::model::{Vehicle, VehicleParams};
use rollplant::sim::{SimSettings, simulate};
use std::hint::black_box;

fn campaign(suite: &str) -> (Suite, CampaignBus) {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let profile = Arc::new(BusProfile::embedded().unwrap());
    let settings = rollplant::config::load_plant(None).unwrap();
    let suite = load_suite(&repo.join(suite), &profile, settings.dt).unwrap();
    let bus = CampaignBus::new(
        profile,
        settings,
        VehicleParams::paper(),
        BuiltinEcu::BuiltinPid,
    );
    (suite, bus)
}

fn lockstep(suite: &Suite, bus: &CampaignBus, jobs: usize) {
    let selected: Vec<&Case> = suite.cases.iter().collect();
    let results = run_cases(
        suite,
        &selected,
        bus,
        &Mode::Lockstep { jobs },
        &mut (),
        false,
        &mut |_| Ok(()),
    )
    .unwrap();
    assert!(results.cases.iter().all(|c| c.passed));
    black_box(results);
}

/// Each case as `rollplant simulate` runs it: the same vehicle, road, rule, speed, bar, time.
fn simulated(suite: &Suite, bus: &CampaignBus) -> f64 {
    let mut roll = 0.0;
    for case in &suite.cases {
        let mut params = bus.vehicle.clone();
        for (p, x) in &case.vehicle {
            (p.set)(&mut params, *x);
        }
        let mut vehicle = Vehicle::new(params);
        if let Some(road) = &case.road {
            vehicle = vehicle.with_road(Arc::clone(&road.table));
        }
        let settings = SimSettings {
            speed: case.speed_kmh / 3.6,
            bar_mode: case.bar,
            hold_speed: bus.settings.hold_speed,
            dt: bus.settings.dt,
            duration: case.duration_s,
        };
        let (samples, _) = simulate(&vehicle, &case.rule, &settings).unwrap();
        roll += samples.last().unwrap().out.roll;
    }
    roll
}

fn shipped_suite(c: &mut Criterion) {
    let (suite, bus) = campaign("hil-config/tests/active-bar.toml");
    let seconds: f64 = suite.cases.iter().map(|c| c.duration_s).sum();
    let mut g = c.benchmark_group(format!("shipped_suite_{seconds:.0}_s"));
    g.sample_size(20);
    g.bench_function("lockstep_jobs_1", |b| b.iter(|| lockstep(&suite, &bus, 1)));
    g.bench_function("simulate", |b| {
        b.iter(|| black_box(simulated(&suite, &bus)))
    });
    g.finish();
}

fn sweep_jobs(c: &mut Criterion) {
    let (suite, bus) = campaign("hil-config/tests/sweep.toml");
    let mut g = c.benchmark_group(format!("sweep_{}_variants", suite.cases.len()));
    g.sample_size(10);
    for jobs in [1, 2] {
        g.bench_function(format!("lockstep_jobs_{jobs}"), |b| {
            b.iter(|| lockstep(&suite, &bus, jobs))
        });
    }
    g.finish();
}

criterion_group!(benches, shipped_suite, sweep_jobs);
criterion_main!(benches);
