//! `tsftc campaign`: Monte Carlo robustness runs of a fixed design on sampled nonlinear plants and
//! scenarios, in parallel (rayon) and shardable across machines; run i's random stream depends only
//! on (seed, i), so results do not depend on the thread count or the shard split.

use crate::case::campaign::{CampaignSection, FaultKind, PassCriteria};
use crate::case::simulation::IntegratorChoice;
use crate::case::Case;
use crate::design::DesignFile;
use crate::simulate::VehiclePlant;
use crate::{Error, Progress};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sim::run::{simulate, trace_columns, Integrator, LoopSetup, Scenario, Stuck, Trace};
use sim::runtime::{Law, ObserverController};
use sim::signal::{End, Piece, Signal};
use vehicle::{SingleTrack, TyreParams, VehicleParams};

/// The four closed loops of a run: FTC with and without faults, no FTC with faults, and u = 0
/// with faults (the faults cannot reach u = 0, so they change nothing there).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunLaw {
    /// FTC with faults.
    Ftc,
    /// FTC without faults: the reference of `dev_r`.
    FtcFaultFree,
    /// No FTC (u = Σ K_k y), with faults.
    NoFtc,
    /// u = 0.
    OpenLoop,
}

impl RunLaw {
    /// Every law, in record order.
    pub const ALL: [RunLaw; 4] = [
        RunLaw::Ftc,
        RunLaw::FtcFaultFree,
        RunLaw::NoFtc,
        RunLaw::OpenLoop,
    ];

    /// The key in runs.csv, summary.json (`pass_rate.<key>`) and the records.
    pub fn key(self) -> &'static str {
        match self {
            RunLaw::Ftc => "ftc",
            RunLaw::FtcFaultFree => "ftc_faultfree",
            RunLaw::NoFtc => "noftc",
            RunLaw::OpenLoop => "open_loop",
        }
    }

    /// Words for reports.
    pub fn words(self) -> &'static str {
        match self {
            RunLaw::Ftc => "FTC with faults",
            RunLaw::FtcFaultFree => "FTC without faults",
            RunLaw::NoFtc => "no FTC with faults",
            RunLaw::OpenLoop => "u = 0",
        }
    }

    fn runtime(self) -> (Law, bool) {
        match self {
            RunLaw::Ftc => (Law::Ftc, true),
            RunLaw::FtcFaultFree => (Law::Ftc, false),
            RunLaw::NoFtc => (Law::NoFtc, true),
            RunLaw::OpenLoop => (Law::OpenLoop, true),
        }
    }

    /// Whether criterion `c` judges this law (the table of [`PassCriteria`]): u = 0 only on
    /// β and r; `dev_r` only where faults act on a controller; `u` and the estimate where a
    /// law uses them.
    pub fn judged_by(self, c: Criterion) -> bool {
        match c {
            Criterion::Beta | Criterion::R => true,
            Criterion::EstErrR | Criterion::U => self != RunLaw::OpenLoop,
            Criterion::DevR => matches!(self, RunLaw::Ftc | RunLaw::NoFtc),
        }
    }

    /// Its metrics in a record.
    pub fn of(self, r: &RunRecord) -> &LawMetrics {
        match self {
            RunLaw::Ftc => &r.ftc,
            RunLaw::FtcFaultFree => &r.ftc_faultfree,
            RunLaw::NoFtc => &r.noftc,
            RunLaw::OpenLoop => &r.open_loop,
        }
    }
}

/// A pass criterion of [`PassCriteria`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Criterion {
    /// max |β| ≤ `max_beta`.
    Beta,
    /// max |r| ≤ `max_r`.
    R,
    /// max |r̂ − r| ≤ `max_est_err_r`.
    EstErrR,
    /// max |r − r_faultfree| ≤ `max_dev_r`.
    DevR,
    /// max |u| ≤ `max_u` (when given).
    U,
}

impl Criterion {
    /// Every criterion.
    pub const ALL: [Criterion; 5] = [
        Criterion::Beta,
        Criterion::R,
        Criterion::EstErrR,
        Criterion::DevR,
        Criterion::U,
    ];

    /// The key in `[campaign.pass]`.
    pub fn key(self) -> &'static str {
        match self {
            Criterion::Beta => "max_beta",
            Criterion::R => "max_r",
            Criterion::EstErrR => "max_est_err_r",
            Criterion::DevR => "max_dev_r",
            Criterion::U => "max_u",
        }
    }

    /// The limit, `None` when it is not judged.
    pub fn limit(self, p: &PassCriteria) -> Option<f64> {
        match self {
            Criterion::Beta => Some(p.max_beta),
            Criterion::R => Some(p.max_r),
            Criterion::EstErrR => Some(p.max_est_err_r),
            Criterion::DevR => Some(p.max_dev_r),
            Criterion::U => p.max_u,
        }
    }

    /// The metric it bounds.
    pub fn value(self, m: &LawMetrics) -> f64 {
        match self {
            Criterion::Beta => m.max_beta,
            Criterion::R => m.max_r,
            Criterion::EstErrR => m.est_err_r,
            Criterion::DevR => m.dev_r,
            Criterion::U => m.max_u,
        }
    }

    /// Unit and physical meaning (the doc table of [`PassCriteria`]).
    pub fn meaning(self) -> (&'static str, &'static str) {
        match self {
            Criterion::Beta => (
                "rad",
                "sideslip a driver can still catch (beyond ~0.5 rad the car spins)",
            ),
            Criterion::R => ("rad/s", "yaw rate the car may reach"),
            Criterion::EstErrR => (
                "rad/s",
                "the yaw-rate estimate the law uses stays close to the truth",
            ),
            Criterion::DevR => (
                "rad/s",
                "fault tolerance: with faults the car yaws as FTC makes it yaw without them",
            ),
            Criterion::U => ("rad", "the actuator's authority u_max"),
        }
    }
}

/// Metrics of one law in one run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LawMetrics {
    /// max |β| (rad).
    #[serde(with = "crate::json_float")]
    pub max_beta: f64,
    /// max |r| (rad/s).
    #[serde(with = "crate::json_float")]
    pub max_r: f64,
    /// max |r̂ − r| (rad/s).
    #[serde(with = "crate::json_float")]
    pub est_err_r: f64,
    /// max |r − r_ref| (rad/s), reference: FTC without faults on the same plant.
    #[serde(with = "crate::json_float")]
    pub dev_r: f64,
    /// RMS of u (rad).
    #[serde(with = "crate::json_float")]
    pub u_rms: f64,
    /// max |u| (rad).
    #[serde(with = "crate::json_float")]
    pub max_u: f64,
    /// Every pass criterion that judges this law holds (see [`RunLaw::judged_by`]).
    pub pass: bool,
}

/// One run: what was sampled and what happened to each of the four closed loops.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Run index.
    pub index: usize,
    /// Seed of its random stream.
    pub stream_seed: u64,
    /// Sampled parameters, in the order of [`PARAM_NAMES`].
    pub params: Vec<f64>,
    /// Fault kind.
    pub fault: FaultKind,
    /// FTC law with faults.
    pub ftc: LawMetrics,
    /// FTC law without faults (the reference of `dev_r`).
    pub ftc_faultfree: LawMetrics,
    /// Without FTC, with faults.
    pub noftc: LawMetrics,
    /// u = 0 (with faults, which cannot act on it).
    pub open_loop: LawMetrics,
    /// Worst ratio of an FTC metric to its pass limit (> 1: failed; ∞ when the FTC run's
    /// simulation failed, written `"inf"`); ranks the worst runs.
    #[serde(with = "crate::json_float")]
    pub ftc_severity: f64,
    /// Whether the run lies inside the design's certified budget (METHOD.md §8b): its plant in
    /// the design's range, the scenario's initial state, and the peaks of the driver's steer and
    /// the disturbance within the certified amplitudes. `None` when the design has no budget.
    #[serde(default)]
    pub inside_budget: Option<bool>,
    /// Right-hand-side evaluations of its four closed loops together (a failed simulation's
    /// are not counted, so 0 means a file of an older version or four failed loops): the run's
    /// cost in the integrator's own unit. `tsftc bench` divides the campaign's mean by the
    /// floor's cost per evaluation.
    #[serde(default)]
    pub rhs_evaluations: usize,
}

/// Names of the sampled parameters (runs.csv columns).
pub const PARAM_NAMES: [&str; 14] = [
    "mu_peak",
    "speed",
    "mass",
    "yaw_inertia",
    "shape_c",
    "curvature_e",
    "disturbance_scale",
    "disturbance_shift",
    "steer_scale",
    "steer_shift",
    "fault_channel",
    "fault_magnitude",
    "fault_onset",
    "fault_duration",
];

/// The stream seed of run i (SplitMix64 of seed and i).
pub fn stream_seed(seed: u64, i: usize) -> u64 {
    sim::random::mix64(seed ^ (i as u64).wrapping_mul(sim::random::GOLDEN))
}

/// `t` replaced by `(t − shift)` in a formula, so the formula is delayed by `shift` seconds;
/// only the variable `t` is replaced, never a `t` inside a name such as `sqrt`.
fn delayed_formula(expr: &str, shift: f64) -> String {
    let arg = if shift >= 0.0 {
        format!("(t-{shift})")
    } else {
        format!("(t+{})", -shift)
    };
    let chars: Vec<char> = expr.chars().collect();
    let name_char = |c: Option<&char>| c.is_some_and(|c| c.is_alphanumeric() || *c == '_');
    let mut out = String::with_capacity(expr.len() + 16);
    for (i, c) in chars.iter().enumerate() {
        let before = if i == 0 { None } else { chars.get(i - 1) };
        if *c == 't' && !name_char(before) && !name_char(chars.get(i + 1)) {
            out += &arg;
        } else {
            out.push(*c);
        }
    }
    out
}

/// `scale · s(t − shift)`: the signal scaled and delayed by `shift` seconds, exactly, for every
/// kind (a formula by substitution of t; white noise is stationary, so it is only scaled).
fn transformed(s: &Signal, shift: f64, scale: f64) -> Signal {
    match s {
        Signal::Constant { value } => Signal::Constant {
            value: value * scale,
        },
        Signal::Step { at, before, after } => Signal::Step {
            at: at + shift,
            before: before * scale,
            after: after * scale,
        },
        Signal::Ramp { from, slope } => Signal::Ramp {
            from: from + shift,
            slope: slope * scale,
        },
        Signal::Sine {
            amplitude,
            frequency_hz,
            on,
            off,
            ramp,
        } => Signal::Sine {
            amplitude: amplitude * scale,
            frequency_hz: *frequency_hz,
            on: on + shift,
            off: off + shift,
            ramp: *ramp,
        },
        Signal::Trapezoid {
            level,
            start,
            end,
            ramp,
        } => Signal::Trapezoid {
            level: level * scale,
            start: start + shift,
            end: end + shift,
            ramp: *ramp,
        },
        Signal::Piecewise { pieces } => Signal::Piecewise {
            pieces: pieces
                .iter()
                .map(|p| Piece {
                    from: p.from + shift,
                    to: p.to + shift,
                    from_end: p.from_end,
                    to_end: p.to_end,
                    signal: Box::new(transformed(&p.signal, shift, scale)),
                })
                .collect(),
        },
        Signal::Formula { expr } => {
            let delayed = if shift == 0.0 {
                expr.clone()
            } else {
                delayed_formula(expr, shift)
            };
            Signal::Formula {
                expr: if scale == 1.0 {
                    delayed
                } else {
                    format!("{scale}*({delayed})")
                },
            }
        }
        Signal::Noise { std, seed, hold } => Signal::Noise {
            std: std * scale.abs(),
            seed: *seed,
            hold: *hold,
        },
        Signal::Sum { terms } => Signal::Sum {
            terms: terms.iter().map(|t| transformed(t, shift, scale)).collect(),
        },
    }
}

fn window(from: f64, to: f64, signal: Signal) -> Signal {
    Signal::Piecewise {
        pieces: vec![Piece {
            from,
            to,
            from_end: End::Closed,
            to_end: End::Open,
            signal: Box::new(signal),
        }],
    }
}

/// The sampled plant and scenario of a run.
pub(crate) struct Sampled {
    pub(crate) params: Vec<f64>,
    pub(crate) fault: FaultKind,
    pub(crate) vehicle: VehicleParams,
    pub(crate) tyre: TyreParams,
    pub(crate) scenario: Scenario,
}

/// Samples run `seed`'s plant and scenario with `s` fault channels (also used by
/// `crate::esc`, whose faults go to any of its sensors).
pub(crate) fn sample_run(case: &Case, c: &CampaignSection, seed: u64, s: usize) -> Sampled {
    let mut rng = StdRng::seed_from_u64(seed);
    // A fixed distribution draws nothing, so adding the steering's (fixed by default) keeps
    // every earlier campaign's random stream.
    let params: Vec<f64> = c
        .distributions(&case.vehicle, &case.tyre)
        .iter()
        .map(|(_, d)| d.sample(&mut rng))
        .collect();
    let fault = c.fault_kinds[rng.random_range(0..c.fault_kinds.len())];
    let vehicle = VehicleParams {
        speed: params[1],
        mass: params[2],
        yaw_inertia: params[3],
        ..case.vehicle.clone()
    };
    let tyre = TyreParams {
        mu_peak: params[0],
        shape_c: params[4],
        curvature_e: params[5],
    };
    let mut scenario = case.scenario();
    scenario.disturbance = scenario
        .disturbance
        .iter()
        .map(|d| transformed(d, params[7], params[6]))
        .collect();
    if params[8] != 1.0 || params[9] != 0.0 {
        scenario.known_input = scenario
            .known_input
            .iter()
            .map(|d| transformed(d, params[9], params[8]))
            .collect();
    }
    let channel = (params[10].round().max(1.0) as usize).min(s) - 1;
    let (mag, on, dur) = (params[11], params[12], params[13]);
    let zero = Signal::Constant { value: 0.0 };
    if fault != FaultKind::Paper {
        scenario.faults = vec![zero.clone(); s];
    }
    let f = match fault {
        FaultKind::Paper | FaultKind::None | FaultKind::Stuck => None,
        FaultKind::Bias => Some(window(on, on + dur, Signal::Constant { value: mag })),
        FaultKind::Drift => Some(window(
            on,
            on + dur,
            Signal::Ramp {
                from: on,
                slope: mag / dur,
            },
        )),
        FaultKind::Noise => Some(window(
            on,
            on + dur,
            Signal::Noise {
                std: mag / 3.0,
                seed,
                hold: scenario.step,
            },
        )),
        FaultKind::Intermittent => Some(Signal::Sum {
            terms: (0..3)
                .map(|k| {
                    window(
                        on + k as f64 * dur / 3.0,
                        on + (k as f64 + 0.4) * dur / 3.0,
                        Signal::Constant { value: mag },
                    )
                })
                .collect(),
        }),
    };
    if let Some(f) = f {
        scenario.faults[channel] = f;
    }
    if fault == FaultKind::Stuck {
        scenario.stuck = vec![Stuck {
            sensor: channel + 1,
            from: on,
            to: on + dur,
        }];
    }
    Sampled {
        params,
        fault,
        vehicle,
        tyre,
        scenario,
    }
}

fn law_metrics(t: &Trace, reference: &Trace, pass: &PassCriteria, law: RunLaw) -> LawMetrics {
    let max_abs = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let (beta, r, rh, rr, u) = (
        t.column("beta (rad)"),
        t.column("r (rad/s)"),
        t.column("r (rad/s) est"),
        reference.column("r (rad/s)"),
        t.column("u1 (rad)"),
    );
    let est = r
        .iter()
        .zip(&rh)
        .map(|(a, b)| (b - a).abs())
        .fold(0.0, f64::max);
    let dev = r
        .iter()
        .zip(&rr)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let u_rms = (u.iter().map(|v| v * v).sum::<f64>() / u.len().max(1) as f64).sqrt();
    let mut m = LawMetrics {
        max_beta: max_abs(&beta),
        max_r: max_abs(&r),
        est_err_r: est,
        dev_r: dev,
        u_rms,
        max_u: max_abs(&u),
        pass: false,
    };
    m.pass = passes(&m, pass, law);
    m
}

/// Every criterion that judges `law` holds (a non-finite metric fails).
fn passes(m: &LawMetrics, pass: &PassCriteria, law: RunLaw) -> bool {
    Criterion::ALL.iter().all(|&c| match c.limit(pass) {
        Some(limit) if law.judged_by(c) => {
            let v = c.value(m);
            v.is_finite() && v <= limit
        }
        _ => true,
    })
}

/// A failed simulation (e.g. a diverging plant) counts as a failed run with infinite metrics.
pub fn failed_metrics() -> LawMetrics {
    LawMetrics {
        max_beta: f64::INFINITY,
        max_r: f64::INFINITY,
        est_err_r: f64::INFINITY,
        dev_r: f64::INFINITY,
        u_rms: f64::INFINITY,
        max_u: f64::INFINITY,
        pass: false,
    }
}

/// Runs run i: its sampled plant and scenario (from `stream_seed(seed, i)` only), the four
/// closed loops of [`RunLaw::ALL`], their metrics and traces (named as `simulate` names them:
/// `ftc_faults`, `ftc_faultfree`, `noftc_faults`, `open_loop`).
///
/// # Errors
/// [`Error::Failed`] when the runtime cannot be built from the design.
pub fn run_one(
    case: &Case,
    design: &DesignFile,
    nominal: &SingleTrack,
    ts: &tsmodel::TsModel,
    i: usize,
    seed: u64,
) -> Result<(RunRecord, Vec<(String, Trace)>), Error> {
    let c = &case.campaign;
    let s = ts.s();
    let ss = stream_seed(seed, i);
    let sampled = sample_run(case, c, ss, s);
    let plant_vehicle =
        SingleTrack::new(&sampled.vehicle, &sampled.tyre, case.model.disturbance_unit).map_err(
            |e| Error::Input(format!("campaign run {i}: sampled plant is invalid: {e}")),
        )?;
    let compiled = sampled
        .scenario
        .compile(ts.n(), ts.m(), ts.nd(), s)
        .map_err(|e| Error::Input(format!("campaign run {i}: {e}")))?;
    // "rk4" reproduces `simulate` exactly (dense samples); otherwise adaptive, and the
    // integrator itself integrates held noise hold by hold.
    let integrator = if c.integrator == IntegratorChoice::Rk4 {
        Integrator::Rk4
    } else {
        Integrator::Dp45 {
            rtol: c.rtol,
            atol: c.atol,
            sample: c.sample,
        }
    };
    let columns = trace_columns(&["beta (rad)", "r (rad/s)"], s, ts.m(), ts.nd(), ts.r());
    let plant = VehiclePlant(&plant_vehicle);
    let mut traces = Vec::new();
    for law in RunLaw::ALL {
        let (runtime_law, with_faults) = law.runtime();
        let runtime =
            ObserverController::new(&design.runtime_law(), &ts.rules, &ts.df, runtime_law)
                .map_err(|e| Error::Failed(e.to_string()))?;
        // the observer's premise uses the NOMINAL vehicle: the design does not know the sampled one
        let setup = LoopSetup {
            plant: &plant,
            premise: nominal,
            rules: &ts.rules,
            c: &ts.c,
            rule_c: None,
            df: &ts.df,
            runtime,
            scenario: &compiled,
            with_faults,
        };
        traces.push((law, simulate(setup, integrator, columns.clone()).ok()));
    }
    // traces[1] is FTC without faults, the reference of dev_r
    let metrics = |k: usize| match (&traces[k].1, &traces[1].1) {
        (Some(t), Some(r)) => law_metrics(t, r, &c.pass, traces[k].0),
        (Some(t), None) if traces[k].0 == RunLaw::OpenLoop => {
            // u = 0 needs no reference for its own criteria
            law_metrics(t, t, &c.pass, RunLaw::OpenLoop)
        }
        _ => failed_metrics(),
    };
    let ftc = metrics(0);
    let p = &c.pass;
    let ftc_severity = Criterion::ALL
        .iter()
        .filter_map(|&k| k.limit(p).map(|l| k.value(&ftc) / l))
        .fold(0.0, f64::max);
    let inside = design
        .certified_budget
        .as_ref()
        .map(|b| inside_budget(case, b, &sampled));
    let rhs_evaluations = traces
        .iter()
        .filter_map(|(_, t)| t.as_ref().map(|t| t.stats.rhs_evaluations))
        .sum();
    let record = RunRecord {
        rhs_evaluations,
        inside_budget: inside,
        index: i,
        stream_seed: ss,
        params: sampled.params,
        fault: sampled.fault,
        ftc,
        ftc_faultfree: metrics(1),
        noftc: metrics(2),
        open_loop: metrics(3),
        ftc_severity,
    };
    let name = |law: RunLaw| match law {
        RunLaw::Ftc => "ftc_faults",
        RunLaw::FtcFaultFree => "ftc_faultfree",
        RunLaw::NoFtc => "noftc_faults",
        RunLaw::OpenLoop => "open_loop",
    };
    Ok((
        record,
        traces
            .into_iter()
            .filter_map(|(law, t)| t.map(|t| (name(law).to_string(), t)))
            .collect(),
    ))
}

/// A criterion that cannot fail for a design, with the reason: reported beside the pass rates
/// so that a 100 % there is not read as an achievement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VoidCriterion {
    /// The `[campaign.pass]` key.
    pub criterion: String,
    /// The law it cannot fail for (a [`RunLaw::key`]).
    pub law: String,
    /// Why, with the measured residual.
    pub reason: String,
}

/// Relative residual below which the FTC law counts as exactly decoupled from the faults: the
/// design's matrices are stored to about 1e-16 relative, and what they compute to rounding.
pub const DECOUPLING_TOLERANCE: f64 = 1e-9;

/// Whether the designed FTC law is exactly decoupled from the faults (METHOD.md §3a, §3b): a
/// fault f enters y as D_f f; it reaches the runtime (METHOD.md §4: `ż = Σ μ̂_j T(M_j z + B̄_j
/// u_tot + N_j y)`, `x̂ = z + H y`, `u = Σ μ̂_k K_k (y − D_f f̂)`, premise from the state part
/// of x̂ — or, with a measured premise (§6a), from rows of y with rows · D_f = 0, which no fault
/// reaches either) only through T N_j D_f, [I_n 0] H D_f and K_k (I − D_f [0 I_s] H) D_f. When all three
/// vanish, z, the state estimate, μ̂ and u — hence the plant's trajectory — are the same with
/// and without faults, and |r − r_faultfree| of FTC is identically 0: the criterion cannot fail.
/// A stuck sensor k acts as a fault D_f⁺(y_held − y) only when e_k lies in the range of D_f,
/// so the stuck sensors the campaign can draw (1..=s) are checked too. Returns the largest
/// relative residual; decoupled when it is at most [`DECOUPLING_TOLERANCE`].
pub fn ftc_fault_coupling(design: &DesignFile, df: &nalgebra::DMatrix<f64>) -> f64 {
    use nalgebra::DMatrix;
    let law = design.runtime_law();
    let (p, s) = df.shape();
    let nx = law.h.nrows().saturating_sub(s);
    let rel = |m: &DMatrix<f64>, scale: f64| m.amax() / scale.max(f64::MIN_POSITIVE);
    let mut worst = 0.0f64;
    for nj in law.n {
        let tn = law.t * nj;
        worst = worst.max(rel(&(&tn * df), tn.amax() * df.amax()));
    }
    let hx = law.h.rows(0, nx).into_owned();
    worst = worst.max(rel(&(&hx * df), law.h.amax().max(1.0) * df.amax()));
    let hf = law.h.rows(nx, s).into_owned();
    let pass_through = DMatrix::<f64>::identity(p, p) - df * &hf;
    for k in law.k {
        let kk = k * &pass_through * df;
        worst = worst.max(rel(&kk, k.amax().max(f64::MIN_POSITIVE) * df.amax()));
    }
    // stuck sensors 1..=s (the campaign's channels) must be fault directions
    if let Some(pinv) = tsmodel::linalg::pseudo_inverse(df) {
        let proj = df * pinv;
        for k in 0..s.min(p) {
            let mut e = nalgebra::DVector::<f64>::zeros(p);
            e[k] = 1.0;
            worst = worst.max((&e - &proj * &e).amax());
        }
    } else {
        worst = f64::INFINITY;
    }
    worst
}

/// The criteria that cannot fail for this design and campaign, with their reasons.
pub fn void_criteria(
    design: &DesignFile,
    df: &nalgebra::DMatrix<f64>,
    c: &CampaignSection,
) -> Vec<VoidCriterion> {
    let coupling = ftc_fault_coupling(design, df);
    let mut v = Vec::new();
    if coupling <= DECOUPLING_TOLERANCE {
        v.push(VoidCriterion {
            criterion: Criterion::DevR.key().into(),
            law: RunLaw::Ftc.key().into(),
            reason: format!(
                "the FTC law is exactly decoupled from the faults (METHOD.md §3: T N_j D_f, the state part of H D_f and K_k (I − D_f [0 I] H) D_f vanish to {coupling:.1e} relative), so FTC with faults runs the same trajectory as without them and |r − r_faultfree| is 0 up to integration error: max_dev_r = {} cannot fail",
                c.pass.max_dev_r
            ),
        });
    }
    if c.pass.max_u.is_none() {
        v.push(VoidCriterion {
            criterion: Criterion::U.key().into(),
            law: "all".into(),
            reason: "[campaign.pass] max_u is not given: the actuator limit is not judged".into(),
        });
    }
    v
}

/// The settings a campaign ran with: the `[campaign]` section in force (every distribution
/// resolved) and the criteria that cannot fail for the design.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CampaignSettings {
    /// `[campaign]` in force.
    pub section: CampaignSection,
    /// Criteria that cannot fail, with the reason.
    pub void_criteria: Vec<VoidCriterion>,
    /// The design's certified budget, in physical units (absent without one).
    #[serde(default)]
    pub certified_budget: Option<BudgetSummary>,
}

/// The certified budget of the design a campaign ran (METHOD.md §8b), as its summary states it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BudgetSummary {
    /// Certified |δ_d| amplitude (rad).
    pub steer_rad: f64,
    /// Certified |d| amplitude.
    pub disturbance: f64,
    /// Unit of `disturbance`.
    pub disturbance_unit: String,
    /// Certified scale of the nominal amplitudes.
    pub scale_of_nominal: f64,
    /// Speed range the design covers (m/s).
    pub speed_range: [f64; 2],
    /// Friction range the design covers.
    pub mu_range: [f64; 2],
    /// What the budget covers, in words.
    pub covers: String,
}

impl BudgetSummary {
    /// From a design's budget and the case's range (nominal speed and friction without one).
    pub fn of(case: &Case, b: &crate::design::CertifiedBudget) -> Self {
        let range = case.range_or_nominal();
        let (speed_range, mu_range) = (range.speed, range.mu_peak);
        Self {
            steer_rad: b.steer_rad,
            disturbance: b.disturbance,
            disturbance_unit: b.disturbance_unit.clone(),
            scale_of_nominal: b.scale_of_nominal,
            speed_range,
            mu_range,
            covers: b.covers.clone(),
        }
    }
}

/// Whether a sampled run is inside the design's certified budget (METHOD.md §8b).
fn inside_budget(case: &Case, b: &crate::design::CertifiedBudget, run: &Sampled) -> bool {
    let (v, t) = (&run.vehicle, &run.tyre);
    let range = case.range_or_nominal();
    let (speed, mu) = (range.speed, range.mu_peak);
    let in_range = (speed[0]..=speed[1]).contains(&v.speed) && (mu[0]..=mu[1]).contains(&t.mu_peak);
    // everything the design does not cover must be the case's own
    let nominal = VehicleParams {
        speed: v.speed,
        ..case.vehicle.clone()
    } == *v
        && t.shape_c == case.tyre.shape_c
        && t.curvature_e == case.tyre.curvature_e
        && run.scenario.x0 == case.scenario().x0;
    in_range && nominal && b.contains_scenario(&run.scenario)
}

/// A shard of a campaign (or a whole one): what `--shard` writes and `merge` reads.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardFile {
    /// Case name.
    pub case: String,
    /// How the case was named to the command: an embedded name or the path of its file, as
    /// the replay commands print it (absent in files of older versions: the name).
    #[serde(default)]
    pub case_source: String,
    /// Campaign seed.
    pub seed: u64,
    /// Total runs of the campaign.
    pub runs: usize,
    /// `[K, M]`: runs with i mod M = K.
    pub shard: [usize; 2],
    /// The distributions in force and the void criteria (absent in files of older versions).
    #[serde(default)]
    pub settings: Option<CampaignSettings>,
    /// The records, in index order.
    pub records: Vec<RunRecord>,
    /// How long the runs took, one entry per shard whose records this file holds, as the
    /// process that ran the shard measured it (empty in files of older versions: unknown).
    #[serde(default)]
    pub timing: Vec<ShardTiming>,
}

/// The measured time of one shard's runs (the design excluded), as its process saw it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardTiming {
    /// `[K, M]` of the shard measured.
    pub shard: [usize; 2],
    /// Wall-clock seconds of the shard's runs.
    pub seconds: f64,
    /// Worker threads the runs were spread over.
    pub threads: usize,
    /// Unix time (s) at which the runs started, on the clock of the machine that ran them.
    pub started_unix_s: f64,
}

impl ShardTiming {
    /// A shard's timing that can be summed: finite, non-negative, at least one thread.
    fn check(&self) -> Result<(), String> {
        if !(self.seconds.is_finite() && self.seconds >= 0.0) {
            return Err(format!("seconds = {} is not a duration", self.seconds));
        }
        if !(self.started_unix_s.is_finite() && self.started_unix_s >= 0.0) {
            return Err(format!(
                "started_unix_s = {} is not a time",
                self.started_unix_s
            ));
        }
        if self.threads == 0 {
            return Err("threads = 0".into());
        }
        Ok(())
    }
}

/// Seconds since the Unix epoch on this machine's clock (0 for a clock set before it), the
/// start of a [`ShardTiming`].
pub fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Runs the shard's runs in parallel; records come back in index order whatever the threads.
/// `progress` hears of every finished run.
///
/// # Errors
/// The first run that fails.
#[allow(clippy::too_many_arguments)]
pub fn run_campaign(
    case: &Case,
    design: &DesignFile,
    nominal: &SingleTrack,
    ts: &tsmodel::TsModel,
    runs: usize,
    seed: u64,
    shard: (usize, usize),
    progress: &dyn Progress,
) -> Result<ShardFile, Error> {
    crate::simulate::refuse_measured_premise(case, design)?;
    let (k, m) = shard;
    let indices: Vec<usize> = (0..runs).filter(|i| i % m == k).collect();
    progress.campaign_start(indices.len());
    let records: Result<Vec<RunRecord>, Error> = indices
        .par_iter()
        .map(|&i| {
            let record = run_one(case, design, nominal, ts, i, seed).map(|(r, _)| r);
            progress.campaign_run_done();
            record
        })
        .collect();
    progress.campaign_end();
    Ok(ShardFile {
        case: case.name.clone(),
        case_source: case.source.clone(),
        seed,
        runs,
        shard: [k, m],
        settings: Some(CampaignSettings {
            section: case.campaign.clone().in_force(&case.vehicle, &case.tyre),
            void_criteria: void_criteria(design, &ts.df, &case.campaign),
            certified_budget: design
                .certified_budget
                .as_ref()
                .map(|b| BudgetSummary::of(case, b)),
        }),
        records: records?,
        // the caller that owns the thread pool measures it (see run_case_campaign)
        timing: Vec::new(),
    })
}

/// The indices of merged records, sorted: each of `0..runs` exactly once (a campaign's and a
/// `[ts]` campaign's merge alike).
///
/// # Errors
/// [`Error::Input`] naming the first run missing or duplicated, or the count present.
pub(crate) fn check_every_run_once(
    sorted: impl ExactSizeIterator<Item = usize>,
    runs: usize,
) -> Result<(), Error> {
    let present = sorted.len();
    for (expected, index) in sorted.enumerate() {
        if index != expected {
            return Err(Error::Input(format!(
                "merge: run {expected} is missing or duplicated (found {index})"
            )));
        }
    }
    if present != runs {
        return Err(Error::Input(format!(
            "merge: {present} of {runs} runs present"
        )));
    }
    Ok(())
}

/// Merges shards into one campaign; every index must appear exactly once.
///
/// # Errors
/// [`Error::Input`] for no shards, shards of different campaigns, or a missing or repeated run.
pub fn merge(shards: Vec<ShardFile>) -> Result<ShardFile, Error> {
    let total: usize = shards.iter().map(|s| s.records.len()).sum();
    crate::case::campaign::check_runs(total)
        .map_err(|why| Error::Input(format!("merge: {why}")))?;
    let first = shards
        .first()
        .ok_or_else(|| Error::Input("merge: no shard files".into()))?;
    let (case, seed, runs) = (first.case.clone(), first.seed, first.runs);
    let mut records = Vec::new();
    let mut timing = Vec::new();
    for s in &shards {
        if s.case != case || s.seed != seed || s.runs != runs || s.settings != first.settings {
            return Err(Error::Input(format!(
                "merge: shard {:?} is from another campaign (case {}, seed {}, runs {}, or other [campaign] settings)",
                s.shard, s.case, s.seed, s.runs
            )));
        }
        for t in &s.timing {
            t.check().map_err(|why| {
                Error::Input(format!(
                    "merge: shard {:?}: timing {:?}: {why}",
                    s.shard, t.shard
                ))
            })?;
        }
        records.extend(s.records.iter().cloned());
        timing.extend(s.timing.iter().cloned());
    }
    timing.sort_by_key(|t| t.shard);
    records.sort_by_key(|r| r.index);
    check_every_run_once(records.iter().map(|r| r.index), runs)?;
    Ok(ShardFile {
        case,
        case_source: first.case_source.clone(),
        seed,
        runs,
        shard: [0, 1],
        settings: first.settings.clone(),
        records,
        // kept even when some shards lack it: summary() reports the time only when complete
        timing,
    })
}

/// What the timing of a campaign tells: the summed compute seconds of its shards, the wall
/// seconds from the first shard's start to the last one's end (at least the longest shard;
/// the starts are read on each machine's own clock, so skew between nodes enters), and the
/// threads over all shards — or why they are unknown: a shard without timing (a file of an
/// older version) or entries that are not exactly one per shard of a single split.
fn timing_totals(f: &ShardFile) -> Result<(f64, f64, usize), String> {
    let first = f
        .timing
        .first()
        .ok_or("no timing: the shard files carry none (written by an older version)")?;
    let m = first.shard[1];
    let mut timed: Vec<usize> = Vec::new();
    for t in &f.timing {
        if t.shard[1] != m || t.shard[0] >= m || timed.contains(&t.shard[0]) {
            return Err(format!(
                "timing entries {:?} are not one per shard of a single split",
                f.timing.iter().map(|t| t.shard).collect::<Vec<_>>()
            ));
        }
        timed.push(t.shard[0]);
    }
    let mut missing: Vec<usize> = f
        .records
        .iter()
        .map(|r| r.index % m)
        .filter(|k| !timed.contains(k))
        .collect();
    missing.sort_unstable();
    missing.dedup();
    if !missing.is_empty() {
        return Err(format!(
            "no timing for shard(s) {} of {m} (written by an older version)",
            missing
                .iter()
                .map(|k| format!("{k}/{m}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let compute: f64 = f.timing.iter().map(|t| t.seconds).sum();
    let start = f
        .timing
        .iter()
        .map(|t| t.started_unix_s)
        .fold(f64::INFINITY, f64::min);
    let end = f
        .timing
        .iter()
        .map(|t| t.started_unix_s + t.seconds)
        .fold(0.0, f64::max);
    let threads = f.timing.iter().map(|t| t.threads).sum();
    // every shard's own span lies inside [start, end], so this is at least the longest shard
    Ok((compute, end - start, threads))
}

/// The metric columns of one law in runs.csv, after the law's key (`ftc_max_beta`, …).
pub const METRIC_COLUMNS: [&str; 7] = [
    "max_beta",
    "max_r",
    "est_err_r",
    "dev_r",
    "u_rms",
    "max_u",
    "pass",
];

/// runs.csv text, in run-index order: the sampled parameters, the fault kind, and for each law
/// of [`RunLaw::ALL`] its metrics and pass.
pub fn runs_csv(f: &ShardFile) -> String {
    let mut s = String::from("index,stream_seed,");
    s += &PARAM_NAMES.join(",");
    s += ",fault,inside_budget";
    for law in RunLaw::ALL {
        for m in METRIC_COLUMNS {
            s += &format!(",{}_{m}", law.key());
        }
    }
    s.push('\n');
    for r in &f.records {
        s += &format!("{},{}", r.index, r.stream_seed);
        for p in &r.params {
            s += &format!(",{p:.9e}");
        }
        s += &format!(
            ",{}",
            serde_json::to_value(r.fault)
                .ok()
                .and_then(|v| v.as_str().map(String::from))
                .unwrap_or_default()
        );
        s += match r.inside_budget {
            Some(true) => ",true",
            Some(false) => ",false",
            None => ",",
        };
        for law in RunLaw::ALL {
            let m = law.of(r);
            s += &format!(
                ",{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{}",
                m.max_beta, m.max_r, m.est_err_r, m.dev_r, m.u_rms, m.max_u, m.pass
            );
        }
        s.push('\n');
    }
    s
}

fn quantiles(mut v: Vec<f64>) -> serde_json::Value {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        v.get(((v.len() as f64 - 1.0) * p).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    serde_json::json!({"p05": q(0.05), "p50": q(0.5), "p95": q(0.95), "max": v.last().copied().unwrap_or(f64::NAN)})
}

/// Pass rate of each law (fractions in [0, 1]), keyed as [`RunLaw::key`].
pub fn pass_rates(f: &ShardFile) -> Vec<(RunLaw, f64)> {
    let n = f.records.len().max(1) as f64;
    RunLaw::ALL
        .iter()
        .map(|&law| {
            let passed = f.records.iter().filter(|r| law.of(r).pass).count();
            (law, passed as f64 / n)
        })
        .collect()
}

/// The pass criteria with their meaning, the laws each judges, and whether it is void.
fn criteria_json(f: &ShardFile) -> serde_json::Value {
    let Some(settings) = &f.settings else {
        return serde_json::Value::Null;
    };
    let mut out = serde_json::Map::new();
    for c in Criterion::ALL {
        let (unit, meaning) = c.meaning();
        let judged: Vec<&str> = RunLaw::ALL
            .iter()
            .filter(|l| l.judged_by(c))
            .map(|l| l.key())
            .collect();
        let void: Vec<&VoidCriterion> = settings
            .void_criteria
            .iter()
            .filter(|v| v.criterion == c.key())
            .collect();
        out.insert(
            c.key().into(),
            serde_json::json!({
                "limit": c.limit(&settings.section.pass), "unit": unit, "meaning": meaning,
                "judged_for": judged, "void": void,
            }),
        );
    }
    serde_json::Value::Object(out)
}

/// summary.json of a campaign: `pass_rate.{ftc, ftc_faultfree, noftc, open_loop}` (fractions),
/// the pass criteria with their meaning and void flags, the distributions in force, quantiles
/// of every metric per law, and the five worst FTC runs with their replay commands.
///
/// Timing (from [`ShardFile::timing`]): `compute_seconds` sums the shards' run seconds (the
/// design excluded), `seconds` is the wall time from the first shard's start to the last
/// one's end, `threads` the worker threads over all shards, `runs_per_s` runs per wall
/// second, `shard_timing` each shard's own figures. When any shard's timing is unknown
/// these are null and `timing_unknown` says why; nothing is invented.
pub fn summary(f: &ShardFile) -> serde_json::Value {
    let mut q = serde_json::Map::new();
    for (name, get) in [
        (
            "max_beta",
            (|m: &LawMetrics| m.max_beta) as fn(&LawMetrics) -> f64,
        ),
        ("max_r", |m| m.max_r),
        ("est_err_r", |m| m.est_err_r),
        ("dev_r", |m| m.dev_r),
        ("u_rms", |m| m.u_rms),
        ("max_u", |m| m.max_u),
    ] {
        let mut per_law = serde_json::Map::new();
        for law in RunLaw::ALL {
            per_law.insert(
                law.key().into(),
                quantiles(f.records.iter().map(|r| get(law.of(r))).collect()),
            );
        }
        q.insert(name.into(), serde_json::Value::Object(per_law));
    }
    let mut worst: Vec<&RunRecord> = f.records.iter().collect();
    worst.sort_by(|a, b| {
        b.ftc_severity
            .total_cmp(&a.ftc_severity)
            .then(a.index.cmp(&b.index))
    });
    let worst: Vec<_> = worst
        .iter()
        .take(5)
        .map(|r| serde_json::json!({"index": r.index, "seed": f.seed, "stream_seed": r.stream_seed, "fault": r.fault, "ftc_severity": r.ftc_severity, "ftc": r.ftc, "replay": replay_command(f, r.index)}))
        .collect();
    let rates: serde_json::Map<String, serde_json::Value> = pass_rates(f)
        .into_iter()
        .map(|(law, v)| (law.key().to_string(), v.into()))
        .collect();
    let (compute, seconds, threads, unknown) = match timing_totals(f) {
        Ok((c, s, t)) => (Some(c), Some(s), Some(t), None),
        Err(why) => (None, None, None, Some(why)),
    };
    let runs_per_s = seconds
        .filter(|&s| s > 0.0)
        .map(|s| f.records.len() as f64 / s);
    let mut v = serde_json::json!({
        "case": f.case, "seed": f.seed, "runs": f.records.len(),
        "pass_rate": rates,
        "criteria": criteria_json(f),
        "distributions": f.settings.as_ref().map(|s| &s.section),
        "certified_budget": f.settings.as_ref().and_then(|s| s.certified_budget.as_ref()),
        "budget": budget_counts(f),
        "quantiles": q, "worst": worst, "seconds": seconds, "threads": threads,
        "compute_seconds": compute, "runs_per_s": runs_per_s, "shard_timing": f.timing,
    });
    if let Some(why) = unknown {
        v["timing_unknown"] = why.into();
    }
    v
}

/// Runs inside and outside the certified budget and their pass rates per law; `failures_inside`
/// counts FTC runs inside the budget that fail (each one a bug, METHOD.md §8).
pub fn budget_counts(f: &ShardFile) -> serde_json::Value {
    if f.records.iter().all(|r| r.inside_budget.is_none()) {
        return serde_json::Value::Null;
    }
    let part = |inside: bool| {
        let runs: Vec<&RunRecord> = f
            .records
            .iter()
            .filter(|r| r.inside_budget == Some(inside))
            .collect();
        let mut rates = serde_json::Map::new();
        for law in RunLaw::ALL {
            let pass = runs.iter().filter(|r| law.of(r).pass).count();
            rates.insert(
                law.key().into(),
                if runs.is_empty() {
                    serde_json::Value::Null
                } else {
                    (pass as f64 / runs.len() as f64).into()
                },
            );
        }
        serde_json::json!({"runs": runs.len(), "pass_rate": rates})
    };
    let failures_inside: Vec<usize> = f
        .records
        .iter()
        .filter(|r| r.inside_budget == Some(true) && !(r.ftc.pass && r.ftc_faultfree.pass))
        .map(|r| r.index)
        .collect();
    serde_json::json!({
        "inside": part(true),
        "outside": part(false),
        "failures_inside": failures_inside.len(),
        "failing_runs_inside": failures_inside,
    })
}

/// One line of pass rates for printing: `FTC 45.0 %, FTC fault-free 61.0 %, …`, with a void
/// criterion named after its law.
pub fn pass_rate_line(f: &ShardFile) -> String {
    let void = |law: RunLaw| {
        f.settings
            .iter()
            .flat_map(|s| &s.void_criteria)
            .filter(|v| v.law == law.key())
            .map(|v| format!(" ({} void)", v.criterion))
            .collect::<String>()
    };
    pass_rates(f)
        .iter()
        .map(|(law, v)| format!("{} {:.1} %{}", law.words(), 100.0 * v, void(*law)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `K/M` of `--shard`.
///
/// ```
/// assert_eq!(pipeline::campaign::parse_shard("2/4")?, (2, 4));
/// assert!(pipeline::campaign::parse_shard("4/4").is_err());
/// # Ok::<(), pipeline::Error>(())
/// ```
///
/// # Errors
/// [`Error::Input`] unless 0 ≤ K < M.
pub fn parse_shard(s: &str) -> Result<(usize, usize), Error> {
    let bad = || Error::Input(format!("--shard '{s}': expected K/M with 0 ≤ K < M"));
    let (k, m) = s.split_once('/').ok_or_else(bad)?;
    let (k, m): (usize, usize) = (
        k.trim().parse().map_err(|_| bad())?,
        m.trim().parse().map_err(|_| bad())?,
    );
    if m == 0 || k >= m {
        return Err(bad());
    }
    Ok((k, m))
}

/// Step outline of a histogram of `values` on `[0, hi]` with `bins` bins.
fn histogram(
    values: &[f64],
    hi: f64,
    bins: usize,
    label: &str,
    style: report::LineStyle,
) -> report::Series {
    let width = hi / bins as f64;
    let mut counts = vec![0usize; bins];
    for &v in values.iter().filter(|v| v.is_finite()) {
        counts[((v / width) as usize).min(bins - 1)] += 1;
    }
    let (mut x, mut y) = (vec![0.0], vec![0.0]);
    for (k, &c) in counts.iter().enumerate() {
        x.extend([k as f64 * width, (k + 1) as f64 * width]);
        y.extend([c as f64, c as f64]);
    }
    x.push(hi);
    y.push(0.0);
    report::Series {
        label: label.into(),
        x,
        y,
        style,
    }
}

/// Histograms of key metrics (FTC, no FTC, u = 0, all with faults) and pass/fail over
/// μ_peak × U for each of the four laws.
pub fn figures(f: &ShardFile) -> Vec<report::Figure> {
    use report::{Figure, LineStyle, Panel, Series};
    let shown = [
        (RunLaw::Ftc, "with FTC", LineStyle::solid(0)),
        (RunLaw::NoFtc, "without FTC", LineStyle::dashed(1)),
        (RunLaw::OpenLoop, "u = 0", LineStyle::dashed(7)),
    ];
    let metric = |name: &str, unit: &str, get: fn(&LawMetrics) -> f64, laws: &[usize]| {
        let values: Vec<Vec<f64>> = laws
            .iter()
            .map(|&k| f.records.iter().map(|r| get(shown[k].0.of(r))).collect())
            .collect();
        let hi = values
            .iter()
            .flatten()
            .copied()
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max)
            .max(1e-12)
            * 1.0001;
        Panel {
            title: format!("{name} over {} runs", f.records.len()),
            x_label: format!("{name} ({unit})"),
            y_label: "runs".into(),
            series: laws
                .iter()
                .zip(&values)
                .map(|(&k, v)| histogram(v, hi, 30, shown[k].1, shown[k].2))
                .collect(),
            y_range: None,
        }
    };
    let scatter = |law: RunLaw| {
        let (pass, fail): (Vec<&RunRecord>, Vec<&RunRecord>) =
            f.records.iter().partition(|r| law.of(r).pass);
        let pts = |v: &[&RunRecord], label: &str, color: usize| Series {
            label: label.into(),
            x: v.iter().map(|r| r.params[0]).collect(),
            y: v.iter().map(|r| r.params[1]).collect(),
            // smaller dots as the campaign grows, so 10 000 runs do not paint the panel solid
            style: LineStyle {
                width: match f.records.len() {
                    0..=1000 => 3,
                    1001..=4000 => 2,
                    _ => 1,
                },
                ..LineStyle::markers(color)
            },
        };
        let rate = 100.0 * pass.len() as f64 / f.records.len().max(1) as f64;
        Panel {
            title: format!("pass / fail: {} ({rate:.1} % pass)", law.words()),
            x_label: "road friction μ_peak (-)".into(),
            y_label: "speed U (m/s)".into(),
            series: vec![pts(&pass, "pass", 2), pts(&fail, "fail", 1)],
            y_range: None,
        }
    };
    vec![
        Figure {
            name: "campaign-histograms".into(),
            panels: vec![
                metric("max |r|", "rad/s", |m| m.max_r, &[0, 1, 2]),
                // u = 0 is not asked to follow the controlled car: no dev_r histogram for it
                metric("max |r − r_ref|", "rad/s", |m| m.dev_r, &[0, 1]),
                metric("max |r est − r|", "rad/s", |m| m.est_err_r, &[0, 1]),
                metric("max |β|", "rad", |m| m.max_beta, &[0, 1, 2]),
            ],
            columns: 2,
            width: 1400,
            height: 900,
        },
        Figure {
            name: "campaign-pass-map".into(),
            panels: RunLaw::ALL.iter().map(|&l| scatter(l)).collect(),
            columns: 2,
            width: 1400,
            height: 900,
        },
    ]
}

/// The command that replays run `index` of a campaign, as a user types it: the case as it was
/// named to the command (a path is quoted for a POSIX shell when it needs it).
pub fn replay_command(f: &ShardFile, index: usize) -> String {
    let source = if f.case_source.is_empty() {
        &f.case
    } else {
        &f.case_source
    };
    let plain = source
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || "-_./+,:@".contains(c));
    let quoted = if plain {
        source.clone()
    } else {
        format!("'{}'", source.replace('\'', "'\\''"))
    };
    format!("tsftc simulate {quoted} --replay {index} --seed {}", f.seed)
}

/// A campaign of a case as `tsftc campaign` runs it: the design first, then `runs` runs (the
/// shard `(K, M)` only) on `threads` worker threads (0: all cores).
pub struct CampaignRun {
    /// The records.
    pub result: ShardFile,
    /// Wall-clock seconds of the runs (the design excluded).
    pub seconds: f64,
    /// Worker threads used.
    pub threads: usize,
}

/// Designs the case, then runs its campaign (see [`CampaignRun`]).
///
/// # Errors
/// A failing design stage; [`Error::Failed`] when the thread pool cannot start; a failing run.
pub fn run_case_campaign(
    case: &Case,
    runs: usize,
    seed: u64,
    shard: (usize, usize),
    threads: usize,
    progress: &dyn Progress,
) -> Result<CampaignRun, Error> {
    let (k, m) = shard;
    let held = if k < runs {
        (runs - 1 - k) / m.max(1) + 1
    } else {
        0
    };
    crate::case::campaign::check_runs(held)
        .map_err(|why| Error::Input(format!("--runs {runs}: {why}")))?;
    let d = crate::design::run_design(case)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Failed(format!("thread pool: {e}")))?;
    let started_unix_s = unix_now();
    let started = std::time::Instant::now();
    let mut result = pool.install(|| {
        run_campaign(
            case,
            &d.design,
            &d.fit.vehicle,
            &d.fit.ts.fitted,
            runs,
            seed,
            shard,
            progress,
        )
    })?;
    let seconds = started.elapsed().as_secs_f64();
    let threads = pool.current_num_threads();
    result.timing = vec![ShardTiming {
        shard: [k, m],
        seconds,
        threads,
        started_unix_s,
    }];
    Ok(CampaignRun {
        result,
        seconds,
        threads,
    })
}

/// Replays run `index` of the case's campaign with `seed`: the design, then that run's
/// sampled plant and scenario, with its traces.
///
/// # Errors
/// A failing design stage or run.
pub fn replay(
    case: &Case,
    index: usize,
    seed: u64,
) -> Result<(RunRecord, Vec<(String, Trace)>), Error> {
    let d = crate::design::run_design(case)?;
    run_one(
        case,
        &d.design,
        &d.fit.vehicle,
        &d.fit.ts.fitted,
        index,
        seed,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn value(s: &Signal, t: f64) -> f64 {
        s.compile().expect("a valid signal").value(t)
    }

    #[test]
    fn a_transformed_signal_is_the_scaled_and_delayed_signal_for_every_kind() {
        let formula = |e: &str| Signal::Formula { expr: e.into() };
        let signals = vec![
            Signal::Constant { value: 0.3 },
            Signal::Step {
                at: 4.0,
                before: -1.0,
                after: 2.0,
            },
            Signal::Ramp {
                from: 3.0,
                slope: 0.2,
            },
            Signal::Sine {
                amplitude: 0.04,
                frequency_hz: 0.25,
                on: 1.0,
                off: 12.0,
                ramp: 1.0,
            },
            Signal::Trapezoid {
                level: 1.5,
                start: 5.0,
                end: 7.0,
                ramp: 0.5,
            },
            // `t` inside `sqrt` and `exp` must stay; only the variable is delayed
            formula("0.3*sin(t+2)*exp(t/5)+sqrt(t+1)"),
            crate::case::simulation::paper_scenario(vehicle::Sensors::RedundantGyro1).faults[0]
                .clone(),
            Signal::Sum {
                terms: vec![formula("t*t"), Signal::Constant { value: 1.0 }],
            },
        ];
        for s in &signals {
            for (shift, scale) in [(0.7, 1.3), (-0.4, 0.5), (0.0, 2.0), (1.1, 1.0)] {
                let moved = transformed(s, shift, scale);
                // sample times off every switch time of the signals above
                for k in 0..40 {
                    let t = 1.013 + 0.357 * k as f64;
                    let (a, b) = (value(&moved, t), scale * value(s, t - shift));
                    assert!(
                        (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
                        "{s:?} shift {shift} scale {scale} at t = {t}: {a} vs {b}"
                    );
                }
            }
        }
    }

    #[test]
    fn each_law_is_judged_only_on_its_criteria() {
        let pass = PassCriteria {
            max_u: Some(0.05),
            ..PassCriteria::default()
        };
        let good = LawMetrics {
            max_beta: 0.1,
            max_r: 0.5,
            est_err_r: 0.1,
            dev_r: 0.1,
            u_rms: 0.01,
            max_u: 0.02,
            pass: false,
        };
        for law in RunLaw::ALL {
            assert!(passes(&good, &pass, law), "{law:?}");
        }
        // an estimate error, a deviation and an input beyond their limits
        let est = LawMetrics {
            est_err_r: 0.9,
            ..good
        };
        let dev = LawMetrics { dev_r: 0.9, ..good };
        let u = LawMetrics { max_u: 0.9, ..good };
        assert!(!passes(&est, &pass, RunLaw::Ftc) && !passes(&est, &pass, RunLaw::NoFtc));
        assert!(passes(&est, &pass, RunLaw::OpenLoop));
        assert!(!passes(&dev, &pass, RunLaw::Ftc) && !passes(&dev, &pass, RunLaw::NoFtc));
        assert!(passes(&dev, &pass, RunLaw::FtcFaultFree) && passes(&dev, &pass, RunLaw::OpenLoop));
        assert!(!passes(&u, &pass, RunLaw::FtcFaultFree) && passes(&u, &pass, RunLaw::OpenLoop));
        // without max_u the input is not judged; a spin fails every law
        assert!(passes(&u, &PassCriteria::default(), RunLaw::Ftc));
        let spin = LawMetrics {
            max_beta: 3.0,
            ..good
        };
        for law in RunLaw::ALL {
            assert!(!passes(&spin, &pass, law), "{law:?}");
            assert!(!passes(&failed_metrics(), &pass, law), "{law:?}");
        }
    }

    /// Two shards of a 4-run campaign of the paper case, run for real, with their timing set
    /// to known figures: (3 s, 2 threads, from t = 1000 s) and (5 s, 1 thread, from 1001 s).
    fn two_timed_shards() -> (ShardFile, ShardFile) {
        let case = Case::load(None).unwrap();
        let d = crate::design::run_design(&case).unwrap();
        let shard = |k: usize, seconds: f64, threads: usize, started_unix_s: f64| {
            let mut s = run_campaign(
                &case,
                &d.design,
                &d.fit.vehicle,
                &d.fit.ts.fitted,
                4,
                3,
                (k, 2),
                &crate::Silent,
            )
            .unwrap();
            s.timing = vec![ShardTiming {
                shard: [k, 2],
                seconds,
                threads,
                started_unix_s,
            }];
            s
        };
        (shard(0, 3.0, 2, 1000.0), shard(1, 5.0, 1, 1001.0))
    }

    #[test]
    fn merged_timing_is_the_shards_own_never_invented() {
        let (a, b) = two_timed_shards();
        // complete: compute time sums, wall time spans first start to last end (1006 − 1000)
        let s = summary(&merge(vec![b.clone(), a.clone()]).unwrap());
        assert_eq!(s["compute_seconds"], 8.0);
        assert_eq!(s["seconds"], 6.0);
        assert_eq!(s["threads"], 3);
        assert_eq!(s["runs_per_s"], 4.0 / 6.0);
        assert_eq!(s["shard_timing"][0]["shard"], serde_json::json!([0, 2]));
        assert_eq!(s["shard_timing"][1]["seconds"], 5.0);
        assert!(s.get("timing_unknown").is_none(), "{s}");

        // a shard of an older version (no timing): unknown, and the summary says which
        let mut old = b.clone();
        old.timing.clear();
        let s = summary(&merge(vec![a.clone(), old.clone()]).unwrap());
        for key in ["compute_seconds", "seconds", "threads", "runs_per_s"] {
            assert!(s[key].is_null(), "{key}: {s}");
        }
        assert!(s["timing_unknown"].as_str().unwrap().contains("1/2"), "{s}");
        let mut old_a = a.clone();
        old_a.timing.clear();
        let s = summary(&merge(vec![old_a, old]).unwrap());
        assert!(s["compute_seconds"].is_null());
        assert!(s["timing_unknown"].as_str().unwrap().contains("no timing"));

        // two timings for one shard are not a campaign's timing
        let mut twice = b.clone();
        twice.timing[0].shard = [0, 2];
        let s = summary(&merge(vec![a.clone(), twice]).unwrap());
        assert!(s["compute_seconds"].is_null(), "{s}");

        // a timing that is no duration is bad input naming the shard
        let mut bad = b;
        bad.timing[0].seconds = -1.0;
        let Err(Error::Input(why)) = merge(vec![a, bad]) else {
            panic!("a negative duration was merged");
        };
        assert!(why.contains("[1, 2]") && why.contains("seconds"), "{why}");
    }

    #[test]
    fn sampled_plants_are_centred_on_the_case_vehicle() {
        let mut case = Case::load(None).unwrap();
        // the paper's car: exactly the distributions used before they became relative
        let c = &case.campaign;
        assert_eq!(
            c.mass,
            Some(crate::case::campaign::Dist::Uniform {
                low: 1400.0,
                high: 1650.0
            })
        );
        assert_eq!(
            c.speed,
            Some(crate::case::campaign::Dist::Normal {
                mean: 20.0,
                std: 1.5,
                low: Some(16.0),
                high: Some(24.0)
            })
        );
        assert_eq!(
            c.yaw_inertia,
            Some(crate::case::campaign::Dist::Uniform {
                low: 2800.0,
                high: 3300.0
            })
        );
        assert_eq!(
            c.mu_peak,
            Some(crate::case::campaign::Dist::Uniform {
                low: 0.7,
                high: 1.0
            })
        );
        // a heavier, faster car on a wetter road is sampled around itself
        case.vehicle.mass = 1800.0;
        case.vehicle.yaw_inertia = 3600.0;
        case.vehicle.speed = 25.0;
        case.tyre.mu_peak = 0.8;
        case.campaign_section = None;
        let case = case.validated("test").unwrap();
        for i in 0..300 {
            let s = sample_run(&case, &case.campaign, stream_seed(3, i), 2);
            let [mu, speed, mass, yaw] = [s.params[0], s.params[1], s.params[2], s.params[3]];
            assert!((0.56..=0.8).contains(&mu), "μ {mu}");
            assert!((20.0..=30.0).contains(&speed), "U {speed}");
            assert!((1680.0..=1980.0).contains(&mass), "m {mass}");
            assert!((3360.0..=3960.0).contains(&yaw), "J {yaw}");
            assert_eq!((s.vehicle.mass, s.tyre.mu_peak), (mass, mu));
            // the steering is the scenario's unless asked
            assert_eq!(
                format!("{:?}", s.scenario.known_input),
                format!("{:?}", case.scenario().known_input)
            );
        }
    }
}
