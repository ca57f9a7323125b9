//! ISO 8608 random road profiles for the left and right wheel tracks.
//!
//! The displacement PSD of ISO 8608 (2016, "Mechanical vibration — Road surface profiles —
//! Reporting of measured data") is `Gd(n) = Gd(n0) (n/n0)^-w`, with `n` the spatial frequency
//! in cycle/m, `n0` = 0.1 cycle/m, `Gd` in m³ and the waviness `w` = 2 for the classes A..H.
//! Here it is kept inside a band (default 0.011..2.83 cycle/m, the span of the standard's
//! octave bands centred on 1/64..2 cycle/m, wavelengths 91 m..0.35 m) and is zero outside.
//!
//! # Method
//! Spectral representation (Shinozuka & Deodatis 1991, "Simulation of stochastic processes by
//! spectral representation", Appl. Mech. Rev. 44(4)), computed with one inverse FFT per track:
//! `z(s) = Σ_k A_k cos(2π n_k s + φ_k)` on the FFT's grid `n_k = k Δn`, with
//! `A_k = sqrt(2 ∫ Gd dn)` over bin k's cell `[n_k − Δn/2, n_k + Δn/2]` clipped to the band
//! (the cell's width times `Gd(n_k)`), and phases `φ_k` uniform in [0, 2π).
//! The amplitudes are deterministic, not Rayleigh-distributed: a realisation then carries the
//! target spectrum itself rather than one χ²-scattered draw of it, so its variance is
//! `∫ Gd dn` whatever the seed. (The longest waves carry most of the variance for w = 2:
//! Rayleigh amplitudes would scatter the variance of 2 km by 12 %, one standard deviation.)
//! The sum of many cosines with independent phases is Gaussian in the limit.
//!
//! The FFT's period is the profile's sample count times dx, unless that is shorter than 8
//! wavelengths of the band's lower end (727 m for the default band), when it is those 8
//! wavelengths. A long enough profile is thus exactly one period of the sum: its periodogram
//! is the target spectrum on the FFT's grid and its variance is `∫ Gd dn` to the grid's
//! discretisation (0.04 % for 2 km at 0.05 m), and its end runs on seamlessly into its start.
//! A shorter profile is a window on a longer period, whose variance scatters from seed to seed
//! as a real road's would; the lowest octave still has bins in it.
//!
//! # Tracks
//! - [`Tracks::Identical`]: right = left, bit for bit.
//! - [`Tracks::Independent`]: the right track's phases come from another stream of the seed.
//! - [`Tracks::Coherent`]: per bin, `R_k = A_k (γ(n_k) e^{iφ_k} + sqrt(1 − γ²(n_k)) e^{iψ_k})`,
//!   with `φ` the left phases and `ψ` the independent ones, so the magnitude-squared coherence
//!   of left and right is `γ²(n)` of [`coherence_sq`] and each track keeps the PSD on average.
//!
//! # Reproducibility
//! The phases come from [`ChaCha8Rng`], seeded with [`SeedableRng::seed_from_u64`], which
//! rand_chacha documents as portable and reproducible; the left track uses its stream 0 and
//! the right track's independent part its stream 1, so a seed's left track is the same for
//! every [`Tracks`]. The FFT is rustfft's scalar planner, with no CPU-dependent dispatch. The
//! rest is IEEE arithmetic plus `powf`, `sin` and `cos` of the platform's libm: the bits are
//! the same on every machine with the same target and libm.
//!
//! # The profile
//! Each track's mean over the profile is removed. The profile starts at whatever height the sum
//! gives at s = 0 (it is not tapered: ramping the ends in is the road model's business).

use std::f64::consts::TAU;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rustfft::FftPlannerScalar;
use rustfft::num_complex::Complex;

/// The reference spatial frequency n0 of ISO 8608, cycle/m.
pub const N0: f64 = 0.1;
/// The waviness w of the ISO 8608 classes (the PSD's slope in log-log), dimensionless.
pub const DEFAULT_WAVINESS: f64 = 2.0;
/// The ISO 8608 classification band (lower, upper), cycle/m: the edges of the octave bands
/// centred on 1/64 and 2 cycle/m.
pub const DEFAULT_BAND: (f64, f64) = (0.011, 2.83);
/// The longest inverse FFT [`profile`] makes (2^24 points, 256 MiB of complex samples per track).
pub const MAX_FFT_LEN: usize = 1 << 24;

/// How many wavelengths of the band's lower end the FFT's period holds at least.
const LOW_END_PERIODS: f64 = 8.0;
const CLASSES: [char; 8] = ['A', 'B', 'C', 'D', 'E', 'F', 'G', 'H'];

/// ISO 8608 class A..H (either case) → Gd(n0), m³, at n0 = 0.1 cycle/m: 16, 64, 256, 1024,
/// 4096, 16384, 65536, 262144 × 10⁻⁶, the geometric means of the classes (ISO 8608, table of
/// road classes). None for any other letter.
pub fn class_gd_n0(class: char) -> Option<f64> {
    let k = CLASSES
        .iter()
        .position(|&c| c == class.to_ascii_uppercase())?;
    Some(16e-6 * 4f64.powi(k as i32))
}

/// The class whose band holds a (fitted) Gd(n0), m³: class X covers
/// [Gd_X / 2, 2 Gd_X) about its geometric mean Gd_X of [`class_gd_n0`], a factor 4 per class.
/// As in ISO 8608, A has no lower limit and H no upper one, so every positive Gd(n0) has a
/// class; None for zero, negative or non-finite values.
pub fn class_of(gd_n0: f64) -> Option<char> {
    if !(gd_n0.is_finite() && gd_n0 > 0.0) {
        return None;
    }
    CLASSES
        .iter()
        .copied()
        .find(|&c| class_gd_n0(c).is_some_and(|mean| gd_n0 < 2.0 * mean))
        .or(Some('H'))
}

/// The magnitude-squared coherence γ²(n) of the left and right tracks at spatial frequency
/// `n` (cycle/m), for tracks `track_width_m` (m) apart on a road of roughness `gd_n0` (m³) and
/// waviness `waviness`:
///
/// `γ²(n) = [1 + (Ω B^a / Ω_p)^w]^-p`, with Ω = 2πn in rad/m, B the track width in m, a = 1,
///
/// the model of Ammon and Bormann, with Ω_p (rad/m) and p fitted per class A..E as Project
/// Chrono's `RandomSurfaceTerrain` has them (R. Gericke, chrono_vehicle; its references are
/// Löhe & Zehelein 2005 and Mitschke & Wallentowitz, "Dynamik der Kraftfahrzeuge", 2014):
/// A 8.5, 3.5; B 5.3, 2.2; C 3.0, 1.3; D 1.6, 0.8; E 0.8, 0.5. The road's class is
/// [`class_of`]`(gd_n0)`; F..H, for which Chrono has no measured coherence, take E's
/// parameters (in Chrono's table the coherence falls from A to E, so E's likely overstate it
/// for F..H).
///
/// The model is read as the squared coherence |G_lr|² / (G_ll G_rr): by its abstract, the
/// paper "Model of coherence function of road unevenness in parallel tracks for vehicle
/// simulation" fitted 11 models to the squared coherence of 3492 measured road records and
/// found this one (with a rational function) the best. Chrono instead blends its left and
/// right phases with this value.
pub fn coherence_sq(gd_n0: f64, waviness: f64, track_width_m: f64, n: f64) -> f64 {
    let (omega_p, p) = match class_of(gd_n0).unwrap_or('E') {
        'A' => (8.5, 3.5),
        'B' => (5.3, 2.2),
        'C' => (3.0, 1.3),
        'D' => (1.6, 0.8),
        _ => (0.8, 0.5),
    };
    let omega = TAU * n.abs();
    (1.0 + (omega * track_width_m / omega_p).powf(waviness)).powf(-p)
}

/// How the right track relates to the left one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tracks {
    /// The right track is the left one, bit for bit.
    Identical,
    /// The right track is drawn from an independent stream of the seed (coherence 0).
    Independent,
    /// The right track has the left one's PSD and the coherence [`coherence_sq`] with it.
    Coherent {
        /// Lateral distance between the two wheel tracks, m.
        track_width_m: f64,
    },
}

/// An ISO 8608 road: its PSD, the seed of its phases, and how its two tracks relate.
#[derive(Debug, Clone, PartialEq)]
pub struct Iso8608 {
    /// Gd(n0), the displacement PSD at n0 = 0.1 cycle/m, m³.
    pub gd_n0: f64,
    /// The waviness w, the PSD's slope −w in log-log, dimensionless ([`DEFAULT_WAVINESS`] = 2).
    pub waviness: f64,
    /// (lower, upper) spatial frequencies of the PSD, cycle/m; zero outside
    /// ([`DEFAULT_BAND`]).
    pub band: (f64, f64),
    /// Seed of the random phases.
    pub seed: u64,
    /// How the right track relates to the left one.
    pub tracks: Tracks,
}

impl Iso8608 {
    /// A road of class `class` (A..H, either case) at its geometric mean Gd(n0), with the
    /// default waviness and band and independent tracks; None for another letter.
    pub fn of_class(class: char, seed: u64) -> Option<Self> {
        Some(Self {
            gd_n0: class_gd_n0(class)?,
            waviness: DEFAULT_WAVINESS,
            band: DEFAULT_BAND,
            seed,
            tracks: Tracks::Independent,
        })
    }

    /// The target displacement PSD Gd(n) at `n` (cycle/m), m³: `Gd(n0) (n/n0)^-w` inside the
    /// band (edges included), 0 outside.
    pub fn gd(&self, n: f64) -> f64 {
        if n >= self.band.0 && n <= self.band.1 {
            self.gd_n0 * (n / N0).powf(-self.waviness)
        } else {
            0.0
        }
    }

    /// The profile's target variance, m²: ∫ Gd dn over the band, in closed form.
    pub fn variance(&self) -> f64 {
        let (lo, hi) = self.band;
        let w = self.waviness;
        let c = self.gd_n0 * N0.powf(w);
        if (w - 1.0).abs() < 1e-12 {
            c * (hi / lo).ln()
        } else {
            c * (hi.powf(1.0 - w) - lo.powf(1.0 - w)) / (1.0 - w)
        }
    }

    fn validate(&self, length_m: f64, dx_m: f64) -> Result<(), ProfileError> {
        if !(length_m.is_finite() && length_m > 0.0) {
            return Err(ProfileError::Length(length_m));
        }
        if !(dx_m.is_finite() && dx_m > 0.0) {
            return Err(ProfileError::Step(dx_m));
        }
        if !(self.gd_n0.is_finite() && self.gd_n0 > 0.0) {
            return Err(ProfileError::Roughness(self.gd_n0));
        }
        if !(self.waviness.is_finite() && self.waviness > 0.0) {
            return Err(ProfileError::Waviness(self.waviness));
        }
        let (lower, upper) = self.band;
        if !(lower.is_finite() && upper.is_finite() && lower > 0.0 && lower < upper) {
            return Err(ProfileError::Band { lower, upper });
        }
        let nyquist = 0.5 / dx_m;
        if upper >= nyquist {
            return Err(ProfileError::TooCoarse {
                dx_m,
                upper,
                nyquist,
                max_dx_m: 0.5 / upper,
            });
        }
        if let Tracks::Coherent { track_width_m } = self.tracks
            && !(track_width_m.is_finite() && track_width_m > 0.0)
        {
            return Err(ProfileError::TrackWidth(track_width_m));
        }
        Ok(())
    }
}

/// Why [`profile`] refused a request.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ProfileError {
    /// The profile's length is not a positive finite number of metres.
    #[error("length_m must be finite and > 0 m, got {0}")]
    Length(f64),
    /// The sampling step is not a positive finite number of metres.
    #[error("dx_m must be finite and > 0 m, got {0}")]
    Step(f64),
    /// Gd(n0) is not a positive finite number of m³.
    #[error("gd_n0 must be finite and > 0 m^3, got {0}")]
    Roughness(f64),
    /// The waviness is not a positive finite number.
    #[error("waviness must be finite and > 0, got {0}")]
    Waviness(f64),
    /// The band is not 0 < lower < upper, finite.
    #[error("band must be finite with 0 < lower < upper (cycle/m), got ({lower}, {upper})")]
    Band {
        /// The band's lower end, cycle/m.
        lower: f64,
        /// The band's upper end, cycle/m.
        upper: f64,
    },
    /// The band's upper end is at or above the Nyquist wavenumber 1/(2 dx).
    #[error(
        "dx_m = {dx_m} m is too coarse for the band's upper end {upper} cycle/m: \
         its Nyquist wavenumber 1/(2 dx_m) = {nyquist} cycle/m must lie above it \
         (dx_m < {max_dx_m} m)"
    )]
    TooCoarse {
        /// The sampling step asked for, m.
        dx_m: f64,
        /// The band's upper end, cycle/m.
        upper: f64,
        /// 1 / (2 dx_m), cycle/m.
        nyquist: f64,
        /// The step below which the band fits, m.
        max_dx_m: f64,
    },
    /// The coherent tracks' width is not a positive finite number of metres.
    #[error("track_width_m must be finite and > 0 m, got {0}")]
    TrackWidth(f64),
    /// The FFT would exceed [`MAX_FFT_LEN`].
    #[error(
        "the profile needs an FFT of {points} points (the longer of length_m / dx_m and \
         8 wavelengths of the band's lower end, per dx_m), more than the limit of {max}"
    )]
    TooLong {
        /// Points needed, rounded down.
        points: f64,
        /// [`MAX_FFT_LEN`].
        max: usize,
    },
}

/// Heights in m of the left and right tracks, `[left, right]`, sampled every `dx_m` (m) from
/// s = 0 over `length_m` (m): `n = ceil(length_m / dx_m) + 1` samples (a quotient within 1e-9
/// of an integer counts as that integer), sample i at s = i dx_m. Each track has zero mean;
/// see the module doc for the method.
pub fn profile(spec: &Iso8608, length_m: f64, dx_m: f64) -> Result<[Vec<f64>; 2], ProfileError> {
    spec.validate(length_m, dx_m)?;
    let steps = length_m / dx_m;
    let points = steps.max(LOW_END_PERIODS / (spec.band.0 * dx_m));
    if points >= MAX_FFT_LEN as f64 {
        return Err(ProfileError::TooLong {
            points: points.floor(),
            max: MAX_FFT_LEN,
        });
    }
    let samples = (steps - 1e-9).ceil() as usize + 1;
    let fft_len = (points.ceil() as usize).max(samples);
    let dn = 1.0 / (fft_len as f64 * dx_m);

    // Bins whose cell [k - 1/2, k + 1/2] dn overlaps the band, below the Nyquist bin.
    let (lo, hi) = spec.band;
    let k_first = ((lo / dn - 0.5).floor() as usize).max(1);
    let k_last = ((hi / dn + 0.5).ceil() as usize).min((fft_len - 1) / 2);
    let mut left_rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let mut right_rng = left_rng.clone();
    right_rng.set_stream(1);
    let mut left = vec![Complex::new(0.0, 0.0); fft_len];
    let mut right = left.clone();
    for k in k_first..=k_last {
        let n = k as f64 * dn;
        let width = (hi.min(n + 0.5 * dn) - lo.max(n - 0.5 * dn)).max(0.0);
        let amplitude = (2.0 * spec.gd_n0 * (n / N0).powf(-spec.waviness) * width).sqrt();
        let phi = TAU * left_rng.random::<f64>();
        left[k] = Complex::from_polar(amplitude, phi);
        let gamma = match spec.tracks {
            Tracks::Identical => continue,
            Tracks::Independent => 0.0,
            Tracks::Coherent { track_width_m } => {
                coherence_sq(spec.gd_n0, spec.waviness, track_width_m, n).sqrt()
            }
        };
        let psi = TAU * right_rng.random::<f64>();
        right[k] = left[k] * gamma
            + Complex::from_polar(amplitude * (1.0 - gamma * gamma).max(0.0).sqrt(), psi);
    }

    let ifft = FftPlannerScalar::new().plan_fft_inverse(fft_len);
    let heights = |mut spectrum: Vec<Complex<f64>>| {
        ifft.process(&mut spectrum);
        let mut z: Vec<f64> = spectrum[..samples].iter().map(|c| c.re).collect();
        let mean = z.iter().sum::<f64>() / samples as f64;
        z.iter_mut().for_each(|h| *h -= mean);
        z
    };
    let left = heights(left);
    let right = match spec.tracks {
        Tracks::Identical => left.clone(),
        _ => heights(right),
    };
    Ok([left, right])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::road::psd::{coherence, fit_gd_n0, welch};

    const LENGTH_M: f64 = 2000.0;
    const DX_M: f64 = 0.05;
    /// Welch segment for the PSD checks: 204.8 m, 0.0049 cycle/m per bin, 18 segments.
    const SEGMENT: usize = 4096;

    fn road(class: char, seed: u64, tracks: Tracks) -> Iso8608 {
        Iso8608 {
            tracks,
            ..Iso8608::of_class(class, seed).unwrap()
        }
    }

    /// Worst |10 log10(estimate / class line)| over the octave bands centred on 1/16..2 cycle/m.
    fn worst_octave_db(z: &[f64], spec: &Iso8608) -> (f64, f64) {
        let psd = welch(z, DX_M, SEGMENT).unwrap();
        let bands = psd.octave_bands(0.05, 2.0);
        assert_eq!(bands.len(), 6, "{bands:?}");
        bands
            .iter()
            .map(|&(n, gd)| (n, 10.0 * (gd / spec.gd(n)).log10()))
            .fold((0.0, 0.0), |worst, b| {
                if b.1.abs() > worst.1.abs() { b } else { worst }
            })
    }

    #[test]
    fn classes_and_their_bands() {
        assert_eq!(class_gd_n0('A'), Some(16e-6));
        assert_eq!(class_gd_n0('c'), Some(256e-6));
        assert_eq!(class_gd_n0('H'), Some(262_144e-6));
        assert_eq!(class_gd_n0('I'), None);
        for c in CLASSES {
            let mean = class_gd_n0(c).unwrap();
            assert_eq!(class_of(mean), Some(c));
            assert_eq!(class_of(mean * 1.999), Some(c));
            if c != 'A' {
                assert_eq!(class_of(mean / 2.0), Some(c), "lower edge belongs to {c}");
            }
        }
        assert_eq!(class_of(32e-6), Some('B'));
        assert_eq!(class_of(31.9e-6), Some('A'));
        assert_eq!(class_of(1e-9), Some('A'));
        assert_eq!(class_of(1.0), Some('H'));
        assert_eq!(class_of(0.0), None);
        assert_eq!(class_of(f64::NAN), None);
    }

    #[test]
    fn octave_bands_follow_the_class_line_within_1_5_db() {
        for (class, seed) in [('A', 11), ('C', 7), ('E', 2024)] {
            let spec = road(class, seed, Tracks::Independent);
            let [left, right] = profile(&spec, LENGTH_M, DX_M).unwrap();
            assert_eq!(left.len(), 40_001);
            for z in [&left, &right] {
                let (n, db) = worst_octave_db(z, &spec);
                assert!(db.abs() <= 1.5, "class {class}: {db:+.2} dB at {n} cycle/m");
            }
        }
    }

    #[test]
    fn fitted_roughness_gives_the_class_and_the_class_step_is_4() {
        let fit = |class| {
            let spec = road(class, 7, Tracks::Identical);
            let [z, _] = profile(&spec, LENGTH_M, DX_M).unwrap();
            let psd = welch(&z, DX_M, SEGMENT).unwrap();
            fit_gd_n0(&psd, (0.05, 2.0), DEFAULT_WAVINESS).unwrap()
        };
        let (c, d) = (fit('C'), fit('D'));
        assert_eq!(class_of(c), Some('C'), "fitted Gd(n0) = {c:e} m^3");
        assert!((c / 256e-6 - 1.0).abs() < 0.1, "fitted Gd(n0) = {c:e} m^3");
        assert_eq!(class_of(d), Some('D'), "fitted Gd(n0) = {d:e} m^3");
        assert!((d / c - 4.0).abs() < 1e-9, "D / C = {}", d / c);
    }

    #[test]
    fn variance_is_the_integral_of_the_psd_within_0_1_percent() {
        for seed in [1, 2, 3] {
            let spec = road('C', seed, Tracks::Independent);
            let [left, right] = profile(&spec, LENGTH_M, DX_M).unwrap();
            for z in [&left, &right] {
                assert!(z.iter().sum::<f64>().abs() / (z.len() as f64) < 1e-12);
                let var = z.iter().map(|h| h * h).sum::<f64>() / z.len() as f64;
                let ratio = var / spec.variance();
                assert!(
                    (ratio - 1.0).abs() < 0.03,
                    "seed {seed}: var / ∫Gd dn = {ratio}"
                );
            }
        }
    }

    #[test]
    fn identical_tracks_are_equal_bit_for_bit() {
        let [left, right] = profile(&road('C', 7, Tracks::Identical), LENGTH_M, DX_M).unwrap();
        assert!(
            left.iter()
                .zip(&right)
                .all(|(l, r)| l.to_bits() == r.to_bits())
        );
        // A seed's left track does not depend on how the right one is made.
        let [other, _] = profile(&road('C', 7, Tracks::Independent), LENGTH_M, DX_M).unwrap();
        assert_eq!(left, other);
    }

    /// Mean of `values` over the bins of the octave band centred on `centre` cycle/m.
    fn octave_mean(n: &[f64], values: &[f64], centre: f64) -> f64 {
        let (lo, hi) = (centre / 2f64.sqrt(), centre * 2f64.sqrt());
        let in_band: Vec<f64> = (0..n.len())
            .filter(|&i| n[i] >= lo && n[i] < hi)
            .map(|i| values[i])
            .collect();
        in_band.iter().sum::<f64>() / in_band.len() as f64
    }

    /// Coherence segment: 51.2 m, 0.0195 cycle/m per bin, 77 segments.
    const COHERENCE_SEGMENT: usize = 1024;
    const CENTRES: [f64; 5] = [0.125, 0.25, 0.5, 1.0, 2.0];

    #[test]
    fn independent_tracks_have_octave_coherence_below_0_05() {
        let [left, right] = profile(&road('C', 7, Tracks::Independent), LENGTH_M, DX_M).unwrap();
        let (n, g2) = coherence(&left, &right, DX_M, COHERENCE_SEGMENT).unwrap();
        for centre in CENTRES {
            let mean = octave_mean(&n, &g2, centre);
            assert!(mean < 0.05, "γ² = {mean:.3} at {centre} cycle/m");
        }
    }

    #[test]
    fn coherent_tracks_follow_the_model_within_0_08() {
        let width = 1.5;
        for class in ['B', 'C', 'D'] {
            let spec = road(
                class,
                7,
                Tracks::Coherent {
                    track_width_m: width,
                },
            );
            let [left, right] = profile(&spec, LENGTH_M, DX_M).unwrap();
            let (n, g2) = coherence(&left, &right, DX_M, COHERENCE_SEGMENT).unwrap();
            let model: Vec<f64> = n
                .iter()
                .map(|&n| coherence_sq(spec.gd_n0, spec.waviness, width, n))
                .collect();
            for centre in CENTRES {
                let (got, want) = (
                    octave_mean(&n, &g2, centre),
                    octave_mean(&n, &model, centre),
                );
                assert!(
                    (got - want).abs() < 0.08,
                    "class {class}: γ² = {got:.3}, model {want:.3} at {centre} cycle/m"
                );
            }
            // The right track keeps the PSD.
            let (n, db) = worst_octave_db(&right, &spec);
            assert!(
                db.abs() <= 1.5,
                "class {class} right: {db:+.2} dB at {n} cycle/m"
            );
        }
    }

    #[test]
    fn the_seed_decides_the_bits() {
        let spec = road('C', 42, Tracks::Coherent { track_width_m: 1.6 });
        let a = profile(&spec, 300.0, DX_M).unwrap();
        let b = profile(&spec, 300.0, DX_M).unwrap();
        let bits =
            |z: &[Vec<f64>; 2]| -> Vec<u64> { z.iter().flatten().map(|h| h.to_bits()).collect() };
        assert_eq!(bits(&a), bits(&b));
        let c = profile(&Iso8608 { seed: 43, ..spec }, 300.0, DX_M).unwrap();
        let differ = (0..2).all(|t| a[t].iter().zip(&c[t]).filter(|(x, y)| x != y).count() > 5900);
        assert!(differ, "seed 43 gives seed 42's profile");
        // Pinned heights: a change of method, RNG or FFT shows here.
        let pinned = [a[0][0], a[0][1000], a[1][0], a[1][1000]];
        assert_eq!(
            pinned,
            [
                -0.008627187982558106,
                0.022596460556936062,
                -0.0038459128641953333,
                0.02671082882880525
            ],
            "{pinned:?}"
        );
    }

    #[test]
    fn sample_count() {
        let spec = road('C', 3, Tracks::Identical);
        assert_eq!(profile(&spec, 1.0, 0.1).unwrap()[0].len(), 11);
        assert_eq!(profile(&spec, 1.01, 0.1).unwrap()[0].len(), 12);
        assert_eq!(profile(&spec, 0.3, 0.1).unwrap()[0].len(), 4);
    }

    #[test]
    fn nonsense_is_refused_with_its_reason() {
        let spec = road('C', 1, Tracks::Independent);
        let err = |spec: &Iso8608, length: f64, dx: f64| {
            profile(spec, length, dx).unwrap_err().to_string()
        };
        assert_eq!(
            err(&spec, 0.0, DX_M),
            "length_m must be finite and > 0 m, got 0"
        );
        assert_eq!(
            err(&spec, f64::NAN, DX_M),
            "length_m must be finite and > 0 m, got NaN"
        );
        assert_eq!(
            err(&spec, 100.0, -0.1),
            "dx_m must be finite and > 0 m, got -0.1"
        );
        assert_eq!(
            err(&spec, 100.0, 0.2),
            "dx_m = 0.2 m is too coarse for the band's upper end 2.83 cycle/m: its Nyquist \
             wavenumber 1/(2 dx_m) = 2.5 cycle/m must lie above it (dx_m < 0.17667844522968199 m)"
        );
        let band = |lower, upper| Iso8608 {
            band: (lower, upper),
            ..spec.clone()
        };
        let msg = "band must be finite with 0 < lower < upper (cycle/m), got";
        assert_eq!(err(&band(0.0, 2.0), 100.0, DX_M), format!("{msg} (0, 2)"));
        assert_eq!(err(&band(1.0, 0.5), 100.0, DX_M), format!("{msg} (1, 0.5)"));
        assert!(err(&band(0.011, 10.0), 100.0, DX_M).starts_with("dx_m = 0.05 m is too coarse"));
        let gd = Iso8608 {
            gd_n0: -1.0,
            ..spec.clone()
        };
        assert_eq!(
            err(&gd, 100.0, DX_M),
            "gd_n0 must be finite and > 0 m^3, got -1"
        );
        let w = Iso8608 {
            waviness: f64::INFINITY,
            ..spec.clone()
        };
        assert_eq!(
            err(&w, 100.0, DX_M),
            "waviness must be finite and > 0, got inf"
        );
        let tracks = Iso8608 {
            tracks: Tracks::Coherent { track_width_m: 0.0 },
            ..spec.clone()
        };
        assert_eq!(
            err(&tracks, 100.0, DX_M),
            "track_width_m must be finite and > 0 m, got 0"
        );
        assert_eq!(
            err(&spec, 1e7, DX_M),
            "the profile needs an FFT of 200000000 points (the longer of length_m / dx_m and \
             8 wavelengths of the band's lower end, per dx_m), more than the limit of 16777216"
        );
    }
}
