//! `tsftc simulate`: the nominal runs of every loop of the case (METHOD.md §7): FTC and no FTC,
//! each with and without faults, and u = 0, on the case's plant and scenario; per run the
//! RMS/max metrics from the trace, the plant's physics verdict, whether it lies inside the
//! certified budget; FTC's invariance to the faults; for a `[bank]` case the bank's diagnosis.

use crate::case::simulation::IntegratorChoice;
use crate::case::Case;
use crate::law::{self, Designed, LoopRun};
use crate::plant::Physics;
use crate::Error;
use serde::Serialize;
use sim::run::{Integrator, Scenario, Trace};
use sim::trace::{metrics, premise_stats, PremiseStats, RmsMax, Signals};
use std::collections::BTreeMap;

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

/// One nominal run's outcome.
#[derive(Clone, Debug, Serialize)]
pub struct RunSummary {
    /// `est_err_<state>`, `dev_<state>` (against the fault-free FTC run), `fault_err_<k>`, `u`
    /// (the first input), each `{rms, max}`.
    #[serde(flatten)]
    pub metrics: BTreeMap<String, RmsMax>,
    /// Premise statistics.
    pub premise: PremiseStats,
    /// What the run did to the plant (the plant's verdict) and its flags.
    pub physics: Physics,
    /// Right-hand-side evaluations.
    pub rhs_evaluations: usize,
    /// Wall time (s).
    pub seconds: f64,
}

/// Everything `simulate` produces.
pub struct SimOutcome {
    /// Traces per run, in [`LoopRun::NOMINAL`] order.
    pub traces: Vec<(String, Trace)>,
    /// Per run.
    pub runs: BTreeMap<String, RunSummary>,
    /// max |u_ftc_faults − u_ftc_faultfree| and the same for x̂ (the §3a property).
    pub ftc_fault_invariance: [f64; 2],
    /// How the simulated plant differs from the one the design was made for, when the caller
    /// asked for that on purpose (a robustness study, `simulate --design --plant-differs`).
    pub design_mismatch: Option<String>,
    /// For the FTC runs (the law the budget certifies): whether the scenario is inside the
    /// design's certified budget (METHOD.md §8b); empty without a budget that covers them.
    pub inside_budget: BTreeMap<String, bool>,
    /// A `[bank]` case's diagnosis of the nominal scenario through the bank, with its design.
    pub diagnosis: Option<serde_json::Value>,
    /// The names and units of the loop's signals (the traces' columns).
    pub signals: Signals,
    /// What was simulated, in words.
    pub plant: String,
    /// How: the integrator, or the sampled loop's rate.
    pub integration: String,
    /// Per run, the campaign's criteria (the plant's pass limits) it fails on the nominal
    /// scenario, in words; empty when it passes them all.
    pub failed_criteria: BTreeMap<String, Vec<String>>,
}

/// The five nominal runs of a designed case.
///
/// # Errors
/// [`Error::Input`] for a scenario that does not fit; [`Error::Failed`] when the runtime cannot
/// be built or a simulation fails (diverges).
pub fn simulate(case: &Case, designed: &Designed) -> Result<SimOutcome, Error> {
    let draw = designed.plant.nominal(case)?;
    let scenario = law::compile(case, designed, &draw, &format!("case '{}'", case.name))?;
    let integrator = integrator_of(case, &draw.scenario)?;
    let signals = designed.plant.signals(case);
    let mut traces = Vec::new();
    let mut seconds = BTreeMap::new();
    for run in LoopRun::NOMINAL {
        let started = std::time::Instant::now();
        let trace = law::run_loop(case, designed, &draw, &scenario, run, integrator)?;
        seconds.insert(run.name(), started.elapsed().as_secs_f64());
        traces.push((run.name().to_string(), trace));
    }
    let reference = traces[1].1.clone(); // ftc_faultfree
    let mut runs = BTreeMap::new();
    for (name, trace) in &traces {
        runs.insert(
            name.clone(),
            RunSummary {
                metrics: metrics(trace, &reference, &signals),
                premise: premise_stats(trace),
                physics: designed.plant.physics(case, &draw, trace),
                rhs_evaluations: trace.stats.rhs_evaluations,
                seconds: seconds[name.as_str()],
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
    let estimates = signals
        .states
        .iter()
        .map(|c| diff(&Signals::estimate(c)))
        .fold(0.0, f64::max);
    let ftc_fault_invariance = [signals.inputs.first().map_or(0.0, |u| diff(u)), estimates];
    let inside_budget = designed
        .plant
        .inside_budget(case, &designed.design, &draw)
        .map(|inside| {
            [LoopRun::FTC_FAULTS, LoopRun::FTC_FAULTFREE]
                .iter()
                .map(|r| (r.name().to_string(), inside))
                .collect()
        })
        .unwrap_or_default();
    let criteria = designed.plant.criteria(case);
    let failed_criteria = traces
        .iter()
        .filter_map(|(name, trace)| {
            let run = LoopRun::from_name(name)?;
            let m = designed
                .plant
                .campaign_metrics(case, trace, Some(&reference));
            let failed: Vec<String> = criteria
                .iter()
                .filter(|c| run.judged(c.needs))
                .filter_map(|c| {
                    let v = m.get(&c.metric).copied().unwrap_or(f64::NAN);
                    (!c.holds(v)).then(|| {
                        format!(
                            "{} = {v:.4} {} > {} ({})",
                            c.metric,
                            c.unit,
                            c.limit.unwrap_or(f64::NAN),
                            c.key
                        )
                    })
                })
                .collect();
            Some((name.clone(), failed))
        })
        .collect();
    let diagnosis = designed.design.bank.as_ref().map(|bank| {
        let with = law::bank::diagnose(bank, &draw, true, &traces[0].1, &signals);
        let free = law::bank::diagnose(bank, &draw, false, &traces[1].1, &signals);
        law::bank::report::nominal_json(bank, &with, &free)
    });
    let integration = match &designed.design.bank {
        Some(b) => format!(
            "the sampled loop of the ECU at {} s (input held, RK4 in between)",
            b.sample
        ),
        None => crate::label::Label::label(&case.simulation.integrator),
    };
    Ok(SimOutcome {
        traces,
        runs,
        ftc_fault_invariance,
        design_mismatch: None,
        inside_budget,
        diagnosis,
        plant: designed.plant.simulated(case),
        integration,
        signals,
        failed_criteria,
    })
}

impl SimOutcome {
    /// Records that the design was made for another plant (see `Plant::design_mismatch`): the
    /// design's budget then covers none of these runs.
    pub fn set_design_mismatch(&mut self, mismatch: Option<String>) {
        if mismatch.is_some() {
            self.inside_budget.values_mut().for_each(|v| *v = false);
        }
        self.design_mismatch = mismatch;
    }

    /// The trace of a run.
    pub fn trace(&self, run: LoopRun) -> Option<&Trace> {
        self.traces
            .iter()
            .find(|(n, _)| n == run.name())
            .map(|(_, t)| t)
    }
}

/// The runs with a physics flag (a spin, leaving the validity domain), with the flags in words.
pub fn flagged(outcome: &SimOutcome) -> BTreeMap<String, Vec<String>> {
    outcome
        .runs
        .iter()
        .map(|(name, r)| (name.clone(), r.physics.flags()))
        .filter(|(_, f)| !f.is_empty())
        .collect()
}

/// `metrics.json`.
#[derive(Serialize)]
pub struct MetricsFile<'a> {
    /// Case.
    pub case: &'a str,
    /// What was simulated.
    pub plant: &'a str,
    /// How it was integrated (or sampled).
    pub integration: &'a str,
    /// Per run.
    pub simulations: &'a BTreeMap<String, RunSummary>,
    /// max |Δu| and max |Δx̂| between the FTC runs with and without faults.
    pub ftc_fault_invariance: [f64; 2],
    /// Runs that spin or leave the validity domain, with the flags in words.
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
    /// Per run, the campaign's pass criteria it fails on this scenario.
    pub failed_criteria: &'a BTreeMap<String, Vec<String>>,
}

/// The metrics.json record of a simulation outcome.
pub fn metrics_file<'a>(case: &'a Case, outcome: &'a SimOutcome) -> MetricsFile<'a> {
    MetricsFile {
        case: &case.name,
        plant: &outcome.plant,
        integration: &outcome.integration,
        simulations: &outcome.runs,
        ftc_fault_invariance: outcome.ftc_fault_invariance,
        flagged: flagged(outcome),
        design_for_another_plant: outcome.design_mismatch.as_deref(),
        inside_budget: &outcome.inside_budget,
        diagnosis: outcome.diagnosis.as_ref(),
        failed_criteria: &outcome.failed_criteria,
    }
}

/// The readable summary: per run the estimation and deviation metrics of every state and the
/// input, then what the run did to the plant and its flags.
pub fn summary(out: &SimOutcome) -> String {
    let keys = &out.signals.state_keys;
    let mut s = format!(
        "simulations on {} ({}), RMS / max:\n",
        out.plant, out.integration
    );
    for run in LoopRun::NOMINAL {
        let Some(r) = out.runs.get(run.name()) else {
            continue;
        };
        let g = |k: &str| {
            r.metrics.get(k).map_or("–".to_string(), |m| {
                format!("{:.2e}/{:.2e}", m.rms, m.max)
            })
        };
        let est: Vec<String> = keys
            .iter()
            .map(|k| format!("{k} {}", g(&format!("est_err_{k}"))))
            .collect();
        let dev: Vec<String> = keys
            .iter()
            .map(|k| format!("{k} {}", g(&format!("dev_{k}"))))
            .collect();
        s += &format!(
            "  {:<16} est_err {}  dev {}  u {}  ({} rhs, {:.1} ms)\n",
            run.name(),
            est.join("  "),
            dev.join("  "),
            g("u"),
            r.rhs_evaluations,
            r.seconds * 1e3
        );
    }
    s += "physics:\n";
    for run in LoopRun::NOMINAL {
        let Some(r) = out.runs.get(run.name()) else {
            continue;
        };
        let flags = r.physics.flags();
        s += &format!(
            "  {:<16} {}  {}\n",
            run.name(),
            physics_line(&r.physics),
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

/// The physics of a run in one line.
pub fn physics_line(p: &Physics) -> String {
    match p {
        Physics::Vehicle(p) => format!(
            "|β| {:.3}  |r| {:.3}  |a_y| {:.2} / μg {:.2}  |α_f| {:.3} / {}",
            p.max_beta, p.max_r, p.max_ay, p.mu_g, p.max_premise, p.slip_max
        ),
        Physics::Ts(p) => format!(
            "max |x| [{}]  |x(T)| [{}]  premise [{:.4}, {:.4}]",
            p.max_abs_state
                .iter()
                .map(|v| format!("{v:.3e}"))
                .collect::<Vec<_>>()
                .join(", "),
            p.final_abs_state
                .iter()
                .map(|v| format!("{v:.3e}"))
                .collect::<Vec<_>>()
                .join(", "),
            p.min_premise,
            p.max_premise
        ),
    }
}
