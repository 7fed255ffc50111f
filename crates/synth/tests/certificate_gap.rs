//! The certificate's first solve stops on the central path at the gap `CERTIFICATE_GAP`
//! (`synth::scaling::solve_dissipation_to_gap`, METHOD.md §6). For ONE system the common-P
//! bounded-real bound is exact (KYP lemma): its optimum is the H∞ norm, which the Hamiltonian
//! bisection of `synth::hinf` computes independently of any LMI. So on single systems a kept
//! answer — `Solved` and through the strict f64 re-check — must lie between the H∞ norm and
//! the norm plus what the gap, the margin and the bound on P̃ allow.

use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use synth::certificate::{CERTIFICATE_GAP, CERTIFICATE_P_BOUND};
use synth::hinf::hinf_norm;
use synth::scaling::{dissipation_vertex_max_eig, solve_dissipation_to_gap, Congruence};

fn random_matrix(rng: &mut StdRng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
}

#[test]
fn a_kept_answer_on_one_system_is_its_hinf_norm_to_the_gap() {
    let mut rng = StdRng::seed_from_u64(11);
    let (mut kept, mut tried, mut worst_excess) = (0, 0, 0.0f64);
    for case in 0..60 {
        let n = rng.random_range(2..=6);
        let nb = rng.random_range(1..=3);
        let g = random_matrix(&mut rng, n, n) * 2.0;
        let abscissa = tsmodel::linalg::spectral_abscissa(&g).unwrap();
        let a = g - DMatrix::identity(n, n) * (abscissa + rng.random_range(0.05..1.0));
        let b = random_matrix(&mut rng, n, nb);
        let cz = if case % 2 == 0 {
            DMatrix::identity(n, n)
        } else {
            random_matrix(&mut rng, 2, n)
        };
        let czz = cz.transpose() * &cz;
        let norm = hinf_norm(&a, &b, &cz, 1e-12).unwrap().gamma;
        let sc = Congruence::for_dissipation(std::slice::from_ref(&a), &czz, norm);
        let d = solve_dissipation_to_gap(
            sc,
            &[&a],
            &[&b],
            &czz,
            1e-7, // the certificate's default margin
            Some(CERTIFICATE_P_BOUND),
            CERTIFICATE_GAP,
            |_| "v".into(),
        )
        .unwrap();
        tried += 1;
        let recheck = dissipation_vertex_max_eig(&d.p, &a, &b, &czz, d.gamma2);
        if d.solution.status != lmi::Status::Solved || recheck >= 0.0 {
            continue;
        }
        kept += 1;
        let gamma = d.gamma2.sqrt();
        let excess = gamma / norm - 1.0;
        worst_excess = worst_excess.max(excess);
        // never below the exact norm: a point the re-check keeps is a true certificate
        assert!(
            gamma >= norm * (1.0 - 1e-9),
            "case {case}: γ {gamma} below the H∞ norm {norm}"
        );
        // γ̃² = (γ/‖G‖∞)² is within the gap of a dual bound of the margined problem, whose
        // optimum lies a little above 1 (the margin's share), so γ is within about half the gap
        // plus that share (7.5e-7 at worst here); the bound is the full gap. A back-off of 10⁻³
        // (the smallest of `lmi::BACK_OFFS`) would be 5·10⁻⁴ here.
        assert!(
            excess <= CERTIFICATE_GAP,
            "case {case}: γ {gamma} is {excess:.2e} above the H∞ norm {norm}"
        );
    }
    // The first solve exists to spare the full one: on these well-conditioned systems it must
    // be kept at least three times in four (56 of 60 when measured; the rest end `Solved` with
    // a point the strict re-check refuses — three of the four below the exact norm, feasible
    // only to the solver's tolerance — and the certificate goes on to the full solve).
    assert!(
        4 * kept >= 3 * tried,
        "kept {kept} of {tried} (worst excess {worst_excess:.2e})"
    );
}
