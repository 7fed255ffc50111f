//! For a single vertex (r = 1) the bounded-real LMI bound is exact: it must equal the H∞ norm
//! computed independently by Hamiltonian bisection.

use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use synth::analysis::{common_quadratic_stability, l2_gain};
use synth::hinf::hinf_norm;
use tsmodel::linalg::spectral_abscissa;

fn random_matrix(rng: &mut StdRng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
}

fn random_stable(rng: &mut StdRng, n: usize) -> DMatrix<f64> {
    let g = random_matrix(rng, n, n) * 2.0;
    let abscissa = spectral_abscissa(&g).unwrap();
    g - DMatrix::identity(n, n) * (abscissa + rng.random_range(0.1..1.0))
}

#[test]
fn bounded_real_lemma_matches_hamiltonian_bisection() {
    let mut rng = StdRng::seed_from_u64(41);
    for n in 2..=8 {
        for &(inputs, outputs) in &[(1usize, 1usize), (2, 3), (3, 2)] {
            let a = random_stable(&mut rng, n);
            let b = random_matrix(&mut rng, n, inputs);
            let c = random_matrix(&mut rng, outputs, n);
            let exact = hinf_norm(&a, &b, &c, 1e-10).unwrap().gamma;
            let lmi = l2_gain(std::slice::from_ref(&a), &b, &c)
                .unwrap()
                .unwrap_or_else(|| panic!("n={n}: stable system has no bound"));
            let rel = (lmi.gamma - exact).abs() / exact;
            assert!(
                rel < 1e-5,
                "n={n} in={inputs} out={outputs}: LMI {} vs Hamiltonian {exact} (rel {rel:.2e})",
                lmi.gamma
            );
            assert!(lmi.lmi.verified);
            assert!(lmi.lmi.worst_eigenvalue.unwrap() < 0.0);
        }
    }
}

#[test]
fn common_bound_over_vertices_dominates_each_vertex_norm() {
    let mut rng = StdRng::seed_from_u64(7);
    let n = 3;
    let a1 = random_stable(&mut rng, n);
    let a2 = &a1 + random_matrix(&mut rng, n, n) * 0.1;
    let b = random_matrix(&mut rng, n, 1);
    let c = DMatrix::identity(n, n);
    if !common_quadratic_stability(&[a1.clone(), a2.clone()])
        .unwrap()
        .stable
    {
        return; // the perturbation was too large for a common P; nothing to compare
    }
    let common = l2_gain(&[a1.clone(), a2.clone()], &b, &c)
        .unwrap()
        .unwrap()
        .gamma;
    for a in [&a1, &a2] {
        let exact = hinf_norm(a, &b, &c, 1e-10).unwrap().gamma;
        assert!(
            common >= exact * (1.0 - 1e-6),
            "common bound {common} below a vertex norm {exact}"
        );
    }
}

/// Shorten–Narendra (2003): two Hurwitz 2×2 matrices have a common quadratic Lyapunov
/// function iff A1·A2 and A1·A2⁻¹ have no eigenvalue on the closed negative real axis.
fn shorten_narendra(a1: &DMatrix<f64>, a2: &DMatrix<f64>) -> bool {
    let neg_real = |m: DMatrix<f64>| {
        tsmodel::linalg::eigenvalues(&m)
            .unwrap()
            .iter()
            .any(|z| z.im.abs() < 1e-12 && z.re < 0.0)
    };
    let inv = a2.clone().try_inverse().unwrap();
    !neg_real(a1 * a2) && !neg_real(a1 * inv)
}

#[test]
fn quadratic_stability_lmi_agrees_with_shorten_narendra_for_2x2_pairs() {
    let mut rng = StdRng::seed_from_u64(99);
    let (mut yes, mut no) = (0, 0);
    for _ in 0..60 {
        let a1 = random_stable(&mut rng, 2);
        let a2 = random_stable(&mut rng, 2) * 3.0;
        let exact = shorten_narendra(&a1, &a2);
        let lmi = common_quadratic_stability(&[a1.clone(), a2.clone()])
            .unwrap()
            .stable;
        // Pairs right at the boundary can go either way numerically; skip those.
        let margin_ok = {
            let s1 = common_quadratic_stability(&[
                a1.clone() * 1.0,
                &a2 + DMatrix::identity(2, 2) * 0.02,
            ])
            .unwrap()
            .stable;
            let s2 =
                common_quadratic_stability(&[a1.clone(), &a2 - DMatrix::identity(2, 2) * 0.02])
                    .unwrap()
                    .stable;
            s1 == s2
        };
        if !margin_ok {
            continue;
        }
        assert_eq!(lmi, exact, "A1 = {a1}, A2 = {a2}");
        if exact {
            yes += 1
        } else {
            no += 1
        }
    }
    assert!(
        yes > 5 && no > 5,
        "both outcomes exercised: {yes} with, {no} without a common P"
    );
}

#[test]
fn paper_printed_vertices_have_no_common_quadratic_lyapunov_function() {
    // The A_j blocks of the paper's printed S_1, S_2 (Section 4).
    let a1 = DMatrix::from_row_slice(2, 2, &[-6.9425, -0.8758, 26.8958, -7.7952]);
    let a2 = DMatrix::from_row_slice(2, 2, &[-0.4751, -0.9968, 0.6997, -0.4918]);
    assert!(!shorten_narendra(&a1, &a2));
    assert!(!common_quadratic_stability(&[a1, a2]).unwrap().stable);
}
