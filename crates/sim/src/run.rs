//! Closed-loop runs (METHOD.md §4, §7): plant + observer/controller integrated together over a
//! scenario, sampled traces, and the metrics of a set of runs.

use crate::integrate::{dp45_segment, rk4_segment, Scratch, Stats, System};
use crate::runtime::ObserverController;
use crate::signal::{Compiled, Signal};
pub use crate::trace::Trace;
use crate::SimError;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use tsmodel::PremiseMap;

/// A plant to simulate: `ẋ = F(x, u_tot, d)`.
pub trait Plant {
    /// States.
    fn n(&self) -> usize;
    /// Writes `ẋ` into `dx`.
    fn derivative(&self, x: &[f64], u_tot: &[f64], d: &[f64], dx: &mut [f64]);
}

/// The T–S model itself as the plant (true premise φ(x, u_tot)): separates model error from
/// estimator error.
pub struct TsPlant<'a, P: PremiseMap> {
    /// The model.
    pub model: &'a tsmodel::TsModel,
    /// Its premise map.
    pub premise: &'a P,
}

/// The rule weights at `(x, u)` into `mu`: of the one premise (`first`, when the caller has
/// it already), or of every premise of a grid rule base (no allocation).
pub(crate) fn weights_of(
    premise: &impl PremiseMap,
    rules: &tsmodel::RuleBase,
    (x, u): (&[f64], &[f64]),
    first: Option<f64>,
    mu: &mut [f64],
) -> Result<(), tsmodel::TsError> {
    let count = premise.premise_count();
    if count <= 1 && rules.premises() == 1 {
        return rules.weights_into(first.unwrap_or_else(|| premise.premise(x, u)), mu);
    }
    let mut z = [0.0; tsmodel::MAX_GRID_PREMISES];
    if count != rules.premises() || count > z.len() {
        return Err(tsmodel::TsError::Membership {
            what: "premise map".into(),
            why: format!("{count} premises for a rule base of {}", rules.premises()),
        });
    }
    premise.premises_into(x, u, &mut z[..count]);
    rules.weights_at(&z[..count], mu)
}

/// The premises 2 … p at `(x, u)` (premise 1 is `premise true`/`premise est`), as the trace
/// columns `premise k true`/`premise k est` hold them.
pub(crate) fn extra_premises(
    premise: &impl PremiseMap,
    x: &[f64],
    u: &[f64],
) -> ([f64; tsmodel::MAX_GRID_PREMISES], usize) {
    let mut z = [0.0; tsmodel::MAX_GRID_PREMISES];
    let count = premise.premise_count().min(z.len());
    if count > 1 {
        premise.premises_into(x, u, &mut z[..count]);
    }
    (z, count)
}

/// Rules whose weights [`TsPlant`] keeps on the stack; a model with more rules is simulated
/// just the same, with one small allocation per right-hand side.
pub const TS_PLANT_STACK_RULES: usize = 8;

impl<P: PremiseMap> Plant for TsPlant<'_, P> {
    fn n(&self) -> usize {
        self.model.n()
    }
    /// `ẋ = Σ_j μ_j(ξ) (A_j x + B_j u) + B_d d` over every rule; all NaN when no rule fires at
    /// ξ (the run then ends with [`SimError::Diverged`] at the next evaluation).
    fn derivative(&self, x: &[f64], u: &[f64], d: &[f64], dx: &mut [f64]) {
        let r = self.model.r();
        let mut stack = [0.0; TS_PLANT_STACK_RULES];
        let mut heap = Vec::new();
        let mu: &mut [f64] = if r <= TS_PLANT_STACK_RULES {
            &mut stack[..r]
        } else {
            heap.resize(r, 0.0);
            &mut heap
        };
        if weights_of(self.premise, &self.model.rules, (x, u), None, mu).is_err() {
            dx.iter_mut().for_each(|v| *v = f64::NAN);
            return;
        }
        let n = self.model.n();
        for i in 0..n {
            let mut acc = 0.0;
            for (j, &w) in mu.iter().enumerate() {
                let a = &self.model.a[j];
                let b = &self.model.b[j];
                acc += w
                    * ((0..n).map(|k| a[(i, k)] * x[k]).sum::<f64>()
                        + (0..u.len()).map(|k| b[(i, k)] * u[k]).sum::<f64>());
            }
            acc += (0..d.len())
                .map(|k| self.model.bd[(i, k)] * d[k])
                .sum::<f64>();
            dx[i] = acc;
        }
    }
}

/// The scenario of a run (METHOD.md §7 for the vehicle). Deserialisation runs
/// [`Scenario::validate`], so a case file's scenario is checked when the case is read.
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(try_from = "ScenarioRaw")]
pub struct Scenario {
    /// Final time (s).
    pub duration: f64,
    /// RK4 step and sample period (s).
    pub step: f64,
    /// Initial plant state.
    pub x0: Vec<f64>,
    /// Known input (driver steer, rad), one per input.
    pub known_input: Vec<Signal>,
    /// Disturbance, one per channel (kN·m for the vehicle).
    pub disturbance: Vec<Signal>,
    /// Sensor faults, one per fault channel (columns of D_f).
    pub faults: Vec<Signal>,
    /// Stuck-at sensor faults: sensor `sensor` (1-based) holds its value of time `from` on
    /// [from, to). Applied in the faulty runs only.
    #[serde(default)]
    pub stuck: Vec<Stuck>,
}

/// Mirror of [`Scenario`] as written in a file, before [`Scenario::validate`].
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioRaw {
    duration: f64,
    step: f64,
    x0: Vec<f64>,
    known_input: Vec<Signal>,
    disturbance: Vec<Signal>,
    faults: Vec<Signal>,
    #[serde(default)]
    stuck: Vec<Stuck>,
}

impl TryFrom<ScenarioRaw> for Scenario {
    type Error = SimError;

    fn try_from(r: ScenarioRaw) -> Result<Self, SimError> {
        let sc = Scenario {
            duration: r.duration,
            step: r.step,
            x0: r.x0,
            known_input: r.known_input,
            disturbance: r.disturbance,
            faults: r.faults,
            stuck: r.stuck,
        };
        sc.validate()?;
        Ok(sc)
    }
}

/// A stuck-at sensor fault.
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stuck {
    /// Sensor (row of y), 1-based.
    pub sensor: usize,
    /// Onset (s): the value held is the sensor's reading at this time.
    pub from: f64,
    /// End (s), exclusive.
    pub to: f64,
}

/// The most integration steps (`duration / step`) a scenario may ask for: 10⁷, i.e.
/// 500 times the paper's 20 s at 1 kHz. Beyond it a run would take hours and its dense trace
/// gigabytes.
pub const MAX_STEPS: f64 = 1e7;

/// A state component beyond `DIVERGENCE_LIMIT · max(1, max |x0|)` in magnitude ends a run
/// with [`SimError::Diverged`]: no closed loop of physical states grows by twelve orders of
/// magnitude and recovers.
pub const DIVERGENCE_LIMIT: f64 = 1e12;

/// Compiled scenario.
pub struct CompiledScenario {
    /// Spec.
    pub spec: Scenario,
    known: Vec<Compiled>,
    dist: Vec<Compiled>,
    faults: Vec<Compiled>,
    /// Sorted switch times inside (0, duration).
    pub switches: Vec<f64>,
    /// Intervals where a signal is rough (held noise), inside [0, duration].
    pub rough: Vec<(f64, f64)>,
    /// The hold grids of the held noise, inside [0, duration]: the adaptive integrator's
    /// breakpoints besides the switch times.
    pub holds: Vec<HoldGrid>,
}

/// Held noise on `[from, to)`: the signal may jump at every multiple of `hold` there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoldGrid {
    /// Start of the window (s).
    pub from: f64,
    /// End of the window (s), a switch time of the signal or the duration.
    pub to: f64,
    /// Hold time (s).
    pub hold: f64,
    /// Whether the noise is in a fault signal (zero in the fault-free twin run, so no
    /// breakpoint there).
    pub fault: bool,
}

impl HoldGrid {
    /// The first hold boundary after `t` (more than 1e-12 s after it, as switch times are
    /// merged) if `t` lies in the window, capped at the window's end; `None` outside.
    pub fn next_after(&self, t: f64) -> Option<f64> {
        if t + 1e-12 < self.from || t >= self.to - 1e-12 {
            return None;
        }
        let next = (((t + 1e-12) / self.hold).floor() + 1.0) * self.hold;
        Some(next.min(self.to))
    }
}

impl CompiledScenario {
    /// The known inputs, disturbances and faults at `t` (value from the side of `probe`), for
    /// a loop run outside [`simulate`] (the sampled ECU loop of a bank, `pipeline::esc`); each
    /// slice has the length the scenario was compiled for.
    pub fn signals_at(
        &self,
        t: f64,
        probe: f64,
        known: &mut [f64],
        dist: &mut [f64],
        faults: &mut [f64],
    ) {
        for (v, s) in known.iter_mut().zip(&self.known) {
            *v = s.value_probe(t, probe);
        }
        for (v, s) in dist.iter_mut().zip(&self.dist) {
            *v = s.value_probe(t, probe);
        }
        for (v, s) in faults.iter_mut().zip(&self.faults) {
            *v = s.value_probe(t, probe);
        }
    }

    /// Whether `t` is a switch time (signals may take other values from its two sides).
    pub fn is_switch(&self, t: f64) -> bool {
        let k = self.switches.partition_point(|&sw| sw < t - 1e-12);
        self.switches.get(k).is_some_and(|&sw| sw <= t + 1e-12)
    }

    /// Whether `t` lies in a rough interval (ends included).
    pub fn is_rough_at(&self, t: f64) -> bool {
        self.rough.iter().any(|&(a, b)| a <= t && t <= b)
    }

    /// Whether the open interval (t0, t1) meets a rough interval.
    pub fn is_rough(&self, t0: f64, t1: f64) -> bool {
        self.rough.iter().any(|&(a, b)| a < t1 && b > t0)
    }

    /// Checks the stuck-at sensors against the number of outputs.
    pub fn check_sensors(&self, p: usize) -> Result<(), SimError> {
        match self
            .spec
            .stuck
            .iter()
            .find(|st| st.sensor == 0 || st.sensor > p)
        {
            Some(st) => Err(SimError::Scenario(format!(
                "stuck sensor {} does not exist (sensors 1..{p})",
                st.sensor
            ))),
            None => Ok(()),
        }
    }
}

impl Scenario {
    /// Checks everything that does not depend on the model (what a case file alone decides):
    /// positive finite duration and step with at most [`MAX_STEPS`] steps, finite x0, valid
    /// stuck-at intervals, and every signal parses and is finite at every step time `k · step`
    /// and at `duration` (sampled for formulas, from the parameters otherwise). Errors name
    /// the field, the signal, the value and the time. Deserialisation runs this check.
    pub fn validate(&self) -> Result<(), SimError> {
        self.checked().map(|_| ())
    }

    /// [`Scenario::validate`], returning the compiled signals.
    #[allow(clippy::type_complexity)]
    fn checked(&self) -> Result<(Vec<Compiled>, Vec<Compiled>, Vec<Compiled>), SimError> {
        let bad = |w: String| Err(SimError::Scenario(w));
        if !(self.duration.is_finite() && self.duration > 0.0) {
            return bad(format!("duration = {} must be positive", self.duration));
        }
        if !(self.step.is_finite() && self.step > 0.0 && self.step <= self.duration) {
            return bad(format!("step = {} must be in (0, duration]", self.step));
        }
        let steps = self.duration / self.step;
        if steps > MAX_STEPS {
            return bad(format!(
                "duration / step = {} / {} = {steps:.3e} steps, at most {MAX_STEPS:e} are allowed",
                self.duration, self.step
            ));
        }
        if let Some(i) = self.x0.iter().position(|v| !v.is_finite()) {
            return bad(format!("x0[{i}] = {} must be finite", self.x0[i]));
        }
        for (i, st) in self.stuck.iter().enumerate() {
            if !(st.from.is_finite() && st.to.is_finite() && st.from >= 0.0 && st.to > st.from) {
                return bad(format!(
                    "stuck[{i}]: needs 0 ≤ from < to, got [{}, {})",
                    st.from, st.to
                ));
            }
        }
        let comp = |list: &[Signal], what: &str| -> Result<Vec<Compiled>, SimError> {
            list.iter()
                .enumerate()
                .map(|(i, s)| {
                    let c = s
                        .compile()
                        .map_err(|e| SimError::Scenario(format!("{what}[{i}]: {e}")))?;
                    self.check_finite(&c).map_err(|(t, v)| {
                        SimError::Scenario(format!(
                            "{what}[{i}] is {v} at t = {t} s: a signal must be finite at every step time"
                        ))
                    })?;
                    Ok(c)
                })
                .collect()
        };
        Ok((
            comp(&self.known_input, "known_input")?,
            comp(&self.disturbance, "disturbance")?,
            comp(&self.faults, "faults")?,
        ))
    }

    /// Validates against the model's sizes, then as [`Scenario::validate`], and parses the
    /// signals.
    pub fn compile(
        &self,
        n: usize,
        m: usize,
        nd: usize,
        s: usize,
    ) -> Result<CompiledScenario, SimError> {
        let bad = |w: String| Err(SimError::Scenario(w));
        if self.x0.len() != n {
            return bad(format!("x0 needs {n} finite values, got {:?}", self.x0));
        }
        for (what, list, want) in [
            ("known_input", &self.known_input, m),
            ("disturbance", &self.disturbance, nd),
            ("faults", &self.faults, s),
        ] {
            if list.len() != want {
                return bad(format!("{what} needs {want} signal(s), got {}", list.len()));
            }
        }
        let (known, dist, faults) = self.checked()?;
        let mut switches = Vec::new();
        for s in known.iter().chain(&dist).chain(&faults) {
            s.switch_times(&mut switches);
        }
        for st in &self.stuck {
            switches.extend([st.from, st.to]);
        }
        switches.retain(|&t| t > 0.0 && t < self.duration && t.is_finite());
        switches.sort_by(f64::total_cmp);
        switches.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
        let mut rough = Vec::new();
        for s in known.iter().chain(&dist).chain(&faults) {
            s.rough_intervals(&mut rough);
        }
        let rough = rough
            .into_iter()
            .map(|(a, b)| (a.max(0.0), b.min(self.duration)))
            .filter(|(a, b)| a < b)
            .collect();
        let mut holds = Vec::new();
        for (k, s) in known.iter().chain(&dist).chain(&faults).enumerate() {
            let mut grids = Vec::new();
            s.hold_grids(&mut grids);
            holds.extend(grids.into_iter().filter_map(|(a, b, hold)| {
                let (from, to) = (a.max(0.0), b.min(self.duration));
                (from < to).then_some(HoldGrid {
                    from,
                    to,
                    hold,
                    fault: k >= known.len() + dist.len(),
                })
            }));
        }
        Ok(CompiledScenario {
            spec: self.clone(),
            known,
            dist,
            faults,
            switches,
            rough,
            holds,
        })
    }
}

impl Scenario {
    /// `Err((t, value))` at the first step time where `sig` is not finite.
    fn check_finite(&self, sig: &Compiled) -> Result<(), (f64, f64)> {
        if sig.bound(self.duration).is_some_and(f64::is_finite) {
            return Ok(());
        }
        let last = (self.duration / self.step).ceil() as u64;
        for k in 0..=last {
            let t = (k as f64 * self.step).min(self.duration);
            let v = sig.value(t);
            if !v.is_finite() {
                return Err((t, v));
            }
        }
        Ok(())
    }
}

/// Which integrator.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
pub enum Integrator {
    /// Fixed-step RK4 at the scenario's step, sampled at every step.
    Rk4,
    /// Fixed-step RK4 at the scenario's step, sampled every `sample` seconds (a multiple of the
    /// step; for campaigns that need no dense traces).
    Rk4Sampled {
        /// Sample period of the trace (s).
        sample: f64,
    },
    /// Dormand–Prince 5(4) with tolerances; samples every `sample` seconds. Held noise is
    /// integrated hold by hold: its hold boundaries are breakpoints (no step crosses one, the
    /// first stage is evaluated afresh there), and a hold no longer than the scenario's step
    /// is one RK4 step (cheaper than a DP45 step that cannot re-use its first stage). Noise in a
    /// fault signal adds no breakpoint to the fault-free twin run (its faults are zero).
    Dp45 {
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance.
        atol: f64,
        /// Sample period of the trace (s).
        sample: f64,
    },
}

/// Everything one run needs.
pub struct LoopSetup<'a, P: Plant, M: PremiseMap> {
    /// The plant simulated.
    pub plant: &'a P,
    /// Premise map for the estimate and for the true weights in traces.
    pub premise: &'a M,
    /// Rule base (true weights in traces).
    pub rules: &'a tsmodel::RuleBase,
    /// C (with `rule_c`, the reference map of METHOD.md §3d, which the effective fault
    /// D_f⁺ (y − C x) is taken against).
    pub c: &'a DMatrix<f64>,
    /// Rule-dependent outputs `y = Σ_i μ_i(x) C_i x + D_f f` (METHOD.md §3d), one `C_i` per
    /// rule, weighted by the true premise at the plant's state and the known input; `None`:
    /// `y = C x + D_f f`.
    pub rule_c: Option<&'a [DMatrix<f64>]>,
    /// D_f.
    pub df: &'a DMatrix<f64>,
    /// The runtime (its law decides FTC / no FTC / open loop).
    pub runtime: ObserverController,
    /// The scenario.
    pub scenario: &'a CompiledScenario,
    /// Apply the faults (false: the fault-free twin run).
    pub with_faults: bool,
}

struct LoopSystem<'a, P: Plant, M: PremiseMap> {
    setup: LoopSetup<'a, P, M>,
    held: Vec<Option<f64>>,
    df_pinv: DMatrix<f64>,
    f_eff: Vec<f64>,
    n: usize,
    y: Vec<f64>,
    f: Vec<f64>,
    u_ext: Vec<f64>,
    d: Vec<f64>,
    u_tot: Vec<f64>,
    row_len: usize,
    /// (t, probe) of the signal values held in `u_ext`, `d`, `f`.
    signals_at: Option<(f64, f64)>,
    /// Largest magnitude a state component may reach (see [`DIVERGENCE_LIMIT`]).
    limit: f64,
    /// The true weights the rule-dependent outputs take (`LoopSetup::rule_c`).
    mu_out: Vec<f64>,
}

impl<P: Plant, M: PremiseMap> LoopSystem<'_, P, M> {
    fn signals(&mut self, t: f64, probe: f64) {
        // RK4's two midpoint stages share (t, probe), and its last stage and the next sample
        // share t: away from switch times and noise the probe side cannot matter, so the
        // signals are evaluated once per distinct time.
        if let Some((at, side)) = self.signals_at {
            let sc = self.setup.scenario;
            if at == t && (side == probe || !(sc.is_switch(t) || sc.is_rough_at(t))) {
                return;
            }
        }
        self.signals_at = Some((t, probe));
        let sc = self.setup.scenario;
        for (v, s) in self.u_ext.iter_mut().zip(&sc.known) {
            *v = s.value_probe(t, probe);
        }
        for (v, s) in self.d.iter_mut().zip(&sc.dist) {
            *v = s.value_probe(t, probe);
        }
        for (v, s) in self.f.iter_mut().zip(&sc.faults) {
            *v = if self.setup.with_faults {
                s.value_probe(t, probe)
            } else {
                0.0
            };
        }
    }

    fn output(&mut self, x: &[f64], probe: f64) {
        // y = C x + D_f f, column by column (nalgebra stores column-major)
        let p = self.y.len();
        self.y.iter_mut().for_each(|v| *v = 0.0);
        match self.setup.rule_c {
            None => {
                for (col, &v) in self.setup.c.as_slice().chunks_exact(p).zip(&x[..self.n]) {
                    for (yi, ci) in self.y.iter_mut().zip(col) {
                        *yi += ci * v;
                    }
                }
            }
            Some(maps) => {
                // y = Σ_i μ_i(x) C_i x + D_f f (§3d), the true weights at the plant's state and
                // the known input (the certificate holds for any output weights, §6b); where no
                // rule fires the reading is NaN, as the T–S plant's derivative is, and the run
                // ends as diverged
                if weights_of(
                    self.setup.premise,
                    self.setup.rules,
                    (&x[..self.n], &self.u_ext),
                    None,
                    &mut self.mu_out,
                )
                .is_err()
                {
                    self.mu_out.iter_mut().for_each(|w| *w = f64::NAN);
                }
                for (ci, &w) in maps.iter().zip(&self.mu_out) {
                    for (col, &v) in ci.as_slice().chunks_exact(p).zip(&x[..self.n]) {
                        for (yi, c) in self.y.iter_mut().zip(col) {
                            *yi += w * c * v;
                        }
                    }
                }
            }
        }
        // + D_f f, after the state's columns (the one-C sum keeps its order)
        for (col, &v) in self.setup.df.as_slice().chunks_exact(p).zip(&self.f) {
            for (yi, ci) in self.y.iter_mut().zip(col) {
                *yi += ci * v;
            }
        }
        if self.setup.with_faults {
            for (st, held) in self.setup.scenario.spec.stuck.iter().zip(&self.held) {
                if let Some(v) = held {
                    if probe >= st.from && probe < st.to {
                        self.y[st.sensor - 1] = *v;
                    }
                }
            }
        }
    }

    /// Stores the reading of every stuck sensor whose onset has been reached at `t`.
    fn capture_stuck(&mut self, t: f64, w: &[f64]) {
        if !self.setup.with_faults {
            return;
        }
        let stuck = &self.setup.scenario.spec.stuck;
        let onsets: Vec<usize> = (0..stuck.len())
            .filter(|&k| self.held[k].is_none() && stuck[k].from <= t + 1e-12)
            .collect();
        if onsets.is_empty() {
            return;
        }
        // the reading just before the onset (no sensor is stuck yet at probe t − 1)
        self.signals(t, t);
        self.output(&w[..self.n], t - 1.0);
        for k in onsets {
            let sensor = self.setup.scenario.spec.stuck[k].sensor - 1;
            self.held[k] = Some(self.y[sensor]);
        }
    }

    /// The fault as the observer must see it, D_f⁺ (y − C x) (additive and stuck-at alike).
    fn effective_fault(&mut self, x: &[f64]) {
        let c = self.setup.c;
        for k in 0..self.f_eff.len() {
            self.f_eff[k] = (0..self.y.len())
                .map(|i| {
                    self.df_pinv[(k, i)]
                        * (self.y[i] - (0..self.n).map(|j| c[(i, j)] * x[j]).sum::<f64>())
                })
                .sum();
        }
    }
}

impl<P: Plant, M: PremiseMap> System for LoopSystem<'_, P, M> {
    fn state_len(&self) -> usize {
        self.n + self.setup.runtime.state_len()
    }

    fn rhs(&mut self, t: f64, probe: f64, w: &[f64], dw: &mut [f64]) -> Result<(), SimError> {
        if let Some(k) = w
            .iter()
            .position(|v| !v.is_finite() || v.abs() > self.limit)
        {
            let which = if k < self.n {
                format!("plant state {}", k + 1)
            } else {
                format!("observer state {}", k - self.n + 1)
            };
            return Err(SimError::Diverged {
                t,
                what: format!("{which} = {:.3e}, limit {:.1e}", w[k], self.limit),
            });
        }
        self.signals(t, probe);
        let (x, z) = w.split_at(self.n);
        self.output(x, probe);
        let (dx, dz) = dw.split_at_mut(self.n);
        self.setup
            .runtime
            .evaluate(self.setup.premise, z, &self.y, &self.u_ext, dz)?;
        for (i, v) in self.u_tot.iter_mut().enumerate() {
            *v = self.u_ext[i] + self.setup.runtime.u()[i];
        }
        self.setup.plant.derivative(x, &self.u_tot, &self.d, dx);
        Ok(())
    }
}

/// Appends the trace row at `(t, w)`: the caller has just evaluated the right-hand side there,
/// so the runtime's outputs and the loop's signals belong to this point.
fn sample<P: Plant, M: PremiseMap>(
    sys: &mut LoopSystem<'_, P, M>,
    t: f64,
    w: &[f64],
    row: &mut Vec<f64>,
) {
    let n = sys.n;
    let rt = &sys.setup.runtime;
    row.push(t);
    row.extend_from_slice(&w[..n]);
    row.extend_from_slice(&rt.xhat()[..n]);
    sys.effective_fault(&w[..n]);
    let rt = &sys.setup.runtime;
    row.extend_from_slice(&sys.f_eff);
    row.extend_from_slice(rt.fhat());
    row.extend_from_slice(rt.u());
    row.extend_from_slice(&sys.u_ext);
    row.extend_from_slice(&sys.d);
    let xi_true = sys.setup.premise.premise(&w[..n], &sys.u_tot);
    let r = rt.mu().len();
    let start = row.len();
    row.resize(start + r, 0.0);
    // one premise: its weights from the value just computed (the premise costs transcendental
    // functions, and a dense trace samples 20 000 times)
    if weights_of(
        sys.setup.premise,
        sys.setup.rules,
        (&w[..n], &sys.u_tot),
        Some(xi_true),
        &mut row[start..],
    )
    .is_err()
    {
        row[start..].iter_mut().for_each(|v| *v = f64::NAN);
    }
    row.extend_from_slice(rt.mu());
    let xi_est = sys.setup.premise.premise(&rt.xhat()[..n], &sys.u_tot);
    row.push(xi_true);
    row.push(xi_est);
    let (z_true, count) = extra_premises(sys.setup.premise, &w[..n], &sys.u_tot);
    let (z_est, _) = extra_premises(sys.setup.premise, &rt.xhat()[..n], &sys.u_tot);
    for k in 1..count {
        row.push(z_true[k]);
        row.push(z_est[k]);
    }
}

/// Runs one closed loop over the scenario and returns the sampled trace.
pub fn simulate<P: Plant, M: PremiseMap>(
    setup: LoopSetup<'_, P, M>,
    integrator: Integrator,
    columns: Vec<String>,
) -> Result<Trace, SimError> {
    let n = setup.plant.n();
    let (p, s) = setup.df.shape();
    let m = setup.scenario.known.len();
    let nd = setup.scenario.dist.len();
    let ne = setup.runtime.state_len();
    let scenario = setup.scenario;
    let rt = &setup.runtime;
    if rt.n() != n || rt.p() != p || rt.m() != m || setup.c.shape() != (p, n) {
        return Err(SimError::Design(format!(
            "the runtime is for n = {}, p = {}, m = {}; the plant has n = {n}, C is {}×{}, D_f has p = {p} rows, the scenario has m = {m} inputs",
            rt.n(),
            rt.p(),
            rt.m(),
            setup.c.nrows(),
            setup.c.ncols()
        )));
    }
    scenario.check_sensors(p)?;
    let premises = setup.premise.premise_count();
    if premises != setup.rules.premises() {
        return Err(SimError::Design(format!(
            "the premise map gives {premises} premises, the rule base has {}",
            setup.rules.premises()
        )));
    }
    // premises 2 … p get their own columns after `premise true`/`premise est`
    let mut columns = columns;
    for k in 2..=premises {
        for side in ["true", "est"] {
            columns.push(format!("premise {k} {side}"));
        }
    }
    let df_pinv = tsmodel::linalg::pseudo_inverse(setup.df)
        .ok_or_else(|| SimError::Design("D_f has no pseudo-inverse".into()))?;
    let setup_rules = setup.rules.rules();
    if let Some(maps) = setup.rule_c {
        if maps.len() != setup_rules || maps.iter().any(|c| c.shape() != (p, n)) {
            return Err(SimError::Design(format!(
                "rule-dependent outputs: {} maps for {setup_rules} rules, each must be {p}×{n}",
                maps.len()
            )));
        }
    }
    let mut sys = LoopSystem {
        held: vec![None; scenario.spec.stuck.len()],
        df_pinv,
        f_eff: vec![0.0; s],
        setup,
        n,
        y: vec![0.0; p],
        f: vec![0.0; s],
        u_ext: vec![0.0; m],
        d: vec![0.0; nd],
        u_tot: vec![0.0; m],
        row_len: columns.len(),
        signals_at: None,
        mu_out: vec![0.0; setup_rules],
        limit: DIVERGENCE_LIMIT * scenario.spec.x0.iter().fold(1.0f64, |m, v| m.max(v.abs())),
    };
    let mut w = vec![0.0; n + ne];
    w[..n].copy_from_slice(&scenario.spec.x0);
    let mut sc = Scratch::new(n + ne);
    let mut stats = Stats::default();
    let duration = scenario.spec.duration;
    let period = match integrator {
        Integrator::Rk4 => scenario.spec.step,
        Integrator::Rk4Sampled { sample } | Integrator::Dp45 { sample, .. } => {
            sample.max(scenario.spec.step)
        }
    };
    let samples = (duration / period).round() as usize;
    let sample_time = |k: usize| (k as f64 * period).min(duration);
    let mut rows = Vec::with_capacity((samples + 1) * sys.row_len);
    // A signal may switch at t = 0 itself, so the first derivative is not re-used.
    sc.evaluate_first(&mut sys, 0.0, 0.0, &w, false, &mut stats)?;
    sample(&mut sys, 0.0, &w, &mut rows);
    let non_finite =
        |t: f64| SimError::Integration(format!("the state became non-finite by t = {t:.3} s"));
    let (mut interpolated, mut derivative) = (vec![0.0; n + ne], vec![0.0; n + ne]);
    let mut h_guess = 1e-3;
    let mut t = 0.0;
    let mut next = 1; // the next sample to write
    let mut switch_idx = 0;
    // The adaptive path integrates held noise hold by hold: its hold boundaries are
    // breakpoints like switch times. Noise in a fault signal is zero in the fault-free twin,
    // which then has no breakpoint there. The fixed-step paths keep their step grid (RK4 at
    // the scenario's step, signals probed at each step's midpoint).
    let adaptive = matches!(integrator, Integrator::Dp45 { .. });
    let holds: Vec<HoldGrid> = if adaptive {
        scenario
            .holds
            .iter()
            .filter(|g| sys.setup.with_faults || !g.fault)
            .copied()
            .collect()
    } else {
        Vec::new()
    };
    let step = scenario.spec.step;
    // One smooth segment per pass, from t to the next switch time, hold boundary or the end.
    while next <= samples {
        while switch_idx < scenario.switches.len() && scenario.switches[switch_idx] <= t + 1e-12 {
            switch_idx += 1;
        }
        sys.capture_stuck(t, &w);
        let switch_end = scenario
            .switches
            .get(switch_idx)
            .map_or(duration, |&sw| sw.min(duration));
        let (seg_end, rough) = if adaptive {
            let hold_end = holds
                .iter()
                .filter_map(|g| g.next_after(t))
                .fold(f64::INFINITY, f64::min);
            (switch_end.min(hold_end), hold_end.is_finite())
        } else {
            (switch_end, scenario.is_rough(t, switch_end))
        };
        if rough || scenario.is_switch(t) {
            // the stored F(t, w) was evaluated from the other side of t (a hold boundary or a
            // switch time)
            sc.invalidate_first();
        }
        // Inside one hold the signals are smooth, so DP45 may integrate it; a hold no longer
        // than the scenario's step is one RK4 step instead (4 evaluations, where a DP45 step
        // takes 7 once the first stage cannot be re-used, at the fixed-step path's accuracy).
        let one_rk4_step = rough && seg_end - t <= step * (1.0 + 1e-9);
        match integrator {
            Integrator::Dp45 { rtol, atol, .. } if !one_rk4_step => {
                // Samples inside the segment come from the dense output; one at its end is
                // taken below, from the exact state.
                let mut extra_rhs = 0;
                dp45_segment(
                    &mut sys,
                    t,
                    seg_end,
                    rtol,
                    atol,
                    &mut h_guess,
                    &mut w,
                    &mut sc,
                    &mut stats,
                    &mut |sys, step| {
                        while next <= samples
                            && sample_time(next) <= step.t1()
                            && sample_time(next) < seg_end - 1e-12
                        {
                            let ts = sample_time(next);
                            step.at(ts, &mut interpolated);
                            if interpolated.iter().any(|v| !v.is_finite()) {
                                return Err(non_finite(ts));
                            }
                            sys.rhs(ts, ts, &interpolated, &mut derivative)?;
                            extra_rhs += 1;
                            sample(sys, ts, &interpolated, &mut rows);
                            next += 1;
                        }
                        Ok(())
                    },
                )?;
                stats.rhs_evaluations += extra_rhs;
            }
            _ => {
                // Fixed steps stop at every sample time inside the segment.
                while t < seg_end - 1e-12 {
                    let stop = if next <= samples {
                        sample_time(next).min(seg_end)
                    } else {
                        seg_end
                    };
                    rk4_segment(&mut sys, t, stop, step, &mut w, &mut sc, &mut stats)?;
                    t = stop;
                    if next <= samples && stop < seg_end - 1e-12 {
                        if w.iter().any(|v| !v.is_finite()) {
                            return Err(non_finite(t));
                        }
                        // not a switch time, so the next step re-uses this evaluation, unless
                        // noise is on (held noise jumps between the two probes)
                        sc.evaluate_first(&mut sys, t, t, &w, !rough, &mut stats)?;
                        sample(&mut sys, t, &w, &mut rows);
                        next += 1;
                    }
                }
            }
        }
        t = seg_end;
        if w.iter().any(|v| !v.is_finite()) {
            return Err(non_finite(t));
        }
        if next <= samples && (sample_time(next) - t).abs() < 1e-12 {
            // The value as written at t (probe t); re-used by the next step unless t is a switch.
            sc.evaluate_first(&mut sys, t, t, &w, !scenario.is_switch(t), &mut stats)?;
            sample(&mut sys, t, &w, &mut rows);
            next += 1;
        }
        if t >= duration - 1e-12 {
            break;
        }
    }
    Ok(Trace {
        columns,
        data: rows,
        stats,
    })
}
