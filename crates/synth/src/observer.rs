//! Descriptor observers estimating states and sensor faults with unmeasured premises
//! (METHOD.md §3). Both structures give the error dynamics (E1)
//! `E ė = Σ_i Σ_j μ_i μ̂_j [M_j e + Ī (ΔA_ij x + ΔB_ij u + B_d d)]`, in which f does not appear.
//!
//! Runtime form shared by both: `E ż = Σ_j μ̂_j (M_j z + B̄_j u + N_j y)`, `x̂ = z + H y`;
//! the paper's structure is `M_j = S_j`, `N_j = 0`, `H = L`.

use crate::descriptor::{block_diag, hstack, vstack, Descriptor, Plant, ProjectedOutputs};
use crate::{LmiReport, SynthError};
use lmi::{Expr, Problem};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use tsmodel::linalg::{eigenvalues, pseudo_inverse};

/// Which observer structure.
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObserverStructure {
    /// §3a, paper (15), (20): `K_j = L`, valid for s = p; the state estimate never uses y.
    Paper,
    /// §3b: output injection `K_j` with `E` fixed by `G = [0; D_f⁺]`; any s ≤ p.
    Injection,
}

/// Which H∞ formulation of Theorem 1.
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObserverVariant {
    /// Premise mismatch as a perturbation: inputs ω = [x; u; d] (METHOD.md §3c default).
    Perturbation,
    /// The paper's: the open-loop plant state joins with a common P2 (needs the A_i to share a
    /// Lyapunov matrix).
    Augmented,
}

/// Observer design options.
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObserverOptions {
    /// Structure.
    pub structure: ObserverStructure,
    /// H∞ formulation.
    pub variant: ObserverVariant,
    /// Disk pole region `(centre, radius)` in the complex plane (centre negative for a stable
    /// region) imposed on every `T M_j`; `None`: no region. In files: `[centre, radius]`, or
    /// `[]` for none.
    #[serde(with = "disk_serde")]
    #[cfg_attr(feature = "schema", schemars(schema_with = "disk_serde::schema"))]
    pub disk: Option<(f64, f64)>,
    /// Weight of γ² in the objective.
    pub weight_gamma: f64,
    /// Weight of λ² in the objective (default 1e-3: see METHOD.md §3c on the balance).
    pub weight_lambda: f64,
    /// Strict-LMI margin.
    pub margin: f64,
    /// The observer schedules on a premise that fault-free sensors measure (METHOD.md §6a):
    /// its rule weights are the plant's, so of the pairs (plant vertex v, observer rule j) only
    /// j = rule(v) occur, and the mismatch channel carries `A_v − A_rule(v)` alone (zero when
    /// every vertex is its rule's model). Set by the pipeline from a checked measured premise,
    /// never read from a file: a wrong `true` would certify pairs that do occur.
    #[serde(skip)]
    pub premise_measured: bool,
}

impl Default for ObserverOptions {
    fn default() -> Self {
        Self {
            structure: ObserverStructure::Paper,
            variant: ObserverVariant::Perturbation,
            disk: Some((-10.0, 9.8)),
            weight_gamma: 1.0,
            // The mismatch channels' λ is structurally ~100× γ on the vehicle (ΔB_12 ≈ [5; 70]
            // drives the estimate open loop); equal weights leave γ² numerically invisible.
            weight_lambda: 1e-3,
            margin: 1e-7,
            premise_measured: false,
        }
    }
}

mod disk_serde {
    use serde::de::Error;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(d: &Option<(f64, f64)>, s: S) -> Result<S::Ok, S::Error> {
        match d {
            Some((c, r)) => s.collect_seq([c, r]),
            None => s.collect_seq(std::iter::empty::<f64>()),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<(f64, f64)>, D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        match v.as_slice() {
            [] => Ok(None),
            [c, r] if c.is_finite() && r.is_finite() && *r > 0.0 => Ok(Some((*c, *r))),
            _ => Err(D::Error::custom("disk must be [centre, radius] with a finite centre and a positive radius, or [] for none")),
        }
    }

    /// `[centre, radius]` or `[]`.
    #[cfg(feature = "schema")]
    pub fn schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({
            "description": "[centre, radius] of the disk pole region (a negative centre, a positive radius), or [] for none",
            "type": "array",
            "items": { "type": "number" },
            "maxItems": 2
        })
    }
}

/// The paper structure's own matrices (20), (21).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PaperMatrices {
    /// S_j = [[A_j, 0], [−C, −I_p]].
    #[serde(with = "tsmodel::rows::list")]
    pub s: Vec<DMatrix<f64>>,
    /// L = [0; I_p].
    #[serde(with = "tsmodel::rows")]
    pub l: DMatrix<f64>,
    /// ℘ = W⁻¹.
    #[serde(with = "tsmodel::rows")]
    pub wp: DMatrix<f64>,
    /// Ω.
    #[serde(with = "tsmodel::rows")]
    pub omega: DMatrix<f64>,
    /// W = P12⁻¹ N2 − C P11⁻¹ N1 (so ẇ = −W w for w = C e_x + e_h).
    #[serde(with = "tsmodel::rows")]
    pub w: DMatrix<f64>,
    /// LMI variables N1, N2 (for the round-trip check).
    #[serde(with = "tsmodel::rows")]
    pub n1: DMatrix<f64>,
    /// See `n1`.
    #[serde(with = "tsmodel::rows")]
    pub n2: DMatrix<f64>,
    /// P11.
    #[serde(with = "tsmodel::rows")]
    pub p11: DMatrix<f64>,
    /// P12.
    #[serde(with = "tsmodel::rows")]
    pub p12: DMatrix<f64>,
    /// max over j of the distance between eig(E⁻¹S_j) and eig(A_j) ∪ eig(−W) (§3a identity).
    pub eigenvalue_identity_error: f64,
}

/// What an observer with rule-dependent outputs runs on (METHOD.md §3d).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ObserverOutputs {
    /// Ã_j per rule.
    #[serde(with = "tsmodel::rows::list")]
    pub a_tilde: Vec<DMatrix<f64>>,
    /// M_jl = Ã_j − K_j C̄_l for every pair, j-major (index j r + l): the error dynamics are
    /// `E ė = Σ_j Σ_l μ̂_j μ̂_l M_jl e + …`.
    #[serde(with = "tsmodel::rows::list")]
    pub m_pairs: Vec<DMatrix<f64>>,
    /// C̃_l per rule (p × n), the projected output maps.
    #[serde(with = "tsmodel::rows::list")]
    pub c_tilde: Vec<DMatrix<f64>>,
    /// D̃_l per rule (p × m).
    #[serde(with = "tsmodel::rows::list")]
    pub d_tilde: Vec<DMatrix<f64>>,
    /// K_j D_f per rule ((n+s) × s): the injection of the fault estimate's part of ŷ, kept
    /// separately so that an observer whose K_j lost columns (the bank's fictitious output)
    /// still runs as designed: K_j (y − ŷ) = K_j (y − C̃ x̂_x − D̃ u) − K_j D_f f̂.
    #[serde(rename = "K_Df", with = "tsmodel::rows::list")]
    pub k_df: Vec<DMatrix<f64>>,
}

impl ObserverOutputs {
    /// M_jl = Ã_j − K_j [C̃_l D_f] for every pair, j-major, from the stored Ã_j, C̃_l and the
    /// gains `k` (what [`ObserverOutputs::m_pairs`] holds at design time): the matrices the
    /// runtime's x̂-form runs, so a certificate built on them certifies what runs.
    pub fn pair_matrices(&self, k: &[DMatrix<f64>], df: &DMatrix<f64>) -> Vec<DMatrix<f64>> {
        let c_bar: Vec<DMatrix<f64>> = self.c_tilde.iter().map(|c| hstack(c, df)).collect();
        (self.a_tilde.iter().zip(k))
            .flat_map(|(a, kj)| c_bar.iter().map(move |cl| a - kj * cl))
            .collect()
    }
}

/// A designed observer.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ObserverDesign {
    /// Structure used.
    pub structure: ObserverStructure,
    /// Formulation used.
    pub variant: ObserverVariant,
    /// H∞ bound γ (from d to e).
    pub gamma: f64,
    /// Bound λ on the premise-mismatch channels (x, u) or on u_tot (augmented).
    pub lambda: f64,
    /// E = Ē + G C̄.
    #[serde(rename = "E", with = "tsmodel::rows")]
    pub e: DMatrix<f64>,
    /// T = E⁻¹.
    #[serde(rename = "T", with = "tsmodel::rows")]
    pub t: DMatrix<f64>,
    /// G.
    #[serde(rename = "G", with = "tsmodel::rows")]
    pub g: DMatrix<f64>,
    /// det E.
    pub det_e: f64,
    /// Condition number of E.
    pub cond_e: f64,
    /// M_j (error dynamics E ė = M_j e + …).
    #[serde(rename = "M", with = "tsmodel::rows::list")]
    pub m: Vec<DMatrix<f64>>,
    /// Output-injection gains K_j (L for the paper structure).
    #[serde(rename = "K", with = "tsmodel::rows::list")]
    pub k: Vec<DMatrix<f64>>,
    /// N_j (zero for the paper structure).
    #[serde(rename = "N", with = "tsmodel::rows::list")]
    pub n: Vec<DMatrix<f64>>,
    /// H: x̂ = z + H y (T G).
    #[serde(rename = "H", with = "tsmodel::rows")]
    pub h: DMatrix<f64>,
    /// B̄_j.
    #[serde(rename = "Bbar", with = "tsmodel::rows::list")]
    pub b_bar: Vec<DMatrix<f64>>,
    /// Ī.
    #[serde(rename = "Ibar", with = "tsmodel::rows")]
    pub i_bar: DMatrix<f64>,
    /// Eigenvalues of each T M_j, `[re, im]`.
    pub error_eigenvalues: Vec<Vec<[f64; 2]>>,
    /// max_j ‖N_j D_f‖ (the observer never sees f; 0 to rounding).
    pub fault_blindness: f64,
    /// The paper structure's matrices, when used.
    pub paper: Option<PaperMatrices>,
    /// With rule-dependent outputs (METHOD.md §3d) the observer runs in its x̂-form,
    /// `E ż = Σ_j μ̂_j [Ã_j x̂ + B̄_j u + K_j (y − ŷ)]`, `ŷ = Σ_l μ̂_l (C̃_l x̂_x + D̃_l u) + D_f f̂`;
    /// `M` and `N` then hold the diagonal pairs l = j only (reporting), and the runtime needs
    /// these matrices.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rule_outputs: Option<ObserverOutputs>,
    /// LMI statistics.
    pub lmi: LmiReport,
}

fn step_err(step: &'static str) -> impl Fn(lmi::LmiError) -> SynthError {
    move |source| SynthError::Lmi {
        step: step.to_string(),
        source,
    }
}

fn inv(step: &str, what: &str, m: &DMatrix<f64>) -> Result<DMatrix<f64>, SynthError> {
    m.clone()
        .try_inverse()
        .filter(|x| x.iter().all(|v| v.is_finite()))
        .ok_or_else(|| SynthError::Singular {
            step: step.into(),
            what: what.into(),
        })
}

fn records(m: &DMatrix<f64>, step: &str, what: &str) -> Result<Vec<[f64; 2]>, SynthError> {
    eigenvalues(m)
        .map(|v| v.iter().map(|z| [z.re, z.im]).collect())
        .ok_or_else(|| SynthError::Eigen {
            step: step.into(),
            what: what.into(),
        })
}

/// Largest distance from each eigenvalue of `a` to the nearest unused one of `b` (greedy).
pub fn spectrum_distance(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    let mut used = vec![false; b.len()];
    let mut worst = 0.0f64;
    for z in a {
        let (k, d) = b
            .iter()
            .enumerate()
            .filter(|(k, _)| !used[*k])
            .map(|(k, w)| (k, ((z[0] - w[0]).powi(2) + (z[1] - w[1]).powi(2)).sqrt()))
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .unwrap_or((0, f64::INFINITY));
        used[k] = true;
        worst = worst.max(d);
    }
    worst
}

/// The output-mismatch channel of rule-dependent outputs (METHOD.md §3d): the injection
/// variables `Y_j = P T K_j` and the projected output maps.
struct OutputMismatch<'a> {
    y: &'a [Expr],
    proj: &'a ProjectedOutputs,
}

/// Adds the H∞ LMIs of §3c for all pairs (plant vertex i, observer rule j) and the disk
/// region; `ptm[j]` = P T M_j, `pti` = P T Ī, `p` = P as expressions.
#[allow(clippy::too_many_arguments)]
fn add_hinf_lmis(
    prob: &mut Problem,
    plant: &Plant,
    opts: &ObserverOptions,
    ptm: &[Expr],
    pti: &Expr,
    p: &Expr,
    lambda2: &Expr,
    gamma2: &Expr,
    beta_d: f64,
    outputs: Option<&OutputMismatch<'_>>,
) -> Result<usize, SynthError> {
    const STEP: &str = "observer LMIs";
    let e = step_err(STEP);
    let (n, m, nd) = (plant.n(), plant.m(), plant.nd());
    let ne = ptm[0].rows();
    let id_e = Expr::identity(ne);
    let mut count = 0;
    let p2 = match opts.variant {
        ObserverVariant::Augmented => Some(prob.symmetric("P2", n)),
        ObserverVariant::Perturbation => None,
    };
    if let Some(p2) = &p2 {
        prob.positive_definite("P2 ≻ 0", p2.expr(), opts.margin)
            .map_err(&e)?;
    }
    // The disturbance enters in units that give B_d unit norm, by the exact congruence
    // diag(I, I, I, β I) of the perturbation-variant LMI: the d column block becomes β P T Ī B_d
    // and its diagonal −β² γ² I = −γ̃² I (`solve_hinf` makes γ̃² the solver's variable), so
    // the interior-point solver sees blocks and a variable of one scale (a PSD cone can only
    // be equilibrated as a whole; the three-tank's B_d = 0.0127 took 33 iterations unscaled,
    // 24 scaled). The margin is carried over exactly: with E = diag(I, I, I, β² I) and
    // μ = min(1, β²), M̃ + ε (E − μ I) ⪯ −ε μ I is M̃ + ε E ⪯ 0, that is M ⪯ −ε I for the
    // original M: the same margin, while the solver keeps one of its own. (β = 1 for the
    // augmented variant, whose LMI below is not scaled: μ = 1 there.)
    let mu = (beta_d * beta_d).min(1.0);
    // Without rule-dependent outputs one mode per observer rule j; with them one per pair
    // (j, l) of the injection's rule j and the output estimate's rule l (§3d), `ptm[j r + l]`.
    let r = plant.r();
    let modes: Vec<(usize, usize)> = if outputs.is_some() {
        (0..r).flat_map(|j| (0..r).map(move |l| (j, l))).collect()
    } else {
        (0..r).map(|j| (j, j)).collect()
    };
    if opts.premise_measured && outputs.is_some() {
        return Err(SynthError::Invalid {
            step: STEP.into(),
            what: "a measured premise with rule-dependent outputs: a fixed reading of y does not measure the premise".into(),
        });
    }
    if opts.premise_measured {
        if let Some(j) = (0..r).find(|&j| !plant.vertices.iter().any(|v| v.rule == j)) {
            return Err(SynthError::Invalid {
                step: STEP.into(),
                what: format!(
                    "a measured premise needs a plant vertex of every rule; rule {} has none",
                    j + 1
                ),
            });
        }
    }
    for (vi, v) in plant.vertices.iter().enumerate() {
        for (q, &(j, l)) in modes.iter().enumerate() {
            // a measured premise: the observer's weights are the plant's, so the loop at any
            // weights is the combination of the matched pairs alone (METHOD.md §6a)
            if opts.premise_measured && j != v.rule {
                continue;
            }
            let da = &v.a - &plant.a[j];
            let db = &v.b - &plant.b[j];
            let top = ptm[q].he().and_then(|h| h.add(&id_e)).map_err(&e)?;
            let name = if outputs.is_some() {
                format!(
                    "observer LMI (plant vertex {}, rule {}, observer rule {}, output rule {})",
                    vi + 1,
                    v.rule + 1,
                    j + 1,
                    l + 1
                )
            } else {
                format!(
                    "observer LMI (plant vertex {}, rule {}, observer rule {})",
                    vi + 1,
                    v.rule + 1,
                    j + 1
                )
            };
            let lmi = match &p2 {
                None => {
                    let mut w = DMatrix::zeros(n, n + m + nd);
                    w.view_mut((0, 0), (n, n)).copy_from(&da);
                    w.view_mut((0, n), (n, m)).copy_from(&db);
                    w.view_mut((0, n + m), (n, nd))
                        .copy_from(&(&plant.bd * beta_d));
                    let mut off = pti.rmul(&w).map_err(&e)?;
                    if let Some(o) = outputs {
                        // −P T K_j (ΔC̃_il x + ΔD̃_il u) = −Y_j [ΔC̃_il ΔD̃_il 0] ω (METHOD.md §3d)
                        let p_rows = o.proj.c[l].nrows();
                        let mut wc = DMatrix::zeros(p_rows, n + m + nd);
                        wc.view_mut((0, 0), (p_rows, n))
                            .copy_from(&(&o.proj.vertex_c[vi] - &o.proj.c[l]));
                        wc.view_mut((0, n), (p_rows, m))
                            .copy_from(&(&o.proj.vertex_d[vi] - &o.proj.d[l]));
                        off = off.sub(&o.y[j].rmul(&wc).map_err(&e)?).map_err(&e)?;
                    }
                    let d = Expr::diag(&[
                        &lambda2.kron_left(&DMatrix::identity(n, n)),
                        &lambda2.kron_left(&DMatrix::identity(m, m)),
                        &gamma2.kron_left(&(DMatrix::identity(nd, nd) * (beta_d * beta_d))),
                    ])
                    .neg();
                    let scaled =
                        Expr::sym_block(&[vec![Some(&top)], vec![Some(&off.t()), Some(&d)]])
                            .map_err(&e)?;
                    let mut shift = DMatrix::from_element(ne + n + m + nd, 1, 1.0 - mu);
                    for k in ne + n + m..ne + n + m + nd {
                        shift[k] = beta_d * beta_d - mu;
                    }
                    scaled
                        .add(&Expr::constant(
                            &(DMatrix::from_diagonal(&shift.column(0)) * opts.margin),
                        ))
                        .map_err(&e)?
                }
                Some(p2) => {
                    let p2e = p2.expr();
                    let c12 = pti.rmul(&da).map_err(&e)?;
                    let c13 = pti.rmul(&db).map_err(&e)?;
                    let c14 = pti.rmul(&plant.bd).map_err(&e)?;
                    let c22 = p2e.rmul(&v.a).and_then(|x| x.he()).map_err(&e)?;
                    let c23 = p2e.rmul(&v.b).map_err(&e)?;
                    let c24 = p2e.rmul(&plant.bd).map_err(&e)?;
                    let l = lambda2.kron_left(&DMatrix::identity(m, m)).neg();
                    let g = gamma2.kron_left(&DMatrix::identity(nd, nd)).neg();
                    let z = Expr::zeros(nd, m);
                    Expr::sym_block(&[
                        vec![Some(&top)],
                        vec![Some(&c12.t()), Some(&c22)],
                        vec![Some(&c13.t()), Some(&c23.t()), Some(&l)],
                        vec![Some(&c14.t()), Some(&c24.t()), Some(&z), Some(&g)],
                    ])
                    .map_err(&e)?
                }
            };
            prob.negative_definite(&name, lmi, opts.margin * mu)
                .map_err(&e)?;
            count += 1;
        }
    }
    if let Some((centre, radius)) = opts.disk {
        if !(centre.is_finite() && radius.is_finite() && radius > 0.0) {
            return Err(SynthError::Invalid {
                step: STEP.into(),
                what: format!(
                    "disk ({centre}, {radius}) needs a finite centre and a positive radius"
                ),
            });
        }
        let q = -centre;
        for (j, ptmj) in ptm.iter().enumerate() {
            let rp = p.scale(-radius);
            let off = p.scale(q).add(ptmj).map_err(&e)?;
            let lmi =
                Expr::sym_block(&[vec![Some(&rp)], vec![Some(&off.t()), Some(&rp)]]).map_err(&e)?;
            let (jr, lr) = modes[j];
            let label = if outputs.is_some() {
                format!(
                    "disk region (observer rule {}, output rule {})",
                    jr + 1,
                    lr + 1
                )
            } else {
                format!("disk region (observer rule {})", j + 1)
            };
            prob.negative_definite(&label, lmi, opts.margin)
                .map_err(&e)?;
            count += 1;
        }
    }
    Ok(count)
}

/// `β = 1/‖B_d‖₂` clamped to [1e-4, 1e4]: the disturbance unit that gives B_d unit norm in the
/// perturbation-variant observer LMI; 1 for the augmented variant (not scaled) and when B_d is
/// zero or not finite. Clamped because γ² cannot drop below about the margin ε, so a far
/// larger β would make the scaled d block ε β² dominate instead of balancing it.
fn disturbance_scale(plant: &Plant, opts: &ObserverOptions) -> f64 {
    let bd = &plant.bd;
    if opts.variant != ObserverVariant::Perturbation
        || bd.is_empty()
        || bd.iter().any(|v| !v.is_finite())
    {
        return 1.0;
    }
    let norm = bd.clone().svd(false, false).singular_values.max();
    if norm > 0.0 {
        (1.0 / norm).clamp(1e-4, 1e4)
    } else {
        1.0
    }
}

/// Adds the H∞ LMIs, minimises `w_γ γ² + w_λ λ²`, solves (re-centred) and rejects a point the
/// f64 re-check does not accept; returns the solution, its report and γ (in the caller's
/// units: the solver's variable is γ̃² = β² γ²). Shared by both structures.
fn solve_hinf(
    prob: &mut Problem,
    plant: &Plant,
    opts: &ObserverOptions,
    (ptm, pti, pe): (&[Expr], &Expr, &Expr),
    (lambda2, gamma2): (&lmi::Var, &lmi::Var),
    step: &'static str,
    outputs: Option<&OutputMismatch<'_>>,
) -> Result<(lmi::Solution, LmiReport, f64), SynthError> {
    let e = step_err(step);
    // the solver's variable is γ̃² = β² γ² (β of [`disturbance_scale`]), of unit scale
    let beta_d = disturbance_scale(plant, opts);
    let beta2 = beta_d * beta_d;
    let count = add_hinf_lmis(
        prob,
        plant,
        opts,
        ptm,
        pti,
        pe,
        &lambda2.expr(),
        &gamma2.expr().scale(1.0 / beta2),
        beta_d,
        outputs,
    )?;
    let obj = gamma2
        .expr()
        .scale(opts.weight_gamma / beta2)
        .add(&lambda2.expr().scale(opts.weight_lambda))
        .map_err(&e)?;
    prob.minimize(obj).map_err(&e)?;
    let sol = crate::solve_recentred(prob).map_err(&e)?;
    let mut lmi = LmiReport::from_solution(&sol);
    lmi.lmis = count;
    if !lmi.verified {
        return Err(infeasible(step, &lmi));
    }
    let gamma = sol.scalar(gamma2).max(0.0).sqrt() / beta_d;
    Ok((sol, lmi, gamma))
}

fn check_options(opts: &ObserverOptions) -> Result<(), SynthError> {
    for (name, v) in [
        ("weight_gamma", opts.weight_gamma),
        ("weight_lambda", opts.weight_lambda),
        ("margin", opts.margin),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(SynthError::Invalid {
                step: "observer options".into(),
                what: format!("{name} = {v} must be finite and ≥ 0"),
            });
        }
    }
    Ok(())
}

/// Designs an observer (METHOD.md §3) for every pair (plant vertex, observer rule); with
/// [`ObserverOptions::premise_measured`] for the matched pairs only (§6a).
pub fn design_observer(
    plant: &Plant,
    opts: &ObserverOptions,
) -> Result<ObserverDesign, SynthError> {
    check_options(opts)?;
    match opts.structure {
        ObserverStructure::Paper => design_paper(plant, opts),
        ObserverStructure::Injection => design_injection(plant, opts),
    }
}

fn infeasible(step: &str, report: &LmiReport) -> SynthError {
    SynthError::Infeasible {
        step: step.into(),
        status: report.status.to_string(),
        failed: report.first_failure.clone(),
        hint: "relax the disk region, check that the vertices are observable/stable as the structure needs".into(),
        report: Some(Box::new(report.clone())),
    }
}

fn design_paper(plant: &Plant, opts: &ObserverOptions) -> Result<ObserverDesign, SynthError> {
    const STEP: &str = "observer (paper structure)";
    let e = step_err(STEP);
    let (n, p, s) = (plant.n(), plant.p(), plant.s());
    if plant.outputs.is_some() {
        return Err(SynthError::Invalid {
            step: STEP.into(),
            what: "rule-dependent outputs need the injection structure (METHOD.md §3d)".into(),
        });
    }
    if s != p {
        return Err(SynthError::Invalid {
            step: STEP.into(),
            what: format!("the paper's structure needs one fault per sensor (s = p), got s = {s}, p = {p}; use the injection structure"),
        });
    }
    let desc = Descriptor::new(plant);
    // The paper augments with h = D_f f (C̄ = [C I]); f̂ = D_f⁻¹ ĥ. With D_f = I this is §2.
    let df_inv = inv(STEP, "D_f", &plant.df)?;
    let c = &plant.c;
    let mut prob = Problem::new();
    // With a disk region the perturbation variant's first back-off (feasibility at 0.1 %) is
    // measured to stall (METHOD.md §6, "Backing off"): solve the second beside it, for the same
    // answer sooner. Elsewhere (the augmented variant, no disk) that form can succeed, and the
    // second would only cost a core.
    prob.set_concurrent_back_offs(
        opts.variant == ObserverVariant::Perturbation && opts.disk.is_some(),
    );
    let p11 = prob.symmetric("P11", n);
    let p12 = prob.symmetric("P12", p);
    let n1 = prob.full("N1", n, p);
    let n2 = prob.full("N2", p, p);
    let lambda2 = prob.scalar("λ²");
    let gamma2 = prob.scalar("γ̃² = β² γ²");
    prob.positive_definite("P11 ≻ 0", p11.expr(), opts.margin)
        .map_err(&e)?;
    prob.positive_definite("P12 ≻ 0", p12.expr(), opts.margin)
        .map_err(&e)?;
    let (p11e, p12e, n1e, n2e) = (p11.expr(), p12.expr(), n1.expr(), n2.expr());
    let n1c = n1e.rmul(c).map_err(&e)?;
    let n2c = n2e.rmul(c).map_err(&e)?;
    let mut ptm = Vec::new();
    for a in &plant.a {
        // P E⁻¹ S_j = [[P11 A_j + N1 C, N1], [−P12 C A_j − N2 C, −N2]]
        let b11 = p11e.rmul(a).and_then(|x| x.add(&n1c)).map_err(&e)?;
        let b21 = p12e
            .rmul(&(c * a))
            .map_err(&e)?
            .neg()
            .sub(&n2c)
            .map_err(&e)?;
        ptm.push(
            Expr::block(&[
                vec![Some(&b11), Some(&n1e)],
                vec![Some(&b21), Some(&n2e.neg())],
            ])
            .map_err(&e)?,
        );
    }
    let pti = Expr::block(&[
        vec![Some(&p11e)],
        vec![Some(&p12e.rmul(c).map_err(&e)?.neg())],
    ])
    .map_err(&e)?;
    let pe = Expr::diag(&[&p11e, &p12e]);
    let (sol, lmi, gamma) = solve_hinf(
        &mut prob,
        plant,
        opts,
        (&ptm, &pti, &pe),
        (&lambda2, &gamma2),
        STEP,
        None,
    )?;
    let (p11v, p12v, n1v, n2v) = (
        sol.value(&p11),
        sol.value(&p12),
        sol.value(&n1),
        sol.value(&n2),
    );
    // Recovery (21): W = P12⁻¹N2 − C P11⁻¹N1, ℘ = W⁻¹, Ω = P11⁻¹ N1 ℘.
    let p11i = inv(STEP, "P11", &p11v)?;
    let p12i = inv(STEP, "P12", &p12v)?;
    let w = &p12i * &n2v - c * &p11i * &n1v;
    let wp = inv(STEP, "W (so E would be singular)", &w)?;
    let omega = &p11i * &n1v * &wp;
    let g = vstack(&omega, &wp);
    let c_bar_h = crate::descriptor::hstack(c, &DMatrix::identity(p, p));
    let e_mat = &desc.e_bar + &g * &c_bar_h;
    let t = inv(STEP, "E", &e_mat)?;
    let l = vstack(&DMatrix::zeros(n, p), &DMatrix::identity(p, p));
    let s_list: Vec<DMatrix<f64>> = plant
        .a
        .iter()
        .map(|a| &block_diag(a, &DMatrix::zeros(p, p)) - &l * &c_bar_h)
        .collect();
    let mut error_eigenvalues = Vec::new();
    let mut identity_error = 0.0f64;
    for (j, sj) in s_list.iter().enumerate() {
        let ev = records(&(&t * sj), STEP, &format!("E⁻¹S_{}", j + 1))?;
        let mut union = records(&plant.a[j], STEP, &format!("A_{}", j + 1))?;
        union.extend(records(&(-&w), STEP, "−W")?);
        identity_error = identity_error.max(spectrum_distance(&ev, &union));
        error_eigenvalues.push(ev);
    }
    let svd = e_mat.clone().svd(false, false);
    let cond_e = svd.singular_values.max() / svd.singular_values.min();
    // Express in f-coordinates when D_f ≠ I: x̄ = [x; f] = diag(I, D_f⁻¹) [x; h].
    let to_f = block_diag(&DMatrix::identity(n, n), &df_inv);
    let from_f = block_diag(&DMatrix::identity(n, n), &plant.df);
    let e_f = &e_mat * &from_f;
    let t_f = &to_f * &t;
    let m_f: Vec<DMatrix<f64>> = s_list.iter().map(|sj| sj * &from_f).collect();
    let h_f = &to_f * &l;
    Ok(ObserverDesign {
        structure: ObserverStructure::Paper,
        variant: opts.variant,
        gamma,
        lambda: sol.scalar(&lambda2).max(0.0).sqrt(),
        det_e: e_mat.determinant(),
        cond_e,
        e: e_f,
        t: t_f,
        g: g.clone(),
        m: m_f,
        k: vec![l.clone(); plant.r()],
        n: vec![DMatrix::zeros(n + p, p); plant.r()],
        h: h_f,
        b_bar: desc.b_bar.clone(),
        i_bar: desc.i_bar.clone(),
        error_eigenvalues,
        fault_blindness: 0.0,
        paper: Some(PaperMatrices {
            s: s_list,
            l,
            wp,
            omega,
            w,
            n1: n1v,
            n2: n2v,
            p11: p11v,
            p12: p12v,
            eigenvalue_identity_error: identity_error,
        }),
        rule_outputs: None,
        lmi,
    })
}

fn design_injection(plant: &Plant, opts: &ObserverOptions) -> Result<ObserverDesign, SynthError> {
    const STEP: &str = "observer (output injection)";
    let e = step_err(STEP);
    let (n, p, s) = (plant.n(), plant.p(), plant.s());
    let desc = Descriptor::new(plant);
    let df_pinv = pseudo_inverse(&plant.df).ok_or_else(|| SynthError::Singular {
        step: STEP.into(),
        what: "D_f".into(),
    })?;
    let g = vstack(&DMatrix::zeros(n, p), &df_pinv);
    // E uses the reference C: D_f⁺ C̃_j = D_f⁺ C for every rule (§3d), so E is common.
    let e_mat = &desc.e_bar + &g * &desc.c_bar;
    let t = inv(STEP, "E", &e_mat)?;
    let ne = n + s;
    let proj = plant.projected_outputs();
    if proj.is_some() && opts.variant != ObserverVariant::Perturbation {
        return Err(SynthError::Invalid {
            step: STEP.into(),
            what: "rule-dependent outputs need the perturbation variant (METHOD.md §3d)".into(),
        });
    }
    // C̄_j = [C̃_j D_f] per rule (all C̄ without rule-dependent outputs).
    let c_bar: Vec<DMatrix<f64>> = match &proj {
        Some(o) => o.c.iter().map(|c| hstack(c, &plant.df)).collect(),
        None => vec![desc.c_bar.clone(); plant.r()],
    };
    let mut prob = Problem::new();
    let pv = prob.symmetric("P", ne);
    let y: Vec<_> = (0..plant.r())
        .map(|j| prob.full(&format!("Y{}", j + 1), ne, p))
        .collect();
    let lambda2 = prob.scalar("λ²");
    let gamma2 = prob.scalar("γ̃² = β² γ²");
    prob.positive_definite("P ≻ 0", pv.expr(), opts.margin)
        .map_err(&e)?;
    let pe = pv.expr();
    // P T M_jl = P T Ã_j − Y_j C̄_l: l = j without rule-dependent outputs, every pair with them
    let pairs: Vec<(usize, usize)> = if proj.is_some() {
        (0..plant.r())
            .flat_map(|j| (0..plant.r()).map(move |l| (j, l)))
            .collect()
    } else {
        (0..plant.r()).map(|j| (j, j)).collect()
    };
    let mut ptm = Vec::new();
    for &(j, l) in &pairs {
        ptm.push(
            pe.rmul(&(&t * &desc.a_tilde[j]))
                .and_then(|x| x.sub(&y[j].expr().rmul(&c_bar[l])?))
                .map_err(&e)?,
        );
    }
    let pti = pe.rmul(&(&t * &desc.i_bar)).map_err(&e)?;
    let y_exprs: Vec<Expr> = y.iter().map(|v| v.expr()).collect();
    let mismatch = proj
        .as_ref()
        .map(|proj| OutputMismatch { y: &y_exprs, proj });
    let (sol, lmi, gamma) = solve_hinf(
        &mut prob,
        plant,
        opts,
        (&ptm, &pti, &pe),
        (&lambda2, &gamma2),
        STEP,
        mismatch.as_ref(),
    )?;
    let p_inv = inv(STEP, "P", &sol.value(&pv))?;
    let k: Vec<DMatrix<f64>> = y.iter().map(|yj| &e_mat * &p_inv * sol.value(yj)).collect();
    let m: Vec<DMatrix<f64>> = desc
        .a_tilde
        .iter()
        .zip(&k)
        .zip(&c_bar)
        .map(|((a, kj), cj)| a - kj * cj)
        .collect();
    let tg = &t * &g;
    let nmat: Vec<DMatrix<f64>> = k.iter().zip(&m).map(|(kj, mj)| kj + mj * &tg).collect();
    let fault_blindness = nmat
        .iter()
        .map(|nj| (nj * &plant.df).amax())
        .fold(0.0, f64::max);
    let mut error_eigenvalues = Vec::new();
    for (j, mj) in m.iter().enumerate() {
        error_eigenvalues.push(records(&(&t * mj), STEP, &format!("T M_{}", j + 1))?);
    }
    let svd = e_mat.clone().svd(false, false);
    let rule_outputs = proj.map(|o| {
        let mut outputs = ObserverOutputs {
            a_tilde: desc.a_tilde.clone(),
            m_pairs: Vec::new(),
            c_tilde: o.c,
            d_tilde: o.d,
            k_df: k.iter().map(|kj| kj * &plant.df).collect(),
        };
        outputs.m_pairs = outputs.pair_matrices(&k, &plant.df);
        outputs
    });
    let b_bar = desc.b_bar;
    Ok(ObserverDesign {
        structure: ObserverStructure::Injection,
        variant: opts.variant,
        gamma,
        lambda: sol.scalar(&lambda2).max(0.0).sqrt(),
        det_e: e_mat.determinant(),
        cond_e: svd.singular_values.max() / svd.singular_values.min(),
        e: e_mat,
        t,
        g,
        m,
        k,
        n: nmat,
        h: tg,
        b_bar,
        i_bar: desc.i_bar,
        error_eigenvalues,
        fault_blindness,
        paper: None,
        rule_outputs,
        lmi,
    })
}
