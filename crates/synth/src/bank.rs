//! A bank of output-injection observers for sensor-fault isolation (METHOD.md §10, §10a): one
//! §3b observer per hypothesis `S_k` (the sensors that may be faulty), each blind to the faults
//! of its own hypothesis (`N_j D_f,k = 0`), its residual `ρ_k = ‖U_k (y − C x̂_k)‖` with
//! `U_k D_f,k = 0`, and the Hespanha–Morse dwell time of a switched loop from its modes'
//! Lyapunov matrices.
//!
//! This module designs (it links the solver); `sim::bank` runs the bank from plain matrices.
//!
//! The "no fault" hypothesis (`S = ∅`) has no fault column, and [`Plant::new`] needs `s ≥ 1`:
//! its observer is designed on the plant with one extra, fictitious output row `0` (it measures
//! nothing) whose "fault" is the only fault column. `U = [I_p 0]` then keeps every real sensor,
//! `N_j D_f = 0` says the fictitious column of `N_j` is zero, and `H = T G` only has that column;
//! both are dropped (the fictitious output is identically 0), so the observer reads the `p`
//! real sensors and keeps one extra state (the estimate of a fault that does not exist, whose
//! error decays with the rest of `T M_j`).

use crate::descriptor::{vstack, Plant, RuleOutputs};
use crate::observer::{design_observer, ObserverDesign, ObserverOptions, ObserverStructure};
use crate::{LmiReport, SynthError};
use lmi::{Expr, Problem};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use tsmodel::linalg::left_null_space;

/// Options of the bank design.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BankOptions {
    /// Options of every observer; the structure is forced to [`ObserverStructure::Injection`]
    /// (the paper's structure never uses y, §3a, so it cannot make residuals).
    pub observer: ObserverOptions,
}

impl Default for BankOptions {
    fn default() -> Self {
        Self {
            observer: ObserverOptions {
                structure: ObserverStructure::Injection,
                ..Default::default()
            },
        }
    }
}

/// One designed hypothesis of the bank (METHOD.md §10a).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct HypothesisDesign {
    /// `S_k`: the sensors (0-based rows of C) this hypothesis says may be faulty; empty = no fault.
    pub sensors: Vec<usize>,
    /// `D_f,k` (p × |S_k|): the columns of `I_p` of `S_k` (p × 0 for no fault).
    #[serde(rename = "Df", with = "tsmodel::rows")]
    pub df: DMatrix<f64>,
    /// `U_k` ((p − |S_k|) × p), orthonormal rows spanning the left null space of `D_f,k`.
    #[serde(rename = "U", with = "tsmodel::rows")]
    pub u: DMatrix<f64>,
    /// The observer, with `N_j`, `H`, `K_j` of `p` columns (the no-fault observer's fictitious
    /// output column dropped, see the module documentation).
    pub observer: ObserverDesign,
    /// `max_j ‖N_j D_f,k‖_max`: the observer never sees its hypothesis' faults (0 to rounding).
    pub blindness: f64,
    /// `‖U_k D_f,k‖_max` (0 to rounding).
    pub residual_blindness: f64,
    /// DC gain `‖r_k / f_j‖` from a constant bias on sensor `j` to the unfiltered residual
    /// vector of this hypothesis, the largest over the observer's rules (frozen), one per sensor.
    /// Zero to rounding for `j ∈ S_k`, and must be clearly positive for `j ∉ S_k` for that
    /// fault to be isolable from this hypothesis.
    pub fault_dc_gain: Vec<f64>,
    /// γ_k of the observer (d → e, §3c).
    pub gamma: f64,
    /// λ_k of the observer (premise mismatch, §3c).
    pub lambda: f64,
    /// Lyapunov certificate of the error dynamics `ė = T M_j e` common to every rule j.
    pub lyapunov: ModeLyapunov,
}

/// A common quadratic Lyapunov function `V = eᵀ P e` of one mode `ẋ ∈ conv{A_v}` with its decay:
/// `V̇ ≤ −decay · V` on every vertex (decay = min_v λ_min(−He(P A_v), P), generalised eigenvalue).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ModeLyapunov {
    /// P ≻ 0.
    #[serde(rename = "P", with = "tsmodel::rows")]
    pub p: DMatrix<f64>,
    /// The guaranteed decay rate λ of V (1/s); V(t) ≤ e^{−λ t} V(0).
    pub decay: f64,
    /// The solve.
    pub lmi: LmiReport,
}

/// The designed bank.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BankDesign {
    /// Outputs p.
    pub p: usize,
    /// States n.
    pub n: usize,
    /// One design per hypothesis, in the order given.
    pub hypotheses: Vec<HypothesisDesign>,
    /// Every single-sensor bias is structurally isolable by this bank: for every hypothesis k
    /// and sensor j, the DC gain of a bias on j to `r_k` exceeds [`ISOLABILITY_TOL`] times the
    /// largest gain when `j ∉ S_k`, and does not when `j ∈ S_k`.
    pub isolable: bool,
    /// Why not, when `isolable` is false (which fault, which residual).
    pub isolability_notes: Vec<String>,
}

/// Relative DC gain below which a fault counts as invisible in a residual.
pub const ISOLABILITY_TOL: f64 = 1e-6;

fn invalid(what: String) -> SynthError {
    SynthError::Invalid {
        step: "observer bank".into(),
        what,
    }
}

/// Checks a hypothesis list against p outputs: indices in range, no repeated sensor inside a
/// hypothesis, no repeated hypothesis, at most p − 1 sensors (an observer needs one healthy
/// sensor to make a residual).
pub fn check_hypotheses(p: usize, hypotheses: &[Vec<usize>]) -> Result<(), SynthError> {
    if hypotheses.is_empty() {
        return Err(invalid("no hypotheses".into()));
    }
    let mut seen: Vec<Vec<usize>> = Vec::new();
    for (k, h) in hypotheses.iter().enumerate() {
        let mut s = h.clone();
        s.sort_unstable();
        if let Some(&j) = s.iter().find(|&&j| j >= p) {
            return Err(invalid(format!(
                "hypothesis {} names sensor {}, the plant has {p}",
                k + 1,
                j + 1
            )));
        }
        if s.windows(2).any(|w| w[0] == w[1]) {
            return Err(invalid(format!(
                "hypothesis {} names a sensor twice",
                k + 1
            )));
        }
        if s.len() >= p {
            return Err(invalid(format!(
                "hypothesis {} has {} of the {p} sensors faulty: no healthy sensor is left for its residual",
                k + 1,
                s.len()
            )));
        }
        if seen.contains(&s) {
            return Err(invalid(format!("hypothesis {} is repeated", k + 1)));
        }
        seen.push(s);
    }
    Ok(())
}

/// Designs the bank (METHOD.md §10a) for the hypotheses (sensor sets, 0-based) on `plant`; the
/// plant's own `D_f` is ignored (each hypothesis brings its own).
pub fn design_bank(
    plant: &Plant,
    hypotheses: &[Vec<usize>],
    opts: &BankOptions,
) -> Result<BankDesign, SynthError> {
    let (n, p) = (plant.n(), plant.p());
    check_hypotheses(p, hypotheses)?;
    let mut obs_opts = opts.observer.clone();
    obs_opts.structure = ObserverStructure::Injection;
    let mut out = Vec::with_capacity(hypotheses.len());
    for sensors in hypotheses {
        let mut sensors = sensors.clone();
        sensors.sort_unstable();
        let df = columns_of_identity(p, &sensors);
        let mut dummy_blindness = 0.0;
        let observer = if sensors.is_empty() {
            // The fictitious output (module documentation).
            let c_aug = vstack(&plant.c, &DMatrix::zeros(1, n));
            let df_aug = columns_of_identity(p + 1, &[p]);
            let mut aug = Plant::new(
                plant.a.clone(),
                plant.b.clone(),
                c_aug,
                plant.bd.clone(),
                df_aug,
                Some(plant.vertices.clone()),
            )?;
            if let Some(o) = &plant.outputs {
                // The fictitious row measures nothing under every rule and vertex too.
                let zc = DMatrix::zeros(1, n);
                let zd = DMatrix::zeros(1, plant.m());
                let grow = |l: &[DMatrix<f64>], z: &DMatrix<f64>| -> Vec<DMatrix<f64>> {
                    l.iter().map(|x| vstack(x, z)).collect()
                };
                aug = aug.with_outputs(RuleOutputs {
                    c: grow(&o.c, &zc),
                    d: grow(&o.d, &zd),
                    vertex_c: grow(&o.vertex_c, &zc),
                    vertex_d: grow(&o.vertex_d, &zd),
                })?;
            }
            let mut o = design_observer(&aug, &obs_opts)?;
            // N_j's fictitious column is N_j D_f of the augmented plant (zero by §3b): it is
            // reported as this hypothesis' blindness, then dropped.
            dummy_blindness = o.fault_blindness;
            for nj in o.n.iter_mut() {
                *nj = nj.columns(0, p).into_owned();
            }
            for kj in o.k.iter_mut() {
                *kj = kj.columns(0, p).into_owned();
            }
            o.h = o.h.columns(0, p).into_owned();
            if let Some(ro) = o.rule_outputs.as_mut() {
                // the fictitious row's output maps are zero; K_j D_f keeps its column's effect
                for c in ro.c_tilde.iter_mut().chain(ro.d_tilde.iter_mut()) {
                    *c = c.rows(0, p).into_owned();
                }
            }
            o
        } else {
            let mut pk = Plant::new(
                plant.a.clone(),
                plant.b.clone(),
                plant.c.clone(),
                plant.bd.clone(),
                df.clone(),
                Some(plant.vertices.clone()),
            )?;
            if let Some(o) = &plant.outputs {
                pk = pk.with_outputs(o.clone())?;
            }
            design_observer(&pk, &obs_opts)?
        };
        let u = if sensors.is_empty() {
            DMatrix::identity(p, p)
        } else {
            left_null_space(&df, 1e-12)
        };
        let blindness = if sensors.is_empty() {
            dummy_blindness
        } else {
            observer
                .n
                .iter()
                .map(|nj| (nj * &df).amax())
                .fold(0.0, f64::max)
        };
        let residual_blindness = if sensors.is_empty() {
            0.0
        } else {
            (&u * &df).amax()
        };
        let c_rules = match &plant.outputs {
            Some(o) => o.c.clone(),
            None => vec![plant.c.clone(); plant.r()],
        };
        let fault_dc_gain = dc_gains(&observer, &c_rules, &u)?;
        // ė = Σ μ̂ T M_j e, or the double sum Σ_j Σ_l μ̂_j μ̂_l T M_jl e with rule-dependent
        // outputs (§3d): a common P over every T M_jl certifies either.
        let modes = match &observer.rule_outputs {
            Some(o) => &o.m_pairs,
            None => &observer.m,
        };
        let tm: Vec<DMatrix<f64>> = modes.iter().map(|m| &observer.t * m).collect();
        let lyapunov = mode_lyapunov(&tm)?;
        out.push(HypothesisDesign {
            sensors,
            df,
            u,
            gamma: observer.gamma,
            lambda: observer.lambda,
            observer,
            blindness,
            residual_blindness,
            fault_dc_gain,
            lyapunov,
        });
    }
    let notes = isolability(&out);
    Ok(BankDesign {
        p,
        n,
        isolable: notes.is_empty(),
        isolability_notes: notes,
        hypotheses: out,
    })
}

/// The columns of `I_p` listed in `cols`.
pub fn columns_of_identity(p: usize, cols: &[usize]) -> DMatrix<f64> {
    let mut d = DMatrix::zeros(p, cols.len());
    for (c, &j) in cols.iter().enumerate() {
        d[(j, c)] = 1.0;
    }
    d
}

/// DC gain of a constant bias on each sensor to `r = U (y − C_j x̂_x)`, per frozen rule j (C_j
/// the rule's output map, §3d; the common C without rule-dependent outputs). With the plant at
/// rest the bias alone drives the observer: `0 = T M_j z + T N_j e_i`, `x̂ = z + H e_i`.
fn dc_gains(
    o: &ObserverDesign,
    c_rules: &[DMatrix<f64>],
    u: &DMatrix<f64>,
) -> Result<Vec<f64>, SynthError> {
    let (p, n) = c_rules[0].shape();
    let mut gains = vec![0.0f64; p];
    for ((mj, nj), c) in o.m.iter().zip(&o.n).zip(c_rules) {
        let tm = &o.t * mj;
        let lu = tm.clone().lu();
        for (i, g) in gains.iter_mut().enumerate() {
            let rhs = -(&o.t * nj.column(i));
            let z = lu.solve(&rhs).ok_or_else(|| SynthError::Singular {
                step: "observer bank".into(),
                what: "T M_j (the error dynamics have an eigenvalue at 0)".into(),
            })?;
            let xhat = z + o.h.column(i);
            let mut r = -(c * xhat.rows(0, n));
            r[i] += 1.0;
            *g = g.max((u * r).norm());
        }
    }
    Ok(gains)
}

/// Whether each single-sensor fault shows in every residual that is not blind to it.
fn isolability(h: &[HypothesisDesign]) -> Vec<String> {
    let mut notes = Vec::new();
    let top = h
        .iter()
        .flat_map(|x| x.fault_dc_gain.iter().copied())
        .fold(0.0, f64::max);
    let tol = ISOLABILITY_TOL * top.max(f64::MIN_POSITIVE);
    for (k, hk) in h.iter().enumerate() {
        for (j, &g) in hk.fault_dc_gain.iter().enumerate() {
            let blind = hk.sensors.contains(&j);
            if blind && g > tol {
                notes.push(format!(
                    "residual {} should be blind to sensor {} but its DC gain is {g:.3e}",
                    k + 1,
                    j + 1
                ));
            }
            if !blind && g <= tol {
                notes.push(format!(
                    "a bias on sensor {} does not reach residual {} (DC gain {g:.3e}): not isolable",
                    j + 1,
                    k + 1
                ));
            }
        }
    }
    notes
}

/// A common Lyapunov matrix of the vertices `A_v` of one mode: `P ⪰ I`, `He(P A_v) ⪯ −I`,
/// minimising `t` with `P ⪯ t I` (a well-conditioned P gives a small μ in the dwell time);
/// the decay rate is then read from P by generalised eigenvalues.
pub fn mode_lyapunov(vertices: &[DMatrix<f64>]) -> Result<ModeLyapunov, SynthError> {
    const STEP: &str = "mode Lyapunov function";
    let e = |source| SynthError::Lmi {
        step: STEP.into(),
        source,
    };
    let n = vertices
        .first()
        .map(|a| a.nrows())
        .ok_or_else(|| invalid("a mode without vertices".into()))?;
    if vertices.iter().any(|a| a.shape() != (n, n)) {
        return Err(SynthError::Dimension {
            step: STEP.into(),
            what: format!("the vertices of a mode must all be {n}×{n}"),
        });
    }
    let mut prob = Problem::new();
    let p = prob.symmetric("P", n);
    let t = prob.scalar("t");
    let id = Expr::identity(n);
    prob.positive_definite("P ⪰ I", p.expr().sub(&id).map_err(e)?, 0.0)
        .map_err(e)?;
    prob.positive_definite(
        "P ⪯ t I",
        t.expr()
            .kron_left(&DMatrix::identity(n, n))
            .sub(&p.expr())
            .map_err(e)?,
        0.0,
    )
    .map_err(e)?;
    for (v, a) in vertices.iter().enumerate() {
        let lhs = p.expr().rmul(a).and_then(|x| x.he()).map_err(e)?;
        prob.negative_definite(
            &format!("He(P A_{}) ⪯ −I", v + 1),
            lhs.add(&id).map_err(e)?,
            0.0,
        )
        .map_err(e)?;
    }
    prob.minimize(t.expr()).map_err(e)?;
    let sol = crate::solve_recentred(&prob).map_err(e)?;
    let lmi = LmiReport::from_solution(&sol);
    let pv = sol.value(&p);
    let pv = (&pv + pv.transpose()) * 0.5;
    let decay = decay_rate(&pv, vertices)?;
    if decay.is_nan() || decay <= 0.0 {
        return Err(SynthError::Infeasible {
            step: STEP.into(),
            status: lmi.status.to_string(),
            failed: lmi.first_failure.clone(),
            hint: "a mode is not quadratically stable over its vertices".into(),
            report: Some(Box::new(lmi)),
        });
    }
    Ok(ModeLyapunov { p: pv, decay, lmi })
}

/// The decay rate of `V = xᵀ P x` on `ẋ ∈ conv{A_v}`: `min_v λ_min(−(A_vᵀP + P A_v), P)`
/// (generalised eigenvalue), so `V̇ ≤ −decay · V`. Negative when some vertex lets V grow.
pub fn decay_rate(p: &DMatrix<f64>, vertices: &[DMatrix<f64>]) -> Result<f64, SynthError> {
    let mut worst = f64::INFINITY;
    for a in vertices {
        let q = -(a.transpose() * p + p * a);
        let (lo, _) = generalized_eig_range(&q, p)?;
        worst = worst.min(lo);
    }
    Ok(worst)
}

/// `[λ_min, λ_max]` of the symmetric pencil `(A, B)` with `B ≻ 0`: the eigenvalues of
/// `L⁻¹ A L⁻ᵀ` with `B = L Lᵀ`.
pub fn generalized_eig_range(a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<(f64, f64), SynthError> {
    let chol = b.clone().cholesky().ok_or_else(|| SynthError::Singular {
        step: "generalised eigenvalues".into(),
        what: "the right-hand matrix is not positive definite".into(),
    })?;
    let l = chol.l();
    let li = l
        .clone()
        .try_inverse()
        .ok_or_else(|| SynthError::Singular {
            step: "generalised eigenvalues".into(),
            what: "Cholesky factor".into(),
        })?;
    let s = &li * a * li.transpose();
    let s = (&s + s.transpose()) * 0.5;
    let ev = s.symmetric_eigenvalues();
    Ok((ev.min(), ev.max()))
}

/// The Hespanha–Morse dwell time of a switched system (METHOD.md §10).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DwellTime {
    /// μ = max_{i,j} λ_max(P_i, P_j) (so P_i ⪯ μ P_j for all i, j); ≥ 1.
    pub mu: f64,
    /// λ = min_k decay_k (V̇_k ≤ −λ V_k in every mode).
    pub decay: f64,
    /// ln μ / λ: any dwell time strictly above keeps the switched system stable.
    pub dwell: f64,
}

/// `τ_dwell = ln μ / λ` from the modes' Lyapunov matrices `P_k` and decay rates (Hespanha–Morse:
/// at a switch `V_new ≤ μ V_old`, between switches `V` decays by `e^{−λ τ}`, so a dwell above
/// `ln μ / λ` makes V decrease from one switch to the next).
pub fn dwell_time(p: &[DMatrix<f64>], decay: &[f64]) -> Result<DwellTime, SynthError> {
    if p.is_empty() || p.len() != decay.len() {
        return Err(invalid(format!(
            "{} Lyapunov matrices and {} decay rates",
            p.len(),
            decay.len()
        )));
    }
    let lam = decay.iter().copied().fold(f64::INFINITY, f64::min);
    if !(lam > 0.0 && lam.is_finite()) {
        return Err(invalid(format!(
            "every mode needs a positive decay rate, the smallest is {lam}"
        )));
    }
    let n = p[0].nrows();
    if p.iter().any(|x| x.shape() != (n, n)) {
        return Err(SynthError::Dimension {
            step: "dwell time".into(),
            what: "the modes' Lyapunov matrices must share one size".into(),
        });
    }
    let mut mu = 1.0f64;
    for pi in p {
        for pj in p {
            mu = mu.max(generalized_eig_range(pi, pj)?.1);
        }
    }
    Ok(DwellTime {
        mu,
        decay: lam,
        dwell: mu.ln() / lam,
    })
}

/// The certified peak of the filtered residual of hypothesis `k` from zero initial error: the
/// observer bounds `‖e‖_2 ≤ γ ‖d‖_2 + λ ‖(x, u)‖_2` (§3c), the residual is `U_k C [I 0] e` plus
/// measurement noise (not in the certified model, so not covered), and the first-order filter
/// `1/(τ s + 1)` has L2 → peak gain `1/√(2τ)`. Returns `‖U_k C‖ (γ d_l2 + λ w_l2) / √(2τ)`.
pub fn certified_residual_peak(
    h: &HypothesisDesign,
    c: &DMatrix<f64>,
    d_l2: f64,
    mismatch_l2: f64,
    filter_tau: f64,
) -> f64 {
    // Spectral norm ‖U_k C‖.
    let uc = (&h.u * c).svd(false, false).singular_values.max();
    uc * (h.gamma * d_l2 + h.lambda * mismatch_l2) / (2.0 * filter_tau).sqrt()
}

/// The switched FTC loop on a bank (METHOD.md §10c): the plant's uncertainty vertices, every
/// observer of the bank, and the state-feedback gains `F_c` (m × n) of the law
/// `u = Σ_c ν_c F_c x̂_h,x` on the decided hypothesis h's estimate (ν the controller's rule
/// weights; for an output-feedback `K_c` on sensors `C_g`, `F_c = K_c C_g`). With
/// rule-dependent outputs the plant's [`RuleOutputs`] give each vertex's `C_v`, `D_v`.
#[derive(Clone, Copy, Debug)]
pub struct SwitchedLoop<'a> {
    /// The plant: nominal rules (what the observers use), vertices (what the plant may be).
    pub plant: &'a Plant,
    /// The bank; mode h reads hypothesis h's estimate.
    pub bank: &'a BankDesign,
    /// `F_c` per controller rule (m × n).
    pub gains: &'a [DMatrix<f64>],
}

/// Frozen weights of one observer: `W_jl` = the weight of the pair (observer rule j, output
/// rule l), `W = w wᵀ` for the weights w the observer computes from its own estimate, the
/// symmetric pair vertex [`pair_vertex`] at a vertex of the certificate (METHOD.md §10c).
pub type PairWeights = DMatrix<f64>;

/// One vertex of a mode's closed loop (METHOD.md §10c).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SwitchedVertex {
    /// Plant vertex (0-based, [`Plant::vertices`]).
    pub vertex: usize,
    /// Controller rule (0-based; equal gains are kept once).
    pub gain: usize,
    /// Per observer the pair-weight vertex (j, l), j ≤ l (0-based): `W = E_jj` for j = l, the
    /// symmetric `W = (E_jl + E_lj) / 2` for j < l ([`pair_vertex`]).
    pub pairs: Vec<(usize, usize)>,
    /// The closed-loop matrix on `(x, e_1, …, e_K)`.
    #[serde(skip)]
    pub a: DMatrix<f64>,
}

/// Per observer what the loop matrices need: `T`, `Ī`, and per pair (j, l) `T M_jl`; per rule
/// `K_j`, `C̃_l`, `D̃_l`; per plant vertex the projected `C̃_v`, `D̃_v`.
struct LoopMember {
    ne: usize,
    t: DMatrix<f64>,
    i_bar: DMatrix<f64>,
    /// `T M_jl`, j-major (index j r + l); without rule-dependent outputs only `j = l` occurs.
    tm: Vec<DMatrix<f64>>,
    k: Vec<DMatrix<f64>>,
    c: Vec<DMatrix<f64>>,
    d: Vec<DMatrix<f64>>,
    vc: Vec<DMatrix<f64>>,
    vd: Vec<DMatrix<f64>>,
    /// The pairs that occur: every (j, l) with rule-dependent outputs, (j, j) without.
    pairs: Vec<(usize, usize)>,
    /// The pair-weight vertices ([`pair_vertex`]): (j, l) with j ≤ l with rule-dependent
    /// outputs, (j, j) without.
    vertex_pairs: Vec<(usize, usize)>,
}

/// The pair weights of vertex (j, l), j ≤ l: `E_jj`, or `(E_jl + E_lj) / 2` for j < l.
///
/// Why these: the weights an observer runs with are `W = w wᵀ` (w on the simplex), and
/// `w wᵀ = Σ_j w_j² E_jj + Σ_{j<l} 2 w_j w_l (E_jl + E_lj)/2` with coefficients ≥ 0 summing to
/// `(Σ w)² = 1`; so every `W` that occurs lies in the hull of these `r(r+1)/2` matrices (Tanaka
/// & Wang's grouping of the cross terms). The indicators of single off-diagonal pairs, `E_jl`
/// alone, never occur, and requiring a common Lyapunov function at them is needlessly
/// conservative.
pub fn pair_vertex(r: usize, j: usize, l: usize) -> PairWeights {
    let mut w = DMatrix::zeros(r, r);
    if j == l {
        w[(j, j)] = 1.0;
    } else {
        w[(j, l)] = 0.5;
        w[(l, j)] = 0.5;
    }
    w
}

fn loop_members(lp: &SwitchedLoop<'_>) -> Result<Vec<LoopMember>, SynthError> {
    let pl = lp.plant;
    let (n, m, p, r) = (pl.n(), pl.m(), pl.p(), pl.r());
    if lp.bank.n != n || lp.bank.p != p {
        return Err(SynthError::Dimension {
            step: "switched loop".into(),
            what: format!(
                "the bank is for n = {}, p = {}, the plant has n = {n}, p = {p}",
                lp.bank.n, lp.bank.p
            ),
        });
    }
    if lp.gains.is_empty() || lp.gains.iter().any(|f| f.shape() != (m, n)) {
        return Err(SynthError::Dimension {
            step: "switched loop".into(),
            what: format!("the gains F_c must be {m}×{n}, at least one"),
        });
    }
    let mut out: Vec<LoopMember> = Vec::with_capacity(lp.bank.hypotheses.len());
    for (kk, h) in lp.bank.hypotheses.iter().enumerate() {
        let o = &h.observer;
        let ne = o.t.nrows();
        let bad = |what: String| SynthError::Dimension {
            step: "switched loop".into(),
            what: format!("hypothesis {}: {what}", kk + 1),
        };
        if o.i_bar.shape() != (ne, n) || o.k.len() != r || o.k.iter().any(|k| k.shape() != (ne, p))
        {
            return Err(bad(format!(
                "Ī must be {ne}×{n} and K_j {ne}×{p}, {r} of them"
            )));
        }
        // x̂_x = z_x needs the x rows of H = T G to vanish (§3b: G = [0; D_f⁺]); otherwise
        // u = F x̂_x would read y, which reads u (an algebraic loop these matrices omit).
        if o.h.rows(0, n).amax() > 0.0 {
            return Err(bad(
                "the x rows of H are not zero (not the §3b observer)".into()
            ));
        }
        // Π = D_f D_f⁺: the part of the output deviation the fault estimate absorbs (§3d).
        let pi = if h.df.ncols() == 0 {
            DMatrix::zeros(p, p)
        } else {
            let pinv = tsmodel::linalg::pseudo_inverse(&h.df)
                .ok_or_else(|| bad("D_f has no pseudo-inverse".into()))?;
            &h.df * pinv
        };
        let ipi = DMatrix::identity(p, p) - pi;
        let (tm, c, d, vc, vd, pairs) = match (&o.rule_outputs, &pl.outputs) {
            (Some(ro), Some(po)) => {
                let vc = po
                    .vertex_c
                    .iter()
                    .map(|cv| &pl.c + &ipi * (cv - &pl.c))
                    .collect();
                let vd = po.vertex_d.iter().map(|dv| &ipi * dv).collect();
                (
                    ro.m_pairs.iter().map(|mm| &o.t * mm).collect(),
                    ro.c_tilde.clone(),
                    ro.d_tilde.clone(),
                    vc,
                    vd,
                    (0..r)
                        .flat_map(|j| (0..r).map(move |l| (j, l)))
                        .collect::<Vec<_>>(),
                )
            }
            (None, None) => {
                // every term depends on the injection rule j alone; stored for every (j, l) so
                // that the weights W = w wᵀ give Σ_l w_j w_l (term j) = w_j (term j), the
                // runtime's combination (its vertices are then the E_jj, `vertex_pairs`)
                let mut tm = vec![DMatrix::zeros(ne, ne); r * r];
                for (j, mj) in o.m.iter().enumerate() {
                    let tmj = &o.t * mj;
                    for l in 0..r {
                        tm[j * r + l] = tmj.clone();
                    }
                }
                let nv = pl.vertices.len();
                (
                    tm,
                    vec![pl.c.clone(); r],
                    vec![DMatrix::zeros(p, m); r],
                    vec![pl.c.clone(); nv],
                    vec![DMatrix::zeros(p, m); nv],
                    (0..r)
                        .flat_map(|j| (0..r).map(move |l| (j, l)))
                        .collect::<Vec<_>>(),
                )
            }
            _ => {
                return Err(bad(
                    "the observer and the plant disagree on rule-dependent outputs".into(),
                ))
            }
        };
        out.push(LoopMember {
            ne,
            t: o.t.clone(),
            i_bar: o.i_bar.clone(),
            tm,
            k: o.k.clone(),
            c,
            d,
            vc,
            vd,
            // with rule-dependent outputs the hull of w wᵀ ([`pair_vertex`]); without, the terms
            // depend on j alone and the E_jj suffice
            vertex_pairs: pairs
                .iter()
                .copied()
                .filter(|(j, l)| {
                    if o.rule_outputs.is_some() {
                        j <= l
                    } else {
                        j == l
                    }
                })
                .collect::<Vec<(usize, usize)>>(),
            pairs,
        });
    }
    Ok(out)
}

/// The closed loop of mode h on `(x, e_1, …, e_K)` with the plant at vertex `v`, controller
/// rule `c` and observer k's pair weights `w[k]` (METHOD.md §10c, (E10c)):
/// `ẋ = A_v x + B_v u`, `u = F_c (x − e_h,x)`, and for every observer k
/// `ė_k = Σ_jl W_jl T_k [M_jl e_k + Ī (ΔA_vj x + ΔB_vj u) − K_j (ΔC̃_vl x + ΔD̃_vl u)]`,
/// `ΔA_vj = A_v − A_j`, `ΔB_vj = B_v − B_j`, `ΔC̃_vl = C̃_v − C̃_l`, `ΔD̃_vl = D̃_v − D̃_l`
/// (C̃ projected by the hypothesis' `D_f`, §3d). Frozen weights `W = w wᵀ` give the runtime's
/// error dynamics at those weights exactly; [`pair_vertex`] gives a vertex.
pub fn switched_mode_matrix(
    lp: &SwitchedLoop<'_>,
    mode: usize,
    v: usize,
    c: usize,
    w: &[PairWeights],
) -> Result<DMatrix<f64>, SynthError> {
    let members = loop_members(lp)?;
    mode_matrix(lp, &members, mode, v, c, w)
}

fn mode_matrix(
    lp: &SwitchedLoop<'_>,
    members: &[LoopMember],
    mode: usize,
    v: usize,
    c: usize,
    w: &[PairWeights],
) -> Result<DMatrix<f64>, SynthError> {
    let pl = lp.plant;
    let (n, r) = (pl.n(), pl.r());
    let bad = |what: String| SynthError::Dimension {
        step: "switched loop".into(),
        what,
    };
    if mode >= members.len() || v >= pl.vertices.len() || c >= lp.gains.len() {
        return Err(bad(format!(
            "mode {mode}, vertex {v}, gain {c} out of range ({}, {}, {})",
            members.len(),
            pl.vertices.len(),
            lp.gains.len()
        )));
    }
    if w.len() != members.len() || w.iter().any(|x| x.shape() != (r, r)) {
        return Err(bad(format!(
            "one {r}×{r} pair-weight matrix per observer ({})",
            members.len()
        )));
    }
    let total = n + members.iter().map(|m| m.ne).sum::<usize>();
    let vx = &pl.vertices[v];
    let f = &lp.gains[c];
    let off: Vec<usize> = members
        .iter()
        .scan(n, |o, m| {
            let here = *o;
            *o += m.ne;
            Some(here)
        })
        .collect();
    let oh = off[mode];
    let mut a = DMatrix::zeros(total, total);
    // plant row: ẋ = (A_v + B_v F) x − B_v F e_h,x
    let bf = &vx.b * f;
    a.view_mut((0, 0), (n, n)).copy_from(&(&vx.a + &bf));
    {
        let mut t = a.view_mut((0, oh), (n, n));
        t -= &bf;
    }
    for (k, mb) in members.iter().enumerate() {
        let ok = off[k];
        let mut to_x = DMatrix::zeros(mb.ne, n);
        let mut to_eh = DMatrix::zeros(mb.ne, n);
        let mut own = DMatrix::zeros(mb.ne, mb.ne);
        for &(j, l) in &mb.pairs {
            let wt = w[k][(j, l)];
            if wt == 0.0 {
                continue;
            }
            // the input's channel into ė_k: T [Ī ΔB_vj − K_j ΔD̃_vl]
            let da = &vx.a - &pl.a[j];
            let db = &vx.b - &pl.b[j];
            let dc = &mb.vc[v] - &mb.c[l];
            let dd = &mb.vd[v] - &mb.d[l];
            let gu = &mb.t * (&mb.i_bar * &db - &mb.k[j] * &dd);
            let gx = &mb.t * (&mb.i_bar * &da - &mb.k[j] * &dc);
            to_x += (gx + &gu * f) * wt;
            to_eh -= &gu * f * wt;
            own += &mb.tm[j * r + l] * wt;
        }
        a.view_mut((ok, 0), (mb.ne, n)).copy_from(&to_x);
        a.view_mut((ok, ok), (mb.ne, mb.ne)).copy_from(&own);
        let mut t = a.view_mut((ok, oh), (mb.ne, n));
        t += &to_eh;
    }
    Ok(a)
}

/// Every vertex of mode h: each plant vertex, each distinct gain, each combination of one pair-weight vertex
/// ([`pair_vertex`]) per observer (the observers' weights are independent: each comes from its own
/// estimate). `Π_k |pairs_k| · vertices · gains` matrices.
pub fn switched_mode_vertices(
    lp: &SwitchedLoop<'_>,
    mode: usize,
) -> Result<Vec<SwitchedVertex>, SynthError> {
    let members = loop_members(lp)?;
    mode_vertices(lp, &members, mode)
}

/// The gains kept: the first of each group of equal ones.
fn distinct_gains(gains: &[DMatrix<f64>]) -> Vec<usize> {
    let mut keep: Vec<usize> = Vec::new();
    for (c, g) in gains.iter().enumerate() {
        if !keep.iter().any(|&k| (&gains[k] - g).amax() == 0.0) {
            keep.push(c);
        }
    }
    keep
}

fn mode_vertices(
    lp: &SwitchedLoop<'_>,
    members: &[LoopMember],
    mode: usize,
) -> Result<Vec<SwitchedVertex>, SynthError> {
    let r = lp.plant.r();
    let sizes: Vec<usize> = members.iter().map(|m| m.vertex_pairs.len()).collect();
    let combos: usize = sizes.iter().product();
    let mut out = Vec::new();
    for v in 0..lp.plant.vertices.len() {
        for c in distinct_gains(lp.gains) {
            for mut idx in 0..combos {
                let mut pairs = Vec::with_capacity(members.len());
                let mut w = Vec::with_capacity(members.len());
                for (mb, &s) in members.iter().zip(&sizes) {
                    let (j, l) = mb.vertex_pairs[idx % s];
                    idx /= s;
                    pairs.push((j, l));
                    w.push(pair_vertex(r, j, l));
                }
                let a = mode_matrix(lp, members, mode, v, c, &w)?;
                out.push(SwitchedVertex {
                    vertex: v,
                    gain: c,
                    pairs,
                    a,
                });
            }
        }
    }
    Ok(out)
}

/// The certificate of one mode of the switched loop (METHOD.md §10c).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ModeCertificate {
    /// The mode (hypothesis index, 0-based).
    pub mode: usize,
    /// Vertex matrices (plant vertex × distinct gain × one pair per observer).
    pub vertices: usize,
    /// Vertices of the loop core `(x, e_h)` (plant vertex × gain × pair of observer h).
    pub core_vertices: usize,
    /// Every vertex matrix is Hurwitz (necessary for a common P).
    pub hurwitz: bool,
    /// The least stable vertex and the largest real part of its eigenvalues.
    pub worst_vertex: SwitchedVertex,
    /// max Re λ(A_v) over the vertices.
    pub worst_vertex_real_part: f64,
    /// The eigenvalues `[re, im]` of that vertex.
    pub worst_vertex_eigenvalues: Vec<[f64; 2]>,
    /// The core's common P: `P ⪰ I`, `He(P A_v) ⪯ −I` was feasible ([`mode_lyapunov`]).
    pub solved: bool,
    /// Why not, when `solved` is false.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
    /// P on `(x, e_1, …, e_K)`: `P_core` on `(x, e_h)` and `ε P_k` on the other errors; when
    /// the core has no certificate its block is the best of `I ⪯ P ⪯ p̄ I`, `He(P A_v) ⪯ s I`,
    /// min s (p̄ = [`SWITCHED_P_BOUND`]), which says by how much the mode misses (ε = 1).
    #[serde(rename = "P", with = "tsmodel::rows")]
    pub p: DMatrix<f64>,
    /// The weight ε of the other observers' certificates (when `solved`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub epsilon: Option<f64>,
    /// The core's decay min_v λ_min(−He(P_core A_v), P_core) (1/s).
    pub core_decay: f64,
    /// λ_h = min_v λ_min(−He(P A_v), P) in f64 (1/s): V̇ ≤ −λ_h V at every vertex; ≤ 0: V
    /// grows at some vertex at this rate.
    pub decay: f64,
    /// max_v λ_max(He(P A_v)) rebuilt in f64 (< 0 to certify), and where.
    pub worst_lyapunov_eigenvalue: f64,
    /// The vertex of `worst_lyapunov_eigenvalue`.
    pub worst_lyapunov_vertex: SwitchedVertex,
    /// λ_min(P).
    pub min_eig_p: f64,
    /// Membership grid points checked: frozen weights `w` per observer on a simplex grid,
    /// `W = w wᵀ`, every plant vertex and gain (the true products, not the polytope).
    pub grid_points: usize,
    /// Grid step of each observer's weights.
    pub grid_step: f64,
    /// max over the grid of λ_max(He(P A(w))) (< 0 to certify).
    pub worst_grid_eigenvalue: f64,
    /// min over the grid of λ_min(−He(P A(w)), P): ≥ `decay` (the grid lies in the vertices'
    /// hull), a cross-check of the vertex enumeration.
    pub grid_decay: f64,
    /// max Re λ(A(w)) over the grid: > 0 means the loop with those frozen weights is unstable.
    pub grid_worst_real_part: f64,
    /// max Re λ on the chords between the core's vertices (interior points): > 0 proves that
    /// no common P of the core's vertices exists, whatever the solver says.
    pub hull_worst_real_part: f64,
    /// Where `hull_worst_real_part` is attained.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hull_chord: Option<HullChord>,
    /// When the core has no certificate: the fastest growth of a periodic switching between two
    /// of its vertices (see [`PeriodicGrowth`]); a positive rate proves, without the solver,
    /// that no common quadratic Lyapunov function of the core's vertices exists.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub periodic_growth: Option<PeriodicGrowth>,
    /// When the core has no certificate: the dual multipliers' witness (theorem of
    /// alternatives), re-checked in f64 with its rounding bound.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub infeasibility_proof: Option<InfeasibilityWitness>,
    /// P ≻ 0, every vertex and grid Lyapunov matrix negative definite in f64, decay > 0.
    pub verified: bool,
    /// The solve (of the certificate, or of the margin problem).
    pub lmi: LmiReport,
}

/// One vertex of a mode's loop core `(x, e_h)`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CoreVertex {
    /// Plant vertex (0-based).
    pub vertex: usize,
    /// Controller rule (0-based).
    pub gain: usize,
    /// Observer h's pair (j, l) (0-based).
    pub pair: (usize, usize),
}

/// The point `(1 − θ) A_from + θ A_to` of a chord between two core vertices.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct HullChord {
    /// First end.
    pub from: CoreVertex,
    /// Second end.
    pub to: CoreVertex,
    /// θ ∈ (0, 1).
    pub theta: f64,
}

/// The periodic switching `A_from` for `t_from`, then `A_to` for `t_to`, repeated, whose
/// monodromy `e^{A_to t_to} e^{A_from t_from}` has the largest spectral radius ρ per unit time.
/// A common P with `He(P A) ≺ 0` on both would make `V = xᵀ P x` decrease along every switching
/// signal, so ρ > 1 (`rate = ln ρ / (t_from + t_to) > 0`) proves that none exists.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PeriodicGrowth {
    /// First vertex.
    pub from: CoreVertex,
    /// Second vertex.
    pub to: CoreVertex,
    /// Time in the first (s).
    pub t_from: f64,
    /// Time in the second (s).
    pub t_to: f64,
    /// `ln ρ / (t_from + t_to)` (1/s).
    pub rate: f64,
}

/// Dwell times tried by [`periodic_growth`] in each vertex (s).
const PERIODIC_TIMES: [f64; 8] = [0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0];

/// The fastest-growing periodic switching between two of `mats` over [`PERIODIC_TIMES`].
fn periodic_growth(mats: &[DMatrix<f64>], ids: &[CoreVertex]) -> PeriodicGrowth {
    let exps: Vec<Vec<DMatrix<f64>>> = mats
        .iter()
        .map(|a| PERIODIC_TIMES.iter().map(|&t| (a * t).exp()).collect())
        .collect();
    let mut best = (f64::NEG_INFINITY, 0, 0, 0, 0);
    for a in 0..mats.len() {
        for b in 0..mats.len() {
            if a == b {
                continue;
            }
            for (ia, ta) in PERIODIC_TIMES.iter().enumerate() {
                for (ib, tb) in PERIODIC_TIMES.iter().enumerate() {
                    let m = &exps[b][ib] * &exps[a][ia];
                    let rho = tsmodel::linalg::eigenvalues(&m)
                        .map(|ev| ev.iter().map(|z| z.norm()).fold(0.0, f64::max))
                        .unwrap_or(f64::NAN);
                    let rate = rho.ln() / (ta + tb);
                    if rate > best.0 {
                        best = (rate, a, b, ia, ib);
                    }
                }
            }
        }
    }
    PeriodicGrowth {
        from: ids[best.1].clone(),
        to: ids[best.2].clone(),
        t_from: PERIODIC_TIMES[best.3],
        t_to: PERIODIC_TIMES[best.4],
        rate: best.0,
    }
}

/// The switched loop's certificate over the plant's vertices (METHOD.md §10c).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SwitchedCertificate {
    /// One per mode (hypothesis), in the bank's order.
    pub modes: Vec<ModeCertificate>,
    /// Every mode verified.
    pub certified: bool,
    /// Hespanha–Morse from the certified `P_h`, `λ_h` (only when `certified`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dwell: Option<DwellTime>,
    /// Which modes fail, where and by how much.
    pub notes: Vec<String>,
}

/// Bound p̄ of the margin problem solved when a mode has no certificate (`I ⪯ P ⪯ p̄ I`).
pub const SWITCHED_P_BOUND: f64 = 1e4;

/// Most grid points (matrices) the membership grid of one mode evaluates; the step is the
/// finest of 1/4, 1/3, 1/2, 1 that stays within.
pub const SWITCHED_GRID_LIMIT: usize = 20_000;

/// The points of the simplex of dimension r with step 1/g.
fn simplex_grid(r: usize, g: usize) -> Vec<Vec<f64>> {
    fn rec(r: usize, left: usize, g: usize, cur: &mut Vec<usize>, out: &mut Vec<Vec<f64>>) {
        if cur.len() + 1 == r {
            cur.push(left);
            out.push(cur.iter().map(|&c| c as f64 / g as f64).collect());
            cur.pop();
            return;
        }
        for c in 0..=left {
            cur.push(c);
            rec(r, left - c, g, cur, out);
            cur.pop();
        }
    }
    let mut out = Vec::new();
    rec(r, g, g, &mut Vec::new(), &mut out);
    out
}

/// Points per chord of the hull check (interior points θ = q / HULL_STEPS).
const HULL_STEPS: usize = 8;

fn max_real_part(a: &DMatrix<f64>) -> Result<f64, SynthError> {
    let ev = tsmodel::linalg::eigenvalues(a).ok_or_else(|| SynthError::Eigen {
        step: "switched loop".into(),
        what: "a loop matrix".into(),
    })?;
    Ok(ev.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max))
}

fn max_sym_eig(m: &DMatrix<f64>) -> f64 {
    let s = (m + m.transpose()) * 0.5;
    s.symmetric_eigenvalues().max()
}

/// The best P of `I ⪯ P ⪯ p̄ I`, `He(P A_v) ⪯ s I`, min s: how far a mode without a common
/// Lyapunov function is from having one.
fn mode_margin(vertices: &[DMatrix<f64>]) -> Result<(DMatrix<f64>, LmiReport), SynthError> {
    const STEP: &str = "mode Lyapunov margin";
    let e = |source| SynthError::Lmi {
        step: STEP.into(),
        source,
    };
    let n = vertices[0].nrows();
    let mut prob = Problem::new();
    let p = prob.symmetric("P", n);
    let s = prob.scalar("s");
    let id = Expr::identity(n);
    prob.positive_definite("P ⪰ I", p.expr().sub(&id).map_err(e)?, 0.0)
        .map_err(e)?;
    prob.positive_definite(
        "P ⪯ p̄ I",
        id.scale(SWITCHED_P_BOUND).sub(&p.expr()).map_err(e)?,
        0.0,
    )
    .map_err(e)?;
    let si = s.expr().kron_left(&DMatrix::identity(n, n));
    for (v, a) in vertices.iter().enumerate() {
        let lhs = p.expr().rmul(a).and_then(|x| x.he()).map_err(e)?;
        prob.negative_definite(
            &format!("He(P A_{}) ⪯ s I", v + 1),
            lhs.sub(&si).map_err(e)?,
            0.0,
        )
        .map_err(e)?;
    }
    prob.minimize(s.expr()).map_err(e)?;
    let sol = crate::solve_recentred(&prob).map_err(e)?;
    let lmi = LmiReport::from_solution(&sol);
    let pv = sol.value(&p);
    Ok(((&pv + pv.transpose()) * 0.5, lmi))
}

/// The theorem of alternatives for a common Lyapunov function: if `X_v ⪰ 0` exist with
/// `S = Σ_v (A_v X_v + X_v A_vᵀ) ≻ 0`, then for any `P ⪰ 0, P ≠ 0`,
/// `Σ_v tr(He(P A_v) X_v) = tr(P S) > 0`, so `He(P A_v) ⪯ 0` cannot hold at every vertex.
/// Solved as max δ s.t. `X_v ⪰ 0`, `Σ X_v ⪯ I`, `S ⪰ δ I`; the returned number is re-checked in
/// plain f64 on the X_v projected onto the PSD cone: `λ_min(S) / λ_max(Σ X_v)`, positive = a
/// proof (independent of the solver's own infeasibility status). `None` when the solve fails.
fn infeasibility_proof(vertices: &[DMatrix<f64>]) -> Option<InfeasibilityWitness> {
    let n = vertices[0].nrows();
    let mut prob = Problem::new();
    let xs: Vec<_> = (0..vertices.len())
        .map(|v| prob.symmetric(&format!("X{}", v + 1), n))
        .collect();
    let delta = prob.scalar("δ");
    let id = Expr::identity(n);
    let mut sum_x = Expr::zeros(n, n);
    let mut sum_s = Expr::zeros(n, n);
    for (v, (x, a)) in xs.iter().zip(vertices).enumerate() {
        prob.positive_definite(&format!("X{} ⪰ 0", v + 1), x.expr(), 0.0)
            .ok()?;
        sum_x = sum_x.add(&x.expr()).ok()?;
        sum_s = sum_s.add(&x.expr().lmul(a).ok()?.he().ok()?).ok()?;
    }
    prob.positive_definite("Σ X ⪯ I", id.sub(&sum_x).ok()?, 0.0)
        .ok()?;
    let di = delta.expr().kron_left(&DMatrix::identity(n, n));
    prob.positive_definite("S ⪰ δ I", sum_s.sub(&di).ok()?, 0.0)
        .ok()?;
    prob.maximize(delta.expr()).ok()?;
    let sol = crate::solve_recentred(&prob).ok()?;
    if !sol.status.has_point() {
        return None;
    }
    let (mut sx, mut ss) = (DMatrix::zeros(n, n), DMatrix::zeros(n, n));
    // f64 error of S = Σ He(A_v X_v) and of its smallest eigenvalue (products and the
    // symmetric eigensolver, each ≲ n u ‖A‖ ‖X‖), and what the reconstructed X_v miss of being
    // PSD (X_v + e I is, which moves S by at most 2 e ‖A_v‖): with a safety factor of 4
    let (mut rounding, mut sum_terms) = (0.0, 0.0);
    for (x, a) in xs.iter().zip(vertices) {
        let xv = sol.value(x);
        let e = nalgebra::SymmetricEigen::new((&xv + xv.transpose()) * 0.5);
        let clipped = e.eigenvalues.map(|l| l.max(0.0));
        let xp = &e.eigenvectors * DMatrix::from_diagonal(&clipped) * e.eigenvectors.transpose();
        let xp = (&xp + xp.transpose()) * 0.5;
        let norm_a = a.norm();
        let neg = (-xp.clone().symmetric_eigenvalues().min()).max(0.0);
        rounding += 2.0 * norm_a * (4.0 * n as f64 * f64::EPSILON * xp.norm() + neg);
        sum_terms += 2.0 * norm_a * xp.norm();
        let ax = a * &xp;
        ss += &ax + ax.transpose();
        sx += xp;
    }
    // the sum over the N vertices cancels heavily (λ_min(S) ≪ each term): its rounding is up to
    // (N + 2n) u Σ_v 2 ‖A_v‖ ‖X_v‖; and the eigensolver's, 4 n u ‖S‖
    rounding += (vertices.len() + 2 * n) as f64 * f64::EPSILON * sum_terms;
    rounding += 4.0 * n as f64 * f64::EPSILON * ss.norm();
    let top = sx.symmetric_eigenvalues().max();
    (top > 0.0).then(|| {
        let ratio = ss.symmetric_eigenvalues().min() / top;
        let rounding = rounding / top;
        InfeasibilityWitness {
            ratio,
            rounding,
            proof: ratio > rounding,
        }
    })
}

/// The dual witness that a set of matrices has no common quadratic Lyapunov function (theorem
/// of alternatives): with `X_v ⪰ 0`, `S = Σ_v He(A_v X_v)`, any `P ⪰ 0, P ≠ 0` with
/// `He(P A_v) ⪯ 0` everywhere would give `0 ≥ Σ_v tr(He(P A_v) X_v) = tr(P S)`, impossible when
/// `S ≻ 0`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct InfeasibilityWitness {
    /// `λ_min(S) / λ_max(Σ_v X_v)`, computed in f64.
    pub ratio: f64,
    /// Bound on the f64 error of `ratio` (Frobenius norms, a factor 4 over the first-order
    /// bound), including what the X_v miss of being exactly PSD.
    pub rounding: f64,
    /// `ratio > rounding`: a proof, independent of the solver's status.
    pub proof: bool,
}

fn stripped(v: &SwitchedVertex) -> SwitchedVertex {
    SwitchedVertex {
        vertex: v.vertex,
        gain: v.gain,
        pairs: v.pairs.clone(),
        a: DMatrix::zeros(0, 0),
    }
}

/// Most vertex matrices one mode may have (`Π_k |pairs_k| · vertices · gains`).
pub const SWITCHED_VERTEX_LIMIT: usize = 200_000;

/// Rows and columns of the loop core `(x, e_h)` of mode h in the state `(x, e_1, …, e_K)`.
fn core_indices(n: usize, members: &[LoopMember], mode: usize) -> Vec<usize> {
    let oh = n + members[..mode].iter().map(|m| m.ne).sum::<usize>();
    (0..n).chain(oh..oh + members[mode].ne).collect()
}

fn submatrix(a: &DMatrix<f64>, idx: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(idx.len(), idx.len(), |i, j| a[(idx[i], idx[j])])
}

/// [`decay_rate`] with one Cholesky factor of P for every vertex (the ε search calls it often).
fn decay_one_factor(p: &DMatrix<f64>, vertices: &[DMatrix<f64>]) -> Option<f64> {
    let li = p.clone().cholesky()?.l().try_inverse()?;
    let lit = li.transpose();
    let mut worst = f64::INFINITY;
    for a in vertices {
        let q = -(a.transpose() * p + p * a);
        let s = &li * q * &lit;
        let s = (&s + s.transpose()) * 0.5;
        worst = worst.min(s.symmetric_eigenvalues().min());
    }
    Some(worst)
}

/// `P(ε)`: `P_core` on the core `(x, e_h)`, `ε P_k` on every other observer's error.
fn composite(
    total: usize,
    core: &[usize],
    p_core: &DMatrix<f64>,
    others: &[(usize, &DMatrix<f64>)],
    eps: f64,
) -> DMatrix<f64> {
    let mut p = DMatrix::zeros(total, total);
    for (i, &a) in core.iter().enumerate() {
        for (j, &b) in core.iter().enumerate() {
            p[(a, b)] = p_core[(i, j)];
        }
    }
    for &(off, pk) in others {
        let ne = pk.nrows();
        p.view_mut((off, off), (ne, ne)).copy_from(&(pk * eps));
    }
    p
}

/// Certifies mode h of the switched loop (METHOD.md §10c). The loop reads only observer h, so
/// the mode is a cascade: the core `(x, e_h)` is closed, every other `e_k` is driven by it and
/// drives nothing. The core gets a common P over its vertices (plant vertex, gain, pair of
/// observer h) by [`mode_lyapunov`]; observer k ≠ h brings its error certificate `P_k` (over
/// its `T_k M_jl`, from the bank's design); `P_h = diag(P_core, ε P_k)` with the ε that
/// maximises the decay over every vertex of the mode. Then all is re-checked in plain f64: P's
/// eigenvalues, `He(P A_v)` and the eigenvalues of every vertex of the whole mode, and
/// `He(P A(w))` on a grid of the observers' memberships. When the core has no common P, the
/// margin problem (`I ⪯ P ⪯ p̄ I`, `He(P A_v) ⪯ s I`, min s) says by how much it misses.
///
/// `eps`: the weight ε of the other observers' certificates; `None`: the ε that maximises this
/// mode's decay ([`certify_switched`] chooses one ε for all modes, to minimise the dwell time).
pub fn certify_mode(
    lp: &SwitchedLoop<'_>,
    mode: usize,
    eps: Option<f64>,
) -> Result<ModeCertificate, SynthError> {
    let members = loop_members(lp)?;
    let count = members.iter().try_fold(
        lp.plant.vertices.len() * distinct_gains(lp.gains).len(),
        |acc, m| acc.checked_mul(m.vertex_pairs.len()),
    );
    if count.is_none_or(|c| c > SWITCHED_VERTEX_LIMIT) {
        return Err(invalid(format!(
            "mode {} of the switched loop has more than {SWITCHED_VERTEX_LIMIT} vertices",
            mode + 1
        )));
    }
    let n = lp.plant.n();
    let verts = mode_vertices(lp, &members, mode)?;
    let mats: Vec<DMatrix<f64>> = verts.iter().map(|v| v.a.clone()).collect();
    let total = mats[0].nrows();
    let mut worst = (f64::NEG_INFINITY, 0usize, Vec::new());
    for (i, a) in mats.iter().enumerate() {
        let ev = tsmodel::linalg::eigenvalues(a).ok_or_else(|| SynthError::Eigen {
            step: "switched loop".into(),
            what: "a vertex matrix".into(),
        })?;
        let re = ev.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
        if re > worst.0 {
            worst = (re, i, ev.iter().map(|z| [z.re, z.im]).collect());
        }
    }
    let hurwitz = worst.0 < 0.0;
    // the core's vertices: those whose other observers sit at their first pair
    let core = core_indices(n, &members, mode);
    let first: Vec<(usize, usize)> = members.iter().map(|m| m.vertex_pairs[0]).collect();
    let core_verts: Vec<&SwitchedVertex> = verts
        .iter()
        .filter(|v| {
            v.pairs
                .iter()
                .zip(&first)
                .enumerate()
                .all(|(k, (p, f))| k == mode || p == f)
        })
        .collect();
    let core_mats: Vec<DMatrix<f64>> = core_verts.iter().map(|v| submatrix(&v.a, &core)).collect();
    let core_vertex_ids: Vec<CoreVertex> = core_verts
        .iter()
        .map(|v| CoreVertex {
            vertex: v.vertex,
            gain: v.gain,
            pair: v.pairs[mode],
        })
        .collect();
    // A common P of the vertices is one of their whole hull: a non-Hurwitz matrix on a chord
    // between two core vertices proves that none exists (independent of the solver).
    let mut hull = (f64::NEG_INFINITY, 0usize, 0usize, 0.0f64);
    for a in 0..core_mats.len() {
        for b in a + 1..core_mats.len() {
            for q in 1..HULL_STEPS {
                let th = q as f64 / HULL_STEPS as f64;
                let m = &core_mats[a] * (1.0 - th) + &core_mats[b] * th;
                let re = max_real_part(&m)?;
                if re > hull.0 {
                    hull = (re, a, b, th);
                }
            }
        }
    }
    let others: Vec<(usize, &DMatrix<f64>)> = (0..members.len())
        .filter(|&k| k != mode)
        .map(|k| {
            (
                n + members[..k].iter().map(|m| m.ne).sum::<usize>(),
                &lp.bank.hypotheses[k].lyapunov.p,
            )
        })
        .collect();
    let (p, lmi, solved, failure, epsilon) = match mode_lyapunov(&core_mats) {
        Ok(l) => {
            let eps = match eps {
                Some(e) => e,
                None => 10f64.powf(best_log_eps(&|le: f64| {
                    let pe = composite(total, &core, &l.p, &others, 10f64.powf(le));
                    -decay_one_factor(&pe, &mats).unwrap_or(f64::NEG_INFINITY)
                })),
            };
            (
                composite(total, &core, &l.p, &others, eps),
                l.lmi,
                true,
                None,
                Some(eps),
            )
        }
        Err(err) => {
            let (pc, lmi) = mode_margin(&core_mats)?;
            let eps = 1.0;
            (
                composite(total, &core, &pc, &others, eps),
                lmi,
                false,
                Some(format!(
                    "the loop core (x, e_h) has no common Lyapunov function: {err}"
                )),
                None,
            )
        }
    };
    let (growth, proof) = if solved {
        (None, None)
    } else {
        (
            Some(periodic_growth(&core_mats, &core_vertex_ids)),
            infeasibility_proof(&core_mats),
        )
    };
    let min_eig_p = p.clone().symmetric_eigenvalues().min();
    let mut wl = (f64::NEG_INFINITY, 0usize);
    for (i, a) in mats.iter().enumerate() {
        let q = a.transpose() * &p + &p * a;
        let m = max_sym_eig(&q);
        if m > wl.0 {
            wl = (m, i);
        }
    }
    let decay = if min_eig_p > 0.0 {
        decay_rate(&p, &mats)?
    } else {
        f64::NAN
    };
    let core_decay = if solved {
        decay_rate(&submatrix(&p, &core), &core_mats)?
    } else {
        f64::NAN
    };
    // the membership grid: w per observer on the simplex, W = w wᵀ
    let r = lp.plant.r();
    let gains = distinct_gains(lp.gains);
    let per_point = lp.plant.vertices.len() * gains.len();
    let mut step = 1.0;
    let mut grid = simplex_grid(r, 1);
    for g in [4usize, 3, 2] {
        let pts = simplex_grid(r, g);
        let count = pts
            .len()
            .checked_pow(members.len() as u32)
            .and_then(|c| c.checked_mul(per_point));
        if count.is_some_and(|c| c <= SWITCHED_GRID_LIMIT) {
            grid = pts;
            step = 1.0 / g as f64;
            break;
        }
    }
    let ws: Vec<DMatrix<f64>> = grid
        .iter()
        .map(|w| {
            let v = nalgebra::DVector::from_column_slice(w);
            &v * v.transpose()
        })
        .collect();
    let combos = ws.len().pow(members.len() as u32);
    let (mut worst_grid, mut grid_decay, mut grid_points) = (f64::NEG_INFINITY, f64::INFINITY, 0);
    let mut grid_real = f64::NEG_INFINITY;
    for v in 0..lp.plant.vertices.len() {
        for &c in &gains {
            for mut idx in 0..combos {
                let mut w = Vec::with_capacity(members.len());
                for _ in 0..members.len() {
                    w.push(ws[idx % ws.len()].clone());
                    idx /= ws.len();
                }
                let a = mode_matrix(lp, &members, mode, v, c, &w)?;
                grid_real = grid_real.max(max_real_part(&a)?);
                let q = a.transpose() * &p + &p * &a;
                worst_grid = worst_grid.max(max_sym_eig(&q));
                if min_eig_p > 0.0 {
                    grid_decay = grid_decay.min(generalized_eig_range(&(-q), &p)?.0);
                }
                grid_points += 1;
            }
        }
    }
    let verified =
        solved && min_eig_p > 0.0 && wl.0 < 0.0 && worst_grid < 0.0 && decay > 0.0 && hurwitz;
    Ok(ModeCertificate {
        mode,
        vertices: verts.len(),
        core_vertices: core_mats.len(),
        hurwitz,
        worst_vertex: stripped(&verts[worst.1]),
        worst_vertex_real_part: worst.0,
        worst_vertex_eigenvalues: worst.2,
        solved,
        failure,
        p,
        epsilon,
        core_decay,
        decay,
        worst_lyapunov_eigenvalue: wl.0,
        worst_lyapunov_vertex: stripped(&verts[wl.1]),
        min_eig_p,
        grid_points,
        grid_step: step,
        worst_grid_eigenvalue: worst_grid,
        grid_decay,
        grid_worst_real_part: grid_real,
        hull_worst_real_part: hull.0,
        periodic_growth: growth,
        infeasibility_proof: proof,
        hull_chord: (hull.0 > f64::NEG_INFINITY).then(|| HullChord {
            from: core_vertex_ids[hull.1].clone(),
            to: core_vertex_ids[hull.2].clone(),
            theta: hull.3,
        }),
        verified,
        lmi,
    })
}

/// log₁₀ ε in [−8, 2] minimising `cost` (a grid of step 1/4, then golden section around the
/// best point); non-finite costs count as +∞.
fn best_log_eps(cost: &dyn Fn(f64) -> f64) -> f64 {
    let c = |le: f64| {
        let v = cost(le);
        if v.is_finite() {
            v
        } else {
            f64::INFINITY
        }
    };
    let mut best = (f64::INFINITY, 0.0);
    for q in 0..=40 {
        let le = -8.0 + 0.25 * q as f64;
        let v = c(le);
        if v < best.0 {
            best = (v, le);
        }
    }
    let (mut lo, mut hi) = (best.1 - 0.25, best.1 + 0.25);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..20 {
        let (a, b) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if c(a) < c(b) {
            hi = b;
        } else {
            lo = a;
        }
    }
    let mid = 0.5 * (lo + hi);
    if c(mid) < best.0 {
        mid
    } else {
        best.1
    }
}

/// What the common-ε search needs of one mode: its vertex matrices and `P(ε)`'s pieces, or
/// `None` when its core has no common P.
struct ModePieces {
    mats: Vec<DMatrix<f64>>,
    core: Vec<usize>,
    p_core: DMatrix<f64>,
    others: Vec<(usize, DMatrix<f64>)>,
}

impl ModePieces {
    fn p(&self, eps: f64) -> DMatrix<f64> {
        let others: Vec<(usize, &DMatrix<f64>)> =
            self.others.iter().map(|(o, p)| (*o, p)).collect();
        composite(self.mats[0].nrows(), &self.core, &self.p_core, &others, eps)
    }
}

fn mode_pieces(lp: &SwitchedLoop<'_>, mode: usize) -> Result<Option<ModePieces>, SynthError> {
    let members = loop_members(lp)?;
    let n = lp.plant.n();
    let verts = mode_vertices(lp, &members, mode)?;
    let core = core_indices(n, &members, mode);
    let first: Vec<(usize, usize)> = members.iter().map(|m| m.vertex_pairs[0]).collect();
    let core_mats: Vec<DMatrix<f64>> = verts
        .iter()
        .filter(|v| {
            v.pairs
                .iter()
                .zip(&first)
                .enumerate()
                .all(|(k, (p, f))| k == mode || p == f)
        })
        .map(|v| submatrix(&v.a, &core))
        .collect();
    let Ok(l) = mode_lyapunov(&core_mats) else {
        return Ok(None);
    };
    let others = (0..members.len())
        .filter(|&k| k != mode)
        .map(|k| {
            (
                n + members[..k].iter().map(|m| m.ne).sum::<usize>(),
                lp.bank.hypotheses[k].lyapunov.p.clone(),
            )
        })
        .collect();
    Ok(Some(ModePieces {
        mats: verts.into_iter().map(|v| v.a).collect(),
        core,
        p_core: l.p,
        others,
    }))
}

/// The ε (one for every mode) that minimises the dwell time `ln μ / λ` of `P_h(ε)`; `None`
/// when some mode's core has no common P.
fn common_eps(lp: &SwitchedLoop<'_>) -> Result<Option<f64>, SynthError> {
    let mut pieces = Vec::new();
    for h in 0..lp.bank.hypotheses.len() {
        match mode_pieces(lp, h)? {
            Some(p) => pieces.push(p),
            None => return Ok(None),
        }
    }
    let dwell_at = |le: f64| {
        let eps = 10f64.powf(le);
        let ps: Vec<DMatrix<f64>> = pieces.iter().map(|m| m.p(eps)).collect();
        let mut lam = f64::INFINITY;
        for (m, p) in pieces.iter().zip(&ps) {
            lam = lam.min(decay_one_factor(p, &m.mats).unwrap_or(f64::NEG_INFINITY));
        }
        if lam.is_nan() || lam <= 0.0 {
            return f64::INFINITY;
        }
        let mut mu = 1.0f64;
        for a in &ps {
            for b in &ps {
                mu = mu.max(generalized_eig_range(a, b).map_or(f64::INFINITY, |r| r.1));
            }
        }
        mu.ln() / lam
    };
    let le = best_log_eps(&dwell_at);
    Ok(dwell_at(le).is_finite().then(|| 10f64.powf(le)))
}

/// Certifies every mode (METHOD.md §10c) and, when all are verified, the Hespanha–Morse dwell
/// time from their `P_h` and `λ_h` ([`dwell_time`]), with the one ε (the weight of the other
/// observers' certificates in every `P_h`) that minimises it. A mode that fails is reported
/// with its least stable vertex and the margin of the best common P; no dwell time is then
/// claimed.
pub fn certify_switched(lp: &SwitchedLoop<'_>) -> Result<SwitchedCertificate, SynthError> {
    let mut modes = Vec::with_capacity(lp.bank.hypotheses.len());
    let mut notes = Vec::new();
    let eps = common_eps(lp)?;
    for h in 0..lp.bank.hypotheses.len() {
        let m = certify_mode(lp, h, eps)?;
        if !m.verified {
            let sensors: Vec<usize> = lp.bank.hypotheses[h]
                .sensors
                .iter()
                .map(|s| s + 1)
                .collect();
            let v = &m.worst_lyapunov_vertex;
            let one =
                |p: &[(usize, usize)]| p.iter().map(|(j, l)| (j + 1, l + 1)).collect::<Vec<_>>();
            let mut note = format!(
                "mode {} (faulty sensors {sensors:?}) is not certified: {}. Every vertex is {} (max Re λ = {:.3e} at plant vertex {}, observer pairs {:?}); frozen memberships on the grid: max Re λ = {:.3e}",
                h + 1,
                m.failure.clone().unwrap_or_else(|| "the f64 re-check failed".into()),
                if m.hurwitz { "Hurwitz" } else { "not Hurwitz" },
                m.worst_vertex_real_part,
                m.worst_vertex.vertex + 1,
                one(&m.worst_vertex.pairs),
                m.grid_worst_real_part,
            );
            if let Some(c) = &m.hull_chord {
                note.push_str(&format!(
                    "; on the chord between core vertices (plant {}, pair {:?}) and (plant {}, pair {:?}) at θ = {:.3} max Re λ = {:.3e}{}",
                    c.from.vertex + 1,
                    (c.from.pair.0 + 1, c.from.pair.1 + 1),
                    c.to.vertex + 1,
                    (c.to.pair.0 + 1, c.to.pair.1 + 1),
                    c.theta,
                    m.hull_worst_real_part,
                    if m.hull_worst_real_part >= 0.0 {
                        " (so no common quadratic Lyapunov function of these vertices exists)"
                    } else {
                        ""
                    }
                ));
            }
            if let Some(g) = &m.periodic_growth {
                note.push_str(&format!(
                    "; switching periodically between core vertices (plant {}, pair {:?}) for {} s and (plant {}, pair {:?}) for {} s grows at {:.3e} 1/s{}",
                    g.from.vertex + 1,
                    (g.from.pair.0 + 1, g.from.pair.1 + 1),
                    g.t_from,
                    g.to.vertex + 1,
                    (g.to.pair.0 + 1, g.to.pair.1 + 1),
                    g.t_to,
                    g.rate,
                    if g.rate > 0.0 {
                        " (so no common quadratic Lyapunov function of these vertices exists)"
                    } else {
                        ""
                    }
                ));
            }
            if let Some(d) = &m.infeasibility_proof {
                note.push_str(&format!(
                    "; dual multipliers X_v ⪰ 0 give λ_min(Σ He(A_v X_v)) / λ_max(Σ X_v) = {:.3e} in f64, rounding bound {:.1e}{}",
                    d.ratio,
                    d.rounding,
                    if d.proof {
                        " (above it: a proof, by the theorem of alternatives, that no common quadratic Lyapunov function of the core's vertices exists)"
                    } else {
                        " (not above it: no proof)"
                    }
                ));
            }
            note.push_str(&format!(
                "; the best P with I ⪯ P ⪯ {:.0e} I leaves λ_max(He(P A)) = {:.3e} (at plant vertex {}, gain {}, pairs {:?}), V growing at up to {:.3e} 1/s",
                SWITCHED_P_BOUND,
                m.worst_lyapunov_eigenvalue,
                v.vertex + 1,
                v.gain + 1,
                one(&v.pairs),
                -m.decay,
            ));
            notes.push(note);
        }
        modes.push(m);
    }
    let certified = modes.iter().all(|m| m.verified);
    let dwell = if certified {
        let ps: Vec<DMatrix<f64>> = modes.iter().map(|m| m.p.clone()).collect();
        let ds: Vec<f64> = modes.iter().map(|m| m.decay).collect();
        Some(dwell_time(&ps, &ds)?)
    } else {
        None
    };
    Ok(SwitchedCertificate {
        modes,
        certified,
        dwell,
        notes,
    })
}
