//! What the synthesis tests (and the Kim–Lee sweep example) share: the benchmark's matrices and
//! closed-form 2×2 eigenvalue code, independent of any library eigen-solver.
#![allow(dead_code)] // each test binary uses its own part

use nalgebra::DMatrix;

/// The rule matrices `(A_j, B_j)` of a test plant.
pub type Rules = (Vec<DMatrix<f64>>, Vec<DMatrix<f64>>);

/// Kim & Lee (2000) as used by Fang, Kwok & Shi (IEEE TFS 14(3), 2006, Example 1).
pub fn kim_lee(a: f64, b: f64) -> Rules {
    (
        vec![
            DMatrix::from_row_slice(2, 2, &[1.59, -7.29, 0.01, 0.0]),
            DMatrix::from_row_slice(2, 2, &[0.02, -4.64, 0.35, 0.21]),
            DMatrix::from_row_slice(2, 2, &[-a, -4.33, 0.0, 0.05]),
        ],
        vec![
            DMatrix::from_row_slice(2, 1, &[1.0, 0.0]),
            DMatrix::from_row_slice(2, 1, &[8.0, 0.0]),
            DMatrix::from_row_slice(2, 1, &[-b + 6.0, -1.0]),
        ],
    )
}

/// Largest eigenvalue of a symmetric 2×2 matrix, in closed form.
pub fn lambda_max_2x2(m: &DMatrix<f64>) -> f64 {
    let (p, q, r) = (m[(0, 0)], 0.5 * (m[(0, 1)] + m[(1, 0)]), m[(1, 1)]);
    0.5 * (p + r) + (0.25 * (p - r).powi(2) + q * q).sqrt()
}

/// Spectral abscissa of a 2×2 matrix from its trace and determinant.
pub fn abscissa_2x2(m: &DMatrix<f64>) -> f64 {
    let (tr, det) = (m[(0, 0)] + m[(1, 1)], m.determinant());
    let disc = 0.25 * tr * tr - det;
    if disc >= 0.0 {
        0.5 * tr + disc.sqrt()
    } else {
        0.5 * tr
    }
}

/// A vehicle-like loop: the paper case's fitted vertices rounded, the paper structure's
/// observer, gains `gain` per gyro in rule 1 and `gain (1 + twin)` in rule 2.
pub fn vehicle_like_loop(gain: f64, twin: f64) -> synth::certificate::LoopData {
    let a1 = DMatrix::from_row_slice(2, 2, &[-11.5, -1.02, -3.2, -9.0]);
    let a2 = DMatrix::from_row_slice(2, 2, &[-0.62, -1.0, 0.74, -0.48]);
    let b1 = DMatrix::from_row_slice(2, 1, &[5.65, 73.5]);
    let b2 = DMatrix::from_row_slice(2, 1, &[0.27, 3.5]);
    let c = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 1.0]);
    let plant = synth::descriptor::Plant::new(
        vec![a1, a2],
        vec![b1, b2],
        c,
        DMatrix::from_row_slice(2, 1, &[0.0, 1.0 / 3.0]),
        DMatrix::identity(2, 2),
        None,
    )
    .unwrap();
    let obs = synth::observer::design_observer(
        &plant,
        &synth::observer::ObserverOptions {
            variant: synth::observer::ObserverVariant::Perturbation,
            ..Default::default()
        },
    )
    .unwrap();
    let k = DMatrix::from_row_slice(1, 2, &[gain, gain]);
    synth::certificate::LoopData {
        tm: obs.m.iter().map(|m| &obs.t * m).collect(),
        t_ibar: &obs.t * &obs.i_bar,
        k: vec![k.clone(), k * (1.0 + twin)],
        premise_measured: false,
        rule_outputs: None,
        plant,
    }
}
