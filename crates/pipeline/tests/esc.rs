//! The ESC cluster's bank on the vehicle (issue 14): every observer certified (LMIs re-checked,
//! a common Lyapunov function of its error dynamics with positive decay), blind to its own
//! sensor and isolable by DC gains; then the nominal scenario through the bank.

use pipeline::case::Case;

#[test]
fn the_vehicle_bank_is_certified_blind_and_isolates_the_nominal_gyro_fault() {
    let case = Case::load(Some("vehicle-esc")).unwrap();
    let outcome = pipeline::law::design_case(&case).unwrap();
    assert!(outcome.design.certificate.verified);
    let esc = outcome.design.bank.clone().expect("the design's bank");
    assert_eq!(esc.bank.hypotheses.len(), 4);
    for h in &esc.bank.hypotheses {
        let o = &h.observer;
        assert!(o.lmi.verified, "hypothesis {:?}", h.sensors);
        assert!(o.rule_outputs.is_some());
        assert!(h.lyapunov.decay > 0.0, "hypothesis {:?}", h.sensors);
        let scale = 1.0 + o.n.iter().map(|n| n.amax()).fold(0.0, f64::max);
        assert!(
            h.blindness <= 1e-8 * scale,
            "{:?}: {}",
            h.sensors,
            h.blindness
        );
        // the certificate also holds in f64 at every M_jl: V̇ ≤ −decay V
        let ro = o.rule_outputs.as_ref().unwrap();
        let tm: Vec<_> = ro.m_pairs.iter().map(|m| &o.t * m).collect();
        let d = synth::bank::decay_rate(&h.lyapunov.p, &tm).unwrap();
        assert!(d > 0.0 && (d - h.lyapunov.decay).abs() < 1e-9);
    }
    assert!(esc.bank.isolable, "{:?}", esc.bank.isolability_notes);
    assert!(esc.dwell.dwell.is_finite() && esc.dwell.dwell >= 0.0);
    // the dwell time enforced is the certified one exactly when every mode is certified over
    // the operating range (METHOD.md §10c), else the nominal one, and the failures are named
    let sw = esc.switching.as_ref().expect("switching certificate");
    assert_eq!(sw.modes.len(), 4);
    assert_eq!(esc.dwell_certified, sw.certified);
    if sw.certified {
        assert_eq!(esc.dwell.dwell, sw.dwell.as_ref().unwrap().dwell);
    } else {
        assert_eq!(esc.dwell.dwell, esc.nominal_dwell.as_ref().unwrap().dwell);
        assert!(sw.dwell.is_none());
    }
    for (m, note) in sw.modes.iter().filter(|m| !m.verified).zip(&sw.notes) {
        assert!(note.starts_with(&format!("mode {} ", m.mode + 1)), "{note}");
        eprintln!("{note}");
    }
    assert_eq!(
        sw.notes.len(),
        sw.modes.iter().filter(|m| !m.verified).count()
    );
    eprintln!(
        "thresholds {:?}, peaks {:?}, dwell {:.3} s (μ {:.3}, λ {:.3}), isolable bias {:?}",
        esc.thresholds,
        esc.calibration_peaks,
        esc.dwell.dwell,
        esc.dwell.mu,
        esc.dwell.decay,
        esc.isolable_bias
    );
    let sim = pipeline::simulate::simulate(&case, &outcome).unwrap();
    let diagnosis = sim.diagnosis.expect("the bank's diagnosis");
    let (faulty, clean) = (&diagnosis["with_faults"], &diagnosis["fault_free"]);
    eprintln!("nominal with faults: {faulty}\nnominal fault-free: {clean}");
    // every loop of a bank case runs on the bank, in the sampled loop
    assert_eq!(sim.traces.len(), 5);
    assert!(sim.traces.iter().all(|(_, t)| t.col("decision").is_some()));
    // the nominal scenario: no false isolation, with or without its faults
    assert_eq!(clean["false_isolation"], false);
    assert_eq!(clean["false_alarm"], false);
    assert_eq!(faulty["false_isolation"], false);
}

#[test]
fn a_bank_campaign_reports_diagnosis_per_run_and_in_the_summary() {
    let mut case = Case::load(Some("vehicle-esc")).unwrap();
    // few calibration runs: this checks the bookkeeping, not the thresholds
    case.bank.as_mut().unwrap().calibration_runs = 4;
    let designed = pipeline::law::design_case(&case).unwrap();
    let c = pipeline::campaign::run_campaign(&case, &designed, 12, 3, (0, 1), 0, &pipeline::Silent)
        .unwrap()
        .result;
    assert_eq!(c.records.len(), 12);
    for r in &c.records {
        let d = r.diagnosis.as_ref().expect("a bank run's diagnosis");
        match d.fault_sensor {
            None => {
                // fault-free: no delays, no fault-run verdicts
                assert!(d.correct_isolation.is_none() && d.missed_detection.is_none());
                assert!(d.detection_delay_s.is_none() && d.isolation_delay_s.is_none());
            }
            Some(s) => {
                assert!((1..=3).contains(&s));
                assert_eq!(d.missed_detection, Some(d.detection_delay_s.is_none()));
                if d.correct_isolation == Some(true) {
                    assert!(d.isolation_delay_s.is_some_and(|t| t >= 0.0) && !d.false_isolation);
                }
            }
        }
    }
    let s = pipeline::campaign::summary(&c);
    for key in [
        "isolation_rate",
        "false_isolation_rate",
        "median_isolation_delay_s",
    ] {
        assert!(s["diagnosis"].get(key).is_some(), "diagnosis.{key}");
    }
    let csv = pipeline::campaign::runs_csv(&c);
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for col in [
        "detection_delay_s",
        "isolation_delay_s",
        "correct_isolation",
        "false_alarm",
        "false_isolation",
        "missed_detection",
    ] {
        assert!(header.contains(&col), "{col}");
    }
    assert!(lines.all(|l| l.split(',').count() == header.len()));
}

#[test]
fn the_report_names_the_hypotheses_and_says_the_switched_loop_is_not_certified() {
    let case = pipeline::case::Case::load(Some("vehicle-esc")).unwrap();
    let diagnosis = serde_json::json!({
        "with_faults": { "fault_kind": "paper", "fault_sensor": 1, "detection_delay_s": 0.014,
            "isolation_delay_s": 0.067, "correct_isolation": true, "false_isolation": false,
            "switches": 4 },
        "fault_free": { "fault_kind": "none", "fault_sensor": null, "false_alarm": false, "detection_delay_s": null,
            "isolation_delay_s": null, "correct_isolation": null, "false_isolation": false,
            "switches": 0 },
        "thresholds": [0.13, 0.092, 0.092, 0.14],
        "dwell_s": 3.5,
        "isolable_bias": [0.176, 0.176, 0.148],
        "accelerometer_scale_m_s": 20.0,
    });
    let (paragraphs, scope) = pipeline::law::bank::report::report_paragraphs(&case, &diagnosis);
    let text = paragraphs.join("\n");
    assert!(
        text.contains("no fault, gyro 1, gyro 2, accelerometer"),
        "{text}"
    );
    assert!(
        text.contains("isolation after 0.067 s") && text.contains("0.130"),
        "{text}"
    );
    assert!(
        text.contains("without faults: false alarm false, false isolation false, 0 switch(es)"),
        "{text}"
    );
    assert!(
        scope.contains("not certified") && scope.contains("3.50 s"),
        "{scope}"
    );
}

#[path = "../../sim/tests/common/switched.rs"]
#[allow(dead_code)]
mod switched;

/// A constant premise: the weights are frozen at those of ξ.
struct Frozen(f64);
impl tsmodel::PremiseMap for Frozen {
    fn premise(&self, _x: &[f64], _u: &[f64]) -> f64 {
        self.0
    }
}

/// The switched loop's vertex model (METHOD.md §10c, `synth::bank::switched_mode_matrix`) is
/// the runtime bank's loop on the vehicle-esc design: the runtime `ObserverBank` with the four
/// observers' x̂-form (rule-dependent accelerometer), frozen weights, the plant at each
/// uncertainty vertex (its own accelerometer row), `u = K C_g x̂_h` in every mode — the same
/// vector field and the same trajectory to 1e-9.
#[test]
fn the_vehicle_switched_vertex_model_is_the_runtime_loop() {
    use nalgebra::{DMatrix, DVector};
    use sim::bank::{LogicParams, ObserverBank};
    use synth::bank::{design_bank, BankOptions, SwitchedLoop};
    let case = Case::load(Some("vehicle-esc")).unwrap();
    let section = case.bank.clone().unwrap();
    let outcome = pipeline::law::design_case(&case).unwrap();
    let vehicle = outcome.plant.as_vehicle().unwrap();
    let (plant, _) = vehicle.cluster_plant(&case).unwrap();
    let hyps: Vec<Vec<usize>> = section
        .hypotheses
        .iter()
        .map(|h| h.iter().map(|s| s - 1).collect())
        .collect();
    let bank = design_bank(
        &plant,
        &hyps,
        &BankOptions {
            observer: case.observer.clone(),
        },
    )
    .unwrap();
    let gains: Vec<DMatrix<f64>> = outcome
        .design
        .controller
        .k
        .iter()
        .map(|k| k * &outcome.design.plant.c)
        .collect();
    let rules = &vehicle.fit.ts.fitted.rules;
    // a premise where both rules weigh at least 0.2
    let mut w = vec![0.0; rules.rules()];
    let xi = (0..400)
        .map(|i| i as f64 * 5e-4)
        .find(|&xi| {
            rules.weights_into(xi, &mut w).unwrap();
            w.iter().all(|&v| v >= 0.2)
        })
        .expect("a premise with both rules active");
    rules.weights_into(xi, &mut w).unwrap();
    let wv = DVector::from_column_slice(&w);
    let pw = vec![&wv * wv.transpose(); bank.hypotheses.len()];
    let (members, outs) = pipeline::law::bank::runtime_members(&bank).unwrap();
    let params = LogicParams {
        thresholds: vec![1e9; 4],
        slopes: Vec::new(),
        excitation: None,
        variance_thresholds: Vec::new(),
        confirm: 0.0,
        release: 0.7,
        debounce: 0.05,
        dwell: 0.0,
        filter_tau: 0.05,
        warmup: 1.0,
    };
    let runtime = ObserverBank::new(&members, &plant.c, rules, 1, params)
        .unwrap()
        .with_rule_outputs(&outs)
        .unwrap();
    let o = plant.outputs.as_ref().unwrap();
    let total = 2 + bank
        .hypotheses
        .iter()
        .map(|h| h.observer.t.nrows())
        .sum::<usize>();
    let x0 = DVector::from_fn(total, |i, _| 0.05 * ((i as f64 + 1.0) * 0.77).sin());
    let mut worst = (0.0f64, 0.0f64);
    for v in 0..plant.vertices.len() {
        let s = switched::Setup {
            lp: SwitchedLoop {
                plant: &plant,
                bank: &bank,
                gains: &gains,
            },
            bank: runtime.clone(),
            t_ibar: bank
                .hypotheses
                .iter()
                .map(|h| &h.observer.t * &h.observer.i_bar)
                .collect(),
            h: bank.hypotheses.iter().map(|h| &h.observer.h).collect(),
            gain: gains[0].clone(),
            plant: switched::VertexPlant {
                a: plant.vertices[v].a.clone(),
                b: plant.vertices[v].b.clone(),
                c: o.vertex_c[v].clone(),
                d: o.vertex_d[v].clone(),
            },
        };
        for mode in 0..bank.hypotheses.len() {
            let (field, traj) = switched::compare(&s, &Frozen(xi), mode, v, &pw, &x0, (2e-3, 100));
            assert!(
                field < 1e-9 && traj < 1e-9,
                "vertex {v}, mode {mode}: vector field {field:.2e}, trajectory {traj:.2e}"
            );
            worst = (worst.0.max(field), worst.1.max(traj));
        }
    }
    eprintln!(
        "ξ = {xi}, weights {w:?}: worst relative difference field {:.2e}, trajectory {:.2e}",
        worst.0, worst.1
    );
}

#[test]
fn the_report_says_which_modes_of_the_switched_loop_fail_or_that_it_is_certified() {
    let case = pipeline::case::Case::load(Some("vehicle-esc")).unwrap();
    let base = |certified: bool| {
        serde_json::json!({
            "thresholds": [0.13, 0.092, 0.092, 0.14],
            "dwell_s": 3.25,
            "dwell_certified": certified,
            "isolable_bias": [0.176, 0.176, 0.148],
            "accelerometer_scale_m_s": 20.0,
            "switching": {
                "certified": certified,
                "modes": [
                    { "mode": 1, "verified": certified, "worst_lyapunov_eigenvalue": 350.8,
                      "worst_vertex_real_part": -0.314 },
                    { "mode": 2, "verified": true, "worst_lyapunov_eigenvalue": -0.01,
                      "worst_vertex_real_part": -0.3 }
                ],
                "certified_dwell": if certified {
                    serde_json::json!({ "dwell_s": 3.25, "mu": 2.5, "decay": 0.29 })
                } else {
                    serde_json::Value::Null
                },
            },
        })
    };
    let (_, scope) = pipeline::law::bank::report::report_paragraphs(&case, &base(false));
    assert!(
        scope.contains("NOT certified over the operating range")
            && scope.contains("1 of 2 modes")
            && scope.contains("mode 1 (best P: λ_max(He(P A)) = 3.508e2")
            && scope.contains("3.25 s")
            && scope.contains("nominal"),
        "{scope}"
    );
    let (_, scope) = pipeline::law::bank::report::report_paragraphs(&case, &base(true));
    assert!(
        scope.contains("is certified over the operating range") && scope.contains("μ = 2.500"),
        "{scope}"
    );
}
