//! Pacejka Magic Formula tire, with the coefficient forms of Bakker, Nyborg and Pacejka (1987),
//! the paper's reference \[23\], at zero camber.
//!
//! Sign convention (ISO 8855 wheel axes): a positive slip angle (the wheel heads to the left of
//! its contact-point velocity) gives a positive (leftward) lateral force and, through the
//! pneumatic trail, a negative (restoring) aligning moment. The coefficients work in kN and
//! degrees; the functions here take and return SI units.
//!
//! The atan, sine and exponential are the model's own (`super::fastmath`, within 3 ulp of
//! libm's, vectorisable); `reference` (test builds) keeps the tire as first written on libm.

use super::fastmath;
use super::params::TireParams;
use std::f64::consts::FRAC_PI_2;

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
    #[inline(always)]
    fn new(bcd: f64, c: f64, d: f64, e: f64) -> Self {
        Self {
            b: bcd / (c * d),
            c,
            d,
            e,
        }
    }

    /// The curve at `x`. The sine's argument is below |C| pi/2: with `BOUNDED` (|C| <= 3, which
    /// `config` ensures) the short [`fastmath::sin_bounded`] holds; otherwise the general
    /// reduction (|C| <= 6e5).
    #[inline(always)]
    fn eval<const BOUNDED: bool>(&self, x: f64) -> f64 {
        let bx = self.b * x;
        let phi = bx - self.e * (bx - fastmath::atan(bx));
        let arg = self.c * fastmath::atan(phi);
        self.d * sine::<BOUNDED>(arg)
    }
}

/// The sine of an argument bounded by 3 pi/2 (`BOUNDED`) or by 1e6.
#[inline(always)]
fn sine<const BOUNDED: bool>(x: f64) -> f64 {
    if BOUNDED {
        fastmath::sin_bounded(x)
    } else {
        fastmath::sin_cos_small(x).0
    }
}

/// Whether every sine argument of the lateral curves stays within [`fastmath::sin_bounded`]'s
/// range: |C| pi/2 and |a4| pi/2 at most 3 pi/2.
pub(super) fn lateral_sines_bounded(p: &TireParams) -> bool {
    let within = |factor: f64| factor.abs() * FRAC_PI_2 <= fastmath::SIN_BOUNDED_MAX_ARG;
    within(p.lateral_c) && within(p.aligning_c) && within(p.lateral_a[3])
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
    if lateral_sines_bounded(p) {
        lateral_lane::<true>(p, fz, alpha)
    } else {
        lateral_lane::<false>(p, fz, alpha)
    }
}

/// [`lateral`] for the four tires at once, bit for bit the same as four calls; written lane by
/// lane without branches so that it vectorises. The lateral forces and the aligning moments
/// come back as separate arrays (the caller works on them as vectors).
#[inline(always)]
pub(super) fn lateral4(p: &TireParams, fz: [f64; 4], alpha: [f64; 4]) -> Forces4 {
    // Plain loops: `array::from_fn` and `map` go through closures that LLVM does not always
    // inline, which would leave four scalar calls.
    let mut out = Forces4::default();
    if lateral_sines_bounded(p) {
        for k in 0..4 {
            out.set(k, lateral_lane::<true>(p, fz[k], alpha[k]));
        }
    } else {
        for k in 0..4 {
            out.set(k, lateral_lane::<false>(p, fz[k], alpha[k]));
        }
    }
    out
}

/// The forces of four tires, as arrays.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct Forces4 {
    /// Lateral forces F_y, N.
    pub fy: [f64; 4],
    /// Aligning moments M_z, N m.
    pub mz: [f64; 4],
}

impl Forces4 {
    #[inline(always)]
    pub(super) fn set(&mut self, k: usize, f: LateralForces) {
        self.fy[k] = f.fy;
        self.mz[k] = f.mz;
    }

    /// Tire `k`'s forces.
    #[cfg(test)]
    pub(super) fn get(&self, k: usize) -> LateralForces {
        LateralForces {
            fy: self.fy[k],
            mz: self.mz[k],
        }
    }
}

/// The two lateral curves at one load: everything that depends on F_z only.
#[derive(Debug, Clone, Copy)]
pub(super) struct LoadCurves {
    fy: Curve,
    mz: Curve,
}

/// The slopes at the origin BCD of F_y and M_z at load `fz_kn`, kN: the only load-dependent
/// factors that need transcendentals (`super::tire_table` tabulates them).
#[inline(always)]
pub(super) fn origin_slopes<const BOUNDED: bool>(p: &TireParams, fz_kn: f64) -> (f64, f64) {
    let a = &p.lateral_a;
    let c = &p.aligning_c_coeffs;
    // The load's sine argument a4 atan(a5 Fz) is below |a4| pi/2.
    (
        a[2] * sine::<BOUNDED>(a[3] * fastmath::atan(a[4] * fz_kn)),
        (c[2] * fz_kn + c[3]) * fz_kn * fastmath::exp_saturating(-c[4] * fz_kn),
    )
}

/// The curves at load `fz_kn`, kN, from their slopes at the origin `bcd` (F_y, M_z).
#[inline(always)]
pub(super) fn load_curves(p: &TireParams, fz_kn: f64, bcd: (f64, f64)) -> LoadCurves {
    let a = &p.lateral_a;
    let c = &p.aligning_c_coeffs;
    LoadCurves {
        fy: Curve::new(
            bcd.0,
            p.lateral_c,
            (a[0] * fz_kn + a[1]) * fz_kn,
            (a[5] * fz_kn + a[6]) * fz_kn + a[7],
        ),
        mz: Curve::new(
            bcd.1,
            p.aligning_c,
            (c[0] * fz_kn + c[1]) * fz_kn,
            (c[5] * fz_kn + c[6]) * fz_kn + c[7],
        ),
    }
}

/// Forces from the load's curves at load `fz` (N, for the lift-off test) and slip `alpha` (rad).
#[inline(always)]
pub(super) fn forces<const BOUNDED: bool>(
    curves: &LoadCurves,
    fz: f64,
    alpha: f64,
) -> LateralForces {
    let alpha_deg = alpha.to_degrees();
    let (fy, mz) = (
        curves.fy.eval::<BOUNDED>(alpha_deg),
        curves.mz.eval::<BOUNDED>(alpha_deg),
    );
    // A lifted tire's curves are 0/0 (D = 0); the select discards them without a branch.
    let lifted = fz <= 0.0;
    LateralForces {
        fy: if lifted { 0.0 } else { fy },
        mz: if lifted { 0.0 } else { mz },
    }
}

#[inline(always)]
fn lateral_lane<const BOUNDED: bool>(p: &TireParams, fz: f64, alpha: f64) -> LateralForces {
    let fz_kn = fz * 1e-3;
    let curves = load_curves(p, fz_kn, origin_slopes::<BOUNDED>(p, fz_kn));
    forces::<BOUNDED>(&curves, fz, alpha)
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
        (b[2] * fz_kn + b[3]) * fz_kn * fastmath::exp_saturating(-b[4] * fz_kn),
        p.longitudinal_c,
        (b[0] * fz_kn + b[1]) * fz_kn,
        (b[5] * fz_kn + b[6]) * fz_kn + b[7],
    )
    .eval::<false>(slip * 100.0)
}

/// The tire as first written, on `std`'s libm: the reference the fast path is tested against.
#[cfg(any(test, feature = "reference"))]
pub(super) mod reference {
    use super::{LateralForces, TireParams};

    struct Curve {
        b: f64,
        c: f64,
        d: f64,
        e: f64,
    }

    impl Curve {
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

    /// [`super::lateral`] with `std`'s atan, sin and exp.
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

    /// [`super::longitudinal`] with `std`'s libm.
    #[cfg_attr(not(test), allow(dead_code))]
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
    fn the_fast_functions_agree_with_the_std_reference() {
        // Per call, within 1e-12 of the force or of 1 % of the peak D (near a zero crossing an
        // ulp in the sine's argument is an absolute error of about 1e-15 D).
        let p = tire();
        let (a, c, b) = (&p.lateral_a, &p.aligning_c_coeffs, &p.longitudinal_b);
        for i in 0..=300 {
            let fz = i as f64 * 100.0;
            let kn = fz * 1e-3;
            let peak = |k: &[f64]| ((k[0] * kn + k[1]) * kn).abs();
            let close = |got: f64, want: f64, d: f64| {
                (got - want).abs() <= 1e-12 * want.abs().max(1e-2 * d).max(1e-300)
            };
            for j in -200..=200 {
                let alpha = f64::to_radians(j as f64 * 0.3);
                let (got, want) = (lateral(&p, fz, alpha), reference::lateral(&p, fz, alpha));
                assert!(
                    close(got.fy, want.fy, peak(a)),
                    "{fz} N {alpha}: {got:?} {want:?}"
                );
                assert!(
                    close(got.mz, want.mz, peak(c)),
                    "{fz} N {alpha}: {got:?} {want:?}"
                );
                let slip = j as f64 * 0.002;
                let (got, want) = (
                    longitudinal(&p, fz, slip),
                    reference::longitudinal(&p, fz, slip),
                );
                assert!(close(got, want, peak(b)), "{fz} N {slip}: {got} {want}");
            }
        }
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
