//! The runtime's `evaluate` is what an ECU would run: it must not allocate.

mod common;
use common::designed_law;

use nalgebra::DMatrix;
use sim::runtime::{Law, ObserverController};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use synth::controller::{design_controller, ControllerOptions};
use synth::descriptor::Plant;
use synth::observer::{design_observer, ObserverOptions, ObserverStructure};
use tsmodel::{Membership, PremiseMap, RuleBase};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// ξ = |x_1 − u|, a stand-in for the vehicle's |α_f|.
struct Slip;
impl PremiseMap for Slip {
    fn premise(&self, x: &[f64], u: &[f64]) -> f64 {
        (u[0] - x[0]).abs()
    }
}

#[test]
fn evaluate_does_not_allocate() {
    let a1 = DMatrix::from_row_slice(2, 2, &[-3.0, -1.0, 1.0, -2.5]);
    let a2 = DMatrix::from_row_slice(2, 2, &[-0.6, -1.0, 0.7, -0.5]);
    let b = DMatrix::from_row_slice(2, 1, &[0.3, 3.5]);
    let c = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 1.0]);
    let df = DMatrix::from_row_slice(2, 1, &[1.0, 0.0]);
    let plant = Plant::new(
        vec![a1.clone(), a2.clone()],
        vec![b.clone(), b.clone()],
        c.clone(),
        DMatrix::from_row_slice(2, 1, &[0.0, 0.33]),
        df.clone(),
        None,
    )
    .unwrap();
    let obs = design_observer(
        &plant,
        &ObserverOptions {
            structure: ObserverStructure::Injection,
            ..Default::default()
        },
    )
    .unwrap();
    let ctl = design_controller(
        &[a1, a2],
        &[b.clone(), b],
        &c,
        &ControllerOptions {
            decay: 0.1,
            ..Default::default()
        },
    )
    .unwrap();
    let rules = RuleBase::new(vec![
        Membership::GeneralizedBell {
            a: 0.05,
            b: 1.0,
            c: 0.0,
        },
        Membership::GeneralizedBell {
            a: 0.2,
            b: 2.0,
            c: 0.25,
        },
    ])
    .unwrap();
    let mut rt = ObserverController::new(&designed_law(&obs, &ctl), &rules, &df, Law::Ftc).unwrap();
    let z = vec![0.01, -0.02, 0.003];
    let mut zdot = vec![0.0; 3];
    let y = [0.05, 0.04];
    let u_ext = [0.02];
    rt.evaluate(&Slip, &z, &y, &u_ext, &mut zdot).unwrap();
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for k in 0..1000 {
        let u = [0.02 * (k as f64 * 0.01).sin()];
        rt.evaluate(&Slip, &z, &y, &u, &mut zdot).unwrap();
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(
        after - before,
        0,
        "evaluate allocated {} times",
        after - before
    );
    assert!(zdot.iter().all(|v| v.is_finite()) && rt.u()[0].is_finite());

    // a grid rule base of two premises (four rules): every premise evaluated, no allocation
    // either (in the same test: the allocation counter is global to the process)
    let a = [a1g(), a2g(), a1g(), a2g()];
    let bs = vec![b4(); 4];
    let plant4 = Plant::new(
        a.to_vec(),
        bs.clone(),
        c.clone(),
        DMatrix::from_row_slice(2, 1, &[0.0, 0.33]),
        df.clone(),
        None,
    )
    .unwrap();
    let obs4 = design_observer(
        &plant4,
        &ObserverOptions {
            structure: ObserverStructure::Injection,
            ..Default::default()
        },
    )
    .unwrap();
    let ctl4 = design_controller(
        &a,
        &bs,
        &c,
        &ControllerOptions {
            decay: 0.1,
            ..Default::default()
        },
    )
    .unwrap();
    let sector = |lo: f64, hi: f64| {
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
    };
    let grid = RuleBase::grid(vec![sector(0.0, 1.0), sector(-1.0, 1.0)]).unwrap();
    let mut rt4 =
        ObserverController::new(&designed_law(&obs4, &ctl4), &grid, &df, Law::Ftc).unwrap();
    rt4.evaluate(&TwoPremises, &z, &y, &u_ext, &mut zdot)
        .unwrap();
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for k in 0..1000 {
        let u = [0.02 * (k as f64 * 0.01).sin()];
        rt4.evaluate(&TwoPremises, &z, &y, &u, &mut zdot).unwrap();
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(
        after - before,
        0,
        "evaluate (grid) allocated {} times",
        after - before
    );
    let mu = rt4.mu();
    assert!((mu.iter().sum::<f64>() - 1.0).abs() < 1e-14 && mu.iter().all(|&v| v >= 0.0));
    // a premise map that gives one premise for a grid of two is refused, not misread
    assert!(rt4.evaluate(&Slip, &z, &y, &u_ext, &mut zdot).is_err());

    // the x̂-form observer of per-rule output maps (METHOD.md §3d): no allocation either
    let c2 = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.8]);
    let maps = vec![c.clone(), c2];
    let plant_o = Plant::new(
        plant.a.clone(),
        plant.b.clone(),
        c.clone(),
        DMatrix::from_row_slice(2, 1, &[0.0, 0.33]),
        df.clone(),
        None,
    )
    .unwrap()
    .with_outputs(synth::descriptor::RuleOutputs {
        vertex_c: maps.clone(),
        c: maps,
        d: vec![DMatrix::zeros(2, 1); 2],
        vertex_d: vec![DMatrix::zeros(2, 1); 2],
    })
    .unwrap();
    let obs_o = design_observer(
        &plant_o,
        &ObserverOptions {
            structure: ObserverStructure::Injection,
            ..Default::default()
        },
    )
    .unwrap();
    let ro = obs_o.rule_outputs.as_ref().unwrap();
    let law = sim::runtime::DesignedLaw {
        outputs: Some(sim::runtime::DesignedOutputs {
            a_tilde: &ro.a_tilde,
            k: &obs_o.k,
            c: &ro.c_tilde,
            d: &ro.d_tilde,
        }),
        ..designed_law(&obs_o, &ctl)
    };
    let mut rt_o = ObserverController::new(&law, &rules, &df, Law::Ftc).unwrap();
    rt_o.evaluate(&Slip, &z, &y, &u_ext, &mut zdot).unwrap();
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for k in 0..1000 {
        let u = [0.02 * (k as f64 * 0.01).sin()];
        rt_o.evaluate(&Slip, &z, &y, &u, &mut zdot).unwrap();
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(
        after - before,
        0,
        "evaluate (x̂-form) allocated {} times",
        after - before
    );
    assert!(zdot.iter().all(|v| v.is_finite()) && rt_o.u()[0].is_finite());
}

fn a1g() -> DMatrix<f64> {
    DMatrix::from_row_slice(2, 2, &[-3.0, -1.0, 1.0, -2.5])
}

fn a2g() -> DMatrix<f64> {
    DMatrix::from_row_slice(2, 2, &[-0.6, -1.0, 0.7, -0.5])
}

fn b4() -> DMatrix<f64> {
    DMatrix::from_row_slice(2, 1, &[0.3, 3.5])
}

/// z = (|x_1 − u| clamped into [0, 1], x_2): two premises for a grid rule base.
struct TwoPremises;
impl PremiseMap for TwoPremises {
    fn premise(&self, x: &[f64], u: &[f64]) -> f64 {
        (u[0] - x[0]).abs().min(1.0)
    }
    fn premise_count(&self) -> usize {
        2
    }
    fn premises_into(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        out[0] = self.premise(x, u);
        out[1] = x[1];
    }
}
