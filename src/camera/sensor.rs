//! The sensor model: what a time-of-flight pixel reports for a true range.
//!
//! - No return outside `[min_range, max_range]` (NaN point).
//! - A return is dropped with probability `dropout` (a dark or saturated pixel).
//! - The reported range is `range_scale * (range + N(0, sigma^2))` along the pixel's
//!   ray, `sigma = sigma_a + sigma_b * range^2`. `range_scale` models the systematic error
//!   the calibration stage corrects (the cattle paper's raw ToF ranges were 10-17 %
//!   short, a scale of 0.83-0.90); 1 means unbiased. The scale is the camera's range
//!   conversion (phase to metres), which scales the noise with the range: once the
//!   scale is corrected, a biased camera is as noisy as an unbiased one, as a ToF
//!   camera with a wrong conversion constant is.
//!
//! - Flying pixels: a pixel on a depth edge (a 4-neighbour's true range differs by more
//!   than `edge_jump`) mixes the two surfaces' returns with probability `flying_pixels`:
//!   its range is uniform between its own and that neighbour's, so it floats in the air
//!   between the foreground and the background, as real ToF edge pixels do.
//! - Outliers: with probability `outliers` a return is replaced by a range uniform in
//!   `[min_range, max_range]` (multipath, stray light).
//!
//! The defaults are O3D303-like: 0.3-8 m, sigma 3 mm + 1 mm/m^2 (about 1.2 cm at 3 m),
//! 0.2 % dropout, 30 % of edge pixels flying (edges: jumps over 5 cm), 0.05 % outliers,
//! no bias.

use super::rng::SplitMix64;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorModel {
    /// Nearest range with a return, metres.
    pub min_range: f64,
    /// Farthest range with a return, metres.
    pub max_range: f64,
    /// Range noise at zero range, metres.
    pub sigma_a: f64,
    /// Growth of the range noise with the square of the range, 1/metre.
    pub sigma_b: f64,
    /// Probability that a pixel with a return reports none.
    pub dropout: f64,
    /// Multiplies every true range (systematic error).
    pub range_scale: f64,
    /// Probability that a depth-edge pixel reports a mixed (flying) range.
    pub flying_pixels: f64,
    /// Smallest range jump to a 4-neighbour that makes a pixel an edge pixel, metres.
    pub edge_jump: f64,
    /// Probability that a return is replaced by a uniformly random range.
    pub outliers: f64,
}

impl Default for SensorModel {
    fn default() -> Self {
        SensorModel {
            min_range: 0.3,
            max_range: 8.0,
            sigma_a: 0.003,
            sigma_b: 0.001,
            dropout: 0.002,
            range_scale: 1.0,
            flying_pixels: 0.3,
            edge_jump: 0.05,
            outliers: 0.0005,
        }
    }
}

impl SensorModel {
    /// A perfect sensor: exact ranges from 0 to `max_range`, no dropout, no flying pixels,
    /// no outliers.
    pub fn ideal(max_range: f64) -> Self {
        SensorModel {
            min_range: 0.0,
            max_range,
            sigma_a: 0.0,
            sigma_b: 0.0,
            dropout: 0.0,
            range_scale: 1.0,
            flying_pixels: 0.0,
            edge_jump: 0.05,
            outliers: 0.0,
        }
    }

    /// True when the model adds no randomness (every frame is the same).
    pub fn is_deterministic(&self) -> bool {
        self.sigma_a == 0.0
            && self.sigma_b == 0.0
            && self.dropout == 0.0
            && self.flying_pixels == 0.0
            && self.outliers == 0.0
    }

    /// Standard deviation of the range noise at `range`, metres.
    pub fn sigma(&self, range: f64) -> f64 {
        self.sigma_a + self.sigma_b * range * range
    }

    /// The reported range for a surface at true range `range`, or `None` for no return
    /// (a pixel off any depth edge).
    pub fn measure(&self, range: f64, rng: &mut SplitMix64) -> Option<f64> {
        self.measure_pixel(range, None, rng)
    }

    /// The reported range of a pixel whose surface is at `range`; `edge` is the true range
    /// of the 4-neighbour across a depth edge (differing by more than `edge_jump`), if
    /// any. Within the limits it always draws the same six numbers (dropout, noise,
    /// flying, mixing, outlier, outlier range), so one effect never shifts another's.
    pub fn measure_pixel(
        &self,
        range: f64,
        edge: Option<f64>,
        rng: &mut SplitMix64,
    ) -> Option<f64> {
        if !(range >= self.min_range && range <= self.max_range) {
            return None;
        }
        let dropped = rng.next_f64() < self.dropout;
        let g = rng.gaussian();
        let flies = rng.next_f64() < self.flying_pixels;
        let mixing = rng.next_f64();
        let outlier = rng.next_f64() < self.outliers;
        let stray = rng.next_f64();
        if dropped {
            return None;
        }
        if outlier {
            return Some(self.min_range + stray * (self.max_range - self.min_range));
        }
        let range = match edge {
            Some(other) if flies => range + mixing * (other - range),
            _ => range,
        };
        let measured = self.range_scale * (range + self.sigma(range) * g);
        (measured > 0.0).then_some(measured)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ideal_sensor_is_exact() {
        let s = SensorModel::ideal(8.0);
        let mut rng = SplitMix64::new(1);
        assert_eq!(s.measure(2.5, &mut rng), Some(2.5));
        assert_eq!(s.measure(8.5, &mut rng), None);
        assert!(s.is_deterministic());
        assert!(!SensorModel::default().is_deterministic());
    }

    #[test]
    fn noise_and_dropout_have_the_asked_statistics() {
        let s = SensorModel {
            sigma_a: 0.004,
            sigma_b: 0.002,
            dropout: 0.1,
            outliers: 0.0,
            ..SensorModel::default()
        };
        let range = 3.0;
        let sigma = 0.004 + 0.002 * 9.0;
        assert!((s.sigma(range) - sigma).abs() < 1e-15);
        let mut rng = SplitMix64::new(99);
        let n = 100_000;
        let (mut kept, mut sum, mut sum2) = (0usize, 0.0, 0.0);
        for _ in 0..n {
            if let Some(r) = s.measure(range, &mut rng) {
                kept += 1;
                sum += r - range;
                sum2 += (r - range) * (r - range);
            }
        }
        let drop_rate = 1.0 - kept as f64 / n as f64;
        assert!((drop_rate - 0.1).abs() < 0.005, "dropout {drop_rate}");
        let mean = sum / kept as f64;
        let std = (sum2 / kept as f64 - mean * mean).sqrt();
        assert!(
            mean.abs() < 3.0 * sigma / (kept as f64).sqrt() * 2.0,
            "mean {mean}"
        );
        assert!((std / sigma - 1.0).abs() < 0.02, "std {std} vs {sigma}");
    }

    #[test]
    fn limits_and_scale() {
        let s = SensorModel {
            range_scale: 0.85,
            ..SensorModel::ideal(8.0)
        };
        let mut rng = SplitMix64::new(0);
        let r = s.measure(2.0, &mut rng).expect("in range");
        assert!((r - 1.7).abs() < 1e-15);
        // The noise is scaled with the range: corrected by 1 / range_scale, the biased
        // camera reports what the unbiased one does.
        let unbiased = SensorModel {
            outliers: 0.0,
            ..SensorModel::default()
        };
        let biased = SensorModel {
            range_scale: 0.85,
            ..unbiased
        };
        for k in 0..200u64 {
            let (mut a, mut b) = (SplitMix64::new(k), SplitMix64::new(k));
            let range = 1.0 + 0.02 * k as f64;
            match (
                biased.measure(range, &mut a),
                unbiased.measure(range, &mut b),
            ) {
                (Some(x), Some(y)) => assert!((x / 0.85 - y).abs() < 1e-12, "{x} vs {y}"),
                (x, y) => assert_eq!(x, y, "at {range}"),
            }
        }
        let s = SensorModel::default();
        assert_eq!(s.measure(0.2, &mut rng), None, "below min_range");
        assert_eq!(s.measure(f64::NAN, &mut rng), None);
    }

    #[test]
    fn flying_pixels_and_outliers_have_the_asked_rates() {
        let s = SensorModel {
            flying_pixels: 0.4,
            outliers: 0.01,
            dropout: 0.0,
            ..SensorModel::ideal(8.0)
        };
        let mut rng = SplitMix64::new(5);
        let n = 100_000;
        let (mut between, mut stray) = (0usize, 0usize);
        for _ in 0..n {
            let r = s.measure_pixel(2.0, Some(3.0), &mut rng).expect("a return");
            if r > 2.0 && r < 3.0 {
                between += 1;
            } else if r != 2.0 {
                stray += 1;
                assert!((0.0..=8.0).contains(&r));
            }
        }
        // Outliers land between 2 and 3 m with probability 1/8 too.
        let fly = between as f64 / n as f64;
        let expect = 0.99 * 0.4 + 0.01 / 8.0;
        assert!((fly - expect).abs() < 0.006, "flying {fly} vs {expect}");
        let out = stray as f64 / n as f64;
        assert!((out - 0.01 * 7.0 / 8.0).abs() < 0.002, "outliers {out}");
        // Off an edge, no pixel flies; with both rates 0 the sensor is exact.
        let mut rng = SplitMix64::new(6);
        let calm = SensorModel { outliers: 0.0, ..s };
        for _ in 0..1000 {
            assert_eq!(calm.measure(2.0, &mut rng), Some(2.0));
        }
        assert!(!s.is_deterministic());
    }
}
