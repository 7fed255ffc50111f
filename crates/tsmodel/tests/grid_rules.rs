//! Grid rule bases of several premises (Tanaka & Wang 2001, §2.2): the weights are the
//! products of each premise's normalised grades, rule c's premise k in the digit k of c
//! (premise 1 fastest). Checked against `sector::SectorModel::weights`, an independent
//! implementation of the corner weights of a sector model, and against the closed-form product.

use tsmodel::sector::{QuasiLpv, SectorModel};
use tsmodel::{CompiledRules, Membership, RuleBase};

fn pair(lo: f64, hi: f64) -> Vec<Membership> {
    vec![
        Membership::Sector {
            lo,
            hi,
            upper: false,
        },
        Membership::Sector {
            lo,
            hi,
            upper: true,
        },
    ]
}

#[test]
fn grid_weights_are_the_sector_models_corner_weights() {
    let strings = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let plant = QuasiLpv {
        states: strings(&["x1", "x2", "x3"]),
        inputs: strings(&["u"]),
        dynamics: strings(&[
            "-x1 + cos(x1) * x2",
            "-(1 + x2^2) * x1 + u",
            "-x3 + sinc(x3) * x1",
        ]),
        premises: vec![
            ("z1".into(), "cos(x1)".into()),
            ("z2".into(), "1 + x2^2".into()),
            ("z3".into(), "sinc(x3)".into()),
        ],
        a: vec![
            strings(&["-1", "z1", "0"]),
            strings(&["-z2", "0", "0"]),
            strings(&["z3", "0", "-1"]),
        ],
        b: vec![strings(&["0"]), strings(&["1"]), strings(&["0"])],
        constants: vec![],
    };
    let model = SectorModel::new(&plant, &[(-1.0, 1.0), (-2.0, 1.0), (-1.5, 1.5)]).unwrap();
    assert_eq!(model.rules(), 8);
    let rules = RuleBase::grid(
        model
            .premise_bounds
            .iter()
            .map(|b| pair(b.lo, b.hi))
            .collect(),
    )
    .unwrap();
    assert_eq!((rules.rules(), rules.premises()), (8, 3));
    let compiled = CompiledRules::new(&rules);
    assert_eq!((compiled.rules(), compiled.premises()), (8, 3));
    let (mut w, mut wc) = ([0.0; 8], [0.0; 8]);
    for k in 0..200 {
        let s = k as f64 / 199.0;
        let x = [
            -1.0 + 2.0 * s,
            1.0 - 3.0 * s * s,
            1.5 * (1.0 - 2.0 * s).powi(3),
        ];
        let z = model.premises_at(&x).unwrap();
        let want = model.weights(&z);
        rules.weights_at(&z, &mut w).unwrap();
        compiled.weights_at(&z, &mut wc).unwrap();
        // the closed form: h_c = Π_k (g_k if bit k of c else 1 − g_k)
        let g: Vec<f64> = (z.iter().zip(&model.premise_bounds))
            .map(|(v, b)| ((v - b.lo) / (b.hi - b.lo)).clamp(0.0, 1.0))
            .collect();
        for c in 0..8 {
            let closed: f64 = (0..3)
                .map(|k| if c >> k & 1 == 1 { g[k] } else { 1.0 - g[k] })
                .product();
            assert!(
                (w[c] - want[c]).abs() < 1e-15,
                "x {x:?} rule {c}: {} vs {}",
                w[c],
                want[c]
            );
            assert!((w[c] - closed).abs() < 1e-15);
            assert!((wc[c] - w[c]).abs() < 1e-15);
        }
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-14);
    }
}

#[test]
fn grid_sets_of_other_kinds_normalise_per_premise_and_bad_grids_are_refused() {
    // three bells on premise 1, the sector pair on premise 2: 6 rules, premise 1 fastest
    let bells: Vec<Membership> = [-1.0, 0.0, 1.0]
        .iter()
        .map(|&c| Membership::GeneralizedBell { a: 0.6, b: 1.5, c })
        .collect();
    let rules = RuleBase::grid(vec![bells.clone(), pair(0.0, 2.0)]).unwrap();
    let one = RuleBase::new(bells).unwrap();
    let mut w = [0.0; 6];
    let z = [0.37, 0.5];
    rules.weights_at(&z, &mut w).unwrap();
    let w1 = one.weights(z[0]).unwrap();
    let g2 = [0.75, 0.25];
    for c in 0..6 {
        assert!((w[c] - w1[c % 3] * g2[c / 3]).abs() < 1e-15, "rule {c}");
    }
    let compiled = CompiledRules::new(&rules);
    let mut wc = [0.0; 6];
    compiled.weights_at(&z, &mut wc).unwrap();
    for c in 0..6 {
        assert!((wc[c] - w[c]).abs() < 1e-14, "rule {c}");
    }
    // a grid survives its file form; a single value cannot weigh several premises
    let text = serde_json::to_string(&rules).unwrap();
    assert_eq!(serde_json::from_str::<RuleBase>(&text).unwrap(), rules);
    assert!(rules.weights_into(0.37, &mut w).is_err());
    assert!(compiled.weights_into(0.37, &mut w).is_err());
    // no set, more than 10 premises, both forms at once
    assert!(RuleBase::grid(vec![pair(0.0, 1.0), vec![]]).is_err());
    assert!(RuleBase::grid(vec![pair(0.0, 1.0); 11]).is_err());
    let both = r#"{"memberships": [{"kind": "sector", "lo": 0.0, "hi": 1.0, "upper": true}], "grid": [[{"kind": "sector", "lo": 0.0, "hi": 1.0, "upper": true}]]}"#;
    assert!(serde_json::from_str::<RuleBase>(both).is_err());
    // a premise outside every set of its premise fires nothing
    let narrow = vec![Membership::Triangular {
        a: 0.0,
        b: 0.5,
        c: 1.0,
    }];
    let r = RuleBase::grid(vec![pair(0.0, 1.0), narrow]).unwrap();
    assert!(r.weights_at(&[0.5, 3.0], &mut [0.0; 2]).is_err());
}
