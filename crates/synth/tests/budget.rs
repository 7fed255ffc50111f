//! The exogenous budget of METHOD.md §8: analytic scalar cases, an independent check by
//! simulation of a switched polytopic system, the energy budget's closed form, the u_ext input
//! column built by hand, and the API's refusals.

mod common;
use common::vehicle_like_loop;
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use synth::budget::{
    amplitude_budget, energy_budget, exogenous_vertices, AmplitudeOptions, DomainRow,
};
use synth::certificate::{closed_loop_vertices, Law, Vertex};
use synth::SynthError;

fn vertex(a: DMatrix<f64>, b: DMatrix<f64>) -> Vertex {
    Vertex {
        i: 0,
        j: 0,
        k: 0,
        outputs: None,
        a,
        b,
    }
}

fn scalar(a: f64, b: f64) -> Vec<Vertex> {
    vec![vertex(
        DMatrix::from_element(1, 1, -a),
        DMatrix::from_element(1, 1, b),
    )]
}

fn with_alphas(alphas: Vec<f64>) -> AmplitudeOptions {
    AmplitudeOptions {
        alphas: Some(alphas),
        ..Default::default()
    }
}

// ẋ = −a x + b w, |w| ≤ s w̄, x(0) = 0: the reachable set is exactly |x| < b s w̄ / a, so row
// |x| ≤ h holds for all inputs iff s ≤ s* = h a / (b w̄). For fixed α the LMIs reduce to
// (2a − α) α h² ≥ (s w̄ b)², i.e. s ≤ s*(α) = h √((2a − α) α) / (b w̄), with maximum s* at
// α = a. The bisection stops when hi/lo − 1 ≤ rel_tol and returns the certified lo; the
// solver margins (1e-8) and slack (1e-6) cost far less than rel_tol, so lo ≥ s*(1 − 1.5 tol).
// lo ≤ s* is soundness: a larger certified s would be a false certificate.
#[test]
fn scalar_amplitude_budget_matches_the_exact_invariant_bound() {
    let (a, b, wbar, h) = (2.0, 0.5, 0.1, 0.3);
    let s_star = h * a / (b * wbar);
    let rows = [DomainRow::new("x", &[1.0], &[0.0], h, "m")];
    let x0 = DVector::zeros(1);
    let tol = AmplitudeOptions::default().rel_tol;

    let at_a = amplitude_budget(&scalar(a, b), &rows, &[wbar], &x0, &with_alphas(vec![a])).unwrap();
    assert!(at_a.verified, "{:?}", at_a.reason);
    assert!(
        at_a.scale <= s_star * (1.0 + 1e-9),
        "unsound: {} > {s_star}",
        at_a.scale
    );
    assert!(
        at_a.scale >= s_star * (1.0 - 1.5 * tol),
        "{} vs {s_star}",
        at_a.scale
    );
    assert!((at_a.amplitudes[0] - at_a.scale * wbar).abs() < 1e-15);
    assert_eq!(at_a.binding_row.as_deref(), Some("x"));
    // the bracket: lo certified, hi not, within the tolerance
    assert_eq!(at_a.bracket[0], at_a.scale);
    assert!(at_a.bracket[1] / at_a.bracket[0] - 1.0 <= tol);
    assert!(at_a.worst_eigenvalue < 0.0 && at_a.min_eig_p > 0.0);

    // The default grid: the answer is the best s*(α) over its points (to the tolerance).
    let grid = amplitude_budget(&scalar(a, b), &rows, &[wbar], &x0, &Default::default()).unwrap();
    assert!(grid.verified);
    assert_eq!(grid.alphas.len(), 12);
    let s_grid = grid
        .alphas
        .iter()
        .filter(|al| **al < 2.0 * a)
        .map(|al| h * ((2.0 * a - al) * al).sqrt() / (b * wbar))
        .fold(0.0, f64::max);
    assert!(grid.scale <= s_star * (1.0 + 1e-9));
    assert!(
        grid.scale >= s_grid * (1.0 - 1.5 * tol),
        "{} vs {s_grid}",
        grid.scale
    );
    // the documented grid has a point close enough to a to lose < 0.5 %
    assert!(s_grid >= 0.995 * s_star, "{s_grid} vs {s_star}");
    // an α outside (0, 2a) admits no s at all
    let none = amplitude_budget(
        &scalar(a, b),
        &rows,
        &[wbar],
        &x0,
        &with_alphas(vec![2.5 * a]),
    )
    .unwrap();
    assert!(!none.verified && none.scale == 0.0 && none.reason.is_some());
    assert!(!none.contains(&x0, &[0.0]));
}

// Row |x + d w| ≤ h: the input's own part uses s |d| w̄ of h, so s b w̄ / a ≤ h − s |d| w̄,
// s* = h / (w̄ (b/a + |d|)). With x(0) = x0 ≠ 0 the reachable set is |x| ≤ max(|x0|, b s w̄/a),
// so also |x0| ≤ h − s |d| w̄. Both are exact at α = a: with P = p the LMIs reduce to
// p ∈ [1/h̃², (a/(s w̄ b))²] ∩ (0, 1/x0²], non-empty iff s w̄ b/a ≤ h̃ and |x0| ≤ h̃.
#[test]
fn scalar_budget_with_an_exogenous_term_and_an_initial_state() {
    let (a, b, wbar, h, d) = (2.0, 0.5, 0.1, 0.3, 1.0);
    let rows = [DomainRow::new("x + w", &[1.0], &[d], h, "m")];
    let tol = AmplitudeOptions::default().rel_tol;
    let s_star = h / (wbar * (b / a + d));
    let r = amplitude_budget(
        &scalar(a, b),
        &rows,
        &[wbar],
        &DVector::zeros(1),
        &with_alphas(vec![a]),
    )
    .unwrap();
    assert!(r.verified);
    assert!(r.scale <= s_star * (1.0 + 1e-9) && r.scale >= s_star * (1.0 - 1.5 * tol));

    let x0 = DVector::from_element(1, 0.25);
    let s_x0 = ((h / (wbar * (b / a + d))).min((h - 0.25) / (d * wbar))).min(s_star);
    let r = amplitude_budget(&scalar(a, b), &rows, &[wbar], &x0, &with_alphas(vec![a])).unwrap();
    assert!(r.verified);
    assert!(r.scale <= s_x0 * (1.0 + 1e-9), "{} > {s_x0}", r.scale);
    assert!(r.scale >= s_x0 * (1.0 - 1.5 * tol), "{} vs {s_x0}", r.scale);
    assert!(r.x0_level <= 1.0);
    assert!(r.contains(&x0, &[0.5 * r.amplitudes[0]]));
    assert!(!r.contains(&x0, &[1.01 * r.amplitudes[0]]));
    assert!(!r.contains(&DVector::from_element(1, 0.3), &[0.0]));
}

/// The 2-state, 2-input, 2-vertex test system, its rows and nominal amplitudes.
fn two_state_system() -> (Vec<Vertex>, Vec<DomainRow>, Vec<f64>) {
    let verts = vec![
        vertex(
            DMatrix::from_row_slice(2, 2, &[-1.0, 1.5, -1.5, -1.0]),
            DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.5, 1.0]),
        ),
        vertex(
            DMatrix::from_row_slice(2, 2, &[-1.5, 0.5, -2.0, -0.8]),
            DMatrix::from_row_slice(2, 2, &[0.8, 0.2, 0.3, 1.2]),
        ),
    ];
    let rows = vec![
        DomainRow::new("x1", &[1.0, 0.0], &[0.0, 0.0], 1.0, "rad"),
        DomainRow::new("x2 + 0.3 w2", &[0.0, 1.0], &[0.0, 0.3], 1.5, "rad/s"),
    ];
    (verts, rows, vec![0.2, 0.5])
}

fn rk4(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    x: &DVector<f64>,
    w: &DVector<f64>,
    dt: f64,
) -> DVector<f64> {
    let f = |x: &DVector<f64>| a * x + b * w;
    let k1 = f(x);
    let k2 = f(&(x + &k1 * (dt / 2.0)));
    let k3 = f(&(x + &k2 * (dt / 2.0)));
    let k4 = f(&(x + &k3 * dt));
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0)
}

/// A stretch of a run: steps of dt with one (A, B) and one constant input w.
type Segment = (usize, DMatrix<f64>, DMatrix<f64>, DVector<f64>);

/// Largest `|c x + d w| / h` over rows and the largest V seen along a run with
/// piecewise-constant inputs and vertices: `segments` of (steps, A, B, w).
fn run(
    x0: &DVector<f64>,
    segments: &[Segment],
    rows: &[DomainRow],
    p: &DMatrix<f64>,
    dt: f64,
) -> (f64, f64) {
    let mut x = x0.clone();
    let (mut worst_row, mut worst_v) = (0.0f64, 0.0f64);
    for (steps, a, b, w) in segments {
        for _ in 0..*steps {
            x = rk4(a, b, &x, w, dt);
            for r in rows {
                worst_row = worst_row.max((r.c.dot(&x) + r.d.dot(w)).abs() / r.h);
            }
            worst_v = worst_v.max((x.transpose() * p * &x)[(0, 0)]);
        }
    }
    (worst_row, worst_v)
}

/// A greedy adversary: at every RK4 step the vertex and input corner (inside `amps`) that
/// make V grow fastest; returns the largest row use and V, as [`run`].
fn greedy(
    x0: &DVector<f64>,
    verts: &[Vertex],
    amps: &[f64],
    rows: &[DomainRow],
    p: &DMatrix<f64>,
    dt: f64,
    steps: usize,
) -> (f64, f64) {
    let nw = amps.len();
    let corners: Vec<DVector<f64>> = (0..1usize << nw)
        .map(|bits| {
            DVector::from_fn(nw, |k, _| {
                if bits >> k & 1 == 1 {
                    amps[k]
                } else {
                    -amps[k]
                }
            })
        })
        .collect();
    let mut x = x0.clone();
    let (mut worst_row, mut worst_v) = (0.0f64, 0.0f64);
    for _ in 0..steps {
        let px = p * &x;
        let grow = |v: &Vertex, w: &DVector<f64>| px.dot(&(&v.a * &x + &v.b * w));
        let (v, w) = verts
            .iter()
            .flat_map(|v| corners.iter().map(move |w| (v, w)))
            .max_by(|(v1, w1), (v2, w2)| grow(v1, w1).total_cmp(&grow(v2, w2)))
            .unwrap();
        x = rk4(&v.a, &v.b, &x, w, dt);
        for r in rows {
            worst_row = worst_row.max((r.c.dot(&x) + r.d.dot(w)).abs() / r.h);
        }
        worst_v = worst_v.max((x.transpose() * p * &x)[(0, 0)]);
    }
    (worst_row, worst_v)
}

// Independent check by simulation: random inputs inside the certified amplitudes (mostly at
// the corners, where worst cases live), random switching between the vertices and random
// convex combinations of them. Each RK4 step integrates one linear time-invariant system
// exactly to O(dt⁵) ≈ 1e-10, so V ≤ 1 + 1e-6 and rows ≤ 1 + 1e-6 leave only integration error.
// That the check can fail: an upper bound on the true budget from constant inputs (the steady
// state −A⁻¹B w of any vertex must satisfy the rows), which the certified scale must not
// exceed, and a run at 1.05× that bound which does break a row.
#[test]
fn simulated_runs_inside_the_amplitude_budget_stay_in_the_domain() {
    let (verts, rows, nominal) = two_state_system();
    let x0 = DVector::from_column_slice(&[0.1, -0.1]);
    let budget = amplitude_budget(&verts, &rows, &nominal, &x0, &Default::default()).unwrap();
    assert!(budget.verified, "{:?}", budget.reason);
    assert!(budget.scale > 0.0);
    let amps = budget.amplitudes.clone();
    let dt = 0.01;
    let mut rng = StdRng::seed_from_u64(17);
    let (mut worst_row, mut worst_v) = (0.0f64, 0.0f64);
    for _ in 0..150 {
        let mut segments = Vec::new();
        let mut steps_total = 0;
        while steps_total < 1500 {
            let steps = rng.random_range(1..80);
            steps_total += steps;
            let w = DVector::from_fn(2, |k, _| {
                if rng.random_bool(0.7) {
                    if rng.random_bool(0.5) {
                        amps[k]
                    } else {
                        -amps[k]
                    }
                } else {
                    rng.random_range(-amps[k]..=amps[k])
                }
            });
            let th: f64 = if rng.random_bool(0.6) {
                if rng.random_bool(0.5) {
                    0.0
                } else {
                    1.0
                }
            } else {
                rng.random_range(0.0..1.0)
            };
            let a = &verts[0].a * (1.0 - th) + &verts[1].a * th;
            let b = &verts[0].b * (1.0 - th) + &verts[1].b * th;
            segments.push((steps, a, b, w));
        }
        assert!(budget.contains(&x0, &amps));
        let (r, v) = run(&x0, &segments, &rows, &budget.p, dt);
        worst_row = worst_row.max(r);
        worst_v = worst_v.max(v);
    }
    // A greedy adversary: at every step the vertex and input corner that make V grow fastest.
    let (r, v) = greedy(&x0, &verts, &amps, &rows, &budget.p, dt, 3000);
    worst_row = worst_row.max(r);
    worst_v = worst_v.max(v);
    eprintln!("two-state system: largest V {worst_v:.4}, largest row use {worst_row:.4}");
    assert!(worst_v <= 1.0 + 1e-6, "V reached {worst_v}");
    assert!(
        worst_row <= 1.0 + 1e-6,
        "a row reached {worst_row} of its bound"
    );

    // Upper bound from constant corner inputs at each vertex.
    let mut s_up = f64::INFINITY;
    let mut worst_case = None;
    for v in &verts {
        let gain = -v.a.clone().try_inverse().unwrap() * &v.b;
        for signs in [[1.0, 1.0], [1.0, -1.0]] {
            let w = DVector::from_fn(2, |k, _| signs[k] * nominal[k]);
            let xs = &gain * &w;
            for r in &rows {
                let per_unit = (r.c.dot(&xs) + r.d.dot(&w)).abs();
                if r.h / per_unit < s_up {
                    s_up = r.h / per_unit;
                    worst_case = Some((v.a.clone(), v.b.clone(), w.clone()));
                }
            }
        }
    }
    assert!(
        budget.scale <= s_up,
        "certified {} above the bound {s_up}",
        budget.scale
    );
    eprintln!(
        "certified scale {:.4}, constant-input upper bound {:.4} (ratio {:.3}), α = {:.3}, binding row {:?}",
        budget.scale,
        s_up,
        budget.scale / s_up,
        budget.alpha,
        budget.binding_row
    );
    let (a, b, w) = worst_case.unwrap();
    let (r, _) = run(
        &x0,
        &[(3000, a, b, w * (1.05 * s_up))],
        &rows,
        &budget.p,
        dt,
    );
    assert!(r > 1.0, "the over-budget run stayed at {r} of a bound");
}

// V(t) ≤ V(0) + η² ∫|w|² and {V ≤ ρ*} ⊂ {|x| ≤ h} with ρ* = h² p for P = p (c = 1). For
// ẋ = −a x + b w, z = x, (p, η) is a dissipation certificate iff (2ap − 1) η² ≥ p² b², and the
// exact largest energy keeping |x| ≤ h from x(0) = 0 is 2a h²/b² (Cauchy–Schwarz on
// x(t) = ∫ e^{−a(t−τ)} b w dτ, attained by w ∝ e^{−a(t−τ)}); the certified budget
// h² p / η² ≤ (2a − 1/p) h² / b² is below it.
#[test]
fn energy_budget_has_its_closed_form_and_is_sound_in_the_scalar_case() {
    let (a, b, h) = (1.0, 1.0, 0.5);
    for (p, eta) in [(1.0, 1.2), (3.0, 1.4), (0.6, 1.4)] {
        assert!(
            (2.0 * a * p - 1.0) * eta * eta >= p * p * b * b,
            "not a certificate"
        );
        let pm = DMatrix::from_element(1, 1, p);
        let rows = [DomainRow::new("x", &[1.0], &[0.0], h, "m")];
        let x0 = DVector::from_element(1, 0.1);
        let e = energy_budget(&pm, eta, &rows, &x0).unwrap();
        assert!((e.rho_star - h * h * p).abs() < 1e-14);
        assert!((e.v0 - 0.01 * p).abs() < 1e-15);
        assert!((e.budget - (h * h * p - 0.01 * p) / (eta * eta)).abs() < 1e-14);
        assert_eq!(e.binding_row.as_deref(), Some("x"));
        let from_zero = energy_budget(&pm, eta, &rows, &DVector::zeros(1)).unwrap();
        assert!(from_zero.budget <= 2.0 * a * h * h / (b * b));
        // V(0) beyond ρ*: no budget, not a negative one
        let outside = energy_budget(&pm, eta, &rows, &DVector::from_element(1, 0.6)).unwrap();
        assert_eq!(outside.budget, 0.0);
    }
    // a row reads and writes as plain lists
    let row = DomainRow::new("x", &[1.0, -2.0], &[0.5], 0.3, "rad");
    let json = serde_json::to_string(&row).unwrap();
    assert!(
        json.contains("\"c\":[1.0,-2.0]") && json.contains("\"d\":[0.5]"),
        "{json}"
    );
    let back: DomainRow = serde_json::from_str(&json).unwrap();
    assert_eq!((back.c, back.d, back.h), (row.c, row.d, row.h));
    // two rows: the tighter one binds
    let pm = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 0.5]);
    let rows = [
        DomainRow::new("x1", &[1.0, 0.0], &[], 1.0, "m"),
        DomainRow::new("x2", &[0.0, 1.0], &[], 1.0, "m"),
    ];
    let e = energy_budget(&pm, 1.0, &rows, &DVector::zeros(2)).unwrap();
    assert!((e.rho_star - 0.5).abs() < 1e-14 && e.binding_row.as_deref() == Some("x2"));
}

// End to end: a certificate of the vehicle-like loop (inputs d), its energy budget for a row on
// the plant's first state, and runs of the switched loop (random vertex switching) driven by
// disturbance pulses whose energy is the whole budget: V ≤ V(0) + η² ∫|w|² ≤ ρ* holds on every
// vertex, so the row must hold all along (to RK4 error).
#[test]
fn certificate_energy_budget_holds_in_simulation() {
    let data = vehicle_like_loop(-0.002, 0.0);
    let cert = synth::certificate::certify(&data, Law::Ftc, None, 1e-7).unwrap();
    assert!(cert.verified);
    let verts = closed_loop_vertices(&data, Law::Ftc).unwrap();
    let na = verts[0].a.nrows();
    let ne = na - data.plant.n();
    let mut c = vec![0.0; na];
    c[ne] = 1.0;
    let rows = [DomainRow::new("x1", &c, &[0.0], 0.1, "rad")];
    let x0 = DVector::zeros(na);
    let e = synth::budget::certificate_energy_budget(&cert, &rows, &x0).unwrap();
    assert!(e.budget > 0.0 && e.budget.is_finite());
    let mut rng = StdRng::seed_from_u64(9);
    let dt = 1e-3;
    let mut worst = 0.0f64;
    for _ in 0..20 {
        // a pulse of duration T and amplitude √(budget/T), of either sign
        let steps = rng.random_range(10..3000);
        let amp =
            (e.budget / (steps as f64 * dt)).sqrt() * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let mut segments = Vec::new();
        let mut done = 0;
        while done < steps + 5000 {
            let len = rng.random_range(1..200);
            let v = &verts[rng.random_range(0..verts.len())];
            // split at the pulse's end so the energy is exactly the budget
            let len = if done < steps {
                len.min(steps - done)
            } else {
                len
            };
            let w = if done < steps { amp } else { 0.0 };
            segments.push((len, v.a.clone(), v.b.clone(), DVector::from_element(1, w)));
            done += len;
        }
        let energy: f64 = segments
            .iter()
            .map(|s| s.3[0] * s.3[0] * s.0 as f64 * dt)
            .sum();
        assert!((energy - e.budget).abs() <= 1e-9 * e.budget);
        let (r, _) = run(&x0, &segments, &rows, &cert.p, dt);
        worst = worst.max(r);
    }
    eprintln!("energy budget {:.4e}: largest row use {worst:.4}", e.budget);
    assert!(worst <= 1.0 + 1e-6, "row reached {worst}");
}

#[test]
fn energy_budget_refuses_rows_with_an_exogenous_part_and_misfit_input() {
    let pm = DMatrix::from_element(1, 1, 1.0);
    let x0 = DVector::zeros(1);
    let with_d = [DomainRow::new("x + w", &[1.0], &[0.5], 1.0, "m")];
    match energy_budget(&pm, 1.0, &with_d, &x0) {
        Err(SynthError::Invalid { what, .. }) => assert!(what.contains("x + w"), "{what}"),
        other => panic!("expected a refusal, got {other:?}"),
    }
    let rows = [DomainRow::new("x", &[1.0], &[0.0], 1.0, "m")];
    let long_c = [DomainRow::new("x", &[1.0, 0.0], &[0.0], 1.0, "m")];
    assert!(matches!(
        energy_budget(&pm, 1.0, &long_c, &x0),
        Err(SynthError::Dimension { what, .. }) if what.contains("c has 2")
    ));
    assert!(matches!(
        energy_budget(&pm, 1.0, &rows, &DVector::zeros(2)),
        Err(SynthError::Dimension { what, .. }) if what.contains("initial state")
    ));
    assert!(matches!(
        energy_budget(&DMatrix::zeros(1, 2), 1.0, &rows, &x0),
        Err(SynthError::Dimension { .. })
    ));
    assert!(matches!(
        energy_budget(&pm, f64::NAN, &rows, &x0),
        Err(SynthError::NonFinite { .. })
    ));
    assert!(matches!(
        energy_budget(&-pm.clone(), 1.0, &rows, &x0),
        Err(SynthError::Invalid { what, .. }) if what.contains("positive definite")
    ));
}

#[test]
fn amplitude_budget_refuses_misfit_and_non_finite_input() {
    let (verts, rows, nominal) = two_state_system();
    let x0 = DVector::zeros(2);
    let opts = AmplitudeOptions::default();
    let dim = |r: Result<_, SynthError>, needle: &str| match r {
        Err(SynthError::Dimension { what, .. }) => assert!(what.contains(needle), "{what}"),
        other => panic!("expected a dimension error about {needle}, got {other:?}"),
    };
    dim(
        amplitude_budget(&verts, &rows, &[0.2], &x0, &opts),
        "nominal amplitudes",
    );
    dim(
        amplitude_budget(&verts, &rows, &nominal, &DVector::zeros(3), &opts),
        "initial state",
    );
    let bad_d = [DomainRow::new("x1", &[1.0, 0.0], &[0.0], 1.0, "rad")];
    dim(
        amplitude_budget(&verts, &bad_d, &nominal, &x0, &opts),
        "d has 1",
    );
    let bad_c = [DomainRow::new("x1", &[1.0], &[0.0, 0.0], 1.0, "rad")];
    dim(
        amplitude_budget(&verts, &bad_c, &nominal, &x0, &opts),
        "c has 1",
    );
    let mut misfit = verts.clone();
    misfit[1].b = DMatrix::zeros(2, 3);
    dim(
        amplitude_budget(&misfit, &rows, &nominal, &x0, &opts),
        "vertex 2",
    );
    dim(
        amplitude_budget(&[], &rows, &nominal, &x0, &opts),
        "no closed-loop vertices",
    );
    dim(
        amplitude_budget(&verts, &[], &nominal, &x0, &opts),
        "no domain rows",
    );
    let mut nan = verts.clone();
    nan[0].a[(0, 1)] = f64::NAN;
    assert!(matches!(
        amplitude_budget(&nan, &rows, &nominal, &x0, &opts),
        Err(SynthError::NonFinite { .. })
    ));
    assert!(matches!(
        amplitude_budget(&verts, &rows, &[0.2, f64::INFINITY], &x0, &opts),
        Err(SynthError::NonFinite { .. })
    ));
    assert!(matches!(
        amplitude_budget(&verts, &rows, &[0.2, 0.0], &x0, &opts),
        Err(SynthError::Invalid { .. })
    ));
    assert!(matches!(
        amplitude_budget(&verts, &rows, &nominal, &x0, &with_alphas(vec![-1.0])),
        Err(SynthError::Invalid { .. })
    ));
    // a vertex that is not Hurwitz: no budget, with the reason, and no solve
    let mut unstable = verts.clone();
    unstable[1].a[(0, 0)] = 1.0;
    let r = amplitude_budget(&unstable, &rows, &nominal, &x0, &opts).unwrap();
    assert!(!r.verified && r.scale == 0.0 && r.solves == 0);
    assert!(r.reason.unwrap().contains("vertex 2"));
}

// The known input enters the plant through B_i and the observer through B_j (METHOD.md §4):
// column [TĪ (B_i − B_j); B_i], first, before the law's own columns, which are unchanged.
#[test]
fn known_input_column_is_the_hand_built_one() {
    let data = vehicle_like_loop(-0.05, 0.2);
    let pl = &data.plant;
    let (n, m) = (pl.n(), pl.m());
    let ne = n + pl.s();
    for law in [Law::Ftc, Law::NoFtc] {
        let plain = closed_loop_vertices(&data, law).unwrap();
        let with = exogenous_vertices(&data, law, true).unwrap();
        let without = exogenous_vertices(&data, law, false).unwrap();
        assert_eq!(with.len(), plain.len());
        let mut mismatched = 0;
        for ((w, p), wo) in with.iter().zip(&plain).zip(&without) {
            assert_eq!((w.i, w.j, w.k), (p.i, p.j, p.k));
            assert_eq!(w.a, p.a);
            assert_eq!(wo.b, p.b);
            assert_eq!(w.b.ncols(), m + p.b.ncols());
            let bi = &pl.vertices[w.i].b;
            let bj = &pl.b[w.j];
            // by hand, entry by entry
            for r in 0..ne {
                for c in 0..m {
                    let mut e = 0.0;
                    for q in 0..n {
                        e += data.t_ibar[(r, q)] * (bi[(q, c)] - bj[(q, c)]);
                    }
                    assert!((w.b[(r, c)] - e).abs() <= 1e-12 * (1.0 + e.abs()));
                }
            }
            for r in 0..n {
                for c in 0..m {
                    assert_eq!(w.b[(ne + r, c)], bi[(r, c)]);
                }
            }
            assert_eq!(w.b.columns(m, p.b.ncols()).into_owned(), p.b);
            // with matching premises the observer knows u_ext exactly: no error excitation
            if w.i == w.j {
                assert!(w.b.view((0, 0), (ne, m)).amax() == 0.0);
            } else {
                mismatched += 1;
                assert!(w.b.view((0, 0), (ne, m)).amax() > 0.0);
            }
        }
        assert!(mismatched > 0);
    }
}

// The vehicle-like loop with u_ext and d as channels: every run of the switched closed loop
// (all vertices i, j, k, switched arbitrarily — a superset of what the real loop does) with
// inputs inside the certified amplitudes stays in the rows.
#[test]
fn vehicle_like_loop_budget_holds_in_simulation() {
    let data = vehicle_like_loop(-0.05, 0.2);
    let verts = exogenous_vertices(&data, Law::Ftc, true).unwrap();
    let na = verts[0].a.nrows();
    let ne = na - data.plant.n();
    // rows on the plant's two states and on the fault estimate error
    let mut c1 = vec![0.0; na];
    c1[ne] = 1.0;
    let mut c2 = vec![0.0; na];
    c2[ne + 1] = 1.0;
    let rows = [
        DomainRow::new("x1", &c1, &[0.0, 0.0], 0.1, "rad"),
        DomainRow::new("x2 − u_ext", &c2, &[-1.0, 0.0], 0.5, "rad/s"),
    ];
    let nominal = [0.02, 0.05];
    let x0 = DVector::zeros(na);
    let budget = amplitude_budget(&verts, &rows, &nominal, &x0, &Default::default()).unwrap();
    assert!(budget.verified, "{:?}", budget.reason);
    eprintln!(
        "vehicle-like loop: scale {:.4e}, amplitudes {:?}, α {:.3e}, {} solves, {:.2} s, binding {:?}",
        budget.scale, budget.amplitudes, budget.alpha, budget.solves, budget.seconds, budget.binding_row
    );
    let amps = budget.amplitudes.clone();
    let mut rng = StdRng::seed_from_u64(5);
    let dt = 1e-3;
    let (mut worst_row, mut worst_v) = (0.0f64, 0.0f64);
    for _ in 0..20 {
        let mut segments = Vec::new();
        let mut steps_total = 0;
        while steps_total < 4000 {
            let steps = rng.random_range(1..400);
            steps_total += steps;
            let v = &verts[rng.random_range(0..verts.len())];
            let w = DVector::from_fn(2, |k, _| {
                if rng.random_bool(0.5) {
                    amps[k]
                } else {
                    -amps[k]
                }
            });
            segments.push((steps, v.a.clone(), v.b.clone(), w));
        }
        let (r, v) = run(&x0, &segments, &rows, &budget.p, dt);
        worst_row = worst_row.max(r);
        worst_v = worst_v.max(v);
    }
    let (r, v) = greedy(&x0, &verts, &amps, &rows, &budget.p, dt, 20000);
    worst_row = worst_row.max(r);
    worst_v = worst_v.max(v);
    eprintln!("vehicle-like loop: largest V {worst_v:.4}, largest row use {worst_row:.4}");
    assert!(worst_v <= 1.0 + 1e-6, "V reached {worst_v}");
    assert!(worst_row <= 1.0 + 1e-6, "a row reached {worst_row}");
}

// Cost of one amplitude budget on 32 vertices of 5 states and 2 inputs (not a timed assertion:
// run with `cargo test -p synth --release --test budget -- --ignored --nocapture`).
#[test]
#[ignore]
fn cost_of_an_amplitude_budget_with_32_vertices() {
    let mut rng = StdRng::seed_from_u64(11);
    let n = 5;
    let g = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
    let a0 = &g - &g.transpose() - DMatrix::identity(n, n) * 1.5;
    let b0 = DMatrix::from_fn(n, 2, |_, _| rng.random_range(-1.0..1.0));
    let verts: Vec<Vertex> = (0..32)
        .map(|_| {
            vertex(
                &a0 + DMatrix::from_fn(n, n, |_, _| rng.random_range(-0.3..0.3)),
                &b0 + DMatrix::from_fn(n, 2, |_, _| rng.random_range(-0.2..0.2)),
            )
        })
        .collect();
    let rows = [
        DomainRow::new("x1", &[1.0, 0.0, 0.0, 0.0, 0.0], &[0.0, 0.0], 1.0, "-"),
        DomainRow::new(
            "x2 + x3 + w1",
            &[0.0, 1.0, 1.0, 0.0, 0.0],
            &[1.0, 0.0],
            2.0,
            "-",
        ),
    ];
    let x0 = DVector::from_element(n, 0.05);
    let r = amplitude_budget(&verts, &rows, &[0.3, 0.3], &x0, &Default::default()).unwrap();
    assert!(r.verified, "{:?}", r.reason);
    eprintln!(
        "32 vertices × 5 states × 2 inputs: scale {:.4}, α {:.3}, {} solves, {:.3} s ({:.1} ms/solve), bracket {:?}",
        r.scale,
        r.alpha,
        r.solves,
        r.seconds,
        1e3 * r.seconds / r.solves as f64,
        r.bracket
    );
    eprintln!("accepted solve: {:?}", r.lmi);
}
