//! `tsftc analyze MODEL.json`: vertex eigenvalues, common quadratic stability, decay rate and
//! the common-P L2 gain of a set of vertex matrices.

use crate::matrices::model_file::ModelFile;
use crate::Error;
use nalgebra::DMatrix;
use serde::Serialize;
use synth::analysis::{common_quadratic_stability, decay_rate, l2_analysis, L2Status};
use synth::LmiReport;
use tsmodel::linalg::eigenvalues;

/// The JSON object `tsftc analyze --json` prints; the keys are a contract.
#[derive(Debug, Serialize)]
pub struct AnalysisReport {
    /// Number of vertices r.
    pub rules: usize,
    /// States n.
    pub n: usize,
    /// Inputs m (columns of B), when B is given.
    pub inputs: Option<usize>,
    /// Outputs p (rows of C), when C is given.
    pub outputs: Option<usize>,
    /// Sensor-fault channels s (columns of D_f), when D_f is given.
    pub fault_channels: Option<usize>,
    /// Per vertex, eigenvalues of A_i as `[re, im]` pairs.
    pub vertex_eigenvalues: Vec<Vec<[f64; 2]>>,
    /// Every vertex is Hurwitz.
    pub vertices_hurwitz: bool,
    /// A common P ≻ 0 with He(P A_i) ≺ 0 exists (re-checked in f64).
    pub quadratically_stable: bool,
    /// Largest common-P decay rate α (1/s), when quadratically stable.
    pub decay_rate: Option<f64>,
    /// L2 gain from d to z = C_z x: for one vertex the exact H∞ norm (Hamiltonian method), for
    /// several the common-P bound; null exactly when `l2_status` says why.
    pub l2_gain: Option<f64>,
    /// What was established about the L2 gain (`verified`, `not-quadratically-stable`,
    /// `no-disturbance-input`, or `unverified` with the solver status and worst eigenvalue).
    pub l2_status: L2Status,
    /// The bounded-real LMI bound beside the exact value (for one vertex), when verified.
    pub l2_lmi_bound: Option<f64>,
    /// Exact H∞ norm of each vertex (lower bounds of any common-P bound).
    pub vertex_hinf: Vec<f64>,
    /// The quadratic-stability LMI solve.
    pub lmi: LmiReport,
    /// The bounded-real LMI solve, when run.
    pub l2_lmi: Option<LmiReport>,
}

/// Vertex eigenvalues, common quadratic stability (METHOD.md §6 tools), decay rate and L2 gain
/// of a model file.
///
/// ```
/// let m = pipeline::matrices::model_file::ModelFile::parse("m.json", r#"{"A": [[[-1, 0], [0, -2]]]}"#)?;
/// let r = pipeline::matrices::analyze::analyze(&m)?;
/// assert!(r.quadratically_stable);
/// # Ok::<(), pipeline::Error>(())
/// ```
///
/// # Errors
/// Synthesis errors (an eigenvalue iteration that does not converge, a solver failure).
pub fn analyze(model: &ModelFile) -> Result<AnalysisReport, Error> {
    let n = model.n();
    let mut vertex_eigenvalues = Vec::with_capacity(model.a.len());
    for (i, a) in model.a.iter().enumerate() {
        let ev = eigenvalues(a)
            .ok_or_else(|| Error::Failed(format!("eigenvalues of A[{i}] did not converge")))?;
        vertex_eigenvalues.push(ev.iter().map(|z| [z.re, z.im]).collect::<Vec<_>>());
    }
    let vertices_hurwitz = vertex_eigenvalues
        .iter()
        .all(|v| v.iter().all(|z| z[0] < 0.0));
    let qs = common_quadratic_stability(&model.a)?;
    let decay = if qs.stable {
        decay_rate(&model.a, 1e-4)?.map(|d| d.alpha)
    } else {
        None
    };
    let cz = model.cz.clone().unwrap_or_else(|| DMatrix::identity(n, n));
    let l2 = l2_analysis(&model.a, model.bd.as_ref(), &cz)?;
    Ok(AnalysisReport {
        rules: model.a.len(),
        n,
        inputs: model.b.as_ref().map(|b| b[0].ncols()),
        outputs: model.c.as_ref().map(|c| c.nrows()),
        fault_channels: model.df.as_ref().map(|d| d.ncols()),
        vertex_eigenvalues,
        vertices_hurwitz,
        quadratically_stable: qs.stable,
        decay_rate: decay,
        l2_gain: l2.gamma,
        l2_status: l2.status,
        l2_lmi_bound: l2.lmi_bound,
        vertex_hinf: l2.vertex_hinf,
        lmi: qs.lmi,
        l2_lmi: l2.lmi,
    })
}

/// The readable summary printed without `--json`.
pub fn summary(r: &AnalysisReport) -> String {
    let mut s = format!("T–S model: {} vertices, n = {}\n", r.rules, r.n);
    for (i, ev) in r.vertex_eigenvalues.iter().enumerate() {
        let list: Vec<String> = ev
            .iter()
            .map(|z| {
                if z[1] == 0.0 {
                    format!("{:.4}", z[0])
                } else {
                    format!("{:.4}{:+.4}i", z[0], z[1])
                }
            })
            .collect();
        let stable = if ev.iter().all(|z| z[0] < 0.0) {
            "Hurwitz"
        } else {
            "NOT Hurwitz"
        };
        s += &format!("  A_{}: eig = [{}]  ({stable})\n", i + 1, list.join(", "));
    }
    let verdict = if r.quadratically_stable {
        "yes (common P found and re-checked)"
    } else {
        "no common quadratic Lyapunov function"
    };
    s += &format!("quadratically stable: {verdict}\n");
    if let Some(a) = r.decay_rate {
        s += &format!("decay-rate bound α: {a:.4} 1/s\n");
    }
    match (r.l2_gain, r.rules) {
        (Some(g), 1) => {
            s += &format!("L2 gain (d → z): {g:.6} (exact H∞ norm, Hamiltonian method)");
            if let Some(b) = r.l2_lmi_bound {
                s += &format!("; bounded-real LMI bound {b:.6}");
            }
            s += &format!("; {}\n", r.l2_status);
        }
        (Some(g), _) => s += &format!("L2-gain bound (d → z): {g:.6}; {}\n", r.l2_status),
        (None, _) => s += &format!("L2 gain: {}\n", r.l2_status),
    }
    let worst = r
        .lmi
        .worst_eigenvalue
        .map_or("n/a".to_string(), |w| format!("{w:.3e}"));
    s += &format!(
        "LMI: {} in {} iterations, {:.1} ms; worst re-evaluated eigenvalue {worst}\n",
        r.lmi.status,
        r.lmi.iterations,
        r.lmi.solve_seconds * 1e3
    );
    s
}
