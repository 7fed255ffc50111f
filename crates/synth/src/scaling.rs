//! Conditioning of the dissipation LMIs (bounded-real lemma, METHOD.md §6 and §9) by an exact
//! congruence, so that the interior-point solver sees a problem of unit scale.
//!
//! For `ẋ = A_v x + B_v w`, `z = C_z x` and the vertex matrix
//! `M_v(P, γ²) = [[He(P A_v) + C_zᵀ C_z, P B_v], [*, −γ² I]]`, a change of state coordinates
//! `x = T x̃` and of input units `w = β w̃` gives, with `D = diag(T, β I)`,
//! `Dᵀ M_v(P, γ²) D = M̃_v(P̃, γ̃²)` for the system `(T⁻¹ A_v T, β T⁻¹ B_v, C_z T)` with
//! `P̃ = Tᵀ P T` and `γ̃ = β γ`. A congruence preserves (strict) definiteness, so the scaled
//! problem has exactly the feasible set and optimum of the original, mapped. Margins are carried
//! over exactly: `M ⪯ −ε I` is `M̃ ⪯ −ε DᵀD`, imposed as `M̃ + ε DᵀD ⪯ −ε σ_min(D)² I` (a
//! little stricter than the caller's margin, never looser); `P ⪰ ε I` likewise with `TᵀT`.
//!
//! `T` is chosen from the Lyapunov solution `X` of the mean vertex,
//! `Āᵀ X + X Ā + C_zᵀ C_z + δ I = 0` (the `γ → ∞` limit of the bounded-real certificate):
//! `T = X^{-1/2}` makes `P̃ ≈ I` there; `β` is set from the
//! reference gain `γ_ref` (a lower bound of γ, e.g. the largest vertex H∞ norm) so that
//! `γ̃ ≈ 1`. Every answer is mapped back and re-checked on the ORIGINAL matrices in f64 by the
//! caller.

use nalgebra::{DMatrix, SymmetricEigen};

/// Solves `Aᵀ X + X A + Q = 0` by its Kronecker form (small n; `None` when singular, i.e. A has
/// two eigenvalues summing to zero). The result is symmetrised.
pub fn lyapunov(a: &DMatrix<f64>, q: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let id = DMatrix::<f64>::identity(n, n);
    // vec(AᵀX) = (I ⊗ Aᵀ) vec X, vec(XA) = (Aᵀ ⊗ I) vec X (column-major vec).
    let op = id.kronecker(&a.transpose()) + a.transpose().kronecker(&id);
    let rhs = DMatrix::from_column_slice(n * n, 1, (-q).as_slice());
    let x = op.lu().solve(&rhs)?;
    let x = DMatrix::from_column_slice(n, n, x.as_slice());
    Some((&x + x.transpose()) * 0.5)
}

/// Largest state dimension for which [`Congruence::for_dissipation`] solves the Lyapunov
/// equation (by its n²×n² Kronecker form, O(n⁶)); above it the state is left unscaled (T = I)
/// and only the input is normalised.
pub const MAX_LYAPUNOV_STATES: usize = 30;

/// An exact congruence `D = diag(T, β I)` of the dissipation LMIs (module doc).
#[derive(Clone, Debug)]
pub struct Congruence {
    /// State transformation `x = T x̃`.
    pub t: DMatrix<f64>,
    /// `T⁻¹`.
    pub t_inv: DMatrix<f64>,
    /// Input scale `w = β w̃`.
    pub beta: f64,
}

impl Congruence {
    /// The identity (no scaling).
    pub fn identity(n: usize) -> Self {
        Self {
            t: DMatrix::identity(n, n),
            t_inv: DMatrix::identity(n, n),
            beta: 1.0,
        }
    }

    /// `T = X^{-1/2}` for the Lyapunov solution `X` of the mean
    /// vertex with weight `C_zᵀ C_z` plus a small multiple of I (so an unobservable mode does not
    /// make X singular); `β = 1/γ_ref`. Falls back to `T = I` when the mean vertex is not
    /// Hurwitz, X is not positive definite, or n > [`MAX_LYAPUNOV_STATES`] (the LMI is then
    /// solved unscaled in state).
    pub fn for_dissipation(a: &[DMatrix<f64>], czz: &DMatrix<f64>, gamma_ref: f64) -> Self {
        let n = czz.nrows();
        let beta = if gamma_ref.is_finite() && gamma_ref > 0.0 {
            1.0 / gamma_ref
        } else {
            1.0
        };
        let identity = Self {
            beta,
            ..Self::identity(n)
        };
        if n > MAX_LYAPUNOV_STATES || a.is_empty() {
            return identity;
        }
        let mean = a.iter().fold(DMatrix::zeros(n, n), |acc, ai| acc + ai) / a.len() as f64;
        let weight = czz.trace().max(f64::MIN_POSITIVE) / n as f64;
        let q = czz + DMatrix::identity(n, n) * (1e-6 * weight);
        let Some(x) = lyapunov(&mean, &q) else {
            return identity;
        };
        let eig = SymmetricEigen::new(x);
        let (lo, hi) = (eig.eigenvalues.min(), eig.eigenvalues.max());
        if !(lo > 0.0 && hi.is_finite()) {
            return identity;
        }
        // T = X^{-1/2} = V diag(1/√λ_i) Vᵀ, so that Tᵀ X T = I.
        let v = &eig.eigenvectors;
        let d = eig.eigenvalues.map(|l| 1.0 / l.sqrt());
        let d_inv = eig.eigenvalues.map(|l| l.sqrt());
        let t = v * DMatrix::from_diagonal(&d) * v.transpose();
        let t_inv = v * DMatrix::from_diagonal(&d_inv) * v.transpose();
        Self { t, t_inv, beta }
    }

    /// `DᵀD = diag(TᵀT, β² I_nb)`: `M ⪯ −ε I` on the original LMI is exactly
    /// `M̃ ⪯ −ε DᵀD` on the scaled one.
    pub fn lmi_weight(&self, nb: usize) -> DMatrix<f64> {
        let n = self.t.nrows();
        let mut w = DMatrix::zeros(n + nb, n + nb);
        w.view_mut((0, 0), (n, n))
            .copy_from(&(self.t.transpose() * &self.t));
        w.view_mut((n, n), (nb, nb))
            .copy_from(&(DMatrix::identity(nb, nb) * (self.beta * self.beta)));
        w
    }

    /// `TᵀT`: `P ⪰ ε I` is exactly `P̃ ⪰ ε TᵀT`.
    pub fn p_weight(&self) -> DMatrix<f64> {
        self.t.transpose() * &self.t
    }

    /// `σ_min(D)²`, the smallest eigenvalue of [`Self::lmi_weight`].
    pub fn sigma_min_d2(&self) -> f64 {
        self.sigma_min_t2().min(self.beta * self.beta)
    }

    /// `σ_min(T)²`, the smallest eigenvalue of [`Self::p_weight`].
    pub fn sigma_min_t2(&self) -> f64 {
        self.t.singular_values().min().powi(2)
    }

    /// Scaled state matrix `T⁻¹ A T`.
    pub fn a(&self, a: &DMatrix<f64>) -> DMatrix<f64> {
        &self.t_inv * a * &self.t
    }

    /// Scaled input matrix `β T⁻¹ B`.
    pub fn b(&self, b: &DMatrix<f64>) -> DMatrix<f64> {
        &self.t_inv * b * self.beta
    }

    /// Scaled weight `Tᵀ C_zᵀ C_z T`.
    pub fn czz(&self, czz: &DMatrix<f64>) -> DMatrix<f64> {
        self.t.transpose() * czz * &self.t
    }

    /// Original certificate `P = T⁻ᵀ P̃ T⁻¹` (symmetrised).
    pub fn p(&self, p_scaled: &DMatrix<f64>) -> DMatrix<f64> {
        let p = self.t_inv.transpose() * p_scaled * &self.t_inv;
        (&p + p.transpose()) * 0.5
    }

    /// Original `γ² = γ̃² / β²`.
    pub fn gamma2(&self, gamma2_scaled: f64) -> f64 {
        gamma2_scaled / (self.beta * self.beta)
    }
}

/// A solved dissipation problem, mapped back to original coordinates.
#[derive(Clone, Debug)]
pub struct Dissipation {
    /// The solver's answer for the SCALED problem (its checks are of the scaled LMIs).
    pub solution: lmi::Solution,
    /// `P` in original coordinates.
    pub p: DMatrix<f64>,
    /// `γ²` in original units.
    pub gamma2: f64,
    /// The congruence used.
    pub scaling: Congruence,
    /// Number of distinct vertex LMIs imposed (equal vertices are imposed once).
    pub distinct: usize,
}

/// Common-P dissipation LMIs `[[He(P A_v) + C_zᵀ C_z, P B_v], [*, −γ² I]] ⪯ −ε I` for every
/// vertex `(A_v, B_v)` (all `B_v` with the same columns), `P ⪰ ε I`, minimise γ² — the
/// bounded-real lemma of METHOD.md §6. Solved in the coordinates of
/// [`Congruence::for_dissipation`] (margins carried over exactly, see the module doc) through
/// `crate::solve_recentred`; `name(v)` names vertex v's constraint. The caller re-checks the
/// original matrices at the returned `(p, gamma2)`.
pub fn solve_dissipation(
    a: &[&DMatrix<f64>],
    b: &[&DMatrix<f64>],
    czz: &DMatrix<f64>,
    margin: f64,
    gamma_ref: f64,
    name: impl Fn(usize) -> String,
) -> Result<Dissipation, lmi::LmiError> {
    let owned: Vec<DMatrix<f64>> = a.iter().map(|m| (*m).clone()).collect();
    let sc = Congruence::for_dissipation(&owned, czz, gamma_ref);
    solve_dissipation_with(sc, a, b, czz, margin, name)
}

/// [`solve_dissipation`] with a given congruence.
pub fn solve_dissipation_with(
    sc: Congruence,
    a: &[&DMatrix<f64>],
    b: &[&DMatrix<f64>],
    czz: &DMatrix<f64>,
    margin: f64,
    name: impl Fn(usize) -> String,
) -> Result<Dissipation, lmi::LmiError> {
    solve_dissipation_at(sc, a, b, czz, margin, None, name)
}

/// [`solve_dissipation_with`], or with γ² FIXED at `fixed_gamma2` (original coordinates): a
/// feasibility problem, whose interior-point answer lies inside the feasible set rather than on
/// its boundary. Used when the minimal γ² is not attained (the optimum is approached only as P
/// grows without bound) and the minimiser's point fails the strict f64 re-check.
pub fn solve_dissipation_at(
    sc: Congruence,
    a: &[&DMatrix<f64>],
    b: &[&DMatrix<f64>],
    czz: &DMatrix<f64>,
    margin: f64,
    fixed_gamma2: Option<f64>,
    name: impl Fn(usize) -> String,
) -> Result<Dissipation, lmi::LmiError> {
    solve_dissipation_bounded(sc, a, b, czz, margin, fixed_gamma2, None, name)
}

/// [`solve_dissipation_at`] with, when `p_bound` is `Some(p̄)`, the scaled certificate bounded
/// above: `P̃ ⪯ p̄ I` (non-strict; `P̃ = I` is the `γ → ∞` certificate of the mean vertex in
/// these coordinates). Bounding P makes a minimal γ² that is approached only as P grows
/// without bound an attained optimum, `γ(p̄) ≥ inf γ`: a restriction of the feasible set, so
/// the answer stays a valid (never smaller) bound and the margins are unchanged.
#[allow(clippy::too_many_arguments)]
pub fn solve_dissipation_bounded(
    sc: Congruence,
    a: &[&DMatrix<f64>],
    b: &[&DMatrix<f64>],
    czz: &DMatrix<f64>,
    margin: f64,
    fixed_gamma2: Option<f64>,
    p_bound: Option<f64>,
    name: impl Fn(usize) -> String,
) -> Result<Dissipation, lmi::LmiError> {
    let posed = DissipationProblem::pose(&sc, a, b, czz, margin, fixed_gamma2, p_bound, name)?;
    let solution = crate::solve_recentred(&posed.prob)?;
    Ok(posed.answer(solution, sc))
}

/// The problem of [`solve_dissipation_bounded`] (γ² minimised, P̃ ⪯ p̄ I when `p_bound` is
/// `Some(p̄)`) in ONE solve, stopped at the duality gap `gap` (absolute and relative, on the
/// scaled γ̃² = (γ/γ_ref)²) instead of driven to 10⁻¹⁰ as `crate::solve_recentred` does: the
/// interior-point iterate there is still near the central path, its cone slacks of the order of
/// the gap rather than zero, and γ̃² at most `gap` above the dual bound of the same problem (to
/// the dual residual). At the degenerate optimum of most certificates the iterate driven to
/// 10⁻¹⁰ sits on the boundary and fails the strict re-check, which the back-off of
/// `lmi::Problem::solve_backed_off` repairs by re-solving the level set `c ≤ c*(1 + δ)`,
/// δ ≥ 10⁻³, from scratch; stopping early costs no second solve and leaves γ² closer to the
/// optimum. The iterate is feasible only to the solver's tolerance (the `lmi::Settings` default,
/// 10⁻⁹), so it is usually, not always, strictly feasible: the caller keeps it only if it ends
/// `Solved` and passes its own strict f64 re-check. Margins as in [`solve_dissipation_bounded`].
#[allow(clippy::too_many_arguments)]
pub fn solve_dissipation_to_gap(
    sc: Congruence,
    a: &[&DMatrix<f64>],
    b: &[&DMatrix<f64>],
    czz: &DMatrix<f64>,
    margin: f64,
    p_bound: Option<f64>,
    gap: f64,
    name: impl Fn(usize) -> String,
) -> Result<Dissipation, lmi::LmiError> {
    let mut posed = DissipationProblem::pose(&sc, a, b, czz, margin, None, p_bound, name)?;
    posed.prob.settings.tol_gap_abs = gap;
    posed.prob.settings.tol_gap_rel = gap;
    let solution = posed.prob.solve()?;
    Ok(posed.answer(solution, sc))
}

/// The dissipation problem of [`solve_dissipation_bounded`], posed and not yet solved.
struct DissipationProblem {
    prob: lmi::Problem,
    p: lmi::Var,
    g: lmi::Var,
    distinct: usize,
}

impl DissipationProblem {
    #[allow(clippy::too_many_arguments)]
    fn pose(
        sc: &Congruence,
        a: &[&DMatrix<f64>],
        b: &[&DMatrix<f64>],
        czz: &DMatrix<f64>,
        margin: f64,
        fixed_gamma2: Option<f64>,
        p_bound: Option<f64>,
        name: impl Fn(usize) -> String,
    ) -> Result<Self, lmi::LmiError> {
        use lmi::{Expr, Problem};
        let n = czz.nrows();
        let nb = b.first().map_or(0, |b| b.ncols());
        let mut prob = Problem::new();
        let p = prob.symmetric("P̃", n);
        let g = prob.scalar("γ̃²");
        let pe = p.expr();
        let czz_s = Expr::constant(&sc.czz(czz));
        let minus_g = g.expr().kron_left(&DMatrix::identity(nb, nb)).neg();
        // P ⪰ ε I  ⇔  P̃ ⪰ ε TᵀT, imposed a little stricter: P̃ − ε TᵀT ⪰ ε σ_min(T)² I.
        let p_floor = Expr::constant(&(sc.p_weight() * margin));
        prob.positive_definite("P ≻ 0", pe.sub(&p_floor)?, margin * sc.sigma_min_t2())?;
        if let Some(bound) = p_bound {
            let cap = Expr::constant(&(DMatrix::identity(n, n) * bound));
            prob.negative_semidefinite("P̃ ⪯ p̄ I", pe.sub(&cap)?)?;
        }
        // M ⪯ −ε I  ⇔  M̃ ⪯ −ε DᵀD, imposed as M̃ + ε DᵀD ⪯ −ε σ_min(D)² I.
        let m_floor = Expr::constant(&(sc.lmi_weight(nb) * margin));
        let mut distinct = 0;
        for (v, (av, bv)) in a.iter().zip(b).enumerate() {
            // A vertex equal to an earlier one to rounding (e.g. gains K_k equal but for the last
            // bits) is the same LMI: imposing it twice adds nothing but makes the dual degenerate
            // (its multiplier can be split arbitrarily), which stalls the interior-point method.
            // Soundness does not rest on this: the caller re-checks EVERY vertex in f64.
            if (0..v).any(|w| same_to_rounding(a[w], av) && same_to_rounding(b[w], bv)) {
                continue;
            }
            distinct += 1;
            let top = pe.rmul(&sc.a(av))?.he()?.add(&czz_s)?;
            let pb = pe.rmul(&sc.b(bv))?;
            let m = Expr::sym_block(&[vec![Some(&top)], vec![Some(&pb.t()), Some(&minus_g)]])?
                .add(&m_floor)?;
            prob.negative_definite(&name(v), m, margin * sc.sigma_min_d2())?;
        }
        match fixed_gamma2 {
            None => prob.minimize(g.expr())?,
            Some(g2) => {
                // γ̃² = β² γ² (see `Congruence::gamma2`)
                let scaled = g2 * sc.beta * sc.beta;
                prob.equal("γ² fixed", &g.expr(), &Expr::scalar(scaled))?;
                prob.minimize(Expr::scalar(0.0))?;
            }
        }
        Ok(Self {
            prob,
            p,
            g,
            distinct,
        })
    }

    /// The solved problem mapped back to original coordinates.
    fn answer(&self, solution: lmi::Solution, sc: Congruence) -> Dissipation {
        let p = sc.p(&solution.value(&self.p));
        let gamma2 = sc.gamma2(solution.scalar(&self.g));
        Dissipation {
            solution,
            p,
            gamma2,
            scaling: sc,
            distinct: self.distinct,
        }
    }
}

/// Equal to rounding: `max |x − y| ≤ 1e-12 · max(1, max |x|)`.
fn same_to_rounding(x: &DMatrix<f64>, y: &DMatrix<f64>) -> bool {
    x.shape() == y.shape() && (x - y).amax() <= DUPLICATE_TOL * x.amax().max(1.0)
}

/// Relative tolerance under which two vertex matrices count as the same LMI.
pub const DUPLICATE_TOL: f64 = 1e-12;

/// Largest eigenvalue of the ORIGINAL vertex matrix
/// `[[He(P A) + C_zᵀ C_z, P B], [*, −γ² I]]`, built in plain f64.
pub fn dissipation_vertex_max_eig(
    p: &DMatrix<f64>,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    czz: &DMatrix<f64>,
    gamma2: f64,
) -> f64 {
    let na = a.nrows();
    let nb = b.ncols();
    let mut m = DMatrix::zeros(na + nb, na + nb);
    let pa = p * a;
    m.view_mut((0, 0), (na, na))
        .copy_from(&(&pa + pa.transpose() + czz));
    let pb = p * b;
    m.view_mut((0, na), (na, nb)).copy_from(&pb);
    m.view_mut((na, 0), (nb, na)).copy_from(&pb.transpose());
    m.view_mut((na, na), (nb, nb))
        .copy_from(&(DMatrix::identity(nb, nb) * -gamma2));
    SymmetricEigen::new(m).eigenvalues.max()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lyapunov_solves_a_diagonal_case_analytically() {
        // A = diag(−1, −4), Q = I: X = diag(1/2, 1/8).
        let a = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![-1.0, -4.0]));
        let x = lyapunov(&a, &DMatrix::identity(2, 2)).unwrap();
        assert!((x[(0, 0)] - 0.5).abs() < 1e-14 && (x[(1, 1)] - 0.125).abs() < 1e-14);
        assert!(x[(0, 1)].abs() < 1e-14);
    }

    #[test]
    fn congruence_maps_the_vertex_matrix_exactly() {
        // Dᵀ M(P, γ²) D = M̃(P̃, γ̃²): the largest eigenvalues differ, but the inertia does not,
        // and the back-mapped P reproduces P̃.
        let a = DMatrix::from_row_slice(2, 2, &[-0.01, 3.0, -3.0, -0.01]);
        let czz = DMatrix::identity(2, 2);
        let c = Congruence::for_dissipation(std::slice::from_ref(&a), &czz, 50.0);
        let pt = DMatrix::from_row_slice(2, 2, &[2.0, 0.3, 0.3, 1.0]);
        let p = c.p(&pt);
        let back = c.t.transpose() * &p * &c.t;
        assert!((back - &pt).amax() < 1e-9 * pt.amax());
        assert!((c.gamma2(4.0) - 4.0 * 2500.0).abs() < 1e-9);
        let w = c.lmi_weight(1);
        assert!((w[(2, 2)] - 1.0 / 2500.0).abs() < 1e-15);
    }
}
