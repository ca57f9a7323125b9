//! The passive stabilizer bar of eq. (3): bending of the arms plus torsion of the bar.
//!
//! Eq. (3) gives the bar-end deflection z for an end force F:
//! `z = F (b+d)^3 / (3 EJx) + c tan(F c (a+b) / GJp) + F c^3 / (3 EJx)`.
//! The model needs the inverse, the force for a deflection: the relation is odd and strictly
//! increasing, so Newton's method from the linearised estimate converges monotonically. `tan`
//! is singular when the twist `F c (a+b) / GJp` reaches pi/2; the force is clamped just before.

use super::params::BarParams;

/// Fraction of the singular twist (pi/2) at which the bar force saturates.
const TWIST_CLAMP: f64 = 0.99;

/// Eq. (3) with the bar's constants folded in, ready for the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StabilizerBar {
    /// Bending compliance of the arms, `((b+d)^3 + c^3) / (3 EJx)`, m/N.
    bending: f64,
    /// Lever arm c, m.
    lever: f64,
    /// Twist per unit force, `c (a+b) / GJp`, rad/N.
    twist_per_force: f64,
    /// Largest end force, N (at `TWIST_CLAMP` of the singular twist).
    max_force: f64,
    /// End deflection at `max_force`, m.
    max_deflection: f64,
    /// Bar-end travel per unit wheel travel.
    motion_ratio: f64,
}

impl StabilizerBar {
    /// Folds the bar's dimensions and stiffnesses into the constants of eq. (3).
    pub fn new(p: &BarParams) -> Self {
        let twist_per_force = p.c_m * (p.a_m + p.b_m) / p.torsional_stiffness_nm2;
        let max_force = TWIST_CLAMP * std::f64::consts::FRAC_PI_2 / twist_per_force;
        let mut bar = Self {
            bending: ((p.b_m + p.d_m).powi(3) + p.c_m.powi(3)) / (3.0 * p.bending_stiffness_nm2),
            lever: p.c_m,
            twist_per_force,
            max_force,
            max_deflection: 0.0,
            motion_ratio: p.motion_ratio,
        };
        bar.max_deflection = bar.end_deflection(max_force);
        bar
    }

    /// Eq. (3): bar-end deflection, m, under an end force `force`, N (clamped to the
    /// saturation force).
    pub fn end_deflection(&self, force: f64) -> f64 {
        let f = force.clamp(-self.max_force, self.max_force);
        self.bending * f + self.lever * (self.twist_per_force * f).tan()
    }

    /// Inverse of eq. (3): the end force, N, that gives an end deflection `deflection`, m.
    pub fn end_force(&self, deflection: f64) -> f64 {
        let z = deflection.abs();
        if z >= self.max_deflection {
            return self.max_force.copysign(deflection);
        }
        // From the linear estimate, which lies above the root since tan(x) >= x.
        let mut f = (z / self.linear_compliance()).min(self.max_force);
        for _ in 0..50 {
            let t = (self.twist_per_force * f).tan();
            let residual = self.bending * f + self.lever * t - z;
            let slope = self.bending + self.lever * self.twist_per_force * (1.0 + t * t);
            let step = residual / slope;
            f -= step;
            if step.abs() <= 1e-12 * f.abs().max(1.0) {
                break;
            }
        }
        f.copysign(deflection)
    }

    /// Compliance of eq. (3) at small forces, m/N (about 1.58e-5 for the paper's bar).
    pub fn linear_compliance(&self) -> f64 {
        self.bending + self.lever * self.twist_per_force
    }

    /// Share of the linear compliance that comes from torsion (about 0.75 for the paper's bar).
    pub fn torsion_share(&self) -> f64 {
        self.lever * self.twist_per_force / self.linear_compliance()
    }

    /// Bar force at the wheel, N, for a wheel travel `travel`, m: the end sees
    /// `motion_ratio * travel` and the wheel `motion_ratio` times the end force.
    pub fn wheel_force(&self, travel: f64) -> f64 {
        self.motion_ratio * self.end_force(self.motion_ratio * travel)
    }

    /// The largest end force, N, before the clamp (just short of tan's singularity).
    pub fn max_force(&self) -> f64 {
        self.max_force
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::VehicleParams;

    fn bar() -> StabilizerBar {
        StabilizerBar::new(&VehicleParams::paper().stabilizer_bar)
    }

    #[test]
    fn linear_limit_matches_the_hand_calculation() {
        // model.md: 2.66e-6 + 1.19e-5 + 1.27e-6 = 1.58e-5 m/N, torsion 75 % of it.
        let b = bar();
        assert!(
            (b.linear_compliance() - 1.584e-5).abs() < 0.005e-5,
            "{}",
            b.linear_compliance()
        );
        assert!((b.torsion_share() - 0.75).abs() < 0.01);
        let small = 1.0;
        assert!((b.end_deflection(small) / small - b.linear_compliance()).abs() < 1e-12);
    }

    #[test]
    fn clamp_sits_just_before_the_singularity() {
        // pi GJp / (2 c (a+b)) = 33.0 kN.
        let b = bar();
        assert!(
            (b.max_force() / TWIST_CLAMP - 33_040.0).abs() < 10.0,
            "{}",
            b.max_force()
        );
        assert_eq!(b.end_force(100.0), b.max_force());
        assert_eq!(b.end_force(-100.0), -b.max_force());
        assert!(b.end_deflection(1e9).is_finite());
    }

    #[test]
    fn inverse_undoes_the_forward_relation() {
        let b = bar();
        for k in -100..=100 {
            let force = k as f64 * 320.0;
            let back = b.end_force(b.end_deflection(force));
            assert!(
                (back - force).abs() < 1e-6 * force.abs().max(1.0),
                "{force} -> {back}"
            );
        }
    }

    #[test]
    fn softens_as_the_twist_grows() {
        let b = bar();
        let soft = b.end_force(0.001) / 0.001;
        let stiff = b.end_force(0.2) / 0.2;
        assert!(
            stiff < soft,
            "tan makes the bar more compliant at large twist: {soft} {stiff}"
        );
    }
}
