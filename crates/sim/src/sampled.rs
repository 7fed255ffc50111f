//! The sampled loop an ECU runs (METHOD.md §10a for the bank): at every sample time
//! `t_k = k h` the sensors are read (`y = y_true(x, u_tot) + D_f f`, stuck sensors held), a
//! discrete law turns `y(t_k)` and the known input into `u(t_k)`, and the plant is integrated
//! over `[t_k, t_k + h]` by RK4 steps no longer than the scenario's step with `u` held
//! (zero-order hold) and the known input and disturbance evaluated at the stage times. The law then advances its own state over the same
//! sample. The continuous loop of [`crate::run`] integrates a continuous observer together with
//! the plant; this one runs a law as it runs on a fixed-rate controller.
//!
//! The trace has the columns of [`crate::trace::trace_columns`] (states, the law's estimates,
//! effective faults and their estimates, inputs, weights and premises) followed by the law's own
//! ([`SampledLaw::extra_columns`]), one row per sample.

use crate::run::{CompiledScenario, Plant, DIVERGENCE_LIMIT};
use crate::trace::{trace_columns, Signals, Trace};
use crate::SimError;
use nalgebra::DMatrix;
use tsmodel::PremiseMap;

/// What the plant's sensors read without faults, `y_true(x, u_tot)` (`C x` for linear sensors;
/// an accelerometer reads the plant's own lateral acceleration).
pub trait Sensors {
    /// Number of sensors p.
    fn p(&self) -> usize;
    /// Writes `y_true(x, u_tot)` into `y` (length p).
    fn read(&self, x: &[f64], u_tot: &[f64], y: &mut [f64]);
}

/// Linear sensors `y_true = C x`.
pub struct LinearSensors<'a>(pub &'a DMatrix<f64>);

impl Sensors for LinearSensors<'_> {
    fn p(&self) -> usize {
        self.0.nrows()
    }
    fn read(&self, x: &[f64], _u_tot: &[f64], y: &mut [f64]) {
        for (i, yi) in y.iter_mut().enumerate() {
            *yi = (0..x.len()).map(|j| self.0[(i, j)] * x[j]).sum();
        }
    }
}

/// A law that runs once per sample: the ECU's step, split where the plant's input is decided.
pub trait SampledLaw {
    /// Names of the law's own trace columns, recorded after the common ones.
    fn extra_columns(&self) -> Vec<String>;
    /// `u(t_k)` from the sample `y(t_k)` and the known input at `t_k` (before [`advance`]).
    ///
    /// [`advance`]: SampledLaw::advance
    ///
    /// # Errors
    /// A runtime failure (no rule fires, a non-finite value).
    fn output(&mut self, t: f64, y: &[f64], known: &[f64], u: &mut [f64]) -> Result<(), SimError>;
    /// The state estimate the law holds at the current sample (length n).
    fn state_estimate(&self) -> &[f64];
    /// The fault estimate per fault channel (length s) at the current sample.
    fn fault_estimate(&self, out: &mut [f64]);
    /// Appends the law's own columns of the current sample.
    fn record(&self, row: &mut Vec<f64>);
    /// Advances the law's state over `[t, t + h]` with the sample `y` and the applied input.
    ///
    /// # Errors
    /// A runtime failure.
    fn advance(&mut self, t: f64, y: &[f64], u_tot: &[f64], h: f64) -> Result<(), SimError>;
}

/// Everything one sampled run needs.
pub struct SampledSetup<'a, P: Plant, S: Sensors, M: PremiseMap, L: SampledLaw> {
    /// The plant simulated.
    pub plant: &'a P,
    /// What its sensors read.
    pub sensors: &'a S,
    /// The premise map (true and estimated weights in the trace).
    pub premise: &'a M,
    /// The rule base of the weights in the trace.
    pub rules: &'a tsmodel::RuleBase,
    /// How the fault channels enter the sensors, `y = y_true + D_f f` (p × s).
    pub df: &'a DMatrix<f64>,
    /// The law.
    pub law: L,
    /// The scenario (its faults one per column of `df`).
    pub scenario: &'a CompiledScenario,
    /// Apply the faults (false: the fault-free twin run).
    pub with_faults: bool,
    /// Sample period h (s).
    pub sample: f64,
    /// Names of the signals (the trace's columns).
    pub signals: &'a Signals,
}

/// `D_f⁺` of a fault map, exact where every column is a unit vector (one sensor per channel,
/// the usual case: then the effective fault is the sensor's own error, bit for bit).
fn fault_pseudo_inverse(df: &DMatrix<f64>) -> Result<DMatrix<f64>, SimError> {
    let unit_columns = df
        .column_iter()
        .all(|c| c.iter().filter(|v| **v != 0.0).count() == 1 && c.iter().any(|v| *v == 1.0));
    if unit_columns {
        return Ok(df.transpose());
    }
    tsmodel::linalg::pseudo_inverse(df)
        .ok_or_else(|| SimError::Design("D_f has no pseudo-inverse".into()))
}

/// Runs one sampled loop over the scenario: the trace (one row per sample) and the law as it
/// ended (its statistics, e.g. a calibration's residual peaks).
///
/// # Errors
/// [`SimError::Design`] for sizes that do not fit, [`SimError::Diverged`] when a state leaves
/// [`DIVERGENCE_LIMIT`] · max(1, |x0|), and the law's own failures.
pub fn simulate_sampled<P: Plant, S: Sensors, M: PremiseMap, L: SampledLaw>(
    setup: SampledSetup<'_, P, S, M, L>,
) -> Result<(Trace, L), SimError> {
    let SampledSetup {
        plant,
        sensors,
        premise,
        rules,
        df,
        mut law,
        scenario,
        with_faults,
        sample: h,
        signals,
    } = setup;
    let (n, s, m, nd) = signals.sizes();
    let p = sensors.p();
    if plant.n() != n || df.shape() != (p, s) || scenario.spec.x0.len() != n {
        return Err(SimError::Design(format!(
            "sampled loop: the plant has n = {}, the signals n = {n}, s = {s}; D_f is {}×{} for p = {p} sensors; x0 has {} values",
            plant.n(),
            df.nrows(),
            df.ncols(),
            scenario.spec.x0.len()
        )));
    }
    if !(h.is_finite() && h > 0.0) {
        return Err(SimError::Design(format!(
            "sampled loop: sample period {h} must be positive"
        )));
    }
    scenario.check_sensors(p)?;
    let df_pinv = fault_pseudo_inverse(df)?;
    let mut columns = trace_columns(signals, rules.rules());
    for k in 2..=premise.premise_count() {
        for side in ["true", "est"] {
            columns.push(format!("premise {k} {side}"));
        }
    }
    columns.extend(law.extra_columns());
    let duration = scenario.spec.duration;
    let steps = (duration / h).round() as usize;
    // the plant's RK4 steps per sample: none longer than the scenario's step
    let substeps = ((h / scenario.spec.step) * (1.0 - 1e-9)).ceil().max(1.0) as usize;
    let limit = DIVERGENCE_LIMIT * scenario.spec.x0.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    let mut x = scenario.spec.x0.clone();
    let (mut known, mut dist, mut faults) = (vec![0.0; m], vec![0.0; nd], vec![0.0; s]);
    let (mut u, mut u_tot) = (vec![0.0; m], vec![0.0; m]);
    let (mut truth, mut y) = (vec![0.0; p], vec![0.0; p]);
    let (mut f_eff, mut f_hat) = (vec![0.0; s], vec![0.0; s]);
    let mut held: Vec<Option<f64>> = vec![None; scenario.spec.stuck.len()];
    let mut mu = vec![0.0; rules.rules()];
    let mut data = Vec::with_capacity((steps + 1) * columns.len());
    let (mut k1, mut k2, mut k3, mut k4, mut xs) = (
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
    );
    let (mut kn, mut di, mut fa) = (vec![0.0; m], vec![0.0; nd], vec![0.0; s]);
    let mut stats = crate::integrate::Stats::default();
    for step in 0..=steps {
        let t = (step as f64 * h).min(duration);
        scenario.signals_at(t, t, &mut known, &mut dist, &mut faults);
        if !with_faults {
            faults.iter_mut().for_each(|f| *f = 0.0);
        }
        // the sensors see the input applied over the last sample (held)
        for i in 0..m {
            u_tot[i] = known[i] + u[i];
        }
        sensors.read(&x, &u_tot, &mut truth);
        for i in 0..p {
            y[i] = truth[i] + (0..s).map(|k| df[(i, k)] * faults[k]).sum::<f64>();
        }
        if with_faults {
            for (st, hold) in scenario.spec.stuck.iter().zip(held.iter_mut()) {
                if t >= st.from - 1e-12 && t < st.to {
                    let k = st.sensor - 1;
                    y[k] = *hold.get_or_insert(y[k]);
                }
            }
        }
        law.output(t, &y, &known, &mut u)?;
        for i in 0..m {
            u_tot[i] = known[i] + u[i];
        }
        for (k, fe) in f_eff.iter_mut().enumerate() {
            *fe = (0..p).map(|i| df_pinv[(k, i)] * (y[i] - truth[i])).sum();
        }
        law.fault_estimate(&mut f_hat);
        let xhat = law.state_estimate();
        data.push(t);
        data.extend_from_slice(&x);
        data.extend_from_slice(&xhat[..n]);
        data.extend_from_slice(&f_eff);
        data.extend_from_slice(&f_hat);
        data.extend_from_slice(&u);
        data.extend_from_slice(&known);
        data.extend_from_slice(&dist);
        // the true weights, then the estimated ones
        for at in [x.as_slice(), &xhat[..n]] {
            if crate::run::weights_of(premise, rules, (at, &u_tot), None, &mut mu).is_err() {
                mu.iter_mut().for_each(|w| *w = f64::NAN);
            }
            data.extend_from_slice(&mu);
        }
        data.push(premise.premise(&x, &u_tot));
        data.push(premise.premise(&xhat[..n], &u_tot));
        let (z_true, count) = crate::run::extra_premises(premise, &x, &u_tot);
        let (z_est, _) = crate::run::extra_premises(premise, &xhat[..n], &u_tot);
        for k in 1..count {
            data.push(z_true[k]);
            data.push(z_est[k]);
        }
        law.record(&mut data);
        if step == steps {
            break;
        }
        law.advance(t, &y, &u_tot, h)?;
        // the plant over [t, t + h] in equal RK4 steps no longer than the scenario's step,
        // u held, the known input and disturbance at the stage times
        let mut rhs = |tt: f64, xx: &[f64], out: &mut [f64]| {
            scenario.signals_at(tt, tt, &mut kn, &mut di, &mut fa);
            for i in 0..m {
                kn[i] += u[i];
            }
            plant.derivative(xx, &kn, &di, out);
            stats.rhs_evaluations += 1;
        };
        let (mut tt, dt) = (t, h / substeps as f64);
        for _ in 0..substeps {
            rhs(tt, &x, &mut k1);
            for i in 0..n {
                xs[i] = x[i] + dt / 2.0 * k1[i];
            }
            rhs(tt + dt / 2.0, &xs, &mut k2);
            for i in 0..n {
                xs[i] = x[i] + dt / 2.0 * k2[i];
            }
            rhs(tt + dt / 2.0, &xs, &mut k3);
            for i in 0..n {
                xs[i] = x[i] + dt * k3[i];
            }
            rhs(tt + dt, &xs, &mut k4);
            for i in 0..n {
                x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            tt += dt;
            stats.steps += 1;
        }
        if let Some(k) = x.iter().position(|v| !v.is_finite() || v.abs() > limit) {
            return Err(SimError::Diverged {
                t: t + h,
                what: format!("plant state {} = {:.3e}, limit {limit:.1e}", k + 1, x[k]),
            });
        }
    }
    Ok((
        Trace {
            columns,
            data,
            stats,
        },
        law,
    ))
}
