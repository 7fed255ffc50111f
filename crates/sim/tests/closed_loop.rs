//! The closed loop's integration against an independent plain loop, and the adaptive
//! integrator's hand-over to RK4 where noise is on.

mod common;
use common::designed_law;

use nalgebra::DMatrix;
use sim::integrate::Stats;
use sim::run::{simulate, Integrator, LoopSetup, Plant as _, Scenario, TsPlant};
use sim::runtime::{Law, ObserverController};
use sim::signal::{End, Piece, Signal};
use sim::trace::{trace_columns, Signals};
use synth::controller::{design_controller, ControllerDesign, ControllerOptions};
use synth::descriptor::Plant;
use synth::observer::{design_observer, ObserverDesign, ObserverOptions, ObserverStructure};
use tsmodel::{Membership, PremiseMap, RuleBase, TsModel};

/// The test plants' signals as the vehicle's loop names them (x1, x2; rad/s, rad, kN·m).
fn signals() -> Signals {
    Signals::new(&[("x1", ""), ("x2", "")], &["rad/s"], &["rad"], &["kN·m"])
}

/// ξ = |x_1 − u|, a stand-in for the vehicle's |α_f|.
struct Slip;
impl PremiseMap for Slip {
    fn premise(&self, x: &[f64], u: &[f64]) -> f64 {
        (u[0] - x[0]).abs()
    }
}

struct Loop {
    model: TsModel,
    observer: ObserverDesign,
    controller: ControllerDesign,
}

impl Loop {
    /// The runtime under test. Without fault compensation the faults reach the plant (with it,
    /// the fault estimate is exact here and the plant would not see them).
    fn runtime(&self) -> ObserverController {
        let m = &self.model;
        ObserverController::new(
            &designed_law(&self.observer, &self.controller),
            &m.rules,
            &m.df,
            Law::NoFtc,
        )
        .unwrap()
    }
}

fn design() -> Loop {
    let a = vec![
        DMatrix::from_row_slice(2, 2, &[-3.0, -1.0, 1.0, -2.5]),
        DMatrix::from_row_slice(2, 2, &[-0.6, -1.0, 0.7, -0.5]),
    ];
    let b = DMatrix::from_row_slice(2, 1, &[0.3, 3.5]);
    let c = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
    let bd = DMatrix::from_row_slice(2, 1, &[0.0, 0.33]);
    let df = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    let plant = Plant::new(
        a.clone(),
        vec![b.clone(), b.clone()],
        c.clone(),
        bd.clone(),
        df.clone(),
        None,
    )
    .unwrap();
    let observer = design_observer(
        &plant,
        &ObserverOptions {
            structure: ObserverStructure::Injection,
            ..Default::default()
        },
    )
    .unwrap();
    let controller = design_controller(
        &a,
        &[b.clone(), b.clone()],
        &c,
        &ControllerOptions {
            // above the open loop's decay, so the gains are not ~0 and faults reach the plant
            decay: 1.0,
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
    let model = TsModel::new(a, vec![b.clone(), b], c, bd, df, rules).unwrap();
    Loop {
        model,
        observer,
        controller,
    }
}

fn piece(from: f64, to: f64, from_end: End, to_end: End, signal: Signal) -> Piece {
    Piece {
        from,
        to,
        from_end,
        to_end,
        signal: Box::new(signal),
    }
}

/// Switches at multiples of the step, among them a closed end (0.8) and an open start (1.2),
/// where the value at the switch differs from the value just after it.
fn scenario(fault: Signal) -> Scenario {
    Scenario {
        duration: 2.0,
        step: 1e-3,
        x0: vec![0.02, -0.01],
        known_input: vec![Signal::Sine {
            amplitude: 0.04,
            frequency_hz: 1.0,
            on: 0.1,
            off: 1.9,
            ramp: 0.2,
        }],
        disturbance: vec![Signal::Step {
            at: 0.5,
            before: 0.0,
            after: 0.2,
        }],
        faults: vec![fault],
        stuck: Vec::new(),
    }
}

fn run(lp: &Loop, scenario: &Scenario, integrator: Integrator) -> (Vec<Vec<f64>>, Stats) {
    run_faults(lp, scenario, integrator, true)
}

/// As [`run`], with the faults applied or not (the fault-free twin).
fn run_faults(
    lp: &Loop,
    scenario: &Scenario,
    integrator: Integrator,
    with_faults: bool,
) -> (Vec<Vec<f64>>, Stats) {
    let m = &lp.model;
    let compiled = scenario.compile(2, 1, 1, 1).unwrap();
    let runtime = lp.runtime();
    let plant = TsPlant {
        model: m,
        premise: &Slip,
    };
    let setup = LoopSetup {
        plant: &plant,
        premise: &Slip,
        rules: &m.rules,
        c: &m.c,
        rule_c: None,
        df: &m.df,
        runtime,
        scenario: &compiled,
        with_faults,
    };
    let trace = simulate(setup, integrator, trace_columns(&signals(), 2)).unwrap();
    (trace.rows().map(<[f64]>::to_vec).collect(), trace.stats)
}

/// Plain RK4 at the scenario's step, every stage evaluated, signals from the step's interior
/// (probe t + h/2): the textbook loop, sharing nothing with `simulate` but the runtime and plant.
fn plain_rk4(lp: &Loop, scenario: &Scenario) -> Vec<[f64; 5]> {
    let m = &lp.model;
    let compiled: Vec<_> = [
        &scenario.known_input[0],
        &scenario.disturbance[0],
        &scenario.faults[0],
    ]
    .iter()
    .map(|s| s.compile().unwrap())
    .collect();
    let mut rt = lp.runtime();
    let plant = TsPlant {
        model: m,
        premise: &Slip,
    };
    let mut f = |t: f64, probe: f64, w: &[f64; 5]| -> [f64; 5] {
        let (delta, d, fault) = (
            compiled[0].value_probe(t, probe),
            compiled[1].value_probe(t, probe),
            compiled[2].value_probe(t, probe),
        );
        let y = [w[0], w[1] + fault];
        let mut out = [0.0; 5];
        rt.evaluate(&Slip, &w[2..], &y, &[delta], &mut out[2..])
            .unwrap();
        let u_tot = [delta + rt.u()[0]];
        plant.derivative(&w[..2], &u_tot, &[d], &mut out[..2]);
        out
    };
    let h = scenario.step;
    let steps = (scenario.duration / h).round() as usize;
    let mut w = [scenario.x0[0], scenario.x0[1], 0.0, 0.0, 0.0];
    let mut states = vec![w];
    let axpy = |w: &[f64; 5], a: f64, k: &[f64; 5]| std::array::from_fn(|i| w[i] + a * k[i]);
    for k in 0..steps {
        let t = k as f64 * h;
        let probe = t + 0.5 * h;
        let k1 = f(t, probe, &w);
        let k2 = f(t + 0.5 * h, probe, &axpy(&w, 0.5 * h, &k1));
        let k3 = f(t + 0.5 * h, probe, &axpy(&w, 0.5 * h, &k2));
        let k4 = f(t + h, probe, &axpy(&w, h, &k3));
        w = std::array::from_fn(|i| w[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        states.push(w);
    }
    states
}

/// Held noise on (0.5, 1.0) s.
fn noise_window(seed: u64, hold: f64) -> Signal {
    Signal::Piecewise {
        pieces: vec![piece(
            0.5,
            1.0,
            End::Closed,
            End::Open,
            Signal::Noise {
                std: 0.5,
                seed,
                hold,
            },
        )],
    }
}

/// Largest gap between the plant states (trace columns 1 and 2) of two runs.
fn worst_state_gap<'a>(
    a: impl Iterator<Item = &'a [f64]>,
    b: impl Iterator<Item = [f64; 2]>,
) -> f64 {
    a.zip(b)
        .map(|(r, p)| (r[1] - p[0]).abs().max((r[2] - p[1]).abs()))
        .fold(0.0, f64::max)
}

#[test]
fn rk4_with_first_stage_reuse_matches_the_plain_loop() {
    let lp = design();
    let fault = Signal::Piecewise {
        pieces: vec![
            piece(
                0.3,
                0.8,
                End::Closed,
                End::Closed,
                Signal::Constant { value: 0.05 },
            ),
            piece(
                1.2,
                1.6,
                End::Open,
                End::Open,
                Signal::Ramp {
                    from: 1.2,
                    slope: -0.1,
                },
            ),
        ],
    };
    let sc = scenario(fault);
    let (rows, stats) = run(&lp, &sc, Integrator::Rk4);
    let plain = plain_rk4(&lp, &sc);
    assert_eq!(rows.len(), plain.len());
    // Trace columns: t, x1, x2, x1 est, x2 est, f1, f1 est, …; the estimate is z + H y, so compare
    // the plant states directly.
    let worst = worst_state_gap(
        rows.iter().map(|r| &r[..]),
        plain.iter().map(|p| [p[0], p[1]]),
    );
    assert!(worst < 1e-12, "plant states differ by {worst:e}");
    // 4 evaluations per step, plus one more at each sample that is a switch time (the value as
    // written there differs from the next step's)
    let steps = (sc.duration / sc.step).round() as usize;
    assert!(
        stats.rhs_evaluations >= 4 * steps && stats.rhs_evaluations <= 4 * steps + 12,
        "{} evaluations for {steps} steps",
        stats.rhs_evaluations
    );
}

#[test]
fn rk4_with_noise_matches_the_plain_loop() {
    // Inside a noise window no stage is re-used: held noise may take other values at the
    // sample instant and at the next step's midpoint: with a 1.2345 ms hold on 1 ms steps, about
    // half of the hold boundaries fall between the two (and none on a midpoint).
    let lp = design();
    let sc = scenario(noise_window(3, 1.2345e-3));
    let (rows, _) = run(&lp, &sc, Integrator::Rk4);
    let plain = plain_rk4(&lp, &sc);
    let worst = worst_state_gap(
        rows.iter().map(|r| &r[..]),
        plain.iter().map(|p| [p[0], p[1]]),
    );
    assert!(worst < 1e-12, "plant states differ by {worst:e}");
}

#[test]
fn dormand_prince_hands_noise_windows_to_rk4() {
    let lp = design();
    let sc = scenario(noise_window(7, 1e-3));
    let (fixed, fixed_stats) = run(&lp, &sc, Integrator::Rk4Sampled { sample: 0.05 });
    let (adaptive, adaptive_stats) = run(
        &lp,
        &sc,
        Integrator::Dp45 {
            rtol: 1e-9,
            atol: 1e-12,
            sample: 0.05,
        },
    );
    assert_eq!(fixed.len(), adaptive.len());
    let worst = worst_state_gap(
        fixed.iter().map(|r| &r[..]),
        adaptive.iter().map(|r| [r[1], r[2]]),
    );
    // Both see the same noise sequence on the same grid inside the window; outside, the two
    // integrators agree to their accuracy. Stepping over the window adaptively would see the
    // noise at one probe per segment and miss this by orders of magnitude.
    assert!(worst < 1e-7, "RK4 and DP45 + RK4 differ by {worst:e}");
    let window_evaluations = 3 * 500;
    assert!(
        adaptive_stats.rhs_evaluations > window_evaluations
            && adaptive_stats.rhs_evaluations < fixed_stats.rhs_evaluations,
        "adaptive {} vs fixed {}",
        adaptive_stats.rhs_evaluations,
        fixed_stats.rhs_evaluations
    );
}

/// Held noise on [from, 1.0) s with the given hold.
fn noise_from(from: f64, seed: u64, hold: f64) -> Signal {
    Signal::Piecewise {
        pieces: vec![piece(
            from,
            1.0,
            End::Closed,
            End::Open,
            Signal::Noise {
                std: 0.5,
                seed,
                hold,
            },
        )],
    }
}

/// Plain RK4 at step `h` (which divides the hold and the window's start, so no step of the
/// plain loop crosses a jump of the noise), sampled at the DP45 run's 0.05 s samples.
fn plain_on_the_hold_grid(lp: &Loop, sc: &Scenario, h: f64) -> Vec<[f64; 2]> {
    let fine = Scenario {
        step: h,
        ..sc.clone()
    };
    let per_sample = (0.05 / h).round() as usize;
    plain_rk4(lp, &fine)
        .iter()
        .step_by(per_sample)
        .map(|p| [p[0], p[1]])
        .collect()
}

#[test]
fn dormand_prince_integrates_each_long_hold_adaptively() {
    // A 12.5 ms hold on [0.5, 1.0): every hold boundary is a breakpoint, DP45 integrates each
    // hold, and the result is the plain RK4 loop on a grid that respects the holds (0.5 ms,
    // 25 steps per hold), to the two integrators' accuracy. A step across a boundary would see
    // one noise value for two holds: ~0.5 · 0.0125 s of a wrong input, orders above 1e-7.
    let lp = design();
    let sc = scenario(noise_from(0.5, 11, 0.0125));
    let (adaptive, adaptive_stats) = run(
        &lp,
        &sc,
        Integrator::Dp45 {
            rtol: 1e-9,
            atol: 1e-12,
            sample: 0.05,
        },
    );
    let plain = plain_on_the_hold_grid(&lp, &sc, 5e-4);
    assert_eq!(adaptive.len(), plain.len());
    let worst = worst_state_gap(adaptive.iter().map(|r| &r[..]), plain.into_iter());
    assert!(worst < 1e-7, "DP45 and the plain loop differ by {worst:e}");
    // 40 holds of at least one 7-stage step each, far fewer than the 4 per millisecond of
    // fixed steps in the window
    let (_, fixed_stats) = run(&lp, &sc, Integrator::Rk4Sampled { sample: 0.05 });
    assert!(
        adaptive_stats.rhs_evaluations >= 40 * 6
            && 2 * adaptive_stats.rhs_evaluations < fixed_stats.rhs_evaluations,
        "adaptive {} vs fixed {}",
        adaptive_stats.rhs_evaluations,
        fixed_stats.rhs_evaluations
    );
}

#[test]
fn a_window_off_the_hold_grid_is_integrated_hold_by_hold() {
    // The campaign's case: hold = step, the window opening between two hold boundaries. The
    // first, partial hold [0.50025, 0.501) and every later one are one RK4 step each; the plain
    // loop at 0.25 ms (on the grid of the holds and of the window's start) agrees.
    let lp = design();
    let sc = scenario(noise_from(0.50025, 5, 1e-3));
    let (adaptive, _) = run(
        &lp,
        &sc,
        Integrator::Dp45 {
            rtol: 1e-9,
            atol: 1e-12,
            sample: 0.05,
        },
    );
    let plain = plain_on_the_hold_grid(&lp, &sc, 2.5e-4);
    let worst = worst_state_gap(adaptive.iter().map(|r| &r[..]), plain.into_iter());
    assert!(worst < 1e-7, "DP45 and the plain loop differ by {worst:e}");
}

#[test]
fn the_fault_free_twin_has_no_breakpoints_from_fault_noise() {
    // Without faults the fault signal is zero whatever it holds: the run with noise in the
    // fault is the run with a zero fault on the same window, step for step.
    let lp = design();
    let dp45 = Integrator::Dp45 {
        rtol: 1e-6,
        atol: 1e-8,
        sample: 0.05,
    };
    let (noisy, noisy_stats) = run_faults(&lp, &scenario(noise_window(7, 1e-3)), dp45, false);
    let zero = Signal::Piecewise {
        pieces: vec![piece(
            0.5,
            1.0,
            End::Closed,
            End::Open,
            Signal::Constant { value: 0.0 },
        )],
    };
    let (quiet, quiet_stats) = run_faults(&lp, &scenario(zero), dp45, false);
    assert_eq!(noisy, quiet);
    assert_eq!(noisy_stats.rhs_evaluations, quiet_stats.rhs_evaluations);
    // and with the faults on, each of the 500 holds of the window is one RK4 step (4
    // evaluations), several times the fault-free run's whole cost
    let (_, faulty_stats) = run_faults(&lp, &scenario(noise_window(7, 1e-3)), dp45, true);
    assert!(
        faulty_stats.rhs_evaluations >= 4 * 500
            && 4 * noisy_stats.rhs_evaluations < faulty_stats.rhs_evaluations,
        "with faults {}, fault-free {}",
        faulty_stats.rhs_evaluations,
        noisy_stats.rhs_evaluations
    );
}

/// An open-loop run of an unstable plant (A = 5 I, the observer designed for the stable one)
/// ends with `Diverged` near the time its growth e^{5t} from x0 ≈ 0.02 crosses the limit of
/// 1e12: t = ln(1e12 / 0.02) / 5 ≈ 6.3 s (the inputs shift it by a fraction of a second), and
/// not with the runtime's "no rule fires" at an absurd premise value.
#[test]
fn an_unstable_loop_is_reported_as_diverged_with_its_time() {
    let lp = design();
    let m = &lp.model;
    let unstable = TsModel::new(
        vec![DMatrix::identity(2, 2) * 5.0; 2],
        m.b.clone(),
        m.c.clone(),
        m.bd.clone(),
        m.df.clone(),
        m.rules.clone(),
    )
    .unwrap();
    let mut sc = scenario(Signal::Constant { value: 0.0 });
    sc.duration = 10.0;
    let compiled = sc.compile(2, 1, 1, 1).unwrap();
    let runtime = ObserverController::new(
        &designed_law(&lp.observer, &lp.controller),
        &m.rules,
        &m.df,
        Law::OpenLoop,
    )
    .unwrap();
    let plant = TsPlant {
        model: &unstable,
        premise: &Slip,
    };
    for integrator in [
        Integrator::Rk4,
        Integrator::Dp45 {
            rtol: 1e-6,
            atol: 1e-8,
            sample: 0.05,
        },
    ] {
        let setup = LoopSetup {
            plant: &plant,
            premise: &Slip,
            rules: &m.rules,
            c: &m.c,
            rule_c: None,
            df: &m.df,
            runtime: runtime.clone(),
            scenario: &compiled,
            with_faults: true,
        };
        match simulate(setup, integrator, trace_columns(&signals(), 2)) {
            Err(e @ sim::SimError::Diverged { t, .. }) => {
                assert!((5.5..7.0).contains(&t), "{integrator:?}: {e}");
                assert!(e.to_string().starts_with("diverged at t = "), "{e}");
            }
            other => panic!("{integrator:?}: expected Diverged, got {other:?}"),
        }
    }
}

/// A T–S plant with more rules than the stack buffer (10 > 8) blends every rule:
/// `TsPlant::derivative` equals `TsModel::derivative` at the weights of its premise.
#[test]
fn a_ts_plant_with_many_rules_uses_all_of_them() {
    let r = 10;
    let a: Vec<_> = (0..r)
        .map(|j| DMatrix::from_row_slice(2, 2, &[-1.0 - j as f64, 0.5, 0.1 * j as f64, -2.0]))
        .collect();
    let b: Vec<_> = (0..r)
        .map(|j| DMatrix::from_row_slice(2, 1, &[0.3, 1.0 + j as f64]))
        .collect();
    // bells centred 0.1 apart: at ξ = 0.45 every rule has a weight > 1e-3
    let rules = RuleBase::new(
        (0..r)
            .map(|j| Membership::GeneralizedBell {
                a: 0.3,
                b: 1.0,
                c: 0.1 * j as f64,
            })
            .collect(),
    )
    .unwrap();
    let model = TsModel::new(
        a,
        b,
        DMatrix::identity(2, 2),
        DMatrix::from_row_slice(2, 1, &[0.0, 0.33]),
        DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        rules,
    )
    .unwrap();
    let plant = TsPlant {
        model: &model,
        premise: &Slip,
    };
    let (x, u, d) = ([0.05, -0.2], [0.5], [0.7]);
    let mu = model.rules.weights(Slip.premise(&x, &u)).unwrap();
    assert!(mu.iter().all(|&w| w > 1e-3), "{mu:?}");
    let want = model.derivative(
        &mu,
        &nalgebra::DVector::from_row_slice(&x),
        &nalgebra::DVector::from_row_slice(&u),
        &nalgebra::DVector::from_row_slice(&d),
    );
    let mut got = [0.0; 2];
    plant.derivative(&x, &u, &d, &mut got);
    for i in 0..2 {
        assert!((got[i] - want[i]).abs() < 1e-12, "{got:?} vs {want}");
    }
}

/// A design read from a file may be inconsistent: each broken matrix is named by
/// `ObserverController::new` instead of panicking in a product later.
#[test]
fn an_inconsistent_design_is_refused_by_name() {
    let lp = design();
    let m = &lp.model;
    let build = |observer: &ObserverDesign, controller: &ControllerDesign| {
        ObserverController::new(
            &designed_law(observer, controller),
            &m.rules,
            &m.df,
            Law::Ftc,
        )
        .map(|_| ())
        .map_err(|e| e.to_string())
    };
    assert!(build(&lp.observer, &lp.controller).is_ok());
    let mut o = lp.observer.clone();
    o.n[1] = DMatrix::zeros(3, 1);
    assert_eq!(
        build(&o, &lp.controller).unwrap_err(),
        "design: observer N_2 is 3×1, expected 3×2"
    );
    let mut o = lp.observer.clone();
    o.t = DMatrix::zeros(3, 2);
    assert!(build(&o, &lp.controller)
        .unwrap_err()
        .contains("observer T is 3×2, expected 3×3"));
    let mut o = lp.observer.clone();
    o.b_bar.pop();
    assert!(build(&o, &lp.controller)
        .unwrap_err()
        .contains("2 rules but 1 matrices in observer Bbar"));
    let mut c = lp.controller.clone();
    c.k[1] = DMatrix::zeros(1, 3);
    assert!(build(&lp.observer, &c)
        .unwrap_err()
        .contains("controller K_2 is 1×3, expected 1×2"));
    let mut c = lp.controller.clone();
    c.k[0][(0, 0)] = f64::INFINITY;
    assert!(build(&lp.observer, &c)
        .unwrap_err()
        .contains("controller K_1 holds a non-finite number"));
}
