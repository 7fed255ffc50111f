//! `tsftc design`: fit → observer → controller → certificate, written to design.json;
//! `tsftc verify design.json`: the certificate again, from the stored gains alone.

use crate::case::{Case, PerformanceSection};
use crate::fit::{run_fit, FitOutcome};
use crate::label::Label;
use crate::Error;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::time::Instant;
use synth::certificate::{certify, Certificate, Law, LoopData, LoopOutputs};
use synth::controller::{design_controller_robust, ControllerDesign};
use synth::descriptor::Plant;
use synth::observer::{design_observer, ObserverDesign};
use synth::performance::{
    design_performance, PerformanceProblem, PerformanceScenario, PerformanceSummary,
};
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

/// The whole design of a case, plus the fit it came from.
pub struct DesignOutcome {
    /// The fit stage.
    pub fit: FitOutcome,
    /// The design.
    pub design: DesignFile,
}

/// Runs fit → observer (METHOD.md §3) → controller (§5) → certificates (§6).
///
/// The vehicle's front end (the tyre fit, its T–S model and uncertainty vertices, and the
/// vehicle-specific performance synthesis and budget) feeds the stages every plant shares,
/// [`design_back_end`].
///
/// # Errors
/// The first stage that fails: the fit, an infeasible or unverified LMI, bad dimensions.
pub fn run_design(case: &Case) -> Result<DesignOutcome, Error> {
    let fit = run_fit(case)?;
    let timings = Timings {
        fit_s: fit.report.fit_seconds,
        ..Default::default()
    };
    let plant = Plant::from_ts(&fit.ts.fitted, &fit.ts.uncertain_vertices)?;
    let controller = |plant: &Plant| match &case.performance {
        None => Ok((
            design_controller_robust(
                &plant.a,
                &plant.b,
                &fit.ts.uncertain_vertices,
                &plant.c,
                &case.controller,
            )?,
            None,
        )),
        Some(section) => {
            let designed = best_performance_design(case, section, &fit, plant)?;
            Ok((designed.controller, Some(designed.summary)))
        }
    };
    let budget =
        |loop_data: &LoopData, observer: &ObserverDesign, ctrl: &ControllerDesign| match &case
            .performance
        {
            Some(section) if section.certified_budget => Ok(Some(certified_budget(
                case, section, &fit, loop_data, observer, ctrl,
            )?)),
            _ => Ok(None),
        };
    let mut design = design_back_end(case, plant, timings, controller, budget, None)?;
    design.operating_range = case.model.range.clone();
    Ok(DesignOutcome { fit, design })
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

/// The steady-state yaw rate per rad of steer of a linear vertex, `[0 1] (−A⁻¹ B)`.
fn steady_yaw_gain(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<f64, Error> {
    let x = a
        .clone()
        .lu()
        .solve(b)
        .ok_or_else(|| Error::Failed("performance: a vertex A is singular".into()))?;
    Ok(-x[(1, 0)])
}

/// What the validity domain's rows need of a case's operating range (METHOD.md §7a): the lowest
/// friction, the speeds that bound the range (the slip angles are affine in 1/U), and the slip
/// bound the fit domain gives at the lowest friction, `slip_max μ_min / μ_ref`.
struct RangeEnds {
    mu_min: f64,
    speeds: Vec<f64>,
    slip: f64,
}

impl RangeEnds {
    fn of(case: &Case) -> Self {
        let r = case.range_or_nominal();
        let mu_min = r.mu_peak[0];
        // one speed when the range is a point
        let mut speeds = vec![r.speed[0], r.speed[1]];
        speeds.dedup();
        Self {
            mu_min,
            speeds,
            slip: case.fit.slip_max * mu_min / case.tyre.mu_peak,
        }
    }
}

/// The performance problem of a vehicle case (METHOD.md §9): `w = [δ_d/δ̄; d/d̄]` (inputs
/// normalised by their nominal amplitudes), `z = [w_r (r − k_ref δ_d); w_β β; w_u u]`, at every
/// correlated realisation of the plant's uncertainty (speed corners, stiffness deviations).
fn performance_problem(
    case: &Case,
    section: &PerformanceSection,
    fit: &FitOutcome,
    plant: &Plant,
) -> Result<PerformanceProblem, Error> {
    let realisations: Vec<vehicle::RuleMatrices> = if fit.ts.scenarios.is_empty() {
        vec![(plant.a.clone(), plant.b.clone())]
    } else {
        fit.ts.scenarios.clone()
    };
    let (wr, wb, wu) = (section.yaw_tracking, section.sideslip, section.effort);
    let (sd, dd) = (section.steer_amplitude, section.disturbance_amplitude);
    let scenarios = realisations
        .into_iter()
        .map(|(a, b)| {
            let k_ref = steady_yaw_gain(&a[0], &b[0])?;
            let bw = b
                .iter()
                .map(|bj| {
                    let mut m = DMatrix::zeros(2, 2);
                    m.view_mut((0, 0), (2, 1)).copy_from(&(bj * sd));
                    m.view_mut((0, 1), (2, 1)).copy_from(&(&plant.bd * dd));
                    m
                })
                .collect();
            let mut dzw = DMatrix::zeros(3, 2);
            dzw[(0, 0)] = -wr * k_ref * sd;
            Ok(PerformanceScenario { a, b, bw, dzw })
        })
        .collect::<Result<Vec<_>, Error>>()?;
    let cz = DMatrix::from_row_slice(3, 2, &[0.0, wr, wb, 0.0, 0.0, 0.0]);
    let dzu = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, wu]);
    // The ellipsoid of the nominal inputs must keep |u| ≤ u_max, |β| ≤ β_max and both slip
    // angles inside the fit domain at the lowest friction (|α| ≤ slip_max μ_min/μ_ref, the
    // driver's steer taken off the front bound); the slip angles are affine in 1/U, so the two
    // ends of the speed range bound every speed between.
    let v = &case.vehicle;
    let RangeEnds { speeds, slip, .. } = RangeEnds::of(case);
    let row = |name: String, c_x: [f64; 2], c_u: f64, h: f64| synth::performance::EllipsoidRow {
        name,
        c_x: nalgebra::DVector::from_column_slice(&c_x),
        c_u: nalgebra::DVector::from_element(1, c_u),
        h,
    };
    let mut rows = vec![
        row("|u| ≤ u_max".into(), [0.0, 0.0], 1.0, section.u_max),
        row("|β| ≤ β_max".into(), [1.0, 0.0], 0.0, section.sideslip_max),
    ];
    for &u in &speeds {
        rows.push(row(
            format!("|α_f| in the fit domain at U = {u}"),
            [1.0, v.a_f / u],
            -1.0,
            slip - sd,
        ));
        rows.push(row(
            format!("|α_r| in the fit domain at U = {u}"),
            [1.0, -v.a_r / u],
            0.0,
            slip,
        ));
    }
    if slip <= sd {
        return Err(Error::Input(format!(
            "case '{}': [performance] steer_amplitude {sd} rad leaves no room in the fit domain \
             |α_f| ≤ {slip} rad",
            case.name
        )));
    }
    let x0 = case.scenario().x0;
    let invariance = section.ellipsoid.then(|| synth::performance::Invariance {
        rate: section.invariance_rates[0],
        rows,
        x0: (x0.len() == 2).then(|| nalgebra::DVector::from_column_slice(&x0)),
    });
    Ok(PerformanceProblem {
        scenarios,
        c: plant.c.clone(),
        cz,
        dzu,
        decay: case.controller.decay,
        relaxation: case.controller.relaxation,
        margin: case.controller.margin,
        gain_cap: case.controller.gain_cap,
        invariance,
    })
}

/// The certified budget of the FTC loop, the best over a few validity domains: the front slip
/// bound `ᾱ` is a fraction of the fit domain at the lowest friction, and inside it the plant's
/// memberships can only take the values of the premise `|α_f| μ_ref/μ ∈ [0, ᾱ μ_ref/μ_min]`
/// (a proven enclosure, [`tsmodel::RuleBase::weight_enclosure`]); with two rules the plant is
/// then the segment between the extreme weights at each speed corner, much tighter than the
/// whole polytope (the observer's and controller's memberships stay free: their premise is
/// estimated). A smaller ᾱ tightens the polytope and the slip row at once; the largest
/// certified scale wins.
fn certified_budget(
    case: &Case,
    section: &PerformanceSection,
    fit: &FitOutcome,
    loop_data: &LoopData,
    observer: &ObserverDesign,
    controller: &ControllerDesign,
) -> Result<CertifiedBudget, Error> {
    use rayon::prelude::*;
    let RangeEnds {
        mu_min, slip: full, ..
    } = RangeEnds::of(case);
    let rules = &fit.ts.fitted.rules;
    let realisations: Vec<vehicle::RuleMatrices> = if fit.ts.scenarios.is_empty() {
        vec![(loop_data.plant.a.clone(), loop_data.plant.b.clone())]
    } else {
        fit.ts.scenarios.clone()
    };
    let candidates: Vec<f64> = [1.0, 0.6].iter().map(|f| f * full).collect();
    let results: Vec<Result<CertifiedBudget, Error>> = candidates
        .par_iter()
        .map(|&front_slip| {
            let premise_max = front_slip * case.tyre.mu_peak / mu_min;
            let restricted = match rules.weight_enclosure(0.0, premise_max, 400) {
                Some(enc) if enc.len() == 2 => {
                    let pl = &loop_data.plant;
                    let mut vertices = Vec::new();
                    for (a, b) in &realisations {
                        for h2 in [enc[1][0], enc[1][1]] {
                            vertices.push(synth::descriptor::PlantVertex {
                                rule: 0,
                                a: &a[0] * (1.0 - h2) + &a[1] * h2,
                                b: &b[0] * (1.0 - h2) + &b[1] * h2,
                            });
                        }
                    }
                    let plant = Plant::new(
                        pl.a.clone(),
                        pl.b.clone(),
                        pl.c.clone(),
                        pl.bd.clone(),
                        pl.df.clone(),
                        Some(vertices),
                    )?;
                    LoopData {
                        plant,
                        ..loop_data.clone()
                    }
                }
                // more rules (or undefined weights): the whole polytope
                _ => loop_data.clone(),
            };
            budget_for_domain(case, section, &restricted, observer, controller, front_slip)
        })
        .collect();
    let mut best: Option<CertifiedBudget> = None;
    let mut first_error = None;
    for r in results {
        match r {
            Ok(b) => {
                if best
                    .as_ref()
                    .is_none_or(|x| b.scale_of_nominal > x.scale_of_nominal)
                {
                    best = Some(b);
                }
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    match (best, first_error) {
        (Some(b), _) => Ok(b),
        (None, Some(e)) => Err(e),
        (None, None) => Err(Error::Failed("budget: no domain tried".into())),
    }
}

/// The certified amplitude budget of the FTC loop (METHOD.md §8) for a vehicle case with
/// `[performance]`: `x_a = [e; x]`, `w = [δ_d; d]`, rows `|u| ≤ u_max` (every gain `K_k`),
/// `|β| ≤ β_max`, both slip angles inside the fit domain at the lowest friction and at both ends
/// of the speed range (`u = K_k (C x + D_f e_f)`, §4).
fn budget_for_domain(
    case: &Case,
    section: &PerformanceSection,
    loop_data: &LoopData,
    observer: &ObserverDesign,
    controller: &ControllerDesign,
    front_slip: f64,
) -> Result<CertifiedBudget, Error> {
    use synth::budget::{amplitude_budget, exogenous_vertices, AmplitudeOptions, DomainRow};
    let pl = &loop_data.plant;
    let (n, s) = (pl.n(), pl.s());
    let ne = n + s;
    let na = ne + n;
    let v = &case.vehicle;
    let RangeEnds {
        mu_min,
        speeds,
        slip,
    } = RangeEnds::of(case);
    // u = K_k (C x + D_f e_f): its row over x_a for each gain
    let u_rows: Vec<Vec<f64>> = controller
        .k
        .iter()
        .map(|k| {
            let kc = k * &pl.c;
            let kdf = k * &pl.df;
            let mut c = vec![0.0; na];
            for i in 0..s {
                c[n + i] = kdf[(0, i)];
            }
            for i in 0..n {
                c[ne + i] = kc[(0, i)];
            }
            c
        })
        .collect();
    let state = |cx: [f64; 2]| {
        let mut c = vec![0.0; na];
        c[ne] = cx[0];
        c[ne + 1] = cx[1];
        c
    };
    let mut rows = Vec::new();
    for (k, cu) in u_rows.iter().enumerate() {
        rows.push(DomainRow::new(
            &format!("|u| ≤ u_max (gain {})", k + 1),
            cu,
            &[0.0, 0.0],
            section.u_max,
            "rad",
        ));
    }
    rows.push(DomainRow::new(
        "|β| ≤ β_max",
        &state([1.0, 0.0]),
        &[0.0, 0.0],
        section.sideslip_max,
        "rad",
    ));
    for &u in &speeds {
        for (k, cu) in u_rows.iter().enumerate() {
            // α_f = β + a_f r/U − δ_d − u
            let c: Vec<f64> = state([1.0, v.a_f / u])
                .iter()
                .zip(cu)
                .map(|(a, b)| a - b)
                .collect();
            rows.push(DomainRow::new(
                &format!(
                    "|α_f| ≤ {front_slip:.4} rad at U = {u} m/s (gain {})",
                    k + 1
                ),
                &c,
                &[-1.0, 0.0],
                front_slip,
                "rad",
            ));
        }
        rows.push(DomainRow::new(
            &format!("|α_r| in the fit domain at U = {u} m/s"),
            &state([1.0, -v.a_r / u]),
            &[0.0, 0.0],
            slip,
            "rad",
        ));
    }
    // x_a(0): the observer starts at z = 0, so x̂(0) = H y(0) = H C x(0) (no fault at t = 0)
    let x0 = nalgebra::DVector::from_column_slice(&case.scenario().x0);
    let xbar0 = {
        let mut x = nalgebra::DVector::zeros(ne);
        x.rows_mut(0, n).copy_from(&x0);
        x
    };
    let e0 = &xbar0 - &observer.h * (&pl.c * &x0);
    let mut x_a0 = e0.iter().copied().collect::<Vec<_>>();
    x_a0.extend(x0.iter());
    let vertices = exogenous_vertices(loop_data, Law::Ftc, true)?;
    let nominal = [section.steer_amplitude, section.disturbance_amplitude];
    let options = AmplitudeOptions {
        alpha_points: 8,
        rel_tol: 1e-2,
        ..AmplitudeOptions::default()
    };
    let amplitude = amplitude_budget(
        &vertices,
        &rows,
        &nominal,
        &nalgebra::DVector::from_column_slice(&x_a0),
        &options,
    )?;
    let covers = format!(
        "the T–S closed loop (FTC law, observer and plant vertices over U ∈ [{}, {}] m/s, \
         μ ∈ [{mu_min}, {}], the memberships |α_f| ≤ {front_slip:.4} rad can reach) from the \
         scenario's initial state, for every driver steer |δ_d(t)| ≤ {:.4} rad and disturbance \
         |d(t)| ≤ {:.4} kN·m together, and any sensor fault on the faulty channel (the FTC loop \
         is decoupled from it): its trajectories keep |α_f| ≤ {front_slip:.4} rad, |α_r| in the \
         fit range, |u| ≤ {} rad and |β| ≤ {} rad. Not covered: the tyre-fit residual and the \
         rear axle's use of the front slip's memberships",
        speeds[0],
        speeds[speeds.len() - 1],
        case.model
            .range
            .as_ref()
            .map_or(case.tyre.mu_peak, |r| r.mu_peak[1]),
        amplitude.amplitudes.first().copied().unwrap_or(0.0),
        amplitude.amplitudes.get(1).copied().unwrap_or(0.0),
        section.u_max,
        section.sideslip_max,
    );
    Ok(CertifiedBudget {
        front_slip_rad: front_slip,
        steer_rad: amplitude.amplitudes.first().copied().unwrap_or(0.0),
        disturbance: amplitude.amplitudes.get(1).copied().unwrap_or(0.0),
        disturbance_unit: "kN·m".into(),
        scale_of_nominal: amplitude.scale,
        covers,
        amplitude,
        rows,
        x_a0,
    })
}

/// The performance design at each rate of `invariance_rates`; the smallest γ wins. When none
/// is feasible, the error of the first rate is returned.
fn best_performance_design(
    case: &Case,
    section: &PerformanceSection,
    fit: &FitOutcome,
    plant: &Plant,
) -> Result<synth::performance::PerformanceDesign, Error> {
    let base = performance_problem(case, section, fit, plant)?;
    if section.method == crate::case::PerformanceMethod::GainSearch {
        // K = −κ [1/p … 1/p]: every gyro weighted alike, negative (counter-steer the yaw rate)
        let p = plant.p();
        let direction = DMatrix::from_element(1, p, -1.0 / p as f64);
        return Ok(synth::performance::design_performance_by_gain_search(
            &base,
            &direction,
            section.gain_range,
            &section.invariance_rates,
        )?);
    }
    let mut best: Option<synth::performance::PerformanceDesign> = None;
    let mut first_error = None;
    for &rate in &section.invariance_rates {
        let mut problem = base.clone();
        if let Some(inv) = problem.invariance.as_mut() {
            inv.rate = rate;
        }
        match design_performance(&problem) {
            Ok(d) => {
                if best
                    .as_ref()
                    .is_none_or(|b| d.summary.gamma < b.summary.gamma)
                {
                    best = Some(d);
                }
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    match (best, first_error) {
        (Some(b), _) => Ok(b),
        (None, Some(e)) => Err(e.into()),
        (None, None) => Err(Error::Failed("performance: no rate tried".into())),
    }
}

/// The closed loop of METHOD.md §6 (plant, observer `T M_j`, `T Ī`, gains `K_k`) built from the
/// designed parts.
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

pub(crate) fn eig_list(ev: &[[f64; 2]]) -> String {
    ev.iter()
        .map(|z| {
            if z[1].abs() < 1e-12 {
                format!("{:.3}", z[0])
            } else {
                format!("{:.3}{:+.3}i", z[0], z[1])
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn cert_line(name: &str, c: &Certificate) -> String {
    let verdict = if c.verified {
        "verified on the T–S model"
    } else {
        "NOT verified"
    };
    format!(
        "  {name}: η = {:.4}, {} vertices, worst re-evaluated eigenvalue {:.3e}, min eig P {:.3e}, solver {} — {verdict}\n",
        c.eta, c.vertices, c.worst_eigenvalue, c.min_eig_p, c.lmi.solve_text()
    )
}

/// One line on the observer: structure, γ, λ, E, LMI statistics and the worst re-checked eigenvalue.
pub(crate) fn observer_line(o: &ObserverDesign) -> String {
    format!(
        "{}, {}: γ = {:.4}, λ = {:.4}, det E = {:.3e}, cond E = {:.1}; {} LMIs, solver {}, worst re-evaluated eigenvalue {:.2e}",
        o.structure.label(),
        o.variant.label(),
        o.gamma,
        o.lambda,
        o.det_e,
        o.cond_e,
        o.lmi.lmis,
        o.lmi.solve_text(),
        o.lmi.worst_eigenvalue.unwrap_or(f64::NAN)
    )
}

/// The readable summary.
pub fn summary(d: &DesignFile) -> String {
    let mut s = format!("design ({})\n", d.case);
    s += "structure:\n";
    for line in &d.structure.statements {
        s += &format!("  * {line}\n");
    }
    let o = &d.observer;
    s += &format!("observer: {}\n", observer_line(o));
    for (j, ev) in o.error_eigenvalues.iter().enumerate() {
        s += &format!("  eig(T M_{}) = [{}]\n", j + 1, eig_list(ev));
    }
    if let Some(p) = &o.paper {
        s += &format!(
            "  §3a identity eig(E⁻¹S_j) = eig(A_j) ∪ eig(−W): max error {:.2e}\n",
            p.eigenvalue_identity_error
        );
    }
    let c = &d.controller;
    if let Some(perf) = &d.performance {
        s += &format!(
            "performance (METHOD.md §9): γ = {:.4} over {} scenarios, grid re-check {:.2e}, sampled gain {:.4} ≤ γ\n",
            perf.gamma, perf.scenarios, perf.worst_bounded_real, perf.peak_gain_sampled
        );
    }
    s += &format!(
        "controller ({}, α = {:.3}): {} LMIs, {}\n",
        c.relaxation.label(),
        c.alpha,
        c.lmi.lmis,
        c.lmi.solve_text()
    );
    // row by row (`; ` between rows): a gain with several inputs is not a flat list
    for (k, kk) in c.k.iter().enumerate() {
        let rows: Vec<String> = kk
            .row_iter()
            .map(|row| {
                row.iter()
                    .map(|v| format!("{}", (v * 1e4).round() / 1e4))
                    .collect::<Vec<_>>()
                    .join(", ")
            })
            .collect();
        s += &format!("  K_{} = [{}]\n", k + 1, rows.join("; "));
    }
    s += if d.measured_premise.is_some() {
        "certificate (common P over every (plant vertex, its own observer rule: the premise is measured, §6a; controller rule)):\n"
    } else {
        "certificate (common P over every (plant vertex, observer rule, controller rule)):\n"
    };
    s += &cert_line("FTC   ", &d.certificate.ftc);
    s += &cert_line("no FTC", &d.certificate.no_ftc);
    if let Some(b) = &d.certified_budget {
        let a = &b.amplitude;
        s += &if a.verified {
            format!(
                "budget (METHOD.md §8b): certified for |δ_d| ≤ {:.4} rad and |d| ≤ {:.4} {} together ({:.1} % of the nominal inputs), binding: {}\n",
                b.steer_rad,
                b.disturbance,
                b.disturbance_unit,
                100.0 * b.scale_of_nominal,
                a.binding_row.as_deref().unwrap_or("none")
            )
        } else {
            format!(
                "budget (METHOD.md §8b): none certified ({})\n",
                a.reason
                    .as_deref()
                    .unwrap_or("no scale passed the re-check")
            )
        };
    }
    s += &format!(
        "timings: fit {:.2} s, observer {:.3} s, controller {:.3} s, certificates {:.3} s, budget {:.2} s\n",
        d.timings.fit_s,
        d.timings.observer_s,
        d.timings.controller_s,
        d.timings.certificate_s,
        d.timings.budget_s
    );
    s
}

/// Reads a design.json written by `tsftc design` or `tsftc run`.
///
/// # Errors
/// [`Error::Read`] or [`Error::Json`], naming the file.
pub fn read_design_file(path: &std::path::Path) -> Result<DesignFile, Error> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_design(path, &text)
}

/// Parses design.json text; `origin` names it in errors.
///
/// # Errors
/// [`Error::Json`] naming the origin, the line and the field.
pub fn parse_design(origin: &std::path::Path, text: &str) -> Result<DesignFile, Error> {
    let design: DesignFile = serde_json::from_str(text).map_err(|source| {
        // other files of tsftc's handed to `verify` by mistake: say what they are and what to
        // do instead of only naming the first missing field
        let value: Option<serde_json::Value> = serde_json::from_str(text).ok();
        let has = |k: &str| value.as_ref().and_then(|v| v.get(k)).is_some();
        let instead = if has("feasible") && !has("plant") {
            Some("the answer of `tsftc synth controller|observer` (one stage's gains, without the plant and the other stage)")
        } else if has("A") && !has("plant") {
            Some("a MODEL.json (raw matrices, for `tsftc analyze` and `tsftc synth`)")
        } else {
            None
        };
        match instead {
            Some(what) => Error::Input(format!(
                "{}: this is {what}, not a design.json: `verify` re-checks a design.json written \
                 by `tsftc design` or `tsftc run` (plant, observer and gains together); to design \
                 on your own matrices, write them into a case's [ts] section (README, \"Bring \
                 your own T–S model\") and run `tsftc design CASE.toml`",
                origin.display()
            )),
            None => Error::Json {
                path: origin.to_path_buf(),
                what: "design file",
                source,
            },
        }
    })?;
    design.check().map_err(|what| {
        Error::Input(format!(
            "{}: not a consistent design file: {what}",
            origin.display()
        ))
    })?;
    Ok(design)
}

impl DesignFile {
    /// Checks that the stored observer and gains fit the stored plant (which is itself checked
    /// when read): every matrix the certificate (§6) and the runtime (§4) multiply, with its
    /// shape and finite entries, so a hand-edited file is an input error, never a panic.
    ///
    /// # Errors
    /// The first matrix that does not fit, with its shape and the expected one.
    pub fn check(&self) -> Result<(), String> {
        check_parts(
            &self.plant,
            &self.observer,
            &self.controller.k,
            self.certificate_margin,
        )?;
        if let Some(mp) = &self.measured_premise {
            mp.check(&self.plant)?;
        }
        Ok(())
    }
}

impl MeasuredPremise {
    /// What makes the certificate's restriction to `j = rule(i)` sound (METHOD.md §6a): each
    /// row reads its state exactly (`rows[i] C = e_{states[i]}ᵀ`) and no fault reaches it
    /// (`rows[i] D_f = 0`), to 1e-9 of the rows' size. A hand-edited design file that breaks
    /// either is refused rather than certified on vertices it no longer has.
    ///
    /// # Errors
    /// The first row that fails, in words.
    pub fn check(&self, plant: &Plant) -> Result<(), String> {
        let (n, p) = (plant.c.ncols(), plant.c.nrows());
        if plant.outputs.is_some() {
            // with rule-dependent outputs (§3d) rows · y also carries C_j − C and D_j u
            return Err(
                "measured_premise: the plant has rule-dependent outputs, which a fixed reading of y does not measure".into(),
            );
        }
        if self.rows.shape() != (self.states.len(), p) || self.rows.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "measured_premise: rows are {}×{}, expected {}×{p} and finite",
                self.rows.nrows(),
                self.rows.ncols(),
                self.states.len()
            ));
        }
        for (i, &j) in self.states.iter().enumerate() {
            if j >= n {
                return Err(format!("measured_premise: state {} of {n}", j + 1));
            }
            // relative to the sizes of the row and of each column it meets, so a tiny D_f
            // column cannot pass a row that is not blind to it
            let row = self.rows.row(i);
            let rn = row.norm();
            let reads = row * &plant.c;
            let faults = row * &plant.df;
            let off = (0..n)
                .map(|c| {
                    let want = if c == j { 1.0 } else { 0.0 };
                    (reads[c] - want).abs() / (1.0f64).max(rn * plant.c.column(c).norm())
                })
                .fold(0.0, f64::max);
            let leak = (0..plant.df.ncols())
                .map(|c| faults[c].abs() / (rn * plant.df.column(c).norm()).max(f64::MIN_POSITIVE))
                .fold(0.0, f64::max);
            if off > 1e-9 || leak > 1e-9 {
                return Err(format!(
                    "measured_premise: row {} does not read state {} from fault-free sensors (relative |row·C − e| = {off:.1e}, |row·D_f| = {leak:.1e})",
                    i + 1,
                    j + 1
                ));
            }
        }
        Ok(())
    }
}

/// Shapes and finiteness of an observer and gains against the plant they were made for (see
/// [`DesignFile::check`]).
fn check_parts(
    p: &Plant,
    o: &ObserverDesign,
    k: &[DMatrix<f64>],
    margin: f64,
) -> Result<(), String> {
    let (r, n) = (p.a.len(), p.a[0].nrows());
    let (m, q, s) = (p.b[0].ncols(), p.c.nrows(), p.df.ncols());
    let ne = n + s;
    let fits = |what: String, mat: &nalgebra::DMatrix<f64>, rows: usize, cols: usize| {
        if mat.shape() != (rows, cols) {
            Err(format!(
                "{what} is {}×{}, expected {rows}×{cols}",
                mat.nrows(),
                mat.ncols()
            ))
        } else if mat.iter().any(|v| !v.is_finite()) {
            Err(format!("{what} holds a non-finite number"))
        } else {
            Ok(())
        }
    };
    let count = |what: &str, len: usize| {
        if len == r {
            Ok(())
        } else {
            Err(format!("{what}: {len} matrices for {r} rules"))
        }
    };
    count("observer.M", o.m.len())?;
    count("observer.N", o.n.len())?;
    count("observer.Bbar", o.b_bar.len())?;
    count("controller.K", k.len())?;
    fits("observer.T".into(), &o.t, ne, ne)?;
    fits("observer.H".into(), &o.h, ne, q)?;
    fits("observer.Ibar".into(), &o.i_bar, ne, n)?;
    for j in 0..r {
        fits(format!("observer.M[{j}]"), &o.m[j], ne, ne)?;
        fits(format!("observer.N[{j}]"), &o.n[j], ne, q)?;
        fits(format!("observer.Bbar[{j}]"), &o.b_bar[j], ne, m)?;
        fits(format!("controller.K[{j}]"), &k[j], m, q)?;
    }
    if !(margin.is_finite() && margin >= 0.0) {
        return Err(format!(
            "certificate margin = {margin}: must be finite and ≥ 0"
        ));
    }
    // rule-dependent outputs (§3d): the runtime's x̂-form and the certificate read the same
    // stored Ã_j, K_j, C̃_l; a design for such a plant must carry them, and the other way round
    match (&p.outputs, &o.rule_outputs) {
        (None, None) => {}
        (Some(_), None) => {
            return Err("the plant has rule-dependent outputs (plant.outputs) but observer.rule_outputs is missing: the observer could only run on one C, which is not what was certified".into())
        }
        (None, Some(_)) => {
            return Err("observer.rule_outputs is given but the plant has one C (no plant.outputs)".into())
        }
        (Some(_), Some(ro)) => {
            count("observer.rule_outputs.a_tilde", ro.a_tilde.len())?;
            count("observer.rule_outputs.c_tilde", ro.c_tilde.len())?;
            count("observer.rule_outputs.d_tilde", ro.d_tilde.len())?;
            count("observer.K", o.k.len())?;
            for j in 0..r {
                fits(format!("observer.rule_outputs.a_tilde[{j}]"), &ro.a_tilde[j], ne, ne)?;
                fits(format!("observer.rule_outputs.c_tilde[{j}]"), &ro.c_tilde[j], q, n)?;
                fits(format!("observer.rule_outputs.d_tilde[{j}]"), &ro.d_tilde[j], q, m)?;
                fits(format!("observer.K[{j}]"), &o.k[j], ne, q)?;
                // the certificate takes no feedthrough (§6b); the runtime would use this one
                if ro.d_tilde[j].iter().any(|v| *v != 0.0) {
                    return Err(format!(
                        "observer.rule_outputs.d_tilde[{j}] is not zero: the certificate of METHOD.md §6b takes rule-dependent outputs without feedthrough"
                    ));
                }
            }
        }
    }
    Ok(())
}

/// The closed-loop certificate (METHOD.md §6) of an observer and gains designed on raw
/// matrices (`pipeline::synth`), for the FTC law: the plant is the model's, checked as a model
/// file is, and the parts are checked against it.
///
/// # Errors
/// [`Error::Input`] when the model lacks `B`, `C`, `B_d` or `D_f` or the parts do not fit it;
/// synthesis errors of the certificate.
pub fn certify_matrices(
    m: &crate::model_file::ModelFile,
    origin: &str,
    observer: &ObserverDesign,
    k: &[DMatrix<f64>],
    margin: f64,
) -> Result<Certificate, Error> {
    let need = |what: &str| Error::Input(format!("{origin}: the certificate needs {what}"));
    let plant = Plant::new(
        m.a.clone(),
        m.b.clone().ok_or_else(|| need("B"))?,
        m.c.clone().ok_or_else(|| need("C"))?,
        m.bd.clone().ok_or_else(|| need("Bd"))?,
        m.df.clone().ok_or_else(|| need("Df"))?,
        None,
    )?;
    check_parts(&plant, observer, k, margin).map_err(|w| Error::Input(format!("{origin}: {w}")))?;
    Ok(certify(
        &closed_loop(&plant, observer, k, false),
        Law::Ftc,
        None,
        margin,
    )?)
}
