//! The road as the model samples it: the heights and friction of the left and right wheel
//! tracks on an even grid along the path, built once when a road is loaded.

/// The road under the car as a function of the distance s the car has travelled along its path
/// (m): the height of the left and the right wheel track (m, up from the start level) and the
/// friction of each as a fraction of the tire data's own surface (1 = the surface the tire
/// coefficients were measured on). Linear between samples; before the first sample and past the
/// last the road keeps the end values (it goes on flat).
///
/// The road follows the car: a wheel at distance s along the path meets the road's value at s,
/// whichever way the path turns. The left wheels run on the left track, the right wheels on the
/// right one, so a rear wheel meets what its front wheel met a wheelbase earlier.
#[derive(Debug, Clone, PartialEq)]
pub struct RoadTable {
    step_m: f64,
    inv_step: f64,
    /// Per sample: left height (m), right height (m), left mu, right mu.
    samples: Box<[[f64; 4]]>,
}

/// A road table that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    /// The sample step is not a positive finite length.
    #[error("the road's sample step must be a positive length in m, not {0}")]
    Step(f64),
    /// Fewer than two samples, or tracks of different lengths.
    #[error("a road needs at least two samples per track, all tracks alike ({0})")]
    Length(String),
    /// A height or friction value is not usable.
    #[error("sample {index} (s = {s_m:.3} m): {what}")]
    Value {
        /// Index of the sample.
        index: usize,
        /// Its distance along the path, m.
        s_m: f64,
        /// What is wrong with it.
        what: String,
    },
}

/// Heights and friction of the road under each wheel (FL, FR, RL, RR) at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Road height r_ij under each wheel, m, up from the start level.
    pub height: [f64; 4],
    /// Friction under each wheel as a fraction of the tire data's own surface.
    pub mu: [f64; 4],
}

impl Contact {
    /// A flat, dry road: height 0 and the tire data's own friction under every wheel.
    pub const FLAT: Self = Self {
        height: [0.0; 4],
        mu: [1.0; 4],
    };
}

/// The lowest friction fraction a road may have: below it the tire would carry no lateral
/// force at any slip (ice is about 0.1 of dry asphalt).
pub const MIN_MU: f64 = 0.05;

impl RoadTable {
    /// The road from its samples every `step_m` metres from s = 0: heights (m) and friction
    /// fractions of the left and right tracks, all of one length (at least two samples).
    pub fn new(step_m: f64, height: [Vec<f64>; 2], mu: [Vec<f64>; 2]) -> Result<Self, TableError> {
        if !(step_m.is_finite() && step_m > 0.0) {
            return Err(TableError::Step(step_m));
        }
        let n = height[0].len();
        if n < 2 || [&height[1], &mu[0], &mu[1]].iter().any(|t| t.len() != n) {
            return Err(TableError::Length(format!(
                "heights {} and {}, mu {} and {}",
                height[0].len(),
                height[1].len(),
                mu[0].len(),
                mu[1].len()
            )));
        }
        let mut samples = Vec::with_capacity(n);
        for i in 0..n {
            let sample = [height[0][i], height[1][i], mu[0][i], mu[1][i]];
            let what = if sample[..2].iter().any(|h| !h.is_finite()) {
                Some("a height is not finite".to_string())
            } else if sample[2..].iter().any(|m| !(m.is_finite() && *m >= MIN_MU)) {
                Some(format!(
                    "friction {} / {} is below the least usable {MIN_MU}",
                    sample[2], sample[3]
                ))
            } else {
                None
            };
            if let Some(what) = what {
                return Err(TableError::Value {
                    index: i,
                    s_m: i as f64 * step_m,
                    what,
                });
            }
            samples.push(sample);
        }
        Ok(Self {
            step_m,
            inv_step: 1.0 / step_m,
            samples: samples.into_boxed_slice(),
        })
    }

    /// The distance between samples, m.
    pub fn step_m(&self) -> f64 {
        self.step_m
    }

    /// The length the samples cover, m (the road goes on flat past it).
    pub fn length_m(&self) -> f64 {
        (self.samples.len() - 1) as f64 * self.step_m
    }

    /// Number of samples per track.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Always false: a table has at least two samples.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Sample `i`: left height, right height (m), left mu, right mu.
    pub fn sample(&self, i: usize) -> [f64; 4] {
        self.samples[i]
    }

    /// True when the road is flat and has the tire data's own friction everywhere: the model
    /// then runs as on no road at all.
    pub fn is_flat(&self) -> bool {
        self.samples.iter().all(|s| *s == [0.0, 0.0, 1.0, 1.0])
    }

    /// Left height, right height (m), left mu and right mu at distance `s_m` along the path,
    /// linear between samples, the end values outside them. No allocation; a NaN distance
    /// reads the first sample.
    #[inline(always)]
    pub fn at(&self, s_m: f64) -> [f64; 4] {
        let last = self.samples.len() - 1;
        // max() maps NaN to 0 (clamp would keep it); min() keeps i + 1 in bounds.
        let pos = (s_m * self.inv_step).max(0.0).min(last as f64);
        let i = (pos as usize).min(last - 1);
        let t = pos - i as f64;
        let (a, b) = (self.samples[i], self.samples[i + 1]);
        std::array::from_fn(|k| a[k] + t * (b[k] - a[k]))
    }

    /// The road under four wheels whose contact points are at `s_m[k]` along the path (FL, FR,
    /// RL, RR: the left wheels on the left track).
    #[inline(always)]
    pub fn under(&self, s_m: [f64; 4]) -> Contact {
        let mut c = Contact::FLAT;
        for k in 0..4 {
            let v = self.at(s_m[k]);
            let side = k % 2;
            c.height[k] = v[side];
            c.mu[k] = v[2 + side];
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp() -> RoadTable {
        RoadTable::new(
            0.5,
            [vec![0.0, 0.1, 0.3], vec![0.0, -0.1, -0.2]],
            [vec![1.0, 0.5, 0.5], vec![1.0; 3]],
        )
        .unwrap()
    }

    #[test]
    fn the_table_interpolates_between_samples_and_keeps_its_end_values_outside() {
        let r = ramp();
        assert_eq!(r.length_m(), 1.0);
        let mid = r.at(0.75);
        assert!((mid[0] - 0.2).abs() < 1e-15 && (mid[1] + 0.15).abs() < 1e-15);
        assert_eq!(mid[2], 0.5);
        assert_eq!(r.at(-3.0), [0.0, 0.0, 1.0, 1.0]);
        assert_eq!(r.at(7.0), [0.3, -0.2, 0.5, 1.0]);
        assert_eq!(r.at(f64::NAN), r.sample(0));
        assert_eq!(r.at(1.0), r.sample(2));
    }

    #[test]
    fn each_wheel_reads_its_own_track() {
        let c = ramp().under([0.5, 0.5, 0.0, 1.0]);
        assert_eq!(c.height, [0.1, -0.1, 0.0, -0.2]);
        assert_eq!(c.mu, [0.5, 1.0, 1.0, 1.0]);
    }

    #[test]
    fn bad_tables_are_refused_with_what_is_wrong() {
        let ok = || [vec![0.0; 3], vec![0.0; 3]];
        let mu = || [vec![1.0; 3], vec![1.0; 3]];
        assert_eq!(RoadTable::new(0.0, ok(), mu()), Err(TableError::Step(0.0)));
        assert!(matches!(
            RoadTable::new(0.1, [vec![0.0; 3], vec![0.0; 2]], mu()),
            Err(TableError::Length(_))
        ));
        let err = RoadTable::new(0.1, [vec![0.0, f64::NAN, 0.0], vec![0.0; 3]], mu())
            .unwrap_err()
            .to_string();
        assert!(err.contains("sample 1 (s = 0.100 m)"), "{err}");
        let err = RoadTable::new(0.1, ok(), [vec![1.0, 1.0, 0.01], vec![1.0; 3]])
            .unwrap_err()
            .to_string();
        assert!(err.contains("below the least usable"), "{err}");
        assert!(RoadTable::new(0.1, ok(), mu()).unwrap().is_flat());
        assert!(!ramp().is_flat());
    }
}
