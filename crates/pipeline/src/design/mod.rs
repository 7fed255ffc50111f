//! The design stages every plant shares, after its front end (`crate::plant`): structure →
//! observer (METHOD.md §3) → controller (§5, the front end's) → both certificates (§6) → the
//! front end's budget (§8), and design.json, which stores each quantity once; `tsftc verify
//! design.json` runs the certificate again from the stored gains alone.

mod authority;
pub mod bank;
mod file;
mod summary;

pub use authority::{authority_line, loop_authority, Authority, NEGLIGIBLE_AUTHORITY};
pub use bank::DesignedBank;
pub use file::{certify_matrices, parse_design, read_design_file};
pub use summary::{eig_list, observer_line, summary};

use crate::case::Case;
use crate::Error;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::time::Instant;
use synth::certificate::{certify, Certificate, Law, LoopData, LoopOutputs};
use synth::controller::ControllerDesign;
use synth::descriptor::Plant;
use synth::observer::{design_observer, ObserverDesign};
use synth::performance::PerformanceSummary;
use synth::structure::{analyse, Structure};

/// Both certificates.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Certificates {
    /// The FTC loop u = K(y − D_f f̂).
    pub ftc: Certificate,
    /// The loop without FTC, u = K y (gain from (d, f)).
    pub no_ftc: Certificate,
    /// The FTC certificate verified (the one `verify` checks).
    pub verified: bool,
}

/// The certified budget in physical units (METHOD.md §8).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CertifiedBudget {
    /// The front slip bound ᾱ of the validity domain the budget keeps (rad).
    pub front_slip_rad: f64,
    /// Certified |δ_d| amplitude (rad).
    pub steer_rad: f64,
    /// Certified |d| amplitude (the disturbance's unit, kN·m for the vehicle).
    pub disturbance: f64,
    /// Unit of `disturbance`.
    pub disturbance_unit: String,
    /// The scale of the nominal amplitudes `[performance] steer_amplitude`,
    /// `disturbance_amplitude` that is certified.
    pub scale_of_nominal: f64,
    /// What the budget covers, in words.
    pub covers: String,
    /// The amplitude budget with its ellipsoid, rows and re-check.
    pub amplitude: synth::budget::AmplitudeBudget,
    /// The domain rows (over `x_a = [e; x]` and `w = [δ_d; d]`).
    pub rows: Vec<synth::budget::DomainRow>,
    /// The initial closed-loop state `x_a(0)` of the case's scenario.
    pub x_a0: Vec<f64>,
}

/// A proven upper bound of `max |signal|` over `[0, duration]` from the signals' parameters
/// (`sim::signal::Compiled::bound`); `None` when a signal has none (a formula).
pub fn signal_peak(signals: &[sim::signal::Signal], duration: f64) -> Option<f64> {
    signals.iter().try_fold(0.0f64, |acc, sig| {
        let b = sig.compile().ok()?.bound(duration)?;
        Some(acc.max(b))
    })
}

impl CertifiedBudget {
    /// Whether a scenario's inputs are inside the budget on the design's own plant: its initial
    /// state is the one the budget was computed from and the proven peaks of its steer and
    /// disturbance are within the certified amplitudes (a signal without a proven bound is
    /// never inside). Faults do not matter for the FTC law (it is decoupled from them).
    pub fn contains_scenario(&self, scenario: &sim::run::Scenario) -> bool {
        let x0_same = scenario.x0.len() * 2 + scenario.faults.len() == self.x_a0.len()
            && scenario
                .x0
                .iter()
                .zip(&self.x_a0[self.x_a0.len() - scenario.x0.len()..])
                .all(|(a, b)| a == b);
        x0_same
            && match (
                signal_peak(&scenario.known_input, scenario.duration),
                signal_peak(&scenario.disturbance, scenario.duration),
            ) {
                (Some(steer), Some(disturbance)) => self.contains(steer, disturbance),
                _ => false,
            }
    }

    /// Whether a run of the T–S closed loop with the case's initial state and these input
    /// peaks is inside the budget.
    pub fn contains(&self, steer_peak: f64, disturbance_peak: f64) -> bool {
        self.amplitude.contains(
            &nalgebra::DVector::from_column_slice(&self.x_a0),
            &[steer_peak, disturbance_peak],
        )
    }
}

/// Seconds per stage.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Timings {
    /// Tyre fit.
    pub fit_s: f64,
    /// Observer LMI (build + solve). It is solved beside the controller (the controller on a
    /// second thread, `side_by_side`), so the stage's wall time is the larger of the two, not
    /// their sum.
    pub observer_s: f64,
    /// Controller LMI(s), beside the observer.
    pub controller_s: f64,
    /// Both certificates, solved side by side ([`certify_both`]): the wall time of the pair.
    pub certificate_s: f64,
    /// The certified budget.
    #[serde(default)]
    pub budget_s: f64,
}

/// design.json.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DesignFile {
    /// Case name.
    pub case: String,
    /// Structural analysis of the sensor set.
    pub structure: Structure,
    /// The observer.
    pub observer: ObserverDesign,
    /// The controller.
    pub controller: ControllerDesign,
    /// The performance certificate of the controller on the estimated-premise loop (METHOD.md
    /// §9), when the case asks for performance synthesis (`[performance]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub performance: Option<PerformanceSummary>,
    /// The certificates.
    pub certificate: Certificates,
    /// The certified amplitude budget of the FTC loop (METHOD.md §8): the driver's steer and
    /// disturbance amplitudes for which every trajectory of the T–S closed loop provably stays
    /// inside the validity domain and the pass bounds; present with `[performance]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub certified_budget: Option<CertifiedBudget>,
    /// The operating range the design covers (`[model.range]`), absent: the nominal point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub operating_range: Option<vehicle::OperatingRange>,
    /// Number of LMIs per stage (vertex combinations included).
    pub lmi_counts: LmiCounts,
    /// The plant the design was made for (nominal rules and uncertainty vertices). With the
    /// observer and the controller above it is all `verify` needs: the closed loop is rebuilt
    /// from these ([`DesignFile::closed_loop`]), so every quantity is stored once and `verify`
    /// certifies exactly the gains `simulate` and the runtime run.
    pub plant: Plant,
    /// Margin used by the certificate.
    pub certificate_margin: f64,
    /// Timings.
    pub timings: Timings,
    /// The premise is measured (METHOD.md §6a): the runtime reconstructs the states it uses
    /// from the fault-free sensors, and the certificate has only the vertices whose observer
    /// rule is the plant's; absent: estimated, every vertex.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_premise: Option<MeasuredPremise>,
    /// A `[bank]` case's bank of observers with its calibrated thresholds (METHOD.md §10a):
    /// the FTC law that runs reads the isolated hypothesis' estimate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bank: Option<DesignedBank>,
}

/// How the runtime measures the premise (METHOD.md §6a): `x_{states[i]} = rows[i] · y`, exact
/// for every fault on the case's sensors because each row lies in the span of the fault-free
/// combinations `U` (`rows[i] D_f = 0`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MeasuredPremise {
    /// The states the premise uses (0-based).
    pub states: Vec<usize>,
    /// One row per state (`|states| × p`).
    #[serde(with = "tsmodel::rows")]
    pub rows: DMatrix<f64>,
}

impl MeasuredPremise {
    /// The rows that read `states` from the fault-free combinations `u` (q × p) of the sensors:
    /// for each state j, `l` with `(U C)ᵀ l = e_j`, row `lᵀ U`.
    ///
    /// # Errors
    /// The first state that is not a combination of the rows of `U C` (to 1e-9), as its index.
    pub fn new(states: &[usize], u: &DMatrix<f64>, c: &DMatrix<f64>) -> Result<Self, usize> {
        let n = c.ncols();
        if states.is_empty() {
            return Ok(Self {
                states: Vec::new(),
                rows: DMatrix::zeros(0, c.nrows()),
            });
        }
        let uc = u * c;
        let uct = uc.transpose();
        let pinv = match uc.nrows() {
            0 => None,
            _ => tsmodel::linalg::pseudo_inverse(&uct),
        };
        let Some(pinv) = pinv else {
            return Err(states.first().copied().unwrap_or(0));
        };
        let mut rows = DMatrix::zeros(states.len(), c.nrows());
        for (i, &j) in states.iter().enumerate() {
            let mut e = nalgebra::DVector::zeros(n);
            e[j] = 1.0;
            let l = &pinv * &e;
            if (&uct * &l - &e).amax() > 1e-9 {
                return Err(j);
            }
            rows.set_row(i, &(l.transpose() * u).row(0));
        }
        Ok(Self {
            states: states.to_vec(),
            rows,
        })
    }
}

/// LMI counts.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LmiCounts {
    /// Observer LMIs (pairs × vertices, plus disk regions).
    pub observer: usize,
    /// Controller LMIs.
    pub controller: usize,
    /// Certificate vertex LMIs per law.
    pub certificate: usize,
    /// Plant vertices (2 per rule with stiffness uncertainty).
    pub plant_vertices: usize,
}

/// The stages every plant shares, after its front end has produced the T–S plant (nominal
/// rules and uncertainty vertices, METHOD.md §1): structural analysis, observer (§3),
/// controller (§5, by the front end's `controller`, which sees the plant), both certificates
/// (§6) and, when the front end has one, the certified budget (§8, by `budget`).
///
/// # Errors
/// The first stage that fails: an infeasible or unverified LMI, bad dimensions.
pub fn design_back_end<C, B>(
    case: &Case,
    plant: Plant,
    mut timings: Timings,
    controller: C,
    budget: B,
    measured_premise: Option<MeasuredPremise>,
) -> Result<DesignFile, Error>
where
    C: FnOnce(&Plant) -> Result<(ControllerDesign, Option<PerformanceSummary>), Error> + Send,
    B: FnOnce(
        &LoopData,
        &ObserverDesign,
        &ControllerDesign,
    ) -> Result<Option<CertifiedBudget>, Error>,
{
    let structure = analyse(&plant);
    // a measured premise (checked when the case was read) restricts the observer's LMIs to
    // the matched pairs, as it does the certificate's (METHOD.md §6a)
    let options = synth::observer::ObserverOptions {
        premise_measured: measured_premise.is_some(),
        ..case.observer.clone()
    };
    // The observer (§3) and the controller (§5) each see only the plant, so they are solved
    // side by side; each is deterministic, so the answers are those of two calls in a row, and
    // the observer's error, when both fail, is the one reported, as before.
    let ((observer, observer_s), (controller, controller_s)) = side_by_side(
        || timed(|| design_observer(&plant, &options)),
        || timed(|| controller(&plant)),
    );
    let observer = observer?;
    let (controller, performance) = controller?;
    timings.observer_s = observer_s;
    timings.controller_s = controller_s;
    let loop_data = closed_loop(&plant, &observer, &controller.k, measured_premise.is_some());
    let margin = case.certificate.margin;
    let ((ftc, no_ftc), certificate_s) = timed(|| certify_both(&loop_data, margin));
    let (ftc, no_ftc) = (ftc?, no_ftc?);
    timings.certificate_s = certificate_s;
    let t0 = Instant::now();
    let certified_budget = budget(&loop_data, &observer, &controller)?;
    timings.budget_s = t0.elapsed().as_secs_f64();
    let lmi_counts = LmiCounts {
        observer: observer.lmi.lmis,
        controller: controller.lmi.lmis,
        certificate: ftc.vertices,
        plant_vertices: plant.vertices.len(),
    };
    let verified = ftc.verified;
    Ok(DesignFile {
        case: case.name.clone(),
        structure,
        observer,
        controller,
        performance,
        certificate: Certificates {
            ftc,
            no_ftc,
            verified,
        },
        certified_budget,
        operating_range: None,
        lmi_counts,
        plant,
        certificate_margin: margin,
        timings,
        measured_premise,
        bank: None,
    })
}

/// Both certificates of METHOD.md §6, the FTC law's and the no-FTC law's, of one loop with
/// `C_z = I`. They share only the loop's data, so they are solved side by side (the no-FTC one
/// on a second thread, [`side_by_side`]); each solve is deterministic, so the answers are
/// exactly those of two calls in a row and only the wall time changes. `tsftc design` and
/// `tsftc bench` both time this call.
pub fn certify_both(
    loop_data: &LoopData,
    margin: f64,
) -> (
    Result<Certificate, synth::SynthError>,
    Result<Certificate, synth::SynthError>,
) {
    side_by_side(
        || certify(loop_data, Law::Ftc, None, margin),
        || certify(loop_data, Law::NoFtc, None, margin),
    )
}

/// `(a(), b())`, `b` on a scoped thread of its own while `a` runs on the calling one. A scoped
/// thread rather than rayon: rayon's global pool, once started, does not survive a `fork` (a
/// Python `multiprocessing` child of a process that had designed would hang on its first
/// design, rayon-rs/rayon#708), and a scoped thread leaves nothing behind. A panic on either
/// side is raised again here, after both have finished.
fn side_by_side<RA, RB>(a: impl FnOnce() -> RA, b: impl FnOnce() -> RB + Send) -> (RA, RB)
where
    RB: Send,
{
    std::thread::scope(|scope| {
        let other = scope.spawn(b);
        let ra = a();
        match other.join() {
            Ok(rb) => (ra, rb),
            Err(panic) => std::panic::resume_unwind(panic),
        }
    })
}

/// `f()` and its wall time in seconds.
fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t0 = Instant::now();
    let out = f();
    (out, t0.elapsed().as_secs_f64())
}

fn closed_loop(
    plant: &Plant,
    observer: &ObserverDesign,
    k: &[DMatrix<f64>],
    premise_measured: bool,
) -> LoopData {
    LoopData {
        plant: plant.clone(),
        tm: observer.m.iter().map(|m| &observer.t * m).collect(),
        t_ibar: &observer.t * &observer.i_bar,
        k: k.to_vec(),
        premise_measured,
        // with rule-dependent outputs (§3d) the certificate runs on the matrices the runtime's
        // x̂-form runs (Ã_j, K_j, C̃_l, `designed_law`): M_jl = Ã_j − K_j [C̃_l D_f]
        rule_outputs: observer.rule_outputs.as_ref().map(|o| LoopOutputs {
            tm_pairs: (o.pair_matrices(&observer.k, &plant.df).iter())
                .map(|m| &observer.t * m)
                .collect(),
            tk: observer.k.iter().map(|k| &observer.t * k).collect(),
            c_rule: o.c_tilde.clone(),
        }),
    }
}

/// The matrices the runtime runs (`sim::runtime::DesignedLaw`), borrowed from an observer and a
/// controller design.
pub fn designed_law<'a>(
    observer: &'a ObserverDesign,
    controller: &'a ControllerDesign,
) -> sim::runtime::DesignedLaw<'a> {
    sim::runtime::DesignedLaw {
        t: &observer.t,
        m: &observer.m,
        b_bar: &observer.b_bar,
        n: &observer.n,
        h: &observer.h,
        k: &controller.k,
        measured_premise: None,
        // rule-dependent outputs (§3d): the observer runs in its x̂-form
        outputs: observer
            .rule_outputs
            .as_ref()
            .map(|o| sim::runtime::DesignedOutputs {
                a_tilde: &o.a_tilde,
                k: &observer.k,
                c: &o.c_tilde,
                d: &o.d_tilde,
            }),
    }
}

impl DesignFile {
    /// The matrices the runtime runs: the stored observer and the stored gains `controller.K`.
    pub fn runtime_law(&self) -> sim::runtime::DesignedLaw<'_> {
        sim::runtime::DesignedLaw {
            measured_premise: self
                .measured_premise
                .as_ref()
                .map(|m| (m.states.as_slice(), &m.rows)),
            ..designed_law(&self.observer, &self.controller)
        }
    }

    /// The closed loop the certificate checks, rebuilt from the stored plant, observer and
    /// controller gains (the same gains the simulation runs).
    pub fn closed_loop(&self) -> LoopData {
        closed_loop(
            &self.plant,
            &self.observer,
            &self.controller.k,
            self.measured_premise.is_some(),
        )
    }
}

/// Re-runs the FTC certificate (METHOD.md §6) of the stored design: the closed loop rebuilt
/// from the stored plant, observer and gains.
///
/// # Errors
/// Synthesis errors of the certificate (dimensions that do not fit, solver failure).
pub fn verify(design: &DesignFile) -> Result<Certificate, Error> {
    Ok(certify(
        &design.closed_loop(),
        Law::Ftc,
        None,
        design.certificate_margin,
    )?)
}
