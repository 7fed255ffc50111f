//! The plant seam: what a case designs for, simulates and judges. A closed set, dispatched by
//! [`Plant`] (an enum, as Clarabel dispatches its cones):
//!
//! - [`vehicle`] — the single-track vehicle with magic-formula tyres (the tyre fit and its T–S
//!   model, the operating range, the performance synthesis and budget of `[performance]`, the
//!   sensors of `[model]` or, with `[bank]`, the ESC cluster);
//! - [`ts`] — a `[ts]` case: the T–S model of the case file, simulated as itself or as its
//!   `[ts.equations]`.
//!
//! Each plant gives its front end and design ([`Plant::design`]), the names and units of its
//! signals, a draw of a run ([`Plant::nominal`], [`Plant::draw`]: the plant instance and the
//! scenario, with the sampled parameters), its campaign metrics and criteria, its physics verdict
//! of a trace and whether a draw lies inside the certified budget. What runs in the loop is the
//! law's (`crate::law`); everything after (simulate, campaign, replay, report) is written once.

pub mod ts;
pub mod vehicle;

use crate::case::campaign::FaultKind;
use crate::case::Case;
use crate::design::DesignFile;
use crate::Error;
use serde::{Deserialize, Serialize};
use sim::run::{Scenario, Trace};
use sim::trace::Signals;
use std::collections::BTreeMap;

/// A case's plant after its front end.
pub enum Plant {
    /// The single-track vehicle.
    Vehicle(Box<vehicle::Vehicle>),
    /// A T–S model of one's own (`[ts]`).
    Ts(Box<ts::TsFrontEnd>),
}

/// What a loop of a run simulates: the plant instance (nominal or sampled) and its scenario.
pub struct Draw {
    /// The sampled parameters, in the order of [`Plant::param_names`] (nominal: empty).
    pub params: Vec<f64>,
    /// The fault kind drawn ([`FaultKind::Paper`]: the scenario's own faults).
    pub fault: FaultKind,
    /// Where the fault acts (its channel and window), as the diagnosis of a bank judges it;
    /// `None` for a fault-free draw.
    pub fault_window: Option<FaultWindow>,
    /// The scenario of the run.
    pub scenario: Scenario,
    /// The plant simulated.
    pub instance: Instance,
}

/// The fault of a draw: its channel (0-based column of the loop's D_f) and its window.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultWindow {
    /// The channel.
    pub channel: usize,
    /// Onset (s).
    pub onset: f64,
    /// Duration (s).
    pub duration: f64,
}

/// The plant a loop integrates.
pub enum Instance {
    /// A car (its parameters and tyres sampled or the case's); `as_ts`: the fitted T–S model
    /// is simulated instead (`[simulation] plant = "ts"`).
    Vehicle {
        /// The car.
        car: vehicle::SingleTrack,
        /// Its tyre parameters.
        tyre: vehicle::TyreParams,
        /// Simulate the T–S model instead of the car.
        as_ts: bool,
    },
    /// A T–S plant (perturbed in a campaign), or the equations of `[ts.equations]`.
    Ts {
        /// The model simulated.
        model: tsmodel::TsModel,
        /// The equations simulated instead, when the case has them.
        equations: Option<crate::case::ts::EquationPlant>,
    },
}

/// Which loops a criterion judges, by what it needs of a loop (the law side decides which
/// loops have it, `crate::law::LoopRun::judged`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Needs {
    /// Every loop (u = 0 included).
    Nothing,
    /// Loops with a controller (an estimate, an input): not u = 0.
    Controller,
    /// Loops where faults act on a controller: FTC and no FTC with faults.
    FaultsOnController,
}

/// A pass criterion of a campaign: a metric of the plant's, at most a limit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Criterion {
    /// Its key in the case's pass section (`[campaign.pass] max_beta`, `[ts.campaign] settle`).
    pub key: String,
    /// The metric it bounds (a key of the loop's metrics).
    pub metric: String,
    /// The limit; `None`: not judged.
    pub limit: Option<f64>,
    /// Which loops it judges.
    pub needs: Needs,
    /// Unit of the metric.
    pub unit: String,
    /// What it means physically.
    pub meaning: String,
}

impl Criterion {
    /// Whether `value` meets the limit (a non-finite value fails; an unjudged criterion holds).
    pub fn holds(&self, value: f64) -> bool {
        self.limit.is_none_or(|l| value.is_finite() && value <= l)
    }

    /// How far `value` is from failing: value / limit (> 1 fails); a zero limit counts 0 when
    /// met and 1 + value when not; ∞ for a non-finite value; 0 when not judged.
    pub fn severity(&self, value: f64) -> f64 {
        match self.limit {
            None => 0.0,
            _ if !value.is_finite() => f64::INFINITY,
            Some(l) if l > 0.0 => value / l,
            Some(_) if value <= 0.0 => 0.0,
            Some(_) => 1.0 + value,
        }
    }
}

/// A run's physics verdict (METHOD.md §7 for the vehicle), per plant.
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum Physics {
    /// The vehicle's.
    Vehicle(vehicle::VehiclePhysics),
    /// A `[ts]` plant's.
    Ts(ts::TsPhysics),
}

impl Physics {
    /// The flags of a run in words, empty when none is raised.
    pub fn flags(&self) -> Vec<String> {
        match self {
            Physics::Vehicle(p) => p.flags(),
            Physics::Ts(p) => p.flags(),
        }
    }

    /// The run left the model's validity domain (the certificate says nothing there).
    pub fn leaves_domain(&self) -> bool {
        match self {
            Physics::Vehicle(p) => p.leaves_domain,
            Physics::Ts(p) => p.leaves_domain,
        }
    }

    /// The run lost the plant (a spin): worse than leaving the domain.
    pub fn lost(&self) -> bool {
        match self {
            Physics::Vehicle(p) => p.spins,
            Physics::Ts(_) => false,
        }
    }
}

impl Plant {
    /// The case's plant: the vehicle's tyre fit, or the `[ts]` model checked.
    ///
    /// # Errors
    /// Bad input of the front end; a failing fit.
    pub fn front_end(case: &Case) -> Result<Plant, Error> {
        Ok(match case.ts {
            Some(_) => Plant::Ts(Box::new(ts::front_end(case)?)),
            None => Plant::Vehicle(Box::new(vehicle::front_end(case)?)),
        })
    }

    /// The design of the case on this plant: its front end's synthesis and the shared stages
    /// (`crate::design::design_back_end`).
    ///
    /// # Errors
    /// The first stage that fails.
    pub fn design(&self, case: &Case) -> Result<DesignFile, Error> {
        match self {
            Plant::Vehicle(v) => v.design(case),
            Plant::Ts(t) => t.design(case),
        }
    }

    /// The names and units of the loop's signals.
    pub fn signals(&self, case: &Case) -> Signals {
        match self {
            Plant::Vehicle(v) => v.signals(case),
            Plant::Ts(t) => t.signals(),
        }
    }

    /// The nominal draw: the case's plant and scenario.
    ///
    /// # Errors
    /// [`Error::Input`] when the scenario does not fit.
    pub fn nominal(&self, case: &Case) -> Result<Draw, Error> {
        match self {
            Plant::Vehicle(v) => v.nominal(case),
            Plant::Ts(t) => Ok(t.nominal(case)),
        }
    }

    /// Run `index` of a campaign with `seed`: its plant and scenario from `(seed, index)` only.
    ///
    /// # Errors
    /// [`Error::Input`] when the sampled plant is invalid.
    pub fn draw(&self, case: &Case, index: usize, seed: u64) -> Result<Draw, Error> {
        match self {
            Plant::Vehicle(v) => v.draw(case, crate::plant::stream_seed(seed, index)),
            Plant::Ts(t) => t.draw(case, index, seed),
        }
    }

    /// The seed of run `index`'s own random stream.
    pub fn run_seed(&self, seed: u64, index: usize) -> u64 {
        match self {
            Plant::Vehicle(_) => stream_seed(seed, index),
            Plant::Ts(_) => ts::run_seed(seed, index),
        }
    }

    /// Names of the sampled parameters of a draw (runs.csv columns); the first two span the
    /// campaign's pass map.
    pub fn param_names(&self) -> Vec<&'static str> {
        match self {
            Plant::Vehicle(_) => vehicle::PARAM_NAMES.to_vec(),
            Plant::Ts(_) => ts::PARAM_NAMES.to_vec(),
        }
    }

    /// The campaign's pass criteria.
    pub fn criteria(&self, case: &Case) -> Vec<Criterion> {
        match self {
            Plant::Vehicle(_) => vehicle::criteria(case),
            Plant::Ts(t) => t.criteria(case),
        }
    }

    /// The metrics a campaign keeps of one loop, against the fault-free FTC loop of the same
    /// run (`reference`; `None` when it failed).
    pub fn campaign_metrics(
        &self,
        case: &Case,
        trace: &Trace,
        reference: Option<&Trace>,
    ) -> BTreeMap<String, f64> {
        match self {
            Plant::Vehicle(v) => v.campaign_metrics(case, trace, reference),
            Plant::Ts(t) => t.campaign_metrics(trace),
        }
    }

    /// The metrics of a loop whose simulation failed (diverged): every one infinite.
    pub fn failed_metrics(&self) -> BTreeMap<String, f64> {
        let names: Vec<&str> = match self {
            Plant::Vehicle(_) => vehicle::METRICS.to_vec(),
            Plant::Ts(_) => ts::METRICS.to_vec(),
        };
        names
            .into_iter()
            .map(|k| (k.to_string(), f64::INFINITY))
            .collect()
    }

    /// The physics verdict of one loop's trace on a draw.
    pub fn physics(&self, case: &Case, draw: &Draw, trace: &Trace) -> Physics {
        match self {
            Plant::Vehicle(v) => Physics::Vehicle(v.physics(case, draw, trace)),
            Plant::Ts(t) => Physics::Ts(t.physics(trace)),
        }
    }

    /// Whether a draw lies inside the design's certified budget (METHOD.md §8b); `None` when
    /// the design has none.
    pub fn inside_budget(&self, case: &Case, design: &DesignFile, draw: &Draw) -> Option<bool> {
        match self {
            Plant::Vehicle(_) => vehicle::inside_budget(case, design, draw),
            Plant::Ts(_) => None,
        }
    }

    /// How a stored design's plant differs from this one (`None`: it is the same).
    ///
    /// # Errors
    /// Synthesis errors building this plant's matrices.
    pub fn design_mismatch(&self, design: &DesignFile) -> Result<Option<String>, Error> {
        match self {
            Plant::Vehicle(v) => v.design_mismatch(design),
            Plant::Ts(t) => Ok(t.design_mismatch(design)),
        }
    }

    /// The premise is read from sensors (METHOD.md §6a) as the case declares it; a design made
    /// otherwise is refused (never waived: its certificate covers another loop).
    ///
    /// # Errors
    /// [`Error::Input`] naming `origin` and what differs.
    pub fn check_premise_reading(&self, design: &DesignFile, origin: &str) -> Result<(), Error> {
        match self {
            Plant::Vehicle(_) => vehicle::refuse_measured_premise(design, origin),
            Plant::Ts(t) => ts::check_premise_reading(design, &t.section)
                .map_err(|e| Error::Input(format!("{origin}: {e}"))),
        }
    }

    /// What the simulations run on, in words.
    pub fn simulated(&self, case: &Case) -> String {
        match self {
            Plant::Vehicle(_) => crate::label::Label::label(&case.simulation.plant),
            Plant::Ts(t) => t.plant_label().to_string(),
        }
    }

    /// The vehicle, when the plant is one.
    pub fn as_vehicle(&self) -> Option<&vehicle::Vehicle> {
        match self {
            Plant::Vehicle(v) => Some(v),
            Plant::Ts(_) => None,
        }
    }

    /// The `[ts]` front end, when the plant is one.
    pub fn as_ts(&self) -> Option<&ts::TsFrontEnd> {
        match self {
            Plant::Ts(t) => Some(t),
            Plant::Vehicle(_) => None,
        }
    }
}

/// The stream seed of run i (SplitMix64 of seed and i).
pub fn stream_seed(seed: u64, i: usize) -> u64 {
    sim::random::mix64(seed ^ (i as u64).wrapping_mul(sim::random::GOLDEN))
}
