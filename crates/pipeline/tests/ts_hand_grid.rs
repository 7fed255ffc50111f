//! `[ts] premises` written by hand (issue 18, item 0: memberships over several named premises):
//! a spring–damper ẍ = −(1 + 2|x|) x − (0.5 + |ẋ|) ẋ + u + d with premises |x| on [0, 1] and |ẋ|
//! on [0, 2]. Checked against two independent references: the same plant built by `[ts.sector]`
//! (interval-proven bounds, corners derived from the quasi-LPV form) must give the same rule
//! matrices, and the hand-written model, with its grid weights, must equal the equations
//! exactly on the domain box (sector sets are exact for an A(z) affine in z, so any error in the
//! rule order or in the weights shows). Then the design, the runs, the domain flags and the
//! refusals.

use pipeline::case::Case;
mod common;
use pipeline::plant::ts as ts_plant;
use sim::run::Plant as _;

const CASE: &str = include_str!("hand_grid.toml");

/// The case with the hand-written model between the markers replaced by `model`.
fn with_model(model: &str) -> String {
    let (begin, end) = (
        CASE.find("# MODEL BEGIN").unwrap(),
        CASE.find("# MODEL END").unwrap(),
    );
    format!(
        "{}{model}\n{}",
        &CASE[..begin],
        &CASE[end + "# MODEL END".len()..]
    )
}

#[test]
fn the_hand_written_grid_equals_the_sector_construction_and_the_equations() {
    let case = Case::parse("hand_grid.toml", CASE).unwrap();
    let front = ts_plant::front_end(&case).unwrap();
    assert_eq!(front.model.r(), 4);
    assert_eq!(front.section.grid.len(), 2);

    // the same plant through [ts.sector]: premises as expressions, bounds proven on the region
    let sector = with_model(
        r#"
[ts.sector]
premises = [{ name = "z1", expr = "abs(x)" }, { name = "z2", expr = "abs(v)" }]
region = [[-1.0, 1.0], [-2.0, 2.0]]
A = [["0", "1"], ["-(g0 + g1*z1)", "-(c0 + c1*z2)"]]
B = [["0"], ["1"]]
u_max = 5.0
"#,
    );
    let sector_case = Case::parse("sector twin", &sector).unwrap();
    let twin = ts_plant::front_end(&sector_case).unwrap();
    assert_eq!(twin.model.r(), 4);
    for c in 0..4 {
        let (a, b) = (&front.model.a[c], &twin.model.a[c]);
        assert!(
            (a - b).amax() < 1e-12,
            "rule {}: by hand {a}, by sector {b}",
            c + 1
        );
        assert!((&front.model.b[c] - &twin.model.b[c]).amax() < 1e-12);
    }

    // the hand-written model as simulated (rules, grid weights, premise map) equals the
    // equations on the box |x| ≤ 1, |v| ≤ 2, for any input
    let eq = front.equations.as_ref().unwrap();
    let ts = sim::run::TsPlant {
        model: &front.model,
        premise: &front.premise,
    };
    let (mut f, mut g) = ([0.0; 2], [0.0; 2]);
    let mut worst = 0.0f64;
    for i in 0..=40 {
        for j in 0..=40 {
            let x = [-1.0 + 2.0 * i as f64 / 40.0, -2.0 + 4.0 * j as f64 / 40.0];
            for u in [-3.0, 0.0, 2.5] {
                eq.derivative(&x, &[u], &[0.0], &mut f);
                ts.derivative(&x, &[u], &[0.0], &mut g);
                worst = worst.max((f[0] - g[0]).abs().max((f[1] - g[1]).abs()));
            }
        }
    }
    assert!(
        worst < 1e-12,
        "the hand-written grid misses the equations by {worst:e}"
    );
    let words = ts_plant::report::equation_mismatch(&front).unwrap();
    assert!(words.contains("2 premises' states on a grid"), "{words}");

    // the comparison has power: with rules 2 and 3 swapped (premise 2 taken as the fastest)
    // the model misses the equations by far
    let mut swapped = front.model.clone();
    swapped.a.swap(1, 2);
    let ts = sim::run::TsPlant {
        model: &swapped,
        premise: &front.premise,
    };
    let x = [0.9, 0.3];
    eq.derivative(&x, &[0.0], &[0.0], &mut f);
    ts.derivative(&x, &[0.0], &[0.0], &mut g);
    assert!(
        (f[1] - g[1]).abs() > 0.1,
        "a swapped rule order went unnoticed"
    );
}

#[test]
fn reading_a_grid_twice_changes_nothing_and_its_fingerprint_covers_every_premise() {
    let case = Case::parse("hand_grid.toml", CASE).unwrap();
    let again = case.clone().validated("again").unwrap();
    let (one, two) = (
        ts_plant::front_end(&case).unwrap(),
        ts_plant::front_end(&again).unwrap(),
    );
    assert_eq!(one.model.a, two.model.a);
    assert_eq!(one.section.grid, two.section.grid);
    assert_eq!(
        pipeline::campaign::case_fingerprint(&case),
        pipeline::campaign::case_fingerprint(&again)
    );
    // premise 2's domain (sector sets clamp, so [0, 2.5] is still covered) and a set's end are
    // part of the fingerprint
    for edited in [
        CASE.replace("domain = [0.0, 2.0]", "domain = [0.0, 2.5]"),
        CASE.replace(
            "lo = 0.0, hi = 2.0, upper = true",
            "lo = 0.0, hi = 2.1, upper = true",
        ),
    ] {
        let other = Case::parse("edited", &edited).unwrap();
        assert_ne!(
            pipeline::campaign::case_fingerprint(&case),
            pipeline::campaign::case_fingerprint(&other)
        );
    }
}

#[test]
fn one_premise_in_the_list_is_the_premise_with_its_memberships() {
    let start = CASE.find("A = [").unwrap();
    let end = CASE.find("# MODEL END").unwrap();
    let rules = "A = [[[0.0, 1.0], [-1.0, -0.5]], [[0.0, 1.0], [-3.0, -0.5]]]\nB = [[[0.0], [1.0]], [[0.0], [1.0]]]\n";
    let sets = "[{ kind = \"sector\", lo = 0.0, hi = 1.0, upper = false }, { kind = \"sector\", lo = 0.0, hi = 1.0, upper = true }]";
    let listed = format!(
        "{}{rules}premises = [{{ name = \"|x|\", state = 1, abs = true, domain = [0.0, 1.0], memberships = {sets} }}]\n{}",
        &CASE[..start],
        &CASE[end..]
    );
    let single = format!(
        "{}{rules}memberships = {sets}\npremise = {{ name = \"|x|\", state = 1, abs = true, domain = [0.0, 1.0] }}\n{}",
        &CASE[..start],
        &CASE[end..]
    );
    let (a, b) = (
        ts_plant::front_end(&Case::parse("listed", &listed).unwrap()).unwrap(),
        ts_plant::front_end(&Case::parse("single", &single).unwrap()).unwrap(),
    );
    assert_eq!(a.model.rules, b.model.rules);
    assert_eq!(a.section.premise, b.section.premise);
    // its errors name the entry
    let e = Case::parse(
        "listed",
        &listed.replace(
            "domain = [0.0, 1.0], memberships",
            "domain = [1.0, 0.0], memberships",
        ),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("premises[1].domain"), "{e}");
}

#[test]
fn the_hand_written_grid_is_designed_verified_simulated_and_flagged_outside_its_domains() {
    let case = Case::parse("hand_grid.toml", CASE).unwrap();
    let d = pipeline::law::design_case(&case).unwrap();
    assert!(
        d.design.certificate.verified,
        "the FTC certificate is not verified"
    );
    let sim = pipeline::simulate::simulate(&case, &d).unwrap();
    let ftc = common::ts_run(&sim, "ftc_faults");
    assert!(!ftc.leaves_domain, "the FTC run leaves the domains");
    assert!(
        ftc.final_abs_state.iter().all(|v| *v < 0.05 * 0.5),
        "the FTC law does not settle the plant: |x(T)| = {:?}",
        ftc.final_abs_state
    );
    let trace = &sim
        .traces
        .iter()
        .find(|(n, _)| n == "ftc_faults")
        .unwrap()
        .1;
    // the plant's weights are the product of the premises' sector grades at the true state
    let (x, v) = (trace.column("x (m)"), trace.column("v (m/s)"));
    let (p1, p2) = (trace.column("premise true"), trace.column("premise 2 true"));
    for i in (0..x.len()).step_by(11) {
        assert_eq!((p1[i], p2[i]), (x[i].abs(), v[i].abs()));
        let (g1, g2) = (x[i].abs(), v[i].abs() / 2.0);
        let closed = [
            (1.0 - g1) * (1.0 - g2),
            g1 * (1.0 - g2),
            (1.0 - g1) * g2,
            g1 * g2,
        ];
        for (c, want) in closed.iter().enumerate() {
            let got = trace.column(&format!("mu{} true", c + 1))[i];
            assert!((got - want).abs() < 1e-12, "sample {i} rule {}", c + 1);
        }
    }
    // premise 2 outside its domain flags the run, premise 1 inside does not
    let mut flagged = trace.clone();
    let col = flagged.col("premise 2 true").unwrap();
    let width = flagged.columns.len();
    flagged.data[width * 3 + col] = 2.5;
    assert!(!ts_plant::leaves_domains(
        &d.plant.as_ts().unwrap().section,
        trace
    ));
    assert!(ts_plant::leaves_domains(
        &d.plant.as_ts().unwrap().section,
        &flagged
    ));
}

#[test]
fn the_hand_written_premises_are_checked_naming_the_key() {
    let refused = |text: String, key: &str| {
        let e = Case::parse("hand_grid.toml", &text)
            .unwrap_err()
            .to_string();
        assert!(e.contains(key), "expected '{key}' in: {e}");
    };
    // premises with premise
    refused(
        CASE.replace(
            "premises = [",
            "premise = { name = \"x\", state = 1, domain = [-1.0, 1.0] }\npremises = [",
        ),
        "not both",
    );
    // three rule matrices for a 2 × 2 grid
    let three = CASE.replace("  [[0.0, 1.0], [-3.0, -2.5]],\n", "");
    refused(three.replacen(", [[0.0], [1.0]]]", "]", 1), "2 × 2");
    // an entry without sets
    let a = CASE
        .find("memberships = [\n    { kind = \"sector\", lo = 0.0, hi = 2.0")
        .unwrap();
    let b = CASE[a..].find("] }").unwrap() + a;
    refused(
        format!("{}memberships = [{}", &CASE[..a], &CASE[b..]),
        "premises[2].memberships",
    );
    // a second premise whose sets leave a gap in its domain: two triangles meeting at 0 at v = 1
    refused(
        CASE.replace(
            "{ kind = \"sector\", lo = 0.0, hi = 2.0, upper = false },",
            "{ kind = \"triangular\", a = -1.0, b = 0.0, c = 0.9 },",
        )
        .replace(
            "{ kind = \"sector\", lo = 0.0, hi = 2.0, upper = true },",
            "{ kind = \"triangular\", a = 1.1, b = 2.0, c = 3.0 },",
        ),
        "premises[2].memberships",
    );
    // a state out of range, a bad domain
    refused(
        CASE.replace("state = 2, abs = true", "state = 3, abs = true"),
        "premises[2].state",
    );
    refused(
        CASE.replace("domain = [0.0, 2.0]", "domain = [-1.0, 2.0]"),
        "premises[2].domain",
    );
    // per-rule maps must be one per rule of the grid; a NaN in C is still named as such
    let c = "C = [[1.0, 0.0], [0.0, 1.0]]";
    refused(
        CASE.replace(
            c,
            "C = [[[1.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]]]",
        ),
        "C: 2 matrices for the 4 rules of A",
    );
    refused(
        CASE.replace(c, "C = [[1.0, nan], [0.0, 1.0]]"),
        "C: entry (1, 2) is not a finite number",
    );
    refused(CASE.replace(c, "C = [1.0, 0.0]"), "a list of rows");
    // two premises on one state, an expression written by hand
    refused(
        CASE.replace("state = 2, abs = true", "state = 1, abs = true"),
        "premises[2].state",
    );
    refused(
        CASE.replace(
            "state = 2, abs = true,",
            "state = 2, abs = true, expr = \"v^2\",",
        ),
        "premises[2].expr",
    );
    // premises beside [ts.sector], more than 6 premises, a measured premise that is not
    let sector = "\n[ts.sector]\npremises = [{ name = \"z\", expr = \"abs(x)\" }]\nregion = [[-1.0, 1.0], [-2.0, 2.0]]\nA = [[\"0\", \"1\"], [\"-1\", \"-z\"]]\nB = [[\"0\"], [\"1\"]]\n";
    refused(
        format!("{CASE}{sector}"),
        "[ts.sector] derives its own premises",
    );
    let entry = "{ name = \"p\", state = 1, domain = [0.0, 1.0], memberships = [{ kind = \"sector\", lo = 0.0, hi = 1.0, upper = false }] },\n";
    refused(
        CASE.replace(
            "premises = [\n",
            &format!("premises = [\n{}", entry.repeat(5)),
        ),
        "7 premises: at most 6",
    );
    refused(
        CASE.replace(
            "state = 1, abs = true,",
            "state = 1, abs = true, measured = true,",
        )
        .replace(
            "state = 2, abs = true,",
            "state = 2, abs = true, measured = true,",
        ),
        "premises[2].measured",
    );
    // measured for one premise only
    refused(
        CASE.replace(
            "state = 1, abs = true,",
            "state = 1, abs = true, measured = true,",
        ),
        "measured must be the same",
    );
    // sets on the single premise key are not silently dropped
    refused(
        CASE.replace(
            &CASE[CASE.find("premises = [").unwrap()..CASE.find("# MODEL END").unwrap()],
            "memberships = [{ kind = \"sector\", lo = 0.0, hi = 1.0, upper = false }, { kind = \"sector\", lo = 0.0, hi = 1.0, upper = true }]\npremise = { name = \"|x|\", state = 1, abs = true, domain = [0.0, 1.0], memberships = [{ kind = \"sector\", lo = 0.0, hi = 1.0, upper = false }] }\n",
        )
        .replace(
            "B = [[[0.0], [1.0]], [[0.0], [1.0]], [[0.0], [1.0]], [[0.0], [1.0]]]",
            "B = [[[0.0], [1.0]], [[0.0], [1.0]]]",
        )
        .replace("  [[0.0, 1.0], [-1.0, -2.5]],\n  [[0.0, 1.0], [-3.0, -2.5]],\n", ""),
        "premise.memberships",
    );
}
