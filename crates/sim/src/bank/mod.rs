//! The observer bank as an ECU runs it (METHOD.md §10, §10a): every hypothesis' observer stepped
//! on the same `y` and `u` each sample, the residual filters, the isolation logic (alarms with
//! hysteresis, debounce, minimum dwell time between switches) and the selected hypothesis'
//! estimate as output. Built once from plain matrices (no solver); [`ObserverBank::step`]
//! allocates nothing and does no I/O.
//!
//! Per sample `t` (sample time `dt`, `y(t)`, `u(t)` held over the sample):
//! 1. `x̂_k = z_k + H_k y` for every k; residual `r_k = U_k (y − C x̂_k,x)`;
//! 2. `r̄_k ← r̄_k + (1 − e^{−dt/τ_f}) (r_k − r̄_k)` (first-order low-pass of the vector; the
//!    norm is taken after filtering, so zero-mean noise averages out); `ρ_k = ‖r̄_k‖`;
//!    with the variance test also `q_k ← q_k + (1 − e^{−dt/τ_f}) (‖r_k‖² − q_k)` and the spread
//!    `σ_k = √max(0, q_k − ρ_k²)` (the filter's second moment minus its squared mean: ≥ 0 with
//!    exact arithmetic, since the kernel is positive with mass ≤ 1);
//! 3. the excitation `e ← e + (1 − e^{−dt/τ_e}) (e_raw − e)` and the thresholds
//!    `τ_k(t) = a_k + b_k e` (see [`Excitation`]; `b_k = 0`: fixed thresholds);
//! 4. alarms, candidate, decision (see [`ObserverBank`]);
//! 5. `z_k` advanced to `t + dt` by one RK4 step of `ż = Σ_j μ̂_j (T M_j z + T B̄_j u + T N_j y)`,
//!    the weights `μ̂` from each observer's own estimate (unmeasured premises).

mod controller;

use crate::SimError;
pub use controller::{BankController, BankLaw, ResidualStatistics};
use nalgebra::DMatrix;
use tsmodel::{CompiledRules, PremiseMap, RuleBase};

/// One hypothesis' designed matrices as plain data (from `synth::bank::HypothesisDesign`).
#[derive(Clone, Copy, Debug)]
pub struct BankMember<'a> {
    /// `S_k`: the sensors (0-based) this hypothesis says may be faulty; empty = no fault.
    pub sensors: &'a [usize],
    /// T = E⁻¹ ((n+s) × (n+s)).
    pub t: &'a DMatrix<f64>,
    /// M_j per rule.
    pub m: &'a [DMatrix<f64>],
    /// B̄_j per rule.
    pub b_bar: &'a [DMatrix<f64>],
    /// N_j per rule ((n+s) × p).
    pub n: &'a [DMatrix<f64>],
    /// H ((n+s) × p).
    pub h: &'a DMatrix<f64>,
    /// U_k (q × p), `U_k D_f,k = 0`.
    pub u: &'a DMatrix<f64>,
}

/// The excitation signal of the adaptive thresholds (METHOD.md §10a; Frank 1990, Ding 2008 on
/// threshold computation: the model-mismatch part of a residual is bounded by a gain times the size of the
/// excitation, so a threshold that grows with the excitation can sit lower when the plant is
/// quiet). Raw value per sample
/// `e_raw = |median_{i ∈ sensors} y_i| + Σ_i input_weights_i |u_i|`, filtered by
/// `1/(τ_e s + 1)` (exact discretisation, as the residuals). The median of three or more
/// sensors that measure the same quantity lies between healthy readings whenever at most one
/// of them is faulty (a single fault moves at most one order statistic past the middle), so
/// a faulty sensor cannot raise the excitation beyond what the healthy ones read.
#[derive(Clone, Debug, PartialEq)]
pub struct Excitation {
    /// Sensors (0-based) whose median magnitude enters `e_raw` (empty: none).
    pub sensors: Vec<usize>,
    /// Weight of each input's magnitude |u_i| (one per input, ≥ 0).
    pub input_weights: Vec<f64>,
    /// Time constant τ_e (s) of the excitation filter.
    pub tau: f64,
}

/// The isolation logic's parameters (METHOD.md §10a).
#[derive(Clone, Debug, PartialEq)]
pub struct LogicParams {
    /// Threshold τ_k of each filtered residual ρ_k; with an excitation, its floor a_k:
    /// `τ_k(t) = a_k + b_k e(t)`.
    pub thresholds: Vec<f64>,
    /// Slopes b_k ≥ 0 of the adaptive thresholds, one per hypothesis; empty = all 0 (fixed
    /// thresholds, the behaviour without an excitation).
    pub slopes: Vec<f64>,
    /// The excitation e(t) (needed when some slope is non-zero).
    pub excitation: Option<Excitation>,
    /// Thresholds ν_k of the spreads σ_k (the variance test: a zero-mean noise fault that the
    /// mean filter averages out still raises the residual's second moment); empty = no
    /// variance test. Alarm k is raised by either test (each with the hysteresis).
    pub variance_thresholds: Vec<f64>,
    /// Confirmation time (s): the no-fault hypothesis becomes the decision again only after
    /// every alarm has been clear for this long (0: as without it, the no-fault alarm clear and
    /// the debounce). A fault that passes through zero clears the alarms for a moment; without
    /// a confirmation the decision returns to "no fault" and the dwell time then blocks the
    /// re-isolation.
    pub confirm: f64,
    /// Hysteresis: an alarm raised at `ρ_k > τ_k` is cleared only when `ρ_k < release · τ_k`
    /// (0 < release ≤ 1).
    pub release: f64,
    /// Debounce T_d (s): a candidate must stay the same for this long before it is adopted.
    pub debounce: f64,
    /// Minimum dwell time (s) between two switches of the decision (Hespanha–Morse, from
    /// `synth::bank::dwell_time`); the first switch is free.
    pub dwell: f64,
    /// Time constant τ_f (s) of the residual filters.
    pub filter_tau: f64,
    /// No alarm and no decision before this time (s): the observers' initial errors decay.
    pub warmup: f64,
}

#[derive(Clone, Debug)]
struct Member {
    ne: usize,
    /// T = E⁻¹.
    t: DMatrix<f64>,
    /// Per rule `T M_j`, `T B̄_j`, `T N_j` (column-major).
    tm: Vec<DMatrix<f64>>,
    tb: Vec<DMatrix<f64>>,
    tn: Vec<DMatrix<f64>>,
    h: DMatrix<f64>,
    u: DMatrix<f64>,
    z: Vec<f64>,
    xhat: Vec<f64>,
    /// Raw residual `U_k (y − C x̂)` and its filtered value.
    r: Vec<f64>,
    rf: Vec<f64>,
    rho: f64,
    /// The current threshold τ_k(t).
    tau: f64,
    /// Filtered ‖r‖², the spread σ_k, and the two tests' alarms (`alarm` = either).
    rq: f64,
    sigma: f64,
    mean_alarm: bool,
    var_alarm: bool,
    alarm: bool,
    /// The x̂-form of rule-dependent outputs (METHOD.md §3d), when the member has them.
    ro: Option<MemberRo>,
}

/// Per rule `T Ã_j`, `T K_j`, `T K_j D_f`, and the projected `C̃_l`, `D̃_l`.
#[derive(Clone, Debug)]
struct MemberRo {
    ta: Vec<DMatrix<f64>>,
    tk: Vec<DMatrix<f64>>,
    tkdf: Vec<DMatrix<f64>>,
    c: Vec<DMatrix<f64>>,
    d: Vec<DMatrix<f64>>,
}

/// One hypothesis' matrices for rule-dependent outputs (METHOD.md §3d; from
/// `synth::observer::ObserverOutputs` and the observer's `K_j`): the observer then runs as
/// `E ż = Σ_j μ̂_j [Ã_j x̂ + B̄_j u + K_j (y − ŷ) − K_j D_f f̂]`,
/// `ŷ = Σ_l μ̂_l (C̃_l x̂_x + D̃_l u)`, and its residual is `U_k (y − ŷ)`.
#[derive(Clone, Copy, Debug)]
pub struct MemberOutputs<'a> {
    /// Ã_j per rule ((n+s) × (n+s)).
    pub a_tilde: &'a [DMatrix<f64>],
    /// K_j per rule ((n+s) × p).
    pub k: &'a [DMatrix<f64>],
    /// K_j D_f per rule ((n+s) × s).
    pub k_df: &'a [DMatrix<f64>],
    /// C̃_l per rule (p × n).
    pub c: &'a [DMatrix<f64>],
    /// D̃_l per rule (p × m).
    pub d: &'a [DMatrix<f64>],
}

/// The runtime bank and its decision state machine.
///
/// * Alarm `a_k` (with hysteresis): raised when `ρ_k > τ_k`, cleared when `ρ_k < release · τ_k`.
/// * Hypothesis k is *consistent* when `a_k` is clear and every hypothesis j whose set does not
///   contain `S_k` has its alarm raised (a fault in `S_k` is seen by every observer that uses a
///   sensor of `S_k`). For distinct sets at most one hypothesis is consistent (if `S_k ⊄ S_j`,
///   k needs `a_j` raised and j needs it clear, or the converse); the *candidate* is that one,
///   or none.
/// * The decision switches to the candidate when it has been the candidate for `debounce` and
///   the last switch is more than `dwell` ago; to the no-fault hypothesis only when, besides,
///   every alarm has been clear for `confirm`. Without a candidate the decision is kept.
/// * `detected` = the alarm of the no-fault hypothesis (if the bank has one).
#[derive(Clone, Debug)]
pub struct ObserverBank {
    rules: CompiledRules,
    n: usize,
    p: usize,
    c: DMatrix<f64>,
    /// ŷ and y − ŷ scratch (p).
    yhat: Vec<f64>,
    ey: Vec<f64>,
    members: Vec<Member>,
    /// `needs_alarm[k * K + j]`: hypothesis k is consistent only with `a_j` raised (`S_k ⊄ S_j`).
    needs_alarm: Vec<bool>,
    reference: Option<usize>,
    params: LogicParams,
    // RK4 scratch, sized for the largest member.
    k1: Vec<f64>,
    k2: Vec<f64>,
    k3: Vec<f64>,
    k4: Vec<f64>,
    ztmp: Vec<f64>,
    xtmp: Vec<f64>,
    mu: Vec<f64>,
    /// Median scratch (the excitation's sensors) and the filtered excitation e(t).
    med: Vec<f64>,
    excitation: f64,
    /// Start of the current stretch of all alarms clear (+∞ while one is raised).
    clear_since: f64,
    time: f64,
    decision: usize,
    candidate: Option<usize>,
    candidate_since: f64,
    last_switch: f64,
    switches: usize,
}

fn shape(what: String, m: &DMatrix<f64>, rows: usize, cols: usize) -> Result<(), SimError> {
    if m.shape() != (rows, cols) {
        Err(SimError::Design(format!(
            "{what} is {}×{}, expected {rows}×{cols}",
            m.nrows(),
            m.ncols()
        )))
    } else if m.iter().any(|v| !v.is_finite()) {
        Err(SimError::Design(format!(
            "{what} holds a non-finite number"
        )))
    } else {
        Ok(())
    }
}

impl ObserverBank {
    /// Builds the bank. `c` (p × n) is the output matrix. Every shape is checked (a design may
    /// come from a file): per member `T` ne×ne with ne > n, `M_j` ne×ne, `B̄_j` ne×m, `N_j` ne×p,
    /// `H` ne×p, `U` q×p with q ≥ 1, one matrix per rule; sensor indices below p; one threshold
    /// per member, positive; `0 < release ≤ 1`; `debounce, dwell, warmup ≥ 0`, `filter_tau > 0`.
    /// The decision starts at the no-fault hypothesis (empty set) if there is one, else the first.
    pub fn new(
        members: &[BankMember<'_>],
        c: &DMatrix<f64>,
        rules: &RuleBase,
        m_inputs: usize,
        params: LogicParams,
    ) -> Result<Self, SimError> {
        let (p, n) = c.shape();
        let r = rules.rules();
        if members.is_empty() || p == 0 || n == 0 || m_inputs == 0 {
            return Err(SimError::Design(format!(
                "a bank needs members, p ≥ 1, n ≥ 1, m ≥ 1 (got {} members, C {p}×{n}, m = {m_inputs})",
                members.len()
            )));
        }
        shape("C".into(), c, p, n)?;
        if params.thresholds.len() != members.len() {
            return Err(SimError::Design(format!(
                "{} thresholds for {} hypotheses",
                params.thresholds.len(),
                members.len()
            )));
        }
        if let Some((k, t)) = params
            .thresholds
            .iter()
            .enumerate()
            .find(|(_, t)| !(t.is_finite() && **t > 0.0))
        {
            return Err(SimError::Design(format!(
                "threshold of hypothesis {} is {t}, must be finite and > 0",
                k + 1
            )));
        }
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if !(params.variance_thresholds.is_empty()
            || params.variance_thresholds.len() == members.len())
            || !params
                .variance_thresholds
                .iter()
                .all(|v| v.is_finite() && *v > 0.0)
        {
            return Err(SimError::Design(format!(
                "{} variance thresholds for {} hypotheses (none, or one > 0 each)",
                params.variance_thresholds.len(),
                members.len()
            )));
        }
        if !(params.slopes.is_empty() || params.slopes.len() == members.len())
            || !params.slopes.iter().all(|b| ok(*b))
        {
            return Err(SimError::Design(format!(
                "{} threshold slopes for {} hypotheses (none, or one ≥ 0 each)",
                params.slopes.len(),
                members.len()
            )));
        }
        match &params.excitation {
            Some(e) => {
                if e.input_weights.len() != m_inputs
                    || !e.input_weights.iter().all(|w| ok(*w))
                    || e.sensors.iter().any(|&s| s >= p)
                    || !(e.tau.is_finite() && e.tau > 0.0)
                {
                    return Err(SimError::Design(format!(
                        "excitation: {} input weights for m = {m_inputs} (each ≥ 0), sensors {:?} below p = {p}, τ_e {} > 0",
                        e.input_weights.len(),
                        e.sensors,
                        e.tau
                    )));
                }
            }
            None => {
                if params.slopes.iter().any(|b| *b != 0.0) {
                    return Err(SimError::Design(
                        "threshold slopes without an excitation".into(),
                    ));
                }
            }
        }
        let in_range = params.release > 0.0
            && params.release <= 1.0
            && ok(params.confirm)
            && ok(params.debounce)
            && ok(params.dwell)
            && ok(params.warmup)
            && params.filter_tau.is_finite()
            && params.filter_tau > 0.0;
        if !in_range {
            return Err(SimError::Design(format!(
                "logic parameters out of range: release {} (0, 1], debounce {}, dwell {}, warmup {}, confirm {} ≥ 0, filter τ {} > 0",
                params.release, params.debounce, params.dwell, params.warmup, params.confirm, params.filter_tau
            )));
        }
        let mut built = Vec::with_capacity(members.len());
        for (k, mb) in members.iter().enumerate() {
            let name = |w: &str| format!("hypothesis {}: {w}", k + 1);
            let ne = mb.t.nrows();
            if ne <= n {
                return Err(SimError::Design(name(&format!(
                    "observer T is {ne}×{}, needs more than n = {n} rows",
                    mb.t.ncols()
                ))));
            }
            for (what, len) in [
                ("M", mb.m.len()),
                ("Bbar", mb.b_bar.len()),
                ("N", mb.n.len()),
            ] {
                if len != r {
                    return Err(SimError::Design(name(&format!(
                        "{len} matrices {what} for {r} rules"
                    ))));
                }
            }
            if let Some(&j) = mb.sensors.iter().find(|&&j| j >= p) {
                return Err(SimError::Design(name(&format!(
                    "sensor {} out of range (p = {p})",
                    j + 1
                ))));
            }
            shape(name("T"), mb.t, ne, ne)?;
            shape(name("H"), mb.h, ne, p)?;
            if mb.u.nrows() == 0 {
                return Err(SimError::Design(name("U has no rows (no healthy sensor)")));
            }
            shape(name("U"), mb.u, mb.u.nrows(), p)?;
            for j in 0..r {
                shape(name(&format!("M_{}", j + 1)), &mb.m[j], ne, ne)?;
                shape(name(&format!("Bbar_{}", j + 1)), &mb.b_bar[j], ne, m_inputs)?;
                shape(name(&format!("N_{}", j + 1)), &mb.n[j], ne, p)?;
            }
            let q = mb.u.nrows();
            built.push(Member {
                ne,
                t: mb.t.clone(),
                tm: mb.m.iter().map(|x| mb.t * x).collect(),
                tb: mb.b_bar.iter().map(|x| mb.t * x).collect(),
                tn: mb.n.iter().map(|x| mb.t * x).collect(),
                h: mb.h.clone(),
                u: mb.u.clone(),
                z: vec![0.0; ne],
                xhat: vec![0.0; ne],
                r: vec![0.0; q],
                rf: vec![0.0; q],
                rho: 0.0,
                tau: params.thresholds[k],
                rq: 0.0,
                sigma: 0.0,
                mean_alarm: false,
                var_alarm: false,
                alarm: false,
                ro: None,
            });
        }
        let kk = members.len();
        let mut needs_alarm = vec![false; kk * kk];
        for (k, mk) in members.iter().enumerate() {
            for (j, mj) in members.iter().enumerate() {
                needs_alarm[k * kk + j] = !mk.sensors.iter().all(|s| mj.sensors.contains(s));
            }
        }
        let reference = members.iter().position(|m| m.sensors.is_empty());
        let ne_max = built.iter().map(|m| m.ne).max().unwrap_or(0);
        let n_med = params.excitation.as_ref().map_or(0, |e| e.sensors.len());
        Ok(Self {
            rules: CompiledRules::new(rules),
            n,
            p,
            c: c.clone(),
            yhat: vec![0.0; p],
            ey: vec![0.0; p],
            members: built,
            needs_alarm,
            reference,
            params,
            k1: vec![0.0; ne_max],
            k2: vec![0.0; ne_max],
            k3: vec![0.0; ne_max],
            k4: vec![0.0; ne_max],
            ztmp: vec![0.0; ne_max],
            xtmp: vec![0.0; ne_max],
            mu: vec![0.0; r],
            med: vec![0.0; n_med],
            excitation: 0.0,
            clear_since: f64::INFINITY,
            time: 0.0,
            decision: reference.unwrap_or(0),
            candidate: None,
            candidate_since: 0.0,
            last_switch: f64::NEG_INFINITY,
            switches: 0,
        })
    }

    /// Gives the members rule-dependent outputs (METHOD.md §3d), one entry per member in
    /// the order of [`ObserverBank::new`], every shape checked.
    pub fn with_rule_outputs(mut self, outputs: &[MemberOutputs<'_>]) -> Result<Self, SimError> {
        let r = self.mu.len();
        let (n, p) = (self.n, self.p);
        if outputs.len() != self.members.len() {
            return Err(SimError::Design(format!(
                "{} output sets for {} hypotheses",
                outputs.len(),
                self.members.len()
            )));
        }
        for (k, (m, o)) in self.members.iter_mut().zip(outputs).enumerate() {
            let name = |w: &str| format!("hypothesis {}: {w}", k + 1);
            let (ne, mi) = (m.ne, m.tb[0].ncols());
            for (what, len) in [
                ("A~", o.a_tilde.len()),
                ("K", o.k.len()),
                ("K_Df", o.k_df.len()),
                ("C~", o.c.len()),
                ("D~", o.d.len()),
            ] {
                if len != r {
                    return Err(SimError::Design(name(&format!(
                        "{len} matrices {what} for {r} rules"
                    ))));
                }
            }
            for j in 0..r {
                shape(name(&format!("A~_{}", j + 1)), &o.a_tilde[j], ne, ne)?;
                shape(name(&format!("K_{}", j + 1)), &o.k[j], ne, p)?;
                shape(name(&format!("K_Df_{}", j + 1)), &o.k_df[j], ne, ne - n)?;
                shape(name(&format!("C~_{}", j + 1)), &o.c[j], p, n)?;
                shape(name(&format!("D~_{}", j + 1)), &o.d[j], p, mi)?;
            }
            let t = &m.t;
            m.ro = Some(MemberRo {
                ta: o.a_tilde.iter().map(|x| t * x).collect(),
                tk: o.k.iter().map(|x| t * x).collect(),
                tkdf: o.k_df.iter().map(|x| t * x).collect(),
                c: o.c.to_vec(),
                d: o.d.to_vec(),
            });
        }
        Ok(self)
    }

    /// Computes every estimate `x̂_k = z_k + H_k y` at the current sample without advancing
    /// anything, so a controller can read [`ObserverBank::estimate_of`] for the decided
    /// hypothesis before it chooses the input that [`ObserverBank::step`] then receives (the
    /// step recomputes the same values). No allocation.
    pub fn observe(&mut self, y: &[f64]) -> Result<(), SimError> {
        if y.len() != self.p {
            return Err(SimError::Runtime(format!(
                "observe needs y of length {}, got {}",
                self.p,
                y.len()
            )));
        }
        for m in self.members.iter_mut() {
            m.xhat.copy_from_slice(&m.z);
            mul_add(&m.h, 1.0, y, &mut m.xhat);
        }
        Ok(())
    }

    /// Sets observer k's state z_k (e.g. an initial guess); `z.len()` must be its n + s_k.
    pub fn set_state(&mut self, k: usize, z: &[f64]) -> Result<(), SimError> {
        let m = self
            .members
            .get_mut(k)
            .ok_or_else(|| SimError::Design(format!("no hypothesis {}", k + 1)))?;
        if z.len() != m.ne {
            return Err(SimError::Design(format!(
                "hypothesis {}: state of length {}, expected {}",
                k + 1,
                z.len(),
                m.ne
            )));
        }
        m.z.copy_from_slice(z);
        Ok(())
    }

    /// `out = Σ_j μ̂_j (T M_j z + T B̄_j u + T N_j y)` for member k, μ̂ from x̂ = z + H y.
    fn rhs(
        &mut self,
        k: usize,
        premise: &impl PremiseMap,
        which: Stage,
        y: &[f64],
        u: &[f64],
    ) -> Result<(), SimError> {
        let m = &self.members[k];
        let ne = m.ne;
        let z: &[f64] = match which {
            Stage::State => &m.z,
            Stage::Temp => &self.ztmp[..ne],
        };
        // x̂ = z + H y
        let xt = &mut self.xtmp[..ne];
        xt.copy_from_slice(z);
        mul_add(&m.h, 1.0, y, xt);
        let xi = premise.premise(&xt[..self.n], u);
        self.rules
            .weights_into(xi, &mut self.mu)
            .map_err(|e| SimError::Runtime(e.to_string()))?;
        let out: &mut [f64] = match which {
            Stage::State => &mut self.k1[..ne],
            Stage::Temp => &mut self.k4[..ne],
        };
        out.fill(0.0);
        match &m.ro {
            None => {
                for (j, &w) in self.mu.iter().enumerate() {
                    if w == 0.0 {
                        continue;
                    }
                    mul_add(&m.tm[j], w, z, out);
                    mul_add(&m.tb[j], w, u, out);
                    mul_add(&m.tn[j], w, y, out);
                }
            }
            Some(ro) => {
                // x̂-form (§3d): Σ_j μ̂_j T [Ã_j x̂ + B̄_j u + K_j (y − ŷ) − K_j D_f f̂]
                let n = self.n;
                self.ey.copy_from_slice(y);
                for (l, &w) in self.mu.iter().enumerate() {
                    if w != 0.0 {
                        mul_add(&ro.c[l], -w, &xt[..n], &mut self.ey);
                        mul_add(&ro.d[l], -w, u, &mut self.ey);
                    }
                }
                for (j, &w) in self.mu.iter().enumerate() {
                    if w == 0.0 {
                        continue;
                    }
                    mul_add(&ro.ta[j], w, xt, out);
                    mul_add(&m.tb[j], w, u, out);
                    mul_add(&ro.tk[j], w, &self.ey, out);
                    mul_add(&ro.tkdf[j], -w, &xt[n..], out);
                }
            }
        }
        Ok(())
    }

    /// One sample: reads `y` (p) and `u` (m, the total input applied over the sample), updates
    /// the estimates, residuals and decision at the current time, then advances every observer
    /// by `dt`. No allocation.
    pub fn step(
        &mut self,
        premise: &impl PremiseMap,
        y: &[f64],
        u: &[f64],
        dt: f64,
    ) -> Result<(), SimError> {
        if y.len() != self.p || !(dt.is_finite() && dt > 0.0) {
            return Err(SimError::Runtime(format!(
                "step needs y of length {} and dt > 0 (got {} and {dt})",
                self.p,
                y.len()
            )));
        }
        let alpha = 1.0 - (-dt / self.params.filter_tau).exp();
        let warm = self.time >= self.params.warmup;
        if let Some(ex) = &self.params.excitation {
            let mut raw = 0.0;
            if !ex.sensors.is_empty() {
                for (m, &s) in self.med.iter_mut().zip(&ex.sensors) {
                    *m = y[s];
                }
                // in place, no allocation (the stable sort would allocate)
                self.med.sort_unstable_by(f64::total_cmp);
                let h = self.med.len() / 2;
                let median = if self.med.len() % 2 == 1 {
                    self.med[h]
                } else {
                    0.5 * (self.med[h - 1] + self.med[h])
                };
                raw += median.abs();
            }
            for (w, ui) in ex.input_weights.iter().zip(u) {
                raw += w * ui.abs();
            }
            let a = 1.0 - (-dt / ex.tau).exp();
            self.excitation += a * (raw - self.excitation);
        }
        for k in 0..self.members.len() {
            let m = &mut self.members[k];
            m.xhat.copy_from_slice(&m.z);
            mul_add(&m.h, 1.0, y, &mut m.xhat);
            // ŷ = C x̂_x, or Σ_l μ̂_l (C̃_l x̂_x + D̃_l u) with rule-dependent outputs (§3d)
            self.yhat.fill(0.0);
            match &m.ro {
                None => mul_add(&self.c, 1.0, &m.xhat[..self.n], &mut self.yhat),
                Some(ro) => {
                    let xi = premise.premise(&m.xhat[..self.n], u);
                    self.rules
                        .weights_into(xi, &mut self.mu)
                        .map_err(|e| SimError::Runtime(e.to_string()))?;
                    for (l, &w) in self.mu.iter().enumerate() {
                        if w != 0.0 {
                            mul_add(&ro.c[l], w, &m.xhat[..self.n], &mut self.yhat);
                            mul_add(&ro.d[l], w, u, &mut self.yhat);
                        }
                    }
                }
            }
            // r = U (y − ŷ)
            m.r.fill(0.0);
            for (i, &yi) in y.iter().enumerate() {
                let e = yi - self.yhat[i];
                for (q, rq) in m.r.iter_mut().enumerate() {
                    *rq += m.u[(q, i)] * e;
                }
            }
            let (mut s, mut r2) = (0.0, 0.0);
            for (f, &r) in m.rf.iter_mut().zip(&m.r) {
                *f += alpha * (r - *f);
                s += *f * *f;
                r2 += r * r;
            }
            m.rho = s.sqrt();
            m.rq += alpha * (r2 - m.rq);
            m.sigma = (m.rq - s).max(0.0).sqrt();
            let slope = self.params.slopes.get(k).copied().unwrap_or(0.0);
            let tau = self.params.thresholds[k] + slope * self.excitation;
            m.tau = tau;
            let release = self.params.release;
            let hysteresis = |raised: bool, v: f64, th: f64| {
                warm && if raised { v >= release * th } else { v > th }
            };
            m.mean_alarm = hysteresis(m.mean_alarm, m.rho, tau);
            m.var_alarm = match self.params.variance_thresholds.get(k) {
                Some(&nu) => hysteresis(m.var_alarm, m.sigma, nu),
                None => false,
            };
            m.alarm = m.mean_alarm || m.var_alarm;
        }
        if self.members.iter().any(|m| m.alarm) || !warm {
            self.clear_since = f64::INFINITY;
        } else if self.clear_since == f64::INFINITY {
            self.clear_since = self.time;
        }
        self.decide(warm);
        for k in 0..self.members.len() {
            self.rk4(k, premise, y, u, dt)?;
        }
        self.time += dt;
        Ok(())
    }

    fn decide(&mut self, warm: bool) {
        let kk = self.members.len();
        let mut cand = None;
        if warm {
            for k in 0..kk {
                if self.members[k].alarm {
                    continue;
                }
                let consistent = (0..kk)
                    .all(|j| j == k || !self.needs_alarm[k * kk + j] || self.members[j].alarm);
                if consistent {
                    cand = Some(k);
                    break;
                }
            }
        }
        if cand != self.candidate {
            self.candidate = cand;
            self.candidate_since = self.time;
        }
        if let Some(k) = cand {
            // back to "no fault" only after every alarm has been clear for `confirm`
            // (confirm = 0 keeps the behaviour without it: the no-fault alarm alone)
            let confirmed = Some(k) != self.reference
                || self.params.confirm == 0.0
                || self.time - self.clear_since >= self.params.confirm;
            if k != self.decision
                && confirmed
                && self.time - self.candidate_since >= self.params.debounce
                && self.time - self.last_switch > self.params.dwell
            {
                self.decision = k;
                self.last_switch = self.time;
                self.switches += 1;
            }
        }
    }

    fn rk4(
        &mut self,
        k: usize,
        premise: &impl PremiseMap,
        y: &[f64],
        u: &[f64],
        dt: f64,
    ) -> Result<(), SimError> {
        let ne = self.members[k].ne;
        // k1 at z (into self.k1)
        self.rhs(k, premise, Stage::State, y, u)?;
        // k2 at z + dt/2 k1
        for i in 0..ne {
            self.ztmp[i] = self.members[k].z[i] + 0.5 * dt * self.k1[i];
        }
        self.rhs(k, premise, Stage::Temp, y, u)?;
        self.k2[..ne].copy_from_slice(&self.k4[..ne]);
        // k3 at z + dt/2 k2
        for i in 0..ne {
            self.ztmp[i] = self.members[k].z[i] + 0.5 * dt * self.k2[i];
        }
        self.rhs(k, premise, Stage::Temp, y, u)?;
        self.k3[..ne].copy_from_slice(&self.k4[..ne]);
        // k4 at z + dt k3
        for i in 0..ne {
            self.ztmp[i] = self.members[k].z[i] + dt * self.k3[i];
        }
        self.rhs(k, premise, Stage::Temp, y, u)?;
        let m = &mut self.members[k];
        for i in 0..ne {
            m.z[i] += dt / 6.0 * (self.k1[i] + 2.0 * self.k2[i] + 2.0 * self.k3[i] + self.k4[i]);
        }
        Ok(())
    }

    /// Number of hypotheses.
    pub fn len(&self) -> usize {
        self.members.len()
    }

    /// Whether the bank is empty (never, after [`ObserverBank::new`]).
    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    /// The current decision (index of the isolated hypothesis, or the no-fault one).
    pub fn decision(&self) -> usize {
        self.decision
    }

    /// The hypothesis currently consistent with the alarms (before debounce and dwell).
    pub fn candidate(&self) -> Option<usize> {
        self.candidate
    }

    /// The no-fault hypothesis' alarm: a fault is detected (not yet isolated).
    pub fn detected(&self) -> bool {
        self.reference.is_some_and(|r| self.members[r].alarm)
    }

    /// Index of the no-fault hypothesis, if the bank has one.
    pub fn reference(&self) -> Option<usize> {
        self.reference
    }

    /// Filtered residual ρ_k of the last sample.
    pub fn residual(&self, k: usize) -> f64 {
        self.members[k].rho
    }

    /// Spread σ_k of the last sample (the variance test's residual).
    pub fn spread(&self, k: usize) -> f64 {
        self.members[k].sigma
    }

    /// Threshold τ_k(t) = a_k + b_k e(t) of the last sample.
    pub fn threshold(&self, k: usize) -> f64 {
        self.members[k].tau
    }

    /// The filtered excitation e(t) of the last sample (0 without an excitation).
    pub fn excitation(&self) -> f64 {
        self.excitation
    }

    /// Alarm of hypothesis k.
    pub fn alarm(&self, k: usize) -> bool {
        self.members[k].alarm
    }

    /// The estimate `x̂_k = [x̂; f̂]` of hypothesis k at the last sample.
    pub fn estimate_of(&self, k: usize) -> &[f64] {
        &self.members[k].xhat
    }

    /// The state estimate x̂ (n) of the decided hypothesis at the last sample: what the FTC law
    /// uses. Every observer runs all the time, so a switch changes only which one is read.
    pub fn estimate(&self) -> &[f64] {
        &self.members[self.decision].xhat[..self.n]
    }

    /// Time (s) of the next sample.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Number of switches of the decision so far.
    pub fn switches(&self) -> usize {
        self.switches
    }

    /// Time of the last switch (−∞ before the first).
    pub fn last_switch(&self) -> f64 {
        self.last_switch
    }

    /// The logic's parameters.
    pub fn params(&self) -> &LogicParams {
        &self.params
    }
}

#[derive(Clone, Copy)]
enum Stage {
    State,
    Temp,
}

/// `out += w · a · x` for a column-major dense matrix.
#[inline]
fn mul_add(a: &DMatrix<f64>, w: f64, x: &[f64], out: &mut [f64]) {
    let rows = a.nrows();
    for (col, &xc) in a.as_slice().chunks_exact(rows.max(1)).zip(x) {
        let s = w * xc;
        if s != 0.0 {
            for (o, v) in out.iter_mut().zip(col) {
                *o += s * v;
            }
        }
    }
}

/// Thresholds calibrated on fault-free runs (METHOD.md §10a): `τ_k = factor · max_runs peak_k`,
/// where `peaks[run][k]` is the largest ρ_k after the warm-up in that run. With N calibration
/// runs, the largest of N i.i.d. peaks is exceeded by a new run's peak with probability
/// ≤ 1/(N + 1) (order statistics) before the safety factor; the factor (> 1) buys margin for
/// runs unlike the calibration set. Errors on an empty set, ragged rows or a factor ≤ 1.
pub fn calibrate_thresholds(peaks: &[Vec<f64>], factor: f64) -> Result<Vec<f64>, SimError> {
    let k = peaks.first().map(|r| r.len()).unwrap_or(0);
    if peaks.is_empty() || k == 0 || peaks.iter().any(|r| r.len() != k) {
        return Err(SimError::Design(
            "calibration needs at least one run with one peak per hypothesis".into(),
        ));
    }
    if !(factor.is_finite() && factor > 1.0) {
        return Err(SimError::Design(format!(
            "safety factor {factor} must be finite and > 1"
        )));
    }
    let mut out = vec![0.0f64; k];
    for run in peaks {
        for (o, &v) in out.iter_mut().zip(run) {
            if !v.is_finite() {
                return Err(SimError::Design("a calibration peak is not finite".into()));
            }
            *o = o.max(v);
        }
    }
    Ok(out
        .into_iter()
        .map(|v| factor * v.max(f64::MIN_POSITIVE))
        .collect())
}

/// The smallest constant bias on each sensor that the bank isolates in steady state (METHOD.md
/// §10a): a bias b on sensor j settles at `g_kj |b|` in residual k (`gains[k][j]`, the DC gain
/// of `synth::bank::HypothesisDesign::fault_dc_gain`, noise-free), so every residual not blind
/// to j raises its alarm iff `|b| > max_{k: j ∉ S_k} τ_k / g_kj`. Noise and transients move the
/// real limit either way; faults above this size are isolated once the transient has passed.
/// `f64::INFINITY` when some residual that should see the fault has a zero gain.
pub fn steady_state_isolable_bias(
    sensors: &[&[usize]],
    gains: &[&[f64]],
    thresholds: &[f64],
) -> Vec<f64> {
    let p = gains.first().map(|g| g.len()).unwrap_or(0);
    (0..p)
        .map(|j| {
            sensors
                .iter()
                .zip(gains)
                .zip(thresholds)
                .filter(|((s, _), _)| !s.contains(&j))
                .map(|((_, g), &tau)| {
                    if g[j] > 0.0 {
                        tau / g[j]
                    } else {
                        f64::INFINITY
                    }
                })
                .fold(0.0, f64::max)
        })
        .collect()
}

/// The upper concave hull of points `(e, ρ)` (Andrew's monotone chain), sorted by e, ties in
/// e reduced to their largest ρ. Every line `a + b e` that lies on or above the hull's vertices
/// lies on or above every point (a point below the hull is below a chord between two
/// vertices), so a calibration needs to keep only these. Non-finite points are dropped.
pub fn upper_hull(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|(e, r)| e.is_finite() && r.is_finite())
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.total_cmp(&a.1)));
    pts.dedup_by(|later, first| later.0 == first.0);
    let mut hull: Vec<(f64, f64)> = Vec::new();
    for p in pts {
        while hull.len() >= 2 {
            let (o, a) = (hull[hull.len() - 2], hull[hull.len() - 1]);
            // drop `a` unless o → a → p turns right (strictly concave)
            let cross = (a.0 - o.0) * (p.1 - o.1) - (a.1 - o.1) * (p.0 - o.0);
            if cross >= 0.0 {
                hull.pop();
            } else {
                break;
            }
        }
        hull.push(p);
    }
    hull
}

/// An adaptive threshold `τ(t) = floor + slope · e(t)` (METHOD.md §10a).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveThreshold {
    /// a: the threshold at zero excitation.
    pub floor: f64,
    /// b ≥ 0: the growth per unit of excitation.
    pub slope: f64,
}

/// Calibrates one adaptive threshold on fault-free samples `(e, ρ)` of the excitation and the
/// filtered residual (METHOD.md §10a): the line of smallest value at the reference excitation
/// ē that covers every sample,
/// `min_{a, b ≥ 0} a + b ē  s.t.  a + b e_i ≥ ρ_i  ∀i`,
/// then multiplied by `factor` (> 1, the margin, as for fixed thresholds). The problem is a
/// scenario program (Campi & Garatti 2008) with two decision variables: a new i.i.d. fault-free
/// run violates the calibrated line (before the factor) with expected probability
/// ≤ 2/(N + 1) for N calibration runs, against 1/(N + 1) for the fixed threshold (one variable).
/// The bound takes ē as fixed in advance; a caller that uses the calibration runs' own mean
/// excitation (as `pipeline::esc` does) bends that assumption slightly.
/// `b = 0` is feasible (a = max ρ), so the answer is never above the fixed threshold at ē.
/// Solved exactly: `φ(b) = max(0, max_i (ρ_i − b e_i)) + b ē` is convex and piecewise linear,
/// its kinks at the slopes of the upper hull's edges and at `b = max ρ_i / e_i` (where a reaches
/// 0); φ is evaluated at b = 0 and at every kink.
/// Errors on no samples, negative excitations, a reference < 0 or a factor ≤ 1.
pub fn calibrate_adaptive_threshold(
    samples: &[(f64, f64)],
    reference: f64,
    factor: f64,
) -> Result<AdaptiveThreshold, SimError> {
    if !(factor.is_finite() && factor > 1.0) {
        return Err(SimError::Design(format!(
            "safety factor {factor} must be finite and > 1"
        )));
    }
    if !(reference.is_finite() && reference >= 0.0) {
        return Err(SimError::Design(format!(
            "reference excitation {reference} must be finite and ≥ 0"
        )));
    }
    if samples.iter().any(|(e, _)| *e < 0.0) {
        return Err(SimError::Design("an excitation sample is negative".into()));
    }
    let hull = upper_hull(samples);
    if hull.is_empty() {
        return Err(SimError::Design(
            "adaptive calibration needs at least one finite sample".into(),
        ));
    }
    let floor_at = |b: f64| hull.iter().map(|(e, r)| r - b * e).fold(0.0, f64::max);
    let mut candidates = vec![0.0];
    for w in hull.windows(2) {
        let slope = (w[1].1 - w[0].1) / (w[1].0 - w[0].0);
        if slope > 0.0 && slope.is_finite() {
            candidates.push(slope);
        }
    }
    let zero_floor = hull
        .iter()
        .filter(|(e, _)| *e > 0.0)
        .map(|(e, r)| r / e)
        .fold(0.0, f64::max);
    if zero_floor > 0.0 && zero_floor.is_finite() {
        candidates.push(zero_floor);
    }
    // the smallest φ; among equal values the flattest line
    let mut best = (f64::INFINITY, 0.0);
    for b in candidates {
        let phi = floor_at(b) + b * reference;
        if phi < best.0 * (1.0 - 1e-12) || (phi <= best.0 && b < best.1) {
            best = (phi, b);
        }
    }
    let b = best.1;
    let a = floor_at(b).max(f64::MIN_POSITIVE);
    Ok(AdaptiveThreshold {
        floor: factor * a,
        slope: factor * b,
    })
}
