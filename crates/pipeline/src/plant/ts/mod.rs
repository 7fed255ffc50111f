//! A `[ts]` case as a plant (issue 18): the researcher's T–S model is both the design model and
//! the simulated plant (or, with `[ts.equations]`, its nonlinear equations are). This module is
//! its front end (the model, its premise map and validity domain from the case), its design on
//! the stages every plant shares ([`crate::design::design_back_end`]), its draws (a campaign
//! multiplies every entry of every `A_i`, `B_i` — or every parameter of the equations — by
//! `1 + ε` and scales x0) and its physics (the premises against their domains, the region,
//! the settling ratio).

pub mod report;

use crate::case::campaign::FaultKind;
use crate::case::simulation::PlantChoice;
use crate::case::ts::{EquationPlant, Named, StatePremise, TsCampaign, TsSection};
use crate::case::Case;
use crate::design::{design_back_end, DesignFile, MeasuredPremise, Timings};
use crate::plant::{Criterion, Draw, Instance, Needs};
use crate::Error;
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use sim::run::{Integrator, Trace};
use sim::trace::Signals;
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

impl TsFrontEnd {
    /// structure → observer (METHOD.md §3) → controller (§5, `[controller]`, no uncertainty
    /// vertices) → certificates (§6), by the stages the vehicle uses.
    ///
    /// # Errors
    /// The first stage that fails.
    pub fn design(&self, case: &Case) -> Result<DesignFile, Error> {
        let front = self;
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
        design_back_end(
            case,
            plant,
            Timings::default(),
            controller,
            |_, _, _| Ok(None),
            measured,
        )
    }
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

/// The seed of run `index`'s stream (SplitMix64 of the seed and the index).
pub fn run_seed(seed: u64, index: usize) -> u64 {
    sim::random::splitmix64(seed ^ sim::random::mix64((index as u64).wrapping_add(1)))
}

/// Names of a `[ts]` draw's sampled parameters: the largest |ε| of the perturbation and the
/// scale of x0.
pub const PARAM_NAMES: [&str; 2] = ["max_perturbation", "x0_scale"];

/// The metrics a `[ts]` campaign keeps of a loop: `final_ratio` = max_k |x_k(T)| / max_k
/// |x_k(0)|, `leaves_domain` = 1 when a true premise left its domain (or a state the region).
pub const METRICS: [&str; 2] = ["final_ratio", "leaves_domain"];

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(
        0.0f64,
        |m, x| if x.is_nan() { f64::NAN } else { m.max(x.abs()) },
    )
}

/// What a `[ts]` run did: per state its largest and final magnitude, the premise's range, and
/// whether a premise left its domain or a state the region.
#[derive(Clone, Debug, Serialize)]
pub struct TsPhysics {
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
}

impl TsPhysics {
    /// The flags in words.
    pub fn flags(&self) -> Vec<String> {
        if self.leaves_domain {
            vec!["leaves a premise's validity domain (or the model's region)".into()]
        } else {
            Vec::new()
        }
    }
}

impl TsFrontEnd {
    /// The states, inputs and disturbances with the case's names and units; fault channels
    /// without a unit (a column of D_f may mix sensors).
    pub fn signals(&self) -> Signals {
        let sec = &self.section;
        let m = &self.model;
        let states: Vec<(&str, &str)> = sec
            .states
            .iter()
            .map(|s| (s.name.as_str(), s.unit.as_str()))
            .collect();
        let inputs: Vec<&str> = (0..m.m())
            .map(|k| sec.inputs.get(k).map_or("", |i| i.unit.as_str()))
            .collect();
        let dist = sec.disturbance_names(m.nd());
        let dist: Vec<&str> = dist.iter().map(|d| d.unit.as_str()).collect();
        Signals::new(&states, &vec![""; m.s()], &inputs, &dist)
    }

    /// The case's model (or equations) and scenario.
    pub fn nominal(&self, case: &Case) -> Draw {
        Draw {
            params: Vec::new(),
            fault: FaultKind::Paper,
            fault_window: None,
            scenario: case.scenario(),
            instance: Instance::Ts {
                model: self.model.clone(),
                equations: self.equations.clone(),
            },
        }
    }

    /// The campaign settings of `[ts.campaign]` (defaults without it).
    pub fn campaign_settings(&self) -> TsCampaign {
        self.section.campaign.clone().unwrap_or_default()
    }

    /// Run `index` with `seed`: every entry of every `A_i`, `B_i` (or every parameter of the
    /// equations) times `1 + ε`, ε ~ U(−ρ, ρ), and x0 scaled by U(x0_scale), from the run's own
    /// stream (seeded by (seed, index) alone).
    ///
    /// # Errors
    /// None today; the signature is the plant seam's.
    pub fn draw(&self, case: &Case, index: usize, seed: u64) -> Result<Draw, Error> {
        let settings = self.campaign_settings();
        let mut rng = rand::rngs::StdRng::seed_from_u64(run_seed(seed, index));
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
        let equations = self.equations.as_ref().map(|eq| {
            let mut eq = eq.clone();
            if !eq.parameters.is_empty() {
                let p = DMatrix::from_column_slice(eq.parameters.len(), 1, &eq.parameters);
                eq.parameters = perturb(&p).as_slice().to_vec();
            }
            eq
        });
        let mut model = self.model.clone();
        if equations.is_none() {
            model.a = model.a.iter().map(&mut perturb).collect();
            model.b = model.b.iter().map(&mut perturb).collect();
        }
        let [slo, shi] = settings.x0_scale;
        let scale = if shi > slo {
            rng.random_range(slo..shi)
        } else {
            slo
        };
        let mut scenario = case.scenario();
        scenario.x0.iter_mut().for_each(|v| *v *= scale);
        Ok(Draw {
            params: vec![max_eps, scale],
            fault: FaultKind::Paper,
            fault_window: None,
            scenario,
            instance: Instance::Ts { model, equations },
        })
    }

    /// The campaign's integrator: Dormand–Prince (rtol 1e-6, atol 1e-8), 500 samples.
    pub fn campaign_integrator(&self, case: &Case) -> Integrator {
        let base = case.scenario();
        Integrator::Dp45 {
            rtol: 1e-6,
            atol: 1e-8,
            sample: (base.duration / 500.0).max(base.step),
        }
    }

    fn state_columns(&self) -> Vec<String> {
        self.section.states.iter().map(Named::column).collect()
    }

    /// A campaign loop's metrics ([`METRICS`]).
    pub fn campaign_metrics(&self, trace: &Trace) -> BTreeMap<String, f64> {
        let states: Vec<Vec<f64>> = self
            .state_columns()
            .iter()
            .map(|c| trace.column(c))
            .collect();
        let first = states
            .iter()
            .map(|v| v.first().copied().unwrap_or(f64::NAN))
            .collect::<Vec<_>>();
        let last = states
            .iter()
            .map(|v| v.last().copied().unwrap_or(f64::NAN).abs())
            .fold(0.0, f64::max);
        let x0_max = max_abs(&first);
        let ratio = if x0_max > 0.0 { last / x0_max } else { last };
        let leaves = leaves_domains(&self.section, trace) || leaves_region(&self.section, &states);
        BTreeMap::from([
            ("final_ratio".to_string(), ratio),
            ("leaves_domain".to_string(), if leaves { 1.0 } else { 0.0 }),
        ])
    }

    /// The criteria of `[ts.campaign]`: the state settles to `settle` of its start, and no
    /// premise leaves its domain (no state the region), for every loop.
    pub fn criteria(&self, _case: &Case) -> Vec<Criterion> {
        let settings = self.campaign_settings();
        vec![
            Criterion {
                key: "settle".into(),
                metric: "final_ratio".into(),
                limit: Some(settings.settle),
                needs: Needs::Nothing,
                unit: "-".into(),
                meaning: "max_k |x_k(T)| / max_k |x_k(0)|: the state settles to this fraction of its start".into(),
            },
            Criterion {
                key: "domain".into(),
                metric: "leaves_domain".into(),
                limit: Some(0.0),
                needs: Needs::Nothing,
                unit: "-".into(),
                meaning: "the true premises stay in their validity domains (and the states in the model's region): 1 when they leave".into(),
            },
        ]
    }

    /// The physics verdict of a trace.
    pub fn physics(&self, trace: &Trace) -> TsPhysics {
        let xi = trace.column("premise true");
        let (min_premise, max_premise) = xi
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(*v), b.max(*v))
            });
        let states: Vec<Vec<f64>> = self
            .state_columns()
            .iter()
            .map(|c| trace.column(c))
            .collect();
        TsPhysics {
            max_abs_state: states.iter().map(|v| max_abs(v)).collect(),
            final_abs_state: states
                .iter()
                .map(|v| v.last().copied().unwrap_or(f64::NAN).abs())
                .collect(),
            max_premise,
            min_premise,
            leaves_domain: leaves_domains(&self.section, trace)
                || leaves_region(&self.section, &states),
        }
    }

    /// How a stored design's plant differs from the case's model (`None`: it is the same).
    pub fn design_mismatch(&self, design: &DesignFile) -> Option<String> {
        design_mismatch(design, &self.model, self.rule_c.as_deref())
    }
}
