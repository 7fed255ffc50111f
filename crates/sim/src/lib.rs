//! Closed-loop simulation (METHOD.md §4, §7): the observer/controller runtime (what an ECU would
//! run: allocation-free, no I/O, no solver), the observer bank, plants, signals and scenarios; the
//! continuous loop ([`run`]: fixed-step RK4 and adaptive Dormand–Prince integration segmented at
//! switch times) and the sampled loop an ECU runs ([`sampled`]); traces and metrics ([`trace`]).
//!
//! Depends on `tsmodel` only: the designed matrices arrive as plain data ([`runtime::DesignedLaw`]), so
//! the runtime an ECU would run links no SDP solver.

#![warn(missing_docs)]

pub mod bank;
pub mod integrate;
pub mod random;
pub mod run;
pub mod runtime;
pub mod sampled;
pub mod signal;
pub mod trace;

use thiserror::Error;

/// Simulation errors; each names its cause.
#[derive(Debug, Error)]
pub enum SimError {
    /// A signal is malformed.
    #[error("signal: {0}")]
    Signal(String),
    /// The scenario does not fit the model.
    #[error("scenario: {0}")]
    Scenario(String),
    /// The design cannot be turned into a runtime.
    #[error("design: {0}")]
    Design(String),
    /// The runtime failed (e.g. no rule fires).
    #[error("runtime: {0}")]
    Runtime(String),
    /// The integration failed.
    #[error("integration: {0}")]
    Integration(String),
    /// A trace has no column of the name asked for.
    #[error("trace: {0}")]
    Trace(String),
    /// The state left every plausible range (beyond [`run::DIVERGENCE_LIMIT`], or not finite):
    /// the closed loop is unstable. `what` names the state and its value.
    #[error("diverged at t = {t:.4} s: {what}")]
    Diverged {
        /// The time of the right-hand side evaluation that saw the state.
        t: f64,
        /// Which state, its value and the limit.
        what: String,
    },
}
