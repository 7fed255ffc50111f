//! The observer LMI takes the disturbance in units that give B_d unit norm (an exact
//! congruence, `synth::observer`): whatever the units of d, the design ends `Solved` and
//! verified, and its γ bounds the disturbance-to-error gain of every rule's error dynamics
//! ė = T M_j e + T Ī B_d d, z = e (the bounded-real reading of the LMI at the matched vertex),
//! checked independently by the Hamiltonian H∞ norm.

use nalgebra::DMatrix;
use synth::descriptor::Plant;
use synth::hinf::hinf_norm;
use synth::observer::{design_observer, ObserverOptions, ObserverStructure, ObserverVariant};

/// Two rules, three sensors (the first faulty), a disturbance on state 2 with gain `bd`.
fn plant(bd: f64) -> Plant {
    let a1 = DMatrix::from_row_slice(2, 2, &[-3.0, -1.0, 1.0, -2.5]);
    let a2 = DMatrix::from_row_slice(2, 2, &[-0.6, -1.0, 0.7, -0.5]);
    let b = DMatrix::from_row_slice(2, 1, &[0.3, 3.5]);
    Plant::new(
        vec![a1, a2],
        vec![b.clone(), b],
        DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 1.0]),
        DMatrix::from_row_slice(2, 1, &[0.0, bd]),
        DMatrix::from_row_slice(3, 1, &[1.0, 0.0, 0.0]),
        None,
    )
    .unwrap()
}

#[test]
fn gamma_bounds_the_error_gain_whatever_the_units_of_the_disturbance() {
    // the perturbation variant is scaled, the augmented one is not (its common P₂ exists:
    // both A_i have negative-definite symmetric parts)
    for variant in [ObserverVariant::Perturbation, ObserverVariant::Augmented] {
        let opts = ObserverOptions {
            structure: ObserverStructure::Injection,
            variant,
            ..Default::default()
        };
        for bd in [1e-3, 1e-2, 1.0, 30.0] {
            let p = plant(bd);
            let o = design_observer(&p, &opts)
                .unwrap_or_else(|e| panic!("{variant:?}, B_d = {bd}: {e}"));
            assert!(
                o.lmi.verified && o.lmi.status == lmi::Status::Solved,
                "{variant:?}, B_d = {bd}: {} (verified {})",
                o.lmi.status,
                o.lmi.verified
            );
            let ne = o.t.nrows();
            let mut largest = 0.0f64;
            for j in 0..2 {
                let a = &o.t * &o.m[j];
                let b = &o.t * &o.i_bar * &p.bd;
                let norm = hinf_norm(&a, &b, &DMatrix::identity(ne, ne), 1e-9).unwrap();
                assert!(
                    norm.gamma_upper <= o.gamma * (1.0 + 1e-6),
                    "{variant:?}, B_d = {bd}, rule {}: ‖G‖∞ = {} above γ = {}",
                    j + 1,
                    norm.gamma_upper,
                    o.gamma
                );
                largest = largest.max(norm.gamma);
            }
            // and not vacuous where γ² weighs in the objective (for a tiny B_d the objective's
            // λ² term dominates and γ is not pressed down to the gain): within 10 % of it (the
            // augmented variant's common P₂ is conservative, 8× here, so only the sound side)
            eprintln!(
                "{variant:?} B_d = {bd}: γ / max ‖G_j‖∞ = {}",
                o.gamma / largest
            );
            if bd >= 1.0 && variant == ObserverVariant::Perturbation {
                assert!(
                    o.gamma < 1.1 * largest,
                    "{variant:?}, B_d = {bd}: γ = {} for max ‖G_j‖∞ = {largest}",
                    o.gamma
                );
            }
        }
    }
}
