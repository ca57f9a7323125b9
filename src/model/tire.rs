//! Pacejka Magic Formula tire, with the coefficient forms of Bakker, Nyborg and Pacejka (1987),
//! the paper's reference [23], at zero camber.
//!
//! Sign convention (ISO 8855 wheel axes): a positive slip angle (the wheel heads to the left of
//! its contact-point velocity) gives a positive (leftward) lateral force and, through the
//! pneumatic trail, a negative (restoring) aligning moment. The coefficients work in kN and
//! degrees; the functions here take and return SI units.

use super::params::TireParams;

/// One Magic Formula curve: `D sin(C atan(B x - E (B x - atan(B x))))`.
#[derive(Debug, Clone, Copy)]
struct Curve {
    b: f64,
    c: f64,
    d: f64,
    e: f64,
}

impl Curve {
    /// Builds the curve from its peak `d`, shape `c`, slope at the origin `bcd` and curvature `e`.
    fn new(bcd: f64, c: f64, d: f64, e: f64) -> Self {
        Self {
            b: bcd / (c * d),
            c,
            d,
            e,
        }
    }

    fn eval(&self, x: f64) -> f64 {
        let bx = self.b * x;
        self.d * (self.c * (bx - self.e * (bx - bx.atan())).atan()).sin()
    }
}

/// Lateral force and aligning moment of one tire.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LateralForces {
    /// Lateral force F_y in the wheel's axes, N.
    pub fy: f64,
    /// Aligning moment M_z about the wheel's vertical axis, N m.
    pub mz: f64,
}

/// Lateral force and aligning moment at vertical load `fz` (N) and slip angle `alpha` (rad).
///
/// A tire with no load (`fz <= 0`, lifted off) transmits nothing.
pub fn lateral(p: &TireParams, fz: f64, alpha: f64) -> LateralForces {
    if fz <= 0.0 {
        return LateralForces::default();
    }
    let fz_kn = fz * 1e-3;
    let alpha_deg = alpha.to_degrees();
    let a = &p.lateral_a;
    let fy = Curve::new(
        a[2] * (a[3] * (a[4] * fz_kn).atan()).sin(),
        p.lateral_c,
        (a[0] * fz_kn + a[1]) * fz_kn,
        (a[5] * fz_kn + a[6]) * fz_kn + a[7],
    );
    let c = &p.aligning_c_coeffs;
    let mz = Curve::new(
        (c[2] * fz_kn + c[3]) * fz_kn * (-c[4] * fz_kn).exp(),
        p.aligning_c,
        (c[0] * fz_kn + c[1]) * fz_kn,
        (c[5] * fz_kn + c[6]) * fz_kn + c[7],
    );
    LateralForces {
        fy: fy.eval(alpha_deg),
        mz: mz.eval(alpha_deg),
    }
}

/// Longitudinal force F_x, N, at vertical load `fz` (N) and longitudinal slip ratio `slip`
/// (dimensionless, positive when driving).
///
/// The vehicle model has no wheel-spin degree of freedom, so its longitudinal slip is zero and it
/// does not call this; it is here so that the tire model is whole and can be checked.
pub fn longitudinal(p: &TireParams, fz: f64, slip: f64) -> f64 {
    if fz <= 0.0 {
        return 0.0;
    }
    let fz_kn = fz * 1e-3;
    let b = &p.longitudinal_b;
    Curve::new(
        (b[2] * fz_kn + b[3]) * fz_kn * (-b[4] * fz_kn).exp(),
        p.longitudinal_c,
        (b[0] * fz_kn + b[1]) * fz_kn,
        (b[5] * fz_kn + b[6]) * fz_kn + b[7],
    )
    .eval(slip * 100.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::VehicleParams;

    fn tire() -> TireParams {
        VehicleParams::paper().tire
    }

    #[test]
    fn lateral_force_is_odd_and_aligning_moment_restores() {
        let p = tire();
        for &alpha_deg in &[0.1, 1.0, 4.0, 12.0] {
            let alpha = f64::to_radians(alpha_deg);
            let pos = lateral(&p, 4000.0, alpha);
            let neg = lateral(&p, 4000.0, -alpha);
            assert!(pos.fy > 0.0, "{alpha_deg} deg: {pos:?}");
            // Below the force peak the pneumatic trail is positive; far beyond it the Magic
            // Formula's aligning moment reverses, as measured tires do.
            if alpha_deg < 5.0 {
                assert!(pos.mz < 0.0, "{alpha_deg} deg: {pos:?}");
            }
            assert_eq!(pos.fy, -neg.fy);
            assert_eq!(pos.mz, -neg.mz);
        }
        assert_eq!(lateral(&p, 4000.0, 0.0), LateralForces::default());
    }

    #[test]
    fn peak_and_cornering_stiffness_match_bakker_1987() {
        // model.md: at Fz = 4 kN, D is about 3690 N and the cornering stiffness about 1027 N/deg.
        let p = tire();
        let peak = (1..4000)
            .map(|k| lateral(&p, 4000.0, f64::to_radians(k as f64 * 0.01)).fy)
            .fold(0.0, f64::max);
        assert!((peak - 3690.4).abs() < 1.0, "peak {peak}");
        let stiffness = lateral(&p, 4000.0, f64::to_radians(1e-4)).fy / 1e-4;
        assert!(
            (stiffness - 1027.0).abs() < 1.0,
            "stiffness {stiffness} N/deg"
        );
    }

    #[test]
    fn lateral_force_grows_with_load() {
        let p = tire();
        let alpha = f64::to_radians(3.0);
        let f = |fz| lateral(&p, fz, alpha).fy;
        assert!(f(2000.0) < f(4000.0) && f(4000.0) < f(6000.0));
    }

    #[test]
    fn a_lifted_tire_transmits_nothing() {
        let p = tire();
        assert_eq!(lateral(&p, 0.0, 0.1), LateralForces::default());
        assert_eq!(lateral(&p, -5.0, 0.1), LateralForces::default());
        assert_eq!(longitudinal(&p, 0.0, 0.1), 0.0);
    }

    #[test]
    fn longitudinal_force_is_odd_with_a_peak_above_the_load() {
        let p = tire();
        assert_eq!(longitudinal(&p, 4000.0, 0.0), 0.0);
        let drive = longitudinal(&p, 4000.0, 0.1);
        assert!(drive > 3000.0 && drive < 5500.0, "{drive}");
        assert_eq!(longitudinal(&p, 4000.0, -0.1), -drive);
    }
}
