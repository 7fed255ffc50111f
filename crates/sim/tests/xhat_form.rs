//! The runtime's x̂-form observer (METHOD.md §3d), `E ż = Σ_j μ̂_j [Ã_j x̂ + B̄_j u_tot +
//! K_j (y − ŷ)]`, against its §3b form `E ż = Σ_j μ̂_j [M_j z + B̄_j u_tot + N_j y]`: the two are
//! different computations of one observer when every output map is the common C, so for the same
//! designed gains they must give the same ż, x̂, f̂, μ̂ and u at any state, measurement and input.
//! With output maps that differ from C they must not (the x̂-form reads them).

mod common;

use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sim::runtime::{DesignedOutputs, Law, ObserverController};
use synth::descriptor::{Plant, PlantVertex, RuleOutputs};
use tsmodel::{Membership, PremiseMap, RuleBase};

/// ξ = x̂_1.
struct FirstState;
impl PremiseMap for FirstState {
    fn premise(&self, x: &[f64], _u: &[f64]) -> f64 {
        x[0]
    }
}

fn rules() -> RuleBase {
    RuleBase::new(vec![
        Membership::Sector {
            lo: -1.0,
            hi: 1.0,
            upper: false,
        },
        Membership::Sector {
            lo: -1.0,
            hi: 1.0,
            upper: true,
        },
    ])
    .unwrap()
}

fn plant(c_rules: Vec<DMatrix<f64>>) -> Plant {
    let a = vec![
        DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -2.0, -0.5]),
        DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -1.0, -0.8]),
    ];
    let b = vec![DMatrix::from_row_slice(2, 1, &[0.0, 1.0]); 2];
    let c = DMatrix::identity(2, 2);
    let vertices = (0..2)
        .map(|rule| PlantVertex {
            rule,
            a: a[rule].clone(),
            b: b[rule].clone(),
        })
        .collect();
    Plant::new(
        a,
        b,
        c,
        DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        Some(vertices),
    )
    .unwrap()
    .with_outputs(RuleOutputs {
        vertex_c: c_rules.clone(),
        c: c_rules,
        d: vec![DMatrix::zeros(2, 1); 2],
        vertex_d: vec![DMatrix::zeros(2, 1); 2],
    })
    .unwrap()
}

/// Runs both forms at random points; returns the largest difference of ż and of u.
fn largest_difference(c_rules: Vec<DMatrix<f64>>) -> (f64, f64) {
    let pl = plant(c_rules);
    let obs = synth::observer::design_observer(
        &pl,
        &synth::observer::ObserverOptions {
            structure: synth::observer::ObserverStructure::Injection,
            ..Default::default()
        },
    )
    .unwrap();
    let outputs = obs.rule_outputs.as_ref().unwrap();
    let controller = synth::controller::ControllerDesign {
        k: vec![DMatrix::from_row_slice(1, 2, &[-1.0, -0.7]); 2],
        ..synth::controller::design_controller_robust(&pl.a, &pl.b, &[], &pl.c, &Default::default())
            .unwrap()
    };
    let plain = common::designed_law(&obs, &controller);
    let xhat_form = sim::runtime::DesignedLaw {
        outputs: Some(DesignedOutputs {
            a_tilde: &outputs.a_tilde,
            k: &obs.k,
            c: &outputs.c_tilde,
            d: &outputs.d_tilde,
        }),
        ..plain
    };
    let rb = rules();
    let mut rng = StdRng::seed_from_u64(5);
    let (mut dz_worst, mut u_worst) = (0.0f64, 0.0f64);
    for law in [Law::Ftc, Law::NoFtc] {
        let mut one = ObserverController::new(&plain, &rb, &pl.df, law).unwrap();
        let mut two = ObserverController::new(&xhat_form, &rb, &pl.df, law).unwrap();
        for _ in 0..200 {
            let z: Vec<f64> = (0..3).map(|_| rng.random_range(-0.8..0.8)).collect();
            let y: Vec<f64> = (0..2).map(|_| rng.random_range(-0.5..0.5)).collect();
            let u_ext = [rng.random_range(-1.0..1.0)];
            let (mut dz1, mut dz2) = (vec![0.0; 3], vec![0.0; 3]);
            one.evaluate(&FirstState, &z, &y, &u_ext, &mut dz1).unwrap();
            two.evaluate(&FirstState, &z, &y, &u_ext, &mut dz2).unwrap();
            let scale = dz1.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            for (a, b) in dz1.iter().zip(&dz2) {
                dz_worst = dz_worst.max((a - b).abs() / scale);
            }
            u_worst = u_worst.max((one.u()[0] - two.u()[0]).abs());
            assert_eq!(one.xhat(), two.xhat());
            assert_eq!(one.mu(), two.mu());
        }
    }
    (dz_worst, u_worst)
}

#[test]
fn the_xhat_form_equals_the_injection_form_when_every_map_is_the_common_c() {
    let (dz, u) = largest_difference(vec![DMatrix::identity(2, 2); 2]);
    assert!(dz < 1e-12, "ż differs by {dz:.3e} (relative)");
    assert!(u < 1e-15, "u differs by {u:.3e}");
    // power: per-rule maps that differ from C change ż (the x̂-form reads them)
    let (dz, _) = largest_difference(vec![
        DMatrix::from_row_slice(2, 2, &[0.6, 0.0, 0.0, 1.0]),
        DMatrix::identity(2, 2),
    ]);
    assert!(dz > 1e-3, "ż should differ, by {dz:.3e}");
}
