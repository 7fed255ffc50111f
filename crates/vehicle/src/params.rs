//! Table 1 of the paper and the tyre/fit choices of METHOD.md §7. Every value is overridable
//! from the case file.

use crate::VehicleError;
use serde::{Deserialize, Serialize};

/// Gravitational acceleration (m/s²) used for the static axle loads.
pub const G: f64 = 9.81;

/// Vehicle parameters (paper Table 1).
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleParams {
    /// Mass m (kg).
    pub mass: f64,
    /// Yaw moment of inertia J (kg·m²).
    pub yaw_inertia: f64,
    /// Distance from the centre of gravity to the front axle a_f (m).
    pub a_f: f64,
    /// Distance from the centre of gravity to the rear axle a_r (m).
    pub a_r: f64,
    /// Longitudinal speed U (m/s).
    pub speed: f64,
    /// Small-slip cornering stiffness of one front tyre C_f10 (N/rad).
    pub c_f10: f64,
    /// Large-slip cornering stiffness of one front tyre C_f20 (N/rad), Table 1.
    pub c_f20: f64,
    /// Small-slip cornering stiffness of one rear tyre C_r10 (N/rad).
    pub c_r10: f64,
    /// Large-slip cornering stiffness of one rear tyre C_r20 (N/rad), Table 1.
    pub c_r20: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            mass: 1500.0,
            yaw_inertia: 3000.0,
            a_f: 1.3,
            a_r: 1.2,
            speed: 20.0,
            c_f10: 60712.0,
            c_f20: 4812.0,
            c_r10: 60088.0,
            c_r20: 3455.0,
        }
    }
}

fn positive(name: &str, value: f64) -> Result<(), VehicleError> {
    if !(value.is_finite() && value > 0.0) {
        return Err(VehicleError::Parameter {
            name: name.into(),
            value,
            why: "must be a positive finite number".into(),
        });
    }
    Ok(())
}

impl VehicleParams {
    /// Checks every parameter is physical.
    pub fn validate(&self) -> Result<(), VehicleError> {
        for (name, v) in [
            ("mass", self.mass),
            ("yaw_inertia", self.yaw_inertia),
            ("a_f", self.a_f),
            ("a_r", self.a_r),
            ("speed", self.speed),
            ("c_f10", self.c_f10),
            ("c_f20", self.c_f20),
            ("c_r10", self.c_r10),
            ("c_r20", self.c_r20),
        ] {
            positive(name, v)?;
        }
        Ok(())
    }

    /// Static load on one front tyre, `m g a_r / (2 (a_f + a_r))` (N).
    pub fn front_tyre_load(&self) -> f64 {
        self.mass * G * self.a_r / (2.0 * (self.a_f + self.a_r))
    }

    /// Static load on one rear tyre, `m g a_f / (2 (a_f + a_r))` (N).
    pub fn rear_tyre_load(&self) -> f64 {
        self.mass * G * self.a_f / (2.0 * (self.a_f + self.a_r))
    }
}

/// Magic-formula shape (METHOD.md §7): `F = D sin(C atan(B(1−E)α + E atan(Bα)))`.
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TyreParams {
    /// Road friction coefficient μ_peak (D = μ_peak × static tyre load).
    pub mu_peak: f64,
    /// Shape factor C.
    pub shape_c: f64,
    /// Curvature factor E.
    pub curvature_e: f64,
}

impl Default for TyreParams {
    fn default() -> Self {
        Self {
            mu_peak: 1.0,
            shape_c: 1.3,
            curvature_e: -1.0,
        }
    }
}

impl TyreParams {
    /// Checks ranges: μ_peak > 0, 0 < C < 2 (so the curve has a peak below 90°), E ≤ 1.
    pub fn validate(&self) -> Result<(), VehicleError> {
        positive("mu_peak", self.mu_peak)?;
        positive("shape_c", self.shape_c)?;
        if self.shape_c >= 2.0 {
            return Err(VehicleError::Parameter {
                name: "shape_c".into(),
                value: self.shape_c,
                why: "must be below 2".into(),
            });
        }
        if !(self.curvature_e.is_finite() && self.curvature_e <= 1.0) {
            return Err(VehicleError::Parameter {
                name: "curvature_e".into(),
                value: self.curvature_e,
                why: "must be finite and ≤ 1".into(),
            });
        }
        Ok(())
    }
}

/// The most tyre-curve samples a fit may ask for: the LM fit's cost is linear in them (251
/// samples take about 0.6 s), so this bounds a fit to well under a minute.
pub const MAX_FIT_SAMPLES: usize = 10_000;

/// T–S fit settings (METHOD.md §7).
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitParams {
    /// Upper end of the |α| range (rad).
    pub slip_max: f64,
    /// Number of samples on [0, slip_max] (10 to [`MAX_FIT_SAMPLES`]).
    pub samples: usize,
    /// Relative stiffness deviations d_i of eq. (6), one per rule (0: no uncertainty).
    pub stiffness_deviation: Vec<f64>,
}

impl Default for FitParams {
    fn default() -> Self {
        Self {
            slip_max: 0.25,
            samples: 251,
            stiffness_deviation: vec![0.0, 0.0],
        }
    }
}

impl FitParams {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), VehicleError> {
        positive("slip_max", self.slip_max)?;
        if self.slip_max >= std::f64::consts::FRAC_PI_2 {
            return Err(VehicleError::Parameter {
                name: "slip_max".into(),
                value: self.slip_max,
                why: "must be below π/2 rad".into(),
            });
        }
        if !(10..=MAX_FIT_SAMPLES).contains(&self.samples) {
            return Err(VehicleError::Parameter {
                name: "samples".into(),
                value: self.samples as f64,
                why: format!(
                    "need 10 to {MAX_FIT_SAMPLES} (the fit's cost grows with the samples: 251 take about 0.6 s)"
                ),
            });
        }
        if self.stiffness_deviation.len() != 2 {
            return Err(VehicleError::Parameter {
                name: "stiffness_deviation".into(),
                value: self.stiffness_deviation.len() as f64,
                why: "needs one value per rule (2)".into(),
            });
        }
        for &d in &self.stiffness_deviation {
            if !(d.is_finite() && (0.0..1.0).contains(&d)) {
                return Err(VehicleError::Parameter {
                    name: "stiffness_deviation".into(),
                    value: d,
                    why: "must be in [0, 1)".into(),
                });
            }
        }
        Ok(())
    }
}

/// The operating range a design must cover (issue 13, METHOD.md §7a): speed and road friction.
///
/// Speed U is measured but enters the model through `1/U` and `1/U²`; the design treats it as a
/// polytopic parameter (vertices of the triangle that contains the arc `(1/U, 1/U²)`, see
/// [`crate::speed_corners`]), valid for any speed profile inside the range, time-varying
/// included. Friction μ is not measured; the magic formula is self-similar in μ
/// (`F(α; μ) = μ F(α/μ; 1)`), so the T–S model fitted at the case's μ_ref is exact at every μ
/// with the premise `|α_f| μ_ref / μ` — friction moves the operating point along the rules,
/// which the observer's and controller's all-pairs / relaxed conditions already cover for any
/// membership; it shrinks the validity domain to `|α| ≤ slip_max μ_min / μ_ref`.
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatingRange {
    /// `[U_min, U_max]` (m/s); the case's `[vehicle] speed` must lie inside.
    pub speed: [f64; 2],
    /// `[μ_min, μ_max]`; the case's `[tyre] mu_peak` (μ_ref) must lie inside.
    pub mu_peak: [f64; 2],
}

impl OperatingRange {
    /// Checks `0 < low ≤ high` for both ranges and that the nominal speed and friction lie
    /// inside.
    pub fn validate(&self, nominal_speed: f64, nominal_mu: f64) -> Result<(), VehicleError> {
        for (name, [lo, hi], nominal) in [
            ("speed", self.speed, nominal_speed),
            ("mu_peak", self.mu_peak, nominal_mu),
        ] {
            positive(name, lo)?;
            positive(name, hi)?;
            if lo > hi {
                return Err(VehicleError::Parameter {
                    name: name.into(),
                    value: lo,
                    why: format!("range [{lo}, {hi}]: lower end above upper end"),
                });
            }
            if !(lo..=hi).contains(&nominal) {
                return Err(VehicleError::Parameter {
                    name: name.into(),
                    value: nominal,
                    why: format!("the nominal value must lie inside the range [{lo}, {hi}]"),
                });
            }
        }
        Ok(())
    }
}
