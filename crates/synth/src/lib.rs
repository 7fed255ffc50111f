//! Synthesis and analysis for T–S models by LMIs (METHOD.md §2–6): common-Lyapunov analysis,
//! H∞ norms by Hamiltonian bisection, descriptor observers, fault-tolerant static
//! output-feedback controllers and closed-loop certificates.
//!
//! Depends on `lmi` (which knows nothing of control) and `tsmodel` (which knows nothing of LMIs).

pub mod analysis;
mod error;
pub mod hinf;
mod report;

pub use error::SynthError;
pub use report::LmiReport;
