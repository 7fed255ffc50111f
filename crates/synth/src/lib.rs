//! Synthesis and analysis for T–S models by LMIs (METHOD.md §2–6): common-Lyapunov analysis,
//! H∞ norms by Hamiltonian bisection, descriptor observers, fault-tolerant static
//! output-feedback controllers, closed-loop certificates and structural analysis.
//!
//! Depends on `lmi` (which knows nothing of control) and `tsmodel` (which knows nothing of LMIs).

#![warn(missing_docs)]

pub mod analysis;
pub mod bank;
pub mod budget;
pub mod certificate;
pub mod controller;
pub mod descriptor;
mod error;
pub mod fuzzy_lyapunov;
pub mod hinf;
pub mod observer;
pub mod performance;
pub mod relaxation;
mod report;
pub mod scaling;
pub mod structure;
pub mod validate;

pub use error::SynthError;
pub use report::LmiReport;

/// Solves with tight tolerances, backing the objective off when the optimum is degenerate
/// (`lmi::Problem::solve_backed_off`: the point returned ends `Solved` and passes the strict
/// f64 re-check, at an objective at most 1 % above the optimum), else re-centring with the
/// objective within 1e-4 relative; the default tolerances are tried only when the tight ones
/// give no verified point.
pub(crate) fn solve_recentred(prob: &lmi::Problem) -> Result<lmi::Solution, lmi::LmiError> {
    let mut tight = prob.clone();
    tight.settings.tol_feas = 1e-10;
    tight.settings.tol_gap_abs = 1e-10;
    tight.settings.tol_gap_rel = 1e-10;
    let sol = tight.solve_backed_off(1e-4)?;
    if sol.verified() {
        return Ok(sol);
    }
    let mut relaxed = prob.solve_certified(1e-4)?;
    if !relaxed.verified() {
        return Ok(sol);
    }
    // the tight call's solves cost their iterations too
    let tight_solves = std::iter::once(lmi::PriorSolve::of(&sol)).chain(sol.prior);
    relaxed.prior.splice(0..0, tight_solves);
    Ok(relaxed)
}
