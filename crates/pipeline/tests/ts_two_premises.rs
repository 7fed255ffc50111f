//! A `[ts.sector]` case with two premises (issue 18, item 2: "the 2^p vertices with their
//! memberships"): a pendulum with quadratic damping, φ̈ = −(g/l) sin φ − c (1 + φ̇²) φ̇ + u + d,
//! premises z1 = sinc φ and z2 = φ̇² on |φ| ≤ π/2, |φ̇| ≤ 3. Checked: the proven bounds against
//! the exact ranges [2/π, 1] and [0, 9]; the model as designed and simulated against the
//! equations; the plant's and the runtime's weights against the closed-form product of the
//! premises' grades (at the true and at the estimated premises);
//! the design verified and the FTC law holding the nonlinear pendulum in the region.

use pipeline::case::Case;
mod common;
use pipeline::plant::ts as ts_plant;

const CASE: &str = include_str!("two_premises.toml");

/// The FTC run with faults.
fn ftc_faults(sim: &pipeline::simulate::SimOutcome) -> &sim::run::Trace {
    &sim.traces
        .iter()
        .find(|(n, _)| n == "ftc_faults")
        .unwrap()
        .1
}

#[test]
fn two_premises_give_four_corner_rules_designed_verified_and_simulated() {
    let case = Case::parse("two_premises.toml", CASE).unwrap();
    let front = ts_plant::front_end(&case).unwrap();
    assert_eq!(front.model.r(), 4);
    let sector = front.section.sector_summary.as_ref().unwrap();
    let [(n1, z1), (n2, z2)] = [&sector.premises[0], &sector.premises[1]];
    assert_eq!((n1.as_str(), n2.as_str()), ("z1", "z2"));
    let two_over_pi = 2.0 / std::f64::consts::PI;
    // sound (the enclosure holds the range) and tight (to rounding)
    assert!(
        z1[0] <= two_over_pi && z1[0] > two_over_pi - 1e-12 && z1[1] >= 1.0 && z1[1] < 1.0 + 1e-12,
        "{z1:?}"
    );
    assert!(
        z2[0] <= 0.0 && z2[0] > -1e-12 && z2[1] >= 9.0 && z2[1] < 9.0 + 1e-9,
        "{z2:?}"
    );
    assert!(sector.assembled_error < 1e-12, "{}", sector.assembled_error);
    // rule c at the corner (z1 at bit 0, z2 at bit 1): A_c[2][1] = −c (1 + z2), A_c[2][0] = −g z1
    for c in 0..4 {
        let a = &front.section.a[c];
        let (zz1, zz2) = (
            if c & 1 == 1 { z1[1] } else { z1[0] },
            if c & 2 == 2 { z2[1] } else { z2[0] },
        );
        assert!((a[1][0] + 9.81 * zz1).abs() < 1e-9, "rule {c}: {a:?}");
        assert!(
            (a[1][1] + 0.5 * (1.0 + zz2)).abs() < 1e-9,
            "rule {c}: {a:?}"
        );
    }

    let d = pipeline::law::design_case(&case).unwrap();
    assert!(
        d.design.certificate.verified,
        "the FTC certificate is not verified"
    );
    let sim = pipeline::simulate::simulate(&case, &d).unwrap();
    let trace = ftc_faults(&sim);
    let (p1, p2) = (trace.column("premise true"), trace.column("premise 2 true"));
    let (phi, phidot) = (trace.column("phi (rad)"), trace.column("phidot (rad/s)"));
    let mus: Vec<Vec<f64>> = (1..=4)
        .map(|c| trace.column(&format!("mu{c} true")))
        .collect();
    // the runtime's weights (observer and controller) at its estimated premises
    let (e1, e2) = (trace.column("premise est"), trace.column("premise 2 est"));
    let mu_est: Vec<Vec<f64>> = (1..=4)
        .map(|c| trace.column(&format!("mu{c} est")))
        .collect();
    let product = |a: f64, b: f64| {
        let g1 = ((a - z1[0]) / (z1[1] - z1[0])).clamp(0.0, 1.0);
        let g2 = ((b - z2[0]) / (z2[1] - z2[0])).clamp(0.0, 1.0);
        [
            (1.0 - g1) * (1.0 - g2),
            g1 * (1.0 - g2),
            (1.0 - g1) * g2,
            g1 * g2,
        ]
    };
    let (xhat, xhat_dot) = (
        trace.column("phi (rad) est"),
        trace.column("phidot (rad/s) est"),
    );
    for i in (0..e1.len()).step_by(7) {
        let sinc = if xhat[i] == 0.0 {
            1.0
        } else {
            xhat[i].sin() / xhat[i]
        };
        assert!((e1[i] - sinc).abs() < 1e-12 && (e2[i] - xhat_dot[i] * xhat_dot[i]).abs() < 1e-12);
        let closed = product(e1[i], e2[i]);
        for c in 0..4 {
            assert!(
                (mu_est[c][i] - closed[c]).abs() < 1e-12,
                "sample {i} rule {c} (runtime)"
            );
        }
    }
    for i in (0..p1.len()).step_by(7) {
        // the premises are the expressions of the true state, the weights their grades' product
        assert!(
            (p1[i]
                - if phi[i] == 0.0 {
                    1.0
                } else {
                    phi[i].sin() / phi[i]
                })
            .abs()
                < 1e-12
        );
        assert!((p2[i] - phidot[i] * phidot[i]).abs() < 1e-12);
        let g1 = ((p1[i] - z1[0]) / (z1[1] - z1[0])).clamp(0.0, 1.0);
        let g2 = ((p2[i] - z2[0]) / (z2[1] - z2[0])).clamp(0.0, 1.0);
        let closed = [
            (1.0 - g1) * (1.0 - g2),
            g1 * (1.0 - g2),
            (1.0 - g1) * g2,
            g1 * g2,
        ];
        for c in 0..4 {
            assert!((mus[c][i] - closed[c]).abs() < 1e-12, "sample {i} rule {c}");
        }
    }
    let ftc = common::ts_run(&sim, "ftc_faults");
    assert!(!ftc.leaves_domain, "the FTC run leaves the region");
    let x0 = 0.4;
    assert!(
        ftc.final_abs_state.iter().all(|v| *v < 0.05 * x0),
        "the FTC law does not hold the pendulum: |x(T)| = {:?}",
        ftc.final_abs_state
    );
}

#[test]
fn the_premises_keys_are_checked() {
    let both = CASE.replace(
        "premises = [",
        "premise = { name = \"z\", expr = \"sinc(phi)\" }\npremises = [",
    );
    let e = Case::parse("c.toml", &both).unwrap_err().to_string();
    assert!(
        e.contains("[ts.sector] premise") && e.contains("not both"),
        "{e}"
    );
    let mixed = CASE.replace(
        "{ name = \"z2\", expr = \"phidot^2\" }",
        "{ name = \"z2\", expr = \"phidot^2\", measured = true }",
    );
    let e = Case::parse("c.toml", &mixed).unwrap_err().to_string();
    assert!(
        e.contains("[ts.sector] premises") && e.contains("measured"),
        "{e}"
    );
    let none = CASE.replace(
        "premises = [{ name = \"z1\", expr = \"sinc(phi)\" }, { name = \"z2\", expr = \"phidot^2\" }]",
        "",
    );
    let e = Case::parse("c.toml", &none).unwrap_err().to_string();
    assert!(e.contains("needs premise"), "{e}");
}

/// Both premises measured (a second, fault-free rate sensor; METHOD.md §6a): the observer and
/// the controller read the premises' states from the sensors, so their grid weights are the
/// plant's to rounding along the whole faulty run.
#[test]
fn measured_premises_give_the_plants_weights_to_the_runtime() {
    let text = CASE
        .replace("C = [[1.0, 0.0], [0.0, 1.0]]", "C = [[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]]")
        .replace("Df = [[0.0], [1.0]]", "Df = [[0.0], [0.0], [1.0]]")
        .replace(
            "sensors = [{ name = \"angle sensor\", unit = \"rad\" }, { name = \"rate sensor\", unit = \"rad/s\" }]",
            "sensors = [{ name = \"angle\" }, { name = \"rate\" }, { name = \"rate 2\" }]",
        )
        .replace("expr = \"sinc(phi)\" }", "expr = \"sinc(phi)\", measured = true }")
        .replace("expr = \"phidot^2\" }", "expr = \"phidot^2\", measured = true }");
    let case = Case::parse("measured.toml", &text).unwrap();
    let d = pipeline::law::design_case(&case).unwrap();
    assert!(d.design.measured_premise.is_some() && d.design.certificate.verified);
    let sim = pipeline::simulate::simulate(&case, &d).unwrap();
    let trace = ftc_faults(&sim);
    for c in 1..=4 {
        let (t, e) = (
            trace.column(&format!("mu{c} true")),
            trace.column(&format!("mu{c} est")),
        );
        let worst = t
            .iter()
            .zip(&e)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-12, "rule {c}: |μ − μ̂| up to {worst:e}");
    }
}
