//! Common-Lyapunov analysis of a set of vertex matrices `A_i`: quadratic stability, a
//! decay-rate bound and the common-P L2-gain bound (bounded-real lemma over all vertices).

use crate::{LmiReport, SynthError};
use lmi::{Expr, Problem};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use tsmodel::linalg::spectral_abscissa;

/// Checks that `a` is a non-empty list of finite square matrices of one size; returns `n`.
pub fn check_vertices(step: &str, a: &[DMatrix<f64>]) -> Result<usize, SynthError> {
    let first = a.first().ok_or_else(|| SynthError::Dimension {
        step: step.into(),
        what: "no vertex matrices".into(),
    })?;
    let n = first.nrows();
    for (i, ai) in a.iter().enumerate() {
        if ai.shape() != (n, n) || n == 0 {
            return Err(SynthError::Dimension {
                step: step.into(),
                what: format!(
                    "A_{} is {}×{}, expected {n}×{n} (square, same for all vertices)",
                    i + 1,
                    ai.nrows(),
                    ai.ncols()
                ),
            });
        }
        if ai.iter().any(|v| !v.is_finite()) {
            return Err(SynthError::NonFinite {
                step: step.into(),
                what: format!("A_{}", i + 1),
            });
        }
    }
    Ok(n)
}

fn trace(e: &Expr) -> Result<Expr, lmi::LmiError> {
    (0..e.rows()).try_fold(Expr::scalar(0.0), |acc, i| {
        acc.add(&e.sub_block(i, i, 1, 1)?)
    })
}

/// Result of the common quadratic stability test.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct QuadraticStability {
    /// A common `P ≻ 0` with `He(P A_i) ≺ 0` for all i was found and re-checked in f64.
    pub stable: bool,
    /// The certificate (normalised by `P ⪰ I`, minimum trace), when found.
    pub p: Option<DMatrix<f64>>,
    /// Solver statistics and re-check.
    pub lmi: LmiReport,
}

/// Common quadratic stability: `P ⪰ I`, `He(P A_i) ⪯ −I` for all i, minimise tr P.
/// Both conditions are homogeneous in P, so the normalisation loses nothing.
pub fn common_quadratic_stability(a: &[DMatrix<f64>]) -> Result<QuadraticStability, SynthError> {
    const STEP: &str = "quadratic stability";
    let n = check_vertices(STEP, a)?;
    let mut prob = Problem::new();
    let p = prob.symmetric("P", n);
    let pe = p.expr();
    prob.positive_definite("P ⪰ I", pe.clone(), 1.0)
        .map_err(SynthError::lmi(STEP))?;
    for (i, ai) in a.iter().enumerate() {
        let he = pe
            .rmul(ai)
            .and_then(|x| x.he())
            .map_err(SynthError::lmi(STEP))?;
        prob.negative_definite(&format!("He(P A_{}) ≺ 0", i + 1), he, 1.0)
            .map_err(SynthError::lmi(STEP))?;
    }
    prob.minimize(trace(&pe).map_err(SynthError::lmi(STEP))?)
        .map_err(SynthError::lmi(STEP))?;
    let sol = prob.solve().map_err(SynthError::lmi(STEP))?;
    let lmi = LmiReport::from_solution(&sol);
    let stable = lmi.verified;
    Ok(QuadraticStability {
        stable,
        p: stable.then(|| sol.value(&p)),
        lmi,
    })
}

/// Result of the decay-rate bisection.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DecayRate {
    /// Largest α found with a common P: `He(P (A_i + α I)) ≺ 0` for all i (so every
    /// trajectory of the convex sum decays at least like `e^{−α t}`).
    pub alpha: f64,
    /// Upper bound of the final bisection interval.
    pub alpha_upper: f64,
    /// The certificate at `alpha`.
    pub p: DMatrix<f64>,
    /// Statistics of the last feasible solve.
    pub lmi: LmiReport,
    /// Number of LMI solves in the bisection.
    pub solves: usize,
}

fn decay_feasible(
    a: &[DMatrix<f64>],
    alpha: f64,
) -> Result<Option<(DMatrix<f64>, LmiReport)>, SynthError> {
    const STEP: &str = "decay rate";
    let n = a[0].nrows();
    let mut prob = Problem::new();
    let p = prob.symmetric("P", n);
    let pe = p.expr();
    prob.positive_definite("P ⪰ I", pe.clone(), 1.0)
        .map_err(SynthError::lmi(STEP))?;
    for (i, ai) in a.iter().enumerate() {
        let shifted = ai + DMatrix::identity(n, n) * alpha;
        let he = pe
            .rmul(&shifted)
            .and_then(|x| x.he())
            .map_err(SynthError::lmi(STEP))?;
        prob.negative_definite(&format!("He(P (A_{} + αI)) ≺ 0", i + 1), he, 1e-6)
            .map_err(SynthError::lmi(STEP))?;
    }
    prob.minimize(trace(&pe).map_err(SynthError::lmi(STEP))?)
        .map_err(SynthError::lmi(STEP))?;
    let sol = prob.solve().map_err(SynthError::lmi(STEP))?;
    let report = LmiReport::from_solution(&sol);
    Ok(report.verified.then(|| (sol.value(&p), report)))
}

/// Largest common-P decay rate by bisection on α (the LMI is bilinear in α and P), to an
/// absolute tolerance `tol`. `None` when the vertices are not quadratically stable.
/// The search starts from `[0, min_i −abscissa(A_i)]`: no common P can beat a single vertex.
pub fn decay_rate(a: &[DMatrix<f64>], tol: f64) -> Result<Option<DecayRate>, SynthError> {
    const STEP: &str = "decay rate";
    check_vertices(STEP, a)?;
    if !(tol.is_finite() && tol > 0.0) {
        return Err(SynthError::Invalid {
            step: STEP.into(),
            what: format!("tolerance must be positive, got {tol}"),
        });
    }
    let mut hi = f64::INFINITY;
    for (i, ai) in a.iter().enumerate() {
        let abscissa = spectral_abscissa(ai).ok_or_else(|| SynthError::Eigen {
            step: STEP.into(),
            what: format!("A_{}", i + 1),
        })?;
        hi = hi.min(-abscissa);
    }
    let mut solves = 1;
    let Some(mut best) = decay_feasible(a, 0.0)? else {
        return Ok(None);
    };
    if hi <= 0.0 {
        return Ok(None);
    }
    let mut lo = 0.0;
    while hi - lo > tol && solves < 100 {
        let mid = 0.5 * (lo + hi);
        solves += 1;
        match decay_feasible(a, mid)? {
            Some(found) => {
                lo = mid;
                best = found;
            }
            None => hi = mid,
        }
    }
    Ok(Some(DecayRate {
        alpha: lo,
        alpha_upper: hi,
        p: best.0,
        lmi: best.1,
        solves,
    }))
}

/// Result of the bounded-real-lemma L2-gain bound.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct L2Gain {
    /// The bound γ: `‖z‖₂ ≤ γ ‖d‖₂` for every convex combination of the vertices (zero state).
    pub gamma: f64,
    /// The common certificate P.
    pub p: DMatrix<f64>,
    /// Solver statistics and re-check.
    pub lmi: LmiReport,
}

/// Strict margin used on the bounded-real LMIs (small, so γ is accurate).
pub const BRL_MARGIN: f64 = 1e-8;

/// Common-P L2-gain bound from `d` to `z = C_z x` for `ẋ = A_i x + B_d d` (bounded-real lemma):
/// `[[He(P A_i) + C_zᵀ C_z, P B_d], [*, −γ² I]] ≺ 0` for all i, `P ≻ 0`, minimise γ².
/// `None` when no common certificate exists (re-checked in f64).
pub fn l2_gain(
    a: &[DMatrix<f64>],
    bd: &DMatrix<f64>,
    cz: &DMatrix<f64>,
) -> Result<Option<L2Gain>, SynthError> {
    const STEP: &str = "L2 gain";
    let n = check_vertices(STEP, a)?;
    if bd.nrows() != n || bd.ncols() == 0 {
        return Err(SynthError::Dimension {
            step: STEP.into(),
            what: format!("B_d is {}×{}, expected {n}×(≥1)", bd.nrows(), bd.ncols()),
        });
    }
    if cz.ncols() != n || cz.nrows() == 0 {
        return Err(SynthError::Dimension {
            step: STEP.into(),
            what: format!("C_z is {}×{}, expected (≥1)×{n}", cz.nrows(), cz.ncols()),
        });
    }
    let nd = bd.ncols();
    let mut prob = Problem::new();
    let p = prob.symmetric("P", n);
    let g = prob.scalar("γ²");
    let pe = p.expr();
    let czz = Expr::constant(&(cz.transpose() * cz));
    let pbd = pe.rmul(bd).map_err(SynthError::lmi(STEP))?;
    let minus_g = g.expr().kron_left(&DMatrix::identity(nd, nd)).neg();
    prob.positive_definite("P ≻ 0", pe.clone(), BRL_MARGIN)
        .map_err(SynthError::lmi(STEP))?;
    for (i, ai) in a.iter().enumerate() {
        let top = pe
            .rmul(ai)
            .and_then(|x| x.he())
            .and_then(|x| x.add(&czz))
            .map_err(SynthError::lmi(STEP))?;
        let m = Expr::sym_block(&[vec![Some(&top)], vec![Some(&pbd.t()), Some(&minus_g)]])
            .map_err(SynthError::lmi(STEP))?;
        prob.negative_definite(
            &format!("bounded-real LMI (vertex {})", i + 1),
            m,
            BRL_MARGIN,
        )
        .map_err(SynthError::lmi(STEP))?;
    }
    prob.minimize(g.expr()).map_err(SynthError::lmi(STEP))?;
    // Tight tolerances so the solver's residual infeasibility (~tol) stays far below the
    // 1e-8 margin: then the f64 re-check certifies the strict inequality.
    prob.settings.tol_feas = 1e-10;
    prob.settings.tol_gap_abs = 1e-10;
    prob.settings.tol_gap_rel = 1e-10;
    let sol = prob.solve().map_err(SynthError::lmi(STEP))?;
    let lmi = LmiReport::from_solution(&sol);
    if !lmi.verified {
        return Ok(None);
    }
    Ok(Some(L2Gain {
        gamma: sol.scalar(&g).max(0.0).sqrt(),
        p: sol.value(&p),
        lmi,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decay_rate_of_a_single_diagonal_matrix_is_its_abscissa() {
        let a = DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, -3.0]);
        let d = decay_rate(&[a], 1e-4).unwrap().unwrap();
        assert!((d.alpha - 1.0).abs() < 2e-3, "{}", d.alpha);
    }

    #[test]
    fn unstable_vertex_is_not_quadratically_stable() {
        let a1 = DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, -1.0]);
        let a2 = DMatrix::from_row_slice(2, 2, &[0.2, 1.0, 0.0, -1.0]);
        let q = common_quadratic_stability(&[a1.clone(), a2.clone()]).unwrap();
        assert!(!q.stable && q.p.is_none());
        assert!(decay_rate(&[a1.clone(), a2], 1e-3).unwrap().is_none());
        assert!(common_quadratic_stability(&[a1]).unwrap().stable);
    }

    #[test]
    fn dimension_errors_name_the_vertex() {
        let err =
            check_vertices("x", &[DMatrix::identity(2, 2), DMatrix::identity(3, 3)]).unwrap_err();
        assert!(err.to_string().contains("A_2"), "{err}");
        let err = l2_gain(
            &[DMatrix::identity(2, 2) * -1.0],
            &DMatrix::zeros(3, 1),
            &DMatrix::identity(2, 2),
        )
        .unwrap_err();
        assert!(err.to_string().contains("B_d"), "{err}");
    }
}
