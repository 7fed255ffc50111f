//! A measured premise restricts the observer's LMIs to the matched pairs (METHOD.md §6a): on
//! every `[ts]` case that measures its premise, the designed observer's γ bounds, at frozen
//! weights μ̂ = μ, the H∞ norm from d to the error computed by the Hamiltonian method (an
//! independent necessary condition of the LMI), and it is below the γ of the same observer
//! designed with every (vertex, rule) pair imposed (the restriction does remove conservatism).

use nalgebra::DMatrix;
use pipeline::case::Case;
use synth::observer::{design_observer, ObserverOptions};

/// The points of the simplex of dimension r with step 1/g.
fn simplex(r: usize, g: usize) -> Vec<Vec<f64>> {
    /// Every way to write `total` as r non-negative integers.
    fn compositions(r: usize, total: usize) -> Vec<Vec<usize>> {
        if r == 1 {
            return vec![vec![total]];
        }
        (0..=total)
            .flat_map(|k| {
                compositions(r - 1, total - k)
                    .into_iter()
                    .map(move |mut rest| {
                        rest.insert(0, k);
                        rest
                    })
            })
            .collect()
    }
    compositions(r, g)
        .into_iter()
        .map(|c| c.into_iter().map(|k| k as f64 / g as f64).collect())
        .collect()
}

#[test]
fn a_measured_premise_observer_bounds_its_frozen_error_systems_and_is_less_conservative() {
    for name in ["pendulum-ts", "pendulum-sector", "three-tank"] {
        let case = Case::load(Some(name)).unwrap();
        let d = pipeline::law::design_case(&case).unwrap().design;
        assert!(d.measured_premise.is_some(), "{name} measures its premise");
        let o = &d.observer;
        let plant = &d.plant;
        // every vertex of a [ts] case is its rule's model: no mismatch is left
        for v in &plant.vertices {
            assert!((&v.a - &plant.a[v.rule]).amax() == 0.0);
        }
        let b = &o.t * &o.i_bar * &plant.bd;
        let c = DMatrix::identity(o.t.nrows(), o.t.nrows());
        let r = o.m.len();
        let mut worst: f64 = 0.0;
        for weights in simplex(r, 10) {
            let a =
                o.m.iter()
                    .zip(&weights)
                    .fold(DMatrix::zeros(c.nrows(), c.nrows()), |acc, (mj, w)| {
                        acc + &o.t * mj * *w
                    });
            let h = synth::hinf::hinf_norm(&a, &b, &c, 1e-9).unwrap();
            worst = worst.max(h.gamma_upper);
        }
        assert!(
            worst <= o.gamma * (1.0 + 1e-6),
            "{name}: frozen H∞ norm {worst} above γ = {}",
            o.gamma
        );
        let all_pairs = design_observer(
            plant,
            &ObserverOptions {
                premise_measured: false,
                ..case.observer.clone()
            },
        )
        .unwrap();
        eprintln!(
            "{name}: γ = {:.4} (matched pairs), {:.4} (every pair); frozen-weights H∞ max {worst:.4}",
            o.gamma, all_pairs.gamma
        );
        assert!(o.gamma < all_pairs.gamma, "{name}");
    }
}
