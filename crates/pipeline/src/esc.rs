//! The ESC sensor cluster in the loop (issue 14; METHOD.md §3d, §10, §10a): a case with a
//! `[bank]` section closes its loop on a bank of observers over two yaw-rate gyros and a
//! lateral accelerometer. The bank (`synth::bank`, with the accelerometer's rule-dependent
//! output) isolates the faulty sensor; the FTC law `u = Σ_k μ̂_k K_k C_g x̂_h` reads the gyro
//! outputs of the decided hypothesis h's estimate (all observers run all the time, so a switch
//! only changes which estimate is read: bumpless; before isolation a fault reaches u only
//! through the no-fault observer, filtered, not as a step). The controller and its
//! certificate are the case's own (`design`): its gain reads the gyros only.
//!
//! The loop is the ECU's: sampled at `[bank] sample`, the input held over a sample, the nonlinear
//! car integrated by RK4 in between; the accelerometer reads the car's real `a_y = (F_f + F_r)/m`
//! (magic-formula tyres, exact slips) divided by `U_0`, with its fault.
//!
//! Thresholds are calibrated on fault-free runs drawn like the campaign's (plant range,
//! manoeuvre), from their own seed stream: fixed, `τ_k = factor × max peak` (`sim::bank::
//! calibrate_thresholds`), or with `[bank] adaptive` `τ_k(t) = a_k + b_k e(t)` on the
//! excitation `e = LP(|median(y_1, y_2, y_3)| + w U_0 |δ| / (a_f + a_r))` — the yaw rate the
//! three sensors agree on plus the kinematic yaw rate of the total steer, both in rad/s — with
//! (a_k, b_k) the lowest line at the mean calibration excitation over every fault-free sample
//! (`sim::bank::calibrate_adaptive_threshold`), times the factor. Diagnosis metrics per run: detection and isolation delays, correct
//! isolation, false alarms and false isolations, missed detections.

use crate::campaign::{sample_run, stream_seed, Sampled};
use crate::case::bank::BankSection;
use crate::case::campaign::FaultKind;
use crate::case::Case;
use crate::design::DesignFile;
use crate::fit::FitOutcome;
use crate::Error;
use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sim::bank::{BankMember, LogicParams, MemberOutputs, ObserverBank};
use sim::run::{CompiledScenario, Trace};
use synth::bank::{
    certify_switched, columns_of_identity, design_bank, BankDesign, BankOptions, DwellTime,
    SwitchedCertificate, SwitchedLoop,
};
use synth::descriptor::{Plant, RuleOutputs};
use vehicle::{esc_outputs, SingleTrack};

/// The designed bank of a case with `[bank]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EscDesign {
    /// The accelerometer's scale U_0 (m/s): the third sensor reads a_y / U_0.
    pub accelerometer_scale: f64,
    /// The bank (hypotheses 0-based, observers, blindness, DC gains, isolability).
    pub bank: BankDesign,
    /// Calibrated thresholds τ_k of the filtered residuals; adaptive: their floors a_k.
    pub thresholds: Vec<f64>,
    /// Adaptive thresholds (`[bank] adaptive`): slopes b_k of τ_k(t) = a_k + b_k e(t)
    /// (empty: fixed thresholds).
    #[serde(default)]
    pub threshold_slopes: Vec<f64>,
    /// Weight of |δ| in the excitation (rad/s per rad: `excitation_steer` × U_0 / (a_f + a_r)).
    #[serde(default)]
    pub excitation_steer_weight: f64,
    /// Time constant of the excitation filter (s).
    #[serde(default)]
    pub excitation_tau: f64,
    /// The mean excitation over the calibration samples (rad/s), where the line is lowest.
    #[serde(default)]
    pub reference_excitation: f64,
    /// Confirmation time (s) before the decision returns to "no fault".
    #[serde(default)]
    pub confirm: f64,
    /// Thresholds ν_k of the residuals' spreads (`[bank] variance`; empty: no variance test).
    #[serde(default)]
    pub variance_thresholds: Vec<f64>,
    /// The largest fault-free peak of each ρ_k over the calibration runs.
    pub calibration_peaks: Vec<f64>,
    /// Calibration runs used (fault-free), and how many of them failed to simulate.
    pub calibration_runs: usize,
    /// The dwell time the logic enforces: the certified one (`switching.dwell`) when every
    /// mode of the switched loop is certified over the operating range, else `nominal_dwell`.
    pub dwell: DwellTime,
    /// Hespanha–Morse dwell time of the nominal switched loop (mismatch channels left out,
    /// METHOD.md §10b).
    #[serde(default)]
    pub nominal_dwell: Option<DwellTime>,
    /// The switched loop's certificate over the plant's vertices with every mismatch channel
    /// (METHOD.md §10c).
    #[serde(default)]
    pub switching: Option<SwitchedCertificate>,
    /// Why the switched loop's certificate could not be attempted (then `switching` is None).
    #[serde(default)]
    pub switching_error: Option<String>,
    /// `dwell` is the certified dwell time (`switching.certified`).
    #[serde(default)]
    pub dwell_certified: bool,
    /// Smallest constant bias per sensor isolated in steady state (noise-free, frozen rules).
    pub isolable_bias: Vec<f64>,
    /// The logic's parameters.
    pub filter_tau: f64,
    /// Debounce (s).
    pub debounce: f64,
    /// Release factor of the hysteresis.
    pub release: f64,
    /// Warm-up (s).
    pub warmup: f64,
}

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

/// FTC metrics of a run with the bank in the loop (the criteria of `[campaign.pass]`).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct FtcMetrics {
    /// max |β| (rad).
    pub max_beta: f64,
    /// max |r| (rad/s).
    pub max_r: f64,
    /// max |r − r_faultfree| (rad/s), against the same plant and manoeuvre without the fault.
    pub max_dev_r: f64,
    /// max |u| (rad).
    pub max_u: f64,
    /// Every limit holds.
    pub pass: bool,
}

/// One campaign run of a `[bank]` case.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EscRecord {
    /// Run index.
    pub index: usize,
    /// Sampled parameters, in the order of `campaign::PARAM_NAMES`.
    pub params: Vec<f64>,
    /// The FTC law on the bank's decision.
    pub ftc: FtcMetrics,
    /// The diagnosis.
    pub diagnosis: Diagnosis,
}

/// Everything one loop needs that does not change between runs.
struct Fixed<'a> {
    design: &'a DesignFile,
    esc: &'a EscDesign,
    nominal: &'a SingleTrack,
    rules: &'a tsmodel::RuleBase,
    section: &'a BankSection,
}

/// The bank plant: the fitted T–S model with the cluster's outputs (METHOD.md §3d), and the
/// accelerometer's scale U_0.
///
/// # Errors
/// When the plant matrices are inconsistent.
pub fn bank_plant(case: &Case, fit: &FitOutcome) -> Result<(Plant, f64), Error> {
    let ts = &fit.ts;
    let esc = esc_outputs(
        &fit.vehicle,
        &fit.fit,
        &case.fit.stiffness_deviation,
        case.model.range.as_ref(),
    );
    let base = Plant::from_ts(&ts.fitted, &ts.uncertain_vertices)?;
    // D_f is a placeholder: every hypothesis brings its own (synth::bank).
    let plant = Plant::new(
        base.a.clone(),
        base.b.clone(),
        esc.c.clone(),
        base.bd.clone(),
        columns_of_identity(3, &[0]),
        Some(base.vertices.clone()),
    )?
    .with_outputs(RuleOutputs {
        c: esc.c_rules,
        d: esc.d_rules,
        vertex_c: esc.c_vertices,
        vertex_d: esc.d_vertices,
    })?;
    Ok((plant, esc.scale))
}

/// The nominal switched loop's modes (METHOD.md §10a): state (x, e_1, …, e_K), every error
/// block `T_k M_k,jl` on the diagonal (all observers always run), and mode h closes the loop on
/// `u = K C_g x̂_h = K C_g (x − e_x,h)` of hypothesis h. The premise mismatch and the output
/// mismatch channels are inputs of the observers (§3d), not part of these modes.
fn switched_modes(design: &DesignFile, bank: &BankDesign) -> Result<Vec<Vec<DMatrix<f64>>>, Error> {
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
pub fn design_esc(
    case: &Case,
    fit: &FitOutcome,
    design: &DesignFile,
    section: &BankSection,
) -> Result<EscDesign, Error> {
    let (plant, scale) = bank_plant(case, fit)?;
    let hyps: Vec<Vec<usize>> = section
        .hypotheses
        .iter()
        .map(|h| h.iter().map(|s| s - 1).collect())
        .collect();
    let opts = BankOptions {
        observer: case.observer.clone(),
    };
    let bank = design_bank(&plant, &hyps, &opts)?;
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
    let mut esc = EscDesign {
        accelerometer_scale: scale,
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
    // Calibration: fault-free runs, no decisions (infinite thresholds), the peaks after warm-up.
    let fixed = Fixed {
        design,
        esc: &esc,
        nominal: &fit.vehicle,
        rules: &fit.ts.fitted.rules,
        section,
    };
    let runs: Vec<Result<LoopOut, Error>> = (0..section.calibration_runs)
        .into_par_iter()
        .map(|i| {
            let ss = stream_seed(section.calibration_seed ^ 0xCA11_B4A7, i);
            let mut sampled = sample_run(case, &case.campaign, ss, 3);
            sampled.scenario.faults = vec![sim::signal::Signal::Constant { value: 0.0 }; 3];
            sampled.scenario.stuck.clear();
            run_loop(&fixed, &sampled, false, false)
        })
        .collect();
    let runs: Vec<LoopOut> = runs.into_iter().collect::<Result<_, _>>()?;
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
                .flat_map(|r| r.hulls[k].iter().copied())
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

/// What one loop returns.
struct LoopOut {
    trace: Option<Trace>,
    peaks: Vec<f64>,
    /// The largest spread σ_k after the warm-up.
    spread_peaks: Vec<f64>,
    r: Vec<f64>,
    beta_max: f64,
    r_max: f64,
    u_max: f64,
    /// Per residual, the upper hull of its (e, ρ_k) samples after the warm-up (fault-free
    /// runs: the calibration's data), with the sum of e and the number of samples.
    hulls: Vec<Vec<(f64, f64)>>,
    excitation_sum: f64,
    samples: usize,
    decision: Vec<usize>,
    detected: Vec<bool>,
    fault_eff: Vec<[f64; 3]>,
    switches: usize,
    dt: f64,
}

/// The runtime's view of a designed bank (`sim::bank` holds plain matrices, no design types):
/// per hypothesis its observer matrices, and its rule-dependent output maps (§3d).
///
/// # Errors
/// [`Error::Failed`] when an observer lacks its rule-dependent outputs (the cluster's all have
/// them).
pub fn runtime_members(
    bank: &BankDesign,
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

/// Trace columns of a bank run.
pub fn trace_columns(k: usize) -> Vec<String> {
    let mut c: Vec<String> = [
        "t (s)",
        "beta (rad)",
        "r (rad/s)",
        "r (rad/s) est",
        "u1 (rad)",
        "known input 1 (rad)",
        "f1 (rad/s)",
        "f2 (rad/s)",
        "f3 (U0 rad/s)",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    c.extend((0..k).map(|j| format!("rho{}", j + 1)));
    c.extend((0..k).map(|j| format!("tau{}", j + 1)));
    c.push("excitation (rad/s)".into());
    c.push("decision".into());
    c.push("detected".into());
    // the variance test's spreads σ_k and every alarm a_k (mean or variance test, hysteresis)
    c.extend((0..k).map(|j| format!("sigma{}", j + 1)));
    c.extend((0..k).map(|j| format!("alarm{}", j + 1)));
    c
}

fn sim_err(e: sim::SimError) -> Error {
    Error::Failed(format!("bank loop: {e}"))
}

/// One loop of the plant `sampled` with the bank; `with_faults` applies the sampled faults;
/// `record` keeps the trace.
fn run_loop(
    fx: &Fixed<'_>,
    sampled: &Sampled,
    with_faults: bool,
    record: bool,
) -> Result<LoopOut, Error> {
    let esc = fx.esc;
    let design = fx.design;
    let plant_vehicle =
        SingleTrack::new(&sampled.vehicle, &sampled.tyre, fx.nominal.disturbance_unit)
            .map_err(|e| Error::Input(format!("bank run: sampled plant is invalid: {e}")))?;
    let compiled: CompiledScenario = sampled
        .scenario
        .compile(2, 1, 1, 3)
        .map_err(|e| Error::Input(format!("bank run: {e}")))?;
    let (members, outs) = runtime_members(&esc.bank)?;
    let kk = members.len();
    let params = LogicParams {
        thresholds: esc
            .thresholds
            .iter()
            .map(|t| if t.is_finite() { *t } else { f64::MAX })
            .collect(),
        slopes: esc.threshold_slopes.clone(),
        // the three sensors' yaw rates (gyro, gyro, a_y / U_0) and the kinematic yaw rate of
        // the steer; computed in calibration too (its samples are the calibration's data)
        excitation: fx.section.adaptive.then(|| sim::bank::Excitation {
            sensors: vec![0, 1, 2],
            input_weights: vec![esc.excitation_steer_weight],
            tau: esc.excitation_tau,
        }),
        confirm: esc.confirm,
        variance_thresholds: esc.variance_thresholds.clone(),
        release: esc.release,
        debounce: esc.debounce,
        dwell: esc.dwell.dwell,
        filter_tau: esc.filter_tau,
        warmup: esc.warmup,
    };
    let c_ref = &esc.bank.hypotheses[0]
        .observer
        .rule_outputs
        .as_ref()
        .unwrap()
        .c_tilde[0];
    let mut bank = ObserverBank::new(&members, c_ref, fx.rules, 1, params)
        .map_err(sim_err)?
        .with_rule_outputs(&outs)
        .map_err(sim_err)?;
    let dt = fx.section.sample;
    let duration = compiled.spec.duration;
    let steps = (duration / dt).round() as usize;
    let mut x = [compiled.spec.x0[0], compiled.spec.x0[1]];
    let (mut known, mut dist, mut faults) = ([0.0; 1], [0.0; 1], [0.0; 3]);
    let mut u = 0.0f64;
    let mut held: Vec<Option<f64>> = vec![None; compiled.spec.stuck.len()];
    let scale = esc.accelerometer_scale;
    let gains = &design.controller.k;
    let common_gain = gains.windows(2).all(|w| (&w[0] - &w[1]).amax() == 0.0);
    let mut mu = vec![0.0; fx.rules.rules()];
    let columns = trace_columns(kk);
    let mut data = Vec::with_capacity(if record {
        (steps + 1) * columns.len()
    } else {
        0
    });
    let mut peaks = vec![0.0f64; kk];
    // calibration (fault-free, adaptive): every (e, ρ_k) after the warm-up
    let calibrating = fx.section.adaptive && !with_faults && !esc.thresholds[0].is_finite();
    let mut points: Vec<Vec<(f64, f64)>> =
        vec![Vec::with_capacity(if calibrating { steps } else { 0 }); kk];
    let mut out = LoopOut {
        trace: None,
        peaks: Vec::new(),
        spread_peaks: vec![0.0; kk],
        r: Vec::with_capacity(steps + 1),
        beta_max: 0.0,
        r_max: 0.0,
        u_max: 0.0,
        hulls: Vec::new(),
        excitation_sum: 0.0,
        samples: 0,
        decision: Vec::with_capacity(steps + 1),
        detected: Vec::with_capacity(steps + 1),
        fault_eff: Vec::with_capacity(steps + 1),
        switches: 0,
        dt,
    };
    let sensors_true = |x: [f64; 2], delta: f64, v: &SingleTrack| -> [f64; 3] {
        [x[1], x[1], v.lateral_acceleration(x, delta) / scale]
    };
    for step in 0..=steps {
        let t = (step as f64 * dt).min(duration);
        compiled.signals_at(t, t, &mut known, &mut dist, &mut faults);
        if !with_faults {
            faults = [0.0; 3];
        }
        let truth = sensors_true(x, known[0] + u, &plant_vehicle);
        let mut y = [
            truth[0] + faults[0],
            truth[1] + faults[1],
            truth[2] + faults[2],
        ];
        if with_faults {
            for (st, h) in compiled.spec.stuck.iter().zip(held.iter_mut()) {
                if t >= st.from - 1e-12 && t < st.to {
                    let k = st.sensor - 1;
                    let v = *h.get_or_insert(y[k]);
                    y[k] = v;
                }
            }
        }
        bank.observe(&y).map_err(sim_err)?;
        let dec = bank.decision();
        let est = bank.estimate_of(dec);
        // the law reads the decided hypothesis' estimate: y_c = C_g x̂_h (the gyro rows)
        let cg = &design.plant.c;
        let yc = [
            cg[(0, 0)] * est[0] + cg[(0, 1)] * est[1],
            cg[(1, 0)] * est[0] + cg[(1, 1)] * est[1],
        ];
        let u_new = if common_gain {
            (&gains[0] * nalgebra::DVector::from_row_slice(&yc))[0]
        } else {
            let xi = tsmodel::PremiseMap::premise(fx.nominal, &est[..2], &known);
            fx.rules
                .weights_into(xi, &mut mu)
                .map_err(|e| Error::Failed(format!("bank loop weights: {e}")))?;
            let yv = nalgebra::DVector::from_row_slice(&yc);
            mu.iter().zip(gains).map(|(w, k)| w * (k * &yv)[0]).sum()
        };
        u = u_new;
        let rhat = est[1];
        if record {
            data.push(t);
            data.extend_from_slice(&x);
            data.push(rhat);
            data.push(u);
            data.push(known[0]);
            for k in 0..3 {
                data.push(y[k] - truth[k]);
            }
            for k in 0..kk {
                data.push(bank.residual(k));
            }
            for k in 0..kk {
                data.push(bank.threshold(k));
            }
            data.push(bank.excitation());
            data.push(dec as f64);
            data.push(if bank.detected() { 1.0 } else { 0.0 });
            for k in 0..kk {
                data.push(bank.spread(k));
            }
            for k in 0..kk {
                data.push(if bank.alarm(k) { 1.0 } else { 0.0 });
            }
        }
        out.r.push(x[1]);
        out.beta_max = out.beta_max.max(x[0].abs());
        out.r_max = out.r_max.max(x[1].abs());
        out.u_max = out.u_max.max(u.abs());
        out.fault_eff
            .push([y[0] - truth[0], y[1] - truth[1], y[2] - truth[2]]);
        if step == steps {
            break;
        }
        let u_tot = [known[0] + u];
        bank.step(fx.nominal, &y, &u_tot, dt).map_err(sim_err)?;
        out.decision.push(bank.decision());
        out.detected.push(bank.detected());
        if t >= esc.warmup {
            for (k, p) in peaks.iter_mut().enumerate() {
                *p = p.max(bank.residual(k));
                out.spread_peaks[k] = out.spread_peaks[k].max(bank.spread(k));
            }
            if calibrating {
                let e = bank.excitation();
                for (k, pts) in points.iter_mut().enumerate() {
                    pts.push((e, bank.residual(k)));
                }
                out.excitation_sum += e;
                out.samples += 1;
            }
        }
        // the car over [t, t + dt], input held; signals at the stage times
        let f = |tt: f64, xs: [f64; 2]| {
            let (mut kn, mut di, mut fa) = ([0.0; 1], [0.0; 1], [0.0; 3]);
            compiled.signals_at(tt, tt, &mut kn, &mut di, &mut fa);
            plant_vehicle.derivatives(xs, kn[0] + u, di[0])
        };
        let k1 = f(t, x);
        let k2 = f(
            t + dt / 2.0,
            [x[0] + dt / 2.0 * k1[0], x[1] + dt / 2.0 * k1[1]],
        );
        let k3 = f(
            t + dt / 2.0,
            [x[0] + dt / 2.0 * k2[0], x[1] + dt / 2.0 * k2[1]],
        );
        let k4 = f(t + dt, [x[0] + dt * k3[0], x[1] + dt * k3[1]]);
        for i in 0..2 {
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        if !(x[0].is_finite() && x[1].is_finite()) || x[0].abs() > 1e6 {
            return Err(Error::Failed(format!("bank loop diverged at t = {t:.3} s")));
        }
    }
    out.peaks = peaks;
    out.hulls = points.iter().map(|p| sim::bank::upper_hull(p)).collect();
    out.switches = bank.switches();
    if record {
        out.trace = Some(Trace {
            columns,
            data,
            stats: Default::default(),
        });
    }
    Ok(out)
}

/// The diagnosis of a run from its decisions, alarms and faults.
fn diagnose(esc: &EscDesign, sampled: &Sampled, run: &LoopOut) -> Diagnosis {
    let none = esc
        .bank
        .hypotheses
        .iter()
        .position(|h| h.sensors.is_empty());
    let faulty = sampled.fault != FaultKind::None;
    let sensor = (sampled.params[10].round().max(1.0) as usize).min(3) - 1;
    let onset = sampled.params[12];
    let target = esc
        .bank
        .hypotheses
        .iter()
        .position(|h| h.sensors == [sensor]);
    let t_of = |i: usize| (i + 1) as f64 * run.dt;
    let mut d = Diagnosis {
        fault_kind: format!("{:?}", sampled.fault).to_lowercase(),
        switches: run.switches,
        ..Default::default()
    };
    if faulty {
        d.fault_sensor = Some(sensor + 1);
        d.onset_s = Some(onset);
        // size: the peak |effective fault| in the run; for a noise fault its standard
        // deviation over the window (its peak is a random 3–4 σ)
        d.fault_size = if sampled.fault == FaultKind::Noise {
            let (on, off) = (onset, onset + sampled.params[13]);
            let v: Vec<f64> = run
                .fault_eff
                .iter()
                .enumerate()
                .filter(|(i, _)| {
                    let t = *i as f64 * run.dt;
                    t >= on && t < off
                })
                .map(|(_, f)| f[sensor])
                .collect();
            let n = v.len().max(1) as f64;
            let mean = v.iter().sum::<f64>() / n;
            (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt()
        } else {
            run.fault_eff
                .iter()
                .map(|f| f[sensor].abs())
                .fold(0.0, f64::max)
        };
    }
    for (i, (&dec, &det)) in run.decision.iter().zip(&run.detected).enumerate() {
        let t = t_of(i);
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

/// Runs one campaign run of a `[bank]` case: the faulty loop, its fault-free twin (the
/// reference of `max_dev_r`), their metrics; with `record`, the traces (`ftc_faults`,
/// `ftc_faultfree`).
///
/// # Errors
/// [`Error::Failed`] when the bank cannot be built.
pub fn run_one(
    case: &Case,
    fit: &FitOutcome,
    design: &DesignFile,
    esc: &EscDesign,
    i: usize,
    seed: u64,
    record: bool,
) -> Result<(EscRecord, Vec<(String, Trace)>), Error> {
    let section = case
        .bank
        .as_ref()
        .ok_or_else(|| Error::Input(format!("case '{}' has no [bank]", case.name)))?;
    let fx = Fixed {
        design,
        esc,
        nominal: &fit.vehicle,
        rules: &fit.ts.fitted.rules,
        section,
    };
    let sampled = sample_run(case, &case.campaign, stream_seed(seed, i), 3);
    let faulty = run_loop(&fx, &sampled, true, record);
    let clean = run_loop(&fx, &sampled, false, record);
    let p = &case.campaign.pass;
    let (ftc, diagnosis) = match (&faulty, &clean) {
        (Ok(f), Ok(c)) => {
            let dev =
                f.r.iter()
                    .zip(&c.r)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
            let mut m = FtcMetrics {
                max_beta: f.beta_max,
                max_r: f.r_max,
                max_dev_r: dev,
                max_u: f.u_max,
                pass: false,
            };
            m.pass = m.max_beta <= p.max_beta
                && m.max_r <= p.max_r
                && m.max_dev_r <= p.max_dev_r
                && p.max_u.is_none_or(|l| m.max_u <= l);
            (m, diagnose(esc, &sampled, f))
        }
        _ => (
            FtcMetrics {
                max_beta: f64::INFINITY,
                max_r: f64::INFINITY,
                max_dev_r: f64::INFINITY,
                max_u: f64::INFINITY,
                pass: false,
            },
            Diagnosis {
                fault_kind: format!("{:?}", sampled.fault).to_lowercase(),
                ..Default::default()
            },
        ),
    };
    let mut traces = Vec::new();
    if record {
        for (name, r) in [("ftc_faults", faulty), ("ftc_faultfree", clean)] {
            if let Ok(LoopOut { trace: Some(t), .. }) = r {
                traces.push((name.to_string(), t));
            }
        }
    }
    Ok((
        EscRecord {
            index: i,
            params: sampled.params,
            ftc,
            diagnosis,
        },
        traces,
    ))
}

/// [`run_nominal`]'s answer: the diagnosis with the scenario's faults, without them, and the
/// two traces (`ftc_faults`, `ftc_faultfree`).
pub type NominalRuns = (Diagnosis, Diagnosis, Vec<(String, Trace)>);

/// The nominal scenario (the case's own, with the case's plant) through the bank, with and
/// without the scenario's faults: traces and diagnosis, as `simulate` and `run` report them.
///
/// # Errors
/// As [`run_one`].
pub fn run_nominal(
    case: &Case,
    fit: &FitOutcome,
    design: &DesignFile,
    esc: &EscDesign,
) -> Result<NominalRuns, Error> {
    let section = case
        .bank
        .as_ref()
        .ok_or_else(|| Error::Input(format!("case '{}' has no [bank]", case.name)))?;
    let fx = Fixed {
        design,
        esc,
        nominal: &fit.vehicle,
        rules: &fit.ts.fitted.rules,
        section,
    };
    let mut scenario = case.scenario();
    // the case's scenario has faults on gyro 1 only (its [model] sensors): gyro 1, then none
    scenario
        .faults
        .resize(3, sim::signal::Signal::Constant { value: 0.0 });
    let sampled = Sampled {
        params: {
            let mut p = vec![0.0; 14];
            p[10] = 1.0;
            p[12] = scenario_onset(&scenario);
            p
        },
        fault: FaultKind::Paper,
        vehicle: case.vehicle.clone(),
        tyre: case.tyre.clone(),
        scenario,
    };
    let f = run_loop(&fx, &sampled, true, true)?;
    let c = run_loop(&fx, &sampled, false, true)?;
    let df = diagnose(esc, &sampled, &f);
    let clean_sampled = Sampled {
        fault: FaultKind::None,
        ..sampled
    };
    let dc = diagnose(esc, &clean_sampled, &c);
    let mut traces = Vec::new();
    if let Some(t) = f.trace {
        traces.push(("ftc_faults".into(), t));
    }
    if let Some(t) = c.trace {
        traces.push(("ftc_faultfree".into(), t));
    }
    Ok((df, dc, traces))
}

/// The first time a fault signal of the scenario is non-zero (sampled at 1 ms), or its end.
fn scenario_onset(s: &sim::run::Scenario) -> f64 {
    let Ok(c) = s.compile(2, 1, 1, s.faults.len()) else {
        return s.duration;
    };
    let (mut k, mut d, mut f) = ([0.0; 1], [0.0; 1], vec![0.0; s.faults.len()]);
    let mut t = 0.0;
    while t <= s.duration {
        c.signals_at(t, t, &mut k, &mut d, &mut f);
        if f.iter().any(|v| *v != 0.0) {
            return t;
        }
        t += 1e-3;
    }
    s.duration
}

/// A campaign of a `[bank]` case.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EscCampaign {
    /// The case.
    pub case: String,
    /// Seed.
    pub seed: u64,
    /// The bank design (thresholds, dwell time).
    pub esc: EscDesign,
    /// Every run.
    pub records: Vec<EscRecord>,
}

/// Runs `runs` campaign runs (rayon, `threads` = 0: all cores).
///
/// # Errors
/// As [`design_esc`] and [`run_one`].
pub fn run_campaign(
    case: &Case,
    runs: usize,
    seed: u64,
    threads: usize,
    progress: &dyn crate::Progress,
) -> Result<EscCampaign, Error> {
    let section = case
        .bank
        .as_ref()
        .ok_or_else(|| Error::Input(format!("case '{}' has no [bank]", case.name)))?;
    let outcome = crate::design::run_design(case)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Failed(format!("thread pool: {e}")))?;
    pool.install(|| {
        let esc = design_esc(case, &outcome.fit, &outcome.design, section)?;
        progress.campaign_start(runs);
        let records: Vec<Result<EscRecord, Error>> = (0..runs)
            .into_par_iter()
            .map(|i| {
                let r = run_one(case, &outcome.fit, &outcome.design, &esc, i, seed, false)
                    .map(|(r, _)| r);
                progress.campaign_run_done();
                r
            })
            .collect();
        progress.campaign_end();
        Ok(EscCampaign {
            case: case.name.clone(),
            seed,
            esc,
            records: records.into_iter().collect::<Result<_, _>>()?,
        })
    })
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x:.4}"))
}

fn optb(v: Option<bool>) -> String {
    v.map_or(String::new(), |x| x.to_string())
}

/// runs.csv of a bank campaign: the sampled parameters, the FTC metrics and the diagnosis.
pub fn runs_csv(c: &EscCampaign) -> String {
    let mut s = String::from("index,");
    s += &crate::campaign::PARAM_NAMES.join(",");
    s += ",fault_kind,fault_sensor,fault_size,ftc_pass,max_beta,max_r,max_dev_r,max_u,\
detection_delay_s,isolation_delay_s,correct_isolation,false_alarm,false_isolation,missed_detection,switches\n";
    for r in &c.records {
        let d = &r.diagnosis;
        s += &format!("{},", r.index);
        s += &r
            .params
            .iter()
            .map(|v| format!("{v}"))
            .collect::<Vec<_>>()
            .join(",");
        s += &format!(
            ",{},{},{:.4},{},{:.5},{:.5},{:.5},{:.5},{},{},{},{},{},{},{}\n",
            d.fault_kind,
            d.fault_sensor.map_or(String::new(), |v| v.to_string()),
            d.fault_size,
            r.ftc.pass,
            r.ftc.max_beta,
            r.ftc.max_r,
            r.ftc.max_dev_r,
            r.ftc.max_u,
            opt(d.detection_delay_s),
            opt(d.isolation_delay_s),
            optb(d.correct_isolation),
            d.false_alarm,
            d.false_isolation,
            optb(d.missed_detection),
            d.switches
        );
    }
    s
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// The size from which the issue's isolation criterion counts a fault: 0.1 rad/s on a gyro,
/// 0.1 U_0 rad/s (= 2 m/s² at U_0 = 20 m/s, a_y ≈ U r) on the accelerometer.
pub const CRITERION_SIZE: f64 = 0.1;

/// summary.json of a bank campaign: FTC pass rate and `diagnosis.*`.
pub fn summary(c: &EscCampaign) -> serde_json::Value {
    let recs = &c.records;
    let rate = |num: usize, den: usize| {
        if den == 0 {
            serde_json::Value::Null
        } else {
            serde_json::json!(num as f64 / den as f64)
        }
    };
    let faulty: Vec<&EscRecord> = recs
        .iter()
        .filter(|r| r.diagnosis.fault_sensor.is_some())
        .collect();
    let clean: Vec<&EscRecord> = recs
        .iter()
        .filter(|r| r.diagnosis.fault_sensor.is_none())
        .collect();
    let big: Vec<&&EscRecord> = faulty
        .iter()
        .filter(|r| r.diagnosis.fault_size >= CRITERION_SIZE)
        .collect();
    let big_gyro: Vec<&&EscRecord> = big
        .iter()
        .copied()
        .filter(|r| r.diagnosis.fault_sensor.is_some_and(|s| s <= 2))
        .collect();
    let correct = |v: &[&&EscRecord]| {
        v.iter()
            .filter(|r| r.diagnosis.correct_isolation == Some(true))
            .count()
    };
    let bias_delays: Vec<f64> = big
        .iter()
        .filter(|r| r.diagnosis.fault_kind == "bias")
        .filter_map(|r| r.diagnosis.isolation_delay_s)
        .collect();
    let bias_count = big
        .iter()
        .filter(|r| r.diagnosis.fault_kind == "bias")
        .count();
    let per_kind: serde_json::Map<String, serde_json::Value> = [
        "bias",
        "drift",
        "stuck",
        "noise",
        "intermittent",
    ]
    .iter()
    .map(|k| {
        let v: Vec<&&EscRecord> = big
            .iter()
            .copied()
            .filter(|r| r.diagnosis.fault_kind == *k)
            .collect();
        (
            k.to_string(),
            serde_json::json!({"runs": v.len(), "isolation_rate": rate(correct(&v), v.len())}),
        )
    })
    .collect();
    let per_sensor: Vec<serde_json::Value> = (1..=3)
        .map(|s| {
            let v: Vec<&&EscRecord> = big
                .iter()
                .copied()
                .filter(|r| r.diagnosis.fault_sensor == Some(s))
                .collect();
            serde_json::json!({"sensor": s, "runs": v.len(), "isolation_rate": rate(correct(&v), v.len())})
        })
        .collect();
    let pass_faulty = faulty.iter().filter(|r| r.ftc.pass).count();
    serde_json::json!({
        "case": c.case,
        "seed": c.seed,
        "runs": recs.len(),
        "fault_runs": faulty.len(),
        "fault_free_runs": clean.len(),
        "ftc_pass_rate": rate(recs.iter().filter(|r| r.ftc.pass).count(), recs.len()),
        "ftc_pass_rate_with_faults": rate(pass_faulty, faulty.len()),
        "bank": {
            "thresholds": c.esc.thresholds,
            "threshold_slopes": c.esc.threshold_slopes,
            "reference_excitation": c.esc.reference_excitation,
            "excitation_tau_s": c.esc.excitation_tau,
            "excitation_steer_weight": c.esc.excitation_steer_weight,
            "confirm_s": c.esc.confirm,
            "variance_thresholds": c.esc.variance_thresholds,
            "calibration_peaks": c.esc.calibration_peaks,
            "calibration_runs": c.esc.calibration_runs,
            "dwell_s": c.esc.dwell.dwell,
            "dwell_certified": c.esc.dwell_certified,
            "switching": switching_json(&c.esc),
            "dwell_mu": c.esc.dwell.mu,
            "dwell_decay": c.esc.dwell.decay,
            "isolable_bias": c.esc.isolable_bias,
            "accelerometer_scale_m_s": c.esc.accelerometer_scale,
            "isolable": c.esc.bank.isolable,
        },
        "diagnosis": {
            "criterion_size": CRITERION_SIZE,
            "criterion_size_note": "0.1 rad/s on a gyro; on the accelerometer 0.1 in units of U_0 rad/s, i.e. 0.1·U_0 m/s² (a_y ≈ U r)",
            "isolation_rate": rate(correct(&big), big.len()),
            "isolation_rate_gyro": rate(correct(&big_gyro), big_gyro.len()),
            "runs_at_criterion_size": big.len(),
            "isolation_rate_all_sizes": rate(
                faulty.iter().filter(|r| r.diagnosis.correct_isolation == Some(true)).count(),
                faulty.len()
            ),
            "false_isolation_rate": rate(clean.iter().filter(|r| r.diagnosis.false_isolation).count(), clean.len()),
            "false_alarm_rate": rate(clean.iter().filter(|r| r.diagnosis.false_alarm).count(), clean.len()),
            "false_isolation_rate_fault_runs": rate(faulty.iter().filter(|r| r.diagnosis.false_isolation).count(), faulty.len()),
            "missed_detection_rate": rate(faulty.iter().filter(|r| r.diagnosis.missed_detection == Some(true)).count(), faulty.len()),
            "median_isolation_delay_s": median(bias_delays.clone()),
            "median_isolation_delay_runs": bias_delays.len(),
            "bias_runs_at_criterion_size": bias_count,
            "median_detection_delay_s": median(faulty.iter().filter_map(|r| r.diagnosis.detection_delay_s).collect()),
            "per_kind": per_kind,
            "per_sensor": per_sensor,
        }
    })
}

/// The timeline of a bank run (issue 14 item 4): the faults on the three sensors, each filtered
/// residual ρ_k over its threshold τ_k(t) (ρ_k / τ_k, so every threshold is the line at 1), the
/// decision (hypothesis index, 0 = no fault) with the detection alarm, and the yaw rate with
/// its estimate. Every 10th sample is drawn.
pub fn timeline_figure(name: &str, trace: &Trace, esc: &EscDesign) -> report::Figure {
    use report::{LineStyle, Panel, Series};
    let every = |v: Vec<f64>| -> Vec<f64> { v.into_iter().step_by(10).collect() };
    let t = every(trace.column("t (s)"));
    let s = |label: &str, y: Vec<f64>, style: LineStyle| Series {
        label: label.into(),
        x: t.clone(),
        y,
        style,
    };
    let panel = |title: &str, y_label: &str, series: Vec<Series>| Panel {
        title: title.into(),
        x_label: "time (s)".into(),
        y_label: y_label.into(),
        series,
        y_range: None,
    };
    let label = |h: &synth::bank::HypothesisDesign| {
        if h.sensors.is_empty() {
            "no fault".to_string()
        } else {
            let names = ["gyro 1", "gyro 2", "accel."];
            h.sensors
                .iter()
                .map(|&s| names[s])
                .collect::<Vec<_>>()
                .join("+")
                + " faulty"
        }
    };
    let mut residuals: Vec<Series> = esc
        .bank
        .hypotheses
        .iter()
        .enumerate()
        .map(|(k, h)| {
            // τ_k(t): the threshold of each sample (constant when fixed)
            let tau = every(trace.column(&format!("tau{}", k + 1)));
            s(
                &format!("ρ{} / τ{} ({})", k + 1, k + 1, label(h)),
                every(trace.column(&format!("rho{}", k + 1)))
                    .into_iter()
                    .zip(tau)
                    .map(|(v, t)| v / t)
                    .collect(),
                LineStyle::solid(k),
            )
        })
        .collect();
    // the variance test: each spread over its own threshold, dashed in its hypothesis' colour
    for (k, nu) in esc.variance_thresholds.iter().enumerate() {
        residuals.push(s(
            &format!("σ{} / ν{}", k + 1, k + 1),
            every(trace.column(&format!("sigma{}", k + 1)))
                .into_iter()
                .map(|v| v / nu)
                .collect(),
            LineStyle::dashed(k),
        ));
    }
    residuals.push(s("threshold", vec![1.0; t.len()], LineStyle::dashed(7)));
    residuals.push(s(
        "release",
        vec![esc.release; t.len()],
        LineStyle::dashed(6),
    ));
    report::Figure {
        name: name.into(),
        panels: vec![
            panel(
                "sensor faults",
                "f (rad/s; accel. in U0 rad/s)",
                vec![
                    s(
                        "gyro 1",
                        every(trace.column("f1 (rad/s)")),
                        LineStyle::solid(0),
                    ),
                    s(
                        "gyro 2",
                        every(trace.column("f2 (rad/s)")),
                        LineStyle::solid(1),
                    ),
                    s(
                        "accelerometer",
                        every(trace.column("f3 (U0 rad/s)")),
                        LineStyle::solid(2),
                    ),
                ],
            ),
            panel(
                "residuals over thresholds",
                "ρ_k / τ_k (solid), σ_k / ν_k (dashed)",
                residuals,
            ),
            panel(
                "decision (0 no fault, k: hypothesis k+1), detection and alarms",
                "hypothesis",
                vec![
                    s(
                        "decision",
                        every(trace.column("decision")),
                        LineStyle::solid(4),
                    ),
                    s(
                        "detected",
                        every(trace.column("detected")),
                        LineStyle::dashed(3),
                    ),
                    s(
                        "alarms raised (mean or variance test)",
                        {
                            let cols: Vec<Vec<f64>> = (0..esc.bank.hypotheses.len())
                                .map(|k| every(trace.column(&format!("alarm{}", k + 1))))
                                .collect();
                            (0..t.len())
                                .map(|i| cols.iter().map(|c| c[i]).sum())
                                .collect()
                        },
                        LineStyle::dashed(5),
                    ),
                ],
            ),
            panel(
                "yaw rate and the decided estimate",
                "r (rad/s)",
                vec![
                    s("r", every(trace.column("r (rad/s)")), LineStyle::solid(0)),
                    s(
                        "r̂ (decided)",
                        every(trace.column("r (rad/s) est")),
                        LineStyle::dashed(1),
                    ),
                ],
            ),
        ],
        columns: 2,
        width: 1600,
        height: 1000,
    }
}

/// The switched loop's certificate for design and run JSON (METHOD.md §10c): per mode the
/// vertices, whether the core's LMI was solved and the f64 re-check passed, λ_h, the worst
/// re-checked eigenvalues, the least stable vertex and the solver-independent checks; the
/// certified dwell time (or null) and the one enforced.
pub fn switching_json(esc: &EscDesign) -> serde_json::Value {
    let Some(sw) = &esc.switching else {
        return match &esc.switching_error {
            Some(e) => serde_json::json!({ "certified": false, "error": e }),
            None => serde_json::Value::Null,
        };
    };
    let modes: Vec<serde_json::Value> = sw
        .modes
        .iter()
        .map(|m| {
            let sensors: Vec<usize> = esc.bank.hypotheses[m.mode]
                .sensors
                .iter()
                .map(|s| s + 1)
                .collect();
            serde_json::json!({
                "mode": m.mode + 1,
                "faulty_sensors": sensors,
                "vertices": m.vertices,
                "core_vertices": m.core_vertices,
                "lmi_solved": m.solved,
                "verified": m.verified,
                "decay": finite(m.decay),
                "core_decay": finite(m.core_decay),
                "worst_lyapunov_eigenvalue": finite(m.worst_lyapunov_eigenvalue),
                "worst_grid_eigenvalue": finite(m.worst_grid_eigenvalue),
                "grid_points": m.grid_points,
                "min_eig_p": finite(m.min_eig_p),
                "vertices_hurwitz": m.hurwitz,
                "worst_vertex_real_part": finite(m.worst_vertex_real_part),
                "grid_worst_real_part": finite(m.grid_worst_real_part),
                "hull_worst_real_part": finite(m.hull_worst_real_part),
                "periodic_growth_rate": m.periodic_growth.as_ref().map(|g| g.rate),
                "infeasibility_proof": m.infeasibility_proof,
                "failure": m.failure,
            })
        })
        .collect();
    serde_json::json!({
        "certified": sw.certified,
        "modes": modes,
        "certified_dwell": sw.dwell.as_ref().map(|d| serde_json::json!({
            "dwell_s": d.dwell, "mu": d.mu, "decay": d.decay
        })),
        "nominal_dwell": esc.nominal_dwell.as_ref().map(|d| serde_json::json!({
            "dwell_s": d.dwell, "mu": d.mu, "decay": d.decay
        })),
        "enforced_dwell_s": esc.dwell.dwell,
        "notes": sw.notes,
    })
}

/// NaN and ±∞ as JSON null.
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// [`nominal_report`]'s answer: `diagnosis`, the bank's traces and the timeline figure.
pub type NominalReport = (serde_json::Value, Vec<(String, Trace)>, report::Figure);

/// For `simulate` and `run` of a `[bank]` case: the bank designed and the nominal scenario run
/// through it (with and without its faults); returns `diagnosis` for metrics.json, the bank's
/// traces (`bank_ftc_faults`, `bank_ftc_faultfree`) and the timeline figure.
///
/// # Errors
/// As [`design_esc`] and [`run_nominal`].
pub fn nominal_report(
    case: &Case,
    fit: &FitOutcome,
    design: &DesignFile,
) -> Result<Option<NominalReport>, Error> {
    let Some(section) = &case.bank else {
        return Ok(None);
    };
    let esc = design_esc(case, fit, design, section)?;
    let (faulty, clean, traces) = run_nominal(case, fit, design, &esc)?;
    let fig = timeline_figure("bank-timeline", &traces[0].1, &esc);
    let diagnosis = serde_json::json!({
        "with_faults": faulty,
        "fault_free": clean,
        "thresholds": esc.thresholds,
        "threshold_slopes": esc.threshold_slopes,
        "reference_excitation": esc.reference_excitation,
        "confirm_s": esc.confirm,
        "variance_thresholds": esc.variance_thresholds,
        "dwell_s": esc.dwell.dwell,
        "dwell_certified": esc.dwell_certified,
        "switching": switching_json(&esc),
        "isolable_bias": esc.isolable_bias,
        "accelerometer_scale_m_s": esc.accelerometer_scale,
    });
    let traces = traces
        .into_iter()
        .map(|(n, t)| (format!("bank_{n}"), t))
        .collect();
    Ok(Some((diagnosis, traces, fig)))
}

/// Adds a `[bank]` case's bank results to a simulation outcome ([`nominal_report`]): its
/// `diagnosis`, the bank's traces and the timeline figure; nothing for another case.
///
/// # Errors
/// As [`nominal_report`].
pub fn attach(
    case: &Case,
    fit: &FitOutcome,
    design: &DesignFile,
    outcome: &mut crate::simulate::SimOutcome,
) -> Result<(), Error> {
    if let Some((diagnosis, traces, fig)) = nominal_report(case, fit, design)? {
        outcome.diagnosis = Some(diagnosis);
        outcome.traces.extend(traces);
        outcome.extra_figures.push(fig);
    }
    Ok(())
}

/// The report's paragraphs on the bank of a `[bank]` case, from the `diagnosis` of
/// [`nominal_report`]: the hypotheses and thresholds, the dwell time, what the nominal scenario
/// gave, and — stated, because a reader would otherwise take it from the headline — what the
/// certificate covers and what it does not (METHOD.md §10b).
/// Returns the paragraphs and the scope statement.
pub fn report_paragraphs(case: &Case, diagnosis: &serde_json::Value) -> (Vec<String>, String) {
    const SENSORS: [&str; 3] = ["gyro 1", "gyro 2", "accelerometer"];
    let hypotheses: Vec<String> = case
        .bank
        .as_ref()
        .map(|b| {
            b.hypotheses
                .iter()
                .map(|h| {
                    if h.is_empty() {
                        "no fault".to_string()
                    } else {
                        h.iter()
                            .map(|&k| SENSORS.get(k.wrapping_sub(1)).copied().unwrap_or("?"))
                            .collect::<Vec<_>>()
                            .join(" + ")
                    }
                })
                .collect()
        })
        .unwrap_or_default();
    let numbers = |key: &str| -> String {
        diagnosis[key]
            .as_array()
            .map(|v| {
                v.iter()
                    .filter_map(serde_json::Value::as_f64)
                    .map(|x| format!("{x:.3}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            })
            .unwrap_or_default()
    };
    let run = |key: &str| -> String {
        let r = &diagnosis[key];
        if r["fault_kind"].as_str() == Some("none") {
            return format!(
                "false alarm {}, false isolation {}, {} switch(es)",
                r["false_alarm"].as_bool().unwrap_or(false),
                r["false_isolation"].as_bool().unwrap_or(false),
                r["switches"].as_u64().unwrap_or(0)
            );
        }
        let delay = |k: &str| {
            r[k].as_f64()
                .map_or("—".to_string(), |s| format!("{s:.3} s"))
        };
        format!(
            "fault {} on sensor {}: detection after {}, isolation after {}, correct isolation {}, false isolation {}, {} switch(es)",
            r["fault_kind"].as_str().unwrap_or("?"),
            r["fault_sensor"].as_u64().map_or("—".into(), |k| k.to_string()),
            delay("detection_delay_s"),
            delay("isolation_delay_s"),
            r["correct_isolation"].as_bool().map_or("—".into(), |b| b.to_string()),
            r["false_isolation"].as_bool().unwrap_or(false),
            r["switches"].as_u64().unwrap_or(0)
        )
    };
    let factor = case.bank.as_ref().map_or(f64::NAN, |b| b.threshold_factor);
    let adaptive = diagnosis["threshold_slopes"]
        .as_array()
        .is_some_and(|v| !v.is_empty());
    let thresholds = if adaptive {
        format!(
            "adaptive thresholds τ_k(t) = a_k + b_k e(t) on the excitation e (the filtered median of the three sensors' yaw rates plus the steer's kinematic yaw rate), floors a_k {} and slopes b_k {} (calibrated: {factor} × the lowest line over every fault-free sample of the calibration runs at their mean excitation {:.3} rad/s); the decision returns to no fault after {} s of all alarms clear",
            numbers("thresholds"),
            numbers("threshold_slopes"),
            diagnosis["reference_excitation"].as_f64().unwrap_or(f64::NAN),
            diagnosis["confirm_s"].as_f64().unwrap_or(0.0)
        )
    } else {
        format!(
            "thresholds {} (calibrated: {factor} × the largest fault-free peak over the calibration runs)",
            numbers("thresholds")
        )
    };
    let variance = if diagnosis["variance_thresholds"]
        .as_array()
        .is_some_and(|v| !v.is_empty())
    {
        format!(
            "; each residual's spread against its own threshold {} (the variance test, {factor} × the largest fault-free spread)",
            numbers("variance_thresholds")
        )
    } else {
        String::new()
    };
    let paragraphs = vec![
        format!(
            "One output-injection observer per hypothesis ({}), all running in parallel; the FTC law reads the gyro outputs of the isolated hypothesis' estimate (METHOD.md §3d, §10a). Filtered residuals against {thresholds}{variance}; smallest steady bias isolated per sensor {} (at rest; gyros in rad/s, the accelerometer in its a_y/U_0 unit, U_0 = {} m/s).",
            hypotheses.join(", "),
            numbers("isolable_bias"),
            diagnosis["accelerometer_scale_m_s"].as_f64().unwrap_or(f64::NAN)
        ),
        format!(
            "Nominal scenario through the bank — with its faults: {}; without faults: {}.",
            run("with_faults"),
            run("fault_free")
        ),
    ];
    let dwell = diagnosis["dwell_s"].as_f64().unwrap_or(f64::NAN);
    let sw = &diagnosis["switching"];
    let modes = sw["modes"].as_array().cloned().unwrap_or_default();
    let head = "Scope: the certificate in the headline is of the loop on the case's own observer (its [model] sensors and D_f).";
    let scope = if diagnosis["dwell_certified"].as_bool() == Some(true) {
        let d = &sw["certified_dwell"];
        format!(
            "{head} The bank's switched loop is certified over the operating range: every mode has a common Lyapunov function over all its vertices (plant range, every observer's premise pair, the premise- and output-mismatch channels), re-checked in f64 and on a membership grid (METHOD.md §10c); the logic enforces the certified dwell time {dwell:.2} s (μ = {:.3}, λ = {:.3} 1/s).",
            d["mu"].as_f64().unwrap_or(f64::NAN),
            d["decay"].as_f64().unwrap_or(f64::NAN)
        )
    } else if modes.is_empty() {
        let why = sw["error"]
            .as_str()
            .map(|e| format!(" (its certificate could not be attempted: {e})"))
            .unwrap_or_default();
        format!(
            "{head} The bank's switched loop is not certified{why}: the dwell time the logic enforces, {dwell:.2} s, is the Hespanha–Morse bound of the nominal switched loop (mismatch channels left out), not a certificate over the operating range (METHOD.md §10b)."
        )
    } else {
        let all_hurwitz = modes.iter().all(|m| {
            m["vertices_hurwitz"].as_bool() == Some(true)
                && m["grid_worst_real_part"].as_f64().is_some_and(|v| v < 0.0)
        });
        let failed: Vec<String> = modes
            .iter()
            .filter(|m| m["verified"].as_bool() != Some(true))
            .map(|m| {
                let proof = m["infeasibility_proof"]["proof"].as_bool() == Some(true);
                format!(
                    "mode {} (best P: λ_max(He(P A)) = {:.3e}; max Re λ of its vertices {:.3e}{})",
                    m["mode"],
                    m["worst_lyapunov_eigenvalue"].as_f64().unwrap_or(f64::NAN),
                    m["worst_vertex_real_part"].as_f64().unwrap_or(f64::NAN),
                    if proof {
                        "; proven in f64 by the dual witness"
                    } else {
                        ""
                    }
                )
            })
            .collect();
        format!(
            "{head} The bank's switched loop is NOT certified over the operating range: with the premise- and output-mismatch channels, {} of {} modes have no common quadratic Lyapunov function over their vertex polytope (the plant's and each observer's weights taken independently; the LMI is infeasible; where the dual witness clears its f64 rounding bound that is proven independently of the solver) — {} (METHOD.md §10c).{} The dwell time the logic enforces, {dwell:.2} s, is the Hespanha–Morse bound of the nominal switched loop (mismatch channels left out), not a certificate over the range.",
            failed.len(),
            modes.len(),
            failed.join("; "),
            if all_hurwitz {
                " Every vertex and every frozen membership of the grid is Hurwitz: what fails is one quadratic function for all of them at once."
            } else {
                ""
            }
        )
    };
    (paragraphs, scope)
}
