//! Synthesis and analysis for T–S models by LMIs (METHOD.md §2–6): common-Lyapunov analysis,
//! H∞ norms by Hamiltonian bisection, descriptor observers, fault-tolerant static
//! output-feedback controllers, closed-loop certificates and structural analysis.
//!
//! Depends on `lmi` (which knows nothing of control) and `tsmodel` (which knows nothing of LMIs).

pub mod analysis;
pub mod certificate;
pub mod controller;
pub mod descriptor;
mod error;
pub mod hinf;
pub mod observer;
mod report;
pub mod structure;

pub use error::SynthError;
pub use report::LmiReport;
