//! Range correction: moves every point along its ray from the optical centre so that its
//! range `r` becomes `f(r)`, with `f` the polynomial `calibrate` fitted from calibration
//! targets at known distances (the cattle paper's ToF fitting function: raw ranges 10-17 %
//! short, corrected to within 2 %).
//!
//! The stage works in the camera's optical frame (origin at the optical centre), so it
//! belongs first in the chain, before the crop whose limits are in true metres:
//! `chain:="[range_correction, crop, statistical_outlier, voxel_grid]"`. Its parameters:
//!
//! | parameter | default | meaning |
//! |---|---|---|
//! | `range_correction.file` | `""` | a file written by `calibrate` (format below); when set it wins |
//! | `range_correction.coefficients` | `[0.0, 1.0]` | `c0, c1, ...` of `f(r) = c0 + c1 r + c2 r^2 + ...` (m), used without a file |
//!
//! # The file (`livestock_perception/range_correction`, version 1)
//! ```yaml
//! format: livestock_perception/range_correction
//! version: 1
//! model: polynomial          # r_true = c0 + c1 r + c2 r^2 + ...; r = measured range, m
//! coefficients: [0.0012, 1.1487]
//! valid_range_m: [1.48, 2.97] # measured ranges the fit covers
//! ```
//! `calibrate` adds `frame_id`, `source`, `fit` and `targets` (the fit's residuals, see
//! `livestock_perception::calibrate`); this stage reads only the keys above and rejects
//! keys it does not know, so a typo is not silently ignored.
//!
//! Outside `valid_range_m` the polynomial is continued by its tangent at the nearer end
//! (a degree-2 fit would otherwise bend away where no target constrained it). `f` must
//! increase over the valid range (over 0.1-10 m without one), or ranges would fold onto
//! each other. A point whose corrected range is not positive and finite becomes NaN in
//! an organized cloud and is dropped from an unorganized one; NaN points stay NaN.
//!
//! Checked against: points scaled by a known factor come back exactly (unit tests), and
//! `tests/calibrate.rs` compares a corrected 13 %-short barn frame point by point with
//! the same frame from an unbiased camera.

use crate::cloud::Cloud;
use std::path::{Path, PathBuf};
use thiserror::Error;
use yaml_rust2::{Yaml, YamlLoader};

/// The `format` key of a range correction file.
pub const FORMAT: &str = "livestock_perception/range_correction";
/// The file version this code writes and reads.
pub const VERSION: i64 = 1;
/// The keys a range correction file may have.
pub const KEYS: &[&str] = &[
    "format",
    "version",
    "model",
    "coefficients",
    "valid_range_m",
    "frame_id",
    "source",
    "fit",
    "targets",
];
/// Where monotonicity is checked when no valid range is given, m.
const DEFAULT_CHECK_RANGE_M: [f64; 2] = [0.1, 10.0];

/// Why a range correction cannot be built or read.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum RangeCorrectionError {
    #[error("range correction needs at least one coefficient")]
    NoCoefficients,
    #[error("range correction coefficient c{index} is {value}, not a finite number")]
    NonFinite { index: usize, value: f64 },
    #[error(
        "range correction valid range [{min_m}, {max_m}] m must be finite with 0 <= min < max"
    )]
    BadValidRange { min_m: f64, max_m: f64 },
    /// `f` decreases somewhere in the checked range.
    #[error("range correction f(r) = {polynomial} does not increase at r = {range_m:.3} m (f' = {slope:.4}): corrected ranges would fold onto each other")]
    NotIncreasing {
        polynomial: String,
        range_m: f64,
        slope: f64,
    },
    #[error("range correction file {path}: {reason}")]
    File { path: PathBuf, reason: String },
}

/// `f(r) = c0 + c1 r + ...` applied to every point's range, continued linearly outside
/// the calibrated range.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeCorrection {
    coefficients: Vec<f64>,
    valid_range_m: Option<[f64; 2]>,
}

impl Default for RangeCorrection {
    fn default() -> Self {
        RangeCorrection::identity()
    }
}

impl RangeCorrection {
    /// `f(r) = r`.
    pub fn identity() -> Self {
        RangeCorrection {
            coefficients: vec![0.0, 1.0],
            valid_range_m: None,
        }
    }

    /// The correction with these coefficients (`c0` first), checked: finite, and
    /// increasing over `valid_range_m` (over 0.1-10 m when `None`).
    pub fn new(
        coefficients: Vec<f64>,
        valid_range_m: Option<[f64; 2]>,
    ) -> Result<Self, RangeCorrectionError> {
        if coefficients.is_empty() {
            return Err(RangeCorrectionError::NoCoefficients);
        }
        if let Some((index, &value)) = coefficients
            .iter()
            .enumerate()
            .find(|(_, c)| !c.is_finite())
        {
            return Err(RangeCorrectionError::NonFinite { index, value });
        }
        if let Some([min_m, max_m]) = valid_range_m {
            if !(min_m.is_finite() && max_m.is_finite() && 0.0 <= min_m && min_m < max_m) {
                return Err(RangeCorrectionError::BadValidRange { min_m, max_m });
            }
        }
        let c = RangeCorrection {
            coefficients,
            valid_range_m,
        };
        let [lo, hi] = valid_range_m.unwrap_or(DEFAULT_CHECK_RANGE_M);
        const STEPS: usize = 200;
        for i in 0..=STEPS {
            let r = lo + (hi - lo) * i as f64 / STEPS as f64;
            let slope = c.derivative(r);
            if slope.is_nan() || slope <= 0.0 {
                return Err(RangeCorrectionError::NotIncreasing {
                    polynomial: c.polynomial_text(),
                    range_m: r,
                    slope,
                });
            }
        }
        Ok(c)
    }

    /// The coefficients, `c0` first.
    pub fn coefficients(&self) -> &[f64] {
        &self.coefficients
    }

    /// The measured ranges the polynomial holds over (linear continuation outside).
    pub fn valid_range_m(&self) -> Option<[f64; 2]> {
        self.valid_range_m
    }

    /// True when `f(r) = r` exactly.
    pub fn is_identity(&self) -> bool {
        self.coefficients
            .iter()
            .enumerate()
            .all(|(i, &c)| if i == 1 { c == 1.0 } else { c == 0.0 })
    }

    fn poly(&self, r: f64) -> f64 {
        self.coefficients
            .iter()
            .rev()
            .fold(0.0, |acc, &c| acc * r + c)
    }

    fn derivative(&self, r: f64) -> f64 {
        self.coefficients
            .iter()
            .enumerate()
            .skip(1)
            .rev()
            .fold(0.0, |acc, (k, &c)| acc * r + k as f64 * c)
    }

    /// `f(r)`: the true range for a measured range `r`, metres.
    pub fn corrected_range(&self, r: f64) -> f64 {
        match self.valid_range_m {
            Some([lo, _]) if r < lo => self.poly(lo) + self.derivative(lo) * (r - lo),
            Some([_, hi]) if r > hi => self.poly(hi) + self.derivative(hi) * (r - hi),
            _ => self.poly(r),
        }
    }

    /// `f` as text, `c0 + c1 r + c2 r^2`.
    pub fn polynomial_text(&self) -> String {
        let mut s = String::new();
        for (k, c) in self.coefficients.iter().enumerate() {
            if k > 0 {
                s.push_str(if *c < 0.0 { " - " } else { " + " });
            } else if *c < 0.0 {
                s.push('-');
            }
            s.push_str(&format!("{}", c.abs()));
            match k {
                0 => {}
                1 => s.push_str(" r"),
                _ => s.push_str(&format!(" r^{k}")),
            }
        }
        s
    }

    /// Corrects every point of `cloud` (optical frame): `p` becomes `p * f(|p|) / |p|`.
    /// Extra fields and the header are kept; see the module documentation for points
    /// whose corrected range is not positive.
    pub fn apply(&self, cloud: &Cloud) -> Cloud {
        let mut out = cloud.clone();
        let mut lost = false;
        for p in out.points_mut() {
            if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
                continue;
            }
            let [x, y, z] = p.map(f64::from);
            let r = (x * x + y * y + z * z).sqrt();
            let corrected = self.corrected_range(r);
            if r > 0.0 && corrected > 0.0 && corrected.is_finite() {
                let s = corrected / r;
                *p = [(x * s) as f32, (y * s) as f32, (z * s) as f32];
            } else {
                *p = [f32::NAN; 3];
                lost = true;
            }
        }
        if lost && !out.is_organized() {
            return out.select(&out.finite_indices());
        }
        out
    }

    /// Reads a range correction file (see the module documentation).
    pub fn read(path: &Path) -> Result<Self, RangeCorrectionError> {
        let text = std::fs::read_to_string(path).map_err(|e| RangeCorrectionError::File {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Self::parse(&text).map_err(|e| match e {
            RangeCorrectionError::File { reason, .. } => RangeCorrectionError::File {
                path: path.to_path_buf(),
                reason,
            },
            other => RangeCorrectionError::File {
                path: path.to_path_buf(),
                reason: other.to_string(),
            },
        })
    }

    /// Parses the text of a range correction file.
    pub fn parse(text: &str) -> Result<Self, RangeCorrectionError> {
        let fail = |reason: String| RangeCorrectionError::File {
            path: PathBuf::new(),
            reason,
        };
        let docs = YamlLoader::load_from_str(text).map_err(|e| fail(e.to_string()))?;
        let Some(Yaml::Hash(map)) = docs.first() else {
            return Err(fail("not a YAML mapping".into()));
        };
        for key in map.keys() {
            match key.as_str() {
                Some(k) if KEYS.contains(&k) => {}
                _ => {
                    return Err(fail(format!(
                        "unknown key {key:?} (known: {})",
                        KEYS.join(", ")
                    )))
                }
            }
        }
        let get = |k: &str| map.get(&Yaml::String(k.into()));
        match get("format").and_then(Yaml::as_str) {
            Some(FORMAT) => {}
            other => {
                return Err(fail(format!(
                    "format is {other:?}, expected '{FORMAT}' (is this a range correction file?)"
                )))
            }
        }
        match get("version").and_then(Yaml::as_i64) {
            Some(VERSION) => {}
            other => {
                return Err(fail(format!(
                    "version {other:?} is not supported (this build reads version {VERSION})"
                )))
            }
        }
        match get("model").and_then(Yaml::as_str) {
            None | Some("polynomial") => {}
            Some(m) => return Err(fail(format!("model '{m}' is unknown (known: polynomial)"))),
        }
        let numbers = |k: &str| -> Result<Option<Vec<f64>>, RangeCorrectionError> {
            match get(k) {
                None => Ok(None),
                Some(Yaml::Array(items)) => items
                    .iter()
                    .map(|v| yaml_f64(v).ok_or_else(|| fail(format!("{k}: {v:?} is not a number"))))
                    .collect::<Result<Vec<f64>, _>>()
                    .map(Some),
                Some(v) => Err(fail(format!("{k} must be a list of numbers, got {v:?}"))),
            }
        };
        let coefficients =
            numbers("coefficients")?.ok_or_else(|| fail("no coefficients".into()))?;
        let valid_range_m = match numbers("valid_range_m")? {
            None => None,
            Some(v) if v.len() == 2 => Some([v[0], v[1]]),
            Some(v) => {
                return Err(fail(format!(
                    "valid_range_m must be [min, max], got {} numbers",
                    v.len()
                )))
            }
        };
        Self::new(coefficients, valid_range_m)
    }

    /// The correction's part of a range correction file: format, version, model,
    /// coefficients and valid range, one key a line (full precision).
    pub fn to_yaml(&self) -> String {
        let list = |v: &[f64]| {
            v.iter()
                .map(|c| format!("{c:?}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let mut s = format!(
            "format: {FORMAT}\nversion: {VERSION}\nmodel: polynomial  # r_true = c0 + c1 r + c2 r^2 + ..., r = measured range from the optical centre, m\ncoefficients: [{}]\n",
            list(&self.coefficients)
        );
        if let Some(range) = self.valid_range_m {
            s.push_str(&format!(
                "valid_range_m: [{}]  # measured ranges the fit covers; continued linearly outside\n",
                list(&range)
            ));
        }
        s
    }
}

/// A YAML number (integer or real).
pub(crate) fn yaml_f64(v: &Yaml) -> Option<f64> {
    match v {
        Yaml::Integer(i) => Some(*i as f64),
        Yaml::Real(_) => v.as_f64(),
        _ => None,
    }
}

/// The correction the filter parameters describe: the file when `range_correction.file`
/// is set, otherwise `range_correction.coefficients`.
pub fn from_params(
    p: &crate::params::Params,
) -> Result<RangeCorrection, crate::params::ParamError> {
    use crate::params::ParamError;
    let file = p.string("range_correction.file")?;
    if !file.is_empty() {
        return RangeCorrection::read(Path::new(file)).map_err(|e| ParamError::Invalid {
            name: "range_correction.file".into(),
            reason: format!("cannot be used: {e}"),
            value: file.to_string(),
        });
    }
    let c = p.f64s("range_correction.coefficients")?;
    RangeCorrection::new(c.to_vec(), None).map_err(|e| ParamError::Invalid {
        name: "range_correction.coefficients".into(),
        reason: format!("is not a usable correction: {e}"),
        value: format!("{c:?}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range(p: &[f32; 3]) -> f64 {
        p.iter()
            .map(|&v| f64::from(v) * f64::from(v))
            .sum::<f64>()
            .sqrt()
    }

    #[test]
    fn a_known_scale_comes_back() {
        // Points 13 % short along their rays; f(r) = r / 0.87 restores them.
        let truth = [[0.3f32, -0.2, 2.0], [-1.0, 0.5, 2.9], [0.0, 0.0, 1.5]];
        let short: Vec<[f32; 3]> = truth.iter().map(|p| p.map(|v| v * 0.87)).collect();
        let c = RangeCorrection::new(vec![0.0, 1.0 / 0.87], None).expect("valid");
        let out = c.apply(&Cloud::new(short));
        for (p, t) in out.points().iter().zip(&truth) {
            for k in 0..3 {
                assert!((p[k] - t[k]).abs() < 2e-6, "{p:?} vs {t:?}");
            }
        }
    }

    #[test]
    fn points_move_along_their_rays_only() {
        let c = RangeCorrection::new(vec![0.05, 1.1, 0.01], None).expect("valid");
        let p = [0.4f32, -0.3, 2.2];
        let out = c.apply(&Cloud::new(vec![p]));
        let q = out.points()[0];
        let (rp, rq) = (range(&p), range(&q));
        assert!((rq - c.corrected_range(rp)).abs() < 1e-6);
        assert!((rq - (0.05 + 1.1 * rp + 0.01 * rp * rp)).abs() < 1e-6);
        for k in 0..3 {
            assert!((f64::from(q[k]) / rq - f64::from(p[k]) / rp).abs() < 1e-6);
        }
    }

    #[test]
    fn organized_clouds_keep_grid_fields_and_nans() {
        let pts = vec![
            [0.0, 0.0, 2.0],
            [f32::NAN; 3],
            [0.1, 0.1, 1.0],
            [0.0, 0.0, 0.01],
        ];
        let cloud = Cloud::organized(2, 2, pts)
            .expect("grid")
            .with_header("camera", 7)
            .with_field(crate::cloud::Field::from_f32(
                "intensity",
                &[1.0, 2.0, 3.0, 4.0],
            ))
            .expect("field");
        // f(r) = r - 0.1: the point at 1 cm would get a negative range.
        let c = RangeCorrection::new(vec![-0.1, 1.0], None).expect("valid");
        let out = c.apply(&cloud);
        assert_eq!((out.width(), out.height()), (2, 2));
        assert_eq!(out.frame_id, "camera");
        assert!((out.points()[0][2] - 1.9).abs() < 1e-6);
        assert!(out.points()[1][0].is_nan());
        assert!(out.points()[3][0].is_nan(), "negative corrected range");
        assert_eq!(
            out.field("intensity").map(|f| f.to_f32_vec()),
            Some(vec![1.0, 2.0, 3.0, 4.0])
        );
        // Unorganized: the lost point is dropped, with its field value.
        let flat = Cloud::new(vec![[0.0, 0.0, 2.0], [0.0, 0.0, 0.01]])
            .with_field(crate::cloud::Field::from_f32("intensity", &[5.0, 6.0]))
            .expect("field");
        let out = c.apply(&flat);
        assert_eq!(out.len(), 1);
        assert_eq!(
            out.field("intensity").map(|f| f.to_f32_vec()),
            Some(vec![5.0])
        );
    }

    #[test]
    fn outside_the_valid_range_the_tangent_continues() {
        let c = RangeCorrection::new(vec![0.1, 0.9, 0.05], Some([1.0, 3.0])).expect("valid");
        let f = |r: f64| 0.1 + 0.9 * r + 0.05 * r * r;
        assert!((c.corrected_range(2.0) - f(2.0)).abs() < 1e-12);
        // Slope at 3 m: 0.9 + 0.1 * 3 = 1.2.
        assert!((c.corrected_range(5.0) - (f(3.0) + 1.2 * 2.0)).abs() < 1e-12);
        // Slope at 1 m: 1.0.
        assert!((c.corrected_range(0.5) - (f(1.0) - 0.5)).abs() < 1e-12);
    }

    #[test]
    fn bad_corrections_are_refused_with_the_reason() {
        assert_eq!(
            RangeCorrection::new(vec![], None),
            Err(RangeCorrectionError::NoCoefficients)
        );
        assert!(matches!(
            RangeCorrection::new(vec![0.0, f64::NAN], None),
            Err(RangeCorrectionError::NonFinite { index: 1, .. })
        ));
        // f(r) = 3 r - 0.5 r^2 turns down at 3 m.
        let e = RangeCorrection::new(vec![0.0, 3.0, -0.5], Some([1.0, 4.0])).expect_err("folds");
        assert!(e.to_string().contains("does not increase"), "{e}");
        assert!(RangeCorrection::new(vec![0.0, 3.0, -0.5], Some([1.0, 2.5])).is_ok());
        assert!(matches!(
            RangeCorrection::new(vec![0.0, 1.0], Some([2.0, 1.0])),
            Err(RangeCorrectionError::BadValidRange { .. })
        ));
    }

    #[test]
    fn files_round_trip_and_bad_files_are_named() {
        let c = RangeCorrection::new(vec![0.0123456789, 1.149425287356322], Some([1.5, 3.0]))
            .expect("valid");
        let text = c.to_yaml();
        assert_eq!(RangeCorrection::parse(&text), Ok(c.clone()));
        let with_report = format!("{text}fit:\n  rms_m: 0.001\ntargets: []\n");
        assert_eq!(RangeCorrection::parse(&with_report), Ok(c));
        let cases = [
            ("format: other\nversion: 1\ncoefficients: [0, 1]\n", "format"),
            (
                "format: livestock_perception/range_correction\nversion: 2\ncoefficients: [0, 1]\n",
                "version",
            ),
            ("format: livestock_perception/range_correction\nversion: 1\n", "no coefficients"),
            (
                "format: livestock_perception/range_correction\nversion: 1\ncoefficients: [0, x]\n",
                "not a number",
            ),
            (
                "format: livestock_perception/range_correction\nversion: 1\ncoefficients: [0, 1]\ncoefficent: 3\n",
                "unknown key",
            ),
            (
                "format: livestock_perception/range_correction\nversion: 1\ncoefficients: [0, 1]\nvalid_range_m: [1]\n",
                "valid_range_m",
            ),
            ("- 1\n- 2\n", "mapping"),
        ];
        for (text, want) in cases {
            let e = RangeCorrection::parse(text).expect_err(want);
            assert!(e.to_string().contains(want), "{want}: {e}");
        }
        let e = RangeCorrection::read(Path::new("/nonexistent/range_correction.yaml"))
            .expect_err("missing");
        assert!(e.to_string().contains("range_correction.yaml"), "{e}");
    }

    #[test]
    fn polynomial_text_reads_right() {
        let c = RangeCorrection::new(vec![-0.01, 1.15, 0.002], None).expect("valid");
        assert_eq!(c.polynomial_text(), "-0.01 + 1.15 r + 0.002 r^2");
        assert!(RangeCorrection::identity().is_identity());
        assert!(!c.is_identity());
    }
}
