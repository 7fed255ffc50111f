//! Properties of the LMI layer that hold for a reason: closed forms, the PSD-triangle
//! convention, infeasibility, and every kind of constraint and variable.

use lmi::{svec_index, svec_len, Expr, LmiError, Problem, Status};
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn random_matrix(rng: &mut StdRng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
}

fn random_symmetric(rng: &mut StdRng, n: usize) -> DMatrix<f64> {
    let g = random_matrix(rng, n, n);
    (&g + g.transpose()) * 0.5
}

/// A random Hurwitz matrix: shift a random matrix left of its spectral abscissa.
fn random_stable(rng: &mut StdRng, n: usize) -> DMatrix<f64> {
    let g = random_matrix(rng, n, n);
    let abscissa = g
        .complex_eigenvalues()
        .iter()
        .map(|z| z.re)
        .fold(f64::MIN, f64::max);
    g - DMatrix::identity(n, n) * (abscissa + rng.random_range(0.2..1.0))
}

#[test]
fn svec_layout_is_upper_triangle_column_by_column() {
    assert_eq!(svec_len(4), 10);
    // column 0: (0,0); column 1: (0,1),(1,1); column 2: (0,2),(1,2),(2,2); ...
    let expect = [
        (0, 0),
        (0, 1),
        (1, 1),
        (0, 2),
        (1, 2),
        (2, 2),
        (0, 3),
        (1, 3),
        (2, 3),
        (3, 3),
    ];
    for (k, &(i, j)) in expect.iter().enumerate() {
        assert_eq!(svec_index(i, j), k);
        assert_eq!(svec_index(j, i), k);
    }
}

#[test]
fn compiled_psd_block_is_scaled_upper_triangle() {
    // A constant 4x4 with distinct entries, constrained X - C >= 0 with X = 0 impossible to
    // mix up: the b vector must be svec(-C)*scale laid out as the convention says.
    let mut rng = StdRng::seed_from_u64(4);
    let c = random_symmetric(&mut rng, 4);
    let mut p = Problem::new();
    let t = p.scalar("t");
    // t*I - C >= 0  <=>  S = t I - C
    let s = t
        .expr()
        .kron_left(&DMatrix::identity(4, 4))
        .sub(&Expr::constant(&c))
        .unwrap();
    p.positive_definite("tI - C", s, 0.0).unwrap();
    let compiled = p.compile().unwrap();
    let block = &compiled.blocks[0];
    for col in 0..4 {
        for row in 0..=col {
            let k = block.first_row + svec_index(row, col);
            let factor = if row == col {
                1.0
            } else {
                std::f64::consts::SQRT_2
            };
            assert!((compiled.b[k] - block.scale * (-c[(row, col)]) * factor).abs() < 1e-14);
        }
    }
}

/// min tr(C X) s.t. X ⪰ 0, tr X = 1 equals λ_min(C): every off-diagonal entry matters, so a
/// wrong triangle or a missing √2 gives a wrong number.
#[test]
fn min_eigenvalue_sdp_on_dense_4x4_and_5x5() {
    let mut rng = StdRng::seed_from_u64(17);
    for n in [4usize, 5] {
        for _ in 0..3 {
            let c = random_symmetric(&mut rng, n);
            let mut p = Problem::new();
            let x = p.symmetric("X", n);
            p.positive_definite("X >= 0", x.expr(), 0.0).unwrap();
            let trace = (0..n).fold(Expr::scalar(0.0), |acc, i| {
                acc.add(&x.expr().sub_block(i, i, 1, 1).unwrap()).unwrap()
            });
            p.equal("tr X = 1", &trace, &Expr::scalar(1.0)).unwrap();
            let cx = x.expr().lmul(&c).unwrap();
            let obj = (0..n).fold(Expr::scalar(0.0), |acc, i| {
                acc.add(&cx.sub_block(i, i, 1, 1).unwrap()).unwrap()
            });
            p.minimize(obj).unwrap();
            let sol = p.solve().unwrap();
            assert_eq!(sol.status, Status::Solved);
            let lmin = c.clone().symmetric_eigen().eigenvalues.min();
            assert!(
                (sol.objective.unwrap() - lmin).abs() < 1e-6,
                "n={n}: {} vs {lmin}",
                sol.objective.unwrap()
            );
        }
    }
}

/// Lyapunov solution of AᵀP + PA = −I by the Kronecker form.
fn lyapunov(a: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    let i = DMatrix::<f64>::identity(n, n);
    let k = i.kronecker(&a.transpose()) + a.transpose().kronecker(&i);
    let rhs = DVector::from_iterator(
        n * n,
        (0..n * n).map(|idx| if idx % (n + 1) == 0 { -1.0 } else { 0.0 }),
    );
    let vec_p = k
        .lu()
        .solve(&rhs)
        .expect("A is Hurwitz so the Lyapunov operator is invertible");
    DMatrix::from_column_slice(n, n, vec_p.as_slice())
}

#[test]
fn min_trace_lyapunov_lmi_equals_lyapunov_solution() {
    let mut rng = StdRng::seed_from_u64(2014);
    for n in 2..=6 {
        let a = random_stable(&mut rng, n);
        let mut p = Problem::new();
        let pv = p.symmetric("P", n);
        let lyap = pv
            .expr()
            .lmul(&a.transpose())
            .unwrap()
            .add(&pv.expr().rmul(&a).unwrap())
            .unwrap();
        p.negative_semidefinite("AᵀP + PA + I ⪯ 0", lyap.add(&Expr::identity(n)).unwrap())
            .unwrap();
        p.positive_definite("P ⪰ 0", pv.expr(), 0.0).unwrap();
        let trace = (0..n).fold(Expr::scalar(0.0), |acc, i| {
            acc.add(&pv.expr().sub_block(i, i, 1, 1).unwrap()).unwrap()
        });
        p.minimize(trace).unwrap();
        let sol = p.solve().unwrap();
        assert_eq!(sol.status, Status::Solved, "n={n}");
        let want = lyapunov(&a).trace();
        let got = sol.objective.unwrap();
        assert!(((got - want) / want).abs() < 1e-6, "n={n}: {got} vs {want}");
        assert!(sol.verified(), "{:?}", sol.checks);
    }
}

#[test]
fn stability_of_an_unstable_matrix_is_reported_infeasible() {
    let a = DMatrix::from_row_slice(2, 2, &[0.5, 1.0, 0.0, -1.0]);
    let mut p = Problem::new();
    let pv = p.symmetric("P", 2);
    p.positive_definite("P ≻ 0", pv.expr(), 1e-3).unwrap();
    p.negative_definite(
        "AᵀP + PA ≺ 0",
        pv.expr().rmul(&a).unwrap().he().unwrap(),
        1e-3,
    )
    .unwrap();
    let sol = p.solve().unwrap();
    assert!(sol.status.is_infeasible(), "status {:?}", sol.status);
    assert!(!sol.verified());
}

#[test]
fn maximize_scalar_with_full_variable_and_equalities() {
    // maximise t subject to X (2x3 full) = M and t ≤ min singular-ish bound:
    // [[I, Xᵀ],[X, s I]] ⪰ 0  <=> s ≥ σ_max(X)²; maximise -s so s* = σ_max(M)².
    let m = DMatrix::from_row_slice(2, 3, &[1.0, 2.0, 0.0, -1.0, 0.5, 3.0]);
    let mut p = Problem::new();
    let x = p.full("X", 2, 3);
    let s = p.scalar("s");
    p.equal("X = M", &x.expr(), &Expr::constant(&m)).unwrap();
    let id3 = Expr::identity(3);
    let si = s.expr().kron_left(&DMatrix::identity(2, 2));
    let xe = x.expr();
    let lmi = Expr::sym_block(&[vec![Some(&id3)], vec![Some(&xe), Some(&si)]]).unwrap();
    p.positive_definite("Schur", lmi, 0.0).unwrap();
    p.maximize(s.expr().neg()).unwrap();
    let sol = p.solve().unwrap();
    assert_eq!(sol.status, Status::Solved);
    let smax = m.singular_values().max();
    assert!((sol.scalar(&s) - smax * smax).abs() < 1e-6);
    assert!((sol.value(&x) - &m).amax() < 1e-7);
    assert!((sol.objective.unwrap() + smax * smax).abs() < 1e-6);
}

#[test]
fn scalar_inequalities_bound_the_optimum() {
    let mut p = Problem::new();
    let a = p.scalar("a");
    let b = p.scalar("b");
    p.at_most("a ≤ 2", a.expr(), 2.0).unwrap();
    p.at_least("b ≥ -1", b.expr(), -1.0).unwrap();
    p.at_most("a + b ≤ 1.5", a.expr().add(&b.expr()).unwrap(), 1.5)
        .unwrap();
    p.maximize(a.expr().scale(2.0).sub(&b.expr()).unwrap())
        .unwrap();
    let sol = p.solve().unwrap();
    // optimum a = 2, b = -1 (a + b = 1 ≤ 1.5): 2·2 + 1 = 5
    assert!((sol.objective.unwrap() - 5.0).abs() < 1e-6);
    assert!(sol.verified());
}

#[test]
fn asymmetric_lmi_is_rejected_with_its_name() {
    let mut p = Problem::new();
    let x = p.full("X", 2, 2);
    let err = p.negative_definite("bad LMI", x.expr(), 0.0).unwrap_err();
    assert!(
        matches!(err, LmiError::Asymmetric { ref constraint, .. } if constraint == "bad LMI"),
        "{err}"
    );
    // He(X) is symmetric and accepted
    p.negative_definite("good LMI", x.expr().he().unwrap(), 0.0)
        .unwrap();
}

#[test]
fn shape_and_finiteness_errors_name_the_operation() {
    let mut p = Problem::new();
    let x = p.symmetric("P", 3);
    let err = x.expr().lmul(&DMatrix::zeros(2, 2)).unwrap_err();
    assert!(err.to_string().contains("lmul"), "{err}");
    let err = x.expr().add(&Expr::identity(2)).unwrap_err();
    assert!(err.to_string().contains("add"), "{err}");
    let mut nan = DMatrix::identity(3, 3);
    nan[(1, 2)] = f64::NAN;
    nan[(2, 1)] = f64::NAN;
    let err = p
        .negative_definite("nan LMI", x.expr().add(&Expr::constant(&nan)).unwrap(), 0.0)
        .unwrap_err();
    assert!(matches!(err, LmiError::NonFinite { .. }), "{err}");
    let err = p
        .negative_definite("rect", Expr::zeros(2, 3), 0.0)
        .unwrap_err();
    assert!(matches!(err, LmiError::NotSquare { .. }));
    let err = p.minimize(x.expr()).unwrap_err();
    assert!(matches!(err, LmiError::NotScalar { .. }));
    let err = p
        .negative_definite("neg margin", x.expr(), -1.0)
        .unwrap_err();
    assert!(matches!(err, LmiError::Setting(_)));
}

#[test]
fn strict_margin_is_enforced_and_rechecked() {
    // P ≻ 0 with margin 0.5 and trace minimised: P = 0.5 I exactly.
    let mut p = Problem::new();
    let pv = p.symmetric("P", 3);
    p.positive_definite("P ≻ 0.5 I", pv.expr(), 0.5).unwrap();
    let tr = (0..3).fold(Expr::scalar(0.0), |acc, i| {
        acc.add(&pv.expr().sub_block(i, i, 1, 1).unwrap()).unwrap()
    });
    p.minimize(tr).unwrap();
    let sol = p.solve().unwrap();
    assert!((sol.objective.unwrap() - 1.5).abs() < 1e-6);
    let check = &sol.checks[0];
    assert!(check.holds && check.margin_met);
    assert!((check.worst - 0.5).abs() < 1e-6);
}

#[test]
fn block_and_kron_helpers_have_the_right_values() {
    let mut p = Problem::new();
    let s = p.scalar("s");
    let a = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 3.0, 4.0]);
    let k = s.expr().kron_left(&a);
    let x = [2.0];
    assert_eq!(k.eval(&x), &a * 2.0);
    let kr = Expr::constant(&a).kron_right(&DMatrix::identity(2, 2));
    assert_eq!(kr.eval(&x), a.kronecker(&DMatrix::<f64>::identity(2, 2)));
    let d = Expr::diag(&[&Expr::identity(1), &Expr::constant(&a)]);
    assert_eq!(d.eval(&x)[(2, 1)], 3.0);
    assert_eq!(d.eval(&x)[(0, 1)], 0.0);
    let err = Expr::block(&[vec![Some(&Expr::identity(2)), Some(&Expr::identity(3))]]).unwrap_err();
    assert!(err.to_string().contains("height"), "{err}");
}
