//! `[ts]` cases (issue 18, item 0) and the embedded `pendulum-ts` (item 4): bad sections are
//! input errors naming the key; the pendulum's matrices follow from its equations; its design
//! is verified, and the law designed on the T–S model stabilises the nonlinear equations.

use pipeline::case::Case;
mod common;
use pipeline::plant::ts as ts_plant;

fn pendulum_text() -> &'static str {
    pipeline::case::EMBEDDED_TS
        .iter()
        .find(|(n, _)| *n == "pendulum-ts")
        .unwrap()
        .1
}

/// The error of parsing `text` (an input error), as text.
fn input_error(text: &str) -> String {
    match Case::parse("c.toml", text) {
        Err(e) => {
            assert!(e.is_bad_input(), "not an input error: {e}");
            e.to_string()
        }
        Ok(_) => panic!("accepted:\n{text}"),
    }
}

/// The pendulum case with one line replaced (the line must exist).
fn edited(from: &str, to: &str) -> String {
    let text = pendulum_text();
    assert!(text.contains(from), "no '{from}' in the case");
    text.replacen(from, to, 1)
}

#[test]
fn bad_ts_sections_are_input_errors_naming_the_key() {
    // a row of A_2 with three entries
    let e = input_error(&edited(
        "[[0.0, 1.0], [9.360020694301822, 0.0]]",
        "[[0.0, 1.0, 0.0], [9.360020694301822, 0.0]]",
    ));
    assert!(
        e.contains("[ts] A[2]") && e.contains("row 2 has 2 entries, row 1 has 3"),
        "{e}"
    );
    // A_2 of the wrong size against A_1
    let e = input_error(&edited(
        "[[0.0, 1.0], [9.360020694301822, 0.0]]",
        "[[0.0, 1.0, 0.0], [9.36, 0.0, 0.0], [0.0, 0.0, 1.0]]",
    ));
    assert!(
        e.contains("[ts] model") && e.contains("A_2 is 3×3, expected 2×2"),
        "{e}"
    );
    // C with a column too many
    let e = input_error(&edited(
        "C = [[1.0, 0.0], [0.0, 1.0]]",
        "C = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]",
    ));
    assert!(e.contains("C is 2×3"), "{e}");
    // a non-finite entry
    let e = input_error(&edited("Bd = [[0.0], [1.0]]", "Bd = [[0.0], [nan]]"));
    assert!(e.contains("[ts] Bd") && e.contains("entry (2, 1)"), "{e}");
    // one membership for two rules
    let e = input_error(&edited(
        "  { kind = \"sector\", lo = 0.0, hi = 1.5707963267948966, upper = true },\n",
        "",
    ));
    assert!(
        e.contains("[ts] memberships") && e.contains("1 memberships for the 2 rules"),
        "{e}"
    );
    // memberships with a gap: nothing fires between 0.6 and 0.7
    let e = input_error(&edited(
        "  { kind = \"sector\", lo = 0.0, hi = 1.5707963267948966, upper = false },\n  { kind = \"sector\", lo = 0.0, hi = 1.5707963267948966, upper = true },",
        "  { kind = \"triangular\", a = -0.6, b = 0.0, c = 0.6 },\n  { kind = \"trapezoidal\", a = 0.7, b = 0.8, c = 2.0, d = 2.1 },",
    ));
    assert!(
        e.contains("[ts] memberships") && e.contains("do not cover the premise domain"),
        "{e}"
    );
    // the premise a state that does not exist
    let e = input_error(&edited("state = 1, abs = true", "state = 3, abs = true"));
    assert!(
        e.contains("[ts] premise.state") && e.contains("3 is out of range: the states are 1 to 2"),
        "{e}"
    );
    // an empty or reversed domain, and a negative domain for |θ|
    let e = input_error(&edited(
        "domain = [0.0, 1.53588974175501]",
        "domain = [1.0, 0.5]",
    ));
    assert!(e.contains("[ts] premise.domain"), "{e}");
    let e = input_error(&edited(
        "domain = [0.0, 1.53588974175501]",
        "domain = [-1.0, 1.0]",
    ));
    assert!(
        e.contains("[ts] premise.domain") && e.contains("never negative"),
        "{e}"
    );
    // a sensor name list that does not match C
    let e = input_error(&edited(
        "sensors = [{ name = \"angle encoder\", unit = \"rad\" }, ",
        "sensors = [",
    ));
    assert!(
        e.contains("[ts] C") && e.contains("2 rows for the 1 sensors"),
        "{e}"
    );
    // D_f without full column rank
    let e = input_error(&edited("Df = [[0.0], [1.0]]", "Df = [[0.0], [0.0]]"));
    assert!(e.contains("D_f") && e.contains("full column rank"), "{e}");
    // an unknown key in [ts]
    let e = input_error(&edited("source = ", "sourc = "));
    assert!(e.contains("sourc"), "{e}");
    // the vehicle's sections beside [ts]
    let e = input_error(&format!("{}\n[vehicle]\nmass = 1500.0\n", pendulum_text()));
    assert!(e.contains("[vehicle] does not apply to a [ts] case"), "{e}");
    // a nonlinear plant for a [ts] case without equations
    let start = pendulum_text().find("[ts.equations]").unwrap();
    let end = pendulum_text()[start..].find("\n]\n").unwrap() + start + 3;
    let without = format!("{}{}", &pendulum_text()[..start], &pendulum_text()[end..]);
    let e = input_error(&without);
    assert!(e.contains("[simulation] plant = \"nonlinear\""), "{e}");
    // a [ts] case without its scenario
    let cut = pendulum_text().find("[scenario]").unwrap();
    let e = input_error(&pendulum_text()[..cut]);
    assert!(
        e.contains("[scenario]") && e.contains("needs its own scenario"),
        "{e}"
    );
    // [ts.equations]: an unknown name, one expression too few, a division by zero at the
    // operating point, a parameter named like a state
    let e = input_error(&edited("+ d_theta\"", "+ d_thta\""));
    assert!(
        e.contains("[ts.equations] dx[2]") && e.contains("unknown symbol 'd_thta'"),
        "{e}"
    );
    let e = input_error(&edited("  \"omega\",\n", ""));
    assert!(
        e.contains("[ts.equations] dx") && e.contains("1 expressions for the 2 states"),
        "{e}"
    );
    let e = input_error(&edited("  \"omega\",", "  \"omega/theta\","));
    assert!(
        e.contains("[ts.equations] dx[1]") && e.contains("not finite at the operating point"),
        "{e}"
    );
    let e = input_error(&edited("g = 9.8,", "g = 9.8, theta = 1.0,"));
    assert!(e.contains("'theta' names two things"), "{e}");
    // a bad campaign setting
    let e = input_error(&edited("perturbation = 0.1 ", "perturbation = 1.5 "));
    assert!(e.contains("[ts] campaign.perturbation"), "{e}");
}

/// The vehicle's front end (the tyre fit every vehicle stage starts with) refuses a `[ts]` case:
/// without the guard it designed the default car under the case's name. The one pipeline
/// chooses the `[ts]` plant for it (`Plant::front_end`).
#[test]
fn the_vehicle_stages_refuse_a_ts_case_instead_of_designing_the_default_car() {
    let case = Case::load(Some("pendulum-ts")).unwrap();
    assert!(pipeline::plant::Plant::front_end(&case)
        .unwrap()
        .as_ts()
        .is_some());
    for e in [
        pipeline::plant::vehicle::fit::run_fit(&case).err().unwrap(),
        pipeline::plant::vehicle::front_end(&case).err().unwrap(),
    ] {
        assert!(e.is_bad_input(), "{e}");
        assert!(e.to_string().contains("nothing to fit"), "{e}");
    }
}

#[test]
fn a_model_json_given_as_a_case_says_what_it_is() {
    let e = input_error(r#"{"A": [[[0.0, 1.0], [-1.0, -1.0]]], "B": [[[0.0], [1.0]]]}"#);
    assert!(
        e.contains("looks like JSON") && e.contains("[ts] section") && e.contains("c.toml"),
        "{e}"
    );
}

#[test]
fn a_scenario_that_does_not_fit_the_model_is_an_input_error() {
    let case = Case::parse("c.toml", &edited("x0 = [0.5, 0.0]", "x0 = [0.5, 0.0, 0.1]")).unwrap();
    let d = pipeline::law::design_case(&case).unwrap();
    let e = pipeline::simulate::simulate(&case, &d)
        .err()
        .expect("x0 of 3 values for 2 states");
    assert!(
        e.is_bad_input() && e.to_string().contains("x0 needs 2"),
        "{e}"
    );
}

/// θ̈ of the pendulum on a cart (Tanaka & Wang 2001; Wang, Tanaka & Griffin 1996).
fn theta_ddot(theta: f64, omega: f64, u: f64) -> f64 {
    let (g, m, big_m, l) = (9.8, 2.0, 8.0, 0.5);
    let a = 1.0 / (m + big_m);
    (g * theta.sin() - a * m * l * omega * omega * (2.0 * theta).sin() / 2.0 - a * theta.cos() * u)
        / (4.0 * l / 3.0 - a * m * l * theta.cos().powi(2))
}

#[test]
fn the_pendulum_matrices_follow_from_its_equations() {
    let case = Case::load(Some("pendulum-ts")).unwrap();
    let front = ts_plant::front_end(&case).unwrap();
    let m = &front.model;
    // Rule 1 is the linearisation at the upright position: central differences of θ̈
    let h = 1e-6;
    let d_theta = (theta_ddot(h, 0.0, 0.0) - theta_ddot(-h, 0.0, 0.0)) / (2.0 * h);
    let d_u = (theta_ddot(0.0, 0.0, h) - theta_ddot(0.0, 0.0, -h)) / (2.0 * h);
    assert!(
        (m.a[0][(1, 0)] - d_theta).abs() < 1e-6,
        "{} {d_theta}",
        m.a[0][(1, 0)]
    );
    assert!(
        (m.b[0][(1, 0)] - d_u).abs() < 1e-8,
        "{} {d_u}",
        m.b[0][(1, 0)]
    );
    // Rule 2 is the quasi-LPV form θ̈ = [g (sin θ/θ) θ − a cos θ u] / (4l/3 − a m l cos²θ) (ω
    // term dropped) with sin θ/θ at θ = π/2 and cos θ at 88° (β = cos 88°), as Tanaka & Wang
    // build it
    let (g, a, ml, l) = (9.8, 0.1, 1.0, 0.5);
    let beta = 88f64.to_radians().cos();
    let den = 4.0 * l / 3.0 - a * ml * beta * beta;
    let s = std::f64::consts::FRAC_PI_2.sin() / std::f64::consts::FRAC_PI_2;
    assert!(
        (m.a[1][(1, 0)] - g * s / den).abs() < 1e-12,
        "{}",
        m.a[1][(1, 0)]
    );
    assert!(
        (m.b[1][(1, 0)] + a * beta / den).abs() < 1e-15,
        "{}",
        m.b[1][(1, 0)]
    );
    // both rules: θ̇ = ω
    for ai in &m.a {
        assert_eq!((ai[(0, 0)], ai[(0, 1)], ai[(1, 1)]), (0.0, 1.0, 0.0));
    }
    // the memberships are Liu's triangles on [−π/2, π/2]: μ_1 = 1 − 2|θ|/π
    for theta in [-1.5f64, -0.7, 0.0, 0.3, 1.2] {
        let mu = m.rules.weights(theta.abs()).unwrap();
        let mu1 = 1.0 - 2.0 * theta.abs() / std::f64::consts::PI;
        assert!((mu[0] - mu1).abs() < 1e-14 && (mu[1] - (1.0 - mu1)).abs() < 1e-14);
    }
}

#[test]
fn the_pendulum_design_is_verified_and_its_law_holds_the_nonlinear_pendulum() {
    let case = Case::load(Some("pendulum-ts")).unwrap();
    let d = pipeline::law::design_case(&case).unwrap();
    assert!(
        d.design.certificate.verified,
        "{}",
        pipeline::design::summary(&d.design)
    );
    // the structure the case relies on: the encoder is a fault-free combination and every
    // rule is observable from it
    assert_eq!(d.design.structure.fault_free_combinations.nrows(), 1);
    assert!(d.design.structure.rules.iter().all(|r| r.observable));
    assert!(d.design.structure.estimate_uses_sensors);
    // verify re-checks the stored gains to the same verdict
    let cert = pipeline::design::verify(&d.design).unwrap();
    assert!(cert.verified && (cert.eta - d.design.certificate.ftc.eta).abs() < 1e-3 * cert.eta);
    // The PDC gains K_k (u = Σ μ_k K_k y with C = I, y the true state: no fault, no
    // estimate) applied to the NONLINEAR pendulum, integrated here by plain RK4: from 29° at
    // rest the pendulum returns upright. This checks the T–S model against the equations it
    // stands for, independently of the simulator.
    let k = &d.design.controller.k;
    let rules = &d.plant.as_ts().unwrap().model.rules;
    let law = |x: [f64; 2]| {
        let mu = rules.weights(x[0].abs()).unwrap();
        (0..k.len())
            .map(|j| mu[j] * (k[j][(0, 0)] * x[0] + k[j][(0, 1)] * x[1]))
            .sum::<f64>()
    };
    let f = |x: [f64; 2]| [x[1], theta_ddot(x[0], x[1], law(x))];
    let mut x = [0.5, 0.0];
    let h = 1e-4;
    let mut max_theta = 0.0f64;
    for _ in 0..60_000 {
        let k1 = f(x);
        let k2 = f([x[0] + h / 2.0 * k1[0], x[1] + h / 2.0 * k1[1]]);
        let k3 = f([x[0] + h / 2.0 * k2[0], x[1] + h / 2.0 * k2[1]]);
        let k4 = f([x[0] + h * k3[0], x[1] + h * k3[1]]);
        for i in 0..2 {
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        max_theta = max_theta.max(x[0].abs());
    }
    assert!(max_theta <= 0.5 + 1e-9, "overshoots to {max_theta}");
    assert!(x[0].abs() < 1e-3 && x[1].abs() < 1e-2, "after 6 s: {x:?}");
}

#[test]
fn the_published_pdc_conditions_of_the_pendulum_are_feasible() {
    // Tanaka & Wang's stabilisation conditions for the 2-rule pendulum (state feedback,
    // PDC, common P — the three LMIs of Liu's chap12_5LMI.m) are feasible: the book and the
    // 1996 paper design PDC gains from them. Our controller synthesis on the same matrices with
    // C = I (state feedback) and the Tuan relaxation of the same double sum finds a verified
    // answer.
    let case = Case::load(Some("pendulum-ts")).unwrap();
    let front = ts_plant::front_end(&case).unwrap();
    let m = &front.model;
    let model = pipeline::matrices::model_file::ModelFile {
        a: m.a.clone(),
        b: Some(m.b.clone()),
        c: Some(nalgebra::DMatrix::identity(2, 2)),
        bd: None,
        cz: None,
        df: None,
    };
    for relaxation in ["tuan", "all-pairs"] {
        let opts = synth::controller::ControllerOptions {
            relaxation: pipeline::matrices::synth::parse_relaxation(relaxation).unwrap(),
            decay: 0.0,
            ..Default::default()
        };
        let out = pipeline::matrices::synth::controller(&model, "pendulum", &opts).unwrap();
        assert!(out.feasible, "{relaxation}: {:?}", out.message);
        // every rule's closed loop A_i + B_i K_i is Hurwitz
        for (ai, (bi, ki)) in m.a.iter().zip(m.b.iter().zip(&out.k)) {
            let kk = nalgebra::DMatrix::from_row_slice(1, 2, &[ki[0][0], ki[0][1]]);
            let acl = ai + bi * kk;
            let abscissa = tsmodel::linalg::spectral_abscissa(&acl).unwrap();
            assert!(abscissa < 0.0, "{relaxation}: {abscissa}");
        }
    }
}

#[test]
fn the_pendulum_equations_plant_is_the_equation_of_the_test() {
    // the plant compiled from [ts.equations] evaluates the same θ̈ as the equation written here
    use sim::run::Plant;
    let case = Case::load(Some("pendulum-ts")).unwrap();
    let front = ts_plant::front_end(&case).unwrap();
    let eq = front.equations.as_ref().expect("the case has equations");
    let mut dx = [0.0; 2];
    for (theta, omega, u, d) in [
        (0.3, -0.5, 20.0, 0.0),
        (-1.2, 2.0, -50.0, 0.7),
        (0.0, 0.0, 1.0, 0.0),
    ] {
        eq.derivative(&[theta, omega], &[u], &[d], &mut dx);
        assert_eq!(dx[0], omega);
        let want = theta_ddot(theta, omega, u) + d;
        assert!(
            (dx[1] - want).abs() <= 1e-12 * want.abs().max(1.0),
            "{} {want}",
            dx[1]
        );
    }
    // the report's statement of how far the T–S model is from the equations
    let m = ts_plant::report::equation_mismatch(&front).unwrap();
    assert!(m.contains("max |ẋ_eq − ẋ_TS|"), "{m}");
}

#[test]
fn the_pendulum_runs_end_to_end_on_its_equations() {
    let case = Case::load(Some("pendulum-ts")).unwrap();
    let d = pipeline::law::design_case(&case).unwrap();
    let sim = pipeline::simulate::simulate(&case, &d).unwrap();
    let ftc = common::ts_run(&sim, "ftc_faults");
    let noftc = common::ts_run(&sim, "noftc_faults");
    // FTC with the gyro fault returns upright and stays in the validity domain; the fault-free
    // FTC run is the same to integration accuracy (the FTC law is decoupled from the fault)
    assert!(
        !ftc.leaves_domain && ftc.final_abs_state[0] < 1e-3,
        "{ftc:?}"
    );
    let free = common::ts_run(&sim, "ftc_faultfree");
    assert!((ftc.final_abs_state[0] - free.final_abs_state[0]).abs() < 1e-6);
    // without FTC the biased gyro leaves an offset in θ (u = K y reads the bias)
    assert!(
        noftc.final_abs_state[0] > 100.0 * ftc.final_abs_state[0],
        "{noftc:?}"
    );
    // the open loop falls and leaves the domain
    assert!(common::ts_run(&sim, "open_loop").leaves_domain);
    // the trace columns carry the case's names and units
    let cols = &sim.traces[0].1.columns;
    for c in [
        "theta (rad)",
        "omega (rad/s) est",
        "u1 (N)",
        "f1",
        "d1 (rad/s²)",
    ] {
        assert!(cols.iter().any(|x| x == c), "{c} not in {cols:?}");
    }
}

fn sector_text() -> &'static str {
    pipeline::case::EMBEDDED_TS
        .iter()
        .find(|(n, _)| *n == "pendulum-sector")
        .unwrap()
        .1
}

/// The sector case with one piece of text replaced (it must exist).
fn sector_edited(from: &str, to: &str) -> String {
    let text = sector_text();
    assert!(text.contains(from), "no '{from}' in the case");
    text.replacen(from, to, 1)
}

#[test]
fn the_sector_pendulum_model_is_derived_exact_and_proven() {
    // issue 18 item 2: A, B, memberships and the premise's domain come from the equations;
    // sinc on [−π/2, π/2] is [2/π, 1], so the rules are −(g/l)·2/π and −g/l
    let case = Case::load(Some("pendulum-sector")).unwrap();
    let ts = case.ts.as_ref().unwrap();
    let s = ts.sector_summary.as_ref().expect("derived");
    let two_over_pi = 2.0 / std::f64::consts::PI;
    assert!(s.premise_bounds[0] <= two_over_pi && s.premise_bounds[0] > two_over_pi - 1e-13);
    assert_eq!(s.premise_bounds[1], 1.0);
    assert!(s.rewrite_error <= 1e-12 && s.affine_error <= 1e-12, "{s:?}");
    let model = ts.model("t").unwrap();
    assert!((model.a[0][(1, 0)] + 9.81 * s.premise_bounds[0]).abs() < 1e-12);
    assert!((model.a[1][(1, 0)] + 9.81).abs() < 1e-12);
    assert!((model.b[0][(1, 0)] - 1.0).abs() < 1e-15);
    // the membership-rate bound: ż = sinc′(φ) φ̇, |sinc′| ≤ 4/π² on the region, |φ̇| ≤ 6
    let exact = 4.0 / std::f64::consts::PI.powi(2) * 6.0 / (1.0 - two_over_pi);
    let phi = *s.membership_rate_bound.as_ref().unwrap();
    assert!(phi >= exact && phi < 1.05 * exact, "{phi} vs {exact}");
    // the design is verified and its runs on the nonlinear equations hold
    let d = pipeline::law::design_case(&case).unwrap();
    assert!(d.design.certificate.verified);
    let sim = pipeline::simulate::simulate(&case, &d).unwrap();
    let ftc = common::ts_run(&sim, "ftc_faults");
    assert!(
        !ftc.leaves_domain && ftc.final_abs_state[0] < 1e-2,
        "{ftc:?}"
    );
}

#[test]
fn bad_sector_sections_are_input_errors_naming_the_reason() {
    let sector = "[ts.sector]";
    // matrices written beside the construction
    let e = input_error(&sector_edited(
        "Df = [[0.0], [1.0]]",
        "Df = [[0.0], [1.0]]\nA = [[[0.0, 1.0], [-9.81, -0.5]]]",
    ));
    assert!(e.contains(sector) && e.contains("not both"), "{e}");
    // an unknown symbol in A(z)
    let e = input_error(&sector_edited(
        "[\"-(g/l)*z\", \"-c\"]",
        "[\"-(g/l)*q\", \"-c\"]",
    ));
    assert!(e.contains(sector) && e.contains("'q'"), "{e}");
    // a state in A(z): entries may use the premise and parameters only
    let e = input_error(&sector_edited(
        "[\"-(g/l)*z\", \"-c\"]",
        "[\"-(g/l)*sinc(phi)\", \"-c\"]",
    ));
    assert!(e.contains("A[1][0]") && e.contains("'phi'"), "{e}");
    // a wrong rewriting: A(z) x ≠ f
    let e = input_error(&sector_edited(
        "[\"-(g/l)*z\", \"-c\"]",
        "[\"-(g/l)*z\", \"-2*c\"]",
    ));
    assert!(e.contains("differs from [ts.equations]"), "{e}");
    // not affine in the premise: with z = sqrt(sinc φ), −(g/l) z² is exact but not affine
    let e = input_error(
        &sector_edited("expr = \"sinc(phi)\"", "expr = \"sqrt(sinc(phi))\"").replacen(
            "\"-(g/l)*z\"",
            "\"-(g/l)*z^2\"",
            1,
        ),
    );
    assert!(e.contains("not affine in z"), "{e}");
    // 0/0 at the equilibrium
    let e = input_error(&sector_edited(
        "expr = \"sinc(phi)\"",
        "expr = \"sin(phi)/phi\"",
    ));
    assert!(e.contains("premise z") && e.contains("sinc"), "{e}");
    // a premise unbounded on the region
    let e = input_error(&sector_edited(
        "expr = \"sinc(phi)\"",
        "expr = \"1/(1 - phi)\"",
    ));
    assert!(e.contains("unbounded"), "{e}");
    // a region that excludes the equilibrium
    let e = input_error(&sector_edited("[-6.0, 6.0]]", "[0.5, 6.0]]"));
    assert!(e.contains("excludes the equilibrium phidot = 0"), "{e}");
    // no equations to check against
    let start = sector_text().find("[ts.equations]").unwrap();
    let end = sector_text().find("[ts.sector]").unwrap();
    let text = format!("{}{}", &sector_text()[..start], &sector_text()[end..])
        .replace("plant = \"nonlinear\"", "");
    let e = input_error(&text);
    assert!(e.contains("needs [ts.equations]"), "{e}");
    // a premise expression written by hand
    let e = input_error(&edited(
        "premise = { name = \"|theta|\", state = 1, abs = true,",
        "premise = { name = \"|theta|\", expr = \"abs(theta)\", state = 1, abs = true,",
    ));
    assert!(
        e.contains("premise.expr") && e.contains("[ts.sector]"),
        "{e}"
    );
}

#[test]
fn a_run_leaving_the_sector_region_in_any_state_is_flagged() {
    let case = Case::load(Some("pendulum-sector")).unwrap();
    let section = case.ts.as_ref().unwrap();
    // the region is |φ| ≤ π/2, |φ̇| ≤ 6: inside, then φ̇ beyond 6 while φ stays inside
    let inside = vec![vec![0.4, 0.1, -0.2], vec![0.0, 5.9, -5.9]];
    assert!(!ts_plant::leaves_region(section, &inside));
    let fast = vec![vec![0.4, 0.1, -0.2], vec![0.0, 6.1, -5.9]];
    assert!(ts_plant::leaves_region(section, &fast));
    // a case without [ts.sector] has only its premise's domain
    let plain = Case::load(Some("pendulum-ts")).unwrap();
    assert!(!ts_plant::leaves_region(plain.ts.as_ref().unwrap(), &fast));
}

// ----- three-tank: T–S rules by linearisation (METHOD.md §11b), Sim3Tanks' configuration -----

fn tank_text() -> &'static str {
    pipeline::case::EMBEDDED_TS
        .iter()
        .find(|(n, _)| *n == "three-tank")
        .unwrap()
        .1
}

fn tank_edited(from: &str, to: &str) -> String {
    let text = tank_text();
    assert!(text.contains(from), "no '{from}' in the case");
    text.replacen(from, to, 1)
}

/// Sim3Tanks' default constants (`defaultPhysicalParam.m`: r_t = 5 cm, r_p = 0.6 cm,
/// g = 981 cm/s², correction term 1): `β = π r_p² √(2g)`, `Sc = π r_t²`.
const BETA: f64 = std::f64::consts::PI * 0.36 * 44.294469180700204; // √1962
const SC: f64 = std::f64::consts::PI * 25.0;

/// The benchmark's equations in absolute levels, written here from its mass balance
/// (`sysDynamicModel.m`, `sysFlowRates.m`; valves Kp1, Kp2, K13, K23, K3 open).
fn tanks(h: [f64; 3], qp: [f64; 2], leak: f64) -> [f64; 3] {
    let flow = |dh: f64| BETA * dh.signum() * dh.abs().sqrt();
    let (q13, q23, q3) = (flow(h[0] - h[2]), flow(h[1] - h[2]), BETA * h[2].sqrt());
    [
        (qp[0] - q13) / SC,
        (qp[1] - q23) / SC,
        (q13 + q23 - q3 + leak) / SC,
    ]
}

#[test]
fn the_three_tank_case_is_the_benchmark_at_its_own_operating_point() {
    assert!((BETA - 50.0958644).abs() < 1e-6, "β = {BETA}");
    assert!((1962.0f64.sqrt() - 44.294469180700204).abs() < 1e-12);
    // the benchmark's operating-point relations (getLinearModel.m): x3 = 0.8 x1,
    // Qp = β √(x1/5); at x1 = 20 cm: h = (20, 20, 16), Qp = 2β, an equilibrium of its equations
    let (h1, qp) = (20.0, BETA * (20.0f64 / 5.0).sqrt());
    let h = [h1, h1, 0.8 * h1];
    assert!(tanks(h, [qp, qp], 0.0).iter().all(|v| v.abs() < 1e-13));
    // the case's [ts.equations] (deviations) equal the benchmark's equations on the region
    let case = Case::load(Some("three-tank")).unwrap();
    let front = ts_plant::front_end(&case).unwrap();
    let plant = front.equations.as_ref().unwrap();
    use sim::run::Plant as _;
    let mut worst = 0.0f64;
    for k in 0..500 {
        let s = |i: u64| (sim::random::splitmix64(k * 7 + i) >> 11) as f64 / (1u64 << 53) as f64;
        let x = [3.0 * s(1) - 1.5, 3.0 * s(2) - 1.5, 3.0 * s(3) - 1.5];
        let u = [40.0 * s(4) - 20.0, 40.0 * s(5) - 20.0];
        let d = [20.0 * s(6) - 10.0];
        let mut dx = [0.0; 3];
        plant.derivative(&x, &u, &d, &mut dx);
        let want = tanks(
            [h[0] + x[0], h[1] + x[1], h[2] + x[2]],
            [qp + u[0], qp + u[1]],
            d[0],
        );
        for i in 0..3 {
            worst = worst.max((dx[i] - want[i]).abs());
        }
    }
    assert!(
        worst < 1e-13,
        "case equations differ from the benchmark's by {worst}"
    );
    // rule 2 (at the operating point) is the benchmark's own linear model (getLinearModel.m):
    // A = β/(2 Sc) [a11 0 −a11; 0 a22 −a22; −a11 −a22 a33], a11 = a22 = −1/√(x1 − x3),
    // a33 = −1/√x3 + a11 + a22, B = I/Sc (pump flows in cm³/s, not normalised by Qmax)
    let a11 = -1.0 / 4.0f64.sqrt();
    let a33 = -1.0 / 16.0f64.sqrt() + 2.0 * a11;
    let k = BETA / (2.0 * SC);
    let want = nalgebra::DMatrix::from_row_slice(
        3,
        3,
        &[a11, 0.0, -a11, 0.0, a11, -a11, -a11, -a11, a33].map(|v| k * v),
    );
    let m = &front.model;
    assert!((&m.a[1] - &want).amax() < 1e-12, "A_2 = {}", m.a[1]);
    let b = nalgebra::DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]) / SC;
    assert!((&m.b[1] - &b).amax() < 1e-15);
    // rules 1 and 3 pass through the equations at their points (Teixeira–Żak): A_k x_k = f(x_k, 0)
    let points = &case
        .ts
        .as_ref()
        .unwrap()
        .linearization
        .as_ref()
        .unwrap()
        .points;
    for k in [0, 2] {
        let x = nalgebra::DVector::from_column_slice(&points[k]);
        let mut f = [0.0; 3];
        plant.derivative(&points[k], &[0.0, 0.0], &[0.0], &mut f);
        let ax = &m.a[k] * &x;
        for i in 0..3 {
            assert!(
                (ax[i] - f[i]).abs() < 1e-15,
                "rule {}: {ax} vs {f:?}",
                k + 1
            );
        }
    }
}

#[test]
fn the_three_tank_design_is_verified_and_compensates_both_level_sensor_faults() {
    let case = Case::load(Some("three-tank")).unwrap();
    let d = pipeline::law::design_case(&case).unwrap();
    assert!(
        d.design.certificate.verified,
        "{}",
        pipeline::design::summary(&d.design)
    );
    // the fault-free level sensor of T2 observes every rule (the chain T2 → T3 → T1)
    assert_eq!(d.design.structure.fault_free_combinations.nrows(), 1);
    assert!(d.design.structure.rules.iter().all(|r| r.observable));
    let sim = pipeline::simulate::simulate(&case, &d).unwrap();
    let (ftc, free, noftc) = (
        common::ts_run(&sim, "ftc_faults"),
        common::ts_run(&sim, "ftc_faultfree"),
        common::ts_run(&sim, "noftc_faults"),
    );
    // on the nonlinear equations: FTC with both sensor faults stays in the region and ends
    // where the fault-free run ends (the faults are estimated, not fed back)
    assert!(!ftc.leaves_domain, "{ftc:?}");
    for i in 0..3 {
        assert!(ftc.final_abs_state[i] < 1e-3, "{ftc:?}");
        assert!((ftc.max_abs_state[i] - free.max_abs_state[i]).abs() < 1e-6);
    }
    // without FTC the biased level readings move the true levels
    assert!(noftc.final_abs_state[0] > 0.3, "{noftc:?}");
}

#[test]
fn bad_linearization_sections_are_input_errors_naming_the_reason() {
    // not one point per membership
    let e = input_error(&tank_edited(
        "points = [[-1.5, -1.5, -1.2], [0.0, 0.0, 0.0], [1.5, 1.5, 1.2]]",
        "points = [[-1.5, -1.5, -1.2], [0.0, 0.0, 0.0]]",
    ));
    assert!(
        e.contains("[ts.linearization] points") && e.contains("one point per rule"),
        "{e}"
    );
    // a point whose premise (h2) is not at its membership's peak
    let e = input_error(&tank_edited("[1.5, 1.5, 1.2]]", "[1.5, 1.0, 1.2]]"));
    assert!(
        e.contains("peaks at 1.5") && e.contains("where it fires"),
        "{e}"
    );
    // a B_d that is not the equations' ∂f/∂d
    let e = input_error(&tank_edited(
        "Bd = [[0.0], [0.0], [0.012732395447351627]]",
        "Bd = [[0.0], [0.0], [0.02]]",
    ));
    assert!(e.contains("Bd[3][1]") && e.contains("∂dx[3]/∂leak"), "{e}");
    // a point outside the region
    let e = input_error(&tank_edited("[1.5, 1.5, 1.2]]", "[1.6, 1.5, 1.2]]"));
    assert!(e.contains("outside the region in 'h1'"), "{e}");
    // a region without the equilibrium
    let e = input_error(&tank_edited(
        "region = [[-1.5, 1.5], [-1.5, 1.5], [-1.5, 1.5]]",
        "region = [[-1.5, 1.5], [-1.5, 1.5], [0.5, 1.5]]",
    ));
    assert!(e.contains("does not contain the equilibrium"), "{e}");
    // A written beside it
    let e = input_error(&tank_edited(
        "C = [[1.0",
        "A = [[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]]\nC = [[1.0",
    ));
    assert!(e.contains("A and B are derived here"), "{e}");
    // a point where a level difference vanishes: √|Δh| has no derivative there
    let e = input_error(
        &tank_edited("[1.5, 1.5, 1.2]]", "[-2.0, 1.5, 2.0]]").replace(
            "region = [[-1.5, 1.5], [-1.5, 1.5], [-1.5, 1.5]]",
            "region = []",
        ),
    );
    assert!(
        e.contains("no derivative") && e.contains("operating point 3"),
        "{e}"
    );
    // no equations
    let start = tank_text().find("[ts.equations]").unwrap();
    let end = tank_text().find("[ts.linearization]").unwrap();
    let e = input_error(&format!("{}{}", &tank_text()[..start], &tank_text()[end..]));
    assert!(e.contains("needs [ts.equations]"), "{e}");
}

// ----- a measured premise (METHOD.md §6a) -----

/// A premise map frozen at one value: the closed loop at fixed rule weights is linear.
struct Frozen(f64);

impl tsmodel::PremiseMap for Frozen {
    fn premise(&self, _x: &[f64], _u: &[f64]) -> f64 {
        self.0
    }
}

/// The pendulum's encoder is fault-free, so its premise |θ| is measured: the runtime reads θ
/// from the encoder (whatever the gyro's fault and the observer's state), the certificate
/// keeps only the matching vertices and verifies with the default pole disk — which the
/// estimated premise cannot (its mismatched vertices are unstable). Checked apart from the
/// certificate: the runtime's weights equal the plant's for any estimate and gyro fault (what
/// the vertex restriction assumes), and — a necessary condition, built independently of the
/// certificate's vertex algebra — the closed loop of the T–S plant and the *runtime* at frozen
/// weights, its matrix taken column by column from the runtime's own evaluation, is Hurwitz at
/// every premise value of a grid over the domain.
#[test]
fn a_measured_premise_certifies_the_pendulum_with_a_pole_disk() {
    let case = Case::load(Some("pendulum-ts")).unwrap();
    assert!(case.ts.as_ref().unwrap().premise.measured);
    let d = pipeline::law::design_case(&case).unwrap();
    assert!(
        d.design.certificate.verified,
        "{}",
        pipeline::design::summary(&d.design)
    );
    assert_eq!(d.design.certificate.ftc.vertices, 2 * 2, "(i, i, k) only");
    let disk = case.observer.disk.expect("the case keeps a pole disk");
    for ev in &d.design.observer.error_eigenvalues {
        for z in ev {
            assert!(
                ((z[0] - disk.0).powi(2) + z[1].powi(2)).sqrt() <= disk.1 + 1e-6,
                "{z:?} outside the disk {disk:?}"
            );
        }
    }
    // without `measured` the same disk is not certifiable (the mismatched vertices)
    let mut estimated = case.clone();
    estimated.ts.as_mut().unwrap().premise.measured = false;
    match pipeline::law::design_case(&estimated) {
        Ok(e) => assert!(!e.design.certificate.verified),
        Err(e) => assert!(!e.is_bad_input(), "{e}"),
    }
    // the runtime reads θ from the encoder: its weights are the plant's for any estimate and
    // any gyro fault
    let m = &d.plant.as_ts().unwrap().model;
    let mut rt = sim::runtime::ObserverController::new(
        &d.design.runtime_law(),
        &m.rules,
        &m.df,
        sim::runtime::Law::Ftc,
    )
    .unwrap();
    let mut zdot = vec![0.0; 3];
    for k in 0..50u64 {
        let s = |i: u64| (sim::random::splitmix64(k * 11 + i) >> 11) as f64 / (1u64 << 53) as f64;
        let x = [3.0 * s(1) - 1.5, 10.0 * s(2) - 5.0];
        let z = [50.0 * s(3) - 25.0, 50.0 * s(4) - 25.0, 50.0 * s(5) - 25.0];
        let y = [x[0], x[1] + 20.0 * s(6) - 10.0];
        rt.evaluate(&d.plant.as_ts().unwrap().premise, &z, &y, &[0.0], &mut zdot)
            .unwrap();
        let want = m.rules.weights(x[0].abs()).unwrap();
        for (a, b) in rt.mu().iter().zip(&want) {
            assert!((a - b).abs() < 1e-12, "μ̂ = {:?}, μ = {want:?}", rt.mu());
        }
    }
    // the loop at frozen weights: state [x; z], y = C x, no fault, no disturbance
    let (n, ne) = (2, 3);
    let [lo, hi] = case.ts.as_ref().unwrap().premise.domain;
    for t in 0..=20 {
        let xi = lo + (hi - lo) * t as f64 / 20.0;
        let frozen = Frozen(xi);
        let mu = m.rules.weights(xi).unwrap();
        let mut a_cl = nalgebra::DMatrix::zeros(n + ne, n + ne);
        for col in 0..n + ne {
            let mut state = vec![0.0; n + ne];
            state[col] = 1.0;
            let (x, z) = state.split_at(n);
            let y = &m.c * nalgebra::DVector::from_column_slice(x);
            rt.evaluate(&frozen, z, y.as_slice(), &[0.0], &mut zdot)
                .unwrap();
            let u = rt.u()[0];
            for i in 0..n {
                let mut dx = 0.0;
                for (r, w) in mu.iter().enumerate() {
                    dx += w
                        * ((0..n).map(|j| m.a[r][(i, j)] * x[j]).sum::<f64>() + m.b[r][(i, 0)] * u);
                }
                a_cl[(i, col)] = dx;
            }
            for i in 0..ne {
                a_cl[(n + i, col)] = zdot[i];
            }
        }
        let worst = tsmodel::linalg::eigenvalues(&a_cl)
            .unwrap()
            .iter()
            .map(|z| z.re)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(worst < 0.0, "ξ = {xi}: closed loop not Hurwitz ({worst})");
    }
}

#[test]
fn a_premise_that_is_not_measured_cannot_be_declared_measured() {
    // three-tank: h2 is read by the fault-free sensor; h1's sensor may fail
    let e = input_error(&tank_edited(
        "premise = { name = \"h2\", state = 2,",
        "premise = { name = \"h1\", state = 1,",
    ));
    assert!(
        e.contains("c.toml") && e.contains("premise.measured") && e.contains("'h1'"),
        "{e}"
    );
}

/// A design's premise reading is part of what its certificate covers: a hand-edited reading
/// that a fault reaches is refused when the file is read, and a case whose premise is not the
/// one the design reads is refused by `simulate --design`, `--plant-differs` or not.
#[test]
fn a_measured_premise_reading_is_checked_where_it_is_used() {
    let case = Case::load(Some("three-tank")).unwrap();
    let d = pipeline::law::design_case(&case).unwrap();
    let mp = d
        .design
        .measured_premise
        .as_ref()
        .expect("three-tank measures h2");
    assert_eq!(mp.states, vec![1]);
    mp.check(&d.design.plant).unwrap();
    // rows · C = e_2 and rows · D_f = 0, which the check guarantees, hold to rounding
    let reads = &mp.rows * &d.design.plant.c;
    assert!((reads[(0, 1)] - 1.0).abs() < 1e-12 && reads[(0, 0)].abs() < 1e-12);
    assert!((&mp.rows * &d.design.plant.df).amax() < 1e-12);
    // a reading that the T1 sensor's fault reaches, written into design.json
    let mut json = serde_json::to_value(&d.design).unwrap();
    json["measured_premise"]["rows"] = serde_json::json!([[0.5, 1.0, 0.0]]);
    let e = pipeline::design::parse_design(std::path::Path::new("d.json"), &json.to_string())
        .expect_err("refused");
    assert!(
        e.is_bad_input() && e.to_string().contains("fault-free"),
        "{e}"
    );
    // the same design given to a case whose premise is h1 (estimated)
    let other = Case::parse(
        "c.toml",
        &tank_edited(
            "premise = { name = \"h2\", state = 2, measured = true,",
            "premise = { name = \"h1\", state = 1,",
        ),
    )
    .unwrap();
    let e = ts_plant::check_premise_reading(&d.design, other.ts.as_ref().unwrap()).unwrap_err();
    assert!(
        e.is_bad_input() && e.to_string().contains("does not cover"),
        "{e}"
    );
    // and an estimated-premise design given to the measured case
    let mut estimated = d.design.clone();
    estimated.measured_premise = None;
    let e = ts_plant::check_premise_reading(&estimated, case.ts.as_ref().unwrap()).unwrap_err();
    assert!(
        e.to_string().contains("declares its premise measured"),
        "{e}"
    );
    ts_plant::check_premise_reading(&d.design, case.ts.as_ref().unwrap()).unwrap();
}

/// The same pendulum from its equations alone (issue 18: "and the same plant from its
/// equations"): `A` and `B` removed, `[ts.linearization]` at θ = 0 and 88° with the sector
/// memberships on [0, 88°]. Rule 1 is Tanaka & Wang's A_1, B_1 (their linearisation at 0), rule
/// 2's input matrix is their B_2 (cos 88° in the numerator and the denominator), and rule 2's
/// state matrix is Teixeira–Żak's f(88°)/88° where Tanaka & Wang take the sector slope at 90°,
/// 2g/(π(4l/3 − a m l β²)): 9.567 against 9.360, 2.2 % apart. The design is verified and holds
/// the nonlinear pendulum.
#[test]
fn the_pendulum_from_its_equations_alone_designs_and_runs() {
    let text = pendulum_text();
    let (a0, a1) = (text.find("\nA = [").unwrap(), text.find("\nC = [").unwrap());
    let deg88 = 1.53588974175501;
    let linearised = format!("{}{}", &text[..a0 + 1], &text[a1 + 1..])
        .replace("hi = 1.5707963267948966", &format!("hi = {deg88}"))
        .replacen(
            "[ts.campaign]",
            &format!("[ts.linearization]\npoints = [[0.0, 0.0], [{deg88}, 0.0]]\n\n[ts.campaign]"),
            1,
        );
    let case = Case::parse("pendulum-eq.toml", &linearised).unwrap();
    let front = ts_plant::front_end(&case).unwrap();
    let m = &front.model;
    assert!(
        (m.a[0][(1, 0)] - 17.294117647058826).abs() < 1e-9,
        "{}",
        m.a[0]
    );
    assert!((m.b[0][(1, 0)] + 0.17647058823529413).abs() < 1e-12);
    assert!(
        (m.b[1][(1, 0)] + 0.005235881081112097).abs() < 1e-12,
        "{}",
        m.b[1]
    );
    let f88 = theta_ddot(deg88, 0.0, 0.0);
    assert!((m.a[1][(1, 0)] - f88 / deg88).abs() < 1e-12, "{}", m.a[1]);
    let rel = (m.a[1][(1, 0)] - 9.360020694301822) / 9.360020694301822;
    assert!(rel > 0.0 && rel < 0.03, "{rel}");
    let d = pipeline::law::design_case(&case).unwrap();
    assert!(
        d.design.certificate.verified,
        "{}",
        pipeline::design::summary(&d.design)
    );
    let sim = pipeline::simulate::simulate(&case, &d).unwrap();
    let ftc = common::ts_run(&sim, "ftc_faults");
    assert!(
        !ftc.leaves_domain && ftc.final_abs_state[0] < 1e-3,
        "{ftc:?}"
    );
}
