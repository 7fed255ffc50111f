//! The car as the loops see it and as its runs are judged (METHOD.md §7): the single-track
//! model as a simulated plant, the ESC cluster's sensors (the accelerometer reads the car's own
//! lateral acceleration), the physics verdict of a run (sideslip, yaw rate, lateral acceleration
//! against μ g, the premise against the fit range, spins) and a campaign's metrics and criteria.

use crate::case::Case;
use crate::plant::{Criterion, Needs};
use serde::Serialize;
use sim::run::{Plant, Trace};
use sim::trace::Signals;
use std::collections::BTreeMap;
use vehicle::SingleTrack;

/// The nonlinear vehicle as a simulation plant.
pub struct VehicleDynamics<'a>(pub &'a SingleTrack);

impl Plant for VehicleDynamics<'_> {
    fn n(&self) -> usize {
        2
    }
    fn derivative(&self, x: &[f64], u: &[f64], d: &[f64], dx: &mut [f64]) {
        let r = self.0.derivatives([x[0], x[1]], u[0], d[0]);
        dx[0] = r[0];
        dx[1] = r[1];
    }
}

/// The ESC cluster's sensors on a car (METHOD.md §3d): two yaw-rate gyros and a lateral
/// accelerometer reading the car's real `a_y = (F_f + F_r)/m` (magic-formula tyres, exact slips)
/// divided by `U_0`.
pub struct ClusterSensors<'a> {
    /// The car.
    pub car: &'a SingleTrack,
    /// U_0 (m/s).
    pub scale: f64,
}

impl sim::sampled::Sensors for ClusterSensors<'_> {
    fn p(&self) -> usize {
        3
    }
    fn read(&self, x: &[f64], u_tot: &[f64], y: &mut [f64]) {
        y[0] = x[1];
        y[1] = x[1];
        y[2] = self.car.lateral_acceleration([x[0], x[1]], u_tot[0]) / self.scale;
    }
}

/// Sideslip beyond which a run counts as a spin (rad, about 29°): a car sliding at this angle
/// travels more sideways than a driver can recover, and the single-track model with saturated
/// tyres no longer returns by itself (the examples reach 1–11 rad).
pub const SPIN_BETA: f64 = 0.5;

/// What a run did to the car, against the physics and the model's validity (METHOD.md §7; the
/// T–S model equals the vehicle only while the premise |α_f| is inside the fit range).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct VehiclePhysics {
    /// max |β| (rad).
    pub max_beta: f64,
    /// max |r| (rad/s).
    pub max_r: f64,
    /// max |a_y| (m/s²), the plant's lateral acceleration a_y = U (β̇ + r) (= (F_f + F_r)/m on
    /// the nonlinear vehicle).
    pub max_ay: f64,
    /// μ_peak g (m/s²): the most lateral acceleration the road can give (the tyres' peak
    /// forces sum to μ_peak m g).
    pub mu_g: f64,
    /// max of the true premise |α_f| (rad).
    pub max_premise: f64,
    /// The fit range `[fit] slip_max` of the premise (rad).
    pub slip_max: f64,
    /// The premise left the fit range: the T–S model — and with it the certificate — says
    /// nothing about this stretch of the run.
    pub leaves_domain: bool,
    /// max |β| > [`SPIN_BETA`].
    pub spins: bool,
}

impl VehiclePhysics {
    /// The flags of a run in words, empty when none is raised.
    pub fn flags(&self) -> Vec<String> {
        let mut f = Vec::new();
        if self.spins {
            f.push(format!(
                "spins (max |β| = {:.2} rad > {SPIN_BETA})",
                self.max_beta
            ));
        }
        if self.leaves_domain {
            f.push(format!(
                "leaves the T–S validity domain (max |α_f| = {:.3} rad > slip_max = {})",
                self.max_premise, self.slip_max
            ));
        }
        f
    }
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// max |a_y| = max U |β̇ + r| along a trace, with β̇ from the plant's own right-hand side at
/// each sample (total steer = known input + u, as the loop applies it).
pub fn max_lateral_acceleration<P: Plant>(
    plant: &P,
    trace: &Trace,
    signals: &Signals,
    speed: f64,
) -> f64 {
    let cols =
        |names: &[String]| -> Vec<Vec<f64>> { names.iter().map(|c| trace.column(c)).collect() };
    let (x, known, u, d) = (
        cols(&signals.states),
        cols(&signals.known),
        cols(&signals.inputs),
        cols(&signals.disturbances),
    );
    let n = plant.n();
    let (mut xs, mut us, mut ds, mut dx) = (
        vec![0.0; n],
        vec![0.0; u.len()],
        vec![0.0; d.len()],
        vec![0.0; n],
    );
    let mut worst = 0.0f64;
    for i in 0..x[0].len() {
        for (k, v) in xs.iter_mut().enumerate() {
            *v = x[k][i];
        }
        for (k, v) in us.iter_mut().enumerate() {
            *v = known[k][i] + u[k][i];
        }
        for (k, v) in ds.iter_mut().enumerate() {
            *v = d[k][i];
        }
        plant.derivative(&xs, &us, &ds, &mut dx);
        let ay = speed * (dx[0] + xs[1]);
        // a non-finite value is the worst there is
        worst = if ay.is_finite() {
            worst.max(ay.abs())
        } else {
            f64::INFINITY
        };
    }
    worst
}

/// The physics verdict of a trace: maxima, the premise against the fit range, spins; `max_ay`
/// is the caller's (it needs the simulated plant), `mu_peak` the simulated road's.
pub fn verdict(case: &Case, trace: &Trace, max_ay: f64, mu_peak: f64) -> VehiclePhysics {
    let premise = sim::trace::premise_stats(trace);
    let max_beta = max_abs(&trace.column("beta (rad)"));
    VehiclePhysics {
        max_beta,
        max_r: max_abs(&trace.column("r (rad/s)")),
        max_ay,
        mu_g: mu_peak * vehicle::G,
        max_premise: premise.max_premise,
        slip_max: case.fit.slip_max,
        // NaN (a broken trace) counts as outside
        leaves_domain: premise.max_premise.is_nan() || premise.max_premise > case.fit.slip_max,
        spins: max_beta.is_nan() || max_beta > SPIN_BETA,
    }
}

/// The metrics a campaign keeps of a vehicle loop, in runs.csv order.
pub const METRICS: [&str; 6] = ["max_beta", "max_r", "est_err_r", "dev_r", "u_rms", "max_u"];

/// A campaign loop's metrics: max |β|, max |r|, max |r̂ − r|, max |r − r_ref| against the
/// fault-free FTC loop of the same run (∞ without it), RMS and max of u.
pub fn campaign_metrics(trace: &Trace, reference: Option<&Trace>) -> BTreeMap<String, f64> {
    let (beta, r, rh, u) = (
        trace.column("beta (rad)"),
        trace.column("r (rad/s)"),
        trace.column("r (rad/s) est"),
        trace.column("u1 (rad)"),
    );
    let est = r
        .iter()
        .zip(&rh)
        .map(|(a, b)| (b - a).abs())
        .fold(0.0, f64::max);
    let dev = reference.map_or(f64::INFINITY, |reference| {
        r.iter()
            .zip(&reference.column("r (rad/s)"))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    });
    let u_rms = (u.iter().map(|v| v * v).sum::<f64>() / u.len().max(1) as f64).sqrt();
    let values = [max_abs(&beta), max_abs(&r), est, dev, u_rms, max_abs(&u)];
    METRICS
        .iter()
        .zip(values)
        .map(|(k, v)| (k.to_string(), v))
        .collect()
}

/// The criteria of `[campaign.pass]` (see `crate::case::campaign::PassCriteria`): β and r judge
/// every loop; the estimate and the input loops with a controller; the deviation from the
/// fault-free run loops where faults act on a controller.
pub fn criteria(case: &Case) -> Vec<Criterion> {
    let p = &case.campaign.pass;
    let c = |key: &str, metric: &str, limit, needs, unit: &str, meaning: &str| Criterion {
        key: key.into(),
        metric: metric.into(),
        limit,
        needs,
        unit: unit.into(),
        meaning: meaning.into(),
    };
    vec![
        c(
            "max_beta",
            "max_beta",
            Some(p.max_beta),
            Needs::Nothing,
            "rad",
            "sideslip a driver can still catch (beyond ~0.5 rad the car spins)",
        ),
        c(
            "max_r",
            "max_r",
            Some(p.max_r),
            Needs::Nothing,
            "rad/s",
            "yaw rate the car may reach",
        ),
        c(
            "max_est_err_r",
            "est_err_r",
            Some(p.max_est_err_r),
            Needs::Controller,
            "rad/s",
            "the yaw-rate estimate the law uses stays close to the truth",
        ),
        c(
            "max_dev_r",
            "dev_r",
            Some(p.max_dev_r),
            Needs::FaultsOnController,
            "rad/s",
            "fault tolerance: with faults the car yaws as FTC makes it yaw without them",
        ),
        c(
            "max_u",
            "max_u",
            p.max_u,
            Needs::Controller,
            "rad",
            "the actuator's authority u_max",
        ),
    ]
}
