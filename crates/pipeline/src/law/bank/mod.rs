//! The bank of observers as the law of a `[bank]` case (issue 14; METHOD.md §3d, §10, §10a): the
//! ESC cluster (two yaw-rate gyros and a lateral accelerometer) with one output-injection
//! observer per fault hypothesis (`synth::bank`, with the accelerometer's rule-dependent output);
//! the FTC law `u = Σ_k μ̂_k K_k C_g x̂_h` reads the gyro outputs of the decided hypothesis h's
//! estimate (all observers run all the time, so a switch only changes which estimate is read:
//! bumpless); no FTC reads the gyros raw. The controller and its certificate are the case's own
//! (`design`): its gain reads the gyros only.
//!
//! Every law of a bank case runs in the ECU's sampled loop (`sim::sampled`, at `[bank] sample`,
//! the input held over a sample, the nonlinear car integrated by RK4 in between); the
//! accelerometer reads the car's real `a_y = (F_f + F_r)/m` divided by `U_0`, with its fault.
//!
//! Thresholds are calibrated on fault-free runs drawn like the campaign's (plant range,
//! manoeuvre), from their own seed stream: fixed, `τ_k = factor × max peak`
//! (`sim::bank::calibrate_thresholds`), or with `[bank] adaptive` `τ_k(t) = a_k + b_k e(t)` on the
//! excitation `e = LP(|median(y_1, y_2, y_3)| + w U_0 |δ| / (a_f + a_r))` — the yaw rate the
//! three sensors agree on plus the kinematic yaw rate of the total steer, both in rad/s — with
//! (a_k, b_k) the lowest line at the mean calibration excitation over every fault-free sample
//! (`sim::bank::calibrate_adaptive_threshold`), times the factor. The diagnosis of a run
//! ([`diagnose`]): detection and isolation delays, correct isolation, false alarms and false
//! isolations, missed detections.

use super::{compile, Designed, Law, LoopRun};
use crate::case::bank::BankSection;
use crate::case::campaign::FaultKind;
use crate::case::Case;
use crate::design::{DesignFile, DesignedBank};
use crate::plant::vehicle::{ClusterSensors, Vehicle, VehicleDynamics};
use crate::plant::{stream_seed, Draw, Instance, Plant};
use crate::Error;
use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sim::bank::{
    BankController, BankLaw, BankMember, LogicParams, MemberOutputs, ObserverBank,
    ResidualStatistics,
};
use sim::run::{CompiledScenario, Trace};
use sim::sampled::{simulate_sampled, SampledSetup};
pub mod report;

use synth::bank::{certify_switched, design_bank as synth_design_bank, BankOptions, SwitchedLoop};

/// Diagnosis metrics of one run (issue 14 item 4). Times in s from the fault onset.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Diagnosis {
    /// Faulty sensor (1-based), none for a fault-free run.
    pub fault_sensor: Option<usize>,
    /// Fault kind as sampled.
    pub fault_kind: String,
    /// Fault onset (s), none when fault-free.
    pub onset_s: Option<f64>,
    /// Largest |effective fault| on the sensor (sensor units; the accelerometer's in U_0
    /// rad/s); for a noise fault its standard deviation over the window.
    pub fault_size: f64,
    /// The detection alarm (no-fault residual) first raised at or after the onset.
    pub detection_delay_s: Option<f64>,
    /// The decision first equal to the faulty sensor's hypothesis at or after the onset.
    pub isolation_delay_s: Option<f64>,
    /// Fault runs: isolated correctly, and never a wrong hypothesis decided.
    pub correct_isolation: Option<bool>,
    /// The detection alarm raised before the onset (any time in a fault-free run).
    pub false_alarm: bool,
    /// A fault hypothesis decided that is not the faulty sensor's, or any before the onset
    /// (any in a fault-free run).
    pub false_isolation: bool,
    /// Fault runs: the alarm never raised from the onset to the end of the run.
    pub missed_detection: Option<bool>,
    /// Switches of the decision.
    pub switches: usize,
}

/// The nominal switched loop's modes (METHOD.md §10a): state (x, e_1, …, e_K), every error
/// block `T_k M_k,jl` on the diagonal (all observers always run), and mode h closes the loop on
/// `u = K C_g x̂_h = K C_g (x − e_x,h)` of hypothesis h. The premise mismatch and the output
/// mismatch channels are inputs of the observers (§3d), not part of these modes.
fn switched_modes(
    design: &DesignFile,
    bank: &synth::bank::BankDesign,
) -> Result<Vec<Vec<DMatrix<f64>>>, Error> {
    let plant = &design.plant;
    let n = plant.n();
    let cg = &plant.c; // the gyros (2 × n)
    let sizes: Vec<usize> = bank
        .hypotheses
        .iter()
        .map(|h| h.observer.t.nrows())
        .collect();
    let total = n + sizes.iter().sum::<usize>();
    let r = plant.r();
    let mut modes = Vec::new();
    for hk in 0..bank.hypotheses.len() {
        let mut vertices = Vec::new();
        for v in &plant.vertices {
            for kk in &design.controller.k {
                for j in 0..r {
                    for l in 0..r {
                        let mut a = DMatrix::zeros(total, total);
                        let bk = &v.b * kk;
                        a.view_mut((0, 0), (n, n)).copy_from(&(&v.a + &bk * cg));
                        let mut off = n;
                        for (k, h) in bank.hypotheses.iter().enumerate() {
                            let o = &h.observer;
                            let m = match &o.rule_outputs {
                                Some(ro) => &ro.m_pairs[j * r + l],
                                None => &o.m[j],
                            };
                            let tm = &o.t * m;
                            a.view_mut((off, off), (sizes[k], sizes[k])).copy_from(&tm);
                            if k == hk {
                                // u = K C_g x̂_h = K C_g (x − e_x,h): the estimate error of
                                // the decided observer enters the plant row
                                let mut target = a.view_mut((0, off), (n, n));
                                target -= &bk * cg;
                            }
                            off += sizes[k];
                        }
                        vertices.push(a);
                    }
                }
            }
        }
        modes.push(vertices);
    }
    Ok(modes)
}

/// Designs the bank and its dwell time, then calibrates the thresholds on fault-free runs.
///
/// # Errors
/// [`Error::Failed`] when a synthesis or a calibration run fails.
pub fn design_bank(
    case: &Case,
    plant_side: &Plant,
    design: &DesignFile,
    section: &BankSection,
) -> Result<DesignedBank, Error> {
    let vehicle = cluster_vehicle(plant_side)?;
    let fit = &vehicle.fit;
    let (plant, scale) = vehicle.cluster_plant(case)?;
    let hyps: Vec<Vec<usize>> = section
        .hypotheses
        .iter()
        .map(|h| h.iter().map(|s| s - 1).collect())
        .collect();
    let opts = BankOptions {
        observer: case.observer.clone(),
    };
    let bank = synth_design_bank(&plant, &hyps, &opts)?;
    let modes = switched_modes(design, &bank)?;
    let mut ps = Vec::new();
    let mut decays = Vec::new();
    for m in &modes {
        let l = synth::bank::mode_lyapunov(m)?;
        decays.push(l.decay);
        ps.push(l.p);
    }
    let nominal = synth::bank::dwell_time(&ps, &decays)?;
    // The certificate over the operating range (§10c): the law u = Σ ν_c K_c C_g x̂_h is the
    // state feedback F_c = K_c C_g on the estimate.
    let gains: Vec<DMatrix<f64>> = design
        .controller
        .k
        .iter()
        .map(|k| k * &design.plant.c)
        .collect();
    // a certificate that cannot be attempted (too many vertices, a failed eigen-solve) is
    // reported as not certified with its reason; the design goes on with the nominal dwell
    let (switching, switching_error) = match certify_switched(&SwitchedLoop {
        plant: &plant,
        bank: &bank,
        gains: &gains,
    }) {
        Ok(sw) => (Some(sw), None),
        Err(e) => (None, Some(e.to_string())),
    };
    let (dwell, dwell_certified) = match switching
        .as_ref()
        .and_then(|sw| sw.dwell.as_ref().filter(|_| sw.certified))
    {
        Some(d) => (d.clone(), true),
        None => (nominal.clone(), false),
    };
    let mut esc = DesignedBank {
        accelerometer_scale: scale,
        sample: section.sample,
        controller_rows: vec![0, 1],
        excitation: section.adaptive,
        bank,
        thresholds: vec![f64::INFINITY; hyps.len()],
        threshold_slopes: Vec::new(),
        // the kinematic (neutral-steer) yaw rate per rad of steer at U_0
        excitation_steer_weight: section.excitation_steer * scale
            / (fit.vehicle.params.a_f + fit.vehicle.params.a_r),
        excitation_tau: section.excitation_tau,
        reference_excitation: 0.0,
        confirm: section.confirm,
        variance_thresholds: Vec::new(),
        calibration_peaks: vec![0.0; hyps.len()],
        calibration_runs: section.calibration_runs,
        dwell,
        nominal_dwell: Some(nominal),
        switching,
        switching_error,
        dwell_certified,
        isolable_bias: Vec::new(),
        filter_tau: section.filter_tau,
        debounce: section.debounce,
        release: section.release,
        warmup: section.warmup,
    };
    // Calibration: fault-free runs of the FTC law, no decisions (infinite thresholds), the
    // residual statistics after the warm-up.
    let designed = Designed {
        plant: Plant::Vehicle(Box::new(crate::plant::vehicle::Vehicle {
            fit: fit.clone(),
        })),
        design: DesignFile {
            bank: Some(esc.clone()),
            ..design.clone()
        },
    };
    let runs: Vec<Result<ResidualStatistics, Error>> = (0..section.calibration_runs)
        .into_par_iter()
        .map(|i| {
            let ss = stream_seed(section.calibration_seed ^ 0xCA11_B4A7, i);
            let mut draw = vehicle.draw(case, ss)?;
            draw.scenario.faults = vec![sim::signal::Signal::Constant { value: 0.0 }; 3];
            draw.scenario.stuck.clear();
            let scenario = compile(case, &designed, &draw, &format!("bank calibration run {i}"))?;
            let (_, mut stats) = run_bank(
                case,
                &designed,
                &draw,
                &scenario,
                LoopRun::FTC_FAULTFREE,
                section.adaptive,
            )?;
            // per residual, the upper hull of its (e, ρ_k) samples is all the line needs
            stats.points = stats
                .points
                .iter()
                .map(|p| sim::bank::upper_hull(p))
                .collect();
            Ok(stats)
        })
        .collect();
    let runs: Vec<ResidualStatistics> = runs.into_iter().collect::<Result<_, _>>()?;
    let peaks: Vec<Vec<f64>> = runs.iter().map(|r| r.peaks.clone()).collect();
    if section.variance {
        let spreads: Vec<Vec<f64>> = runs.iter().map(|r| r.spread_peaks.clone()).collect();
        esc.variance_thresholds =
            sim::bank::calibrate_thresholds(&spreads, section.threshold_factor)
                .map_err(|e| Error::Failed(format!("bank variance thresholds: {e}")))?;
    }
    esc.calibration_peaks = peaks.iter().fold(vec![0.0; hyps.len()], |acc, p| {
        acc.iter().zip(p).map(|(a, b)| a.max(*b)).collect()
    });
    esc.thresholds = sim::bank::calibrate_thresholds(&peaks, section.threshold_factor)
        .map_err(|e| Error::Failed(format!("bank thresholds: {e}")))?;
    if section.adaptive {
        let (sum, count) = runs.iter().fold((0.0, 0usize), |(s, n), r| {
            (s + r.excitation_sum, n + r.samples)
        });
        esc.reference_excitation = sum / count.max(1) as f64;
        let mut floors = Vec::with_capacity(hyps.len());
        let mut slopes = Vec::with_capacity(hyps.len());
        for k in 0..hyps.len() {
            let points: Vec<(f64, f64)> = runs
                .iter()
                .flat_map(|r| r.points[k].iter().copied())
                .collect();
            let t = sim::bank::calibrate_adaptive_threshold(
                &points,
                esc.reference_excitation,
                section.threshold_factor,
            )
            .map_err(|e| Error::Failed(format!("bank thresholds: {e}")))?;
            floors.push(t.floor);
            slopes.push(t.slope);
        }
        esc.thresholds = floors;
        esc.threshold_slopes = slopes;
    }
    let sensors: Vec<&[usize]> = esc
        .bank
        .hypotheses
        .iter()
        .map(|h| h.sensors.as_slice())
        .collect();
    let gains: Vec<&[f64]> = esc
        .bank
        .hypotheses
        .iter()
        .map(|h| h.fault_dc_gain.as_slice())
        .collect();
    // at rest a bias on one sensor leaves the median of the three at 0 (e = 0): the floors
    esc.isolable_bias = sim::bank::steady_state_isolable_bias(&sensors, &gains, &esc.thresholds);
    Ok(esc)
}

/// The vehicle whose ESC cluster a bank reads.
fn cluster_vehicle(plant: &Plant) -> Result<&Vehicle, Error> {
    plant.as_vehicle().ok_or_else(|| {
        Error::Input(
            "[bank]: the bank of observers reads the vehicle's ESC cluster; a [ts] case has none"
                .into(),
        )
    })
}

/// The bank's runtime: its members, the logic's parameters from the stored design (an infinite
/// threshold — a bank under calibration — never raises an alarm), and a law on it.
fn controller<'a>(
    designed: &'a Designed,
    vehicle: &'a Vehicle,
    bank: &'a DesignedBank,
    law: Law,
    collect_points: bool,
) -> Result<BankController<'a, vehicle::SingleTrack>, Error> {
    let (members, outs) = runtime_members(&bank.bank)?;
    let params = LogicParams {
        thresholds: bank
            .thresholds
            .iter()
            .map(|t| if t.is_finite() { *t } else { f64::MAX })
            .collect(),
        slopes: bank.threshold_slopes.clone(),
        // the three sensors' yaw rates (gyro, gyro, a_y / U_0) and the kinematic yaw rate of
        // the steer; computed in calibration too (its samples are the calibration's data)
        excitation: bank.excitation.then(|| sim::bank::Excitation {
            sensors: vec![0, 1, 2],
            input_weights: vec![bank.excitation_steer_weight],
            tau: bank.excitation_tau,
        }),
        confirm: bank.confirm,
        variance_thresholds: bank.variance_thresholds.clone(),
        release: bank.release,
        debounce: bank.debounce,
        dwell: bank.dwell.dwell,
        filter_tau: bank.filter_tau,
        warmup: bank.warmup,
    };
    let reference = bank
        .bank
        .hypotheses
        .first()
        .and_then(|h| h.observer.rule_outputs.as_ref())
        .and_then(|o| o.c_tilde.first())
        .ok_or_else(|| Error::Failed("bank: no observer with the cluster's output maps".into()))?;
    let rules = &vehicle.fit.ts.fitted.rules;
    let runtime = ObserverBank::new(&members, reference, rules, 1, params)
        .and_then(|b| b.with_rule_outputs(&outs))
        .map_err(|e| Error::Failed(format!("bank: {e}")))?;
    let law = match law {
        Law::Ftc => BankLaw::Ftc,
        Law::NoFtc => BankLaw::NoFtc,
        Law::OpenLoop => BankLaw::OpenLoop,
    };
    let sensors = bank
        .bank
        .hypotheses
        .iter()
        .map(|h| h.sensors.clone())
        .collect();
    BankController::new(
        runtime,
        &vehicle.fit.vehicle,
        rules,
        law,
        &designed.design.controller.k,
        &designed.design.plant.c,
        &bank.controller_rows,
        sensors,
        collect_points,
    )
    .map_err(|e| Error::Failed(format!("bank: {e}")))
}

/// One loop of a bank case on a draw, in the sampled loop: the trace and the residual
/// statistics after the warm-up (with `collect_points`, every (e, ρ_k) sample).
fn run_bank(
    case: &Case,
    designed: &Designed,
    draw: &Draw,
    scenario: &CompiledScenario,
    run: LoopRun,
    collect_points: bool,
) -> Result<(Trace, ResidualStatistics), Error> {
    let vehicle = cluster_vehicle(&designed.plant)?;
    let bank = designed
        .design
        .bank
        .as_ref()
        .ok_or_else(|| Error::Failed("a bank loop of a design without a bank".into()))?;
    let Instance::Vehicle { car, .. } = &draw.instance else {
        return Err(Error::Failed(
            "a bank loop on a draw of another plant".into(),
        ));
    };
    let law = controller(designed, vehicle, bank, run.law, collect_points)?;
    let signals = designed.plant.signals(case);
    let df = DMatrix::identity(3, 3);
    let (trace, law) = simulate_sampled(SampledSetup {
        plant: &VehicleDynamics(car),
        sensors: &ClusterSensors {
            car,
            scale: bank.accelerometer_scale,
        },
        premise: &vehicle.fit.vehicle,
        rules: &vehicle.fit.ts.fitted.rules,
        df: &df,
        law,
        scenario,
        with_faults: run.faults,
        sample: bank.sample,
        signals: &signals,
    })
    .map_err(|e| Error::Failed(format!("bank loop '{}': {e}", run.name())))?;
    Ok((trace, law.statistics().clone()))
}

/// One loop of a bank case ([`super::run_loop`] with `[bank]`).
///
/// # Errors
/// [`Error::Failed`] when the bank cannot be built or the loop diverges.
pub fn run_loop(
    case: &Case,
    designed: &Designed,
    draw: &Draw,
    scenario: &CompiledScenario,
    run: LoopRun,
) -> Result<(Trace, ResidualStatistics), Error> {
    run_bank(case, designed, draw, scenario, run, false)
}

/// The runtime's view of a designed bank (`sim::bank` holds plain matrices, no design types):
/// per hypothesis its observer matrices, and its rule-dependent output maps (§3d).
///
/// # Errors
/// [`Error::Failed`] when an observer lacks its rule-dependent outputs (the cluster's all have
/// them).
pub fn runtime_members(
    bank: &synth::bank::BankDesign,
) -> Result<(Vec<BankMember<'_>>, Vec<MemberOutputs<'_>>), Error> {
    let members = bank
        .hypotheses
        .iter()
        .map(|h| BankMember {
            sensors: &h.sensors,
            t: &h.observer.t,
            m: &h.observer.m,
            b_bar: &h.observer.b_bar,
            n: &h.observer.n,
            h: &h.observer.h,
            u: &h.u,
        })
        .collect();
    let outs = bank
        .hypotheses
        .iter()
        .map(|h| {
            let ro = h.observer.rule_outputs.as_ref().ok_or_else(|| {
                Error::Failed("bank: an observer has no rule-dependent outputs".into())
            })?;
            Ok(MemberOutputs {
                a_tilde: &ro.a_tilde,
                k: &h.observer.k,
                k_df: &ro.k_df,
                c: &ro.c_tilde,
                d: &ro.d_tilde,
            })
        })
        .collect::<Result<_, Error>>()?;
    Ok((members, outs))
}

/// The diagnosis of a bank loop from its trace (the decision and the detection alarm after each
/// sample, the effective faults) and the draw's fault; `faults` false: a fault-free loop.
pub fn diagnose(
    bank: &DesignedBank,
    draw: &Draw,
    faults: bool,
    trace: &Trace,
    signals: &sim::trace::Signals,
) -> Diagnosis {
    let hypotheses = &bank.bank.hypotheses;
    let none = hypotheses.iter().position(|h| h.sensors.is_empty());
    let window = draw
        .fault_window
        .filter(|_| faults && draw.fault != FaultKind::None);
    let faulty = window.is_some();
    let kind = if faults { draw.fault } else { FaultKind::None };
    let (t, decision, detected) = (
        trace.column("t (s)"),
        trace.column("decision"),
        trace.column("detected"),
    );
    let mut d = Diagnosis {
        fault_kind: format!("{kind:?}").to_lowercase(),
        switches: decision.windows(2).filter(|w| w[0] != w[1]).count(),
        ..Default::default()
    };
    let (sensor, onset) = window.map_or((0, f64::INFINITY), |w| (w.channel, w.onset));
    let target = hypotheses.iter().position(|h| h.sensors == [sensor]);
    if let Some(w) = window {
        let fault = (signals.faults.get(sensor))
            .and_then(|c| trace.try_column(c).ok())
            .unwrap_or_default();
        d.fault_sensor = Some(sensor + 1);
        d.onset_s = Some(onset);
        // size: the peak |effective fault| in the run; for a noise fault its standard
        // deviation over the window (its peak is a random 3–4 σ)
        d.fault_size = if draw.fault == FaultKind::Noise {
            let (on, off) = (w.onset, w.onset + w.duration);
            let v: Vec<f64> = (t.iter().zip(&fault))
                .filter(|(t, _)| **t >= on && **t < off)
                .map(|(_, f)| *f)
                .collect();
            let n = v.len().max(1) as f64;
            let mean = v.iter().sum::<f64>() / n;
            (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt()
        } else {
            fault.iter().map(|f| f.abs()).fold(0.0, f64::max)
        };
    }
    // row i ≥ 1 holds the decision and the alarm after the bank's step from row i − 1
    for i in 1..t.len() {
        let (t, dec, det) = (t[i], decision[i] as usize, detected[i] != 0.0);
        let before = !faulty || t < onset;
        if det && before {
            d.false_alarm = true;
        }
        if Some(dec) != none && (before || Some(dec) != target) {
            d.false_isolation = true;
        }
        if faulty && !before {
            if det && d.detection_delay_s.is_none() {
                d.detection_delay_s = Some(t - onset);
            }
            if Some(dec) == target && d.isolation_delay_s.is_none() {
                d.isolation_delay_s = Some(t - onset);
            }
        }
    }
    if faulty {
        d.correct_isolation = Some(d.isolation_delay_s.is_some() && !d.false_isolation);
        d.missed_detection = Some(d.detection_delay_s.is_none());
    }
    d
}
