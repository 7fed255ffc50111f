//! Solving a compiled problem and checking every constraint again in f64.

use crate::compile::CompiledProblem;
use crate::problem::{ConstraintKind, Objective, Problem, Var};
use crate::LmiError;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus};
use nalgebra::{DMatrix, SymmetricEigen};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Solver outcome, mapped from Clarabel's status.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Status {
    /// Solved to the requested accuracy.
    Solved,
    /// Solved to reduced accuracy (still subject to our own re-check).
    AlmostSolved,
    /// The constraints admit no point (certificate of primal infeasibility).
    Infeasible,
    /// Infeasible to reduced accuracy.
    AlmostInfeasible,
    /// The objective is unbounded (dual infeasible).
    DualInfeasible,
    /// Dual infeasible to reduced accuracy.
    AlmostDualInfeasible,
    /// Iteration limit reached.
    MaxIterations,
    /// Time limit reached.
    MaxTime,
    /// Numerical failure inside the solver.
    NumericalError,
    /// The solver stopped making progress.
    InsufficientProgress,
    /// The solver did not run.
    Unsolved,
}

impl Status {
    fn from_clarabel(s: SolverStatus) -> Self {
        match s {
            SolverStatus::Solved => Status::Solved,
            SolverStatus::AlmostSolved => Status::AlmostSolved,
            SolverStatus::PrimalInfeasible => Status::Infeasible,
            SolverStatus::AlmostPrimalInfeasible => Status::AlmostInfeasible,
            SolverStatus::DualInfeasible => Status::DualInfeasible,
            SolverStatus::AlmostDualInfeasible => Status::AlmostDualInfeasible,
            SolverStatus::MaxIterations => Status::MaxIterations,
            SolverStatus::MaxTime => Status::MaxTime,
            SolverStatus::NumericalError => Status::NumericalError,
            SolverStatus::InsufficientProgress => Status::InsufficientProgress,
            SolverStatus::Unsolved | SolverStatus::CallbackTerminated => Status::Unsolved,
        }
    }

    /// The solver returned a point worth checking (solved, or almost).
    pub fn has_point(self) -> bool {
        matches!(self, Status::Solved | Status::AlmostSolved)
    }

    /// The solver produced a certificate (possibly approximate) that no point exists.
    pub fn is_infeasible(self) -> bool {
        matches!(self, Status::Infeasible | Status::AlmostInfeasible)
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = match self {
            Status::Solved => "solved",
            Status::AlmostSolved => "almost solved",
            Status::Infeasible => "infeasible",
            Status::AlmostInfeasible => "almost infeasible",
            Status::DualInfeasible => "dual infeasible (unbounded)",
            Status::AlmostDualInfeasible => "almost dual infeasible",
            Status::MaxIterations => "iteration limit",
            Status::MaxTime => "time limit",
            Status::NumericalError => "numerical error",
            Status::InsufficientProgress => "insufficient progress",
            Status::Unsolved => "unsolved",
        };
        f.write_str(s)
    }
}

/// Our own f64 re-evaluation of one constraint at the returned point.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ConstraintCheck {
    /// The constraint's name.
    pub name: String,
    /// What it asks.
    pub kind: ConstraintKind,
    /// Rows of its expression.
    pub size: usize,
    /// `λ_max(F)` for `≺`/`⪯` constraints, `λ_min(F)` for `≻`, the largest |entry| for
    /// equalities, the value of `F` for scalar constraints.
    pub worst: f64,
    /// The constraint holds in f64 (strict inequalities strictly; others within
    /// `check_tolerance` relative to the expression's size).
    pub holds: bool,
    /// The requested margin holds too (to 1e-6 relative): the solver met its own target.
    pub margin_met: bool,
}

/// The result of [`Problem::solve`].
#[derive(Clone, Debug)]
pub struct Solution {
    /// Mapped solver status.
    pub status: Status,
    /// User's objective at the returned point (`None` for feasibility problems).
    pub objective: Option<f64>,
    /// The decision vector.
    pub x: Vec<f64>,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Seconds spent compiling the problem to Clarabel form.
    pub build_seconds: f64,
    /// Seconds spent in Clarabel (set-up and solve).
    pub solve_seconds: f64,
    /// Clarabel's primal residual.
    pub primal_residual: f64,
    /// Clarabel's dual residual.
    pub dual_residual: f64,
    /// One re-check per constraint, in the order they were added.
    pub checks: Vec<ConstraintCheck>,
    /// The other solves of the same call whose points were not kept, in the order they ran: the
    /// optimum search of [`crate::Problem::solve_backed_off`], failed back-offs (also when none
    /// succeeds and the first point or a re-centring is returned), the first solve of a
    /// re-centring. `iterations` counts this solve only; [`Solution::total_iterations`] counts
    /// all.
    pub prior: Vec<PriorSolve>,
    /// The relative back-off of the objective this point was solved at, if any
    /// ([`crate::Problem::solve_backed_off`]).
    pub back_off: Option<f64>,
    /// Solves run ahead on a second thread whose turn never came
    /// ([`crate::Problem::set_concurrent_back_offs`]: the second back-off, when the first was
    /// kept). Not part of the answer's history ([`Solution::prior`] is the same as without
    /// them) and not in [`Solution::total_iterations`]; their time was spent beside it.
    pub unused: Vec<PriorSolve>,
    problem_id_vars: Vec<Var>,
}

/// Statistics of a solve whose point was not kept (see [`Solution::prior`]).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PriorSolve {
    /// Its status.
    pub status: Status,
    /// Its interior-point iterations.
    pub iterations: u32,
    /// Seconds in Clarabel.
    pub solve_seconds: f64,
    /// The user's objective at its point.
    pub objective: Option<f64>,
    /// The relative back-off it tried, when it was a back-off of
    /// [`crate::Problem::solve_backed_off`] (`None` for a first solve or a re-centring).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub back_off: Option<f64>,
}

impl PriorSolve {
    /// The statistics of `sol` (its own, not its priors').
    pub fn of(sol: &Solution) -> Self {
        Self {
            status: sol.status,
            iterations: sol.iterations,
            solve_seconds: sol.solve_seconds,
            objective: sol.objective,
            back_off: sol.back_off,
        }
    }
}

impl Solution {
    /// The value of a variable.
    ///
    /// # Panics
    /// If `v` is not a variable of the solved problem (a programming error, not a data error).
    pub fn value(&self, v: &Var) -> DMatrix<f64> {
        assert!(
            self.problem_id_vars.iter().any(|w| w == v),
            "variable '{}' is not from this problem",
            v.name
        );
        v.value_in(&self.x)
    }

    /// The scalar value of a 1×1 variable.
    pub fn scalar(&self, v: &Var) -> f64 {
        self.value(v)[(0, 0)]
    }

    /// Iterations of this solve and of every [`Solution::prior`] one.
    pub fn total_iterations(&self) -> u32 {
        self.iterations + self.prior.iter().map(|p| p.iterations).sum::<u32>()
    }

    /// Seconds in Clarabel for this solve and every [`Solution::prior`] one.
    pub fn total_solve_seconds(&self) -> f64 {
        self.solve_seconds + self.prior.iter().map(|p| p.solve_seconds).sum::<f64>()
    }

    /// Every constraint holds in our own f64 re-check and the solver returned a point.
    pub fn verified(&self) -> bool {
        self.status.has_point() && self.checks.iter().all(|c| c.holds)
    }

    /// The most violated strict or semidefinite LMI (largest `λ_max` for `≺`, smallest
    /// `λ_min` for `≻`, as a "negative is good" number), for reports.
    pub fn worst_lmi_eigenvalue(&self) -> Option<f64> {
        self.checks
            .iter()
            .filter_map(|c| match c.kind {
                ConstraintKind::NegativeDefinite { .. } | ConstraintKind::NegativeSemidefinite => {
                    Some(c.worst)
                }
                ConstraintKind::PositiveDefinite { .. } => Some(-c.worst),
                _ => None,
            })
            .reduce(f64::max)
    }

    /// The first failing check, if any.
    pub fn first_failure(&self) -> Option<&ConstraintCheck> {
        self.checks.iter().find(|c| !c.holds)
    }
}

/// Extreme eigenvalues of the symmetric part of `m`.
pub(crate) fn eig_range(m: &DMatrix<f64>) -> (f64, f64) {
    let sym = (m + m.transpose()) * 0.5;
    let e = SymmetricEigen::new(sym).eigenvalues;
    (e.min(), e.max())
}

fn check_constraint(problem: &Problem, idx: usize, x: &[f64]) -> ConstraintCheck {
    let c = &problem.constraints()[idx];
    let v = c.expr.eval(x);
    let tol = problem.settings.check_tolerance;
    let scale = v.amax().max(1.0);
    let (worst, holds, margin_met) = match c.kind {
        ConstraintKind::NegativeDefinite { margin } => {
            let (_, max) = eig_range(&v);
            (max, max < 0.0, max <= -margin * (1.0 - 1e-6))
        }
        ConstraintKind::PositiveDefinite { margin } => {
            let (min, _) = eig_range(&v);
            (min, min > 0.0, min >= margin * (1.0 - 1e-6))
        }
        ConstraintKind::NegativeSemidefinite => {
            let (_, max) = eig_range(&v);
            let ok = max <= tol * scale;
            (max, ok, ok)
        }
        ConstraintKind::Equal => {
            let r = v.amax();
            let ok = r
                <= tol
                    * c.expr
                        .entries()
                        .iter()
                        .map(|e| e.scale())
                        .fold(1.0, f64::max);
            (r, ok, ok)
        }
        ConstraintKind::ScalarAtMost { bound } => {
            let ok = v[(0, 0)] <= bound + tol * bound.abs().max(1.0);
            (v[(0, 0)], ok, ok)
        }
        ConstraintKind::ScalarAtLeast { bound } => {
            let ok = v[(0, 0)] >= bound - tol * bound.abs().max(1.0);
            (v[(0, 0)], ok, ok)
        }
    };
    ConstraintCheck {
        name: c.name.clone(),
        kind: c.kind,
        size: c.expr.rows(),
        worst,
        holds,
        margin_met,
    }
}

/// Re-checks every constraint of `problem` at `x`.
pub(crate) fn recheck(problem: &Problem, x: &[f64]) -> Vec<ConstraintCheck> {
    (0..problem.constraints().len())
        .map(|i| check_constraint(problem, i, x))
        .collect()
}

pub(crate) fn solve_compiled(
    problem: &Problem,
    compiled: &CompiledProblem,
    build_seconds: f64,
) -> Result<Solution, LmiError> {
    let started = Instant::now();
    let n = problem.n_scalars();
    let s = &problem.settings;
    let mut builder = DefaultSettingsBuilder::default();
    builder
        .verbose(s.verbose)
        .max_iter(s.max_iter)
        .tol_gap_abs(s.tol_gap_abs)
        .tol_gap_rel(s.tol_gap_rel)
        .tol_feas(s.tol_feas);
    if let Some(t) = s.time_limit {
        builder.time_limit(t);
    }
    let settings = builder
        .build()
        .map_err(|e| LmiError::Setting(e.to_string()))?;
    let p = CscMatrix::<f64>::zeros((n, n));
    let mut solver = DefaultSolver::new(
        &p,
        &compiled.q,
        &compiled.a,
        &compiled.b,
        &compiled.cones,
        settings,
    )
    .map_err(|e| LmiError::Solver(format!("{e:?}")))?;
    solver.solve();
    let sol = &solver.solution;
    let status = Status::from_clarabel(sol.status);
    let x = sol.x.clone();
    let objective = match problem.objective() {
        Objective::Feasibility => None,
        Objective::Minimize(e) | Objective::Maximize(e) => Some(e.entry(0, 0).eval(&x)),
    };
    let checks = (0..problem.constraints().len())
        .map(|i| check_constraint(problem, i, &x))
        .collect();
    Ok(Solution {
        status,
        objective,
        x,
        iterations: sol.iterations,
        build_seconds,
        solve_seconds: started.elapsed().as_secs_f64(),
        primal_residual: sol.r_prim,
        dual_residual: sol.r_dual,
        checks,
        prior: Vec::new(),
        back_off: None,
        unused: Vec::new(),
        problem_id_vars: problem.vars().to_vec(),
    })
}
