use lmi::{Solution, Status};
use serde::{Deserialize, Serialize};

/// Solver statistics and our own re-check of one LMI solve, as printed and stored.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LmiReport {
    /// Mapped solver status.
    pub status: Status,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Seconds building the Clarabel problem.
    pub build_seconds: f64,
    /// Seconds in Clarabel.
    pub solve_seconds: f64,
    /// Clarabel's primal residual.
    pub primal_residual: f64,
    /// Clarabel's dual residual.
    pub dual_residual: f64,
    /// Worst re-evaluated LMI eigenvalue in f64 (negative is good): max over `≺` constraints of
    /// λ_max, and over `≻` constraints of −λ_min.
    pub worst_eigenvalue: Option<f64>,
    /// Every constraint holds in the f64 re-check and the solver returned a point.
    pub verified: bool,
    /// Number of matrix inequalities in the problem.
    pub lmis: usize,
    /// Name of the first constraint that failed the re-check, if any.
    pub first_failure: Option<String>,
}

impl LmiReport {
    /// Summarises a solution.
    pub fn from_solution(sol: &Solution) -> Self {
        Self {
            status: sol.status,
            iterations: sol.iterations,
            build_seconds: sol.build_seconds,
            solve_seconds: sol.solve_seconds,
            primal_residual: sol.primal_residual,
            dual_residual: sol.dual_residual,
            worst_eigenvalue: sol.worst_lmi_eigenvalue(),
            verified: sol.verified(),
            lmis: sol.checks.len(),
            first_failure: sol.first_failure().map(|c| c.name.clone()),
        }
    }
}
