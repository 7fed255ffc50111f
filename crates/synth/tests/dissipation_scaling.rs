//! The scaled dissipation solve (`synth::scaling`, used by the L2 gain and the certificate of
//! METHOD.md §6): its answer must not depend on the coordinates the problem is written in
//! (the common-P bound is invariant under a change of state coordinates), near-duplicate
//! vertices are imposed once without changing the answer, and the certificate reports the
//! re-check of the ORIGINAL LMIs and a lower bound it can never beat.

mod common;
use common::vehicle_like_loop;
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use synth::certificate::{certify, closed_loop_vertices, Law};
use synth::hinf::hinf_norm;
use synth::scaling::{dissipation_vertex_max_eig, solve_dissipation};

fn random_matrix(rng: &mut StdRng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
}

fn random_stable(rng: &mut StdRng, n: usize) -> DMatrix<f64> {
    let g = random_matrix(rng, n, n) * 2.0;
    let abscissa = tsmodel::linalg::spectral_abscissa(&g).unwrap();
    g - DMatrix::identity(n, n) * (abscissa + rng.random_range(0.05..0.5))
}

/// Solves and re-checks every original vertex matrix in f64; returns γ and the relative
/// back-off of γ² the solve reports (0 when the optimum itself was returned): the answer lies
/// in `[γ_opt, γ_opt √(1 + δ)]` (`lmi::Problem::solve_backed_off`).
fn gamma_checked(a: &[DMatrix<f64>], b: &DMatrix<f64>, cz: &DMatrix<f64>) -> (f64, f64) {
    let czz = cz.transpose() * cz;
    let av: Vec<&DMatrix<f64>> = a.iter().collect();
    let bv = vec![b; a.len()];
    let gref = a
        .iter()
        .map(|ai| hinf_norm(ai, b, cz, 1e-10).unwrap().gamma)
        .fold(0.0, f64::max);
    let d = solve_dissipation(&av, &bv, &czz, 1e-8, gref, |v| format!("vertex {v}")).unwrap();
    assert!(d.solution.status.has_point(), "{:?}", d.solution.status);
    for ai in a {
        let e = dissipation_vertex_max_eig(&d.p, ai, b, &czz, d.gamma2);
        assert!(e < 0.0, "original vertex LMI not negative definite: {e:e}");
    }
    assert!(d.p.symmetric_eigenvalues().min() > 0.0);
    let g = d.gamma2.sqrt();
    assert!(
        g >= gref * (1.0 - 1e-9),
        "bound {g} below a vertex norm {gref}"
    );
    (g, d.solution.back_off.unwrap_or(0.0))
}

#[test]
fn common_bound_does_not_depend_on_state_coordinates() {
    // x = S x̄ with S spanning 10^±1.5 (entries of S⁻¹AS spanning 1e-3…1e3 relative):
    // (S⁻¹ A S, S⁻¹ B, C S) has the same L2 gain and the
    // same common-P bound (P̄ = Sᵀ P S). Both must be solved, verified and agree.
    let mut rng = StdRng::seed_from_u64(2026);
    for case in 0..12 {
        let n = rng.random_range(3..=6);
        let a1 = random_stable(&mut rng, n);
        let a2 = &a1 + random_matrix(&mut rng, n, n) * 0.05 - DMatrix::identity(n, n) * 0.1;
        let b = random_matrix(&mut rng, n, 2);
        let cz = random_matrix(&mut rng, 2, n);
        let s: Vec<f64> = (0..n)
            .map(|i| 10f64.powf(-1.5 + 3.0 * i as f64 / (n - 1) as f64))
            .collect();
        let sd = DMatrix::from_fn(n, n, |i, j| if i == j { s[i] } else { 0.0 });
        let si = DMatrix::from_fn(n, n, |i, j| if i == j { 1.0 / s[i] } else { 0.0 });
        let (plain, back_plain) = gamma_checked(&[a1.clone(), a2.clone()], &b, &cz);
        let (scaled, back_scaled) = gamma_checked(
            &[&si * &a1 * &sd, &si * &a2 * &sd],
            &(&si * &b),
            &(&cz * &sd),
        );
        // Both lie in [γ_opt, γ_opt √(1 + δ)] to the solver's accuracy (1e-4).
        let backed_off = (1.0 + back_plain.max(back_scaled)).sqrt() - 1.0;
        assert!(
            (plain - scaled).abs() <= (1e-4 + backed_off) * plain,
            "case {case}: {plain} in original coordinates, {scaled} in scaled ones \
             (back-offs {back_plain}, {back_scaled})"
        );
    }
}

#[test]
fn near_duplicate_vertices_are_imposed_once_and_change_nothing() {
    let mut rng = StdRng::seed_from_u64(3);
    let n = 4;
    let a = random_stable(&mut rng, n);
    let b = random_matrix(&mut rng, n, 1);
    let cz = DMatrix::identity(n, n);
    let czz = cz.transpose() * &cz;
    // The same matrix to the last bits (as two equal gains K_k give after rounding).
    let a_twin = a.map(|v| v * (1.0 + 1e-15));
    assert_ne!(a, a_twin);
    let gref = hinf_norm(&a, &b, &cz, 1e-10).unwrap().gamma;
    let one = solve_dissipation(&[&a], &[&b], &czz, 1e-8, gref, |_| "v".into()).unwrap();
    let two =
        solve_dissipation(&[&a, &a_twin], &[&b, &b], &czz, 1e-8, gref, |_| "v".into()).unwrap();
    assert_eq!((one.distinct, two.distinct), (1, 1));
    assert!((one.gamma2 - two.gamma2).abs() <= 1e-9 * one.gamma2);
    // Soundness does not rest on the merge: the twin is re-checked too.
    for m in [&a, &a_twin] {
        assert!(dissipation_vertex_max_eig(&two.p, m, &b, &czz, two.gamma2) < 0.0);
    }
    // A genuinely different vertex is kept.
    let other = &a - DMatrix::identity(n, n) * 1e-3;
    let kept =
        solve_dissipation(&[&a, &other], &[&b, &b], &czz, 1e-8, gref, |_| "v".into()).unwrap();
    assert_eq!(kept.distinct, 2);
}

#[test]
fn certificate_reports_the_original_recheck_and_never_beats_the_vertex_norms() {
    for law in [Law::Ftc, Law::NoFtc] {
        let data = vehicle_like_loop(-0.002, 0.0);
        let c = certify(&data, law, None, 1e-7).unwrap();
        assert!(c.verified, "{law:?}: {c:?}");
        // The report's re-check is that of the unscaled vertex matrices.
        assert_eq!(
            c.lmi.worst_eigenvalue,
            Some(c.worst_eigenvalue.max(-c.min_eig_p))
        );
        assert!(c.lmi.verified && c.worst_eigenvalue < 0.0);
        // Independent lower bound: every vertex's H∞ norm (Hamiltonian), recomputed here.
        let verts = closed_loop_vertices(&data, law).unwrap();
        let na = verts[0].a.nrows();
        let lb = verts
            .iter()
            .map(|v| {
                hinf_norm(&v.a, &v.b, &DMatrix::identity(na, na), 1e-10)
                    .unwrap()
                    .gamma
            })
            .fold(0.0, f64::max);
        let reported = c.eta_lower_bound.unwrap();
        assert!((reported - lb).abs() <= 1e-6 * lb, "{reported} vs {lb}");
        assert!(c.eta >= lb * (1.0 - 1e-9), "η = {} below {lb}", c.eta);
        // Equal gains make the k-vertices equal: half the LMIs are imposed.
        assert_eq!((c.vertices, c.lmi.lmis), (verts.len(), verts.len() / 2));
        // Gains equal but for rounding give the same certificate, still re-checked on all.
        let twin = certify(&vehicle_like_loop(-0.002, 1e-15), law, None, 1e-7).unwrap();
        assert!(twin.verified);
        assert_eq!(twin.lmi.lmis, verts.len() / 2);
        // both within their reported back-offs of the same optimum (η² backed off by δ)
        let backed_off = (1.0 + c.lmi.back_off.unwrap_or(0.0))
            .max(1.0 + twin.lmi.back_off.unwrap_or(0.0))
            .sqrt()
            - 1.0;
        assert!(
            (twin.eta - c.eta).abs() <= (1e-4 + backed_off) * c.eta,
            "{law:?}: η {} vs twin {} (back-offs {:?}, {:?})",
            c.eta,
            twin.eta,
            c.lmi.back_off,
            twin.lmi.back_off
        );
    }
}

#[test]
fn an_unattained_optimum_is_certified_just_above_it() {
    // On this loop the minimal η is approached only as P grows: the minimiser's point sat on
    // the boundary (status "almost solved", worst re-checked eigenvalue +2.2e-5, not verified).
    // With η² fixed a little above the optimum the feasibility point lies inside: verified, and
    // η within 10 % of the optimum and never below the vertex H∞ norms.
    let data = vehicle_like_loop(-0.05, 0.2);
    let cert = certify(&data, Law::Ftc, None, 1e-7).unwrap();
    assert!(cert.verified, "{cert:?}");
    assert!(cert.worst_eigenvalue < 0.0);
    let lower = cert.eta_lower_bound.unwrap();
    assert!(
        cert.eta >= lower * (1.0 - 1e-9),
        "η = {} < {lower}",
        cert.eta
    );
    assert!(
        cert.eta <= lower * 1.1,
        "η = {} vs lower bound {lower}",
        cert.eta
    );
}

#[test]
fn a_bounded_certificate_is_a_restriction_that_attains_its_optimum() {
    // P̃ ⪯ p̄ I only removes points: η(p̄) never falls below the vertex H∞ norms nor rises as p̄
    // grows, and the bound holds at the answer (re-checked here in f64, in the scaled
    // coordinates it is stated in), as does every original vertex LMI.
    use synth::scaling::{solve_dissipation_bounded, Congruence};
    let data = vehicle_like_loop(-0.05, 0.2);
    let verts = closed_loop_vertices(&data, Law::Ftc).unwrap();
    let na = verts[0].a.nrows();
    let cz = DMatrix::identity(na, na);
    let lb = verts
        .iter()
        .map(|v| hinf_norm(&v.a, &v.b, &cz, 1e-10).unwrap().gamma)
        .fold(0.0, f64::max);
    let a: Vec<DMatrix<f64>> = verts.iter().map(|v| v.a.clone()).collect();
    let av: Vec<&DMatrix<f64>> = a.iter().collect();
    let bv: Vec<&DMatrix<f64>> = verts.iter().map(|v| &v.b).collect();
    let sc = Congruence::for_dissipation(&a, &cz, lb);
    let mut last = f64::INFINITY;
    for bound in [1e2, 1e3, 1e4] {
        let d =
            solve_dissipation_bounded(sc.clone(), &av, &bv, &cz, 1e-7, None, Some(bound), |v| {
                format!("vertex {v}")
            })
            .unwrap();
        if !d.solution.status.has_point() {
            // a bound too small for any certificate; a larger one can only add points
            assert!(
                last.is_infinite(),
                "p̄ = {bound:e} lost the certificate of a smaller p̄"
            );
            continue;
        }
        let scaled = sc.t.transpose() * &d.p * &sc.t;
        let top = nalgebra::SymmetricEigen::new(scaled).eigenvalues.max();
        assert!(top <= bound * (1.0 + 1e-7), "P̃ reaches {top:e} > {bound:e}");
        let eta = d.gamma2.sqrt();
        assert!(eta >= lb * (1.0 - 1e-9), "η = {eta} below {lb}");
        // η_opt(p̄) cannot rise as p̄ grows; the answer lies within its back-off above it
        let backed_off = (1.0 + d.solution.back_off.unwrap_or(0.0)).sqrt();
        assert!(
            eta <= last * backed_off * (1.0 + 1e-6),
            "η = {eta} rose above {last} as p̄ grew"
        );
        for v in &verts {
            let e = dissipation_vertex_max_eig(&d.p, &v.a, &v.b, &cz, d.gamma2);
            assert!(e < 0.0, "p̄ = {bound:e}: vertex LMI {e:e}");
        }
        last = eta;
    }
    assert!(last.is_finite(), "no bound up to 1e4 gave a certificate");
}
