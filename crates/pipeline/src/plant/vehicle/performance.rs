//! The vehicle's own synthesis (METHOD.md §7a, §8b, §9): the performance problem over the
//! operating range (the L2 gain from the driver's steer and the disturbance to the yaw-rate
//! error, the sideslip and the effort), its best design, and the certified amplitude budget of
//! the FTC loop on the validity domain's rows.

use super::fit::FitOutcome;
use crate::case::{Case, PerformanceSection};
use crate::design::CertifiedBudget;
use crate::Error;
use nalgebra::DMatrix;
use synth::certificate::{Law, LoopData};
use synth::controller::ControllerDesign;
use synth::descriptor::Plant;
use synth::observer::ObserverDesign;
use synth::performance::{design_performance, PerformanceProblem, PerformanceScenario};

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
pub(super) fn certified_budget(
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
pub(super) fn best_performance_design(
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
