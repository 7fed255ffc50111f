//! The nonlinear single-track model (paper (1)–(3), corrected as METHOD.md §7):
//! `β̇ = (F_f + F_r)/(m U) − r`, `ṙ = (a_f F_f − a_r F_r)/J + M/J`, axle force = 2 × tyre force.

use crate::{MagicFormula, TyreParams, VehicleError, VehicleParams};
use serde::{Deserialize, Serialize};
use tsmodel::PremiseMap;

/// Front and rear slip angles (rad).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SlipAngles {
    /// α_f.
    pub front: f64,
    /// α_r.
    pub rear: f64,
}

/// The nonlinear vehicle with its two tyre curves.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SingleTrack {
    /// Geometry, mass, speed.
    pub params: VehicleParams,
    /// One front tyre.
    pub front: MagicFormula,
    /// One rear tyre.
    pub rear: MagicFormula,
    /// Yaw moment (N·m) per unit of the disturbance input d: 1000 when d is in kN·m.
    pub disturbance_unit: f64,
}

impl SingleTrack {
    /// Builds the tyres from the static loads: `D = μ_peak × load`, `B = C_x10 / (C D)`.
    pub fn new(
        params: &VehicleParams,
        tyre: &TyreParams,
        disturbance_unit: f64,
    ) -> Result<Self, VehicleError> {
        params.validate()?;
        tyre.validate()?;
        if !(disturbance_unit.is_finite() && disturbance_unit > 0.0) {
            return Err(VehicleError::Parameter {
                name: "disturbance_unit".into(),
                value: disturbance_unit,
                why: "must be positive".into(),
            });
        }
        let front = MagicFormula::with_initial_slope(
            params.c_f10,
            tyre.shape_c,
            tyre.mu_peak * params.front_tyre_load(),
            tyre.curvature_e,
        );
        let rear = MagicFormula::with_initial_slope(
            params.c_r10,
            tyre.shape_c,
            tyre.mu_peak * params.rear_tyre_load(),
            tyre.curvature_e,
        );
        Ok(Self {
            params: params.clone(),
            front,
            rear,
            disturbance_unit,
        })
    }

    /// Slip angles exactly as (3): `α_f = δ − β − atan(a_f r cos β / U)`,
    /// `α_r = atan(a_r r cos β / U) − β`.
    #[inline]
    pub fn slip_angles(&self, beta: f64, r: f64, delta: f64) -> SlipAngles {
        let p = &self.params;
        let cb = beta.cos();
        SlipAngles {
            front: delta - beta - (p.a_f * r * cb / p.speed).atan(),
            rear: (p.a_r * r * cb / p.speed).atan() - beta,
        }
    }

    /// `[β̇, ṙ]` for state `[β, r]`, total steer δ (rad) and disturbance d (units of
    /// `disturbance_unit`).
    #[inline]
    pub fn derivatives(&self, x: [f64; 2], delta: f64, d: f64) -> [f64; 2] {
        let p = &self.params;
        let s = self.slip_angles(x[0], x[1], delta);
        let f_f = 2.0 * self.front.force(s.front);
        let f_r = 2.0 * self.rear.force(s.rear);
        [
            (f_f + f_r) / (p.mass * p.speed) - x[1],
            (p.a_f * f_f - p.a_r * f_r + self.disturbance_unit * d) / p.yaw_inertia,
        ]
    }
}

impl PremiseMap for SingleTrack {
    /// `ξ = |α_f(x, δ)|` with `u[0] = δ`; the front slip of (3) alone (the rear one is not a
    /// premise, and the runtime evaluates this twice per right-hand side).
    #[inline]
    fn premise(&self, x: &[f64], u: &[f64]) -> f64 {
        self.premise_with(self.state_part(x), x, u)
    }

    /// `α_f − δ = −β − atan(a_f r cos β / U)`.
    #[inline]
    fn state_part(&self, x: &[f64]) -> f64 {
        let p = &self.params;
        -x[0] - (p.a_f * x[1] * x[0].cos() / p.speed).atan()
    }

    #[inline]
    fn premise_with(&self, part: f64, _x: &[f64], u: &[f64]) -> f64 {
        (u[0] + part).abs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn premise_is_the_absolute_front_slip_of_eq_3() {
        let v =
            SingleTrack::new(&VehicleParams::default(), &TyreParams::default(), 1000.0).unwrap();
        for &(beta, r, delta) in &[(0.01, 0.05, 0.0), (-0.1, 0.4, 0.04), (0.2, -0.7, -0.03)] {
            let s = v.slip_angles(beta, r, delta);
            // the same operations in another order: equal to rounding
            let xi = v.premise(&[beta, r], &[delta]);
            assert!(
                (xi - s.front.abs()).abs() <= 1e-15,
                "{xi} vs {}",
                s.front.abs()
            );
            let part = v.state_part(&[beta, r]);
            assert_eq!(v.premise_with(part, &[beta, r], &[delta]), xi);
        }
    }
}
