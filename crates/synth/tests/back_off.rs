//! `lmi::Problem::solve_backed_off` on the bounded-real lemma (minimise γ², METHOD.md §6):
//!
//! - on one random SISO system the plain solve is clean, and the back-off must leave it alone:
//!   the answer is the optimum, the exact H∞ norm (Hamiltonian method, `synth::hinf`,
//!   independent of any LMI);
//! - on the closed-loop vertices of vehicle-like FTC loops (Cz = I, common P) the optimum is
//!   degenerate and the plain solve stalls short of `Solved`; the backed-off answer must end
//!   `Solved`, pass the strict f64 re-check (redone here from P and γ² alone), and lie between
//!   the largest vertex H∞ norm (a lower bound of any common-P γ) and the plain optimum raised
//!   by the back-off it reports.

use lmi::{Expr, Problem, Status};
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
mod common;
use synth::certificate::{certify, closed_loop_vertices, Law};
use synth::hinf::hinf_norm;
use synth::scaling::dissipation_vertex_max_eig;

fn random_matrix(rng: &mut StdRng, r: usize, c: usize) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0))
}

/// `[[He(P A_v) + CᵀC, P B_v], [*, −γ² I]] ≺ 0` for every vertex, `P ≻ 0`, minimise γ², at
/// tight tolerances.
fn bounded_real(
    vertices: &[(DMatrix<f64>, DMatrix<f64>)],
    c: &DMatrix<f64>,
) -> (Problem, lmi::Var, lmi::Var) {
    let (n, nb) = (vertices[0].0.nrows(), vertices[0].1.ncols());
    let mut prob = Problem::new();
    prob.settings.tol_feas = 1e-10;
    prob.settings.tol_gap_abs = 1e-10;
    prob.settings.tol_gap_rel = 1e-10;
    let p = prob.symmetric("P", n);
    let g = prob.scalar("γ²");
    prob.positive_definite("P ≻ 0", p.expr(), 1e-8).unwrap();
    for (v, (a, b)) in vertices.iter().enumerate() {
        let top = p
            .expr()
            .rmul(a)
            .and_then(|x| x.he())
            .and_then(|x| x.add(&Expr::constant(&(c.transpose() * c))))
            .unwrap();
        let pb = p.expr().rmul(b).unwrap();
        let minus_g = g.expr().kron_left(&DMatrix::identity(nb, nb)).neg();
        let m = Expr::sym_block(&[vec![Some(&top)], vec![Some(&pb.t()), Some(&minus_g)]]).unwrap();
        prob.negative_definite(&format!("vertex {v}"), m, 1e-8)
            .unwrap();
    }
    prob.minimize(g.expr()).unwrap();
    (prob, p, g)
}

/// The strict re-check of every vertex at the answer, from P and γ² alone.
fn recheck(
    sol: &lmi::Solution,
    p: &lmi::Var,
    g: &lmi::Var,
    vertices: &[(DMatrix<f64>, DMatrix<f64>)],
    c: &DMatrix<f64>,
) -> f64 {
    let (pv, g2) = (sol.value(p), sol.scalar(g));
    vertices
        .iter()
        .map(|(a, b)| dissipation_vertex_max_eig(&pv, a, b, &(c.transpose() * c), g2))
        .fold(f64::NEG_INFINITY, f64::max)
}

#[test]
fn a_clean_solve_is_left_alone_and_is_the_hinf_norm() {
    let mut rng = StdRng::seed_from_u64(11);
    for case in 0..20 {
        let n = rng.random_range(2..=5);
        let g0 = random_matrix(&mut rng, n, n) * 2.0;
        let abscissa = tsmodel::linalg::spectral_abscissa(&g0).unwrap();
        let a = g0 - DMatrix::identity(n, n) * (abscissa + rng.random_range(0.1..1.0));
        let b = random_matrix(&mut rng, n, 1);
        let c = random_matrix(&mut rng, 1, n);
        let exact = hinf_norm(&a, &b, &c, 1e-12).unwrap().gamma;
        let vertices = [(a, b)];
        let (prob, p, g) = bounded_real(&vertices, &c);
        let plain = prob.solve().unwrap();
        let sol = prob.solve_backed_off(1e-4).unwrap();
        assert_eq!(sol.status, Status::Solved, "case {case}: {:?}", sol.status);
        assert!(sol.verified(), "case {case}: {:?}", sol.first_failure());
        assert!(recheck(&sol, &p, &g, &vertices, &c) < 0.0, "case {case}");
        if plain.status == Status::Solved && plain.verified() {
            assert!(
                sol.back_off.is_none() && sol.prior.is_empty(),
                "case {case}"
            );
            assert_eq!(sol.x, plain.x, "case {case}: a clean solve was replaced");
        }
        let gamma = sol.scalar(&g).sqrt();
        let delta = sol.back_off.unwrap_or(0.0);
        assert!(
            gamma >= exact * (1.0 - 1e-6),
            "case {case}: γ {gamma} < ‖G‖∞ {exact}"
        );
        assert!(
            gamma <= exact * (1.0 + delta).sqrt() * (1.0 + 1e-4),
            "case {case}: γ {gamma} above ‖G‖∞ {exact} backed off by {delta}"
        );
    }
}

#[test]
fn a_degenerate_optimum_is_backed_off_solved_and_verified() {
    // Through the certificate (`synth::certificate::certify`: the scaled dissipation solve,
    // P̃ bounded first), as `tsftc design` runs it.
    let mut backed = 0;
    for (gain, twin) in [(-0.05, 0.2), (-0.002, 0.0), (-0.02, 0.5), (-0.1, 0.1)] {
        let data = common::vehicle_like_loop(gain, twin);
        for law in [Law::Ftc, Law::NoFtc] {
            let verts = closed_loop_vertices(&data, law).unwrap();
            let na = verts[0].a.nrows();
            let czz = DMatrix::identity(na, na);
            let lower = verts
                .iter()
                .map(|v| hinf_norm(&v.a, &v.b, &czz, 1e-12).unwrap().gamma)
                .fold(0.0, f64::max);
            let c = certify(&data, law, None, 1e-7).unwrap();
            let what = format!("gain {gain}, twin {twin}, {law:?}");
            assert_eq!(c.lmi.status, Status::Solved, "{what}: {:?}", c.lmi);
            assert!(c.verified && c.lmi.verified, "{what}: {c:?}");
            // this test's own re-check, from P and η alone
            let worst = verts
                .iter()
                .map(|v| dissipation_vertex_max_eig(&c.p, &v.a, &v.b, &czz, c.eta * c.eta))
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(worst < 0.0, "{what}: λ_max = {worst:e}");
            assert!(
                c.eta >= lower * (1.0 - 1e-9),
                "{what}: η {} < {lower}",
                c.eta
            );
            if c.lmi.back_off.is_some() {
                backed += 1;
                assert!(
                    c.lmi.search_status.is_some() && c.lmi.prior_iterations > 0,
                    "{what}"
                );
            }
        }
    }
    // these optima are degenerate: the back-off, not the plain solve, is what is tested here
    assert!(backed >= 4, "only {backed} of 8 loops backed off");
}

/// The record of a solve, to compare two answers' histories.
fn history(sol: &lmi::Solution) -> Vec<(Status, u32, Option<f64>)> {
    sol.prior
        .iter()
        .map(|p| (p.status, p.iterations, p.back_off))
        .collect()
}

#[test]
fn back_offs_solved_at_once_give_the_answer_of_back_offs_in_turn() {
    // `Problem::set_concurrent_back_offs` (the paper observer) solves the second back-off beside
    // the first. The answer must be the one the forms give one after another, whether the
    // first form succeeds (the default schedule on most of these loops) or fails (a level
    // δ = 10⁻¹² above the optimum, inside the solver's tolerance, cannot end `Solved` and
    // verified), bit for bit, with the same record of earlier solves.
    let (mut first_kept, mut second_kept) = (0, 0);
    for (gain, twin) in [(-0.05, 0.2), (-0.002, 0.0), (-0.02, 0.5), (-0.1, 0.1)] {
        let data = common::vehicle_like_loop(gain, twin);
        for law in [Law::Ftc, Law::NoFtc] {
            let verts = closed_loop_vertices(&data, law).unwrap();
            let na = verts[0].a.nrows();
            let vertices: Vec<_> = verts.iter().map(|v| (v.a.clone(), v.b.clone())).collect();
            let (mut prob, _, _) = bounded_real(&vertices, &DMatrix::identity(na, na));
            for schedule in [&lmi::BACK_OFFS[..], &[(1e-12, false), (1e-2, true)][..]] {
                let what = format!("gain {gain}, twin {twin}, {law:?}, {schedule:?}");
                prob.set_back_offs(schedule).unwrap();
                prob.set_concurrent_back_offs(false);
                let in_turn = prob.solve_backed_off(1e-4).unwrap();
                prob.set_concurrent_back_offs(true);
                let at_once = prob.solve_backed_off(1e-4).unwrap();
                assert_eq!(at_once.x, in_turn.x, "{what}: another point");
                assert_eq!(at_once.status, in_turn.status, "{what}");
                assert_eq!(at_once.back_off, in_turn.back_off, "{what}");
                assert_eq!(history(&at_once), history(&in_turn), "{what}");
                assert!(in_turn.unused.is_empty(), "{what}");
                match in_turn.back_off {
                    Some(d) if d == schedule[0].0 => {
                        first_kept += 1;
                        // the second form did run beside the first, and only once
                        assert_eq!(at_once.unused.len(), 1, "{what}: no solve ran ahead");
                        assert_eq!(at_once.unused[0].back_off, Some(schedule[1].0), "{what}");
                        // not with a time limit, where contention could decide the answer
                        prob.settings.time_limit = Some(60.0);
                        let limited = prob.solve_backed_off(1e-4).unwrap();
                        prob.settings.time_limit = None;
                        assert!(
                            limited.unused.is_empty(),
                            "{what}: ran ahead under a time limit"
                        );
                    }
                    Some(d) if d == schedule[1].0 => {
                        second_kept += 1;
                        // the form solved ahead is the one used, not solved again
                        assert!(at_once.unused.is_empty(), "{what}: {:?}", at_once.unused);
                    }
                    _ => {}
                }
            }
        }
    }
    // both branches of the concurrent path are exercised (measured: 3 and 13)
    assert!(
        first_kept >= 2 && second_kept >= 8,
        "first form kept {first_kept}, second {second_kept} times"
    );
}

#[test]
fn failed_back_offs_are_counted_whichever_point_is_returned() {
    // With a schedule whose only form fails, the first point (or a re-centring) is returned;
    // the failed form's iterations still belong to the answer's cost, and the report does not
    // call that form the search.
    let data = common::vehicle_like_loop(-0.05, 0.2);
    let verts = closed_loop_vertices(&data, Law::Ftc).unwrap();
    let na = verts[0].a.nrows();
    let vertices: Vec<_> = verts.iter().map(|v| (v.a.clone(), v.b.clone())).collect();
    let (mut prob, _, _) = bounded_real(&vertices, &DMatrix::identity(na, na));
    prob.set_back_offs(&[(1e-12, false)]).unwrap();
    let sol = prob.solve_backed_off(1e-4).unwrap();
    assert_eq!(sol.back_off, None, "the tiny level was expected to fail");
    let failed: Vec<_> = sol
        .prior
        .iter()
        .filter(|p| p.back_off == Some(1e-12))
        .collect();
    assert_eq!(failed.len(), 1, "{:?}", history(&sol));
    assert!(failed[0].iterations > 0);
    assert!(sol.total_iterations() >= sol.iterations + failed[0].iterations);
    let report = synth::LmiReport::from_solution(&sol);
    assert_eq!(
        report.prior_iterations,
        sol.total_iterations() - sol.iterations
    );
    // a search is reported only when a first solve precedes the kept point (a re-centring)
    let first_is_prior = sol.prior.iter().any(|p| p.back_off.is_none());
    assert_eq!(
        report.search_status.is_some(),
        first_is_prior,
        "{:?}",
        history(&sol)
    );
}

#[test]
fn a_back_off_schedule_is_checked() {
    let (mut prob, _, _) = bounded_real(
        &[(DMatrix::identity(1, 1) * -1.0, DMatrix::identity(1, 1))],
        &DMatrix::identity(1, 1),
    );
    for bad in [
        &[][..],
        &[(0.0, false)][..],
        &[(f64::NAN, true)][..],
        &[(1e-2, true), (-1e-3, false)][..],
    ] {
        let err = prob.set_back_offs(bad).unwrap_err();
        assert!(
            matches!(&err, lmi::LmiError::Setting(m) if m.contains("back-offs")),
            "{bad:?}: {err}"
        );
    }
    prob.set_back_offs(&lmi::BACK_OFFS).unwrap();
}
