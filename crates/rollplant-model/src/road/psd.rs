//! Estimates of a road profile's displacement PSD Gd(n) and of two tracks' coherence.
//!
//! Welch's method (P. Welch 1967, "The use of fast Fourier transform for the estimation of
//! power spectra", IEEE Trans. Audio Electroacoust. 15(2)): segments of `segment_len` samples
//! overlapping by half (a hop of `segment_len / 2`, rounded down), each with its mean removed
//! and a periodic Hann window `w_j = sin²(π j / L)` applied; the one-sided estimate is
//!
//! `Gd(n_k) = c_k dx / (K Σ_j w_j²) Σ_segments |Σ_j w_j z_j e^{-2πi jk/L}|²`,
//!
//! at `n_k = k / (L dx)` cycle/m, k = 0..=L/2, with `c_k = 2` except at k = 0 and at k = L/2 for
//! an even L, where it is 1. Then `Σ_k Gd(n_k) Δn` is the windowed mean square of the segments,
//! the profile's variance for a stationary profile: `∫ Gd dn = variance`, Gd in m³ for z in m.

use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlannerScalar};

use crate::road::iso8608::N0;

/// A one-sided displacement PSD: `gd[k]` (m³) at spatial frequency `n[k]` (cycle/m), from 0 up
/// to the Nyquist wavenumber 1/(2 dx) in steps of 1/(segment_len dx).
#[derive(Debug, Clone, PartialEq)]
pub struct Psd {
    /// Spatial frequencies, cycle/m, ascending from 0.
    pub n: Vec<f64>,
    /// Gd at each of `n`, m³.
    pub gd: Vec<f64>,
}

/// Why an estimate was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PsdError {
    /// The sampling step is not a positive finite number of metres.
    #[error("dx_m must be finite and > 0 m, got {0}")]
    Step(f64),
    /// The segment is shorter than 8 samples or longer than the record.
    #[error("segment_len must lie in 8..={available} (the record's length), got {segment_len}")]
    Segment {
        /// The segment length asked for, samples.
        segment_len: usize,
        /// The record's length, samples.
        available: usize,
    },
    /// The two records of a coherence estimate differ in length.
    #[error("the two records must have the same length, got {0} and {1} samples")]
    Lengths(usize, usize),
    /// No positive estimate lies in the fitting band.
    #[error("no positive PSD estimate lies in the band ({0}, {1}) cycle/m")]
    EmptyBand(f64, f64),
}

/// Welch's estimate of the one-sided displacement PSD of `z` (m), sampled every `dx_m` (m),
/// with segments of `segment_len` samples (see the module doc). The resolution is
/// 1/(segment_len dx_m) cycle/m.
pub fn welch(z: &[f64], dx_m: f64, segment_len: usize) -> Result<Psd, PsdError> {
    let spectra = Segments::new(z.len(), dx_m, segment_len)?;
    let mut gd = vec![0.0; spectra.bins()];
    let mut count = 0;
    spectra.each(z, |x| {
        gd.iter_mut().zip(x).for_each(|(g, x)| *g += x.norm_sqr());
        count += 1;
    });
    let scale = dx_m / (spectra.window_power * count as f64);
    for (k, g) in gd.iter_mut().enumerate() {
        *g *= scale * spectra.one_sided(k);
    }
    Ok(Psd {
        n: spectra.frequencies(),
        gd,
    })
}

/// Welch's estimate of the magnitude-squared coherence `γ² = |G_ab|² / (G_aa G_bb)` of two
/// records `a` and `b` (same length, sampled every `dx_m` m), returned as
/// `(n in cycle/m, γ² in [0, 1])`, with the segments of [`welch`]. Its bias is about 1/K for
/// K segments where the records are incoherent; 0 where both have no power.
pub fn coherence(
    a: &[f64],
    b: &[f64],
    dx_m: f64,
    segment_len: usize,
) -> Result<(Vec<f64>, Vec<f64>), PsdError> {
    if a.len() != b.len() {
        return Err(PsdError::Lengths(a.len(), b.len()));
    }
    let spectra = Segments::new(a.len(), dx_m, segment_len)?;
    let bins = spectra.bins();
    let (mut saa, mut sbb) = (vec![0.0; bins], vec![0.0; bins]);
    let mut sab = vec![Complex::new(0.0, 0.0); bins];
    let mut xa: Vec<Vec<Complex<f64>>> = Vec::new();
    spectra.each(a, |x| xa.push(x.to_vec()));
    let mut segment = 0;
    spectra.each(b, |xb| {
        for k in 0..bins {
            let xa = xa[segment][k];
            saa[k] += xa.norm_sqr();
            sbb[k] += xb[k].norm_sqr();
            sab[k] += xa * xb[k].conj();
        }
        segment += 1;
    });
    let gamma2 = (0..bins)
        .map(|k| {
            let power = saa[k] * sbb[k];
            if power > 0.0 {
                (sab[k].norm_sqr() / power).min(1.0)
            } else {
                0.0
            }
        })
        .collect();
    Ok((spectra.frequencies(), gamma2))
}

/// Gd(n0) (m³, n0 = 0.1 cycle/m) of the line `Gd(n0) (n/n0)^-waviness` fitted to `psd` by
/// least squares of ln Gd on ln n with the slope fixed at −waviness, over the estimates with
/// `band.0 <= n <= band.1` (cycle/m) and Gd > 0: the geometric mean of `Gd(n) (n/n0)^w`.
/// Each estimate weighs the same, so the upper octaves, with more bins, weigh most; the mean
/// of logs sits a little below the log of the mean (about 1/K for K Welch segments).
pub fn fit_gd_n0(psd: &Psd, band: (f64, f64), waviness: f64) -> Result<f64, PsdError> {
    let logs: Vec<f64> = psd
        .n
        .iter()
        .zip(&psd.gd)
        .filter(|&(&n, &gd)| n >= band.0 && n <= band.1 && gd > 0.0)
        .map(|(&n, &gd)| gd.ln() + waviness * (n / N0).ln())
        .collect();
    if logs.is_empty() {
        return Err(PsdError::EmptyBand(band.0, band.1));
    }
    Ok((logs.iter().sum::<f64>() / logs.len() as f64).exp())
}

impl Psd {
    /// Mean Gd (m³) over octave bands, as `(centre, mean)` pairs in cycle/m and m³: the bands
    /// of ISO 8608, centred on n_c = 2^k cycle/m (k integer), spanning [n_c/√2, n_c √2); every
    /// band whose centre lies in [lo, hi] and which some estimate's cell overlaps, ascending.
    /// The mean is the band's power over its width: each estimate weighs by the part of its
    /// cell [n − Δn/2, n + Δn/2] inside the band, so the grid does not bias it (for w = 2 the
    /// band mean of the class line is then the line at the centre).
    pub fn octave_bands(&self, lo: f64, hi: f64) -> Vec<(f64, f64)> {
        let dn = self.n.get(1).map_or(0.0, |n1| n1 - self.n[0]);
        let first = (lo.log2() - 1e-9).ceil() as i32;
        let last = (hi.log2() + 1e-9).floor() as i32;
        (first..=last)
            .filter_map(|k| {
                let centre = 2f64.powi(k);
                let (lower, upper) = (centre / 2f64.sqrt(), centre * 2f64.sqrt());
                let (mut power, mut width) = (0.0, 0.0);
                for (&n, &gd) in self.n.iter().zip(&self.gd) {
                    let overlap = (upper.min(n + 0.5 * dn) - lower.max(n - 0.5 * dn)).max(0.0);
                    power += gd * overlap;
                    width += overlap;
                }
                (width > 0.0).then(|| (centre, power / width))
            })
            .collect()
    }
}

/// The windowed, mean-removed segment spectra of Welch's method.
struct Segments {
    len: usize,
    dx_m: f64,
    window: Vec<f64>,
    window_power: f64,
    fft: std::sync::Arc<dyn Fft<f64>>,
    records: usize,
}

impl Segments {
    fn new(records: usize, dx_m: f64, len: usize) -> Result<Self, PsdError> {
        if !(dx_m.is_finite() && dx_m > 0.0) {
            return Err(PsdError::Step(dx_m));
        }
        if !(8..=records).contains(&len) {
            return Err(PsdError::Segment {
                segment_len: len,
                available: records,
            });
        }
        let window: Vec<f64> = (0..len)
            .map(|j| (std::f64::consts::PI * j as f64 / len as f64).sin().powi(2))
            .collect();
        Ok(Self {
            len,
            dx_m,
            window_power: window.iter().map(|w| w * w).sum(),
            window,
            fft: FftPlannerScalar::new().plan_fft_forward(len),
            records,
        })
    }

    fn bins(&self) -> usize {
        self.len / 2 + 1
    }

    fn one_sided(&self, k: usize) -> f64 {
        if k == 0 || 2 * k == self.len {
            1.0
        } else {
            2.0
        }
    }

    fn frequencies(&self) -> Vec<f64> {
        let dn = 1.0 / (self.len as f64 * self.dx_m);
        (0..self.bins()).map(|k| k as f64 * dn).collect()
    }

    /// Calls `f` with bins 0..=len/2 of each segment's spectrum, in order.
    fn each(&self, z: &[f64], mut f: impl FnMut(&[Complex<f64>])) {
        debug_assert_eq!(z.len(), self.records);
        let hop = (self.len / 2).max(1);
        let mut buffer = vec![Complex::new(0.0, 0.0); self.len];
        let mut start = 0;
        while start + self.len <= z.len() {
            let segment = &z[start..start + self.len];
            let mean = segment.iter().sum::<f64>() / self.len as f64;
            for ((b, &h), &w) in buffer.iter_mut().zip(segment).zip(&self.window) {
                *b = Complex::new((h - mean) * w, 0.0);
            }
            self.fft.process(&mut buffer);
            f(&buffer[..self.bins()]);
            start += hop;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn white(len: usize, seed: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // Uniform on [-√3, √3): variance 1.
        (0..len)
            .map(|_| 3f64.sqrt() * (2.0 * rng.random::<f64>() - 1.0))
            .collect()
    }

    fn integral(psd: &Psd) -> f64 {
        let dn = psd.n[1] - psd.n[0];
        psd.gd.iter().sum::<f64>() * dn
    }

    #[test]
    fn white_noise_is_flat_at_2_dx_and_integrates_to_its_variance() {
        let dx = 0.05;
        let psd = welch(&white(100_000, 1), dx, 512).unwrap();
        assert_eq!(psd.n.len(), 257);
        assert!(
            (psd.n[256] - 10.0).abs() < 1e-12,
            "Nyquist at {}",
            psd.n[256]
        );
        assert!(
            (integral(&psd) - 1.0).abs() < 0.02,
            "∫Gd dn = {}",
            integral(&psd)
        );
        for (n, gd) in psd.octave_bands(0.1, 8.0) {
            assert!(
                (gd / (2.0 * dx) - 1.0).abs() < 0.05,
                "Gd = {gd} at {n} cycle/m"
            );
        }
    }

    #[test]
    fn a_sine_puts_its_mean_square_in_its_bin() {
        // 5 mm amplitude at 2.44 cycle/m, on bin 25 of a 512-sample segment at dx = 0.02 m.
        let (dx, a) = (0.02, 0.005);
        let n_sine = 25.0 / (512.0 * dx);
        let z: Vec<f64> = (0..20_000)
            .map(|i| a * (std::f64::consts::TAU * n_sine * i as f64 * dx + 0.3).cos())
            .collect();
        let psd = welch(&z, dx, 512).unwrap();
        let ms = integral(&psd);
        assert!((ms / (a * a / 2.0) - 1.0).abs() < 1e-6, "mean square {ms}");
        let peak = (0..psd.n.len())
            .max_by(|&i, &j| psd.gd[i].total_cmp(&psd.gd[j]))
            .unwrap();
        assert!((psd.n[peak] - n_sine).abs() < 1e-12);
    }

    #[test]
    fn fit_recovers_a_line() {
        let n: Vec<f64> = (1..200).map(|k| k as f64 * 0.01).collect();
        let gd = n.iter().map(|&n| 3e-4 * (n / N0).powf(-2.5)).collect();
        let psd = Psd { n, gd };
        let fit = fit_gd_n0(&psd, (0.05, 1.5), 2.5).unwrap();
        assert!((fit / 3e-4 - 1.0).abs() < 1e-12, "{fit}");
        assert_eq!(
            fit_gd_n0(&psd, (3.0, 4.0), 2.0).unwrap_err().to_string(),
            "no positive PSD estimate lies in the band (3, 4) cycle/m"
        );
    }

    #[test]
    fn coherence_of_a_record_with_itself_scaled_is_one_and_with_noise_is_low() {
        let (a, b) = (white(20_000, 1), white(20_000, 2));
        let scaled: Vec<f64> = a.iter().map(|x| -3.0 * x).collect();
        let (_, same) = coherence(&a, &scaled, 0.05, 256).unwrap();
        assert!(same[1..].iter().all(|&g| (g - 1.0).abs() < 1e-9));
        let (_, other) = coherence(&a, &b, 0.05, 256).unwrap();
        let mean = other[1..].iter().sum::<f64>() / (other.len() - 1) as f64;
        // About 1/K for K = 155 segments (overlapping by half, so somewhat more).
        assert!(mean < 0.02, "mean γ² of independent noises {mean}");
    }

    #[test]
    fn nonsense_is_refused_with_its_reason() {
        let z = white(100, 1);
        let err = |z: &[f64], dx: f64, len: usize| welch(z, dx, len).unwrap_err().to_string();
        assert_eq!(err(&z, 0.0, 16), "dx_m must be finite and > 0 m, got 0");
        assert_eq!(
            err(&z, 0.1, 101),
            "segment_len must lie in 8..=100 (the record's length), got 101"
        );
        assert_eq!(
            err(&z, 0.1, 4),
            "segment_len must lie in 8..=100 (the record's length), got 4"
        );
        assert_eq!(
            coherence(&z, &z[1..], 0.1, 16).unwrap_err().to_string(),
            "the two records must have the same length, got 100 and 99 samples"
        );
    }
}
