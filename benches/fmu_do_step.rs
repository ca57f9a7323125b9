//! The FMU's `fmi3DoStep` of 10 ms against ten model steps (`rk4_step`) of 1 ms, on the same
//! mid-corner state (paper-fig5 at 75 km/h, passive bar, steering held): the FMU's overhead is
//! the ratio minus one (issue 23's target: at most +10 %). The FMU is called through its C entry
//! points, as an importer calls them (from the rlib, not through dlopen).

use criterion::{Criterion, criterion_group, criterion_main};
use rollplant::model::{BarMode, Inputs, State, Vehicle, VehicleParams, rk4_step};
use rollplant_fmu as fmu;
use std::ffi::c_void;
use std::hint::black_box;

const DT: f64 = 1e-3;
const ANGLE: f64 = 0.0665; // rad, paper-fig5's held 3.81 deg

fn ten_steps(c: &mut Criterion) {
    let mut g = c.benchmark_group("ten_ms");
    let v = Vehicle::new(VehicleParams::paper());
    let mut u = Inputs::new(BarMode::Passive, 75.0 / 3.6);
    u.road_wheel_angle = ANGLE;
    let mut x = State::straight(75.0 / 3.6);
    for k in 0..2000 {
        rk4_step(&v, &mut x, &u, DT, k as f64 * DT).unwrap();
    }
    let start = x;
    g.bench_function("model_10_rk4_steps", |b| {
        b.iter(|| {
            let mut x = start;
            let mut out = None;
            for k in 0..10 {
                out = Some(rk4_step(&v, &mut x, &u, DT, k as f64 * DT).unwrap());
            }
            black_box((x, out))
        })
    });

    // SAFETY: the FMI calling sequence on one instance, freed at the end.
    unsafe {
        let token = std::ffi::CString::new(fmu::INSTANTIATION_TOKEN).unwrap();
        let inst = fmu::fmi3InstantiateCoSimulation(
            c"bench".as_ptr(),
            token.as_ptr(),
            std::ptr::null(),
            false,
            false,
            false,
            false,
            std::ptr::null(),
            0,
            std::ptr::null_mut(),
            None,
            std::ptr::null(),
        );
        assert!(!inst.is_null());
        let speed = [75.0 / 3.6];
        fmu::fmi3EnterInitializationMode(inst, false, 0.0, 0.0, false, 0.0);
        fmu::fmi3SetFloat64(inst, &(fmu::VR_INPUT + 3), 1, speed.as_ptr(), 1);
        fmu::fmi3ExitInitializationMode(inst);
        fmu::fmi3SetFloat64(inst, &fmu::VR_INPUT, 1, &ANGLE, 1);
        let mut t = 0.0;
        let step = |inst: *mut c_void, t: f64| {
            let (mut a, mut b, mut c) = (false, false, false);
            let mut last = 0.0;
            let s = fmu::fmi3DoStep(inst, t, 0.01, true, &mut a, &mut b, &mut c, &mut last);
            assert_eq!(s, fmu::OK);
        };
        for _ in 0..200 {
            step(inst, t);
            t += 0.01;
        }
        let mut saved: *mut c_void = std::ptr::null_mut();
        fmu::fmi3GetFMUState(inst, &mut saved);
        // Each iteration from the same state: a set-state (a clone, outside the timing would be
        // better but criterion times the whole closure) is measured on its own below.
        g.bench_function("fmu_do_step_10ms", |b| {
            b.iter_custom(|iters| {
                let mut total = std::time::Duration::ZERO;
                for _ in 0..iters {
                    fmu::fmi3SetFMUState(inst, saved);
                    let started = std::time::Instant::now();
                    step(inst, black_box(2.0));
                    total += started.elapsed();
                }
                total
            })
        });
        fmu::fmi3FreeFMUState(inst, &mut saved);
        fmu::fmi3FreeInstance(inst);
    }
    g.finish();
}

criterion_group!(benches, ten_steps);
criterion_main!(benches);
