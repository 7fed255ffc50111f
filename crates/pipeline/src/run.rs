//! `tsftc run`: every stage on one case, whatever its plant and law — design (the plant's front
//! end, the shared stages, the bank) → simulations → the comparison an injection-observer case
//! asks for → the campaign when the case has one → figures, `report.html` and `summary.json`.

use crate::campaign::CampaignRun;
use crate::case::Case;
use crate::label::Label;
use crate::law::{self, Designed, LoopRun};
use crate::simulate::{simulate, RunSummary, SimOutcome};
use crate::{Error, Progress};
use serde::Serialize;
use sim::signal::Signal;
use std::collections::BTreeMap;
use std::time::Instant;
use synth::observer::ObserverStructure;
use vehicle::Sensors;

/// Everything computed for one case.
pub struct Pipeline {
    /// The design of every law (the plant after its front end).
    pub designed: Designed,
    /// The nominal simulations.
    pub sim: SimOutcome,
    /// An injection-observer vehicle case: the paper's observer structure on the same truth.
    pub comparison: Option<(Designed, SimOutcome)>,
    /// The campaign, when the case has a campaign section.
    pub campaign: Option<CampaignRun>,
}

/// The case of the comparison: the paper's observer structure on the same truth (faults on
/// gyro 1 only), for an output-injection vehicle case with one faulty gyro.
fn comparison_case(case: &Case) -> Option<Case> {
    if case.ts.is_some()
        || case.bank.is_some()
        || case.observer.structure != ObserverStructure::Injection
        || case.model.sensors != Sensors::RedundantGyro1
    {
        return None;
    }
    let mut paper = case.clone();
    paper.name = format!("{}-paper-structure", case.name);
    paper.model.sensors = Sensors::PaperTwoGyros;
    paper.observer.structure = ObserverStructure::Paper;
    // the comparison is about the observer's estimate; its budget is not reported
    if let Some(perf) = paper.performance.as_mut() {
        perf.certified_budget = false;
    }
    // the same truth: every fault on gyro 1, gyro 2 healthy
    let mut scenario = case.scenario();
    scenario.faults.push(Signal::Constant { value: 0.0 });
    paper.scenario = Some(scenario);
    Some(paper)
}

/// Tells `progress` of the design's stages as `design` finished them.
fn design_stages(designed: &Designed, seconds: f64, progress: &dyn Progress) {
    let d = &designed.design;
    let t = &d.timings;
    if let Some(v) = designed.plant.as_vehicle() {
        let f = &v.fit.report;
        progress.stage(
            "fit",
            &format!(
                "RMS error {:.1} / {:.1} N (front / rear)",
                f.rms_error_n.front, f.rms_error_n.rear
            ),
            t.fit_s,
        );
    }
    let o = &d.observer;
    progress.stage(
        "observer",
        &format!(
            "{}: γ = {:.4}, λ = {:.3}, {} LMIs",
            o.structure.label(),
            o.gamma,
            o.lambda,
            o.lmi.lmis
        ),
        t.observer_s,
    );
    let c = &d.controller;
    let authority = crate::design::loop_authority(d);
    progress.stage(
        "controller",
        &format!(
            "α = {:.3}, {} LMIs{}",
            c.alpha,
            c.lmi.lmis,
            if authority.negligible {
                ": the loop is the open loop (negligible gain)"
            } else {
                ""
            }
        ),
        t.controller_s,
    );
    let cert = &d.certificate.ftc;
    progress.stage(
        "certificate",
        &format!(
            "η = {:.4}, worst eig {:.2e}: {}",
            cert.eta,
            cert.worst_eigenvalue,
            if cert.verified {
                "verified on the T–S model (see the headline for its scope)"
            } else {
                "NOT verified"
            }
        ),
        t.certificate_s,
    );
    if let Some(b) = &d.bank {
        progress.stage(
            "bank",
            &format!(
                "{} hypotheses, thresholds from {} fault-free runs; switched loop {}",
                b.bank.hypotheses.len(),
                b.calibration_runs,
                if b.dwell_certified {
                    "certified"
                } else {
                    "NOT certified"
                }
            ),
            (seconds - t.fit_s - t.observer_s.max(t.controller_s) - t.certificate_s - t.budget_s)
                .max(0.0),
        );
    }
}

/// Runs every stage, telling `progress` as each ends.
///
/// # Errors
/// The first stage that fails.
pub fn pipeline(case: &Case, progress: &dyn Progress) -> Result<Pipeline, Error> {
    let t0 = Instant::now();
    let designed = law::design_case(case)?;
    design_stages(&designed, t0.elapsed().as_secs_f64(), progress);
    let t0 = Instant::now();
    let sim = simulate(case, &designed)?;
    let r = &sim.runs[LoopRun::FTC_FAULTS.name()];
    let est = sim
        .signals
        .state_keys
        .last()
        .and_then(|k| r.metrics.get(&format!("est_err_{k}")))
        .map_or(f64::NAN, |m| m.rms);
    progress.stage(
        "simulate",
        &format!(
            "{} runs on {}; FTC est. error {}: RMS {est:.2e}",
            sim.runs.len(),
            sim.plant,
            sim.signals.states.last().map_or("", String::as_str)
        ),
        t0.elapsed().as_secs_f64(),
    );
    let comparison = match comparison_case(case) {
        Some(pc) => {
            let t0 = Instant::now();
            let pd = law::design_case(&pc)?;
            let ps = simulate(&pc, &pd)?;
            progress.stage(
                "comparison",
                &format!(
                    "paper structure on the same truth: est. error r RMS {:.2e} rad/s",
                    ps.runs[LoopRun::FTC_FAULTS.name()].metrics["est_err_r"].rms
                ),
                t0.elapsed().as_secs_f64(),
            );
            Some((pd, ps))
        }
        None => None,
    };
    let plan = crate::campaign::plan(case, &designed.plant);
    let campaign = if plan.in_case {
        let c = crate::campaign::run_campaign(
            case,
            &designed,
            plan.runs,
            plan.seed,
            (0, 1),
            0,
            progress,
        )?;
        let short: Vec<String> = crate::campaign::pass_rates(&c.result)
            .iter()
            .map(|(run, v)| format!("{} {:.0} %", run.name(), 100.0 * v))
            .collect();
        progress.stage(
            "campaign",
            &format!("{} runs pass: {}", plan.runs, short.join(", ")),
            c.seconds,
        );
        Some(c)
    } else {
        None
    };
    Ok(Pipeline {
        designed,
        sim,
        comparison,
        campaign,
    })
}

/// summary.json of a run: the same keys for every case (a key that does not apply is null).
#[derive(Serialize)]
pub struct Summary {
    /// Case name.
    pub case: String,
    /// Case description.
    pub description: String,
    /// The vehicle's tyre fit (null for a `[ts]` case).
    pub fit: Option<serde_json::Value>,
    /// A `[ts]` case's premise and how it is read (null for the vehicle).
    pub premise: Option<String>,
    /// Observer.
    pub observer: serde_json::Value,
    /// Controller: gains `K`, decay `alpha`, relaxation, authority.
    pub controller: serde_json::Value,
    /// Certificate: `verified`, `eta`, …, and the loop it covers.
    pub certificate: serde_json::Value,
    /// Structural analysis.
    pub structure: serde_json::Value,
    /// Per run, per metric `{rms, max}`, the premise and the physics.
    pub simulations: BTreeMap<String, RunSummary>,
    /// max |Δu|, max |Δx̂| between the FTC runs with and without faults.
    pub ftc_fault_invariance: [f64; 2],
    /// Runs with a physics flag, in words.
    pub flagged: BTreeMap<String, Vec<String>>,
    /// Per run, the campaign's pass criteria it fails on the nominal scenario.
    pub failed_criteria: BTreeMap<String, Vec<String>>,
    /// The report's headline: `{green, text, notes}`.
    pub headline: crate::report::Headline,
    /// For an injection-observer case: the paper structure on the same truth.
    pub comparison: Option<serde_json::Value>,
    /// The campaign summary (`crate::campaign::summary`), when the case has a campaign.
    pub campaign: Option<serde_json::Value>,
    /// Pass rates of the campaign per loop.
    pub pass_rate: Option<serde_json::Value>,
    /// The certified budget with its units (METHOD.md §8b), when the design has one that
    /// covers the loop that runs (null for a `[bank]` case: the bank's loop is not the one the
    /// budget certifies).
    pub certified_budget: Option<serde_json::Value>,
    /// For each FTC run: inside the certified budget (empty without one that covers it).
    pub inside_budget: BTreeMap<String, bool>,
    /// The performance certificate of the controller (METHOD.md §9), when designed for it.
    pub performance: Option<serde_json::Value>,
    /// A `[bank]` case: the bank's diagnosis of the nominal scenario.
    pub diagnosis: Option<serde_json::Value>,
    /// Seconds per design stage.
    pub timings: BTreeMap<String, f64>,
}

/// The summary object.
pub fn summary(case: &Case, p: &Pipeline) -> Summary {
    let d = &p.designed.design;
    let mut timings = BTreeMap::new();
    timings.insert("fit_s".into(), d.timings.fit_s);
    timings.insert("observer_s".into(), d.timings.observer_s);
    timings.insert("controller_s".into(), d.timings.controller_s);
    timings.insert("certificate_s".into(), d.timings.certificate_s);
    timings.insert("budget_s".into(), d.timings.budget_s);
    let comparison = p.comparison.as_ref().map(|(pd, ps)| {
        serde_json::json!({
            "paper_structure": {"observer_gamma": pd.design.observer.gamma, "simulations": ps.runs},
        })
    });
    let fit = p.designed.plant.as_vehicle().map(|v| {
        let f = &v.fit.report;
        serde_json::json!({"rms_error_n": f.rms_error_n, "max_error_n": f.max_error_n, "peak_force_n": f.peak_force_n, "memberships": f.memberships, "stiffness": f.stiffness})
    });
    let premise = p
        .designed
        .plant
        .as_ts()
        .map(|front| crate::plant::ts::report::premise_statement(front, d));
    Summary {
        case: case.name.clone(),
        description: case.description.clone(),
        fit,
        premise,
        observer: serde_json::json!({
            "structure": d.observer.structure, "variant": d.observer.variant, "gamma": d.observer.gamma, "lambda": d.observer.lambda,
            "det_e": d.observer.det_e, "cond_e": d.observer.cond_e, "error_eigenvalues": d.observer.error_eigenvalues,
        }),
        controller: serde_json::json!({"K": d.controller.k.iter().map(tsmodel::rows::to_rows).collect::<Vec<_>>(), "alpha": d.controller.alpha, "relaxation": d.controller.relaxation, "authority": crate::design::loop_authority(d)}),
        certificate: serde_json::json!({
            "verified": d.certificate.verified, "eta": d.certificate.ftc.eta, "worst_eigenvalue": d.certificate.ftc.worst_eigenvalue,
            "min_eig_p": d.certificate.ftc.min_eig_p, "vertices": d.certificate.ftc.vertices,
            "no_ftc": {"eta": d.certificate.no_ftc.eta, "verified": d.certificate.no_ftc.verified},
            "covers": "the loop of the case's single observer and its controller",
            "loop_that_runs": p.designed.ftc_loop(),
            "loop_that_runs_certified": d.bank.as_ref().map_or(d.certificate.verified, |b| b.dwell_certified),
        }),
        structure: serde_json::json!({"estimate_uses_sensors": d.structure.estimate_uses_sensors, "statements": d.structure.statements}),
        simulations: p.sim.runs.clone(),
        ftc_fault_invariance: p.sim.ftc_fault_invariance,
        flagged: crate::simulate::flagged(&p.sim),
        failed_criteria: p.sim.failed_criteria.clone(),
        headline: crate::report::headline(
            case,
            &p.designed,
            &p.sim,
            p.campaign.as_ref().map(|c| &c.result),
        ),
        comparison,
        campaign: p
            .campaign
            .as_ref()
            .map(|c| crate::campaign::summary(&c.result)),
        pass_rate: p.campaign.as_ref().map(|c| {
            serde_json::Value::Object(
                crate::campaign::pass_rates(&c.result)
                    .into_iter()
                    .map(|(run, v)| (run.name().to_string(), v.into()))
                    .collect(),
            )
        }),
        // as in the campaign: null when the loop that runs (a [bank] case's bank) is not the
        // loop the budget certifies
        certified_budget: d.certified_budget.as_ref().filter(|_| d.bank.is_none()).map(|b| {
            serde_json::json!({
                "steer_rad": b.steer_rad, "disturbance": b.disturbance,
                "disturbance_unit": b.disturbance_unit, "scale_of_nominal": b.scale_of_nominal,
                "front_slip_rad": b.front_slip_rad, "verified": b.amplitude.verified,
                "binding_row": b.amplitude.binding_row, "covers": b.covers,
                "units": {"steer_rad": "rad", "disturbance": b.disturbance_unit, "front_slip_rad": "rad"},
            })
        }),
        inside_budget: p.sim.inside_budget.clone(),
        performance: d
            .performance
            .as_ref()
            .map(|x| serde_json::to_value(x).unwrap_or_default()),
        diagnosis: p.sim.diagnosis.clone(),
        timings,
    }
}

/// What `tsftc run` writes: the pipeline's results, the figures, the HTML report and
/// summary.json.
pub struct RunReport {
    /// Every stage's results.
    pub pipeline: Pipeline,
    /// Figures (the plant's, Figs 3–6, the law's, the campaign's when it ran).
    pub figures: Vec<report::Figure>,
    /// The self-contained report page.
    pub html: String,
    /// summary.json.
    pub summary: Summary,
}

/// Every figure of a run: the plant's (the tyre fit), Figs 3–6, the law's (the bank's
/// timeline), the campaign's.
pub fn figures(p: &Pipeline) -> Vec<report::Figure> {
    let mut figs = Vec::new();
    if let Some(v) = p.designed.plant.as_vehicle() {
        figs.push(crate::plant::vehicle::fit::tyre_figure(&v.fit));
    }
    figs.extend(crate::report::simulation_figures(&p.sim));
    if let (Some(bank), Some(trace)) = (&p.designed.design.bank, p.sim.trace(LoopRun::FTC_FAULTS)) {
        figs.push(crate::law::bank::report::timeline_figure(
            "bank-timeline",
            trace,
            bank,
        ));
    }
    if let Some(c) = &p.campaign {
        figs.extend(crate::campaign::figures(&c.result));
    }
    figs
}

/// Runs every stage of the case ([`pipeline`]) and builds the report's content; write it with
/// [`crate::output::write_run`].
///
/// # Errors
/// The first stage that fails, or a figure that cannot be rendered.
pub fn run(case: &Case, progress: &dyn Progress) -> Result<RunReport, Error> {
    let p = pipeline(case, progress)?;
    let figs = figures(&p);
    let mut svgs = BTreeMap::new();
    for fig in &figs {
        svgs.insert(fig.name.clone(), report::render_svg(fig)?);
    }
    let doc = crate::report::document(
        case,
        &p.designed,
        &p.sim,
        p.comparison.as_ref(),
        p.campaign.as_ref().map(|c| (&c.result, c.seconds)),
    );
    let html = doc.render(&svgs)?;
    let summary = summary(case, &p);
    Ok(RunReport {
        pipeline: p,
        figures: figs,
        html,
        summary,
    })
}
