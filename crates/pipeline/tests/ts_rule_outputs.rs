//! `[ts] C` as one map per rule (issue 18, item 0; METHOD.md §3d, §6b) on a pendulum whose angle
//! is read by a sine pickup, y1 = sin φ = z φ with the sector premise z = sinc φ: the per-rule
//! maps must reproduce the pickup exactly on the region (a swapped order must not), the design
//! must be verified over every pair of true and estimated output maps, the runs on the
//! nonlinear equations must estimate the rate sensor's fault, and bad maps must be refused by key.

use pipeline::case::Case;
mod common;
use pipeline::plant::ts as ts_plant;
use sim::run::Trace;
use tsmodel::PremiseMap as _;

const CASE: &str = include_str!("sine_pickup.toml");

const TWO_OVER_PI: &str = "0.6366197723675814";

#[test]
fn the_per_rule_maps_read_the_sine_pickup_exactly_on_the_region() {
    let case = Case::parse("sine_pickup.toml", CASE).unwrap();
    let front = ts_plant::front_end(&case).unwrap();
    let maps = front.rule_c.as_ref().expect("per-rule maps");
    assert_eq!(maps.len(), 2);
    // the model's C is their mean, the reference map
    assert!((&front.model.c - (&maps[0] + &maps[1]) / 2.0).amax() < 1e-15);
    let output = |maps: &[nalgebra::DMatrix<f64>], x: &[f64]| {
        let z = front.premise.premise(x, &[0.0]);
        let mu = front.model.rules.weights(z).unwrap();
        let xv = nalgebra::DVector::from_column_slice(x);
        (maps.iter().zip(&mu)).fold(nalgebra::DVector::zeros(2), |acc, (c, w)| {
            acc + c * &xv * *w
        })
    };
    let (mut worst, mut swapped_worst) = (0.0f64, 0.0f64);
    let swapped = [maps[1].clone(), maps[0].clone()];
    for i in 0..=40 {
        for j in 0..=4 {
            let phi = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * i as f64 / 40.0;
            let x = [phi, -6.0 + 3.0 * j as f64];
            let y = output(maps, &x);
            worst = worst.max((y[0] - phi.sin()).abs()).max((y[1] - x[1]).abs());
            swapped_worst = swapped_worst.max((output(&swapped, &x)[0] - phi.sin()).abs());
        }
    }
    assert!(worst < 1e-12, "the maps miss sin φ by {worst:.3e}");
    assert!(
        swapped_worst > 1e-2,
        "a swapped order should miss ({swapped_worst:.3e})"
    );
}

fn column(trace: &Trace, prefix: &str) -> Vec<f64> {
    let name = trace
        .columns
        .iter()
        .find(|c| c.starts_with(prefix))
        .unwrap_or_else(|| panic!("no column {prefix}: {:?}", trace.columns));
    trace.column(name)
}

#[test]
fn the_design_is_verified_over_every_output_pair_and_the_runs_estimate_the_fault() {
    let case = Case::parse("sine_pickup.toml", CASE).unwrap();
    let p = pipeline::run::pipeline(&case, &pipeline::Silent).unwrap();
    let d = &p.designed.design;
    assert!(d.plant.outputs.is_some() && d.observer.rule_outputs.is_some());
    for cert in [&d.certificate.ftc, &d.certificate.no_ftc] {
        assert!(cert.verified, "{:?}", cert.lmi);
        // 2 plant vertices × 2 observer rules × (2 output vertices × 2 output rules) × 2 gains
        assert_eq!(cert.vertices, 32);
        assert_eq!(cert.lmi.status, lmi::Status::Solved);
    }
    // the stored design verifies as written (verify rebuilds the loop from design.json)
    let again = pipeline::design::verify(d).unwrap();
    assert!(again.verified && (again.eta - d.certificate.ftc.eta).abs() < 1e-6 * again.eta);
    // FTC with the fault, on the nonlinear equations: between the fault step (2 s) and the
    // disturbance (5 s) the estimated weights have converged to the true ones and nothing drives
    // the error, so by (E1') it decays under T M_jl alone: the rate sensor's fault (0.3) is
    // estimated to 1e-6 (measured 4e-8). An observer that runs on one C instead of the x̂-form
    // keeps an error of 2e-5 there (the pickup's rule dependence is an unmodelled input to it).
    let (_, trace) = p
        .sim
        .traces
        .iter()
        .find(|(n, _)| n == "ftc_faults")
        .unwrap();
    let t = column(trace, "t (s)");
    let f = column(trace, "f1");
    let fhat = column(trace, "f1 est");
    let phi = column(trace, "phi (rad)");
    for k in (0..t.len()).filter(|&k| (3.0..5.0).contains(&t[k])) {
        assert!(
            (fhat[k] - f[k]).abs() < 1e-6,
            "t = {}: f̂ = {}, f = {}",
            t[k],
            fhat[k],
            f[k]
        );
    }
    let last = *phi.last().unwrap();
    assert!(last.abs() < 0.05, "φ(T) = {last}");
    assert!(!common::ts_run(&p.sim, "ftc_faults").leaves_domain);
}

#[test]
fn bad_per_rule_maps_are_refused_by_key() {
    let lists = [
        (
            format!("C = [[[{TWO_OVER_PI}, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]]]"),
            "[ts] C: 3 matrices for the 2 rules of A",
        ),
        (
            format!("C = [[[{TWO_OVER_PI}, 0.0], [0.0, 1.0]], [[1.0, 0.0]]]"),
            "[ts] C[2]: is 1×2, C[1] is 2×2",
        ),
        (
            format!("C = [[[{TWO_OVER_PI}, 0.0], [0.0, nan]], [[1.0, 0.0], [0.0, 1.0]]]"),
            "[ts] C[1]",
        ),
        (
            format!("C = [[[{TWO_OVER_PI}, 0.0], [0.0, 1.0]], 1.0]"),
            "C[2]: expected a matrix, got a number",
        ),
        // an empty first map still makes a list of maps, and the empty one is named
        (
            "C = [[], [[1.0, 0.0], [0.0, 1.0]]]".into(),
            "[ts] C[1]: empty matrix",
        ),
        // a row whose first entry is nested too deep, beside rows of numbers
        (
            "C = [[1.0, 0.0], [[1.0], 0.0]]".into(),
            "C mixes rows and matrices: entry 1 is a row of numbers, entry 2 a matrix",
        ),
        // a common map with a row nested too deep names the row
        (
            "C = [[1.0, 0.0], [0.0, [1.0]]]".into(),
            "C row 2: expected a row of numbers",
        ),
    ];
    let original = CASE.lines().find(|l| l.starts_with("C = [[[")).unwrap();
    for (line, expected) in lists {
        let text = CASE.replace(original, &line);
        let e = Case::parse("bad.toml", &text)
            .and_then(|case| ts_plant::front_end(&case).map(|_| ()))
            .unwrap_err();
        assert!(e.to_string().contains(expected), "{line}: {e}");
        assert!(e.is_bad_input(), "{line}: bad input (exit 2)");
    }
    // a measured premise cannot be read from a map that depends on the rule
    let measured = CASE.replace(
        r#"premise = { name = "z", expr = "sinc(phi)" }"#,
        r#"premise = { name = "z", expr = "sinc(phi)", measured = true }"#,
    );
    let case = Case::parse("measured.toml", &measured).unwrap();
    let e = pipeline::law::design_case(&case).err().expect("refused");
    assert!(
        e.to_string().contains("premise.measured") && e.to_string().contains("one matrix per rule"),
        "{e}"
    );
    assert!(e.is_bad_input(), "{e}: exit 2");
}

#[test]
fn per_rule_maps_for_more_rules_than_the_certificate_can_hold_are_refused() {
    // six rules of a triangular partition: 6⁵ = 7776 certificate vertices (at most 4096)
    let r = 6;
    let peaks: Vec<f64> = (0..r).map(|k| k as f64 / (r - 1) as f64).collect();
    let sets: Vec<String> = (0..r)
        .map(|k| {
            let (a, b, c) = (
                if k == 0 { -1.0 } else { peaks[k - 1] },
                peaks[k],
                if k == r - 1 { 2.0 } else { peaks[k + 1] },
            );
            format!("{{ kind = \"triangular\", a = {a}, b = {b}, c = {c} }}")
        })
        .collect();
    let repeat = |m: &str| vec![m; r].join(", ");
    let text = format!(
        "name = \"six\"\n[ts]\nstates = [{{ name = \"x\", unit = \"m\" }}, {{ name = \"v\", unit = \"m/s\" }}]\ninputs = [{{ name = \"u\", unit = \"N\" }}]\nA = [{}]\nB = [{}]\nC = [{}]\nBd = [[0.0], [1.0]]\nDf = [[0.0], [1.0]]\nmemberships = [{}]\npremise = {{ name = \"x\", state = 1, domain = [0.0, 1.0] }}\n[scenario]\nduration = 1.0\nstep = 0.001\nx0 = [0.1, 0.0]\nknown_input = [{{ kind = \"constant\", value = 0.0 }}]\ndisturbance = [{{ kind = \"constant\", value = 0.0 }}]\nfaults = [{{ kind = \"constant\", value = 0.0 }}]\n",
        repeat("[[0.0, 1.0], [-1.0, -1.0]]"),
        repeat("[[0.0], [1.0]]"),
        repeat("[[1.0, 0.0], [0.0, 1.0]]"),
        sets.join(", ")
    );
    let e = Case::parse("six.toml", &text)
        .and_then(|case| ts_plant::front_end(&case).map(|_| ()))
        .unwrap_err();
    assert!(
        e.to_string()
            .contains("[ts] C: one map per rule for 6 rules")
            && e.to_string().contains("7776"),
        "{e}"
    );
    assert!(e.is_bad_input());
    // with one common C the same case is read
    let common = text.replace(
        &format!("C = [{}]", repeat("[[1.0, 0.0], [0.0, 1.0]]")),
        "C = [[1.0, 0.0], [0.0, 1.0]]",
    );
    ts_plant::front_end(&Case::parse("six.toml", &common).unwrap()).unwrap();
}

/// A premise map frozen at one value: the runtime's weights μ̂ stay fixed.
struct Frozen(f64);

impl tsmodel::PremiseMap for Frozen {
    fn premise(&self, _x: &[f64], _u: &[f64]) -> f64 {
        self.0
    }
}

/// The certificate's loop against the loop of the RUNTIME that `simulate` and the ECU run
/// (`DesignFile::runtime_law`, x̂-form) and the plant's sensors y = Σ_v μ_v C_v x + D_f f, at
/// fixed true weights μ and estimated weights μ̂: the loop's matrix, read column by column from
/// the runtime's own evaluation, equals the certificate's vertices (`DesignFile::closed_loop`)
/// weighted by μ_v μ_v' μ̂_j μ̂_l μ̂_k.
#[test]
fn the_certified_loop_is_the_loop_of_the_runtime_and_the_sensors() {
    use nalgebra::{DMatrix, DVector};
    use sim::runtime::{Law as RtLaw, ObserverController};
    use synth::certificate::{closed_loop_vertices, Law};
    let case = Case::parse("sine_pickup.toml", CASE).unwrap();
    let design = pipeline::law::design_case(&case).unwrap();
    let (front, d) = (design.plant.as_ts().unwrap(), &design.design);
    let pl = &d.plant;
    let (n, s) = (pl.n(), pl.s());
    let outputs = pl.outputs.as_ref().unwrap();
    let df_pinv = tsmodel::linalg::pseudo_inverse(&pl.df).unwrap();
    let data = d.closed_loop();
    for (law, rt_law) in [(Law::Ftc, RtLaw::Ftc), (Law::NoFtc, RtLaw::NoFtc)] {
        let vertices = closed_loop_vertices(&data, law).unwrap();
        for (h, z_hat) in [(0.2, 0.7), (0.9, 0.95), (0.5, 0.64)] {
            let mu = [h, 1.0 - h];
            let mu_hat = front.model.rules.weights(z_hat).unwrap();
            let mut rt =
                ObserverController::new(&d.runtime_law(), &front.model.rules, &pl.df, rt_law)
                    .unwrap();
            let cx = &outputs.vertex_c[0] * mu[0] + &outputs.vertex_c[1] * mu[1];
            let a_true = &pl.vertices[0].a * mu[0] + &pl.vertices[1].a * mu[1];
            let b_true = &pl.vertices[0].b * mu[0] + &pl.vertices[1].b * mu[1];
            // [ė; ẋ] at x_a = [e; x] with d = 0 and the fault f (e_f = f' − f̂)
            let mut derivative = |xa: &DVector<f64>, f: f64| {
                let x = xa.rows(n + s, n).into_owned();
                let fv = DVector::from_element(s, f);
                let y = &cx * &x + &pl.df * &fv;
                let f_prime = &fv + &df_pinv * (&cx - &pl.c) * &x;
                let mut xhat = DVector::zeros(n + s);
                xhat.rows_mut(0, n).copy_from(&(&x - xa.rows(0, n)));
                xhat.rows_mut(n, s).copy_from(&(&f_prime - xa.rows(n, s)));
                let z = &xhat - &d.observer.h * &y;
                let mut zdot = vec![0.0; n + s];
                rt.evaluate(
                    &Frozen(z_hat),
                    z.as_slice(),
                    y.as_slice(),
                    &[0.0],
                    &mut zdot,
                )
                .unwrap();
                let u = DVector::from_column_slice(rt.u());
                let x_dot = &a_true * &x + &b_true * &u;
                let xhat_dot = DVector::from_vec(zdot) + &d.observer.h * (&cx * &x_dot);
                let f_prime_dot = &df_pinv * (&cx - &pl.c) * &x_dot;
                let mut out = DVector::zeros(2 * n + s);
                out.rows_mut(0, n)
                    .copy_from(&(&x_dot - xhat_dot.rows(0, n)));
                out.rows_mut(n, s)
                    .copy_from(&(&f_prime_dot - xhat_dot.rows(n, s)));
                out.rows_mut(n + s, n).copy_from(&x_dot);
                out
            };
            let na = 2 * n + s;
            let a = DMatrix::from_fn(na, na, |row, col| {
                derivative(&DVector::from_fn(na, |q, _| f64::from(q == col)), 0.0)[row]
            });
            let (mut av, mut bv) = (
                DMatrix::zeros(na, na),
                DMatrix::zeros(na, vertices[0].b.ncols()),
            );
            for v in &vertices {
                let o = v.outputs.unwrap();
                let w = mu[v.i] * mu[o.vertex] * mu_hat[v.j] * mu_hat[o.rule] * mu_hat[v.k];
                av += &v.a * w;
                bv += &v.b * w;
            }
            let gap = (&a - &av).amax();
            assert!(
                gap < 1e-9 * a.amax().max(1.0),
                "{law:?}, μ = {mu:?}, μ̂ = {mu_hat:?}: A differs by {gap:.3e}"
            );
            if law == Law::Ftc {
                // fault blindness (§3b, §3d): the FTC loop is not driven by the fault at all
                let b_f = derivative(&DVector::zeros(na), 1.0);
                assert!(
                    b_f.amax() < 1e-9,
                    "FTC: the fault drives the loop by {:.3e}",
                    b_f.amax()
                );
            }
            if law == Law::NoFtc {
                // the fault column (the last of B): the loop driven by f alone
                let b_f = derivative(&DVector::zeros(na), 1.0);
                let gap = (b_f - bv.column(bv.ncols() - 1)).amax();
                assert!(
                    gap < 1e-9,
                    "no FTC: the fault's column differs by {gap:.3e}"
                );
            }
        }
    }
}

/// A design file for such a plant must carry the observer's maps, without feedthrough: a file
/// without them (the runtime would fall back to one C, which was not certified) or with a
/// nonzero D̃ is refused on reading, naming the field.
#[test]
fn a_design_file_without_the_observers_maps_or_with_feedthrough_is_refused() {
    let case = Case::parse("sine_pickup.toml", CASE).unwrap();
    let design = pipeline::law::design_case(&case).unwrap().design;
    let text = serde_json::to_string(&design).unwrap();
    let origin = std::path::Path::new("design.json");
    pipeline::design::parse_design(origin, &text).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["observer"]["rule_outputs"]["d_tilde"][1][0][0] = serde_json::json!(0.5);
    let e = pipeline::design::parse_design(origin, &v.to_string()).unwrap_err();
    assert!(e.to_string().contains("d_tilde[1] is not zero"), "{e}");
    assert!(e.is_bad_input());
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["observer"]
        .as_object_mut()
        .unwrap()
        .remove("rule_outputs");
    let e = pipeline::design::parse_design(origin, &v.to_string()).unwrap_err();
    assert!(
        e.to_string().contains("observer.rule_outputs is missing"),
        "{e}"
    );
}
