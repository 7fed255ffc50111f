//! The report's content as a `report::Document`, the same page for every case: the headline,
//! the plant's sections (its own: the vehicle's car and tyre fit, a `[ts]` case's model), what
//! the observer can do with these sensors, the observer, the controller, the certificate with
//! the loop it covers, where it holds, the simulations, the law's section (the bank), the
//! campaign, and the plant's closing notes (the paper's errata). The `report` crate renders it.

pub mod figures;
pub mod headline;

pub use figures::{replay_figure, simulation_figures};
pub use headline::{headline, Headline};

use crate::campaign::ShardFile;
use crate::case::Case;
use crate::design::{authority_line, eig_list, loop_authority, observer_line, DesignFile};
use crate::label::Label;
use crate::law::{Designed, LoopRun};
use crate::plant::{Physics, Plant};
use crate::simulate::{RunSummary, SimOutcome};
use report::{matrix_text, Document, Section, Verdict};
use std::collections::BTreeMap;

fn rows(m: &nalgebra::DMatrix<f64>) -> Vec<Vec<f64>> {
    tsmodel::rows::to_rows(m)
}

/// What the observer can do with these sensors (the structural analysis).
fn structure_section(d: &DesignFile) -> Section {
    let mut s = Section::new("structure", "What the observer can do with these sensors");
    for line in &d.structure.statements {
        if d.structure.estimate_uses_sensors {
            s.p(line.clone());
        } else {
            s.warn(line.clone());
        }
    }
    s
}

fn observer_section(d: &DesignFile) -> Section {
    let mut s = Section::new("observer", "Observer");
    let o = &d.observer;
    s.p(format!("{}.", observer_line(o)));
    s.pre(format!("E =\n{}", matrix_text(&rows(&o.e))));
    if let Some(pm) = &o.paper {
        s.pre(format!(
            "℘ =\n{}\nΩ =\n{}",
            matrix_text(&rows(&pm.wp)),
            matrix_text(&rows(&pm.omega))
        ));
        s.p(format!(
            "Identity eig(E⁻¹S_j) = eig(A_j) ∪ eig(−W) holds to {:.1e}.",
            pm.eigenvalue_identity_error
        ));
    } else {
        for (j, k) in o.k.iter().enumerate() {
            s.pre(format!("K_{} =\n{}", j + 1, matrix_text(&rows(k))));
        }
    }
    for (j, ev) in o.error_eigenvalues.iter().enumerate() {
        s.p(format!("eig(T M_{}) = [{}]", j + 1, eig_list(ev)));
    }
    s
}

fn controller_section(case: &Case, d: &DesignFile) -> Section {
    let mut s = Section::new("controller", "Controller");
    let c = &d.controller;
    match (&d.performance, &case.performance) {
        (Some(perf), Some(section)) => {
            s.p(format!(
                "Performance synthesis (METHOD.md §9, {}): the L2 gain from the driver's steer and the disturbance (normalised by {} rad and {} kN·m) to z = [{}·(r − r_ref); {}·β; {}·u] is γ = {:.4} on the estimated-premise loop at every vertex of the operating range ({} scenarios), with decay rate α = {:.3} 1/s; re-checked on a grid of the memberships (worst bounded-real eigenvalue {:.2e}) and by a frequency sweep (largest sampled gain {:.4} ≤ γ).",
                match section.method {
                    crate::case::PerformanceMethod::GainSearch => format!(
                        "common gain −κ[½ ½] searched on κ ∈ [{}, {}], each candidate analysed with a full Lyapunov matrix",
                        section.gain_range[0], section.gain_range[1]
                    ),
                    crate::case::PerformanceMethod::CrusiusTrofino => {
                        format!("Crusius–Trofino, {} conditions", c.relaxation.label())
                    }
                },
                section.steer_amplitude,
                section.disturbance_amplitude,
                section.yaw_tracking,
                section.sideslip,
                section.effort,
                perf.gamma,
                perf.scenarios,
                c.alpha,
                perf.worst_bounded_real,
                perf.peak_gain_sampled
            ));
        }
        _ => {
            s.p(format!("Crusius–Trofino static output feedback, {} conditions, decay rate α = {:.3} 1/s on the estimated-premise loop; {} LMIs.", c.relaxation.label(), c.alpha, c.lmi.lmis));
        }
    }
    let crusius_trofino = case
        .performance
        .as_ref()
        .is_none_or(|p| p.method == crate::case::PerformanceMethod::CrusiusTrofino);
    if d.performance.is_none() || crusius_trofino {
        // which rule-pair condition replaced the double sum, and why it is valid here
        s.p(format!(
            "Relaxation of the double sum on the estimated-premise loop: {}.",
            c.relaxation.validity()
        ));
    } else {
        s.p("No relaxation: the gain is common to every rule, so the loop is a polytope in the memberships and its vertex conditions are exact.");
    }
    if let Some(range) = &d.operating_range {
        s.p(format!(
            "Operating range (METHOD.md §7a): U ∈ [{}, {}] m/s (measured; {} plant vertices from the speed corners), μ ∈ [{}, {}] (not measured; the T–S model fitted at μ = {} covers it with the premise |α_f| μ_ref/μ).",
            range.speed[0],
            range.speed[1],
            d.plant.vertices.len(),
            range.mu_peak[0],
            range.mu_peak[1],
            case.tyre.mu_peak
        ));
    }
    let authority = loop_authority(d);
    if authority.negligible {
        s.warn(authority_line(&authority));
    } else {
        s.p(format!("{}.", authority_line(&authority)));
    }
    for (k, kk) in c.k.iter().enumerate() {
        s.pre(format!("K_{} =\n{}", k + 1, matrix_text(&rows(kk))));
    }
    s
}

fn certificate_section(designed: &Designed) -> Section {
    let d = &designed.design;
    let mut s = Section::new("certificate", "Certificate");
    s.p(format!(
        "The certificate (METHOD.md §6) bounds the gain from the disturbance and the faults of the T–S closed loop with one common Lyapunov matrix over every (plant vertex, observer rule, controller rule){}; every inequality re-checked in f64. It covers {}{}.",
        if d.measured_premise.is_some() {
            " whose observer rule is the plant's (the premise is measured, §6a)"
        } else {
            ""
        },
        "the loop of the case's single observer and its controller",
        if d.bank.is_some() {
            " — not the bank's switched loop that runs in this case (see the bank section)"
        } else {
            ", the loop that runs"
        }
    ));
    let rows: Vec<Vec<String>> = [
        ("FTC", &d.certificate.ftc),
        ("no FTC", &d.certificate.no_ftc),
    ]
    .iter()
    .map(|(name, cert)| {
        vec![
            name.to_string(),
            format!("{:.4}", cert.eta),
            cert.vertices.to_string(),
            format!("{:.3e}", cert.worst_eigenvalue),
            format!("{:.3e}", cert.min_eig_p),
            cert.lmi.status.to_string(),
            if cert.verified {
                "verified".into()
            } else {
                "NOT verified".into()
            },
        ]
    })
    .collect();
    s.table(
        &[
            "law",
            "η",
            "vertices",
            "worst re-evaluated eigenvalue",
            "min eig P",
            "solver",
            "verdict",
        ],
        rows,
    );
    s
}

fn budget_section(designed: &Designed) -> Section {
    let d = &designed.design;
    match &d.certified_budget {
        Some(b) => {
            let mut s = Section::new(
                "budget",
                "Where the certificate holds: the certified budget",
            );
            let a = &b.amplitude;
            if a.verified {
                s.p(format!(
                    "Certified (METHOD.md §8b): {}. That is {:.1} % of the nominal inputs; the binding bound is {}. Invariant ellipsoid found at rate α = {:.3} 1/s, every inequality re-checked in f64 (worst vertex eigenvalue {:.2e}).",
                    b.covers,
                    100.0 * b.scale_of_nominal,
                    a.binding_row.as_deref().unwrap_or("none"),
                    a.alpha,
                    a.worst_eigenvalue
                ));
            } else {
                s.warn(format!(
                    "No exogenous budget is certified: {}. The certificate then holds only for trajectories that stay in the validity domain by themselves, which nothing guarantees.",
                    a.reason.as_deref().unwrap_or("no scale passed the re-check")
                ));
            }
            if d.bank.is_some() {
                s.warn("This budget is of the loop on the case's single observer; the loop that runs is the bank's, which it does not cover: no run of this case is counted inside it.");
            }
            s
        }
        None => {
            let mut s = Section::new("budget", "Where the certificate holds");
            s.warn(match &designed.plant {
                Plant::Vehicle(_) => "The certificate is a statement about the T–S model inside its validity domain (premise within the fit range, the design's speed); this case computes no exogenous budget, so nothing says which inputs keep the vehicle there. vehicle-afs computes one.".to_string(),
                Plant::Ts(front) => format!(
                    "The certificate is a statement about the T–S model inside {}; this case computes no exogenous budget, so nothing says which initial states and inputs keep the plant there.",
                    crate::plant::ts::report::domain_words(front)
                ),
            });
            s
        }
    }
}

/// The metrics table: per run RMS / max of every state's estimation error and deviation, every
/// fault's estimation error and the input.
fn metric_table(s: &mut Section, first: &str, sim: &SimOutcome) {
    let sg = &sim.signals;
    let mut header = vec![first.to_string()];
    let mut keys = Vec::new();
    for (k, col) in sg.state_keys.iter().zip(&sg.states) {
        header.push(format!("est. err {col}"));
        keys.push(format!("est_err_{k}"));
    }
    for k in 1..=sg.faults.len() {
        header.push(format!("fault err {k}"));
        keys.push(format!("fault_err_{k}"));
    }
    for (k, col) in sg.state_keys.iter().zip(&sg.states) {
        header.push(format!("dev {col}"));
        keys.push(format!("dev_{k}"));
    }
    if let Some(u) = sg.inputs.first() {
        header.push(u.clone());
        keys.push("u".into());
    }
    let rows = LoopRun::NOMINAL
        .iter()
        .filter_map(|run| sim.runs.get(run.name()).map(|r| (run, r)))
        .map(|(run, r)| {
            let mut row = vec![run.name().to_string()];
            for k in &keys {
                row.push(
                    r.metrics
                        .get(k)
                        .map_or("–".into(), |m| format!("{:.2e} / {:.2e}", m.rms, m.max)),
                );
            }
            row
        })
        .collect();
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    s.table(&header, rows);
}

/// What each run did to the plant: the plant's physics verdict as a table.
fn physics_table(s: &mut Section, runs: &BTreeMap<String, RunSummary>, sim: &SimOutcome) {
    let mut header: Vec<String> = vec!["run".into()];
    let first = runs.values().next().map(|r| &r.physics);
    match first {
        Some(Physics::Vehicle(_)) | None => header.extend(
            [
                "max |β| (rad)",
                "max |r| (rad/s)",
                "max |a_y| / μg (m/s²)",
                "max |α_f| / slip_max (rad)",
            ]
            .map(String::from),
        ),
        Some(Physics::Ts(_)) => {
            header.extend(sim.signals.states.iter().map(|c| format!("max |{c}|")));
            header.extend(sim.signals.state_keys.iter().map(|k| format!("|{k}(T)|")));
            header.push("premise range".into());
        }
    }
    header.push("flags".into());
    let rows = LoopRun::NOMINAL
        .iter()
        .filter_map(|run| runs.get(run.name()).map(|r| (run, r)))
        .map(|(run, r)| {
            let mut row = vec![run.name().to_string()];
            match &r.physics {
                Physics::Vehicle(p) => row.extend([
                    format!("{:.3}", p.max_beta),
                    format!("{:.3}", p.max_r),
                    format!("{:.2} / {:.2}", p.max_ay, p.mu_g),
                    format!("{:.3} / {}", p.max_premise, p.slip_max),
                ]),
                Physics::Ts(p) => {
                    row.extend(p.max_abs_state.iter().map(|v| format!("{v:.4e}")));
                    row.extend(p.final_abs_state.iter().map(|v| format!("{v:.3e}")));
                    row.push(format!("[{:.4}, {:.4}]", p.min_premise, p.max_premise));
                }
            }
            let flags = r.physics.flags();
            row.push(if flags.is_empty() {
                "–".into()
            } else {
                flags.join("; ")
            });
            row
        })
        .collect();
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    s.table(&header, rows);
}

fn simulation_section(
    designed: &Designed,
    sim: &SimOutcome,
    comparison: Option<&(Designed, SimOutcome)>,
) -> Section {
    let mut s = Section::new("simulations", "Simulations");
    s.p(format!(
        "Plant: {}; loop: {}. FTC with vs without faults: max |Δu| = {:.2e}, max |Δx̂| = {:.2e}. Entries are RMS / max.",
        sim.plant, sim.integration, sim.ftc_fault_invariance[0], sim.ftc_fault_invariance[1]
    ));
    if let Some(what) = &sim.design_mismatch {
        s.warn(format!(
            "The design was made for another plant (a robustness study): {what}. Its certificate and budget do not cover these runs."
        ));
    }
    metric_table(&mut s, "run", sim);
    s.p(match &designed.plant {
        Plant::Vehicle(_) => format!("What each run did to the car: a_y = U (β̇ + r) is the lateral acceleration (the road gives at most μ g); a run spins when max |β| > {} rad, and leaves the T–S validity domain when the premise |α_f| exceeds the fit range.", crate::plant::vehicle::SPIN_BETA),
        Plant::Ts(front) => format!("What each run did to the plant: the largest and the final magnitude of each state and the premise's range; a run is flagged when it leaves {}.", crate::plant::ts::report::domain_words(front)),
    });
    physics_table(&mut s, &sim.runs, sim);
    if let Some((pd, ps)) = comparison {
        s.p(format!(
            "Same truth (faults on gyro 1 only), paper observer structure (γ = {:.4}): its state estimate ignores the healthy gyro.",
            pd.design.observer.gamma
        ));
        metric_table(&mut s, "run (paper structure)", ps);
        physics_table(&mut s, &ps.runs, ps);
    }
    for (name, caption) in [
        (
            "fig3-inputs",
            "Fig. 3: the disturbances and the known inputs.",
        ),
        (
            "fig4-faults-control",
            "Fig. 4: faults with their estimates, and the control input with and without FTC.",
        ),
        (
            "fig5-states",
            "Fig. 5: states without and with FTC against the fault-free run.",
        ),
        ("fig6-errors", "Fig. 6: state- and fault-estimation errors."),
    ] {
        s.figure(name, caption);
    }
    s
}

fn bank_section(case: &Case, diagnosis: &serde_json::Value) -> Section {
    let mut s = Section::new("bank", "Fault isolation: the bank of observers");
    let (paragraphs, scope) = crate::law::bank::report::report_paragraphs(case, diagnosis);
    for line in paragraphs {
        s.p(line);
    }
    s.figure("bank-timeline", "Bank timeline of the nominal scenario: faults, each residual over its threshold (with the release line), the decision and the alarm, and r with its estimate.");
    s.warn(scope);
    s
}

fn campaign_section(case: &Case, designed: &Designed, c: &ShardFile, seconds: f64) -> Section {
    let mut s = Section::new("campaign", "Robustness campaign");
    s.p(format!(
        "{} drawn plants and scenarios (seed {}), {seconds:.1} s; the design is fixed. Each run simulates four closed loops on the same plant; a loop passes a run when every criterion that judges it holds.",
        c.records.len(),
        c.seed,
    ));
    let settings = &c.settings;
    let void_of = |run: LoopRun| -> String {
        settings
            .void_criteria
            .iter()
            .filter(|v| v.law == run.name() || v.law == "all")
            .map(|v| v.criterion.clone())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let rows: Vec<Vec<String>> = crate::campaign::pass_rates(c)
        .into_iter()
        .map(|(run, v)| {
            let judged: Vec<&str> = settings
                .criteria
                .iter()
                .filter(|k| run.judged(k.needs))
                .map(|k| k.key.as_str())
                .collect();
            vec![
                run.words().to_string(),
                format!("{:.1} %", 100.0 * v),
                judged.join(", "),
                void_of(run),
            ]
        })
        .collect();
    s.table(
        &["loop", "pass rate", "judged on", "void (cannot fail)"],
        rows,
    );
    for v in &settings.void_criteria {
        s.warn(format!("{} for {}: {}", v.criterion, v.law, v.reason));
    }
    if let Some(b) = crate::campaign::budget_counts(c).as_object() {
        let inside = b["inside"]["runs"].as_u64().unwrap_or(0);
        let outside = b["outside"]["runs"].as_u64().unwrap_or(0);
        let failures = b["failures_inside"].as_u64().unwrap_or(0);
        let text = format!(
            "Certified budget: {inside} runs lie inside it (plant in the design's range, inputs within the certified amplitudes), {outside} outside; FTC runs inside the budget that fail: {failures}{}.",
            if failures == 0 { "" } else { " — each one contradicts the certificate: a bug" }
        );
        if failures == 0 {
            s.p(text);
        } else {
            s.warn(text);
        }
    }
    let spins = c
        .records
        .iter()
        .filter(|r| r.metric(LoopRun::FTC_FAULTS, "max_beta") > crate::plant::vehicle::SPIN_BETA)
        .count();
    if case.performance.is_none() && designed.plant.as_vehicle().is_some() && spins > 0 {
        s.warn(format!(
            "With this controller the car spins (|β| > 0.5 rad) in {spins} of {} runs with FTC: the design's objective (the paper's minimal gain at a fixed decay rate) gives the law no authority on the nonlinear car. The case vehicle-afs designs for performance over the whole speed and friction range and certifies its budget: tsftc run vehicle-afs.",
            c.records.len()
        ));
    }
    s.figure(
        "campaign-histograms",
        "Distributions of each criterion's metric for the loops it judges (the fault-free FTC loop left out), with the limit.",
    );
    s.figure(
        "campaign-pass-map",
        format!(
            "Pass / fail over {} and {}, for each loop.",
            settings.param_names.first().map_or("", String::as_str),
            settings.param_names.get(1).map_or("", String::as_str)
        ),
    );
    s
}

/// The report of a run: see the module's doc.
pub fn document(
    case: &Case,
    designed: &Designed,
    sim: &SimOutcome,
    comparison: Option<&(Designed, SimOutcome)>,
    campaign: Option<(&ShardFile, f64)>,
) -> Document {
    let d = &designed.design;
    let h = headline(case, designed, sim, campaign.map(|(c, _)| c));
    let mut sections = match &designed.plant {
        Plant::Vehicle(v) => crate::plant::vehicle::report::sections(case, v),
        Plant::Ts(front) => crate::plant::ts::report::sections(front, d),
    };
    sections.push(structure_section(d));
    sections.push(observer_section(d));
    sections.push(controller_section(case, d));
    sections.push(certificate_section(designed));
    sections.push(budget_section(designed));
    sections.push(simulation_section(designed, sim, comparison));
    if let Some(diagnosis) = &sim.diagnosis {
        sections.push(bank_section(case, diagnosis));
    }
    if let Some((c, seconds)) = campaign {
        sections.push(campaign_section(case, designed, c, seconds));
    }
    if designed.plant.as_vehicle().is_some() {
        sections.push(crate::plant::vehicle::report::errata_section());
    }
    Document {
        title: format!("tsftc report — {}", case.name),
        description: case.description.clone(),
        verdict: Verdict {
            ok: h.green,
            text: h.text,
            notes: h.notes,
        },
        sections,
    }
}
