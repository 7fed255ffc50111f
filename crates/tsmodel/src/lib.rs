//! Takagi–Sugeno fuzzy models (METHOD.md §1): membership functions, normalised rule weights,
//! vertex systems `(A_i, B_i; C, B_d, D_f)`, and fitting of memberships with linear
//! consequents by Levenberg–Marquardt plus least squares (METHOD.md §7).
//!
//! This crate knows nothing of LMIs and nothing of vehicles.

#![warn(missing_docs)]

mod error;
pub mod fit;
pub mod interval;
pub mod linalg;
pub mod linearize;
pub mod membership;
mod model;
pub mod rows;
pub mod sector;

pub use error::TsError;
pub use membership::{CompiledRules, Membership, RuleBase, MAX_GRID_PREMISES};
pub use model::TsModel;

/// A premise map `ξ = φ(x, u)` of a plant: the scalar the memberships are evaluated at (or,
/// for a grid rule base, the premises `z_1 … z_p`, [`PremiseMap::premises_into`]).
/// Implemented by plant crates (the vehicle: `|α_f(x, δ)|`); evaluated with the true state by the
/// plant and with the estimate by the observer.
pub trait PremiseMap {
    /// `ξ` for state `x` and total input `u` (both in the model's units).
    fn premise(&self, x: &[f64], u: &[f64]) -> f64;

    /// A scalar the map may precompute from the state alone, so that evaluating ξ at one state
    /// for several inputs is cheap: the runtime evaluates the premise twice per right-hand side
    /// at the same x̂ (METHOD.md §4). The vehicle: `−β − atan(a_f r cos β / U)`. Default: none.
    #[inline]
    fn state_part(&self, _x: &[f64]) -> f64 {
        f64::NAN
    }

    /// `ξ` from [`PremiseMap::state_part`]`(x)` = `part`; equal to [`PremiseMap::premise`].
    #[inline]
    fn premise_with(&self, _part: f64, x: &[f64], u: &[f64]) -> f64 {
        self.premise(x, u)
    }

    /// Number of premises p (a grid [`RuleBase`] of p premises needs all of them). Default 1.
    #[inline]
    fn premise_count(&self) -> usize {
        1
    }

    /// Every premise `z_k(x, u)` into `out` (length [`PremiseMap::premise_count`]); the first
    /// is [`PremiseMap::premise`]. Default: that one.
    #[inline]
    fn premises_into(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        out[0] = self.premise(x, u);
    }
}
