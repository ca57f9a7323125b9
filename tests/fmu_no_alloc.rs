//! The FMU's step allocates nothing: after instantiation and initialization, `fmi3DoStep` (ten
//! internal steps each), `fmi3SetFloat64` of the inputs and `fmi3GetFloat64` of every output
//! are counted by a global allocator that tallies this thread's allocations, over 10 s of the
//! Figure 5 turn. The FMU is called through its C entry points, as an importer calls them (from
//! the rlib, not through dlopen).

mod common;
use common::alloc_count;

use rollplant::model::quantities::Physical;
use rollplant_fmu as fmu;
use std::ffi::c_void;

#[global_allocator]
static ALLOC: alloc_count::Counting = alloc_count::Counting;

#[test]
fn do_step_set_and_get_do_not_allocate() {
    // The number-valued outputs (the flags are read with fmi3GetBoolean).
    let vrs: Vec<u32> = Physical::ALL
        .iter()
        .enumerate()
        .filter(|(_, q)| !fmu::is_flag(**q))
        .map(|(k, _)| fmu::VR_OUTPUT + k as u32)
        .collect();
    let mut values = vec![0.0; vrs.len()];
    // SAFETY: the FMI calling sequence on one instance, freed at the end; every pointer is to a
    // live buffer of the length passed with it.
    unsafe {
        let token = std::ffi::CString::new(fmu::INSTANTIATION_TOKEN).unwrap();
        let mut inst = std::ptr::null_mut();
        let made = alloc_count::allocations_in(|| {
            inst = fmu::fmi3InstantiateCoSimulation(
                c"no-alloc".as_ptr(),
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
        });
        assert!(!inst.is_null());
        // The counter sees the FMU's allocations: instantiation makes the instance.
        assert!(made > 0, "the count missed the instance's allocation");
        let speed = 75.0 / 3.6;
        assert_eq!(
            fmu::fmi3EnterInitializationMode(inst, false, 0.0, 0.0, false, 0.0),
            fmu::OK
        );
        assert_eq!(
            fmu::fmi3SetFloat64(inst, &(fmu::VR_INPUT + 3), 1, &speed, 1),
            fmu::OK
        );
        assert_eq!(fmu::fmi3ExitInitializationMode(inst), fmu::OK);
        let step = |inst: *mut c_void, t: f64| {
            let (mut a, mut b, mut c) = (false, false, false);
            let mut last = 0.0;
            fmu::fmi3DoStep(inst, t, 0.01, true, &mut a, &mut b, &mut c, &mut last)
        };
        let mut t = 0.0f64;
        let during = alloc_count::allocations_in(|| {
            for k in 0..1000 {
                // The paper's ramp: 0 to 3.81 deg from 0.5 s to 1.08 s, then held.
                let angle = (3.81f64 * ((t - 0.5) / 0.58).clamp(0.0, 1.0)).to_radians();
                assert_eq!(
                    fmu::fmi3SetFloat64(inst, &fmu::VR_INPUT, 1, &angle, 1),
                    fmu::OK
                );
                assert_eq!(step(inst, t), fmu::OK, "step {k}");
                let s = fmu::fmi3GetFloat64(
                    inst,
                    vrs.as_ptr(),
                    vrs.len(),
                    values.as_mut_ptr(),
                    values.len(),
                );
                assert_eq!(s, fmu::OK);
                t += 0.01;
            }
        });
        assert!(values.iter().all(|v| v.is_finite()), "{values:?}");
        fmu::fmi3FreeInstance(inst);
        assert_eq!(
            during, 0,
            "allocations in 1000 doSteps of 10 ms with their sets and gets"
        );
    }
}
