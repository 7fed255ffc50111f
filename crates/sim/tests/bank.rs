//! The runtime observer bank (METHOD.md §10a) on a small plant that is not the vehicle:
//! ẋ = A x + B u + B_d d with A = [[−1, 1], [0, −2]], B = B_d = [0; 1], three sensors
//! y = (x1, x1, x2) + noise. Hypotheses: no fault, sensor 1, 2 or 3 faulty. Each single-sensor
//! bias is structurally isolable (synth's DC-gain check, asserted below): sensors 1 and 2 are
//! redundant (their difference is a parity relation), and sensor 3 is the only one of x2 but
//! x2 drives x1, so a bias on it contradicts the x1 sensors through the dynamics.
//!
//! The loop is closed on the bank's selected estimate, u = −F x̂_sel + v(t), plant and bank
//! both at dt = 1 ms (the plant by RK4 with u held, the bank by its own RK4 step).

mod common;
use nalgebra::DMatrix;
use sim::bank::{
    calibrate_adaptive_threshold, calibrate_thresholds, steady_state_isolable_bias, upper_hull,
    BankMember, Excitation, LogicParams, ObserverBank,
};
use sim::random::{box_muller, splitmix64};
use std::cell::Cell;
use synth::bank::{design_bank, dwell_time, mode_lyapunov, BankDesign, BankOptions};
use synth::descriptor::{block_diag, Plant};
use tsmodel::{Membership, PremiseMap, RuleBase};

// Allocation counting per thread, so the other tests running in parallel do not count.
struct Counting;
thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}
unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
}
#[global_allocator]
static GLOBAL: Counting = Counting;

const DT: f64 = 1e-3;
const T_END: f64 = 8.0;
const ONSET: f64 = 4.0;
const BIAS: f64 = 0.2;
const NOISE: f64 = 0.01;
const F: [f64; 2] = [0.5, 0.5];

/// A linear plant has one rule; the premise is irrelevant.
struct Linear;
impl PremiseMap for Linear {
    fn premise(&self, _x: &[f64], _u: &[f64]) -> f64 {
        0.0
    }
}

fn rules() -> RuleBase {
    RuleBase::new(vec![Membership::Trapezoidal {
        a: -2.0,
        b: -1.0,
        c: 1.0,
        d: 2.0,
    }])
    .unwrap()
}

fn a() -> DMatrix<f64> {
    DMatrix::from_row_slice(2, 2, &[-1.0, 1.0, 0.0, -2.0])
}
fn b() -> DMatrix<f64> {
    DMatrix::from_row_slice(2, 1, &[0.0, 1.0])
}
fn c() -> DMatrix<f64> {
    DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 1.0, 0.0, 0.0, 1.0])
}

fn design() -> BankDesign {
    let plant = Plant::new(
        vec![a()],
        vec![b()],
        c(),
        b(),
        c().columns(0, 1).into(),
        None,
    )
    .unwrap();
    let bank = design_bank(
        &plant,
        &[vec![], vec![0], vec![1], vec![2]],
        &BankOptions::default(),
    )
    .unwrap();
    assert!(bank.isolable, "{:?}", bank.isolability_notes);
    bank
}

fn params(thresholds: Vec<f64>, dwell: f64) -> LogicParams {
    LogicParams {
        thresholds,
        slopes: Vec::new(),
        excitation: None,
        variance_thresholds: Vec::new(),
        confirm: 0.0,
        release: 0.7,
        debounce: 0.05,
        dwell,
        filter_tau: 0.05,
        warmup: 1.0,
    }
}

fn runtime(design: &BankDesign, p: LogicParams) -> ObserverBank {
    let members: Vec<BankMember<'_>> = design.hypotheses.iter().map(common::bank_member).collect();
    ObserverBank::new(&members, &c(), &rules(), 1, p).unwrap()
}

/// A standard normal sample from the counter-based stream (seed, index).
fn normal(seed: u64, i: u64) -> f64 {
    let a = splitmix64(seed.wrapping_mul(0x1000_0000_01b3) ^ (2 * i));
    let b = splitmix64(seed.wrapping_mul(0x1000_0000_01b3) ^ (2 * i + 1));
    let u1 = ((a >> 11) as f64 + 1.0) / (1u64 << 53) as f64;
    let u2 = (b >> 11) as f64 / (1u64 << 53) as f64;
    box_muller(u1, u2)
}
fn uniform(seed: u64, i: u64) -> f64 {
    (splitmix64(seed ^ 0xABCD_0000 ^ i) >> 11) as f64 / (1u64 << 53) as f64
}

/// What one run measured.
struct Outcome {
    /// Largest ρ_k after the warm-up (before the onset when there is a fault).
    peaks: Vec<f64>,
    /// (time, new decision) of every switch.
    switches: Vec<(f64, usize)>,
    /// Samples with the no-fault alarm raised before the onset.
    early_alarms: usize,
    /// Largest |x| over the run.
    x_max: f64,
}

/// One closed-loop run: random initial state, disturbance d(t) = a sin(ω t + φ) and reference
/// v(t), Gaussian sensor noise of σ = NOISE; `fault = Some((sensor, bias))` from ONSET on.
fn run(design: &BankDesign, p: LogicParams, seed: u64, fault: Option<(usize, f64)>) -> Outcome {
    let mut bank = runtime(design, p);
    let (a, b) = (a(), b());
    let mut x = [uniform(seed, 1) - 0.5, uniform(seed, 2) - 0.5];
    let amp = 0.3 * uniform(seed, 3);
    let om = 0.5 + 4.5 * uniform(seed, 4);
    let ph = std::f64::consts::TAU * uniform(seed, 5);
    let d = |t: f64| amp * (om * t + ph).sin();
    let v = |t: f64| 0.5 * (1.3 * t).sin() + 0.3 * (3.1 * t + ph).sin();
    let f = |x: &[f64; 2], u: f64, dd: f64| {
        [
            a[(0, 0)] * x[0] + a[(0, 1)] * x[1] + b[(0, 0)] * (u + dd),
            a[(1, 0)] * x[0] + a[(1, 1)] * x[1] + b[(1, 0)] * (u + dd),
        ]
    };
    let steps = (T_END / DT).round() as usize;
    let mut out = Outcome {
        peaks: vec![0.0; bank.len()],
        switches: Vec::new(),
        early_alarms: 0,
        x_max: 0.0,
    };
    let mut u = 0.0;
    let mut last = bank.decision();
    for s in 0..steps {
        let t = s as f64 * DT;
        let mut y = [x[0], x[0], x[1]];
        for (i, yi) in y.iter_mut().enumerate() {
            *yi += NOISE * normal(seed, (s * 3 + i) as u64);
        }
        if let Some((k, bias)) = fault {
            if t >= ONSET {
                y[k] += bias;
            }
        }
        bank.step(&Linear, &y, &[u], DT).unwrap();
        if bank.decision() != last {
            last = bank.decision();
            out.switches.push((t, last));
        }
        if t >= 1.0 && (fault.is_none() || t < ONSET) {
            for (k, pk) in out.peaks.iter_mut().enumerate() {
                *pk = pk.max(bank.residual(k));
            }
            out.early_alarms += bank.detected() as usize;
        }
        // The law reads the selected estimate (computed from y(t), before the step's advance).
        let xh = bank.estimate();
        u = -(F[0] * xh[0] + F[1] * xh[1]) + v(t);
        // Plant RK4 over [t, t + dt] with u held.
        let k1 = f(&x, u, d(t));
        let x2 = [x[0] + 0.5 * DT * k1[0], x[1] + 0.5 * DT * k1[1]];
        let k2 = f(&x2, u, d(t + 0.5 * DT));
        let x3 = [x[0] + 0.5 * DT * k2[0], x[1] + 0.5 * DT * k2[1]];
        let k3 = f(&x3, u, d(t + 0.5 * DT));
        let x4 = [x[0] + DT * k3[0], x[1] + DT * k3[1]];
        let k4 = f(&x4, u, d(t + DT));
        for i in 0..2 {
            x[i] += DT / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        out.x_max = out.x_max.max(x[0].abs()).max(x[1].abs());
    }
    out
}

/// τ_k = 1.5 × the largest ρ_k over 20 fault-free calibration runs (seeds 1000..1020).
fn calibrated(design: &BankDesign) -> Vec<f64> {
    let peaks: Vec<Vec<f64>> = (1000..1020)
        .map(|seed| run(design, params(vec![1e9; 4], 0.0), seed, None).peaks)
        .collect();
    calibrate_thresholds(&peaks, 1.5).unwrap()
}

/// The Hespanha–Morse dwell time of the loop switching between the four estimates. With every
/// observer running, the state (x, e_1, …, e_4) is common to the modes, and in mode k
/// ẋ = (A − B F) x + B F e_k,x, ė_j = T_j M_j e_j: block-triangular, one Lyapunov matrix each.
fn dwell(design: &BankDesign) -> f64 {
    let acl = a() - b() * DMatrix::from_row_slice(1, 2, &F);
    let errs: Vec<DMatrix<f64>> = design
        .hypotheses
        .iter()
        .map(|h| &h.observer.t * &h.observer.m[0])
        .collect();
    let mut ee = DMatrix::zeros(0, 0);
    for e in &errs {
        ee = block_diag(&ee, e);
    }
    let nt = 2 + ee.nrows();
    let bf = b() * DMatrix::from_row_slice(1, 2, &F);
    let mut modes = Vec::new();
    let mut off = 2;
    for e in &errs {
        let mut m = block_diag(&acl, &ee);
        m.view_mut((0, off), (2, 2)).copy_from(&bf);
        off += e.nrows();
        assert_eq!(m.nrows(), nt);
        modes.push(mode_lyapunov(&[m]).unwrap());
    }
    let p: Vec<DMatrix<f64>> = modes.iter().map(|m| m.p.clone()).collect();
    let lam: Vec<f64> = modes.iter().map(|m| m.decay).collect();
    let d = dwell_time(&p, &lam).unwrap();
    eprintln!(
        "dwell: μ = {:.3}, λ = {:.3} 1/s, τ_dwell = {:.3} s",
        d.mu, d.decay, d.dwell
    );
    assert!(d.mu >= 1.0 && d.dwell >= 0.0 && d.dwell.is_finite());
    d.dwell
}

/// (b) A bias of 0.2 on sensor k at t = 4 s is isolated as hypothesis k (one switch, to the
/// right hypothesis) within 0.5 s, for every k and several seeds; (c) fault-free runs with
/// other seeds never leave the no-fault hypothesis.
#[test]
fn bias_faults_are_isolated_and_fault_free_runs_are_not() {
    let design = design();
    for h in &design.hypotheses {
        eprintln!(
            "hypothesis {:?}: γ = {:.3}, λ = {:.3}, decay {:.3}, DC gains {:?}",
            h.sensors, h.gamma, h.lambda, h.lyapunov.decay, h.fault_dc_gain
        );
    }
    let thresholds = calibrated(&design);
    eprintln!("thresholds {thresholds:?}");
    // The fault size used here is above the steady-state isolability limit of every sensor.
    let sensors: Vec<&[usize]> = design.hypotheses.iter().map(|h| &h.sensors[..]).collect();
    let gains: Vec<&[f64]> = design
        .hypotheses
        .iter()
        .map(|h| &h.fault_dc_gain[..])
        .collect();
    let limit = steady_state_isolable_bias(&sensors, &gains, &thresholds);
    eprintln!("steady-state isolable bias per sensor {limit:?}");
    assert!(limit.iter().all(|&b| b > 0.0 && b < BIAS), "{limit:?}");
    let tau_dwell = dwell(&design);
    let p = params(thresholds, tau_dwell);
    let mut worst_delay = 0.0f64;
    let mut delays = Vec::new();
    for k in 0..3 {
        for seed in 0..10 {
            for sign in [1.0, -1.0] {
                let o = run(&design, p.clone(), seed, Some((k, sign * BIAS)));
                assert!(o.x_max < 10.0);
                assert_eq!(
                    o.early_alarms, 0,
                    "sensor {k} seed {seed}: alarm before the fault"
                );
                assert_eq!(
                    o.switches.len(),
                    1,
                    "sensor {k} seed {seed} bias {}: switches {:?}",
                    sign * BIAS,
                    o.switches
                );
                let (t, h) = o.switches[0];
                assert_eq!(design.hypotheses[h].sensors, vec![k], "seed {seed}");
                let delay = t - ONSET;
                assert!(
                    (0.0..=0.5).contains(&delay),
                    "sensor {k} seed {seed}: delay {delay}"
                );
                worst_delay = worst_delay.max(delay);
                delays.push(delay);
            }
        }
    }
    delays.sort_by(f64::total_cmp);
    eprintln!(
        "isolation delay over {} faulty runs: median {:.3} s, max {:.3} s",
        delays.len(),
        delays[delays.len() / 2],
        worst_delay
    );
    let n_free = 100;
    let mut alarms = 0;
    for seed in 0..n_free {
        let o = run(&design, p.clone(), 5000 + seed, None);
        assert!(
            o.switches.is_empty(),
            "fault-free seed {}: {:?}",
            5000 + seed,
            o.switches
        );
        alarms += (o.early_alarms > 0) as usize;
    }
    eprintln!(
        "fault-free runs: {n_free}, false isolations 0, runs with a detection alarm {alarms}"
    );
}

/// The logic enforces the dwell time: an intermittent fault on sensor 1 that stops after
/// 0.4 s would switch back at once; with a 2 s dwell the return to "no fault" waits until
/// 2 s after the first switch. And the first switch is not delayed by the dwell.
#[test]
fn the_dwell_time_is_enforced() {
    let design = design();
    let thresholds = calibrated(&design);
    // A pulse fault: the bias is applied on [ONSET, ONSET + 0.4).
    let run_pulse = |dwell: f64| {
        let mut bank = runtime(&design, params(thresholds.clone(), dwell));
        let mut x = [0.2, -0.1];
        let mut sw = Vec::new();
        let mut last = bank.decision();
        let acl = a() - b() * DMatrix::from_row_slice(1, 2, &F);
        for s in 0..(T_END / DT) as usize {
            let t = s as f64 * DT;
            let mut y = [x[0], x[0], x[1]];
            for (i, yi) in y.iter_mut().enumerate() {
                *yi += NOISE * normal(7, (s * 3 + i) as u64);
            }
            if (ONSET..ONSET + 0.4).contains(&t) {
                y[0] += BIAS;
            }
            // The loop here is u = −F x on the true state (the bank only watches), advanced
            // exactly for the linear plant; the bank is told the same u.
            let u = -(F[0] * x[0] + F[1] * x[1]);
            bank.step(&Linear, &y, &[u], DT).unwrap();
            if bank.decision() != last {
                last = bank.decision();
                sw.push((t, last));
            }
            let e = (&acl * DT).exp();
            let xn = &e * nalgebra::DVector::from_row_slice(&x);
            x = [xn[0], xn[1]];
        }
        sw
    };
    let free = run_pulse(0.0);
    let held = run_pulse(2.0);
    eprintln!("pulse without dwell {free:?}, with 2 s dwell {held:?}");
    assert_eq!(free.len(), 2, "{free:?}");
    assert_eq!(held.len(), 2, "{held:?}");
    assert_eq!(design.hypotheses[held[0].1].sensors, vec![0]);
    assert_eq!(held[1].1, 0);
    assert!(
        (held[0].0 - free[0].0).abs() < 1e-9,
        "the first switch is free"
    );
    assert!(free[1].0 - free[0].0 < 2.0);
    assert!(held[1].0 - held[0].0 > 2.0 - 1e-9 && held[1].0 - held[0].0 < 2.0 + 2.0 * DT);
}

/// (e) `step` does not allocate: counted by a per-thread counting global allocator over 2000
/// steps after construction, with faults and switches happening.
#[test]
fn step_does_not_allocate() {
    let design = design();
    // with the adaptive thresholds' excitation (the median sorts in place), the variance test
    // and a confirmation
    let mut p = params(vec![0.02, 0.02, 0.02, 0.02], 0.1);
    p.slopes = vec![0.1; 4];
    p.excitation = Some(Excitation {
        sensors: vec![0, 1, 2],
        input_weights: vec![1.0],
        tau: 0.2,
    });
    p.confirm = 0.2;
    p.variance_thresholds = vec![0.05; 4];
    let mut bank = runtime(&design, p);
    bank.set_state(1, &[0.1, 0.0, 0.0]).unwrap();
    let y0 = [0.1, 0.1, -0.05];
    bank.step(&Linear, &y0, &[0.0], DT).unwrap();
    let before = ALLOCS.with(|c| c.get());
    for s in 0..2000 {
        let bias = if (1000..1500).contains(&s) { 0.3 } else { 0.0 };
        let y = [0.1 + bias, 0.1, -0.05];
        bank.step(&Linear, &y, &[0.01], DT).unwrap();
    }
    let after = ALLOCS.with(|c| c.get());
    assert_eq!(after - before, 0, "step allocated {} times", after - before);
    assert!(bank.estimate().iter().all(|v| v.is_finite()));
}

/// Bad designs and parameters are refused with errors naming the cause.
#[test]
fn bad_runtime_inputs_are_refused() {
    let design = design();
    let h = &design.hypotheses[1];
    let member = common::bank_member(h);
    let err = |p: LogicParams, c: &DMatrix<f64>| {
        ObserverBank::new(&[member], c, &rules(), 1, p)
            .unwrap_err()
            .to_string()
    };
    assert!(err(params(vec![], 0.0), &c()).contains("thresholds"));
    assert!(err(params(vec![-1.0], 0.0), &c()).contains("threshold of hypothesis 1"));
    let mut p = params(vec![1.0], 0.0);
    p.release = 1.5;
    assert!(err(p, &c()).contains("release"));
    assert!(err(params(vec![1.0], 0.0), &DMatrix::zeros(2, 2)).contains("H is"));
    assert!(calibrate_thresholds(&[], 1.5).is_err());
    assert!(calibrate_thresholds(&[vec![1.0]], 1.0).is_err());
    assert_eq!(
        calibrate_thresholds(&[vec![1.0, 2.0], vec![3.0, 1.0]], 2.0).unwrap(),
        vec![6.0, 4.0]
    );
}

/// Noise-free steady-state residual under a single bias: plant at rest, a constant bias b on
/// sensor j; after the observers' transient the filtered residual of hypothesis k equals
/// synth's DC gain `fault_dc_gain[j] · |b|` (two independent computations: a linear solve in
/// synth, the runtime's RK4 here).
#[test]
fn runtime_steady_state_residuals_match_the_designed_dc_gains() {
    let design = design();
    for j in 0..3 {
        let mut bank = runtime(&design, params(vec![1e9; 4], 0.0));
        let mut y = [0.0; 3];
        y[j] = BIAS;
        // The slowest error mode decays at ≈ 0.49 1/s (hypothesis 4): 40 s is e^{-20}.
        for _ in 0..40_000 {
            bank.step(&Linear, &y, &[0.0], DT).unwrap();
        }
        for (k, h) in design.hypotheses.iter().enumerate() {
            let want = h.fault_dc_gain[j] * BIAS;
            let got = bank.residual(k);
            assert!(
                (got - want).abs() <= 1e-6 + 1e-5 * want,
                "bias on sensor {j}, residual {k}: runtime {got}, designed {want}"
            );
        }
    }
}

/// The certified residual bound holds: noise-free, fault-free, zero initial state and error,
/// a disturbance d(t) of known L2 norm; the filtered residual's peak stays below
/// `‖U_k C‖ γ_k ‖d‖_2 / √(2 τ_f)` (the linear plant has no premise mismatch, λ plays no role).
#[test]
fn filtered_residuals_stay_below_their_certified_bound() {
    let design = design();
    let tau_f = 0.05;
    for (amp, om) in [(1.0, 0.7), (0.5, 3.0), (2.0, 12.0)] {
        let mut bank = runtime(&design, params(vec![1e9; 4], 0.0));
        let (a, b) = (a(), b());
        let mut x = nalgebra::DVector::zeros(2);
        let mut peaks = [0.0f64; 4];
        let mut d_l2 = 0.0;
        let steps = 10_000;
        // d is piecewise constant on the samples (so its L2 norm is exact) and the plant is
        // advanced exactly: x⁺ = e^{A dt} x + A⁻¹(e^{A dt} − I) B d.
        let ad = (&a * DT).exp();
        let bdd = a.clone().try_inverse().unwrap() * (&ad - DMatrix::identity(2, 2)) * &b;
        for s in 0..steps {
            let d = amp * (om * s as f64 * DT).sin() * (-(s as f64 * DT) / 3.0).exp();
            d_l2 += d * d * DT;
            let y = [x[0], x[0], x[1]];
            bank.step(&Linear, &y, &[0.0], DT).unwrap();
            for (k, pk) in peaks.iter_mut().enumerate() {
                *pk = pk.max(bank.residual(k));
            }
            x = &ad * x + &bdd * d;
        }
        let d_l2 = d_l2.sqrt();
        for (k, h) in design.hypotheses.iter().enumerate() {
            let bound = synth::bank::certified_residual_peak(h, &c(), d_l2, 0.0, tau_f);
            eprintln!(
                "d = {amp} sin({om} t): residual {k} peak {:.4e} ≤ bound {bound:.4e}",
                peaks[k]
            );
            assert!(
                peaks[k] <= bound,
                "residual {k}: peak {} > bound {bound}",
                peaks[k]
            );
        }
    }
}

/// The excitation of the adaptive-threshold tests: the magnitude of the total input |u|,
/// filtered (τ_e = 0.2 s). In [`run_excited`] the plant's input gain is off by `GAIN_ERROR`,
/// so the residuals' fault-free part grows with |u|: model mismatch proportional to the input.
fn excitation() -> Excitation {
    Excitation {
        sensors: Vec::new(),
        input_weights: vec![1.0],
        tau: 0.2,
    }
}
const GAIN_ERROR: f64 = 1.6;
const AMP_MAX: f64 = 2.0;

/// What [`run_excited`] measured.
struct Excited {
    /// Largest ρ_k after the warm-up.
    peaks: Vec<f64>,
    /// Largest spread σ_k after the warm-up.
    spreads: Vec<f64>,
    /// Every (e, ρ_k) after the warm-up, per residual.
    points: Vec<Vec<(f64, f64)>>,
    /// (time, new decision) of every switch.
    switches: Vec<(f64, usize)>,
    /// Samples after the warm-up with some alarm raised.
    alarms: usize,
}

/// One run of the mismatched plant ẋ = A x + GAIN_ERROR · B u (the bank's model has B), the
/// bank watching (u = v(t) − F x on the true state, so the input does not depend on the
/// bank), input v(t) = amp (sin 1.3t + 0.6 sin(3.1t + φ)), sensor noise σ = NOISE;
/// `fault = Some((sensor, bias))` ramped in over [2, 3] s (quasi-static: no onset transient
/// above the steady state), then held; `fault_noise = Some((sensor, σ))` adds white noise of σ
/// on that sensor from 2 s on (a zero-mean fault).
fn run_excited(
    design: &BankDesign,
    p: LogicParams,
    seed: u64,
    amp: f64,
    fault: Option<(usize, f64)>,
) -> Excited {
    run_excited_noise(design, p, seed, amp, fault, None)
}

fn run_excited_noise(
    design: &BankDesign,
    p: LogicParams,
    seed: u64,
    amp: f64,
    fault: Option<(usize, f64)>,
    fault_noise: Option<(usize, f64)>,
) -> Excited {
    let mut bank = runtime(design, p);
    let acl = a() - b() * DMatrix::from_row_slice(1, 2, &F);
    let bt = b() * GAIN_ERROR;
    let ph = std::f64::consts::TAU * uniform(seed, 5);
    let v = |t: f64| amp * ((1.3 * t).sin() + 0.6 * (3.1 * t + ph).sin());
    let mut x = [uniform(seed, 1) - 0.5, uniform(seed, 2) - 0.5];
    let kk = bank.len();
    let mut out = Excited {
        peaks: vec![0.0; kk],
        spreads: vec![0.0; kk],
        points: vec![Vec::new(); kk],
        switches: Vec::new(),
        alarms: 0,
    };
    let mut last = bank.decision();
    let f = |x: &[f64; 2], vv: f64| {
        [
            acl[(0, 0)] * x[0] + acl[(0, 1)] * x[1] + bt[(0, 0)] * vv,
            acl[(1, 0)] * x[0] + acl[(1, 1)] * x[1] + bt[(1, 0)] * vv,
        ]
    };
    for s in 0..(6.0 / DT) as usize {
        let t = s as f64 * DT;
        let mut y = [x[0], x[0], x[1]];
        for (i, yi) in y.iter_mut().enumerate() {
            *yi += NOISE * normal(seed, (s * 3 + i) as u64);
        }
        if let Some((k, bias)) = fault {
            y[k] += bias * (t - 2.0).clamp(0.0, 1.0);
        }
        if let Some((k, sd)) = fault_noise {
            if t >= 2.0 {
                y[k] += sd * normal(seed ^ 0x5EED, s as u64);
            }
        }
        let u = v(t) - (F[0] * x[0] + F[1] * x[1]);
        bank.step(&Linear, &y, &[u], DT).unwrap();
        if bank.decision() != last {
            last = bank.decision();
            out.switches.push((t, last));
        }
        if t >= 1.0 {
            for k in 0..kk {
                out.peaks[k] = out.peaks[k].max(bank.residual(k));
                out.spreads[k] = out.spreads[k].max(bank.spread(k));
                out.points[k].push((bank.excitation(), bank.residual(k)));
            }
            out.alarms += (0..kk).any(|k| bank.alarm(k)) as usize;
        }
        // plant RK4 over [t, t + dt] with the input held (the mismatch is in B only)
        let vv = v(t);
        let k1 = f(&x, vv);
        let k2 = f(&[x[0] + 0.5 * DT * k1[0], x[1] + 0.5 * DT * k1[1]], vv);
        let k3 = f(&[x[0] + 0.5 * DT * k2[0], x[1] + 0.5 * DT * k2[1]], vv);
        let k4 = f(&[x[0] + DT * k3[0], x[1] + DT * k3[1]], vv);
        for i in 0..2 {
            x[i] += DT / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    out
}

/// The calibration (scenario LP, `calibrate_adaptive_threshold`): samples on a line
/// ρ = 0.1 + 2 e are recovered exactly (times the factor); random samples under it give a line
/// that covers every sample and is no higher at the reference than the fixed threshold; a flat
/// cloud gives the fixed threshold (b = 0); and the upper hull keeps exactly the points a
/// covering line can touch.
#[test]
fn adaptive_calibration_is_the_lowest_covering_line() {
    let line: Vec<(f64, f64)> = (0..50)
        .map(|i| {
            let e = 0.02 * i as f64;
            (e, 0.1 + 2.0 * e)
        })
        .collect();
    let t = calibrate_adaptive_threshold(&line, 0.3, 1.5).unwrap();
    assert!(
        (t.floor - 0.15).abs() < 1e-12 && (t.slope - 3.0).abs() < 1e-12,
        "{t:?}"
    );
    let cloud: Vec<(f64, f64)> = (0..2000u64)
        .map(|i| {
            let e = uniform(11, i);
            (e, (0.05 + e) * uniform(12, i))
        })
        .collect();
    let max = cloud.iter().map(|p| p.1).fold(0.0, f64::max);
    let mean = cloud.iter().map(|p| p.0).sum::<f64>() / cloud.len() as f64;
    let t = calibrate_adaptive_threshold(&cloud, mean, 1.0 + 1e-12).unwrap();
    assert!(cloud
        .iter()
        .all(|(e, r)| *r <= t.floor + t.slope * e + 1e-12));
    assert!(t.floor + t.slope * mean <= max + 1e-12);
    // the lowest line at the reference: no other covering line through hull edges is lower
    let hull = upper_hull(&cloud);
    assert!(hull.windows(2).all(|w| w[0].0 < w[1].0));
    for w in hull.windows(2) {
        let b = (w[1].1 - w[0].1) / (w[1].0 - w[0].0);
        if b >= 0.0 {
            let a = hull.iter().map(|(e, r)| r - b * e).fold(0.0, f64::max);
            assert!(t.floor + t.slope * mean <= a + b * mean + 1e-9);
        }
    }
    let flat: Vec<(f64, f64)> = (0..100u64).map(|i| (uniform(13, i), 0.2)).collect();
    let t = calibrate_adaptive_threshold(&flat, 0.5, 2.0).unwrap();
    assert_eq!((t.floor, t.slope), (0.4, 0.0));
    assert!(calibrate_adaptive_threshold(&[], 0.1, 1.5).is_err());
    assert!(calibrate_adaptive_threshold(&line, 0.1, 1.0).is_err());
    assert!(calibrate_adaptive_threshold(&[(-1.0, 0.1)], 0.1, 1.5).is_err());
}

/// Adaptive thresholds (METHOD.md §10a) on a plant whose input gain is 1.6 × the model's: the
/// fault-free residuals grow with the input, so fixed thresholds must sit at the peak of the
/// strongest manoeuvre. Calibrated on the same 20 fault-free runs (input amplitude uniform in
/// [0, 2]) both ways: (a) the adaptive floors lower the steady-state isolable bias at rest;
/// (b) a bias between the two limits, with no manoeuvre, is isolated correctly with adaptive
/// thresholds and not with the fixed ones; (c) fault-free runs at the strongest manoeuvre raise
/// no alarm with the adaptive thresholds, while their floors alone (b = 0) would.
#[test]
fn adaptive_thresholds_isolate_a_bias_below_the_fixed_limit_without_false_alarms() {
    let design = design();
    let mut cal = params(vec![1e9; 4], 0.0);
    cal.excitation = Some(excitation());
    let runs: Vec<Excited> = (2000..2020)
        .map(|seed| run_excited(&design, cal.clone(), seed, AMP_MAX * uniform(seed, 9), None))
        .collect();
    let peaks: Vec<Vec<f64>> = runs.iter().map(|r| r.peaks.clone()).collect();
    let fixed = calibrate_thresholds(&peaks, 1.5).unwrap();
    let all: Vec<&(f64, f64)> = runs.iter().flat_map(|r| &r.points[0]).collect();
    let reference = all.iter().map(|p| p.0).sum::<f64>() / all.len() as f64;
    let (mut floors, mut slopes) = (Vec::new(), Vec::new());
    for k in 0..4 {
        let pts: Vec<(f64, f64)> = runs.iter().flat_map(|r| r.points[k].clone()).collect();
        let t = calibrate_adaptive_threshold(&pts, reference, 1.5).unwrap();
        floors.push(t.floor);
        slopes.push(t.slope);
    }
    eprintln!("fixed {fixed:?}; adaptive floors {floors:?}, slopes {slopes:?}, ē = {reference:.3}");
    let sensors: Vec<&[usize]> = design.hypotheses.iter().map(|h| &h.sensors[..]).collect();
    let gains: Vec<&[f64]> = design
        .hypotheses
        .iter()
        .map(|h| &h.fault_dc_gain[..])
        .collect();
    let lim_fixed = steady_state_isolable_bias(&sensors, &gains, &fixed);
    let lim_rest = steady_state_isolable_bias(&sensors, &gains, &floors);
    eprintln!("isolable bias: fixed {lim_fixed:?}, adaptive at rest {lim_rest:?}");
    // (a)
    for j in 0..3 {
        assert!(lim_rest[j] < 0.5 * lim_fixed[j], "sensor {j}");
    }
    let mut adaptive = params(floors.clone(), 0.0);
    adaptive.slopes = slopes.clone();
    adaptive.excitation = Some(excitation());
    // (b) between the two limits, no manoeuvre (amp 0): the input is the feedback alone
    for j in 0..3 {
        let bias = 1.5 * lim_rest[j];
        assert!(bias < 0.5 * lim_fixed[j]);
        for seed in 0..3 {
            let a = run_excited(&design, adaptive.clone(), 3000 + seed, 0.0, Some((j, bias)));
            assert_eq!(a.switches.len(), 1, "sensor {j}: {:?}", a.switches);
            assert_eq!(design.hypotheses[a.switches[0].1].sensors, vec![j]);
            let f = run_excited(
                &design,
                params(fixed.clone(), 0.0),
                3000 + seed,
                0.0,
                Some((j, bias)),
            );
            assert!(f.switches.is_empty(), "fixed, sensor {j}: {:?}", f.switches);
        }
    }
    // (c) the strongest manoeuvre, fresh seeds
    let mut floors_only = adaptive.clone();
    floors_only.slopes = Vec::new();
    for seed in 4000..4010 {
        let a = run_excited(&design, adaptive.clone(), seed, AMP_MAX, None);
        assert_eq!(a.alarms, 0, "seed {seed}");
        assert!(a.switches.is_empty());
        let f = run_excited(&design, floors_only.clone(), seed, AMP_MAX, None);
        assert!(
            f.alarms > 0,
            "seed {seed}: the floors alone raise no alarm, the test shows nothing"
        );
    }
}

/// The confirmation (METHOD.md §10a): after a 0.4 s bias pulse on sensor 1, the decision returns
/// to "no fault" only once every alarm has been clear for `confirm` (here 1 s, no dwell), not
/// after the debounce as without it; the isolation itself is not delayed.
#[test]
fn the_return_to_no_fault_waits_for_the_confirmation() {
    let design = design();
    let thresholds = calibrated(&design);
    let run_pulse = |confirm: f64| {
        let mut p = params(thresholds.clone(), 0.0);
        p.confirm = confirm;
        let mut bank = runtime(&design, p);
        let mut x = [0.2, -0.1];
        let mut sw = Vec::new();
        let mut last = bank.decision();
        let mut last_alarm = f64::NEG_INFINITY;
        let acl = a() - b() * DMatrix::from_row_slice(1, 2, &F);
        let e = (&acl * DT).exp();
        for s in 0..(T_END / DT) as usize {
            let t = s as f64 * DT;
            let mut y = [x[0], x[0], x[1]];
            for (i, yi) in y.iter_mut().enumerate() {
                *yi += NOISE * normal(7, (s * 3 + i) as u64);
            }
            if (ONSET..ONSET + 0.4).contains(&t) {
                y[0] += BIAS;
            }
            let u = -(F[0] * x[0] + F[1] * x[1]);
            bank.step(&Linear, &y, &[u], DT).unwrap();
            if (0..bank.len()).any(|k| bank.alarm(k)) {
                last_alarm = t;
            }
            if bank.decision() != last {
                last = bank.decision();
                sw.push((t, last, last_alarm));
            }
            let xn = &e * nalgebra::DVector::from_row_slice(&x);
            x = [xn[0], xn[1]];
        }
        sw
    };
    let quick = run_pulse(0.0);
    let confirmed = run_pulse(1.0);
    eprintln!("pulse: without confirmation {quick:?}, with 1 s {confirmed:?}");
    assert_eq!(quick.len(), 2, "{quick:?}");
    assert_eq!(confirmed.len(), 2, "{confirmed:?}");
    assert_eq!(design.hypotheses[confirmed[0].1].sensors, vec![0]);
    assert!(
        (confirmed[0].0 - quick[0].0).abs() < 1e-9,
        "isolation not delayed"
    );
    let (t_back, h, t_alarm) = confirmed[1];
    assert_eq!(h, 0);
    // every alarm clear from t_alarm + dt on; back after 1 s of that, to the sample
    assert!(
        t_back - t_alarm >= 1.0 && t_back - t_alarm <= 1.0 + 2.0 * DT,
        "{t_back} {t_alarm}"
    );
    assert!(quick[1].0 < t_back - 0.5);
}

/// The variance test (METHOD.md §10a): the residual filter averages a zero-mean noise fault out,
/// so with the mean test alone a white-noise fault of σ = 5 × the sensors' own noise on any
/// sensor is not isolated; with the spreads' thresholds (1.5 × the largest fault-free spread
/// over 20 runs with the sensors' noise, the input at random amplitude) it is, as the right
/// hypothesis and with no other switch, and fault-free runs with fresh seeds switch never.
#[test]
fn the_variance_test_isolates_a_zero_mean_noise_fault() {
    let design = design();
    let mut cal = params(vec![1e9; 4], 0.0);
    cal.excitation = Some(excitation());
    let runs: Vec<Excited> = (2000..2020)
        .map(|seed| run_excited(&design, cal.clone(), seed, AMP_MAX * uniform(seed, 9), None))
        .collect();
    let peaks: Vec<Vec<f64>> = runs.iter().map(|r| r.peaks.clone()).collect();
    let spreads: Vec<Vec<f64>> = runs.iter().map(|r| r.spreads.clone()).collect();
    let mean_only = params(calibrate_thresholds(&peaks, 1.5).unwrap(), 0.0);
    let mut both = mean_only.clone();
    both.variance_thresholds = calibrate_thresholds(&spreads, 1.5).unwrap();
    eprintln!(
        "mean thresholds {:?}, spread thresholds {:?}",
        mean_only.thresholds, both.variance_thresholds
    );
    for j in 0..3 {
        for seed in 0..3 {
            let fault = Some((j, 5.0 * NOISE));
            let m = run_excited_noise(&design, mean_only.clone(), 6000 + seed, 0.5, None, fault);
            assert!(
                m.switches.is_empty(),
                "mean test, sensor {j}: {:?}",
                m.switches
            );
            let v = run_excited_noise(&design, both.clone(), 6000 + seed, 0.5, None, fault);
            assert_eq!(
                v.switches.len(),
                1,
                "sensor {j} seed {seed}: {:?}",
                v.switches
            );
            let (t, h) = v.switches[0];
            assert_eq!(design.hypotheses[h].sensors, vec![j]);
            assert!((2.0..2.5).contains(&t), "sensor {j}: isolated at {t}");
        }
    }
    for seed in 7000..7010 {
        let v = run_excited(
            &design,
            both.clone(),
            seed,
            AMP_MAX * uniform(seed, 9),
            None,
        );
        assert!(
            v.switches.is_empty(),
            "fault-free seed {seed}: {:?}",
            v.switches
        );
    }
}
