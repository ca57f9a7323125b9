//! The passive stabilizer bar of eq. (3): bending of the arms plus torsion of the bar.
//!
//! Eq. (3) gives the bar-end deflection z for an end force F:
//! `z = F (b+d)^3 / (3 EJx) + c tan(F c (a+b) / GJp) + F c^3 / (3 EJx)`.
//! The model needs the inverse, the force for a deflection: the relation is odd and strictly
//! increasing, so Newton's method from the linearised estimate converges monotonically. `tan`
//! is singular when the twist `F c (a+b) / GJp` reaches pi/2; the force is clamped just before.
//!
//! Newton costs a few `tan` per call; the model's step uses [`ForceTable`] instead, a cubic
//! Hermite table of this inverse built once (exact Newton at the nodes).

use super::fastmath;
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
        self.bending * f + self.lever * fastmath::tan(self.twist_per_force * f)
    }

    /// Inverse of eq. (3): the end force, N, that gives an end deflection `deflection`, m.
    pub fn end_force(&self, deflection: f64) -> f64 {
        self.newton_force(deflection, fastmath::tan)
    }

    /// Newton's method on eq. (3) for the end force at `deflection`, with the tangent `tan`.
    fn newton_force(&self, deflection: f64, tan: impl Fn(f64) -> f64) -> f64 {
        let z = deflection.abs();
        if z >= self.max_deflection {
            return self.max_force.copysign(deflection);
        }
        // From the linear estimate, which lies above the root since tan(x) >= x.
        let mut f = (z / self.linear_compliance()).min(self.max_force);
        for _ in 0..50 {
            let t = tan(self.twist_per_force * f);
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

    /// dF/dz of the inverse at end force `force`: one over the slope of eq. (3).
    fn inverse_slope(&self, force: f64) -> f64 {
        let t = fastmath::tan(self.twist_per_force * force);
        1.0 / (self.bending + self.lever * self.twist_per_force * (1.0 + t * t))
    }
}

/// Fraction of the saturation force up to which [`ForceTable`] interpolates. Beyond it (a twist
/// of 0.495 pi/2, about 16 kN and 0.3 m of end deflection for the paper's bar, far past any
/// suspension travel) it falls back to Newton.
const TABLE_FORCE_SHARE: f64 = 0.5;

/// Intervals of [`ForceTable`]; the tests bound its error at this resolution.
const TABLE_INTERVALS: usize = 512;

/// The inverse of eq. (3) as a cubic Hermite table over the end deflection, built once: the
/// exact inverse ([`StabilizerBar::end_force`]) and its analytic slope at uniformly spaced
/// nodes. The inverse is smooth, odd and increasing, so the interpolant is monotone at this
/// spacing; its relative error is below 1e-12 (tested; 3.4e-13 at worst, near zero where the
/// fifth-order term of the inverse is what the cubic misses), the tolerance of the Newton
/// iteration itself. Outside the table the exact inverse (and its clamp) is used.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct ForceTable {
    bar: StabilizerBar,
    /// Intervals per metre of end deflection.
    inv_spacing: f64,
    /// End deflection covered, m: [0, `covered`).
    covered: f64,
    /// Per interval, the cubic in the local coordinate t in [0, 1), lowest power first.
    cubics: Box<[[f64; 4]]>,
}

impl ForceTable {
    /// Tabulates `bar`'s inverse (allocates; done once, in `Vehicle::new`).
    pub(super) fn new(bar: &StabilizerBar) -> Self {
        let covered = bar.end_deflection(TABLE_FORCE_SHARE * bar.max_force);
        let spacing = covered / TABLE_INTERVALS as f64;
        let node = |i: usize| {
            let f = bar.end_force(i as f64 * spacing);
            (f, spacing * bar.inverse_slope(f))
        };
        let cubics = (0..TABLE_INTERVALS)
            .map(|i| {
                let ((f0, d0), (f1, d1)) = (node(i), node(i + 1));
                [
                    f0,
                    d0,
                    3.0 * (f1 - f0) - 2.0 * d0 - d1,
                    2.0 * (f0 - f1) + d0 + d1,
                ]
            })
            .collect();
        Self {
            bar: *bar,
            inv_spacing: TABLE_INTERVALS as f64 / covered,
            covered,
            cubics,
        }
    }

    /// [`StabilizerBar::end_force`], from the table.
    #[inline]
    pub(super) fn end_force(&self, deflection: f64) -> f64 {
        let z = deflection.abs();
        if z >= self.covered || z.is_nan() {
            // Past the table, or NaN (which the exact inverse passes on).
            return self.bar.end_force(deflection);
        }
        let s = z * self.inv_spacing;
        // SAFETY: 0 <= z < covered (NaN excluded above), so s is finite and in
        // [0, TABLE_INTERVALS), within i32. The plain `as` would add saturation code.
        let i = unsafe { s.to_int_unchecked::<i32>() } as usize;
        // min() keeps the index in bounds regardless (and lets the compiler drop the check).
        let i = i.min(TABLE_INTERVALS - 1);
        let t = s - i as f64;
        let [c0, c1, c2, c3] = self.cubics[i];
        (c0 + t * (c1 + t * (c2 + t * c3))).copysign(deflection)
    }

    /// [`StabilizerBar::wheel_force`], from the table.
    #[inline]
    pub(super) fn wheel_force(&self, travel: f64) -> f64 {
        let m = self.bar.motion_ratio;
        m * self.end_force(m * travel)
    }
}

/// The inverse as first written, Newton on `std`'s tan: the reference for the tests.
#[cfg(any(test, feature = "reference"))]
impl StabilizerBar {
    pub(super) fn end_force_reference(&self, deflection: f64) -> f64 {
        self.newton_force(deflection, f64::tan)
    }

    pub(super) fn wheel_force_reference(&self, travel: f64) -> f64 {
        self.motion_ratio * self.end_force_reference(self.motion_ratio * travel)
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

    /// Deflections from zero to past the clamp, densest where the car drives.
    fn deflections() -> impl Iterator<Item = f64> {
        let b = bar();
        let dense = (0..=200_000).map(|k| k as f64 * 5e-7); // 0..0.1 m
        let wide = (0..=200_000).map(move |k| k as f64 / 200_000.0 * 1.2 * b.max_deflection);
        dense.chain(wide).flat_map(|z| [z, -z])
    }

    #[test]
    fn exact_inverse_agrees_with_the_std_reference() {
        let b = bar();
        for z in deflections() {
            let (got, want) = (b.end_force(z), b.end_force_reference(z));
            assert!(
                (got - want).abs() <= 1e-13 * want.abs().max(1.0),
                "z = {z}: {got} vs {want}"
            );
        }
    }

    #[test]
    fn table_agrees_with_the_exact_inverse_to_1e_12() {
        let b = bar();
        let table = ForceTable::new(&b);
        let mut worst = (0.0f64, 0.0);
        for z in deflections() {
            let (got, want) = (table.end_force(z), b.end_force(z));
            let e = (got - want).abs() / want.abs().max(1.0);
            if e > worst.0 {
                worst = (e, z);
            }
            // Still an inverse: eq. (3) of the table's force gives back the deflection.
            if z.abs() < b.max_deflection {
                let back = b.end_deflection(got);
                assert!(
                    (back - z).abs() <= 1e-12 * z.abs().max(1e-9),
                    "{z} -> {back}"
                );
            }
        }
        assert!(
            worst.0 < 1e-12,
            "table error {} at z = {}",
            worst.0,
            worst.1
        );
        assert_eq!(table.end_force(0.0), 0.0);
        assert_eq!(table.end_force(1e9), b.max_force());
        assert_eq!(table.end_force(-1e9), -b.max_force());
        assert!(table.end_force(f64::NAN).is_nan());
        assert_eq!(
            table.wheel_force(0.01),
            b.motion_ratio * table.end_force(0.01 * b.motion_ratio)
        );
    }

    #[test]
    fn table_is_monotone_and_odd() {
        let b = bar();
        let table = ForceTable::new(&b);
        let mut last = f64::NEG_INFINITY;
        for k in -400_000..=400_000 {
            let z = k as f64 * 1e-6;
            let f = table.end_force(z);
            assert!(
                f > last || (f == last && f.abs() == b.max_force()),
                "at {z}"
            );
            assert_eq!(f, -table.end_force(-z));
            last = f;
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
