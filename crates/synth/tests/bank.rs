//! The observer bank of METHOD.md §10a on a small plant that is not the vehicle: two states,
//! three sensors (two redundant measurements of x1, one of x2), hypotheses "no fault" and
//! "sensor k faulty" for k = 1, 2, 3.

use nalgebra::DMatrix;
use synth::bank::{
    columns_of_identity, decay_rate, design_bank, dwell_time, mode_lyapunov, BankOptions,
};
use synth::descriptor::Plant;
use synth::SynthError;

fn plant() -> Plant {
    Plant::new(
        vec![DMatrix::from_row_slice(2, 2, &[-1.0, 1.0, 0.0, -2.0])],
        vec![DMatrix::from_row_slice(2, 1, &[0.0, 1.0])],
        DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 1.0, 0.0, 0.0, 1.0]),
        DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        DMatrix::from_row_slice(3, 1, &[1.0, 0.0, 0.0]),
        None,
    )
    .unwrap()
}

fn hypotheses() -> Vec<Vec<usize>> {
    vec![vec![], vec![0], vec![1], vec![2]]
}

/// (a) Every observer is blind to its own hypothesis' faults: N_j D_f,k = 0 and U_k D_f,k = 0
/// to rounding, and — an independent check through the DC gains of the designed observer —
/// a bias on a sensor of S_k does not reach residual k, while a bias on any other sensor does
/// (structural isolability of every single-sensor fault).
#[test]
fn each_observer_is_blind_to_its_hypothesis_and_sees_the_others() {
    let plant = plant();
    let bank = design_bank(&plant, &hypotheses(), &BankOptions::default()).unwrap();
    assert_eq!(bank.hypotheses.len(), 4);
    for (k, h) in bank.hypotheses.iter().enumerate() {
        let scale = 1.0 + h.observer.n.iter().map(|n| n.amax()).fold(0.0, f64::max);
        assert!(
            h.blindness <= 1e-8 * scale,
            "hypothesis {k}: ‖N D_f‖ = {}",
            h.blindness
        );
        assert!(h.residual_blindness <= 1e-12, "hypothesis {k}");
        assert_eq!(h.u.nrows(), 3 - h.sensors.len());
        // U_k has orthonormal rows and annihilates exactly the faulty columns.
        assert!(
            (&h.u * h.u.transpose() - DMatrix::identity(h.u.nrows(), h.u.nrows())).amax() < 1e-12
        );
        assert!(h.gamma.is_finite() && h.lambda.is_finite());
        assert!(h.lyapunov.decay > 0.0);
        // Each observer reads the p real sensors (the no-fault one's fictitious column dropped).
        assert!(h.observer.n.iter().all(|n| n.ncols() == 3) && h.observer.h.ncols() == 3);
        let top = h.fault_dc_gain.iter().copied().fold(0.0, f64::max);
        for (j, &g) in h.fault_dc_gain.iter().enumerate() {
            if h.sensors.contains(&j) {
                assert!(g <= 1e-8 * top, "residual {k} sees its own sensor {j}: {g}");
            } else {
                assert!(
                    g >= 1e-3 * top && g > 1e-3,
                    "residual {k} misses sensor {j}: {g}"
                );
            }
        }
    }
    assert!(bank.isolable, "{:?}", bank.isolability_notes);
}

/// The left null space is that of the right columns: U_k = the rows of I_3 outside S_k up to
/// an orthogonal change of basis, so U_kᵀ U_k = I − D_f D_fᵀ.
#[test]
fn residual_directions_are_the_healthy_sensors() {
    let bank = design_bank(&plant(), &hypotheses(), &BankOptions::default()).unwrap();
    for h in &bank.hypotheses {
        let d = columns_of_identity(3, &h.sensors);
        let proj = DMatrix::identity(3, 3) - &d * d.transpose();
        assert!((h.u.transpose() * &h.u - proj).amax() < 1e-12);
    }
}

/// A hypothesis must leave at least one healthy sensor for its residual; sensor indices out of
/// range, repeated sensors, repeated hypotheses and an empty list are refused with a clear error.
#[test]
fn bad_hypotheses_are_refused() {
    let plant = plant();
    for (hyp, needle) in [
        (vec![vec![3]], "sensor 4"),
        (vec![vec![0, 0]], "twice"),
        (vec![vec![0, 1, 2]], "no healthy sensor"),
        (vec![vec![1], vec![1]], "repeated"),
        (vec![], "no hypotheses"),
    ] {
        match design_bank(&plant, &hyp, &BankOptions::default()) {
            Err(SynthError::Invalid { what, .. }) => assert!(what.contains(needle), "{what}"),
            other => panic!("{hyp:?}: {other:?}"),
        }
    }
}

/// (d) Dwell time against a hand computation: A_1 = diag(−1, −3), A_2 = diag(−2, −1),
/// P_1 = diag(1, 4), P_2 = diag(2, 1). For diagonal P and A, V̇ = Σ 2 a_ii p_ii x_i², so each
/// mode decays at min_i 2|a_ii| = 2; λ_max(P_1, P_2) = max(1/2, 4) = 4 and
/// λ_max(P_2, P_1) = max(2, 1/4) = 2, so μ = 4 and τ_dwell = ln 4 / 2.
#[test]
fn dwell_time_matches_the_hand_computed_two_mode_case() {
    let a1 = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![-1.0, -3.0]));
    let a2 = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![-2.0, -1.0]));
    let p1 = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, 4.0]));
    let p2 = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![2.0, 1.0]));
    let l1 = decay_rate(&p1, std::slice::from_ref(&a1)).unwrap();
    let l2 = decay_rate(&p2, std::slice::from_ref(&a2)).unwrap();
    assert!((l1 - 2.0).abs() < 1e-12 && (l2 - 2.0).abs() < 1e-12);
    let d = dwell_time(&[p1, p2], &[l1, l2]).unwrap();
    assert!((d.mu - 4.0).abs() < 1e-12, "μ = {}", d.mu);
    assert!((d.decay - 2.0).abs() < 1e-12);
    assert!((d.dwell - 4f64.ln() / 2.0).abs() < 1e-12, "τ = {}", d.dwell);
    // One common P for every mode needs no dwell time (μ = 1).
    let same = dwell_time(
        &[DMatrix::identity(2, 2), DMatrix::identity(2, 2)],
        &[1.0, 3.0],
    )
    .unwrap();
    assert!(same.dwell.abs() < 1e-12);
    assert!(dwell_time(&[DMatrix::identity(2, 2)], &[0.0]).is_err());
}

/// The mode Lyapunov LMI: the decay it reports holds on every vertex (re-checked in f64 by
/// [`decay_rate`] on the returned P) and, for a scalar mode ẋ = a x, equals 2|a| for any P.
#[test]
fn mode_lyapunov_certifies_its_decay() {
    let m = mode_lyapunov(&[DMatrix::from_element(1, 1, -1.5)]).unwrap();
    assert!((m.decay - 3.0).abs() < 1e-9, "{}", m.decay);
    let a1 = DMatrix::from_row_slice(2, 2, &[-1.0, 2.0, 0.0, -1.0]);
    let a2 = DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.5, -1.5]);
    let m = mode_lyapunov(&[a1.clone(), a2.clone()]).unwrap();
    assert!(m.lmi.verified);
    let d = decay_rate(&m.p, &[a1, a2]).unwrap();
    assert!((d - m.decay).abs() < 1e-12 && d > 0.0);
    // An unstable mode has no certificate.
    assert!(mode_lyapunov(&[DMatrix::from_element(1, 1, 0.5)]).is_err());
}

/// A two-rule plant with uncertain vertices (premise mismatch makes λ > 0): the bank designs,
/// every observer is blind to its own hypothesis (N_j D_f,k = 0 for every rule j), and each
/// single-sensor bias is structurally isolable. Sensors: x1, x2, x2.
#[test]
fn a_two_rule_plant_with_vertices_gets_a_blind_isolating_bank() {
    use synth::descriptor::PlantVertex;
    let a1 = DMatrix::from_row_slice(2, 2, &[-3.0, -1.0, 1.0, -2.5]);
    let a2 = DMatrix::from_row_slice(2, 2, &[-0.6, -1.0, 0.7, -0.5]);
    let b = DMatrix::from_row_slice(2, 1, &[0.3, 3.5]);
    let vertices = [(0, &a1, 0.9), (0, &a1, 1.1), (1, &a2, 0.9), (1, &a2, 1.1)]
        .iter()
        .map(|&(rule, a, s)| PlantVertex {
            rule,
            a: a * s,
            b: b.clone(),
        })
        .collect();
    let plant = Plant::new(
        vec![a1.clone(), a2.clone()],
        vec![b.clone(), b],
        DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 1.0]),
        DMatrix::from_row_slice(2, 1, &[0.0, 0.33]),
        DMatrix::from_row_slice(3, 1, &[1.0, 0.0, 0.0]),
        Some(vertices),
    )
    .unwrap();
    let bank = design_bank(&plant, &hypotheses(), &BankOptions::default()).unwrap();
    assert!(bank.isolable, "{:?}", bank.isolability_notes);
    // Without rule-dependent outputs each observer's terms depend on its rule j alone, so the
    // loop at the runtime's weights W = w wᵀ is Σ_j w_j (the loop at E_jj): linear in w, not
    // in w_j² (METHOD.md §10c; a review found the grid weighting by w_j² here).
    {
        use synth::bank::{pair_vertex, switched_mode_matrix, SwitchedLoop};
        let gains = vec![DMatrix::from_row_slice(1, 2, &[-0.4, -0.3])];
        let lp = SwitchedLoop {
            plant: &plant,
            bank: &bank,
            gains: &gains,
        };
        let kk = bank.hypotheses.len();
        let w = nalgebra::DVector::from_column_slice(&[0.3, 0.7]);
        let ww = vec![&w * w.transpose(); kk];
        for mode in 0..kk {
            for v in 0..plant.vertices.len() {
                let at_w = switched_mode_matrix(&lp, mode, v, 0, &ww).unwrap();
                let at = |j: usize| {
                    switched_mode_matrix(&lp, mode, v, 0, &vec![pair_vertex(2, j, j); kk]).unwrap()
                };
                // every observer at the same w: the loop is affine in each observer's weights
                let mix = at(0) * 0.3 + at(1) * 0.7;
                assert!(
                    (&at_w - &mix).amax() <= 1e-12 * mix.amax(),
                    "mode {mode}, vertex {v}"
                );
            }
        }
    }
    for h in &bank.hypotheses {
        assert_eq!(h.observer.m.len(), 2);
        let scale = 1.0 + h.observer.n.iter().map(|n| n.amax()).fold(0.0, f64::max);
        assert!(
            h.blindness <= 1e-8 * scale,
            "{:?}: {}",
            h.sensors,
            h.blindness
        );
        assert!(h.lambda > 0.0 && h.lyapunov.decay > 0.0 && h.lyapunov.lmi.verified);
        // The common P certifies every rule's error dynamics, re-checked here in f64.
        let tm: Vec<DMatrix<f64>> = h.observer.m.iter().map(|m| &h.observer.t * m).collect();
        assert!((decay_rate(&h.lyapunov.p, &tm).unwrap() - h.lyapunov.decay).abs() < 1e-12);
    }
}

/// Without any mismatch (one rule, the plant's only vertex is the nominal model, common C) the
/// switched loop of METHOD.md §10c reduces to the nominal one of §10a: mode h is
/// `ẋ = (A + B F) x − B F e_h,x`, `ė_k = T_k M_k e_k`, block-triangular. Built here by hand
/// and compared with `switched_mode_matrix`; then with an uncertainty vertex the error rows
/// gain exactly the coupling `T_k Ī (ΔA + ΔB F)` of (E10c).
#[test]
fn the_switched_loop_without_mismatch_is_the_nominal_one_and_a_vertex_adds_its_coupling() {
    use synth::bank::{certify_switched, switched_mode_matrix, SwitchedLoop};
    use synth::descriptor::{block_diag, PlantVertex};
    let plant = plant();
    let bank = design_bank(&plant, &hypotheses(), &BankOptions::default()).unwrap();
    let f = DMatrix::from_row_slice(1, 2, &[-0.5, -0.5]);
    let gains = vec![f.clone()];
    let lp = SwitchedLoop {
        plant: &plant,
        bank: &bank,
        gains: &gains,
    };
    let w = vec![DMatrix::from_element(1, 1, 1.0); 4];
    let (a, b) = (&plant.a[0], &plant.b[0]);
    let mut errs = DMatrix::zeros(0, 0);
    for h in &bank.hypotheses {
        errs = block_diag(&errs, &(&h.observer.t * &h.observer.m[0]));
    }
    let mut off = 2;
    for (mode, h) in bank.hypotheses.iter().enumerate() {
        let mut hand = block_diag(&(a + b * &f), &errs);
        let mut t = hand.view_mut((0, off), (2, 2));
        t -= b * &f;
        off += h.observer.t.nrows();
        let built = switched_mode_matrix(&lp, mode, 0, 0, &w).unwrap();
        assert!((&built - &hand).amax() < 1e-12, "mode {mode}");
    }
    // a second vertex with A scaled by 1.2: the error rows gain T_k Ī ΔA in the x columns
    let mut pv = plant.clone();
    let a2 = a * 1.2;
    pv.vertices.push(PlantVertex {
        rule: 0,
        a: a2.clone(),
        b: b.clone(),
    });
    let lp2 = SwitchedLoop {
        plant: &pv,
        bank: &bank,
        gains: &gains,
    };
    let m0 = switched_mode_matrix(&lp2, 0, 0, 0, &w).unwrap();
    let m1 = switched_mode_matrix(&lp2, 0, 1, 0, &w).unwrap();
    let diff = &m1 - &m0;
    let mut off = 2;
    for h in &bank.hypotheses {
        let ne = h.observer.t.nrows();
        let want = &h.observer.t * &h.observer.i_bar * (&a2 - a);
        assert!((diff.view((off, 0), (ne, 2)) - &want).amax() < 1e-12);
        off += ne;
    }
    assert!((diff.view((0, 0), (2, 2)) - (&a2 - a)).amax() < 1e-12);
    // and the certificate of the mismatch-free loop: every mode verified, a dwell time
    let sw = certify_switched(&lp).unwrap();
    assert!(sw.certified, "{:?}", sw.notes);
    let d = sw.dwell.unwrap();
    assert!(d.mu >= 1.0 && d.decay > 0.0 && d.dwell.is_finite());
    for m in &sw.modes {
        // independent f64 re-check of the reported decay over every vertex
        let verts = synth::bank::switched_mode_vertices(&lp, m.mode).unwrap();
        let mats: Vec<DMatrix<f64>> = verts.into_iter().map(|v| v.a).collect();
        let dr = decay_rate(&m.p, &mats).unwrap();
        assert!((dr - m.decay).abs() < 1e-9 * dr.abs().max(1.0));
        assert!(m.grid_decay >= m.decay - 1e-9);
    }
    eprintln!(
        "mismatch-free switched loop: μ = {:.3}, λ = {:.3}, τ = {:.3} s",
        d.mu, d.decay, d.dwell
    );
}
