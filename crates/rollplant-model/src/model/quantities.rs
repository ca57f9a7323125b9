//! The plant's physical outputs, in SI, as one catalogue: what the bus room publishes (converted
//! to its edge units) and what the FMU (`crates/rollplant-fmu`) declares as its outputs, from the
//! same names, units, descriptions and computation.

use super::io::Outputs;
use super::vehicle::Vehicle;

macro_rules! physical {
    ($($(#[$doc:meta])* $var:ident = $name:literal, $unit:literal, $desc:literal;)*) => {
        /// A physical plant output quantity, in SI units (rad, rad/s, m, m/s, m/s^2, N, N m).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum Physical { $($(#[$doc])* $var,)* }

        impl Physical {
            /// Every quantity, in catalogue order (the order of [`PhysicalValues`]).
            pub const ALL: &'static [Self] = &[$(Self::$var,)*];
            /// How many there are.
            pub const COUNT: usize = Self::ALL.len();

            /// The quantity's name (the FMU's variable name), snake case, without a unit.
            pub fn name(self) -> &'static str {
                match self { $(Self::$var => $name,)* }
            }

            /// Its SI unit as FMI and a DBC write it ("rad", "rad/s", "N", "m/s2", "N.m"; empty
            /// for ratios and flags).
            pub fn unit(self) -> &'static str {
                match self { $(Self::$var => $unit,)* }
            }

            /// One line on what it is, with its sign convention.
            pub fn description(self) -> &'static str {
                match self { $(Self::$var => $desc,)* }
            }

            /// Index into [`PhysicalValues`].
            pub fn index(self) -> usize {
                self as usize
            }
        }
    };
}

physical! {
    /// Body roll angle.
    Roll = "roll", "rad", "Body roll angle, positive with the left side up (ISO 8855)";
    /// Roll rate.
    RollRate = "roll_rate", "rad/s", "Body roll rate";
    /// Lateral acceleration.
    LateralAccel = "lateral_accel", "m/s2", "Lateral acceleration of the CG in the road plane, dv_y/dt + r v_x, positive to the left";
    /// Longitudinal acceleration.
    LongitudinalAccel = "longitudinal_accel", "m/s2", "Longitudinal acceleration of the CG, dv_x/dt - r v_y";
    /// Yaw rate.
    YawRate = "yaw_rate", "rad/s", "Yaw rate, positive to the left";
    /// Yaw angle.
    Yaw = "yaw", "rad", "Yaw angle from the start heading";
    /// Sideslip angle.
    Sideslip = "sideslip", "rad", "Sideslip angle at the CG, atan(v_y / v_x)";
    /// Speed over ground.
    Speed = "speed", "m/s", "Speed over ground of the CG";
    /// Body pitch angle.
    Pitch = "pitch", "rad", "Body pitch angle, positive nose up (the paper's sign)";
    /// Pitch rate.
    PitchRate = "pitch_rate", "rad/s", "Body pitch rate";
    /// Body heave.
    Heave = "heave", "m", "Body heave at the CG, positive up";
    /// Tyre load FL.
    WheelLoadFl = "wheel_load_fl", "N", "Vertical tyre load front left (0 when lifted)";
    /// Tyre load FR.
    WheelLoadFr = "wheel_load_fr", "N", "Vertical tyre load front right (0 when lifted)";
    /// Tyre load RL.
    WheelLoadRl = "wheel_load_rl", "N", "Vertical tyre load rear left (0 when lifted)";
    /// Tyre load RR.
    WheelLoadRr = "wheel_load_rr", "N", "Vertical tyre load rear right (0 when lifted)";
    /// Wheel-centre speed FL.
    WheelSpeedFl = "wheel_speed_fl", "m/s", "Wheel-centre speed front left, from the body's planar motion";
    /// Wheel-centre speed FR.
    WheelSpeedFr = "wheel_speed_fr", "m/s", "Wheel-centre speed front right, from the body's planar motion";
    /// Wheel-centre speed RL.
    WheelSpeedRl = "wheel_speed_rl", "m/s", "Wheel-centre speed rear left, from the body's planar motion";
    /// Wheel-centre speed RR.
    WheelSpeedRr = "wheel_speed_rr", "m/s", "Wheel-centre speed rear right, from the body's planar motion";
    /// Road-wheel angle applied.
    RoadWheelAngle = "road_wheel_angle_applied", "rad", "Road-wheel angle applied over the last step, positive to the left";
    /// Ground position X.
    PositionX = "position_x", "m", "Ground position X of the CG (forward at the start)";
    /// Ground position Y.
    PositionY = "position_y", "m", "Ground position Y of the CG (left at the start)";
    /// Front bar force.
    BarForceFront = "bar_force_front", "N", "Passive bar force at the wheel, front axle";
    /// Rear bar force.
    BarForceRear = "bar_force_rear", "N", "Passive bar force at the wheel, rear axle";
    /// Front active-bar torque delivered.
    BarTorqueFront = "bar_torque_front", "N.m", "Active-bar torque delivered, front axle (after the actuator lag and limit)";
    /// Rear active-bar torque delivered.
    BarTorqueRear = "bar_torque_rear", "N.m", "Active-bar torque delivered, rear axle (after the actuator lag and limit)";
    /// Front load transfer ratio.
    LoadTransferFront = "load_transfer_front", "", "Load transfer ratio front (right - left) / (right + left), the rollover index R: +-1 at lift-off";
    /// Rear load transfer ratio.
    LoadTransferRear = "load_transfer_rear", "", "Load transfer ratio rear (right - left) / (right + left), the rollover index R: +-1 at lift-off";
    /// Some wheel has left the road (1) or none (0).
    WheelLiftOff = "wheel_lift_off", "", "1 when a wheel has left the road (zero vertical load), else 0";
    /// The roll is past the vehicle's rollover angle (1) or not (0).
    RolledOver = "rolled_over", "", "1 when |roll| is past the vehicle's rollover_roll_deg (the car has rolled over), else 0";
}

/// One value per [`Physical`] quantity, in its SI unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhysicalValues(pub [f64; Physical::COUNT]);

impl PhysicalValues {
    /// The value of `q`.
    pub fn get(&self, q: Physical) -> f64 {
        self.0[q.index()]
    }

    /// The physical outputs of `vehicle` whose model outputs are `out`. Allocates nothing.
    pub fn of(vehicle: &Vehicle, out: &Outputs) -> Self {
        use Physical as P;
        let mut v = [0.0; Physical::COUNT];
        let mut set = |q: Physical, x: f64| v[q.index()] = x;
        set(P::Roll, out.roll);
        set(P::RollRate, out.roll_rate);
        set(P::LateralAccel, out.lateral_accel);
        set(P::LongitudinalAccel, out.longitudinal_accel);
        set(P::YawRate, out.yaw_rate);
        set(P::Yaw, out.yaw);
        set(P::Sideslip, out.sideslip);
        set(P::Speed, out.speed);
        set(P::Pitch, out.pitch);
        set(P::PitchRate, out.pitch_rate);
        set(P::Heave, out.heave);
        let loads = [
            P::WheelLoadFl,
            P::WheelLoadFr,
            P::WheelLoadRl,
            P::WheelLoadRr,
        ];
        for (q, f) in loads.into_iter().zip(out.wheel_load) {
            set(q, f);
        }
        let speeds = [
            P::WheelSpeedFl,
            P::WheelSpeedFr,
            P::WheelSpeedRl,
            P::WheelSpeedRr,
        ];
        for (q, s) in speeds.into_iter().zip(wheel_speeds(vehicle, out)) {
            set(q, s);
        }
        set(P::RoadWheelAngle, out.road_wheel_angle);
        set(P::PositionX, out.x);
        set(P::PositionY, out.y);
        set(P::BarForceFront, out.bar_force[0]);
        set(P::BarForceRear, out.bar_force[1]);
        set(P::BarTorqueFront, out.bar_torque[0]);
        set(P::BarTorqueRear, out.bar_torque[1]);
        set(P::LoadTransferFront, out.load_transfer_ratio[0]);
        set(P::LoadTransferRear, out.load_transfer_ratio[1]);
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        set(P::WheelLiftOff, flag(out.wheel_lifted().iter().any(|&l| l)));
        set(
            P::RolledOver,
            flag(out.rolled_over(vehicle.params().body.rollover_roll_rad)),
        );
        Self(v)
    }
}

/// Wheel-centre speeds (FL, FR, RL, RR), m/s, from the body's planar motion: v_i = v_cg + r x p_i.
pub fn wheel_speeds(vehicle: &Vehicle, out: &Outputs) -> [f64; 4] {
    let p = vehicle.params();
    let (vx, vy) = (
        out.speed * out.sideslip.cos(),
        out.speed * out.sideslip.sin(),
    );
    let corners = [
        (p.body.cg_to_front_axle_m, p.front.half_track_m),
        (p.body.cg_to_front_axle_m, -p.front.half_track_m),
        (-p.body.cg_to_rear_axle_m, p.rear.half_track_m),
        (-p.body.cg_to_rear_axle_m, -p.rear.half_track_m),
    ];
    corners.map(|(cx, cy)| (vx - out.yaw_rate * cy).hypot(vy + out.yaw_rate * cx))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{BarMode, Inputs, State, VehicleParams};

    #[test]
    fn names_are_unique_and_carry_no_unit() {
        for (k, q) in Physical::ALL.iter().enumerate() {
            assert_eq!(q.index(), k);
            assert!(
                Physical::ALL[..k].iter().all(|p| p.name() != q.name()),
                "{}",
                q.name()
            );
            for suffix in ["_deg", "_kmh", "_n", "_nm", "_dps", "_mps2"] {
                assert!(!q.name().ends_with(suffix), "{}", q.name());
            }
        }
    }

    #[test]
    fn driving_straight_every_wheel_moves_at_the_cg_speed() {
        let v = Vehicle::new(VehicleParams::paper());
        let out = v
            .derivative(&State::straight(20.0), &Inputs::new(BarMode::Passive, 20.0))
            .1;
        let p = PhysicalValues::of(&v, &out);
        assert_eq!(p.get(Physical::Speed), 20.0);
        for q in [
            Physical::WheelSpeedFl,
            Physical::WheelSpeedFr,
            Physical::WheelSpeedRl,
            Physical::WheelSpeedRr,
        ] {
            assert_eq!(p.get(q), 20.0);
        }
        assert_eq!(p.get(Physical::WheelLiftOff), 0.0);
        assert_eq!(p.get(Physical::RolledOver), 0.0);
        assert!(p.get(Physical::WheelLoadRl) > 3000.0);
    }
}
