//! The problem a user builds: variables, constraints, objective, settings.

use crate::compile::compile;
use crate::expr::{Expr, LinForm};
use crate::solution::{solve_compiled, PriorSolve, Solution, Status};
use crate::LmiError;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicUsize, Ordering};

static NEXT_PROBLEM_ID: AtomicUsize = AtomicUsize::new(1);

/// Shape class of a matrix variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum VarKind {
    /// Symmetric `n × n`: `n(n+1)/2` scalars.
    Symmetric,
    /// Full `rows × cols`: `rows·cols` scalars.
    Full,
}

/// A matrix decision variable of one [`Problem`].
#[derive(Clone, Debug, PartialEq)]
pub struct Var {
    problem: usize,
    /// Name given by the caller (used in reports).
    pub name: String,
    /// Shape class.
    pub kind: VarKind,
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    offset: usize,
}

impl Var {
    /// Number of scalar unknowns.
    pub fn len(&self) -> usize {
        match self.kind {
            VarKind::Symmetric => self.rows * (self.rows + 1) / 2,
            VarKind::Full => self.rows * self.cols,
        }
    }

    /// Always false: variables have at least one scalar.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Index into the decision vector of entry `(i, j)`.
    fn index(&self, i: usize, j: usize) -> usize {
        match self.kind {
            VarKind::Symmetric => {
                let (r, c) = (i.min(j), i.max(j));
                self.offset + c * (c + 1) / 2 + r
            }
            VarKind::Full => self.offset + i * self.cols + j,
        }
    }

    /// The variable as an affine expression.
    pub fn expr(&self) -> Expr {
        let entries = (0..self.rows * self.cols)
            .map(|idx| LinForm {
                constant: 0.0,
                terms: vec![(self.index(idx / self.cols, idx % self.cols), 1.0)],
            })
            .collect();
        Expr::from_entries(self.rows, self.cols, entries)
    }

    /// Value of the variable in the decision vector `x`.
    pub fn value_in(&self, x: &[f64]) -> DMatrix<f64> {
        DMatrix::from_fn(self.rows, self.cols, |i, j| x[self.index(i, j)])
    }
}

/// What a constraint asks of its expression `F`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ConstraintKind {
    /// `F ≺ 0`, imposed as `F ⪯ −margin·I` (strict LMI with an explicit margin).
    NegativeDefinite {
        /// The strict margin.
        margin: f64,
    },
    /// `F ≻ 0`, imposed as `F ⪰ margin·I`.
    PositiveDefinite {
        /// The strict margin.
        margin: f64,
    },
    /// `F ⪯ 0`.
    NegativeSemidefinite,
    /// `F = 0` entrywise (any shape).
    Equal,
    /// Scalar `F ≤ bound`.
    ScalarAtMost {
        /// The bound.
        bound: f64,
    },
    /// Scalar `F ≥ bound`.
    ScalarAtLeast {
        /// The bound.
        bound: f64,
    },
}

/// One named constraint.
#[derive(Clone, Debug)]
pub struct Constraint {
    /// Caller's name, e.g. "observer LMI (i=2, j=1)".
    pub name: String,
    /// What is asked.
    pub kind: ConstraintKind,
    /// The expression `F` as the caller wrote it.
    pub expr: Expr,
}

/// Linear objective.
#[derive(Clone, Debug)]
pub enum Objective {
    /// Find any feasible point.
    Feasibility,
    /// Minimise a scalar expression.
    Minimize(Expr),
    /// Maximise a scalar expression.
    Maximize(Expr),
}

/// Solver settings; every field has a documented default.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Settings {
    /// Maximum interior-point iterations (default 200).
    pub max_iter: u32,
    /// Absolute duality-gap tolerance (default 1e-9).
    pub tol_gap_abs: f64,
    /// Relative duality-gap tolerance (default 1e-9).
    pub tol_gap_rel: f64,
    /// Feasibility tolerance (default 1e-9). Strict-LMI margins should be well above it, or
    /// the f64 re-check may find the returned point outside the strict set.
    pub tol_feas: f64,
    /// Time limit in seconds (default: none).
    pub time_limit: Option<f64>,
    /// Print Clarabel's iteration log (default false).
    pub verbose: bool,
    /// Relative tolerance of the f64 re-check for non-strict constraints (default 1e-7).
    pub check_tolerance: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            max_iter: 200,
            tol_gap_abs: 1e-9,
            tol_gap_rel: 1e-9,
            tol_feas: 1e-9,
            time_limit: None,
            verbose: false,
            check_tolerance: 1e-7,
        }
    }
}

/// An LMI problem under construction.
#[derive(Clone, Debug)]
pub struct Problem {
    id: usize,
    vars: Vec<Var>,
    n_scalars: usize,
    constraints: Vec<Constraint>,
    objective: Objective,
    /// Solver settings.
    pub settings: Settings,
    /// The back-offs [`Problem::solve_backed_off`] tries, in turn ([`BACK_OFFS`] unless
    /// [`Problem::set_back_offs`] chose others).
    back_offs: Vec<(f64, bool)>,
    /// Solve the first two back-offs at once ([`Problem::set_concurrent_back_offs`]).
    concurrent_back_offs: bool,
}

impl Default for Problem {
    fn default() -> Self {
        Self::new()
    }
}

impl Problem {
    /// An empty feasibility problem with default settings.
    pub fn new() -> Self {
        Self {
            id: NEXT_PROBLEM_ID.fetch_add(1, Ordering::Relaxed),
            vars: Vec::new(),
            n_scalars: 0,
            constraints: Vec::new(),
            objective: Objective::Feasibility,
            settings: Settings::default(),
            back_offs: BACK_OFFS.to_vec(),
            concurrent_back_offs: false,
        }
    }

    /// The back-offs [`Problem::solve_backed_off`] tries, in turn: (relative δ, keep the
    /// objective), as in [`BACK_OFFS`] (the default). A form that fails changes nothing but the
    /// record of the other solves ([`Solution::prior`]); one that is left out may change the
    /// answer, where it would have succeeded. An empty list is refused: the back-off would never run.
    pub fn set_back_offs(&mut self, back_offs: &[(f64, bool)]) -> Result<(), LmiError> {
        if back_offs.is_empty() || back_offs.iter().any(|&(d, _)| !(d.is_finite() && d > 0.0)) {
            return Err(LmiError::Setting(format!(
                "back-offs {back_offs:?}: need at least one, each δ finite and > 0"
            )));
        }
        self.back_offs = back_offs.to_vec();
        Ok(())
    }

    /// With `true`, [`Problem::solve_backed_off`] solves the second back-off of its schedule on
    /// a second thread beside the first, instead of only after the first failed (not with a
    /// time limit or the solver's log). The answer is the same (every solve is deterministic,
    /// and the forms are still judged in order, an error or panic of the second raised only in
    /// its turn). When the first fails the wall time is the slower of the two (with contention)
    /// instead of their sum; when it succeeds, the wall time is also the slower of the two, and
    /// the second's work is spent for nothing (recorded in [`Solution::unused`]). For a problem
    /// whose first back-off is known to fail, solved where a second core is free: the paper
    /// observer of METHOD.md §3a with its disk region, beside the 1 ms controller.
    pub fn set_concurrent_back_offs(&mut self, on: bool) {
        self.concurrent_back_offs = on;
    }

    fn add_var(&mut self, name: &str, kind: VarKind, rows: usize, cols: usize) -> Var {
        let v = Var {
            problem: self.id,
            name: name.to_string(),
            kind,
            rows,
            cols,
            offset: self.n_scalars,
        };
        self.n_scalars += v.len();
        self.vars.push(v.clone());
        v
    }

    /// A symmetric `n × n` variable.
    pub fn symmetric(&mut self, name: &str, n: usize) -> Var {
        self.add_var(name, VarKind::Symmetric, n, n)
    }

    /// A full `rows × cols` variable.
    pub fn full(&mut self, name: &str, rows: usize, cols: usize) -> Var {
        self.add_var(name, VarKind::Full, rows, cols)
    }

    /// A scalar variable (1×1).
    pub fn scalar(&mut self, name: &str) -> Var {
        self.add_var(name, VarKind::Full, 1, 1)
    }

    /// The variables in creation order.
    pub fn vars(&self) -> &[Var] {
        &self.vars
    }

    /// Number of scalar unknowns.
    pub fn n_scalars(&self) -> usize {
        self.n_scalars
    }

    /// The constraints in insertion order.
    pub fn constraints(&self) -> &[Constraint] {
        &self.constraints
    }

    /// The objective.
    pub fn objective(&self) -> &Objective {
        &self.objective
    }

    fn check_expr(&self, expr: &Expr, context: &str) -> Result<(), LmiError> {
        if !expr.is_finite() {
            return Err(LmiError::NonFinite {
                context: context.to_string(),
            });
        }
        if expr.max_var_index().is_some_and(|k| k >= self.n_scalars) {
            return Err(LmiError::ForeignVariable {
                context: context.to_string(),
            });
        }
        Ok(())
    }

    fn push(&mut self, name: &str, kind: ConstraintKind, expr: Expr) -> Result<(), LmiError> {
        self.check_expr(&expr, &format!("constraint '{name}'"))?;
        let square = !matches!(kind, ConstraintKind::Equal);
        let scalar = matches!(
            kind,
            ConstraintKind::ScalarAtMost { .. } | ConstraintKind::ScalarAtLeast { .. }
        );
        if scalar && expr.shape() != (1, 1) {
            return Err(LmiError::NotScalar {
                context: format!("constraint '{name}'"),
                rows: expr.rows(),
                cols: expr.cols(),
            });
        }
        if square && expr.rows() != expr.cols() {
            return Err(LmiError::NotSquare {
                constraint: name.to_string(),
                rows: expr.rows(),
                cols: expr.cols(),
            });
        }
        match kind {
            ConstraintKind::NegativeDefinite { margin }
            | ConstraintKind::PositiveDefinite { margin }
                if !(margin.is_finite() && margin >= 0.0) =>
            {
                return Err(LmiError::Setting(format!(
                    "constraint '{name}': margin must be finite and ≥ 0, got {margin}"
                )));
            }
            ConstraintKind::ScalarAtMost { bound } | ConstraintKind::ScalarAtLeast { bound }
                if !bound.is_finite() =>
            {
                return Err(LmiError::NonFinite {
                    context: format!("constraint '{name}' bound"),
                });
            }
            _ => {}
        }
        if matches!(
            kind,
            ConstraintKind::NegativeDefinite { .. }
                | ConstraintKind::PositiveDefinite { .. }
                | ConstraintKind::NegativeSemidefinite
        ) {
            check_symmetric(&expr, name)?;
        }
        self.constraints.push(Constraint {
            name: name.to_string(),
            kind,
            expr,
        });
        Ok(())
    }

    /// `expr ≺ 0`, imposed as `expr ⪯ −margin·I`.
    pub fn negative_definite(
        &mut self,
        name: &str,
        expr: Expr,
        margin: f64,
    ) -> Result<(), LmiError> {
        self.push(name, ConstraintKind::NegativeDefinite { margin }, expr)
    }

    /// `expr ≻ 0`, imposed as `expr ⪰ margin·I`.
    pub fn positive_definite(
        &mut self,
        name: &str,
        expr: Expr,
        margin: f64,
    ) -> Result<(), LmiError> {
        self.push(name, ConstraintKind::PositiveDefinite { margin }, expr)
    }

    /// `expr ⪯ 0`.
    pub fn negative_semidefinite(&mut self, name: &str, expr: Expr) -> Result<(), LmiError> {
        self.push(name, ConstraintKind::NegativeSemidefinite, expr)
    }

    /// `lhs = rhs` entrywise.
    pub fn equal(&mut self, name: &str, lhs: &Expr, rhs: &Expr) -> Result<(), LmiError> {
        let diff = lhs.sub(rhs)?;
        self.push(name, ConstraintKind::Equal, diff)
    }

    /// Scalar `expr ≤ bound`.
    pub fn at_most(&mut self, name: &str, expr: Expr, bound: f64) -> Result<(), LmiError> {
        self.push(name, ConstraintKind::ScalarAtMost { bound }, expr)
    }

    /// Scalar `expr ≥ bound`.
    pub fn at_least(&mut self, name: &str, expr: Expr, bound: f64) -> Result<(), LmiError> {
        self.push(name, ConstraintKind::ScalarAtLeast { bound }, expr)
    }

    /// Minimise the scalar `expr`.
    pub fn minimize(&mut self, expr: Expr) -> Result<(), LmiError> {
        self.set_objective(expr, true)
    }

    /// Maximise the scalar `expr`.
    pub fn maximize(&mut self, expr: Expr) -> Result<(), LmiError> {
        self.set_objective(expr, false)
    }

    fn set_objective(&mut self, expr: Expr, minimize: bool) -> Result<(), LmiError> {
        if expr.shape() != (1, 1) {
            return Err(LmiError::NotScalar {
                context: "objective".into(),
                rows: expr.rows(),
                cols: expr.cols(),
            });
        }
        self.check_expr(&expr, "objective")?;
        self.objective = if minimize {
            Objective::Minimize(expr)
        } else {
            Objective::Maximize(expr)
        };
        Ok(())
    }

    /// Compiles to Clarabel's form without solving (for inspection and benchmarks).
    pub fn compile(&self) -> Result<crate::CompiledProblem, LmiError> {
        compile(self)
    }

    /// Compiles to Clarabel's form, solves, and re-checks every constraint in f64.
    /// `Err` only for modelling or set-up failures; infeasibility is a [`crate::Status`].
    pub fn solve(&self) -> Result<Solution, LmiError> {
        let started = std::time::Instant::now();
        let compiled = compile(self)?;
        solve_compiled(self, &compiled, started.elapsed().as_secs_f64())
    }

    /// Solves, and if the f64 re-check rejects the returned point (the solver's accuracy is
    /// relative to the problem's scale, a strict margin is absolute), re-centres: the objective
    /// is fixed within `objective_slack` (relative) of the first optimum and the smallest margin
    /// of the strict LMIs is maximised (`F + t I ⪯ −εI`, max t ≤ 1). The result is re-checked
    /// against the ORIGINAL constraints; its `objective` is the original objective.
    pub fn solve_certified(&self, objective_slack: f64) -> Result<Solution, LmiError> {
        let first = self.solve()?;
        if first.verified() || first.status.is_infeasible() {
            return Ok(first);
        }
        self.recentre(first, objective_slack)
    }

    /// Solves; when the optimum is not reached cleanly (status not [`Status::Solved`], or the
    /// point fails the strict f64 re-check) the objective is **backed off**: the constraints
    /// are solved again as a feasibility problem with the objective bounded by the schedule's δ
    /// ([`BACK_OFFS`] unless [`Problem::set_back_offs`] chose another; relative) on the far side
    /// of the first optimum (`c(x) ≤ c* + δ|c*|` when minimising).
    ///
    /// Why: at the exact optimum of many LMI problems strict complementarity fails (measured
    /// on the embedded cases' certificates, observers and controllers: in the active vertex
    /// blocks slack and multiplier eigenvalues tend to zero together), so the interior-point
    /// method stalls and ends [`Status::AlmostSolved`], and neither scaling nor Clarabel's
    /// regularisation, refinement or step settings change that (measured). The
    /// level set δ above the optimum has an interior, which a feasibility solve reaches
    /// cleanly, and its point lies away from the boundary the strict re-check must clear
    /// ("backing off", Löfberg, *Pre- and post-processing sum-of-squares programs in
    /// practice*, IEEE TAC 54(5), 2009).
    ///
    /// The returned point is re-checked against the ORIGINAL constraints; its objective (the
    /// value at the point) is at most δ worse than the first optimum; the first solve and any
    /// failed back-off are kept in [`Solution::prior`], whichever point is returned. When no
    /// back-off ends `Solved` and verified, a verified first point is returned as it is, else
    /// [`Problem::solve_certified`]'s re-centring follows.
    pub fn solve_backed_off(&self, objective_slack: f64) -> Result<Solution, LmiError> {
        let first = self.solve()?;
        if (first.status == Status::Solved && first.verified()) || first.status.is_infeasible() {
            return Ok(first);
        }
        let (backed_off, tried) = self.back_off(&first)?;
        if let Some(backed_off) = backed_off {
            return Ok(backed_off);
        }
        // the failed back-offs cost their iterations whatever point is returned
        let mut first = first;
        first.prior.extend(tried);
        if first.verified() {
            return Ok(first);
        }
        self.recentre(first, objective_slack)
    }

    /// The back-off of [`Problem::solve_backed_off`]: the first form of the schedule that ends
    /// `Solved` and verified, with the first solve and the failed forms before it as its
    /// [`Solution::prior`]; or `None` when there is no objective, the first solve has no point,
    /// or no form succeeds, with the records of the forms that ran.
    fn back_off(&self, first: &Solution) -> Result<(Option<Solution>, Vec<PriorSolve>), LmiError> {
        let (expr, minimize) = match &self.objective {
            Objective::Minimize(e) => (e, true),
            Objective::Maximize(e) => (e, false),
            Objective::Feasibility => return Ok((None, Vec::new())),
        };
        // Only a point the solver calls (almost) optimal locates the optimum; the last iterate
        // of a stalled or interrupted solve may be far from it.
        let Some(optimum) = first.objective.filter(|v| v.is_finite()) else {
            return Ok((None, Vec::new()));
        };
        if !first.status.has_point() {
            return Ok((None, Vec::new()));
        }
        let solve_form = |&(delta, keep_objective): &(f64, bool)| -> Result<Solution, LmiError> {
            // relative to |c*|; an optimum of exactly 0 is backed off by δ·1e-9 absolute
            let step = delta * optimum.abs().max(1e-9);
            let level = if minimize {
                optimum + step
            } else {
                optimum - step
            };
            let mut p = self.clone();
            if keep_objective {
                // c(x) ≥ level while minimising c: the level row alone is active, the matrix
                // inequalities strictly feasible
                if minimize {
                    p.at_least("objective backed off", expr.clone(), level)?;
                } else {
                    p.at_most("objective backed off", expr.clone(), level)?;
                }
            } else {
                // c(x) ≤ level and no objective: the interior-point method heads for the
                // centre of the level set, away from the boundary the re-check must clear
                p.objective = Objective::Feasibility;
                if minimize {
                    p.at_most("objective backed off", expr.clone(), level)?;
                } else {
                    p.at_least("objective backed off", expr.clone(), level)?;
                }
            }
            let mut sol = p.solve()?;
            // judged by the ORIGINAL constraints (the level row is not one of them), and
            // reporting the original objective at the point
            sol.checks = crate::solution::recheck(self, &sol.x);
            sol.objective = Some(expr.entry(0, 0).eval(&sol.x));
            sol.back_off = Some(delta);
            Ok(sol)
        };
        // The second form solved beside the first (`set_concurrent_back_offs`): every solve is
        // deterministic and the forms are judged in the schedule's order below, so the answer
        // is the one the forms give one after another. Not with a time limit (contention could
        // change which form ends in time) nor with the solver's log (two logs would interleave).
        let concurrent = self.concurrent_back_offs
            && self.back_offs.len() > 1
            && self.settings.time_limit.is_none()
            && !self.settings.verbose;
        let mut ahead = None;
        let mut solved_first = None;
        if concurrent {
            let (a, b) = std::thread::scope(|scope| {
                let second = scope.spawn(|| solve_form(&self.back_offs[1]));
                let a = solve_form(&self.back_offs[0]);
                (a, second.join())
            });
            solved_first = Some(a?);
            ahead = Some(b);
        }
        let mut prior = vec![PriorSolve::of(first)];
        let mut tried = Vec::new();
        for (index, form) in self.back_offs.iter().enumerate() {
            // a form solved ahead is used in its turn; its error or panic too counts only then,
            // as when the forms run one after another
            let ready = match index {
                0 => solved_first.take().map(Ok),
                1 => ahead
                    .take()
                    .map(|joined| joined.unwrap_or_else(|panic| std::panic::resume_unwind(panic))),
                _ => None,
            };
            let mut sol = match ready {
                Some(result) => result?,
                None => solve_form(form)?,
            };
            if sol.status == Status::Solved && sol.verified() {
                sol.prior = prior;
                sol.build_seconds += first.build_seconds;
                if let Some(Ok(Ok(unused))) = ahead.take() {
                    sol.unused.push(PriorSolve::of(&unused));
                }
                return Ok((Some(sol), tried));
            }
            let record = PriorSolve::of(&sol);
            prior.push(record.clone());
            tried.push(record);
        }
        Ok((None, tried))
    }

    /// The re-centring of [`Problem::solve_certified`] after a first solve whose point the f64
    /// re-check rejected.
    fn recentre(&self, first: Solution, objective_slack: f64) -> Result<Solution, LmiError> {
        let mut p = self.clone();
        p.objective = Objective::Feasibility;
        let t = p.scalar("re-centring margin t");
        let te = t.expr();
        for c in &mut p.constraints {
            let n = c.expr.rows();
            c.expr = match c.kind {
                ConstraintKind::NegativeDefinite { .. } => {
                    c.expr.add(&te.kron_left(&DMatrix::identity(n, n)))?
                }
                ConstraintKind::PositiveDefinite { .. } => {
                    c.expr.sub(&te.kron_left(&DMatrix::identity(n, n)))?
                }
                _ => c.expr.clone(),
            };
        }
        match (&self.objective, first.objective) {
            (Objective::Minimize(e), Some(v)) if v.is_finite() => p.at_most(
                "objective within slack",
                e.clone(),
                v + objective_slack * v.abs().max(1e-12),
            )?,
            (Objective::Maximize(e), Some(v)) if v.is_finite() => p.at_least(
                "objective within slack",
                e.clone(),
                v - objective_slack * v.abs().max(1e-12),
            )?,
            _ => {}
        }
        p.at_most("t ≤ 1", te.clone(), 1.0)?;
        p.maximize(te)?;
        let mut second = p.solve()?;
        second.checks = crate::solution::recheck(self, &second.x);
        second.objective = match &self.objective {
            Objective::Feasibility => None,
            Objective::Minimize(e) | Objective::Maximize(e) => Some(e.entry(0, 0).eval(&second.x)),
        };
        if !second.verified() {
            return Ok(first);
        }
        second.prior = std::iter::once(PriorSolve::of(&first))
            .chain(first.prior.iter().cloned())
            .collect();
        second.build_seconds += first.build_seconds;
        Ok(second)
    }
}

/// The back-offs [`Problem::solve_backed_off`] tries in turn: (relative δ, keep the objective).
/// First the feasibility form at 0.1 %, the faster form (measured on the embedded cases: 16–21
/// iterations against 19–26 for the other); then, at 1 %, the form that keeps minimising with
/// the objective held at the level, which the paper observer structure needs (its feasibility
/// form stalls up to 3 %); last the feasibility form at 1 %.
pub const BACK_OFFS: [(f64, bool); 3] = [(1e-3, false), (1e-2, true), (1e-2, false)];

/// Rejects an expression that is not symmetric in every realisation of the variables.
fn check_symmetric(expr: &Expr, name: &str) -> Result<(), LmiError> {
    let n = expr.rows();
    for i in 0..n {
        for j in i + 1..n {
            let (a, b) = (expr.entry(i, j), expr.entry(j, i));
            let mismatch = a.max_abs_diff(b);
            let scale = a.scale().max(b.scale()).max(1.0);
            if mismatch > 1e-9 * scale {
                return Err(LmiError::Asymmetric {
                    constraint: name.to_string(),
                    row: i,
                    col: j,
                    mismatch,
                });
            }
        }
    }
    Ok(())
}
