//! The model's own elementary functions: branch-free `atan`, `atan2`, `sin`/`cos`, `tan` and
//! `exp`, written one lane at a time so that LLVM vectorises them over the four wheels.
//!
//! Why not `std`: the C library's functions are opaque calls (no vectorisation, no inlining,
//! and on glibc a CPU-dependent FMA variant is picked at run time), and they cost about 10
//! calls per tire per evaluation. These are a few plain multiply-adds each, with the same
//! results on every x86_64 (no FMA contraction: Rust never fuses `a * b + c`), which also keeps
//! the determinism hash independent of the host's libm.
//!
//! Accuracy, against `std` (itself within an ulp of the true value) over dense grids in the
//! tests below: at most 2 ulp for `atan`, `atan2`, `sin`, `cos` and `exp` (1 ulp measured for
//! all but `atan2`), 3 ulp for the short `sin_bounded`, 4 ulp for `tan` (sine over cosine; 3
//! measured). The argument ranges where the fast reduction holds are documented per function;
//! outside them the checked forms fall back to `std` (only for states that are physically
//! absurd).
//!
//! Sources: the sine, cosine and exponential kernels are those of fdlibm (Sun Microsystems,
//! 1993, as carried by musl); the arctangent polynomial was fitted here (Chebyshev, 60 digits,
//! mpmath) on the reduced interval |u| <= tan(pi/8): its relative error is 5.4e-18.

// The fdlibm constants below are quoted to the digits published, more than a double holds.
#![allow(clippy::excessive_precision)]

// Hi + lo splits of pi/2, pi/4, pi and 3 pi/4 (hi the nearest double, lo the rest).
const PIO2_HI: f64 = std::f64::consts::FRAC_PI_2;
const PIO2_LO: f64 = 6.123233995736766e-17;
const PIO4_HI: f64 = std::f64::consts::FRAC_PI_4;
const PIO4_LO: f64 = 3.061616997868383e-17;
const PI_HI: f64 = std::f64::consts::PI;
const PI_LO: f64 = 1.2246467991473532e-16;
const PI3O4_HI: f64 = 2.356194490192345;
const PI3O4_LO: f64 = 9.184850993605148e-17;

/// tan(pi/8) and tan(3 pi/8): the arctangent's reduction thresholds.
const TAN_PI_8: f64 = 0.41421356237309503;
const TAN_3PI_8: f64 = 2.414213562373095;

/// atan(u) = u + u^3 P(u^2) on |u| <= tan(pi/8); coefficients of P from the constant term up.
const ATAN_P: [f64; 11] = [
    -0.3333333333333333,
    0.1999999999999552,
    -0.14285714284666542,
    0.11111111015256361,
    -0.09090904578123903,
    0.07692183190826087,
    -0.06664511447381948,
    0.0585814891280221,
    -0.0508544973794026,
    0.03923165829558719,
    -0.01917688711906226,
];

/// Adding then subtracting 1.5 * 2^52 rounds a double of magnitude below 2^51 to the nearest
/// integer; the sum's low mantissa bits hold that integer in two's complement.
const ROUNDER: f64 = 6755399441055744.0;

/// The sign bit of a double.
const SIGN_BIT: u64 = 1 << 63;

/// pi/2 in two parts: the first 33 bits (so `n * PIO2_1` is exact for |n| < 2^20) and the rest.
const PIO2_1: f64 = 1.57079632673412561417e+00;
const PIO2_1T: f64 = 6.07710050650619224932e-11;

/// Largest |x| for which the sine and cosine reduction is used: n = round(2x/pi) < 2^20.
pub(super) const TRIG_MAX_ARG: f64 = 1.0e6;

/// fdlibm __kernel_sin: sin(r) = r + r^3 S(r^2) on |r| <= pi/4, error below 1 ulp.
const S1: f64 = -1.66666666666666324348e-01;
const S2: f64 = 8.33333333332248946124e-03;
const S3: f64 = -1.98412698298579493134e-04;
const S4: f64 = 2.75573137070700676789e-06;
const S5: f64 = -2.50507602534068634195e-08;
const S6: f64 = 1.58969099521155010221e-10;

/// fdlibm __kernel_cos: cos(r) = 1 - r^2/2 + r^4 C(r^2) on |r| <= pi/4, error below 1 ulp.
const C1: f64 = 4.16666666666666019037e-02;
const C2: f64 = -1.38888888888741095749e-03;
const C3: f64 = 2.48015872894767294178e-05;
const C4: f64 = -2.75573143513906633035e-07;
const C5: f64 = 2.08757232129817482790e-09;
const C6: f64 = -1.13596475577881948265e-11;

/// fdlibm exp: ln 2 in two parts and the coefficients of its rational kernel on |r| <= ln2/2.
const LN2_HI: f64 = 6.93147180369123816490e-01;
const LN2_LO: f64 = 1.90821492927058770002e-10;
const INV_LN2: f64 = std::f64::consts::LOG2_E;
const E1: f64 = 1.66666666666666019037e-01;
const E2: f64 = -2.77777777770155933842e-03;
const E3: f64 = 6.61375632143793436117e-05;
const E4: f64 = -1.65339022054652515390e-06;
const E5: f64 = 4.13813679705723846039e-08;

/// Largest |x| for the fast exponential: 2^n stays a normal double.
pub(super) const EXP_MAX_ARG: f64 = 700.0;

/// `if c { a } else { b }`, written so that it compiles to a mask blend rather than a jump.
#[inline(always)]
fn select(c: bool, a: f64, b: f64) -> f64 {
    if c { a } else { b }
}

/// Arctangent of a reduced argument |u| <= tan(pi/8).
///
/// The polynomial is evaluated by Estrin's scheme (pairs, then powers z^2, z^4, z^8) rather
/// than Horner's: the model's step is a chain of dependent transcendentals, so latency is what
/// counts, and this cuts the chain from 10 multiply-add pairs to 4.
#[inline(always)]
fn atan_kernel(u: f64) -> f64 {
    let p = &ATAN_P;
    let z = u * u;
    let z2 = z * z;
    let z4 = z2 * z2;
    let z8 = z4 * z4;
    let low = (p[0] + p[1] * z) + z2 * (p[2] + p[3] * z);
    let mid = (p[4] + p[5] * z) + z2 * (p[6] + p[7] * z);
    let high = (p[8] + p[9] * z) + z2 * p[10];
    let poly = (low + z4 * mid) + z8 * high;
    u + u * z * poly
}

/// Arctangent, rad, for every x (atan(+-inf) = +-pi/2, NaN gives NaN); at most 2 ulp.
///
/// One division reduces |x| to |u| <= tan(pi/8) by atan(x) = atan(c) + atan((x - c)/(1 + c x))
/// with c = 0, 1 or infinity.
#[inline(always)]
pub fn atan(x: f64) -> f64 {
    let ax = x.abs();
    let big = ax > TAN_3PI_8;
    let mid = ax > TAN_PI_8;
    let num = select(big, -1.0, select(mid, ax - 1.0, ax));
    let den = select(big, ax, select(mid, ax + 1.0, 1.0));
    let u = num / den;
    let hi = select(big, PIO2_HI, select(mid, PIO4_HI, 0.0));
    let lo = select(big, PIO2_LO, select(mid, PIO4_LO, 0.0));
    (hi + (atan_kernel(u) + lo)).copysign(x)
}

/// Four-quadrant arctangent of y/x, rad, in [-pi, pi]; at most 2 ulp.
///
/// Agrees with `std` on signed zeros (atan2(+-0, -0) = +-pi). Where both arguments are infinite
/// it returns NaN (std: an odd multiple of pi/4); the model meets that only in states that are
/// already non-finite.
#[inline(always)]
pub fn atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let num = select(swap, ax, ay);
    let den = select(swap, ay, ax);
    // num/den is in [0, 1]; above tan(pi/8) reduce by atan(t) = pi/4 + atan((t - 1)/(t + 1)),
    // folded into the same division.
    let mid = num > TAN_PI_8 * den;
    let u = select(
        den == 0.0,
        0.0,
        select(mid, num - den, num) / select(mid, num + den, den),
    );
    let k = atan_kernel(u);
    // The result is off + k or off - k, with off a multiple of pi/4 held as hi + lo so that the
    // sum rounds once: pi/2 - a when swapped, pi - a when x < 0 (sign bit, for -0 too).
    let neg = x.is_sign_negative();
    let off_hi = select(
        mid,
        select(neg, PI3O4_HI, PIO4_HI),
        select(swap, PIO2_HI, select(neg, PI_HI, 0.0)),
    );
    let off_lo = select(
        mid,
        select(neg, PI3O4_LO, PIO4_LO),
        select(swap, PIO2_LO, select(neg, PI_LO, 0.0)),
    );
    let k = select(swap ^ neg, -k, k);
    (off_hi + (off_lo + k)).copysign(y)
}

/// sin(r) = r + r^3 Q(r^2) on |r| <= 1.01 pi/2, relative error 1.5e-18 (Chebyshev fit here,
/// 60 digits, mpmath); coefficients of Q from the constant term up.
const SIN_Q: [f64; 8] = [
    -0.16666666666666666,
    0.008333333333333314,
    -0.00019841269841253107,
    2.755731921866371e-06,
    -2.5052107554017463e-08,
    1.60589732699067e-10,
    -7.643842510960149e-13,
    2.7298671957896056e-15,
];

/// Largest |x| for [`sin_bounded`]: 3 pi/2, the sine's argument C atan(..) in the Magic Formula
/// for a shape factor |C| <= 3 (the range `config` allows).
pub(super) const SIN_BOUNDED_MAX_ARG: f64 = 3.0 * std::f64::consts::FRAC_PI_2;

/// Sine of |x| <= [`SIN_BOUNDED_MAX_ARG`], at most 3 ulp (absolute error below 1e-16 near +-pi).
///
/// One reflection, sin(x) = sin(pi - x), brings |x| to |r| <= pi/2, where one polynomial holds:
/// no quadrant logic and no cosine, so a shorter chain than [`sin_cos_small`]. Beyond the range
/// the result is wrong (not NaN); the callers guarantee the bound.
#[inline(always)]
pub fn sin_bounded(x: f64) -> f64 {
    let ax = x.abs();
    // Exact by Sterbenz's lemma for ax in [pi/2, 2 pi]; PI_LO restores pi's missing bits.
    let r = select(ax > PIO2_HI, (PI_HI - ax) + PI_LO, ax);
    let q = &SIN_Q;
    let z = r * r;
    let z2 = z * z;
    let z4 = z2 * z2;
    let low = (q[0] + q[1] * z) + z2 * (q[2] + q[3] * z);
    let high = (q[4] + q[5] * z) + z2 * (q[6] + q[7] * z);
    let sin_ax = r + r * z * (low + z4 * high);
    // sin(x) = sign(x) sin(|x|); sin(|x|) itself is negative beyond pi.
    f64::from_bits(sin_ax.to_bits() ^ (x.to_bits() & SIGN_BIT))
}

/// sin(r) on |r| <= pi/4 (a little beyond is fine).
#[inline(always)]
fn sin_kernel(r: f64) -> f64 {
    let z = r * r;
    let w = z * z;
    let p = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    r + z * r * (S1 + z * p)
}

/// cos(r) on |r| <= pi/4; the final sum recovers the bits lost in 1 - r^2/2.
#[inline(always)]
fn cos_kernel(r: f64) -> f64 {
    let z = r * r;
    let w = z * z;
    let p = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let one_minus = 1.0 - hz;
    one_minus + (((1.0 - one_minus) - hz) + z * p)
}

/// Sine and cosine of x for |x| <= [`TRIG_MAX_ARG`], at most 2 ulp (1 ulp plus the reduction's
/// rounding, absolute error below 1e-16 near the zeros); NaN or infinity give NaN. No fallback
/// beyond the range (the results are then wrong): for arguments bounded by construction, such
/// as C atan(..) in the Magic Formula. [`sin_cos`] and [`sin_cos4`] check the range.
#[inline(always)]
pub fn sin_cos_small(x: f64) -> (f64, f64) {
    // Reduce |x| and give sin the sign of x: exactly odd, and sin(-0) = -0.
    let ax = x.abs();
    let shifted = ax * std::f64::consts::FRAC_2_PI + ROUNDER;
    let quadrant = shifted.to_bits();
    let n = shifted - ROUNDER;
    let r = (ax - n * PIO2_1) - n * PIO2_1T;
    let (s, c) = (sin_kernel(r), cos_kernel(r));
    let odd = quadrant & 1 != 0;
    let (sin, cos) = (select(odd, c, s), select(odd, s, c));
    // sin is negative in quadrants 2 and 3, cos in quadrants 1 and 2: flip the sign bit.
    let sin_sign = ((quadrant & 2) << 62) ^ (x.to_bits() & SIGN_BIT);
    let cos_sign = (quadrant.wrapping_add(1) & 2) << 62;
    (
        f64::from_bits(sin.to_bits() ^ sin_sign),
        f64::from_bits(cos.to_bits() ^ cos_sign),
    )
}

/// Sine and cosine of four angles, rad. Angles beyond [`TRIG_MAX_ARG`] (or non-finite) go to
/// `std` for all four.
#[inline(always)]
pub fn sin_cos4(x: [f64; 4]) -> ([f64; 4], [f64; 4]) {
    let (mut sin, mut cos) = ([0.0; 4], [0.0; 4]);
    if !x.iter().fold(true, |ok, v| ok & (v.abs() <= TRIG_MAX_ARG)) {
        for k in 0..4 {
            (sin[k], cos[k]) = x[k].sin_cos();
        }
        return (sin, cos);
    }
    // A plain loop rather than `map`, whose closure LLVM does not always inline.
    for k in 0..4 {
        (sin[k], cos[k]) = sin_cos_small(x[k]);
    }
    (sin, cos)
}

/// Largest step |x - base| for which [`SinCos4::near`] uses the angle-addition formulas.
pub(super) const NEAR_STEP: f64 = 1.0 / 64.0;

/// Four angles with their sines and cosines, kept so that those of nearby angles come cheaply.
///
/// The integrator's stages move the road-wheel angle, roll and yaw by rate x dt, a few
/// milliradians: sin(b + d) = sin b cos d + cos b sin d with d that small needs two short
/// polynomials instead of a full reduction and both kernels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct SinCos4 {
    /// The angles, rad.
    pub at: [f64; 4],
    /// Their sines.
    pub sin: [f64; 4],
    /// Their cosines.
    pub cos: [f64; 4],
}

impl SinCos4 {
    /// The sines and cosines of `at`, directly ([`sin_cos4`]).
    #[inline(always)]
    pub(super) fn new(at: [f64; 4]) -> Self {
        let (sin, cos) = sin_cos4(at);
        Self { at, sin, cos }
    }

    /// The sines and cosines of `at`: from these by the angle-addition formulas when every
    /// angle is within [`NEAR_STEP`] of its base, else directly (NaN steps fail the test). The
    /// error is at most 3 ulp of the larger of the result and the step (tested): near a zero
    /// of the sine or cosine the formula's two products cancel, leaving an absolute error of
    /// an ulp of the step, below 4e-18.
    #[inline(always)]
    pub(super) fn near(&self, at: [f64; 4]) -> Self {
        let mut d = [0.0; 4];
        for k in 0..4 {
            d[k] = at[k] - self.at[k];
        }
        if !d.iter().fold(true, |ok, v| ok & (v.abs() <= NEAR_STEP)) {
            return Self::new(at);
        }
        let (mut sin, mut cos) = ([0.0; 4], [0.0; 4]);
        for k in 0..4 {
            // Taylor to d^7 and d^6: the next terms are below 1e-19 for |d| <= 1/64.
            let z = d[k] * d[k];
            let sin_d = d[k] + d[k] * z * (-1.0 / 6.0 + z * (1.0 / 120.0 - z * (1.0 / 5040.0)));
            let cos_d = 1.0 - 0.5 * z + z * z * (1.0 / 24.0 - z * (1.0 / 720.0));
            sin[k] = self.sin[k] * cos_d + self.cos[k] * sin_d;
            cos[k] = self.cos[k] * cos_d - self.sin[k] * sin_d;
        }
        Self { at, sin, cos }
    }
}

/// Sine and cosine of one angle, rad (at most 2 ulp; `std` beyond [`TRIG_MAX_ARG`]).
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() <= TRIG_MAX_ARG {
        sin_cos_small(x)
    } else {
        (x.sin(), x.cos())
    }
}

/// Tangent, as sine over cosine: at most 4 ulp.
#[inline]
pub fn tan(x: f64) -> f64 {
    let (s, c) = sin_cos(x);
    s / c
}

/// e^x, at most 2 ulp for |x| <= [`EXP_MAX_ARG`] (fdlibm's kernel); saturates beyond: 0 below
/// -700 (std gives at most 1e-304 there) and infinity above 700 (std: above 709.78). NaN gives
/// NaN.
#[inline(always)]
pub fn exp_saturating(x: f64) -> f64 {
    let y = exp_reduced(x.clamp(-EXP_MAX_ARG, EXP_MAX_ARG));
    select(
        x < -EXP_MAX_ARG,
        0.0,
        select(x > EXP_MAX_ARG, f64::INFINITY, y),
    )
}

/// e^x for |x| <= [`EXP_MAX_ARG`].
#[inline(always)]
fn exp_reduced(x: f64) -> f64 {
    let shifted = x * INV_LN2 + ROUNDER;
    let k = shifted - ROUNDER;
    let n = (shifted.to_bits() as i64).wrapping_sub(ROUNDER.to_bits() as i64);
    let hi = x - k * LN2_HI;
    let lo = k * LN2_LO;
    let r = hi - lo;
    let rr = r * r;
    let c = r - rr * (E1 + rr * (E2 + rr * (E3 + rr * (E4 + rr * E5))));
    let y = 1.0 + (r * c / (2.0 - c) - lo + hi);
    // 2^n built from its exponent bits; n is within +-1010 on the fast range.
    let scale = f64::from_bits((n.wrapping_add(1023) as u64) << 52);
    y * scale
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sin(x: f64) -> f64 {
        sin_cos(x).0
    }

    fn exp(x: f64) -> f64 {
        exp_saturating(x)
    }

    /// |a - b| in units in the last place of the reference b (the gap from |b| to the next
    /// double up); 0 for equal.
    fn ulps(a: f64, b: f64) -> f64 {
        if a == b {
            return 0.0;
        }
        let m = b.abs().max(f64::MIN_POSITIVE);
        (a - b).abs() / (m.next_up() - m)
    }

    /// A dense, deterministic grid over [lo, hi] with a pseudo-random jitter (so that it is not
    /// aligned with any reduction boundary), plus the boundaries themselves.
    fn grid(lo: f64, hi: f64, n: usize) -> impl Iterator<Item = f64> {
        let mut seed: u64 = 0x9e37_79b9_7f4a_7c15;
        (0..=n).map(move |k| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            let jitter = (seed >> 11) as f64 / (1u64 << 53) as f64;
            let t = (k as f64 + if k == n { 0.0 } else { jitter }) / n as f64;
            lo + (hi - lo) * t
        })
    }

    fn max_ulps(xs: impl Iterator<Item = f64>, f: impl Fn(f64) -> (f64, f64)) -> (f64, f64) {
        xs.map(|x| {
            let (got, want) = f(x);
            (ulps(got, want), x)
        })
        .fold((0.0, 0.0), |m, e| if e.0 > m.0 { e } else { m })
    }

    #[test]
    fn atan_is_within_2_ulp_of_std() {
        for (lo, hi) in [(-1e-6, 1e-6), (-3.0, 3.0), (-100.0, 100.0), (-1e8, 1e8)] {
            let (e, at) = max_ulps(grid(lo, hi, 400_000), |x| (atan(x), x.atan()));
            assert!(e <= 2.0, "atan: {e} ulp at {at} in [{lo}, {hi}]");
        }
        // Exact at the reduction thresholds, both sides.
        for t in [TAN_PI_8, TAN_3PI_8, 1.0] {
            for x in [t.next_down(), t, t.next_up()] {
                assert!(ulps(atan(x), x.atan()) <= 2.0, "{x}");
            }
        }
        assert_eq!(atan(0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(atan(-0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!(atan(f64::INFINITY), PIO2_HI);
        assert_eq!(atan(f64::NEG_INFINITY), -PIO2_HI);
        assert!(atan(f64::NAN).is_nan());
        for x in grid(0.0, 50.0, 10_000) {
            assert_eq!(atan(-x), -atan(x), "odd at {x}");
        }
    }

    #[test]
    fn atan2_is_within_2_ulp_of_std_in_every_quadrant() {
        let mut worst = (0.0, 0.0, 0.0);
        for angle in grid(-0.99999 * PI_HI, 0.99999 * PI_HI, 200_000) {
            for radius in [1e-3, 1.0, 30.0] {
                let (y, x) = (radius * angle.sin(), radius * angle.cos());
                let e = ulps(atan2(y, x), y.atan2(x));
                if e > worst.0 {
                    worst = (e, y, x);
                }
            }
        }
        assert!(
            worst.0 <= 2.0,
            "atan2: {} ulp at ({}, {})",
            worst.0,
            worst.1,
            worst.2
        );
        // The slip-angle case: forward speed with a small lateral part.
        let (e, at) = max_ulps(grid(-5.0, 5.0, 200_000), |vy| {
            (atan2(vy, 20.0), vy.atan2(20.0))
        });
        assert!(e <= 2.0, "{e} ulp at vy = {at}");
        for (y, x) in [
            (0.0, 1.0),
            (-0.0, 1.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (0.0, 0.0),
            (-0.0, 0.0),
            (0.0, -0.0),
            (-0.0, -0.0),
            (1.0, 0.0),
            (-1.0, 0.0),
            (1.0, f64::INFINITY),
            (1.0, f64::NEG_INFINITY),
            (f64::INFINITY, 1.0),
        ] {
            let (got, want) = (atan2(y, x), y.atan2(x));
            assert!(
                got.to_bits() == want.to_bits() || ulps(got, want) <= 1.0,
                "atan2({y}, {x}) = {got}, std {want}"
            );
        }
        assert!(atan2(f64::NAN, 1.0).is_nan() && atan2(1.0, f64::NAN).is_nan());
    }

    #[test]
    fn sin_and_cos_are_within_2_ulp_of_std() {
        // Relative error away from the zeros; near a zero of sin or cos the error is absolute
        // (below 1e-16), which is what the Magic Formula's D sin(..) needs.
        let mut worst = (0.0f64, 0.0);
        for x in grid(-20.0, 20.0, 1_000_000).chain(grid(-1e6, 1e6, 100_000)) {
            let (s, c) = sin_cos(x);
            for (got, want) in [(s, x.sin()), (c, x.cos())] {
                let e = if want.abs() > 1e-3 {
                    ulps(got, want)
                } else {
                    (got - want).abs() / f64::EPSILON
                };
                if e > worst.0 {
                    worst = (e, x);
                }
            }
        }
        assert!(worst.0 <= 2.0, "sin/cos: {} ulp at {}", worst.0, worst.1);
        let (e, at) = max_ulps(grid(-1e-5, 1e-5, 100_000), |x| (sin(x), x.sin()));
        assert!(e <= 1.0, "small sin: {e} ulp at {at}");
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        assert_eq!(sin(-0.0).to_bits(), (-0.0f64).to_bits());
        for x in grid(0.0, 10.0, 10_000) {
            assert_eq!(sin(-x), -sin(x), "odd at {x}");
        }
        assert!(sin(f64::NAN).is_nan() && sin(f64::INFINITY).is_nan());
        assert!(sin_cos4([f64::INFINITY, 0.0, 1.0, 2.0]).0[0].is_nan());
        assert_eq!(sin(1e300), 1e300f64.sin(), "beyond the range: std");
        assert_eq!(sin_cos4([1e300, 0.0, 1.0, 2.0]).0[0], 1e300f64.sin());
    }

    #[test]
    fn bounded_sine_is_within_3_ulp_of_std() {
        let m = SIN_BOUNDED_MAX_ARG;
        let mut worst = (0.0f64, 0.0);
        for x in grid(-m, m, 2_000_000) {
            let (got, want) = (sin_bounded(x), x.sin());
            let e = if want.abs() > 1e-3 {
                ulps(got, want)
            } else {
                (got - want).abs() / f64::EPSILON
            };
            if e > worst.0 {
                worst = (e, x);
            }
        }
        assert!(
            worst.0 <= 3.0,
            "sin_bounded: {} ulp at {}",
            worst.0,
            worst.1
        );
        let pi = std::f64::consts::PI;
        for x in [
            0.0,
            1e-300,
            1e-8,
            PIO2_HI,
            pi.next_down(),
            pi,
            pi.next_up(),
            m,
        ] {
            let (got, want) = (sin_bounded(x), x.sin());
            assert!(
                (got - want).abs() <= 2.0 * f64::EPSILON * want.abs().max(1e-16),
                "{x}"
            );
            assert_eq!(sin_bounded(-x), -got);
        }
        assert_eq!(sin_bounded(-0.0).to_bits(), (-0.0f64).to_bits());
        assert!(sin_bounded(f64::NAN).is_nan());
    }

    #[test]
    fn nearby_angles_by_addition_are_within_3_ulp_of_result_or_step() {
        let mut worst = (0.0f64, 0.0, 0.0);
        for base in grid(-40.0, 40.0, 20_000) {
            let b = SinCos4::new([base; 4]);
            for step in [1e-9, -3e-6, 1e-4, -2e-3, 0.01, -NEAR_STEP] {
                let x = base + step;
                let n = b.near([x; 4]);
                for (got, want) in [(n.sin[0], x.sin()), (n.cos[0], x.cos())] {
                    // Relative to the result, or to the step where the two products of the
                    // formula cancel (near a zero): there the error is absolute, below 1e-17.
                    let e = (got - want).abs() / (f64::EPSILON * want.abs().max(step.abs()));
                    if e > worst.0 {
                        worst = (e, base, step);
                    }
                }
            }
        }
        assert!(
            worst.0 <= 3.0,
            "{} ulp at {} + {}",
            worst.0,
            worst.1,
            worst.2
        );
        // No step: the base itself, bit for bit; a long step: computed directly.
        let b = SinCos4::new([0.3, -1.2, 7.0, 0.0]);
        assert_eq!(b.near(b.at), b);
        let far = [0.3 + 0.1, -1.2, 7.0, 0.0];
        assert_eq!(b.near(far), SinCos4::new(far));
        assert!(b.near([f64::NAN, 0.0, 0.0, 0.0]).sin[0].is_nan());
    }

    #[test]
    fn tan_is_within_4_ulp_of_std_up_to_the_bar_clamp() {
        let (e, at) = max_ulps(
            grid(-0.99999 * PIO2_HI, 0.99999 * PIO2_HI, 1_000_000),
            |x| (tan(x), x.tan()),
        );
        assert!(e <= 4.0, "tan: {e} ulp at {at}");
    }

    #[test]
    fn exp_is_within_2_ulp_of_std() {
        for (lo, hi) in [(-1.0, 1.0), (-5.0, 0.0), (-700.0, 700.0)] {
            let (e, at) = max_ulps(grid(lo, hi, 1_000_000), |x| (exp(x), x.exp()));
            assert!(e <= 2.0, "exp: {e} ulp at {at}");
        }
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(-800.0), 0.0);
        assert_eq!(exp(800.0), f64::INFINITY);
        assert!(exp(f64::NAN).is_nan());
    }

    #[test]
    fn the_array_form_equals_the_lane_function_bit_for_bit() {
        let xs: Vec<f64> = grid(-30.0, 30.0, 4_003).collect();
        for w in xs.chunks_exact(4) {
            let x = [w[0], w[1], w[2], w[3]];
            let (s, c) = sin_cos4(x);
            for k in 0..4 {
                assert_eq!(s[k].to_bits(), sin_cos_small(x[k]).0.to_bits());
                assert_eq!(c[k].to_bits(), sin_cos_small(x[k]).1.to_bits());
            }
        }
    }
}
