//! The closed-loop certificate (METHOD.md §4, §6), always run with the gains fixed.
//!
//! FTC law `u = Σ_k μ̂_k K_k (y − D_f f̂)`; state `x_a = [e; x]`, triple sum over plant vertex i,
//! observer rule j and controller rule k:
//! `ė = T M_j e + TĪ [(ΔA_ij + ΔB_ij K_k C) x + ΔB_ij K_k D_f ℓ e + B_d d]`,
//! `ẋ = (A_i + B_i K_k C) x + B_i K_k D_f ℓ e + B_d d`.
//! No-FTC law `u = Σ_k μ̂_k K_k y`: the fault is an input, `[ė; ẋ]` driven by `(d, f)`.
//! With rule-dependent outputs (METHOD.md §3d, §6b) two more indices enter: the plant vertex
//! v' whose output map the law reads and the observer's output rule l ([`closed_loop_vertices`]).
//!
//! For every vertex, with one common P: `[[He(P A_cl) + C_zᵀ C_z, P B_cl], [*, −η² I]] ≺ 0`,
//! minimise η — solved in the scaled coordinates of `crate::scaling` (an exact congruence that
//! keeps the caller's margin on the original LMIs). Then every vertex matrix is rebuilt in plain f64 at the returned (P, η) —
//! independently of the LMI layer's expressions — and its largest eigenvalue reported;
//! "verified" only if all are negative and P ≻ 0 by eigenvalues.

use crate::descriptor::Plant;
use crate::scaling::{
    solve_dissipation_at, solve_dissipation_bounded, solve_dissipation_to_gap, Congruence,
    Dissipation,
};
use crate::{LmiReport, SynthError};
use nalgebra::{DMatrix, SymmetricEigen};
use serde::{Deserialize, Serialize};

/// Which control law the closed loop uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Law {
    /// `u = Σ μ̂_k K_k (y − D_f f̂)`.
    Ftc,
    /// `u = Σ μ̂_k K_k y` (fault enters as an input).
    NoFtc,
}

/// Everything the certificate needs (METHOD.md §6). Read from a file it is checked
/// (`crate::validate`) like one built in code.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(try_from = "crate::validate::LoopDataRaw")]
pub struct LoopData {
    /// Plant (nominal rules and uncertainty vertices).
    pub plant: Plant,
    /// T M_j per observer rule.
    #[serde(with = "tsmodel::rows::list")]
    pub tm: Vec<DMatrix<f64>>,
    /// T Ī.
    #[serde(with = "tsmodel::rows")]
    pub t_ibar: DMatrix<f64>,
    /// Controller gains K_k.
    #[serde(with = "tsmodel::rows::list")]
    pub k: Vec<DMatrix<f64>>,
    /// The observer and the controller schedule on a premise measured by fault-free sensors
    /// (METHOD.md §6a): their weights equal the plant's, so only the vertices whose observer
    /// rule is the plant vertex's own rule occur (`j = rule(i)`); `false`: every (i, j, k).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub premise_measured: bool,
    /// The observer's matrices for rule-dependent outputs (METHOD.md §3d), required exactly when
    /// the plant has them ([`Plant::outputs`]); then `tm` is not used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rule_outputs: Option<LoopOutputs>,
}

/// The §3d observer in the closed loop (METHOD.md §6b): its error dynamics are
/// `ė = Σ_v Σ_v' Σ_j Σ_l μ_v μ_v' μ̂_j μ̂_l [T M_jl e + T Ī (ΔA_vj x + ΔB_vj u + B_d d) − T K_j (C̃_v' − Ĉ_l) x]`
/// with Ĉ_l the maps the observer's ŷ uses (C̃_l as designed); exact for any Ĉ_l, provided
/// `tm_pairs` are built with the same ones.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LoopOutputs {
    /// T M_jl for every observer pair, j-major (index `j r + l`), M_jl = Ã_j − K_j [Ĉ_l D_f].
    #[serde(with = "tsmodel::rows::list")]
    pub tm_pairs: Vec<DMatrix<f64>>,
    /// T K_j per observer rule ((n+s) × p).
    #[serde(with = "tsmodel::rows::list")]
    pub tk: Vec<DMatrix<f64>>,
    /// Ĉ_l per rule (p × n): the maps of the observer's ŷ = Σ_l μ̂_l Ĉ_l x̂_x + D_f f̂.
    #[serde(with = "tsmodel::rows::list")]
    pub c_rule: Vec<DMatrix<f64>>,
}

/// Indices of a closed-loop vertex's outputs (METHOD.md §6b).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct OutputIndices {
    /// The plant vertex v' whose output map the law reads (u = K_k (C_v' x + …)).
    pub vertex: usize,
    /// The observer's output rule l (ŷ = Σ_l μ̂_l C̃_l x̂ + D_f f̂).
    pub rule: usize,
}

/// One closed-loop vertex.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Vertex {
    /// Plant vertex index.
    pub i: usize,
    /// Observer rule.
    pub j: usize,
    /// Controller rule.
    pub k: usize,
    /// With rule-dependent outputs, the output indices (v', l); `None` with a common C.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outputs: Option<OutputIndices>,
    /// A_cl.
    #[serde(with = "tsmodel::rows")]
    pub a: DMatrix<f64>,
    /// B_cl (columns: d, then f for the no-FTC law).
    #[serde(with = "tsmodel::rows")]
    pub b: DMatrix<f64>,
}

/// Builds every closed-loop vertex (i, j, k) of a law; with a measured premise only those with
/// `j = rule(i)` (METHOD.md §6a).
pub fn closed_loop_vertices(data: &LoopData, law: Law) -> Result<Vec<Vertex>, SynthError> {
    let pl = &data.plant;
    let (n, s) = (pl.n(), pl.s());
    let ne = n + s;
    if data.tm.len() != pl.r() || data.k.len() != pl.r() {
        return Err(SynthError::Dimension {
            step: "closed loop".into(),
            what: format!(
                "{} observer rules and {} gains for {} plant rules",
                data.tm.len(),
                data.k.len(),
                pl.r()
            ),
        });
    }
    for (j, t) in data.tm.iter().enumerate() {
        if t.shape() != (ne, ne) {
            return Err(SynthError::Dimension {
                step: "closed loop".into(),
                what: format!(
                    "T M_{} is {}×{}, expected {ne}×{ne}",
                    j + 1,
                    t.nrows(),
                    t.ncols()
                ),
            });
        }
    }
    for (k, kk) in data.k.iter().enumerate() {
        if kk.shape() != (pl.m(), pl.p()) {
            return Err(SynthError::Dimension {
                step: "closed loop".into(),
                what: format!(
                    "K_{} is {}×{}, expected {}×{}",
                    k + 1,
                    kk.nrows(),
                    kk.ncols(),
                    pl.m(),
                    pl.p()
                ),
            });
        }
    }
    // with a measured premise a rule is certified only through its own vertices: a rule without
    // one would be certified by nothing
    if data.premise_measured {
        if let Some(j) = (0..pl.r()).find(|&j| !pl.vertices.iter().any(|v| v.rule == j)) {
            return Err(SynthError::Invalid {
                step: "closed loop".into(),
                what: format!(
                    "a measured premise needs a plant vertex of every rule; rule {} has none",
                    j + 1
                ),
            });
        }
    }
    let outputs = loop_outputs(data)?;
    let mut ell = DMatrix::zeros(s, ne);
    ell.view_mut((0, n), (s, s)).fill_with_identity();
    // (v', l) pairs: with a common C one pair that changes nothing
    let output_pairs: Vec<Option<OutputIndices>> = match &outputs {
        None => vec![None],
        Some(_) => (0..pl.vertices.len())
            .flat_map(|vertex| (0..pl.r()).map(move |rule| Some(OutputIndices { vertex, rule })))
            .collect(),
    };
    let mut out = Vec::new();
    for (i, v) in pl.vertices.iter().enumerate() {
        for j in 0..pl.r() {
            if data.premise_measured && j != v.rule {
                // the observer's weights are the plant's: this vertex never occurs (§6a)
                continue;
            }
            let da = &v.a - &pl.a[j];
            let db = &v.b - &pl.b[j];
            for &oi in &output_pairs {
                // the map the law reads, and the observer's error matrix and output mismatch
                let (c_law, tm, mismatch) = match (&outputs, oi) {
                    (Some(o), Some(oi)) => (
                        match law {
                            // y − D_f f̂ = C̃_v' x + D_f ℓ e (§3d: f' absorbs the rest)
                            Law::Ftc => &o.c_tilde_vertex[oi.vertex],
                            // y = C_v' x + D_f f, the fault itself the input
                            Law::NoFtc => &o.c_vertex[oi.vertex],
                        },
                        &o.tm_pairs[j * pl.r() + oi.rule],
                        // the observer's output mismatch reads the same true maps as the law
                        // (index v'), so the loop holds whatever weights the outputs take
                        Some(&o.tk[j] * (&o.c_tilde_vertex[oi.vertex] - &o.c_tilde_rule[oi.rule])),
                    ),
                    _ => (&pl.c, &data.tm[j], None),
                };
                for (k, kk) in data.k.iter().enumerate() {
                    let kc = kk * c_law;
                    let kdf = kk * &pl.df;
                    let mut a = DMatrix::zeros(ne + n, ne + n);
                    let (ee, mut ex, xe, xx);
                    match law {
                        Law::Ftc => {
                            ee = tm + &data.t_ibar * &db * &kdf * &ell;
                            xe = &v.b * &kdf * &ell;
                        }
                        Law::NoFtc => {
                            ee = tm.clone();
                            xe = DMatrix::zeros(n, ne);
                        }
                    }
                    ex = &data.t_ibar * (&da + &db * &kc);
                    if let Some(mm) = &mismatch {
                        ex -= mm;
                    }
                    xx = &v.a + &v.b * &kc;
                    a.view_mut((0, 0), (ne, ne)).copy_from(&ee);
                    a.view_mut((0, ne), (ne, n)).copy_from(&ex);
                    a.view_mut((ne, 0), (n, ne)).copy_from(&xe);
                    a.view_mut((ne, ne), (n, n)).copy_from(&xx);
                    let nd = pl.nd();
                    let cols = if law == Law::Ftc { nd } else { nd + s };
                    let mut b = DMatrix::zeros(ne + n, cols);
                    b.view_mut((0, 0), (ne, nd))
                        .copy_from(&(&data.t_ibar * &pl.bd));
                    b.view_mut((ne, 0), (n, nd)).copy_from(&pl.bd);
                    if law == Law::NoFtc {
                        b.view_mut((0, nd), (ne, s))
                            .copy_from(&(&data.t_ibar * &db * &kdf));
                        b.view_mut((ne, nd), (n, s)).copy_from(&(&v.b * &kdf));
                    }
                    out.push(Vertex {
                        i,
                        j,
                        k,
                        outputs: oi,
                        a,
                        b,
                    });
                }
            }
        }
    }
    Ok(out)
}

/// The output maps of a loop with rule-dependent outputs (METHOD.md §3d, §6b).
struct LoopMaps {
    /// C_v per plant vertex, as the sensors read it.
    c_vertex: Vec<DMatrix<f64>>,
    /// C̃_v = C + (I − Π)(C_v − C) per plant vertex.
    c_tilde_vertex: Vec<DMatrix<f64>>,
    /// Ĉ_l per rule, the observer's.
    c_tilde_rule: Vec<DMatrix<f64>>,
    /// T K_j per observer rule.
    tk: Vec<DMatrix<f64>>,
    /// T M_jl per observer pair, j-major.
    tm_pairs: Vec<DMatrix<f64>>,
}

/// Checks the loop's rule-dependent outputs against its plant and returns the maps the vertices
/// use; `None` with a common C.
fn loop_outputs(data: &LoopData) -> Result<Option<LoopMaps>, SynthError> {
    let pl = &data.plant;
    let invalid = |what: String| SynthError::Invalid {
        step: "closed loop".into(),
        what,
    };
    let (plant_outputs, lo) = match (&pl.outputs, &data.rule_outputs) {
        (None, None) => return Ok(None),
        (Some(o), Some(lo)) => (o, lo),
        (Some(_), None) => {
            return Err(invalid(
                "the plant has rule-dependent outputs (METHOD.md §3d) but the loop has no rule_outputs (the observer's T M_jl and T K_j)".into(),
            ))
        }
        (None, Some(_)) => {
            return Err(invalid(
                "rule_outputs are given but the plant has one common C".into(),
            ))
        }
    };
    if data.premise_measured {
        return Err(invalid(
            "a measured premise with rule-dependent outputs is not supported (a fixed reading of y does not measure C_j − C)".into(),
        ));
    }
    // u = K y_c reads y; a feedthrough D would make it an algebraic loop u = K (C x + D u)
    if let Some((what, _)) = [
        ("D_j", &plant_outputs.d),
        ("vertex D_v", &plant_outputs.vertex_d),
    ]
    .into_iter()
    .flat_map(|(what, list)| list.iter().map(move |d| (what, d)))
    .find(|(_, d)| d.iter().any(|x| *x != 0.0))
    {
        return Err(invalid(format!(
            "the static output-feedback certificate takes rule-dependent outputs without feedthrough; {what} is not zero (u = K y would be an algebraic loop)"
        )));
    }
    let (n, s, p, r) = (pl.n(), pl.s(), pl.p(), pl.r());
    let ne = n + s;
    let dim = |what: String| SynthError::Dimension {
        step: "closed loop".into(),
        what,
    };
    if lo.tm_pairs.len() != r * r || lo.tk.len() != r || lo.c_rule.len() != r {
        return Err(dim(format!(
            "rule_outputs: {} pair matrices T M_jl, {} T K_j and {} maps Ĉ_l for {r} rules (expected {}, {r} and {r})",
            lo.tm_pairs.len(),
            lo.tk.len(),
            lo.c_rule.len(),
            r * r
        )));
    }
    if let Some(j) = lo.c_rule.iter().position(|m| m.shape() != (p, n)) {
        return Err(dim(format!("rule_outputs: Ĉ_{} is not {p}×{n}", j + 1)));
    }
    let finite = |list: &[DMatrix<f64>]| list.iter().all(|m| m.iter().all(|v| v.is_finite()));
    if !(finite(&lo.tm_pairs) && finite(&lo.tk) && finite(&lo.c_rule)) {
        return Err(SynthError::NonFinite {
            step: "closed loop".into(),
            what: "rule_outputs (T M_jl, T K_j or Ĉ_l)".into(),
        });
    }
    if let Some(q) = lo.tm_pairs.iter().position(|m| m.shape() != (ne, ne)) {
        return Err(dim(format!(
            "rule_outputs: T M_{}{} is not {ne}×{ne}",
            q / r + 1,
            q % r + 1
        )));
    }
    if let Some(j) = lo.tk.iter().position(|m| m.shape() != (ne, p)) {
        return Err(dim(format!("rule_outputs: T K_{} is not {ne}×{p}", j + 1)));
    }
    // V² r³ vertices (§6b): refused before any is built when more than a file may hold
    let nv = pl.vertices.len();
    let count = [nv, nv, r, r, data.k.len()]
        .iter()
        .try_fold(1usize, |acc, &f| acc.checked_mul(f))
        .unwrap_or(usize::MAX);
    if count > crate::validate::MAX_LOOP_VERTICES {
        return Err(dim(format!(
            "{nv}² plant vertices × {r}² observer rules × {} gains = {count} closed-loop vertices with rule-dependent outputs, at most {} are supported",
            data.k.len(),
            crate::validate::MAX_LOOP_VERTICES
        )));
    }
    let projected = pl.projected_outputs().ok_or_else(|| {
        invalid("D_f has no left inverse, so the outputs cannot be projected (§3d)".into())
    })?;
    Ok(Some(LoopMaps {
        c_vertex: plant_outputs.vertex_c.clone(),
        c_tilde_vertex: projected.vertex_c,
        c_tilde_rule: lo.c_rule.clone(),
        tk: lo.tk.clone(),
        tm_pairs: lo.tm_pairs.clone(),
    }))
}

/// Certificate of one law.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Certificate {
    /// The law certified.
    pub law: Law,
    /// L2-gain bound η from the exogenous inputs to z = C_z x_a (∞ if none was found).
    pub eta: f64,
    /// Number of vertex LMIs.
    pub vertices: usize,
    /// Largest eigenvalue, over all vertices, of the vertex matrix rebuilt in f64 at (P, η).
    pub worst_eigenvalue: f64,
    /// Smallest eigenvalue of P.
    pub min_eig_p: f64,
    /// All re-evaluated vertex matrices negative definite and P positive definite.
    pub verified: bool,
    /// Eigenvalues of each closed-loop vertex A_cl, `[re, im]`.
    pub vertex_eigenvalues: Vec<Vec<[f64; 2]>>,
    /// Every A_cl is Hurwitz (necessary, not sufficient, for the common-P certificate).
    pub vertices_hurwitz: bool,
    /// Largest H∞ norm of the vertex systems `(A_cl, B_cl, C_z)` by the Hamiltonian method: a
    /// lower bound of the best common-P η (METHOD.md §6), so `eta / eta_lower_bound − 1` bounds
    /// how far `eta` is from optimal. `None` when some vertex is not Hurwitz (or in files
    /// written before it was reported).
    #[serde(default)]
    pub eta_lower_bound: Option<f64>,
    /// Solver statistics.
    pub lmi: LmiReport,
    /// The certificate P (empty when not found).
    #[serde(with = "tsmodel::rows")]
    pub p: DMatrix<f64>,
}

/// The bound `p̄` of the scaled certificate, `P̃ ⪯ p̄ I` (METHOD.md §6), in the coordinates of
/// `crate::scaling::Congruence::for_dissipation`, where `P̃ = I` certifies the mean vertex as
/// γ → ∞. Without a bound the paper case's optimal η is approached only as P grows without
/// bound (`AlmostSolved` or `InsufficientProgress` on the boundary); with it the optimum is
/// attained at an η at most ~1e-3 relative above `eta_lower_bound` there. A certificate that
/// needs a larger P is found by the unbounded solve that follows.
pub const CERTIFICATE_P_BOUND: f64 = 1e4;

/// The duality gap at which the certificate's first solve stops
/// (`crate::scaling::solve_dissipation_to_gap`), on γ̃² = (η/η_lb)²: at least 1 at any
/// certificate, since the vertex H∞ norm η_lb is a lower bound of η, so the kept η² is within
/// 10⁻⁶ relative of the dual bound of the bounded problem with its margins (to the solver's
/// dual residual) — against the 10⁻³ or more of the back-off (`lmi::BACK_OFFS`) that repaired
/// the full solve's boundary point before. This solve stops at gap 10⁻⁶ and feasibility 10⁻⁹
/// (the `lmi` defaults, which the relaxed fallback of `crate::solve_recentred` used already),
/// where the full solve asks 10⁻¹⁰ for both; neither tolerance enters the verdict, which is the
/// unchanged strict f64 re-check of every original vertex matrix and of P ≻ 0.
pub const CERTIFICATE_GAP: f64 = 1e-6;

fn vertex_matrix(p: &DMatrix<f64>, v: &Vertex, czz: &DMatrix<f64>, eta2: f64) -> DMatrix<f64> {
    let na = v.a.nrows();
    let nb = v.b.ncols();
    let mut m = DMatrix::zeros(na + nb, na + nb);
    let pa = p * &v.a;
    m.view_mut((0, 0), (na, na))
        .copy_from(&(&pa + pa.transpose() + czz));
    let pb = p * &v.b;
    m.view_mut((0, na), (na, nb)).copy_from(&pb);
    m.view_mut((na, 0), (nb, na)).copy_from(&pb.transpose());
    m.view_mut((na, na), (nb, nb))
        .copy_from(&(DMatrix::identity(nb, nb) * -eta2));
    m
}

/// Runs the certificate of `law` with `C_z` (default I).
pub fn certify(
    data: &LoopData,
    law: Law,
    cz: Option<&DMatrix<f64>>,
    margin: f64,
) -> Result<Certificate, SynthError> {
    const STEP: &str = "certificate";
    let e = |source| SynthError::Lmi {
        step: STEP.into(),
        source,
    };
    let vertices = closed_loop_vertices(data, law)?;
    let na = vertices[0].a.nrows();
    let cz = cz.cloned().unwrap_or_else(|| DMatrix::identity(na, na));
    if cz.ncols() != na {
        return Err(SynthError::Dimension {
            step: STEP.into(),
            what: format!(
                "C_z has {} columns, the closed loop has {na} states",
                cz.ncols()
            ),
        });
    }
    let czz = cz.transpose() * &cz;
    let mut vertex_eigenvalues = Vec::new();
    for v in &vertices {
        let ev = tsmodel::linalg::eigenvalues(&v.a).ok_or_else(|| SynthError::Eigen {
            step: STEP.into(),
            what: "A_cl".into(),
        })?;
        vertex_eigenvalues.push(ev.iter().map(|z| [z.re, z.im]).collect::<Vec<_>>());
    }
    let vertices_hurwitz = vertex_eigenvalues
        .iter()
        .all(|v| v.iter().all(|z| z[0] < 0.0));
    // The largest vertex H∞ norm (Hamiltonian method): a lower bound of η, since the
    // common-P bound dominates every vertex; it also sets the input scaling (1 when unknown).
    let eta_lower_bound = if vertices_hurwitz {
        vertices
            .iter()
            .map(|v| crate::hinf::hinf_norm(&v.a, &v.b, &cz, 1e-9).map(|h| h.gamma))
            .try_fold(0.0f64, |acc, h| h.map(|h| acc.max(h)))
            .ok()
    } else {
        None
    };
    let eta_ref = eta_lower_bound.unwrap_or(1.0);
    let av: Vec<&DMatrix<f64>> = vertices.iter().map(|v| &v.a).collect();
    let bv: Vec<&DMatrix<f64>> = vertices.iter().map(|v| &v.b).collect();
    let names = |idx: usize| {
        let v = &vertices[idx];
        match v.outputs {
            None => format!(
                "certificate vertex (i={}, j={}, k={})",
                v.i + 1,
                v.j + 1,
                v.k + 1
            ),
            Some(o) => format!(
                "certificate vertex (i={}, j={}, k={}, outputs of vertex {}, observer output rule {})",
                v.i + 1,
                v.j + 1,
                v.k + 1,
                o.vertex + 1,
                o.rule + 1
            ),
        }
    };
    let recheck = |d: &Dissipation| {
        vertices
            .iter()
            .map(|v| {
                SymmetricEigen::new(vertex_matrix(&d.p, v, &czz, d.gamma2))
                    .eigenvalues
                    .max()
            })
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let passes =
        |d: &Dissipation| d.solution.status.has_point() && d.gamma2.is_finite() && recheck(d) < 0.0;
    let owned: Vec<DMatrix<f64>> = av.iter().map(|m| (*m).clone()).collect();
    let sc = Congruence::for_dissipation(&owned, &czz, eta_ref);
    // First the bounded certificate (an attained optimum); every solve's iterations and time
    // are counted in the report.
    let (mut spent_iterations, mut spent_seconds) = (0, 0.0);
    let mut spend = |d: &Dissipation| {
        spent_iterations += d.solution.total_iterations();
        spent_seconds += d.solution.total_solve_seconds();
    };
    // First one solve stopped early at the gap CERTIFICATE_GAP: its iterate is still near the
    // central path, cone slacks of the order of the gap, so it usually (not always: it is
    // feasible only to the solver's tolerance) passes the strict re-check where the solve
    // driven to 1e-10 stalls on the boundary of a degenerate optimum. Only when it does not is
    // the bounded problem solved to 1e-10 (and, below, backed off).
    let near = solve_dissipation_to_gap(
        sc.clone(),
        &av,
        &bv,
        &czz,
        margin,
        Some(CERTIFICATE_P_BOUND),
        CERTIFICATE_GAP,
        names,
    )
    .map_err(e)?;
    // kept only if Solved, through the strict re-check of every vertex, and with P ≻ 0 by its
    // eigenvalues (implied by the re-check when a vertex is Hurwitz; asked anyway, so that a
    // borderline point never pre-empts the full solve)
    let keep_near = near.solution.status == lmi::Status::Solved
        && passes(&near)
        && SymmetricEigen::new(near.p.clone()).eigenvalues.min() > 0.0;
    let bounded = if keep_near {
        near
    } else {
        spend(&near);
        solve_dissipation_bounded(
            sc.clone(),
            &av,
            &bv,
            &czz,
            margin,
            None,
            Some(CERTIFICATE_P_BOUND),
            names,
        )
        .map_err(e)?
    };
    let mut d = if passes(&bounded) {
        bounded
    } else {
        spend(&bounded);
        solve_dissipation_at(sc.clone(), &av, &bv, &czz, margin, None, names).map_err(e)?
    };
    // An unattained optimum (η approached only as P grows) leaves the minimiser's point on the
    // boundary, where the strict f64 re-check can fail. Then η² is fixed a little above the
    // optimum and the feasibility problem solved: its point lies inside. The reported η is the
    // fixed one, which the re-check below certifies or not.
    if d.solution.status.has_point()
        && d.gamma2.is_finite()
        && recheck(&d).partial_cmp(&0.0) != Some(std::cmp::Ordering::Less)
    {
        for widen in [1e-4, 1e-3, 1e-2, 1e-1] {
            let fixed = d.gamma2.max(0.0) * (1.0 + widen) + widen * 1e-12;
            let Ok(again) =
                solve_dissipation_at(sc.clone(), &av, &bv, &czz, margin, Some(fixed), names)
            else {
                continue;
            };
            if again.solution.status.has_point() && recheck(&again) < 0.0 {
                spend(&d);
                d = again;
                break;
            }
            spend(&again);
        }
    }
    let sol = &d.solution;
    let mut lmi = LmiReport::from_solution(sol);
    if keep_near {
        lmi.stopped_at_gap = Some(CERTIFICATE_GAP);
    }
    lmi.prior_iterations += spent_iterations;
    lmi.solve_seconds += spent_seconds;
    // Distinct vertex LMIs solved (equal vertices, e.g. from equal gains, are imposed once;
    // every vertex is still re-checked below).
    lmi.lmis = d.distinct;
    if !sol.status.has_point() {
        return Ok(Certificate {
            law,
            eta: f64::INFINITY,
            vertices: vertices.len(),
            worst_eigenvalue: f64::INFINITY,
            min_eig_p: f64::NAN,
            verified: false,
            vertex_eigenvalues,
            vertices_hurwitz,
            eta_lower_bound,
            lmi,
            p: DMatrix::zeros(0, 0),
        });
    }
    let (pv, eta2v) = (d.p, d.gamma2);
    // Independent re-check: rebuild each vertex matrix in plain f64 at (P, η²).
    let worst_eigenvalue = vertices
        .iter()
        .map(|v| {
            SymmetricEigen::new(vertex_matrix(&pv, v, &czz, eta2v))
                .eigenvalues
                .max()
        })
        .fold(f64::NEG_INFINITY, f64::max);
    let min_eig_p = SymmetricEigen::new(pv.clone()).eigenvalues.min();
    let verified = worst_eigenvalue < 0.0 && min_eig_p > 0.0 && eta2v.is_finite();
    // The report carries the re-check of the ORIGINAL LMIs (the solve was scaled).
    lmi.worst_eigenvalue = Some(worst_eigenvalue.max(-min_eig_p));
    lmi.verified = verified;
    Ok(Certificate {
        law,
        eta: eta2v.max(0.0).sqrt(),
        vertices: vertices.len(),
        worst_eigenvalue,
        min_eig_p,
        verified,
        vertex_eigenvalues,
        vertices_hurwitz,
        eta_lower_bound,
        lmi,
        p: pv,
    })
}
