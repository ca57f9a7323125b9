//! Vehicle parameters: the paper's Table 1, sourced fill-ins and calibrated values.
//!
//! The single source of the numbers is `hil-config/vehicle.toml` (embedded as the default, see
//! [`VehicleParams::paper`]); each value's source is written beside it there. Field names carry
//! their unit, as the TOML keys do. Loading and range checks live in the main crate's `rollplant::config`.

use serde::Deserialize;

/// Every parameter of the vehicle model.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    /// Sprung body.
    pub body: BodyParams,
    /// Front axle (i = 1).
    pub front: AxleParams,
    /// Rear axle (i = 2).
    pub rear: AxleParams,
    /// The passive stabilizer bar, eq. (3); the same bar on both axles, as in the paper.
    pub stabilizer_bar: BarParams,
    /// The active bar actuator (one per axle).
    pub active_bar: ActiveBarParams,
    /// Magic Formula tire coefficients (all four tires).
    pub tire: TireParams,
    /// The ideal drive that holds the speed.
    pub speed_hold: SpeedHoldParams,
    /// The seats ride comfort is judged at (ISO 2631-1 Wk at the seat), in the file's order;
    /// none in a file without `[[seats]]`. The model's motion does not depend on them.
    #[serde(default)]
    pub seats: Vec<Seat>,
}

/// A seat: where on the body its occupant sits (the body's vertical acceleration there is
/// heave + y roll + x pitch accelerations).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Seat {
    /// What the reports call it ("driver").
    pub name: String,
    /// Distance ahead of the CG, m (behind it negative).
    pub x_m: f64,
    /// Distance left of the CG, m (right negative).
    pub y_m: f64,
}

/// The sprung body.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyParams {
    /// Sprung mass m, kg.
    pub sprung_mass_kg: f64,
    /// Roll moment of inertia Ix about the body x axis through the CG, kg m^2.
    pub roll_inertia_kgm2: f64,
    /// Pitch moment of inertia Iy, kg m^2.
    pub pitch_inertia_kgm2: f64,
    /// Yaw moment of inertia Iz, kg m^2.
    pub yaw_inertia_kgm2: f64,
    /// Distance from the CG to the front axle l1, m.
    pub cg_to_front_axle_m: f64,
    /// Distance from the CG to the rear axle l2, m.
    pub cg_to_rear_axle_m: f64,
    /// Height of the CG above the roll axis h_phi, m.
    pub cg_to_roll_axis_m: f64,
    /// Height of the CG above the pitch axis h_theta, m.
    pub cg_to_pitch_axis_m: f64,
    /// Gravitational acceleration g, m/s^2.
    pub gravity_mps2: f64,
    /// Roll angle past which the car has rolled over, rad (the file's `rollover_roll_deg`, in
    /// degrees; default 30): the plant faults and freezes, `simulate` stops.
    #[serde(
        rename = "rollover_roll_deg",
        default = "default_rollover_roll",
        deserialize_with = "degrees"
    )]
    pub rollover_roll_rad: f64,
}

/// 30 deg [ENG]: past any roll a passenger car reaches on its suspension. The paper car peaks at
/// 19 deg in a fishhook at 130 km/h with a two-wheel lift it recovers from (so a two-wheel lift
/// alone is not a rollover); past 30 deg the body is tipping over its outer wheels.
fn default_rollover_roll() -> f64 {
    30f64.to_radians()
}

fn degrees<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    f64::deserialize(d).map(f64::to_radians)
}

/// One axle's suspension and tires (per wheel values).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxleParams {
    /// Half of the track width t_w, the lateral moment arm of each wheel, m.
    pub half_track_m: f64,
    /// Unsprung mass per wheel m_ij, kg.
    pub unsprung_mass_kg: f64,
    /// Suspension spring rate per wheel K, N/m.
    pub spring_npm: f64,
    /// Suspension damping per wheel C, N s/m.
    pub damper_nspm: f64,
    /// Tire vertical stiffness KT, N/m.
    pub tire_vertical_npm: f64,
}

/// Which wheel travel drives eq. (3); the paper does not say.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BarTravel {
    /// The bar twists with the difference of the two wheels' travel, z_i1 - z_i2 (restoring).
    LeftRightDifference,
    /// Each wheel's own travel z_ij gives that wheel's bar force (the other literal reading;
    /// it feeds roll instead of resisting it).
    PerWheel,
    /// A physical bar: it twists with the difference of the two suspension deflections at its
    /// links (wheel relative to body, so body roll twists it too), and its reaction acts on the
    /// body as a roll moment between body and axle, the way the active bar's does. Unlike the
    /// two readings above it keeps the moment balance: the load-transfer couple equals the
    /// body's roll moment.
    SuspensionRelative,
}

/// The passive stabilizer bar of eq. (3) and Figure 3.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BarParams {
    /// Bar dimension a, m.
    pub a_m: f64,
    /// Bar dimension b, m.
    pub b_m: f64,
    /// Bar dimension c (lever arm), m.
    pub c_m: f64,
    /// Bar dimension d, m.
    pub d_m: f64,
    /// Torsional stiffness GJp, N m^2.
    pub torsional_stiffness_nm2: f64,
    /// Bending stiffness EJx, N m^2.
    pub bending_stiffness_nm2: f64,
    /// Which travel drives the bar.
    pub travel: BarTravel,
    /// Bar-end travel per unit wheel travel (dimensionless, 0-1]: the wheel sees
    /// `motion_ratio^2` times the bar-end stiffness.
    pub motion_ratio: f64,
}

/// The active stabilizer bar actuator, a roll moment between body and axle.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActiveBarParams {
    /// Largest torque the actuator delivers per axle, N m.
    pub torque_limit_nm: f64,
    /// First-order lag from command to delivered torque, s.
    pub time_constant_s: f64,
}

/// The ideal drive of [`crate::model::Drive::Hold`].
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedHoldParams {
    /// Time constant of the approach to a new set-point, s.
    pub time_constant_s: f64,
    /// Largest acceleration or deceleration of that approach, m/s^2.
    pub max_accel_mps2: f64,
}

/// Magic Formula coefficients in the units of Bakker, Nyborg and Pacejka (1987): vertical load in
/// kN, slip angle in degrees, longitudinal slip in percent; forces in N and moments in N m.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TireParams {
    /// Lateral shape factor C.
    pub lateral_c: f64,
    /// Lateral a1..a13 (a9..a13 are camber terms, unused at zero camber).
    pub lateral_a: [f64; 13],
    /// Aligning moment shape factor C.
    pub aligning_c: f64,
    /// Aligning moment c1..c8.
    pub aligning_c_coeffs: [f64; 8],
    /// Longitudinal shape factor C.
    pub longitudinal_c: f64,
    /// Longitudinal b1..b8.
    pub longitudinal_b: [f64; 8],
}

/// The parameter file shipped with rollplant (`hil-config/vehicle.toml`): the paper's model.
pub const PAPER_VEHICLE_TOML: &str = include_str!("../../../../hil-config/vehicle.toml");

/// The same car with sourced springs and a physical passive bar
/// (`hil-config/vehicle-physical.toml`).
pub const PHYSICAL_VEHICLE_TOML: &str =
    include_str!("../../../../hil-config/vehicle-physical.toml");

impl VehicleParams {
    /// The paper's car as calibrated in `hil-config/vehicle.toml`.
    pub fn paper() -> Self {
        toml::from_str(PAPER_VEHICLE_TOML).expect("the embedded hil-config/vehicle.toml parses")
    }

    /// The car of `hil-config/vehicle-physical.toml`: sourced springs and a physical passive bar
    /// ([`BarTravel::SuspensionRelative`]).
    pub fn physical() -> Self {
        toml::from_str(PHYSICAL_VEHICLE_TOML)
            .expect("the embedded hil-config/vehicle-physical.toml parses")
    }

    /// The axle with index 0 (front) or 1 (rear).
    pub fn axle(&self, i: usize) -> &AxleParams {
        if i == 0 { &self.front } else { &self.rear }
    }

    /// Sprung mass plus the four unsprung masses, kg: the mass in the planar equations (4).
    pub fn total_mass(&self) -> f64 {
        self.body.sprung_mass_kg + 2.0 * (self.front.unsprung_mass_kg + self.rear.unsprung_mass_kg)
    }

    /// Wheelbase l1 + l2, m.
    pub fn wheelbase(&self) -> f64 {
        self.body.cg_to_front_axle_m + self.body.cg_to_rear_axle_m
    }

    /// Static vertical load of one wheel on axle `i`, N: its share of the sprung weight by the
    /// lever rule, plus its own unsprung weight.
    pub fn static_wheel_load(&self, i: usize) -> f64 {
        let b = &self.body;
        let share = if i == 0 {
            b.cg_to_rear_axle_m
        } else {
            b.cg_to_front_axle_m
        } / self.wheelbase();
        (0.5 * b.sprung_mass_kg * share + self.axle(i).unsprung_mass_kg) * b.gravity_mps2
    }
}
