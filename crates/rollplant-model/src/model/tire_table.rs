//! The tire's load-dependent slopes at the origin, BCD_y(F_z) and BCD_z(F_z), tabulated once.
//!
//! Of the Magic Formula's load-dependent factors, D and E are quadratics in F_z, but BCD costs
//! an atan, a sine and an exponential per tire per evaluation (Bakker 1987:
//! BCD_y = a3 sin(a4 atan(a5 F_z)), BCD_z = (c3 F_z^2 + c4 F_z) exp(-c5 F_z)), and the chain
//! sits on the step's critical path ahead of the curves. What is tabulated is BCD / F_z (both
//! BCD vanish at zero load, the quotients do not, so the relative error stays bounded down to
//! zero load); B = BCD / (C D) is then formed exactly as without the table. (Tabulating B
//! itself would not do: B_z has a pole where D_z vanishes, at -0.84 kN for the paper's tire, too
//! close to zero load for a short polynomial.)
//!
//! Both quotients are smooth on the real axis (BCD_z / F_z is entire; BCD_y's nearest
//! singularities are at F_z = +-i/a5, +-4.8i kN for the paper's tire), so a piecewise polynomial
//! reproduces them to rounding: degree 5 on 100 N intervals (221 intervals, 21 KB, for the
//! paper's car), interpolated at each interval's Chebyshev points. The largest error over a
//! dense grid is 3.3e-14, near zero load. (Degree 4 on 50 N misses the bound near zero load;
//! degree 7 on 250 N meets it with more coefficients to load per tire.)
//!
//! Range: 0 to 4 times the largest static wheel load (22 kN for the paper's car); a step with a
//! load outside it (or NaN) computes BCD exactly for all four tires. Error: every interval is
//! checked when the table is built, against the exact BCD / F_z at 33 points, to a relative
//! 1e-13 ([`TOLERANCE`]); the table ends before the first interval that fails (if any), so the
//! bound holds by construction for any parameters. The tests bound it over a dense grid too.

use super::fastmath;
use super::params::TireParams;
#[cfg(test)]
use super::tire::LateralForces;
use super::tire::{self, Forces4};

/// Polynomial coefficients per interval (degree 5).
const TERMS: usize = 6;

/// Width of one interval, N.
const WIDTH: f64 = 100.0;

/// The table covers loads up to this many times the largest static wheel load.
const LOAD_SPAN: f64 = 4.0;

/// Largest relative error of a tabulated slope accepted when the table is built.
const TOLERANCE: f64 = 1e-13;

/// Points per interval at which the build checks the table.
const CHECKS: usize = 33;

/// BCD_y / F_z and BCD_z / F_z (F_z in kN) over [0, `covered`) N, as polynomials in each
/// interval's local t in [-1, 1].
#[derive(Debug, Clone, PartialEq)]
pub(super) struct TireTable {
    /// Intervals per newton.
    inv_width: f64,
    /// The table answers for 0 <= F_z < `covered`, N.
    covered: f64,
    /// Whether the curves may use the short sine (`tire::lateral_sines_bounded`).
    bounded: bool,
    /// Per interval and power of t (lowest first), the coefficient of BCD_y / F_z and of
    /// BCD_z / F_z side by side (one tire's twelve coefficients in 96 contiguous bytes).
    coeffs: Box<[[[f64; 2]; TERMS]]>,
}

impl TireTable {
    /// Tabulates the slopes of `p` for loads up to `LOAD_SPAN` times `max_static_load`, N
    /// (allocates; done once, in `Vehicle::new`).
    pub(super) fn new(p: &TireParams, max_static_load: f64) -> Self {
        let bounded = tire::lateral_sines_bounded(p);
        // BCD / F_z at a load fz > 0, N.
        let exact = |fz: f64| {
            let kn = fz * 1e-3;
            let (y, z) = if bounded {
                tire::origin_slopes::<true>(p, kn)
            } else {
                tire::origin_slopes::<false>(p, kn)
            };
            (y / kn, z / kn)
        };
        let intervals = (LOAD_SPAN * max_static_load / WIDTH).ceil().max(0.0) as usize;
        let mut coeffs = Vec::with_capacity(intervals);
        for i in 0..intervals {
            let (lo, hi) = (i as f64 * WIDTH, (i + 1) as f64 * WIDTH);
            let values: [(f64, f64); TERMS] =
                chebyshev_nodes().map(|t| exact(lo + (t + 1.0) * 0.5 * (hi - lo)));
            let (y, z) = (
                monomials(&values.map(|v| v.0)),
                monomials(&values.map(|v| v.1)),
            );
            let fitted: [[f64; 2]; TERMS] = std::array::from_fn(|j| [y[j], z[j]]);
            // Interior points (the quotient is 0/0 at zero load itself).
            let good = (0..CHECKS).all(|j| {
                let t = -1.0 + 2.0 * (j as f64 + 0.5) / CHECKS as f64;
                let (by, bz) = exact(lo + (t + 1.0) * 0.5 * (hi - lo));
                let [gy, gz] = eval(&fitted, t);
                (gy - by).abs() <= TOLERANCE * by.abs() && (gz - bz).abs() <= TOLERANCE * bz.abs()
            });
            if !good {
                break;
            }
            coeffs.push(fitted);
        }
        Self {
            inv_width: 1.0 / WIDTH,
            covered: coeffs.len() as f64 * WIDTH,
            bounded,
            coeffs: coeffs.into_boxed_slice(),
        }
    }

    /// The largest load the table answers for, N (exclusive).
    #[cfg(test)]
    pub(super) fn covered(&self) -> f64 {
        self.covered
    }

    /// [`tire::lateral`] for four tires, with BCD from the table when every load is in it.
    #[inline(always)]
    pub(super) fn lateral4(&self, p: &TireParams, fz: [f64; 4], alpha: [f64; 4]) -> Forces4 {
        let in_table = fz
            .iter()
            .fold(true, |ok, &f| ok & (f >= 0.0) & (f < self.covered));
        if !in_table {
            return tire::lateral4(p, fz, alpha);
        }
        if self.bounded {
            self.lanes::<true>(p, fz, alpha)
        } else {
            self.lanes::<false>(p, fz, alpha)
        }
    }

    #[inline(always)]
    fn lanes<const BOUNDED: bool>(&self, p: &TireParams, fz: [f64; 4], alpha: [f64; 4]) -> Forces4 {
        // Two passes: each tire's two slopes from its interval, then the curves, the same lane
        // arithmetic as `tire::lateral4`. (The compiler evaluates the polynomials across the
        // four tires, gathering the coefficients: 12 loads per tire, most of this table's cost.)
        let last = self.coeffs.len() - 1;
        let (mut per_kn_y, mut per_kn_z) = ([0.0; 4], [0.0; 4]);
        for k in 0..4 {
            let s = fz[k] * self.inv_width;
            // SAFETY: 0 <= fz < covered (checked above, NaN excluded), so s is finite and in
            // [0, intervals), within i32. The plain `as` would add saturation code per lane.
            let i = unsafe { s.to_int_unchecked::<i32>() } as usize;
            // min() keeps the index in bounds regardless (and lets the compiler drop the check).
            let i = i.min(last);
            let t = 2.0 * (s - i as f64) - 1.0;
            [per_kn_y[k], per_kn_z[k]] = eval(&self.coeffs[i], t);
        }
        let mut out = Forces4::default();
        for k in 0..4 {
            let kn = fz[k] * 1e-3;
            let bcd = (per_kn_y[k] * kn, per_kn_z[k] * kn);
            let curves = tire::load_curves(p, kn, bcd);
            out.set(k, tire::forces::<BOUNDED>(&curves, fz[k], alpha[k]));
        }
        out
    }
}

/// The Chebyshev points of the first kind on [-1, 1], cos(pi (j + 1/2) / n).
fn chebyshev_nodes() -> [f64; TERMS] {
    std::array::from_fn(|j| {
        fastmath::sin_cos(std::f64::consts::PI * (j as f64 + 0.5) / TERMS as f64).1
    })
}

/// The interpolating polynomial through `values` at [`chebyshev_nodes`], as monomial
/// coefficients in t: first its Chebyshev coefficients (a discrete cosine transform), then
/// T_k expanded by T_{k+1} = 2 t T_k - T_{k-1} (integer coefficients, exact in doubles).
fn monomials(values: &[f64; TERMS]) -> [f64; TERMS] {
    let n = TERMS as f64;
    let cheb: [f64; TERMS] = std::array::from_fn(|k| {
        let sum: f64 = (0..TERMS)
            .map(|j| {
                let angle = std::f64::consts::PI * k as f64 * (j as f64 + 0.5) / n;
                values[j] * fastmath::sin_cos(angle).1
            })
            .sum();
        sum * if k == 0 { 1.0 / n } else { 2.0 / n }
    });
    let mut out = [0.0; TERMS];
    let (mut prev, mut cur) = ([0.0; TERMS], [0.0; TERMS]);
    prev[0] = 1.0; // T_0
    cur[1] = 1.0; // T_1
    for (k, &c) in cheb.iter().enumerate() {
        let t_k = if k == 0 { prev } else { cur };
        for (o, &t) in out.iter_mut().zip(&t_k) {
            *o += c * t;
        }
        if k >= 1 {
            let mut next = [0.0; TERMS];
            for j in 0..TERMS {
                let shifted = if j > 0 { 2.0 * cur[j - 1] } else { 0.0 };
                next[j] = shifted - prev[j];
            }
            (prev, cur) = (cur, next);
        }
    }
    out
}

/// The two polynomials at t by Estrin's scheme (latency: three levels instead of five).
#[inline(always)]
fn eval(c: &[[f64; 2]; TERMS], t: f64) -> [f64; 2] {
    let t2 = t * t;
    let t4 = t2 * t2;
    let mut out = [0.0; 2];
    for f in 0..2 {
        let low = (c[0][f] + c[1][f] * t) + t2 * (c[2][f] + c[3][f] * t);
        let high = c[4][f] + c[5][f] * t;
        out[f] = low + t4 * high;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::VehicleParams;

    fn table() -> (TireParams, TireTable) {
        let p = VehicleParams::paper();
        let max_static = p.static_wheel_load(0).max(p.static_wheel_load(1));
        (p.tire, TireTable::new(&p.tire, max_static))
    }

    #[test]
    fn the_table_covers_four_times_the_static_load() {
        let (_, t) = table();
        assert!(t.covered() >= 4.0 * 5514.0, "{}", t.covered());
    }

    #[test]
    fn origin_slopes_agree_with_the_exact_ones_to_1e_13() {
        let (p, t) = table();
        let mut worst = (0.0f64, 0.0);
        for k in 1..200_000 {
            let fz = k as f64 / 200_000.0 * t.covered();
            let s = fz * t.inv_width;
            let i = s as usize;
            let u = 2.0 * (s - i as f64) - 1.0;
            let kn = fz * 1e-3;
            let (by, bz) = tire::origin_slopes::<true>(&p, kn);
            let [ty, tz] = eval(&t.coeffs[i], u).map(|v| v * kn);
            for (got, want) in [(ty, by), (tz, bz)] {
                let e = (got - want).abs() / want.abs();
                if e > worst.0 {
                    worst = (e, fz);
                }
            }
        }
        assert!(worst.0 <= TOLERANCE, "{} at {} N", worst.0, worst.1);
    }

    #[test]
    fn forces_agree_with_the_std_reference() {
        // Per call, over loads across the table's end and slip angles to 60 deg either way:
        // within 1e-12 of the force, or of 1 % of the curve's peak D where the force passes
        // through zero (there an ulp in the sine's argument sets an absolute error ~1e-15 D).
        let (p, t) = table();
        let (a, c) = (&p.lateral_a, &p.aligning_c_coeffs);
        let mut worst = [(0.0f64, 0.0, 0.0); 2];
        for i in 0..=600 {
            let fz = i as f64 * 50.0; // 0..30 kN, past the 22 kN table
            let kn = fz * 1e-3;
            let peak = [
                ((a[0] * kn + a[1]) * kn).abs(),
                ((c[0] * kn + c[1]) * kn).abs(),
            ];
            for j in -300..=300 {
                let alpha = f64::to_radians(j as f64 * 0.2);
                let got = t.lateral4(&p, [fz; 4], [alpha; 4]).get(0);
                let want = tire::reference::lateral(&p, fz, alpha);
                let pairs = [(got.fy, want.fy), (got.mz, want.mz)];
                for (k, (w, (a, b))) in worst.iter_mut().zip(pairs).enumerate() {
                    let e = (a - b).abs() / b.abs().max(1e-2 * peak[k]).max(1e-300);
                    if e > w.0 {
                        *w = (e, fz, j as f64 * 0.2);
                    }
                }
            }
        }
        for (name, w) in ["fy", "mz"].iter().zip(worst) {
            println!("{name}: worst {:e} at {} N, {} deg", w.0, w.1, w.2);
            assert!(w.0 <= 1e-12, "{name}: {} at {} N, {} deg", w.0, w.1, w.2);
        }
    }

    #[test]
    fn a_load_past_the_table_or_nan_takes_the_exact_path() {
        let (p, t) = table();
        let alpha = [0.05; 4];
        let past = [1000.0, 2000.0, 3000.0, 2.0 * t.covered()];
        assert_eq!(t.lateral4(&p, past, alpha), tire::lateral4(&p, past, alpha));
        let nan = t.lateral4(&p, [1000.0, f64::NAN, 0.0, 0.0], alpha);
        assert!(nan.fy[1].is_nan());
        assert_eq!(nan.get(2), LateralForces::default());
    }

    #[test]
    fn a_tire_the_polynomials_cannot_follow_gets_a_shorter_table() {
        // a5 = 50 /kN puts BCD_y's singularities at +-20i N, so close to the real axis that no
        // 250 N interval near zero load passes the build's check: the table must stop there
        // and leave those loads to the exact formula.
        let (mut p, full) = table();
        p.lateral_a[4] = 50.0;
        let t = TireTable::new(&p, 5514.0);
        assert!(t.covered() < full.covered(), "{}", t.covered());
        let fz = [t.covered(), t.covered() + 100.0, 3000.0, 5000.0];
        let alpha = [0.02, -0.05, 0.1, 0.0];
        assert_eq!(t.lateral4(&p, fz, alpha), tire::lateral4(&p, fz, alpha));
    }
}
