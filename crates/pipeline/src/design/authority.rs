//! How much authority a designed controller has over its plant: the largest loop term against
//! the largest plant term. A certificate of a loop whose gain is negligible only restates that
//! the plant is stable by itself, and the report says so.

use super::DesignFile;
use serde::Serialize;

/// Below this ratio of `max_{j,k} ‖B_j K_k C‖` to `max_j ‖A_j‖` (spectral norms) the designed
/// gain cannot move the closed loop's dynamics by more than 0.1 % of the plant's own: the loop
/// is the open loop, whatever a certificate says (a heavier car at 25 m/s once gave
/// K = −1.3e-13 and a "VERIFIED" certificate of the car's own stability).
pub const NEGLIGIBLE_AUTHORITY: f64 = 1e-3;

/// How much the designed controller can change the plant: the largest loop term against the
/// largest plant term, over every plant rule j and controller rule k.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Authority {
    /// `max_{j,k} ‖B_j K_k C‖ / max_j ‖A_j‖`.
    pub ratio: f64,
    /// `ratio < NEGLIGIBLE_AUTHORITY`: the loop is the open loop.
    pub negligible: bool,
    /// The decay rate the controller was designed for (1/s).
    pub alpha: f64,
    /// The slowest plant vertex's own decay rate, `−max_j max Re λ(A_j)` (1/s): what the plant
    /// does without any controller.
    pub open_loop_decay: f64,
    /// α is the largest the decay bisection (`max_decay`) certified.
    pub searched: bool,
    /// The bisection stopped because the conditions are infeasible above α (not a margin,
    /// gain bound or numerical limit).
    pub infeasible_above: bool,
}

/// The controller's authority over the design's plant (see [`Authority`]).
pub fn loop_authority(design: &DesignFile) -> Authority {
    let norm = |m: &nalgebra::DMatrix<f64>| {
        m.clone()
            .svd(false, false)
            .singular_values
            .iter()
            .copied()
            .fold(0.0f64, f64::max)
    };
    let plant = &design.plant;
    let a = plant.a.iter().map(norm).fold(0.0f64, f64::max);
    let mut loop_term = 0.0f64;
    for b in &plant.b {
        for k in &design.controller.k {
            loop_term = loop_term.max(norm(&(b * k * &plant.c)));
        }
    }
    let ratio = loop_term / a.max(f64::MIN_POSITIVE);
    let slowest = plant
        .a
        .iter()
        .map(|a| {
            tsmodel::linalg::eigenvalues(a).map_or(f64::NAN, |ev| {
                ev.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max)
            })
        })
        .fold(f64::NEG_INFINITY, f64::max);
    Authority {
        ratio,
        negligible: ratio.is_nan() || ratio < NEGLIGIBLE_AUTHORITY,
        alpha: design.controller.alpha,
        open_loop_decay: -slowest,
        searched: design.controller.limit.is_some(),
        infeasible_above: design
            .controller
            .limit
            .as_ref()
            .is_some_and(|l| l.reason == synth::controller::DecayLimitReason::Infeasible),
    }
}

/// The authority in words; for a negligible gain, what it means and what to change.
pub fn authority_line(a: &Authority) -> String {
    if a.negligible {
        let what = if a.searched && !a.infeasible_above {
            format!(
                "α = {:.3} 1/s is where the decay bisection stopped, on a numerical limit rather than infeasibility (see the controller's limit in design.json), with K ≈ 0 (the slowest plant vertex decays at {:.3} 1/s by itself); no certified answer says more authority is possible or impossible — try another [controller] relaxation or margin",
                a.alpha, a.open_loop_decay
            )
        } else if a.searched {
            format!(
                "α = {:.3} 1/s is the largest decay rate the bisection certified (above it the conditions are infeasible), and it is reached with K ≈ 0 (the slowest plant vertex decays at {:.3} 1/s by itself): static feedback of these sensors cannot make this loop faster, so no controller setting gives it authority — other sensors, another actuator or another plant are needed",
                a.alpha, a.open_loop_decay
            )
        } else {
            format!(
                "the requested decay rate α = {:.3} 1/s is met by the plant itself (the slowest vertex decays at {:.3} 1/s), so the minimal-gain objective returns K ≈ 0; set [controller] max_decay = true to bisect for the largest certified α, which either gives the loop authority or shows that these sensors cannot",
                a.alpha, a.open_loop_decay
            )
        };
        format!(
            "the loop is the open loop: the designed gain is negligible (max ‖B_j K_k C‖ / max ‖A_j‖ = {:.1e} < {NEGLIGIBLE_AUTHORITY:.0e}) and the certificate only restates that the plant is stable by itself; {what}",
            a.ratio
        )
    } else {
        format!(
            "controller authority max ‖B_j K_k C‖ / max ‖A_j‖ = {:.2e}",
            a.ratio
        )
    }
}
