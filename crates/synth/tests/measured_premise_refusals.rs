//! A measured premise certifies each rule through its own plant vertices only (METHOD.md §6a),
//! so a plant with a rule that has no vertex is refused, naming the rule, by the observer LMIs
//! and by the certificate's vertex builder alike; and the observer refuses a measured premise
//! with rule-dependent outputs.

use nalgebra::DMatrix;
use synth::certificate::{closed_loop_vertices, Law, LoopData};
use synth::descriptor::{Plant, PlantVertex};
use synth::observer::{design_observer, ObserverOptions, ObserverStructure};

/// Two rules; every uncertainty vertex belongs to rule 1.
fn plant_without_vertices_of_rule_2() -> Plant {
    let a1 = DMatrix::from_row_slice(2, 2, &[-3.0, -1.0, 1.0, -2.5]);
    let a2 = DMatrix::from_row_slice(2, 2, &[-0.6, -1.0, 0.7, -0.5]);
    let b = DMatrix::from_row_slice(2, 1, &[0.3, 3.5]);
    let vertices = [0.9, 1.1]
        .iter()
        .map(|&s| PlantVertex {
            rule: 0,
            a: &a1 * s,
            b: b.clone(),
        })
        .collect();
    Plant::new(
        vec![a1, a2],
        vec![b.clone(), b],
        DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 1.0]),
        DMatrix::from_row_slice(2, 1, &[0.0, 0.33]),
        DMatrix::from_row_slice(3, 1, &[1.0, 0.0, 0.0]),
        Some(vertices),
    )
    .unwrap()
}

#[test]
fn a_measured_premise_with_a_rule_without_vertices_is_refused_naming_the_rule() {
    let plant = plant_without_vertices_of_rule_2();
    let opts = ObserverOptions {
        structure: ObserverStructure::Injection,
        premise_measured: true,
        ..Default::default()
    };
    let e = design_observer(&plant, &opts).unwrap_err().to_string();
    assert!(
        e.contains("measured premise") && e.contains("rule 2 has none"),
        "{e}"
    );
    // the same plant without the claim designs (the refusal is the measured premise's)
    let free = ObserverOptions {
        premise_measured: false,
        ..opts
    };
    let o = design_observer(&plant, &free).unwrap();
    let data = LoopData {
        plant: plant.clone(),
        tm: o.m.iter().map(|m| &o.t * m).collect(),
        t_ibar: &o.t * &o.i_bar,
        k: vec![DMatrix::zeros(1, 3); 2],
        premise_measured: true,
        rule_outputs: None,
    };
    let e = closed_loop_vertices(&data, Law::Ftc)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("measured premise") && e.contains("rule 2 has none"),
        "{e}"
    );
    let data = LoopData {
        premise_measured: false,
        ..data
    };
    assert!(closed_loop_vertices(&data, Law::Ftc).is_ok());
}
