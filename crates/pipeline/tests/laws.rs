//! The physics a simulation reports, the FTC law's decoupling from the faults, the controller's
//! authority, and case files written with every section.

use pipeline::campaign::{ftc_fault_coupling, run_campaign, DECOUPLING_TOLERANCE};
use pipeline::case::Case;
use pipeline::design::loop_authority;
use pipeline::law::LoopRun;
use pipeline::plant::vehicle::SPIN_BETA;
use pipeline::plant::Physics;

#[test]
fn lateral_acceleration_is_the_tyre_forces_over_the_mass_and_stays_below_mu_g() {
    let case = Case::load(Some("vehicle-paper")).unwrap();
    let d = pipeline::law::design_case(&case).unwrap();
    let v = &d.plant.as_vehicle().unwrap().fit.vehicle;
    let out = pipeline::simulate::simulate(&case, &d).unwrap();
    for (name, trace) in &out.traces {
        let Physics::Vehicle(p) = &out.runs[name].physics else {
            panic!("a vehicle run");
        };
        // the other route: (F_f + F_r)/m from the slip angles and the magic formula
        let (b, r) = (trace.column("beta (rad)"), trace.column("r (rad/s)"));
        let (dd, u) = (
            trace.column("known input 1 (rad)"),
            trace.column("u1 (rad)"),
        );
        let forces = (0..b.len())
            .map(|i| {
                let s = v.slip_angles(b[i], r[i], dd[i] + u[i]);
                (2.0 * (v.front.force(s.front) + v.rear.force(s.rear)) / v.params.mass).abs()
            })
            .fold(0.0f64, f64::max);
        assert!(
            (p.max_ay - forces).abs() <= 1e-9 * forces,
            "{name}: {} vs {forces}",
            p.max_ay
        );
        assert!(p.max_ay <= p.mu_g * (1.0 + 1e-12), "{name}: {p:?}");
        assert_eq!(p.spins, p.max_beta > SPIN_BETA);
        assert_eq!(p.leaves_domain, p.max_premise > case.fit.slip_max);
        let max_beta = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert_eq!(p.max_beta, max_beta);
    }
}

#[test]
fn the_ftc_law_is_decoupled_from_the_faults_and_the_data_agree() {
    for name in ["vehicle-paper", "vehicle-redundant"] {
        let mut case = Case::load(Some(name)).unwrap();
        case.campaign.fault_kinds = vec![
            pipeline::case::campaign::FaultKind::Paper,
            pipeline::case::campaign::FaultKind::Bias,
            pipeline::case::campaign::FaultKind::Stuck,
        ];
        let d = pipeline::law::design_case(&case).unwrap();
        let ts = &d.plant.as_vehicle().unwrap().fit.ts.fitted;
        let coupling = ftc_fault_coupling(&d.design, &ts.df);
        assert!(coupling <= DECOUPLING_TOLERANCE, "{name}: {coupling}");
        // the simulations: FTC with faults follows FTC without them (DP45 at rtol 1e-6), while
        // the law without FTC feels them
        let c = run_campaign(&case, &d, 6, 2, (0, 1), 0, &pipeline::Silent)
            .unwrap()
            .result;
        let void = &c.settings.void_criteria;
        assert!(
            void.iter()
                .any(|v| v.criterion == "max_dev_r" && v.law == "ftc_faults"),
            "{void:?}"
        );
        for r in &c.records {
            let dev = r.metric(LoopRun::FTC_FAULTS, "dev_r");
            assert!(dev <= 1e-6, "{name} run {}: {dev}", r.index);
        }
        assert!(
            c.records
                .iter()
                .any(|r| r.metric(LoopRun::NOFTC_FAULTS, "dev_r") > 1e-3),
            "{name}"
        );
        // faults in another direction than D_f's do reach the law: the check can fail
        let other = nalgebra::DMatrix::from_fn(ts.df.nrows(), ts.df.ncols(), |i, j| {
            ts.df[(i, j)] + 0.5 * (i + j + 1) as f64
        });
        assert!(ftc_fault_coupling(&d.design, &other) > 1e-3, "{name}");
    }
}

#[test]
fn a_negligible_gain_is_called_the_open_loop() {
    let case = Case::load(None).unwrap();
    let mut d = pipeline::law::design_case(&case).unwrap().design;
    let a = loop_authority(&d);
    assert!(!a.negligible && a.ratio > 1e-3, "{a:?}");
    // ‖B K C‖ is linear in K: scaling the gains scales the ratio
    for k in d.controller.k.iter_mut() {
        *k *= 1e-10;
    }
    let b = loop_authority(&d);
    assert!(b.negligible, "{b:?}");
    assert!(
        (b.ratio / a.ratio - 1e-10).abs() <= 1e-14,
        "{} {}",
        a.ratio,
        b.ratio
    );
    assert!(pipeline::design::authority_line(&b).contains("the loop is the open loop"));
}

#[test]
fn a_case_written_with_every_section_parses_back_to_the_same_case() {
    for (name, text) in pipeline::case::EMBEDDED {
        let written = pipeline::case::written::with_every_section(name, text).unwrap();
        for section in [
            "[scenario]",
            "[simulation]",
            "[campaign]",
            "[campaign.pass]",
        ] {
            assert!(written.contains(section), "{name}: {section} missing");
        }
        let a = Case::load(Some(name)).unwrap();
        let b = Case::parse("written", &written).unwrap();
        let json = |c: &Case| {
            serde_json::json!({
                "vehicle": c.vehicle, "tyre": c.tyre, "fit": c.fit, "model": c.model,
                "observer": c.observer, "controller": c.controller, "certificate": c.certificate,
                "scenario": c.scenario(), "simulation": c.simulation, "campaign": c.campaign,
            })
        };
        assert_eq!(json(&a), json(&b), "{name}");
        // the plant distributions stay relative to the vehicle in the written file (unless
        // the case's own [campaign] fixes them, as vehicle-afs fixes the load it designs for)
        if a.campaign_section
            .as_ref()
            .is_some_and(|c| c.mass.is_some())
        {
            continue;
        }
        let heavier = if written.contains("mass = 1500.0") {
            written.replacen("mass = 1500.0", "mass = 2000.0", 1)
        } else {
            format!("{written}\n[vehicle]\nmass = 2000.0\n")
        };
        let h = Case::parse("heavier", &heavier).unwrap();
        assert_eq!(
            h.campaign.mass,
            Some(pipeline::case::campaign::Dist::Uniform {
                low: 2000.0 * 14.0 / 15.0,
                high: 2200.0
            }),
            "{name}"
        );
    }
}
