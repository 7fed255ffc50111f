//! A `[ts]` case end to end (issue 18, item 0): the researcher's T–S model is both the design
//! model and the simulated plant. This module is the plant-specific front end (the model, its
//! premise map and validity domain from the case) and the plant-specific ends of simulation,
//! campaign and report; the design itself goes through the stages the vehicle uses,
//! [`crate::design::design_back_end`] (structure → observer → controller → certificates).

use crate::case::simulation::PlantChoice;
use crate::case::ts::{EquationPlant, Named, StatePremise, TsCampaign, TsSection};
use crate::case::Case;
use crate::design::{self, design_back_end, DesignFile, MeasuredPremise, Timings};
use crate::simulate::integrator_of;
use crate::{Error, Progress};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use report::{Figure, LineStyle, Panel, Series};
use serde::{Deserialize, Serialize};
use sim::run::{
    metrics, run_law, simulate, trace_columns, Integrator, LoopSetup, RmsMax, Scenario, Trace,
    TsPlant, RUNS,
};
use sim::runtime::ObserverController;
use std::collections::BTreeMap;
use synth::controller::design_controller_robust;
use synth::descriptor::{Plant, RuleOutputs};
use tsmodel::TsModel;

/// What the front end of a `[ts]` case yields: the T–S model (design model and simulated
/// plant), its premise map and the section it came from.
#[derive(Clone, Debug)]
pub struct TsFrontEnd {
    /// The model, checked (`TsSection::model`).
    pub model: TsModel,
    /// ξ = x_k or |x_k|.
    pub premise: StatePremise,
    /// The case's `[ts]` section (names, units, domain).
    pub section: TsSection,
    /// The nonlinear plant of `[ts.equations]`, when the simulations run on it (the case has
    /// the section and `[simulation]` does not choose `plant = "ts"`).
    pub equations: Option<EquationPlant>,
    /// One output map per rule (`[ts] C` as a list, METHOD.md §3d): the sensors read
    /// `y = Σ_i μ_i C_i x + D_f f`, and `model.c` is their mean, the reference map. `None`:
    /// one C.
    pub rule_c: Option<Vec<DMatrix<f64>>>,
}

impl TsFrontEnd {
    /// What the simulations run on, in words.
    pub fn plant_label(&self) -> &'static str {
        if self.equations.is_some() {
            "the nonlinear equations of [ts.equations]"
        } else {
            "the T–S model of [ts]"
        }
    }
}

/// Whether a run's states (one column per state) leave the region of a `[ts.sector]` case, on
/// which the T–S model is exact and the premise bound proven (METHOD.md §11), or the region a
/// `[ts.linearization]` case gives (§11b); false for other cases, whose validity is the
/// premise's domain alone.
pub fn leaves_region(section: &TsSection, states: &[Vec<f64>]) -> bool {
    let region = match (&section.sector_summary, &section.linearization_summary) {
        (Some(sector), _) => &sector.region,
        (None, Some(lin)) => &lin.region,
        (None, None) => return false,
    };
    states
        .iter()
        .zip(region)
        .any(|(v, [lo, hi])| v.iter().any(|x| !(lo..=hi).contains(&x)))
}

/// Whether a run's true premises leave their validity domains: premise 1 (`premise true`)
/// its `premise.domain`, premise k of a grid (`premise k true`) the domain of its entry; a
/// missing column counts as leaving (nothing is known there).
pub fn leaves_domains(section: &TsSection, trace: &sim::run::Trace) -> bool {
    let outside = |column: &str, [lo, hi]: [f64; 2]| match trace.try_column(column) {
        Ok(v) => v.iter().any(|x| !(lo..=hi).contains(x)),
        Err(_) => true,
    };
    outside("premise true", section.premise.domain)
        || (section.grid.iter().enumerate().skip(1))
            .any(|(k, (spec, _))| outside(&format!("premise {} true", k + 1), spec.domain))
}

/// The front end of a `[ts]` case.
///
/// # Errors
/// [`Error::Input`] when the case has no `[ts]` section or its model is not valid.
pub fn front_end(case: &Case) -> Result<TsFrontEnd, Error> {
    let section = case.ts.clone().ok_or_else(|| {
        Error::Input(format!(
            "case '{}' has no [ts] section (it is a vehicle case)",
            case.name
        ))
    })?;
    let origin = format!("case '{}'", case.name);
    let model = section.model(&origin)?;
    let equations = match case.simulation.plant {
        PlantChoice::Nonlinear => section.equation_plant(&origin)?,
        PlantChoice::Ts => None,
    };
    let rule_c = section.rule_output_maps(&origin)?;
    Ok(TsFrontEnd {
        model,
        premise: section.premise_map(&origin)?,
        section,
        equations,
        rule_c,
    })
}

/// A `[ts]` case's design.
pub struct TsDesignOutcome {
    /// The front end it was made from.
    pub front: TsFrontEnd,
    /// design.json (the same record as the vehicle's: `verify` and `simulate --design` read it).
    pub design: DesignFile,
}

/// front end → structure → observer (METHOD.md §3) → controller (§5, `[controller]`, no
/// uncertainty vertices) → certificates (§6), by the stages the vehicle uses.
///
/// # Errors
/// Bad input of the front end; the first stage that fails.
pub fn run_ts_design(case: &Case) -> Result<TsDesignOutcome, Error> {
    let front = front_end(case)?;
    let mut plant = Plant::from_ts(&front.model, &[])?;
    if let Some(maps) = &front.rule_c {
        // the sensors' maps per rule (§3d); the plant's vertices are its rules
        let (p, m) = (plant.p(), plant.m());
        let vertex_c = plant
            .vertices
            .iter()
            .map(|v| maps[v.rule].clone())
            .collect();
        let vertex_d = vec![DMatrix::zeros(p, m); plant.vertices.len()];
        plant = plant.with_outputs(RuleOutputs {
            c: maps.clone(),
            d: vec![DMatrix::zeros(p, m); maps.len()],
            vertex_c,
            vertex_d,
        })?;
    }
    let controller = |plant: &Plant| {
        Ok((
            design_controller_robust(&plant.a, &plant.b, &[], &plant.c, &case.controller)?,
            None,
        ))
    };
    if front.section.premise.measured && front.rule_c.is_some() {
        return Err(Error::Input(format!(
            "case '{}': [ts] premise.measured: the sensors' maps depend on the rule ([ts] C is one matrix per rule, METHOD.md §3d), so no fixed combination of y reads the premise's states; remove `measured`",
            case.name
        )));
    }
    let measured = if front.section.premise.measured {
        let states = front
            .section
            .premise_states(&format!("case '{}'", case.name))?;
        let u = synth::structure::analyse(&plant).fault_free_combinations;
        let mp = MeasuredPremise::new(&states, &u, &plant.c).map_err(|j| {
            Error::Input(format!(
                "case '{}': [ts] premise.measured: the premise uses '{}', which is not a combination of the fault-free sensors (the rows of U C, U D_f = 0): it can only be estimated; remove `measured`",
                case.name, front.section.states[j].name
            ))
        })?;
        // the same check a design file gets when it is read back
        mp.check(&plant)
            .map_err(|what| Error::Failed(format!("case '{}': {what}", case.name)))?;
        Some(mp)
    } else {
        None
    };
    let design = design_back_end(
        case,
        plant,
        Timings::default(),
        controller,
        |_, _, _| Ok(None),
        measured,
    )?;
    Ok(TsDesignOutcome { front, design })
}

/// A stored design to simulate on the case's plant (`simulate --design`): it must read the
/// premise as the case does ([`check_premise_reading`], never waived), and a design made for
/// other matrices ([`design_mismatch`]) is refused unless `plant_differs`; returns the
/// mismatch, which the outcome then states. `origin` names the design (its file).
///
/// # Errors
/// [`Error::Input`] naming `origin` and what differs.
pub fn stored_design_for(
    case: &Case,
    front: &TsFrontEnd,
    stored: &DesignFile,
    origin: &str,
    plant_differs: bool,
) -> Result<Option<String>, Error> {
    check_premise_reading(stored, &front.section)
        .map_err(|e| Error::Input(format!("{origin}: {e}")))?;
    let mismatch = design_mismatch(stored, &front.model, front.rule_c.as_deref());
    if let (Some(what), false) = (&mismatch, plant_differs) {
        return Err(Error::Input(format!(
            "{origin}: made for another plant than case '{}' (design for '{}'): {what}; pass --plant-differs (Python: plant_differs=True) if that is the point",
            case.name, stored.case
        )));
    }
    Ok(mismatch)
}

/// Whether a stored design reads the premise as the case defines it (METHOD.md §6a): a design
/// whose certificate assumes a measured premise must read from the sensors every state the
/// case's premise uses, and a case that declares its premise measured needs a design that
/// reads it. Unlike a plant mismatch this cannot be waived: the runtime would schedule on
/// states the certificate assumed measured.
///
/// # Errors
/// [`Error::Input`] saying what differs.
pub fn check_premise_reading(design: &DesignFile, section: &TsSection) -> Result<(), Error> {
    let origin = format!("design for '{}'", design.case);
    let used = section.premise_states(&origin)?;
    match (&design.measured_premise, section.premise.measured) {
        (None, false) => Ok(()),
        (Some(mp), true) if used.iter().all(|j| mp.states.contains(j)) => Ok(()),
        (Some(mp), _) => Err(Error::Input(format!(
            "{origin}: it reads the premise's states {:?} from the sensors (measured premise, METHOD.md §6a), but the case's premise uses states {:?}{}: its certificate does not cover this case's loop",
            mp.states.iter().map(|j| j + 1).collect::<Vec<_>>(),
            used.iter().map(|j| j + 1).collect::<Vec<_>>(),
            if section.premise.measured { "" } else { " and is not declared measured" }
        ))),
        (None, true) => Err(Error::Input(format!(
            "{origin}: it schedules on the estimated premise, but the case declares its premise measured: design the case again"
        ))),
    }
}

/// How a stored design's plant differs from a `[ts]` case's model (`None`: it is the same).
pub fn design_mismatch(
    design: &DesignFile,
    model: &TsModel,
    rule_c: Option<&[DMatrix<f64>]>,
) -> Option<String> {
    let p = &design.plant;
    let same = |a: &DMatrix<f64>, b: &DMatrix<f64>| a.shape() == b.shape() && a == b;
    let list_same = |a: &[DMatrix<f64>], b: &[DMatrix<f64>]| {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| same(x, y))
    };
    let mut what = Vec::new();
    if !list_same(&p.a, &model.a) {
        what.push("A_i");
    }
    if !list_same(&p.b, &model.b) {
        what.push("B_i");
    }
    for (name, a, b) in [
        ("C", &p.c, &model.c),
        ("Bd", &p.bd, &model.bd),
        ("Df", &p.df, &model.df),
    ] {
        if !same(a, b) {
            what.push(name);
        }
    }
    // the maps per rule and per plant vertex (a [ts] plant's vertices are its rules)
    let same_rule_c = match (&p.outputs, rule_c) {
        (None, None) => true,
        (Some(o), Some(b)) => {
            list_same(&o.c, b)
                && o.vertex_c.len() == p.vertices.len()
                && (p.vertices.iter().zip(&o.vertex_c))
                    .all(|(v, c)| b.get(v.rule).is_some_and(|m| same(c, m)))
        }
        _ => false,
    };
    if !same_rule_c {
        what.push("the per-rule C_i");
    }
    (!what.is_empty()).then(|| format!("{} differ", what.join(", ")))
}

/// One simulated run of a `[ts]` case.
#[derive(Clone, Debug, Serialize)]
pub struct TsRun {
    /// Metrics as for the vehicle: `est_err_<state>`, `dev_<state>` (against the fault-free
    /// FTC run), `fault_err_<k>`, `u` (the first input).
    pub metrics: BTreeMap<String, RmsMax>,
    /// max_t |x_k(t)| per state.
    pub max_abs_state: Vec<f64>,
    /// |x_k(T)| per state.
    pub final_abs_state: Vec<f64>,
    /// max of the true premise (premise 1 of several: `leaves_domain` checks every premise
    /// against its domain, and the traces hold each one).
    pub max_premise: f64,
    /// min of the true premise (premise 1 of several).
    pub min_premise: f64,
    /// A true premise left its domain ([`leaves_domains`]), or (a `[ts.sector]` or
    /// `[ts.linearization]` case) a state left the region: the T–S model (and the certificate)
    /// says nothing about the plant on that stretch.
    pub leaves_domain: bool,
    /// Right-hand-side evaluations.
    pub rhs_evaluations: usize,
    /// Wall time (s).
    pub seconds: f64,
}

/// The five runs of a `[ts]` case.
pub struct TsSimOutcome {
    /// Traces per run in [`RUNS`] order, with the case's names and units in the columns.
    pub traces: Vec<(String, Trace)>,
    /// Per run.
    pub runs: BTreeMap<String, TsRun>,
    /// How the design's plant differs from the case's model (`simulate --design` with
    /// `--plant-differs`).
    pub design_mismatch: Option<String>,
    /// What was simulated ([`TsFrontEnd::plant_label`]).
    pub plant: &'static str,
}

/// The trace columns as `sim` names them (`f1 (rad/s)`, `u1 (rad)`, `d1 (kN·m)`, the
/// vehicle's units) renamed with the case's own names and units.
fn rename_columns(trace: &mut Trace, section: &TsSection, m: usize, nd: usize, s: usize) {
    let dist = section.disturbance_names(nd);
    let mut map: BTreeMap<String, String> = BTreeMap::new();
    for k in 1..=s {
        map.insert(format!("f{k} (rad/s)"), format!("f{k}"));
        map.insert(format!("f{k} est (rad/s)"), format!("f{k} est"));
    }
    for (k, input) in section.inputs.iter().enumerate().take(m) {
        let unit = if input.unit.is_empty() {
            String::new()
        } else {
            format!(" ({})", input.unit)
        };
        map.insert(format!("u{} (rad)", k + 1), format!("u{}{unit}", k + 1));
        map.insert(
            format!("known input {} (rad)", k + 1),
            format!("known input {}{unit}", k + 1),
        );
    }
    for (k, d) in dist.iter().enumerate() {
        let unit = if d.unit.is_empty() {
            String::new()
        } else {
            format!(" ({})", d.unit)
        };
        map.insert(format!("d{} (kN·m)", k + 1), format!("d{}{unit}", k + 1));
    }
    for c in &mut trace.columns {
        if let Some(new) = map.get(c) {
            *c = new.clone();
        }
    }
}

fn state_columns(section: &TsSection) -> Vec<String> {
    section.states.iter().map(Named::column).collect()
}

/// One closed loop of a design on a T–S plant (`plant`, possibly perturbed from the design's
/// model) over a compiled scenario.
fn one_loop<P: sim::run::Plant>(
    design: &DesignFile,
    front: &TsFrontEnd,
    plant: &P,
    scenario: &sim::run::CompiledScenario,
    name: &str,
    integrator: Integrator,
) -> Result<Trace, Error> {
    let model = &front.model;
    let (law, with_faults) = run_law(name)
        .ok_or_else(|| Error::Failed(format!("run '{name}' has no law (known: {RUNS:?})")))?;
    let runtime = ObserverController::new(&design.runtime_law(), &model.rules, &model.df, law)
        .map_err(|e| Error::Failed(e.to_string()))?;
    let cols = state_columns(&front.section);
    let col_refs: Vec<&str> = cols.iter().map(String::as_str).collect();
    let columns = trace_columns(&col_refs, model.s(), model.m(), model.nd(), model.r());
    let setup = LoopSetup {
        plant,
        premise: &front.premise,
        rules: &model.rules,
        c: &model.c,
        rule_c: front.rule_c.as_deref(),
        df: &model.df,
        runtime,
        scenario,
        with_faults,
    };
    simulate(setup, integrator, columns)
        .map_err(|e| Error::Failed(format!("simulation '{name}': {e}")))
}

fn compile(
    case: &Case,
    model: &TsModel,
    scenario: &Scenario,
) -> Result<sim::run::CompiledScenario, Error> {
    scenario
        .compile(model.n(), model.m(), model.nd(), model.s())
        .map_err(|e| Error::Input(format!("case '{}': [scenario] {e}", case.name)))
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(
        0.0f64,
        |m, x| if x.is_nan() { f64::NAN } else { m.max(x.abs()) },
    )
}

/// The five runs (FTC and no FTC, with and without faults, u = 0) of a design on the case's
/// T–S model, with the case's `[simulation]` integrator.
///
/// # Errors
/// [`Error::Input`] for a scenario that does not fit the model; [`Error::Failed`] when a
/// simulation fails (diverges).
pub fn simulate_ts(
    case: &Case,
    design: &DesignFile,
    front: &TsFrontEnd,
) -> Result<TsSimOutcome, Error> {
    let scenario = case.scenario();
    let model = &front.model;
    let compiled = compile(case, model, &scenario)?;
    let integrator = integrator_of(case, &scenario)?;
    let cols = state_columns(&front.section);
    let keys: Vec<String> = front
        .section
        .states
        .iter()
        .map(|s| s.name.clone())
        .collect();
    let (key_refs, col_refs): (Vec<&str>, Vec<&str>) = (
        keys.iter().map(String::as_str).collect(),
        cols.iter().map(String::as_str).collect(),
    );
    let mut traces = Vec::new();
    let mut seconds = BTreeMap::new();
    for name in RUNS {
        let t0 = std::time::Instant::now();
        let trace = match &front.equations {
            Some(eq) => one_loop(design, front, eq, &compiled, name, integrator)?,
            None => {
                let plant = TsPlant {
                    model,
                    premise: &front.premise,
                };
                one_loop(design, front, &plant, &compiled, name, integrator)?
            }
        };
        seconds.insert(name, t0.elapsed().as_secs_f64());
        traces.push((name.to_string(), trace));
    }
    let reference = traces[1].1.clone(); // ftc_faultfree
    let mut runs = BTreeMap::new();
    for (name, trace) in &traces {
        let xi = trace.column("premise true");
        let (min_premise, max_premise) = xi
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            });
        let states: Vec<Vec<f64>> = cols.iter().map(|c| trace.column(c)).collect();
        runs.insert(
            name.clone(),
            TsRun {
                metrics: metrics(trace, &reference, &key_refs, &col_refs, model.s()),
                max_abs_state: states.iter().map(|v| max_abs(v)).collect(),
                final_abs_state: states
                    .iter()
                    .map(|v| v.last().copied().unwrap_or(f64::NAN).abs())
                    .collect(),
                max_premise,
                min_premise,
                leaves_domain: leaves_domains(&front.section, trace)
                    || leaves_region(&front.section, &states),
                rhs_evaluations: trace.stats.rhs_evaluations,
                seconds: seconds[name.as_str()],
            },
        );
    }
    for (_, trace) in &mut traces {
        rename_columns(trace, &front.section, model.m(), model.nd(), model.s());
    }
    Ok(TsSimOutcome {
        traces,
        runs,
        design_mismatch: None,
        plant: front.plant_label(),
    })
}

fn series(trace: &Trace, col: &str, label: &str, style: LineStyle) -> Series {
    Series {
        label: label.into(),
        x: trace.column("t (s)"),
        y: trace.column(col),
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

/// The figures of a `[ts]` simulation: `states` (each state with FTC under faults, its
/// estimate, and the fault-free FTC run; no FTC under faults), `faults` (each fault and its
/// estimate) and `inputs` (the controller's inputs of the FTC and no-FTC runs under faults).
pub fn figures(out: &TsSimOutcome, section: &TsSection, s: usize) -> Vec<Figure> {
    let get = |name: &str| out.traces.iter().find(|(n, _)| n == name).map(|(_, t)| t);
    let (Some(ftc), Some(ftc0), Some(noftc)) =
        (get("ftc_faults"), get("ftc_faultfree"), get("noftc_faults"))
    else {
        return Vec::new();
    };
    let states = section
        .states
        .iter()
        .map(|st| {
            let c = st.column();
            panel(
                &st.name,
                &c,
                vec![
                    series(ftc, &c, "FTC, faults", LineStyle::solid(0)),
                    series(
                        ftc,
                        &format!("{c} est"),
                        "FTC estimate",
                        LineStyle::dashed(1),
                    ),
                    series(ftc0, &c, "FTC, fault-free", LineStyle::dashed(7)),
                    series(noftc, &c, "no FTC, faults", LineStyle::solid(3)),
                ],
            )
        })
        .collect();
    let faults = (1..=s)
        .map(|k| {
            panel(
                &format!("fault f{k} and its estimate (FTC run)"),
                &format!("f{k}"),
                vec![
                    series(ftc, &format!("f{k}"), &format!("f{k}"), LineStyle::solid(2)),
                    series(ftc, &format!("f{k} est"), "estimate", LineStyle::dashed(3)),
                ],
            )
        })
        .collect();
    let inputs = section
        .inputs
        .iter()
        .enumerate()
        .map(|(k, input)| {
            let col = if input.unit.is_empty() {
                format!("u{}", k + 1)
            } else {
                format!("u{} ({})", k + 1, input.unit)
            };
            panel(
                &format!("controller input {}", input.name),
                &col,
                vec![
                    series(ftc, &col, "FTC, faults", LineStyle::solid(0)),
                    series(noftc, &col, "no FTC, faults", LineStyle::solid(3)),
                ],
            )
        })
        .collect();
    let fig = |name: &str, panels: Vec<Panel>| Figure {
        name: name.into(),
        columns: panels.len().clamp(1, 2),
        panels,
        width: 1400,
        height: 500,
    };
    vec![
        fig("states", states),
        fig("faults", faults),
        fig("inputs", inputs),
    ]
}

/// metrics.json of a `[ts]` simulation.
#[derive(Serialize)]
pub struct TsMetricsFile<'a> {
    /// Case name.
    pub case: &'a str,
    /// What was simulated: "the T–S model of [ts]" or "the nonlinear equations of
    /// [ts.equations]".
    pub plant: &'static str,
    /// Per run.
    pub simulations: &'a BTreeMap<String, TsRun>,
    /// Runs whose true premise left the validity domain.
    pub flagged: Vec<String>,
    /// How the design's plant differs from the case's, when simulated on purpose.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub design_for_another_plant: Option<&'a str>,
}

/// metrics.json's record.
pub fn metrics_file<'a>(case: &'a Case, out: &'a TsSimOutcome) -> TsMetricsFile<'a> {
    TsMetricsFile {
        case: &case.name,
        plant: out.plant,
        simulations: &out.runs,
        flagged: out
            .runs
            .iter()
            .filter(|(_, r)| r.leaves_domain)
            .map(|(n, _)| format!("{n}: leaves a premise's validity domain"))
            .collect(),
        design_for_another_plant: out.design_mismatch.as_deref(),
    }
}

/// The readable summary of a `[ts]` simulation.
pub fn sim_summary(out: &TsSimOutcome, section: &TsSection) -> String {
    let names: Vec<String> = section
        .states
        .iter()
        .map(|s| format!("max|{}|", s.name))
        .collect();
    let mut s = format!(
        "{:<16} {} {:>12} {:>10} {:>8}\n",
        "run",
        names.iter().map(|n| format!("{n:>14}")).collect::<String>(),
        "max premise",
        "max |u1|",
        "rhs"
    );
    for name in RUNS {
        if let Some(r) = out.runs.get(name) {
            s += &format!(
                "{name:<16} {} {:>12.4} {:>10.4} {:>8}{}\n",
                r.max_abs_state
                    .iter()
                    .map(|v| format!("{v:>14.4e}"))
                    .collect::<String>(),
                r.max_premise,
                r.metrics.get("u").map_or(f64::NAN, |m| m.max),
                r.rhs_evaluations,
                if r.leaves_domain {
                    "  LEAVES THE VALIDITY DOMAIN"
                } else {
                    ""
                }
            );
        }
    }
    s
}

/// One run of a `[ts]` campaign.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TsCampaignRecord {
    /// Run index.
    pub index: usize,
    /// The largest |ε| of the sampled matrix perturbation.
    pub max_perturbation: f64,
    /// The scale of x0.
    pub x0_scale: f64,
    /// Per law (`ftc_faults`, `ftc_faultfree`, `noftc_faults`, `open_loop`): passed.
    pub pass: BTreeMap<String, bool>,
    /// Per law: max_k |x_k(T)| / max_k |x_k(0)| (∞ when the run diverged, written `"inf"`).
    #[serde(with = "crate::json_float::map")]
    pub final_ratio: BTreeMap<String, f64>,
    /// Per law: a true premise left its validity domain (or a state the region).
    pub leaves_domain: BTreeMap<String, bool>,
}

/// What marks a file as a `[ts]` campaign (or one of its shards), beside the vehicle's.
pub const TS_CAMPAIGN_KIND: &str = "ts-campaign";

/// A `[ts]` campaign, or the shard `K/M` of one (the runs with index mod M = K): the shard
/// files of `tsftc campaign --shard` are this, and [`merge_ts`] joins them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TsCampaignResult {
    /// Always [`TS_CAMPAIGN_KIND`].
    pub kind: String,
    /// The case's name.
    pub case: String,
    /// Where the case came from (a file or an embedded name), as the replay command needs it.
    pub case_source: String,
    /// [`case_fingerprint`] of the case the runs were designed and simulated from.
    pub fingerprint: String,
    /// The settings (the case's `[ts.campaign]` with the runs and seed in force; `runs` is the
    /// campaign's total, of which a shard holds its share).
    pub settings: TsCampaign,
    /// `[K, M]`: the runs with index mod M = K (`[0, 1]`: the whole campaign).
    pub shard: [usize; 2],
    /// Per law: the fraction of the records that passed.
    pub pass_rate: BTreeMap<String, f64>,
    /// The records, in index order.
    pub records: Vec<TsCampaignRecord>,
    /// Wall time of the runs (s); of a merged campaign, the shards' wall times summed (the
    /// compute time, not the elapsed time).
    pub seconds: f64,
}

fn pass_rates(records: &[TsCampaignRecord]) -> BTreeMap<String, f64> {
    CAMPAIGN_LAWS
        .iter()
        .map(|law| {
            let passed = records.iter().filter(|r| r.pass[*law]).count();
            (law.to_string(), passed as f64 / records.len().max(1) as f64)
        })
        .collect()
}

/// The laws a campaign run simulates.
pub const CAMPAIGN_LAWS: [&str; 4] = ["ftc_faults", "ftc_faultfree", "noftc_faults", "open_loop"];

/// [`CAMPAIGN_LAWS`] in the order of a record's maps (sorted).
const CAMPAIGN_LAWS_SORTED: [&str; 4] =
    ["ftc_faultfree", "ftc_faults", "noftc_faults", "open_loop"];

/// A fingerprint of what a `[ts]` campaign's runs depend on besides their index and seed: the
/// case as read (every section: model, equations, controller, observer, scenario, campaign)
/// and the tsftc version, by FNV-1a 64 of its JSON (stable across platforms and builds, unlike
/// the standard hasher). Shards merge only with equal fingerprints: a shard designed from an
/// edited case file or by another version is another campaign.
pub fn case_fingerprint(case: &Case) -> String {
    let text = serde_json::to_string(case).unwrap_or_default() + env!("CARGO_PKG_VERSION");
    let hash = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    format!("{hash:016x}")
}

/// The runs of shard `(K, M)` of a `[ts]` campaign of `runs` runs, or why it holds none:
/// checked before any design work.
///
/// # Errors
/// [`Error::Input`] for `M = 0`, `K ≥ M` or a shard without runs (`K ≥ runs`).
pub fn shard_runs(case: &Case, runs: usize, shard: (usize, usize)) -> Result<Vec<usize>, Error> {
    let (k, m) = shard;
    if m == 0 || k >= m || k >= runs {
        return Err(Error::Input(format!(
            "case '{}': shard {k}/{m} of {runs} runs holds no run (K < M and K < runs)",
            case.name
        )));
    }
    Ok((k..runs).step_by(m).collect())
}

/// The run count of a `[ts]` campaign: `runs`, or the case's `[ts.campaign] runs`.
pub fn ts_campaign_runs(case: &Case, runs: Option<usize>) -> usize {
    runs.unwrap_or_else(|| {
        (case.ts.as_ref())
            .and_then(|t| t.campaign.as_ref())
            .map_or(TsCampaign::default().runs, |c| c.runs)
    })
}

/// Monte Carlo runs of the fixed design on perturbed T–S plants (`[ts.campaign]`), the runs of
/// `shard = (K, M)` only (index mod M = K; `(0, 1)`: all): each run
/// multiplies every entry of every `A_i`, `B_i` by `1 + ε`, ε ~ U(−ρ, ρ), scales `x0` and
/// simulates the four laws by Dormand–Prince (rtol 1e-6, atol 1e-8, 500 samples); a law passes
/// when the true premise stays in the validity domain and `max_k |x_k(T)| ≤ settle · max_k
/// |x_k(0)|` (a diverged run fails). Runs are independent and seeded by (seed, index), so a
/// result depends neither on the threads nor on the sharding.
///
/// # Errors
/// [`Error::Input`] for bad settings, a shard that holds no run or a scenario that does not
/// fit; never for a run that diverges (it fails its law).
#[allow(clippy::too_many_arguments)]
pub fn run_ts_campaign(
    case: &Case,
    design: &DesignFile,
    front: &TsFrontEnd,
    runs: Option<usize>,
    seed: Option<u64>,
    shard: (usize, usize),
    threads: usize,
    progress: &dyn Progress,
) -> Result<TsCampaignResult, Error> {
    use rayon::prelude::*;
    let settings = campaign_settings(case, front, runs, seed)?;
    let (k, m) = shard;
    let indices = shard_runs(case, settings.runs, shard)?;
    let t0 = std::time::Instant::now();
    progress.campaign_start(indices.len());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Failed(format!("campaign: cannot start threads: {e}")))?;
    let records: Vec<TsCampaignRecord> = pool.install(|| {
        indices
            .into_par_iter()
            .map(|index| {
                let (record, _) = campaign_run(case, design, front, &settings, index)?;
                progress.campaign_run_done();
                Ok(record)
            })
            .collect::<Result<_, Error>>()
    })?;
    progress.campaign_end();
    Ok(TsCampaignResult {
        kind: TS_CAMPAIGN_KIND.into(),
        case: case.name.clone(),
        case_source: case.source.clone(),
        fingerprint: case_fingerprint(case),
        settings,
        shard: [k, m],
        pass_rate: pass_rates(&records),
        records,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Shard files as read: the vehicle's campaign's or a `[ts]` campaign's (one kind per merge).
pub enum CampaignShards {
    /// Shards of the vehicle's campaign.
    Vehicle(Vec<crate::campaign::ShardFile>),
    /// Shards of a `[ts]` campaign.
    Ts(Vec<TsCampaignResult>),
}

/// Reads campaign shard files of either campaign (here, after both, so that `campaign` need
/// not know `[ts]`): each input is a `shard-*.json` file, or a directory whose
/// `shard-*.json` files are taken in name order. A file whose `kind` is
/// [`TS_CAMPAIGN_KIND`] is a `[ts]` campaign's; all must be of one kind.
///
/// # Errors
/// [`Error::Read`] or [`Error::Json`] naming the file; [`Error::Input`] for a record without
/// its sampled parameters, or shards of both kinds.
pub fn read_campaign_shards(inputs: &[std::path::PathBuf]) -> Result<CampaignShards, Error> {
    let (mut vehicle, mut ts) = (Vec::new(), Vec::new());
    for input in inputs {
        let files: Vec<std::path::PathBuf> = if input.is_dir() {
            let mut v: Vec<std::path::PathBuf> = std::fs::read_dir(input)
                .map_err(|source| Error::Read {
                    path: input.clone(),
                    source,
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.file_name().is_some_and(|n| {
                        n.to_string_lossy().starts_with("shard-")
                            && n.to_string_lossy().ends_with(".json")
                    })
                })
                .collect();
            v.sort();
            v
        } else {
            vec![input.clone()]
        };
        for f in files {
            let text = std::fs::read_to_string(&f).map_err(|source| Error::Read {
                path: f.clone(),
                source,
            })?;
            let json = |source| Error::Json {
                path: f.clone(),
                what: "shard file",
                source,
            };
            // the kind first (a vehicle shard has none), then the file as that kind, so that
            // errors keep their line and column
            #[derive(Deserialize)]
            struct Kind {
                kind: Option<String>,
            }
            let kind: Kind = serde_json::from_str(&text).map_err(json)?;
            if kind.kind.as_deref() == Some(TS_CAMPAIGN_KIND) {
                let shard: TsCampaignResult = serde_json::from_str(&text).map_err(json)?;
                // every record must hold every law (runs.csv and the pass rates read them)
                for r in &shard.records {
                    let laws = |m: Vec<&String>| m.into_iter().eq(CAMPAIGN_LAWS_SORTED.iter());
                    if !(laws(r.pass.keys().collect())
                        && laws(r.final_ratio.keys().collect())
                        && laws(r.leaves_domain.keys().collect()))
                    {
                        return Err(Error::Input(format!(
                            "{}: run {}: pass, final_ratio and leaves_domain must each hold exactly the laws {}",
                            f.display(),
                            r.index,
                            CAMPAIGN_LAWS.join(", ")
                        )));
                    }
                }
                ts.push(shard);
                continue;
            }
            let shard: crate::campaign::ShardFile = serde_json::from_str(&text).map_err(json)?;
            // every record must carry the sampled parameters the figures and runs.csv read
            if let Some(r) = shard
                .records
                .iter()
                .find(|r| r.params.len() != crate::campaign::PARAM_NAMES.len())
            {
                return Err(Error::Input(format!(
                    "{}: run {}: params has {} values, expected {} ({})",
                    f.display(),
                    r.index,
                    r.params.len(),
                    crate::campaign::PARAM_NAMES.len(),
                    crate::campaign::PARAM_NAMES.join(", ")
                )));
            }
            vehicle.push(shard);
        }
    }
    match (vehicle.is_empty(), ts.is_empty()) {
        (_, true) => Ok(CampaignShards::Vehicle(vehicle)),
        (true, false) => Ok(CampaignShards::Ts(ts)),
        (false, false) => Err(Error::Input(format!(
            "merge: {} shard files of the vehicle's campaign and {} of a [ts] campaign: merge one campaign at a time",
            vehicle.len(),
            ts.len()
        ))),
    }
}

/// Joins the shards of one `[ts]` campaign: same case, settings and split, every run exactly
/// once; the pass rates are those of all the records, the seconds the shards' summed.
///
/// # Errors
/// [`Error::Input`] for no shards, a file of another campaign or split, or a run missing or
/// present twice.
pub fn merge_ts(shards: Vec<TsCampaignResult>) -> Result<TsCampaignResult, Error> {
    let first = shards
        .first()
        .ok_or_else(|| Error::Input("merge: no shard files".into()))?
        .clone();
    let m = first.shard[1];
    let runs = first.settings.runs;
    crate::case::campaign::check_runs(runs).map_err(|why| Error::Input(format!("merge: {why}")))?;
    if m == 0 || m > runs.max(1) {
        return Err(Error::Input(format!(
            "merge: shard {:?}: a split into {m} shards of {runs} runs",
            first.shard
        )));
    }
    let mut seen = vec![false; m];
    let mut records = Vec::new();
    let mut seconds = 0.0;
    for s in &shards {
        if s.kind != TS_CAMPAIGN_KIND
            || s.case != first.case
            || s.fingerprint != first.fingerprint
            || s.settings != first.settings
        {
            return Err(Error::Input(format!(
                "merge: shard {:?} is from another campaign (case '{}' from {}: another case, an edited case file or another tsftc version, or other [ts.campaign] settings, seed or runs)",
                s.shard, s.case, s.case_source
            )));
        }
        let [k, mk] = s.shard;
        if mk != m || k >= m {
            return Err(Error::Input(format!(
                "merge: shard {k}/{mk} is not of the split into {m} of shard {:?}",
                first.shard
            )));
        }
        if std::mem::replace(&mut seen[k], true) {
            return Err(Error::Input(format!("merge: shard {k}/{m} is given twice")));
        }
        if !(s.seconds.is_finite() && s.seconds >= 0.0) {
            return Err(Error::Input(format!(
                "merge: shard {k}/{m}: seconds = {} is not a duration",
                s.seconds
            )));
        }
        if let Some(r) = s.records.iter().find(|r| r.index % m != k) {
            return Err(Error::Input(format!(
                "merge: shard {k}/{m} holds run {}, which is not of its share",
                r.index
            )));
        }
        records.extend(s.records.iter().cloned());
        seconds += s.seconds;
    }
    let missing: Vec<String> = (0..m)
        .filter(|&k| !seen[k] && k < first.settings.runs)
        .map(|k| format!("{k}/{m}"))
        .collect();
    if !missing.is_empty() {
        return Err(Error::Input(format!(
            "merge: shard {} of the split into {m} not given",
            missing.join(", ")
        )));
    }
    records.sort_by_key(|r| r.index);
    crate::campaign::check_every_run_once(records.iter().map(|r| r.index), first.settings.runs)?;
    Ok(TsCampaignResult {
        shard: [0, 1],
        pass_rate: pass_rates(&records),
        records,
        seconds,
        ..first
    })
}

/// A replayed run of a `[ts]` campaign ([`replay_ts_run`]).
#[derive(Clone, Debug, Serialize)]
pub struct TsReplay {
    /// The case's name.
    pub case: String,
    /// The campaign seed the run was drawn with.
    pub seed: u64,
    /// The run's record: equal to the campaign's row for this index and seed.
    pub record: TsCampaignRecord,
    /// Per law in [`CAMPAIGN_LAWS`] order, its trace (a law whose simulation failed has none).
    #[serde(skip)]
    pub traces: Vec<(String, Trace)>,
}

/// Replays run `index` of the case's `[ts]` campaign with `seed` (default the case's): the same
/// perturbed plant, x0 and laws as that run of [`run_ts_campaign`] (runs are seeded by
/// (seed, index) alone, so neither the run count nor the threads matter), now with the traces.
///
/// # Errors
/// As [`run_ts_campaign`].
pub fn replay_ts_run(
    case: &Case,
    design: &DesignFile,
    front: &TsFrontEnd,
    index: usize,
    seed: Option<u64>,
) -> Result<TsReplay, Error> {
    let settings = campaign_settings(case, front, None, seed)?;
    let (record, traces) = campaign_run(case, design, front, &settings, index)?;
    Ok(TsReplay {
        case: case.name.clone(),
        seed: settings.seed,
        record,
        traces,
    })
}

/// The case's `[ts.campaign]` with the runs and seed in force, validated, and the base scenario
/// checked against the model.
fn campaign_settings(
    case: &Case,
    front: &TsFrontEnd,
    runs: Option<usize>,
    seed: Option<u64>,
) -> Result<TsCampaign, Error> {
    let mut settings = front.section.campaign.clone().unwrap_or_default();
    settings.runs = ts_campaign_runs(case, runs);
    settings.seed = seed.unwrap_or(settings.seed);
    let mut check = front.section.clone();
    check.campaign = Some(settings.clone());
    check.validate_campaign(&format!("case '{}'", case.name))?;
    compile(case, &front.model, &case.scenario())?;
    Ok(settings)
}

/// Run `index` of a `[ts]` campaign: its record and the trace of every law that simulated.
fn campaign_run(
    case: &Case,
    design: &DesignFile,
    front: &TsFrontEnd,
    settings: &TsCampaign,
    index: usize,
) -> Result<(TsCampaignRecord, Vec<(String, Trace)>), Error> {
    let base = case.scenario();
    let sample = (base.duration / 500.0).max(base.step);
    let integrator = Integrator::Dp45 {
        rtol: 1e-6,
        atol: 1e-8,
        sample,
    };
    let cols = state_columns(&front.section);
    let mut rng = rand::rngs::StdRng::seed_from_u64(sim::random::splitmix64(
        settings.seed ^ sim::random::mix64((index as u64).wrapping_add(1)),
    ));
    let rho = settings.perturbation;
    let mut max_eps = 0.0f64;
    let mut perturb = |m: &DMatrix<f64>| {
        m.map(|v| {
            let e = if rho > 0.0 {
                rng.random_range(-rho..rho)
            } else {
                0.0
            };
            max_eps = max_eps.max(e.abs());
            v * (1.0 + e)
        })
    };
    // the equations' parameters, or the T–S matrices, are perturbed
    let equations = front.equations.as_ref().map(|eq| {
        let mut eq = eq.clone();
        if !eq.parameters.is_empty() {
            let p = DMatrix::from_column_slice(eq.parameters.len(), 1, &eq.parameters);
            eq.parameters = perturb(&p).as_slice().to_vec();
        }
        eq
    });
    let mut plant = front.model.clone();
    if equations.is_none() {
        plant.a = plant.a.iter().map(&mut perturb).collect();
        plant.b = plant.b.iter().map(&mut perturb).collect();
    }
    let [slo, shi] = settings.x0_scale;
    let scale = if shi > slo {
        rng.random_range(slo..shi)
    } else {
        slo
    };
    let mut scenario = base.clone();
    scenario.x0.iter_mut().for_each(|v| *v *= scale);
    let x0_max = max_abs(&scenario.x0);
    let compiled = compile(case, &front.model, &scenario)?;
    let mut record = TsCampaignRecord {
        index,
        max_perturbation: max_eps,
        x0_scale: scale,
        pass: BTreeMap::new(),
        final_ratio: BTreeMap::new(),
        leaves_domain: BTreeMap::new(),
    };
    let mut traces = Vec::with_capacity(CAMPAIGN_LAWS.len());
    for law in CAMPAIGN_LAWS {
        let result = match &equations {
            Some(eq) => one_loop(design, front, eq, &compiled, law, integrator),
            None => {
                let ts = TsPlant {
                    model: &plant,
                    premise: &front.premise,
                };
                one_loop(design, front, &ts, &compiled, law, integrator)
            }
        };
        let (ratio, leaves) = match result {
            Ok(trace) => {
                let last = cols
                    .iter()
                    .map(|c| trace.column(c).last().copied().unwrap_or(f64::NAN).abs())
                    .fold(0.0, f64::max);
                let states: Vec<Vec<f64>> = cols.iter().map(|c| trace.column(c)).collect();
                let leaves = leaves_domains(&front.section, &trace)
                    || leaves_region(&front.section, &states);
                let ratio = if x0_max > 0.0 { last / x0_max } else { last };
                traces.push((law.to_string(), trace));
                (ratio, leaves)
            }
            Err(_) => (f64::INFINITY, true),
        };
        record
            .pass
            .insert(law.into(), !leaves && ratio <= settings.settle);
        record.final_ratio.insert(law.into(), ratio);
        record.leaves_domain.insert(law.into(), leaves);
    }
    Ok((record, traces))
}

/// The figure of a replayed `[ts]` campaign run: each state over time, one curve per law
/// (the fault-free FTC run dashed).
pub fn replay_figure(r: &TsReplay, section: &TsSection) -> Figure {
    let panels = section
        .states
        .iter()
        .map(|st| {
            let c = st.column();
            panel(
                &st.name,
                &c,
                r.traces
                    .iter()
                    .enumerate()
                    .map(|(k, (law, t))| {
                        // dashed: the fault-free FTC run often lies on the faulty one
                        let style = if law == "ftc_faultfree" {
                            LineStyle::dashed(k)
                        } else {
                            LineStyle::solid(k)
                        };
                        series(t, &c, law, style)
                    })
                    .collect(),
            )
        })
        .collect::<Vec<_>>();
    Figure {
        name: "replay".into(),
        columns: panels.len().clamp(1, 3),
        width: 600 * panels.len().clamp(1, 3) as u32,
        height: 450 * panels.len().div_ceil(3).max(1) as u32,
        panels,
    }
}

/// runs.csv of a `[ts]` campaign: one row per run.
pub fn campaign_csv(c: &TsCampaignResult) -> String {
    let mut s = String::from("index,max_perturbation,x0_scale");
    for law in CAMPAIGN_LAWS {
        s += &format!(",{law}_pass,{law}_final_ratio,{law}_leaves_domain");
    }
    s.push('\n');
    for r in &c.records {
        s += &format!("{},{},{}", r.index, r.max_perturbation, r.x0_scale);
        for law in CAMPAIGN_LAWS {
            s += &format!(
                ",{},{},{}",
                r.pass[law], r.final_ratio[law], r.leaves_domain[law]
            );
        }
        s.push('\n');
    }
    s
}

/// The pass rates in one line.
pub fn pass_rate_line(c: &TsCampaignResult) -> String {
    CAMPAIGN_LAWS
        .iter()
        .map(|law| format!("{law} {:.1} %", 100.0 * c.pass_rate[*law]))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Everything `tsftc run` does for a `[ts]` case.
pub struct TsPipeline {
    /// The design.
    pub design: TsDesignOutcome,
    /// The five runs.
    pub sim: TsSimOutcome,
    /// The campaign, when the case has `[ts.campaign]`.
    pub campaign: Option<TsCampaignResult>,
}

/// summary.json of a `[ts]` run.
#[derive(Serialize)]
pub struct TsSummary {
    /// Case name.
    pub case: String,
    /// The FTC certificate verified on the T–S model.
    pub verified: bool,
    /// η of the FTC and no-FTC certificates.
    pub eta: BTreeMap<String, f64>,
    /// The controller gains K_k (rows).
    pub gains: Vec<Vec<Vec<f64>>>,
    /// The controller's decay rate α (1/s).
    pub decay: f64,
    /// The structural analysis' statements.
    pub structure: Vec<String>,
    /// The premise: name, what it is, where it is evaluated.
    pub premise: String,
    /// Per run: max |x_k|, |x_k(T)|, premise range, validity flag.
    pub simulations: BTreeMap<String, TsRun>,
    /// The campaign's pass rates per law, when it ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pass_rate: Option<BTreeMap<String, f64>>,
}

/// How far the T–S model is from `[ts.equations]` inside the validity domain, in words: the
/// premise's state swept over its domain (201 points, both signs for |x_k|; several premises
/// written by hand: a product grid of their states, ~4000 points), the other states 0, each
/// input 0 and 1, d = 0; `None` without equations. A sector-nonlinearity model is
/// exact (up to rounding), a model like Tanaka & Wang's pendulum an approximation.
pub fn equation_mismatch(front: &TsFrontEnd) -> Option<String> {
    let eq = front.equations.as_ref()?;
    if let Some(sector) = &front.section.sector_summary {
        return Some(format!(
            "the T–S model equals them on the region (sector nonlinearity, METHOD.md §11): max relative mismatch {:.1e} of the quasi-LPV form, {:.1e} of the corner models and {:.1e} of the model as designed and simulated (its rules, weights and premise map) on {} samples and the region's corners",
            sector.rewrite_error, sector.affine_error, sector.assembled_error, sector.samples
        ));
    }
    let m = &front.model;
    let ts = TsPlant {
        model: m,
        premise: &front.premise,
    };
    if let Some(lin) = &front.section.linearization_summary {
        if !lin.region.is_empty() {
            return Some(region_mismatch(eq, &ts, &lin.region, lin.points.len()));
        }
    }
    // premise 1, or every premise of a grid written by hand: a product grid over their
    // domains, both signs for |x_k| (201 points for one premise, ~4000 in all for several)
    let sec = &front.section;
    let premises: Vec<&crate::case::ts::PremiseSpec> = if sec.grid.is_empty() {
        vec![&sec.premise]
    } else {
        sec.grid.iter().map(|(spec, _)| spec).collect()
    };
    // ~4000 points in all for several premises, counting both signs of an |x_k| axis
    let signs = premises.iter().filter(|p| p.abs).count() as i32;
    let per_axis = if premises.len() == 1 {
        201
    } else {
        ((4000.0 / 2f64.powi(signs))
            .powf(1.0 / premises.len() as f64)
            .floor() as usize)
            .max(2)
    };
    let axes: Vec<Vec<f64>> = premises
        .iter()
        .map(|p| {
            let [lo, hi] = p.domain;
            (0..per_axis)
                .map(|k| lo + (hi - lo) * k as f64 / (per_axis - 1) as f64)
                .flat_map(|v| if p.abs { vec![v, -v] } else { vec![v] })
                .collect()
        })
        .collect();
    let (n, nd) = (m.n(), m.nd());
    let (mut worst, mut scale) = (0.0f64, 0.0f64);
    let d = vec![0.0; nd];
    let mut at = vec![0usize; axes.len()];
    'grid: loop {
        let mut x = vec![0.0; n];
        for ((p, axis), &i) in premises.iter().zip(&axes).zip(&at) {
            x[p.state - 1] = axis[i];
        }
        mismatch_at(eq, &ts, &x, &d, &mut worst, &mut scale);
        for (i, axis) in at.iter_mut().zip(&axes) {
            *i += 1;
            if *i < axis.len() {
                continue 'grid;
            }
            *i = 0;
        }
        break;
    }
    let what = if premises.len() == 1 {
        "the premise's state swept over its domain".to_string()
    } else {
        format!(
            "the {} premises' states on a grid of their domains",
            premises.len()
        )
    };
    Some(format!(
        "the T–S model differs from them by max |ẋ_eq − ẋ_TS| = {worst:.3e} ({:.1} % of max |ẋ_eq| = {scale:.3e}) on {what} (other states 0, each input 0 and 1)",
        100.0 * worst / scale.max(f64::MIN_POSITIVE)
    ))
}

/// At the state `x`, with each input 0 and then each unit input (d as given): the worst
/// `|ẋ_eq − ẋ_TS|` into `worst`, the largest `|ẋ_eq|` into `scale`.
fn mismatch_at(
    eq: &EquationPlant,
    ts: &TsPlant<'_, StatePremise>,
    x: &[f64],
    d: &[f64],
    worst: &mut f64,
    scale: &mut f64,
) {
    use sim::run::Plant as _;
    let (n, nu) = (x.len(), ts.model.m());
    let (mut a, mut b) = (vec![0.0; n], vec![0.0; n]);
    for input in 0..=nu {
        let mut u = vec![0.0; nu];
        if input < nu {
            u[input] = 1.0;
        }
        eq.derivative(x, &u, d, &mut a);
        ts.derivative(x, &u, d, &mut b);
        for (ai, bi) in a.iter().zip(&b) {
            *worst = worst.max((ai - bi).abs());
            *scale = scale.max(ai.abs());
        }
    }
}

/// Samples of a linearisation's region (METHOD.md §11b).
pub const REGION_SAMPLES: usize = 4000;

/// The distance of a linearised T–S model from the equations on its region, in words:
/// [`REGION_SAMPLES`] uniform samples of the box plus its corners, each input 0 and 1, d = 0.
fn region_mismatch(
    eq: &EquationPlant,
    ts: &TsPlant<'_, StatePremise>,
    region: &[[f64; 2]],
    points: usize,
) -> String {
    let n = region.len();
    let nd = ts.model.nd();
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let corners = 1usize << n.min(12);
    let (mut worst, mut scale) = (0.0f64, 0.0f64);
    let d = vec![0.0; nd];
    let mut x = vec![0.0; n];
    for k in 0..REGION_SAMPLES + corners {
        for (j, (xj, [lo, hi])) in x.iter_mut().zip(region).enumerate() {
            *xj = if k < REGION_SAMPLES {
                rng.random_range(*lo..=*hi)
            } else if (k - REGION_SAMPLES) >> j & 1 == 1 {
                *hi
            } else {
                *lo
            };
        }
        mismatch_at(eq, ts, &x, &d, &mut worst, &mut scale);
    }
    format!(
        "the T–S model (linearisations at {points} operating points, METHOD.md §11b) differs from them by max |ẋ_eq − ẋ_TS| = {worst:.3e} ({:.1} % of max |ẋ_eq| = {scale:.3e}) on {REGION_SAMPLES} samples of the region and its corners (each input 0 and 1)",
        100.0 * worst / scale.max(f64::MIN_POSITIVE)
    )
}

/// A premise in words: `name = expr` (its expression, `|x_k|` or `x_k` by the state's name), or
/// the expression alone when the name is empty or the same.
fn premise_label(section: &TsSection, p: &crate::case::ts::PremiseSpec) -> String {
    let state = &section.states[p.state - 1].name;
    let expr = if let Some(text) = &p.expr {
        text.clone()
    } else if p.abs {
        format!("|{state}|")
    } else {
        state.clone()
    };
    if p.name.is_empty() || p.name == expr {
        expr
    } else {
        format!("{} = {expr}", p.name)
    }
}

/// Whether the premise is a combination of the fault-free measurements (the rows of `U C`,
/// METHOD.md §3b), in words: it is always scheduled on the estimate x̂ in the observer and
/// controller and on the true state in the plant.
pub fn premise_statement(front: &TsFrontEnd, design: &DesignFile) -> String {
    let p = &front.section.premise;
    let n = front.model.n();
    let u = &design.structure.fault_free_combinations;
    let uc = u * &front.model.c;
    // the states the premise depends on: each must lie in the row space of U C
    let used = front
        .section
        .premise_states("[ts]")
        .unwrap_or_else(|_| vec![p.state - 1]);
    let stacked = DMatrix::from_fn(uc.nrows() + used.len(), n, |i, j| {
        if i < uc.nrows() {
            uc[(i, j)]
        } else if used[i - uc.nrows()] == j {
            1.0
        } else {
            0.0
        }
    });
    // with per-rule output maps the reference C is no sensor's map: nothing is claimed measured
    let measured = front.rule_c.is_none()
        && uc.nrows() > 0
        && tsmodel::linalg::rank(&stacked, 1e-9) == tsmodel::linalg::rank(&uc, 1e-9);
    let named = premise_label(&front.section, p);
    let what = match &front.section.sector_summary {
        Some(sector) if sector.premises.len() > 1 => format!(
            "{} premises, each proven on the region {:?} by interval arithmetic: {}; the {} rules are the corners of their bounds (sector nonlinearity, Tanaka & Wang 2001 §2.2, METHOD.md §11; {})",
            sector.premises.len(),
            sector.region,
            (front.section.grid.iter().zip(&sector.premises))
                .map(|((spec, _), (name, [lo, hi]))| format!(
                    "{name} = {} in [{lo:.6}, {hi:.6}]",
                    spec.expr.as_deref().unwrap_or(name)
                ))
                .collect::<Vec<_>>()
                .join(", "),
            front.model.r(),
            match &sector.membership_rate_bound {
                Ok(phi) => format!("membership rates |ḣ| ≤ {phi:.4} 1/s there for |u| within u_max"),
                Err(why) => format!("no membership-rate bound: {why}"),
            }
        ),
        Some(sector) => format!(
            "{named}, proven in [{:.6}, {:.6}] on the region {:?} by interval arithmetic (sector nonlinearity, METHOD.md §11; {})",
            p.domain[0],
            p.domain[1],
            sector.region,
            match &sector.membership_rate_bound {
                Ok(phi) => format!("membership rates |ḣ| ≤ {phi:.4} 1/s there for |u| within u_max"),
                Err(why) => format!("no membership-rate bound: {why}"),
            }
        ),
        None => match &front.section.linearization_summary {
            Some(lin) => format!(
                "{named} (state {}), valid on [{}, {}]; one rule per operating point, each the equations' linearisation through it (Teixeira–Żak, METHOD.md §11b) at {:?}{}",
                p.state,
                p.domain[0],
                p.domain[1],
                lin.points,
                if lin.region.is_empty() {
                    String::new()
                } else {
                    format!(", model stated for the region {:?}", lin.region)
                }
            ),
            None if !front.section.grid.is_empty() => format!(
                "{} premises written by hand: {}; the {} rules are the grid of their sets, premise 1 varying fastest (Tanaka & Wang 2001, §2.2)",
                front.section.grid.len(),
                (front.section.grid.iter())
                    .map(|(spec, sets)| {
                        format!(
                            "{} (state {}, {} sets), valid on [{}, {}]",
                            premise_label(&front.section, spec),
                            spec.state,
                            sets.len(),
                            spec.domain[0],
                            spec.domain[1]
                        )
                    })
                    .collect::<Vec<_>>()
                    .join(", "),
                front.model.r()
            ),
            None => format!(
                "{named} (state {}), valid on [{}, {}]",
                p.state, p.domain[0], p.domain[1]
            ),
        },
    };
    let how = if design.measured_premise.is_some() {
        "measured by fault-free sensors and read from them: the observer and the controller take its states from the rows of U C and weigh their rules as the plant does, so the certificate has only the vertices whose observer rule is the plant's (METHOD.md §6a)"
    } else if measured {
        "measured by fault-free sensors (it lies in the row space of U C), yet scheduled on the estimate x̂ in the observer and the controller (METHOD.md §4; `measured = true` in the premise reads it from the sensors, §6a)"
    } else {
        "not measured fault-free: estimated (the observer and the controller schedule on x̂, the plant on the true state; METHOD.md §4)"
    };
    let outputs = match &front.rule_c {
        Some(maps) => format!(
            ". The sensors' map depends on the rule (one C_i per rule, {} maps, METHOD.md §3d): the plant reads y = Σ_i μ_i C_i x + D_f f with the true weights, the observer runs in its x̂-form with the estimated ones and is designed for every pair of them, and the certificate covers every pair of true and estimated output maps (§6b); the controller is designed on their mean (§5) and certified on all of them",
            maps.len()
        ),
        None => String::new(),
    };
    format!("{what}: {how}{outputs}")
}

/// Runs every stage of a `[ts]` case: design, the five runs and the campaign when the case has
/// one.
///
/// # Errors
/// The first stage that fails.
pub fn pipeline(case: &Case, progress: &dyn Progress) -> Result<TsPipeline, Error> {
    let t0 = std::time::Instant::now();
    let design = run_ts_design(case)?;
    let d = &design.design;
    progress.stage(
        "design",
        &format!(
            "η = {:.4}, {}",
            d.certificate.ftc.eta,
            if d.certificate.verified {
                "verified on the T–S model"
            } else {
                "NOT verified"
            }
        ),
        t0.elapsed().as_secs_f64(),
    );
    let t0 = std::time::Instant::now();
    let sim = simulate_ts(case, d, &design.front)?;
    progress.stage(
        "simulate",
        &format!("{} runs on {}", sim.runs.len(), sim.plant),
        t0.elapsed().as_secs_f64(),
    );
    let campaign = match &design.front.section.campaign {
        Some(_) => {
            let c = run_ts_campaign(case, d, &design.front, None, None, (0, 1), 0, progress)?;
            progress.stage("campaign", &pass_rate_line(&c), c.seconds);
            Some(c)
        }
        None => None,
    };
    Ok(TsPipeline {
        design,
        sim,
        campaign,
    })
}

/// What `tsftc run` writes for a `[ts]` case.
pub struct TsRunReport {
    /// Every stage's results.
    pub pipeline: TsPipeline,
    /// The figures.
    pub figures: Vec<Figure>,
    /// report.html.
    pub html: String,
    /// summary.json.
    pub summary: TsSummary,
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    tsmodel::rows::to_rows(m)
}

/// The report page of a `[ts]` run.
pub fn html(case: &Case, p: &TsPipeline, svgs: &[(String, String)]) -> String {
    let d = &p.design.design;
    let front = &p.design.front;
    let sec = &front.section;
    let model = &front.model;
    let mut h = report::html::Html::new(&format!("tsftc — {}", case.name));
    if !case.description.is_empty() {
        h.p(&case.description);
    }
    let flagged: Vec<&String> = p
        .sim
        .runs
        .iter()
        .filter(|(n, r)| n.starts_with("ftc") && r.leaves_domain)
        .map(|(n, _)| n)
        .collect();
    let ok = d.certificate.verified && flagged.is_empty();
    // a sector or linearisation case is valid on its region's box (which bounds every premise)
    let domain = if front.section.sector_summary.is_some() {
        "the region (every state in its box, so every premise in its proven bounds)"
    } else if (front.section.linearization_summary.as_ref()).is_some_and(|l| !l.region.is_empty()) {
        "the premise's validity domain and the model's region"
    } else if !front.section.grid.is_empty() {
        "every premise's validity domain"
    } else {
        "the premise's validity domain"
    };
    let headline = if d.certificate.verified {
        format!(
            "FTC loop verified on the T–S model (η = {:.4}, common P over {} vertices){}",
            d.certificate.ftc.eta,
            d.certificate.ftc.vertices,
            if flagged.is_empty() {
                format!("; every FTC run stays inside {domain}")
            } else {
                format!(
                    "; but {} leave {domain}",
                    flagged
                        .iter()
                        .map(|s| s.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            }
        )
    } else {
        "the FTC closed loop is NOT verified by the certificate".to_string()
    };
    h.verdict(ok, &headline);
    h.section("plant", "Plant ([ts])");
    if !sec.source.is_empty() {
        h.p(&format!("Source: {}", sec.source));
    }
    h.list(&[
        format!("states: {}", sec.states.iter().map(Named::column).collect::<Vec<_>>().join(", ")),
        format!("inputs: {}", sec.inputs.iter().map(Named::column).collect::<Vec<_>>().join(", ")),
        format!("sensors: {}", sec.sensor_names(model.p()).iter().map(Named::column).collect::<Vec<_>>().join(", ")),
        format!("disturbances: {}", sec.disturbance_names(model.nd()).iter().map(Named::column).collect::<Vec<_>>().join(", ")),
        format!("premise: {}", premise_statement(front, d)),
        if sec.grid.is_empty() {
            format!("rules: {}; memberships: {}", model.r(), serde_json::to_string(&sec.memberships).unwrap_or_default())
        } else {
            format!("rules: {} (the grid of {} premises' sets, premise 1 varying fastest); sets per premise: {}", model.r(), sec.grid.len(), serde_json::to_string(&sec.grid.iter().map(|(_, sets)| sets).collect::<Vec<_>>()).unwrap_or_default())
        },
        match (&front.equations, equation_mismatch(front)) {
            (Some(_), Some(m)) => format!("simulated plant: the nonlinear equations of [ts.equations]; {m}"),
            _ => "simulated plant: the T–S model itself (no [ts.equations], or [simulation] plant = \"ts\": the runs test the observer and the law, not the model's error)".to_string(),
        },
    ]);
    let mut text = String::new();
    for (i, (a, b)) in model.a.iter().zip(&model.b).enumerate() {
        text += &format!(
            "A_{} =\n{}\nB_{} =\n{}\n",
            i + 1,
            report::html::matrix_text(&rows(a)),
            i + 1,
            report::html::matrix_text(&rows(b))
        );
    }
    match &front.rule_c {
        None => text += &format!("C =\n{}\n", report::html::matrix_text(&rows(&model.c))),
        Some(maps) => {
            for (i, c) in maps.iter().enumerate() {
                text += &format!("C_{} =\n{}\n", i + 1, report::html::matrix_text(&rows(c)));
            }
            text += &format!(
                "C (their mean, the reference map of METHOD.md §3d) =\n{}\n",
                report::html::matrix_text(&rows(&model.c))
            );
        }
    }
    text += &format!(
        "B_d =\n{}\nD_f =\n{}\n",
        report::html::matrix_text(&rows(&model.bd)),
        report::html::matrix_text(&rows(&model.df))
    );
    h.pre(&text);
    h.section("design", "Design (the stages every plant shares)");
    h.list(&d.structure.statements);
    h.pre(&design::summary(d));
    h.section("simulation", &format!("Simulations on {}", p.sim.plant));
    let header: Vec<String> = ["run".to_string()]
        .into_iter()
        .chain(sec.states.iter().map(|s| format!("max |{}|", s.column())))
        .chain(sec.states.iter().map(|s| format!("|{}(T)|", s.name)))
        .chain(["premise range".to_string(), "inside the domain".to_string()])
        .collect();
    let header_refs: Vec<&str> = header.iter().map(String::as_str).collect();
    let table: Vec<Vec<String>> = RUNS
        .iter()
        .filter_map(|n| p.sim.runs.get(*n).map(|r| (n, r)))
        .map(|(n, r)| {
            let mut row = vec![n.to_string()];
            row.extend(r.max_abs_state.iter().map(|v| format!("{v:.4e}")));
            row.extend(r.final_abs_state.iter().map(|v| format!("{v:.3e}")));
            row.push(format!("[{:.4}, {:.4}]", r.min_premise, r.max_premise));
            row.push(if r.leaves_domain {
                "no".into()
            } else {
                "yes".into()
            });
            row
        })
        .collect();
    h.table(&header_refs, &table);
    for (name, svg) in svgs {
        h.figure(svg, name);
    }
    if let Some(c) = &p.campaign {
        h.section("campaign", "Campaign over perturbed matrices");
        h.p(&format!(
            "{} runs (seed {}): every {} multiplied by 1 + ε, ε ~ U(−{}, {}) per entry; x0 scaled by U({}, {}); pass: {} and max_k |x_k(T)| ≤ {} max_k |x_k(0)|.",
            c.records.len(), c.settings.seed, if front.equations.is_some() { "parameter of [ts.equations]" } else { "entry of every A_i, B_i of the simulated plant" }, c.settings.perturbation, c.settings.perturbation, c.settings.x0_scale[0], c.settings.x0_scale[1],
            if sec.grid.is_empty() {
                format!("the true premise stays in [{}, {}]", sec.premise.domain[0], sec.premise.domain[1])
            } else {
                format!("every true premise stays in its domain ({})", sec.grid.iter().map(|(spec, _)| format!("[{}, {}]", spec.domain[0], spec.domain[1])).collect::<Vec<_>>().join(", "))
            },
            c.settings.settle
        ));
        h.table(
            &["law", "pass rate"],
            &CAMPAIGN_LAWS
                .iter()
                .map(|l| vec![l.to_string(), format!("{:.1} %", 100.0 * c.pass_rate[*l])])
                .collect::<Vec<_>>(),
        );
    }
    h.finish()
}

/// summary.json.
pub fn summary(case: &Case, p: &TsPipeline) -> TsSummary {
    let d = &p.design.design;
    TsSummary {
        case: case.name.clone(),
        verified: d.certificate.verified,
        eta: [
            ("ftc".to_string(), d.certificate.ftc.eta),
            ("no_ftc".to_string(), d.certificate.no_ftc.eta),
        ]
        .into_iter()
        .collect(),
        gains: d.controller.k.iter().map(rows).collect(),
        decay: d.controller.alpha,
        structure: d.structure.statements.clone(),
        premise: premise_statement(&p.design.front, d),
        simulations: p.sim.runs.clone(),
        pass_rate: p.campaign.as_ref().map(|c| c.pass_rate.clone()),
    }
}

/// Runs every stage and builds the report's content; write it with
/// [`crate::output::write_ts_run`].
///
/// # Errors
/// The first stage that fails, or a figure that cannot be rendered.
pub fn run(case: &Case, progress: &dyn Progress) -> Result<TsRunReport, Error> {
    let p = pipeline(case, progress)?;
    let figs = figures(&p.sim, &p.design.front.section, p.design.front.model.s());
    let mut svgs = Vec::new();
    for fig in &figs {
        svgs.push((fig.name.clone(), report::render_svg(fig)?));
    }
    let page = html(case, &p, &svgs);
    let summary = summary(case, &p);
    Ok(TsRunReport {
        pipeline: p,
        figures: figs,
        html: page,
        summary,
    })
}
