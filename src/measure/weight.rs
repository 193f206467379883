//! Live weight from heart girth and body length: published formulas, per species.
//! Every result is an **estimate** (the formulas depend on breed, age, season and
//! condition), published in `estimated_weight_kg`, never a measurement.
//!
//! - Cattle (default `schaeffer`): Schaeffer's formula, W(lb) = HG(in)^2 x L(in) / 300,
//!   with L from the point of shoulder to the pin bone. In SI units
//!   W(kg) = HG(m)^2 x L(m) x 1e6 / 10838 (1/300 lb/in^3 is 1/10838 kg/cm^3). Reported
//!   R^2 0.97 on Holstein heifers aged 3 to 33 months, overestimating by 23 to 80 kg
//!   between 8 and 33 months (J. Agric. Univ. Puerto Rico).
//! - Sheep (default `quadratic`): Canul-Solis et al. (Rev. Colomb. Cienc. Pecu.),
//!   Pelibuey males, n = 415: LW(kg) = -1.74 + 0.19 HG(cm) + 0.008 HG(cm)^2 (r = 0.94).
//!
//! The coefficients are parameters (`weight.cattle_divisor`, `weight.sheep_coefficients`)
//! so a user can put in the fit for their own herd.

use super::Species;
use crate::params::{ParamError, ParamSpec, ParamValue, Params};

/// Schaeffer's divisor in SI units: W(kg) = HG(m)^2 L(m) 1e6 / divisor.
pub const SCHAEFFER_DIVISOR_SI: f64 = 10838.0;

/// Canul-Solis et al.'s quadratic in HG (cm): c0 + c1 HG + c2 HG^2, kg.
pub const SHEEP_QUADRATIC: [f64; 3] = [-1.74, 0.19, 0.008];

/// The formulas' coefficients.
#[derive(Debug, Clone, PartialEq)]
pub struct WeightParams {
    pub cattle_divisor: f64,
    pub sheep_coefficients: [f64; 3],
}

impl Default for WeightParams {
    fn default() -> Self {
        WeightParams {
            cattle_divisor: SCHAEFFER_DIVISOR_SI,
            sheep_coefficients: SHEEP_QUADRATIC,
        }
    }
}

impl WeightParams {
    pub fn from_params(p: &Params) -> Result<WeightParams, ParamError> {
        let divisor = p.f64("weight.cattle_divisor")?;
        if !(divisor.is_finite() && divisor > 0.0) {
            return Err(ParamError::Invalid {
                name: "weight.cattle_divisor".into(),
                reason: "must be > 0".into(),
                value: divisor.to_string(),
            });
        }
        let c = p.f64s("weight.sheep_coefficients")?;
        let sheep_coefficients: [f64; 3] = match c {
            [a, b, c] if [a, b, c].iter().all(|v| v.is_finite()) => [*a, *b, *c],
            _ => {
                return Err(ParamError::Invalid {
                    name: "weight.sheep_coefficients".into(),
                    reason: "must be three finite numbers [c0, c1, c2] (kg, HG in cm)".into(),
                    value: format!("{c:?}"),
                })
            }
        };
        Ok(WeightParams {
            cattle_divisor: divisor,
            sheep_coefficients,
        })
    }
}

/// The `weight.*` parameter declarations.
pub fn param_specs() -> Vec<ParamSpec> {
    let d = WeightParams::default();
    vec![
        ParamSpec::new(
            "weight.cattle_divisor",
            ParamValue::Double(d.cattle_divisor),
            "cattle weight estimate W(kg) = HG(m)^2 L(m) 1e6 / this (Schaeffer: 10838), > 0",
        ),
        ParamSpec::new(
            "weight.sheep_coefficients",
            ParamValue::DoubleArray(d.sheep_coefficients.to_vec()),
            "sheep weight estimate c0 + c1 HG + c2 HG^2 (kg, HG in cm; Canul-Solis et al.)",
        ),
    ]
}

/// The weight estimate in kg from heart girth and body length (m); NaN when an input
/// is NaN or the formula gives no positive weight.
pub fn estimate_kg(species: Species, girth_m: f64, length_m: f64, p: &WeightParams) -> f64 {
    let w = match species {
        Species::Cattle => girth_m * girth_m * length_m * 1e6 / p.cattle_divisor,
        Species::Sheep => {
            let hg = girth_m * 100.0;
            let [c0, c1, c2] = p.sheep_coefficients;
            c0 + c1 * hg + c2 * hg * hg
        }
    };
    if w.is_finite() && w > 0.0 {
        w
    } else {
        f64::NAN
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schaeffer_in_si_matches_the_imperial_form() {
        // 70 in girth, 60 in length: 70^2 * 60 / 300 = 980 lb = 444.5 kg.
        let (hg, l) = (70.0 * 0.0254, 60.0 * 0.0254);
        let kg = estimate_kg(Species::Cattle, hg, l, &WeightParams::default());
        let lb = 70.0f64.powi(2) * 60.0 / 300.0;
        assert!((kg - lb * 0.453_592_37).abs() / kg < 1e-3, "{kg}");
    }

    #[test]
    fn sheep_quadratic_and_nan() {
        let kg = estimate_kg(Species::Sheep, 0.80, f64::NAN, &WeightParams::default());
        assert!((kg - (-1.74 + 0.19 * 80.0 + 0.008 * 6400.0)).abs() < 1e-9);
        assert!(estimate_kg(Species::Cattle, f64::NAN, 1.0, &WeightParams::default()).is_nan());
    }
}
