//! A walking gait for the generated animal: where each foot is at each instant while the
//! body moves along its heading.
//!
//! The walk is the four-beat lateral-sequence walk of cattle and sheep: the feet strike
//! in the order left hind, left fore, right hind, right fore, a quarter of a stride
//! apart ([`FOOTFALL_PHASE`]). Each leg spends `duty_factor` of the stride on the floor
//! (stance) and the rest in the air (swing):
//!
//! - in stance the foot stays where it struck the floor, so relative to the hip it moves
//!   back at the body's speed, from `+reach` to `-reach` with
//!   `reach = duty_factor * stride_m / 2`;
//! - in swing it comes forward again from `-reach` to `+reach` along a smooth (cosine)
//!   profile, lifted off the floor by up to `foot_lift_m` (a half sine).
//!
//! The phase is the distance travelled over the stride length, so a faster walk swings the
//! legs faster and a walk backwards runs the cycle backwards. The leg stays a straight
//! capsule from the hip to the foot (no knee): its length changes a little through the
//! stride. Only the legs move: the trunk, neck and head are rigid, so the truth measured
//! on the trunk ([`super::truth`]) is that of the standing animal at the same place.

use super::barn::AnimalDims;

/// The legs in the order [`super::barn::add_styled_animal`] builds them: left fore,
/// right fore, left hind, right hind.
pub const LEGS: [&str; 4] = ["left_fore", "right_fore", "left_hind", "right_hind"];

/// When in the stride each leg (in [`LEGS`] order) strikes the floor, as a fraction of
/// the stride: the lateral-sequence walk, left hind first.
pub const FOOTFALL_PHASE: [f64; 4] = [0.25, 0.75, 0.0, 0.5];

/// One foot's place relative to standing under its hip, in the body frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Foot {
    /// Along the heading (positive: in front of the hip), m.
    pub forward_m: f64,
    /// Above the floor, m (0 in stance).
    pub lift_m: f64,
}

/// The parameters of the walk.
///
/// | parameter | [`Gait::walk`] default | meaning |
/// |---|---|---|
/// | `stride_m` | the withers height | distance the body travels in one full cycle of a leg |
/// | `duty_factor` | 0.65 | share of the stride a foot is on the floor (a walk: over 0.5) |
/// | `foot_lift_m` | 0.08 x withers height | highest lift of a swinging foot |
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gait {
    pub stride_m: f64,
    pub duty_factor: f64,
    pub foot_lift_m: f64,
}

impl Gait {
    /// A walk scaled to the animal: a stride as long as the animal is tall at the
    /// withers (cattle about 1.4 m, sheep 0.7 m), 65 % stance.
    pub fn walk(dims: &AnimalDims) -> Gait {
        Gait {
            stride_m: dims.withers_height,
            duty_factor: 0.65,
            foot_lift_m: 0.08 * dims.withers_height,
        }
    }

    /// Checks every value, naming the first bad one.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.stride_m.is_finite() && self.stride_m > 0.0) {
            return Err(format!("stride must be > 0 m, got {}", self.stride_m));
        }
        if !(self.duty_factor.is_finite() && self.duty_factor > 0.0 && self.duty_factor < 1.0) {
            return Err(format!(
                "duty factor must be in (0, 1), got {}",
                self.duty_factor
            ));
        }
        if !(self.foot_lift_m.is_finite() && self.foot_lift_m >= 0.0) {
            return Err(format!(
                "foot lift must be >= 0 m, got {}",
                self.foot_lift_m
            ));
        }
        Ok(())
    }

    /// How far a foot reaches in front of (and behind) its hip: half the ground the
    /// body covers while the foot is down.
    pub fn reach_m(&self) -> f64 {
        0.5 * self.duty_factor * self.stride_m
    }

    /// The feet (in [`LEGS`] order) after the body has travelled `distance_m` from
    /// where the cycle starts (the left hind striking the floor).
    pub fn feet(&self, distance_m: f64) -> [Foot; 4] {
        let cycle = distance_m / self.stride_m;
        FOOTFALL_PHASE.map(|strike| self.foot(cycle - strike))
    }

    /// One foot at `phase` strides after it struck the floor.
    fn foot(&self, phase: f64) -> Foot {
        let s = phase.rem_euclid(1.0);
        let reach = self.reach_m();
        if s < self.duty_factor {
            // On the floor: fixed to the ground while the hip passes over it.
            Foot {
                forward_m: reach - 2.0 * reach * s / self.duty_factor,
                lift_m: 0.0,
            }
        } else {
            let u = (s - self.duty_factor) / (1.0 - self.duty_factor);
            let pi_u = std::f64::consts::PI * u;
            Foot {
                forward_m: -reach * pi_u.cos(),
                lift_m: self.foot_lift_m * pi_u.sin(),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::barn::Species;

    fn gait() -> Gait {
        Gait::walk(&AnimalDims::of(Species::Cattle))
    }

    #[test]
    fn a_foot_on_the_floor_stays_where_it_struck() {
        let g = gait();
        // Distance travelled while each foot is down: body + foot offset is constant.
        for (leg, strike) in FOOTFALL_PHASE.iter().enumerate() {
            // Just after the strike (exactly at it, rounding may leave the foot at the end of
            // its swing, a hair above the floor).
            let start = (strike + 3.0) * g.stride_m + 1e-9;
            let ground = start + g.feet(start)[leg].forward_m;
            for k in 0..=20 {
                let d = start + g.duty_factor * g.stride_m * f64::from(k) / 20.0 * 0.999;
                let f = g.feet(d)[leg];
                assert_eq!(f.lift_m, 0.0, "{} at {d}", LEGS[leg]);
                assert!(
                    (d + f.forward_m - ground).abs() < 1e-9,
                    "{} slips",
                    LEGS[leg]
                );
            }
        }
    }

    #[test]
    fn the_cycle_is_continuous_periodic_and_in_the_lateral_sequence() {
        let g = gait();
        let reach = g.reach_m();
        let n = 4000;
        let mut previous = g.feet(0.0);
        for k in 1..=n {
            let d = g.stride_m * f64::from(k) / f64::from(n);
            let feet = g.feet(d);
            for (a, b) in previous.iter().zip(&feet) {
                assert!((a.forward_m - b.forward_m).abs() < 0.01, "a jump at {d}");
                assert!((a.lift_m - b.lift_m).abs() < 0.01, "a jump at {d}");
                assert!(a.forward_m.abs() <= reach + 1e-12);
                assert!(a.lift_m >= 0.0 && a.lift_m <= g.foot_lift_m + 1e-12);
            }
            previous = feet;
        }
        for (a, b) in g.feet(0.3).iter().zip(&g.feet(0.3 + 2.0 * g.stride_m)) {
            assert!((a.forward_m - b.forward_m).abs() < 1e-9);
        }
        // At each strike that leg is at its front reach on the floor.
        for (leg, strike) in FOOTFALL_PHASE.iter().enumerate() {
            let f = g.feet(strike * g.stride_m + 1e-12)[leg];
            assert!((f.forward_m - reach).abs() < 1e-9 && f.lift_m == 0.0);
        }
        // A walk: at any time at least two feet are down.
        for k in 0..200 {
            let feet = g.feet(g.stride_m * f64::from(k) / 200.0);
            assert!(feet.iter().filter(|f| f.lift_m == 0.0).count() >= 2);
        }
    }

    #[test]
    fn bad_parameters_are_named() {
        let mut g = gait();
        assert_eq!(g.validate(), Ok(()));
        g.duty_factor = 1.0;
        assert!(g.validate().expect_err("duty 1").contains("duty"));
        g = gait();
        g.stride_m = f64::NAN;
        assert!(g.validate().expect_err("NaN stride").contains("stride"));
        g = gait();
        g.foot_lift_m = -0.1;
        assert!(g.validate().expect_err("negative lift").contains("lift"));
    }
}
