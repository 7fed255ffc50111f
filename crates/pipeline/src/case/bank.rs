//! `[bank]`: the ESC sensor cluster and its bank of observers (issue 14, METHOD.md §3d, §10a).
//! With this section the case's loop is closed on the bank: the two gyros of `[model]` plus a
//! lateral accelerometer, one observer per fault hypothesis, residuals, thresholds calibrated on
//! fault-free runs, and the FTC law on the isolated hypothesis' estimate.

use serde::{Deserialize, Serialize};

/// `[bank]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct BankSection {
    /// The sensor cluster; only `"esc-cluster"` (gyro 1, gyro 2, accelerometer a_y / U_0).
    pub sensors: String,
    /// Fault hypotheses: sets of 1-based sensors that may be faulty; `[]` is "no fault".
    pub hypotheses: Vec<Vec<usize>>,
    /// Time constant τ_f of the residual filters (s).
    pub filter_tau: f64,
    /// Debounce T_d (s).
    pub debounce: f64,
    /// Hysteresis: an alarm clears below `release · τ_k`.
    pub release: f64,
    /// No decision before this time (s).
    pub warmup: f64,
    /// τ_k = factor × the largest fault-free peak of ρ_k over the calibration runs (> 1).
    pub threshold_factor: f64,
    /// Fault-free calibration runs (sampled like the campaign's, from their own seed stream).
    pub calibration_runs: usize,
    /// Seed of the calibration stream.
    pub calibration_seed: u64,
    /// Sample period of the ECU loop (s); the plant is integrated by RK4 with the input held.
    pub sample: f64,
    /// Adaptive thresholds τ_k(t) = a_k + b_k e(t) (METHOD.md §10a, `sim::bank::Excitation`);
    /// false: fixed thresholds (b_k = 0).
    pub adaptive: bool,
    /// Time constant τ_e (s) of the excitation filter.
    pub excitation_tau: f64,
    /// Weight of the steer's kinematic yaw rate U_0 |δ| / (a_f + a_r) in the excitation, beside
    /// the median of the three sensors' yaw rates (0: the median alone).
    pub excitation_steer: f64,
    /// Confirmation time (s): back to "no fault" only after every alarm has been clear this
    /// long (0: the debounce alone).
    pub confirm: f64,
    /// The variance test (`sim::bank::LogicParams::variance_thresholds`): the spread of each
    /// residual against its own threshold, factor × the largest fault-free spread.
    pub variance: bool,
}

impl Default for BankSection {
    fn default() -> Self {
        Self {
            sensors: "esc-cluster".into(),
            hypotheses: vec![vec![], vec![1], vec![2], vec![3]],
            filter_tau: 0.05,
            debounce: 0.05,
            release: 0.7,
            warmup: 1.0,
            threshold_factor: 1.5,
            calibration_runs: 100,
            calibration_seed: 7,
            sample: 1e-3,
            adaptive: false,
            excitation_tau: 0.2,
            excitation_steer: 1.0,
            confirm: 0.0,
            variance: false,
        }
    }
}

impl BankSection {
    /// Checks every key.
    ///
    /// # Errors
    /// A message naming the key and the reason.
    pub fn validate(&self) -> Result<(), String> {
        if self.sensors != "esc-cluster" {
            return Err(format!(
                "sensors = \"{}\": the only cluster is \"esc-cluster\"",
                self.sensors
            ));
        }
        if self.hypotheses.is_empty() {
            return Err("hypotheses: at least one".into());
        }
        for (k, h) in self.hypotheses.iter().enumerate() {
            if let Some(s) = h.iter().find(|&&s| !(1..=3).contains(&s)) {
                return Err(format!(
                    "hypotheses[{k}] names sensor {s}: the cluster has sensors 1–3"
                ));
            }
        }
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{name} = {v}: must be finite and > 0"))
            }
        };
        pos("filter_tau", self.filter_tau)?;
        pos("sample", self.sample)?;
        if self.sample > 0.01 {
            return Err(format!("sample = {}: at most 0.01 s", self.sample));
        }
        pos("excitation_tau", self.excitation_tau)?;
        for (name, v) in [
            ("debounce", self.debounce),
            ("warmup", self.warmup),
            ("excitation_steer", self.excitation_steer),
            ("confirm", self.confirm),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} = {v}: must be finite and ≥ 0"));
            }
        }
        if !(self.release > 0.0 && self.release <= 1.0) {
            return Err(format!("release = {}: must be in (0, 1]", self.release));
        }
        if !(self.threshold_factor.is_finite() && self.threshold_factor > 1.0) {
            return Err(format!(
                "threshold_factor = {}: must be finite and > 1",
                self.threshold_factor
            ));
        }
        if !(1..=10_000).contains(&self.calibration_runs) {
            return Err(format!(
                "calibration_runs = {}: 1 to 10 000",
                self.calibration_runs
            ));
        }
        Ok(())
    }
}
