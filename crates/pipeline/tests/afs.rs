//! vehicle-afs (issue 13): the design over the operating range, its certified budget, and the
//! claim the budget makes — a run inside it cannot break the bounds it certifies.

use pipeline::case::simulation::PlantChoice;
use pipeline::case::Case;
use pipeline::law::{design_case, Designed};
use pipeline::plant::{Physics, Plant};
use sim::run::Scenario;
use sim::signal::Signal;

/// The scenario with the driver's steer and the disturbance scaled by `k` (faults kept).
fn scaled(s: &Scenario, k: f64) -> Scenario {
    fn scale(sig: &Signal, k: f64) -> Signal {
        match sig {
            Signal::Sine {
                amplitude,
                frequency_hz,
                on,
                off,
                ramp,
            } => Signal::Sine {
                amplitude: amplitude * k,
                frequency_hz: *frequency_hz,
                on: *on,
                off: *off,
                ramp: *ramp,
            },
            Signal::Trapezoid {
                level,
                start,
                end,
                ramp,
            } => Signal::Trapezoid {
                level: level * k,
                start: *start,
                end: *end,
                ramp: *ramp,
            },
            Signal::Sum { terms } => Signal::Sum {
                terms: terms.iter().map(|t| scale(t, k)).collect(),
            },
            other => panic!("the test scales sines and trapezoids only, not {other:?}"),
        }
    }
    Scenario {
        known_input: s.known_input.iter().map(|x| scale(x, k)).collect(),
        disturbance: s.disturbance.iter().map(|x| scale(x, k)).collect(),
        ..s.clone()
    }
}

#[test]
fn the_range_design_has_authority_and_a_verified_budget() {
    let case = Case::load(Some("vehicle-afs")).unwrap();
    let out = design_case(&case).unwrap();
    let d = &out.design;
    assert!(
        d.certificate.verified,
        "FTC certificate over the whole polytope"
    );
    assert_eq!(d.plant.vertices.len(), 6, "2 rules × 3 speed corners");
    assert_eq!(d.certificate.ftc.vertices, 6 * 2 * 2);
    // authority: a yaw-rate gain of tenths of a radian of steer per rad/s, not the paper's 0.002
    let total: f64 = d.controller.k[0].iter().sum();
    assert!(total < -0.1, "total gain {total}");
    let perf = d.performance.as_ref().unwrap();
    assert!(perf.gamma.is_finite() && perf.peak_gain_sampled <= perf.gamma);
    let b = d.certified_budget.as_ref().unwrap();
    assert!(b.amplitude.verified && b.scale_of_nominal > 0.0);
    // the nominal scenario is outside (its inputs are 4× the budget), a scaled one inside
    let nominal = case.scenario();
    assert!(!b.contains_scenario(&nominal));
    assert!(b.contains_scenario(&scaled(&nominal, 0.99 * b.scale_of_nominal)));
    assert!(!b.contains_scenario(&scaled(&nominal, 1.01 * b.scale_of_nominal)));
}

#[test]
fn a_run_inside_the_budget_keeps_every_certified_bound() {
    // On the T–S plant the budget is a theorem: every trajectory with inputs within it stays in
    // the ellipsoid, hence within |u| ≤ u_max, |β| ≤ β_max and the front-slip bound. On the
    // nonlinear car the fit residual is not covered; we check it too, at the range's corners.
    let base = Case::load(Some("vehicle-afs")).unwrap();
    let out = design_case(&base).unwrap();
    let b = out.design.certified_budget.clone().unwrap();
    let perf = base.performance.clone().unwrap();
    let inside = scaled(&base.scenario(), 0.999 * b.scale_of_nominal);
    assert!(b.contains_scenario(&inside));
    let check = |case: &Case, what: &str| {
        // the base design on this case's plant, with the scenario inside the budget
        let mut case = case.clone();
        case.scenario = Some(inside.clone());
        let designed = Designed {
            plant: Plant::front_end(&case).unwrap(),
            design: out.design.clone(),
        };
        let sim = pipeline::simulate::simulate(&case, &designed).unwrap();
        for run in ["ftc_faults", "ftc_faultfree"] {
            let r = &sim.runs[run];
            let Physics::Vehicle(physics) = &r.physics else {
                panic!("a vehicle run");
            };
            assert!(
                physics.max_beta <= perf.sideslip_max,
                "{what}, {run}: max |β| = {}",
                physics.max_beta
            );
            assert!(
                r.metrics["u"].max <= perf.u_max,
                "{what}, {run}: max |u| = {}",
                r.metrics["u"].max
            );
            assert!(
                physics.max_premise <= b.front_slip_rad * case.tyre.mu_peak / base.tyre.mu_peak
                    || what != "T–S plant",
                "{what}, {run}: max |α_f| = {}",
                physics.max_premise
            );
        }
    };
    let mut ts = base.clone();
    ts.simulation.plant = PlantChoice::Ts;
    check(&ts, "T–S plant");
    for (u, mu) in [(15.0, 0.5), (15.0, 1.0), (30.0, 0.5), (30.0, 1.0)] {
        let mut c = base.clone();
        c.vehicle.speed = u;
        c.tyre.mu_peak = mu;
        check(&c, &format!("nonlinear car at U = {u}, μ = {mu}"));
    }
}

#[test]
fn a_campaign_inside_the_budget_has_no_failure() {
    // every run's inputs within the budget (scale ≤ s*, shifts free), plants over the range
    let mut case = Case::load(Some("vehicle-afs")).unwrap();
    let out = design_case(&case).unwrap();
    let s = out
        .design
        .certified_budget
        .as_ref()
        .unwrap()
        .scale_of_nominal;
    let mut section = case.campaign_section.clone().unwrap();
    let u = |low: f64, high: f64| pipeline::case::campaign::Dist::Uniform { low, high };
    section.steer_scale = u(0.0, 0.999 * s);
    section.disturbance_scale = u(0.0, 0.999 * s);
    case.campaign_section = Some(section);
    let case = case.validated("test").unwrap();
    let out = Designed {
        plant: Plant::front_end(&case).unwrap(),
        design: out.design,
    };
    let c = pipeline::campaign::run_campaign(&case, &out, 24, 7, (0, 1), 0, &pipeline::Silent)
        .unwrap()
        .result;
    assert!(c.records.iter().all(|r| r.inside_budget == Some(true)));
    let counts = pipeline::campaign::budget_counts(&c);
    assert_eq!(counts["inside"]["runs"], 24);
    assert_eq!(counts["failures_inside"], 0, "{counts}");
}

#[test]
fn bad_range_and_performance_sections_are_input_errors_naming_the_key() {
    for (text, key) in [
        (
            "name = \"x\"\n[model.range]\nspeed = [25.0, 30.0]\nmu_peak = [0.5, 1.0]\n",
            "speed",
        ),
        (
            "name = \"x\"\n[model.range]\nspeed = [15.0, 30.0]\nmu_peak = [1.0, 0.5]\n",
            "mu_peak",
        ),
        ("name = \"x\"\n[performance]\nu_max = 0.0\n", "u_max"),
        (
            "name = \"x\"\n[performance]\ngain_range = [0.5, 0.1]\n",
            "gain_range",
        ),
        (
            "name = \"x\"\n[performance]\ninvariance_rates = []\n",
            "invariance_rates",
        ),
        ("name = \"x\"\n[performance]\nsideslip = -1.0\n", "sideslip"),
        (
            "name = \"x\"\n[performance]\nyaw_tracking = 0.0\nsideslip = 0.0\neffort = 0.0\n",
            "every weight",
        ),
        (
            "name = \"x\"\n[performance]\nsteer_amplitude = 0.3\n",
            "steer_amplitude",
        ),
    ] {
        let e = match Case::parse("bad.toml", text) {
            Ok(case) => design_case(&case).err().expect("the design must refuse it"),
            Err(e) => e,
        };
        assert!(e.is_bad_input(), "{key}: {e}");
        assert!(e.to_string().contains(key), "{key}: {e}");
    }
}
