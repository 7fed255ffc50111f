//! Traces of closed-loop runs (both loops: `crate::run`, continuous, and `crate::sampled`): the
//! names and units of a loop's signals ([`Signals`]), the columns they give, the sampled rows, and
//! the RMS/max metrics of a run against a reference run.

use crate::integrate::Stats;
use crate::SimError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The names with units of a loop's signals. The plant side names them (the simulator knows no
/// plant); trace columns, metrics, figures and generated code read them from here, so every
/// number says what it is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Signals {
    /// Plant states, `"name (unit)"`.
    pub states: Vec<String>,
    /// Short keys of the states for metric names (`est_err_<key>`, `dev_<key>`).
    pub state_keys: Vec<String>,
    /// Fault channels (columns of D_f), `"f1 (unit)"`.
    pub faults: Vec<String>,
    /// Their estimates, `"f1 est (unit)"`.
    pub fault_estimates: Vec<String>,
    /// The controller's inputs u, `"u1 (unit)"`.
    pub inputs: Vec<String>,
    /// The known inputs added to u (the driver's steer), `"known input 1 (unit)"`.
    pub known: Vec<String>,
    /// Disturbances, `"d1 (unit)"`.
    pub disturbances: Vec<String>,
}

/// `"base (unit)"`, or `base` alone for an empty unit.
fn with_unit(base: &str, unit: &str) -> String {
    if unit.is_empty() {
        base.to_string()
    } else {
        format!("{base} ({unit})")
    }
}

impl Signals {
    /// The signals of a loop from the names and units of its parts: states `(key, unit)`, one
    /// unit per fault channel, per input (the controller's and the known input share it) and
    /// per disturbance.
    pub fn new(
        states: &[(&str, &str)],
        fault_units: &[&str],
        input_units: &[&str],
        disturbance_units: &[&str],
    ) -> Self {
        let numbered = |prefix: &str, units: &[&str]| -> Vec<String> {
            (units.iter().enumerate())
                .map(|(k, u)| with_unit(&format!("{prefix}{}", k + 1), u))
                .collect()
        };
        Self {
            states: states.iter().map(|(k, u)| with_unit(k, u)).collect(),
            state_keys: states.iter().map(|(k, _)| k.to_string()).collect(),
            faults: numbered("f", fault_units),
            fault_estimates: numbered_estimates(fault_units),
            inputs: numbered("u", input_units),
            known: numbered("known input ", input_units),
            disturbances: numbered("d", disturbance_units),
        }
    }

    /// The column of a state's estimate.
    pub fn estimate(state_column: &str) -> String {
        format!("{state_column} est")
    }

    /// (n, s, m, nd).
    pub fn sizes(&self) -> (usize, usize, usize, usize) {
        (
            self.states.len(),
            self.faults.len(),
            self.inputs.len(),
            self.disturbances.len(),
        )
    }
}

fn numbered_estimates(units: &[&str]) -> Vec<String> {
    (units.iter().enumerate())
        .map(|(k, u)| with_unit(&format!("f{} est", k + 1), u))
        .collect()
}

/// A sampled run: one row per sample, named columns, stored row after row in one buffer (a
/// 20 s run at 1 kHz is 20 001 rows; one allocation, not one per row).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Trace {
    /// Column names with units.
    pub columns: Vec<String>,
    /// The samples, row-major: row i is `data[i·w .. (i+1)·w]` with w = `columns.len()`.
    pub data: Vec<f64>,
    /// Integrator counters.
    pub stats: Stats,
}

impl Trace {
    /// The rows, in time order.
    pub fn rows(&self) -> std::slice::ChunksExact<'_, f64> {
        self.data.chunks_exact(self.columns.len().max(1))
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.data.len() / self.columns.len().max(1)
    }

    /// Whether the trace has no sample.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Index of a column.
    pub fn col(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// A column as a vector; an error naming the column and listing the trace's columns when
    /// there is none of that name.
    pub fn try_column(&self, name: &str) -> Result<Vec<f64>, SimError> {
        let k = self.col(name).ok_or_else(|| {
            SimError::Trace(format!(
                "no column '{name}' (columns: {})",
                self.columns.join(", ")
            ))
        })?;
        Ok(self.rows().map(|r| r[k]).collect())
    }

    /// A column as a vector, for the program's own column names (those of
    /// [`trace_columns`]). Limit: a name that is not a column gives an empty vector in a
    /// release build (a debug build asserts, so tests catch a misspelt name); use
    /// [`Trace::try_column`] for names that come from input.
    pub fn column(&self, name: &str) -> Vec<f64> {
        debug_assert!(
            self.col(name).is_some(),
            "trace has no column '{name}' (columns: {:?})",
            self.columns
        );
        self.try_column(name).unwrap_or_default()
    }

    /// CSV text.
    pub fn to_csv(&self) -> String {
        let mut s = self.columns.join(",");
        s.push('\n');
        for r in self.rows() {
            let line: Vec<String> = r.iter().map(|v| format!("{v:.9e}")).collect();
            s += &line.join(",");
            s.push('\n');
        }
        s
    }
}

/// The columns every loop's trace starts with: `t (s)`, the states, their estimates, the
/// effective faults `D_f⁺ (y − y_true)` and their estimates, the controller's inputs, the known
/// inputs, the disturbances, the true and estimated weights of the `r` rules (`mu1 true`, …,
/// `mu1 est`, …) and the premise (`premise true`, `premise est`; premises 2 … p of a grid follow
/// as `premise k true`, `premise k est`).
pub fn trace_columns(signals: &Signals, r: usize) -> Vec<String> {
    let mut c = vec!["t (s)".to_string()];
    c.extend(signals.states.iter().cloned());
    c.extend(signals.states.iter().map(|n| Signals::estimate(n)));
    c.extend(signals.faults.iter().cloned());
    c.extend(signals.fault_estimates.iter().cloned());
    c.extend(signals.inputs.iter().cloned());
    c.extend(signals.known.iter().cloned());
    c.extend(signals.disturbances.iter().cloned());
    c.extend((0..r).map(|k| format!("mu{} true", k + 1)));
    c.extend((0..r).map(|k| format!("mu{} est", k + 1)));
    c.push("premise true".into());
    c.push("premise est".into());
    c
}

/// Metrics of one run against a reference run (the fault-free FTC run): `est_err_<key>` (x̂ − x),
/// `dev_<key>` (x − x_ref) per state, `fault_err_<k>` (f̂ − f) per fault channel, `u` (the first
/// input), each as RMS and max over the samples.
pub fn metrics(trace: &Trace, reference: &Trace, signals: &Signals) -> BTreeMap<String, RmsMax> {
    let mut out = BTreeMap::new();
    for (key, col) in signals.state_keys.iter().zip(&signals.states) {
        let (x, xh) = (trace.column(col), trace.column(&Signals::estimate(col)));
        out.insert(
            format!("est_err_{key}"),
            RmsMax::of(x.iter().zip(&xh).map(|(a, b)| b - a)),
        );
        let xr = reference.column(col);
        out.insert(
            format!("dev_{key}"),
            RmsMax::of(x.iter().zip(&xr).map(|(a, b)| a - b)),
        );
    }
    for (k, (f, fh)) in signals
        .faults
        .iter()
        .zip(&signals.fault_estimates)
        .enumerate()
    {
        let (f, fh) = (trace.column(f), trace.column(fh));
        out.insert(
            format!("fault_err_{}", k + 1),
            RmsMax::of(f.iter().zip(&fh).map(|(a, b)| b - a)),
        );
    }
    if let Some(u) = signals.inputs.first() {
        out.insert("u".into(), RmsMax::of(trace.column(u).into_iter()));
    }
    out
}

/// RMS and max of a signal.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct RmsMax {
    /// Root mean square.
    pub rms: f64,
    /// Max |value|.
    pub max: f64,
}

impl RmsMax {
    /// Of a series.
    pub fn of(v: impl Iterator<Item = f64>) -> Self {
        let (mut ss, mut mx, mut n) = (0.0, 0.0f64, 0usize);
        for x in v {
            ss += x * x;
            mx = mx.max(x.abs());
            n += 1;
        }
        Self {
            rms: if n > 0 { (ss / n as f64).sqrt() } else { 0.0 },
            max: mx,
        }
    }
}

/// Premise statistics of a run.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct PremiseStats {
    /// max of the true premise.
    pub max_premise: f64,
    /// min of μ_1 (true).
    pub min_mu1: f64,
    /// max |μ_1(ξ) − μ_1(ξ̂)|.
    pub max_mu1_mismatch: f64,
}

/// Premise statistics from a trace.
pub fn premise_stats(trace: &Trace) -> PremiseStats {
    let xi = trace.column("premise true");
    let mu = trace.column("mu1 true");
    let muh = trace.column("mu1 est");
    PremiseStats {
        max_premise: xi.iter().copied().fold(0.0, f64::max),
        min_mu1: mu.iter().copied().fold(1.0, f64::min),
        max_mu1_mismatch: mu
            .iter()
            .zip(&muh)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unknown_column_is_an_error_listing_the_columns() {
        let trace = Trace {
            columns: vec!["t (s)".into(), "x1".into()],
            data: vec![0.0, 1.0, 0.5, 2.0],
            stats: Stats::default(),
        };
        assert_eq!(trace.try_column("x1").unwrap(), vec![1.0, 2.0]);
        assert_eq!(trace.column("t (s)"), vec![0.0, 0.5]);
        let e = trace.try_column("x2").unwrap_err().to_string();
        assert_eq!(e, "trace: no column 'x2' (columns: t (s), x1)");
    }
}
