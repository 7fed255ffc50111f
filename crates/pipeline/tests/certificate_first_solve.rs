//! The certificate's first solve, stopped early at `CERTIFICATE_GAP` (METHOD.md §6, "Stopping
//! early on the central path"), is wired into `certify` as the method says: a certificate it
//! gives is one solve (no search, no back-off) and says so (`lmi.stopped_at_gap`); one it does
//! not give still counts the first solve's iterations before the full solve's. The single-system
//! accuracy of that solve against the Hamiltonian H∞ norm is `synth/tests/certificate_gap.rs`.

use nalgebra::{DMatrix, SymmetricEigen};
use pipeline::case::Case;
use synth::certificate::{closed_loop_vertices, Law, CERTIFICATE_GAP, CERTIFICATE_P_BOUND};
use synth::scaling::{dissipation_vertex_max_eig, solve_dissipation_to_gap, Congruence};

#[test]
fn a_kept_first_solve_is_the_whole_certificate_and_a_refused_one_is_counted() {
    let (mut kept, mut refused) = (0, 0);
    for name in ["pendulum-ts", "three-tank"] {
        let case = Case::load(Some(name)).unwrap();
        let design = pipeline::law::design_case(&case).unwrap().design;
        let data = design.closed_loop();
        for (law, cert) in [
            (Law::Ftc, &design.certificate.ftc),
            (Law::NoFtc, &design.certificate.no_ftc),
        ] {
            assert!(cert.verified, "{name} {law:?}");
            let lb = cert.eta_lower_bound.unwrap();
            assert!(
                cert.eta >= lb * (1.0 - 1e-9),
                "{name} {law:?}: η below η_lb"
            );
            if cert.lmi.stopped_at_gap.is_some() {
                kept += 1;
                assert_eq!(cert.lmi.stopped_at_gap, Some(CERTIFICATE_GAP));
                assert_eq!(
                    (
                        cert.lmi.prior_iterations,
                        cert.lmi.back_off,
                        cert.lmi.search_status
                    ),
                    (0, None, None),
                    "{name} {law:?}: a kept first solve is the only solve"
                );
                assert_eq!(cert.lmi.status, lmi::Status::Solved);
                continue;
            }
            refused += 1;
            // the same first solve, posed as `certify` poses it, must indeed be one to refuse,
            // and its iterations are among the reported earlier ones, with the full search's
            let verts = closed_loop_vertices(&data, law).unwrap();
            let na = verts[0].a.nrows();
            let czz = DMatrix::identity(na, na);
            let a: Vec<DMatrix<f64>> = verts.iter().map(|v| v.a.clone()).collect();
            let av: Vec<&DMatrix<f64>> = a.iter().collect();
            let bv: Vec<&DMatrix<f64>> = verts.iter().map(|v| &v.b).collect();
            let sc = Congruence::for_dissipation(&a, &czz, lb);
            let near = solve_dissipation_to_gap(
                sc,
                &av,
                &bv,
                &czz,
                design.certificate_margin,
                Some(CERTIFICATE_P_BOUND),
                CERTIFICATE_GAP,
                |v| format!("vertex {v}"),
            )
            .unwrap();
            let worst = verts
                .iter()
                .map(|v| dissipation_vertex_max_eig(&near.p, &v.a, &v.b, &czz, near.gamma2))
                .fold(f64::NEG_INFINITY, f64::max);
            let p_min = SymmetricEigen::new(near.p.clone()).eigenvalues.min();
            assert!(
                near.solution.status != lmi::Status::Solved || worst >= 0.0 || p_min <= 0.0,
                "{name} {law:?}: a first solve that passes was not kept"
            );
            assert!(
                cert.lmi.prior_iterations > near.solution.iterations,
                "{name} {law:?}: {} earlier iterations do not count the first solve's {} and a search",
                cert.lmi.prior_iterations,
                near.solution.iterations
            );
        }
    }
    // both branches are exercised on these cases (pendulum-ts FTC and three-tank no FTC are
    // kept, the other two are not, on the machines measured)
    assert!(kept >= 1 && refused >= 1, "kept {kept}, refused {refused}");
}
