//! LMI modelling and solving over Clarabel — the part YALMIP or CVXPY do for MATLAB/Python users.
//!
//! The user builds affine matrix expressions ([`Expr`]) of matrix variables ([`Var`]) inside a
//! [`Problem`], constrains them (`≺ −εI`, `≻ εI`, `⪯ 0`, `= 0`, scalar `≤`), sets a linear
//! objective and calls [`Problem::solve`]. A separate compile step (`compile`) turns the
//! problem into Clarabel's standard form; it alone knows the PSD-triangle convention.
//!
//! Every solve re-evaluates every constraint in f64 at the returned point ([`ConstraintCheck`]),
//! independently of the solver: "solved" from Clarabel is not trusted on its own.
//!
//! This crate knows nothing of control.

#![warn(missing_docs)]

// Clarabel reaches BLAS/LAPACK through extern symbols; this reference links our provider.
use lapack_faer as _;

mod compile;
mod error;
mod expr;
mod problem;
mod solution;

pub use compile::{svec_index, svec_len, CompiledProblem};
pub use error::LmiError;
pub use expr::{Expr, LinForm};
pub use problem::{
    Constraint, ConstraintKind, Objective, Problem, Settings, Var, VarKind, BACK_OFFS,
};
pub use solution::{ConstraintCheck, PriorSolve, Solution, Status};
