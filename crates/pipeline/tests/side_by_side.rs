//! `design_back_end` solves the observer beside the controller and the two certificates side by
//! side (`pipeline::design::certify_both`). That is sound only because the solves share nothing
//! and are deterministic: these tests solve the same stages one after another, on the calling
//! thread, and ask for bit-identical answers (gains, certificates, η, iteration counts).

use pipeline::case::Case;
use synth::certificate::{certify, Law};
use synth::observer::design_observer;

fn same_matrix(what: &str, a: &nalgebra::DMatrix<f64>, b: &nalgebra::DMatrix<f64>) {
    assert_eq!(a.shape(), b.shape(), "{what}: shapes differ");
    for (x, y) in a.iter().zip(b.iter()) {
        assert_eq!(x.to_bits(), y.to_bits(), "{what}: {x} against {y}");
    }
}

#[test]
fn side_by_side_stages_give_the_answers_of_sequential_calls() {
    // two [ts] cases (no tyre fit, so the test is quick) with different observer structures
    for name in ["pendulum-ts", "three-tank"] {
        let case = Case::load(Some(name)).unwrap();
        let design = pipeline::law::design_case(&case).unwrap().design;
        // as `design_back_end` poses it: a measured premise keeps only the matched pairs
        let options = synth::observer::ObserverOptions {
            premise_measured: design.measured_premise.is_some(),
            ..case.observer.clone()
        };
        let observer = design_observer(&design.plant, &options).unwrap();
        for (j, (a, b)) in observer.k.iter().zip(&design.observer.k).enumerate() {
            same_matrix(&format!("{name}: observer K_{j}"), a, b);
        }
        same_matrix(
            &format!("{name}: observer T"),
            &observer.t,
            &design.observer.t,
        );
        assert_eq!(observer.lmi.iterations, design.observer.lmi.iterations);

        // the controller, solved beside the observer, as the [ts] front end poses it
        let controller = synth::controller::design_controller_robust(
            &design.plant.a,
            &design.plant.b,
            &[],
            &design.plant.c,
            &case.controller,
        )
        .unwrap();
        for (k, (a, b)) in controller.k.iter().zip(&design.controller.k).enumerate() {
            same_matrix(&format!("{name}: controller K_{k}"), a, b);
        }
        assert_eq!(controller.lmi.iterations, design.controller.lmi.iterations);

        let data = design.closed_loop();
        let margin = design.certificate_margin;
        for (law, stored) in [
            (Law::Ftc, &design.certificate.ftc),
            (Law::NoFtc, &design.certificate.no_ftc),
        ] {
            let alone = certify(&data, law, None, margin).unwrap();
            assert!(alone.verified, "{name} {law:?}: not verified");
            assert_eq!(
                alone.eta.to_bits(),
                stored.eta.to_bits(),
                "{name} {law:?}: η"
            );
            same_matrix(&format!("{name} {law:?}: P"), &alone.p, &stored.p);
            assert_eq!(alone.lmi.iterations, stored.lmi.iterations);
            assert_eq!(alone.lmi.prior_iterations, stored.lmi.prior_iterations);
        }
        // and the pair as `tsftc bench` times it
        let (ftc, no_ftc) = pipeline::design::certify_both(&data, margin);
        assert_eq!(
            ftc.unwrap().eta.to_bits(),
            design.certificate.ftc.eta.to_bits()
        );
        assert_eq!(
            no_ftc.unwrap().eta.to_bits(),
            design.certificate.no_ftc.eta.to_bits()
        );
    }
}
