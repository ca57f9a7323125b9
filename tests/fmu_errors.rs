//! The FMU refuses what an importer must not do with a logged error, not a crash, and stays
//! usable: a parameter outside its range, an input outside its range, a step before
//! initialization, a set-up parameter changed while stepping, a wrong instantiation token. Called
//! through its C entry points with a logger that keeps every message.

use rollplant::model::quantities::Physical;
use rollplant_fmu as fmu;
use std::ffi::{CStr, c_char, c_void};
use std::sync::Mutex;

static LOG: Mutex<Vec<(i32, String)>> = Mutex::new(Vec::new());

unsafe extern "C" fn logger(
    _env: *mut c_void,
    status: i32,
    _cat: *const c_char,
    msg: *const c_char,
) {
    // SAFETY: the FMU passes a C string.
    let text = unsafe { CStr::from_ptr(msg) }
        .to_string_lossy()
        .into_owned();
    LOG.lock().unwrap().push((status, text));
}

/// The messages logged since the last call.
fn logged() -> Vec<(i32, String)> {
    std::mem::take(&mut *LOG.lock().unwrap())
}

unsafe fn instantiate(token: &str) -> *mut c_void {
    let token = std::ffi::CString::new(token).unwrap();
    // SAFETY: valid C strings; no intermediate variables.
    unsafe {
        fmu::fmi3InstantiateCoSimulation(
            c"errors".as_ptr(),
            token.as_ptr(),
            std::ptr::null(),
            false,
            true,
            false,
            false,
            std::ptr::null(),
            0,
            std::ptr::null_mut(),
            Some(logger),
            std::ptr::null(),
        )
    }
}

unsafe fn step(inst: *mut c_void, t: f64, h: f64) -> i32 {
    let (mut a, mut b, mut c) = (false, false, false);
    let mut last = 0.0;
    // SAFETY: out-pointers to live locals.
    unsafe { fmu::fmi3DoStep(inst, t, h, true, &mut a, &mut b, &mut c, &mut last) }
}

#[test]
fn bad_values_and_calls_out_of_order_are_logged_errors_and_the_instance_goes_on() {
    let params = fmu::params();
    let (k, spring) = params
        .iter()
        .enumerate()
        .find(|(_, p)| p.key == "front.spring_npm")
        .expect("the front spring is a parameter");
    let spring_vr = fmu::VR_PARAM + k as u32;
    // SAFETY: the FMI calling sequence on live instances, freed at the end; every pointer is to
    // a live value of the length passed with it.
    unsafe {
        assert!(instantiate("not the token").is_null());
        let l = logged();
        assert!(
            l.iter()
                .any(|(s, m)| *s == fmu::ERROR && m.contains("token")),
            "{l:?}"
        );

        let inst = instantiate(fmu::INSTANTIATION_TOKEN);
        assert!(!inst.is_null());
        // A step before initialization.
        assert_eq!(step(inst, 0.0, 0.01), fmu::ERROR);
        let l = logged();
        assert!(
            l.iter()
                .any(|(s, m)| *s == fmu::ERROR && m.contains("fmi3DoStep")),
            "{l:?}"
        );

        assert_eq!(
            fmu::fmi3EnterInitializationMode(inst, false, 0.0, 0.0, false, 0.0),
            fmu::OK
        );
        // A parameter below its range, then one in it.
        let low = spring.min - 1.0;
        assert_eq!(
            fmu::fmi3SetFloat64(inst, &spring_vr, 1, &low, 1),
            fmu::ERROR
        );
        let l = logged();
        assert!(
            l.iter()
                .any(|(s, m)| *s == fmu::ERROR && m.contains("front.spring_npm")),
            "the refusal names the parameter: {l:?}"
        );
        let ok = (spring.min + spring.max) / 2.0;
        assert_eq!(fmu::fmi3SetFloat64(inst, &spring_vr, 1, &ok, 1), fmu::OK);
        // An input outside its range (the road-wheel angle beyond 40 deg).
        let angle = 1.0;
        assert_eq!(
            fmu::fmi3SetFloat64(inst, &fmu::VR_INPUT, 1, &angle, 1),
            fmu::ERROR
        );
        assert!(logged().iter().any(|(s, _)| *s == fmu::ERROR));
        let speed = 20.0;
        assert_eq!(
            fmu::fmi3SetFloat64(inst, &(fmu::VR_INPUT + 3), 1, &speed, 1),
            fmu::OK
        );
        assert_eq!(fmu::fmi3ExitInitializationMode(inst), fmu::OK);
        // A parameter changed while stepping.
        assert_eq!(fmu::fmi3SetFloat64(inst, &spring_vr, 1, &ok, 1), fmu::ERROR);
        assert!(logged().iter().any(|(s, _)| *s == fmu::ERROR));
        // Still steps, at the speed it was given.
        let mut t = 0.0;
        for _ in 0..10 {
            assert_eq!(step(inst, t, 0.01), fmu::OK);
            t += 0.01;
        }
        let speed_vr = fmu::VR_OUTPUT
            + Physical::ALL
                .iter()
                .position(|q| *q == Physical::Speed)
                .unwrap() as u32;
        let mut v = 0.0;
        assert_eq!(fmu::fmi3GetFloat64(inst, &speed_vr, 1, &mut v, 1), fmu::OK);
        assert!((v - speed).abs() < 1e-6, "speed {v} m/s");
        fmu::fmi3FreeInstance(inst);
    }
}
