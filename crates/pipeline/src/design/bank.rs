//! The designed bank of a `[bank]` case as design.json stores it (METHOD.md §10, §10a): the bank
//! of observers, the calibrated thresholds, the logic's parameters and the switched loop's
//! certificate. It is computed by `crate::law::bank` (the thresholds are calibrated on simulated
//! fault-free runs); here it is data, so `verify`, `simulate --design` and a code export read it
//! from the file.

use serde::{Deserialize, Serialize};
use synth::bank::{BankDesign, DwellTime, SwitchedCertificate};

fn default_sample() -> f64 {
    1e-3
}

fn default_controller_rows() -> Vec<usize> {
    vec![0, 1]
}

/// The designed bank of a case with `[bank]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DesignedBank {
    /// The accelerometer's scale U_0 (m/s): the third sensor reads a_y / U_0.
    pub accelerometer_scale: f64,
    /// Sample period of the ECU loop the bank runs in (s, `[bank] sample`).
    #[serde(default = "default_sample")]
    pub sample: f64,
    /// The sensors (0-based rows of the cluster's y) the controller's outputs are: the gyros
    /// of `[model]`; no FTC reads them raw.
    #[serde(default = "default_controller_rows")]
    pub controller_rows: Vec<usize>,
    /// The excitation of adaptive thresholds is computed (`[bank] adaptive`).
    #[serde(default)]
    pub excitation: bool,
    /// The bank (hypotheses 0-based, observers, blindness, DC gains, isolability).
    pub bank: BankDesign,
    /// Calibrated thresholds τ_k of the filtered residuals; adaptive: their floors a_k.
    pub thresholds: Vec<f64>,
    /// Adaptive thresholds (`[bank] adaptive`): slopes b_k of τ_k(t) = a_k + b_k e(t)
    /// (empty: fixed thresholds).
    #[serde(default)]
    pub threshold_slopes: Vec<f64>,
    /// Weight of |δ| in the excitation (rad/s per rad: `excitation_steer` × U_0 / (a_f + a_r)).
    #[serde(default)]
    pub excitation_steer_weight: f64,
    /// Time constant of the excitation filter (s).
    #[serde(default)]
    pub excitation_tau: f64,
    /// The mean excitation over the calibration samples (rad/s), where the line is lowest.
    #[serde(default)]
    pub reference_excitation: f64,
    /// Confirmation time (s) before the decision returns to "no fault".
    #[serde(default)]
    pub confirm: f64,
    /// Thresholds ν_k of the residuals' spreads (`[bank] variance`; empty: no variance test).
    #[serde(default)]
    pub variance_thresholds: Vec<f64>,
    /// The largest fault-free peak of each ρ_k over the calibration runs.
    pub calibration_peaks: Vec<f64>,
    /// Calibration runs used (fault-free), and how many of them failed to simulate.
    pub calibration_runs: usize,
    /// The dwell time the logic enforces: the certified one (`switching.dwell`) when every
    /// mode of the switched loop is certified over the operating range, else `nominal_dwell`.
    pub dwell: DwellTime,
    /// Hespanha–Morse dwell time of the nominal switched loop (mismatch channels left out,
    /// METHOD.md §10b).
    #[serde(default)]
    pub nominal_dwell: Option<DwellTime>,
    /// The switched loop's certificate over the plant's vertices with every mismatch channel
    /// (METHOD.md §10c).
    #[serde(default)]
    pub switching: Option<SwitchedCertificate>,
    /// Why the switched loop's certificate could not be attempted (then `switching` is None).
    #[serde(default)]
    pub switching_error: Option<String>,
    /// `dwell` is the certified dwell time (`switching.certified`).
    #[serde(default)]
    pub dwell_certified: bool,
    /// Smallest constant bias per sensor isolated in steady state (noise-free, frozen rules).
    pub isolable_bias: Vec<f64>,
    /// The logic's parameters.
    pub filter_tau: f64,
    /// Debounce (s).
    pub debounce: f64,
    /// Release factor of the hysteresis.
    pub release: f64,
    /// Warm-up (s).
    pub warmup: f64,
}
