//! Static output-feedback PDC controller `u = Σ_k μ̂_k K_k y_c` designed on the
//! estimated-premise loop `A_j + B_j K_k C` (METHOD.md §5), by the Crusius–Trofino
//! linearisation: `Q ≻ 0`, `C_r Q = M C_r`, `F_k = K_{r,k} M`,
//! `G_jk = He(A_j Q + B_j F_k C_r) + 2αQ`, `K_k = F_k M⁻¹ W_c⁺` with `C = W_c C_r`, and the
//! double sum `Σ_j Σ_k μ̂_j μ̂_k G_jk ≺ 0` replaced by one of the [`Relaxation`]s.
//! With `C = I` this is the standard PDC state-feedback LMI.
//!
//! Where Crusius–Trofino is conservative: `C_r Q = M C_r` forces the rows of `C_r` to span a
//! `Q`-invariant subspace (for one output, `C_rᵀ` is an eigenvector of `Q`), a restriction of the
//! Lyapunov matrix that the SOF problem does not have. Example: Tanaka & Wang's pendulum with
//! `C = [1 0.5]`: all-pairs certifies at most α ≈ 0.40 here, while the common gain
//! `K = 2939.65` has a common Lyapunov matrix with decay 0.886 (found by
//! [`crate::analysis::decay_rate`] on its two closed-loop vertices). With `C = I` (state feedback)
//! the restriction is void and the conditions are the usual PDC ones.
//!
//! Feasibility is decided by a margin search in scaled coordinates (see
//! [`design_controller_robust`]), never by a solver failure.

use crate::relaxation::{conditions, Condition};
use crate::{LmiReport, SynthError};
use lmi::{Expr, Problem, Var};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

pub use crate::relaxation::Relaxation;

/// Controller options.
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerOptions {
    /// Rule-pair conditions (see [`Relaxation`]).
    pub relaxation: Relaxation,
    /// Decay rate α (1/s) of the estimated-premise loop.
    pub decay: f64,
    /// Find the largest α by bisection instead (then `decay` is ignored).
    pub max_decay: bool,
    /// Strict-LMI margin. In the scaled problem (`Q ⪯ I`) it is relative to `λ_max(Q)`.
    pub margin: f64,
    /// Bound on `‖F̂_k‖` in the scaled coordinates of the margin search (inputs scaled so that
    /// `max ‖B̂_j‖ = max ‖A_j‖`, `C_r` to unit norm, `Q ⪯ I`). It keeps the search bounded when
    /// the best margin is only approached as the gains grow; answers say when it was active.
    pub gain_cap: f64,
}

impl Default for ControllerOptions {
    fn default() -> Self {
        Self {
            relaxation: Relaxation::AllPairs,
            decay: 0.5,
            max_decay: false,
            margin: 1e-7,
            gain_cap: 1e6,
        }
    }
}

/// What stopped the decay-rate bisection (`max_decay`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DecayLimitReason {
    /// At `next_alpha` the conditions are infeasible: the largest margin is below the required
    /// one and the gain bound was not active (the limit of the LMI condition itself).
    Infeasible,
    /// At `next_alpha` the largest margin is positive but below the required strict margin
    /// (`2 × margin`): a certificate would be too ill-conditioned to trust.
    Margin,
    /// At `next_alpha` no margin within the gain bound `gain_cap`, which was active: larger
    /// gains might certify more.
    GainCap,
    /// At `next_alpha` the solver or the f64 re-check failed (neither answer is certain).
    NumericalFailure,
    /// The bisection reached its upper bound on α without failing.
    DecayBound,
}

/// The bisection's limit: the smallest α tried that was not certified, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DecayLimit {
    /// Why `next_alpha` was not certified.
    pub reason: DecayLimitReason,
    /// The smallest α (above the reported one) that was tried and not certified.
    pub next_alpha: f64,
    /// The largest margin found there (scaled problem), when the solver answered.
    pub margin: Option<f64>,
    /// Words for the report.
    pub detail: String,
}

/// A designed controller.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ControllerDesign {
    /// Gains K_k (m × p), one per rule.
    #[serde(rename = "K", with = "tsmodel::rows::list")]
    pub k: Vec<DMatrix<f64>>,
    /// Decay rate α certified on the estimated-premise loop.
    pub alpha: f64,
    /// Relaxation used.
    pub relaxation: Relaxation,
    /// Bound t on ‖F_k‖ (the objective) in the formulation that produced the gains: the
    /// unscaled one (`Q ⪰ I`) or the scaled one (`Q ⪯ I`, `‖F̂_k‖`), see `scaled`.
    pub gain_bound: f64,
    /// The gains come from the scaled formulation (margin search, `Q ⪯ I`) rather than the
    /// unscaled one (`Q ⪰ I`, minimal gain bound), which is tried first at a fixed decay rate.
    #[serde(default)]
    pub scaled: bool,
    /// The strict margin of the returned conditions in the formulation that produced them.
    #[serde(default)]
    pub margin: f64,
    /// With `max_decay`: what limited the bisection.
    #[serde(default)]
    pub limit: Option<DecayLimit>,
    /// C_r (full-row-rank factor of C).
    #[serde(with = "tsmodel::rows")]
    pub c_r: DMatrix<f64>,
    /// W_c (C = W_c C_r).
    #[serde(with = "tsmodel::rows")]
    pub w_c: DMatrix<f64>,
    /// Eigenvalues of A_j + B_j K_k C for every pair, `[j][k][…]` as `[re, im]`.
    pub loop_eigenvalues: Vec<Vec<Vec<[f64; 2]>>>,
    /// The Lyapunov matrix Q = P⁻¹ of the certificate (`V = xᵀ Q⁻¹ x`).
    #[serde(rename = "Q", with = "tsmodel::rows")]
    pub q: DMatrix<f64>,
    /// The independent closed-loop check of the returned gains and Q (see
    /// [`closed_loop_check`]).
    pub closed_loop_check: ClosedLoopCheck,
    /// LMI statistics of the final solve.
    pub lmi: LmiReport,
    /// LMI solves (bisection steps included).
    pub solves: usize,
}

/// `C = W_c C_r` with `C_r` of full row rank (q = rank C), by SVD: `W_c = U_q`,
/// `C_r = Σ_q V_qᵀ`, so `W_c⁺ = W_cᵀ`.
pub fn row_rank_factor(c: &DMatrix<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
    let q = tsmodel::linalg::rank(c, 1e-12).max(1);
    let svd = c.clone().svd(true, true);
    let (u, vt) = (svd.u.expect("U requested"), svd.v_t.expect("Vᵀ requested"));
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let w_c = DMatrix::from_fn(c.nrows(), q, |i, k| u[(i, order[k])]);
    let c_r = DMatrix::from_fn(q, c.ncols(), |k, j| {
        svd.singular_values[order[k]] * vt[(order[k], j)]
    });
    (w_c, c_r)
}

fn check(
    a: &[DMatrix<f64>],
    b: &[DMatrix<f64>],
    c: &DMatrix<f64>,
    opts: &ControllerOptions,
) -> Result<(), SynthError> {
    let n = crate::analysis::check_vertices(STEP, a)?;
    let bad = |what: String| SynthError::Dimension {
        step: STEP.into(),
        what,
    };
    if b.len() != a.len() {
        return Err(bad(format!("{} A_j but {} B_j", a.len(), b.len())));
    }
    let m = b[0].ncols();
    if b.iter().any(|bj| bj.shape() != (n, m)) || m == 0 {
        return Err(bad(format!("every B_j must be {n}×{m}")));
    }
    if c.ncols() != n || c.nrows() == 0 {
        return Err(bad(format!(
            "C is {}×{}, expected p×{n}",
            c.nrows(),
            c.ncols()
        )));
    }
    if b.iter()
        .chain([c])
        .any(|m| m.iter().any(|v| !v.is_finite()))
    {
        return Err(SynthError::NonFinite {
            step: STEP.into(),
            what: "B or C".into(),
        });
    }
    if !(opts.decay.is_finite()
        && opts.decay >= 0.0
        && opts.margin.is_finite()
        && opts.margin >= 0.0)
    {
        return Err(SynthError::Invalid {
            step: STEP.into(),
            what: format!(
                "decay = {} and margin = {} must be finite and ≥ 0",
                opts.decay, opts.margin
            ),
        });
    }
    if !(opts.gain_cap.is_finite() && opts.gain_cap > 0.0) {
        return Err(SynthError::Invalid {
            step: STEP.into(),
            what: format!("gain_cap = {} must be finite and > 0", opts.gain_cap),
        });
    }
    if let Relaxation::Subdivision(l) = opts.relaxation {
        if l > crate::relaxation::MAX_SUBDIVISION_LEVEL {
            return Err(SynthError::Invalid {
                step: STEP.into(),
                what: format!(
                    "subdivision level {l} above the limit {}",
                    crate::relaxation::MAX_SUBDIVISION_LEVEL
                ),
            });
        }
    }
    if let Relaxation::Polya(d) = opts.relaxation {
        if d > crate::relaxation::MAX_POLYA_DEGREE {
            return Err(SynthError::Invalid {
                step: STEP.into(),
                what: format!(
                    "Pólya degree {d} above the limit {}",
                    crate::relaxation::MAX_POLYA_DEGREE
                ),
            });
        }
    }
    Ok(())
}

struct Solved {
    k: Vec<DMatrix<f64>>,
    q: DMatrix<f64>,
    gain_bound: f64,
    margin: f64,
    scaled: bool,
    lmi: LmiReport,
    check: ClosedLoopCheck,
}

/// Subdivisions per axis of the membership simplex in the closed-loop check.
pub const SIMPLEX_GRID: usize = 24;

/// The closed loop of the returned gains checked on a grid of the membership simplex,
/// independently of the relaxation that produced them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoopCheck {
    /// Membership points checked (per vertex combination of the uncertainty).
    pub points: usize,
    /// Subdivisions per axis of the simplex.
    pub grid: usize,
    /// Largest eigenvalue of `He(A_cl(h) Q) + 2αQ`, normalised by `λ_max(Q)`, over the grid
    /// (negative: the Lyapunov inequality holds at every grid point).
    pub worst_lyapunov: f64,
    /// Largest real part of the eigenvalues of `A_cl(h)` over the grid.
    pub worst_abscissa: f64,
    /// The membership vector where `worst_lyapunov` is attained.
    pub worst_at: Vec<f64>,
}

impl ClosedLoopCheck {
    /// The Lyapunov inequality holds at every grid point (which also makes every `A_cl(h)`
    /// there Hurwitz with decay α).
    pub fn passed(&self) -> bool {
        self.worst_lyapunov < 0.0 && self.worst_abscissa < 0.0
    }

    /// The check over the union of two sets of points.
    pub(crate) fn merge(self, other: Self) -> Self {
        let (worst_lyapunov, worst_at) = if other.worst_lyapunov > self.worst_lyapunov {
            (other.worst_lyapunov, other.worst_at)
        } else {
            (self.worst_lyapunov, self.worst_at)
        };
        Self {
            points: self.points + other.points,
            grid: self.grid,
            worst_lyapunov,
            worst_abscissa: self.worst_abscissa.max(other.worst_abscissa),
            worst_at,
        }
    }
}

/// Every point of the simplex `{h ≥ 0, Σ h = 1}` in `r` dimensions whose coordinates are
/// multiples of `1/n`.
pub fn simplex_grid(r: usize, n: usize) -> Vec<Vec<f64>> {
    fn rec(r: usize, left: usize, n: usize, cur: &mut Vec<usize>, out: &mut Vec<Vec<f64>>) {
        if cur.len() + 1 == r {
            cur.push(left);
            out.push(cur.iter().map(|&c| c as f64 / n as f64).collect());
            cur.pop();
            return;
        }
        for c in 0..=left {
            cur.push(c);
            rec(r, left - c, n, cur, out);
            cur.pop();
        }
    }
    let mut out = Vec::new();
    if r > 0 {
        rec(r, n, n, &mut Vec::new(), &mut out);
    }
    out
}

/// The estimated-premise closed loop `A_cl(h) = Σ_j Σ_k h_j h_k (A_j + B_j K_k C)` (METHOD.md §5)
/// checked at every point of a grid of the membership simplex: the quadratic Lyapunov
/// inequality `He(A_cl(h) Q) + 2αQ ≺ 0` with the returned `Q` (equivalent, by congruence with
/// `P = Q⁻¹`, to `A_clᵀ P + P A_cl + 2αP ≺ 0`) and the eigenvalues of `A_cl(h)`.
///
/// This uses only the returned gains and `Q`, never the relaxation's conditions, so it catches a
/// relaxation that is not a sufficient condition for the double sum. A grid is not a proof
/// between its points; the LMIs (re-checked in f64) are the proof, this is the cross-check.
///
/// # Errors
/// [`SynthError::Eigen`] when an eigenvalue iteration does not converge.
pub fn closed_loop_check(
    a: &[DMatrix<f64>],
    b: &[DMatrix<f64>],
    c: &DMatrix<f64>,
    k: &[DMatrix<f64>],
    q: &DMatrix<f64>,
    alpha: f64,
    grid: usize,
) -> Result<ClosedLoopCheck, SynthError> {
    const STEP: &str = "closed-loop check";
    let eig_err = |what: &str| SynthError::Eigen {
        step: STEP.into(),
        what: what.into(),
    };
    let r = a.len();
    let pairs: Vec<Vec<DMatrix<f64>>> = (0..r)
        .map(|j| k.iter().map(|kk| &a[j] + &b[j] * kk * c).collect())
        .collect();
    let q_scale = tsmodel::linalg::eigenvalues(q)
        .ok_or_else(|| eig_err("Q"))?
        .iter()
        .map(|z| z.re.abs())
        .fold(f64::MIN_POSITIVE, f64::max);
    let mut check = ClosedLoopCheck {
        points: 0,
        grid,
        worst_lyapunov: f64::NEG_INFINITY,
        worst_abscissa: f64::NEG_INFINITY,
        worst_at: Vec::new(),
    };
    for h in simplex_grid(r, grid) {
        let mut acl = DMatrix::zeros(q.nrows(), q.ncols());
        for j in 0..r {
            for kk in 0..r {
                let w = h[j] * h[kk];
                if w != 0.0 {
                    acl += &pairs[j][kk] * w;
                }
            }
        }
        let aq = &acl * q;
        let lyap = &aq + aq.transpose() + q * (2.0 * alpha);
        let worst = lyap
            .symmetric_eigenvalues()
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
            / q_scale;
        let abscissa =
            tsmodel::linalg::spectral_abscissa(&acl).ok_or_else(|| eig_err("A_cl(h)"))?;
        check.points += 1;
        check.worst_abscissa = check.worst_abscissa.max(abscissa);
        if worst.is_nan() || worst > check.worst_lyapunov {
            check.worst_lyapunov = worst;
            check.worst_at = h;
        }
    }
    Ok(check)
}

/// One realisation of every rule's matrices: `(A_j, B_j)` for j = 1..r.
type Scenario = (Vec<DMatrix<f64>>, Vec<DMatrix<f64>>);

const STEP: &str = "controller";

/// The problem in the coordinates it is solved in: `B_j F_k C_r = B̂_j F̂_k Ĉ_r` with
/// `B̂_j = B_j · max‖A‖/max‖B‖` and `Ĉ_r = C_r / σ_max(C_r)`, so `F = kappa · F̂`.
struct Coordinates {
    scenarios: Vec<Scenario>,
    c_r: DMatrix<f64>,
    kappa: f64,
}

impl Coordinates {
    fn unscaled(scenarios: &[Scenario], c_r: &DMatrix<f64>) -> Self {
        Self {
            scenarios: scenarios.to_vec(),
            c_r: c_r.clone(),
            kappa: 1.0,
        }
    }

    fn scaled(scenarios: &[Scenario], c_r: &DMatrix<f64>) -> Self {
        let max_norm = |f: &dyn Fn(&Scenario) -> f64| scenarios.iter().map(f).fold(0.0, f64::max);
        let ka = max_norm(&|(a, _)| a.iter().map(|m| m.norm()).fold(0.0, f64::max));
        let kb = max_norm(&|(_, b)| b.iter().map(|m| m.norm()).fold(0.0, f64::max));
        let beta = if ka > 0.0 && kb > 0.0 { ka / kb } else { 1.0 };
        let sigma = c_r.norm();
        let sigma = if sigma > 0.0 { sigma } else { 1.0 };
        Self {
            scenarios: scenarios
                .iter()
                .map(|(a, b)| (a.clone(), b.iter().map(|bj| bj * beta).collect()))
                .collect(),
            c_r: c_r / sigma,
            kappa: beta / sigma,
        }
    }
}

/// Which problem to build.
#[derive(Clone, Copy)]
enum Mode {
    /// The original formulation: `Q ⪰ I`, conditions `≺ −margin I`, minimise `t ≥ ‖F_k‖`.
    Unscaled { margin: f64 },
    /// The margin search: `Q ⪯ I`, `Q ⪰ sI`, conditions `⪯ −sI`, `s ≤ 1`, `‖F̂_k‖ ≤ cap`,
    /// maximise `s`. Always feasible (s may be negative), so its answer decides feasibility.
    Margin { cap: f64 },
    /// A design with a known margin: `Q ⪯ I`, `Q ⪰ sI`, conditions `≺ −sI`,
    /// `‖F̂_k‖ ≤ t ≤ cap`, minimise `t`.
    Design { s: f64, cap: f64 },
}

struct Built {
    prob: Problem,
    q: Var,
    m: Var,
    f: Vec<Var>,
    s: Option<Var>,
    t: Option<Var>,
    conds: Vec<Condition>,
}

fn build(
    co: &Coordinates,
    alpha: f64,
    relaxation: Relaxation,
    mode: Mode,
) -> Result<Built, SynthError> {
    let e = |source| SynthError::Lmi {
        step: "controller LMIs".into(),
        source,
    };
    let (a0, b0) = &co.scenarios[0];
    let (n, m, q, r) = (a0[0].nrows(), b0[0].ncols(), co.c_r.nrows(), a0.len());
    let mut prob = Problem::new();
    let qv = prob.symmetric("Q", n);
    let mv = prob.full("M", q, q);
    let f: Vec<_> = (0..r)
        .map(|k| prob.full(&format!("F{}", k + 1), m, q))
        .collect();
    let qe = qv.expr();
    let eye = |k: usize| DMatrix::<f64>::identity(k, k);
    prob.equal(
        "C_r Q = M C_r",
        &qe.lmul(&co.c_r).map_err(&e)?,
        &mv.expr().rmul(&co.c_r).map_err(&e)?,
    )
    .map_err(&e)?;
    let mut conds = Vec::new();
    for (si, (a, b)) in co.scenarios.iter().enumerate() {
        let mut g = Vec::with_capacity(r);
        for j in 0..r {
            let mut row = Vec::with_capacity(r);
            for fk in &f {
                let gjk = qe
                    .lmul(&a[j])
                    .and_then(|x| x.add(&fk.expr().rmul(&co.c_r)?.lmul(&b[j])?))
                    .and_then(|x| x.he())
                    .and_then(|x| x.add(&qe.scale(2.0 * alpha)))
                    .map_err(&e)?;
                row.push(gjk);
            }
            g.push(row);
        }
        let tag = if co.scenarios.len() > 1 {
            format!(" (vertex combination {})", si + 1)
        } else {
            String::new()
        };
        conds.extend(conditions(relaxation, &g, n, &mut prob, &tag).map_err(&e)?);
    }
    let gain_block = |bound: &Expr, fk: &Var| {
        // ‖F_k‖ ≤ bound  ⇔  [[bound I, F_kᵀ], [F_k, bound I]] ⪰ 0
        let ti_q = bound.kron_left(&eye(q));
        let ti_m = bound.kron_left(&eye(m));
        Expr::sym_block(&[vec![Some(&ti_q)], vec![Some(&fk.expr()), Some(&ti_m)]])
            .map(|blk| blk.neg())
    };
    let s_var;
    let t_var;
    match mode {
        Mode::Unscaled { margin } => {
            // Q ⪰ I fixes the scale (the conditions are homogeneous in (Q, M, F_k)).
            prob.positive_definite("Q ⪰ I", qe.clone(), 1.0)
                .map_err(&e)?;
            for c in &conds {
                prob.negative_definite(&c.name, c.expr.clone(), margin)
                    .map_err(&e)?;
            }
            let t = prob.scalar("t");
            for (k, fk) in f.iter().enumerate() {
                prob.negative_semidefinite(
                    &format!("‖F_{}‖ ≤ t", k + 1),
                    gain_block(&t.expr(), fk).map_err(&e)?,
                )
                .map_err(&e)?;
            }
            prob.minimize(t.expr()).map_err(&e)?;
            s_var = None;
            t_var = Some(t);
        }
        Mode::Margin { cap } => {
            let s = prob.scalar("s");
            let sigma = prob.scalar("σ");
            let si = |v: &Var, k: usize| v.expr().kron_left(&eye(k));
            prob.negative_semidefinite("Q ⪯ I", qe.sub(&Expr::identity(n)).map_err(&e)?)
                .map_err(&e)?;
            prob.negative_semidefinite("Q ⪰ sI", si(&s, n).sub(&qe).map_err(&e)?)
                .map_err(&e)?;
            prob.negative_semidefinite("Q ⪰ σI", si(&sigma, n).sub(&qe).map_err(&e)?)
                .map_err(&e)?;
            for c in &conds {
                let k = c.expr.rows();
                prob.negative_semidefinite(
                    &format!("{} (margin s)", c.name),
                    c.expr.add(&si(&s, k)).map_err(&e)?,
                )
                .map_err(&e)?;
            }
            prob.at_most("s ≤ 1", s.expr(), 1.0).map_err(&e)?;
            // ‖F̂_k‖ ≤ cap·σ with Q ⪰ σI bounds the scaled gain ‖F̂_k M⁻¹‖ by cap (state
            // feedback: M = Q); linear in (F̂_k, σ), and σ = 0, F̂ = 0 keeps it feasible.
            let bound = sigma.expr().scale(cap);
            for (k, fk) in f.iter().enumerate() {
                prob.negative_semidefinite(
                    &format!("‖F̂_{}‖ ≤ gain_cap·σ", k + 1),
                    gain_block(&bound, fk).map_err(&e)?,
                )
                .map_err(&e)?;
            }
            prob.maximize(s.expr()).map_err(&e)?;
            s_var = Some(s);
            t_var = Some(sigma);
        }
        Mode::Design { s, cap } => {
            prob.negative_semidefinite("Q ⪯ I", qe.sub(&Expr::identity(n)).map_err(&e)?)
                .map_err(&e)?;
            prob.positive_definite("Q ≻ 0", qe.clone(), s).map_err(&e)?;
            for c in &conds {
                prob.negative_definite(&c.name, c.expr.clone(), s)
                    .map_err(&e)?;
            }
            let t = prob.scalar("t");
            for (k, fk) in f.iter().enumerate() {
                prob.negative_semidefinite(
                    &format!("‖F̂_{}‖ ≤ t", k + 1),
                    gain_block(&t.expr(), fk).map_err(&e)?,
                )
                .map_err(&e)?;
            }
            prob.at_most("t ≤ gain_cap", t.expr(), cap).map_err(&e)?;
            prob.minimize(t.expr()).map_err(&e)?;
            s_var = None;
            t_var = Some(t);
        }
    }
    Ok(Built {
        prob,
        q: qv,
        m: mv,
        f,
        s: s_var,
        t: t_var,
        conds,
    })
}

/// Gains, Q and the closed-loop check of a solution.
type Extracted = (Vec<DMatrix<f64>>, DMatrix<f64>, ClosedLoopCheck);

/// The gains and Q of a solution, checked on the closed loop (original matrices) at `alpha`.
/// `None` when M is singular.
fn extract(
    built: &Built,
    sol: &lmi::Solution,
    co: &Coordinates,
    w_c: &DMatrix<f64>,
    scenarios: &[Scenario],
    c: &DMatrix<f64>,
    alpha: f64,
) -> Result<Option<Extracted>, SynthError> {
    let Some(m_inv) = sol.value(&built.m).try_inverse() else {
        return Ok(None);
    };
    let w_pinv = w_c.transpose();
    let k: Vec<DMatrix<f64>> = built
        .f
        .iter()
        .map(|fk| sol.value(fk) * co.kappa * &m_inv * &w_pinv)
        .collect();
    let q = sol.value(&built.q);
    // Soundness before claims: the returned gains must pass the closed-loop check on every
    // vertex combination, whatever the relaxation said.
    let mut check: Option<ClosedLoopCheck> = None;
    for (a, b) in scenarios {
        let this = closed_loop_check(a, b, c, &k, &q, alpha, SIMPLEX_GRID)?;
        check = Some(match check {
            None => this,
            Some(acc) => acc.merge(this),
        });
    }
    Ok(Some((k, q, check.expect("at least one scenario"))))
}

fn lmi_report(sol: &lmi::Solution, conds: usize) -> LmiReport {
    let mut lmi = LmiReport::from_solution(sol);
    lmi.lmis = conds;
    lmi
}

/// The solve in the original formulation (as shipped before the scaled search): kept first at a
/// fixed decay rate so designs that it certifies are unchanged.
fn solve_unscaled(
    scenarios: &[Scenario],
    c: &DMatrix<f64>,
    w_c: &DMatrix<f64>,
    c_r: &DMatrix<f64>,
    alpha: f64,
    opts: &ControllerOptions,
) -> Result<Option<Solved>, SynthError> {
    let co = Coordinates::unscaled(scenarios, c_r);
    let built = build(
        &co,
        alpha,
        opts.relaxation,
        Mode::Unscaled {
            margin: opts.margin,
        },
    )?;
    let sol = crate::solve_recentred(&built.prob).map_err(SynthError::lmi("controller LMIs"))?;
    let lmi = lmi_report(&sol, built.conds.len());
    if !lmi.verified {
        return Ok(None);
    }
    let Some((k, q, check)) = extract(&built, &sol, &co, w_c, scenarios, c, alpha)? else {
        return Ok(None);
    };
    if !check.passed() {
        return Ok(None);
    }
    Ok(Some(Solved {
        k,
        q,
        gain_bound: sol.scalar(built.t.as_ref().expect("objective t")),
        margin: opts.margin,
        scaled: false,
        lmi,
        check,
    }))
}

/// The answer of the margin search at one decay rate.
enum Probe {
    /// Certified: margin `s`, and the design at the search's own point.
    Feasible { s: f64, solved: Box<Solved> },
    /// The solver answered and the largest margin is below the required one.
    Infeasible {
        s: f64,
        cap_active: bool,
        report: Box<LmiReport>,
    },
    /// No answer either way.
    Failed {
        what: String,
        report: Option<Box<LmiReport>>,
    },
}

fn tight(prob: &Problem) -> Problem {
    let mut p = prob.clone();
    p.settings.tol_feas = 1e-10;
    p.settings.tol_gap_abs = 1e-10;
    p.settings.tol_gap_rel = 1e-10;
    p
}

fn largest_eigenvalue(m: &DMatrix<f64>) -> f64 {
    let sym = (m + m.transpose()) * 0.5;
    sym.symmetric_eigenvalues()
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Maximises the margin `s` of the conditions at `alpha` in the scaled coordinates. The answer
/// is monotone in `alpha` (the conditions grow by `2αQ`, `Q ⪰ 0`) and in the relaxation
/// (a point of all-pairs with margin `s` satisfies Tuan's, Liu–Zhang's and Pólya's conditions
/// with margin `s`), so bisection on it is monotone.
#[allow(clippy::too_many_arguments)]
fn probe(
    scenarios: &[Scenario],
    c: &DMatrix<f64>,
    w_c: &DMatrix<f64>,
    co: &Coordinates,
    alpha: f64,
    opts: &ControllerOptions,
) -> Result<Probe, SynthError> {
    let built = build(
        co,
        alpha,
        opts.relaxation,
        Mode::Margin { cap: opts.gain_cap },
    )?;
    let e = |source| SynthError::Lmi {
        step: "controller LMIs".into(),
        source,
    };
    let mut sol = tight(&built.prob).solve().map_err(&e)?;
    if !sol.status.has_point() {
        sol = built.prob.solve().map_err(&e)?;
    }
    let report = lmi_report(&sol, built.conds.len());
    if !sol.status.has_point() {
        return Ok(Probe::Failed {
            what: format!(
                "the margin search at α = {alpha} ended with solver status '{}'",
                sol.status
            ),
            report: Some(Box::new(report)),
        });
    }
    let s = sol.scalar(built.s.as_ref().expect("margin variable"));
    let f_norm = built
        .f
        .iter()
        .map(|fk| {
            let v = sol.value(fk);
            v.singular_values().iter().copied().fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    let sigma = sol.scalar(built.t.as_ref().expect("σ"));
    let cap_active = f_norm >= 0.99 * opts.gain_cap * sigma && f_norm > 0.0;
    let required = 2.0 * opts.margin;
    if !(s > 0.0 && s >= required) {
        return Ok(Probe::Infeasible {
            s,
            cap_active,
            report: Box::new(report),
        });
    }
    // our own f64 check of the conditions themselves (not the shifted ones) at the point
    let worst = built
        .conds
        .iter()
        .map(|cnd| largest_eigenvalue(&cnd.expr.eval(&sol.x)))
        .fold(f64::NEG_INFINITY, f64::max);
    let q_min = -largest_eigenvalue(&-sol.value(&built.q));
    // C_r Q = M C_r is what makes K = F M⁻¹ W_c⁺ exact (Crusius–Trofino)
    let q_val = sol.value(&built.q);
    let eq_residual = (&co.c_r * &q_val - sol.value(&built.m) * &co.c_r).amax();
    let eq_ok = eq_residual <= 1e-8 * q_val.amax().max(1e-300);
    if !(worst < 0.0 && q_min > 0.0 && eq_ok) {
        return Ok(Probe::Failed {
            what: format!(
                "the margin search at α = {alpha} returned margin {s:e} but its point fails the \
                 f64 re-check (worst condition eigenvalue {worst:e}, λ_min(Q) = {q_min:e}, \
                 |C_r Q − M C_r| = {eq_residual:e})"
            ),
            report: Some(Box::new(report)),
        });
    }
    let Some((k, q, check)) = extract(&built, &sol, co, w_c, scenarios, c, alpha)? else {
        return Ok(Probe::Failed {
            what: format!("the margin search at α = {alpha} returned a singular M"),
            report: Some(Box::new(report)),
        });
    };
    if !check.passed() {
        return Ok(Probe::Failed {
            what: format!(
                "the {} conditions hold at α = {alpha} but the closed loop fails the independent \
                 check at h = {:?} (Lyapunov {:e}, abscissa {:e})",
                opts.relaxation, check.worst_at, check.worst_lyapunov, check.worst_abscissa
            ),
            report: Some(Box::new(report)),
        });
    }
    let mut lmi = report;
    lmi.verified = true;
    lmi.worst_eigenvalue = Some(worst.max(-q_min));
    lmi.first_failure = None;
    Ok(Probe::Feasible {
        s,
        solved: Box::new(Solved {
            k,
            q,
            gain_bound: f_norm,
            margin: -worst.max(-q_min),
            scaled: true,
            lmi,
            check,
        }),
    })
}

/// With the margin `s` known at `alpha`, the design with the smallest `‖F̂_k‖` keeping half of
/// it; `fallback` (the margin search's own point) when that does not verify.
#[allow(clippy::too_many_arguments)]
fn design_with_margin(
    scenarios: &[Scenario],
    c: &DMatrix<f64>,
    w_c: &DMatrix<f64>,
    co: &Coordinates,
    alpha: f64,
    s: f64,
    fallback: Solved,
    opts: &ControllerOptions,
) -> Result<Solved, SynthError> {
    let half = 0.5 * s;
    let built = build(
        co,
        alpha,
        opts.relaxation,
        Mode::Design {
            s: half,
            cap: opts.gain_cap,
        },
    )?;
    let sol = crate::solve_recentred(&built.prob).map_err(SynthError::lmi("controller LMIs"))?;
    let lmi = lmi_report(&sol, built.conds.len());
    if !lmi.verified {
        return Ok(fallback);
    }
    let Some((k, q, check)) = extract(&built, &sol, co, w_c, scenarios, c, alpha)? else {
        return Ok(fallback);
    };
    if !check.passed() {
        return Ok(fallback);
    }
    Ok(Solved {
        k,
        q,
        gain_bound: sol.scalar(built.t.as_ref().expect("objective t")),
        margin: half,
        scaled: true,
        lmi,
        check,
    })
}

/// Less conservative conditions to suggest after `r`.
fn next_relaxations(r: Relaxation) -> String {
    match r {
        Relaxation::AllPairs => "tuan, liu-zhang, polya:D or subdivision:L".into(),
        Relaxation::Tuan => "liu-zhang, polya:D or subdivision:L".into(),
        Relaxation::LiuZhang => "polya:D or subdivision:L".into(),
        Relaxation::KimLee => "liu-zhang, polya:D or subdivision:L".into(),
        Relaxation::Polya(d) => format!("polya:{}", d + 1),
        Relaxation::Subdivision(l) => format!("subdivision:{}", l + 1),
    }
}

fn probe_error(p: Probe, alpha: f64, opts: &ControllerOptions) -> SynthError {
    let stronger = next_relaxations(opts.relaxation);
    match p {
        Probe::Feasible { .. } => unreachable!("only failures become errors"),
        Probe::Infeasible {
            s,
            cap_active,
            report,
        } => {
            let mut hint = if alpha > 0.0 {
                format!("lower the decay rate, use max_decay to find the largest one, or try --relaxation {stronger}")
            } else {
                format!(
                    "no stabilising PDC with a common quadratic Lyapunov function under these \
                     conditions; try --relaxation {stronger}"
                )
            };
            if cap_active {
                hint.push_str(&format!(
                    "; the gain bound was active: raise gain_cap (now {})",
                    opts.gain_cap
                ));
            }
            // `Infeasible` (not a new variant) so the CLI's infeasible path keeps its JSON
            // answer; the deciding solve's statistics are in the status text and the report.
            SynthError::Infeasible {
                step: STEP.into(),
                status: format!(
                    "{} conditions infeasible at decay rate α = {alpha}: the largest margin is \
                     {s:.3e}, required ≥ {:.1e}; margin search: solver status {}, {} iterations, \
                     {:.1} ms{}",
                    opts.relaxation,
                    2.0 * opts.margin,
                    report.status,
                    report.iterations,
                    1e3 * (report.build_seconds + report.solve_seconds),
                    if cap_active {
                        format!(", gain bound gain_cap = {} active", opts.gain_cap)
                    } else {
                        String::new()
                    }
                ),
                failed: None,
                hint,
                report: Some(report),
            }
        }
        Probe::Failed { what, report } => SynthError::NumericalFailure {
            step: STEP.into(),
            what: format!(
                "{} conditions at decay rate α = {alpha}: {what}",
                opts.relaxation
            ),
            report,
            hint: "the answer is unknown, not infeasible: rescale the model (units of states and \
                   inputs) or change the decay rate slightly"
                .into(),
        },
    }
}

/// Designs the SOF PDC gains (METHOD.md §5) on the nominal rule matrices; with `max_decay`
/// bisects α.
///
/// # Errors
/// [`SynthError::Infeasible`] when the conditions are infeasible at the decay rate (or at
/// α = 0 with `max_decay`; the status text carries the deciding solve's statistics), [`SynthError::NumericalFailure`] when the solver gives no answer,
/// and input errors.
pub fn design_controller(
    a: &[DMatrix<f64>],
    b: &[DMatrix<f64>],
    c: &DMatrix<f64>,
    opts: &ControllerOptions,
) -> Result<ControllerDesign, SynthError> {
    design_controller_robust(a, b, &[], c, opts)
}

/// Upper bound of the decay-rate bisection (1/s).
pub const MAX_DECAY_BOUND: f64 = 1e6;

/// As [`design_controller`], with every rule's `(A_j, B_j)` ranging over its polytope
/// `uncertain[j]` (eq. (6)): the conditions are imposed for every combination of one vertex per
/// rule (2^r combinations for two vertices per rule). `uncertain = []`: nominal only.
///
/// Feasibility is decided by the margin search in scaled coordinates (inputs and outputs
/// normalised, `Q ⪯ I`, maximise the margin `s` of the conditions with `‖F̂_k‖ ≤ gain_cap`),
/// which is always feasible, so a solver failure is never reported as infeasibility, and large
/// legitimate gains are found. At a fixed decay rate the original formulation (`Q ⪰ I`,
/// minimal `‖F_k‖`) is tried first and kept when it verifies. With `max_decay` the bisection runs
/// on the margin search, whose answer is monotone in α; the reported α is the largest one
/// certified, with the returned gains, and `limit` says what stopped it.
///
/// # Errors
/// As [`design_controller`].
pub fn design_controller_robust(
    a: &[DMatrix<f64>],
    b: &[DMatrix<f64>],
    uncertain: &[Vec<(DMatrix<f64>, DMatrix<f64>)>],
    c: &DMatrix<f64>,
    opts: &ControllerOptions,
) -> Result<ControllerDesign, SynthError> {
    check(a, b, c, opts)?;
    let scenarios: Vec<Scenario> = if uncertain.is_empty() {
        vec![(a.to_vec(), b.to_vec())]
    } else {
        if uncertain.len() != a.len() || uncertain.iter().any(|v| v.is_empty()) {
            return Err(SynthError::Dimension {
                step: STEP.into(),
                what: format!(
                    "{} uncertainty polytopes for {} rules",
                    uncertain.len(),
                    a.len()
                ),
            });
        }
        let mut combos: Vec<Scenario> = vec![(Vec::new(), Vec::new())];
        for rule in uncertain {
            combos = combos
                .into_iter()
                .flat_map(|(ca, cb)| {
                    rule.iter().map(move |(va, vb)| {
                        let (mut na, mut nb) = (ca.clone(), cb.clone());
                        na.push(va.clone());
                        nb.push(vb.clone());
                        (na, nb)
                    })
                })
                .collect();
        }
        combos
    };
    let (w_c, c_r) = row_rank_factor(c);
    let co = Coordinates::scaled(&scenarios, &c_r);
    let mut solves = 0;
    let mut limit = None;
    let (alpha, solved) = if opts.max_decay {
        solves += 1;
        let (mut s_lo, mut best) = match probe(&scenarios, c, &w_c, &co, 0.0, opts)? {
            Probe::Feasible { s, solved } => (s, *solved),
            other => return Err(probe_error(other, 0.0, opts)),
        };
        let mut lo = 0.0;
        let mut hi = 1.0;
        let mut failed_at_hi: Option<Probe> = None;
        // grow the bracket
        loop {
            if hi > MAX_DECAY_BOUND {
                break;
            }
            solves += 1;
            match probe(&scenarios, c, &w_c, &co, hi, opts)? {
                Probe::Feasible { s, solved } => {
                    (lo, s_lo, best) = (hi, s, *solved);
                    hi *= 2.0;
                }
                other => {
                    failed_at_hi = Some(other);
                    break;
                }
            }
        }
        if failed_at_hi.is_some() {
            while hi - lo > 1e-3 * hi.max(1.0) {
                solves += 1;
                let mid = 0.5 * (lo + hi);
                match probe(&scenarios, c, &w_c, &co, mid, opts)? {
                    Probe::Feasible { s, solved } => (lo, s_lo, best) = (mid, s, *solved),
                    other => {
                        hi = mid;
                        failed_at_hi = Some(other);
                    }
                }
            }
        }
        limit = Some(match failed_at_hi {
            None => DecayLimit {
                reason: DecayLimitReason::DecayBound,
                next_alpha: hi,
                margin: None,
                detail: format!("certified up to the bisection bound α = {MAX_DECAY_BOUND}"),
            },
            Some(Probe::Infeasible { s, cap_active, .. }) => DecayLimit {
                reason: if cap_active {
                    DecayLimitReason::GainCap
                } else if s > 0.0 {
                    DecayLimitReason::Margin
                } else {
                    DecayLimitReason::Infeasible
                },
                next_alpha: hi,
                margin: Some(s),
                detail: if cap_active {
                    format!(
                        "at α = {hi} the largest margin within the gain bound {} is {s:.3e}, \
                         with the bound active: larger gains may certify more",
                        opts.gain_cap
                    )
                } else if s > 0.0 {
                    format!(
                        "at α = {hi} the largest margin of the {} conditions is {s:.3e}, below \
                         the required {:.1e}",
                        opts.relaxation,
                        2.0 * opts.margin
                    )
                } else {
                    format!(
                        "at α = {hi} the {} conditions are infeasible (largest margin {s:.3e})",
                        opts.relaxation
                    )
                },
            },
            Some(Probe::Failed { what, .. }) => DecayLimit {
                reason: DecayLimitReason::NumericalFailure,
                next_alpha: hi,
                margin: None,
                detail: what,
            },
            Some(Probe::Feasible { .. }) => unreachable!("only failures are recorded"),
        });
        solves += 1;
        let solved = design_with_margin(&scenarios, c, &w_c, &co, lo, s_lo, best, opts)?;
        (lo, solved)
    } else {
        solves += 1;
        match solve_unscaled(&scenarios, c, &w_c, &c_r, opts.decay, opts)? {
            Some(s) => (opts.decay, s),
            None => {
                solves += 1;
                match probe(&scenarios, c, &w_c, &co, opts.decay, opts)? {
                    Probe::Feasible { s, solved } => {
                        solves += 1;
                        let d = design_with_margin(
                            &scenarios, c, &w_c, &co, opts.decay, s, *solved, opts,
                        )?;
                        (opts.decay, d)
                    }
                    other => return Err(probe_error(other, opts.decay, opts)),
                }
            }
        }
    };
    let mut loop_eigenvalues = Vec::new();
    for j in 0..a.len() {
        let mut row = Vec::new();
        for k in &solved.k {
            let acl = &a[j] + &b[j] * k * c;
            let ev = tsmodel::linalg::eigenvalues(&acl).ok_or_else(|| SynthError::Eigen {
                step: STEP.into(),
                what: "A_j + B_j K_k C".into(),
            })?;
            row.push(ev.iter().map(|z| [z.re, z.im]).collect());
        }
        loop_eigenvalues.push(row);
    }
    Ok(ControllerDesign {
        k: solved.k,
        alpha,
        relaxation: opts.relaxation,
        gain_bound: solved.gain_bound,
        scaled: solved.scaled,
        margin: solved.margin,
        limit,
        c_r,
        w_c,
        loop_eigenvalues,
        q: solved.q,
        closed_loop_check: solved.check,
        lmi: solved.lmi,
        solves,
    })
}
