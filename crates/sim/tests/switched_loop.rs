//! The switched FTC loop's vertex model (METHOD.md §10c) is the runtime bank's loop: on a small
//! two-rule plant that is not the vehicle (rule-dependent third sensor with feedthrough, two
//! uncertainty vertices per rule), the runtime `sim::bank::ObserverBank` with frozen weights (a
//! constant premise) and the plant at one vertex, closed by `u = F x̂_h`, has exactly the vector
//! field `A(w) (x, e_1, …, e_K)` that `synth::bank::switched_mode_matrix` builds from the
//! derivation, for every mode and vertex; and their trajectories agree.

mod common;
#[path = "common/switched.rs"]
mod switched;

use nalgebra::{DMatrix, DVector};
use sim::bank::{BankMember, LogicParams, MemberOutputs, ObserverBank};
use switched::{compare, Setup, VertexPlant};
use synth::bank::{certify_switched, design_bank, BankDesign, BankOptions, SwitchedLoop};
use synth::descriptor::{Plant, PlantVertex, RuleOutputs};
use tsmodel::{Membership, PremiseMap, RuleBase};

/// A constant premise: the weights are frozen at those of ξ.
struct Frozen(f64);
impl PremiseMap for Frozen {
    fn premise(&self, _x: &[f64], _u: &[f64]) -> f64 {
        self.0
    }
}

fn rules() -> RuleBase {
    RuleBase::new(vec![
        Membership::Triangular {
            a: -1.0,
            b: 0.0,
            c: 1.0,
        },
        Membership::Triangular {
            a: 0.0,
            b: 1.0,
            c: 2.0,
        },
    ])
    .unwrap()
}

/// Per rule two vertices: A scaled in its first column by 0.9 and 1.1, B by 1.1 and 0.9, and
/// the third sensor's row and feedthrough by 0.95 and 1.05.
fn plant() -> Plant {
    let a = vec![
        DMatrix::from_row_slice(2, 2, &[-1.0, 1.0, 0.0, -2.0]),
        DMatrix::from_row_slice(2, 2, &[-0.5, 1.2, -0.3, -1.5]),
    ];
    let b = vec![
        DMatrix::from_row_slice(2, 1, &[0.2, 1.0]),
        DMatrix::from_row_slice(2, 1, &[0.1, 0.8]),
    ];
    let c_ref = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 1.0, 0.0, -2.0, 0.5]);
    let c_rules = vec![
        c_ref.clone(),
        DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 1.0, 0.0, -1.0, 0.2]),
    ];
    let d_rules = vec![
        DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.5]),
        DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 0.7]),
    ];
    let mut vertices = Vec::new();
    let (mut vc, mut vd) = (Vec::new(), Vec::new());
    for rule in 0..2 {
        for (sa, sy) in [(0.9, 0.95), (1.1, 1.05)] {
            let mut av = a[rule].clone();
            av.column_mut(0).scale_mut(sa);
            vertices.push(PlantVertex {
                rule,
                a: av,
                b: &b[rule] * (2.0 - sa),
            });
            let mut cv = c_rules[rule].clone();
            cv.row_mut(2).scale_mut(sy);
            vc.push(cv);
            vd.push(&d_rules[rule] * sy);
        }
    }
    Plant::new(
        a,
        b,
        c_ref,
        DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        DMatrix::from_row_slice(3, 1, &[1.0, 0.0, 0.0]),
        Some(vertices),
    )
    .unwrap()
    .with_outputs(RuleOutputs {
        vertex_c: vc,
        vertex_d: vd,
        c: c_rules,
        d: d_rules,
    })
    .unwrap()
}

fn runtime(bank: &BankDesign, c_ref: &DMatrix<f64>) -> ObserverBank {
    let members: Vec<BankMember<'_>> = bank.hypotheses.iter().map(common::bank_member).collect();
    let outs: Vec<MemberOutputs<'_>> = bank
        .hypotheses
        .iter()
        .map(|h| {
            let ro = h.observer.rule_outputs.as_ref().unwrap();
            MemberOutputs {
                a_tilde: &ro.a_tilde,
                k: &h.observer.k,
                k_df: &ro.k_df,
                c: &ro.c_tilde,
                d: &ro.d_tilde,
            }
        })
        .collect();
    let params = LogicParams {
        thresholds: vec![1e9; bank.hypotheses.len()],
        slopes: Vec::new(),
        excitation: None,
        variance_thresholds: Vec::new(),
        confirm: 0.0,
        release: 0.7,
        debounce: 0.05,
        dwell: 0.0,
        filter_tau: 0.05,
        warmup: 1.0,
    };
    ObserverBank::new(&members, c_ref, &rules(), 1, params)
        .unwrap()
        .with_rule_outputs(&outs)
        .unwrap()
}

fn setup<'a>(
    plant: &'a Plant,
    bank: &'a BankDesign,
    gains: &'a [DMatrix<f64>],
    v: usize,
) -> Setup<'a> {
    let o = plant.outputs.as_ref().unwrap();
    Setup {
        lp: SwitchedLoop { plant, bank, gains },
        bank: runtime(bank, &plant.c),
        t_ibar: bank
            .hypotheses
            .iter()
            .map(|h| &h.observer.t * &h.observer.i_bar)
            .collect(),
        h: bank.hypotheses.iter().map(|h| &h.observer.h).collect(),
        gain: gains[0].clone(),
        plant: VertexPlant {
            a: plant.vertices[v].a.clone(),
            b: plant.vertices[v].b.clone(),
            c: o.vertex_c[v].clone(),
            d: o.vertex_d[v].clone(),
        },
    }
}

fn bank_of(plant: &Plant) -> BankDesign {
    design_bank(
        plant,
        &[vec![], vec![0], vec![1], vec![2]],
        &BankOptions::default(),
    )
    .unwrap()
}

fn start(total: usize) -> DVector<f64> {
    DVector::from_fn(total, |i, _| ((i as f64 + 1.0) * 0.77).sin())
}

#[test]
fn the_vertex_model_is_the_runtime_loop_for_every_mode_and_vertex() {
    let plant = plant();
    let bank = bank_of(&plant);
    let gains = vec![DMatrix::from_row_slice(1, 2, &[-0.4, -0.3])];
    let rb = rules();
    // frozen weights at ξ = 0.3 (w = (0.7, 0.3)) and at a rule's peak (w = (1, 0))
    for xi in [0.3, 0.0] {
        let mut w = vec![0.0; 2];
        rb.weights_into(xi, &mut w).unwrap();
        let wv = DVector::from_column_slice(&w);
        let pw = vec![&wv * wv.transpose(); bank.hypotheses.len()];
        for v in 0..plant.vertices.len() {
            let s = setup(&plant, &bank, &gains, v);
            let total = 2 + bank
                .hypotheses
                .iter()
                .map(|h| h.observer.t.nrows())
                .sum::<usize>();
            for mode in 0..bank.hypotheses.len() {
                let (field, traj) =
                    compare(&s, &Frozen(xi), mode, v, &pw, &start(total), (0.01, 200));
                assert!(
                    field < 1e-9 && traj < 1e-9,
                    "ξ {xi}, vertex {v}, mode {mode}: vector field {field:.2e}, trajectory {traj:.2e}"
                );
            }
        }
    }
}

#[test]
fn the_comparison_can_fail_a_model_of_another_vertex_or_mode_differs() {
    // The same comparison against the matrix of the wrong plant vertex, or of the wrong mode,
    // is far off: the agreement above is not a tautology of the test harness.
    let plant = plant();
    let bank = bank_of(&plant);
    let gains = vec![DMatrix::from_row_slice(1, 2, &[-0.4, -0.3])];
    let mut w = vec![0.0; 2];
    rules().weights_into(0.3, &mut w).unwrap();
    let wv = DVector::from_column_slice(&w);
    let pw = vec![&wv * wv.transpose(); 4];
    let total = 2 + bank
        .hypotheses
        .iter()
        .map(|h| h.observer.t.nrows())
        .sum::<usize>();
    let s = setup(&plant, &bank, &gains, 0);
    // the runtime at vertex 0 in mode 1 against the model of vertex 1
    let s_wrong = Setup {
        plant: VertexPlant {
            a: plant.vertices[1].a.clone(),
            b: plant.vertices[1].b.clone(),
            c: plant.outputs.as_ref().unwrap().vertex_c[1].clone(),
            d: plant.outputs.as_ref().unwrap().vertex_d[1].clone(),
        },
        ..setup(&plant, &bank, &gains, 0)
    };
    let (field, _) = compare(&s_wrong, &Frozen(0.3), 1, 0, &pw, &start(total), (0.01, 1));
    assert!(field > 1e-3, "wrong vertex: {field:.2e}");
    // mode 1's runtime (u from observer 1) against mode 2's model: compare() builds the model
    // of the mode it is given, so run the runtime field of mode 1 and the model of mode 2
    let a2 = synth::bank::switched_mode_matrix(&s.lp, 2, 0, 0, &pw).unwrap();
    let x0 = start(total);
    let f1 = switched::runtime_field(&s, &Frozen(0.3), 1, &x0);
    let m2 = &a2 * &x0;
    let diff = (&f1 - &m2).amax() / m2.amax();
    assert!(diff > 1e-3, "wrong mode: {diff:.2e}");
}

#[test]
fn the_switched_certificate_reports_every_mode_with_its_checks() {
    let plant = plant();
    let bank = bank_of(&plant);
    let gains = vec![DMatrix::from_row_slice(1, 2, &[-0.4, -0.3])];
    let lp = SwitchedLoop {
        plant: &plant,
        bank: &bank,
        gains: &gains,
    };
    let sw = certify_switched(&lp).unwrap();
    assert_eq!(sw.modes.len(), 4);
    for m in &sw.modes {
        // 4 plant vertices × 1 gain × 3 pair-weight vertices per observer (E_11, E_22 and
        // (E_12 + E_21)/2 for r = 2), 4 observers
        assert_eq!(m.vertices, 4 * 3usize.pow(4));
        assert_eq!(m.core_vertices, 12);
        eprintln!(
            "mode {}: solved {}, verified {}, decay {:.4}, core decay {:.4}, worst He {:.3e}, grid {:.3e} ({} points), max Re {:.3e}, ε {:?}",
            m.mode, m.solved, m.verified, m.decay, m.core_decay, m.worst_lyapunov_eigenvalue,
            m.worst_grid_eigenvalue, m.grid_points, m.worst_vertex_real_part, m.epsilon
        );
        if m.solved {
            // the grid's weights lie in the vertices' hull: its decay is at least the vertices'
            assert!(m.grid_decay >= m.decay - 1e-9 * m.decay.abs().max(1.0));
        }
        assert_eq!(
            m.verified,
            m.solved
                && m.worst_lyapunov_eigenvalue < 0.0
                && m.worst_grid_eigenvalue < 0.0
                && m.decay > 0.0
        );
    }
    assert_eq!(sw.certified, sw.modes.iter().all(|m| m.verified));
    assert_eq!(sw.dwell.is_some(), sw.certified);
    // this small plant's switched loop does certify over its vertices (measured: every mode
    // verified, τ_dwell ≈ 12.3 s); each mode's decay re-checked in f64 on its vertices
    assert!(sw.certified, "{:?}", sw.notes);
    for m in &sw.modes {
        let mats: Vec<DMatrix<f64>> = synth::bank::switched_mode_vertices(&lp, m.mode)
            .unwrap()
            .into_iter()
            .map(|v| v.a)
            .collect();
        let d = synth::bank::decay_rate(&m.p, &mats).unwrap();
        assert!(d > 0.0 && (d - m.decay).abs() <= 1e-9 * d.max(1.0));
    }
    assert_eq!(
        sw.notes.len(),
        sw.modes.iter().filter(|m| !m.verified).count()
    );
    eprintln!("dwell {:?}, notes {:?}", sw.dwell, sw.notes);
}
