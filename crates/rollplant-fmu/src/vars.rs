//! The FMU's variables and its `modelDescription.xml`, generated from the model crate's tables:
//! the parameters from `param_table` (keys, units, ranges, descriptions; start values from the
//! embedded default vehicle file) and the outputs from `quantities::Physical`.

use rollplant_model::model::limits::{
    BAR_TORQUE_NM, MODEL_STEP_S, ROAD_WHEEL_ANGLE_DEG, SPEED_KMH,
};
use rollplant_model::model::param_table::{self, Parameter};
use rollplant_model::model::quantities::Physical;
use rollplant_model::model::{BarMode, VehicleParams};
use std::fmt::Write;

/// The FMU's model identifier (the shared library's name without `lib` and `.so`).
pub const MODEL_IDENTIFIER: &str = "rollplant";

/// The instantiation token `modelDescription.xml` carries and `fmi3Instantiate*` checks.
pub const INSTANTIATION_TOKEN: &str = concat!("{rollplant-fmu-", env!("CARGO_PKG_VERSION"), "}");

/// Value reference of `time`.
pub const VR_TIME: u32 = 0;
/// Value reference of the first input (the road-wheel angle; the others follow).
pub const VR_INPUT: u32 = 1;
/// Value reference of `bar_mode`.
pub const VR_BAR_MODE: u32 = 10;
/// Value reference of `internal_step`.
pub const VR_INTERNAL_STEP: u32 = 11;
/// Value reference of the first vehicle parameter (in `param_table::all()` order).
pub const VR_PARAM: u32 = 100;
/// Value reference of the first output (in `Physical::ALL` order).
pub const VR_OUTPUT: u32 = 1000;

/// Default internal step (RK4), s.
pub const DEFAULT_INTERNAL_STEP: f64 = 1e-3;

/// One input: name, unit, min, max, start, description.
pub struct InputVar {
    /// Variable name.
    pub name: &'static str,
    /// FMI unit.
    pub unit: &'static str,
    /// Smallest accepted value.
    pub min: f64,
    /// Largest accepted value.
    pub max: f64,
    /// Start value.
    pub start: f64,
    /// What it is.
    pub description: &'static str,
}

/// The inputs, in value-reference order from [`VR_INPUT`].
pub fn inputs() -> [InputVar; 4] {
    let rwa = ROAD_WHEEL_ANGLE_DEG;
    [
        InputVar {
            name: "road_wheel_angle",
            unit: "rad",
            min: rwa.min.to_radians(),
            max: rwa.max.to_radians(),
            start: 0.0,
            description: "Road-wheel angle of both front wheels, positive to the left",
        },
        InputVar {
            name: "bar_torque_cmd_front",
            unit: "N.m",
            min: BAR_TORQUE_NM.min,
            max: BAR_TORQUE_NM.max,
            start: 0.0,
            description: "Active-bar torque command, front axle, positive in the positive roll sense (used with bar_mode = active; limited to active_bar.torque_limit_nm)",
        },
        InputVar {
            name: "bar_torque_cmd_rear",
            unit: "N.m",
            min: BAR_TORQUE_NM.min,
            max: BAR_TORQUE_NM.max,
            start: 0.0,
            description: "Active-bar torque command, rear axle (as the front)",
        },
        InputVar {
            name: "speed_setpoint",
            unit: "m/s",
            min: 0.0,
            max: SPEED_KMH.max / 3.6,
            start: 60.0 / 3.6,
            description: "Speed set-point of the ideal drive; its value when initialization ends is also the initial speed (the car starts in straight-line equilibrium)",
        },
    ]
}

/// The vehicle parameters, in value-reference order from [`VR_PARAM`].
pub fn params() -> Vec<&'static Parameter> {
    param_table::all().collect()
}

/// The FMI unit name of a parameter-table unit ("" for none).
pub fn fmi_unit(unit: &str) -> &str {
    match unit {
        "kg m^2" => "kg.m2",
        "N s/m" => "N.s/m",
        "m/s^2" => "m/s2",
        "N m^2" => "N.m2",
        "N m" => "N.m",
        u => u,
    }
}

/// The base-unit exponents (kg, m, s, rad) and factor of each FMI unit used.
const UNITS: &[(&str, [i32; 4], f64)] = &[
    ("rad", [0, 0, 0, 1], 1.0),
    ("deg", [0, 0, 0, 1], std::f64::consts::PI / 180.0),
    ("rad/s", [0, 0, -1, 1], 1.0),
    ("m", [0, 1, 0, 0], 1.0),
    ("m/s", [0, 1, -1, 0], 1.0),
    ("m/s2", [0, 1, -2, 0], 1.0),
    ("s", [0, 0, 1, 0], 1.0),
    ("kg", [1, 0, 0, 0], 1.0),
    ("kg.m2", [1, 2, 0, 0], 1.0),
    ("N", [1, 1, -2, 0], 1.0),
    ("N.m", [1, 2, -2, 0], 1.0),
    ("N.m2", [1, 3, -2, 0], 1.0),
    ("N/m", [1, 0, -2, 0], 1.0),
    ("N.s/m", [1, 0, -1, 0], 1.0),
];

/// Whether an output is a flag (an FMI Boolean).
pub fn is_flag(q: Physical) -> bool {
    matches!(q, Physical::WheelLiftOff | Physical::RolledOver)
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn num(x: f64) -> String {
    format!("{x:?}")
}

fn unit_attr(unit: &str) -> String {
    if unit.is_empty() {
        String::new()
    } else {
        format!(" unit=\"{}\"", esc(unit))
    }
}

/// The whole `modelDescription.xml`.
pub fn model_description() -> String {
    let defaults = VehicleParams::paper();
    let mut x = String::new();
    let w = &mut x;
    let _ = writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        w,
        r#"<fmiModelDescription fmiVersion="3.0" modelName="rollplant" instantiationToken="{}" description="rollplant's vehicle: 7-DOF ride and 3-DOF double-track model with Pacejka tires and the passive or active stabilizer bar of 'Effect of the Passive Stabilizer Bar on the Vehicle's Stability'; fixed-step RK4 inside, SI units" generationTool="rollplant-fmu {}" version="{}" variableNamingConvention="flat">"#,
        INSTANTIATION_TOKEN,
        env!("CARGO_PKG_VERSION"),
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        w,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUState="true" canSerializeFMUState="false" hasEventMode="false" providesIntermediateUpdate="false" canReturnEarlyAfterIntermediateUpdate="false"/>"#
    );
    let _ = writeln!(w, "  <UnitDefinitions>");
    for (name, [kg, m, s, rad], factor) in UNITS {
        let mut base = String::new();
        for (n, e) in [("kg", kg), ("m", m), ("s", s), ("rad", rad)] {
            if *e != 0 {
                let _ = write!(base, " {n}=\"{e}\"");
            }
        }
        if *factor != 1.0 {
            let _ = write!(base, " factor=\"{}\"", num(*factor));
        }
        let _ = writeln!(
            w,
            "    <Unit name=\"{}\"><BaseUnit{base}/></Unit>",
            esc(name)
        );
    }
    let _ = writeln!(w, "  </UnitDefinitions>");
    let _ = writeln!(w, "  <TypeDefinitions>");
    let _ = writeln!(w, r#"    <EnumerationType name="BarMode">"#);
    for (mode, value) in [
        (BarMode::None, 0),
        (BarMode::Passive, 1),
        (BarMode::Active, 2),
    ] {
        let _ = writeln!(
            w,
            r#"      <Item name="{}" value="{value}" description="{}"/>"#,
            match mode {
                BarMode::None => "none",
                BarMode::Passive => "passive",
                BarMode::Active => "active",
            },
            mode.label()
        );
    }
    let _ = writeln!(w, "    </EnumerationType>");
    let _ = writeln!(w, "  </TypeDefinitions>");
    let _ = writeln!(w, "  <LogCategories>");
    let _ = writeln!(
        w,
        r#"    <Category name="logStatusError" description="Refused calls and values: out of range, out of order, a communication step that is not a whole number of internal steps, a non-finite state"/>"#
    );
    let _ = writeln!(
        w,
        r#"    <Category name="logStatusWarning" description="Warnings"/>"#
    );
    let _ = writeln!(w, "  </LogCategories>");
    let _ = writeln!(
        w,
        r#"  <DefaultExperiment startTime="0" stopTime="8" stepSize="{}"/>"#,
        num(DEFAULT_INTERNAL_STEP)
    );
    let _ = writeln!(w, "  <ModelVariables>");
    let _ = writeln!(
        w,
        r#"    <Float64 name="time" valueReference="{VR_TIME}" causality="independent" variability="continuous" unit="s" description="Simulation time"/>"#
    );
    for (k, i) in inputs().iter().enumerate() {
        let _ = writeln!(
            w,
            r#"    <Float64 name="{}" valueReference="{}" causality="input" variability="continuous"{} min="{}" max="{}" start="{}" description="{}"/>"#,
            i.name,
            VR_INPUT + k as u32,
            unit_attr(i.unit),
            num(i.min),
            num(i.max),
            num(i.start),
            esc(i.description)
        );
    }
    let _ = writeln!(
        w,
        r#"    <Enumeration name="bar_mode" valueReference="{VR_BAR_MODE}" declaredType="BarMode" causality="parameter" variability="fixed" start="1" description="Which stabilizer bar the car has: none, the passive bar of eq. (3), or the passive bar plus the active actuator driven by bar_torque_cmd_*"/>"#
    );
    let _ = writeln!(
        w,
        r#"    <Float64 name="internal_step" valueReference="{VR_INTERNAL_STEP}" causality="parameter" variability="fixed" unit="s" min="{}" max="{}" start="{}" description="The model's RK4 step; every communication step must be a whole multiple of it (else doStep is refused with an error)"/>"#,
        num(MODEL_STEP_S.min),
        num(MODEL_STEP_S.max),
        num(DEFAULT_INTERNAL_STEP)
    );
    for (k, p) in params().iter().enumerate() {
        let _ = writeln!(
            w,
            r#"    <Float64 name="vehicle.{}" valueReference="{}" causality="parameter" variability="fixed"{} min="{}" max="{}" start="{}" description="{} (hil-config/vehicle.toml `{}`)"/>"#,
            esc(p.key),
            VR_PARAM + k as u32,
            unit_attr(fmi_unit(p.unit)),
            num(p.min),
            num(p.max),
            num((p.get)(&defaults)),
            esc(p.description),
            esc(p.key)
        );
    }
    for (k, q) in Physical::ALL.iter().enumerate() {
        let vr = VR_OUTPUT + k as u32;
        if is_flag(*q) {
            let _ = writeln!(
                w,
                r#"    <Boolean name="{}" valueReference="{vr}" causality="output" variability="discrete" description="{}"/>"#,
                q.name(),
                esc(q.description())
            );
        } else {
            let _ = writeln!(
                w,
                r#"    <Float64 name="{}" valueReference="{vr}" causality="output" variability="continuous"{} description="{}"/>"#,
                q.name(),
                unit_attr(q.unit()),
                esc(q.description())
            );
        }
    }
    let _ = writeln!(w, "  </ModelVariables>");
    let _ = writeln!(w, "  <ModelStructure>");
    for k in 0..Physical::COUNT {
        let _ = writeln!(
            w,
            r#"    <Output valueReference="{}"/>"#,
            VR_OUTPUT + k as u32
        );
    }
    for k in 0..Physical::COUNT {
        let _ = writeln!(
            w,
            r#"    <InitialUnknown valueReference="{}"/>"#,
            VR_OUTPUT + k as u32
        );
    }
    let _ = writeln!(w, "  </ModelStructure>");
    let _ = writeln!(w, "</fmiModelDescription>");
    x
}
