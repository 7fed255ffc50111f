use lmi::{Solution, Status};
use serde::{Deserialize, Serialize};

/// Solver statistics and our own re-check of one LMI solve, as printed and stored.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LmiReport {
    /// Mapped solver status.
    pub status: Status,
    /// Interior-point iterations of the solve whose point is reported.
    pub iterations: u32,
    /// Iterations of the other solves whose points were not kept (the optimum search before a
    /// back-off, failed attempts, also those after a first point that is kept;
    /// `lmi::Solution::prior`): the total cost is `iterations + prior_iterations`.
    #[serde(default)]
    pub prior_iterations: u32,
    /// Status of the first solve when it was not the one reported (the optimum search).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub search_status: Option<Status>,
    /// Relative back-off of the objective of the reported solve (`lmi::Problem::solve_backed_off`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub back_off: Option<f64>,
    /// The duality-gap tolerance the reported solve stopped at when it is not the solver's
    /// default: the certificate's first solve (`crate::certificate::CERTIFICATE_GAP`, METHOD.md
    /// §6 "Stopping early on the central path").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopped_at_gap: Option<f64>,
    /// Seconds building the Clarabel problem.
    pub build_seconds: f64,
    /// Seconds in Clarabel (every solve, the prior ones included).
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
            prior_iterations: sol.total_iterations() - sol.iterations,
            // the first solve, when another point was kept (back-offs ran after it)
            search_status: sol
                .prior
                .iter()
                .find(|p| p.back_off.is_none())
                .map(|p| p.status),
            back_off: sol.back_off,
            stopped_at_gap: None,
            build_seconds: sol.build_seconds,
            solve_seconds: sol.total_solve_seconds(),
            primal_residual: sol.primal_residual,
            dual_residual: sol.dual_residual,
            worst_eigenvalue: sol.worst_lmi_eigenvalue(),
            verified: sol.verified(),
            lmis: sol.checks.len(),
            first_failure: sol.first_failure().map(|c| c.name.clone()),
        }
    }

    /// "solved in 19 it.", with the search that preceded a back-off when there was one
    /// ("solved in 19 it. (objective backed off 0.1 % after a search that ended almost
    /// solved in 22 it.)"), for the text reports.
    pub fn solve_text(&self) -> String {
        let mut s = format!("{} in {} it.", self.status, self.iterations);
        match (self.back_off, self.search_status) {
            (Some(delta), Some(search)) => {
                s += &format!(
                    " (objective backed off {} % after a search that ended {search}; {} it. before)",
                    delta * 100.0,
                    self.prior_iterations
                );
            }
            _ if self.prior_iterations > 0 => {
                s += &format!(" ({} it. in other solves)", self.prior_iterations);
            }
            _ => {}
        }
        if let Some(gap) = self.stopped_at_gap {
            s += &format!(" (stopped at duality gap {gap:e})");
        }
        s
    }
}
