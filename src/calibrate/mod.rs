//! Range calibration, the cattle paper's fitting function: from frames of calibration
//! targets at known places (a [`Targets`] description the user writes), fit
//! `r_true = f(r_measured)`, a polynomial in the range from the optical centre, which the
//! filter's `range_correction` stage then applies to every point.
//!
//! The method:
//! 1. In every frame, each target is found and its range measured from geometry
//!    ([`detect`]: spheres by RANSAC and least squares, cubes by their front face's
//!    plane), along a ray, together with the described (true) range along the same ray.
//! 2. Every (measured, true) pair of every frame enters a least-squares polynomial fit of
//!    degree `degree` (SVD).
//! 3. The report gives the coefficients, each target's mean measured, true and corrected
//!    ranges and residual, the fit's RMS, and why any target was not found.
//!
//! Why degree 1 by default: a time-of-flight camera's systematic range error is mostly a
//! scale (modulation frequency, the cattle paper's "10-17 % short") and an offset (signal
//! delay), both linear in the range; a line is fixed by two targets and checked by the
//! rest. Degree 2 also takes a slow bend (ToF "wiggling" is periodic; a parabola catches
//! its trend over 1.5-3 m) but needs targets spread over the whole working range and
//! extrapolates worse, so it is an option (`degree:=2`), not the default.
//!
//! Errors: no target found, fewer than `min_targets` found (or fewer than `degree + 1`),
//! targets too close in range to fix the polynomial, and a fit that would fold ranges
//! (not increasing) each stop the calibration with a [`CalibrateError`] naming the
//! numbers. Checked against: synthetic targets scaled by a known factor
//! ([`detect`]'s tests), and in `tests/calibrate.rs` the simulator's calibration scene with
//! a 13 % short bias (corrected target ranges within 0.2 % of truth) and a held-out
//! barn frame compared point by point with an unbiased camera's.

pub mod detect;
pub mod targets;

use crate::cloud::Cloud;
use crate::filter::range_correction::{RangeCorrection, RangeCorrectionError};
use crate::params::{ParamError, ParamSpec, ParamValue, Params};
pub use detect::{DetectParams, Measurement};
use nalgebra::{DMatrix, DVector};
pub use targets::{Target, Targets, TargetsError};
use thiserror::Error;

/// Why a calibration could not be fitted.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CalibrateError {
    #[error("no frames to calibrate from")]
    NoFrames,
    #[error("the targets are described in frame '{targets}' but the clouds are in '{cloud}'")]
    WrongFrame { targets: String, cloud: String },
    /// Not one target was found in any frame.
    #[error("no calibration target found in {frames} frame(s): {reasons}")]
    NoTargetsFound { frames: usize, reasons: String },
    #[error("only {found} of {described} calibration targets found ({names}); the fit needs at least {needed}: {reasons}")]
    TooFewTargets {
        found: usize,
        described: usize,
        needed: usize,
        names: String,
        reasons: String,
    },
    /// The targets do not fix the polynomial.
    #[error("degenerate fit: {0}")]
    Degenerate(String),
    /// The fitted polynomial is not a usable correction.
    #[error("the fitted correction is not usable: {0}")]
    Unusable(#[from] RangeCorrectionError),
}

/// The calibration's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrateParams {
    /// Degree of the polynomial `f` (1: scale and offset).
    pub degree: usize,
    /// Fewest targets found for a fit (at least `degree + 1` in any case).
    pub min_targets: usize,
    /// Smallest spread of the found targets' ranges, as a fraction of their mean range.
    pub min_range_spread: f64,
    pub detect: DetectParams,
}

impl Default for CalibrateParams {
    fn default() -> Self {
        CalibrateParams {
            degree: 1,
            min_targets: 3,
            min_range_spread: 0.1,
            detect: DetectParams::default(),
        }
    }
}

impl CalibrateParams {
    /// The settings the parameters describe (see [`param_specs`]).
    pub fn from_params(p: &Params) -> Result<CalibrateParams, ParamError> {
        let invalid = |name: &str, reason: &str, value: String| ParamError::Invalid {
            name: name.into(),
            reason: reason.into(),
            value,
        };
        let degree = p.usize("degree")?;
        if !(1..=3).contains(&degree) {
            return Err(invalid("degree", "must be 1, 2 or 3", degree.to_string()));
        }
        let fraction = |name: &str, lo: f64, hi: f64| -> Result<f64, ParamError> {
            let v = p.f64(name)?;
            if v > lo && v <= hi {
                Ok(v)
            } else {
                Err(invalid(
                    name,
                    &format!("must be in ({lo}, {hi}]"),
                    v.to_string(),
                ))
            }
        };
        let positive_usize = |name: &str| -> Result<usize, ParamError> {
            match p.usize(name)? {
                0 => Err(invalid(name, "must be >= 1", "0".into())),
                v => Ok(v),
            }
        };
        Ok(CalibrateParams {
            degree,
            min_targets: positive_usize("min_targets")?,
            min_range_spread: fraction("min_range_spread", 0.0, 1.0)?,
            detect: DetectParams {
                footprint: fraction("footprint", 0.0, 1.0)?,
                max_range_error: fraction("max_range_error", 0.0, 0.9)?,
                threshold_m: fraction("ransac.threshold", 0.0, 1.0)?,
                iterations: positive_usize("ransac.iterations")?,
                min_points: positive_usize("min_points")?.max(4),
                normal_tolerance_deg: fraction("normal_tolerance_deg", 0.0, 90.0)?,
                fit_radius: p.bool("fit_radius")?,
                seed: p.i64("seed")? as u64,
            },
        })
    }
}

/// The `calibrate` tool's parameters, with their defaults.
pub fn param_specs() -> Vec<ParamSpec> {
    let c = CalibrateParams::default();
    let d = &c.detect;
    let dbl = |n: &str, v: f64, doc: &str| ParamSpec::new(n, ParamValue::Double(v), doc);
    let int = |n: &str, v: usize, doc: &str| ParamSpec::new(n, ParamValue::Integer(v as i64), doc);
    vec![
        ParamSpec::new(
            "targets_file",
            ParamValue::String("launch_configs/calibration_targets.yaml".into()),
            "the calibration target description (kinds, sizes, true positions in the camera frame)",
        ),
        int(
            "degree",
            c.degree,
            "degree of r_true = f(r_measured) (1: scale and offset; 2, 3)",
        ),
        int(
            "min_targets",
            c.min_targets,
            "fewest targets found for a fit (and at least degree + 1)",
        ),
        dbl(
            "min_range_spread",
            c.min_range_spread,
            "the found targets' ranges must spread over this fraction of their mean",
        ),
        int(
            "max_frames",
            0,
            "use at most this many frames of the bag (0: all)",
        ),
        dbl(
            "footprint",
            d.footprint,
            "fraction of a target's size whose rays are searched (keeps off its silhouette)",
        ),
        dbl(
            "max_range_error",
            d.max_range_error,
            "points within this fraction of a target's true range are candidates",
        ),
        dbl(
            "ransac.threshold",
            d.threshold_m,
            "inlier distance to a fitted sphere or plane, m",
        ),
        int(
            "ransac.iterations",
            d.iterations,
            "RANSAC samples per target and frame",
        ),
        int(
            "min_points",
            d.min_points,
            "fewest points on a target for it to count as found",
        ),
        dbl(
            "normal_tolerance_deg",
            d.normal_tolerance_deg,
            "a cube's fitted front face may turn this far from the described one",
        ),
        ParamSpec::new(
            "fit_radius",
            ParamValue::Bool(d.fit_radius),
            "fit spheres' radii (true) or hold them at the described radius",
        ),
        ParamSpec::new(
            "seed",
            ParamValue::Integer(0),
            "RANSAC seed (a fit is reproducible)",
        ),
    ]
}

/// One target's results over the frames.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetResult {
    pub name: String,
    pub kind: &'static str,
    /// The frames it was found in, with its measurement.
    pub measurements: Vec<(usize, Measurement)>,
    /// The frames it was not found in, with the reason.
    pub missed: Vec<(usize, String)>,
}

impl TargetResult {
    pub fn found(&self) -> bool {
        !self.measurements.is_empty()
    }

    fn mean(&self, f: impl Fn(&Measurement) -> f64) -> f64 {
        self.measurements.iter().map(|(_, m)| f(m)).sum::<f64>() / self.measurements.len() as f64
    }

    /// Mean measured range over the frames, m.
    pub fn measured_range_m(&self) -> f64 {
        self.mean(|m| m.measured_range_m)
    }

    /// Mean true range over the frames, m.
    pub fn true_range_m(&self) -> f64 {
        self.mean(|m| m.true_range_m)
    }

    /// Mean corrected range over the frames, m.
    pub fn corrected_range_m(&self, f: &RangeCorrection) -> f64 {
        self.mean(|m| f.corrected_range(m.measured_range_m))
    }

    /// Mean of corrected minus true range, m.
    pub fn residual_m(&self, f: &RangeCorrection) -> f64 {
        self.mean(|m| f.corrected_range(m.measured_range_m) - m.true_range_m)
    }

    /// Mean residual relative to the true range, percent.
    pub fn residual_percent(&self, f: &RangeCorrection) -> f64 {
        100.0
            * self
                .mean(|m| (f.corrected_range(m.measured_range_m) - m.true_range_m) / m.true_range_m)
    }
}

/// A fitted calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    pub correction: RangeCorrection,
    pub degree: usize,
    pub frames: usize,
    pub frame_id: String,
    pub targets: Vec<TargetResult>,
    /// RMS of corrected minus true over every (target, frame) pair, m.
    pub rms_m: f64,
    /// RMS of the relative residuals, percent.
    pub rms_percent: f64,
    /// Largest relative residual of one pair, percent.
    pub max_abs_percent: f64,
    /// RMS of the raw (uncorrected) relative errors, percent.
    pub raw_rms_percent: f64,
}

/// Finds the targets in every frame and fits the correction.
pub fn calibrate(
    frames: &[Cloud],
    targets: &Targets,
    params: &CalibrateParams,
) -> Result<Calibration, CalibrateError> {
    if frames.is_empty() {
        return Err(CalibrateError::NoFrames);
    }
    let frame_id = frames[0].frame_id.clone();
    if let Some(want) = &targets.frame_id {
        if let Some(other) = frames
            .iter()
            .find(|f| !f.frame_id.is_empty() && &f.frame_id != want)
        {
            return Err(CalibrateError::WrongFrame {
                targets: want.clone(),
                cloud: other.frame_id.clone(),
            });
        }
    }
    let mut results: Vec<TargetResult> = targets
        .targets
        .iter()
        .map(|t| TargetResult {
            name: t.name.clone(),
            kind: t.kind(),
            measurements: Vec::new(),
            missed: Vec::new(),
        })
        .collect();
    for (i, frame) in frames.iter().enumerate() {
        for (t, result) in targets.targets.iter().zip(&mut results) {
            let detect = DetectParams {
                seed: params.detect.seed.wrapping_add(i as u64),
                ..params.detect.clone()
            };
            match detect::measure(frame.points(), t, &detect) {
                Ok(m) => result.measurements.push((i, m)),
                Err(reason) => result.missed.push((i, reason)),
            }
        }
    }
    let reasons = |rs: &[TargetResult]| {
        rs.iter()
            .filter(|r| !r.found())
            .map(|r| {
                format!(
                    "{}: {}",
                    r.name,
                    r.missed.first().map_or("", |(_, s)| s.as_str())
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    };
    let found: Vec<&TargetResult> = results.iter().filter(|r| r.found()).collect();
    if found.is_empty() {
        return Err(CalibrateError::NoTargetsFound {
            frames: frames.len(),
            reasons: reasons(&results),
        });
    }
    let needed = params.min_targets.max(params.degree + 1);
    if found.len() < needed {
        return Err(CalibrateError::TooFewTargets {
            found: found.len(),
            described: results.len(),
            needed,
            names: found
                .iter()
                .map(|r| r.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            reasons: reasons(&results),
        });
    }
    let ranges: Vec<f64> = found.iter().map(|r| r.measured_range_m()).collect();
    let lo = ranges.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = ranges.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mean = ranges.iter().sum::<f64>() / ranges.len() as f64;
    if hi - lo < params.min_range_spread * mean {
        return Err(CalibrateError::Degenerate(format!(
            "the {} targets found span only {:.3} m of measured range ({lo:.3}-{hi:.3} m); place them at least {:.2} m apart in range (min_range_spread {})",
            found.len(),
            hi - lo,
            params.min_range_spread * mean,
            params.min_range_spread
        )));
    }
    let pairs: Vec<(f64, f64)> = found
        .iter()
        .flat_map(|r| {
            r.measurements
                .iter()
                .map(|(_, m)| (m.measured_range_m, m.true_range_m))
        })
        .collect();
    let coefficients = fit_polynomial(&pairs, params.degree)?;
    let lo_all = pairs.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let hi_all = pairs.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    let correction = RangeCorrection::new(coefficients, Some([lo_all, hi_all]))?;
    let n = pairs.len() as f64;
    let rms_m = (pairs
        .iter()
        .map(|&(m, t)| (correction.corrected_range(m) - t).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    let rel: Vec<f64> = pairs
        .iter()
        .map(|&(m, t)| 100.0 * (correction.corrected_range(m) - t) / t)
        .collect();
    let rms_percent = (rel.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
    let max_abs_percent = rel.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let raw_rms_percent = (pairs
        .iter()
        .map(|&(m, t)| (100.0 * (m - t) / t).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    Ok(Calibration {
        correction,
        degree: params.degree,
        frames: frames.len(),
        frame_id,
        targets: results,
        rms_m,
        rms_percent,
        max_abs_percent,
        raw_rms_percent,
    })
}

/// Least-squares `c` of `t = sum c_k m^k` over the (m, t) pairs.
fn fit_polynomial(pairs: &[(f64, f64)], degree: usize) -> Result<Vec<f64>, CalibrateError> {
    let cols = degree + 1;
    if pairs.len() < cols {
        return Err(CalibrateError::Degenerate(format!(
            "{} measurements cannot fix {cols} coefficients",
            pairs.len()
        )));
    }
    // Columns in (m / scale)^k keep the system well conditioned; c_k is rescaled after.
    let scale = pairs
        .iter()
        .map(|p| p.0.abs())
        .fold(0.0, f64::max)
        .max(1e-9);
    let a = DMatrix::from_fn(pairs.len(), cols, |i, k| {
        (pairs[i].0 / scale).powi(k as i32)
    });
    let b = DVector::from_iterator(pairs.len(), pairs.iter().map(|p| p.1));
    let svd = a.svd(true, true);
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    if smin.is_nan() || smin <= 1e-9 * smax {
        return Err(CalibrateError::Degenerate(format!(
            "the measured ranges do not fix a degree-{degree} polynomial (singular values {smin:.3e} / {smax:.3e})"
        )));
    }
    let x = svd
        .solve(&b, 1e-12 * smax)
        .map_err(|e| CalibrateError::Degenerate(e.to_string()))?;
    Ok((0..cols).map(|k| x[k] / scale.powi(k as i32)).collect())
}

impl Calibration {
    /// The range correction file (`livestock_perception/range_correction`, version 1):
    /// the correction's keys, then the report (`frame_id`, `source`, `fit`, `targets`).
    /// `source` says where the frames came from (one line, e.g. the bag and topic).
    pub fn to_yaml(&self, source: &str) -> String {
        let f = &self.correction;
        let mut s = String::from(
            "# Range correction fitted by calibrate (livestock_perception). Apply it with the\n# filter's range_correction stage: -p chain:=\"[range_correction, crop, ...]\" -p range_correction.file:=THIS_FILE\n",
        );
        s.push_str(&f.to_yaml());
        s.push_str(&format!("frame_id: {}\n", yaml_string(&self.frame_id)));
        s.push_str(&format!("source: {}\n", yaml_string(source)));
        let found = self.targets.iter().filter(|t| t.found()).count();
        let pairs: usize = self.targets.iter().map(|t| t.measurements.len()).sum();
        s.push_str(&format!(
            "fit:\n  degree: {}\n  polynomial: {}\n  frames: {}\n  targets_found: {found}\n  targets_described: {}\n  measurements: {pairs}\n  rms_m: {:.6}\n  rms_percent: {:.4}\n  max_abs_percent: {:.4}\n  raw_rms_percent: {:.4}  # before correction\n",
            self.degree,
            yaml_string(&f.polynomial_text()),
            self.frames,
            self.targets.len(),
            self.rms_m,
            self.rms_percent,
            self.max_abs_percent,
            self.raw_rms_percent,
        ));
        s.push_str("targets:\n");
        for t in &self.targets {
            s.push_str(&format!(
                "  - name: {}\n    kind: {}\n",
                yaml_string(&t.name),
                t.kind
            ));
            s.push_str(&format!("    frames_found: {}\n", t.measurements.len()));
            if t.found() {
                let points = t.measurements.iter().map(|(_, m)| m.points).sum::<usize>()
                    / t.measurements.len();
                s.push_str(&format!(
                    "    points: {points}  # per frame, mean\n    true_range_m: {:.5}\n    measured_range_m: {:.5}\n    raw_error_percent: {:.3}\n    corrected_range_m: {:.5}\n    residual_m: {:.5}\n    residual_percent: {:.4}\n",
                    t.true_range_m(),
                    t.measured_range_m(),
                    100.0 * (t.measured_range_m() - t.true_range_m()) / t.true_range_m(),
                    t.corrected_range_m(f),
                    t.residual_m(f),
                    t.residual_percent(f),
                ));
                if t.measurements
                    .iter()
                    .all(|(_, m)| m.fitted_radius_m.is_some())
                {
                    let r = t.mean(|m| m.fitted_radius_m.unwrap_or(f64::NAN));
                    s.push_str(&format!("    fitted_radius_m: {r:.4}\n"));
                }
                let rms = t.mean(|m| m.fit_rms_m);
                s.push_str(&format!("    fit_rms_m: {rms:.5}\n"));
                let ratio = t.mean(|m| m.surface_range_ratio);
                s.push_str(&format!(
                    "    surface_range_ratio: {ratio:.5}  # the fitted surface's range over the described one's\n"
                ));
            }
            if let Some((frame, reason)) = t.missed.first() {
                s.push_str(&format!(
                    "    not_found: {}\n",
                    yaml_string(&format!(
                        "{} frame(s), first frame {frame}: {reason}",
                        t.missed.len()
                    ))
                ));
            }
        }
        s
    }
}

/// A YAML double-quoted string.
fn yaml_string(s: &str) -> String {
    let mut out = String::from("\"");
    for ch in s.chars() {
        match ch {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c if c.is_control() => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polynomials_are_recovered() {
        let pairs: Vec<(f64, f64)> = (0..8)
            .map(|i| {
                let m = 1.4 + 0.2 * i as f64;
                (m, 0.02 + 1.15 * m - 0.01 * m * m)
            })
            .collect();
        let c = fit_polynomial(&pairs, 2).expect("fits");
        for (got, want) in c.iter().zip([0.02, 1.15, -0.01]) {
            assert!((got - want).abs() < 1e-9, "{c:?}");
        }
        let c = fit_polynomial(&pairs[..2], 1).expect("a line through two points");
        assert_eq!(c.len(), 2);
        assert!(matches!(
            fit_polynomial(&[(2.0, 2.3), (2.0, 2.3), (2.0, 2.3)], 1),
            Err(CalibrateError::Degenerate(_))
        ));
        assert!(matches!(
            fit_polynomial(&pairs[..2], 2),
            Err(CalibrateError::Degenerate(_))
        ));
    }

    #[test]
    fn declared_defaults_are_the_defaults_and_bad_values_are_named() {
        use crate::params::ParamOverride;
        let resolve = |o: &[(&str, &str)]| {
            let o: Vec<ParamOverride> = o
                .iter()
                .map(|(n, v)| ParamOverride {
                    node: None,
                    name: n.to_string(),
                    value: ParamValue::parse(v).expect("parses"),
                })
                .collect();
            let p = Params::resolve(&param_specs(), "/barn/calibrate", "calibrate", &[], &o)
                .expect("types fit");
            CalibrateParams::from_params(&p)
        };
        assert_eq!(resolve(&[]), Ok(CalibrateParams::default()));
        let p = resolve(&[("degree", "2"), ("fit_radius", "false")]).expect("valid");
        assert_eq!((p.degree, p.detect.fit_radius), (2, false));
        for (name, value) in [
            ("degree", "0"),
            ("degree", "4"),
            ("footprint", "1.5"),
            ("max_range_error", "0"),
            ("ransac.threshold", "-0.01"),
            ("ransac.iterations", "0"),
            ("min_targets", "0"),
            ("normal_tolerance_deg", "95.0"),
        ] {
            let e = resolve(&[(name, value)]).expect_err(name);
            assert!(e.to_string().contains(&format!("'{name}'")), "{name}: {e}");
        }
    }

    #[test]
    fn yaml_strings_are_quoted() {
        assert_eq!(yaml_string("a \"b\"\\"), "\"a \\\"b\\\"\\\\\"");
    }
}
