//! The law seam: what runs in the loop, and how. A closed set: [`Law`] (FTC, no FTC with
//! u = K y, u = 0) with its faults on or off is a [`LoopRun`], and [`run_loop`] is the one place
//! that chooses how it runs —
//!
//! - one observer (METHOD.md §3, §4) in the continuous loop (`sim::run::simulate`, the runtime
//!   `sim::runtime::ObserverController` integrated with the plant), or
//! - with `[bank]`, every law on the bank of observers (METHOD.md §10a) in the sampled loop an
//!   ECU runs (`sim::sampled`, `sim::bank::BankController`; the bank's design and calibration
//!   are [`bank`]).
//!
//! [`design_case`] designs everything the case's laws need: the plant's front end and design,
//! and the bank.

pub mod bank;

use crate::case::Case;
use crate::design::DesignFile;
use crate::plant::{Draw, Instance, Needs, Plant};
use crate::Error;
use sim::run::{simulate, CompiledScenario, Integrator, LoopSetup, Trace, TsPlant};
use sim::runtime::ObserverController;
use sim::trace::trace_columns;
use tsmodel::PremiseMap;

/// What the controller does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Law {
    /// Fault-tolerant control: the law reads the fault-compensated estimate (one observer, or
    /// the bank's isolated hypothesis).
    Ftc,
    /// No FTC: u = Σ μ̂_k K_k y, the sensors as they are.
    NoFtc,
    /// u = 0: the car (plant) by itself.
    OpenLoop,
}

/// One closed loop of a run: a law with its faults on or off.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LoopRun {
    /// The law.
    pub law: Law,
    /// The scenario's faults act (false: the fault-free twin).
    pub faults: bool,
}

impl LoopRun {
    /// FTC with faults.
    pub const FTC_FAULTS: LoopRun = LoopRun {
        law: Law::Ftc,
        faults: true,
    };
    /// FTC without faults: the reference of the deviation metrics.
    pub const FTC_FAULTFREE: LoopRun = LoopRun {
        law: Law::Ftc,
        faults: false,
    };
    /// No FTC with faults.
    pub const NOFTC_FAULTS: LoopRun = LoopRun {
        law: Law::NoFtc,
        faults: true,
    };
    /// No FTC without faults.
    pub const NOFTC_FAULTFREE: LoopRun = LoopRun {
        law: Law::NoFtc,
        faults: false,
    };
    /// u = 0 (the faults cannot reach it).
    pub const OPEN_LOOP: LoopRun = LoopRun {
        law: Law::OpenLoop,
        faults: true,
    };

    /// The five loops of the nominal simulation, in report order.
    pub const NOMINAL: [LoopRun; 5] = [
        Self::FTC_FAULTS,
        Self::FTC_FAULTFREE,
        Self::NOFTC_FAULTS,
        Self::NOFTC_FAULTFREE,
        Self::OPEN_LOOP,
    ];

    /// The four loops of a campaign run.
    pub const CAMPAIGN: [LoopRun; 4] = [
        Self::FTC_FAULTS,
        Self::FTC_FAULTFREE,
        Self::NOFTC_FAULTS,
        Self::OPEN_LOOP,
    ];

    /// The name that keys its trace, record, CSV columns and summary entries.
    pub fn name(self) -> &'static str {
        match (self.law, self.faults) {
            (Law::Ftc, true) => "ftc_faults",
            (Law::Ftc, false) => "ftc_faultfree",
            (Law::NoFtc, true) => "noftc_faults",
            (Law::NoFtc, false) => "noftc_faultfree",
            (Law::OpenLoop, _) => "open_loop",
        }
    }

    /// The loop of a name, `None` for any other (an unknown name is never the open loop).
    pub fn from_name(name: &str) -> Option<LoopRun> {
        Self::NOMINAL.into_iter().find(|r| r.name() == name)
    }

    /// In words, for reports.
    pub fn words(self) -> &'static str {
        match (self.law, self.faults) {
            (Law::Ftc, true) => "FTC with faults",
            (Law::Ftc, false) => "FTC without faults",
            (Law::NoFtc, true) => "no FTC with faults",
            (Law::NoFtc, false) => "no FTC without faults",
            (Law::OpenLoop, _) => "u = 0",
        }
    }

    /// Whether a criterion that needs `needs` judges this loop: u = 0 has no estimate and no
    /// input; the deviation from the fault-free run is asked of loops whose controller the
    /// faults reach.
    pub fn judged(self, needs: Needs) -> bool {
        match needs {
            Needs::Nothing => true,
            Needs::Controller => self.law != Law::OpenLoop,
            Needs::FaultsOnController => self.faults && self.law != Law::OpenLoop,
        }
    }
}

/// Everything a case's laws need, designed: the plant after its front end and the design
/// (with the bank of a `[bank]` case).
pub struct Designed {
    /// The plant.
    pub plant: Plant,
    /// design.json.
    pub design: DesignFile,
}

/// The plant's front end and design, then, for a `[bank]` case, the bank and its thresholds
/// ([`bank::design_bank`]).
///
/// # Errors
/// The first stage that fails.
pub fn design_case(case: &Case) -> Result<Designed, Error> {
    design_on(case, Plant::front_end(case)?)
}

/// [`design_case`] on a plant whose front end has run.
///
/// # Errors
/// The first stage that fails.
pub fn design_on(case: &Case, plant: Plant) -> Result<Designed, Error> {
    let mut design = plant.design(case)?;
    if let Some(section) = &case.bank {
        design.bank = Some(bank::design_bank(case, &plant, &design, section)?);
    }
    Ok(Designed { plant, design })
}

/// A stored design (`simulate --design`) with the case's plant: the premise must be read as
/// the case reads it (never waived), and a design made for another plant is refused unless
/// `plant_differs`; returns what differs. `origin` names the design (its file).
///
/// # Errors
/// [`Error::Input`] naming `origin` and what differs.
pub fn with_stored_design(
    case: &Case,
    design: DesignFile,
    origin: &str,
    plant_differs: bool,
) -> Result<(Designed, Option<String>), Error> {
    let plant = Plant::front_end(case)?;
    plant.check_premise_reading(&design, origin)?;
    if case.bank.is_some() != design.bank.is_some() {
        return Err(Error::Input(format!(
            "{origin}: {} a bank of observers but case '{}' {}: design the case again",
            if design.bank.is_some() {
                "has"
            } else {
                "has no"
            },
            case.name,
            if case.bank.is_some() {
                "runs one ([bank])"
            } else {
                "has no [bank]"
            }
        )));
    }
    let mismatch = plant.design_mismatch(&design)?;
    if let (Some(what), false) = (&mismatch, plant_differs) {
        return Err(Error::Input(format!(
            "{origin}: made for another plant than case '{}' (design for '{}'): {what}; pass --plant-differs (Python: plant_differs=True) if that is the point",
            case.name, design.case
        )));
    }
    Ok((Designed { plant, design }, mismatch))
}

impl Designed {
    /// The loop the FTC law runs, in words (what a certificate statement must name).
    pub fn ftc_loop(&self) -> &'static str {
        if self.design.bank.is_some() {
            "the switched loop of the bank of observers (the FTC law on the isolated hypothesis' estimate), sampled"
        } else {
            "the FTC loop of the case's observer"
        }
    }
}

/// The scenario of a draw compiled for the plant's signals.
///
/// # Errors
/// [`Error::Input`] naming `origin` when it does not fit.
pub fn compile(
    case: &Case,
    designed: &Designed,
    draw: &Draw,
    origin: &str,
) -> Result<CompiledScenario, Error> {
    let (n, s, m, nd) = designed.plant.signals(case).sizes();
    draw.scenario
        .compile(n, m, nd, s)
        .map_err(|e| Error::Input(format!("{origin}: [scenario] {e}")))
}

/// Runs one loop of a draw: with `[bank]` in the sampled loop at `[bank] sample`
/// ([`bank::run_loop`]), else the continuous loop with `integrator`.
///
/// # Errors
/// [`Error::Failed`] when the runtime cannot be built or the simulation fails (diverges).
pub fn run_loop(
    case: &Case,
    designed: &Designed,
    draw: &Draw,
    scenario: &CompiledScenario,
    run: LoopRun,
    integrator: Integrator,
) -> Result<Trace, Error> {
    if designed.design.bank.is_some() {
        return bank::run_loop(case, designed, draw, scenario, run).map(|(t, _)| t);
    }
    let law = match run.law {
        Law::Ftc => sim::runtime::Law::Ftc,
        Law::NoFtc => sim::runtime::Law::NoFtc,
        Law::OpenLoop => sim::runtime::Law::OpenLoop,
    };
    let signals = designed.plant.signals(case);
    let fail = |e: sim::SimError| Error::Failed(format!("simulation '{}': {e}", run.name()));
    let design = &designed.design;
    match (&designed.plant, &draw.instance) {
        (Plant::Vehicle(v), Instance::Vehicle { car, as_ts, .. }) => {
            let model = &v.fit.ts.fitted;
            let columns = trace_columns(&signals, model.r());
            // the observer's premise is the design's car: the design does not know the drawn one
            let premise = &v.fit.vehicle;
            let parts = (premise, model, None, design, law, scenario, run.faults);
            if *as_ts {
                let plant = TsPlant { model, premise };
                Continuous::of(&plant, parts).run(integrator, columns)
            } else {
                let plant = crate::plant::vehicle::VehicleDynamics(car);
                Continuous::of(&plant, parts).run(integrator, columns)
            }
        }
        (Plant::Ts(front), Instance::Ts { model, equations }) => {
            let columns = trace_columns(&signals, front.model.r());
            let parts = (
                &front.premise,
                &front.model,
                front.rule_c.as_deref(),
                design,
                law,
                scenario,
                run.faults,
            );
            match equations {
                Some(eq) => Continuous::of(eq, parts).run(integrator, columns),
                None => {
                    let plant = TsPlant {
                        model,
                        premise: &front.premise,
                    };
                    Continuous::of(&plant, parts).run(integrator, columns)
                }
            }
        }
        _ => {
            return Err(Error::Failed(
                "a draw of another plant than the design's".into(),
            ))
        }
    }
    .map_err(fail)
}

/// What a continuous loop needs besides the plant it integrates.
type LoopParts<'a, M> = (
    &'a M,
    &'a tsmodel::TsModel,
    Option<&'a [nalgebra::DMatrix<f64>]>,
    &'a DesignFile,
    sim::runtime::Law,
    &'a CompiledScenario,
    bool,
);

/// The continuous loop of one observer: what `sim::run::LoopSetup` needs, with the design's
/// model (its rules, C, D_f) and the plant simulated.
struct Continuous<'a, P: sim::run::Plant, M: PremiseMap> {
    plant: &'a P,
    premise: &'a M,
    model: &'a tsmodel::TsModel,
    rule_c: Option<&'a [nalgebra::DMatrix<f64>]>,
    design: &'a DesignFile,
    law: sim::runtime::Law,
    scenario: &'a CompiledScenario,
    faults: bool,
}

impl<'a, P: sim::run::Plant, M: PremiseMap> Continuous<'a, P, M> {
    fn of(plant: &'a P, parts: LoopParts<'a, M>) -> Self {
        let (premise, model, rule_c, design, law, scenario, faults) = parts;
        Self {
            plant,
            premise,
            model,
            rule_c,
            design,
            law,
            scenario,
            faults,
        }
    }

    fn run(self, integrator: Integrator, columns: Vec<String>) -> Result<Trace, sim::SimError> {
        let runtime = ObserverController::new(
            &self.design.runtime_law(),
            &self.model.rules,
            &self.model.df,
            self.law,
        )?;
        simulate(
            LoopSetup {
                plant: self.plant,
                premise: self.premise,
                rules: &self.model.rules,
                c: &self.model.c,
                rule_c: self.rule_c,
                df: &self.model.df,
                runtime,
                scenario: self.scenario,
                with_faults: self.faults,
            },
            integrator,
            columns,
        )
    }
}
