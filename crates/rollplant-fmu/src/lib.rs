//! rollplant's vehicle model as an FMI 3.0 co-simulation FMU.
//!
//! The FMI C API is written here by hand against the FMI 3.0 headers (`fmi3FunctionTypes.h`):
//! `fmi-export` 0.3 panics in `fmi3GetFMUState` / `fmi3SetFMUState` (`todo!()`) and has no units
//! on its variables, and `fmi-sys` (its raw bindings) needs libclang at build time for the dozen
//! C types used here (see the README's FMU section). Depends on the model crate only: no bus, no
//! loop, no clock. Every entry point catches panics (a panic is reported as `fmi3Fatal`, never
//! unwinds into the importer); `fmi3DoStep` allocates nothing.
#![deny(missing_docs)]
#![allow(clippy::missing_safety_doc)]

mod vars;

use rollplant_model::model::param_table::Parameter;
use rollplant_model::model::quantities::{Physical, PhysicalValues};
use rollplant_model::model::{
    BarMode, Drive, Inputs, Outputs, State, Vehicle, VehicleParams, rk4_step,
};
use std::ffi::{CStr, CString, c_char, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};

pub use vars::{
    DEFAULT_INTERNAL_STEP, INSTANTIATION_TOKEN, MODEL_IDENTIFIER, VR_BAR_MODE, VR_INPUT,
    VR_INTERNAL_STEP, VR_OUTPUT, VR_PARAM, VR_TIME, fmi_unit, inputs, is_flag, model_description,
    params,
};

/// `fmi3Status`.
pub type Status = i32;
/// `fmi3OK`.
pub const OK: Status = 0;
/// `fmi3Warning`.
pub const WARNING: Status = 1;
/// `fmi3Error`.
pub const ERROR: Status = 3;
/// `fmi3Fatal`.
pub const FATAL: Status = 4;

/// `fmi3LogMessageCallback`.
pub type LogCallback = Option<
    unsafe extern "C" fn(
        env: *mut c_void,
        status: Status,
        category: *const c_char,
        message: *const c_char,
    ),
>;

/// Where an instance is in the FMI 3.0 co-simulation state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Instantiated,
    Initialization,
    Step,
    Terminated,
    /// A step failed (non-finite state): only reset and free (and reads) are allowed.
    Failed,
}

/// What an FMU state holds: everything that evolves or was set.
#[derive(Clone)]
struct Data {
    phase: Phase,
    params: VehicleParams,
    bar_mode: BarMode,
    internal_step: f64,
    /// road-wheel angle (rad), bar torque commands front and rear (N m), speed set-point (m/s).
    input: [f64; 4],
    /// Built when initialization ends (or when an output is read during it).
    vehicle: Option<Vehicle>,
    state: State,
    time: f64,
    /// Internal steps taken since the start (the time of each step is start + k * step).
    steps: u64,
    start_time: f64,
    out: PhysicalValues,
}

impl Data {
    fn new() -> Self {
        Self {
            phase: Phase::Instantiated,
            params: VehicleParams::paper(),
            bar_mode: BarMode::Passive,
            internal_step: DEFAULT_INTERNAL_STEP,
            input: inputs().map(|i| i.start),
            vehicle: None,
            state: State::straight(0.0),
            time: 0.0,
            steps: 0,
            start_time: 0.0,
            out: PhysicalValues([0.0; Physical::COUNT]),
        }
    }

    fn model_inputs(&self) -> Inputs {
        Inputs {
            road_wheel_angle: self.input[0],
            bar_torque_cmd: [self.input[1], self.input[2]],
            bar_mode: self.bar_mode,
            drive: Drive::Hold(self.input[3]),
        }
    }
}

/// One FMU instance.
pub struct Instance {
    name: CString,
    env: *mut c_void,
    log: LogCallback,
    logging_on: bool,
    data: Data,
    params: Vec<&'static Parameter>,
}

impl Instance {
    fn log(&self, status: Status, message: &str) {
        if status < ERROR && !self.logging_on {
            return;
        }
        if let Some(log) = self.log {
            let category = if status >= ERROR {
                c"logStatusError"
            } else {
                c"logStatusWarning"
            };
            let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
            // SAFETY: the importer's callback with its own environment and two C strings that
            // live for the call.
            unsafe { log(self.env, status, category.as_ptr(), text.as_ptr()) };
        }
    }

    fn error(&self, message: &str) -> Status {
        self.log(
            ERROR,
            &format!("{}: {message}", self.name.to_string_lossy()),
        );
        ERROR
    }

    fn in_phase(&self, call: &str, allowed: &[Phase]) -> Result<(), Status> {
        if allowed.contains(&self.data.phase) {
            Ok(())
        } else {
            Err(self.error(&format!(
                "{call} is not allowed in the {:?} state",
                self.data.phase
            )))
        }
    }

    /// Builds the vehicle if parameters changed since, and the outputs of the initial state.
    fn ensure_initial(&mut self) {
        let d = &mut self.data;
        if d.vehicle.is_none() {
            d.vehicle = Some(Vehicle::new(d.params.clone()));
        }
        if d.phase == Phase::Instantiated || d.phase == Phase::Initialization {
            d.state = State::straight(d.input[3]);
            let v = d.vehicle.as_ref().expect("built above");
            let out: Outputs = v.derivative(&d.state, &d.model_inputs()).1;
            d.out = PhysicalValues::of(v, &out);
        }
    }

    fn set_float64(&mut self, vr: u32, x: f64) -> Status {
        let d = &self.data;
        let before_step = matches!(d.phase, Phase::Instantiated | Phase::Initialization);
        let check = |name: &str, min: f64, max: f64, unit: &str| -> Result<(), String> {
            if x.is_finite() && (min..=max).contains(&x) {
                Ok(())
            } else {
                Err(format!(
                    "{name} = {x} {unit} is outside [{min}, {max}] {unit}: refused"
                ))
            }
        };
        let result = match vr {
            _ if (VR_INPUT..VR_INPUT + 4).contains(&vr) => {
                let i = &inputs()[(vr - VR_INPUT) as usize];
                if matches!(d.phase, Phase::Terminated | Phase::Failed) {
                    Err(format!(
                        "{} cannot be set in the {:?} state",
                        i.name, d.phase
                    ))
                } else {
                    check(i.name, i.min, i.max, i.unit).map(|()| {
                        self.data.input[(vr - VR_INPUT) as usize] = x;
                    })
                }
            }
            VR_INTERNAL_STEP if !before_step => Err(format!(
                "internal_step is a fixed parameter: it cannot be set in the {:?} state",
                d.phase
            )),
            VR_INTERNAL_STEP => check(
                "internal_step",
                rollplant_model::model::limits::MODEL_STEP_S.min,
                rollplant_model::model::limits::MODEL_STEP_S.max,
                "s",
            )
            .map(|()| self.data.internal_step = x),
            _ if vr >= VR_PARAM && ((vr - VR_PARAM) as usize) < self.params.len() => {
                let p = self.params[(vr - VR_PARAM) as usize];
                if !before_step {
                    Err(format!(
                        "vehicle.{} is a fixed parameter: it cannot be set in the {:?} state",
                        p.key, d.phase
                    ))
                } else {
                    check(&format!("vehicle.{}", p.key), p.min, p.max, p.unit).map(|()| {
                        (p.set)(&mut self.data.params, x);
                        self.data.vehicle = None;
                    })
                }
            }
            _ => Err(format!(
                "no Float64 variable with value reference {vr} can be set"
            )),
        };
        match result {
            Ok(()) => OK,
            Err(e) => self.error(&e),
        }
    }

    fn get_float64(&mut self, vr: u32) -> Result<f64, Status> {
        let d = &self.data;
        Ok(match vr {
            VR_TIME => d.time,
            _ if (VR_INPUT..VR_INPUT + 4).contains(&vr) => d.input[(vr - VR_INPUT) as usize],
            VR_INTERNAL_STEP => d.internal_step,
            _ if vr >= VR_PARAM && ((vr - VR_PARAM) as usize) < self.params.len() => {
                (self.params[(vr - VR_PARAM) as usize].get)(&d.params)
            }
            _ if vr >= VR_OUTPUT
                && ((vr - VR_OUTPUT) as usize) < Physical::COUNT
                && !is_flag(Physical::ALL[(vr - VR_OUTPUT) as usize]) =>
            {
                if matches!(d.phase, Phase::Instantiated | Phase::Initialization) {
                    self.ensure_initial();
                }
                self.data.out.0[(vr - VR_OUTPUT) as usize]
            }
            _ => return Err(self.error(&format!("no Float64 variable with value reference {vr}"))),
        })
    }

    fn do_step(&mut self, t: f64, h: f64) -> Status {
        if let Err(s) = self.in_phase("fmi3DoStep", &[Phase::Step]) {
            return s;
        }
        let dt = self.data.internal_step;
        let tolerance = 1e-9 * dt;
        if (t - self.data.time).abs() > tolerance {
            return self.error(&format!(
                "fmi3DoStep from t = {t} s, but the FMU is at t = {} s: refused",
                self.data.time
            ));
        }
        let n = (h / dt).round();
        if h.is_nan() || h <= 0.0 || n < 1.0 || (n * dt - h).abs() > tolerance {
            return self.error(&format!(
                "communication step {h} s is not a whole multiple of internal_step = {dt} s: refused"
            ));
        }
        let d = &mut self.data;
        let vehicle = d.vehicle.as_ref().expect("built when initialization ended");
        let inputs = d.model_inputs();
        let mut last = None;
        for _ in 0..n as u64 {
            let time = d.start_time + d.steps as f64 * dt;
            match rk4_step(vehicle, &mut d.state, &inputs, dt, time) {
                Ok(out) => {
                    last = Some(out);
                    d.steps += 1;
                }
                Err(e) => {
                    d.phase = Phase::Failed;
                    d.time = d.start_time + d.steps as f64 * dt;
                    if let Some(out) = last {
                        d.out = PhysicalValues::of(vehicle, &out);
                    }
                    return self.error(&e.to_string());
                }
            }
        }
        if let Some(out) = last {
            d.out = PhysicalValues::of(vehicle, &out);
        }
        // The communication point as the importer counts it (the grid of internal steps).
        d.time = t + h;
        OK
    }
}

/// Runs `f` on the instance behind `instance`, catching panics; `ERROR` for a null instance.
unsafe fn with(instance: *mut c_void, f: impl FnOnce(&mut Instance) -> Status) -> Status {
    if instance.is_null() {
        return ERROR;
    }
    // SAFETY: a non-null instance is one `fmi3InstantiateCoSimulation` returned and the
    // importer has not freed (FMI: calls on one instance are not concurrent).
    let inst = unsafe { &mut *(instance as *mut Instance) };
    catch_unwind(AssertUnwindSafe(|| f(inst))).unwrap_or(FATAL)
}

/// A slice from a C array, empty for a null pointer or zero length.
unsafe fn slice<'a, T>(p: *const T, n: usize) -> &'a [T] {
    if p.is_null() || n == 0 {
        &[]
    } else {
        // SAFETY: the importer passes `n` elements at `p` (the FMI calling convention).
        unsafe { std::slice::from_raw_parts(p, n) }
    }
}

/// A mutable slice from a C array, empty for a null pointer or zero length.
unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> &'a mut [T] {
    if p.is_null() || n == 0 {
        &mut []
    } else {
        // SAFETY: as `slice`, writable.
        unsafe { std::slice::from_raw_parts_mut(p, n) }
    }
}

/// `fmi3GetVersion`.
#[unsafe(no_mangle)]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

/// An FMI entry point on an instance: `#[unsafe(no_mangle)] pub unsafe extern "C" fn $name(instance:
/// *mut c_void, ...) -> Status` whose body runs on the instance (`ERROR` for a null one, `FATAL`
/// for a panic, see [`with`]); with `in Phase | ...`, a call in any other phase is refused with a
/// logged error first. The body is a closure outside any `unsafe` block: what it does with the
/// importer's pointers it says in its own.
macro_rules! entry {
    ($(#[$doc:meta])* fn $name:ident($i:ident $(, $arg:ident: $ty:ty)* $(,)?) $(in $($phase:ident)|+)? $body:block) => {
        $(#[$doc])*
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $name(instance: *mut c_void $(, $arg: $ty)*) -> Status {
            let body = |$i: &mut Instance| -> Status {
                $(
                    if let Err(s) = $i.in_phase(stringify!($name), &[$(Phase::$phase),+]) {
                        return s;
                    }
                )?
                $body
            };
            // SAFETY: `instance` is the importer's, as `with` requires.
            unsafe { with(instance, body) }
        }
    };
}

/// The getters' loop: each value reference's value, by `get`, into `values` in order (the first
/// error returns it); a reference without room in `values` (`n_values` short of `nvr`) is refused
/// as "no {kind} variable with value reference {vr}".
///
/// # Safety
/// `vrs` and `values` are the importer's arrays of `nvr` and `n_values` elements (or null).
unsafe fn get_each<T>(
    i: &mut Instance,
    kind: &str,
    (vrs, nvr): (*const u32, usize),
    (values, n_values): (*mut T, usize),
    mut get: impl FnMut(&mut Instance, u32) -> Result<T, Status>,
) -> Status {
    // SAFETY: as this function's contract.
    let (vrs, out) = unsafe { (slice(vrs, nvr), slice_mut(values, n_values.min(nvr))) };
    for (k, &vr) in vrs.iter().enumerate() {
        if k >= out.len() {
            return i.error(&format!("no {kind} variable with value reference {vr}"));
        }
        match get(i, vr) {
            Ok(x) => out[k] = x,
            Err(s) => return s,
        }
    }
    OK
}

/// The setters' loop: `set` of each value reference and its value, in order (the first status
/// that is not `OK` returns it); a reference without a value (`n_values` short of `nvr`) is
/// refused as "no {kind} variable with value reference {vr}".
///
/// # Safety
/// As [`get_each`].
unsafe fn set_each<T: Copy>(
    i: &mut Instance,
    kind: &str,
    (vrs, nvr): (*const u32, usize),
    (values, n_values): (*const T, usize),
    mut set: impl FnMut(&mut Instance, u32, T) -> Status,
) -> Status {
    // SAFETY: as this function's contract.
    let (vrs, v) = unsafe { (slice(vrs, nvr), slice(values, n_values.min(nvr))) };
    for (k, &vr) in vrs.iter().enumerate() {
        if k >= v.len() {
            return i.error(&format!("no {kind} variable with value reference {vr}"));
        }
        let s = set(i, vr, v[k]);
        if s != OK {
            return s;
        }
    }
    OK
}

entry! {
    /// `fmi3SetDebugLogging`: all categories on or off (the two categories are not told apart).
    fn fmi3SetDebugLogging(
        i,
        logging_on: bool,
        _n_categories: usize,
        _categories: *const *const c_char,
    ) {
        i.logging_on = logging_on;
        OK
    }
}

/// `fmi3InstantiateModelExchange`: not offered (co-simulation only); returns null.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    _name: *const c_char,
    _token: *const c_char,
    _resources: *const c_char,
    _visible: bool,
    _logging_on: bool,
    env: *mut c_void,
    log: LogCallback,
) -> *mut c_void {
    if let Some(log) = log {
        // SAFETY: the importer's callback.
        unsafe {
            log(
                env,
                ERROR,
                c"logStatusError".as_ptr(),
                c"rollplant: the FMU offers co-simulation only".as_ptr(),
            )
        };
    }
    std::ptr::null_mut()
}

/// `fmi3InstantiateScheduledExecution`: not offered; returns null.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    _name: *const c_char,
    _token: *const c_char,
    _resources: *const c_char,
    _visible: bool,
    _logging_on: bool,
    _env: *mut c_void,
    _log: LogCallback,
    _clock_update: *const c_void,
    _lock: *const c_void,
    _unlock: *const c_void,
) -> *mut c_void {
    std::ptr::null_mut()
}

/// `fmi3InstantiateCoSimulation`. Event mode, early return and intermediate variables are not
/// offered: asking for them is refused (null, with the reason logged).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    name: *const c_char,
    token: *const c_char,
    _resources: *const c_char,
    _visible: bool,
    logging_on: bool,
    event_mode_used: bool,
    _early_return_allowed: bool,
    _required_intermediate: *const u32,
    n_required_intermediate: usize,
    env: *mut c_void,
    log: LogCallback,
    _intermediate_update: *const c_void,
) -> *mut c_void {
    catch_unwind(|| {
        let name = if name.is_null() {
            c"rollplant".to_owned()
        } else {
            // SAFETY: the importer's C string.
            unsafe { CStr::from_ptr(name) }.to_owned()
        };
        let inst = Instance {
            name,
            env,
            log,
            logging_on,
            data: Data::new(),
            params: params(),
        };
        // SAFETY: as `name`.
        let token_ok = !token.is_null()
            && unsafe { CStr::from_ptr(token) }.to_bytes() == INSTANTIATION_TOKEN.as_bytes();
        if !token_ok {
            inst.error(&format!(
                "instantiation token does not match this binary's {INSTANTIATION_TOKEN}"
            ));
            return std::ptr::null_mut();
        }
        if event_mode_used || n_required_intermediate > 0 {
            inst.error("event mode and intermediate variables are not offered");
            return std::ptr::null_mut();
        }
        Box::into_raw(Box::new(inst)) as *mut c_void
    })
    .unwrap_or(std::ptr::null_mut())
}

/// `fmi3FreeInstance`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3FreeInstance(instance: *mut c_void) {
    if !instance.is_null() {
        // SAFETY: an instance from `fmi3InstantiateCoSimulation`, freed once.
        drop(unsafe { Box::from_raw(instance as *mut Instance) });
    }
}

entry! {
    /// `fmi3EnterInitializationMode`: the start time is taken; tolerance and stop time are ignored.
    fn fmi3EnterInitializationMode(
        i,
        _tolerance_defined: bool,
        _tolerance: f64,
        start_time: f64,
        _stop_time_defined: bool,
        _stop_time: f64,
    ) in Instantiated {
        if !start_time.is_finite() {
            return i.error(&format!("start time {start_time} is not finite"));
        }
        i.data.phase = Phase::Initialization;
        i.data.start_time = start_time;
        i.data.time = start_time;
        OK
    }
}

entry! {
    /// `fmi3ExitInitializationMode`: builds the vehicle and starts it in straight-line equilibrium
    /// at the speed set-point.
    fn fmi3ExitInitializationMode(i) in Initialization {
        i.ensure_initial();
        i.data.steps = 0;
        i.data.phase = Phase::Step;
        OK
    }
}

entry! {
    /// `fmi3EnterEventMode`: no event mode.
    fn fmi3EnterEventMode(i) {
        i.error("fmi3EnterEventMode: the FMU has no event mode")
    }
}

entry! {
    /// `fmi3Terminate`.
    fn fmi3Terminate(i) in Step {
        i.data.phase = Phase::Terminated;
        OK
    }
}

entry! {
    /// `fmi3Reset`: back to the state right after instantiation (defaults for every variable).
    fn fmi3Reset(i) {
        i.data = Data::new();
        OK
    }
}

entry! {
    /// `fmi3GetFloat64`.
    fn fmi3GetFloat64(i, vrs: *const u32, nvr: usize, values: *mut f64, n_values: usize) {
        if nvr != n_values {
            return i.error("fmi3GetFloat64: nValues differs from nValueReferences");
        }
        // SAFETY: the importer's arrays of `nvr` and `n_values` elements.
        unsafe { get_each(i, "Float64", (vrs, nvr), (values, n_values), Instance::get_float64) }
    }
}

entry! {
    /// `fmi3SetFloat64`: a value out of its range (or not finite) is refused with a logged error.
    fn fmi3SetFloat64(i, vrs: *const u32, nvr: usize, values: *const f64, n_values: usize) {
        if nvr != n_values {
            return i.error("fmi3SetFloat64: nValues differs from nValueReferences");
        }
        // SAFETY: the importer's arrays of `nvr` and `n_values` elements.
        unsafe { set_each(i, "Float64", (vrs, nvr), (values, n_values), Instance::set_float64) }
    }
}

entry! {
    /// `fmi3GetInt64`: the bar mode (an enumeration: 0 none, 1 passive, 2 active).
    fn fmi3GetInt64(i, vrs: *const u32, nvr: usize, values: *mut i64, n_values: usize) {
        let get = |i: &mut Instance, vr: u32| {
            if vr != VR_BAR_MODE {
                return Err(i.error(&format!("no Int64 variable with value reference {vr}")));
            }
            Ok(match i.data.bar_mode {
                BarMode::None => 0,
                BarMode::Passive => 1,
                BarMode::Active => 2,
            })
        };
        // SAFETY: the importer's arrays of `nvr` and `n_values` elements.
        unsafe { get_each(i, "Int64", (vrs, nvr), (values, n_values), get) }
    }
}

entry! {
    /// `fmi3SetInt64`: the bar mode, before initialization ends.
    fn fmi3SetInt64(i, vrs: *const u32, nvr: usize, values: *const i64, n_values: usize) {
        let set = |i: &mut Instance, vr: u32, x: i64| {
            if vr != VR_BAR_MODE {
                return i.error(&format!("no Int64 variable with value reference {vr}"));
            }
            if !matches!(i.data.phase, Phase::Instantiated | Phase::Initialization) {
                return i.error(&format!(
                    "bar_mode is a fixed parameter: it cannot be set in the {:?} state",
                    i.data.phase
                ));
            }
            i.data.bar_mode = match x {
                0 => BarMode::None,
                1 => BarMode::Passive,
                2 => BarMode::Active,
                x => {
                    return i.error(&format!(
                        "bar_mode = {x} is not one of 0 (none), 1 (passive), 2 (active): refused"
                    ));
                }
            };
            OK
        };
        // SAFETY: the importer's arrays of `nvr` and `n_values` elements.
        unsafe { set_each(i, "Int64", (vrs, nvr), (values, n_values), set) }
    }
}

entry! {
    /// `fmi3GetBoolean`: the lift-off and rollover flags.
    fn fmi3GetBoolean(i, vrs: *const u32, nvr: usize, values: *mut bool, n_values: usize) {
        let get = |i: &mut Instance, vr: u32| {
            let idx = vr.wrapping_sub(VR_OUTPUT) as usize;
            if idx >= Physical::COUNT || !is_flag(Physical::ALL[idx]) {
                return Err(i.error(&format!("no Boolean variable with value reference {vr}")));
            }
            if matches!(i.data.phase, Phase::Instantiated | Phase::Initialization) {
                i.ensure_initial();
            }
            Ok(i.data.out.0[idx] != 0.0)
        };
        // SAFETY: the importer's arrays of `nvr` and `n_values` elements.
        unsafe { get_each(i, "Boolean", (vrs, nvr), (values, n_values), get) }
    }
}

entry! {
    /// `fmi3GetFMUState`: a copy of everything the instance holds (reused when `*state` is one).
    fn fmi3GetFMUState(i, state: *mut *mut c_void) {
        if state.is_null() {
            return i.error("fmi3GetFMUState: null FMUState pointer");
        }
        // SAFETY: `state` is the importer's (non-null) pointer to a state slot, which holds null
        // or a state `fmi3GetFMUState` made.
        unsafe {
            if (*state).is_null() {
                *state = Box::into_raw(Box::new(i.data.clone())) as *mut c_void;
            } else {
                *(*state as *mut Data) = i.data.clone();
            }
        }
        OK
    }
}

entry! {
    /// `fmi3SetFMUState`: the instance becomes what it was when the state was taken.
    fn fmi3SetFMUState(i, state: *mut c_void) {
        if state.is_null() {
            return i.error("fmi3SetFMUState: null FMUState");
        }
        // SAFETY: a non-null state is one `fmi3GetFMUState` made and the importer has not freed.
        i.data = unsafe { (*(state as *const Data)).clone() };
        OK
    }
}

entry! {
    /// `fmi3FreeFMUState`.
    fn fmi3FreeFMUState(_i, state: *mut *mut c_void) {
        // SAFETY: as `fmi3GetFMUState`'s slot; the state is freed once (the slot is nulled).
        unsafe {
            if !state.is_null() && !(*state).is_null() {
                drop(Box::from_raw(*state as *mut Data));
                *state = std::ptr::null_mut();
            }
        }
        OK
    }
}

entry! {
    /// `fmi3EnterStepMode`: the FMU is in step mode after initialization already (no event mode).
    fn fmi3EnterStepMode(i) {
        i.error("fmi3EnterStepMode: the FMU has no event mode")
    }
}

entry! {
    /// `fmi3DoStep`: `communicationStepSize / internal_step` RK4 steps with the inputs held; a step
    /// that is not a whole multiple, or a call out of order, is refused with a logged error.
    fn fmi3DoStep(
        i,
        current_communication_point: f64,
        communication_step_size: f64,
        _no_set_fmu_state_prior: bool,
        event_handling_needed: *mut bool,
        terminate_simulation: *mut bool,
        early_return: *mut bool,
        last_successful_time: *mut f64,
    ) {
        let s = i.do_step(current_communication_point, communication_step_size);
        // SAFETY: each out-pointer is the importer's, null or writable.
        unsafe {
            for p in [event_handling_needed, terminate_simulation, early_return] {
                if !p.is_null() {
                    *p = false;
                }
            }
            if !last_successful_time.is_null() {
                *last_successful_time = i.data.time;
            }
        }
        s
    }
}

/// Entry points of the FMI 3.0 API this FMU does not offer (other types, serialization,
/// derivatives, clocks, model exchange): each logs and returns `fmi3Error`.
macro_rules! not_offered {
    ($($name:ident($($arg:ident: $ty:ty),*);)*) => {$(
        entry! {
            #[doc = concat!("`", stringify!($name), "`: not offered by this FMU (logged error).")]
            fn $name(i $(, $arg: $ty)*) {
                $(let _ = $arg;)*
                i.error(concat!(stringify!($name), " is not offered by this FMU"))
            }
        }
    )*};
}

/// Getters and setters of variable types the FMU has none of: fine for zero variables.
macro_rules! no_variables_of_type {
    ($($name:ident($ty:ty);)*) => {$(
        entry! {
            #[doc = concat!("`", stringify!($name), "`: the FMU has no variable of this type.")]
            fn $name(i, _vrs: *const u32, nvr: usize, _values: $ty, _n_values: usize) {
                if nvr == 0 {
                    OK
                } else {
                    i.error(concat!(stringify!($name), ": the FMU has no variable of this type"))
                }
            }
        }
    )*};
}

no_variables_of_type! {
    fmi3GetFloat32(*mut f32); fmi3SetFloat32(*const f32);
    fmi3GetInt8(*mut i8); fmi3SetInt8(*const i8);
    fmi3GetUInt8(*mut u8); fmi3SetUInt8(*const u8);
    fmi3GetInt16(*mut i16); fmi3SetInt16(*const i16);
    fmi3GetUInt16(*mut u16); fmi3SetUInt16(*const u16);
    fmi3GetInt32(*mut i32); fmi3SetInt32(*const i32);
    fmi3GetUInt32(*mut u32); fmi3SetUInt32(*const u32);
    fmi3GetUInt64(*mut u64); fmi3SetUInt64(*const u64);
    fmi3SetBoolean(*const bool);
    fmi3GetString(*mut *const c_char); fmi3SetString(*const *const c_char);
}

not_offered! {
    fmi3GetBinary(vrs: *const u32, nvr: usize, sizes: *mut usize, values: *mut *const u8, n: usize);
    fmi3SetBinary(vrs: *const u32, nvr: usize, sizes: *const usize, values: *const *const u8, n: usize);
    fmi3GetClock(vrs: *const u32, nvr: usize, values: *mut bool);
    fmi3SetClock(vrs: *const u32, nvr: usize, values: *const bool);
    fmi3GetNumberOfVariableDependencies(vr: u32, n: *mut usize);
    fmi3GetVariableDependencies(dependent: u32, a: *mut usize, b: *mut u32, c: *mut usize, d: *mut i32, n: usize);
    fmi3SerializedFMUStateSize(state: *mut c_void, size: *mut usize);
    fmi3SerializeFMUState(state: *mut c_void, bytes: *mut u8, size: usize);
    fmi3DeserializeFMUState(bytes: *const u8, size: usize, state: *mut *mut c_void);
    fmi3GetDirectionalDerivative(u: *const u32, nu: usize, k: *const u32, nk: usize, seed: *const f64, ns: usize, s: *mut f64, nsens: usize);
    fmi3GetAdjointDerivative(u: *const u32, nu: usize, k: *const u32, nk: usize, seed: *const f64, ns: usize, s: *mut f64, nsens: usize);
    fmi3EnterConfigurationMode();
    fmi3ExitConfigurationMode();
    fmi3GetIntervalDecimal(vrs: *const u32, nvr: usize, iv: *mut f64, q: *mut i32);
    fmi3GetIntervalFraction(vrs: *const u32, nvr: usize, c: *mut u64, r: *mut u64, q: *mut i32);
    fmi3GetShiftDecimal(vrs: *const u32, nvr: usize, s: *mut f64);
    fmi3GetShiftFraction(vrs: *const u32, nvr: usize, c: *mut u64, r: *mut u64);
    fmi3SetIntervalDecimal(vrs: *const u32, nvr: usize, iv: *const f64);
    fmi3SetIntervalFraction(vrs: *const u32, nvr: usize, c: *const u64, r: *const u64);
    fmi3SetShiftDecimal(vrs: *const u32, nvr: usize, s: *const f64);
    fmi3SetShiftFraction(vrs: *const u32, nvr: usize, c: *const u64, r: *const u64);
    fmi3EvaluateDiscreteStates();
    fmi3UpdateDiscreteStates(a: *mut bool, b: *mut bool, c: *mut bool, d: *mut bool, e: *mut bool, t: *mut f64);
    fmi3EnterContinuousTimeMode();
    fmi3CompletedIntegratorStep(no_set: bool, a: *mut bool, b: *mut bool);
    fmi3SetTime(t: f64);
    fmi3SetContinuousStates(x: *const f64, n: usize);
    fmi3GetContinuousStateDerivatives(x: *mut f64, n: usize);
    fmi3GetEventIndicators(x: *mut f64, n: usize);
    fmi3GetContinuousStates(x: *mut f64, n: usize);
    fmi3GetNominalsOfContinuousStates(x: *mut f64, n: usize);
    fmi3GetNumberOfEventIndicators(n: *mut usize);
    fmi3GetNumberOfContinuousStates(n: *mut usize);
    fmi3GetOutputDerivatives(vrs: *const u32, nvr: usize, orders: *const i32, values: *mut f64, n: usize);
    fmi3ActivateModelPartition(clock: u32, t: f64);
}
