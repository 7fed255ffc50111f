//! Fitting generalised-bell memberships with proportional linear consequents to sampled curves
//! (the paper's "Levenberg–Marquardt plus least squares", METHOD.md §7):
//!
//! `F_k(x) ≈ Σ_i μ_i(x) θ_{k,i} x`, `μ_i = Δ_i / Σ Δ`, `Δ_i = gbell(a_i, b_i, c_i)`,
//!
//! for several curves k that share the memberships. The membership parameters are found by
//! Levenberg–Marquardt (the `levenberg-marquardt` crate) on the *projected* residual: inside every
//! residual evaluation the consequents θ are the linear least-squares solution for the current
//! memberships (separable least squares / variable projection). The Jacobian of the projected
//! residual is taken by central differences: it is cheap here (3r parameters) and avoids the
//! error-prone derivative of a pseudo-inverse.
//!
//! The problem is multi-modal: [`fit_gbell`] runs a deterministic list of starts, keeps the best
//! and reports every start.

use crate::membership::Membership;
use crate::TsError;
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Owned};
use serde::{Deserialize, Serialize};

/// One sampled curve to fit.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Curve {
    /// Name used in reports (e.g. "front").
    pub name: String,
    /// Samples `F(x_j)`.
    pub values: Vec<f64>,
    /// Residuals of this curve are divided by `scale` (e.g. its peak force), so curves of
    /// different size weigh alike.
    pub scale: f64,
}

/// Samples `x_j` and the curves that share the memberships.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CurveSet {
    /// Premise samples.
    pub x: Vec<f64>,
    /// Curves sampled at `x`.
    pub curves: Vec<Curve>,
}

/// Generalised-bell parameters of one rule.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bell {
    /// Half-width a (the grade is 1/2 at c ± a).
    pub a: f64,
    /// Slope exponent b.
    pub b: f64,
    /// Centre c.
    pub c: f64,
}

impl Bell {
    /// As a [`Membership`].
    pub fn membership(&self) -> Membership {
        Membership::GeneralizedBell {
            a: self.a,
            b: self.b,
            c: self.c,
        }
    }
}

/// Bounds that keep LM away from degenerate bells (a → 0 or b → 0 make Δ a step or a constant)
/// and from centres far outside the data. Each parameter is mapped smoothly into its interval
/// (`lo + (hi − lo)·σ(p)`), so LM works on an unconstrained, differentiable problem.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct FitGuards {
    /// Range of |a|.
    pub a: (f64, f64),
    /// Range of |b|.
    pub b: (f64, f64),
    /// Range of c.
    pub c: (f64, f64),
}

impl FitGuards {
    /// Bounds relative to the premise range `[x_min, x_max]` of the data:
    /// a ∈ [0.01 L, 4 L], b ∈ [0.2, 10], c ∈ [x_min − L, x_max + L] with L = x_max − x_min.
    pub fn for_range(x_min: f64, x_max: f64) -> Self {
        let l = (x_max - x_min).abs().max(f64::MIN_POSITIVE);
        Self {
            a: (0.01 * l, 4.0 * l),
            b: (0.2, 10.0),
            c: (x_min - l, x_max + l),
        }
    }
}

fn squash(p: f64, (lo, hi): (f64, f64)) -> f64 {
    lo + (hi - lo) / (1.0 + (-p).exp())
}

fn unsquash(v: f64, (lo, hi): (f64, f64)) -> f64 {
    let t = ((v - lo) / (hi - lo)).clamp(1e-6, 1.0 - 1e-6);
    (t / (1.0 - t)).ln()
}

/// The outcome of one start.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StartResult {
    /// Starting bells.
    pub start: Vec<Bell>,
    /// Bells at termination.
    pub bells: Vec<Bell>,
    /// `½ Σ residual²` at termination (residuals scaled per curve).
    pub cost: f64,
    /// Residual evaluations used by LM.
    pub evaluations: usize,
    /// LM's termination reason.
    pub termination: String,
}

/// The best fit over all starts.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FitResult {
    /// Fitted bells, one per rule.
    pub bells: Vec<Bell>,
    /// `consequents[k][i]`: θ of curve k in rule i.
    pub consequents: Vec<Vec<f64>>,
    /// RMS error of each curve (units of the curve).
    pub rms_error: Vec<f64>,
    /// Max |error| of each curve.
    pub max_error: Vec<f64>,
    /// Index of the best start.
    pub best_start: usize,
    /// Every start's result.
    pub starts: Vec<StartResult>,
}

fn check_data(data: &CurveSet) -> Result<(), TsError> {
    let n = data.x.len();
    if n < 3 {
        return Err(TsError::Fit(format!("need at least 3 samples, got {n}")));
    }
    if data.curves.is_empty() {
        return Err(TsError::Fit("no curves".into()));
    }
    if data.x.iter().any(|v| !v.is_finite()) {
        return Err(TsError::Fit("non-finite premise sample".into()));
    }
    for c in &data.curves {
        if c.values.len() != n {
            return Err(TsError::Fit(format!(
                "curve '{}' has {} samples, x has {n}",
                c.name,
                c.values.len()
            )));
        }
        if c.values.iter().any(|v| !v.is_finite()) || !(c.scale.is_finite() && c.scale > 0.0) {
            return Err(TsError::Fit(format!(
                "curve '{}': non-finite sample or non-positive scale",
                c.name
            )));
        }
    }
    Ok(())
}

/// Normalised weights `μ_i(x_j)` (N × r). `None` if some sample has no firing rule.
fn weights(bells: &[Bell], x: &[f64]) -> Option<DMatrix<f64>> {
    let r = bells.len();
    let mut w = DMatrix::zeros(x.len(), r);
    for (j, &xj) in x.iter().enumerate() {
        let mut total = 0.0;
        for (i, b) in bells.iter().enumerate() {
            let g = b.membership().grade(xj);
            w[(j, i)] = g;
            total += g;
        }
        if !(total > 0.0 && total.is_finite()) {
            return None;
        }
        for i in 0..r {
            w[(j, i)] /= total;
        }
    }
    Some(w)
}

/// Least-squares consequents for fixed memberships: for each curve, `θ = argmin ‖Φ θ − F‖`
/// with `Φ_{j,i} = μ_i(x_j) x_j`. Also returns the scaled residual vector (all curves stacked).
pub fn consequents_for(bells: &[Bell], data: &CurveSet) -> Option<(Vec<Vec<f64>>, DVector<f64>)> {
    let w = weights(bells, &data.x)?;
    let (n, r) = w.shape();
    let phi = DMatrix::from_fn(n, r, |j, i| w[(j, i)] * data.x[j]);
    // Normal equations on the small r × r Gram matrix, solved by SVD (robust when the two
    // columns are nearly collinear); far cheaper than an SVD of the tall Φ in every LM step.
    let gram = phi.tr_mul(&phi);
    let gram_svd = gram.svd(true, true);
    let mut thetas = Vec::with_capacity(data.curves.len());
    let mut residual = DVector::zeros(n * data.curves.len());
    for (k, curve) in data.curves.iter().enumerate() {
        let f = DVector::from_column_slice(&curve.values);
        let theta = gram_svd.solve(&phi.tr_mul(&f), 1e-14).ok()?;
        let e = &phi * &theta - &f;
        for j in 0..n {
            residual[k * n + j] = e[j] / curve.scale;
        }
        thetas.push(theta.iter().copied().collect());
    }
    Some((thetas, residual))
}

/// LM parameters: per rule the unconstrained pre-images of `[c, a, b]` (see [`FitGuards`]).
struct Projected<'a> {
    data: &'a CurveSet,
    guards: FitGuards,
    p: DVector<f64>,
}

impl Projected<'_> {
    fn bells_of(&self, p: &DVector<f64>) -> Vec<Bell> {
        (0..p.len() / 3)
            .map(|i| Bell {
                c: squash(p[3 * i], self.guards.c),
                a: squash(p[3 * i + 1], self.guards.a),
                b: squash(p[3 * i + 2], self.guards.b),
            })
            .collect()
    }

    fn residual_at(&self, p: &DVector<f64>) -> Option<DVector<f64>> {
        consequents_for(&self.bells_of(p), self.data).map(|(_, r)| r)
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Projected<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, p: &DVector<f64>) {
        self.p.copy_from(p);
    }

    fn params(&self) -> DVector<f64> {
        self.p.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        self.residual_at(&self.p)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let m = self.data.x.len() * self.data.curves.len();
        let mut jac = DMatrix::zeros(m, self.p.len());
        for k in 0..self.p.len() {
            let h = 1e-6 * self.p[k].abs().max(1.0);
            let (mut up, mut down) = (self.p.clone(), self.p.clone());
            up[k] += h;
            down[k] -= h;
            let d = (self.residual_at(&up)? - self.residual_at(&down)?) / (2.0 * h);
            jac.set_column(k, &d);
        }
        Some(jac)
    }
}

/// Fits bells + proportional consequents from every start in `starts` and keeps the best
/// (lowest cost); `guards = None` takes [`FitGuards::for_range`] of the data. Rules are then
/// ordered by decreasing consequent of the first curve (rule 1 = the stiffer rule).
pub fn fit_gbell(
    data: &CurveSet,
    starts: &[Vec<Bell>],
    guards: Option<FitGuards>,
) -> Result<FitResult, TsError> {
    check_data(data)?;
    let (lo, hi) = data
        .x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    let guards = guards.unwrap_or_else(|| FitGuards::for_range(lo, hi));
    let r = starts.first().map_or(0, Vec::len);
    if r == 0 || starts.iter().any(|s| s.len() != r) {
        return Err(TsError::Fit(
            "every start needs the same, non-zero number of rules".into(),
        ));
    }
    let mut results = Vec::with_capacity(starts.len());
    for start in starts {
        for b in start {
            b.membership().validate("fit start")?;
        }
        let p0 = DVector::from_iterator(
            3 * r,
            start.iter().flat_map(|b| {
                [
                    unsquash(b.c, guards.c),
                    unsquash(b.a.abs(), guards.a),
                    unsquash(b.b.abs(), guards.b),
                ]
            }),
        );
        let problem = Projected {
            data,
            guards,
            p: p0,
        };
        let (solved, report) = LevenbergMarquardt::new()
            .with_patience(60)
            .minimize(problem);
        let bells = solved.bells_of(&solved.p);
        let cost = solved
            .residual_at(&solved.p)
            .map_or(f64::INFINITY, |r| 0.5 * r.norm_squared());
        results.push(StartResult {
            start: start.clone(),
            bells,
            cost,
            evaluations: report.number_of_evaluations,
            termination: format!("{:?}", report.termination),
        });
    }
    let best_start = results
        .iter()
        .enumerate()
        .filter(|(_, s)| s.cost.is_finite())
        .min_by(|a, b| a.1.cost.total_cmp(&b.1.cost))
        .map(|(i, _)| i)
        .ok_or_else(|| TsError::Fit("no start produced a finite fit".into()))?;
    let mut bells = results[best_start].bells.clone();
    let (mut consequents, _) = consequents_for(&bells, data)
        .ok_or_else(|| TsError::Fit("best fit lost its rule weights".into()))?;
    let mut order: Vec<usize> = (0..r).collect();
    order.sort_by(|&i, &j| consequents[0][j].total_cmp(&consequents[0][i]));
    bells = order.iter().map(|&i| bells[i]).collect();
    for c in &mut consequents {
        *c = order.iter().map(|&i| c[i]).collect();
    }
    let (rms_error, max_error) = curve_errors(&bells, &consequents, data);
    Ok(FitResult {
        bells,
        consequents,
        rms_error,
        max_error,
        best_start,
        starts: results,
    })
}

/// RMS and max |error| per curve of a given T–S approximation (units of the curves).
pub fn curve_errors(
    bells: &[Bell],
    consequents: &[Vec<f64>],
    data: &CurveSet,
) -> (Vec<f64>, Vec<f64>) {
    let Some(w) = weights(bells, &data.x) else {
        let inf = vec![f64::INFINITY; data.curves.len()];
        return (inf.clone(), inf);
    };
    let n = data.x.len();
    let mut rms = Vec::new();
    let mut max = Vec::new();
    for (k, curve) in data.curves.iter().enumerate() {
        let (mut ss, mut mx) = (0.0, 0.0f64);
        for j in 0..n {
            let model: f64 = (0..bells.len())
                .map(|i| w[(j, i)] * consequents[k][i] * data.x[j])
                .sum();
            let e = model - curve.values[j];
            ss += e * e;
            mx = mx.max(e.abs());
        }
        rms.push((ss / n as f64).sqrt());
        max.push(mx);
    }
    (rms, max)
}

/// The approximation `Σ_i μ_i(x) θ_i x` of one curve at `x`.
pub fn evaluate(bells: &[Bell], consequents: &[f64], x: f64) -> Option<f64> {
    let w = weights(bells, &[x])?;
    Some(
        (0..bells.len())
            .map(|i| w[(0, i)] * consequents[i] * x)
            .sum(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    fn truth() -> (Vec<Bell>, Vec<Vec<f64>>) {
        (
            vec![
                Bell {
                    a: 0.04,
                    b: 1.2,
                    c: 0.0,
                },
                Bell {
                    a: 0.12,
                    b: 1.6,
                    c: 0.25,
                },
            ],
            vec![vec![60000.0, 5000.0], vec![58000.0, 3500.0]],
        )
    }

    fn sample(noise: f64, seed: u64) -> CurveSet {
        let (bells, theta) = truth();
        let x: Vec<f64> = (0..=250).map(|j| 0.25 * j as f64 / 250.0).collect();
        let mut rng = StdRng::seed_from_u64(seed);
        let curves = ["front", "rear"]
            .iter()
            .enumerate()
            .map(|(k, name)| Curve {
                name: name.to_string(),
                values: x
                    .iter()
                    .map(|&xi| {
                        evaluate(&bells, &theta[k], xi).unwrap()
                            + noise * rng.random_range(-1.0..1.0)
                    })
                    .collect(),
                scale: 4000.0,
            })
            .collect();
        CurveSet { x, curves }
    }

    fn starts() -> Vec<Vec<Bell>> {
        let mut s = Vec::new();
        for &a in &[0.03, 0.08] {
            for &c2 in &[0.15, 0.3] {
                s.push(vec![
                    Bell { a, b: 1.0, c: 0.02 },
                    Bell {
                        a: 2.0 * a,
                        b: 1.0,
                        c: c2,
                    },
                ]);
            }
        }
        s
    }

    #[test]
    fn noise_free_fit_recovers_the_generating_model() {
        let data = sample(0.0, 1);
        let fit = fit_gbell(&data, &starts(), None).unwrap();
        let (bells, theta) = truth();
        assert!(
            fit.rms_error.iter().all(|&e| e < 1e-3),
            "rms {:?}",
            fit.rms_error
        );
        for k in 0..2 {
            for i in 0..2 {
                assert!(
                    (fit.consequents[k][i] - theta[k][i]).abs() / theta[k][i] < 1e-4,
                    "θ[{k}][{i}] = {}",
                    fit.consequents[k][i]
                );
            }
        }
        for i in 0..2 {
            let (got, want) = (fit.bells[i], bells[i]);
            assert!(
                (got.a.abs() - want.a).abs() < 1e-4
                    && (got.b.abs() - want.b).abs() < 1e-3
                    && (got.c - want.c).abs() < 1e-4,
                "rule {i}: {got:?} vs {want:?}"
            );
        }
        assert_eq!(fit.starts.len(), 4);
    }

    #[test]
    fn noisy_fit_is_close_and_its_error_is_at_the_noise_level() {
        let noise = 20.0;
        let data = sample(noise, 2);
        let fit = fit_gbell(&data, &starts(), None).unwrap();
        let (_, theta) = truth();
        // uniform noise on [−20, 20] has RMS 20/√3 ≈ 11.5 N
        assert!(
            fit.rms_error.iter().all(|&e| e < 13.0),
            "rms {:?}",
            fit.rms_error
        );
        // The fitted curve is far closer to the truth than the noise (LS averages 502 samples).
        let (bells, _) = truth();
        for k in 0..2 {
            let err: f64 = data
                .x
                .iter()
                .map(|&x| {
                    let e = evaluate(&fit.bells, &fit.consequents[k], x).unwrap()
                        - evaluate(&bells, &theta[k], x).unwrap();
                    e * e
                })
                .sum::<f64>()
                / data.x.len() as f64;
            assert!(
                err.sqrt() < 4.0,
                "curve {k}: fitted vs true RMS {}",
                err.sqrt()
            );
        }
    }

    #[test]
    fn malformed_data_is_rejected() {
        let mut data = sample(0.0, 1);
        data.curves[1].values.pop();
        assert!(matches!(
            fit_gbell(&data, &starts(), None),
            Err(TsError::Fit(_))
        ));
        let data = sample(0.0, 1);
        assert!(fit_gbell(&data, &[], None).is_err());
    }
}
