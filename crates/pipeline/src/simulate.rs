//! `tsftc simulate`: the paper's §4 experiment on the NONLINEAR vehicle (or the T–S model as the
//! plant) with the design's observer and laws: FTC and no-FTC, each with and without faults, and
//! u = 0; traces (CSV), metrics (JSON) and Figs 3–6.

use crate::case::simulation::{IntegratorChoice, PlantChoice};
use crate::case::Case;
use crate::design::DesignFile;
use crate::Error;
use report::{Figure, LineStyle, Panel, Series};
use serde::Serialize;
use sim::run::{
    metrics, premise_stats, run_law, simulate, trace_columns, Integrator, LoopSetup, Plant,
    PremiseStats, RmsMax, Scenario, Trace, TsPlant, RUNS,
};
use sim::runtime::ObserverController;

use std::collections::BTreeMap;
use vehicle::SingleTrack;

/// The nonlinear vehicle as a simulation plant.
pub struct VehiclePlant<'a>(pub &'a SingleTrack);

impl Plant for VehiclePlant<'_> {
    fn n(&self) -> usize {
        2
    }
    fn derivative(&self, x: &[f64], u: &[f64], d: &[f64], dx: &mut [f64]) {
        let r = self.0.derivatives([x[0], x[1]], u[0], d[0]);
        dx[0] = r[0];
        dx[1] = r[1];
    }
}

/// Sideslip beyond which a run counts as a spin (rad, about 29°): a car sliding at this angle
/// travels more sideways than a driver can recover, and the single-track model with saturated
/// tyres no longer returns by itself (the issue's examples reach 1–11 rad).
pub const SPIN_BETA: f64 = 0.5;

/// What a run did to the car, against the physics and the model's validity (METHOD.md §7; the
/// T–S model equals the vehicle only while the premise |α_f| is inside the fit range).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Physics {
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

impl Physics {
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

/// max |a_y| = max U |β̇ + r| along a trace, with β̇ from the plant's own right-hand side at
/// each sample (total steer = known input + u, as the loop applies it).
fn max_lateral_acceleration<P: Plant>(
    plant: &P,
    trace: &Trace,
    speed: f64,
    m: usize,
    nd: usize,
) -> f64 {
    let n = plant.n();
    let cols =
        |names: Vec<String>| -> Vec<Vec<f64>> { names.iter().map(|c| trace.column(c)).collect() };
    let x = cols(STATE_COLS.iter().map(|c| c.to_string()).collect());
    let known = cols((1..=m).map(|k| format!("known input {k} (rad)")).collect());
    let u = cols((1..=m).map(|k| format!("u{k} (rad)")).collect());
    let d = cols((1..=nd).map(|k| format!("d{k} (kN·m)")).collect());
    let (mut xs, mut us, mut ds, mut dx) =
        (vec![0.0; n], vec![0.0; m], vec![0.0; nd], vec![0.0; n]);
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

/// One run's outcome.
#[derive(Clone, Debug, Serialize)]
pub struct RunSummary {
    /// Metrics keyed as in summary.json.
    #[serde(flatten)]
    pub metrics: BTreeMap<String, RmsMax>,
    /// Premise statistics.
    pub premise: PremiseStats,
    /// max |β|, |r|, |a_y| against μ g, and the spin / validity-domain flags.
    pub physics: Physics,
    /// Right-hand-side evaluations.
    pub rhs_evaluations: usize,
    /// Wall time (s).
    pub seconds: f64,
}

/// Everything `simulate` produces.
pub struct SimOutcome {
    /// Traces per run, in [`RUNS`] order.
    pub traces: Vec<(String, Trace)>,
    /// Metrics per run.
    pub runs: BTreeMap<String, RunSummary>,
    /// max |u_ftc_faults − u_ftc_faultfree| and the same for x̂ (the §3a property).
    pub ftc_fault_invariance: [f64; 2],
    /// How the simulated plant differs from the one the design was made for, when the caller
    /// asked for that on purpose (a robustness study; see [`design_mismatch`]).
    pub design_mismatch: Option<String>,
    /// For the FTC runs (the law the budget certifies): whether the scenario is inside the
    /// design's certified budget (METHOD.md §8b); empty without a budget.
    pub inside_budget: BTreeMap<String, bool>,
    /// A `[bank]` case's diagnosis of the nominal scenario through the bank (issue 14, set by
    /// `crate::esc::attach`); `None` otherwise.
    pub diagnosis: Option<serde_json::Value>,
    /// Figures beyond Figs 3–6 (the bank's timeline).
    pub extra_figures: Vec<Figure>,
}

const STATE_KEYS: [&str; 2] = ["beta", "r"];
const STATE_COLS: [&str; 2] = ["beta (rad)", "r (rad/s)"];

/// The integrator of a case's `[simulation]` section for a scenario (RK4 at the scenario's
/// step, or Dormand–Prince with its tolerances and sample period).
///
/// # Errors
/// [`Error::Input`] when the tolerances or the sample period are out of range.
pub fn integrator_of(case: &Case, scenario: &Scenario) -> Result<Integrator, Error> {
    Ok(match case.simulation.integrator {
        IntegratorChoice::Rk4 => Integrator::Rk4,
        IntegratorChoice::Dp45 => {
            let sample = case.simulation.sample.unwrap_or(scenario.step);
            let sample_ok =
                sample.is_finite() && sample >= scenario.step && sample <= scenario.duration;
            let positive = |v: f64| v.is_finite() && v > 0.0;
            if !(sample_ok && positive(case.simulation.rtol) && positive(case.simulation.atol)) {
                return Err(Error::Input(format!(
                    "case '{}': [simulation] needs rtol > 0, atol > 0 and step ≤ sample ≤ duration",
                    case.name
                )));
            }
            Integrator::Dp45 {
                rtol: case.simulation.rtol,
                atol: case.simulation.atol,
                sample,
            }
        }
    })
}

/// The vehicle's premise (front slip) contains the steer input and is never measured by the
/// sensors: a design file that claims a measured premise (METHOD.md §6a) is not the vehicle's.
///
/// # Errors
/// [`Error::Input`] naming the case.
pub fn refuse_measured_premise(case: &Case, design: &DesignFile) -> Result<(), Error> {
    if design.measured_premise.is_some() {
        return Err(Error::Input(format!(
            "case '{}': the design claims a measured premise (METHOD.md §6a), which the vehicle's premise (front slip, with the steer input) cannot be",
            case.name
        )));
    }
    Ok(())
}

/// Runs the five runs of a case with a design (METHOD.md §7): FTC and no FTC, each with and
/// without faults, and u = 0, on the case's plant with its integrator.
///
/// # Errors
/// [`Error::Failed`] when the runtime cannot be built or a simulation fails.
pub fn run_all(
    case: &Case,
    design: &DesignFile,
    vehicle: &SingleTrack,
    ts: &tsmodel::TsModel,
    scenario: &Scenario,
) -> Result<SimOutcome, Error> {
    refuse_measured_premise(case, design)?;
    let (n, m, nd, s) = (ts.n(), ts.m(), ts.nd(), ts.s());
    let compiled = scenario
        .compile(n, m, nd, s)
        .map_err(|e| Error::Input(format!("case '{}': {e}", case.name)))?;
    let columns = trace_columns(&STATE_COLS, s, m, nd, ts.r());
    let integrator = integrator_of(case, scenario)?;
    let mut traces = Vec::new();
    let mut seconds = BTreeMap::new();
    let mut max_ay = BTreeMap::new();
    let speed = vehicle.params.speed;
    for name in RUNS {
        let (law, with_faults) = run_law(name)
            .ok_or_else(|| Error::Failed(format!("run '{name}' has no law (known: {RUNS:?})")))?;
        let runtime = ObserverController::new(&design.runtime_law(), &ts.rules, &ts.df, law)
            .map_err(|e| Error::Failed(e.to_string()))?;
        let started = std::time::Instant::now();
        let fail = |e: sim::SimError| Error::Failed(format!("simulation '{name}': {e}"));
        let trace = match case.simulation.plant {
            PlantChoice::Nonlinear => {
                let plant = VehiclePlant(vehicle);
                let setup = LoopSetup {
                    plant: &plant,
                    premise: vehicle,
                    rules: &ts.rules,
                    c: &ts.c,
                    rule_c: None,
                    df: &ts.df,
                    runtime,
                    scenario: &compiled,
                    with_faults,
                };
                let trace = simulate(setup, integrator, columns.clone()).map_err(fail)?;
                max_ay.insert(name, max_lateral_acceleration(&plant, &trace, speed, m, nd));
                trace
            }
            PlantChoice::Ts => {
                let plant = TsPlant {
                    model: ts,
                    premise: vehicle,
                };
                let setup = LoopSetup {
                    plant: &plant,
                    premise: vehicle,
                    rules: &ts.rules,
                    c: &ts.c,
                    rule_c: None,
                    df: &ts.df,
                    runtime,
                    scenario: &compiled,
                    with_faults,
                };
                let trace = simulate(setup, integrator, columns.clone()).map_err(fail)?;
                max_ay.insert(name, max_lateral_acceleration(&plant, &trace, speed, m, nd));
                trace
            }
        };
        seconds.insert(name.to_string(), started.elapsed().as_secs_f64());
        traces.push((name.to_string(), trace));
    }
    let reference = traces[1].1.clone(); // ftc_faultfree
    let mut runs = BTreeMap::new();
    for (name, trace) in &traces {
        let premise = premise_stats(trace);
        let max_abs = |col: &str| trace.column(col).iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let max_beta = max_abs("beta (rad)");
        let physics = Physics {
            max_beta,
            max_r: max_abs("r (rad/s)"),
            max_ay: max_ay.get(name.as_str()).copied().unwrap_or(f64::NAN),
            mu_g: case.tyre.mu_peak * vehicle::G,
            max_premise: premise.max_premise,
            slip_max: case.fit.slip_max,
            // NaN (a broken trace) counts as outside
            leaves_domain: premise.max_premise.is_nan() || premise.max_premise > case.fit.slip_max,
            spins: max_beta.is_nan() || max_beta > SPIN_BETA,
        };
        runs.insert(
            name.clone(),
            RunSummary {
                metrics: metrics(trace, &reference, &STATE_KEYS, &STATE_COLS, s),
                premise,
                physics,
                rhs_evaluations: trace.stats.rhs_evaluations,
                seconds: seconds[name],
            },
        );
    }
    let diff = |col: &str| {
        let (a, b) = (traces[0].1.column(col), traces[1].1.column(col));
        a.iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let ftc_fault_invariance = [
        diff("u1 (rad)"),
        diff("beta (rad) est").max(diff("r (rad/s) est")),
    ];
    // the budget is about the design's own plant, which the case's simulation uses (a design
    // simulated on another plant sets `design_mismatch` afterwards and clears this)
    let inside_budget = design
        .certified_budget
        .as_ref()
        .map(|b| {
            let inside = b.contains_scenario(scenario);
            ["ftc_faults", "ftc_faultfree"]
                .iter()
                .map(|n| (n.to_string(), inside))
                .collect()
        })
        .unwrap_or_default();
    Ok(SimOutcome {
        traces,
        runs,
        ftc_fault_invariance,
        design_mismatch: None,
        inside_budget,
        diagnosis: None,
        extra_figures: Vec::new(),
    })
}

fn series(trace: &Trace, col: &str, label: &str, style: LineStyle, scale: f64) -> Series {
    Series {
        label: label.into(),
        x: trace.column("t (s)"),
        y: trace.column(col).iter().map(|v| v * scale).collect(),
        style,
    }
}

fn panel(title: &str, y_label: &str, series: Vec<Series>) -> Panel {
    Panel {
        title: title.into(),
        x_label: "time (s)".into(),
        y_label: y_label.into(),
        series,
        y_range: None,
    }
}

/// The figure of a replayed campaign run: β, r and the controller's steer u of each of its loops
/// over time (degrees and degrees per second), one curve per loop.
pub fn replay_figure(traces: &[(String, Trace)]) -> Figure {
    let deg = 180.0 / std::f64::consts::PI;
    let panel_of = |title: &str, y_label: &str, col: &str| {
        panel(
            title,
            y_label,
            traces
                .iter()
                .enumerate()
                .filter(|(_, (_, t))| t.col(col).is_some())
                .map(|(k, (name, t))| series(t, col, name, LineStyle::solid(k), deg))
                .collect(),
        )
    };
    Figure {
        name: "replay".into(),
        panels: vec![
            panel_of("sideslip β", "β (deg)", "beta (rad)"),
            panel_of("yaw rate r", "r (deg/s)", "r (rad/s)"),
            panel_of("controller steer u", "u (deg)", "u1 (rad)"),
        ],
        columns: 3,
        width: 1800,
        height: 500,
    }
}

/// Figures 3–6 in the spirit of the paper.
pub fn figures(out: &SimOutcome, s: usize) -> Vec<Figure> {
    let get = |name: &str| {
        &out.traces
            .iter()
            .find(|(n, _)| n == name)
            .expect("every run is present")
            .1
    };
    let (ftc, ftc0, noftc) = (get("ftc_faults"), get("ftc_faultfree"), get("noftc_faults"));
    let deg = 180.0 / std::f64::consts::PI;
    // one state of a faulty run against the fault-free FTC run, in degrees
    let state_panel = |title: &str, y_label: &str, run: &Trace, col: &str, color: usize| {
        panel(
            title,
            y_label,
            vec![
                series(run, col, "faulty", LineStyle::solid(color), deg),
                series(ftc0, col, "fault-free", LineStyle::dashed(7), deg),
            ],
        )
    };
    let fig = |name: &str, panels: Vec<Panel>| Figure {
        name: name.into(),
        panels,
        columns: 2,
        width: 1400,
        height: 500,
    };
    let mut fault_series = Vec::new();
    for k in 0..s {
        fault_series.push(series(
            ftc,
            &format!("f{} (rad/s)", k + 1),
            &format!("f{}", k + 1),
            LineStyle::solid(2 * k),
            1.0,
        ));
        fault_series.push(series(
            ftc,
            &format!("f{} est (rad/s)", k + 1),
            &format!("f{} estimate", k + 1),
            LineStyle::dashed(2 * k + 1),
            1.0,
        ));
    }
    let mut fault_err = Vec::new();
    for k in 0..s {
        let t = ftc.column("t (s)");
        let (f, fh) = (
            ftc.column(&format!("f{} (rad/s)", k + 1)),
            ftc.column(&format!("f{} est (rad/s)", k + 1)),
        );
        fault_err.push(Series {
            label: format!("f{} error", k + 1),
            x: t,
            y: f.iter().zip(&fh).map(|(a, b)| b - a).collect(),
            style: LineStyle::solid(k),
        });
    }
    let est_err = |col: &str, label: &str, color: usize, scale: f64| {
        let (x, xh) = (ftc.column(col), ftc.column(&format!("{col} est")));
        Series {
            label: label.into(),
            x: ftc.column("t (s)"),
            y: x.iter().zip(&xh).map(|(a, b)| (b - a) * scale).collect(),
            style: LineStyle::solid(color),
        }
    };
    vec![
        fig(
            "fig3-inputs",
            vec![
                panel(
                    "disturbance d(t)",
                    "yaw moment (kN·m)",
                    vec![series(ftc, "d1 (kN·m)", "d", LineStyle::solid(0), 1.0)],
                ),
                panel(
                    "front steering angle (driver)",
                    "δ (deg)",
                    vec![series(
                        ftc,
                        "known input 1 (rad)",
                        "driver steer",
                        LineStyle::solid(1),
                        deg,
                    )],
                ),
            ],
        ),
        fig(
            "fig4-faults-control",
            vec![
                panel(
                    "sensor faults and their estimates (FTC run)",
                    "fault (rad/s)",
                    fault_series,
                ),
                panel(
                    "control input",
                    "u (deg)",
                    vec![
                        series(ftc, "u1 (rad)", "with FTC", LineStyle::solid(0), deg),
                        series(noftc, "u1 (rad)", "without FTC", LineStyle::dashed(1), deg),
                    ],
                ),
            ],
        ),
        Figure {
            name: "fig5-states".into(),
            panels: vec![
                state_panel("sideslip without FTC", "β (deg)", noftc, "beta (rad)", 1),
                state_panel("sideslip with FTC", "β (deg)", ftc, "beta (rad)", 0),
                state_panel("yaw rate without FTC", "r (deg/s)", noftc, "r (rad/s)", 1),
                state_panel("yaw rate with FTC", "r (deg/s)", ftc, "r (rad/s)", 0),
            ],
            columns: 2,
            width: 1400,
            height: 900,
        },
        fig(
            "fig6-errors",
            vec![
                panel(
                    "state estimation errors (FTC run)",
                    "error (deg, deg/s)",
                    vec![
                        est_err("beta (rad)", "β est − β (deg)", 0, deg),
                        est_err("r (rad/s)", "r est − r (deg/s)", 1, deg),
                    ],
                ),
                panel(
                    "fault estimation errors (FTC run)",
                    "f est − f (rad/s)",
                    fault_err,
                ),
            ],
        ),
    ]
    .into_iter()
    .chain(out.extra_figures.iter().cloned())
    .collect()
}

/// Below this ratio of `max_{j,k} ‖B_j K_k C‖` to `max_j ‖A_j‖` (spectral norms) the designed
/// gain cannot move the closed loop's dynamics by more than 0.1 % of the plant's own: the loop
/// is the open loop, whatever a certificate says (a heavier car at 25 m/s once gave
/// K = −1.3e-13 and a "VERIFIED" certificate of the car's own stability).
pub const NEGLIGIBLE_AUTHORITY: f64 = 1e-3;

/// How much the designed controller can change the plant: the largest loop term against the
/// largest plant term, over every plant rule j and controller rule k.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Authority {
    /// `max_{j,k} ‖B_j K_k C‖ / max_j ‖A_j‖`.
    pub ratio: f64,
    /// `ratio < NEGLIGIBLE_AUTHORITY`: the loop is the open loop.
    pub negligible: bool,
    /// The decay rate the controller was designed for (1/s).
    pub alpha: f64,
    /// The slowest plant vertex's own decay rate, `−max_j max Re λ(A_j)` (1/s): what the plant
    /// does without any controller.
    pub open_loop_decay: f64,
    /// α is the largest the decay bisection (`max_decay`) certified.
    pub searched: bool,
    /// The bisection stopped because the conditions are infeasible above α (not a margin,
    /// gain bound or numerical limit).
    pub infeasible_above: bool,
}

/// The controller's authority over the design's plant (see [`Authority`]).
pub fn loop_authority(design: &DesignFile) -> Authority {
    let norm = |m: &nalgebra::DMatrix<f64>| {
        m.clone()
            .svd(false, false)
            .singular_values
            .iter()
            .copied()
            .fold(0.0f64, f64::max)
    };
    let plant = &design.plant;
    let a = plant.a.iter().map(norm).fold(0.0f64, f64::max);
    let mut loop_term = 0.0f64;
    for b in &plant.b {
        for k in &design.controller.k {
            loop_term = loop_term.max(norm(&(b * k * &plant.c)));
        }
    }
    let ratio = loop_term / a.max(f64::MIN_POSITIVE);
    let slowest = plant
        .a
        .iter()
        .map(|a| {
            tsmodel::linalg::eigenvalues(a).map_or(f64::NAN, |ev| {
                ev.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max)
            })
        })
        .fold(f64::NEG_INFINITY, f64::max);
    Authority {
        ratio,
        negligible: ratio.is_nan() || ratio < NEGLIGIBLE_AUTHORITY,
        alpha: design.controller.alpha,
        open_loop_decay: -slowest,
        searched: design.controller.limit.is_some(),
        infeasible_above: design
            .controller
            .limit
            .as_ref()
            .is_some_and(|l| l.reason == synth::controller::DecayLimitReason::Infeasible),
    }
}

/// The authority in words; for a negligible gain, what it means and what to change.
pub fn authority_line(a: &Authority) -> String {
    if a.negligible {
        let what = if a.searched && !a.infeasible_above {
            format!(
                "α = {:.3} 1/s is where the decay bisection stopped, on a numerical limit rather than infeasibility (see the controller's limit in design.json), with K ≈ 0 (the slowest plant vertex decays at {:.3} 1/s by itself); no certified answer says more authority is possible or impossible — try another [controller] relaxation or margin",
                a.alpha, a.open_loop_decay
            )
        } else if a.searched {
            format!(
                "α = {:.3} 1/s is the largest decay rate the bisection certified (above it the conditions are infeasible), and it is reached with K ≈ 0 (the slowest plant vertex decays at {:.3} 1/s by itself): static feedback of these sensors cannot make this loop faster, so no controller setting gives it authority — other sensors, another actuator or another plant are needed",
                a.alpha, a.open_loop_decay
            )
        } else {
            format!(
                "the requested decay rate α = {:.3} 1/s is met by the plant itself (the slowest vertex decays at {:.3} 1/s), so the minimal-gain objective returns K ≈ 0; set [controller] max_decay = true to bisect for the largest certified α, which either gives the loop authority or shows that these sensors cannot",
                a.alpha, a.open_loop_decay
            )
        };
        format!(
            "the loop is the open loop: the designed gain is negligible (max ‖B_j K_k C‖ / max ‖A_j‖ = {:.1e} < {NEGLIGIBLE_AUTHORITY:.0e}) and the certificate only restates that the plant is stable by itself; {what}",
            a.ratio
        )
    } else {
        format!(
            "controller authority max ‖B_j K_k C‖ / max ‖A_j‖ = {:.2e}",
            a.ratio
        )
    }
}

/// `metrics.json`.
#[derive(Serialize)]
pub struct MetricsFile<'a> {
    /// Case.
    pub case: &'a str,
    /// Plant simulated.
    pub plant: PlantChoice,
    /// Integrator.
    pub integrator: IntegratorChoice,
    /// Per run.
    pub simulations: &'a BTreeMap<String, RunSummary>,
    /// max |Δu| and max |Δx̂| between the FTC runs with and without faults.
    pub ftc_fault_invariance: [f64; 2],
    /// Runs that spin or leave the T–S validity domain, with the flags in words.
    pub flagged: BTreeMap<String, Vec<String>>,
    /// Set when the design was made for another plant on purpose: what differs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub design_for_another_plant: Option<&'a str>,
    /// FTC runs inside the design's certified budget (METHOD.md §8b); empty without one.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub inside_budget: &'a BTreeMap<String, bool>,
    /// A `[bank]` case: the bank's diagnosis of the nominal scenario (issue 14).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub diagnosis: Option<&'a serde_json::Value>,
}

/// What differs between the plant a design was made for and the case's own (sensors `C`,
/// fault channels `D_f`, disturbance input `B_d`, dimensions, or the rule matrices, which
/// change with the vehicle parameters and the tyre fit); `None` when they agree to 1e-9
/// relative.
///
/// # Errors
/// Synthesis errors building the case's plant from its fit.
pub fn design_mismatch(
    design: &DesignFile,
    fit: &crate::fit::FitOutcome,
) -> Result<Option<String>, Error> {
    let ours = synth::descriptor::Plant::from_ts(&fit.ts.fitted, &fit.ts.uncertain_vertices)?;
    let theirs = &design.plant;
    let close = |a: &nalgebra::DMatrix<f64>, b: &nalgebra::DMatrix<f64>| {
        a.shape() == b.shape() && (a - b).amax() <= 1e-9 * a.amax().max(b.amax()).max(1.0)
    };
    let shape = |m: &nalgebra::DMatrix<f64>| format!("{}×{}", m.nrows(), m.ncols());
    if theirs.a.len() != ours.a.len() {
        return Ok(Some(format!(
            "rules: the design has {}, the case {}",
            theirs.a.len(),
            ours.a.len()
        )));
    }
    for (what, d, c) in [
        ("sensors (C)", &theirs.c, &ours.c),
        ("fault channels (D_f)", &theirs.df, &ours.df),
        ("disturbance input (B_d)", &theirs.bd, &ours.bd),
    ] {
        if !close(d, c) {
            return Ok(Some(format!(
                "{what}: the design's is {} {:?}, the case's {} {:?}",
                shape(d),
                d.as_slice(),
                shape(c),
                c.as_slice()
            )));
        }
    }
    for (j, (d, c)) in theirs.a.iter().zip(&ours.a).enumerate() {
        if !close(d, c) {
            return Ok(Some(format!(
                "vehicle parameters or tyre fit: A_{} differs (design {:?}, case {:?})",
                j + 1,
                d.as_slice(),
                c.as_slice()
            )));
        }
    }
    for (j, (d, c)) in theirs.b.iter().zip(&ours.b).enumerate() {
        if !close(d, c) {
            return Ok(Some(format!(
                "vehicle parameters or tyre fit: B_{} differs (design {:?}, case {:?})",
                j + 1,
                d.as_slice(),
                c.as_slice()
            )));
        }
    }
    Ok(None)
}

/// The metrics.json record of a simulation outcome.
pub fn metrics_file<'a>(case: &'a Case, outcome: &'a SimOutcome) -> MetricsFile<'a> {
    MetricsFile {
        case: &case.name,
        plant: case.simulation.plant,
        integrator: case.simulation.integrator,
        simulations: &outcome.runs,
        ftc_fault_invariance: outcome.ftc_fault_invariance,
        flagged: flagged(outcome),
        design_for_another_plant: outcome.design_mismatch.as_deref(),
        inside_budget: &outcome.inside_budget,
        diagnosis: outcome.diagnosis.as_ref(),
    }
}

impl SimOutcome {
    /// Records that the design was made for another plant (see [`design_mismatch`]): the
    /// design's budget then covers none of these runs.
    pub fn set_design_mismatch(&mut self, mismatch: Option<String>) {
        if mismatch.is_some() {
            self.inside_budget.values_mut().for_each(|v| *v = false);
        }
        self.design_mismatch = mismatch;
    }
}

/// The runs that spin or leave the validity domain, with their flags in words.
pub fn flagged(outcome: &SimOutcome) -> BTreeMap<String, Vec<String>> {
    outcome
        .runs
        .iter()
        .map(|(name, r)| (name.clone(), r.physics.flags()))
        .filter(|(_, f)| !f.is_empty())
        .collect()
}

/// The readable summary: per run the estimation and deviation metrics, then what the run did
/// to the car (max |β|, |r|, |a_y| against μ g) and its flags.
pub fn summary(out: &SimOutcome) -> String {
    let mut s = String::from("simulations (RMS / max):\n");
    for name in RUNS {
        let Some(r) = out.runs.get(name) else {
            continue;
        };
        let g = |k: &str| {
            r.metrics.get(k).map_or("–".to_string(), |m| {
                format!("{:.2e}/{:.2e}", m.rms, m.max)
            })
        };
        s += &format!(
            "  {name:<16} est_err β {}  r {}  dev β {}  r {}  u {}  ({} rhs, {:.1} ms)\n",
            g("est_err_beta"),
            g("est_err_r"),
            g("dev_beta"),
            g("dev_r"),
            g("u"),
            r.rhs_evaluations,
            r.seconds * 1e3
        );
    }
    s += "physics (max |β| rad, max |r| rad/s, max |a_y| m/s² against μ g, max |α_f| against slip_max):\n";
    for name in RUNS {
        let Some(r) = out.runs.get(name) else {
            continue;
        };
        let p = &r.physics;
        let flags = p.flags();
        s += &format!(
            "  {name:<16} |β| {:.3}  |r| {:.3}  |a_y| {:.2} / μg {:.2}  |α_f| {:.3} / {}  {}\n",
            p.max_beta,
            p.max_r,
            p.max_ay,
            p.mu_g,
            p.max_premise,
            p.slip_max,
            if flags.is_empty() {
                "ok".to_string()
            } else {
                format!("FLAG: {}", flags.join("; "))
            }
        );
    }
    s += &format!(
        "FTC with vs without faults: max |Δu| = {:.2e}, max |Δx̂| = {:.2e}\n",
        out.ftc_fault_invariance[0], out.ftc_fault_invariance[1]
    );
    s
}
