//! The vehicle against its own linearisation, and the fitted T–S model against the tyre curves.

use vehicle::*;

fn paper_vehicle() -> SingleTrack {
    SingleTrack::new(&VehicleParams::default(), &TyreParams::default(), 1000.0).unwrap()
}

/// Jacobian of the nonlinear model at the origin by central differences.
fn jacobian(v: &SingleTrack) -> ([[f64; 2]; 2], [f64; 2]) {
    let h = 1e-7;
    let mut a = [[0.0; 2]; 2];
    for k in 0..2 {
        let mut xp = [0.0; 2];
        let mut xm = [0.0; 2];
        xp[k] = h;
        xm[k] = -h;
        let (fp, fm) = (v.derivatives(xp, 0.0, 0.0), v.derivatives(xm, 0.0, 0.0));
        for i in 0..2 {
            a[i][k] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    let (fp, fm) = (
        v.derivatives([0.0; 2], h, 0.0),
        v.derivatives([0.0; 2], -h, 0.0),
    );
    (
        a,
        [(fp[0] - fm[0]) / (2.0 * h), (fp[1] - fm[1]) / (2.0 * h)],
    )
}

#[test]
fn eq9_matrices_are_the_jacobian_of_the_nonlinear_model_with_the_linear_stiffness() {
    let v = paper_vehicle();
    let p = &v.params;
    let (a9, b9) = vertex_matrices(p, p.c_f10, p.c_r10);
    let (aj, bj) = jacobian(&v);
    for i in 0..2 {
        for k in 0..2 {
            assert!(
                (a9[(i, k)] - aj[i][k]).abs() < 1e-6 * (1.0 + a9[(i, k)].abs()),
                "A[{i}][{k}]: {} vs {}",
                a9[(i, k)],
                aj[i][k]
            );
        }
        assert!((b9[(i, 0)] - bj[i]).abs() < 1e-6 * (1.0 + b9[(i, 0)].abs()));
    }
}

#[test]
fn small_inputs_nonlinear_and_linear_rule_models_agree_to_first_order() {
    let v = paper_vehicle();
    let p = &v.params;
    let (a, b) = vertex_matrices(p, p.c_f10, p.c_r10);
    for &eps in &[1e-3, 1e-4] {
        let (x, delta) = ([0.5 * eps, -eps], 0.7 * eps);
        let nl = v.derivatives(x, delta, 0.0);
        let lin = [
            a[(0, 0)] * x[0] + a[(0, 1)] * x[1] + b[(0, 0)] * delta,
            a[(1, 0)] * x[0] + a[(1, 1)] * x[1] + b[(1, 0)] * delta,
        ];
        // the difference is second order (the tyre curve is odd, so in fact third order)
        for i in 0..2 {
            assert!(
                (nl[i] - lin[i]).abs() < 50.0 * eps * eps * (1.0 + lin[i].abs() / eps),
                "eps {eps}: {nl:?} vs {lin:?}"
            );
        }
    }
}

#[test]
fn disturbance_enters_the_yaw_rate_in_knm() {
    let v = paper_vehicle();
    let d = v.derivatives([0.0; 2], 0.0, 1.5);
    assert_eq!(d[0], 0.0);
    assert!((d[1] - 1500.0 / 3000.0).abs() < 1e-15);
}

#[test]
fn table1_low_stiffness_vertex_is_unstable() {
    let p = VehicleParams::default();
    let (a2, _) = vertex_matrices(&p, p.c_f20, p.c_r20);
    let ev = tsmodel::linalg::eigenvalues(&a2).unwrap();
    assert!((ev[0].re - 0.70).abs() < 0.01 && ev[0].im == 0.0, "{ev:?}");
    let (a1, _) = vertex_matrices(&p, p.c_f10, p.c_r10);
    assert!(tsmodel::linalg::spectral_abscissa(&a1).unwrap() < 0.0);
}

#[test]
fn fitted_ts_model_reproduces_the_tyre_curves_within_one_percent_of_d() {
    let v = paper_vehicle();
    let fit = fit_tyres(&v, &FitParams::default()).unwrap();
    for k in 0..2 {
        assert!(
            fit.rms_error_n[k] < 0.01 * fit.peak_force_n[k],
            "axle {k}: rms {} N vs D {} N",
            fit.rms_error_n[k],
            fit.peak_force_n[k]
        );
    }
    // rule 1 is the stiffer rule; the blended slope at α = 0 is the linear stiffness C_f10
    assert!(fit.front_stiffness[0] > fit.front_stiffness[1]);
    let rb = tsmodel::RuleBase::new(fit.bells.iter().map(|b| b.membership()).collect()).unwrap();
    let mu0 = rb.weights(0.0).unwrap();
    let slope0 = mu0[0] * fit.front_stiffness[0] + mu0[1] * fit.front_stiffness[1];
    assert!(
        (slope0 - 60712.0).abs() / 60712.0 < 0.05,
        "T–S slope at 0: {slope0}"
    );
    assert_eq!(fit.starts.len(), default_starts(0.25).len());
    let ts = VehicleTs::build(&v, &fit, Sensors::PaperTwoGyros, &[0.0, 0.0]).unwrap();
    assert_eq!(ts.fitted.r(), 2);
    assert_eq!(
        (ts.fitted.n(), ts.fitted.m(), ts.fitted.p(), ts.fitted.s()),
        (2, 1, 2, 2)
    );
    let redundant = VehicleTs::build(&v, &fit, Sensors::RedundantGyro1, &[0.1, 0.1]).unwrap();
    assert_eq!(redundant.fitted.s(), 1);
    assert_eq!(redundant.uncertain_vertices.len(), 2);
}

#[test]
fn paper_bells_are_evaluated_in_both_readings() {
    let v = paper_vehicle();
    let data = tyre_curves(&v, &FitParams::default());
    let checks = paper_membership_check(&data);
    assert_eq!(checks.len(), 2);
    assert!(checks
        .iter()
        .all(|c| c.rms_error_n.iter().all(|e| e.is_finite())));
}

#[test]
fn unphysical_parameters_are_rejected_with_their_name() {
    let p = VehicleParams {
        mass: -1.0,
        ..Default::default()
    };
    let err = SingleTrack::new(&p, &TyreParams::default(), 1000.0).unwrap_err();
    assert!(err.to_string().contains("'mass'"), "{err}");
    let t = TyreParams {
        mu_peak: f64::NAN,
        ..Default::default()
    };
    assert!(SingleTrack::new(&VehicleParams::default(), &t, 1000.0)
        .unwrap_err()
        .to_string()
        .contains("mu_peak"));
}
