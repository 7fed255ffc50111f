//! What the report and the summaries say of a bank: the campaign's diagnosis rates, the bank's
//! design and its switched loop's certificate as JSON, the nominal scenario's diagnosis, the
//! timeline figure and the report's paragraphs (METHOD.md §10a–§10c).

use super::Diagnosis;
use crate::case::Case;
use crate::design::DesignedBank;
use sim::run::Trace;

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

/// The timeline of a bank run (issue 14 item 4): the faults on the three sensors, each filtered
/// residual ρ_k over its threshold τ_k(t) (ρ_k / τ_k, so every threshold is the line at 1), the
/// decision (hypothesis index, 0 = no fault) with the detection alarm, and the yaw rate with
/// its estimate. Every 10th sample is drawn.
pub fn timeline_figure(name: &str, trace: &Trace, esc: &DesignedBank) -> report::Figure {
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
pub fn switching_json(esc: &DesignedBank) -> serde_json::Value {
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

/// The report's paragraphs on the bank of a `[bank]` case, from the nominal scenario's
/// [`nominal_json`]: the hypotheses and thresholds, the dwell time, what the nominal scenario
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
    let head = "Scope: the loop that runs is the bank's switched loop; the controller's certificate (η, in the design section) is of the loop on the case's single observer (its [model] sensors and D_f), which does not run here.";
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

/// The bank's design as the summaries state it: thresholds, excitation, dwell time, the switched
/// loop's certificate, isolability.
pub fn bank_json(esc: &DesignedBank) -> serde_json::Value {
    serde_json::json!({
        "thresholds": esc.thresholds,
        "threshold_slopes": esc.threshold_slopes,
        "reference_excitation": esc.reference_excitation,
        "excitation_tau_s": esc.excitation_tau,
        "excitation_steer_weight": esc.excitation_steer_weight,
        "confirm_s": esc.confirm,
        "variance_thresholds": esc.variance_thresholds,
        "calibration_peaks": esc.calibration_peaks,
        "calibration_runs": esc.calibration_runs,
        "sample_s": esc.sample,
        "dwell_s": esc.dwell.dwell,
        "dwell_certified": esc.dwell_certified,
        "switching": switching_json(esc),
        "dwell_mu": esc.dwell.mu,
        "dwell_decay": esc.dwell.decay,
        "isolable_bias": esc.isolable_bias,
        "accelerometer_scale_m_s": esc.accelerometer_scale,
        "isolable": esc.bank.isolable,
    })
}

/// The nominal scenario's diagnosis through the bank (`with_faults`, `fault_free`) with the
/// bank's design, as metrics.json and the report's paragraphs read it.
pub fn nominal_json(
    esc: &DesignedBank,
    with_faults: &Diagnosis,
    fault_free: &Diagnosis,
) -> serde_json::Value {
    let mut v = bank_json(esc);
    v["with_faults"] = serde_json::to_value(with_faults).unwrap_or_default();
    v["fault_free"] = serde_json::to_value(fault_free).unwrap_or_default();
    v
}

/// The diagnosis rates of a campaign's FTC-with-faults loops (issue 14 item 4): isolation at
/// and above [`CRITERION_SIZE`] (all, gyros, per kind, per sensor), false isolations and alarms
/// of fault-free runs, missed detections, median delays.
pub fn diagnosis_summary(diagnoses: &[&Diagnosis]) -> serde_json::Value {
    let rate = |num: usize, den: usize| {
        if den == 0 {
            serde_json::Value::Null
        } else {
            serde_json::json!(num as f64 / den as f64)
        }
    };
    let faulty: Vec<&Diagnosis> = diagnoses
        .iter()
        .copied()
        .filter(|d| d.fault_sensor.is_some())
        .collect();
    let clean: Vec<&Diagnosis> = diagnoses
        .iter()
        .copied()
        .filter(|d| d.fault_sensor.is_none())
        .collect();
    let big: Vec<&Diagnosis> = faulty
        .iter()
        .copied()
        .filter(|d| d.fault_size >= CRITERION_SIZE)
        .collect();
    let big_gyro: Vec<&Diagnosis> = big
        .iter()
        .copied()
        .filter(|d| d.fault_sensor.is_some_and(|s| s <= 2))
        .collect();
    let correct = |v: &[&Diagnosis]| {
        v.iter()
            .filter(|d| d.correct_isolation == Some(true))
            .count()
    };
    let of_kind = |k: &str| -> Vec<&Diagnosis> {
        big.iter().copied().filter(|d| d.fault_kind == k).collect()
    };
    let bias = of_kind("bias");
    let bias_delays: Vec<f64> = bias.iter().filter_map(|d| d.isolation_delay_s).collect();
    let per_kind: serde_json::Map<String, serde_json::Value> = [
        "bias",
        "drift",
        "stuck",
        "noise",
        "intermittent",
    ]
    .iter()
    .map(|k| {
        let v = of_kind(k);
        (
            k.to_string(),
            serde_json::json!({"runs": v.len(), "isolation_rate": rate(correct(&v), v.len())}),
        )
    })
    .collect();
    let per_sensor: Vec<serde_json::Value> = (1..=3)
        .map(|s| {
            let v: Vec<&Diagnosis> = big
                .iter()
                .copied()
                .filter(|d| d.fault_sensor == Some(s))
                .collect();
            serde_json::json!({"sensor": s, "runs": v.len(), "isolation_rate": rate(correct(&v), v.len())})
        })
        .collect();
    serde_json::json!({
        "fault_runs": faulty.len(),
        "fault_free_runs": clean.len(),
        "criterion_size": CRITERION_SIZE,
        "criterion_size_note": "0.1 rad/s on a gyro; on the accelerometer 0.1 in units of U_0 rad/s, i.e. 0.1·U_0 m/s² (a_y ≈ U r)",
        "isolation_rate": rate(correct(&big), big.len()),
        "isolation_rate_gyro": rate(correct(&big_gyro), big_gyro.len()),
        "runs_at_criterion_size": big.len(),
        "isolation_rate_all_sizes": rate(correct(&faulty), faulty.len()),
        "false_isolation_rate": rate(clean.iter().filter(|d| d.false_isolation).count(), clean.len()),
        "false_alarm_rate": rate(clean.iter().filter(|d| d.false_alarm).count(), clean.len()),
        "false_isolation_rate_fault_runs": rate(faulty.iter().filter(|d| d.false_isolation).count(), faulty.len()),
        "missed_detection_rate": rate(faulty.iter().filter(|d| d.missed_detection == Some(true)).count(), faulty.len()),
        "median_isolation_delay_s": median(bias_delays.clone()),
        "median_isolation_delay_runs": bias_delays.len(),
        "bias_runs_at_criterion_size": bias.len(),
        "median_detection_delay_s": median(faulty.iter().filter_map(|d| d.detection_delay_s).collect()),
        "per_kind": per_kind,
        "per_sensor": per_sensor,
    })
}
